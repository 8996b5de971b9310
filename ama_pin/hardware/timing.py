"""Fixed-rate scheduling and loop-timing statistics (absolute deadlines on ``time.perf_counter``).

- :func:`wait_until` — sleep, then poll, until an absolute deadline;
- :class:`DeadlineGrid` — the deadlines t0 + k·P of a fixed-rate loop (no drift, no bursts);
- :class:`LoopTiming` — period error, jitter, deadline misses, round-trip latency;
- :func:`sched_fifo` — run the block under SCHED_FIFO (Linux real-time scheduling) if granted;
- :func:`process_tuning` — CPU affinity, a frozen garbage collector and locked memory for a block.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import logging
import math
import os
import time
from contextlib import contextmanager

import numpy as np

__all__ = ["wait_until", "DeadlineGrid", "LoopTiming", "sched_fifo", "process_tuning"]

log = logging.getLogger(__name__)


def wait_until(deadline_s: float, spin_s: float = 2e-4) -> float:
    """Sleep until ``deadline_s`` (perf_counter time) and return the wake-up time.

    Sleeps to ``spin_s`` before the deadline, then polls with ``time.sleep(0)`` (which yields the
    GIL so other threads — the emulator — keep running).
    """
    while True:
        now = time.perf_counter()
        remaining = deadline_s - now
        if remaining <= 0:
            return now
        time.sleep(remaining - spin_s if remaining > spin_s else 0)


def _percentiles_us(values: list[float]) -> dict:
    if not values:
        return {"n": 0, "median_us": None, "p99_us": None, "max_us": None}
    a = np.asarray(values) * 1e6
    return {"n": int(a.size), "median_us": float(np.median(a)), "p99_us": float(np.percentile(a, 99)),
            "max_us": float(a.max())}


class LoopTiming:
    """Collects period error, period jitter, deadline misses and round-trip latency.

    Args:
        period_s: control period [s].
        miss_tolerance_s: a cycle misses its deadline when its sample goes out later than this
            after the deadline [s].
    """

    def __init__(self, period_s: float, miss_tolerance_s: float):
        self.period_s = period_s
        self.miss_tolerance_s = miss_tolerance_s
        self.period_error_s: list[float] = []
        self.sample_times_s: list[float] = []
        self.latency_s: list[float] = []
        self.overruns = 0  # step() entered after its deadline (the controller took too long)

    def record_tick(self, deadline_s: float, actual_s: float) -> None:
        """One sample sent at ``actual_s`` for the deadline ``deadline_s``."""
        self.period_error_s.append(actual_s - deadline_s)
        self.sample_times_s.append(actual_s)

    def record_latency(self, latency_s: float) -> None:
        """One command → reply round trip [s]."""
        self.latency_s.append(latency_s)

    @property
    def deadline_misses(self) -> int:
        """Cycles whose sample went out more than the tolerance late."""
        return int(sum(e > self.miss_tolerance_s for e in self.period_error_s))

    def summary(self) -> dict:
        """JSON-able statistics."""
        n = len(self.period_error_s)
        periods = np.diff(self.sample_times_s) if n > 1 else np.zeros(0)
        jitter = np.abs(periods - self.period_s)
        return {
            "cycles": n,
            "control_period_s": self.period_s,
            "period_error": _percentiles_us(self.period_error_s),
            "period_jitter": {**_percentiles_us(list(jitter)),
                              "std_us": float(np.std(periods) * 1e6) if periods.size else None},
            "deadline_miss_tolerance_us": self.miss_tolerance_s * 1e6,
            "deadline_misses": self.deadline_misses,
            "deadline_misses_per_10k": (1e4 * self.deadline_misses / n) if n else None,
            "overruns": self.overruns,
            "round_trip_latency": _percentiles_us(self.latency_s),
        }


class DeadlineGrid:
    """The deadlines t0 + k·P of a fixed-rate loop.

    A deadline asked for after it passed is an overrun (counted in ``timing.overruns``); one
    more than half a period late skips to the next future slot of the grid (counted in
    :attr:`skipped`) instead of firing a burst of catch-up cycles.

    Args:
        period_s: control period P [s].
        timing: the statistics that count the overruns.
    """

    def __init__(self, period_s: float, timing: LoopTiming):
        self.period_s = period_s
        self.timing = timing
        self.t0_s = 0.0
        self.slot = 0
        self.skipped = 0

    def start(self, t0_s: float) -> None:
        """Put the grid's origin at ``t0_s`` (``perf_counter`` time) [s]."""
        self.t0_s, self.slot = t0_s, 0

    def next(self, now_s: float | None = None) -> float:
        """The next deadline on the grid, seen at ``now_s`` (default: now) [s]."""
        period = self.period_s
        self.slot += 1
        deadline = self.t0_s + self.slot * period
        now = time.perf_counter() if now_s is None else now_s
        if now > deadline:
            self.timing.overruns += 1
            if now > deadline + 0.5 * period:
                skip = int(math.ceil((now - deadline) / period - 0.5))
                self.slot += skip
                self.skipped += skip
                deadline += skip * period
        return deadline


