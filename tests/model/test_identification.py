"""The identification's model layer: regressor, base parameters, fits, physical consistency."""

import numpy as np
import pinocchio as pin
import pytest

from ama_pin.model.aerial import mount_arm_on_drone
from ama_pin.model.identification import (Regressor, base_parameters, fit_structured,
                                          friction_columns, inertial_parameters,
                                          payload_parameters, physically_consistent,
                                          strongest_tone, tone_columns, weighted_least_squares)
from ama_pin.model.robot import load_arm


@pytest.fixture(scope="module")
def arm():
    return load_arm()


def _states(rng, n):
    return (rng.uniform(-np.pi, np.pi, (n, 3)), rng.standard_normal((n, 3)),
            rng.standard_normal((n, 3)))


def _base(rng, n):
    quat = rng.standard_normal((n, 4))
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    return (np.hstack([rng.standard_normal((n, 3)), quat]), rng.standard_normal((n, 6)),
            rng.standard_normal((n, 6)))


def test_regressor_times_parameters_is_rnea_on_random_states(arm):
    """τ = Y(q, q̇, q̈)·π equals Pinocchio's rnea to 1e-10 for the loaded arm (locked wrist and
    payload merged into body 3), fixed base and under a moving drone base."""
    rng = np.random.default_rng(3)
    plant = arm.with_payload(0.3, 1.15)
    pi = inertial_parameters(plant)
    reg = Regressor(arm.model)
    q, dq, ddq = _states(rng, 50)
    data = plant.createData()
    tau = np.concatenate([pin.rnea(plant, data, q[k], dq[k], ddq[k]) for k in range(50)])
    assert np.abs(reg.stacked(q, dq, ddq) @ pi - tau).max() < 1e-10
    bq, bv, ba = _base(rng, 50)
    mounted = mount_arm_on_drone(plant)
    fdata = mounted.model.createData()
    tau_f = np.concatenate([pin.rnea(mounted.model, fdata, np.r_[bq[k], q[k]], np.r_[bv[k], dq[k]],
                                     np.r_[ba[k], ddq[k]])[6:] for k in range(50)])
    assert np.abs(reg.stacked(q, dq, ddq, bq, bv, ba) @ pi - tau_f).max() < 1e-10
    assert np.abs(tau_f - tau).max() > 0.1  # the base motion matters


def test_base_parameters_are_a_basis_of_the_regressor(arm):
    """Y_dep = Y_ind K on fresh random states, and the 15 base parameters of the PUMA-type
    positioning arm (Izz-type of link 1 regrouped, m1, m2 unidentifiable)."""
    basis = base_parameters(arm.model)
    assert basis.rank == 15
    rng = np.random.default_rng(11)
    y = Regressor(arm.model).stacked(*_states(rng, 40))
    y_i, y_d = y[:, basis.independent], y[:, basis.dependent]
    assert np.abs(y_d - y_i @ basis.combination).max() < 1e-10 * np.abs(y).max()
    assert np.linalg.matrix_rank(y_i) == 15
    assert {"m1", "m2", "mx1", "my1", "mz1"} <= set(basis.unidentifiable())
    assert "m3" not in basis.unidentifiable()  # regrouped into link 2 (a2 m3)


def test_base_parameters_recovered_from_noise_free_data(arm):
    """Least squares on noise-free torques of the loaded arm recovers β = π_ind + K π_dep to
    1e-8 (relative), with the friction coefficients."""
    rng = np.random.default_rng(5)
    plant = arm.with_payload(0.3, 1.15)
    basis = base_parameters(arm.model)
    q, dq, ddq = _states(rng, 200)
    data = plant.createData()
    fr = friction_columns(dq, 0.01)
    friction = np.array([0.05, 0.04, 0.03, 0.1, 0.12, 0.08])
    tau = np.concatenate([pin.rnea(plant, data, q[k], dq[k], ddq[k]) for k in range(200)]) \
        + fr @ friction
    y = Regressor(arm.model).stacked(q, dq, ddq)
    fit = weighted_least_squares(np.hstack([y[:, basis.independent], fr]), tau)
    truth = np.concatenate([basis.of(inertial_parameters(plant)), friction])
    assert np.abs(fit.values - truth).max() < 1e-8 * np.abs(truth).max()


def test_structured_fit_recovers_scale_payload_and_friction(arm):
    """s·π_desc + m_p·π_payload + friction is recovered exactly from noise-free data under a
    moving base, and the result is physically consistent."""
    rng = np.random.default_rng(8)
    wrist = arm.model.frames[arm.wrist_frame_id]
    pi_desc = inertial_parameters(arm.model)
    pi_pay = np.zeros(30)
    pi_pay[20:] = payload_parameters(wrist.placement)
    friction = np.array([0.05, 0.05, 0.05, 0.1, 0.1, 0.1])
    q, dq, ddq = _states(rng, 100)
    y = Regressor(arm.model).stacked(q, dq, ddq, *_base(rng, 100))
    fr = friction_columns(dq, 0.01)
    tau = y @ (1.15 * pi_desc + 0.3 * pi_pay) + fr @ friction
    fit = fit_structured(y, fr, tau, pi_desc, pi_pay)
    assert fit.mass_scale == pytest.approx(1.15, rel=1e-9)
    assert fit.payload_kg == pytest.approx(0.3, rel=1e-9)
    assert np.allclose(fit.viscous_nm_s_rad, 0.05, rtol=1e-8)
    assert np.allclose(fit.coulomb_nm, 0.1, rtol=1e-8)
    assert physically_consistent(fit.pi) == []


