"""Benchmark of the multi-module IK: accuracy, branch preservation and speed, one run.

All timings are medians of repeated runs in the same process, interleaved, so their ratios are
fair even on a shared machine; absolute numbers depend on the load (recorded before and after,
with the CPU's model and ISA flags). The batch is timed on both paths: the compiled kernels
(the default where numba is installed; compiled before the timings, the compile time reported)
and numpy (the oracle).
"""

from __future__ import annotations

import os
import time

import numpy as np

from ama_pin.bench.machine import cpuinfo
from ama_pin.core.rms import rms
from ama_pin.model.kinematics import BRANCHES, wrist_position_closed_form
from ama_pin.model.robot import load_arm
from ama_pin.planning.ik.analytic import analytic_ik, wrap_angle
from ama_pin.planning.ik.batch import (
    BATCH_REFINE,
    GUESS_TOLERANCE_RAD,
    branches_preserved,
    local_tables,
    solve_all_branches,
)
from ama_pin.planning.ik.batch_kernels import batch_kernels_or_none, load_batch_kernels
from ama_pin.planning.ik.features import features
from ama_pin.planning.ik.rbf_ik import load_rbf_ik
from ama_pin.planning.ik.refine import refine_closed_form
from ama_pin.planning.workspace import sample_workspace


def _interleaved_medians_s(fns: dict, repeats: int) -> dict:
    """Median wall time [s] of each callable, run round-robin (one warm-up each) so that a load
    change on the shared machine hits all of them alike."""
    for fn in fns.values():
        fn()
    times = {k: [] for k in fns}
    for _ in range(repeats):
        for k, fn in fns.items():
            start = time.perf_counter()
            fn()
            times[k].append(time.perf_counter() - start)
    return {k: float(np.median(v)) for k, v in times.items()}


