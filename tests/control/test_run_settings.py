"""Each controller's own run settings: what it runs with, what the compensator's training runs
with, and how they carry to another control period."""

from __future__ import annotations

from dataclasses import replace

import pytest

from ama_pin.control.bootstrap import bootstrap_settings
from ama_pin.control.compensator import Compensator
from ama_pin.control.factory import make_controller
from ama_pin.control.settings import (CompensatedCTCSettings, CompensatedDOBMPCSettings,
                                      CompensatedMPCSettings, ControllerSettings,
                                      for_control_period, run_settings, shared_run_settings)
from ama_pin.experiment.scenario import load_scenario
from ama_pin.experiment.setup import controller_settings, scenario_arm


def _own() -> ControllerSettings:
    """Own settings with values no default has."""
    return replace(
        ControllerSettings(),
        mpc_rbf=CompensatedMPCSettings(40, (4, 4, 4, 4, 6, 8, 10), (3e5,) * 3, (7.0,) * 3,
                                       (11.0,) * 3, 0.07),
        mpc_rbf_dob=CompensatedDOBMPCSettings(80, (6, 6, 6, 6, 14, 14, 28), (2e5,) * 3,
                                              (5.0,) * 3, (13.0,) * 3, 0.09, 7.5),
        ctc_rbf=CompensatedCTCSettings(23.0, 31.0, 0.11))


def test_each_compensated_controller_runs_with_its_own_settings_the_paper_mpc_with_the_shared():
    """mpc+rbf: its Np, blocks, Q, R and γ in the fields the MPC reads; mpc+rbf+dob also its
    observer pole; ctc+rbf its α, filter and γ; the plain mpc and pid the shared ones untouched;
    applying it twice changes nothing more."""
    s = _own()
    a = run_settings(s, "mpc+rbf")
    assert a.mpc.prediction_steps == 40 and a.mpc.move_blocks == (4, 4, 4, 4, 6, 8, 10)
    assert a.mpc.weight_q == (3e5,) * 3 and a.mpc.weight_dq == (7.0,) * 3
    assert a.mpc.weight_du == (11.0,) * 3 and a.compensator.online_gain == 0.07
    assert a.dob == s.dob and a.ctc_alpha_rad_s == s.ctc_alpha_rad_s
    b = run_settings(s, "mpc+rbf+dob")
    assert b.mpc.prediction_steps == 80 and b.mpc.weight_q == (2e5,) * 3
    assert b.compensator.online_gain == 0.09 and b.dob.bandwidth_hz == 7.5
    assert b.dob.output_limit_nm == s.dob.output_limit_nm
    c = run_settings(s, "ctc+rbf")
    assert (c.ctc_alpha_rad_s, c.ctc_velocity_filter_hz, c.compensator.online_gain) == \
        (23.0, 31.0, 0.11)
    assert c.mpc == s.mpc
    for name in ("mpc", "pid"):
        assert run_settings(s, name) == s
    for name in ("mpc+rbf", "mpc+rbf+dob", "ctc+rbf", "ofmpc"):
        once = run_settings(s, name)
        assert run_settings(once, name) == once


def test_ofmpc_runs_with_its_own_horizon_and_weights():
    s = replace(ControllerSettings(), ofmpc=replace(ControllerSettings().ofmpc, prediction_steps=40,
                                                    move_blocks=(4, 4, 4, 4, 6, 8, 10)))
    a = run_settings(s, "ofmpc")
    assert a.mpc.prediction_steps == 40 and sum(a.mpc.move_blocks) == 40
    assert a.mpc.weight_q == s.ofmpc.weight_q and s.mpc.prediction_steps == 60


def test_the_controller_built_reads_its_own_settings():
    """What make_controller builds runs with the own settings (its settings and its MPC
    problem's horizon), and the plain mpc with the shared ones."""
    from ama_pin.model.dynamics import NominalDynamics
    from ama_pin.model.robot import load_arm

    arm = load_arm()
    dyn = NominalDynamics.from_description(arm.description)
    s = _own()
    ctl = make_controller("mpc+rbf", dyn, arm, s, Compensator.empty(s.compensator))
    inner = getattr(ctl, "controller", ctl)
    assert inner.settings.mpc.weight_q == (3e5,) * 3
    assert inner.problem.settings.prediction_steps == 40
    plain = make_controller("mpc", dyn, arm, s)
    assert getattr(plain, "controller", plain).problem.settings.prediction_steps == 60


def test_the_shared_settings_are_what_the_compensators_training_runs():
    """shared_run_settings: every compensated controller then runs the shared (paper's) MPC, γ,
    DOB pole and CTC law; the bootstrap's gentler MPC is what its mpc+rbf+dob runs."""
    s = _own()
    shared = shared_run_settings(s)
    for name in ("mpc+rbf", "mpc+rbf+dob", "ctc+rbf"):
        run = run_settings(shared, name)
        assert run.mpc == s.mpc and run.compensator == s.compensator and run.dob == s.dob
        assert run.ctc_alpha_rad_s == s.ctc_alpha_rad_s
        assert run.ctc_velocity_filter_hz == s.ctc_velocity_filter_hz
    boot = run_settings(bootstrap_settings(s), "mpc+rbf+dob")
    assert boot.mpc.weight_q == (1e4,) * 3 and boot.mpc.weight_dq == (1e3,) * 3
    assert boot.dob.output_limit_nm == s.limits.torque_limit_nm


def test_own_settings_carry_to_another_control_period_as_the_shared_ones():
    """At 1 kHz (r = 10): Np and blocks × 10, Q / 10, R × 10, γ / 10 — for the own settings
    exactly as for the shared ones."""
    s = _own()
    f = for_control_period(s, 0.001)
    assert f.mpc_rbf.prediction_steps == 400 and f.mpc_rbf.move_blocks[0] == 40
    assert f.mpc_rbf.weight_q == pytest.approx((3e4,) * 3)
    assert f.mpc_rbf.weight_du == pytest.approx((110.0,) * 3)
    assert f.mpc_rbf.online_gain == pytest.approx(0.007)
    assert f.mpc_rbf_dob.dob_bandwidth_hz == 7.5 and f.mpc_rbf_dob.prediction_steps == 800
    assert f.ctc_rbf.online_gain == pytest.approx(0.011) and f.ctc_rbf.alpha_rad_s == 23.0
    assert f.ofmpc.prediction_steps == 10 * s.ofmpc.prediction_steps
    assert run_settings(f, "mpc+rbf").mpc.dt_s == 0.001


def test_frozen_learning_freezes_every_own_online_gain():
    scenario = load_scenario("standard")
    frozen = replace(scenario, controller=replace(scenario.controller, online_learning=False))
    s = controller_settings(frozen, scenario_arm(scenario))
    assert s.compensator.online_gain == 0.0
    assert s.mpc_rbf.online_gain == s.mpc_rbf_dob.online_gain == s.ctc_rbf.online_gain == 0.0
