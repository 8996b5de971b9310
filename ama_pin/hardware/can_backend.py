"""The CAN backend: three MIT-mode joint motors on python-can behind the Backend protocol.

Lifecycle (ros2_control's): :meth:`CanBackend.start` = configure (open the bus, ping every motor
with a disable frame, check ids, status, temperatures, positions inside the limits and near the
start pose) + activate (zero command, enable, check status, hold torque) → :meth:`step` at the
control period → :meth:`stop` = deactivate (kp = kd = τ = 0, then disable, then close the bus) on
the end of the run, on any fault, exception, Ctrl-C or SIGTERM (and at interpreter exit if
nobody called it; Ctrl-C and SIGTERM are ignored while the disable frames go out). It never
re-enables by itself: a stopped backend cannot be started again.

One control cycle (period P, absolute deadlines t0 + k·P on ``time.perf_counter``), with two
transactions per cycle (default up to 250 Hz)::

    step(τ_k):  apply  — send τ_k (clamped to the joint limit, then packed) to every motor,
                         read the replies (checked, not used as the measurement)
                wait   — until the deadline t0 + (k+1)·P
                sample — resend τ_k (the torque held anyway) to poll the state at the deadline;
                         these replies are the measurement at t = (k+1)·P

MIT-mode motors only answer a command, so polling at the deadline is what gives a measurement at
the control instant. Two transactions cost 3 × 2 × (command + reply) ≈ 1.5–2 ms of bus time per
cycle (15–20 % of a 1 Mbit/s bus at 100 Hz); above 250 Hz the cycle has one transaction: τ_k is
sent at the deadline and its reply is the measurement (the torque then acts up to one period
later than in simulation).

Every reply is routed by (arbitration id, id in D0) and checked; a fault stops the arm safely and
then raises :class:`~ama_pin.core.errors.SafetyStop`:

- no valid reply from a motor to the commands of ``stale_after_periods`` periods (silent, late);
- a reply on a motor's reply id naming another id (wrong id), or a malformed/truncated frame;
- more replies from a motor than commands sent to it (by more than 1: duplicated frames, two
  nodes with the same id; a backlog of late replies never exceeds one reply per command);
- a status other than "enabled" (Damiao nibble), a Katz error code, a temperature too high;
- a joint outside its position limits, or an implausible position jump (corrupted frame).

Error frames, frames of other nodes and late replies (received after their transaction closed,
or stamped before the command of the current one) are counted and ignored: a late reply is old
and never becomes the measurement.
"""

from __future__ import annotations

import atexit
import logging
import os
import signal
import sys
import threading
import time

import numpy as np

from ama_pin.core.protocols import Measurement
from ama_pin.core.errors import ConfigError, RunFailed, SafetyStop
from ama_pin.hardware import mit_codec as mc
from ama_pin.hardware.motors import MotorConfig, MotorsConfig
from ama_pin.hardware.timing import LoopTiming, wait_until

log = logging.getLogger(__name__)

LIMP_WARNING = ("motors disabled: the arm is now LIMP and falls under gravity — support it "
                "before the next run")
CONFIGURE_TIMEOUT_S = 0.05
DUPLICATE_EXCESS = 1  # replies beyond one per command that stop the run (when exceeded)


class _Fault(Exception):
    """Internal: a fault detected while reading replies (turned into SafetyStop after stopping)."""


