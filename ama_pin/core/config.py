"""Strict reading of typed TOML files: every key known, every value checked, errors that name the field;
and the writer of the same files from plain data (:func:`toml_text`, :func:`write_toml`).

Used by the arm description, the scenarios and the motors file alike::

    table = load_toml(path)
    with Fields(table, "arm", source=path) as f:
        name = f.str("name")
        g = f.float("gravity_m_s2", positive=True)
    # leaving the block raises ConfigError for any key that was not read (a misspelt key)

    data = load_toml(path)                 # a file as plain data …
    data["bus"]["channel"] = "vcan0"       # … changed as data …
    write_toml(other_path, data)           # … and written back (comments are not kept)
"""

from __future__ import annotations

import math
import numbers
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ama_pin.core.errors import ConfigError
from ama_pin.core.io import write_text_atomic

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib


__all__ = ["load_toml", "toml_text", "write_toml", "Fields", "check_number", "check_vector"]


def load_toml(path: str | Path) -> dict:
    """Parse a TOML file; a missing file or a syntax error becomes a :class:`ConfigError`."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError("file", f"no such file: {path}", str(path)) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError("file", f"not valid TOML ({exc})", str(path)) from None


def toml_text(data: dict) -> str:
    """The TOML text of ``data`` (what :func:`load_toml` returns): scalars (str, bool, int,
    float), arrays of them (nested too), tables (dicts) and arrays of tables (lists of dicts);
    :func:`load_toml` of the text gives ``data`` back.

    Raises:
        ConfigError: a value TOML cannot hold (None, another type), naming its key.
    """
    lines: list[str] = []
    _table(data, "", lines)
    return "\n".join(lines).lstrip("\n") + "\n"


def write_toml(path: str | Path, data: dict) -> Path:
    """Write ``data`` as a TOML file (:func:`toml_text`), atomically; returns the path."""
    return write_text_atomic(path, toml_text(data))


def _is_table(value) -> bool:
    return isinstance(value, dict)


def _is_table_array(value) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def _table(data: dict, prefix: str, lines: list[str]) -> None:
    """Append the keys of ``data`` (scalars first, then its tables) under ``[prefix]``."""
    for key, value in data.items():
        if not (_is_table(value) or _is_table_array(value)):
            lines.append(f"{_key(key)} = {_value(value, _join(prefix, key))}")
    for key, value in data.items():
        name = _join(prefix, _key(key))
        if _is_table(value):
            lines += ["", f"[{name}]"]
            _table(value, name, lines)
        elif _is_table_array(value):
            for item in value:
                lines += ["", f"[[{name}]]"]
                _table(item, name, lines)


def _key(key: str) -> str:
    bare = key and all(c.isalnum() or c in "-_" for c in key)
    return key if bare else _string(key)


def _string(text: str) -> str:
    escaped = text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
    return f'"{escaped}"'


def _value(value, field: str) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        x = float(value)
        return repr(x) if math.isfinite(x) else ("nan" if x != x else ("inf" if x > 0 else "-inf"))
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_value(v, field) for v in value) + "]"
    raise ConfigError(field, f"TOML cannot hold {value!r}", "argument")


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


class Fields:
    """Read the keys of one TOML table with type checks; unknown keys are errors.

    Args:
        table: the parsed table (a dict).
        prefix: its dotted path, for error messages (e.g. ``"bodies[3]"``).
        source: the file it came from.
    """

    def __init__(self, table: Any, prefix: str, source: str | Path | None = None):
        self.source = str(source) if source is not None else None
        self.prefix = prefix
        if not isinstance(table, dict):
            raise ConfigError(prefix or "file", f"expected a table, got {type(table).__name__}",
                              self.source)
        self.table = table
        self._read: set[str] = set()

    # -- context manager: check for unknown keys on exit -------------------------------------
    def __enter__(self) -> "Fields":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.check_unknown()

    def check_unknown(self) -> None:
        """Raise for keys that were never read (misspelt or unsupported)."""
        unknown = sorted(set(self.table) - self._read)
        if unknown:
            raise ConfigError(_join(self.prefix, unknown[0]),
                              f"unknown key (expected one of: {', '.join(sorted(self._read))})",
                              self.source)

    def error(self, key: str, message: str) -> ConfigError:
        """A :class:`ConfigError` for ``key`` of this table."""
        return ConfigError(_join(self.prefix, key), message, self.source)

    def has(self, key: str) -> bool:
        """Whether ``key`` is present (marks it as known)."""
        self._read.add(key)
        return key in self.table

    def raw(self, key: str, default: Any = ..., *, expected: str = "a value") -> Any:
        """The value of ``key``; missing and no default → error."""
        self._read.add(key)
        if key not in self.table:
            if default is ...:
                raise self.error(key, f"missing (expected {expected})")
            return default
        return self.table[key]

    # -- typed getters ----------------------------------------------------------------------
    def str(self, key: str, default: Any = ..., *, choices: tuple[str, ...] | None = None) -> str:
        """A string, optionally one of ``choices``."""
        expected = f"one of {', '.join(choices)}" if choices else "a string"
        value = self.raw(key, default, expected=expected)
        if not isinstance(value, str) or (choices and value not in choices):
            raise self.error(key, f"expected {expected}, got {value!r}")
        return value

    def float(self, key: str, default: Any = ..., *, positive: bool = False,
              nonnegative: bool = False) -> float:
        """A finite number (int or float), optionally > 0 or ≥ 0."""
        value = self.raw(key, default, expected="a number")
        return check_number(value, _join(self.prefix, key), self.source, positive=positive,
                            nonnegative=nonnegative)

    def int(self, key: str, default: Any = ..., *, minimum: int | None = None) -> int:
        """An integer, optionally ≥ ``minimum``."""
        value = self.raw(key, default, expected="an integer")
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"expected an integer, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.error(key, f"expected an integer ≥ {minimum}, got {value}")
        return value

    def bool(self, key: str, default: Any = ...) -> bool:
        """true or false."""
        value = self.raw(key, default, expected="true or false")
        if not isinstance(value, bool):
            raise self.error(key, f"expected true or false, got {value!r}")
        return value

    def vector(self, key: str, length: int | None = None, default: Any = ..., *,
               positive: bool = False, nonnegative: bool = False) -> tuple[float, ...]:
        """A list of finite numbers, of ``length`` if given."""
        value = self.raw(key, default, expected=f"a list of {length or 'N'} numbers")
        return check_vector(value, _join(self.prefix, key), self.source, length,
                            positive=positive, nonnegative=nonnegative)

    def matrix(self, key: str, row_length: int, rows: int | None = None) -> tuple[tuple[float, ...], ...]:
        """A list of rows, each a list of ``row_length`` finite numbers."""
        value = self.raw(key, expected=f"a list of rows of {row_length} numbers")
        if not isinstance(value, list) or not value:
            raise self.error(key, f"expected a non-empty list of rows, got {value!r}")
        if rows is not None and len(value) != rows:
            raise self.error(key, f"expected {rows} rows, got {len(value)}")
        return tuple(check_vector(row, f"{_join(self.prefix, key)}[{i}]", self.source, row_length)
                     for i, row in enumerate(value))

    def tables(self, key: str, default: Any = ...) -> list[dict]:
        """An array of tables (``[[key]]``)."""
        value = self.raw(key, default, expected="an array of tables")
        if not isinstance(value, list) or not all(isinstance(t, dict) for t in value):
            raise self.error(key, "expected an array of tables ([[...]])")
        return value

    def sub(self, key: str, default: Any = ...) -> "Fields":
        """A nested table as its own :class:`Fields` (use it in a ``with`` block)."""
        value = self.raw(key, {} if default is not ... else ..., expected="a table")
        return Fields(value, _join(self.prefix, key), self.source)


def check_number(value: Any, field: str, source: str | None = None, *, positive: bool = False,
                 nonnegative: bool = False) -> float:
    """``value`` as a finite float, else a :class:`ConfigError` naming ``field``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):  # numpy scalars too
        raise ConfigError(field, f"expected a number, got {value!r}", source)
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(field, f"expected a finite number, got {value}", source)
    if positive and value <= 0:
        raise ConfigError(field, f"expected a number > 0, got {value}", source)
    if nonnegative and value < 0:
        raise ConfigError(field, f"expected a number ≥ 0, got {value}", source)
    return value


def check_vector(value: Any, field: str, source: str | None = None, length: int | None = None, *,
                 positive: bool = False, nonnegative: bool = False) -> tuple[float, ...]:
    """``value`` as a tuple of finite floats (of ``length`` if given)."""
    if not isinstance(value, (list, tuple)):  # TOML gives lists; defaults may be tuples
        raise ConfigError(field, f"expected a list of {length or 'N'} numbers, got {value!r}", source)
    if length is not None and len(value) != length:
        raise ConfigError(field, f"expected {length} numbers, got {len(value)}", source)
    return tuple(check_number(v, f"{field}[{i}]", source, positive=positive, nonnegative=nonnegative)
                 for i, v in enumerate(value))
