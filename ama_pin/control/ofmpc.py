"""Offset-free MPC (``ofmpc``): the paper's MPC with an estimated constant disturbance, no RBF.

The standard offset-free construction of the MPC literature: the prediction model is augmented
with a constant input disturbance d,

    M0 q̈ + n0(q, q̇) = u + d,      d(k+1) = d(k),

d is estimated from the measured state by an observer, and the estimate d̂ is fed into the
prediction as a known torque held over the horizon (the MPC's ``tau_extra``,
:class:`~ama_pin.control.mpc.MPCController`). A constant model error or load then leaves no
steady-state offset, which plain MPC (no integral action) cannot avoid.

**Input disturbance.** The observer is fed with the one-step prediction error of the velocity:
with q̇ measured, the augmented model's velocity prediction is
q̇⁻_k = q̇_{k−1} + T M0⁻¹(u_{k−1} − n0(x̄) + d̂_{k−1}), and

    d̂_k = d̂_{k−1} + Λ (M0/T)(q̇_k − q̇⁻_k) = d̂_{k−1} + Λ (f0_meas,k − d̂_{k−1}),

the Luenberger observer of the augmented model with the velocity state reset to its measurement
and gain L_d = Λ M0/T on d, Λ = diag(λ_i), λ_i = 1 − e^{−2π f_i T} (f_i =
``OffsetFreeSettings.bandwidth_hz[i]``, one pole per joint); f0_meas is
:func:`~ama_pin.control.estimation.measured_residual`. |d̂_i| ≤ ``output_limit_nm``.

**Bumpless start.** d̂_0 is the disturbance with which the model holds the start with the torque
held before the run: d̂_0 = n0(q0, q̇0) − u(−1) (= G0(q0) − u(−1) at rest; the sign is the
project's f0 convention, docs/controllers.md), so the first prediction is the hold the arm is in,
not a jump of the model's gravity error.

**Output (velocity) disturbance**, optional (``velocity_disturbance = true``): the measured
velocity is modelled as the true one plus a slowly varying offset, q̇_meas = q̇ + d_v, with the
position measured unbiased. Over one period the mean true velocity is (q_k − q_{k−1})/T (exact
for a constant acceleration), so

    r_v,k = (q̇_meas,k + q̇_meas,k−1)/2 − (q_k − q_{k−1})/T,   d̂_v,k = d̂_v,k−1 + Λ_v (r_v,k − d̂_v,k−1)

with Λ_v from ``velocity_bandwidth_hz``. The controller (observer and MPC) then sees
q̇_meas − d̂_v. A velocity from encoder differences, (q_k − q_{k−1})/T, lags the true one by
T q̈/2: r_v is then exactly −T/2 times the differenced acceleration, and d̂_v its low-pass.

**Own MPC weights and horizon**: the MPC runs with ``OffsetFreeSettings.weight_q / weight_dq /
weight_du``, ``prediction_steps`` and ``move_blocks`` in place of the shared ``settings.mpc``'s;
limits and QP are shared.
No compensator, no Θ: the MPC's inertia is the model's own.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ama_pin.control.estimation import measured_residual
from ama_pin.control.mpc import MPCController
from ama_pin.control.settings import (ControllerSettings, OffsetFreeSettings, first_order_gain,
                                     run_settings)
from ama_pin.core.errors import ConfigError
from ama_pin.core.protocols import ControlOutput, JointReference, Measurement
from ama_pin.model.dynamics import Dynamics

__all__ = ["OffsetFreeObserver", "VelocityDisturbanceObserver", "VelocityCorrectedController",
           "make_offset_free_mpc", "joint_gains"]


def joint_gains(bandwidth_hz, dt_s: float, field: str) -> np.ndarray:
    """λ_i = 1 − e^{−2π f_i T} (3,) of a bandwidth given per joint (or one for all) [Hz].

    Raises:
        ConfigError: not one or three positive numbers.
    """
    f = np.atleast_1d(np.asarray(bandwidth_hz, float))
    if f.shape not in ((1,), (3,)) or not np.all(np.isfinite(f)) or np.any(f <= 0.0):
        raise ConfigError(field, f"expected one or three bandwidths > 0 Hz, got {bandwidth_hz!r}",
                          "scenario")
    return np.array([first_order_gain(fi, dt_s) for fi in np.broadcast_to(f, (3,))])


class OffsetFreeObserver:
    """The input-disturbance estimate d̂ of the offset-free MPC (the MPC's estimator: no RBF,
    Θ = 0), per-joint poles and a bumpless start.

    Args:
        dynamics: the controller's model (M0, n0).
        dt_s: control period T [s].
        settings: the offset-free settings (bandwidths, bound, start).
    """

    compensator = None
    observer = None
    mass_offset = None   # the MPC's inertia is the model's own

    def __init__(self, dynamics: Dynamics, dt_s: float, settings: OffsetFreeSettings):
        self.dynamics, self.dt_s, self.settings = dynamics, float(dt_s), settings
        self.gain = joint_gains(settings.bandwidth_hz, dt_s, "controller.settings.ofmpc.bandwidth_hz")
        self.limit_nm = float(settings.output_limit_nm)
        self.estimate = np.zeros(3)
        self._x_prev = np.zeros(6)

    def reset(self, q: np.ndarray, dq: np.ndarray, tau_prev: np.ndarray) -> None:
        """Start a run at (q0, q̇0) with u(−1) = ``tau_prev`` held: d̂_0 = n0(q0, q̇0) − u(−1)
        (bumpless) or 0 (``bumpless_start = false``)."""
        q, dq = np.asarray(q, float), np.asarray(dq, float)
        self._x_prev = np.concatenate([q, dq])
        if self.settings.bumpless_start:
            d0 = self.dynamics.nonlinear_effects(q, dq) - np.asarray(tau_prev, float)
            self.estimate = np.clip(d0, -self.limit_nm, self.limit_nm)
        else:
            self.estimate = np.zeros(3)

    def update(self, q: np.ndarray, dq: np.ndarray, tau_prev: np.ndarray) -> tuple[np.ndarray, dict]:
        """Learn from the last period (torque ``tau_prev`` held), return (d̂ (3,) [N·m], info)."""
        x_now = np.concatenate([np.asarray(q, float), np.asarray(dq, float)])
        _, _, f0_meas = measured_residual(self.dynamics, self._x_prev, x_now,
                                          np.asarray(tau_prev, float), self.dt_s)
        self._x_prev = x_now
        est = self.estimate + self.gain * (f0_meas - self.estimate)
        np.clip(est, -self.limit_nm, self.limit_nm, out=est)
        self.estimate = est
        return est.copy(), {"f0_hat_nm": est.copy(), "f0_dob_nm": est.copy(),
                            "f0_rbf_nm": np.zeros(3), "f0_meas_nm": f0_meas}


class VelocityDisturbanceObserver:
    """The output (velocity) disturbance d̂_v [rad/s]: measured q̇ minus the mean velocity the
    positions show, low-passed per joint (module docstring).

    Args:
        dt_s: control period T [s].
        bandwidth_hz: pole per joint (or one for all) [Hz].
    """

    def __init__(self, dt_s: float, bandwidth_hz):
        self.dt_s = float(dt_s)
        self.gain = joint_gains(bandwidth_hz, dt_s,
                                "controller.settings.ofmpc.velocity_bandwidth_hz")
        self.estimate = np.zeros(3)
        self._q_prev = self._dq_prev = np.zeros(3)

    def reset(self, q: np.ndarray, dq: np.ndarray) -> None:
        """Start a run (d̂_v = 0)."""
        self._q_prev, self._dq_prev = np.asarray(q, float).copy(), np.asarray(dq, float).copy()
        self.estimate = np.zeros(3)

    def update(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Feed one measurement; returns d̂_v (3,) [rad/s]."""
        q, dq = np.asarray(q, float), np.asarray(dq, float)
        r_v = 0.5 * (dq + self._dq_prev) - (q - self._q_prev) / self.dt_s
        self._q_prev, self._dq_prev = q.copy(), dq.copy()
        self.estimate = self.estimate + self.gain * (r_v - self.estimate)
        return self.estimate.copy()


