"""The simulated motors' input delay and torque gain, checked against the plant stepped by hand."""

import math

import numpy as np
import pytest

from ama_pin.model.robot import load_arm
from ama_pin.sim.actuator import Actuator
from ama_pin.sim.backend import SimBackend
from ama_pin.sim.plant import Plant

Q0 = np.array([0.3, -0.5, 0.8])
T = 0.01


@pytest.fixture(scope="module")
def arm():
    return load_arm()


def commands(plant, n=6):
    """Torques that move the arm: the holding torque plus a different offset every step."""
    hold = plant.holding_torque(Q0)
    return hold, [hold + 0.3 * np.sin(np.arange(3) + k) for k in range(n)]


def trajectory(backend, hold, cmds):
    backend.start(Q0, hold)
    return np.array([backend.step(u).truth["q_rad"] for u in cmds])


def test_one_period_of_delay_shifts_the_applied_torque_by_one_step(arm):
    """Delay T with commands u0, u1, … equals no delay with commands u(−1), u0, u1, …"""
    plant = Plant(arm, 0.3, 1.15)
    hold, cmds = commands(plant)
    delayed = trajectory(SimBackend(plant, T, actuator=Actuator(T, T)), hold, cmds)
    shifted = trajectory(SimBackend(plant, T), hold, [hold] + cmds[:-1])
    np.testing.assert_allclose(delayed, shifted, atol=1e-14)
    undelayed = trajectory(SimBackend(plant, T), hold, cmds)
    assert np.max(np.abs(undelayed - delayed)) > 1e-6


def test_half_a_period_of_delay_splits_each_period(arm):
    """Delay T/2: each period integrates the previous command for 5 ms, then the new one."""
    plant = Plant(arm, 0.3, 1.15)
    hold, cmds = commands(plant)
    delayed = trajectory(SimBackend(plant, T, actuator=Actuator(T, 0.005)), hold, cmds)
    ref_plant = Plant(arm, 0.3, 1.15)
    ref_plant.reset(Q0)
    expected, prev = [], hold
    for u in cmds:
        ref_plant.advance(prev, 0.005)
        ref_plant.advance(u, 0.005)
        expected.append(ref_plant.state()[0])
        prev = u
    np.testing.assert_allclose(delayed, np.array(expected), atol=1e-14)


def test_torque_gain_scales_the_applied_torque(arm):
    """Gain 0.7: the same motion as commanding 0.7 × the torque with an exact motor."""
    plant = Plant(arm, 0.3, 1.15)
    hold, cmds = commands(plant)
    weak = trajectory(SimBackend(plant, T, actuator=Actuator(T, 0.0, 0.7)), hold, cmds)
    exact = trajectory(SimBackend(plant, T), hold, [0.7 * u for u in cmds])
    np.testing.assert_allclose(weak, exact, atol=1e-14)


def test_bad_actuator_values_are_refused():
    """Negative delay or a gain ≤ 0 is a ValueError."""
    with pytest.raises(ValueError):
        Actuator(T, -0.001)
    with pytest.raises(ValueError):
        Actuator(T, 0.0, 0.0)


@pytest.mark.parametrize("delay_s", [0.0, 0.004])
def test_the_current_loop_delivers_the_first_order_impulse(delay_s):
    """λ τ̇ = g u − τ from τ(0) = g·u(−1): the pieces' impulse over each period is the closed
    form ∫ τ dt = g u t + (τ₀ − g u) λ (1 − e^(−t/λ)) of a step (1e-12), and τ ends near g u."""
    lag, gain, u, hold = 0.002, 0.9, np.array([1.0, -2.0, 0.5]), np.array([0.2, 0.0, -0.4])
    act = Actuator(T, delay_s, gain, lag_s=lag, substep_s=0.001)
    act.reset(hold)
    impulse = np.zeros(3)
    for _ in range(3):
        pieces = act.segments(u)
        assert all(d <= 0.001 + 1e-15 for _, d in pieces)
        assert sum(d for _, d in pieces) == pytest.approx(T)
        impulse += sum(tau * d for tau, d in pieces)
    t = 3 * T - delay_s  # the step reaches the joints at delay_s
    tau0 = gain * hold
    expected = (tau0 * delay_s + gain * u * t + (tau0 - gain * u) * lag * (1 - np.exp(-t / lag)))
    np.testing.assert_allclose(impulse, expected, atol=1e-12)


