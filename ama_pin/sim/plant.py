"""The simulated arm: full Pinocchio dynamics of the loaded arm beneath a moving drone base.

Equation of motion (floating-base model of :mod:`ama_pin.model.aerial`, base block b, arm block a)::

    [M_bb M_ba] [a_b]   [h_b]   [f_b]
    [M_ab M_aa] [q̈  ] + [h_a] = [τ + d(t) − τ_f(q̇)]

The base motion is prescribed (:mod:`ama_pin.sim.base_motion`): q_b(t), v_b(t), a_b(t) are inputs,
f_b is whatever wrench the drone exerts to follow them. The arm rows give

    q̈ = M_aa⁻¹ (τ + d(t) − τ_f(q̇) − RNEA_a(q, v, [a_b; 0]))

where RNEA with the base acceleration given and q̈ = 0 returns exactly M_ab a_b + h_a (gravity,
Coriolis and the base's inertial forces on the arm). M_aa comes from CRBA on the same model.
The state (q, q̇) is integrated by classical RK4 with step ``step_s`` (1 ms); the torque τ is held
constant over :meth:`Plant.advance`, the wind d(t) and the base motion are evaluated at each RK4
stage time.

Optionally (``coupling``) the base is integrated too, held by the drone's hover loop
(:mod:`ama_pin.sim.coupling`): the arm's reaction wrench then moves the drone. The whole
floating state is then integrated by RK4 on the manifold (Runge–Kutta–Munthe-Kaas on the base's
SE(3), :meth:`Plant._advance_coupled`).

Three implementations of the prescribed-base RK4 give the same numbers: the compiled stages
(:mod:`ama_pin.sim.compiled_plant`: one C++ call per control period, Pinocchio's RNEA and CRBA
inside; the default where the extension is built), the lean Python RK4 (:meth:`Plant.advance`
with ``rk4="python"``, or where the extension is not built) and :class:`ReferencePlant`, the
first implementation and the oracle of both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ama_pin.model.kinematics import wrist_position
from ama_pin.model.robot import Arm
from ama_pin.sim.base_motion import BaseMotion, BaseState, StaticBase
from ama_pin.sim.compiled_plant import CompiledStages, compiled_stages
from ama_pin.sim.coupling import HoverLoop, HoverLoopGains
from ama_pin.sim.disturbance import JointFriction, SinusoidalTorques
from ama_pin.model.aerial import mount_arm_on_drone


SAMPLE_PERIODS = 100
"""Control periods of base motion and wind sampled ahead in one vectorised call."""

RK4_IMPLEMENTATIONS = ("auto", "compiled", "python")
"""How :meth:`Plant.advance` integrates a prescribed base: ``auto`` the compiled stages where the
extension is built (else Python, noted once), ``compiled`` only them (an error where not built),
``python`` the lean Python RK4."""


class Plant:
    """The loaded arm under the drone, integrated at ``step_s``.

    Args:
        arm: the arm (its nominal model is not changed).
        payload_kg: point mass at the wrist centre [kg].
        mass_scale: factor on every link mass and inertia.
        friction: joint friction (default: none).
        wind: external joint torques d(t) (default: none).
        base_motion: prescribed drone base motion (default: static hover).
        step_s: integration step [s].
        coupling: the drone's hover-loop gains for two-way coupling (None: the base motion is
            prescribed, the arm does not move the drone).
        rk4: the prescribed base's RK4, one of :data:`RK4_IMPLEMENTATIONS` (the same numbers
            to round-off; the coupled base always runs in Python).
    """

    engine = "pinocchio"

    def __init__(self, arm: Arm, payload_kg: float = 0.0, mass_scale: float = 1.0,
                 friction: JointFriction | None = None, wind: SinusoidalTorques | None = None,
                 base_motion: BaseMotion | None = None, step_s: float = 1e-3,
                 coupling: HoverLoopGains | None = None, rk4: str = "auto"):
        if step_s <= 0:
            raise ValueError(f"step_s must be > 0, got {step_s}")
        if rk4 not in RK4_IMPLEMENTATIONS:
            raise ValueError(f"rk4 must be one of {', '.join(RK4_IMPLEMENTATIONS)}, got {rk4!r}")
        self._rk4 = rk4
        self._stages: CompiledStages | None | bool = False   # False: not looked up yet
        self.arm = arm
        self.arm_model = arm.with_payload(payload_kg, mass_scale)
        self.mounted = mount_arm_on_drone(self.arm_model)
        self._arm_in_root = _arm_in_root(self.mounted)
        self._wrist_fk = (arm.model, arm.model.createData(), arm.wrist_frame_id)
        self.model = self.mounted.model
        self.data = self.model.createData()
        self.friction = friction or JointFriction()
        self.wind = wind
        self.base_motion = base_motion or StaticBase()
        self.step_s = float(step_s)
        self.n = self.mounted.n_arm
        self._nb = self.mounted.base_nv
        self._zero_acc = np.zeros(self.model.nv)
        self._qf = np.zeros(self.model.nq)
        self._vf = np.zeros(self.model.nv)
        self._af = np.zeros(self.model.nv)
        self._upper = np.triu(np.ones((self.n, self.n), bool))
        self._nqb = self.model.nq - self.n
        self.t_s = 0.0
        self._q = np.zeros(self.n)
        self._dq = np.zeros(self.n)
        self._samples = None
        self._last_key = None
        self.coupling = coupling
        self._hover: HoverLoop | None = None
        self._start: tuple | None = None     # (base motion, its state at t = 0)
        self._base_q = self._start_base().q.copy()
        self._base_v = self._start_base().v.copy()
        self._base_now = self._base_q.copy()  # prescribed pose at t_s (the last stage sample)
        self._base_history: list[tuple[float, np.ndarray]] = []

    # -- state ----------------------------------------------------------------------------
    def reset(self, q_rad, dq_rad_s=None) -> None:
        """Set the arm state at t = 0 (q [rad], q̇ [rad/s], default at rest)."""
        self._q = np.array(q_rad, dtype=float).reshape(self.n)
        self._dq = (np.zeros(self.n) if dq_rad_s is None
                    else np.array(dq_rad_s, dtype=float).reshape(self.n))
        self.t_s = 0.0
        self._samples = None
        self._last_key = None
        start = self._start_base()
        self._base_q, self._base_v = start.q.copy(), start.v.copy()
        self._base_now = self._base_q.copy()
        self._base_history = [(0.0, self._base_q.copy())]
        if self.coupling is not None:
            self._hover = HoverLoop(self.model, self._q, self._base_q, self.coupling)

    def _start_base(self) -> BaseState:
        """The base motion's state at t = 0, evaluated once per base motion (a prescribed
        motion is a frozen value; its arrays are handed out read-only)."""
        if self._start is None or self._start[0] is not self.base_motion:
            start = self.base_motion.at(0.0)
            for arr in (start.q, start.v, start.a):
                arr.setflags(write=False)
            self._start = (self.base_motion, start)
        return self._start[1]

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of (q [rad], q̇ [rad/s])."""
        return self._q.copy(), self._dq.copy()

    # -- dynamics -------------------------------------------------------------------------
    def _acc(self, q, dq, tau_ext, base_q, base_v, base_a) -> np.ndarray:
        """q̈ from the arm rows of the floating model, the base's q, v, a given."""
        nqb, nb = self._nqb, self._nb
        qf, vf, af = self._qf, self._vf, self._af
        qf[:nqb], qf[nqb:] = base_q, q
        vf[:nb], vf[nb:] = base_v, dq
        af[:nb] = base_a
        rhs = tau_ext - pin.rnea(self.model, self.data, qf, vf, af)[nb:] - self.friction(dq)
        m = pin.crba(self.model, self.data, qf)[nb:, nb:]  # upper triangle filled
        if self.n == 3:
            return _solve_sym3(m, rhs)
        return np.linalg.solve(np.where(self._upper, m, m.T), rhs)

    def acceleration(self, t_s: float, q, dq, tau_nm) -> np.ndarray:
        """q̈ [rad/s²] of the arm at time ``t_s`` with joint torque ``tau_nm`` [N·m] applied."""
        base = self.base_motion.at(t_s)
        tau = np.asarray(tau_nm, float) + (self.wind(t_s) if self.wind is not None else 0.0)
        return self._acc(np.asarray(q, float), np.asarray(dq, float), tau, base.q, base.v, base.a)

    def advance(self, tau_nm, duration_s: float) -> None:
        """Integrate for ``duration_s`` [s] with ``tau_nm`` [N·m] held constant (classical RK4).

        The duration is divided into ceil(duration_s / step_s) equal steps h; the base motion and
        the wind are evaluated at the stage times t0 + j·h/2, sampled ahead for
        :data:`SAMPLE_PERIODS` periods in one vectorised call (:meth:`_stage_inputs`). The
        compiled stages (:mod:`~ama_pin.sim.compiled_plant`) then run the whole period in one
        C++ call; the lean Python RK4 runs its glue on Python floats (3 joints), with
        Pinocchio's RNEA and CRBA on preallocated configuration, velocity and acceleration
        vectors: both the same arithmetic as :class:`ReferencePlant` without its per-stage
        arrays. With two-way ``coupling`` the base
        is integrated too: both plants take the same general path (:meth:`_advance_coupled`).
        """
        if duration_s <= 0:
            return
        if self.coupling is not None:
            return self._advance_coupled(np.asarray(tau_nm, float).reshape(self.n), duration_s)
        n_steps = max(1, math.ceil(duration_s / self.step_s - 1e-9))
        h = duration_s / n_steps
        fb = self.friction
        if type(fb) is not JointFriction:
            return ReferencePlant.advance(self, tau_nm, duration_s)
        t0 = self.t_s
        stages = self._compiled()
        if stages is not None:
            bq, bv, ba, wind = self._stage_inputs(t0, n_steps, h)
            tau = np.ascontiguousarray(tau_nm, dtype=float).reshape(self.n)
            stages.advance(self._q, self._dq, tau, bq, bv, ba, wind, h, n_steps,
                           fb.viscous_nm_s_rad, fb.coulomb_nm, fb.smoothing_rad_s)
            self._base_now = bq[2 * n_steps].copy()
            self.t_s = t0 + n_steps * h
            return None
        if self.n != 3:
            return ReferencePlant.advance(self, tau_nm, duration_s)
        bq, bv, ba, wind = self._stage_inputs(t0, n_steps, h)
        tau = np.asarray(tau_nm, float).reshape(3)
        ext = (wind + tau).tolist()
        model, data = self.model, self.data
        rnea, crba = pin.rnea, pin.crba
        qf, vf, af = self._qf, self._vf, self._af
        nqb, nb = self._nqb, self._nb
        qa, va = qf[nqb:], vf[nb:]
        b_visc, c_coul, eps = fb.viscous_nm_s_rad, fb.coulomb_nm, fb.smoothing_rad_s
        tanh = math.tanh

        def acc(j, q0, q1, q2, v0, v1, v2):
            qf[:nqb] = bq[j]
            qa[0], qa[1], qa[2] = q0, q1, q2
            vf[:nb] = bv[j]
            va[0], va[1], va[2] = v0, v1, v2
            af[:nb] = ba[j]
            r = rnea(model, data, qf, vf, af)[nb:].tolist()
            (a, b, c), (_, d, e), (_, _, f) = crba(model, data, qf)[nb:, nb:].tolist()
            tx = ext[j]
            r0 = tx[0] - r[0] - (b_visc * v0 + c_coul * tanh(v0 / eps))
            r1 = tx[1] - r[1] - (b_visc * v1 + c_coul * tanh(v1 / eps))
            r2 = tx[2] - r[2] - (b_visc * v2 + c_coul * tanh(v2 / eps))
            c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
            c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
            det = a * c00 + b * c01 + c * c02
            return ((c00 * r0 + c01 * r1 + c02 * r2) / det, (c01 * r0 + c11 * r1 + c12 * r2) / det,
                    (c02 * r0 + c12 * r1 + c22 * r2) / det)

        q0, q1, q2 = self._q.tolist()
        v0, v1, v2 = self._dq.tolist()
        hh, h6 = 0.5 * h, h / 6.0
        for i in range(n_steps):
            j0, j1, j2 = 2 * i, 2 * i + 1, 2 * i + 2
            a0, a1, a2 = acc(j0, q0, q1, q2, v0, v1, v2)                     # k1 (q̇ = v)
            b0, b1, b2 = v0 + hh * a0, v1 + hh * a1, v2 + hh * a2           # k2q
            c0, c1, c2 = acc(j1, q0 + hh * v0, q1 + hh * v1, q2 + hh * v2, b0, b1, b2)
            d0, d1, d2 = v0 + hh * c0, v1 + hh * c1, v2 + hh * c2           # k3q
            e0, e1, e2 = acc(j1, q0 + hh * b0, q1 + hh * b1, q2 + hh * b2, d0, d1, d2)
            g0, g1, g2 = v0 + h * e0, v1 + h * e1, v2 + h * e2              # k4q
            k0, k1, k2 = acc(j2, q0 + h * d0, q1 + h * d1, q2 + h * d2, g0, g1, g2)
            q0 = q0 + h6 * (v0 + 2 * b0 + 2 * d0 + g0)
            q1 = q1 + h6 * (v1 + 2 * b1 + 2 * d1 + g1)
            q2 = q2 + h6 * (v2 + 2 * b2 + 2 * d2 + g2)
            v0 = v0 + h6 * (a0 + 2 * c0 + 2 * e0 + k0)
            v1 = v1 + h6 * (a1 + 2 * c1 + 2 * e1 + k1)
            v2 = v2 + h6 * (a2 + 2 * c2 + 2 * e2 + k2)
        self._q = np.array((q0, q1, q2))
        self._dq = np.array((v0, v1, v2))
        self._base_now = bq[2 * n_steps].copy()
        self.t_s = t0 + n_steps * h

    def _stage_inputs(self, t0: float, n_steps: int, h: float):
        """Base q, v, a and wind at the 2 n + 1 stage times of the period starting at ``t0``
        (views into arrays sampled for :data:`SAMPLE_PERIODS` periods ahead)."""
        key = (n_steps, h)
        cache = self._samples
        if cache is not None and cache[0] == key:
            period = n_steps * h
            p = int(round((t0 - cache[1]) / period))
            if 0 <= p < cache[2] and abs(cache[1] + p * period - t0) <= 1e-9 * max(1.0, t0):
                j = 2 * n_steps * p
                sl = slice(j, j + 2 * n_steps + 1)
                return cache[3][sl], cache[4][sl], cache[5][sl], cache[6][sl]
        # sample ahead only for a steady period (the same one as last call): a caller with
        # varying durations (the motor emulator, in wall-clock time) gets this period only
        periods = SAMPLE_PERIODS if key == self._last_key else 1
        self._last_key = key
        times = t0 + 0.5 * h * np.arange(2 * n_steps * periods + 1)
        base = self.base_motion.at_many(times)
        wind = self.wind.many(times) if self.wind is not None else np.zeros((len(times), self.n))
        bq, bv, ba, wind = (np.ascontiguousarray(x, dtype=float)
                            for x in (base.q, base.v, base.a, wind))
        self._samples = (key, t0, periods, bq, bv, ba, wind)
        sl = slice(0, 2 * n_steps + 1)
        return bq[sl], bv[sl], ba[sl], wind[sl]

    def _compiled(self) -> CompiledStages | None:
        """The compiled stages of this plant (looked up on first use), or None: Python."""
        if self._stages is False:
            self._stages = None if self._rk4 == "python" else compiled_stages(self.model, self.n)
            if self._stages is None and self._rk4 == "compiled":
                raise RuntimeError("rk4='compiled': the compiled plant is not built or does "
                                   "not know a joint of this model; use rk4='auto'")
        return self._stages

    @property
    def rk4(self) -> str:
        """Which RK4 integrates the prescribed base: ``"compiled"`` or ``"python"``."""
        return "python" if self._compiled() is None else "compiled"

    # -- two-way coupling -----------------------------------------------------------------
    def _full_acc(self, qf, vf, tau_ext, desired) -> np.ndarray:
        """v̇ (9,) of the whole floating model: drone wrench from the hover loop, arm torques."""
        nqb, nb = self._nqb, self._nb
        wrench = self._hover.wrench(qf[:nqb], vf[:nb], desired)
        arm_tau = tau_ext - self.friction(vf[nb:])
        return pin.aba(self.model, self.data, qf, vf, np.concatenate([wrench, arm_tau]))

    def _advance_coupled(self, tau, duration_s: float) -> None:
        """RK4 on the full state, on the manifold: Runge–Kutta–Munthe-Kaas, each stage's
        configuration q0 ⊕ Θ_i (``pin.integrate``) and its velocity mapped back to the tangent
        space at q0 through dexp⁻¹ (``Jexp6(Θ_i)⁻¹`` on the base's twist; the arm's joints are
        Euclidean). Summing the stages' twists without that map, as classical RK4 in a vector
        space does, is only second order in the base's rotation."""
        n_steps = max(1, int(np.ceil(duration_s / self.step_s - 1e-9)))
        h = duration_s / n_steps
        t0 = self.t_s
        times = t0 + 0.5 * h * np.arange(2 * n_steps + 1)
        desired = self.base_motion.at_many(times)
        wind = self.wind.many(times) if self.wind is not None else np.zeros((len(times), 1))
        tau_ext = tau + wind
        nqb, nb = self._nqb, self._nb
        qf = np.concatenate([self._base_q, self._q])
        vf = np.concatenate([self._base_v, self._dq])
        integrate, model = pin.integrate, self.model

        def acc(q, v, j):
            return self._full_acc(q, v, tau_ext[j], _Desired(desired.q[j], desired.v[j],
                                                            desired.a[j]))

        def tangent(theta, v):          # Θ̇ of q0 ⊕ Θ moving at v
            out = v.copy()
            out[:nb] = np.linalg.solve(pin.Jexp6(theta[:nb]), v[:nb])
            return out

        for i in range(n_steps):
            j0, j1, j2 = 2 * i, 2 * i + 1, 2 * i + 2
            k1v = acc(qf, vf, j0)
            th2 = 0.5 * h * vf
            v2 = vf + 0.5 * h * k1v
            k2v = acc(integrate(model, qf, th2), v2, j1)
            d2 = tangent(th2, v2)
            th3 = 0.5 * h * d2
            v3 = vf + 0.5 * h * k2v
            k3v = acc(integrate(model, qf, th3), v3, j1)
            d3 = tangent(th3, v3)
            th4 = h * d3
            v4 = vf + h * k3v
            k4v = acc(integrate(model, qf, th4), v4, j2)
            d4 = tangent(th4, v4)
            qf = integrate(model, qf, h / 6.0 * (vf + 2 * d2 + 2 * d3 + d4))
            vf = vf + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
            self._base_history.append((t0 + (i + 1) * h, qf[:nqb].copy()))
        self._base_q, self._q = qf[:nqb].copy(), qf[nqb:].copy()
        self._base_v, self._dq = vf[:nb].copy(), vf[nb:].copy()
        self.t_s = t0 + n_steps * h

    # -- derived quantities ---------------------------------------------------------------
    def holding_torque(self, q_rad) -> np.ndarray:
        """The torque that holds the loaded plant at rest at ``q_rad`` with the base static at
        its pose of t = 0 (gravity of the loaded arm in the tilted base; friction is zero at
        rest; wind and base acceleration are excluded) [N·m]."""
        base = self._start_base()
        q = np.asarray(q_rad, float).reshape(self.n)
        qf = np.concatenate([base.q, q])
        return pin.rnea(self.model, self.data, qf, np.zeros(self.model.nv),
                        self._zero_acc)[self._nb:].copy()

    def info(self) -> dict:
        """What the plant is, for the run's metrics (JSON-able)."""
        return {"engine": self.engine, "integrator": "RK4", "step_s": self.step_s,
                "friction": ("viscous + tanh Coulomb" if type(self.friction) is JointFriction
                             else type(self.friction).__name__),
                "base": "coupled (hover loop)" if self.coupling is not None else "prescribed"}

    def wrist_position(self) -> np.ndarray:
        """Wrist-centre position (3,) in the arm base frame (the tracking frame) [m]."""
        return wrist_position(self.arm, self._q)

    def base_pose(self) -> np.ndarray:
        """Pose (7,) of the drone base in the world now: xyz [m] + quaternion xyzw (prescribed:
        the base motion at the last RK4 stage, i.e. at ``t_s``, sampled with the stages)."""
        if self.coupling is not None:
            return self._base_q.copy()
        return self._base_now.copy()

    def base_poses_at(self, t_s) -> np.ndarray:
        """Poses (n, 7) of the drone base at times ``t_s`` (n,) [s] (what a pose sensor sees;
        coupled: interpolated in the integrated history, the prescribed motion before t = 0)."""
        t = np.atleast_1d(np.asarray(t_s, float))
        poses = self.base_motion.at_many(t).q
        if self.coupling is None or len(self._base_history) < 2:
            return poses
        times = np.array([h[0] for h in self._base_history])
        hist = np.array([h[1] for h in self._base_history])
        later = t >= 0.0
        for j in range(7):
            poses[later, j] = np.interp(t[later], times, hist[:, j])
        poses[later, 3:] /= np.linalg.norm(poses[later, 3:], axis=1, keepdims=True)
        return poses

    def wrist_position_world(self) -> np.ndarray:
        """Wrist-centre position (3,) in the world frame [m] (the drone's motion included)."""
        qf = np.concatenate([self.base_pose(), self._q])
        pin.framesForwardKinematics(self.model, self.data, qf)
        return self.data.oMf[self.mounted.wrist_frame_id].translation.copy()

    def wrist_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """Wrist-centre position (3,) in the arm base frame and in the world [m], from one
        forward kinematics: the world point is the arm-frame point (:meth:`wrist_position`)
        carried by the base pose and the fixed placement of the arm's base in the drone's
        root joint, w = M_base · M_arm · p (:meth:`wrist_position_world`'s point to round-off:
        the same transforms, multiplied in another order)."""
        model, data, frame = self._wrist_fk                       # = wrist_position(arm, q)
        pin.forwardKinematics(model, data, self._q)
        p = pin.updateFramePlacement(model, data, frame).translation.copy()
        pose = self._base_q if self.coupling is not None else self._base_now
        return p, (pin.XYZQUATToSE3(pose) * self._arm_in_root).act(p)


