"""IK refinement: Newton steps on the closed-form FK from initial guesses, vectorised.

This is the paper's "online precision enhancement" of a network's guess, and the one Newton
refiner of the package: a single target is the batch of one. The FK and Jacobian terms come from
``ama_pin.model.kinematics`` (:func:`~ama_pin.model.kinematics.arm_plane_terms`).

The guesses run as contiguous rows (3, N), in column chunks. The step is solved in closed form:
rotating the error by −θ1 turns the Jacobian into [[−d3, ∂r/∂θ2, ∂r/∂θ3], [r, 0, 0],
[0, ∂z/∂θ2, ∂z/∂θ3]] (exactly J, re-expressed), i.e. one division and a 2 × 2 solve; with
damping, the Levenberg system of that matrix (the same as J's: the rotation is orthogonal).

:class:`RefineSettings` chooses between two uses:

- the general one (default): every step only on the entries still above the tolerance, and a
  step that would change the branch label (cross β = 0 or γ = 0, or not be finite) is halved
  until it does not, so the result stays in the branch of the guess;
- the speed path (``unchecked_iterations`` > 0, ``keep_branch=False``): the first steps on every
  entry, without looking at the residual; sin/cos are evaluated once, at the guess, and carried
  through these (small) steps by angle addition. The caller checks the branch afterwards.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ama_pin.core.errors import ConfigError
from ama_pin.model.kinematics import (Geometry, arm_plane_terms, beta, gamma, joint_trig,
                                      wrist_from_arm_plane)

_CHUNK = 8192
"""Configurations per chunk: the temporaries stay small (no page faults), ~20 % faster."""

SMALL_STEP_RAD = 1e-3
"""Below this a step's sine and cosine come from their Taylor series (errors < 1e-17)."""

_MAX_HALVINGS = 30


@dataclass(frozen=True)
class RefineSettings:
    """Newton iteration settings.

    Attributes:
        max_iterations: Newton steps at most.
        tolerance_m: stop when every residual |p(q) − p*| is below this [m].
        damping: Levenberg damping λ² added to JᵀJ relative to its scale (0 = pure Newton).
        unchecked_iterations: the first steps, taken on every entry without looking at its
            residual (their trigonometry carried by angle addition); the residual returned
            after only such steps is that of the carried trigonometry (within ~1e-15 m).
        keep_branch: halve the steps that would change the branch label or are not finite.
    """

    max_iterations: int = 8
    tolerance_m: float = 1e-13
    damping: float = 0.0
    unchecked_iterations: int = 0
    keep_branch: bool = True

    def __post_init__(self):
        if not 0 <= self.unchecked_iterations <= self.max_iterations:
            raise ConfigError("unchecked_iterations", f"expected 0 ≤ unchecked_iterations ≤ "
                              f"max_iterations = {self.max_iterations}, got "
                              f"{self.unchecked_iterations}", "argument")


def refine_closed_form(geom: Geometry, q0_rad: np.ndarray, p_target_m: np.ndarray,
                       settings: RefineSettings = RefineSettings()) -> tuple[np.ndarray, np.ndarray]:
    """Refine guesses q0 (N, 3) or (3,) [rad] towards targets (N, 3) or (3,) [m].

    Returns:
        (q (N, 3) [rad], residual (N,) [m]); q in the branch of q0 if ``settings.keep_branch``.
        Unreachable targets may give NaN.
    """
    q = np.array(np.atleast_2d(np.asarray(q0_rad, dtype=float)).T, order="C")
    target = np.ascontiguousarray(np.atleast_2d(np.asarray(p_target_m, dtype=float)).T)
    res = np.empty(q.shape[1])
    with np.errstate(all="ignore"):  # singular or unreachable entries → inf/NaN, not warnings
        for a in range(0, q.shape[1], _CHUNK):
            b = a + _CHUNK
            res[a:b] = _iterate(geom, q[:, a:b], target[:, a:b], settings)
    return q.T, res


def _iterate(geom: Geometry, q: np.ndarray, target: np.ndarray, s: RefineSettings) -> np.ndarray:
    """The Newton iteration in place on rows q, target (3, M); returns the residuals (M,) [m]."""
    signs0 = _signs(geom, q) if s.keep_branch else None
    trig = joint_trig(q.T)
    for _ in range(s.unchecked_iterations):
        dq = _step(geom, target, trig, s.damping)
        if signs0 is not None:
            dq = _inside_branch(geom, q, dq, signs0)
        q += dq
        trig = _advance(trig, q, dq)
    res = residual_norm(geom, target, trig)
    for _ in range(s.max_iterations - s.unchecked_iterations):
        idx = np.flatnonzero(res > s.tolerance_m)
        if idx.size == 0:
            break
        qi, ti = q[:, idx], target[:, idx]
        dq = _step(geom, ti, joint_trig(qi.T), s.damping)
        if signs0 is not None:
            dq = _inside_branch(geom, qi, dq, signs0[:, idx])
        qi += dq
        q[:, idx] = qi
        res[idx] = residual_norm(geom, ti, joint_trig(qi.T))
    return res


def position_error(geom: Geometry, target, trig) -> tuple:
    """Position error p* − p(q) as (ex, ey, ez) [m] and the terms (r, pz, ∂r/∂θ3, ∂pz/∂θ3).

    ``target`` is (p*x, p*y, p*z) and ``trig`` :func:`~ama_pin.model.kinematics.joint_trig`'s
    six terms, arrays (M,) or floats (the compiled batch, :mod:`ama_pin.planning.ik._batch_src`,
    calls it on floats)."""
    terms = arm_plane_terms(geom, trig)
    px, py, pz = wrist_from_arm_plane(geom, trig, terms[0], terms[1])
    return (target[0] - px, target[1] - py, target[2] - pz, *terms)


