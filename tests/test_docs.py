"""The docs cannot go stale unnoticed: every code path, module, relative link and ``ama …``
command named in README.md and docs/*.md resolves against the repository as it is.

Paths are resolved generically (by their tail, against every file of the repository), so the
test keeps working when modules move; a doc that names a moved module fails until it is fixed.
"""

from __future__ import annotations

import fnmatch
import importlib
import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
_SKIP_DIRS = {".git", "mutants", "out", "__pycache__", ".pytest_cache", "node_modules"}
_REPO_DIRS = ("ama_pin/", "apps/", "tests/", "docs/", "urdf/", ".ci/")

_CODE_SPAN = re.compile(r"`([^`\n]+)`")
_FENCE = re.compile(r"^```[^\n]*\n(.*?)^```", re.S | re.M)
_LINK = re.compile(r"\]\(([^)\s]+)\)")
_PY_PATH = re.compile(r"(?<![\w./-])((?:[\w.-]+/)*[\w-]+\.py)\b")
_DOTTED = re.compile(r"(?<![\w./-])((?:ama_pin|apps)(?:\.\w+)+)")


def _repo_files() -> list[str]:
    files = []
    for path in ROOT.rglob("*"):
        rel = path.relative_to(ROOT)
        if path.is_file() and not _SKIP_DIRS & set(rel.parts):
            files.append(rel.as_posix())
    return files


FILES = _repo_files()
SOURCE = "\n".join((ROOT / f).read_text(encoding="utf-8") for f in FILES
                   if f.startswith("ama_pin/") and f.endswith(".py"))


def _text(page: Path) -> str:
    return page.read_text(encoding="utf-8")


def _code_texts(text: str) -> list[str]:
    """Inline code spans and fenced blocks (where code names live)."""
    return _CODE_SPAN.findall(_FENCE.sub("", text)) + _FENCE.findall(text)


def _resolves_as_file(name: str) -> bool:
    """A repository file is ``name`` or ends with ``/name`` (the package prefix may be left out:
    ``experiment/metrics.py`` is ``ama_pin/experiment/metrics.py``)."""
    name = name[2:] if name.startswith("./") else name
    if "*" in name:  # a glob: some file matches it
        return any(fnmatch.fnmatch(f, name) or fnmatch.fnmatch(f, "*/" + name) for f in FILES)
    return any(f == name or f.endswith("/" + name) for f in FILES)


def _resolves_as_module(dotted: str) -> bool:
    """``dotted`` is a module, an attribute chain on the longest module prefix of it, or a name
    the package itself spells as a string (a log schema such as ``ama_pin.JointState``)."""
    if f'"{dotted}"' in SOURCE:
        return True
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        name = ".".join(parts[:cut])
        try:
            spec = importlib.util.find_spec(name)
        except (ImportError, ValueError):
            spec = None
        if spec is None:
            continue
        obj = importlib.import_module(name)
        for attr in parts[cut:]:
            if not hasattr(obj, attr):
                return False
            obj = getattr(obj, attr)
        return True
    return False


def _named_paths(text: str) -> set[str]:
    found = set()
    for code in _code_texts(text):
        found.update(_PY_PATH.findall(code))
        found.update(tok.rstrip(".,;:)") for tok in re.split(r"[\s`'\"(),]+", code)
                     if tok.startswith(_REPO_DIRS) and "<" not in tok and "{" not in tok
                     and "…" not in tok)
    return found


def _missing_paths(page: Path) -> list[str]:
    return sorted(p for p in _named_paths(_text(page)) if not _resolves_as_file(p.split("::")[0].rstrip("/"))
                  and not (ROOT / p).exists())


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_code_path_named_exists(page):
    """Each ``*.py`` path and each path under a repository folder, in code spans and blocks."""
    assert _missing_paths(page) == []


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_module_named_imports(page):
    """Each dotted ``ama_pin.…`` / ``apps.…`` name is a module or an attribute of one."""
    names = {m.rstrip(".") for code in _code_texts(_text(page)) for m in _DOTTED.findall(code)}
    assert sorted(n for n in names if not _resolves_as_module(n)) == []


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_relative_link_exists(page):
    """Each relative Markdown link points at a file or folder (anchors and URLs left out)."""
    missing = []
    for target in _LINK.findall(_text(page)):
        if "://" in target or target.startswith(("#", "mailto:")):
            continue
        path = (page.parent / target.split("#", 1)[0]).resolve()
        if not path.exists():
            missing.append(target)
    assert missing == []


# --- ama commands ------------------------------------------------------------------------

def _subparsers(parser):
    for action in parser._actions:
        if action.choices and isinstance(action.choices, dict):
            return action.choices
    return {}


def _command_strings(text: str) -> list[str]:
    """``ama …`` in code spans, and the lines of fenced blocks that start with ``ama``."""
    found = [c for c in _CODE_SPAN.findall(_FENCE.sub("", text)) if c.startswith("ama ")]
    for block in _FENCE.findall(text):
        for line in block.splitlines():
            line = line.split(" #", 1)[0].strip()
            for part in re.split(r"&&|;|\|\|", line):
                part = part.strip()
                if part.startswith("ama "):
                    found.append(part)
    return found


