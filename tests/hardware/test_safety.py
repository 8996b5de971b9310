"""The safety state machine without a bus: hand-made decoded replies in, SafetyFault out.

Each rule of ama_pin.hardware.safety has a test here that fails if the rule is removed (the
fault-injection tests of test_faults.py check the same rules end to end over the virtual bus).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ama_pin.core.resources import DEFAULT_MOTORS
from ama_pin.hardware import mit_codec as mc
from ama_pin.hardware.motors import load_motors
from ama_pin.hardware.routing import Routed
from ama_pin.hardware.safety import (ARMED, DISARMED, DUPLICATE_EXCESS, TRIPPED, SafetyFault,
                                     SafetyMonitor, torque_frame)

Q0 = np.array([0.0, -0.4, 0.6])
DISABLED, ENABLED = int(mc.DamiaoStatus.DISABLED), int(mc.DamiaoStatus.ENABLED)


@pytest.fixture
def config():
    """The shipped motors file: three Damiao DM-J4310, joint 1 limited to ±π/2 rad, 80 °C, 0.5 rad jumps."""
    return load_motors(DEFAULT_MOTORS)


def reply(q_rad=0.0, status=DISABLED, error_code=None, mos_c=30.0, rotor_c=30.0, motor_id=1):
    """A decoded Damiao-style reply (motor side; gear ratio 1, no offset: motor = joint)."""
    return mc.MitReply(motor_id=motor_id, position_rad=q_rad, velocity_rad_s=0.1, torque_nm=0.2,
                       status=status, error_code=error_code, temperature_mos_c=mos_c,
                       temperature_rotor_c=rotor_c)


def all_replies(q=Q0, t_rx_s=1.0, **kw):
    """One reply per motor at joint positions ``q``, received at ``t_rx_s``."""
    return {i: (reply(q_rad=float(qi), motor_id=i + 1, **kw), t_rx_s) for i, qi in enumerate(q)}


def routed_reply(i: int, **kw) -> Routed:
    return Routed("reply", 0x11 + i, i + 1, i, reply(motor_id=i + 1, **kw))


def armed(config, stale_transactions=2) -> SafetyMonitor:
    """A monitor past configure (arm at Q0) and armed (motors must say enabled)."""
    monitor = SafetyMonitor(config, stale_transactions)
    monitor.commands_sent()
    monitor.check_configure(all_replies(), Q0, now_s=1.0)
    monitor.arm()
    return monitor


# -- states ------------------------------------------------------------------------------------
def test_states_disarmed_armed_tripped(config):
    """disarmed → arm() → armed; a fault → tripped, and every later event raises again."""
    monitor = SafetyMonitor(config)
    assert monitor.state == DISARMED
    monitor.arm()
    assert monitor.state == ARMED
    with pytest.raises(SafetyFault):
        monitor.check_reply(0, reply(status=DISABLED))
    assert monitor.state == TRIPPED and "status 'disabled'" in monitor.reason
    for event in (monitor.arm, monitor.commands_sent,
                  lambda: monitor.check_reply(0, reply(status=ENABLED)),
                  lambda: monitor.on_frame(routed_reply(0, status=ENABLED)),
                  lambda: monitor.end_transaction({}, 2.0)):
        with pytest.raises(SafetyFault, match="already tripped"):
            event()
    assert monitor.state == TRIPPED  # it never re-arms


def test_valid_reply_becomes_the_reading_and_a_missing_one_keeps_it(config):
    """A reply that passes updates q, q̇, τ; a missed reply leaves the last valid reading."""
    monitor = armed(config, stale_transactions=3)
    monitor.end_transaction(all_replies(q=Q0 + 0.1, status=ENABLED), now_s=1.01)
    assert monitor.q_rad == pytest.approx(Q0 + 0.1)
    assert monitor.dq_rad_s == pytest.approx([0.1] * 3) and monitor.tau_nm == pytest.approx([0.2] * 3)
    monitor.end_transaction({0: (reply(q_rad=0.3, status=ENABLED), 3.0)}, now_s=3.0)
    assert monitor.q_rad == pytest.approx([0.3, Q0[1] + 0.1, Q0[2] + 0.1])  # never a silent 0.0


# -- frame rules -------------------------------------------------------------------------------
def test_empty_frame_is_a_fault(config):
    """An empty frame on one of our reply ids trips the monitor."""
    with pytest.raises(SafetyFault, match="empty reply frame on id 0x12"):
        SafetyMonitor(config).on_frame(Routed("empty", 0x12))


def test_wrong_id_is_a_fault(config):
    """A reply on 0x12 whose D0 names motor 3 is a wrong id (names the expected id)."""
    with pytest.raises(SafetyFault, match=r"names motor id 0x03 .*expected 0x2 \(shoulder_pitch\)"
                                          r".*wrong id"):
        SafetyMonitor(config).on_frame(Routed("wrong_id", 0x12, 0x03))


def test_malformed_reply_is_a_fault(config):
    """A reply that does not decode trips the monitor, naming the joint and the decoder's reason."""
    with pytest.raises(SafetyFault, match=r"joint 3 \(elbow\): malformed reply \(too short\)"):
        SafetyMonitor(config).on_frame(Routed("malformed", 0x13, 0x03, 2, detail="too short"))


