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


@pytest.mark.parametrize("compiled", [False, True])
def test_float32_batch_matches_the_closed_form(arm, rng, compiled):
    """From the float32 guesses the batch lands on the closed-form IK of every branch, on the
    numpy path and on the compiled one."""
    from ama_pin.planning.ik.batch import branches_preserved, solve_all_branches

    geom = arm.geometry
    p = sample_workspace(geom, 3000, rng, 0.02)
    q, _ = solve_all_branches(load_rbf_ik(arm), geom, p, compiled=compiled)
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


def test_exp_nonpositive_matches_math_exp():
    """The kernels' float32 e^x (plain Python as written, before compilation) is within 3e-7
    relative of math.exp on [−87, 0]."""
    import math

    from ama_pin.planning.ik._batch_src import exp_nonpositive

    xs = np.concatenate([np.linspace(-87.0, 0.0, 2001), -np.logspace(-8, 0, 50), [0.0]])
    got = np.array([float(exp_nonpositive(np.float32(x))) for x in xs])
    exact = np.array([math.exp(float(np.float32(x))) for x in xs])
    assert np.abs(got / exact - 1.0).max() <= 3e-7


def test_compiled_exp_inside_the_kernel_matches_math_exp():
    """One centre with exponent c4 = x and weight 1: the compiled sum is e^x within 3e-7
    relative (the compiled exponent bits of 2^k included)."""
    import math

    from ama_pin.planning.ik.batch_kernels import load_batch_kernels

    xs = np.linspace(-87.0, 0.0, 397).astype(np.float32)
    packed = np.zeros(8 * len(xs), np.float32)          # block of one centre per "module"
    packed[4::8], packed[5::8] = xs, 1.0                # c4 = x, w0 = 1
    splits = np.arange(len(xs) + 1, dtype=np.int64)[None, :]
    out = np.zeros((1, len(xs), 3), np.float32)
    load_batch_kernels().local_rbf(np.zeros((1, 2), np.float32), np.array([0, 1]),
                                   np.array([0]), splits, packed, out)
    exact = np.array([math.exp(float(x)) for x in xs])
    assert np.abs(out[0, :, 0] / exact - 1.0).max() <= 3e-7
    assert not out[0, :, 1:].any()


def test_compiled_guess_is_close_to_the_dense_float64_network(arm, rng):
    """The compiled float32 guess stays within 2e-4 rad of the dense float64 network (the
    truncation bound 3e-5 plus float32 rounding), inputs outside every cell evaluated densely."""
    from ama_pin.planning.ik.batch import GUESS_TOLERANCE_RAD

    ik = load_rbf_ik(arm)
    tables = local_tables(ik, arm.geometry, tolerance_rad=GUESS_TOLERANCE_RAD)
    u = np.vstack([_rhoz(sample_workspace(arm.geometry, 3000, rng)), [[0.05, 0.0], [1.5, 0.3]]])
    full = np.stack([ik.modules[b].predict(u) for b in tables.branches], axis=1)
    guess = tables.evaluate(u, np.float32, compiled=True)
    assert guess.dtype == np.float64
    assert np.abs(guess - full).max() <= 2e-4
    np.testing.assert_allclose(guess[-2:], full[-2:], atol=1e-12)


def test_compiled_newton_equals_the_numpy_newton(geom, rng):
    """The compiled Newton gives the numpy refiner's angles (to 1e-12 rad) and residuals, and
    reaches ≤ 1e-12 m on the closed-form FK, from guesses 1e-3 rad off."""
    from ama_pin.planning.ik.batch_kernels import load_batch_kernels

    p = sample_workspace(geom, 2000, rng, 0.02)
    target = np.repeat(p, 4, 0)
    guess = analytic_ik(geom, p).q_rad.reshape(-1, 3) + rng.uniform(-1e-3, 1e-3, (8000, 3))
    q_np, res_np = refine_closed_form(geom, guess, target, BATCH_REFINE)
    q, res = np.ascontiguousarray(guess), np.empty(len(guess))
    load_batch_kernels().refine(q, target, np.array([geom.a2, geom.a3, geom.d3, geom.d4]),
                                BATCH_REFINE.unchecked_iterations, BATCH_REFINE.max_iterations,
                                BATCH_REFINE.tolerance_m, res)
    assert np.abs(q - q_np).max() <= 1e-12
    assert np.abs(res - res_np).max() <= 1e-13
    assert np.abs(wrist_position_closed_form(geom, q) - target).max() <= 1e-12


