"""The identified model as a learned part: ``--model identified`` finds, in the artifact store,
the arm description identified on the scenario's simulated plant, or identifies it now — one
excitation of :data:`RECIPE` through the normal closed loop
(:func:`~ama_pin.experiment.excite.run_excitation`), then the fit of
:func:`~ama_pin.learned.identify.identify_logs` — and stores it.

    <cache>/identified/<arm>-<scenario>-<recipe>.npz   the description's TOML text, keyed
    <cache>/identified/<arm>-<scenario>-<recipe>.toml  the same text, the file the model loads

The key is the arm's content, the scenario's hash (plant, disturbances, noise, controllers: all
that shapes the log) and the recipe's. A description written by ``ama identify --out FILE`` is
the user's and is never touched here; a run on real motors takes ``--model FILE`` (the stored
model is of the simulated plant).
"""

from __future__ import annotations

import dataclasses
import sys
import tempfile
from pathlib import Path

import numpy as np

from ama_pin.core.cache import ArtifactKey, ArtifactStore, sha256_of
from ama_pin.core.errors import ConfigError, MissingLearnedPart
from ama_pin.core.io import write_text_atomic
from ama_pin.experiment.excite import run_excitation, write_excitation_log
from ama_pin.experiment.scenario import Scenario, scenario_hash, with_controller_model
from ama_pin.learned.identify import IdentifySettings, identify_logs
from ama_pin.model.robot import Arm
from ama_pin.planning.excitation import ExcitationSettings

__all__ = ["RECIPE", "STORED_CHOICE", "identified_key", "ensure_identified_model",
           "resolve_model"]

STORED_CHOICE = "identified"
"""The model choice that means "the stored identified model of this scenario's plant"."""

RECIPE = {"duration_s": 20.0, "seed": 0, "excitation": dataclasses.asdict(ExcitationSettings()),
          "identify": dataclasses.asdict(IdentifySettings())}
"""How a stored identified model is made: one 20 s excitation (disturbance seed 0, the default
excitation and identification settings) of the excitation controller."""


def identified_key(scenario: Scenario, arm: Arm) -> ArtifactKey:
    """The key of the identified model of (arm, scenario, :data:`RECIPE`)."""
    return ArtifactKey("identified", (("arm", arm.description.content_sha256),
                                      ("scenario", scenario_hash(scenario)),
                                      ("recipe", sha256_of(RECIPE))))


def ensure_identified_model(scenario: Scenario, arm: Arm, *, train: bool = True,
                            store: ArtifactStore | None = None, quiet: bool = False) -> Path:
    """The stored identified description of (arm, scenario), identified now when missing.

    Raises:
        MissingLearnedPart: none stored and ``train`` is False.
    """
    store = store or ArtifactStore()
    key = identified_key(scenario, arm)
    found = store.find(key)
    if found is None:
        if not train:
            raise MissingLearnedPart("identified", f"no identified model for {key.describe()}",
                                     "identify it with ensure_identified_model(…, train=True) "
                                     "(or pass train=True)", scenario=scenario.source
                                     or scenario.name)
        found = _identify_now(scenario, arm, store, key, quiet)
    toml = found.with_suffix(".toml")
    with np.load(found) as data:
        text = str(data["description_toml"])
    if not toml.is_file() or toml.read_text(encoding="utf-8") != text:
        write_text_atomic(toml, text)
    return toml


def _identify_now(scenario, arm, store, key, quiet) -> Path:
    if not quiet:
        print(f"ama: no identified model for scenario {scenario.name!r}: a "
              f"{RECIPE['duration_s']:g} s excitation and the fit now", file=sys.stderr,
              flush=True)
    settings = ExcitationSettings(**RECIPE["excitation"])
    with tempfile.TemporaryDirectory() as folder:
        run = run_excitation(scenario, RECIPE["duration_s"], RECIPE["seed"], settings=settings,
                             arm=arm)
        log = write_excitation_log(run, folder)
        out = Path(folder) / "identified.toml"
        identify_logs([log], out, arm, IdentifySettings(**RECIPE["identify"]))
        text = out.read_text(encoding="utf-8")
    return store.save(key, lambda tmp: np.savez(tmp, description_toml=np.array(text)))


def resolve_model(scenario: Scenario, choice: str | None, arm: Arm, *, train: bool = True,
                  quiet: bool = False, on_hardware: bool = False) -> Scenario:
    """``scenario`` with the controllers' model of ``choice``: None keeps the scenario's;
    :data:`STORED_CHOICE` is the stored identified model of this scenario's plant
    (:func:`ensure_identified_model`); a name or a file as
    :func:`~ama_pin.experiment.scenario.with_controller_model`.

    Raises:
        ConfigError: a bad choice; the stored model asked for a run on real motors.
    """
    if choice == STORED_CHOICE:
        if on_hardware:
            raise ConfigError("model", "the stored identified model is of the simulated plant; "
                              "on real motors, identify them (an excitation run on that "
                              "backend, then identify_logs) and pass the description written",
                              "argument")
        choice = str(ensure_identified_model(scenario, arm, train=train, quiet=quiet))
    return with_controller_model(scenario, choice)