def test_structured_fit_respects_the_bounds(arm):
    """Torques that a negative payload would fit best give m_p = 0 (bound active), never < 0."""
    rng = np.random.default_rng(9)
    wrist = arm.model.frames[arm.wrist_frame_id]
    pi_desc = inertial_parameters(arm.model)
    pi_pay = np.zeros(30)
    pi_pay[20:] = payload_parameters(wrist.placement)
    q, dq, ddq = _states(rng, 60)
    y = Regressor(arm.model).stacked(q, dq, ddq)
    fit = fit_structured(y, None, y @ (pi_desc - 0.1 * pi_pay), pi_desc, pi_pay)
    assert fit.payload_kg == 0.0 and 1 in fit.fit.active_bounds
    assert physically_consistent(fit.pi) == []


def test_physical_consistency_check_catches_each_violation(arm):
    """Negative mass, a non-positive-definite inertia and a triangle-inequality violation are
    each reported; the arm's own parameters pass."""
    pi = inertial_parameters(arm.model)
    assert physically_consistent(pi) == []

    def body3(mass, inertia_com):
        out = pi.copy()
        i = inertia_com
        out[20:30] = [mass, 0, 0, 0, i[0, 0], i[0, 1], i[1, 1], i[0, 2], i[1, 2], i[2, 2]]
        return out

    neg = pi.copy()
    neg[20] = -0.1
    assert "mass" in physically_consistent(neg)[0]
    assert "positive definite" in physically_consistent(body3(1.0, np.diag([1.0, 1.0, -0.1])))[0]
    assert "I1 + I2" in physically_consistent(body3(1.0, np.diag([0.1, 0.1, 0.3])))[0]


def test_standard_deviations_count_a_coloured_disturbance():
    """A wind-like disturbance (slow sinusoids, random phases per joint) on top of white noise:
    over 150 repetitions the white-residual standard deviations understate the estimates'
    spread (below 0.6× of it), the Newey–West ones (lag 2 s) do not (between 1× and 3×: on the
    safe side, the Bartlett window smears the disturbance's spectrum)."""
    rng = np.random.default_rng(21)
    dt, n = 0.01, 1500
    t = np.arange(n) * dt
    # regressor columns: slow, smooth signals per joint (like an excitation's)
    a = np.zeros((n, 3, 2))
    for i in range(3):
        a[:, i, 0] = np.sin(2 * np.pi * (0.23 + 0.05 * i) * t + i)
        a[:, i, 1] = np.sign(np.sin(2 * np.pi * 0.11 * t + 0.7 * i))
    a = a.reshape(3 * n, 2)
    truth = np.array([0.05, 0.1])
    estimates, white, hac = [], [], []
    for _ in range(150):
        wind = (0.1 * np.sin(2 * np.pi * 0.5 * t[:, None] + rng.uniform(0, 2 * np.pi, 3))
                + 0.05 * np.sin(2 * np.pi * 1.3 * t[:, None] + rng.uniform(0, 2 * np.pi, 3)))
        b = a @ truth + wind.reshape(-1) + 0.005 * rng.standard_normal(3 * n)
        fit = weighted_least_squares(a, b, lag=200)
        estimates.append(fit.values)
        white.append(fit.std_white)
        hac.append(fit.std)
    spread = np.std(estimates, axis=0)
    assert np.all(np.mean(white, axis=0) < 0.6 * spread)
    assert np.all(np.mean(hac, axis=0) > spread)
    assert np.all(np.mean(hac, axis=0) < 3.0 * spread)


def test_strongest_tone_finds_a_sinusoid_and_nothing_in_white_noise():
    """Two logs of white noise plus a 0.1-amplitude sinusoid at 0.73 Hz (other phases per joint
    and log): the frequency comes out to 1e-3 Hz; white noise alone gives no tone; the tone's
    columns fitted by least squares remove it from the residual (amplitude and phase free per
    joint and log)."""
    rng = np.random.default_rng(2)
    dt, n = 0.01, 1200
    t = np.tile(np.arange(n) * dt, 2)
    segment = np.repeat([0, 1], n)
    noise = 0.02 * rng.standard_normal((2 * n, 3))
    tone = 0.1 * np.sin(2 * np.pi * 0.73 * t[:, None] + rng.uniform(0, 2 * np.pi, (2, 3))[segment])
    f = strongest_tone(noise + tone, t, segment, dt, (0.2, 4.0), 50.0)
    assert f == pytest.approx(0.73, abs=1e-3)
    assert strongest_tone(noise, t, segment, dt, (0.2, 4.0), 50.0) is None
    cols = tone_columns(t, segment, [f])
    assert cols.shape == (6 * n, 12)
    b = (noise + tone).reshape(-1)
    res = b - cols @ np.linalg.lstsq(cols, b, rcond=None)[0]
    assert np.std(res) == pytest.approx(0.02, rel=0.05)
