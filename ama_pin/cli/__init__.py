"""The ``ama`` command line.

Each subcommand lives in its own module of this package and exposes
``register(subparsers) -> None``, which adds its parser and sets ``func`` to a callable
``func(args) -> int``. The table :data:`~ama_pin.cli._commands.COMMANDS` names them; only the
module of the command being run is imported (``ama --help`` imports none), so a command's heavy
imports stay at the top of its own module.

Exit status: 0 success, 2 bad input (:class:`~ama_pin.core.errors.ConfigError`), 1 a run that
failed or was stopped for safety (:class:`~ama_pin.core.errors.RunFailed`), 130 interrupted.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

from ama_pin import __version__
from ama_pin.cli._commands import COMMANDS
from ama_pin.cli._errors import cli_message
from ama_pin.core.errors import ConfigError, RunFailed, RunInterrupted
from ama_pin.core.interrupts import INTERRUPT_EXIT_STATUS, sigterm_as_interrupt

__all__ = ["main", "build_parser"]


class _Parser(argparse.ArgumentParser):
    """argparse that exits with status 2 and a one-line message naming the argument."""

    def error(self, message: str):  # noqa: D401 - argparse API
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser: every subcommand fully registered, or only ``command`` (the others listed
    by name and help, their modules not imported)."""
    parser = _Parser(
        prog="ama",
        description="Model-based trajectory tracking for an aerial manipulator arm "
        "(PUMA-560 positioning arm under a drone) on Pinocchio.",
    )
    parser.add_argument("--version", action="version", version=f"ama-pin {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, (module_name, help_text) in COMMANDS.items():
        if command is None or name == command:
            importlib.import_module(f"{__name__}.{module_name}").register(sub)
        else:
            sub.add_parser(name, help=help_text)
    return parser


def _command_of(argv: list[str]) -> str:
    """The subcommand named in ``argv`` ("" when none: then no module is imported)."""
    return next((a for a in argv if not a.startswith("-")), "")


class _StderrHandler(logging.Handler):
    """Library warnings on the terminal as ``ama: <message>`` (``sys.stderr`` looked up at each
    record, so an in-process caller that swaps it sees them)."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            sys.stderr.write(f"ama: {self.format(record)}\n")
        except Exception:  # noqa: BLE001 - logging's contract: report, never raise
            self.handleError(record)


def _configure_logging() -> None:
    """WARNING and above from the ``ama_pin`` loggers go to stderr (once per process)."""
    logger = logging.getLogger("ama_pin")
    if any(isinstance(h, _StderrHandler) for h in logger.handlers):
        return
    logger.addHandler(_StderrHandler(logging.WARNING))
    if logger.getEffectiveLevel() > logging.WARNING:
        logger.setLevel(logging.WARNING)


def main(argv: list[str] | None = None) -> int:
    """Run the ``ama`` command line; returns the exit status (callable in-process).

    SIGINT and SIGTERM raise KeyboardInterrupt from the first line on (the handlers are put back
    on return): an interrupt while the command's modules load, or in any phase, is exit status
    130 with one line on stderr."""
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        with sigterm_as_interrupt():  # a signal even while it installs lands in the except
            return _main(argv)
    except KeyboardInterrupt:
        print(" ".join(filter(None, ("ama", _command_of(argv)))) + ": interrupted",
              file=sys.stderr)
        return INTERRUPT_EXIT_STATUS


def _main(argv: list[str]) -> int:
    _configure_logging()
    parser = build_parser(_command_of(argv))
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: --help (0) or a bad argument (2)
        return int(exc.code or 0)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        print(f"ama {args.command}: error: {cli_message(exc)}", file=sys.stderr)
        return 2
    except RunInterrupted as exc:
        print(f"ama {args.command}: {exc}", file=sys.stderr)
        return INTERRUPT_EXIT_STATUS
    except RunFailed as exc:
        print(f"ama {args.command}: run failed: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
