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


def test_alternating_bits_need_no_stuffing():
    """A frame whose stuffed part never has five equal bits in a row is exactly 47 + 8·DLC."""
    # 0x555 = 10101010101, data 0x55/0xAA alternate; search a payload whose CRC also alternates
    for last in range(256):
        data = bytes([0xAA] * 7 + [last])
        if frame_bits(0x2AA, data) == 111:
            return
    raise AssertionError("no unstuffed 8-byte frame found")
