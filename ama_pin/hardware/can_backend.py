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
from dataclasses import replace

import numpy as np

from ama_pin.core.errors import ConfigError, RunFailed, SafetyStop
from ama_pin.core.interrupts import sigterm_as_interrupt, signals_ignored
from ama_pin.core.protocols import Backend, Measurement
from ama_pin.hardware import damiao_registers as dr
from ama_pin.hardware import mit_codec as mc
from ama_pin.hardware.buslock import BusLock
from ama_pin.hardware.disable import disable_until_confirmed
from ama_pin.hardware.motors import MotorConfig, MotorsConfig
from ama_pin.hardware.registers import RegisterClient, RegisterTimeout, register_problems
from ama_pin.hardware.routing import ReplyRouter
from ama_pin.hardware.safety import (SafetyFault, SafetyMonitor, clamp_torque, damped_frame,
                                     torque_frame)
from ama_pin.hardware.start import StartReport, run_start
from ama_pin.hardware.timing import (DeadlineGrid, LoopTiming, process_tuning, sched_fifo,
                                     wait_until)
from ama_pin.hardware.transport import CAN_ERR_BUSOFF, CanBuses, error_class_text

__all__ = ["CanBackend", "stamped_before", "LIMP_WARNING", "ENABLE_WARNING", "CONFIGURE_TIMEOUT_S"]

log = logging.getLogger(__name__)

LIMP_WARNING = ("motors disabled: the arm is now LIMP and falls under gravity — support it "
                "before the next run")
ENABLE_WARNING = ("enabling the joint motors; on any stop they are disabled and the arm goes "
                  "limp")
CONFIGURE_TIMEOUT_S = 0.05
WALL_STEP_S = 1e-3
"""A difference between the wall and the monotonic time elapsed over one transaction beyond
this is a step of the wall clock (NTP), taken out of the late-reply test [s]."""


def stamped_before(stamp_s: float, wall_sent_s: float, wall_now_s: float,
                   monotonic_elapsed_s: float) -> bool:
    """Whether a frame stamped ``stamp_s`` (wall clock: socketcan's kernel stamp, the virtual
    bus's ``time.time``) was on the bus before the command sent at wall time ``wall_sent_s``:
    a late reply. A step of the wall clock (NTP) since the command shows as the wall time
    elapsed (``wall_now_s − wall_sent_s``) minus the monotonic time elapsed; beyond
    :data:`WALL_STEP_S` it is taken out of the stamp, so that it neither fakes nor hides a late
    reply [s]."""
    step = (wall_now_s - wall_sent_s) - monotonic_elapsed_s
    return stamp_s - (step if abs(step) > WALL_STEP_S else 0.0) < wall_sent_s


