"""A run's verdict: whether it lost the path, and which logged channels hold NaN.

- **Lost**: a run whose Cartesian RMS over its last second (``rms_cartesian_last_1s_m``) is above
  :data:`LOST_LAST_1S_RMS_M` (50 mm), or not a finite number, has lost the path: it did not
  recover by the end. The results tables count "lost" runs with the same threshold, and
  ``ama run`` exits 1 on such a run (``"status": "lost"`` in ``metrics.json``).
- **NaN channels**: :func:`nan_rows` counts, per logged channel, the rows (control steps) that
  hold a NaN — a backend without ground truth (CAN motors) logs NaN for the true wrist and the
  drone pose; a diverged simulation may log NaN anywhere. Every such channel is named in the
  run's metrics (``nan_rows``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

__all__ = ["LOST_LAST_1S_RMS_M", "STATUS_LOST", "tracking_lost", "tracking_status", "nan_rows"]

LOST_LAST_1S_RMS_M = 0.05
"""A run whose last-second Cartesian RMS exceeds this has lost the path [m]."""

STATUS_LOST = "lost"
"""The status of a run that ran every step but lost the path."""


def tracking_lost(rms_last_1s_m: float) -> bool:
    """Whether a run with last-second Cartesian RMS ``rms_last_1s_m`` [m] lost the path (above
    :data:`LOST_LAST_1S_RMS_M`, or NaN / infinite)."""
    value = float(rms_last_1s_m)
    return not math.isfinite(value) or value > LOST_LAST_1S_RMS_M


def tracking_status(loop_status: str, rms_last_1s_m: float) -> str:
    """The run's status: the loop's (``"completed"`` / ``"stopped"``), except that a completed
    run that lost the path is :data:`STATUS_LOST`."""
    if loop_status == "completed" and tracking_lost(rms_last_1s_m):
        return STATUS_LOST
    return loop_status


def nan_rows(channels: Mapping[str, object]) -> dict[str, int]:
    """Per channel with a NaN, how many rows (first axis) hold one; channels without NaN, empty
    ones and non-float ones are left out. Values: arrays of shape (N,) or (N, …)."""
    out = {}
    for name, value in channels.items():
        array = np.asarray(value)
        if array.dtype.kind not in "fc" or array.size == 0 or array.ndim == 0:
            continue
        rows = np.isnan(array.reshape(len(array), -1)).any(axis=1)
        if rows.any():
            out[name] = int(rows.sum())
    return out
