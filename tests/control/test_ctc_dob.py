"""CTC + RBF (Eq. 27) and the disturbance observer against closed forms."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin

from ama_pin.core.protocols import Measurement
from ama_pin.control.compensator import Compensator
from ama_pin.control.ctc import CTCController
from ama_pin.control.dob import DisturbanceObserver
from ama_pin.control.factory import make_controller
from ama_pin.control.settings import CompensatorSettings, ControllerSettings, DOBSettings
from ama_pin.core.protocols import JointReference


def constant_reference(q, n=150, dt=0.01):
    t = np.arange(n) * dt
    z = np.zeros((n, 3))
    return JointReference(t, np.tile(q, (n, 1)), z, z, np.full((n, 3), np.nan), "LU")


def test_ctc_law_gives_the_commanded_acceleration_on_an_exact_model(full_dyn, kit):
    """With the plant's own model, ABA of the Eq. 27 torque is q̈_d − k_v ė − k_p e (RNEA vs ABA)."""
    ctc = CTCController(full_dyn, ControllerSettings(ctc_error_limit_rad=0.0,
                                                     ctc_rate_error_limit_rad_s=0.0))
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, dq = kit.Q0 + 0.2 * rng.standard_normal(3), rng.standard_normal(3)
        q_d = q + 0.01 * rng.standard_normal(3)
        dq_d, ddq_d = rng.standard_normal(3), rng.standard_normal(3)
        tau = ctc.law(q, dq, q_d, dq_d, ddq_d, np.zeros(3))
        ddq = pin.aba(full_dyn.model, full_dyn.model.createData(), q, dq, tau)
        v = ddq_d - ctc.kv * (dq - dq_d) - ctc.kp * (q - q_d)
        np.testing.assert_allclose(ddq, v, atol=1e-9)
    assert np.isclose(ctc.kp, ctc.settings.ctc_alpha_rad_s**2)
    assert np.isclose(ctc.kv, 2 * ctc.settings.ctc_alpha_rad_s)


def test_ctc_outer_loop_saturates_large_errors(full_dyn, kit):
    """Errors beyond the limits command the acceleration of the clipped error (no wind-up)."""
    ctc = CTCController(full_dyn)
    lim_e, lim_de = ctc.settings.ctc_error_limit_rad, ctc.settings.ctc_rate_error_limit_rad_s
    q, dq = kit.Q0, np.array([2.0, -3.0, 0.1])
    q_d = q - np.array([1.0, -0.5, 0.01])
    tau = ctc.law(q, dq, q_d, np.zeros(3), np.zeros(3), np.zeros(3))
    ddq = pin.aba(full_dyn.model, full_dyn.model.createData(), q, dq, tau)
    e = np.clip(q - q_d, -lim_e, lim_e)
    de = np.clip(dq, -lim_de, lim_de)
    np.testing.assert_allclose(ddq, -ctc.kv * de - ctc.kp * e, atol=1e-9)


def test_ctc_error_follows_the_sampled_error_dynamics(full_dyn, kit):
    """On the exact model the joint error obeys the sampled ë + k_v ė + k_p e = 0 (torque held 10 ms)."""
    ref = constant_reference(kit.Q0)
    ctc = CTCController(full_dyn, ControllerSettings(ctc_feedback_filter_hz=0.0))  # the bare law
    e0 = np.array([1e-3, -1e-3, 5e-4])
    backend = kit.QuickBackend(full_dyn)
    backend.start(kit.Q0 + e0, None)
    meas = backend._meas()
    tau_prev = full_dyn.gravity(kit.Q0 + e0)
    ctc.reset(ref, meas, tau_prev)
    e, de, dt = e0.copy(), np.zeros(3), 0.01
    for k in range(60):
        out = ctc.step(k, meas)
        assert not out.info["du_at_limit"].any()
        v = -ctc.kv * de - ctc.kp * e
        e, de = e + dt * de + 0.5 * dt**2 * v, de + dt * v
        meas = backend.step(out.tau_nm)
        np.testing.assert_allclose(meas.q_rad - kit.Q0, e, atol=2e-5)
    assert np.abs(e).max() < 0.05 * np.abs(e0).max()