def test_duplicated_replies_are_a_fault(config):
    """One reply beyond the commands sent is tolerated (a late one); one more trips."""
    monitor = SafetyMonitor(config)
    monitor.commands_sent()
    for _ in range(1 + DUPLICATE_EXCESS):
        monitor.on_frame(routed_reply(1))
    assert monitor.state == DISARMED
    with pytest.raises(SafetyFault, match=r"joint 2 .*answered more often than it was asked "
                                          r"\(3 replies to 1 commands\)"):
        monitor.on_frame(routed_reply(1))


def test_replies_up_to_the_commands_are_fine(config):
    """As many replies as commands, spread over transactions, never trip the count rule."""
    monitor = SafetyMonitor(config)
    for _ in range(5):
        monitor.commands_sent()
        for i in range(3):
            monitor.on_frame(routed_reply(i))
    assert monitor.state == DISARMED and monitor.replies == [5, 5, 5]


# -- reply rules -------------------------------------------------------------------------------
def test_enabled_motor_while_disarmed_is_a_fault(config):
    """Before arm() (configure, zero command) a motor must report "disabled"."""
    with pytest.raises(SafetyFault, match=r"joint 1 .*status 'enabled' \(expected 'disabled'\)"):
        SafetyMonitor(config).check_reply(0, reply(status=ENABLED))


@pytest.mark.parametrize("status,name", [(0xA, "over_current"), (0xD, "lost_communication"),
                                         (DISABLED, "disabled")])
def test_fault_status_while_armed_is_a_fault(config, status, name):
    """Armed, any status but "enabled" (a fault nibble, or a motor that disabled itself) trips."""
    monitor = armed(config)
    with pytest.raises(SafetyFault, match=rf"joint 2 .*motor reports status '{name}'"):
        monitor.check_reply(1, reply(q_rad=Q0[1], status=status))


def test_katz_error_code_is_a_fault(config):
    """A Katz/AK reply (no status) with a non-zero error code trips; error code 0 passes."""
    monitor = SafetyMonitor(config)
    monitor.check_reply(0, reply(status=None, error_code=0))
    with pytest.raises(SafetyFault, match="motor reports error code 0x05"):
        monitor.check_reply(0, reply(status=None, error_code=5))


@pytest.mark.parametrize("kw,label", [(dict(mos_c=81.0), "MOS"), (dict(rotor_c=95.0), "rotor")])
def test_hot_motor_is_a_fault(config, kw, label):
    """A MOS or rotor temperature above max_temperature_c (80 °C) trips; 80 °C itself passes."""
    monitor = SafetyMonitor(config)
    monitor.check_reply(2, reply(mos_c=80.0, rotor_c=80.0))
    with pytest.raises(SafetyFault, match=rf"joint 3 .*{label} temperature \d+ °C above 80 °C"):
        monitor.check_reply(2, reply(**kw))


def test_joint_beyond_its_limits_is_a_fault(config):
    """A joint position outside position_limits_rad trips (on the joint side of the mapping)."""
    motors = list(config.motors)
    motors[2] = replace(motors[2], position_limits_rad=(0.3, 0.7), gear_ratio=2.0)
    monitor = SafetyMonitor(replace(config, motors=tuple(motors)))
    monitor.check_reply(2, reply(q_rad=1.3))  # motor 1.3 rad = joint 0.65 rad: inside
    with pytest.raises(SafetyFault, match=r"joint 3 .*position 0\.710 rad beyond its limits "
                                          r"\[0\.300, 0\.700\]"):
        monitor.check_reply(2, reply(q_rad=1.42))


