"""SimBackend: the Backend protocol, noise statistics, truth, clamping, stop."""

import numpy as np
import pytest

from ama_pin.core.protocols import Backend
from ama_pin.model.robot import load_arm
from ama_pin.sim.backend import EncoderNoise, SimBackend
from ama_pin.sim.plant import Plant

Q0 = np.array([0.3, -0.5, 0.8])


@pytest.fixture()
def plant():
    return Plant(load_arm(), 0.3, 1.15)


def test_is_a_backend(plant):
    """SimBackend satisfies the Backend protocol."""
    assert isinstance(SimBackend(plant, 0.01), Backend)


def test_noise_has_the_requested_sigma_and_truth_is_clean(plant):
    """Measured − true has σ_q and σ_dq; truth holds the noise-free state and the wrist position."""
    backend = SimBackend(plant, 0.01, EncoderNoise(2e-4, 2e-3), seed=5)
    meas = backend.start(Q0, plant.holding_torque(Q0))
    errs_q, errs_dq = [], []
    for _ in range(200):
        errs_q.append(meas.q_rad - meas.truth["q_rad"])
        errs_dq.append(meas.dq_rad_s - meas.truth["dq_rad_s"])
        meas = backend.step(plant.holding_torque(Q0))
    assert np.std(errs_q) == pytest.approx(2e-4, rel=0.15)
    assert np.std(errs_dq) == pytest.approx(2e-3, rel=0.15)
    np.testing.assert_allclose(meas.truth["q_rad"], Q0, atol=1e-8)  # held at rest
    np.testing.assert_allclose(meas.truth["wrist_m"], plant.wrist_position())
    assert meas.t_s == pytest.approx(2.0)


def test_torque_is_clamped_and_held_for_the_period(plant):
    """A torque beyond the motor limit is clamped; one step advances the plant by dt."""
    backend = SimBackend(plant, 0.01)
    backend.start(Q0, np.zeros(3))
    meas = backend.step(np.array([50.0, 0.0, 0.0]))
    np.testing.assert_allclose(meas.tau_nm, [10.0, 0.0, 0.0])
    assert plant.t_s == pytest.approx(0.01)


def test_the_motor_clamp_and_its_count_are_numpys(plant):
    """The step's clamp to ±limit and its count of torques beyond limit + 1e-9 (Python floats)
    equal ``np.clip`` and ``np.sum(np.abs(τ) > limit + 1e-9)`` bit for bit, NaN, ±0 and
    the limit ± 1e-9 included; a new limit set on the backend is the one applied."""
    from ama_pin.sim.backend import _clamp
    rng = np.random.default_rng(3)
    backend = SimBackend(plant, 0.01, torque_limit_nm=[3.0, 5.0, 2.0])
    limit = backend.torque_limit_nm
    cases = [rng.normal(0, 4, 3) for _ in range(2000)]
    cases += [np.array([np.nan, -0.0, 0.0]), limit + 1e-9, -limit - 2e-9, limit + 5e-10,
              np.array([np.inf, -np.inf, 2.0])]
    for tau in cases:
        count, clamped = _clamp(tau.tolist(), backend._limit_lists)
        assert count == int(np.sum(np.abs(tau) > limit + 1e-9))
        expected = np.clip(tau, -limit, limit)
        assert np.array_equal(clamped, expected, equal_nan=True)
        assert np.array_equal(np.signbit(clamped), np.signbit(expected))
    backend.torque_limit_nm = [1.0, 1.0, 1.0]
    backend.start(Q0, np.zeros(3))
    meas = backend.step(np.array([50.0, -2.0, 0.5]))
    np.testing.assert_array_equal(meas.tau_nm, [1.0, -1.0, 0.5])
    assert backend.stats()["torque_clamps"] == 2


