"""The hold start on real motors (ama_pin.hardware.start), the motor watchdog armed whatever
``check_registers`` says, and the stop's disable report — each against our emulator and the
model written from the open drivers (``motor_model``)."""

from __future__ import annotations

import logging
import re

import numpy as np
import pytest

from ama_pin.core.errors import RunFailed
from ama_pin.hardware import damiao_registers as dr
from ama_pin.hardware import mit_codec as mc
from ama_pin.hardware.emulator import EmulatorFault
from ama_pin.hardware.motors import load_motors
from ama_pin.model.dynamics import FullDynamics
from ama_pin.model.robot import load_arm
from ama_pin.experiment.loop import run_closed_loop
from ama_pin.sim.plant import Plant

PERIOD_S = 0.01


def _motor_enabled(device) -> list[bool]:
    return [st.enabled for st in device.motors]


def _timeout_register(device) -> list[int]:
    """TIMEOUT as the device holds it (ours: ``registers``, the open model: ``regs``)."""
    return [int(st.registers[dr.Register.TIMEOUT]) if hasattr(st, "registers")
            else int(st.regs[dr.Register.TIMEOUT]) for st in device.motors]


def _run(kit, path, channel, *, offset=(0.0, 0.0, 0.0), plant=None, duration_s=0.3,
         faults=(), **backend_options):
    """The PD+gravity loop over CAN with the hold start; the arm rests at the reference's first
    point + ``offset`` before enable. Returns (backend, log or None, error or None, frames)."""
    arm = load_arm()
    plant = plant or Plant(arm)
    backend = kit.make_backend(path, channel, PERIOD_S, plant, faults, **backend_options)
    device = backend.emulator
    start = device.start
    device.start = lambda q: start(np.asarray(q, float) + np.asarray(offset, float))
    gravity = FullDynamics(arm.model).gravity
    backend.set_gravity_model(gravity, "full model of the arm description")
    reference = kit.sine_reference(duration_s, PERIOD_S)
    backend.set_run_limits(reference.q_rad, *arm.position_limits_rad, arm.velocity_limit_rad_s)
    sniffer = kit.Sniffer(channel)
    log, error = None, None
    try:
        log = run_closed_loop(backend, kit.PDGravity(), reference, gravity(reference.q_rad[0]),
                              np.full(3, 7.0), np.full(3, 10.0))
    except RunFailed as exc:
        error, log = exc, getattr(exc, "log", None)
    sniffer.close()
    kit.note_run(backend, device, PERIOD_S)
    return backend, log, error, reference, sniffer.frames


def _host_commands(frames, config):
    by_id = {m.can_id: m for m in config.motors}
    out = []
    for f in frames:
        if f.arbitration_id not in by_id:
            continue
        kind = mc.special_frame_kind(f.data) or "command"
        cmd = (mc.decode_command(bytes(f.data), by_id[f.arbitration_id].ranges)
               if kind == "command" else None)
        out.append((f, kind, cmd))
    return out


