"""Benchmark of the control loop in simulation (the ``control`` section of ``ama bench``).

The old path and the new path side by side, alternating run by run in one process (on a shared
machine only the ratios of numbers measured together mean much; the 1-minute load average
before and after and each run's process CPU time are reported beside the wall times):

- **old**: ``kernel = "python"`` (the numpy step, the oracle) on :class:`ReferencePlant` (the
  first plant: base motion sampled per period, numpy on every RK4 stage);
- **new**: ``kernel = "compiled"`` (numba kernels) on the lean :class:`Plant`.

Measured on the standard scenario: the MPC + RBF step time (median / p99 / max, pooled over the
runs) in the simulation loop and with the controller alone (each run's measurements played back
to a fresh controller by :class:`ReplayBackend`: the same inputs, the same torques, checked bit
for bit, but no simulated plant between the steps evicting the controller's caches — what a
controller on its own core next to real motors sees), the 5 s run's wall and CPU time, plant and
controller shares, the ratios old / new; the
startup cost in fresh processes (import time, the kernels' load from the numba cache, the
first-run penalty, a cold ``ama run --no-figures`` with each kernel); MPC + RBF at 500 Hz and
1 kHz (:func:`~ama_pin.control.settings.for_control_period`); and a sweep of closed-loop runs on
two worker processes (:mod:`ama_pin.experiment.sweep`): 1,000 runs measured (``--quick``: 6, scaled
linearly to 1,000 with the pool's start-up, an upper bound). Each path and rate also reports how
its QPs were solved (``qp_steps``, as in metrics.json) and the step time per kind; ``verdict``
sets every target of :data:`TARGETS` against its measured figure.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from ama_pin.bench.qp_replay import record_qps, replay_qps
from ama_pin.control.kernels import SOLVER_ACTIVE_SET, SOLVER_NONE, SOLVER_PROXQP
from ama_pin.core.errors import WeightsMismatch
from ama_pin.core.protocols import Backend
from ama_pin.model.robot import load_arm
from ama_pin.experiment.assemble import assemble, prepare_learned_parts, run_scenario
from ama_pin.experiment.episode import run_episode
from ama_pin.experiment.metrics import qp_counts
from ama_pin.experiment.setup import resolve_settings, scenario_arm
from ama_pin.experiment.scenario import Scenario, load_scenario, resolve_scenario_path
from ama_pin.experiment.sweep import run_sweep
from ama_pin.sim.plant import ReferencePlant

TARGETS = {"step_median_new_over_old_max": 0.1, "run_wall_new_over_old_max": 0.17,
           "cold_run_s_max": 0.8,
           "cold_run_compiled_over_python_max": 1.0, "sweep_1000_runs_2_workers_s_max": 60,
           "step_1000_hz_median_us_max": 150, "constrained_qp_median_us_max": 25}
"""The fast path's targets (a quiet machine; the ratios are new / old measured in one run). The
constrained step's QP alone is timed on one run's recorded QPs (:mod:`ama_pin.bench.qp_replay`);
the report also gives the whole step's time per kind of QP (``control_step_us_by_solver``)."""
PATHS = {"old": ("python", ReferencePlant), "new": ("compiled", None)}


def _stats_us(samples_s) -> dict:
    us = np.asarray(samples_s, float) * 1e6
    return {"median": float(np.median(us)), "p99": float(np.percentile(us, 99)),
            "max": float(np.max(us))}


class ReplayBackend(Backend):
    """A backend that plays back recorded measurements (``step`` ignores the torque): the
    controller runs alone in the loop, on exactly the inputs it saw in the recorded run.

    Args:
        measurements: the measurement the controller saw at each step k = 0 … N − 1.
        control_period_s: the control period [s].
    """

    name = "replay"

    def __init__(self, measurements: list, control_period_s: float):
        self._meas, self.control_period_s, self._k = measurements, control_period_s, 0

    def start(self, q_start_rad, tau_hold_nm):
        self._k = 0
        return self._meas[0]

    def step(self, tau_nm):
        self._k = min(self._k + 1, len(self._meas) - 1)
        return self._meas[self._k]

    def stop(self, reason: str) -> None:
        pass

    def stats(self) -> dict:
        return {}


def _one_run(scenario, controller: str, seed: int, kernel: str, plant_cls, arm,
             train: bool = True, replay: bool = False):
    """One timed run; with ``replay`` also the run played back to the controller alone (its
    log, or None)."""
    setup = assemble(scenario, controller, seed, arm=arm, kernel=kernel, train=train)
    if plant_cls is not None:
        setup.plant.__class__ = plant_cls
    seen: list = []
    observer = (lambda k, meas, tau: seen.append(meas)) if replay else None
    c0, t0 = time.process_time(), time.perf_counter()
    result = run_episode(setup, observer=observer)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    alone = None
    if replay:  # the controller alone, on the inputs it saw (the plant only for u(−1))
        alone = run_scenario(scenario, controller, seed,
                             lambda plant, arm: ReplayBackend(seen, scenario.control_period_s),
                             arm=arm, settings=setup.settings, train=train).log
    return result, wall, cpu, alone


