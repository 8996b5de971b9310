"""Where ama-pin finds its files: package data, the user's files and the user cache.

One home for every path the library reads or writes by default:

- **Package data** (read-only, installed with the package): the default arm description, its
  URDF and motors file (``ama_pin/data/arm/``), the built-in scenarios
  (``ama_pin/data/scenarios/``) and the shipped weights (``ama_pin/data/*.npz``). The top-level
  ``urdf/`` folder of the repository holds the user-facing copy of the arm files; a test keeps the
  two identical.
- **The user cache** (``$AMA_CACHE_DIR``, else ``$XDG_CACHE_HOME/ama-pin``, else
  ``~/.cache/ama-pin``): everything trained or compiled for anything other than the shipped
  configuration, one sub-folder per kind (:func:`cache_subdir`: ``ik/``, ``compensator/``,
  ``numba/``, …; the learned artifacts are managed by :mod:`ama_pin.core.cache`). Nothing is
  ever written into the package.
- **The user's files**: an arm description given by path (``--description FILE``), its motors
  file (``motors.toml`` beside it, :func:`motors_path_for`), a scenario file and the files it
  names (relative to the scenario, :func:`resolve_relative`).
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["PACKAGE_DATA", "ARM_DIR", "SCENARIO_DIR", "DEFAULT_DESCRIPTION", "DEFAULT_URDF",
           "DEFAULT_MOTORS", "shipped_weights_path", "user_cache_dir", "cache_subdir", "CACHE_ENV",
           "motors_path_for", "resolve_relative", "builtin_scenarios"]

PACKAGE_DATA = Path(__file__).resolve().parent.parent / "data"
"""The package's read-only data folder."""

ARM_DIR = PACKAGE_DATA / "arm"
"""The default arm: description TOML, generated URDF, motors file."""

SCENARIO_DIR = PACKAGE_DATA / "scenarios"
"""The built-in scenarios (``<name>.toml``)."""



def builtin_scenarios() -> list[str]:
    """Names of the built-in scenarios, sorted: the one registry (the files of
    :data:`SCENARIO_DIR`), read by the loader, the weights store and the commands' help."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


DEFAULT_DESCRIPTION = ARM_DIR / "ama_arm.toml"
DEFAULT_URDF = ARM_DIR / "ama.urdf"
DEFAULT_MOTORS = ARM_DIR / "motors.toml"

CACHE_ENV = "AMA_CACHE_DIR"
"""Environment variable that overrides the user cache folder."""


def shipped_weights_path(filename: str) -> Path:
    """The path of a shipped (read-only) weights file, e.g. ``"ik_weights.npz"``."""
    return PACKAGE_DATA / filename


def user_cache_dir() -> Path:
    """The user cache folder (not created here): ``$AMA_CACHE_DIR``, else the platform's."""
    override = os.environ.get(CACHE_ENV)
    if override:
        return Path(override).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "ama-pin"


def cache_subdir(kind: str) -> Path:
    """The user cache's folder for ``kind`` (e.g. ``"numba"``; not created here)."""
    return user_cache_dir() / kind


def motors_path_for(description_path: str | Path | None) -> Path:
    """The default motors file of an arm: ``motors.toml`` beside its description when there is
    one, else the package's (the default arm's)."""
    if description_path is not None:
        beside = Path(description_path).parent / "motors.toml"
        if beside.is_file():
            return beside
    return DEFAULT_MOTORS


def resolve_relative(path: str | Path, relative_to: str | Path) -> Path:
    """``path`` as written in the file ``relative_to``: absolute, ``~``-expanded, or relative to
    that file's folder."""
    path = Path(path).expanduser()
    return path if path.is_absolute() else Path(relative_to).resolve().parent / path
