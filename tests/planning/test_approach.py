"""The approach move: bounds held, ends reached, time-optimal per the closed form."""

import numpy as np
import pytest

from ama_pin.planning.approach import plan_approach


def _sampled(move, dt=1e-4):
    t = np.arange(0.0, move.duration_s + dt, dt)
    q, dq, ddq = zip(*(move.at(ti) for ti in t))
    return t, np.array(q), np.array(dq), np.array(ddq)


def test_bounds_held_and_ends_reached():
    """Every joint stays within its speed and acceleration bound; the move starts and ends at
    rest on the given poses; the finite-difference velocity equals the analytic one."""
    q0, q1 = np.array([0.3, -1.2, 0.5]), np.array([0.1, -0.5, 0.45])
    v_max, a_max = np.array([0.5, 0.4, 1.0]), np.array([1.0, 2.0, 3.0])
    move = plan_approach(q0, q1, v_max, a_max)
    t, q, dq, ddq = _sampled(move)
    assert np.all(np.abs(dq) <= v_max + 1e-12) and np.all(np.abs(ddq) <= a_max + 1e-12)
    np.testing.assert_allclose(q[0], q0)
    np.testing.assert_allclose(move.at(move.duration_s)[0], q1, atol=1e-12)
    np.testing.assert_allclose(dq[0], 0.0) and np.testing.assert_allclose(dq[-1], 0.0, atol=1e-12)
    fd = np.gradient(q, t, axis=0)
    np.testing.assert_allclose(fd[1:-1], dq[1:-1], atol=2e-3)


def test_coasting_duration_is_the_closed_form():
    """One joint, d = 1 rad, v = 0.5 rad/s, a = 1 rad/s²: accelerate 0.5 s, coast 1.5 s, brake
    0.5 s (T = d/v + v/a = 2.5 s), and the joint coasts at exactly v."""
    move = plan_approach([0.0], [1.0], 0.5, 1.0)
    assert move.duration_s == pytest.approx(2.5)
    assert move.at(1.25)[1][0] == pytest.approx(0.5)
    assert move.at(1.25)[0][0] == pytest.approx(0.5)   # the midpoint at the middle of the move


def test_triangle_duration_is_the_closed_form():
    """d = 0.1 rad with a = 1 rad/s² never reaches v = 1 rad/s: T = 2√(d/a), peak speed √(d·a)."""
    move = plan_approach([0.0], [0.1], 1.0, 1.0)
    assert move.duration_s == pytest.approx(2.0 * np.sqrt(0.1))
    assert move.at(move.duration_s / 2)[1][0] == pytest.approx(np.sqrt(0.1))


def test_limiting_joint_hits_its_bound():
    """The slowest joint uses its full speed (the move is time-optimal for the tightest one)."""
    move = plan_approach([0.0, 0.0], [2.0, 0.2], [0.5, 0.5], [10.0, 10.0])
    _, _, dq, _ = _sampled(move)
    assert np.max(np.abs(dq[:, 0])) == pytest.approx(0.5, rel=1e-9)


def test_no_move_and_bad_bounds():
    """Equal poses: a zero-length move; a non-positive bound is refused by name."""
    assert plan_approach([0.1, 0.2], [0.1, 0.2], 1.0, 1.0).duration_s == 0.0
    with pytest.raises(ValueError, match="max_velocity_rad_s"):
        plan_approach([0.0], [1.0], 0.0, 1.0)
