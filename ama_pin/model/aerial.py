"""The drone and the arm beneath it: example-robot-data's iris quadrotor on a floating base.

One home for the drone + arm Pinocchio models:

- :func:`mount_arm_on_drone` — the dynamics model of the plant: the iris (``iris.urdf``, rotors
  locked) on a free-flyer root, the 3-DOF arm model (with whatever payload / mass scale the plant
  uses) appended below its base link. Configuration ``[base xyz, base quat xyzw, q1, q2, q3]``;
  velocity ``[v_base (6, local frame), q̇ (3)]``.
- :func:`load_aerial_model` — the display model of the viewer: the iris (``iris_simple.urdf``)
  with its visual geometry, the arm's 6-DOF URDF appended at the same mount. Configuration
  ``[drone base pose (xyz + quat xyzw), q_arm (3), locked wrist (3)]`` — the free-flyer layout is
  exactly the ``(N, 7)`` base-pose layout of a run.

The iris files ship with the ``example-robot-data`` distribution (data-only in 6.0.0, under
``<site-packages>/cmeel.prefix/share/example-robot-data/robots/``); they are found through
:mod:`importlib.metadata`, never by a hard-coded path.
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import pinocchio as pin

from ama_pin.core.errors import AmaError
from ama_pin.model.robot import Arm, load_arm

__all__ = ["IrisNotFound", "iris_urdf_path", "iris_package_dir", "MountedArm",
           "mount_arm_on_drone", "AerialModel", "load_aerial_model", "MOUNT_XYZ_M",
           "MOUNT_IN_DRONE", "HOVER_POSITION_M", "DEFAULT_BASE_POSE", "IRIS_BASE_LINK"]

IRIS_BASE_LINK = "iris__base_link"
ARM_BASE_FRAME = "base_link"
# Arm base frame in the iris base-link frame: axes aligned (x forward, z up), 7 cm below the
# base link origin (the iris body box is 0.11 m tall: its underside is at −0.055 m).
MOUNT_XYZ_M = (0.0, 0.0, -0.07)
MOUNT_IN_DRONE = pin.SE3(np.eye(3), np.asarray(MOUNT_XYZ_M, float))
HOVER_POSITION_M = (0.0, 0.0, 1.5)
"""World position of the iris base link at rest [m]: the arm's full reach (|p| ≤ 0.88 m around
the arm base) stays above the viewer's ground grid."""
DEFAULT_BASE_POSE = np.array([*HOVER_POSITION_M, 0.0, 0.0, 0.0, 1.0])
"""The hover pose (xyz + quat xyzw) shown when a run has no base motion."""


class IrisNotFound(AmaError, FileNotFoundError):
    """example-robot-data is not installed, or installed without the iris quadrotor."""


_IRIS_USUAL_DIR = "cmeel.prefix/share/example-robot-data/robots/iris_description/robots"
"""Where example-robot-data's wheel puts the iris files (looked at first; else its file list)."""


@lru_cache(maxsize=4)
def iris_urdf_path(filename: str = "iris.urdf") -> Path:
    """Path of ``iris_description/robots/<filename>`` in the installed example-robot-data.

    Raises:
        IrisNotFound: the distribution or the file is missing.
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:
        raise IrisNotFound("example-robot-data is not installed (pip install example-robot-data)"
                           ) from exc
    usual = Path(dist.locate_file(f"{_IRIS_USUAL_DIR}/{filename}"))
    if usual.is_file():                 # the wheel's layout: no scan of its file list (~10 ms)
        return usual
    for file in dist.files or ():
        if file.name == filename and "iris_description" in file.parts:
            return Path(dist.locate_file(file))
    raise IrisNotFound(f"no iris_description/robots/{filename} in example-robot-data "
                       f"{dist.version}")


def iris_package_dir() -> Path:
    """The folder that ``package://example-robot-data/...`` mesh URIs resolve against."""
    # .../share/example-robot-data/robots/iris_description/robots/iris_simple.urdf → .../share
    return iris_urdf_path("iris_simple.urdf").parents[4]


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


@dataclass(frozen=True)
class AerialModel:
    """The drone + arm display model.

    Attributes:
        arm: the arm it was built from.
        model: Pinocchio model (free flyer → iris → mount → arm joints 1–6).
        visual_model: the visual geometry of iris and arm.
        arm_base_frame_id: frame of the arm base (origin of the wrist coordinates, the singular
            surfaces, the reference) in ``model``.
        wrist_frame_id: the wrist centre frame in ``model``.
    """

    arm: Arm
    model: pin.Model
    visual_model: pin.GeometryModel
    arm_base_frame_id: int
    wrist_frame_id: int

    def configuration(self, base_pose: np.ndarray | None, q_arm_rad: np.ndarray) -> np.ndarray:
        """Display configuration of a drone base pose (7,) (None: hover) and arm q (3,) [rad]."""
        pose = DEFAULT_BASE_POSE if base_pose is None else np.asarray(base_pose, float)
        quat = pose[3:7] / np.linalg.norm(pose[3:7])
        locked = np.asarray(self.arm.description.locked_joints_rad, float)
        return np.concatenate([pose[:3], quat, np.asarray(q_arm_rad, float), locked])

    def frame_placements(self, q: np.ndarray, frame_ids: list[int]) -> list[pin.SE3]:
        """World placements of ``frame_ids`` at display configuration ``q``."""
        data = self.model.createData()
        pin.framesForwardKinematics(self.model, data, q)
        return [data.oMf[i].copy() for i in frame_ids]


@lru_cache(maxsize=2)
def _build(description_path: str | None) -> AerialModel:
    arm = load_arm(description_path)
    iris_urdf, package_dir = iris_urdf_path("iris_simple.urdf"), iris_package_dir()
    drone = pin.buildModelFromUrdf(str(iris_urdf), pin.JointModelFreeFlyer())
    drone_geom = pin.buildGeomFromUrdf(drone, str(iris_urdf), pin.VISUAL,
                                       package_dirs=[str(package_dir)])
    arm_geom = pin.buildGeomFromUrdfString(arm.model_full, arm.urdf, pin.VISUAL)
    model, visual = pin.appendModel(drone, arm.model_full, drone_geom, arm_geom,
                                    drone.getFrameId(IRIS_BASE_LINK), MOUNT_IN_DRONE)
    wrist_name = arm.model.frames[arm.wrist_frame_id].name
    return AerialModel(arm, model, visual, model.getFrameId(ARM_BASE_FRAME),
                       model.getFrameId(wrist_name))


def load_aerial_model(description_path: str | Path | None = None) -> AerialModel:
    """The display model of the arm of ``description_path`` (default arm) under the iris (cached).

    Raises:
        IrisNotFound: example-robot-data lacks the iris description.
    """
    return _build(str(description_path) if description_path is not None else None)
