"""Typed settings of the controllers, with the defaults documented in docs/controllers.md."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ama_pin.core.errors import ConfigError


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
class OffsetFreeSettings:
    """The offset-free MPC (``ofmpc``, :mod:`ama_pin.control.ofmpc`): its disturbance observers
    and its own MPC weights (the horizons, blocks, limits and QP are ``ControllerSettings.mpc``'s).

    Attributes:
        bandwidth_hz: pole of the input-disturbance observer, per joint [Hz].
        output_limit_nm: |d̂_i| ≤ this [N·m] (the whole torque range: the observer carries all of
            the model error, gravity included).
        bumpless_start: start the estimate at d̂_0 = n0(q0, q̇0) − u(−1), the disturbance with
            which the model holds the start with the torque held (False: d̂_0 = 0).
        velocity_disturbance: also estimate an output disturbance on the measured velocity
            (q̇_meas = q̇ + d_v, from the positions) and feed the controller q̇_meas − d̂_v.
        velocity_bandwidth_hz: pole of that velocity-disturbance observer, per joint [Hz].
        weight_q: Q on the joint-position error, per joint [1/rad²].
        weight_dq: Q on the joint-velocity error, per joint [s²/rad²].
        weight_du: R on each Δu step, per joint [1/(N·m)²].
        prediction_steps: its own Np (the shared ``ControllerSettings.mpc`` keeps the paper's).
        move_blocks: its own move blocks (their sum ≤ ``prediction_steps``).

    The defaults are those ``ama tune --controller ofmpc`` gives on ``standard`` at the
    documented budget (docs/controllers.md).
    """

    bandwidth_hz: tuple[float, float, float] = (5.54, 35.1, 28.7)
    output_limit_nm: float = 10.0
    bumpless_start: bool = True
    velocity_disturbance: bool = False
    velocity_bandwidth_hz: tuple[float, float, float] = (5.0, 5.0, 5.0)
    weight_q: tuple[float, float, float] = (2.93e6, 2.93e6, 2.93e6)
    weight_dq: tuple[float, float, float] = (6610.0, 6610.0, 6610.0)
    weight_du: tuple[float, float, float] = (320.0, 320.0, 320.0)
    prediction_steps: int = 60
    move_blocks: tuple[int, ...] = (5, 5, 5, 5, 10, 10, 20)


@dataclass(frozen=True)
class CompensatedMPCSettings:
    """A compensated MPC's own run settings (``mpc+rbf``; ``mpc+rbf+dob`` adds its observer's
    pole): what ``ama tune`` searches, in place of the shared ``ControllerSettings.mpc`` and
    ``compensator.online_gain`` when that controller runs (:func:`run_settings`). The shared
    values stay the paper's: the plain ``mpc`` and the compensator's training run on them
    (:func:`shared_run_settings`), so tuning these leaves every compensator's key alone.

    Attributes:
        prediction_steps: Np.
        move_blocks: the move blocks (their sum ≤ Np).
        weight_q: Q on the joint-position error, per joint [1/rad²].
        weight_dq: Q on the joint-velocity error, per joint [s²/rad²].
        weight_du: R on each Δu step, per joint [1/(N·m)²].
        online_gain: the RBF's NLMS step γ (0 = frozen).
    """

    # untuned, the shared (the paper's) values
    prediction_steps: int = MPCSettings.prediction_steps
    move_blocks: tuple[int, ...] = MPCSettings.move_blocks
    weight_q: tuple[float, float, float] = MPCSettings.weight_q
    weight_dq: tuple[float, float, float] = MPCSettings.weight_dq
    weight_du: tuple[float, float, float] = MPCSettings.weight_du
    online_gain: float = CompensatorSettings.online_gain


@dataclass(frozen=True)
class CompensatedDOBMPCSettings(CompensatedMPCSettings):
    """``mpc+rbf+dob``'s own run settings: those of :class:`CompensatedMPCSettings` and

    Attributes:
        dob_bandwidth_hz: the disturbance observer's pole [Hz] (in place of ``dob.bandwidth_hz``).
    """

    dob_bandwidth_hz: float = 4.0


@dataclass(frozen=True)
class CompensatedCTCSettings:
    """``ctc+rbf``'s own run settings, in place of the shared ``ctc_alpha_rad_s``,
    ``ctc_velocity_filter_hz`` and ``compensator.online_gain`` (as :class:`CompensatedMPCSettings`).

    Attributes:
        alpha_rad_s: α of the CTC law [rad/s].
        velocity_filter_hz: the q̇ filter of the CTC law [Hz]; 0 disables it.
        online_gain: the RBF's NLMS step γ.
    """

    alpha_rad_s: float = 15.0
    velocity_filter_hz: float = 20.0
    online_gain: float = CompensatorSettings.online_gain


@dataclass(frozen=True)
class PIDSettings:
    """PID with gravity compensation (``pid``, :mod:`ama_pin.control.pid`).

    The gains come from a rule on the controller's model, not from runs: per joint i, with J_i the
    model's inertia M_ii at the start pose, the closed loop J s³ + K_d s² + K_p s + K_i of the
    double integrator has a triple pole at −ω: K_p = 3 J ω², K_d = 3 J ω, K_i = J ω³.

    Attributes:
        bandwidth_rad_s: ω [rad/s].
        velocity_filter_hz: first-order filter on the measured q̇ in the D term [Hz]; 0 disables it.

    The defaults are those ``ama tune --controller pid`` gives on ``standard`` at the documented
    budget (docs/controllers.md).
    """

    bandwidth_rad_s: float = 16.9
    velocity_filter_hz: float = 12.0


STATE_ESTIMATORS = ("none", "kalman", "kinematic")
"""The values of ``StateEstimatorSettings.kind``."""


@dataclass(frozen=True)
class StateEstimatorSettings:
    """The joint-state estimator in front of every controller (:mod:`ama_pin.control.state_estimator`).

    Attributes:
        kind: "none" (the controllers see the decoded measurement, the default), "kinematic"
            (see ``jerk_sigma_rad_s3``) or "kalman" (a steady-state Kalman filter per joint on
            (q, q̇, model-acceleration error) driven by the controller's own model acceleration;
            the measurement noise comes from the sensor, not from here).
        jerk_psd: white-noise spectral density of the rate of change of the model's
            acceleration error [(rad/s³)²·s] — how fast what the controller's model (with its
            compensation) misses may change. Chosen against the plant's true state on training
            seeds, not on tracking (docs/controllers.md).
        jerk_sigma_rad_s3: "kinematic" only (a model-free α-β-γ filter per joint on the
            position alone, :mod:`ama_pin.control.kinematic_filter`): σ of the jerk held over a
            control period [rad/s³]. Chosen against the plant's true state on training seeds.
    """

    kind: str = "none"
    jerk_psd: float = 100.0
    jerk_sigma_rad_s3: float = 100.0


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
        kernel: "auto" (the default: "compiled" where it can run, else "python"), "python"
            (the numpy step, the oracle) or "compiled" (the same step as compiled kernels,
            :mod:`ama_pin.control.kernels`; needs numba, or its module built). The base
            feed-forward and a moving reference's re-planned rows enter before the kernel, so
            both kernels support them.
        base_feedforward: when the measurement carries the drone base's state, add the torque
            its motion exerts on the arm (gravity in the tilted base, the base's acceleration
            and rotation; Pinocchio's floating-base RNEA on the nominal arm) to the model
            (:mod:`ama_pin.control.base_feedforward`).
        ofmpc: the offset-free MPC's disturbance observers and MPC weights.
        pid: PID with gravity compensation.
        state_estimator: the joint-state estimator in front of the controller (default none).
        mpc_rbf, mpc_rbf_dob, ctc_rbf: the compensated controllers' own run settings
            (:class:`CompensatedMPCSettings`, :class:`CompensatedCTCSettings`); their defaults
            are what ``ama tune`` gives on ``standard`` at the documented budget, while ``mpc``,
            ``compensator``, ``dob`` and ``ctc_*`` keep the paper's settings, the ones the
            shipped compensators were trained under.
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
    kernel: str = "auto"
    base_feedforward: bool = True
    ofmpc: OffsetFreeSettings = field(default_factory=OffsetFreeSettings)
    pid: PIDSettings = field(default_factory=PIDSettings)
    state_estimator: StateEstimatorSettings = field(default_factory=StateEstimatorSettings)
    mpc_rbf: CompensatedMPCSettings = field(default_factory=lambda: TUNED_MPC_RBF)
    mpc_rbf_dob: CompensatedDOBMPCSettings = field(default_factory=lambda: TUNED_MPC_RBF_DOB)
    ctc_rbf: CompensatedCTCSettings = field(default_factory=lambda: TUNED_CTC_RBF)


TUNED_MPC_RBF = CompensatedMPCSettings(
    prediction_steps=40, move_blocks=(4, 4, 4, 4, 6, 8, 10), weight_q=(3.17e6,) * 3,
    weight_dq=(145.0,) * 3, weight_du=(1.11,) * 3, online_gain=0.433)
"""``mpc+rbf``'s shipped run settings: what ``ama tune --controller mpc+rbf`` gives on ``standard``
at the documented budget."""
TUNED_MPC_RBF_DOB = CompensatedDOBMPCSettings(
    prediction_steps=60, move_blocks=(5, 5, 5, 5, 10, 10, 20), weight_q=(5.68e6,) * 3,
    weight_dq=(18.1,) * 3, weight_du=(5.8,) * 3, online_gain=0.282, dob_bandwidth_hz=4.09)
"""``mpc+rbf+dob``'s shipped run settings (as :data:`TUNED_MPC_RBF`)."""
TUNED_CTC_RBF = CompensatedCTCSettings(alpha_rad_s=15.4, velocity_filter_hz=37.8,
                                       online_gain=0.586)
