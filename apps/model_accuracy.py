"""Model-accuracy studies: the paper's nominal model (Eq. 8) against the full Pinocchio dynamics.

    python -m apps.model_accuracy [--quick] [--workers N] [--scheduler ADDR] [--resume] [--out DIR]

Writes ``report.md``, PNG figures, ``results.json`` and one CSV per table into ``--out``
(default ``docs/results/model_accuracy``). Q1 (model error over the joint space) needs only the
model layer; Q2–Q3 run closed-loop sweeps through :func:`ama_pin.experiment.sweep.run_sweep` (the records
go to ``runs.jsonl`` as they finish; ``--resume`` reuses them); Q4 compares IK methods.
Built on the library's public API only (see docs/studies.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from apps import _study_closed_loop as cl
from apps import _study_identify as q5
from apps import _study_model_error as q1
from apps import _study_render as render
from apps._study_report import write_csv, write_json

from ama_pin.model.dynamics import FullDynamics, NominalDynamics
from ama_pin.model.robot import load_arm
from ama_pin.experiment.sweep import run_sweep

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "docs" / "results" / "model_accuracy"


def parse_args(argv=None) -> argparse.Namespace:
    """The command line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="small grids and sweeps (a smoke test, not the report's numbers)")
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes (default: os.cpu_count(); 0 = serial)")
    parser.add_argument("--scheduler", default=None,
                        help="Dask scheduler address: run the sweeps on that cluster")
    parser.add_argument("--resume", action="store_true",
                        help="reuse the runs already recorded in OUT/runs.jsonl")
    parser.add_argument("--retry-failed", action="store_true",
                        help="with --resume, run again the runs recorded as failed")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output directory")
    parser.add_argument("--only", default="identify,q1,q2,q3,q4,q5,timing,scale",
                        help="comma-separated parts to run (default: all; 'scale' only with "
                             "--scale-runs)")
    parser.add_argument("--q5-reduced", action="store_true",
                        help="Q5 at reduced size: one seed per cell, wind 0/1/4×, encoder noise "
                             "1/16×, 20 s only, quantised or not (the full Q5 runs 2 seeds of "
                             "13 cells)")
    parser.add_argument("--timing-runs", type=int, default=None,
                        help="runs of the 1-vs-2-worker speed-up measurement (default 40)")
    parser.add_argument("--engine", choices=("pinocchio", "mujoco"), default=None,
                        help="what integrates every closed-loop run's plant (default: each "
                             "scenario's [plant] engine); the compensators stay the ones "
                             "trained on the Pinocchio plant")
    parser.add_argument("--scale-runs", type=int, default=0,
                        help="part 'scale': run this many standard runs (e.g. 1000) with "
                             "--workers and measure the wall time (default 0: skip it)")
    return parser.parse_args(argv)


def plant_model_settings():
    """Payload [kg] and link-mass scale of the standard scenario's plant."""
    from ama_pin.experiment.scenario import load_scenario

    plant = load_scenario("standard").plant
    return float(plant.payload_kg), float(plant.link_mass_scale)


def standard_trajectory():
    """(t, q, q̇, q̈) of the standard scenario's joint reference."""
    ref = cl.standard_reference()
    return ref.t_s, ref.q_rad, ref.dq_rad_s, ref.ddq_rad_s2


def identify_spec(args) -> "q5.IdentSpec":
    """The excitation that identifies the standard plant for Q1–Q3 (a 4 s one in --quick)."""
    return (q5.IdentSpec(duration_s=4.0, period_s=4.0, harmonics=3, max_iterations=2,
                         sweep_s=0.0)
            if args.quick else q5.IdentSpec())


def identified_scenario(args, out: Path) -> str:
    """The scenario file whose controllers use the identified model (made by part identify),
    relative to the working directory when inside it (the runs' records name no machine's
    folders)."""
    path = out / "identified.toml"
    if not path.exists():
        part_identify(args, out)
    resolved, here = path.resolve(), Path.cwd().resolve()
    return str(resolved.relative_to(here)) if resolved.is_relative_to(here) else str(resolved)


def scenario_label(scenario: str) -> str:
    """A scenario as the tables name it: a built-in's name, a file's name."""
    return Path(scenario).name if scenario.endswith(".toml") else scenario