def test_implausible_jump_is_a_fault(config):
    """Two consecutive readings of a joint more than max_position_step_rad apart trip."""
    monitor = SafetyMonitor(config)
    monitor.check_reply(0, reply(q_rad=0.0))
    monitor.check_reply(0, reply(q_rad=0.45))  # 0.45 < 0.5: plausible
    with pytest.raises(SafetyFault, match=r"joint 1 .*implausible jump 0\.450 → 1\.000 rad"):
        monitor.check_reply(0, reply(q_rad=1.0))


def test_first_reading_has_no_jump(config):
    """The first reply of a joint is not compared with the initial zeros."""
    SafetyMonitor(config).check_reply(0, reply(q_rad=1.2))


# -- staleness ---------------------------------------------------------------------------------
def test_stale_motor_is_a_fault(config):
    """A motor missing stale_transactions replies in a row trips, naming the joint and the age."""
    monitor = armed(config, stale_transactions=2)
    others = {i: (reply(q_rad=Q0[i], status=ENABLED), 1.01) for i in (0, 2)}
    monitor.end_transaction(others, now_s=1.01)  # joint 2 missed 1
    with pytest.raises(SafetyFault, match=r"joint 2 .*no valid reply to 2 commands in a row "
                                          r"\(2 periods; last one 20\.0 ms ago\)"):
        monitor.end_transaction(others, now_s=1.02)


def test_one_answer_resets_the_stale_count(config):
    """Missed, answered, missed: never two misses in a row, never stale."""
    monitor = armed(config, stale_transactions=2)
    every = all_replies(status=ENABLED)
    others = {i: every[i] for i in (0, 2)}
    for _ in range(5):
        monitor.end_transaction(others, now_s=1.0)
        monitor.end_transaction(every, now_s=1.0)
    assert monitor.state == ARMED


# -- configure ---------------------------------------------------------------------------------
def test_motor_that_did_not_answer_configure_is_a_fault(config):
    """At configure every motor must have answered the ping."""
    replies = all_replies()
    del replies[1]
    with pytest.raises(SafetyFault, match=r"joint 2 \(shoulder_pitch\) did not answer on can0 "
                                          r"\(command id 0x2, reply id 0x12\)"):
        SafetyMonitor(config).check_configure(replies, Q0, 1.0, "can0")


def test_arm_away_from_the_start_pose_is_a_fault(config):
    """At configure a joint farther than start_tolerance_rad (0.1 rad) from the start pose trips."""
    SafetyMonitor(config).check_configure(all_replies(q=Q0 + 0.09), Q0, 1.0)
    with pytest.raises(SafetyFault, match=r"joint 2 at -0\.250 rad, start pose -0\.400 rad "
                                          r".*move the arm to the start pose"):
        SafetyMonitor(config).check_configure(all_replies(q=Q0 + [0.0, 0.15, 0.0]), Q0, 1.0)


def test_configure_replies_are_checked(config):
    """The configure pings' replies pass the reply rules too (here: a motor already enabled)."""
    replies = all_replies()
    replies[0] = (reply(q_rad=Q0[0], status=ENABLED), 1.0)
    with pytest.raises(SafetyFault, match="status 'enabled'"):
        SafetyMonitor(config).check_configure(replies, Q0, 1.0)


# -- command side ------------------------------------------------------------------------------
def test_torque_frame_is_clamped_to_the_joint_limit(config):
    """25 N·m on a 7 N·m joint (±10 N·m codec) goes out at the limit to one code step, never
    beyond it and never wrapped, kp = kd = 0."""
    m = config.motors[0]
    limit = m.torque_limit_nm
    for tau, sign in ((25.0, 1.0), (-25.0, -1.0)):
        cmd = mc.decode_command(torque_frame(m, tau), m.ranges)
        assert cmd.torque_nm == pytest.approx(sign * limit, abs=20 / 4095)
        assert abs(cmd.torque_nm) <= limit and cmd.kp == cmd.kd == 0.0
    geared = replace(m, gear_ratio=2.0)  # 7 N·m at the joint = 3.5 N·m at the motor
    cmd = mc.decode_command(torque_frame(geared, 8.0), geared.ranges)
    assert cmd.torque_nm == pytest.approx(limit / 2.0, abs=20 / 4095)


