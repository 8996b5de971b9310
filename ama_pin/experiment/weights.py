"""Where the compensator weights of (arm, scenario, controller settings) live, and what they
must belong to.

A compensator depends on the arm (its content, :func:`~ama_pin.model.description.content_sha256`:
geometry, masses, inertias, limits — not comments or colours), on the scenario
(:func:`~ama_pin.experiment.scenario.scenario_hash`: path, timing, plant, disturbances) and on the
controller settings it was trained under (:func:`settings_sha256`). Its key is these three
hashes (:func:`compensator_key`).

- **Shipped** (read-only package data): ``ama_pin/data/compensator_<name>.npz``, trained
  (``ama train-comp --scenario <name> --out …``) on the built-in scenario ``<name>`` and the
  default arm. Used when the key is that of the built-in scenario named by the scenario's
  ``[controller] compensator``, on the default arm, with the default settings; their metadata
  carry the built-in's and the arm file's SHA-256, checked on load
  (:class:`~ama_pin.core.errors.WeightsMismatch` tells the user to retrain).
- **Cached** (the user cache, :mod:`ama_pin.core.cache`): ``compensator/<arm>-<scenario>-<settings>.npz``
  for every other key; trained on first use (:func:`ama_pin.experiment.training.ensure_compensator`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ama_pin.control.compensator import Compensator
from ama_pin.control.settings import ControllerSettings
from ama_pin.core.cache import ArtifactKey, ArtifactStore, find_learned, sha256_of
from ama_pin.core.errors import WeightsMismatch
from ama_pin.core.resources import shipped_weights_path
from ama_pin.model.description import content_sha256
from ama_pin.model.robot import Arm, load_arm
from ama_pin.experiment.setup import controller_settings
from ama_pin.experiment.scenario import (Scenario, builtin_scenarios, load_scenario, scenario_hash,
                                  training_scenario)

__all__ = ["compensator_path", "compensator_meta", "load_compensator", "settings_sha256",
           "compensator_key", "shipped_compensator_path", "borrows_shipped", "stored_compensator",
           "compensator_sources"]


def compensator_path(name: str) -> Path:
    """The shipped weights file of the compensator trained on built-in scenario ``name``."""
    return shipped_weights_path(f"compensator_{name}.npz")


def compensator_meta(name: str, arm: Arm) -> dict[str, str]:
    """What the shipped weights of ``name`` must have been trained for (built-in + arm file)."""
    return {"scenario": name, "scenario_sha256": scenario_hash(load_scenario(name)),
            "arm_sha256": arm.description.sha256}


def load_compensator(name: str, arm: Arm):
    """The shipped compensator of built-in scenario ``name``, checked against its metadata.

    Raises:
        WeightsMismatch: missing file, or trained for another scenario version / arm.
    """

    path = compensator_path(name)
    if not path.is_file():
        raise WeightsMismatch("compensator", f"no pre-trained weights {path.name}; train them with "
                              f"train_compensator({name!r}, out=…)", str(path))
    return Compensator.load(path, compensator_meta(name, arm))


SETTINGS_OMITTED_AT_DEFAULT = ("state_estimator",)
"""Controller-settings fields added after weights were shipped: left out of the settings hash at
their default, so the settings of every existing scenario hash as before."""
_DEFAULT_SETTINGS = ControllerSettings()
SETTINGS_THE_TRAINING_NEVER_READS = ("kernel", "ofmpc", "pid", "mpc_rbf", "mpc_rbf_dob", "ctc_rbf")
"""Controller-settings fields outside the settings hash: the compiled step computes what the
Python one does, and the compensator's training runs only the MPCs with and without the RBF
(never ``ofmpc`` or ``pid``) on the shared settings
(:func:`~ama_pin.control.settings.shared_run_settings`: never on the compensated controllers' own
run settings), so their tuning leaves every compensator's key alone."""


