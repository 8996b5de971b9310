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
from dataclasses import replace

import numpy as np

from ama_pin.core.errors import RunFailed
from ama_pin.core.protocols import Backend, Measurement
from ama_pin.core.rms import rms
from ama_pin.hardware import mit_codec as mc
from ama_pin.hardware.can_backend import CanBackend
from ama_pin.hardware.emulator import MotorEmulator
from ama_pin.hardware.factory import make_can_backend
from ama_pin.hardware.motors import load_motors
from ama_pin.model.robot import load_arm
from ama_pin.experiment.setup import make_plant, make_sim_backend
from ama_pin.experiment.assemble import run_scenario
from ama_pin.experiment.scenario import load_scenario
from ama_pin.sim.plant import Plant

DEFAULT_CYCLES = {100: 2000, 500: 5000}
QUICK_CYCLES = 200
BENCH_STALE_PERIODS = 50.0  # timing is measured, not fault detection: run through stalls
_channels = itertools.count()


def _one_rate(rate_hz: float, n_cycles: int, motors_path, with_plant: bool,
              realtime_priority: int | None, arm=None) -> dict:
    config = load_motors(motors_path)
    channel = f"bench-{os.getpid()}-{next(_channels)}"
    plant = None
    if with_plant:

        plant = Plant(arm or load_arm())
    q0 = np.array([0.0, -0.4, 0.6])
    emulator = MotorEmulator(config, plant, channel=channel, interface="virtual")
    backend = CanBackend(config, 1.0 / rate_hz, interface="virtual", channel=channel,
                         emulator=emulator, install_sigterm=False,
                         stale_after_periods=BENCH_STALE_PERIODS,
                         realtime_priority=realtime_priority)
    tau = plant.holding_torque(q0) if plant is not None else np.zeros(3)
    load_before = os.getloadavg()[0]
    t0 = time.perf_counter()
    backend.start(q0, tau)
    status = "completed"
    try:
        for _ in range(n_cycles):
            backend.step(tau)
    except RunFailed as exc:  # a safety stop under load is a result to report, not a crash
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
        "transactions_per_cycle": backend.transactions_per_cycle,
        "stale_after_periods": BENCH_STALE_PERIODS,
        "realtime_priority": realtime_priority, "sched_fifo": backend.realtime,
        "load_average_1min": [load_before, os.getloadavg()[0]],
    }


def benchmark_loop(rate_hz: float | None = None, n_cycles: int | None = None, quick: bool = False,
                   motors_path=None, with_plant: bool = False,
                   realtime_priority: int | None = None, arm=None) -> dict:
    """Loop timing over the virtual bus against the emulator.

    Args:
        rate_hz: one control rate [Hz]; default both 100 Hz and 500 Hz.
        n_cycles: cycles per rate (default 2000 at 100 Hz, 5000 at 500 Hz; 200 with ``quick``).
        quick: a smoke run.
        motors_path: motors file (default ``urdf/motors.toml``; the bus is always virtual here).
        arm: the arm the emulator's plant is (``with_plant``; default: the package's).
        with_plant: drive the emulator with the Pinocchio plant instead of a static arm.
        realtime_priority: run the loop (and the emulator thread) under SCHED_FIFO (root only).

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
        out[f"{rate:g}hz"] = _one_rate(rate, n, motors_path, with_plant, realtime_priority, arm)
    return out


class _CodecRoundTrip(Backend):
    """A simulated backend whose torques and measurements pass through the MIT codec: the
    protocol's quantisation alone, without the bus timing."""

    def __init__(self, inner, config):
        self.inner, self.config = inner, config
        self.name = "sim+codec"
        self.control_period_s = inner.control_period_s
        self.motors, self.limits_source = config.motors, config.source or ""

    def _quantise_meas(self, meas):

        q, dq = np.array(meas.q_rad, float), np.array(meas.dq_rad_s, float)
        for i, m in enumerate(self.config.motors):
            r = mc.MitReply(m.can_id, m.joint_to_motor_position(q[i]),
                            m.direction * m.gear_ratio * dq[i], 0.0, status=1)
            back = mc.decode_reply(mc.encode_reply(r, m.ranges, m.protocol), m.ranges, m.protocol)
            q[i], dq[i], _ = m.motor_to_joint(back.position_rad, back.velocity_rad_s, 0.0)
        return Measurement(meas.t_s, q, dq, meas.tau_nm, meas.truth)

    def start(self, q_start_rad, tau_hold_nm):
        return self._quantise_meas(self.inner.start(q_start_rad, tau_hold_nm))

    def step(self, tau_nm):

        tau = np.array(tau_nm, float)
        for i, m in enumerate(self.config.motors):
            limit = m.torque_limit_nm / m.gear_ratio
            cmd = mc.MitCommand(torque_nm=float(np.clip(m.joint_to_motor_torque(tau[i]), -limit, limit)))
            back = mc.decode_command(mc.encode_command(cmd, m.ranges), m.ranges)
            tau[i] = m.motor_to_joint_torque(back.torque_nm)
        return self._quantise_meas(self.inner.step(tau))

    def stop(self, reason):
        self.inner.stop(reason)

    def stats(self):
        return self.inner.stats()


