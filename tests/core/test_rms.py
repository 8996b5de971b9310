"""The one RMS of the library."""

import pytest

from ama_pin.core.rms import rms


def test_rms_is_the_root_of_the_mean_square():
    """rms of (3, 4) is √12.5; over axis 0 of a (2, 2) array it is per column."""
    assert rms([3.0, 4.0]) == pytest.approx(12.5 ** 0.5)
    assert isinstance(rms([3.0, 4.0]), float)
    assert rms([[3.0, 0.0], [4.0, 2.0]], axis=0) == pytest.approx([12.5 ** 0.5, 2 ** 0.5])
