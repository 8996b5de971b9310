"""``ama bench``: the speed and accuracy targets, measured side by side in one run.

Sections (each a library function returning a JSON-able dict of measured numbers):

- ``ik`` — :func:`ama_pin.bench.ik.benchmark_ik`: RBF IK accuracy, refinement residual,
  batched four-branch time vs the vectorised closed form and a per-target loop.
- ``control`` — :func:`ama_pin.bench.control.benchmark_control`: the old path (numpy step,
  reference plant) and the new one (compiled step, lean plant) side by side: MPC + RBF step time
  (median / p99), 5 s run wall and CPU time, ratios; import time, first-run penalty, cold
  ``ama run``; 500 Hz and 1 kHz control; a sweep on two workers.
- ``peers`` (with ``--peers``) — :func:`ama_pin.bench.peers.benchmark_peers`: our MPC's problem
  on the nominal model solved by Crocoddyl + mim-solvers' CSQP (and casadi's SQP when
  installed), the same horizon, blocking and constraints, beside ours (optional extra ``peers``).
- ``cold`` — :func:`ama_pin.bench.cold_start.benchmark_cold_start`: the cold
  ``ama run --no-figures`` (no other flag, and with ``--kernel python``) in fresh processes
  beside a bare interpreter, and where the default run's wall time goes (imports, building the
  run, the loop, the outputs).
- ``can`` — :func:`ama_pin.bench.can.benchmark_loop`: the fixed-rate loop over the virtual
  CAN bus against the motor emulator at 100 Hz and 500 Hz (period error, deadline misses).
- ``viz`` — :func:`ama_pin.bench.live_viewer.benchmark_live_viewer`: that loop at 100 Hz running
  the standard scenario without and with the live viewer (and a browser on its pages).
- ``mujoco`` — :func:`ama_pin.bench.mujoco.benchmark_mujoco`: a 5 s standard run on MuJoCo
  (prescribed and flown drone) beside our compiled and lean Python plants, interleaved, medians;
  MuJoCo over the lean plant against its target (≤ 1.5×).

The machine may be shared and noisy: every section reports medians, and ratios are taken between
numbers measured in the same run. The report's ``machine`` names the CPU model, its ISA flags
(/proc/cpuinfo), numpy's SIMD dispatch and the load average before and after
(:mod:`ama_pin.bench.machine`).
"""

from __future__ import annotations

import importlib
import time
from pathlib import Path

from ama_pin.bench.machine import machine_record
from ama_pin.cli._arm import load_arm_arg, may_train, motors_arg
from ama_pin.cli._commands import command_help
from ama_pin.cli._common import add_arm_arguments, add_json_flag, print_json
from ama_pin.core.errors import ConfigError
from ama_pin.core.io import to_jsonable, write_json_atomic
from ama_pin.core.resources import PACKAGE_DATA
from ama_pin.planning.ik.store import ik_networks

SECTIONS = {
    "ik": ("ama_pin.bench.ik", "benchmark_ik"),
    "control": ("ama_pin.bench.control", "benchmark_control"),
    "can": ("ama_pin.bench.can", "benchmark_loop"),
    "viz": ("ama_pin.bench.live_viewer", "benchmark_live_viewer"),
    "peers": ("ama_pin.bench.peers", "benchmark_peers"),
    "mujoco": ("ama_pin.bench.mujoco", "benchmark_mujoco"),
    "cold": ("ama_pin.bench.cold_start", "benchmark_cold_start"),
}
DEFAULT_SECTIONS = ("ik", "control", "can", "viz", "mujoco", "cold")


def register(sub) -> None:
    parser = sub.add_parser(
        "bench", help=command_help("bench"),
        description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", default=",".join(DEFAULT_SECTIONS), metavar="LIST",
                        help="comma-separated sections to run (default: "
                             f"{', '.join(DEFAULT_SECTIONS)}; also: peers)")
    parser.add_argument("--peers", action="store_true",
                        help="also run the peers (Crocoddyl + mim-solvers' CSQP, casadi's SQP) on our "
                             "MPC's problem beside ours (extra 'peers')")
    parser.add_argument("--out", metavar="FILE",
                        help="also write the JSON report to FILE (atomically), e.g. "
                             "docs/results/bench.json")
    parser.add_argument("--quick", action="store_true",
                        help="smaller sample counts (a smoke run, not the reported numbers)")
    add_arm_arguments(parser, learned=True)
    add_json_flag(parser)
    parser.set_defaults(func=run)


def _sections(text: str) -> list[str]:
    names = [s.strip() for s in text.split(",") if s.strip()]
    for name in names:
        if name not in SECTIONS:
            raise ConfigError("--only", f"unknown section {name!r} (expected some of: "
                              f"{', '.join(SECTIONS)})", "argument")
    return names


def _arm_name(source: str) -> str:
    """The arm's file as the report names it: relative to the package's parent for a shipped
    description (the report is published; it names no folder of this machine), else as given."""
    path = Path(source).resolve()
    root = PACKAGE_DATA.parent.parent
    return str(path.relative_to(root)) if path.is_relative_to(root) else source


def run(args) -> int:
    report = {"machine": {**machine_record(),
                          "command": "ama bench " + " ".join(a for a in _argv_of(args))}}
    names = _sections(args.only)
    if args.peers and "peers" not in names:
        names.append("peers")
    arm = load_arm_arg(args)
    report["arm"] = _arm_name(arm.description.source)
    for name in names:
        module_name, func_name = SECTIONS[name]
        func = getattr(importlib.import_module(module_name), func_name)
        t0 = time.perf_counter()
        result = func(quick=args.quick, **_arm_options(name, args, arm))
        result["bench_wall_s"] = time.perf_counter() - t0
        report[name] = result
        if not args.json:
            _print_section(name, result)
    report["machine"]["load_average_1_5_15min_after"] = machine_record()["load_average_1_5_15min"]
    if args.out:
        write_json_atomic(args.out, to_jsonable(report))
    if args.json:
        print_json(report)
    return 0


def _arm_options(section: str, args, arm) -> dict:
    """The arm's pieces each section takes (its IK networks, its motors file); the live-viewer
    and peer sections run the package's arm on the standard scenario and take none."""
    if section == "ik":
        return {"arm": arm, "ik": ik_networks(arm, train=may_train(args), quiet=args.json)}
    if section in ("control", "mujoco"):
        return {"arm": arm, "train": may_train(args)}
    if section == "can":
        return {"arm": arm, "motors_path": motors_arg(args, arm)}
    return {}


def _print_section(name: str, result: dict, indent: str = "  ") -> None:
    print(f"[{name}]")

    def walk(obj, prefix):
        for key, value in obj.items():
            if isinstance(value, dict):
                print(f"{indent}{prefix}{key}:")
                walk(value, prefix + "  ")
            elif isinstance(value, float):
                print(f"{indent}{prefix}{key}: {value:.6g}")
            else:
                print(f"{indent}{prefix}{key}: {value}")

    walk(result, "")


def _argv_of(args) -> list[str]:
    """The options this report was made with (recorded in the report)."""
    out = [f"--only {args.only}"]
    out += ["--peers"] * bool(args.peers) + ["--quick"] * bool(args.quick)
    return out
