"""Kinematics of the positioning arm: wrist centre, Jacobian, β, γ, det J, branch.

Closed forms (Craig's PUMA 560, docs/model.md) are vectorised over configurations and written
once, in :func:`arm_plane_terms` (FK and Jacobian) and :func:`wrist_from_arm_plane`; the
Pinocchio versions take an :class:`~ama_pin.model.robot.Arm`. The tests check one against the other.

Branch convention (docs/model.md): reading the paper's Table 3 with regions ①…⑨ numbered row by
row over the (θ2, θ3) plane (rows = the three θ3 bands cut by β = 0, columns cut by γ = 0):
⑤ (β > 0, γ > 0) is RD, ④⑥ (β > 0, γ < 0) LU, ②⑧ (β < 0, γ > 0) RU, the corners (β < 0, γ < 0)
LD. Hence the label is ``("R" if γ > 0 else "L") + ("D" if β·γ > 0 else "U")``: sign γ tells the
shoulder side; the elbow flag flips with the shoulder side, as for the PUMA's lefty/righty arm.

Geometric meaning (z-up base frame, tested in tests/model/test_kinematics.py): "R" ⇔ the wrist
centre lies in front of the shoulder along x1 (γ is its signed reach in the arm plane); "D" ⇔ the
elbow lies above the shoulder–wrist chord. Both read naturally ("right arm, elbow down") with z
pointing down, i.e. for the arm seen hanging beneath the drone.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

if TYPE_CHECKING:
    from ama_pin.model.robot import Arm

BRANCHES = ("LU", "LD", "RU", "RD")


@dataclass(frozen=True)
class Geometry:
    """The PUMA-560 positioning-arm lengths [m] (MDH: a2 = a_2, a3 = a_3, d3 = d_3, d4 = d_4)."""

    a2: float
    a3: float
    d3: float
    d4: float

    @property
    def reach_max_m(self) -> float:
        """|p| of the wrist centre at the fully stretched elbow (β = 0, outer sphere) [m]."""
        return self.radius_at_beta_zero()[1]

    @property
    def reach_min_m(self) -> float:
        """|p| at the fully folded elbow (β = 0, inner sphere) [m]."""
        return self.radius_at_beta_zero()[0]

    def radius_at_beta_zero(self) -> tuple[float, float]:
        """(inner, outer) |p| of the two β = 0 spheres [m]."""
        r = np.hypot(self.a3, self.d4)
        # |p|² = a2² + a3² + d3² + d4² + 2 a2 (a3 c3 − d4 s3); at β = 0, a3 c3 − d4 s3 = ∓R
        inner = np.sqrt(self.a2**2 + r**2 + self.d3**2 - 2 * self.a2 * r)
        outer = np.sqrt(self.a2**2 + r**2 + self.d3**2 + 2 * self.a2 * r)
        return float(inner), float(outer)


def joint_trig(q: np.ndarray) -> list[np.ndarray]:
    """[c1, s1, c2, s2, c23, s23] of configurations q (..., 3) [rad] (c23 = cos(θ2 + θ3))."""
    q = np.asarray(q, dtype=float)
    t1, t2, t23 = q[..., 0], q[..., 1], q[..., 1] + q[..., 2]
    return [np.cos(t1), np.sin(t1), np.cos(t2), np.sin(t2), np.cos(t23), np.sin(t23)]


def arm_plane_terms(geom: Geometry, trig: list[np.ndarray]) -> tuple[np.ndarray, ...]:
    """The wrist centre in the arm plane and its elbow derivatives, from :func:`joint_trig`.

    The one home of the closed-form FK and Jacobian (docs/model.md):

        r  = a2 c2 + a3 c23 − d4 s23 (= γ),   pz = −a3 s23 − a2 s2 − d4 c23,
        ∂r/∂θ2 = pz,   ∂r/∂θ3 = pz + a2 s2,   ∂pz/∂θ2 = −r,   ∂pz/∂θ3 = a2 c2 − r.

    Returns:
        (r [m], pz [m], ∂r/∂θ3 [m/rad], ∂pz/∂θ3 [m/rad]).
    """
    _c1, _s1, c2, s2, c23, s23 = trig
    r = geom.a2 * c2 + geom.a3 * c23 - geom.d4 * s23
    pz = -geom.a3 * s23 - geom.a2 * s2 - geom.d4 * c23
    return r, pz, pz + geom.a2 * s2, geom.a2 * c2 - r


def wrist_from_arm_plane(geom: Geometry, trig: list[np.ndarray], r: np.ndarray,
                         pz: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(px, py, pz) [m]: the arm-plane point (r, pz) turned by θ1, offset by d3 along y1."""
    c1, s1 = trig[0], trig[1]
    return c1 * r - geom.d3 * s1, s1 * r + geom.d3 * c1, pz


