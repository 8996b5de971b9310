"""Studies Q2/Q3 and the timing target: closed-loop runs as independent, seeded sweep jobs.

A run is a :class:`RunSpec`: a built-in scenario, field overrides applied with
``dataclasses.replace`` (dotted paths into the frozen nested scenario), a controller name and a
seed. :func:`closed_loop_job` runs it through ``ama_pin.experiment.assemble.run_scenario`` and returns the
metrics; :func:`ama_pin.experiment.sweep.run_sweep` runs many of them (serially, in processes or on Dask).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ama_pin.core.errors import ConfigError

METRIC_KEYS = ("rms_cartesian_m", "constraint_violations", "qp_failures")


@dataclass(frozen=True)
class RunSpec:
    """One closed-loop run.

    Attributes:
        scenario: a built-in scenario name (``builtin_scenarios()``) or a TOML path.
        controller: "mpc", "mpc+rbf", "ctc+rbf" or "mpc+rbf+dob".
        seed: noise / disturbance seed.
        overrides: ((dotted field path, value), …) of scalar fields, applied to the scenario in
            order, e.g. (("plant.payload_kg", 0.5),). Lists become tuples.
        wind_scale: factor on every wind amplitude of the scenario.
        sway_scale: factor on every drone-sway amplitude of the scenario.
        friction_scale: factor on the viscous and Coulomb friction of the scenario.
        control_points_m: Bézier control points replacing the scenario's (None: keep).
    """

    scenario: str = "standard"
    controller: str = "mpc+rbf"
    seed: int = 0
    overrides: tuple[tuple[str, Any], ...] = ()
    wind_scale: float = 1.0
    sway_scale: float = 1.0
    friction_scale: float = 1.0
    control_points_m: tuple[tuple[float, float, float], ...] | None = None


def replace_path(obj: Any, path: str, value: Any, _full: str | None = None) -> Any:
    """A copy of the frozen nested dataclass ``obj`` with the field at dotted ``path`` = value."""
    full = _full or path
    head, _, rest = path.partition(".")
    if not dataclasses.is_dataclass(obj) or head not in {f.name for f in dataclasses.fields(obj)}:
        names = [f.name for f in dataclasses.fields(obj)] if dataclasses.is_dataclass(obj) else []
        raise ConfigError(full, f"no field {head!r} in {type(obj).__name__} (fields: {names})",
                          "override")
    if rest:
        value = replace_path(getattr(obj, head), rest, value, full)
    elif isinstance(value, list):
        value = _tuples(value)
    return dataclasses.replace(obj, **{head: value})


def _tuples(value):
    return tuple(_tuples(v) for v in value) if isinstance(value, (list, tuple)) else value


def build_scenario(spec: RunSpec):
    """The scenario of a spec: the built-in one with the overrides applied."""
    from ama_pin.experiment.scenario import load_scenario

    scenario = load_scenario(spec.scenario)
    for path, value in spec.overrides:
        scenario = replace_path(scenario, path, value)
    friction = scenario.plant.friction
    friction = dataclasses.replace(friction,
                                   viscous_nm_s_rad=friction.viscous_nm_s_rad * spec.friction_scale,
                                   coulomb_nm=friction.coulomb_nm * spec.friction_scale)
    scenario = dataclasses.replace(
        scenario,
        plant=dataclasses.replace(scenario.plant, friction=friction),
        wind=tuple(dataclasses.replace(w, amplitude_nm=w.amplitude_nm * spec.wind_scale)
                   for w in scenario.wind),
        sway=tuple(dataclasses.replace(s, amplitude=s.amplitude * spec.sway_scale)
                   for s in scenario.sway))
    if spec.control_points_m is not None:
        scenario = replace_path(scenario, "reference.control_points_m", spec.control_points_m)
    return scenario


def closed_loop_job(spec: RunSpec) -> dict:
    """Run one spec; return its metrics (JSON-able) and the run's wall time [s]."""
    from ama_pin.experiment.assemble import prepare_learned_parts, run_scenario
    from ama_pin.experiment.setup import scenario_arm
    from ama_pin.experiment.scenario import load_scenario
    from ama_pin.core.threads import limit_blas_threads

    start = time.perf_counter()
    # One BLAS thread for the whole run (controller set-up included), wherever it runs: the
    # thread count changes the summation order, and an unstable run (plain MPC on the nominal
    # model) amplifies those last bits to ~1e-5 in 0.5 s.
    # The controller is the base scenario's (its learned compensator too, the shipped weights for
    # a built-in): the overrides vary the plant and the path the controller meets, not what it
    # was trained on.
    base = load_scenario(spec.scenario)
    compensator = prepare_learned_parts(base, spec.controller, scenario_arm(base))
    with limit_blas_threads(1):
        result = run_scenario(build_scenario(spec), controller=spec.controller, seed=spec.seed,
                              compensator=compensator)
    metrics, timing = {}, {"run_wall_s": time.perf_counter() - start}
    for key, value in result.metrics.items():
        if np.isscalar(value) or isinstance(value, (list, tuple)):
            (timing if _is_timing(key) else metrics)[key] = value
    return {"metrics": metrics, "timing": timing, "status": result.log.status,
            "n_steps": len(result.log.t_s)}


def _is_timing(key: str) -> bool:
    """Wall-clock measurements: they differ from run to run, the physics does not."""
    return "wall" in key or "time" in key


def reference_of(scenario):
    """The joint reference a scenario's runs track (the runner's, from the planner)."""
    from ama_pin.experiment.setup import make_reference

    return make_reference(scenario)


