"""``ama identify LOG… --out ARM.toml`` or ``ama identify --excite --out ARM.toml``: least squares
on logged runs → an arm description.

Pinocchio's joint-torque regressor plus friction columns, base parameters by QR, a physically
consistent fit of every body with the description as a prior (or ``--fit scale+payload``;
docs/identify.md); validation on the last log (or the last quarter of a single log) against the
description's full model and the paper's nominal model. ``--excite`` first runs the
excitation of ``ama excite`` (the same closed loop, on the simulator or over CAN with every rule
of the hardware layer) and fits its log. The description written is the user's file: an
existing one is replaced only with ``--force``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from ama_pin.cli._arm import load_arm_arg
from ama_pin.cli._commands import command_help
from ama_pin.cli._common import add_arm_arguments, add_json_flag, finite_float, print_json
from ama_pin.cli.excite import add_excitation_arguments, excite
from ama_pin.core.errors import ConfigError
from ama_pin.learned.identify import FITS, IdentifySettings, identify_logs


def register(subparsers) -> None:
    """Add ``ama identify``."""
    p = subparsers.add_parser(
        "identify", help=command_help("identify"),
        description="Identify the arm's inertial parameters and friction from run logs (ama "
        "excite), or from an excitation run now (--excite), and write the identified arm "
        "description.")
    p.add_argument("logs", nargs="*", metavar="LOG", help="logs (.npz of ama excite / ama run); "
                   "with several, the last is held out for validation (none with --excite)")
    p.add_argument("--out", required=True, metavar="ARM.toml", help="identified description "
                   "(a new file; --force replaces an existing one)")
    p.add_argument("--force", action="store_true", help="replace an existing --out file")
    p.add_argument("--excite", action="store_true", help="run the excitation first (the "
                   "options of ama excite below; its log goes to --excite-out) and fit its log")
    p.add_argument("--fit", choices=FITS, default=IdentifySettings.fit,
                   help="consistent: every body's mass, centre of mass and inertia, the "
                   "description as a prior (default); scale+payload: one mass scale and a "
                   "wrist payload")
    p.add_argument("--prior-std", type=finite_float("--prior-std"),
                   default=IdentifySettings.prior_relative_std, metavar="RHO",
                   help="the description's weight as a prior: each body trusted to this "
                   f"relative standard deviation (default {IdentifySettings.prior_relative_std})")
    p.add_argument("--cutoff", type=finite_float("--cutoff"), default=IdentifySettings.cutoff_hz,
                   metavar="HZ", help="zero-phase low-pass cut-off on q and τ (default 4 Hz)")
    p.add_argument("--coulomb-smoothing", type=finite_float("--coulomb-smoothing"),
                   default=IdentifySettings.coulomb_smoothing_rad_s, metavar="RAD_S",
                   help="ε of the Coulomb term tanh(q̇/ε) (default 0.01 rad/s)")
    p.add_argument("--holdout", type=finite_float("--holdout"),
                   default=IdentifySettings.holdout_fraction, metavar="FRACTION",
                   help="with one log: the last part held out (default 0.25)")
    p.add_argument("--disturbance-tones", type=int, default=IdentifySettings.disturbance_tones,
                   metavar="N", help="at most N narrowband disturbance torques (the wind: "
                   "sinusoids found in the residual) fitted alongside the parameters (default "
                   f"{IdentifySettings.disturbance_tones}; 0: none, the residual treated as noise)")
    p.add_argument("--static-base", action="store_true",
                   help="ignore the logged base motion (assume the drone base static)")
    add_excitation_arguments(p.add_argument_group("with --excite (as ama excite)"),
                             "--excite-out")
    add_arm_arguments(p, learned=True)  # the arm the logs ran on
    add_json_flag(p)
    p.set_defaults(func=run)


def _fmt(values, digits=3) -> str:
    return ", ".join(f"{v:.{digits}g}" for v in values)


def run(args) -> int:
    """(Excite,) identify, write the description, print the parameters and the validation."""
    if args.disturbance_tones < 0:
        raise ConfigError("--disturbance-tones", f"expected N ≥ 0, got {args.disturbance_tones}",
                          "argument")
    settings = IdentifySettings(cutoff_hz=args.cutoff,
                                coulomb_smoothing_rad_s=args.coulomb_smoothing,
                                holdout_fraction=args.holdout, base_motion=not args.static_base,
                                disturbance_tones=args.disturbance_tones, fit=args.fit,
                                prior_relative_std=args.prior_std)
    if args.excite == bool(args.logs):
        raise ConfigError("LOG", "expected logs, or --excite without logs", "argument")
    if Path(args.out).exists() and not args.force:  # before an excitation of minutes
        raise ConfigError("--out", f"{args.out} exists: expected a new file (or --force)",
                          "argument")
    logs, scenario = list(args.logs), None
    if args.excite:
        _, log_path, scenario = excite(args)
        if not args.json:
            print(f"excitation log: {log_path}", file=sys.stderr, flush=True)
        logs = [log_path]
    arm = load_arm_arg(args, scenario)  # with --excite, the scenario's arm it ran on
    report = identify_logs(logs, args.out, arm, settings, overwrite=args.force)
    if args.json:
        print_json(report)
        return 0
    _print(report)
    return 0


def _print(report: dict) -> None:
    st, val = report["structured"], report["validation_torque_rms_nm"]
    print(f"identified ({report['fit']}) from {report['n_training_samples']} samples "
          f"({report['regressor']}); {report['split']}")
    if report["consistent"] is not None:
        c = report["consistent"]
        print(f"  every body fitted, the description a prior of relative std "
              f"{c['prior_relative_std']:g}")
        for b in report["bodies"]:
            print(f"  link {b['link']}: {b['mass_kg']:.4f} kg, COM {_fmt(b['com_m'])} m")
        viscous, coulomb = c["viscous_nm_s_rad"]["value"], c["coulomb_nm"]["value"]
    else:
        print(f"  mass scale {st['mass_scale']['value']:.4f} ± {st['mass_scale']['std']:.4f}, "
              f"payload {st['payload_kg']['value']:.4f} ± {st['payload_kg']['std']:.4f} kg")
        viscous, coulomb = st["viscous_nm_s_rad"]["value"], st["coulomb_nm"]["value"]
    print(f"  viscous {_fmt(viscous)} N·m·s/rad, Coulomb {_fmt(coulomb)} N·m")
    print(f"  disturbance tones fitted: {_fmt(report['disturbance_tones_hz']) or 'none'} Hz")
    unseen = report["unexcited"]
    print(f"  not seen by this excitation: {len(unseen) or 'none'}"
          + "".join(f"\n    {u['expression']}" for u in unseen))
    for key in ("identified", "scale_payload", "base_parameters", "description", "nominal"):
        print(f"  held-out torque RMS, {key:<16} {_fmt(val[key])} N·m")
    print(f"  description: {report['description_out']}")
