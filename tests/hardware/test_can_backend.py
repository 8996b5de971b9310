"""CanBackend on the virtual bus: frame format, reply routing (Damiao and Katz/AK), lifecycle."""

from __future__ import annotations

import logging
import os
import signal
import time

import can
import numpy as np
import pytest

from ama_pin.core.protocols import Backend
from ama_pin.core.errors import RunFailed, SafetyStop
from ama_pin.hardware import mit_codec as mc
from ama_pin.hardware.can_backend import CanBackend
from ama_pin.hardware.emulator import EmulatorFault, MotorEmulator
from ama_pin.hardware.motors import load_motors
from ama_pin.hardware.routing import ReplyRouter
from ama_pin.hardware.safety import SafetyFault, SafetyMonitor

PERIOD_S = 0.01

AK80_6 = {joint: {"profile": "AK80-6", "reply_id": 0x00} for joint in (1, 2, 3)}
"""Every motor a CubeMars AK80-6 (replies on master id 0)."""


def _katz_frame(motor_id: int, q: float, ranges) -> bytes:
    r = mc.MitReply(motor_id=motor_id, position_rad=q, velocity_rad_s=0.0, torque_nm=0.0,
                    error_code=0, temperature_mos_c=30)
    return mc.encode_reply(r, ranges, "katz")


def test_frames_are_standard_ids_and_torque_clamped(kit, motors_file):
    """Every host frame has an 11-bit id (is_extended_id False); on joints limited to 5 N·m (inside
    the codec's ±10 N·m) a ±25 N·m request goes out as ±5, and no command frame exceeds 5."""
    path, channel = motors_file()
    cfg = load_motors(path)
    sniffer = kit.Sniffer(channel)
    with MotorEmulator(cfg, channel=channel) as emu:
        emu.plant.reset(kit.Q0)
        backend = CanBackend(cfg, PERIOD_S)
        assert isinstance(backend, Backend)
        backend.start(kit.Q0, np.zeros(3))
        backend.step(np.array([25.0, -25.0, 3.0]))
        backend.stop("test")
        time.sleep(0.01)
    sniffer.close()
    host = [f for f in sniffer.frames if f.arbitration_id in (1, 2, 3)]
    assert host and all(not f.is_extended_id and f.dlc == 8 for f in host)
    taus = {}
    for f in host:
        if mc.special_frame_kind(f.data) is None:
            cmd = mc.decode_command(bytes(f.data), cfg.motors[0].ranges)
            taus.setdefault(f.arbitration_id, []).append(cmd.torque_nm)
    lim = kit.JOINT_LIMIT_NM
    assert all(m.torque_limit_nm == lim for m in cfg.motors)
    assert all(abs(t) <= lim + 20 / 4095 for ts in taus.values() for t in ts)
    assert max(taus[1]) == pytest.approx(lim, abs=20 / 4095)
    assert min(taus[2]) == pytest.approx(-lim, abs=20 / 4095)
    assert max(taus[3]) == pytest.approx(3.0, abs=20 / 4095)


def test_katz_replies_routed_by_d0(kit, motors_file):
    """AK motors all reply on id 0: a run routes each reply by D0 to its own joint (it follows
    the simulated run within 30 mrad)."""
    path, channel = motors_file(motors=AK80_6, safety={"allow_no_motor_watchdog": True})
    cfg = load_motors(path)
    assert {m.reply_id for m in cfg.motors} == {0} and cfg.motors[1].protocol == "katz"

    def check():
        run = kit.run_over_can(path, channel, duration_s=0.2, period_s=PERIOD_S)
        assert run.error is None, repr(run.error)
        # each joint follows the same run on the simulated plant (measured 1–14 mrad): a reply
        # credited to the wrong joint would put it ≥ 0.4 rad off (the start poses differ by that)
        sim = kit.sim_run(0.2, PERIOD_S)
        assert np.max(np.abs(run.log.q_meas_rad - sim.q_meas_rad[:len(run.log)])) < 0.03

    kit.retry(check)


def test_katz_unknown_d0_is_wrong_id(motors_file):
    """A reply on the shared id 0 naming motor 7 stops the run (never credited to another)."""
    path, _ = motors_file(motors=AK80_6)
    cfg = load_motors(path)
    router, safety = ReplyRouter(cfg), SafetyMonitor(cfg)
    safety.commands_sent()
    msg = can.Message(arbitration_id=0, is_extended_id=False,
                      data=_katz_frame(2, 0.5, cfg.motors[1].ranges))
    routed = router.route(msg)
    assert routed.index == 1 and routed.reply.position_rad == pytest.approx(0.5, abs=25 / 65535)
    safety.on_frame(routed)
    bad = can.Message(arbitration_id=0, is_extended_id=False,
                      data=_katz_frame(7, 0.5, cfg.motors[1].ranges))
    with pytest.raises(SafetyFault, match="wrong id"):
        safety.on_frame(router.route(bad))
    err = can.Message(arbitration_id=0, is_error_frame=True)
    assert router.route(err) is None and router.counters["error_frames"] == 1
    ext = can.Message(arbitration_id=0x12, is_extended_id=True, data=bytes(8))
    assert router.route(ext) is None and router.counters["foreign_frames"] == 1


