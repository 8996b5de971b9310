"""`ama run` outputs that never lie: the folder is checked before anything runs, replaced as a
set, and a failed or interrupted run (in any phase) leaves a consistent, marked folder, exit 130
for an interrupt, and no live child process."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import ama_pin.cli.run as run_cli
from ama_pin.cli import main
from ama_pin.core.interrupts import INTERRUPT_EXIT_STATUS
from ama_pin.sim.backend import SimBackend
from tests.toml_edit import edited_toml

SHORT_POINTS_M = [[0.45, 0.20, -0.30], [0.46, 0.20, -0.30], [0.47, 0.21, -0.30],
                  [0.47, 0.22, -0.30]]


def _scenario(tmp_path, duration=0.3):
    """The standard scenario on a 2 cm path lasting ``duration`` [s]."""
    return edited_toml("standard", {"reference.control_points_m": SHORT_POINTS_M,
                                    "reference.duration_s": float(duration)},
                       tmp_path / "short.toml")


def _previous_run(folder: Path) -> None:
    """A folder as an earlier run left it (its own metrics, a scene, a figure)."""
    folder.mkdir()
    (folder / "metrics.json").write_text('{"earlier": true}')
    (folder / "scene.html").write_text("<html>earlier</html>")
    (folder / "fig10_old.png").write_bytes(b"earlier")


def _run(tmp_path, *extra, out=None, duration=0.3):
    out = out or tmp_path / "out"
    return main(["run", "--scenario", str(_scenario(tmp_path, duration)), "--controller", "mpc",
                 "--out", str(out), *extra])


def _raise_at_step(monkeypatch, n: int, exc: BaseException) -> None:
    """The simulated backend raises ``exc`` in its n-th step (the real loop handles it)."""
    original, calls = SimBackend.step, []

    def step(self, tau):
        calls.append(1)
        if len(calls) == n:
            raise exc
        return original(self, tau)

    monkeypatch.setattr(SimBackend, "step", step)


def _no_staging_left(parent: Path) -> bool:
    return not [p for p in parent.iterdir() if p.name.startswith(".")]


@pytest.mark.parametrize("flag, value", [("--out", "/proc/ama-x"), ("--html", "/proc/ama-x.html")])
def test_unwritable_out_or_html_exits_2_before_running(tmp_path, capsys, monkeypatch, flag,
                                                       value):
    """An unwritable --out or --html: exit 2 naming it, before the simulation starts."""
    monkeypatch.setattr(SimBackend, "start", lambda *a: pytest.fail("the run started"))
    args = ["--out", str(tmp_path / "o")] if flag == "--html" else []
    rc = main(["run", "--scenario", str(_scenario(tmp_path)), "--controller", "mpc", flag, value,
               *args])
    assert rc == 2 and flag in capsys.readouterr().err
    assert not (tmp_path / "o").exists() and _no_staging_left(tmp_path)


def test_out_that_is_a_file_or_a_folder_of_other_files_is_refused(tmp_path, capsys):
    """--out naming a file, or a folder without metrics.json that holds files: exit 2, untouched."""
    (tmp_path / "file").write_text("mine")
    assert _run(tmp_path, "--no-figures", out=tmp_path / "file") == 2
    assert (tmp_path / "file").read_text() == "mine"
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "thesis.tex").write_text("mine")
    assert _run(tmp_path, "--no-figures", out=tmp_path / "notes") == 2
    assert "not a run's outputs" in capsys.readouterr().err
    assert os.listdir(tmp_path / "notes") == ["thesis.tex"] and _no_staging_left(tmp_path)
    (tmp_path / "empty").mkdir()
    assert _run(tmp_path, "--no-figures", out=tmp_path / "empty") == 0
    assert (tmp_path / "empty" / "metrics.json").is_file()


def test_html_that_is_a_folder_is_refused(tmp_path, capsys):
    """--html naming an existing folder: exit 2 naming --html."""
    assert _run(tmp_path, "--html", str(tmp_path)) == 2
    assert "--html" in capsys.readouterr().err


def test_a_new_run_replaces_the_previous_outputs_as_a_set(tmp_path, capsys):
    """Into a previous run's folder, --no-figures: its scene and figures are gone with it."""
    out = tmp_path / "out"
    _previous_run(out)
    assert _run(tmp_path, "--no-figures", "--json") == 0
    assert sorted(os.listdir(out)) == ["metrics.json", "run.mcap", "timeseries.csv",
                                       "timeseries.npz"]
    assert json.loads((out / "metrics.json").read_text())["completed"] is True
    assert _no_staging_left(tmp_path)
    printed = json.loads(capsys.readouterr().out)
    assert printed["outputs"]["metrics_json"] == str(out / "metrics.json")


