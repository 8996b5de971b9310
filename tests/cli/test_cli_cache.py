"""Learned parts per arm and scenario from the command line: `ama cache`, `--no-train`, first
use, `train-ik` / `train-comp` into the cache and never into the package."""

import hashlib
import json

import pytest

from ama_pin.cli import main
from ama_pin.core.resources import DEFAULT_DESCRIPTION, PACKAGE_DATA
from ama_pin.experiment import compensators as training
from tests.toml_edit import edited_toml

SHORT = {"reference.control_points_m": [[0.45, 0.20, -0.30], [0.46, 0.20, -0.30],
                                        [0.47, 0.21, -0.30], [0.47, 0.22, -0.30]],
         "reference.duration_s": 0.3}
"""The standard scenario's edits for a short run (0.3 s, 2 cm of path)."""


def _digests():
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in PACKAGE_DATA.glob("*.npz")}


@pytest.fixture(scope="module")
def shipped_before():
    return _digests()


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("AMA_CACHE_DIR", str(tmp_path / "cache"))
    return tmp_path / "cache"


def _files(tmp_path, a2_m=0.42, motor1_mass_kg=None):
    """An arm (a2 [m], motor 1's mass [kg] if given) and the short standard scenario, as files."""
    edits = {"kinematics.table.2.1": a2_m}
    if motor1_mass_kg is not None:
        edits["bodies.motor1.mass_kg"] = motor1_mass_kg
    arm = edited_toml(DEFAULT_DESCRIPTION, edits, tmp_path / "arm.toml")
    return arm, edited_toml("standard", SHORT, tmp_path / "short.toml")


def _json(capsys):
    return json.loads(capsys.readouterr().out)


def test_no_train_names_the_command_that_trains_the_ik(tmp_path, cache, capsys):
    """Another geometry, empty cache, --no-train: exit 2 naming `ama train-ik --description`."""
    arm, scenario = _files(tmp_path)
    assert main(["ik", "0.5", "0.2", "-0.3", "--description", str(arm), "--no-train"]) == 2
    assert f"ama train-ik --description {arm}" in capsys.readouterr().err
    assert main(["run", "--description", str(arm), "--scenario", str(scenario), "--controller",
                 "mpc", "--no-train", "--out", str(tmp_path / "o")]) == 2
    assert f"ama train-ik --description {arm}" in capsys.readouterr().err
    assert not (tmp_path / "o").exists() and not cache.exists()


def test_train_ik_goes_to_the_cache_and_serves_the_arm(tmp_path, cache, capsys, shipped_before):
    """`train-ik --description` writes ik/<kinematics>.npz in the cache (never the package);
    `ama ik` then solves on that arm without training; `cache list/clear` see and drop it."""
    arm, _ = _files(tmp_path)
    assert main(["train-ik", "--quick", "--input", "rhoz", "--description", str(arm),
                 "--json"]) == 0
    saved = _json(capsys)["weights"]
    assert saved.startswith(str(cache / "ik"))
    assert _digests() == shipped_before
    assert main(["ik", "0.5", "0.2", "-0.3", "--description", str(arm), "--no-train",
                 "--json"]) == 0
    assert all(s["residual_m"] < 1e-9 for s in _json(capsys)["solutions"])
    assert main(["cache", "list", "--json"]) == 0
    listed = _json(capsys)
    assert [a["path"] for a in listed["artifacts"]] == [saved]
    assert main(["cache", "path"]) == 0
    assert capsys.readouterr().out.strip() == str(cache)
    assert main(["cache", "clear", "--kind", "ik", "--json"]) == 0
    assert _json(capsys)["removed"] == [str(cache / "ik")]
    assert main(["ik", "0.5", "0.2", "-0.3", "--description", str(arm), "--no-train"]) == 2


def test_train_ik_for_the_default_kinematics_refuses_the_package(capsys, shipped_before):
    """The default arm's kinematics are the shipped file's: without --out, exit 2 naming it."""
    assert main(["train-ik", "--quick"]) == 2
    assert "--out" in capsys.readouterr().err
    assert _digests() == shipped_before


def test_first_use_trains_the_compensator_then_the_cache_serves_it(tmp_path, cache, capsys,
                                                                   monkeypatch, shipped_before):
    """A mass-only change keeps the shipped IK; mpc+rbf --no-train names `ama train-comp`; the
    first run trains it (a note on stderr) into compensator/<arm>-<scenario>-<settings>.npz; the
    second run trains nothing; the shipped files stay byte-identical."""
    monkeypatch.setattr(training, "FIRST_USE_RECIPE", {"seeds": (100,), "rounds": 1,
                                                       "window": None})
    arm, scenario = _files(tmp_path, a2_m=0.4318, motor1_mass_kg=0.33)
    args = ["run", "--description", str(arm), "--scenario", str(scenario), "--controller",
            "mpc+rbf", "--no-figures", "--json", "--out", str(tmp_path / "o")]
    assert main(args + ["--no-train"]) == 2
    err = capsys.readouterr().err
    assert f"ama train-comp --scenario {scenario} --description {arm}" in err
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "no compensator for scenario 'standard'" in err and "training 1 episodes" in err
    stored = list((cache / "compensator").glob("*.npz"))
    assert len(stored) == 1 and len(stored[0].stem.split("-")) == 3
    assert not (cache / "ik").exists()  # same kinematics: the shipped IK networks
    assert main(args + ["--no-train"]) == 0
    out = capsys.readouterr()
    assert "training" not in out.err
    assert json.loads(out.out)["constraint_violations"] == 0
    assert _digests() == shipped_before


def test_train_comp_takes_any_scenario_file_and_refuses_measured_seeds(tmp_path, cache, capsys):
    """`train-comp --scenario FILE` trains into the cache; seeds 0, 1, 2 stay refused."""
    arm, scenario = _files(tmp_path, a2_m=0.4318, motor1_mass_kg=0.33)
    assert main(["train-comp", "--scenario", str(scenario), "--description", str(arm),
                 "--seeds", "1-2"]) == 2
    assert "measured" in capsys.readouterr().err
    assert main(["train-comp", "--scenario", str(scenario), "--description", str(arm),
                 "--seeds", "100", "--rounds", "1", "--json"]) == 0
    assert _json(capsys)["path"].startswith(str(cache / "compensator"))


def test_train_comp_for_a_shipped_key_needs_out(capsys):
    """The built-in scenario on the default arm is served by the shipped weights: exit 2."""
    assert main(["train-comp", "--seeds", "100", "--rounds", "1"]) == 2
    assert "--out" in capsys.readouterr().err