def compare_sim_can(scenario: str = "standard", controller: str = "mpc", seed: int = 0,
                    duration_s: float | None = None, watchdog_s: float = 0.1,
                    motors_path=None, realtime_priority: int | None = None) -> dict:
    """The same scenario on the simulated backend and over CAN (virtual bus + emulator).

    Both runs use the scenario's plant (payload, friction, wind, drone motion) built from the same
    seed; over CAN the emulator integrates it in wall-clock time, adds the scenario's encoder
    noise (another draw of it) and every torque and state goes
    through the MIT codec (12-bit torque, 16-bit position, 12-bit velocity). A third run passes
    the simulated backend's torques and measurements through the codec only (quantisation without
    bus timing), to separate the two effects. Returns the metric sets, their differences and the CAN loop's timing (or, if the CAN run was stopped — e.g. the
    emulated motors' watchdog after a host stall of ``watchdog_s`` — why and when).
    """

    scen = load_scenario(scenario)
    if duration_s is not None:
        scen = replace(scen, reference=replace(scen.reference, duration_s=duration_s))
    sim = run_scenario(scen, controller, seed)

    plant_q = make_plant(scen, seed)
    codec = run_scenario(scen, controller, seed, plant=plant_q, backend=_CodecRoundTrip(
        make_sim_backend(scen, plant_q, seed), load_motors(motors_path)))
    plant = make_plant(scen, seed)
    channel = f"compare-{os.getpid()}-{next(_channels)}"
    backend = make_can_backend(motors_path, "virtual", channel, scen.control_period_s, emulate=True,
                               plant=plant, install_sigterm=False, watchdog_s=watchdog_s,
                               encoder_noise=(scen.noise.q_sigma_rad, scen.noise.dq_sigma_rad_s),
                               seed=seed,
                               stale_after_periods=BENCH_STALE_PERIODS,
                               realtime_priority=realtime_priority)
    try:
        can_run = run_scenario(scen, controller, seed, backend=backend, plant=plant)
    except RunFailed as exc:
        return {"scenario": scen.name, "controller": controller, "seed": seed,
                "sim": {k: v for k, v in sim.metrics.items() if isinstance(v, (int, float))},
                "can": None, "can_stopped": str(exc), "can_steps": len(exc.log),
                "can_timing": backend.stats()}
    keys = [k for k, v in sim.metrics.items() if isinstance(v, (int, float)) and not
            isinstance(v, bool) and k in can_run.metrics]
    q_diff = can_run.log.q_true_rad - sim.log.q_true_rad[:len(can_run.log)]
    q_diff_codec = codec.log.q_true_rad - sim.log.q_true_rad
    return {
        "scenario": scen.name, "controller": controller, "seed": seed,
        "sim": {k: sim.metrics[k] for k in keys},
        "can": {k: can_run.metrics[k] for k in keys},
        "sim_codec": {k: codec.metrics[k] for k in keys},
        "rms_cartesian_mm": {"sim": sim.metrics["rms_cartesian_m"] * 1e3,
                             "sim_codec": codec.metrics["rms_cartesian_m"] * 1e3,
                             "can": can_run.metrics["rms_cartesian_m"] * 1e3},
        "joint_trajectory_difference_rad": {
            "can_vs_sim": {"rms": rms(q_diff),
                           "max": float(np.max(np.abs(q_diff)))},
            "codec_only_vs_sim": {"rms": rms(q_diff_codec),
                                  "max": float(np.max(np.abs(q_diff_codec)))}},
        "quantisation": {"torque_step_nm": 20 / 4095, "position_step_rad": 25 / 65535,
                         "velocity_step_rad_s": 60 / 4095},
        "can_timing": {k: backend.stats()[k] for k in ("sched_fifo", "period_error",
                                                        "deadline_misses_per_10k",
                                                        "skipped_deadlines", "missed_replies",
                                                        "round_trip_latency")},
    }
