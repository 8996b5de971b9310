"""Joint references: the upper layer's output, the lower layer's input."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ama_pin.core.errors import ConfigError, UnreachableTarget
from ama_pin.core.protocols import JointReference
from ama_pin.core.rms import rms
from ama_pin.model.kinematics import (branch_of, position_jacobian_closed_form,
                                      position_jacobian_drift_closed_form)
from ama_pin.model.robot import load_arm
from ama_pin.planning.bezier import BezierCurve, TimeLaw, sample_path
from ama_pin.planning.ik.store import ik_networks
from ama_pin.planning.ik.solve import check_branch, solve_ik

DEFAULT_BRANCH = "RD"
"""Branch of ``make_joint_reference(branch=None)``: the physically elbow-up solution (elbow above
the shoulder–wrist line, z0 up as in the model, gravity −z; that is β·γ > 0) with the shoulder on
the side γ > 0 (the wrist centre in front of the shoulder in the arm plane). It is region ⑤ of
the paper's Figure 5, the central parallelogram that contains q = 0; the model layer's
``branch_of`` (paper Table 3) labels it "RD". See docs/upper-layer.md, "Assumptions"."""

DEFAULT_SINGULAR_MARGIN_M = 0.005
"""A path sample closer than this to a singular surface (the β = 0 spheres |p| = reach min/max,
the γ = 0 cylinder ρ = d3) is rejected [m]: the joint rates blow up as 1/distance there."""

MAX_JOINT_STEP_RAD = 0.5
"""Largest joint change between two samples accepted as continuous [rad]."""


@dataclass(frozen=True)
class ReferenceBuild:
    """A joint reference with what it was built from.

    Attributes:
        reference: the :class:`JointReference` (derivatives as requested).
        v_m_s, a_m_s2: (N, 3) the Cartesian velocity / acceleration of the timed path (exact).
        dq_analytic_rad_s, ddq_analytic_rad_s2: (N, 3) J⁻¹ ṗ and J⁻¹ (p̈ − J̇ q̇).
        dq_numeric_rad_s, ddq_numeric_rad_s2: (N, 3) numerical differentiation of q_ref.
    """

    reference: JointReference
    v_m_s: np.ndarray
    a_m_s2: np.ndarray
    dq_analytic_rad_s: np.ndarray
    ddq_analytic_rad_s2: np.ndarray
    dq_numeric_rad_s: np.ndarray
    ddq_numeric_rad_s2: np.ndarray

    def derivative_error(self) -> dict[str, float]:
        """Max and RMS of numeric − analytic joint velocity [rad/s] and acceleration [rad/s²]."""
        ev = self.dq_numeric_rad_s - self.dq_analytic_rad_s
        ea = self.ddq_numeric_rad_s2 - self.ddq_analytic_rad_s2
        return {"dq_max_abs_rad_s": float(np.max(np.abs(ev))),
                "dq_rms_rad_s": rms(ev),
                "ddq_max_abs_rad_s2": float(np.max(np.abs(ea))),
                "ddq_rms_rad_s2": rms(ea),
                "dq_peak_rad_s": float(np.max(np.abs(self.dq_analytic_rad_s))),
                "ddq_peak_rad_s2": float(np.max(np.abs(self.ddq_analytic_rad_s2)))}


def check_path_clear(geom, t_s: np.ndarray, p_m: np.ndarray, margin_m: float) -> None:
    """Reject a sampled path that leaves the workspace or comes within ``margin_m`` of a
    singular surface; the error names the first offending time and point.

    On one branch the singular surfaces in the workspace are the two β = 0 spheres
    (|p| = reach_min_m, reach_max_m) and the γ = 0 cylinder (ρ = d3); a path that stays clear of
    them cannot cross det J = 0.
    """
    norm = np.linalg.norm(p_m, axis=1)
    rho = np.hypot(p_m[:, 0], p_m[:, 1])
    checks = [
        (norm < geom.reach_min_m, f"|p| < {geom.reach_min_m:.4f} m: inside the folded-elbow sphere (β = 0), outside the workspace"),
        (norm > geom.reach_max_m, f"|p| > {geom.reach_max_m:.4f} m: beyond the stretched arm (β = 0), outside the workspace"),
        (rho < geom.d3, f"px² + py² < d3² = {geom.d3:.4f}²: inside the shoulder cylinder (γ = 0), outside the workspace"),
        (norm < geom.reach_min_m + margin_m, f"within {margin_m} m of the inner singular sphere β = 0"),
        (norm > geom.reach_max_m - margin_m, f"within {margin_m} m of the outer singular sphere β = 0"),
        (rho < geom.d3 + margin_m, f"within {margin_m} m of the singular cylinder γ = 0 (ρ = d3)"),
    ]
    for bad, why in checks:
        idx = np.flatnonzero(bad)
        if idx.size:
            i = idx[0]
            raise UnreachableTarget("control_points_m", f"the path at t = {t_s[i]:.3f} s, point "
                                    f"{np.round(p_m[i], 5).tolist()} m, is {why}", "argument")


def sample_checked_path(control_points_m, duration_s: float, dt_s: float, geom,
                        time_law: str = "quintic",
                        singular_margin_m: float = DEFAULT_SINGULAR_MARGIN_M):
    """The wrist path sampled every ``dt_s`` (:func:`~ama_pin.planning.bezier.sample_path`),
    checked by geometry alone: inside the workspace and ``singular_margin_m`` [m] clear of the
    singular surfaces (:func:`check_path_clear`). It needs no IK networks, so a path that can
    never be tracked is refused before anything is trained.

    Raises:
        ConfigError: malformed control points, duration or step.
        UnreachableTarget: a sample outside the workspace or too close to a singular surface.
    """
    samples = sample_path(BezierCurve(control_points_m), TimeLaw(duration_s, time_law), dt_s)
    check_path_clear(geom, samples.t_s, samples.p_m, singular_margin_m)
    return samples


def build_joint_reference(control_points_m, duration_s: float, dt_s: float, branch: str | None = None,
                          arm=None, method: str = "refined", derivatives: str = "numerical",
                          time_law: str = "quintic",
                          singular_margin_m: float = DEFAULT_SINGULAR_MARGIN_M,
                          modules=None) -> ReferenceBuild:
    """Like :func:`make_joint_reference`, returning the analytic and numeric derivatives too."""
    arm = arm if arm is not None else load_arm()
    geom = arm.geometry
    branch = check_branch(DEFAULT_BRANCH if branch is None else branch)
    if derivatives not in ("numerical", "analytic"):
        raise ConfigError("derivatives", f"expected 'numerical' or 'analytic', got {derivatives!r}",
                          "argument")
    samples = sample_checked_path(control_points_m, duration_s, dt_s, geom, time_law,
                                  singular_margin_m)
    t, p = samples.t_s, samples.p_m

    if modules is None and method != "analytic":
        modules = ik_networks(arm)
    q = np.unwrap(solve_ik(geom, p, branch, method=method, modules=modules), axis=0)
    jumps = np.max(np.abs(np.diff(q, axis=0)), axis=1)
    labels = np.asarray(branch_of(geom, q))
    off = np.flatnonzero(labels != branch)
    if off.size or np.any(jumps > MAX_JOINT_STEP_RAD):
        i = off[0] if off.size else int(np.argmax(jumps > MAX_JOINT_STEP_RAD)) + 1
        raise UnreachableTarget("control_points_m", f"IK leaves branch {branch} or jumps at "
                                f"t = {t[i]:.3f} s, point {np.round(p[i], 5).tolist()} m", "argument")

    jac = position_jacobian_closed_form(geom, q)
    dq_a = np.linalg.solve(jac, samples.v_m_s[..., None])[..., 0]
    drift = position_jacobian_drift_closed_form(geom, q, dq_a)
    ddq_a = np.linalg.solve(jac, (samples.a_m_s2 - drift)[..., None])[..., 0]
    dq_n = np.gradient(q, dt_s, axis=0, edge_order=2)
    ddq_n = np.empty_like(q)
    ddq_n[1:-1] = (q[2:] - 2.0 * q[1:-1] + q[:-2]) / dt_s**2
    ddq_n[[0, -1]] = np.gradient(dq_n, dt_s, axis=0, edge_order=2)[[0, -1]]
    dq, ddq = (dq_n, ddq_n) if derivatives == "numerical" else (dq_a, ddq_a)
    arrays = [np.ascontiguousarray(a) for a in (t, q, dq, ddq, p)]
    for a in arrays:
        a.setflags(write=False)
    ref = JointReference(*arrays, branch=branch)
    return ReferenceBuild(ref, samples.v_m_s, samples.a_m_s2, dq_a, ddq_a, dq_n, ddq_n)


def make_joint_reference(control_points_m, duration_s: float, dt_s: float, branch: str | None = None,
                         arm=None, method: str = "refined", derivatives: str = "numerical",
                         time_law: str = "quintic",
                         singular_margin_m: float = DEFAULT_SINGULAR_MARGIN_M,
                         modules=None) -> JointReference:
    """The joint reference of a Bézier wrist-centre path (the upper layer's output).

    The path P(s(t)) (Bézier of the control points, smoothstep time law over ``duration_s``) is
    sampled every ``dt_s``, checked against the workspace and the singular surfaces, solved by IK
    on one branch (unwrapped: no 2π jump between samples) and differentiated.

    Args:
        control_points_m: (k + 1, 3) Bézier control points of the wrist centre [m], base frame.
        duration_s: T [s]; a multiple of ``dt_s``.
        dt_s: sample period [s] (the control period).
        branch: "LU", "LD", "RU", "RD"; None → :data:`DEFAULT_BRANCH`.
        arm: an :class:`~ama_pin.model.robot.Arm` (default: the package's arm).
        method: IK method, "refined" (RBF + Newton), "rbf" or "analytic".
        derivatives: "numerical" (the paper: finite differences of q_ref) or "analytic"
            (q̇ = J⁻¹ ṗ, q̈ = J⁻¹ (p̈ − J̇ q̇)).
        time_law: "quintic" or "septic" smoothstep.
        singular_margin_m: minimum distance to a singular surface [m].
        modules: the arm's :class:`~ama_pin.planning.ik.rbf_ik.RBFIK` (default: shipped, cached
            or trained on first use, :func:`~ama_pin.planning.ik.store.ik_networks`).

    Raises:
        ConfigError: malformed control points, duration or step.
        UnreachableTarget: a sample outside the workspace or too close to a singular surface
            (the message names its time and point).
    """
    return build_joint_reference(control_points_m, duration_s, dt_s, branch, arm, method,
                                 derivatives, time_law, singular_margin_m, modules).reference
