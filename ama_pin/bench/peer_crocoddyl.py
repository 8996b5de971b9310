"""A fair peer: the MPC problem of :mod:`ama_pin.bench.peer_problem` in Crocoddyl, solved by
mim-solvers' CSQP (constrained SQP: the torque box and the slew limit as constraints).

The nodes are Crocoddyl action models written in Python over the augmented state
x = [q, q̇, u, d] (Crocoddyl has no built-in model with the control's increment as the input);
their calc/calcDiff call back into Python once per node and SQP iteration, which is part of the
peer's step time and is reported beside it (``node_callback_us``). CSQP: ``termination_tolerance``
on the KKT residual of the scaled problem, at most ``max_iter`` SQP iterations, each QP by ADMM to
``eps_abs`` / ``eps_rel``; warm-started from the previous solution shifted by one node.
Optional imports: crocoddyl and mim_solvers (the extra ``peers``), inside the class.
"""

from __future__ import annotations

import time

import numpy as np

from ama_pin.bench.peer_problem import HOLD, NG, NU, NX, START, PeerProblem
from ama_pin.control.base_feedforward import BaseFeedForward
from ama_pin.core.errors import AmaError
from ama_pin.core.protocols import ControlOutput, JointReference, Measurement


def _node_class(crocoddyl):
    """A Crocoddyl action model for node k of a :class:`PeerProblem` (terminal: state cost).

    The callbacks are the problem's :meth:`~PeerProblem.step_derivatives` and
    :meth:`~PeerProblem.constraints` with everything that does not depend on the point computed
    once: ∂x'/∂v, the constraint Jacobians and the cost Hessians are constant, and ∂x'/∂x
    depends on q only through diag(γ cos q / M0) in two blocks (the tests compare both forms).
    """

    class PeerNode(crocoddyl.ActionModelAbstract):
        def __init__(self, problem: PeerProblem, k: int, terminal: bool):
            crocoddyl.ActionModelAbstract.__init__(self, crocoddyl.StateVector(NX), NU, 1,
                                                   0 if terminal else NG, 0)
            self.problem, self.k, self.terminal = problem, k, terminal
            if not terminal:
                lo, hi = problem.bounds()
                self.g_lb, self.g_ub = lo, hi
            self.x_ref = np.zeros(6)
            self.tau_extra = np.zeros(3)
            self.calls = 0
            self.seconds = 0.0
            p = problem
            self._kind = int(p.node_kind[k]) if not terminal else -1
            self._inv_m = 1.0 / p.mass_kgm2
            self._gamma_m = p.gravity_nm / p.mass_kgm2
            self._t = p.dt_s
            self._wx2 = 2.0 * p.state_weight if k > 0 else np.zeros(6)
            self._wu2 = 2.0 * (p.control_weight[k] if not terminal else 0.0)
            if not terminal:
                zero_x, zero_v = np.zeros(NX), np.zeros(NU)
                zero_x[:3] = 0.5 * np.pi                     # cos q = 0: the constant part
                _, self._fx0, self._fu = p.step_derivatives(k, zero_x, zero_v, np.zeros(3))
                _, self._gx, self._gu = p.constraints(k, zero_x, zero_v)
            self._lxx = np.zeros((NX, NX))
            self._lxx[:6, :6] = np.diag(self._wx2)

        def createData(self):  # noqa: N802 (Crocoddyl's name)
            data = crocoddyl.ActionModelAbstract.createData(self)
            data.Lxx = self._lxx
            if not self.terminal:
                data.Fu, data.Gx, data.Gu = self._fu, self._gx, self._gu
                data.Luu = self._wu2 * np.eye(NU)
                data.Lxu = np.zeros((NX, NU))
            return data

        def _moved(self, x, u):
            kind = self._kind
            d_new = u if kind == START else (x[9:12] if kind == HOLD else _ZERO3)
            return d_new, x[6:9] + self.problem.slew_limit_nm * d_new

        def calc(self, data, x, u=None):
            t0 = time.perf_counter()
            e = x[:6] - self.x_ref
            cost = 0.5 * float(e @ (self._wx2 * e))
            if not (self.terminal or u is None):
                d_new, u_new = self._moved(x, u)
                t = self._t
                acc = (u_new + self.tau_extra) * self._inv_m + self._gamma_m * np.sin(x[:3])
                data.xnext = np.concatenate([x[:3] + t * x[3:6] + (0.5 * t * t) * acc,
                                             x[3:6] + t * acc, u_new, d_new])
                data.g = np.concatenate([u_new, u])
                cost += 0.5 * self._wu2 * float(u @ u)
            data.cost = cost
            self.calls += 1
            self.seconds += time.perf_counter() - t0

        def calcDiff(self, data, x, u=None):  # noqa: N802 (Crocoddyl's name)
            t0 = time.perf_counter()
            data.Lx = np.concatenate([self._wx2 * (x[:6] - self.x_ref), _ZERO6])
            if not (self.terminal or u is None):
                t = self._t
                dcos = self._gamma_m * np.cos(x[:3])
                fx = self._fx0.copy()
                fx[_Q_ROWS, _Q_COLS] += (0.5 * t * t) * dcos
                fx[_DQ_ROWS, _Q_COLS] += t * dcos
                data.Fx = fx
                data.Lu = self._wu2 * u
            self.calls += 1
            self.seconds += time.perf_counter() - t0

    return PeerNode


_ZERO3, _ZERO6 = np.zeros(3), np.zeros(6)
_Q_ROWS, _Q_COLS, _DQ_ROWS = np.arange(3), np.arange(3), np.arange(3, 6)
for _a in (_ZERO3, _ZERO6):
    _a.setflags(write=False)


