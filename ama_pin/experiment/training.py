"""Pre-training of the RBF compensator from closed-loop episodes (``ama train-comp``).

The paper pre-trains its RBF on (state, control) data from MPC runs. Here: episodes of the
built-in scenario with *other* seeds than the measured ones (other wind/sway phases and noise;
seeds 0, 1, 2 are reserved for measurement and refused), logged, then the
:func:`~ama_pin.control.compensator.fit_compensator` fits the network. Optionally more rounds:
round r > 1 runs MPC + RBF with the weights of round r − 1 (so the data cover the states near the
reference that a poorly tracking plain MPC never visits) and refits on the episodes of the last
``window`` rounds.
The weights are stored under their key (arm, scenario, settings; :mod:`ama_pin.experiment.weights`)
in the user cache — never into the package; an explicit ``out`` path writes elsewhere (that is
how the shipped weights are deliberately regenerated). :func:`ensure_compensator` finds the
shipped or cached weights of a run, or trains them on first use.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from ama_pin.control.bootstrap import bootstrap_settings
from ama_pin.control.compensator import Compensator, fit_compensator
from ama_pin.control.settings import ControllerSettings, shared_run_settings
from ama_pin.core.cache import ArtifactStore
from ama_pin.core.errors import ConfigError, MissingLearnedPart
from ama_pin.core.progress import progress
from ama_pin.core.resources import SCENARIO_DIR
from ama_pin.core.threads import limit_blas_threads
from ama_pin.model.robot import Arm
from ama_pin.experiment.episode import run_episode
from ama_pin.experiment.setup import (controller_dynamics, make_reference, resolve_settings,
                                      resolve_setup, scenario_arm)
from ama_pin.experiment.scenario import Scenario, load_scenario, scenario_hash, training_scenario
from ama_pin.experiment.weights import (compensator_key, compensator_path, find_compensator,
                                        shipped_compensator_path)

__all__ = ["MEASURED_SEEDS", "DEFAULT_TRAINING_SEEDS", "DEFAULT_ROUNDS", "DEFAULT_WINDOW",
           "TrainingReport", "check_training_seeds", "train_compensator", "ensure_compensator",
           "training_source", "FIRST_USE_RECIPE"]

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
        raise ConfigError("seeds", "expected at least one seed", "argument")
    for kind, reserved in RESERVED_SEEDS.items():
        bad = sorted(set(seeds) & set(reserved))
        if bad:
            raise ConfigError("seeds", f"seeds {bad} are {kind} seeds ({reserved[0]}–"
                              f"{reserved[-1]}): training on them would leak the data that "
                              "judges the weights", "argument")
    if min(seeds) < 0:
        raise ConfigError("seeds", f"expected seeds ≥ 0, got {min(seeds)}", "argument")
    return seeds


def training_source(scenario: Scenario, arm: Arm) -> tuple[str, str | None]:
    """What names the compensator of ``scenario`` on ``arm`` to its trainer: the built-in's name
    or the scenario file, and the arm description file when it is not the scenario's own."""
    builtin = not scenario.source or Path(scenario.source).parent == SCENARIO_DIR
    own = arm.description.source == scenario_arm(scenario).description.source
    return (scenario.name if builtin else str(scenario.source),
            None if own else str(arm.description.source))


def train_compensator(name: str | Path = "standard", seeds=DEFAULT_TRAINING_SEEDS,
                      rounds: int = 1, save: bool = True, arm: Arm | None = None,
                      on_episode: Callable[[dict], None] | None = None, scenario=None,
                      window: int | None = None, bootstrap: bool = False,
                      out: str | Path | None = None, store: ArtifactStore | None = None):
    """Train the compensator of a scenario; returns (Compensator, TrainingReport).

    Args:
        name: built-in scenario name or scenario file whose weights these are.
        seeds: episode seeds (never 0, 1, 2).
        rounds: 1 = plain-MPC episodes only (the paper); more = DAgger-like refinement rounds.
        save: store the weights: under their key in the user cache, or at ``out``.
        arm: the arm (default: the scenario's, else the package's).
        on_episode: called after each episode with its summary (progress bars).
        scenario: run this (e.g. shortened) scenario in place of ``name``'s (tests; the key
            is then this scenario's).
        window: fit each round on the episodes of the last ``window`` rounds only (None: all),
            so the centres concentrate where the improved controller actually goes.
        bootstrap: round 1 runs the bootstrap instead of plain MPC: MPC + RBF + DOB with the
            empty compensator (an online bias, ``Compensator.empty``) and
            ``control.bootstrap.bootstrap_settings`` (docs/controllers.md); one such round is
            about as good as four plain-MPC-started rounds.
        out: write the weights to this file instead of the cache (deliberately, e.g. the
            shipped ``ama_pin/data/compensator_<name>.npz``).
        store: the artifact store (default: the user cache).

    Raises:
        ConfigError: bad seeds/rounds/window; saving without ``out`` a key that the shipped
            (read-only) weights serve.
    """

    if rounds < 1:
        raise ConfigError("rounds", f"expected ≥ 1, got {rounds}", "argument")
    if window is not None and window < 1:
        raise ConfigError("window", f"expected ≥ 1, got {window}", "argument")
    seeds = check_training_seeds(seeds)
    scenario = training_scenario(scenario or load_scenario(name))  # no delay/gain, online
    arm = arm or scenario_arm(scenario)
    settings = resolve_settings(scenario, arm)
    key = compensator_key(scenario, arm, settings)
    if save and out is None and shipped_compensator_path(key, scenario, arm) is not None:
        lender = scenario.controller.compensator
        shipped = compensator_path(lender)
        if lender != scenario.name:   # borrowed: this scenario's episodes are not the lender's
            raise ConfigError("out", f"scenario {scenario.name!r} on the default arm borrows "
                              f"the shipped, read-only weights {shipped.name} of scenario "
                              f"{lender!r} (regenerated by apps.ship_weights for "
                              f"{lender!r}); to train weights of its own pass out=FILE",
                              "argument")
        raise ConfigError("out", f"scenario {scenario.name!r} on the default arm uses the "
                          f"shipped, read-only weights {shipped.name}; to regenerate them "
                          f"deliberately pass out={shipped}", "argument")
    nominal = controller_dynamics(scenario, arm)
    meta = {"scenario": str(name),
            "scenario_sha256": scenario_hash(scenario), "arm_sha256": arm.description.sha256}
    make_reference(scenario, arm)  # the arm's IK networks first (trained now if missing)

    logs, refs, episodes, comp = [], [], [], None
    for r in range(1, rounds + 1):
        run_settings = shared_run_settings(settings)  # the settings of the key, not the tuned
        if r == 1 and bootstrap:  # the bootstrap recipe: MPC + DOB + an online bias, gentler weights

            controller, comp = "mpc+rbf+dob", Compensator.empty(settings.compensator)
            run_settings = bootstrap_settings(settings)
        else:
            controller = "mpc" if comp is None else "mpc+rbf"
        for seed in seeds:
            result = run_episode(resolve_setup(scenario, controller, seed, arm, run_settings,
                                               comp))
            logs.append((r, result.log))
            refs.append(result.reference)
            episode = {"round": r, "seed": seed, "controller": controller,
                       "rms_cartesian_m": result.metrics["rms_cartesian_m"]}
            episodes.append(episode)
            if on_episode is not None:
                on_episode(episode)
        used = [log for rr, log in logs if window is None or rr > r - window]
        with limit_blas_threads(1):  # the fit's sums in one order: the same bytes every time
            comp = fit_compensator(used, refs[-len(seeds):], nominal,
                                   settings=settings.compensator,
                                   meta={**meta, "training_seeds": list(seeds), "rounds": r,
                                         "window": window},
                                   dt_s=scenario.control_period_s)
    path = None
    if save:
        path = comp.save(out) if out is not None else (store or ArtifactStore()).save(key, comp.save)
    fit = dict(comp.meta.get("fit", {}))
    return comp, TrainingReport(path, seeds, rounds, tuple(episodes), fit)


