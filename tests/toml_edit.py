"""TOML files of the tests (scenarios, motors files) changed as data, never as text."""

from __future__ import annotations

from pathlib import Path

from ama_pin.core.config import load_toml, write_toml
from ama_pin.core.resources import SCENARIO_DIR


def edited_toml(source, edits: dict, out) -> Path:
    """Write to ``out`` the TOML file ``source`` (a path, or a built-in scenario's name) read as
    data with ``edits`` applied: dotted keys (``"plant.payload_kg"``; a number indexes an array
    of tables, ``"sway.0.axis"``) set to their values, or removed when the value is None;
    missing tables are made. Returns ``out``."""
    path = Path(source) if str(source).endswith(".toml") else SCENARIO_DIR / f"{source}.toml"
    data = load_toml(path)
    for dotted, value in edits.items():
        *parents, key = dotted.split(".")
        table = data
        for name in parents:
            table = table[int(name)] if name.isdigit() else table.setdefault(name, {})
        if value is None:
            del table[key]
        else:
            table[key] = value
    return write_toml(out, data)
