"""``ama run --backend can --interface virtual --emulate`` end to end: the CLI over the CAN backend."""

import json
import re

import pytest

from ama_pin.cli import main
from tests.toml_edit import edited_toml
from ama_pin.experiment.setup import make_reference
from ama_pin.experiment.scenario import load_scenario


def _short_scenario(tmp_path, duration_s=0.5, trackable=False):
    edits = {"scenario.name": "standard-short", "reference.duration_s": duration_s}
    if trackable:  # a path the controllers can track in 0.5 s (the standard one takes 5 s)
        edits["reference.control_points_m"] = TRACKABLE_POINTS_M
    return edited_toml("standard", edits, tmp_path / "short.toml")


TRACKABLE_POINTS_M = [[0.45, 0.20, -0.30], [0.46, 0.20, -0.30], [0.47, 0.21, -0.30]]


CODEC_FLOOR_M = 1.5e-3
"""What the MIT codec's steps cost the offset-free MPC over its simulated run [m]: its velocity
arrives in 12-bit steps of 15 mrad/s (±30 rad/s), which its observer, tuned to tens of Hz, turns
into torque noise (measured on a quiet machine: 0.9 mm above a 1.7 mm simulated run)."""


def test_run_over_emulated_can_completes(motors_file, tmp_path, capsys):
    """A 0.5 s offset-free MPC run over CAN frames on a path it can track in that time completes
    (exit 0) with the CAN backend's metrics and tracks as the same run on the simulated plant
    does (within 30 % plus the codec's floor). A CAN run that is off is repeated, at most three
    times: the bus runs in wall-clock time, and a shared machine's late samples can cost a run
    millimetres without tripping the starvation counters (skipped deadlines, period error); a fault
    in the code is off on every attempt."""
    path, channel = motors_file(safety={"stale_after_periods": 3.0}, joint_limit_nm=10.0)
    scenario = _short_scenario(tmp_path, trackable=True)
    # the same run on the simulated plant (no bus) first
    assert main(["run", "--scenario", str(scenario), "--controller", "ofmpc", "--no-figures",
                 "--out", str(tmp_path / "sim"), "--json"]) == 0
    sim = json.loads(capsys.readouterr().out)
    for attempt in range(3):
        code = main(["run", "--scenario", str(scenario), "--controller", "ofmpc", "--backend",
                     "can", "--interface", "virtual", "--channel", channel, "--motors", str(path),
                     "--emulate", "--no-figures", "--out", str(tmp_path / f"out{attempt}"),
                     "--json"])
        captured = capsys.readouterr()
        report = json.loads((tmp_path / f"out{attempt}" / "metrics.json").read_text())
        close = (code == 0 and abs(report["rms_cartesian_m"] - sim["rms_cartesian_m"])
                 <= 0.3 * sim["rms_cartesian_m"] + CODEC_FLOOR_M)
        if close:
            break
    assert code == 0, captured.err
    report = json.loads(captured.out)
    assert (report["backend"], report["status"], report["n_steps"]) == ("can", "completed", 51)
    # the CAN run tracks as well as the simulated one, within 30 % (the bus's latency; a loaded
    # machine's late samples add up to ~25 %) plus the codec's floor
    assert report["constraint_violations"] == 0
    assert (abs(report["rms_cartesian_m"] - sim["rms_cartesian_m"])
            <= 0.3 * sim["rms_cartesian_m"] + CODEC_FLOOR_M)


