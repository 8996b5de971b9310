"""The drone base over the MPC's horizon: a local oscillator per axis, fitted online.

The world-fixed reference (:mod:`ama_pin.planning.world_reference`) needs the base's pose at every
row of the horizon (0.6 s), not only now. The base's deviation from its hover setpoint, per axis
(position offset δp and attitude δθ = log(R R_hoverᵀ), world, six axes), is predicted as the
free response of a second-order model

    δ̈ = −ω² (δ − δ_e) − 2ζω δ̇,

from the measured deviation and rate. :class:`HoverLoopPrediction` uses one fixed ω, ζ for every
axis (the drone's hover loop as assumed, δ_e = 0). :class:`FittedOscillatorPrediction` fits
(ω², 2ζω, ω² δ_e) per axis by least squares on the base states measured over the last
``window_s`` (the estimator's δ, δ̇, δ̈: δ̈ = −k δ − c δ̇ + b is linear in k, c, b), with the hover
loop as a weak prior (a ridge towards it worth ``prior_samples`` samples): a sway of one frequency
is an undamped oscillator of that frequency, which this recovers from about a period of data; a
drone that holds an offset gets its δ_e. The fit is clamped to a stable, not overdamped model
(ω in [``min_hz``, ``max_hz``], 0 ≤ ζ ≤ ``max_damping``).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ama_pin.core.protocols import BaseEstimate
from ama_pin.model.aerial import DEFAULT_BASE_POSE

__all__ = ["DEFAULT_REVERSION_HZ", "DEFAULT_REVERSION_DAMPING", "world_rates", "base_deviation",
           "oscillator_free_response", "HoverLoopPrediction", "FittedOscillatorPrediction",
           "BASE_PREDICTIONS", "make_base_prediction"]

DEFAULT_REVERSION_HZ = 0.5
"""Natural frequency of the drone's hover loop assumed by the prediction [Hz] (a multicopter's
position/attitude loop holds its setpoint with a bandwidth of about a hertz; docs/world-frame.md)."""
DEFAULT_REVERSION_DAMPING = 0.2
"""Damping ratio of that loop."""

_HOVER = pin.XYZQUATToSE3(DEFAULT_BASE_POSE)


def world_rates(base: BaseEstimate) -> tuple[np.ndarray, ...]:
    """(p, R, ṗ, p̈, ω, ω̇) of the base in the world from a free-flyer state."""
    pose = np.asarray(base.pose, float)
    rot = pin.Quaternion(pose[6], pose[3], pose[4], pose[5]).normalized().matrix()
    v, a = np.asarray(base.velocity, float), np.asarray(base.acceleration, float)
    v_lin, omega = v[:3], v[3:]
    return (pose[:3], rot, rot @ v_lin, rot @ (a[:3] + np.cross(omega, v_lin)), rot @ omega,
            rot @ a[3:])


def base_deviation(base: BaseEstimate) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The deviation from hover δ = [δp; δθ] (6,) [m, rad] and its rate and acceleration
    (world; δ̇ = [ṗ; ω], δ̈ = [p̈; ω̇] to first order in δθ)."""
    p, rot, dp, ddp, omega, domega = world_rates(base)
    dev = np.concatenate([p - _HOVER.translation, pin.log3(rot @ _HOVER.rotation.T)])
    return dev, np.concatenate([dp, omega]), np.concatenate([ddp, domega])


