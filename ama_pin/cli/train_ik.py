"""``ama train-ik``: retrain the four RBF IK modules and print the paper's Table 4 beside ours."""

from __future__ import annotations

import time
from dataclasses import replace

from ama_pin.cli._commands import command_help
from ama_pin.cli._arm import load_arm_arg
from ama_pin.cli._common import add_arm_arguments, add_json_flag, print_json
from ama_pin.core.cache import ArtifactStore
from ama_pin.core.errors import ConfigError
from ama_pin.core.progress import progress
from ama_pin.model.description import kinematics_sha256
from ama_pin.planning.ik.rbf_ik import WEIGHTS_PATH
from ama_pin.planning.ik.store import ik_key, shipped_kinematics_sha256
from ama_pin.planning.ik.training import TrainSettings, table4_row, train_rbf_ik
from ama_pin.viz.singular_plots import plot_training


def register(subparsers) -> None:
    """Add ``ama train-ik [--input rhoz|xyz|both] [--out FILE] [--figure FILE] [--json]``."""
    parser = subparsers.add_parser(
        "train-ik", help=command_help("train-ik"),
        description="Train one RBF module per branch by variable projection (gradient steps on "
        "centres and widths, least-squares output weights), early stopping on validation, and "
        "print Table 4 with the paper's numbers.")
    parser.add_argument("--input", choices=("rhoz", "xyz", "both"), default="both",
                        help="network input: (ρ, z) after removing the azimuth (shipped), the "
                        "paper's (x, y, z), or both (the (ρ, z) modules are saved; default)")
    parser.add_argument("--out", metavar="FILE", default=None,
                        help="weights file (default: the user cache's ik/<kinematics hash>.npz; "
                        "the package's shipped file is read-only unless named here)")
    parser.add_argument("--figure", metavar="FILE", default=None,
                        help="write the training curves (paper Fig. 9) as PNG")
    parser.add_argument("--quick", action="store_true",
                        help="a small training (seconds) for smoke tests, not for shipping")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    add_arm_arguments(parser)
    add_json_flag(parser)
    parser.set_defaults(func=run)


QUICK = {"n_samples": 1200, "n_centres": 120, "max_iterations": 8}


def run(args) -> int:
    """Train, save, print Table 4."""

    arm = load_arm_arg(args)
    if args.out is None and kinematics_sha256(arm.description) == shipped_kinematics_sha256():
        raise ConfigError("--out", "this arm has the default arm's kinematics, served by the "
                          f"shipped, read-only {WEIGHTS_PATH.name}; to regenerate it "
                          f"deliberately pass --out {WEIGHTS_PATH}", "argument")
    base = TrainSettings(seed=args.seed)
    if args.quick:
        base = replace(base, **QUICK)
    kinds = ["rhoz", "xyz"] if args.input == "both" else [args.input]
    rows, histories, seconds, cpu_seconds, saved = {}, {}, {}, {}, None
    for kind in kinds:
        settings = replace(base, input_kind=kind)
        bar = progress(total=4 * (settings.max_iterations + 1), desc=f"train-ik ({kind})",
                       quiet=args.json)

        def tick(branch, it, tr, va, bar=bar):
            bar.set_postfix_str(f"{branch} it {it} val {va:.2e} rad")
            bar.update(1)

        start, cpu = time.perf_counter(), time.process_time()
        ik, results = train_rbf_ik(arm, settings, on_iteration=tick)
        seconds[kind] = time.perf_counter() - start
        cpu_seconds[kind] = time.process_time() - cpu
        bar.close()
        rows[kind] = {b: table4_row(b, r) for b, r in results.items()}
        for b, r in results.items():
            h = histories.setdefault(b, {})
            if kind == kinds[0]:
                h.update(train=r.history_train_rms, val=r.history_val_rms, best=r.best_iteration)
            else:
                h[f"{kind}_val"] = r.history_val_rms
        if saved is None:
            saved = (ik.save(args.out) if args.out is not None
                     else ArtifactStore().save(ik_key(arm.description), ik.save))
    figure = None
    if args.figure:

        figure = str(plot_training(histories, args.figure))
    out = {"weights": str(saved), "saved_input": kinds[0], "train_seconds": seconds,
           "train_cpu_seconds": cpu_seconds,
           "table4": rows, "figure": figure}
    if args.json:
        print_json(out)
        return 0
    print_table4(rows, seconds, cpu_seconds)
    print(f"wrote {saved}" + (f" and {figure}" if figure else ""))
    return 0


def print_table4(rows: dict, seconds: dict, cpu_seconds: dict) -> None:
    """Table 4: per module, our iterations and test RMS per input kind, beside the paper's."""
    kinds = list(rows)
    head = "module  " + "  ".join(f"{k + ' it.':>9} {k + ' RMS [rad]':>15}" for k in kinds)
    print(head + "   paper it.  paper RMS [rad]")
    for b in ("LD", "LU", "RD", "RU"):
        cells = "  ".join(f"{rows[k][b]['iterations']:>9d} {rows[k][b]['test_rms_rad']:>15.4e}"
                          for k in kinds)
        p = rows[kinds[0]][b]
        print(f"RBF {b}  {cells}   {p['paper_iterations']:>9d}  {p['paper_test_rms_rad']:.4e}")
    print("training time (wall / CPU of this process): "
          + ", ".join(f"{k} {s:.1f} s / {cpu_seconds[k]:.1f} s" for k, s in seconds.items())
          + "; test RMS outside a 2 cm band around the singular surfaces")
