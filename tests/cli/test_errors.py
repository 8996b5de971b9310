"""The library speaks its own names; the command line says them as flags."""

from __future__ import annotations

import ast
import re
from pathlib import Path

from ama_pin.cli._errors import cli_message
from ama_pin.core.errors import ConfigError, MissingLearnedPart

PACKAGE = Path(__file__).resolve().parents[2] / "ama_pin"
FLAG = re.compile(r"(?<![\w-])--[a-z][a-z-]*")


def _raised_strings(path: Path):
    """(line, text) of every string constant inside a ``raise`` statement of ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Raise) and node.exc is not None:
            for inner in ast.walk(node.exc):
                if isinstance(inner, ast.Constant) and isinstance(inner.value, str):
                    yield inner.lineno, inner.value


def test_no_library_error_outside_cli_names_a_flag():
    """No exception raised outside ``ama_pin/cli`` carries a ``--flag`` in its text."""
    bad = [f"{p.relative_to(PACKAGE)}:{line}: {text!r}"
           for p in sorted(PACKAGE.rglob("*.py")) if "cli" not in p.relative_to(PACKAGE).parts
           for line, text in _raised_strings(p) if FLAG.search(text)]
    assert not bad, "\n".join(bad)


def test_argument_names_become_flags():
    """The field and ``name=value`` in the message are said as ``--flag value``."""
    exc = ConfigError("out", "the shipped weights are read-only; pass out=/tmp/w.npz, or "
                      "emulate=True with interface='virtual'", "argument")
    assert cli_message(exc) == ("argument: --out: the shipped weights are read-only; pass "
                                "--out /tmp/w.npz, or --emulate with --interface virtual")
    setting = ConfigError("controller.model", "expected one of: nominal, full", "scenario.toml")
    assert cli_message(setting) == str(setting)  # a setting keeps its name


def test_a_missing_learned_part_names_the_command_that_trains_it():
    """IK networks and a compensator: ``ama train-ik`` / ``ama train-comp`` with their files."""
    ik = MissingLearnedPart("ik", "no IK networks", "call train_and_store_ik", description="a.toml")
    assert cli_message(ik) == ("cache: ik: no IK networks: run `ama train-ik --description "
                               "a.toml` (or drop --no-train)")
    comp = MissingLearnedPart("compensator", "none", "call train_compensator",
                              scenario="s.toml", description="b.toml")
    assert "run `ama train-comp --scenario s.toml --description b.toml`" in cli_message(comp)
    own = MissingLearnedPart("compensator", "none", "x", scenario="standard")
    assert "`ama train-comp --scenario standard`" in cli_message(own)
