"""Benchmark of the control loop in simulation (the ``control`` section of ``ama bench``).

Measures, on the standard scenario: the controller's step time (dynamics, compensator and QP
included; median / p99 / max, pooled over the runs), the wall time of the 5 s closed-loop run
(500 control steps, 5,000 RK4 plant steps) and how it splits between plant and controller, and
the real-time budget ratio: control period (10 ms) / step time. On a shared machine the wall
times include other processes' load: the 1-minute load average before the runs and the process
CPU time of each run are reported beside them.
"""

from __future__ import annotations

import os
import time

import numpy as np

from ama_pin.core.errors import WeightsMismatch
from ama_pin.runs.runner import run_scenario
from ama_pin.runs.scenario import load_scenario


def _stats_us(samples_s) -> dict:
    us = np.asarray(samples_s, float) * 1e6
    return {"median": float(np.median(us)), "p99": float(np.percentile(us, 99)),
            "max": float(np.max(us))}


def benchmark_control(quick: bool = False, scenario: str = "standard",
                      controllers: tuple[str, ...] | None = None,
                      seeds: tuple[int, ...] | None = None, arm=None,
                      train: bool = True) -> dict:
    """Step-time and closed-loop wall-time numbers of the controllers on ``scenario``.

    Args:
        quick: one run per controller (a smoke run) instead of three.
        scenario: built-in scenario name.
        controllers: controllers to time (default: MPC + RBF, and plain MPC for comparison).
        seeds: disturbance seeds (default 0 / 0, 1, 2).
        arm: the arm (default: the scenario's, else the package's); its learned parts are found
            or trained first (``train``), outside the timed runs.

    Returns:
        JSON-able dict: per controller the pooled step-time statistics [µs], the run wall times
        [s] (median, max), plant and controller shares, the budget ratios, and the targets.
    """

    s = load_scenario(scenario)
    controllers = controllers or ("mpc+rbf", "mpc")
    seeds = seeds or ((0,) if quick else (0, 1, 2))
    out: dict = {"scenario": s.name, "seeds": list(seeds), "control_period_s": s.control_period_s,
                 "targets": {"step_median_us": 300, "step_p99_us": 1000, "run_wall_s": 2.0},
                 "load_average_1min_before": os.getloadavg()[0], "cpus": os.cpu_count()}
    for name in controllers:
        steps, walls, plant_walls, rms, cpus = [], [], [], [], []
        t0 = time.perf_counter()
        try:
            for seed in seeds:
                c0 = time.process_time()
                r = run_scenario(s, name, seed, arm=arm, train=train)
                cpus.append(time.process_time() - c0)
                steps.append(r.log.step_time_s)
                walls.append(r.log.wall_s)
                plant_walls.append(r.log.backend_stats.get("plant_wall_s", float("nan")))
                rms.append(r.metrics["rms_cartesian_m"])
        except WeightsMismatch as exc:
            out[name] = {"skipped": str(exc)}
            continue
        pooled = np.concatenate(steps)
        stats = _stats_us(pooled)
        ctrl_s = [float(np.sum(x)) for x in steps]
        out[name] = {
            "control_step_us": stats,
            "budget_ratio_median": s.control_period_s * 1e6 / stats["median"],
            "budget_ratio_p99": s.control_period_s * 1e6 / stats["p99"],
            "run_wall_s": {"median": float(np.median(walls)), "max": float(np.max(walls))},
            "run_cpu_s_median": float(np.median(cpus)),
            "run_plant_s_median": float(np.median(plant_walls)),
            "run_controller_s_median": float(np.median(ctrl_s)),
            "control_steps_per_run": int(len(pooled) / len(seeds)),
            "rms_cartesian_m": rms,
            "bench_s": time.perf_counter() - t0,
        }
    out["load_average_1min_after"] = os.getloadavg()[0]
    return out
