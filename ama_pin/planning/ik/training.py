"""Training of one RBF IK module per branch (paper §3.2.3, §4.2; Eq. 12–14).

Data: configurations uniform over the branch's joint region (θ1 ∈ (−π, π)), mapped through the
closed-form FK (equal to Pinocchio's to 1e-15 m, tests), kept if the wrist centre is at least
``train_clearance_m`` from every singular surface; split 70 / 15 / 15 (train / validation /
test).

Training is variable projection: the output weights W are the (ridge) least-squares solution for
the current centres and widths, and Adam steps on the centres and log-widths follow the exact
gradient of the reduced loss ½‖Y − H(c, b) W*(c, b)‖² / N (by the envelope theorem it equals the
partial gradient at W*, ``RBFNetwork.gradients``). Plain gradient descent on all parameters after
a least-squares start diverges: the least-squares weights are large and cancel each other.
The parameters of the best validation RMS are kept.

Reproducibility: the networks are a pure function of the settings and of the platform's
arithmetic (single-threaded BLAS, seeded data, no wall clock), so one platform rebuilds them byte
for byte. Across platforms they are not: the training is chaotic. A difference in the last bit
of the targets (or one BLAS kernel for another) grows ~2–3× per Adam iteration — the normal
equations are near-singular (cond HᵀH ≈ 3e17 at the default ridge, so W carries ~1e-3 of
rounding), and Adam gives a gradient component at rounding level a step of full size — until,
after ~15 iterations, the centres stand ~0.5 normalised units apart: a different local solution
of the same quality (docs/upper-layer.md, measured tolerance). By default the whole iteration
budget runs (``patience`` = ``max_iterations``): stopping at the first plateau is where such a
difference turned into one of quality (one ulp: stopped at iteration 5, test RMS 3.6× worse).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from ama_pin.core.rbf import RBFNetwork, grid_centres
from ama_pin.core.threads import limit_blas_threads
from ama_pin.core.rms import rms
from ama_pin.model.kinematics import BRANCHES, Geometry, wrist_position_closed_form
from ama_pin.planning.ik.analytic import wrap_angle
from ama_pin.planning.ik.features import (check_input_kind, circular_centre, features,
                                          from_offsets, to_offsets)
from ama_pin.model.description import kinematics_sha256
from ama_pin.planning.ik.rbf_ik import RBFIK
from ama_pin.planning.singular import branch_region_samples
from ama_pin.planning.workspace import singular_clearance_m


@dataclass(frozen=True)
class TrainSettings:
    """Settings of one module's training.

    Attributes:
        input_kind: "rhoz" (azimuth removed) or "xyz" (the paper's input).
        n_samples: samples of the branch region (before the 70/15/15 split).
        n_centres: about this many Gaussian centres (a grid over the input box, kept near data).
        width_factor: initial width b = factor × grid spacing (normalised units).
        ridge: Tikhonov weight relative to mean(diag HᵀH) in the least-squares solve.
        max_iterations: variable-projection iterations at most.
        patience: stop after this many iterations without a better validation RMS (the
            default, = ``max_iterations``, never stops early; see the module docstring).
        lr_centres, lr_log_widths: Adam step sizes (normalised units).
        train_clearance_m: minimum distance of training targets to singular surfaces [m].
        eval_clearance_m: test RMS is computed outside this band [m] (default 2 cm).
        seed: random seed (data, split).
    """

    input_kind: str = "rhoz"
    n_samples: int = 6000
    n_centres: int = 700
    width_factor: float = 2.0
    ridge: float = 1e-12
    max_iterations: int = 30
    patience: int = 30
    lr_centres: float = 3e-2
    lr_log_widths: float = 1e-1
    train_clearance_m: float = 0.015
    eval_clearance_m: float = 0.02
    seed: int = 0


@dataclass
class TrainResult:
    """A trained module and its record.

    Attributes:
        network: the best (validation) network; ``centre_rad``: its output centre (3,).
        history_train_rms, history_val_rms: RMS [rad] per iteration (iteration 0 = least squares).
        best_iteration: the iteration of the kept parameters (the paper's "optimal iterations").
        test_rms_rad: RMS on the test split outside ``eval_clearance_m``.
        ls_only_test_rms_rad: the same for the least-squares start (no gradient steps).
        seconds: wall time of the training.
    """

    network: RBFNetwork
    centre_rad: np.ndarray
    history_train_rms: list[float] = field(default_factory=list)
    history_val_rms: list[float] = field(default_factory=list)
    best_iteration: int = 0
    test_rms_rad: float = float("nan")
    ls_only_test_rms_rad: float = float("nan")
    n_test: int = 0
    seconds: float = 0.0


@dataclass(frozen=True)
class BranchData:
    """Samples of one branch: inputs X, offsets Y, targets p and configurations q per split."""

    x: dict
    y: dict
    p: dict
    q: dict
    centre_rad: np.ndarray


def make_branch_data(geom: Geometry, branch: str, settings: TrainSettings,
                     rng: np.random.Generator) -> BranchData:
    """Sample the branch region, map through FK, split 70/15/15."""
    q = branch_region_samples(geom, branch, 3 * settings.n_samples, rng)
    p = wrist_position_closed_form(geom, q)
    keep = singular_clearance_m(geom, p) >= settings.train_clearance_m
    q, p = q[keep][: settings.n_samples], p[keep][: settings.n_samples]
    kind = settings.input_kind
    q_rel = q.copy()
    if kind == "rhoz":
        q_rel[:, 0] -= np.arctan2(p[:, 1], p[:, 0])
    centre = np.array([circular_centre(q_rel[:, j]) for j in range(3)])
    x, y = features(p, kind), to_offsets(q, p, centre, kind)
    n = len(q)
    cut = [int(0.70 * n), int(0.85 * n)]
    parts = dict(zip(("train", "val", "test"), np.split(rng.permutation(n), cut)))
    return BranchData({k: x[i] for k, i in parts.items()}, {k: y[i] for k, i in parts.items()},
                      {k: p[i] for k, i in parts.items()}, {k: q[i] for k, i in parts.items()},
                      centre)


def initial_network(x_train: np.ndarray, settings: TrainSettings, n_out: int = 3) -> RBFNetwork:
    """Centres on a grid over the normalised input box, kept where training data lies nearby."""
    lo, hi = x_train.min(axis=0), x_train.max(axis=0)
    offset, scale = 0.5 * (lo + hi), 0.5 * (hi - lo)
    z = (x_train - offset) / scale
    d = x_train.shape[1]
    from scipy.spatial import cKDTree  # training only: kept off the run path's imports

    tree = cKDTree(z)
    per_axis = max(3, int(np.floor(settings.n_centres ** (1.0 / d))))
    while True:  # grow the grid until enough of it lies on the (curved) data domain
        spacing = 2.0 / (per_axis - 1)
        grid = grid_centres(-np.ones(d), np.ones(d), per_axis)
        centres = grid[tree.query(grid)[0] <= 0.75 * spacing]
        if len(centres) >= settings.n_centres:
            break
        per_axis += 1
    log_b = np.full(len(centres), np.log(settings.width_factor * spacing))
    return RBFNetwork(centres, log_b, np.zeros((len(centres) + 1, n_out)), offset, scale, bias=True)


def solve_weights(h: np.ndarray, y: np.ndarray, ridge: float) -> np.ndarray:
    """Ridge least squares (HᵀH + λ·mean diag·I) W = HᵀY by Cholesky (lstsq if that fails).

    Conditioning at the defaults (LD branch, measured): cond(H) ≈ 5e8, cond(HᵀH) ≈ 3e17, beyond
    1/ε; the ridge (λ ≈ 5e-11) caps the solved matrix at ≈ 2e14, so a last-bit change of Y
    moves W by ~3e-3 (its entries reach ~200 and cancel) and H·W by ~5e-9 rad. A 100× ridge
    gives W ~25 but the same chaotic training and a ~10 % worse test RMS (docs/upper-layer.md).
    """
    from scipy import linalg  # training only: kept off the run path's imports

    gram = h.T @ h
    lam = ridge * float(np.mean(np.diag(gram)))
    gram[np.diag_indices_from(gram)] += lam
    try:
        return linalg.cho_solve(linalg.cho_factor(gram, lower=False, check_finite=False), h.T @ y,
                                check_finite=False)
    except linalg.LinAlgError:
        return np.linalg.lstsq(h, y, rcond=None)[0]


def joint_rms(net: RBFNetwork, data: BranchData, mask: np.ndarray, kind: str) -> float:
    """RMS [rad] of the wrapped joint-angle error of ``net`` on the masked test split."""
    p, q = data.p["test"][mask], data.q["test"][mask]
    q_hat = from_offsets(net.predict(data.x["test"][mask]), p, data.centre_rad, kind)
    return rms(wrap_angle(q_hat - q))


def train_module(geom: Geometry, branch: str, settings: TrainSettings = TrainSettings(),
                 on_iteration=None) -> TrainResult:
    """Train the RBF module of one branch (variable projection + Adam, early stopping).

    Args:
        geom: arm lengths.
        branch: "LU", "LD", "RU" or "RD".
        settings: training settings.
        on_iteration: called as ``on_iteration(iteration, train_rms, val_rms)``.
    """
    check_input_kind(settings.input_kind)
    start = time.perf_counter()
    rng = np.random.default_rng([settings.seed, BRANCHES.index(branch)])
    data = make_branch_data(geom, branch, settings, rng)
    xt, yt = data.x["train"], data.y["train"]
    net = initial_network(xt, settings, yt.shape[1])
    adam = {"c": [np.zeros_like(net.centres), np.zeros_like(net.centres)],
            "b": [np.zeros_like(net.log_widths), np.zeros_like(net.log_widths)]}
    result = TrainResult(net.copy(), data.centre_rad)
    best_val, wait = np.inf, 0
    test_mask = singular_clearance_m(geom, data.p["test"]) >= settings.eval_clearance_m
    for it in range(settings.max_iterations + 1):
        h = net.hidden(xt)
        net.weights = solve_weights(h, yt, settings.ridge)
        resid = yt - h @ net.weights
        train_rms = rms(resid)
        val_rms = rms(data.y["val"] - net.predict(data.x["val"]))
        result.history_train_rms.append(train_rms)
        result.history_val_rms.append(val_rms)
        if on_iteration is not None:
            on_iteration(it, train_rms, val_rms)
        if it == 0:
            result.ls_only_test_rms_rad = joint_rms(net, data, test_mask, settings.input_kind)
        if val_rms < best_val * (1 - 1e-4):
            best_val, wait = val_rms, 0
            result.network, result.best_iteration = net.copy(), it
        else:
            wait += 1
            if wait >= settings.patience:
                break
        if it == settings.max_iterations:
            break
        _, g_c, g_b = net.gradients(xt, resid, h=h)
        net.centres = net.centres - _adam(adam["c"], g_c, settings.lr_centres, it + 1)
        net.log_widths = net.log_widths - _adam(adam["b"], g_b, settings.lr_log_widths, it + 1)
    best = result.network
    result.test_rms_rad = joint_rms(best, data, test_mask, settings.input_kind)
    result.n_test = int(test_mask.sum())
    best.meta.update(branch=branch, input_kind=settings.input_kind)
    result.seconds = time.perf_counter() - start
    return result


def _adam(state: list, grad: np.ndarray, lr: float, t: int, b1: float = 0.9,
          b2: float = 0.999, eps: float = 1e-12) -> np.ndarray:
    """One Adam step (updates the moment estimates in ``state``); returns the parameter change."""
    state[0] = b1 * state[0] + (1 - b1) * grad
    state[1] = b2 * state[1] + (1 - b2) * grad * grad
    m_hat, v_hat = state[0] / (1 - b1**t), state[1] / (1 - b2**t)
    return lr * m_hat / (np.sqrt(v_hat) + eps)


PAPER_TABLE4 = {"LD": (8.4958e-11, 597), "LU": (5.1462e-11, 663), "RD": (7.1697e-11, 309),
                "RU": (6.7838e-11, 341)}
"""The paper's Table 4: branch → (test RMS [rad], optimal iterations)."""


def train_rbf_ik(arm, settings: TrainSettings = TrainSettings(), branches=("LD", "LU", "RD", "RU"),
                 on_iteration=None):
    """Train one module per branch; returns (``RBFIK``, {branch: TrainResult}).

    Args:
        arm: the :class:`~ama_pin.model.robot.Arm` (its geometry and description hash).
        settings: settings shared by the modules.
        branches: which modules to train.
        on_iteration: called as ``on_iteration(branch, iteration, train_rms, val_rms)``.

    BLAS runs single-threaded throughout (the gradient steps are sensitive to summation order,
    so the networks then depend only on the arguments): scipy — imported here, off the run
    path — is loaded first, so that its own OpenBLAS is among the libraries limited.
    """
    import scipy.linalg  # noqa: F401
    import scipy.spatial  # noqa: F401

    results = {}
    with limit_blas_threads(1):
        for b in branches:
            cb = (lambda it, tr, va, b=b: on_iteration(b, it, tr, va)) if on_iteration else None
            results[b] = train_module(arm.geometry, b, settings, cb)
    meta = {"kinematics_sha256": kinematics_sha256(arm.description),
            "description_sha256": arm.description.sha256,
            "settings": asdict(settings),
            "table4": {b: table4_row(b, r) for b, r in results.items()}}
    ik = RBFIK({b: r.network for b, r in results.items()},
               {b: r.centre_rad for b, r in results.items()}, settings.input_kind, meta)
    return ik, results


def table4_row(branch: str, result: TrainResult) -> dict:
    """One row of Table 4: ours beside the paper's."""
    paper_rms, paper_it = PAPER_TABLE4[branch]
    return {"branch": branch, "iterations": result.best_iteration,
            "iterations_run": len(result.history_val_rms) - 1,
            "test_rms_rad": result.test_rms_rad, "ls_start_test_rms_rad": result.ls_only_test_rms_rad,
            "n_centres": result.network.n_centres, "n_test": result.n_test,
            "seconds": result.seconds, "paper_test_rms_rad": paper_rms, "paper_iterations": paper_it}
