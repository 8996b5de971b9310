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
- no valid reply from a motor to ``stale_transactions`` commands in a row (stale: silent, late);
- at configure: a motor that did not answer, or a joint farther than
  ``safety.start_tolerance_rad`` from the start pose.

Only a reply that passed every check updates the joint's reading (:attr:`SafetyMonitor.q_rad`
…): a motor that missed a reply keeps its last valid reading, never a silent 0.0.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ama_pin.hardware import mit_codec as mc
from ama_pin.hardware.motors import MotorConfig, MotorsConfig
from ama_pin.hardware.routing import Routed

__all__ = ["SafetyFault", "SafetyMonitor", "DUPLICATE_EXCESS", "DISARMED", "ARMED", "TRIPPED",
           "torque_frame"]

DUPLICATE_EXCESS = 1  # replies beyond one per command that stop the run (when exceeded)
DISARMED, ARMED, TRIPPED = "disarmed", "armed", "tripped"


class SafetyFault(Exception):
    """A broken safety rule (the backend turns it into SafetyStop after stopping the arm)."""


def torque_frame(motor: MotorConfig, tau_motor_nm: float) -> bytes:
    """A pure-torque command (kp = kd = 0), clamped to the joint's torque limit before packing."""
    limit = motor.torque_limit_nm / motor.gear_ratio
    tau = min(max(float(tau_motor_nm), -limit), limit)
    return mc.encode_command(mc.MitCommand(torque_nm=tau), motor.ranges)


def _who(m: MotorConfig) -> str:
    return f"joint {m.joint} ({m.name}, id 0x{m.can_id:X})"


class SafetyMonitor:
    """The rules above for the motors of ``config``.

    Args:
        config: the motors file (limits, thresholds, ids).
        stale_transactions: replies missed in a row that make a motor stale (≥ 1).
        stale_after_periods: the same threshold in control periods (for the message).

    Attributes:
        state: :data:`DISARMED`, :data:`ARMED` or :data:`TRIPPED`.
        reason: the text of the fault that tripped it ("" until then).
        q_rad, dq_rad_s, tau_nm: each joint's last valid reading (joint side) [rad, rad/s, N·m].
        last_status: each motor's last reported status, error code and temperatures.
        commands, replies: frames sent to / replies received from each motor.
    """

    def __init__(self, config: MotorsConfig, stale_transactions: int = 1,
                 stale_after_periods: float | None = None):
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

    # -- events -----------------------------------------------------------------------------
    def commands_sent(self) -> None:
        """One command went to every motor (each owes one reply)."""
        self._check_live()
        for i in range(len(self.motors)):
            self.commands[i] += 1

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

    def check_reply(self, i: int, reply: mc.MitReply) -> None:
        """Status, error code, temperatures, limits and jump of motor ``i``'s reply; a reply
        that passes becomes the joint's reading."""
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
        lo, hi = m.position_limits_rad
        if not lo <= q <= hi:
            raise self._trip(f"{_who(m)}: position {q:.3f} rad beyond its limits "
                             f"[{lo:.3f}, {hi:.3f}] rad")
        if self._have_q[i] and abs(q - self.q_rad[i]) > safety.max_position_step_rad:
            raise self._trip(f"{_who(m)}: implausible jump {self.q_rad[i]:.3f} → {q:.3f} rad in "
                             "one reply (corrupted frame?)")
        self.q_rad[i], self.dq_rad_s[i], self.tau_nm[i] = q, dq, tau
        self._have_q[i] = True

    def end_transaction(self, replies: Mapping[int, tuple[mc.MitReply, float]],
                        now_s: float) -> None:
        """The replies of one transaction (index → (reply, receive time [s])): check each, then
        check that no motor is stale.

        A motor is stale when it has not answered in time to the commands of the last
        ``stale_transactions`` transactions (counted in transactions: a host that was itself
        descheduled sent no commands and does not make the motors stale).
        """
        self._check_live()
        for i, (reply, t_rx) in replies.items():
            self.check_reply(i, reply)
            self._last_rx_s[i] = t_rx
        for i, m in enumerate(self.motors):
            self._missed_run[i] = 0 if i in replies else self._missed_run[i] + 1
            if self._missed_run[i] >= self.stale_transactions:
                age = now_s - self._last_rx_s[i]
                raise self._trip(f"{_who(m)}: no valid reply to {self._missed_run[i]} commands "
                                 f"in a row ({self.stale_after_periods:g} periods; last one "
                                 f"{age * 1e3:.1f} ms ago): motor silent or replies late")

    def check_configure(self, replies: Mapping[int, tuple[mc.MitReply, float]],
                        q_start_rad, now_s: float, bus: str = "the bus") -> None:
        """The replies to the configure pings: every motor answered, each reply passes
        :meth:`check_reply`, and every joint is at the start pose (``q_start_rad`` [rad])."""
        self._check_live()
        for i, m in enumerate(self.motors):
            if i not in replies:
                raise self._trip(f"joint {m.joint} ({m.name}) did not answer on {bus} (command "
                                 f"id 0x{m.can_id:X}, reply id 0x{m.reply_id:X}): check power, "
                                 "wiring, ids and bit rate")
        self._last_rx_s[:] = now_s
        for i, (reply, _) in replies.items():
            self.check_reply(i, reply)
        tol = self.config.safety.start_tolerance_rad
        q_start = np.asarray(q_start_rad, float)
        far = np.abs(self.q_rad - q_start) > tol
        if np.any(far):
            j = int(np.argmax(far))
            raise self._trip(f"joint {self.motors[j].joint} at {self.q_rad[j]:.3f} rad, start "
                             f"pose {q_start[j]:.3f} rad (tolerance {tol:g} rad): move the arm "
                             "to the start pose")
