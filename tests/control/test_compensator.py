"""The RBF compensator: fit on a known synthetic f0, online law, bounds, save/load."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ama_pin.control.compensator import (Compensator, fit_compensator, project_mass_offset,
                                         quadratic_fit_kernels)
from ama_pin.control.estimation import measured_residual
from ama_pin.control.settings import CompensatorSettings
from ama_pin.core.errors import WeightsMismatch
from ama_pin.records.run_log import RunLog
from ama_pin.core.rbf import RBFNetwork

THETA_TRUE = np.array([[-0.08, 0.01, 0.0], [0.01, -0.05, -0.02], [0.0, -0.02, -0.03]])


def f0_state(x):
    """A smooth state-dependent part of a synthetic f0 [N·m]."""
    q, dq = x[..., :3], x[..., 3:]
    return np.stack([0.3 * np.sin(q[..., 0]) + 0.1 * dq[..., 0],
                     1.5 * np.cos(q[..., 1] + q[..., 2]) - 0.05 * dq[..., 1],
                     0.8 * np.sin(q[..., 2]) + 0.2 * np.tanh(dq[..., 2] / 0.5)], axis=-1)


def synthetic_log(nominal, seed, n=400, dt=0.01, base_inertia=None, freq_scale=1.0,
                  dq_noise=0.0):
    """A log along a smooth path whose torque satisfies M0 q̈ + n0 − τ = Θ q̈ + f0_state(x).

    The torque logged at step k is the one required at the middle of period k (it is held over
    the period), the states are those at the sampling instants. With ``base_inertia`` (3, 3) the
    run had a moving base whose torque τ_b = base_inertia q̈ + τ_c (τ_c a constant tilt) the
    controller fed forward: the motors supplied τ + τ_b, and τ_b at the sampling instants is in
    ``info["tau_base_ff_nm"]`` — the torque of a base whose acceleration the arm answers, as an
    arm holding a world-fixed point under a swaying drone does, so τ_b is correlated with q̈.
    """
    rng = np.random.default_rng(seed)
    amp, freq, ph = rng.uniform(0.2, 0.5, 3), rng.uniform(0.3, 1.2, 3), rng.uniform(0, 6, 3)
    freq = freq * freq_scale

    def path(t):
        w = 2 * np.pi * freq
        s, c = np.sin(w * t[:, None] + ph), np.cos(w * t[:, None] + ph)
        return 0.3 + amp * s, amp * w * c, -amp * w**2 * s

    t = np.arange(n) * dt
    q, dq, _ = path(t)
    qm, dqm, ddqm = path(t + dt / 2)
    xm = np.hstack([qm, dqm])
    tau = np.array([nominal.inverse_dynamics(qm[k], dqm[k], ddqm[k]) for k in range(n)]) \
        - ddqm @ THETA_TRUE.T - f0_state(xm)
    z = np.zeros((n, 3))
    info = {}
    if base_inertia is not None:
        tilt = np.array([0.05, -0.08, 0.02])
        tau = tau + ddqm @ base_inertia.T + tilt
        info["tau_base_ff_nm"] = path(t)[2] @ base_inertia.T + tilt
    dq_meas = dq + dq_noise * rng.standard_normal(dq.shape)
    return RunLog(t, q, dq_meas, q, dq, z, tau, tau, np.zeros(n, bool), np.zeros(n, bool),
                  np.zeros(n), info=info)


def test_fit_recovers_a_known_f0_and_inertia_error(nominal_dyn):
    """Fitted on noise-free synthetic runs, the compensator predicts f0 at unseen states and finds Θ."""
    logs = [synthetic_log(nominal_dyn, s) for s in range(6)]
    comp = fit_compensator(logs, [], nominal_dyn, n_centres=120, ridge=1e-6, window=1)
    np.testing.assert_allclose(comp.mass_offset, THETA_TRUE, atol=0.01)
    def rel_err(x):
        err = np.array([comp.predict(xi) for xi in x]) - f0_state(x)
        return np.sqrt(np.mean(err**2)) / np.sqrt(np.mean(f0_state(x) ** 2))

    seen = np.hstack([logs[0].q_meas_rad, logs[0].dq_meas_rad_s])
    between = 0.5 * (seen[20:380:5] + seen[21:381:5])      # states between the samples
    assert rel_err(between) < 0.05
    other = synthetic_log(nominal_dyn, 99)                    # a path never seen
    assert rel_err(np.hstack([other.q_meas_rad, other.dq_meas_rad_s])[20:380:5]) < 0.2


def test_fit_leaves_out_the_base_torque_that_was_fed_forward(nominal_dyn):
    """The residual of a run with the base's torque fed forward is taken without it, as the
    controller learns online (u − τ_b): Θ and f0 come out as without a moving base. Taken with
    τ_b in it, the base's q̈-correlated torque would be read as an inertia error (Θ off by the
    base's 0.15 kg·m² on the diagonal)."""
    base_inertia = np.diag([0.15, 0.15, 0.15])
    logs = [synthetic_log(nominal_dyn, s, base_inertia=base_inertia) for s in range(6)]
    assert np.ptp(logs[0].info["tau_base_ff_nm"]) > 0.05     # the base torque is there
    comp = fit_compensator(logs, [], nominal_dyn, n_centres=120, ridge=1e-6, window=1)
    np.testing.assert_allclose(comp.mass_offset, THETA_TRUE, atol=0.01)
    seen = np.hstack([logs[0].q_meas_rad, logs[0].dq_meas_rad_s])[20:380:5]
    err = np.array([comp.predict(x) for x in seen]) - f0_state(seen)
    assert np.sqrt(np.mean(err**2)) < 0.05 * np.sqrt(np.mean(f0_state(seen) ** 2))


