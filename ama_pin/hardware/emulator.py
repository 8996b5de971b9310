"""A motor emulator: answers on a (virtual) CAN bus like the real MIT-mode motors.

It runs in a thread with its own python-can bus on the same channel as the backend. Every frame
addressed to one of its motors gets a state reply (as the Katz firmware does, special frames
included), encoded with the same codec, status nibble and temperatures as the real motor. The
arm is a plant object with ``reset(q, dq)``, ``advance(tau_nm, duration_s)`` and
``state() -> (q, dq)`` (e.g. :class:`ama_pin.sim.plant.Plant`), advanced in wall-clock time with
the torques the motors apply (MIT law τ = kp·(p − p_m) + kd·(v − v_m) + τ_ff, zero when
disabled). Until a motor is first enabled the arm rests at its start pose (held by its stand);
after the final disable it falls limp under gravity, as the real arm does. Motors disable themselves after ``watchdog_s`` without a frame (Damiao status 0xD).

Faults (:class:`EmulatorFault`) are injected per joint from a time after enable: a silent motor,
late replies, corrupted or truncated frames, duplicated frames, a reply with the wrong id, a fault
status (over-current, over-temperature, lost communication…), or a hot motor.
"""

from __future__ import annotations

import heapq
import logging
import sys
import threading
import time
from dataclasses import dataclass

import numpy as np

from ama_pin.hardware import mit_codec as mc
from ama_pin.hardware.motors import MotorConfig, MotorsConfig

log = logging.getLogger(__name__)

GIL_SWITCH_INTERVAL_S = 2e-4
FAULT_KINDS = ("silent", "late", "corrupt", "truncate", "duplicate", "wrong_id", "status",
               "hot")


@dataclass(frozen=True)
class EmulatorFault:
    """One injected fault.

    Attributes:
        kind: one of :data:`FAULT_KINDS`.
        joint: the joint (1-based) whose motor misbehaves.
        after_s: start this long after the motor was enabled [s].
        latency_s: extra reply delay for "late" [s].
        status: status nibble for "status" (e.g. 0xA over-current, 0xB MOS over-temperature,
            0xD lost communication); the motor also stops applying torque, like the real one.
        temperature_c: reported temperature for "hot" (status stays enabled) [°C].
    """

    kind: str
    joint: int
    after_s: float = 0.0
    latency_s: float = 0.05
    status: int = mc.DamiaoStatus.OVER_CURRENT
    temperature_c: float = 95.0

    def __post_init__(self):
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"unknown fault kind {self.kind!r} (expected one of {FAULT_KINDS})")


class StaticPlant:
    """A plant that does not move (for bus scans and loop-timing benchmarks)."""

    def __init__(self, n: int = 3):
        self._q = np.zeros(n)

    def reset(self, q_rad, dq_rad_s=None) -> None:
        self._q = np.array(q_rad, float)

    def advance(self, tau_nm, duration_s: float) -> None:
        """Nothing moves."""

    def state(self):
        return self._q.copy(), np.zeros_like(self._q)


@dataclass
class _MotorState:
    config: MotorConfig
    enabled: bool = False
    status: int = mc.DamiaoStatus.DISABLED
    command: mc.MitCommand = mc.MitCommand()
    last_frame_s: float = 0.0
    enabled_at_s: float | None = None
    temperature_mos_c: float = 32.0
    temperature_rotor_c: float = 30.0


