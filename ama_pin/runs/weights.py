"""Where the pre-trained compensator weights live and what they must belong to.

``ama_pin/data/compensator_<name>.npz`` holds the weights trained (``ama train-comp``) on the
built-in scenario ``<name>``. Their metadata carries the SHA-256 of that scenario
(:func:`~ama_pin.runs.scenario.scenario_hash`) and of the arm description; loading checks both,
so weights trained for another arm or another version of the scenario raise
:class:`~ama_pin.core.errors.WeightsMismatch` (which tells the user to retrain).
"""

from __future__ import annotations

from pathlib import Path

from ama_pin.control.compensator import Compensator
from ama_pin.core.errors import WeightsMismatch
from ama_pin.core.resources import shipped_weights_path
from ama_pin.model.robot import Arm
from ama_pin.runs.scenario import load_scenario, scenario_hash


def compensator_path(name: str) -> Path:
    """The weights file of the compensator trained on built-in scenario ``name``."""
    return shipped_weights_path(f"compensator_{name}.npz")


def compensator_meta(name: str, arm: Arm) -> dict[str, str]:
    """What the weights of ``name`` must have been trained for (built-in scenario + arm)."""
    return {"scenario": name, "scenario_sha256": scenario_hash(load_scenario(name)),
            "arm_sha256": arm.description.sha256}


def load_compensator(name: str, arm: Arm):
    """The pre-trained compensator of built-in scenario ``name``, checked against its metadata.

    Raises:
        WeightsMismatch: missing file, or trained for another scenario version / arm.
    """

    path = compensator_path(name)
    if not path.is_file():
        raise WeightsMismatch("compensator", f"no pre-trained weights {path.name}; run "
                              f"`ama train-comp --scenario {name}`", str(path))
    return Compensator.load(path, compensator_meta(name, arm))