# -- torque tracking, velocity plausibility, registers -----------------------------------------
def _reply_at(q, dq=0.0, tau=0.0, motor_id=1):
    return mc.MitReply(motor_id=motor_id, position_rad=q, velocity_rad_s=dq, torque_nm=tau,
                       status=ENABLED, temperature_mos_c=30.0, temperature_rotor_c=30.0)


def _stream(monitor, tau_cmd, tau_meas, n, t0=2.0, dt=0.005):
    """n transactions commanding ``tau_cmd`` while every motor reports ``tau_meas``."""
    for k in range(n):
        monitor.commands_sent(np.full(3, tau_cmd))
        t = t0 + k * dt
        monitor.end_transaction({i: (_reply_at(float(Q0[i]), tau=tau_meas, motor_id=i + 1), t)
                                 for i in range(3)}, now_s=t)


def test_torque_tracking_trips_after_its_window(config):
    """A motor reporting 0 N·m while 3 N·m are commanded trips after exactly the window's
    replies in a row (not before); one that follows within the tolerance never does."""
    monitor = SafetyMonitor(config, 2, torque_window_transactions=5)
    monitor.commands_sent()
    monitor.check_configure(all_replies(), Q0, now_s=1.0)
    monitor.arm()
    _stream(monitor, 3.0, 2.8, 20)  # follows within 0.5 N·m
    _stream(monitor, 3.0, 0.0, 4, t0=3.0)
    with pytest.raises(SafetyFault, match=r"does not follow the command .*MIT mode"):
        _stream(monitor, 3.0, 0.0, 1, t0=4.0)


def test_torque_tracking_off_for_special_frames(config):
    """Enable frames command no torque: a motor reporting torque then is no tracking fault."""
    monitor = SafetyMonitor(config, 2, torque_window_transactions=1)
    monitor.commands_sent()
    monitor.check_configure(all_replies(), Q0, now_s=1.0)
    monitor.arm()
    monitor.commands_sent()  # the enable frames: no torque commanded
    monitor.end_transaction({i: (_reply_at(float(Q0[i]), tau=4.0, motor_id=i + 1), 1.1)
                             for i in range(3)}, now_s=1.1)


def test_velocity_beyond_range_margin_is_a_wrapped_reply(config):
    """|v| above 0.9 of ±30 rad/s trips (the firmware wraps beyond ±VMAX)."""
    monitor = armed(config)
    with pytest.raises(SafetyFault, match=r"velocity 28.00 rad/s beyond 0.9 of its range"):
        monitor.check_reply(0, _reply_at(0.0, dq=28.0), 1.5)


def test_velocity_inconsistent_with_position_change_trips(config):
    """q still, v = −19.5 rad/s (a +40 rad/s overspeed wrapped): inconsistent with Δq/Δt."""
    monitor = armed(config)
    monitor.check_reply(0, _reply_at(0.0, dq=0.5), 2.000)
    monitor.check_reply(0, _reply_at(0.0025, dq=0.5), 2.005)  # consistent: 0.5 rad/s
    with pytest.raises(SafetyFault, match="inconsistent with the position change"):
        monitor.check_reply(0, _reply_at(0.005, dq=-19.5), 2.010)


def test_register_problems_stop_before_enable(config):
    """Register problems at configure trip the monitor with their text (no arming after)."""
    monitor = SafetyMonitor(config)
    with pytest.raises(SafetyFault, match="CTRL_MODE"):
        monitor.check_registers(["joint 1: register CTRL_MODE (10) = 2"])
    with pytest.raises(SafetyFault, match="already tripped"):
        monitor.arm()


# -- boundaries and bookkeeping (each line of the rules, at its edge) ---------------------------
def test_limits_jump_and_start_tolerance_are_inclusive(config):
    """A joint exactly on a position limit, a jump of exactly max_position_step_rad and a start
    offset of exactly start_tolerance_rad are allowed (the rules trip only beyond them)."""
    motors = list(config.motors)
    motors[0] = replace(motors[0], position_limits_rad=(-0.25, 0.5))
    cfg = replace(config, motors=tuple(motors))
    monitor = SafetyMonitor(cfg)
    monitor.check_reply(0, reply(q_rad=-0.25))
    monitor.check_reply(0, reply(q_rad=0.25))   # a step of 0.5 = max_position_step_rad
    monitor.check_reply(0, reply(q_rad=0.5))    # on the upper limit
    assert monitor.state == DISARMED and monitor.q_rad[0] == 0.5
    edge = replace(config, safety=replace(config.safety, start_tolerance_rad=0.125))
    q0 = np.array([0.0, -0.5, 0.5])             # binary-exact: |q − q0| is exactly 0.125
    SafetyMonitor(edge).check_configure(all_replies(q=q0 + [0.125, -0.125, 0.0]), q0, 1.0)


