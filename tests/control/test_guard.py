"""The QP-failure guard: only failures *in a row* stop the run; a good step starts the count
again."""

import numpy as np
import pytest

from ama_pin.control.guard import QpFailureGuard
from ama_pin.core.errors import SafetyStop
from ama_pin.core.protocols import ControlOutput, Measurement


class Scripted:
    """A controller whose QP fails on the steps listed in ``failing``."""

    name = "scripted"

    def __init__(self, failing):
        self.failing = set(failing)

    def reset(self, reference, meas, tau_prev_nm):
        pass

    def step(self, k, meas):
        return ControlOutput(np.zeros(3), qp_failed=k in self.failing)


def _meas(k):
    return Measurement(0.01 * k, np.zeros(3), np.zeros(3))


def _run(guard, n):
    for k in range(n):
        guard.step(k, _meas(k))


def test_failures_separated_by_good_steps_never_stop():
    """Limit 3; fail, fail, ok, repeated over 30 steps (20 failures, never 3 in a row): no stop."""
    _run(QpFailureGuard(Scripted([k for k in range(30) if k % 3 != 2]), 3), 30)


def test_three_in_a_row_stop_at_the_third():
    """Fail at 4, 5, 6 after good steps: SafetyStop at step 6 naming the count, at t = 0.06 s."""
    guard = QpFailureGuard(Scripted([1, 4, 5, 6]), 3)
    with pytest.raises(SafetyStop, match="3 control steps in a row .step 6") as err:
        _run(guard, 10)
    assert err.value.t_s == pytest.approx(0.06)


def test_reset_starts_the_count_again():
    """Two failures, then a new run (reset), then two more: no stop (2 + 2 are not in a row)."""
    guard = QpFailureGuard(Scripted([0, 1]), 3)
    _run(guard, 2)
    guard.reset(None, _meas(0), np.zeros(3))
    _run(guard, 2)


def test_limit_below_one_is_refused():
    with pytest.raises(ValueError, match="max_consecutive"):
        QpFailureGuard(Scripted([]), 0)
