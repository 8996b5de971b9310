"""Reply routing: which motor a received frame comes from, and its decoded reply.

A reply is identified by its arbitration id (the motor's reply id: Damiao master id, often 0 for
Katz/AK) *and* the id in D0 (Damiao: its low nibble, the high nibble is the status). The router
only classifies and decodes; it raises nothing: whether a frame is a fault (a wrong id, a
malformed frame, one reply too many) is decided by :class:`~ama_pin.hardware.safety.SafetyMonitor`.

Frame kinds (:class:`Routed.kind`):

- ``"reply"`` — a decoded reply of motor ``index``;
- ``"empty"`` — a frame with no data on one of our reply ids;
- ``"wrong_id"`` — on one of our reply ids, but D0 names none of the motors that reply there;
- ``"malformed"`` — routed to motor ``index`` but it does not decode (length, format);

error frames and frames that are not ours (extended or remote frames, other ids) are counted in
:attr:`ReplyRouter.counters` and routed to None.
"""

from __future__ import annotations

from dataclasses import dataclass

from ama_pin.hardware import mit_codec as mc
from ama_pin.hardware.motors import MotorsConfig

__all__ = ["Routed", "ReplyRouter", "ROUTED_KINDS"]

ROUTED_KINDS = ("reply", "empty", "wrong_id", "malformed")


@dataclass(frozen=True)
class Routed:
    """A frame on one of our reply ids.

    Attributes:
        kind: one of :data:`ROUTED_KINDS`.
        arbitration_id: the frame's arbitration id.
        d0: its first byte (None for an empty frame).
        index: the motor it belongs to (None for "empty" and "wrong_id").
        reply: the decoded reply ("reply" only).
        detail: why it does not decode ("malformed" only).
    """

    kind: str
    arbitration_id: int
    d0: int | None = None
    index: int | None = None
    reply: mc.MitReply | None = None
    detail: str = ""


class ReplyRouter:
    """Routes received frames to the motors of a motors file and decodes their replies.

    Attributes:
        counters: ``error_frames`` and ``foreign_frames`` seen (frames routed to None).

    Args:
        config: the motors file.
        channel: route only the motors on this channel (one router per bus); None: all.
    """

    def __init__(self, config: MotorsConfig, channel: str | None = None):
        self.config = config
        self.channel = channel
        self._reply_ids = {m.reply_id for m in config.motors
                           if channel is None or config.channel_of(m) == channel}
        self.counters = {"error_frames": 0, "foreign_frames": 0}
        #: the last error frame's arbitration id (socketcan error class: 0x40 bus-off …)
        self.last_error_class = 0

    def route(self, msg) -> Routed | None:
        """Classify a received frame (a ``can.Message``); None for frames to ignore."""
        if msg.is_error_frame:
            self.counters["error_frames"] += 1
            self.last_error_class |= int(msg.arbitration_id)
            return None
        if msg.is_extended_id or msg.is_remote_frame or msg.arbitration_id not in self._reply_ids:
            self.counters["foreign_frames"] += 1
            return None
        return self.route_data(msg.arbitration_id, bytes(msg.data))

    def route_data(self, arbitration_id: int, data: bytes) -> Routed:
        """Route and decode the data of a frame on one of our reply ids."""
        if not data:
            return Routed("empty", arbitration_id)
        index = self.config.route(arbitration_id, data[0], self.channel)
        if index is None:
            return Routed("wrong_id", arbitration_id, data[0])
        m = self.config.motors[index]
        try:
            reply = mc.decode_reply(data, m.ranges, m.protocol)
        except mc.FrameError as exc:
            return Routed("malformed", arbitration_id, data[0], index, detail=str(exc))
        return Routed("reply", arbitration_id, data[0], index, reply)
