"""The drone-base estimator against the true base motion; the base feed-forward against physics."""

import numpy as np
import pinocchio as pin

from ama_pin.control.base_estimator import BaseStateEstimator, BaseTracker
from ama_pin.control.base_feedforward import BaseFeedForward
from ama_pin.core.protocols import BaseEstimate
from ama_pin.model.robot import load_arm
from ama_pin.sim.base_motion import ConstantAccelerationBase, SwayComponent, SwayingBase
from ama_pin.sim.plant import Plant
from ama_pin.sim.pose_sensor import PoseSensorSpec, SimulatedPoseSensor, base_motion_poses


def _sway():
    return SwayingBase((SwayComponent("roll", np.radians(1.5), 0.6, 0.4),
                        SwayComponent("pitch", np.radians(1.0), 0.9, 2.0),
                        SwayComponent("y", 0.01, 0.4, 1.0)))


def _errors(spec, predict=True, seconds=3.0):
    motion = _sway()
    tracker = BaseTracker(SimulatedPoseSensor(base_motion_poses(motion), spec, seed=7))
    tracker.reset()
    out = []
    for t in np.arange(0.0, seconds, 0.01):
        est = tracker.at(t)
        if not predict:   # the filter's own time: the last sample, not the control instant
            est = tracker.estimator.estimate(tracker.estimator.t_s)
        s = motion.at(t)
        r_true = pin.Quaternion(s.q[6], *s.q[3:6]).matrix()
        r_est = pin.Quaternion(est.pose[6], *est.pose[3:6]).matrix()
        out.append(np.concatenate([est.pose[:3] - s.q[:3], pin.log3(r_est @ r_true.T),
                                   est.velocity - s.v]))
    return np.sqrt(np.mean(np.square(out), axis=0))


def test_estimator_follows_the_true_base_motion():
    """Default mocap sensor: pose within its noise, angular rate within 20 % of the sway's."""
    rms = _errors(PoseSensorSpec())
    assert np.all(rms[:3] < 0.5e-3)
    assert np.all(rms[3:6] < np.radians(0.05))
    assert np.all(rms[9:11] < 0.2 * 0.07)      # the sway's roll/pitch rates are ≈ 0.07 rad/s rms
    assert rms[7] < 0.2 * 0.018                # lateral rate, 0.018 m/s rms


def test_prediction_across_the_latency_matters():
    """With 20 ms latency the prediction to the control instant halves the attitude error or
    better, compared with the filter's estimate at its last sample."""
    spec = PoseSensorSpec(latency_s=0.02, position_sigma_m=1e-4, attitude_sigma_rad=1e-4)
    assert np.all(_errors(spec)[3:5] < 0.5 * _errors(spec, predict=False)[3:5])


def test_feedforward_of_a_translating_base_is_a_gravity_change():
    """Base accelerating by a (no rotation): τ_b = G(q; g − a) − G(q; g) on the fixed-base arm."""
    arm = load_arm()
    ff = BaseFeedForward(arm.model)
    a = np.array([0.8, -0.5, 1.2])
    state = ConstantAccelerationBase(tuple(a)).at(0.3)
    q, dq = np.array([0.2, -0.5, 0.7]), np.zeros(3)

    tau = ff.torque(q, dq, BaseEstimate(0.3, state.q, state.v, state.a))
    model = arm.model.copy()
    data = model.createData()
    g0 = pin.computeGeneralizedGravity(model, data, q).copy()
    model.gravity = pin.Motion(np.concatenate([model.gravity.linear - a, np.zeros(3)]))
    np.testing.assert_allclose(tau, pin.computeGeneralizedGravity(model, data, q) - g0, atol=1e-10)


def test_feedforward_is_what_the_plant_feels_from_the_base():
    """On the unloaded plant: M_aa (q̈_still − q̈_moving) = τ_b (the base's torque on the arm)."""
    arm = load_arm()
    motion = _sway()
    moving = Plant(arm, base_motion=motion)
    still = Plant(arm)
    q, dq, tau = np.array([0.1, -0.4, 0.3]), np.array([0.3, -0.2, 0.5]), np.zeros(3)
    t = 0.77
    s = motion.at(t)

    tau_b = BaseFeedForward(arm.model).torque(q, dq, BaseEstimate(t, s.q, s.v, s.a))
    mass = pin.crba(moving.model, moving.data, np.concatenate([s.q, q]))[6:, 6:]
    mass = np.triu(mass) + np.triu(mass, 1).T
    diff = still.acceleration(t, q, dq, tau) - moving.acceleration(t, q, dq, tau)
    np.testing.assert_allclose(mass @ diff, tau_b, atol=1e-9)
