"""Pre-training of the RBF compensator from closed-loop episodes (``ama train-comp``).

The paper pre-trains its RBF on (state, control) data from MPC runs. Here: episodes of the
built-in scenario with *other* seeds than the measured ones (other wind/sway phases and noise;
seeds 0, 1, 2 are reserved for measurement and refused), logged, then the
:func:`~ama_pin.control.compensator.fit_compensator` fits the network. Optionally more rounds:
round r > 1 runs MPC + RBF with the weights of round r − 1 (so the data cover the states near the
reference that a poorly tracking plain MPC never visits) and refits on the episodes of the last
``window`` rounds.
The weights are saved with the hash of the scenario and of the arm description
(:mod:`ama_pin.runs.weights`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from ama_pin.control.bootstrap import bootstrap_settings
from ama_pin.control.compensator import Compensator, fit_compensator
from ama_pin.core.errors import ConfigError
from ama_pin.model.robot import Arm, load_arm
from ama_pin.runs.runner import controller_dynamics, controller_settings, run_scenario
from ama_pin.runs.scenario import builtin_scenarios, load_scenario
from ama_pin.runs.weights import compensator_meta, compensator_path

MEASURED_SEEDS = (0, 1, 2)
"""Seeds of the headline runs (README, ``ama run``): never trained or chosen on."""
HELD_OUT_SEEDS = tuple(range(200, 220))
"""Seeds of the results tables' runs (``apps.paper_tables``): never trained or chosen on."""
SELECTION_SEEDS = tuple(range(50, 60))
"""Seeds on which a training recipe is validated and any choice between weights is made."""
DEFAULT_TRAINING_SEEDS = tuple(range(100, 110))
"""Seeds of the training episodes (disjoint from all of the above)."""
RESERVED_SEEDS = {"measured": MEASURED_SEEDS, "held-out": HELD_OUT_SEEDS,
                  "selection": SELECTION_SEEDS}
DEFAULT_ROUNDS = 4   # measured (4 seeds): episode RMS by round 426 → 40 → 0.68 → 0.50 mm
DEFAULT_WINDOW = 2   # fit on the last two rounds (earlier, all rounds: 1.96 mm after round 6)


@dataclass(frozen=True)
class TrainingReport:
    """What a training produced.

    Attributes:
        path: the weights file written (None if not saved).
        seeds: episode seeds used.
        rounds: number of rounds.
        episodes: per episode: round, seed, controller, Cartesian RMS [m].
        fit: the fit's statistics (samples, centres, RMS of fit and target [N·m]).
    """

    path: object
    seeds: tuple[int, ...]
    rounds: int
    episodes: tuple[dict, ...]
    fit: dict


def check_training_seeds(seeds) -> tuple[int, ...]:
    """The seeds as a tuple; a measured, held-out or selection seed (:data:`RESERVED_SEEDS`) or
    a negative one → ConfigError."""
    seeds = tuple(int(s) for s in seeds)
    if not seeds:
        raise ConfigError("--seeds", "expected at least one seed", "argument")
    for kind, reserved in RESERVED_SEEDS.items():
        bad = sorted(set(seeds) & set(reserved))
        if bad:
            raise ConfigError("--seeds", f"seeds {bad} are {kind} seeds ({reserved[0]}–"
                              f"{reserved[-1]}): training on them would leak the data that "
                              "judges the weights", "argument")
    if min(seeds) < 0:
        raise ConfigError("--seeds", f"expected seeds ≥ 0, got {min(seeds)}", "argument")
    return seeds


def train_compensator(name: str = "standard", seeds=DEFAULT_TRAINING_SEEDS, rounds: int = 1,
                      save: bool = True, arm: Arm | None = None,
                      on_episode: Callable[[dict], None] | None = None, scenario=None,
                      window: int | None = None, bootstrap: bool = False):
    """Train the compensator of built-in scenario ``name``; returns (Compensator, TrainingReport).

    Args:
        name: built-in scenario whose weights these are.
        seeds: episode seeds (never 0, 1, 2).
        rounds: 1 = plain-MPC episodes only (the paper); more = DAgger-like refinement rounds.
        save: write ``ama_pin/data/compensator_<name>.npz``.
        arm: the arm (default: the package's).
        on_episode: called after each episode with its summary (progress bars).
        scenario: run this (e.g. shortened) scenario in place of the built-in (tests; the
            weights' metadata still name ``name``).
        window: fit each round on the episodes of the last ``window`` rounds only (None: all),
            so the centres concentrate where the improved controller actually goes.
        bootstrap: round 1 runs the bootstrap instead of plain MPC: MPC + RBF + DOB with the
            empty compensator (an online bias, ``Compensator.empty``) and
            ``control.bootstrap.bootstrap_settings`` (docs/controllers.md); one such round is
            about as good as four plain-MPC-started rounds.
    """

    if name not in builtin_scenarios():
        raise ConfigError("--scenario", f"weights are trained for built-in scenarios only "
                          f"({', '.join(builtin_scenarios())}), got {name!r}", "argument")
    if rounds < 1:
        raise ConfigError("--rounds", f"expected ≥ 1, got {rounds}", "argument")
    seeds = check_training_seeds(seeds)
    arm = arm or load_arm()
    scenario = scenario or load_scenario(name)
    nominal = controller_dynamics(scenario, arm)
    settings = controller_settings(scenario, arm)
    meta = compensator_meta(name, arm)
    if window is not None and window < 1:
        raise ConfigError("--window", f"expected ≥ 1, got {window}", "argument")

    logs, refs, episodes, comp = [], [], [], None
    for r in range(1, rounds + 1):
        run_settings = settings
        if r == 1 and bootstrap:  # the bootstrap recipe: MPC + DOB + an online bias, gentler weights

            controller, comp = "mpc+rbf+dob", Compensator.empty(settings.compensator)
            run_settings = bootstrap_settings(settings)
        else:
            controller = "mpc" if comp is None else "mpc+rbf"
        for seed in seeds:
            result = run_scenario(scenario, controller, seed, arm=arm, compensator=comp,
                                  settings=run_settings)
            logs.append((r, result.log))
            refs.append(result.reference)
            episode = {"round": r, "seed": seed, "controller": controller,
                       "rms_cartesian_m": result.metrics["rms_cartesian_m"]}
            episodes.append(episode)
            if on_episode is not None:
                on_episode(episode)
        used = [log for rr, log in logs if window is None or rr > r - window]
        comp = fit_compensator(used, refs[-len(seeds):], nominal, settings=settings.compensator,
                               meta={**meta, "training_seeds": list(seeds), "rounds": r,
                                     "window": window},
                               dt_s=scenario.control_period_s)
    path = None
    if save:
        path = comp.save(compensator_path(name))
    fit = dict(comp.meta.get("fit", {}))
    return comp, TrainingReport(path, seeds, rounds, tuple(episodes), fit)
