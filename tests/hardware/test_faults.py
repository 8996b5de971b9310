"""Fault injection on the virtual bus: every fault ends in a safe stop within 2 control periods
(after the fault is detectable), with a clear reason, no torque beyond the joint limit (5 N·m,
below the codec range) in any frame sent, and the zero-torque + disable frames last. The stop-time
budget is wall-clock: each fault test runs under ``kit.retry`` (repeated only when the shared
machine starved the run, docs/hardware.md)."""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest

from ama_pin.core.errors import ConfigError, SafetyStop
from ama_pin.hardware import mit_codec as mc
from ama_pin.hardware.can_backend import CanBackend
from ama_pin.hardware.emulator import EmulatorFault, MotorEmulator
from ama_pin.hardware.factory import make_can_backend
from ama_pin.control.guard import QpFailureGuard
from ama_pin.core.protocols import ControlOutput
from ama_pin.hardware.motors import load_motors

PERIOD_S = 0.01
pytestmark = pytest.mark.usefixtures("motor_model")  # our emulator and the open-firmware model
FAULT_AFTER_S = 0.15
STALE_PERIODS = 2.0
STOP_TIMES: dict[str, float] = {}


def assert_safe_stop(kit, run, reason: str, onset_wall_s: float, detect_periods: float = 0.0,
                     label: str = "") -> float:
    """The run failed for ``reason``; frames within limits; zero + disable last; stop in time.

    Returns the time from the fault's onset to the first disable frame of the last motor to get
    one [s] (a motor that does not confirm gets more, until the stop's deadline).
    """
    frames = kit.assert_frames_safe(run, reason)
    first_disable: dict = {}
    for f, kind, _ in frames:
        if kind == "disable":
            first_disable.setdefault(f.arbitration_id, f.timestamp)
        elif kind == "command":
            first_disable.clear()   # only the disables after the last command count
    t_stop = max(first_disable.values()) - onset_wall_s
    budget = (detect_periods + 2.0) * run.period_s
    STOP_TIMES[label or reason] = t_stop
    print(f"\n[{label or reason}] stop {t_stop * 1e3:.1f} ms after onset (budget "
          f"{budget * 1e3:.0f} ms), {len(frames)} host frames; reason: {run.error}")
    assert 0 <= t_stop <= budget, f"safe stop took {t_stop * 1e3:.1f} ms > {budget * 1e3:.0f} ms"
    assert run.backend.stopped
    return t_stop


def _run_fault(kit, motors_file, fault: EmulatorFault, **kw):
    path, channel = motors_file(**kw)
    run = kit.run_over_can(path, channel, faults=(fault,), duration_s=0.5, period_s=PERIOD_S)
    assert run.emulator.fault_onset_wall_s, "the fault never acted"
    return run, run.emulator.fault_onset_wall_s[0]


