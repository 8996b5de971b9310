"""The MPC controller (paper Eq. 17–23, incremental input, u(k−1) in the model).

Each step: measured state → (optional) lumped-uncertainty estimate τ_e → prediction model
linearised and discretised about (q, q̇, u(k−1)) with τ_e as a known torque → condensed QP over
the blocked moves → u(k) = u(k−1) + Δu*(0). Both limits are QP constraints on every step of the
horizon, so the QP's own command u(k−1) + Δu*(0) obeys them (to the solver's tolerance; it is
reported as ``ControlOutput.tau_unclipped_nm`` and the loop counts a violation on it); the torque
returned is that command clipped into the limits. If the QP fails, the previous torque is held
(inside the limits) and the failure is counted.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ama_pin.core.protocols import ControlOutput, Measurement, MovingReference, StepRows
from ama_pin.control.base_feedforward import BaseFeedForward
from ama_pin.control.estimation import UncertaintyEstimator
from ama_pin.control.kernels import (SOLVER_ACTIVE_SET, SOLVER_NONE, SOLVER_PROXQP, CompiledMPC,
                                     use_compiled)
from ama_pin.control.linear_model import PredictionModelBuilder
from ama_pin.control.mpc_problem import MPCProblem
from ama_pin.control.mpc_qp import QPWorkspace
from ama_pin.control.settings import AT_LIMIT, ControllerSettings, first_order_gain
from ama_pin.core.errors import ConfigError
from ama_pin.model.dynamics import Dynamics
from ama_pin.core.protocols import JointReference



class ControlStats:
    """Counters of one run (reset by ``reset``), held in one int64 array (:attr:`counts`, in the
    order of :data:`FIELDS`) that the compiled step updates in place.

    Attributes:
        steps: control steps taken.
        qp_failures: steps whose QP failed (safe torque held instead).
        du_limit_joint_steps: joint-steps with |Δu| on its limit.
        u_limit_joint_steps: joint-steps with |u| on its limit.
        limited_steps: steps where any joint sat on either limit (the reference asked for more
            than the actuators can give).
        active_set_steps: steps whose QP the warm active set solved (the compiled step).
        proxqp_steps: steps whose QP went to ProxQP (the Python step's every constrained step;
            the compiled step's when the warm active set did not converge).
    """

    FIELDS = ("steps", "qp_failures", "du_limit_joint_steps", "u_limit_joint_steps",
              "limited_steps", "active_set_steps", "proxqp_steps")

    def __init__(self):
        self.counts = np.zeros(len(self.FIELDS), np.int64)

    steps = property(lambda self: int(self.counts[0]))
    qp_failures = property(lambda self: int(self.counts[1]))
    du_limit_joint_steps = property(lambda self: int(self.counts[2]))
    u_limit_joint_steps = property(lambda self: int(self.counts[3]))
    limited_steps = property(lambda self: int(self.counts[4]))
    active_set_steps = property(lambda self: int(self.counts[5]))
    proxqp_steps = property(lambda self: int(self.counts[6]))

    def __repr__(self) -> str:
        return f"ControlStats({', '.join(f'{k}={v}' for k, v in self.as_dict().items())})"

    def as_dict(self) -> dict:
        """{counter: value}."""
        return dict(zip(self.FIELDS, self.counts.tolist()))

    def count(self, du_at_limit: np.ndarray, u_at_limit: np.ndarray, failed: bool,
              solver: int = SOLVER_NONE) -> None:
        """Add one step (``solver``: how its QP was solved, :data:`~ama_pin.control.kernels`'s
        ``SOLVER_*``)."""
        n_du, n_u = sum(du_at_limit.tolist()), sum(u_at_limit.tolist())   # 3 flags: no numpy
        c = self.counts.tolist()
        c[0] += 1
        c[1] += int(failed)
        if solver == SOLVER_ACTIVE_SET:
            c[5] += 1
        elif solver == SOLVER_PROXQP:
            c[6] += 1
        c[2] += n_du
        c[3] += n_u
        c[4] += int(n_du + n_u > 0)
        self.counts[:] = c

    @property
    def slew_saturation_fraction(self) -> float:
        """Fraction of joint-steps with |Δu| on its limit."""
        return self.du_limit_joint_steps / max(3 * self.steps, 1)


class MPCController:
    """Incremental-input MPC on a :class:`Dynamics`, optionally with an uncertainty estimator.

    Args:
        dynamics: the controller's model (full Pinocchio or the paper's nominal one).
        settings: controller settings (MPC, limits).
        estimator: lumped-uncertainty estimate added to the model as a known torque (MPC + RBF,
            MPC + RBF + DOB); None for plain MPC.
        name: the controller's name in logs.
        base_feedforward: the drone base's torque on the arm, added to the model when the
            measurement carries the base state (None: the base is ignored).

    A :class:`~ama_pin.core.protocols.MovingReference` is read afresh over the horizon at every
    step (the loop re-plans it before the step); a fixed :class:`JointReference` once, at reset.
    """

    def __init__(self, dynamics: Dynamics, settings: ControllerSettings | None = None,
                 estimator: UncertaintyEstimator | None = None, name: str = "mpc",
                 base_feedforward: BaseFeedForward | None = None):
        self.settings = settings or ControllerSettings()
        self.dynamics, self.estimator, self.name = dynamics, estimator, name
        self.base_feedforward = base_feedforward
        self.problem = MPCProblem(self.settings.mpc, self.settings.limits)
        self.qp = QPWorkspace(self.problem.constraint_matrix, self.settings.mpc.max_iter,
                              self.settings.mpc.eps_abs, shortcut=True, polish=True)
        self._u_max = self.settings.limits.torque_limit_nm
        self._du_max = self.settings.limits.slew_limit_nm
        self._vel_gain = first_order_gain(self.settings.mpc.velocity_filter_hz,
                                          self.settings.mpc.dt_s)
        self.stats = ControlStats()
        self._reference: JointReference | None = None
        if self.settings.mpc.linearisation not in ("jacobian", "frozen"):
            raise ConfigError("mpc.linearisation", f"expected 'jacobian' or 'frozen', got "
                              f"{self.settings.mpc.linearisation!r}")
        self._frozen = self.settings.mpc.linearisation == "frozen"
        self._model = PredictionModelBuilder(
            dynamics, self.settings.mpc.dt_s, self._frozen,
            None if estimator is None else estimator.mass_offset)
        self._no_extra = np.zeros(3)
        self._no_extra.setflags(write=False)
        self._compiled = CompiledMPC(self) if use_compiled(self.settings.kernel) else None

    def reset(self, reference: JointReference, meas: Measurement, tau_prev_nm: np.ndarray) -> None:
        """Start a run; ``tau_prev_nm`` = u(−1) (clipped into the torque limit)."""
        if abs(reference.dt_s - self.settings.mpc.dt_s) > 1e-9:
            raise ConfigError("mpc.dt_s", f"{self.settings.mpc.dt_s} s ≠ reference period "
                              f"{reference.dt_s} s")
        self._reference = reference
        self._moving = isinstance(reference, MovingReference)
        self._tau_base_prev: np.ndarray | None = None
        x_ref = np.hstack([reference.q_rad, reference.dq_rad_s])
        # padded with the last state: row k + 1 … k + Np is JointReference.window's convention
        n_p = self.settings.mpc.prediction_steps
        self._x_ref = np.vstack([x_ref, np.repeat(x_ref[-1:], n_p + 1, axis=0)])
        self._u_prev = np.clip(np.asarray(tau_prev_nm, float), -self._u_max, self._u_max)
        self._dq_filt = np.asarray(meas.dq_rad_s, float).copy()
        self.stats = ControlStats()
        self._fused_info: dict | None = None
        self.qp.reset()  # no warm start from an earlier run: a reused controller = a fresh one
        if self._compiled is not None:
            self._compiled.reset()
        if self.estimator is not None:
            self.estimator.reset(meas.q_rad, meas.dq_rad_s, self._u_prev)

    ESTIMATE_KEYS = ("f0_hat_nm", "f0_rbf_nm", "f0_dob_nm", "f0_meas_nm")
    """The estimate's info keys (with an estimator), in the order of its rows."""

    def row_layout(self) -> dict | None:
        """The info layout of this run's rows (:class:`~ama_pin.core.protocols.StepRows`) when
        every step runs fused (the compiled step on the nominal model, a fixed reference; the
        base feed-forward then never acts: the loop gives the rows only to a run whose
        measurements carry no base state), else None (:meth:`step` then)."""
        if self._compiled is None or not self._compiled.fused or self._moving:
            return None
        vec3, flag3 = (float, (3,)), (bool, (3,))
        keys = self.ESTIMATE_KEYS if self.estimator is not None else ()
        return {**{key: vec3 for key in keys}, "du_at_limit": flag3, "u_at_limit": flag3,
                **{key: (int, ()) for key in ("qp_iters", "qp_solver", "qp_failures",
                                               "limited_steps")}}

    def bind_rows(self, rows: StepRows) -> Callable[[int, Measurement], None]:
        """The fused step writing into ``rows`` (laid out by :meth:`row_layout`): step k's
        torque, own command, failure flag and info go into row k, the counters into
        :attr:`stats`, with no object made per step (the numbers :meth:`step` returns)."""
        n_p = self.settings.mpc.prediction_steps
        kernel, args, fallback = self._compiled.bind_rows(
            rows, self._u_prev, self._dq_filt, self._vel_gain, self._x_ref,
            len(self._x_ref) - n_p, self.stats.counts)
        as_vector = np.ascontiguousarray

        def step_into(k: int, meas: Measurement) -> None:
            code = kernel(k, as_vector(meas.q_rad, float), as_vector(meas.dq_rad_s, float), *args)
            if code <= 0:                       # left to ProxQP (0), or outside the rows (−1)
                fallback(k, code)

        return step_into

    def step(self, k: int, meas: Measurement) -> ControlOutput:
        """Torque for step k from the measurement at t = k·T."""
        n_p = self.settings.mpc.prediction_steps
        start = min(k + 1, len(self._x_ref) - n_p)
        if self._moving:
            self._refresh_window(start, n_p)
        if self._compiled is not None and self._compiled.fused and (
                self.base_feedforward is None or meas.base is None):
            return self._step_fused(meas, start)
        q = np.asarray(meas.q_rad, float)
        self._dq_filt += self._vel_gain * (np.asarray(meas.dq_rad_s, float) - self._dq_filt)
        dq = self._dq_filt
        info: dict = {}
        tau_extra = self._no_extra
        mass_offset = None
        tau_base = self._base_torque(q, dq, meas)
        u_learn = self._u_prev        # the torque the arm got, less the base's known share
        if tau_base is not None:
            info["tau_base_ff_nm"] = tau_base
            prev = tau_base if self._tau_base_prev is None else self._tau_base_prev
            u_learn = self._u_prev - 0.5 * (prev + tau_base)
            self._tau_base_prev = tau_base
        if self.estimator is not None:
            tau_extra, info_est = self.estimator.update(q, dq, u_learn)
            info.update(info_est)
            mass_offset = self.estimator.mass_offset
        if tau_base is not None:
            tau_extra = tau_extra - tau_base
        if self._compiled is not None:      # the same arithmetic in compiled kernels
            c = self._compiled
            ok, iters, solver = c.step(np.ascontiguousarray(q), dq, self._u_prev, tau_extra,
                                       self._x_ref, start, mass_offset)
            tau, tau_own, du_at, u_at = c.tau.copy(), c.tau_raw.copy(), c.du_at.copy(), c.u_at.copy()
            if not ok:                      # the held torque, as the Python step reports it
                tau_own = tau.copy()
        else:
            ok, iters, tau, tau_own, du_at, u_at = self._step_python(q, dq, tau_extra,
                                                                     mass_offset, start)
            solver = SOLVER_NONE if self._last_unconstrained else SOLVER_PROXQP
        return self._output(tau, tau_own, du_at, u_at, ok, iters, solver, info)

    def _step_fused(self, meas: Measurement, start: int) -> ControlOutput:
        """The compiled step in one kernel call (nominal model, no base torque on this step).

        No per-step containers: the step's info is one dict per run whose arrays are the
        kernel's own buffers (the estimate's rows, the on-the-limit flags; rewritten in place
        by the next step, so a caller that keeps them copies them, as the loop's recorder
        does), and only its four counters are set here."""
        c = self._compiled
        ok, iters, solver = c.fused_step(
            np.ascontiguousarray(meas.q_rad, float), np.ascontiguousarray(meas.dq_rad_s, float),
            self._vel_gain, self._dq_filt, self._u_prev, self._x_ref, start)
        info = self._fused_info
        if info is None:
            info = self._fused_info = {}
            if self.estimator is not None:
                info.update(zip(self.ESTIMATE_KEYS, self.estimator._out))
            info.update({"du_at_limit": c.du_at, "u_at_limit": c.u_at})
        tau = c.tau.copy()
        tau_own = c.tau_raw.copy() if ok else tau.copy()   # failed: the held torque (as Python)
        stats = self.stats
        stats.count(c.du_at, c.u_at, not ok, solver)
        info["qp_iters"], info["qp_solver"] = iters, solver
        info["qp_failures"], info["limited_steps"] = stats.qp_failures, stats.limited_steps
        self._u_prev = tau
        return ControlOutput(tau.copy(), qp_failed=not ok, info=info, tau_unclipped_nm=tau_own)

    def _output(self, tau, tau_own, du_at, u_at, ok, iters, solver, info) -> ControlOutput:
        """Count the step, fill its info, hold u(k) for the next one."""
        self.stats.count(du_at, u_at, not ok, solver)
        info.update({"du_at_limit": du_at, "u_at_limit": u_at, "qp_iters": iters,
                     "qp_solver": solver, "qp_failures": self.stats.qp_failures,
                     "limited_steps": self.stats.limited_steps})
        self._u_prev = tau
        return ControlOutput(tau.copy(), qp_failed=not ok, info=info, tau_unclipped_nm=tau_own)

    def _step_python(self, q, dq, tau_extra, mass_offset, start):
        """The numpy step (the oracle): (ok, iterations, τ, the QP's own command before the
        clips, Δu flags, u flags)."""
        model = self._model.build(q, dq, self._u_prev, tau_extra, mass_offset)
        n_p = self.settings.mpc.prediction_steps
        terms = self.problem.terms(model, self._x_ref[start:start + n_p], self._u_prev)
        sol = self.qp.solve(terms)
        self._last_unconstrained = sol.status == "UNCONSTRAINED"
        if sol.ok:
            tau_own = sol.x[:3] * self._du_max + self._u_prev   # the QP's u(k−1) + Δu*(0)
            tau = sol.x[:3] * self._du_max           # Δu(0), then u = clip(u(k−1) + clip(Δu))
            np.minimum(tau, self._du_max, out=tau)
            np.maximum(tau, -self._du_max, out=tau)
            tau += self._u_prev
            np.minimum(tau, self._u_max, out=tau)
            np.maximum(tau, -self._u_max, out=tau)
        else:
            tau = np.clip(self._u_prev, -self._u_max, self._u_max)
            tau_own = tau.copy()
        du_at = np.abs(tau - self._u_prev) >= AT_LIMIT * self._du_max
        u_at = np.abs(tau) >= self._u_max * (1.0 - 1e-6)
        return sol.ok, sol.iterations, tau, tau_own, du_at, u_at

    def _base_torque(self, q, dq, meas: Measurement) -> np.ndarray | None:
        """τ_b of the measured base state (None without feed-forward or base measurement)."""
        if self.base_feedforward is None or meas.base is None:
            return None
        return self.base_feedforward.torque(q, dq, meas.base)

    def _refresh_window(self, start: int, n_p: int) -> None:
        """Rows start … start + Np of the moving reference (the last row repeated past the end)."""
        ref = self._reference
        rows = np.minimum(np.arange(start, start + n_p), len(ref) - 1)
        window = self._x_ref[start:start + n_p]
        window[:, :3] = ref.q_rad[rows]
        window[:, 3:] = ref.dq_rad_s[rows]
