"""The Fourier excitation: at rest at both ends, derivatives consistent, bounds kept."""

import numpy as np
import pytest
from scipy.optimize import brentq

from ama_pin.core.errors import ConfigError
from ama_pin.model.kinematics import beta, branch_of, gamma
from ama_pin.model.robot import load_arm
from ama_pin.planning.excitation import (ExcitationSettings, design_excitation,
                                         excitation_reference)

Q0 = np.array([0.109, -0.302, 0.217])
SMALL = ExcitationSettings(samples=60, max_iterations=2, period_s=4.0, harmonics=3)


@pytest.fixture(scope="module")
def designed():
    return design_excitation(load_arm(), Q0, SMALL)


def test_excitation_starts_and_ends_at_rest_at_the_start_pose(designed):
    """q = q0, q̇ = 0, q̈ = 0 at t = 0 and after two periods."""
    q, dq, ddq = designed.evaluate(np.array([0.0, 2 * SMALL.period_s]))
    assert np.abs(q - Q0).max() < 1e-12
    assert np.abs(dq).max() < 1e-12 and np.abs(ddq).max() < 1e-12
    assert np.abs(designed.sin_coef_rad).max() > 1e-3  # it moves


def test_excitation_derivatives_match_finite_differences(designed):
    """q̇ and q̈ of the series equal central differences of q (h = 1e-5 s)."""
    t = np.linspace(0.3, 3.7, 9)
    h = 1e-5
    q_p, q_m = designed.evaluate(t + h)[0], designed.evaluate(t - h)[0]
    q, dq, ddq = designed.evaluate(t)
    assert np.abs((q_p - q_m) / (2 * h) - dq).max() < 1e-7
    assert np.abs((q_p - 2 * q + q_m) / h**2 - ddq).max() < 1e-3


def test_excitation_keeps_its_bounds_and_its_branch(designed):
    """Velocity bound, singular-line clearance on the start's side, branch of the start."""
    arm = load_arm()
    ref = excitation_reference(arm, designed, 2 * SMALL.period_s, 0.01)
    assert np.abs(ref.dq_rad_s).max() <= SMALL.velocity_max_rad_s + 1e-9
    assert np.min(np.sign(beta(arm.geometry, Q0)) * beta(arm.geometry, ref.q_rad)) >= SMALL.beta_margin_m - 1e-3
    assert np.min(np.sign(gamma(arm.geometry, Q0)) * gamma(arm.geometry, ref.q_rad)) >= SMALL.gamma_margin_m - 1e-3
    assert set(branch_of(arm.geometry, ref.q_rad)) == {ref.branch}
    assert np.isfinite(designed.condition) and designed.condition > 1


def test_duration_must_be_whole_periods(designed):
    """A duration of 1.5 periods would not end at rest: ConfigError naming the duration."""
    with pytest.raises(ConfigError, match="duration"):
        excitation_reference(load_arm(), designed, 1.5 * SMALL.period_s, 0.01)


def test_start_too_close_to_a_singular_line_is_refused():
    """A start pose within the γ margin (γ ≈ 0) is refused before any optimisation."""
    arm = load_arm()
    g = arm.geometry
    q3 = brentq(lambda x: gamma(g, np.array([0.0, 0.3, x])), 0.0, 1.5)  # γ = 0 at q2 = 0.3
    q = np.array([0.0, 0.3, q3 - 0.02])
    assert 0 < gamma(g, q) < SMALL.gamma_margin_m
    with pytest.raises(ConfigError, match="start"):
        design_excitation(arm, q, SMALL)