def test_run_over_emulated_can_fault_exit_1(motors_file, tmp_path, capsys):
    """A joint limit just past the start pose: the run stops safely, exit status 1, reason shown."""
    scenario_path = _short_scenario(tmp_path, duration_s=1.0)
    q0 = make_reference(load_scenario(str(scenario_path))).q_rad[0]
    lo, hi = q0[0] - 0.005, q0[0] + 0.005
    path, channel = motors_file(motors={1: {"position_limits_rad": [round(lo, 4), round(hi, 4)]}},
                                joint_limit_nm=10.0)
    code = main(["run", "--scenario", str(scenario_path), "--controller", "mpc", "--backend",
                 "can", "--interface", "virtual", "--channel", channel, "--motors", str(path),
                 "--emulate", "--no-figures", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 1, err
    assert "safety stop" in err and "LIMP" in err  # the reason itself: tests/hardware/test_faults.py


def _read_mcap(path):
    """(topic → count, the final status message), read with mcap's own reader."""
    from mcap.reader import make_reader

    counts, status = {}, None
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == "/ama/run/status":
                status = json.loads(message.data)
    return counts, status


def test_stopped_run_leaves_its_log_and_metrics(motors_file, tmp_path, capsys):
    """A safety stop mid-run: exit 1, and metrics.json (completed false), the time series and
    run.mcap up to the stop are on disk; mcap's reader and `ama log show` read them."""
    scenario_path = _short_scenario(tmp_path, duration_s=1.0)
    q0 = make_reference(load_scenario(str(scenario_path))).q_rad[0]
    path, channel = motors_file(motors={1: {"position_limits_rad": [round(q0[0] - 0.005, 4),
                                                                 round(q0[0] + 0.005, 4)]}},
                                joint_limit_nm=10.0)
    out = tmp_path / "out"
    code = main(["run", "--scenario", str(scenario_path), "--controller", "mpc", "--backend",
                 "can", "--interface", "virtual", "--channel", channel, "--motors", str(path),
                 "--emulate", "--no-figures", "--out", str(out)])
    assert code == 1, capsys.readouterr().err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["completed"] is False and metrics["status"] == "stopped"
    assert "beyond its limits" in metrics["reason"]
    # which motors confirmed the disable, in the metrics and in the reason
    assert metrics["backend_stats"]["stop"]["confirmed_disabled"] == [1, 2, 3]
    assert metrics["backend_stats"]["stop"]["unconfirmed"] == {}
    assert "joint(s) 1, 2, 3 confirmed disabled" in metrics["reason"]
    assert metrics["backend_stats"]["motor_watchdog"]["2"]["armed"] is True
    counts, status = _read_mcap(out / "run.mcap")
    assert status["status"] == "stopped" and "beyond its limits" in status["reason"]
    assert counts["/ama/joint_states"] == metrics["n_steps"] > 0
    assert counts["/ama/can/frames"] > 6 * metrics["n_steps"]
    capsys.readouterr()
    assert main(["log", "show", str(out / "run.mcap"), "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["status"] == "stopped" and shown["n_steps"] == metrics["n_steps"]
    assert shown["can_frames"]["tx"] == counts["/ama/can/frames"] - shown["can_frames"]["rx"]


def test_holding_torque_above_the_motors_limit_refused_at_load(motors_file, tmp_path, capsys):
    """A 5 N·m limit on joint 2 where the start pose needs more: exit 2 before any bus opens,
    naming the joint, the torque and both limits."""
    scenario = _short_scenario(tmp_path)
    path, channel = motors_file(motors={2: {"torque_limit_nm": 5.0}}, joint_limit_nm=7.0)
    code = main(["run", "--scenario", str(scenario), "--controller", "mpc", "--backend", "can",
                 "--interface", "virtual", "--channel", channel, "--motors", str(path),
                 "--emulate", "--no-figures", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert re.search(r"joint 2 needs 5\.\d+ N·m .* limit 5 N·m \(arm/controller 10 N·m, "
                     r"motors file 5 N·m\)", err), err
    assert "enabling" not in err


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_signal_mid_run_leaves_its_log(motors_file, tmp_path, sig):
    """SIGTERM or Ctrl-C (SIGINT) to `ama run --backend can --emulate` while it streams: exit 130
    (interrupted), metrics.json (completed false) and run.mcap up to the stop, read by mcap's
    reader."""
    import os
    import signal
    import subprocess
    import sys
    from pathlib import Path

    path, channel = motors_file(safety={"stale_after_periods": 3.0}, joint_limit_nm=10.0)
    scenario = _short_scenario(tmp_path, duration_s=3.0)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
    proc = subprocess.Popen(
        [sys.executable, "-m", "ama_pin", "run", "--scenario", str(scenario), "--controller",
         "mpc", "--backend", "can", "--interface", "virtual", "--channel", channel, "--motors",
         str(path), "--emulate", "--no-figures", "--out", str(out)],
        stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=env)
    lines = []
    for line in proc.stderr:  # wait until the loop runs
        lines.append(line)
        if line.startswith("running"):
            break
    proc.send_signal(getattr(signal, sig))
    err = "".join(lines) + proc.stderr.read()
    assert proc.wait(timeout=60) == 130, err
    assert "interrupted" in err and "LIMP" in err, err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["completed"] is False and "interrupted" in metrics["reason"]
    counts, status = _read_mcap(out / "run.mcap")
    assert status["status"] == "stopped" and counts["/ama/joint_states"] == metrics["n_steps"]
