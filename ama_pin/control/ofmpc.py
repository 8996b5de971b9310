"""Offset-free MPC (``ofmpc``): the paper's MPC with an estimated constant input disturbance, no RBF.

The standard offset-free construction of the MPC literature: the prediction model is augmented
with a constant input disturbance d,

    M0 q̈ + n0(q, q̇) = u + d,      d(k+1) = d(k),

d is estimated from the measured state by an observer, and the estimate d̂ is fed into the
prediction as a known torque held over the horizon (the MPC's ``tau_extra``,
:class:`~ama_pin.control.mpc.MPCController`). A constant model error or load then leaves no
steady-state offset, which plain MPC (no integral action) cannot avoid.

The observer is the project's :class:`~ama_pin.control.dob.DisturbanceObserver` fed with the
one-step prediction error of the velocity: with q̇ measured, the augmented model's velocity
prediction is q̇⁻_k = q̇_{k−1} + T M0⁻¹(u_{k−1} − n0(x̄) + d̂_{k−1}), and

    d̂_k = d̂_{k−1} + λ (M0/T)(q̇_k − q̇⁻_k) = d̂_{k−1} + λ (f0_meas,k − d̂_{k−1}),

the Luenberger observer of the augmented model with the velocity state reset to its measurement
and gain L_d = λ M0/T on d (λ = 1 − e^{−2π f_c T}, f_c = ``OffsetFreeSettings.bandwidth_hz``);
f0_meas is :func:`~ama_pin.control.estimation.measured_residual`. No compensator, no Θ: the MPC's
inertia is the model's own.
"""

from __future__ import annotations

from ama_pin.control.dob import DisturbanceObserver
from ama_pin.control.estimation import UncertaintyEstimator
from ama_pin.control.kernels import CompiledEstimator, use_compiled
from ama_pin.control.mpc import MPCController
from ama_pin.control.settings import ControllerSettings, DOBSettings
from ama_pin.model.dynamics import Dynamics

__all__ = ["offset_free_observer", "make_offset_free_mpc"]


def offset_free_observer(dynamics: Dynamics, settings: ControllerSettings) -> UncertaintyEstimator:
    """The input-disturbance estimate d̂ of the offset-free MPC (an observer, no RBF)."""
    of = settings.ofmpc
    observer = DisturbanceObserver(DOBSettings(of.bandwidth_hz, of.output_limit_nm),
                                   settings.mpc.dt_s)
    return UncertaintyEstimator(dynamics, settings.mpc.dt_s, None, observer,
                                total_limit_nm=settings.limits.torque_limit_nm)


def make_offset_free_mpc(dynamics: Dynamics, settings: ControllerSettings,
                         name: str = "ofmpc", base_feedforward=None) -> MPCController:
    """The MPC of :mod:`ama_pin.control.mpc` with the disturbance estimate in its prediction
    (and, like every MPC of the family, the drone base's feed-forward when given); with
    the compiled kernel (``settings.kernel``) the observer's update is the compiled
    estimator's too."""
    estimator = offset_free_observer(dynamics, settings)
    if use_compiled(settings.kernel):
        estimator = CompiledEstimator(estimator)
    return MPCController(dynamics, settings, estimator, name, base_feedforward)
