"""IK refinement: damped Newton steps on the FK from an initial guess, staying inside a branch.

This is the paper's "online precision enhancement" of a network's guess. The batch version runs
on the vectorised closed-form FK and Jacobian (``ama_pin.planning.ik.jacobian``, cross-checked
against Pinocchio in the tests); :func:`refine_pinocchio` runs the same iteration on the
Pinocchio model of an :class:`~ama_pin.model.robot.Arm` for single targets.

A step that would change the branch label (cross β = 0 or γ = 0) is halved until it does not,
so the result stays in the branch of the guess.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ama_pin.model.kinematics import Geometry, beta, gamma, wrist_position_closed_form
from ama_pin.planning.ik.jacobian import jacobian_closed_form


@dataclass(frozen=True)
class RefineSettings:
    """Newton iteration settings.

    Attributes:
        max_iterations: Newton steps at most.
        tolerance_m: stop when every residual |p(q) − p*| is below this [m].
        damping: Levenberg damping λ² added to JᵀJ relative to its scale (0 = pure Newton).
    """

    max_iterations: int = 8
    tolerance_m: float = 1e-13
    damping: float = 0.0


def _signs(geom: Geometry, q: np.ndarray) -> np.ndarray:
    return np.stack([np.sign(beta(geom, q)), np.sign(gamma(geom, q))], axis=-1)


def _step(jac: np.ndarray, err: np.ndarray, damping: float) -> np.ndarray:
    if damping <= 0.0:
        return np.linalg.solve(jac, err[..., None])[..., 0]
    jt = np.swapaxes(jac, -1, -2)
    jtj = jt @ jac
    scale = np.trace(jtj, axis1=-2, axis2=-1)[..., None, None] / 3.0
    return np.linalg.solve(jtj + damping * scale * np.eye(3), (jt @ err[..., None]))[..., 0]


def refine_closed_form(geom: Geometry, q0_rad: np.ndarray, p_target_m: np.ndarray,
                       settings: RefineSettings = RefineSettings()) -> tuple[np.ndarray, np.ndarray]:
    """Refine guesses q0 (N, 3) [rad] towards targets (N, 3) [m] on the closed-form FK.

    Returns:
        (q (N, 3) [rad], residual (N,) [m]) with q in the branch of q0.
    """
    q = np.array(np.atleast_2d(q0_rad), dtype=float)
    target = np.atleast_2d(np.asarray(p_target_m, dtype=float))
    signs0 = _signs(geom, q)
    err = target - wrist_position_closed_form(geom, q)
    res = np.linalg.norm(err, axis=1)
    for _ in range(settings.max_iterations):
        active = res > settings.tolerance_m
        if not np.any(active):
            break
        qa, ea = q[active], err[active]
        with np.errstate(all="ignore"):
            dq = _step(jacobian_closed_form(geom, qa), ea, settings.damping)
        dq = np.where(np.isfinite(dq), dq, 0.0)
        q_new = qa + dq
        for _half in range(30):  # halve steps that leave the branch
            out = np.any(_signs(geom, q_new) != signs0[active], axis=1)
            if not np.any(out):
                break
            dq[out] *= 0.5
            q_new = qa + dq
        q[active] = q_new
        err = target - wrist_position_closed_form(geom, q)
        res = np.linalg.norm(err, axis=1)
    return q, res


def refine_pinocchio(arm, q0_rad: np.ndarray, p_target_m: np.ndarray,
                     settings: RefineSettings = RefineSettings()) -> tuple[np.ndarray, float]:
    """The same Newton iteration on the Pinocchio FK/Jacobian of ``arm`` for one target.

    Returns:
        (q (3,) [rad], residual [m]).
    """
    from ama_pin.model.kinematics import position_jacobian, wrist_position

    data = arm.model.createData()
    geom = arm.geometry
    q = np.array(q0_rad, dtype=float)
    target = np.asarray(p_target_m, dtype=float)
    signs0 = _signs(geom, q)
    err = target - wrist_position(arm, q, data)
    for _ in range(settings.max_iterations):
        if np.linalg.norm(err) <= settings.tolerance_m:
            break
        dq = _step(position_jacobian(arm, q, data), err, settings.damping)
        for _half in range(30):
            if np.all(_signs(geom, q + dq) == signs0):
                break
            dq = 0.5 * dq
        q = q + dq
        err = target - wrist_position(arm, q, data)
    return q, float(np.linalg.norm(err))
