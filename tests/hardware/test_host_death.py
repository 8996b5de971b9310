"""The host dies, freezes or loses its bus: ``python -m ama_pin run`` in its own process, the
motors in another (tests/hardware/open_firmware.py, written from the open drivers), over a real
socket bus (python-can's ``udp_multicast``, each test on its own group and port).

What must hold (counted in the motors' own events, never in wall-clock budgets):

- a SIGKILLed host leaves no motor under torque: each motor's watchdog (TIMEOUT ≤ 100 ms) was
  armed and disabled it, whatever ``check_registers`` says;
- a 300 ms host stall ends the run: exit 1, the reason logged, every motor disabled by the host;
- on the default scenario the arm never leaves its reference by more than 0.05 rad, start-up
  included (or the run is refused before enable).

The times to stop are printed for the fault table of docs/hardware.md.
"""

from __future__ import annotations

import json
import os
import random
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from ama_pin.core.resources import DEFAULT_MOTORS
from tests.toml_edit import edited_toml

MODEL_SCRIPT = Path(__file__).with_name("open_firmware.py")
REPO = Path(__file__).resolve().parents[2]
START_CEILING_S = 180.0  # the host's imports and start-up on a loaded machine: a ceiling

pytest.importorskip("msgpack")  # python-can's udp_multicast needs it


class Line:
    """Collects a process's stdout lines in a thread; ``wait_for(text)`` is a condition wait."""

    def __init__(self, proc):
        self.proc, self.lines, self._cv = proc, [], threading.Condition()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            with self._cv:
                self.lines.append(line.strip())
                self._cv.notify_all()
        with self._cv:
            self.lines.append(None)
            self._cv.notify_all()

    def wait_for(self, text: str, ceiling_s: float = START_CEILING_S) -> bool:
        with self._cv:
            return self._cv.wait_for(lambda: text in self.lines or None in self.lines, ceiling_s) \
                and text in self.lines


def _bus(tmp_path, safety: dict | None = None, safety_added: dict | None = None):
    """A motors file on a fresh udp_multicast group (``safety``: keys of its [safety] table set,
    ``safety_added``: keys the shipped table lacks), and the environment giving its port."""
    group = f"239.{random.randint(1, 254)}.{random.randint(1, 254)}.{random.randint(1, 254)}"
    # two processes on a shared machine: a 4 ms reply window (real motors: 0.2–1 ms)
    path = edited_toml(DEFAULT_MOTORS, {"bus.interface": "udp_multicast", "bus.channel": group,
                                        "safety.reply_timeout_s": 0.004,
                                        **{f"safety.{k}": v for k, v in (safety or {}).items()}},
                       tmp_path / "motors.toml",
                       added={f"safety.{k}": v for k, v in (safety_added or {}).items()})
    env = {**os.environ, "PYTHONPATH": str(REPO),
           "CAN_CONFIG": json.dumps({"port": random.randint(40000, 60000)})}
    return path, group, env


def _scenario(tmp_path, name="standard", duration_s=None):
    edits = {} if duration_s is None else {"reference.duration_s": duration_s}
    path = edited_toml(name, edits, tmp_path / f"{name}.toml")
    from ama_pin.experiment.setup import make_reference
    from ama_pin.experiment.scenario import load_scenario

    return path, make_reference(load_scenario(str(path))).q_rad[0]


