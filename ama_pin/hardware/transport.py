"""The CAN transport: one python-can bus, standard 11-bit frames out, bounded reads in.

It knows frames, not motors: what a frame means is the business of the codec
(:mod:`~ama_pin.hardware.mit_codec`), the routing (:mod:`~ama_pin.hardware.routing`) and the
safety rules (:mod:`~ama_pin.hardware.safety`). python-can is imported when the bus is opened,
not when this module is: ``import ama_pin.hardware`` works without it.

Practice it follows (python-can 4.x): ``is_extended_id=False`` on every frame (python-can's
default is an extended id, which the virtual bus would not catch); ``recv`` is always given a
timeout (``None`` would block for ever); no ``send_periodic`` and no ``Notifier`` (the kernel or
a thread would keep sending or reading after the loop stopped); ``shutdown`` never raises.
"""

from __future__ import annotations

import logging
import time

from ama_pin.core.errors import RunFailed

__all__ = ["CanTransport", "MAX_STANDARD_ID", "BUS_SETUP_HINT"]

log = logging.getLogger(__name__)

MAX_STANDARD_ID = 0x7FF
"""The largest 11-bit (standard) arbitration id."""

BUS_SETUP_HINT = "on the Pi: ip link set can0 up type can bitrate 1000000 restart-ms 100"


class _NeverRaised(Exception):
    """Stands for ``can.CanError`` before the bus is opened (nothing can raise it then)."""


class CanTransport:
    """A python-can bus for standard-id frames.

    Args:
        interface: python-can interface ("socketcan" on the Pi, "virtual" in tests).
        channel: CAN channel ("can0"; any hashable name on the virtual bus).
        bitrate: bit rate [bit/s] (socketcan takes it from ``ip link``).
        send_timeout_s: how long ``send`` may wait for room in the transmit queue [s].

    Attributes:
        frames_sent: frames handed to the bus.
        frames_received: frames read from the bus (any id, error frames included).
        can_error: ``can.CanError`` once the bus is open (catch it around ``send``/``recv``).
    """

    def __init__(self, interface: str, channel, bitrate: int, send_timeout_s: float):
        self.interface = interface
        self.channel = channel
        self.bitrate = bitrate
        self.send_timeout_s = send_timeout_s
        self.frames_sent = 0
        self.frames_received = 0
        self.can_error: type[Exception] = _NeverRaised
        self._can = None
        self._bus = None

    @property
    def label(self) -> str:
        """``interface:channel``, for messages."""
        return f"{self.interface}:{self.channel}"

    @property
    def is_open(self) -> bool:
        """Whether the bus is open (between :meth:`open` and :meth:`shutdown`)."""
        return self._bus is not None

    @property
    def errors(self) -> tuple[type[Exception], ...]:
        """What a send or a shutdown may raise: python-can's errors and the OS's."""
        return (self.can_error, OSError)

    def open(self) -> None:
        """Open the bus (importing python-can now).

        Raises:
            RunFailed: the interface or channel cannot be opened (with the set-up command).
        """
        import can  # lazy: only CAN users need python-can

        self._can = can
        self.can_error = can.CanError
        try:
            self._bus = can.Bus(interface=self.interface, channel=self.channel,
                                bitrate=self.bitrate, receive_own_messages=False)
        except (can.CanError, OSError, ValueError) as exc:
            raise RunFailed(f"cannot open CAN bus {self.label} ({exc}); "
                            f"{BUS_SETUP_HINT}") from exc

    def send(self, can_id: int, data: bytes) -> float:
        """Send one standard-id frame; returns when it was handed over (``perf_counter``) [s].

        Raises:
            ValueError: ``can_id`` is not an 11-bit id.
            can.CanError: the transmit queue stayed full for ``send_timeout_s`` (bus off…).
        """
        if not 0 <= can_id <= MAX_STANDARD_ID:
            raise ValueError(f"CAN id 0x{can_id:X} is not a standard 11-bit id")
        msg = self._can.Message(arbitration_id=can_id, data=data, is_extended_id=False)
        t = time.perf_counter()
        self._bus.send(msg, timeout=self.send_timeout_s)
        self.frames_sent += 1
        return t

    def recv(self, timeout_s: float):
        """The next frame (``can.Message``), or None after ``timeout_s`` [s] (0 polls; never
        blocks for ever: a negative timeout polls)."""
        msg = self._bus.recv(timeout=max(float(timeout_s), 0.0))
        if msg is not None:
            self.frames_received += 1
        return msg

    def shutdown(self) -> None:
        """Close the bus (idempotent). Never raises: a failure is logged."""
        if self._bus is None:
            return
        bus, self._bus = self._bus, None
        try:
            bus.shutdown()
        except self.errors as exc:
            log.error("bus shutdown failed: %s", exc)
