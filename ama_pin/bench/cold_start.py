"""Benchmark of the cold ``ama run --no-figures``: fresh processes, where the wall time goes.

Each repetition starts, interleaved, a bare interpreter (``python -c pass``: the floor no
command can go below), ``ama run --no-figures`` with no other flag (the default path: the
compiled step where its module is built) and the same with ``--kernel python`` (the numpy
step), and one probe process that runs the default command in-process with its phases timed:
importing numpy and Pinocchio, the rest of the command's imports, building the run
(``assemble``), the loop (``run_episode``) and writing the outputs. The caches are those of the
environment (a cold start means a fresh process, not an empty cache). Medians over the
repetitions; the load before and after says how far they are from a quiet machine's.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from ama_pin.bench.machine import cpuinfo

HEAVY = ("scipy", "numba", "llvmlite", "mujoco", "meshcat", "matplotlib", "can", "crocoddyl",
         "casadi")
"""Packages the probe reports as loaded or not (none is needed by the default run)."""

_PROBE = """
import json, sys, time
t0 = time.perf_counter()
import numpy, pinocchio
t1 = time.perf_counter()
import ama_pin.cli.run as command
t2 = time.perf_counter()
spent = {}
def timed(name, func):
    def wrapper(*args, **kwargs):
        start = time.perf_counter()
        try:
            return func(*args, **kwargs)
        finally:
            spent[name] = spent.get(name, 0.0) + time.perf_counter() - start
    return wrapper
for name in ("assemble", "run_episode", "write_outputs"):
    setattr(command, name, timed(name, getattr(command, name)))
from ama_pin.cli import main
status = main(["run", "--no-figures", "--json", "--out", sys.argv[1]])
t3 = time.perf_counter()
heavy = json.loads(sys.argv[2])
print(json.dumps({"status": status, "import_numpy_pinocchio_s": t1 - t0,
                  "import_rest_of_ama_run_s": t2 - t1, **{f"{k}_s": v for k, v in spent.items()},
                  "in_process_total_s": t3 - t0,
                  "heavy_loaded": sorted(h for h in heavy if h in sys.modules)}))
"""


def _wall_s(cmd: list[str], env: dict) -> float:
    start = time.perf_counter()
    subprocess.run(cmd, env=env, capture_output=True, check=True)
    return time.perf_counter() - start


def _load() -> list[float]:
    return [float(v) for v in os.getloadavg()] if hasattr(os, "getloadavg") else []


def benchmark_cold_start(repeats: int = 7, quick: bool = False) -> dict:
    """Cold ``ama run --no-figures`` walls and the default run's phases (module doc).

    Args:
        repeats: fresh processes of each kind (medians reported).
        quick: 2 repeats (a smoke run, not the reported numbers).

    Returns:
        A JSON-able dict: wall medians [s], the ratio default / numpy step, the phases of the
        probe (medians [s]), the heavy packages the default run loaded, CPU and load.
    """
    if quick:
        repeats = 2
    env = dict(os.environ)
    load_before = _load()
    walls: dict[str, list[float]] = {"python_pass": [], "default": [], "kernel_python": []}
    phases: list[dict] = []
    with tempfile.TemporaryDirectory() as tmp:
        run = [sys.executable, "-m", "ama_pin", "run", "--no-figures", "--out", f"{tmp}/out"]
        _wall_s(run, env)                            # the caches warm (kernels, learned parts)
        for _ in range(repeats):
            walls["python_pass"].append(_wall_s([sys.executable, "-c", "pass"], env))
            walls["default"].append(_wall_s(run, env))
            walls["kernel_python"].append(_wall_s(run + ["--kernel", "python"], env))
            out = subprocess.run([sys.executable, "-c", _PROBE, f"{tmp}/probe", json.dumps(HEAVY)],
                                 env=env, capture_output=True, text=True, check=True)
            phases.append(json.loads(out.stdout.strip().splitlines()[-1]))
    med = {k: float(np.median(v)) for k, v in walls.items()}
    keys = [k for k in phases[0] if k.endswith("_s")]
    return {
        "repeats": repeats,
        "cold_ama_run_no_figures_wall_s": {"median": med["default"],
                                           "min": float(np.min(walls["default"]))},
        "cold_ama_run_no_figures_kernel_python_wall_s": {
            "median": med["kernel_python"], "min": float(np.min(walls["kernel_python"]))},
        "python_interpreter_start_wall_s_median": med["python_pass"],
        "ratio_default_to_kernel_python": med["default"] / med["kernel_python"],
        "phases_of_the_default_run_s_median": {k: float(np.median([p[k] for p in phases]))
                                               for k in keys},
        "heavy_packages_loaded_by_the_default_run": phases[-1]["heavy_loaded"],
        "targets": {"cold_run_s_max": 0.8, "default_over_kernel_python_max": 1.0},
        "cpu": cpuinfo(), "load_average_1_5_15min": load_before,
        "load_average_1_5_15min_after": _load(),
    }