def residual_norm(geom: Geometry, target, trig):
    """|p* − p(q)| [m] (arrays (M,) or floats, as :func:`position_error`)."""
    ex, ey, ez = position_error(geom, target, trig)[:3]
    return np.sqrt(ex * ex + ey * ey + ez * ez)


def newton_step(geom: Geometry, target, trig) -> tuple:
    """The Newton step J⁻¹ (p* − p(q)) as (Δθ1, Δθ2, Δθ3) [rad], solved in the rotated frame
    (module docstring); arrays (M,) or floats, as :func:`position_error`."""
    c1, s1 = trig[0], trig[1]
    ex, ey, ez, r, pz, dr3, dz3 = position_error(geom, target, trig)
    e_par, e_perp = c1 * ex + s1 * ey, c1 * ey - s1 * ex
    dq1 = e_perp / r                  # ∂r/∂θ2 = pz, ∂z/∂θ2 = −r
    b1 = e_par + geom.d3 * dq1
    inv_det = 1.0 / (pz * dz3 + r * dr3)
    return dq1, (dz3 * b1 - dr3 * ez) * inv_det, (pz * ez + r * b1) * inv_det


def _step(geom: Geometry, target: np.ndarray, trig: list[np.ndarray], damping: float) -> np.ndarray:
    """The Newton step (3, M) [rad] (:func:`newton_step`), or, with ``damping`` > 0, the
    Levenberg step (JᵀJ + λ² tr(JᵀJ)/3 I)⁻¹ Jᵀ (p* − p(q))."""
    if damping > 0.0:
        c1, s1 = trig[0], trig[1]
        ex, ey, ez, r, pz, dr3, dz3 = position_error(geom, target, trig)
        e_par, e_perp = c1 * ex + s1 * ey, c1 * ey - s1 * ex
        return _damped_step(geom, (e_par, e_perp, ez), r, pz, dr3, dz3, damping)
    return np.stack(newton_step(geom, target, trig))


def _damped_step(geom: Geometry, err: tuple, r: np.ndarray, pz: np.ndarray, dr3: np.ndarray,
                 dz3: np.ndarray, damping: float) -> np.ndarray:
    zero = np.zeros_like(r)
    jac = np.stack([np.stack([np.full_like(r, -geom.d3), pz, dr3], axis=-1),
                    np.stack([r, zero, zero], axis=-1),
                    np.stack([zero, -r, dz3], axis=-1)], axis=-2)          # (M, 3, 3)
    jt = np.swapaxes(jac, -1, -2)
    jtj = jt @ jac
    scale = np.trace(jtj, axis1=-2, axis2=-1)[..., None, None] / 3.0
    rhs = jt @ np.stack(err, axis=-1)[..., None]
    return np.linalg.solve(jtj + damping * scale * np.eye(3), rhs)[..., 0].T


def _signs(geom: Geometry, q: np.ndarray) -> np.ndarray:
    """(sign β, sign γ) (2, M) of rows q (3, M): the branch label."""
    return np.stack([np.sign(beta(geom, q.T)), np.sign(gamma(geom, q.T))])


def _inside_branch(geom: Geometry, q: np.ndarray, dq: np.ndarray, signs0: np.ndarray) -> np.ndarray:
    """``dq`` with non-finite entries zeroed and halved where q + dq leaves the branch ``signs0``."""
    dq = np.where(np.isfinite(dq), dq, 0.0)
    for _ in range(_MAX_HALVINGS):
        out = np.any(_signs(geom, q + dq) != signs0, axis=0)
        if not np.any(out):
            break
        dq[:, out] *= 0.5
    return dq


def _advance(trig: list[np.ndarray], q: np.ndarray, dq: np.ndarray) -> list[np.ndarray]:
    """The trigonometry of q (already advanced by dq) from that of q − dq (:func:`advance_trig`);
    entries with a step above :data:`SMALL_STEP_RAD` are recomputed exactly."""
    out = list(advance_trig(trig, dq[0], dq[1], dq[2]))
    big = np.flatnonzero((np.abs(dq[0]) > SMALL_STEP_RAD) | (np.abs(dq[1]) > SMALL_STEP_RAD)
                         | (np.abs(dq[1] + dq[2]) > SMALL_STEP_RAD))
    if big.size:
        for arr, exact in zip(out, joint_trig(q[:, big].T)):
            arr[big] = exact
    return out


def advance_trig(trig, dq1, dq2, dq3) -> tuple:
    """The six terms of :func:`~ama_pin.model.kinematics.joint_trig` at q + Δq from those at q,
    without sin/cos (arrays (M,) or floats; the compiled batch calls it on floats).

    cos(θ + δ) = c cos δ − s sin δ, sin(θ + δ) = s cos δ + c sin δ with cos δ = 1 − δ²/2 + δ⁴/24
    and sin δ = δ − δ³/6 (truncation < 1.4e-21 and 8.4e-18 for |δ| ≤ 1e-3; larger steps are the
    caller's to recompute), for δ = Δθ1, Δθ2 and Δθ2 + Δθ3.
    """
    c1, s1 = _rotate(trig[0], trig[1], dq1)
    c2, s2 = _rotate(trig[2], trig[3], dq2)
    c23, s23 = _rotate(trig[4], trig[5], dq2 + dq3)
    return c1, s1, c2, s2, c23, s23


def _rotate(c, s, d):
    """(cos(θ + δ), sin(θ + δ)) from c = cos θ, s = sin θ and a small δ [rad] (Taylor of δ)."""
    d2 = d * d
    cd = 1.0 - d2 * (0.5 - d2 * (1.0 / 24.0))
    sd = d * (1.0 - d2 * (1.0 / 6.0))
    return c * cd - s * sd, s * cd + c * sd
