"""The published headline, recomputed: the README's held-out means of MPC + RBF and of the
offset-free MPC (their shipped defaults, the tuned ones) on the standard scenario (seeds 200–219)
are run again from the current code and compared with docs/results/equal_terms.json to 1e-8 m,
and with the README."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow  # 40 closed-loop runs of 5 s (about a minute on 2 cores)

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "docs" / "results" / "equal_terms.json"
HEADLINE_CELL = {"scenario": "standard", "path": "training", "plant": "trained",
                 "sensor": "ideal", "model": "", "online_learning": True, "input_delay_s": 0.0,
                 "torque_gain": 1.0, "tuned": False}


def _published(controller: str) -> tuple[dict, list[int]]:
    data = json.loads(RESULTS.read_text(encoding="utf-8"))
    cells = [c for c in data["cells"] if c["cell"] == {**HEADLINE_CELL, "controller": controller}]
    assert len(cells) == 1, f"{len(cells)} headline cells for {controller}"
    return cells[0], data["meta"]["seeds"]


def _readme_row(controller: str) -> str:
    """The README's equal-terms row of ``controller`` on the nominal model."""
    table = (ROOT / "README.md").read_text(encoding="utf-8")
    rows = [line for line in table.splitlines()
            if line.startswith(f"| {controller} | nominal |")]
    assert len(rows) == 1, rows
    return rows[0]


@pytest.mark.parametrize("controller", ["mpc+rbf", "ofmpc"])
def test_readme_held_out_mean_is_what_the_code_gives(controller):
    """Each of the 20 held-out seeds run again: the mean Cartesian RMS equals the published one
    to 1e-8 m, the README's training-path cell shows it (3 significant digits), and the lost
    count matches."""
    from apps.paper_tables import LOST_M, RunSpec, run_job

    cell, seeds = _published(controller)
    assert seeds == list(range(200, 220)) and cell["n"] == 20
    runs = [run_job(RunSpec("standard", controller, seed)) for seed in seeds]
    rms = np.array([r["rms_cartesian_m"] for r in runs])
    assert float(rms.mean()) == pytest.approx(cell["rms_cartesian_m"]["mean"], abs=1e-8)
    assert float(rms.max()) == pytest.approx(cell["rms_cartesian_m"]["worst"], abs=1e-8)
    lost = int(np.sum([r["rms_cartesian_m"] is not None and r["rms_cartesian_last_1s_m"] > LOST_M
                       for r in runs]))
    assert lost == cell["lost"]
    mean_mm = f"{float(f'{rms.mean() * 1e3:.3g}'):g}"
    shown = re.split(r"\s*\|\s*", _readme_row(controller))[3]  # training path
    assert shown.startswith(f"{mean_mm} / ")
    if controller == "mpc+rbf":  # the shipped MPC + RBF in the paper's reproduction, too
        assert f"MPC + RBF **{mean_mm} mm**" in (ROOT / "README.md").read_text(encoding="utf-8")
