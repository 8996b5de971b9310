"""The headline numbers, guarded: full 5 s runs of the built-in scenarios on seed 0 (~1 s each).

Bounds (docs/simulation.md, docs/controllers.md): on ``standard`` MPC + RBF and MPC + RBF + DOB
under 1 mm with 0 QP failures and 0 violations of their own command, plain MPC above 0.1 m (it has
no integral action); ``ofmpc`` with its tuned defaults ≤ 3 mm on ``full-model`` and ≤ 4 mm on
``standard`` (docs/controllers.md: 2.03 mm mean on held-out seeds 200–204); on ``aggressive``
MPC + RBF + DOB with the torque and slew limits each active on ≥ 5 % of the steps and 0
violations; on ``world`` MPC + RBF + DOB within 2 mm in the world frame. And the check that can
fail: with the QP's slew rows made inert, the MPC's own command breaks the slew limit and the
loop counts it.
"""

from __future__ import annotations

import numpy as np
import pytest

from ama_pin.control.mpc_problem import MPCProblem
from ama_pin.experiment.assemble import run_scenario
from ama_pin.experiment.scenario import load_scenario

pytestmark = pytest.mark.slow


def metrics(scenario, controller, seed=0, **parts):
    return run_scenario(load_scenario(scenario), controller, seed, **parts).metrics


@pytest.mark.parametrize("controller", ["mpc+rbf", "mpc+rbf+dob"])
def test_standard_compensated_mpc_under_a_millimetre(controller):
    """MPC + RBF and MPC + RBF + DOB track the standard path to < 1 mm, no QP failure, limits
    kept by their own command."""
    m = metrics("standard", controller)
    assert m["rms_cartesian_m"] < 1e-3
    assert m["qp_failures"] == 0 and m["constraint_violations"] == 0


def test_standard_plain_mpc_drifts():
    """Plain MPC (no integral action) is off by more than 0.1 m under the unknown payload."""
    m = metrics("standard", "mpc")
    assert m["rms_cartesian_m"] > 0.1 and m["constraint_violations"] == 0


def test_ofmpc_full_model_and_standard_bounds():
    """The offset-free MPC: ≤ 3 mm on full-model, ≤ 4 mm on standard, 0 violations."""
    m = metrics("full-model", "ofmpc")
    assert m["rms_cartesian_m"] <= 3e-3
    assert m["constraint_violations"] == 0 and m["qp_failures"] == 0
    m = metrics("standard", "ofmpc")
    assert m["rms_cartesian_m"] <= 4e-3 and m["constraint_violations"] == 0


def test_aggressive_reaches_both_limits_without_violation():
    """aggressive: |u| and |Δu| each on their limit on ≥ 5 % of steps, the own command inside."""
    m = metrics("aggressive", "mpc+rbf+dob")
    assert m["torque_limited_step_fraction"] >= 0.05
    assert m["slew_limited_step_fraction"] >= 0.05
    assert m["constraint_violations"] == 0 and m["qp_failures"] == 0


def test_world_path_held_within_two_millimetres():
    """world: MPC + RBF + DOB on the compensator the scenario names holds the world-fixed path
    to ≤ 2 mm world-frame RMS (docs/world-frame.md: 1.35 mm on seed 0), 0 violations of its own
    command, 0 QP failures."""
    m = metrics("world", "mpc+rbf+dob")
    assert m["rms_cartesian_world_m"] <= 2e-3
    assert m["constraint_violations"] == 0 and m["qp_failures"] == 0


def test_inert_slew_rows_show_as_violations(monkeypatch):
    """Break the MPC on purpose (its QP's slew rows ±1e3 instead of ±1): its own command now
    jumps past Δu_max and the loop counts violations; intact, it counts none. (The Python step,
    whose QP is MPCProblem's: the compiled step builds its rows in the kernel and is held to
    the Python step by tests/control/test_kernels.py.)"""
    assert metrics("standard", "mpc", kernel="python")["constraint_violations"] == 0
    original = MPCProblem.__init__

    def inert_slew_rows(self, *args, **kwargs):
        original(self, *args, **kwargs)
        self._lower[self._n_torque_rows:] = -1e3
        self._upper[self._n_torque_rows:] = 1e3

    monkeypatch.setattr(MPCProblem, "__init__", inert_slew_rows)
    m = metrics("standard", "mpc", kernel="python")
    assert m["constraint_violations"] > 0
    assert m["clipped_steps"] == 0  # the controller's internal clip still hides it from the loop
