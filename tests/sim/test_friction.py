"""Stribeck friction: its closed form, its reduction to the tanh law, stiction on MuJoCo."""

import math

import numpy as np
import pytest

from ama_pin.model.robot import load_arm
from ama_pin.sim.disturbance import JointFriction
from ama_pin.sim.friction import StribeckFriction
from ama_pin.sim.plant import Plant

Q = np.array([0.3, -0.5, 0.8])


@pytest.fixture(scope="module")
def arm():
    return load_arm()


def test_the_law_at_rest_at_the_stribeck_velocity_and_at_speed():
    """τ_f(0) = 0; at q̇ = v_s ≫ ε the level is c + (s − c)/e; far beyond, c + b q̇."""
    f = StribeckFriction(viscous_nm_s_rad=0.05, coulomb_nm=0.1, static_nm=0.3,
                         stribeck_velocity_rad_s=0.2, smoothing_rad_s=0.001)
    assert f(np.zeros(1))[0] == 0.0
    assert f(np.array([0.2]))[0] == pytest.approx(0.1 + 0.2 / math.e + 0.05 * 0.2, rel=1e-9)
    assert f(np.array([-5.0]))[0] == pytest.approx(-(0.1 + 0.05 * 5.0), rel=1e-12)
    np.testing.assert_allclose(f.relief(np.array([0.2, -5.0, 0.0])),
                               [0.2 * (1 - 1 / math.e), -0.2, 0.0], rtol=1e-12)
    with pytest.raises(ValueError):
        StribeckFriction(coulomb_nm=0.3, static_nm=0.1)


def test_with_no_breakaway_excess_it_is_the_tanh_law_on_the_plant(arm):
    """s = c: the Stribeck plant (the general RK4 path) equals the tanh plant (the lean path)."""
    a = Plant(arm, 0.3, 1.15, StribeckFriction(0.05, 0.1, 0.1, 0.2, 0.01))
    b = Plant(arm, 0.3, 1.15, JointFriction(0.05, 0.1, 0.01))
    for p in (a, b):
        p.reset(Q, [0.5, -0.3, 0.2])
    for k in range(30):
        tau = b.holding_torque(Q) + 0.2 * np.sin(np.arange(3) + k)
        a.advance(tau, 0.01)
        b.advance(tau, 0.01)
    np.testing.assert_allclose(np.concatenate(a.state()), np.concatenate(b.state()), atol=1e-11)


def test_mujoco_sticks_below_the_breakaway_level_and_slides_at_the_coulomb_level(arm):
    """On MuJoCo, joint 1 (vertical, no gravity load) at rest: a push between c and s sticks,
    one above s breaks away; sliding fast, MuJoCo's frictionloss s plus the relief is the sliding
    level c of the smooth law on the Pinocchio plant (1e-6 rad/s), not s."""
    mp = pytest.importorskip("ama_pin.sim.mujoco_plant")
    stribeck = StribeckFriction(0.0, 0.1, 0.3, 0.05, 0.01)
    plant = mp.MujocoPlant(arm, 0.3, 1.15, stribeck)
    hold = plant.holding_torque(Q)

    def run(p, push, dq0=None, periods=50):
        p.reset(Q, dq0)
        for _ in range(periods):
            p.advance(hold + np.array([push, 0.0, 0.0]), 0.01)
        return p.state()

    assert abs(run(plant, 0.2)[0][0] - Q[0]) < 1e-3          # c < 0.2 < s: stuck
    assert run(plant, 0.4)[0][0] - Q[0] > 0.01                # above s: it moves
    spin = np.array([3.0, -3.0, 3.0])  # every joint sliding fast: the level is c on both engines
    pin_plant = Plant(arm, 0.3, 1.15, stribeck)
    mj_state, pin_state = run(plant, 0.0, spin, 10), run(pin_plant, 0.0, spin, 10)
    assert np.all(np.abs(mj_state[1]) > 1.0)  # still sliding
    np.testing.assert_allclose(mj_state[1], pin_state[1], atol=1e-6)
    static = mp.MujocoPlant(arm, 0.3, 1.15, JointFriction(0.0, 0.3))
    assert np.max(np.abs(run(static, 0.0, spin, 10)[1] - mj_state[1])) > 0.01
