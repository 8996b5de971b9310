"""``ama run``: one closed-loop run — the standard scenario in simulation by default.

Writes into ``--out`` (default ``out/``): ``timeseries.npz`` and ``timeseries.csv``,
``metrics.json``, the figures (Figs. 10–13, 17) and the offline meshcat scene ``scene.html``.
Every file is written atomically (temporary file + rename): an interrupted run leaves no
half-written output.
Exit status: 0 done, 2 bad input, 1 the run failed or was stopped (the reason is printed).
"""

from __future__ import annotations

import sys
from pathlib import Path

from ama_pin.cli._commands import command_help
from ama_pin.cli._common import add_json_flag, print_json
from ama_pin.control.factory import CONTROLLERS
from ama_pin.core.errors import ConfigError
from ama_pin.core.interrupts import sigterm_as_interrupt
from ama_pin.core.progress import progress
from ama_pin.hardware.factory import make_can_backend
from ama_pin.runs.build import make_plant
from ama_pin.runs.outputs import write_run_data
from ama_pin.runs.runner import run_scenario
from ama_pin.runs.scenario import load_scenario
from ama_pin.viz.plots import write_run_figures
from ama_pin.viz.scene import export_run_html, play_live



def register(subparsers) -> None:
    """Add ``ama run``."""
    p = subparsers.add_parser(
        "run", help=command_help("run"),
        description="Track the scenario's wrist path with a controller on the simulated plant "
        "(or on CAN motors) and write time series, metrics, figures and an offline 3-D scene.")
    p.add_argument("--scenario", default="standard", metavar="NAME|FILE",
                   help="built-in scenario (standard, full-model, stress) or a TOML file")
    p.add_argument("--controller", default="mpc+rbf", choices=CONTROLLERS)
    p.add_argument("--seed", type=int, default=0, help="wind/sway phases and encoder noise")
    p.add_argument("--out", default="out", metavar="DIR", help="output folder (default: out/)")
    p.add_argument("--html", metavar="FILE", help="offline scene file (default: DIR/scene.html)")
    p.add_argument("--no-figures", action="store_true", help="skip the figures and the scene")
    p.add_argument("--viz", action="store_true", help="play the run live in meshcat (loopback)")
    p.add_argument("--backend", default="sim", choices=("sim", "can"))
    p.add_argument("--interface", help="python-can interface (socketcan, virtual); --backend can")
    p.add_argument("--channel", help="CAN channel (e.g. can0); --backend can")
    p.add_argument("--motors", metavar="FILE", help="motors file (default urdf/motors.toml)")
    p.add_argument("--emulate", action="store_true",
                   help="--backend can: emulate the motors on the virtual bus, driven by the plant")
    add_json_flag(p)
    p.set_defaults(func=run)


def write_outputs(result, out_dir: Path, html: Path | None,
                  figures: bool) -> tuple[dict, list[str]]:
    """Write time series, metrics, figures and scene; returns (paths by kind, notes)."""
    paths = write_run_data(result, out_dir)
    if figures:
        paths["figures"] = write_run_figures(result, out_dir)
        paths["scene_html"] = export_run_html(result, html or out_dir / "scene.html")
    return paths, []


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
    """Run the scenario, write the outputs, print where they are."""
    scenario = load_scenario(args.scenario)
    if args.seed < 0:
        raise ConfigError("--seed", f"expected a seed ≥ 0, got {args.seed}", "argument")
    # the plant is what the simulator or the motor emulator moves; real motors need none
    plant = make_plant(scenario, args.seed) if args.backend == "sim" or args.emulate else None
    backend = _make_backend(args, scenario, plant)
    with progress(total=scenario.n_steps, desc=f"{scenario.name} {args.controller}",
                  quiet=args.json) as bar, sigterm_as_interrupt():
        def on_step(k: int) -> None:
            if k == 0 and not args.json:  # the loop is running
                print(f"running {scenario.name} · {args.controller} · seed {args.seed} · "
                      f"{args.backend} ({scenario.n_steps} steps) …", file=sys.stderr, flush=True)
            bar.update(1)

        result = run_scenario(scenario, args.controller, args.seed, backend=backend,
                              on_step=on_step, plant=plant)
    out_dir = Path(args.out)
    paths, notes = write_outputs(result, out_dir, Path(args.html) if args.html else None,
                                 not args.no_figures)
    live = None
    if args.viz:
        with sigterm_as_interrupt():
            live = play_live(result)
    if args.json:
        print_json({**result.metrics, "outputs": {k: [str(p) for p in v] if isinstance(v, list)
                                                  else str(v) for k, v in paths.items()},
                    "notes": notes, **({"live": live} if live else {})})
    else:
        print(_summary(result.metrics, paths, notes))
    return 0
