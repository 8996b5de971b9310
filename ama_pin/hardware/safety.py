"""The safety rules of the CAN backend, as a small state machine fed with routed replies.

No bus, no clock: the monitor is driven by events (commands sent, frames routed by
:class:`~ama_pin.hardware.routing.ReplyRouter`, the replies of one transaction with their
receive times) and raises :class:`SafetyFault` when a rule is broken. The backend then stops the
arm and raises :class:`~ama_pin.core.errors.SafetyStop` with the fault's text.

States::

    disarmed ──arm()──▶ armed          (any broken rule, from either) ──▶ tripped
    motors must report   motors must      final: every later event raises again;
    status "disabled"    report "enabled"  the monitor never re-arms

Rules (each one a :class:`SafetyFault`):

- a frame on a motor's reply id naming another id in D0 (wrong id: it would be credited to the
  wrong motor), an empty frame, a reply that does not decode (malformed, truncated);
- more replies from a motor than commands sent to it, by more than :data:`DUPLICATE_EXCESS`
  (duplicated frames, two motors with the same id; a backlog of late replies never exceeds one
  reply per command);
- a Damiao status other than the one the state expects, a Katz error code, a MOS or rotor
  temperature above ``safety.max_temperature_c``;
- a joint outside its position limits, or a jump larger than ``safety.max_position_step_rad``
  between two consecutive readings (a corrupted frame);
- a reported velocity beyond ``safety.velocity_margin`` of the velocity range, or one that
  differs from Δq/Δt of two consecutive readings by more than
  ``safety.max_velocity_mismatch_rad_s`` (the firmware wraps a velocity beyond ±VMAX to the other
  end of the range: such a reply must not reach the controller);
- armed: a measured torque that differs from the command by more than
  ``safety.torque_tracking_tolerance_nm`` on every reply of ``torque_window_transactions``
  transactions in a row (a motor that ignores its setpoints: wrong control mode);
- no valid reply from a motor to ``stale_transactions`` commands in a row (stale: silent, late);
- host side (:meth:`SafetyMonitor.set_joint_limits`, :meth:`SafetyMonitor.check_tracking`,
  :meth:`SafetyMonitor.tick`): a joint outside the arm description's position limits (the
  narrower of them and the motors file's), a joint speed above the description's velocity limit,
  a joint farther than ``safety.max_tracking_error_rad`` from the reference on
  ``safety.tracking_error_steps`` steps in a row, two loop events further apart than
  ``safety.max_stall_s`` on the monotonic clock (the host stalled: its torque was stale that
  long);
- at configure: a motor that did not answer, a joint farther than
  ``safety.start_tolerance_rad`` from the start pose, or a register problem
  (:func:`~ama_pin.hardware.registers.register_problems`: a range or a control mode that differs
  from the motors file, a TIMEOUT that did not read back).

Only a reply that passed every check updates the joint's reading (:attr:`SafetyMonitor.q_rad`
…): a motor that missed a reply keeps its last valid reading, never a silent 0.0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from ama_pin.hardware import mit_codec as mc
from ama_pin.hardware.motors import MotorConfig, MotorsConfig
from ama_pin.hardware.routing import Routed

__all__ = ["SafetyFault", "SafetyMonitor", "DUPLICATE_EXCESS", "DISARMED", "ARMED", "TRIPPED",
           "torque_frame", "damped_frame", "clamp_torque"]

DUPLICATE_EXCESS = 1  # replies beyond one per command that stop the run (when exceeded)
MIN_VELOCITY_CHECK_S = 2e-3
"""Shortest time between two readings for the Δq/Δt velocity check [s] (the frames' stamps
jitter by a fraction of a millisecond)."""
DISARMED, ARMED, TRIPPED = "disarmed", "armed", "tripped"


class SafetyFault(Exception):
    """A broken safety rule (the backend turns it into SafetyStop after stopping the arm)."""


def clamp_torque(motor: MotorConfig, tau_motor_nm: float) -> float:
    """``tau_motor_nm`` clamped to the joint's torque limit (motor side) [N·m], such that the
    firmware's decoding of its truncated 12-bit code stays within the limit too.

    Truncation floors towards the bottom of the range: −5 N·m on ±10 N·m packs to 1023 and
    decodes to −5.0037 N·m, beyond a 5 N·m limit; such a value is raised to the middle of the
    lowest code that decodes within the limit (a fraction of a step)."""
    limit = motor.torque_limit_nm / motor.gear_ratio
    tau = min(max(float(tau_motor_nm), -limit), limit)
    lo, hi = motor.ranges.torque_nm
    q = (hi - lo) / ((1 << mc.TORQUE_BITS) - 1)
    lowest_code = math.ceil((-limit - lo) / q - 1e-9)
    if math.floor((tau - lo) / q) < lowest_code:
        tau = lo + (lowest_code + 0.5) * q
    return tau


def torque_frame(motor: MotorConfig, tau_motor_nm: float) -> bytes:
    """A pure-torque command (kp = kd = 0), clamped to the joint's torque limit before packing."""
    return mc.encode_command(mc.MitCommand(torque_nm=clamp_torque(motor, tau_motor_nm)),
                             motor.ranges)


