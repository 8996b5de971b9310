"""A second peer: casadi's SQP (``sqpmethod``) of the peers' NLP, in our closed loop.

    python -m apps.casadi_peer                       # standard scenario, seed 0, beside our MPC
    python -m apps.casadi_peer --seeds 0,1,2 --unblocked --json

The NLP is :class:`ama_pin.bench.peer_problem.PeerProblem` (our MPC's problem on the nominal
model: the same horizon, blocking, weights, the torque box and the slew limit as constraints),
written out in casadi's symbols by multiple shooting: variables x_0 … x_Np (12 each) and
v_0 … v_{Np−1}; x_0 = the measured state, x_{k+1} = f_k(x_k, v_k), |u'_k| ≤ u_max,
|v_k| ≤ 1. Exact Hessian, the QPs by casadi's ``qrqp`` (active set; ``--qpsol`` to change),
``tol_pr`` / ``tol_du`` = ``--tol``, at most ``--max-iter`` SQP iterations, warm-started from
the previous solution (primal and dual) shifted by one node. ``--jit`` compiles the functions
with the system's C compiler first (not counted in the step time).

Reported: the Cartesian RMS and the step time (median / p99) of the peer and of our MPC (numpy
and compiled step) on the same scenario and seeds, in one process, interleaved by seed; the
peer's SQP iterations and unconverged steps. Needs casadi (the extra ``peers``); exit 2 without.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from ama_pin.bench.peer_problem import HOLD, NU, NX, START, PeerProblem
from ama_pin.control.base_feedforward import BaseFeedForward
from ama_pin.core.errors import AmaError
from ama_pin.core.protocols import ControlOutput


def build_nlp(problem: PeerProblem, qpsol: str = "qrqp", tol: float = 1e-6, max_iter: int = 20,
              jit: bool = False):
    """(solver, bounds) of the NLP: ``solver(x0=…, p=…, lbx=…, ubx=…, lbg=…, ubg=…)``.

    Parameters p = [x0 (12), x_ref rows 1 … Np (Np × 6), τ_e (3)]; variables
    [x_0 … x_Np, v_0 … v_{Np−1}]; constraints [x_0 − x0, x_{k+1} − f_k, u'_k (k < Np)].
    """
    import casadi as ca

    n_p, t = problem.horizon, problem.dt_s
    xs = [ca.SX.sym(f"x{k}", NX) for k in range(n_p + 1)]
    vs = [ca.SX.sym(f"v{k}", NU) for k in range(n_p)]
    x_init, x_ref, extra = ca.SX.sym("x0", NX), ca.SX.sym("xref", 6 * n_p), ca.SX.sym("tau_e", 3)
    inv_m = 1.0 / problem.mass_kgm2
    gamma_m = problem.gravity_nm * inv_m
    w_x = problem.state_weight
    cost, eqs, torques = 0, [xs[0] - x_init], []
    for k in range(n_p):
        x, v = xs[k], vs[k]
        kind = problem.node_kind[k]
        d_new = v if kind == START else (x[9:12] if kind == HOLD else ca.DM.zeros(3))
        u_new = x[6:9] + problem.slew_limit_nm * d_new
        acc = (u_new + extra) * inv_m + gamma_m * ca.sin(x[:3])
        nxt = ca.vertcat(x[:3] + t * x[3:6] + 0.5 * t * t * acc, x[3:6] + t * acc, u_new, d_new)
        eqs.append(xs[k + 1] - nxt)
        torques.append(u_new)
        cost += problem.control_weight[k] * ca.sumsqr(v)
        e = xs[k + 1][:6] - x_ref[6 * k:6 * k + 6]
        cost += ca.dot(w_x * e, e)
    w = ca.vertcat(*xs, *vs)
    g = ca.vertcat(*eqs, *torques)
    opts = {"qpsol": qpsol, "max_iter": int(max_iter), "tol_pr": tol, "tol_du": tol,
            "print_header": False, "print_iteration": False, "print_time": False,
            "print_status": False, "error_on_fail": False}
    opts["qpsol_options"] = ({"print_iter": False, "print_header": False, "print_info": False,
                              "error_on_fail": False} if qpsol == "qrqp" else
                             {"error_on_fail": False})
    if jit:
        opts.update(jit=True, compiler="shell", jit_options={"flags": ["-O2"], "verbose": False})
    solver = ca.nlpsol("peer", "sqpmethod", {"x": w, "p": ca.vertcat(x_init, x_ref, extra),
                                             "f": cost, "g": g}, opts)
    n_eq = NX * (n_p + 1)
    inf = np.inf
    lbx = np.concatenate([np.full(NX * (n_p + 1), -inf), np.full(NU * n_p, -1.0)])
    ubx = -lbx
    lbg = np.concatenate([np.zeros(n_eq), np.full(3 * n_p, -problem.torque_limit_nm)])
    ubg = np.concatenate([np.zeros(n_eq), np.full(3 * n_p, problem.torque_limit_nm)])
    return solver, {"lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg}


class CasadiSQPMPC:
    """Receding-horizon casadi SQP on the peer NLP (a Controller; see the module docstring)."""

    name = "casadi-sqp"

    def __init__(self, problem: PeerProblem, base_feedforward: BaseFeedForward | None = None,
                 **nlp_options):
        self.problem, self.base_feedforward = problem, base_feedforward
        self._solver, self._bounds = build_nlp(problem, **nlp_options)

    def reset(self, reference, meas, tau_prev_nm) -> None:
        """Start a run: the reference padded with its last sample, no warm start yet."""
        p = self.problem
        if abs(reference.dt_s - p.dt_s) > 1e-9:
            raise AmaError(f"peer period {p.dt_s} s ≠ reference period {reference.dt_s} s")
        x_ref = np.hstack([reference.q_rad, reference.dq_rad_s])
        self._x_ref = np.vstack([x_ref, np.repeat(x_ref[-1:], p.horizon + 1, axis=0)])
        self._u_prev = np.clip(np.asarray(tau_prev_nm, float), -p.torque_limit_nm,
                               p.torque_limit_nm)
        self._w = None
        self._lam_x = self._lam_g = None
        self.stats = {"steps": 0, "not_converged": 0, "sqp_iterations": 0, "violations": 0}

    def step(self, k, meas) -> ControlOutput:
        """One solve; u(k) = u(k−1) + Δu_max v*(0), clipped into the limits."""
        p = self.problem
        n_p = p.horizon
        x0, start, extra = p.step_inputs(k, meas, len(self._x_ref), self._u_prev,
                                         self.base_feedforward)
        par = np.concatenate([x0, self._x_ref[start:start + n_p].ravel(), extra])
        args = dict(self._bounds, p=par, x0=self._shifted(x0))
        if self._lam_g is not None:
            args.update(lam_x0=self._lam_x, lam_g0=self._lam_g)
        sol = self._solver(**args)
        stats = self._solver.stats()
        self._w = np.asarray(sol["x"]).ravel()
        self._lam_x, self._lam_g = np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel()
        v0 = self._w[NX * (n_p + 1):NX * (n_p + 1) + NU]
        own = self._u_prev + p.slew_limit_nm * v0
        du = np.clip(own - self._u_prev, -p.slew_limit_nm, p.slew_limit_nm)
        tau = np.clip(self._u_prev + du, -p.torque_limit_nm, p.torque_limit_nm)
        converged = bool(stats.get("success", False))
        st = self.stats
        st["steps"] += 1
        st["not_converged"] += int(not converged)
        st["sqp_iterations"] += int(stats.get("iter_count", 0))
        st["violations"] += int(np.any(np.abs(own - tau) > 1e-6 * p.slew_limit_nm))
        self._u_prev = tau
        return ControlOutput(tau.copy(), qp_failed=False, tau_unclipped_nm=own,
                             info={"sqp_iters": int(stats.get("iter_count", 0)),
                                   "converged": converged})

    def _shifted(self, x0: np.ndarray) -> np.ndarray:
        """The previous solution shifted by one node (the first state replaced by x0)."""
        n_p = self.problem.horizon
        if self._w is None:
            return np.concatenate([np.tile(x0, n_p + 1), np.zeros(NU * n_p)])
        xs = self._w[:NX * (n_p + 1)].reshape(n_p + 1, NX)
        vs = self._w[NX * (n_p + 1):].reshape(n_p, NU)
        xs = np.vstack([x0, xs[2:], xs[-1:]])
        vs = np.vstack([vs[1:], vs[-1:]])
        return np.concatenate([xs.ravel(), vs.ravel()])


def _runs(scenario_name: str, seeds, blocked: bool, options: dict) -> dict:
    from ama_pin.experiment.assemble import run_scenario
    from ama_pin.experiment.scenario import load_scenario
    from ama_pin.experiment.setup import resolve_settings
    from ama_pin.model.dynamics import NominalDynamics
    from ama_pin.model.robot import load_arm

    arm = load_arm()
    scenario = load_scenario(scenario_name)
    settings = resolve_settings(scenario, arm)
    problem = PeerProblem.from_settings(NominalDynamics.from_description(arm.description),
                                        settings, blocked=blocked)
    rows: dict = {}

    def add(label, result, extra=None):
        row = rows.setdefault(label, {"rms_cartesian_m": [], "step_s": []})
        row["rms_cartesian_m"].append(result.metrics["rms_cartesian_m"])
        row["step_s"].append(result.log.step_time_s)
        for key, value in (extra or {}).items():
            row.setdefault(key, []).append(value)

    for seed in seeds:                        # interleaved by seed: a load change hits all alike
        peer = CasadiSQPMPC(problem, BaseFeedForward(arm.model) if settings.base_feedforward
                            else None, **options)
        add("casadi sqp", run_scenario(scenario, "mpc", seed, arm=arm, settings=settings,
                                       controller_object=peer), dict(peer.stats))
        for kernel in ("python", "compiled"):
            add(f"mpc ({kernel} step)", run_scenario(scenario, "mpc", seed, arm=arm,
                                                     kernel=kernel))
    out = {}
    for label, row in rows.items():
        st = np.concatenate(row.pop("step_s")) * 1e6
        out[label] = dict(row, step_us_median=float(np.median(st)),
                          step_us_p99=float(np.percentile(st, 99)))
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="standard")
    parser.add_argument("--seeds", default="0", help="comma-separated seeds (default 0)")
    parser.add_argument("--unblocked", action="store_true",
                        help="every node a free move (ours keeps its blocking)")
    parser.add_argument("--qpsol", default="qrqp", help="casadi QP solver (default qrqp)")
    parser.add_argument("--tol", type=float, default=1e-6, help="SQP tol_pr = tol_du")
    parser.add_argument("--max-iter", type=int, default=20, help="SQP iterations per step")
    parser.add_argument("--jit", action="store_true", help="compile the functions first")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    try:
        import casadi
    except ImportError as exc:
        print(f"casadi is not installed (the optional extra 'peers'): {exc}", file=sys.stderr)
        return 2
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    except ValueError:
        print(f"--seeds: expected comma-separated integers, got {args.seeds!r}", file=sys.stderr)
        return 2
    options = {"qpsol": args.qpsol, "tol": args.tol, "max_iter": args.max_iter, "jit": args.jit}
    report = {"casadi": casadi.__version__, "scenario": args.scenario, "seeds": seeds,
              "blocked": not args.unblocked, "options": options,
              "load_average_1min_before": os.getloadavg()[0]}
    report["rows"] = _runs(args.scenario, seeds, not args.unblocked, options)
    report["load_average_1min_after"] = os.getloadavg()[0]
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        for label, row in report["rows"].items():
            print(f"{label:22s} rms {np.mean(row['rms_cartesian_m']) * 1e3:7.3f} mm   step "
                  f"median {row['step_us_median']:9.1f} µs  p99 {row['step_us_p99']:9.1f} µs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
