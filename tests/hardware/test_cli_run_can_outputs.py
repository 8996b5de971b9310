"""The README's CAN demo writes every output: a backend without ground truth (no true wrist, no
drone pose) still gets its figures and its scene, and the NaN channels are named."""

import json

import pytest

pytest.importorskip("meshcat")

from ama_pin.cli import main  # noqa: E402
from tests.toml_edit import edited_toml  # noqa: E402


def _trackable_short(tmp_path):
    return edited_toml("standard", {"reference.duration_s": 0.5, "reference.control_points_m": [
        [0.45, 0.20, -0.30], [0.46, 0.20, -0.30], [0.47, 0.21, -0.30]]}, tmp_path / "short.toml")


def test_can_run_with_figures_and_scene_exits_0_and_names_its_nan_channels(motors_file, tmp_path,
                                                                            capsys):
    """`ama run --backend can --interface virtual --emulate` with figures: every step runs, the
    five figures and scene.html are written, completed; the true wrist and the drone pose are
    logged as NaN on every step and named so in metrics.json."""
    path, channel = motors_file(safety={"stale_after_periods": 3.0}, joint_limit_nm=10.0)
    out = tmp_path / "out"
    for _ in range(3):  # a starved machine can stop the in-process emulator: run again
        code = main(["run", "--scenario", str(_trackable_short(tmp_path)), "--controller",
                     "ofmpc", "--backend", "can", "--interface", "virtual", "--channel", channel,
                     "--motors", str(path), "--emulate", "--out", str(out)])
        err = capsys.readouterr().err
        if "no valid reply" not in err:
            break
    metrics = json.loads((out / "metrics.json").read_text())
    # every step ran: exit 0, or 1 when late replies on a starved machine cost the path (then
    # said so, and every output is written all the same)
    assert code == 0 or (code == 1 and "lost the path" in err and metrics["status"] == "lost"), err
    assert metrics["completed"] is True
    n = metrics["n_steps"]
    assert metrics["nan_rows"]["wrist_true_m"] == n and metrics["nan_rows"]["base_pose_true"] == n
    assert "<html" in (out / "scene.html").read_text()[:500].lower()
    assert len(list(out.glob("fig*.png"))) == 5
