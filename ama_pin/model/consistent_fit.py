"""The physically consistent fit of every body's inertial parameters: a log-Cholesky
parametrisation of each body's pseudo-inertia, solved by least squares with the description as a
prior of stated weight.

The pseudo-inertia of a body (Wensing, Kim & Slotine 2017) holds its 10 inertial parameters
π = [m, h_x, h_y, h_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz] (first moments h = m c and the
inertia I about the frame origin, Pinocchio's order)::

    J = [[Σ, h], [hᵀ, m]],   Σ = ½ tr(I) 1 − I   (the second moment ∫ r rᵀ dm)

and the body is physically consistent — a positive mass and an inertia about the COM that is
positive definite and obeys the triangle inequalities — exactly when J is positive definite.
Rucker & Wensing (2022) write every positive-definite J as J = U Uᵀ with the upper-triangular

    U = e^α [[e^d1, s12, s13, t1], [0, e^d2, s23, t2], [0, 0, e^d3, t3], [0, 0, 0, 1]],

ten unconstrained numbers θ = (α, d1, d2, d3, s12, s23, s13, t1, t2, t3) per body: any θ gives a
consistent body, so the fit is an unconstrained nonlinear least squares over θ (plus the friction
coefficients, bounded at zero, and free nuisance columns such as the disturbance tones).

The cost (each data row weighted by 1/σ of its joint, so one sample's residual counts ≈ 1)::

    Σ_k |W (Y_k π(θ) + F_k f + N_k ν − τ_k)|²  +  Σ_j |D_j (J_j(θ) − J_j⁰) D_j|²_F / (ρ m_j⁰)²

The prior term holds each body's pseudo-inertia near the description's J⁰ with a relative
standard deviation ρ (``prior_relative_std``): D_j = diag(1/L_j, 1/L_j, 1/L_j, 1) measures the
lengths in units of L_j = √(tr Σ_j⁰ / m_j⁰), the body's radius of gyration about its joint frame,
so a mass, a first moment and an inertia that each differ from the description's by ρ of their
size cost about one sample's residual each. Where the data see a parameter, thousands of rows
outweigh the prior; where they do not, the prior decides.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ama_pin.core.rms import rms

__all__ = ["pseudo_inertia", "parameters_of_pseudo_inertia", "log_cholesky_parameters",
           "parameters_of_log_cholesky", "ConsistentFit", "fit_consistent",
           "DEFAULT_PRIOR_RELATIVE_STD"]

DEFAULT_PRIOR_RELATIVE_STD = 0.3
"""ρ: the description's bodies are trusted to within 30 % (docs/identify.md)."""

_UPPER = ((0, 1), (1, 2), (0, 2))  # s12, s23, s13 positions in U


def pseudo_inertia(pi: np.ndarray) -> np.ndarray:
    """J (4, 4) of one body's π (10,) [kg, kg·m, kg·m²]."""
    m, hx, hy, hz, ixx, ixy, iyy, ixz, iyz, izz = np.asarray(pi, float)
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    out = np.empty((4, 4))
    out[:3, :3] = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    out[:3, 3] = out[3, :3] = (hx, hy, hz)
    out[3, 3] = m
    return out


def parameters_of_pseudo_inertia(j: np.ndarray) -> np.ndarray:
    """π (10,) of a pseudo-inertia J (4, 4) (the inverse of :func:`pseudo_inertia`)."""
    sigma = 0.5 * (j[:3, :3] + j[:3, :3].T)
    inertia = np.trace(sigma) * np.eye(3) - sigma
    return np.array([j[3, 3], j[0, 3], j[1, 3], j[2, 3], inertia[0, 0], inertia[0, 1],
                     inertia[1, 1], inertia[0, 2], inertia[1, 2], inertia[2, 2]])


def _upper_factor(theta: np.ndarray) -> np.ndarray:
    alpha, d1, d2, d3, s12, s23, s13, t1, t2, t3 = theta
    u = np.array([[np.exp(d1), s12, s13, t1], [0.0, np.exp(d2), s23, t2],
                  [0.0, 0.0, np.exp(d3), t3], [0.0, 0.0, 0.0, 1.0]])
    return np.exp(alpha) * u


