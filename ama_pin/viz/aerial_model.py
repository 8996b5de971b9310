"""The display model: the arm (6-DOF URDF, wrist locked) hung beneath example-robot-data's iris.

One Pinocchio model for the viewer: a free-flyer joint carries the iris quadrotor
(``iris_simple.urdf``, rotors fixed) and the arm is appended beneath its ``iris__base_link`` by
:data:`MOUNT_IN_DRONE`. Its configuration is ``[drone base pose (xyz + quat xyzw), q_arm (3),
locked wrist (3)]`` — the free-flyer layout is exactly the ``(N, 7)`` base-pose layout of a run.
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import pinocchio as pin

from ama_pin.errors import AmaError
from ama_pin.model.robot import Arm, load_arm
from ama_pin.sim.base_motion import HOVER_POSITION_M
from ama_pin.sim.drone import MOUNT_XYZ_M

IRIS_URDF = "iris_simple.urdf"
IRIS_BASE_FRAME = "iris__base_link"
ARM_BASE_FRAME = "base_link"
# The arm base in the iris base-link frame: the simulated plant's mount (axes parallel, below).
MOUNT_IN_DRONE = pin.SE3(np.eye(3), np.asarray(MOUNT_XYZ_M, float))
# Where the drone hovers when a run has no base motion (the plant's hover position) [m]: the
# arm's full reach (|p| ≤ 0.88 m around the arm base) stays above the viewer's ground grid.
DEFAULT_BASE_POSE = np.array([*HOVER_POSITION_M, 0.0, 0.0, 0.0, 1.0])


class IrisNotFound(AmaError, FileNotFoundError):
    """example-robot-data is installed without the iris quadrotor description."""


def iris_urdf_path() -> tuple[Path, Path]:
    """(URDF path, package directory) of the iris quadrotor in the installed example-robot-data.

    Found through the distribution's file list (the package is data-only in 6.0.0: its files
    live under ``<site-packages>/cmeel.prefix/share/example-robot-data/robots/``).
    """
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:
        raise IrisNotFound("example-robot-data is not installed (pip install example-robot-data)"
                           ) from exc
    for file in dist.files or ():
        if file.name == IRIS_URDF and "iris_description" in file.parts:
            urdf = Path(dist.locate_file(file))
            # .../share/example-robot-data/robots/iris_description/robots/iris_simple.urdf;
            # mesh URIs are package://example-robot-data/... → the package dir is .../share
            return urdf, urdf.parents[4]
    raise IrisNotFound(f"no iris_description/robots/{IRIS_URDF} in example-robot-data "
                       f"{dist.version}")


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
    iris_urdf, package_dir = iris_urdf_path()
    drone = pin.buildModelFromUrdf(str(iris_urdf), pin.JointModelFreeFlyer())
    drone_geom = pin.buildGeomFromUrdf(drone, str(iris_urdf), pin.VISUAL,
                                       package_dirs=[str(package_dir)])
    arm_geom = pin.buildGeomFromUrdfString(arm.model_full, arm.urdf, pin.VISUAL)
    model, visual = pin.appendModel(drone, arm.model_full, drone_geom, arm_geom,
                                    drone.getFrameId(IRIS_BASE_FRAME), MOUNT_IN_DRONE)
    wrist_name = arm.model.frames[arm.wrist_frame_id].name
    return AerialModel(arm, model, visual, model.getFrameId(ARM_BASE_FRAME),
                       model.getFrameId(wrist_name))


def load_aerial_model(description_path: str | Path | None = None) -> AerialModel:
    """The display model of the arm of ``description_path`` (default arm) under the iris (cached).

    Raises:
        IrisNotFound: example-robot-data lacks the iris description.
    """
    return _build(str(description_path) if description_path is not None else None)
