"""Reply routing without a bus: frames (hand-made ``can.Message``) to motor index and kind."""

from __future__ import annotations

import can
import pytest

from ama_pin.core.resources import DEFAULT_MOTORS
from ama_pin.hardware import mit_codec as mc
from ama_pin.hardware.motors import load_motors
from ama_pin.hardware.routing import ReplyRouter


@pytest.fixture
def config():
    """The shipped motors file: Damiao ids 1–3 replying on 0x11–0x13."""
    return load_motors(DEFAULT_MOTORS)


def frame(arbitration_id: int, data: bytes, **kw) -> can.Message:
    return can.Message(arbitration_id=arbitration_id, data=data, is_extended_id=False, **kw)


def damiao(config, i: int, q_rad: float, status: int = mc.DamiaoStatus.ENABLED) -> bytes:
    m = config.motors[i]
    r = mc.MitReply(motor_id=m.can_id, position_rad=q_rad, velocity_rad_s=0.0, torque_nm=0.0,
                    status=status, temperature_mos_c=30, temperature_rotor_c=30)
    return mc.encode_reply(r, m.ranges, "damiao")


def test_damiao_reply_routed_by_id_and_low_nibble(config):
    """A Damiao reply (status in D0's high nibble) goes to its motor, decoded."""
    router = ReplyRouter(config)
    routed = router.route(frame(0x12, damiao(config, 1, 0.25, status=0xA)))
    assert (routed.kind, routed.index) == ("reply", 1)
    assert routed.reply.status == 0xA and routed.reply.position_rad == pytest.approx(0.25, abs=1e-3)


def test_frames_that_are_not_ours_are_counted_and_ignored(config):
    """Error frames, extended and remote frames, other ids: None, counted by kind."""
    router = ReplyRouter(config)
    assert router.route(can.Message(arbitration_id=0x11, is_error_frame=True)) is None
    assert router.route(can.Message(arbitration_id=0x11, data=bytes(8), is_extended_id=True)) is None
    assert router.route(frame(0x11, b"", is_remote_frame=True)) is None
    assert router.route(frame(0x01, damiao(config, 0, 0.0))) is None  # a command id, not a reply id
    assert router.counters == {"error_frames": 1, "foreign_frames": 3}


def test_empty_wrong_id_and_malformed_frames_are_classified(config):
    """On our reply ids: no data → "empty"; D0 naming another motor → "wrong_id"; a truncated
    reply → "malformed" with its motor (the router raises nothing: the safety rules decide)."""
    router = ReplyRouter(config)
    assert router.route(frame(0x11, b"")).kind == "empty"
    wrong = router.route(frame(0x12, damiao(config, 2, 0.0)))  # motor 3's reply on motor 2's id
    assert (wrong.kind, wrong.d0 & 0xF, wrong.index) == ("wrong_id", 3, None)
    short = router.route(frame(0x13, damiao(config, 2, 0.0)[:5]))
    assert (short.kind, short.index) == ("malformed", 2) and "8 bytes" in short.detail
