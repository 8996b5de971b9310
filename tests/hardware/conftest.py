"""Shared fixtures of the hardware tests: virtual-bus motors files, a frame sniffer, a PD+gravity
controller, short references and a helper that runs the real control loop over CAN against the
emulator driven by the simulator's plant (ama_pin.sim.plant.Plant)."""

from __future__ import annotations

import itertools
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pytest

from ama_pin.core.config import load_toml, write_toml
from tests.toml_edit import edited_toml
from ama_pin.core.protocols import ControlOutput
from ama_pin.hardware import mit_codec as mc
from ama_pin.hardware.can_backend import CanBackend
from ama_pin.hardware.factory import make_can_backend
from ama_pin.core.resources import DEFAULT_MOTORS
from ama_pin.hardware.motors import load_motors
from ama_pin.experiment.loop import run_closed_loop
from ama_pin.model.dynamics import FullDynamics
from ama_pin.model.robot import load_arm
from ama_pin.core.protocols import JointReference
from ama_pin.sim.plant import Plant

Q0 = np.array([0.0, -0.4, 0.6])
TEST_REPLY_TIMEOUT_S = 0.004
_channels = itertools.count()


JOINT_LIMIT_NM = 5.0
"""The joint torque limit of the test motors files: below the codec's ±10 N·m range, so a frame
that went out unclamped (above the joint limit but inside the codec range) shows."""


AK80_6 = {"profile": "AK80-6", "reply_id": 0x00}
"""The edits of a motor that make it a CubeMars AK80-6 (replies on master id 0)."""


def motors_data() -> dict:
    """The shipped motors file as plain data (to be changed and written, :func:`write_motors`)."""
    return load_toml(DEFAULT_MOTORS)


def write_motors(tmp_path, *, motors: dict[int, dict] | None = None, safety: dict | None = None,
                 loop: dict | None = None, start: dict | None = None,
                 joint_limit_nm: float = JOINT_LIMIT_NM, bus: dict | None = None) -> tuple:
    """The shipped motors file on a fresh virtual channel, built as data: every joint limited to
    ``joint_limit_nm``, then ``motors`` ({joint: {key: value}}), ``safety``, ``loop``, ``start``
    and ``bus`` set in their tables (``start`` default ``{"hold": False}``, the direct start of
    the tests of the streaming rules; ``{}`` keeps the shipped hold start); returns
    (path, channel)."""
    channel = f"test-can-{next(_channels)}"
    data = motors_data()
    data["bus"].update(interface="virtual", channel=channel, **(bus or {}))
    # the emulator is a thread of the test process on a shared machine: give it 4 ms to answer
    # (2 × 4 ms still fit in the 10 ms period; real motors answer in about 0.2–1 ms), and a
    # motor watchdog (TIMEOUT, written at configure) that a 50 ms stall of the loaded test
    # process does not trip (the host-frozen test sets its own)
    data["safety"].update(reply_timeout_s=TEST_REPLY_TIMEOUT_S, motor_timeout_s=0.25,
                          **(safety or {}))
    for motor in data["motors"]:
        motor["torque_limit_nm"] = joint_limit_nm
    for joint, edits in (motors or {}).items():
        data["motors"][joint - 1].update(edits)
    data["loop"].update(loop or {})
    data["start"].update({"hold": False} if start is None else start)
    path = write_toml(tmp_path / f"{channel}.toml", data)
    return path, channel


class Sniffer:
    """A listener on the virtual channel: sees every frame the backend and the emulator send."""

    def __init__(self, channel):
        import can

        self.bus = can.Bus(interface="virtual", channel=channel)
        self.frames: list = []

    def collect(self) -> list:
        while (msg := self.bus.recv(timeout=0)) is not None:
            self.frames.append(msg)
        return self.frames

    def close(self) -> None:
        self.collect()
        self.bus.shutdown()


class PDGravity:
    """τ = G(q) + Kp (q_ref − q) + Kd (q̇_ref − q̇), on the arm's rigid-body model."""

    name = "pd+gravity"

    def __init__(self, kp=(30.0, 40.0, 30.0), kd=(2.0, 2.5, 1.5)):
        self.dyn = FullDynamics(load_arm().model)
        self.kp, self.kd = np.array(kp), np.array(kd)

    def reset(self, reference, meas, tau_prev_nm):
        self.ref = reference

    def step(self, k, meas):
        q_ref, dq_ref = self.ref.q_rad[k], self.ref.dq_rad_s[k]
        tau = (self.dyn.gravity(meas.q_rad) + self.kp * (q_ref - meas.q_rad)
               + self.kd * (dq_ref - meas.dq_rad_s))
        return ControlOutput(tau_nm=tau)


