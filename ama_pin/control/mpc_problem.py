"""The condensed MPC problem: prediction over Np steps as a function of the blocked moves.

Decision variables: one Δu per move block, scaled by the slew limit, v_b = Δu_b / Δu_max ∈ [−1, 1]
(3 per block). Δu is held at v_b Δu_max on every step of block b and is 0 after the last block.
With the deviation model of :mod:`ama_pin.control.linear_model` (δx0 = 0, δu(−1) = 0):

    δu(j) = Σ_{i ≤ j} Δu(i),      δx(k) = E_k c_d + Σ_{i < k} E_{k−i} B_d Δu(i),   k = 1 … Np,

with P_i = A_dⁱ, E_m = Σ_{i<m} P_i. Summing over a block [s_b, e_b) gives the condensed matrix

    Γ(k, b) = (F_{k−s_b} − F_{k−e_b}) B_d Δu_max,   F_m = Σ_{n=1..m} E_n = Σ_{i<m} (m − i) P_i,

(F_m = 0 for m ≤ 0). Both Γ and the free response E_k c_d are fixed linear combinations of
Y_i = P_i [B_d Δu_max, c_d], i = 0 … Np: each step computes Y by doubling (log₂ Np batched
products) and then Γ and the free response with one matrix product each, by maps precomputed
once (no Python loop over the horizon). The constraint matrix does not depend on the state
and is built once:
u(j) = u(k−1) + Σ_b count(j, b) Δu_max v_b for j = 0 … Np−1 (every step of the horizon), and
the identity rows for |v_b| ≤ 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ama_pin.control.linear_model import DiscreteModel
from ama_pin.control.settings import LimitSettings, MPCSettings
from ama_pin.errors import ConfigError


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
        i = np.arange(n_p + 1)
        hi = np.clip(k - starts[None, :], 0, n_p)[..., None]          # (Np, nb, 1)
        lo = np.clip(k - ends[None, :], 0, n_p)[..., None]
        # F_m = Σ_i max(m − i, 0) P_i  ⇒  Γ(k, b) = Σ_i G[(k, b), i] Y_i
        self._gamma_map = (np.maximum(hi - i, 0) - np.maximum(lo - i, 0)).reshape(-1, n_p + 1) \
            .astype(float)
        self._free_map = (i[None, :] < k).astype(float)                # E_k = Σ_{i<k} P_i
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

    @property
    def n_constraints(self) -> int:
        """Rows of the constraint matrix: torque rows + 3 n_blocks slew rows."""
        return self.constraint_matrix.shape[0]

    def condense(self, model: DiscreteModel) -> Prediction:
        """The condensed prediction of a discrete model (vectorised over the horizon)."""
        n_p = self.settings.prediction_steps
        nx, nu = model.bd.shape
        y0 = np.empty((nx, nu + 1))
        y0[:, :nu] = model.bd * self.limits.slew_limit_nm
        y0[:, nu] = model.drift
        y = _powers_times(model.ad, y0, n_p)                       # (Np+1, 6, 4)
        blocks = self._gamma_map @ y[:, :, :nu].reshape(n_p + 1, nx * nu)
        gamma = blocks.reshape(n_p, self.n_blocks, nx, nu).transpose(0, 2, 1, 3) \
            .reshape(n_p * nx, self.n_var)
        free = self._free_map @ y[:, :, nu]                        # (Np, 6)
        return Prediction(free, gamma)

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
        n_t = self._n_torque_rows
        lower = np.empty(self.n_constraints)
        upper = np.empty(self.n_constraints)
        lower[:n_t].reshape(-1, 3)[:] = -self._u_max - u_prev
        upper[:n_t].reshape(-1, 3)[:] = self._u_max - u_prev
        lower[n_t:] = -1.0
        upper[n_t:] = 1.0
        return QPTerms(hessian, gradient, lower, upper)

    def cost(self, pred: Prediction, x0, x_ref, v) -> float:
        """The MPC cost Σ‖X − X_ref‖²_Q + Σ‖ΔU‖²_R of scaled moves ``v`` (for tests)."""
        err = (pred.free + x0[None, :] - x_ref).ravel() + pred.gamma @ v
        return float(err @ (self._q_diag * err) + v @ (self._r_diag * v))


def _powers_times(a: np.ndarray, y0: np.ndarray, n: int) -> np.ndarray:
    """A⁰ y0 … Aⁿ y0 (n+1, d, m) by doubling: log₂ n batched products."""
    out = np.empty((n + 1,) + y0.shape)
    out[0] = y0
    have, a_pow = 1, a
    while have <= n:
        cnt = min(have, n + 1 - have)
        np.matmul(a_pow, out[:cnt], out=out[have:have + cnt])
        have *= 2
        a_pow = a_pow @ a_pow
    return out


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