def test_last_status_records_every_reply_field(config):
    """last_status holds the named status, error code and both temperatures of the last reply."""
    monitor = SafetyMonitor(config)
    monitor.check_reply(1, reply(q_rad=0.1, mos_c=41.0, rotor_c=39.0))
    assert monitor.last_status[1] == {"status": "disabled", "error_code": None,
                                      "temperature_mos_c": 41.0, "temperature_rotor_c": 39.0}
    assert monitor.last_status[0] == {} and monitor.reason == ""


def test_stale_count_defaults_to_one_transaction_and_refuses_zero(config):
    """Default stale_transactions = 1: a single missed reply trips, with the age since the last
    received reply (the receive time, not the configure time); 0 is a ValueError."""
    monitor = SafetyMonitor(config)
    monitor.commands_sent()
    monitor.check_configure(all_replies(), Q0, now_s=1.0)
    monitor.arm()
    every = {i: (reply(q_rad=Q0[i], status=ENABLED), 1.005) for i in range(3)}
    monitor.end_transaction(every, now_s=1.006)
    del every[1]
    with pytest.raises(SafetyFault, match=r"joint 2 .*no valid reply to 1 commands in a row "
                                          r"\(2 periods; last one 495\.0 ms ago\): motor silent"):
        monitor.end_transaction(every, now_s=1.5)
    with pytest.raises(ValueError, match="stale_transactions must be ≥ 1, got 0"):
        SafetyMonitor(config, 0)
    assert SafetyMonitor(config, 3, stale_after_periods=4.5).stale_after_periods == 4.5
    assert SafetyMonitor(config).stale_after_periods == config.safety.stale_after_periods


def test_fault_messages_name_what_was_expected(config):
    """Wrong id names the expected D0 ids and the consequence; duplicates name the count and the
    likely causes; a missing configure reply names the bus default and what to check."""
    monitor = SafetyMonitor(config)
    with pytest.raises(SafetyFault, match=r"reply on id 0x12 names motor id 0x07 \(D0\), expected "
                                          r"0x2 \(shoulder_pitch\): wrong id, it would be credited "
                                          r"to the wrong motor$"):
        monitor.on_frame(Routed("wrong_id", 0x12, 7, None, None))
    monitor = SafetyMonitor(config)
    for _ in range(DUPLICATE_EXCESS):
        monitor.on_frame(routed_reply(0))
    with pytest.raises(SafetyFault, match=r"answered more often than it was asked \(\d+ replies to "
                                          r"0 commands\): duplicated frames, or two motors with "
                                          r"the same id$"):
        monitor.on_frame(routed_reply(0))
    replies = all_replies()
    del replies[0]
    with pytest.raises(SafetyFault, match=r"did not answer on the bus \(command id 0x1, reply id "
                                          r"0x11\): check power, wiring, ids and bit rate$"):
        SafetyMonitor(config).check_configure(replies, Q0, 1.0)
    monitor = SafetyMonitor(config)
    monitor.check_reply(0, reply(q_rad=0.0))
    with pytest.raises(SafetyFault, match=r"rad in one reply \(corrupted frame\?\)$"):
        monitor.check_reply(0, reply(q_rad=1.0))


def test_wrong_id_on_a_shared_reply_id_lists_every_motor_on_it(config):
    """Motors sharing one reply id (as AK motors share id 0): the message lists them all."""
    shared = replace(config, motors=tuple(replace(m, reply_id=0x12) for m in config.motors))
    with pytest.raises(SafetyFault, match=r"expected 0x1 \(shoulder_yaw\), 0x2 \(shoulder_pitch\), "
                                          r"0x3 \(elbow\): wrong id"):
        SafetyMonitor(shared).on_frame(Routed("wrong_id", 0x12, 7, None, None))


