"""The Fourier excitation: at rest at both ends, derivatives consistent, bounds kept."""

import numpy as np
import pytest
from scipy.optimize import brentq

from ama_pin.core.errors import ConfigError
from ama_pin.model.kinematics import beta, branch_of, gamma
from ama_pin.model.robot import load_arm
from ama_pin.model.identification import (Regressor, fit_structured, friction_columns,
                                          inertial_parameters, payload_parameters)
from ama_pin.planning.excitation import (Excitation, ExcitationSettings, design,
                                         design_excitation, excitation_reference)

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


SWEEP = ExcitationSettings(samples=60, max_iterations=2, period_s=4.0, harmonics=3, sweep_s=8.0,
                           sweep_ramp_s=0.6)


@pytest.fixture(scope="module")
def swept():
    return design(load_arm(), Q0, 12.0, 0.01, SWEEP)


def test_friction_sweep_passes_at_two_constant_speeds_both_ways_and_ends_at_rest(swept):
    """The sweep after the Fourier periods: every joint moves; each joint has stretches of
    constant speed (the passes' speeds) in both directions over a range of speeds; at rest
    at q0 at its end; q̇, q̈ match finite differences."""
    sweep = swept.sweep
    assert swept.duration_s == pytest.approx(12.0) and sweep.duration_s == pytest.approx(8.0)
    assert np.all(sweep.amplitude_rad > 0.02)
    t = swept.fourier_s + np.linspace(0.0, sweep.duration_s, 4001)
    q, dq, ddq = swept.evaluate(t)
    assert np.abs(q[-1] - Q0).max() < 1e-12 and np.abs(dq[[0, -1]]).max() < 1e-12
    assert np.abs(ddq[[0, -1]]).max() < 1e-9
    for j in range(3):
        cruise = (np.abs(ddq[:, j]) < 1e-12) & (np.abs(dq[:, j]) > 1e-9)  # constant speed
        speeds = set(np.unique(np.round(dq[cruise, j], 9)))
        assert speeds == set(np.round(sweep.speeds_rad_s[:, j], 9))
        v = sweep.speeds_rad_s[:, j]
        assert (v > 0).sum() == 2 and (v < 0).sum() == 2  # both directions
        assert np.abs(v).max() > 1.5 * np.abs(v).min()  # a range of speeds
    h = 1e-5
    tm = swept.fourier_s + np.linspace(0.1, 7.9, 13)
    qp, qm = swept.evaluate(tm + h)[0], swept.evaluate(tm - h)[0]
    q_, dq_, ddq_ = swept.evaluate(tm)
    assert np.abs((qp - qm) / (2 * h) - dq_).max() < 1e-7
    assert np.abs((qp - 2 * q_ + qm) / h**2 - ddq_).max() < 1e-3


def test_friction_sweep_keeps_the_bounds(swept):
    """Velocity bound of the sweep, singular-line clearance, branch of the start, and the
    duration check counts the sweep."""
    arm = load_arm()
    ref = excitation_reference(arm, swept, 12.0, 0.01)
    assert np.abs(ref.dq_rad_s).max() <= SWEEP.sweep_velocity_max_rad_s + 1e-9
    assert np.min(np.sign(beta(arm.geometry, Q0)) * beta(arm.geometry, ref.q_rad)) >= SWEEP.beta_margin_m - 1e-3
    assert np.min(np.sign(gamma(arm.geometry, Q0)) * gamma(arm.geometry, ref.q_rad)) >= SWEEP.gamma_margin_m - 1e-3
    assert set(branch_of(arm.geometry, ref.q_rad)) == {ref.branch}
    with pytest.raises(ConfigError, match="duration"):
        design(arm, Q0, 10.0, 0.01, SWEEP)  # 2 s of Fourier: not a whole period


def test_friction_sweep_makes_viscous_and_coulomb_friction_identifiable(swept, designed):
    """Along the excitation (reference states), the friction coefficients of the structured
    fit are recovered to 1e-6 from noise-free torques, and the worst joint's viscous standard
    deviation per unit white torque noise is at least 25 % smaller with the sweep than on
    Fourier periods alone of the same length (the slow joint of the Fourier part gains most)."""
    arm = load_arm()
    wrist = arm.model.frames[arm.wrist_frame_id]
    pi_desc = inertial_parameters(arm.model)
    pi_pay = np.zeros(30)
    pi_pay[20:] = payload_parameters(wrist.placement)
    friction = np.array([0.05, 0.05, 0.05, 0.1, 0.1, 0.1])
    reg = Regressor(arm.model)
    t = np.arange(0.0, 12.0, 0.01)

    def friction_std(excitation):
        q, dq, ddq = excitation.evaluate(t)
        y, fr = reg.stacked(q, dq, ddq), friction_columns(dq, 0.01)
        fit = fit_structured(y, fr, y @ (1.15 * pi_desc + 0.3 * pi_pay) + fr @ friction,
                             pi_desc, pi_pay)
        assert np.abs(np.r_[fit.viscous_nm_s_rad, fit.coulomb_nm] - friction).max() < 1e-6
        a = np.column_stack([y @ pi_desc, y @ pi_pay, fr])
        return np.sqrt(np.diag(np.linalg.inv(a.T @ a)))[2:]

    with_sweep = friction_std(swept)
    fourier_only = friction_std(Excitation(designed, 3))
    assert with_sweep[:3].max() < 0.75 * fourier_only[:3].max()  # viscous