def _median_time_s(fn, repeats: int) -> float:
    fn()  # warm-up (allocations, caches)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def benchmark_ik(n_targets: int = 10000, seed: int = 0, band_m: float = 0.02, repeats: int = 9,
                 n_loop: int = 2000, arm=None, ik=None, quick: bool = False) -> dict:
    """Measure the RBF IK against the closed form on random reachable targets.

    Args:
        n_targets: random targets, uniform in the workspace volume, at least ``band_m`` from every
            singular surface.
        seed: random seed.
        band_m: the excluded band around the singular surfaces [m] (default 2 cm).
        repeats: timing repetitions (median reported).
        n_loop: targets for the per-target Python loop (its time is scaled to ``n_targets``).
        arm, ik: the arm and the RBF modules (default: the package's).
        quick: 2,000 targets, 3 repeats, 200 loop targets (a smoke run, not the reported numbers).

    Returns:
        A JSON-able dict: raw RBF RMS per module, refined residuals, branch preservation, timings
        and same-run ratios.
    """

    if quick:
        n_targets, repeats, n_loop = 2000, 3, 200
    arm = arm if arm is not None else load_arm()
    ik = ik if ik is not None else load_rbf_ik(arm)
    geom = arm.geometry
    load_before = _load()
    start = time.perf_counter()
    compiled = batch_kernels_or_none() is not None               # compiled once, not timed
    compile_s = time.perf_counter() - start
    p = sample_workspace(geom, n_targets, np.random.default_rng(seed), band_m)
    exact = analytic_ik(geom, p, BRANCHES).q_rad
    raw_rms = {b: rms(wrap_angle(ik.predict(p, b) - exact[:, j]))
               for j, b in enumerate(BRANCHES)}
    raw_max = {b: float(np.max(np.abs(wrap_angle(ik.predict(p, b) - exact[:, j]))))
               for j, b in enumerate(BRANCHES)}
    q, res_newton = solve_all_branches(ik, geom, p)
    # the residual of the returned angles through the FK itself (not the solver's own number)
    res = _fk_residual(geom, q, p)
    kept = branches_preserved(geom, q)
    same = np.abs(wrap_angle(q - exact)).max()
    q_np, _ = solve_all_branches(ik, geom, p, compiled=False)
    res_np = _fk_residual(geom, q_np, p)

    # timings round-robin in one run: the whole path, its parts, the dense evaluation the local
    # one replaces, and the vectorised closed form
    x = features(p, ik.input_kind)
    fns = {"batch": lambda: solve_all_branches(ik, geom, p),
           "batch_numpy": lambda: solve_all_branches(ik, geom, p, compiled=False),
           "closed": lambda: analytic_ik(geom, p, BRANCHES),
           "dense": lambda: [ik.modules[b].predict_batched(x) for b in BRANCHES]}
    breakdown = {}
    if ik.input_kind == "rhoz":
        tables = local_tables(ik, geom)                          # the bounded float64 evaluation
        guess = local_tables(ik, geom, tolerance_rad=GUESS_TOLERANCE_RAD)  # the batch's float32
        q0 = np.ascontiguousarray(exact.reshape(-1, 3) + 1e-4)
        p_rep = np.repeat(p, 4, axis=0)
        fns["local"] = lambda: guess.evaluate(x, np.float32)
        fns["local_float64"] = lambda: tables.evaluate(x)
        fns["newton"] = lambda: refine_closed_form(geom, q0, p_rep, BATCH_REFINE)
        if compiled:
            fns["local_compiled"] = lambda: guess.evaluate(x, np.float32, compiled=True)
            fns["newton_compiled"] = lambda: _compiled_newton(geom, q0, p_rep)
        cells = tables.cells_of(x)
        kept_per_table = np.array([c.shape[1] for c in tables.coeffs]) / len(tables.branches)
        dense = np.stack([ik.modules[b].predict(x) for b in BRANCHES], axis=1)
        breakdown.update(local_mean_kept_per_cell_and_module=tables.mean_kept,
                         local_mean_kept_per_target_and_module=float(
                             kept_per_table[cells[cells >= 0]].mean()),
                         local_tolerance_rad=tables.tolerance_rad,
                         local_max_abs_diff_to_dense_rad=float(np.abs(
                             tables.evaluate(x) - dense).max()),
                         guess_float32_tolerance_rad=guess.tolerance_rad,
                         guess_float32_mean_kept_per_cell_and_module=guess.mean_kept,
                         guess_float32_max_abs_diff_to_dense_rad=float(np.abs(
                             guess.evaluate(x, np.float32) - dense).max()))
        if compiled:
            breakdown["guess_compiled_max_abs_diff_to_dense_rad"] = float(np.abs(
                guess.evaluate(x, np.float32, compiled=True) - dense).max())
    t = _interleaved_medians_s(fns, repeats)
    t_batch, t_closed = t["batch"], t["closed"]
    breakdown["time_dense_rbf_all4_s"] = t["dense"]
    if "local" in t:
        breakdown.update(time_local_rbf_all4_s=t["local"],
                         time_local_rbf_float64_all4_s=t["local_float64"],
                         time_newton_all4_s=t["newton"],
                         dense_over_local_rbf=t["dense"] / t["local"],
                         local_float64_over_float32=t["local_float64"] / t["local"])
    if "local_compiled" in t:
        breakdown.update(time_local_rbf_compiled_all4_s=t["local_compiled"],
                         time_newton_compiled_all4_s=t["newton_compiled"],
                         local_numpy_over_compiled=t["local"] / t["local_compiled"],
                         newton_numpy_over_compiled=t["newton"] / t["newton_compiled"])
    sub = p[:n_loop]
    t_loop = _median_time_s(lambda: [analytic_ik(geom, x, BRANCHES) for x in sub], 1) * (
        n_targets / len(sub))
    return {
        "n_targets": n_targets, "seed": seed, "band_m": band_m, "input_kind": ik.input_kind,
        "n_centres": {b: ik.modules[b].n_centres for b in BRANCHES},
        "raw_rbf_rms_rad": raw_rms, "raw_rbf_max_abs_rad": raw_max,
        "refined_residual_max_m": float(res.max()),
        "refined_residual_reported_by_solver_max_m": float(res_newton.max()),
        "refined_residual_median_m": float(np.median(res)),
        "refined_max_joint_diff_to_closed_form_rad": float(same),
        "branch_preserved_fraction": {b: float(kept[:, j].mean()) for j, b in enumerate(BRANCHES)},
        "batch_path": "compiled" if compiled else "numpy",
        "batch_compile_s": compile_s if compiled else None,
        "refined_residual_max_numpy_path_m": float(res_np.max()),
        "time_batched_rbf_refined_all4_s": t_batch,
        "time_batched_numpy_path_all4_s": t["batch_numpy"],
        "ratio_numpy_path_to_batched": t["batch_numpy"] / t_batch,
        "time_closed_form_vectorised_all4_s": t_closed,
        "time_closed_form_python_loop_all4_s": t_loop,
        "time_python_loop_measured_on_targets": len(sub),
        "ratio_batched_to_closed_form_vectorised": t_batch / t_closed,
        "ratio_python_loop_to_batched": t_loop / t_batch,
        "timing_repeats": repeats, "breakdown": breakdown,
        "roboticstoolbox": "not installed: Puma560().ikine_a comparison skipped",
        "targets": {"raw_rbf_rms_rad": 1e-4, "refined_residual_m": 1e-12,
                    "branch_preserved_fraction": 1.0, "time_all4_s": 0.03},
        "cpu": cpuinfo(), "load_average_1_5_15min": load_before,
        "load_average_1_5_15min_after": _load(),
    }


def _load() -> list[float]:
    return [float(v) for v in os.getloadavg()] if hasattr(os, "getloadavg") else []


def _fk_residual(geom, q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """|p(q) − p*| (N·B,) [m] of solutions q (N, B, 3) through the closed-form FK."""
    return np.linalg.norm(wrist_position_closed_form(geom, q.reshape(-1, 3))
                          - np.repeat(p, q.shape[1], axis=0), axis=1)


def _compiled_newton(geom, q0: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The compiled batch Newton from guesses q0 (M, 3) (a copy) → residuals (M,) [m]."""
    q, res = q0.copy(), np.empty(len(q0))
    load_batch_kernels().refine(q, target, np.array([geom.a2, geom.a3, geom.d3, geom.d4]),
                                BATCH_REFINE.unchecked_iterations, BATCH_REFINE.max_iterations,
                                BATCH_REFINE.tolerance_m, res)
    return res