def _factor_derivatives(theta: np.ndarray) -> np.ndarray:
    """dU/dθ_i (10, 4, 4) of one body."""
    alpha, d1, d2, d3 = theta[:4]
    scale = np.exp(alpha)
    out = np.zeros((10, 4, 4))
    out[0] = _upper_factor(theta)
    for k, d in enumerate((d1, d2, d3)):
        out[1 + k, k, k] = scale * np.exp(d)
    for k, (a, b) in enumerate(_UPPER):
        out[4 + k, a, b] = scale
    for k in range(3):
        out[7 + k, k, 3] = scale
    return out


def _pseudo_inertia_derivatives(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(J (4, 4), dJ/dθ_i (10, 4, 4)) of one body."""
    u = _upper_factor(theta)
    du = _factor_derivatives(theta)
    du_ut = du @ u.T
    return u @ u.T, du_ut + np.transpose(du_ut, (0, 2, 1))


def _parameters_jacobian(theta: np.ndarray) -> np.ndarray:
    """dπ/dθ (10 n, 10 n), block diagonal."""
    theta = np.asarray(theta, float).reshape(-1, 10)
    out = np.zeros((10 * len(theta), 10 * len(theta)))
    for b, t in enumerate(theta):
        _, dj = _pseudo_inertia_derivatives(t)
        out[10 * b:10 * b + 10, 10 * b:10 * b + 10] = np.column_stack(
            [parameters_of_pseudo_inertia(d) for d in dj])
    return out


def parameters_of_log_cholesky(theta: np.ndarray) -> np.ndarray:
    """π (10 n,) of log-Cholesky parameters θ (10 n,): every body consistent by construction."""
    theta = np.asarray(theta, float).reshape(-1, 10)
    out = []
    for t in theta:
        u = _upper_factor(t)
        out.append(parameters_of_pseudo_inertia(u @ u.T))
    return np.concatenate(out)


def log_cholesky_parameters(pi: np.ndarray, floor: float = 1e-9) -> np.ndarray:
    """θ (10 n,) of π (10 n,). A pseudo-inertia that is only semi-definite (an ideal thin rod
    alone on a body) is first lifted to eigenvalues ≥ ``floor`` × its largest.

    Raises:
        ValueError: a body with a non-positive mass.
    """
    pi = np.asarray(pi, float).reshape(-1, 10)
    flip = np.eye(4)[::-1]
    out = []
    for k, p in enumerate(pi):
        if not p[0] > 0:
            raise ValueError(f"body {k + 1}: mass {p[0]:.4g} kg, expected > 0")
        j = pseudo_inertia(p)
        w, v = np.linalg.eigh(j)
        j = (v * np.maximum(w, floor * w[-1])) @ v.T
        u = flip @ np.linalg.cholesky(flip @ j @ flip) @ flip  # J = U Uᵀ, U upper
        scale = u[3, 3]
        d = np.log(np.diag(u)[:3] / scale)
        s = [u[a, b] / scale for a, b in _UPPER]
        out.append(np.concatenate([[np.log(scale)], d, s, u[:3, 3] / scale]))
    return np.concatenate(out)


@dataclass(frozen=True)
class ConsistentFit:
    """The result of :func:`fit_consistent`.

    Attributes:
        pi: the identified π (10 n,), every body physically consistent.
        pi_std: standard deviation of each entry of π (10 n,) (posterior: data and prior,
            white residuals assumed).
        viscous_nm_s_rad: b_i per joint [N·m·s/rad].
        coulomb_nm: c_i per joint [N·m].
        friction_std: standard deviations of (b_1…b_n, c_1…c_n).
        nuisance: the coefficients of the nuisance columns.
        prior_relative_std: ρ, the prior's stated weight.
        joint_sigma_nm: the residual σ of each joint used as weights (n,) [N·m].
        residual_rms_nm: RMS of the training residual per joint (n,) [N·m].
        prior_cost: the prior term at the solution (≈ the number of bodies × 10 × (Δ/ρ)²).
        converged: whether the solver met its tolerance.
    """

    pi: np.ndarray
    pi_std: np.ndarray
    viscous_nm_s_rad: np.ndarray
    coulomb_nm: np.ndarray
    friction_std: np.ndarray
    nuisance: np.ndarray
    prior_relative_std: float
    joint_sigma_nm: np.ndarray
    residual_rms_nm: np.ndarray
    prior_cost: float
    converged: bool


def _prior_scales(pi_prior: np.ndarray) -> list[np.ndarray]:
    """D_j / √(m_j⁰) as a (4,) diagonal per body (see the module docstring)."""
    out = []
    for p in np.asarray(pi_prior, float).reshape(-1, 10):
        j = pseudo_inertia(p)
        length = np.sqrt(max(np.trace(j[:3, :3]) / p[0], 1e-12))
        out.append(np.array([1 / length, 1 / length, 1 / length, 1.0]))
    return out


def _prior_rows(theta: np.ndarray, j_prior: list[np.ndarray], scales: list[np.ndarray],
                masses: np.ndarray, rho: float) -> tuple[np.ndarray, np.ndarray]:
    """The prior's residual rows (10 n,) and their Jacobian in θ (10 n, 10 n)."""
    iu = np.triu_indices(4)
    weight = np.where(iu[0] == iu[1], 1.0, np.sqrt(2.0))  # Frobenius norm of a symmetric matrix
    theta = theta.reshape(-1, 10)
    rows, jac = [], np.zeros((10 * len(theta), 10 * len(theta)))
    for b, (t, j0, d, m) in enumerate(zip(theta, j_prior, scales, masses)):
        j, dj = _pseudo_inertia_derivatives(t)
        dd = np.outer(d, d)
        rows.append(weight * (dd * (j - j0))[iu] / (rho * m))
        jac[10 * b:10 * b + 10, 10 * b:10 * b + 10] = (weight * (dd * dj)[:, iu[0], iu[1]]
                                                       / (rho * m)).T
    return np.concatenate(rows), jac


def fit_consistent(y: np.ndarray, friction: np.ndarray | None, tau: np.ndarray,
                   pi_prior: np.ndarray, prior_relative_std: float = DEFAULT_PRIOR_RELATIVE_STD,
                   n_joints: int = 3, nuisance: np.ndarray | None = None) -> ConsistentFit:
    """Fit every body's π (log-Cholesky, consistent), friction b, c ≥ 0 and free nuisance
    coefficients to stacked torques.

    Args:
        y: stacked rigid-body regressor (N·n, 10 n) (:class:`~ama_pin.model.identification.Regressor`).
        friction: stacked friction columns (N·n, 2 n) or None.
        tau: stacked joint torques (N·n,) [N·m].
        pi_prior: the description's π (10 n,): the prior and the starting point.
        prior_relative_std: ρ > 0 (module docstring).
        n_joints: n.
        nuisance: extra free columns (N·n, k) or None.

    Raises:
        ValueError: ρ not positive, or a prior body without mass.
    """
    if not prior_relative_std > 0:
        raise ValueError(f"prior_relative_std: expected ρ > 0, got {prior_relative_std}")
    y, tau = np.asarray(y, float), np.asarray(tau, float)
    n_fr = 0 if friction is None else friction.shape[1]
    extra = np.zeros((len(tau), 0)) if nuisance is None else np.asarray(nuisance, float)
    a = np.hstack([y] + ([friction] if friction is not None else []) + [extra])
    # joint σ from the least-norm linear fit (its residual is the smallest any π can reach)
    x0 = np.linalg.lstsq(a, tau, rcond=None)[0]
    sigma = np.maximum(rms((tau - a @ x0).reshape(-1, n_joints), axis=0), 1e-9)
    w = np.tile(1.0 / sigma, len(tau) // n_joints)
    aw, bw = a * w[:, None], tau * w
    from scipy.linalg import qr  # kept off the run path's imports
    from scipy.optimize import least_squares
    q, r = qr(aw, mode="economic")
    c = q.T @ bw
    dropped = float(bw @ bw - c @ c)  # the part of |bw|² no parameter can reach
    n_pi = y.shape[1]
    j_prior = [pseudo_inertia(p) for p in np.asarray(pi_prior, float).reshape(-1, 10)]
    scales = _prior_scales(pi_prior)
    masses = np.asarray(pi_prior, float).reshape(-1, 10)[:, 0]

    def unpack(x):
        return parameters_of_log_cholesky(x[:n_pi]), x[n_pi:]

    def residual(x):
        pi, rest = unpack(x)
        return np.concatenate([r @ np.concatenate([pi, rest]) - c,
                               _prior_rows(x[:n_pi], j_prior, scales, masses,
                                           prior_relative_std)[0]])

    def jacobian(x):
        data = np.hstack([r[:, :n_pi] @ _parameters_jacobian(x[:n_pi]), r[:, n_pi:]])
        prior = _prior_rows(x[:n_pi], j_prior, scales, masses, prior_relative_std)[1]
        return np.vstack([data, np.hstack([prior, np.zeros((n_pi, len(x) - n_pi))])])

    theta0 = log_cholesky_parameters(pi_prior)
    rest0 = np.linalg.lstsq(a[:, n_pi:] * w[:, None], bw - aw[:, :n_pi] @ pi_prior,
                            rcond=None)[0] if a.shape[1] > n_pi else np.zeros(0)
    rest0[:n_fr] = np.maximum(rest0[:n_fr], 0.0)
    lower = np.concatenate([np.full(n_pi, -np.inf), np.zeros(n_fr),
                            np.full(extra.shape[1], -np.inf)])
    # ftol: a body near the boundary of consistency (a thin tube: ∫y² dm ≈ 0) has log-Cholesky
    # parameters that creep toward it, the boundary lying at infinity in θ; a relative change of
    # the cost of 1e-5 is far below one unit of χ² (the cost counts weighted residuals).
    sol = least_squares(residual, np.concatenate([theta0, rest0]), jac=jacobian,
                        bounds=(lower, np.inf), method="trf", xtol=1e-10, ftol=1e-5,
                        gtol=1e-10, max_nfev=500)
    pi, rest = unpack(sol.x)
    prior = _prior_rows(sol.x[:n_pi], j_prior, scales, masses, prior_relative_std)[0]
    cov_pi, cov_rest = _posterior(sol, n_pi, r, dropped, len(bw))
    res = (tau - a @ np.concatenate([pi, rest])).reshape(-1, n_joints)
    return ConsistentFit(pi, np.sqrt(np.maximum(cov_pi, 0.0)), rest[:n_fr // 2].copy(),
                         rest[n_fr // 2:n_fr].copy(),
                         np.sqrt(np.maximum(cov_rest[:n_fr], 0.0)), rest[n_fr:].copy(),
                         float(prior_relative_std), sigma, rms(res, axis=0),
                         float(prior @ prior), bool(sol.success))


def _posterior(sol, n_pi: int, r: np.ndarray, dropped: float, n_rows: int):
    """Variances of π and of the linear coefficients from the Gauss–Newton Hessian at the
    solution (the data's residual variance s² scaling it), π's through dπ/dθ."""
    jac = sol.jac
    data_rows = r.shape[0]
    s2 = (float(sol.fun[:data_rows] @ sol.fun[:data_rows]) + max(dropped, 0.0)) / max(
        1, n_rows - len(sol.x))
    cov = s2 * np.linalg.pinv(jac.T @ jac)
    d_pi = _parameters_jacobian(sol.x[:n_pi])
    cov_pi = np.einsum("ij,jk,ik->i", d_pi, cov[:n_pi, :n_pi], d_pi)
    return cov_pi, np.diag(cov)[n_pi:]