def part_identify(args, out: Path) -> dict:
    """Identify the standard plant from one excitation: the identified model of Q1–Q3."""
    spec = identify_spec(args)
    _, err = q5.identified_arm(out, spec)
    rows = [{"quantity": "payload [kg]", "truth": load_scenario_plant().payload_kg,
             "identified": err["payload_kg"], "relative_error": err["payload_error"]},
            {"quantity": "link-mass scale", "truth": load_scenario_plant().link_mass_scale,
             "identified": err["mass_scale"], "relative_error": err["mass_scale_error"]},
            {"quantity": "viscous friction, worst joint", "truth": None, "identified": None,
             "relative_error": err["viscous_error_max"]},
            {"quantity": "Coulomb friction, worst joint", "truth": None, "identified": None,
             "relative_error": err["coulomb_error_max"]}]
    for model, rms_nm in err["validation_torque_rms_nm"].items():
        rows.append({"quantity": f"held-out torque RMS, {model} [N·m] (per joint)",
                     "truth": None, "identified": ", ".join(f"{v:.3g}" for v in rms_nm),
                     "relative_error": None})
    return {"title": "Identification of the standard plant", "rows": rows, "errors": err,
            "columns": [("quantity", "quantity"), ("truth", "plant"),
                        ("identified", "identified"), ("relative_error", "relative error")],
            "intro": [f"One {spec.duration_s:g} s excitation (`ama excite`'s design) on the "
                      f"standard scenario, disturbance seed {spec.seed}, identified by `ama "
                      "identify`'s library functions; the last quarter of the log held out. "
                      "The identified description (`identified_arm.toml`) is the "
                      "\"identified\" model of Q1–Q3 (scenario `identified.toml`)."]}


def load_scenario_plant():
    """The standard scenario's plant spec (the truth the identification is scored against)."""
    from ama_pin.experiment.scenario import load_scenario

    return load_scenario("standard").plant


def part_q5(args, out: Path) -> dict:
    """Q5: identification error against encoder noise, wind, excitation length, quantisation."""
    base = identify_spec(args)
    if args.quick:
        axes = [("quantisation", "MIT sensor quantisation", "quantise", [True])]
    elif args.q5_reduced:
        axes = [("noise", "encoder noise × standard", "noise_scale", [1.0, 16.0]),
                ("wind", "wind × standard", "wind_scale", [0.0, 1.0, 4.0]),
                ("quantisation", "MIT sensor quantisation", "quantise", [False, True])]
    else:
        axes = [("noise", "encoder noise × standard", "noise_scale", [0.0, 1.0, 4.0, 16.0]),
                ("wind", "wind × standard", "wind_scale", [0.0, 1.0, 2.0, 4.0]),
                ("duration", "excitation length [s] (10 s of it the friction sweep)", "duration_s",
                 [20.0, 30.0, 50.0]),
                ("quantisation", "MIT sensor quantisation", "quantise", [False, True])]
    n_seeds = 1 if args.quick or args.q5_reduced else 2
    cells = [(key, title, value, [dataclasses.replace(base, **{name: value}, seed=base.seed + i)
                                  for i in range(n_seeds)])
             for key, title, name, values in axes for value in values]
    summary = run_sweep(q5.identification_job, [s for *_, specs in cells for s in specs],
                        out_path=out / "runs_identify.jsonl", workers=args.workers,
                        scheduler=args.scheduler, resume=args.resume,
                        retry_failed=args.retry_failed, desc="Q5")
    rows, k = [], 0
    for key, title, value, specs in cells:
        records = [r for r in summary.records[k:k + len(specs)] if r.ok]
        k += len(specs)
        worst = (lambda name: max(r.result[name] for r in records) if records else None)  # noqa: E731
        rows.append({"axis": title, "value": value, "runs": len(specs), "ok": len(records),
                     "payload_error": worst("payload_error"),
                     "mass_scale_error": worst("mass_scale_error"),
                     "viscous_error_max": worst("viscous_error_max"),
                     "coulomb_error_max": worst("coulomb_error_max"),
                     "validation_ratio_description": worst("validation_ratio_description"),
                     "validation_ratio_nominal": worst("validation_ratio_nominal")})
    write_csv(out / "q5_identification.csv", rows)
    return {"title": "Q5 — How does identification error grow?", "rows": rows,
            "sweep": sweep_stats(summary), "columns": [
                ("axis", "factor"), ("value", "value"), ("ok", "runs"),
                ("payload_error", "payload error"), ("mass_scale_error", "mass-scale error"),
                ("viscous_error_max", "viscous error (worst joint)"),
                ("coulomb_error_max", "Coulomb error (worst joint)"),
                ("validation_ratio_description", "held-out RMS / description's"),
                ("validation_ratio_nominal", "held-out RMS / nominal's")],
            "intro": [f"One factor at a time around a {base.duration_s:g} s excitation on the "
                      f"standard scenario, {n_seeds} seed(s) per cell (seeds {base.seed}+), the "
                      "worst over the seeds; errors relative to the plant's truth; the held-out "
                      "ratios pool the three joints (RMS over joints of the per-joint RMS). "
                      "Quantisation: the logged angles on the 16-bit grid of ±12.5 rad and the "
                      "torques on the 12-bit grid of ±10 N·m (the MIT frames), truncating."
                      + (" Reduced size (`--q5-reduced`): one seed, no excitation-length axis."
                         if args.q5_reduced and not args.quick else "")]}


