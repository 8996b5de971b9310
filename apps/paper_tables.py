"""The results tables: the fair comparison, held-out paths and plants, realistic sensing, the
scenario at the limits, both readings of Eq. 8 and the margins — beside the paper's Tables 5–6.

    python -m apps.paper_tables                     # everything: docs/results/paper_tables.md
                                                    # + .json, docs/figures/margins.png, README table
    python -m apps.paper_tables --seeds 200-204 --margin-seeds 200-201 --out /tmp/t --no-readme
    python -m apps.paper_tables --no-run        # the tables from the runs recorded so far
    python -m apps.paper_tables --sections fair,heldout --workers 2

Every controller (``ofmpc`` and ``pid`` — the fair baselines —, the paper's plain ``mpc``, and
``mpc+rbf``, ``ctc+rbf``, ``mpc+rbf+dob`` each with online learning on and off) runs on the
held-out seeds (200–219: never trained or chosen on; the weights were trained on 100–109 and
validated on 50–59, ``python -m apps.ship_weights``), on

- the training path of each built-in scenario (``standard``, ``full-model``, ``aggressive``,
  ``stress``);
- held-out variants of ``standard`` made here (:data:`PATH_VARIANTS`, :data:`PLANT_VARIANTS`:
  other control points, the path reversed, other durations, a heavier payload, heavier links) —
  the compensators were trained on the training path and plant only;
- the motors' own sensor (:func:`sensor_variant`: MIT-mode replies, quantised and filtered);
- the paper's angle convention for Eq. 8 (``[controller] model = "nominal-vertical"``) beside
  the literal reading, for the controllers that need no weights;
- input delays and torque-constant errors (:data:`DELAYS_S`, :data:`GAINS`): the margins.
- on equal terms (section ``equal``): every controller tuned by ``ama tune`` on the nominal and
  on the identified model (:data:`EQUAL_ROWS`), on the training path and the held-out twins of
  :data:`EQUAL_COLUMNS` (other paths, twice the payload, an arm outside the family, Δq/T
  velocity, a 10 ms delay, ±20 % torque constant, MuJoCo).
- on MuJoCo (sections ``mujoco-fair`` and ``mujoco``): every table's MuJoCo column — the same runs with ``[plant]
  engine = "mujoco"`` (:data:`MUJOCO_MARGINS` for the margins); a mean more than 2× from our
  plant's is marked and said why (:data:`MUJOCO_WHY`).

``--reuse-cells FILE`` (a published ``paper_tables.json``) takes every cell this run does not
plan from FILE: ``--sections mujoco-fair,mujoco --reuse-cells docs/results/paper_tables.json``
adds the MuJoCo columns and leaves every other number as published.

The runs go through :func:`ama_pin.experiment.sweep.run_sweep` (a pool of ``--workers`` processes);
each record is kept in ``out/paper_tables_runs.jsonl`` under a key that includes a fingerprint of
the package's code, data and weights, so an interrupted run resumes and a changed code reruns.
Summaries over the seeds: mean, 95th percentile and worst of the Cartesian RMS of the wrist.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import hashlib
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ama_pin.control.kernels import numba_available
from ama_pin.core.errors import AmaError
from ama_pin.core.io import to_jsonable, write_bytes_atomic, write_text_atomic
from ama_pin.core.protocols import Backend
from ama_pin.core.resources import SCENARIO_DIR
from ama_pin.core.verdict import LOST_LAST_1S_RMS_M
from ama_pin.model.robot import load_arm
from ama_pin.experiment.assemble import prepare_learned_parts, run_scenario
from ama_pin.experiment.identified import ensure_identified_model
from ama_pin.experiment.scenario import builtin_scenarios, load_scenario, with_controller_model
from ama_pin.experiment.setup import resolve_settings
from ama_pin.experiment.sweep import job_id, read_records, run_sweep
from ama_pin.experiment.tuning import DEFAULT_TRIALS, find_tuned
from ama_pin.experiment.compensators import HELD_OUT_SEEDS
from ama_pin.experiment.compensators import compensator_path, load_compensator

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "docs" / "results" / "paper_tables"
FIGURE = ROOT / "docs" / "figures" / "margins.png"
README = ROOT / "README.md"
RUNS = ROOT / "out" / "paper_tables_runs.jsonl"
COMPENSATED = ("mpc+rbf", "ctc+rbf", "mpc+rbf+dob")
KERNEL = "compiled" if numba_available() else "python"
"""The control step the runs use: the compiled kernels where numba is installed (equal to the
Python step within 1e-9 N·m, checked by the suite over whole runs), else the Python one."""
ROWS = (("ofmpc", True), ("pid", True), ("mpc", True), ("mpc+rbf", True), ("mpc+rbf", False),
        ("ctc+rbf", True), ("ctc+rbf", False), ("mpc+rbf+dob", True), ("mpc+rbf+dob", False))
"""(controller, online learning) in table order: the fair baselines first."""
PAPER = {  # the paper's Tables 5 and 6
    "mpc": {"rms_cartesian_m": 0.03488, "rms_joint_rad": (0.025439, 0.0078973, 0.022519),
            "rms_joint_vel_rad_s": (0.020767, 0.12112, 0.03774)},
    "mpc+rbf": {"rms_cartesian_m": 0.0096157, "rms_joint_rad": (0.0062576, 0.0038244, 0.0062192),
                "rms_joint_vel_rad_s": (0.0099134, 0.019756, 0.021185)},
}
OTHER_POINTS_M = ((0.40, 0.30, -0.35), (0.55, 0.05, -0.15), (0.50, 0.35, 0.05),
                  (0.25, 0.55, -0.25))
"""A held-out cubic Bézier (not the standard path's points; checked reachable by the planner)."""
PATH_VARIANTS = {
    "training": "the training path (standard's Bézier, 5 s)",
    "reversed": "the training path run backwards (P3 → P0), 5 s",
    "other-points": "another cubic Bézier, " + ", ".join(
        "(" + ", ".join(f"{c:.2f}" for c in p) + ")" for p in OTHER_POINTS_M) + " m, 5 s",
    "fast": "the training path in 3.5 s",
    "slow": "the training path in 7 s",
}
PLANT_VARIANTS = {
    "payload-0.6kg": "payload 0.6 kg (trained on 0.3 kg)",
    "links-x1.3": "link masses and inertias × 1.3 (trained on × 1.15)",
    "outside-family": "a true arm outside the description's family (heavier forearm tube, "
                      "0.25 kg, and elbow motor, 0.40 kg: not one scale on every link plus a "
                      "wrist payload; the identification tests' arm, `real-world`'s)",
    "mujoco": "the same plant integrated by MuJoCo (`[plant] engine = \"mujoco\"`)",
}
OUTSIDE_FAMILY_ARM = SCENARIO_DIR / "arms" / "real_world_arm.toml"
"""The true arm of the ``outside-family`` plant variant."""
DELAYS_S = (0.0, 0.005, 0.010, 0.020)
GAINS = (0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3)
LOST_M = LOST_LAST_1S_RMS_M
"""A run whose last-second RMS exceeds this has lost the path (:mod:`ama_pin.core.verdict`) [m]."""
METRIC_KEYS = ("rms_cartesian_m", "rms_cartesian_last_1s_m", "rms_joint_rad",
               "rms_joint_vel_rad_s", "max_abs_torque_nm", "max_abs_torque_step_nm",
               "constraint_violations", "clipped_steps", "qp_failures",
               "slew_saturation_fraction", "torque_saturation_fraction",
               "slew_limited_step_fraction", "torque_limited_step_fraction", "control_step_us")


@dataclass(frozen=True)
class RunSpec:
    """One closed-loop run of the tables (a sweep job).

    Attributes:
        scenario: built-in scenario whose plant, disturbances and weights are used.
        controller: controller name.
        seed: disturbance seed (held-out seeds only).
        online_learning: the compensator's online update on (True) or frozen.
        path: key of :data:`PATH_VARIANTS`.
        plant: "trained" or a key of :data:`PLANT_VARIANTS`.
        sensor: "ideal", "mit" or "difference" (the ideal sensor with the velocity Δq/T of the
            encoder, ``[sensor] velocity = "difference"``).
        model: "" (the scenario's controller model), another (``nominal-vertical``), or
            "identified": the model identified on the base scenario's plant (one 20 s
            excitation, :func:`~ama_pin.experiment.identified.ensure_identified_model`, stored
            as a learned part), whatever the variant's plant.
        input_delay_s, torque_gain: the plant's actuator margins.
        tuned: the controller's tuned settings of the base scenario on the spec's model
            (``ama tune [--model identified]`` at the documented budget, found in the user
            cache) in place of its defaults (on the nominal model the shipped defaults are
            those).
        fingerprint: code, data and weights the run belongs to (:func:`fingerprint`).
    """

    scenario: str
    controller: str
    seed: int
    online_learning: bool = True
    path: str = "training"
    plant: str = "trained"
    sensor: str = "ideal"
    model: str = ""
    input_delay_s: float = 0.0
    torque_gain: float = 1.0
    tuned: bool = False
    fingerprint: str = ""


def fingerprint() -> str:
    """SHA-256 of what a run executes and reads: the source of every loaded ``ama_pin`` module
    (the library imports at module level, so importing the runner loads all a run uses), the
    package data (weights, scenarios, arm files) and this file."""
    h = hashlib.sha256()
    package = ROOT / "ama_pin"
    files = {Path(m.__file__).resolve() for name, m in list(sys.modules.items())
             if name.split(".")[0] == "ama_pin" and getattr(m, "__file__", None)}
    files |= {p.resolve() for p in (package / "data").rglob("*") if p.is_file()}
    for p in sorted(f for f in files if package in f.parents) + [Path(__file__).resolve()]:
        h.update(str(p.relative_to(ROOT)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def _reversed(points):
    return tuple(reversed(points))


def sensor_variant(scenario):
    """``scenario`` measured by the motors' MIT-mode replies (the ``hardware`` built-in's sensor:
    16/12/12-bit codes over the motors file's ranges, the firmware's velocity and torque filters,
    12-bit torque commands); where this version has no such sensor, the encoder stand-in
    (:class:`DifferencingEncoder`: no Gaussian noise, the backend quantises q instead)."""
    if has_sensor_model():
        return dataclasses.replace(scenario, sensor=load_scenario("hardware").sensor)
    return dataclasses.replace(scenario, noise=dataclasses.replace(
        scenario.noise, q_sigma_rad=0.0, dq_sigma_rad_s=0.0))


ENCODER_STEP_RAD = 25.0 / 2 ** 16
"""The stand-in encoder's resolution: a 16-bit position code over ±12.5 rad (the MIT frame's)."""


class DifferencingEncoder(Backend):
    """A backend wrapper standing in for the motors' sensor: q quantised to
    :data:`ENCODER_STEP_RAD` (round to the bin centre), q̇ = (q_k − q_{k−1}) / T from the
    quantised positions (0 at the start, at rest)."""

    def __init__(self, backend):
        self._backend = backend
        self.name = backend.name
        self.control_period_s = backend.control_period_s
        self.qp_failure_limit = backend.qp_failure_limit
        self._q_prev = None

    def _quantised(self, m, first: bool):
        q = (np.floor(np.asarray(m.q_rad) / ENCODER_STEP_RAD) + 0.5) * ENCODER_STEP_RAD
        dq = np.zeros_like(q) if first else (q - self._q_prev) / self.control_period_s
        self._q_prev = q
        return dataclasses.replace(m, q_rad=q, dq_rad_s=dq)

    def start(self, q_start_rad, tau_hold_nm):
        """Start the wrapped backend; the first measurement quantised, q̇ = 0."""
        return self._quantised(self._backend.start(q_start_rad, tau_hold_nm), True)

    def step(self, tau_nm):
        """Step the wrapped backend; the measurement quantised and differenced."""
        return self._quantised(self._backend.step(tau_nm), False)

    def stop(self, reason: str) -> None:
        """Stop the wrapped backend."""
        self._backend.stop(reason)

    @property
    def stopped(self) -> bool:
        """Whether the wrapped backend is stopped."""
        return self._backend.stopped

    def stats(self) -> dict:
        """The wrapped backend's statistics."""
        return self._backend.stats()


def _variant(name: str, changes: dict) -> dict:
    if name not in changes:
        raise ValueError(f"unknown variant {name!r}; expected one of {', '.join(changes)}")
    return changes[name]


def make_scenario(spec: RunSpec):
    """The scenario of a spec: the built-in with the spec's variants applied."""
    s = load_scenario(spec.scenario)
    ref, plant, ctl = s.reference, s.plant, s.controller
    ref = dataclasses.replace(ref, **_variant(spec.path, {
        "training": {}, "reversed": {"control_points_m": _reversed(ref.control_points_m)},
        "other-points": {"control_points_m": OTHER_POINTS_M}, "fast": {"duration_s": 3.5},
        "slow": {"duration_s": 7.0}}))
    plant = dataclasses.replace(plant, **_variant(spec.plant, {
        "trained": {}, "payload-0.6kg": {"payload_kg": 0.6}, "links-x1.3": {"link_mass_scale": 1.3},
        "outside-family": {"description": str(OUTSIDE_FAMILY_ARM)},
        "mujoco": {"engine": "mujoco"}}))
    plant = dataclasses.replace(plant, input_delay_s=spec.input_delay_s,
                                torque_gain=spec.torque_gain)
    ctl = dataclasses.replace(ctl, online_learning=spec.online_learning)
    if spec.model and spec.model != "identified":
        ctl = dataclasses.replace(ctl, model=spec.model)
    s = dataclasses.replace(s, reference=ref, plant=plant, controller=ctl)
    if spec.model == "identified":
        s = with_controller_model(s, str(identified_model(spec.scenario)))
    if spec.sensor == "difference":
        s = dataclasses.replace(s, sensor=dataclasses.replace(s.sensor, velocity="difference"))
    return sensor_variant(s) if spec.sensor == "mit" else s


@functools.lru_cache(maxsize=None)
def identified_model(name: str) -> Path:
    """The description identified on built-in ``name``'s plant (found in the user cache, else
    identified now: a 20 s excitation and the consistent fit)."""
    return ensure_identified_model(load_scenario(name), load_arm(), quiet=True)


def base_scenario(spec: RunSpec):
    """The unvaried scenario of a spec with its controllers' model: what was tuned on and
    what the compensator was trained on."""
    s = load_scenario(spec.scenario)
    if spec.model == "identified":
        return with_controller_model(s, str(identified_model(spec.scenario)))
    if spec.model:
        return dataclasses.replace(s, controller=dataclasses.replace(s.controller,
                                                                     model=spec.model))
    return s


def run_job(spec: RunSpec) -> dict:
    """Run one spec; the metrics the tables use (a sweep job function)."""
    arm = load_arm()
    scenario = make_scenario(spec)
    compensator = None
    if spec.controller in COMPENSATED and spec.model == "identified":  # trained on that model
        compensator = prepare_learned_parts(base_scenario(spec), spec.controller, arm,
                                            train=False, quiet=True)
    elif spec.controller in COMPENSATED:  # the shipped weights of the training scenario
        compensator = load_compensator(scenario.controller.compensator, arm)
    stand_in = spec.sensor == "mit" and not has_sensor_model()  # the stand-in encoder
    settings = tuned_settings(spec, scenario, arm) if spec.tuned else None
    metrics = run_scenario(scenario, spec.controller, spec.seed, arm=arm, kernel=KERNEL,
                           wrap_backend=DifferencingEncoder if stand_in else None,
                           compensator=compensator, settings=settings).metrics
    return {k: metrics[k] for k in METRIC_KEYS if k in metrics}


def tuned_settings(spec: RunSpec, scenario, arm):
    """The variant's settings with the tuned values of the base scenario on the spec's model
    (the tuning saw the training path and plant only; the twins vary what it did not)."""
    tuned = find_tuned(base_scenario(spec), spec.controller, DEFAULT_TRIALS, arm=arm)
    if tuned is None:
        model = f" --model {spec.model}" if spec.model else ""
        raise AmaError(f"no tuned settings of {spec.controller!r} on {spec.scenario!r}: run "
                       f"`ama tune --controller {spec.controller} --scenario {spec.scenario}"
                       f"{model}`")
    return tuned.settings(resolve_settings(scenario, arm))


def prepare(specs) -> None:
    """What the runs of ``specs`` need and workers must not make at once: the identified
    models, and the compensators trained on them (found in the cache or made now)."""
    arm = load_arm()
    done = set()
    for spec in specs:
        if spec.model != "identified" or spec.scenario in done:
            continue
        done.add(spec.scenario)
        prepare_learned_parts(base_scenario(spec), "mpc+rbf", arm, quiet=True)  # one for all


def has_sensor_model() -> bool:
    """True when scenarios can name the motors' sensor (``[sensor] model = "mit"``)."""
    return "hardware" in builtin_scenarios() and hasattr(load_scenario("hardware"), "sensor")


# --- the jobs of each section -------------------------------------------------------------

EQUAL_CONTROLLERS = ("pid", "ofmpc", "mpc+rbf", "mpc+rbf+dob", "ctc+rbf", "mpc")
"""The equal-terms table's controllers: every one tuned by the same search at the same budget
(``ama tune``), the paper's plain MPC (not tuned) as the paper's row."""
EQUAL_ROWS = tuple((c, m) for c in EQUAL_CONTROLLERS for m in ("", "identified"))
"""(controller, model) of the equal-terms table: each controller on the scenario's (nominal)
model with its shipped defaults (what ``ama tune`` gives on ``standard``), and on the model
identified on the plant with the settings ``ama tune --model identified`` gives."""
EQUAL_COLUMNS = (("training path", {}), ("reversed path", {"path": "reversed"}),
                 ("other points", {"path": "other-points"}),
                 ("payload 0.6 kg", {"plant": "payload-0.6kg"}),
                 ("arm outside the family", {"plant": "outside-family"}),
                 ("Δq/T velocity", {"sensor": "difference"}),
                 ("delay 10 ms", {"input_delay_s": 0.010}), ("torque × 0.8", {"torque_gain": 0.8}),
                 ("torque × 1.2", {"torque_gain": 1.2}), ("MuJoCo", {"plant": "mujoco"}))
"""The held-out twins of the equal-terms table (on ``standard``): what neither the tuning, nor
the compensator's training, nor the identification saw."""

MUJOCO_MARGINS = ((0.010, 1.0), (0.0, 0.8), (0.0, 1.2))
"""(input delay [s], torque gain) of the margins run on MuJoCo too: the equal-terms twins, whose
cells on our plant hold every seed of a cell (not the margin seeds), as these do."""
MUJOCO_SCENARIOS = ("full-model", "aggressive", "world", "hardware", "stress")
"""The other scenarios of section 4 whose tables get a MuJoCo column."""
MUJOCO_WHY: dict[str, str] = {
    "margins": "CTC + RBF with a 10 ms delay is at its stability edge, where whether a run loses "
               "the path turns on the last bits of the arithmetic: the MuJoCo run of seed 201 "
               "gives 11.7 mm with BLAS on one thread (these runs) and 0.89 mm on two; our "
               "plant's run of seed 200 is lost (45 mm) on two threads. Our plant loses 2 of "
               "the 5 runs, MuJoCo none, and the lost runs make the mean: the count of runs "
               "that tip over an edge, not a difference of the engines' dynamics.",
}
"""Why a number changes by more than 2× between the engines, per table (the text under it;
measured when the tables were made)."""

SECTIONS = ("equal", "fair", "eq8", "margins", "heldout", "scenarios", "sensor", "more", "builtins",
            "mujoco-fair", "mujoco")
"""In run order (the sweep runs its jobs in order): the most important first."""


def _rows(spec_kw, seeds, rows=ROWS):
    return [RunSpec(controller=c, online_learning=o, seed=s, **spec_kw) for c, o in rows
            for s in seeds]


def section_specs(section: str, seeds, margin_seeds) -> list[RunSpec]:
    """The runs of one section (without fingerprint), the most telling first. Online learning
    on and off on ``standard`` (training path and held-out variants); elsewhere on only."""
    online = tuple(r for r in ROWS if r[1])
    if section == "equal":
        # every cell's first half of the seeds before any second half (a cut run still covers
        # every cell), the nominal-model rows first
        rows = sorted(EQUAL_ROWS, key=lambda r: r[1] == "identified")
        halves = (tuple(seeds)[:(len(seeds) + 1) // 2], tuple(seeds)[(len(seeds) + 1) // 2:])
        return [RunSpec(scenario="standard", controller=c, model=m, tuned=_equal_tuned(c, m),
                        seed=s, **kw) for half in halves for c, m in rows
                for _, kw in EQUAL_COLUMNS for s in half]
    if section == "fair":
        return _rows({"scenario": "standard"}, seeds)
    if section == "heldout":
        specs = []
        for path in PATH_VARIANTS:
            if path not in ("training", "slow"):
                specs += _rows({"scenario": "standard", "path": path}, seeds)
        return specs + _rows({"scenario": "standard", "plant": "payload-0.6kg"}, seeds)
    if section == "scenarios":
        return [s for n in ("aggressive", "full-model", "stress")
                for s in _rows({"scenario": n}, seeds, online)]
    if section == "builtins":  # the built-in with its own weights not covered above
        return _rows({"scenario": "world"}, seeds, online) if "world" in builtin_scenarios() else []
    if section == "sensor":
        return (_rows({"scenario": "standard", "sensor": "mit"}, seeds)
                + (_rows({"scenario": "hardware"}, seeds, online)
                   if "hardware" in builtin_scenarios() else [])
                + _rows({"scenario": "aggressive", "sensor": "mit"}, seeds, online))
    if section == "eq8":
        plain = (("ofmpc", True), ("pid", True), ("mpc", True))
        return _rows({"scenario": "standard", "model": "nominal-vertical"}, seeds, plain)
    if section == "margins":
        specs = []
        for d in DELAYS_S[1:]:
            specs += _rows({"scenario": "standard", "input_delay_s": d}, margin_seeds, online)
        for g in GAINS:
            if g != 1.0:
                specs += _rows({"scenario": "standard", "torque_gain": g}, margin_seeds, online)
        return specs
    if section == "mujoco-fair":  # section 1's MuJoCo column (and Table 6's MuJoCo rows)
        return _rows({"scenario": "standard", "plant": "mujoco"}, seeds)
    if section == "mujoco":  # every other table's MuJoCo column, the most telling first
        muj = {"plant": "mujoco"}
        specs = _rows({"scenario": "standard", "sensor": "mit", **muj}, seeds)
        for name in MUJOCO_SCENARIOS:
            if name in builtin_scenarios():
                specs += _rows({"scenario": name, **muj}, seeds, online)
        specs += _rows({"scenario": "standard", "model": "nominal-vertical", **muj}, seeds,
                       (("ofmpc", True), ("pid", True), ("mpc", True)))
        for delay, gain in MUJOCO_MARGINS:  # the cell seeds: their twins are the equal twins'
            specs += _rows({"scenario": "standard", "input_delay_s": delay, "torque_gain": gain,
                            **muj}, seeds, online)
        return specs
    if section == "more":  # more held-out cells, after the rest
        return (_rows({"scenario": "standard", "plant": "links-x1.3"}, seeds)
                + _rows({"scenario": "standard", "path": "slow"}, seeds)
                + _rows({"scenario": "full-model", "sensor": "mit"}, seeds, online))
    raise ValueError(section)


# --- summaries ----------------------------------------------------------------------------

def summarise(records: list[dict]) -> dict:
    """Over the seeds of one cell: mean / p95 / worst RMS and the limit counters."""
    ok = [r for r in records if r is not None]
    out = {"n": len(records), "failed": len(records) - len(ok)}
    if not ok:
        return out
    rms = np.array([r["rms_cartesian_m"] for r in ok])
    last = np.array([r["rms_cartesian_last_1s_m"] for r in ok])
    out.update({
        "rms_cartesian_m": {"mean": float(rms.mean()), "p95": float(np.percentile(rms, 95)),
                            "worst": float(rms.max())},
        "lost": int(np.sum(last > LOST_M)) + out["failed"],
        "constraint_violations": int(sum(r["constraint_violations"] for r in ok)),
        "clipped_steps": int(sum(r.get("clipped_steps", 0) for r in ok)),
        "qp_failures": int(sum(r["qp_failures"] for r in ok)),
        "runs_with_violations": int(sum(r["constraint_violations"] > 0 for r in ok)),
    })
    for key in ("slew_limited_step_fraction", "torque_limited_step_fraction",
                "slew_saturation_fraction"):
        if key in ok[0]:
            v = np.array([r[key] for r in ok])
            out[key] = {"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max())}
    for key in ("rms_joint_rad", "rms_joint_vel_rad_s", "max_abs_torque_nm",
                "max_abs_torque_step_nm"):
        v = np.array([r[key] for r in ok])
        out[key] = {"mean": v.mean(axis=0).tolist(), "worst": v.max(axis=0).tolist()}
    steps = np.array([[r["control_step_us"]["median"], r["control_step_us"]["p99"]] for r in ok])
    out["control_step_us"] = {"median": float(np.median(steps[:, 0])),
                              "p99": float(np.median(steps[:, 1]))}
    return out


def cell_key(spec: RunSpec) -> str:
    """The table cell of a run: everything but the seed and the fingerprint."""
    d = dataclasses.asdict(spec)
    d.pop("seed"), d.pop("fingerprint")
    return json.dumps(d, sort_keys=True)


def collect(specs, records) -> dict[str, dict]:
    """{cell key: summary} of the sweep's records."""
    cells: dict[str, dict] = {}
    for spec, rec in zip(specs, records):  # a run listed twice counts once
        cells.setdefault(cell_key(spec), {})[spec.seed] = rec.result if rec.ok else None
    return {k: summarise(list(v.values())) for k, v in cells.items()}


PLANNED: set = set()
"""Cell keys this run asked for: a planned cell without runs reads "not run", another "—"."""


def lookup(cells, **kw) -> dict | None:
    """The summary of the cell with these spec fields (defaults for the others); ``{}`` for a
    planned cell without runs, None for a cell not in the plan."""
    key = cell_key(RunSpec(seed=0, **kw))
    return cells.get(key, {} if key in PLANNED else None)


# --- Markdown -----------------------------------------------------------------------------

def _mm(x) -> str:
    if x is None:
        return "—"
    return f"{x * 1e3:.3g}" if x * 1e3 < 100 else f"{x * 1e3:.0f}"


def _label(ctrl, online) -> str:
    if ctrl not in COMPENSATED:
        return ctrl
    return f"{ctrl}{'' if online else ' (frozen)'}"


EXPECTED_N: dict = {}
"""Seeds per cell of this run, by margin or not ({"cell": n, "margin": n}): cells with fewer
say how many they have."""


def _triple(s, margin: bool = False) -> str:
    if s is None:
        return "—"
    if "rms_cartesian_m" not in s:
        return "not run" if not s else f"all {s['n']} failed"
    r = s["rms_cartesian_m"]
    notes = [f"{s['lost']} lost"] if s.get("lost") else []
    expected = EXPECTED_N.get("margin" if margin else "cell")
    if expected and s["n"] < expected:
        notes.append(f"n = {s['n']}")
    note = f" ({', '.join(notes)})" if notes else ""
    return f"{_mm(r['mean'])} / {_mm(r['p95'])} / {_mm(r['worst'])}{note}"


def _pct(s, key) -> str:
    if not s or key not in s:
        return "—"
    return f"{s[key]['mean'] * 100:.1f}"


def _on_mujoco(kw: dict) -> dict:
    """The spec fields of ``kw``'s cell on MuJoCo."""
    return {**kw, "plant": "mujoco"}


def _off_mujoco(kw: dict) -> dict | None:
    """The spec fields of the same cell on our plant (None: ``kw`` is not a MuJoCo cell)."""
    return {**kw, "plant": "trained"} if kw.get("plant") == "mujoco" else None


def _doubled(ours, theirs) -> bool:
    """Whether two cells' mean RMS differ by more than 2× (either way)."""
    if not (ours and theirs and "rms_cartesian_m" in ours and "rms_cartesian_m" in theirs):
        return False
    a, b = ours["rms_cartesian_m"]["mean"], theirs["rms_cartesian_m"]["mean"]
    return max(a, b) > 2.0 * min(a, b)


def _engine_triple(cells, ctrl, online, kw, margin: bool = False) -> str:
    """A cell's text; a MuJoCo cell more than 2× from our plant's twin marked ‡."""
    s = lookup(cells, controller=ctrl, online_learning=online, **kw)
    base = _off_mujoco(kw)
    twin = lookup(cells, controller=ctrl, online_learning=online, **base) if base else None
    return _triple(s, margin) + (" ‡" if _doubled(twin, s) else "")


def mujoco_notes(cells, key: str, pairs, rows=ROWS) -> list[str]:
    """The lines under a table with MuJoCo cells: the means more than 2× apart between the
    engines (``pairs``: (column title, spec fields on MuJoCo)) and :data:`MUJOCO_WHY` [key]."""
    found = []
    for ctrl, online in rows:
        for title, kw in pairs:
            s = lookup(cells, controller=ctrl, online_learning=online, **kw)
            twin = lookup(cells, controller=ctrl, online_learning=online, **_off_mujoco(kw))
            if _doubled(twin, s):
                found.append(f"{_label(ctrl, online)}{f' ({title})' if title else ''} "
                             f"{_mm(twin['rms_cartesian_m']['mean'])} → "
                             f"{_mm(s['rms_cartesian_m']['mean'])} mm")
    if not found:
        return []
    why = MUJOCO_WHY.get(key, "")
    return ["", "‡ More than 2× between our plant and MuJoCo (mean): " + "; ".join(found) + "."
            + (f" {why}" if why else "")]


def limits_table(cells, kw, rows=ROWS, paper_column: bool = False) -> list[str]:
    """Rows = controllers: RMS on our plant and on MuJoCo, the paper's Table 5
    (``paper_column``), limits and effort (on our plant)."""
    lines = ["| controller | Cartesian RMS [mm] mean / p95 / worst | MuJoCo [mm] | paper [mm] | "
             "violations of its own command (runs) | loop clips | QP failures | steps on "
             "\\|Δu\\| limit [%] | steps on \\|u\\| limit [%] | step median / p99 [µs] |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for ctrl, online in rows:
        s = lookup(cells, controller=ctrl, online_learning=online, **kw)
        paper = PAPER.get(ctrl, {}).get("rms_cartesian_m") if online and paper_column else None
        muj = _engine_triple(cells, ctrl, online, _on_mujoco(kw))
        if not s or "rms_cartesian_m" not in s:
            lines.append(f"| {_label(ctrl, online)} | {_triple(s)} | {muj} | | | | | | | |")
            continue
        lines.append(
            f"| {_label(ctrl, online)} | {_triple(s)} | {muj} | {_mm(paper) if paper else '—'} | "
            f"{s['constraint_violations']} ({s['runs_with_violations']}) | {s['clipped_steps']} | "
            f"{s['qp_failures']} | {_pct(s, 'slew_limited_step_fraction')} | "
            f"{_pct(s, 'torque_limited_step_fraction')} | "
            f"{s['control_step_us']['median']:.0f} / {s['control_step_us']['p99']:.0f} |")
    return lines


def matrix_table(cells, columns, rows=ROWS) -> list[str]:
    """Rows = controllers, columns = (title, spec fields); cells mean / p95 / worst [mm]."""
    lines = ["| controller | " + " | ".join(t for t, _ in columns) + " |",
             "|---|" + "---|" * len(columns)]
    for ctrl, online in rows:
        cells_txt = [_engine_triple(cells, ctrl, online, kw, kw.get("input_delay_s", 0.0) > 0
                                    or kw.get("torque_gain", 1.0) != 1.0)
                     for _, kw in columns]
        lines.append(f"| {_label(ctrl, online)} | " + " | ".join(cells_txt) + " |")
    return lines


_EQUAL_TEXT = {
    "reversed path": "the training path run backwards",
    "other points": "another cubic Bézier",
    "payload 0.6 kg": "twice the payload (all trained, tuned and identified on 0.3 kg)",
    "arm outside the family": PLANT_VARIANTS["outside-family"],
    "Δq/T velocity": "the joint velocity from encoder differences (`[sensor] velocity = "
                     "\"difference\"`), all else as trained",
    "delay 10 ms": "the command reaches the joints 10 ms late",
    "torque × 0.8": "the joints receive 0.8 × the command (a torque-constant error)",
    "torque × 1.2": "1.2 × the command",
    "MuJoCo": "the same plant integrated by MuJoCo (`[plant] engine = \"mujoco\"`), a world "
              "we did not write",
}
"""What each twin of the equal-terms table varies (the doc's column legend)."""


def _equal_tuned(controller: str, model: str) -> bool:
    """Whether an equal-terms row looks its tuned settings up: on the identified model (on the
    nominal one the shipped defaults are the tuned settings; the paper's MPC is not tuned)."""
    return controller != "mpc" and model == "identified"


def equal_table(cells) -> list[str]:
    """Rows = (controller, model), columns = the held-out twins."""
    lines = ["| controller | model | " + " | ".join(t for t, _ in EQUAL_COLUMNS) + " |",
             "|---|---|" + "---|" * len(EQUAL_COLUMNS)]
    for ctrl, model in EQUAL_ROWS:
        label = f"{ctrl} (the paper's)" if ctrl == "mpc" else ctrl
        txt = [_triple(lookup(cells, scenario="standard", controller=ctrl, model=model,
                              tuned=_equal_tuned(ctrl, model), **kw)) for _, kw in EQUAL_COLUMNS]
        lines.append(f"| {label} | {model or 'nominal'} | " + " | ".join(txt) + " |")
    return lines


def _equal_planned() -> bool:
    return any(json.loads(k).get("model") == "identified" for k in PLANNED)


def table6(cells, kw) -> list[str]:
    lines = ["| controller | joint 1 | joint 2 | joint 3 | velocity 1 | velocity 2 | velocity 3 |",
             "|---|---|---|---|---|---|---|"]
    for ctrl, online in ROWS:
        s = lookup(cells, controller=ctrl, online_learning=online, **kw)
        if not s or "rms_joint_rad" not in s:
            continue
        vals = [f"{m:.3g} / {w:.3g}" for key in ("rms_joint_rad", "rms_joint_vel_rad_s")
                for m, w in zip(s[key]["mean"], s[key]["worst"])]
        lines.append(f"| {_label(ctrl, online)} (ours) | " + " | ".join(vals) + " |")
        m = lookup(cells, controller=ctrl, online_learning=online, **_on_mujoco(kw))
        if m and "rms_joint_rad" in m:
            lines.append(f"| {_label(ctrl, online)} (ours, MuJoCo) | " + " | ".join(
                f"{a:.3g} / {w:.3g}" for key in ("rms_joint_rad", "rms_joint_vel_rad_s")
                for a, w in zip(m[key]["mean"], m[key]["worst"])) + " |")
        if ctrl in PAPER and online:
            p = PAPER[ctrl]
            lines.append(f"| {ctrl} (paper) | " + " | ".join(
                f"{v:.5g}" for v in (*p["rms_joint_rad"], *p["rms_joint_vel_rad_s"])) + " |")
    return lines


SCENARIO_TEXT = {
    "full-model": "The controllers use the full Pinocchio model of the nominal arm; its own weights.",
    "aggressive": ("A 6-point path in 4 s with a 0.8 kg payload, full model in the controllers; "
                   "the torque and the slew limit are each meant to be active on ≥ 5 % of the "
                   "steps of the best controller (the columns \"steps on … limit\")."),
    "world": ("The standard path fixed in the world, re-planned each step from the drone's "
              "measured pose; its own weights. Online learning on only."),
    "hardware": ("`standard` measured and actuated by the motors' MIT-mode sensor; its own "
                 "weights, trained on that sensor."),
    "stress": ("Stronger wind and sway and a start torque 5.8 N·m short of holding (the "
               "standard weights): the limits must hold; whole-run RMS is dominated by the "
               "first-second fall. Online learning on only."),
}
SENSOR_TEXT = ("The `hardware` built-in's sensor (`[sensor] model = \"mit\"`: 16-bit position, "
               "12-bit velocity and torque codes over the motors file's ranges, the firmware's "
               "velocity and torque filters, 12-bit torque commands) on each scenario, with the "
               "weights trained on the ideal sensor — except the `hardware` column: the built-in "
               "that is `standard` measured by this sensor, with its own weights trained on it. "
               "The controllers estimate nothing more than on the ideal sensor: their default "
               "q̇ filters (MPCs none, CTC and PID 20 Hz).")
ENCODER_TEXT = ("This version has no model of the motors' sensor (`[sensor] model = \"mit\"`); "
                "the stand-in: q quantised to 16 bits over ±12.5 rad (3.8e-4 rad, read at the "
                "bin centre), q̇ = Δq / T from the quantised positions, no Gaussian noise "
                "(`DifferencingEncoder` in this app). The weights are those trained with the "
                "ideal sensor.")


def markdown(cells, meta) -> str:
    seeds, mseeds = meta["seeds"], meta["margin_seeds"]
    lines = ["# Results: the fair comparison, held-out evaluation, realistic sensing, limits, "
             "margins — beside the paper's Tables 5–6", "",
             "Generated by `python -m apps.paper_tables` — do not edit by hand. Scenarios: "
             "docs/simulation.md; the paper publishes neither its path, nor its disturbances, "
             "nor its model error, so the comparison with its numbers is of orders of magnitude.",
             "",
             f"- **Seeds**: held-out seeds {_span(seeds)} ({len(seeds)} per cell; margins "
             f"{_span(mseeds)}). The weights (`python -m apps.ship_weights`) were trained on "
             "seeds 100–109 and validated on 50–59; no run here uses a training, selection or "
             "headline (0–2) seed.",
             "- **Cells**: Cartesian RMS of the wrist centre over the seeds, **mean / p95 / "
             f"worst** [mm]; \"lost\" counts runs whose last-second RMS exceeds {LOST_M * 1e3:.0f}"
             " mm (or that failed).",
             "- **Rows**: `ofmpc` (MPC + input-disturbance observer, no RBF) and `pid` (PID + "
             "the model's gravity) are the fair baselines; `mpc` is the paper's plain MPC (the "
             "paper's settings); every other controller runs its shipped defaults (what `ama "
             "tune` gives on `standard`); the compensated controllers run with the shipped "
             "weights of the scenario, with the online update on and **frozen** (`[controller] "
             "online_learning = false`).",
             "- **Violations** are counted on each controller's own command before any clip; "
             "\"loop clips\" counts the steps the loop's last-line clamp changed.",
             "- **Steps on a limit**: share of control steps with any joint's \\|Δu\\| (or "
             "\\|u\\|) on its limit, mean over the seeds. Step times come from 2 worker "
             "processes on a shared 2-core machine: medians indicative, p99 mostly the "
             "scheduler.",
             f"- Weights: {', '.join(f'`{k}` {v}' for k, v in meta['weights'].items())}; "
             f"code fingerprint `{meta['fingerprint']}`.", *_comparison_lines(meta),
             "- **MuJoCo** columns and rows: the same runs with `[plant] engine = \"mujoco\"` "
             "(docs/simulation.md: MuJoCo integrates the same arm from its URDF, with its own "
             "RK4, joint damping and dry friction); the controllers, their models and weights "
             "are unchanged. ‡ marks a mean more than 2× from our plant's; the text under the "
             "table says why.", *_reuse_lines(meta), ""]
    if _equal_planned():
        lines += ["## 0. On equal terms — every controller tuned the same way, on two models, "
                  "held-out twins", "",
                  "Every controller tuned by `ama tune` at the same budget "
                  f"({DEFAULT_TRIALS} trials: the same TPE search over its own settings, the "
                  "same objective and limit rule — what the motors receive —, each seed's "
                  "margin twin (5 ms more delay, torque constant × 1.1) required to survive, "
                  "training seeds 30–33, selection seeds 40–43; docs/controllers.md); the "
                  "paper's plain MPC (not tuned, the paper's settings) as the paper's row.", "",
                  "- **Model `nominal`**: the paper's Eq. 8 model, which `standard`'s "
                  "controllers know; every controller with its shipped defaults (what `ama "
                  "tune` gives on `standard`); the compensated controllers on the shipped "
                  "weights of `standard`.",
                  "- **Model `identified`**: the description identified on `standard`'s plant "
                  "from one 20 s closed-loop excitation (`ama identify --excite`: every body "
                  "fitted physically consistent, the description as a prior; docs/identify.md)"
                  ", stored as a learned part; every controller with the settings `ama tune "
                  "--model identified` gives; the compensated controllers on a compensator "
                  "trained on that model (the first-use recipe).",
                  "- **Columns**: the training path, then twins that vary what neither the "
                  "tuning, nor the compensator's training, nor the identification saw — "
                  + "; ".join(f"{t}: {_EQUAL_TEXT[t]}" for t, _ in EQUAL_COLUMNS[1:]) + ".",
                  ""]
        lines += equal_table(cells) + [""]
    lines += ["## 1. The fair comparison — `standard`, training path, ideal sensor", ""]
    lines += limits_table(cells, {"scenario": "standard"}, paper_column=True)
    lines += mujoco_notes(cells, "fair", [("", {"scenario": "standard", "plant": "mujoco"})])
    lines += [""]
    if not set(meta.get("sections", SECTIONS)) - {"equal", "fair", "mujoco-fair"}:  # 0–1 alone
        lines += ["## 7. Table 6 — joint-angle RMS [rad] and joint-velocity RMS [rad/s] (mean / "
                  "worst), `standard`", ""] + table6(cells, {"scenario": "standard"}) + [""]
        return "\n".join(lines) + "\n"
    lines += ["## 2. Held-out paths and plants — `standard`'s weights, ideal sensor", "",
              "The compensators were trained on the training path and plant only.", ""]
    section2 = {k: PLANT_VARIANTS[k] for k in ("payload-0.6kg", "links-x1.3", "mujoco")}
    for key, text in {**PATH_VARIANTS, **section2}.items():
        lines.append(f"- `{key}`: {text}")
    lines.append("")
    cols = [(f"`{p}`", {"scenario": "standard", "path": p}) for p in PATH_VARIANTS]
    cols += [(f"`{p}`", {"scenario": "standard", "plant": p}) for p in section2]
    lines += matrix_table(cells, cols)
    lines += mujoco_notes(cells, "fair", [("", {"scenario": "standard", "plant": "mujoco"})])
    lines += [""]
    lines += ["## 3. Realistic sensing — the motors' own sensor", "",
              SENSOR_TEXT if meta["sensor"] else ENCODER_TEXT, ""]
    cols = [("`standard`, ideal sensor", {"scenario": "standard"}),
            ("`standard`", {"scenario": "standard", "sensor": "mit"}),
            ("`standard` on MuJoCo", {"scenario": "standard", "sensor": "mit", "plant": "mujoco"}),
            ("`hardware` (its own weights, trained on this sensor)", {"scenario": "hardware"}),
            ("`full-model`", {"scenario": "full-model", "sensor": "mit"}),
            ("`aggressive`", {"scenario": "aggressive", "sensor": "mit"})]
    mit_mujoco = [("", {"scenario": "standard", "sensor": "mit", "plant": "mujoco"})]
    lines += matrix_table(cells, cols) + mujoco_notes(cells, "sensor", mit_mujoco)
    lines += ["", "`standard` on this sensor, limits and effort:", ""]
    lines += limits_table(cells, {"scenario": "standard", "sensor": "mit"}) + [""]
    lines += ["## 4. The other scenarios — training paths, ideal sensor, online learning on", ""]
    online = tuple(r for r in ROWS if r[1])
    for name, text in SCENARIO_TEXT.items():
        if name not in builtin_scenarios() or not any(
                json.loads(k)["scenario"] == name and json.loads(k)["sensor"] == "ideal"
                for k in PLANNED):
            continue
        lines += [f"### `{name}`", "", text, ""]
        lines += limits_table(cells, {"scenario": name}, online)
        lines += mujoco_notes(cells, name, [("", {"scenario": name, "plant": "mujoco"})], online)
        lines.append("")
    lines += ["## 5. Eq. 8 read two ways — the controllers without weights on `standard`", "",
              "`nominal`: Eq. 8 literally on the joint angles (G0 ∝ sin q_i); `nominal-vertical`:"
              " the paper's angle convention (each lump's angle from the vertical). The "
              "compensated controllers' weights belong to the literal reading (not retrained).", ""]
    plain = (("ofmpc", True), ("pid", True), ("mpc", True))
    eq8_mujoco = [("literal", {"scenario": "standard", "plant": "mujoco"}),
                  ("angle convention", {"scenario": "standard", "model": "nominal-vertical",
                                        "plant": "mujoco"})]
    lines += matrix_table(cells, [("literal (`nominal`)", {"scenario": "standard"}),
                                  ("angle convention (`nominal-vertical`)",
                                   {"scenario": "standard", "model": "nominal-vertical"})]
                          + [(f"{t} on MuJoCo", kw) for t, kw in eq8_mujoco], plain)
    lines += mujoco_notes(cells, "eq8", eq8_mujoco, plain) + [""]
    lines += ["## 6. Margins — `standard`, training path, online learning on", "",
              f"Seeds {_span(mseeds)} (the 0 ms / × 1.0 column is section 1: seeds "
              f"{_span(seeds)}; 10 ms, × 0.8 and × 1.2 are also twins of section 0: seeds "
              f"{_span(seeds)}, and so are their MuJoCo columns). "
              "Input delay δ: the command reaches the joints δ later. Torque gain g: the joints "
              "receive g × the command (a torque-constant error). Figure: "
              "[margins.png](../figures/margins.png).", ""]
    online = tuple(r for r in ROWS if r[1])
    lines += ["### Input delay", ""]
    delay_mujoco = [(f"{d * 1e3:.0f} ms", _on_mujoco(_margin_kw(d, g)))
                    for d, g in MUJOCO_MARGINS if g == 1.0]
    lines += matrix_table(cells, [(f"{d * 1e3:.0f} ms", _margin_kw(d, 1.0)) for d in DELAYS_S]
                          + [(f"{t} on MuJoCo", kw) for t, kw in delay_mujoco], online)
    lines += mujoco_notes(cells, "margins", delay_mujoco, online) + [""]
    lines += ["### Torque-constant gain", ""]
    gain_mujoco = [(f"× {g:.1f}", _on_mujoco(_margin_kw(d, g)))
                   for d, g in MUJOCO_MARGINS if d == 0.0]
    lines += matrix_table(cells, [(f"× {g:.1f}", _margin_kw(0.0, g)) for g in GAINS]
                          + [(f"{t} on MuJoCo", kw) for t, kw in gain_mujoco], online)
    lines += mujoco_notes(cells, "margins", gain_mujoco, online) + [""]
    lines += ["## 7. Table 6 — joint-angle RMS [rad] and joint-velocity RMS [rad/s] (mean / "
              "worst), `standard`", ""] + table6(cells, {"scenario": "standard"}) + [""]
    return "\n".join(lines) + "\n"


def _comparison_lines(meta) -> list[str]:
    c = meta.get("comparison")
    if not c:
        return []
    return [f"- Checked against the code fingerprint `{c['fingerprint']}`: {c['pairs']} runs "
            f"repeated, largest relative difference of the Cartesian RMS "
            f"{c['max_relative_difference']:.2g}."]


def _reuse_lines(meta) -> list[str]:
    r = meta.get("reused")
    if not r:
        return []
    weights = ", ".join(f"`{k}` {v}" for k, v in r.get("weights", {}).items())
    return [f"- {r['cells']} cells are those published in `{r['file']}` (code fingerprint "
            f"`{r['fingerprint']}`{f', weights {weights}' if weights else ''}; not rerun "
            f"here); the cells of `--sections {','.join(meta['sections'])}` were run at the "
            "fingerprint and weights above"
            + (f"; {r['rerun_cells']} cells of both agree to a relative "
               f"{r['rerun_max_relative_difference']:.2g} in their mean" if r["rerun_cells"]
               else "") + "."]


def _margin_kw(delay, gain) -> dict:
    return {"scenario": "standard", "input_delay_s": delay, "torque_gain": gain}


def _span(seeds) -> str:
    seeds = list(seeds)
    if seeds == list(range(seeds[0], seeds[-1] + 1)) and len(seeds) > 2:
        return f"{seeds[0]}–{seeds[-1]}"
    return ", ".join(map(str, seeds))


# --- margins figure and README ------------------------------------------------------------

def margins_figure(cells, path: Path) -> Path:
    """RMS against input delay and against torque gain, one line per controller (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), sharey=True)
    for ctrl, online in ROWS:
        if not online:
            continue
        for ax, xs, kw in ((axes[0], DELAYS_S, lambda x: {"input_delay_s": x}),
                           (axes[1], GAINS, lambda x: {"torque_gain": x})):
            mean, worst = [], []
            for x in xs:
                s = lookup(cells, scenario="standard", controller=ctrl, **kw(x))
                ok = s and "rms_cartesian_m" in s
                mean.append(s["rms_cartesian_m"]["mean"] * 1e3 if ok else np.nan)
                worst.append(s["rms_cartesian_m"]["worst"] * 1e3 if ok else np.nan)
            scale = 1e3 if ax is axes[0] else 1.0
            line, = ax.plot(np.array(xs) * scale, mean, "o-", label=ctrl)
            ax.plot(np.array(xs) * scale, worst, "v:", color=line.get_color(), alpha=0.6)
    axes[0].set(xlabel="input delay [ms]", ylabel="Cartesian RMS [mm] (o mean, ▽ worst)",
                yscale="log", title="input delay")
    axes[1].set(xlabel="torque gain (plant / controller)", yscale="log",
                title="torque-constant error")
    for ax in axes:
        ax.grid(True, which="both", alpha=0.3)
    axes[1].legend(fontsize=8)
    fig.suptitle("standard scenario, margins (held-out seeds)")
    fig.tight_layout()
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return write_bytes_atomic(path, buf.getvalue())


README_BEGIN, README_END = "<!-- results-table:begin -->", "<!-- results-table:end -->"


def readme_table(cells, meta) -> str:
    """The README's results table: the equal-terms table when it was run, else each
    controller's training-path number beside its held-out twins (reversed path, other points,
    heavier payload, MIT sensor)."""
    if _equal_planned():
        return "\n".join([f"`standard` scenario, every controller tuned by `ama tune` at the same "
                          "budget on the model it runs with, held-out seeds "
                          f"{_span(meta['seeds'])}, Cartesian RMS of the wrist centre, mean / "
                          "p95 / worst [mm] (paper, Table 5: MPC 34.9 mm, MPC + RBF 9.6 mm):",
                          ""] + equal_table(cells))
    cols = [("training path", {"scenario": "standard"}),
            ("reversed path", {"scenario": "standard", "path": "reversed"}),
            ("other points", {"scenario": "standard", "path": "other-points"}),
            ("payload 0.6 kg", {"scenario": "standard", "plant": "payload-0.6kg"})]
    if meta["sensor"]:
        cols.append(("MIT sensor", {"scenario": "standard", "sensor": "mit"}))
    lines = [f"`standard` scenario, held-out seeds {_span(meta['seeds'])}, Cartesian RMS of the "
             "wrist centre, mean / p95 / worst [mm] (paper, Table 5: MPC 34.9 mm, MPC + RBF "
             "9.6 mm):", ""]
    lines += matrix_table(cells, cols)
    return "\n".join(lines)


def update_readme(path: Path, table: str) -> bool:
    """Replace the text between the README's markers with ``table``; False if no markers."""
    text = path.read_text(encoding="utf-8")
    if README_BEGIN not in text or README_END not in text:
        return False
    head, rest = text.split(README_BEGIN, 1)
    _, tail = rest.split(README_END, 1)
    write_text_atomic(path, f"{head}{README_BEGIN}\n{table}\n{README_END}{tail}")
    return True


# --- command line -------------------------------------------------------------------------

def parse_seeds(text: str) -> tuple[int, ...]:
    """"200-219" or "200,201" → seeds."""
    out = []
    for part in text.split(","):
        if "-" in part.strip()[1:]:
            lo, hi = part.split("-", 1)
            out += range(int(lo), int(hi) + 1)
        elif part.strip():
            out.append(int(part))
    return tuple(out)


def compare_runs(specs, records, stored, other_fp) -> dict | None:
    """Each run against the same spec recorded under ``other_fp``: how many pairs, the largest
    relative difference of the Cartesian RMS and the spec where it is (None without ``other_fp``)."""
    if not other_fp:
        return None
    worst, where, pairs = 0.0, None, 0
    for spec, rec in zip(specs, records):
        twin = stored.get(job_id(run_job, dataclasses.replace(spec, fingerprint=other_fp)))
        if twin is None or not (rec.ok and twin.ok):
            continue
        a, b = rec.result["rms_cartesian_m"], twin.result["rms_cartesian_m"]
        pairs += 1
        rel = abs(a - b) / max(abs(b), 1e-12)
        if rel > worst:
            worst, where = rel, cell_key(spec) + f" seed {spec.seed}"
    return {"fingerprint": other_fp, "pairs": pairs, "max_relative_difference": worst,
            "where": where}


def read_published(path, seeds, margin_seeds) -> dict:
    """The published tables ``path`` (a ``paper_tables.json``), checked to hold this run's seeds.

    Raises:
        AmaError: the file's seeds are not this run's (its cells would not be comparable).
    """
    data = json.loads(Path(path).read_text(encoding="utf-8"))
    meta = data["meta"]
    if (tuple(meta["seeds"]), tuple(meta["margin_seeds"])) != (tuple(seeds), tuple(margin_seeds)):
        raise AmaError(f"--reuse-cells {path}: its seeds {_span(meta['seeds'])} (margins "
                       f"{_span(meta['margin_seeds'])}) are not this run's {_span(seeds)} "
                       f"(margins {_span(margin_seeds)}); pass --seeds and --margin-seeds")
    return data


def reuse_cells(cells: dict, data: dict, path) -> dict:
    """Add to ``cells`` (and to the plan) every cell of the published tables ``data`` (read from
    ``path``) that this run did not make; what was reused, and how the cells both hold agree
    (the largest relative difference of the mean RMS), for the header."""
    n, overlap, worst = 0, 0, 0.0
    for cell in data["cells"]:
        key = json.dumps(cell["cell"], sort_keys=True)
        summary = {k: v for k, v in cell.items() if k != "cell"}
        if key not in cells:
            cells[key] = summary
            PLANNED.add(key)
            n += 1
        elif "rms_cartesian_m" in cells[key] and "rms_cartesian_m" in summary:
            a, b = cells[key]["rms_cartesian_m"]["mean"], summary["rms_cartesian_m"]["mean"]
            overlap += 1
            worst = max(worst, abs(a - b) / max(abs(b), 1e-12))
    resolved = Path(path).resolve()
    name = resolved.relative_to(ROOT) if resolved.is_relative_to(ROOT) else Path(path).name
    return {"file": str(name), "fingerprint": data["meta"]["fingerprint"], "cells": n,
            "weights": data["meta"].get("weights", {}),
            "rerun_cells": overlap, "rerun_max_relative_difference": worst}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", default=f"{HELD_OUT_SEEDS[0]}-{HELD_OUT_SEEDS[-1]}",
                        help="held-out seeds of every cell (default 200-219)")
    parser.add_argument("--margin-seeds", default="200-202", help="seeds of the margin cells")
    parser.add_argument("--sections", default=",".join(SECTIONS))
    parser.add_argument("--workers", type=int, default=2, help="sweep processes (default 2)")
    parser.add_argument("--runs", default=str(RUNS), help="JSONL of the run records (resumable)")
    parser.add_argument("--out", default=str(OUT), help="output path without suffix")
    parser.add_argument("--figure", default=str(FIGURE), help="margins figure (PNG)")
    parser.add_argument("--no-readme", action="store_true", help="leave README.md alone")
    parser.add_argument("--fingerprint", default=None,
                        help="use the runs recorded under this code fingerprint (with --no-run: "
                        "tables of an earlier code version, e.g. after a verified merge)")
    parser.add_argument("--compare-with", default=None, metavar="FINGERPRINT",
                        help="compare every run with the same run recorded under FINGERPRINT "
                        "(the largest relative difference of the Cartesian RMS goes into the "
                        "JSON and the tables' header)")
    parser.add_argument("--reuse-cells", default=None, metavar="FILE",
                        help="take every cell this run does not plan from FILE (a published "
                        "paper_tables.json, the same seeds): regenerate some sections only")
    parser.add_argument("--no-run", action="store_true",
                        help="run nothing: the tables from the records already in --runs "
                        "(missing runs are left out and each short cell says its count)")
    args = parser.parse_args(argv)
    seeds, mseeds = parse_seeds(args.seeds), parse_seeds(args.margin_seeds)
    reserved = set(seeds) | set(mseeds)
    if reserved - set(HELD_OUT_SEEDS):
        print(f"paper_tables: seeds {sorted(reserved - set(HELD_OUT_SEEDS))} are not held-out "
              f"seeds ({HELD_OUT_SEEDS[0]}–{HELD_OUT_SEEDS[-1]})", file=sys.stderr)
        return 2
    sections = [s for s in args.sections.split(",") if s]
    try:
        published = (read_published(args.reuse_cells, seeds, mseeds) if args.reuse_cells
                     else None)
    except AmaError as exc:
        print(f"paper_tables: {exc}", file=sys.stderr)
        return 2
    fp = args.fingerprint or fingerprint()
    specs = []
    for section in sections:
        specs += [dataclasses.replace(s, fingerprint=fp)
                  for s in section_specs(section, seeds, mseeds)]
    EXPECTED_N.update(cell=len(seeds), margin=len(mseeds))
    PLANNED.update(cell_key(s) for s in specs)
    if args.no_run:
        stored = read_records(args.runs)
        pairs = [(s, stored[job_id(run_job, s)]) for s in specs if job_id(run_job, s) in stored]
        specs, records = [p[0] for p in pairs], [p[1] for p in pairs]
        n_run, n_reused, wall_s = 0, len(records), 0.0
    else:
        try:
            prepare(specs)
            summary = run_sweep(run_job, specs, out_path=args.runs, workers=args.workers,
                                desc="paper tables")
        except AmaError as exc:
            print(f"paper_tables: {exc}", file=sys.stderr)
            return 1
        records, n_run, n_reused, wall_s = (summary.records, summary.n_run, summary.n_reused,
                                            summary.wall_s)
    cells = collect(specs, records)
    reused = reuse_cells(cells, published, args.reuse_cells) if published else None
    comparison = compare_runs(specs, records, read_records(args.runs), args.compare_with)
    failures = [r.error.splitlines()[0] for r in records if not r.ok]
    weights = {p.name: hashlib.sha256(p.read_bytes()).hexdigest()[:12]
               for p in sorted(compensator_path("standard").parent.glob("*.npz"))}
    meta = {"seeds": seeds, "margin_seeds": mseeds, "fingerprint": fp, "weights": weights,
            "sensor": has_sensor_model(), "kernel": KERNEL, "sections": sections, "runs": len(specs),
            "failed_runs": len(failures), "failures": sorted(set(failures))[:20],
            "sweep_wall_s": wall_s, "comparison": comparison, "reused": reused}
    out = Path(args.out)
    write_text_atomic(out.with_suffix(".json"), json.dumps(to_jsonable(
        {"meta": meta, "paper": PAPER,
         "cells": [{"cell": json.loads(k), **v} for k, v in cells.items()]}), indent=1) + "\n")
    write_text_atomic(out.with_suffix(".md"), markdown(cells, meta))
    written = [out.with_suffix(".md"), out.with_suffix(".json")]
    if "margins" in sections:
        written.append(margins_figure(cells, Path(args.figure)))
    if not args.no_readme and update_readme(README, readme_table(cells, meta)):
        written.append(README)
    print(f"{len(specs)} runs ({n_run} now, {n_reused} reused, "
          f"{len(failures)} failed) in {wall_s:.0f} s; wrote "
          + ", ".join(map(str, written)))
    return 0


__all__ = ["RunSpec", "run_job", "make_scenario", "section_specs", "summarise", "markdown",
           "main"]

if __name__ == "__main__":
    sys.exit(main())
