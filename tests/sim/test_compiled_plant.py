"""The compiled plant against Pinocchio's Python bindings and the Python plant (its oracle).

Skipped where the extension is not built, except with AMA_REQUIRE_COMPILED_PLANT=1 (CI), where
that is a failure."""

import os

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from ama_pin.core.resources import builtin_scenarios
from ama_pin.experiment.setup import make_plant
from ama_pin.experiment.scenario import load_scenario
from ama_pin.experiment.setup import scenario_arm
from ama_pin.sim import compiled_plant
from ama_pin.sim.flown_drone import FlownDroneSpec
from ama_pin.sim.plant import Plant, ReferencePlant

Q = np.array([0.3, -0.5, 0.8])
DQ = np.array([0.5, -0.2, 1.0])
TAU = np.array([0.3, -1.0, 2.0])


@pytest.fixture(scope="module")
def module():
    try:
        from ama_pin.sim import _plant_rk4
    except ImportError as exc:
        if os.environ.get("AMA_REQUIRE_COMPILED_PLANT") == "1":
            pytest.fail(f"the compiled plant is not built: {exc}")
        pytest.skip(f"the compiled plant is not built: {exc}")
    return _plant_rk4


def _scenario_plant(name, **kw):
    """The scenario's plant on Pinocchio's engine (a MuJoCo scenario's arm, payload, friction and
    disturbances, integrated by the plant under test)."""
    scenario = load_scenario(name)
    scenario = replace(scenario, plant=replace(scenario.plant, engine="pinocchio"),
                       drone=FlownDroneSpec())  # a flown drone is MuJoCo's alone
    plant = make_plant(scenario, 0, scenario_arm(scenario))
    return scenario, plant