def test_the_fit_differentiates_over_a_span_in_time_not_in_steps(nominal_dyn):
    """At 500 Hz with velocity noise (5 mrad/s) the fit's q̈ comes from a central difference
    over ±30 ms (15 steps), as at 100 Hz (3 steps): Θ within 0.01 of the truth. Over ±3 steps
    the noise on q̈ is 5× larger and the errors-in-variables bias takes Θ₂₂ from −0.05 to ≈ 0
    (measured 0.054 off): what made MPC + RBF lose the path at 500 Hz."""
    logs = [synthetic_log(nominal_dyn, s, n=1000, dt=0.002, dq_noise=5e-3) for s in range(4)]
    comp = fit_compensator(logs, [], nominal_dyn, n_centres=40, ridge=1e-6, dt_s=0.002)
    np.testing.assert_allclose(comp.mass_offset, THETA_TRUE, atol=0.01)
    steps = fit_compensator(logs, [], nominal_dyn, n_centres=40, ridge=1e-6, window=3,
                            dt_s=0.002)
    assert np.abs(steps.mass_offset - THETA_TRUE).max() > 0.03


def test_measured_residual_is_the_missing_torque(nominal_dyn):
    """For a plant M0 q̈ + n0 = τ + d with a constant d, the one-period residual equals d."""
    d = np.array([0.2, -0.7, 0.4])
    q, dq, tau = np.array([0.1, -0.4, 0.6]), np.array([0.3, 0.0, -0.2]), np.array([0.5, 1.0, -0.3])
    ddq = nominal_dyn.forward_dynamics(q, dq, tau + d)
    # constant acceleration over a short period: the residual at the mid-period state differs
    # from d only by G0's change over the half period (O(dt))
    dt = 1e-5
    x0 = np.concatenate([q, dq])
    x1 = np.concatenate([q + dq * dt + 0.5 * ddq * dt**2, dq + ddq * dt])
    _, acc, f0 = measured_residual(nominal_dyn, x0, x1, tau, dt)
    np.testing.assert_allclose(acc, ddq, atol=1e-9)
    np.testing.assert_allclose(f0, d, atol=1e-4)


def _tiny_compensator(gain, limit=8.0):
    net = RBFNetwork(np.zeros((1, 6)), np.zeros(1), np.zeros((2, 3)), np.zeros(6), np.ones(6),
                     bias=True)
    return Compensator(net, CompensatorSettings(online_gain=gain, output_limit_nm=limit))


