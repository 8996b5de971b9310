"""The QP workspace against a brute-force active-set solve and the KKT conditions."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest

from ama_pin.control.linear_model import prediction_model
from ama_pin.control.mpc_problem import MPCProblem, QPTerms
from ama_pin.control.mpc_qp import QPWorkspace
from ama_pin.control.settings import LimitSettings, MPCSettings
from ama_pin.control.factory import make_controller
from ama_pin.core.threads import limit_blas_threads
from ama_pin.model.robot import load_arm
from ama_pin.experiment.setup import make_plant, make_sim_backend
from ama_pin.experiment.loop import run_closed_loop
from ama_pin.experiment.setup import (controller_dynamics, controller_settings, make_reference, start_torque)
from ama_pin.experiment.scenario import load_scenario


def brute_force_qp(h, g, c, lo, up):
    """Minimum of ½xᵀHx + gᵀx s.t. lo ≤ Cx ≤ up by enumerating every active set (small cases)."""
    best, best_x = np.inf, None
    n = len(g)
    for k in range(0, n + 1):
        for active in itertools.combinations(range(len(c)), k):
            for sides in itertools.product((0, 1), repeat=k):
                a = c[list(active)]
                b = np.array([(lo, up)[s][i] for i, s in zip(active, sides)])
                kkt = np.block([[h, a.T], [a, np.zeros((k, k))]])
                try:
                    sol = np.linalg.solve(kkt, np.concatenate([-g, b]))
                except np.linalg.LinAlgError:
                    continue
                x = sol[:n]
                if np.all(c @ x >= lo - 1e-9) and np.all(c @ x <= up + 1e-9):
                    val = 0.5 * x @ h @ x + g @ x
                    if val < best - 1e-12:
                        best, best_x = val, x
    return best_x


def random_small_qps(seed: int, n_cases: int):
    """Random 3-variable QPs with 5 two-sided inequalities sharing one C: (C, a list of
    (H, g, lo, up, the enumerated optimum))."""
    rng = np.random.default_rng(seed)
    c = rng.standard_normal((5, 3))
    cases = []
    for _ in range(n_cases):
        a = rng.standard_normal((3, 3))
        h = a @ a.T + 0.5 * np.eye(3)
        g = 3.0 * rng.standard_normal(3)
        lo, up = -rng.uniform(0.1, 1.0, 5), rng.uniform(0.1, 1.0, 5)
        cases.append((h, g, lo, up, brute_force_qp(h, g, c, lo, up)))
    return c, cases


def n_with_active_rows(c, cases) -> int:
    """How many of the cases have a row of C on a bound at the optimum."""
    return sum(int(np.any(np.isclose(c @ x, lo) | np.isclose(c @ x, up)))
               for _, _, lo, up, x in cases)


def test_small_qp_matches_enumeration():
    """Random 3-variable QPs with 5 two-sided inequalities: ProxQP equals the enumerated optimum."""
    c, cases = random_small_qps(4, 6)
    ws = QPWorkspace(c, max_iter=1000, eps_abs=1e-10)
    for h, g, lo, up, exact in cases:
        sol = ws.solve(QPTerms(h, g, lo, up))
        assert sol.ok
        np.testing.assert_allclose(sol.x, exact, atol=1e-6)


def test_mpc_qp_satisfies_kkt_with_active_limits(full_dyn, kit):
    """The MPC's QP at a state far from a fast reference: primal feasible, stationary, complementary."""
    settings = MPCSettings()
    problem = MPCProblem(settings, LimitSettings(torque_limit_nm=2.0))
    q, dq = kit.Q0, np.array([0.5, -0.3, 0.2])
    u_prev = np.clip(full_dyn.gravity(q), -1.9, 1.9)
    model = prediction_model(full_dyn, q, dq, u_prev, np.zeros(3), settings.dt_s)
    pred = problem.condense(model)
    x_ref = np.tile(np.concatenate([q + 0.4, np.zeros(3)]), (settings.prediction_steps, 1))
    terms = problem.qp_terms(pred, model.x0, x_ref, u_prev)
    ws = QPWorkspace(problem.constraint_matrix, max_iter=1000, eps_abs=1e-10)
    sol = ws.solve(terms)
    assert sol.ok
    c, x = problem.constraint_matrix, sol.x
    cx = c @ x
    assert np.all(cx >= terms.lower - 1e-8) and np.all(cx <= terms.upper + 1e-8)
    z = np.array(ws._qp.results.z)           # proxsuite: z > 0 at the upper bound, < 0 at the lower
    np.testing.assert_allclose(terms.hessian @ x + terms.gradient + c.T @ z, 0.0, atol=1e-6)
    at_up, at_lo = cx >= terms.upper - 1e-7, cx <= terms.lower + 1e-7
    assert np.all(z[~(at_up | at_lo)] == 0.0) or np.abs(z[~(at_up | at_lo)]).max() < 1e-7
    assert np.all(z[at_up] >= -1e-7) and np.all(z[at_lo] <= 1e-7)
    assert np.any(at_up | at_lo)           # the case does exercise active constraints


