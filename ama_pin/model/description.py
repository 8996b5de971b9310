"""The arm description: one typed TOML file (``urdf/ama_arm.toml``) → validated dataclasses.

Everything about the arm — the MDH table, limits, inertials, visual geometry — is read from this
file once; the URDF, the Pinocchio model and the nominal model are derived from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ama_pin.core.cache import file_sha256, sha256_of
from ama_pin.core.config import Fields, load_toml
from ama_pin.core.errors import ConfigError
from ama_pin.core.resources import DEFAULT_DESCRIPTION


SHAPES = ("cylinder", "rod", "sphere", "custom")


@dataclass(frozen=True)
class DHRow:
    """One row of a Denavit–Hartenberg table.

    For ``convention = "mdh"`` (Craig): (α_{i-1}, a_{i-1}, d_i); for ``"dh"`` (standard):
    (d_i, a_i, α_i) with the same field names meaning the row's own α and a.

    Attributes:
        alpha_rad: link twist [rad].
        a_m: link length [m].
        d_m: link offset [m].
        theta_offset_rad: constant added to the joint variable [rad] (θ_i = q_i + offset).
    """

    alpha_rad: float
    a_m: float
    d_m: float
    theta_offset_rad: float = 0.0


@dataclass(frozen=True)
class Body:
    """A rigid part fixed to a link, with its mass properties and picture.

    Attributes:
        name: unique name.
        link: index of the link it is fixed to (0 = base, i = moved by joint i).
        shape: "cylinder", "rod", "sphere" or "custom".
        mass_kg: mass [kg] (0 = visual only).
        com_m: centre of mass in the link frame (3,) [m].
        inertia_kg_m2: inertia about the COM in the link frame (3, 3) [kg·m²].
        visual: shape parameters for the picture: ``{"radius_m", "length_m", "axis"}``.
        color: RGBA in [0, 1].
    """

    name: str
    link: int
    shape: str
    mass_kg: float
    com_m: tuple[float, float, float]
    inertia_kg_m2: np.ndarray
    visual: dict
    color: tuple[float, float, float, float]


@dataclass(frozen=True)
class JointLimits:
    """Per-joint limits, one entry per joint of the table."""

    position_lower_rad: tuple[float, ...]
    position_upper_rad: tuple[float, ...]
    velocity_rad_s: tuple[float, ...]
    torque_nm: tuple[float, ...]


@dataclass(frozen=True)
class Friction:
    """Joint friction of the actuated joints, τ_f = b q̇ + c tanh(q̇/ε) (an identified
    description carries it; the rigid-body models do not use it).

    Attributes:
        viscous_nm_s_rad: b per actuated joint [N·m·s/rad].
        coulomb_nm: c per actuated joint [N·m].
        smoothing_rad_s: ε [rad/s].
    """

    viscous_nm_s_rad: tuple[float, ...]
    coulomb_nm: tuple[float, ...]
    smoothing_rad_s: float


@dataclass(frozen=True)
class ArmDescription:
    """The validated arm description.

    Attributes:
        name: robot name (URDF ``<robot name>``).
        convention: "mdh" or "dh".
        gravity_m_s2: magnitude of gravity along −z of the base frame [m/s²].
        rows: the DH table, one row per joint.
        actuated_joints: the first n joints are actuated; the rest are locked.
        locked_joints_rad: angles of the locked joints [rad].
        limits: joint limits.
        bodies: rigid parts, with inertials and visual geometry.
        source: the file it was read from.
        sha256: hash of the file's bytes.
        friction: the optional ``[friction]`` table (None without it).
        content_sha256: hash of what shapes a run (:func:`content_sha256`), made with the
            description: what the learned parts of an arm are keyed by.
        kinematics_sha256: hash of the kinematics alone (:func:`kinematics_sha256`), made with
            the description: what the IK networks are keyed by.
    """

    name: str
    convention: str
    gravity_m_s2: float
    rows: tuple[DHRow, ...]
    actuated_joints: int
    locked_joints_rad: tuple[float, ...]
    limits: JointLimits
    bodies: tuple[Body, ...]
    source: str
    sha256: str
    friction: Friction | None = None
    content_sha256: str = field(init=False, repr=False, compare=False)
    kinematics_sha256: str = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "content_sha256", content_sha256(self))
        object.__setattr__(self, "kinematics_sha256", kinematics_sha256(self))

    @property
    def n_joints(self) -> int:
        """Number of joints in the table (6 for the AMA)."""
        return len(self.rows)

    def link_mass_kg(self, link: int) -> float:
        """Total mass of the bodies fixed to ``link`` [kg]."""
        return sum(b.mass_kg for b in self.bodies if b.link == link)


def content_sha256(description: ArmDescription) -> str:
    """SHA-256 of everything in the description that shapes a run: convention, gravity, the DH
    table, actuated and locked joints, limits and every body's link, mass, centre of mass and
    inertia. Not the file's comments, names, colours or visual sizes (``description.sha256``
    hashes the bytes). What the learned compensator of an arm is keyed by.
    """
    data = {"convention": description.convention, "gravity_m_s2": description.gravity_m_s2,
            "rows": [[r.alpha_rad, r.a_m, r.d_m, r.theta_offset_rad] for r in description.rows],
            "actuated_joints": description.actuated_joints,
            "locked_joints_rad": list(description.locked_joints_rad),
            "limits": [list(v) for v in (description.limits.position_lower_rad,
                                         description.limits.position_upper_rad,
                                         description.limits.velocity_rad_s,
                                         description.limits.torque_nm)],
            "bodies": sorted([b.link, b.mass_kg, list(b.com_m),
                              np.asarray(b.inertia_kg_m2, float).round(15).tolist()]
                             for b in description.bodies)}
    return sha256_of(data)


def kinematics_sha256(description: ArmDescription) -> str:
    """SHA-256 of what the IK depends on: the DH rows, the convention and the locked joints.

    The file hash (``description.sha256``) also changes with masses and colours, which do not
    change the IK; this one changes only with the geometry.
    """
    return sha256_of({"convention": description.convention,
                      "rows": [[float(r.alpha_rad), float(r.a_m), float(r.d_m),
                                float(r.theta_offset_rad)] for r in description.rows],
                      "locked_joints_rad": list(description.locked_joints_rad)})


def load_arm_description(path: str | Path | None = None) -> ArmDescription:
    """Read and validate an arm description TOML file (default: ``urdf/ama_arm.toml``).

    Raises:
        ConfigError: naming the field, for a missing, misspelt or unknown key, a row of the wrong
            length, a non-finite number, a negative mass, a non-physical inertia, …
    """
    path = Path(path) if path is not None else DEFAULT_DESCRIPTION
    data = load_toml(path)
    src = str(path)
    with Fields(data, "", src) as top:
        with top.sub("arm") as f:
            name = f.str("name")
            convention = f.str("convention", choices=("mdh", "dh"))
            gravity = f.float("gravity_m_s2", nonnegative=True)
            n_act = f.int("actuated_joints", minimum=1)
            locked_deg = f.vector("locked_joints_deg")
        with top.sub("kinematics") as f:
            table = f.matrix("table", 4)
        rows = tuple(DHRow(math.radians(r[0]), r[1], r[2], math.radians(r[3])) for r in table)
        n = len(rows)
        if n_act > n:
            raise ConfigError("arm.actuated_joints", f"expected ≤ {n} (rows in the table), got {n_act}", src)
        if len(locked_deg) != n - n_act:
            raise ConfigError("arm.locked_joints_deg",
                              f"expected {n - n_act} angles (one per locked joint), got {len(locked_deg)}", src)
        with top.sub("limits") as f:
            limits = JointLimits(
                position_lower_rad=f.vector("position_lower_rad", n),
                position_upper_rad=f.vector("position_upper_rad", n),
                velocity_rad_s=f.vector("velocity_rad_s", n, positive=True),
                torque_nm=f.vector("torque_nm", n, positive=True),
            )
        for i, (lo, hi) in enumerate(zip(limits.position_lower_rad, limits.position_upper_rad)):
            if lo >= hi:
                raise ConfigError(f"limits.position_upper_rad[{i}]",
                                  f"expected > position_lower_rad[{i}] = {lo}, got {hi}", src)
        bodies = tuple(_read_body(t, f"bodies[{i}]", src, n)
                       for i, t in enumerate(top.tables("bodies")))
        friction = None
        if "friction" in top.table:
            with top.sub("friction") as f:
                friction = Friction(f.vector("viscous_nm_s_rad", n_act, nonnegative=True),
                                    f.vector("coulomb_nm", n_act, nonnegative=True),
                                    f.float("coulomb_smoothing_rad_s", positive=True))
    names = [b.name for b in bodies]
    for i, name_i in enumerate(names):
        if names.index(name_i) != i:
            raise ConfigError(f"bodies[{i}].name", f"duplicate body name {name_i!r}", src)
    for link in range(1, n + 1):
        if not any(b.link == link and b.mass_kg > 0 for b in bodies):
            raise ConfigError("bodies", f"link {link} has no body with mass > 0 (its joint would "
                              "have a singular mass matrix)", src)
    return ArmDescription(
        name=name, convention=convention, gravity_m_s2=gravity, rows=rows, actuated_joints=n_act,
        locked_joints_rad=tuple(math.radians(v) for v in locked_deg), limits=limits,
        bodies=bodies, source=src, sha256=file_sha256(path),
        friction=friction,
    )


def _read_body(table: dict, prefix: str, src: str, n_links: int) -> Body:
    with Fields(table, prefix, src) as f:
        name = f.str("name")
        link = f.int("link", minimum=0)
        if link > n_links:
            raise f.error("link", f"expected a link index 0…{n_links}, got {link}")
        shape = f.str("shape", choices=SHAPES)
        mass = f.float("mass_kg", nonnegative=True)
        color = f.vector("color", 4, (0.6, 0.6, 0.6, 1.0), nonnegative=True)
        if any(c > 1 for c in color):
            raise f.error("color", f"expected RGBA values in [0, 1], got {list(color)}")
        if shape == "cylinder":
            center = np.array(f.vector("center_m", 3))
            axis = _unit(f.vector("axis", 3), f, "axis")
            radius, length = f.float("radius_m", positive=True), f.float("length_m", positive=True)
            inertia = _cylinder_inertia(mass, radius, length, axis)
            visual = {"radius_m": radius, "length_m": length, "axis": tuple(axis)}
        elif shape == "rod":
            start, end = np.array(f.vector("from_m", 3)), np.array(f.vector("to_m", 3))
            radius = f.float("radius_m", positive=True)
            length = float(np.linalg.norm(end - start))
            if length <= 0:
                raise f.error("to_m", "expected a point different from from_m")
            axis = (end - start) / length
            center = 0.5 * (start + end)
            inertia = mass * length**2 / 12.0 * (np.eye(3) - np.outer(axis, axis))  # thin rod
            visual = {"radius_m": radius, "length_m": length, "axis": tuple(axis)}
        elif shape == "sphere":
            center = np.array(f.vector("center_m", 3))
            radius = f.float("radius_m", positive=True)
            inertia = 0.4 * mass * radius**2 * np.eye(3)
            visual = {"radius_m": radius}
        else:  # custom
            center = np.array(f.vector("center_m", 3))
            ixx, iyy, izz, ixy, ixz, iyz = f.vector("inertia_kg_m2", 6)
            inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
            radius = f.float("radius_m", 0.02, positive=True)
            visual = {"radius_m": radius}
        check_inertia(inertia, f"{prefix}.inertia_kg_m2" if shape == "custom" else f"{prefix}.shape",
                      src, mass, allow_thin_rod=shape == "rod")
    return Body(name, link, shape, mass, tuple(center), inertia, visual, tuple(color))


def _unit(v, f: Fields, key: str) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    norm = np.linalg.norm(v)
    if norm < 1e-12:
        raise f.error(key, "expected a non-zero direction")
    return v / norm


def _cylinder_inertia(mass: float, radius: float, length: float, axis: np.ndarray) -> np.ndarray:
    """Solid cylinder about its centre: I_axis = m r²/2, I_transverse = m (3r² + L²)/12."""
    axial = 0.5 * mass * radius**2
    transverse = mass * (3 * radius**2 + length**2) / 12.0
    return transverse * np.eye(3) + (axial - transverse) * np.outer(axis, axis)


def check_inertia(inertia: np.ndarray, field: str, source: str | None, mass: float, *,
                  allow_thin_rod: bool = False) -> None:
    """A physical inertia tensor about the COM [kg·m²]: symmetric, positive definite, principal
    moments obeying the triangle inequality (I1 + I2 ≥ I3). A massless body must have zero
    inertia. ``allow_thin_rod`` accepts the one zero moment of an ideal thin rod (about its axis).

    Raises:
        ConfigError: naming ``field``.
    """
    if mass == 0:
        if np.any(inertia != 0):
            raise ConfigError(field, "expected zero inertia for a body of zero mass", source)
        return
    if not np.allclose(inertia, inertia.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(inertia).max())):
        raise ConfigError(field, "expected a symmetric inertia tensor", source)
    moments = np.linalg.eigvalsh(inertia)
    scale = max(float(moments[-1]), 1e-300)
    if allow_thin_rod and moments[0] >= -1e-12 * scale and moments[1] > 1e-12 * scale:
        moments[0] = max(moments[0], 0.0)
    elif moments[0] <= 0:
        raise ConfigError(field, f"expected a positive definite inertia, principal moments {moments}", source)
    a, b, c = moments
    if a + b < c * (1 - 1e-9):
        raise ConfigError(field, f"principal moments {moments} violate the triangle inequality "
                          "(I1 + I2 ≥ I3)", source)