class Misbehaving(PDGravity):
    """PD+gravity that, from step ``at_step`` on, raises ``error`` or reports a failed QP."""

    def __init__(self, at_step: int, error: BaseException | None = None, qp_fail: bool = False):
        super().__init__()
        self.at_step, self.error, self.qp_fail = at_step, error, qp_fail
        self.onset_wall_s = None

    def step(self, k, meas):
        out = super().step(k, meas)
        if k >= self.at_step:
            if self.onset_wall_s is None:
                self.onset_wall_s = time.time()
            if self.error is not None:
                raise self.error
            if self.qp_fail:
                return ControlOutput(tau_nm=out.tau_nm, qp_failed=True)
        return out


def sine_reference(duration_s: float, dt_s: float, amplitude_rad=(0.1, 0.15, 0.2),
                   q0=Q0, freq_hz: float = 1.0) -> JointReference:
    """q = q0 + A sin(2π f t): a smooth joint reference starting at rest-ish at q0."""
    t = np.arange(int(round(duration_s / dt_s)) + 1) * dt_s
    w = 2 * np.pi * freq_hz
    a = np.asarray(amplitude_rad)
    s = np.sin(w * t)[:, None] ** 2
    ds = (2 * np.sin(w * t) * np.cos(w * t) * w)[:, None]
    dds = (2 * w * w * np.cos(2 * w * t))[:, None]
    return JointReference(t_s=t, q_rad=q0 + a * s, dq_rad_s=a * ds, ddq_rad_s2=a * dds,
                          wrist_m=np.full((len(t), 3), np.nan), branch="LU")


@dataclass
class CanRun:
    """What a run over the virtual bus produced."""

    log: object
    error: BaseException | None
    frames: list
    config: object
    emulator: object
    backend: object
    period_s: float
    extra: dict = field(default_factory=dict)

    def host_frames(self) -> list:
        ids = {m.can_id for m in self.config.motors}
        return [f for f in self.frames if f.arbitration_id in ids]

    def reply_frames(self) -> list:
        ids = {m.reply_id for m in self.config.motors}
        return [f for f in self.frames if f.arbitration_id in ids]


def starved(run: "CanRun") -> bool:
    """Whether the shared machine starved this run (the emulator is a thread of this process).

    True when the loop itself slipped (a sample more than half a period late, a skipped
    deadline) or the emulator read a frame, or sent a reply, later than a real motor's reply
    would have been missed (the reply timeout) — something a motor's firmware never does.
    """
    if run is None:
        return False
    stats = run.backend.stats()
    host = ((stats["period_error"]["max_us"] or 0.0) > 0.5 * run.period_s * 1e6
            or stats["skipped_deadlines"] > 0)
    emu = run.emulator
    device = emu is not None and (max(emu.max_frame_delay_s + emu.max_reply_delay_s,
                                      emu.max_stall_s) > 0.5 * TEST_REPLY_TIMEOUT_S)
    return host or device


def _timing_note(run) -> str:
    if run is None:
        return "no run"
    stats, emu = run.backend.stats(), run.emulator
    return (f"host max period error {stats['period_error']['max_us']} µs, skipped "
            f"{stats['skipped_deadlines']}; emulator frame delay {emu.max_frame_delay_s * 1e3:.2f} ms, "
            f"reply delay {emu.max_reply_delay_s * 1e3:.2f} ms, stall {emu.max_stall_s * 1e3:.2f} ms")


LAST_RUN: list = [None]


def retry_if_starved(check, attempts: int = 4):
    """Run ``check()`` (a run plus its assertions); repeat it if it failed on a starved run.

    A failure on a run that was not starved is raised at once: the retry only covers the
    machine, never the code under test.
    """
    for attempt in range(attempts):
        LAST_RUN[0] = None
        try:
            return check()
        except AssertionError as exc:
            if attempt == attempts - 1 or not starved(LAST_RUN[0]):
                raise AssertionError(f"{exc}\n[timing of that run: {_timing_note(LAST_RUN[0])}]") from exc
            print(f"\nretrying: the shared machine starved the run ({str(exc)[:200]})")


