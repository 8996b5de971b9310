"""Identification of the arm's dynamics: Pinocchio's joint-torque regressor, friction columns,
base parameters, weighted least squares with standard deviations, and a physically consistent
fit.

The rigid-body torque is linear in the inertial parameters (Pinocchio's
``computeJointTorqueRegressor``)::

    τ = Y(q, q̇, q̈) π,   π = [π_1 … π_n],   π_j = [m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy,
                                                     I_xz, I_yz, I_zz]_j

(Pinocchio's ``Inertia.toDynamicParameters`` order: first moments and inertia about joint j's
frame origin, in that frame). On the 3-DOF model of the arm the locked wrist links and any
payload are merged into body 3 by Pinocchio, so π_3 is "forearm + locked wrist + load".
When the drone base moves, the same regressor is taken on the floating-base model of
:mod:`ama_pin.model.aerial` with the base's configuration, velocity and acceleration given, and
only the arm's rows and the arm bodies' columns are kept (the base's motion is an input).

Friction adds, per joint i, τ_f,i = b_i q̇_i + c_i tanh(q̇_i / ε) (the plant's smooth Coulomb
law, :class:`ama_pin.sim.disturbance.JointFriction`).

Not every combination of π changes a joint torque: :func:`base_parameters` finds, by a
column-pivoted QR of the regressor stacked over random states, the independent columns and
the combinations β = π_ind + K π_dep that are identifiable (the "base parameters").

Two physically consistent fits: every body's π on its own, each body's pseudo-inertia
parametrised by its log-Cholesky factor, the description as a prior
(:mod:`ama_pin.model.consistent_fit`, the default); and the narrower :func:`fit_structured`,
π as a non-negative combination of the description's bodies with one common mass scale s and a
payload sphere of mass m_p at the wrist centre (docs/identify.md states what each can
represent). :func:`unexcited_parameters` names the base parameters an excitation leaves
undetermined.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from ama_pin.core.rms import rms
from ama_pin.model.aerial import mount_arm_on_drone

__all__ = ["PARAMETER_NAMES", "inertial_parameters", "parameter_names", "Regressor",
           "friction_columns", "BaseParameters", "base_parameters", "LinearFit",
           "weighted_least_squares", "StructuredFit", "fit_structured", "link_inertials",
           "physically_consistent", "PAYLOAD_RADIUS_M", "payload_parameters", "tone_columns",
           "strongest_tone", "unexcited_parameters", "parameter_scales"]

PARAMETER_NAMES = ("m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")
"""Names of the 10 inertial parameters of one body (Pinocchio's order)."""

PAYLOAD_RADIUS_M = 0.01
"""The identified payload is a solid sphere of this radius at the wrist centre [m] (the
description format needs a positive-definite inertia; 0.4 m r² = 1.2e-5 kg·m² for 0.3 kg)."""


def inertial_parameters(model: pin.Model) -> np.ndarray:
    """π of every joint's body of a fixed-base model (10·njoints−10,) in Pinocchio's order."""
    return np.concatenate([model.inertias[j].toDynamicParameters()
                           for j in range(1, model.njoints)])


def parameter_names(n_bodies: int = 3) -> list[str]:
    """``["m1", "mx1", …, "Izz3"]``: the names of π."""
    return [f"{name}{j}" for j in range(1, n_bodies + 1) for name in PARAMETER_NAMES]


def payload_parameters(wrist_in_link3: pin.SE3, mass_kg: float = 1.0) -> np.ndarray:
    """π (10,) of a payload sphere (radius :data:`PAYLOAD_RADIUS_M`) of ``mass_kg`` at the wrist
    centre, expressed in body 3's frame (``wrist_in_link3`` = wrist placement in that frame)."""
    sphere = pin.Inertia(mass_kg, np.zeros(3), 0.4 * mass_kg * PAYLOAD_RADIUS_M**2 * np.eye(3))
    return wrist_in_link3.act(sphere).toDynamicParameters()


class Regressor:
    """The joint-torque regressor of the 3-DOF arm, with or without a moving drone base.

    Args:
        arm_model: the 3-DOF fixed-base Pinocchio model of the arm (``Arm.model``); only its
            structure matters (the regressor does not depend on the inertias).
    """

    def __init__(self, arm_model: pin.Model):
        self.model = arm_model
        self.data = arm_model.createData()
        self.n = arm_model.nv
        self.mounted = mount_arm_on_drone(arm_model)
        self._fdata = self.mounted.model.createData()
        first = self.mounted.model.njoints - self.n  # first arm joint of the mounted model
        self._cols = slice(10 * (first - 1), 10 * (self.mounted.model.njoints - 1))
        self._nb = self.mounted.base_nv

    def at(self, q, dq, ddq, base=None) -> np.ndarray:
        """Y (n, 10 n) at one state; ``base`` = (q_b (7,), v_b (6,), a_b (6,)) or None (fixed)."""
        if base is None:
            return pin.computeJointTorqueRegressor(self.model, self.data, np.asarray(q, float),
                                                   np.asarray(dq, float),
                                                   np.asarray(ddq, float)).copy()
        bq, bv, ba = base
        y = pin.computeJointTorqueRegressor(
            self.mounted.model, self._fdata, np.concatenate([bq, q]), np.concatenate([bv, dq]),
            np.concatenate([ba, ddq]))
        return y[self._nb:, self._cols].copy()

    def stacked(self, q, dq, ddq, base_q=None, base_v=None, base_a=None) -> np.ndarray:
        """Y of N states stacked sample by sample ((N·n, 10 n): rows 3k … 3k+2 = sample k).

        Args:
            q, dq, ddq: (N, n) [rad, rad/s, rad/s²].
            base_q, base_v, base_a: (N, 7), (N, 6), (N, 6) base motion, or None (fixed base).
        """
        q, dq, ddq = (np.asarray(a, float) for a in (q, dq, ddq))
        out = np.empty((len(q) * self.n, 10 * self.n))
        for k in range(len(q)):
            base = None if base_q is None else (base_q[k], base_v[k], base_a[k])
            out[k * self.n:(k + 1) * self.n] = self.at(q[k], dq[k], ddq[k], base)
        return out


def friction_columns(dq_rad_s: np.ndarray, smoothing_rad_s: float) -> np.ndarray:
    """Friction regressor (N·n, 2 n): columns b_1…b_n (q̇_i) then c_1…c_n (tanh(q̇_i/ε)),
    rows stacked as in :meth:`Regressor.stacked`."""
    dq = np.asarray(dq_rad_s, float)
    n_samples, n = dq.shape
    out = np.zeros((n_samples, n, 2 * n))
    idx = np.arange(n)
    out[:, idx, idx] = dq
    out[:, idx, n + idx] = np.tanh(dq / smoothing_rad_s)
    return out.reshape(n_samples * n, 2 * n)


@dataclass(frozen=True)
class BaseParameters:
    """The identifiable combinations of π: β = π[independent] + combination @ π[dependent].

    Attributes:
        independent: indices of π kept as base columns (r,).
        dependent: the other indices (p − r,).
        combination: K (r, p − r) [m, m², …: the units of the ratio of the two parameters].
        names: the parameter names of π.
    """

    independent: np.ndarray
    dependent: np.ndarray
    combination: np.ndarray
    names: tuple[str, ...]

    @property
    def rank(self) -> int:
        """Number of base parameters r."""
        return len(self.independent)

    def of(self, pi: np.ndarray) -> np.ndarray:
        """β (r,) of a full parameter vector π."""
        pi = np.asarray(pi, float)
        return pi[self.independent] + self.combination @ pi[self.dependent]

    def unidentifiable(self) -> list[str]:
        """Parameters that enter no base parameter (no joint torque depends on them)."""
        unused = np.all(np.abs(self.combination) < 1e-9, axis=0)
        return [self.names[i] for i in self.dependent[unused]]

    def expressions(self, digits: int = 4) -> list[str]:
        """Each base parameter as text, e.g. ``"Izz1 + 0.1865 m2 + …"``."""
        out = []
        for i, row in zip(self.independent, self.combination):
            terms = [self.names[i]]
            for j, k in zip(self.dependent, row):
                if abs(k) > 10 ** -digits:
                    terms.append(f"{'+' if k > 0 else '−'} {abs(k):.{digits}g} {self.names[j]}")
            out.append(" ".join(terms))
        return out


def base_parameters(model: pin.Model, n_samples: int = 300, seed: int = 0,
                    tol: float = 1e-8) -> BaseParameters:
    """The base parameters of a fixed-base model by QR with column pivoting of the regressor
    stacked over ``n_samples`` random states (q uniform in [−π, π], q̇, q̈ standard normal).

    A diagonal entry of R below ``tol`` × the largest ends the rank; K = R₁₁⁻¹ R₁₂.
    """
    rng = np.random.default_rng(seed)
    reg = Regressor(model)
    n = model.nv
    q = rng.uniform(-np.pi, np.pi, (n_samples, n))
    w = reg.stacked(q, rng.standard_normal((n_samples, n)), rng.standard_normal((n_samples, n)))
    from scipy.linalg import qr  # kept off the run path's imports
    _, r, perm = qr(w, mode="economic", pivoting=True)
    diag = np.abs(np.diag(r))
    rank = int(np.sum(diag > tol * diag[0]))
    k = np.linalg.solve(r[:rank, :rank], r[:rank, rank:])
    k[np.abs(k) < 1e-12] = 0.0
    ind, dep = perm[:rank], perm[rank:]
    order = np.argsort(ind)  # base parameters in the order of π
    return BaseParameters(ind[order], dep, k[order], tuple(parameter_names(model.njoints - 1)))


@dataclass(frozen=True)
class LinearFit:
    """A weighted least-squares fit A x ≈ b with row weights 1/σ_joint.

    Attributes:
        values: x (p,).
        std: standard deviation of each x (p,) (σ² (AᵀWA)⁻¹, white-residual assumption); inf
            for a parameter the data do not determine (a component in A's null space).
        covariance: (p, p).
        joint_sigma_nm: the residual σ of each joint used as weights (n,) [N·m].
        residual_rms_nm: RMS of the residual per joint (n,) [N·m].
        condition: condition number of the weighted, column-scaled A.
        active_bounds: the bound constraints active at the solution (names), if any.
        std_white: the standard deviations under the white-residual assumption (equal to
            ``std`` when the fit was asked for no correlation lag).
        correlation_lag: samples of residual correlation counted in ``std`` (0: white).
    """

    values: np.ndarray
    std: np.ndarray
    covariance: np.ndarray
    joint_sigma_nm: np.ndarray
    residual_rms_nm: np.ndarray
    condition: float
    active_bounds: tuple[int, ...] = field(default_factory=tuple)
    std_white: np.ndarray | None = None
    correlation_lag: int = 0


def weighted_least_squares(a: np.ndarray, b: np.ndarray, n_joints: int = 3,
                           lower: np.ndarray | None = None, lag: int = 0) -> LinearFit:
    """Two-step weighted least squares of stacked joint rows (rows 3k + i = joint i).

    An ordinary fit gives each joint's residual σ_i; the rows are then weighted by 1/σ_i and
    refitted (joint 1 carries much smaller torques than joint 2: unweighted, joint 2's noise
    would dominate). ``lower`` (p,) bounds the solution from below (None: unbounded; −inf
    entries: free) — a bounded fit with scipy's ``lsq_linear``.

    The standard deviations: σ²(AᵀWA)⁻¹ assumes white residuals. Logged residuals are not
    white — the wind is a sum of slow sinusoids, and the low-pass filter correlates neighbouring
    samples — so with ``lag`` > 0 the covariance is the Newey–West (Bartlett-kernel) sandwich
    (AᵀWA)⁻¹ S (AᵀWA)⁻¹, S summing the score products g_k g_{k±l}ᵀ of the samples up to ``lag``
    samples apart (g_k = the weighted rows of sample k times their residuals): standard
    deviations that count the residuals' correlation instead of assuming it away.
    """
    a, b = np.asarray(a, float), np.asarray(b, float)
    x = _solve(a, b, lower)
    res = (b - a @ x).reshape(-1, n_joints)
    sigma = np.maximum(rms(res, axis=0), 1e-12)
    weights = np.tile(1.0 / sigma, len(res))
    aw, bw = a * weights[:, None], b * weights
    x = _solve(aw, bw, lower)
    res = (b - a @ x).reshape(-1, n_joints)
    dof = max(1, len(bw) - a.shape[1])
    s2 = float(np.sum((bw - aw @ x) ** 2) / dof)
    norms = np.linalg.norm(aw, axis=0)
    scale = np.where(norms > 0, norms, 1.0)
    normal = (aw / scale).T @ (aw / scale)
    bread = np.linalg.pinv(normal)
    cov_white = s2 * bread / np.outer(scale, scale)
    # a parameter with a component in the data's null space is not determined: infinite std
    eig, vec = np.linalg.eigh(normal)
    null = vec[:, eig < 1e-10 * max(eig[-1], 1e-300)]
    unseen = np.any(np.abs(null) > 1e-6, axis=1) | (norms == 0)
    cov = cov_white
    if lag > 0:
        ew = (bw - aw @ x).reshape(-1, n_joints)
        g = np.einsum("kip,ki->kp", (aw / scale).reshape(len(ew), n_joints, -1), ew)
        meat = g.T @ g
        for step in range(1, min(lag, len(g) - 1) + 1):
            c = g[step:].T @ g[:-step]
            meat += (1.0 - step / (lag + 1)) * (c + c.T)
        cov = bread @ meat @ bread / np.outer(scale, scale)
    active = () if lower is None else tuple(int(i) for i in np.flatnonzero(
        np.isfinite(lower) & (x <= lower + 1e-12)))
    std, std_white = (np.where(unseen, np.inf, np.sqrt(np.maximum(np.diag(c), 0.0)))
                      for c in (cov, cov_white))
    return LinearFit(x, std, cov, sigma, rms(res, axis=0), float(np.linalg.cond(aw / scale)),
                     active, std_white, int(lag))


def _solve(a, b, lower):
    if lower is None:
        return np.linalg.lstsq(a, b, rcond=None)[0]
    from scipy.optimize import lsq_linear  # kept off the run path's imports
    scale = np.maximum(np.linalg.norm(a, axis=0), 1e-300)
    lo = np.where(np.isfinite(lower), lower * scale, -np.inf)
    return lsq_linear(a / scale, b, bounds=(lo, np.full(a.shape[1], np.inf)),
                      method="bvls", tol=1e-14).x / scale


@dataclass(frozen=True)
class StructuredFit:
    """The physically consistent fit π = s·π_desc + m_p·π_payload(1 kg) plus friction.

    Attributes:
        mass_scale: s, the common factor on the description's body masses and inertias.
        payload_kg: m_p, the payload sphere at the wrist centre [kg].
        viscous_nm_s_rad: b_i per joint [N·m·s/rad].
        coulomb_nm: c_i per joint [N·m].
        std: standard deviations of (s, m_p, b_1…b_n, c_1…c_n).
        fit: the underlying :class:`LinearFit`.
        pi: the identified π (10 n,).
        pi_std: standard deviation of each entry of π (from s and m_p).
    """

    mass_scale: float
    payload_kg: float
    viscous_nm_s_rad: np.ndarray
    coulomb_nm: np.ndarray
    std: np.ndarray
    fit: LinearFit
    pi: np.ndarray
    pi_std: np.ndarray


def fit_structured(y: np.ndarray, friction: np.ndarray | None, tau: np.ndarray,
                   pi_description: np.ndarray, pi_payload_unit: np.ndarray,
                   n_joints: int = 3, lag: int = 0,
                   nuisance: np.ndarray | None = None) -> StructuredFit:
    """Fit s ≥ 0, m_p ≥ 0, b ≥ 0, c ≥ 0 to stacked torques ``tau`` (N·n,).

    Args:
        y: stacked rigid-body regressor (N·n, 10 n).
        friction: stacked friction columns (N·n, 2 n) or None (no friction in the model).
        tau: stacked joint torques [N·m].
        pi_description: π of the description's arm (10 n,).
        pi_payload_unit: π of a 1-kg payload at the wrist centre (10 n,; zero but body n).
        lag: residual correlation counted in the standard deviations [samples]
            (:func:`weighted_least_squares`).
        nuisance: extra free columns fitted alongside (N·n, k) (the disturbance tones of
            :func:`tone_columns`), or None; their coefficients end ``fit.values``.
    """
    cols = [y @ pi_description, y @ pi_payload_unit]
    a = np.column_stack(cols + ([friction] if friction is not None else []))
    lower = np.zeros(a.shape[1])
    if nuisance is not None and nuisance.shape[1]:
        a = np.hstack([a, nuisance])
        lower = np.concatenate([lower, np.full(nuisance.shape[1], -np.inf)])
    fit = weighted_least_squares(a, tau, n_joints, lower=lower, lag=lag)
    basis = np.column_stack([pi_description, pi_payload_unit])
    pi = basis @ fit.values[:2]
    pi_std = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", basis, fit.covariance[:2, :2], basis), 0))
    n = n_joints
    fr = fit.values[2:2 + 2 * n] if friction is not None else np.zeros(2 * n)
    return StructuredFit(float(fit.values[0]), float(fit.values[1]), fr[:n].copy(),
                         fr[n:].copy(), fit.std, fit, pi, pi_std)


def link_inertials(pi: np.ndarray) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """(mass [kg], COM (3,) [m], inertia about the COM (3, 3) [kg·m²]) of each body of π."""
    out = []
    for j in range(len(pi) // 10):
        m, hx, hy, hz, ixx, ixy, iyy, ixz, iyz, izz = np.asarray(pi[10 * j:10 * j + 10], float)
        com = np.array([hx, hy, hz]) / m if m != 0 else np.zeros(3)
        at_origin = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        out.append((float(m), com, at_origin - m * (com @ com * np.eye(3) - np.outer(com, com))))
    return out


def physically_consistent(pi: np.ndarray, tol: float = 1e-12) -> list[str]:
    """The violations of physical consistency of π (empty list: consistent).

    Per body: mass > 0; inertia about the COM symmetric positive definite; principal moments
    obeying the triangle inequality I1 + I2 ≥ I3.
    """
    problems = []
    for j, (mass, _com, inertia) in enumerate(link_inertials(pi), start=1):
        if not mass > tol:
            problems.append(f"body {j}: mass {mass:.4g} kg is not positive")
            continue
        moments = np.linalg.eigvalsh(0.5 * (inertia + inertia.T))
        if moments[0] <= tol * max(1.0, moments[-1]):
            problems.append(f"body {j}: inertia not positive definite (moments {moments})")
        elif moments[0] + moments[1] < moments[2] * (1 - 1e-9):
            problems.append(f"body {j}: moments {moments} violate I1 + I2 ≥ I3")
    return problems


def tone_columns(t_s: np.ndarray, segment: np.ndarray, frequencies_hz, n_joints: int = 3
                 ) -> np.ndarray:
    """Columns of narrowband disturbance torques (N·n, 2·n·S·K), rows stacked as in
    :meth:`Regressor.stacked`: for each frequency f_k, each log s (``segment``) and each joint i,
    sin(2π f_k t) and cos(2π f_k t) on joint i's rows of log s (zero elsewhere) — a sinusoid of
    free amplitude and phase per joint and log (the wind's phases differ from run to run).

    Args:
        t_s: (N,) time of each sample in its log [s].
        segment: (N,) index of the log of each sample.
        frequencies_hz: (K,) [Hz].
    """
    t = np.asarray(t_s, float)
    segment = np.asarray(segment)
    logs = np.unique(segment)
    cols = []
    for f in np.atleast_1d(np.asarray(frequencies_hz, float)):
        phase = 2.0 * np.pi * f * t
        for s in logs:
            inside = segment == s
            for wave in (np.sin(phase), np.cos(phase)):
                w = np.where(inside, wave, 0.0)
                for i in range(n_joints):
                    col = np.zeros((len(t), n_joints))
                    col[:, i] = w
                    cols.append(col.reshape(-1))
    return np.column_stack(cols) if cols else np.zeros((len(t) * n_joints, 0))


def _tone_energy(residual: np.ndarray, t_s: np.ndarray, segment: np.ndarray, f_hz: float) -> float:
    """Σ over logs and joints of the residual's energy explained by a sinusoid at ``f_hz``."""
    total = 0.0
    for s in np.unique(segment):
        inside = segment == s
        a = np.column_stack([np.sin(2 * np.pi * f_hz * t_s[inside]),
                             np.cos(2 * np.pi * f_hz * t_s[inside])])
        coef = np.linalg.lstsq(a, residual[inside], rcond=None)[0]
        total += float(np.sum((a @ coef) ** 2))
    return total


def strongest_tone(residual: np.ndarray, t_s: np.ndarray, segment: np.ndarray, dt_s: float,
                   band_hz: tuple[float, float], threshold: float, padding: int = 8
                   ) -> float | None:
    """The frequency [Hz] of the strongest narrowband component of ``residual`` (N, n) in
    ``band_hz``, or None when there is none.

    The power spectrum of every log and joint (Hann window, zero-padded ``padding``×) is summed;
    its largest value in the band counts as a tone when it is at least ``threshold`` × the band's
    median (a sinusoid's power grows with the log's length, a broadband residual's does not).
    The peak is refined to the frequency whose sinusoids (free amplitude and phase per log and
    joint) explain the most residual energy, within one grid step of it (a grid of 21, then a
    bounded scalar search to 1e-6 Hz).
    """
    r = np.asarray(residual, float)
    t, segment = np.asarray(t_s, float), np.asarray(segment)
    logs = np.unique(segment)
    longest = max(int(np.sum(segment == s)) for s in logs)
    nfft = int(2 ** np.ceil(np.log2(padding * longest)))
    freq = np.fft.rfftfreq(nfft, dt_s)
    power = np.zeros(len(freq))
    for s in logs:
        x = r[segment == s]
        x = (x - x.mean(axis=0)) * np.hanning(len(x))[:, None]
        power += np.sum(np.abs(np.fft.rfft(x, n=nfft, axis=0)) ** 2, axis=1)
    band = (freq >= band_hz[0]) & (freq <= band_hz[1])
    if not np.any(band):
        return None
    k = np.flatnonzero(band)[np.argmax(power[band])]
    if power[k] < threshold * np.median(power[band]):
        return None
    step = freq[1] - freq[0]
    grid = np.linspace(freq[k] - step, freq[k] + step, 21)
    best = grid[int(np.argmax([_tone_energy(r, t, segment, f) for f in grid]))]
    from scipy.optimize import minimize_scalar  # kept off the run path's imports
    fine = minimize_scalar(lambda f: -_tone_energy(r, t, segment, f),
                           bounds=(best - 0.1 * step, best + 0.1 * step), method="bounded",
                           options={"xatol": 1e-6})
    return float(fine.x)


def parameter_scales(pi_prior: np.ndarray) -> np.ndarray:
    """The size of each parameter of π (10 n,) for a body like the prior's: m_j for the mass,
    m_j L_j for a first moment, m_j L_j² for an inertia, L_j = √(tr Σ_j / m_j) the body's
    radius of gyration about its joint frame (Σ = ∫ r rᵀ dm) [kg, kg·m, kg·m²]."""
    out = []
    for p in np.asarray(pi_prior, float).reshape(-1, 10):
        m = p[0]
        second_moment = 0.5 * (p[4] + p[6] + p[9])  # tr Σ = ½ tr I
        length = np.sqrt(max(second_moment / m, 1e-12)) if m > 0 else 1.0
        out.append(m * np.array([1.0, length, length, length] + [length ** 2] * 6))
    return np.concatenate(out)


def unexcited_parameters(basis: BaseParameters, std: np.ndarray, pi_prior: np.ndarray,
                         relative_std: float = 0.1) -> list[dict]:
    """The base parameters the data leave undetermined: each base parameter β_i (of
    ``basis``) whose standard deviation from the data alone (``std`` (r,), a prior-free fit)
    exceeds ``relative_std`` × its size: the size of its leading parameter plus those of the
    dependent ones it lumps, each times its coefficient (:func:`parameter_scales`).

    Returns:
        ``[{"expression", "std", "relative_std"}]``, worst first; the structurally
        unidentifiable parameters (:meth:`BaseParameters.unidentifiable`) are not in it.
    """
    sizes = parameter_scales(pi_prior)
    scale = sizes[basis.independent] + np.abs(basis.combination) @ sizes[basis.dependent]
    rel = np.asarray(std, float)[:basis.rank] / np.maximum(scale, 1e-300)
    expressions = basis.expressions()
    out = [{"expression": expressions[i], "std": float(std[i]), "relative_std": float(rel[i])}
           for i in np.argsort(-rel) if rel[i] > relative_std]
    return out
