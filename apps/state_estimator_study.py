"""The joint-state estimator on and off: every controller on a scenario, the same weights.

    python -m apps.state_estimator_study --scenario hardware --seeds 50-59
    python -m apps.state_estimator_study --scenario hardware --seeds 0,1,2 --json

For each controller and seed, two runs that differ only in ``state_estimator.kind`` ("none",
"kalman"), both with the scenario's compensator (the one its own settings find: shipped, cached
or trained now): the Cartesian RMS, and on the "kalman" run the RMS of the estimated and of the
measured q and q̇ against the plant's true state. ``--truth`` adds a third run whose controller
is fed the plant's true q and q̇ (a study wrapper, not in the library: the ceiling of any state
estimator). Prints one row per (controller, estimator), mean over the seeds; ``--json`` prints
every number. Exit 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace

import numpy as np

from ama_pin.control.factory import CONTROLLERS, make_controller
from ama_pin.control.settings import STATE_ESTIMATORS
from ama_pin.core.errors import AmaError, ConfigError
from ama_pin.core.progress import progress
from ama_pin.model.robot import load_arm
from ama_pin.experiment.assemble import prepare_learned_parts, run_scenario
from ama_pin.experiment.setup import controller_dynamics, resolve_settings
from ama_pin.experiment.scenario import load_scenario


def parse_seeds(text: str) -> list[int]:
    """"0,1,2" or "50-59" (or a mix) → seeds."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            lo, _, hi = part.partition("-")
            seeds += list(range(int(lo), int(hi) + 1)) if hi else [int(lo)]
    except ValueError as exc:
        raise ConfigError("--seeds", f"expected e.g. 0,1,2 or 50-59, got {text!r}",
                          "argument") from exc
    return seeds


def _rms(a, b) -> float:
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


class TrueState:
    """A controller fed the plant's true state (``Measurement.truth``) in place of the sensor's."""

    def __init__(self, controller):
        self.controller, self.name = controller, controller.name

    def reset(self, reference, meas, tau_prev_nm):
        self.controller.reset(reference, self._true(meas), tau_prev_nm)

    def step(self, k, meas):
        return self.controller.step(k, self._true(meas))

    @staticmethod
    def _true(meas):
        return replace(meas, q_rad=meas.truth["q_rad"], dq_rad_s=meas.truth["dq_rad_s"])


def study(scenario_name: str, controllers, seeds, quiet: bool = False,
          truth: bool = False) -> dict:
    """{controller: {kind: {"rms_cartesian_m": [...], (kalman) "q_est_rms", …}}}, kinds
    "none", "kalman" (and "truth")."""
    scenario = load_scenario(scenario_name)
    arm = load_arm(scenario.arm_description or None)
    base = resolve_settings(scenario, arm)
    out: dict = {}
    kinds = STATE_ESTIMATORS + (("truth",) if truth else ())
    dynamics = controller_dynamics(scenario, arm)
    with progress(total=len(controllers) * len(kinds) * len(seeds),
                  desc="estimator study", quiet=quiet) as bar:
        for ctl in controllers:
            comp = prepare_learned_parts(scenario, ctl, arm, quiet=True)
            out[ctl] = {}
            for kind in kinds:
                settings = replace(base, state_estimator=replace(
                    base.state_estimator, kind="none" if kind == "truth" else kind))
                rows: dict = {"rms_cartesian_m": []}
                for seed in seeds:
                    ready = (TrueState(make_controller(ctl, dynamics, arm, settings, comp))
                             if kind == "truth" else None)
                    log_result = run_scenario(scenario, ctl, seed, settings=settings,
                                              compensator=comp, quiet=True,
                                              controller_object=ready)
                    log = log_result.log
                    rows["rms_cartesian_m"].append(log_result.metrics["rms_cartesian_m"])
                    if "dq_est_rad_s" in log.info:
                        for key, est, meas, true in (
                                ("q", log.info["q_est_rad"], log.q_meas_rad, log.q_true_rad),
                                ("dq", log.info["dq_est_rad_s"], log.dq_meas_rad_s,
                                 log.dq_true_rad_s)):
                            rows.setdefault(f"{key}_est_rms", []).append(_rms(est, true))
                            rows.setdefault(f"{key}_meas_rms", []).append(_rms(meas, true))
                    bar.update(1)
                out[ctl][kind] = rows
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="hardware")
    parser.add_argument("--seeds", default="50-59")
    parser.add_argument("--controllers", default=",".join(CONTROLLERS))
    parser.add_argument("--truth", action="store_true",
                        help="also feed the controllers the plant's true state (the ceiling)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    try:
        controllers = [c for c in args.controllers.split(",") if c]
        unknown = [c for c in controllers if c not in CONTROLLERS]
        if unknown:
            raise ConfigError("--controllers", f"unknown {unknown}; expected some of "
                              f"{', '.join(CONTROLLERS)}", "argument")
        result = study(args.scenario, controllers, parse_seeds(args.seeds), quiet=args.json,
                       truth=args.truth)
    except AmaError as exc:
        print(f"state_estimator_study: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    for ctl, kinds in result.items():
        for kind, rows in kinds.items():
            mm = np.array(rows["rms_cartesian_m"]) * 1e3
            line = (f"{ctl:12s} {kind:7s} {' / '.join(f'{v:.3f}' for v in mm)} mm  "
                    f"mean {mm.mean():.3f}")
            if "dq_est_rms" in rows:
                line += (f"  q̇ est/meas {np.mean(rows['dq_est_rms']):.5f}/"
                         f"{np.mean(rows['dq_meas_rms']):.5f} rad/s  q est/meas "
                         f"{np.mean(rows['q_est_rms']):.2e}/{np.mean(rows['q_meas_rms']):.2e} rad")
            print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