def settings_sha256(settings) -> str:
    """SHA-256 of the controller settings (every field of the settings dataclass but
    :data:`SETTINGS_THE_TRAINING_NEVER_READS`;
    fields added after weights were shipped, :data:`SETTINGS_OMITTED_AT_DEFAULT`, only when they
    differ from their default)."""
    fields = dataclasses.asdict(settings)
    for name in SETTINGS_THE_TRAINING_NEVER_READS:
        fields.pop(name, None)
    for name in SETTINGS_OMITTED_AT_DEFAULT:
        if getattr(settings, name, None) == getattr(_DEFAULT_SETTINGS, name):
            fields.pop(name, None)
    return sha256_of(fields)


def compensator_key(scenario: Scenario, arm: Arm, settings=None) -> ArtifactKey:
    """The key of the compensator of (arm, scenario, settings); settings default to the
    scenario's on that arm (:func:`~ama_pin.experiment.episode.controller_settings`). The scenario's
    evaluation-only keys (input delay, torque gain, online learning) are not part of it
    (:func:`~ama_pin.experiment.scenario.training_scenario`)."""
    view = training_scenario(scenario)
    if settings is None:
        settings = controller_settings(view, arm)
    elif not scenario.controller.online_learning:  # frozen: the weights of the online run
        online = controller_settings(view, arm).compensator.online_gain
        settings = dataclasses.replace(settings, compensator=dataclasses.replace(
            settings.compensator, online_gain=online))
    scenario = view
    return ArtifactKey("compensator", (("arm", content_sha256(arm.description)),
                                       ("scenario", scenario_hash(scenario)),
                                       ("settings", settings_sha256(settings))))


def shipped_compensator_path(key: ArtifactKey, scenario: Scenario) -> Path | None:
    """The shipped weights that serve ``key``, or None: those of the built-in scenario that the
    scenario's ``[controller] compensator`` names, when ``key`` is that built-in's own key (on
    the default arm, with its default settings), or when the scenario is another built-in,
    unvaried, that borrows them (``stress`` and ``world`` name ``standard``: the same model
    error) with the same controller settings as the lender's."""
    name = scenario.controller.compensator
    if name not in builtin_scenarios() or not compensator_path(name).is_file():
        return None
    lender = _shipped_key(name)
    if key == lender or borrows_shipped(key, scenario.name, lender):
        return compensator_path(name)
    return None


def borrows_shipped(key: ArtifactKey, name: str, lender: ArtifactKey) -> bool:
    """Whether ``key`` is that of built-in scenario ``name`` as shipped (default arm and
    settings), ``name`` names another built-in's compensator, and the lender's key ``lender``
    has the same arm and controller settings."""
    if name not in builtin_scenarios():
        return False
    builtin = load_scenario(name)
    if builtin.controller.compensator == name or key != _shipped_key_of(builtin):
        return False
    mine, theirs = dict(key.hashes), dict(lender.hashes)
    return all(mine[part] == theirs[part] for part in ("arm", "settings"))


def _shipped_key(name: str) -> ArtifactKey:
    return _shipped_key_of(load_scenario(name))


def _shipped_key_of(scenario: Scenario) -> ArtifactKey:
    return compensator_key(scenario, load_arm())


def stored_compensator(scenario: Scenario, arm: Arm, settings=None,
                       store: ArtifactStore | None = None) -> tuple[Compensator | None, ArtifactKey]:
    """The shipped or cached compensator of (arm, scenario, settings) and its key; (None, key)
    when none is stored.

    Raises:
        WeightsMismatch: a stored file that does not belong to the key.
    """
    key = compensator_key(scenario, arm, settings)
    return find_learned(key, store or ArtifactStore(), **compensator_sources(key, scenario)), key


def compensator_sources(key: ArtifactKey, scenario: Scenario) -> dict:
    """Where the compensator of ``key`` is found (:func:`~ama_pin.core.cache.find_learned`):
    the shipped weights that serve it (:func:`shipped_compensator_path`), else a cached file."""
    def shipped():
        if shipped_compensator_path(key, scenario) is None:
            return None
        return load_compensator(scenario.controller.compensator, load_arm())
    return {"shipped": shipped, "load": Compensator.load}
