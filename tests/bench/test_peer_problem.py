"""The peers' NLP: exact derivatives, our MPC's blocking and weights, and the Crocoddyl nodes."""

import numpy as np
import pytest

from ama_pin.bench.peer_problem import AFTER, HOLD, NX, START, PeerProblem
from ama_pin.control.settings import ControllerSettings, MPCSettings
from ama_pin.core.errors import ConfigError
from ama_pin.model.dynamics import FullDynamics, NominalDynamics
from ama_pin.model.robot import load_arm


@pytest.fixture(scope="module")
def problem():
    arm = load_arm()
    mpc = MPCSettings(prediction_steps=12, move_blocks=(2, 3, 4))
    return PeerProblem.from_settings(NominalDynamics.from_description(arm.description),
                                     ControllerSettings(mpc=mpc)), arm


def _fd(f, x, h=1e-6):
    return np.stack([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(len(x))], axis=1)


def test_node_kinds_follow_the_move_blocks(problem):
    """Blocks (2, 3, 4) over Np = 12: starts at 0, 2, 5; held inside; Δu = 0 from node 9 on."""
    p, _ = problem
    kinds = [START, HOLD, START, HOLD, HOLD, START, HOLD, HOLD, HOLD, AFTER, AFTER, AFTER]
    assert list(p.node_kind) == kinds
    r = 1e2 * 0.05 ** 2 / 1e6                      # R Δu_max² / Q_q of the default settings
    np.testing.assert_allclose(p.control_weight[[0, 2, 5]], np.array([2, 3, 4]) * r)


def test_nominal_dynamics_are_the_models(problem):
    """The step's acceleration is NominalDynamics.forward_dynamics of u' + τ_e."""
    p, arm = problem
    dyn = NominalDynamics.from_description(arm.description)
    rng = np.random.default_rng(3)
    x, v, e = rng.normal(size=NX), rng.uniform(-1, 1, 3), rng.normal(size=3)
    nxt = p.step(0, x, v, e)
    u_new = x[6:9] + p.slew_limit_nm * v
    acc = dyn.forward_dynamics(x[:3], x[3:6], u_new + e)
    np.testing.assert_allclose(nxt[3:6], x[3:6] + p.dt_s * acc, rtol=1e-13)
    np.testing.assert_allclose(nxt[:3], x[:3] + p.dt_s * x[3:6] + 0.5 * p.dt_s**2 * acc,
                               rtol=1e-13)
    np.testing.assert_allclose(nxt[6:9], u_new)


@pytest.mark.parametrize("k", [0, 1, 10])
def test_derivatives_match_finite_differences(problem, k):
    """∂x'/∂x, ∂x'/∂v, ∂g/∂x, ∂g/∂v of start, hold and after nodes = central differences."""
    p, _ = problem
    rng = np.random.default_rng(k)
    x, v, e = rng.normal(size=NX), rng.uniform(-1, 1, 3), rng.normal(size=3)
    _, fx, fu = p.step_derivatives(k, x, v, e)
    np.testing.assert_allclose(fx, _fd(lambda y: p.step(k, y, v, e), x), atol=1e-8)
    np.testing.assert_allclose(fu, _fd(lambda w: p.step(k, x, w, e), v), atol=1e-8)
    _, gx, gu = p.constraints(k, x, v)
    np.testing.assert_allclose(gx, _fd(lambda y: p.constraints(k, y, v)[0], x), atol=1e-8)
    np.testing.assert_allclose(gu, _fd(lambda w: p.constraints(k, x, w)[0], v), atol=1e-8)


def test_only_the_nominal_model_is_accepted():
    """A full Pinocchio model is refused, naming the argument."""
    arm = load_arm()
    with pytest.raises(ConfigError, match="dynamics"):
        PeerProblem.from_settings(FullDynamics(arm.model), ControllerSettings())


def test_crocoddyl_nodes_equal_the_problem():
    """The Crocoddyl nodes' xnext, g, cost and derivatives are the problem's (fast path = oracle)."""
    pytest.importorskip("crocoddyl")
    pytest.importorskip("mim_solvers")
    import crocoddyl

    from ama_pin.bench.peer_crocoddyl import _node_class

    arm = load_arm()
    p = PeerProblem.from_settings(NominalDynamics.from_description(arm.description),
                                  ControllerSettings(mpc=MPCSettings(prediction_steps=12,
                                                                     move_blocks=(2, 3, 4))))
    node_cls = _node_class(crocoddyl)
    rng = np.random.default_rng(7)
    for k in (0, 1, 10):
        node = node_cls(p, k, False)
        node.x_ref, node.tau_extra = rng.normal(size=6), rng.normal(size=3)
        data = node.createData()
        x, v = rng.normal(size=NX), rng.uniform(-1, 1, 3)
        node.calc(data, x, v)
        node.calcDiff(data, x, v)
        nxt, fx, fu = p.step_derivatives(k, x, v, node.tau_extra)
        g, gx, gu = p.constraints(k, x, v)
        np.testing.assert_allclose(data.xnext, nxt, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(data.Fx, fx, atol=1e-14)
        np.testing.assert_allclose(data.Fu, fu, atol=1e-15)
        np.testing.assert_allclose(data.g, g)
        np.testing.assert_allclose(data.Gx, gx)
        np.testing.assert_allclose(data.Gu, gu)
        assert data.cost == pytest.approx(p.node_cost(k, x, v, node.x_ref), rel=1e-13)
        lx = _fd(lambda y: np.array([p.node_cost(k, y, v, node.x_ref)]), x)[0]
        np.testing.assert_allclose(data.Lx, lx, atol=1e-6)
        lu = _fd(lambda w: np.array([p.node_cost(k, x, w, node.x_ref)]), v)[0]
        np.testing.assert_allclose(data.Lu, lu, atol=1e-9)


def test_csqp_peer_keeps_both_limits_as_constraints():
    """Asked for a fast move, CSQP's own command obeys the slew and torque limits (no clip)."""
    pytest.importorskip("crocoddyl")
    pytest.importorskip("mim_solvers")
    from types import SimpleNamespace

    from ama_pin.bench.peer_crocoddyl import CrocoddylCSQPMPC
    from ama_pin.control.settings import LimitSettings

    arm = load_arm()
    dyn = NominalDynamics.from_description(arm.description)
    settings = ControllerSettings(limits=LimitSettings(torque_limit_nm=2.0, slew_limit_nm=0.05),
                                  mpc=MPCSettings(prediction_steps=12, move_blocks=(2, 3, 4)))
    peer = CrocoddylCSQPMPC(PeerProblem.from_settings(dyn, settings))
    n = 60
    q = np.tile([0.0, 0.4, -0.3], (n, 1))
    q[5:, 1] += 0.5                                   # a step: more than the slew limit allows
    ref = SimpleNamespace(q_rad=q, dq_rad_s=np.zeros_like(q), dt_s=0.01)
    meas = SimpleNamespace(q_rad=q[0], dq_rad_s=np.zeros(3), base=None)
    u_prev = np.clip(dyn.gravity(q[0]), -2.0, 2.0)
    peer.reset(ref, meas, u_prev)
    slew = []
    for k in range(15):
        out = peer.step(k, meas)
        assert out.info["converged"]
        own = out.tau_unclipped_nm
        assert np.all(np.abs(own - u_prev) <= 0.05 * (1 + 1e-4))
        assert np.all(np.abs(own) <= 2.0 * (1 + 1e-5))
        slew.append(np.abs(own - u_prev).max())
        u_prev = out.tau_nm
    assert max(slew) >= 0.05 * (1 - 1e-3)            # the slew limit was active, not idle
