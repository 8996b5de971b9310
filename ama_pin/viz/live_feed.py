"""The control loop's feed to the live viewer: a non-blocking pipe of fixed-size records.

The loop's side (:class:`FeedWriter`) writes one record per control step with ``os.write`` on a
pipe opened ``O_NONBLOCK``. A record is smaller than ``PIPE_BUF``, so a write is atomic: the whole
record goes in or, when the pipe is full (the viewer lags), nothing does and the record is
dropped and counted — the loop never waits on the viewer. The pipe's buffer is the bounded queue
(64 KiB on Linux: about 680 records, 6.8 s at 100 Hz).

The viewer's side (:class:`FeedReader`) reads whatever is there and splits it into records.

Record (``RECORD_FLOATS`` float64): ``kind, k, t_s, q_rad (3), wrist_m (3), tau_sent_nm (3)``;
kind 1 is a control step (the log's row k: the angles shown are the true ones when the backend
reports them, else the measured ones; the wrist is NaN when the backend reports none), kind 2
the end of the run (k = steps run, t_s = 0 completed / 1 stopped).
"""

from __future__ import annotations

import os
import select
from dataclasses import dataclass

import numpy as np

__all__ = ["RECORD_FLOATS", "RECORD_BYTES", "KIND_STEP", "KIND_END", "FeedWriter", "FeedReader",
           "Records"]

KIND_STEP = 1.0
KIND_END = 2.0
RECORD_FLOATS = 12
RECORD_BYTES = 8 * RECORD_FLOATS
assert RECORD_BYTES <= select.PIPE_BUF  # atomic writes


class FeedWriter:
    """The loop's end of the feed (``os.write`` on a non-blocking pipe; drops when full).

    Args:
        fd: the pipe's write end (set non-blocking here; closed by :meth:`close`).
    """

    def __init__(self, fd: int):
        os.set_blocking(fd, False)
        self.fd: int | None = fd
        self.sent = 0
        self.dropped = 0
        self._buf = np.zeros(RECORD_FLOATS)
        self._buf[0] = KIND_STEP

    def __call__(self, k: int, meas, tau_sent_nm) -> None:
        """The loop's observer: one record for step ``k`` (never blocks, never raises on a
        full or closed pipe)."""
        truth = meas.truth
        buf = self._buf
        buf[1], buf[2] = k, meas.t_s
        buf[3:6] = truth.get("q_rad", meas.q_rad)
        wrist = truth.get("wrist_m")
        buf[6:9] = np.nan if wrist is None else wrist
        buf[9:12] = tau_sent_nm
        self._write(buf.tobytes())

    def end(self, n_steps: int, completed: bool) -> None:
        """The end-of-run record."""
        record = np.zeros(RECORD_FLOATS)
        record[:3] = KIND_END, n_steps, 0.0 if completed else 1.0
        self._write(record.tobytes())

    def _write(self, data: bytes) -> None:
        if self.fd is None:
            self.dropped += 1
            return
        try:
            os.write(self.fd, data)
            self.sent += 1
        except (BlockingIOError, BrokenPipeError):  # full: drop; reader gone: drop
            self.dropped += 1

    def close(self) -> None:
        """Close the write end (the reader then sees the end of the file); idempotent."""
        if self.fd is not None:
            fd, self.fd = self.fd, None
            os.close(fd)


@dataclass
class Records:
    """Step records read from the feed (arrays over the n records read, oldest first)."""

    k: np.ndarray
    t_s: np.ndarray
    q_rad: np.ndarray
    wrist_m: np.ndarray
    tau_sent_nm: np.ndarray

    def __len__(self) -> int:
        return len(self.k)


class FeedReader:
    """The viewer's end of the feed.

    Args:
        fd: the pipe's read end (set non-blocking here).
    """

    def __init__(self, fd: int):
        os.set_blocking(fd, False)
        self.fd = fd
        self._partial = b""
        self.closed = False  # the writer closed its end (or died)
        self.end: tuple[int, bool] | None = None  # (steps, completed) once the end record came

    def wait(self, timeout_s: float) -> None:
        """Block until there is something to read or ``timeout_s`` [s] passed."""
        if not self.closed:
            select.select([self.fd], [], [], max(0.0, timeout_s))

    def read(self) -> Records:
        """Every complete step record available now."""
        chunks = [self._partial]
        while not self.closed:
            try:
                data = os.read(self.fd, 1 << 16)
            except BlockingIOError:
                break
            if not data:
                self.closed = True
                break
            chunks.append(data)
        data = b"".join(chunks)
        n = len(data) // RECORD_BYTES
        self._partial = data[n * RECORD_BYTES:]
        rows = np.frombuffer(data[:n * RECORD_BYTES], dtype=np.float64).reshape(n, RECORD_FLOATS)
        ends = rows[rows[:, 0] == KIND_END]
        if len(ends):
            self.end = (int(ends[-1, 1]), bool(ends[-1, 2] == 0.0))
        steps = rows[rows[:, 0] == KIND_STEP]
        return Records(steps[:, 1].astype(int), steps[:, 2], steps[:, 3:6], steps[:, 6:9],
                       steps[:, 9:12])
