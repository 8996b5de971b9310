"""Damiao register frames against their byte layout: [esc_id lo, esc_id hi, op, rid, value LE]."""

import struct

import pytest

from ama_pin.core.resources import DEFAULT_MOTORS
from ama_pin.hardware import damiao_registers as dr
from ama_pin.hardware.motors import load_motors
from ama_pin.hardware.registers import register_problems


def test_read_frame_bytes():
    """Read PMAX (21) of ESC id 1: 01 00 33 15 00 00 00 00."""
    assert dr.encode_read(1, dr.Register.PMAX) == bytes.fromhex("0100331500000000")


def test_write_timeout_is_uint32_little_endian():
    """TIMEOUT = 1000 (50 ms in 50 µs units) to ESC id 2: 02 00 55 09 E8 03 00 00."""
    assert dr.timeout_code(0.05) == 1000
    assert dr.encode_write(2, dr.Register.TIMEOUT, 1000) == bytes.fromhex("02005509E8030000")


def test_float_registers_are_float32_little_endian():
    """VMAX = 30.0 is 0x41F00000 as float32, little-endian 00 00 F0 41; decodes back."""
    data = dr.encode_register_reply(3, dr.Op.READ, dr.Register.VMAX, 30.0)
    assert data == bytes.fromhex("0300331600" "00F041")
    assert struct.unpack("<f", data[4:])[0] == 30.0
    reply = dr.decode_register_reply(data, 3, dr.Op.READ, dr.Register.VMAX)
    assert reply is not None and reply.value == 30.0 and reply.esc_id == 3


def test_register_reply_matching_rejects_state_replies_and_other_registers():
    """A state reply or another register's answer on the same master id is not the answer."""
    state = bytes.fromhex("117FFF7FF7FF2328")  # a Damiao state reply of motor 1
    assert dr.decode_register_reply(state, 1, dr.Op.READ, dr.Register.PMAX) is None
    other = dr.encode_register_reply(1, dr.Op.READ, dr.Register.TMAX, 10.0)
    assert dr.decode_register_reply(other, 1, dr.Op.READ, dr.Register.PMAX) is None


def test_bad_values_refused():
    """A non-finite float or a negative integer is refused before anything is sent."""
    with pytest.raises(dr.RegisterError):
        dr.encode_write(1, dr.Register.PMAX, float("nan"))
    with pytest.raises(dr.RegisterError):
        dr.encode_write(1, dr.Register.TIMEOUT, -1)


def test_register_problems_name_register_values_and_fix():
    """A VMAX that differs from the file, and a motor not in MIT mode, are both reported."""
    motor = load_motors(DEFAULT_MOTORS).motors[1]
    problems = register_problems(motor, {"PMAX": 12.5, "VMAX": 10.0, "TMAX": 10.0,
                                         "CTRL_MODE": 2})
    assert len(problems) == 2
    assert "VMAX (22) = 10" in problems[0] and "[-30, 30]" in problems[0]
    assert "velocity_range_rad_s = [-10, 10]" in problems[0]
    assert "CTRL_MODE (10) = 2 (POSITION_VELOCITY)" in problems[1] and "MIT" in problems[1]
    assert register_problems(motor, {"PMAX": 12.5, "VMAX": 30.0, "TMAX": 10.0,
                                     "CTRL_MODE": 1}) == []
