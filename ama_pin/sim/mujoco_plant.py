"""The simulated arm on MuJoCo: an independent world behind the same plant interface.

:class:`MujocoPlant` offers what :class:`ama_pin.sim.plant.Plant` offers to the simulated backend
(``reset``, ``advance``, ``state``, ``t_s``, ``holding_torque``, the wrist in the arm base and in
the world, the drone base pose), but its dynamics are MuJoCo's and nothing else: the model is
compiled from the arm's generated URDF (:mod:`ama_pin.sim.mujoco_model`), ``mj_step`` integrates
it with MuJoCo's RK4 at ``step_s``, friction is MuJoCo's joint damping and ``frictionloss``
(solved by its constraint solver; a Stribeck law adds its drop from the breakaway to the sliding
level as a joint force, :mod:`ama_pin.sim.friction`). No Pinocchio call and no equation of the
Pinocchio plant is used here.

**The prescribed drone base** is a driven 6-DoF base, not a mocap body: MuJoCo gives a mocap body
no velocity or acceleration, so a mocap-mounted arm would feel the base's tilt (gravity's
direction) but none of its accelerations. Here the iris rides on a free joint with a huge
armature A (:data:`~ama_pin.sim.mujoco_model.BASE_ARMATURE`) on its six DoFs, and at every
MuJoCo stage (the ``mjcb_control`` callback, called inside each of RK4's four evaluations) the
generalised force on those DoFs is

    f_b = A · a_b(t) + c_b(q, q̇)

with a_b(t) the prescribed acceleration (MuJoCo's free-joint coordinates: world-frame p̈ and the
local ω̇) and c_b MuJoCo's own bias force on the base (gravity, Coriolis). The base then
accelerates by a_b(t) − (M_bb a_b + M_ba q̈ + J_bᵀλ)/A: the prescribed motion to ~1e-10 m/s² while
the arm's reaction (and its friction constraint forces) are carried by the drone, as a
prescribed motion means. The arm's joints get τ + d(t) (wind) through ``qfrc_applied`` at the
same stage times.

**The flown drone** (``drone`` with ``model = "flown"``, :mod:`ama_pin.sim.flown_drone`): the
free joint has no armature, the drone and the arm are one free body of their true inertia, and
the force on the drone's DoFs is its hover controller's wrench plus the gusts' force: the arm's
reaction moves the drone (two-way coupling). The hover wrench is sampled from MuJoCo's state at
the first stage of each ``mj_step`` and held over its four stages (a flight computer at the
physics rate); the gusts are taken at every stage time.
"""

from __future__ import annotations

import threading

import numpy as np

from ama_pin.core.errors import ConfigError
from ama_pin.model.robot import Arm
from ama_pin.sim.base_motion import BaseMotion, StaticBase
from ama_pin.sim.disturbance import JointFriction, SinusoidalTorques
from ama_pin.sim.flown_drone import DrydenGusts, FlownDroneSpec, HoverController
from ama_pin.sim.friction import StribeckFriction
from ama_pin.sim.mujoco_model import BASE_ARMATURE, build_mujoco_model

__all__ = ["MujocoPlant", "base_state_to_mujoco", "make_mujoco_plant"]

BASE_NQ, BASE_NV = 7, 6
SAMPLE_PERIODS = 100
"""Control periods of base motion and wind sampled ahead in one vectorised call."""

HISTORY_BLOCK = 8192
"""Rows of the flown drone's pose history allocated at its start (grown by doubling)."""
_POSE_ORDER = np.array([0, 1, 2, 4, 5, 6, 3])
"""MuJoCo's free-joint qpos (xyz, quat wxyz) → the pose layout (xyz, quat xyzw)."""

_STEPPING = threading.Lock()
"""MuJoCo's control callback is one per process: plants in several threads step one at a time."""


