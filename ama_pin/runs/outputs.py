"""The data a run leaves on disk: time series (NPZ and CSV) and metrics (JSON).

:func:`write_run_data` writes ``timeseries.npz``, ``timeseries.csv`` and ``metrics.json`` into a
folder, each file atomically (:mod:`ama_pin.core.io`). Figures and the 3-D scene are the
viewer's (:mod:`ama_pin.viz`); the CLI puts them beside these files.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ama_pin.core.io import save_npz_atomic, write_json_atomic, write_text_atomic

__all__ = ["timeseries_arrays", "timeseries_csv_text", "write_run_data"]


def timeseries_arrays(result) -> dict[str, np.ndarray]:
    """The run's arrays (log, reference, base poses) by name, for NPZ/CSV."""
    log, ref = result.log, result.reference
    n = len(log)
    arrays = {name: np.asarray(getattr(log, name)) for name in (
        "t_s", "q_meas_rad", "dq_meas_rad_s", "q_true_rad", "dq_true_rad_s", "wrist_true_m",
        "tau_cmd_nm", "tau_sent_nm", "qp_failed", "violation", "step_time_s")}
    arrays.update({"q_ref_rad": ref.q_rad[:n], "dq_ref_rad_s": ref.dq_rad_s[:n],
                   "ddq_ref_rad_s2": ref.ddq_rad_s2[:n], "wrist_ref_m": ref.wrist_m[:n]})
    if result.base_poses is not None:
        arrays["base_pose_xyz_quat"] = np.asarray(result.base_poses)
    for name in ("wrist_world_true_m", "base_pose_est"):   # world truth, estimated drone pose
        value = np.asarray(getattr(log, name, np.zeros((0, 3))), float)
        if len(value) == n and np.all(np.isfinite(value)):
            arrays[name] = value
    world_ref = getattr(result, "world_reference_m", None)
    if world_ref is not None:
        arrays["wrist_world_ref_m"] = np.asarray(world_ref)[:n]
    for key, value in log.info.items():
        value = np.asarray(value)
        if value.dtype.kind in "biuf" and len(value) == n:
            arrays[f"info_{key}"] = value
    arrays["tau_start_nm"] = np.asarray(log.tau_start_nm)
    return arrays


def timeseries_csv_text(arrays: dict[str, np.ndarray], n: int) -> str:
    """The arrays with one row per control step as CSV text (vectors as ``name[j]`` columns)."""
    columns, names = [], []
    for key, value in arrays.items():
        if value.ndim == 0 or len(value) != n or value.ndim > 2:
            continue
        value = value.reshape(n, -1).astype(float)
        columns.append(value)
        names += [key] if value.shape[1] == 1 else [f"{key}[{j}]" for j in range(value.shape[1])]
    buf = io.StringIO()
    np.savetxt(buf, np.hstack(columns), delimiter=",", header=",".join(names), comments="",
               fmt="%.9g")
    return buf.getvalue()


def write_run_data(result, out_dir: str | Path) -> dict[str, Path]:
    """Write ``timeseries.npz``, ``timeseries.csv`` and ``metrics.json`` of ``result`` into
    ``out_dir``; returns their paths by kind."""
    out_dir = Path(out_dir)
    arrays = timeseries_arrays(result)
    return {"timeseries_npz": save_npz_atomic(out_dir / "timeseries.npz", arrays),
            "timeseries_csv": write_text_atomic(out_dir / "timeseries.csv",
                                                timeseries_csv_text(arrays, len(result.log))),
            "metrics_json": write_json_atomic(out_dir / "metrics.json", result.metrics)}
