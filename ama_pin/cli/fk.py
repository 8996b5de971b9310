"""``ama fk Q1 Q2 Q3``: wrist-centre position, β, γ, det J and branch of a configuration.

Also holds the joint-angle argument helpers the model commands share.
"""

from __future__ import annotations

import numpy as np

from ama_pin.cli._commands import command_help
from ama_pin.cli._arm import load_arm_arg
from ama_pin.cli._common import add_arm_arguments, add_json_flag, finite_float, print_json
from ama_pin.core.errors import ConfigError
from ama_pin.model import kinematics as kin


def _number(field: str):
    parse = finite_float(field)
    parse.__name__ = "number"  # argparse: "argument Q1: invalid number value: 'x'"
    return parse


def add_joint_args(parser, what: str = "joint angle") -> None:
    """Add three positional joint angles Q1 Q2 Q3 [rad]."""
    for i in (1, 2, 3):
        parser.add_argument(f"q{i}", metavar=f"Q{i}", type=_number(f"Q{i}"),
                            help=f"{what} {i} [rad]")


def add_vector_arg(parser, flag: str, metavar: tuple[str, ...], help_text: str) -> None:
    """Add an option taking three numbers (e.g. ``--dq D1 D2 D3``)."""
    parser.add_argument(flag, nargs=3, metavar=metavar, type=_number(flag), default=None,
                        help=help_text)


def joint_angles(args, arm) -> np.ndarray:
    """(Q1, Q2, Q3) of ``args`` [rad], checked against the arm's position limits."""
    q = np.array([args.q1, args.q2, args.q3])
    lower, upper = arm.position_limits_rad
    for i, (value, lo, hi) in enumerate(zip(q, lower, upper)):
        if not lo <= value <= hi:
            raise ConfigError(f"Q{i + 1}", f"expected a joint angle in [{lo:g}, {hi:g}] rad, got "
                              f"{value:g}", "argument")
    return q


def register(subparsers) -> None:
    """Add ``ama fk Q1 Q2 Q3 [--description FILE] [--json]``."""
    parser = subparsers.add_parser(
        "fk", help=command_help("fk"),
        description="Wrist-centre position (Pinocchio), β, γ, det J = a2·β·γ and the branch "
        "(LU/LD/RU/RD) of a configuration of the 3-DOF arm (wrist locked at 0, π/4, 0).")
    add_joint_args(parser)
    add_arm_arguments(parser)
    add_json_flag(parser)
    parser.set_defaults(func=run)


def run(args) -> int:
    """Print the forward kinematics of (Q1, Q2, Q3)."""

    arm = load_arm_arg(args)
    q = joint_angles(args, arm)
    g = arm.geometry
    result = {
        "q_rad": q,
        "wrist_m": kin.wrist_position(arm, q),
        "beta": float(kin.beta(g, q)),
        "gamma": float(kin.gamma(g, q)),
        "det_j": float(np.linalg.det(kin.position_jacobian(arm, q))),
        "branch": kin.branch_of(g, q),
    }
    if args.json:
        print_json(result)
    else:
        x, y, z = result["wrist_m"]
        print(f"q        = ({q[0]:.6f}, {q[1]:.6f}, {q[2]:.6f}) rad")
        print(f"wrist    = ({x:.6f}, {y:.6f}, {z:.6f}) m")
        print(f"beta     = {result['beta']:.6f} m   gamma = {result['gamma']:.6f} m")
        print(f"det J    = {result['det_j']:.6e} m^3")
        print(f"branch   = {result['branch']}")
    return 0
