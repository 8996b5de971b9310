"""Equal tuning for every controller: the same search, budget and objective for each.

    from ama_pin.experiment.tuning import find_or_tune
    tuned = find_or_tune(load_scenario("standard"), "ofmpc", trials=40)
    tuned.settings(base)        # the base settings with the tuned values set
    tuned.overrides             # (("ofmpc.bandwidth_hz", (12.0, 12.0, 12.0)), …)

**Search.** Each controller's own settings (:data:`SEARCH_SPACES`: observer bandwidths, MPC
weights and horizon, PID ω and filter, the RBF's online gain, the CTC's α), searched by Optuna's
TPE sampler with a fixed seed. The first trial is each controller's documented start
(:data:`START`: its hand-picked settings before any tuning), not the current settings, so the
result is a function of (arm, scenario, controller, budget) alone and the shipped defaults can be
what it returns; the search never ends worse on the training seeds than its start. The
scenario's own settings are run on both seed sets beside it, for comparison.
Values are rounded to :data:`SIGNIFICANT_DIGITS` significant digits before they are run.

**Objective** (the same for every controller): the mean over the seeds of the Cartesian RMS of
the wrist [m], where a run that is *lost* (its last-second RMS above :data:`LOST_M`, or stopped)
or that *breaks a limit* costs :data:`PENALTY_M` instead; and each seed is also run on the
*margin twin* (:data:`MARGIN`: 5 ms more input delay, the torque constant × 1.1), which must
survive: a lost or limit-breaking margin run adds :data:`PENALTY_M` to its seed's term (its RMS
is not optimised). Without the twin the search sits on the edge of stability (a PID at
ω = 28.5 rad/s, 30 rad/s unstable: 0.65 mm on its training seeds, one held-out seed in 20 lost).
The limit rule is the same for every controller: what the motors receive (the torque sent,
|u| ≤ u_max and |Δu| ≤ Δu_max, and no torque clamped by the backend) — not the controller's own
command before its clips.

**Seeds.** The search runs on :data:`TRAINING_SEEDS`; the :data:`SELECTED_AMONG` best trials are
run again on :data:`SELECTION_SEEDS` and the best there is the result. Neither set meets the
held-out seeds of the results tables (200–219) nor the compensator's bootstrap seeds (100–109).

**Cheap trials.** Every run uses the compiled control step; ``workers`` (≤ 2) runs a trial's seeds
in parallel processes. The result does not depend on ``workers``.

**An artifact.** The tuned settings are keyed by (arm, scenario, controller, budget) in the
artifact store (kind ``tuned``, :func:`tuned_key`), listed by ``ama cache list``, never written into
the package; the scenario includes its controllers' model (``ama tune --model``). Each controller
is searched in its own settings (``ControllerSettings.pid``, ``.ofmpc``, ``.mpc_rbf``,
``.mpc_rbf_dob``, ``.ctc_rbf``); the shared ones the compensators are trained under are never
searched, so compensated controllers are tuned on the compensator of the scenario's own settings
(the RBF is pre-trained once; the tuned online settings run on it) and tuning leaves its key
alone.
"""

from __future__ import annotations

import json
import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np

from ama_pin.control.factory import COMPENSATED
from ama_pin.control.settings import ControllerSettings
from ama_pin.core.cache import ArtifactKey, ArtifactStore, sha256_of
from ama_pin.core.errors import ConfigError, MissingTunedSettings, RunFailed
from ama_pin.experiment.assemble import prepare_learned_parts, run_scenario
from ama_pin.experiment.scenario import Scenario, scenario_hash
from ama_pin.experiment.setup import resolve_settings, scenario_arm
from ama_pin.experiment.compensators import training_source
from ama_pin.model.robot import Arm, load_arm

__all__ = ["Knob", "SEARCH_SPACES", "TUNABLE", "TRAINING_SEEDS", "SELECTION_SEEDS", "LOST_M",
           "PENALTY_M", "MARGIN", "DEFAULT_TRIALS", "TunedSettings", "failed", "run_cost",
           "margin_cost", "margin_scenario", "tune", "tuned_key",
           "find_tuned", "find_or_tune", "with_overrides", "tuned_run_parts"]

