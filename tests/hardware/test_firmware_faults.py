"""Faults that real firmware shows and the idealised emulator did not: a motor watchdog that is
off unless written, a wrong control mode, a range register that differs, an id that aliases the
status nibble, a wrapped velocity, a bus that refuses the disable frames, a bus-off. Each run
ends disabled (zero + disable frames last, retried if refused), with no torque over the limit in
any frame, a RunFailed (exit 1) and an MCAP log on disk that mcap's own reader opens.

Like tests/hardware/test_faults.py, a run the shared machine starved is repeated
(``kit.retry``); the assertions count frames and cycles, not wall-clock budgets.
"""

from __future__ import annotations

import json
import re
import time
from types import SimpleNamespace

import numpy as np
import pytest

from ama_pin.core.errors import SafetyStop
from ama_pin.hardware import damiao_registers as dr
from ama_pin.hardware import mit_codec as mc
from ama_pin.hardware.emulator import EmulatorFault
from ama_pin.model.robot import load_arm
from ama_pin.records.mcap_log import write_run_mcap

PERIOD_S = 0.01
pytestmark = pytest.mark.usefixtures("motor_model")  # our emulator and the open-firmware model


def write_log(run, tmp_path):
    """The run's MCAP log as the CLI writes it (steps up to the stop, frames, reason)."""
    log = run.log
    result = SimpleNamespace(scenario=SimpleNamespace(name="fault-test", control_period_s=PERIOD_S),
                             controller="pd+gravity", seed=0, reference=run.extra["reference"],
                             arm=load_arm(), log=log,
                             metrics={"n_steps": len(log), "status": log.status})
    return write_run_mcap(tmp_path / "run.mcap", result, run.backend.frame_records())


def read_log(path):
    """(topics → messages, status message) read with mcap's reader, not with our writer."""
    from mcap.reader import make_reader

    topics, status = {}, None
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            topics.setdefault(channel.topic, []).append(json.loads(message.data))
            if channel.topic == "/ama/run/status":
                status = json.loads(message.data)
    return topics, status


def assert_ended_safely(kit, run, reason: str, tmp_path, enabled: bool = True):
    """RunFailed for ``reason``; every torque frame within the limit; zero + disable last;
    enabled at most once; the backend stopped; a readable MCAP log with the stop reason."""
    frames = kit.assert_frames_safe(run, reason, pure_torque=False, enabled=enabled)
    assert run.backend.stopped
    path = write_log(run, tmp_path)
    topics, status = read_log(path)
    assert status["status"] == "stopped" and status["completed"] is False
    assert re.search(reason, status["reason"])
    assert len(topics.get("/ama/joint_states", [])) == len(run.log)
    sent = [m for m in topics["/ama/can/frames"] if m["direction"] == "tx"]
    assert len(sent) == run.backend.stats()["frames_sent"]
    return frames


def test_host_frozen_motor_disables_itself_after_the_timeout_written(kit, motors_file, tmp_path):
    """The host writes TIMEOUT (register 9) at configure; the emulated motors' watchdog is off
    until then. A host frozen for 4 × TIMEOUT: each motor disables itself (status 0xD) after at
    least TIMEOUT of silence and before the host wakes; then the host stops on its own stall
    guard (200 ms > max_stall_s) before it sends another torque."""
    timeout_s = 0.05

    class Frozen(kit.PDGravity):
        def step(self, k, meas):
            if k == 15:
                time.sleep(4 * timeout_s)  # the host hangs with the last torque applied
            return super().step(k, meas)

    def check():
        path, channel = motors_file()
        run = kit.run_over_can(path, channel, controller=lambda: Frozen(), duration_s=0.4,
                               period_s=PERIOD_S, motor_timeout_s=timeout_s)
        stats = run.backend.stats()
        regs, watchdog = stats["registers"], stats["motor_watchdog"]
        assert all(w["armed"] and round(w["read_back_s"] / dr.TIMEOUT_UNIT_S)
                   == dr.timeout_code(timeout_s) for w in watchdog.values())
        assert all(int(r["TIMEOUT"]) == 0 for r in regs.values())  # factory: off until written
        for st in run.emulator.motors:
            assert st.watchdog_trips, "the motor's watchdog never fired"
            _, silence_s = st.watchdog_trips[0]
            assert timeout_s <= silence_s < 4 * timeout_s
        assert_ended_safely(kit, run, r"host loop stalled", tmp_path)

    kit.retry(check)