def test_a_failed_run_writes_what_ran_marked_incomplete(tmp_path, capsys, monkeypatch):
    """A fault at step 10: exit 1, and metrics + time series of the 10 steps, completed: false."""
    out = tmp_path / "out"
    _previous_run(out)
    _raise_at_step(monkeypatch, 10, RuntimeError("encoder fault"))
    assert _run(tmp_path) == 1
    assert "encoder fault" in capsys.readouterr().err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["completed"] is False and "encoder fault" in metrics["reason"]
    assert metrics["n_steps"] == 10
    with np.load(out / "timeseries.npz") as data:
        assert data["t_s"].shape == (10,)
    assert not (out / "scene.html").exists() and not (out / "fig10_old.png").exists()


def test_interrupt_in_the_simulation_exits_130_with_a_marked_folder(tmp_path, monkeypatch):
    """Ctrl-C at step 5: exit 130; the folder holds this run's 5 steps, completed: false."""
    out = tmp_path / "out"
    _previous_run(out)
    _raise_at_step(monkeypatch, 5, KeyboardInterrupt())
    assert _run(tmp_path) == INTERRUPT_EXIT_STATUS
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["completed"] is False and "interrupted" in metrics["reason"]
    assert sorted(os.listdir(out)) == ["metrics.json", "run.mcap", "timeseries.csv",
                                       "timeseries.npz"]


@pytest.mark.parametrize("phase, target", [("figures", "write_run_figures"),
                                           ("scene", "export_run_html")])
def test_interrupt_while_writing_figures_or_scene(tmp_path, monkeypatch, phase, target):
    """Ctrl-C in the figures or the scene: exit 130; the run's data are there, completed: false
    (an output of the set is missing) with outputs_incomplete naming the phase; nothing of the
    earlier run is left."""
    out = tmp_path / "out"
    _previous_run(out)

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(run_cli, target, interrupt)
    if phase == "scene":
        monkeypatch.setattr(run_cli, "write_run_figures", lambda result, folder: [])
    assert _run(tmp_path) == INTERRUPT_EXIT_STATUS
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["completed"] is False and metrics["n_steps"] == 31
    assert metrics["outputs_incomplete"]["phase"] == phase
    assert not (out / "scene.html").exists() and not (out / "fig10_old.png").exists()
    assert _no_staging_left(tmp_path)


@pytest.mark.parametrize("target", ["write_run_data", "write_run_mcap"])
def test_sigterm_while_the_data_are_written_leaves_the_whole_run_marked(tmp_path, monkeypatch,
                                                                        target):
    """SIGTERM lands while the finished run's time series or MCAP log are written: exit 130,
    and the folder holds the whole run's data (all 31 steps, not "stopped before the first
    step"), completed: false with outputs_incomplete naming the data phase."""
    import ama_pin.records.outputs as outputs_module

    original = getattr(outputs_module, target)

    def signalled(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGTERM)   # the handler of `ama run` is in place
        return original(*args, **kwargs)

    monkeypatch.setattr(outputs_module, target, signalled)
    out = tmp_path / "out"
    _previous_run(out)
    assert _run(tmp_path, "--no-figures") == INTERRUPT_EXIT_STATUS
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["n_steps"] == 31 and metrics["completed"] is False
    assert metrics["outputs_incomplete"]["phase"] == "data"
    assert "interrupted" in metrics["outputs_incomplete"]["reason"]
    with np.load(out / "timeseries.npz") as data:
        assert data["t_s"].shape == (31,)
    assert (out / "run.mcap").stat().st_size > 0
    assert not (out / "scene.html").exists() and _no_staging_left(tmp_path)