def test_compiled_batch_refuses_settings_it_does_not_run(arm):
    """compiled=True with a branch guard (or damping) is refused, naming the argument."""
    from ama_pin.core.errors import ConfigError
    from ama_pin.planning.ik.batch import solve_all_branches
    from ama_pin.planning.ik.refine import RefineSettings

    with pytest.raises(ConfigError, match="compiled"):
        solve_all_branches(load_rbf_ik(arm), arm.geometry, np.array([[0.4, 0.2, -0.3]]),
                           RefineSettings(keep_branch=True), compiled=True)


def test_sincos_matches_math():
    """The kernels' branch-free sin/cos (plain Python as written) is within 2.3e-16 of math's
    on [−20, 20] rad, quadrant edges included."""
    import math

    from ama_pin.planning.ik._batch_src import sincos

    xs = np.concatenate([np.linspace(-20.0, 20.0, 8001),
                         np.arange(-12, 13) * (math.pi / 4)])
    got = np.array([sincos(float(x)) for x in xs])
    assert np.abs(got[:, 0] - np.sin(xs)).max() <= 2.3e-16
    assert np.abs(got[:, 1] - np.cos(xs)).max() <= 2.3e-16


def test_compiled_residual_at_the_guesses_is_the_fk_residual(geom, rng):
    """With no Newton step the compiled kernel returns |p* − p(q)| of the guesses through its own
    sin/cos; it equals the closed-form FK's residual to 1e-15 m for angles anywhere in ±10 rad."""
    from ama_pin.planning.ik.batch_kernels import load_batch_kernels

    q = rng.uniform(-10.0, 10.0, (5000, 3))
    target = rng.uniform(-0.8, 0.8, (5000, 3))
    res = np.empty(len(q))
    q_in = q.copy()
    load_batch_kernels().refine(q_in, target, np.array([geom.a2, geom.a3, geom.d3, geom.d4]),
                                0, 0, 1e-13, res)
    np.testing.assert_array_equal(q_in, q)
    fk = np.linalg.norm(wrist_position_closed_form(geom, q) - target, axis=1)
    assert np.abs(res - fk).max() <= 1e-15


def test_batch_falls_back_to_numpy_when_the_kernels_cannot_compile(arm, rng, monkeypatch, caplog):
    """A compile failure of the kernels leaves the default batch on the numpy path, with one
    warning naming the reason, and the same closed-form answers."""
    from ama_pin.planning.ik import batch_kernels
    from ama_pin.planning.ik.batch import solve_all_branches

    def broken():
        raise RuntimeError("no LLVM here")

    geom = arm.geometry
    p = sample_workspace(geom, 200, rng, 0.02)
    monkeypatch.setattr(batch_kernels, "load_batch_kernels", broken)
    batch_kernels.batch_kernels_or_none.cache_clear()
    try:
        with caplog.at_level("WARNING"):
            q, _ = solve_all_branches(load_rbf_ik(arm), geom, p)
    finally:
        batch_kernels.batch_kernels_or_none.cache_clear()
    assert "no LLVM here" in caplog.text
    exact = analytic_ik(geom, p).q_rad
    assert np.abs(np.angle(np.exp(1j * (q - exact)))).max() <= 1e-10


@pytest.mark.parametrize("compiled", [False, True])
def test_batch_of_zero_targets_is_empty(arm, compiled):
    """No targets give empty (0, 4, 3) angles and (0, 4) residuals on both paths."""
    from ama_pin.planning.ik.batch import solve_all_branches

    q, res = solve_all_branches(load_rbf_ik(arm), arm.geometry, np.zeros((0, 3)),
                                compiled=compiled)
    assert q.shape == (0, 4, 3) and res.shape == (0, 4)
