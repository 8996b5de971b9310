"""Cache keys: each change invalidates exactly the learned parts that depend on it."""

import dataclasses
import shutil
from dataclasses import replace

import pytest

from ama_pin.core.cache import ArtifactStore, sha256_of
from ama_pin.core.errors import ConfigError
from ama_pin.core.resources import DEFAULT_DESCRIPTION
from tests.toml_edit import edited_toml
from ama_pin.model.robot import load_arm
from ama_pin.planning.ik.store import ik_key, shipped_kinematics_sha256
from ama_pin.model.description import kinematics_sha256
from ama_pin.experiment.setup import controller_settings, resolve_settings
from ama_pin.experiment.scenario import builtin_scenarios, load_scenario
from ama_pin.experiment.compensators import (borrows_shipped, compensator_path, find_compensator,
                                        settings_sha256, shipped_compensator_path)
from ama_pin.experiment import compensators as weights

def compensator_key(scenario, arm, settings=None):
    """The key of a run with ``settings`` (default: the scenario's own on the arm)."""
    return weights.compensator_key(scenario, arm, settings or resolve_settings(scenario, arm))


def _arm(tmp_path, name, edits=None):
    """The package's arm description as ``name``.toml: a byte copy, or with ``edits`` read as data
    and written back (:func:`tests.toml_edit.edited_toml`)."""
    path = tmp_path / f"{name}.toml"
    if edits is None:
        shutil.copyfile(DEFAULT_DESCRIPTION, path)
    else:
        edited_toml(DEFAULT_DESCRIPTION, edits, path)
    return load_arm(path)


def _scenario(tmp_path, name, edits=None, added=None):
    """A copy of the standard scenario with ``edits`` of its keys and ``added`` keys
    (:func:`tests.toml_edit.edited_toml`)."""
    return load_scenario(edited_toml("standard", edits, tmp_path / f"{name}.toml", added=added))


@pytest.fixture
def base(tmp_path):
    arm, scenario = _arm(tmp_path, "copy"), _scenario(tmp_path, "copy")
    return arm, scenario, ik_key(arm.description), compensator_key(scenario, arm)


def test_a_copy_of_the_default_arm_and_scenario_has_the_shipped_keys(base):
    """A byte copy elsewhere keys like the package's files: the shipped weights serve it."""
    arm, scenario, ik, comp = base
    assert kinematics_sha256(arm.description) == shipped_kinematics_sha256()
    assert comp == compensator_key(load_scenario("standard"), load_arm())
    assert shipped_compensator_path(comp, scenario, arm) is not None
    assert shipped_compensator_path(comp, scenario, load_arm()) is not None


def test_a_link_length_changes_the_ik_and_the_compensator(tmp_path, base):
    """a2 0.4318 → 0.40 m: new IK key, new compensator key; the shipped weights no longer serve."""
    _, scenario, ik, comp = base
    arm = _arm(tmp_path, "a2", {"kinematics.table.2.1": 0.40})
    assert ik_key(arm.description) != ik
    new = compensator_key(scenario, arm)
    assert new != comp and new.hashes[1:2] == comp.hashes[1:2]  # the scenario part is the same
    assert shipped_compensator_path(new, scenario, arm) is None


def test_a_mass_changes_the_compensator_only(tmp_path, base):
    """A motor 0.30 → 0.35 kg: the IK key stays, the compensator's arm hash changes."""
    _, scenario, ik, comp = base
    arm = _arm(tmp_path, "mass", {"bodies.motor1.mass_kg": 0.35})
    assert ik_key(arm.description) == ik
    new = compensator_key(scenario, arm)
    assert new.hashes[0] != comp.hashes[0] and new.hashes[1:] == comp.hashes[1:]


def test_a_colour_or_comment_changes_nothing(tmp_path, base):
    """Cosmetic edits (a colour; every comment and the layout, gone in a copy written as data)
    keep every key: no retraining for them."""
    _, scenario, ik, comp = base
    arm = _arm(tmp_path, "colour", {"bodies.motor1.color": [1, 0, 0, 1.0]})
    arm2 = _arm(tmp_path, "comment", {})
    assert "#" not in (tmp_path / "comment.toml").read_text()
    for a in (arm, arm2):
        assert ik_key(a.description) == ik and compensator_key(scenario, a) == comp


