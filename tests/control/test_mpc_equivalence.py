"""The optimised MPC + RBF step against a straightforward implementation of the same controller.

The reference below is written from the equations of docs/controllers.md only (no code of
ama_pin.control besides the settings and the loaded weights): the measured residual and the NLMS
law of the RBF compensator, the nominal model with the inertia offset Θ linearised by finite
differences, the zero-order-hold series, the prediction over the horizon stepped one step at a
time, the dense cost Γᵀ Q Γ + R, and the unconstrained minimiser by a dense KKT solve (the test
checks that no constraint is active, so that it is the QP's solution).
"""

from __future__ import annotations

import numpy as np
import pytest

from ama_pin.control.factory import make_controller
from ama_pin.control.linear_model import PredictionModelBuilder, prediction_model
from ama_pin.control.settings import ControllerSettings, shared_run_settings
from ama_pin.experiment.compensators import load_compensator

NLMS_EPS = 1e-6          # the NLMS denominator ε + hᵀh (docs/controllers.md)
SERIES_TERMS = 5         # Ψ = T Σ_{j ≤ 5} (A T)^j / (j + 1)!  (the documented truncation)


class ReferenceMPCRBF:
    """MPC + RBF, one straightforward step at a time."""

    def __init__(self, nominal, compensator, settings: ControllerSettings):
        self.s, self.nom = settings, nominal
        net = compensator.network
        self.centres, self.off, self.scale = net.centres, net.input_offset, net.input_scale
        self.inv_b2 = np.exp(-2.0 * net.log_widths)
        self.w = net.weights.copy()
        self.theta = compensator.mass_offset
        self.m0 = nominal.mass_matrix(np.zeros(3))
        self.m_eff = self.m0 - self.theta

    def hidden(self, x):
        z = (x - self.off) / self.scale
        d2 = np.array([np.sum((c - z) ** 2) for c in self.centres])
        return np.append(np.exp(-0.5 * d2 * self.inv_b2), 1.0)

    def reset(self, reference, meas, u_prev):
        self.x_ref = np.hstack([reference.q_rad, reference.dq_rad_s])
        self.x_prev = np.concatenate([meas.q_rad, meas.dq_rad_s])
        self.u_prev = np.asarray(u_prev, float).copy()

    def estimate(self, x_now):
        """f̂ at x_now after one NLMS step on the residual of the last period."""
        cs, dt = self.s.compensator, self.s.mpc.dt_s
        x_bar = 0.5 * (self.x_prev + x_now)
        ddq = (x_now[3:] - self.x_prev[3:]) / dt
        f0 = self.m0 @ ddq + self.nom.gravity(x_bar[:3]) - self.u_prev
        target = f0 - self.theta @ ddq
        h = self.hidden(x_bar)
        err = target - h @ self.w
        self.w = np.clip(self.w + cs.online_gain * np.outer(h, err) / (NLMS_EPS + h @ h),
                         -cs.weight_limit, cs.weight_limit)
        self.x_prev = x_now
        f_hat = np.clip(self.hidden(x_now) @ self.w, -cs.output_limit_nm, cs.output_limit_nm)
        return np.clip(f_hat, -10.0, 10.0)

    def accel(self, q, dq, tau):
        """q̈ of (M0 − Θ) q̈ + G0(q) = τ."""
        return np.linalg.solve(self.m_eff, tau - self.nom.gravity(q))

    def model(self, x0, tau):
        """(A_d, B_d, c_d) of the finite-difference linearisation about (x0, τ)."""
        q, dq, eps, dt = x0[:3], x0[3:], 1e-6, self.s.mpc.dt_s
        jq = np.column_stack([(self.accel(q + e, dq, tau) - self.accel(q - e, dq, tau)) / (2 * eps)
                              for e in np.eye(3) * eps])
        ac = np.zeros((6, 6))
        ac[:3, 3:], ac[3:, :3] = np.eye(3), jq
        psi = sum(np.linalg.matrix_power(ac * dt, j) / np.prod(np.arange(1, j + 2))
                  for j in range(SERIES_TERMS + 1)) * dt
        bc = np.vstack([np.zeros((3, 3)), np.linalg.inv(self.m_eff)])
        f0 = np.concatenate([dq, self.accel(q, dq, tau)])
        return np.eye(6) + ac @ psi, psi @ bc, psi @ f0

    def step(self, k, meas):
        mpc, lim = self.s.mpc, self.s.limits
        n_p, blocks, du_max = mpc.prediction_steps, mpc.move_blocks, lim.slew_limit_nm
        x0 = np.concatenate([meas.q_rad, meas.dq_rad_s])
        f_hat = self.estimate(x0)
        a, b, c = self.model(x0, self.u_prev + f_hat)
        # δu(j) for each scaled move v: U[j] (3, 3 nb)
        n_var = 3 * len(blocks)
        starts = np.cumsum((0,) + tuple(blocks[:-1]))
        u_of_v = np.zeros((n_p, 3, n_var))
        for bi, (s0, ln) in enumerate(zip(starts, blocks)):
            for j in range(n_p):
                u_of_v[j, :, 3 * bi:3 * bi + 3] = np.eye(3) * du_max * np.clip(j + 1 - s0, 0, ln)
        gamma, free = np.zeros((n_p, 6, n_var)), np.zeros((n_p, 6))
        xg, xf = np.zeros((6, n_var)), np.zeros(6)
        for j in range(n_p):
            xg, xf = a @ xg + b @ u_of_v[j], a @ xf + c
            gamma[j], free[j] = xg, xf
        idx = np.minimum(np.arange(k + 1, k + 1 + n_p), len(self.x_ref) - 1)
        err = (free + x0 - self.x_ref[idx]).ravel()
        g_mat = gamma.reshape(-1, n_var)
        q_w = np.tile(np.concatenate([mpc.weight_q, mpc.weight_dq]), n_p)
        r_w = np.concatenate([np.full(3, ln) * np.asarray(mpc.weight_du) for ln in blocks]) \
            * du_max**2
        hess = g_mat.T @ (q_w[:, None] * g_mat) + np.diag(r_w)
        v = np.linalg.solve(hess, -g_mat.T @ (q_w * err))
        u_path = self.u_prev + u_of_v @ v
        assert np.all(np.abs(v) <= 1.0) and np.all(np.abs(u_path) <= lim.torque_limit_nm), \
            "a constraint is active: the unconstrained minimiser is not the QP's solution"
        self.u_prev = self.u_prev + v[:3] * du_max
        return self.u_prev.copy()