def test_never_restarts(kit, motors_file):
    """A stopped backend refuses to start again (it never re-enables by itself)."""
    path, channel = motors_file()
    cfg = load_motors(path)
    with MotorEmulator(cfg, channel=channel) as emu:
        emu.plant.reset(kit.Q0)
        backend = CanBackend(cfg, PERIOD_S)
        backend.start(kit.Q0, np.zeros(3))
        backend.stop("done")
        backend.stop("again")  # idempotent
        with pytest.raises(RunFailed, match="cannot be started twice"):
            backend.start(kit.Q0, np.zeros(3))
        with pytest.raises(RunFailed):
            backend.step(np.zeros(3))
    assert backend.stats()["stop_reason"] == "done; stop: joint(s) 1, 2, 3 confirmed disabled"


def test_limp_warning(kit, motors_file, caplog):
    """Enabling warns that a stop leaves the arm limp; stopping an enabled arm says it is limp,
    with the reason (WARNING records of the backend's logger, no print)."""
    path, channel = motors_file()
    cfg = load_motors(path)
    with MotorEmulator(cfg, channel=channel) as emu, \
            caplog.at_level(logging.WARNING, logger="ama_pin.hardware"):
        emu.plant.reset(kit.Q0)
        backend = CanBackend(cfg, PERIOD_S)
        backend.start(kit.Q0, np.zeros(3))
        backend.stop("end of run")
    records = [r for r in caplog.records if r.name == "ama_pin.hardware.can_backend"]
    assert [r.levelno for r in records] == [logging.WARNING] * 2
    assert "enabling the joint motors" in records[0].getMessage()
    assert "LIMP" in records[1].getMessage() and "end of run" in records[1].getMessage()


def test_no_print_from_the_backend(kit, motors_file, capsys, monkeypatch):
    """The backend reports through logging only: nothing is printed to stdout or stderr."""
    monkeypatch.setattr(logging.getLogger("ama_pin"), "handlers", [])  # the CLI's, if installed
    path, channel = motors_file()
    cfg = load_motors(path)
    with MotorEmulator(cfg, channel=channel) as emu:
        emu.plant.reset(kit.Q0)
        backend = CanBackend(cfg, PERIOD_S)
        backend.start(kit.Q0, np.zeros(3))
        backend.stop("end of run")
    captured = capsys.readouterr()
    assert "LIMP" not in captured.err + captured.out
    assert "enabling" not in captured.err + captured.out


def test_fixed_rate_no_drift(kit, motors_file):
    """50 steps at 100 Hz take 50 periods of wall time (absolute deadlines: no accumulated drift)."""
    path, channel = motors_file()
    cfg = load_motors(path)

    def check():
        with MotorEmulator(cfg, channel=channel) as emu:
            emu.plant.reset(kit.Q0)
            backend = CanBackend(cfg, PERIOD_S)
            backend.start(kit.Q0, np.zeros(3))
            t0 = backend.deadlines.t0_s
            for _ in range(50):
                backend.step(np.zeros(3))
            backend.stop("end")
            kit.note_run(backend, emu)
        stats = backend.stats()
        slots = 50 + stats["skipped_deadlines"]
        last_sample = backend.timing.sample_times_s[-1] - t0  # when the 50th sample went out
        assert slots * PERIOD_S <= last_sample < (slots + 0.5) * PERIOD_S
        assert stats["cycles"] == 50 and stats["period_error"]["median_us"] < 0.5 * PERIOD_S * 1e6

    kit.retry(check)  # wall-clock bound: repeated only when the shared machine starved the run


def test_stale_reply_never_becomes_silent_zero(kit, motors_file):
    """A motor that misses one reply keeps its last valid reading (not 0.0) until it goes stale."""
    path, channel = motors_file()
    cfg = load_motors(path)
    with MotorEmulator(cfg, channel=channel) as emu:
        emu.plant.reset(kit.Q0)
        backend = CanBackend(cfg, PERIOD_S)
        backend.start(kit.Q0, np.zeros(3))
        emu.faults = (EmulatorFault("silent", joint=2),)
        m1 = backend.step(np.zeros(3))
        assert m1.q_rad[1] == pytest.approx(kit.Q0[1], abs=0.05)
        with pytest.raises(SafetyStop, match="joint 2"):
            for _ in range(5):
                backend.step(np.zeros(3))
    assert backend.stopped


