"""The MuJoCo model of the loaded arm beneath the drone, built from the arm's generated URDF.

MuJoCo reads the URDF of the arm description (:attr:`ama_pin.model.robot.Arm.urdf`, the same text
``ama urdf`` writes) and the iris quadrotor's URDF of example-robot-data; the rest is edited on
the :class:`mujoco.MjSpec` before compiling:

- **Locked wrist.** Joints 4–6 are removed and links 4–6 are lumped into link 3 at the locked
  angles (the arm is a positioning arm; every layer of the package locks the wrist at
  ``locked_joints_rad``). The lumping is plain rigid-body arithmetic on the URDF's inertials:
  total mass, common centre of mass, inertias moved by the parallel-axis theorem. It is needed
  because MuJoCo refuses a body whose inertia has a zero principal moment (the forearm tube of
  the default arm is a thin rod: I_yy = 0), and the composite body has none.
- **Payload and link scaling.** Every link mass and inertia of links 1–6 × ``mass_scale``, a point
  mass ``payload_kg`` at the wrist centre (part of the lumped body), as the Pinocchio plant has them.
- **Friction.** Viscous b → MuJoCo's joint ``damping`` (a passive force −b q̇); Coulomb c → the
  joint's ``frictionloss`` (dry friction, solved as a constraint by MuJoCo's solver, soft by the
  default ``solreffriction``/``solimpfriction``). No armature on the arm (the Pinocchio plant has no
  rotor inertia either).
- **The drone.** The iris base link on a ``freejoint`` (its rotors fused: they carry no arm
  dynamics), the arm's base 7 cm below it, axes aligned (:data:`ama_pin.model.aerial.MOUNT_XYZ_M`).
  The base's motion is prescribed through a huge armature on the six free-joint DoFs and the force
  that gives it the prescribed acceleration (:mod:`ama_pin.sim.mujoco_plant`).
- **Options.** RK4 integrator, time step = the plant's step, contacts off (the Pinocchio plant has
  none), gravity −g along world z from the description, the constraint solver (Newton, the
  default) run to convergence (:data:`SOLVER_TOLERANCE`), its iterations capped where only
  round-off is left (:data:`SOLVER_ITERATIONS`). MuJoCo's auto-reset is off: by default a
  non-finite or huge state makes ``mj_step`` put the model back at its home pose and clock 0 and go
  on with finite numbers; here the divergence stays in the state (as NaN on the Pinocchio plant),
  so a run that blows up is lost, never silently restarted.

Visual geometry is kept but weighs nothing (``inertiafromgeom = false``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from ama_pin.model.aerial import IRIS_BASE_LINK, MOUNT_XYZ_M, iris_urdf_path
from ama_pin.model.robot import Arm

__all__ = ["BASE_ARMATURE", "MujocoArmModel", "build_mujoco_model"]

BASE_ARMATURE = 1e11
"""Armature on each of the base's six DoFs [kg, kg·m²]: the prescribed base is a body of (nearly)
infinite inertia driven along its path; the arm's reaction changes its acceleration by
~|M_bb a_b + M_ba q̈| / BASE_ARMATURE (≈ 1e-10 m/s²)."""

ARM_PREFIX = "arm/"
SOLVER_TOLERANCE = 0.0
"""MuJoCo's constraint-solver tolerance: 0, i.e. Newton runs until its line search makes no
progress (1–3 iterations here). MuJoCo scales the tolerance by the mean inertia of the system,
which the base's armature (1e11) dominates: at the default 1e-8 the friction solve stopped
before its first iteration and returned its warm start (a joint pushed beyond its
``frictionloss`` stayed put)."""
SOLVER_ITERATIONS = 8
"""The constraint solver's iteration cap (MuJoCo's default 100). With the tolerance at 0, Newton
converges in 1–4 iterations and then, on some stages, keeps iterating on round-off until the
cap: 0.1 % of the stages on the prescribed base, 11 % on the flown drone (which cost the flown
drone 5× its iterations). Capped at 8, the states agree with the uncapped solve to 3e-11 rad
(prescribed) and 3e-15 rad (flown) over 5 s of arm motion."""

WRIST_SITE = ARM_PREFIX + "wrist_centre"
ARM_BASE_BODY = ARM_PREFIX + "base_link"
DRONE_BODY = IRIS_BASE_LINK


@dataclass(frozen=True)
class MujocoArmModel:
    """A compiled MuJoCo model of the drone and the arm.

    Attributes:
        model: the :class:`mujoco.MjModel` (nq 10: base xyz + quat wxyz, q1..q3; nv 9).
        wrist_site_id: site at the wrist centre (origin of link 4).
        arm_base_body_id: the arm's base body (the tracking frame).
        drone_body_id: the iris base link.
        xml: the model as MJCF text (for inspection: ``mujoco.MjModel.from_xml_string``).
    """

    model: object
    wrist_site_id: int
    arm_base_body_id: int
    drone_body_id: int
    xml: str


def _quat_mat(quat_wxyz) -> np.ndarray:
    import mujoco
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat_wxyz, float))
    return mat.reshape(3, 3)


def _body_inertia(body) -> np.ndarray:
    """The 3 × 3 inertia about the body's centre of mass, in the body frame [kg·m²]."""
    full = np.asarray(body.fullinertia, float)
    if not np.isnan(full[0]):
        ixx, iyy, izz, ixy, ixz, iyz = full
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    rot = _quat_mat(body.iquat)
    return rot @ np.diag(np.asarray(body.inertia, float)) @ rot.T


