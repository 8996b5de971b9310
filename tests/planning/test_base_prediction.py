"""The base over the horizon: the online-fitted oscillator against the true sway."""

import numpy as np
import pytest

from ama_pin.core.protocols import BaseEstimate
from ama_pin.model.aerial import DEFAULT_BASE_POSE
from ama_pin.planning.base_prediction import (FittedOscillatorPrediction, HoverLoopPrediction,
                                              base_deviation, make_base_prediction)
from ama_pin.sim.base_motion import SwayComponent, SwayingBase

DT_S = 0.01
HORIZON_S = np.arange(0.0, 0.61, 0.01)


def _sway():
    """The world scenario's sway (roll 1.5° at 0.6 Hz, pitch 1° at 0.9 Hz, y 1 cm at 0.4 Hz)."""
    return SwayingBase((SwayComponent("roll", np.radians(1.5), 0.6, 0.4),
                        SwayComponent("pitch", np.radians(1.0), 0.9, 2.1),
                        SwayComponent("y", 0.01, 0.4, 5.0)))


def _estimates(motion, t_s):
    s = motion.at_many(np.asarray(t_s, float))
    return [BaseEstimate(float(t), s.q[i], s.v[i], s.a[i]) for i, t in enumerate(t_s)]


def _observed(prediction, motion, until_s):
    states = _estimates(motion, np.arange(0.0, until_s + 1e-9, DT_S))
    for base in states:
        prediction.observe(base)
    return states[-1]


def test_fit_recovers_the_frequency_of_a_sway():
    """A one-frequency sway is an undamped oscillator of that frequency: the fit finds it."""
    pred = FittedOscillatorPrediction()
    _observed(pred, SwayingBase((SwayComponent("roll", np.radians(1.5), 0.6, 0.3),)), 3.0)
    omega_n, zeta, _ = pred.parameters()
    roll = 3   # δθ_x (the hover attitude is level)
    assert omega_n[roll] == pytest.approx(2 * np.pi * 0.6, rel=0.02)
    assert zeta[roll] < 0.03


def test_fitted_prediction_follows_the_true_sway_over_the_horizon():
    """Predicted 0.6 s ahead, the fitted model stays within a tenth of the hover-loop model's
    error against the true base motion on the swaying axes (y, roll, pitch; within 0.1 mm /
    0.1 mrad; yaw moves only to second order, at the sum frequencies)."""
    motion = _sway()
    fitted, hover = FittedOscillatorPrediction(), HoverLoopPrediction()
    for t_now in (3.0, 4.1, 5.3):
        fitted.reset()
        now = _observed(fitted, motion, t_now)
        truth = np.array([base_deviation(b)[0] for b in _estimates(motion, t_now + HORIZON_S)])
        swaying = [1, 3, 4]
        err_fit = np.abs(fitted.deviation(now, HORIZON_S)[0] - truth).max(axis=0)[swaying]
        err_hover = np.abs(hover.deviation(now, HORIZON_S)[0] - truth).max(axis=0)[swaying]
        assert np.all(err_fit < 1e-4)
        assert err_fit.max() < 0.1 * err_hover.max()


def test_without_data_the_fit_is_the_hover_loop():
    """Before any sample the prior (the hover loop) predicts."""
    now = _estimates(_sway(), [1.0])[0]
    np.testing.assert_allclose(FittedOscillatorPrediction().deviation(now, HORIZON_S)[0],
                               HoverLoopPrediction().deviation(now, HORIZON_S)[0])


def test_rate_filter_is_a_first_order_lag():
    """A 2.7 Hz rate through the 1 Hz filter keeps 1/√(1 + (f/f_c)²) of its amplitude."""
    pred = FittedOscillatorPrediction(rate_filter_hz=1.0)
    f_hz, amp = 2.7, 0.1
    peak = 0.0
    for t in np.arange(0.0, 6.0, DT_S):
        base = BaseEstimate(float(t), DEFAULT_BASE_POSE.copy(),
                            np.array([0, 0, 0, amp * np.sin(2 * np.pi * f_hz * t), 0, 0]),
                            np.zeros(6))
        pred.observe(base)
        if t > 3.0:
            peak = max(peak, abs(pred.deviation(base, np.zeros(1))[1][0, 3]))
    assert peak == pytest.approx(amp / np.hypot(1.0, f_hz / 1.0), rel=0.05)


def test_unknown_prediction_is_refused():
    """Only the named predictions exist."""
    assert make_base_prediction("hover-loop").name == "hover-loop"
    with pytest.raises(ValueError, match="fitted"):
        make_base_prediction("oracle")
