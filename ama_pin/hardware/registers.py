"""Reading and writing Damiao registers over a bus, and the configure-time register check.

:class:`RegisterClient` sends 0x7FF register frames (:mod:`~ama_pin.hardware.damiao_registers`)
and waits, bounded, for each motor's answer on its master id. :func:`register_problems` compares
what a motor reports with the motors file (pure: unit-tested without a bus). The backend reads
PMAX/VMAX/TMAX, CTRL_MODE, TIMEOUT and V_BW of every Damiao motor at configure, refuses a range
or a mode that differs (before any enable frame), writes TIMEOUT = ``motor_timeout_s`` and reads
it back; ``ama can read-registers | set-id | set-timeout | clear`` use the same client.

CubeMars AK motors (Katz V1/V2 firmware) have no such register access in MIT mode: their ranges
and CAN timeout are set with the vendor's tool (docs/hardware.md).
"""

from __future__ import annotations

import time

from ama_pin.hardware import damiao_registers as dr
from ama_pin.hardware.motors import MotorConfig, MotorsConfig

__all__ = ["RegisterClient", "register_problems", "CONFIG_REGISTERS", "REGISTER_TIMEOUT_S",
           "RegisterTimeout"]

REGISTER_TIMEOUT_S = 0.05
"""How long one register read or write waits for the motor's answer [s]."""

CONFIG_REGISTERS = (dr.Register.PMAX, dr.Register.VMAX, dr.Register.TMAX, dr.Register.CTRL_MODE,
                    dr.Register.TIMEOUT, dr.Register.V_BW)
"""What configure reads from every Damiao motor."""


class RegisterTimeout(Exception):
    """A motor did not answer a register request in time."""


class RegisterClient:
    """Register requests to the Damiao motors of ``config`` over ``buses``
    (a :class:`~ama_pin.hardware.transport.CanBuses`, open).

    Answers are matched by (master id, ESC id, op, register); any other frame read meanwhile is
    passed to ``on_other(channel, msg)`` (default: dropped).
    """

    def __init__(self, config: MotorsConfig, buses, timeout_s: float = REGISTER_TIMEOUT_S,
                 on_other=None):
        self.config = config
        self.buses = buses
        self.timeout_s = timeout_s
        self.on_other = on_other

    def _request(self, motor: MotorConfig, data: bytes, op: int, register: int,
                 also_reply_id: int | None = None):
        esc_id = motor.can_id
        reply_ids = {motor.reply_id} | ({also_reply_id} if also_reply_id is not None else set())
        channel = self.config.channel_of(motor)
        self.buses.send(channel, dr.REGISTER_ID, data)
        end = time.perf_counter() + self.timeout_s
        while (remaining := end - time.perf_counter()) > 0:
            got = self.buses.recv(remaining)
            if got is None:
                break
            ch, msg = got
            if (ch == channel and not msg.is_error_frame and msg.arbitration_id in reply_ids
                    and not msg.is_extended_id):
                reply = dr.decode_register_reply(bytes(msg.data), esc_id, op, register)
                if reply is not None:
                    return reply.value
            if self.on_other is not None:
                self.on_other(ch, msg)
        raise RegisterTimeout(f"joint {motor.joint} ({motor.name}, id 0x{esc_id:X}) did not "
                              f"answer register {dr.Register(register).name if register in dr.REGISTERS else register} "
                              f"within {self.timeout_s * 1e3:.0f} ms on {channel}")

    def read(self, motor: MotorConfig, register: int):
        """The value of ``register`` of ``motor``."""
        return self._request(motor, dr.encode_read(motor.can_id, register), dr.Op.READ, register)

    def write(self, motor: MotorConfig, register: int, value, also_reply_id: int | None = None):
        """Write ``register`` (volatile until :meth:`store`); returns the value echoed (the answer
        may also come on ``also_reply_id``: a new master id)."""
        return self._request(motor, dr.encode_write(motor.can_id, register, value), dr.Op.WRITE,
                             register, also_reply_id)

    def store(self, motor: MotorConfig) -> None:
        """Store every register of ``motor`` to flash."""
        self._request(motor, dr.encode_store(motor.can_id), dr.Op.STORE, 0)

    def read_all(self, motor: MotorConfig, registers=CONFIG_REGISTERS) -> dict[str, float | int]:
        """{register name: value} of ``registers``."""
        return {dr.Register(r).name: self.read(motor, r) for r in registers}


def register_problems(motor: MotorConfig, values: dict, source: str = "the motors file") -> list[str]:
    """What is wrong with a Damiao motor's registers against its motors-file entry (pure).

    ``values`` maps register names (PMAX, VMAX, TMAX, CTRL_MODE) to what the motor reported.
    Each problem names the register, both values and the fix.
    """
    who = f"joint {motor.joint} ({motor.name}, id 0x{motor.can_id:X})"
    problems = []
    ranges = (("PMAX", 21, motor.ranges.position_rad, "position_range_rad", "rad"),
              ("VMAX", 22, motor.ranges.velocity_rad_s, "velocity_range_rad_s", "rad/s"),
              ("TMAX", 23, motor.ranges.torque_nm, "torque_range_nm", "N·m"))
    for name, rid, (lo, hi), key, unit in ranges:
        if name not in values:
            continue
        got = float(values[name])
        if abs(got - hi) > 1e-4 * max(1.0, abs(hi)) or abs(lo + hi) > 1e-9:
            problems.append(f"{who}: register {name} ({rid}) = {got:g} {unit}, but {source} has "
                            f"{key} = [{lo:g}, {hi:g}]: every reading would be misdecoded — set "
                            f"{key} = [{-got:g}, {got:g}] in the motors file, or set {name} = "
                            f"{hi:g} on the motor with the vendor's tool")
    if "CTRL_MODE" in values and int(values["CTRL_MODE"]) != dr.CtrlMode.MIT:
        mode = int(values["CTRL_MODE"])
        name = dr.CtrlMode(mode).name if mode in {int(m) for m in dr.CtrlMode} else "unknown"
        problems.append(f"{who}: register CTRL_MODE (10) = {mode} ({name}), expected 1 (MIT): "
                        "the motor would accept enable and ignore every MIT setpoint — switch it "
                        "to MIT mode with the vendor's tool (or write CTRL_MODE = 1 and store)")
    return problems
