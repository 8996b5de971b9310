"""Singular lines and regions against root finding, the paper's Table 3 and the Pinocchio model."""

import numpy as np
import pytest
from scipy.optimize import brentq

from ama_pin.model.kinematics import BRANCHES, beta, branch_of, gamma
from ama_pin.planning.singular import (TABLE3_LABELS, TABLE3_SHIFTS, beta_zero_theta3,
                                       branch_region_samples, gamma_zero_theta2,
                                       gamma_zero_theta3, physical_configuration, region_map)


def _roots(f, lo=-np.pi, hi=np.pi, n=2000):
    x = np.linspace(lo, hi, n)
    y = np.array([f(v) for v in x])
    return np.array([brentq(f, x[i], x[i + 1], xtol=1e-14) for i in np.flatnonzero(y[:-1] * y[1:] < 0)])


def _circ_dist(a, b):
    return np.abs(np.angle(np.exp(1j * (np.asarray(a)[:, None] - np.asarray(b)[None, :]))))


def test_beta_zero_lines_match_root_finding(geom):
    """β(θ3) = 0 exactly at the two closed-form lines (1.6178 and −1.5238 rad)."""
    roots = _roots(lambda t3: float(beta(geom, np.array([0.0, 0.0, t3]))))
    lines = beta_zero_theta3(geom)
    assert len(roots) == 2 and np.allclose(np.sort(roots), lines, atol=1e-12)
    assert abs(lines[1] - 1.6178) < 1e-4 and abs(lines[0] + 1.5238) < 1e-4


@pytest.mark.parametrize("theta2", [-3.0, -2.0, -0.7, 0.1, 1.3, 2.9])
def test_gamma_zero_curves_match_root_finding(geom, theta2):
    """For fixed θ2 the roots of γ(θ3) are the two closed-form branches κ + φ − θ2, π − κ + φ − θ2."""
    roots = _roots(lambda t3: float(gamma(geom, np.array([0.0, theta2, t3]))))
    closed = gamma_zero_theta3(geom, np.array([theta2]))[0]
    assert len(roots) == 2
    assert _circ_dist(roots, closed).min(axis=1).max() < 1e-10


@pytest.mark.parametrize("theta3", [-2.5, -1.0, 0.3, 1.0, 2.2])
def test_gamma_zero_row_cuts_match_root_finding(geom, theta3):
    """For fixed θ3 the roots of γ(θ2) are ψ ± π/2."""
    roots = _roots(lambda t2: float(gamma(geom, np.array([0.0, t2, theta3]))))
    assert _circ_dist(roots, gamma_zero_theta2(geom, np.array([theta3]))[0]).min(axis=1).max() < 1e-10


def test_nine_regions_merge_into_four_as_in_table3(geom):
    """Nine regions numbered row by row carry the paper's Table-3 labels and shifts; four after 2π."""
    rmap = region_map(geom, 361)
    assert [r.number for r in rmap.regions] == list(range(1, 10))
    assert rmap.n_merged == 4
    for r in rmap.regions:
        assert r.label == TABLE3_LABELS[r.number]
        assert tuple(int(s > 0) for s in r.shift) == TABLE3_SHIFTS[r.number]
        assert all(s in (0.0, 2 * np.pi) for s in r.shift)      # whole turns of the torus
    assert abs(sum(r.area_fraction for r in rmap.regions) - 1.0) < 1e-12


def test_sign_label_equals_region_label_for_random_q(geom, rng):
    """branch_of (signs of β, γ) equals the Table-3 label of the region containing q."""
    rmap = region_map(geom, 721)
    q = rng.uniform(-np.pi, np.pi, (3000, 3))
    clear = (np.abs(beta(geom, q)) > 0.01) & (np.abs(gamma(geom, q)) > 0.01)
    q = q[clear]
    table = np.array([TABLE3_LABELS[k] for k in rmap.region_of(q)])
    assert np.all(np.asarray(branch_of(geom, q)) == table)


def test_each_branch_covers_the_workspace(geom, rng):
    """Every branch's joint region maps onto the same workspace (paper §4.1): each solves all targets."""
    from ama_pin.model.kinematics import wrist_position_closed_form
    from ama_pin.planning.ik.analytic import analytic_ik

    for b in BRANCHES:
        p = wrist_position_closed_form(geom, branch_region_samples(geom, b, 300, rng, 0.02))
        sol = analytic_ik(geom, p)
        assert sol.reachable.all()
        assert set(sol.branches) == set(BRANCHES)


def test_physical_picture_is_consistent_per_branch(arm, rng):
    """Within a branch the shoulder side and elbow position read off Pinocchio never change."""
    seen = {}
    for b in BRANCHES:
        q = branch_region_samples(arm.geometry, b, 40, rng, 0.03)
        words = {physical_configuration(arm, qi) for qi in q}
        assert len(words) == 1
        seen[b] = words.pop()
    assert len(set(seen.values())) == 4