class ReferencePlant(Plant):
    """The plant as first written (the oracle of :class:`Plant`'s lean RK4): base motion and
    wind sampled per period, numpy arithmetic on each stage. Same physics, slower."""

    def advance(self, tau_nm, duration_s: float) -> None:
        """Integrate for ``duration_s`` [s] with ``tau_nm`` [N·m] held constant (classical RK4).

        The duration is divided into ceil(duration_s / step_s) equal steps h; the base motion and
        the wind are evaluated (vectorised) at the stage times t0 + j·h/2 of the whole interval.
        """
        if duration_s <= 0:
            return
        if self.coupling is not None:
            return self._advance_coupled(np.asarray(tau_nm, float).reshape(self.n), duration_s)
        tau = np.asarray(tau_nm, float).reshape(self.n)
        n_steps = max(1, int(np.ceil(duration_s / self.step_s - 1e-9)))
        h = duration_s / n_steps
        t0 = self.t_s
        times = t0 + 0.5 * h * np.arange(2 * n_steps + 1)
        base = self.base_motion.at_many(times)
        bq, bv, ba = base.q, base.v, base.a
        wind = self.wind.many(times) if self.wind is not None else np.zeros((len(times), 1))
        tau_ext = tau + wind
        q, dq, acc = self._q, self._dq, self._acc
        for i in range(n_steps):
            j0, j1, j2 = 2 * i, 2 * i + 1, 2 * i + 2
            k1v = acc(q, dq, tau_ext[j0], bq[j0], bv[j0], ba[j0])
            k2q = dq + 0.5 * h * k1v
            k2v = acc(q + 0.5 * h * dq, k2q, tau_ext[j1], bq[j1], bv[j1], ba[j1])
            k3q = dq + 0.5 * h * k2v
            k3v = acc(q + 0.5 * h * k2q, k3q, tau_ext[j1], bq[j1], bv[j1], ba[j1])
            k4q = dq + h * k3v
            k4v = acc(q + h * k3q, k4q, tau_ext[j2], bq[j2], bv[j2], ba[j2])
            q = q + h / 6.0 * (dq + 2 * k2q + 2 * k3q + k4q)
            dq = dq + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
        self._q, self._dq = q, dq
        self._base_now = bq[-1].copy()
        self.t_s = t0 + n_steps * h