def test_online_law_converges_geometrically_at_a_fixed_state():
    """At one state, NLMS leaves the error × (1 − γ) per step (the stability margin 0 < γ < 2)."""
    comp = _tiny_compensator(0.3)
    x, target = np.full(6, 0.2), np.array([1.0, -2.0, 0.5])
    errs = []
    for _ in range(10):
        errs.append(np.abs(target - comp.learn(x, target)))
    ratio = errs[-1] / errs[-2]
    np.testing.assert_allclose(ratio, 0.7, rtol=1e-6)
    comp.reset()
    np.testing.assert_allclose(comp.predict(x), 0.0)          # reset restores the pre-trained net


def test_output_is_bounded():
    """However large the residuals it learns, |f̂0| stays within the output limit."""
    comp = _tiny_compensator(1.0, limit=2.0)
    for _ in range(50):
        comp.learn(np.zeros(6), np.array([50.0, -50.0, 10.0]))
    assert np.all(np.abs(comp.predict(np.zeros(6))) <= 2.0)


def test_mass_offset_projection_keeps_the_inertia_positive(nominal_dyn):
    """An absurd Θ is projected so that M0 − Θ stays between 0.5 M0 and 5 M0 (eigenvalues)."""
    m0 = nominal_dyn.mass_matrix(np.zeros(3))
    theta = project_mass_offset(np.diag([1.0, -5.0, 0.0]), m0)
    rel = np.linalg.eigvals(np.linalg.solve(m0, m0 - theta)).real
    assert rel.min() >= 0.5 - 1e-9 and rel.max() <= 5.0 + 1e-9


def test_save_load_round_trip_and_mismatch(tmp_path, nominal_dyn):
    """Saved weights load back identical; other metadata or a missing file raise WeightsMismatch."""
    comp = fit_compensator([synthetic_log(nominal_dyn, 1)], [], nominal_dyn, n_centres=20)
    path = comp.save(tmp_path / "c.npz", {"scenario_sha256": "abc"})
    back = Compensator.load(path, {"scenario_sha256": "abc"})
    x = np.array([0.3, 0.2, 0.1, 0.0, 0.1, -0.1])
    np.testing.assert_allclose(back.predict(x), comp.predict(x))
    np.testing.assert_allclose(back.mass_offset, comp.mass_offset)
    with pytest.raises(WeightsMismatch, match="train-comp"):
        Compensator.load(path, {"scenario_sha256": "other"})
    with pytest.raises(WeightsMismatch, match="train-comp"):
        Compensator.load(tmp_path / "missing.npz")


def test_with_references_half_the_centres_sit_on_them(nominal_dyn):
    """Given the runs' references, n_centres // 2 centres are reference states (farthest-point
    picks among them, in the network's normalised inputs) and the rest come from the data; the
    network has n_centres in all."""
    from ama_pin.core.protocols import JointReference

    log = synthetic_log(nominal_dyn, 3)
    t = np.arange(300) * 0.01
    q = np.stack([0.2 + 0.3 * np.sin(t), 0.4 * np.cos(t), 0.1 + 0.0 * t], axis=1)
    dq = np.gradient(q, 0.01, axis=0)
    ref = JointReference(t, q, dq, np.gradient(dq, 0.01, axis=0), np.zeros((300, 3)), "LU")
    comp = fit_compensator([log], [ref], nominal_dyn, n_centres=30, ridge=1e-6, window=1)
    net = comp.network
    assert len(net.centres) == 30
    z_ref = (np.hstack([q, dq]) - net.input_offset) / net.input_scale
    dist = np.min(np.linalg.norm(net.centres[:, None, :] - z_ref[None], axis=2), axis=1)
    assert np.sum(dist < 1e-12) == 15


def _differenced(log, sigma_q, seed):
    """The log as a Δq/T sensor reports it: positions with white noise σ_q [rad], velocity the
    backward difference of those positions (the first: 0)."""
    rng = np.random.default_rng(seed)
    q = log.q_meas_rad + sigma_q * rng.standard_normal(log.q_meas_rad.shape)
    dq = np.vstack([np.zeros(3), np.diff(q, axis=0) / np.diff(log.t_s)[:, None]])
    return dataclasses.replace(log, q_meas_rad=q, dq_meas_rad_s=dq)