@pytest.mark.parametrize("limit_nm", [5.0, 3.3, 10.0, 0.7])
def test_clamped_torque_decodes_within_the_limit(config, limit_nm):
    """±limit and beyond, packed by truncation and decoded by the firmware (bottom of the bin),
    never exceed the limit: −5 N·m on ±10 N·m would truncate to −5.0037 N·m."""
    motor = replace(config.motors[1], torque_limit_nm=limit_nm)
    for tau in (-2 * limit_nm, -limit_nm, -limit_nm + 1e-4, limit_nm, 2 * limit_nm):
        cmd = mc.decode_command(torque_frame(motor, tau), motor.ranges)
        assert abs(cmd.torque_nm) <= limit_nm + 1e-12, (tau, cmd.torque_nm)
        assert abs(cmd.torque_nm) >= limit_nm - 2 * 20 / 4095  # within two steps of the limit


# -- host-side guards: tracking error, the description's limits, velocity, loop stall ---------
def test_tracking_error_trips_after_n_consecutive_steps(config):
    """A joint beyond max_tracking_error_rad (0.2) trips on the 5th step in a row, not before;
    one step back within the bound restarts the count."""
    monitor = armed(config)
    monitor.q_rad[:] = Q0
    far = Q0 + np.array([0.0, 0.25, 0.0])   # joint 2 is 0.25 rad off this reference
    for _ in range(4):
        monitor.check_tracking(far)
    monitor.check_tracking(Q0)               # back within: the count restarts
    for _ in range(4):
        monitor.check_tracking(far)
    with pytest.raises(SafetyFault, match=r"joint 2 .*0\.250 rad off its reference .* 5 steps "
                                          r"in a row \(max_tracking_error_rad = 0\.2 rad\)"):
        monitor.check_tracking(far)
    assert monitor.state == TRIPPED


def test_description_limits_narrow_the_motors_file(config):
    """set_joint_limits: joint 3 limited to [0.3, 0.7] by the arm description trips at 0.75 rad
    although the motors file allows ±2.09 rad; wider description limits change nothing."""
    monitor = SafetyMonitor(config)
    monitor.set_joint_limits([-9.0, -9.0, 0.3], [9.0, 9.0, 0.7], [10.0, 10.0, 10.0])
    np.testing.assert_allclose(monitor.position_limits_rad[0], [-1.5708, -2.0944, 0.3])
    np.testing.assert_allclose(monitor.position_limits_rad[1], [1.5708, 1.0472, 0.7])
    monitor.check_reply(2, reply(q_rad=0.6, motor_id=3))
    with pytest.raises(SafetyFault, match=r"joint 3 .*position 0\.750 rad beyond its limits "
                                          r"\[0\.300, 0\.700\]"):
        monitor.check_reply(2, reply(q_rad=0.75, motor_id=3))


def test_velocity_beyond_the_description_limit_trips(config):
    """A reported 2.5 rad/s on a joint whose description allows 2 rad/s trips (the codec's
    ±30 rad/s range would let it through)."""
    monitor = SafetyMonitor(config)
    monitor.set_joint_limits([-9.0] * 3, [9.0] * 3, [2.0, 2.0, 2.0])
    ok = mc.MitReply(motor_id=1, position_rad=0.0, velocity_rad_s=1.9, torque_nm=0.0,
                     status=DISABLED, error_code=None, temperature_mos_c=30.0,
                     temperature_rotor_c=30.0)
    monitor.check_reply(0, ok)
    with pytest.raises(SafetyFault, match=r"joint 1 .*velocity 2\.50 rad/s beyond the arm's "
                                          r"limit 2 rad/s"):
        monitor.check_reply(0, replace(ok, velocity_rad_s=2.5))


def test_loop_stall_beyond_the_bound_trips(config):
    """Loop events 10 ms apart pass; a gap of 101 ms (> max_stall_s = 100 ms) trips, naming the
    gap; the gap is measured between the times given (the backend gives time.monotonic)."""
    monitor = armed(config)
    t = 1000.0
    for k in range(10):
        monitor.tick(t + 0.01 * k)
    monitor.tick(t + 0.09 + 0.099)           # 99 ms: within
    with pytest.raises(SafetyFault, match=r"host loop stalled: 101 ms between two control "
                                          r"events \(max_stall_s = 100 ms"):
        monitor.tick(t + 0.09 + 0.099 + 0.101)
    assert monitor.max_gap_s == pytest.approx(0.101)