TRAINING_SEEDS = (30, 31, 32, 33)
"""Disturbance seeds the search runs on."""
SELECTION_SEEDS = (40, 41, 42, 43)
"""Seeds the best trials are compared on (the result is the best there)."""
SELECTED_AMONG = 4
"""How many of the best trials (on the training seeds) are run on the selection seeds."""
DEFAULT_TRIALS = 40
"""The documented budget: trials per controller (the shipped defaults were tuned with it)."""
LOST_M = 0.05
"""A run whose last-second Cartesian RMS exceeds this has lost the path [m]."""
PENALTY_M = 0.1
"""What a lost run, a stopped run or a run breaking a limit costs in the mean [m]."""
SIGNIFICANT_DIGITS = 3
"""Tuned values are rounded to this many significant digits."""
SAMPLER_SEED = 0
"""The TPE sampler's seed."""

HORIZONS = {40: (4, 4, 4, 4, 6, 8, 10), 60: (5, 5, 5, 5, 10, 10, 20), 80: (6, 6, 6, 6, 14, 14, 28)}
"""Prediction horizons Np [steps at 100 Hz] the MPC search chooses among, each with its move
blocks (7 blocks, the default's shape, summing to Np)."""
MARGIN = {"input_delay_s": 0.005, "torque_gain": 1.1}
"""The margin twin every trial must survive (``[plant]`` keys): a 5 ms input delay with the
torque constant 10 % high — half the held-out tables' actuator errors (10 ms, ± 20 %), in the
direction that takes stability margin (more delay, more loop gain)."""


@dataclass(frozen=True)
class Knob:
    """One searched setting.

    Attributes:
        setting: the dotted settings field (``"ofmpc.bandwidth_hz"``; ``"X.horizon"`` sets
            ``X.prediction_steps`` and ``X.move_blocks`` from :data:`HORIZONS`).
        low, high: the range (log-uniform) [the field's unit].
        per_joint: three values searched (else one value, set on the three joints of a
            per-joint field).
        choices: a categorical knob's values (``low``/``high`` unused).
    """

    setting: str
    low: float = 0.0
    high: float = 0.0
    per_joint: bool = False
    choices: tuple = ()


def _mpc_weights(own: str) -> tuple[Knob, ...]:
    return (Knob(f"{own}.weight_q", 1e3, 1e7), Knob(f"{own}.weight_dq", 1.0, 1e4),
            Knob(f"{own}.weight_du", 1.0, 1e4), Knob(f"{own}.horizon", choices=tuple(HORIZONS)))


SEARCH_SPACES: dict[str, tuple[Knob, ...]] = {
    "pid": (Knob("pid.bandwidth_rad_s", 3.0, 40.0), Knob("pid.velocity_filter_hz", 5.0, 60.0)),
    "ofmpc": (Knob("ofmpc.bandwidth_hz", 2.0, 40.0, per_joint=True),) + _mpc_weights("ofmpc"),
    "mpc+rbf": _mpc_weights("mpc_rbf") + (Knob("mpc_rbf.online_gain", 0.02, 1.0),),
    "mpc+rbf+dob": _mpc_weights("mpc_rbf_dob") + (Knob("mpc_rbf_dob.online_gain", 0.02, 1.0),
                                                  Knob("mpc_rbf_dob.dob_bandwidth_hz", 1.0, 20.0)),
    "ctc+rbf": (Knob("ctc_rbf.alpha_rad_s", 5.0, 40.0),
                Knob("ctc_rbf.velocity_filter_hz", 5.0, 60.0),
                Knob("ctc_rbf.online_gain", 0.02, 1.0)),
}
"""Each controller's own settings (``ControllerSettings.ofmpc``, ``.pid``, ``.mpc_rbf``,
``.mpc_rbf_dob``, ``.ctc_rbf``), the same kind of knobs for each; the shared settings the
compensators are trained under are never searched (the paper's plain ``mpc`` is kept as the
paper's row, not tuned)."""
_PAPER_MPC = {"weight_q": 1e6, "weight_dq": 1e2, "weight_du": 1e2, "horizon": 60,
              "online_gain": 0.2}
