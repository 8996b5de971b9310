"""Drone poses from a recorded file or a live text stream (:class:`~ama_pin.core.protocols.PoseSource`).

One line per sample, comma- or space-separated::

    t_s, x_m, y_m, z_m, qx, qy, qz, qw [, t_arrival_s]

t_s is the sample's instant in run time [s], the quaternion (world ← base) in xyzw order;
t_arrival_s (optional) when it reached the computer (default t_s + ``latency_s``). Blank lines
and lines starting with ``#`` are skipped.

- :class:`FilePoseSource` replays a file against the run's clock: ``poll(t)`` returns the samples
  whose arrival is ≤ t (a recorded flight, a test).
- :class:`StreamPoseSource` reads any line iterator (a pipe, a socket's ``makefile()``) on a
  background thread and hands out what has arrived, stamped on arrival by ``clock`` (run time);
  a MAVLink or ROS 2 adapter is another :class:`PoseSource` with the same two methods.
"""

from __future__ import annotations

import queue
import threading
import time
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from ama_pin.core.errors import ConfigError
from ama_pin.core.protocols import PoseSample

__all__ = ["parse_pose_line", "FilePoseSource", "StreamPoseSource"]


def parse_pose_line(line: str, latency_s: float = 0.0, where: str = "pose") -> PoseSample | None:
    """One sample from a line (None for a blank or comment line).

    Raises:
        ConfigError: not 8 or 9 finite numbers, or a zero quaternion.
    """
    text = line.strip()
    if not text or text.startswith("#"):
        return None
    try:
        values = [float(v) for v in text.replace(",", " ").split()]
    except ValueError as exc:
        raise ConfigError(where, f"expected numbers, got {text!r}") from exc
    if len(values) not in (8, 9) or not np.all(np.isfinite(values)):
        raise ConfigError(where, f"expected 8 or 9 finite numbers (t, xyz, quaternion xyzw "
                          f"[, arrival]), got {text!r}")
    quat = np.asarray(values[4:8])
    norm = np.linalg.norm(quat)
    if norm < 1e-9:
        raise ConfigError(where, f"zero quaternion in {text!r}")
    pose = np.concatenate([values[1:4], quat / norm])
    arrival = values[8] if len(values) == 9 else values[0] + latency_s
    return PoseSample(values[0], pose, arrival)


class FilePoseSource:
    """Replay of a recorded pose file against the run's time.

    Args:
        path: the file (format in the module docstring).
        latency_s: arrival delay of lines without an arrival time [s].
    """

    def __init__(self, path: str | Path, latency_s: float = 0.0):
        samples = []
        with open(path, encoding="utf-8") as fh:
            for i, line in enumerate(fh, 1):
                s = parse_pose_line(line, latency_s, f"{path}:{i}")
                if s is not None:
                    samples.append(s)
        self.samples = sorted(samples, key=lambda s: (s.t_arrival_s, s.t_s))
        self._next = 0

    def reset(self) -> None:
        """Replay from the start."""
        self._next = 0

    def poll(self, t_s: float) -> list[PoseSample]:
        """Samples arrived by run time ``t_s`` and not returned before."""
        start = self._next
        while self._next < len(self.samples) and self.samples[self._next].t_arrival_s <= t_s:
            self._next += 1
        return self.samples[start:self._next]


class StreamPoseSource:
    """Poses from a live line stream, read on a daemon thread.

    Args:
        lines: an iterator of text lines (blocking reads are fine: they run on the thread).
        clock: run time now [s] (default: seconds since :meth:`reset`); the arrival stamp.
    """

    def __init__(self, lines: Iterable[str], clock: Callable[[], float] | None = None):
        self._lines = iter(lines)
        self._queue: queue.Queue = queue.Queue()
        self._t0 = time.monotonic()
        self._clock = clock or (lambda: time.monotonic() - self._t0)
        self.error: Exception | None = None
        self._thread = threading.Thread(target=self._read, name="pose-stream", daemon=True)
        self._thread.start()

    def _read(self) -> None:
        try:
            for line in self._lines:
                sample = parse_pose_line(line)
                if sample is not None:
                    self._queue.put(PoseSample(sample.t_s, sample.pose, self._clock()))
        except Exception as exc:  # the stream broke: poll() reports it on the control thread
            self.error = exc

    def reset(self) -> None:
        """Restart the run clock and drop what arrived before."""
        self._t0 = time.monotonic()
        while not self._queue.empty():
            self._queue.get_nowait()

    def poll(self, t_s: float) -> list[PoseSample]:
        """What arrived since the last poll (``t_s`` is not needed: arrival is the stream's).

        Raises:
            ConfigError: the stream delivered a malformed line.
        """
        if isinstance(self.error, ConfigError):
            raise self.error
        out = []
        while True:
            try:
                out.append(self._queue.get_nowait())
            except queue.Empty:
                return out
