"""A peer in the same run: Crocoddyl's FDDP MPC on the same arm, horizon and reference.

``ama bench --peers`` (the ``peers`` section; optional extra ``peers``: crocoddyl). The peer is a
:class:`~ama_pin.core.protocols.Controller` closing the same loop on the same plant as ours:

- model: the nominal arm's full Pinocchio model (what our ``full``-model controllers use),
  ``DifferentialActionModelFreeFwdDynamics`` integrated by Euler at the control period T;
- horizon: Np = 60 nodes of T (0.6 s, our MPC's);
- cost per node: the state error to the reference sample of that node with our weights
  (Q_q = 1e6, Q_q̇ = 1e2 per joint), and ``ResidualModelControl`` about u(k−1) with our R = 1e2
  (``ResidualModelControlGrav`` raised MemoryError in a first try); terminal node: the state
  error only;
- solver: FDDP, warm-started from the previous solution shifted by one node, ``max_iter``
  iterations per step (default 3), one thread;
- the command is clipped to the slew and torque limits (Eq. 22) before it is sent — FDDP has
  no constraints; the unclipped commands outside a limit are counted (``limited_steps``).

Reported beside ours in the same process: the Cartesian RMS, the step time (median / p99) and
the shares of limited steps, on the standard scenario (nominal-model MPCs, the peer knows the
full nominal arm) and on ``full-model``.
"""

from __future__ import annotations

import os

import numpy as np

from ama_pin.core.protocols import ControlOutput, JointReference, Measurement
from ama_pin.model.robot import Arm, load_arm
from ama_pin.experiment.assemble import run_scenario
from ama_pin.experiment.setup import controller_settings
from ama_pin.experiment.scenario import load_scenario


class CrocoddylMPC:
    """Crocoddyl FDDP receding-horizon controller (see the module docstring).

    Args:
        arm: the arm (its nominal full model).
        dt_s: control period T [s]; horizon: Np nodes.
        weight_q, weight_dq, weight_u: state and control weights (ours by default).
        torque_limit_nm, slew_limit_nm: the limits the command is clipped to.
        max_iter: FDDP iterations per step.
    """

    name = "crocoddyl-fddp"

    def __init__(self, arm: Arm, dt_s: float = 0.01, horizon: int = 60, weight_q: float = 1e6,
                 weight_dq: float = 1e2, weight_u: float = 1e2, torque_limit_nm: float = 10.0,
                 slew_limit_nm: float = 0.05, max_iter: int = 3):
        import crocoddyl

        self._croc = crocoddyl
        self.model = arm.model
        self.dt_s, self.horizon, self.max_iter = float(dt_s), int(horizon), int(max_iter)
        self.u_max, self.du_max = float(torque_limit_nm), float(slew_limit_nm)
        self.state = crocoddyl.StateMultibody(self.model)
        nv = self.model.nv
        self._act_x = np.concatenate([np.full(nv, weight_q), np.full(nv, weight_dq)])
        self._w_u = float(weight_u)
        self._running, self._state_res, self._ctrl_res = [], [], []
        for _ in range(self.horizon):
            model, xres, ures = self._node(terminal=False)
            self._running.append(model)
            self._state_res.append(xres)
            self._ctrl_res.append(ures)
        self._terminal, xres, _ = self._node(terminal=True)
        self._state_res.append(xres)
        self._problem = None
        self._solver = None

    def _node(self, terminal: bool):
        c = self._croc
        costs = c.CostModelSum(self.state, self.model.nv)
        xres = c.ResidualModelState(self.state, np.zeros(self.state.nx), self.model.nv)
        act = c.ActivationModelWeightedQuad(self._act_x)
        costs.addCost("state", c.CostModelResidual(self.state, act, xres), 1.0)
        ures = None
        if not terminal:
            ures = c.ResidualModelControl(self.state, np.zeros(self.model.nv))
            costs.addCost("control", c.CostModelResidual(self.state, ures), self._w_u)
        act_model = c.ActuationModelFull(self.state)
        diff = c.DifferentialActionModelFreeFwdDynamics(self.state, act_model, costs)
        return c.IntegratedActionModelEuler(diff, self.dt_s if not terminal else 0.0), xres, ures

    def reset(self, reference: JointReference, meas: Measurement, tau_prev_nm) -> None:
        """Start a run: reference padded with its last sample, solver created cold."""
        x_ref = np.hstack([reference.q_rad, reference.dq_rad_s])
        self._x_ref = np.vstack([x_ref, np.repeat(x_ref[-1:], self.horizon + 1, axis=0)])
        self._u_prev = np.clip(np.asarray(tau_prev_nm, float), -self.u_max, self.u_max)
        x0 = np.concatenate([meas.q_rad, meas.dq_rad_s])
        self._problem = self._croc.ShootingProblem(x0, self._running, self._terminal)
        if hasattr(self._problem, "nthreads"):
            self._problem.nthreads = 1
        self._solver = self._croc.SolverFDDP(self._problem)
        self._xs = [x0.copy() for _ in range(self.horizon + 1)]
        self._us = [self._u_prev.copy() for _ in range(self.horizon)]
        self.limited_steps = 0

    def step(self, k: int, meas: Measurement) -> ControlOutput:
        """One receding-horizon solve; the first control, clipped to the limits."""
        x0 = np.concatenate([meas.q_rad, meas.dq_rad_s])
        for i, xres in enumerate(self._state_res):
            xres.reference = self._x_ref[min(k + 1 + i, len(self._x_ref) - 1)]
        for ures in self._ctrl_res:
            ures.reference = self._u_prev
        self._problem.x0 = x0
        xs = self._xs[1:] + [self._xs[-1]]
        xs[0] = x0
        us = self._us[1:] + [self._us[-1]]
        self._solver.solve(xs, us, self.max_iter, False)
        self._xs, self._us = list(self._solver.xs), list(self._solver.us)
        raw = np.asarray(self._us[0], float)
        tau = np.clip(np.clip(raw, self._u_prev - self.du_max, self._u_prev + self.du_max),
                      -self.u_max, self.u_max)
        limited = bool(np.any(np.abs(raw - tau) > 1e-12))
        self.limited_steps += int(limited)
        self._u_prev = tau
        return ControlOutput(tau.copy(), qp_failed=False,
                             info={"tau_unclipped_nm": raw, "limited_steps": self.limited_steps})


