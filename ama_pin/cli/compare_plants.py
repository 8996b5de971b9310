"""``ama compare-plants``: the Pinocchio and the MuJoCo plant under one open-loop torque profile.

Both plants carry the standard scenario's model error (payload, link-mass scale), no friction,
noise or wind; they get the same torques (:mod:`ama_pin.sim.plant_comparison`) for ``--duration``
seconds, once with the drone static and once swaying as in the standard scenario (phases from
``--seed``). Prints the largest joint and joint-velocity differences of each case.
"""

from __future__ import annotations

from ama_pin.cli._arm import load_arm_arg
from ama_pin.cli._commands import command_help
from ama_pin.cli._common import add_arm_arguments, add_json_flag, finite_float, print_json
from ama_pin.core.errors import ConfigError
from ama_pin.experiment.setup import make_base_motion
from ama_pin.experiment.scenario import load_scenario
from ama_pin.sim.plant_comparison import compare_plants


def register(subparsers) -> None:
    """Add ``ama compare-plants [--duration S] [--seed N] [--json]``."""
    p = subparsers.add_parser(
        "compare-plants", help=command_help("compare-plants"),
        description="Run the Pinocchio plant and the MuJoCo plant open loop under the same "
        "torque profile (friction, noise, wind off), with the drone static and swaying, and "
        "report how far apart their joint trajectories get.")
    p.add_argument("--duration", type=finite_float("--duration"), default=1.0, metavar="S",
                   help="length of the torque profile [s] (default 1)")
    p.add_argument("--seed", type=int, default=0, help="phases of the sway (default 0)")
    add_arm_arguments(p)
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Compare the plants; print the differences."""
    if args.duration <= 0:
        raise ConfigError("--duration", f"expected a duration > 0 s, got {args.duration}",
                          "argument")
    scenario = load_scenario("standard")
    arm = load_arm_arg(args, None)
    spec = scenario.plant
    out = {"duration_s": args.duration, "payload_kg": spec.payload_kg,
           "link_mass_scale": spec.link_mass_scale, "step_s": spec.step_s}
    for case, motion in (("static", None), ("swaying", make_base_motion(scenario, args.seed))):
        out[case] = compare_plants(arm, base_motion=motion, payload_kg=spec.payload_kg,
                                   mass_scale=spec.link_mass_scale, duration_s=args.duration,
                                   step_s=spec.step_s).as_dict()
    for key in ("max_joint_diff_rad", "max_joint_velocity_diff_rad_s"):
        out[key] = max(out["static"][key], out["swaying"][key])
    if args.json:
        print_json(out)
        return 0
    for case in ("static", "swaying"):
        r = out[case]
        print(f"{case:8s} max |Δq| {r['max_joint_diff_rad']:.3g} rad, max |Δq̇| "
              f"{r['max_joint_velocity_diff_rad_s']:.3g} rad/s, max |Δwrist| "
              f"{r['max_wrist_diff_m']:.3g} m (wall: pinocchio {r['wall_s']['pinocchio']:.3f} s, "
              f"mujoco {r['wall_s']['mujoco']:.3f} s)")
    return 0
