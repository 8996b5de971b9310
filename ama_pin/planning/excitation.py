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

After the Fourier periods comes a **friction sweep** (:class:`FrictionSweep`, the classical
friction experiment): every joint makes constant-velocity passes in both directions at fast
and slow speeds (time shares of ratio ``sweep_speed_ratio``), passes joined by smooth ramps (q̈ continuous),
all joints at once, at rest at q0 at both ends. The sweep separates the viscous term b·q̇ from
the Coulomb term c·sign(q̇): the Fourier part moves slowly (its speed is bounded by the torque
rate of the gravity torque), the sweep gives each joint long stretches of constant, larger
speed. Each joint's amplitude is the largest (≤ ``amplitude_max_rad``) for which the sweep keeps
the same bounds as the Fourier part (velocity bound ``sweep_velocity_max_rad_s``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ama_pin.core.errors import ConfigError
from ama_pin.core.protocols import JointReference
from ama_pin.model.dynamics import FullDynamics
from ama_pin.model.identification import Regressor, base_parameters, friction_columns
from ama_pin.model.kinematics import beta, branch_of, gamma, wrist_position_closed_form

__all__ = ["ExcitationSettings", "FourierExcitation", "FrictionSweep", "Excitation",
           "design_excitation", "design_friction_sweep", "design", "check_duration",
           "excitation_reference", "SWEEP_PASSES"]

SWEEP_PASSES = ((1.0, 0), (-2.0, 0), (2.0, 1), (-1.0, 1))
"""The sweep's passes: (displacement in units of the joint's amplitude, speed level 0 = fast,
1 = slow). q0 → q0 + A → q0 − A fast, then q0 − A → q0 + A → q0 slow: each direction at each
speed, back at q0."""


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
        sweep_s: length of the friction sweep after the Fourier periods [s] (0: none).
        sweep_ramp_s: duration of each speed ramp of the sweep [s].
        sweep_speed_ratio: fast / slow speed of the sweep's passes.
        sweep_velocity_max_rad_s: |q̇| bound of the sweep [rad/s].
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
    sweep_s: float = 10.0
    sweep_ramp_s: float = 0.9
    sweep_speed_ratio: float = 2.0
    sweep_velocity_max_rad_s: float = 2.0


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


def _pass_profile(tau: np.ndarray, r: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normalised pass s(τ), τ ∈ [0, 1]: s(0) = 0, s(1) = 1, at rest at both ends; the speed
    rises over the first fraction ``r`` as a smoothstep 3x² − 2x³ (q̈ continuous, zero at the
    ends), is constant, and falls symmetrically. Returns (s, ds/dτ, d²s/dτ²)."""
    v = 1.0 / (1.0 - r)  # the cruise speed that covers 1 in unit time (each ramp gives v r / 2)
    tau = np.clip(tau, 0.0, 1.0)
    head = np.minimum(tau, 1.0 - tau)  # the ramps are symmetric
    x = np.clip(head / r, 0.0, 1.0)
    ramp_s = v * r * (x**3 - 0.5 * x**4)
    ramp_ds = v * (3 * x**2 - 2 * x**3)
    ramp_dds = v * (6 * x - 6 * x**2) / r
    in_ramp = head < r
    mid_s = v * r / 2 + v * (head - r)
    s_head = np.where(in_ramp, ramp_s, mid_s)
    ds = np.where(in_ramp, ramp_ds, v)
    dds = np.where(in_ramp, ramp_dds, 0.0)
    late = tau > 0.5
    return (np.where(late, 1.0 - s_head, s_head), ds, np.where(late, -dds, dds))


@dataclass(frozen=True)
class FrictionSweep:
    """Constant-velocity passes of every joint (:data:`SWEEP_PASSES`), at rest at q0 at both
    ends; all joints share the passes' timing, each has its own amplitude.

    Attributes:
        q0_rad: start (and end) pose (n,) [rad].
        amplitude_rad: A per joint (n,) [rad] (0: the joint holds q0).
        pass_durations_s: duration of each pass [s].
        ramp_s: duration of each speed ramp [s].
    """

    q0_rad: np.ndarray
    amplitude_rad: np.ndarray
    pass_durations_s: np.ndarray
    ramp_s: float

    @property
    def duration_s(self) -> float:
        """Length of the sweep [s]."""
        return float(np.sum(self.pass_durations_s))

    @property
    def speeds_rad_s(self) -> np.ndarray:
        """Cruise speed of each pass and joint (P, n) [rad/s] (signed)."""
        d = np.array([p[0] for p in SWEEP_PASSES])[:, None]
        r = self.ramp_s / self.pass_durations_s[:, None]
        return d * self.amplitude_rad[None] / (self.pass_durations_s[:, None] * (1.0 - r))

    def evaluate(self, t_s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q̇, q̈) at the times ``t_s`` (N,) from the sweep's start, each (N, n); at rest at
        q0 outside [0, duration]."""
        t = np.asarray(t_s, float)
        n = len(self.q0_rad)
        unit = np.zeros(len(t))  # position in units of the amplitude
        dunit, ddunit = np.zeros(len(t)), np.zeros(len(t))
        start = 0.0
        for (disp, _level), dur in zip(SWEEP_PASSES, self.pass_durations_s):
            tau = (t - start) / dur
            s, ds, dds = _pass_profile(tau, self.ramp_s / dur)
            inside = (tau >= 0.0) & (tau < 1.0)
            unit += disp * s  # passes before t contribute their whole displacement
            dunit += np.where(inside, disp * ds / dur, 0.0)
            ddunit += np.where(inside, disp * dds / dur**2, 0.0)
            start += dur
        a = self.amplitude_rad[None, :n]
        return (self.q0_rad + unit[:, None] * a, dunit[:, None] * a, ddunit[:, None] * a)


@dataclass(frozen=True)
class Excitation:
    """The identification excitation: ``periods`` periods of a Fourier series, then the friction
    sweep (or none)."""

    fourier: FourierExcitation
    periods: int
    sweep: FrictionSweep | None = None

    @property
    def q0_rad(self) -> np.ndarray:
        return self.fourier.q0_rad

    @property
    def period_s(self) -> float:
        return self.fourier.period_s

    @property
    def condition(self) -> float:
        return self.fourier.condition

    @property
    def fourier_s(self) -> float:
        """Length of the Fourier part [s]."""
        return self.periods * self.fourier.period_s

    @property
    def duration_s(self) -> float:
        """Total length [s]."""
        return self.fourier_s + (self.sweep.duration_s if self.sweep is not None else 0.0)

    def evaluate(self, t_s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, q̇, q̈) at the times ``t_s`` (N,), each (N, n)."""
        t = np.asarray(t_s, float)
        q, dq, ddq = self.fourier.evaluate(np.minimum(t, self.fourier_s))
        if self.sweep is None:
            return q, dq, ddq
        late = t > self.fourier_s
        qs, dqs, ddqs = self.sweep.evaluate(t[late] - self.fourier_s)
        q[late], dq[late], ddq[late] = qs, dqs, ddqs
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
        return np.concatenate([np.maximum(p, 0.0).ravel() for p in
                               self.parts(*exc.evaluate(self.t), self.t[1] - self.t[0],
                                          self.s.velocity_max_rad_s, periodic=True)])

    def parts(self, q, dq, ddq, dt, velocity_max, periodic=False) -> list[np.ndarray]:
        """Each constraint's excess (> 0: broken), normalised by its bound: the per-joint ones
        (N, n) first (velocity, amplitude, limits, torque, torque rate), then the coupled ones
        (N,) (β, γ, wrist height)."""
        s = self.s
        tau = np.array([self.dyn.inverse_dynamics(q[k], dq[k], ddq[k]) for k in range(len(q))])
        rate = (np.diff(np.vstack([tau, tau[:1]]), axis=0) if periodic
                else np.diff(tau, axis=0, prepend=tau[:1])) / dt
        return [
            np.abs(dq) / velocity_max - 1.0,
            np.abs(q - self.q0) / s.amplitude_max_rad - 1.0,
            (q - self.q_hi) / 1.0, (self.q_lo - q) / 1.0,
            np.abs(tau) / self.tau_max - 1.0,
            np.abs(rate) / s.torque_rate_max_nm_s - 1.0,
            1.0 - self.beta_sign * beta(self.geom, q) / s.beta_margin_m,
            1.0 - self.gamma_sign * gamma(self.geom, q) / s.gamma_margin_m,
            (wrist_position_closed_form(self.geom, q)[:, 2] - s.wrist_z_max_m) / 0.1,
        ]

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
    from scipy.optimize import minimize  # kept off the run path's imports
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


def design_friction_sweep(arm, q0_rad, settings: ExcitationSettings | None = None,
                          objective: "_Objective | None" = None) -> FrictionSweep | None:
    """The friction sweep at ``q0_rad`` filling ``settings.sweep_s`` (None if 0).

    The passes' durations follow :data:`SWEEP_PASSES`: two ramps each plus a share of the
    rest ∝ |displacement| × ``sweep_speed_ratio`` for the slow level. Each joint starts at ``amplitude_max_rad`` and
    its amplitude shrinks by 10 % while one of its own bounds breaks (velocity, amplitude,
    limits, torque, torque rate); all shrink while a coupled bound (β, γ, wrist height) breaks.

    Raises:
        ConfigError: a sweep too short for its ramps, a speed ratio below 1.
    """
    s = settings or ExcitationSettings()
    if s.sweep_s <= 0:
        return None
    # each pass: its two ramps plus a share of the remaining time ∝ |displacement| × (the
    # level's slowness); a pass of duration T covers v (T − ramp), so the cruise speeds differ
    # a little within a level (the short passes are slower): more distinct speeds
    weight = np.array([abs(d) * (s.sweep_speed_ratio if level else 1.0)
                       for d, level in SWEEP_PASSES])
    ramp = s.sweep_ramp_s
    ramps = 2 * ramp * len(SWEEP_PASSES)
    durations = 2 * ramp + (s.sweep_s - ramps) * weight / weight.sum()
    if ramp <= 0 or s.sweep_speed_ratio < 1 or s.sweep_s <= ramps:
        raise ConfigError("sweep", f"expected a positive ramp, a speed ratio ≥ 1 and a sweep "
                          f"long enough for its passes' ramps, got {s.sweep_s} s with ramps of "
                          f"{ramp} s, ratio {s.sweep_speed_ratio}", "argument")
    objective = objective or _Objective(arm, q0_rad, s)
    n = objective.n
    amplitude = np.full(n, s.amplitude_max_rad)
    # the joints the coupled bounds depend on (β, γ and the wrist height do not depend on a
    # joint about the vertical axis): only they shrink for a coupled violation
    couples = np.array([_moves_geometry(objective, j) for j in range(n)])
    dt = 0.01
    t = np.arange(0.0, s.sweep_s + dt / 2, dt)
    for _ in range(80):
        sweep = FrictionSweep(objective.q0, amplitude.copy(), durations, s.sweep_ramp_s)
        parts = objective.parts(*sweep.evaluate(t), dt, s.sweep_velocity_max_rad_s)
        own = np.any(np.stack([np.any(p > 0, axis=0) for p in parts[:6]]), axis=0)
        coupled = any(np.any(p > 0) for p in parts[6:])
        if not own.any() and not coupled:
            return sweep
        if coupled:  # shrink the joints that break a coupled bound on their own, else all
            alone = np.array([couples[j] and _breaks_geometry(
                objective, replace(sweep, amplitude_rad=amplitude * (np.arange(n) == j)), t)
                for j in range(n)])
            coupled_joints = alone if alone.any() else couples
        else:
            coupled_joints = np.zeros(n, bool)
        amplitude = amplitude * np.where(own | coupled_joints, 0.9, 1.0)
    return FrictionSweep(objective.q0, np.zeros(n), durations, s.sweep_ramp_s)


def _breaks_geometry(objective: "_Objective", sweep: FrictionSweep, t: np.ndarray) -> bool:
    """Whether ``sweep`` breaks β, γ or the wrist-height bound."""
    s, g = objective.s, objective.geom
    q = sweep.evaluate(t)[0]
    return bool(np.any(objective.beta_sign * beta(g, q) < s.beta_margin_m)
                or np.any(objective.gamma_sign * gamma(g, q) < s.gamma_margin_m)
                or np.any(wrist_position_closed_form(g, q)[:, 2] > s.wrist_z_max_m))


def _moves_geometry(objective: "_Objective", joint: int, h: float = 1e-4) -> bool:
    """Whether β, γ or the wrist height change with ``joint`` (central difference at q0)."""
    dq = np.zeros(objective.n)
    dq[joint] = h
    q = np.vstack([objective.q0 + dq, objective.q0 - dq])
    g = objective.geom
    values = np.column_stack([beta(g, q), gamma(g, q), wrist_position_closed_form(g, q)[:, 2]])
    return bool(np.any(np.abs(values[0] - values[1]) > 1e-9))


def design(arm, q0_rad, duration_s: float, dt_s: float,
           settings: ExcitationSettings | None = None) -> Excitation:
    """The excitation of ``duration_s``: Fourier periods (:func:`design_excitation`), then the
    friction sweep (:func:`design_friction_sweep`) of ``settings.sweep_s``.

    Raises:
        ConfigError: as :func:`check_duration`, :func:`design_excitation`.
    """
    s = settings or ExcitationSettings()
    check_duration(duration_s, s.period_s, dt_s, s.sweep_s)
    fourier = design_excitation(arm, q0_rad, s)
    periods = int(round((duration_s - max(s.sweep_s, 0.0)) / s.period_s))
    return Excitation(fourier, periods, design_friction_sweep(arm, q0_rad, s))


def check_duration(duration_s: float, period_s: float, dt_s: float,
                   sweep_s: float = 0.0) -> int:
    """The number of control steps of an excitation of ``duration_s`` (Fourier periods, then a
    friction sweep of ``sweep_s``).

    Raises:
        ConfigError: a Fourier part (``duration_s`` − ``sweep_s``) that is not a whole number
            (≥ 1) of periods (the series would not end at rest), or a duration that is not a
            whole number of control periods.
    """
    sweep = max(sweep_s, 0.0)
    periods = (duration_s - sweep) / period_s
    steps = duration_s / dt_s
    if periods < 1 - 1e-9 or abs(periods - round(periods)) > 1e-6:
        raise ConfigError("duration", f"expected a whole number (≥ 1) of excitation periods "
                          f"({period_s:g} s) plus the {sweep:g} s friction sweep, got "
                          f"{duration_s:g} s", "argument")
    if abs(steps - round(steps)) > 1e-6:
        raise ConfigError("duration", f"expected a whole number of control periods ({dt_s} s), "
                          f"got {duration_s} s", "argument")
    return int(round(steps))


def excitation_reference(arm, excitation, duration_s: float, dt_s: float) -> JointReference:
    """The excitation (:class:`Excitation` or a bare :class:`FourierExcitation`) sampled at the
    control period as a :class:`JointReference`.

    Raises:
        ConfigError: a duration other than the excitation's (a bare Fourier series: not a whole
            number of periods) or not a whole number of control periods.
    """
    if isinstance(excitation, Excitation):
        steps = check_duration(duration_s, excitation.period_s, dt_s,
                               excitation.sweep.duration_s if excitation.sweep else 0.0)
        if abs(duration_s - excitation.duration_s) > 1e-6:
            raise ConfigError("duration", f"expected the excitation's {excitation.duration_s:g} "
                              f"s, got {duration_s:g} s", "argument")
    else:
        steps = check_duration(duration_s, excitation.period_s, dt_s)
    t = np.arange(steps + 1) * dt_s
    q, dq, ddq = excitation.evaluate(t)
    wrist = wrist_position_closed_form(arm.geometry, q)
    arrays = [np.ascontiguousarray(a) for a in (t, q, dq, ddq, wrist)]
    for a in arrays:
        a.setflags(write=False)
    return JointReference(*arrays, branch=str(branch_of(arm.geometry, excitation.q0_rad)))
