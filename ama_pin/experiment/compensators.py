"""The compensator as a learned part: its key, where its weights live, and its training.

**Key and store.** A compensator depends on the arm (its content,
:func:`~ama_pin.model.description.content_sha256`: geometry, masses, inertias, limits — not
comments or colours), on the scenario (:func:`~ama_pin.experiment.scenario.scenario_hash`: path,
timing, plant, disturbances) and on the controller settings it was trained under
(:func:`settings_sha256`). Its key is these three hashes (:func:`compensator_key`), stored in
every weights file, shipped or cached (:mod:`ama_pin.core.cache`: one format for every learned
part).

- **Shipped** (read-only package data): ``ama_pin/data/compensator_<name>.npz``, trained
  (``apps.ship_weights``) on the built-in scenario ``<name>`` and the default arm with the
  default settings. They serve a run whose key is the one they carry, or a built-in that borrows
  them (:func:`shipped_compensator_path`).
- **Cached** (the user cache): ``compensator/<arm>-<scenario>-<settings>.npz`` for every other
  key; trained on first use (:func:`ensure_compensator`).

:func:`find_compensator` looks a key up in both, in that order.

**Training** (``ama train-comp``). The paper pre-trains its RBF on (state, control) data from MPC
runs. Here: episodes of the built-in scenario with *other* seeds than the measured ones (other
wind/sway phases and noise; seeds 0, 1, 2 are reserved for measurement and refused), logged, then
:func:`~ama_pin.control.compensator.fit_compensator` fits the network. Optionally more rounds:
round r > 1 runs MPC + RBF with the weights of round r − 1 (so the data cover the states near the
reference that a poorly tracking plain MPC never visits) and refits on the episodes of the last
``window`` rounds. The weights are stored under their key in the user cache — never into the
package; an explicit ``out`` path writes elsewhere (that is how the shipped weights are
deliberately regenerated). :func:`ensure_compensator` finds the shipped or cached weights of a
run, or trains them on first use.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from ama_pin.control.bootstrap import bootstrap_settings
from ama_pin.control.compensator import POSITION_FIT_HALF_WIDTH_S, Compensator, fit_compensator
from ama_pin.control.settings import ControllerSettings, shared_run_settings
from ama_pin.core.cache import ArtifactKey, ArtifactStore, read_key, sha256_of
from ama_pin.core.errors import ConfigError, MissingLearnedPart, WeightsMismatch
from ama_pin.core.progress import progress
from ama_pin.core.resources import SCENARIO_DIR, shipped_weights_path
from ama_pin.core.threads import limit_blas_threads
from ama_pin.experiment.episode import run_episode
from ama_pin.experiment.scenario import (Scenario, builtin_scenarios, load_scenario, scenario_hash,
                                         training_scenario)
from ama_pin.experiment.setup import (controller_dynamics, make_reference, resolve_settings,
                                      resolve_setup, scenario_arm)
from ama_pin.model.robot import Arm

__all__ = ["compensator_path", "load_compensator", "settings_sha256", "compensator_key",
           "shipped_compensator_path", "borrows_shipped", "find_compensator", "MEASURED_SEEDS",
           "DEFAULT_TRAINING_SEEDS", "DEFAULT_ROUNDS", "DEFAULT_WINDOW", "TrainingReport",
           "check_training_seeds", "train_compensator", "ensure_compensator", "training_source",
           "FIRST_USE_RECIPE", "fits_positions", "DIFFERENCED_VELOCITY_FIT"]



def compensator_path(name: str, control_period_s: float | None = None) -> Path:
    """The shipped weights file of the compensator trained on built-in scenario ``name``: at its
    own control period (``control_period_s`` None) ``compensator_<name>.npz``; at another
    control period [s] (a shipped rate variant) ``compensator_<name>-<rate>hz.npz``, the rate
    rounded to whole hertz."""
    suffix = "" if control_period_s is None else f"-{1.0 / control_period_s:.0f}hz"
    return shipped_weights_path(f"compensator_{name}{suffix}.npz")


def _own_shipped_path(scenario: Scenario) -> Path:
    """The shipped file of built-in ``scenario.name`` at the scenario's control period: its
    rate variant when one ships for that period, else its own file (which of them serves the
    scenario, if any, its key's scenario hash decides)."""
    variant = compensator_path(scenario.name, scenario.control_period_s)
    return variant if variant.is_file() else compensator_path(scenario.name)


def load_compensator(name: str, arm: Arm) -> Compensator:
    """The shipped compensator of built-in scenario ``name``, checked against the key of that
    built-in on ``arm`` with its settings.

    Raises:
        WeightsMismatch: missing file, or trained for another scenario version, arm or settings.
    """
    path = compensator_path(name)
    if not path.is_file():
        raise WeightsMismatch("compensator", f"no pre-trained weights {path.name}; train them with "
                              f"train_compensator({name!r}, out=…)", str(path))
    scenario = load_scenario(name)
    key = compensator_key(scenario, arm, resolve_settings(scenario, arm))
    if shipped_compensator_path(key, scenario, arm) != path:
        raise WeightsMismatch("compensator", f"{path.name} was trained for another version of "
                              f"scenario {name!r} or another arm (key "
                              f"{ArtifactKey.from_dict(read_key(path)).describe()}, this run "
                              f"{key.describe()}); regenerate it with apps.ship_weights",
                              str(path))
    return Compensator.load(path)


SETTINGS_OMITTED_AT_DEFAULT = ("state_estimator",)
"""Controller-settings fields added after weights were shipped: left out of the settings hash at
their default, so the settings of every existing scenario hash as before."""
_DEFAULT_SETTINGS = ControllerSettings()
SETTINGS_THE_TRAINING_NEVER_READS = ("kernel", "ofmpc", "pid", "mpc_rbf", "mpc_rbf_dob", "ctc_rbf")
"""Controller-settings fields outside the settings hash: the compiled step computes what the
Python one does, and the compensator's training runs only the MPCs with and without the RBF
(never ``ofmpc`` or ``pid``) on the shared settings
(:func:`~ama_pin.control.settings.shared_run_settings`: never on the compensated controllers' own
run settings), so their tuning leaves every compensator's key alone."""


DIFFERENCED_VELOCITY_FIT = ("q̇ and q̈ from a quadratic fit of the positions over "
                            f"±{POSITION_FIT_HALF_WIDTH_S:g} s")
"""How a compensator trained on a differenced velocity (:func:`fits_positions`) is fitted
(:func:`~ama_pin.control.compensator.training_set` with ``positions_only``); its name is part of
such a compensator's key, so that weights fitted otherwise (from the difference of Δq/T) are
never found for it. Change the text when that fit changes."""


def fits_positions(scenario: Scenario) -> bool:
    """Whether the compensator of ``scenario`` is fitted from the positions alone: its sensor's
    velocity is the encoder's difference (``[sensor] velocity = "difference"``)."""
    return scenario.sensor.velocity == "difference"


def settings_sha256(settings) -> str:
    """SHA-256 of the controller settings (every field of the settings dataclass but
    :data:`SETTINGS_THE_TRAINING_NEVER_READS`;
    fields added after weights were shipped, :data:`SETTINGS_OMITTED_AT_DEFAULT`, only when they
    differ from their default)."""
    fields = dataclasses.asdict(settings)
    for name in SETTINGS_THE_TRAINING_NEVER_READS:
        fields.pop(name, None)
    for name in SETTINGS_OMITTED_AT_DEFAULT:
        if getattr(settings, name, None) == getattr(_DEFAULT_SETTINGS, name):
            fields.pop(name, None)
    return sha256_of(fields)


def compensator_key(scenario: Scenario, arm: Arm, settings: ControllerSettings) -> ArtifactKey:
    """The key of the compensator of (arm, scenario, settings) (the run's settings:
    :func:`~ama_pin.experiment.setup.resolve_settings`). The scenario's evaluation-only keys
    (input delay, torque gain, online learning) are not part of it
    (:func:`~ama_pin.experiment.scenario.training_scenario`): a frozen run is keyed by the
    online gain it was trained with."""
    view = training_scenario(scenario)
    if not scenario.controller.online_learning:  # frozen: the weights of the online run
        online = resolve_settings(view, arm).compensator.online_gain
        settings = dataclasses.replace(settings, compensator=dataclasses.replace(
            settings.compensator, online_gain=online))
    fit = (("fit", sha256_of(DIFFERENCED_VELOCITY_FIT)),) if fits_positions(view) else ()
    return ArtifactKey("compensator", (("arm", arm.description.content_sha256),
                                       ("scenario", scenario_hash(view)),
                                       ("settings", settings_sha256(settings))) + fit)


def shipped_compensator_path(key: ArtifactKey, scenario: Scenario, arm: Arm,
                             own: ArtifactKey | None = None) -> Path | None:
    """The shipped weights that serve ``key`` (a run of ``scenario`` on ``arm``), or None.

    They are those of the built-in scenario that the scenario's ``[controller] compensator``
    names, and serve a run with the scenario's own settings (``own``: the key of those, default
    derived here) that is that built-in, unvaried, on the arm they carry — whatever settings
    they were trained under (their key records them; a change of the defaults ships new
    weights, ``apps.ship_weights``) — or another built-in, unvaried, that borrows them
    (``stress`` and ``world`` name ``standard``: the same model error) with the same arm and
    settings as the lender's own (:func:`borrows_shipped`)."""
    name = scenario.controller.compensator
    if name not in builtin_scenarios():
        return None
    path = _own_shipped_path(scenario) if name == scenario.name else compensator_path(name)
    if not path.is_file():
        return None
    if key != (own or compensator_key(scenario, arm, resolve_settings(scenario, arm))):
        return None
    mine = dict(key.hashes)
    theirs = dict(ArtifactKey.from_dict(read_key(path)).hashes)
    if mine["arm"] != theirs["arm"]:
        return None
    if name == scenario.name:
        return path if mine["scenario"] == theirs["scenario"] else None
    lender = load_scenario(name)
    return path if borrows_shipped(key, scenario.name, compensator_key(
        lender, arm, resolve_settings(lender, arm))) else None


def borrows_shipped(key: ArtifactKey, name: str, lender: ArtifactKey) -> bool:
    """Whether ``key`` is that of built-in scenario ``name`` unvaried (its own scenario hash),
    ``name`` names another built-in's compensator, and the lender's key ``lender`` has the same
    arm and controller settings."""
    mine, theirs = dict(key.hashes), dict(lender.hashes)
    return (_unvaried_builtin(name, mine["scenario"]) is not None
            and all(mine[part] == theirs[part] for part in ("arm", "settings")))


def _unvaried_builtin(name: str, scenario_sha256: str) -> Scenario | None:
    """Built-in scenario ``name`` when it borrows another's compensator and hashes (as trained)
    to ``scenario_sha256``, else None."""
    if name not in builtin_scenarios():
        return None
    builtin = load_scenario(name)
    if builtin.controller.compensator == name:
        return None
    return builtin if scenario_hash(training_scenario(builtin)) == scenario_sha256 else None


def find_compensator(key: ArtifactKey, scenario: Scenario, arm: Arm,
                     store: ArtifactStore | None = None,
                     own: ArtifactKey | None = None) -> Compensator | None:
    """The shipped or cached compensator of ``key`` (the key of a run of ``scenario`` on
    ``arm``; ``own``: the key of the scenario's own settings, :func:`shipped_compensator_path`),
    or None when none is stored.

    Raises:
        WeightsMismatch: a stored file that does not hold the key.
    """
    shipped = shipped_compensator_path(key, scenario, arm, own)
    return _load((store or ArtifactStore()).lookup(key, shipped))


def _load(path: Path | None) -> Compensator | None:
    return None if path is None else Compensator.load(path)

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
    shipped = shipped_compensator_path(key, scenario, arm) if save and out is None else None
    if shipped is not None:
        lender = scenario.controller.compensator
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
                                   dt_s=scenario.control_period_s,
                                   positions_only=fits_positions(scenario))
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
