"""The live-viewer arguments of the run commands (``--viz``, ``--viz-wait``, ``--viz-close-after``,
``--realtime``),
built once for every command that runs the loop, and the viewer's lifetime around a run.

    add_live_arguments(parser)
    ...
    check_live_arguments(args)
    setup = assemble(..., realtime=args.realtime)  # --realtime on the simulator
    with live_viewer(args, setup, title) as live:  # None without --viz
        if live: live.wait_ready()                 # URLs printed before the loop starts
        result = run_episode(setup, observer=live.observer if live else None)
        if live: live.finish(result.log)
        ...print the summary...
        if live: live.hold(args.viz_close_after)   # until Ctrl-C or the time is up
"""

from __future__ import annotations

from contextlib import contextmanager

from ama_pin.cli._common import finite_float
from ama_pin.core.errors import ConfigError
from ama_pin.viz.live import LiveViewer, setup_for_run

__all__ = ["add_live_arguments", "check_live_arguments", "live_viewer"]


def add_live_arguments(parser) -> None:
    """Add ``--viz``, ``--viz-close-after S`` and ``--realtime``."""
    parser.add_argument("--viz", action="store_true",
                        help="watch the run live: meshcat scene and live plots on 127.0.0.1, "
                        "opened before the loop starts; the viewer never delays the loop")
    parser.add_argument("--viz-close-after", type=finite_float("--viz-close-after"),
                        metavar="S", help="with --viz: close the viewer S seconds after the "
                        "run (default: it stays up until Ctrl-C)")
    parser.add_argument("--viz-wait", type=finite_float("--viz-wait"), default=0.0, metavar="S",
                        help="with --viz: wait up to S seconds for a browser to open the scene "
                        "before the loop starts (default: start at once)")
    parser.add_argument("--realtime", action="store_true",
                        help="--backend sim: pace the run to wall-clock time (default: as fast "
                        "as it goes; the CAN backend always runs at its control rate)")


def check_live_arguments(args) -> None:
    """Raise a ConfigError naming the argument for a combination that makes no sense."""
    for flag, value in (("--viz-close-after", args.viz_close_after),
                        ("--viz-wait", args.viz_wait or None)):
        if value is not None:
            if not args.viz:
                raise ConfigError(flag, "needs --viz", "argument")
            if value < 0:
                raise ConfigError(flag, f"expected S ≥ 0, got {value:g}", "argument")
    if args.realtime and getattr(args, "backend", "sim") != "sim":
        raise ConfigError("--realtime", "is for --backend sim (the CAN loop always runs at its "
                          "control rate)", "argument")


@contextmanager
def live_viewer(args, setup, title: str, *, draw_path: bool = True):
    """The live viewer with ``--viz`` (started now, closed when the block ends on any path),
    else None; it shows the resolved run ``setup`` (a :class:`~ama_pin.experiment.setup.RunSetup`;
    ``draw_path``: draw the scenario's path, not for an excitation)."""
    if not args.viz:
        yield None
        return
    viewer = LiveViewer(setup_for_run(setup, title=title, wait_for_browser_s=args.viz_wait,
                                      draw_path=draw_path))
    with viewer:
        yield viewer
