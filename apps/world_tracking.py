"""World-frame tracking study: how good must the drone-pose sensor be?

    python -m apps.world_tracking [--quick] [--seeds 10,11,12] [--workers N] [--out DIR]

Sweeps the pose sensor of the built-in ``world`` scenario — latency 0–20 ms × position noise
0.1–2 mm (the attitude noise scaled with it, 0.05° per 0.5 mm as the default mocap) — with
MPC + RBF + DOB and reports the world-frame RMS of the wrist centre beside the base-frame
reference run (the arm that does not know the drone moves). Writes ``results.json``,
``world_rms.csv`` and ``world_rms.png`` into ``--out`` (default
``docs/results/world_tracking``). Seeds default to 10–12 (never the measured 0–2 for tuning;
the report's numbers say which seeds they are). ``--quick``: a 2 × 2 grid, one seed, 2 s runs.
Every sensor variant runs with the compensator the ``world`` scenario names (the standard
scenario's shipped weights): the sensor changes what the controller is told, not what it was
trained on.
Built on the library's public API only.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
from pathlib import Path

import numpy as np

from apps._study_report import write_csv, write_json

from ama_pin.experiment.assemble import prepare_learned_parts, run_scenario
from ama_pin.experiment.setup import scenario_arm
from ama_pin.experiment.scenario import load_scenario
from ama_pin.experiment.sweep import run_sweep

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "docs" / "results" / "world_tracking"
LATENCIES_S = (0.0, 0.005, 0.01, 0.02)
NOISES_M = (1e-4, 5e-4, 1e-3, 2e-3)
ATTITUDE_PER_POSITION_RAD_M = math.radians(0.05) / 5e-4
CONTROLLER = "mpc+rbf+dob"


def parse_args(argv=None) -> argparse.Namespace:
    """The command line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="2 × 2 grid, one seed, 2 s runs")
    parser.add_argument("--seeds", default="10,11,12", help="comma-separated seeds")
    parser.add_argument("--workers", type=int, default=0,
                        help="processes (0: serially in this one)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output directory")
    return parser.parse_args(argv)


def _shortened(scenario, duration_s: float):
    points = scenario.reference
    return dataclasses.replace(scenario, reference=dataclasses.replace(points,
                                                                       duration_s=duration_s))


def sensor_variant(scenario, latency_s: float, noise_m: float):
    """The scenario with its pose sensor's latency and noise replaced."""
    spec = dataclasses.replace(scenario.pose_sensor, latency_s=latency_s,
                               position_sigma_m=noise_m,
                               attitude_sigma_rad=noise_m * ATTITUDE_PER_POSITION_RAD_M)
    return dataclasses.replace(scenario, pose_sensor=spec)


def sweep_job(spec: dict) -> dict:
    """One run of the study: ``spec`` = scenario ("world" | "standard"), seed, quick, and for
    the world scenario the sensor's latency_s and position_sigma_m; the metrics it reports."""
    scenario = load_scenario(spec["scenario"])
    compensator = prepare_learned_parts(scenario, CONTROLLER, scenario_arm(scenario))
    if "latency_s" in spec:
        scenario = sensor_variant(scenario, spec["latency_s"], spec["position_sigma_m"])
    if spec["quick"]:
        scenario = _shortened(scenario, 2.0)
    m = run_scenario(scenario, CONTROLLER, spec["seed"], compensator=compensator).metrics
    return {key: m[key] for key in ("rms_cartesian_world_m", "rms_cartesian_m",
                                    "max_cartesian_error_world_m", "constraint_violations",
                                    "qp_failures", "slew_saturation_fraction")}


def run_study(quick: bool, seeds: tuple[int, ...], workers: int = 0) -> dict:
    """The sweep's records and the base-frame baseline."""
    latencies, noises = (LATENCIES_S[::3], NOISES_M[::3]) if quick else (LATENCIES_S, NOISES_M)
    if quick:
        seeds = seeds[:1]
    base_specs = [{"scenario": "standard", "seed": s, "quick": quick} for s in seeds]
    specs = [{"scenario": "world", "seed": s, "quick": quick, "latency_s": lt,
              "position_sigma_m": nz} for lt in latencies for nz in noises for s in seeds]
    summary = run_sweep(sweep_job, base_specs + specs, workers=workers, desc="world tracking")
    failed = [r for r in summary.records if not r.ok]
    if failed:
        raise RuntimeError(f"{len(failed)} runs failed, e.g. {failed[0].error}")
    results = [r.result for r in summary.records]
    baseline = [res | {"seed": sp["seed"]} for sp, res in zip(base_specs, results)]
    records = [{"latency_s": sp["latency_s"], "position_sigma_m": sp["position_sigma_m"],
                "seed": sp["seed"], **res} for sp, res in zip(specs, results[len(base_specs):])]
    for rec in records:
        print(f"latency {rec['latency_s'] * 1e3:4.1f} ms, noise {rec['position_sigma_m'] * 1e3:4.2f} "
              f"mm, seed {rec['seed']}: world RMS {rec['rms_cartesian_world_m'] * 1e3:.2f} mm",
              file=sys.stderr)
    return {"controller": CONTROLLER, "seeds": list(seeds), "quick": quick,
            "latencies_s": list(latencies), "position_sigmas_m": list(noises),
            "baseline_base_frame": baseline, "records": records}


def world_rms_figure(study: dict, path: Path) -> Path:
    """World-frame RMS [mm] against the latency, one line per noise level, the base-frame
    run's world RMS as a dashed line."""
    import matplotlib
    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.5, 4.0), constrained_layout=True)
    ax = fig.add_subplot()
    recs = study["records"]
    for j, noise in enumerate(study["position_sigmas_m"]):
        lat = study["latencies_s"]
        rms = [np.mean([r["rms_cartesian_world_m"] for r in recs if r["latency_s"] == lt
                        and r["position_sigma_m"] == noise]) * 1e3 for lt in lat]
        ax.plot(np.array(lat) * 1e3, rms, "o-", color=f"C{j}",
                label=f"σ = {noise * 1e3:g} mm, {math.degrees(noise * ATTITUDE_PER_POSITION_RAD_M):.2g}°")
    base = np.mean([r["rms_cartesian_world_m"] for r in study["baseline_base_frame"]]) * 1e3
    ax.axhline(base, color="black", linestyle="--", label="path fixed in the base (no pose)")
    ax.axhline(2.0, color="grey", linestyle=":", label="2 mm")
    ax.set_yscale("log")
    ax.set_xlabel("pose latency [ms]")
    ax.set_ylabel("world-frame wrist RMS [mm]")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize="small")
    ax.set_title(f"{study['controller']}, world scenario, seeds {study['seeds']}")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def main(argv=None) -> int:
    """Run the study and write its files."""
    args = parse_args(argv)
    seeds = tuple(int(s) for s in args.seeds.split(","))
    study = run_study(args.quick, seeds, args.workers)
    out = Path(args.out)
    write_json(out / "results.json", study)
    write_csv(out / "world_rms.csv", study["records"])
    world_rms_figure(study, out / "world_rms.png")
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