def part_q1(args, out: Path) -> dict:
    """Q1: the nominal model's torque error over the joint space and along the trajectory."""
    arm = load_arm()
    nominal = NominalDynamics.from_description(arm.description)
    payload_kg, mass_scale = plant_model_settings()
    models = {"unloaded": FullDynamics(arm.model),
              f"plant (payload {payload_kg} kg, masses ×{mass_scale})":
                  FullDynamics(arm.with_payload(payload_kg, mass_scale))}
    trajectory = standard_trajectory()
    conditions = [q1.MotionCondition("rest", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
                  q1.moving_condition_of("standard-peak", trajectory[2], trajectory[3]),
                  q1.FAST]
    result = q1.run_q1(models, nominal, conditions, 15 if args.quick else 61, out, trajectory)
    result["payload_kg"], result["mass_scale"] = payload_kg, mass_scale
    rows = []
    for model, by_condition in result["grid"].items():
        for condition, summary in by_condition.items():
            rows += q1_rows(model, condition, summary)
    for model, summary in result["trajectory"].items():
        rows += q1_rows(model, "standard trajectory", summary)
    write_csv(out / "q1_model_error.csv", rows)
    result["rows"] = rows
    result["model_comparison"] = model_comparison(args, out, trajectory,
                                                  models[list(models)[1]], nominal, arm)
    return result


def model_comparison(args, out: Path, trajectory, plant, nominal, arm) -> list[dict]:
    """RMS torque error against the plant along the trajectory of the nominal, the full
    (description) and the identified model, per joint."""
    identified = FullDynamics(load_arm(out / "identified_arm.toml").model) if (
        identified_scenario(args, out)) else None
    _, q, dq, ddq = trajectory
    truth = np.array([plant.inverse_dynamics(*x) for x in zip(q, dq, ddq)])
    rows = []
    for name, model in (("nominal (Eq. 8)", nominal), ("full (description)", FullDynamics(arm.model)),
                        ("identified", identified)):
        tau = np.array([model.inverse_dynamics(*x) for x in zip(q, dq, ddq)])
        for j, value in enumerate(np.sqrt(np.mean((tau - truth) ** 2, axis=0))):
            rows.append({"model": name, "joint": j + 1, "rms_error_nm": float(value)})
    return rows


def q1_rows(model: str, condition: str, summary: dict) -> list[dict]:
    """Flat CSV rows (one per joint) of a Q1 summary."""
    rows = []
    for j in summary["joints"]:
        row = {"model": model, "condition": condition, "joint": j["joint"],
               "rms_error_nm": j["rms_error_nm"], "max_abs_error_nm": j["max_abs_error_nm"],
               "rms_tau_full_nm": j["rms_tau_full_nm"], "dominant_term": j["dominant_term"]}
        row.update({f"rms_{k}_nm": v for k, v in j["term_rms_nm"].items()})
        rows.append(row)
    return rows


Q2_ROWS = (  # (label, scenario, controller): the prediction model comes from the scenario
    ("MPC, nominal model", "standard", "mpc"),
    ("MPC + RBF, nominal model", "standard", "mpc+rbf"),
    ("MPC, full model", "full-model", "mpc"),
    ("MPC + RBF, full model", "full-model", "mpc+rbf"),
    ("CTC + RBF, nominal model", "standard", "ctc+rbf"),
)
Q3_CONFIGS = (  # the controllers swept in Q3
    ("MPC, nominal", "standard", "mpc"),
    ("MPC + RBF, nominal", "standard", "mpc+rbf"),
    ("MPC, full", "full-model", "mpc"),
    ("CTC + RBF, nominal", "standard", "ctc+rbf"),
)
CELL_COLUMNS = [("label", "controller"), ("value", "value"), ("n_runs", "runs"),
                ("n_failed", "failed"), ("rms_median_m", "median RMS [m]"),
                ("rms_p95_m", "p95 RMS [m]"), ("rms_max_m", "max RMS [m]"),
                ("constraint_violations", "violations"), ("qp_failures", "QP failures")]


def sweep(args, out: Path, specs, desc: str):
    """Run closed-loop specs through the sweep engine into OUT/runs.jsonl."""
    return run_sweep(cl.closed_loop_job, specs, out_path=out / "runs.jsonl", workers=args.workers,
                     scheduler=args.scheduler, resume=True, retry_failed=args.retry_failed,
                     desc=desc)  # a fresh study starts an empty file (main); equal specs run once


def sweep_stats(summary) -> dict:
    """How a sweep ran (for results.json)."""
    return {"n_jobs": len(summary.records), "n_run": summary.n_run, "n_reused": summary.n_reused,
            "n_failed": summary.n_failed, "wall_s": summary.wall_s, "mode": summary.mode,
            "workers": summary.workers}


QUICK_DURATION_S = 1.0


def run_spec(args, scenario: str, controller: str, seed: int, overrides=(), **fields):
    """A :class:`RunSpec`; with ``--quick`` the run lasts QUICK_DURATION_S (the same path, faster).

    Equal specs are one job: Q3's cells at the standard values reuse Q2's runs of the same seed."""
    if args.quick:
        overrides = (("reference.duration_s", QUICK_DURATION_S), *overrides)
    if getattr(args, "engine", None):
        overrides = (("plant.engine", args.engine), *overrides)
    return cl.RunSpec(scenario, controller, seed, tuple(overrides), **fields)


def failure_notes(rows: list[dict]) -> list[str]:
    """One Markdown line per distinct failure reason among the rows' runs."""
    notes = []
    for row in rows:
        for reason in row.get("failures", []):
            line = f"- failed runs of *{row['label']}*: {reason.replace('`', chr(39))}"
            if line not in notes:
                notes.append(line)
    return (["**Failed runs (recorded with their reason in runs.jsonl):**", "", *notes]
            if notes else [])


def seeds(args) -> list[int]:
    """The noise/disturbance seeds of each sweep cell."""
    return [0] if args.quick else [0, 1, 2]


def with_identified(args, out: Path, rows):
    """The rows plus plain MPC on the identified model."""
    return (*rows, ("MPC, identified model", identified_scenario(args, out), "mpc"))


def part_q2(args, out: Path) -> dict:
    """Q2: the four model × compensator rows, CTC + RBF, and MPC on the identified model."""
    n_seeds = 1 if args.quick else 5
    q2_rows = with_identified(args, out, Q2_ROWS)
    # beside each row, the same runs on MuJoCo (unless the whole study runs on one --engine)
    engines = [()] if getattr(args, "engine", None) else [(), (("plant.engine", "mujoco"),)]
    cells = [[run_spec(args, scenario, controller, seed, engine) for seed in range(n_seeds)]
             for engine in engines for _, scenario, controller in q2_rows]
    summary = sweep(args, out, [s for specs in cells for s in specs], "Q2")
    per_cell = [summary.records[i * n_seeds:(i + 1) * n_seeds] for i in range(len(cells))]
    rows = []
    for i, (label, scenario, controller) in enumerate(q2_rows):
        records = per_cell[i]
        rows.append({"label": label, "scenario": scenario_label(scenario),
                     "controller": controller, **cl.cell_stats(records),
                     **cl.mean_metrics(records)})
        if len(engines) > 1:
            mujoco = cl.cell_stats(per_cell[len(q2_rows) + i])
            rows[-1].update(mujoco_rms_median_m=mujoco["rms_median_m"],
                            mujoco_n_failed=mujoco["n_failed"])
    write_csv(out / "q2_closed_loop.csv", rows)
    cl.plot_rows(rows, out / "q2_closed_loop.png")
    return {"rows": rows, "n_seeds": n_seeds, "sweep": sweep_stats(summary),
            "notes": failure_notes(rows),
            "figures": [("q2_closed_loop.png", "Cartesian RMS per controller, standard scenario")],
            "columns": [
        ("label", "controller (prediction model)"), ("scenario", "scenario"), ("n_runs", "runs"),
        ("rms_median_m", "median RMS [m]"), ("rms_p95_m", "p95 RMS [m]"),
        ("mean_max_cartesian_error_m", "mean max error [m]"),
        ("mean_slew_saturation_fraction", "Δu at limit (fraction)"),
        ("constraint_violations", "violations"), ("qp_failures", "QP failures"),
        ("n_failed", "failed runs")] + ([("mujoco_rms_median_m", "MuJoCo: median RMS [m]"),
                                        ("mujoco_n_failed", "MuJoCo: failed runs")]
                                       if len(engines) > 1 else []),
        "intro": [f"Standard scenario, {n_seeds} seed(s) per row (noise, wind and sway phases). "
                  "The nominal rows use the built-in `standard` scenario (controller model = Eq. 8), "
                  "the full rows `full-model` (controller model = Pinocchio model of the nominal "
                  "arm; the plant still carries the 0.3 kg payload and ×1.15 masses)."
                  + (" The MuJoCo columns are the same runs (seeds, settings, weights) with "
                     "`[plant] engine = \"mujoco\"` (docs/simulation.md)."
                     if len(engines) > 1 else "")]}


def q3_axes(quick: bool):
    """(key, title, RunSpec field builder, values) of the Q3 sweeps."""
    def override(path):
        return lambda v: {"overrides": ((path, v),)}

    axes = [
        ("payload", "Payload [kg]", override("plant.payload_kg"), [0.0, 0.1, 0.3, 0.5]),
        ("mass_error", "Link-mass scale of the plant (1 = nominal)",
         override("plant.link_mass_scale"), [0.7, 0.85, 1.0, 1.15, 1.3]),
        ("wind", "Wind amplitude × standard", lambda v: {"wind_scale": v}, [0.0, 1.0, 2.0, 4.0]),
        ("sway", "Drone-sway amplitude × standard", lambda v: {"sway_scale": v}, [0.0, 1.0, 2.0, 4.0]),
        ("friction", "Friction × standard", lambda v: {"friction_scale": v}, [0.0, 1.0, 2.0, 4.0]),
    ]
    if quick:
        axes = [(k, t, b, [v[0], v[-1]]) for k, t, b, v in axes[:1]]
    return axes


def part_q3(args, out: Path) -> dict:
    """Q3: one-factor sweeps around the standard scenario, and Monte Carlo over random paths."""
    configs = Q3_CONFIGS[1:2] if args.quick else with_identified(args, out, Q3_CONFIGS)
    cells = []  # (axis key, value, config label, specs)
    for key, _title, build, values in q3_axes(args.quick):
        for value in values:
            for label, scenario, controller in configs:
                cells.append((key, value, label, [
                    run_spec(args, scenario, controller, seed, **build(value))
                    for seed in seeds(args)]))
    n_paths = 1 if args.quick else 20
    paths, rejected = cl.random_paths(n_paths, seed=7, template=cl.build_scenario(cl.RunSpec()))
    for label, scenario, controller in configs:
        cells.append(("monte_carlo", "random paths", label, [
            run_spec(args, scenario, controller, i, control_points_m=p)
            for i, p in enumerate(paths)]))
    summary = sweep(args, out, [s for *_, specs in cells for s in specs], "Q3")
    by_axis: dict[str, list] = {}
    mc_rms: dict[str, list] = {}
    k = 0
    for key, value, label, specs in cells:
        records = summary.records[k:k + len(specs)]
        k += len(specs)
        by_axis.setdefault(key, []).append({"axis": key, "value": value, "label": label,
                                            **cl.cell_stats(records)})
        if key == "monte_carlo":
            mc_rms[label] = cl.rms_values(records)
    titles = {key: title for key, title, *_ in q3_axes(args.quick)}
    titles["monte_carlo"] = (f"Monte Carlo: {n_paths} random reachable cubic Bézier paths "
                             f"({rejected} candidates rejected by the planner)")
    axes = []
    for key, rows in by_axis.items():
        figure = f"q3_{key}.png"
        if key != "monte_carlo":
            cl.plot_sweep(rows, titles[key], out / figure)
        else:
            cl.plot_distributions(mc_rms, titles[key], out / figure)
        axes.append({"key": key, "title": titles[key], "rows": rows,
                     "figures": [(figure, titles[key])]})
    write_csv(out / "q3_robustness.csv", [r for a in axes for r in a["rows"]])
    return {"axes": axes, "columns": CELL_COLUMNS, "n_seeds": len(seeds(args)),
            "sweep": sweep_stats(summary),
            "notes": failure_notes([r for a in axes for r in a["rows"]]),
            "intro": [f"One factor at a time around the standard scenario, {len(seeds(args))} "
                      "seed(s) per cell; the Monte Carlo cell runs each random path once "
                      "(seed = path index). Median / 95th percentile / max over the runs of a cell."]}


TIMING_ROUNDS = 2


def part_timing(args, out: Path) -> dict:
    """The speed-up target: n standard runs with 1 and with 2 worker processes, interleaved in
    rounds (1, 2, 1, 2: a drift of the shared machine's load hits both alike)."""
    n = args.timing_runs or (2 if args.quick else 40)
    per_round = max(1, n // TIMING_ROUNDS)
    rounds = []
    for k in range(TIMING_ROUNDS):
        specs = [run_spec(args, "standard", "mpc+rbf", 10_000 + k * per_round + i)
                 for i in range(per_round)]
        for workers in (1, 2):
            summary = run_sweep(cl.closed_loop_job, specs, workers=workers, resume=False,
                                desc=f"timing round {k + 1} ×{workers}")
            rounds.append({"round": k + 1, "workers": workers, "runs": per_round,
                           "failed": summary.n_failed, "wall_s": summary.wall_s,
                           "median_run_s": float(np.median([r.wall_s for r in summary.records])),
                           "load_average_1min": os.getloadavg()[0]})
    rows = []
    for workers in (1, 2):
        mine = [r for r in rounds if r["workers"] == workers]
        wall = sum(r["wall_s"] for r in mine)
        runs = sum(r["runs"] for r in mine)
        rows.append({"workers": workers, "runs": runs, "wall_s": wall, "runs_per_s": runs / wall,
                     "median_run_s": float(np.median([r["median_run_s"] for r in mine])),
                     "estimate_1000_runs_s": 1000 * wall / runs})
    for row in rows:
        row["speedup_vs_1"] = rows[0]["wall_s"] / row["wall_s"]
    speedup = rows[1]["speedup_vs_1"]
    per_round_speedups = [a["wall_s"] / b["wall_s"] for a, b in zip(rounds[::2], rounds[1::2])]
    speedups_text = ", ".join(f"{x:.2f}×" for x in per_round_speedups)
    loads_text = ", ".join(f"{r['load_average_1min']:.1f}" for r in rounds)
    write_csv(out / "timing.csv", rounds)
    duration = QUICK_DURATION_S if args.quick else cl.build_scenario(cl.RunSpec()).reference.duration_s
    return {"rows": rows, "rounds": rounds, "speedup_2_over_1": speedup, "columns": [
        ("workers", "worker processes"), ("runs", "runs"), ("wall_s", "wall time [s]"),
        ("runs_per_s", "runs/s"), ("median_run_s", "median run [s]"),
        ("speedup_vs_1", "speed-up vs 1"),
        ("estimate_1000_runs_s", "1,000 runs, ESTIMATE [s]")],
        "intro": [f"{runs} closed-loop runs of the standard scenario ({duration:g} s each, "
                  f"MPC + RBF) with 1 and with 2 worker processes, in {TIMING_ROUNDS} interleaved "
                  "rounds (1, 2, 1, 2) in the same session (spawn process pool; the wall time "
                  "includes starting the workers). The last column is an estimate "
                  "(1000 × wall time / runs); the measured 1,000-run sweep is the next section."],
        "notes": [f"Speed-up of 2 processes over 1: {speedup:.2f}× (per round: {speedups_text}; "
                  f"1-min load average after each sweep: {loads_text}). "
                  "Caveat: this 2-core machine was shared with six other helpers' work, so the "
                  "timings include their load; on an idle machine expect close to 2×."]}


def part_scale(args, out: Path) -> dict:
    """The scale target, measured: ``--scale-runs`` standard runs with ``--workers``."""
    n = args.scale_runs
    specs = [run_spec(args, "standard", "mpc+rbf", 20_000 + i) for i in range(n)]
    load_before = os.getloadavg()[0]
    summary = run_sweep(cl.closed_loop_job, specs, out_path=out / "runs_scale.jsonl",
                        workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                        desc=f"{n} runs")
    walls = [r.wall_s for r in summary.records if r.ok]
    row = {"runs": n, "mode": summary.mode, "workers": summary.workers,
           "failed": summary.n_failed, "wall_s": summary.wall_s,
           "runs_per_s": summary.n_run / summary.wall_s if summary.n_run else None,
           "median_run_s": float(np.median(walls)) if walls else None,
           "busy_fraction": sum(walls) / (summary.wall_s * summary.workers) if summary.n_run else None,
           "measured": "yes" if not summary.n_reused
           else f"partly: {summary.n_reused} runs reused from runs_scale.jsonl",
           "load_average_1min": [load_before, os.getloadavg()[0]],
           **{k: v for k, v in cl.cell_stats(summary.records).items()
              if k in ("rms_median_m", "rms_p95_m", "rms_max_m", "constraint_violations",
                       "qp_failures")}}
    duration = QUICK_DURATION_S if args.quick else cl.build_scenario(cl.RunSpec()).reference.duration_s
    return {"rows": [row], "title": f"{n:,} closed-loop runs, measured", "columns": [
        ("runs", "runs"), ("mode", "mode"), ("workers", "workers"), ("wall_s", "wall time [s]"),
        ("runs_per_s", "runs/s"), ("median_run_s", "median run [s]"),
        ("busy_fraction", "workers busy"), ("failed", "failed"), ("measured", "measured"),
        ("rms_median_m", "median RMS [m]"), ("rms_p95_m", "p95 RMS [m]"),
        ("rms_max_m", "max RMS [m]"), ("constraint_violations", "violations"),
        ("qp_failures", "QP failures")],
        "intro": [f"{n:,} runs of the standard scenario ({duration:g} s each, MPC + RBF, seeds "
                  f"20000+, plant engine: {args.engine or 'the scenario’s'}), "
                  f"20000+), records in runs_scale.jsonl. 1-min load average before/after: "
                  f"{load_before:.1f} / {row['load_average_1min'][1]:.1f} (2 cores, shared)."]}


def rbf_ik_for(branch: str, quick: bool):
    """the shipped RBF IK when its weights exist for this arm, else one module trained now
    with the IK trainer's ``train_module`` (smaller with ``--quick``); returns (RBFIK, provenance text)."""
    from ama_pin.core.errors import WeightsMismatch
    from ama_pin.planning.ik.rbf_ik import RBFIK, load_rbf_ik
    from ama_pin.planning.ik.training import TrainSettings, train_module

    if not quick:
        try:
            return load_rbf_ik(), "the shipped weights (ama_pin/data/ik_weights.npz)"
        except WeightsMismatch as exc:
            reason = str(exc)
    else:
        reason = "--quick"
    settings = (TrainSettings(n_samples=1500, n_centres=100, max_iterations=3) if quick
                else TrainSettings(n_samples=3000, n_centres=300, max_iterations=10))
    trained = train_module(load_arm().geometry, branch, settings)
    ik = RBFIK({branch: trained.network}, {branch: trained.centre_rad}, settings.input_kind)
    return ik, (f"a module trained for this study with train_module({settings}) "
                f"(test RMS {trained.test_rms_rad:.2e} rad), because: {reason}")


def part_q4(args, out: Path) -> dict:
    """Q4: IK position error of the real arm vs the geometric error, three methods."""
    from apps import _study_ik as q4

    reference = cl.standard_reference()
    ik, provenance = rbf_ik_for(reference.branch, args.quick)
    settings = q4.IKStudySettings()
    if args.quick:
        settings = q4.IKStudySettings(error_scales=(0.0, 1.0), n_online=300, n_test=100)
    result = q4.run_q4(load_arm().geometry, ik, reference, settings)
    q4.plot_q4(result, out / "q4_ik_error.png", out / "q4_online_curve.png")
    write_csv(out / "q4_ik.csv", result["rows"])
    s = settings
    result.update({
        "columns": [("error_scale", "error scale s"), ("d_length_mm", "|Δ length| [mm]"),
                    ("d_joint_deg", "|Δ joint zero| [deg]"), ("method", "IK method"),
                    ("n_targets", "targets"), ("rms_m", "RMS position error [m]"),
                    ("max_m", "max position error [m]")],
        "figures": [("q4_ik_error.png", "RMS position error of the real arm vs the length error"),
                    ("q4_online_curve.png", "online learning curves (RMS error vs updates)")],
        "intro": [f"Branch {result['branch']} of the standard reference. The real arm = the upper layer's "
                  "GeometricPerturbation × s (s = 1: a2 +2, a3 −2, d3 +2, d4 −2 mm; joint zeros "
                  "+0.5°, −0.5°, +0.5°). Targets: the standard path's encoder configurations and "
                  f"{s.n_test} held-out ones of the task region (reference configurations ± "
                  f"{s.joint_spread_rad} rad, ≥ {s.clearance_m} m from singular surfaces), mapped "
                  f"through the real FK. Online updates: the planner's OnlineRLS on {s.n_online} measured "
                  f"pairs (encoder q, p = FK_real(q) + N(0, ({s.noise_m} m)²) per axis) from the "
                  f"same region, in blocks of {s.block}. RBF IK: {provenance}."]})
    return result


def compact_runs(path: Path) -> None:
    """Keep one line per job id (the latest) in a runs file that reruns appended to."""
    from ama_pin.core.io import write_text_atomic
    from ama_pin.experiment.sweep import read_records

    if path.exists():
        records = read_records(path)
        write_text_atomic(path, "".join(r.to_json() + "\n" for r in records.values()))


def previous_results(out: Path, parts: set[str], quick: bool) -> dict:
    """The parts of OUT/results.json that this call does not rerun (``--only``), so that the
    report keeps them; nothing when every part runs or the old file is of the other mode."""
    import json

    path = out / "results.json"
    if parts >= PARTS.keys() - {"scale"} or not path.exists():
        return {}
    old = json.loads(path.read_text())
    if old.get("meta", {}).get("quick") != quick:
        return {}
    return {k: v for k, v in old.items() if k in PARTS and k not in parts}


PARTS = {"identify": part_identify, "q1": part_q1, "q2": part_q2, "q3": part_q3, "q4": part_q4,
         "q5": part_q5, "timing": part_timing, "scale": part_scale}


def main(argv=None) -> int:
    """Run the selected parts, then write results.json, the CSVs and report.md."""
    args = parse_args(argv)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    parts = {p.strip() for p in args.only.split(",") if p.strip()}
    if not args.scale_runs:
        parts.discard("scale")
    if not args.resume:  # a fresh study; --resume keeps the finished runs
        for name, fresh in (("runs.jsonl", parts & {"q2", "q3"}),
                            ("runs_scale.jsonl", "scale" in parts)):
            if fresh and (out / name).exists():
                (out / name).unlink()
    started = time.perf_counter()
    command = " ".join(["python", "-m", "apps.model_accuracy", *(argv if argv is not None else sys.argv[1:])])
    results = previous_results(out, parts, args.quick)
    results["meta"] = {"command": command, "quick": args.quick,
                       "python": platform.python_version(), "machine": platform.machine(),
                       "date": time.strftime("%Y-%m-%d %H:%M %Z")}
    for name, part in PARTS.items():
        if name in parts:
            part_started = time.perf_counter()
            results[name] = part(args, out)
            results[name]["generated"] = {"command": command, "date": results["meta"]["date"],
                                          "wall_s": time.perf_counter() - part_started}
    results["meta"]["wall_s"] = time.perf_counter() - started
    compact_runs(out / "runs.jsonl")
    write_json(out / "results.json", results)
    render.write_report(results, out / "report.md")
    print(f"wrote {out / 'report.md'} ({results['meta']['wall_s']:.1f} s)")
    return 0


def cli(argv=None) -> int:
    """:func:`main` with bad input reported as a message and exit status 2."""
    from ama_pin.core.errors import ConfigError

    try:
        return main(argv)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(cli())