def _lump(parts) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass [kg], centre of mass (3,) [m] and inertia about it (3, 3) [kg·m²] of rigid parts
    given as (mass, com, inertia about its com), all in one frame (parallel-axis theorem)."""
    mass = sum(m for m, _, _ in parts)
    com = sum(m * c for m, c, _ in parts) / mass
    inertia = np.zeros((3, 3))
    for m, c, i in parts:
        r = c - com
        inertia += i + m * (r @ r * np.eye(3) - np.outer(r, r))
    return mass, com, inertia


def _arm_spec(arm: Arm, payload_kg: float, mass_scale: float, viscous: float, coulomb: float):
    import mujoco
    spec = mujoco.MjSpec.from_string(arm.urdf)
    n_act = arm.description.actuated_joints
    n_all = arm.description.n_joints
    for i in range(1, n_all + 1):
        body = spec.body(f"link{i}")
        body.mass *= mass_scale
        if np.isnan(body.fullinertia[0]):
            body.inertia = np.asarray(body.inertia) * mass_scale
        else:
            body.fullinertia = np.asarray(body.fullinertia) * mass_scale
    for i in range(1, n_act + 1):
        joint = spec.joint(f"joint{i}")
        joint.damping = [viscous, 0.0, 0.0]  # linear damping, no polynomial terms
        joint.frictionloss = coulomb
        joint.range = [0.0, 0.0]
        joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
    # the locked wrist: links n_act+1 … lumped into link n_act at the locked angles
    last = spec.body(f"link{n_act}")
    placement = np.eye(4)  # link i in the frame of link n_act
    parts = [(last.mass, np.asarray(last.ipos, float), _body_inertia(last))]
    wrist_pos = None
    for i, locked in zip(range(n_act + 1, n_all + 1), arm.description.locked_joints_rad):
        body = spec.body(f"link{i}")
        joint_rot = np.array([[np.cos(locked), -np.sin(locked), 0],
                              [np.sin(locked), np.cos(locked), 0], [0, 0, 1.0]])
        step = np.eye(4)
        step[:3, :3] = _quat_mat(body.quat) @ joint_rot
        step[:3, 3] = body.pos
        placement = placement @ step
        if wrist_pos is None:
            wrist_pos = placement[:3, 3].copy()
        rot = placement[:3, :3]
        parts.append((body.mass, placement[:3, :3] @ body.ipos + placement[:3, 3],
                      rot @ _body_inertia(body) @ rot.T))
    if payload_kg > 0:
        parts.append((payload_kg, wrist_pos, np.zeros((3, 3))))
    mass, com, inertia = _lump(parts)
    spec.delete(spec.body(f"link{n_act + 1}"))  # and its subtree
    last.mass, last.ipos, last.iquat = mass, com, [1.0, 0.0, 0.0, 0.0]
    last.fullinertia = [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1],
                        inertia[0, 2], inertia[1, 2]]
    last.add_site(name=WRIST_SITE[len(ARM_PREFIX):], pos=wrist_pos)
    return spec


def _iris_spec():
    """The iris quadrotor without its meshes and collision shapes, rotor joints removed."""
    import mujoco
    root = ET.parse(iris_urdf_path()).getroot()
    for link in root.iter("link"):
        for child in list(link):
            if child.tag in ("visual", "collision"):
                link.remove(child)
    spec = mujoco.MjSpec.from_string(ET.tostring(root, encoding="unicode"))
    for joint in list(spec.joints):
        spec.delete(joint)
    spec.body(DRONE_BODY).add_freejoint(name="drone_free")
    return spec


def build_mujoco_model(arm: Arm, payload_kg: float = 0.0, mass_scale: float = 1.0,
                       viscous_nm_s_rad: float = 0.0, coulomb_nm: float = 0.0,
                       step_s: float = 1e-3,
                       base_armature: float = BASE_ARMATURE) -> MujocoArmModel:
    """Compile the MuJoCo model of ``arm`` (payload [kg], mass scale, viscous [N·m·s/rad] and
    Coulomb [N·m] friction, integration step [s]) beneath the iris (see the module docstring);
    ``base_armature`` on the drone's six DoFs (0: the drone is a free body of its own inertia,
    :mod:`ama_pin.sim.flown_drone`)."""
    import mujoco
    spec = _iris_spec()
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    spec.compiler.fusestatic = False  # keep the arm's base body: the tracking frame
    arm_spec = _arm_spec(arm, payload_kg, mass_scale, viscous_nm_s_rad, coulomb_nm)
    frame = spec.body(DRONE_BODY).add_frame(pos=list(MOUNT_XYZ_M))
    frame.attach_body(arm_spec.body(ARM_BASE_BODY[len(ARM_PREFIX):]), ARM_PREFIX, "")
    for joint in spec.joints:
        if joint.type == mujoco.mjtJoint.mjJNT_FREE:
            joint.armature = float(base_armature)
    opt = spec.option
    opt.timestep = float(step_s)
    opt.integrator = mujoco.mjtIntegrator.mjINT_RK4
    opt.gravity = [0.0, 0.0, -arm.description.gravity_m_s2]
    opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)  # a divergence stays visible
    opt.tolerance = SOLVER_TOLERANCE
    opt.iterations = SOLVER_ITERATIONS
    model = spec.compile()
    return MujocoArmModel(model, model.site(WRIST_SITE).id, model.body(ARM_BASE_BODY).id,
                          model.body(DRONE_BODY).id, spec.to_xml())
