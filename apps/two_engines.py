"""Each controller on our plant and on MuJoCo, standard and real-world; and what breaks real-world.

    python -m apps.two_engines [--seeds 200-219] [--workers 2] [--out docs/results/two_engines]
    python -m apps.two_engines --section ablation [--seeds 200-202] [--out docs/results/real_world_ablation]

``table`` (default): every controller on the ``standard`` and ``real-world`` scenarios, each run
once with ``[plant] engine = "pinocchio"`` and once with ``"mujoco"``, held-out seeds 200–219; the
Cartesian RMS of the wrist centre, mean / p95 / worst and the lost runs. The flown drone is
MuJoCo's alone: ``real-world`` on the Pinocchio plant hovers still (no gusts, no sway), which the
table says. A mean that changes by more than 2× between the engines is marked.

``ablation``: ``standard`` on MuJoCo with each ingredient of ``real-world`` alone, then all of
them, per controller: which assumption breaks which controller.

Both write ``OUT.md`` and ``OUT.json`` (the records of every run in ``OUT.jsonl``, reused with
``--resume``). The compensators are trained (or found) once per (scenario, controller) before
the runs, on the Pinocchio plant, as ``ama run`` does.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

CONTROLLERS = ("pid", "ofmpc", "mpc+rbf", "mpc+rbf+dob", "ctc+rbf", "mpc")
ENGINES = ("pinocchio", "mujoco")
SCENARIOS = ("standard", "real-world")
INGREDIENTS = ("true arm", "Stribeck friction", "2 ms current loop", "Δq/T velocity",
               "Δq/T velocity + Kalman filter", "flown drone in gusts", "pose sensor")
DEFAULT_OUT = {"table": Path("docs/results/two_engines"),
               "ablation": Path("docs/results/real_world_ablation")}


def with_ingredients(names) -> "object":
    """``standard`` on MuJoCo with the named ingredients of ``real-world``."""
    from ama_pin.experiment.scenario import load_scenario
    std, rw = load_scenario("standard"), load_scenario("real-world")
    s = dataclasses.replace(std, plant=dataclasses.replace(std.plant, engine="mujoco"))
    rep = dataclasses.replace
    for name in names:
        if name == "true arm":
            s = rep(s, plant=rep(s.plant, description=rw.plant.description))
        elif name == "Stribeck friction":
            s = rep(s, plant=rep(s.plant, friction=rw.plant.friction))
        elif name == "2 ms current loop":
            s = rep(s, plant=rep(s.plant, actuator_lag_s=rw.plant.actuator_lag_s))
        elif name == "Δq/T velocity":
            s = rep(s, sensor=rw.sensor)
        elif name == "Δq/T velocity + Kalman filter":
            s = rep(s, sensor=rw.sensor, controller=rep(
                s.controller, state_estimator=rw.controller.state_estimator,
                settings=s.controller.settings + tuple(
                    kv for kv in rw.controller.settings if kv[0].startswith("state_estimator."))))
        elif name == "flown drone in gusts":
            s = rep(s, sway=(), drone=rw.drone)
        elif name == "pose sensor":
            s = rep(s, pose_sensor=rw.pose_sensor)
        else:
            raise ValueError(f"unknown ingredient {name!r}")
    return s


def scenario_of(spec: dict):
    """The scenario of a job spec: a built-in on an engine, or standard with ingredients."""
    from ama_pin.experiment.scenario import load_scenario
    from ama_pin.sim.flown_drone import FlownDroneSpec
    if "ingredients" in spec:
        return with_ingredients(spec["ingredients"])
    s = load_scenario(spec["scenario"])
    s = dataclasses.replace(s, plant=dataclasses.replace(s.plant, engine=spec["engine"]))
    if spec["engine"] != "mujoco" and s.drone.flown:  # the flown drone is MuJoCo's alone
        s = dataclasses.replace(s, drone=FlownDroneSpec())
    return s


def engine_job(spec: dict) -> dict:
    """One run: its Cartesian RMS [m], whether it completed, and its wall time [s]."""
    from ama_pin.core.errors import RunFailed
    from ama_pin.core.threads import limit_blas_threads
    from ama_pin.experiment.assemble import run_scenario
    start = time.perf_counter()
    with limit_blas_threads(1):
        try:
            metrics = run_scenario(scenario_of(spec), spec["controller"], spec["seed"],
                                   quiet=True, train=False).metrics
        except RunFailed as exc:
            metrics = exc.result.metrics
    return {"rms_cartesian_m": float(metrics["rms_cartesian_m"]),
            "rms_cartesian_world_m": metrics.get("rms_cartesian_world_m"),
            "status": metrics.get("status", "completed"), "wall_s": time.perf_counter() - start}


def prepare(specs) -> None:
    """Train (or find) each (scenario, controller)'s compensator once, here, before the runs."""
    from ama_pin.experiment.assemble import prepare_learned_parts
    from ama_pin.experiment.setup import scenario_arm
    seen = set()
    for spec in specs:
        key = (json.dumps(spec.get("ingredients", spec.get("scenario"))), spec["controller"])
        if key in seen:
            continue
        seen.add(key)
        scenario = scenario_of(spec)
        prepare_learned_parts(scenario, spec["controller"], scenario_arm(scenario))


