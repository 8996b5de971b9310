"""``ama can``: CAN bus tools for the joint motors.

Each subcommand's description (its ``--help``) is in :data:`DESCRIPTIONS`. Every tool refuses
while a run holds the bus (the system-wide lock, :mod:`ama_pin.hardware.buslock`).
"""

from __future__ import annotations

import sys
from dataclasses import replace

from ama_pin.cli._arm import load_arm_arg, motors_arg
from ama_pin.cli._commands import command_help
from ama_pin.cli._common import add_arm_arguments, add_json_flag, print_json
from ama_pin.core.errors import ConfigError, RunFailed
from ama_pin.hardware import damiao_registers as dr
from ama_pin.hardware import mit_codec as mc
from ama_pin.hardware.buslock import BusLock
from ama_pin.hardware.emulator import MotorEmulator
from ama_pin.hardware.motors import DAMIAO_MAX_ESC_ID, MotorsConfig, load_motors
from ama_pin.hardware.registers import (CONFIG_REGISTERS, RegisterClient, RegisterMismatch,
                                        RegisterTimeout, register_problems)
from ama_pin.hardware.scan import scan_motors
from ama_pin.hardware.transport import CanBuses

_ALL_REGISTERS = (dr.Register.ESC_ID, dr.Register.MST_ID) + CONFIG_REGISTERS

_LOCKED = ("Refused while a run holds the bus (any user's run: the lock is system-wide).")

DESCRIPTIONS: dict[str, str] = {
    "can": "CAN bus tools for the joint motors: find them, read and set their registers, "
           "clear their faults. " + _LOCKED,
    "scan": "List the motors that answer: ids, status, position, temperatures and reply "
            "latency. Each motor is sent a disable frame: a disabled motor is limp, so never "
            "scan a bus whose arm is running or resting on its motors — support the arm first. "
            "Exit status 1 if a motor of the motors file does not answer. " + _LOCKED,
    "read-registers": "Damiao motors: read ESC_ID, MST_ID, TIMEOUT, CTRL_MODE, PMAX/VMAX/TMAX "
                      "and V_BW of every motor and compare them with the motors file; exit "
                      "status 1 names each register that differs and the fix. Read-only. "
                      + _LOCKED,
    "set-id": "Damiao motors: write one motor's ESC id (its command id, 1…15) and master id "
              "(its reply id). With --store the motor is disabled, the ids stored to flash and "
              "read back under the new ids; without it they are lost at power-off. Update "
              "can_id/reply_id in the motors file afterwards. Needs --yes. " + _LOCKED,
    "set-timeout": "Damiao motors: write the watchdog (TIMEOUT, register 9, 50 µs units) of one "
                   "motor or of all: a motor that hears no frame for that long disables itself. "
                   "0 switches it off (the factory value). With --store the motor is disabled "
                   "and the value stored to flash, then read back. Needs --yes. " + _LOCKED,
    "clear": "Clear a latched fault (FF×7 FB) of one motor or of all; the motor is then "
             "disabled (disarmed): run `ama can scan` to see its status. Needs --yes. "
             + _LOCKED,
}
"""The description of ``ama can`` and of each subcommand (their ``--help``)."""


def _add_confirm_argument(p) -> None:
    """``--yes``: the confirmation every command that changes a motor requires."""
    p.add_argument("--yes", action="store_true", help="confirm: this changes the motor")


def _add_bus_arguments(p, emulate_help: str) -> None:
    p.add_argument("--interface", help="python-can interface (default: the motors file's)")
    p.add_argument("--channel", help="CAN channel (default: the motors file's)")
    p.add_argument("--motors", metavar="FILE", help="motors file (default: motors.toml beside "
                   "the arm description, else the package's, a copy of urdf/motors.toml)")
    p.add_argument("--emulate", action="store_true", help=emulate_help)
    add_json_flag(p)
    add_arm_arguments(p)


