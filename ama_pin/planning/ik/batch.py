"""Batched IK on all four branches at once: local RBF guesses + a fixed number of Newton steps.

The speed path of the multi-module IK.

RBF part (:class:`LocalTables`): a Gaussian is negligible beyond a few widths, so each target is
evaluated only against the centres that can matter for it. The (ρ, z) input box is cut into
cells; for every cell and module a fixed neighbour table is built once (at first use). For each
centre j, β_j = max_k |W_jk| · max over the cell of exp(−dist²/(2 b_j²)) bounds its term in every
output anywhere in the cell; the centres with the smallest β_j are dropped as long as their sum
stays ≤ ``tolerance``. So the truncated sum differs from the full one by at most ``tolerance``
[rad] per output, for every input in the cell (a bound, not an estimate; the tests compare with
the full evaluation). Per cell the exponents of all four modules are one small matrix product:
with δ = u − u_cell (u = (ρ, z) [m]),

    −‖(u − o)/s − c_j‖² / (2 b_j²) = [δρ², δz², δρ, δz, 1] · A_j,

A_j precomputed; then one ``exp`` on the (n_cell, K_cell) block and one product per module with
its kept output weights. Cell-relative coordinates keep every term of order the cut-off exponent,
so in float64 the rounding stays near 1e-14 relative.

Two precisions (``evaluate(u, dtype)``): float64, the bounded evaluation above; and float32, the
guess :func:`solve_all_branches` uses. Its rounding (exponent, ``exp`` and the product with the
large, cancelling output weights, each in float32) adds up to ~1e-4 rad to the guess — below the
guess's own error against the closed form (up to ~1e-3 rad), and both are removed by the Newton
steps: the refined angles are the same to 1e-13 m.

Two implementations of the float32 guess: numpy (the oracle: a matrix product for the exponents,
``exp``, one product per module — numpy's float32 ``exp`` is SIMD on AVX2, its float64 ``exp``
only with AVX-512) and the compiled kernel (``evaluate(u, np.float32, compiled=True)``,
:mod:`ama_pin.planning.ik.batch_kernels`): exponent, a vectorised float32 ``exp`` of its own
and the three weighted sums in one pass per target and module, no (n, K) intermediate, the
same on any x86-64 (~6× the numpy path's speed on AVX2).

Newton part: the four branches are one stack (4N, 3), refined with :data:`BATCH_REFINE` (a fixed
number of steps on all, the branch checked afterwards instead of during the steps) by
:func:`ama_pin.planning.ik.refine.refine_closed_form` or, compiled, one entry at a time on the
same step functions (:func:`ama_pin.planning.ik._batch_src.refine`). :func:`solve_all_branches`
runs the compiled kernels where numba can compile them (once per process, 3–7 s, on first use)
and numpy otherwise (a compile failure says so in one warning).
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from ama_pin.core.errors import ConfigError
from ama_pin.model.kinematics import BRANCHES, Geometry, branch_of
from ama_pin.planning.ik.analytic import wrap_angle
from ama_pin.planning.ik.batch_kernels import batch_kernels_or_none, load_batch_kernels
from ama_pin.planning.ik.refine import RefineSettings, refine_closed_form

_EXP_FLOOR = -700.0  # below ≈ −708 numpy's exp takes libm's slow underflow path

GUESS_TOLERANCE_RAD = 3e-5
"""Truncation bound of the float32 guess tables of :func:`solve_all_branches` [rad]: below the
float32 rounding of the guess (~1e-4 rad), it drops ~15 % of the kept centres."""

BATCH_REFINE = RefineSettings(max_iterations=5, unchecked_iterations=2, keep_branch=False)
"""The Newton of :func:`solve_all_branches`: 2 steps on all (the ~1e-4 rad guesses reach
≤ 1e-13 m), up to 3 more on the entries still above the tolerance; the branch checked after."""


@dataclass(frozen=True)
class LocalTables:
    """Per-cell neighbour tables of several RBF modules on the (ρ, z) input (see module doc).

    Attributes:
        branches: module labels, in the order of the outputs.
        lower_m: (2,) lower corner of the cell grid in (ρ, z) [m]; ``cell_m``: (2,) cell size [m].
        shape: cells along ρ and z.
        cell_index: (nρ·nz,) index into the tables, −1 for cells with no table (outside the
            workspace; their targets fall back to the full evaluation).
        centres_m: (n_tables, 2) cell centres in (ρ, z) [m].
        coeffs: per table (5, K) exponent coefficients of all modules side by side.
        splits: per table the column boundaries of the modules (len(branches) + 1,).
        weights: per table and module the kept output weights (K_b, 3).
        coeffs32, weights32: the same in float32 (the float32 evaluation).
        packed: (8 K,) float32, the compiled evaluation's coefficients and weights, one
            (8, m) block per table and module; ``packed_splits``: (n_tables, B + 1) where the
            blocks start, in kept centres (:func:`ama_pin.planning.ik._batch_src.local_rbf`).
        floor: per table whether an exponent can fall below −700 (then it is clipped).
        bias: (B, 3) constant output of each module; ``tolerance_rad``: the truncation bound.
        fingerprint: hash of the modules' parameters the tables were built from.
        modules: {branch: RBFNetwork} the tables were built from (for inputs outside every cell).
    """

    branches: tuple[str, ...]
    lower_m: np.ndarray
    cell_m: np.ndarray
    shape: tuple[int, int]
    cell_index: np.ndarray
    centres_m: np.ndarray
    coeffs: list
    splits: list
    weights: list
    coeffs32: list
    weights32: list
    floor: list
    bias: np.ndarray
    tolerance_rad: float
    fingerprint: str
    modules: dict
    packed: np.ndarray
    packed_splits: np.ndarray

    @property
    def mean_kept(self) -> float:
        """Mean number of Gaussians kept per cell and module."""
        return float(np.mean([c.shape[1] for c in self.coeffs]) / len(self.branches))

    def cells_of(self, u: np.ndarray) -> np.ndarray:
        """Table index (N,) of inputs u = (ρ, z) (N, 2) [m]; −1 → no table."""
        ij = np.floor((u - self.lower_m) / self.cell_m).astype(np.int64)
        ok = (ij[:, 0] >= 0) & (ij[:, 0] < self.shape[0]) & (ij[:, 1] >= 0) & (ij[:, 1] < self.shape[1])
        flat = np.where(ok, ij[:, 0] * self.shape[1] + ij[:, 1], 0)
        return np.where(ok, self.cell_index[flat], -1)

    def evaluate(self, u: np.ndarray, dtype=np.float64, compiled: bool = False) -> np.ndarray:
        """Network outputs (N, B, 3) of all modules at inputs u = (ρ, z) (N, 2) [m].

        Args:
            u: inputs (N, 2) [m].
            dtype: ``np.float64`` (within ``tolerance_rad`` of the full evaluation) or
                ``np.float32`` (exponent, ``exp`` and products in float32: ~4× faster where
                float64's ``exp`` is not vectorised, rounding up to ~1e-4 rad; module doc).
            compiled: the float32 sums by the compiled kernel
                (:func:`ama_pin.planning.ik._batch_src.local_rbf`, needs numba; ``dtype`` must
                be float32): exponent, ``exp`` and sums in one vectorised pass on any x86-64,
                rounding as the numpy float32 path's.

        Inputs outside every table cell (unreachable targets) are evaluated densely in float64.
        """
        if dtype not in (np.float64, np.float32):
            raise ConfigError("dtype", f"expected np.float64 or np.float32, got {dtype!r}",
                              "argument")
        dtype = np.dtype(dtype)
        if compiled and dtype != np.float32:
            raise ConfigError("dtype", f"the compiled evaluation is float32, got {dtype}",
                              "argument")
        u = np.atleast_2d(np.asarray(u, dtype=float))
        n, nb = len(u), len(self.branches)
        single = dtype == np.float32
        coeffs, weights = (self.coeffs32, self.weights32) if single else (self.coeffs, self.weights)
        cell = self.cells_of(u)
        order = np.argsort(cell, kind="stable")
        cs = cell[order]
        starts = np.flatnonzero(np.diff(cs, prepend=-2))
        ends = np.append(starts[1:], n)
        d = u[order] - self.centres_m[np.maximum(cs, 0)]
        if compiled:
            return self._evaluate_compiled(u, order, cs, starts, ends, d)
        feats = np.column_stack([d[:, 0] * d[:, 0], d[:, 1] * d[:, 1], d[:, 0], d[:, 1],
                                 np.ones(n)]).astype(dtype)
        res = np.empty((nb, n, 3), dtype)   # module-major: every product writes a contiguous block
        fallback = None
        for a, b in zip(starts, ends):
            t = cs[a]
            if t < 0:
                fallback = (a, b)
                continue
            h = feats[a:b] @ coeffs[t]
            if self.floor[t]:
                np.maximum(h, _EXP_FLOOR, out=h)
            np.exp(h, out=h)
            sp, w = self.splits[t], weights[t]
            for k in range(nb):
                np.matmul(h[:, sp[k]:sp[k + 1]], w[k], out=res[k, a:b])
        res = res.astype(np.float64, copy=False)
        res += self.bias[:, None, :]
        if fallback is not None:
            a, b = fallback
            for k, br in enumerate(self.branches):
                res[k, a:b] = self.modules[br].predict(u[order[a:b]])
        out = np.empty((n, nb, 3))
        out[order] = res.transpose(1, 0, 2)
        return out

    def _evaluate_compiled(self, u, order, cs, starts, ends, d) -> np.ndarray:
        """:meth:`evaluate` by the compiled kernel, from its sorted inputs."""
        n, nb = len(u), len(self.branches)
        if n == 0:
            return np.empty((0, nb, 3))
        res32 = np.zeros((n, nb, 3), np.float32)
        tabled = cs[starts] >= 0                  # the run without a table (−1) sorts first
        if np.any(tabled):
            groups = np.append(starts[tabled], n).astype(np.int64)
            load_batch_kernels().local_rbf(np.ascontiguousarray(d, np.float32), groups,
                                           np.ascontiguousarray(cs[starts[tabled]]),
                                           self.packed_splits, self.packed, res32)
        res = res32.astype(np.float64)
        res += self.bias[None]
        if not tabled[0]:
            a, b = starts[0], ends[0]
            for k, br in enumerate(self.branches):
                res[a:b, k] = self.modules[br].predict(u[order[a:b]])
        out = np.empty((n, nb, 3))
        out[order] = res
        return out


def build_local_tables(modules: dict, geom: Geometry, branches=BRANCHES,
                       cells: tuple[int, int] = (12, 24), tolerance_rad: float = 1e-6) -> LocalTables:
    """Neighbour tables of the (ρ, z) modules on a ``cells`` grid over the reachable (ρ, z) box.

    The box is ρ ∈ [d3, reach_max], z ∈ [−reach_max, reach_max]; a cell gets a table if it meets
    the reachable set (ρ ≥ d3, reach_min ≤ √(ρ² + z²) ≤ reach_max). Unreachable inputs fall back
    to the full evaluation.

    Args:
        modules: {branch: RBFNetwork} with 2-D (ρ, z) input and a bias row.
        geom: arm lengths (the box and the reachable set).
        branches: which modules, in output order.
        cells: cells along ρ and z.
        tolerance_rad: bound on |truncated − full| per output [rad].
    """
    nets = [modules[b] for b in branches]
    lo = np.array([geom.d3, -geom.reach_max_m])
    hi = np.array([geom.reach_max_m, geom.reach_max_m])
    shape = (int(cells[0]), int(cells[1]))
    cell = (hi - lo) / np.array(shape)
    half = 0.5 * cell
    ii, jj = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
    centres_all = lo + (np.stack([ii.ravel(), jj.ravel()], axis=1) + 0.5) * cell
    # a cell (ρ ≥ d3 throughout) meets the annulus iff its nearest point is inside the outer
    # sphere and its farthest point outside the inner one (the distance is continuous on it)
    near = np.maximum(np.abs(centres_all) - half, 0.0)
    far = np.abs(centres_all) + half
    keep = (np.hypot(*near.T) <= geom.reach_max_m) & (np.hypot(*far.T) >= geom.reach_min_m)
    cell_index = np.full(len(centres_all), -1, dtype=np.int64)
    cell_index[keep] = np.arange(int(keep.sum()))
    centres = centres_all[keep]
    per_net = []
    for net in nets:
        m = net.n_centres
        raw = net.input_offset + net.input_scale * net.centres           # (m, 2) [m]
        inv_b2 = np.exp(-2.0 * net.log_widths)
        w_max = np.abs(net.weights[:m]).max(axis=1)
        per_net.append((raw, inv_b2, w_max, net.input_scale, net.weights[:m], net.weights[m]))
    coeffs, splits, weights, floors = [], [], [], []
    for uc in centres:
        cols, split, wts, floor = [], [0], [], False
        for raw, inv_b2, w_max, s, w, _bias in per_net:
            dc = raw - uc                                                # (m, 2) [m]
            gap = np.maximum(np.abs(dc) - half, 0.0) / s                 # normalised
            reach = (np.abs(dc) + half) / s                             # farthest point
            # largest possible |w_j h_j| anywhere in the cell; drop the smallest ones while their
            # sum stays within the tolerance (a bound on the truncation error of every output)
            bound = w_max * np.exp(-0.5 * inv_b2 * np.sum(gap * gap, axis=1))
            order = np.argsort(bound)
            n_drop = int(np.searchsorted(np.cumsum(bound[order]), tolerance_rad, side="right"))
            kept = np.sort(order[n_drop:])
            dck, ak = dc[kept], inv_b2[kept]
            isq = 1.0 / (s * s)
            # −a/2 Σ_k (δ_k − D_k)²/s_k² = −a/2 [δρ²/sρ² + δz²/sz² − 2 δ·D/s² + |D/s|²]
            cols.append(np.stack([-0.5 * ak * isq[0], -0.5 * ak * isq[1], ak * dck[:, 0] * isq[0],
                                  ak * dck[:, 1] * isq[1],
                                  -0.5 * ak * np.sum(dck * dck * isq, axis=1)]))
            floor |= bool(np.any(-0.5 * ak * np.sum(reach[kept] ** 2, axis=1) < _EXP_FLOOR))
            wts.append(np.ascontiguousarray(w[kept]))
            split.append(split[-1] + len(kept))
        coeffs.append(np.ascontiguousarray(np.concatenate(cols, axis=1)))
        splits.append(split)
        weights.append(wts)
        floors.append(floor)
    bias = np.stack([p[5] for p in per_net])
    coeffs32 = [c.astype(np.float32) for c in coeffs]
    weights32 = [[w.astype(np.float32) for w in ws] for ws in weights]
    first = np.cumsum([0] + [c.shape[1] for c in coeffs[:-1]])
    packed_splits = np.ascontiguousarray(np.array(splits, dtype=np.int64) + first[:, None])
    packed = np.concatenate([np.concatenate([c[:, sp[k]:sp[k + 1]], ws[k].T]).ravel()
                             for c, sp, ws in zip(coeffs, splits, weights)
                             for k in range(len(nets))]).astype(np.float32)
    return LocalTables(tuple(branches), lo, cell, shape, cell_index, centres, coeffs, splits,
                       weights, coeffs32, weights32, floors, bias, float(tolerance_rad),
                       modules_fingerprint(modules, branches), {b: modules[b] for b in branches},
                       packed, packed_splits)


_TABLES: dict[tuple, LocalTables] = {}
_TABLES_KEPT = 2  # tables are ~20 MB each (both precisions): keep the most recent ones only


def local_tables(ik, geom: Geometry, branches=BRANCHES,
                 tolerance_rad: float = 1e-6) -> LocalTables:
    """The (cached) :class:`LocalTables` of ``ik``'s modules; rebuilt if their parameters change."""
    key = (id(ik), geom, tuple(branches), float(tolerance_rad))
    tables = _TABLES.get(key)
    if tables is None or tables.fingerprint != modules_fingerprint(ik.modules, branches):
        _TABLES.pop(key, None)
        while len(_TABLES) >= _TABLES_KEPT:
            _TABLES.pop(next(iter(_TABLES)))
        tables = _TABLES[key] = build_local_tables(ik.modules, geom, branches,
                                                   tolerance_rad=tolerance_rad)
    return tables


def solve_all_branches(ik, geom: Geometry, p_m: np.ndarray,
                       settings: RefineSettings = BATCH_REFINE, branches=BRANCHES,
                       compiled: bool | None = None) -> tuple[np.ndarray, np.ndarray]:
    """RBF + Newton IK of targets (N, 3) on every branch → (q (N, B, 3), residual (N, B) [m]).

    (ρ, z) modules use the local evaluation on tables truncated at :data:`GUESS_TOLERANCE_RAD`
    (module doc); (x, y, z) modules the dense one. The branch is not guarded during the steps:
    check it with :func:`branches_preserved`.

    Args:
        compiled: True — the compiled kernels (:mod:`ama_pin.planning.ik.batch_kernels`: the
            float32 guess in one pass, the Newton one entry at a time; needs numba and settings
            without damping or branch guard); False — numpy (the oracle); None (default) —
            compiled where numba can compile them and the settings allow it, else numpy.
    """
    plain = settings.damping == 0.0 and not settings.keep_branch
    if compiled and not plain:
        raise ConfigError("compiled", "the compiled IK batch runs settings with damping = 0 "
                          "and keep_branch = False only", "argument")
    if compiled:
        load_batch_kernels()                    # ConfigError when numba is missing
    use = bool(compiled) or (compiled is None and plain and batch_kernels_or_none() is not None)
    p = np.atleast_2d(np.asarray(p_m, dtype=float))
    n, nb = len(p), len(branches)
    if ik.input_kind == "rhoz":
        u = np.column_stack([np.hypot(p[:, 0], p[:, 1]), p[:, 2]])
        tables = local_tables(ik, geom, branches, GUESS_TOLERANCE_RAD)
        q0 = tables.evaluate(u, np.float32, compiled=use)
        q0 += np.stack([ik.centres_rad[b] for b in branches])[None]
        q0[:, :, 0] = wrap_angle(q0[:, :, 0] + np.arctan2(p[:, 1], p[:, 0])[:, None])
    else:
        q0 = np.stack([ik.predict(p, b) for b in branches], axis=1)
    target = np.repeat(p, nb, axis=0)
    if not use:
        q, res = refine_closed_form(geom, q0.reshape(n * nb, 3), target, settings)
        return q.reshape(n, nb, 3), res.reshape(n, nb)
    q = np.ascontiguousarray(q0.reshape(n * nb, 3))
    res = np.empty(n * nb)
    with np.errstate(all="ignore"):
        load_batch_kernels().refine(q, target, np.array([geom.a2, geom.a3, geom.d3, geom.d4]),
                                    settings.unchecked_iterations, settings.max_iterations,
                                    settings.tolerance_m, res)
    return q.reshape(n, nb, 3), res.reshape(n, nb)


def branches_preserved(geom: Geometry, q: np.ndarray, branches=BRANCHES) -> np.ndarray:
    """(N, B) bool: the solution in column b carries label b."""
    labels = np.asarray(branch_of(geom, q.reshape(-1, 3))).reshape(q.shape[:2])
    return labels == np.array(branches)[None, :]


def modules_fingerprint(modules: dict, branches) -> str:
    """sha1 of the parameters of the given modules (detects in-place changes)."""
    h = hashlib.sha1()
    for b in branches:
        n = modules[b]
        for a in (n.centres, n.log_widths, n.weights, n.input_offset, n.input_scale):
            h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()
