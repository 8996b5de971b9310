"""Strict TOML reading (ama_pin.core.config): typed getters, unknown keys, errors naming the field;
the writer's text reads back (tomllib) as the data it was given."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest

from ama_pin.core.config import Fields, check_number, check_vector, load_toml, toml_text
from ama_pin.core.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
TOML_FILES = sorted([*(ROOT / "ama_pin" / "data").rglob("*.toml"),
                     *(ROOT / "docs" / "examples").glob("*.toml"),
                     *(ROOT / "tests" / "model" / "data").glob("*.toml")])


def _error(fn) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        fn()
    return info.value


def test_typed_getters_return_values_and_defaults():
    """str/float/int/bool/vector/matrix return typed values; defaults apply only when missing."""
    table = {"s": "a", "x": 2, "n": 3, "b": True, "v": [1, 2.5], "m": [[1, 2], [3, 4]]}
    with Fields(table, "t") as f:
        assert f.str("s", choices=("a", "b")) == "a"
        assert f.float("x") == 2.0 and isinstance(f.float("x"), float)
        assert f.int("n", minimum=1) == 3 and f.bool("b") is True
        assert f.vector("v", 2) == (1.0, 2.5) and f.matrix("m", 2) == ((1.0, 2.0), (3.0, 4.0))
        assert f.float("missing", 1.5) == 1.5 and f.vector("none", 2, (0.0, 1.0)) == (0.0, 1.0)


def test_unknown_key_is_reported_with_its_dotted_path():
    """check_unknown: a key never read → ConfigError 't.extra'; has() marks a key as known."""
    fields = Fields({"a": 1, "extra": 2, "opt": 3}, "t")
    fields.int("a")
    assert fields.has("opt")
    assert _error(fields.check_unknown).field == "t.extra"


def test_unknown_key_in_with_block():
    """The context manager checks unknown keys when the block ends without an error."""
    def read():
        with Fields({"a": 1, "b": 2}, "top", "f.toml") as f:
            f.int("a")
    err = _error(read)
    assert err.field == "top.b" and err.source == "f.toml" and "expected one of: a" in str(err)


@pytest.mark.parametrize("table, getter, field", [
    ({}, lambda f: f.float("x"), "t.x"),
    ({"x": "1"}, lambda f: f.float("x"), "t.x"),
    ({"x": True}, lambda f: f.float("x"), "t.x"),
    ({"x": math.inf}, lambda f: f.float("x"), "t.x"),
    ({"x": -1.0}, lambda f: f.float("x", positive=True), "t.x"),
    ({"x": 1.5}, lambda f: f.int("x"), "t.x"),
    ({"x": 0}, lambda f: f.int("x", minimum=1), "t.x"),
    ({"x": "c"}, lambda f: f.str("x", choices=("a", "b")), "t.x"),
    ({"x": 1}, lambda f: f.bool("x"), "t.x"),
    ({"x": [1, 2]}, lambda f: f.vector("x", 3), "t.x"),
    ({"x": [1, math.nan]}, lambda f: f.vector("x"), "t.x[1]"),
    ({"x": [[1, 2], [3]]}, lambda f: f.matrix("x", 2), "t.x[1]"),
    ({"x": []}, lambda f: f.matrix("x", 2), "t.x"),
    ({"x": [1]}, lambda f: f.tables("x"), "t.x"),
    ({"x": 3}, lambda f: f.sub("x"), "t.x"),
])
def test_bad_values_name_the_field(table, getter, field):
    """Missing, wrong type, non-finite, out of range, wrong length → ConfigError naming the field."""
    assert _error(lambda: getter(Fields(table, "t"))).field == field


def test_sub_tables_get_dotted_prefixes():
    """Nested tables report 'outer.inner.key'."""
    def read():
        with Fields({"inner": {"k": "x"}}, "outer") as f:
            with f.sub("inner") as g:
                g.float("k")
    assert _error(read).field == "outer.inner.k"


def test_check_number_and_vector():
    """check_number rejects bools and nan; check_vector checks each entry and the length."""
    assert check_number(3, "f") == 3.0
    assert _error(lambda: check_number(False, "f")).field == "f"
    assert _error(lambda: check_number(float("nan"), "f")).field == "f"
    assert check_vector([1, 2], "v", length=2) == (1.0, 2.0)
    assert _error(lambda: check_vector([1, -2], "v", nonnegative=True)).field == "v[1]"


def test_load_toml_errors(tmp_path):
    """A missing file and a syntax error are ConfigErrors on field 'file' with the path."""
    err = _error(lambda: load_toml(tmp_path / "nope.toml"))
    assert err.field == "file" and "nope.toml" in str(err)
    bad = tmp_path / "bad.toml"
    bad.write_text("x = [1,\n", encoding="utf-8")
    assert _error(lambda: load_toml(bad)).field == "file"
    good = tmp_path / "good.toml"
    good.write_text("[a]\nb = 1\n", encoding="utf-8")
    assert load_toml(good) == {"a": {"b": 1}}


def test_numpy_scalars_are_numbers_but_bools_are_not():
    """check_number accepts numpy ints/floats (API callers), rejects Python and numpy bools."""
    import numpy as np

    assert check_number(np.int64(3), "f") == 3.0 and check_number(np.float32(0.5), "f") == 0.5
    assert _error(lambda: check_number(np.True_, "f")).field == "f"


SRC = "f.toml"


@pytest.mark.parametrize("table, getter, text", [
    ({}, lambda f: f.float("x"), "t.x: missing (expected a number)"),
    ({}, lambda f: f.str("x"), "t.x: missing (expected a string)"),
    ({}, lambda f: f.str("x", choices=("a", "b")), "t.x: missing (expected one of a, b)"),
    ({}, lambda f: f.int("x"), "t.x: missing (expected an integer)"),
    ({}, lambda f: f.bool("x"), "t.x: missing (expected true or false)"),
    ({}, lambda f: f.vector("x", 3), "t.x: missing (expected a list of 3 numbers)"),
    ({}, lambda f: f.vector("x"), "t.x: missing (expected a list of N numbers)"),
    ({}, lambda f: f.matrix("x", 2), "t.x: missing (expected a list of rows of 2 numbers)"),
    ({}, lambda f: f.tables("x"), "t.x: missing (expected an array of tables)"),
    ({"x": 1}, lambda f: f.str("x"), "t.x: expected a string, got 1"),
    ({"x": "c"}, lambda f: f.str("x", choices=("a", "b")), "t.x: expected one of a, b, got 'c'"),
    ({"x": "1"}, lambda f: f.float("x"), "t.x: expected a number, got '1'"),
    ({"x": True}, lambda f: f.float("x"), "t.x: expected a number, got True"),
    ({"x": math.inf}, lambda f: f.float("x"), "t.x: expected a finite number, got inf"),
    ({"x": 0.0}, lambda f: f.float("x", positive=True), "t.x: expected a number > 0, got 0.0"),
    ({"x": -1.0}, lambda f: f.float("x", nonnegative=True), "t.x: expected a number ≥ 0, got -1.0"),
    ({"x": 1.5}, lambda f: f.int("x"), "t.x: expected an integer, got 1.5"),
    ({"x": True}, lambda f: f.int("x"), "t.x: expected an integer, got True"),
    ({"x": 0}, lambda f: f.int("x", minimum=1), "t.x: expected an integer ≥ 1, got 0"),
    ({"x": 1}, lambda f: f.bool("x"), "t.x: expected true or false, got 1"),
    ({"x": 3}, lambda f: f.vector("x", 2), "t.x: expected a list of 2 numbers, got 3"),
    ({"x": [1, 2]}, lambda f: f.vector("x", 3), "t.x: expected 3 numbers, got 2"),
    ({"x": [1, -2]}, lambda f: f.vector("x", 2, positive=True), "t.x[1]: expected a number > 0, got -2.0"),
    ({"x": [1, -2]}, lambda f: f.vector("x", nonnegative=True), "t.x[1]: expected a number ≥ 0, got -2.0"),
    ({"x": []}, lambda f: f.matrix("x", 2), "t.x: expected a non-empty list of rows, got []"),
    ({"x": [[1, 2]]}, lambda f: f.matrix("x", 2, rows=2), "t.x: expected 2 rows, got 1"),
    ({"x": [[1, 2], [3]]}, lambda f: f.matrix("x", 2), "t.x[1]: expected 2 numbers, got 1"),
    ({"x": [1]}, lambda f: f.tables("x"), "t.x: expected an array of tables ([[...]])"),
    ({"x": {"a": 1}}, lambda f: f.tables("x"), "t.x: expected an array of tables ([[...]])"),
    ({"x": 3}, lambda f: f.sub("x"), "t.x: expected a table, got int"),
])
def test_error_text_names_source_field_expected_and_found(table, getter, text):
    """The whole message: the file, the dotted field, what was expected and what was found."""
    err = _error(lambda: getter(Fields(table, "t", SRC)))
    assert str(err) == f"{SRC}: {text}" and err.source == SRC


def test_defaults_only_when_missing_and_sub_tables_keep_the_source():
    """Every getter returns its default for a missing key (and the value when present); a sub
    table, a missing optional sub table and the top level report the file."""
    with Fields({"s": "v", "inner": {"k": 1}}, "", SRC) as f:
        assert f.str("s", "d") == "v" and f.str("none", "d") == "d"
        assert f.str("c", "a", choices=("a", "b")) == "a"
        assert f.int("i", 7) == 7 and f.bool("b", False) is False
        assert f.tables("arr", []) == [] and f.raw("r", None) is None
        with f.sub("inner") as g:
            assert (g.prefix, g.source, g.int("k")) == ("inner", SRC, 1)
        with f.sub("absent", {}) as h:
            assert h.table == {} and h.prefix == "absent"
    assert Fields({}, "").source is None
    err = _error(lambda: Fields([1], "", SRC))
    assert str(err) == f"{SRC}: file: expected a table, got list"
    err = _error(lambda: Fields({"a": 1, "b": 2}, "t", SRC).check_unknown())
    assert str(err) == f"{SRC}: t.a: unknown key (expected one of: )"
    fields = Fields({"a": 1, "z": 2}, "t", SRC)
    fields.int("a"), fields.has("b")
    assert str(_error(fields.check_unknown)) == f"{SRC}: t.z: unknown key (expected one of: a, b)"


def test_check_functions_and_load_toml_messages(tmp_path):
    """check_number / check_vector messages with their source; load_toml names the path."""
    assert str(_error(lambda: check_number("3", "f", SRC))) == f"{SRC}: f: expected a number, got '3'"
    assert str(_error(lambda: check_vector((1,), "v", SRC, 2))) == f"{SRC}: v: expected 2 numbers, got 1"
    assert check_vector((1, 2), "v", positive=True) == (1.0, 2.0)
    assert check_number(0.0, "f", nonnegative=True) == 0.0
    missing = tmp_path / "nope.toml"
    assert str(_error(lambda: load_toml(missing))) == f"{missing}: file: no such file: {missing}"
    bad = tmp_path / "bad.toml"
    bad.write_text("x = [1,\n", encoding="utf-8")
    err = _error(lambda: load_toml(bad))
    assert err.source == str(bad) and str(err).startswith(f"{bad}: file: not valid TOML (")


def test_remaining_defaults_and_messages():
    """raw() without 'expected' says "a value"; a required sub table that is missing is an error
    (not an empty table); numbers may be negative unless asked; a non-list vector without a
    length says N."""
    assert str(_error(lambda: Fields({}, "t", SRC).raw("x"))) == f"{SRC}: t.x: missing (expected a value)"
    assert str(_error(lambda: Fields({}, "t", SRC).sub("x"))) == f"{SRC}: t.x: missing (expected a table)"
    assert Fields({"x": -1.5}, "t").float("x") == -1.5 and check_number(-2, "f") == -2.0
    assert str(_error(lambda: Fields({"x": 3}, "t", SRC).vector("x"))) == \
        f"{SRC}: t.x: expected a list of N numbers, got 3"


@pytest.mark.parametrize("path", TOML_FILES, ids=lambda p: p.name)
def test_toml_text_of_every_shipped_file_reads_back_as_its_data(path):
    """Arm descriptions, motors files, scenarios (tables, arrays of tables, nested arrays, hex
    integers, empty arrays): tomllib reads the written text as the data it came from."""
    data = load_toml(path)
    assert tomllib.loads(toml_text(data)) == data


def test_toml_text_quotes_what_a_bare_key_or_a_plain_string_cannot_hold():
    """Keys with dots or spaces, strings with quotes, backslashes and newlines, ±inf, nested
    tables in arrays of tables and bools read back unchanged; nan reads back as nan."""
    data = {"a.b": 1, "with space": 'say "hi"\\ C:\\dir\nnext', "x": -math.inf,
            "t": {"deep": {"flag": True, "rows": [[1, 2.5], []]}},
            "items": [{"name": "one", "sub": {"k": False}}, {"name": "two"}]}
    assert tomllib.loads(toml_text(data)) == data
    assert math.isnan(tomllib.loads(toml_text({"v": math.nan}))["v"])


def test_toml_text_refuses_a_value_toml_cannot_hold_naming_its_key():
    """None (or an object) under t.k → ConfigError naming t.k."""
    assert _error(lambda: toml_text({"t": {"k": None}})).field == "t.k"
    assert _error(lambda: toml_text({"t": {"k": [1, object()]}})).field == "t.k"
