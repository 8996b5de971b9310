"""The model commands `ama info`, `ama fk`, `ama dynamics`, in-process: JSON contents checked against
independent formulas; bad arguments exit 2 with a message naming the argument."""

from __future__ import annotations

import json
import math

import numpy as np
import pinocchio as pin
import pytest

from ama_pin.cli import main
from ama_pin.model.robot import load_arm
from tests.toml_edit import edited_toml


def _json(capsys, argv) -> dict:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def _fails(capsys, argv, *names) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err
    for name in names:
        assert name in err, err
    return err


def test_fk_json_matches_the_papers_closed_form(capsys):
    """`ama fk 0.1 -0.4 0.3 --json`: wrist = NOTES.md formula, det J = a2·β·γ, branch from signs."""
    out = _json(capsys, ["fk", "0.1", "-0.4", "0.3", "--json"])
    assert set(out) == {"q_rad", "wrist_m", "beta", "gamma", "det_j", "branch"}
    a2, a3, d3, d4 = 0.4318, 0.0203, 0.15, 0.4318
    t1, t2, t3 = 0.1, -0.4, 0.3
    r = a2 * math.cos(t2) + a3 * math.cos(t2 + t3) - d4 * math.sin(t2 + t3)
    expected = [math.cos(t1) * r - d3 * math.sin(t1), math.sin(t1) * r + d3 * math.cos(t1),
                -a3 * math.sin(t2 + t3) - a2 * math.sin(t2) - d4 * math.cos(t2 + t3)]
    assert np.allclose(out["wrist_m"], expected, atol=1e-12)
    beta = d4 * math.cos(t3) + a3 * math.sin(t3)
    assert math.isclose(out["beta"], beta, rel_tol=1e-12) and math.isclose(out["gamma"], r, rel_tol=1e-12)
    assert math.isclose(out["det_j"], a2 * beta * r, rel_tol=1e-9)
    assert out["branch"] == "RD" and out["q_rad"] == [0.1, -0.4, 0.3]


def test_fk_negative_angles_and_text_output(capsys):
    """Negative positional angles parse; the text output names the branch."""
    assert main(["fk", "-1", "-2", "-3"]) == 0
    assert "branch" in capsys.readouterr().out


@pytest.mark.parametrize("argv, name", [
    (["fk", "0.1", "abc", "0.3"], "Q2"),
    (["fk", "0.1", "0.2", "nan"], "Q3"),
    (["fk", "9.0", "0.2", "0.3"], "Q1"),
    (["fk", "0.1", "0.2"], "Q3"),
    (["dynamics", "0", "0", "0", "--model", "exact"], "--model"),
    (["dynamics", "0", "0", "0", "--dq", "1", "2"], "--dq"),
    (["dynamics", "0", "0", "0", "--dq", "1", "x", "2"], "--dq"),
    (["dynamics", "0", "0", "0", "--dq", "1", "2", "30"], "--dq"),
])
def test_bad_arguments_exit_2_naming_the_argument(capsys, argv, name):
    """A bad number, an out-of-range angle or velocity, a bad choice → exit 2, argument named."""
    _fails(capsys, argv, name)


