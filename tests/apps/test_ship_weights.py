"""The shipped weights are what `python -m apps.ship_weights` makes: metadata name the seeds and
the code's defaults, the command gives the same bytes twice (on a shortened configuration, in
this process and in a fresh one), and (slow) a rebuild of the standard compensator is the
shipped file byte for byte on the platform that built it."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from apps import learned_format
from apps import ship_weights as sw

from ama_pin.planning.ik.training import TrainSettings
from ama_pin.core.resources import shipped_weights_path
from ama_pin.experiment.compensators import (DEFAULT_ROUNDS, DEFAULT_TRAINING_SEEDS, DEFAULT_WINDOW,
                                   HELD_OUT_SEEDS, MEASURED_SEEDS, SELECTION_SEEDS)

QUICK = sw.ShipConfig(ik_settings=TrainSettings(n_samples=1200, n_centres=120, max_iterations=3),
                      training_seeds=(100, 101), rounds=2, selection_seeds=(50,), duration_s=0.5)


def _meta(name):
    with np.load(shipped_weights_path(name)) as z:
        return json.loads(str(z["meta_json" if "meta_json" in z.files else "meta"]))


def test_seed_plan_is_disjoint_and_the_trainer_refuses_reserved_seeds():
    """Training, selection, measured and held-out seeds are disjoint; the trainer refuses all
    but the training seeds' kind."""
    from ama_pin.core.errors import ConfigError
    from ama_pin.experiment.compensators import check_training_seeds

    groups = [set(v) for v in sw.SEED_PLAN.values()]
    assert sum(map(len, groups)) == len(set().union(*groups))
    for seed in (MEASURED_SEEDS[0], SELECTION_SEEDS[0], HELD_OUT_SEEDS[-1]):
        with pytest.raises(ConfigError, match="seeds"):
            check_training_seeds((100, seed))
    assert check_training_seeds(DEFAULT_TRAINING_SEEDS) == DEFAULT_TRAINING_SEEDS


@pytest.mark.parametrize("name", sw.shipped_files())
def test_shipped_file_metadata_name_the_seeds_and_the_defaults(name):
    """Each shipped file says it was made by the command, with the code's default recipe."""
    meta = _meta(name)
    assert meta["generated_by"] == sw.GENERATED_BY
    if name == sw.IK_FILE:
        assert meta["settings"] == dataclasses.asdict(TrainSettings())
        return
    assert meta["seed_plan"] == {k: list(v) for k, v in sw.SEED_PLAN.items()}
    assert meta["training_seeds"] == list(DEFAULT_TRAINING_SEEDS)
    rounds = DEFAULT_ROUNDS
    assert (meta["rounds"], meta["window"]) == (rounds, DEFAULT_WINDOW)
    assert meta["validation"]["seeds"] == list(SELECTION_SEEDS)
    episode_seeds = {ep["seed"] for ep in meta["episodes"]}
    assert episode_seeds == set(DEFAULT_TRAINING_SEEDS)
    assert len(meta["episodes"]) == rounds * len(DEFAULT_TRAINING_SEEDS)


def test_every_owned_compensator_is_shipped():
    """Every built-in scenario that names its own compensator has a shipped file."""
    for name in sw.compensator_scenarios():
        assert shipped_weights_path(f"compensator_{name}.npz").is_file()


def test_every_shipped_weights_file_is_one_the_command_regenerates():
    """No weights file ships that the command does not make (none kept from an earlier
    training), and every built-in runs on one it makes (its own or the one it borrows)."""
    from ama_pin.experiment.scenario import builtin_scenarios, load_scenario

    folder = shipped_weights_path(sw.IK_FILE).parent
    assert sorted(p.name for p in folder.glob("*.npz")) == sorted(sw.shipped_files())
    owned = set(sw.compensator_scenarios())
    for name in builtin_scenarios():
        assert load_scenario(name).controller.compensator in owned, name