@contextmanager
def sched_fifo(priority: int | None):
    """Run the block (and threads started in it) under SCHED_FIFO at ``priority`` (1–99).

    Yields whether it was granted: without root or CAP_SYS_NICE (or off Linux, or with
    ``priority`` None) a warning is logged and the block runs at normal priority. The previous
    policy is restored at the end (a failure to restore is logged, never raised).
    """
    if priority is None or not hasattr(os, "sched_setscheduler"):
        yield False
        return
    try:
        old = (os.sched_getscheduler(0), os.sched_getparam(0))
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as exc:
        log.warning("SCHED_FIFO %d refused (%s): running at normal priority", priority, exc)
        yield False
        return
    try:
        yield True
    finally:
        try:
            os.sched_setscheduler(0, *old)
        except OSError as exc:
            log.error("could not restore the scheduling policy: %s", exc)


_MCL_CURRENT, _MCL_FUTURE = 1, 2


def _libc():
    name = ctypes.util.find_library("c")
    return ctypes.CDLL(name, use_errno=True) if name else None


@contextmanager
def process_tuning(cpu_affinity=(), gc_freeze: bool = False, mlock: bool = False):
    """Run the block pinned to ``cpu_affinity`` (CPU numbers; empty = unchanged), with the cyclic
    garbage collector collected, frozen and disabled (``gc_freeze``: no collector pause inside a
    cycle), and with the process's memory locked (``mlock``: ``mlockall``, no page faults).

    Yields what was granted, e.g. ``{"cpu_affinity": [3], "gc_frozen": True, "mlocked": False}``;
    a refusal (no permission, no such CPU) is a warning, never an error. Everything is restored at
    the end.
    """
    granted = {"cpu_affinity": None, "gc_frozen": False, "mlocked": False}
    old_affinity = None
    if cpu_affinity and hasattr(os, "sched_setaffinity"):
        try:
            old_affinity = os.sched_getaffinity(0)
            os.sched_setaffinity(0, set(cpu_affinity))
            granted["cpu_affinity"] = sorted(cpu_affinity)
        except (OSError, ValueError) as exc:
            log.warning("CPU affinity %s refused (%s): running on any CPU", list(cpu_affinity), exc)
            old_affinity = None
    was_enabled = gc.isenabled()
    if gc_freeze:
        gc.collect()
        gc.freeze()
        gc.disable()
        granted["gc_frozen"] = True
    libc = _libc() if mlock else None
    if mlock:
        if libc is not None and libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) == 0:
            granted["mlocked"] = True
        else:
            err = ctypes.get_errno() if libc is not None else 0
            log.warning("mlockall refused (%s): memory not locked (needs CAP_IPC_LOCK or "
                        "ulimit -l unlimited)", os.strerror(err) if err else "no libc")
    try:
        yield granted
    finally:
        if granted["mlocked"]:
            libc.munlockall()
        if gc_freeze:
            gc.unfreeze()
            if was_enabled:
                gc.enable()
        if old_affinity is not None:
            try:
                os.sched_setaffinity(0, old_affinity)
            except OSError as exc:
                log.error("could not restore the CPU affinity: %s", exc)
