"""The benchmark's controller-alone timing: a run's measurements played back to a fresh
controller give the same torques, to round-off (so the timed steps are the run's own steps)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ama_pin.model.robot import load_arm
from ama_pin.bench.control import ReplayBackend
from ama_pin.experiment.setup import make_plant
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


def test_the_verdict_takes_new_over_old_and_flags_each_target():
    """A hand-made report: step 400 → 36 µs (old / new 11.1: 0.09×, met), run 1.0 → 0.2 s
    (0.2×, missed), cold runs 0.9 s compiled against 1.0 s python (0.9×, met; 0.9 s > 0.8 s,
    missed), 1,000 runs 61 s (missed), 1 kHz step 149 µs (met), the constrained QP 26 µs
    (missed)."""
    from ama_pin.bench.control import TARGETS, verdict
    report = {"paths": {"ratio_old_over_new": {"step_median": 400 / 36, "run_wall_median": 5.0}},
              "startup": {k: {"cold_ama_run_no_figures_wall_s": {"median": v}}
                          for k, v in (("python", 1.0), ("compiled", 0.9))},
              "sweep": {"extrapolated_1000_runs_s": 61.0},
              "rates": {"1000_hz": {"control_step_us": {"median": 149.0}}},
              "qp": {"active_set_without_the_call_us_median": 26.0}}
    v = verdict(report)
    assert set(v) == set(TARGETS)
    assert v["step_median_new_over_old_max"]["measured"] == pytest.approx(0.09)
    met = {k: r["met"] for k, r in v.items()}
    assert met == {"step_median_new_over_old_max": True, "run_wall_new_over_old_max": False,
                   "cold_run_s_max": False, "cold_run_compiled_over_python_max": True,
                   "sweep_1000_runs_2_workers_s_max": False, "step_1000_hz_median_us_max": True,
                   "constrained_qp_median_us_max": False}
