"""Vectorised closed-form position Jacobian J(q) and drift J̇(q, q̇)·q̇ of the wrist centre.

With r = γ = a2 c2 + a3 c23 − d4 s23 and pz = −a3 s23 − a2 s2 − d4 c23:

    ∂r/∂θ2 = pz,   ∂r/∂θ3 = pz + a2 s2,   ∂pz/∂θ2 = −r,   ∂pz/∂θ3 = −(r − a2 c2)

    J = [[−s1 r − d3 c1,  c1 ∂r/∂θ2,  c1 ∂r/∂θ3],
         [ c1 r − d3 s1,  s1 ∂r/∂θ2,  s1 ∂r/∂θ3],
         [ 0,             ∂pz/∂θ2,    ∂pz/∂θ3  ]]

Pinocchio (``ama_pin.model.kinematics.position_jacobian``) is the reference; the tests compare.
"""

from __future__ import annotations

import numpy as np

from ama_pin.model.kinematics import Geometry


def jacobian_closed_form(geom: Geometry, q: np.ndarray) -> np.ndarray:
    """∂p/∂q (..., 3, 3) [m/rad] for configurations q (..., 3) [rad]."""
    q = np.asarray(q, dtype=float)
    t1, t2, t23 = q[..., 0], q[..., 1], q[..., 1] + q[..., 2]
    c1, s1, c2, s2 = np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2)
    c23, s23 = np.cos(t23), np.sin(t23)
    r = geom.a2 * c2 + geom.a3 * c23 - geom.d4 * s23
    pz = -geom.a3 * s23 - geom.a2 * s2 - geom.d4 * c23
    dr3 = pz + geom.a2 * s2
    dz3 = -(r - geom.a2 * c2)
    zero = np.zeros_like(r)
    rows = [np.stack([-s1 * r - geom.d3 * c1, c1 * pz, c1 * dr3], axis=-1),
            np.stack([c1 * r - geom.d3 * s1, s1 * pz, s1 * dr3], axis=-1),
            np.stack([zero, -r, dz3], axis=-1)]
    return np.stack(rows, axis=-2)


def jacobian_drift(geom: Geometry, q: np.ndarray, dq: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    """J̇ q̇ (..., 3) [m/s²], by a central difference of J along q̇ (exact to O(eps²)).

    J̇ = Σ_k ∂J/∂q_k q̇_k = d/dε J(q + ε q̇) at ε = 0.
    """
    q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
    j_dot = (jacobian_closed_form(geom, q + eps * dq) - jacobian_closed_form(geom, q - eps * dq)) / (2 * eps)
    return np.einsum("...ij,...j->...i", j_dot, dq)
