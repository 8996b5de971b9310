"""Joint-space dynamics M(q) q̈ + C(q, q̇) q̇ + G(q) = τ: one interface, two implementations.

- :class:`FullDynamics` — the rigid-body model of the URDF through Pinocchio
  (CRBA, RNEA / nonLinearEffects, computeGeneralizedGravity, computeCoriolisMatrix, ABA).
- :class:`NominalDynamics` — the paper's simplified Lagrangian (Eq. 8): constant diagonal inertia,
  no Coriolis/centrifugal coupling, one pendulum gravity term per joint.

- :class:`VerticalNominalDynamics` — the same model in the paper's own angle convention: each
  lump's angle from the upward vertical (h_i = a_i cos φ_i), φ mapped from the joint angles.

Controllers take any of them through the :class:`Dynamics` protocol.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import pinocchio as pin

from ama_pin.model.description import ArmDescription
from ama_pin.model.urdf_writer import combine_inertials, joint_origins, rot_z


@runtime_checkable
class Dynamics(Protocol):
    """Joint-space dynamics of the 3-DOF arm; q [rad], q̇ [rad/s], q̈ [rad/s²], τ [N·m]."""

    name: str

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) (3, 3) [kg·m²]."""

    def nonlinear_effects(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """C(q, q̇) q̇ + G(q) (3,) [N·m]."""

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q) (3,) [N·m]."""

    def coriolis_matrix(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """C(q, q̇) (3, 3) [N·m·s/rad], with Ṁ − 2C skew-symmetric."""

    def forward_dynamics(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """q̈ = M⁻¹ (τ − C q̇ − G) (3,) [rad/s²]."""

    def inverse_dynamics(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """τ = M q̈ + C q̇ + G (3,) [N·m]."""


class FullDynamics:
    """Rigid-body dynamics of a Pinocchio model (not copied: do not change it afterwards).

    Args:
        model: a fixed-base Pinocchio model (e.g. ``Arm.model`` or ``Arm.with_payload(...)``).
        name: label for logs.
    """

    def __init__(self, model: pin.Model, name: str = "full"):
        self.model = model
        self.data = model.createData()  # created once: every method reuses it (MPC at 100 Hz)
        self.name = name
        # CRBA computes the upper triangle; Pinocchio ≥ 3's binding mirrors it, older ones do not.
        probe = pin.crba(model, self.data, pin.randomConfiguration(model, -np.ones(model.nq),
                                                                   np.ones(model.nq)))
        self._lower = np.tril_indices(model.nv, -1) if not np.array_equal(probe, probe.T) else None

    def mass_matrix(self, q):
        m = pin.crba(self.model, self.data, np.asarray(q, float)).copy()
        if self._lower is not None:
            m[self._lower] = m.T[self._lower]
        return m

    def nonlinear_effects(self, q, dq):
        return pin.nonLinearEffects(self.model, self.data, np.asarray(q, float),
                                    np.asarray(dq, float)).copy()

    def gravity(self, q):
        return pin.computeGeneralizedGravity(self.model, self.data, np.asarray(q, float)).copy()

    def coriolis_matrix(self, q, dq):
        return pin.computeCoriolisMatrix(self.model, self.data, np.asarray(q, float),
                                         np.asarray(dq, float)).copy()

    def forward_dynamics(self, q, dq, tau):
        return pin.aba(self.model, self.data, np.asarray(q, float), np.asarray(dq, float),
                       np.asarray(tau, float)).copy()

    def inverse_dynamics(self, q, dq, ddq):
        return pin.rnea(self.model, self.data, np.asarray(q, float), np.asarray(dq, float),
                        np.asarray(ddq, float)).copy()

    def kinetic_energy(self, q, dq) -> float:
        """½ q̇ᵀ M q̇ [J]."""
        return float(pin.computeKineticEnergy(self.model, self.data, np.asarray(q, float),
                                              np.asarray(dq, float)))

    def potential_energy(self, q) -> float:
        """Gravitational potential energy relative to the base origin [J]."""
        return float(pin.computePotentialEnergy(self.model, self.data, np.asarray(q, float)))


@dataclass(frozen=True)
class NominalParameters:
    """Parameters of the paper's nominal model (Eq. 8), one per actuated joint.

    Attributes:
        mass_kg: m_i — mass moved by joint i and not by joint i+1 (the last one carries the
            locked wrist) [kg].
        radius_m: r_i — distance of that mass's centre from joint axis i [m].
        lever_m: a_i — gravity lever of joint i [m] (0 for a vertical axis).
        gravity_m_s2: g [m/s²].
    """

    mass_kg: tuple[float, float, float]
    radius_m: tuple[float, float, float]
    lever_m: tuple[float, float, float]
    gravity_m_s2: float

    @classmethod
    def from_description(cls, desc: ArmDescription) -> "NominalParameters":
        """Lump each actuated joint's moving body from the description (docs/assumptions.md).

        Body i = the bodies fixed to link i (for the last actuated joint, also those of the
        locked links beyond it). r_i = distance of its COM from joint axis i, which is the z axis
        of link frame i in both conventions of the writer. Joint 1's axis is vertical in the base
        frame, so a_1 = 0; for the others a_i = r_i.
        """
        lumps = _lumps(desc)
        masses = [mass for mass, _ in lumps]
        radii = [float(np.hypot(com[0], com[1])) for _, com in lumps]
        levers = [0.0] + radii[1:]
        return cls(tuple(masses), tuple(radii), tuple(levers), desc.gravity_m_s2)


def _lumps(desc: ArmDescription) -> list[tuple[float, np.ndarray]]:
    """(mass [kg], COM in link frame i [m]) of the body moved by each actuated joint i."""
    n = desc.actuated_joints
    out = []
    for i in range(1, n + 1):
        links = range(i, desc.n_joints + 1) if i == n else (i,)
        bodies = [b for b in desc.bodies if b.link in links]
        if i == n and desc.n_joints > n:
            bodies = _express_in_link(desc, bodies, n)
        mass, com, _ = combine_inertials(bodies)
        out.append((mass, com))
    return out


def link_frames(desc: ArmDescription, q_rad) -> list[np.ndarray]:
    """Base → link-frame i transforms (4 × 4) of the actuated joints at ``q_rad`` (the URDF
    writer's joint origins; joint i turns about the z axis of link frame i)."""
    origins, _ = joint_origins(desc.rows, desc.convention)
    frames, t = [], np.eye(4)
    for i, qi in enumerate(np.asarray(q_rad, float)):
        t = t @ origins[i] @ rot_z(float(qi))
        frames.append(t)
    return frames


def vertical_angle_map(desc: ArmDescription) -> tuple[np.ndarray, np.ndarray]:
    """The paper's angle convention on this arm: φ = S q + φ0, φ_i the angle of lump i from the
    upward vertical about joint axis i (its height above the axis is r_i cos φ_i).

    S_ij = ±1 when axis j is parallel (same/opposite direction) to axis i, else 0 — turning a
    parallel axis turns lump i about axis i, and a vertical axis does not change any height.
    φ0 from the lumps' COMs at q = 0. Joints with a vertical axis get S_ii = 1, φ0_i = 0 (their
    lever a_i is 0). Returns (S (n, n), φ0 (n,) [rad]).
    """
    lumps = _lumps(desc)
    n = len(lumps)
    frames = link_frames(desc, np.zeros(n))
    up = np.array([0.0, 0.0, 1.0])
    axes = [t[:3, 2] for t in frames]
    s_map, phi0 = np.zeros((n, n)), np.zeros(n)
    for i, (t, (_, com)) in enumerate(zip(frames, lumps)):
        a = axes[i]
        if abs(a @ up) > 1.0 - 1e-9:  # vertical axis: no gravity lever
            s_map[i, i] = 1.0
            continue
        e1 = up - (up @ a) * a
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(a, e1)
        p = t[:3, :3] @ np.array([com[0], com[1], 0.0])
        phi0[i] = np.arctan2(p @ e2, p @ e1)
        for j in range(i + 1):
            if abs(abs(axes[j] @ a) - 1.0) < 1e-9:
                s_map[i, j] = float(np.sign(axes[j] @ a))
    return s_map, phi0


def _express_in_link(desc: ArmDescription, bodies, link: int):
    """Bodies of links ≥ ``link`` moved into the frame of ``link`` at the locked wrist angles."""
    from dataclasses import replace

    origins, _ = joint_origins(desc.rows, desc.convention)
    frames = {link: np.eye(4)}
    for j in range(link + 1, desc.n_joints + 1):
        frames[j] = frames[j - 1] @ origins[j - 1] @ rot_z(desc.locked_joints_rad[j - 1 - desc.actuated_joints])
    out = []
    for b in bodies:
        t = frames[b.link]
        rot = t[:3, :3]
        out.append(replace(b, com_m=tuple(t[:3, :3] @ np.asarray(b.com_m) + t[:3, 3]),
                           inertia_kg_m2=rot @ b.inertia_kg_m2 @ rot.T, link=link))
    return out


class _LumpedPendulums:
    """What both readings of Eq. 8 share: M0 = diag(Σ_{j≥i} m_j r_j²), C0 = 0, n0 = G0(q)
    (subclasses give G0)."""

    def __init__(self, params: NominalParameters):
        self.params = params
        m, r = np.array(params.mass_kg), np.array(params.radius_m)
        self._m_diag = np.cumsum((m * r**2)[::-1])[::-1]
        self._mass = np.diag(self._m_diag)
        self._grav = np.array(params.mass_kg) * params.gravity_m_s2 * np.array(params.lever_m)

    def mass_matrix(self, q):
        return self._mass.copy()

    def gravity(self, q):
        raise NotImplementedError

    def nonlinear_effects(self, q, dq):
        return self.gravity(q)

    def coriolis_matrix(self, q, dq):
        return np.zeros((3, 3))

    def forward_dynamics(self, q, dq, tau):
        return (np.asarray(tau, float) - self.gravity(q)) / self._m_diag

    def inverse_dynamics(self, q, dq, ddq):
        return self._m_diag * np.asarray(ddq, float) + self.gravity(q)


class NominalDynamics(_LumpedPendulums):
    """The paper's nominal model (Eq. 8, as corrected in docs/model.md), on the joint angles.

    M0 = diag(Σ_{j≥i} m_j r_j²), C0 = 0, G0_i = −m_i g a_i sin(q_i).

    Args:
        params: the lumped parameters (see :meth:`NominalParameters.from_description`).
    """

    name = "nominal"

    @classmethod
    def from_description(cls, desc: ArmDescription) -> "NominalDynamics":
        """The nominal model of an arm description."""
        return cls(NominalParameters.from_description(desc))

    def gravity(self, q):
        return -self._grav * np.sin(np.asarray(q, float))


class VerticalNominalDynamics(_LumpedPendulums):
    """The paper's nominal model in its own angle convention (Eq. 5: lump heights a_i cos φ_i).

    M0 and C0 as :class:`NominalDynamics`; G0_i = −m_i g a_i sin φ_i, φ = S q + φ0 the angle of
    lump i from the upward vertical (:func:`vertical_angle_map`). Each lump is still an
    independent pendulum on its own joint (no gravity of lump 3 on joint 2): the paper's model,
    read with the paper's zeros instead of Craig's. (Not a :class:`NominalDynamics`: the MPC's
    closed-form linearisation of that class assumes G0 ∝ sin q.)

    Args:
        params: the lumped parameters.
        angle_map: S (3, 3).
        angle_offset_rad: φ0 (3,) [rad].
    """

    name = "nominal-vertical"

    def __init__(self, params: NominalParameters, angle_map: np.ndarray,
                 angle_offset_rad: np.ndarray):
        super().__init__(params)
        self.angle_map = np.array(angle_map, float)
        self.angle_offset_rad = np.array(angle_offset_rad, float)
        self._grav_s = self._grav * np.diag(self.angle_map)

    @classmethod
    def from_description(cls, desc: ArmDescription) -> "VerticalNominalDynamics":
        """The vertical-angle nominal model of an arm description."""
        s_map, phi0 = vertical_angle_map(desc)
        return cls(NominalParameters.from_description(desc), s_map, phi0)

    def angles_from_vertical(self, q) -> np.ndarray:
        """φ (3,) [rad] of the lumps at joint angles ``q``."""
        return self.angle_map @ np.asarray(q, float) + self.angle_offset_rad

    def gravity(self, q):
        return -self._grav_s * np.sin(self.angles_from_vertical(q))