def test_second_ctrl_c_cannot_cut_the_disable_frames(kit, motors_file):
    """A SIGINT arriving while stop() sends the safe frames is ignored: all disables still go out.
    (Python's own Ctrl-C handler is installed for the test: a suite started in the background
    inherits SIGINT ignored.)"""
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        _second_ctrl_c_during_stop(kit, motors_file)
    finally:
        signal.signal(signal.SIGINT, inherited)


def _second_ctrl_c_during_stop(kit, motors_file):
    path, channel = motors_file()
    cfg = load_motors(path)
    sniffer = kit.Sniffer(channel)
    with MotorEmulator(cfg, channel=channel) as emu:
        emu.plant.reset(kit.Q0)
        backend = CanBackend(cfg, PERIOD_S)
        backend.start(kit.Q0, np.zeros(3))
        send_must = backend.transport.send_must   # what the stop sends its rounds with
        rounds = []

        send = backend.transport.send   # what the disable rounds send with

        def send_must_then_interrupt(frames, what):
            out = send_must(frames, what)
            rounds.append(what)
            os.kill(os.getpid(), signal.SIGINT)  # delivered at once to the main thread
            return out

        def send_then_interrupt(channel, can_id, data):
            out = send(channel, can_id, data)
            if mc.special_frame_kind(data) == "disable":
                rounds.append("disable")
                os.kill(os.getpid(), signal.SIGINT)
            return out

        backend.transport.send_must = send_must_then_interrupt
        backend.transport.send = send_then_interrupt
        try:
            backend.stop("test")
        except KeyboardInterrupt:
            pytest.fail("a Ctrl-C during the stop interrupted it")
        time.sleep(0.01)
    # a Ctrl-C after each frame; a loaded machine may need a second round of disables
    assert rounds[0] == "zero-torque" and rounds[1:] == ["disable"] * len(rounds[1:])
    assert len(rounds) >= 4 and backend.stop_report.confirmed == [1, 2, 3]
    sniffer.close()
    kinds = [mc.special_frame_kind(f.data) for f in sniffer.frames if f.arbitration_id in (1, 2, 3)]
    assert kinds[-3:] == ["disable"] * 3
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_emulator_encoder_noise(kit, motors_file):
    """Emulated encoders with σ_q = 0.01 rad: 200 replies at rest scatter with std ≈ 0.01 rad."""
    path, channel = motors_file()
    cfg = load_motors(path)
    m = cfg.motors[0]
    with MotorEmulator(cfg, channel=channel, encoder_noise=(0.01, 0.0), seed=3):
        bus = can.Bus(interface="virtual", channel=channel)
        q = []
        try:
            for _ in range(200):
                bus.send(can.Message(arbitration_id=m.can_id, data=mc.EXIT_MOTOR_MODE,
                                     is_extended_id=False))
                msg = bus.recv(timeout=0.5)
                q.append(mc.decode_reply(bytes(msg.data), m.ranges, "damiao").position_rad)
        finally:
            bus.shutdown()
    assert np.std(q) == pytest.approx(0.01, rel=0.2) and abs(np.mean(q)) < 0.003


class LateReplyBus:
    """A python-can bus that, once armed, hands the host a frame stamped before the next
    transaction's commands (a reply the bus delivered late) as that transaction's first frame,
    and loses that transaction's genuine reply on the same id."""

    def __init__(self, bus):
        self.bus, self.stale, self.sent, self.drop_id = bus, None, False, None

    def arm(self, msg):
        self.stale, self.sent, self.drop_id = msg, False, msg.arbitration_id

    def send(self, msg, timeout=None):
        self.sent = True
        return self.bus.send(msg, timeout)

    def recv(self, timeout=None):
        if self.stale is not None and self.sent:
            msg, self.stale = self.stale, None
            return msg
        msg = self.bus.recv(timeout)
        if (msg is not None and self.stale is None and self.drop_id is not None
                and msg.arbitration_id == self.drop_id):
            self.drop_id = None
            return None
        return msg

    def __getattr__(self, name):
        return getattr(self.bus, name)


def _started(kit, motors_file, **backend_options):
    """A started backend (one transaction per cycle) behind the current motor model."""
    from ama_pin.model.dynamics import FullDynamics
    from ama_pin.model.robot import load_arm
    from ama_pin.sim.plant import Plant

    path, channel = motors_file(loop={"transactions_per_cycle": 1})
    backend = kit.make_backend(path, channel, PERIOD_S, Plant(load_arm()), **backend_options)
    tau_hold = FullDynamics(load_arm().model).gravity(kit.Q0)
    return backend, channel, tau_hold, backend.start(kit.Q0, tau_hold)