def _by_solver(step_s, solver, failed) -> dict:
    """The steps counted by how their QP was solved (``qp_steps``, as metrics.json) and the
    step time of each kind (median / p99 / max [µs])."""
    names = {SOLVER_NONE: "shortcut", SOLVER_ACTIVE_SET: "active_set", SOLVER_PROXQP: "proxqp"}
    return {"qp_steps": qp_counts(solver, failed),
            "control_step_us_by_solver": {name: _stats_us(step_s[solver == code])
                                          for code, name in names.items()
                                          if np.any(solver == code)}}


def compare_paths(scenario_name: str = "standard", controller: str = "mpc+rbf",
                  seeds=(0, 1, 2), repeats: int = 2, arm=None, train: bool = True) -> dict:
    """Old and new path alternating (after one warm-up run of each): step and run numbers.
    ``arm``: default the scenario's, else the package's; its learned parts are found or trained
    (``train``) in the warm-up, outside the timed runs."""
    s = load_scenario(scenario_name)
    arm = arm or scenario_arm(s)
    for kernel, cls in PATHS.values():                 # warm-up: imports, numba cache, caches
        _one_run(s, controller, seeds[0], kernel, cls, arm, train)
    acc = {name: {"steps": [], "alone": [], "faithful": True, "replay_diff": 0.0, "walls": [],
                  "cpus": [],
                  "plant": [], "ctrl": [], "rms": [], "solver": [], "failed": []}
           for name in PATHS}
    for _ in range(repeats):
        for seed in seeds:
            for name, (kernel, cls) in PATHS.items():
                r, wall, cpu, alone = _one_run(s, controller, seed, kernel, cls, arm, train,
                                               replay=True)
                a = acc[name]
                a["steps"].append(r.log.step_time_s)
                a["alone"].append(alone.step_time_s)
                a["faithful"] &= bool(np.array_equal(alone.tau_cmd_nm, r.log.tau_cmd_nm))
                a["replay_diff"] = max(a["replay_diff"], float(np.max(np.abs(
                    alone.tau_cmd_nm - r.log.tau_cmd_nm))))
                a["walls"].append(wall)
                a["cpus"].append(cpu)
                a["plant"].append(r.log.backend_stats.get("plant_wall_s", float("nan")))
                a["ctrl"].append(float(np.sum(r.log.step_time_s)))
                a["rms"].append(r.metrics["rms_cartesian_m"])
                a["solver"].append(r.log.info["qp_solver"])
                a["failed"].append(r.log.qp_failed)
    out: dict = {}
    for name, a in acc.items():
        out[name] = {"kernel": PATHS[name][0],
                     "plant": "reference" if PATHS[name][1] is ReferencePlant else "lean",
                     "control_step_us": _stats_us(np.concatenate(a["steps"])),
                     "control_step_alone_us": _stats_us(np.concatenate(a["alone"])),
                     "replay_same_torques": a["faithful"],
                     "replay_max_abs_diff_nm": a["replay_diff"],
                     "run_wall_s": {"median": float(np.median(a["walls"])),
                                    "min": float(np.min(a["walls"]))},
                     "run_cpu_s_median": float(np.median(a["cpus"])),
                     "run_plant_s_median": float(np.median(a["plant"])),
                     "run_controller_s_median": float(np.median(a["ctrl"])),
                     "rms_cartesian_m": sorted(set(round(x, 12) for x in a["rms"])),
                     **_by_solver(np.concatenate(a["steps"]), np.concatenate(a["solver"]),
                                  np.concatenate(a["failed"]))}
    old, new = out["old"], out["new"]
    out["ratio_old_over_new"] = {
        "step_median": old["control_step_us"]["median"] / new["control_step_us"]["median"],
        "step_p99": old["control_step_us"]["p99"] / new["control_step_us"]["p99"],
        "step_alone_median": (old["control_step_alone_us"]["median"]
                              / new["control_step_alone_us"]["median"]),
        "step_alone_p99": old["control_step_alone_us"]["p99"] / new["control_step_alone_us"]["p99"],
        "run_wall_median": old["run_wall_s"]["median"] / new["run_wall_s"]["median"],
        "run_cpu_median": old["run_cpu_s_median"] / new["run_cpu_s_median"],
        "plant_median": old["run_plant_s_median"] / new["run_plant_s_median"]}
    out["runs_per_path"] = len(acc["new"]["walls"])
    return out