def _compare_from(start, scenario, reference, nominal, settings, comp, arm, steps=100):
    """Run MPC + RBF to ``start``, reset it and the straightforward controller there, and return
    the largest torque difference over ``steps`` steps, or None if a limit binds in that window
    (the straightforward controller solves the unconstrained problem only)."""
    from ama_pin.experiment import setup

    plant = setup.make_plant(scenario, 0, arm)
    backend = setup.make_sim_backend(scenario, plant, 0)
    ctl = make_controller("mpc+rbf", nominal, arm, settings, comp)
    u = setup.start_torque(scenario, plant, nominal, reference.q_rad[0])
    meas = backend.start(reference.q_rad[0], u)
    ctl.reset(reference, meas, u)
    for k in range(start):
        u = ctl.step(k, meas).tau_nm
        meas = backend.step(u)
    ref_ctl = ReferenceMPCRBF(nominal, comp, settings)
    ctl.reset(reference, meas, u)     # both from the pre-trained weights and this state
    ref_ctl.reset(reference, meas, u)
    worst = 0.0
    for k in range(start, start + steps):
        out = ctl.step(k, meas)
        if out.info["qp_iters"] != 0:  # ProxQP ran: a limit binds here
            return None
        worst = max(worst, float(np.max(np.abs(out.tau_nm - ref_ctl.step(k, meas)))))
        meas = backend.step(out.tau_nm)
    return worst


def test_optimised_step_equals_the_straightforward_controller(arm):
    """Standard scenario, 1 s from a mid-run state where no limit binds (the first such window
    from 1.5 s on, in steps of 0.5 s): both give the same torque to ≤ 1e-9 N·m."""
    from ama_pin.experiment import setup
    from ama_pin.experiment.scenario import load_scenario

    scenario = load_scenario("standard")
    reference = setup.make_reference(scenario, arm)
    nominal = setup.controller_dynamics(scenario, arm)
    # the paper's shared settings (the tuned own ones keep a limit active in every window; the
    # arithmetic compared is the same)
    settings = shared_run_settings(setup.controller_settings(scenario, arm))
    comp = load_compensator(scenario.controller.compensator, arm)
    for start in range(150, len(reference.t_s) - 100, 50):
        worst = _compare_from(start, scenario, reference, nominal, settings, comp, arm)
        if worst is not None:
            break
    else:
        pytest.fail("no 1 s window without an active limit on the standard run")
    assert worst <= 1e-9


@pytest.mark.parametrize("with_theta", [False, True])
@pytest.mark.parametrize("frozen", [False, True])
def test_nominal_builder_equals_the_general_prediction_model(nominal_dyn, with_theta, frozen):
    """The nominal model's block formulas give the general path's A_d, B_d, c_d to 1e-14 (relative)."""
    rng = np.random.default_rng(4)
    theta = None
    if with_theta:
        a = 0.1 * rng.standard_normal((3, 3))
        theta = -(a @ a.T)               # M0 − Θ heavier than M0, as the fitted ones are
    builder = PredictionModelBuilder(nominal_dyn, 0.01, frozen, theta)
    for _ in range(5):
        q, dq, u, extra = rng.standard_normal((4, 3))
        want = prediction_model(nominal_dyn, q, dq, u, extra, 0.01, frozen, theta)
        got = builder.build(q, dq, u, extra, theta)
        for name in ("ad", "bd", "drift", "x0", "u0"):
            w, g = getattr(want, name), getattr(got, name)
            assert np.max(np.abs(w - g)) <= 1e-14 * max(1.0, np.max(np.abs(w)))