def oscillator_free_response(d0: np.ndarray, r0: np.ndarray, tau_s: np.ndarray, omega_n,
                             zeta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """x(τ), ẋ(τ), ẍ(τ) (n, m) of ẍ = −ω² x − 2ζω ẋ from x(0) = d0, ẋ(0) = r0 (m,); ω_n [rad/s]
    and ζ < 1 scalars or (m,) arrays (ω_n = 0 on every axis: constant velocity)."""
    t = np.asarray(tau_s, float)[:, None]
    omega_n = np.broadcast_to(np.asarray(omega_n, float), d0.shape)
    zeta = np.broadcast_to(np.asarray(zeta, float), d0.shape)
    if np.all(omega_n <= 0):
        return d0 + r0 * t, np.broadcast_to(r0, (len(t), len(r0))).copy(), np.zeros_like(d0 + t)
    wd = omega_n * np.sqrt(1.0 - zeta**2)
    decay, c, s = np.exp(-zeta * omega_n * t), np.cos(wd * t), np.sin(wd * t)
    b = (r0 + zeta * omega_n * d0) / wd
    x = decay * (d0 * c + b * s)
    dx = decay * ((-zeta * omega_n * d0 + wd * b) * c + (-zeta * omega_n * b - wd * d0) * s)
    ddx = -omega_n**2 * x - 2.0 * zeta * omega_n * dx
    return x, dx, ddx


class HoverLoopPrediction:
    """Every axis returns to hover as one fixed damped oscillator (``hz``, ``damping``)."""

    name = "hover-loop"

    def __init__(self, hz: float = DEFAULT_REVERSION_HZ, damping: float = DEFAULT_REVERSION_DAMPING):
        self.hz, self.damping = float(hz), float(damping)

    def reset(self) -> None:
        """Start a run (nothing to forget)."""

    def observe(self, base: BaseEstimate) -> None:
        """A measured base state (unused: the model is fixed)."""

    def parameters(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ω_n [rad/s], ζ, δ_e) per axis (6,)."""
        return (np.full(6, 2.0 * np.pi * self.hz), np.full(6, self.damping), np.zeros(6))

    def deviation(self, base: BaseEstimate, tau_s: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """δ, δ̇, δ̈ (n, 6) predicted ``tau_s`` (n,) [s] after ``base``."""
        d0, r0, _ = base_deviation(base)
        omega_n, zeta, d_eq = self.parameters()
        x, dx, ddx = oscillator_free_response(d0 - d_eq, r0, tau_s, omega_n, zeta)
        return x + d_eq, dx, ddx


class FittedOscillatorPrediction(HoverLoopPrediction):
    """The oscillator of each axis fitted to the base states of the last ``window_s`` (module
    docstring), the hover loop (``hz``, ``damping``) as its prior.

    Args:
        window_s: the fit's window [s].
        prior_samples: weight of the prior, in samples of the window.
        min_hz, max_hz: the fitted natural frequency is clamped to this band [Hz].
        max_damping: the fitted ζ is clamped to [0, this].
    """

    name = "fitted"

    def __init__(self, hz: float = DEFAULT_REVERSION_HZ, damping: float = DEFAULT_REVERSION_DAMPING,
                 window_s: float = 2.5, prior_samples: float = 1.0, min_hz: float = 0.1,
                 max_hz: float = 3.0, max_damping: float = 0.9, rate_filter_hz: float = 0.0):
        super().__init__(hz, damping)
        self.rate_filter_hz = float(rate_filter_hz)
        self.window_s, self.prior_samples = float(window_s), float(prior_samples)
        self.min_hz, self.max_hz, self.max_damping = float(min_hz), float(max_hz), float(max_damping)
        self.reset()

    def reset(self) -> None:
        """Start a run: forget the measured states."""
        self._t: list[float] = []
        self._states: list[np.ndarray] = []       # rows [δ, δ̇, δ̈] (3, 6)
        self._rate: np.ndarray | None = None      # δ̇ through the rate filter

    def observe(self, base: BaseEstimate) -> None:
        """Add a measured base state (a repeated or older instant is ignored)."""
        if self._t and base.t_s <= self._t[-1] + 1e-12:
            return
        dev, rate, acc = base_deviation(base)
        if self._rate is None or self.rate_filter_hz <= 0:
            self._rate = rate
        else:
            h = float(base.t_s) - self._t[-1]
            alpha = 1.0 - np.exp(-2.0 * np.pi * self.rate_filter_hz * h)
            self._rate = self._rate + alpha * (rate - self._rate)
        self._t.append(float(base.t_s))
        self._states.append(np.stack([dev, rate, acc]))
        while self._t[0] < self._t[-1] - self.window_s:
            self._t.pop(0)
            self._states.pop(0)

    def parameters(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ω_n [rad/s], ζ, δ_e) per axis (6,) fitted on the window (the prior without data)."""
        if not self._states:
            return super().parameters()
        s = np.array(self._states)                 # (n, 3, 6)
        x, v, a = s[:, 0], s[:, 1], s[:, 2]
        n = len(s)
        w0 = 2.0 * np.pi * self.hz
        prior = np.array([w0**2, 2.0 * self.damping * w0, 0.0])     # (k, c, b)
        w_lo, w_hi = 2.0 * np.pi * self.min_hz, 2.0 * np.pi * self.max_hz
        omega_n, zeta, d_eq = np.empty(6), np.empty(6), np.empty(6)
        for i in range(6):
            phi = np.stack([-x[:, i], -v[:, i], np.ones(n)], axis=1)    # δ̈ = −kδ − cδ̇ + b
            # ridge towards the prior, scaled as `prior_samples` samples of the regressors
            lam = self.prior_samples * np.array([np.mean(x[:, i]**2), np.mean(v[:, i]**2), 1.0])
            lam = np.maximum(lam, 1e-12)
            k, c, b = np.linalg.solve(phi.T @ phi + np.diag(lam), phi.T @ a[:, i] + lam * prior)
            omega_n[i] = np.sqrt(np.clip(k, w_lo**2, w_hi**2))
            zeta[i] = np.clip(c / (2.0 * omega_n[i]), 0.0, self.max_damping)
            d_eq[i] = b / omega_n[i]**2
        return omega_n, zeta, d_eq

    def deviation(self, base: BaseEstimate, tau_s: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """δ, δ̇, δ̈ (n, 6) predicted ``tau_s`` (n,) [s] after ``base`` (its rate through the
        rate filter when that is on and ``base`` was observed last)."""
        d0, r0, _ = base_deviation(base)
        if self._rate is not None and self._t and abs(self._t[-1] - base.t_s) < 1e-12:
            r0 = self._rate
        omega_n, zeta, d_eq = self.parameters()
        x, dx, ddx = oscillator_free_response(d0 - d_eq, r0, tau_s, omega_n, zeta)
        return x + d_eq, dx, ddx


BASE_PREDICTIONS = ("fitted", "hover-loop")
"""The horizon predictions of the base (:func:`make_base_prediction`)."""


def make_base_prediction(name: str = "fitted"):
    """A fresh prediction by name (:data:`BASE_PREDICTIONS`)."""
    if name == "fitted":
        return FittedOscillatorPrediction()
    if name == "hover-loop":
        return HoverLoopPrediction()
    raise ValueError(f"unknown base prediction {name!r}; expected one of {BASE_PREDICTIONS}")
