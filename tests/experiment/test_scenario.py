"""Scenario files: the built-ins carry the documented numbers; bad input names the field."""

import dataclasses
import math

import numpy as np
import pytest

from ama_pin.core.errors import ConfigError
from ama_pin.experiment.setup import make_base_motion, make_plant, make_wind
from ama_pin.experiment.scenario import (builtin_scenarios, load_scenario, scenario_hash,
                                         training_scenario)
from ama_pin.core.resources import DEFAULT_DESCRIPTION
from tests.toml_edit import edited_toml


def test_standard_scenario_is_the_issue_definition():
    """The standard scenario carries exactly the documented numbers (docs/simulation.md)."""
    s = load_scenario("standard")
    assert s.reference.control_points_m == ((0.45, 0.20, -0.30), (0.60, 0.45, -0.10),
                                            (0.30, 0.55, -0.05), (0.20, 0.40, -0.40))
    assert (s.reference.duration_s, s.control_period_s, s.reference.branch) == (5.0, 0.01, "auto")
    assert (s.controller.model, s.controller.start_torque) == ("nominal", "holding")
    assert (s.plant.payload_kg, s.plant.link_mass_scale, s.plant.step_s) == (0.3, 1.15, 0.001)
    assert (s.plant.friction.viscous_nm_s_rad, s.plant.friction.coulomb_nm) == (0.05, 0.1)
    assert [(w.amplitude_nm, w.frequency_hz) for w in s.wind] == [(0.1, 0.5), (0.05, 1.3)]
    assert [(w.axis, w.frequency_hz) for w in s.sway] == [("roll", 0.6), ("pitch", 0.9), ("y", 0.4)]
    np.testing.assert_allclose([w.amplitude for w in s.sway], [math.radians(1.5), math.radians(1.0), 0.01])
    assert (s.noise.q_sigma_rad, s.noise.dq_sigma_rad_s) == (2e-4, 2e-3)


def test_full_model_and_stress_differ_only_where_the_issue_says():
    """full-model changes only the controllers' model; stress the wind, sway and start torque."""
    std, full, stress = (load_scenario(n) for n in ("standard", "full-model", "stress"))
    assert set(builtin_scenarios()) >= {"standard", "full-model", "stress"}
    assert full.controller.model == "full" and full.plant == std.plant and full.sway == std.sway
    assert stress.controller.start_torque == "nominal-gravity"
    assert [(w.amplitude_nm, w.frequency_hz) for w in stress.wind] == [(0.3, 0.7), (0.15, 1.9)]
    assert [s.frequency_hz for s in stress.sway] == [0.8, 1.1, 0.5]
    np.testing.assert_allclose([w.amplitude for w in stress.sway],
                               [math.radians(3.0), math.radians(2.0), 0.02])
    assert stress.plant == std.plant and stress.reference == std.reference


def test_scenarios_are_frozen_and_replaceable():
    """Scenarios are frozen; dataclasses.replace makes a variant with another hash."""
    s = load_scenario("standard")
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.name = "x"
    heavier = dataclasses.replace(s, plant=dataclasses.replace(s.plant, payload_kg=0.5))
    assert heavier.plant.payload_kg == 0.5 and s.plant.payload_kg == 0.3
    assert scenario_hash(heavier) != scenario_hash(s)
    assert scenario_hash(dataclasses.replace(s, name="other")) == scenario_hash(s)


def _write(tmp_path, edits=None, added=None):
    """A copy of the standard scenario with ``edits`` of its keys and ``added`` keys
    (:func:`tests.toml_edit.edited_toml`)."""
    return edited_toml("standard", edits, tmp_path / "edited.toml", added=added)


