"""Where the compensator weights of (arm, scenario, controller settings) live, and what they
must belong to.

A compensator depends on the arm (its content, :func:`~ama_pin.model.description.content_sha256`:
geometry, masses, inertias, limits — not comments or colours), on the scenario
(:func:`~ama_pin.experiment.scenario.scenario_hash`: path, timing, plant, disturbances) and on the
controller settings it was trained under (:func:`settings_sha256`). Its key is these three
hashes (:func:`compensator_key`), stored in every weights file, shipped or cached
(:mod:`ama_pin.core.cache`: one format for every learned part).

- **Shipped** (read-only package data): ``ama_pin/data/compensator_<name>.npz``, trained
  (``apps.ship_weights``) on the built-in scenario ``<name>`` and the default arm with the
  default settings. They serve a run whose key is the one they carry, or a built-in that borrows
  them (:func:`shipped_compensator_path`).
- **Cached** (the user cache): ``compensator/<arm>-<scenario>-<settings>.npz`` for every other
  key; trained on first use (:func:`ama_pin.experiment.training.ensure_compensator`).

:func:`find_compensator` looks a key up in both, in that order.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from ama_pin.control.compensator import Compensator
from ama_pin.control.settings import ControllerSettings
from ama_pin.core.cache import ArtifactKey, ArtifactStore, read_key, sha256_of
from ama_pin.core.errors import WeightsMismatch
from ama_pin.core.resources import shipped_weights_path
from ama_pin.model.robot import Arm
from ama_pin.experiment.setup import resolve_settings
from ama_pin.experiment.scenario import (Scenario, builtin_scenarios, load_scenario, scenario_hash,
                                         training_scenario)

__all__ = ["compensator_path", "load_compensator", "settings_sha256", "compensator_key",
           "shipped_compensator_path", "borrows_shipped", "find_compensator"]


def compensator_path(name: str) -> Path:
    """The shipped weights file of the compensator trained on built-in scenario ``name``."""
    return shipped_weights_path(f"compensator_{name}.npz")


def load_compensator(name: str, arm: Arm) -> Compensator:
    """The shipped compensator of built-in scenario ``name``, checked against the key of that
    built-in on ``arm`` with its settings.

    Raises:
        WeightsMismatch: missing file, or trained for another scenario version, arm or settings.
    """
    path = compensator_path(name)
    if not path.is_file():
        raise WeightsMismatch("compensator", f"no pre-trained weights {path.name}; train them with "
                              f"train_compensator({name!r}, out=…)", str(path))
    scenario = load_scenario(name)
    key = compensator_key(scenario, arm, resolve_settings(scenario, arm))
    if shipped_compensator_path(key, scenario, arm) != path:
        raise WeightsMismatch("compensator", f"{path.name} was trained for another version of "
                              f"scenario {name!r} or another arm (key "
                              f"{ArtifactKey.from_dict(read_key(path)).describe()}, this run "
                              f"{key.describe()}); regenerate it with apps.ship_weights",
                              str(path))
    return Compensator.load(path)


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


def compensator_key(scenario: Scenario, arm: Arm, settings: ControllerSettings) -> ArtifactKey:
    """The key of the compensator of (arm, scenario, settings) (the run's settings:
    :func:`~ama_pin.experiment.setup.resolve_settings`). The scenario's evaluation-only keys
    (input delay, torque gain, online learning) are not part of it
    (:func:`~ama_pin.experiment.scenario.training_scenario`): a frozen run is keyed by the
    online gain it was trained with."""
    view = training_scenario(scenario)
    if not scenario.controller.online_learning:  # frozen: the weights of the online run
        online = resolve_settings(view, arm).compensator.online_gain
        settings = dataclasses.replace(settings, compensator=dataclasses.replace(
            settings.compensator, online_gain=online))
    return ArtifactKey("compensator", (("arm", arm.description.content_sha256),
                                       ("scenario", scenario_hash(view)),
                                       ("settings", settings_sha256(settings))))


def shipped_compensator_path(key: ArtifactKey, scenario: Scenario, arm: Arm,
                             own: ArtifactKey | None = None) -> Path | None:
    """The shipped weights that serve ``key`` (a run of ``scenario`` on ``arm``), or None.

    They are those of the built-in scenario that the scenario's ``[controller] compensator``
    names, and serve a run with the scenario's own settings (``own``: the key of those, default
    derived here) that is that built-in, unvaried, on the arm they carry — whatever settings
    they were trained under (their key records them; a change of the defaults ships new
    weights, ``apps.ship_weights``) — or another built-in, unvaried, that borrows them
    (``stress`` and ``world`` name ``standard``: the same model error) with the same arm and
    settings as the lender's own (:func:`borrows_shipped`)."""
    name = scenario.controller.compensator
    path = compensator_path(name)
    if name not in builtin_scenarios() or not path.is_file():
        return None
    if key != (own or compensator_key(scenario, arm, resolve_settings(scenario, arm))):
        return None
    mine = dict(key.hashes)
    theirs = dict(ArtifactKey.from_dict(read_key(path)).hashes)
    if mine["arm"] != theirs["arm"]:
        return None
    if name == scenario.name:
        return path if mine["scenario"] == theirs["scenario"] else None
    lender = load_scenario(name)
    return path if borrows_shipped(key, scenario.name, compensator_key(
        lender, arm, resolve_settings(lender, arm))) else None


def borrows_shipped(key: ArtifactKey, name: str, lender: ArtifactKey) -> bool:
    """Whether ``key`` is that of built-in scenario ``name`` unvaried (its own scenario hash),
    ``name`` names another built-in's compensator, and the lender's key ``lender`` has the same
    arm and controller settings."""
    mine, theirs = dict(key.hashes), dict(lender.hashes)
    return (_unvaried_builtin(name, mine["scenario"]) is not None
            and all(mine[part] == theirs[part] for part in ("arm", "settings")))


def _unvaried_builtin(name: str, scenario_sha256: str) -> Scenario | None:
    """Built-in scenario ``name`` when it borrows another's compensator and hashes (as trained)
    to ``scenario_sha256``, else None."""
    if name not in builtin_scenarios():
        return None
    builtin = load_scenario(name)
    if builtin.controller.compensator == name:
        return None
    return builtin if scenario_hash(training_scenario(builtin)) == scenario_sha256 else None


def find_compensator(key: ArtifactKey, scenario: Scenario, arm: Arm,
                     store: ArtifactStore | None = None,
                     own: ArtifactKey | None = None) -> Compensator | None:
    """The shipped or cached compensator of ``key`` (the key of a run of ``scenario`` on
    ``arm``; ``own``: the key of the scenario's own settings, :func:`shipped_compensator_path`),
    or None when none is stored.

    Raises:
        WeightsMismatch: a stored file that does not hold the key.
    """
    shipped = shipped_compensator_path(key, scenario, arm, own)
    return _load((store or ArtifactStore()).lookup(key, shipped))


def _load(path: Path | None) -> Compensator | None:
    return None if path is None else Compensator.load(path)
