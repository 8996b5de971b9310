"""Unknown keys are rejected in every table of every TOML format, naming the key.

The tables come from the formats' own structure, not from a hand-written list: for scenarios,
from the :class:`~ama_pin.experiment.scenario.Scenario` dataclass tree (a dataclass field is a table, a
tuple of dataclasses an array of tables) and, for ``[controller.settings]``, from the
:class:`~ama_pin.control.settings.ControllerSettings` tree; for the arm description and the motors
file, from every table of the shipped file. A new table is covered without touching this file.
"""

from __future__ import annotations

import copy
import dataclasses
import types
import typing

import pytest

from ama_pin.control.settings import ControllerSettings
from ama_pin.core.config import load_toml
from ama_pin.core.errors import ConfigError
from ama_pin.core.resources import DEFAULT_DESCRIPTION, DEFAULT_MOTORS, SCENARIO_DIR
from ama_pin.hardware import motors as motors_module
from ama_pin.model import description as description_module
from ama_pin.model.robot import load_arm
from ama_pin.experiment import scenario as scenario_module
from ama_pin.experiment.setup import controller_settings
from ama_pin.experiment.scenario import Scenario

BOGUS = "bogus_key_xyz"
SCENARIO_SCALARS_TABLE = "scenario"  # name, description, control_period_s live in [scenario]


def dataclass_tables(cls, prefix: str = "") -> list[tuple[str, bool]]:
    """(dotted table path, is an array of tables) for every dataclass-typed field of ``cls``."""
    out = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        path = f"{prefix}{f.name}"
        optional = [a for a in typing.get_args(hint) if dataclasses.is_dataclass(a)]
        if typing.get_origin(hint) in (typing.Union, types.UnionType) and optional:
            hint = optional[0]  # an optional table, e.g. [pose_sensor]
        if dataclasses.is_dataclass(hint):
            out.append((path, False))
            out += dataclass_tables(hint, f"{path}.")
        elif typing.get_origin(hint) is tuple:
            args = [a for a in typing.get_args(hint) if a is not Ellipsis]
            if args and dataclasses.is_dataclass(args[0]):  # its first element stands for all
                out.append((f"{path}[0]", True))
                out += dataclass_tables(args[0], f"{path}[0].")
    return out


def file_tables(data: dict, prefix: str = "") -> list[str]:
    """Dotted paths of every table (arrays of tables: each element) of a parsed TOML file."""
    out = []
    for key, value in data.items():
        path = f"{prefix}{key}"
        if isinstance(value, dict):
            out += [path] + file_tables(value, f"{path}.")
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            for i, v in enumerate(value):
                out += [f"{path}[{i}]"] + file_tables(v, f"{path}[{i}].")
    return out


def table_at(data: dict, path: str) -> dict:
    node = data
    for part in path.split(".") if path else ():
        if part.endswith("]"):
            name, index = part[:-1].split("[")
            node = node[name][int(index)]
        else:
            node = node.setdefault(part, {})
    return node


def scenario_with_every_table() -> dict:
    """The standard scenario's file plus one valid override in every settings table."""
    data = load_toml(SCENARIO_DIR / "standard.toml")
    data["controller"]["settings"] = {
        name: {} for name, _ in dataclass_tables(ControllerSettings)}
    data["controller"]["settings"]["mpc"]["prediction_steps"] = 60
    data.setdefault("pose_sensor", {"rate_hz": 200.0})
    data.setdefault("arm", {"description": str(DEFAULT_DESCRIPTION)})
    data.setdefault("sensor", {"model": "ideal"})
    data.setdefault("drone", {"model": "prescribed", "gusts": {"sigma_m_s": 0.0}})
    return data


SCENARIO_TABLES = sorted({SCENARIO_SCALARS_TABLE, "arm"} | {  # [arm] holds a path, not a dataclass
    p for p, _ in dataclass_tables(Scenario) if not p.startswith("controller.settings")})
SETTINGS_TABLES = ["controller.settings"] + [
    f"controller.settings.{p}" for p, _ in dataclass_tables(ControllerSettings)]


def load_patched(monkeypatch, module, data, loader):
    monkeypatch.setattr(module, "load_toml", lambda path: data)
    return loader()


def test_the_scenario_file_has_every_dataclass_table():
    """Every table the Scenario dataclasses define is present in the file the test mutates."""
    present = set(file_tables(scenario_with_every_table())) | {""}
    for path in SCENARIO_TABLES + SETTINGS_TABLES:
        assert path in present, path


@pytest.mark.parametrize("table", [""] + SCENARIO_TABLES)
def test_unknown_scenario_key_is_named(monkeypatch, table):
    """An unknown key at the top level or in any scenario table → ConfigError naming it."""
    data = scenario_with_every_table()
    table_at(data, table)[BOGUS] = 1.0 if table else {"x": 1}
    with pytest.raises(ConfigError) as err:
        load_patched(monkeypatch, scenario_module, data,
                     lambda: scenario_module.load_scenario(SCENARIO_DIR / "standard.toml"))
    assert err.value.field == (f"{table}.{BOGUS}" if table else BOGUS)


@pytest.mark.parametrize("table", SETTINGS_TABLES)
def test_unknown_controller_setting_is_named(monkeypatch, table):
    """An unknown key in [controller.settings] or any of its tables → ConfigError naming it
    (when the settings are applied)."""
    data = scenario_with_every_table()
    table_at(data, table)[BOGUS] = 1.0
    scenario = load_patched(monkeypatch, scenario_module, data,
                            lambda: scenario_module.load_scenario(SCENARIO_DIR / "standard.toml"))
    with pytest.raises(ConfigError) as err:
        controller_settings(scenario, load_arm())
    assert err.value.field == f"{table}.{BOGUS}"


FILE_FORMATS = {
    "arm": (description_module, load_toml(load_arm().description.source),
            lambda: description_module.load_arm_description(load_arm().description.source)),
    "motors": (motors_module, load_toml(DEFAULT_MOTORS),
               lambda: motors_module.load_motors(DEFAULT_MOTORS)),
}


@pytest.mark.parametrize("fmt,table", [(fmt, t) for fmt, (_, data, _) in FILE_FORMATS.items()
                                       for t in [""] + file_tables(data)])
def test_unknown_key_of_a_file_format_is_named(monkeypatch, fmt, table):
    """An unknown key at the top level or in any table of the arm description or the motors
    file → ConfigError naming it."""
    module, data, loader = FILE_FORMATS[fmt]
    data = copy.deepcopy(data)
    table_at(data, table)[BOGUS] = 1.0 if table else {"x": 1}
    with pytest.raises(ConfigError) as err:
        load_patched(monkeypatch, module, data, loader)
    assert err.value.field == (f"{table}.{BOGUS}" if table else BOGUS)