def _start(tmp_path, motors, group, env, scenario, q0, controller="pid"):
    events = tmp_path / "events.json"
    model = subprocess.Popen([sys.executable, str(MODEL_SCRIPT), "--motors", str(motors),
                              "--channel", group, "--q0", ",".join(f"{v:.9f}" for v in q0),
                              "--events", str(events)], stdout=subprocess.PIPE, text=True,
                             env=env, cwd=tmp_path)
    model_lines = Line(model)
    assert model_lines.wait_for("ready"), "the motor model did not start"
    host = subprocess.Popen([sys.executable, "-m", "ama_pin", "run", "--scenario", str(scenario),
                             "--controller", controller, "--backend", "can", "--interface",
                             "udp_multicast", "--channel", group, "--motors", str(motors),
                             "--no-figures", "--out", str(tmp_path / "out"), "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                            cwd=tmp_path)
    return model, model_lines, host, events


def _finish(model, events_path) -> dict:
    model.send_signal(signal.SIGTERM)
    model.wait(60)
    return {int(k): v for k, v in json.loads(events_path.read_text()).items()}


def _kill(proc):
    if proc.poll() is None:
        proc.kill()
    proc.wait(60)


@pytest.fixture(autouse=True)
def _no_lock_files_left(monkeypatch, tmp_path):
    """The runs lock their udp_multicast group under the test's own lock directory."""
    monkeypatch.setenv("AMA_LOCK_DIR", str(tmp_path))


@pytest.mark.parametrize("check_registers", [True, False],
                         ids=["check_registers", "no_check_registers"])
def test_sigkilled_host_leaves_no_motor_under_torque(tmp_path, check_registers):
    """SIGKILL the host 10 cycles after enable: every motor was still enabled (nobody disabled
    it), its watchdog was armed at ≤ 100 ms and disabled it after the host's last frame."""
    motors, group, env = _bus(tmp_path, safety_added=None if check_registers
                              else {"check_registers": False})
    scenario, q0 = _scenario(tmp_path, duration_s=2.0)
    model, lines, host, events_path = _start(tmp_path, motors, group, env, scenario, q0)
    try:
        assert lines.wait_for("enabled"), host.communicate(timeout=60)[1][-2000:]
        time.sleep(0.1)  # about 10 control cycles under torque
        killed_wall_s = time.time()
        host.send_signal(signal.SIGKILL)
        host.wait(60)
        time.sleep(0.5)  # the motors' own time to react (5 × the 100 ms bound)
        events = _finish(model, events_path)
    finally:
        _kill(host)
        _kill(model)
    for joint, ev in events.items():
        assert ev["host_disable_wall_s"] is None, f"joint {joint} was disabled by the host"
        assert 0 < ev["timeout_s"] <= 0.1, f"joint {joint}: watchdog {ev['timeout_s']} s"
        assert ev["watchdog_trips"], f"joint {joint} stayed enabled after the host died"
        trip_wall_s, silence_s = ev["watchdog_trips"][0]
        assert not ev["enabled"] and not ev["torque_on"]
        print(f"\n[SIGKILL, open firmware] joint {joint}: disabled by its watchdog "
              f"{(trip_wall_s - killed_wall_s) * 1e3:.0f} ms after the kill "
              f"({silence_s * 1e3:.0f} ms after the last frame; TIMEOUT {ev['timeout_s'] * 1e3:g} ms)")


def _stall_attempt(tmp_path):
    """One host SIGSTOPped for 300 ms: (exit status, stderr, the open model's events, SIGCONT's
    wall time [s])."""
    tmp_path.mkdir(parents=True, exist_ok=True)
    motors, group, env = _bus(tmp_path, safety_added={"motor_timeout_s": 0.5})
    scenario, q0 = _scenario(tmp_path, duration_s=2.0)
    model, lines, host, events_path = _start(tmp_path, motors, group, env, scenario, q0)
    try:
        assert lines.wait_for("enabled"), host.communicate(timeout=60)[1][-2000:]
        time.sleep(0.1)
        host.send_signal(signal.SIGSTOP)
        time.sleep(0.3)
        resumed_wall_s = time.time()
        host.send_signal(signal.SIGCONT)
        _, err = host.communicate(timeout=START_CEILING_S)
        events = _finish(model, events_path)
    finally:
        _kill(host)
        _kill(model)
    return host.returncode, err, events, resumed_wall_s


def test_host_stall_of_300_ms_ends_the_run(tmp_path):
    """SIGSTOP the host for 300 ms (motor watchdog 0.5 s, so only the host can notice): the run
    ends with exit 1, the reason names the stall, and every motor was disabled by the host.

    On a starved machine the host may stop on late replies before the SIGSTOP lands; that
    attempt must still end safely (exit 1, disabled by the host), and the stall is tried again
    (at most three attempts)."""
    for attempt in range(3):
        code, err, events, resumed_wall_s = _stall_attempt(tmp_path / f"attempt{attempt}")
        assert code == 1, err[-2000:]
        for joint, ev in events.items():
            assert ev["host_disable_wall_s"] is not None, f"joint {joint} never disabled by the host"
            assert not ev["watchdog_trips"]
        if re.search(r"stall|froze|frozen", err):
            break
        assert re.search(r"silent or replies late", err), err[-2000:]  # the only other honest stop
    assert re.search(r"stall|froze|frozen", err), err[-2000:]
    for joint, ev in events.items():
        print(f"\n[SIGSTOP 300 ms, open firmware] joint {joint}: disabled by the host "
              f"{(ev['host_disable_wall_s'] - resumed_wall_s) * 1e3:.0f} ms after SIGCONT")


@pytest.mark.slow
def test_default_scenario_never_leaves_its_reference(tmp_path):
    """The README's command on real (here: open-firmware) motors, no --emulate: the arm stays
    within 0.05 rad of its reference on every joint from enable on, or the run is refused before
    enable with a message naming what is missing. (Five periods before a motor counts as stale:
    two Python processes on a shared machine answer late more often than firmware does.)"""
    for attempt in range(3):
        out_dir = tmp_path / f"attempt{attempt}"
        out_dir.mkdir()
        motors, group, env = _bus(out_dir, {"stale_after_periods": 5.0})
        scenario, q0 = _scenario(out_dir)
        model, lines, host, events_path = _start(out_dir, motors, group, env, scenario, q0,
                                                 controller="mpc+rbf")   # `ama run`'s default
        try:
            out, err = host.communicate(timeout=START_CEILING_S + 60)
            events = _finish(model, events_path)
        finally:
            _kill(host)
            _kill(model)
        if not lines.wait_for("enabled", 0.0):
            assert host.returncode != 0 and re.search(r"refus", err), err[-2000:]
            return
        # a host starved by a loaded machine (late replies, a stalled loop) stops safely, and
        # says so: that attempt says nothing about the arm, so it is tried again
        if host.returncode == 0 or not re.search(r"silent or replies late|stalled", err):
            break
    tmp_path = out_dir
    assert host.returncode == 0, err[-2000:]
    import numpy as np

    data = np.load(tmp_path / "out" / "timeseries.npz")
    err_rad = np.abs(data["q_meas_rad"] - data["q_ref_rad"])
    start = json.loads((tmp_path / "out" / "metrics.json").read_text())["backend_stats"]["start"]
    print(f"\n[default scenario, open firmware] max joint error {np.nanmax(err_rad) * 1e3:.1f} mrad"
          f" in the run, {start['max_error_rad'] * 1e3:.1f} mrad in the start "
          f"(approach {start['approach_s']:.2f} s)")
    assert start["max_error_rad"] <= 0.05
    assert np.nanmax(err_rad) <= 0.05, f"max joint error {np.nanmax(err_rad):.3f} rad"
    assert all(ev["host_disable_wall_s"] is not None for ev in events.values())