def test_hold_start_approaches_and_hands_over(kit, motors_file, motor_model):
    """The arm rests 0.2 rad off the first point on every joint: the host reads that pose with
    the motors disabled, enables into kp/kd at it, moves to the first point no faster than the
    approach bound, ramps kp/kd down to 0 and hands over; the arm stays within 0.05 rad of its
    setpoint from enable to the end of the run."""
    offset = np.array([0.2, -0.2, 0.2])
    path, channel = motors_file(start={})
    config = load_motors(path)
    s = config.start

    def check():
        backend, log, error, reference, frames = _run(kit, path, channel, offset=offset)
        assert error is None, repr(error)
        report = backend.stats()["start"]
        # the pose read disabled is where the device rests (16-bit position step ≈ 0.4 mrad)
        np.testing.assert_allclose(report["q_measured_rad"], reference.q_rad[0] + offset,
                                   atol=2e-3)
        assert report["approach_s"] > 0 and report["max_error_rad"] <= s.hold_max_error_rad
        err = np.abs(log.q_meas_rad - reference.q_rad[:len(log)])
        assert np.max(err) <= 0.05, f"max tracking error {np.max(err):.3f} rad"
        cmds = _host_commands(frames, config)
        kinds = [k for _, k, _ in cmds]
        first_enable = kinds.index("enable")
        assert kinds.count("enable") == 3
        for m in config.motors:   # each joint's hold setpoints, in order
            held = [c for f, k, c in cmds[:first_enable] + cmds[first_enable:]
                    if k == "command" and f.arbitration_id == m.can_id and c.kp > 0]
            p = np.array([c.position_rad for c in held])
            # one hold frame per period; the setpoint moves at most v_max·P per period
            assert np.max(np.abs(np.diff(p))) <= s.approach_velocity_rad_s * PERIOD_S * 1.05 + 1e-3
            kp = np.array([c.kp for c in held])
            assert kp[0] == pytest.approx(s.hold_kp, abs=0.2)
            assert np.all(np.diff(kp[-int(s.ramp_s / PERIOD_S) + 1:]) <= 1e-9)   # ramps down
            assert p[0] == pytest.approx(reference.q_rad[0][m.joint - 1] + offset[m.joint - 1],
                                         abs=2e-3)
            assert p[-1] == pytest.approx(reference.q_rad[0][m.joint - 1], abs=2e-3)
        # after the hand-over only pure torque frames (kp = kd = 0)
        last_kp = max(i for i, (_, k, c) in enumerate(cmds) if k == "command" and c.kp > 0)
        assert all(c.kp == 0 and c.kd == 0 for _, k, c in cmds[last_kp + 1:] if k == "command")

    kit.retry(check)


def test_hold_start_refuses_a_model_that_does_not_hold(kit, motors_file, motor_model, caplog):
    """A 0.3 kg payload the model does not know: the hold at enable needs about 1.9 N·m more
    on joint 2 than the full model predicts (> the 0.5 N·m margin): refused before any torque
    streaming, the message names the joint, both torques and what is missing, and every motor
    confirms the disable."""
    path, channel = motors_file(start={})
    loaded = Plant(load_arm(), payload_kg=0.3)

    def check():
        backend, log, error, reference, frames = _run(kit, path, channel, plant=loaded)
        assert error is not None
        text = str(error)
        assert re.search(r"joint 2 .*needs -\d\.\d\d N·m to hold .* predicts -\d\.\d\d N·m: "
                         r"\d\.\d\d N·m more than predicted, above start\.hold_margin_nm = 0\.5",
                         text), text
        need, model = map(float, re.search(r"needs (-\d\.\d\d) N·m .* predicts (-\d\.\d\d)",
                                           text).groups())
        q = reference.q_rad[0]
        true_hold = loaded.holding_torque(q)[1]   # the plant's own statics at the start pose
        assert need == pytest.approx(true_hold, abs=0.25)
        assert model == pytest.approx(FullDynamics(load_arm().model).gravity(q)[1], abs=0.1)
        assert "identif" in text
        assert log is None or len(log) == 0
        assert not any(_motor_enabled(backend.emulator))
        assert backend.stats()["stop"]["confirmed_disabled"] == [1, 2, 3]

    kit.retry(check)


def test_hand_placement_too_far_is_refused_before_enable(kit, motors_file, motor_model):
    """``approach = false``: an arm 0.3 rad off the first point is refused at configure; no
    enable frame ever went out."""
    path, channel = motors_file(start={"approach": False})
    backend, log, error, _, frames = _run(kit, path, channel, offset=(0.0, 0.0, 0.3))
    assert re.search(r"joint 3 at .* start pose .* move the arm", str(error)), str(error)
    assert "enable" not in [k for _, k, _ in _host_commands(frames, load_motors(path))]


