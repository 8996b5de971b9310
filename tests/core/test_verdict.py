"""The run verdict: lost above 50 mm over the last second (or NaN), NaN rows per channel."""

import math

import numpy as np

from ama_pin.core.verdict import nan_rows, tracking_lost, tracking_status


def test_lost_is_strictly_above_50_mm_or_not_finite():
    """0.05 m is still tracked; the next float above it, NaN and inf are lost."""
    assert not tracking_lost(0.05) and not tracking_lost(0.0)
    assert tracking_lost(math.nextafter(0.05, 1.0))
    assert tracking_lost(float("nan")) and tracking_lost(float("inf"))


def test_only_a_completed_run_becomes_lost():
    """A stopped run keeps its status whatever its error; a completed one is lost above 50 mm."""
    assert tracking_status("completed", 0.3) == "lost"
    assert tracking_status("completed", 0.001) == "completed"
    assert tracking_status("stopped", 0.3) == "stopped"


def test_nan_rows_count_rows_not_elements():
    """A (4, 3) channel with NaN in two elements of row 1 and one of row 3 → 2 rows; a (4,)
    channel with one NaN → 1; finite, integer, bool and empty channels are left out."""
    a = np.zeros((4, 3))
    a[1, :2] = np.nan
    a[3, 2] = np.nan
    b = np.array([0.0, np.nan, 1.0, 2.0])
    out = nan_rows({"a": a, "b": b, "finite": np.ones((4, 3)), "ints": np.arange(4),
                    "flags": np.zeros(4, bool), "empty": np.zeros((0, 7))})
    assert out == {"a": 2, "b": 1}