@pytest.mark.parametrize("edits, added, field", [
    ({"plant.payload_kg": -0.3}, {}, "plant.payload_kg"),
    ({"plant.link_mass_scale": 0}, {}, "plant.link_mass_scale"),
    ({"plant.friction.viscous_nm_s_rad": "a lot"}, {}, "plant.friction.viscous_nm_s_rad"),
    ({"reference.duration_s": 5.005}, {}, "reference.duration_s"),
    ({"reference.branch": "XX"}, {}, "reference.branch"),
    ({"sway.2.axis": "w"}, {}, "sway[2].axis"),
    ({"sway.0.amplitude_deg": None}, {"sway.0.amplitude_m": 1.5}, "sway[0].amplitude_deg"),
    ({"noise.q_sigma_rad": None}, {"noise.q_sigma": 2e-4}, "noise.q_sigma"),
    ({"plant.step_s": 0.02}, {}, "plant.step_s"),
    ({"controller.model": "exact"}, {}, "controller.model"),
    ({"wind.0.amplitude_nm": math.nan}, {}, "wind[0].amplitude_nm"),
    ({}, {"plant.input_delay_s": -0.01}, "plant.input_delay_s"),
    ({}, {"plant.torque_gain": 0.0}, "plant.torque_gain"),
    ({}, {"controller.online_learning": "no"}, "controller.online_learning"),
    ({}, {"reference.base_rate_filter_hz": 1.0}, "reference.base_rate_filter_hz"),
    ({}, {"plant.engine": "bullet"}, "plant.engine"),
    ({}, {"plant.description": "no_such_arm.toml"}, "plant.description"),
    ({}, {"plant.engine": "mujoco", "plant.two_way_coupling": True}, "plant.two_way_coupling"),
    ({}, {"plant.actuator.lag_s": -0.002}, "plant.actuator.lag_s"),
    ({}, {"plant.actuator.lag": 0.002}, "plant.actuator.lag"),
    ({}, {"plant.actuator.ripple_fraction": -0.05}, "plant.actuator.ripple_fraction"),
    ({}, {"plant.actuator.ripple_fraction": 0.05}, "plant.actuator.ripple_periods_per_rev"),
    ({}, {"plant.actuator.ripple_periods_per_rev": -9}, "plant.actuator.ripple_periods_per_rev"),
    ({}, {"sensor.reply_drop": -0.1}, "sensor.reply_drop"),
    ({}, {"sensor.reply_drop": 1.0}, "sensor.reply_drop"),
    ({}, {"sensor.velocity": "estimated"}, "sensor.velocity"),
    ({}, {"plant.friction.model": "stribeck", "plant.friction.static_nm": 0.05},
     "plant.friction.static_nm"),
    ({}, {"plant.friction.static_nm": 0.2}, "plant.friction.static_nm"),
    ({}, {"plant.friction.model": "lugre"}, "plant.friction.model"),
])
def test_bad_values_raise_config_error_naming_the_field(tmp_path, edits, added, field):
    """A bad or unknown value raises ConfigError whose field names it."""
    with pytest.raises(ConfigError) as err:
        load_scenario(_write(tmp_path, edits, added))
    assert err.value.field == field


def test_unknown_scenario_name_lists_the_builtins():
    """A name that is neither built in nor a file is a ConfigError listing the built-ins."""
    with pytest.raises(ConfigError, match="standard"):
        load_scenario("no-such-scenario")


def test_seed_sets_the_phases_and_only_the_phases():
    """Different seeds give different wind/sway phases with the same amplitudes; the same seed repeats."""
    s = load_scenario("standard")
    w0, w0b, w1 = make_wind(s, 0), make_wind(s, 0), make_wind(s, 1)
    np.testing.assert_array_equal(w0.phases_rad, w0b.phases_rad)
    assert not np.allclose(w0.phases_rad, w1.phases_rad)
    np.testing.assert_array_equal(w0.amplitudes_nm, w1.amplitudes_nm)
    t = np.linspace(0, 5, 2001)
    peak = max(np.max(np.abs(w1(ti))) for ti in t)
    assert 0.1 < peak <= 0.15 + 1e-12
    b0, b1 = make_base_motion(s, 0), make_base_motion(s, 1)
    assert [c.phase_rad for c in b0.components] != [c.phase_rad for c in b1.components]
    plant = make_plant(s, 0)
    assert plant.arm_model.inertias[3].mass > plant.arm.model.inertias[3].mass + 0.3


