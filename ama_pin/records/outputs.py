"""The data a run leaves on disk, and the folder rules that keep it honest.

:func:`write_run_data` writes ``timeseries.npz``, ``timeseries.csv`` and ``metrics.json`` into a
folder, each file atomically (:mod:`ama_pin.core.io`). Figures and the 3-D scene are the
viewer's (:mod:`ama_pin.viz`); the CLI writes them through a :class:`RunOutputs`:

- **Checked before anything runs** (:meth:`RunOutputs.prepare`): the output folder must be
  creatable and writable, and if it exists, be empty or a previous run's folder (it holds
  ``metrics.json``) — a folder of other files is refused, never replaced; ``html`` must be a
  writable file path. Any failure is a :class:`~ama_pin.core.errors.ConfigError` (exit 2),
  with nothing moved.
- **Replaced as a set**: everything is written into a hidden temporary sibling folder, then
  swapped in for the output folder (:meth:`RunOutputs.commit`), so a folder never mixes files
  of two runs. A ``--html`` file outside the folder belongs to the set too: it is replaced by
  this run's scene, or removed when this run wrote none. Staging folders left by a killed run
  are removed by the next (:mod:`ama_pin.core.staging`).
- **Marked when incomplete**: a run that failed or was interrupted still leaves its metrics
  and time series up to the stop (``"completed": false`` and the ``reason`` in
  ``metrics.json``); an interrupt after the last step leaves the complete data (signals are held
  while they are written, :meth:`RunOutputs.write_data`) and what else was done, with
  ``"completed": false`` and ``"outputs_incomplete": {"phase": …, "reason": …}``.
  A run that failed or was interrupted before its first step (while training, say) leaves a
  ``metrics.json`` of its own saying so (bad input, a ConfigError, moves nothing) (``"n_steps": 0``, ``"status"`` "failed" or
  "interrupted"): never the previous run's.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from ama_pin.core.errors import ConfigError, RunInterrupted
from ama_pin.core.interrupts import interrupts_received, signals_deferred
from ama_pin.core.io import save_npz_atomic, write_json_atomic, write_text_atomic
from ama_pin.core.staging import make_staging, remove_stale_staging
from ama_pin.records.mcap_log import MCAP_NAME, write_run_mcap

__all__ = ["timeseries_arrays", "timeseries_csv_text", "write_run_data", "RunOutputs",
           "METRICS_FILE", "DEFAULT_SCENE_NAME"]

METRICS_FILE = "metrics.json"
"""The file that marks a folder as a run's output folder."""

DEFAULT_SCENE_NAME = "scene.html"

_OUTSIDE_HTML = ".html-outside"
"""Where a ``--html`` outside the output folder is staged (inside the staging folder)."""


def timeseries_arrays(result) -> dict[str, np.ndarray]:
    """The run's arrays (log, reference, base poses) by name, for NPZ/CSV."""
    log, ref = result.log, result.reference
    n = len(log)
    arrays = {name: np.asarray(getattr(log, name)) for name in (
        "t_s", "q_meas_rad", "dq_meas_rad_s", "q_true_rad", "dq_true_rad_s", "wrist_true_m",
        "tau_cmd_nm", "tau_sent_nm", "tau_own_nm", "qp_failed", "violation", "clipped",
        "step_time_s")}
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


