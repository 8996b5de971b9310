"""A wrist-centre path fixed in the world, re-planned in the arm's base frame at every control step.

The Bézier path (timed as in :func:`~ama_pin.planning.reference.make_joint_reference`) is given in
the world. At step k the measured drone base state (pose, velocity, acceleration, a
:class:`~ama_pin.core.protocols.BaseEstimate`) is carried forward over the horizon — with its
as the free response of the drone's hover loop (:meth:`WorldFixedReference.predicted_base`) — and for
every row j = k … k + H

    arm base A = base ∘ mount:  R_A, o_A, ω, ω̇ (world),  d = p_w − o_A,
    p_A = R_Aᵀ d,   ṗ_A = R_Aᵀ (ḋ − ω × d),   p̈_A = R_Aᵀ (d̈ − ω̇ × d − 2 ω × ḋ + ω × (ω × d)),

then the IK on the reference's branch (the RBF modules + the Newton refinement, branch kept),
q̇ = J⁻¹ ṗ_A and q̈ = J⁻¹ (p̈_A − J̇ q̇) (closed-form Jacobians of :mod:`ama_pin.model.kinematics`).
The base's velocity and acceleration thus enter the joint reference itself: the controller tracks
where the wrist must be *and how it must move* to stay still in the world.

It implements :class:`~ama_pin.core.protocols.MovingReference`: rows < k keep the plan made at
their own step (the base-frame reference that was tracked, for metrics and figures).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ama_pin.core.errors import UnreachableTarget
from ama_pin.core.protocols import BaseEstimate, JointReference
from ama_pin.model.aerial import DEFAULT_BASE_POSE, MOUNT_IN_DRONE
from ama_pin.model.kinematics import (branch_of, position_jacobian_closed_form,
                                      position_jacobian_drift_closed_form)
from ama_pin.planning.base_prediction import make_base_prediction, world_rates
from ama_pin.planning.bezier import BezierCurve, TimeLaw, sample_path
from ama_pin.planning.ik.solve import check_reachable, solve_ik

__all__ = ["hover_arm_base", "world_path_from_base", "WorldFixedReference"]

def hover_arm_base(mount: pin.SE3 = MOUNT_IN_DRONE) -> pin.SE3:
    """Placement of the arm base in the world when the drone hovers still (world ← arm base)."""
    return pin.XYZQUATToSE3(DEFAULT_BASE_POSE) * mount


def world_path_from_base(p_base_m: np.ndarray, mount: pin.SE3 = MOUNT_IN_DRONE) -> np.ndarray:
    """Points (N, 3) given in the arm base frame at hover, in the world [m] (the world-fixed
    copy of a base-frame path; also the world reference of a base-frame run's metrics)."""
    pose = hover_arm_base(mount)
    return np.asarray(p_base_m, float) @ pose.rotation.T + pose.translation


class WorldFixedReference:
    """A world-fixed wrist path tracked from the moving base (a MovingReference).

    Args:
        arm: the arm (geometry for the IK and Jacobians).
        control_points_world_m: Bézier control points of the wrist centre in the world [m].
        duration_s, dt_s, time_law: the timing (as :func:`make_joint_reference`).
        branch: the IK branch the plan stays on.
        modules: the RBF IK modules (:func:`~ama_pin.planning.ik.rbf_ik.load_rbf_ik`).
        horizon_steps: rows re-planned per step (the MPC's prediction horizon + 1).
        prediction: the base over the horizon, "fitted" (an oscillator per axis fitted online
            to the measured base states) or "hover-loop" (one fixed oscillator back to hover),
            or a prediction object (:mod:`ama_pin.planning.base_prediction`).
        base_rates: feed the base's velocity and acceleration forward into q̇, q̈ (False: only
            its pose; the reference's rates are then those of the path seen from a still base).
        mount: arm base in the drone base-link frame.
    """

    def __init__(self, arm, control_points_world_m, duration_s: float, dt_s: float, branch: str,
                 modules, horizon_steps: int = 61, prediction="fitted",
                 base_rates: bool = True, time_law: str = "quintic",
                 mount: pin.SE3 = MOUNT_IN_DRONE):
        samples = sample_path(BezierCurve(control_points_world_m), TimeLaw(duration_s, time_law),
                              dt_s)
        self.geometry, self.branch, self.modules = arm.geometry, branch, modules
        self.horizon_steps = int(horizon_steps)
        self.prediction = (make_base_prediction(prediction) if isinstance(prediction, str)
                           else prediction)
        self.base_rates, self.mount = bool(base_rates), mount
        self.t_s = samples.t_s
        self.world_m, self.world_v_m_s, self.world_a_m_s2 = samples.p_m, samples.v_m_s, samples.a_m_s2
        n = len(self.t_s)
        self.q_rad, self.dq_rad_s, self.ddq_rad_s2 = (np.zeros((n, 3)) for _ in range(3))
        self.wrist_m = np.zeros((n, 3))
        self._dt = float(dt_s)
        hover = BaseEstimate(0.0, DEFAULT_BASE_POSE.copy(), np.zeros(6), np.zeros(6))
        self._plan(0, n, hover)

    @property
    def dt_s(self) -> float:
        """The sample period [s]."""
        return self._dt

    def __len__(self) -> int:
        return len(self.t_s)

    def update(self, k: int, base: BaseEstimate) -> None:
        """Re-plan rows k … k + horizon from the base state measured at step k (k = 0 starts a
        run: the prediction forgets earlier runs)."""
        if k == 0:
            self.prediction.reset()
        self.prediction.observe(base)
        self._plan(k, min(k + self.horizon_steps, len(self)), base)

    def snapshot(self) -> JointReference:
        """The rows as planned so far, as a read-only :class:`JointReference` (for logs)."""
        arrays = [a.copy() for a in (self.t_s, self.q_rad, self.dq_rad_s, self.ddq_rad_s2,
                                     self.wrist_m)]
        for a in arrays:
            a.setflags(write=False)
        return JointReference(*arrays, branch=self.branch)

    # -- planning -------------------------------------------------------------------------
    def predicted_base(self, rows: np.ndarray, base: BaseEstimate) -> tuple[np.ndarray, ...]:
        """The base predicted from ``base`` to each row's time: (p, R, ṗ, p̈, ω, ω̇) in the world,
        arrays with a leading axis of len(rows).

        The base's deviation from its hover setpoint (position offset δp, attitude
        δθ = log(R R_hoverᵀ)) is predicted by ``self.prediction`` (an oscillator per axis from
        the measured deviation and rate, :mod:`ama_pin.planning.base_prediction`).
        ``base_rates=False`` keeps the measured pose on every row with zero rates.
        """
        p_b, rot_b = world_rates(base)[:2]
        n = len(rows)
        if not self.base_rates:
            z = np.zeros((n, 3))
            return np.tile(p_b, (n, 1)), np.tile(rot_b, (n, 1, 1)), z, z, z, z
        tau = np.maximum(self.t_s[rows] - base.t_s, 0.0)
        hover = pin.XYZQUATToSE3(DEFAULT_BASE_POSE)
        d, dd, ddd = self.prediction.deviation(base, tau)
        rots = np.array([pin.exp3(x) @ hover.rotation for x in d[:, 3:]])
        return (hover.translation + d[:, :3], rots, dd[:, :3], ddd[:, :3], dd[:, 3:],
                ddd[:, 3:])

    def arm_base_targets(self, rows: np.ndarray, base: BaseEstimate
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Target position, velocity, acceleration (n, 3) in the arm base frame for ``rows``,
        with the base predicted from ``base`` to each row's time [m, m/s, m/s²]."""
        pos, rots, dpos, ddpos, w, dw = self.predicted_base(rows, base)
        r_arm = rots @ self.mount.rotation                                   # (n, 3, 3)
        r_m = rots @ self.mount.translation                                  # R_b t_m (n, 3)
        o_arm = pos + r_m
        do_arm = dpos + np.cross(w, r_m)
        ddo_arm = ddpos + np.cross(dw, r_m) + np.cross(w, np.cross(w, r_m))
        d = self.world_m[rows] - o_arm
        dd = self.world_v_m_s[rows] - do_arm
        ddd = self.world_a_m_s2[rows] - ddo_arm
        p = np.einsum("nji,nj->ni", r_arm, d)
        v = np.einsum("nji,nj->ni", r_arm, dd - np.cross(w, d))
        a = np.einsum("nji,nj->ni", r_arm, ddd - np.cross(dw, d) - 2.0 * np.cross(w, dd)
                      + np.cross(w, np.cross(w, d)))
        return p, v, a

    def _plan(self, start: int, stop: int, base: BaseEstimate) -> None:
        rows = np.arange(start, stop)
        if rows.size == 0:
            return
        p, v, a = self.arm_base_targets(rows, base)
        geom = self.geometry
        check_reachable(geom, p, self.t_s[rows])
        q = solve_ik(geom, p, self.branch, method="refined", modules=self.modules)
        previous = self.q_rad[start] if start > 0 else None
        if previous is not None:   # continuous with the last plan: no 2π jumps
            q += 2.0 * np.pi * np.round((previous - q[0]) / (2.0 * np.pi))
        q = np.unwrap(q, axis=0)
        off = np.flatnonzero(np.asarray(branch_of(geom, q)) != self.branch)
        if off.size:
            i = rows[off[0]]
            raise UnreachableTarget("reference", f"the world-fixed path leaves branch "
                                    f"{self.branch} at t = {self.t_s[i]:.3f} s (arm-base point "
                                    f"{np.round(p[off[0]], 5).tolist()} m)", "argument")
        jac = position_jacobian_closed_form(geom, q)
        dq = np.linalg.solve(jac, v[..., None])[..., 0]
        drift = position_jacobian_drift_closed_form(geom, q, dq)
        ddq = np.linalg.solve(jac, (a - drift)[..., None])[..., 0]
        self.q_rad[rows], self.dq_rad_s[rows], self.ddq_rad_s2[rows] = q, dq, ddq
        self.wrist_m[rows] = p
