"""Closed-form position IK of the positioning arm (Craig §4.7; docs/upper-layer.md).

    θ1  = atan2(py, px) − atan2(d3, σγ·√(px² + py² − d3²))
    K   = (px² + py² + pz² − a2² − a3² − d3² − d4²) / (2 a2)
    θ3  = atan2(a3, d4) − atan2(K, σβ·√(a3² + d4² − K²))
    θ23 = atan2((−a3 − a2 c3) pz − (c1 px + s1 py)(d4 − a2 s3),
                (a2 s3 − d4) pz + (a3 + a2 c3)(c1 px + s1 py))
    θ2  = θ23 − θ3

The two signs are exactly the signs of the singular factors: γ = σγ·√(ρ² − d3²) (the in-plane
radius of the wrist centre) and β = σβ·√(a3² + d4² − K²). The branch label of a sign pair is
whatever :func:`ama_pin.model.kinematics.branch_of` says (probed once, so this module follows the
model layer's convention). Everything is vectorised over targets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ama_pin.model.kinematics import BRANCHES, Geometry, branch_of


def wrap_angle(x: np.ndarray) -> np.ndarray:
    """Angles wrapped to [−π, π) [rad]."""
    return (np.asarray(x, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def branch_signs(geom: Geometry) -> dict[str, tuple[float, float]]:
    """{label: (sign β, sign γ)} of each branch, probed from ``branch_of`` at four configurations.

    The probes are (θ2, θ3) ∈ {0, π}²: β = ±d4, γ = ±a2 ± a3 with known signs (a2 > a3 ≥ 0).
    """
    probes = {(1.0, 1.0): (0.0, 0.0), (1.0, -1.0): (np.pi, 0.0),
              (-1.0, 1.0): (0.0, np.pi), (-1.0, -1.0): (np.pi, np.pi)}
    out = {}
    for signs, (t2, t3) in probes.items():
        out[str(branch_of(geom, np.array([0.0, t2, t3])))] = signs
    if sorted(out) != sorted(BRANCHES):
        raise RuntimeError(f"branch_of does not give four distinct labels: {out}")
    return out


@dataclass(frozen=True)
class AnalyticIKResult:
    """Closed-form IK of N targets.

    Attributes:
        q_rad: (N, B, 3) joint solutions, wrapped to [−π, π), NaN where unreachable.
        branches: the B labels of the second axis.
        reachable: (N,) bool, px² + py² ≥ d3² and a3² + d4² ≥ K².
    """

    q_rad: np.ndarray
    branches: tuple[str, ...]
    reachable: np.ndarray


def reachability_margins(geom: Geometry, p_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ρ² − d3² [m²], a3² + d4² − K² [m²]) of targets (N, 3): both ≥ 0 iff reachable."""
    p = np.atleast_2d(np.asarray(p_m, dtype=float))
    rho2 = p[:, 0] ** 2 + p[:, 1] ** 2
    k = (rho2 + p[:, 2] ** 2 - geom.a2**2 - geom.a3**2 - geom.d3**2 - geom.d4**2) / (2 * geom.a2)
    return rho2 - geom.d3**2, geom.a3**2 + geom.d4**2 - k**2


def solve_signs(geom: Geometry, p_m: np.ndarray, sign_beta: np.ndarray,
                sign_gamma: np.ndarray) -> np.ndarray:
    """The closed-form solution (N, 3) [rad] with the given signs of β and γ (arrays (N,) or scalars).

    Unreachable targets give NaN.
    """
    p = np.atleast_2d(np.asarray(p_m, dtype=float))
    px, py, pz = p[:, 0], p[:, 1], p[:, 2]
    m_rho, m_k = reachability_margins(geom, p)
    with np.errstate(invalid="ignore"):
        r = sign_gamma * np.sqrt(m_rho)
        k = (px**2 + py**2 + pz**2 - geom.a2**2 - geom.a3**2 - geom.d3**2 - geom.d4**2) / (2 * geom.a2)
        t1 = np.arctan2(py, px) - np.arctan2(geom.d3, r)
        t3 = np.arctan2(geom.a3, geom.d4) - np.arctan2(k, sign_beta * np.sqrt(m_k))
        c1, s1, c3, s3 = np.cos(t1), np.sin(t1), np.cos(t3), np.sin(t3)
        u = c1 * px + s1 * py
        t23 = np.arctan2((-geom.a3 - geom.a2 * c3) * pz - u * (geom.d4 - geom.a2 * s3),
                         (geom.a2 * s3 - geom.d4) * pz + (geom.a3 + geom.a2 * c3) * u)
    q = wrap_angle(np.stack([t1, t23 - t3, t3], axis=-1))
    q[(m_rho < 0) | (m_k < 0)] = np.nan
    return q


def analytic_ik(geom: Geometry, p_m: np.ndarray, branches=BRANCHES) -> AnalyticIKResult:
    """All requested closed-form solutions of targets p_m (N, 3) or (3,) [m].

    Args:
        geom: arm lengths.
        p_m: wrist-centre targets in the base frame [m].
        branches: labels to solve for (default all four, in ``BRANCHES`` order).
    """
    p = np.atleast_2d(np.asarray(p_m, dtype=float))
    signs = branch_signs(geom)
    q = np.stack([solve_signs(geom, p, *signs[b]) for b in branches], axis=1)
    m_rho, m_k = reachability_margins(geom, p)
    return AnalyticIKResult(q, tuple(branches), (m_rho >= 0) & (m_k >= 0))


def analytic_ik_branch(geom: Geometry, p_m: np.ndarray, branch: str) -> np.ndarray:
    """The closed-form solution on one branch, (N, 3) [rad] (NaN where unreachable)."""
    signs = branch_signs(geom)
    return solve_signs(geom, np.atleast_2d(p_m), *signs[branch])