def test_factory_watchdog_is_off_without_a_write(kit, motors_file, motor_model):
    """A motor that nobody wrote TIMEOUT to stays enabled through a long silence."""
    from ama_pin.hardware.emulator import MotorEmulator
    from ama_pin.hardware.motors import load_motors
    import can

    path, channel = motors_file()
    config = load_motors(path)
    if motor_model == "open":
        from ama_pin.sim.plant import Plant

        device = kit.open_firmware().OpenFirmwareArm(config, Plant(load_arm()), channel=channel)
    else:
        device = MotorEmulator(config, channel=channel)
    with device as emu:
        bus = can.Bus(interface="virtual", channel=channel)
        bus.send(can.Message(arbitration_id=1, data=mc.ENTER_MOTOR_MODE, is_extended_id=False))
        time.sleep(0.3)
        assert emu.motors[0].enabled and not emu.motors[0].watchdog_trips
        bus.shutdown()


def test_wrong_control_mode_refused_before_enable(kit, motors_file, tmp_path):
    """Joint 2 in position-velocity mode (CTRL_MODE = 2): configure names the register, both
    values and the fix; no enable frame is ever sent."""
    def check():
        path, channel = motors_file()
        run = kit.run_over_can(path, channel, duration_s=0.2, period_s=PERIOD_S,
                               emulator_options={"registers": {2: {dr.Register.CTRL_MODE: 2}}})
        assert isinstance(run.error, SafetyStop)
        assert_ended_safely(kit, run, r"joint 2 .*CTRL_MODE \(10\) = 2 .*expected 1 \(MIT\)",
                            tmp_path, enabled=False)

    kit.retry(check)


def test_range_register_mismatch_refused_before_enable(kit, motors_file, tmp_path):
    """VMAX = 10 on joint 3 while the file says ±30 rad/s: refused, naming both and the fix."""
    def check():
        path, channel = motors_file()
        run = kit.run_over_can(path, channel, duration_s=0.2, period_s=PERIOD_S,
                               emulator_options={"registers": {3: {dr.Register.VMAX: 10.0}}})
        assert_ended_safely(kit, run, r"joint 3 .*VMAX \(22\) = 10 .*\[-30, 30\].*"
                            r"velocity_range_rad_s = \[-10, 10\]", tmp_path, enabled=False)

    kit.retry(check)


def test_motor_ignoring_setpoints_stops_within_100_ms(kit, motors_file, tmp_path):
    """A motor that switches to another mode mid-run (registers not re-checked) answers
    "enabled" and ignores the torque: the torque-tracking rule stops the run within its window
    (5 transactions at 2 per 10 ms cycle = 2.5 cycles) plus the stop, counted in cycles."""
    def check():
        path, channel = motors_file()
        run = kit.run_over_can(path, channel, faults=(EmulatorFault("wrong_mode", 2, 0.15),),
                               duration_s=0.6, period_s=PERIOD_S)
        assert_ended_safely(kit, run, r"joint 2 .*does not follow the command", tmp_path)
        onset_step = int(round(0.15 / PERIOD_S))
        assert len(run.log) <= onset_step + 10  # ≤ 100 ms of control steps after the onset

    kit.retry(check)


def test_id_aliasing_status_nibble_refused_at_configure(kit, motors_file, tmp_path):
    """A motor whose ESC id is ≥ 0x10 answers D0 = id | status << 4: disabled reads "enabled";
    the configure check refuses it (and the motors file refuses such ids at load)."""
    def check():
        path, channel = motors_file()
        run = kit.run_over_can(path, channel, faults=(EmulatorFault("alias", 1),),
                               duration_s=0.2, period_s=PERIOD_S)
        assert_ended_safely(kit, run, r"joint 1 .*status 'enabled' \(expected 'disabled'\)",
                            tmp_path, enabled=False)

    kit.retry(check)


