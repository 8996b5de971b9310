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

__all__ = ["CanTransport", "CanBuses", "FrameRecord", "MAX_STANDARD_ID", "BUS_SETUP_HINT",
           "HOST_ONLY_INTERFACES", "bus_options",
           "SAFE_FRAME_RETRY_S", "MAX_FRAME_RECORDS", "CAN_ERR_BUSOFF", "error_class_text"]

log = logging.getLogger(__name__)

MAX_STANDARD_ID = 0x7FF
"""The largest 11-bit (standard) arbitration id."""

BUS_SETUP_HINT = "on the Pi: ip link set can0 up type can bitrate 1000000 restart-ms 100"

SAFE_FRAME_RETRY_S = 0.05
"""How long a frame that must go out (zero torque, disable) is retried when the bus refuses it
(socketcan raises ENOBUFS at once on a full queue or a bus-off) [s]."""

MAX_FRAME_RECORDS = 1_000_000
"""Frames kept in a transport's record (for the run's log); later ones are counted, not kept."""

CAN_ERR_BUSOFF = 0x40
"""The bus-off bit of a socketcan error frame's class (its arbitration id)."""

_ERROR_CLASSES = {0x1: "TX timeout", 0x2: "lost arbitration", 0x4: "controller problem",
                  0x8: "protocol violation", 0x10: "transceiver status", 0x20: "no ACK",
                  CAN_ERR_BUSOFF: "bus-off", 0x80: "bus error", 0x100: "controller restarted"}


def error_class_text(error_class: int) -> str:
    """The socketcan error classes set in ``error_class`` ("bus-off, no ACK"), "" for none."""
    return ", ".join(text for bit, text in _ERROR_CLASSES.items() if error_class & bit)



HOST_ONLY_INTERFACES = {"udp_multicast": {"hop_limit": 0}}
"""Bus options that keep a bus between processes on this host: python-can's ``udp_multicast``
with a time to live of 0, which the kernel loops back to the host's own sockets and never
transmits on a network interface (the default, 1, sends every frame onto the local network)."""


def bus_options(interface: str) -> dict:
    """Extra keyword arguments for ``can.Bus`` on ``interface`` (``HOST_ONLY_INTERFACES``)."""
    return dict(HOST_ONLY_INTERFACES.get(interface, {}))


