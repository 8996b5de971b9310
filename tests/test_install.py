"""The package installs anywhere: a wheel built from the source, installed (not editable) into a
fresh virtual environment, runs `ama info` and a short `ama run` from an unrelated folder with
an empty cache, and its shipped weights stay byte-identical."""

import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHORT = """[scenario]
name = "short"
control_period_s = 0.01

[reference]
control_points_m = [[0.45, 0.20, -0.30], [0.46, 0.20, -0.30], [0.47, 0.22, -0.30]]
duration_s = 0.3

[controller]
[plant]
[plant.friction]
[noise]
"""


def _fresh_venv(venv: Path) -> Path:
    """A new virtual environment that sees this interpreter's installed packages (numpy,
    Pinocchio… wherever they are: the system, or the venv the tests run in), with no network:
    each site-packages folder on ``sys.path`` is added to it as a site dir (so its ``.pth``
    files, such as cmeel's for Pinocchio, work), after the venv's own (a wheel installed into
    the venv comes first). ``--system-site-packages`` would see only the base interpreter's
    packages: inside a venv, not the ones the tests use. Returns the venv's python."""
    _sh(sys.executable, "-m", "venv", "--without-pip", venv, cwd=venv.parent)
    py = venv / "bin" / "python"
    own = _sh(py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])",
              cwd=venv.parent).strip()
    outer = [p for p in sys.path if Path(p).name in ("site-packages", "dist-packages")
             and Path(p).is_dir() and not Path(p).is_relative_to(venv)]
    assert outer, f"no site-packages on sys.path: {sys.path}"
    (Path(own) / "_outer_env.pth").write_text(
        "".join(f"import site; site.addsitedir({p!r})\n" for p in outer))
    return py


def _sh(*cmd, cwd, env=None, timeout=300):
    done = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)
    assert done.returncode == 0, f"{cmd}: {done.stdout[-2000:]}\n{done.stderr[-4000:]}"
    return done.stdout


@pytest.mark.slow
def test_wheel_installs_into_a_fresh_venv_and_runs_from_anywhere(tmp_path):
    """Build (the compiled plant included) → install the wheel into a fresh venv (numpy,
    Pinocchio… from the environment the tests run in, a venv or not) → its plant is the compiled
    one → `ama info`, a 0.3 s `ama run` with figures and scene, and the standard MPC + RBF run
    (shipped weights, < 1 mm, no violation) from a temporary folder: exit 0, outputs written
    there, the package imported from the venv, nothing written into the package."""
    pytest.importorskip("wheel", reason="building the wheel needs the 'wheel' package (dev extra)")
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, src / name)
    shutil.copytree(ROOT / "ama_pin", src / "ama_pin",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc", "*.so"))  # built here
    shutil.copy(ROOT / "setup.py", src / "setup.py")
    _sh(sys.executable, "-m", "pip", "wheel", ".", "--no-deps", "--no-build-isolation", "-q",
        "-w", tmp_path / "dist", cwd=src, timeout=1200)    # the compiled plant: minutes
    wheel = next((tmp_path / "dist").glob("ama_pin-*.whl"))
    venv = tmp_path / "venv"
    py = _fresh_venv(venv)
    _sh(py, "-m", "pip", "install", "-q", "--no-deps", "--no-index", wheel, cwd=tmp_path)

    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env.update(AMA_CACHE_DIR=str(tmp_path / "cache"), PYTHONNOUSERSITE="1")
    where = _sh(py, "-c", "import ama_pin; print(ama_pin.__file__)", cwd=work, env=env)
    package = Path(where.strip()).parent
    assert package.is_relative_to(venv), f"ama_pin imported from {where}, not the venv"
    shipped = {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
               for p in (package / "data").glob("*.npz")}
    assert set(shipped) >= {"ik_weights.npz", "compensator_standard.npz"}
    rk4 = _sh(py, "-c", "from ama_pin.model.robot import load_arm; from ama_pin.sim.plant "
                 "import Plant; print(Plant(load_arm()).rk4)", cwd=work, env=env)
    assert rk4.strip() == "compiled", "the wheel's compiled plant was not built or not loaded"

    ama = venv / "bin" / "ama"
    info = json.loads(_sh(ama, "info", "--json", cwd=work, env=env))
    assert Path(info["description"]).parent == package / "data" / "arm"
    (work / "short.toml").write_text(SHORT)
    printed = json.loads(_sh(ama, "run", "--scenario", "short.toml", "--controller", "mpc",
                             "--json", cwd=work, env=env))  # with figures and the scene: the
    assert printed["completed"] is True and printed["constraint_violations"] == 0  # whole job
    for name in ("metrics.json", "run.mcap", "fig10_control_outputs.png", "scene.html"):
        assert (work / "out" / name).is_file(), name
    printed = json.loads(_sh(ama, "run", "--controller", "mpc+rbf", "--no-figures", "--no-train",
                             "--json", "--out", "std", cwd=work, env=env, timeout=600))
    assert printed["scenario"] == "standard" and printed["status"] == "completed"
    assert printed["rms_cartesian_m"] < 1e-3 and printed["constraint_violations"] == 0
    assert {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in (package / "data").glob("*.npz")} == shipped
