"""Batched IK on all four branches at once: RBF guesses + a fixed number of Newton steps.

The speed path of the multi-module IK: the (ρ, z) features are computed once for every branch,
each module is evaluated densely on the whole batch, and the Newton steps run on the N × 4
stack with the closed-form FK and Jacobian sharing their trigonometry and an explicit 3 × 3
inverse (adjugate / determinant). ``ama_pin.planning.refine`` is the general (branch-guarded)
refinement; this one checks the branch afterwards instead of during the steps.
"""

from __future__ import annotations

import numpy as np

from ama_pin.model.kinematics import Geometry, branch_of
from ama_pin.planning.ik_features import features, from_offsets


def fk_and_jacobian(geom: Geometry, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form wrist position (M, 3) and Jacobian (M, 3, 3) of configurations (M, 3)."""
    t1, t2, t23 = q[:, 0], q[:, 1], q[:, 1] + q[:, 2]
    c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
    c23, s23 = np.cos(t23), np.sin(t23)
    r = geom.a2 * c2 + geom.a3 * c23 - geom.d4 * s23
    pz = -geom.a3 * s23 - geom.a2 * s2 - geom.d4 * c23
    p = np.column_stack([c1 * r - geom.d3 * s1, s1 * r + geom.d3 * c1, pz])
    dr3 = pz + geom.a2 * s2
    jac = np.empty((len(q), 3, 3))
    jac[:, 0, 0] = -s1 * r - geom.d3 * c1
    jac[:, 1, 0] = c1 * r - geom.d3 * s1
    jac[:, 2, 0] = 0.0
    jac[:, 0, 1], jac[:, 1, 1], jac[:, 2, 1] = c1 * pz, s1 * pz, -r
    jac[:, 0, 2], jac[:, 1, 2], jac[:, 2, 2] = c1 * dr3, s1 * dr3, geom.a2 * c2 - r
    return p, jac


def solve3(jac: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x = J⁻¹ b for stacks (M, 3, 3), (M, 3), by Cramer's rule (no LAPACK call per matrix)."""
    c0 = np.cross(jac[:, :, 1], jac[:, :, 2])
    c1 = np.cross(jac[:, :, 2], jac[:, :, 0])
    c2 = np.cross(jac[:, :, 0], jac[:, :, 1])
    det = np.einsum("ij,ij->i", jac[:, :, 0], c0)
    return np.column_stack([np.einsum("ij,ij->i", c0, b), np.einsum("ij,ij->i", c1, b),
                            np.einsum("ij,ij->i", c2, b)]) / det[:, None]


def newton_batch(geom: Geometry, q0: np.ndarray, p_target: np.ndarray, iterations: int = 2,
                 tolerance_m: float = 1e-13, extra_iterations: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Newton steps for stacks (M, 3): ``iterations`` on all, then up to ``extra_iterations`` on
    the entries whose residual is still above ``tolerance_m``. Returns (q, residual (M,) [m])."""
    q = np.array(q0, dtype=float)
    for _ in range(iterations):
        p, jac = fk_and_jacobian(geom, q)
        q += solve3(jac, p_target - p)
    p, _ = fk_and_jacobian(geom, q)
    res = np.linalg.norm(p - p_target, axis=1)
    for _ in range(extra_iterations):
        idx = np.flatnonzero(res > tolerance_m)
        if idx.size == 0:
            break
        p, jac = fk_and_jacobian(geom, q[idx])
        q[idx] += solve3(jac, p_target[idx] - p)
        res[idx] = np.linalg.norm(fk_and_jacobian(geom, q[idx])[0] - p_target[idx], axis=1)
    return q, res


def solve_all_branches(ik, geom: Geometry, p_m: np.ndarray, iterations: int = 2,
                       branches=("LU", "LD", "RU", "RD")) -> tuple[np.ndarray, np.ndarray]:
    """RBF + Newton IK of targets (N, 3) on every branch → (q (N, B, 3), residual (N, B) [m])."""
    p = np.atleast_2d(np.asarray(p_m, dtype=float))
    x = features(p, ik.input_kind)
    guesses = [from_offsets(ik.modules[b].predict_batched(x), p, ik.centres_rad[b],
                            ik.input_kind) for b in branches]
    q0 = np.concatenate(guesses)
    q, res = newton_batch(geom, q0, np.tile(p, (len(branches), 1)), iterations)
    n = len(p)
    return (q.reshape(len(branches), n, 3).transpose(1, 0, 2),
            res.reshape(len(branches), n).T)


def branches_preserved(geom: Geometry, q: np.ndarray, branches=("LU", "LD", "RU", "RD")) -> np.ndarray:
    """(N, B) bool: the solution in column b carries label b."""
    labels = np.asarray(branch_of(geom, q.reshape(-1, 3))).reshape(q.shape[:2])
    return labels == np.array(branches)[None, :]
