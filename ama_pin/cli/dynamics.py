"""``ama dynamics Q1 Q2 Q3 [--dq D1 D2 D3] [--model full|nominal|FILE.toml]``: M, C q̇ + G and G."""

from __future__ import annotations

import numpy as np

from ama_pin.cli._commands import command_help
from ama_pin.cli._common import add_arm_arguments, add_json_flag, add_model_argument, print_json
from ama_pin.cli._arm import load_arm_arg
from ama_pin.cli.fk import add_joint_args, add_vector_arg, joint_angles
from ama_pin.core.errors import ConfigError
from ama_pin.experiment.scenario import controller_model_choice
from ama_pin.experiment.setup import model_dynamics


def register(subparsers) -> None:
    """Add the ``dynamics`` subcommand."""
    parser = subparsers.add_parser(
        "dynamics", help=command_help("dynamics"),
        description="Joint-space dynamics M(q) q̈ + C(q, q̇) q̇ + G(q) = τ of the 3-DOF arm at "
        "(q, q̇): the full rigid-body model (Pinocchio CRBA / nonLinearEffects / "
        "computeGeneralizedGravity) or the paper's nominal model (Eq. 8).")
    add_joint_args(parser)
    add_vector_arg(parser, "--dq", ("D1", "D2", "D3"), "joint velocities [rad/s] (default 0)")
    add_model_argument(parser, default="full")
    add_arm_arguments(parser)
    add_json_flag(parser)
    parser.set_defaults(func=run)


def _choice(text: str, arm):
    model, identified = controller_model_choice(text)
    return model, arm, identified


def run(args) -> int:
    """Print M, C q̇ + G and G."""

    arm = load_arm_arg(args)
    q = joint_angles(args, arm)
    dq = np.zeros(3) if args.dq is None else np.array(args.dq)
    limit = arm.velocity_limit_rad_s
    if np.any(np.abs(dq) > limit):
        i = int(np.argmax(np.abs(dq) - limit))
        raise ConfigError("--dq", f"D{i + 1} = {dq[i]:g} rad/s exceeds the velocity limit "
                          f"{limit[i]:g} rad/s", "argument")
    dyn = model_dynamics(*_choice(args.model, arm))
    result = {"model": args.model, "q_rad": q, "dq_rad_s": dq, "M": dyn.mass_matrix(q),
              "nle_nm": dyn.nonlinear_effects(q, dq), "gravity_nm": dyn.gravity(q)}
    if args.json:
        print_json(result)
    else:
        print(f"model: {args.model}   q = {np.round(q, 6).tolist()} rad   dq = {np.round(dq, 6).tolist()} rad/s")
        print("M [kg·m²] =")
        for row in result["M"]:
            print("  " + "  ".join(f"{v:12.6e}" for v in row))
        print("C·dq + G [N·m] = " + "  ".join(f"{v:.6f}" for v in result["nle_nm"]))
        print("G        [N·m] = " + "  ".join(f"{v:.6f}" for v in result["gravity_nm"]))
    return 0