def cell(records) -> dict:
    """mean / p95 / worst of the RMS [mm] and the lost runs of one cell."""
    rms = np.array([r["rms_cartesian_m"] * 1e3 for r in records])
    lost = sum(1 for r in records if r["status"] != "completed")  # the run's own verdict
    return {"mean_mm": float(rms.mean()), "p95_mm": float(np.percentile(rms, 95)),
            "worst_mm": float(rms.max()), "lost": lost, "runs": len(rms)}


def fmt(c: dict) -> str:
    """'mean / p95 / worst (n lost)'."""
    text = f"{c['mean_mm']:.3g} / {c['p95_mm']:.3g} / {c['worst_mm']:.3g}"
    return text + (f" ({c['lost']} lost)" if c["lost"] else "")


def parse_seeds(text: str) -> list[int]:
    """'200-219' or '200,201'."""
    if "-" in text:
        lo, hi = text.split("-")
        return list(range(int(lo), int(hi) + 1))
    return [int(s) for s in text.split(",")]


def table_specs(controllers, seeds):
    return [{"scenario": s, "engine": e, "controller": c, "seed": k}
            for s in SCENARIOS for c in controllers for e in ENGINES for k in seeds]


def ablation_specs(controllers, seeds):
    variants = [[]] + [[name] for name in INGREDIENTS] + [
        [n for n in INGREDIENTS if n != "Δq/T velocity + Kalman filter"],
        [n for n in INGREDIENTS if n != "Δq/T velocity"]]
    return [{"ingredients": v, "controller": c, "seed": k}
            for v in variants for c in controllers for k in seeds]


def write_table(records, controllers, seeds, out: Path, meta: dict) -> None:
    """The two-engine table: OUT.md and OUT.json."""
    rows, lines = [], []
    lines.append(f"Cartesian RMS of the wrist centre, held-out seeds {seeds[0]}–{seeds[-1]}, "
                 "mean / p95 / worst [mm]; ratio = MuJoCo mean / Pinocchio mean (** beyond 2×). "
                 "Shipped settings; the compensators trained on the Pinocchio plant serve both "
                 "engines. real-world on the Pinocchio plant: the drone hovers still (the flown "
                 "drone and its gusts are MuJoCo's alone).")
    lines.append("")
    lines.append("| controller | standard, Pinocchio | standard, MuJoCo | ratio "
                 "| real-world, Pinocchio | real-world, MuJoCo | ratio |")
    lines.append("|---|---|---|---|---|---|---|")
    for c in controllers:
        row = {"controller": c}
        cells = []
        for s in SCENARIOS:
            pair = []
            for e in ENGINES:
                got = [r for r in records if r["spec"].get("scenario") == s
                       and r["spec"]["engine"] == e and r["spec"]["controller"] == c]
                row[f"{s}/{e}"] = cell(got)
                pair.append(row[f"{s}/{e}"])
            ratio = pair[1]["mean_mm"] / pair[0]["mean_mm"]
            row[f"{s}/ratio"] = ratio
            mark = "**" if ratio > 2 or ratio < 0.5 else ""
            cells += [fmt(pair[0]), fmt(pair[1]), f"{mark}{ratio:.2f}×{mark}"]
        rows.append(row)
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    _write(out, "Each controller on both engines", lines, {"rows": rows, **meta})


