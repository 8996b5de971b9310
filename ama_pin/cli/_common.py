"""Helpers shared by the subcommands: JSON output, progress bars, argument types."""

from __future__ import annotations

import json
import math
import sys
from typing import Any, Iterable

import numpy as np

from ama_pin.errors import ConfigError


def add_json_flag(parser) -> None:
    """Add ``--json``: print one JSON object on stdout instead of text."""
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def to_jsonable(obj: Any) -> Any:
    """Numpy arrays/scalars → lists/floats, recursively; non-finite floats → None."""
    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        value = float(obj)
        return value if math.isfinite(value) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def print_json(obj: Any) -> None:
    """Print ``obj`` as one JSON object on stdout."""
    json.dump(to_jsonable(obj), sys.stdout, indent=2)
    sys.stdout.write("\n")


def progress(iterable: Iterable | None = None, *, total: int | None = None, desc: str = "",
             quiet: bool = False):
    """A tqdm progress bar on stderr, shown only on a terminal and when not ``quiet``."""
    from tqdm import tqdm

    disable = quiet or not sys.stderr.isatty()
    return tqdm(iterable, total=total, desc=desc, disable=disable, file=sys.stderr,
                dynamic_ncols=True, leave=False)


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
