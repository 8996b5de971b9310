"""RBF IK: a small training, the shipped weights, their hash check, refinement, online update."""

from dataclasses import replace

import numpy as np
import pytest

from ama_pin.core.errors import WeightsMismatch
from ama_pin.model.kinematics import BRANCHES, branch_of, wrist_position_closed_form
from ama_pin.planning.ik.analytic import analytic_ik, wrap_angle
from ama_pin.planning.ik.batch import branches_preserved, solve_all_branches
from ama_pin.planning.ik.features import features, from_offsets, to_offsets
from ama_pin.planning.ik.online import GeometricPerturbation, OnlineRLS
from ama_pin.model.description import kinematics_sha256
from ama_pin.planning.ik.rbf_ik import RBFIK, WEIGHTS_PATH, load_rbf_ik
from ama_pin.planning.ik.training import TrainSettings, train_module
from ama_pin.planning.workspace import sample_workspace

SMALL = TrainSettings(n_samples=1500, n_centres=150, max_iterations=6)


@pytest.fixture(scope="module")
def small_module(geom):
    return train_module(geom, "RD", SMALL)


def test_offsets_round_trip(geom, rng):
    """to_offsets / from_offsets invert each other for both input kinds."""
    q = rng.uniform(-np.pi, np.pi, (50, 3))
    p = wrist_position_closed_form(geom, q)
    centre = np.array([0.3, -1.0, 2.0])
    for kind in ("rhoz", "xyz"):
        back = from_offsets(to_offsets(q, p, centre, kind), p, centre, kind)
        assert np.abs(wrap_angle(back - q)).max() < 1e-12


def test_small_training_reaches_sane_accuracy_and_gradient_steps_help(small_module):
    """A seconds-long training gets below 2e-2 rad test RMS, and the gradient steps beat the LS start."""
    r = small_module
    assert r.test_rms_rad < 2e-2
    assert r.test_rms_rad < r.ls_only_test_rms_rad
    assert r.history_val_rms[r.best_iteration] == min(r.history_val_rms)
    assert len(r.history_train_rms) == len(r.history_val_rms) >= 2


def test_module_output_is_near_closed_form(geom, small_module, rng):
    """The trained module's answers are within its test RMS scale of the closed form."""
    net = small_module.network
    ik = RBFIK({"RD": net}, {"RD": small_module.centre_rad}, "rhoz")
    p = sample_workspace(geom, 500, rng, 0.03)
    err = wrap_angle(ik.predict(p, "RD") - analytic_ik(geom, p, ("RD",)).q_rad[:, 0])
    assert np.sqrt(np.mean(err**2)) < 5 * max(small_module.test_rms_rad, 1e-3)


def test_shipped_weights_refined_reach_target_on_every_branch(arm, rng):
    """Shipped RBF + Newton: residual ≤ 1e-12 m and the branch kept for every target and branch."""
    ik = load_rbf_ik(arm)
    p = sample_workspace(arm.geometry, 2000, rng, 0.02)
    q, res = solve_all_branches(ik, arm.geometry, p)
    assert res.max() <= 1e-12
    assert branches_preserved(arm.geometry, q).all()


def test_shipped_weights_raw_accuracy(arm, rng):
    """The shipped raw modules meet the 1e-4 rad RMS target against the closed form outside the 2 cm band."""
    ik = load_rbf_ik(arm)
    p = sample_workspace(arm.geometry, 2000, rng, 0.02)
    exact = analytic_ik(arm.geometry, p).q_rad
    for j, b in enumerate(BRANCHES):
        assert np.sqrt(np.mean(wrap_angle(ik.predict(p, b) - exact[:, j]) ** 2)) <= 1e-4


def test_weights_hash_mismatch_is_reported(arm, tmp_path):
    """Weights trained for another geometry raise WeightsMismatch naming `ama train-ik`."""
    ik = load_rbf_ik(arm)
    bad = RBFIK(ik.modules, ik.centres_rad, ik.input_kind, dict(ik.meta, kinematics_sha256="0" * 64))
    path = bad.save(tmp_path / "w.npz")
    with pytest.raises(WeightsMismatch, match="ama train-ik"):
        RBFIK.load(path, kinematics_sha256(arm.description))
    with pytest.raises(WeightsMismatch, match="ama train-ik"):
        RBFIK.load(tmp_path / "missing.npz", kinematics_sha256(arm.description))
    assert WEIGHTS_PATH.exists()


def test_online_rls_learns_perturbed_arm(arm, small_module, rng):
    """RLS on observed pairs of a perturbed arm cuts the position error on that arm several times."""
    geom = arm.geometry
    pert = GeometricPerturbation()
    ik = RBFIK({"RD": small_module.network}, {"RD": small_module.centre_rad}, "rhoz")
    from ama_pin.planning.singular import branch_region_samples
    from ama_pin.planning.workspace import singular_clearance_m

    q = branch_region_samples(geom, "RD", 4000, rng)
    q = q[singular_clearance_m(geom, wrist_position_closed_form(geom, q)) > 0.05][:1500]
    p = pert.real_fk(geom, q)
    rls = OnlineRLS(ik.modules["RD"], ik.centres_rad["RD"], "rhoz", features(p, "rhoz"))
    err = lambda qh: np.median(np.linalg.norm(pert.real_fk(geom, qh) - p[1000:], axis=1))  # noqa: E731
    before = err(rls.predict(p[1000:]))
    rls.update(q[:1000], p[:1000])
    after = err(rls.predict(p[1000:]))
    assert after < before / 3


_BLAS_PROBE = r"""
import json
from ama_pin.core.threads import _openblas_libraries
from ama_pin.model.robot import load_arm
from ama_pin.planning.ik.training import TrainSettings, train_rbf_ik
seen = []
def probe(branch, it, tr, va):
    seen.append([get() for get, _ in _openblas_libraries()])
train_rbf_ik(load_arm(), TrainSettings(n_samples=400, n_centres=40, max_iterations=1),
             branches=("LU",), on_iteration=probe)
after = [get() for get, _ in _openblas_libraries()]
print(json.dumps({"during": seen, "after": after, "n_libs": len(_openblas_libraries())}))
"""


def test_ik_training_runs_every_openblas_single_threaded():
    """The IK networks depend on the summation order of their gradient steps, so training runs
    BLAS single-threaded — scipy's own OpenBLAS included, which a fresh process loads only when
    training imports scipy (loaded inside the limit, it kept its threads: `apps.ship_weights
    --check` then found different IK weights). A fresh process with 2 OpenBLAS threads."""
    import json
    import os
    import subprocess
    import sys

    if (os.cpu_count() or 1) < 2:
        pytest.skip("one CPU: OpenBLAS runs single-threaded anyway")
    env = dict(os.environ, OPENBLAS_NUM_THREADS="2")
    res = subprocess.run([sys.executable, "-c", _BLAS_PROBE], env=env, capture_output=True,
                         text=True, check=True, timeout=300)
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["n_libs"] >= 2                       # numpy's and scipy's
    assert out["during"] and all(n == 1 for step in out["during"] for n in step)
    assert all(n == 2 for n in out["after"])        # restored afterwards
