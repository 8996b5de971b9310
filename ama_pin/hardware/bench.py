"""Loop-timing benchmark: the CAN backend's fixed-rate loop over the virtual bus with the emulator.

What is measured is the host side — scheduling (absolute deadlines, sleep + short spin), two
transactions per cycle, routing and checks — with the emulated motors answering from a thread of
the same process. On a shared machine the numbers include the other processes' load (reported);
on the Raspberry Pi with socketcan the motors answer from their own firmware.
"""

from __future__ import annotations

import itertools
import os
import time

import numpy as np

from ama_pin.hardware.can_backend import CanBackend
from ama_pin.hardware.emulator import MotorEmulator
from ama_pin.hardware.motors import load_motors

DEFAULT_CYCLES = {100: 2000, 500: 5000}
QUICK_CYCLES = 200
_channels = itertools.count()


def _one_rate(rate_hz: float, n_cycles: int, motors_path, with_plant: bool) -> dict:
    config = load_motors(motors_path)
    channel = f"bench-{os.getpid()}-{next(_channels)}"
    plant = None
    if with_plant:
        from ama_pin.model.robot import load_arm
        from ama_pin.sim.plant import Plant

        plant = Plant(load_arm())
    q0 = np.array([0.0, -0.4, 0.6])
    emulator = MotorEmulator(config, plant, channel=channel, interface="virtual")
    backend = CanBackend(config, 1.0 / rate_hz, interface="virtual", channel=channel,
                         emulator=emulator, install_sigterm=False)
    tau = plant.holding_torque(q0) if plant is not None else np.zeros(3)
    load_before = os.getloadavg()[0]
    t0 = time.perf_counter()
    backend.start(q0, tau)
    status = "completed"
    try:
        for _ in range(n_cycles):
            backend.step(tau)
    except Exception as exc:  # a safety stop under load is a result to report, not a crash
        status = f"stopped: {exc}"
    finally:
        backend.stop("benchmark done")
    wall = time.perf_counter() - t0
    stats = backend.stats()
    return {
        "rate_hz": rate_hz, "cycles_requested": n_cycles, "cycles": stats["cycles"],
        "status": status, "wall_s": wall, "plant": "pinocchio" if with_plant else "static",
        "period_error_median_us": stats["period_error"]["median_us"],
        "period_error_p99_us": stats["period_error"]["p99_us"],
        "period_error_max_us": stats["period_error"]["max_us"],
        "period_jitter_std_us": stats["period_jitter"]["std_us"],
        "period_jitter_p99_us": stats["period_jitter"]["p99_us"],
        "deadline_miss_tolerance_us": stats["deadline_miss_tolerance_us"],
        "deadline_misses": stats["deadline_misses"],
        "deadline_misses_per_10k": stats["deadline_misses_per_10k"],
        "skipped_deadlines": stats["skipped_deadlines"],
        "round_trip_latency_median_us": stats["round_trip_latency"]["median_us"],
        "round_trip_latency_p99_us": stats["round_trip_latency"]["p99_us"],
        "missed_replies": stats["missed_replies"], "late_replies": stats["late_replies"],
        "frames_sent": stats["frames_sent"],
        "load_average_1min": [load_before, os.getloadavg()[0]],
    }


def benchmark_loop(rate_hz: float | None = None, n_cycles: int | None = None, quick: bool = False,
                   motors_path=None, with_plant: bool = False) -> dict:
    """Loop timing over the virtual bus against the emulator.

    Args:
        rate_hz: one control rate [Hz]; default both 100 Hz and 500 Hz.
        n_cycles: cycles per rate (default 2000 at 100 Hz, 5000 at 500 Hz; 200 with ``quick``).
        quick: a smoke run.
        motors_path: motors file (default ``urdf/motors.toml``; the bus is always virtual here).
        with_plant: drive the emulator with the Pinocchio plant instead of a static arm.

    Returns:
        JSON-able: per rate the median / p99 / max period error [µs] (sample sent − deadline),
        period jitter, deadline misses (sample later than 5 % of a period) per 10,000 cycles,
        skipped deadlines, round-trip latency [µs], and the machine's load average.
    """
    rates = [rate_hz] if rate_hz is not None else [100, 500]
    out = {"cpu_count": os.cpu_count(), "note": "virtual bus + in-process emulator thread; "
           "shared machine: numbers include other processes' load"}
    for rate in rates:
        n = n_cycles or (QUICK_CYCLES if quick else DEFAULT_CYCLES.get(int(rate), 2000))
        out[f"{rate:g}hz"] = _one_rate(rate, n, motors_path, with_plant)
    return out
