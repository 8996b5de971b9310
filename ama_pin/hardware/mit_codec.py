"""MIT-mode CAN frames: command and reply packing, special frames, Damiao status codes.

Byte layout (big-endian, 8 data bytes, standard 11-bit ids), after the Katz "mini cheetah"
firmware that CubeMars AK (V1/V2) and Damiao DM-J43xx motors follow::

    command  D0 p[15:8]  D1 p[7:0]  D2 v[11:4]  D3 v[3:0]|kp[11:8]  D4 kp[7:0]
             D5 kd[11:4] D6 kd[3:0]|t[11:8]  D7 t[7:0]
    reply    D0 id (Katz/AK) or status[7:4]|id[3:0] (Damiao)  D1 p[15:8]  D2 p[7:0]
             D3 v[11:4]  D4 v[3:0]|t[11:8]  D5 t[7:0]  D6 temperature  D7 error / rotor temp

Katz/AK replies come in three lengths: 6 bytes (state only, the early firmware), 7 bytes (the
current Katz firmware: D6 the bus voltage, 8 bits over [0, 40] V,
:data:`KATZ_BUS_VOLTAGE_RANGE_V`) and 8 bytes (CubeMars: D6 temperature, D7 error code).

A value x in [lo, hi] maps to ``u = int((x − lo)·(2^bits − 1)/(hi − lo))`` (truncation, as the
firmware's ``float_to_uint``; :mod:`ama_pin.core.signals`). The firmware does not clamp, so an
out-of-range value wraps (+10.5 N·m on ±10 N·m → about −9.5 N·m): :func:`float_to_uint` clamps
to [lo, hi] first, always, and refuses NaN.

Decoding: the firmware decodes a command with ``x = u·(hi − lo)/(2^bits − 1) + lo``, the bottom
of the code's bin (:func:`decode_command` does the same: it is what the motor applies). A reply
was packed by truncation in the motor, so :func:`decode_reply` decodes it at the bin centre,
``x = (u + ½)·(hi − lo)/(2^bits − 1) + lo``: decoding at the bottom would make every reading ½
step low (−7.3 mrad/s on every velocity of a ±30 rad/s range) — a bias, not noise.
:func:`encode_reply` (the emulator's side) can wrap instead of clamping, as the firmware does.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

from ama_pin.core.signals import code_to_bottom, code_to_centre, pack_truncate

#: Special frames: seven 0xFF bytes then the code.
ENTER_MOTOR_MODE = bytes([0xFF] * 7 + [0xFC])
EXIT_MOTOR_MODE = bytes([0xFF] * 7 + [0xFD])
SET_ZERO = bytes([0xFF] * 7 + [0xFE])
CLEAR_ERROR = bytes([0xFF] * 7 + [0xFB])  # Damiao only

SPECIAL_FRAMES = {ENTER_MOTOR_MODE: "enable", EXIT_MOTOR_MODE: "disable", SET_ZERO: "zero",
                  CLEAR_ERROR: "clear_error"}

POSITION_BITS, VELOCITY_BITS, KP_BITS, KD_BITS, TORQUE_BITS = 16, 12, 12, 12, 12
KATZ_BUS_VOLTAGE_RANGE_V = (0.0, 40.0)
"""The range of the 8-bit bus voltage in D6 of a 7-byte Katz reply [V]."""
BUS_VOLTAGE_BITS = 8


class DamiaoStatus(IntEnum):
    """The status nibble (D0[7:4]) of a Damiao reply."""

    DISABLED = 0x0
    ENABLED = 0x1
    OVER_VOLTAGE = 0x8
    UNDER_VOLTAGE = 0x9
    OVER_CURRENT = 0xA
    MOS_OVER_TEMPERATURE = 0xB
    ROTOR_OVER_TEMPERATURE = 0xC
    LOST_COMMUNICATION = 0xD
    OVERLOAD = 0xE


@dataclass(frozen=True)
class MitRanges:
    """The host-side ranges of one motor's MIT frames (must equal the motor's own settings).

    Attributes:
        position_rad: (lo, hi) [rad] of the 16-bit position.
        velocity_rad_s: (lo, hi) [rad/s] of the 12-bit velocity.
        torque_nm: (lo, hi) [N·m] of the 12-bit torque.
        kp: (lo, hi) [N·m/rad] of the 12-bit stiffness.
        kd: (lo, hi) [N·m·s/rad] of the 12-bit damping.
    """

    position_rad: tuple[float, float]
    velocity_rad_s: tuple[float, float]
    torque_nm: tuple[float, float]
    kp: tuple[float, float] = (0.0, 500.0)
    kd: tuple[float, float] = (0.0, 5.0)


@dataclass(frozen=True)
class MitCommand:
    """One MIT-mode setpoint: τ = kp·(p − p_m) + kd·(v − v_m) + τ_ff (motor-shaft units)."""

    position_rad: float = 0.0
    velocity_rad_s: float = 0.0
    kp: float = 0.0
    kd: float = 0.0
    torque_nm: float = 0.0


@dataclass(frozen=True)
class MitReply:
    """One decoded state reply (motor-shaft units).

    Attributes:
        motor_id: the id in D0 (Damiao: its low nibble).
        position_rad, velocity_rad_s, torque_nm: the motor's state.
        status: Damiao status nibble, or None for Katz/AK (no status field).
        error_code: Katz/AK D7 error code if the frame has 8 bytes, else None.
        temperature_mos_c: driver (MOS) temperature [°C] (Katz/AK: its single temperature).
        temperature_rotor_c: rotor temperature [°C] (Damiao only).
        bus_voltage_v: the supply voltage [V] of a 7-byte Katz reply, else None.
    """

    motor_id: int
    position_rad: float
    velocity_rad_s: float
    torque_nm: float
    status: int | None = None
    error_code: int | None = None
    temperature_mos_c: float | None = None
    temperature_rotor_c: float | None = None
    bus_voltage_v: float | None = None


class FrameError(ValueError):
    """A reply frame that cannot be decoded (too short, not a state reply)."""


def float_to_uint(x: float, lo: float, hi: float, bits: int) -> int:
    """Pack ``x`` into an unsigned ``bits``-bit integer over [lo, hi], clamped first (never wraps)."""
    return pack_truncate(x, lo, hi, bits)


def uint_to_float(u: int, lo: float, hi: float, bits: int) -> float:
    """Unpack a ``bits``-bit integer over [lo, hi] as the firmware does (bottom of the bin)."""
    return code_to_bottom(u, lo, hi, bits)


def encode_command(cmd: MitCommand, ranges: MitRanges) -> bytes:
    """The 8 data bytes of a command frame; every field clamped to its range first."""
    p = float_to_uint(cmd.position_rad, *ranges.position_rad, POSITION_BITS)
    v = float_to_uint(cmd.velocity_rad_s, *ranges.velocity_rad_s, VELOCITY_BITS)
    kp = float_to_uint(cmd.kp, *ranges.kp, KP_BITS)
    kd = float_to_uint(cmd.kd, *ranges.kd, KD_BITS)
    t = float_to_uint(cmd.torque_nm, *ranges.torque_nm, TORQUE_BITS)
    return bytes([p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (kp >> 8), kp & 0xFF,
                  kd >> 4, ((kd & 0xF) << 4) | (t >> 8), t & 0xFF])


def decode_command(data: bytes, ranges: MitRanges) -> MitCommand:
    """Decode a command frame (what the motor does with it); special frames raise FrameError."""
    data = bytes(data)
    if len(data) != 8 or data in SPECIAL_FRAMES:
        raise FrameError(f"not an MIT command frame: {data.hex()}")
    p = (data[0] << 8) | data[1]
    v = (data[2] << 4) | (data[3] >> 4)
    kp = ((data[3] & 0xF) << 8) | data[4]
    kd = (data[5] << 4) | (data[6] >> 4)
    t = ((data[6] & 0xF) << 8) | data[7]
    return MitCommand(uint_to_float(p, *ranges.position_rad, POSITION_BITS),
                      uint_to_float(v, *ranges.velocity_rad_s, VELOCITY_BITS),
                      uint_to_float(kp, *ranges.kp, KP_BITS),
                      uint_to_float(kd, *ranges.kd, KD_BITS),
                      uint_to_float(t, *ranges.torque_nm, TORQUE_BITS))


def special_frame_kind(data: bytes) -> str | None:
    """"enable", "disable", "zero", "clear_error" for a special frame, else None."""
    return SPECIAL_FRAMES.get(bytes(data))


def _temperature_byte(value: float | None) -> int:
    if value is None:
        return 0
    return int(min(max(round(value), 0), 255))


def encode_reply(reply: MitReply, ranges: MitRanges, protocol: str, wrap: bool = False) -> bytes:
    """The data bytes a motor sends back ("damiao": 8 bytes; "katz": 8 bytes with temp + error).

    ``wrap``: a value beyond its range wraps to the other end, as in the firmware (default:
    clamped).
    """
    p = pack_truncate(reply.position_rad, *ranges.position_rad, POSITION_BITS, wrap)
    v = pack_truncate(reply.velocity_rad_s, *ranges.velocity_rad_s, VELOCITY_BITS, wrap)
    t = pack_truncate(reply.torque_nm, *ranges.torque_nm, TORQUE_BITS, wrap)
    if protocol == "damiao":
        d0 = ((int(reply.status or 0) & 0xF) << 4) | (reply.motor_id & 0xF)
        d6, d7 = _temperature_byte(reply.temperature_mos_c), _temperature_byte(reply.temperature_rotor_c)
    elif protocol == "katz":
        d0 = reply.motor_id & 0xFF
        d6, d7 = _temperature_byte(reply.temperature_mos_c), int(reply.error_code or 0) & 0xFF
    else:
        raise ValueError(f"unknown reply protocol {protocol!r} (expected 'damiao' or 'katz')")
    return bytes([d0, p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (t >> 8), t & 0xFF, d6, d7])


def decode_reply(data: bytes, ranges: MitRanges, protocol: str) -> MitReply:
    """Decode a state reply; raises :class:`FrameError` for a frame of the wrong length.

    Damiao replies must have 8 bytes; Katz/AK replies 6 (state only), 7 (+ bus voltage) or 8
    (+ temperature, error). Position, velocity, torque and voltage are decoded at the centre of
    their bin (the motor truncated).
    """
    data = bytes(data)
    if protocol == "damiao" and len(data) != 8:
        raise FrameError(f"Damiao reply must have 8 bytes, got {len(data)}: {data.hex()}")
    if protocol == "katz" and len(data) not in (6, 7, 8):
        raise FrameError(f"Katz/AK reply must have 6, 7 or 8 bytes, got {len(data)}: {data.hex()}")
    if protocol not in ("damiao", "katz"):
        raise ValueError(f"unknown reply protocol {protocol!r} (expected 'damiao' or 'katz')")
    p = (data[1] << 8) | data[2]
    v = (data[3] << 4) | (data[4] >> 4)
    t = ((data[4] & 0xF) << 8) | data[5]
    state = dict(position_rad=code_to_centre(p, *ranges.position_rad, POSITION_BITS),
                 velocity_rad_s=code_to_centre(v, *ranges.velocity_rad_s, VELOCITY_BITS),
                 torque_nm=code_to_centre(t, *ranges.torque_nm, TORQUE_BITS))
    if protocol == "damiao":
        return MitReply(motor_id=data[0] & 0xF, status=data[0] >> 4,
                        temperature_mos_c=float(data[6]), temperature_rotor_c=float(data[7]),
                        **state)
    if len(data) == 8:
        return MitReply(motor_id=data[0], error_code=data[7], temperature_mos_c=float(data[6]),
                        **state)
    if len(data) == 7:
        return MitReply(motor_id=data[0], bus_voltage_v=code_to_centre(
            data[6], *KATZ_BUS_VOLTAGE_RANGE_V, BUS_VOLTAGE_BITS), **state)
    return MitReply(motor_id=data[0], **state)


def status_name(status: int | None) -> str:
    """A readable name of a Damiao status nibble (``None`` → "n/a")."""
    if status is None:
        return "n/a"
    try:
        return DamiaoStatus(status).name.lower()
    except ValueError:
        return f"unknown status 0x{status:X}"
