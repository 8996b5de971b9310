"""The tests' TOML editor: a file changed by key path is the file with exactly that key changed,
and a key path that is not in the file is an error, never a silently unchanged file."""

from __future__ import annotations

import tomllib

import pytest

from ama_pin.core.resources import DEFAULT_DESCRIPTION, DEFAULT_MOTORS, SCENARIO_DIR
from tests.toml_edit import KeyPathError, edited_toml


def _read(path) -> dict:
    with open(path, "rb") as fh:
        return tomllib.load(fh)


@pytest.mark.parametrize("source", [DEFAULT_DESCRIPTION, DEFAULT_MOTORS,
                                    SCENARIO_DIR / "standard.toml"])
def test_no_edit_gives_the_file_back_as_data(tmp_path, source):
    """Without edits the written file reads (tomllib) as the source does: nothing lost."""
    assert _read(edited_toml(source, {}, tmp_path / "copy.toml")) == _read(source)


def test_an_edit_changes_that_key_and_no_other(tmp_path):
    """The forearm's mass (a table of [[bodies]] picked by name), one entry of a kinematics row
    and a removal: the written data is the source's with those three changes, made here by hand."""
    path = edited_toml(DEFAULT_DESCRIPTION, {"bodies.forearm_tube.mass_kg": 0.40,
                                             "kinematics.table.2.1": 0.40,
                                             "arm.gravity_m_s2": None}, tmp_path / "arm.toml")
    expected = _read(DEFAULT_DESCRIPTION)
    assert expected["bodies"][5]["name"] == "forearm_tube"
    expected["bodies"][5]["mass_kg"] = 0.40
    expected["kinematics"]["table"][2][1] = 0.40
    del expected["arm"]["gravity_m_s2"]
    assert _read(path) == expected


def test_added_keys_make_their_tables_and_append_to_arrays(tmp_path):
    """``added``: a key in a new table, a new key in a table, and a table appended to [[bodies]]."""
    part = {"name": "part", "link": 3, "shape": "sphere", "mass_kg": 0.1,
            "center_m": [0.0, 0.0, 0.0], "radius_m": 0.01}
    path = edited_toml(DEFAULT_DESCRIPTION, {}, tmp_path / "arm.toml",
                       added={"extras.notes.foo": 1, "arm.colour": "red", "bodies.9": part})
    expected = _read(DEFAULT_DESCRIPTION)
    expected["extras"] = {"notes": {"foo": 1}}
    expected["arm"]["colour"] = "red"
    expected["bodies"].append(part)
    assert _read(path) == expected


@pytest.mark.parametrize("edits", [
    {"arm.gravity": 9.81},                    # a renamed key
    {"plant.payload_kg": 0.5},                # a table the file does not have
    {"arm.gravity_m_s2.x": 1.0},              # through a value
    {"kinematics.table.6.0": 0.0},            # a row past the end
    {"bodies.forearm.mass_kg": 0.4},          # no body of that name
    {"bodies.9.mass_kg": 0.4},                # a body past the end
    {"arm.colour": None},                     # removing what is not there
])
def test_an_edit_of_a_key_path_not_in_the_file_is_an_error(tmp_path, edits):
    """A key path of ``edits`` that the file does not have raises KeyPathError naming it; no
    file is written."""
    out = tmp_path / "arm.toml"
    with pytest.raises(KeyPathError, match=next(iter(edits)).replace(".", r"\.")):
        edited_toml(DEFAULT_DESCRIPTION, edits, out)
    assert not out.exists()


@pytest.mark.parametrize("added", [{"arm.gravity_m_s2": 1.0}, {"bodies.0": {}}, {"bodies.10": {}}])
def test_adding_a_key_the_file_has_is_an_error(tmp_path, added):
    """``added`` of a key already there (or not at the end of an array) raises KeyPathError."""
    with pytest.raises(KeyPathError, match=next(iter(added)).replace(".", r"\.")):
        edited_toml(DEFAULT_DESCRIPTION, {}, tmp_path / "arm.toml", added=added)


def test_a_scenario_is_named_or_given_as_a_path(tmp_path):
    """A built-in scenario's name reads the packaged file of that name."""
    by_name = edited_toml("world", {"reference.duration_s": 1.0}, tmp_path / "a.toml")
    by_path = edited_toml(SCENARIO_DIR / "world.toml", {"reference.duration_s": 1.0},
                          tmp_path / "b.toml")
    assert _read(by_name) == _read(by_path) != _read(SCENARIO_DIR / "world.toml")