def test_pose_beyond_the_approach_bound_is_refused_before_enable(kit, motors_file, motor_model):
    """A joint 1.2 rad from the first point (max_approach_rad = 1.0): refused before enable."""
    path, channel = motors_file(start={})
    backend, log, error, _, frames = _run(kit, path, channel, offset=(1.2, 0.0, 0.0))
    assert re.search(r"joint 1 .*1\.\d+ rad from the path's first point .*max_approach_rad",
                     str(error)), str(error)
    assert "enable" not in [k for _, k, _ in _host_commands(frames, load_motors(path))]


@pytest.mark.parametrize("check_registers", ["true", "false"])
def test_watchdog_armed_whatever_check_registers_says(kit, motors_file, motor_model,
                                                      check_registers):
    """TIMEOUT is written and read back at configure with or without the register check: the
    device holds the code of motor_timeout_s, and the stats say what was written and read."""
    path, channel = motors_file(safety={"check_registers": check_registers == "true"})
    for _ in range(3):   # healthy motors: a late-reply stop is the shared machine starving us
        backend, log, error, _, _ = _run(kit, path, channel, duration_s=0.05)
        if error is None or "silent or replies late" not in str(error):
            break
    assert error is None, repr(error)
    code = dr.timeout_code(0.25)   # the test motors files' motor_timeout_s
    assert _timeout_register(backend.emulator) == [code] * 3
    for w in backend.stats()["motor_watchdog"].values():
        assert w == {"armed": True, "written_s": pytest.approx(0.25),
                     "read_back_s": pytest.approx(0.25)}


def test_motor_without_watchdog_register_refused_unless_allowed(kit, motors_file):
    """Katz/AK motors (no TIMEOUT the host can write): refused before enable, naming the fix;
    with allow_no_motor_watchdog = true the run goes on and the stats say "not armed"."""
    ak = {joint: {"profile": "AK80-6", "reply_id": 0x00} for joint in (1, 2, 3)}
    path, channel = motors_file(motors=ak)
    backend, _, error, _, frames = _run(kit, path, channel, duration_s=0.05)
    assert re.search(r"joint 1 .*no watchdog register .* allow_no_motor_watchdog = true",
                     str(error)), str(error)
    assert "enable" not in [k for _, k, _ in _host_commands(frames, load_motors(path))]
    path, channel = motors_file(motors=ak, safety={"allow_no_motor_watchdog": True})
    backend, _, error, _, _ = _run(kit, path, channel, duration_s=0.05)
    assert error is None, repr(error)
    assert all(w["armed"] is False for w in backend.stats()["motor_watchdog"].values())


def test_stop_reports_a_motor_that_never_confirms(kit, motors_file, motor_model, caplog):
    """Joint 2 goes silent: the stop re-sends its disable until the deadline, the report lists
    joints 1 and 3 as confirmed and joint 2 as expected to stop on its 250 ms watchdog, and the
    log never calls the arm LIMP."""
    path, channel = motors_file()
    with caplog.at_level(logging.WARNING, logger="ama_pin.hardware.can_backend"):
        backend, _, error, _, frames = _run(
            kit, path, channel, duration_s=0.4,
            faults=(EmulatorFault("silent", joint=2, after_s=0.1),))
    assert re.search(r"joint 2 .*no valid reply", str(error)), str(error)
    stop = backend.stats()["stop"]
    assert stop["confirmed_disabled"] == [1, 3]
    assert re.search(r"watchdog within 250 ms", stop["unconfirmed"]["2"])
    assert stop["disable_rounds"] > 1
    disables = [f for f, k, _ in _host_commands(frames, load_motors(path))
                if k == "disable" and f.arbitration_id == 2]
    assert len(disables) >= stop["disable_rounds"]
    assert "LIMP" not in caplog.text and "NOT all confirmed" in caplog.text
    assert "joint 2 NOT confirmed" in backend.stats()["stop_reason"]
