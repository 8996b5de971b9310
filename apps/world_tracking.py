"""World-frame tracking study: how good must the drone-pose sensor be?

    python -m apps.world_tracking [--quick] [--seeds 10,11,12] [--out DIR]

Sweeps the pose sensor of the built-in ``world`` scenario — latency 0–20 ms × position noise
0.1–2 mm (the attitude noise scaled with it, 0.05° per 0.5 mm as the default mocap) — with
MPC + RBF + DOB and reports the world-frame RMS of the wrist centre beside the base-frame
reference run (the arm that does not know the drone moves). Writes ``results.json``,
``world_rms.csv`` and ``world_rms.png`` into ``--out`` (default
``docs/results/world_tracking``). Seeds default to 10–12 (never the measured 0–2 for tuning;
the report's numbers say which seeds they are). ``--quick``: a 2 × 2 grid, one seed, 2 s runs.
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

from ama_pin.runs.runner import run_scenario
from ama_pin.runs.scenario import load_scenario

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


def _run(scenario, seed: int) -> dict:
    m = run_scenario(scenario, CONTROLLER, seed).metrics
    return {key: m[key] for key in ("rms_cartesian_world_m", "rms_cartesian_m",
                                    "max_cartesian_error_world_m", "constraint_violations",
                                    "qp_failures", "slew_saturation_fraction")}


def run_study(quick: bool, seeds: tuple[int, ...]) -> dict:
    """The sweep's records and the base-frame baseline."""
    world = load_scenario("world")
    base = load_scenario("standard")
    latencies, noises = (LATENCIES_S[::3], NOISES_M[::3]) if quick else (LATENCIES_S, NOISES_M)
    if quick:
        world, base, seeds = _shortened(world, 2.0), _shortened(base, 2.0), seeds[:1]
    baseline = [_run(base, s) | {"seed": s} for s in seeds]
    records = []
    for latency in latencies:
        for noise in noises:
            for seed in seeds:
                rec = _run(sensor_variant(world, latency, noise), seed)
                records.append({"latency_s": latency, "position_sigma_m": noise, "seed": seed,
                                **rec})
                print(f"latency {latency * 1e3:4.1f} ms, noise {noise * 1e3:4.2f} mm, seed {seed}: "
                      f"world RMS {rec['rms_cartesian_world_m'] * 1e3:.2f} mm", file=sys.stderr)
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
    study = run_study(args.quick, seeds)
    out = Path(args.out)
    write_json(out / "results.json", study)
    write_csv(out / "world_rms.csv", study["records"])
    world_rms_figure(study, out / "world_rms.png")
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
