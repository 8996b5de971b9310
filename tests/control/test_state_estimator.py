"""The joint-state Kalman filter: closed forms, convergence, and against the plant's true state."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ama_pin.control.factory import make_controller
from ama_pin.control.settings import ControllerSettings, StateEstimatorSettings
from ama_pin.control.state_estimator import (JointStateEstimator, SensorNoise,
                                             StateEstimatingController, steady_state_gain)
from ama_pin.core.errors import ConfigError
from ama_pin.model.robot import load_arm
from ama_pin.experiment.setup import sensor_noise
from ama_pin.experiment.assemble import run_scenario
from ama_pin.experiment.setup import controller_settings
from ama_pin.experiment.scenario import load_scenario
from ama_pin.experiment.compensators import load_compensator

T = 0.01


class UnitInertia:
    """M = I, n = 0: the model acceleration is the torque itself."""

    def mass_matrix(self, q):
        return np.eye(3)

    def nonlinear_effects(self, q, dq):
        return np.zeros(3)


def _noise(sq=1e-4, sv=5e-3, lag=0.0):
    return SensorNoise((sq,) * 3, (sv,) * 3, lag)


def test_one_dimensional_gain_is_the_closed_form():
    """Random walk x⁺ = x + w (var q), z = x + v (var r): P⁻ = (q + √(q² + 4qr))/2, K = P⁻/(P⁻ + r)."""
    for q, r in ((1e-4, 1e-2), (1.0, 1.0), (3.0, 0.2)):
        k, p = steady_state_gain(np.eye(1), np.eye(1), np.array([[q]]), np.array([[r]]))
        p_closed = 0.5 * (q + np.sqrt(q * q + 4 * q * r))
        assert p[0, 0] == pytest.approx(p_closed, rel=1e-9)
        assert k[0, 0] == pytest.approx(p_closed / (p_closed + r), rel=1e-9)


def test_alpha_beta_gains_of_the_white_acceleration_model():
    """[q, q̇] with white acceleration (piecewise constant, var σ_a²), position measured: the
    steady-state gains are Kalata's α-β filter, β²/(1 − α) = λ² with λ = σ_a T²/σ_z and
    β = 2(2 − α) − 4√(1 − α)."""
    sa, sz = 0.5, 1e-3
    f = np.array([[1.0, T], [0.0, 1.0]])
    g = np.array([[0.5 * T * T], [T]])
    k, _ = steady_state_gain(f, np.array([[1.0, 0.0]]), sa * sa * g @ g.T, np.array([[sz * sz]]))
    alpha, beta = k[0, 0], k[1, 0] * T
    lam = sa * T * T / sz
    assert beta * beta / (1 - alpha) == pytest.approx(lam * lam, rel=1e-8)
    assert beta == pytest.approx(2 * (2 - alpha) - 4 * np.sqrt(1 - alpha), rel=1e-6)  # cancellation


def test_constant_velocity_is_tracked_exactly():
    """Exact measurements of q = q0 + v t, q̇ = v and no torque: the estimate converges to them."""
    est = JointStateEstimator(UnitInertia(), T, _noise(), StateEstimatorSettings("kalman", 10.0))
    v = np.array([0.3, -0.2, 0.1])
    est.reset(np.zeros(3), np.zeros(3))      # starts wrong in velocity
    for k in range(1, 400):
        q_hat, dq_hat = est.update(v * k * T, v, np.zeros(3), np.zeros(3))
    np.testing.assert_allclose(dq_hat, v, atol=1e-9)
    np.testing.assert_allclose(q_hat, v * 399 * T, atol=1e-9)
    np.testing.assert_allclose(est.x[:, 2], 0.0, atol=1e-8)


def test_unmodelled_constant_acceleration_ends_in_the_disturbance_state():
    """The model says a = u = 0.5 rad/s² but the joints accelerate at 2 rad/s² (a measured lag
    through the velocity filter included): d̂ → 1.5 rad/s², q̇̂ → the true velocity, no offset."""
    lag = 1.0 / (2 * np.pi * 200.0)
    est = JointStateEstimator(UnitInertia(), T, _noise(lag=lag),
                              StateEstimatorSettings("kalman", 10.0))
    a_true, u = 2.0, np.full(3, 0.5)
    est.reset(np.zeros(3), np.zeros(3))
    for k in range(1, 600):
        t = k * T
        q_hat, dq_hat = est.update(np.full(3, 0.5 * a_true * t * t),
                                   np.full(3, a_true * (t - lag)), u, np.zeros(3))
    np.testing.assert_allclose(est.x[:, 2], a_true - 0.5, atol=1e-7)
    np.testing.assert_allclose(dq_hat, a_true * 599 * T, atol=1e-7)


def test_the_model_torque_drives_the_prediction():
    """With the acceleration fully explained by the held torque plus the controller's model
    torque, d̂ stays 0 (the model torque enters with the sign of the controllers' model)."""
    est = JointStateEstimator(UnitInertia(), T, _noise(), StateEstimatorSettings("kalman", 10.0))
    est.reset(np.zeros(3), np.zeros(3))
    for k in range(1, 300):
        t = k * T
        est.update(np.full(3, 0.5 * 3.0 * t * t), np.full(3, 3.0 * t), np.full(3, 1.0),
                   np.full(3, 2.0))
    np.testing.assert_allclose(est.x[:, 2], 0.0, atol=1e-7)


def test_sensor_noise_from_the_scenario():
    """σ² = step²/12 + σ_noise²: 16-bit over ±12.5 rad and 12-bit over ±30 rad/s, the
    scenario's noise, the V_BW time constant."""
    noise = sensor_noise(load_scenario("hardware"))
    dq_step, dv_step = 25.0 / 65535, 60.0 / 4095
    assert noise.position_sigma_rad[0] == pytest.approx(np.sqrt(dq_step**2 / 12 + 2e-4**2))
    assert noise.velocity_sigma_rad_s[2] == pytest.approx(np.sqrt(dv_step**2 / 12 + 2e-3**2))
    assert noise.velocity_lag_s == pytest.approx(1 / (2 * np.pi * 200.0))
    ideal = sensor_noise(load_scenario("standard"))
    assert ideal.velocity_sigma_rad_s == (2e-3,) * 3 and ideal.velocity_lag_s == 0.0


def test_bad_settings_are_config_errors():
    arm = load_arm()
    scenario = load_scenario("hardware")
    from ama_pin.experiment.setup import controller_dynamics
    dyn = controller_dynamics(scenario, arm)
    settings = ControllerSettings(state_estimator=StateEstimatorSettings("particle"))
    with pytest.raises(ConfigError, match="state_estimator"):
        make_controller("mpc", dyn, arm, settings, sensor_noise=sensor_noise(scenario))
    settings = ControllerSettings(state_estimator=StateEstimatorSettings("kalman"))
    with pytest.raises(ConfigError, match="noise"):
        make_controller("mpc", dyn, arm, settings)
    with pytest.raises(ConfigError, match="jerk_psd"):
        make_controller("pid", dyn, arm, replace(settings, state_estimator=StateEstimatorSettings(
            "kalman", -1.0)), sensor_noise=sensor_noise(scenario))
    with pytest.raises(ConfigError, match="position_sigma_rad"):
        SensorNoise((0.0, 1e-4, 1e-4), (1e-3,) * 3)


@pytest.mark.parametrize("controller", ["mpc+rbf", "pid"])
def test_estimate_against_the_plant_true_state(controller):
    """On the MIT sensor (quantised, filtered replies), RMS over a 2 s run against the plant's
    true state: the position estimate is closer than the decoded position (less than 0.7×;
    measured 0.45×). The velocity estimate is not better than the decoded one (measured
    1.0–1.16×, docs/controllers.md: the controllers' models miss more acceleration per period
    than the 12-bit step is worth); the bound 1.25× catches a filter that goes wrong."""
    arm = load_arm()
    scenario = load_scenario("hardware")
    scenario = replace(scenario, reference=replace(scenario.reference, duration_s=2.0),
                       controller=replace(scenario.controller, state_estimator="kalman"))
    comp = load_compensator(scenario.controller.compensator, arm) if "+rbf" in controller else None
    result = run_scenario(scenario, controller, 3, compensator=comp, quiet=True, train=False)
    log = result.log
    assert log.info["dq_est_rad_s"].shape == log.dq_true_rad_s.shape

    def rms(a, b):
        return float(np.sqrt(np.mean((a - b) ** 2)))

    raw_v, est_v = rms(log.dq_meas_rad_s, log.dq_true_rad_s), rms(log.info["dq_est_rad_s"],
                                                                  log.dq_true_rad_s)
    raw_q, est_q = rms(log.q_meas_rad, log.q_true_rad), rms(log.info["q_est_rad"],
                                                            log.q_true_rad)
    assert est_q < 0.7 * raw_q
    assert est_v < 1.25 * raw_v


def test_wrapper_passes_the_estimate_and_the_controllers_attributes():
    arm = load_arm()
    scenario = replace(load_scenario("hardware"),
                       controller=replace(load_scenario("hardware").controller,
                                          state_estimator="kalman"))
    settings = controller_settings(scenario, arm)
    assert settings.state_estimator.kind == "kalman"
    from ama_pin.experiment.setup import controller_dynamics
    ctl = make_controller("ofmpc", controller_dynamics(scenario, arm), arm, settings,
                          sensor_noise=sensor_noise(scenario))
    assert isinstance(ctl, StateEstimatingController)
    assert ctl.name == "ofmpc" and ctl.estimator is ctl.controller.estimator


def test_sensor_noise_follows_the_backends_motors_file():
    """On CAN the steps are the backend's motors' (here ±60 rad/s: twice the velocity step) and
    the gear ratio divides them onto the joint side; the lag is the scenario's V_BW."""
    from ama_pin.hardware.motors import load_motors
    from ama_pin.sim.mock import MockBackend
    motors = load_motors().motors
    wide = [replace(m, ranges=replace(m.ranges, velocity_rad_s=(-60.0, 60.0))) for m in motors]
    wide[2] = replace(wide[2], gear_ratio=2.0)
    backend = MockBackend()
    backend.motors = tuple(wide)
    scenario = load_scenario("hardware")
    noise = sensor_noise(scenario, backend)
    step = 120.0 / 4095
    assert noise.velocity_sigma_rad_s[0] == pytest.approx(np.sqrt(step**2 / 12 + 2e-3**2))
    assert noise.velocity_sigma_rad_s[2] == pytest.approx(np.sqrt((step / 2)**2 / 12 + 2e-3**2))
    assert noise.velocity_lag_s == pytest.approx(1 / (2 * np.pi * 200.0))
    # the ideal sensor on a CAN backend: the motors' steps all the same
    ideal = replace(scenario, sensor=replace(scenario.sensor, model="ideal"))
    assert sensor_noise(ideal, backend).velocity_sigma_rad_s == noise.velocity_sigma_rad_s


def test_sensor_noise_of_a_differenced_velocity_is_what_the_sensor_makes():
    """With ``velocity = "difference"`` the estimator is told the 16-bit position's σ and
    σ_v = √2 σ_q / T; a differenced sensor fed a joint moving at constant speed (noise drawn
    as the backend draws it) shows that spread of Δq/T about the true speed (±10 %)."""
    import dataclasses
    from ama_pin.experiment.setup import make_sensor
    scenario = load_scenario("real-world")
    noise = sensor_noise(scenario)
    step = 25.0 / 65535
    sq = np.sqrt(step**2 / 12 + 2e-4**2)
    assert noise.position_sigma_rad == pytest.approx((sq,) * 3)
    assert noise.velocity_sigma_rad_s == pytest.approx((np.sqrt(2) * sq / T,) * 3)
    ideal = dataclasses.replace(scenario, sensor=dataclasses.replace(scenario.sensor,
                                                                     velocity="measured"))
    assert sensor_noise(ideal).velocity_sigma_rad_s == (2e-3,) * 3
    sensor = make_sensor(scenario)
    rng = np.random.default_rng(3)
    speed = np.array([0.1, -0.23, 0.31])
    errors = []
    sensor.reset(0.0, np.zeros(3), np.zeros(3), np.zeros(3))
    for k in range(3000):                      # inside the encoder's ±12.5 rad
        q_true = 0.2 + speed * k * T
        _, dq, _ = sensor.measure(k * T, q_true + rng.normal(0.0, 2e-4, 3), speed, np.zeros(3))
        if k:
            errors.append(dq - speed)
    assert np.std(errors, axis=0) == pytest.approx(noise.velocity_sigma_rad_s, rel=0.10)
