"""Reading a run result for display."""

from __future__ import annotations

import dataclasses

import numpy as np

from ama_pin.model.kinematics import wrist_position
from ama_pin.model.robot import load_arm
from ama_pin.viz.run_view import control_points_of, run_view


def test_missing_wrist_trace_is_filled_by_pinocchio_fk(synthetic_result):
    """A log without wrist positions (hardware: NaN) gets them from the joint angles (FK)."""
    log = dataclasses.replace(synthetic_result.log,
                              wrist_true_m=np.full_like(synthetic_result.log.wrist_true_m, np.nan))
    view = run_view(dataclasses.replace(synthetic_result, log=log))
    arm = load_arm()
    for k in (0, 77, len(view) - 1):
        np.testing.assert_allclose(view.wrist_m[k], wrist_position(arm, log.q_true_rad[k]),
                                   atol=1e-12)


def test_branch_labels_and_sample_lookup(synthetic_result):
    """The actual branch labels follow sign γ / sign β·γ; sample_at picks the last sample ≤ t."""
    view = run_view(synthetic_result)
    g = load_arm().geometry
    q = synthetic_result.log.q_true_rad
    beta = g.d4 * np.cos(q[:, 2]) + g.a3 * np.sin(q[:, 2])
    gamma = (g.a2 * np.cos(q[:, 1]) + g.a3 * np.cos(q[:, 1] + q[:, 2])
             - g.d4 * np.sin(q[:, 1] + q[:, 2]))
    expected = [("R" if gm > 0 else "L") + ("D" if b * gm > 0 else "U")
                for b, gm in zip(beta, gamma)]
    assert list(view.branch_actual) == expected
    assert view.branch == synthetic_result.reference.branch
    assert view.sample_at(0.0) == 0 and view.sample_at(0.015) == 1
    assert view.sample_at(1e9) == len(view) - 1


def test_control_points_found_on_the_scenario(synthetic_result):
    """The scenario's reference.control_points_m are found; a scenario without them gives None."""
    np.testing.assert_array_equal(control_points_of(synthetic_result.scenario),
                                  synthetic_result.scenario.reference.control_points_m)
    assert control_points_of(object()) is None


def test_run_without_steps_is_refused_with_its_reason(synthetic_result):
    """A log with no samples cannot be shown: the error says so and gives the stop reason."""
    import pytest

    log = synthetic_result.log
    empty = dataclasses.replace(log, **{f.name: getattr(log, f.name)[:0]
                                        for f in dataclasses.fields(log)
                                        if isinstance(getattr(log, f.name), np.ndarray)},
                                status="stopped", reason="motor 2 silent")
    with pytest.raises(ValueError, match="motor 2 silent"):
        run_view(dataclasses.replace(synthetic_result, log=empty))
