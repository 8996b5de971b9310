"""The plain-MPC baseline ("mpc" with ``ControllerSettings.mpc_baseline``) on 1 s of the scenarios.

Bounds are from measured 1 s runs (first 101 samples of the scenario's reference, H4's plant and
backend) with the chosen defaults, seeds 0–2, plus ≈ 10 % margin; the test runs seed 3, which no
sweep or measurement used. Measured (docs/controllers.md, "Why plain MPC drifts under model
error"): standard — Cartesian RMS 307–334 mm, max |q2 − q2_ref| 1.16–1.20 rad; full-model —
Cartesian RMS 106–124 mm, max |q2 − q2_ref| 0.33–0.37 rad. The former defaults (Np = 60) give
330–359 mm / 1.33–1.38 rad and 145–173 mm / 0.51–0.59 rad on seeds 0–3: they fail the θ2 bound
of both and the RMS bound of full-model.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from ama_pin.control.factory import make_controller
from ama_pin.control.settings import ControllerSettings, MPCSettings, plain_mpc_settings
from ama_pin.loop import run_closed_loop
from ama_pin.metrics import compute_metrics
from ama_pin.model.robot import load_arm
from ama_pin.runner import controller_dynamics, controller_settings, make_reference, start_torque
from ama_pin.sim.factory import make_plant, make_sim_backend
from ama_pin.sim.scenario import load_scenario

SEED = 3          # not a sweep seed (10–12) nor a measured seed (0–2)
N_SAMPLES = 101   # 1 s at 10 ms


def _short_run(name: str):
    """1 s of scenario ``name`` with the plain MPC and the default settings: (metrics, |e_q|)."""
    arm = load_arm()
    scenario = load_scenario(name)
    full = make_reference(scenario, arm)
    ref = replace(full, **{f: getattr(full, f)[:N_SAMPLES]
                           for f in ("t_s", "q_rad", "dq_rad_s", "ddq_rad_s2", "wrist_m")})
    plant = make_plant(scenario, SEED, arm)
    backend = make_sim_backend(scenario, plant, SEED)
    dynamics = controller_dynamics(scenario, arm)
    settings = controller_settings(scenario, arm)
    ctl = make_controller("mpc", dynamics, arm, settings)
    limits = settings.limits
    log = run_closed_loop(backend, ctl, ref, start_torque(scenario, plant, dynamics, ref.q_rad[0]),
                          np.full(3, limits.torque_limit_nm), np.full(3, limits.slew_limit_nm))
    return compute_metrics(ref, log), np.abs(log.q_true_rad - ref.q_rad).max(axis=0)


@pytest.mark.parametrize("name, rms_bound_m, q2_bound_rad", [
    ("standard", 0.37, 1.30),
    ("full-model", 0.14, 0.42),
])
def test_plain_mpc_holds_the_arm_within_the_measured_bound(name, rms_bound_m, q2_bound_rad):
    """1 s of the scenario: wrist RMS and the θ2 sag stay within the measured bound, limits hold."""
    metrics, err_q = _short_run(name)
    assert metrics["n_steps"] == N_SAMPLES and metrics["status"] == "completed"
    assert metrics["rms_cartesian_m"] <= rms_bound_m
    assert err_q[1] <= q2_bound_rad
    assert metrics["constraint_violations"] == 0 and metrics["qp_failures"] == 0


def test_baseline_settings_reach_only_the_plain_mpc():
    """mpc_baseline replaces Np, blocks, weights and filter of "mpc" only; dt, QP and limits stay."""
    base = ControllerSettings(mpc=replace(MPCSettings(), dt_s=0.02, max_iter=77))
    plain = plain_mpc_settings(base)
    assert plain.mpc.prediction_steps == base.mpc_baseline.prediction_steps
    assert plain.mpc.move_blocks == base.mpc_baseline.move_blocks
    assert (plain.mpc.dt_s, plain.mpc.max_iter) == (0.02, 77)
    assert plain.limits == base.limits and plain.compensator == base.compensator
    assert plain_mpc_settings(replace(base, mpc_baseline=None)) == replace(base, mpc_baseline=None)
    nominal = controller_dynamics(load_scenario("standard"), load_arm())
    ctl = make_controller("mpc", nominal, None, base)
    assert ctl.settings.mpc.prediction_steps == base.mpc_baseline.prediction_steps
    assert ctl.settings.mpc.dt_s == 0.02