"""``ctc+rbf``'s shipped run settings (as :data:`TUNED_MPC_RBF`)."""


def run_settings(settings: ControllerSettings, controller: str) -> ControllerSettings:
    """The settings ``controller`` runs with: for ``ofmpc``, ``mpc+rbf``, ``mpc+rbf+dob`` and
    ``ctc+rbf`` their own settings (``settings.ofmpc``, ``.mpc_rbf``, ``.mpc_rbf_dob``,
    ``.ctc_rbf``) written into the shared fields the controllers read (``mpc`` weights and
    horizon, ``compensator.online_gain``, ``dob.bandwidth_hz``, ``ctc_*``); for the others
    ``settings`` unchanged. Applying it twice changes nothing more."""
    if controller == "ofmpc":
        of = settings.ofmpc
        return replace(settings, mpc=replace(
            settings.mpc, weight_q=tuple(of.weight_q), weight_dq=tuple(of.weight_dq),
            weight_du=tuple(of.weight_du), prediction_steps=int(of.prediction_steps),
            move_blocks=tuple(of.move_blocks)))
    if controller == "ctc+rbf":
        own = settings.ctc_rbf
        return replace(settings, ctc_alpha_rad_s=own.alpha_rad_s,
                       ctc_velocity_filter_hz=own.velocity_filter_hz,
                       compensator=replace(settings.compensator, online_gain=own.online_gain))
    if controller not in ("mpc+rbf", "mpc+rbf+dob"):
        return settings
    own = settings.mpc_rbf if controller == "mpc+rbf" else settings.mpc_rbf_dob
    out = replace(settings, mpc=replace(
        settings.mpc, weight_q=tuple(own.weight_q), weight_dq=tuple(own.weight_dq),
        weight_du=tuple(own.weight_du), prediction_steps=int(own.prediction_steps),
        move_blocks=tuple(own.move_blocks)),
        compensator=replace(settings.compensator, online_gain=own.online_gain))
    if controller == "mpc+rbf+dob":
        out = replace(out, dob=replace(settings.dob, bandwidth_hz=own.dob_bandwidth_hz))
    return out


