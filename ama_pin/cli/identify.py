"""``ama identify LOG… --out ARM.toml``: least squares on logged runs → an arm description.

Pinocchio's joint-torque regressor plus friction columns, base parameters by QR, a physically
consistent fit (docs/identify.md); validation on the last log (or the last quarter of a single
log) against the description's full model and the paper's nominal model.
"""

from __future__ import annotations

from ama_pin.cli._arm import load_arm_arg
from ama_pin.cli._commands import command_help
from ama_pin.cli._common import add_arm_arguments, add_json_flag, finite_float, print_json
from ama_pin.core.errors import ConfigError
from ama_pin.learned.identify import IdentifySettings, identify_logs


def register(subparsers) -> None:
    """Add ``ama identify``."""
    p = subparsers.add_parser(
        "identify", help=command_help("identify"),
        description="Identify the arm's inertial parameters, payload and friction from run "
        "logs (ama excite) and write the identified arm description.")
    p.add_argument("logs", nargs="+", metavar="LOG", help="logs (.npz of ama excite / ama run); "
                   "with several, the last is held out for validation")
    p.add_argument("--out", required=True, metavar="ARM.toml", help="identified description")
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
    add_arm_arguments(p)  # the arm the logs ran on
    add_json_flag(p)
    p.set_defaults(func=run)


def _fmt(values, digits=3) -> str:
    return ", ".join(f"{v:.{digits}g}" for v in values)


def run(args) -> int:
    """Identify, write the description, print the parameters and the validation."""
    settings = IdentifySettings(cutoff_hz=args.cutoff,
                                coulomb_smoothing_rad_s=args.coulomb_smoothing,
                                holdout_fraction=args.holdout, base_motion=not args.static_base,
                                disturbance_tones=args.disturbance_tones)
    if args.disturbance_tones < 0:
        raise ConfigError("--disturbance-tones", f"expected N ≥ 0, got {args.disturbance_tones}",
                          "argument")
    report = identify_logs(args.logs, args.out, load_arm_arg(args), settings)
    if args.json:
        print_json(report)
        return 0
    st, val = report["structured"], report["validation_torque_rms_nm"]
    print(f"identified from {report['n_training_samples']} samples ({report['regressor']}); "
          f"{report['split']}")
    print(f"  mass scale {st['mass_scale']['value']:.4f} ± {st['mass_scale']['std']:.4f}, "
          f"payload {st['payload_kg']['value']:.4f} ± {st['payload_kg']['std']:.4f} kg")
    print(f"  viscous {_fmt(st['viscous_nm_s_rad']['value'])} N·m·s/rad, "
          f"Coulomb {_fmt(st['coulomb_nm']['value'])} N·m")
    print(f"  disturbance tones fitted: {_fmt(report['disturbance_tones_hz']) or 'none'} Hz")
    for key in ("identified", "base_parameters", "description", "nominal"):
        print(f"  held-out torque RMS, {key:<16} {_fmt(val[key])} N·m")
    print(f"  description: {report['description_out']}")
    return 0
