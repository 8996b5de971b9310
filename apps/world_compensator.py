"""Which compensator the world scenario runs on: its own, or the standard scenario's?

    python -m apps.world_compensator [--seeds 50,...,59] [--out DIR] [--quick]

Trains the ``world`` scenario's own compensator by the shipped recipe (the ``ama train-comp``
defaults: training seeds 100–109, 4 rounds from plain MPC, window 2), then runs it and the
standard scenario's shipped compensator (the one the ``world`` scenario names) on the world
scenario with MPC + RBF + DOB and MPC + RBF, on the selection seeds 50–59 (the seeds on which
weights are chosen; a measured or held-out seed is refused). Prints the world-frame RMS per seed
and the mean / worst, and writes ``compensator_selection.json`` and ``.csv`` into ``--out``
(default ``docs/results/world_tracking``). ``--quick``: 1 s runs, 2 training seeds, 1 round.
Built on the library's public API only; BLAS single-threaded, so the training is deterministic.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np

from apps._study_report import write_csv, write_json

from ama_pin.core.errors import ConfigError
from ama_pin.core.progress import progress
from ama_pin.core.threads import limit_blas_threads
from ama_pin.model.robot import load_arm
from ama_pin.experiment.assemble import run_scenario
from ama_pin.experiment.scenario import load_scenario
from ama_pin.experiment.compensators import (DEFAULT_ROUNDS, DEFAULT_TRAINING_SEEDS, DEFAULT_WINDOW,
                                   HELD_OUT_SEEDS, MEASURED_SEEDS, SELECTION_SEEDS,
                                   train_compensator)
from ama_pin.experiment.compensators import load_compensator

DEFAULT_OUT = Path(__file__).resolve().parents[1] / "docs" / "results" / "world_tracking"
CONTROLLERS = ("mpc+rbf+dob", "mpc+rbf")
METRICS = ("rms_cartesian_world_m", "rms_cartesian_m", "max_cartesian_error_world_m",
           "constraint_violations", "qp_failures", "slew_saturation_fraction")


def parse_args(argv=None) -> argparse.Namespace:
    """The command line."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default=",".join(map(str, SELECTION_SEEDS)),
                        help="comma-separated evaluation seeds (default: the selection seeds)")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output directory")
    parser.add_argument("--quick", action="store_true",
                        help="1 s runs, 2 training seeds, 1 round (a smoke test)")
    return parser.parse_args(argv)


def check_seeds(seeds) -> tuple[int, ...]:
    """The evaluation seeds; a measured or held-out one → ConfigError (nothing is chosen there)."""
    seeds = tuple(int(s) for s in seeds)
    bad = sorted(set(seeds) & (set(MEASURED_SEEDS) | set(HELD_OUT_SEEDS)))
    if bad or not seeds:
        raise ConfigError("--seeds", f"expected seeds outside the measured {MEASURED_SEEDS} and "
                          f"held-out ones, got {list(seeds)}", "argument")
    return seeds


def run_study(seeds, quick: bool = False) -> dict:
    """Train the world compensator, evaluate both candidates; the records and the summary."""
    arm = load_arm()
    world = load_scenario("world")
    if quick:
        world = dataclasses.replace(world, reference=dataclasses.replace(world.reference,
                                                                         duration_s=1.0))
    training = (DEFAULT_TRAINING_SEEDS[:2], 1) if quick else (DEFAULT_TRAINING_SEEDS,
                                                              DEFAULT_ROUNDS)
    with limit_blas_threads(1):
        with progress(total=len(training[0]) * training[1], desc="train world compensator") as bar:
            own, report = train_compensator("world", training[0], training[1], save=False,
                                            arm=arm, scenario=world, window=DEFAULT_WINDOW,
                                            on_episode=lambda ep: bar.update(1))
        candidates = {"world (own, default recipe)": own,
                      "standard (shipped)": load_compensator("standard", arm)}
        records = []
        total = len(candidates) * len(CONTROLLERS) * len(seeds)
        with progress(total=total, desc="evaluate") as bar:
            for name, comp in candidates.items():
                for controller in CONTROLLERS:
                    for seed in seeds:
                        m = run_scenario(world, controller, seed, arm=arm,
                                         compensator=comp).metrics
                        records.append({"compensator": name, "controller": controller,
                                        "seed": seed, **{k: m[k] for k in METRICS}})
                        bar.update(1)
    summary = []
    for name in candidates:
        for controller in CONTROLLERS:
            rms = [r["rms_cartesian_world_m"] for r in records
                   if r["compensator"] == name and r["controller"] == controller]
            summary.append({"compensator": name, "controller": controller,
                            "world_rms_mean_m": float(np.mean(rms)),
                            "world_rms_worst_m": float(np.max(rms))})
    return {"seeds": list(seeds), "quick": quick,
            "training": {"seeds": list(training[0]), "rounds": training[1],
                         "window": DEFAULT_WINDOW, "mass_offset": own.meta["fit"]["mass_offset"],
                         "episodes": [dict(ep) for ep in report.episodes]},
            "standard_mass_offset": candidates["standard (shipped)"].meta.get("fit", {}).get(
                "mass_offset"),
            "records": records, "summary": summary}


def main(argv=None) -> int:
    """Run the study, print the table, write its files."""
    args = parse_args(argv)
    try:
        seeds = check_seeds(args.seeds.split(","))
    except ConfigError as exc:
        print(f"world_compensator: {exc}", file=sys.stderr)
        return 2
    study = run_study(seeds, args.quick)
    for row in study["summary"]:
        per_seed = " ".join(f"{r['rms_cartesian_world_m'] * 1e3:.2f}" for r in study["records"]
                            if r["compensator"] == row["compensator"]
                            and r["controller"] == row["controller"])
        print(f"{row['compensator']:28s} {row['controller']:12s} world RMS mean "
              f"{row['world_rms_mean_m'] * 1e3:.2f} mm, worst {row['world_rms_worst_m'] * 1e3:.2f}"
              f" mm  ({per_seed})")
    out = Path(args.out)
    write_json(out / "compensator_selection.json", study)
    write_csv(out / "compensator_selection.csv", study["records"])
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