def run_over_can(motors_path, channel, controller=None, duration_s=0.4, period_s=0.01,
                 faults=(), plant=None, torque_limit_nm=10.0, slew_limit_nm=10.0,
                 emulator_options=None, **backend_options) -> "CanRun":
    """Run the real loop over the virtual bus against the emulator, on a fresh channel."""
    channel = f"{channel}-{next(_channels)}"
    motors_path = edited_toml(motors_path, {"bus.channel": channel},
                              Path(motors_path).with_name(f"{channel}.toml"))
    make = controller if callable(controller) and not hasattr(controller, "step") else None
    run = _run_once(motors_path, channel, make() if make else controller, duration_s, period_s,
                    faults, plant, torque_limit_nm, slew_limit_nm, emulator_options,
                    backend_options)
    LAST_RUN[0] = run
    return run


def open_firmware():
    """The module tests/hardware/open_firmware.py (loaded by path: tests are no package)."""
    import importlib.util
    import sys

    name = "ama_pin_tests_open_firmware"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name("open_firmware.py"))
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


MOTOR_MODEL = ["emulator"]
"""Which motor model :func:`run_over_can` puts behind the bus (set by the ``motor_model``
fixture): "emulator" (ama_pin.hardware.emulator) or "open" (open_firmware.OpenFirmwareArm)."""


def make_backend(motors_path, channel, period_s, plant, faults=(), emulator_options=None,
                 model: str | None = None, **backend_options):
    """A CAN backend on the virtual ``channel`` with the current motor model behind it."""
    model = model or MOTOR_MODEL[0]
    safety = load_motors(motors_path).safety  # the file's thresholds, not the emulate defaults
    backend_options = {"stale_after_periods": safety.stale_after_periods,
                       "reply_timeout_s": safety.reply_timeout_s, **backend_options}
    if model == "emulator":
        return make_can_backend(motors_path, "virtual", channel, period_s, emulate=True,
                                plant=plant, faults=tuple(faults),
                                emulator_options=emulator_options, **backend_options)
    OpenFirmwareArm = open_firmware().OpenFirmwareArm
    options = dict(emulator_options or {})
    device = OpenFirmwareArm(load_motors(motors_path), plant, channel=channel,
                             faults=tuple(faults), registers=options.pop("registers", None),
                             ignore_writes=options.pop("ignore_writes", ()))
    return CanBackend(load_motors(motors_path), period_s, interface="virtual", channel=channel,
                      emulator=device, **backend_options)


def _run_once(motors_path, channel, controller, duration_s, period_s, faults, plant,
              torque_limit_nm, slew_limit_nm, emulator_options=None, backend_options=None) -> CanRun:
    plant = plant or Plant(load_arm())
    controller = controller or PDGravity()
    backend = make_backend(motors_path, channel, period_s, plant, faults, emulator_options,
                           **(backend_options or {}))
    if hasattr(controller, "set_gravity_model") or hasattr(backend, "set_gravity_model"):
        backend.set_gravity_model(FullDynamics(load_arm().model).gravity)
    sniffer = Sniffer(channel)
    reference = sine_reference(duration_s, period_s)
    tau_hold = FullDynamics(load_arm().model).gravity(reference.q_rad[0])
    log, error = None, None
    try:
        log = run_closed_loop(backend, controller, reference, tau_hold, np.full(3, torque_limit_nm),
                              np.full(3, slew_limit_nm))
    except BaseException as exc:  # the test inspects what was raised
        error = exc
    time.sleep(0.01)  # let the emulator's last replies reach the sniffer
    sniffer.close()
    return CanRun(log if log is not None else getattr(error, "log", None), error, sniffer.frames,
                  load_motors(motors_path), backend.emulator, backend, period_s,
                  extra={"controller": controller, "reference": reference})


def sim_run(duration_s: float = 0.4, period_s: float = 0.01, controller=None,
            joint_limit_nm: float = JOINT_LIMIT_NM):
    """The same PD+gravity run on the simulated plant with no bus (the sim backend): the
    trajectory a CAN run must reproduce, up to the bus's latency and the codec's steps."""
    from ama_pin.sim.backend import SimBackend

    reference = sine_reference(duration_s, period_s)
    tau_hold = FullDynamics(load_arm().model).gravity(reference.q_rad[0])
    backend = SimBackend(Plant(load_arm()), period_s, torque_limit_nm=np.full(3, joint_limit_nm))
    return run_closed_loop(backend, controller or PDGravity(), reference, tau_hold,
                           np.full(3, 10.0), np.full(3, 10.0))


