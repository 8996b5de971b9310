"""World-fixed tracking end to end: metrics in both frames, the re-planned reference, the
feed-forward of the base motion, two-way coupling."""

import dataclasses

import numpy as np
import pytest

import ama_pin.experiment.setup as run_setup
from ama_pin.core.errors import ConfigError
from ama_pin.model.robot import load_arm
from ama_pin.planning.base_prediction import HoverLoopPrediction
from ama_pin.experiment.setup import make_base_motion
from ama_pin.experiment.assemble import run_scenario
from ama_pin.experiment.setup import controller_settings
from ama_pin.experiment.scenario import load_scenario, scenario_hash
from ama_pin.experiment.compensators import load_compensator
from tests.toml_edit import edited_toml

SEED = 20
DURATION_S = 1.5
SHORT_PATH_M = ((0.45, 0.20, -0.30), (0.47, 0.24, -0.28), (0.45, 0.28, -0.27))
"""The start of the standard path at its pace (the compensator knows the region)."""


def _short(name, **plant):
    sc = load_scenario(name)
    sc = dataclasses.replace(sc, reference=dataclasses.replace(
        sc.reference, duration_s=DURATION_S, control_points_m=SHORT_PATH_M))
    if plant:
        sc = dataclasses.replace(sc, plant=dataclasses.replace(sc.plant, **plant))
    return sc


@pytest.fixture(scope="module")
def runs():
    arm = load_arm()
    comp = load_compensator("standard", arm)
    world = _short("world")
    no_ff = dataclasses.replace(world, reference=dataclasses.replace(world.reference,
                                                                     base_rates=False))
    no_ff_settings = dataclasses.replace(controller_settings(world, arm), base_feedforward=False)
    with pytest.MonkeyPatch.context() as mp:   # the fixed hover loop in place of the fit
        mp.setattr(run_setup, "FittedOscillatorPrediction", lambda **_: HoverLoopPrediction())
        hover = run_scenario(world, "mpc+rbf+dob", SEED, compensator=comp)
    return {
        "world_hover_loop": hover,
        "base": run_scenario(_short("standard"), "mpc+rbf+dob", SEED, compensator=comp),
        "world": run_scenario(world, "mpc+rbf+dob", SEED, compensator=comp),
        "world_no_ff": run_scenario(no_ff, "mpc+rbf+dob", SEED, compensator=comp,
                                    settings=no_ff_settings),
    }


def test_world_metrics_are_the_true_wrist_in_the_world(runs):
    """rms_cartesian_world_m = RMS of (true world wrist − world path), both frames reported."""
    r = runs["base"]
    err = r.log.wrist_world_true_m - r.world_reference_m
    assert r.metrics["rms_cartesian_world_m"] == pytest.approx(
        np.sqrt(np.mean(np.sum(err**2, axis=1))), rel=1e-12)
    assert len(r.metrics["rms_axis_world_m"]) == 3
    # the sway (1.5° at ~0.6 m, 1 cm) shows in the world, not in the base frame
    assert r.metrics["rms_cartesian_world_m"] > 5e-3 > 10 * r.metrics["rms_cartesian_m"]


def test_world_fixed_reference_holds_the_wrist_in_the_world(runs):
    """Re-planned from the measured pose, the world error falls well below the base-frame run's."""
    w, b = runs["world"].metrics, runs["base"].metrics
    assert w["rms_cartesian_world_m"] < 0.4 * b["rms_cartesian_world_m"]
    assert w["constraint_violations"] == 0 and w["qp_failures"] == 0


def test_feedforward_of_the_base_motion_matters(runs):
    """Without the base's rates in the reference and its torque in the model the arm waits
    for the error: the world error grows."""
    assert (runs["world_no_ff"].metrics["rms_cartesian_world_m"]
            > 1.3 * runs["world"].metrics["rms_cartesian_world_m"])


def test_fitted_base_prediction_beats_the_fixed_hover_loop(runs):
    """The horizon's base from the oscillator fitted online tracks better in the world than the
    fixed hover-loop prediction (1.4 vs 2.0 mm on this short run)."""
    assert (runs["world"].metrics["rms_cartesian_world_m"]
            < 0.85 * runs["world_hover_loop"].metrics["rms_cartesian_world_m"])


def test_world_run_starts_holding_the_world_point(runs):
    """A simulated world-fixed run starts with the arm at its reference's q̇(0) (holding the
    start point in the world as the drone sways); a base-frame run starts at rest."""
    w = runs["world"]
    assert np.linalg.norm(w.reference.dq_rad_s[0]) > 1e-2
    np.testing.assert_allclose(w.log.dq_true_rad_s[0], w.reference.dq_rad_s[0], atol=1e-12)
    np.testing.assert_array_equal(runs["base"].log.dq_true_rad_s[0], np.zeros(3))


def test_base_rate_filter_key_is_checked(tmp_path):
    """[reference] base_rate_filter_hz: read, ≥ 0; at 0 (default) the world hash is unchanged."""
    world = load_scenario("world")
    path = edited_toml("world", {}, tmp_path / "w.toml",
                       added={"reference.base_rate_filter_hz": 1.0})
    assert load_scenario(path).reference.base_rate_filter_hz == 1.0
    edited_toml("world", {}, path, added={"reference.base_rate_filter_hz": -1})
    with pytest.raises(ConfigError, match="base_rate_filter_hz"):
        load_scenario(path)
    filtered = dataclasses.replace(world, reference=dataclasses.replace(
        world.reference, base_rate_filter_hz=1.0))
    assert scenario_hash(filtered) != scenario_hash(world)
    assert scenario_hash(dataclasses.replace(world, reference=dataclasses.replace(
        world.reference, base_rate_filter_hz=0.0))) == scenario_hash(world)


def test_new_keys_leave_old_scenarios_hashes():
    """Scenarios that do not use the world frame, a pose sensor or coupling hash as before
    (their shipped weights stay valid)."""
    sc = load_scenario("standard")
    assert scenario_hash(sc) == scenario_hash(dataclasses.replace(sc, pose_sensor=None))
    assert scenario_hash(load_scenario("world")) != scenario_hash(sc)


def test_two_way_coupling_moves_the_drone():
    """With coupling the drone leaves its commanded sway (the arm pushes it) and the wrist
    still tracks in the world."""
    arm = load_arm()
    sc = _short("world", two_way_coupling=True)
    sc = dataclasses.replace(sc, reference=dataclasses.replace(sc.reference, duration_s=0.5))
    r = run_scenario(sc, "mpc+rbf+dob", SEED, compensator=load_compensator("standard", arm))

    commanded = make_base_motion(sc, SEED).at_many(r.log.t_s).q
    assert np.max(np.abs(r.base_poses[:, :3] - commanded[:, :3])) > 1e-4
    assert r.metrics["constraint_violations"] == 0
