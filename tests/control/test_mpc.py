"""Closed-loop behaviour of the MPC on the quick RK4 plant."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ama_pin.control.factory import make_controller
from ama_pin.control.mpc import MPCController
from ama_pin.control.settings import ControllerSettings, MPCSettings


def test_exact_model_tracks_to_1e4_rad(kit, full_dyn, arm):
    """With the plant's own model, no disturbance and no noise, |q − q_ref| ≤ 1e-4 rad at every step."""
    ref = kit.quintic_reference(kit.Q0, kit.Q0 + np.array([0.5, 0.4, -0.5]), 2.0)
    ctl = make_controller("mpc", full_dyn, arm)
    log = kit.run(ctl, kit.QuickBackend(full_dyn), ref, full_dyn.gravity(kit.Q0))
    assert np.abs(log.q_true_rad - ref.q_rad).max() <= 1e-4
    assert not log.violation.any() and not log.qp_failed.any()


def test_infeasible_reference_keeps_limits_and_says_so(kit, full_dyn):
    """A far too fast reference: every torque obeys both limits, and the controller flags saturation."""
    ref = kit.quintic_reference(kit.Q0, kit.Q0 + np.array([1.5, -1.2, 1.0]), 0.4, hold_s=0.6)
    ctl = MPCController(full_dyn)
    log = kit.run(ctl, kit.QuickBackend(full_dyn), ref, full_dyn.gravity(kit.Q0))
    tau = np.vstack([full_dyn.gravity(kit.Q0), log.tau_cmd_nm])
    assert np.all(np.abs(tau) <= 10.0 + 1e-9)
    assert np.all(np.abs(np.diff(tau, axis=0)) <= 0.05 + 1e-9)
    assert not log.violation.any() and not log.qp_failed.any()
    assert log.info["du_at_limit"].mean() > 0.3            # it says the slew limit binds
    assert ctl.stats.limited_steps > 0.3 * len(ref)


def test_qp_failure_holds_previous_torque_and_counts(kit, full_dyn):
    """With max_iter = 1 the QP cannot converge: the torque is held (inside the limits) and counted."""
    settings = ControllerSettings(mpc=replace(MPCSettings(), max_iter=1))
    ctl = MPCController(full_dyn, settings)
    ref = kit.quintic_reference(kit.Q0, kit.Q0 + 0.3, 0.5, hold_s=0.0)
    tau0 = full_dyn.gravity(kit.Q0) + 0.2
    log = kit.run(ctl, kit.QuickBackend(full_dyn), ref, tau0)
    failed = log.qp_failed
    assert failed.sum() >= 1 and ctl.stats.qp_failures == failed.sum()
    prev = np.vstack([tau0, log.tau_cmd_nm[:-1]])
    np.testing.assert_allclose(log.tau_cmd_nm[failed], prev[failed], atol=0)
    assert not log.violation.any()
