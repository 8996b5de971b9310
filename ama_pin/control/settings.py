"""Typed settings of the controllers, with the defaults documented in docs/controllers.md."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


AT_LIMIT = 1.0 - 1e-4
"""|Δu| ≥ AT_LIMIT · Δu_max (or |u| ≥ AT_LIMIT · u_max) counts as sitting on that limit: the
controllers' saturation flags and the run metrics' saturation fractions use this one threshold."""


@dataclass(frozen=True)
class LimitSettings:
    """The actuator limits of paper Eq. 22, per joint.

    Attributes:
        torque_limit_nm: |u| ≤ this [N·m].
        slew_limit_nm: |Δu| = |u(k) − u(k−1)| ≤ this per control step [N·m].
    """

    torque_limit_nm: float = 10.0
    slew_limit_nm: float = 0.05


@dataclass(frozen=True)
class MPCSettings:
    """Horizons, move blocking and weights of the MPC (paper Eq. 17–23).

    Attributes:
        dt_s: prediction period T [s] (the control period).
        prediction_steps: Np.
        move_blocks: lengths of the blocks of steps over which Δu is held constant; their sum is
            the span of the free moves (≤ Np). ``(1,) * Nc`` is the paper's plain control horizon
            Nc (Δu = 0 after Nc steps). Default: 7 blocks (5, 5, 5, 5, 10, 10, 20) over Np = 60.
        weight_q: Q on the joint-position error, per joint [1/rad²].
        weight_dq: Q on the joint-velocity error, per joint [s²/rad²].
        weight_du: R on each Δu step, per joint [1/(N·m)²].
        max_iter: ProxQP iteration limit (reaching it counts as a QP failure).
        eps_abs: ProxQP absolute tolerance (on the Δu/Δu_max-scaled problem).
        velocity_filter_hz: cut-off of the first-order filter on the measured q̇ the MPC uses
            [Hz]; 0 disables it.
        linearisation: "jacobian" (∂q̈/∂q, ∂q̈/∂q̇ of the model in A) or "frozen" (the paper's
            Eq. 18: A = double integrator, the nonlinear terms frozen at the current state).
        torque_rows: "block_ends" (the torque limit as rows at the last step of each move block:
            Δu is constant within a block, so u is affine in the step there and these rows bound u
            on every step of the horizon — the same feasible set, ~5× faster to solve) or
            "every_step" (one row per step and joint, 3 Np rows).
    """

    dt_s: float = 0.01
    prediction_steps: int = 60
    move_blocks: tuple[int, ...] = (5, 5, 5, 5, 10, 10, 20)
    weight_q: tuple[float, float, float] = (1.0e6, 1.0e6, 1.0e6)
    weight_dq: tuple[float, float, float] = (1.0e2, 1.0e2, 1.0e2)
    weight_du: tuple[float, float, float] = (1.0e2, 1.0e2, 1.0e2)
    max_iter: int = 200
    eps_abs: float = 1.0e-7
    velocity_filter_hz: float = 0.0
    linearisation: str = "jacobian"
    torque_rows: str = "block_ends"


@dataclass(frozen=True)
class CompensatorSettings:
    """The RBF compensator of f0 (paper Eq. 24–29) and its online law.

    Attributes:
        online_gain: normalised-gradient (NLMS) step γ of the online weight update (0 = frozen).
        output_limit_nm: |f̂0_i| ≤ this [N·m] (the estimate is clipped).
        weight_limit: the online law projects each weight into [−limit, limit] [N·m].
    """

    online_gain: float = 0.2
    output_limit_nm: float = 8.0
    weight_limit: float = 20.0


@dataclass(frozen=True)
class DOBSettings:
    """The disturbance observer (generalised-momentum form, first order).

    Attributes:
        bandwidth_hz: observer pole [Hz] (the estimate is a first-order lag of the true residual).
        output_limit_nm: |d̂_i| ≤ this [N·m].
    """

    bandwidth_hz: float = 4.0
    output_limit_nm: float = 2.0


@dataclass(frozen=True)
class ControllerSettings:
    """Everything a controller needs besides the model and the compensator weights.

    Attributes:
        limits: the actuator limits (Eq. 22).
        mpc: MPC horizons and weights.
        ctc_alpha_rad_s: α of the CTC law (Eq. 27): k_p = α² I, k_v = 2α I [rad/s].
        ctc_velocity_filter_hz: cut-off of the first-order filter on the q̇ the CTC law
            differentiates against (k_v ė) [Hz]; 0 disables it.
        ctc_error_limit_rad: the CTC's position error is clipped to ± this in the law (a
            saturated outer loop: a far larger error asks for torques the slew limit cannot
            deliver, and the clipped law then winds up) [rad]; 0 disables it.
        ctc_rate_error_limit_rad_s: the same for the velocity error [rad/s]; 0 disables it.
        ctc_estimate_filter_hz: cut-off of a first-order filter on the f̂ the CTC law subtracts
            (the online RBF estimate follows the noise of the finite-differenced q̇) [Hz];
            0 disables it.
        ctc_feedback_filter_hz: cut-off of a first-order filter on the noise-driven part of the
            CTC torque, (M0 − Θ)(−k_v ė − k_p e) − f̂, before the slew and torque clips (encoder
            noise through k_p, k_v and the inertia; the reference feed-forward is not filtered)
            [Hz]; 0 disables it.
        compensator: RBF compensator settings.
        dob: disturbance observer settings.
        base_feedforward: when the measurement carries the drone base's state, add the torque
            its motion exerts on the arm (gravity in the tilted base, the base's acceleration
            and rotation; Pinocchio's floating-base RNEA on the nominal arm) to the model
            (:mod:`ama_pin.control.base_feedforward`).
    """

    limits: LimitSettings = field(default_factory=LimitSettings)
    mpc: MPCSettings = field(default_factory=MPCSettings)
    ctc_alpha_rad_s: float = 15.0
    ctc_velocity_filter_hz: float = 20.0
    ctc_error_limit_rad: float = 0.05
    ctc_rate_error_limit_rad_s: float = 0.5
    ctc_estimate_filter_hz: float = 0.0
    ctc_feedback_filter_hz: float = 0.0
    compensator: CompensatorSettings = field(default_factory=CompensatorSettings)
    dob: DOBSettings = field(default_factory=DOBSettings)
    base_feedforward: bool = True


def first_order_gain(cutoff_hz: float, dt_s: float) -> float:
    """Discrete gain λ of y ← y + λ (x − y) for a first-order low-pass (1 if cutoff ≤ 0)."""
    if cutoff_hz <= 0.0:
        return 1.0
    return float(1.0 - np.exp(-2.0 * np.pi * cutoff_hz * dt_s))