def write_ablation(records, controllers, seeds, out: Path, meta: dict) -> None:
    """The ablation table: OUT.md and OUT.json."""
    variants = []
    for r in records:
        v = tuple(r["spec"]["ingredients"])
        if v not in variants:
            variants.append(v)
    names = {(): "standard on MuJoCo (none)",
             tuple(n for n in INGREDIENTS if n != "Δq/T velocity + Kalman filter"):
                 "all, raw Δq/T", tuple(n for n in INGREDIENTS if n != "Δq/T velocity"):
                 "all, Kalman-filtered Δq/T (= real-world)"}
    lines = [f"`standard` on MuJoCo with each ingredient of `real-world` alone, then all of them; "
             f"seeds {seeds[0]}–{seeds[-1]}, Cartesian RMS mean / p95 / worst [mm]; shipped "
             "settings, each scenario's compensator trained on first use on the Pinocchio plant.",
             "", "| ingredients | " + " | ".join(controllers) + " |",
             "|---|" + "---|" * len(controllers)]
    rows = []
    for v in variants:
        row = {"ingredients": list(v)}
        cells = []
        for c in controllers:
            got = [r for r in records if tuple(r["spec"]["ingredients"]) == v
                   and r["spec"]["controller"] == c]
            row[c] = cell(got)
            cells.append(fmt(row[c]))
        rows.append(row)
        lines.append(f"| {names.get(v, ' + '.join(v))} | " + " | ".join(cells) + " |")
    _write(out, "What breaks real-world: each ingredient alone and all together", lines,
           {"rows": rows, **meta})


def _write(out: Path, title: str, lines, data) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    reused = (f"; {data['runs_reused']} runs reused from the .jsonl records"
              if data.get("runs_reused") else "")
    head = [f"# {title}", "", f"Made by `{data['command']}` on {data['date']} "
            f"({data['wall_s']:.0f} s wall, load average {data['load_average']} at the start "
            f"and the end{reused}).", ""]
    out.with_suffix(".md").write_text("\n".join(head + list(lines)) + "\n")
    out.with_suffix(".json").write_text(json.dumps(data, indent=1) + "\n")


def main(argv=None) -> int:
    """Run the section's jobs (a sweep), then write its tables."""
    from ama_pin.experiment.sweep import run_sweep
    parser = argparse.ArgumentParser(prog="python -m apps.two_engines", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--section", choices=("table", "ablation"), default="table")
    parser.add_argument("--seeds", default=None, help="e.g. 200-219 (default: table 200-219, "
                        "ablation 200-202)")
    parser.add_argument("--controllers", default=",".join(CONTROLLERS))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("--resume", action="store_true")
    args = parser.parse_args(argv)
    seeds = parse_seeds(args.seeds or ("200-219" if args.section == "table" else "200-202"))
    controllers = [c for c in args.controllers.split(",") if c]
    out = args.out or DEFAULT_OUT[args.section]
    specs = (table_specs if args.section == "table" else ablation_specs)(controllers, seeds)
    started, load = time.perf_counter(), [round(os.getloadavg()[0], 1)]
    prepare(specs)
    summary = run_sweep(engine_job, specs, out_path=out.with_suffix(".jsonl"),
                        workers=args.workers, resume=args.resume, desc=args.section)
    failed = [r for r in summary.records if not r.ok]
    for r in failed:
        print(f"failed: {r.spec}: {r.error.splitlines()[0]}", file=sys.stderr)
    records = [{"spec": r.spec, **r.result} for r in summary.records if r.ok]
    load.append(round(os.getloadavg()[0], 1))
    meta = {"command": "python -m apps.two_engines " + " ".join(argv or sys.argv[1:]),
            "date": time.strftime("%Y-%m-%d %H:%M %Z"), "wall_s": time.perf_counter() - started,
            "load_average": load, "seeds": seeds, "failed_jobs": len(failed),
            "runs_measured": summary.n_run, "runs_reused": summary.n_reused}
    (write_table if args.section == "table" else write_ablation)(records, controllers, seeds,
                                                                 out, meta)
    print(out.with_suffix(".md").read_text())
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
