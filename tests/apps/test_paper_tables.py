"""The results-table app: held-out variants, the stand-in encoder, summaries, the seed guard."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from apps import paper_tables as pt

from ama_pin.core.protocols import Backend
from ama_pin.model.kinematics import wrist_position
from ama_pin.model.robot import load_arm
from ama_pin.experiment.setup import make_reference
from ama_pin.experiment.scenario import load_scenario


def test_variants_change_only_what_they_name():
    """Reversed path starts where the training path ends; other durations change the sample
    count; plant variants change the plant only; the stored weights' scenario is untouched."""
    arm = load_arm()
    base = load_scenario("standard")
    rev = pt.make_scenario(pt.RunSpec("standard", "mpc+rbf", 200, path="reversed"))
    assert rev.reference.control_points_m == tuple(reversed(base.reference.control_points_m))
    q0 = make_reference(rev, arm).q_rad[0]
    np.testing.assert_allclose(wrist_position(arm, q0), base.reference.control_points_m[-1],
                               atol=1e-9)
    fast = pt.make_scenario(pt.RunSpec("standard", "mpc", 200, path="fast"))
    assert fast.n_steps == 351 and fast.plant == base.plant
    heavy = pt.make_scenario(pt.RunSpec("standard", "mpc", 200, plant="payload-0.6kg"))
    assert heavy.plant.payload_kg == 0.6 and heavy.reference == base.reference
    frozen = pt.make_scenario(pt.RunSpec("standard", "mpc+rbf", 200, online_learning=False,
                                         input_delay_s=0.01, torque_gain=0.8))
    assert not frozen.controller.online_learning
    assert (frozen.plant.input_delay_s, frozen.plant.torque_gain) == (0.01, 0.8)
    assert frozen.controller.compensator == "standard"


def test_equal_terms_twins_change_only_what_they_name(monkeypatch):
    """The arm outside the family is the plant's true arm only (the identification tests' arm,
    the same numbers as tests/learned/outside_family_arm.toml), MuJoCo the plant's engine only,
    Δq/T the sensor's velocity only; the identified model is the controllers' model only (the
    description identified on the base scenario's plant, whatever the twin's plant)."""
    from pathlib import Path

    from ama_pin.core.resources import DEFAULT_DESCRIPTION

    base = load_scenario("standard")
    arm_file = pt.make_scenario(pt.RunSpec("standard", "ofmpc", 200, plant="outside-family"))
    assert Path(arm_file.plant.description).name == "real_world_arm.toml"
    test_arm = Path(__file__).parents[1] / "learned" / "outside_family_arm.toml"

    def numbers(path):
        return [line for line in Path(path).read_text().splitlines()
                if line.strip() and not line.startswith("#")]
    assert numbers(arm_file.plant.description) == numbers(test_arm)
    assert arm_file.reference == base.reference and arm_file.controller == base.controller
    muj = pt.make_scenario(pt.RunSpec("standard", "ofmpc", 200, plant="mujoco"))
    assert muj.plant.engine == "mujoco" and muj.plant.payload_kg == base.plant.payload_kg
    diff = pt.make_scenario(pt.RunSpec("standard", "ofmpc", 200, sensor="difference"))
    assert diff.sensor.velocity == "difference" and diff.plant == base.plant
    monkeypatch.setattr(pt, "identified_model", lambda name: Path(DEFAULT_DESCRIPTION))
    ident = pt.make_scenario(pt.RunSpec("standard", "ofmpc", 200, model="identified",
                                        plant="payload-0.6kg"))
    assert ident.controller.model == "identified"
    assert Path(ident.controller.identified_description) == Path(DEFAULT_DESCRIPTION)
    assert ident.plant.payload_kg == 0.6 and ident.reference == base.reference
    assert pt.base_scenario(pt.RunSpec("standard", "ofmpc", 200, model="identified",
                                       plant="payload-0.6kg")).plant == base.plant


class _Fixed(Backend):
    """A backend that reports given positions (the wrapper's input)."""

    name, control_period_s = "fake", 0.01

    def __init__(self, qs):
        self.qs, self.k, self.stopped = list(qs), 0, False

    def _m(self):
        from ama_pin.core.protocols import Measurement
        return Measurement(self.k * 0.01, np.array(self.qs[self.k]), np.full(3, 9.0))

    def start(self, q, tau):
        self.k = 0
        return self._m()

    def step(self, tau):
        self.k += 1
        return self._m()

    def stop(self, reason):
        self.stopped = True

    def stats(self):
        return {}


