"""The fair baselines: offset-free MPC (observer, no RBF) and PID with gravity compensation."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ama_pin.control.factory import make_controller
from ama_pin.control.pid import pid_gains
from ama_pin.control.ofmpc import VelocityDisturbanceObserver
from ama_pin.control.settings import ControllerSettings, OffsetFreeSettings, for_control_period
from ama_pin.core.protocols import Measurement


def hold_reference(kit, seconds=4.0):
    """The start pose held (q̇_d = q̈_d = 0)."""
    return kit.quintic_reference(kit.Q0, kit.Q0, 1.0, hold_s=seconds - 1.0)


def steady_error_rad(log, ref, last_s=0.5):
    n = int(last_s / 0.01)
    return float(np.max(np.abs(log.q_true_rad[-n:] - ref.q_rad[-n:])))


def test_ofmpc_removes_the_offset_plain_mpc_keeps(kit, full_dyn, loaded_dyn):
    """Full nominal model, loaded plant (constant model error), pose held: plain MPC keeps a
    steady offset (no integral action), the offset-free MPC drives it to ~0 without any limit
    broken by its own command."""
    ref = hold_reference(kit)
    tau0 = loaded_dyn.gravity(kit.Q0)
    err = {}
    for name in ("mpc", "ofmpc"):
        log = kit.run(make_controller(name, full_dyn), kit.QuickBackend(loaded_dyn), ref, tau0)
        assert not log.violation.any() and not log.qp_failed.any() and not log.clipped.any()
        err[name] = steady_error_rad(log, ref)
    assert err["mpc"] > 1e-2
    assert err["ofmpc"] < 1e-4


def test_ofmpc_observer_is_the_augmented_model_innovation(kit, full_dyn):
    """d̂_k = d̂_{k−1} + Λ (M0/T)(q̇_k − q̇⁻_k), q̇⁻ the augmented model's velocity prediction,
    Λ = diag(1 − e^{−2π f_i T}) with a pole per joint, from d̂_0 = G0(q0) − u(−1) (at rest)."""
    bandwidths = (3.0, 9.0, 20.0)
    settings = ControllerSettings(ofmpc=replace(OffsetFreeSettings(), bandwidth_hz=bandwidths))
    ctl = make_controller("ofmpc", full_dyn, None, settings)
    ref = hold_reference(kit, 2.0)
    rng = np.random.default_rng(10)
    q, dq = kit.Q0.copy(), np.zeros(3)
    tau = full_dyn.gravity(q) + np.array([0.3, -0.2, 0.1])
    ctl.reset(ref, Measurement(0.0, q, dq), tau)
    dt = 0.01
    lam = 1.0 - np.exp(-2.0 * np.pi * np.array(bandwidths) * dt)
    d_hat = full_dyn.gravity(q) - tau      # the model holds q0 with u(−1): M0·0 + G0 = u + d
    for k in range(1, 6):
        q_new, dq_new = q + 0.01 * rng.standard_normal(3), dq + 0.05 * rng.standard_normal(3)
        u_prev = ctl._u_prev.copy()
        out = ctl.step(k, Measurement(k * dt, q_new, dq_new))
        qb, dqb = 0.5 * (q + q_new), 0.5 * (dq + dq_new)
        m0 = full_dyn.mass_matrix(qb)
        dq_pred = dq + dt * np.linalg.solve(m0, u_prev - full_dyn.nonlinear_effects(qb, dqb)
                                            + d_hat)
        d_hat = d_hat + lam * (m0 @ (dq_new - dq_pred)) / dt
        np.testing.assert_allclose(out.info["f0_dob_nm"], d_hat, atol=1e-9)
        q, dq = q_new, dq_new


def test_ofmpc_bumpless_start_holds_the_pose_from_the_first_step(kit, nominal_dyn, loaded_dyn):
    """The paper's nominal model (gravity wrong by several N·m), loaded plant at rest holding its
    pose with u(−1): with the bumpless start the arm barely moves in the first 0.3 s; from
    d̂_0 = 0 the model's gravity error makes it sag by far more."""
    ref = hold_reference(kit, 1.0)
    tau0 = loaded_dyn.gravity(kit.Q0)
    assert np.max(np.abs(nominal_dyn.gravity(kit.Q0) - tau0)) > 1.0   # a real model error
    sag = {}
    for bumpless in (True, False):
        of = replace(OffsetFreeSettings(), bumpless_start=bumpless)
        ctl = make_controller("ofmpc", nominal_dyn, None, ControllerSettings(ofmpc=of))
        log = kit.run(ctl, kit.QuickBackend(loaded_dyn), ref, tau0)
        sag[bumpless] = float(np.max(np.abs(log.q_true_rad[:30] - kit.Q0)))
    assert sag[True] < 1e-3
    assert sag[False] > 10 * sag[True]