def shared_run_settings(settings: ControllerSettings) -> ControllerSettings:
    """``settings`` with the compensated controllers' own run settings set to the shared ones
    (``mpc``, ``compensator.online_gain``, ``dob.bandwidth_hz``, ``ctc_*``): they then run as the
    paper's structure does, on the settings the compensator's training is keyed by (the
    training runs them so)."""
    m, gain = settings.mpc, settings.compensator.online_gain
    shared = dict(prediction_steps=m.prediction_steps, move_blocks=tuple(m.move_blocks),
                  weight_q=tuple(m.weight_q), weight_dq=tuple(m.weight_dq),
                  weight_du=tuple(m.weight_du), online_gain=gain)
    return replace(settings, mpc_rbf=CompensatedMPCSettings(**shared),
                   mpc_rbf_dob=CompensatedDOBMPCSettings(
                       **shared, dob_bandwidth_hz=settings.dob.bandwidth_hz),
                   ctc_rbf=CompensatedCTCSettings(settings.ctc_alpha_rad_s,
                                                  settings.ctc_velocity_filter_hz, gain))


REFERENCE_PERIOD_S = 0.01
"""The control period the defaults are tuned for (the paper's 100 Hz)."""


def for_control_period(settings: ControllerSettings, dt_s: float,
                       reference_period_s: float = REFERENCE_PERIOD_S) -> ControllerSettings:
    """``settings`` (tuned at ``reference_period_s``) carried to the control period ``dt_s``.

    With r = reference_period_s / dt_s (500 Hz: 5, 1 kHz: 10) the same physical controller:

    - the horizon and the move blocks keep their length in time: Np · r steps, each block r
      times longer (the number of QP variables is unchanged);
    - the slew limit keeps its rate: Δu_max / r per step (0.05 N·m per 10 ms = 5 N·m/s);
    - the cost keeps its continuous-time meaning, ∫ eᵀQe dt + ∫ u̇ᵀR u̇ dt: Q per step / r,
      R per step × r (Σ Δu² R over r times more, r times smaller steps), the own run
      settings of ``ofmpc`` and the compensated controllers alike (their horizons too);
    - the NLMS gain keeps its time constant T/γ: γ / r (the own online gains alike).

    Filters and the observer are specified in Hz and need nothing. ``dt_s`` must divide the
    reference period into a whole number of steps.

    Raises:
        ConfigError: r is not a whole number ≥ 1 (within 1e-9).
    """
    ratio = reference_period_s / dt_s
    r = int(round(ratio))
    if r < 1 or abs(ratio - r) > 1e-9 * ratio:
        raise ConfigError("control_period_s", f"expected {reference_period_s} s divided by a "
                          f"whole number (0.01, 0.005, 0.002, 0.001 …), got {dt_s}", "scenario")
    mpc = replace(settings.mpc, dt_s=float(dt_s))
    if r == 1:
        return replace(settings, mpc=mpc)
    mpc = replace(mpc, prediction_steps=mpc.prediction_steps * r,
                  move_blocks=tuple(int(b) * r for b in mpc.move_blocks),
                  weight_q=tuple(w / r for w in mpc.weight_q),
                  weight_dq=tuple(w / r for w in mpc.weight_dq),
                  weight_du=tuple(w * r for w in mpc.weight_du))
    limits = replace(settings.limits, slew_limit_nm=settings.limits.slew_limit_nm / r)
    comp = replace(settings.compensator, online_gain=settings.compensator.online_gain / r)
    own = {name: _own_for_period(getattr(settings, name), r)
           for name in ("ofmpc", "mpc_rbf", "mpc_rbf_dob", "ctc_rbf")}
    return replace(settings, mpc=mpc, limits=limits, compensator=comp, **own)


def _own_for_period(own, r: int):
    """A controller's own run settings carried to r steps per reference period (as
    :func:`for_control_period` carries the shared ones)."""
    changes = {}
    if hasattr(own, "weight_q"):
        changes.update(weight_q=tuple(w / r for w in own.weight_q),
                       weight_dq=tuple(w / r for w in own.weight_dq),
                       weight_du=tuple(w * r for w in own.weight_du),
                       prediction_steps=own.prediction_steps * r,
                       move_blocks=tuple(int(b) * r for b in own.move_blocks))
    if hasattr(own, "online_gain"):
        changes["online_gain"] = own.online_gain / r
    return replace(own, **changes)


def first_order_gain(cutoff_hz: float, dt_s: float) -> float:
    """Discrete gain λ of y ← y + λ (x − y) for a first-order low-pass (1 if cutoff ≤ 0)."""
    if cutoff_hz <= 0.0:
        return 1.0
    return float(1.0 - np.exp(-2.0 * np.pi * cutoff_hz * dt_s))