def test_margin_and_learning_keys_are_read_and_hashed_only_when_set(tmp_path):
    """input_delay_s, torque_gain, online_learning: read; at their defaults the hash is the one
    the shipped weights carry; any other value changes it."""
    base = load_scenario("standard")
    explicit = load_scenario(_write(tmp_path, added={"plant.input_delay_s": 0.0,
                                                     "plant.torque_gain": 1.0}))
    assert scenario_hash(explicit) == scenario_hash(base)
    delayed = load_scenario(_write(tmp_path, added={"plant.input_delay_s": 0.01,
                                                    "plant.torque_gain": 0.7}))
    assert (delayed.plant.input_delay_s, delayed.plant.torque_gain) == (0.01, 0.7)
    assert scenario_hash(delayed) != scenario_hash(base)
    frozen = dataclasses.replace(base, controller=dataclasses.replace(base.controller,
                                                                      online_learning=False))
    assert scenario_hash(frozen) != scenario_hash(base)


def test_online_learning_false_freezes_the_compensator_only():
    """online_learning = false: the online gain is 0; the observers' settings are untouched."""
    from ama_pin.model.robot import load_arm
    from ama_pin.experiment.setup import controller_settings

    base = load_scenario("standard")
    frozen = dataclasses.replace(base, controller=dataclasses.replace(base.controller,
                                                                      online_learning=False))
    on, off = controller_settings(base, load_arm()), controller_settings(frozen, load_arm())
    assert on.compensator.online_gain > 0 and off.compensator.online_gain == 0.0
    assert (off.dob, off.ofmpc) == (on.dob, on.ofmpc)


def test_a_scenario_names_its_arm_relative_to_its_file(tmp_path):
    """[arm] description is resolved against the scenario's folder; a missing file or an
    unknown key in [arm] is a ConfigError naming the field."""
    (tmp_path / "arms").mkdir()
    (tmp_path / "arms" / "mine.toml").write_text(DEFAULT_DESCRIPTION.read_text())
    path = tmp_path / "s.toml"
    edited_toml("standard", {}, path, added={"arm.description": "arms/mine.toml"})
    assert load_scenario(path).arm_description == str((tmp_path / "arms" / "mine.toml").resolve())
    edited_toml("standard", {}, path, added={"arm.description": "arms/missing.toml"})
    with pytest.raises(ConfigError, match="arm.description"):
        load_scenario(path)
    edited_toml("standard", {}, path, added={"arm.description": "arms/mine.toml", "arm.mass": 1})
    with pytest.raises(ConfigError, match="arm.mass"):
        load_scenario(path)


def _heavier_arm_file(tmp_path):
    """A description with a heavier forearm tube (0.15 → 0.40 kg), written beside the test."""
    return edited_toml(DEFAULT_DESCRIPTION, {"bodies.forearm_tube.mass_kg": 0.40},
                       tmp_path / "heavier.toml")


def _scenario_with_model(tmp_path, value: str):
    return edited_toml("standard", {"controller.model": value}, tmp_path / "scenario.toml")


