"""Excitation trajectories for identification: a finite Fourier series per joint (Swevers,
Ganseman, Tükel, De Schutter, Van Brussel 1997) whose coefficients minimise the condition number
of the stacked regressor.

Per joint i, with ω = 2π / period and L harmonics::

    q_i(t) = q0_i + Σ_{l=1..L} a_il sin(l ω t) + b_il (1 − cos(l ω t))

so q(0) = q0; the rest conditions q̇(0) = Σ_l a_il l ω = 0 and q̈(0) = Σ_l b_il (l ω)² = 0 fix
a_i1 and b_i1 from the other coefficients, and periodicity makes the series end at rest at q0
after any whole number of periods. The optimiser (L-BFGS-B, numerical gradients, a seeded random
start) minimises log cond([Y_base  F]) on samples of one period — Y_base the base-parameter
columns of Pinocchio's regressor, F the friction columns — plus quadratic penalties that keep
the trajectory inside:

- the joint-velocity bound and the description's position limits,
- the torque and torque-rate bounds, the torque from the description's full model (the true
  load is unknown before identification: the bounds carry a margin for it),
- the clearance from the singular lines: |β| ≥ ``beta_margin_m``, |γ| ≥ ``gamma_margin_m``
  with the start's signs (so the trajectory stays on the start's IK branch),
- the wrist centre below the arm base (z ≤ ``wrist_z_max_m``: the arm hangs under the drone).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize

from ama_pin.core.errors import ConfigError
from ama_pin.core.protocols import JointReference
from ama_pin.model.dynamics import FullDynamics
from ama_pin.model.identification import Regressor, base_parameters, friction_columns
from ama_pin.model.kinematics import beta, branch_of, gamma, wrist_position_closed_form

__all__ = ["ExcitationSettings", "FourierExcitation", "design_excitation", "check_duration",
           "excitation_reference"]


@dataclass(frozen=True)
class ExcitationSettings:
    """What the excitation may do (docs/identify.md gives the reasons for the defaults).

    Attributes:
        period_s: period of the Fourier series [s] (fundamental 1/period).
        harmonics: L, harmonics per joint (highest frequency L / period).
        velocity_max_rad_s: |q̇| bound per joint [rad/s].
        torque_fraction: |τ| ≤ this × the torque limit, τ from the description's full model.
        torque_rate_max_nm_s: |τ̇| bound [N·m/s] (the MPC's slew limit 0.05 N·m per 10 ms is
            5 N·m/s; the default leaves half of it for disturbance rejection).
        amplitude_max_rad: |q − q0| bound per joint [rad].
        beta_margin_m, gamma_margin_m: clearance from the singular lines β = 0, γ = 0 [m].
        wrist_z_max_m: the wrist centre stays below this height in the arm base frame [m].
        samples: samples of one period for the condition number and the penalties.
        max_iterations: of the optimiser.
        seed: of the random start.
        coulomb_smoothing_rad_s: ε of the friction columns [rad/s].
    """

    period_s: float = 10.0
    harmonics: int = 5
    velocity_max_rad_s: float = 0.8
    torque_fraction: float = 0.6
    torque_rate_max_nm_s: float = 2.5
    amplitude_max_rad: float = 1.0
    beta_margin_m: float = 0.08
    gamma_margin_m: float = 0.08
    wrist_z_max_m: float = -0.05
    samples: int = 200
    max_iterations: int = 60
    seed: int = 0
    coulomb_smoothing_rad_s: float = 0.01


@dataclass(frozen=True)
class FourierExcitation:
    """A finite Fourier series per joint that starts and ends at rest at ``q0_rad``.

    Attributes:
        q0_rad: start (and end) pose (n,) [rad].
        period_s: period [s].
        sin_coef_rad: a (n, L) [rad].
        cos_coef_rad: b (n, L) [rad].
        condition: condition number of the stacked regressor at the design samples.
    """

    q0_rad: np.ndarray
    period_s: float
    sin_coef_rad: np.ndarray
    cos_coef_rad: np.ndarray
    condition: float = float("nan")

    def evaluate(self, t_s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q̇, q̈) at the times ``t_s`` (N,): each (N, n) [rad, rad/s, rad/s²]."""
        t = np.asarray(t_s, float)[:, None, None]
        harm = np.arange(1, self.sin_coef_rad.shape[1] + 1)[None, None, :]
        w = 2.0 * np.pi / self.period_s * harm
        s, c = np.sin(w * t), np.cos(w * t)
        a, b = self.sin_coef_rad[None], self.cos_coef_rad[None]
        q = self.q0_rad + np.sum(a * s + b * (1.0 - c), axis=2)
        dq = np.sum(w * (a * c + b * s), axis=2)
        ddq = np.sum(w**2 * (-a * s + b * c), axis=2)
        return q, dq, ddq


