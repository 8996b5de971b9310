"""`ama compare-plants` and `ama run --plant mujoco` end to end: the engines agree, metrics name them."""

import json

import pytest

from ama_pin.cli import main
from tests.cli.test_cli_run import _scenario_file

pytest.importorskip("mujoco")


def test_compare_plants_json_reports_agreement_under_1e_5_rad(capsys):
    """Both plants, 1 s of the same torques, static and swaying: ≤ 1e-5 rad and rad/s."""
    assert main(["compare-plants", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for case in ("static", "swaying"):
        assert out[case]["max_joint_diff_rad"] <= 1e-5
        assert out[case]["max_joint_velocity_diff_rad_s"] <= 1e-5
    assert out["max_joint_diff_rad"] == max(out["static"]["max_joint_diff_rad"],
                                            out["swaying"]["max_joint_diff_rad"])


def test_compare_plants_refuses_a_bad_duration(capsys):
    """--duration 0 exits 2 naming the flag."""
    assert main(["compare-plants", "--duration", "0"]) == 2
    assert "--duration" in capsys.readouterr().err


@pytest.mark.parametrize("how", ["flag", "scenario"])
def test_a_run_on_mujoco_names_the_engine_in_its_metrics(tmp_path, capsys, how):
    """`--plant mujoco` or `[plant] engine = "mujoco"`: the run tracks (MPC + RBF + DOB on the
    shipped weights, under 1 mm) and metrics.json says "plant": {"engine": "mujoco", …}."""
    added = {"plant.engine": "mujoco"} if how == "scenario" else {}
    args = ["run", "--scenario", str(_scenario_file(tmp_path, added=added)), "--controller",
            "mpc+rbf+dob", "--out", str(tmp_path / "out"), "--json", "--no-figures"]
    assert main(args + (["--plant", "mujoco"] if how == "flag" else [])) == 0
    capsys.readouterr()
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["plant"]["engine"] == "mujoco" and metrics["plant"]["integrator"] == "RK4"
    assert metrics["rms_cartesian_m"] < 1e-3


def test_a_run_names_the_pinocchio_engine_by_default(tmp_path, capsys):
    """Without --plant the plant is Pinocchio's, and metrics say so."""
    assert main(["run", "--scenario", str(_scenario_file(tmp_path)), "--controller", "pid",
                 "--out", str(tmp_path / "out"), "--json", "--no-figures"]) == 0
    capsys.readouterr()
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["plant"]["engine"] == "pinocchio"