class CanBackend:
    """MIT-mode torque streaming to the joint motors over python-can.

    Args:
        config: the motors file (:func:`ama_pin.hardware.motors.load_motors`).
        control_period_s: control period [s] (100 Hz default; ≤ 500 Hz advised).
        interface: python-can interface (default: the motors file's, e.g. "socketcan").
        channel: CAN channel (default: the motors file's, e.g. "can0").
        emulator: optional device started before the bus opens (``start(q_start_rad)``) and
            stopped after it closes (``stop()``): the motor emulator of ``--emulate``.
        spin_s: the last part of each wait is polled instead of slept [s].
        install_sigterm: turn SIGTERM into KeyboardInterrupt during the run (main thread only),
            so that the loop deactivates the motors.
        stale_after_periods: overrides the motors file's staleness threshold (benchmarks of the
            in-process emulator on a loaded machine).
        reply_timeout_s: overrides the motors file's reply window [s].
        realtime_priority: run the loop thread (and threads it starts, the emulator) under
            SCHED_FIFO at this priority (1–99) from start to stop; needs root or CAP_SYS_NICE —
            without it a warning is logged and the run goes on at normal priority.
    """

    name = "can"

    def __init__(self, config: MotorsConfig, control_period_s: float = 0.01,
                 interface: str | None = None, channel: str | None = None, emulator=None,
                 spin_s: float = 2e-4, install_sigterm: bool = True,
                 stale_after_periods: float | None = None,
                 realtime_priority: int | None = None, reply_timeout_s: float | None = None):
        if not 0.0 < control_period_s <= 1.0:
            raise ValueError(f"control_period_s must be in (0, 1] s, got {control_period_s}")
        self.config = config
        self.motors: tuple[MotorConfig, ...] = config.motors
        self.control_period_s = float(control_period_s)
        self.interface = interface or config.bus.interface
        self.channel = channel or config.bus.channel
        self.emulator = emulator
        self.spin_s = spin_s
        self.install_sigterm = install_sigterm
        self.realtime_priority = realtime_priority or config.loop.realtime_priority or None
        self.realtime = False  # whether SCHED_FIFO was granted
        self._old_sched = None
        s = config.safety
        self.transactions_per_cycle = config.loop.resolve(self.control_period_s)
        self.reply_timeout_s = reply_timeout_s or s.reply_timeout_s
        if self.transactions_per_cycle * self.reply_timeout_s >= self.control_period_s:
            raise ConfigError("safety.reply_timeout_s",
                              f"{self.transactions_per_cycle} transaction(s) of "
                              f"{self.reply_timeout_s * 1e3:g} ms do not fit in a "
                              f"{self.control_period_s * 1e3:g} ms period", config.source)
        self.stale_after_periods = stale_after_periods or s.stale_after_periods
        self.stale_transactions = max(1, int(round(self.stale_after_periods
                                                   * self.transactions_per_cycle)))
        self.torque_limit_nm = config.torque_limit_nm
        self.timing = LoopTiming(self.control_period_s, 0.05 * self.control_period_s)
        self.counters = {"frames_sent": 0, "frames_received": 0, "error_frames": 0,
                         "foreign_frames": 0, "late_replies": 0, "missed_replies": 0,
                         "duplicate_replies": 0,
                         "skipped_deadlines": 0}
        self._reply_ids = {m.reply_id for m in self.motors}
        self._bus = None
        self._state = "new"  # new → configured → active → stopped
        self._enabled = False
        self._stop_reason = ""
        self._k = 0
        self._slot = 0
        self._t0 = 0.0
        self._tau_motor = np.zeros(len(self.motors))
        self._q = np.zeros(len(self.motors))
        self._dq = np.zeros(len(self.motors))
        self._tau_meas = np.zeros(len(self.motors))
        self._last_rx = np.zeros(len(self.motors))
        self._have_q = np.zeros(len(self.motors), bool)
        self._commands = [0] * len(self.motors)  # frames sent to each motor (each gets a reply)
        self._replies = [0] * len(self.motors)   # replies received from each motor
        self._missed_run = [0] * len(self.motors)
        self._old_sigterm = None
        self.last_status: list[dict] = [{} for _ in self.motors]

    # -- bus ------------------------------------------------------------------------------
    def _open_bus(self) -> None:
        import can  # lazy: only CAN users need python-can

        self._can = can
        try:
            self._bus = can.Bus(interface=self.interface, channel=self.channel,
                                bitrate=self.config.bus.bitrate, receive_own_messages=False)
        except (can.CanError, OSError, ValueError) as exc:
            raise RunFailed(f"cannot open CAN bus {self.interface}:{self.channel} ({exc}); on the "
                            "Pi: ip link set can0 up type can bitrate 1000000 restart-ms 100") from exc

    def _send(self, motor: MotorConfig, data: bytes) -> float:
        msg = self._can.Message(arbitration_id=motor.can_id, data=data, is_extended_id=False)
        t = time.perf_counter()
        self._bus.send(msg, timeout=self.reply_timeout_s)
        self.counters["frames_sent"] += 1
        return t

    def _command_bytes(self, i: int, tau_motor_nm: float) -> bytes:
        """A pure-torque command (kp = kd = 0) clamped to the joint's limit before packing."""
        m = self.motors[i]
        limit = m.torque_limit_nm / m.gear_ratio
        tau = min(max(float(tau_motor_nm), -limit), limit)
        return mc.encode_command(mc.MitCommand(torque_nm=tau), m.ranges)

    # -- receiving ------------------------------------------------------------------------
    def _route(self, msg) -> tuple[int, mc.MitReply] | None:
        """(motor index, reply) of a frame from one of our motors; None for frames to ignore."""
        if msg.is_error_frame:
            self.counters["error_frames"] += 1
            return None
        if msg.is_extended_id or msg.is_remote_frame or msg.arbitration_id not in self._reply_ids:
            self.counters["foreign_frames"] += 1
            return None
        data = bytes(msg.data)
        if not data:
            raise _Fault(f"empty reply frame on id 0x{msg.arbitration_id:X}")
        index = self.config.route(msg.arbitration_id, data[0])
        if index is None:
            expected = ", ".join(f"0x{m.d0_id:X} ({m.name})" for m in self.motors
                                 if m.reply_id == msg.arbitration_id)
            raise _Fault(f"reply on id 0x{msg.arbitration_id:X} names motor id 0x{data[0]:02X} "
                         f"(D0), expected {expected}: wrong id, it would be credited to the "
                         "wrong motor")
        m = self.motors[index]
        try:
            return index, mc.decode_reply(data, m.ranges, m.protocol)
        except mc.FrameError as exc:
            raise _Fault(f"joint {m.joint} ({m.name}): malformed reply ({exc})") from None

    def _drain(self) -> None:
        """Read what arrived between transactions: late replies (counted, never used)."""
        while (msg := self._bus.recv(timeout=0)) is not None:
            self.counters["frames_received"] += 1
            routed = self._route(msg)
            if routed is not None:
                self.counters["late_replies"] += 1
                self._count_reply(routed[0])

    def _count_reply(self, index: int) -> None:
        """Every command gets one reply; more replies than commands is a duplicating source."""
        self._replies[index] += 1
        excess = self._replies[index] - self._commands[index]
        if excess > DUPLICATE_EXCESS:
            m = self.motors[index]
            raise _Fault(f"joint {m.joint} ({m.name}, id 0x{m.can_id:X}) answered more often than "
                         f"it was asked ({self._replies[index]} replies to {self._commands[index]} "
                         "commands): duplicated frames, or two motors with the same id")

    def _transaction(self, frames: list[bytes], timeout_s: float) -> dict[int, tuple[mc.MitReply, float]]:
        """Send one frame per motor, collect at most one reply each until ``timeout_s``."""
        self._drain()
        wall_sent = time.time()  # the clock of msg.timestamp (virtual bus; socketcan kernel stamp)
        t_sent = [self._send(m, data) for m, data in zip(self.motors, frames)]
        for i in range(len(self.motors)):
            self._commands[i] += 1
        replies: dict[int, tuple[mc.MitReply, float]] = {}
        end = t_sent[0] + timeout_s
        while True:
            remaining = end - time.perf_counter()
            if len(replies) == len(self.motors):
                remaining = 0.0  # all in: one last non-blocking sweep catches duplicates
            msg = self._bus.recv(timeout=max(remaining, 0.0))
            if msg is None:
                if remaining <= 0:
                    break
                continue
            t_rx = time.perf_counter()
            self.counters["frames_received"] += 1
            routed = self._route(msg)
            if routed is None:
                continue
            index, reply = routed
            self._count_reply(index)
            if msg.timestamp < wall_sent:  # on the bus before our command: a late reply
                self.counters["late_replies"] += 1
                continue
            if index in replies:  # keep the newer one; the older may answer an earlier command
                self.counters["duplicate_replies"] += 1
            else:
                self.timing.record_latency(t_rx - t_sent[index])
            replies[index] = (reply, t_rx)
        self.counters["missed_replies"] += len(self.motors) - len(replies)
        return replies

    # -- checks ---------------------------------------------------------------------------
    def _check_reply(self, i: int, reply: mc.MitReply, expect_enabled: bool) -> None:
        m = self.motors[i]
        who = f"joint {m.joint} ({m.name}, id 0x{m.can_id:X})"
        self.last_status[i] = {"status": mc.status_name(reply.status), "error_code": reply.error_code,
                               "temperature_mos_c": reply.temperature_mos_c,
                               "temperature_rotor_c": reply.temperature_rotor_c}
        if reply.status is not None:
            wanted = mc.DamiaoStatus.ENABLED if expect_enabled else mc.DamiaoStatus.DISABLED
            if reply.status != wanted:
                raise _Fault(f"{who}: motor reports status '{mc.status_name(reply.status)}' "
                             f"(expected '{mc.status_name(int(wanted))}')")
        if reply.error_code:
            raise _Fault(f"{who}: motor reports error code 0x{reply.error_code:02X}")
        for label, temp in (("MOS", reply.temperature_mos_c), ("rotor", reply.temperature_rotor_c)):
            if temp is not None and temp > self.config.safety.max_temperature_c:
                raise _Fault(f"{who}: {label} temperature {temp:.0f} °C above "
                             f"{self.config.safety.max_temperature_c:.0f} °C")
        q, dq, tau = m.motor_to_joint(reply.position_rad, reply.velocity_rad_s, reply.torque_nm)
        lo, hi = m.position_limits_rad
        if not lo <= q <= hi:
            raise _Fault(f"{who}: position {q:.3f} rad beyond its limits [{lo:.3f}, {hi:.3f}] rad")
        if self._have_q[i] and abs(q - self._q[i]) > self.config.safety.max_position_step_rad:
            raise _Fault(f"{who}: implausible jump {self._q[i]:.3f} → {q:.3f} rad in one reply "
                         "(corrupted frame?)")
        self._q[i], self._dq[i], self._tau_meas[i] = q, dq, tau
        self._have_q[i] = True

    def _accept(self, replies: dict, expect_enabled: bool) -> None:
        """Check each reply, refresh the state, then check that no motor is stale.

        A motor is stale when it has not answered in time to the commands of the last
        ``stale_after_periods`` periods (counted in transactions: a host that was itself
        descheduled sent no commands and does not make the motors stale — its stalls are
        counted in the timing statistics instead).
        """
        now = time.perf_counter()
        for i, (reply, t_rx) in replies.items():
            self._check_reply(i, reply, expect_enabled)
            self._last_rx[i] = t_rx
        for i, m in enumerate(self.motors):
            self._missed_run[i] = 0 if i in replies else self._missed_run[i] + 1
            if self._missed_run[i] >= self.stale_transactions:
                age = now - self._last_rx[i]
                raise _Fault(f"joint {m.joint} ({m.name}, id 0x{m.can_id:X}): no valid reply to "
                             f"{self._missed_run[i]} commands in a row "
                             f"({self.stale_after_periods:g} periods; last one "
                             f"{age * 1e3:.1f} ms ago): motor silent or replies late")

    def _fail(self, reason: str) -> SafetyStop:
        """Make the arm safe, then return the SafetyStop to raise."""
        t_s = self._k * self.control_period_s if self._state == "active" else None
        self.stop(reason)
        return SafetyStop(reason, t_s)

    # -- lifecycle ------------------------------------------------------------------------
    def _configure(self, q_start_rad: np.ndarray) -> None:
        self._open_bus()
        replies = self._transaction([mc.EXIT_MOTOR_MODE] * len(self.motors), CONFIGURE_TIMEOUT_S)
        for i, m in enumerate(self.motors):
            if i not in replies:
                raise _Fault(f"joint {m.joint} ({m.name}) did not answer on "
                             f"{self.interface}:{self.channel} (command id 0x{m.can_id:X}, reply "
                             f"id 0x{m.reply_id:X}): check power, wiring, ids and bit rate")
        self._last_rx[:] = time.perf_counter()
        for i, (reply, _) in replies.items():
            self._check_reply(i, reply, expect_enabled=False)
        tol = self.config.safety.start_tolerance_rad
        far = np.abs(self._q - q_start_rad) > tol
        if np.any(far):
            j = int(np.argmax(far))
            raise _Fault(f"joint {self.motors[j].joint} at {self._q[j]:.3f} rad, start pose "
                         f"{q_start_rad[j]:.3f} rad (tolerance {tol:g} rad): move the arm to "
                         "the start pose")
        self._state = "configured"

    def _activate(self, tau_hold_nm: np.ndarray) -> Measurement:
        n = len(self.motors)
        zero = [self._command_bytes(i, 0.0) for i in range(n)]
        self._accept(self._transaction(zero, CONFIGURE_TIMEOUT_S), expect_enabled=False)
        print("ama: enabling the joint motors; on any stop they are disabled and the arm goes "
              "limp", file=sys.stderr)
        self._enabled = True
        self._accept(self._transaction([mc.ENTER_MOTOR_MODE] * n, CONFIGURE_TIMEOUT_S),
                     expect_enabled=True)
        self._state = "active"
        self._tau_motor = np.array([m.joint_to_motor_torque(t) for m, t in
                                    zip(self.motors, np.clip(tau_hold_nm, -self.torque_limit_nm,
                                                             self.torque_limit_nm))])
        self._t0 = time.perf_counter()
        self._accept(self._cycle_transaction(), expect_enabled=True)
        return self._measurement()

    def _cycle_transaction(self) -> dict:
        frames = [self._command_bytes(i, t) for i, t in enumerate(self._tau_motor)]
        return self._transaction(frames, self.reply_timeout_s)

    def _measurement(self) -> Measurement:
        return Measurement(self._k * self.control_period_s, self._q.copy(), self._dq.copy(),
                           self._tau_meas.copy())

    def start(self, q_start_rad, tau_hold_nm) -> Measurement:
        """Configure and activate; return the measurement at t = 0 (see the module docstring).

        Raises:
            SafetyStop: a motor did not answer, reports a fault, is too hot, or the arm is not at
                the start pose (the motors are left disabled).
            RunFailed: the bus cannot be opened, or this backend was already used.
        """
        if self._state != "new":
            raise RunFailed(f"CanBackend cannot be started twice (state {self._state}); it never "
                            "re-enables by itself: make a new backend")
        q_start = np.asarray(q_start_rad, float)
        self._install_sigterm()
        atexit.register(self._stop_at_exit)  # even a forgotten stop() disables the motors
        self._enter_realtime()
        try:
            if self.emulator is not None:
                self.emulator.start(q_start)
            self._configure(q_start)
            return self._activate(np.asarray(tau_hold_nm, float))
        except _Fault as exc:
            raise self._fail(str(exc)) from None
        except BaseException as exc:
            self.stop(f"start failed: {type(exc).__name__}: {exc}")
            raise

    def step(self, tau_nm) -> Measurement:
        """Apply ``tau_nm`` [N·m] now, wait for the next deadline, return the state there."""
        if self._state != "active":
            raise RunFailed(f"CanBackend.step in state {self._state} ({self._stop_reason})")
        tau = np.asarray(tau_nm, float)
        if tau.shape != self._q.shape or not np.all(np.isfinite(tau)):
            raise self._fail(f"invalid torque command {tau}")
        tau = np.clip(tau, -self.torque_limit_nm, self.torque_limit_nm)
        self._tau_motor = np.array([m.joint_to_motor_torque(t) for m, t in zip(self.motors, tau)])
        try:
            if self.transactions_per_cycle == 2:
                self._accept(self._cycle_transaction(), expect_enabled=True)  # apply now
            self._k += 1
            deadline = self._next_deadline()
            woke = wait_until(deadline, self.spin_s)
            self.timing.record_tick(deadline, woke)
            self._accept(self._cycle_transaction(), expect_enabled=True)  # sample (+ apply)
        except _Fault as exc:
            raise self._fail(str(exc)) from None
        except self._can.CanError as exc:
            raise self._fail(f"CAN error while streaming: {exc}") from None
        return self._measurement()

    def _next_deadline(self) -> float:
        """The deadline of this cycle on the grid t0 + k·P (no drift).

        A cycle entered after its deadline is an overrun; one more than half a period late skips
        to the next future slot of the grid (counted) instead of firing a burst of catch-up cycles.
        """
        period = self.control_period_s
        self._slot += 1
        deadline = self._t0 + self._slot * period
        now = time.perf_counter()
        if now > deadline:
            self.timing.overruns += 1
            if now > deadline + 0.5 * period:
                skip = int(np.ceil((now - deadline) / period - 0.5))
                self._slot += skip
                self.counters["skipped_deadlines"] += skip
                deadline += skip * period
        return deadline

    def stop(self, reason: str) -> None:
        """kp = kd = τ = 0 to every motor, then disable them, then close the bus. Never raises."""
        if self._state == "stopped":
            return
        was_enabled = self._enabled
        self._state = "stopped"
        self._stop_reason = reason
        self._enabled = False
        atexit.unregister(self._stop_at_exit)
        masked = self._mask_signals()  # a second Ctrl-C must not cut the disable frames short
        try:
            if self._bus is not None:
                self._send_safe_frames()
        finally:
            self._close()
            self._restore_signals(masked)
            self._restore_sigterm()
            self._leave_realtime()
            if was_enabled:
                log.warning("%s (%s)", LIMP_WARNING, reason)
                print(f"ama: {LIMP_WARNING} (reason: {reason})", file=sys.stderr)

    def _stop_at_exit(self) -> None:
        self.stop("interpreter exit")

    @staticmethod
    def _mask_signals() -> dict:
        if threading.current_thread() is not threading.main_thread():
            return {}
        return {sig: signal.signal(sig, signal.SIG_IGN) for sig in (signal.SIGINT, signal.SIGTERM)}

    @staticmethod
    def _restore_signals(masked: dict) -> None:
        for sig, handler in masked.items():
            signal.signal(sig, handler)

    def _send_safe_frames(self) -> None:
        for frames in ([self._command_bytes(i, 0.0) for i in range(len(self.motors))],
                       [mc.EXIT_MOTOR_MODE] * len(self.motors)):
            for m, data in zip(self.motors, frames):
                try:
                    self._send(m, data)
                except (self._can.CanError, OSError) as exc:
                    log.error("could not send the safe frame to joint %d: %s", m.joint, exc)

    def _close(self) -> None:
        if self._bus is not None:
            bus, self._bus = self._bus, None
            try:
                bus.shutdown()
            except (self._can.CanError, OSError) as exc:
                log.error("bus shutdown failed: %s", exc)
        if self.emulator is not None:
            try:
                self.emulator.stop()
            except RuntimeError as exc:
                log.error("emulator stop failed: %s", exc)

    def _enter_realtime(self) -> None:
        if self.realtime_priority is None or not hasattr(os, "sched_setscheduler"):
            return
        try:
            old = (os.sched_getscheduler(0), os.sched_getparam(0))
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.realtime_priority))
            self._old_sched = old
            self.realtime = True
        except (PermissionError, OSError) as exc:
            log.warning("SCHED_FIFO %d refused (%s): running at normal priority",
                        self.realtime_priority, exc)

    def _leave_realtime(self) -> None:
        if self._old_sched is not None:
            policy, param = self._old_sched
            self._old_sched = None
            try:
                os.sched_setscheduler(0, policy, param)
            except OSError as exc:
                log.error("could not restore the scheduling policy: %s", exc)

    def _install_sigterm(self) -> None:
        if not self.install_sigterm or threading.current_thread() is not threading.main_thread():
            return

        def on_sigterm(signum, frame):
            raise KeyboardInterrupt("SIGTERM")

        self._old_sigterm = signal.signal(signal.SIGTERM, on_sigterm)

    def _restore_sigterm(self) -> None:
        if self._old_sigterm is not None:
            signal.signal(signal.SIGTERM, self._old_sigterm)
            self._old_sigterm = None

    @property
    def stopped(self) -> bool:
        """Whether :meth:`stop` has run."""
        return self._state == "stopped"

    def stats(self) -> dict:
        """Timing (period error, jitter, deadline misses, latency) and frame counters."""
        return {"backend": self.name, "interface": self.interface, "channel": str(self.channel),
                "control_steps": self._k, "sched_fifo": self.realtime,
                "transactions_per_cycle": self.transactions_per_cycle,
                "reply_timeout_s": self.reply_timeout_s,
                "stale_after_periods": self.stale_after_periods,
                **self.timing.summary(), **self.counters,
                "motor_status": self.last_status, "stop_reason": self._stop_reason}