_STARTUP_PROBE = r"""
import json, sys, time
t0 = time.perf_counter()
import ama_pin.experiment.assemble as assemble
from ama_pin.experiment.scenario import load_scenario
t_import = time.perf_counter() - t0
kernel = sys.argv[1]
t1 = time.perf_counter()
if kernel == "compiled":
    from ama_pin.control import kernels
    kernels.load_kernels()
t_kernels = time.perf_counter() - t1
s = load_scenario("standard")
walls = []
for _ in range(3):
    t = time.perf_counter(); assemble.run_scenario(s, "mpc+rbf", 0, kernel=kernel)
    walls.append(time.perf_counter() - t)
print(json.dumps({"import_s": t_import, "kernel_load_s": t_kernels, "run_walls_s": walls}))
"""


def _child_cpu_s() -> float:
    import resource
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def startup(repeats: int = 3) -> dict:
    """Fresh processes: import time, kernel load, first-run penalty, cold ``ama run``."""
    env = dict(os.environ)
    out: dict = {}
    for kernel in ("python", "compiled"):
        probes = []
        for _ in range(repeats):
            res = subprocess.run([sys.executable, "-c", _STARTUP_PROBE, kernel], env=env,
                                 capture_output=True, text=True, check=True)
            probes.append(json.loads(res.stdout.strip().splitlines()[-1]))
        first = [p["run_walls_s"][0] for p in probes]
        later = [min(p["run_walls_s"][1:]) for p in probes]
        cold_wall, cold_cpu = [], []
        with tempfile.TemporaryDirectory() as tmp:
            for _ in range(repeats):
                c0, t0 = _child_cpu_s(), time.perf_counter()
                subprocess.run([sys.executable, "-m", "ama_pin", "run", "--no-figures", "--kernel",
                                kernel, "--out", tmp], env=env, capture_output=True, check=True)
                cold_wall.append(time.perf_counter() - t0)
                cold_cpu.append(_child_cpu_s() - c0)
        out[kernel] = {
            "import_runner_s_median": float(np.median([p["import_s"] for p in probes])),
            "kernel_load_s_median": float(np.median([p["kernel_load_s"] for p in probes])),
            "first_run_s_median": float(np.median(first)),
            "later_run_s_median": float(np.median(later)),
            "first_run_penalty": float(np.median(first) / np.median(later)),
            "cold_ama_run_no_figures_wall_s": {"median": float(np.median(cold_wall)),
                                               "min": float(np.min(cold_wall))},
            "cold_ama_run_no_figures_cpu_s_median": float(np.median(cold_cpu)),
        }
    return out


def control_rates(periods_s=(0.01, 0.002, 0.001), controller: str = "mpc+rbf",
                  seed: int = 0, arm=None, train: bool = True) -> dict:
    """MPC + RBF (compiled) on the standard scenario at other control periods.

    Every rate's learned parts (its compensator is keyed by the control period) are found or
    trained first, all of them before the first timed run; the time that took is reported
    apart (``learned_parts_s``), never inside a run's wall time.
    """
    base = load_scenario("standard")
    arm = arm or scenario_arm(base)
    scenarios = {period: replace(base, control_period_s=period) for period in periods_s}
    prepared = {}
    for period, s in scenarios.items():
        t0 = time.perf_counter()
        prepare_learned_parts(s, controller, arm, resolve_settings(s, arm, kernel="compiled"),
                              train=train, quiet=True)
        prepared[period] = time.perf_counter() - t0
    out = {}
    for period, s in scenarios.items():
        r, wall, cpu, _ = _one_run(s, controller, seed, "compiled", None, arm, train)
        settings = resolve_settings(s, arm)
        log = r.log
        du = np.abs(np.diff(np.vstack([log.tau_start_nm, log.tau_sent_nm]), axis=0))
        out[f"{1.0 / period:.0f}_hz"] = {
            "control_period_s": period, "steps": len(log),
            "prediction_steps": settings.mpc.prediction_steps,
            "horizon_s": settings.mpc.prediction_steps * period,
            "slew_limit_nm_per_step": settings.limits.slew_limit_nm,
            "rms_cartesian_m": r.metrics["rms_cartesian_m"],
            "control_step_us": _stats_us(log.step_time_s),
            "budget_ratio_median": period * 1e6 / float(np.median(log.step_time_s * 1e6)),
            "violations": int(np.sum(log.violation)), "qp_failures": int(np.sum(log.qp_failed)),
            **_by_solver(log.step_time_s, log.info["qp_solver"], log.qp_failed),
            "max_abs_du_nm": float(du.max()), "max_abs_u_nm": float(np.abs(log.tau_sent_nm).max()),
            "run_wall_s": wall, "run_cpu_s": cpu,
            "learned_parts_s": prepared[period],
            "learned_parts_note": "found or trained before the timed runs, not part of them"}
    return out


