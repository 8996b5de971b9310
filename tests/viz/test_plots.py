"""The run figures: files written, the plotted data is the run's, axes carry units."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from ama_pin.viz import plots
from ama_pin.viz.run_view import run_view

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _lines(ax):
    return {line.get_label(): line for line in ax.get_lines()}


def test_write_run_figures_writes_the_five_pngs(synthetic_result, tmp_path):
    """Figs. 10, 11, 12, 13, 17 are written as non-uniform PNG images, nothing else is left."""
    import matplotlib.image

    paths = plots.write_run_figures(synthetic_result, tmp_path / "figs")
    assert [p.name for p in paths] == [f"{name}.png" for name in plots.FIGURES]
    for path in paths:
        assert path.read_bytes()[:8] == PNG_SIGNATURE
        assert matplotlib.image.imread(path).std() > 0.01
    assert sorted(p.name for p in (tmp_path / "figs").iterdir()) == sorted(p.name for p in paths)


def test_joint_figures_plot_reference_and_actual(synthetic_result):
    """Fig. 12/13 lines are the reference and actual joint angles/rates, ylabels in rad, rad/s."""
    view = run_view(synthetic_result)
    reference, log = synthetic_result.reference, synthetic_result.log
    for build, ref, act, unit in ((plots.fig12_joint_angles, reference.q_rad, log.q_true_rad,
                                   "[rad]"),
                                  (plots.fig13_joint_velocities, reference.dq_rad_s,
                                   log.dq_true_rad_s, "[rad/s]")):
        fig = build({"mpc": view})
        axes = fig.axes
        assert len(axes) == 3
        for i, ax in enumerate(axes):
            lines = _lines(ax)
            np.testing.assert_array_equal(lines["reference"].get_ydata(), ref[:, i])
            np.testing.assert_array_equal(lines["mpc"].get_ydata(), act[:, i])
            np.testing.assert_array_equal(lines["mpc"].get_xdata(), synthetic_result.log.t_s)
            assert ax.get_ylabel().endswith(unit)
        assert axes[-1].get_xlabel() == "time [s]"


def test_axis_figure_plots_wrist_coordinates(synthetic_result):
    """Fig. 17 shows x, y, z [m] of the reference and of the actual wrist centre, and the norm
    of their difference."""
    fig = plots.fig17_axis_tracking({"actual": run_view(synthetic_result)})
    assert len(fig.axes) == 4
    error = np.linalg.norm(synthetic_result.log.wrist_true_m - synthetic_result.reference.wrist_m,
                           axis=1)
    np.testing.assert_allclose(_lines(fig.axes[3])["actual"].get_ydata(),
                               np.maximum(error, plots.ERROR_FLOOR))
    assert fig.axes[3].get_ylabel() == "|error| [m]"
    for i, ax in enumerate(fig.axes[:3]):
        lines = _lines(ax)
        np.testing.assert_array_equal(lines["reference"].get_ydata(),
                                      synthetic_result.reference.wrist_m[:, i])
        np.testing.assert_array_equal(lines["actual"].get_ydata(),
                                      synthetic_result.log.wrist_true_m[:, i])
        assert ax.get_ylabel() == f"{'xyz'[i]} [m]"


def test_control_output_comparison_has_one_column_per_controller(synthetic_result):
    """Fig. 10 comparison: 3 joints × 2 controllers, sent torques plotted, ±10 N·m limits drawn."""
    views = {"mpc": run_view(synthetic_result), "mpc+rbf": run_view(synthetic_result)}
    fig = plots.fig10_control_outputs(views)
    assert len(fig.axes) == 6
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    assert titles == ["mpc", "mpc+rbf"]
    ax = fig.axes[2 * 1 + 0]  # joint 2, first controller (rows × cols, row-major)
    np.testing.assert_array_equal(_lines(ax)["sent"].get_ydata(),
                                  synthetic_result.log.tau_sent_nm[:, 1])
    limits = sorted(line.get_ydata()[0] for line in ax.get_lines() if line.get_linestyle() == ":")
    assert limits == [-10.0, 10.0]
    assert ax.get_ylabel().endswith("[N·m]")


def test_3d_figure_has_reference_trace_and_control_points(synthetic_result):
    """Fig. 11 draws the reference, the control points and the actual trace in 3-D [m]."""
    fig = plots.fig11_tracking_3d({"actual": run_view(synthetic_result)})
    ax = fig.axes[0]
    lines = _lines(ax)
    x, y, z = lines["control points"].get_data_3d()
    np.testing.assert_array_equal(np.stack([x, y, z], 1),
                                  synthetic_result.scenario.reference.control_points_m)
    x, y, z = lines["actual"].get_data_3d()
    np.testing.assert_array_equal(z, synthetic_result.log.wrist_true_m[:, 2])
    assert [ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()] == ["x [m]", "y [m]", "z [m]"]


def test_comparison_figures_written_and_empty_input_rejected(synthetic_result, tmp_path):
    """write_comparison_figures writes the five *_comparison.png; an empty dict is an error."""
    paths = plots.write_comparison_figures({"a": synthetic_result, "b": synthetic_result}, tmp_path)
    assert [p.name for p in paths] == [f"{name}_comparison.png" for name in plots.FIGURES]
    with pytest.raises(ValueError):
        plots.write_comparison_figures({}, tmp_path)


def test_stopped_run_is_plotted_up_to_its_last_step(synthetic_result, tmp_path):
    """A run stopped after 50 steps is drawn over those 50 samples (the reference is longer)."""
    log = synthetic_result.log
    short = dataclasses.replace(log, **{f.name: getattr(log, f.name)[:50]
                                        for f in dataclasses.fields(log)
                                        if isinstance(getattr(log, f.name), np.ndarray)},
                                status="stopped")
    result = dataclasses.replace(synthetic_result, log=short, base_poses=None)
    fig = plots.fig12_joint_angles({"actual": run_view(result)})
    assert len(_lines(fig.axes[0])["reference"].get_ydata()) == 50
    assert len(plots.write_run_figures(result, tmp_path)) == 5


def test_nan_in_the_log_leaves_gaps_not_a_crash(synthetic_result, tmp_path):
    """Joint angles, rates, torques and wrist NaN from step 30 on, drone pose NaN throughout
    (a diverged run on a backend without ground truth): the five figures are written and the
    joint-angle line carries the NaN (a gap) where the log does."""
    log = synthetic_result.log
    nan_after = {name: np.where(np.arange(len(log))[:, None] >= 30, np.nan, getattr(log, name))
                 for name in ("q_true_rad", "dq_true_rad_s", "tau_cmd_nm", "tau_sent_nm")}
    broken = dataclasses.replace(log, wrist_true_m=np.full_like(log.wrist_true_m, np.nan),
                                 **nan_after)
    result = dataclasses.replace(synthetic_result, log=broken,
                                 base_poses=np.full((len(log), 7), np.nan))
    assert len(plots.write_run_figures(result, tmp_path)) == 5
    fig = plots.fig12_joint_angles({"actual": run_view(result)})
    y = np.asarray(_lines(fig.axes[0])["actual"].get_ydata(), float)
    assert np.all(np.isfinite(y[:30])) and np.all(np.isnan(y[30:]))
