"""run_scenario end to end on short scenarios: contract, start torque, seeds, weights, settings."""

import dataclasses

import numpy as np
import pytest

from ama_pin.core.errors import ConfigError, WeightsMismatch
from ama_pin.experiment.assemble import run_scenario
from ama_pin.experiment.setup import controller_settings
from ama_pin.experiment.setup import make_plant
from ama_pin.experiment.scenario import (ControllerSpec, FrictionSpec, NoiseSpec, PlantSpec,
                                  load_scenario)

P0 = np.array([0.45, 0.20, -0.30])


def short(scenario=None, duration_s=0.5, **changes):
    """The standard scenario on a 2 cm path of ``duration_s``."""
    s = scenario or load_scenario("standard")
    pts = tuple(tuple(P0 + d) for d in ([0, 0, 0], [0.01, 0, 0], [0.02, 0.01, 0], [0.02, 0.02, 0.0]))
    ref = dataclasses.replace(s.reference, control_points_m=pts, duration_s=duration_s)
    return dataclasses.replace(s, name="short", reference=ref, **changes)


@pytest.fixture(scope="module")
def mpc_run():
    return run_scenario(short(), "mpc", seed=0)


def test_result_contract(mpc_run):
    """One log row per reference sample, base poses (N, 7) unit quaternions, the documented metrics."""
    r = mpc_run
    n = len(r.reference)
    assert n == 51 and len(r.log) == n and r.log.status == "completed"
    assert r.base_poses.shape == (n, 7)
    np.testing.assert_allclose(np.linalg.norm(r.base_poses[:, 3:], axis=1), 1.0, atol=1e-12)
    for key in ("rms_cartesian_m", "rms_axis_m", "rms_joint_rad", "rms_joint_vel_rad_s",
                "max_abs_torque_nm", "max_abs_torque_step_nm", "constraint_violations",
                "qp_failures", "slew_saturation_fraction", "control_step_us", "wall_s"):
        assert key in r.metrics
    assert r.metrics["constraint_violations"] == 0 and r.metrics["qp_failures"] == 0
    assert max(r.metrics["max_abs_torque_step_nm"]) <= 0.05 + 1e-12


def test_start_torque_is_the_true_holding_torque(mpc_run):
    """u(−1) is the loaded plant's holding torque at q0, which the nominal gravity is not."""
    s = short()
    q0 = mpc_run.reference.q_rad[0]
    hold = make_plant(s, 0).holding_torque(q0)
    np.testing.assert_allclose(mpc_run.log.tau_start_nm, hold)
    # the run starts at rest on the reference
    np.testing.assert_allclose(mpc_run.log.q_true_rad[0], q0, atol=1e-12)
    np.testing.assert_allclose(mpc_run.log.dq_true_rad_s[0], 0.0, atol=1e-12)


def test_stress_start_torque_is_the_nominal_gravity():
    """The stress scenario starts from G0(q0) of the nominal model."""
    from ama_pin.model.dynamics import NominalDynamics
    from ama_pin.model.robot import load_arm

    r = run_scenario(short(load_scenario("stress"), duration_s=0.05), "mpc", seed=0)
    g0 = NominalDynamics.from_description(load_arm().description).gravity(r.reference.q_rad[0])
    np.testing.assert_allclose(r.log.tau_start_nm, g0)


def test_same_seed_repeats_other_seed_differs(mpc_run):
    """Seed 0 twice gives the same true trajectory; seed 1 another one."""
    again = run_scenario(short(), "mpc", seed=0)
    other = run_scenario(short(), "mpc", seed=1)
    np.testing.assert_allclose(again.log.q_true_rad, mpc_run.log.q_true_rad, rtol=0, atol=1e-12)
    assert np.max(np.abs(other.log.q_true_rad - mpc_run.log.q_true_rad)) > 1e-6


def test_exact_model_no_disturbance_tracks_closely():
    """Plant = controller model (full, no payload/friction/wind/sway/noise): MPC error < 1e-3 rad."""
    s = short(duration_s=1.0, controller=ControllerSpec(model="full", start_torque="holding"),
              plant=PlantSpec(0.0, 1.0, FrictionSpec(), 0.001), wind=(), sway=(), noise=NoiseSpec())
    r = run_scenario(s, "mpc", seed=0)
    assert max(r.metrics["rms_joint_rad"]) < 1e-3