def test_wrapped_velocity_stops_before_the_controller_sees_it(kit, motors_file, tmp_path):
    """An overspeed reported beyond +VMAX wraps to about −20 rad/s: the run stops on it, and
    the controller never received a velocity that far from Δq/Δt."""
    def check():
        path, channel = motors_file()
        run = kit.run_over_can(path, channel, faults=(EmulatorFault("wrap_velocity", 3, 0.15),),
                               duration_s=0.5, period_s=PERIOD_S)
        assert_ended_safely(kit, run, r"joint 3 .*(inconsistent with the position change|"
                            r"beyond 0.9 of its range)", tmp_path)
        assert np.max(np.abs(run.log.dq_meas_rad_s)) < 5.0

    kit.retry(check)


class RefusingBus:
    """A python-can bus that raises CanOperationError (ENOBUFS) on the next ``refuse`` sends."""

    def __init__(self, bus):
        self.bus, self.refuse, self.refused = bus, 0, 0

    def send(self, msg, timeout=None):
        if self.refuse > 0:
            import can

            self.refuse -= 1
            self.refused += 1
            raise can.CanOperationError("Failed to transmit: [Errno 105] No buffer space available")
        return self.bus.send(msg, timeout)

    def __getattr__(self, name):
        return getattr(self.bus, name)


def test_disable_frames_retried_when_the_bus_refuses_them(kit, motors_file, tmp_path):
    """The controller raises at step 15 and the bus refuses the next 4 sends (the zero frames
    and the first disable): each is retried, logged, and the frames still all go out; the stop
    reason says the bus refused sends."""
    wrapped: list[RefusingBus] = []

    class Boom(kit.PDGravity):
        def step(self, k, meas):
            if k == 15:
                wrapped[-1].refuse = 4
                raise ZeroDivisionError("boom")
            return super().step(k, meas)

    def wrap(bus):
        wrapped.append(RefusingBus(bus))
        return wrapped[-1]

    def check():
        path, channel = motors_file()
        run = kit.run_over_can(path, channel, controller=lambda: Boom(), duration_s=0.4,
                               period_s=PERIOD_S, bus_wrapper=wrap)
        assert wrapped[-1].refused == 4
        assert_ended_safely(kit, run, r"boom", tmp_path)
        assert "4 send(s) refused by the bus" in run.backend.stats()["stop_reason"]

    kit.retry(check)


def test_bus_off_stops_and_is_named(kit, motors_file, tmp_path):
    """An error frame reporting bus-off (then silence): the run stops at once, naming it."""
    def check():
        path, channel = motors_file()
        run = kit.run_over_can(path, channel, faults=(EmulatorFault("bus_off", 1, 0.15),),
                               duration_s=0.5, period_s=PERIOD_S)
        frames = assert_ended_safely(kit, run, r"bus-off", tmp_path)
        assert run.backend.stats()["error_frames"] >= 1
        assert frames

    kit.retry(check)


