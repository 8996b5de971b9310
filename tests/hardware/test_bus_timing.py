"""Frame lengths on the bus: 47 bits for an empty frame before stuffing, 111–135 for 8 bytes."""

import numpy as np

from ama_pin.hardware.bus_timing import crc15, frame_bits, frame_time_s


def test_all_zero_empty_frame_hand_counted():
    """id 0, DLC 0: 34 zero bits in the stuffed part (CRC of zeros = 0) get a stuff bit after
    every 5 equal bits — 6 of them — plus 13 unstuffed bits: 34 + 6 + 13 = 53."""
    assert crc15([0] * 19) == 0
    assert frame_bits(0, b"") == 53


def test_eight_byte_frames_take_111_to_135_bits():
    """Random 8-byte standard frames: between 111 (no stuffing) and 135 bits (at most 24)."""
    rng = np.random.default_rng(1)
    bits = [frame_bits(int(rng.integers(0, 0x800)), bytes(rng.integers(0, 256, 8).tolist()))
            for _ in range(500)]
    assert 111 <= min(bits) and max(bits) <= 135
    assert frame_time_s(0x1, bytes(8)) == frame_bits(0x1, bytes(8)) * 1e-6


def _reference_frame_bits(can_id: int, data: bytes) -> int:
    """A second implementation, from ISO 11898-1: SOF, 11-bit id, RTR, IDE, r0, DLC, data and
    CRC-15 (polynomial 0x4599, bit by bit) are stuffed (a complement after five equal bits,
    stuff bits included in the count); CRC delimiter, ACK slot and delimiter, 7 EOF and 3
    intermission bits are not."""
    bits = [0] + [(can_id >> (10 - i)) & 1 for i in range(11)] + [0, 0, 0]
    bits += [(len(data) >> (3 - i)) & 1 for i in range(4)]
    bits += [(byte >> (7 - i)) & 1 for byte in data for i in range(8)]
    crc = 0
    for b in bits:
        feedback = b ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if feedback:
            crc ^= 0x4599
    bits += [(crc >> (14 - i)) & 1 for i in range(15)]
    stuffed, run, last = 0, 0, None
    for b in bits:
        run = run + 1 if b == last else 1
        last = b
        if run == 5:
            stuffed += 1
            last, run = 1 - b, 1  # the stuff bit starts the next run
    return len(bits) + stuffed + 13


def test_frame_bits_match_a_second_implementation():
    """Every one of 300 random standard frames (0–8 bytes) and of the 256 near-alternating ones
    has the length the ISO 11898-1 construction above gives; among the latter, exactly those
    the reference leaves unstuffed take 47 + 64 = 111 bits."""
    rng = np.random.default_rng(7)
    for _ in range(300):
        can_id = int(rng.integers(0, 0x800))
        data = bytes(rng.integers(0, 256, int(rng.integers(0, 9))).tolist())
        assert frame_bits(can_id, data) == _reference_frame_bits(can_id, data), (can_id, data)
    unstuffed = 0
    for last in range(256):
        data = bytes([0xAA] * 7 + [last])
        assert frame_bits(0x2AA, data) == _reference_frame_bits(0x2AA, data)
        unstuffed += _reference_frame_bits(0x2AA, data) == 111
    assert unstuffed >= 1
