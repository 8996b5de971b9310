"""The casadi peer: the same NLP as the Crocoddyl peer, and the same problem as our MPC."""

from types import SimpleNamespace

import numpy as np
import pytest

from ama_pin.bench.peer_problem import PeerProblem
from ama_pin.control.mpc import MPCController
from ama_pin.control.settings import ControllerSettings
from ama_pin.model.dynamics import NominalDynamics
from ama_pin.model.robot import load_arm

pytest.importorskip("casadi")


@pytest.fixture(scope="module")
def case():
    arm = load_arm()
    dyn = NominalDynamics.from_description(arm.description)
    settings = ControllerSettings()
    t = np.arange(200) * 0.01
    q = np.stack([0.3 * np.sin(t), 0.2 + 0.1 * t, -0.5 + 0.05 * np.cos(t)], axis=1)
    ref = SimpleNamespace(q_rad=q, dq_rad_s=np.gradient(q, 0.01, axis=0), dt_s=0.01)
    meas = SimpleNamespace(q_rad=q[0] + 0.01, dq_rad_s=ref.dq_rad_s[0], base=None)
    return dyn, settings, ref, meas, dyn.gravity(q[0])


def _commands(ctl, ref, meas, u0, steps=3):
    ctl.reset(ref, meas, u0)
    return np.array([ctl.step(k, meas).tau_unclipped_nm for k in range(steps)])


def test_casadi_and_crocoddyl_solve_the_same_nlp(case):
    """Two solvers (casadi SQP + qrqp, CSQP + ADMM) of one NLP: first moves agree to 2e-5 N·m."""
    pytest.importorskip("crocoddyl")
    pytest.importorskip("mim_solvers")
    from ama_pin.bench.peer_crocoddyl import CrocoddylCSQPMPC
    from apps.casadi_peer import CasadiSQPMPC

    dyn, settings, ref, meas, u0 = case
    problem = PeerProblem.from_settings(dyn, settings)
    a = _commands(CasadiSQPMPC(problem), ref, meas, u0)
    b = _commands(CrocoddylCSQPMPC(problem), ref, meas, u0)
    assert np.abs(a - u0).max() > 0.03                  # the moves are not trivial
    np.testing.assert_allclose(a, b, atol=2e-5)


def test_peer_and_our_mpc_solve_the_same_problem(case):
    """Our linearised QP and the peer's NLP give the same first command to 5e-4 N·m (1 % of the
    slew limit: the linearisation and the discretisation are all that differ)."""
    from apps.casadi_peer import CasadiSQPMPC

    dyn, settings, ref, meas, u0 = case
    peer = _commands(CasadiSQPMPC(PeerProblem.from_settings(dyn, settings)), ref, meas, u0, 1)
    ours = _commands(MPCController(dyn, settings), ref, meas, u0, 1)
    np.testing.assert_allclose(peer, ours, atol=5e-4)
    blocked_off = _commands(CasadiSQPMPC(PeerProblem.from_settings(dyn, settings, blocked=False)),
                            ref, meas, u0, 1)
    assert np.abs(blocked_off - ours).max() > 1e-5     # the blocking is really part of it