class RunOutputs:
    """The output set of one run: a staging folder beside ``out_dir``, swapped in on commit.

    Use :meth:`prepare` (it validates), write into :attr:`staging` (or through
    :meth:`write_data`), wrap the later phases in :meth:`phase`, and leave the ``with`` block:
    it commits what was written (complete or marked incomplete) or, if nothing was, discards
    the staging folder and leaves ``out_dir`` as it was.

    Attributes:
        out_dir: the output folder as given.
        staging: the hidden temporary sibling written into.
        html: where the scene finally goes; ``html_staging``: where to write it now.
    """

    def __init__(self, out_dir: Path, staging: Path, html: Path, html_staging: Path):
        self.out_dir, self.staging, self.html, self.html_staging = out_dir, staging, html, \
            html_staging
        self.wrote_data = False
        self.committed = False
        self._incomplete: dict | None = None

    @classmethod
    def prepare(cls, out_dir: str | Path, html: str | Path | None = None) -> "RunOutputs":
        """Check ``out_dir`` (and ``html``) and create the staging folder.

        Raises:
            ConfigError: ``out_dir`` not a folder, a folder of other files, or not writable;
                ``html`` a folder or not writable. Nothing is created then.
        """
        out_dir = Path(out_dir)
        if out_dir.exists() and not out_dir.is_dir():
            raise ConfigError("out_dir", f"{out_dir} exists and is not a folder", "argument")
        if out_dir.is_dir() and any(out_dir.iterdir()) and not (out_dir / METRICS_FILE).is_file():
            raise ConfigError("out_dir", f"{out_dir} holds files that are not a run's outputs (no "
                              f"{METRICS_FILE}); it would be replaced as a whole: choose an "
                              "empty or new folder", "argument")
        html_path = Path(html) if html is not None else out_dir / DEFAULT_SCENE_NAME
        inside = _relative_inside(html_path, out_dir)
        if inside is None:
            _check_file_writable(html_path, "html")
        elif str(inside) in ("", "."):
            raise ConfigError("html", f"{html_path} is the output folder itself", "argument")
        parent = out_dir.absolute().parent
        try:
            parent.mkdir(parents=True, exist_ok=True)
            remove_stale_staging(parent, out_dir.name or "out")
            staging = make_staging(parent, out_dir.name or "out")
        except OSError as exc:
            raise ConfigError("out_dir", f"cannot write into {parent} ({exc.strerror or exc})",
                              "argument") from None
        html_staging = (staging / inside if inside is not None
                        else staging / _OUTSIDE_HTML / html_path.name)
        return cls(out_dir, staging, html_path, html_staging)

    def final(self, path: Path) -> Path:
        """Where a file written into :attr:`staging` ends up."""
        path = Path(path)
        try:
            return self.out_dir / path.relative_to(self.staging)
        except ValueError:
            return path

    def write_data(self, result, frames=None) -> dict[str, Path]:
        """Time series, metrics and the MCAP log (with the CAN ``frames``, if any) of
        ``result`` into the staging folder; final paths by kind. A run stopped before its first
        step (at configure) leaves its metrics (the reason) and the log of its frames.

        Signals are held while they are written: a Ctrl-C or SIGTERM meanwhile is raised once
        the data are complete, so that a run's data are never half there, nor described as a
        run stopped before its first step."""
        with signals_deferred():
            if len(result.log):
                paths = write_run_data(result, self.staging)
            else:
                paths = {"metrics_json": write_json_atomic(self.staging / METRICS_FILE,
                                                           result.metrics)}
            paths["mcap_log"] = write_run_mcap(self.staging / MCAP_NAME, result, frames)
            self.wrote_data = True
        return {k: self.final(p) for k, p in paths.items()}

    @contextmanager
    def phase(self, name: str):
        """A phase after the data (figures, scene): an exception or interrupt in it marks the
        outputs incomplete (``metrics.json``) before it goes on. A signal whose
        KeyboardInterrupt Python swallowed (it landed in a finalizer) counts too."""
        seen = interrupts_received()
        try:
            yield
            if interrupts_received() > seen:
                raise KeyboardInterrupt("a signal arrived during the phase")
        except BaseException as exc:
            why = "interrupted (Ctrl-C / SIGTERM)" if isinstance(exc, KeyboardInterrupt) \
                else f"{type(exc).__name__}: {exc}"
            self.mark_incomplete(name, why)
            raise

    def mark_incomplete(self, phase: str, reason: str) -> None:
        """Record in ``metrics.json`` that the outputs stop at ``phase`` (and why)."""
        self._incomplete = {"phase": phase, "reason": reason}
        metrics_path = self.staging / METRICS_FILE
        if metrics_path.is_file():
            metrics = json.loads(metrics_path.read_text(encoding="utf-8"))
            metrics["outputs_incomplete"] = self._incomplete
            metrics["completed"] = False
            write_json_atomic(metrics_path, metrics)

    def commit(self) -> Path:
        """Swap the staging folder in for ``out_dir`` (the previous one is removed); returns
        ``out_dir``. Signals are held meanwhile: an interrupt cannot leave half a swap."""
        with signals_deferred():
            self._place_outside_html()
            old = None
            if self.out_dir.exists():
                old = make_staging(self.staging.parent, self.out_dir.name, ".old")
                os.replace(self.out_dir, old / "previous")
            os.replace(self.staging, self.out_dir)
            self.committed = True
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
        return self.out_dir

    def _place_outside_html(self) -> None:
        """A ``--html`` outside ``out_dir``: this run's scene moved there, or the previous
        run's removed (it is not this run's)."""
        if self.html_staging.parent.name != _OUTSIDE_HTML:
            return
        if self.html_staging.is_file():
            self.html.parent.mkdir(parents=True, exist_ok=True)
            shutil.move(self.html_staging, self.html)  # a rename on the same file system
        elif self.html.is_file():
            self.html.unlink()
        shutil.rmtree(self.html_staging.parent, ignore_errors=True)

    def write_stopped_early(self, exc: BaseException) -> None:
        """A ``metrics.json`` for a run stopped by ``exc`` before it wrote any data."""
        interrupted = isinstance(exc, (KeyboardInterrupt, RunInterrupted))
        reason = str(exc) or type(exc).__name__
        write_json_atomic(self.staging / METRICS_FILE, {
            "n_steps": 0, "completed": False,
            "status": "interrupted" if interrupted else "failed",
            "reason": f"interrupted (Ctrl-C / SIGTERM) before the first step: {reason}"
            if interrupted else f"stopped before the first step: {reason}"})
        self.wrote_data = True

    def discard(self) -> None:
        """Remove the staging folder (``out_dir`` stays as it was)."""
        shutil.rmtree(self.staging, ignore_errors=True)

    def __enter__(self) -> "RunOutputs":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if self.committed:
            return
        if exc is not None and not self.wrote_data and not isinstance(exc, ConfigError):
            self.write_stopped_early(exc)  # bad input (exit 2) moves nothing
        if self.wrote_data:
            self.commit()
        else:
            self.discard()


def _relative_inside(path: Path, folder: Path) -> Path | None:
    """``path`` relative to ``folder`` if it lies inside it, else None."""
    try:
        return path.absolute().relative_to(folder.absolute())
    except ValueError:
        return None


def _check_file_writable(path: Path, field: str) -> None:
    """A file can be written at ``path``: a probe file is created (and removed) in its nearest
    existing ancestor folder (permission bits alone say nothing for root or for /proc)."""
    if path.is_dir():
        raise ConfigError(field, f"{path} is a folder, expected a file path", "argument")
    ancestor = path.absolute().parent
    while not ancestor.exists():
        ancestor = ancestor.parent
    try:
        fd, probe = tempfile.mkstemp(dir=ancestor, prefix=".ama-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ConfigError(field, f"cannot write {path} ({ancestor}: {exc.strerror or exc})",
                          "argument") from None