def test_stand_in_encoder_quantises_and_differences():
    """q within half a 16-bit step of the truth, on the bin centres; q̇ = Δq/T of those."""
    step = pt.ENCODER_STEP_RAD
    qs = [[0.1, -0.2, 0.3], [0.1 + 0.7 * step, -0.2 - 3.2 * step, 0.3 + 10.1 * step]]
    enc = pt.DifferencingEncoder(_Fixed(qs))
    m0 = enc.start(qs[0], np.zeros(3))
    assert np.all(m0.dq_rad_s == 0.0)
    m1 = enc.step(np.zeros(3))
    for m, q in ((m0, qs[0]), (m1, qs[1])):
        assert np.all(np.abs(m.q_rad - q) <= step / 2 + 1e-15)
        np.testing.assert_allclose((m.q_rad / step - 0.5) % 1.0, 0.0, atol=1e-6)
    np.testing.assert_allclose(m1.dq_rad_s, (m1.q_rad - m0.q_rad) / 0.01)


def _rec(rms, last=1e-4, violations=0):
    return {"rms_cartesian_m": rms, "rms_cartesian_last_1s_m": last, "constraint_violations":
            violations, "clipped_steps": 1, "qp_failures": 0, "rms_joint_rad": [rms] * 3,
            "rms_joint_vel_rad_s": [rms] * 3, "max_abs_torque_nm": [1.0] * 3,
            "max_abs_torque_step_nm": [0.05] * 3, "control_step_us": {"median": 100.0,
                                                                       "p99": 200.0}}


def test_summary_mean_p95_worst_and_lost_runs():
    """Mean / p95 / worst of 20 known values (numpy's linear p95), lost and failed counted."""
    values = [i * 1e-3 for i in range(1, 21)]
    recs = [_rec(v, last=0.2 if v == 0.02 else 1e-4, violations=int(v == 0.01)) for v in values]
    s = pt.summarise(recs + [None])
    assert s["rms_cartesian_m"]["mean"] == pytest.approx(0.0105)
    assert s["rms_cartesian_m"]["p95"] == pytest.approx(0.01905)
    assert s["rms_cartesian_m"]["worst"] == pytest.approx(0.02)
    assert (s["n"], s["failed"], s["lost"]) == (21, 1, 2)
    assert (s["constraint_violations"], s["runs_with_violations"], s["clipped_steps"]) == (1, 1, 20)


def test_held_out_seeds_only(tmp_path, capsys):
    """A training, selection or headline seed is refused before anything runs (exit 2)."""
    assert pt.main(["--seeds", "0-2", "--out", str(tmp_path / "t"), "--no-readme"]) == 2
    assert "not held-out" in capsys.readouterr().err
    assert not list(tmp_path.iterdir())


@pytest.mark.slow  # every section of the tables on one seed (a study: ~40 s on 2 cores)
def test_tables_end_to_end_on_one_seed(tmp_path):
    """One seed of the Eq. 8 section through the sweep: the tables name every row, the JSON
    holds the cells, a second call reuses every run, and --no-run builds the tables from the
    records alone, saying which cells are short."""
    args = ["--sections", "eq8", "--seeds", "200", "--workers", "0", "--runs",
            str(tmp_path / "runs.jsonl"), "--out", str(tmp_path / "t"), "--no-readme"]
    assert pt.main(args) == 0
    md = (tmp_path / "t.md").read_text()
    assert "angle convention" in md and "| ofmpc |" in md and "| pid |" in md
    cells = json.loads((tmp_path / "t.json").read_text())["cells"]
    assert {c["cell"]["controller"] for c in cells} == {"ofmpc", "pid", "mpc"}
    assert all(c["cell"]["model"] == "nominal-vertical" and c["n"] == 1 for c in cells)
    lines = (tmp_path / "runs.jsonl").read_text().splitlines()
    assert pt.main(args) == 0
    assert (tmp_path / "runs.jsonl").read_text().splitlines() == lines
    more = [a if a != "200" else "200,201" for a in args] + ["--no-run"]
    assert pt.main(more) == 0  # seed 201 never ran: the cells say they hold one seed
    assert (tmp_path / "runs.jsonl").read_text().splitlines() == lines
    assert "(n = 1)" in (tmp_path / "t.md").read_text()


