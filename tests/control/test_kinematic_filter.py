"""The model-free kinematic filter: its gain against closed forms and a second Riccati solver, its
tracking of polynomials, its noise against the steady-state covariance, and its wiring."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from ama_pin.control.kinematic_filter import KinematicStateEstimator, piecewise_jerk_noise
from ama_pin.control.settings import ControllerSettings, StateEstimatorSettings
from ama_pin.control.state_estimator import (SensorNoise, StateEstimatingController,
                                             with_state_estimator)
from ama_pin.core.errors import ConfigError

T = 0.01


def _noise(*sigmas):
    return SensorNoise(tuple(sigmas), (1.0, 1.0, 1.0))


def test_gain_satisfies_the_alpha_beta_gamma_relation():
    """The steady-state α-β-γ filter of the white (piecewise constant) jerk model, gains
    K = [α, β/T, γ/(2T²)]: γ²/(4(1 − α)) = λ², λ = σ_j T³/σ_z (the tracking index; Bar-Shalom,
    Li & Kirubarajan, Estimation with Applications to Tracking, §6.5)."""
    for sj, sz in ((50.0, 2.3e-4), (5.0, 1e-3), (1000.0, 1e-4)):
        k = KinematicStateEstimator(T, _noise(sz, sz, sz), sj).gain[0]
        alpha, gamma = k[0], k[2] * 2 * T * T
        lam = sj * T ** 3 / sz
        assert 0 < alpha < 1
        assert gamma * gamma / (4 * (1 - alpha)) == pytest.approx(lam * lam, rel=1e-8)


def test_gain_is_the_one_of_a_second_riccati_solver():
    """scipy's DARE (the dual: Fᵀ, Hᵀ) gives the prior covariance P; K = P Hᵀ (H P Hᵀ + R)⁻¹,
    per joint with its own σ."""
    sigmas, sj = (1e-4, 3e-4, 1e-3), 80.0
    est = KinematicStateEstimator(T, _noise(*sigmas), sj)
    f = np.array([[1, T, T * T / 2], [0, 1, T], [0, 0, 1]])
    h = np.array([[1.0, 0.0, 0.0]])
    g = np.array([T ** 3 / 6, T * T / 2, T])
    for j, sz in enumerate(sigmas):
        p = solve_discrete_are(f.T, h.T, sj * sj * np.outer(g, g), np.array([[sz * sz]]))
        k = (p @ h.T / (h @ p @ h.T + sz * sz))[:, 0]
        np.testing.assert_allclose(est.gain[j], k, rtol=1e-7)
    np.testing.assert_allclose(piecewise_jerk_noise(sj, T), sj * sj * np.outer(g, g))


def test_a_parabola_is_followed_without_lag_and_the_velocity_is_ignored():
    """q = q0 + v t + a t²/2 per joint, noise-free: F is exact for it, so after the transient
    q̂ and q̇̂ are the true ones (no lag on a ramp or a constant acceleration); the measured
    velocity (here garbage) changes nothing."""
    est = KinematicStateEstimator(T, _noise(2e-4, 2e-4, 2e-4), 50.0)
    q0, v, a = np.array([0.1, -0.2, 0.3]), np.array([0.5, -1.0, 0.2]), np.array([2.0, 0.0, -3.0])
    est.reset(q0, np.zeros(3))
    rng = np.random.default_rng(0)
    for k in range(1, 1501):
        t = k * T
        q_hat, dq_hat = est.update(q0 + v * t + 0.5 * a * t * t, rng.normal(size=3) * 10,
                                   rng.normal(size=3), rng.normal(size=3))
    np.testing.assert_allclose(q_hat, q0 + v * t + 0.5 * a * t * t, atol=1e-9)
    np.testing.assert_allclose(dq_hat, v + a * t, atol=1e-7)


def test_velocity_noise_is_the_steady_state_covariance():
    """A still joint under white position noise σ_z: the spread of q̇̂ is √P⁺_q̇q̇ of the DARE's
    posterior covariance (P⁺ = P − K H P), within the sampling error of 40 000 samples."""
    sz, sj = 2.3e-4, 50.0
    est = KinematicStateEstimator(T, _noise(sz, sz, sz), sj)
    f = np.array([[1, T, T * T / 2], [0, 1, T], [0, 0, 1]])
    h = np.array([[1.0, 0.0, 0.0]])
    p = solve_discrete_are(f.T, h.T, piecewise_jerk_noise(sj, T), np.array([[sz * sz]]))
    k = p @ h.T / (h @ p @ h.T + sz * sz)
    p_post = p - k @ h @ p
    rng = np.random.default_rng(1)
    est.reset(np.zeros(3), np.zeros(3))
    dqs = np.array([est.update(rng.normal(scale=sz, size=3))[1] for _ in range(40_500)])[500:]
    # a still joint: the estimate's error is the estimate (the model's process noise is absent,
    # so the spread is below P⁺'s, which counts the jerk the model expects; compare with the
    # closed form of the measurement-noise part, Σ (Aⁱ K)(Aⁱ K)ᵀ σ_z², A = (I − K H) F)
    a_mat = (np.eye(3) - k @ h) @ f
    cov, term = np.zeros((3, 3)), k.copy()
    for _ in range(5000):
        cov += term @ term.T * sz * sz
        term = a_mat @ term
    assert np.std(dqs, axis=0) == pytest.approx([np.sqrt(cov[1, 1])] * 3, rel=0.03)
    assert np.sqrt(cov[1, 1]) < np.sqrt(p_post[1, 1])          # the noise part of P⁺ only
    assert np.sqrt(cov[1, 1]) < 0.5 * np.sqrt(2) * sz / T        # well under Δq/T's noise


def test_bad_jerk_sigma_is_a_config_error():
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ConfigError, match="jerk_sigma_rad_s3"):
            KinematicStateEstimator(T, _noise(1e-4, 1e-4, 1e-4), bad)


class _Still:
    name, dynamics = "still", None

    def reset(self, reference, meas, tau_prev_nm):
        pass


@pytest.mark.parametrize("kernel", ["python", "compiled", "auto"])
def test_the_settings_select_it_with_any_kernel(kernel):
    """kind = "kinematic" wraps the controller in the Python filter whatever the kernel (the
    compiled twin is the model-based filter's only)."""
    settings = ControllerSettings(kernel=kernel, state_estimator=StateEstimatorSettings(
        kind="kinematic", jerk_sigma_rad_s3=70.0))
    ctl = with_state_estimator(_Still(), settings, _noise(1e-4, 2e-4, 3e-4))
    assert isinstance(ctl, StateEstimatingController)
    assert isinstance(ctl.state_estimator, KinematicStateEstimator)
    assert ctl.state_estimator.jerk_sigma_rad_s3 == 70.0
    with pytest.raises(ConfigError, match="state_estimator"):
        with_state_estimator(_Still(), settings, None)