@dataclass(frozen=True)
class SweepRun:
    """One closed-loop run of a sweep (the job spec)."""

    scenario: str
    controller: str
    seed: int
    kernel: str


def sweep_job(spec: SweepRun) -> dict:
    """Run one scenario (the sweep's job function): its RMS and wall time."""
    arm = load_arm()
    s = job_scenario(spec.scenario)
    t0 = time.perf_counter()
    r = run_scenario(s, spec.controller, spec.seed, arm=arm, kernel=spec.kernel)
    return {"rms_cartesian_m": r.metrics["rms_cartesian_m"], "wall_s": time.perf_counter() - t0}


def job_scenario(name_or_path: str) -> Scenario:
    """The scenario of a sweep job (a built-in name or a file), parsed once per content and
    worker process: a Scenario is a frozen value of tuples, the jobs share it; the file's
    bytes, read by every job, are the key."""
    path = resolve_scenario_path(name_or_path)
    return _parsed_scenario(str(path), path.read_bytes())


@lru_cache(maxsize=8)
def _parsed_scenario(path: str, content: bytes) -> Scenario:
    return load_scenario(path)


def sweep(n_runs: int = 40, workers: int = 2, kernel: str = "compiled") -> dict:
    """``n_runs`` 5 s standard MPC + RBF runs (seeds 1000 …) on ``workers`` processes."""
    specs = [SweepRun("standard", "mpc+rbf", 1000 + i, kernel) for i in range(n_runs)]
    t0 = time.perf_counter()
    res = run_sweep(sweep_job, specs, workers=workers, resume=False)
    wall = time.perf_counter() - t0
    ok = [r for r in res.records if r.ok]
    per_run = [r.result["wall_s"] for r in ok]
    return {"runs": n_runs, "ok": len(ok), "workers": workers, "kernel": kernel, "wall_s": wall,
            "run_wall_s_median": float(np.median(per_run)) if per_run else float("nan"),
            "extrapolated_1000_runs_s": wall / n_runs * 1000,
            "note": ("1,000 runs measured (pool start-up included)" if n_runs == 1000 else
                     "measured on n_runs and scaled linearly to 1,000 (pool start-up included)")}


def benchmark_control(quick: bool = False, arm=None, train: bool = True) -> dict:
    """The control section of ``ama bench`` (see the module docstring).

    ``arm`` (default: the package's) runs the in-process sections (paths, rates); its learned
    parts are found or trained first (``train``). The fresh-process startup probes and the
    sweep run the package's arm.
    """
    out: dict = {"targets": TARGETS, "load_average_1min_before": os.getloadavg()[0],
                 "cpus": os.cpu_count()}
    try:
        t0 = time.perf_counter()
        out["paths"] = compare_paths(seeds=(0,) if quick else (0, 1, 2),
                                     repeats=1 if quick else 2, arm=arm, train=train)
        out["paths"]["bench_s"] = time.perf_counter() - t0
        out["startup"] = startup(repeats=1 if quick else 3)
        out["rates"] = control_rates(arm=arm, train=train)
        out["qp"] = replay_qps(*record_qps(arm=arm, train=train))
        out["sweep"] = sweep(n_runs=6 if quick else 1000)
    except WeightsMismatch as exc:
        out["skipped"] = str(exc)
    out["load_average_1min_after"] = os.getloadavg()[0]
    if "skipped" not in out:
        out["verdict"] = verdict(out)
    return out


def verdict(report: dict) -> dict:
    """Each target of :data:`TARGETS` against the report's measured figure: {measured, target,
    met} (a ratio target against the ratio of numbers measured in the same run)."""
    paths, start, rates = report["paths"], report["startup"], report["rates"]
    ratio = paths["ratio_old_over_new"]
    cold = {k: start[k]["cold_ama_run_no_figures_wall_s"]["median"] for k in ("python", "compiled")}
    measured = {
        "step_median_new_over_old_max": 1.0 / ratio["step_median"],
        "run_wall_new_over_old_max": 1.0 / ratio["run_wall_median"],
        "cold_run_s_max": cold["compiled"],
        "cold_run_compiled_over_python_max": cold["compiled"] / cold["python"],
        "sweep_1000_runs_2_workers_s_max": report["sweep"]["extrapolated_1000_runs_s"],
        "step_1000_hz_median_us_max": rates["1000_hz"]["control_step_us"]["median"],
        "constrained_qp_median_us_max": report["qp"]["active_set_without_the_call_us_median"],
    }
    return {k: {"measured": float(v), "target": TARGETS[k], "met": bool(v <= TARGETS[k])}
            for k, v in measured.items()}
