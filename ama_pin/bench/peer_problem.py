"""The nonlinear MPC problem the peers solve: our MPC's problem on the nominal model, as an NLP.

Both peers (Crocoddyl/mim-solvers' CSQP in :mod:`ama_pin.bench.peer_crocoddyl`, casadi's SQP in
``apps/casadi_peer.py``) solve this one NLP, built from our MPC's own settings:

- model: the paper's nominal arm (M0 diagonal and constant, C0 = 0, G0 = −γ sin q, γ = m g a),
  with the same known torque τ_e ours adds (the drone base's feed-forward, with its sign);
- state x = [q, q̇, u, d] (12): the last torque u and the held scaled move d = Δu / Δu_max
  (the "state augmented with u" that turns the slew limit into a constraint on the state);
- control v (3), the scaled move; node k of the horizon is one of
  ``start`` (a move block starts: d' = v), ``hold`` (d' = d) or ``after`` (past the span of the
  blocks: d' = 0), so the blocking is ours exactly (or every node a ``start`` when unblocked);
- one period T: u' = u + Δu_max d', q̈ = (u' + τ_e + γ sin q) / M0 held over T,
  q' = q + T q̇ + T² q̈ / 2, q̇' = q̇ + T q̈ (constant acceleration over the period; our QP uses
  the exact zero-order hold of the model linearised at the current state — both are second-order
  accurate in T);
- cost, divided by mean(Q_q): Σ_{k=1..Np} ‖x_k − x_ref,k‖²_Q over (q, q̇) + Σ_blocks
  len_b R Δu_max² v_b² (ours: :class:`~ama_pin.control.mpc_problem.MPCProblem`), with a small
  ``HOLD_WEIGHT`` on the unused v of ``hold``/``after`` nodes (it has no effect on the rest);
- constraints on every node: |u'| ≤ u_max (the torque box on every step of the horizon, like
  ours) and |v| ≤ 1 (the slew limit).

This module holds the problem's data and its exact first derivatives (numpy); the peers map them
onto their solvers. No optional imports here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ama_pin.control.settings import ControllerSettings
from ama_pin.core.errors import ConfigError
from ama_pin.model.dynamics import NominalDynamics

NX, NU, NG = 12, 3, 6
"""State, control and constraint sizes: x = [q, q̇, u, d], v, g = [u', v]."""

HOLD_WEIGHT = 1e-6
"""Cost on the control of nodes where it does nothing (keeps their Hessian regular)."""

START, HOLD, AFTER = 0, 1, 2


@dataclass(frozen=True)
class PeerProblem:
    """The NLP of the module docstring.

    Attributes:
        mass_kgm2: (3,) the diagonal of M0 [kg·m²].
        gravity_nm: (3,) γ = m g a [N·m]: G0 = −γ sin q.
        dt_s: control period T [s]; horizon: Np nodes.
        node_kind: (Np,) START / HOLD / AFTER per node.
        control_weight: (Np,) cost on v² per node (len_b R Δu_max² at block starts), scaled.
        state_weight: (6,) Q on (q, q̇), scaled (divided by mean(Q_q)).
        torque_limit_nm, slew_limit_nm: u_max and Δu_max [N·m].
        blocked: whether the move blocking is ours (False: every node is a block start).
    """

    mass_kgm2: np.ndarray
    gravity_nm: np.ndarray
    dt_s: float
    horizon: int
    node_kind: np.ndarray
    control_weight: np.ndarray
    state_weight: np.ndarray
    torque_limit_nm: float
    slew_limit_nm: float
    blocked: bool

    @classmethod
    def from_settings(cls, dynamics: NominalDynamics, settings: ControllerSettings,
                      blocked: bool = True) -> "PeerProblem":
        """Our MPC's problem (settings.mpc, settings.limits) on the nominal model ``dynamics``."""
        if not isinstance(dynamics, NominalDynamics):
            raise ConfigError("dynamics", "the peers solve the nominal model (NominalDynamics), "
                              f"got {type(dynamics).__name__}", "argument")
        mpc, lim = settings.mpc, settings.limits
        n_p = int(mpc.prediction_steps)
        blocks = tuple(mpc.move_blocks) if blocked else (1,) * n_p
        if sum(blocks) > n_p:
            raise ConfigError("mpc.move_blocks", f"span {sum(blocks)} exceeds Np = {n_p}")
        kind = np.full(n_p, AFTER)
        weight = np.full(n_p, HOLD_WEIGHT)
        scale = 1.0 / float(np.mean(mpc.weight_q))
        r = np.asarray(mpc.weight_du, float)
        if np.ptp(r) > 0:
            raise ConfigError("mpc.weight_du", f"the peers take one R for all joints, got {r}")
        start = 0
        for length in blocks:
            kind[start:start + length] = HOLD
            kind[start] = START
            weight[start] = length * r[0] * lim.slew_limit_nm ** 2 * scale
            start += length
        q_zero = np.zeros(3)
        return cls(np.diag(dynamics.mass_matrix(q_zero)).copy(),
                   -dynamics.gravity(np.full(3, 0.5 * np.pi)), float(mpc.dt_s), n_p, kind, weight,
                   np.concatenate([mpc.weight_q, mpc.weight_dq]) * scale,
                   float(lim.torque_limit_nm), float(lim.slew_limit_nm), bool(blocked))

    def step(self, k: int, x: np.ndarray, v: np.ndarray, tau_extra_nm: np.ndarray) -> np.ndarray:
        """x' (12,) of node k from x (12,) and v (3,), with the known torque τ_e (3,) [N·m]."""
        return self.step_derivatives(k, x, v, tau_extra_nm)[0]

    def step_derivatives(self, k: int, x: np.ndarray, v: np.ndarray, tau_extra_nm: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(x' (12,), ∂x'/∂x (12, 12), ∂x'/∂v (12, 3)) of node k (exact)."""
        q, dq, u, d = x[:3], x[3:6], x[6:9], x[9:12]
        kind = self.node_kind[k]
        d_new = v if kind == START else (d if kind == HOLD else np.zeros(3))
        u_new = u + self.slew_limit_nm * d_new
        inv_m = 1.0 / self.mass_kgm2
        acc = (u_new + tau_extra_nm + self.gravity_nm * np.sin(q)) * inv_m
        t = self.dt_s
        out = np.concatenate([q + t * dq + 0.5 * t * t * acc, dq + t * acc, u_new, d_new])
        fx = np.zeros((NX, NX))
        fu = np.zeros((NX, NU))
        eye = np.eye(3)
        da_dq = np.diag(self.gravity_nm * np.cos(q) * inv_m)
        da_du = np.diag(inv_m)                     # ∂q̈/∂u'
        du_dd = self.slew_limit_nm * eye            # ∂u'/∂d'
        # ∂d'/∂(d, v) and hence ∂u'/∂(u, d, v)
        dd_dd = eye if kind == HOLD else np.zeros((3, 3))
        dd_dv = eye if kind == START else np.zeros((3, 3))
        rows_q, rows_dq = slice(0, 3), slice(3, 6)
        fx[rows_q, 0:3] = eye + 0.5 * t * t * da_dq
        fx[rows_q, 3:6] = t * eye
        fx[rows_dq, 0:3] = t * da_dq
        fx[rows_dq, 3:6] = eye
        du_x = np.hstack([eye, du_dd @ dd_dd])     # ∂u'/∂(u, d)
        du_v = du_dd @ dd_dv
        fx[rows_q, 6:12] = 0.5 * t * t * da_du @ du_x
        fx[rows_dq, 6:12] = t * da_du @ du_x
        fx[6:9, 6:12] = du_x
        fx[9:12, 9:12] = dd_dd
        fu[rows_q] = 0.5 * t * t * da_du @ du_v
        fu[rows_dq] = t * da_du @ du_v
        fu[6:9] = du_v
        fu[9:12] = dd_dv
        return out, fx, fu

    def constraints(self, k: int, x: np.ndarray, v: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(g = [u', v] (6,), ∂g/∂x (6, 12), ∂g/∂v (6, 3)) of node k; bounds: :meth:`bounds`."""
        kind = self.node_kind[k]
        d_new = v if kind == START else (x[9:12] if kind == HOLD else np.zeros(3))
        g = np.concatenate([x[6:9] + self.slew_limit_nm * d_new, v])
        gx = np.zeros((NG, NX))
        gu = np.zeros((NG, NU))
        eye = np.eye(3)
        gx[0:3, 6:9] = eye
        if kind == HOLD:
            gx[0:3, 9:12] = self.slew_limit_nm * eye
        if kind == START:
            gu[0:3] = self.slew_limit_nm * eye
        gu[3:6] = eye
        return g, gx, gu

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds (6,) of :meth:`constraints`: ±u_max [N·m], ±1."""
        hi = np.concatenate([np.full(3, self.torque_limit_nm), np.ones(3)])
        return -hi, hi

    def node_cost(self, k: int, x: np.ndarray, v: np.ndarray | None, x_ref: np.ndarray
                  ) -> float:
        """Cost of node k: ‖x_qq̇ − x_ref‖²_Q (k ≥ 1, and the terminal node k = Np) + w_k v²."""
        e = x[:6] - x_ref
        cost = float(e @ (self.state_weight * e)) if k > 0 else 0.0
        if v is not None:
            cost += float(self.control_weight[k] * (v @ v))
        return cost

    def initial_state(self, q_rad: np.ndarray, dq_rad_s: np.ndarray, u_prev_nm: np.ndarray
                      ) -> np.ndarray:
        """x0 = [q, q̇, u(k−1), 0] (12,)."""
        return np.concatenate([q_rad, dq_rad_s, u_prev_nm, np.zeros(3)])

    def step_inputs(self, k: int, meas, n_ref: int, u_prev_nm: np.ndarray, base_feedforward
                    ) -> tuple[np.ndarray, int, np.ndarray]:
        """What one receding-horizon solve at step ``k`` starts from, as our MPC sees it:
        (x0 (12,), the first index of the reference window in a reference of ``n_ref`` samples,
        the drone base's torque on the arm moved to the command side (3,) [N·m], 0 without
        ``base_feedforward`` or a base in ``meas``)."""
        q, dq = np.asarray(meas.q_rad, float), np.asarray(meas.dq_rad_s, float)
        extra = np.zeros(3)
        if base_feedforward is not None and meas.base is not None:
            extra = -base_feedforward.torque(q, dq, meas.base)
        start = min(k + 1, n_ref - self.horizon)
        return self.initial_state(q, dq, u_prev_nm), start, extra
