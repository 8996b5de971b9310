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

Composition: the bus is a :class:`~ama_pin.hardware.transport.CanTransport`; every frame
received is routed by (arbitration id, id in D0) by a
:class:`~ama_pin.hardware.routing.ReplyRouter` and judged by a
:class:`~ama_pin.hardware.safety.SafetyMonitor` (stale, wrong-id, malformed and duplicated
replies, status, temperature, joint limits, jumps, the start pose — the rules are listed there).
A broken rule stops the arm safely and then raises :class:`~ama_pin.core.errors.SafetyStop`.
Error frames, frames of other nodes and late replies (received after their transaction closed,
or stamped before the command of the current one) are counted and ignored: a late reply is old
and never becomes the measurement.

Reporting goes through ``logging`` only: enabling the motors and the limp arm after a stop are
WARNING records of this module's logger (the ``ama`` command shows them on stderr).
"""

from __future__ import annotations

import atexit
import logging
import time
from contextlib import ExitStack

import numpy as np

from ama_pin.core.errors import ConfigError, RunFailed, SafetyStop
from ama_pin.core.interrupts import sigterm_as_interrupt, signals_ignored
from ama_pin.core.protocols import Measurement
from ama_pin.hardware import mit_codec as mc
from ama_pin.hardware.motors import MotorConfig, MotorsConfig
from ama_pin.hardware.routing import ReplyRouter
from ama_pin.hardware.safety import SafetyFault, SafetyMonitor, torque_frame
from ama_pin.hardware.timing import DeadlineGrid, LoopTiming, sched_fifo, wait_until
from ama_pin.hardware.transport import CanTransport

__all__ = ["CanBackend", "LIMP_WARNING", "ENABLE_WARNING", "CONFIGURE_TIMEOUT_S"]

log = logging.getLogger(__name__)

LIMP_WARNING = ("motors disabled: the arm is now LIMP and falls under gravity — support it "
                "before the next run")
ENABLE_WARNING = ("enabling the joint motors; on any stop they are disabled and the arm goes "
                  "limp")
CONFIGURE_TIMEOUT_S = 0.05


class CanBackend:
    """MIT-mode torque streaming to the joint motors over python-can.

    Composed of a :class:`~ama_pin.hardware.transport.CanTransport` (the bus), a
    :class:`~ama_pin.hardware.routing.ReplyRouter` (which motor a frame is from) and a
    :class:`~ama_pin.hardware.safety.SafetyMonitor` (the fault rules); this class holds the
    lifecycle and the fixed-rate cycle.

    Args:
        config: the motors file (:func:`ama_pin.hardware.motors.load_motors`).
        control_period_s: control period [s] (100 Hz default; ≤ 500 Hz advised).
        interface: python-can interface (default: the motors file's, e.g. "socketcan").
        channel: CAN channel (default: the motors file's, e.g. "can0").
        emulator: optional device started before the bus opens (``start(q_start_rad)``) and
            stopped after it closes (``stop()``): the motor emulator of ``--emulate``.
        spin_s: the last part of each wait is polled instead of slept [s].
        install_sigterm: turn SIGTERM into KeyboardInterrupt from start to stop
            (:func:`ama_pin.core.interrupts.sigterm_as_interrupt`; main thread only), so that
            the loop deactivates the motors.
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
        s = config.safety
        self.transactions_per_cycle = config.loop.resolve(self.control_period_s)
        self.reply_timeout_s = reply_timeout_s or s.reply_timeout_s
        if self.transactions_per_cycle * self.reply_timeout_s >= self.control_period_s:
            raise ConfigError("safety.reply_timeout_s",
                              f"{self.transactions_per_cycle} transaction(s) of "
                              f"{self.reply_timeout_s * 1e3:g} ms do not fit in a "
                              f"{self.control_period_s * 1e3:g} ms period", config.source)
        self.stale_after_periods = stale_after_periods or s.stale_after_periods
        stale_transactions = max(1, int(round(self.stale_after_periods
                                              * self.transactions_per_cycle)))
        self.torque_limit_nm = config.torque_limit_nm
        self.timing = LoopTiming(self.control_period_s, 0.05 * self.control_period_s)
        self.deadlines = DeadlineGrid(self.control_period_s, self.timing)
        self.transport = CanTransport(self.interface, self.channel, config.bus.bitrate,
                                      send_timeout_s=self.reply_timeout_s)
        self.router = ReplyRouter(config)
        self.safety = SafetyMonitor(config, stale_transactions, self.stale_after_periods)
        self.replies = {"late_replies": 0, "missed_replies": 0, "duplicate_replies": 0}
        self._state = "new"  # new → configured → active → stopped
        self._enabled = False
        self._stop_reason = ""
        self._k = 0
        self._tau_motor = np.zeros(len(self.motors))
        self._scope = ExitStack()  # SIGTERM handler and SCHED_FIFO, from start to stop

    @property
    def stale_transactions(self) -> int:
        """Transactions without a valid reply that make a motor stale."""
        return self.safety.stale_transactions

    @property
    def last_status(self) -> list[dict]:
        """Each motor's last reported status, error code and temperatures."""
        return self.safety.last_status

    @property
    def counters(self) -> dict:
        """Frame counters: sent, received, error, foreign, late, missed, duplicate; skipped
        deadlines."""
        return {"frames_sent": self.transport.frames_sent,
                "frames_received": self.transport.frames_received, **self.router.counters,
                **self.replies, "skipped_deadlines": self.deadlines.skipped}

    # -- transactions -----------------------------------------------------------------------
    def _receive(self, timeout_s: float):
        """(frame, routed or None, receive time) of the next frame, or None after the timeout."""
        msg = self.transport.recv(timeout_s)
        if msg is None:
            return None
        t_rx = time.perf_counter()
        return msg, self.router.route(msg), t_rx

    def _drain(self) -> None:
        """Read what arrived between transactions: late replies (counted, never used)."""
        while (got := self._receive(0.0)) is not None:
            if got[1] is not None:
                self.replies["late_replies"] += 1
                self.safety.on_frame(got[1])  # wrong id, malformed, one reply too many

    def _transaction(self, frames: list[bytes], timeout_s: float) -> dict[int, tuple[mc.MitReply, float]]:
        """Send one frame per motor, collect at most one reply each until ``timeout_s``."""
        self._drain()
        wall_sent = time.time()  # the clock of msg.timestamp (virtual bus; socketcan kernel stamp)
        t_sent = [self.transport.send(m.can_id, data) for m, data in zip(self.motors, frames)]
        self.safety.commands_sent()
        replies: dict[int, tuple[mc.MitReply, float]] = {}
        end = t_sent[0] + timeout_s
        while True:
            remaining = end - time.perf_counter()
            if len(replies) == len(self.motors):
                remaining = 0.0  # all in: one last non-blocking sweep catches duplicates
            got = self._receive(remaining)
            if got is None:
                if remaining <= 0:
                    break
                continue
            msg, routed, t_rx = got
            if routed is None:
                continue
            self.safety.on_frame(routed)  # wrong id, malformed, one reply too many
            if msg.timestamp < wall_sent:  # on the bus before our command: a late reply
                self.replies["late_replies"] += 1
                continue
            if routed.index in replies:  # keep the newer one; the older may answer an earlier command
                self.replies["duplicate_replies"] += 1
            else:
                self.timing.record_latency(t_rx - t_sent[routed.index])
            replies[routed.index] = (routed.reply, t_rx)
        self.replies["missed_replies"] += len(self.motors) - len(replies)
        return replies

    def _exchange(self, frames: list[bytes], timeout_s: float) -> None:
        """One transaction whose replies are checked and become the joints' readings."""
        replies = self._transaction(frames, timeout_s)
        self.safety.end_transaction(replies, time.perf_counter())

    def _torque_frames(self, tau_motor_nm) -> list[bytes]:
        return [torque_frame(m, t) for m, t in zip(self.motors, tau_motor_nm)]

    def _set_torque(self, tau_joint_nm: np.ndarray) -> None:
        """Clamp joint torques to the limits and map them to the motors."""
        tau = np.clip(tau_joint_nm, -self.torque_limit_nm, self.torque_limit_nm)
        self._tau_motor = np.array([m.joint_to_motor_torque(t) for m, t in zip(self.motors, tau)])

    def _measurement(self) -> Measurement:
        s = self.safety
        return Measurement(self._k * self.control_period_s, s.q_rad.copy(), s.dq_rad_s.copy(),
                           s.tau_nm.copy())

    def _fail(self, reason: str) -> SafetyStop:
        """Make the arm safe, then return the SafetyStop to raise."""
        t_s = self._k * self.control_period_s if self._state == "active" else None
        self.stop(reason)
        return SafetyStop(reason, t_s)

    # -- lifecycle ------------------------------------------------------------------------
    def _configure(self, q_start_rad: np.ndarray) -> None:
        """Open the bus, ping every motor with a disable frame, check ids, status, limits, pose."""
        self.transport.open()
        n = len(self.motors)
        replies = self._transaction([mc.EXIT_MOTOR_MODE] * n, CONFIGURE_TIMEOUT_S)
        self.safety.check_configure(replies, q_start_rad, time.perf_counter(),
                                    self.transport.label)
        self._state = "configured"

    def _activate(self, tau_hold_nm: np.ndarray) -> Measurement:
        """Zero command, enable (every motor must say enabled), then the holding torque."""
        n = len(self.motors)
        self._exchange(self._torque_frames(np.zeros(n)), CONFIGURE_TIMEOUT_S)
        log.warning(ENABLE_WARNING)
        self._enabled = True
        self.safety.arm()
        self._exchange([mc.ENTER_MOTOR_MODE] * n, CONFIGURE_TIMEOUT_S)
        self._state = "active"
        self._set_torque(tau_hold_nm)
        self.deadlines.start(time.perf_counter())
        self._exchange(self._torque_frames(self._tau_motor), self.reply_timeout_s)
        return self._measurement()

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
        if self.install_sigterm:
            self._scope.enter_context(sigterm_as_interrupt())
        atexit.register(self._stop_at_exit)  # even a forgotten stop() disables the motors
        self.realtime = self._scope.enter_context(sched_fifo(self.realtime_priority))
        try:
            if self.emulator is not None:
                self.emulator.start(q_start)
            self._configure(q_start)
            return self._activate(np.asarray(tau_hold_nm, float))
        except SafetyFault as exc:
            raise self._fail(str(exc)) from None
        except BaseException as exc:
            self.stop(f"start failed: {type(exc).__name__}: {exc}")
            raise

    def step(self, tau_nm) -> Measurement:
        """Apply ``tau_nm`` [N·m] now, wait for the next deadline, return the state there."""
        if self._state != "active":
            raise RunFailed(f"CanBackend.step in state {self._state} ({self._stop_reason})")
        tau = np.asarray(tau_nm, float)
        if tau.shape != self.safety.q_rad.shape or not np.all(np.isfinite(tau)):
            raise self._fail(f"invalid torque command {tau}")
        self._set_torque(tau)
        frames = self._torque_frames(self._tau_motor)
        try:
            if self.transactions_per_cycle == 2:
                self._exchange(frames, self.reply_timeout_s)  # apply now
            self._k += 1
            deadline = self.deadlines.next()
            woke = wait_until(deadline, self.spin_s)
            self.timing.record_tick(deadline, woke)
            self._exchange(frames, self.reply_timeout_s)  # sample (+ apply)
        except SafetyFault as exc:
            raise self._fail(str(exc)) from None
        except self.transport.can_error as exc:
            raise self._fail(f"CAN error while streaming: {exc}") from None
        return self._measurement()

    def stop(self, reason: str) -> None:
        """kp = kd = τ = 0 to every motor, then disable them, then close the bus. Never raises.

        Ctrl-C and SIGTERM are ignored while it runs (a second Ctrl-C must not cut the disable
        frames short); the SIGTERM handler and the scheduling policy of :meth:`start` are
        restored at the end.
        """
        if self._state == "stopped":
            return
        was_enabled = self._enabled
        self._state = "stopped"
        self._stop_reason = reason
        self._enabled = False
        atexit.unregister(self._stop_at_exit)
        try:
            with signals_ignored():
                try:
                    if self.transport.is_open:
                        self._send_safe_frames()
                finally:
                    self._close()
        finally:
            self._leave_scope()  # after the masks: SIGTERM back to what it was before start()
            if was_enabled:
                log.warning("%s (reason: %s)", LIMP_WARNING, reason)

    def _stop_at_exit(self) -> None:
        self.stop("interpreter exit")

    def _send_safe_frames(self) -> None:
        n = len(self.motors)
        for frames in (self._torque_frames(np.zeros(n)), [mc.EXIT_MOTOR_MODE] * n):
            for m, data in zip(self.motors, frames):
                try:
                    self.transport.send(m.can_id, data)
                except self.transport.errors as exc:
                    log.error("could not send the safe frame to joint %d: %s", m.joint, exc)

    def _close(self) -> None:
        self.transport.shutdown()
        if self.emulator is not None:
            try:
                self.emulator.stop()
            except RuntimeError as exc:
                log.error("emulator stop failed: %s", exc)

    def _leave_scope(self) -> None:
        try:
            self._scope.close()
        except ValueError as exc:  # signal handlers can only be restored from the main thread
            log.error("could not restore the signal handlers: %s", exc)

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
