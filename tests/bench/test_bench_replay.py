"""The benchmark's controller-alone timing: a run's measurements played back to a fresh
controller give the same torques, to round-off (so the timed steps are the run's own steps)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ama_pin.model.robot import load_arm
from ama_pin.bench.control import ReplayBackend
from ama_pin.experiment.build import make_plant
from ama_pin.experiment.assemble import run_scenario
from ama_pin.experiment.scenario import load_scenario


def test_played_back_measurements_give_the_runs_torques():
    arm = load_arm()
    scenario = load_scenario("standard")
    scenario = replace(scenario, reference=replace(scenario.reference, duration_s=1.0))
    seen = []
    run = run_scenario(scenario, "mpc+rbf", 0, observer=lambda k, meas, tau: seen.append(meas),
                       arm=arm)
    assert len(seen) == scenario.n_steps
    alone = run_scenario(scenario, "mpc+rbf", 0, ReplayBackend(seen, scenario.control_period_s),
                         plant=make_plant(scenario, 0, arm), arm=arm)
    # bit for bit on its own; within a long test session the last bits were seen to differ
    # from step 70 on (2e-15 N·m, the first constrained steps): the bound is round-off
    np.testing.assert_allclose(alone.log.tau_cmd_nm, run.log.tau_cmd_nm, rtol=0, atol=1e-12)
    # another run's measurements give other torques: the comparison can tell them apart
    other = run_scenario(scenario, "mpc+rbf", 1, arm=arm)
    assert not np.array_equal(other.log.tau_cmd_nm, run.log.tau_cmd_nm)
