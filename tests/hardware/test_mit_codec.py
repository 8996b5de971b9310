"""MIT-mode codec against the protocol's byte layout (hand-computed frames)."""

import math
import numpy as np

import pytest

from ama_pin.hardware import mit_codec as mc
from ama_pin.hardware.profiles import PROFILES

DM = PROFILES["DM-J4310"].ranges
AK = PROFILES["AK80-6"].ranges


def test_zero_command_bytes():
    """p = v = kp = kd = τ = 0 on DM-J4310 packs to 7F FF 7F F0 00 00 07 FF (truncation)."""
    data = mc.encode_command(mc.MitCommand(), DM)
    assert data == bytes.fromhex("7FFF7FF0000007FF")


def test_known_command_bytes():
    """p=1, v=−3, kp=50, kd=1, τ=2.5 packs to 8A 3C 73 21 99 33 39 FF (hand-computed)."""
    cmd = mc.MitCommand(position_rad=1.0, velocity_rad_s=-3.0, kp=50.0, kd=1.0, torque_nm=2.5)
    assert mc.encode_command(cmd, DM) == bytes.fromhex("8A3C73219933 39FF".replace(" ", ""))


def test_zero_torque_decodes_to_minus_2_4_mnm():
    """τ = 0 → u = 2047 → decodes to 2047·20/4095 − 10 ≈ −2.44 mN·m on a ±10 N·m range."""
    u = mc.float_to_uint(0.0, -10.0, 10.0, 12)
    assert u == 2047
    back = mc.decode_command(mc.encode_command(mc.MitCommand(), DM), DM).torque_nm
    assert back == pytest.approx(-10.0 / 4095, abs=1e-12)
    assert back == pytest.approx(-2.442e-3, abs=1e-6)


def test_torque_above_range_never_wraps():
    """+10.5 N·m on ±10 N·m: the raw formula wraps to ≈ −9.5 N·m; the codec saturates at +10."""
    raw = int((10.5 + 10.0) * 4095 / 20.0) & 0xFFF  # what an unclamped 12-bit field carries
    assert raw * 20.0 / 4095 - 10.0 == pytest.approx(-9.507, abs=1e-3)
    for tau, expect in ((10.5, 10.0), (1e6, 10.0), (-10.5, -10.0), (-1e6, -10.0)):
        back = mc.decode_command(mc.encode_command(mc.MitCommand(torque_nm=tau), DM), DM)
        assert back.torque_nm == pytest.approx(expect, abs=1e-12)


def test_nan_refused():
    """A NaN torque is never packed."""
    with pytest.raises(ValueError):
        mc.encode_command(mc.MitCommand(torque_nm=math.nan), DM)


def test_quantisation_bound():
    """Encode/decode error of any in-range torque is within one 12-bit step (20/4095 N·m)."""
    step = 20.0 / 4095
    for i in range(-100, 101):
        tau = i * 0.0999
        back = mc.decode_command(mc.encode_command(mc.MitCommand(torque_nm=tau), DM), DM).torque_nm
        assert -step - 1e-12 <= back - tau <= 1e-12  # truncation rounds down


def test_special_frames():
    """Enter/exit/zero/clear-error are seven 0xFF then FC/FD/FE/FB."""
    assert mc.ENTER_MOTOR_MODE.hex() == "fffffffffffffffc"
    assert mc.EXIT_MOTOR_MODE.hex() == "fffffffffffffffd"
    assert mc.SET_ZERO.hex() == "fffffffffffffffe"
    assert mc.CLEAR_ERROR.hex() == "fffffffffffffffb"
    assert mc.special_frame_kind(mc.EXIT_MOTOR_MODE) == "disable"
    assert mc.special_frame_kind(mc.encode_command(mc.MitCommand(), DM)) is None
    with pytest.raises(mc.FrameError):
        mc.decode_command(mc.ENTER_MOTOR_MODE, DM)


def test_damiao_reply_hand_built():
    """A3 80 00 80 08 00 5A 3C: status A (over-current), id 3, p/v/τ one step above 0, 90/60 °C;
    decoded at the bin centre, (u + ½)·span/(2^bits − 1) + lo."""
    r = mc.decode_reply(bytes.fromhex("A38000800800 5A3C".replace(" ", "")), DM, "damiao")
    assert (r.status, r.motor_id) == (0xA, 3)
    assert mc.status_name(r.status) == "over_current"
    assert r.position_rad == pytest.approx(32768.5 * 25 / 65535 - 12.5, abs=1e-12)
    assert r.velocity_rad_s == pytest.approx(2048.5 * 60 / 4095 - 30, abs=1e-12)
    assert r.torque_nm == pytest.approx(2048.5 * 20 / 4095 - 10, abs=1e-12)
    assert (r.temperature_mos_c, r.temperature_rotor_c) == (90.0, 60.0)


