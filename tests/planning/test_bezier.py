"""Bézier curves and the time law against independent evaluations."""

import numpy as np
import pytest

from ama_pin.core.errors import ConfigError
from ama_pin.planning.bezier import BezierCurve, TimeLaw, sample_path


@pytest.mark.parametrize("order", [1, 2, 3, 5, 8])
def test_bernstein_matches_de_casteljau(order, rng):
    """The Bernstein form equals de Casteljau's recursion for any order."""
    curve = BezierCurve(rng.normal(size=(order + 1, 3)))
    s = rng.uniform(0, 1, 20)
    expected = np.array([curve.de_casteljau(si) for si in s])
    np.testing.assert_allclose(curve.position(s), expected, atol=1e-13)


def test_cubic_matches_corrected_eq10(standard_points):
    """The cubic equals the corrected Eq. 10 (third term 3 s² (1 − s) P2)."""
    P = standard_points
    curve = BezierCurve(P)
    assert curve.order == 3
    for s in (0.0, 0.2, 0.7, 1.0):
        eq10 = (1 - s) ** 3 * P[0] + 3 * s * (1 - s) ** 2 * P[1] + 3 * s**2 * (1 - s) * P[2] + s**3 * P[3]
        np.testing.assert_allclose(curve.position(s), eq10, atol=1e-15)
    np.testing.assert_allclose(curve.position(0.0), P[0])
    np.testing.assert_allclose(curve.position(1.0), P[3])


@pytest.mark.parametrize("order", [2, 3, 6])
def test_derivatives_match_finite_differences(order, rng):
    """First and second derivatives equal central finite differences of the position."""
    curve = BezierCurve(rng.normal(size=(order + 1, 3)))
    s, h = rng.uniform(0.05, 0.95, 10), 1e-5
    d1 = (curve.position(s + h) - curve.position(s - h)) / (2 * h)
    d2 = (curve.position(s + h) - 2 * curve.position(s) + curve.position(s - h)) / h**2
    np.testing.assert_allclose(curve.derivative(s, 1), d1, atol=1e-8)
    np.testing.assert_allclose(curve.derivative(s, 2), d2, atol=2e-4)
    assert np.all(curve.derivative(s, order + 1) == 0.0)


@pytest.mark.parametrize("kind", ["quintic", "septic"])
def test_time_law_boundary_conditions(kind):
    """s(0) = 0, s(T) = 1 and ṡ = s̈ = 0 at both ends; s monotone in between."""
    law = TimeLaw(2.5, kind)
    s, ds, dds = law.evaluate(np.array([0.0, 2.5]))
    np.testing.assert_allclose(s, [0.0, 1.0], atol=1e-15)
    np.testing.assert_allclose(ds, 0.0, atol=1e-15)
    np.testing.assert_allclose(dds, 0.0, atol=1e-12)
    t = np.linspace(0, 2.5, 1001)
    s, ds, _ = law.evaluate(t)
    assert np.all(np.diff(s) > 0) and np.all(ds >= 0)
    h = 1e-6
    fd = (law.evaluate(t[1:-1] + h)[0] - law.evaluate(t[1:-1] - h)[0]) / (2 * h)
    np.testing.assert_allclose(ds[1:-1], fd, atol=1e-7)


def test_sampled_path_velocity_and_acceleration_by_chain_rule(standard_points):
    """The timed path's velocity/acceleration equal finite differences of its samples."""
    smp = sample_path(BezierCurve(standard_points), TimeLaw(5.0), 0.001)
    v_fd = np.gradient(smp.p_m, 0.001, axis=0)
    a_fd = np.gradient(smp.v_m_s, 0.001, axis=0)
    np.testing.assert_allclose(smp.v_m_s[1:-1], v_fd[1:-1], atol=1e-6)
    np.testing.assert_allclose(smp.a_m_s2[1:-1], a_fd[1:-1], atol=1e-5)
    np.testing.assert_allclose(smp.v_m_s[[0, -1]], 0.0, atol=1e-15)
    np.testing.assert_allclose(smp.a_m_s2[[0, -1]], 0.0, atol=1e-12)


@pytest.mark.parametrize("points", [[[0, 0, 0]], [[0, 0], [1, 1]], [[0, 0, 0], [np.nan, 0, 0]], "abc"])
def test_bad_control_points_rejected(points):
    """Fewer than two points, non-3-D or non-finite points raise ConfigError."""
    with pytest.raises(ConfigError):
        BezierCurve(points)


def test_bad_time_law_rejected():
    """A non-positive duration or a step that does not divide it raises ConfigError."""
    with pytest.raises(ConfigError):
        TimeLaw(0.0)
    with pytest.raises(ConfigError):
        sample_path(BezierCurve([[0, 0, 0], [1, 0, 0]]), TimeLaw(1.0), 0.3)
