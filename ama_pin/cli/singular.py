"""``ama singular``: singular trajectory lines, the nine regions, the four branches (Figs 5, 8)."""

from __future__ import annotations

from ama_pin.cli._commands import command_help
from ama_pin.cli._common import add_arm_arguments, add_json_flag, print_json
from ama_pin.cli._arm import load_arm_arg
from ama_pin.planning.singular import beta_zero_theta3, physical_configuration, region_map
from ama_pin.viz.singular_plots import plot_regions, plot_workspaces


def register(subparsers) -> None:
    """Add ``ama singular [--plot FILE] [--workspace FILE] [--description FILE] [--json]``."""
    parser = subparsers.add_parser(
        "singular", help=command_help("singular"),
        description="β = 0 lines and γ = 0 curves in the (θ2, θ3) plane, the nine regions they "
        "cut, their merge into four branches by 2π shifts (paper Table 3).")
    parser.add_argument("--plot", metavar="FILE", help="write Figure 5 (regions and lines) as PNG")
    parser.add_argument("--workspace", metavar="FILE",
                        help="write Figure 8 (each branch's region mapped onto the workspace)")
    add_arm_arguments(parser)
    add_json_flag(parser)
    parser.set_defaults(func=run)


def summary(arm) -> dict:
    """The JSON-able summary of the lines, regions and branches of ``arm``."""

    geom = arm.geometry
    rmap = region_map(geom)
    lo, hi = beta_zero_theta3(geom)
    regions = []
    for r in rmap.regions:
        regions.append({"region": r.number, "sign_beta": r.sign_beta, "sign_gamma": r.sign_gamma,
                        "label": r.label, "table3_label": r.table3_label,
                        "shift_rad": list(r.shift), "centroid_rad": list(r.centroid_rad),
                        "area_fraction": r.area_fraction})
    physical = {}
    for r in rmap.regions:
        if r.label not in physical:
            side, elbow = physical_configuration(arm, [0.0, *r.centroid_rad])
            physical[r.label] = {"shoulder": side, "elbow": elbow, "sign_beta": r.sign_beta,
                                 "sign_gamma": r.sign_gamma}
    return {"beta_zero_theta3_rad": {"stretched": lo, "folded": hi},
            "gamma_zero": "theta3 = kappa + phi - theta2 or pi - kappa + phi - theta2, "
                          "kappa = asin(a2 cos theta2 / R), phi = atan2(a3, d4)",
            "regions": regions, "n_pieces_in_square": rmap.n_pieces,
            "n_branches_after_shifts": rmap.n_merged,
            "labels_agree_with_table3": all(r.label == r.table3_label for r in rmap.regions),
            "physical_picture_z0_up": physical}


def run(args) -> int:
    """Print the summary; write the figures asked for."""

    arm = load_arm_arg(args)
    out = summary(arm)
    written = []
    if args.plot:

        written.append(str(plot_regions(arm.geometry, args.plot)))
    if args.workspace:

        written.append(str(plot_workspaces(arm.geometry, args.workspace)))
    out["figures"] = written
    if args.json:
        print_json(out)
        return 0
    b = out["beta_zero_theta3_rad"]
    print(f"β = 0: θ3 = {b['stretched']:.4f} rad (stretched), {b['folded']:.4f} rad (folded)")
    print(f"γ = 0: {out['gamma_zero']}")
    print(f"{out['n_pieces_in_square']} pieces in [−π, π]² (nine regions + edge slivers) → "
          f"{out['n_branches_after_shifts']} branches after 2π shifts")
    print("region  sign β  sign γ  label  Table 3  shift (Δθ2, Δθ3)")
    for r in out["regions"]:
        shift = ", ".join("+2π" if s else "0" for s in r["shift_rad"])
        print(f"  {r['region']}      {r['sign_beta']:+d}      {r['sign_gamma']:+d}    {r['label']}     "
              f"{r['table3_label']}      ({shift})")
    for label, w in out["physical_picture_z0_up"].items():
        print(f"{label}: shoulder {w['shoulder']}, elbow {w['elbow']} (z0 up, seen from above)")
    for f in written:
        print(f"wrote {f}")
    return 0
