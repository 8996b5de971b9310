"""The Pinocchio models of the arm: 6-DOF from the URDF, 3-DOF with the wrist locked."""

from __future__ import annotations

import threading
from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path

import numpy as np
import pinocchio as pin

from ama_pin.core.config import check_number
from ama_pin.core.resources import DEFAULT_DESCRIPTION
from ama_pin.model.description import ArmDescription, load_arm_description
from ama_pin.core.errors import ConfigError
from ama_pin.model.kinematics import Geometry, wrist_position, wrist_position_closed_form
from ama_pin.model.urdf_writer import urdf_from_description

WRIST_FRAME = "link4"  # origin of frames 4, 5, 6 = the wrist centre


@dataclass(frozen=True)
class Arm:
    """The arm: its description, its URDF and the Pinocchio models built from it.

    Attributes:
        description: the validated arm description.
        urdf: the URDF text (identical to ``urdf/ama.urdf`` for the default description).
        model_full: 6-DOF Pinocchio model (fixed base, gravity −z).
        model: 3-DOF model, joints 4–6 locked at ``description.locked_joints_rad``
            (``pin.buildReducedModel``); this is the model every layer uses.
        wrist_frame_id: frame id of the wrist centre in ``model``.
        geometry: the PUMA link lengths (a2, a3, d3, d4) for the closed forms.
    """

    description: ArmDescription
    urdf: str
    model_full: pin.Model
    model: pin.Model
    wrist_frame_id: int
    geometry: Geometry

    @cached_property
    def _per_thread(self) -> threading.local:
        return threading.local()

    @property
    def data(self) -> pin.Data:
        """A :class:`pin.Data` of ``model``, created once per thread: the default workspace of the
        kinematics functions (results are copied out of it, so sharing it is safe)."""
        local = self._per_thread
        data = getattr(local, "data", None)
        if data is None:
            data = local.data = self.model.createData()
        return data

    @property
    def torque_limit_nm(self) -> np.ndarray:
        """Torque limits of the actuated joints (3,) [N·m]."""
        return np.array(self.description.limits.torque_nm[: self.model.nv])

    @property
    def position_limits_rad(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) position limits of the actuated joints [rad]."""
        lim, n = self.description.limits, self.model.nq
        return np.array(lim.position_lower_rad[:n]), np.array(lim.position_upper_rad[:n])

    @property
    def velocity_limit_rad_s(self) -> np.ndarray:
        """Velocity limits of the actuated joints (3,) [rad/s]."""
        return np.array(self.description.limits.velocity_rad_s[: self.model.nv])

    def with_payload(self, payload_kg: float, mass_scale: float = 1.0) -> pin.Model:
        """A copy of ``model`` with link masses and inertias × ``mass_scale`` and a point mass
        ``payload_kg`` at the wrist centre (the plant of a scenario). ``model`` is not changed.

        Raises:
            ConfigError: for a negative or non-finite payload, or a mass scale that is not > 0.
        """
        check_number(payload_kg, "payload_kg", nonnegative=True)
        check_number(mass_scale, "mass_scale", positive=True)
        model = pin.Model(self.model)
        for i in range(1, model.njoints):
            model.inertias[i] = pin.Inertia(model.inertias[i].mass * mass_scale,
                                            model.inertias[i].lever,
                                            model.inertias[i].inertia * mass_scale)
        if payload_kg > 0:
            frame = model.frames[self.wrist_frame_id]
            point = pin.Inertia(payload_kg, np.zeros(3), np.zeros((3, 3)))
            model.appendBodyToJoint(frame.parentJoint, point, frame.placement)
        return model


def lock_joints(model_full: pin.Model, n_actuated: int, locked_rad) -> pin.Model:
    """A new model with joints ``n_actuated + 1 …`` (named ``joint{i}``) locked at ``locked_rad``
    (``pin.buildReducedModel``); ``model_full`` is not changed.

    Args:
        model_full: the model with every joint (one revolute DOF per joint).
        n_actuated: number of leading joints that stay free.
        locked_rad: angles of the locked joints [rad], in order.
    """
    q_ref = pin.neutral(model_full)
    q_ref[n_actuated:] = locked_rad
    locked = [model_full.getJointId(f"joint{i}") for i in range(n_actuated + 1, model_full.nq + 1)]
    return pin.buildReducedModel(model_full, locked, q_ref)


def build_arm(description: ArmDescription) -> Arm:
    """Build the URDF and the Pinocchio models of a description.

    Raises:
        ConfigError: if the description is not a PUMA-type positioning arm (MDH, 3 actuated
            joints, wrist centre = origin of frame 4), for which the closed forms hold — checked
            by comparing them with Pinocchio's FK.
    """
    src = description.source
    if description.convention != "mdh":
        raise ConfigError("arm.convention", "the AMA model needs the MDH table of the positioning "
                          f"arm, got {description.convention!r}", src)
    if description.actuated_joints != 3 or description.n_joints < 4:
        raise ConfigError("arm.actuated_joints", "the AMA model needs 3 actuated joints and a wrist "
                          f"(≥ 4 rows), got {description.actuated_joints} of {description.n_joints}", src)
    urdf = urdf_from_description(description)
    model_full = pin.buildModelFromXML(urdf)
    model_full.gravity.linear[:] = (0.0, 0.0, -description.gravity_m_s2)
    model = lock_joints(model_full, description.actuated_joints, description.locked_joints_rad)
    rows = description.rows
    geometry = Geometry(a2=rows[2].a_m, a3=rows[3].a_m, d3=rows[2].d_m, d4=rows[3].d_m)
    arm = Arm(description, urdf, model_full, model, model.getFrameId(WRIST_FRAME), geometry)
    probes = np.array([[0.3, -0.7, 1.1], [-2.0, 0.4, -0.9], [1.2, 2.5, 0.2]])
    if any(np.abs(wrist_position(arm, q) - wrist_position_closed_form(geometry, q)).max() > 1e-9
           for q in probes):
        raise ConfigError("kinematics.table", "not a PUMA-type positioning arm (rows 1-4 must be "
                          "(0,0,0), (−90°,0,0), (0,a2,d3), (−90°,a3,d4) with zero offsets): the "
                          "closed-form FK, β, γ and IK would not hold", src)
    return arm


@lru_cache(maxsize=4)
def _load_cached(path: str, content: bytes | None) -> Arm:
    return build_arm(load_arm_description(path))


def load_arm(description_path: str | Path | None = None) -> Arm:
    """The arm of a description file (default ``urdf/ama_arm.toml``), built once per path and
    content and cached: a file edited since the last call is built anew.

    The returned models are shared: copy them (``pin.Model(m)``) before changing anything.
    """
    path = Path(description_path) if description_path is not None else DEFAULT_DESCRIPTION
    try:
        content = path.read_bytes()
    except OSError:
        content = None   # the description's loader names what is wrong with the path
    return _load_cached(str(path), content)