def test_a_lagged_actuator_moves_both_engines_alike(arm):
    """The lag lives in the actuator: the Pinocchio and the MuJoCo plant fed its pieces agree
    (1e-8 rad), and the lag changes the trajectory (by more than 1e-4 rad)."""
    mujoco_plant = pytest.importorskip("ama_pin.sim.mujoco_plant")
    runs = []
    for plant, lag in ((Plant(arm), 0.002), (mujoco_plant.MujocoPlant(arm), 0.002),
                       (Plant(arm), 0.0)):
        hold, cmds = commands(plant)
        runs.append(trajectory(SimBackend(plant, T, actuator=Actuator(T, lag_s=lag)), hold, cmds))
    assert np.max(np.abs(runs[0] - runs[1])) < 1e-8
    assert np.max(np.abs(runs[0] - runs[2])) > 1e-4


def test_ripple_scales_a_constant_command_by_the_stated_closed_form():
    """a = 0.2, n = 4: at q = (π/8, −π/8, 0) the factors are sin(±π/2) → 1.2, 0.8 and 1 exactly;
    with a delay of half a period and gain 0.9 both pieces carry the same factors."""
    act = Actuator(T, 0.005, 0.9, ripple_fraction=0.2, ripple_periods_per_rev=4)
    u = np.array([1.0, 2.0, -3.0])
    act.reset(u)
    q = np.array([np.pi / 8, -np.pi / 8, 0.0])
    pieces = act.segments(u, q)
    assert [d for _, d in pieces] == pytest.approx([0.005, 0.005])
    for tau, _ in pieces:
        np.testing.assert_allclose(tau, 0.9 * u * np.array([1.2, 0.8, 1.0]), rtol=1e-15,
                                   atol=1e-15)
    q2 = np.array([0.1, 1.0, -2.0])
    for tau, _ in act.segments(u, q2):
        np.testing.assert_allclose(tau, [0.9 * u[j] * (1 + 0.2 * math.sin(4 * q2[j]))
                                         for j in range(3)], rtol=1e-14)
    with pytest.raises(ValueError, match="q_rad"):
        act.segments(u)


def test_ripple_reaches_the_joints_at_the_angle_of_the_period_start(arm):
    """One backend step with a ripple equals the plant advanced by hand with τ·(1 + a sin(n q₀));
    a zero amplitude changes the trajectory not at all, bit for bit."""
    plant = Plant(arm, 0.3, 1.15)
    hold, cmds = commands(plant, 3)
    a, n = 0.1, 36.0
    rippled = trajectory(SimBackend(plant, T, actuator=Actuator(
        T, ripple_fraction=a, ripple_periods_per_rev=n)), hold, cmds)
    plant.reset(Q0)
    by_hand = []
    for u in cmds:
        q = plant.state()[0]
        plant.advance(u * (1.0 + a * np.sin(n * q)), T)
        by_hand.append(plant.state()[0])
    np.testing.assert_allclose(rippled, by_hand, atol=1e-14)
    plain = trajectory(SimBackend(plant, T, actuator=Actuator(T, 0.003, 0.9, 0.002)), hold, cmds)
    zero = trajectory(SimBackend(plant, T, actuator=Actuator(
        T, 0.003, 0.9, 0.002, ripple_fraction=0.0, ripple_periods_per_rev=n)), hold, cmds)
    assert np.array_equal(plain, zero)
    assert np.max(np.abs(rippled - trajectory(SimBackend(plant, T), hold, cmds))) > 1e-7
