"""Peers in the same run: our MPC's problem solved by other solvers, beside ours, in our loop.

``ama bench --peers`` (the ``peers`` section; optional extra ``peers``). Each peer is a
:class:`~ama_pin.core.protocols.Controller` closing the same loop on the same plant, seeds and
reference as ours, and solves the NLP of :mod:`ama_pin.bench.peer_problem` — our MPC's problem
on the same nominal model (the controller's model of the standard scenario): the same horizon
(Np = 60 at T = 10 ms) and move blocking, the same weights, the torque box on every step and the
slew limit as constraints (the state augmented with u), the same drone-base feed-forward:

- ``crocoddyl csqp``: Crocoddyl action models + mim-solvers' CSQP
  (:mod:`ama_pin.bench.peer_crocoddyl`), KKT tolerance 1e-3 on the scaled problem, ADMM QPs to
  1e-4 absolute and relative (≤ 100 ADMM iterations), at most 20 SQP iterations, warm-started
  (tighter QP tolerances left steps unconverged at 20 iterations and took 3× longer);
- casadi's SQP of the same NLP is the second peer, run by ``python -m apps.casadi_peer``
  (apps sit on top of the library and are not imported by it).

Our rows: ``mpc`` with the numpy and the compiled step (same problem, linearised at the current
state and solved as one QP by ProxQP), and ``mpc+rbf`` (compiled) for the headline controller.
Reported per row: the Cartesian RMS per seed, the step time (median / p99), and for the peers
the SQP iterations per step, unconverged steps and the solver's own commands outside a limit
(``violations``; they are clipped before they are sent). Runs are interleaved by seed, so a load
change hits every row alike; the load average before and after is reported.
"""

from __future__ import annotations

import importlib.util
import os

import numpy as np

from ama_pin.bench.peer_crocoddyl import CrocoddylCSQPMPC
from ama_pin.bench.peer_problem import PeerProblem
from ama_pin.control.base_feedforward import BaseFeedForward
from ama_pin.experiment.assemble import prepare_learned_parts, run_scenario
from ama_pin.experiment.scenario import load_scenario
from ama_pin.experiment.setup import resolve_settings
from ama_pin.model.dynamics import NominalDynamics
from ama_pin.model.robot import load_arm

OURS = {"mpc (numpy step)": ("mpc", "python"), "mpc (compiled step)": ("mpc", "compiled"),
        "mpc+rbf (compiled step)": ("mpc+rbf", "compiled")}


def _peers(problem: PeerProblem, feedforward) -> dict:
    """label → a fresh peer controller."""
    return {"crocoddyl csqp": CrocoddylCSQPMPC(problem, feedforward)}


def benchmark_peers(quick: bool = False, scenario_name: str = "standard") -> dict:
    """The peers beside our MPC in one process (skipped without crocoddyl / mim-solvers)."""
    missing = [m for m in ("crocoddyl", "mim_solvers") if importlib.util.find_spec(m) is None]
    if missing:
        return {"skipped": f"{', '.join(missing)} not installed (the optional extra 'peers')"}
    import crocoddyl

    arm = load_arm()
    scenario = load_scenario(scenario_name)
    settings = resolve_settings(scenario, arm)
    dynamics = NominalDynamics.from_description(arm.description)
    problem = PeerProblem.from_settings(dynamics, settings)
    feedforward = BaseFeedForward(arm.model) if settings.base_feedforward else None
    for controller, _ in OURS.values():            # learned parts first: never inside a run
        prepare_learned_parts(scenario, controller, arm, train=True, quiet=True)
    out: dict = {"crocoddyl": getattr(crocoddyl, "__version__", "?"), "scenario": scenario_name,
                 "problem": {"model": "nominal", "horizon": problem.horizon,
                             "move_blocks": list(settings.mpc.move_blocks),
                             "dt_s": problem.dt_s, "torque_limit_nm": problem.torque_limit_nm,
                             "slew_limit_nm": problem.slew_limit_nm},
                 "load_average_1min_before": os.getloadavg()[0]}
    seeds = (0,) if quick else (0, 1, 2)
    rows: dict = {}
    for seed in seeds:
        for label, (controller, kernel) in OURS.items():
            r = run_scenario(scenario, controller, seed, arm=arm, kernel=kernel)
            _add(rows, label, r, {})
        for label, peer in _peers(problem, feedforward).items():
            r = run_scenario(scenario, "mpc", seed, arm=arm, settings=settings,
                             controller_object=peer)
            extra = dict(peer.stats)
            if hasattr(peer, "node_callback_s"):
                extra["node_callback_s"] = peer.node_callback_s()[1]
            extra["solver_settings"] = getattr(peer, "settings", None)
            _add(rows, label, r, extra)
    out["rows"] = {label: _summary(row) for label, row in rows.items()}
    out["load_average_1min_after"] = os.getloadavg()[0]
    return out


def _add(rows: dict, label: str, result, extra: dict) -> None:
    row = rows.setdefault(label, {"rms_cartesian_m": [], "step_s": [], "extra": []})
    row["rms_cartesian_m"].append(float(result.metrics["rms_cartesian_m"]))
    row["step_s"].append(np.asarray(result.log.step_time_s, float))
    row["extra"].append(extra)


def _summary(row: dict) -> dict:
    st = np.concatenate(row["step_s"]) * 1e6
    out = {"rms_cartesian_m": row["rms_cartesian_m"], "step_us_median": float(np.median(st)),
           "step_us_p99": float(np.percentile(st, 99)), "steps": int(st.size)}
    extras = [e for e in row["extra"] if e]
    if extras:
        steps = sum(e["steps"] for e in extras)
        out.update(sqp_iterations_per_step=sum(e["sqp_iterations"] for e in extras) / steps,
                   not_converged_steps=sum(e["not_converged"] for e in extras),
                   violations=sum(e["violations"] for e in extras))
        if "node_callback_s" in extras[0]:
            out["node_callback_share_of_step"] = (sum(e["node_callback_s"] for e in extras)
                                                  / float(np.sum(st) * 1e-6))
        if extras[0].get("solver_settings"):
            out["solver_settings"] = extras[0]["solver_settings"]
    return out
