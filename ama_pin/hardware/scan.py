"""Bus scan: which of the motors of a motors file answer, with ids, status and temperatures.

Each motor is pinged with an exit-motor-mode (disable) frame — the one frame that is always safe
to send (it can only leave a motor limp) and that the firmware answers with a state reply.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

from ama_pin.core.errors import RunFailed
from ama_pin.hardware import mit_codec as mc
from ama_pin.hardware.motors import MotorsConfig
from ama_pin.hardware.transport import bus_options


@dataclass(frozen=True)
class ScanResult:
    """One configured motor's answer (``answered`` False: nothing heard from it)."""

    joint: int
    name: str
    profile: str
    can_id: int
    reply_id: int
    answered: bool
    status: str = "n/a"
    error_code: int | None = None
    position_rad: float | None = None
    temperature_mos_c: float | None = None
    temperature_rotor_c: float | None = None
    bus_voltage_v: float | None = None
    latency_ms: float | None = None

    def as_dict(self) -> dict:
        """JSON-able fields."""
        return asdict(self)


def scan_motors(config: MotorsConfig, interface: str | None = None, channel: str | None = None,
                timeout_s: float = 0.05) -> tuple[list[ScanResult], list[str]]:
    """Ping every motor of ``config``; return one result per motor and notes on stray frames.

    Raises:
        RunFailed: the bus cannot be opened.
    """
    import can  # lazy

    interface = interface or config.bus.interface
    channel = channel or config.bus.channel
    try:
        bus = can.Bus(interface=interface, channel=channel, bitrate=config.bus.bitrate,
                      **bus_options(interface))
    except (can.CanError, OSError, ValueError) as exc:
        raise RunFailed(f"cannot open CAN bus {interface}:{channel} ({exc})") from exc
    heard: dict[int, tuple[mc.MitReply, float]] = {}
    notes: list[str] = []
    try:
        t0 = time.perf_counter()
        for m in config.motors:
            bus.send(can.Message(arbitration_id=m.can_id, data=mc.EXIT_MOTOR_MODE,
                                 is_extended_id=False), timeout=timeout_s)
        while (remaining := t0 + timeout_s - time.perf_counter()) > 0:
            msg = bus.recv(timeout=remaining)
            if msg is None or msg.is_error_frame or not msg.data:
                continue
            data = bytes(msg.data)
            index = config.route(msg.arbitration_id, data[0])
            motor = config.motors[index] if index is not None else None
            if motor is None:
                notes.append(f"stray frame id 0x{msg.arbitration_id:X}: {data.hex()}")
                continue
            try:
                heard[motor.joint] = (mc.decode_reply(data, motor.ranges, motor.protocol),
                                      time.perf_counter() - t0)
            except mc.FrameError as exc:
                notes.append(f"joint {motor.joint}: {exc}")
    finally:
        bus.shutdown()
    results = []
    for m in config.motors:
        base = dict(joint=m.joint, name=m.name, profile=m.profile, can_id=m.can_id,
                    reply_id=m.reply_id)
        if m.joint not in heard:
            results.append(ScanResult(**base, answered=False))
            continue
        r, latency = heard[m.joint]
        q = m.motor_to_joint(r.position_rad, r.velocity_rad_s, r.torque_nm)[0]
        results.append(ScanResult(**base, answered=True, status=mc.status_name(r.status),
                                  error_code=r.error_code, position_rad=q,
                                  temperature_mos_c=r.temperature_mos_c,
                                  temperature_rotor_c=r.temperature_rotor_c,
                                  bus_voltage_v=r.bus_voltage_v, latency_ms=latency * 1e3))
    return results, notes