def test_compensated_run_with_a_small_training():
    """A compensator trained on 2 short episodes (seeds 100, 101) runs mpc+rbf within the limits."""
    from ama_pin.experiment.compensators import train_compensator

    comp, report = train_compensator("standard", seeds=(100, 101), rounds=1, save=False,
                                     scenario=short())
    assert [e["seed"] for e in report.episodes] == [100, 101]
    assert comp.meta["scenario"] == "standard" and "arm_sha256" in comp.meta
    r = run_scenario(short(), "mpc+rbf", seed=0, compensator=comp)
    assert r.metrics["constraint_violations"] == 0 and r.metrics["qp_failures"] == 0
    assert "f0_hat_nm" in r.log.info


def test_training_refuses_the_measured_seeds():
    """Seeds 0, 1, 2 are for measurement: training on them is a ConfigError."""
    from ama_pin.experiment.compensators import train_compensator

    with pytest.raises(ConfigError, match="measured"):
        train_compensator("standard", seeds=(100, 1), save=False, scenario=short())


def test_weights_for_another_scenario_version_are_refused(tmp_path, monkeypatch):
    """Weights whose key names another scenario version than the built-in's raise
    WeightsMismatch; the ones keyed by the built-in load."""
    import ama_pin.experiment.compensators as weights
    from ama_pin.core.cache import ArtifactKey, save_learned
    from ama_pin.experiment.setup import resolve_settings
    from ama_pin.model.robot import load_arm
    from ama_pin.experiment.compensators import train_compensator

    monkeypatch.setattr(weights, "shipped_weights_path", lambda name: tmp_path / name)
    comp, _ = train_compensator("standard", seeds=(100,), save=False, scenario=short(duration_s=0.1))
    arm, scenario = load_arm(), load_scenario("standard")
    key = weights.compensator_key(scenario, arm, resolve_settings(scenario, arm))
    save_learned(weights.compensator_path("standard"), key, comp.save)
    assert weights.load_compensator("standard", arm).meta["scenario"] == "standard"
    stale = ArtifactKey("compensator", tuple((n, "0" * 64 if n == "scenario" else d)
                                             for n, d in key.hashes))
    weights.compensator_path("standard").unlink()
    save_learned(weights.compensator_path("standard"), stale, comp.save)
    with pytest.raises(WeightsMismatch, match="ship_weights"):
        weights.load_compensator("standard", arm)
    with pytest.raises(WeightsMismatch, match="train_compensator"):
        weights.load_compensator("stress-missing", arm)


def test_scenario_controller_settings_override_the_defaults():
    """[controller.settings] dotted overrides reach the settings; an unknown one names the field."""
    from ama_pin.model.robot import load_arm

    base = load_scenario("standard")
    spec = dataclasses.replace(base.controller, settings=(("mpc.weight_du", (1.0, 2.0, 3.0)),
                                                          ("ctc_alpha_rad_s", 9)))
    settings = controller_settings(dataclasses.replace(base, controller=spec), load_arm())
    assert settings.mpc.weight_du == (1.0, 2.0, 3.0) and settings.ctc_alpha_rad_s == 9.0
    bad = dataclasses.replace(base.controller, settings=(("mpc.bogus", 1.0),))
    with pytest.raises(ConfigError) as err:
        controller_settings(dataclasses.replace(base, controller=bad), load_arm())
    assert err.value.field == "controller.settings.mpc.bogus"


def test_unknown_controller_is_a_config_error():
    """An unknown controller name is bad input."""
    with pytest.raises(ConfigError, match="controller"):
        run_scenario(short(), "lqr", seed=0)


def test_stress_limits_hold_with_the_shipped_weights():
    """1 s of the stress scenario (nominal-gravity start) with the shipped weights: limits hold."""
    for controller in ("mpc", "mpc+rbf+dob"):
        r = run_scenario(short(load_scenario("stress"), duration_s=1.0), controller, seed=0)
        assert r.metrics["constraint_violations"] == 0 and r.metrics["qp_failures"] == 0
        assert max(r.metrics["max_abs_torque_step_nm"]) <= 0.05 + 1e-12
        assert max(r.metrics["max_abs_torque_nm"]) <= 10.0


def test_training_rounds_use_the_previous_weights():
    """Bootstrap round 1 runs MPC+RBF+DOB on an empty compensator, round 2 MPC+RBF on round 1's fit."""
    from ama_pin.experiment.compensators import train_compensator

    comp, report = train_compensator("standard", seeds=(100, 101), rounds=2, save=False,
                                     scenario=short(duration_s=0.3), bootstrap=True, window=1)
    assert [e["controller"] for e in report.episodes] == ["mpc+rbf+dob"] * 2 + ["mpc+rbf"] * 2
    assert [e["round"] for e in report.episodes] == [1, 1, 2, 2]
    assert comp.meta["rounds"] == 2 and comp.meta["window"] == 1