class MotorEmulator:
    """The joint motors of a motors file, answering on ``interface:channel``.

    Args:
        config: the motors file (ids, profiles, mapping).
        plant: the arm (``reset``, ``advance``, ``state``); default a :class:`StaticPlant`.
        channel: bus channel (default: the motors file's).
        interface: python-can interface ("virtual").
        latency_s: reply delay of every motor [s] (real motors: about 0.2–0.5 ms).
        faults: faults to inject.
        watchdog_s: a motor disables itself (status 0xD) after this long without a frame [s].
        min_advance_s: plant advances shorter than this are deferred (frames of one
            transaction arrive microseconds apart) [s].
        idle_advance_s: while no frame arrives, the plant is advanced to the present this often,
            so that the Taylor step a reply is computed with stays short [s].
        encoder_noise: (σ_q [rad], σ_q̇ [rad/s]) white Gaussian noise on the reported joint
            state, before quantisation (the scenario's encoder noise).
        seed: seed of the noise generator.
    """

    def __init__(self, config: MotorsConfig, plant=None, channel=None, interface: str = "virtual",
                 latency_s: float = 2e-4, faults: tuple[EmulatorFault, ...] = (),
                 watchdog_s: float = 0.25, min_advance_s: float = 2e-4,
                 idle_advance_s: float = 2e-3, encoder_noise: tuple[float, float] = (0.0, 0.0),
                 seed: int = 0):
        self.config = config
        self.plant = plant if plant is not None else StaticPlant(len(config.motors))
        self.channel = channel if channel is not None else config.bus.channel
        self.interface = interface
        self.latency_s = latency_s
        self.faults = tuple(faults)
        self.watchdog_s = watchdog_s
        self.min_advance_s = min_advance_s
        self.idle_advance_s = idle_advance_s
        self.encoder_noise = tuple(float(v) for v in encoder_noise)
        self._rng = np.random.default_rng(seed)
        self.motors = [_MotorState(m) for m in config.motors]
        self._by_id = {m.can_id: i for i, m in enumerate(config.motors)}
        self._outbox: list = []
        self._seq = 0
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._plant_time_s = 0.0
        self._error: BaseException | None = None
        #: wall time (time.time()) when each fault first acted, by fault index
        self.fault_onset_wall_s: dict[int, float] = {}
        self.frames_received = 0
        self.frames_sent = 0
        #: longest time a frame waited on the bus before the emulator read it [s] (starvation)
        self.max_frame_delay_s = 0.0
        #: longest time a reply was sent after it was due [s] (starvation)
        self.max_reply_delay_s = 0.0
        #: longest time the emulator's thread woke up later than it asked to [s] (starvation)
        self.max_stall_s = 0.0

    # -- lifecycle ------------------------------------------------------------------------
    def start(self, q_start_rad=None) -> None:
        """Reset the plant at rest at ``q_start_rad`` and start answering on the bus."""
        if self._thread is not None:
            raise RuntimeError("emulator already started")
        if q_start_rad is not None:
            self.plant.reset(np.asarray(q_start_rad, float), np.zeros(len(self.motors)))
        import can  # lazy

        self._can = can
        self._bus = can.Bus(interface=self.interface, channel=self.channel)
        self._plant_time_s = time.perf_counter()
        # the emulator shares the GIL with the control loop: a short switch interval bounds how
        # long a busy controller step can delay a reply (default 5 ms, half a 100 Hz period)
        self._old_switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(min(self._old_switch_interval, GIL_SWITCH_INTERVAL_S))
        self._thread = threading.Thread(target=self._run, name="motor-emulator", daemon=True)
        self._thread.start()
        self._ready.wait(1.0)

    def stop(self) -> None:
        """Stop answering and close the emulator's bus (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None
            self._bus.shutdown()
            sys.setswitchinterval(self._old_switch_interval)
        if self._error is not None:
            error, self._error = self._error, None
            raise RuntimeError(f"motor emulator crashed: {error!r}") from error

    def __enter__(self) -> "MotorEmulator":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- thread ---------------------------------------------------------------------------
    def _run(self) -> None:
        self._ready.set()
        try:
            while not self._stop.is_set():
                timeout = self.idle_advance_s
                if self._outbox:
                    timeout = min(timeout, max(self._outbox[0][0] - time.perf_counter(), 0.0))
                asked = time.perf_counter()
                msg = self._bus.recv(timeout=timeout)
                self.max_stall_s = max(self.max_stall_s, time.perf_counter() - asked - timeout)
                if msg is not None:
                    batch = [msg]
                    while (more := self._bus.recv(timeout=0)) is not None:
                        batch.append(more)
                    self._on_batch(batch)
                else:  # idle: keep the plant close to now (the torques are unchanged)
                    self._advance(time.perf_counter(), self._motor_torques(*self.plant.state()))
                self._flush()
                self._watchdog()
        except Exception as exc:  # reported by stop(): a crashed emulator must fail the test
            log.exception("motor emulator crashed")
            self._error = exc

    def _flush(self) -> None:
        now = time.perf_counter()
        while self._outbox and self._outbox[0][0] <= now:
            due, _, arb_id, data = heapq.heappop(self._outbox)
            self.max_reply_delay_s = max(self.max_reply_delay_s, now - due)
            self._bus.send(self._can.Message(arbitration_id=arb_id, data=data, is_extended_id=False))
            self.frames_sent += 1

    def _queue(self, delay_s: float, arb_id: int, data: bytes) -> None:
        self._seq += 1
        heapq.heappush(self._outbox, (time.perf_counter() + delay_s, self._seq, arb_id, data))

    def _watchdog(self) -> None:
        now = time.perf_counter()
        for st in self.motors:
            if st.enabled and now - st.last_frame_s > self.watchdog_s:
                self._advance(now, self._motor_torques(*self.plant.state()))
                st.enabled, st.status = False, mc.DamiaoStatus.LOST_COMMUNICATION

    # -- physics --------------------------------------------------------------------------
    def _motor_torques(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Joint torques [N·m] the motors apply at state (q, q̇) (MIT law, clamped to range)."""
        tau = np.zeros(len(self.motors))
        for i, st in enumerate(self.motors):
            if not st.enabled:
                continue
            m, c = st.config, st.command
            q_m, dq_m = m.joint_to_motor_position(q[i]), m.direction * m.gear_ratio * dq[i]
            t_m = c.kp * (c.position_rad - q_m) + c.kd * (c.velocity_rad_s - dq_m) + c.torque_nm
            tau[i] = m.motor_to_joint_torque(float(np.clip(t_m, *m.ranges.torque_nm)))
        return tau

    def _moving(self) -> bool:
        """False until a motor was first enabled: the arm rests at its start pose until then."""
        return any(st.enabled_at_s is not None for st in self.motors)

    def _state_now(self, now_s: float, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The arm's state at ``now_s`` without integrating first (replies go out at once).

        The plant lags by at most a few ms; with ``plant.acceleration`` the state is carried to
        now by a second-order Taylor step (error ≈ jerk·Δt³/6, far below the 16-bit position
        step); plants without it are integrated first.
        """
        q, dq = self.plant.state()
        lag = now_s - self._plant_time_s
        if not self._moving() or lag < self.min_advance_s:
            return q, dq
        accel = getattr(self.plant, "acceleration", None)
        if accel is None:
            self._advance(now_s, tau)
            return self.plant.state()
        ddq = accel(self.plant.t_s, q, dq, tau)
        return q + dq * lag + 0.5 * ddq * lag * lag, dq + ddq * lag

    def _advance(self, now_s: float, tau: np.ndarray) -> None:
        """Integrate the plant to ``now_s`` with the joint torques ``tau`` held."""
        if not self._moving():
            self._plant_time_s = now_s
            return
        duration = now_s - self._plant_time_s
        if duration >= self.min_advance_s:
            self.plant.advance(tau, duration)
            self._plant_time_s = now_s

    # -- frames ---------------------------------------------------------------------------
    def _on_batch(self, batch: list) -> None:
        """Answer every frame that arrived together, then integrate with the old torques."""
        now = time.perf_counter()
        self.max_frame_delay_s = max(self.max_frame_delay_s, time.time() - batch[0].timestamp)
        q, dq = self.plant.state()
        tau_before = self._motor_torques(q, dq)
        q_now, dq_now = self._state_now(now, tau_before)
        if any(self.encoder_noise):
            n = len(self.motors)
            q_now = q_now + self.encoder_noise[0] * self._rng.standard_normal(n)
            dq_now = dq_now + self.encoder_noise[1] * self._rng.standard_normal(n)
        for msg in batch:
            self._on_frame(msg, now, q_now, dq_now)
        if self._outbox and self._outbox[0][0] - time.perf_counter() < 1e-3:
            time.sleep(max(self._outbox[0][0] - time.perf_counter(), 0.0))
        self._flush()  # the replies go out before the (slower) integration
        self._advance(now, tau_before)  # the new commands act from now on

    def _on_frame(self, msg, now: float, q: np.ndarray, dq: np.ndarray) -> None:
        if msg.is_error_frame or msg.is_extended_id or msg.arbitration_id not in self._by_id:
            return
        self.frames_received += 1
        i = self._by_id[msg.arbitration_id]
        st = self.motors[i]
        st.last_frame_s = now
        kind = mc.special_frame_kind(msg.data)
        if kind == "enable" and st.status in (mc.DamiaoStatus.DISABLED, mc.DamiaoStatus.ENABLED):
            st.enabled, st.status, st.enabled_at_s = True, mc.DamiaoStatus.ENABLED, now
        elif kind == "disable":
            st.enabled = False
            if st.status == mc.DamiaoStatus.ENABLED:
                st.status = mc.DamiaoStatus.DISABLED
        elif kind == "clear_error":
            st.status = mc.DamiaoStatus.ENABLED if st.enabled else mc.DamiaoStatus.DISABLED
        elif kind is None and len(msg.data) == 8:
            st.command = mc.decode_command(bytes(msg.data), st.config.ranges)
        self._reply(i, now, q, dq)

    def _active_faults(self, i: int, now: float) -> list[tuple[int, EmulatorFault]]:
        st = self.motors[i]
        if st.enabled_at_s is None:
            return []
        return [(k, f) for k, f in enumerate(self.faults)
                if f.joint == st.config.joint and now - st.enabled_at_s >= f.after_s]

    def _reply(self, i: int, now: float, q: np.ndarray, dq: np.ndarray) -> None:
        st, m = self.motors[i], self.motors[i].config
        tau_joint = self._motor_torques(q, dq)[i]
        status, temp_mos, d0_id = st.status, st.temperature_mos_c, m.can_id
        delay, copies, mutate = self.latency_s, 1, None
        for k, fault in self._active_faults(i, now):
            self.fault_onset_wall_s.setdefault(k, time.time())
            if fault.kind == "silent":
                return
            if fault.kind == "late":
                delay += fault.latency_s
            elif fault.kind == "duplicate":
                copies = 2
            elif fault.kind == "wrong_id":
                d0_id = m.can_id + 1
            elif fault.kind == "status":
                st.enabled, st.status = False, int(fault.status)  # the motor cuts its torque
                status = st.status
                if fault.status in (mc.DamiaoStatus.MOS_OVER_TEMPERATURE,
                                    mc.DamiaoStatus.ROTOR_OVER_TEMPERATURE):
                    temp_mos = fault.temperature_c
            elif fault.kind == "hot":
                temp_mos = fault.temperature_c
            else:
                mutate = fault.kind
        reply = mc.MitReply(
            motor_id=d0_id, position_rad=m.joint_to_motor_position(q[i]),
            velocity_rad_s=m.direction * m.gear_ratio * dq[i],
            torque_nm=m.joint_to_motor_torque(tau_joint),
            status=status if m.protocol == "damiao" else None,
            error_code=0 if m.protocol == "katz" else None,
            temperature_mos_c=temp_mos,
            temperature_rotor_c=st.temperature_rotor_c if m.protocol == "damiao" else None)
        data = mc.encode_reply(reply, m.ranges, m.protocol)
        if mutate == "corrupt":
            data = bytes([data[0], data[1] ^ 0x80]) + data[2:]  # position MSB flipped
        elif mutate == "truncate":
            data = data[:5]
        for _ in range(copies):
            self._queue(delay, m.reply_id, data)
