"""``ama ik X Y Z``: position IK of the wrist centre on one or all four branches."""

from __future__ import annotations

import numpy as np

from ama_pin.cli._commands import command_help
from ama_pin.cli._common import add_arm_arguments, add_json_flag, finite_float, print_json
from ama_pin.model.kinematics import BRANCHES, wrist_position
from ama_pin.cli._arm import load_arm_arg, may_train
from ama_pin.planning.ik.store import ik_networks
from ama_pin.planning.ik.solve import check_reachable, solve_ik


def register(subparsers) -> None:
    """Add ``ama ik X Y Z [--branch LU|LD|RU|RD|all] [--method rbf|refined|analytic] [--json]``."""
    parser = subparsers.add_parser(
        "ik", help=command_help("ik"),
        description="Joint angles that put the wrist centre at (X, Y, Z) [m] in the arm base "
        "frame, on one branch or all four. Unreachable targets exit with status 2.")
    for axis in "xyz":
        number = finite_float(axis.upper())
        number.__name__ = "number"
        parser.add_argument(axis, metavar=axis.upper(), type=number, help=f"target {axis} [m]")
    parser.add_argument("--branch", choices=(*BRANCHES, "all"), default="all",
                        help="branch (default: all)")
    parser.add_argument("--method", choices=("rbf", "refined", "analytic"), default="refined",
                        help="raw RBF module, RBF + Newton refinement (default), or closed form")
    add_arm_arguments(parser, learned=True)
    add_json_flag(parser)
    parser.set_defaults(func=run)


def run(args) -> int:
    """Solve and print; residuals by the Pinocchio FK."""

    arm = load_arm_arg(args)
    target = np.array([args.x, args.y, args.z])
    check_reachable(arm.geometry, target)
    modules = None
    if args.method != "analytic":

        modules = ik_networks(arm, train=may_train(args), quiet=args.json)
    branches = BRANCHES if args.branch == "all" else (args.branch,)
    solutions = []
    for b in branches:
        q = solve_ik(arm.geometry, target, b, method=args.method, modules=modules)[0]
        solutions.append({"branch": b, "q_rad": q,
                          "residual_m": float(np.linalg.norm(wrist_position(arm, q) - target))})
    out = {"target_m": target, "method": args.method, "solutions": solutions}
    if args.json:
        print_json(out)
        return 0
    print(f"target {target.tolist()} m, method {args.method}")
    for s in solutions:
        q = ", ".join(f"{v:+.6f}" for v in s["q_rad"])
        print(f"  {s['branch']}: q = ({q}) rad   residual {s['residual_m']:.2e} m")
    return 0
