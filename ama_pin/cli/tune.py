"""``ama tune --controller C``: the same search, budget and objective for every controller."""

from __future__ import annotations

from ama_pin.cli._arm import load_arm_arg
from ama_pin.cli._commands import command_help
from ama_pin.cli._common import (add_arm_arguments, add_json_flag, add_model_argument,
                                 add_scenario_argument, print_json)
from ama_pin.core.progress import progress
from ama_pin.experiment.identified import resolve_model
from ama_pin.experiment.scenario import load_scenario
from ama_pin.experiment.tuning import (DEFAULT_TRIALS, LOST_M, MARGIN, PENALTY_M,
                                       SELECTION_SEEDS, TRAINING_SEEDS, TUNABLE, find_or_tune)


def register(subparsers) -> None:
    """Add ``ama tune``."""
    p = subparsers.add_parser(
        "tune", help=command_help("tune"),
        description="Search a controller's own settings with Optuna's TPE (seeded) on the "
        f"training seeds {TRAINING_SEEDS[0]}–{TRAINING_SEEDS[-1]}, then pick the best of the "
        f"finalists on the selection seeds {SELECTION_SEEDS[0]}–{SELECTION_SEEDS[-1]} (never "
        "the held-out 200–219). Objective, the same for every controller: the mean Cartesian "
        f"RMS, a run lost (last-second RMS > {LOST_M * 1e3:.0f} mm) or sending the motors a "
        f"torque beyond the limits costing {PENALTY_M * 1e3:.0f} mm; each seed's margin twin "
        f"({MARGIN['input_delay_s'] * 1e3:g} ms more input delay, torque constant × "
        f"{MARGIN['torque_gain']:g}) must survive, else it adds {PENALTY_M * 1e3:.0f} mm. The "
        "result is stored in the user cache under (arm, scenario with its controllers' model, "
        "controller, trials) and used by `ama run --tuned` (with the same --model).")
    p.add_argument("--controller", required=True, choices=TUNABLE, help="the controller to tune")
    add_scenario_argument(p, "the scenario tuned on")
    add_arm_arguments(p)
    add_model_argument(p)
    p.add_argument("--trials", type=int, default=DEFAULT_TRIALS,
                   help=f"the budget: search trials (default {DEFAULT_TRIALS}, the budget of the "
                   "shipped defaults)")
    p.add_argument("--workers", type=int, default=1, choices=(1, 2),
                   help="processes running a trial's seeds (default 1)")
    p.add_argument("--retune", action="store_true",
                   help="search again even when tuned settings of this key are stored")
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args) -> int:
    """Find or tune, report."""
    scenario = load_scenario(args.scenario)
    arm = load_arm_arg(args, scenario)
    if args.model is not None:
        scenario = resolve_model(scenario, args.model, arm, quiet=args.json)
    with progress(total=args.trials, desc=f"tune {args.controller}", quiet=args.json) as bar:
        def on_trial(number, cost_m):
            bar.update(1)
            bar.set_postfix(trial=number, cost_mm=f"{cost_m * 1e3:.2f}")

        tuned = find_or_tune(scenario, args.controller, args.trials, arm=arm,
                             workers=args.workers, retune=args.retune, on_trial=on_trial)
    if args.json:
        print_json(tuned.as_dict())
        return 0
    print(f"{tuned.controller} on {tuned.scenario!r}, {tuned.trials} trials: "
          f"{tuned.selection_cost_m * 1e3:.3f} mm on the selection seeds "
          f"(start {tuned.start_selection_cost_m * 1e3:.3f} mm), "
          f"{tuned.training_cost_m * 1e3:.3f} mm on the training seeds "
          f"(start {tuned.start_training_cost_m * 1e3:.3f} mm)")
    print("[controller.settings]  # as a scenario takes them")
    for key, value in tuned.overrides:
        print(f"  {key} = {list(value) if isinstance(value, tuple) else value}")
    return 0
