"""The constrained-QP replay of the bench: the recorded QPs are a run's, and the warm active set
solves them to ProxQP's answer."""

from __future__ import annotations

import numpy as np
import pytest

from ama_pin.bench.qp_replay import record_qps, replay_qps
from ama_pin.control.mpc_qp import QPTerms, QPWorkspace
from tests.toml_edit import edited_toml


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """The QPs of a 1 s standard MPC + RBF run (numpy step)."""
    path = edited_toml("standard", {"reference.duration_s": 1.0},
                       tmp_path_factory.mktemp("qp") / "short.toml")
    return record_qps(str(path))


def test_the_recorded_qps_are_constrained_and_their_answers_are_feasible(recorded):
    """Every recorded QP's unconstrained minimiser breaks a bound (else the step needs no QP),
    and its recorded answer keeps every bound to 1e-9 (the polish's tolerance)."""
    problem, qps = recorded
    c = problem["constraint_matrix"]
    assert len(qps) >= 10
    for hess, grad, lower, upper, x in qps:
        free = np.linalg.solve(hess, -grad)
        assert np.any(c @ free > upper + 1e-12) or np.any(c @ free < lower - 1e-12)
        assert np.all(c @ x <= upper + 1e-9) and np.all(c @ x >= lower - 1e-9)


def test_the_warm_active_set_gives_a_cold_proxqp_answer(recorded):
    """The replay's active set agrees with the recorded answers, and those with a cold ProxQP
    solve at a tight tolerance (an independent solve of each QP), to 1e-7 N·m."""
    problem, qps = recorded
    out = replay_qps(problem, qps, repeats=1)
    assert out["qps"] == len(qps) and out["active_set_unsolved"] < len(qps) // 2
    assert out["max_abs_diff_nm"] < 1e-7
    cold = QPWorkspace(problem["constraint_matrix"], 10_000, 1e-12)
    for hess, grad, lower, upper, x in qps[:10]:
        cold.reset()
        sol = cold.solve(QPTerms(hess, grad, lower, upper))
        assert sol.ok
        np.testing.assert_allclose(sol.x, x, rtol=0, atol=1e-7)