def standard_reference():
    """The joint reference of the standard scenario."""
    return reference_of(build_scenario(RunSpec()))


def cell_stats(records) -> dict:
    """Median / 95th percentile of the Cartesian RMS, summed violations and QP failures, and
    the failed runs, over the records of one sweep cell."""
    ok = [r for r in records if r.ok]
    rms = np.array([r.result["metrics"]["rms_cartesian_m"] for r in ok], float)
    return {
        "n_runs": len(records),
        "n_failed": len(records) - len(ok),
        "rms_median_m": float(np.median(rms)) if rms.size else None,
        "rms_p95_m": float(np.percentile(rms, 95)) if rms.size else None,
        "rms_max_m": float(np.max(rms)) if rms.size else None,
        "constraint_violations": int(sum(r.result["metrics"]["constraint_violations"] for r in ok)),
        "qp_failures": int(sum(r.result["metrics"]["qp_failures"] for r in ok)),
        "failures": sorted({r.error.splitlines()[0] for r in records if not r.ok}),
    }


def random_paths(n_paths: int, seed: int, template, box_margin_m: float = 0.1,
                 max_step_m: float = 0.25, max_tries: int = 2000):
    """``n_paths`` random cubic Bézier wrist paths that the planner accepts (reachable, clear of
    the singular surfaces by its margin, one branch), seeded.

    P0 is drawn uniformly in the bounding box of the template's control points grown by
    ``box_margin_m``; each next control point is the previous one plus a uniform step in
    [−max_step_m, max_step_m]³. A candidate is kept when ``make_joint_reference`` accepts it.

    Returns:
        (paths, n_rejected): paths as tuples of 4 (x, y, z) tuples [m].
    """
    from ama_pin.core.errors import ConfigError as _ConfigError

    rng = np.random.default_rng(seed)
    pts = np.array(template.reference.control_points_m)
    lo, hi = pts.min(axis=0) - box_margin_m, pts.max(axis=0) + box_margin_m
    paths, rejected = [], 0
    for _ in range(max_tries):
        if len(paths) == n_paths:
            break
        p = [rng.uniform(lo, hi)]
        for _k in range(3):
            p.append(p[-1] + rng.uniform(-max_step_m, max_step_m, 3))
        candidate = tuple(tuple(round(float(c), 4) for c in point) for point in p)
        try:
            reference_of(replace_path(template, "reference.control_points_m", candidate))
        except _ConfigError:  # UnreachableTarget is a ConfigError: not a valid path
            rejected += 1
            continue
        paths.append(candidate)
    if len(paths) < n_paths:
        raise ConfigError("n_paths", f"found only {len(paths)} valid paths in {max_tries} tries",
                          "study")
    return paths, rejected


def rms_values(records) -> list[float]:
    """The Cartesian RMS [m] of the successful runs among ``records``."""
    return [float(r.result["metrics"]["rms_cartesian_m"]) for r in records if r.ok]


def mean_metrics(records) -> dict:
    """Mean over the successful runs of every scalar metric, keys prefixed ``mean_``."""
    ok = [r.result["metrics"] for r in records if r.ok]
    if not ok:
        return {}
    keys = [k for k, v in ok[0].items() if isinstance(v, (int, float)) and not isinstance(v, bool)]
    return {f"mean_{k}": float(np.mean([m[k] for m in ok if m.get(k) is not None]))
            for k in keys if any(m.get(k) is not None for m in ok)}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_sweep(rows: list[dict], title: str, path) -> None:
    """Median (line) and 95th percentile (dashed) Cartesian RMS against the swept value, one
    colour per controller."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 3.8), constrained_layout=True)
    for i, label in enumerate(dict.fromkeys(r["label"] for r in rows)):
        cell = [r for r in rows if r["label"] == label and r["rms_median_m"] is not None]
        x = [r["value"] for r in cell]
        colour = f"C{i}"
        ax.plot(x, [1e3 * r["rms_median_m"] for r in cell], "o-", color=colour, label=label)
        ax.plot(x, [1e3 * r["rms_p95_m"] for r in cell], "--", color=colour, alpha=0.6)
    ax.set_xlabel(title)
    ax.set_ylabel("Cartesian RMS [mm] (— median, -- p95)")
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_distributions(values: dict[str, list[float]], title: str, path) -> None:
    """Box plots of the Cartesian RMS per controller (one point per run)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 3.8), constrained_layout=True)
    labels = list(values)
    ax.boxplot([np.array(values[k]) * 1e3 for k in labels], showfliers=True)
    ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=8)
    ax.set_yscale("log")
    ax.set_ylabel("Cartesian RMS [mm]")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3, which="both")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_rows(rows: list[dict], path) -> None:
    """Bars of the median Cartesian RMS per row, whiskers up to the 95th percentile."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 3.8), constrained_layout=True)
    ok = [r for r in rows if r["rms_median_m"] is not None]
    med = np.array([r["rms_median_m"] for r in ok]) * 1e3
    p95 = np.array([r["rms_p95_m"] for r in ok]) * 1e3
    ax.bar(range(len(ok)), med, color=[f"C{i}" for i in range(len(ok))])
    ax.errorbar(range(len(ok)), med, yerr=[np.zeros_like(med), p95 - med], fmt="none", ecolor="k",
                capsize=4)
    ax.set_xticks(range(len(ok)), [r["label"].replace(", ", "\n") for r in ok], fontsize=8)
    ax.set_ylabel("Cartesian RMS [mm] (bar: median, whisker: p95)")
    ax.set_yscale("log")
    ax.grid(alpha=0.3, axis="y", which="both")
    fig.savefig(path, dpi=110)
    plt.close(fig)
