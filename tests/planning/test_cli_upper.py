"""`ama ik`, `ama singular`, `ama train-ik`: JSON shape and exit codes."""

import json

import numpy as np

from ama_pin.cli import main
from ama_pin.model.kinematics import wrist_position


def _run(capsys, argv):
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_ik_all_branches_json(capsys, arm):
    """`ama ik X Y Z --json` gives four solutions that reach the target."""
    code, out, _ = _run(capsys, ["ik", "0.45", "0.2", "-0.3", "--json"])
    assert code == 0
    data = json.loads(out)
    assert data["target_m"] == [0.45, 0.2, -0.3]
    assert sorted(s["branch"] for s in data["solutions"]) == ["LD", "LU", "RD", "RU"]
    for s in data["solutions"]:
        assert s["residual_m"] < 1e-12
        assert np.linalg.norm(wrist_position(arm, s["q_rad"]) - [0.45, 0.2, -0.3]) < 1e-12


def test_ik_one_branch_each_method(capsys):
    """--branch and --method select one solution; the raw RBF is close, the others exact."""
    for method, tol in (("analytic", 1e-12), ("refined", 1e-12), ("rbf", 5e-3)):
        code, out, _ = _run(capsys, ["ik", "0.5", "0.1", "0.2", "--branch", "LU", "--method", method, "--json"])
        assert code == 0
        sols = json.loads(out)["solutions"]
        assert len(sols) == 1 and sols[0]["branch"] == "LU" and sols[0]["residual_m"] < tol


def test_ik_unreachable_exits_2(capsys):
    """A target beyond the reach or inside the shoulder cylinder exits 2 with a message."""
    for xyz in (["2", "0", "0"], ["0", "0.05", "0.3"]):
        code, out, err = _run(capsys, ["ik", *xyz])
        assert code == 2 and "unreachable" in err and out == ""


def test_ik_bad_arguments_exit_2(capsys):
    """A non-number or an unknown branch is a usage error (exit 2)."""
    assert _run(capsys, ["ik", "x", "0", "0"])[0] == 2
    assert _run(capsys, ["ik", "0.4", "0.2", "0", "--branch", "XX"])[0] == 2


def test_singular_json_and_figures(capsys, tmp_path):
    """`ama singular --json --plot F` reports the nine regions and writes a PNG."""
    fig = tmp_path / "f5.png"
    code, out, _ = _run(capsys, ["singular", "--json", "--plot", str(fig)])
    data = json.loads(out)
    assert code == 0 and data["labels_agree_with_table3"] and data["n_branches_after_shifts"] == 4
    assert len(data["regions"]) == 9 and fig.read_bytes()[:4] == b"\x89PNG"


def test_train_ik_quick_writes_weights(capsys, tmp_path):
    """`ama train-ik --quick --input rhoz --out F --json` trains four modules and writes F."""
    out_file = tmp_path / "w.npz"
    code, out, _ = _run(capsys, ["train-ik", "--quick", "--input", "rhoz", "--out", str(out_file), "--json"])
    data = json.loads(out)
    assert code == 0 and out_file.exists()
    assert set(data["table4"]["rhoz"]) == {"LD", "LU", "RD", "RU"}
    assert all(r["paper_iterations"] > 0 for r in data["table4"]["rhoz"].values())