def test_the_scenario_path_changes_the_compensator_only(tmp_path, base):
    """Another control point: the compensator's scenario hash changes, arm and IK do not."""
    arm, _, ik, comp = base
    points = [list(p) for p in load_scenario("standard").reference.control_points_m]
    assert points[2] == [0.30, 0.55, -0.05]
    points[2] = [0.30, 0.50, -0.05]
    scenario = _scenario(tmp_path, "path", {"reference.control_points_m": points})
    new = compensator_key(scenario, arm)
    assert new.hashes[1] != comp.hashes[1]
    assert new.hashes[0] == comp.hashes[0] and new.hashes[2] == comp.hashes[2]
    assert ik_key(arm.description) == ik
    assert shipped_compensator_path(new, scenario, arm) is None


def test_a_controller_setting_changes_the_compensator_settings_hash(base):
    """weight_du ×2 (given as settings): only the settings part of the key changes."""
    arm, scenario, ik, comp = base
    settings = controller_settings(scenario, arm)
    changed = replace(settings, mpc=replace(settings.mpc, weight_du=(200.0, 200.0, 200.0)))
    new = compensator_key(scenario, arm, changed)
    assert new.hashes[:2] == comp.hashes[:2] and new.hashes[2] != comp.hashes[2]
    assert shipped_compensator_path(new, scenario, arm) is None


def test_the_state_estimator_enters_the_keys_only_when_on(base, tmp_path):
    """``[controller] state_estimator``: "none" written out gives the shipped key (scenario and
    settings hashes as before the key existed); "kalman" changes both the scenario and the
    settings part, so its compensator is another one."""
    arm, scenario, ik, comp = base
    for kind in ("none", "kalman"):
        variant = _scenario(tmp_path, kind, added={"controller.state_estimator": kind})
        assert variant.controller.state_estimator == kind
        key = compensator_key(variant, arm)
        if kind == "none":
            assert key == comp
        else:
            assert key.hashes[0] == comp.hashes[0]
            assert key.hashes[1] != comp.hashes[1] and key.hashes[2] != comp.hashes[2]
            assert controller_settings(variant, arm).state_estimator.kind == "kalman"
    with pytest.raises(ConfigError, match="state_estimator"):
        _scenario(tmp_path, "bad", added={"controller.state_estimator": "particle"})
    default = controller_settings(scenario, arm)
    fields = dataclasses.asdict(default)
    fields.pop("kernel"), fields.pop("state_estimator")   # the hash of before the field existed
    fields.pop("ofmpc"), fields.pop("pid")                # never read by the training
    for own in ("mpc_rbf", "mpc_rbf_dob", "ctc_rbf"):     # nor are the compensated ones' own
        fields.pop(own)
    assert settings_sha256(default) == sha256_of(fields)


def test_the_compensated_controllers_own_settings_leave_the_key_and_the_shipped_weights(base):
    """Tuning mpc+rbf's, mpc+rbf+dob's or ctc+rbf's own run settings (what ``ama tune``
    searches) keeps the compensator's key, so the shipped weights still serve; the shared MPC
    weights they replace when running do change it."""
    arm, scenario, ik, comp = base
    settings = controller_settings(scenario, arm)
    own = replace(settings, mpc_rbf=replace(settings.mpc_rbf, weight_q=(3e5,) * 3),
                  mpc_rbf_dob=replace(settings.mpc_rbf_dob, dob_bandwidth_hz=9.0),
                  ctc_rbf=replace(settings.ctc_rbf, alpha_rad_s=21.0))
    assert compensator_key(scenario, arm, own) == comp
    assert shipped_compensator_path(compensator_key(scenario, arm, own), scenario, arm) is not None
    shared = replace(settings, mpc=replace(settings.mpc, weight_q=(3e5,) * 3))
    assert compensator_key(scenario, arm, shared) != comp


def test_the_kernel_is_not_part_of_the_compensator_key(base):
    """The compiled step computes what the Python one does: the same key, the shipped weights."""
    arm, scenario, ik, comp = base
    settings = replace(controller_settings(scenario, arm), kernel="compiled")
    assert compensator_key(scenario, arm, settings) == comp
    assert shipped_compensator_path(comp, scenario, arm) is not None


def test_a_setting_in_the_scenario_file_changes_scenario_and_settings(tmp_path, base):
    """[controller.settings.mpc] in the file: both the scenario hash and the settings hash."""
    arm, _, _, comp = base
    scenario = _scenario(tmp_path, "set",
                         added={"controller.settings.mpc.weight_du": [200.0, 200.0, 200.0]})
    new = compensator_key(scenario, arm)
    assert new.hashes[0] == comp.hashes[0]
    assert new.hashes[1] != comp.hashes[1] and new.hashes[2] != comp.hashes[2]