def test_damiao_reply_encode_bytes():
    """Enabled motor 2 at rest, 35/40 °C encodes to 12 7F FF 7F F7 FF 23 28."""
    r = mc.MitReply(motor_id=2, position_rad=0.0, velocity_rad_s=0.0, torque_nm=0.0, status=1,
                    temperature_mos_c=35, temperature_rotor_c=40)
    assert mc.encode_reply(r, DM, "damiao") == bytes.fromhex("127FFF7FF7FF2328")


def test_damiao_status_nibbles():
    """Every documented status code sits in D0[7:4] and keeps the id in D0[3:0]."""
    codes = {0: "disabled", 1: "enabled", 8: "over_voltage", 9: "under_voltage", 0xA: "over_current",
             0xB: "mos_over_temperature", 0xC: "rotor_over_temperature",
             0xD: "lost_communication", 0xE: "overload"}
    for code, name in codes.items():
        data = bytes([(code << 4) | 5]) + bytes(7)
        r = mc.decode_reply(data, DM, "damiao")
        assert (r.status, r.motor_id, mc.status_name(r.status)) == (code, 5, name)


def test_katz_reply_six_and_eight_bytes():
    """Katz/AK: D0 = motor id; 6-byte frame has no temperature, 8-byte has D6 temp and D7 error."""
    six = bytes.fromhex("057FFF7FF7FF")
    r6 = mc.decode_reply(six, AK, "katz")
    assert r6.motor_id == 5 and r6.temperature_mos_c is None and r6.status is None
    assert r6.position_rad == pytest.approx(32767.5 * 25 / 65535 - 12.5, abs=1e-12)
    assert r6.velocity_rad_s == pytest.approx(2047.5 * 152 / 4095 - 76, abs=1e-12)
    assert r6.torque_nm == pytest.approx(2047.5 * 24 / 4095 - 12, abs=1e-12)
    r8 = mc.decode_reply(six + bytes([41, 0]), AK, "katz")
    assert (r8.temperature_mos_c, r8.error_code) == (41.0, 0)


def test_truncated_replies_rejected():
    """A reply shorter than its format is a FrameError, never a silent zero reading."""
    with pytest.raises(mc.FrameError):
        mc.decode_reply(bytes.fromhex("117FFF7F"), DM, "damiao")
    with pytest.raises(mc.FrameError):
        mc.decode_reply(bytes.fromhex("057FFF7FF7"), AK, "katz")


def test_katz_seven_byte_reply_carries_the_bus_voltage():
    """The Katz firmware's reply (``pack_reply``, DLC 7): D6 = (int)(V_bus · 255/40). A 24.0 V
    supply packs to 153 (24 · 255/40 = 153.0); decoded at the bin centre: 153.5 · 40/255 V."""
    frame = bytes.fromhex("037FFF7FF7FF") + bytes([int(24.0 * 255 / 40)])
    assert frame[6] == 153
    r = mc.decode_reply(frame, AK, "katz")
    assert r.motor_id == 3 and r.status is None and r.error_code is None
    assert r.bus_voltage_v == pytest.approx(153.5 * 40 / 255, abs=1e-12)
    assert abs(r.bus_voltage_v - 24.0) <= 0.5 * 40 / 255 + 1e-12
    assert r.position_rad == pytest.approx(32767.5 * 25 / 65535 - 12.5, abs=1e-12)


def test_reply_decoding_is_unbiased_for_truncated_packing():
    """Values packed by truncation (the firmware) decode with zero mean error at the bin centre;
    the firmware's bottom-of-bin formula is ½ step low (−7.3 mrad/s on ±30 rad/s)."""
    rng = np.random.default_rng(5)
    v = rng.uniform(-29.0, 29.0, 4000)
    centre, bottom = [], []
    for x in v:
        r = mc.MitReply(motor_id=1, position_rad=0.0, velocity_rad_s=float(x), torque_nm=0.0)
        data = mc.encode_reply(r, DM, "damiao")
        centre.append(mc.decode_reply(data, DM, "damiao").velocity_rad_s - x)
        u = (data[3] << 4) | (data[4] >> 4)
        bottom.append(mc.uint_to_float(u, -30.0, 30.0, 12) - x)
    step = 60.0 / 4095
    assert abs(np.mean(centre)) < 0.03 * step
    assert np.mean(bottom) == pytest.approx(-0.5 * step, rel=0.05)
    assert np.max(np.abs(centre)) <= 0.5 * step + 1e-12


