"""The model-accuracy app end to end in --quick mode (a subprocess, as a user runs it)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
APP_MODULE = "apps.model_accuracy"

pytestmark = pytest.mark.slow  # a study (a minute or more on 2 cores): the second CI step


def _run(*argv: str) -> None:
    proc = subprocess.run([sys.executable, "-m", APP_MODULE, *argv], cwd=ROOT, capture_output=True,
                          text=True, timeout=1800)  # a ceiling, not a budget
    assert proc.returncode == 0, proc.stderr[-3000:]


@pytest.fixture(scope="module")
def quick_out(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("model_accuracy")
    _run("--quick", "--workers", "2", "--out", str(out))
    return out


def test_quick_writes_report_json_csv_and_figures(quick_out):
    """report.md, results.json and the CSVs exist; every figure the report links to exists."""
    report = (quick_out / "report.md").read_text()
    for section in ("## Identification", "## Q1", "## Q2", "## Q3", "## Q4", "## Q5",
                    "## Running at scale"):
        assert section in report
    links = re.findall(r"\]\(([^)]+\.png)\)", report)
    assert links and all((quick_out / name).is_file() for name in links)
    for name in ("results.json", "q1_model_error.csv", "q2_closed_loop.csv",
                 "q3_robustness.csv", "timing.csv", "runs.jsonl"):
        assert (quick_out / name).stat().st_size > 0


def test_quick_closed_loop_rows_hold_no_violation_and_every_run_is_recorded(quick_out):
    """Q2 has the five controller rows and MPC on the identified model, no constraint violation
    by an MPC, a reason for every failed run, and one JSONL line per run."""
    results = json.loads((quick_out / "results.json").read_text())
    rows = results["q2"]["rows"]
    assert [r["controller"] for r in rows] == ["mpc", "mpc+rbf", "mpc", "mpc+rbf", "ctc+rbf",
                                                  "mpc"]
    # the MPCs' own command keeps the limits; the CTC law's does not (counted, clipped inside)
    assert all(r["constraint_violations"] == 0 for r in rows if r["controller"] != "ctc+rbf")
    assert all(bool(r["failures"]) == (r["n_failed"] > 0) for r in rows)
    assert rows[0]["n_failed"] == 0 and rows[0]["rms_median_m"] > 0
    lines = (quick_out / "runs.jsonl").read_text().splitlines()
    n_run = results["q2"]["sweep"]["n_run"] + results["q3"]["sweep"]["n_run"]
    assert len(lines) == n_run == len({json.loads(line)["job_id"] for line in lines})


def test_resume_reruns_nothing(quick_out):
    """A second --resume run of Q2 takes every run from runs.jsonl and runs none."""
    _run("--quick", "--resume", "--only", "q2", "--out", str(quick_out))
    results = json.loads((quick_out / "results.json").read_text())
    q2 = results["q2"]
    assert q2["sweep"]["n_run"] == 0
    # every row's runs on both engines (ours and MuJoCo's columns), each seed once
    assert q2["sweep"]["n_reused"] == q2["sweep"]["n_jobs"] == 2 * len(q2["rows"]) * q2["n_seeds"]
