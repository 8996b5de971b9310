"""The paper's run figures as PNG (matplotlib, Agg canvas; no pyplot, no display needed).

One run (:func:`write_run_figures`) or several controllers on the same scenario
(:func:`write_comparison_figures`):

- Fig. 10 ``fig10_control_outputs``: joint torques sent (and commanded) with the ±u_max limits,
  one row per joint, one column per controller (the paper's layout);
- Fig. 11 ``fig11_tracking_3d``: the wrist centre in 3-D, reference vs actual;
- Fig. 12 ``fig12_joint_angles``: θ1…θ3, reference vs actual;
- Fig. 13 ``fig13_joint_velocities``: θ̇1…θ̇3, reference vs actual;
- Fig. 17 ``fig17_axis_tracking``: x, y, z of the wrist centre, reference vs actual.

Wrist coordinates are in the arm base frame (the frame the controller tracks in).
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from ama_pin.core.io import write_bytes_atomic
from ama_pin.viz.run_view import RunView, run_view

WORLD_FIGURE = "fig18_world_tracking"
"""Written beside :data:`FIGURES` when the runs have the wrist's world truth (simulation)."""
FIGURES = ("fig10_control_outputs", "fig11_tracking_3d", "fig12_joint_angles",
           "fig13_joint_velocities", "fig17_axis_tracking")
JOINTS = ("θ1", "θ2", "θ3")
AXES = ("x", "y", "z")
REFERENCE_STYLE = {"color": "black", "linestyle": "--", "linewidth": 1.2, "label": "reference",
                   "zorder": 3}  # dashed on top: the runs show through
DPI = 120
ERROR_FLOOR = 1e-6  # errors below this are drawn at it on the log-scale error rows


def _figure(rows: int, cols: int = 1, height_in: float = 2.2, width_in: float = 7.0, **kw):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in * (1 if cols == 1 else 0.62 * cols), height_in * rows),
                 constrained_layout=True)
    return fig, fig.subplots(rows, cols, squeeze=False, sharex=True, **kw)


def _save(fig, path: Path) -> Path:
    """Save a figure as PNG atomically."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=DPI)
    return write_bytes_atomic(path, buffer.getvalue())


def _title(views: Mapping[str, RunView], what: str) -> str:
    first = next(iter(views.values()))
    scenario = first.name.split(" · ")[0]
    return f"{what} — {scenario}, branch {first.branch}"


def _padded_range(values: np.ndarray, min_span: float = 0.5) -> tuple[float, float]:
    """(low, high) of the finite ``values`` widened by 10 % and to at least ``min_span``
    (around 0 when none is finite: a log of NaN draws empty axes, not an error)."""
    finite = np.asarray(values, float)
    finite = finite[np.isfinite(finite)]
    low, high = (float(np.min(finite)), float(np.max(finite))) if finite.size else (0.0, 0.0)
    mid, half = 0.5 * (low + high), max(0.55 * (high - low), 0.5 * min_span)
    return mid - half, mid + half


def _fmt(values: np.ndarray) -> str:
    values = np.unique(np.asarray(values, float))
    return f"{values[0]:g}" if len(values) == 1 else "/".join(f"{x:g}" for x in values)


def fig10_control_outputs(views: Mapping[str, RunView]):
    """Torques per joint (rows) and controller (columns), with the ±u_max limits."""
    fig, axes = _figure(3, len(views))
    for col, (label, v) in enumerate(views.items()):
        for i in range(3):
            ax = axes[i, col]
            ax.plot(v.t_s, v.tau_cmd_nm[:, i], color="0.6", linewidth=0.8, label="commanded")
            ax.plot(v.t_s, v.tau_sent_nm[:, i], color="C0", linewidth=1.2, label="sent")
            for sign in (-1, 1):
                ax.axhline(sign * v.torque_limit_nm[i], color="C3", linestyle=":", linewidth=0.8)
            ax.set_ylim(*_padded_range(np.concatenate([v.tau_cmd_nm[:, i], v.tau_sent_nm[:, i]])))
            ax.set_ylabel(f"u{i + 1} ({JOINTS[i]}) [N·m]")
            ax.grid(alpha=0.3)
            if i == 0:
                ax.set_title(label)
        axes[-1, col].set_xlabel("time [s]")
    axes[0, 0].legend(loc="best", fontsize="small")
    u_max = next(iter(views.values())).torque_limit_nm
    fig.suptitle(_title(views, f"Fig. 10 control outputs (|u| ≤ {_fmt(u_max)} N·m, "
                               "dotted when in view)"))
    return fig


def _time_series(views: Mapping[str, RunView], ref_of, act_of, names, unit: str, what: str,
                 error_row: bool = False):
    """One row per component (reference vs each run); with ``error_row`` a last row with the
    norm of the error of each run (log scale)."""
    fig, axes = _figure(len(names) + int(error_row))
    first = next(iter(views.values()))
    for i, name in enumerate(names):
        ax = axes[i, 0]
        ax.plot(first.t_s, ref_of(first)[:, i], **REFERENCE_STYLE)
        for j, (label, v) in enumerate(views.items()):
            ax.plot(v.t_s, act_of(v)[:, i], color=f"C{j}", linewidth=1.2, label=label)
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(alpha=0.3)
    if error_row:
        ax = axes[-1, 0]
        for j, (label, v) in enumerate(views.items()):
            error = np.linalg.norm(act_of(v) - ref_of(v), axis=1)
            ax.semilogy(v.t_s, np.maximum(error, ERROR_FLOOR), color=f"C{j}", linewidth=1.2,
                        label=label)
        ax.set_ylabel(f"|error| [{unit}]")
        ax.grid(alpha=0.3, which="both")
    axes[0, 0].legend(loc="best", fontsize="small")
    axes[-1, 0].set_xlabel("time [s]")
    fig.suptitle(_title(views, what))
    return fig


def fig11_tracking_3d(views: Mapping[str, RunView]):
    """The wrist centre in 3-D: reference, its control points, and each run's trace."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.5, 5.5), constrained_layout=True)
    ax = fig.add_subplot(projection="3d")
    first = next(iter(views.values()))
    ref = first.wrist_ref_m
    ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], **REFERENCE_STYLE)
    if first.control_points_m is not None:
        cp = first.control_points_m
        ax.plot(cp[:, 0], cp[:, 1], cp[:, 2], "o:", color="C2", markersize=4,
                linewidth=0.8, label="control points")
    for j, (label, v) in enumerate(views.items()):
        ax.plot(v.wrist_m[:, 0], v.wrist_m[:, 1], v.wrist_m[:, 2], color=f"C{j}",
                linewidth=1.2, label=label)
    ax.scatter(*ref[0], color="black", marker="^", label="start")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]", labelpad=10)
    ax.legend(loc="best", fontsize="small")
    ax.set_title(_title(views, "Fig. 11 wrist-centre tracking (arm base frame)"))
    return fig