class CanBackend(Backend):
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
        bus_wrapper: applied to each opened python-can bus (tests: a bus that refuses sends).
        motor_timeout_s: overrides the motors file's watchdog written to the motors [s].
        lock: hold a lock file per channel from start to stop (the bus tools refuse meanwhile).
    """

    name = "can"

    def __init__(self, config: MotorsConfig, control_period_s: float = 0.01,
                 interface: str | None = None, channel: str | None = None, emulator=None,
                 spin_s: float = 2e-4, install_sigterm: bool = True,
                 stale_after_periods: float | None = None,
                 realtime_priority: int | None = None, reply_timeout_s: float | None = None,
                 bus_wrapper=None, lock: bool = True, motor_timeout_s: float | None = None):
        if not 0.0 < control_period_s <= 1.0:
            raise ValueError(f"control_period_s must be in (0, 1] s, got {control_period_s}")
        self.interface = interface or config.bus.interface
        self.channel = channel or config.bus.channel
        config = replace(config, bus=replace(config.bus, interface=self.interface,
                                             channel=self.channel))
        self.config = config
        self.motors: tuple[MotorConfig, ...] = config.motors
        self.control_period_s = float(control_period_s)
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
        self.motor_timeout_s = (s.motor_timeout(self.control_period_s) if motor_timeout_s is None
                                else float(motor_timeout_s))
        self.timing = LoopTiming(self.control_period_s, 0.05 * self.control_period_s)
        self.deadlines = DeadlineGrid(self.control_period_s, self.timing)
        self.transport = CanBuses(self.interface, config.channels, config.bus.bitrate,
                                  send_timeout_s=self.reply_timeout_s, bus_wrapper=bus_wrapper)
        self.routers = {c: ReplyRouter(config, c) for c in self.transport.buses}
        window = max(1, int(np.ceil(s.torque_tracking_window_s / self.control_period_s
                                    * self.transactions_per_cycle - 1e-9)))
        self.safety = SafetyMonitor(config, stale_transactions, self.stale_after_periods,
                                    torque_window_transactions=window)
        self.replies = {"late_replies": 0, "missed_replies": 0, "duplicate_replies": 0}
        self.torque_clamps = 0  # joint-steps whose command the backend clamped to the limit
        self.registers: dict[int, dict] = {}  # joint → registers read at configure
        self.gravity_nm = None  # callable q → joint gravity torque: the start's hold, the damped stop
        self.gravity_model_name = ""
        self.reference_q_rad = None  # (N, n) the run's joint reference (the tracking guard)
        self.start_report = None  # what the hold start did (hardware.start.StartReport)
        self.watchdog: dict[int, dict] = {}  # joint → TIMEOUT written and read back
        self.stop_report = None  # which motors confirmed the disable (hardware.disable)
        self.tuning: dict = {}
        self.t0_wall_s: float | None = None  # wall time of t = 0 (the run's log)
        self._lock = BusLock(self.interface, config.channels) if lock else None
        self._stop_notes: list[str] = []
        self._state = "new"  # new → configured → active → stopped
        self._enabled = False
        self._stop_reason = ""
        self._k = 0
        self._tau_motor = np.zeros(len(self.motors))
        self._tau_joint = np.zeros(len(self.motors))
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
        """Frame counters: sent, received, refused sends, error, foreign, late, missed,
        duplicate; skipped deadlines; torque clamps."""
        routed = {k: sum(r.counters[k] for r in self.routers.values())
                  for k in ("error_frames", "foreign_frames")}
        return {"frames_sent": self.transport.frames_sent,
                "frames_received": self.transport.frames_received,
                "send_failures": self.transport.send_failures, **routed,
                **self.replies, "skipped_deadlines": self.deadlines.skipped,
                "torque_clamps": self.torque_clamps}

    @property
    def limits_source(self) -> str:
        """The motors file the limits come from ("" when built in code)."""
        return self.config.source or ""

    def set_gravity_model(self, gravity_nm, name: str = "") -> None:
        """The joint gravity torque as a function of q (``dynamics.gravity``) and the model's
        name: the feed-forward of the start's hold (:mod:`~ama_pin.hardware.start`) and of the
        damped stop (``stop = "damped"`` in the motors file)."""
        self.gravity_nm = gravity_nm
        self.gravity_model_name = name

    def set_run_limits(self, reference_q_rad, lower_rad, upper_rad, velocity_rad_s) -> None:
        """The run's joint reference (N, n) [rad] for the tracking guard, and the arm
        description's position [rad] and velocity [rad/s] limits (the safety monitor's
        host-side guards)."""
        self.reference_q_rad = reference_q_rad
        self.safety.set_joint_limits(lower_rad, upper_rad, velocity_rad_s)

    def frame_records(self) -> list:
        """Every frame sent, refused and received (time-ordered
        :class:`~ama_pin.hardware.transport.FrameRecord` tuples), for the run's log."""
        return self.transport.records()

    def _error_class(self) -> int:
        out = 0
        for r in self.routers.values():
            out |= r.last_error_class
        return out

    # -- transactions -----------------------------------------------------------------------
    def _receive(self, timeout_s: float):
        """(frame, routed or None, receive time) of the next frame, or None after the timeout.

        Raises:
            SafetyFault: an error frame reports bus-off.
        """
        got = self.transport.recv(timeout_s)
        if got is None:
            return None
        channel, msg = got
        t_rx = time.perf_counter()
        routed = self.routers[channel].route(msg)
        if msg.is_error_frame and msg.arbitration_id & CAN_ERR_BUSOFF:
            raise self.safety._trip(f"CAN controller reports bus-off on {channel} (error frame "
                                    f"class 0x{msg.arbitration_id:X}: "
                                    f"{error_class_text(msg.arbitration_id)})")
        return msg, routed, t_rx

    def _drain(self) -> None:
        """Read what arrived between transactions: late replies (counted, never used)."""
        while (got := self._receive(0.0)) is not None:
            if got[1] is not None:
                self.replies["late_replies"] += 1
                self.safety.on_frame(got[1])  # wrong id, malformed, one reply too many

    def _transaction(self, frames: list[bytes], timeout_s: float,
                     tau_joint_nm=None) -> dict[int, tuple[mc.MitReply, float]]:
        """Send one frame per motor, collect at most one reply each until ``timeout_s``
        (``tau_joint_nm``: the joint torques the frames command, for torque tracking)."""
        self._drain()
        wall_sent = time.time()  # the clock of msg.timestamp (virtual bus; socketcan kernel stamp)
        mono_sent = time.perf_counter()
        t_sent = [self.transport.send(self.config.channel_of(m), m.can_id, data)
                  for m, data in zip(self.motors, frames)]
        self.safety.commands_sent(tau_joint_nm)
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
            if stamped_before(msg.timestamp, wall_sent, time.time(), t_rx - mono_sent):
                self.replies["late_replies"] += 1
                continue
            if routed.index in replies:  # keep the newer one; the older may answer an earlier command
                self.replies["duplicate_replies"] += 1
            else:
                self.timing.record_latency(t_rx - t_sent[routed.index])
            replies[routed.index] = (routed.reply, t_rx, msg.timestamp)
        self.replies["missed_replies"] += len(self.motors) - len(replies)
        return replies

    def _exchange(self, frames: list[bytes], timeout_s: float, tau_joint_nm=None) -> None:
        """One transaction whose replies are checked and become the joints' readings."""
        replies = self._transaction(frames, timeout_s, tau_joint_nm)
        self.safety.end_transaction(replies, time.perf_counter())

    def _torque_frames(self, tau_motor_nm) -> list[bytes]:
        return [torque_frame(m, t) for m, t in zip(self.motors, tau_motor_nm)]

    def _set_torque(self, tau_joint_nm: np.ndarray) -> None:
        """Clamp joint torques to the limits (each clamp counted) and map them to the motors."""
        tau_joint_nm = np.asarray(tau_joint_nm, float)
        self.torque_clamps += int(np.sum(np.abs(tau_joint_nm) > self.torque_limit_nm + 1e-9))
        tau = np.clip(tau_joint_nm, -self.torque_limit_nm, self.torque_limit_nm)
        self._tau_joint = tau
        self._tau_motor = np.array([m.joint_to_motor_torque(t) for m, t in zip(self.motors, tau)])

    def _measurement(self) -> Measurement:
        s = self.safety
        return Measurement(self._k * self.control_period_s, s.q_rad.copy(), s.dq_rad_s.copy(),
                           s.tau_nm.copy())

    def _fail(self, reason: str) -> SafetyStop:
        """A motor-side fault: make the arm safe at once (limp), then return the SafetyStop."""
        t_s = self._k * self.control_period_s if self._state == "active" else None
        self._stop(reason, damped=False)
        return SafetyStop(self._stop_reason, t_s)

    # -- lifecycle ------------------------------------------------------------------------
    def _configure(self, q_start_rad: np.ndarray) -> None:
        """Open the bus, ping every motor with a disable frame, check ids, status, limits, pose."""
        self.transport.open()
        n = len(self.motors)
        replies = self._transaction([mc.EXIT_MOTOR_MODE] * n, CONFIGURE_TIMEOUT_S)
        start = self.config.start
        self.safety.check_configure(replies, q_start_rad, time.perf_counter(),
                                    self.transport.label,
                                    check_pose=not (start.hold and start.approach))
        if self.config.safety.check_registers:
            self._check_registers()
        self._arm_watchdog()
        self._state = "configured"

    def _arm_watchdog(self) -> None:
        """Write TIMEOUT = ``motor_timeout_s`` to every Damiao motor and read it back, whatever
        ``check_registers`` says; a motor without a watchdog register (Katz/AK firmware), or one
        whose register access fails, is refused unless ``allow_no_motor_watchdog``."""
        allow = self.config.safety.allow_no_motor_watchdog
        code = dr.timeout_code(self.motor_timeout_s)
        client = RegisterClient(self.config, self.transport)
        problems: list[str] = []
        for m in self.motors:
            who = f"joint {m.joint} ({m.name}, {m.profile})"
            if code == 0:
                self.watchdog[m.joint] = {"armed": False, "why": "motor_timeout_s = 0"}
                continue
            if m.protocol != "damiao":
                self.watchdog[m.joint] = {"armed": False,
                                          "why": "no watchdog register on this firmware"}
                if not allow:
                    problems.append(f"{who}: its firmware has no watchdog register the host can "
                                    "write: set the CAN timeout with the vendor's tool "
                                    "(docs/hardware.md), then allow_no_motor_watchdog = true")
                continue
            try:
                client.write(m, dr.Register.TIMEOUT, code)
                back = int(client.read(m, dr.Register.TIMEOUT))
            except RegisterTimeout as exc:
                self.watchdog[m.joint] = {"armed": False, "why": f"register access failed: {exc}"}
                if not allow:
                    problems.append(f"{exc}: the motor watchdog (TIMEOUT) cannot be armed — set "
                                    "it with the vendor's tool (docs/hardware.md), then "
                                    "allow_no_motor_watchdog = true")
                continue
            self.watchdog[m.joint] = {"armed": back == code and back > 0,
                                      "written_s": code * dr.TIMEOUT_UNIT_S,
                                      "read_back_s": back * dr.TIMEOUT_UNIT_S}
            if back != code:
                problems.append(f"{who}: register TIMEOUT (9) reads back {back} after writing "
                                f"{code} ({self.motor_timeout_s * 1e3:g} ms): the motor's "
                                "watchdog is not set — check the firmware")
        self.safety.check_registers(problems)

    def _watchdog_s(self) -> dict[int, float]:
        """joint → the watchdog armed on it [s] (read back), for the stop's report."""
        return {j: w["read_back_s"] for j, w in self.watchdog.items() if w.get("armed")}

    def _check_registers(self) -> None:
        """Damiao: read the ranges, mode, watchdog and filter of every motor; refuse what
        differs from the motors file; write TIMEOUT = ``motor_timeout_s`` and read it back."""
        client = RegisterClient(self.config, self.transport)
        problems: list[str] = []
        for m in self.motors:
            if m.protocol != "damiao":
                continue  # Katz/AK firmware: no register access in MIT mode (set by hand)
            try:
                values = client.read_all(m)
                problems += register_problems(m, values, self.config.source or "the motors file")
            except RegisterTimeout as exc:
                raise self.safety._trip(f"{exc}: check the firmware supports register access "
                                        "(or set check_registers = false and set the ranges, "
                                        "mode and TIMEOUT by hand)") from None
            self.registers[m.joint] = values
        self.safety.check_registers(problems)

    def _enable(self, first_frames: list[bytes]) -> None:
        """The first command (disabled motors), then enable: every motor must say enabled."""
        self._exchange(first_frames, CONFIGURE_TIMEOUT_S)
        log.warning(ENABLE_WARNING)
        self._enabled = True
        self.safety.arm()
        self._exchange([mc.ENTER_MOTOR_MODE] * len(self.motors), CONFIGURE_TIMEOUT_S)

    def _hold_start(self, q_start: np.ndarray, tau_hold_nm: np.ndarray) -> np.ndarray:
        """The MIT hold, approach and ramp of :mod:`~ama_pin.hardware.start`; returns the
        hand-over torque [N·m]."""
        t0 = time.perf_counter()
        ticks = [0]

        def cycle(frames):
            self._exchange(frames, self.reply_timeout_s)
            ticks[0] += 1
            wait_until(t0 + ticks[0] * self.control_period_s, self.spin_s)
            self.safety.tick(time.monotonic())

        def reading():
            return self.safety.q_rad.copy(), self.safety.dq_rad_s.copy()

        self.start_report = StartReport(q_measured_rad=[])
        run_start(self.motors, self.config.start, q_start, tau_hold_nm, self.gravity_nm, cycle,
                  reading, self.control_period_s, self._enable,
                  self.gravity_model_name or "the given start torque", self.torque_limit_nm,
                  self.start_report)
        return np.asarray(self.start_report.tau_handover_nm, float)

    def _activate(self, q_start: np.ndarray, tau_hold_nm: np.ndarray) -> Measurement:
        """Enable into the hold start (``[start] hold``), or the direct start: zero command,
        enable, the holding torque at once; then the first pure-torque transaction."""
        n = len(self.motors)
        if self.config.start.hold:
            tau_hold_nm = self._hold_start(q_start, tau_hold_nm)
        else:
            self._enable(self._torque_frames(np.zeros(n)))
        self._state = "active"
        self._set_torque(tau_hold_nm)
        self.deadlines.start(time.perf_counter())
        self.t0_wall_s = time.time()
        self._exchange(self._torque_frames(self._tau_motor), self.reply_timeout_s,
                       self._tau_joint)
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
        try:
            if self._lock is not None:
                self._lock.acquire()
                self._scope.callback(self._lock.release)
        except RunFailed as exc:
            self.stop(str(exc))
            raise
        loop = self.config.loop
        self.tuning = self._scope.enter_context(process_tuning(loop.cpu_affinity, loop.gc_freeze,
                                                               loop.mlock))
        self.realtime = self._scope.enter_context(sched_fifo(self.realtime_priority))
        try:
            if self.emulator is not None:
                self.emulator.start(q_start)
            self._configure(q_start)
            return self._activate(q_start, np.asarray(tau_hold_nm, float))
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
            self.safety.tick(time.monotonic())  # a stall of the host before this step
            if self.transactions_per_cycle == 2:
                self._exchange(frames, self.reply_timeout_s, self._tau_joint)  # apply now
            self._k += 1
            deadline = self.deadlines.next()
            woke = wait_until(deadline, self.spin_s)
            self.timing.record_tick(deadline, woke)
            self.safety.tick(time.monotonic())  # a stall inside the wait
            self._exchange(frames, self.reply_timeout_s, self._tau_joint)  # sample (+ apply)
            if self.reference_q_rad is not None:
                ref = self.reference_q_rad
                self.safety.check_tracking(ref[min(self._k, len(ref) - 1)])
        except SafetyFault as exc:
            raise self._fail(str(exc)) from None
        except self.transport.errors as exc:
            raise self._fail(f"CAN error while streaming: {exc}") from None
        return self._measurement()

    def stop(self, reason: str) -> None:
        """Stop the arm for ``reason`` (a host-side stop: end of run, QP failure, exception,
        Ctrl-C); never raises, idempotent.

        With ``stop = "damped"`` in the motors file an enabled arm first gets kd > 0 and the
        gravity feed-forward for ``damped_duration_s``; then (always) kp = kd = τ = 0 to every
        motor, then disable, each retried on a refusing bus for a bounded time, then the buses
        close. Ctrl-C and SIGTERM are ignored while it runs (a second Ctrl-C must not cut the
        disable frames short); the SIGTERM handler, the scheduling policy and the bus lock of
        :meth:`start` are released at the end.
        """
        self._stop(reason, damped=self.config.safety.stop == "damped")

    def _stop(self, reason: str, damped: bool) -> None:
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
                        if damped and was_enabled:
                            self._damped_stop()
                        self._send_safe_frames()
                finally:
                    self._close()
        finally:
            self._stop_reason = reason + self._bus_note() + (
                f"; stop: {self.stop_report.text()}" if self.stop_report is not None else "")
            self._leave_scope()  # after the masks: SIGTERM back to what it was before start()
            if was_enabled and self.stop_report is not None and self.stop_report.all_confirmed:
                log.warning("%s (reason: %s)", LIMP_WARNING, self._stop_reason)
            elif was_enabled:
                log.error("motors NOT all confirmed disabled: %s (reason: %s)",
                          self.stop_report.text() if self.stop_report else "no disable sent",
                          self._stop_reason)

    def _bus_note(self) -> str:
        """What the bus showed ("; bus: 3 error frames (bus-off), 2 sends refused"), or ""."""
        counters = self.counters
        parts = []
        if counters["error_frames"]:
            kinds = error_class_text(self._error_class())
            parts.append(f"{counters['error_frames']} error frame(s)"
                         + (f" ({kinds})" if kinds else ""))
        if counters["send_failures"]:
            parts.append(f"{counters['send_failures']} send(s) refused by the bus")
        parts += self._stop_notes
        return f"; bus: {', '.join(parts)}" if parts else ""

    def _damped_stop(self) -> None:
        """kd = ``damped_kd`` and the gravity feed-forward for ``damped_duration_s`` (host-side
        stops); a motor-side fault meanwhile ends it at once (limp)."""
        s = self.config.safety
        self.safety.stand_down()
        n_cycles = max(1, int(round(s.damped_duration_s / self.control_period_s)))
        start = time.perf_counter()
        try:
            for k in range(n_cycles):
                q = self.safety.q_rad
                g = (np.asarray(self.gravity_nm(q), float) if self.gravity_nm is not None
                     else np.zeros(len(self.motors)))
                frames = []
                for m, g_j, dq_j in zip(self.motors, g, self.safety.dq_rad_s):
                    tau_m = m.joint_to_motor_torque(g_j)
                    # the firmware adds kd·(0 − v): keep |τ_ff| + kd·|v| within the limit
                    room = m.torque_limit_nm / m.gear_ratio - s.damped_kd * abs(
                        m.direction * m.gear_ratio * dq_j)
                    tau_m = float(np.clip(tau_m, -max(room, 0.0), max(room, 0.0)))
                    frames.append(damped_frame(m, clamp_torque(m, tau_m), s.damped_kd))
                self._exchange(frames, self.reply_timeout_s)
                wait_until(start + (k + 1) * self.control_period_s, self.spin_s)
        except SafetyFault as exc:
            self._stop_notes.append(f"damped stop cut short: {exc}")
            log.error("damped stop cut short (going limp): %s", exc)
        except self.transport.errors as exc:
            self._stop_notes.append(f"damped stop cut short by the bus: {exc}")
            log.error("damped stop cut short by the bus (going limp): %s", exc)
        except Exception as exc:  # noqa: BLE001 - a stop never raises; the limp frames follow
            self._stop_notes.append(f"damped stop failed: {type(exc).__name__}: {exc}")
            log.error("damped stop failed (going limp): %s", exc)

    def _stop_at_exit(self) -> None:
        self.stop("interpreter exit")

    def _send_safe_frames(self) -> None:
        """Zero torque to every motor (retried on a refusing bus), then disable frames until
        every motor's reply confirms it or ``disable_deadline_s`` passes
        (:func:`~ama_pin.hardware.disable.disable_until_confirmed`)."""
        n = len(self.motors)
        _, unsent = self.transport.send_must(
            [(self.config.channel_of(m), m.can_id, data)
             for m, data in zip(self.motors, self._torque_frames(np.zeros(n)))], "zero-torque")
        if unsent:
            self._stop_notes.append(f"{unsent} zero-torque frame(s) never went out")
        self.stop_report = disable_until_confirmed(
            self.transport, self.routers, self.config, self._watchdog_s(),
            self.config.safety.disable_deadline_s)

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
                "channels": list(self.transport.buses), "control_steps": self._k,
                "sched_fifo": self.realtime, "process_tuning": self.tuning,
                "motor_timeout_s": self.motor_timeout_s, "t0_wall_s": self.t0_wall_s,
                "motor_watchdog": ({str(j): w for j, w in self.watchdog.items()}
                                   or "not armed"),
                "start": self.start_report.as_dict() if self.start_report else None,
                "stop": self.stop_report.as_dict() if self.stop_report else None,
                "max_loop_gap_s": self.safety.max_gap_s,
                "registers": {str(j): v for j, v in self.registers.items()},
                "transactions_per_cycle": self.transactions_per_cycle,
                "reply_timeout_s": self.reply_timeout_s,
                "stale_after_periods": self.stale_after_periods,
                **self.timing.summary(), **self.counters,
                "motor_status": self.last_status, "stop_reason": self._stop_reason}
