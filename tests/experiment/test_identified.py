"""The identified model as a learned part: found in the store by its key, refused on real
motors, missing without training named, a different plant a different key."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from ama_pin.core.cache import ArtifactStore
from ama_pin.core.errors import ConfigError, MissingLearnedPart
from ama_pin.core.resources import DEFAULT_DESCRIPTION
from ama_pin.experiment.identified import (ensure_identified_model, identified_key,
                                           resolve_model)
from ama_pin.experiment.scenario import load_scenario
from ama_pin.experiment.setup import controller_dynamics
from ama_pin.model.robot import load_arm


def _heavier_text() -> str:
    head, tube = DEFAULT_DESCRIPTION.read_text().split('name = "forearm_tube"')
    return head + 'name = "forearm_tube"' + tube.replace("mass_kg = 0.15", "mass_kg = 0.40", 1)


def test_stored_identified_model_is_found_by_its_key(tmp_path, monkeypatch):
    """A description stored under the key of (arm, standard) is what `--model identified`
    gives the controllers: their gravity is Pinocchio's of that description (written beside the
    artifact), not the package arm's; another plant (payload 0.6 kg) has another key, and
    without training its missing model is a MissingLearnedPart."""
    monkeypatch.setenv("AMA_CACHE_DIR", str(tmp_path / "cache"))
    arm, scenario = load_arm(), load_scenario("standard")
    text = _heavier_text()
    ArtifactStore().save(identified_key(scenario, arm),
                         lambda tmp: np.savez(tmp, description_toml=np.array(text)))
    resolved = resolve_model(scenario, "identified", arm, train=False)
    assert resolved.controller.model == "identified"
    q = np.array([0.3, -0.8, 1.1])
    (tmp_path / "heavier.toml").write_text(text)
    truth = load_arm(tmp_path / "heavier.toml").model
    np.testing.assert_allclose(controller_dynamics(resolved, arm).gravity(q),
                               pin.computeGeneralizedGravity(truth, truth.createData(), q),
                               atol=1e-10)
    heavier_plant = dataclasses.replace(scenario, plant=dataclasses.replace(
        scenario.plant, payload_kg=0.6))
    assert identified_key(heavier_plant, arm) != identified_key(scenario, arm)
    with pytest.raises(MissingLearnedPart):
        ensure_identified_model(heavier_plant, arm, train=False)


def test_stored_identified_model_is_refused_on_real_motors():
    """On hardware the stored (simulated plant's) model is refused, naming the model."""
    with pytest.raises(ConfigError) as info:
        resolve_model(load_scenario("standard"), "identified", load_arm(), on_hardware=True)
    assert info.value.field == "model"