def register(subparsers) -> None:
    """Add ``ama can scan | read-registers | set-id | set-timeout | clear``."""
    parser = subparsers.add_parser("can", help=command_help("can"),
                                   description=DESCRIPTIONS["can"])
    sub = parser.add_subparsers(dest="can_command", metavar="ACTION")
    scan = sub.add_parser("scan", help="list the motors that answer, with ids, status, temperatures",
                          description=DESCRIPTIONS["scan"])
    _add_bus_arguments(scan, "answer with the motor emulator on the virtual bus (a demo)")
    scan.add_argument("--timeout", type=float, default=0.05, help="wait for replies [s]")
    scan.set_defaults(func=run)
    regs = sub.add_parser("read-registers", help="read the Damiao registers of every motor",
                          description=DESCRIPTIONS["read-registers"])
    _add_bus_arguments(regs, "read the emulator's registers (a demo)")
    regs.set_defaults(func=run_read_registers)
    set_id = sub.add_parser("set-id", help="write a motor's ESC id (command id) and master id",
                            description=DESCRIPTIONS["set-id"])
    _add_bus_arguments(set_id, "re-id an emulated motor (a demo)")
    set_id.add_argument("--joint", type=int, required=True, help="the motor of this joint (1–3)")
    set_id.add_argument("--esc-id", type=lambda t: int(t, 0), required=True,
                        help="new ESC (command) id, 1…15")
    set_id.add_argument("--master-id", type=lambda t: int(t, 0), required=True,
                        help="new master (reply) id")
    set_id.add_argument("--store", action="store_true", help="store to flash (survives power)")
    _add_confirm_argument(set_id)
    set_id.set_defaults(func=run_set_id)
    set_to = sub.add_parser("set-timeout", help="write a motor's watchdog (TIMEOUT, register 9)",
                            description=DESCRIPTIONS["set-timeout"])
    _add_bus_arguments(set_to, "on an emulated motor (a demo)")
    set_to.add_argument("--joint", type=int, help="one joint (default: every Damiao motor)")
    set_to.add_argument("--timeout-s", type=float, required=True,
                        help="watchdog [s] (50 µs units; 0 switches it off)")
    set_to.add_argument("--store", action="store_true", help="store to flash (survives power)")
    _add_confirm_argument(set_to)
    set_to.set_defaults(func=run_set_timeout)
    clear = sub.add_parser("clear", help="clear a latched fault (the motor is then disarmed)",
                           description=DESCRIPTIONS["clear"])
    _add_bus_arguments(clear, "on emulated motors (a demo)")
    clear.add_argument("--joint", type=int, help="one joint (default: every motor)")
    _add_confirm_argument(clear)
    clear.set_defaults(func=run_clear)
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])


class _Session:
    """The bus(es) of a motors file, locked against a running run, optionally emulated."""

    def __init__(self, args):
        arm = load_arm_arg(args)
        self.config: MotorsConfig = load_motors(motors_arg(args, arm), n_joints=arm.model.nv)
        self.interface = args.interface or self.config.bus.interface
        self.channel = args.channel or self.config.bus.channel
        if args.channel:
            self.config = replace(self.config, bus=replace(self.config.bus, channel=args.channel))
        if args.emulate and self.interface != "virtual":
            raise ConfigError("--emulate", "the emulator runs on --interface virtual only",
                              "argument")
        self.emulate = args.emulate
        self.lock = BusLock(self.interface, self.config.channels)

    def __enter__(self) -> "_Session":
        self.lock.acquire()  # BusBusy (exit 1) while a run holds the bus
        self.emulator = MotorEmulator(self.config, channel=self.channel) if self.emulate else None
        if self.emulator is not None:
            self.emulator.start()
        self.buses = CanBuses(self.interface, self.config.channels, self.config.bus.bitrate, 0.01)
        try:
            self.buses.open()
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc) -> None:
        if getattr(self, "buses", None) is not None:
            self.buses.shutdown()
        if getattr(self, "emulator", None) is not None:
            self.emulator.stop()
        self.lock.release()


def _motors(config: MotorsConfig, joint: int | None, damiao_only: bool):
    motors = [m for m in config.motors if joint is None or m.joint == joint]
    if joint is not None and not motors:
        raise ConfigError("--joint", f"no motor for joint {joint} in {config.source}", "argument")
    if damiao_only:
        katz = [m for m in motors if m.protocol != "damiao"]
        if joint is not None and katz:
            raise ConfigError("--joint", f"joint {joint} is a {katz[0].profile} (Katz firmware): "
                              "no register access in MIT mode — use the vendor's tool",
                              "argument")
        motors = [m for m in motors if m.protocol == "damiao"]
    return motors


def _confirm(args, what: str) -> None:
    if not args.yes:
        raise ConfigError("--yes", f"this would {what}; pass --yes to do it", "argument")


def run_read_registers(args) -> int:
    out = []
    with _Session(args) as s:
        client = RegisterClient(s.config, s.buses)
        for m in _motors(s.config, None, damiao_only=True):
            try:
                values = client.read_all(m, _ALL_REGISTERS)
            except RegisterTimeout as exc:
                raise RunFailed(str(exc)) from None
            out.append({"joint": m.joint, "name": m.name, "registers": values,
                        "timeout_s": int(values["TIMEOUT"]) * dr.TIMEOUT_UNIT_S,
                        "problems": register_problems(m, values, s.config.source)})
    if args.json:
        print_json({"motors": out})
    else:
        for r in out:
            regs = r["registers"]
            print(f"joint {r['joint']} {r['name']:15s} ESC_ID 0x{int(regs['ESC_ID']):X} MST_ID "
                  f"0x{int(regs['MST_ID']):X} CTRL_MODE {int(regs['CTRL_MODE'])} PMAX "
                  f"{regs['PMAX']:g} VMAX {regs['VMAX']:g} TMAX {regs['TMAX']:g} V_BW "
                  f"{regs['V_BW']:g} TIMEOUT {int(regs['TIMEOUT'])} "
                  f"({r['timeout_s'] * 1e3:g} ms{', OFF' if not int(regs['TIMEOUT']) else ''})")
            for p in r["problems"]:
                print(f"  problem: {p}", file=sys.stderr)
    return 1 if any(r["problems"] for r in out) else 0