def _coefficients(x: np.ndarray, n: int, harmonics: int) -> tuple[np.ndarray, np.ndarray]:
    """The free coefficients (a_i2…a_iL, b_i2…b_iL per joint) → (a, b) with the rest
    conditions Σ a_l l = 0 and Σ b_l l² = 0."""
    free = x.reshape(n, 2, harmonics - 1)
    ls = np.arange(2, harmonics + 1)
    a = np.concatenate([-(free[:, 0] @ ls)[:, None], free[:, 0]], axis=1)
    b = np.concatenate([-(free[:, 1] @ ls**2)[:, None], free[:, 1]], axis=1)
    return a, b


class _Objective:
    """log cond + penalties of one coefficient vector (see the module docstring)."""

    def __init__(self, arm, q0, settings: ExcitationSettings):
        self.arm, self.q0, self.s = arm, np.asarray(q0, float), settings
        self.n = arm.model.nv
        self.t = np.linspace(0.0, settings.period_s, settings.samples, endpoint=False)
        self.reg = Regressor(arm.model)
        self.basis = base_parameters(arm.model)
        self.dyn = FullDynamics(arm.model)
        self.geom = arm.geometry
        self.beta_sign = np.sign(beta(self.geom, self.q0))
        self.gamma_sign = np.sign(gamma(self.geom, self.q0))
        lo, hi = arm.position_limits_rad
        self.q_lo, self.q_hi = lo, hi
        self.tau_max = settings.torque_fraction * arm.torque_limit_nm

    def excitation(self, x) -> FourierExcitation:
        a, b = _coefficients(x, self.n, self.s.harmonics)
        return FourierExcitation(self.q0, self.s.period_s, a, b)

    def matrix(self, q, dq, ddq) -> np.ndarray:
        y = self.reg.stacked(q, dq, ddq)[:, self.basis.independent]
        return np.hstack([y, friction_columns(dq, self.s.coulomb_smoothing_rad_s)])

    def violations(self, exc: FourierExcitation) -> np.ndarray:
        """Each constraint's excess (≥ 0), normalised by its bound."""
        s = self.s
        q, dq, ddq = exc.evaluate(self.t)
        tau = np.array([self.dyn.inverse_dynamics(q[k], dq[k], ddq[k]) for k in range(len(q))])
        dt = self.t[1] - self.t[0]
        rate = np.diff(np.vstack([tau, tau[:1]]), axis=0) / dt
        parts = [
            np.abs(dq) / s.velocity_max_rad_s - 1.0,
            np.abs(q - self.q0) / s.amplitude_max_rad - 1.0,
            (q - self.q_hi) / 1.0, (self.q_lo - q) / 1.0,
            np.abs(tau) / self.tau_max - 1.0,
            np.abs(rate) / s.torque_rate_max_nm_s - 1.0,
            1.0 - self.beta_sign * beta(self.geom, q) / s.beta_margin_m,
            1.0 - self.gamma_sign * gamma(self.geom, q) / s.gamma_margin_m,
            (wrist_position_closed_form(self.geom, q)[:, 2] - s.wrist_z_max_m) / 0.1,
        ]
        return np.concatenate([np.maximum(p, 0.0).ravel() for p in parts])

    def __call__(self, x) -> float:
        exc = self.excitation(x)
        q, dq, ddq = exc.evaluate(self.t)
        cond = np.linalg.cond(self.matrix(q, dq, ddq))
        return float(np.log(cond) + 1e3 * np.sum(self.violations(exc) ** 2))