def base_state_to_mujoco(q, v, a) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A base state in the free-flyer layout of :mod:`ama_pin.sim.base_motion` (q (n, 7) xyz +
    quat xyzw; v, a (n, 6) in the local frame) → MuJoCo's free joint: qpos (n, 7) xyz + quat wxyz,
    qvel (n, 6) = (ṗ world, ω local), qacc (n, 6) = (p̈ world, ω̇ local)."""
    q, v, a = np.atleast_2d(q), np.atleast_2d(v), np.atleast_2d(a)
    x, y, z, w = q[:, 3], q[:, 4], q[:, 5], q[:, 6]
    rot = np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], -2)
    v_lin, omega = v[:, :3], v[:, 3:]
    qpos = np.hstack([q[:, :3], w[:, None], q[:, 3:6]])
    qvel = np.hstack([np.einsum("nij,nj->ni", rot, v_lin), omega])
    p_ddot = np.einsum("nij,nj->ni", rot, a[:, :3] + np.cross(omega, v_lin))
    return qpos, qvel, np.hstack([p_ddot, a[:, 3:]])


class MujocoPlant:
    """The loaded arm under the drone, integrated by MuJoCo (see the module docstring).

    Args:
        arm: the arm (its URDF is what MuJoCo reads).
        payload_kg: point mass at the wrist centre [kg].
        mass_scale: factor on every link mass and inertia.
        friction: viscous → MuJoCo ``damping``, Coulomb → ``frictionloss`` (its smoothing ε has
            no meaning for MuJoCo's dry friction and is not used); a
            :class:`~ama_pin.sim.friction.StribeckFriction`: ``frictionloss`` = its static
            level, the drop to the sliding level applied with the joint torques.
        wind: external joint torques d(t) (default: none).
        base_motion: prescribed drone base motion (default: static hover).
        step_s: MuJoCo's time step (RK4) [s].
        drone: a flown drone (``model = "flown"``: the base is a free body under its hover
            controller and gusts; ``base_motion`` must then be static); None: prescribed.
        gust_seed: seed of the flown drone's gusts.
    """

    engine = "mujoco"

    def __init__(self, arm: Arm, payload_kg: float = 0.0, mass_scale: float = 1.0,
                 friction: JointFriction | StribeckFriction | None = None,
                 wind: SinusoidalTorques | None = None, base_motion: BaseMotion | None = None,
                 step_s: float = 1e-3, drone: FlownDroneSpec | None = None, gust_seed=0):
        import mujoco
        if step_s <= 0:
            raise ValueError(f"step_s must be > 0, got {step_s}")
        self._mj = mujoco
        self.arm = arm
        self.friction = friction or JointFriction()
        stribeck = isinstance(self.friction, StribeckFriction)
        dry_nm = self.friction.static_nm if stribeck else self.friction.coulomb_nm
        self.drone = drone if drone is not None and drone.flown else None
        self.built = build_mujoco_model(arm, payload_kg, mass_scale,
                                        self.friction.viscous_nm_s_rad, dry_nm, step_s,
                                        0.0 if self.drone else BASE_ARMATURE)
        self._relief = self.friction.relief if stribeck else None
        self.model = self.built.model
        self.data = mujoco.MjData(self.model)
        self.wind = wind
        self.base_motion = base_motion or StaticBase()
        self.step_s = float(step_s)
        self.n = self.model.nv - BASE_NV
        self.t_s = 0.0
        self._stage = None  # (t0, half step, base force (m, 6), τ + wind (m, n)) of one advance
        self._samples = None
        self._last_key = None
        self._scratch = mujoco.MjData(self.model)           # for acceleration()
        self._bias_b = self.data.qfrc_bias[:BASE_NV]        # views into MuJoCo's buffers
        self._applied_b = self.data.qfrc_applied[:BASE_NV]
        self._applied_a = self.data.qfrc_applied[BASE_NV:]
        self.gusts = (DrydenGusts(self.drone.gusts, self.step_s, gust_seed)
                      if self.drone and self.drone.gusts.sigma_m_s > 0 else None)
        self.hover = None
        self._hover_due = False     # the hover wrench is sampled at the next stage (a step's first)
        self._hover_held = np.zeros(BASE_NV)
        self._history = np.empty((0, 1 + BASE_NQ))   # rows: t [s], base pose (7,)
        self._n_history = 0

    # -- state ----------------------------------------------------------------------------
    def reset(self, q_rad, dq_rad_s=None) -> None:
        """Set the arm state at t = 0 (q [rad], q̇ [rad/s], default at rest), the base on its
        prescribed pose and velocity of t = 0."""
        d = self.data
        self._mj.mj_resetData(self.model, d)
        start = self.base_motion.at(0.0)
        qpos, qvel, _ = base_state_to_mujoco(start.q, start.v, start.a)
        d.qpos[:BASE_NQ], d.qvel[:BASE_NV] = qpos[0], qvel[0]
        d.qpos[BASE_NQ:] = np.asarray(q_rad, float).reshape(self.n)
        d.qvel[BASE_NV:] = 0.0 if dq_rad_s is None else np.asarray(dq_rad_s, float).reshape(self.n)
        d.time = 0.0
        self.t_s = 0.0
        self._samples = self._last_key = None
        if self.drone is not None:
            self._start_flying()
        self._mj.mj_kinematics(self.model, d)

    def _start_flying(self) -> None:
        """The hover controller's mass and inertia at the start state, the gusts restarted, the
        pose history begun."""
        mj, m, d = self._mj, self.model, self.data
        mj.mj_forward(m, d)
        full = np.zeros((m.nv, m.nv))
        mj.mj_fullM(m, d, full)
        self.hover = HoverController(self.drone, float(m.body_subtreemass[self.built.drone_body_id]),
                                     np.diag(full)[3:6], d.qpos[:3].copy())
        if self.gusts is not None:
            self.gusts.reset()
        self._history = np.empty((HISTORY_BLOCK, 1 + BASE_NQ))
        self._n_history = 0
        self._record_pose(0.0)

    def _record_pose(self, t_s: float) -> None:
        """Append the flown drone's pose now at time ``t_s`` to the history the pose sensor reads
        (a preallocated array, grown by doubling)."""
        if self._n_history == len(self._history):
            self._history = np.vstack([self._history, np.empty_like(self._history)])
        row = self._history[self._n_history]
        row[0] = t_s
        row[1:] = self.data.qpos[_POSE_ORDER]
        self._n_history += 1

    def _drone_wrench(self, data) -> np.ndarray:
        """The hover controller's wrench on the flown drone's DoFs at MuJoCo's current state."""
        quat = data.qpos[3:7]
        rot = np.zeros(9)
        self._mj.mju_quat2Mat(rot, quat)
        return self.hover.wrench(data.qpos[:3], rot, data.qvel[:3],
                                 data.qvel[3:6], data.qfrc_bias[:BASE_NV])

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of (q [rad], q̇ [rad/s])."""
        return self.data.qpos[BASE_NQ:].copy(), self.data.qvel[BASE_NV:].copy()

    # -- dynamics -------------------------------------------------------------------------
    def _control(self, model, data) -> None:
        """mjcb_control: the base force of the prescribed motion (or the flown drone's hover
        wrench, sampled at a step's first stage and held over its four, plus the gusts) and the
        arm's joint torques at the stage time ``data.time`` (written through views into
        ``qfrc_applied``)."""
        t0, half, force, ext = self._stage
        j = int(round((data.time - t0) / half))
        if self.drone is None:
            np.add(force[j], self._bias_b, out=self._applied_b)
        else:
            if self._hover_due:      # the first stage of mj_step: MuJoCo's state at the step start
                self._hover_held = self._drone_wrench(data)
                self._hover_due = False
            np.add(force[j], self._hover_held, out=self._applied_b)
        if self._relief is None:
            self._applied_a[:] = ext[j]
        else:
            np.add(ext[j], self._relief(data.qvel[BASE_NV:]), out=self._applied_a)

    def _stage_inputs(self, t0: float, n_steps: int, h: float):
        """A·a_b (base force) and wind at the 2 n + 1 stage times of the period starting at
        ``t0``: views into arrays sampled :data:`SAMPLE_PERIODS` periods ahead when the period is
        steady (one vectorised base-motion call instead of one per period)."""
        key, cache = (n_steps, h), self._samples
        if cache is not None and cache[0] == key:
            period = n_steps * h
            p = int(round((t0 - cache[1]) / period))
            if 0 <= p < cache[2] and abs(cache[1] + p * period - t0) <= 1e-9 * max(1.0, t0):
                sl = slice(2 * n_steps * p, 2 * n_steps * (p + 1) + 1)
                return cache[3][sl], cache[4][sl]
        periods = SAMPLE_PERIODS if key == self._last_key else 1
        self._last_key = key
        times = t0 + 0.5 * h * np.arange(2 * n_steps * periods + 1)
        if self.drone is None:
            base = self.base_motion.at_many(times)
            _, _, base_acc = base_state_to_mujoco(base.q, base.v, base.a)
            base_force = BASE_ARMATURE * base_acc
        else:
            base_force = np.zeros((len(times), BASE_NV))
            if self.gusts is not None:
                base_force[:, :3] = self.gusts.force(times)
        wind = self.wind.many(times) if self.wind is not None else np.zeros((len(times), self.n))
        self._samples = (key, t0, periods, base_force, wind)
        sl = slice(0, 2 * n_steps + 1)
        return self._samples[3][sl], wind[sl]

    def advance(self, tau_nm, duration_s: float) -> None:
        """Integrate for ``duration_s`` [s] with ``tau_nm`` [N·m] held constant: ceil(duration /
        step_s) equal MuJoCo RK4 steps; the base acceleration and the wind are taken at the
        stage times t0 + j·h/2."""
        if duration_s <= 0:
            return
        mj, m, d = self._mj, self.model, self.data
        n_steps = max(1, int(np.ceil(duration_s / self.step_s - 1e-9)))
        h = duration_s / n_steps
        t0 = self.t_s
        force, wind = self._stage_inputs(t0, n_steps, h)
        self._stage = (t0, 0.5 * h, force, wind + np.asarray(tau_nm, float).reshape(self.n))
        m.opt.timestep = h
        d.time = t0
        with _STEPPING:
            previous = mj.get_mjcb_control()
            mj.set_mjcb_control(self._control)
            try:
                for i in range(n_steps):
                    self._hover_due = True
                    mj.mj_step(m, d)
                    d.time = t0 + (i + 1) * h  # no drift of the summed steps
                    if self.drone is not None:
                        self._record_pose(d.time)
            finally:
                mj.set_mjcb_control(previous)
                m.opt.timestep = self.step_s
        self.t_s = t0 + n_steps * h
        mj.mj_kinematics(m, d)

    def acceleration(self, t_s: float, q, dq, tau_nm) -> np.ndarray:
        """q̈ [rad/s²] of the arm at time ``t_s`` with joint torque ``tau_nm`` [N·m] applied (and
        the wind), the base on its prescribed state: MuJoCo's forward dynamics on a scratch
        ``MjData`` (twice: the first gives the base's bias force), friction constraints
        included."""
        mj, m = self._mj, self.model
        d = self._scratch
        if self.drone is not None:
            return self._flown_acceleration(t_s, q, dq, tau_nm)
        base = self.base_motion.at(float(t_s))
        qpos, qvel, qacc = base_state_to_mujoco(base.q, base.v, base.a)
        self._load_scratch(t_s, qpos[0], qvel[0], q, dq, tau_nm)
        mj.mj_forward(m, d)
        d.qfrc_applied[:BASE_NV] = BASE_ARMATURE * qacc[0] + d.qfrc_bias[:BASE_NV]
        mj.mj_forward(m, d)
        return d.qacc[BASE_NV:].copy()

    def _load_scratch(self, t_s: float, base_qpos, base_qvel, q, dq, tau_nm) -> None:
        """The scratch ``MjData`` at time ``t_s``: the base at (``base_qpos``, ``base_qvel``),
        the arm at (q, q̇), the joint torques plus the wind and the friction relief applied, no
        force on the base yet."""
        d = self._scratch
        d.qpos[:BASE_NQ], d.qvel[:BASE_NV] = base_qpos, base_qvel
        d.qpos[BASE_NQ:], d.qvel[BASE_NV:] = np.asarray(q, float), np.asarray(dq, float)
        d.time = float(t_s)
        wind = self.wind(float(t_s)) if self.wind is not None else 0.0
        d.qfrc_applied[:] = 0.0
        d.qfrc_applied[BASE_NV:] = np.asarray(tau_nm, float) + wind
        if self._relief is not None:
            d.qfrc_applied[BASE_NV:] += self._relief(d.qvel[BASE_NV:])

    def _flown_acceleration(self, t_s: float, q, dq, tau_nm) -> np.ndarray:
        """q̈ of the arm with the flown drone in its current state (hover wrench and gusts)."""
        mj, m, d = self._mj, self.model, self._scratch
        self._load_scratch(t_s, self.data.qpos[:BASE_NQ], self.data.qvel[:BASE_NV], q, dq, tau_nm)
        mj.mj_forward(m, d)
        d.qfrc_applied[:BASE_NV] = self._drone_wrench(d)
        if self.gusts is not None:
            d.qfrc_applied[:3] += self.gusts.force([max(0.0, float(t_s))])[0]
        mj.mj_forward(m, d)
        return d.qacc[BASE_NV:].copy()

    # -- derived quantities ---------------------------------------------------------------
    def holding_torque(self, q_rad) -> np.ndarray:
        """The torque that holds the loaded arm at rest at ``q_rad`` with the base static at its
        pose of t = 0: MuJoCo's bias force (gravity) at zero velocity [N·m]."""
        d = self._mj.MjData(self.model)
        start = self.base_motion.at(0.0)
        qpos, _, _ = base_state_to_mujoco(start.q, start.v, start.a)
        d.qpos[:BASE_NQ] = qpos[0]
        d.qpos[BASE_NQ:] = np.asarray(q_rad, float).reshape(self.n)
        self._mj.mj_forward(self.model, d)
        return d.qfrc_bias[BASE_NV:].copy()

    def wrist_position(self) -> np.ndarray:
        """Wrist-centre position (3,) in the arm base frame [m] (MuJoCo's kinematics)."""
        d, b = self.data, self.built.arm_base_body_id
        rot = d.xmat[b].reshape(3, 3)
        return rot.T @ (d.site_xpos[self.built.wrist_site_id] - d.xpos[b])

    def wrist_position_world(self) -> np.ndarray:
        """Wrist-centre position (3,) in the world frame [m]."""
        return self.data.site_xpos[self.built.wrist_site_id].copy()

    def wrist_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """(:meth:`wrist_position`, :meth:`wrist_position_world`) [m]: MuJoCo's kinematics of
        the last step, already computed."""
        return self.wrist_position(), self.wrist_position_world()

    def base_pose(self) -> np.ndarray:
        """Pose (7,) of the drone base in the world now, as MuJoCo integrated it: xyz [m] +
        quaternion xyzw."""
        return self.data.qpos[_POSE_ORDER]

    def base_poses_at(self, t_s) -> np.ndarray:
        """Poses (n, 7) of the drone base at times ``t_s`` (n,) [s] (what a pose sensor sees):
        the prescribed motion; a flown drone's integrated poses, linearly interpolated and
        renormalised (its start pose before t = 0, the latest pose beyond ``t_s``; before the
        first ``reset`` the hover pose)."""
        t = np.atleast_1d(np.asarray(t_s, float))
        if self.drone is None or not self._n_history:
            return self.base_motion.at_many(t).q
        hist = self._history[:self._n_history]
        poses = np.column_stack([np.interp(t, hist[:, 0], hist[:, 1 + j]) for j in range(7)])
        poses[:, 3:] /= np.linalg.norm(poses[:, 3:], axis=1, keepdims=True)
        return poses

    def info(self) -> dict:
        """What the plant is, for the run's metrics (JSON-able)."""
        m = self.model
        return {"engine": self.engine, "mujoco_version": self._mj.__version__,
                "integrator": "RK4", "step_s": self.step_s,
                "friction": "damping + frictionloss" + (" + Stribeck relief" if self._relief
                                                        else ""), "base": self._base_info(),
                "nq": int(m.nq), "nv": int(m.nv)}

    def _base_info(self) -> str:
        if self.drone is None:
            return f"free joint, armature {BASE_ARMATURE:g}, prescribed acceleration"
        g, d = self.drone.gusts, self.drone
        return (f"flown: free body, hover loop {d.position_hz:g} Hz / {d.attitude_hz:g} Hz"
                f"{'' if d.hover else ' (off)'}, gusts σ {g.sigma_m_s:g} m/s, "
                f"T {g.time_constant_s:g} s, drag {g.drag_n_s_m:g} N·s/m")


def make_mujoco_plant(arm: Arm, spec, friction, wind, base_motion,
                      drone: FlownDroneSpec | None = None, gust_seed=0) -> MujocoPlant:
    """The MuJoCo plant of a scenario's ``[plant]`` table ``spec`` (payload, mass scale, step),
    with its drone (prescribed ``base_motion``, or ``drone`` flown, its gusts from ``gust_seed``).

    Raises:
        ConfigError: without the mujoco package; with ``two_way_coupling`` (on this engine the
            drone is coupled when it is flown).
    """
    try:
        import mujoco  # noqa: F401  (the optional dependency, named in the error)
    except ImportError as exc:
        raise ConfigError("plant.engine", '"mujoco" needs the mujoco package (pip install '
                          '"ama-pin[mujoco]")', "scenario") from exc
    if spec.two_way_coupling:
        raise ConfigError("plant.two_way_coupling", 'not available with engine = "mujoco"; '
                          'there the arm moves the drone when it is flown ([drone] model = '
                          '"flown")', "scenario")
    return MujocoPlant(arm, spec.payload_kg, spec.link_mass_scale, friction, wind, base_motion,
                       spec.step_s, drone, gust_seed)