def test_model_as_a_path_is_the_identified_description_of_that_file(tmp_path):
    """`[controller] model = "FILE.toml"` (relative to the scenario), `with_controller_model`
    and `assemble(model=…)`: the controllers' gravity is Pinocchio's of that file's arm (a
    heavier forearm: 0.25 kg more than the package's arm at the elbow's lever), not the
    description's; a name keeps its meaning."""
    import pinocchio as pin

    from ama_pin.experiment.assemble import assemble
    from ama_pin.experiment.scenario import with_controller_model
    from ama_pin.experiment.setup import controller_dynamics
    from ama_pin.model.robot import load_arm

    heavier = _heavier_arm_file(tmp_path)
    q = np.array([0.3, -0.8, 1.1])
    truth = pin.computeGeneralizedGravity(load_arm(heavier).model,
                                          load_arm(heavier).model.createData(), q)
    default = load_arm()
    base = pin.computeGeneralizedGravity(default.model, default.model.createData(), q)
    assert np.abs(truth - base).max() > 0.1  # the two arms differ where the test looks
    from_file = load_scenario(_scenario_with_model(tmp_path, "heavier.toml"))
    assert from_file.controller.model == "identified"
    np.testing.assert_allclose(controller_dynamics(from_file, default).gravity(q), truth,
                               atol=1e-10)
    overridden = with_controller_model(load_scenario("standard"), str(heavier))
    np.testing.assert_allclose(controller_dynamics(overridden, default).gravity(q), truth,
                               atol=1e-10)
    setup = assemble(load_scenario("standard"), "pid", 0, model=str(heavier), train=False)
    np.testing.assert_allclose(setup.dynamics.gravity(q), truth, atol=1e-10)
    full = with_controller_model(load_scenario("standard"), "full")
    np.testing.assert_allclose(controller_dynamics(full, default).gravity(q), base, atol=1e-10)


@pytest.mark.parametrize("value, needle", [("bogus", "FILE.toml"), ("missing.toml", "no such file"),
                                           ("arm.yaml", "FILE.toml")])
def test_model_choice_refuses_what_is_neither_a_name_nor_a_description(tmp_path, value, needle):
    """A model that is no name and no existing .toml file: ConfigError naming the field, in the
    scenario file and as the command-line choice."""
    from ama_pin.experiment.scenario import with_controller_model

    with pytest.raises(ConfigError) as info:
        load_scenario(_scenario_with_model(tmp_path, value))
    assert info.value.field == "controller.model" and needle in info.value.message
    with pytest.raises(ConfigError) as info:
        with_controller_model(load_scenario("standard"), value)
    assert info.value.field == "model" and needle in info.value.message


def test_plant_engine_and_true_arm_are_read_and_hashed_as_documented(tmp_path):
    """engine is evaluation only (not in the compensator's training view, absent from the hash at
    its default); a true arm is resolved beside the file and hashed by its content."""
    base = load_scenario("standard")
    mj = load_scenario(_write(tmp_path, added={"plant.engine": "mujoco"}))
    assert (base.plant.engine, mj.plant.engine) == ("pinocchio", "mujoco")
    assert scenario_hash(training_scenario(mj)) == scenario_hash(base)
    (tmp_path / "arms").mkdir()
    (tmp_path / "arms" / "true.toml").write_text(DEFAULT_DESCRIPTION.read_text())
    true = load_scenario(_write(tmp_path, added={"plant.description": "arms/true.toml"}))
    assert true.plant.description == str(tmp_path / "arms" / "true.toml")
    moved = tmp_path / "elsewhere"
    moved.mkdir()
    (moved / "true.toml").write_text(DEFAULT_DESCRIPTION.read_text())
    assert scenario_hash(true) == scenario_hash(dataclasses.replace(
        true, plant=dataclasses.replace(true.plant, description=str(moved / "true.toml"))))
    assert scenario_hash(true) != scenario_hash(base)