def test_ctc_feedback_filter_is_a_first_order_lag_of_the_feedback_only(full_dyn, kit):
    """After a jump of the measured error the feedback part approaches the law's with ratio e^{−2π f T}; the feed-forward is unfiltered."""
    f_hz = 7.0
    ctc = CTCController(full_dyn, ControllerSettings(ctc_feedback_filter_hz=f_hz))
    ref = constant_reference(kit.Q0)
    zero = np.zeros(3)
    meas_a = Measurement(0.0, kit.Q0 + np.array([2e-4, -1e-4, 1e-4]), zero)
    meas_b = Measurement(0.0, kit.Q0 + np.array([-1e-4, 2e-4, 0.0]), zero)
    ctc.reset(ref, meas_a, full_dyn.gravity(meas_a.q_rad))
    ff_a, fb_a = ctc.law_parts(meas_a.q_rad, zero, kit.Q0, zero, zero, zero)
    ff_b, fb_b = ctc.law_parts(meas_b.q_rad, zero, kit.Q0, zero, zero, zero)
    np.testing.assert_allclose(ctc.step(0, meas_a).info["tau_unclipped_nm"], ff_a + fb_a,
                               atol=1e-12)
    ratio = np.exp(-2 * np.pi * f_hz * 0.01)
    for n in range(1, 6):
        out = ctc.step(n, meas_b)
        assert not out.info["du_at_limit"].any()
        np.testing.assert_allclose(out.info["tau_unclipped_nm"],
                                   ff_b + fb_b + ratio**n * (fb_a - fb_b), atol=1e-12)


def test_ctc_keeps_both_limits_and_reports_clipping(full_dyn, kit):
    """A far too fast reference: the CTC law's own command breaks the limits (counted as
    violations), its clipped torque obeys both at every step (the loop never clips) and the
    clipping is reported."""
    ctl = make_controller("ctc+rbf", full_dyn, None, None, Compensator.empty())
    ref = kit.quintic_reference(kit.Q0, kit.Q0 + np.array([1.0, -1.0, 1.0]), 0.3, hold_s=0.5)
    tau0 = full_dyn.gravity(kit.Q0)
    log = kit.run(ctl, kit.QuickBackend(full_dyn), ref, tau0)
    tau = np.vstack([tau0, log.tau_cmd_nm])
    assert log.violation.mean() > 0.3 and not log.clipped.any()
    assert np.abs(np.diff(tau, axis=0)).max() <= 0.05 + 1e-12 and np.abs(tau).max() <= 10.0
    assert log.info["du_at_limit"].mean() > 0.3 and ctl.stats.limited_steps > 0


def test_dob_is_a_first_order_lag():
    """For a constant residual d the estimate is d (1 − (1 − λ)^k), λ = 1 − exp(−2π f_c T)."""
    dob = DisturbanceObserver(DOBSettings(bandwidth_hz=4.0, output_limit_nm=5.0), 0.01)
    d = np.array([0.3, -1.0, 2.0])
    lam = 1 - np.exp(-2 * np.pi * 4.0 * 0.01)
    for k in range(1, 30):
        np.testing.assert_allclose(dob.update(d), d * (1 - (1 - lam) ** k), rtol=1e-12)


def test_observer_removes_the_offset_of_a_constant_torque(full_dyn, kit):
    """A constant external torque: plain MPC settles with an offset, MPC + DOB nearly without one."""
    d = np.array([0.15, -0.4, 0.3])
    ref = constant_reference(kit.Q0, n=250)
    errs = {}
    base = ControllerSettings()
    settings = replace(base, compensator=CompensatorSettings(online_gain=0.0),  # the RBF off
                       mpc_rbf_dob=replace(base.mpc_rbf_dob, online_gain=0.0))
    for name in ("mpc", "mpc+rbf+dob"):
        ctl = make_controller(name, full_dyn, None, settings, Compensator.empty())
        log = kit.run(ctl, kit.QuickBackend(full_dyn, disturbance=lambda t: d), ref,
                      full_dyn.gravity(kit.Q0))
        errs[name] = np.abs(log.q_true_rad[-50:] - kit.Q0).max()
        if name != "mpc":
            np.testing.assert_allclose(log.info["f0_dob_nm"][-1], d, atol=0.01)
    assert errs["mpc+rbf+dob"] < 0.05 * errs["mpc"]
