"""``ama run``: one closed-loop run — the standard scenario in simulation by default.

Writes into ``--out`` (default ``out/``): ``timeseries.npz`` and ``timeseries.csv``,
``metrics.json``, the log ``run.mcap`` (time series, CAN frames, stop reason;
``ama log show``), the figures (Figs. 10–13, 17) and the offline meshcat scene ``scene.html``.
The folder rules are :class:`ama_pin.records.outputs.RunOutputs`: checked before anything runs,
written into a temporary sibling and swapped in as a set; a failed or interrupted run still
leaves its metrics, time series and MCAP log up to the stop, marked ``"completed": false``.
The arm is ``--description``, else the scenario's ``[arm]``, else the default; missing learned
parts are trained on first use (``--no-train``: exit 2 naming the command instead).
With ``--viz`` the run is watched live (:mod:`ama_pin.viz.live`): the meshcat scene and the
plot page open before the loop starts, the summary prints when the run ends, and the viewer
stays up until Ctrl-C (or ``--viz-close-after S``).
Exit status: 0 done, 2 bad input, 1 the run failed, was stopped, or lost the path (last-second
RMS above 50 mm, :mod:`ama_pin.core.verdict`; the reason is printed), 130 interrupted (in any
phase).
"""

from __future__ import annotations

import sys
from dataclasses import replace

from ama_pin.cli._arm import description_arm, may_train
from ama_pin.cli._backend import backend_arg, plant_arg
from ama_pin.cli._commands import command_help
from ama_pin.cli._common import (add_arm_arguments, add_backend_arguments, add_json_flag,
                                 add_model_argument, add_scenario_argument, print_json)
from ama_pin.cli._live import add_live_arguments, check_live_arguments, live_viewer
from ama_pin.control.factory import CONTROLLERS
from ama_pin.control.kernels import KERNELS
from ama_pin.core.errors import ConfigError, RunFailed
from ama_pin.core.interrupts import sigterm_as_interrupt
from ama_pin.core.progress import progress
from ama_pin.core.verdict import LOST_LAST_1S_RMS_M, STATUS_LOST
from ama_pin.experiment.assemble import assemble
from ama_pin.experiment.episode import run_episode
from ama_pin.experiment.setup import scenario_arm
from ama_pin.records.outputs import RunOutputs
from ama_pin.experiment.scenario import PLANT_ENGINES, load_scenario
from ama_pin.viz.plots import write_run_figures
from ama_pin.viz.scene import export_run_html


def register(subparsers) -> None:
    """Add ``ama run``."""
    p = subparsers.add_parser(
        "run", help=command_help("run"),
        description="Track the scenario's wrist path with a controller on the simulated plant "
        "(or on CAN motors) and write time series, metrics, figures and an offline 3-D scene.")
    add_scenario_argument(p)
    p.add_argument("--controller", default="mpc+rbf", choices=CONTROLLERS)
    add_model_argument(p)
    p.add_argument("--seed", type=int, default=0, help="wind/sway phases and encoder noise")
    p.add_argument("--out", default="out", metavar="DIR", help="output folder (default: out/)")
    p.add_argument("--html", metavar="FILE", help="offline scene file (default: DIR/scene.html)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures and the scene")
    p.add_argument("--plant", choices=PLANT_ENGINES,
                   help="what integrates the simulated plant (default: the scenario's [plant] "
                   "engine, pinocchio)")
    p.add_argument("--kernel", choices=KERNELS,
                   help="control step: auto (compiled where it can run), python (the numpy "
                        "oracle) or compiled (default: the scenario's [controller.settings] "
                        "kernel, else auto)")
    p.add_argument("--tuned", action="store_true",
                   help="run with the controller's tuned settings of this arm and scenario "
                   "(`ama tune`; tuned now when none are stored, unless --no-train)")
    p.add_argument("--trials", type=int, default=None, metavar="N",
                   help="with --tuned: the tuning budget whose result to use (default: the "
                   "documented budget)")
    add_live_arguments(p)
    add_backend_arguments(p)
    add_arm_arguments(p, learned=True)
    add_json_flag(p)
    p.set_defaults(func=run)


