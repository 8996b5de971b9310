"""``ama info``: the arm at a glance — MDH table, masses, limits, nominal model, worst-case gravity."""

from __future__ import annotations

import math

from ama_pin.cli._commands import command_help
from ama_pin.cli._common import add_arm_arguments, add_json_flag, print_json
from ama_pin.cli._arm import load_arm_arg
from ama_pin.model.dynamics import NominalParameters
from ama_pin.model.gravity import SIZING_CASES, worst_case_gravity_torque


def register(subparsers) -> None:
    """Add ``ama info [--description FILE] [--json]``."""
    parser = subparsers.add_parser(
        "info", help=command_help("info"),
        description="Summarise the arm description: the DH table, the bodies and link masses, "
        "the joint limits, the paper's nominal-model parameters and the worst-case gravity "
        "torque per joint (bare arm, +0.3 kg at the wrist, and +0.3 kg with masses × 1.15).")
    add_arm_arguments(parser)
    add_json_flag(parser)
    parser.set_defaults(func=run)


def arm_summary(arm) -> dict:
    """A JSON-able summary of an :class:`~ama_pin.model.robot.Arm`."""

    desc, geom = arm.description, arm.geometry
    lim = desc.limits
    alpha_name, a_name = ("alpha_prev_deg", "a_prev_m") if desc.convention == "mdh" else ("alpha_deg", "a_m")
    nominal = NominalParameters.from_description(desc)
    return {
        "name": desc.name,
        "description": desc.source,
        "description_sha256": desc.sha256,
        "convention": desc.convention,
        "table": [{"joint": i + 1, alpha_name: math.degrees(r.alpha_rad), a_name: r.a_m,
                   "d_m": r.d_m, "theta_offset_deg": math.degrees(r.theta_offset_rad),
                   "actuated": i < desc.actuated_joints} for i, r in enumerate(desc.rows)],
        "locked_joints_rad": list(desc.locked_joints_rad),
        "geometry_m": {"a2": geom.a2, "a3": geom.a3, "d3": geom.d3, "d4": geom.d4},
        "reach_m": [geom.reach_min_m, geom.reach_max_m],
        "bodies": [{"name": b.name, "link": b.link, "shape": b.shape, "mass_kg": b.mass_kg}
                   for b in desc.bodies],
        "link_mass_kg": [desc.link_mass_kg(k) for k in range(desc.n_joints + 1)],
        "moving_mass_kg": sum(desc.link_mass_kg(k) for k in range(1, desc.n_joints + 1)),
        "limits": {"position_lower_rad": list(lim.position_lower_rad),
                   "position_upper_rad": list(lim.position_upper_rad),
                   "velocity_rad_s": list(lim.velocity_rad_s), "torque_nm": list(lim.torque_nm)},
        "gravity_m_s2": desc.gravity_m_s2,
        "nominal_model": {"mass_kg": list(nominal.mass_kg), "radius_m": list(nominal.radius_m),
                          "lever_m": list(nominal.lever_m)},
        "worst_case_gravity": [worst_case_gravity_torque(arm, p, s).as_dict() for p, s in SIZING_CASES],
    }


def _print_text(info: dict) -> None:
    print(f"arm {info['name']!r} from {info['description']} ({info['convention'].upper()}, "
          f"sha256 {info['description_sha256'][:12]})")
    keys = list(info["table"][0])[1:4]
    print(f"  {'joint':>5} {keys[0]:>15} {keys[1]:>10} {'d_m':>8} {'offset_deg':>10}")
    for row in info["table"]:
        mark = "" if row["actuated"] else "  (locked)"
        print(f"  {row['joint']:>5} {row[keys[0]]:>15.3f} {row[keys[1]]:>10.4f} {row['d_m']:>8.4f} "
              f"{row['theta_offset_deg']:>10.3f}{mark}")
    print(f"  locked wrist angles: {[round(v, 6) for v in info['locked_joints_rad']]} rad; reach of "
          f"the wrist centre {info['reach_m'][0]:.4f} … {info['reach_m'][1]:.4f} m")
    print("bodies:")
    for b in info["bodies"]:
        print(f"  {b['name']:<16} link {b['link']}  {b['shape']:<8} {b['mass_kg']:.3f} kg")
    print(f"  moving mass {info['moving_mass_kg']:.3f} kg; per link "
          + ", ".join(f"{m:.3f}" for m in info["link_mass_kg"]) + " kg")
    lim = info["limits"]
    print("limits (per joint): torque " + ", ".join(f"{v:g}" for v in lim["torque_nm"])
          + " N·m; velocity " + ", ".join(f"{v:g}" for v in lim["velocity_rad_s"]) + " rad/s")
    nom = info["nominal_model"]
    print("nominal model (Eq. 8): m = " + ", ".join(f"{v:.3f}" for v in nom["mass_kg"]) + " kg; r = "
          + ", ".join(f"{v:.4f}" for v in nom["radius_m"]) + " m; a = "
          + ", ".join(f"{v:.4f}" for v in nom["lever_m"]) + " m")
    print("worst-case gravity torque |G_i| [N·m] (limit ±10):")
    for case in info["worst_case_gravity"]:
        print(f"  payload {case['payload_kg']:.2f} kg, masses × {case['mass_scale']:.2f}: "
              + ", ".join(f"{v:.3f}" for v in case["torque_nm"])
              + "   (margin " + ", ".join(f"{v:.2f}" for v in case["margin_nm"]) + ")")


def run(args) -> int:
    """Print the summary."""
    info = arm_summary(load_arm_arg(args))
    if args.json:
        print_json(info)
    else:
        _print_text(info)
    return 0
