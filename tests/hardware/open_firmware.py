"""A second motor model for the tests, written from the open drivers' protocol, not from
``ama_pin.hardware.emulator`` nor from the project's notes: the safety tests run against both, so
that a wrong assumption shared by the emulator and the safety rules shows.

What each motor does, and where it comes from (public sources, read for this file):

- Katz / MIT "mini cheetah" firmware (bgkatz/motorcontrol: ``Core/Src/can.c``,
  ``stm32f4xx_it.c``, ``fsm.c``, ``math_ops.c``):
  - every frame received is answered, and the answer is packed *before* the frame is parsed
    (it reports the state the previous command produced);
  - the answer has 7 bytes: D0 the motor's CAN id, position 16 bits, velocity 12, current 12,
    then D6 the bus voltage in 8 bits over [0, 40] V; it goes out on the master id (0);
  - ``float_to_uint`` is ``(int)((x − lo)·(2^bits − 1)/(hi − lo))`` with no clamp: a value beyond
    its range wraps when stored into the bytes; ``uint_to_float`` decodes the bottom of the bin;
  - FF×7 FC enters motor mode, FD leaves it, FE sets zero; any other frame is an MIT command and
    only that resets the watchdog counter; past CAN_TIMEOUT (0 = none) the commands are zeroed
    (kp = kd = τ = 0) and the motor stays in motor mode.
- Damiao (the vendor's host driver cmjang/DM_Control_Python ``DM_CAN.py``, and the vendor's
  parameter description in Seeed's "Damiao series" wiki):
  - the state answer goes out on the master id: D0 = status << 4 | (id & 0xF), then position,
    velocity, torque as above, D6 the MOS and D7 the rotor temperature [°C];
  - registers over id 0x7FF: ``[id_l, id_h, op, rid, value (4 bytes, little-endian)]``,
    op 0x33 read and 0x55 write are answered on the master id with the value now held; 0xAA
    stores to flash (the host disables the motor first and expects no answer); 0xCC answers a
    state frame; RIDs 7–10, 13–16, 35–36 are uint32, the others float32;
  - TIMEOUT (RID 9) counts 50 µs cycles, 0 = off (until written): a motor that hears no frame for
    longer enters protection: disabled, status 0xD; FF×7 FB clears a fault.

The arm is a plant object (``reset``, ``advance``, ``state``: the project's sim plant is the
physics), integrated to the present before each batch of frames with the torques held since the
last one (MIT law τ = kp·(p − p_m) + kd·(v − v_m) + τ_ff, clamped to ±TMAX, zero when disabled).
Until a motor is first enabled the arm rests on its stand at the start pose.

Faults: the :class:`~ama_pin.hardware.emulator.EmulatorFault` *descriptions* (kind, joint, onset)
are reused so that one test can inject the same fault into either model; their behaviour here is
this file's own.
"""

from __future__ import annotations

import struct
import threading
import time

import numpy as np

KATZ_VB_RANGE_V = (0.0, 40.0)
DAMIAO_TIMEOUT_UNIT_S = 50e-6
REGISTER_ARB_ID = 0x7FF
CAN_ERR_BUSOFF = 0x40  # linux/can/error.h
U32_RIDS = set(range(7, 11)) | set(range(13, 17)) | {35, 36}
OP_READ, OP_WRITE, OP_STORE, OP_REFRESH = 0x33, 0x55, 0xAA, 0xCC
RID_MST_ID, RID_ESC_ID, RID_TIMEOUT, RID_CTRL_MODE = 7, 8, 9, 10
RID_PMAX, RID_VMAX, RID_TMAX, RID_V_BW = 21, 22, 23, 32
STATUS_DISABLED, STATUS_ENABLED, STATUS_LOST_COMMS = 0x0, 0x1, 0xD
FF7 = bytes([0xFF] * 7)


def firmware_float_to_uint(x: float, lo: float, hi: float, bits: int) -> int:
    """The firmware's packing: C ``(int)`` truncation toward zero, no clamp, then the low
    ``bits`` bits (what the byte stores keep): a value beyond the range wraps."""
    return int((x - lo) * ((1 << bits) - 1) / (hi - lo)) & ((1 << bits) - 1)


def firmware_uint_to_float(u: int, lo: float, hi: float, bits: int) -> float:
    """The firmware's unpacking: the bottom of the code's bin."""
    return u * (hi - lo) / ((1 << bits) - 1) + lo