def test_warm_started_solves_agree_with_cold(full_dyn, kit):
    """Solving a perturbed QP warm (after a first solve) gives the cold-start solution."""
    settings = replace(MPCSettings(), eps_abs=1e-10)
    problem = MPCProblem(settings, LimitSettings())
    q = kit.Q0
    u_prev = full_dyn.gravity(q)
    warm = QPWorkspace(problem.constraint_matrix, max_iter=1000, eps_abs=1e-10)
    for shift in (0.05, 0.06, 0.2):
        model = prediction_model(full_dyn, q, np.zeros(3), u_prev, np.zeros(3), settings.dt_s)
        pred = problem.condense(model)
        x_ref = np.tile(np.concatenate([q + shift, np.zeros(3)]), (settings.prediction_steps, 1))
        terms = problem.qp_terms(pred, model.x0, x_ref, u_prev)
        cold = QPWorkspace(problem.constraint_matrix, max_iter=1000, eps_abs=1e-10).solve(terms)
        np.testing.assert_allclose(warm.solve(terms).x, cold.x, atol=1e-6)


def test_block_end_torque_rows_give_the_every_step_solution(full_dyn, kit):
    """With the torque limit active, the block-end rows and one row per step give the same optimum."""
    q, dq = kit.Q0, np.zeros(3)
    u_prev = np.full(3, -1.9)
    sols = []
    for rows in ("block_ends", "every_step"):
        settings = replace(MPCSettings(), torque_rows=rows)
        problem = MPCProblem(settings, LimitSettings(torque_limit_nm=2.0))
        model = prediction_model(full_dyn, q, dq, u_prev, np.zeros(3), settings.dt_s)
        pred = problem.condense(model)
        x_ref = np.tile(np.concatenate([q - 0.4, np.zeros(3)]), (settings.prediction_steps, 1))
        terms = problem.qp_terms(pred, model.x0, x_ref, u_prev)
        sol = QPWorkspace(problem.constraint_matrix, max_iter=1000, eps_abs=1e-10).solve(terms)
        assert sol.ok
        torques = u_prev + (problem.move_sum @ sol.x).reshape(-1, 3)   # every step of the horizon
        assert np.abs(torques).max() <= 2.0 + 1e-7
        sols.append(sol.x)
    assert np.abs(torques).max() > 2.0 - 1e-6                     # the limit is active
    np.testing.assert_allclose(sols[0], sols[1], atol=1e-6)


def test_polish_gives_the_exact_optimum_where_proxqp_stops_early():
    """With a loose tolerance ProxQP is off by ~1e-4; the polished answer is the enumerated
    optimum to rounding (and the unpolished one is not)."""
    c, cases = random_small_qps(7, 8)
    loose = QPWorkspace(c, max_iter=1000, eps_abs=1e-3)
    polished = QPWorkspace(c, max_iter=1000, eps_abs=1e-3, polish=True)
    worst_raw = worst_pol = 0.0
    for h, g, lo, up, exact in cases:
        raw = loose.solve(QPTerms(h, g, lo, up))
        pol = polished.solve(QPTerms(h, g, lo, up))
        assert raw.ok and pol.ok
        worst_raw = max(worst_raw, np.abs(raw.x - exact).max())
        worst_pol = max(worst_pol, np.abs(pol.x - exact).max())
    assert n_with_active_rows(c, cases) >= 4
    assert worst_pol < 1e-12 < 1e-7 < worst_raw