def _arrays(path):
    with np.load(path) as z:
        return {k: z[k] for k in z.files if k not in ("meta_json", "artifact_key")}


def test_the_command_gives_the_same_bytes_twice(tmp_path):
    """Two builds of the shortened configuration (each file in a fresh process) write identical
    files (no wall times in the metadata, the MPC's QP answer independent of the solver's warm
    state), and the comparison names the arrays of a file that differs."""
    a = sw.build(tmp_path / "a", QUICK, only=["ik", "standard"], quiet=True)
    b = sw.build(tmp_path / "b", QUICK, only=["ik", "standard"], quiet=True)
    names = [p.name for p in a]
    assert names == [p.name for p in b] == ["ik_weights.npz", "compensator_standard.npz"]
    assert sw.compare(tmp_path / "a", tmp_path / "b", names) == {n: "identical" for n in names}
    ca = _arrays(a[1])
    meta = json.loads(str(np.load(a[1])["meta_json"]))
    assert meta["training_seeds"] == [100, 101] and meta["validation"]["seeds"] == [50]
    assert "seconds" not in json.dumps(json.loads(str(np.load(a[0])["meta_json"])))
    for path in a:   # the one format of every learned part: the key as its own member
        assert not learned_format.needs_conversion(path)
    arrays = {**ca, "meta_json": np.array(json.dumps(meta))}
    arrays["net_weights"] = arrays["net_weights"] + 1e-3
    np.savez(tmp_path / "b" / names[1], **arrays)
    verdict = sw.compare(tmp_path / "a", tmp_path / "b", names)[names[1]]
    assert verdict.startswith("differs") and "net_weights max |Δ| 0.001" in verdict


def test_check_says_whether_a_differing_file_was_built_on_this_platform(tmp_path):
    """A difference in a file recorded on this platform is the code's; in one recorded on
    another, rounding; in one without a record, either; an identical file gets no note."""
    here, other = tmp_path / "here.npz", tmp_path / "other.npz"
    np.savez(here, meta=np.array(json.dumps({"platform": sw.arithmetic_platform()})))
    np.savez(other, meta=np.array(json.dumps({"platform": {**sw.arithmetic_platform(),
                                                           "python": "2.7"}})))
    assert "this platform" in sw.platform_note(here, "differs: w max |Δ| 1e-9")
    assert "another platform" in sw.platform_note(other, "differs: w max |Δ| 1e-9")
    assert sw.platform_note(other, "identical") == ""
    bare = tmp_path / "bare.npz"
    np.savez(bare, meta=np.array(json.dumps({})))
    assert "no platform recorded" in sw.platform_note(bare, "differs: w max |Δ| 1e-9")


_FRESH_BUILD = """
import sys
from tests.apps.test_ship_weights import QUICK
from apps import ship_weights as sw
sw.build(sys.argv[1], QUICK, only=["ik", "standard"], quiet=True)
"""