FIRST_USE_RECIPE = {"seeds": DEFAULT_TRAINING_SEEDS, "rounds": DEFAULT_ROUNDS,
                    "window": DEFAULT_WINDOW}
"""The training a first use runs: the ``ama train-comp`` defaults (those of the shipped weights)."""

FIRST_USE_EPISODE_SECONDS = 0.15
"""About how long one training episode takes per simulated second at 100 Hz control here [s/s]
(a 5 s episode ≈ 0.5–1 s on a lightly loaded 2-core machine; proportional to the control rate):
the first-use note's estimate."""


def ensure_compensator(scenario: Scenario, arm: Arm, settings: ControllerSettings, *,
                       scenario_settings: ControllerSettings | None = None, train: bool = True,
                       store: ArtifactStore | None = None, quiet: bool = False,
                       note: Callable[[str], None] | None = None):
    """The compensator of (arm, scenario, settings): shipped, cached, or trained now
    (:data:`FIRST_USE_RECIPE`: the ``ama train-comp`` defaults, seeds 100–109, 4 rounds,
    window 2) and cached — the one policy of every learned part (:mod:`ama_pin.core.cache`).

    Args:
        settings: the run's controller settings.
        scenario_settings: the scenario's own settings on ``arm``, when the caller has resolved
            them (default: resolved here).

    Raises:
        MissingLearnedPart: none stored and ``train`` is False.
        ConfigError: none stored for settings other than the scenario's (a first-use training
            trains the scenario's own).
    """
    store = store or ArtifactStore()
    key = compensator_key(scenario, arm, settings)
    own = compensator_key(scenario, arm, scenario_settings or resolve_settings(scenario, arm))
    found = find_compensator(key, scenario, arm, store, own)
    if found is not None:
        return found
    if key != own:
        raise ConfigError("settings", "no compensator stored for these controller settings; "
                          "pass a compensator or train one with train_compensator", "argument")
    if not train:
        name, description = training_source(scenario, arm)
        raise MissingLearnedPart(
            "compensator", f"no compensator for {key.describe()} (scenario {scenario.name!r}, "
            f"arm {arm.description.source})", f"train it with train_compensator({name!r}, "
            "arm=…) (or pass train=True)", scenario=name, description=description)
    recipe = FIRST_USE_RECIPE
    n = len(recipe["seeds"]) * recipe["rounds"]
    estimate = (n * scenario.reference.duration_s * FIRST_USE_EPISODE_SECONDS
                * 0.01 / scenario.control_period_s)
    (note or _stderr)(f"no compensator for scenario {scenario.name!r} on arm "
                      f"{key.hashes[0][1][:8]}…: training {n} episodes "
                      f"(train_compensator, the first-use recipe), ~{estimate:.0f} s")
    start = time.perf_counter()
    with progress(total=n, desc="train compensator", quiet=quiet) as bar:
        comp, _ = train_compensator(scenario.source or scenario.name, recipe["seeds"],
                                    recipe["rounds"], arm=arm, scenario=scenario,
                                    window=recipe["window"], store=store,
                                    on_episode=lambda ep: bar.update(1))
    comp.meta["train_wall_s"] = time.perf_counter() - start
    return comp


def _stderr(text: str) -> None:
    print(f"ama: {text}", file=sys.stderr, flush=True)
