"""``ama run``: one closed-loop run — the standard scenario in simulation by default.

Writes into ``--out`` (default ``out/``): ``timeseries.npz`` and ``timeseries.csv``,
``metrics.json``, the log ``run.mcap`` (time series, CAN frames, stop reason), the figures (Figs.
10–13, 17) and the offline meshcat scene ``scene.html``. Every file is written atomically
(temporary file + rename): an interrupted run leaves no half-written output. A run that was
stopped (fault, Ctrl-C, SIGTERM) still writes its time series, metrics (``completed: false``) and
MCAP log up to the stop, then exits 1.
With ``--viz`` the run is watched live (:mod:`ama_pin.viz.live`): the meshcat scene and the
plot page open before the loop starts, the summary prints when the run ends, and the viewer
stays up until Ctrl-C (or ``--viz-close-after S``).
Exit status: 0 done, 2 bad input, 1 the run failed or was stopped (the reason is printed).
"""

from __future__ import annotations

import sys
from pathlib import Path

from ama_pin.cli._commands import command_help
from ama_pin.cli._common import add_json_flag, print_json
from ama_pin.cli._live import add_live_arguments, check_live_arguments, live_viewer, paced
from ama_pin.control.factory import CONTROLLERS
from ama_pin.core.errors import ConfigError, RunFailed
from ama_pin.core.io import write_json_atomic
from ama_pin.core.interrupts import sigterm_as_interrupt
from ama_pin.core.progress import progress
from ama_pin.hardware.factory import make_can_backend
from ama_pin.runs.build import make_plant, make_sim_backend
from ama_pin.runs.mcap_log import MCAP_NAME, write_run_mcap
from ama_pin.runs.outputs import write_run_data
from ama_pin.runs.runner import run_scenario
from ama_pin.runs.scenario import load_scenario
from ama_pin.viz.plots import write_run_figures
from ama_pin.viz.scene import export_run_html


def register(subparsers) -> None:
    """Add ``ama run``."""
    p = subparsers.add_parser(
        "run", help=command_help("run"),
        description="Track the scenario's wrist path with a controller on the simulated plant "
        "(or on CAN motors) and write time series, metrics, figures and an offline 3-D scene.")
    p.add_argument("--scenario", default="standard", metavar="NAME|FILE",
                   help="built-in scenario (standard, full-model, stress, hardware) or a TOML file")
    p.add_argument("--controller", default="mpc+rbf", choices=CONTROLLERS)
    p.add_argument("--seed", type=int, default=0, help="wind/sway phases and encoder noise")
    p.add_argument("--out", default="out", metavar="DIR", help="output folder (default: out/)")
    p.add_argument("--html", metavar="FILE", help="offline scene file (default: DIR/scene.html)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures and the scene")
    add_live_arguments(p)
    p.add_argument("--backend", default="sim", choices=("sim", "can"))
    p.add_argument("--interface", help="python-can interface (socketcan, virtual); --backend can")
    p.add_argument("--channel", help="CAN channel (e.g. can0); --backend can")
    p.add_argument("--motors", metavar="FILE", help="motors file (default urdf/motors.toml)")
    p.add_argument("--emulate", action="store_true",
                   help="--backend can: emulate the motors on the virtual bus, driven by the plant")
    add_json_flag(p)
    p.set_defaults(func=run)


def write_outputs(result, out_dir: Path, html: Path | None,
                  figures: bool, backend=None) -> tuple[dict, list[str]]:
    """Write time series, metrics, the MCAP log, figures and scene; returns (paths by kind,
    notes). ``backend``: the CAN backend, whose frames go into the log."""
    if len(result.log):
        paths = write_run_data(result, out_dir)
    else:  # stopped before the first step: the metrics (reason) and the log of the frames
        paths = {"metrics_json": write_json_atomic(out_dir / "metrics.json", result.metrics)}
    frames = backend.frame_records() if hasattr(backend, "frame_records") else None
    paths["mcap_log"] = write_run_mcap(out_dir / MCAP_NAME, result, frames)
    if figures:
        paths["figures"] = write_run_figures(result, out_dir)
        paths["scene_html"] = export_run_html(result, html or out_dir / "scene.html")
    return paths, []


def _write_stopped(exc: RunFailed, args, backend) -> None:
    """A stopped run's time series, metrics (completed false) and MCAP log, up to the stop."""
    stopped = getattr(exc, "result", None)
    if stopped is None:
        return
    stopped.metrics["completed"] = False
    paths, _ = write_outputs(stopped, Path(args.out), None, False, backend)
    print(f"stopped run: {len(stopped.log)} steps written to "
          f"{', '.join(str(p) for p in paths.values())}", file=sys.stderr)


def _make_backend(args, scenario, plant):
    if args.backend == "sim":
        if args.emulate or args.interface or args.channel or args.motors:
            raise ConfigError("--backend", "--interface/--channel/--motors/--emulate need "
                              "--backend can", "argument")
        return None
    noise = scenario.noise
    return make_can_backend(args.motors, args.interface, args.channel,
                            scenario.control_period_s, args.emulate,
                            plant if args.emulate else None,
                            encoder_noise=(noise.q_sigma_rad, noise.dq_sigma_rad_s),
                            seed=args.seed)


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
             f"  violations {m['constraint_violations']}, QP failures {m['qp_failures']}, "
             f"|Δu| on its limit {m['slew_saturation_fraction'] * 100:.1f} % of joint-steps",
             f"  control step median {step['median']:.0f} µs, p99 {step['p99']:.0f} µs, "
             f"max {step['max']:.0f} µs"]
    for kind, path in paths.items():
        shown = path if not isinstance(path, list) else ", ".join(str(p) for p in path)
        lines.append(f"  {kind}: {shown}")
    lines += [f"  note: {n}" for n in notes]
    return "\n".join(lines)


def run(args) -> int:
    """Run the scenario, write the outputs, print where they are (SIGTERM acts as Ctrl-C)."""
    with sigterm_as_interrupt():
        return _run(args)


def _run(args) -> int:
    scenario = load_scenario(args.scenario)
    if args.seed < 0:
        raise ConfigError("--seed", f"expected a seed ≥ 0, got {args.seed}", "argument")
    check_live_arguments(args)
    # the plant is what the simulator or the motor emulator moves; real motors need none
    plant = make_plant(scenario, args.seed) if args.backend == "sim" or args.emulate else None
    backend = _make_backend(args, scenario, plant)
    if args.realtime:
        backend = paced(args, make_sim_backend(scenario, plant, args.seed))
    title = f"{scenario.name} · {args.controller} · seed {args.seed} · {args.backend}"
    with live_viewer(args, scenario, plant, title) as live:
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
                result = run_scenario(scenario, args.controller, args.seed, backend=backend,
                                      on_step=on_step, plant=plant,
                                      observer=None if live is None else live.observer)
            except RunFailed as exc:  # the log up to the stop: the most valuable data of the day
                _write_stopped(exc, args, backend)
                raise
        if live is not None:
            live.finish(result.log)
        out_dir = Path(args.out)
        paths, notes = write_outputs(result, out_dir, Path(args.html) if args.html else None,
                                     not args.no_figures, backend)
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
    return 0