@pytest.mark.parametrize("command", [["info"], ["fk", "0", "0", "0"], ["dynamics", "0", "0", "0"]])
def test_bad_description_file_exits_2(capsys, tmp_path, command):
    """--description pointing at a missing or invalid file → exit 2 naming the file / field."""
    _fails(capsys, [*command, "--description", str(tmp_path / "missing.toml")], "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text('[arm]\nname = "x"\n', encoding="utf-8")
    _fails(capsys, [*command, "--description", str(bad)], "arm.convention")


def test_dynamics_full_json_is_the_equation_of_motion(capsys):
    """M symmetric positive definite; nle = RNEA(q, q̇, 0); gravity = RNEA(q, 0, 0)."""
    q, dq = np.array([0.2, -0.5, 1.0]), np.array([0.5, -1.0, 2.0])
    out = _json(capsys, ["dynamics", *map(str, q), "--dq", *map(str, dq), "--json"])
    assert {"M", "nle_nm", "gravity_nm"} <= set(out)
    m = np.array(out["M"])
    assert np.allclose(m, m.T) and np.linalg.eigvalsh(m).min() > 0
    model = load_arm().model
    data = model.createData()
    assert np.allclose(out["nle_nm"], pin.rnea(model, data, q, dq, np.zeros(3)), atol=1e-12)
    assert np.allclose(out["gravity_nm"], pin.rnea(model, data, q, np.zeros(3), np.zeros(3)), atol=1e-12)
    ddq = np.array([1.0, 2.0, 3.0])
    assert np.allclose(m @ ddq + out["nle_nm"], pin.rnea(model, data, q, dq, ddq), atol=1e-12)


def test_dynamics_nominal_json_is_eq_8(capsys):
    """--model nominal: diagonal M0, nle = G0 = −m g a sin q (no Coriolis), regardless of q̇."""
    out = _json(capsys, ["dynamics", "0.2", "-0.5", "1.0", "--dq", "1", "1", "1", "--model", "nominal",
                         "--json"])
    m = np.array(out["M"])
    assert np.array_equal(m, np.diag(np.diag(m)))
    assert np.allclose(out["nle_nm"], out["gravity_nm"])
    info = _json(capsys, ["info", "--json"])["nominal_model"]
    g0 = -np.array(info["mass_kg"]) * 9.81 * np.array(info["lever_m"]) * np.sin([0.2, -0.5, 1.0])
    assert np.allclose(out["gravity_nm"], g0, atol=1e-12)


def test_info_json_lists_table_masses_limits_and_worst_case_gravity(capsys):
    """`ama info --json`: 6 MDH rows, 1.2 kg moving mass, ±10 N·m, three sizing cases under 10 N·m."""
    out = _json(capsys, ["info", "--json"])
    assert len(out["table"]) == 6 and out["convention"] == "mdh"
    assert out["table"][3]["a_prev_m"] == 0.0203 and out["table"][3]["d_m"] == 0.4318
    assert math.isclose(out["moving_mass_kg"], 1.2, rel_tol=1e-12)
    assert out["limits"]["torque_nm"][:3] == [10.0, 10.0, 10.0]
    cases = out["worst_case_gravity"]
    assert [(c["payload_kg"], c["mass_scale"]) for c in cases] == [(0.0, 1.0), (0.3, 1.0), (0.3, 1.15)]
    assert all(max(c["torque_nm"]) < 10.0 for c in cases)
    assert cases[0]["torque_nm"][1] < cases[1]["torque_nm"][1] < cases[2]["torque_nm"][1]


def test_info_text_output(capsys):
    """The text summary shows the table and the worst-case torques."""
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert "alpha_prev_deg" in out and "worst-case gravity" in out


def test_description_of_another_robot_exits_2(capsys, tmp_path):
    """A valid description that is not the AMA's positioning arm → exit 2 naming the field:
    the 6-DOF UR5 (arm.actuated_joints), a θ offset that breaks the closed forms (kinematics.table)."""
    from pathlib import Path

    from ama_pin.core.resources import DEFAULT_DESCRIPTION

    ur5 = Path(__file__).parents[1] / "model" / "data" / "ur5_mdh.toml"
    _fails(capsys, ["fk", "0", "0", "0", "--description", str(ur5)], "arm.actuated_joints")
    offset = edited_toml(DEFAULT_DESCRIPTION, {"kinematics.table.2.3": 10.0},
                         tmp_path / "offset.toml")
    _fails(capsys, ["info", "--description", str(offset)], "kinematics.table")


def test_dynamics_of_an_identified_description_file(capsys, tmp_path):
    """`ama dynamics --model FILE.toml`: M and G of that file's arm (Pinocchio's CRBA and
    gravity of the file, a heavier forearm than the package's arm); a bad choice exits 2
    naming --model."""
    from ama_pin.core.resources import DEFAULT_DESCRIPTION

    path = edited_toml(DEFAULT_DESCRIPTION, {"bodies.forearm_tube.mass_kg": 0.40},
                       tmp_path / "heavier.toml")
    q = np.array([0.3, -0.8, 1.1])
    out = _json(capsys, ["dynamics", *map(str, q), "--model", str(path), "--json"])
    model = load_arm(path).model
    data = model.createData()
    np.testing.assert_allclose(out["gravity_nm"], pin.computeGeneralizedGravity(model, data, q),
                               atol=1e-9)
    m = pin.crba(model, data, q)
    np.testing.assert_allclose(out["M"], np.triu(m) + np.triu(m, 1).T, atol=1e-9)
    default = load_arm().model
    assert not np.allclose(out["gravity_nm"], pin.computeGeneralizedGravity(
        default, default.createData(), q), atol=1e-3)
    _fails(capsys, ["dynamics", "0", "0", "0", "--model", "heavy"], "--model")
