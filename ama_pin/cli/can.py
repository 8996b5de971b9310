"""``ama can scan``: list the joint motors that answer on a CAN bus (ids, status, temperatures).

The scan sends each motor of the motors file a disable frame (always safe: a disabled motor is
limp — do not scan a bus whose arm is running). Exit status 1 if a configured motor is missing.
"""

from __future__ import annotations

import sys

from ama_pin.cli._arm import load_arm_arg, motors_arg
from ama_pin.cli._commands import command_help
from ama_pin.cli._common import add_arm_arguments, add_json_flag, print_json
from ama_pin.core.errors import ConfigError
from ama_pin.hardware.emulator import MotorEmulator
from ama_pin.hardware.motors import load_motors
from ama_pin.hardware.scan import scan_motors


def register(subparsers) -> None:
    """Add ``ama can scan [--interface --channel --motors --emulate] [--json]``."""
    parser = subparsers.add_parser("can", help=command_help("can"),
                                   description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="can_command", metavar="ACTION")
    scan = sub.add_parser("scan", help="list the motors that answer, with ids, status, temperatures",
                          description=__doc__.split("\n\n")[1])
    scan.add_argument("--interface", help="python-can interface (default: the motors file's)")
    scan.add_argument("--channel", help="CAN channel (default: the motors file's)")
    scan.add_argument("--motors", metavar="FILE", help="motors file (default: motors.toml beside "
                      "the arm description, else the package's, a copy of urdf/motors.toml)")
    scan.add_argument("--timeout", type=float, default=0.05, help="wait for replies [s]")
    scan.add_argument("--emulate", action="store_true",
                      help="answer with the motor emulator on the virtual bus (a demo)")
    add_arm_arguments(scan)
    add_json_flag(scan)
    scan.set_defaults(func=run)
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])


def run(args) -> int:

    arm = load_arm_arg(args)
    config = load_motors(motors_arg(args, arm), n_joints=arm.model.nv)
    interface = args.interface or config.bus.interface
    emulator = None
    if args.emulate:
        if interface != "virtual":
            raise ConfigError("--emulate", "the emulator runs on --interface virtual only",
                              "argument")

        emulator = MotorEmulator(config, channel=args.channel or config.bus.channel)
        emulator.start()
    try:
        results, notes = scan_motors(config, interface, args.channel, args.timeout)
    finally:
        if emulator is not None:
            emulator.stop()
    missing = [r.joint for r in results if not r.answered]
    if args.json:
        print_json({"interface": interface, "channel": args.channel or config.bus.channel,
                    "motors": [r.as_dict() for r in results], "missing_joints": missing,
                    "notes": notes})
    else:
        for r in results:
            if not r.answered:
                print(f"joint {r.joint} {r.name:15s} id 0x{r.can_id:02X} → 0x{r.reply_id:02X}  "
                      "NO ANSWER")
                continue
            temps = f"{r.temperature_mos_c:.0f} °C" if r.temperature_mos_c is not None else "n/a"
            if r.temperature_rotor_c is not None:
                temps += f" / rotor {r.temperature_rotor_c:.0f} °C"
            print(f"joint {r.joint} {r.name:15s} id 0x{r.can_id:02X} → 0x{r.reply_id:02X}  "
                  f"{r.profile:8s} status {r.status:10s} q {r.position_rad:+.3f} rad  {temps}  "
                  f"{r.latency_ms:.2f} ms")
        for note in notes:
            print(f"note: {note}", file=sys.stderr)
    return 1 if missing else 0
