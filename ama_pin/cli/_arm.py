"""The arm (and scenario) of a command's arguments: ``--description``, a scenario's ``[arm]``,
else the package's default arm. The arguments are built by
:func:`ama_pin.cli._common.add_arm_arguments`."""

from __future__ import annotations

from ama_pin.core.resources import motors_path_for
from ama_pin.experiment.setup import scenario_arm
from ama_pin.model.robot import Arm, load_arm

__all__ = ["description_arm", "load_arm_arg", "motors_arg", "may_train"]


def description_arm(args) -> Arm | None:
    """The arm of ``--description`` (a bad file → ConfigError → exit 2), or None when it was not
    given (the library then takes the scenario's)."""
    path = getattr(args, "description", None)
    return None if path is None else load_arm(path)


def load_arm_arg(args, scenario=None) -> Arm:
    """The arm of ``--description``, else the one ``scenario`` names
    (:func:`~ama_pin.experiment.setup.scenario_arm`), else the default. ``--description`` wins
    over the scenario's ``[arm]``."""
    arm = description_arm(args)
    if arm is not None:
        return arm
    return scenario_arm(scenario) if scenario is not None else load_arm()


def motors_arg(args, arm: Arm | None = None):
    """The motors file: ``--motors``, else ``motors.toml`` beside the arm's description, else
    the package's."""
    if getattr(args, "motors", None):
        return args.motors
    if arm is None and getattr(args, "description", None) is not None:
        path = args.description
    else:
        path = arm.description.source if arm is not None else None
    return motors_path_for(path)


def may_train(args) -> bool:
    """True unless ``--no-train`` was given: train missing learned parts on first use."""
    return not getattr(args, "no_train", False)