def damped_frame(motor: MotorConfig, tau_motor_nm: float, kd: float) -> bytes:
    """The damped stop's command: v_des = 0, kp = 0, damping ``kd`` [N·m·s/rad, motor side] and
    the feed-forward ``tau_motor_nm`` (clamped to the limit)."""
    return mc.encode_command(mc.MitCommand(kd=kd, torque_nm=clamp_torque(motor, tau_motor_nm)),
                             motor.ranges)


def _who(m: MotorConfig) -> str:
    return f"joint {m.joint} ({m.name}, id 0x{m.can_id:X})"


class SafetyMonitor:
    """The rules above for the motors of ``config``.

    Args:
        config: the motors file (limits, thresholds, ids).
        stale_transactions: replies missed in a row that make a motor stale (≥ 1).
        stale_after_periods: the same threshold in control periods (for the message).
        torque_window_transactions: replies in a row whose torque must all miss the command
            for the torque-tracking rule to trip (≥ 1).

    Attributes:
        state: :data:`DISARMED`, :data:`ARMED` or :data:`TRIPPED`.
        reason: the text of the fault that tripped it ("" until then).
        q_rad, dq_rad_s, tau_nm: each joint's last valid reading (joint side) [rad, rad/s, N·m].
        last_status: each motor's last reported status, error code and temperatures.
        commands, replies: frames sent to / replies received from each motor.
        tau_commanded_nm: the joint torque last commanded to each motor (torque tracking).
    """

    def __init__(self, config: MotorsConfig, stale_transactions: int = 1,
                 stale_after_periods: float | None = None, torque_window_transactions: int = 5):
        if stale_transactions < 1:
            raise ValueError(f"stale_transactions must be ≥ 1, got {stale_transactions}")
        self.config = config
        self.motors = config.motors
        self.stale_transactions = int(stale_transactions)
        self.stale_after_periods = (stale_after_periods if stale_after_periods is not None
                                    else config.safety.stale_after_periods)
        n = len(self.motors)
        self.state = DISARMED
        self.reason = ""
        self.q_rad = np.zeros(n)
        self.dq_rad_s = np.zeros(n)
        self.tau_nm = np.zeros(n)
        self._have_q = np.zeros(n, bool)
        self._last_rx_s = np.zeros(n)
        self._missed_run = [0] * n
        self.commands = [0] * n
        self.replies = [0] * n
        self.last_status: list[dict] = [{} for _ in self.motors]
        self.torque_window_transactions = max(1, int(torque_window_transactions))
        self.tau_commanded_nm = np.zeros(n)
        self._tracking = False
        self._torque_misses = [0] * n
        self._last_reading_s = np.full(n, np.nan)
        self.position_limits_rad = (np.array([m.position_limits_rad[0] for m in self.motors]),
                                    np.array([m.position_limits_rad[1] for m in self.motors]))
        self.velocity_limit_rad_s = np.full(n, np.inf)
        self._tracking_misses = np.zeros(n, int)
        self._last_tick_s: float | None = None
        self.max_gap_s = 0.0

    # -- host-side guards ---------------------------------------------------------------------
    def set_joint_limits(self, lower_rad, upper_rad, velocity_rad_s) -> None:
        """The arm description's limits (joint side, (n,) each) [rad, rad/s]: positions are
        checked against the narrower of these and the motors file's."""
        self.position_limits_rad = (np.maximum(self.position_limits_rad[0],
                                               np.asarray(lower_rad, float)),
                                    np.minimum(self.position_limits_rad[1],
                                               np.asarray(upper_rad, float)))
        self.velocity_limit_rad_s = np.asarray(velocity_rad_s, float).copy()

    def check_tracking(self, q_ref_rad) -> None:
        """The last readings against the reference ``q_ref_rad`` (n,) [rad]: a joint beyond
        ``max_tracking_error_rad`` on ``tracking_error_steps`` calls in a row trips."""
        self._check_live()
        s = self.config.safety
        err = np.abs(self.q_rad - np.asarray(q_ref_rad, float))
        self._tracking_misses = np.where(err > s.max_tracking_error_rad,
                                         self._tracking_misses + 1, 0)
        if np.any(self._tracking_misses >= s.tracking_error_steps):
            j = int(np.argmax(self._tracking_misses))
            raise self._trip(f"{_who(self.motors[j])}: {err[j]:.3f} rad off its reference "
                             f"{float(np.asarray(q_ref_rad)[j]):.3f} rad on "
                             f"{self._tracking_misses[j]} steps in a row (max_tracking_error_rad"
                             f" = {s.max_tracking_error_rad:g} rad)")

    def tick(self, now_monotonic_s: float) -> None:
        """A loop event at ``now_monotonic_s`` (``time.monotonic``) [s]: further than
        ``max_stall_s`` from the previous one trips (the host stalled)."""
        self._check_live()
        last, self._last_tick_s = self._last_tick_s, float(now_monotonic_s)
        if last is None:
            return
        gap = self._last_tick_s - last
        self.max_gap_s = max(self.max_gap_s, gap)
        if gap > self.config.safety.max_stall_s:
            raise self._trip(f"host loop stalled: {gap * 1e3:.0f} ms between two control events "
                             f"(max_stall_s = {self.config.safety.max_stall_s * 1e3:g} ms, "
                             "monotonic clock): the torque was stale that long")

    # -- state ------------------------------------------------------------------------------
    def _trip(self, reason: str) -> SafetyFault:
        self.state, self.reason = TRIPPED, reason
        return SafetyFault(reason)

    def _check_live(self) -> None:
        if self.state == TRIPPED:
            raise SafetyFault(f"safety already tripped: {self.reason}")

    def arm(self) -> None:
        """From now on every motor must report "enabled" (call just before the enable frames)."""
        self._check_live()
        self.state = ARMED

    def stand_down(self) -> None:
        """A stop in progress (damped stop): no more torque tracking; the rules still apply."""
        self._tracking = False
        self.tau_commanded_nm[:] = 0.0

    # -- events -----------------------------------------------------------------------------
    def commands_sent(self, tau_joint_nm=None) -> None:
        """One command went to every motor (each owes one reply); ``tau_joint_nm``: the joint
        torques it commands (pure-torque frames; None for special frames: no tracking)."""
        self._check_live()
        for i in range(len(self.motors)):
            self.commands[i] += 1
        self._tracking = tau_joint_nm is not None and self.state == ARMED
        if tau_joint_nm is not None:
            self.tau_commanded_nm = np.asarray(tau_joint_nm, float).copy()

    def check_registers(self, problems: list[str]) -> None:
        """Configure: the register problems of the motors (:func:`register_problems`)."""
        self._check_live()
        if problems:
            raise self._trip("; ".join(problems))

    def on_frame(self, routed: Routed) -> None:
        """A frame on one of our reply ids (late ones included): id, format and count rules."""
        self._check_live()
        if routed.kind == "empty":
            raise self._trip(f"empty reply frame on id 0x{routed.arbitration_id:X}")
        if routed.kind == "wrong_id":
            expected = ", ".join(f"0x{m.d0_id:X} ({m.name})" for m in self.motors
                                 if m.reply_id == routed.arbitration_id)
            raise self._trip(f"reply on id 0x{routed.arbitration_id:X} names motor id "
                             f"0x{routed.d0:02X} (D0), expected {expected}: wrong id, it would be "
                             "credited to the wrong motor")
        m = self.motors[routed.index]
        if routed.kind == "malformed":
            raise self._trip(f"joint {m.joint} ({m.name}): malformed reply ({routed.detail})")
        i = routed.index
        self.replies[i] += 1
        if self.replies[i] - self.commands[i] > DUPLICATE_EXCESS:
            raise self._trip(f"{_who(m)} answered more often than it was asked "
                             f"({self.replies[i]} replies to {self.commands[i]} commands): "
                             "duplicated frames, or two motors with the same id")

    def check_reply(self, i: int, reply: mc.MitReply, t_rx_s: float | None = None) -> None:
        """Status, error code, temperatures, limits, jump, velocity and torque tracking of motor
        ``i``'s reply received at ``t_rx_s`` [s]; a reply that passes becomes the joint's
        reading."""
        self._check_live()
        m = self.motors[i]
        safety = self.config.safety
        self.last_status[i] = {"status": mc.status_name(reply.status),
                               "error_code": reply.error_code,
                               "temperature_mos_c": reply.temperature_mos_c,
                               "temperature_rotor_c": reply.temperature_rotor_c}
        if reply.status is not None:
            wanted = mc.DamiaoStatus.ENABLED if self.state == ARMED else mc.DamiaoStatus.DISABLED
            if reply.status != wanted:
                raise self._trip(f"{_who(m)}: motor reports status "
                                 f"'{mc.status_name(reply.status)}' "
                                 f"(expected '{mc.status_name(int(wanted))}')")
        if reply.error_code:
            raise self._trip(f"{_who(m)}: motor reports error code 0x{reply.error_code:02X}")
        for label, temp in (("MOS", reply.temperature_mos_c),
                            ("rotor", reply.temperature_rotor_c)):
            if temp is not None and temp > safety.max_temperature_c:
                raise self._trip(f"{_who(m)}: {label} temperature {temp:.0f} °C above "
                                 f"{safety.max_temperature_c:.0f} °C")
        q, dq, tau = m.motor_to_joint(reply.position_rad, reply.velocity_rad_s, reply.torque_nm)
        lo, hi = self.position_limits_rad[0][i], self.position_limits_rad[1][i]
        if not lo <= q <= hi:
            raise self._trip(f"{_who(m)}: position {q:.3f} rad beyond its limits "
                             f"[{lo:.3f}, {hi:.3f}] rad")
        if self._have_q[i] and abs(q - self.q_rad[i]) > safety.max_position_step_rad:
            raise self._trip(f"{_who(m)}: implausible jump {self.q_rad[i]:.3f} → {q:.3f} rad in "
                             "one reply (corrupted frame?)")
        if abs(dq) > self.velocity_limit_rad_s[i]:
            raise self._trip(f"{_who(m)}: velocity {dq:.2f} rad/s beyond the arm's limit "
                             f"{self.velocity_limit_rad_s[i]:g} rad/s")
        self._check_velocity(i, m, reply, q, dq, t_rx_s)
        self._check_torque(i, m, tau)
        self.q_rad[i], self.dq_rad_s[i], self.tau_nm[i] = q, dq, tau
        self._have_q[i] = True
        if t_rx_s is not None:
            self._last_reading_s[i] = t_rx_s

    def _check_velocity(self, i: int, m: MotorConfig, reply: mc.MitReply, q: float, dq: float,
                        t_rx_s: float | None) -> None:
        """|v| within the range margin, and v consistent with Δq/Δt (a wrapped velocity)."""
        safety = self.config.safety
        lo, hi = m.ranges.velocity_rad_s
        v = reply.velocity_rad_s
        if not lo * safety.velocity_margin <= v <= hi * safety.velocity_margin:
            raise self._trip(f"{_who(m)}: velocity {v:.2f} rad/s beyond {safety.velocity_margin:g}"
                             f" of its range [{lo:g}, {hi:g}] rad/s (the firmware wraps beyond "
                             "±VMAX: an overspeed or a wrapped reply)")
        t_prev = self._last_reading_s[i]
        if t_rx_s is None or not self._have_q[i] or not np.isfinite(t_prev):
            return
        dt = t_rx_s - t_prev
        if dt < MIN_VELOCITY_CHECK_S:  # too short a baseline for Δq/Δt against stamp jitter
            return
        v_fd = (q - self.q_rad[i]) / dt
        tolerance = safety.max_velocity_mismatch_rad_s + 0.5 * abs(v_fd)
        if abs(dq - v_fd) > tolerance:
            raise self._trip(f"{_who(m)}: velocity {dq:.2f} rad/s inconsistent with the position "
                             f"change ({v_fd:.2f} rad/s over {dt * 1e3:.1f} ms; tolerance "
                             f"{tolerance:.2g} rad/s): a wrapped reply")

    def _check_torque(self, i: int, m: MotorConfig, tau_measured: float) -> None:
        """Armed, streaming torque: the measured torque follows the command."""
        if not self._tracking:
            self._torque_misses[i] = 0
            return
        tol = self.config.safety.torque_tracking_tolerance_nm
        error = tau_measured - self.tau_commanded_nm[i]
        self._torque_misses[i] = self._torque_misses[i] + 1 if abs(error) > tol else 0
        if self._torque_misses[i] >= self.torque_window_transactions:
            raise self._trip(f"{_who(m)}: measured torque {tau_measured:+.2f} N·m does not "
                             f"follow the command {self.tau_commanded_nm[i]:+.2f} N·m (off by more "
                             f"than {tol:g} N·m on {self._torque_misses[i]} replies in a row): the "
                             "motor ignores its setpoints — is it in MIT mode (CTRL_MODE)?")

    def end_transaction(self, replies: Mapping[int, tuple], now_s: float) -> None:
        """The replies of one transaction (index → (reply, receive time [s][, the frame's bus
        time stamp [s], used for Δq/Δt])): check each, then check that no motor is stale.

        A motor is stale when it has not answered in time to the commands of the last
        ``stale_transactions`` transactions (counted in transactions: a host that was itself
        descheduled sent no commands and does not make the motors stale).
        """
        self._check_live()
        for i, (reply, t_rx, *stamp) in replies.items():
            self.check_reply(i, reply, stamp[0] if stamp else t_rx)
            self._last_rx_s[i] = t_rx
        for i, m in enumerate(self.motors):
            self._missed_run[i] = 0 if i in replies else self._missed_run[i] + 1
            if self._missed_run[i] >= self.stale_transactions:
                age = now_s - self._last_rx_s[i]
                raise self._trip(f"{_who(m)}: no valid reply to {self._missed_run[i]} commands "
                                 f"in a row ({self.stale_after_periods:g} periods; last one "
                                 f"{age * 1e3:.1f} ms ago): motor silent or replies late")

    def check_configure(self, replies: Mapping[int, tuple[mc.MitReply, float]],
                        q_start_rad, now_s: float, bus: str = "the bus",
                        check_pose: bool = True) -> None:
        """The replies to the configure pings: every motor answered, each reply passes
        :meth:`check_reply`, and (``check_pose``: hand placement) every joint is at the start
        pose (``q_start_rad`` [rad])."""
        self._check_live()
        for i, m in enumerate(self.motors):
            if i not in replies:
                raise self._trip(f"joint {m.joint} ({m.name}) did not answer on {bus} (command "
                                 f"id 0x{m.can_id:X}, reply id 0x{m.reply_id:X}): check power, "
                                 "wiring, ids and bit rate")
        self._last_rx_s[:] = now_s
        for i, (reply, t_rx, *stamp) in replies.items():
            self.check_reply(i, reply, stamp[0] if stamp else t_rx)
        if not check_pose:
            return
        tol = self.config.safety.start_tolerance_rad
        q_start = np.asarray(q_start_rad, float)
        far = np.abs(self.q_rad - q_start) > tol
        if np.any(far):
            j = int(np.argmax(far))
            raise self._trip(f"joint {self.motors[j].joint} at {self.q_rad[j]:.3f} rad, start "
                             f"pose {q_start[j]:.3f} rad (tolerance {tol:g} rad): move the arm "
                             "to the start pose")
