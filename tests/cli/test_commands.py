"""The subcommand table: every command module is listed, and ``ama`` imports only the module of
the command it runs."""

import json
import pkgutil
import subprocess
import sys

import ama_pin.cli as cli
from ama_pin.cli._commands import COMMANDS


def test_every_command_module_is_in_the_table_and_back():
    """Each non-underscore module of ama_pin.cli is a COMMANDS entry, and each entry a module."""
    modules = {m.name for m in pkgutil.iter_modules(cli.__path__) if not m.name.startswith("_")}
    assert modules == {module for module, _ in COMMANDS.values()}


def test_full_parser_registers_every_command_with_the_table_help():
    """With every module imported, each subparser carries the table's help text."""
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    helps = {c.dest: c.help for c in sub._choices_actions}
    assert helps == {name: text for name, (_, text) in COMMANDS.items()}


def _loaded_cli_modules(*argv: str) -> set[str]:
    code = ("import sys, json\nfrom ama_pin.cli import main\n"
            "try:\n    main(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
            "print(json.dumps(sorted(m for m in sys.modules if m.startswith('ama_pin.cli.'))))")
    out = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True,
                         timeout=120).stdout.strip().splitlines()[-1]
    return set(json.loads(out))


def test_help_imports_no_command_and_a_command_imports_only_its_own():
    """`ama --help` loads no command module; `ama fk --help` loads cli.fk and no other."""
    commands = {f"ama_pin.cli.{module}" for module, _ in COMMANDS.values()}
    assert not (_loaded_cli_modules("--help") & commands)
    assert _loaded_cli_modules("fk", "--help") & commands == {"ama_pin.cli.fk"}


def test_help_names_every_built_in_scenario_and_controller(monkeypatch, capsys):
    """`ama run --help` (and train-comp, excite) name every scenario file the package ships and
    every controller of the factory: a scenario added to the folder shows without an edit."""
    from ama_pin.control.factory import CONTROLLERS
    from ama_pin.core.resources import SCENARIO_DIR

    shipped = sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))
    assert len(shipped) >= 6
    monkeypatch.setenv("COLUMNS", "400")  # argparse wraps at hyphens too ("full-" "model")
    for command in ("run", "train-comp", "excite"):
        assert cli.main([command, "--help"]) == 0
        text = " ".join(capsys.readouterr().out.split())  # argparse wraps lines
        missing = [name for name in shipped if name not in text]
        assert not missing, (command, missing)
        if command == "run":
            assert all(c in text for c in CONTROLLERS)
