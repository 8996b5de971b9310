"""Where the pre-trained compensator weights live and what they must belong to.

``ama_pin/data/compensator_<name>.npz`` holds the weights trained (``ama train-comp``) on the
built-in scenario ``<name>``. Their metadata carries the SHA-256 of that scenario
(:func:`~ama_pin.sim.scenario.scenario_hash`) and of the arm description; loading checks both,
so weights trained for another arm or another version of the scenario raise
:class:`~ama_pin.errors.WeightsMismatch` (which tells the user to retrain).
"""

from __future__ import annotations

from pathlib import Path

from ama_pin.model.robot import Arm
from ama_pin.sim.scenario import load_scenario, scenario_hash

DATA_DIR = Path(__file__).resolve().parent.parent / "data"


def compensator_path(name: str) -> Path:
    """The weights file of the compensator trained on built-in scenario ``name``."""
    return DATA_DIR / f"compensator_{name}.npz"


def compensator_meta(name: str, arm: Arm) -> dict[str, str]:
    """What the weights of ``name`` must have been trained for (built-in scenario + arm)."""
    return {"scenario": name, "scenario_sha256": scenario_hash(load_scenario(name)),
            "arm_sha256": arm.description.sha256}


def load_compensator(name: str, arm: Arm):
    """The pre-trained compensator of built-in scenario ``name``, checked against its metadata.

    Raises:
        WeightsMismatch: missing file, or trained for another scenario version / arm.
    """
    from ama_pin.control.compensator import Compensator
    from ama_pin.errors import WeightsMismatch

    path = compensator_path(name)
    if not path.is_file():
        raise WeightsMismatch("compensator", f"no pre-trained weights {path.name}; run "
                              f"`ama train-comp --scenario {name}`", str(path))
    return Compensator.load(path, compensator_meta(name, arm))
