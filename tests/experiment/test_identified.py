"""The identified model as a learned part: found in the store by its key, refused on real
motors, missing without training named, a different plant a different key."""

import dataclasses
from pathlib import Path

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
from tests.toml_edit import edited_toml


def _heavier_file(tmp_path) -> Path:
    """The package's arm with a heavier forearm tube (0.15 → 0.40 kg), as a file."""
    return edited_toml(DEFAULT_DESCRIPTION, {"bodies.forearm_tube.mass_kg": 0.40},
                       tmp_path / "heavier.toml")


def test_stored_identified_model_is_found_by_its_key(tmp_path, monkeypatch):
    """A description stored under the key of (arm, standard) is what `--model identified`
    gives the controllers: their gravity is Pinocchio's of that description (written beside the
    artifact), not the package arm's; another plant (payload 0.6 kg) has another key, and
    without training its missing model is a MissingLearnedPart."""
    monkeypatch.setenv("AMA_CACHE_DIR", str(tmp_path / "cache"))
    arm, scenario = load_arm(), load_scenario("standard")
    heavier = _heavier_file(tmp_path)
    text = heavier.read_text()
    ArtifactStore().save(identified_key(scenario, arm),
                         lambda tmp: np.savez(tmp, description_toml=np.array(text)))
    resolved = resolve_model(scenario, "identified", arm, train=False)
    assert resolved.controller.model == "identified"
    q = np.array([0.3, -0.8, 1.1])
    truth = load_arm(heavier).model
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


@pytest.mark.slow
def test_identify_then_control_on_an_arm_outside_the_family(tmp_path):
    """The pipeline on a true arm outside the description's family (heavier forearm tube and
    elbow motor, on the standard plant: links × 1.15, 0.3 kg payload, friction, wind, sway,
    noise): one 20 s closed-loop excitation, the consistent fit; G(q) within 3 % and M(q) within
    10 % of Pinocchio's RNEA / CRBA of the true arm on the visited configurations; then ofmpc on
    the identified model (ofmpc's shipped defaults), on that arm, held-out seeds 200–204, mean
    ≤ 0.6 mm (measured 0.48 mm), 1.5× better than the description's full model (measured
    0.89 mm)."""
    from pathlib import Path

    from ama_pin.experiment.assemble import run_scenario
    from ama_pin.experiment.setup import make_plant
    from ama_pin.experiment.excite import run_excitation, write_excitation_log
    from ama_pin.learned.identify import identify_logs

    scenario, arm = load_scenario("standard"), load_arm()
    true_arm = load_arm(Path(__file__).parents[1] / "learned" / "outside_family_arm.toml")
    run = run_excitation(scenario, 20.0, 0, plant=make_plant(scenario, 0, arm=true_arm))
    log = write_excitation_log(run, tmp_path)
    out = tmp_path / "identified.toml"
    identify_logs([log], out, arm)
    truth = true_arm.with_payload(scenario.plant.payload_kg, scenario.plant.link_mass_scale)
    fitted = load_arm(out).model
    for q in run.result.log.q_true_rad[::20]:
        g = pin.computeGeneralizedGravity(truth, truth.createData(), q)
        m = pin.crba(truth, truth.createData(), q)
        assert np.linalg.norm(pin.computeGeneralizedGravity(fitted, fitted.createData(), q)
                              - g) < 0.03 * np.linalg.norm(g)
        m_fit = pin.crba(fitted, fitted.createData(), q)
        assert np.linalg.norm(np.triu(m_fit) - np.triu(m)) < 0.10 * np.linalg.norm(np.triu(m))
    def mean_mm(model):
        return np.mean([run_scenario(scenario, "ofmpc", seed, model=model,
                                     plant=make_plant(scenario, seed, arm=true_arm),
                                     quiet=True).metrics["rms_cartesian_m"] * 1e3
                        for seed in range(200, 205)])

    identified = mean_mm(str(out))
    assert identified <= 0.6
    assert 1.5 * identified < mean_mm("full")
