"""What the independent world costs (the ``mujoco`` section of ``ama bench``).

A 5 s closed-loop run of the standard scenario (MPC + RBF, the compiled step, the shipped
compensator) on four plants, one run of each in turn, round after round, in one process:

- **pinocchio_compiled**: our plant with its compiled RK4 (the default of ``ama run``);
- **pinocchio_lean**: our lean plant with its RK4 in Python (:class:`LeanPythonPlant`), the
  denominator of the target;
- **mujoco**: ``[plant] engine = "mujoco"``, the drone prescribed along ``[[sway]]``;
- **mujoco_flown**: MuJoCo with the drone flown (``[drone] model = "flown"``, no sway, the gusts
  of ``real-world``): its hover loop and gusts on top of MuJoCo's step.

Each plant gets the same controller, compensator and seeds (0, 1, 2 in turn); after one warm-up
run of each, :data:`REPEATS` rounds. Reported per plant: the median wall and process CPU time
of the run, the median time inside the plant (``plant_wall_s`` of the backend), the RMS of each
run; and the ratios of the medians: MuJoCo over the lean plant (target
:data:`TARGET_MUJOCO_OVER_LEAN`), over the compiled plant, and the flown drone over the
prescribed MuJoCo run. On a shared machine only those ratios mean much; the load average
before and after is in the report's ``machine``.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ama_pin.experiment.assemble import assemble
from ama_pin.experiment.compensators import load_compensator
from ama_pin.experiment.episode import run_episode
from ama_pin.experiment.scenario import load_scenario
from ama_pin.experiment.setup import scenario_arm
from ama_pin.sim.plant import Plant

__all__ = ["LeanPythonPlant", "REPEATS", "TARGET_MUJOCO_OVER_LEAN", "benchmark_mujoco",
           "bench_scenarios"]

REPEATS = 6
"""Timed rounds (each plant once per round, after one warm-up run of each)."""
TARGET_MUJOCO_OVER_LEAN = 1.5
"""A 5 s MuJoCo run costs no more than this times the same run on the lean Pinocchio plant."""
SEEDS = (0, 1, 2)
CONTROLLER = "mpc+rbf"


class LeanPythonPlant(Plant):
    """Our lean plant with its RK4 in Python whatever is built (the compiled stages never
    looked up): the plant the target is set against."""

    def _compiled(self):
        return None


def bench_scenarios() -> dict:
    """The scenarios of the four plants (name → (scenario, plant class swapped in or None))."""
    std = load_scenario("standard")
    on_mujoco = dataclasses.replace(std, plant=dataclasses.replace(std.plant, engine="mujoco"))
    flown = dataclasses.replace(on_mujoco, sway=(), drone=load_scenario("real-world").drone)
    return {"pinocchio_compiled": (std, None), "pinocchio_lean": (std, LeanPythonPlant),
            "mujoco": (on_mujoco, None), "mujoco_flown": (flown, None)}


def _timed_run(scenario, plant_cls, seed: int, arm, train: bool) -> dict:
    """One 5 s run: wall, CPU and plant time [s], Cartesian RMS [m]."""
    setup = assemble(scenario, CONTROLLER, seed, arm=arm, kernel="compiled", train=train,
                     compensator=load_compensator(scenario.controller.compensator, arm),
                     quiet=True)
    if plant_cls is not None:
        setup.plant.__class__ = plant_cls
    c0, t0 = time.process_time(), time.perf_counter()
    result = run_episode(setup)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return {"wall_s": wall, "cpu_s": cpu,
            "plant_s": float(result.log.backend_stats.get("plant_wall_s", float("nan"))),
            "rms_cartesian_m": float(result.metrics["rms_cartesian_m"]),
            "engine": setup.plant.info()["engine"], "rk4": getattr(setup.plant, "rk4", None)}


def benchmark_mujoco(quick: bool = False, arm=None, train: bool = True,
                     repeats: int | None = None) -> dict:
    """The four plants interleaved (module docstring); ``quick``: two rounds (a smoke run).
    ``arm``: default the standard scenario's."""
    cases = bench_scenarios()
    arm = arm or scenario_arm(cases["mujoco"][0])
    rounds = repeats or (2 if quick else REPEATS)
    for scenario, cls in cases.values():                      # warm-up: imports, caches
        _timed_run(scenario, cls, SEEDS[0], arm, train)
    runs: dict[str, list[dict]] = {name: [] for name in cases}
    for r in range(rounds):
        for name, (scenario, cls) in cases.items():
            runs[name].append(_timed_run(scenario, cls, SEEDS[r % len(SEEDS)], arm, train))
    out: dict = {"controller": CONTROLLER, "scenario": "standard", "duration_s": 5.0,
                 "rounds": rounds, "seeds": [SEEDS[r % len(SEEDS)] for r in range(rounds)]}
    for name, rs in runs.items():
        out[name] = {key: float(np.median([x[key] for x in rs]))
                     for key in ("wall_s", "cpu_s", "plant_s")}
        out[name]["rms_cartesian_mm"] = [round(x["rms_cartesian_m"] * 1e3, 4) for x in rs]
        out[name]["engine"], out[name]["rk4"] = rs[0]["engine"], rs[0]["rk4"]
    out["ratios"] = {f"{a}_over_{b}": {key: out[a][key] / out[b][key]
                                       for key in ("wall_s", "cpu_s", "plant_s")}
                     for a, b in (("mujoco", "pinocchio_lean"), ("mujoco", "pinocchio_compiled"),
                                  ("mujoco_flown", "mujoco"), ("mujoco_flown", "pinocchio_lean"))}
    measured = out["ratios"]["mujoco_over_pinocchio_lean"]["wall_s"]
    out["verdict"] = {"mujoco_over_lean_run_wall": {
        "target_max": TARGET_MUJOCO_OVER_LEAN, "measured": measured,
        "met": measured <= TARGET_MUJOCO_OVER_LEAN}}
    return out
