"""``ama excite``: an identification excitation through the same closed loop as ``ama run``.

Designs the Fourier excitation at the start pose (default: the start of the scenario's path),
tracks it with the scenario's controller on the simulated plant (default) or on CAN motors
(``--backend can``, every safety rule of the hardware layer), and writes the run's log
``DIR/excitation.npz`` for ``ama identify``. Exit status: 0 done, 2 bad input, 1 the run failed
or was stopped (the reason is printed).
"""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from ama_pin.cli._arm import load_arm_arg, may_train
from ama_pin.cli._backend import backend_arg, plant_arg
from ama_pin.cli._commands import command_help
from ama_pin.cli._live import add_live_arguments, check_live_arguments, live_viewer
from ama_pin.cli._common import (
    add_arm_arguments,
    add_scenario_argument,
    add_backend_arguments,
    add_json_flag,
    add_model_argument,
    add_scenario_argument,
    finite_float,
    print_json,
)
from ama_pin.control.factory import CONTROLLERS
from ama_pin.core.errors import ConfigError
from ama_pin.core.interrupts import sigterm_as_interrupt
from ama_pin.core.progress import progress
from ama_pin.planning.excitation import ExcitationSettings
from ama_pin.experiment.excite import (EXCITATION_CONTROLLER, excitation_setup,
                                       prepare_excitation, run_excitation, write_excitation_log)
from ama_pin.experiment.identified import resolve_model
from ama_pin.experiment.scenario import load_scenario


def register(subparsers) -> None:
    """Add ``ama excite``."""
    p = subparsers.add_parser(
        "excite", help=command_help("excite"),
        description="Run an identification excitation (a finite Fourier series optimised for "
        "the regressor's condition number, at rest at both ends) in closed loop and write its "
        "log for `ama identify`.")
    add_excitation_arguments(p, "--out")
    add_arm_arguments(p, learned=True)
    add_json_flag(p)
    p.set_defaults(func=run)


def add_excitation_arguments(p, out_flag: str) -> None:
    """The excitation's arguments (``ama excite``, ``ama identify --excite``): duration, period,
    sweep, the log's folder (``out_flag``), scenario, controller and model, seeds, start pose,
    backend, live viewer."""
    p.add_argument("--duration", type=finite_float("--duration"), default=20.0, metavar="S",
                   help="seconds: a whole number of excitation periods plus the friction sweep "
                   "(default 20)")
    p.add_argument("--period", type=finite_float("--period"), default=10.0, metavar="S",
                   help="period of the Fourier series [s] (default 10)")
    p.add_argument("--sweep", type=finite_float("--sweep"), default=ExcitationSettings.sweep_s,
                   metavar="S", help="the friction sweep at the end (constant-velocity passes "
                   "of every joint in both directions) [s] (default 10; 0: none)")
    p.add_argument(out_flag, dest="excite_out", default="out/excite", metavar="DIR",
                   help="the excitation log's folder (default: out/excite/)")
    add_scenario_argument(p, "the plant, disturbances, noise and controller model")
    p.add_argument("--controller", default=EXCITATION_CONTROLLER, choices=CONTROLLERS)
    add_model_argument(p)
    p.add_argument("--seed", type=int, default=0, help="wind/sway phases and encoder noise")
    p.add_argument("--excitation-seed", type=int, default=0,
                   help="random start of the coefficient optimisation")
    p.add_argument("--start", type=finite_float("--start"), nargs=3, metavar=("Q1", "Q2", "Q3"),
                   help="start (and end) pose [rad] (default: the scenario path's start; on "
                   "hardware the arm must be there)")
    add_backend_arguments(p)
    add_live_arguments(p)


def run(args) -> int:
    """Design, run and log the excitation."""
    run_, log_path, scenario = excite(args)
    _report(args, run_, log_path, scenario)
    return 0


