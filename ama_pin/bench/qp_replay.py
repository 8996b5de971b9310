"""The constrained step's QP alone: the QPs of a run recorded, then solved again one by one.

A standard 5 s MPC + RBF run on the numpy step (which hands every constrained QP to ProxQP and
polishes its answer) records each QP it solves: H, g, the bounds, and the polished minimiser.
The recorded QPs are then replayed in their order, each timed on its own:

- the compiled active set (:class:`~ama_pin.control.kernels.CompiledPolish`), seeded with the
  active set the previous QP ended on — what the compiled step does on a constrained step
  before it hands over to ProxQP (after a hand-over, the next QP starts from the bound rows of
  the recorded answer, ProxQP's polished set, as in a run);
- ProxQP + the polish (:class:`~ama_pin.control.mpc_qp.QPWorkspace`, warm-started as in a run).

Both give the same minimiser where the active set checks out (``max_abs_diff_nm``); the count of
QPs it did not solve (handed over to ProxQP in a run) is reported beside the times. Times are
wall times of one call from Python (µs) on a hot cache; the Python call's own cost (the arguments
checked and passed, the result returned: the same call with no round on a negated H, which
returns at once) is
measured beside it and reported subtracted too (``active_set_without_the_call_us_median``): the
fused step calls the active set inside its kernel, without it.
"""

from __future__ import annotations

import time

import numpy as np

from ama_pin.control.kernels import CompiledPolish
from ama_pin.control.mpc_qp import QPWorkspace
from ama_pin.experiment.assemble import assemble
from ama_pin.experiment.episode import run_episode
from ama_pin.experiment.scenario import load_scenario

__all__ = ["record_qps", "replay_qps"]


def record_qps(scenario_name: str = "standard", controller: str = "mpc+rbf", seed: int = 0,
               arm=None, train: bool = True) -> tuple[dict, list[tuple]]:
    """({constraint_matrix, max_iter, eps_abs}, [(H, g, lower, upper, x), …]): the MPC's QP
    and every QP the numpy step handed to ProxQP in one run, with its polished minimiser x."""
    setup = assemble(load_scenario(scenario_name), controller, seed, arm=arm, kernel="python",
                     train=train, quiet=True)
    mpc = setup.controller_object
    qp = mpc.qp
    solve, recorded = qp.solve_qp, []

    def recording(hessian, gradient, lower, upper, polish=None):
        sol = solve(hessian, gradient, lower, upper, polish)
        recorded.append((np.array(hessian), np.array(gradient), np.array(lower),
                         np.array(upper), np.array(sol.x)))
        return sol

    qp.solve_qp = recording
    run_episode(setup)
    problem = {"constraint_matrix": np.array(mpc.problem.constraint_matrix),
               "max_iter": mpc.settings.mpc.max_iter, "eps_abs": mpc.settings.mpc.eps_abs}
    return problem, recorded


def replay_qps(problem: dict, qps: list[tuple], repeats: int = 3) -> dict:
    """Each recorded QP of ``problem`` (:func:`record_qps`) solved again, in order, by the warm
    compiled active set and by ProxQP + polish (as the run's, without the shortcut); medians
    over ``repeats`` passes (µs) and the agreement with the recorded answers."""
    cmat = problem["constraint_matrix"]
    active_us, proxqp_us, call_us, unsolved, diff = [], [], [], 0, 0.0
    for rep in range(repeats):
        polish = CompiledPolish(cmat)
        workspace = QPWorkspace(cmat, problem["max_iter"], problem["eps_abs"], polish=True)
        t_a, t_p = [], []
        for hess, grad, lower, upper, x_rec in qps:
            seed_duals = polish.sign.copy()      # the previous QP's active set starts this one
            t0 = time.perf_counter()
            x = polish(hess, grad, lower, upper, seed_duals)
            t_a.append(time.perf_counter() - t0)
            if x is None:   # handed over: the next QP starts from ProxQP's polished set
                unsolved += rep == 0
                polish(hess, grad, lower, upper, _bound_rows(cmat, lower, upper, x_rec))
            elif rep == 0:
                diff = max(diff, float(np.max(np.abs(x - x_rec))))
            # the same call with no round on an H that is not positive definite: it returns at
            # once, so its time is the Python call's alone (the arguments, the dispatch, the
            # result); the active set it leaves is put back
            kept, not_definite = polish.sign.copy(), -hess
            t0 = time.perf_counter()
            polish(not_definite, grad, lower, upper, seed_duals, rounds=0)
            call_us.append((time.perf_counter() - t0) * 1e6)
            polish.sign[:] = kept
            t0 = time.perf_counter()
            workspace.solve_qp(hess, grad, lower, upper)
            t_p.append(time.perf_counter() - t0)
        active_us.append(np.array(t_a) * 1e6)
        proxqp_us.append(np.array(t_p) * 1e6)
    a, p = np.median(active_us, axis=0), np.median(proxqp_us, axis=0)
    call = float(np.median(call_us))
    return {"qps": len(qps), "active_set_unsolved": unsolved,
            "active_set_us": {"median": float(np.median(a)), "p90": float(np.percentile(a, 90)),
                              "max": float(a.max())},
            "python_call_us_median": call,
            "active_set_without_the_call_us_median": float(np.median(a)) - call,
            "proxqp_polish_us": {"median": float(np.median(p)),
                                 "p90": float(np.percentile(p, 90)), "max": float(p.max())},
            "max_abs_diff_nm": diff,
            "note": "one run's constrained QPs replayed in order; the active set seeded with the "
                    "previous QP's; one call from Python each (dispatch included)"}


def _bound_rows(cmat: np.ndarray, lower: np.ndarray, upper: np.ndarray, x: np.ndarray,
                tol: float = 1e-9) -> np.ndarray:
    """+1 on the rows of C x at their upper bound, −1 at their lower bound, 0 elsewhere."""
    cx = cmat @ x
    return np.where(cx >= upper - tol, 1.0, np.where(cx <= lower + tol, -1.0, 0.0))
