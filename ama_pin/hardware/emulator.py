"""A motor emulator: answers on a (virtual) CAN bus like the real MIT-mode motors.

It runs in a thread with its own python-can bus on the same channel as the backend. Every frame
addressed to one of its motors gets a state reply (as the Katz firmware does, special frames
included), encoded with the same codec, status nibble and temperatures as the real motor. The
arm is a plant object with ``reset(q, dq)``, ``advance(tau_nm, duration_s)`` and
``state() -> (q, dq)`` (e.g. :class:`ama_pin.sim.plant.Plant`), advanced in wall-clock time with
the torques the motors apply (MIT law τ = kp·(p − p_m) + kd·(v − v_m) + τ_ff, zero when
disabled). Until a motor is first enabled the arm rests at its start pose (held by its stand);
after the final disable it falls limp under gravity, as the real arm does.

Firmware-like behaviour (``firmware=True``, the default; each part can be set on its own):

- replies packed by truncation and *wrapped*, not clamped, beyond a range (``wrap_replies``);
- the reported velocity and torque through first-order filters (``velocity_filter_hz``, the
  motor's V_BW; ``torque_filter_hz``): they lag the truth, as Damiao's do;
- registers (0x7FF frames: read, write; a store is not answered) — MST_ID, ESC_ID, TIMEOUT, CTRL_MODE,
  PMAX/VMAX/TMAX, V_BW — at factory values (TIMEOUT 0, MIT mode, the motors file's ranges)
  unless ``registers`` overrides them; ESC_ID/MST_ID writes re-id the motor;
- the motor's watchdog is the TIMEOUT register: *off* until the host writes it (factory 0), then
  a motor that hears nothing for TIMEOUT × 50 µs disables itself with status 0xD
  (``watchdog_s`` forces a fixed watchdog instead);
- a motor whose CTRL_MODE is not MIT answers and accepts enable but ignores MIT setpoints;
- clear error (FF×7 FB) clears a latched fault *and disarms* the motor;
- bus timing (``bus_timing``): every frame occupies the bus for its exact length at the
  configured bit rate (111–135 µs for 8 bytes at 1 Mbit/s); the commands of a burst win
  arbitration over the replies (lower ids), each reply goes out after the motor's turnaround
  (``latency_s``) once the bus is free — when a real bus would deliver it.

Faults (:class:`EmulatorFault`) are injected per joint from a time after enable: a silent motor,
late replies, corrupted or truncated frames, duplicated frames, a reply with the wrong id, a fault
status (over-current, over-temperature, lost communication…), a hot motor, a motor that stops
following MIT setpoints (``wrong_mode``), a wrapped velocity, an ESC id ≥ 0x10 that aliases the
status nibble (``alias``, active from the start) or a bus-off (an error frame, then silence).
"""

from __future__ import annotations

import heapq
import logging
import sys
import threading
import time
from dataclasses import dataclass

import numpy as np

from ama_pin.core.signals import first_order_hold
from ama_pin.hardware import damiao_registers as dr
from ama_pin.hardware import mit_codec as mc
from ama_pin.hardware.bus_timing import frame_time_s
from ama_pin.hardware.motors import MotorConfig, MotorsConfig
from ama_pin.hardware.transport import CAN_ERR_BUSOFF, bus_options

log = logging.getLogger(__name__)

GIL_SWITCH_INTERVAL_S = 2e-4
FAULT_KINDS = ("silent", "late", "corrupt", "truncate", "duplicate", "wrong_id", "status",
               "hot", "wrong_mode", "wrap_velocity", "alias", "bus_off")
