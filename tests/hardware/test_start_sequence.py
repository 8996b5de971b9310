"""The hold start's sequence without a bus: a quasi-static arm that settles where the firmware's
MIT law balances its true gravity, so the stiffness's share is known in closed form."""

from __future__ import annotations

import numpy as np
import pytest

from ama_pin.core.resources import DEFAULT_MOTORS
from ama_pin.hardware import mit_codec as mc
from ama_pin.hardware.motors import load_motors
from ama_pin.hardware.safety import SafetyFault
from ama_pin.hardware.start import run_start

PERIOD_S = 0.01


class StaticArm:
    """Each cycle the joints settle where kp·(p − q) + τ_ff = g_true (gear 1, q̇ = 0): the sag
    is (g_true − τ_ff)/kp — the excess the start must measure is g_true − g_model exactly."""

    def __init__(self, config, q0, g_true):
        self.config, self.q, self.g_true = config, np.array(q0, float), np.asarray(g_true, float)
        self.frames, self.enabled = [], False

    def cycle(self, frames):
        cmds = [mc.decode_command(f, m.ranges) for f, m in zip(frames, self.config.motors)]
        self.frames.append(cmds)
        if not self.enabled:
            return
        for i, c in enumerate(cmds):
            if c.kp > 1e-6:
                self.q[i] = c.position_rad + (c.torque_nm - self.g_true[i]) / c.kp

    def enable(self, frames):
        self.cycle(frames)
        self.enabled = True

    def reading(self):
        return self.q.copy(), np.zeros_like(self.q)


def _start(model_error_nm, q_meas, q_first):
    config = load_motors(DEFAULT_MOTORS)
    g_model = np.array([0.0, -3.0, -0.2])
    arm = StaticArm(config, q_meas, g_model + model_error_nm)
    report = run_start(config.motors, config.start, q_first, g_model, lambda q: g_model,
                       arm.cycle, arm.reading, PERIOD_S, arm.enable, "test model",
                       config.torque_limit_nm)
    return config, arm, report, g_model


def test_excess_is_measured_and_handed_over():
    """A 0.3 N·m model error on joint 2 (below the 0.5 N·m margin): each hold measures it
    (kp·sag = 0.3 N·m, to kp × the 16-bit position step + the 12-bit torque step), the ramp keeps the arm within the sag 0.3/40 rad
    of its setpoint, kp ends at 0 and the hand-over torque is the true gravity."""
    err = np.array([0.0, 0.3, 0.0])
    q0 = np.array([0.1, -0.4, 0.3])
    config, arm, report, g_model = _start(err, q0 + 0.1, q0)
    for excess in report.excess_nm:
        np.testing.assert_allclose(excess, err, atol=0.021)
    # the sag is 0.3/40 = 7.5 mrad while kp is full; without moving the excess into τ_ff it
    # would grow as kp falls (0.3/(0.1·40) = 75 mrad at 90 % of the ramp); the codec's torque
    # step over the last, small kp adds a few mrad
    assert 0.3 / config.start.hold_kp - 2e-3 <= report.max_error_rad < 0.03
    np.testing.assert_allclose(report.tau_handover_nm, g_model + err, atol=0.021)
    last = arm.frames[-1]
    assert all(c.kp == 0.0 and c.kd == 0.0 for c in last)
    assert report.approach_s > 0


def test_model_error_beyond_the_margin_is_refused_at_the_first_hold():
    """0.8 N·m on joint 2 (> 0.5): refused at the hold at the measured pose, before any
    approach frame, naming the joint, both torques and the margin."""
    with pytest.raises(SafetyFault, match=r"joint 2 .*needs -2\.[12]\d N·m .*predicts -3\.00 N·m: "
                                          r"0\.8\d N·m more than predicted, above "
                                          r"start\.hold_margin_nm = 0\.5"):
        _start(np.array([0.0, 0.8, 0.0]), np.array([0.1, -0.4, 0.3]),
               np.array([0.2, -0.3, 0.4]))
