"""``ama train-comp``: pre-train the RBF compensator on episodes with training seeds."""

from __future__ import annotations

from ama_pin.cli._commands import command_help
from ama_pin.cli._arm import load_arm_arg
from ama_pin.cli._common import (add_arm_arguments, add_json_flag, add_model_argument,
                                 add_scenario_argument, print_json)
from ama_pin.core.errors import ConfigError
from ama_pin.core.progress import progress
from ama_pin.experiment.identified import resolve_model
from ama_pin.experiment.scenario import load_scenario
from ama_pin.experiment.compensators import (
    DEFAULT_ROUNDS,
    DEFAULT_WINDOW,
    check_training_seeds,
    train_compensator,
)


def parse_seeds(text: str) -> tuple[int, ...]:
    """"100-109" or "100,101,105" (or a mix) → seeds; anything else → ConfigError."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part[1:]:
                lo, hi = part.split("-", 1)
                if int(hi) < int(lo):
                    raise ValueError(part)
                seeds += range(int(lo), int(hi) + 1)
            else:
                seeds.append(int(part))
    except ValueError:
        raise ConfigError("--seeds", f"expected seeds like 100-109 or 100,101, got {text!r}",
                          "argument") from None
    return tuple(seeds)


def register(subparsers) -> None:
    """Add ``ama train-comp``."""
    p = subparsers.add_parser(
        "train-comp", help=command_help("train-comp"),
        description="Run closed-loop episodes of a scenario with training seeds (never the "
        "measured seeds 0, 1, 2), fit the RBF compensator and store it in the user cache under "
        "its key (the hashes of the arm, the scenario and the controller settings); "
        "`ama run` then finds it.")
    add_scenario_argument(p, "whose compensator")
    add_model_argument(p)
    add_arm_arguments(p)
    p.add_argument("--out", metavar="FILE", default=None,
                   help="write the weights here instead of the user cache (e.g. to regenerate "
                   "the shipped ama_pin/data/compensator_<name>.npz deliberately)")
    p.add_argument("--seeds", default="100-109", type=str, help="training seeds (default 100-109)")
    p.add_argument("--rounds", type=int, default=DEFAULT_ROUNDS,
                   help="1 = plain-MPC episodes only (the paper); r > 1 adds MPC+RBF rounds "
                   f"with the previous weights (default {DEFAULT_ROUNDS})")
    p.add_argument("--window", type=int, default=DEFAULT_WINDOW,
                   help="fit each round on the last N rounds' episodes "
                   f"(default {DEFAULT_WINDOW}; 0 = all)")
    p.add_argument("--bootstrap", action="store_true",
                   help="round 1 runs the bootstrap (MPC+RBF+DOB, empty compensator, gentler "
                   "weights) instead of plain MPC; with --rounds 1 a fifth of the episodes")
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Train, save, report."""

    seeds = check_training_seeds(parse_seeds(args.seeds))
    scenario = load_scenario(args.scenario)
    arm = load_arm_arg(args, scenario)
    scenario = resolve_model(scenario, args.model, arm, quiet=args.json)
    with progress(total=len(seeds) * args.rounds, desc=f"train-comp {scenario.name}",
                  quiet=args.json) as bar:
        def on_episode(ep):
            bar.update(1)
            bar.set_postfix(round=ep["round"], seed=ep["seed"],
                            rms_mm=f"{ep['rms_cartesian_m'] * 1e3:.2f}")

        _, report = train_compensator(args.scenario, seeds, args.rounds, arm=arm,
                                      on_episode=on_episode, scenario=scenario,
                                      window=args.window or None, bootstrap=args.bootstrap,
                                      out=args.out)
    summary = {"scenario": scenario.name, "arm": arm.description.source,
               "path": str(report.path), "seeds": list(report.seeds),
               "rounds": report.rounds, "window": args.window or None,
               "bootstrap": args.bootstrap, "episodes": list(report.episodes), "fit": report.fit}
    if args.json:
        print_json(summary)
    else:
        print(f"compensator for {scenario.name!r} on {arm.description.source} trained on seeds {args.seeds} "
              f"({report.rounds} round(s), {len(report.episodes)} episodes): {report.path}")
        for key, value in report.fit.items():
            print(f"  {key}: {value}")
        for ep in report.episodes:
            print(f"  round {ep['round']} seed {ep['seed']} {ep['controller']}: "
                  f"RMS {ep['rms_cartesian_m'] * 1e3:.2f} mm")
    return 0