def test_the_scenario_arm_path_is_not_part_of_the_scenario_hash(tmp_path, base):
    """Naming the (same) arm in the scenario keeps the key: the arm is keyed by its content."""
    arm, _, _, comp = base
    shutil.copyfile(DEFAULT_DESCRIPTION, tmp_path / "arm.toml")
    scenario = _scenario(tmp_path, "named", added={"arm.description": "arm.toml"})
    assert scenario.arm_description == str((tmp_path / "arm.toml").resolve())
    assert compensator_key(scenario, arm) == comp


def test_shipped_weights_refuse_another_arm(tmp_path):
    """The shipped standard weights carry the key of the packaged arm's content; asked for an
    arm one gram heavier they raise WeightsMismatch naming both keys (regenerate them)."""
    from ama_pin.core.errors import WeightsMismatch
    from ama_pin.experiment.compensators import load_compensator

    assert load_compensator("standard", load_arm()).meta["arm_sha256"] == \
        load_arm().description.sha256
    heavier = _arm(tmp_path, "heavier", {"bodies.upper_arm_tube.mass_kg": 0.201})
    with pytest.raises(WeightsMismatch) as err:
        load_compensator("standard", heavier)
    assert err.value.field == "compensator" and "ship_weights" in str(err.value)


def test_evaluation_keys_keep_the_compensator_key(tmp_path, base):
    """Input delay, torque gain and online_learning = false are conditions of the evaluation,
    not of the training: the key (and so the shipped weights) stays; a payload change does not."""
    arm, _, _, comp = base
    for added in ({"plant.input_delay_s": 0.01, "plant.torque_gain": 0.7},
                  {"controller.online_learning": False}):
        assert compensator_key(_scenario(tmp_path, "eval", added=added), arm) == comp
    assert compensator_key(_scenario(tmp_path, "payload", {"plant.payload_kg": 0.4}),
                           arm) != comp


BORROWERS = [n for n in builtin_scenarios() if load_scenario(n).controller.compensator != n
             and load_scenario(n).controller.state_estimator == "none"]
"""Built-ins naming another's compensator with the lender's controller settings (real-world's
Kalman filter makes its settings its own: it trains on first use, checked below)."""


def test_real_world_trains_its_own_compensator():
    """real-world names standard's compensator but filters its velocity (other settings): no
    shipped file serves its key."""
    scenario, arm = load_scenario("real-world"), load_arm()
    key = compensator_key(scenario, arm, resolve_settings(scenario, arm))
    assert shipped_compensator_path(key, scenario, arm) is None


def test_some_built_in_borrows_a_compensator():
    """The borrowing below is exercised: stress names standard's compensator."""
    assert "stress" in BORROWERS


@pytest.mark.parametrize("name", BORROWERS)
def test_a_built_in_borrows_the_compensator_it_names(name, tmp_path):
    """A built-in whose ``[controller] compensator`` names another built-in runs on that one's
    shipped file (same arm, same controller settings), checked against the lender's hash; varied,
    or with other controller settings, it does not (its own weights, trained on first use)."""
    arm, scenario = load_arm(), load_scenario(name)
    lender = scenario.controller.compensator
    key = compensator_key(scenario, arm)
    assert key != compensator_key(load_scenario(lender), arm)      # not the lender's own key
    assert shipped_compensator_path(key, scenario, arm) == compensator_path(lender)
    comp = find_compensator(key, scenario, arm)
    assert comp.meta["scenario"] == lender
    shorter = replace(scenario, reference=replace(scenario.reference, duration_s=1.0))
    assert shipped_compensator_path(compensator_key(shorter, arm), shorter, arm) is None
    assert find_compensator(compensator_key(shorter, arm), shorter, arm,
                            ArtifactStore(tmp_path)) is None   # nothing stored for it
    other = controller_settings(scenario, arm)
    other = replace(other, compensator=replace(other.compensator, online_gain=0.1))
    lender_other = compensator_key(load_scenario(lender), arm, other)
    assert not borrows_shipped(key, name, lender_other)
    assert borrows_shipped(key, name, compensator_key(load_scenario(lender), arm))


def test_training_a_borrower_into_the_cache_is_refused():
    """`ama train-comp --scenario world` without --out would shadow nothing (the key is served by
    standard's file): refused before any episode, naming the lender's file and --out."""
    from ama_pin.core.errors import ConfigError
    from ama_pin.experiment.compensators import train_compensator

    with pytest.raises(ConfigError) as err:
        train_compensator("world", seeds=(100,), save=True)
    assert err.value.field == "out"
    assert "borrows" in str(err.value) and "compensator_standard.npz" in str(err.value)
