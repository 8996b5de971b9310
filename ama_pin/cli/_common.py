"""Helpers shared by the subcommands: the arm arguments (``--description``, ``--no-train``), the
controllers' model (``--model``), the backend and bus arguments, the ``--json`` flag, JSON output, argument types. Built once here, used by every command (light:
argparse only; loading the arm is :mod:`ama_pin.cli._arm`)."""

from __future__ import annotations

import json
import math
import sys
from typing import Any

from ama_pin.core.errors import ConfigError
from ama_pin.core.io import to_jsonable
from ama_pin.core.resources import builtin_scenarios


def add_scenario_argument(parser, purpose: str = "") -> None:
    """Add ``--scenario NAME|FILE`` (default ``standard``); its help names every built-in
    scenario, read from the package's scenario folder (a new one is listed without an edit
    here). ``purpose``: what the command takes from the scenario, if worth saying."""
    names = ", ".join(builtin_scenarios())
    parser.add_argument("--scenario", default="standard", metavar="NAME|FILE",
                        help=f"{purpose + ': ' if purpose else ''}a built-in scenario ({names}) "
                        "or a TOML file (default: standard)")


def add_arm_arguments(parser, *, learned: bool = False) -> None:
    """Add ``--description FILE`` (the arm; default: the scenario's ``[arm] description``, else
    the package's default arm) and, for commands that use learned parts (IK networks,
    compensator), ``--no-train`` (a missing part is an error naming the command that trains it,
    instead of training it now)."""
    parser.add_argument("--description", metavar="FILE", default=None,
                        help="arm description TOML (default: the scenario's [arm], else the "
                        "package's default arm, a copy of urdf/ama_arm.toml)")
    if learned:
        parser.add_argument("--no-train", action="store_true",
                            help="do not train missing IK networks / compensator on first use: "
                            "exit 2 naming the command that trains them")


def add_model_argument(parser, default: str | None = None) -> None:
    """Add ``--model nominal|nominal-vertical|full|identified|FILE.toml``: the controllers'
    model — a named model, the stored model identified on the scenario's plant, or an
    identified arm description (as ``ama identify`` writes it); default: the scenario's
    ``[controller] model`` (or ``default``)."""
    parser.add_argument("--model", default=default, metavar="nominal|full|identified|FILE.toml",
                        help="the controllers' model: nominal (the paper's Eq. 8), "
                        "nominal-vertical, full (Pinocchio, the description's arm), identified "
                        "(identified on the scenario's simulated plant: found in the cache or "
                        "identified now) or an identified arm description FILE.toml (ama "
                        "identify); default: " + (default or "the scenario's [controller] model"))


def add_backend_arguments(parser) -> None:
    """Add the backend choice and the CAN bus arguments shared by the commands that move the
    arm (``--backend sim|can``, ``--interface``, ``--channel``, ``--motors``, ``--emulate``)."""
    parser.add_argument("--backend", default="sim", choices=("sim", "can"))
    parser.add_argument("--interface",
                        help="python-can interface (socketcan, virtual); --backend can")
    parser.add_argument("--channel", help="CAN channel (e.g. can0); --backend can")
    parser.add_argument("--motors", metavar="FILE", help="motors file (default: motors.toml "
                        "beside the arm description, else the package's, a copy of "
                        "urdf/motors.toml)")
    parser.add_argument("--emulate", action="store_true", help="--backend can: emulate the "
                        "motors on the virtual bus, driven by the plant")


def add_json_flag(parser) -> None:
    """Add ``--json``: print one JSON object on stdout instead of text."""
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def print_json(obj: Any) -> None:
    """Print ``obj`` as one JSON object on stdout."""
    json.dump(to_jsonable(obj), sys.stdout, indent=2)
    sys.stdout.write("\n")


def finite_float(field: str):
    """argparse type: a finite float, else a :class:`ConfigError` naming ``field``."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise ConfigError(field, f"expected a number, got {text!r}", "argument") from None
        if not math.isfinite(value):
            raise ConfigError(field, f"expected a finite number, got {text!r}", "argument")
        return value

    return parse