def _frames(backend):
    """The CAN frames the backend sent and received (None on the simulator), for the log."""
    return None if backend is None else backend.frame_records()


def write_outputs(result, outputs: RunOutputs, figures: bool,
                  frames=None) -> tuple[dict, list[str]]:
    """Write time series, metrics, figures and scene into ``outputs``; returns (final paths by
    kind, notes). An interrupt in the figures or the scene marks the outputs incomplete."""
    with outputs.phase("data"):   # an interrupt held while they were written comes here
        paths = outputs.write_data(result, frames)
    if figures:
        with outputs.phase("figures"):
            print_phase("writing figures")
            paths["figures"] = [outputs.final(p) for p in
                                write_run_figures(result, outputs.staging)]
        with outputs.phase("scene"):
            print_phase("writing the 3-D scene")
            paths["scene_html"] = outputs.final(export_run_html(result, outputs.html_staging))
    return paths, []


def print_phase(text: str) -> None:
    """One line on stderr naming the phase that starts (tests and users see where it is)."""
    print(f"ama run: {text} …", file=sys.stderr, flush=True)


def _join(values, fmt: str, scale: float = 1.0) -> str:
    return ", ".join(format(v * scale, fmt) for v in values)


def _summary(m: dict, paths: dict, notes: list[str]) -> str:
    step = m["control_step_us"]
    lines = [f"{m['scenario']} · {m['controller']} · seed {m['seed']} · {m['backend']}: "
             f"{m['n_steps']} steps, {m['wall_s']:.2f} s wall",
             f"  Cartesian RMS      {m['rms_cartesian_m'] * 1e3:.3f} mm "
             f"(x/y/z {_join(m['rms_axis_m'], '.3f', 1e3)} mm)",
             f"  joint RMS          {_join(m['rms_joint_rad'], '.3g')} rad",
             f"  joint-velocity RMS {_join(m['rms_joint_vel_rad_s'], '.3g')} rad/s",
             f"  max |u|            {_join(m['max_abs_torque_nm'], '.3f')} N·m; "
             f"max |Δu| {_join(m['max_abs_torque_step_nm'], '.4f')} N·m",
             f"  violations {m['constraint_violations']} (own command), loop-clipped steps "
             f"{m['clipped_steps']}, QP failures {m['qp_failures']}",
             f"  limits active: |Δu| {m['slew_limited_step_fraction'] * 100:.1f} %, "
             f"|u| {m['torque_limited_step_fraction'] * 100:.1f} % of steps",
             f"  control step median {step['median']:.0f} µs, p99 {step['p99']:.0f} µs, "
             f"max {step['max']:.0f} µs"]
    for kind, path in paths.items():
        shown = path if not isinstance(path, list) else ", ".join(str(p) for p in path)
        lines.append(f"  {kind}: {shown}")
    nan_rows = m.get("nan_rows") or {}
    n_steps = m.get("n_steps", 0)
    absent = [k for k, v in nan_rows.items() if n_steps and v >= n_steps]
    partial = {k: v for k, v in nan_rows.items() if k not in absent}
    if partial:
        lines.append("  NaN in the log    " + ", ".join(f"{k} ({v} steps)"
                                                      for k, v in partial.items()))
    if absent:   # a channel this run has no source for (e.g. no drone-pose sensor)
        lines.append("  not measured      " + ", ".join(absent))
    lines += [f"  note: {n}" for n in notes]
    return "\n".join(lines)