@pytest.mark.parametrize("name", builtin_scenarios())
def test_rebuilt_model_has_pinocchios_dynamics(module, name):
    """The model the extension rebuilds from the arrays gives Pinocchio's (Python bindings')
    RNEA and CRBA at random floating states, to round-off."""
    _, plant = _scenario_plant(name)
    model, data = plant.model, plant.model.createData()
    stages = compiled_plant.CompiledStages(module, compiled_plant.model_arrays(model), plant.n)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
        v, a = rng.normal(size=model.nv), rng.normal(size=model.nv)
        tau, m = stages.dynamics(q, v, a)
        m_ref = pin.crba(model, data, q)
        m_ref = np.triu(m_ref) + np.triu(m_ref, 1).T
        np.testing.assert_allclose(tau, pin.rnea(model, data, q, v, a), rtol=1e-13, atol=1e-12)
        np.testing.assert_allclose(m, m_ref, rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("name", builtin_scenarios())
def test_compiled_plant_equals_the_python_plants_on_the_built_in_scenarios(module, name):
    """Each built-in scenario's plant (its payload, link scale, friction, wind, drone sway) over
    2 s of a varying torque, one control period per call: the compiled stages, the lean Python
    RK4 and the reference plant reach the same states to round-off."""
    scenario, compiled = _scenario_plant(name)
    lean = make_plant(scenario, 0, scenario_arm(scenario))
    lean._rk4 = "python"
    ref = make_plant(scenario, 0, scenario_arm(scenario))
    ref.__class__ = ReferencePlant
    assert compiled.rk4 == "compiled" and lean.rk4 == "python"
    dt = scenario.control_period_s
    for p in (compiled, lean, ref):
        p.reset(Q, DQ)
        for k in range(int(round(2.0 / dt))):
            p.advance(TAU * np.cos(0.05 * k), dt)
    (qc, vc), (ql, vl), (qr, vr) = compiled.state(), lean.state(), ref.state()
    assert np.linalg.norm(qc - Q) > 0.1                       # it moved
    for q, v in ((ql, vl), (qr, vr)):
        np.testing.assert_allclose(qc, q, rtol=0, atol=1e-11)
        np.testing.assert_allclose(vc, v, rtol=0, atol=1e-10)
    np.testing.assert_allclose(compiled.base_pose(), ref.base_pose(), rtol=0, atol=1e-12)
    assert compiled.t_s == pytest.approx(ref.t_s, abs=1e-12)


def test_compiled_plant_takes_periods_that_are_not_whole_steps(module, arm_plant_args):
    """7.5 ms periods (7.5 RK4 steps of 1 ms → 8 steps of 0.9375 ms) and a restart: the compiled
    plant's states are the reference plant's."""
    plants = [cls(*arm_plant_args) for cls in (Plant, ReferencePlant)]
    assert plants[0].rk4 == "compiled"
    for p in plants:
        for run in range(2):
            p.reset(Q, DQ)
            for k in range(120):
                p.advance(TAU * np.sin(0.07 * k), 0.0075)
    (q1, v1), (q2, v2) = plants[0].state(), plants[1].state()
    np.testing.assert_allclose(q1, q2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v1, v2, rtol=0, atol=1e-11)


@pytest.fixture
def arm_plant_args():
    from ama_pin.model.robot import load_arm
    from ama_pin.sim.base_motion import SwayComponent, SwayingBase
    from ama_pin.sim.disturbance import JointFriction, SinusoidalTorques
    base = SwayingBase((SwayComponent("roll", 0.05, 0.6, 0.3), SwayComponent("y", 0.02, 0.4, 1.0)))
    wind = SinusoidalTorques(np.array([0.2]), np.array([1.1]), np.array([[0.0, 1.0, 2.0]]))
    return (load_arm(), 0.3, 1.15, JointFriction(0.05, 0.1, 0.01), wind, base)


def test_without_the_extension_the_python_plant_runs_after_one_note(monkeypatch, capsys,
                                                                    arm_plant_args):
    """Where the extension cannot be imported, ``rk4="auto"`` integrates in Python (the same
    states as the reference plant) after a one-line note on stderr, given once per process;
    ``rk4="compiled"`` is an error."""
    monkeypatch.setattr(compiled_plant, "_EXTENSION", None)
    monkeypatch.setattr(compiled_plant, "_MISSING", "No module named 'ama_pin.sim._plant_rk4'")
    monkeypatch.setattr(compiled_plant, "_noted", False)
    plants = [Plant(*arm_plant_args), Plant(*arm_plant_args), ReferencePlant(*arm_plant_args)]
    for p in plants:
        p.reset(Q, DQ)
        p.advance(TAU, 0.05)
    assert plants[0].rk4 == plants[1].rk4 == "python"
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "compiled plant is not built" in err, err
    np.testing.assert_allclose(plants[0].state()[0], plants[2].state()[0], rtol=0, atol=1e-12)
    with pytest.raises(RuntimeError, match="rk4='compiled'"):
        Plant(*arm_plant_args, rk4="compiled").advance(TAU, 0.01)
    with pytest.raises(ValueError, match="rk4 must be one of"):
        Plant(*arm_plant_args, rk4="fast")


def test_state_arrays_are_written_in_place_or_refused(module, arm_plant_args):
    """The compiled RK4 writes q and q̇ into the arrays it is handed; one it could only convert
    (a strided view, float32) is refused with a TypeError, never integrated into a copy and lost."""
    plant = Plant(*arm_plant_args)
    plant.reset(Q, DQ)
    stages = plant._compiled()
    bq, bv, ba, wind = plant._stage_inputs(0.0, 10, 1e-3)
    args = (TAU, bq, bv, ba, wind, 1e-3, 10, 0.05, 0.1, 0.01)
    q, dq = Q.copy(), DQ.copy()
    stages.advance(q, dq, *args)
    plant.advance(TAU, 0.01)
    np.testing.assert_array_equal((q, dq), plant.state())
    strided = np.zeros(6)[::2]
    strided[:] = Q
    for bad_q in (strided, Q.astype(np.float32)):
        with pytest.raises(TypeError):
            stages.advance(bad_q, DQ.copy(), *args)