START: dict[str, dict[str, float]] = {
    "pid": {"pid.bandwidth_rad_s": 10.0, "pid.velocity_filter_hz": 20.0},
    "ofmpc": {"ofmpc.bandwidth_hz[0]": 12.0, "ofmpc.bandwidth_hz[1]": 12.0,
              "ofmpc.bandwidth_hz[2]": 12.0, "ofmpc.weight_q": 2e4, "ofmpc.weight_dq": 1e2,
              "ofmpc.weight_du": 1e2, "ofmpc.horizon": 60},
    "mpc+rbf": {f"mpc_rbf.{k}": v for k, v in _PAPER_MPC.items()},
    "mpc+rbf+dob": {**{f"mpc_rbf_dob.{k}": v for k, v in _PAPER_MPC.items()},
                    "mpc_rbf_dob.dob_bandwidth_hz": 4.0},
    "ctc+rbf": {"ctc_rbf.alpha_rad_s": 15.0, "ctc_rbf.velocity_filter_hz": 20.0,
                "ctc_rbf.online_gain": 0.2},
}
"""Each search's first trial (Optuna parameter names): the controller's hand-picked settings
before tuning (ofmpc: 12 Hz and Q_q = 2e4, the values a review found by hand; the compensated
controllers: the paper's settings their compensators are trained under; pid: ω = 10 rad/s)."""
TUNABLE = tuple(SEARCH_SPACES)
"""The controllers ``tune`` accepts."""


@dataclass(frozen=True)
class TunedSettings:
    """The result of a search.

    Attributes:
        controller, scenario: what was tuned, on which scenario (its name).
        trials: the budget.
        overrides: (dotted setting, value) pairs, as ``[controller.settings]`` takes them.
        training_cost_m, selection_cost_m: the objective of the result on the training and the
            selection seeds [m].
        start_training_cost_m, start_selection_cost_m: the same for the scenario's own settings
            (the settings before tuning) [m].
    """

    controller: str
    scenario: str
    trials: int
    overrides: tuple[tuple[str, object], ...]
    training_cost_m: float
    selection_cost_m: float
    start_training_cost_m: float
    start_selection_cost_m: float
    history: tuple[float, ...] = field(default=(), compare=False)

    def settings(self, base: ControllerSettings) -> ControllerSettings:
        """``base`` with the tuned values set."""
        return with_overrides(base, self.overrides)

    def as_dict(self) -> dict:
        """JSON-able."""
        return {"controller": self.controller, "scenario": self.scenario, "trials": self.trials,
                "overrides": {k: v for k, v in self.overrides},
                "training_cost_m": self.training_cost_m,
                "selection_cost_m": self.selection_cost_m,
                "start_training_cost_m": self.start_training_cost_m,
                "start_selection_cost_m": self.start_selection_cost_m,
                "history_m": list(self.history)}

    @staticmethod
    def from_dict(data: dict) -> "TunedSettings":
        """The inverse of :meth:`as_dict` (lists back to tuples)."""
        over = tuple((k, tuple(v) if isinstance(v, list) else v)
                     for k, v in sorted(data["overrides"].items()))
        return TunedSettings(data["controller"], data["scenario"], int(data["trials"]), over,
                             float(data["training_cost_m"]), float(data["selection_cost_m"]),
                             float(data["start_training_cost_m"]),
                             float(data["start_selection_cost_m"]),
                             tuple(data.get("history_m", ())))


def with_overrides(settings: ControllerSettings, overrides) -> ControllerSettings:
    """``settings`` with each (dotted field, value) set (``X.horizon`` → X's Np and blocks)."""
    for key, value in overrides:
        *parents, name = key.split(".")
        if name == "horizon":
            steps = int(value)
            settings = _set(settings, parents, "prediction_steps", steps)
            settings = _set(settings, parents, "move_blocks", HORIZONS[steps])
            continue
        settings = _set(settings, parents, name, value)
    return settings


