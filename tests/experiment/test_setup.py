"""The run's reference (experiment.setup): a path the geometry alone rules out is refused before any IK
network is trained."""

from pathlib import Path

import numpy as np
import pytest

import ama_pin.experiment.setup as run_setup
from ama_pin.core.errors import UnreachableTarget
from ama_pin.model.robot import load_arm
from ama_pin.experiment.scenario import load_scenario
from tests.toml_edit import edited_toml

EXAMPLES = Path(__file__).resolve().parents[2] / "docs" / "examples"


def _path_through(tmp_path, point_m):
    """docs/examples/my_path.toml (its own arm) with its last control point at ``point_m``."""
    source = EXAMPLES / "my_path.toml"
    points = [list(p) for p in load_scenario(source).reference.control_points_m]
    points[-1] = [float(x) for x in point_m]
    return load_scenario(edited_toml(source, {"reference.control_points_m": points,
                                              "arm.description": str(EXAMPLES / "my_arm.toml")},
                                     tmp_path / "far.toml"))


@pytest.mark.parametrize("where", ["beyond the reach", "inside the shoulder cylinder"])
def test_unreachable_path_on_a_new_arm_is_refused_before_training(tmp_path, monkeypatch, where):
    """A path ending 5 cm beyond the stretched arm, or on the base axis (ρ < d3), on an arm with
    no IK networks: UnreachableTarget naming the workspace, and the IK networks never asked
    for (training would take tens of seconds)."""
    arm = load_arm(EXAMPLES / "my_arm.toml")
    geom = arm.geometry
    point = ([0.0, 0.0, -(geom.reach_max_m + 0.05)] if where == "beyond the reach"
             else [0.0, 0.0, -0.5 * (geom.reach_min_m + geom.reach_max_m)])
    assert np.linalg.norm(point) > geom.reach_max_m or np.hypot(*point[:2]) < geom.d3
    scenario = _path_through(tmp_path, point)
    asked = []
    monkeypatch.setattr(run_setup, "ik_networks", lambda *a, **k: asked.append(1))
    with pytest.raises(UnreachableTarget, match="outside the workspace|singular"):
        run_setup.make_reference(scenario, arm)
    assert asked == []


def test_a_reachable_path_goes_on_to_the_ik_networks(tmp_path, monkeypatch):
    """The example path itself passes the geometry and asks for the networks next."""
    arm = load_arm(EXAMPLES / "my_arm.toml")
    scenario = load_scenario(EXAMPLES / "my_path.toml")

    class Asked(Exception):
        pass

    def ask(*args, **kwargs):
        raise Asked

    monkeypatch.setattr(run_setup, "ik_networks", ask)
    with pytest.raises(Asked):
        run_setup.make_reference(scenario, arm)


def test_sim_backend_takes_the_ripple_and_the_drops_from_the_scenario(tmp_path):
    """[plant.actuator] ripple_* reach the actuator; [sensor] reply_drop reaches the backend,
    its draws on stream 5 of the seed: the count over a run is what default_rng([seed, 5])
    gives (one draw per step after the first reply)."""
    scenario = load_scenario(edited_toml("standard", {"wind": None, "sway": None},
                                         tmp_path / "s.toml", added={
        "plant.actuator.ripple_fraction": 0.02, "plant.actuator.ripple_periods_per_rev": 54,
        "sensor.reply_drop": 0.3}))
    plant = run_setup.make_plant(scenario, 4)
    backend = run_setup.make_sim_backend(scenario, plant, 4)
    assert (backend.actuator.ripple_fraction, backend.actuator.ripple_periods_per_rev) == \
        (0.02, 54)
    q0 = np.array([0.3, -0.5, 0.8])
    hold = plant.holding_torque(q0)
    backend.start(q0, hold)
    for _ in range(60):
        backend.step(hold)
    expected = int(np.sum(np.random.default_rng([4, 5]).random(60) < 0.3))
    assert backend.stats()["dropped_replies"] == expected


def test_the_reference_has_the_same_bits_whatever_threads_blas_was_given(monkeypatch):
    """The run's reference is planned with single-threaded BLAS whatever the caller's OpenBLAS
    runs with: planned while OpenBLAS may use two threads, it is bit-identical to the one
    planned single-threaded (with two threads the IK's matrix products sum in another order,
    so a run's last bits would depend on the host's thread setting)."""
    threads = pytest.importorskip("ama_pin.core.threads")
    pairs = threads._openblas_libraries()
    if not pairs:
        pytest.skip("no OpenBLAS found in this process")
    scenario = load_scenario("standard")
    arm = load_arm()

    def planned(n_threads):
        monkeypatch.setattr(run_setup, "_REFERENCES", {})
        with threads.limit_blas_threads(n_threads):
            if n_threads > 1 and max(get() for get, _ in pairs) < n_threads:
                pytest.skip("OpenBLAS cannot use two threads here")
            return run_setup.make_reference(scenario, arm)

    two, one = planned(2), planned(1)
    for name in ("q_rad", "dq_rad_s", "ddq_rad_s2", "wrist_m"):
        a, b = getattr(two, name), getattr(one, name)
        assert np.array_equal(a, b), f"{name}: max |Δ| {np.abs(a - b).max():.2e}"