def excite(args):
    """Design, run and log the excitation of the arguments (:func:`add_excitation_arguments`);
    returns (the run, the log's path, the scenario). Every backend rule is the closed loop's."""
    scenario = load_scenario(args.scenario)
    if args.seed < 0 or args.excitation_seed < 0:
        raise ConfigError("--seed", "expected seeds ≥ 0", "argument")
    if args.sweep < 0:
        raise ConfigError("--sweep", f"expected a sweep ≥ 0 s, got {args.sweep}", "argument")
    if args.duration <= 0 or args.period <= 0:
        raise ConfigError("--duration", "expected a positive duration and period", "argument")
    check_live_arguments(args)
    arm = load_arm_arg(args, scenario)
    scenario = resolve_model(scenario, args.model, arm, train=may_train(args), quiet=args.json,
                             on_hardware=args.backend != "sim")
    settings = replace(ExcitationSettings(), period_s=args.period, seed=args.excitation_seed,
                       sweep_s=args.sweep,
                       coulomb_smoothing_rad_s=scenario.plant.friction.coulomb_smoothing_rad_s)
    backend = backend_arg(args, scenario)
    steps = int(round(args.duration / scenario.control_period_s)) + 1
    if not args.json:
        print("designing the excitation …", file=sys.stderr, flush=True)
    with sigterm_as_interrupt():
        prepared = prepare_excitation(
            scenario, args.duration, settings, arm=arm,
            q_start_rad=None if args.start is None else np.array(args.start))
        setup = excitation_setup(scenario, prepared[1], args.seed, args.controller, arm=arm,
                                 backend=backend, plant=plant_arg(args),
                                 realtime=args.realtime, train=may_train(args))
        title = f"excitation · {scenario.name} · {args.controller} · {args.backend}"
        with live_viewer(args, setup, title, draw_path=False) as live:
            with progress(total=steps, desc="excite", quiet=args.json) as bar:
                if live is not None:
                    live.wait_ready()  # the pages are up before the loop starts
                run_ = run_excitation(scenario, args.duration, args.seed, args.controller,
                                      settings, arm=arm, on_step=lambda k: bar.update(1),
                                      prepared=prepared, setup=setup,
                                      observer=None if live is None else live.observer)
            if live is not None:
                live.finish(run_.result.log)
            log_path = write_excitation_log(run_, Path(args.excite_out))
            if live is not None:
                live.hold(args.viz_close_after)
    return run_, log_path, scenario


def _report(args, run_, log_path, scenario) -> None:
    """Print the excitation's summary (text or ``--json``)."""
    m = run_.result.metrics
    ref = run_.result.reference
    summary = {"log": str(log_path), "duration_s": args.duration, "period_s": args.period,
               "condition": run_.excitation.condition, "controller": args.controller,
               "fourier_s": run_.excitation.fourier_s, "sweep_s": args.sweep,
               "sweep_amplitude_rad": (run_.excitation.sweep.amplitude_rad.tolist()
                                       if run_.excitation.sweep else []),
               "sweep_speeds_rad_s": (np.abs(run_.excitation.sweep.speeds_rad_s).max(axis=0)
                                      .tolist() if run_.excitation.sweep else []),
               "scenario": scenario.name, "seed": args.seed, "backend": m["backend"],
               "max_abs_joint_vel_rad_s": np.abs(ref.dq_rad_s).max(axis=0).tolist(),
               "max_abs_joint_amplitude_rad": np.abs(ref.q_rad - ref.q_rad[0]).max(axis=0).tolist(),
               "rms_joint_rad": m["rms_joint_rad"], "max_abs_torque_nm": m["max_abs_torque_nm"],
               "constraint_violations": m["constraint_violations"], "qp_failures": m["qp_failures"]}
    if args.json:
        print_json(summary)
    else:
        print(f"excitation {args.duration:g} s (period {args.period:g} s, condition number "
              f"{summary['condition']:.0f}) · {args.controller} · {m['backend']}: joint RMS "
              f"{', '.join(f'{v:.2g}' for v in m['rms_joint_rad'])} rad, max |u| "
              f"{', '.join(f'{v:.2f}' for v in m['max_abs_torque_nm'])} N·m, violations "
              f"{m['constraint_violations']}\n  log: {log_path}")
    sys.stdout.flush()
