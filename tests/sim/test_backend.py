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


def test_stop_is_idempotent_and_blocks_steps(plant):
    """stop() twice does not raise; step() after stop raises."""
    backend = SimBackend(plant, 0.01)
    backend.start(Q0, np.zeros(3))
    backend.stop("test")
    backend.stop("again")
    assert backend.stats()["stop_reason"] == "test"
    with pytest.raises(RuntimeError):
        backend.step(np.zeros(3))
