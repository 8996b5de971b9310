"""The start torque and hold model on real motors (no plant): the full model of the arm
description (or the identified arm), never the paper's nominal model unless asked by name."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from ama_pin.core.errors import RunFailed
from ama_pin.core.protocols import Backend
from ama_pin.experiment.assemble import run_scenario
from ama_pin.experiment.scenario import load_scenario
from ama_pin.experiment.setup import (controller_dynamics, hold_dynamics, make_reference,
                                      scenario_arm)


def _potential_gradient(model, q, h=1e-6):
    """∂V/∂q by central differences of Pinocchio's potential energy (not RNEA's gravity)."""
    data = model.createData()
    grad = np.zeros(model.nv)
    for i in range(model.nv):
        dq = np.zeros(model.nv)
        dq[i] = h
        grad[i] = (pin.computePotentialEnergy(model, data, q + dq)
                   - pin.computePotentialEnergy(model, data, q - dq)) / (2 * h)
    return grad


def test_hold_model_of_the_standard_scenario_is_the_full_model():
    """Standard scenario (controller model "nominal"): the hold torque at the first point is
    the description's potential-energy gradient (about −3.43 N·m on joint 2), not the nominal
    model's (+0.50 N·m there): they differ by more than 3 N·m."""
    scenario = load_scenario("standard")
    arm = scenario_arm(scenario)
    q0 = make_reference(scenario, arm).q_rad[0]
    nominal = controller_dynamics(scenario, arm)
    held = hold_dynamics(scenario, arm, nominal).gravity(q0)
    np.testing.assert_allclose(held, _potential_gradient(arm.model, q0), atol=1e-5)
    assert abs(held[1] - nominal.gravity(q0)[1]) > 3.0


def test_nominal_gravity_only_when_asked_by_name():
    """``start_torque = "nominal-gravity"`` keeps the controller's model for the hold."""
    scenario = load_scenario("standard")
    asked = replace(scenario, controller=replace(scenario.controller,
                                                 start_torque="nominal-gravity"))
    arm = scenario_arm(scenario)
    nominal = controller_dynamics(asked, arm)
    assert hold_dynamics(asked, arm, nominal) is nominal


class _RealMotors(Backend):
    """A hardware-like backend (no plant) that records what the run hands it, then refuses."""

    name = "fake-can"
    control_period_s = 0.01
    qp_failure_limit = 3
    torque_limit_nm = np.full(3, 7.0)

    def set_gravity_model(self, gravity_nm, name=""):
        self.gravity_nm, self.model_name = gravity_nm, name

    def set_run_limits(self, reference_q_rad, lower_rad, upper_rad, velocity_rad_s):
        self.reference_q_rad = reference_q_rad

    def start(self, q_start_rad, tau_hold_nm):
        self.q_start, self.tau_hold = np.array(q_start_rad), np.array(tau_hold_nm)
        raise RuntimeError("not a real bus")

    def step(self, tau_nm):
        raise AssertionError("never stepped")

    def stop(self, reason):
        self.stopped = reason

    def stats(self):
        return {}


def test_real_motors_get_the_full_model_start_torque():
    """No plant: u(−1) handed to the backend is the description's potential-energy gradient at
    the first point, and the backend's hold model is that same model (by name)."""
    scenario = load_scenario("standard")
    arm = scenario_arm(scenario)
    backend = _RealMotors()
    with pytest.raises(RunFailed):
        run_scenario(scenario, "mpc", backend=backend, arm=arm, train=False)
    np.testing.assert_allclose(backend.tau_hold, _potential_gradient(arm.model, backend.q_start),
                               atol=1e-5)
    np.testing.assert_allclose(backend.gravity_nm(backend.q_start), backend.tau_hold)
    assert "full model" in backend.model_name
    assert len(backend.reference_q_rad) == 501
