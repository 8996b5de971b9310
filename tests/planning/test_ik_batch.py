"""The batched IK speed path: truncated (local) RBF evaluation and the closed-form Newton step."""

import numpy as np
import pytest

from ama_pin.core.rbf import RBFNetwork
from ama_pin.model.kinematics import wrist_position_closed_form
from ama_pin.planning.ik.analytic import analytic_ik
from ama_pin.planning.ik.batch import BATCH_REFINE, build_local_tables, local_tables
from ama_pin.planning.ik.rbf_ik import RBFIK, load_rbf_ik
from ama_pin.planning.ik.refine import refine_closed_form
from ama_pin.planning.workspace import sample_workspace


def _rhoz(p):
    return np.column_stack([np.hypot(p[:, 0], p[:, 1]), p[:, 2]])


def _random_module(rng, geom, m=300):
    """A (ρ, z) module with random centres, widths and large, cancelling weights."""
    offset = np.array([0.5 * (geom.d3 + geom.reach_max_m), 0.0])
    scale = np.array([0.5 * (geom.reach_max_m - geom.d3), geom.reach_max_m])
    centres = rng.uniform(-1.1, 1.1, (m, 2))
    log_b = np.log(rng.uniform(0.03, 0.3, m))
    weights = rng.normal(scale=rng.choice([1e-3, 1.0, 300.0], (m + 1, 1)), size=(m + 1, 3))
    return RBFNetwork(centres, log_b, weights, offset, scale, bias=True)


@pytest.mark.parametrize("tolerance", [1e-5, 1e-9])
def test_local_evaluation_equals_full_within_its_bound(geom, rng, tolerance):
    """Truncated evaluation differs from the full sum by at most the stated tolerance per output."""
    mods = {b: _random_module(rng, geom) for b in ("LU", "LD", "RU", "RD")}
    tables = build_local_tables(mods, geom, tolerance_rad=tolerance)
    assert tables.mean_kept < 0.7 * 300  # the truncation really drops centres
    u = _rhoz(sample_workspace(geom, 3000, rng))
    local = tables.evaluate(u)
    full = np.stack([mods[b].predict(u) for b in tables.branches], axis=1)
    assert np.abs(local - full).max() <= tolerance + 1e-10


def test_shipped_modules_local_equals_full(arm, rng):
    """For the shipped modules the local evaluation matches the dense one within its 1e-6 rad bound."""
    ik = load_rbf_ik(arm)
    tables = local_tables(ik, arm.geometry)
    assert tables.tolerance_rad <= 1e-6
    p = sample_workspace(arm.geometry, 3000, rng)
    u = _rhoz(p)
    full = np.stack([ik.modules[b].predict(u) for b in tables.branches], axis=1)
    assert np.abs(tables.evaluate(u) - full).max() <= tables.tolerance_rad


def test_unreachable_inputs_fall_back_to_full_evaluation(geom, rng):
    """Inputs outside every table cell are evaluated densely, not dropped."""
    mods = {b: _random_module(rng, geom, 50) for b in ("LU", "LD", "RU", "RD")}
    tables = build_local_tables(mods, geom)
    u = np.array([[0.05, 0.0], [1.5, 0.3], [0.3, -2.0]])
    assert np.all(tables.cells_of(u) < 0)
    full = np.stack([mods[b].predict(u) for b in tables.branches], axis=1)
    np.testing.assert_allclose(tables.evaluate(u), full, atol=1e-12)


def test_batch_newton_converges_to_machine_precision(geom, rng):
    """From guesses 1e-3 rad off, the batch settings reach ≤ 1e-12 m on the closed-form FK."""
    p = sample_workspace(geom, 2000, rng, 0.02)
    exact = analytic_ik(geom, p).q_rad.reshape(-1, 3)
    guess = exact + rng.uniform(-1e-3, 1e-3, exact.shape)
    q, res = refine_closed_form(geom, guess, np.repeat(p, 4, 0), BATCH_REFINE)
    assert res.max() <= 1e-12
    assert np.abs(wrist_position_closed_form(geom, q) - np.repeat(p, 4, 0)).max() <= 1e-12


def test_tables_follow_in_place_changes_of_the_weights(geom, rng):
    """Changing a module's weights in place rebuilds the cached tables (no stale guesses)."""
    mods = {b: _random_module(rng, geom, 60) for b in ("LU", "LD", "RU", "RD")}
    ik = RBFIK(mods, {b: np.zeros(3) for b in mods}, "rhoz")
    u = _rhoz(sample_workspace(geom, 200, rng))
    before = local_tables(ik, geom).evaluate(u)
    mods["RU"].weights[-1] += 0.25  # the bias row
    after = local_tables(ik, geom).evaluate(u)
    np.testing.assert_allclose(after[:, 2] - before[:, 2], 0.25, atol=1e-9)
    np.testing.assert_allclose(after[:, [0, 1, 3]], before[:, [0, 1, 3]], atol=1e-12)


def test_quick_benchmark_reports_the_targets(arm):
    """`benchmark_ik(quick=True)` (what `ama bench --quick` runs) meets residual and branch targets."""
    from ama_pin.bench.ik import benchmark_ik

    r = benchmark_ik(quick=True, arm=arm)
    assert r["n_targets"] == 2000
    assert r["refined_residual_max_m"] <= 1e-12
    assert min(r["branch_preserved_fraction"].values()) == 1.0
    assert r["breakdown"]["local_max_abs_diff_to_dense_rad"] <= r["breakdown"]["local_tolerance_rad"]


def test_float32_guess_is_close_to_the_dense_float64_network(arm, rng):
    """The float32 guess tables stay within 2e-4 rad of the dense float64 network (its rounding
    and truncation), well inside the Newton's reach of 1e-3 rad."""
    from ama_pin.planning.ik.batch import GUESS_TOLERANCE_RAD

    ik = load_rbf_ik(arm)
    tables = local_tables(ik, arm.geometry, tolerance_rad=GUESS_TOLERANCE_RAD)
    u = _rhoz(sample_workspace(arm.geometry, 3000, rng))
    full = np.stack([ik.modules[b].predict(u) for b in tables.branches], axis=1)
    guess = tables.evaluate(u, np.float32)
    assert guess.dtype == np.float64
    assert np.abs(guess - full).max() <= 2e-4


def test_float32_batch_matches_the_closed_form(arm, rng):
    """From the float32 guesses the batch lands on the closed-form IK of every branch."""
    from ama_pin.planning.ik.batch import branches_preserved, solve_all_branches

    geom = arm.geometry
    p = sample_workspace(geom, 3000, rng, 0.02)
    q, _ = solve_all_branches(load_rbf_ik(arm), geom, p)
    exact = analytic_ik(geom, p).q_rad
    assert np.abs(np.angle(np.exp(1j * (q - exact)))).max() <= 1e-10
    assert branches_preserved(geom, q).all()
    assert np.abs(wrist_position_closed_form(geom, q.reshape(-1, 3))
                  - np.repeat(p, 4, 0)).max() <= 1e-13


def test_evaluate_rejects_an_unknown_precision(geom, rng):
    """A precision other than float64/float32 is refused, naming the argument."""
    from ama_pin.core.errors import ConfigError

    mods = {b: _random_module(rng, geom, 20) for b in ("LU", "LD", "RU", "RD")}
    with pytest.raises(ConfigError, match="dtype"):
        build_local_tables(mods, geom).evaluate(np.array([[0.4, 0.1]]), np.float16)
