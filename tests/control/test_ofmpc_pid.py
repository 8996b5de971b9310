"""The fair baselines: offset-free MPC (observer, no RBF) and PID with gravity compensation."""

from __future__ import annotations

import numpy as np

from ama_pin.control.factory import make_controller
from ama_pin.control.pid import pid_gains
from ama_pin.control.settings import ControllerSettings, first_order_gain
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
    """d̂_k = d̂_{k−1} + λ (M0/T)(q̇_k − q̇⁻_k), q̇⁻ the augmented model's velocity prediction."""
    settings = ControllerSettings()
    ctl = make_controller("ofmpc", full_dyn, None, settings)
    ref = hold_reference(kit, 2.0)
    rng = np.random.default_rng(10)
    q, dq = kit.Q0.copy(), np.zeros(3)
    tau = full_dyn.gravity(q) + 0.3
    ctl.reset(ref, Measurement(0.0, q, dq), tau)
    lam, dt, d_hat = first_order_gain(settings.ofmpc.bandwidth_hz, 0.01), 0.01, np.zeros(3)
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
