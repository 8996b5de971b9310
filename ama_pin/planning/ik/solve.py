"""One entry point for position IK on a branch: closed form, raw RBF, or RBF + refinement.

``method``:
- ``"analytic"``: the closed form (``ama_pin.planning.ik.analytic``), the reference.
- ``"rbf"``: the branch's trained RBF module alone (``ama_pin.planning.ik.rbf_ik``).
- ``"refined"``: the RBF guess refined by Newton steps on the FK inside the branch.
"""

from __future__ import annotations

import numpy as np

from ama_pin.core.errors import ConfigError, UnreachableTarget
from ama_pin.model.kinematics import BRANCHES, Geometry, wrist_position_closed_form
from ama_pin.planning.ik.analytic import analytic_ik_branch, reachability_margins
from ama_pin.planning.ik.rbf_ik import load_rbf_ik
from ama_pin.planning.ik.refine import RefineSettings, refine_closed_form

METHODS = ("analytic", "rbf", "refined")


def check_branch(branch: str) -> str:
    """``branch`` if it is one of LU / LD / RU / RD, else :class:`ConfigError`."""
    if branch not in BRANCHES:
        raise ConfigError("branch", f"expected one of {list(BRANCHES)}, got {branch!r}", "argument")
    return branch


def check_reachable(geom: Geometry, p_m: np.ndarray, t_s: np.ndarray | None = None) -> None:
    """Raise :class:`UnreachableTarget` naming the first target (and its time) that cannot be reached."""
    p = np.atleast_2d(p_m)
    m_rho, m_k = reachability_margins(geom, p)
    bad = np.flatnonzero((m_rho < 0) | (m_k < 0) | ~np.all(np.isfinite(p), axis=1))
    if bad.size:
        i = bad[0]
        at = f" at t = {t_s[i]:.3f} s" if t_s is not None else ""
        why = ("inside the cylinder px² + py² < d3² around z0" if m_rho[i] < 0
               else "outside the reachable shell (|p| beyond the folded/stretched elbow)")
        raise UnreachableTarget("target_m", f"point {np.round(p[i], 6).tolist()} m{at} is "
                                f"unreachable: {why}", "argument")


def solve_ik(geom: Geometry, p_m: np.ndarray, branch: str, method: str = "refined",
             modules=None, settings: RefineSettings = RefineSettings()) -> np.ndarray:
    """IK of targets (N, 3) [m] on ``branch`` → (N, 3) [rad] (wrapped around the branch centre).

    Args:
        geom: arm lengths.
        p_m: reachable targets (check with :func:`check_reachable` first).
        branch: "LU", "LD", "RU" or "RD".
        method: "analytic", "rbf" or "refined".
        modules: an :class:`~ama_pin.planning.ik.rbf_ik.RBFIK` (loaded from the shipped weights when
            None and the method needs it).
        settings: refinement settings.
    """
    check_branch(branch)
    p = np.atleast_2d(np.asarray(p_m, dtype=float))
    if method == "analytic":
        return analytic_ik_branch(geom, p, branch)
    if method not in METHODS:
        raise ConfigError("method", f"expected one of {list(METHODS)}, got {method!r}", "argument")
    if modules is None:
        modules = load_rbf_ik()
    q = modules.predict(p, branch)
    if method == "rbf":
        return q
    return refine_closed_form(geom, q, p, settings)[0]


def residual_m(geom: Geometry, q_rad: np.ndarray, p_m: np.ndarray) -> np.ndarray:
    """|p(q) − p*| (N,) [m] on the closed-form FK."""
    return np.linalg.norm(wrist_position_closed_form(geom, np.atleast_2d(q_rad)) - np.atleast_2d(p_m),
                          axis=1)