DEFAULT_VELOCITY_FILTER_HZ = 200.0
"""The emulated V_BW: bandwidth of the reported velocity's first-order filter [Hz] (an assumption
to check on a motor: read V_BW with ``ama can read-registers``)."""
DEFAULT_TORQUE_FILTER_HZ = 200.0
"""Bandwidth of the reported torque's first-order filter [Hz] (an assumption, as V_BW)."""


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
        velocity_offset_rad_s: "wrap_velocity": added to the reported velocity before the
            (wrapping) packing — an overspeed beyond VMAX [rad/s, motor side].
    """

    kind: str
    joint: int
    after_s: float = 0.0
    latency_s: float = 0.05
    status: int = mc.DamiaoStatus.OVER_CURRENT
    temperature_c: float = 95.0
    velocity_offset_rad_s: float = 40.0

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
    registers: dict
    enabled: bool = False
    status: int = mc.DamiaoStatus.DISABLED
    command: mc.MitCommand = mc.MitCommand()
    last_frame_s: float = 0.0
    enabled_at_s: float | None = None
    temperature_mos_c: float = 32.0
    temperature_rotor_c: float = 30.0
    watchdog_trips: list = None  # (perf time, silence [s]) of each self-disable
    filter_t_s: float | None = None  # time of the filters' last update
    dq_in: float = 0.0  # the filters' last inputs and outputs (motor side)
    dq_out: float = 0.0
    tau_in: float = 0.0
    tau_out: float = 0.0

    @property
    def can_id(self) -> int:
        return int(self.registers[dr.Register.ESC_ID])

    @property
    def reply_id(self) -> int:
        return int(self.registers[dr.Register.MST_ID])

    @property
    def mit_mode(self) -> bool:
        return int(self.registers[dr.Register.CTRL_MODE]) == dr.CtrlMode.MIT


def factory_registers(m: MotorConfig, velocity_filter_hz: float) -> dict:
    """A motor's registers as ama-pin expects them after configure, TIMEOUT at the factory 0."""
    return {dr.Register.MST_ID: m.reply_id, dr.Register.ESC_ID: m.can_id,
            dr.Register.TIMEOUT: 0, dr.Register.CTRL_MODE: int(dr.CtrlMode.MIT),
            dr.Register.PMAX: m.ranges.position_rad[1], dr.Register.VMAX: m.ranges.velocity_rad_s[1],
            dr.Register.TMAX: m.ranges.torque_nm[1], dr.Register.V_BW: velocity_filter_hz}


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
        firmware: the defaults of the firmware-like options below (True) or the idealised
            emulator (False: clamped, unfiltered replies, no bus timing).
        wrap_replies: pack replies with wrap-around beyond the ranges (firmware).
        velocity_filter_hz, torque_filter_hz: bandwidth of the reported velocity (V_BW) and
            torque filters [Hz]; 0 = unfiltered.
        bus_timing: replies go out when a real bus at the motors file's bit rate would deliver
            them.
        watchdog_s: a fixed watchdog [s] instead of the TIMEOUT register (None: the register,
            off until the host writes it).
        registers: per joint, register values that differ from the factory ones, e.g.
            ``{2: {Register.CTRL_MODE: 2}}`` (a motor in position-velocity mode).
    """

    def __init__(self, config: MotorsConfig, plant=None, channel=None, interface: str = "virtual",
                 latency_s: float = 2e-4, faults: tuple[EmulatorFault, ...] = (),
                 watchdog_s: float | None = None, min_advance_s: float = 2e-4,
                 idle_advance_s: float = 2e-3, encoder_noise: tuple[float, float] = (0.0, 0.0),
                 seed: int = 0, firmware: bool = True, wrap_replies: bool | None = None,
                 velocity_filter_hz: float | None = None, torque_filter_hz: float | None = None,
                 bus_timing: bool | None = None, registers: dict | None = None):
        self.config = config
        self.plant = plant if plant is not None else StaticPlant(len(config.motors))
        self.channel = channel if channel is not None else config.bus.channel
        self.interface = interface
        self.latency_s = latency_s
        self.faults = tuple(faults)
        self.watchdog_s = watchdog_s
        self.wrap_replies = firmware if wrap_replies is None else wrap_replies
        self.velocity_filter_hz = ((DEFAULT_VELOCITY_FILTER_HZ if firmware else 0.0)
                                   if velocity_filter_hz is None else velocity_filter_hz)
        self.torque_filter_hz = ((DEFAULT_TORQUE_FILTER_HZ if firmware else 0.0)
                                 if torque_filter_hz is None else torque_filter_hz)
        self.bus_timing = firmware if bus_timing is None else bus_timing
        self.bitrate = config.bus.bitrate
        self._bus_free_s: dict[str, float] = {}  # per channel: when its bus is free again
        self.min_advance_s = min_advance_s
        self.idle_advance_s = idle_advance_s
        self.encoder_noise = tuple(float(v) for v in encoder_noise)
        self._rng = np.random.default_rng(seed)
        self.motors = []
        for m in config.motors:
            regs = factory_registers(m, self.velocity_filter_hz)
            regs.update({int(k): v for k, v in (registers or {}).get(m.joint, {}).items()})
            self.motors.append(_MotorState(m, regs, watchdog_trips=[]))
        self.channels = {str(config.channel_of(m)) if channel is None or len(config.channels) > 1
                         else str(self.channel) for m in config.motors}
        self._outbox: list = []  # (due, seq, channel, arbitration id, data, is error frame)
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
        """Reset the plant at rest at ``q_start_rad`` and start answering on the bus(es)."""
        if self._thread is not None:
            raise RuntimeError("emulator already started")
        if q_start_rad is not None:
            self.plant.reset(np.asarray(q_start_rad, float), np.zeros(len(self.motors)))
        import can  # lazy

        self._can = can
        self._buses = {c: can.Bus(interface=self.interface, channel=c, **bus_options(self.interface))
                       for c in sorted(self.channels)}
        self._plant_time_s = time.perf_counter()
        # the emulator shares the GIL with the control loop: a short switch interval bounds how
        # long a busy controller step can delay a reply (default 5 ms, half a 100 Hz period)
        self._old_switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(min(self._old_switch_interval, GIL_SWITCH_INTERVAL_S))
        self._thread = threading.Thread(target=self._run, name="motor-emulator", daemon=True)
        self._thread.start()
        self._ready.wait(1.0)

    def stop(self) -> None:
        """Stop answering and close the emulator's buses (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None
            for bus in self._buses.values():
                bus.shutdown()
            sys.setswitchinterval(self._old_switch_interval)
        if self._error is not None:
            error, self._error = self._error, None
            raise RuntimeError(f"motor emulator crashed: {error!r}") from error

    def __enter__(self) -> "MotorEmulator":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    def _channel_of(self, st: _MotorState) -> str:
        if len(self.channels) == 1:
            return next(iter(self.channels))
        return str(self.config.channel_of(st.config))

    # -- thread ---------------------------------------------------------------------------
    def _recv(self, timeout_s: float):
        """(channel, frame) from any bus, or None after ``timeout_s``."""
        if len(self._buses) == 1:
            (channel, bus), = self._buses.items()
            msg = bus.recv(timeout=timeout_s)
            return None if msg is None else (channel, msg)
        end = time.perf_counter() + timeout_s
        while True:
            for channel, bus in self._buses.items():
                msg = bus.recv(timeout=0)
                if msg is not None:
                    return channel, msg
            if time.perf_counter() >= end:
                return None
            time.sleep(5e-5)

    def _run(self) -> None:
        self._ready.set()
        try:
            while not self._stop.is_set():
                timeout = self.idle_advance_s
                if self._outbox:
                    timeout = min(timeout, max(self._outbox[0][0] - time.perf_counter(), 0.0))
                asked = time.perf_counter()
                got = self._recv(timeout)
                self.max_stall_s = max(self.max_stall_s, time.perf_counter() - asked - timeout)
                if got is not None:
                    batch = [got]
                    while (more := self._recv(0.0)) is not None:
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
            due, _, channel, arb_id, data, error = heapq.heappop(self._outbox)
            self.max_reply_delay_s = max(self.max_reply_delay_s, now - due)
            self._buses[channel].send(self._can.Message(arbitration_id=arb_id, data=data,
                                                        is_extended_id=False,
                                                        is_error_frame=error))
            self.frames_sent += 1

    def _queue_at(self, due_s: float, channel: str, arb_id: int, data: bytes,
                  error: bool = False) -> None:
        self._seq += 1
        heapq.heappush(self._outbox, (due_s, self._seq, channel, arb_id, data, error))

    def _bus_slot(self, channel: str, ready_s: float, arb_id: int, data: bytes) -> float:
        """When a frame ready at ``ready_s`` has been delivered on ``channel``, with bus timing:
        after that bus is free and the frame's own length (the bus is busy until then)."""
        if not self.bus_timing:
            return ready_s
        end = (max(ready_s, self._bus_free_s.get(channel, 0.0))
               + frame_time_s(arb_id, data, self.bitrate))
        self._bus_free_s[channel] = end
        return end

    def _watchdog(self) -> None:
        now = time.perf_counter()
        for st in self.motors:
            timeout_s = (self.watchdog_s if self.watchdog_s is not None
                         else int(st.registers[dr.Register.TIMEOUT]) * dr.TIMEOUT_UNIT_S)
            if st.enabled and timeout_s > 0 and now - st.last_frame_s > timeout_s:
                self._advance(now, self._motor_torques(*self.plant.state()))
                st.enabled, st.status = False, mc.DamiaoStatus.LOST_COMMUNICATION
                st.watchdog_trips.append((now, now - st.last_frame_s))

    # -- physics --------------------------------------------------------------------------
    def _motor_torques(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Joint torques [N·m] the motors apply at state (q, q̇) (MIT law, clamped to range; a
        motor not in MIT mode ignores the MIT setpoint and applies none)."""
        tau = np.zeros(len(self.motors))
        for i, st in enumerate(self.motors):
            if not st.enabled or not st.mit_mode:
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
        self.max_frame_delay_s = max(self.max_frame_delay_s, time.time() - batch[0][1].timestamp)
        q, dq = self.plant.state()
        tau_before = self._motor_torques(q, dq)
        q_now, dq_now = self._state_now(now, tau_before)
        if any(self.encoder_noise):
            n = len(self.motors)
            q_now = q_now + self.encoder_noise[0] * self._rng.standard_normal(n)
            dq_now = dq_now + self.encoder_noise[1] * self._rng.standard_normal(n)
        # with bus timing: the host's frames of the burst take the bus first (lower ids win
        # arbitration), then each reply once its motor turned around and the bus is free
        ends = [self._bus_slot(channel, now, msg.arbitration_id, bytes(msg.data))
                for channel, msg in batch]
        for (channel, msg), end in zip(batch, ends):
            self._on_frame(channel, msg, now, end, q_now, dq_now)
        if self._outbox and self._outbox[0][0] - time.perf_counter() < 1e-3:
            time.sleep(max(self._outbox[0][0] - time.perf_counter(), 0.0))
        self._flush()  # the replies go out before the (slower) integration
        self._advance(now, tau_before)  # the new commands act from now on

    def _motor_at(self, channel: str, can_id: int) -> int | None:
        for i, st in enumerate(self.motors):
            if st.can_id == can_id and self._channel_of(st) == channel:
                return i
        return None

    def _on_frame(self, channel: str, msg, now: float, rx_end: float, q: np.ndarray,
                  dq: np.ndarray) -> None:
        if msg.is_error_frame or msg.is_extended_id:
            return
        if msg.arbitration_id == dr.REGISTER_ID:
            self._on_register_frame(channel, bytes(msg.data), rx_end)
            return
        i = self._motor_at(channel, msg.arbitration_id)
        if i is None:
            return
        self.frames_received += 1
        st = self.motors[i]
        st.last_frame_s = now
        kind = mc.special_frame_kind(msg.data)
        if kind == "enable" and st.status in (mc.DamiaoStatus.DISABLED, mc.DamiaoStatus.ENABLED):
            st.enabled, st.status, st.enabled_at_s = True, mc.DamiaoStatus.ENABLED, now
        elif kind == "disable":
            st.enabled = False
            if st.status == mc.DamiaoStatus.ENABLED:
                st.status = mc.DamiaoStatus.DISABLED
        elif kind == "clear_error":  # firmware: clears a latched fault and disarms
            st.enabled, st.status = False, mc.DamiaoStatus.DISABLED
        elif kind is None and len(msg.data) == 8:
            st.command = mc.decode_command(bytes(msg.data), st.config.ranges)
        self._reply(i, now, rx_end, q, dq)

    def _on_register_frame(self, channel: str, data: bytes, rx_end: float) -> None:
        """A 0x7FF register request: answer on the motor's master id (read, write, store)."""
        try:
            req = dr.decode_register_frame(data)
        except dr.RegisterError:
            return
        i = self._motor_at(channel, req.esc_id)
        if i is None or self.motors[i].config.protocol != "damiao":
            return
        st = self.motors[i]
        self.frames_received += 1
        reply_id = st.reply_id
        if req.op == dr.Op.WRITE and req.register in st.registers:
            st.registers[req.register] = req.value
        if req.op not in (dr.Op.READ, dr.Op.WRITE):
            return  # a store (or refresh) gets no register answer, as in the vendor's driver
        value = st.registers.get(req.register, 0)
        answer = dr.encode_register_reply(req.esc_id, req.op, req.register, value)
        ready = rx_end + self.latency_s
        self._queue_at(self._bus_slot(channel, ready, reply_id, answer), channel, reply_id, answer)

    def _active_faults(self, i: int, now: float) -> list[tuple[int, EmulatorFault]]:
        st = self.motors[i]
        always = [(k, f) for k, f in enumerate(self.faults)
                  if f.joint == st.config.joint and f.kind == "alias"]
        if st.enabled_at_s is None:
            return always
        return always + [(k, f) for k, f in enumerate(self.faults)
                         if f.joint == st.config.joint and f.kind != "alias"
                         and now - st.enabled_at_s >= f.after_s]

    def _filtered(self, st: _MotorState, now: float, dq_m: float, tau_m: float) -> tuple[float, float]:
        """The reported velocity and torque: the true ones through the motor's filters."""
        if st.filter_t_s is None:
            st.dq_in = st.dq_out = dq_m
            st.tau_in = st.tau_out = tau_m
        else:
            dt = now - st.filter_t_s
            st.dq_out = first_order_hold(st.dq_out, st.dq_in, dq_m, dt, self.velocity_filter_hz)
            st.tau_out = first_order_hold(st.tau_out, st.tau_in, tau_m, dt, self.torque_filter_hz)
            st.dq_in, st.tau_in = dq_m, tau_m
        st.filter_t_s = now
        return st.dq_out, st.tau_out

    def _reply(self, i: int, now: float, rx_end: float, q: np.ndarray, dq: np.ndarray) -> None:
        st, m = self.motors[i], self.motors[i].config
        channel = self._channel_of(st)
        tau_joint = self._motor_torques(q, dq)[i]
        status, temp_mos, d0_id = st.status, st.temperature_mos_c, st.can_id
        delay, copies, mutate, dq_offset = self.latency_s, 1, None, 0.0
        dq_m, tau_m = self._filtered(st, now, m.direction * m.gear_ratio * dq[i],
                                     m.joint_to_motor_torque(tau_joint))
        for k, fault in self._active_faults(i, now):
            self.fault_onset_wall_s.setdefault(k, time.time())
            if fault.kind == "silent":
                return
            if fault.kind == "bus_off":
                if not getattr(self, "_bus_off_sent", False):
                    self._bus_off_sent = True
                    self._queue_at(rx_end, channel, CAN_ERR_BUSOFF, bytes(8), error=True)
                return
            if fault.kind == "late":
                delay += fault.latency_s
            elif fault.kind == "duplicate":
                copies = 2
            elif fault.kind == "wrong_id":
                d0_id = st.can_id + 1
            elif fault.kind == "alias":
                d0_id = st.can_id | 0x10  # ESC id ≥ 0x10: D0 = id | status << 4, not masked
            elif fault.kind == "wrong_mode":
                st.registers[dr.Register.CTRL_MODE] = int(dr.CtrlMode.POSITION_VELOCITY)
            elif fault.kind == "wrap_velocity":
                dq_offset = fault.velocity_offset_rad_s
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
            velocity_rad_s=dq_m + dq_offset, torque_nm=tau_m,
            status=status if m.protocol == "damiao" else None,
            error_code=0 if m.protocol == "katz" else None,
            temperature_mos_c=temp_mos,
            temperature_rotor_c=st.temperature_rotor_c if m.protocol == "damiao" else None)
        data = mc.encode_reply(reply, m.ranges, m.protocol, wrap=self.wrap_replies or dq_offset != 0)
        if m.protocol == "damiao" and d0_id > 0xF:  # the unmasked id ORs into the status nibble
            data = bytes([((int(status) << 4) | d0_id) & 0xFF]) + data[1:]
        if mutate == "corrupt":
            data = bytes([data[0], data[1] ^ 0x80]) + data[2:]  # position MSB flipped
        elif mutate == "truncate":
            data = data[:5]
        for _ in range(copies):
            if delay > self.latency_s:  # a late reply: it does not hold the bus meanwhile
                due = rx_end + delay
            else:
                due = self._bus_slot(channel, rx_end + delay, st.reply_id, data)
            self._queue_at(due, channel, st.reply_id, data)