def _set(obj, parents, name, value):
    if parents:
        return replace(obj, **{parents[0]: _set(getattr(obj, parents[0]), parents[1:], name,
                                                value)})
    current = getattr(obj, name)
    if isinstance(current, tuple) and not isinstance(value, tuple):
        value = (float(value),) * len(current)
    return replace(obj, **{name: value})


def _round(x: float) -> float:
    if x == 0.0:
        return 0.0
    return float(round(x, SIGNIFICANT_DIGITS - 1 - int(math.floor(math.log10(abs(x))))))


def _suggest(trial, knobs) -> tuple[tuple[str, object], ...]:
    """The overrides of one Optuna trial."""
    over = []
    for knob in knobs:
        if knob.choices:
            over.append((knob.setting, trial.suggest_categorical(knob.setting, knob.choices)))
        elif knob.per_joint:
            over.append((knob.setting, tuple(
                _round(trial.suggest_float(f"{knob.setting}[{i}]", knob.low, knob.high, log=True))
                for i in range(3))))
        else:
            over.append((knob.setting,
                         _round(trial.suggest_float(knob.setting, knob.low, knob.high, log=True))))
    return tuple(over)


def failed(metrics: dict, settings: ControllerSettings) -> bool:
    """Whether a run failed the objective's rule: stopped or not completed, lost (its
    last-second RMS above :data:`LOST_M`), not finite, or the motors received a torque beyond
    the limits."""
    if not metrics.get("completed", False) or "rms_cartesian_m" not in metrics:
        return True
    lim = settings.limits
    breach = (max(metrics["max_abs_torque_nm"]) > lim.torque_limit_nm * (1 + 1e-9)
              or max(metrics["max_abs_torque_step_nm"]) > lim.slew_limit_nm * (1 + 1e-6)
              or metrics.get("backend_torque_clamps", 0) > 0)
    lost = metrics["rms_cartesian_last_1s_m"] > LOST_M
    return bool(breach or lost or not np.isfinite(float(metrics["rms_cartesian_m"])))


def run_cost(metrics: dict, settings: ControllerSettings) -> float:
    """The objective's term of one run [m]: its Cartesian RMS, or :data:`PENALTY_M` when it
    :func:`failed`."""
    return PENALTY_M if failed(metrics, settings) else float(metrics["rms_cartesian_m"])


def margin_cost(metrics: dict, settings: ControllerSettings) -> float:
    """The objective's term of one margin-twin run [m]: 0 when it survives, :data:`PENALTY_M`
    when it :func:`failed` (the twin gates, its RMS is not optimised)."""
    return PENALTY_M if failed(metrics, settings) else 0.0


def margin_scenario(scenario: Scenario) -> Scenario:
    """``scenario``'s margin twin: :data:`MARGIN`'s delay added to its input delay, its torque
    constant multiplied by :data:`MARGIN`'s factor."""
    plant = replace(scenario.plant,
                    input_delay_s=scenario.plant.input_delay_s + MARGIN["input_delay_s"],
                    torque_gain=scenario.plant.torque_gain * MARGIN["torque_gain"])
    return replace(scenario, plant=plant)


_WORKER: dict = {}
"""A worker process's run context (set once by :func:`_init_worker`)."""


def _init_worker(scenario: Scenario, arm_path: str, compensator) -> None:
    """A worker's context: the arm reloaded from its file (an Arm does not pickle)."""
    _WORKER.update(scenario=scenario, margin=margin_scenario(scenario), arm=load_arm(arm_path),
                   compensator=compensator)


