"""How long a classic CAN frame occupies the bus: its exact length in bits, stuff bits included.

A standard-id data frame is SOF, 11-bit id, RTR, IDE, r0, 4-bit DLC, the data, a 15-bit CRC
(the stuffed part: after five equal bits the transmitter inserts one of the other level), then
CRC delimiter, ACK slot, ACK delimiter, 7-bit end of frame and 3-bit intermission (not
stuffed). An 8-byte frame is 111 bits plus 0–24 stuff bits: 111–135 µs at 1 Mbit/s.
"""

from __future__ import annotations

__all__ = ["frame_bits", "frame_time_s", "crc15"]

_CRC15_POLY = 0x4599


def crc15(bits: list[int]) -> int:
    """The CAN CRC-15 of a bit sequence."""
    crc = 0
    for b in bits:
        nxt = b ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= _CRC15_POLY
    return crc


def _bits(value: int, width: int) -> list[int]:
    return [(value >> (width - 1 - i)) & 1 for i in range(width)]


def frame_bits(arbitration_id: int, data: bytes) -> int:
    """The number of bits a standard-id data frame with ``data`` takes on the bus."""
    data = bytes(data)
    body = [0] + _bits(arbitration_id, 11) + [0, 0, 0] + _bits(len(data), 4)
    for byte in data:
        body += _bits(byte, 8)
    body += _bits(crc15(body), 15)
    stuffed, run, last = 0, 0, None
    for b in body:
        if b == last:
            run += 1
        else:
            run, last = 1, b
        if run == 5:
            stuffed += 1
            last = 1 - b  # the stuff bit starts a new run of the other level
            run = 1
    return len(body) + stuffed + 13  # CRC delim, ACK slot, ACK delim, EOF 7, IFS 3


def frame_time_s(arbitration_id: int, data: bytes, bitrate: int = 1_000_000) -> float:
    """How long the frame occupies a bus at ``bitrate`` [bit/s] [s]."""
    return frame_bits(arbitration_id, data) / float(bitrate)