def test_ofmpc_runs_with_its_own_weights(full_dyn):
    """The offset-free MPC's QP weights are ``ofmpc.weight_*``, not the compensated MPC's."""
    of = replace(OffsetFreeSettings(), weight_q=(1.0, 2.0, 3.0), weight_dq=(4.0, 5.0, 6.0),
                 weight_du=(7.0, 8.0, 9.0))
    settings = ControllerSettings(ofmpc=of)
    ctl = make_controller("ofmpc", full_dyn, None, settings)
    assert (ctl.settings.mpc.weight_q, ctl.settings.mpc.weight_dq, ctl.settings.mpc.weight_du) \
        == ((1.0, 2.0, 3.0), (4.0, 5.0, 6.0), (7.0, 8.0, 9.0))
    assert settings.mpc.weight_q != of.weight_q     # the MPC's own left alone
    carried = for_control_period(settings, 0.002)   # r = 5: Q / r, R × r
    np.testing.assert_allclose(carried.ofmpc.weight_q, np.array([1.0, 2.0, 3.0]) / 5)
    np.testing.assert_allclose(carried.ofmpc.weight_du, np.array([7.0, 8.0, 9.0]) * 5)


def test_velocity_disturbance_finds_a_bias_and_the_difference_lag():
    """d̂_v converges to a constant bias on the measured velocity, and to −T q̈/2 for a velocity
    from encoder differences under a constant acceleration (that velocity lags by T/2)."""
    dt, bias, a = 0.01, np.array([0.05, -0.02, 0.01]), np.array([0.5, -1.0, 2.0])
    obs = VelocityDisturbanceObserver(dt, (5.0, 5.0, 5.0))
    t = np.arange(400) * dt
    q = np.outer(np.sin(t), [0.3, 0.2, 0.1])
    dq = np.outer(np.cos(t), [0.3, 0.2, 0.1])
    obs.reset(q[0], dq[0] + bias)
    for k in range(1, len(t)):
        est = obs.update(q[k], dq[k] + bias)
    np.testing.assert_allclose(est, bias, atol=2e-4)
    q = 0.5 * np.outer(t**2, a)                       # constant acceleration a
    dq_diff = np.vstack([np.zeros(3), np.diff(q, axis=0) / dt])
    obs.reset(q[1], dq_diff[1])
    for k in range(2, len(t)):
        est = obs.update(q[k], dq_diff[k])
    np.testing.assert_allclose(est, -0.5 * dt * a, rtol=1e-6)


def test_ofmpc_with_velocity_disturbance_removes_a_velocity_bias(kit, full_dyn, loaded_dyn):
    """A constant bias on the measured velocity makes the plain offset-free MPC hold the pose
    off (it drives the biased q̇ to zero); with the output disturbance estimated it holds it."""
    bias = np.array([0.02, -0.02, 0.02])

    class Biased(kit.QuickBackend):
        def _meas(self):
            m = super()._meas()
            return Measurement(m.t_s, m.q_rad, m.dq_rad_s + bias, truth=m.truth)

    ref = hold_reference(kit, 4.0)
    tau0 = loaded_dyn.gravity(kit.Q0)
    err = {}
    for on in (False, True):
        of = replace(OffsetFreeSettings(), velocity_disturbance=on)
        ctl = make_controller("ofmpc", full_dyn, None, ControllerSettings(ofmpc=of))
        log = kit.run(ctl, Biased(loaded_dyn), ref, tau0)
        assert not log.violation.any()
        err[on] = steady_error_rad(log, ref)
    assert err[True] < 0.2 * err[False]


def test_pid_gains_place_a_triple_pole():
    """J s³ + K_d s² + K_p s + K_i has a triple root at −ω for each joint."""
    j, w = np.array([0.1, 0.2, 0.05]), 10.0
    kp, ki, kd = pid_gains(j, w)
    for i in range(3):
        roots = np.roots([j[i], kd[i], kp[i], ki[i]])
        np.testing.assert_allclose(roots, -w, atol=1e-3 * w)


def test_pid_holds_a_loaded_pose_without_offset(kit, nominal_dyn, loaded_dyn):
    """Gravity from the (wrong) nominal model, loaded plant: the integral removes the offset; the
    first command is the torque held (bumpless start)."""
    ref = hold_reference(kit, 6.0)
    tau0 = loaded_dyn.gravity(kit.Q0)
    ctl = make_controller("pid", nominal_dyn)
    log = kit.run(ctl, kit.QuickBackend(loaded_dyn), ref, tau0)
    np.testing.assert_allclose(log.tau_own_nm[0], tau0, atol=1e-9)
    assert steady_error_rad(log, ref) < 1e-3
    assert not log.clipped.any()


def test_pid_anti_windup_stops_integrating_into_a_clip(kit, full_dyn):
    """A step far away: the slew clip acts and the error pushes into it — the integral term does
    not grow on those joints; without the clip it grows by K_i e T."""
    ref = hold_reference(kit, 2.0)
    ctl = make_controller("pid", full_dyn)
    tau0 = full_dyn.gravity(kit.Q0)
    ctl.reset(ref, Measurement(0.0, kit.Q0, np.zeros(3)), tau0)
    before = ctl._integral_nm.copy()
    out = ctl.step(0, Measurement(0.0, kit.Q0 - 0.2, np.zeros(3)))   # e = +0.2 rad: clipped
    assert np.all(np.abs(out.tau_unclipped_nm - out.tau_nm) > 0)
    np.testing.assert_array_equal(ctl._integral_nm, before)
    ctl.reset(ref, Measurement(0.0, kit.Q0, np.zeros(3)), tau0)
    out = ctl.step(0, Measurement(0.0, kit.Q0 - 1e-5, np.zeros(3)))  # tiny error: no clip
    np.testing.assert_allclose(out.tau_unclipped_nm, out.tau_nm)
    np.testing.assert_allclose(ctl._integral_nm - before, ctl.ki * 1e-5 * 0.01, rtol=1e-9)