def test_a_late_reply_is_never_a_reading(kit, motors_file, motor_model):
    """A reply of joint 2 stamped before the commands of a transaction (late, from an earlier
    one) and 0.2 rad off arrives first in that transaction, whose genuine reply of joint 2 is
    lost: the late reply is counted, never used — joint 2 keeps its last reading."""
    wrapped: list[LateReplyBus] = []

    def wrap(bus):
        wrapped.append(LateReplyBus(bus))
        return wrapped[-1]

    def check():
        backend, _, tau_hold, meas = _started(kit, motors_file, bus_wrapper=wrap)
        kit.note_run(backend, backend.emulator)
        try:
            for _ in range(3):
                meas = backend.step(tau_hold)
            m = backend.config.motors[1]
            q_bogus = float(meas.q_rad[1]) + 0.2
            data = mc.encode_reply(mc.MitReply(2, q_bogus, 0.0, 0.0, status=1,
                                               temperature_mos_c=30, temperature_rotor_c=30),
                                   m.ranges, "damiao")
            late_before = backend.counters["late_replies"]
            wrapped[-1].arm(can.Message(arbitration_id=m.reply_id, data=data,
                                        is_extended_id=False, timestamp=time.time() - 0.02))
            after = backend.step(tau_hold)
            assert abs(after.q_rad[1] - meas.q_rad[1]) < 0.01, "the late reply became the reading"
            assert backend.counters["late_replies"] == late_before + 1
        finally:
            backend.stop("test")

    kit.retry(check)


@pytest.mark.parametrize("step_s", [-5.0, 5.0])
def test_wall_clock_step_neither_fakes_nor_hides_a_stall(kit, motors_file, monkeypatch, step_s):
    """The wall clock (NTP) steps by ±5 s inside a transaction (after the command's wall time
    was taken, before the replies are stamped): no stall is seen (the guard runs on the
    monotonic clock) and the run completes (the late-reply rule: the test below)."""
    import time as time_module

    real_time = time_module.time
    offset = [0.0]
    armed = [False]

    def stepping_time():
        now = real_time() + offset[0]
        if armed[0]:   # the next reading (the command's wall time) is the last one before
            armed[0], offset[0] = False, step_s
        return now

    monkeypatch.setattr(time_module, "time", stepping_time)

    class Stepping(kit.PDGravity):
        def step(self, k, meas):
            if k == 10:
                armed[0] = True
            return super().step(k, meas)

    path, channel = motors_file()

    def check():
        run = kit.run_over_can(path, channel, controller=lambda: Stepping(), duration_s=0.3,
                               period_s=PERIOD_S)
        assert run.error is None, repr(run.error)
        stats = run.backend.stats()
        assert stats["max_loop_gap_s"] < 0.1

    kit.retry(check)


def test_a_stray_frame_between_transactions_is_checked(kit, motors_file, motor_model):
    """A frame on joint 2's reply id naming motor 3 arrives while no transaction runs: the next
    transaction's drain hands it to the safety rules — a SafetyStop for the wrong id, and the
    backend stopped."""
    def check():
        backend, channel, tau_hold, _ = _started(kit, motors_file)
        kit.note_run(backend, backend.emulator)
        try:
            backend.step(tau_hold)
            stray = can.Bus(interface="virtual", channel=channel)
            stray.send(can.Message(arbitration_id=0x12, data=bytes([0x13]) + bytes(7),
                                   is_extended_id=False))
            stray.shutdown()
            with pytest.raises(SafetyStop, match="wrong id"):
                backend.step(tau_hold)
            assert backend.stopped
        finally:
            backend.stop("test")

    kit.retry(check)


@pytest.mark.parametrize("step_s", [-5.0, 5.0, 0.0])
def test_late_reply_test_takes_a_wall_clock_step_out(step_s):
    """A reply stamped 0.5 ms after its command is not late, one stamped 0.5 ms before it is,
    whether or not the wall clock stepped by ±5 s between the command and the reply (2 ms of
    monotonic time elapsed; the reply was stamped after the step)."""
    from ama_pin.hardware.can_backend import stamped_before

    sent, elapsed = 1000.0, 2e-3
    now = sent + elapsed + step_s
    assert not stamped_before(sent + 5e-4 + step_s, sent, now, elapsed)
    assert stamped_before(sent - 5e-4, sent, now, elapsed) if step_s == 0.0 else \
        stamped_before(sent - 5e-4 + step_s, sent, now, elapsed)