def assert_frames_safe(run, reason: str, pure_torque: bool = True, enabled: bool = True) -> list:
    """RunFailed for ``reason``; every torque frame within the joint's limit (and kp = kd = 0
    when ``pure_torque``); the zero commands then the disables of every motor last; enabled
    once (or never). Returns the decoded host frames."""
    from ama_pin.core.errors import RunFailed

    assert isinstance(run.error, RunFailed), f"expected RunFailed, got {run.error!r}"
    assert re.search(reason, str(run.error)), str(run.error)
    frames = decoded_host_commands(run)
    limits = {m.can_id: m.torque_limit_nm / m.gear_ratio for m in run.config.motors}
    for f, kind, cmd in frames:
        if kind == "command":
            assert abs(cmd.torque_nm) <= limits[f.arbitration_id] + 1e-9
            if pure_torque:
                assert cmd.kp == 0.0 and cmd.kd == 0.0
    n = len(run.config.motors)
    kinds = [k for _, k, _ in frames]
    last_command = max(i for i, k in enumerate(kinds) if k == "command")
    zeros, disables = frames[last_command + 1 - n:last_command + 1], frames[last_command + 1:]
    assert [k for _, k, _ in zeros] == ["command"] * n
    assert all(abs(c.torque_nm) < 3e-3 for _, _, c in zeros)  # τ = 0 → −2.4 mN·m
    # then disables only (re-sent to a motor that did not confirm), every motor at least once
    assert {k for _, k, _ in disables} == {"disable"}
    assert sorted({f.arbitration_id for f, _, _ in disables}) == sorted(limits)
    assert kinds.count("enable") == (n if enabled else 0)  # enabled once, never re-enabled
    assert "zero" not in kinds  # never SET_ZERO: it would redefine the encoder zero mid-run
    if enabled:
        assert max(i for i, k in enumerate(kinds) if k == "enable") < last_command + 1 - n
    return frames


def note_run(backend, emulator, period_s: float = 0.01) -> None:
    """Record a run made without :func:`run_over_can` for :func:`retry_if_starved`."""
    LAST_RUN[0] = CanRun(None, None, [], None, emulator, backend, period_s)


@dataclass(frozen=True)
class HardwareKit:
    """The helpers of this file, typed (tests cannot import conftest under
    --import-mode=importlib)."""

    Q0: np.ndarray
    JOINT_LIMIT_NM: float
    Sniffer: type
    PDGravity: type
    Misbehaving: type
    run_over_can: Callable
    decoded_host_commands: Callable
    sine_reference: Callable
    retry: Callable
    make_backend: Callable
    open_firmware: Callable
    sim_run: Callable
    assert_frames_safe: Callable
    note_run: Callable


@pytest.fixture
def kit() -> HardwareKit:
    """The helpers of this file."""
    return HardwareKit(Q0, JOINT_LIMIT_NM, Sniffer, PDGravity, Misbehaving, run_over_can,
                       decoded_host_commands, sine_reference, retry_if_starved, make_backend,
                       open_firmware, sim_run, assert_frames_safe, note_run)


@pytest.fixture(params=["emulator", "open"], ids=["emulator", "open-firmware"])
def motor_model(request):
    """Run the test against our emulator, then against the model written from the open
    drivers (tests/hardware/open_firmware.py): ``kit.run_over_can`` uses it."""
    MOTOR_MODEL[0] = request.param
    yield request.param
    MOTOR_MODEL[0] = "emulator"


@pytest.fixture
def motors_file(tmp_path):
    """Factory: motors_file(motors=..., safety=..., …) → (path, channel) (:func:`write_motors`)."""
    return lambda **kw: write_motors(tmp_path, **kw)


def decoded_host_commands(run: CanRun) -> list[tuple[object, str, object]]:
    """(frame, kind, MitCommand or None) of every host frame, in order."""
    by_id = {m.can_id: m for m in run.config.motors}
    out = []
    for f in run.host_frames():
        kind = mc.special_frame_kind(f.data)
        cmd = None if kind else mc.decode_command(bytes(f.data), by_id[f.arbitration_id].ranges)
        out.append((f, kind or "command", cmd))
    return out
