"""The library's errors in the command line's words: argument names become flags.

The library names what was wrong in its own terms — an argument (``out_dir``, ``seeds``,
``emulate=True``) or a setting (``[controller] model``) — and a missing learned part as the
function that trains it (:class:`~ama_pin.core.errors.MissingLearnedPart`). :func:`cli_message`
says the same with the flags of ``ama`` and the command that trains the part.
"""

from __future__ import annotations

import re

from ama_pin.core.errors import ConfigError, MissingLearnedPart, MissingTunedSettings

__all__ = ["ARGUMENT_FLAGS", "cli_message", "train_command"]

ARGUMENT_FLAGS = {"out_dir": "--out", "out": "--out", "html": "--html", "seeds": "--seeds",
                  "rounds": "--rounds", "window": "--window", "emulate": "--emulate",
                  "interface": "--interface", "model": "--model", "fit": "--fit",
                  "prior_relative_std": "--prior-std", "trials": "--trials",
                  "workers": "--workers"}
"""The flag of each library argument that a command passes through unchanged."""

_ASSIGNMENT = re.compile(r"(?<![\w.])(" + "|".join(map(re.escape, ARGUMENT_FLAGS))
                         + r")=('([^']*)'|True\b|([^\s,;)]+))")


def train_command(exc: MissingLearnedPart) -> str:
    """The ``ama`` command that trains the part ``exc`` reports missing."""
    if exc.part == "ik":
        return f"ama train-ik --description {exc.description}"
    if exc.part == "identified":
        return f"ama run --scenario {exc.scenario} --model identified"
    if isinstance(exc, MissingTunedSettings):
        command = (f"ama tune --controller {exc.controller} --scenario {exc.scenario} "
                   f"--trials {exc.trials}" + (f" --model {exc.model}" if exc.model else ""))
        return command + (f" --description {exc.description}" if exc.description else "")
    command = f"ama train-comp --scenario {exc.scenario}"
    return command + (f" --description {exc.description}" if exc.description else "")


def _flag(match: re.Match) -> str:
    flag = ARGUMENT_FLAGS[match.group(1)]
    if match.group(2) == "True":
        return flag
    return f"{flag} {match.group(3) if match.group(3) is not None else match.group(4)}"


def cli_message(exc: ConfigError) -> str:
    """``exc`` as ``ama`` prints it: the argument's flag for its name, ``flag value`` for
    ``name=value`` in the message, and for a missing learned part the command that trains it
    (or dropping ``--no-train``)."""
    where = f"{exc.source}: " if exc.source else ""
    if isinstance(exc, MissingLearnedPart):
        return f"{where}{exc.field}: {exc.what}: run `{train_command(exc)}` (or drop --no-train)"
    field = ARGUMENT_FLAGS.get(exc.field, exc.field) if exc.source == "argument" else exc.field
    return f"{where}{field}: {_ASSIGNMENT.sub(_flag, exc.message)}"