def run_set_id(args) -> int:
    if not 1 <= args.esc_id <= DAMIAO_MAX_ESC_ID:
        raise ConfigError("--esc-id", f"Damiao ESC ids must be 1…15 (a larger id aliases the "
                          f"status nibble), got {args.esc_id}", "argument")
    if not 0 <= args.master_id <= 0x7FF or args.master_id == args.esc_id:
        raise ConfigError("--master-id", f"expected an 11-bit id other than the ESC id, got "
                          f"{args.master_id}", "argument")
    _confirm(args, f"re-id joint {args.joint}'s motor to ESC 0x{args.esc_id:X} / master "
                   f"0x{args.master_id:X}")
    with _Session(args) as s:
        m, = _motors(s.config, args.joint, damiao_only=True)
        client = RegisterClient(s.config, s.buses)
        try:
            client.write(m, dr.Register.ESC_ID, args.esc_id)  # answered on the old master id
            moved = replace(m, can_id=args.esc_id)
            client.write(moved, dr.Register.MST_ID, args.master_id, also_reply_id=args.master_id)
            if args.store:  # the motor now answers under its new ids
                client.store_and_confirm(replace(moved, reply_id=args.master_id),
                                         {dr.Register.ESC_ID: args.esc_id,
                                          dr.Register.MST_ID: args.master_id})
        except (RegisterTimeout, RegisterMismatch) as exc:
            raise RunFailed(str(exc)) from None
    result = {"joint": m.joint, "esc_id": args.esc_id, "master_id": args.master_id,
              "stored": args.store}
    if args.json:
        print_json(result)
    else:
        print(f"joint {m.joint} ({m.name}): ESC id 0x{args.esc_id:X}, master id "
              f"0x{args.master_id:X}{' (stored)' if args.store else ' (not stored: lost at power off)'}"
              f"; update can_id/reply_id in the motors file")
    return 0


def run_set_timeout(args) -> int:
    if args.timeout_s < 0:
        raise ConfigError("--timeout-s", f"expected ≥ 0, got {args.timeout_s}", "argument")
    code = dr.timeout_code(args.timeout_s)
    _confirm(args, f"set TIMEOUT = {code} ({args.timeout_s * 1e3:g} ms"
                   f"{', the watchdog OFF' if code == 0 else ''})")
    done = []
    with _Session(args) as s:
        client = RegisterClient(s.config, s.buses)
        for m in _motors(s.config, args.joint, damiao_only=True):
            try:
                client.write(m, dr.Register.TIMEOUT, code)
                if args.store:
                    client.store_and_confirm(m, {dr.Register.TIMEOUT: code})
                back = int(client.read(m, dr.Register.TIMEOUT))
            except (RegisterTimeout, RegisterMismatch) as exc:
                raise RunFailed(str(exc)) from None
            if back != code:
                raise RunFailed(f"joint {m.joint}: TIMEOUT reads back {back}, wrote {code}")
            done.append({"joint": m.joint, "timeout": back, "stored": args.store})
    if args.json:
        print_json({"motors": done})
    else:
        for d in done:
            print(f"joint {d['joint']}: TIMEOUT {d['timeout']} ({d['timeout'] * 50e-3:g} ms)"
                  f"{' stored' if d['stored'] else ''}")
    return 0


def run_clear(args) -> int:
    _confirm(args, "clear the motors' latched faults (they are disarmed)")
    results = []
    with _Session(args) as s:
        for m in _motors(s.config, args.joint, damiao_only=False):
            s.buses.send(s.config.channel_of(m), m.can_id, mc.CLEAR_ERROR)
            results.append({"joint": m.joint, "sent": "clear_error"})
    if args.json:
        print_json({"motors": results})
    else:
        for r in results:
            print(f"joint {r['joint']}: clear error sent (the motor is disarmed; run "
                  "`ama can scan` to see its status)")
    return 0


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
        with BusLock(interface, [args.channel] if args.channel else config.channels):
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
            if r.bus_voltage_v is not None:
                temps += f"  {r.bus_voltage_v:.1f} V"
            print(f"joint {r.joint} {r.name:15s} id 0x{r.can_id:02X} → 0x{r.reply_id:02X}  "
                  f"{r.profile:8s} status {r.status:10s} q {r.position_rad:+.3f} rad  {temps}  "
                  f"{r.latency_ms:.2f} ms")
        for note in notes:
            print(f"note: {note}", file=sys.stderr)
    return 1 if missing else 0
