"""The arm (and scenario) of a command's arguments: ``--description``, a scenario's ``[arm]``,
else the package's default arm. The arguments are built by
:func:`ama_pin.cli._common.add_arm_arguments`."""

from __future__ import annotations

from ama_pin.core.resources import motors_path_for
from ama_pin.model.robot import Arm, load_arm

__all__ = ["load_arm_arg", "motors_arg", "may_train"]


def load_arm_arg(args, scenario=None) -> Arm:
    """The arm of ``--description``, else the one ``scenario`` names, else the default (a bad
    file → ConfigError → exit 2). ``--description`` wins over the scenario's ``[arm]``."""
    path = getattr(args, "description", None)
    if path is None and scenario is not None and scenario.arm_description:
        path = scenario.arm_description
    return load_arm(path)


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