def _tuned_parts(args, scenario) -> dict:
    """The settings (and compensator) of ``--tuned``; nothing without it."""
    if not args.tuned:
        if args.trials is not None:
            raise ConfigError("--trials", "only with --tuned", "argument")
        return {}
    from ama_pin.experiment.tuning import DEFAULT_TRIALS, tuned_run_parts  # off the default run
    return tuned_run_parts(scenario, args.controller, args.trials or DEFAULT_TRIALS,
                           arm=description_arm(args), train=may_train(args), quiet=args.json)


def run(args) -> int:
    """Run the scenario, write the outputs, print where they are (SIGTERM acts as Ctrl-C)."""
    with sigterm_as_interrupt():
        return _run(args)


def _run(args) -> int:
    scenario = load_scenario(args.scenario)
    if args.plant:
        scenario = replace(scenario, plant=replace(scenario.plant, engine=args.plant))
    if args.seed < 0:
        raise ConfigError("--seed", f"expected a seed ≥ 0, got {args.seed}", "argument")
    check_live_arguments(args)
    arm = description_arm(args)
    if args.model is not None:
        from ama_pin.experiment.identified import resolve_model  # off the default run
        scenario = resolve_model(scenario, args.model, arm or scenario_arm(scenario),
                                 train=may_train(args), quiet=args.json,
                                 on_hardware=args.backend != "sim")
    parts = _tuned_parts(args, scenario)
    with RunOutputs.prepare(args.out, args.html) as outputs:
        setup = assemble(scenario, args.controller, args.seed, arm=arm,
                         backend=backend_arg(args, scenario), plant=plant_arg(args),
                         realtime=args.realtime, kernel=args.kernel,
                         train=may_train(args), quiet=args.json, **parts)
        backend = setup.backend
        title = f"{scenario.name} · {args.controller} · seed {args.seed} · {args.backend}"
        with live_viewer(args, setup, title) as live:
            with progress(total=scenario.n_steps, desc=f"{scenario.name} {args.controller}",
                          quiet=args.json) as bar:
                if live is not None:
                    live.wait_ready()  # the pages are up before the loop starts

                def on_step(k: int) -> None:
                    if k == 0 and not args.json:  # the loop is running
                        print(f"running {title} ({scenario.n_steps} steps) …", file=sys.stderr,
                              flush=True)
                    bar.update(1)

                try:
                    result = run_episode(setup, on_step,
                                         observer=None if live is None else live.observer)
                except RunFailed as exc:  # what ran up to the stop still goes to disk, marked
                    if getattr(exc, "result", None) is not None:
                        outputs.write_data(exc.result, _frames(backend))
                    raise
            # the finished run's data first: an interrupt from here on leaves them, marked
            paths, notes = write_outputs(result, outputs, not args.no_figures, _frames(backend))
            if live is not None:
                live.finish(result.log)
            outputs.commit()  # the folder is final before the summary (and the viewer's hold)
            if args.json:
                print_json({**result.metrics,
                            "outputs": {k: [str(p) for p in v] if isinstance(v, list) else str(v)
                                        for k, v in paths.items()},
                            "notes": notes, **({"live": live.info()} if live else {})})
            else:
                print(_summary(result.metrics, paths, notes))
            sys.stdout.flush()
            if live is not None:
                closed = live.hold(args.viz_close_after)
                print(f"viewer: {closed} ({live.info()['records_dropped']} of "
                      f"{len(result.log)} step records dropped)", file=sys.stderr, flush=True)
    return _verdict(result.metrics)


def _verdict(m: dict) -> int:
    """Exit status of a run that ran every step: 1, said on stderr, when it lost the path."""
    if m.get("status") != STATUS_LOST:
        return 0
    print(f"ama run: lost the path: Cartesian RMS {m['rms_cartesian_m'] * 1e3:.1f} mm, "
          f"{m['rms_cartesian_last_1s_m'] * 1e3:.1f} mm over the last second (lost above "
          f"{LOST_LAST_1S_RMS_M * 1e3:.0f} mm)", file=sys.stderr, flush=True)
    return 1