def benchmark_peers(quick: bool = False) -> dict:
    """Crocoddyl's FDDP MPC beside our MPCs in the same process (skipped without crocoddyl)."""
    try:
        import crocoddyl
    except ImportError as exc:
        return {"skipped": f"crocoddyl is not installed (the optional extra 'peers'): {exc}"}
    arm = load_arm()
    out: dict = {"crocoddyl": getattr(crocoddyl, "__version__", "?"),
                 "load_average_1min_before": os.getloadavg()[0]}
    seeds = (0,) if quick else (0, 1, 2)
    for name in ("standard", "full-model"):
        s = load_scenario(name)
        settings = controller_settings(s, arm)
        rows: dict = {}
        ours = {"mpc+rbf (compiled)": ("mpc+rbf", "compiled"), "mpc (compiled)": ("mpc", "compiled")}
        for label, (ctl, kernel) in ours.items():
            rms, steps = [], []
            for seed in seeds:
                r = run_scenario(s, ctl, seed, arm=arm, kernel=kernel)
                rms.append(r.metrics["rms_cartesian_m"])
                steps.append(r.log.step_time_s)
            st = np.concatenate(steps) * 1e6
            rows[label] = {"rms_cartesian_m": rms, "step_us_median": float(np.median(st)),
                           "step_us_p99": float(np.percentile(st, 99))}
        for iters in (1, 3):
            rms, steps, limited = [], [], []
            for seed in seeds:
                peer = CrocoddylMPC(arm, s.control_period_s, settings.mpc.prediction_steps,
                                    settings.mpc.weight_q[0], settings.mpc.weight_dq[0],
                                    settings.mpc.weight_du[0], settings.limits.torque_limit_nm,
                                    settings.limits.slew_limit_nm, max_iter=iters)
                r = run_scenario(s, "mpc", seed, arm=arm, settings=settings,
                                 controller_object=peer)
                rms.append(r.metrics["rms_cartesian_m"])
                steps.append(r.log.step_time_s)
                limited.append(peer.limited_steps / max(len(r.log), 1))
            st = np.concatenate(steps) * 1e6
            rows[f"crocoddyl fddp ({iters} it/step)"] = {
                "rms_cartesian_m": rms, "step_us_median": float(np.median(st)),
                "step_us_p99": float(np.percentile(st, 99)), "limited_step_fraction": limited}
        out[name] = rows
    out["load_average_1min_after"] = os.getloadavg()[0]
    return out