class CrocoddylCSQPMPC:
    """Receding-horizon CSQP on the peer NLP (a :class:`~ama_pin.core.protocols.Controller`).

    Args:
        problem: the NLP (our MPC's settings on the nominal model).
        base_feedforward: the drone base's torque, added to the model as ours adds it (None: off).
        termination_tolerance: CSQP's KKT tolerance (scaled problem).
        max_iter: SQP iterations per step at most.
        eps_abs, eps_rel: the inner QP's (ADMM) tolerances.
        max_qp_iters: ADMM iterations per QP at most.
    """

    name = "crocoddyl-csqp"

    def __init__(self, problem: PeerProblem, base_feedforward: BaseFeedForward | None = None,
                 termination_tolerance: float = 1e-3, max_iter: int = 20,
                 eps_abs: float = 1e-4, eps_rel: float = 1e-4, max_qp_iters: int = 100):
        import crocoddyl  # noqa: F401  (first: mim_solvers finds its Boost through it)
        import mim_solvers

        self._croc, self._mim = crocoddyl, mim_solvers
        self.problem, self.base_feedforward = problem, base_feedforward
        self.settings = {"termination_tolerance": float(termination_tolerance),
                         "max_iter": int(max_iter), "eps_abs": float(eps_abs),
                         "eps_rel": float(eps_rel), "max_qp_iters": int(max_qp_iters)}
        node = _node_class(crocoddyl)
        self._running = [node(problem, k, False) for k in range(problem.horizon)]
        self._terminal = node(problem, problem.horizon, True)
        self._nodes = self._running + [self._terminal]

    def reset(self, reference: JointReference, meas: Measurement, tau_prev_nm) -> None:
        """Start a run: the reference padded with its last sample, the solver built cold."""
        if abs(reference.dt_s - self.problem.dt_s) > 1e-9:
            raise AmaError(f"peer period {self.problem.dt_s} s ≠ reference period "
                           f"{reference.dt_s} s")
        n_p = self.problem.horizon
        x_ref = np.hstack([reference.q_rad, reference.dq_rad_s])
        self._x_ref = np.vstack([x_ref, np.repeat(x_ref[-1:], n_p + 1, axis=0)])
        lim = self.problem.torque_limit_nm
        self._u_prev = np.clip(np.asarray(tau_prev_nm, float), -lim, lim)
        self._tau_base_prev = None
        x0 = self.problem.initial_state(meas.q_rad, meas.dq_rad_s, self._u_prev)
        shooting = self._croc.ShootingProblem(x0, self._running, self._terminal)
        if hasattr(shooting, "nthreads"):
            shooting.nthreads = 1
        solver = self._mim.SolverCSQP(shooting)
        s = self.settings
        solver.termination_tolerance = s["termination_tolerance"]
        solver.eps_abs, solver.eps_rel = s["eps_abs"], s["eps_rel"]
        solver.max_qp_iters = s["max_qp_iters"]
        solver.with_callbacks = False
        self._shooting, self._solver = shooting, solver
        self._xs = [x0.copy() for _ in range(n_p + 1)]
        self._us = [np.zeros(NU) for _ in range(n_p)]
        self.stats = {"steps": 0, "not_converged": 0, "sqp_iterations": 0,
                      "limited_steps": 0, "violations": 0}
        for nd in self._nodes:
            nd.calls, nd.seconds = 0, 0.0

    def step(self, k: int, meas: Measurement) -> ControlOutput:
        """One receding-horizon solve; u(k) = u(k−1) + Δu_max v*(0), clipped into the limits."""
        p = self.problem
        x0, start, extra = p.step_inputs(k, meas, len(self._x_ref), self._u_prev,
                                         self.base_feedforward)
        for i, nd in enumerate(self._nodes):
            nd.x_ref = self._x_ref[start + max(i, 1) - 1]
            nd.tau_extra = extra
        self._shooting.x0 = x0
        xs = self._xs[1:] + [self._xs[-1]]
        xs[0] = x0
        us = self._us[1:] + [self._us[-1]]
        converged = self._solver.solve(xs, us, self.settings["max_iter"], False)
        self._xs, self._us = [np.array(x) for x in self._solver.xs], \
            [np.array(u) for u in self._solver.us]
        own = self._u_prev + p.slew_limit_nm * self._us[0]
        du = np.clip(own - self._u_prev, -p.slew_limit_nm, p.slew_limit_nm)
        tau = np.clip(self._u_prev + du, -p.torque_limit_nm, p.torque_limit_nm)
        st = self.stats
        st["steps"] += 1
        st["not_converged"] += int(not converged)
        st["sqp_iterations"] += int(self._solver.iter)
        st["violations"] += int(np.any(np.abs(own - tau) > 1e-6 * p.slew_limit_nm))
        st["limited_steps"] += int(np.any(np.abs(du) >= (1 - 1e-6) * p.slew_limit_nm)
                                   or np.any(np.abs(tau) >= (1 - 1e-6) * p.torque_limit_nm))
        self._u_prev = tau
        return ControlOutput(tau.copy(), qp_failed=False, tau_unclipped_nm=own,
                             info={"sqp_iters": int(self._solver.iter),
                                   "converged": bool(converged)})

    def node_callback_s(self) -> tuple[int, float]:
        """(calls, seconds) spent in the Python node callbacks since ``reset``."""
        return (sum(nd.calls for nd in self._nodes), sum(nd.seconds for nd in self._nodes))
