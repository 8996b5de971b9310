"""Fixed-rate scheduling and loop-timing statistics (absolute deadlines on ``time.perf_counter``)."""

from __future__ import annotations

import time

import numpy as np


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
