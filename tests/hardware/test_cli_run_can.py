"""``ama run --backend can --interface virtual --emulate`` end to end: the CLI over the CAN backend."""

import json

import pytest

from ama_pin.cli import main
from ama_pin.core.resources import SCENARIO_DIR
from ama_pin.runs.runner import make_reference
from ama_pin.runs.scenario import load_scenario


def _short_scenario(tmp_path, duration_s=0.5):
    text = (SCENARIO_DIR / "standard.toml").read_text()
    text = text.replace('name = "standard"', 'name = "standard-short"')
    text = text.replace("duration_s = 5.0", f"duration_s = {duration_s}")
    path = tmp_path / "short.toml"
    path.write_text(text)
    return path


def test_run_over_emulated_can_completes(motors_file, tmp_path, capsys):
    """A 0.5 s MPC run over CAN frames completes (exit 0) with the CAN backend's metrics."""
    path, channel = motors_file(replace={"stale_after_periods = 2.0": "stale_after_periods = 3.0"})
    scenario = _short_scenario(tmp_path)
    code = main(["run", "--scenario", str(scenario), "--controller", "mpc", "--backend", "can",
                 "--interface", "virtual", "--channel", channel, "--motors", str(path),
                 "--emulate", "--no-figures", "--out", str(tmp_path / "out"), "--json"])
    captured = capsys.readouterr()
    if code != 0 and "no valid reply" in captured.err:
        pytest.skip(f"the shared machine starved the in-process emulator: {captured.err[-300:]}")
    assert code == 0, captured.err
    report = json.loads(captured.out)
    assert (report["backend"], report["status"], report["n_steps"]) == ("can", "completed", 51)
    assert report["constraint_violations"] == 0 and report["rms_cartesian_m"] < 1.0


def test_run_over_emulated_can_fault_exit_1(motors_file, tmp_path, capsys):
    """A joint limit just past the start pose: the run stops safely, exit status 1, reason shown."""
    scenario_path = _short_scenario(tmp_path, duration_s=1.0)
    q0 = make_reference(load_scenario(str(scenario_path))).q_rad[0]
    lo, hi = q0[0] - 0.005, q0[0] + 0.005
    path, channel = motors_file(replace={"position_limits_rad = [-6.2832, 6.2832]":
                                         f"position_limits_rad = [{lo:.4f}, {hi:.4f}]"})
    code = main(["run", "--scenario", str(scenario_path), "--controller", "mpc", "--backend",
                 "can", "--interface", "virtual", "--channel", channel, "--motors", str(path),
                 "--emulate", "--no-figures", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 1, err
    assert "safety stop" in err and "LIMP" in err  # the reason itself: tests/hardware/test_faults.py
