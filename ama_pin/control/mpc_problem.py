"""The condensed MPC problem: prediction over Np steps as a function of the blocked moves.

Decision variables: one Δu per move block, scaled by the slew limit, v_b = Δu_b / Δu_max ∈ [−1, 1]
(3 per block). Δu is held at v_b Δu_max on every step of block b and is 0 after the last block.
With the deviation model of :mod:`ama_pin.control.linear_model` (δx0 = 0, δu(−1) = 0):

    δu(j) = Σ_{i ≤ j} Δu(i),      δx(k) = E_k c_d + Σ_{i < k} E_{k−i} B_d Δu(i),   k = 1 … Np,

with P_i = A_dⁱ, E_m = Σ_{i<m} P_i. Summing over a block [s_b, e_b) gives the condensed matrix

    Γ(k, b) = (F_{k−s_b} − F_{k−e_b}) B_d Δu_max,   F_m = Σ_{n=1..m} E_n = Σ_{i<m} (m − i) P_i,

(F_m = 0 for m ≤ 0). With Y_i = P_i [B_d Δu_max, c_d], i = 0 … Np − 1 (computed by doubling:
log₂ Np products), F_m Y = Σ_{i<m} (m − i) Y_i is one product with a constant (Np+1, Np)
matrix, Γ(k, b) = F_{k−s_b} Y − F_{k−e_b} Y is a difference of two gathers with index arrays
precomputed once, and the free response E_k c_d = Σ_{i<k} P_i c_d is a cumulative sum (no Python
loop over the horizon). For the QP the rows are scaled
by √Q before the sums (:meth:`MPCProblem.terms`, into buffers allocated once), so that
H = Γ_sᵀ Γ_s + R and g = Γ_sᵀ e_s. The constraint matrix does not depend on the state
and is built once:
u(j) = u(k−1) + Σ_b count(j, b) Δu_max v_b for j = 0 … Np−1 (every step of the horizon), and
the identity rows for |v_b| ≤ 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ama_pin.control.linear_model import DiscreteModel
from ama_pin.control.settings import LimitSettings, MPCSettings
from ama_pin.core.errors import ConfigError


@dataclass(frozen=True)
class Prediction:
    """Condensed prediction X = x0 + free + gamma v (stacked over k = 1 … Np).

    Attributes:
        free: (Np, 6) deviation of the state with all moves zero [rad, rad/s].
        gamma: (6 Np, 3 n_blocks) sensitivity to the scaled moves v.
    """

    free: np.ndarray
    gamma: np.ndarray


@dataclass(frozen=True)
class QPTerms:
    """½ vᵀ H v + gᵀ v subject to l ≤ C v ≤ u (C is :attr:`MPCProblem.constraint_matrix`).

    H and g are the MPC cost's, divided by mean(diag H) (same minimiser, unit scale).
    """

    hessian: np.ndarray
    gradient: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


class MPCProblem:
    """Horizons, blocking, weights and limits, with the index structure precomputed.

    Args:
        settings: the MPC settings (Np, blocks, weights).
        limits: the actuator limits.
        n_joints: number of joints (3).

    Raises:
        ConfigError: inconsistent horizons or non-positive weights/limits.
    """

    def __init__(self, settings: MPCSettings, limits: LimitSettings, n_joints: int = 3):
        _validate(settings, limits)
        self.settings, self.limits, self.n = settings, limits, n_joints
        n_p = settings.prediction_steps
        lens = np.asarray(settings.move_blocks, int)
        starts = np.concatenate([[0], np.cumsum(lens)[:-1]])
        ends = starts + lens
        self.n_blocks = len(lens)
        self.n_var = n_joints * self.n_blocks
        k = np.arange(1, n_p + 1)[:, None]
        nx, nu = 2 * n_joints, n_joints
        # tables laid out (state, step, column): the doubling products are single 2-D GEMMs
        # and Γ comes out with rows (state, k) and columns (b, joint)
        self._y = np.empty((nx, n_p, nu + 1))                            # Y_i, i < Np
        self._fy = np.empty((nx, n_p + 1, nu + 1))                       # F_m Y, m ≤ Np
        self._free = np.empty((nx, n_p))                                 # E_k c_d, k = 1 … Np
        m = np.arange(n_p + 1)[:, None]
        self._f_weights = np.maximum(m - np.arange(n_p)[None, :], 0).astype(float)
        # Γ(k, b) = F_{hi} Y − F_{lo} Y: flat column indices into fy viewed as (6, (Np+1)·4)
        cols = np.arange(nu)[None, :]
        hi = np.clip(k - starts[None, :], 0, n_p).reshape(-1, 1)        # (Np nb, 1), (k, b)
        lo = np.clip(k - ends[None, :], 0, n_p).reshape(-1, 1)
        self._hi_cols = (hi * (nu + 1) + cols).ravel()                   # ((k, b), joint)
        self._lo_cols = (lo * (nu + 1) + cols).ravel()
        j = np.arange(n_p)[:, None]
        count = np.clip(j + 1 - starts[None, :], 0, lens[None, :]).astype(float)
        eye = np.eye(n_joints)
        du_max = limits.slew_limit_nm
        #: (3 Np, 3 n_blocks): u(j) − u(k−1) for the scaled moves, every step j
        self.move_sum = np.kron(count, eye) * du_max
        if settings.torque_rows == "block_ends":
            steps = ends - 1
        elif settings.torque_rows == "every_step":
            steps = np.arange(n_p)
        else:
            raise ConfigError("mpc.torque_rows", f"expected 'block_ends' or 'every_step', got "
                              f"{settings.torque_rows!r}")
        self._n_torque_rows = 3 * len(steps)
        torque_rows = self.move_sum.reshape(n_p, 3, -1)[steps].reshape(self._n_torque_rows, -1)
        #: first step's Δu from v [N·m]
        self.first_move = np.kron(np.eye(1, self.n_blocks), eye) * du_max
        self.constraint_matrix = np.vstack([torque_rows, np.eye(self.n_var)])
        w_state = np.concatenate([settings.weight_q, settings.weight_dq])
        self._q_diag = np.tile(w_state, n_p)
        self._q_sqrt = np.sqrt(self._q_diag)[:, None]
        self._r_diag = (np.repeat(lens, n_joints) * np.tile(settings.weight_du, self.n_blocks)
                        * du_max**2)
        self._u_max = limits.torque_limit_nm
        self._q_sqrt_state = np.sqrt(w_state)[:, None, None]
        self._q_sqrt_rows = np.sqrt(w_state)[:, None]
        self._hessian = np.empty((self.n_var, self.n_var))
        self._gradient = np.empty(self.n_var)
        self._err = np.empty((2 * n_joints, n_p))
        self._lower = np.empty(self.n_constraints)
        self._upper = np.empty(self.n_constraints)
        self._lower[self._n_torque_rows:] = -1.0
        self._upper[self._n_torque_rows:] = 1.0
        self._diag = np.arange(self.n_var) * (self.n_var + 1)

    @property
    def n_constraints(self) -> int:
        """Rows of the constraint matrix: torque rows + 3 n_blocks slew rows."""
        return self.constraint_matrix.shape[0]

    def _condensed(self, model: DiscreteModel, scaled: bool) -> tuple[np.ndarray, np.ndarray]:
        """(free (6, Np), Γ (6 Np, 3 n_blocks)) with rows ordered (state, k), not (k, state);
        rows scaled by √Q when ``scaled``. The arrays are views of buffers reused by the next
        call.
        """
        n_p = self.settings.prediction_steps
        nx, nu = model.bd.shape
        y = self._y
        y[:, 0, :nu] = model.bd
        y[:, 0, :nu] *= self.limits.slew_limit_nm
        y[:, 0, nu] = model.drift
        _powers_times(model.ad, y.reshape(nx, -1), nu + 1)
        if scaled:
            y *= self._q_sqrt_state
        fy = self._fy
        np.matmul(self._f_weights, y, out=fy)
        free = np.cumsum(y[:, :, nu], axis=1, out=self._free)
        table = fy.reshape(nx, -1)
        gamma = np.take(table, self._hi_cols, axis=1)
        gamma -= np.take(table, self._lo_cols, axis=1)                 # (6, Np nb 3)
        return free, gamma.reshape(nx * n_p, self.n_var)

    def condense(self, model: DiscreteModel) -> Prediction:
        """The condensed prediction of a discrete model (vectorised over the horizon)."""
        free, gamma = self._condensed(model, scaled=False)
        n_p, nx = self.settings.prediction_steps, model.bd.shape[0]
        gamma = gamma.reshape(nx, n_p, self.n_var).transpose(1, 0, 2).reshape(-1, self.n_var)
        return Prediction(free.T.copy(), gamma)

    def qp_terms(self, pred: Prediction, x0: np.ndarray, x_ref: np.ndarray,
                 u_prev: np.ndarray) -> QPTerms:
        """Cost and bounds for reference states ``x_ref`` (Np, 6) and u(k−1) [N·m]."""
        err = (pred.free + (x0 - x_ref)).reshape(-1, 1)
        g_s = self._q_sqrt * pred.gamma
        hessian = g_s.T @ g_s
        hessian.flat[:: self.n_var + 1] += self._r_diag
        gradient = (g_s.T @ (self._q_sqrt * err)).ravel()
        # the minimiser is scale-free: normalise so that mean(diag H) = 1 (solver tolerances
        # are then relative to the problem's own scale)
        scale = self.n_var / np.trace(hessian)
        hessian *= scale
        gradient *= scale
        lower, upper = self._bounds(u_prev)
        return QPTerms(hessian, gradient, lower.copy(), upper.copy())

    def terms(self, model: DiscreteModel, x_ref: np.ndarray, u_prev: np.ndarray) -> QPTerms:
        """:meth:`condense` then :meth:`qp_terms` (same values), into buffers allocated once.

        The rows are scaled by √Q inside the condensing; the returned arrays are overwritten
        by the next call.
        """
        free_s, gamma_s = self._condensed(model, scaled=True)
        err = self._err                                                 # (6, Np)
        np.subtract(model.x0[:, None], x_ref.T, out=err)
        err *= self._q_sqrt_rows
        err += free_s
        hessian, gradient = self._hessian, self._gradient
        np.matmul(gamma_s.T, gamma_s, out=hessian)
        hessian.flat[self._diag] += self._r_diag
        np.matmul(gamma_s.T, err.reshape(-1), out=gradient)
        scale = self.n_var / hessian.trace()
        hessian *= scale
        gradient *= scale
        lower, upper = self._bounds(u_prev)
        return QPTerms(hessian, gradient, lower, upper)

    def _bounds(self, u_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """l, u of the constraint rows (buffers; only the torque rows change)."""
        n_t = self._n_torque_rows
        np.subtract(-self._u_max, u_prev, out=self._lower[:n_t].reshape(-1, 3))
        np.subtract(self._u_max, u_prev, out=self._upper[:n_t].reshape(-1, 3))
        return self._lower, self._upper

    def cost(self, pred: Prediction, x0, x_ref, v) -> float:
        """The MPC cost Σ‖X − X_ref‖²_Q + Σ‖ΔU‖²_R of scaled moves ``v`` (for tests)."""
        err = (pred.free + x0[None, :] - x_ref).ravel() + pred.gamma @ v
        return float(err @ (self._q_diag * err) + v @ (self._r_diag * v))


def _powers_times(a: np.ndarray, y: np.ndarray, width: int) -> None:
    """Columns [i w, (i+1) w) of y (d, n w) become Aⁱ times the first w columns, i = 1 … n − 1,
    by doubling: log₂ n products, each one 2-D matrix product."""
    n = y.shape[1] // width
    have, a_pow = 1, a
    while have < n:
        cnt = min(have, n - have)
        np.matmul(a_pow, y[:, :cnt * width], out=y[:, have * width:(have + cnt) * width])
        have *= 2
        if have < n:
            a_pow = a_pow @ a_pow


def _validate(settings: MPCSettings, limits: LimitSettings) -> None:
    blocks = settings.move_blocks
    if settings.prediction_steps < 1:
        raise ConfigError("mpc.prediction_steps", f"must be ≥ 1, got {settings.prediction_steps}")
    if not blocks or any(int(b) != b or b < 1 for b in blocks):
        raise ConfigError("mpc.move_blocks", f"must be positive integers, got {blocks}")
    if sum(blocks) > settings.prediction_steps:
        raise ConfigError("mpc.move_blocks", f"span {sum(blocks)} exceeds the prediction horizon "
                          f"Np = {settings.prediction_steps}")
    for name in ("weight_q", "weight_dq", "weight_du"):
        w = np.asarray(getattr(settings, name), float)
        if w.shape != (3,) or np.any(w < 0) or (name == "weight_du" and np.any(w <= 0)):
            raise ConfigError(f"mpc.{name}", f"must be 3 non-negative numbers (R > 0), got {w}")
    if settings.dt_s <= 0:
        raise ConfigError("mpc.dt_s", f"must be > 0, got {settings.dt_s}")
    if limits.torque_limit_nm <= 0 or limits.slew_limit_nm <= 0:
        raise ConfigError("limits", f"limits must be > 0, got {limits}")