def test_quadratic_fit_kernels_are_exact_for_piecewise_constant_accelerations():
    """q̈ of the fit weights the accelerations held over the periods by the torque weights ω
    (Σ ω = 1): for positions integrated exactly from random per-period accelerations, Σ c q / T²
    is Σ ω a, and a constant acceleration and a ramp come out exact."""
    slope, curvature, omega = quadratic_fit_kernels(7)
    assert omega.sum() == pytest.approx(1.0, abs=1e-12)
    rng = np.random.default_rng(3)
    dt, v0 = 0.01, 0.4
    acc = rng.normal(size=14)
    q = np.concatenate([[0.0], np.cumsum(v0 * dt + dt * dt * (np.cumsum(acc) - 0.5 * acc))])
    assert curvature @ q / dt ** 2 == pytest.approx(omega @ acc, abs=1e-9)
    t = (np.arange(15) - 7) * dt
    assert slope @ (0.2 + v0 * t + 1.5 * t * t) / dt == pytest.approx(v0, abs=1e-12)
    assert curvature @ (0.2 + v0 * t + 1.5 * t * t) / dt ** 2 == pytest.approx(3.0, abs=1e-9)


def test_a_differenced_velocity_is_fitted_from_the_positions(nominal_dyn):
    """A Δq/T sensor at 100 Hz with σ_q = 0.23 mrad on a slow path (accelerations of a few
    rad/s²): q̈ from the central difference of Δq/T is a second difference of the positions
    (σ = σ_q / (3 T²) ≈ 0.77 rad/s²) and the errors-in-variables bias takes Θ to ≈ 0 or past it
    (≥ 0.05 off); from the quadratic fit of the positions over ±0.1 s Θ is within 0.005."""
    logs = [_differenced(synthetic_log(nominal_dyn, s, n=1000, freq_scale=0.5), 2.3e-4, s)
            for s in range(4)]
    comp = fit_compensator(logs, [], nominal_dyn, n_centres=40, ridge=1e-6, positions_only=True)
    np.testing.assert_allclose(comp.mass_offset, THETA_TRUE, atol=0.005)
    raw = fit_compensator(logs, [], nominal_dyn, n_centres=40, ridge=1e-6)
    assert np.abs(raw.mass_offset - THETA_TRUE).max() > 0.05


def _weights_file(path, scale):
    """A compensator whose weights are ``scale`` × a fixed pattern, saved at ``path``."""
    comp = _tiny_compensator(0.5)
    net = dataclasses.replace(comp.network, weights=scale * np.arange(
        comp.network.weights.size, dtype=float).reshape(comp.network.weights.shape))
    return Compensator(net, comp.settings, {"scale": scale}).save(path)


def test_loads_of_one_file_are_independent_and_follow_its_bytes(tmp_path):
    """Two loads of a file are two compensators: online learning and metadata changes of one
    leave the other and the file's pre-trained weights as they were (those are read-only);
    a file rewritten in place with the same size and time but other weights loads the new
    weights (the per-process memo of the parsed file is keyed by its bytes)."""
    import os

    path = _weights_file(tmp_path / "w.npz", 1.0)
    a, b = Compensator.load(path), Compensator.load(path)
    assert a is not b and a.meta == b.meta == {"scale": 1.0}
    pre = a.weights.copy()
    for _ in range(5):
        a.learn(np.full(6, 0.1), np.ones(3))
    assert not np.array_equal(a.weights, pre)
    np.testing.assert_array_equal(b.weights, pre)
    np.testing.assert_array_equal(a.network.weights, pre)
    with pytest.raises(ValueError):
        a.network.weights[0, 0] = 1.0
    a.meta["scale"] = -1.0
    assert Compensator.load(path).meta == {"scale": 1.0}
    a.reset()
    np.testing.assert_array_equal(a.weights, pre)
    st = os.stat(path)
    other = _weights_file(tmp_path / "other.npz", 2.0).read_bytes()
    assert len(other) == st.st_size
    with open(path, "r+b") as fh:
        fh.write(other)
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
    again = Compensator.load(path)
    assert again.meta == {"scale": 2.0}
    np.testing.assert_array_equal(again.weights, 2.0 * pre)