def fig12_joint_angles(views: Mapping[str, RunView]):
    """θ1…θ3 [rad], reference vs each run."""
    return _time_series(views, lambda v: v.q_ref_rad, lambda v: v.q_rad, JOINTS, "rad",
                        "Fig. 12 joint angles")


def fig13_joint_velocities(views: Mapping[str, RunView]):
    """θ̇1…θ̇3 [rad/s], reference vs each run."""
    return _time_series(views, lambda v: v.dq_ref_rad_s, lambda v: v.dq_rad_s,
                        tuple(f"d{j}/dt" for j in JOINTS), "rad/s", "Fig. 13 joint velocities")


def fig17_axis_tracking(views: Mapping[str, RunView]):
    """x, y, z of the wrist centre [m] in the arm base frame, reference vs each run, and the
    Cartesian error norm of each run (a fourth row, log scale: not in the paper)."""
    return _time_series(views, lambda v: v.wrist_ref_m, lambda v: v.wrist_m, AXES, "m",
                        "Fig. 17 wrist-centre tracking per axis (arm base frame)", error_row=True)


def fig18_world_tracking(views: Mapping[str, RunView]):
    """x, y, z of the wrist centre [m] in the world, the world-fixed path vs each run, and the
    error norm in the world beside the one in the arm base frame (dashed). Not in the paper."""
    fig = _time_series(views, lambda v: v.world_ref_m, lambda v: v.wrist_world_m, AXES, "m",
                       "wrist centre in the world (solid error: world; dashed: arm base frame)",
                       error_row=True)
    ax = fig.axes[-1]
    for j, (label, v) in enumerate(views.items()):
        error = np.linalg.norm(v.wrist_m - v.wrist_ref_m, axis=1)
        ax.semilogy(v.t_s, np.maximum(error, ERROR_FLOOR), color=f"C{j}", linewidth=1.0,
                    linestyle="--", label=f"{label} (base frame)")
    return fig


def _builders():
    return dict(zip(FIGURES, (fig10_control_outputs, fig11_tracking_3d, fig12_joint_angles,
                              fig13_joint_velocities, fig17_axis_tracking)))


def _write(views: Mapping[str, RunView], out_dir: str | Path, suffix: str) -> list[Path]:
    out = Path(out_dir)
    paths = [_save(build(views), out / f"{name}{suffix}.png") for name, build in _builders().items()]
    if all(v.wrist_world_m is not None for v in views.values()):
        paths.append(_save(fig18_world_tracking(views), out / f"{WORLD_FIGURE}{suffix}.png"))
    return paths


def write_run_figures(result: Any, out_dir: str | Path) -> list[Path]:
    """Write Figs. 10, 11, 12, 13 and 17 of one run as PNG files in ``out_dir``.

    Args:
        result: a run result (see :mod:`ama_pin.viz.run_view`).
        out_dir: folder to write into (created if missing).

    Returns:
        The paths written, in the order of :data:`FIGURES`.
    """
    view = run_view(result)
    label = getattr(result, "controller", None) or "actual"
    return _write({str(label): view}, out_dir, "")


def write_comparison_figures(results: Mapping[str, Any], out_dir: str | Path) -> list[Path]:
    """Write Figs. 10–13 and 17 comparing several controllers on the same reference.

    Args:
        results: controller name → run result (all on the same scenario).
        out_dir: folder to write into (created if missing).

    Returns:
        The paths written (``<figure>_comparison.png``), in the order of :data:`FIGURES`.

    Raises:
        ValueError: ``results`` is empty.
    """
    if not results:
        raise ValueError("write_comparison_figures needs at least one run")
    views = {str(name): run_view(result) for name, result in results.items()}
    return _write(views, out_dir, "_comparison")