_PARSERS: dict = {}


def _parser_of(name: str):
    """The top-level parser with command ``name`` fully registered (``build_parser`` imports
    only the module of the command named)."""
    from ama_pin.cli import build_parser

    if name not in _PARSERS:
        _PARSERS[name] = build_parser(name)
    return _PARSERS[name]


def _check_command(command: str) -> list[str]:
    """What of ``command`` the parser does not know: subcommands (``a / b`` and ``a|b`` list
    alternatives) and ``--options`` (placeholders such as ``Q1`` or ``FILE`` are not checked)."""
    tokens = command.split()[1:]
    if "/" in tokens:  # `ama ik / train-ik / singular`: several commands
        return [p for t in tokens if t != "/" for p in _check_command(f"ama {t}")]
    if not tokens or tokens[0].startswith("-") or tokens[0] in ("…", "..."):
        return []  # `ama …`: commands in general
    parser, words = _parser_of(tokens[0].split("|")[0]), ["ama"]
    while tokens and not tokens[0].startswith(("-", "[")) and _subparsers(parser):
        choices = _subparsers(parser)
        alternatives = tokens.pop(0).split("|")
        unknown = [a for a in alternatives if a not in choices]
        if unknown:
            return [f"{command!r}: {' '.join(words)} has no command {unknown[0]!r}"]
        if len(alternatives) > 1:
            return []
        words.append(alternatives[0])
        parser = choices[alternatives[0]]
    known = set(parser._option_string_actions)
    return [f"{command!r}: {' '.join(words)} has no option {flag}"
            for flag in (t.strip("[]").split("=", 1)[0] for t in tokens)
            if flag.startswith("--") and flag != "--" and flag not in known]


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_ama_command_named_parses(page):
    """Each ``ama …`` command named: its subcommands exist and each ``--option`` is one of its
    options."""
    problems = [p for c in _command_strings(_text(page)) for p in _check_command(c)]
    assert problems == []


def test_the_checks_can_fail():
    """A stale path, a missing module, an unknown command and an unknown option are caught."""
    assert not _resolves_as_file("ama_pin/loop.py") and not _resolves_as_file("control/controller.py")
    assert _resolves_as_file("core/errors.py") and _resolves_as_file("ama_pin/core/errors.py")
    assert _resolves_as_file("ama_pin/data/scenarios/*.toml")
    assert not _resolves_as_file("ama_pin/scenarios/*.toml")
    assert not _resolves_as_module("ama_pin.runs.no_such_module")
    assert not _resolves_as_module("ama_pin.core.errors.NoSuchError")
    assert _resolves_as_module("ama_pin.core.errors.ConfigError")
    assert _check_command("ama flyaway --fast")
    assert _check_command("ama run --no-such-flag")
    assert _check_command("ama can frobnicate")
    assert _check_command("ama cache list|path|purge")
    assert _check_command("ama run --scenario world --controller mpc --seed 0") == []
    assert _check_command("ama cache list|path|clear") == []
    assert _check_command("ama can set-id --joint N --esc-id 1…15 --yes [--store]") == []


def test_the_cache_keys_shown_are_those_of_the_example_files():
    """docs/your-arm.md's `ama cache list` shows the keys the example arm and path have now
    (a change to what a key hashes makes the page stale)."""
    from ama_pin.model.robot import load_arm
    from ama_pin.planning.ik.store import ik_key
    from ama_pin.experiment.scenario import load_scenario
    from ama_pin.experiment.setup import resolve_settings
    from ama_pin.experiment.compensators import compensator_key

    examples = ROOT / "docs" / "examples"
    arm = load_arm(examples / "my_arm.toml")
    scenario = load_scenario(examples / "my_path.toml")
    page = _text(ROOT / "docs" / "your-arm.md")
    for key in (ik_key(arm.description),
                compensator_key(scenario, arm, resolve_settings(scenario, arm))):
        assert f"{key.stem}.npz" in page, key.stem


MACHINE_PATH = re.compile(r'"/[^"\s]*/ama_pin/')
"""An absolute path into a checkout of the package, as a JSON string: a folder of the machine
that wrote a published result."""


@pytest.mark.parametrize("path", sorted((ROOT / "docs" / "results").glob("*.json")),
                         ids=lambda p: p.name)
def test_published_results_name_no_folder_of_the_machine(path):
    """The published results name the package's files relative to it, never as a folder of the
    machine that measured them (the bench's arm, for instance)."""
    assert not MACHINE_PATH.findall(path.read_text(encoding="utf-8"))


def test_the_bench_names_the_shipped_arm_relative_to_the_package():
    from ama_pin.cli.bench import _arm_name
    from ama_pin.core.resources import DEFAULT_DESCRIPTION

    assert _arm_name(str(DEFAULT_DESCRIPTION)) == "ama_pin/data/arm/ama_arm.toml"
    assert _arm_name("/home/user/my_arm.toml") == "/home/user/my_arm.toml"
    assert MACHINE_PATH.findall('"arm": "/work/x/ama_pin/data/arm/ama_arm.toml"')  # can fail