def wrist_position_closed_form(geom: Geometry, q: np.ndarray) -> np.ndarray:
    """Wrist-centre position [m] from the paper's closed form; q (..., 3) [rad] → (..., 3)."""
    trig = joint_trig(q)
    r, pz, _dr3, _dz3 = arm_plane_terms(geom, trig)
    return np.stack(wrist_from_arm_plane(geom, trig, r, pz), axis=-1)


def position_jacobian_closed_form(geom: Geometry, q: np.ndarray) -> np.ndarray:
    """∂p/∂q (..., 3, 3) [m/rad] of the wrist centre for configurations q (..., 3) [rad].

        J = [[−s1 r − d3 c1,  c1 ∂r/∂θ2,  c1 ∂r/∂θ3],
             [ c1 r − d3 s1,  s1 ∂r/∂θ2,  s1 ∂r/∂θ3],
             [ 0,             ∂pz/∂θ2,    ∂pz/∂θ3  ]]

    (terms of :func:`arm_plane_terms`); :func:`position_jacobian` (Pinocchio) is the reference.
    """
    trig = joint_trig(q)
    c1, s1 = trig[0], trig[1]
    r, pz, dr3, dz3 = arm_plane_terms(geom, trig)
    rows = [np.stack([-s1 * r - geom.d3 * c1, c1 * pz, c1 * dr3], axis=-1),
            np.stack([c1 * r - geom.d3 * s1, s1 * pz, s1 * dr3], axis=-1),
            np.stack([np.zeros_like(r), -r, dz3], axis=-1)]
    return np.stack(rows, axis=-2)


def position_jacobian_drift_closed_form(geom: Geometry, q: np.ndarray, dq: np.ndarray,
                                        eps: float = 1e-6) -> np.ndarray:
    """J̇ q̇ (..., 3) [m/s²] at q [rad], q̇ [rad/s], by a central difference of J along q̇.

    J̇ = Σ_k ∂J/∂q_k q̇_k = d/dε J(q + ε q̇) at ε = 0 (exact to O(eps²)).
    """
    q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
    j_dot = (position_jacobian_closed_form(geom, q + eps * dq)
             - position_jacobian_closed_form(geom, q - eps * dq)) / (2 * eps)
    return np.einsum("...ij,...j->...i", j_dot, dq)


def beta(geom: Geometry, q: np.ndarray) -> np.ndarray:
    """β = d4·c3 + a3·s3 (zero at the boundary singularity); q (..., 3) [rad]."""
    t3 = np.asarray(q, dtype=float)[..., 2]
    return geom.d4 * np.cos(t3) + geom.a3 * np.sin(t3)


def gamma(geom: Geometry, q: np.ndarray) -> np.ndarray:
    """γ = a2·c2 + a3·c23 − d4·s23 = r (zero at the shoulder singularity) [m]; q (..., 3) [rad]."""
    return arm_plane_terms(geom, joint_trig(q))[0]


def det_j_closed_form(geom: Geometry, q: np.ndarray) -> np.ndarray:
    """det J = a2·β·γ [m³] of the 3×3 position Jacobian."""
    return geom.a2 * beta(geom, q) * gamma(geom, q)


def branch_of(geom: Geometry, q: np.ndarray) -> np.ndarray | str:
    """Branch label(s) "LU" / "LD" / "RU" / "RD" of configuration(s) q (..., 3) [rad]."""
    b, g = beta(geom, q), gamma(geom, q)
    labels = np.where(g > 0, np.where(b > 0, "RD", "RU"), np.where(b > 0, "LU", "LD"))
    return str(labels) if labels.ndim == 0 else labels


def wrist_position(arm: "Arm", q: np.ndarray, data: pin.Data | None = None) -> np.ndarray:
    """Wrist-centre position in the base frame [m] by Pinocchio FK; q (3,) [rad]."""
    data = data if data is not None else arm.data
    pin.forwardKinematics(arm.model, data, np.asarray(q, dtype=float))
    return pin.updateFramePlacement(arm.model, data, arm.wrist_frame_id).translation.copy()


def position_jacobian(arm: "Arm", q: np.ndarray, data: pin.Data | None = None) -> np.ndarray:
    """3×3 Jacobian of the wrist-centre position w.r.t. q [m/rad], by Pinocchio."""
    data = data if data is not None else arm.data
    jac = pin.computeFrameJacobian(arm.model, data, np.asarray(q, dtype=float), arm.wrist_frame_id,
                                   pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
    return jac[:3, :].copy()
