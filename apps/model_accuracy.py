"""Model-accuracy studies: the paper's nominal model (Eq. 8) against the full Pinocchio dynamics.

    python apps/model_accuracy.py [--quick] [--workers N] [--scheduler ADDR] [--resume] [--out DIR]

Writes ``report.md``, PNG figures, ``results.json`` and one CSV per table into ``--out``
(default ``docs/results/model_accuracy``). Q1 (model error over the joint space) needs only the
model layer; Q2–Q3 run closed-loop sweeps through :func:`ama_pin.sweep.run_sweep` (the records
go to ``runs.jsonl`` as they finish; ``--resume`` reuses them); Q4 compares IK methods.
Built on the library's public API only (see docs/studies.md).
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the _study_* helpers beside this file

import _study_model_error as q1  # noqa: E402
import _study_render as render  # noqa: E402
from _study_report import write_csv, write_json  # noqa: E402

from ama_pin.model.dynamics import FullDynamics, NominalDynamics  # noqa: E402
from ama_pin.model.robot import load_arm  # noqa: E402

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
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output directory")
    parser.add_argument("--only", default="q1,q2,q3,q4,timing",
                        help="comma-separated parts to run (default: all)")
    parser.add_argument("--timing-runs", type=int, default=None,
                        help="runs of the 1-vs-2-worker speed-up measurement")
    return parser.parse_args(argv)


def plant_model_settings():
    """Payload [kg] and link-mass scale of the standard scenario's plant."""
    from ama_pin.sim.scenario import load_scenario

    plant = load_scenario("standard").plant
    return float(plant.payload_kg), float(plant.link_mass_scale)


def standard_trajectory():
    """(t, q, q̇, q̈) of the standard scenario's joint reference."""
    import _study_closed_loop as cl

    ref = cl.standard_reference()
    return ref.t_s, ref.q_rad, ref.dq_rad_s, ref.ddq_rad_s2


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
    return result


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


PARTS = {"q1": part_q1}


def main(argv=None) -> int:
    """Run the selected parts, then write results.json, the CSVs and report.md."""
    args = parse_args(argv)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    parts = {p.strip() for p in args.only.split(",") if p.strip()}
    started = time.perf_counter()
    results = {"meta": {"command": " ".join(["python", "apps/model_accuracy.py", *(argv or sys.argv[1:])]),
                        "quick": args.quick, "python": platform.python_version(),
                        "machine": platform.machine(), "date": time.strftime("%Y-%m-%d %H:%M %Z")}}
    for name, part in PARTS.items():
        if name in parts:
            results[name] = part(args, out)
    results["meta"]["wall_s"] = time.perf_counter() - started
    write_json(out / "results.json", results)
    render.write_report(results, out / "report.md")
    print(f"wrote {out / 'report.md'} ({results['meta']['wall_s']:.1f} s)")
    return 0


if __name__ == "__main__":
    np.set_printoptions(precision=4, suppress=True)
    raise SystemExit(main())