class FrameRecord(tuple):
    """One frame on the bus: (wall time [s], channel, "tx"/"rx"/"tx-failed", arbitration id,
    data bytes, is error frame)."""

    __slots__ = ()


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
        send_failures: sends the bus refused (ENOBUFS, bus-off …).
        can_error: ``can.CanError`` once the bus is open (catch it around ``send``/``recv``).
        records: every frame sent, refused and received (:class:`FrameRecord`, up to
            :data:`MAX_FRAME_RECORDS`), for the run's log; None when not recording.
        bus_wrapper: optional callable applied to the opened python-can bus (tests: a bus that
            refuses sends).
    """

    def __init__(self, interface: str, channel, bitrate: int, send_timeout_s: float,
                 bus_wrapper=None, record: bool = True):
        self.interface = interface
        self.channel = channel
        self.bitrate = bitrate
        self.send_timeout_s = send_timeout_s
        self.bus_wrapper = bus_wrapper
        self.frames_sent = 0
        self.frames_received = 0
        self.send_failures = 0
        self.can_error: type[Exception] = _NeverRaised
        self.records: list[FrameRecord] | None = [] if record else None
        self.records_dropped = 0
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
                                bitrate=self.bitrate, receive_own_messages=False,
                                **bus_options(self.interface))
        except (can.CanError, OSError, ValueError) as exc:
            raise RunFailed(f"cannot open CAN bus {self.label} ({exc}); "
                            f"{BUS_SETUP_HINT}") from exc
        if self.bus_wrapper is not None:
            self._bus = self.bus_wrapper(self._bus)

    def _record(self, direction: str, can_id: int, data, is_error: bool = False) -> None:
        if self.records is None:
            return
        if len(self.records) >= MAX_FRAME_RECORDS:
            self.records_dropped += 1
            return
        self.records.append(FrameRecord((time.time(), str(self.channel), direction, int(can_id),
                                         bytes(data), bool(is_error))))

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
        try:
            self._bus.send(msg, timeout=self.send_timeout_s)
        except self.errors:
            self.send_failures += 1
            self._record("tx-failed", can_id, data)
            raise
        self.frames_sent += 1
        self._record("tx", can_id, data)
        return t

    def recv(self, timeout_s: float):
        """The next frame (``can.Message``), or None after ``timeout_s`` [s] (0 polls; never
        blocks for ever: a negative timeout polls)."""
        msg = self._bus.recv(timeout=max(float(timeout_s), 0.0))
        if msg is not None:
            self.frames_received += 1
            self._record("rx", msg.arbitration_id, msg.data, msg.is_error_frame)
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


class CanBuses:
    """One :class:`CanTransport` per channel (one bus per motor, or all on one): sends go to a
    channel's bus, reads poll every bus, so the transactions on the buses run in parallel.

    Args:
        channels: the channels, in order.
        interface, bitrate, send_timeout_s, bus_wrapper: as :class:`CanTransport`.
    """

    def __init__(self, interface: str, channels, bitrate: int, send_timeout_s: float,
                 bus_wrapper=None):
        self.interface = interface
        self.buses = {str(c): CanTransport(interface, c, bitrate, send_timeout_s, bus_wrapper)
                      for c in channels}

    @property
    def label(self) -> str:
        """``interface:channel[,channel…]``, for messages."""
        return f"{self.interface}:{','.join(self.buses)}"

    @property
    def is_open(self) -> bool:
        """Whether any bus is open."""
        return any(b.is_open for b in self.buses.values())

    @property
    def errors(self) -> tuple[type[Exception], ...]:
        """What a send may raise."""
        first = next(iter(self.buses.values()))
        return first.errors

    @property
    def can_error(self) -> type[Exception]:
        """``can.CanError`` once open."""
        return next(iter(self.buses.values())).can_error

    def open(self) -> None:
        """Open every bus (a failure closes those already open, then raises RunFailed)."""
        try:
            for bus in self.buses.values():
                bus.open()
        except BaseException:
            self.shutdown()
            raise

    def send(self, channel: str, can_id: int, data: bytes) -> float:
        """Send on ``channel``'s bus (see :meth:`CanTransport.send`)."""
        return self.buses[str(channel)].send(can_id, data)

    def recv(self, timeout_s: float):
        """(channel, frame) of the next frame on any bus, or None after ``timeout_s`` [s]."""
        if len(self.buses) == 1:
            (channel, bus), = self.buses.items()
            msg = bus.recv(timeout_s)
            return None if msg is None else (channel, msg)
        end = time.perf_counter() + max(float(timeout_s), 0.0)
        while True:
            for channel, bus in self.buses.items():
                msg = bus.recv(0.0)
                if msg is not None:
                    return channel, msg
            if time.perf_counter() >= end:
                return None
            time.sleep(5e-5)

    def send_must(self, frames: list[tuple[str, int, bytes]], what: str,
                  budget_s: float = SAFE_FRAME_RETRY_S) -> tuple[list[str], int]:
        """Send frames that must go out (zero torque, disable), retrying each one the bus refuses
        for up to ``budget_s`` [s] together; every failure is logged. Returns (the failures'
        texts, the number of frames that never went out)."""
        pending = list(frames)
        failures: list[str] = []
        deadline = time.perf_counter() + budget_s
        backoff_s = 5e-4
        while pending:
            still = []
            for channel, can_id, data in pending:
                bus = self.buses[str(channel)]
                if not bus.is_open:
                    continue
                try:
                    bus.send(can_id, data)
                except bus.errors as exc:
                    text = f"{what} frame to id 0x{can_id:X} on {channel} refused: {exc}"
                    log.error(text)
                    failures.append(text)
                    still.append((channel, can_id, data))
            pending = still
            if not pending or time.perf_counter() + backoff_s > deadline:
                break
            time.sleep(backoff_s)
            backoff_s = min(2 * backoff_s, 0.01)
        for channel, can_id, _ in pending:
            log.error("%s frame to id 0x%X on %s never went out (retried %.0f ms)", what, can_id,
                      channel, budget_s * 1e3)
        return failures, len(pending)

    @property
    def frames_sent(self) -> int:
        return sum(b.frames_sent for b in self.buses.values())

    @property
    def frames_received(self) -> int:
        return sum(b.frames_received for b in self.buses.values())

    @property
    def send_failures(self) -> int:
        return sum(b.send_failures for b in self.buses.values())

    def records(self) -> list[FrameRecord]:
        """Every bus's frame records, in time order."""
        out = [r for b in self.buses.values() for r in (b.records or ())]
        return sorted(out, key=lambda r: r[0])

    def shutdown(self) -> None:
        """Close every bus (never raises)."""
        for bus in self.buses.values():
            bus.shutdown()
