"""Shared fixtures of the upper-layer tests."""

import numpy as np
import pytest

from ama_pin.model.robot import load_arm

STANDARD_POINTS_M = [(0.45, 0.20, -0.30), (0.60, 0.45, -0.10), (0.30, 0.55, -0.05), (0.20, 0.40, -0.40)]


@pytest.fixture(scope="session")
def arm():
    return load_arm()


@pytest.fixture(scope="session")
def geom(arm):
    return arm.geometry


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.fixture
def standard_points():
    return np.array(STANDARD_POINTS_M)