def test_stop_is_idempotent_and_blocks_steps(plant):
    """stop() twice does not raise; step() after stop raises."""
    backend = SimBackend(plant, 0.01)
    backend.start(Q0, np.zeros(3))
    backend.stop("test")
    backend.stop("again")
    assert backend.stats()["stop_reason"] == "test"
    with pytest.raises(RuntimeError):
        backend.step(np.zeros(3))


def test_noise_drawn_in_blocks_is_the_per_measurement_stream():
    """The encoder noise of a run is the generator's stream in order, q then q̇ each step, as if
    drawn one measurement at a time (the block draw changes no seed's numbers)."""
    import numpy as np

    from ama_pin.model.robot import load_arm
    from ama_pin.sim.backend import NOISE_BLOCK, EncoderNoise, SimBackend
    from ama_pin.sim.plant import Plant

    plant = Plant(load_arm())
    backend = SimBackend(plant, 0.01, EncoderNoise(1e-3, 1e-2), seed=11)
    q0 = np.array([0.2, -0.4, 0.6])
    n = NOISE_BLOCK + 5                          # across a block boundary
    got = [backend.start(q0, np.zeros(3))]
    plant.advance = lambda tau, dt: None         # a frozen plant: the measurement is noise
    got += [backend.step(np.zeros(3)) for _ in range(n - 1)]
    rng = np.random.default_rng(11)
    for m in got:
        np.testing.assert_array_equal(m.q_rad, q0 + 1e-3 * rng.standard_normal(3))
        np.testing.assert_array_equal(m.dq_rad_s, 1e-2 * rng.standard_normal(3))


def _measurements(backend, plant, n):
    hold = plant.holding_torque(Q0)
    out = [backend.start(Q0, hold)]
    out += [backend.step(hold) for _ in range(n)]
    return out


def test_dropped_replies_hold_the_previous_measurement_and_follow_their_own_stream(plant):
    """p = 0.2 over N = 400 steps: each dropped step returns exactly the previous measurement
    (time and truth its own), the drops are the steps where default_rng(drop_seed) draws
    below p (one draw per step after the first reply), their count is within 5σ of the
    binomial p·N and in the stats; the other steps are the undropped run's, bit for bit."""
    p, n, seed = 0.2, 400, [7, 5]
    noise = EncoderNoise(2e-4, 2e-3)
    backend = SimBackend(plant, 0.01, noise, seed=3, reply_drop=p, drop_seed=seed)
    dropped_run = _measurements(backend, plant, n)
    clean = _measurements(SimBackend(plant, 0.01, noise, seed=3), plant, n)
    expected = np.random.default_rng(seed).random(n) < p
    count = int(np.sum(expected))
    assert abs(count - p * n) <= 5 * np.sqrt(n * p * (1 - p))
    assert backend.stats()["dropped_replies"] == count
    held = dropped_run[0]
    for k in range(1, n + 1):
        m, ref = dropped_run[k], clean[k]
        assert m.t_s == ref.t_s and np.array_equal(m.truth["q_rad"], ref.truth["q_rad"])
        if expected[k - 1]:
            for name in ("q_rad", "dq_rad_s", "tau_nm"):
                assert np.array_equal(getattr(m, name), getattr(held, name))
        else:
            for name in ("q_rad", "dq_rad_s", "tau_nm"):
                assert np.array_equal(getattr(m, name), getattr(ref, name))
            held = m


def test_no_drop_changes_nothing_bit_for_bit(plant):
    """reply_drop = 0 (whatever the drop seed) gives the default backend's measurements."""
    noise = EncoderNoise(2e-4, 2e-3)
    a = _measurements(SimBackend(plant, 0.01, noise, seed=3), plant, 50)
    b = _measurements(SimBackend(plant, 0.01, noise, seed=3, reply_drop=0.0, drop_seed=[3, 5]),
                      plant, 50)
    for x, y in zip(a, b):
        assert np.array_equal(x.q_rad, y.q_rad) and np.array_equal(x.dq_rad_s, y.dq_rad_s)
    with pytest.raises(ValueError, match="reply_drop"):
        SimBackend(plant, 0.01, reply_drop=1.0)
