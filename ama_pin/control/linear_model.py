"""The MPC's prediction model: the dynamics linearised about the current state and discretised.

About the measured state x0 = [q0; q̇0] and the last torque u0 = u(k−1), with a known extra
torque τ_e (the compensator's f̂0, the observer's d̂) held over the horizon:

    q̈ = FD(q, q̇, u + τ_e) ≈ q̈0 + J_q δq + J_q̇ δq̇ + M⁻¹ δu,
    δẋ = f0 + A_c δx + B_c δu,   A_c = [[0, I], [J_q, J_q̇]],  B_c = [0; M⁻¹],  f0 = [q̇0; q̈0],

discretised exactly for a torque held over T (zero-order hold):

    δx(k+1) = A_d δx(k) + B_d δu(k) + c_d,   A_d = e^{A_c T},  Ψ = ∫₀ᵀ e^{A_c s} ds,
    B_d = Ψ B_c,  c_d = Ψ f0,

with e^{A_c T} and Ψ from their power series (‖A_c T‖ ≪ 1 at T = 0.01 s: 5 terms leave a
relative error below 1e-12 for the arm's gravity stiffness; the tests compare with scipy's
expm). Deviations δx = x − x0, δu = u − u0 make u(k−1) part of the model (the fix of printed
Eq. 18).

:class:`PredictionModelBuilder` is the per-step form the MPC uses: for the paper's nominal model
(constant diagonal M0, C0 = 0) with a constant inertia offset Θ it precomputes M_eff⁻¹ and
S = M_eff⁻¹ M0 once and evaluates the same series in 3×3 blocks (A_c² = diag(J, J), so every
power of A_c T is block-diagonal or block-anti-diagonal in K = J T²); other models take the
general path (:func:`prediction_model`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from ama_pin.model.dynamics import Dynamics, FullDynamics, NominalDynamics

_SERIES_TERMS = 5
_EYE6 = np.eye(6)
_EYE6.setflags(write=False)
_FD_STEP = 1e-6


@dataclass(frozen=True)
class DiscreteModel:
    """δx(k+1) = ad δx(k) + bd δu(k) + drift about (x0, u0); x = [q; q̇].

    Attributes:
        ad: (6, 6) state matrix.
        bd: (6, 3) input matrix [per N·m].
        drift: (6,) free motion over one period from (x0, u0) [rad, rad/s].
        x0: (6,) the linearisation state [rad, rad/s].
        u0: (3,) the linearisation torque u(k−1) [N·m].
    """

    ad: np.ndarray
    bd: np.ndarray
    drift: np.ndarray
    x0: np.ndarray
    u0: np.ndarray


@dataclass(frozen=True)
class Linearisation:
    """q̈ ≈ ddq + ddq_dq δq + ddq_dv δq̇ + minv δτ about one point (mass = minv⁻¹)."""

    ddq: np.ndarray
    ddq_dq: np.ndarray
    ddq_dv: np.ndarray
    minv: np.ndarray
    mass: np.ndarray


def linearise(dynamics: Dynamics, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> Linearisation:
    """Forward dynamics and its Jacobians at (q, q̇, τ).

    Pinocchio's analytical ABA derivatives for :class:`FullDynamics`, closed forms for
    :class:`NominalDynamics`, central finite differences for any other :class:`Dynamics`.
    """
    if isinstance(dynamics, FullDynamics):
        ddq_dq, ddq_dv, minv = pin.computeABADerivatives(dynamics.model, dynamics.data, q, dq, tau)
        minv = 0.5 * (minv + minv.T)
        return Linearisation(dynamics.data.ddq.copy(), ddq_dq.copy(), ddq_dv.copy(), minv,
                             np.linalg.inv(minv))
    if isinstance(dynamics, NominalDynamics):
        par = dynamics.params
        mass = dynamics.mass_matrix(q)
        m_inv = 1.0 / np.diag(mass)
        grav = np.array(par.mass_kg) * par.gravity_m_s2 * np.array(par.lever_m)
        # G0 = −m g a sin q  ⇒  ∂q̈/∂q = −M0⁻¹ ∂G0/∂q = diag(m g a cos q / M0)
        return Linearisation(dynamics.forward_dynamics(q, dq, tau),
                             np.diag(grav * np.cos(q) * m_inv), np.zeros((3, 3)), np.diag(m_inv),
                             mass)
    return _linearise_fd(dynamics, q, dq, tau)


def _linearise_fd(dynamics: Dynamics, q, dq, tau) -> Linearisation:
    eye = np.eye(len(q)) * _FD_STEP
    fd = dynamics.forward_dynamics

    def jac(f):
        return np.stack([(f(e) - f(-e)) / (2 * _FD_STEP) for e in eye], axis=1)

    return Linearisation(fd(q, dq, tau), jac(lambda e: fd(q + e, dq, tau)),
                         jac(lambda e: fd(q, dq + e, tau)), jac(lambda e: fd(q, dq, tau + e)),
                         dynamics.mass_matrix(q))


def discretise(lin: Linearisation, x0: np.ndarray, u0: np.ndarray, dt_s: float) -> DiscreteModel:
    """Zero-order-hold discretisation of the linearised model over ``dt_s`` [s]."""
    n = len(u0)
    eye = _EYE6 if n == 3 else np.eye(2 * n)
    ac = np.zeros((2 * n, 2 * n))
    ac[:n, n:] = eye[:n, :n]
    ac[n:, :n] = lin.ddq_dq
    ac[n:, n:] = lin.ddq_dv
    at = ac * dt_s
    # Ψ = T Σ_j (A T)^j / (j+1)!  (Horner), A_d = I + A_c Ψ
    series = eye + at / (_SERIES_TERMS + 1)
    for j in range(_SERIES_TERMS - 1, 0, -1):
        series = eye + (at @ series) * (1.0 / (j + 1))
    psi = series * dt_s
    ad = np.eye(2 * n) + ac @ psi
    bd = psi[:, n:] @ lin.minv
    drift = psi @ np.concatenate([x0[n:], lin.ddq])
    return DiscreteModel(ad, bd, drift, x0, u0)


def with_mass_offset(lin: Linearisation, mass_offset: np.ndarray,
                     cache: dict | None = None) -> Linearisation:
    """The linearisation of M_eff q̈ + n = τ with M_eff = M − Θ, from that of M q̈ + n = τ.

    M q̈ = τ − n gives the torque-space terms; q̈' = M_eff⁻¹ (τ − n) = S q̈ with S = M_eff⁻¹ M, and
    the Jacobians scale the same way (the ∂M/∂q (q̈' − q̈) term is dropped: it is zero for the
    constant nominal M0 and second order otherwise). ``cache`` (a dict the caller keeps) reuses
    the last inverse while M and Θ do not change (the nominal model's M0 is constant).
    """
    key = (lin.mass.tobytes(), mass_offset.tobytes())
    if cache is not None and cache.get("key") == key:
        mass_eff, minv_eff, s = cache["value"]
    else:
        mass_eff = lin.mass - mass_offset
        minv_eff = np.linalg.inv(mass_eff)
        minv_eff = 0.5 * (minv_eff + minv_eff.T)
        s = minv_eff @ lin.mass
        if cache is not None:
            cache["key"], cache["value"] = key, (mass_eff, minv_eff, s)
    return Linearisation(s @ lin.ddq, s @ lin.ddq_dq, s @ lin.ddq_dv, minv_eff, mass_eff)


def prediction_model(dynamics: Dynamics, q: np.ndarray, dq: np.ndarray, u_prev: np.ndarray,
                     tau_extra: np.ndarray, dt_s: float, frozen: bool = False,
                     mass_offset: np.ndarray | None = None,
                     cache: dict | None = None) -> DiscreteModel:
    """The discrete prediction model about (q, q̇, u(k−1)) with a known extra torque [N·m].

    Args:
        dynamics: the controller's model.
        q, dq: linearisation state [rad, rad/s]; u_prev: u(k−1) [N·m].
        tau_extra: known torque added to u over the horizon (f̂ of the estimator) [N·m].
        dt_s: period T [s].
        frozen: drop the state Jacobians (paper Eq. 18: C q̇ + G frozen at the current state,
            A the double integrator); M⁻¹ is kept.
        mass_offset: Θ [kg·m²]: the model's inertia becomes M − Θ (learned inertia error).
        cache: see :func:`with_mass_offset`.
    """
    q, dq, u_prev = (np.asarray(v, float) for v in (q, dq, u_prev))
    lin = linearise(dynamics, q, dq, u_prev + tau_extra)
    if mass_offset is not None:
        lin = with_mass_offset(lin, mass_offset, cache)
    if frozen:
        zero = np.zeros_like(lin.ddq_dq)
        lin = Linearisation(lin.ddq, zero, zero, lin.minv, lin.mass)
    return discretise(lin, np.concatenate([q, dq]), u_prev, dt_s)


class PredictionModelBuilder:
    """:func:`prediction_model` for a fixed model, period, mode and inertia offset, per step.

    For :class:`NominalDynamics` the constant parts (M_eff⁻¹ = (M0 − Θ)⁻¹, S = M_eff⁻¹ M0,
    m g a / M0) are computed once, and with J = ∂q̈/∂q (ddq_dv = 0 for C0 = 0), K = J T² the
    series of :func:`discretise` is, block by block (same 5 terms),

        Ψ_qq = Ψ_q̇q̇ = T (I + K/3! + K²/5!),   Ψ_qq̇ = T² (I/2! + K/4! + K²/6!),
        Ψ_q̇q = K/2! + K²/4! + K³/6!,            A_d = I + A_c Ψ,  B_d = Ψ[:, q̇] M_eff⁻¹,

    all four blocks from one product of [I K K² K³] with a constant coefficient matrix.

    Any other model is passed to :func:`prediction_model`.

    Args:
        dynamics: the controller's model.
        dt_s: period T [s].
        frozen: see :func:`prediction_model`.
        mass_offset: Θ (3, 3) [kg·m²] or None.
    """

    def __init__(self, dynamics: Dynamics, dt_s: float, frozen: bool = False,
                 mass_offset: np.ndarray | None = None):
        self.dynamics, self.dt_s, self.frozen = dynamics, float(dt_s), frozen
        self.mass_offset = mass_offset
        self._cache: dict = {}
        self._nominal = isinstance(dynamics, NominalDynamics)
        if not self._nominal:
            return
        mass = dynamics.mass_matrix(np.zeros(3))
        m_diag = np.diag(mass).copy()
        if mass_offset is None:
            self._minv = np.diag(1.0 / m_diag)
            self._s = None
        else:
            minv = np.linalg.inv(mass - mass_offset)
            self._minv = 0.5 * (minv + minv.T)
            self._s = self._minv @ mass
        self._m_diag = m_diag
        self._grav = np.array(dynamics.params.mass_kg) * dynamics.params.gravity_m_s2 \
            * np.array(dynamics.params.lever_m)
        self._grav_over_m = self._grav / m_diag
        t = self.dt_s
        # [Ψ_qq Ψ_qq̇ | Ψ_q̇q Ψ_q̇q̇] = [I K K² K³] · (coefficients ⊗ I), Ψ_q̇q̇ = Ψ_qq
        coef = np.array([[t, 0.0, t / 6.0, 0.0, t / 120.0, 0.0],            # Ψ_qq
                         [t * t / 2.0, 0.0, t * t / 24.0, 0.0, t * t / 720.0, 0.0]])  # Ψ_qq̇
        coef_vq = np.array([0.0, 0.5, 1.0 / 24.0, 1.0 / 720.0])              # Ψ_q̇q
        blocks = np.zeros((4, 4))          # rows: powers K⁰ … K³; columns: qq, qq̇, q̇q, q̇q̇
        blocks[:3, 0] = coef[0, [0, 2, 4]]
        blocks[:3, 1] = coef[1, [0, 2, 4]]
        blocks[:, 2] = coef_vq
        blocks[:3, 3] = coef[0, [0, 2, 4]]
        self._series = np.kron(blocks, np.eye(3))                           # (12, 12)
        self._powers = np.zeros((3, 12))
        self._powers[:, :3] = np.eye(3)
        self._e_top = np.hstack([np.eye(3), np.zeros((3, 3))])
        self._e_bottom = np.hstack([np.zeros((3, 3)), np.eye(3)])

    def build(self, q: np.ndarray, dq: np.ndarray, u_prev: np.ndarray,
              tau_extra: np.ndarray, mass_offset: np.ndarray | None = None) -> DiscreteModel:
        """The discrete model about (q, q̇, u(k−1)) with the known torque ``tau_extra`` [N·m].

        ``mass_offset`` must be the Θ the builder was made with (a different one takes the
        general path).
        """
        if not self._nominal or mass_offset is not self.mass_offset:
            return prediction_model(self.dynamics, q, dq, u_prev, tau_extra, self.dt_s,
                                    self.frozen, mass_offset, self._cache)
        t = self.dt_s
        # forward dynamics of M0 q̈ − m g a sin q = τ, then S (the inertia offset)
        ddq = (u_prev + tau_extra + self._grav * np.sin(q)) / self._m_diag
        s = self._s
        powers = self._powers
        if self.frozen:
            jac = np.zeros((3, 3))
        elif s is None:
            jac = np.diag(self._grav_over_m * np.cos(q))
        else:
            jac = s * (self._grav_over_m * np.cos(q))
        if s is not None:
            ddq = s.dot(ddq)
        k1 = powers[:, 3:6]
        np.multiply(jac, t * t, out=k1)
        powers[:, 6:9] = k1.dot(k1)
        powers[:, 9:12] = powers[:, 6:9].dot(k1)
        psi = powers.dot(self._series)          # (3, 12): [Ψ_qq Ψ_qq̇ | Ψ_q̇q Ψ_q̇q̇]
        ad = np.empty((6, 6))
        np.add(psi[:, 6:], self._e_top, out=ad[:3])            # I + Ψ_q̇·  (A_c Ψ, q rows)
        np.add(jac.dot(psi[:, :6]), self._e_bottom, out=ad[3:])  # I + J Ψ_q·
        bd = np.empty((6, 3))
        np.matmul(psi[:, 3:6], self._minv, out=bd[:3])
        np.matmul(psi[:, 9:12], self._minv, out=bd[3:])
        x0 = np.empty(6)
        x0[:3], x0[3:] = q, dq
        v = np.empty(6)
        v[:3], v[3:] = dq, ddq
        drift = psi.reshape(3, 2, 6).dot(v).T.ravel()         # Ψ [q̇; q̈]
        return DiscreteModel(ad, bd, drift, x0, u_prev)
