"""The root mean square, the one way every error of the library is summarised."""

from __future__ import annotations

import numpy as np

__all__ = ["rms"]


def rms(x, axis=None):
    """√(mean(x²)) over ``axis`` (None: every entry, a float; else an array), in the units of
    ``x``."""
    value = np.sqrt(np.mean(np.square(np.asarray(x, float)), axis=axis))
    return float(value) if axis is None else value