@dataclass(frozen=True)
class _Desired:
    """The hover loop's commanded base state at one stage time (q, v, a)."""

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray


def _arm_in_root(mounted) -> pin.SE3:
    """Placement of the arm's base (its model's universe, the frame of :meth:`Plant.wrist_position`)
    in the drone's free-flyer joint: the drone frame it hangs from, then the mount
    (``pinocchio.appendModel``'s placement)."""
    frame = mounted.model.frames[mounted.base_frame_id]
    if frame.parentJoint != 1:
        raise ValueError(f"the drone frame {frame.name!r} is not on the root joint")
    return frame.placement * mounted.mount


def _solve_sym3(m_upper: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """x = M⁻¹ rhs for a symmetric positive-definite 3 × 3 M given by its upper triangle.

    The adjugate in plain floats: several times cheaper than ``numpy.linalg.solve`` on 3 × 3,
    and this runs 20,000 times per simulated 5 s.
    """
    (a, b, c), (_, d, e), (_, _, f) = m_upper.tolist()
    r0, r1, r2 = rhs.tolist()
    c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
    c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
    det = a * c00 + b * c01 + c * c02
    return np.array([c00 * r0 + c01 * r1 + c02 * r2, c01 * r0 + c11 * r1 + c12 * r2,
                     c02 * r0 + c12 * r1 + c22 * r2]) / det