def design_excitation(arm, q0_rad, settings: ExcitationSettings | None = None) -> FourierExcitation:
    """Optimise the Fourier coefficients for ``arm`` starting (and ending) at rest at ``q0_rad``.

    Raises:
        ConfigError: bad settings, a start pose too close to a singular line or the limits, or
            an optimum that still breaks a bound (names the first broken one).
    """
    s = settings or ExcitationSettings()
    if s.harmonics < 2 or s.period_s <= 0 or s.samples < 10:
        raise ConfigError("excitation", f"expected ≥ 2 harmonics, a positive period and ≥ 10 "
                          f"samples, got {s.harmonics}, {s.period_s}, {s.samples}", "argument")
    objective = _Objective(arm, q0_rad, s)
    start_violations = objective.violations(FourierExcitation(
        objective.q0, s.period_s, np.zeros((objective.n, s.harmonics)),
        np.zeros((objective.n, s.harmonics))))
    if np.any(start_violations > 0):
        raise ConfigError("start", f"the start pose {np.round(objective.q0, 4).tolist()} rad is "
                          "itself outside the excitation's bounds (too close to a singular line, "
                          "the wrist above the base, or its holding torque beyond the torque "
                          "bound)", "argument")
    rng = np.random.default_rng(s.seed)
    size = objective.n * 2 * (s.harmonics - 1)
    scale = 0.3 / s.harmonics**1.5  # coefficients of order 1 for the optimiser
    x0 = 0.8 * _shrink_to_feasible(objective, rng.normal(0.0, scale, size))  # strictly inside
    res = minimize(lambda z: objective(z * scale), x0 / scale, method="L-BFGS-B",
                   options={"maxiter": s.max_iterations, "eps": 1e-5})
    x = res.x * scale if objective(res.x * scale) <= objective(x0) else x0
    exc = objective.excitation(_shrink_to_feasible(objective, x))
    q, dq, ddq = exc.evaluate(objective.t)
    return FourierExcitation(exc.q0_rad, exc.period_s, exc.sin_coef_rad, exc.cos_coef_rad,
                             float(np.linalg.cond(objective.matrix(q, dq, ddq))))


def _shrink_to_feasible(objective: _Objective, x: np.ndarray) -> np.ndarray:
    """Scale the coefficients down (toward rest at q0, which is feasible) until no bound breaks."""
    for _ in range(60):
        if not np.any(objective.violations(objective.excitation(x)) > 0):
            return x
        x = 0.9 * x
    return x * 0.0


def check_duration(duration_s: float, period_s: float, dt_s: float) -> int:
    """The number of control steps of an excitation of ``duration_s``.

    Raises:
        ConfigError: a duration that is not a whole number (≥ 1) of periods (the series would
            not end at rest) or not a whole number of control periods.
    """
    periods = duration_s / period_s
    steps = duration_s / dt_s
    if periods < 1 - 1e-9 or abs(periods - round(periods)) > 1e-6:
        raise ConfigError("duration", f"expected a whole number (≥ 1) of excitation periods "
                          f"({period_s:g} s), got {duration_s:g} s", "argument")
    if abs(steps - round(steps)) > 1e-6:
        raise ConfigError("duration", f"expected a whole number of control periods ({dt_s} s), "
                          f"got {duration_s} s", "argument")
    return int(round(steps))


def excitation_reference(arm, excitation: FourierExcitation, duration_s: float,
                         dt_s: float) -> JointReference:
    """The excitation sampled at the control period as a :class:`JointReference`.

    Raises:
        ConfigError: a duration that is not a whole number of periods (the series would not end
            at rest) or not a whole number of control periods.
    """
    steps = check_duration(duration_s, excitation.period_s, dt_s)
    t = np.arange(steps + 1) * dt_s
    q, dq, ddq = excitation.evaluate(t)
    wrist = wrist_position_closed_form(arm.geometry, q)
    arrays = [np.ascontiguousarray(a) for a in (t, q, dq, ddq, wrist)]
    for a in arrays:
        a.setflags(write=False)
    return JointReference(*arrays, branch=str(branch_of(arm.geometry, excitation.q0_rad)))