def test_reply_wraps_beyond_range_like_firmware():
    """With wrap=True (the firmware) a velocity 2 rad/s above +VMAX reads near −VMAX + 2."""
    r = mc.MitReply(motor_id=1, position_rad=0.0, velocity_rad_s=32.0, torque_nm=0.0)
    wrapped = mc.decode_reply(mc.encode_reply(r, DM, "damiao", wrap=True), DM, "damiao")
    assert wrapped.velocity_rad_s == pytest.approx(-28.0, abs=0.03)
    clamped = mc.decode_reply(mc.encode_reply(r, DM, "damiao"), DM, "damiao")
    assert clamped.velocity_rad_s == pytest.approx(30.0, abs=1e-9)



@pytest.mark.parametrize("field, bits", [("position_rad", 16), ("torque_nm", 12)])
def test_reply_wrap_applies_to_position_and_torque_too(field, bits):
    """A value at lo + 2·(hi − lo) packs to floor(2·(2^bits − 1)) = 2^(bits+1) − 2, whose low
    bits are 2^bits − 2 with wrap=True (the firmware), and clamps to 2^bits − 1 without."""
    lo, hi = getattr(DM, field)
    values = {"position_rad": 0.0, "velocity_rad_s": 0.0, "torque_nm": 0.0,
              field: lo + 2.0 * (hi - lo)}
    r = mc.MitReply(motor_id=1, **values)

    def raw(data):
        return (data[1] << 8 | data[2]) if field == "position_rad" else ((data[4] & 0xF) << 8
                                                                           | data[5])
    assert raw(mc.encode_reply(r, DM, "damiao", wrap=True)) == (1 << bits) - 2
    assert raw(mc.encode_reply(r, DM, "damiao")) == (1 << bits) - 1


# Asymmetric bit patterns: every nibble differs, so a swapped byte, a lost shift or an & for an |
# shows. Fields: p = 0xA1B2, v = 0xC3D, kp = 0x4E5, kd = 0xF06, τ = 0x718.
P_U, V_U, KP_U, KD_U, T_U = 0xA1B2, 0xC3D, 0x4E5, 0xF06, 0x718
COMMAND_FRAME = bytes.fromhex("A1B2C3D4E5F06718")


def _f(u, lo_hi, bits):
    return u * (lo_hi[1] - lo_hi[0]) / ((1 << bits) - 1) + lo_hi[0]


def test_command_frame_every_field_hand_built():
    """A1 B2 C3 D4 E5 F0 67 18 decodes field by field to p, v, kp, kd, τ of the layout; encoding
    those values (half a step up: truncation) gives the same bytes back."""
    cmd = mc.decode_command(COMMAND_FRAME, DM)
    expected = (_f(P_U, DM.position_rad, 16), _f(V_U, DM.velocity_rad_s, 12), _f(KP_U, DM.kp, 12),
                _f(KD_U, DM.kd, 12), _f(T_U, DM.torque_nm, 12))
    got = (cmd.position_rad, cmd.velocity_rad_s, cmd.kp, cmd.kd, cmd.torque_nm)
    assert got == pytest.approx(expected, abs=1e-12)
    half = (0.5 * (DM.position_rad[1] - DM.position_rad[0]) / 65535,
            0.5 * (DM.velocity_rad_s[1] - DM.velocity_rad_s[0]) / 4095,
            0.5 * (DM.kp[1] - DM.kp[0]) / 4095, 0.5 * (DM.kd[1] - DM.kd[0]) / 4095,
            0.5 * (DM.torque_nm[1] - DM.torque_nm[0]) / 4095)
    up = mc.MitCommand(*(x + h for x, h in zip(expected, half)))
    assert mc.encode_command(up, DM) == COMMAND_FRAME