def _run_one(job) -> float:
    """One run's term: (controller, seed, settings, margin twin or not) in the process's
    context (:func:`run_cost`, or :func:`margin_cost` on the margin twin)."""
    controller, seed, settings, margin = job
    try:
        result = run_scenario(_WORKER["margin" if margin else "scenario"], controller, seed,
                              arm=_WORKER["arm"], settings=settings,
                              compensator=_WORKER["compensator"], kernel="compiled", train=False,
                              quiet=True)
    except RunFailed:
        return PENALTY_M
    return (margin_cost if margin else run_cost)(result.metrics, settings)


def _check(controller: str, trials: int, workers: int) -> None:
    if controller not in SEARCH_SPACES:
        raise ConfigError("controller", f"{controller!r} cannot be tuned; expected one of "
                          f"{', '.join(TUNABLE)}", "argument")
    if trials < 1:
        raise ConfigError("trials", f"expected ≥ 1, got {trials}", "argument")
    if workers not in (1, 2):
        raise ConfigError("workers", f"expected 1 or 2 (the machine's cores), got {workers}",
                          "argument")


def tune(scenario: Scenario, controller: str, trials: int = DEFAULT_TRIALS, *,
         arm: Arm | None = None, workers: int = 1,
         on_trial: Callable[[int, float], None] | None = None) -> TunedSettings:
    """Search ``controller``'s settings on ``scenario`` (module docstring).

    Args:
        trials: the budget (Optuna trials on the training seeds).
        arm: the arm (default: the scenario's).
        workers: processes running a trial's seeds (1 or 2).
        on_trial: called with (trial number, its cost [m]) after each trial.

    Raises:
        ConfigError: a controller without a search space, ``trials`` < 1, ``workers`` not 1 or 2.
    """
    _check(controller, trials, workers)
    import optuna  # optional: the tuner's own dependency

    arm = arm or scenario_arm(scenario)
    base = resolve_settings(scenario, arm)
    comp = prepare_learned_parts(scenario, controller, arm, train=True, quiet=True) \
        if controller in COMPENSATED else None
    knobs = SEARCH_SPACES[controller]
    if workers > 1:
        pool = ProcessPoolExecutor(workers, initializer=_init_worker,
                                   initargs=(scenario, str(arm.description.source), comp))
    else:
        pool = None
        _WORKER.update(scenario=scenario, margin=margin_scenario(scenario), arm=arm,
                       compensator=comp)

    def cost(overrides, seeds) -> float:
        settings = with_overrides(base, overrides)
        jobs = [(controller, s, settings, m) for m in (False, True) for s in seeds]
        costs = list(pool.map(_run_one, jobs)) if pool is not None else list(map(_run_one, jobs))
        return float(np.sum(costs)) / len(seeds)

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(direction="minimize",
                                sampler=optuna.samplers.TPESampler(seed=SAMPLER_SEED))
    study.enqueue_trial(START[controller])
    tried: list[tuple[float, int, tuple]] = []
    try:
        def objective(trial):
            over = _suggest(trial, knobs)
            value = cost(over, TRAINING_SEEDS)
            tried.append((value, trial.number, over))
            if on_trial is not None:
                on_trial(trial.number, value)
            return value

        study.optimize(objective, n_trials=trials)
        ranked = sorted(tried, key=lambda t: (t[0], t[1]))
        unique, seen = [], set()
        for entry in ranked:
            if entry[2] not in seen:
                seen.add(entry[2])
                unique.append(entry)
        finalists = unique[:SELECTED_AMONG]
        scored = [(cost(over, SELECTION_SEEDS), number, value, over)
                  for value, number, over in finalists]
        start = (cost((), TRAINING_SEEDS), cost((), SELECTION_SEEDS))
    finally:
        if pool is not None:
            pool.shutdown()
    selection, _, training, over = min(scored, key=lambda s: (s[0], s[1]))
    return TunedSettings(controller, scenario.name, trials, tuple(sorted(over)), training,
                         selection, start[0], start[1],
                         tuple(t[0] for t in sorted(tried, key=lambda t: t[1])))


