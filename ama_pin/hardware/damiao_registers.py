"""Damiao register access: the 0x7FF frames that read, write and store a motor's registers.

Frame (host → motor), standard id 0x7FF, 8 bytes::

    D0 esc_id[7:0]  D1 esc_id[15:8]  D2 op  D3 register id  D4..D7 value (little-endian)

with op 0x33 read, 0x55 write, 0xAA store all registers to flash, 0xCC refresh state. The motor
answers a read or a write on its master id with the same layout (op echoed, the value filled in);
a store gets no answer (the vendor's driver waits for none): confirm it by reading back. The value is 4
bytes little-endian: float32 for most registers, uint32 for the integer ones (ids, modes,
timeout, baud codes) — :data:`REGISTERS` says which.

Registers used by ama-pin (:class:`Register`): 7 MST_ID (reply id), 8 ESC_ID (command id),
9 TIMEOUT (watchdog, 50 µs units, 0 = off — the factory value), 10 CTRL_MODE (1 MIT,
2 position-velocity, 3 velocity, 4 force-position), 21 PMAX, 22 VMAX, 23 TMAX (the MIT ranges,
which the host's must equal), 32 V_BW (velocity feedback filter bandwidth).
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from enum import IntEnum

__all__ = ["REGISTER_ID", "Op", "Register", "REGISTERS", "CtrlMode", "RegisterReply",
           "encode_read", "encode_write", "encode_store", "encode_register_reply",
           "decode_register_frame", "decode_register_reply", "TIMEOUT_UNIT_S", "timeout_code",
           "RegisterError"]

REGISTER_ID = 0x7FF
"""The arbitration id of every register frame from the host."""

TIMEOUT_UNIT_S = 50e-6
"""One count of the TIMEOUT register [s]."""


class Op(IntEnum):
    """The operation byte D2."""

    READ = 0x33
    WRITE = 0x55
    STORE = 0xAA
    REFRESH = 0xCC


class Register(IntEnum):
    """The registers ama-pin reads or writes."""

    MST_ID = 7
    ESC_ID = 8
    TIMEOUT = 9
    CTRL_MODE = 10
    PMAX = 21
    VMAX = 22
    TMAX = 23
    V_BW = 32


class CtrlMode(IntEnum):
    """CTRL_MODE values."""

    MIT = 1
    POSITION_VELOCITY = 2
    VELOCITY = 3
    FORCE_POSITION = 4


#: value type of each register: "u32" (integer) or "f32" (float)
REGISTERS: dict[int, str] = {Register.MST_ID: "u32", Register.ESC_ID: "u32",
                             Register.TIMEOUT: "u32", Register.CTRL_MODE: "u32",
                             Register.PMAX: "f32", Register.VMAX: "f32", Register.TMAX: "f32",
                             Register.V_BW: "f32"}


class RegisterError(ValueError):
    """A register frame that cannot be decoded, or a value that cannot be encoded."""


@dataclass(frozen=True)
class RegisterReply:
    """A decoded register frame (a motor's answer, or a host request).

    Attributes:
        esc_id: the motor's ESC (command) id.
        op: the operation (:class:`Op`).
        register: the register id.
        value: the value (int for u32 registers, float for f32 ones; raw u32 for unknown ones).
    """

    esc_id: int
    op: int
    register: int
    value: float | int


def _kind(register: int) -> str:
    return REGISTERS.get(int(register), "u32")


def _value_bytes(register: int, value) -> bytes:
    if _kind(register) == "f32":
        value = float(value)
        if not math.isfinite(value):
            raise RegisterError(f"register {register}: refusing a non-finite value {value}")
        return struct.pack("<f", value)
    value = int(value)
    if not 0 <= value <= 0xFFFFFFFF:
        raise RegisterError(f"register {register}: {value} is not a uint32")
    return struct.pack("<I", value)


def _value_of(register: int, data: bytes):
    return struct.unpack("<f" if _kind(register) == "f32" else "<I", bytes(data[4:8]))[0]


def _frame(esc_id: int, op: int, register: int, value_bytes: bytes = b"\0\0\0\0") -> bytes:
    if not 0 <= esc_id <= 0xFFFF:
        raise RegisterError(f"ESC id {esc_id} does not fit in two bytes")
    return bytes([esc_id & 0xFF, esc_id >> 8, int(op), int(register) & 0xFF]) + value_bytes


def encode_read(esc_id: int, register: int) -> bytes:
    """The 8 data bytes that ask motor ``esc_id`` for ``register`` (send on :data:`REGISTER_ID`)."""
    return _frame(esc_id, Op.READ, register)


def encode_write(esc_id: int, register: int, value) -> bytes:
    """The 8 data bytes that write ``value`` into ``register`` (volatile until stored)."""
    return _frame(esc_id, Op.WRITE, register, _value_bytes(register, value))


def encode_store(esc_id: int) -> bytes:
    """The 8 data bytes that store every register of motor ``esc_id`` to flash."""
    return _frame(esc_id, Op.STORE, 0)


def encode_register_reply(esc_id: int, op: int, register: int, value) -> bytes:
    """What the motor answers (the emulator's side): the request's layout, value filled in."""
    return _frame(esc_id, op, register, _value_bytes(register, value))


def decode_register_frame(data: bytes) -> RegisterReply:
    """Decode a register frame (request or answer).

    Raises:
        RegisterError: not 8 bytes, or an unknown op.
    """
    data = bytes(data)
    if len(data) != 8:
        raise RegisterError(f"register frame must have 8 bytes, got {len(data)}: {data.hex()}")
    if data[2] not in {int(o) for o in Op}:
        raise RegisterError(f"unknown register op 0x{data[2]:02X} in {data.hex()}")
    return RegisterReply(data[0] | (data[1] << 8), data[2], data[3], _value_of(data[3], data))


def decode_register_reply(data: bytes, esc_id: int, op: int, register: int) -> RegisterReply | None:
    """The answer to (``esc_id``, ``op``, ``register``) if ``data`` is that answer, else None
    (a state reply or another register's answer on the same master id)."""
    try:
        reply = decode_register_frame(data)
    except RegisterError:
        return None
    if (reply.esc_id, reply.op, reply.register) != (esc_id, int(op), int(register)):
        return None
    return reply


def timeout_code(timeout_s: float) -> int:
    """The TIMEOUT register value for a watchdog of ``timeout_s`` [s] (50 µs units, ≥ 1 unless 0)."""
    if timeout_s <= 0:
        return 0
    return max(1, int(round(timeout_s / TIMEOUT_UNIT_S)))