def test_a_reused_mpc_runs_like_a_fresh_one():
    """reset() drops the QP warm start: two runs of one controller give the same torques."""
    arm = load_arm()
    scenario = load_scenario("stress")        # the QP is active on most steps
    scenario = replace(scenario, reference=replace(scenario.reference, duration_s=1.5))
    ctl = make_controller("mpc", controller_dynamics(scenario, arm), arm,
                          controller_settings(scenario, arm))
    ref = make_reference(scenario, arm)
    logs = []
    for _ in range(2):
        plant = make_plant(scenario, 0, arm)
        u0 = start_torque(scenario, plant, ctl.dynamics, ref.q_rad[0])
        with limit_blas_threads(1):  # as every run: a threaded BLAS sums in a varying order
            logs.append(run_closed_loop(make_sim_backend(scenario, plant, 0), ctl, ref, u0,
                                        np.full(3, 10.0), np.full(3, 0.05)))
    assert np.count_nonzero(logs[0].info["qp_iters"]) > 50
    np.testing.assert_array_equal(logs[1].tau_cmd_nm, logs[0].tau_cmd_nm)
    # the polish hides the warm start from the torques; the solver's iterations show it. ProxQP
    # itself is not bitwise repeatable from one process state to the next (with BLAS on one
    # thread, an identical QP sequence took 15 and 16 iterations at one step in repeated runs):
    # a count may differ by one, a kept warm start changes the cold first solve by far more
    first = np.flatnonzero(logs[0].info["qp_iters"])[0]
    assert logs[0].info["qp_iters"][first] >= 20   # the cold start
    diff = np.abs(np.asarray(logs[1].info["qp_iters"]) - logs[0].info["qp_iters"])
    assert diff.max() <= 1 and np.count_nonzero(diff) <= 3


def test_compiled_polish_is_the_python_polish_and_recovers_a_wrong_active_set():
    """The compiled polish (LU on the KKT system, in numba) gives the enumerated optimum from
    ProxQP's duals, as the numpy polish does; from no active row at all, or from every row
    active with the wrong sign, its rounds still reach the optimum."""
    pytest.importorskip("numba")
    from ama_pin.control.kernels import CompiledPolish

    c, cases = random_small_qps(11, 10)
    loose = QPWorkspace(c, max_iter=1000, eps_abs=1e-3)
    compiled = CompiledPolish(c)
    recovered = 0
    for h, g, lo, up, exact in cases:
        assert loose.solve(QPTerms(h, g, lo, up)).ok
        z = np.array(loose._qp.results.z)
        x = compiled(h, g, lo, up, z)
        np.testing.assert_allclose(x, exact, rtol=0, atol=1e-12)
        np.testing.assert_allclose(x, loose._polish(h, g, lo, up, z), rtol=0, atol=1e-13)
        for start in (np.zeros(5), -np.sign(c @ exact - 0.5 * (lo + up))):
            x = compiled(h, g, lo, up, start)
            if x is not None:
                np.testing.assert_allclose(x, exact, rtol=0, atol=1e-12)
                recovered += 1
    assert n_with_active_rows(c, cases) >= 4 and recovered >= 10   # most wrong starts recover


def test_the_warm_active_set_solves_the_qp_or_hands_it_over():
    """The active set started from the previous QP's set gives the enumerated optimum of the
    next QP, or reports 0 (the caller's ProxQP then solves it), never another point; with too
    few rounds from a wrong start it reports 0."""
    pytest.importorskip("numba")
    from ama_pin.control import kernels
    from ama_pin.control.mpc_qp import ACTIVE_DUAL, POLISH_ROUNDS, POLISH_TOL
    k = kernels.load_kernels()
    c, cases = random_small_qps(5, 12)
    n_in, n = c.shape
    sign = np.zeros(n_in)
    idx, piv = np.zeros(n_in, np.int64), np.zeros(n + n_in, np.int64)
    kkt, sol, x = np.zeros((n + n_in, n + n_in)), np.zeros(n + n_in), np.zeros(n)
    solved = 0
    for h, g, lo, up, exact in cases:       # each from the set the one before ended on
        z = sign.copy()                     # polish's seed from signs ±1 = the same set
        ok = k.polish(h, g, c, lo, up, z, ACTIVE_DUAL, POLISH_TOL, POLISH_ROUNDS, sign, idx,
                      kkt, piv, sol, x)
        if ok:
            np.testing.assert_allclose(x, exact, rtol=0, atol=1e-12)
            solved += 1
        else:
            sign[:] = 0.0
    assert solved >= 6                      # unrelated QPs: a poor seed, yet mostly solved
    h, g, lo, up, exact = next(cs for cs in cases if np.any(np.isclose(c @ cs[4], up)
                                                            | np.isclose(c @ cs[4], lo)))
    wrong = np.where(np.isclose(c @ exact, up) | np.isclose(c @ exact, lo), 0.0, 1.0)
    assert k.polish(h, g, c, lo, up, wrong, ACTIVE_DUAL, POLISH_TOL, 1, sign, idx, kkt, piv,
                    sol, x) == 0