class VelocityCorrectedController:
    """A controller fed q̇_meas − d̂_v in place of the measured velocity.

    Each step's info gains "dv_hat_rad_s"; the measurement's other fields pass through. Other
    attributes are the wrapped controller's.
    """

    def __init__(self, controller, observer: VelocityDisturbanceObserver):
        self.controller, self.velocity_observer = controller, observer
        self.name = controller.name

    def __getattr__(self, name):
        if name in ("controller", "velocity_observer"):
            raise AttributeError(name)
        return getattr(self.controller, name)

    def reset(self, reference: JointReference, meas: Measurement, tau_prev_nm) -> None:
        """Start the observer at the measurement, then the controller."""
        self.velocity_observer.reset(meas.q_rad, meas.dq_rad_s)
        self.controller.reset(reference, meas, tau_prev_nm)

    def step(self, k: int, meas: Measurement) -> ControlOutput:
        """Correct the velocity, then the controller's step on it."""
        dv = self.velocity_observer.update(meas.q_rad, meas.dq_rad_s)
        corrected = replace(meas, dq_rad_s=np.asarray(meas.dq_rad_s, float) - dv)
        out = self.controller.step(k, corrected)
        out.info["dv_hat_rad_s"] = dv
        return out


def make_offset_free_mpc(dynamics: Dynamics, settings: ControllerSettings,
                         name: str = "ofmpc", base_feedforward=None):
    """The MPC of :mod:`ama_pin.control.mpc` with its own weights and the disturbance estimate
    in its prediction (and, like every MPC of the family, the drone base's feed-forward when
    given); behind the velocity-disturbance correction when ``ofmpc.velocity_disturbance``.
    With ``kernel = "compiled"`` the MPC's step is compiled; the observer (a few vector
    operations and one inverse-dynamics call) stays in numpy."""
    own = run_settings(settings, "ofmpc")  # its own weights and horizon
    estimator = OffsetFreeObserver(dynamics, own.mpc.dt_s, own.ofmpc)
    mpc = MPCController(dynamics, own, estimator, name, base_feedforward)
    if not own.ofmpc.velocity_disturbance:
        return mpc
    return VelocityCorrectedController(
        mpc, VelocityDisturbanceObserver(own.mpc.dt_s, own.ofmpc.velocity_bandwidth_hz))
