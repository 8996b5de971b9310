"""The drone mount: the arm beneath example-robot-data's iris quadrotor, on a floating base.

The iris URDF ships with the ``example-robot-data`` distribution (a data-only cmeel package in
6.0.0); it is located through :mod:`importlib.metadata`, never by a hard-coded path. Its four
rotor joints are locked (they carry no arm dynamics), its base link gets a free-flyer root joint,
and the 3-DOF arm model (with whatever payload / mass scale the plant uses) is appended below the
base link with :func:`pinocchio.appendModel`. The floating model's configuration is
``[base xyz, base quat xyzw, q1, q2, q3]``; its velocity ``[v_base (6, local frame), q̇ (3)]``.
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import pinocchio as pin

IRIS_URDF_IN_DISTRIBUTION = (
    "cmeel.prefix/share/example-robot-data/robots/iris_description/robots/iris.urdf")
IRIS_BASE_LINK = "iris__base_link"
# Arm base frame in the iris base-link frame: axes aligned (x forward, z up), 7 cm below the
# base link origin (the iris body box is 0.11 m tall: its underside is at −0.055 m).
MOUNT_XYZ_M = (0.0, 0.0, -0.07)


@lru_cache(maxsize=1)
def iris_urdf_path() -> Path:
    """Path of the iris URDF inside the installed ``example-robot-data`` distribution."""
    dist = importlib.metadata.distribution("example-robot-data")
    path = Path(str(dist.locate_file(IRIS_URDF_IN_DISTRIBUTION)))
    if not path.is_file():
        raise FileNotFoundError(f"example-robot-data {dist.version} has no "
                                f"{IRIS_URDF_IN_DISTRIBUTION}")
    return path


@lru_cache(maxsize=1)
def _iris_model() -> pin.Model:
    model = pin.buildModelFromUrdf(str(iris_urdf_path()), pin.JointModelFreeFlyer())
    rotors = [model.getJointId(name) for name in model.names if "rotor" in name]
    return pin.buildReducedModel(model, rotors, pin.neutral(model))


@dataclass(frozen=True)
class MountedArm:
    """The floating-base model of the drone with the arm beneath it.

    Attributes:
        model: Pinocchio model, free-flyer root (nq 7, nv 6) then the arm's joints.
        base_frame_id: frame of the iris base link.
        arm_base_frame_id: frame of the arm's base (the tracking frame).
        wrist_frame_id: frame of the wrist centre.
        mount: placement of the arm base in the iris base-link frame.
        n_arm: number of arm joints.
    """

    model: pin.Model
    base_frame_id: int
    arm_base_frame_id: int
    wrist_frame_id: int
    mount: pin.SE3
    n_arm: int

    @property
    def base_nq(self) -> int:
        """Configuration size of the free-flyer base (7)."""
        return self.model.nq - self.n_arm

    @property
    def base_nv(self) -> int:
        """Velocity size of the free-flyer base (6)."""
        return self.model.nv - self.n_arm


def mount_arm_on_drone(arm_model: pin.Model, wrist_frame: str = "link4",
                       mount_xyz_m: tuple[float, float, float] = MOUNT_XYZ_M) -> MountedArm:
    """Append ``arm_model`` (fixed-base, not changed) beneath the iris base link.

    Args:
        arm_model: the arm's 3-DOF Pinocchio model (e.g. ``Arm.with_payload(...)``).
        wrist_frame: name of the wrist-centre frame in ``arm_model``.
        mount_xyz_m: position of the arm base in the iris base-link frame [m] (axes aligned).

    Returns:
        The floating-base model; its gravity is the arm model's.
    """
    iris = _iris_model()
    mount = pin.SE3(np.eye(3), np.asarray(mount_xyz_m, float))
    base_frame = iris.getFrameId(IRIS_BASE_LINK)
    model = pin.appendModel(iris, arm_model, base_frame, mount)
    model.gravity = pin.Motion(arm_model.gravity)
    arm_base = arm_model.frames[1].name  # the arm's root link ("base_link")
    return MountedArm(model, model.getFrameId(IRIS_BASE_LINK), model.getFrameId(arm_base),
                      model.getFrameId(wrist_frame), mount, arm_model.nv)
