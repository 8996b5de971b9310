"""``ama log show FILE``: summarise a run's MCAP log (what it holds, how the run ended)."""

from __future__ import annotations

from pathlib import Path

from ama_pin.cli._commands import command_help
from ama_pin.cli._common import add_json_flag, print_json
from ama_pin.core.errors import ConfigError
from ama_pin.records.mcap_log import summarise_mcap


def register(subparsers) -> None:
    """Add ``ama log show FILE [--json]``."""
    parser = subparsers.add_parser("log", help=command_help("log"),
                                   description="Read the MCAP log a run writes (run.mcap).")
    sub = parser.add_subparsers(dest="log_command", metavar="ACTION")
    show = sub.add_parser("show", help="summarise one log: topics, duration, status, reason, "
                          "metrics, CAN frames")
    show.add_argument("file", metavar="FILE", help="an MCAP log (e.g. out/run.mcap)")
    add_json_flag(show)
    show.set_defaults(func=run)
    parser.set_defaults(func=lambda args: (parser.print_help(), 2)[1])


def _mm(value) -> str:
    return "n/a" if value is None else f"{value * 1e3:.3f} mm"


def run(args) -> int:
    path = Path(args.file)
    if not path.is_file():
        raise ConfigError("FILE", f"no such file: {path}", "argument")
    try:
        summary = summarise_mcap(path)
    except Exception as exc:  # noqa: BLE001 - any reader error means: not a readable MCAP log
        raise ConfigError("FILE", f"{path} is not a readable MCAP log ({type(exc).__name__}: "
                          f"{exc})", "argument") from None
    if args.json:
        print_json(summary)
        return 0
    meta = summary["metadata"]
    print(f"{path}: {meta.get('scenario', '?')} · {meta.get('controller', '?')} · seed "
          f"{meta.get('seed', '?')} · {meta.get('backend', '?')}")
    print(f"  status     {summary['status']} ({summary['n_steps']} steps, "
          f"{summary['duration_s']:.3f} s of log)")
    print(f"  reason     {summary['reason']}")
    print(f"  Cartesian  RMS {_mm(summary['rms_cartesian_m'])}, max "
          f"{_mm(summary['max_cartesian_error_m'])}; faults {summary['faults']}")
    frames = summary["can_frames"]
    print(f"  CAN frames sent {frames['tx']}, refused {frames['tx-failed']}, received "
          f"{frames['rx']} ({frames['error_frames']} error frames)")
    for topic, count in sorted(summary["messages"].items()):
        print(f"  {topic:24s} {count} messages")
    return 0