def tuned_key(scenario: Scenario, controller: str, trials: int, arm: Arm) -> ArtifactKey:
    """The key of the tuned settings of (arm, scenario, controller, budget); the budget is the
    number of trials with everything that defines the search (seeds, space, objective)."""
    budget = {"trials": trials, "training_seeds": TRAINING_SEEDS,
              "selection_seeds": SELECTION_SEEDS, "selected_among": SELECTED_AMONG,
              "space": [repr(k) for k in SEARCH_SPACES.get(controller, ())],
              "start": START.get(controller, {}),
              "horizons": HORIZONS, "lost_m": LOST_M, "penalty_m": PENALTY_M,
              "margin": MARGIN,
              "digits": SIGNIFICANT_DIGITS, "sampler_seed": SAMPLER_SEED}
    return ArtifactKey("tuned", (("arm", arm.description.content_sha256),
                                 ("scenario", scenario_hash(scenario)),
                                 ("controller", sha256_of(controller)),
                                 ("budget", sha256_of(budget))))


def _read(path: Path) -> TunedSettings:
    with np.load(path, allow_pickle=False) as data:
        return TunedSettings.from_dict(json.loads(str(data["tuned"])))


def find_tuned(scenario: Scenario, controller: str, trials: int = DEFAULT_TRIALS, *,
               arm: Arm | None = None, store: ArtifactStore | None = None) -> TunedSettings | None:
    """The stored tuned settings of (arm, scenario, controller, budget), or None."""
    arm = arm or scenario_arm(scenario)
    path = (store or ArtifactStore()).find(tuned_key(scenario, controller, trials, arm))
    return None if path is None else _read(path)


def find_or_tune(scenario: Scenario, controller: str, trials: int = DEFAULT_TRIALS, *,
                 arm: Arm | None = None, store: ArtifactStore | None = None, workers: int = 1,
                 retune: bool = False, train: bool = True,
                 on_trial: Callable[[int, float], None] | None = None) -> TunedSettings:
    """The stored tuned settings, else :func:`tune` now and store them.

    Raises:
        MissingTunedSettings: none stored and ``train`` is False.
        ConfigError: as :func:`tune`.
    """
    _check(controller, trials, workers)
    arm = arm or scenario_arm(scenario)
    store = store or ArtifactStore()
    if not retune:
        found = find_tuned(scenario, controller, trials, arm=arm, store=store)
        if found is not None:
            return found
    if not train:
        name, description = training_source(scenario, arm)
        raise MissingTunedSettings(f"no tuned settings of {controller!r} on scenario "
                                   f"{scenario.name!r} at {trials} trials",
                                   f"tune them with find_or_tune(scenario, {controller!r}, "
                                   f"{trials}) (or pass train=True)", controller=controller,
                                   trials=trials, scenario=name, description=description,
                                   model=scenario.controller.identified_description
                                   or scenario.controller.model)
    tuned = tune(scenario, controller, trials, arm=arm, workers=workers, on_trial=on_trial)
    text = json.dumps(tuned.as_dict(), sort_keys=True)
    store.save(tuned_key(scenario, controller, trials, arm),
               lambda tmp: np.savez(tmp, tuned=np.array(text)))
    return tuned


def tuned_run_parts(scenario: Scenario, controller: str, trials: int = DEFAULT_TRIALS, *,
                    arm: Arm | None = None, train: bool = True, quiet: bool = False) -> dict:
    """What :func:`~ama_pin.experiment.assemble.assemble` takes to run ``controller`` with its
    tuned settings: ``settings`` (the scenario's with the tuned values) and, for a compensated
    controller, the ``compensator`` of the scenario's own settings (the one tuned on).

    Raises:
        ConfigError: no tuned settings stored and ``train`` is False, or as :func:`tune`.
    """
    arm = arm or scenario_arm(scenario)
    tuned = find_or_tune(scenario, controller, trials, arm=arm, train=train)
    parts = {"settings": tuned.settings(resolve_settings(scenario, arm))}
    if controller in COMPENSATED:
        parts["compensator"] = prepare_learned_parts(scenario, controller, arm, train=train,
                                                     quiet=quiet)
    return parts