def test_velocity_and_lag_keys_are_read_and_hashed_only_when_set(tmp_path):
    """[sensor] velocity and [plant.actuator] lag_s read as written; at their defaults the hash
    is unchanged (shipped weights stay valid); the lag is evaluation only, the velocity not."""
    base = load_scenario("standard")
    s = load_scenario(_write(tmp_path, added={"plant.actuator.lag_s": 0.002,
                                              "sensor.velocity": "difference"}))
    assert (s.plant.actuator_lag_s, s.sensor.velocity) == (0.002, "difference")
    assert scenario_hash(s) != scenario_hash(base)
    assert scenario_hash(dataclasses.replace(s, sensor=base.sensor, plant=base.plant)) == \
        scenario_hash(base)
    assert training_scenario(s).plant.actuator_lag_s == 0.0
    assert training_scenario(s).sensor.velocity == "difference"
    hw = load_scenario("hardware")
    assert hw.sensor.velocity == "measured"


def test_ripple_and_reply_drop_are_read_evaluation_only_and_hashed_only_when_set(tmp_path):
    """[plant.actuator] ripple_* and [sensor] reply_drop read as written; at their defaults the
    hash is unchanged (also with a non-default sensor); the training scenario drops them."""
    base = load_scenario("standard")
    s = load_scenario(_write(tmp_path, added={"plant.actuator.ripple_fraction": 0.03,
                                              "plant.actuator.ripple_periods_per_rev": 72,
                                              "sensor.reply_drop": 0.01}))
    assert (s.plant.actuator_ripple_fraction, s.plant.actuator_ripple_periods_per_rev,
            s.sensor.reply_drop) == (0.03, 72, 0.01)
    assert scenario_hash(s) != scenario_hash(base)
    trained = training_scenario(s)
    assert (trained.plant, trained.sensor) == (training_scenario(base).plant, base.sensor)
    diff = dataclasses.replace(base.sensor, velocity="difference")
    assert scenario_hash(dataclasses.replace(base, sensor=diff)) == scenario_hash(
        dataclasses.replace(base, sensor=dataclasses.replace(diff, reply_drop=0.0)))
    assert scenario_hash(dataclasses.replace(base, sensor=diff)) != scenario_hash(
        dataclasses.replace(base, sensor=dataclasses.replace(diff, reply_drop=0.01)))


def test_real_world_is_standard_plus_what_a_real_arm_adds():
    """real-world: standard's path, model and model error, on MuJoCo, with a true arm heavier
    only in its forearm tube and elbow motor, Stribeck friction, a 2 ms current loop, Δq/T
    velocity through the Kalman filter, a flown drone in gusts (no sway) and a 100 Hz / 10 ms /
    1 mm pose sensor (docs/simulation.md)."""
    std, rw = load_scenario("standard"), load_scenario("real-world")
    assert rw.reference == std.reference
    assert rw.controller == dataclasses.replace(std.controller, state_estimator="kalman")
    assert (rw.plant.engine, rw.plant.actuator_lag_s, rw.sensor.velocity) == ("mujoco", 0.002,
                                                                              "difference")
    assert (rw.plant.payload_kg, rw.plant.link_mass_scale) == (std.plant.payload_kg,
                                                               std.plant.link_mass_scale)
    f = rw.plant.friction
    assert (f.model, f.coulomb_nm, f.static_nm, f.viscous_nm_s_rad) == ("stribeck", 0.1, 0.15, 0.05)
    assert rw.sway == () and rw.drone.flown and rw.drone.gusts.sigma_m_s == 0.75
    p = rw.pose_sensor
    assert (p.rate_hz, p.latency_s, p.position_sigma_m) == (100.0, 0.01, 0.001)
    from ama_pin.model.description import load_arm_description
    true, nominal = load_arm_description(rw.plant.description), load_arm_description(
        DEFAULT_DESCRIPTION)
    changed = {b.name: (b.mass_kg, c.mass_kg) for b, c in zip(true.bodies, nominal.bodies)
               if b.mass_kg != c.mass_kg or repr(b) .replace(str(b.mass_kg), "")
               != repr(c).replace(str(c.mass_kg), "")}
    assert changed == {"forearm_tube": (0.25, 0.15), "motor3": (0.40, 0.30)}
    assert true.rows == nominal.rows