class _Motor:
    """One motor's firmware state."""

    def __init__(self, m, registers: dict):
        self.cfg = m
        self.katz = m.protocol == "katz"
        self.regs = {RID_MST_ID: m.reply_id, RID_ESC_ID: m.can_id, RID_TIMEOUT: 0,
                     RID_CTRL_MODE: 1, RID_PMAX: float(m.ranges.position_rad[1]),
                     RID_VMAX: float(m.ranges.velocity_rad_s[1]),
                     RID_TMAX: float(m.ranges.torque_nm[1]), RID_V_BW: 1000.0}
        self.regs.update({int(k): v for k, v in registers.items()})
        self.flash = dict(self.regs)
        self.stores = 0  # stores honoured (motor disabled)
        self.stores_refused = 0  # stores received while enabled (ignored)
        self.enabled = False
        self.status = STATUS_DISABLED
        self.kp = self.kd = self.p_des = self.v_des = self.t_ff = 0.0
        self.last_rx_s = time.perf_counter()
        self.last_command_s = self.last_rx_s
        self.enabled_at_s: float | None = None
        self.watchdog_trips: list = []  # (perf time, silence [s])
        self.host_disable_s: float | None = None  # first disable frame from the host
        self.temperature_c = 35.0
        self.rotor_temperature_c = 30
        self.bus_voltage_v = 24.0

    # ranges: the Damiao ones live in its registers, the Katz ones are compiled in
    def span(self, what: str) -> tuple[float, float]:
        r = self.cfg.ranges
        if self.katz:
            return {"p": r.position_rad, "v": r.velocity_rad_s, "t": r.torque_nm,
                    "kp": r.kp, "kd": r.kd}[what]
        if what in ("kp", "kd"):
            return (0.0, 500.0) if what == "kp" else (0.0, 5.0)
        hi = float(self.regs[{"p": RID_PMAX, "v": RID_VMAX, "t": RID_TMAX}[what]])
        return -hi, hi

    @property
    def can_id(self) -> int:
        return int(self.cfg.can_id if self.katz else self.regs[RID_ESC_ID])

    @property
    def reply_id(self) -> int:
        return int(self.cfg.reply_id if self.katz else self.regs[RID_MST_ID])

    def torque_motor(self, p_m: float, v_m: float) -> float:
        """The MIT law on the motor shaft [N·m], clamped to the torque range (zero if off)."""
        if not self.enabled or (not self.katz and int(self.regs[RID_CTRL_MODE]) != 1):
            return 0.0
        t = self.kp * (self.p_des - p_m) + self.kd * (self.v_des - v_m) + self.t_ff
        lo, hi = self.span("t")
        return min(max(t, lo), hi)

    def unpack_command(self, d: bytes) -> None:
        p = (d[0] << 8) | d[1]
        v = (d[2] << 4) | (d[3] >> 4)
        kp = ((d[3] & 0xF) << 8) | d[4]
        kd = (d[5] << 4) | (d[6] >> 4)
        t = ((d[6] & 0xF) << 8) | d[7]
        self.p_des = firmware_uint_to_float(p, *self.span("p"), 16)
        self.v_des = firmware_uint_to_float(v, *self.span("v"), 12)
        self.kp = firmware_uint_to_float(kp, *self.span("kp"), 12)
        self.kd = firmware_uint_to_float(kd, *self.span("kd"), 12)
        self.t_ff = firmware_uint_to_float(t, *self.span("t"), 12)

    def zero_commands(self) -> None:
        self.kp = self.kd = self.t_ff = 0.0

    def pack_state(self, p_m: float, v_m: float, t_m: float, d0_id: int | None = None,
                   status: int | None = None, temperature_c: float | None = None) -> bytes:
        p = firmware_float_to_uint(p_m, *self.span("p"), 16)
        v = firmware_float_to_uint(v_m, *self.span("v"), 12)
        t = firmware_float_to_uint(t_m, *self.span("t"), 12)
        body = bytes([p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (t >> 8), t & 0xFF])
        ident = self.can_id if d0_id is None else d0_id
        temp = int(min(max(self.temperature_c if temperature_c is None else temperature_c, 0), 255))
        if self.katz:
            vb = firmware_float_to_uint(self.bus_voltage_v, *KATZ_VB_RANGE_V, 8)
            return bytes([ident & 0xFF]) + body + bytes([vb])
        st = self.status if status is None else status
        return bytes([((st << 4) | ident) & 0xFF]) + body + bytes([temp, self.rotor_temperature_c])


