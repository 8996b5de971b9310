"""`ama run` and `ama train-comp` end to end on a short scenario file; exit codes; SIGTERM."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from ama_pin.cli import main
from tests.toml_edit import edited_toml

SHORT_POINTS_M = [[0.45, 0.20, -0.30], [0.46, 0.20, -0.30], [0.47, 0.21, -0.30],
                  [0.47, 0.22, -0.30]]
"""A short path near the standard one's start, tracked in half a second [m]."""


def _scenario_file(tmp_path, duration=0.5, edits=None, added=None):
    """The standard scenario on the short path for ``duration`` [s], with ``edits`` of its keys
    and ``added`` keys it has not (dotted keys, :func:`tests.toml_edit.edited_toml`)."""
    return edited_toml("standard", {"reference.control_points_m": SHORT_POINTS_M,
                                    "reference.duration_s": float(duration), **(edits or {})},
                       tmp_path / "short.toml", added=added)


def test_run_writes_timeseries_metrics_and_prints_one_json(tmp_path, capsys):
    """A 0.5 s run exits 0, writes NPZ/CSV/metrics atomically and prints one JSON object."""
    out = tmp_path / "out"
    rc = main(["run", "--scenario", str(_scenario_file(tmp_path)), "--controller", "ofmpc",
               "--out", str(out), "--json", "--no-figures"])
    assert rc == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["constraint_violations"] == 0 and printed["controller"] == "ofmpc"
    assert printed["status"] == "completed"
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["rms_cartesian_m"] == pytest.approx(printed["rms_cartesian_m"])
    with np.load(out / "timeseries.npz") as data:
        assert data["t_s"].shape == (51,) and data["q_true_rad"].shape == (51, 3)
        assert data["base_pose_xyz_quat"].shape == (51, 7)
        rms = np.sqrt(np.mean(np.sum((data["wrist_true_m"] - data["wrist_ref_m"]) ** 2, axis=1)))
        assert rms == pytest.approx(metrics["rms_cartesian_m"])
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "t_s" and "tau_sent_nm[2]" in header
    assert not [p for p in out.iterdir() if p.name.endswith(".tmp")]


def test_run_with_figures_and_scene(tmp_path, capsys):
    """With figures on, the figures and the offline scene are written (or a note says why not)."""
    out = tmp_path / "out"
    rc = main(["run", "--scenario", str(_scenario_file(tmp_path, 0.2)), "--controller", "mpc",
               "--out", str(out), "--json"])
    assert rc == 0
    printed = json.loads(capsys.readouterr().out)
    outputs = printed["outputs"]
    if "figures" in outputs:
        assert all(os.path.getsize(p) > 1000 for p in outputs["figures"])
    if "scene_html" in outputs:
        assert "<html" in (out / "scene.html").read_text()[:2000].lower()
    assert ("figures" in outputs and "scene_html" in outputs) or printed["notes"]


def test_bad_scenario_value_exits_2_naming_the_field(tmp_path, capsys):
    """A negative payload in the scenario file exits 2 and names plant.payload_kg."""
    path = _scenario_file(tmp_path, edits={"plant.payload_kg": -1.0})
    assert main(["run", "--scenario", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "plant.payload_kg" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_bad_arguments_exit_2(tmp_path, capsys):
    """Unknown controller/scenario, measured training seeds, CAN options on sim: exit 2."""
    assert main(["run", "--controller", "lqr"]) == 2
    assert main(["run", "--scenario", "nope", "--out", str(tmp_path)]) == 2
    assert main(["train-comp", "--seeds", "0-3"]) == 2
    assert "measured" in capsys.readouterr().err
    assert main(["train-comp", "--seeds", "x"]) == 2
    assert main(["run", "--emulate", "--out", str(tmp_path / "o")]) == 2  # needs --backend can
    assert not (tmp_path / "o").exists()


def test_sigterm_during_a_run_stops_it_with_exit_130_and_partial_outputs(tmp_path):
    """SIGTERM during the loop: the backend is stopped, exit 130 with the reason, and the steps
    that ran are on disk, marked completed: false."""
    out = tmp_path / "out"
    path = _scenario_file(tmp_path, 60.0)  # 6001 steps (~1 s): still running at the signal
    proc = subprocess.Popen([sys.executable, "-m", "ama_pin", "run", "--scenario", str(path),
                             "--controller", "mpc", "--out", str(out), "--no-figures"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stderr.readline()
        assert line.startswith("running"), line
        time.sleep(0.3)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "interrupted" in err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["completed"] is False and "interrupted" in metrics["reason"]
    with np.load(out / "timeseries.npz") as data:
        assert 0 < data["t_s"].shape[0] == metrics["n_steps"] < 6001


def _catches_sigterm(pid: int) -> bool:
    """Whether process ``pid`` has a handler for SIGTERM (Linux: SigCgt in /proc/PID/status)."""
    try:
        status = open(f"/proc/{pid}/status").read()
    except OSError:
        return False
    caught = int(next(line.split()[1] for line in status.splitlines()
                      if line.startswith("SigCgt:")), 16)
    return bool(caught >> (signal.SIGTERM - 1) & 1)


@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs /proc (Linux)")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_while_the_modules_load_exits_130_without_a_traceback(tmp_path, sig):
    """The signal as soon as `python -m ama_pin run` catches SIGTERM: that is before Pinocchio is
    loaded (its library is not mapped yet), and the signal gives exit 130, one line on stderr, no
    traceback, and no output folder."""
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "ama_pin", "run", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60.0  # a generous ceiling; normally a few ms
        while not _catches_sigterm(proc.pid) and proc.poll() is None \
                and time.monotonic() < deadline:
            time.sleep(0.001)
        maps = open(f"/proc/{proc.pid}/maps").read()
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert "pinocchio" not in maps and "numpy" not in maps  # caught before the heavy imports
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err and len(err.splitlines()) == 1
    assert not out.exists()

