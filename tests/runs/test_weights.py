"""The compensator store: weights load only for the scenario version and the arm they were
trained for."""

from __future__ import annotations

import pytest

from ama_pin.core.errors import WeightsMismatch
from ama_pin.model.robot import load_arm
from ama_pin.runs.runner import run_scenario
from ama_pin.runs.scenario import load_scenario
from ama_pin.runs.weights import load_compensator


@pytest.fixture(scope="module")
def other_arm(tmp_path_factory):
    """The package's arm with one body 1 g heavier: another description, another SHA-256."""
    text = load_arm().description.source
    path = tmp_path_factory.mktemp("arm") / "heavier.toml"
    src = open(text).read()
    assert "mass_kg = 0.20" in src
    path.write_text(src.replace("mass_kg = 0.20", "mass_kg = 0.201", 1))
    arm = load_arm(path)
    assert arm.description.sha256 != load_arm().description.sha256
    return arm


def test_shipped_weights_load_for_the_packaged_arm():
    """The shipped standard weights carry the packaged arm's SHA-256."""
    comp = load_compensator("standard", load_arm())
    assert comp.meta["arm_sha256"] == load_arm().description.sha256


def test_weights_of_another_arm_are_refused(other_arm):
    """Same scenario, another arm description → WeightsMismatch on arm_sha256 (retrain)."""
    with pytest.raises(WeightsMismatch) as err:
        load_compensator("standard", other_arm)
    assert err.value.field == "compensator.meta.arm_sha256"
    assert "train-comp" in str(err.value)
    with pytest.raises(WeightsMismatch):
        run_scenario(load_scenario("standard"), "mpc+rbf", 0, arm=other_arm)
