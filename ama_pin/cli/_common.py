"""Helpers shared by the subcommands: the --json flag, JSON output, argument types."""

from __future__ import annotations

import json
import math
import sys
from typing import Any

from ama_pin.core.errors import ConfigError
from ama_pin.core.io import to_jsonable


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
