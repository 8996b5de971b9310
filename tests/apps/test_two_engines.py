"""The two-engine app: its ablation's "all" is exactly real-world, and its cells count the runs'
own verdicts."""

import pytest

from apps import two_engines as te
from ama_pin.experiment.scenario import load_scenario, scenario_hash


def test_all_ingredients_together_are_the_real_world_scenario():
    """standard on MuJoCo with every ingredient (the filtered Δq/T) hashes as real-world: the
    ablation's last row is the scenario itself; one ingredient less is not."""
    names = [n for n in te.INGREDIENTS if n != "Δq/T velocity"]
    assert scenario_hash(te.with_ingredients(names)) == scenario_hash(load_scenario("real-world"))
    for drop in names:
        fewer = [n for n in names if n != drop]
        assert scenario_hash(te.with_ingredients(fewer)) != scenario_hash(
            load_scenario("real-world"))


def test_real_world_on_the_pinocchio_plant_hovers_still():
    """The flown drone is MuJoCo's alone: on our plant the job runs real-world prescribed."""
    s = te.scenario_of({"scenario": "real-world", "engine": "pinocchio"})
    assert not s.drone.flown and s.plant.engine == "pinocchio" and s.sway == ()
    assert te.scenario_of({"scenario": "real-world", "engine": "mujoco"}).drone.flown


def test_cell_statistics_and_lost_runs():
    """mean / p95 / worst in mm; a run is lost by its own status, not by a threshold here."""
    runs = [{"rms_cartesian_m": x * 1e-3, "status": s}
            for x, s in ((1.0, "completed"), (3.0, "completed"), (80.0, "completed"),
                         (20.0, "lost"))]
    c = te.cell(runs)
    assert c["mean_mm"] == pytest.approx(26.0) and c["worst_mm"] == pytest.approx(80.0)
    assert c["lost"] == 1 and c["runs"] == 4
    assert te.parse_seeds("200-203") == [200, 201, 202, 203]