def test_commands_above_the_joint_limit_go_out_clamped(kit, motors_file):
    """A controller asking ±8 N·m (inside the codec's ±10 N·m and the loop's 10 N·m, above the
    joints' 5 N·m): every sniffed command frame decodes to |τ| ≤ 5 N·m, some sit on it, and the
    run completes (the motors apply what was sent, which the backend expects)."""

    class Pushy(kit.PDGravity):
        def step(self, k, meas):
            return ControlOutput(tau_nm=np.array([8.0, -8.0, 8.0]) * (-1) ** (k // 10))

    def check():
        path, channel = motors_file()
        run = kit.run_over_can(path, channel, controller=Pushy(), duration_s=0.3, period_s=PERIOD_S)
        taus = [cmd.torque_nm for _, kind, cmd in kit.decoded_host_commands(run) if kind == "command"]
        lim = kit.JOINT_LIMIT_NM
        assert taus and max(abs(t) for t in taus) <= lim + 20 / 4095
        assert sum(abs(abs(t) - lim) < 20 / 4095 for t in taus) >= 3
        # the clamped command is what the backend expects the motor to apply: the run completes
        # (no false "does not follow the command" stop), the clamps counted
        assert run.error is None, repr(run.error)
        assert len(run.log) == len(kit.sine_reference(0.3, PERIOD_S).t_s)
        assert run.backend.torque_clamps >= 2 * len(run.log)  # 3 joints, nearly every step

    kit.retry(check)


def test_healthy_run_completes_and_disables_last(kit, motors_file):
    """Without faults the PD+gravity run completes, follows the same run on the simulated plant
    within 30 mrad (measured: 1–14 mrad, the bus's latency, the codec's steps and the shared
    machine's timing; a reply credited to another joint is ≥ 0.4 rad off: the start poses differ
    by that), and still
    ends with zero + disable."""
    path, channel = motors_file()
    sim = kit.sim_run(0.5, PERIOD_S)

    def check():
        run = kit.run_over_can(path, channel, duration_s=0.5, period_s=PERIOD_S)
        assert run.error is None, repr(run.error)
        assert np.all(np.isfinite(run.log.q_meas_rad))
        frames = kit.decoded_host_commands(run)
        n = len(run.config.motors)
        assert [k for _, k, _ in frames[-n:]] == ["disable"] * n
        kinds = [k for _, k, _ in frames]
        assert kinds.count("enable") == n and "zero" not in kinds  # no SET_ZERO, before or after
        stats = run.log.backend_stats
        assert stats["cycles"] == len(run.log)
        assert stats["deadline_misses_per_10k"] == pytest.approx(
            1e4 * stats["deadline_misses"] / stats["cycles"])
        gap = np.abs(run.log.q_meas_rad - sim.q_meas_rad[:len(run.log)])
        print(f"\nmax |q_can − q_sim| per joint {np.round(gap.max(0), 4)} rad")
        assert np.max(gap) < 0.03

    kit.retry(check)  # repeated only when the shared machine starved the run


STALE_CASES = [
    ("silent", dict(kind="silent", joint=2), r"joint 2 .*no valid reply"),
    ("late", dict(kind="late", joint=2, latency_s=0.05), r"joint 2 .*no valid reply"),
]


@pytest.mark.parametrize("label,fault,reason", STALE_CASES, ids=[c[0] for c in STALE_CASES])
def test_stale_motor_stops(kit, motors_file, label, fault, reason):
    """A silent motor, or one whose replies come 5 periods late, stops the run once stale."""
    def check():
        run, onset = _run_fault(kit, motors_file, EmulatorFault(after_s=FAULT_AFTER_S, **fault))
        assert isinstance(run.error, SafetyStop)
        assert_safe_stop(kit, run, reason, onset, detect_periods=STALE_PERIODS, label=label)

    kit.retry(check)


IMMEDIATE_CASES = [
    ("corrupt", dict(kind="corrupt", joint=1), r"joint 1 .*(beyond its limits|implausible)"),
    ("truncated", dict(kind="truncate", joint=3), r"joint 3 .*malformed reply"),
    ("duplicated", dict(kind="duplicate", joint=1), r"joint 1 .*answered more often than it was asked"),
    ("wrong_id", dict(kind="wrong_id", joint=2), r"wrong id"),
    ("over_current", dict(kind="status", joint=1, status=0xA), r"joint 1 .*over_current"),
    ("over_temperature", dict(kind="status", joint=2, status=0xB), r"mos_over_temperature"),
    ("lost_comms", dict(kind="status", joint=3, status=0xD), r"joint 3 .*lost_communication"),
    ("hot_motor", dict(kind="hot", joint=3, temperature_c=95.0), r"joint 3 .*temperature 95"),
]


@pytest.mark.parametrize("label,fault,reason", IMMEDIATE_CASES, ids=[c[0] for c in IMMEDIATE_CASES])
def test_bad_reply_stops(kit, motors_file, label, fault, reason):
    """Corrupted, truncated, duplicated, wrong-id, fault-status and hot replies stop the run."""
    def check():
        run, onset = _run_fault(kit, motors_file, EmulatorFault(after_s=FAULT_AFTER_S, **fault))
        assert isinstance(run.error, SafetyStop)
        assert_safe_stop(kit, run, reason, onset, label=label)

    kit.retry(check)


def test_joint_beyond_position_limit_stops(kit, motors_file):
    """Joint 3 driven past a 0.7 rad limit (reference up to 0.8 rad) stops at the crossing."""
    path, channel = motors_file(motors={3: {"position_limits_rad": [0.3, 0.7]}})
    def check():
        run = kit.run_over_can(path, channel, duration_s=0.5, period_s=PERIOD_S)
        m3 = run.config.motors[2]
        crossings = [f.timestamp for f in run.reply_frames() if f.arbitration_id == m3.reply_id
                     and mc.decode_reply(bytes(f.data), m3.ranges, "damiao").position_rad > 0.7]
        assert crossings, "the joint never crossed its limit"
        assert_safe_stop(kit, run, r"joint 3 .*beyond its limits", crossings[0],
                         label="position_limit")

    kit.retry(check)


CONTROLLER_CASES = [
    ("qp_failure", dict(qp_fail=True), r"QP failed 3 control steps in a row", 3.0),
    ("exception", dict(error=ZeroDivisionError("boom in control step")),
     r"ZeroDivisionError: boom in control step", 0.0),
    ("ctrl_c", dict(error=KeyboardInterrupt()), r"interrupted", 0.0),
]


@pytest.mark.parametrize("label,misbehave,reason,detect", CONTROLLER_CASES,
                         ids=[c[0] for c in CONTROLLER_CASES])
def test_controller_fault_stops(kit, motors_file, label, misbehave, reason, detect):
    """A failing QP (3 in a row), an exception in the control step and Ctrl-C stop the arm."""
    path, channel = motors_file()

    def make():
        inner = kit.Misbehaving(15, **misbehave)
        return QpFailureGuard(inner, max_consecutive=3) if label == "qp_failure" else inner

    def check():
        run = kit.run_over_can(path, channel, controller=make, duration_s=0.5, period_s=PERIOD_S)
        controller = run.extra["controller"]
        inner = getattr(controller, "controller", controller)
        assert_safe_stop(kit, run, reason, inner.onset_wall_s, detect_periods=detect, label=label)

    kit.retry(check)


def test_sigterm_stops(kit, motors_file):
    """SIGTERM during the run is turned into a safe stop (the process does not die mid-stream)."""

    class Sigterm(kit.Misbehaving):
        def step(self, k, meas):
            if k == self.at_step:
                self.onset_wall_s = time.time()
                os.kill(os.getpid(), signal.SIGTERM)
            return kit.PDGravity.step(self, k, meas)

    path, channel = motors_file()
    before = signal.getsignal(signal.SIGTERM)

    def check():
        run = kit.run_over_can(path, channel, controller=lambda: Sigterm(15), duration_s=0.5,
                               period_s=PERIOD_S)
        assert_safe_stop(kit, run, r"interrupted", run.extra["controller"].onset_wall_s,
                         label="sigterm")
        assert signal.getsignal(signal.SIGTERM) is before  # the handler is restored

    kit.retry(check)


def test_not_at_start_pose_never_enables(kit, motors_file):
    """An arm 0.3 rad away from the start pose: SafetyStop at configure, no enable frame sent."""
    path, channel = motors_file()
    cfg = load_motors(path)
    sniffer = kit.Sniffer(channel)
    with MotorEmulator(cfg, channel=channel) as emulator:
        emulator.plant.reset(kit.Q0)
        backend = CanBackend(cfg, PERIOD_S)
        with pytest.raises(SafetyStop, match="move the arm to the start pose"):
            backend.start(kit.Q0 + np.array([0.0, 0.3, 0.0]), np.zeros(3))
        time.sleep(0.01)
    sniffer.close()
    kinds = [mc.special_frame_kind(f.data) for f in sniffer.frames if f.arbitration_id in (1, 2, 3)]
    assert "enable" not in kinds and kinds[-3:] == ["disable"] * 3


def test_missing_motor_at_configure(kit, motors_file):
    """No motor on the bus: configure names the joint that did not answer; nothing enabled."""
    path, channel = motors_file()
    with pytest.raises(SafetyStop, match=r"joint 1 \(shoulder_yaw\) did not answer"):
        CanBackend(load_motors(path), PERIOD_S).start(kit.Q0, np.zeros(3))


@pytest.mark.parametrize("motor,match", [
    ({3: {"can_id": 0x01}}, "duplicate can_id"),
    ({1: {"torque_limit_nm": 10.5}}, "torque range"),
])
def test_bad_motors_file_rejected_before_bus_opens(motors_file, motor, match):
    """Duplicate ids or a torque limit above range → ConfigError and no bus on the channel."""
    from can.interfaces import virtual

    path, channel = motors_file(motors=motor)
    with pytest.raises(ConfigError, match=match):
        make_can_backend(path, "virtual", channel, PERIOD_S, emulate=True, plant=object())
    assert channel not in virtual.channels


def test_katz_arm_behind_the_open_firmware_completes(kit, motors_file, motor_model):
    """Three AK80-6 on the Katz firmware (7-byte replies with the bus voltage in D6, answered
    before the command is parsed, all on master id 0): the PD+gravity run completes and follows
    the same run on the simulated plant within 30 mrad (as the healthy Damiao run)."""
    if motor_model != "open":
        pytest.skip("our emulator sends the 8-byte CubeMars reply (covered by the other tests)")
    # Katz firmware: no watchdog register the host can write (its CAN timeout is set by hand)
    path, channel = motors_file(safety={"allow_no_motor_watchdog": True},
                                motors={j: {"profile": "AK80-6", "reply_id": 0x00}
                                        for j in (1, 2, 3)})
    sim = kit.sim_run(0.5, PERIOD_S)

    def check():
        run = kit.run_over_can(path, channel, duration_s=0.5, period_s=PERIOD_S)
        assert run.error is None, repr(run.error)
        lengths = {len(f.data) for f in run.reply_frames()}
        assert lengths == {7}
        gap = np.abs(run.log.q_meas_rad - sim.q_meas_rad[:len(run.log)])
        print(f"\nKatz arm: max |q_can − q_sim| per joint {np.round(gap.max(0), 4)} rad")
        assert np.max(gap) < 0.03

    kit.retry(check)