def _children_of(pid: int) -> list[str]:
    """Command lines of live processes started for ``pid`` (the meshcat server names its
    parent: ``--parent-pid PID``; it runs in its own session, so its group says nothing)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"--parent-pid" in cmd and str(pid).encode() in cmd:
            found.append(b" ".join(cmd).decode(errors="replace"))
    return found


@pytest.mark.slow
@pytest.mark.parametrize("phase, marker", [("figures", "writing figures"),
                                           ("scene", "writing the 3-D scene")])
def test_sigint_in_a_real_phase_leaves_no_child_process(tmp_path, phase, marker):
    """SIGINT to a real `ama run` when a phase starts: exit 130, a consistent marked folder,
    and no process it started still alive (the scene's meshcat server is ended too)."""
    out = tmp_path / "out"
    _previous_run(out)
    proc = subprocess.Popen([sys.executable, "-m", "ama_pin", "run", "--scenario",
                             str(_scenario(tmp_path, 1.0)), "--controller", "mpc", "--out",
                             str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(Path(run_cli.__file__).parents[2])})
    seen = []
    try:
        for line in proc.stderr:
            seen.append(line)
            if marker in line:
                break
        if phase == "scene":  # signal while the scene's meshcat server child runs
            deadline = time.monotonic() + 30.0
            while (not _children_of(proc.pid) and proc.poll() is None
                   and time.monotonic() < deadline):
                time.sleep(0.02)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == INTERRUPT_EXIT_STATUS, "".join(seen) + err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["completed"] is False
    # a phase may end between the marker and the signal: then the next one was interrupted
    assert metrics["outputs_incomplete"]["phase"] in (("figures", "scene") if phase == "figures"
                                                      else ("scene",))
    assert not (out / "fig10_old.png").exists() and _no_staging_left(tmp_path)
    deadline = time.monotonic() + 5.0
    while _children_of(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert _children_of(proc.pid) == []


@pytest.mark.parametrize("exc, status, code", [(KeyboardInterrupt(), "interrupted", 130),
                                               (ValueError("boom"), "failed", None)])
def test_a_run_stopped_before_its_first_step_leaves_its_own_metrics(tmp_path, monkeypatch,
                                                                     exc, status, code):
    """Interrupted (or failing) while the run is assembled (its learned parts prepared): the
    previous run's metrics.json, scene and figures are gone; metrics.json says this run stopped
    at 0 steps."""
    out = tmp_path / "out"
    _previous_run(out)

    def stop(*args, **kwargs):
        raise exc

    monkeypatch.setattr(run_cli, "assemble", stop)
    if code is None:
        with pytest.raises(ValueError, match="boom"):
            _run(tmp_path)
    else:
        assert _run(tmp_path) == code
    metrics = json.loads((out / "metrics.json").read_text())
    assert "earlier" not in metrics and os.listdir(out) == ["metrics.json"]
    assert (metrics["completed"], metrics["status"], metrics["n_steps"]) == (False, status, 0)
    assert _no_staging_left(tmp_path)


def test_html_outside_out_is_part_of_the_set(tmp_path, monkeypatch):
    """--html outside --out: a completed run writes it; a run interrupted before the scene
    removes the previous run's scene there (it would sit beside the new data)."""
    out, html = tmp_path / "out", tmp_path / "elsewhere" / "view.html"
    monkeypatch.setattr(run_cli, "write_run_figures", lambda result, folder: [])
    assert _run(tmp_path, "--html", str(html)) == 0
    assert "<html" in html.read_text()[:500].lower()
    assert "view.html" not in os.listdir(out) and not (out / ".html-outside").exists()

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(run_cli, "write_run_figures", interrupt)
    assert _run(tmp_path, "--html", str(html)) == INTERRUPT_EXIT_STATUS
    assert not html.exists()
    assert json.loads((out / "metrics.json").read_text())["completed"] is False


def test_a_killed_runs_staging_folder_is_removed_by_the_next_run(tmp_path):
    """A staging folder left by a SIGKILLed `ama run` (its pid is gone) is cleaned up."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    stale = tmp_path / f".out.{proc.pid}.k1ll3d.tmp"
    stale.mkdir()
    (stale / "metrics.json").write_text("{}")
    assert _run(tmp_path, "--no-figures") == 0
    assert not stale.exists() and _no_staging_left(tmp_path)


def test_plain_mpc_on_standard_loses_the_path_exits_1_and_says_so(tmp_path, capsys):
    """Plain MPC on the standard scenario (no integral action against the payload): exit 1,
    stderr names the loss with the RMS; metrics and time series are written, status "lost"."""
    out = tmp_path / "out"
    assert main(["run", "--controller", "mpc", "--no-figures", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["status"] == "lost" and metrics["rms_cartesian_last_1s_m"] > 0.05
    assert "lost the path" in err and f"{metrics['rms_cartesian_m'] * 1e3:.1f} mm" in err
    assert (out / "timeseries.npz").is_file()