def test_damped_stop_on_a_host_fault(kit, motors_file, tmp_path):
    """stop = "damped": an exception in the control step first sends kd > 0 with the gravity
    feed-forward for damped_duration_s (10 cycles), then zero + disable; a motor-side fault
    (over-current) still goes limp at once (no damped frame)."""
    safety = {"stop": "damped", "damped_kd": 0.5, "damped_duration_s": 0.1}

    def check():
        path, channel = motors_file(safety=safety)
        run = kit.run_over_can(path, channel, controller=lambda: kit.Misbehaving(
            15, error=ZeroDivisionError("boom")), duration_s=0.4, period_s=PERIOD_S)
        frames = assert_ended_safely(kit, run, r"boom", tmp_path)
        damped = [c for _, k, c in frames if k == "command" and c.kd > 0]
        assert len(damped) >= 3 * 10 and all(abs(c.kd - 0.5) < 2e-3 for c in damped)
        assert all(c.kp == 0 and abs(c.velocity_rad_s) < 0.02 for c in damped)
        assert max(abs(c.torque_nm) for c in damped) > 0.5  # the gravity feed-forward

        path, channel = motors_file(safety=safety)
        run = kit.run_over_can(path, channel, faults=(EmulatorFault("status", 1, 0.15,
                                                                    status=0xA),),
                               duration_s=0.4, period_s=PERIOD_S)
        frames = assert_ended_safely(kit, run, r"over_current", tmp_path)
        assert not [c for _, k, c in frames if k == "command" and c.kd > 0]

    kit.retry(check)


class QueueFullFor:
    """A python-can bus whose every send fails with ENOBUFS (a full transmit queue) for
    ``window_s`` from ``arm()`` on."""

    def __init__(self, bus, window_s: float):
        self.bus, self.window_s, self.until, self.refused = bus, window_s, None, 0

    def arm(self):
        self.until = time.perf_counter() + self.window_s
        self.armed_wall_s = time.time()

    def send(self, msg, timeout=None):
        if self.until is not None and time.perf_counter() < self.until:
            import can

            self.refused += 1
            raise can.CanOperationError("Failed to transmit: [Errno 105] No buffer space available")
        return self.bus.send(msg, timeout)

    def __getattr__(self, name):
        return getattr(self.bus, name)


def test_stop_through_a_full_queue_retries_until_every_motor_confirms(kit, motors_file):
    """The controller raises at step 15 and the transmit queue refuses every frame for 100 ms
    (twice the old give-up time, below the 0.25 s watchdog): the stop keeps retrying, every motor
    is disabled by the host's frame (not by its watchdog), and the stop reason says which motors
    confirmed it."""
    wrapped: list[QueueFullFor] = []

    class Boom(kit.PDGravity):
        def step(self, k, meas):
            if k == 15:
                wrapped[-1].arm()
                raise ZeroDivisionError("boom")
            return super().step(k, meas)

    def wrap(bus):
        wrapped.append(QueueFullFor(bus, 0.1))
        return wrapped[-1]

    def check():
        path, channel = motors_file()
        run = kit.run_over_can(path, channel, controller=lambda: Boom(), duration_s=0.4,
                               period_s=PERIOD_S, bus_wrapper=wrap)
        assert wrapped[-1].refused > 0
        for st in run.emulator.motors:
            assert not st.enabled and not st.watchdog_trips, "a motor was left enabled"
        assert re.search(r"confirm", run.backend.stats()["stop_reason"])
        disables = [f for f, k, _ in kit.decoded_host_commands(run) if k == "disable"]
        print(f"\n[queue full 100 ms] last disable frame "
              f"{(disables[-1].timestamp - wrapped[-1].armed_wall_s) * 1e3:.0f} ms after the "
              f"fault; {wrapped[-1].refused} sends refused")

    kit.retry(check)


def test_timeout_write_that_does_not_take_is_refused_before_enable(kit, motors_file, tmp_path,
                                                                   motor_model):
    """A firmware that answers the TIMEOUT write but keeps 0 (the open model's
    ``ignore_writes``; our emulator takes every write): the read-back names the register and
    both values, and no enable frame is ever sent — the watchdog would be off."""
    if motor_model == "emulator":
        pytest.skip("our emulator takes every register write: the open firmware model covers it")

    def check():
        path, channel = motors_file()
        run = kit.run_over_can(path, channel, duration_s=0.2, period_s=PERIOD_S,
                               emulator_options={"ignore_writes": {dr.Register.TIMEOUT}})
        assert isinstance(run.error, SafetyStop)
        assert_ended_safely(kit, run, r"joint 1 .*TIMEOUT \(9\) reads back 0 after writing "
                            r"5000 \(250 ms\)", tmp_path, enabled=False)

    kit.retry(check)

