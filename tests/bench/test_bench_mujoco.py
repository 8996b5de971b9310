"""The MuJoCo section of ``ama bench``: it times the plants it names, and nothing else differs."""

import dataclasses

import numpy as np
import pytest

from ama_pin.bench.mujoco import LeanPythonPlant, bench_scenarios, benchmark_mujoco
from ama_pin.cli.bench import DEFAULT_SECTIONS, _sections
from ama_pin.experiment.scenario import load_scenario
from ama_pin.model.robot import load_arm
from ama_pin.sim.plant import Plant


def test_lean_plant_runs_python_and_integrates_as_the_compiled_one():
    """The denominator is the Python RK4 (never the compiled stages), and it integrates what the
    default plant integrates: 0.2 s under a torque profile, equal to 1e-9 rad."""
    arm = load_arm()
    lean, default = LeanPythonPlant(arm, 0.3, 1.15), Plant(arm, 0.3, 1.15)
    assert lean.rk4 == "python"
    q0 = np.array([0.3, -0.6, 0.4])
    for plant in (lean, default):
        plant.reset(q0)
    hold = default.holding_torque(q0)
    for k in range(20):
        tau = hold + 0.5 * np.sin(0.3 * k + np.arange(3))
        for plant in (lean, default):
            plant.advance(tau, 0.01)
    np.testing.assert_allclose(lean.state()[0], default.state()[0], atol=1e-9)


def test_the_four_plants_differ_only_in_their_engine_and_drone():
    """MuJoCo runs standard with its engine changed; the flown drone also drops the sway and
    flies in real-world's gusts; the path, controller and disturbances are standard's."""
    std = load_scenario("standard")
    cases = bench_scenarios()
    assert set(cases) == {"pinocchio_compiled", "pinocchio_lean", "mujoco", "mujoco_flown"}
    assert cases["pinocchio_compiled"] == (std, None)
    assert cases["pinocchio_lean"] == (std, LeanPythonPlant)
    muj, flown = cases["mujoco"][0], cases["mujoco_flown"][0]
    assert muj == dataclasses.replace(std, plant=dataclasses.replace(std.plant, engine="mujoco"))
    assert flown.drone.flown and flown.drone.gusts.sigma_m_s > 0 and flown.sway == ()
    assert flown == dataclasses.replace(muj, sway=(), drone=flown.drone)


def test_bench_selects_the_section():
    """``ama bench`` runs the section by default and ``--only mujoco`` selects it."""
    assert "mujoco" in DEFAULT_SECTIONS and _sections("mujoco") == ["mujoco"]


@pytest.mark.slow  # ten 5 s runs (~10 s on 2 cores)
def test_benchmark_reports_medians_and_ratios_of_the_same_runs():
    """One round: each plant's medians are its one run, the ratios are their quotients, both
    Pinocchio plants give the same RMS, MuJoCo within 20 % of it."""
    r = benchmark_mujoco(repeats=1)
    ratio = r["ratios"]["mujoco_over_pinocchio_lean"]["wall_s"]
    assert ratio == pytest.approx(r["mujoco"]["wall_s"] / r["pinocchio_lean"]["wall_s"])
    assert r["verdict"]["mujoco_over_lean_run_wall"]["met"] == (ratio <= 1.5)
    lean = r["pinocchio_lean"]["rms_cartesian_mm"]
    assert lean == r["pinocchio_compiled"]["rms_cartesian_mm"]
    assert r["mujoco"]["rms_cartesian_mm"][0] == pytest.approx(lean[0], rel=0.2)
    assert (r["pinocchio_lean"]["rk4"], r["mujoco"]["engine"]) == ("python", "mujoco")
