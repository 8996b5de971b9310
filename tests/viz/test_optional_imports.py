"""The viz modules import without their optional dependencies (meshcat, playwright)."""

import subprocess
import sys

CODE = """
import sys
sys.modules["meshcat"] = None          # importing meshcat now raises ImportError
sys.modules["playwright"] = None
import ama_pin.viz.scene, ama_pin.viz.meshcat_server, ama_pin.viz.snapshot, ama_pin.viz.plots
import ama_pin.model.aerial, ama_pin.viz.run_view
try:
    import meshcat
except ImportError:
    print("ok")
"""


def test_viz_imports_without_meshcat_and_playwright():
    """Every viz module imports with meshcat and playwright unavailable."""
    out = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"
