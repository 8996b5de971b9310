"""TOML files of the tests (arm descriptions, scenarios, motors files) changed as data, never as
text: read with ``tomllib`` (:func:`ama_pin.core.config.load_toml`), changed by key path, written
back with :func:`ama_pin.core.config.write_toml`.

A key path is dotted: ``"plant.payload_kg"``. On an array, a number is an index
(``"sway.0.axis"``, ``"kinematics.table.2.1"``); on an array of tables, a word picks the one table
whose ``name`` it is (``"bodies.forearm_tube.mass_kg"``). A path that does not lead to a key of
the file is an error (:class:`KeyPathError`), so that a renamed field cannot leave a test silently
testing the file as shipped; keys the file does not have yet are given as ``added``.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from ama_pin.core.config import load_toml, write_toml
from ama_pin.core.resources import SCENARIO_DIR

TomlValue = str | int | float | bool | list | dict
"""What a TOML key can hold (as :mod:`tomllib` reads it)."""


class KeyPathError(LookupError):
    """A key path that does not fit the file: a missing key or table, an index out of range,
    or (for ``added``) a key that is already there. The message names the path and what exists."""


def toml_source(source: str | Path) -> Path:
    """The file ``source`` names: a path to a ``.toml`` file, or a built-in scenario's name."""
    return Path(source) if str(source).endswith(".toml") else SCENARIO_DIR / f"{source}.toml"


def edited_data(data: dict, edits: Mapping[str, TomlValue | None] | None = None, *,
                added: Mapping[str, TomlValue] | None = None) -> dict:
    """``data`` (what :func:`load_toml` gives) changed in place and returned: each key path of
    ``edits`` must exist and is set to its value, or removed when the value is None; each key path
    of ``added`` must not exist yet and is set, its missing tables made (a number one past the end
    of an array appends to it).

    Raises:
        KeyPathError: a path of ``edits`` that does not exist, or one of ``added`` that does.
    """
    for path, value in (edits or {}).items():
        parent, key = _parent(data, path, make=False)
        _check_exists(parent, key, path, path)
        if value is None:
            del parent[key]
        else:
            parent[key] = value
    for path, value in (added or {}).items():
        parent, key = _parent(data, path, make=True)
        if isinstance(parent, list):
            if key != len(parent):
                raise KeyPathError(f"{path}: can only append at index {len(parent)} of "
                                   f"{len(parent)} entries")
            parent.append(value)
        elif key in parent:
            raise KeyPathError(f"{path}: already in the file (give it in edits, not added)")
        else:
            parent[key] = value
    return data


def edited_toml(source: str | Path, edits: Mapping[str, TomlValue | None] | None, out: str | Path,
                *, added: Mapping[str, TomlValue] | None = None) -> Path:
    """Write to ``out`` the TOML file ``source`` (:func:`toml_source`) read as data and changed by
    :func:`edited_data` (``edits`` of keys it has, ``added`` keys it has not). Returns ``out``.

    Raises:
        KeyPathError: a key path that does not fit the file.
    """
    return write_toml(out, edited_data(load_toml(toml_source(source)), edits, added=added))


def _parent(data: dict, path: str, *, make: bool) -> tuple[dict | list, str | int]:
    """The table or array holding the last key of ``path``, and that key (an int on an array)."""
    *parents, last = path.split(".")
    node: dict | list = data
    for depth, name in enumerate(parents):
        key = _key(node, name, path)
        if isinstance(node, dict) and key not in node and make:
            node[key] = {}
        _check_exists(node, key, ".".join(parents[:depth + 1]), path)
        node = node[key]
        if not isinstance(node, (dict, list)):
            raise KeyPathError(f"{path}: {'.'.join(parents[:depth + 1])} is a value, not a table")
    return node, _key(node, last, path)


def _key(node: dict | list, name: str, path: str) -> str | int:
    """``name`` as a key of ``node``: itself on a table; on an array its index, or the index of
    the one table of the array whose ``name`` it is."""
    if isinstance(node, dict):
        return name
    if name.isdigit():
        return int(name)
    named = [i for i, item in enumerate(node)
             if isinstance(item, dict) and item.get("name") == name]
    if len(named) != 1:
        names = [item.get("name") for item in node if isinstance(item, dict)]
        raise KeyPathError(f"{path}: {len(named)} entries named {name!r} (names: {names})")
    return named[0]


def _check_exists(node: dict | list, key: str | int, where: str, path: str) -> None:
    """Raise KeyPathError (naming ``path``) unless ``node`` holds ``key`` (reached as ``where``)."""
    if isinstance(node, list):
        if not 0 <= key < len(node):
            raise KeyPathError(f"{path}: {where} is past the end ({len(node)} entries)")
    elif key not in node:
        raise KeyPathError(f"{path}: {'not' if where == path else f'no {where}'} in the file "
                           f"(its table has {sorted(node)})")
