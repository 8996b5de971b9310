"""The motors file (``urdf/motors.toml``): bus, joint ↔ motor mapping, ids, ranges, limits, safety.

Read strictly with :class:`ama_pin.core.config.Fields`; every inconsistency (duplicate ids, a torque
limit above the motor's range, a position limit the 16-bit position cannot represent, a joint
mapped twice or not at all) is a :class:`~ama_pin.core.errors.ConfigError` raised before any bus is
opened.

Joint ↔ motor mapping (joint side: the arm's q, τ; motor side: the shaft as the motor reports it)::

    q_motor = zero_offset_rad + direction · gear_ratio · q_joint
    τ_motor = direction · τ_joint / gear_ratio
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ama_pin.core.config import Fields, load_toml
from ama_pin.core.errors import ConfigError
from ama_pin.hardware.mit_codec import MitRanges
from ama_pin.hardware.profiles import DEFAULT_PROFILE, PROFILES
from ama_pin.hardware.start_config import StartConfig, read_start
from ama_pin.core.resources import DEFAULT_MOTORS

INTERFACES = ("socketcan", "virtual", "udp_multicast")
"""python-can interfaces a motors file may name: a real bus, the in-process virtual bus, and
udp_multicast (a bus between processes on one host: the host-death tests)."""
STOP_MODES = ("limp", "damped")
DAMIAO_MAX_ESC_ID = 0xF
"""Damiao ESC ids stay in 1…15: D0 of a reply is ``esc_id | status << 4``, not masked, so a
larger id aliases the status nibble (a disabled motor 0x11 would read "enabled")."""
DEFAULT_MOTOR_TIMEOUT_PERIODS = 5
"""The motors' own watchdog (Damiao TIMEOUT) when the file gives no ``motor_timeout_s``:
this many control periods."""


@dataclass(frozen=True)
class BusConfig:
    """The CAN bus: python-can interface ("socketcan" on the Pi, "virtual" in tests), channel, bit rate."""

    interface: str = "socketcan"
    channel: str = "can0"
    bitrate: int = 1_000_000


@dataclass(frozen=True)
class LoopConfig:
    """How one control cycle talks to the motors.

    Attributes:
        transactions_per_cycle: 2 — apply the new torque at once, then poll the state at the
            deadline (no added delay; 2 × 3 × (command + reply) of bus time per cycle); 1 — send
            the new torque at the deadline and use its reply as the measurement (half the bus
            load; the torque takes effect up to one period later); 0 — automatic: 2 for periods
            ≥ 4 ms (≤ 250 Hz), else 1.
        realtime_priority: SCHED_FIFO priority (1–99) of the loop from start to stop; 0 = normal
            scheduling (needs root or CAP_SYS_NICE; refused → a warning, normal priority).
        cpu_affinity: CPUs the loop's process runs on from start to stop (e.g. ``[3]``, a core
            isolated with ``isolcpus``); empty = any.
        gc_freeze: collect, then ``gc.freeze()`` and disable the cyclic collector from start to
            stop (no collector pause inside a cycle).
        mlock: lock the process's memory (``mlockall``) from start to stop (no page faults in a
            cycle; needs CAP_IPC_LOCK or a high ``ulimit -l``, else a warning).
    """

    transactions_per_cycle: int = 0
    realtime_priority: int = 0
    cpu_affinity: tuple[int, ...] = ()
    gc_freeze: bool = True
    mlock: bool = False

    def resolve(self, control_period_s: float) -> int:
        """The number of transactions per cycle at this control period."""
        if self.transactions_per_cycle:
            return self.transactions_per_cycle
        return 2 if control_period_s >= 4e-3 - 1e-12 else 1


@dataclass(frozen=True)
class SafetyConfig:
    """Run-time checks of the CAN backend.

    Attributes:
        max_temperature_c: any reported temperature above this stops the run [°C].
        start_tolerance_rad: at configure, |q − q_start| must be below this per joint [rad].
        stale_after_periods: a motor whose last valid reply is older than this many control
            periods stops the run.
        reply_timeout_s: how long one transaction waits for the replies [s] (bounded ``recv``;
            on a 1 Mbit/s bus the third of three motors answers about 0.8–1 ms after the first
            command).
        max_position_step_rad: two consecutive replies of one joint further apart than this are
            implausible (a corrupted frame) and stop the run [rad].
        motor_timeout_s: the motors' own watchdog, written to Damiao TIMEOUT (register 9) at
            configure and read back [s]; None = :data:`DEFAULT_MOTOR_TIMEOUT_PERIODS` control
            periods; 0 (off, the factory value) only with ``allow_no_motor_watchdog``.
        allow_no_motor_watchdog: accept ``motor_timeout_s = 0`` (a hung host then leaves the
            last torque applied for ever).
        check_registers: Damiao: read PMAX/VMAX/TMAX, CTRL_MODE, TIMEOUT, V_BW at configure,
            refuse a range or mode that differs, write TIMEOUT.
        torque_tracking_tolerance_nm: a joint whose measured torque differs from the command by
            more than this on every reply of ``torque_tracking_window_s`` stops the run (a motor
            ignoring its setpoints: wrong control mode) [N·m, joint side].
        torque_tracking_window_s: the window of that check [s].
        velocity_margin: a reported |velocity| above this fraction of the velocity range is a
            wrapped reply (the firmware wraps beyond ±VMAX) and stops the run.
        max_velocity_mismatch_rad_s: the reported velocity may differ from Δq/Δt of two
            consecutive replies by at most this [rad/s, joint side].
        stop: "limp" — every stop disables at once; "damped" — a host-side stop (QP failure,
            exception, Ctrl-C) first sends kd = ``damped_kd`` and the gravity feed-forward for
            ``damped_duration_s``, then disables (motor-side faults still go limp at once).
        damped_kd: damping of the damped stop [N·m·s/rad, motor side].
        damped_duration_s: length of the damped stop [s].
        max_tracking_error_rad: a joint farther than this from the run's reference on
            ``tracking_error_steps`` control steps in a row stops the run [rad].
        tracking_error_steps: that number of steps (≥ 1).
        max_stall_s: two consecutive loop events (a step's start, its wake-up at the deadline)
            further apart than this on the monotonic clock stop the run: the host stalled [s].
        disable_deadline_s: how long a stop keeps sending disable frames to a motor whose
            reply has not confirmed it [s].
    """

    max_temperature_c: float = 80.0
    start_tolerance_rad: float = 0.1
    stale_after_periods: float = 2.0
    reply_timeout_s: float = 1.5e-3
    max_position_step_rad: float = 0.5
    motor_timeout_s: float | None = None
    allow_no_motor_watchdog: bool = False
    check_registers: bool = True
    torque_tracking_tolerance_nm: float = 0.5
    torque_tracking_window_s: float = 0.05
    velocity_margin: float = 0.9
    max_velocity_mismatch_rad_s: float = 5.0
    stop: str = "limp"
    damped_kd: float = 0.5
    damped_duration_s: float = 0.5
    max_tracking_error_rad: float = 0.2
    tracking_error_steps: int = 5
    max_stall_s: float = 0.1
    disable_deadline_s: float = 0.25

    def motor_timeout(self, control_period_s: float) -> float:
        """The motors' watchdog [s] to write (TIMEOUT): the file's, else a few periods."""
        if self.motor_timeout_s is not None:
            return self.motor_timeout_s
        return DEFAULT_MOTOR_TIMEOUT_PERIODS * control_period_s


@dataclass(frozen=True)
class MotorConfig:
    """One joint motor.

    Attributes:
        joint: index of the arm joint it drives (1-based, as in the paper).
        name: label for messages.
        profile: profile name (key of :data:`ama_pin.hardware.profiles.PROFILES`).
        protocol: reply format, "damiao" or "katz".
        can_id: command arbitration id (11-bit).
        reply_id: arbitration id of its replies (Damiao master id; Katz/AK often 0).
        ranges: MIT ranges (profile defaults unless overridden).
        direction: +1 or −1 (motor axis vs joint axis).
        zero_offset_rad: motor position at joint zero [rad].
        gear_ratio: joint reduction outside the motor (≥ 1 slows the joint).
        position_limits_rad: (lo, hi) joint limits [rad]; beyond them the run stops.
        torque_limit_nm: |τ_joint| never exceeds this [N·m] (clamped before packing); default
            the profile's datasheet peak torque times ``gear_ratio``.
        channel: the CAN channel of this motor (one bus per motor; default the ``[bus]`` one).
    """

    joint: int
    name: str
    profile: str
    protocol: str
    can_id: int
    reply_id: int
    ranges: MitRanges
    direction: int
    zero_offset_rad: float
    gear_ratio: float
    position_limits_rad: tuple[float, float]
    torque_limit_nm: float
    channel: str = ""

    @property
    def reply_key(self) -> tuple[int, int]:
        """(reply arbitration id, id in D0) that identifies this motor's replies."""
        return self.reply_id, self.d0_id

    @property
    def d0_id(self) -> int:
        """The motor id as it appears in D0 of a reply (Damiao: low nibble only)."""
        return self.can_id & 0xF if self.protocol == "damiao" else self.can_id & 0xFF

    def joint_to_motor_position(self, q_rad: float) -> float:
        """Motor shaft position [rad] for joint position ``q_rad``."""
        return self.zero_offset_rad + self.direction * self.gear_ratio * q_rad

    def motor_to_joint(self, q_m: float, dq_m: float, tau_m: float) -> tuple[float, float, float]:
        """(q [rad], q̇ [rad/s], τ [N·m]) of the joint from the motor's reply."""
        k = self.direction * self.gear_ratio
        return (q_m - self.zero_offset_rad) / k, dq_m / k, self.direction * self.gear_ratio * tau_m

    def joint_to_motor_torque(self, tau_joint_nm: float) -> float:
        """Motor torque [N·m] for joint torque ``tau_joint_nm``."""
        return self.direction * tau_joint_nm / self.gear_ratio

    def motor_to_joint_torque(self, tau_motor_nm: float) -> float:
        """Joint torque [N·m] produced by motor torque ``tau_motor_nm``."""
        return self.direction * self.gear_ratio * tau_motor_nm


@dataclass(frozen=True)
class MotorsConfig:
    """The whole motors file: bus, safety, one motor per joint (sorted by joint)."""

    bus: BusConfig
    safety: SafetyConfig
    motors: tuple[MotorConfig, ...]
    source: str = ""
    loop: LoopConfig = LoopConfig()
    start: StartConfig = StartConfig()

    @property
    def torque_limit_nm(self) -> np.ndarray:
        """Per-joint torque limits (n,) [N·m]."""
        return np.array([m.torque_limit_nm for m in self.motors])

    @property
    def channels(self) -> tuple[str, ...]:
        """The distinct CAN channels of the motors, in joint order."""
        return tuple(dict.fromkeys(m.channel or self.bus.channel for m in self.motors))

    def channel_of(self, motor: MotorConfig) -> str:
        """The channel ``motor`` is on."""
        return motor.channel or self.bus.channel

    def route(self, reply_id: int, d0: int, channel: str | None = None) -> int | None:
        """Index of the motor a reply belongs to, from its arbitration id and first byte (and
        the channel it came on, when the motors are on several buses).

        Damiao replies carry the id in D0's low nibble (the high nibble is the status), Katz/AK
        replies the whole id in D0. None: no configured motor sends such a reply.
        """
        for i, m in enumerate(self.motors):
            if channel is not None and self.channel_of(m) != channel:
                continue
            if m.reply_id == reply_id and m.d0_id == (d0 & 0xF if m.protocol == "damiao" else d0):
                return i
        return None


def _pair(f: Fields, key: str, default) -> tuple[float, float]:
    lo, hi = f.vector(key, 2, default=list(default) if default is not None else ...)
    if not lo < hi:
        raise f.error(key, f"expected [lo, hi] with lo < hi, got [{lo}, {hi}]")
    return lo, hi


def _read_motor(table: dict, prefix: str, source: str) -> MotorConfig:
    with Fields(table, prefix, source) as f:
        joint = f.int("joint", minimum=1)
        name = f.str("name", f"joint{joint}")
        profile_name = f.str("profile", DEFAULT_PROFILE, choices=tuple(PROFILES))
        profile = PROFILES[profile_name]
        can_id = f.int("can_id", minimum=1)
        reply_id = f.int("reply_id", minimum=0)
        for key, value in (("can_id", can_id), ("reply_id", reply_id)):
            if value > 0x7FF:
                raise f.error(key, f"expected a standard 11-bit id ≤ 0x7FF, got 0x{value:X}")
        if profile.protocol == "damiao" and can_id > DAMIAO_MAX_ESC_ID:
            raise f.error("can_id", f"Damiao ESC ids must be 1…15, got 0x{can_id:X}: D0 of a "
                          "reply is the id with the status in its high nibble, so a larger id "
                          "aliases the status (re-id the motor: ama can set-id)")
        base = profile.ranges
        ranges = MitRanges(position_rad=_pair(f, "position_range_rad", base.position_rad),
                           velocity_rad_s=_pair(f, "velocity_range_rad_s", base.velocity_rad_s),
                           torque_nm=_pair(f, "torque_range_nm", base.torque_nm),
                           kp=_pair(f, "kp_range", base.kp), kd=_pair(f, "kd_range", base.kd))
        gear_ratio = f.float("gear_ratio", 1.0, positive=True)
        direction = f.int("direction", 1, minimum=-1)
        if direction not in (-1, 1):
            raise f.error("direction", f"expected 1 or -1, got {direction}")
        motor = MotorConfig(
            joint=joint, name=name, profile=profile_name, protocol=profile.protocol,
            can_id=can_id, reply_id=reply_id, ranges=ranges, direction=direction,
            zero_offset_rad=f.float("zero_offset_rad", 0.0),
            gear_ratio=gear_ratio,
            position_limits_rad=_pair(f, "position_limits_rad", None),
            torque_limit_nm=f.float("torque_limit_nm", profile.peak_torque_nm * gear_ratio,
                                    positive=True),
            channel=f.str("channel", ""))
        _check_motor_ranges(motor, f)
    return motor


def _check_motor_ranges(m: MotorConfig, f: Fields) -> None:
    tau_max = m.torque_limit_nm / m.gear_ratio
    lo, hi = m.ranges.torque_nm
    if tau_max > min(-lo, hi) + 1e-12:
        raise f.error("torque_limit_nm",
                      f"{m.torque_limit_nm} N·m at the joint is {tau_max:g} N·m at the motor, above "
                      f"the {m.profile} torque range [{lo:g}, {hi:g}] N·m (a packed value would wrap)")
    p_lo, p_hi = m.ranges.position_rad
    ends = [m.joint_to_motor_position(q) for q in m.position_limits_rad]
    if min(ends) < p_lo or max(ends) > p_hi:
        raise f.error("position_limits_rad",
                      f"joint limits {list(m.position_limits_rad)} rad map to motor positions "
                      f"[{min(ends):g}, {max(ends):g}] rad, outside the {m.profile} position range "
                      f"[{p_lo:g}, {p_hi:g}] rad (the 16-bit position would wrap)")


def _check_ids(motors: list[MotorConfig], n_joints: int, source: str, bus_channel: str) -> None:
    joints = sorted(m.joint for m in motors)
    if joints != list(range(1, n_joints + 1)):
        raise ConfigError("motors", f"expected exactly one motor per joint 1..{n_joints}, got "
                          f"joints {joints}", source)
    seen: dict = {}
    for m in motors:
        channel = m.channel or bus_channel  # ids only clash on the same bus
        for key, what in ((("cmd", channel, m.can_id), "can_id"),
                          (("reply", channel, m.reply_key), "reply id + D0 id")):
            if key in seen:
                raise ConfigError(f"motors[joint {m.joint}].{what.split()[0]}",
                                  f"duplicate {what} {key[2]} on channel {channel} (also joint "
                                  f"{seen[key]}): replies would be credited to the wrong motor",
                                  source)
            seen[key] = m.joint
    for m in motors:
        channel = m.channel or bus_channel
        command_ids = {o.can_id for o in motors if (o.channel or bus_channel) == channel}
        if m.reply_id in command_ids:
            raise ConfigError(f"motors[joint {m.joint}].reply_id",
                              f"reply id 0x{m.reply_id:X} is also a command id", source)


def load_motors(path: str | Path | None = None, n_joints: int = 3) -> MotorsConfig:
    """Read and validate a motors file (default ``urdf/motors.toml``).

    Raises:
        ConfigError: any bad, missing, unknown or inconsistent field.
    """
    path = Path(path) if path is not None else DEFAULT_MOTORS
    source = str(path)
    with Fields(load_toml(path), "", source) as f:
        with f.sub("bus", {}) as b:
            bus = BusConfig(interface=b.str("interface", "socketcan", choices=INTERFACES),
                            channel=b.str("channel", "can0"),
                            bitrate=b.int("bitrate", 1_000_000, minimum=10_000))
        with f.sub("safety", {}) as s:
            d = SafetyConfig()
            safety = SafetyConfig(
                max_temperature_c=s.float("max_temperature_c", d.max_temperature_c, positive=True),
                start_tolerance_rad=s.float("start_tolerance_rad", d.start_tolerance_rad, positive=True),
                stale_after_periods=s.float("stale_after_periods", d.stale_after_periods, positive=True),
                reply_timeout_s=s.float("reply_timeout_s", d.reply_timeout_s, positive=True),
                max_position_step_rad=s.float("max_position_step_rad", d.max_position_step_rad,
                                              positive=True),
                motor_timeout_s=(s.float("motor_timeout_s", nonnegative=True)
                                 if s.has("motor_timeout_s") else None),
                allow_no_motor_watchdog=s.bool("allow_no_motor_watchdog", False),
                check_registers=s.bool("check_registers", True),
                torque_tracking_tolerance_nm=s.float("torque_tracking_tolerance_nm",
                                                     d.torque_tracking_tolerance_nm, positive=True),
                torque_tracking_window_s=s.float("torque_tracking_window_s",
                                                 d.torque_tracking_window_s, positive=True),
                velocity_margin=s.float("velocity_margin", d.velocity_margin, positive=True),
                max_velocity_mismatch_rad_s=s.float("max_velocity_mismatch_rad_s",
                                                    d.max_velocity_mismatch_rad_s, positive=True),
                stop=s.str("stop", "limp", choices=STOP_MODES),
                damped_kd=s.float("damped_kd", d.damped_kd, positive=True),
                damped_duration_s=s.float("damped_duration_s", d.damped_duration_s,
                                          positive=True),
                max_tracking_error_rad=s.float("max_tracking_error_rad",
                                               d.max_tracking_error_rad, positive=True),
                tracking_error_steps=s.int("tracking_error_steps", d.tracking_error_steps,
                                           minimum=1),
                max_stall_s=s.float("max_stall_s", d.max_stall_s, positive=True),
                disable_deadline_s=s.float("disable_deadline_s", d.disable_deadline_s,
                                           positive=True))
            if safety.motor_timeout_s == 0 and not safety.allow_no_motor_watchdog:
                raise s.error("motor_timeout_s", "0 switches the motors' own watchdog off (a "
                              "hung or powered-off host would leave the last torque applied for "
                              "ever); give a few control periods, or set "
                              "allow_no_motor_watchdog = true to accept that")
            if not 0 < safety.velocity_margin <= 1:
                raise s.error("velocity_margin", f"expected a fraction in (0, 1], got "
                              f"{safety.velocity_margin}")
        with f.sub("loop", {}) as lp:
            affinity = lp.vector("cpu_affinity", default=[])
            if any(c != int(c) or c < 0 for c in affinity):
                raise lp.error("cpu_affinity", f"expected CPU numbers ≥ 0, got {list(affinity)}")
            loop = LoopConfig(transactions_per_cycle=lp.int("transactions_per_cycle", 0, minimum=0),
                              realtime_priority=lp.int("realtime_priority", 0, minimum=0),
                              cpu_affinity=tuple(int(c) for c in affinity),
                              gc_freeze=lp.bool("gc_freeze", True), mlock=lp.bool("mlock", False))
        if loop.realtime_priority > 99:
            raise ConfigError("loop.realtime_priority",
                              f"expected 0 (off) or 1–99, got {loop.realtime_priority}", source)
        if loop.transactions_per_cycle > 2:
            raise ConfigError("loop.transactions_per_cycle",
                              f"expected 0 (auto), 1 or 2, got {loop.transactions_per_cycle}", source)
        if not 1.0 <= safety.stale_after_periods <= 5.0:
            raise ConfigError("safety.stale_after_periods",
                              f"expected 1–5 periods, got {safety.stale_after_periods}", source)
        with f.sub("start", {}) as st:
            start = read_start(st)
        motors = [_read_motor(t, f"motors[{i}]", source) for i, t in enumerate(f.tables("motors"))]
    _check_ids(motors, n_joints, source, bus.channel)
    return MotorsConfig(bus=bus, safety=safety, motors=tuple(sorted(motors, key=lambda m: m.joint)),
                        source=source, loop=loop, start=start)