def test_command_frame_errors_name_the_bytes():
    """A 7-byte or special frame is not a command: FrameError with the frame's hex."""
    with pytest.raises(mc.FrameError, match="not an MIT command frame: a1b2c3d4e5f067$"):
        mc.decode_command(COMMAND_FRAME[:7], DM)
    with pytest.raises(mc.FrameError, match="fffffffffffffffd"):
        mc.decode_command(mc.EXIT_MOTOR_MODE, DM)


def _centre(u, lo_hi, bits):
    """The bin centre of code ``u``: how a reply (packed by truncation) is decoded."""
    return (u + 0.5) * (lo_hi[1] - lo_hi[0]) / ((1 << bits) - 1) + lo_hi[0]


def test_reply_frames_every_field_hand_built():
    """Damiao 9C A1 B2 C3 D7 18 2D 32 and Katz 07 A1 B2 C3 D7 18 2D 05: id, status, p, v, τ
    (at their bin centres), temperatures and error from their bytes; encoding the decoded reply
    gives the bytes back."""
    damiao = bytes.fromhex("9CA1B2C3D7182D32")
    r = mc.decode_reply(damiao, DM, "damiao")
    assert (r.status, r.motor_id, r.temperature_mos_c, r.temperature_rotor_c) == (9, 0xC, 45, 50)
    assert (r.position_rad, r.velocity_rad_s, r.torque_nm) == pytest.approx(
        (_centre(P_U, DM.position_rad, 16), _centre(V_U, DM.velocity_rad_s, 12),
         _centre(0x718, DM.torque_nm, 12)), abs=1e-12)
    assert r.error_code is None
    katz = bytes.fromhex("07A1B2C3D7182D05")
    k = mc.decode_reply(katz, AK, "katz")
    assert (k.motor_id, k.error_code, k.temperature_mos_c, k.status) == (7, 5, 45, None)
    assert k.temperature_rotor_c is None
    assert k.torque_nm == pytest.approx(_centre(0x718, AK.torque_nm, 12), abs=1e-12)
    for frame, ranges, protocol, reply in ((damiao, DM, "damiao", r), (katz, AK, "katz", k)):
        assert mc.encode_reply(reply, ranges, protocol) == frame  # the centre packs to its code


def test_reply_temperatures_are_rounded_and_clamped_to_a_byte():
    """44.6 °C → 45, −5 → 0, 300 → 255, None → 0 in the temperature bytes."""
    def byte6(t_mos, t_rotor=None):
        r = mc.MitReply(1, 0.0, 0.0, 0.0, 1, None, t_mos, t_rotor)
        return mc.encode_reply(r, DM, "damiao")[6:]

    assert byte6(44.6, 300.0) == bytes([45, 255])
    assert byte6(-5.0) == bytes([0, 0])
    assert byte6(255.4, 254.6) == bytes([255, 255])


def test_reply_protocol_and_length_errors():
    """An unknown protocol is a ValueError naming it; wrong lengths name the bytes received."""
    r = mc.MitReply(1, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="unknown reply protocol 'can-fd'"):
        mc.encode_reply(r, DM, "can-fd")
    with pytest.raises(ValueError, match="unknown reply protocol 'can-fd'"):
        mc.decode_reply(bytes(8), DM, "can-fd")
    with pytest.raises(mc.FrameError, match="Damiao reply must have 8 bytes, got 4: 117fff7f"):
        mc.decode_reply(bytes.fromhex("117FFF7F"), DM, "damiao")
    with pytest.raises(mc.FrameError, match="Katz/AK reply must have 6, 7 or 8 bytes, got 5"):
        mc.decode_reply(bytes(5), AK, "katz")


def test_status_names_of_none_and_unknown_codes():
    """None → "n/a"; a code outside the table → "unknown status 0x5"."""
    assert mc.status_name(None) == "n/a"
    assert mc.status_name(0x5) == "unknown status 0x5"


def test_absent_status_and_error_code_encode_as_zero():
    """A reply without status (Damiao) or error code (Katz) sends 0 in those bits; NaN is refused
    with a message naming it."""
    r = mc.MitReply(motor_id=3, position_rad=0.0, velocity_rad_s=0.0, torque_nm=0.0)
    assert mc.encode_reply(r, DM, "damiao")[0] == 0x03
    assert mc.encode_reply(r, AK, "katz")[7] == 0x00
    with pytest.raises(ValueError, match="refusing to pack a non-finite value nan"):
        mc.float_to_uint(math.nan, -1.0, 1.0, 12)