def test_readme_table_between_markers(tmp_path):
    """The README's table is replaced between its markers only; no markers, nothing written."""
    path = tmp_path / "README.md"
    path.write_text(f"head\n{pt.README_BEGIN}\nold\n{pt.README_END}\ntail\n")
    assert pt.update_readme(path, "new table")
    assert path.read_text() == f"head\n{pt.README_BEGIN}\nnew table\n{pt.README_END}\ntail\n"
    path.write_text("no markers\n")
    assert not pt.update_readme(path, "x") and path.read_text() == "no markers\n"


def test_every_mujoco_cell_has_its_twin_on_our_plant():
    """Each run of the mujoco section is a cell of another section with only the engine
    changed, on that cell's seeds: a MuJoCo column always stands beside its own numbers."""
    seeds, margin = tuple(range(200, 205)), (200, 201)
    others = {}
    engines = ("mujoco-fair", "mujoco")
    for section in pt.SECTIONS:
        if section not in engines:
            for spec in pt.section_specs(section, seeds, margin):
                others.setdefault(pt.cell_key(spec), set()).add(spec.seed)
    mujoco = {}
    for spec in (s for section in engines for s in pt.section_specs(section, seeds, margin)):
        assert spec.plant == "mujoco"
        twin = pt.cell_key(dataclasses.replace(spec, plant="trained"))
        mujoco.setdefault(twin, set()).add(spec.seed)
    assert mujoco
    for twin, got in mujoco.items():
        assert got == others[twin], twin


def test_a_mean_more_than_twice_apart_is_marked_and_listed():
    """2.1× either way is marked ‡ and listed under the table with both means; 1.9× is not."""
    cells = {}
    for ctrl, ours, theirs in (("pid", 1e-3, 2.1e-3), ("ofmpc", 2.1e-3, 1e-3),
                               ("mpc", 1e-3, 1.9e-3)):
        for plant, mean in (("trained", ours), ("mujoco", theirs)):
            key = pt.cell_key(pt.RunSpec("standard", ctrl, 0, plant=plant))
            cells[key] = pt.summarise([_rec(mean)])
    pairs = [("", {"scenario": "standard", "plant": "mujoco"})]
    rows = (("pid", True), ("ofmpc", True), ("mpc", True))
    text = "\n".join(pt.matrix_table(cells, pairs, rows) + pt.mujoco_notes(cells, "x", pairs, rows))
    assert "| pid | 2.1 / 2.1 / 2.1 ‡ |" in text and "| ofmpc | 1 / 1 / 1 ‡ |" in text
    assert "| mpc | 1.9 / 1.9 / 1.9 |" in text
    assert "pid 1 → 2.1 mm; ofmpc 2.1 → 1 mm." in text


def test_reused_cells_fill_only_what_the_run_did_not_make(tmp_path):
    """A published cell the run made stays the run's (and their agreement is measured); the
    others are taken and planned; a file of other seeds is refused."""
    made = pt.cell_key(pt.RunSpec("standard", "pid", 0))
    other = pt.cell_key(pt.RunSpec("standard", "ofmpc", 0))
    summary = pt.summarise([_rec(1e-3)])
    published = {"meta": {"seeds": [200, 201], "margin_seeds": [200], "fingerprint": "f"},
                 "cells": [{"cell": json.loads(k), **pt.summarise([_rec(v)])}
                           for k, v in ((made, 1.1e-3), (other, 5e-3))]}
    path = tmp_path / "t.json"
    path.write_text(json.dumps(published))
    cells = {made: summary}
    data = pt.read_published(path, (200, 201), (200,))
    reused = pt.reuse_cells(cells, data, path)
    assert cells[made] is summary and cells[other]["rms_cartesian_m"]["mean"] == 5e-3
    assert other in pt.PLANNED
    assert (reused["cells"], reused["rerun_cells"]) == (1, 1)
    assert reused["rerun_max_relative_difference"] == pytest.approx(0.1 / 1.1)
    with pytest.raises(pt.AmaError, match="seeds"):
        pt.read_published(path, (200, 201, 202), (200,))