def test_a_fresh_process_gives_the_same_bytes(tmp_path):
    """The command run from a fresh process — another hash seed, OpenBLAS asked for 2 threads,
    another wall clock, another history — writes the bytes of the same command run from this
    process: nothing of the calling process reaches the weights (a time-seeded or unseeded
    generator turns this red; so did the caller's environment before the training process got
    a fixed one)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    here = sw.build(tmp_path / "here", QUICK, only=["ik", "standard"], quiet=True)
    # the same length of output path: the memory layout, and so the last bits, follow even that
    root = Path(__file__).resolve().parents[2]
    env = dict(os.environ, PYTHONHASHSEED="12345", OPENBLAS_NUM_THREADS="2",
               PYTHONPATH=os.pathsep.join([str(root), os.environ.get("PYTHONPATH", "")]))
    subprocess.run([sys.executable, "-c", _FRESH_BUILD, str(tmp_path / "away")], env=env,
                   cwd=root, check=True, timeout=600, capture_output=True)
    names = [p.name for p in here]
    assert sw.compare(tmp_path / "away", tmp_path / "here", names) == {
        n: "identical" for n in names}


@pytest.mark.slow
def test_a_rebuild_of_the_standard_compensator_is_the_shipped_file(tmp_path):
    """The standard compensator rebuilt by the shipped recipe (40 training episodes from plain
    MPC, 10 validation runs, on the shipped IK) is the shipped file byte for byte — on the
    platform recorded in it (CPU, SIMD dispatch, library versions); elsewhere the bytes differ
    by rounding (the tolerance of docs/simulation.md) and the test says so and skips."""
    name = "compensator_standard.npz"
    recorded = sw.recorded_platform(shipped_weights_path(name))
    if recorded != sw.arithmetic_platform():
        pytest.skip(f"{name} was built on another platform ({recorded}); "
                    f"this one is {sw.arithmetic_platform()}")
    written = sw.build(tmp_path, only=["standard"], quiet=True)
    assert [p.name for p in written] == [name]
    assert sw.compare(tmp_path, shipped_weights_path(name).parent, [name]) == {name: "identical"}


def _at(period_s, duration_s=None):
    from ama_pin.experiment.scenario import load_scenario

    s = dataclasses.replace(load_scenario("standard"), control_period_s=period_s)
    if duration_s is not None:
        s = dataclasses.replace(s, reference=dataclasses.replace(s.reference,
                                                                 duration_s=duration_s))
    return s


@pytest.mark.parametrize("period_s, name", [(0.002, "compensator_standard-500hz.npz"),
                                            (0.001, "compensator_standard-1000hz.npz")])
def test_the_rate_variants_serve_the_standard_scenario_at_their_period(period_s, name):
    """The 500 Hz and 1 kHz files ship, are trained on the standard scenario at that control
    period (their key's scenario hash is that scenario's), and serve it there — not at the
    scenario's own period nor at another one (200 Hz: trained on first use)."""
    from ama_pin.core.cache import ArtifactKey, read_key
    from ama_pin.experiment.compensators import compensator_key, shipped_compensator_path
    from ama_pin.experiment.scenario import scenario_hash, training_scenario
    from ama_pin.experiment.setup import resolve_settings
    from ama_pin.model.robot import load_arm

    assert name in sw.shipped_files()
    arm, path = load_arm(), shipped_weights_path(name)
    stored = dict(ArtifactKey.from_dict(read_key(path)).hashes)
    assert stored["scenario"] == scenario_hash(training_scenario(_at(period_s)))
    for period, served in ((period_s, path), (0.01, shipped_weights_path(
            "compensator_standard.npz")), (0.005, None)):
        s = _at(period)
        key = compensator_key(s, arm, resolve_settings(s, arm, kernel="compiled"))
        assert shipped_compensator_path(key, s, arm) == served, period
    meta = _meta(name)
    assert meta["fit"]["n_samples"] > 0.9 * len(DEFAULT_TRAINING_SEEDS) * 5.0 / period_s


def test_a_rate_variant_is_trained_at_its_period(tmp_path):
    """``--only standard-500hz`` (the shortened recipe) trains the standard scenario at 500 Hz:
    the file's key is that scenario's, its fit has the 500 Hz steps' samples."""
    from ama_pin.core.cache import ArtifactKey, read_key
    from ama_pin.experiment.scenario import scenario_hash, training_scenario

    written = sw.build(tmp_path, QUICK, only=["standard-500hz"], quiet=True)
    assert [p.name for p in written] == ["compensator_standard-500hz.npz"]
    stored = dict(ArtifactKey.from_dict(read_key(written[0])).hashes)
    assert stored["scenario"] == scenario_hash(training_scenario(_at(0.002, QUICK.duration_s)))
    with np.load(written[0]) as z:
        fit = json.loads(str(z["meta_json"]))["fit"]
    # 2 seeds × 0.5 s at 500 Hz in the last window (2 rounds): ~2 × 2 × 250 samples
    assert 0.8 * 1000 <= fit["n_samples"] <= 1010
