"""`ama run --no-figures` (the default run) loads none of the heavy packages it does not use."""

import json
import subprocess
import sys

HEAVY = ("scipy", "numba", "llvmlite", "mujoco", "meshcat", "matplotlib", "can", "crocoddyl",
         "casadi", "playwright", "optuna", "dask")
"""Packages that cost 0.1–1 s to import and that the default run needs none of: scipy
(identification, training), numba (the JIT fallback and the kernels' build), the MuJoCo engine,
the viewers and figures, CAN, the peers, tuning and sweeps."""

CODE = """
import json, sys
from ama_pin.control import kernel_module
built = kernel_module.find_module() is not None
from ama_pin.cli import main
status = main(["run", "--no-figures", "--json", "--out", sys.argv[1]])
print(json.dumps({"status": status, "built": built,
                  "loaded": sorted({m.split(".")[0] for m in sys.modules}),
                  "ama_pin": sorted(m for m in sys.modules if m.startswith("ama_pin."))}))
"""


def test_default_run_imports_no_heavy_package(tmp_path):
    """The default run completes without importing scipy, numba (when the compiled kernels'
    module is built), mujoco, meshcat, matplotlib, python-can or the peers' packages, nor the
    identification and tuning modules that only --model and --tuned use."""
    out = subprocess.run([sys.executable, "-c", CODE, str(tmp_path / "out")],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert report["status"] == 0
    heavy = set(HEAVY) if report["built"] else set(HEAVY) - {"numba", "llvmlite"}
    assert not heavy & set(report["loaded"]), sorted(heavy & set(report["loaded"]))
    assert "ama_pin_kernels" in report["loaded"] or not report["built"]
    only_with_flags = {"ama_pin.experiment.identified", "ama_pin.learned.identify",
                       "ama_pin.experiment.tuning"}     # --model, --tuned
    assert not only_with_flags & set(report["ama_pin"])
