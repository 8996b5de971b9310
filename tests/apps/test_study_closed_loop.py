"""Closed-loop study jobs: scenario overrides, and seeded runs equal wherever they run."""

from __future__ import annotations

import numpy as np
import pytest

from apps import _study_closed_loop as cl

from ama_pin.core.errors import ConfigError
from ama_pin.experiment.scenario import load_scenario
from ama_pin.experiment.sweep import run_sweep


def test_overrides_and_scales_change_only_what_they_name():
    """Payload override and wind/sway/friction factors act on the loaded scenario's values."""
    base = load_scenario("standard")
    spec = cl.RunSpec(overrides=(("plant.payload_kg", 0.45),), wind_scale=2.0, sway_scale=0.0,
                      friction_scale=3.0)
    sc = cl.build_scenario(spec)
    assert sc.plant.payload_kg == 0.45
    assert sc.plant.link_mass_scale == base.plant.link_mass_scale
    assert [w.amplitude_nm for w in sc.wind] == [2 * w.amplitude_nm for w in base.wind]
    assert all(s.amplitude == 0.0 for s in sc.sway)
    assert sc.plant.friction.coulomb_nm == pytest.approx(3 * base.plant.friction.coulomb_nm)
    assert sc.reference == base.reference


def test_unknown_override_names_the_field():
    """An override of a field that does not exist is a ConfigError naming the path."""
    with pytest.raises(ConfigError, match="plant.payload_g"):
        cl.build_scenario(cl.RunSpec(overrides=(("plant.payload_g", 1.0),)))


def test_short_closed_loop_runs_equal_serially_and_in_processes():
    """Two 0.5-s seeded MPC runs give the same metrics serially and in 2 spawn processes (to
    round-off: SIMD sums depend on memory alignment, which differs between processes)."""
    specs = [cl.RunSpec("standard", "mpc", seed, (("reference.duration_s", 0.5),))
             for seed in (0, 1)]
    serial = run_sweep(cl.closed_loop_job, specs, workers=0, quiet=True)
    pooled = run_sweep(cl.closed_loop_job, specs, workers=2, quiet=True)
    assert all(r.ok for r in serial.records + pooled.records), [r.error for r in pooled.records]
    for a, b in zip(serial.records, pooled.records):
        ma, mb = a.result["metrics"], b.result["metrics"]
        assert ma.keys() == mb.keys()
        for key in ma:
            if isinstance(ma[key], str):
                assert ma[key] == mb[key]
            else:
                np.testing.assert_allclose(ma[key], mb[key], rtol=1e-9, atol=1e-12, err_msg=key)
        assert a.result["n_steps"] == 51
    m0, m1 = (r.result["metrics"]["rms_cartesian_m"] for r in serial.records)
    assert abs(m0 - m1) > 1e-6 * m0  # the seed matters (noise, wind and sway phases)


def test_the_study_runs_on_either_engine():
    """The model-accuracy study's --engine mujoco puts every closed-loop run's plant on MuJoCo
    (the scenario each spec builds says so); without it, the scenario's own engine."""
    from apps import _study_closed_loop as cl
    from apps import model_accuracy as ma
    spec = ma.run_spec(ma.parse_args(["--engine", "mujoco"]), "standard", "mpc+rbf", 3)
    assert cl.build_scenario(spec).plant.engine == "mujoco"
    plain = ma.run_spec(ma.parse_args([]), "standard", "mpc+rbf", 3)
    assert cl.build_scenario(plain).plant.engine == "pinocchio"
