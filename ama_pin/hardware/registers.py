"""Reading and writing Damiao registers over a bus, and the configure-time register check.

:class:`RegisterClient` sends 0x7FF register frames (:mod:`~ama_pin.hardware.damiao_registers`)
and waits, bounded, for each motor's answer on its master id. :func:`register_problems` compares
what a motor reports with the motors file (pure: unit-tested without a bus). The backend reads
PMAX/VMAX/TMAX, CTRL_MODE, TIMEOUT and V_BW of every Damiao motor at configure, refuses a range
or a mode that differs (before any enable frame), writes TIMEOUT = ``motor_timeout_s`` and reads
it back; ``ama can read-registers | set-id | set-timeout | clear`` use the same client.

Storing to flash follows the vendor's own driver (Damiao's ``save_motor_param``): the motor is
disabled first, then sent the store frame, and no answer is expected (the firmware sends none).
:meth:`RegisterClient.store_and_confirm` then reads every stored register back: that read-back,
not an echo, is the confirmation.

CubeMars AK motors (Katz V1/V2 firmware) have no such register access in MIT mode: their ranges
and CAN timeout are set with the vendor's tool (docs/hardware.md).
"""

from __future__ import annotations

import time

from ama_pin.hardware import damiao_registers as dr
from ama_pin.hardware import mit_codec as mc
from ama_pin.hardware.motors import MotorConfig, MotorsConfig

__all__ = ["RegisterClient", "register_problems", "CONFIG_REGISTERS", "REGISTER_TIMEOUT_S",
           "RegisterTimeout", "RegisterMismatch"]

REGISTER_TIMEOUT_S = 0.05
"""How long one register read or write waits for the motor's answer [s]."""

CONFIG_REGISTERS = (dr.Register.PMAX, dr.Register.VMAX, dr.Register.TMAX, dr.Register.CTRL_MODE,
                    dr.Register.TIMEOUT, dr.Register.V_BW)
"""What configure reads from every Damiao motor."""


class RegisterTimeout(Exception):
    """A motor did not answer a register request in time."""


class RegisterMismatch(Exception):
    """A register read back after a store holds another value than was written."""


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

        def answer(msg):
            if msg.arbitration_id in reply_ids and not msg.is_extended_id:
                return dr.decode_register_reply(bytes(msg.data), esc_id, op, register)
            return None

        reply = self._await(channel, answer)
        if reply is not None:
            return reply.value
        raise RegisterTimeout(f"joint {motor.joint} ({motor.name}, id 0x{esc_id:X}) did not "
                              f"answer register {dr.Register(register).name if register in dr.REGISTERS else register} "
                              f"within {self.timeout_s * 1e3:.0f} ms on {channel}")

    def _await(self, channel, accept):
        """Receive until ``accept(msg)`` of a non-error frame on ``channel`` is not None (returned)
        or ``timeout_s`` passes (None); every other frame goes to ``on_other``."""
        end = time.perf_counter() + self.timeout_s
        while (remaining := end - time.perf_counter()) > 0:
            got = self.buses.recv(remaining)
            if got is None:
                return None
            ch, msg = got
            if ch == channel and not msg.is_error_frame:
                found = accept(msg)
                if found is not None:
                    return found
            if self.on_other is not None:
                self.on_other(ch, msg)
        return None

    def read(self, motor: MotorConfig, register: int):
        """The value of ``register`` of ``motor``."""
        return self._request(motor, dr.encode_read(motor.can_id, register), dr.Op.READ, register)

    def write(self, motor: MotorConfig, register: int, value, also_reply_id: int | None = None):
        """Write ``register`` (volatile until :meth:`store`); returns the value echoed (the answer
        may also come on ``also_reply_id``: a new master id)."""
        return self._request(motor, dr.encode_write(motor.can_id, register, value), dr.Op.WRITE,
                             register, also_reply_id)

    def disable(self, motor: MotorConfig) -> None:
        """Send ``motor`` a disable frame and wait (bounded) for its state reply, which is read
        and dropped; a motor that does not answer raises :class:`RegisterTimeout`."""
        channel = self.config.channel_of(motor)
        self.buses.send(channel, motor.can_id, mc.EXIT_MOTOR_MODE)

        def state_reply(msg):
            data = bytes(msg.data)
            ok = (msg.arbitration_id == motor.reply_id and len(data) == 8
                  and (data[0] & 0xF) == (motor.can_id & 0xF))
            return True if ok else None

        if self._await(channel, state_reply):
            return
        raise RegisterTimeout(f"joint {motor.joint} ({motor.name}, id 0x{motor.can_id:X}) did not "
                              f"answer the disable frame within {self.timeout_s * 1e3:.0f} ms on "
                              f"{channel}")

    def store(self, motor: MotorConfig) -> None:
        """Disable ``motor``, then store every register to flash (no answer is expected)."""
        self.disable(motor)
        self.buses.send(self.config.channel_of(motor), dr.REGISTER_ID, dr.encode_store(motor.can_id))

    def store_and_confirm(self, motor: MotorConfig, expected: dict) -> dict:
        """:meth:`store`, then read each register of ``expected`` ({register: value}) back.

        Returns {register name: value read}. Raises :class:`RegisterMismatch` naming the first
        register that reads another value, :class:`RegisterTimeout` if the motor is silent.
        """
        self.store(motor)
        back = {}
        for register, value in expected.items():
            got = self.read(motor, register)
            name = dr.Register(register).name
            back[name] = got
            same = (abs(float(got) - float(value)) <= 1e-6 * max(1.0, abs(float(value)))
                    if dr.REGISTERS.get(int(register)) == "f32" else int(got) == int(value))
            if not same:
                raise RegisterMismatch(f"joint {motor.joint} ({motor.name}): register {name} "
                                       f"({int(register)}) reads back {got} after storing "
                                       f"{value}: the store did not take — check the firmware")
        return back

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