class OpenFirmwareArm:
    """The joint motors of a motors file, answering on a python-can bus as the open firmware
    does, driving ``plant``.

    Args:
        config: the motors file (ids, profiles, joint ↔ motor mapping: the rig's mechanics).
        plant: the arm (``reset``, ``advance``, ``state``).
        channel, interface: the bus (``"virtual"``, or ``"udp_multicast"`` between processes).
        faults: :class:`~ama_pin.hardware.emulator.EmulatorFault` descriptions to act out.
        registers: per joint, register values that differ from the factory ones.
        ignore_writes: register ids whose writes the firmware answers without taking the value
            (a firmware without that register: the read-back shows it).
        bus_voltage_v: the supply the Katz motors report in D6 [V].
        katz_can_timeout_s: the Katz motors' CAN_TIMEOUT (set with the vendor's tool; 0 = none):
            past it without an MIT command their commands are zeroed [s].
    """

    name = "open firmware"

    def __init__(self, config, plant, channel=None, interface: str = "virtual", faults=(),
                 registers: dict | None = None, ignore_writes=(), bus_voltage_v: float = 24.0,
                 katz_can_timeout_s: float = 0.0, **bus_kwargs):
        self.config = config
        self.plant = plant
        self.channel = channel if channel is not None else config.bus.channel
        self.interface = interface
        self.bus_kwargs = bus_kwargs
        self.faults = tuple(faults)
        self.ignore_writes = {int(r) for r in ignore_writes}
        self.katz_can_timeout_s = float(katz_can_timeout_s)
        self.motors = [_Motor(m, (registers or {}).get(m.joint, {})) for m in config.motors]
        for st in self.motors:
            st.bus_voltage_v = bus_voltage_v
        self.fault_onset_wall_s: dict[int, float] = {}
        self.frames_received = 0
        self.frames_sent = 0
        self.max_frame_delay_s = self.max_reply_delay_s = self.max_stall_s = 0.0
        self._pending: list = []  # (due perf time, arbitration id, data, error frame)
        self._moving = False
        self._plant_t = time.perf_counter()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._error: BaseException | None = None
        self._bus_off_sent = False

    # -- lifecycle --------------------------------------------------------------------------
    def start(self, q_start_rad=None) -> None:
        import can

        if q_start_rad is not None:
            self.plant.reset(np.asarray(q_start_rad, float), np.zeros(len(self.motors)))
        self._can = can
        kwargs = dict(self.bus_kwargs)
        if self.interface == "udp_multicast":
            kwargs.setdefault("hop_limit", 0)  # TTL 0: the frames never leave this host
        self._bus = can.Bus(interface=self.interface, channel=self.channel, **kwargs)
        self._plant_t = time.perf_counter()
        self._thread = threading.Thread(target=self._run, name="open-firmware", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None
            self._bus.shutdown()
        if self._error is not None:
            error, self._error = self._error, None
            raise RuntimeError(f"open firmware model crashed: {error!r}") from error

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()

    # -- physics ----------------------------------------------------------------------------
    def _motor_state(self, q: np.ndarray, dq: np.ndarray, i: int) -> tuple[float, float]:
        m = self.motors[i].cfg
        return (m.zero_offset_rad + m.direction * m.gear_ratio * q[i],
                m.direction * m.gear_ratio * dq[i])

    def _joint_torques(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        tau = np.zeros(len(self.motors))
        for i, st in enumerate(self.motors):
            t_m = st.torque_motor(*self._motor_state(q, dq, i))
            tau[i] = st.cfg.direction * st.cfg.gear_ratio * t_m
        return tau

    def _integrate_to(self, now: float) -> None:
        if not self._moving:
            self._plant_t = now
            return
        dt = now - self._plant_t
        if dt < 1e-4:
            return
        q, dq = self.plant.state()
        self.plant.advance(self._joint_torques(q, dq), dt)
        self._plant_t = now

    # -- thread -----------------------------------------------------------------------------
    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                asked = time.perf_counter()
                wait = 5e-4
                if self._pending:
                    wait = min(wait, max(0.0, self._pending[0][0] - asked))
                msg = self._bus.recv(timeout=wait)
                self.max_stall_s = max(self.max_stall_s, time.perf_counter() - asked - wait)
                batch = [] if msg is None else [msg]
                while msg is not None and (msg := self._bus.recv(timeout=0)) is not None:
                    batch.append(msg)
                now = time.perf_counter()
                self._integrate_to(now)
                if batch:
                    self.max_frame_delay_s = max(self.max_frame_delay_s,
                                                 time.time() - batch[0].timestamp)
                for frame in batch:
                    self._on_frame(frame, now)
                self._send_due()
                self._watchdogs(now)
        except Exception as exc:  # reported by stop(): a crashed model must fail the test
            self._error = exc

    def _send(self, arb_id: int, data: bytes, error: bool = False, delay_s: float = 0.0) -> None:
        self._pending.append((time.perf_counter() + delay_s, arb_id, bytes(data), error))
        self._pending.sort(key=lambda p: p[0])

    def _send_due(self) -> None:
        now = time.perf_counter()
        while self._pending and self._pending[0][0] <= now:
            due, arb_id, data, error = self._pending.pop(0)
            self.max_reply_delay_s = max(self.max_reply_delay_s, now - due)
            self._bus.send(self._can.Message(arbitration_id=arb_id, data=data,
                                             is_extended_id=False, is_error_frame=error))
            self.frames_sent += 1

    def _watchdogs(self, now: float) -> None:
        for st in self.motors:
            if st.katz:  # CAN_TIMEOUT counts from the last MIT command and zeroes the commands
                if (self.katz_can_timeout_s > 0 and st.enabled
                        and now - st.last_command_s > self.katz_can_timeout_s):
                    st.zero_commands()
                continue
            timeout_s = int(st.regs[RID_TIMEOUT]) * DAMIAO_TIMEOUT_UNIT_S
            silence = now - st.last_rx_s
            if st.enabled and timeout_s > 0 and silence > timeout_s:
                st.enabled, st.status = False, STATUS_LOST_COMMS
                st.watchdog_trips.append((now, silence))

    # -- frames -----------------------------------------------------------------------------
    def _on_frame(self, msg, now: float) -> None:
        if msg.is_error_frame or msg.is_extended_id or msg.is_remote_frame:
            return
        data = bytes(msg.data)
        if msg.arbitration_id == REGISTER_ARB_ID:
            self._on_register(data, now)
            return
        for i, st in enumerate(self.motors):
            if st.can_id == msg.arbitration_id:
                self.frames_received += 1
                self._on_motor_frame(i, st, data, now)
                return

    def _on_motor_frame(self, i: int, st: _Motor, data: bytes, now: float) -> None:
        q, dq = self.plant.state()
        p_m, v_m = self._motor_state(q, dq, i)
        t_before = st.torque_motor(p_m, v_m)
        st.last_rx_s = now
        special = data[7] if len(data) == 8 and data[:7] == FF7 else None
        if st.katz:  # answered before parsing: the state the previous command produced
            self._answer(i, st, p_m, v_m, t_before, now)
        if special == 0xFC:
            if st.status in (STATUS_DISABLED, STATUS_ENABLED):
                st.enabled, st.status = True, STATUS_ENABLED
                if st.enabled_at_s is None:
                    st.enabled_at_s = now
                self._moving = True
        elif special == 0xFD:
            if st.enabled and st.host_disable_s is None:
                st.host_disable_s = now
            st.enabled = False
            if st.status == STATUS_ENABLED:
                st.status = STATUS_DISABLED
        elif special == 0xFB and not st.katz:
            st.enabled, st.status = False, STATUS_DISABLED
        elif special == 0xFE:
            pass  # set zero: the tests never expect it (the host must never send it)
        elif len(data) == 8:
            st.unpack_command(data)
            st.last_command_s = now
        if not st.katz:
            self._answer(i, st, p_m, v_m, st.torque_motor(p_m, v_m), now)

    def _active(self, st: _Motor, now: float):
        for k, f in enumerate(self.faults):
            if f.joint != st.cfg.joint:
                continue
            if f.kind == "alias" or (st.enabled_at_s is not None and now - st.enabled_at_s >= f.after_s):
                yield k, f

    def _answer(self, i: int, st: _Motor, p_m: float, v_m: float, t_m: float, now: float) -> None:
        d0_id, status, temp, delay, copies, v_add, mangle = None, None, None, 0.0, 1, 0.0, None
        for k, f in self._active(st, now):
            self.fault_onset_wall_s.setdefault(k, time.time())
            if f.kind == "silent":
                return
            if f.kind == "bus_off":
                if not self._bus_off_sent:
                    self._bus_off_sent = True
                    self._send(CAN_ERR_BUSOFF, bytes(8), error=True)
                return
            if f.kind == "late":
                delay = f.latency_s
            elif f.kind == "duplicate":
                copies = 2
            elif f.kind == "wrong_id":
                d0_id = (st.can_id + 1) & 0xF
            elif f.kind == "alias":
                d0_id = st.can_id | 0x10  # an ESC id ≥ 0x10 spills into the status nibble
            elif f.kind == "wrong_mode":
                st.regs[RID_CTRL_MODE] = 2
            elif f.kind == "wrap_velocity":
                v_add = f.velocity_offset_rad_s
            elif f.kind == "status":
                st.enabled, st.status = False, int(f.status)
                if f.status in (0xB, 0xC):
                    temp = f.temperature_c
            elif f.kind == "hot":
                temp = f.temperature_c
            else:
                mangle = f.kind
        data = st.pack_state(p_m, v_m + v_add, t_m, d0_id, status, temp)
        if mangle == "corrupt":
            data = data[:1] + bytes([data[1] ^ 0x80]) + data[2:]
        elif mangle == "truncate":
            data = data[:5]
        for _ in range(copies):
            self._send(st.reply_id, data, delay_s=delay)

    def _on_register(self, data: bytes, now: float) -> None:
        if len(data) != 8:
            return
        esc_id, op, rid = data[0] | (data[1] << 8), data[2], data[3]
        for i, st in enumerate(self.motors):
            if st.katz or st.can_id != esc_id:
                continue
            self.frames_received += 1
            st.last_rx_s = now
            if op == OP_STORE:
                if st.enabled:
                    st.stores_refused += 1
                else:
                    st.flash = dict(st.regs)
                    st.stores += 1
                return  # no answer
            if op == OP_REFRESH:
                q, dq = self.plant.state()
                p_m, v_m = self._motor_state(q, dq, i)
                self._answer(i, st, p_m, v_m, st.torque_motor(p_m, v_m), now)
                return
            if op not in (OP_READ, OP_WRITE) or rid not in st.regs:
                return
            fmt = "<I" if rid in U32_RIDS else "<f"
            reply_id = st.reply_id  # a new master id takes effect after the answer
            if op == OP_WRITE and rid not in self.ignore_writes:
                st.regs[rid] = struct.unpack(fmt, data[4:8])[0]
            value = st.regs[rid]
            packed = struct.pack(fmt, int(value) if fmt == "<I" else float(value))
            self._send(reply_id, data[:4] + packed)
            return


def _torque_on(st: _Motor) -> bool:
    return st.enabled and (st.kp != 0.0 or st.kd != 0.0 or st.t_ff != 0.0)


def events_of(model: OpenFirmwareArm) -> dict:
    """What each motor did, in wall time (time.time()): for a test in another process."""
    offset = time.time() - time.perf_counter()
    out = {}
    for st in model.motors:
        out[str(st.cfg.joint)] = {
            "enabled": st.enabled, "torque_on": _torque_on(st), "status": st.status,
            "last_rx_wall_s": st.last_rx_s + offset,
            "watchdog_trips": [(t + offset, silence) for t, silence in st.watchdog_trips],
            "timeout_s": int(st.regs[RID_TIMEOUT]) * DAMIAO_TIMEOUT_UNIT_S,
            "host_disable_wall_s": None if st.host_disable_s is None else st.host_disable_s + offset,
            "stores": st.stores}
    return out


def main(argv=None) -> int:
    """Serve the motors of a motors file on a bus until SIGTERM, then write the motors' events
    as JSON. Prints "ready" once listening and "enabled" once every motor is enabled."""
    import argparse
    import json
    import signal
    import sys

    from ama_pin.hardware.motors import load_motors
    from ama_pin.model.robot import load_arm
    from ama_pin.sim.plant import Plant

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("--motors", required=True)
    ap.add_argument("--interface", default="udp_multicast")
    ap.add_argument("--channel", required=True)
    ap.add_argument("--q0", required=True, help="start pose [rad], comma-separated")
    ap.add_argument("--events", required=True, help="JSON file written at SIGTERM")
    args = ap.parse_args(argv)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    model = OpenFirmwareArm(load_motors(args.motors), Plant(load_arm()), channel=args.channel,
                            interface=args.interface)
    model.start([float(v) for v in args.q0.split(",")])
    print("ready", flush=True)
    said = False
    while not stop.wait(0.002):
        if not said and all(st.enabled for st in model.motors):
            print("enabled", flush=True)
            said = True
    events = events_of(model)
    model.stop()
    with open(args.events, "w") as f:
        json.dump(events, f)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
