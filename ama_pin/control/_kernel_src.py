"""Source of the compiled control-step kernels (plain Python on arrays and floats).

Nothing here imports numba: :mod:`ama_pin.control.kernels` compiles these functions with
``numba.njit`` on first use (helpers first, so that the kernels call the compiled helpers).
Every function works on preallocated arrays and scalars only — no Python objects, no BLAS
(numba's ``np.dot`` would pull in scipy) — and follows the equations of docs/controllers.md in
the same order as the Python step of :class:`ama_pin.control.mpc.MPCController`, so that the
two agree to rounding.

Kernels:

- :func:`estimate` — the lumped-uncertainty estimate of one step: the measured residual over the
  last period (nominal inverse dynamics inside, or given), Θ, the RBF hidden layer at x̄ and x,
  the NLMS update of Ŵ with its projection, the observer, the clipped sum.
- :func:`mpc_step` — linearisation (nominal model inside, or given), the zero-order-hold series,
  the condensed prediction, H and g (unit-scaled), the torque bounds, the exact unconstrained
  minimiser (Cholesky) and its feasibility check; when it is feasible also :func:`finish`.
- :func:`mpc_step` also tries the warm active set: :func:`active_set` from the previous step's
  active rows, when the unconstrained minimiser is infeasible; the caller's ProxQP takes over
  when it does not converge.
- :func:`control_step` — the fused step on the nominal model: the velocity filter,
  :func:`estimate` and :func:`mpc_step` in one call; :func:`control_step_into` the same, its
  results written into the recorder's row of the step by :func:`record_step` (the command, the
  own command, the failure flag, the estimate, the flags, the QP's iterations and solver, the
  run's counters), u(k−1) advanced in place.
- :func:`polish` — the exact minimiser on ProxQP's active set after a ProxQP solve
  (:meth:`ama_pin.control.mpc_qp.QPWorkspace._polish`'s rounds and KKT solves), and
  :func:`active_set`, the rounds themselves.
- :func:`finish` — u = clip(u(k−1) + clip(Δu)), the on-the-limit flags.
- :func:`state_estimate` — one step of the joint-state Kalman filter
  (:class:`ama_pin.control.state_estimator.JointStateEstimator.update`).
"""

from __future__ import annotations

import math

import numpy as np

NLMS_EPS = 1e-6
"""ε of the NLMS denominator ε + hᵀh (the compensator's ``_NLMS_EPS``)."""


def clip3(x, lim):
    """x clipped to [−lim, lim] in place (any length)."""
    for i in range(x.shape[0]):
        if x[i] > lim:
            x[i] = lim
        elif x[i] < -lim:
            x[i] = -lim


def rbf_hidden(x, centres, neg_inv_2b2, offset, scale, bias, h):
    """h(x) into ``h`` (m [+1],): exp(−‖c_j − z‖² / (2 b_j²)), z = (x − offset) / scale."""
    m, d = centres.shape
    z = np.empty(d)
    for i in range(d):
        z[i] = (x[i] - offset[i]) / scale[i]
    for j in range(m):
        acc = 0.0
        for i in range(d):
            diff = centres[j, i] - z[i]
            acc += diff * diff
        h[j] = math.exp(acc * neg_inv_2b2[j])
    if bias:
        h[m] = 1.0


def estimate(x_now, x_prev, u_prev, f0_given, use_given, m_diag, grav, dt, theta, has_theta,
             has_comp, centres, neg_inv_2b2, offset, scale, bias, weights, par, dob_est, out):
    """One step of :class:`ama_pin.control.estimation.UncertaintyEstimator.update`.

    Args:
        x_now, x_prev: (6,) states [rad, rad/s]; ``x_prev`` is overwritten by ``x_now``.
        u_prev: (3,) torque held over the last period [N·m].
        f0_given, use_given: the model's inverse dynamics at (x̄, q̈) minus τ when the model is
            not the nominal one (computed by the caller with Pinocchio); else from ``m_diag`` and
            ``grav`` (M0 q̈ − m g a sin q − τ).
        theta: (3, 3) Θ; has_theta: whether to use it.
        has_comp: whether there is an RBF compensator (else its terms are 0).
        centres, neg_inv_2b2, offset, scale, bias: the network; weights: Ŵ (updated in place).
        par: [online gain γ, weight limit, output limit, observer gain λ (< 0: no observer),
            observer limit, total limit].
        dob_est: (3,) observer state d̂ (updated in place).
        out: (4, 3) → rows f̂ (total), Ŵᵀh(x), d̂, f0_meas [N·m].
    """
    x_bar = np.empty(6)
    ddq = np.empty(3)
    for i in range(6):
        x_bar[i] = 0.5 * (x_prev[i] + x_now[i])
    for i in range(3):
        ddq[i] = (x_now[3 + i] - x_prev[3 + i]) / dt
    f0 = out[3]
    if use_given:
        for i in range(3):
            f0[i] = f0_given[i]
    else:
        for i in range(3):
            f0[i] = (m_diag[i] * ddq[i] + (-grav[i] * math.sin(x_bar[i]))) - u_prev[i]
    target = np.empty(3)
    for i in range(3):
        target[i] = f0[i]
    if has_theta:
        for i in range(3):
            acc = 0.0
            for j in range(3):
                acc += theta[i, j] * ddq[j]
            target[i] = f0[i] - acc
    rbf_bar = np.zeros(3)
    rbf_now = out[1]
    rbf_now[:] = 0.0
    if has_comp:
        n_h = weights.shape[0]
        h0 = np.empty(n_h)
        h1 = np.empty(n_h)
        rbf_hidden(x_bar, centres, neg_inv_2b2, offset, scale, bias, h0)
        rbf_hidden(x_now, centres, neg_inv_2b2, offset, scale, bias, h1)
        for c in range(3):
            acc = 0.0
            for j in range(n_h):
                acc += h0[j] * weights[j, c]
            rbf_bar[c] = acc
        gain = par[0]
        if gain > 0.0:
            hh = 0.0
            for j in range(n_h):
                hh += h0[j] * h0[j]
            err = np.empty(3)
            for c in range(3):
                err[c] = (target[c] - rbf_bar[c]) * (gain / (NLMS_EPS + hh))
            lim_w = par[1]
            for j in range(n_h):
                for c in range(3):
                    w = weights[j, c] + h0[j] * err[c]
                    if w > lim_w:
                        w = lim_w
                    elif w < -lim_w:
                        w = -lim_w
                    weights[j, c] = w
        clip3(rbf_bar, par[2])
        for c in range(3):
            acc = 0.0
            for j in range(n_h):
                acc += h1[j] * weights[j, c]
            rbf_now[c] = acc
        clip3(rbf_now, par[2])
    dob = out[2]
    if par[3] >= 0.0:
        for i in range(3):
            dob_est[i] = dob_est[i] + par[3] * ((target[i] - rbf_bar[i]) - dob_est[i])
        clip3(dob_est, par[4])
        for i in range(3):
            dob[i] = dob_est[i]
    else:
        dob[:] = 0.0
    total = out[0]
    for i in range(3):
        total[i] = rbf_now[i] + dob[i]
    clip3(total, par[5])
    for i in range(6):
        x_prev[i] = x_now[i]


def finish(v, ok, u_prev, du_max, u_max, at_limit, tau, tau_raw, du_at, u_at):
    """u(k) from the scaled first move v[:3] (or u(k−1) held when not ``ok``), the flags.

    ``tau_raw`` gets the controller's own command before the clips, u(k−1) + v₀ Δu_max.
    """
    for i in range(3):
        if ok:
            raw = v[i] * du_max
            tau_raw[i] = raw + u_prev[i]
            du = raw
            if du > du_max:
                du = du_max
            elif du < -du_max:
                du = -du_max
            t = du + u_prev[i]
        else:
            t = u_prev[i]
            tau_raw[i] = t
        if t > u_max:
            t = u_max
        elif t < -u_max:
            t = -u_max
        tau[i] = t
        du_at[i] = abs(t - u_prev[i]) >= at_limit * du_max
        u_at[i] = abs(t) >= u_max * (1.0 - 1e-6)


def gram_tile(f, x_hi, x_lo, x_sub, y_hi, y_lo, y_sub, n, acc):
    """acc (9,) += Σ_t x_t y_tᵀ (3 × 3, row-major) over t < n, with x_t = f[:3, x_hi + t] −
    (f[:3, x_lo + t] if ``x_sub`` else 0) and y_t likewise: one segment of a tile of H = ΓᵀΓ.
    Row 3 of ``f`` is zero (the "else 0"), so the loop is the same in every case."""
    xa0, xa1, xa2 = f[0, x_hi:x_hi + n], f[1, x_hi:x_hi + n], f[2, x_hi:x_hi + n]
    ya0, ya1, ya2 = f[0, y_hi:y_hi + n], f[1, y_hi:y_hi + n], f[2, y_hi:y_hi + n]
    if x_sub:
        xb0, xb1, xb2 = f[0, x_lo:x_lo + n], f[1, x_lo:x_lo + n], f[2, x_lo:x_lo + n]
    else:
        xb0 = xb1 = xb2 = f[3, 0:n]
    if y_sub:
        yb0, yb1, yb2 = f[0, y_lo:y_lo + n], f[1, y_lo:y_lo + n], f[2, y_lo:y_lo + n]
    else:
        yb0 = yb1 = yb2 = f[3, 0:n]
    a00 = a01 = a02 = a10 = a11 = a12 = a20 = a21 = a22 = 0.0
    for t in range(n):
        x0, x1, x2 = xa0[t] - xb0[t], xa1[t] - xb1[t], xa2[t] - xb2[t]
        y0, y1, y2 = ya0[t] - yb0[t], ya1[t] - yb1[t], ya2[t] - yb2[t]
        a00 += x0 * y0
        a01 += x0 * y1
        a02 += x0 * y2
        a10 += x1 * y0
        a11 += x1 * y1
        a12 += x1 * y2
        a20 += x2 * y0
        a21 += x2 * y1
        a22 += x2 * y2
    acc[0] += a00
    acc[1] += a01
    acc[2] += a02
    acc[3] += a10
    acc[4] += a11
    acc[5] += a12
    acc[6] += a20
    acc[7] += a21
    acc[8] += a22


def gram_vec(f, x_hi, x_lo, x_sub, e, n, acc):
    """acc (3,) += Σ_t x_t e_t over t < n, x_t as in :func:`gram_tile`: one segment of g = Γᵀ e."""
    xa0, xa1, xa2 = f[0, x_hi:x_hi + n], f[1, x_hi:x_hi + n], f[2, x_hi:x_hi + n]
    if x_sub:
        xb0, xb1, xb2 = f[0, x_lo:x_lo + n], f[1, x_lo:x_lo + n], f[2, x_lo:x_lo + n]
    else:
        xb0 = xb1 = xb2 = f[3, 0:n]
    a0 = a1 = a2 = 0.0
    for t in range(n):
        et = e[t]
        a0 += (xa0[t] - xb0[t]) * et
        a1 += (xa1[t] - xb1[t]) * et
        a2 += (xa2[t] - xb2[t]) * et
    acc[0] += a0
    acc[1] += a1
    acc[2] += a2


def mpc_step(q, dq, u_prev, tau_extra, nominal, frozen, has_s, m_diag, grav, s_mat, lin_ddq,
             lin_jq, lin_jqd, minv, dt, x_ref, start, q_sqrt, r_diag, starts, ends, cmat,
             n_torque, du_max, u_max, at_limit, ws, y, fy, err, hess, grad, lower, upper,
             chol, v, tau, tau_raw, du_at, u_at, sign, idx, kkt, piv, sol, tol, rounds):
    """One MPC step; returns 1 when the unconstrained minimiser was feasible, 2 when the warm
    active set solved the QP (then ``tau``, ``du_at``, ``u_at`` are set), 0 when the caller must
    solve the QP (``hess``, ``grad``, ``lower``, ``upper`` hold its terms; ``sign`` is zeroed).

    The warm active set is :func:`active_set` started from ``sign`` — the previous step's active
    rows (+1 upper, −1 lower bound, 0 inactive; updated in place, all 0 after a shortcut step).
    It is tried only when the unconstrained minimiser is infeasible; what it returns satisfies the
    QP's KKT conditions to ``tol`` (feasible, λ ≥ 0), so it is the QP's unique minimiser (H is
    positive definite), the same one the polish of ProxQP's answer finds.

    Args:
        q, dq, u_prev, tau_extra: the linearisation point and the known extra torque f̂ [N·m].
        nominal: linearise the nominal model here (M0 diagonal, G0 = −m g a sin q, with
            S = M_eff⁻¹ M0 when ``has_s``); else the caller's ``lin_*`` and ``minv`` are used.
        frozen: drop the state Jacobians (the paper's Eq. 18).
        m_diag, grav, s_mat: the nominal model's M0 diagonal, m g a and S.
        lin_ddq, lin_jq, lin_jqd, minv: q̈0, ∂q̈/∂q, ∂q̈/∂q̇, M⁻¹ (``minv`` is used in both cases).
        dt: period T [s].
        x_ref: (N + Np + 1, 6) padded reference states; rows start … start + Np − 1 are used.
        q_sqrt: (6,) √Q per state; r_diag: (n_var,) R̄ of the scaled moves.
        starts, ends: (n_blocks,) move blocks [s_b, e_b).
        cmat: (n_in, n_var) constraint matrix; n_torque: its torque rows.
        du_max, u_max, at_limit: the limits and the on-the-limit threshold.
        ws: (7, 6, 6) scratch; y: (Np, 6, 4); fy: (Np + 1, 6, 4) (holds F transposed);
            err: (Np, 6); hess, chol: (n_var, n_var); grad, v: (n_var,); lower, upper: (n_in,).
        sign, idx, kkt, piv, sol, tol, rounds: the warm active set and :func:`active_set`'s
            scratch and settings.

    Γ is never stored: its column of block b is F shifted by s_b less F shifted by e_b, zero
    before row 6 s_b (Γ(k, b) = 0 for k ≤ s_b), so H's 3 × 3 tile of blocks b1 ≤ b2 is a pass
    over the rows from 6 s_b2 on, reading F (6 (Np + 1) × 3, a seventh of Γ's 6 Np × 21: at
    Np 600 it stays in the cache the plant's step between two control steps evicts Γ from).
    """
    n_p = y.shape[0]
    n_var = hess.shape[0]
    n_blocks = starts.shape[0]
    err_flat = err.reshape(6 * n_p)
    # -- linearisation -------------------------------------------------------------------
    ddq = np.empty(3)
    jq = ws[0, :3, :3]
    jqd = ws[0, 3:, :3]
    if nominal:
        d0 = np.empty(3)
        for i in range(3):
            d0[i] = (u_prev[i] + tau_extra[i] + grav[i] * math.sin(q[i])) / m_diag[i]
        for i in range(3):
            for j in range(3):
                jq[i, j] = 0.0
                jqd[i, j] = 0.0
        if has_s:
            for i in range(3):
                acc = 0.0
                for j in range(3):
                    acc += s_mat[i, j] * d0[j]
                ddq[i] = acc
            if not frozen:
                for j in range(3):
                    cj = (grav[j] / m_diag[j]) * math.cos(q[j])
                    for i in range(3):
                        jq[i, j] = s_mat[i, j] * cj
        else:
            for i in range(3):
                ddq[i] = d0[i]
            if not frozen:
                for i in range(3):
                    jq[i, i] = (grav[i] / m_diag[i]) * math.cos(q[i])
    else:
        for i in range(3):
            ddq[i] = lin_ddq[i]
            for j in range(3):
                jq[i, j] = 0.0 if frozen else lin_jq[i, j]
                jqd[i, j] = 0.0 if frozen else lin_jqd[i, j]
    # -- zero-order hold: Ψ = T Σ (A T)^j / (j+1)! (Horner), A_d = I + A_c Ψ -----------------
    ac = ws[1]
    for i in range(6):
        for j in range(6):
            ac[i, j] = 0.0
    for i in range(3):
        ac[i, 3 + i] = 1.0
        for j in range(3):
            ac[3 + i, j] = jq[i, j]
            ac[3 + i, 3 + j] = jqd[i, j]
    at = ws[2]
    series = ws[3]
    tmp = ws[4]
    for i in range(6):
        for j in range(6):
            at[i, j] = ac[i, j] * dt
            series[i, j] = (1.0 if i == j else 0.0) + at[i, j] / 6.0
    for jt in range(4, 0, -1):
        for i in range(6):
            for j in range(6):
                acc = 0.0
                for l in range(6):
                    acc += at[i, l] * series[l, j]
                tmp[i, j] = acc
        f = 1.0 / (jt + 1)
        for i in range(6):
            for j in range(6):
                series[i, j] = (1.0 if i == j else 0.0) + tmp[i, j] * f
    psi = series
    for i in range(6):
        for j in range(6):
            psi[i, j] = series[i, j] * dt
    ad = ws[5]
    for i in range(6):
        for j in range(6):
            acc = 0.0
            for l in range(6):
                acc += ac[i, l] * psi[l, j]
            ad[i, j] = (1.0 if i == j else 0.0) + acc
    # Y_0 = [B_d Δu_max, c_d], B_d = Ψ[:, q̇] M⁻¹, c_d = Ψ [q̇; q̈]
    for i in range(6):
        for c in range(3):
            acc = 0.0
            for l in range(3):
                acc += psi[i, 3 + l] * minv[l, c]
            y[0, i, c] = acc * du_max
        acc = 0.0
        for l in range(3):
            acc += psi[i, l] * dq[l]
        for l in range(3):
            acc += psi[i, 3 + l] * ddq[l]
        y[0, i, 3] = acc
    # -- condensing: Y_i = A_d Y_{i−1}, then F_m Y = Σ_{n ≤ m} E_n, E_m = Σ_{i<m} Y_i as running
    # sums (√Q applied as the rows are summed). F is kept transposed in ``fy``'s
    # storage, f_t[c, 6 m + i] = (F_m √Q Y)[i, c] for the three move columns c (row 3 is kept
    # zero), so that each column of Γ below is two contiguous slices of it -----------------
    f_t = fy.reshape((4, 6 * (n_p + 1)))
    for k in range(1, n_p):
        for i in range(6):
            a0 = a1 = a2 = a3 = 0.0
            for l in range(6):
                w = ad[i, l]
                a0 += w * y[k - 1, l, 0]
                a1 += w * y[k - 1, l, 1]
                a2 += w * y[k - 1, l, 2]
                a3 += w * y[k - 1, l, 3]
            y[k, i, 0], y[k, i, 1], y[k, i, 2], y[k, i, 3] = a0, a1, a2, a3
    # the running sums one state row i at a time (each sum a register, not a memory round trip)
    for i in range(6):
        qs = q_sqrt[i]
        x0 = q[i] if i < 3 else dq[i - 3]
        e0 = e1 = e2 = e3 = 0.0
        s0 = s1 = s2 = 0.0
        f_t[0, i], f_t[1, i], f_t[2, i] = 0.0, 0.0, 0.0
        for m in range(1, n_p + 1):
            k = m - 1
            e0 += y[k, i, 0] * qs
            e1 += y[k, i, 1] * qs
            e2 += y[k, i, 2] * qs
            e3 += y[k, i, 3] * qs
            s0 += e0
            s1 += e1
            s2 += e2
            f_t[0, 6 * m + i], f_t[1, 6 * m + i], f_t[2, 6 * m + i] = s0, s1, s2
            err[k, i] = (x0 - x_ref[start + k, i]) * qs + e3   # √Q (x0 − x_ref) + E_k c_d
    # -- H = Γᵀ Γ + R̄, g = Γᵀ e on the nonzero structure, Γ read from F on the fly: the column
    # of block b, joint j, at row t = 6 (k − 1) + i is F_{k−s_b} − F_{k−e_b} (zero for k ≤ s_b,
    # the second term zero for k ≤ e_b), two shifted slices of f_t's row j. The 3 × 3 tile of
    # blocks b1 ≤ b2 runs over the rows from 6 s_b2 on, in at most three segments split where a
    # column's second term starts (:func:`gram_tile`); no Γ is stored (F is 1/7 of its size) ---
    n_rows = 6 * n_p
    for t in range(n_rows):
        f_t[3, t] = 0.0                         # the zero row: "no second term"
    acc = ws[6, 0]
    acc9 = ws[6, 1:3].reshape(12)
    for b1 in range(n_blocks):
        s1, e1 = 6 * starts[b1], 6 * min(ends[b1], n_p)
        for b2 in range(b1, n_blocks):
            s2, e2 = 6 * starts[b2], 6 * min(ends[b2], n_p)
            for r in range(9):
                acc9[r] = 0.0
            cuts = (s2, min(max(e1, s2), n_rows), min(max(e2, s2), n_rows), n_rows)
            for seg in range(3):
                u, w = cuts[seg], cuts[seg + 1]
                if w > u:
                    gram_tile(f_t, u - s1 + 6, u - e1 + 6, u >= e1, u - s2 + 6, u - e2 + 6,
                              u >= e2, w - u, acc9)
            c1, c2 = 3 * b1, 3 * b2
            for j1 in range(3):
                for j2 in range(3):
                    if c1 + j1 <= c2 + j2:
                        hess[c1 + j1, c2 + j2] = acc9[3 * j1 + j2]
        for j in range(3):
            acc[j] = 0.0
        for seg in range(2):                    # g of block b1: rows 6 s_b1 … 6 e_b1 … end
            u, w = (s1, e1) if seg == 0 else (e1, n_rows)
            if w > u:
                gram_vec(f_t, u - s1 + 6, u - e1 + 6, seg == 1, err_flat[u:w], w - u, acc)
        for j in range(3):
            grad[3 * b1 + j] = acc[j]
    for c1 in range(n_var):                     # the lower triangle mirrors the upper one
        for c2 in range(c1 + 1, n_var):
            hess[c2, c1] = hess[c1, c2]
        hess[c1, c1] += r_diag[c1]
    tr = 0.0
    for c in range(n_var):
        tr += hess[c, c]
    scale = n_var / tr
    for c1 in range(n_var):
        grad[c1] *= scale
        for c2 in range(n_var):
            hess[c1, c2] *= scale
    for r in range(n_torque):
        j = r % 3
        lower[r] = -u_max - u_prev[j]
        upper[r] = u_max - u_prev[j]
    for r in range(n_torque, lower.shape[0]):
        lower[r] = -1.0
        upper[r] = 1.0
    # -- the exact unconstrained minimiser v = −H⁻¹ g (Cholesky) and its feasibility ----------
    if not cholesky_into(hess, chol, n_var):
        sign[:] = 0.0
        return 0
    for i in range(n_var):                     # L w = −g, Lᵀ v = w
        v[i] = -grad[i]
    lower_solve(chol, v, n_var)
    upper_solve(chol, v, n_var)
    feasible = True
    for r in range(cmat.shape[0]):
        acc = 0.0
        for c in range(n_var):
            acc += cmat[r, c] * v[c]
        if not (acc >= lower[r] and acc <= upper[r]):
            feasible = False
            break
    if feasible:
        sign[:] = 0.0
        finish(v, True, u_prev, du_max, u_max, at_limit, tau, tau_raw, du_at, u_at)
        return 1
    if rounds > 0 and active_set(hess, grad, cmat, lower, upper, tol, rounds, sign, idx, chol,
                                 True, kkt, piv, sol, v) > 0:   # H's factor and v₀ reused
        finish(v, True, u_prev, du_max, u_max, at_limit, tau, tau_raw, du_at, u_at)
        return 2
    sign[:] = 0.0
    return 0


def control_step(q, dq_meas, vel_gain, dq_filt, u_prev, has_est, x_now, x_prev, est_dt, theta,
                 has_theta, has_comp, centres, neg_inv_2b2, offset, scale, bias, weights, par,
                 dob_est, est_out, frozen, has_s, m_diag, grav, s_mat, minv, dt, x_ref, start,
                 q_sqrt, r_diag, starts, ends, cmat, n_torque, du_max, u_max, at_limit, ws, y,
                 fy, err, hess, grad, lower, upper, chol, v, tau, tau_raw, du_at, u_at,
                 sign, idx, kkt, piv, sol, tol, rounds):
    """The whole MPC (+ RBF, + DOB) step on the nominal model in one call: the velocity filter,
    :func:`estimate`, :func:`mpc_step` (with its warm active set); returns :func:`mpc_step`'s code.

    Args:
        q, dq_meas: (3,) the measurement [rad, rad/s]; vel_gain: the velocity filter's gain;
            dq_filt: (3,) its state (updated in place).
        u_prev: (3,) u(k−1) [N·m].
        has_est: whether there is an uncertainty estimator (else f̂ = 0, ``est_out`` zeroed);
            x_now: (6,) scratch; x_prev … dob_est as :func:`estimate` (its model the nominal
            one: M0 diagonal ``m_diag``, m g a ``grav``; its period ``est_dt``).
        est_out: (4, 3) → rows f̂, Ŵᵀh(x), d̂, f0_meas; f̂ is the MPC's known torque.
        frozen … rounds: as :func:`mpc_step` (nominal model).
    """
    for i in range(3):
        dq_filt[i] += vel_gain * (dq_meas[i] - dq_filt[i])
    extra = est_out[0]
    if has_est:
        for i in range(3):
            x_now[i] = q[i]
            x_now[3 + i] = dq_filt[i]
        estimate(x_now, x_prev, u_prev, extra, False, m_diag, grav, est_dt, theta, has_theta,
                 has_comp, centres, neg_inv_2b2, offset, scale, bias, weights, par, dob_est,
                 est_out)
    else:
        for r in range(4):
            for i in range(3):
                est_out[r, i] = 0.0
    # the nominal model's q̈ and Jacobians are computed inside: s_mat and minv stand in for the
    # unused given ones (same array types as the exported mpc_step: compiled once)
    return mpc_step(q, dq_filt, u_prev, extra, True, frozen, has_s, m_diag, grav, s_mat,
                    extra, s_mat, s_mat, minv, dt, x_ref, start, q_sqrt, r_diag,
                    starts, ends, cmat, n_torque, du_max, u_max, at_limit, ws, y, fy, err,
                    hess, grad, lower, upper, chol, v, tau, tau_raw, du_at, u_at, sign, idx, kkt,
                    piv, sol, tol, rounds)


def record_step(k, ok, iters, solver, has_est, tau, tau_raw, du_at, u_at, est_out, u_prev,
                rows_f, rows_b, rows_i, counts):
    """Step k's results into row k of the recorder's blocks and the run's counters; then
    u(k−1) ← τ for the next step (the Python step's ``ControlOutput`` and ``ControlStats.count``).

    Args:
        ok, iters, solver: whether the QP gave a usable answer, its iterations, how it was
            solved (0 no QP, 1 the warm active set, 2 ProxQP).
        has_est: whether ``est_out`` (4, 3) (f̂, Ŵᵀh(x), d̂, f0_meas) goes into the row.
        tau, tau_raw, du_at, u_at: the step's command, own command, on-the-limit flags.
        u_prev: (3,) u(k−1), overwritten with τ.
        rows_f: (N, 6 [+ 12]) τ, the own command (τ when not ``ok``: the held torque) [, the
            estimate's rows]; rows_b: (N, 7) failed, Δu flags, u flags; rows_i: (N, 4)
            iterations, solver, failed QPs and limited steps so far.
        counts: (7,) ``ControlStats``'s counters (steps, failures, Δu and u joint-steps on the
            limit, limited steps, active-set steps, ProxQP steps), updated.
    """
    n_du = 0
    n_u = 0
    for i in range(3):
        rows_f[k, i] = tau[i]
        rows_f[k, 3 + i] = tau_raw[i] if ok else tau[i]
        rows_b[k, 1 + i] = du_at[i]
        rows_b[k, 4 + i] = u_at[i]
        if du_at[i]:
            n_du += 1
        if u_at[i]:
            n_u += 1
        u_prev[i] = tau[i]
    if has_est:
        for r in range(4):
            for i in range(3):
                rows_f[k, 6 + 3 * r + i] = est_out[r, i]
    rows_b[k, 0] = not ok
    counts[0] += 1
    if not ok:
        counts[1] += 1
    counts[2] += n_du
    counts[3] += n_u
    if n_du + n_u > 0:
        counts[4] += 1
    if solver == 1:
        counts[5] += 1
    elif solver == 2:
        counts[6] += 1
    rows_i[k, 0] = iters
    rows_i[k, 1] = solver
    rows_i[k, 2] = counts[1]
    rows_i[k, 3] = counts[4]


def control_step_into(k, q, dq_meas, start_max, vel_gain, dq_filt, u_prev, has_est, x_now,
                      x_prev, est_dt, theta, has_theta, has_comp, centres, neg_inv_2b2, offset,
                      scale, bias, weights, par, dob_est, est_out, frozen, has_s, m_diag, grav,
                      s_mat, minv, dt, x_ref, q_sqrt, r_diag, starts, ends, cmat, n_torque,
                      du_max, u_max, at_limit, ws, y, fy, err, hess, grad, lower, upper, chol, v,
                      tau, tau_raw, du_at, u_at, sign, idx, kkt, piv, sol, tol, rounds, rows_f,
                      rows_b, rows_i, counts):
    """Step k of :func:`control_step` (its window starting at min(k + 1, ``start_max``)), its
    results written into row k by :func:`record_step` when it needed no ProxQP (code 1 or 2);
    returns the code (0: the caller solves the QP, then :func:`finish` and :func:`record_step`;
    −1: row k lies outside the blocks, nothing computed or written).
    """
    if k < 0 or k >= rows_f.shape[0] or k >= rows_b.shape[0] or k >= rows_i.shape[0]:
        return -1
    start = min(k + 1, start_max)
    code = control_step(q, dq_meas, vel_gain, dq_filt, u_prev, has_est, x_now, x_prev, est_dt,
                        theta, has_theta, has_comp, centres, neg_inv_2b2, offset, scale, bias,
                        weights, par, dob_est, est_out, frozen, has_s, m_diag, grav, s_mat, minv,
                        dt, x_ref, start, q_sqrt, r_diag, starts, ends, cmat, n_torque, du_max,
                        u_max, at_limit, ws, y, fy, err, hess, grad, lower, upper, chol, v, tau,
                        tau_raw, du_at, u_at, sign, idx, kkt, piv, sol, tol, rounds)
    if code == 1 or code == 2:
        record_step(k, True, code - 1, code - 1, has_est, tau, tau_raw, du_at, u_at, est_out,
                    u_prev, rows_f, rows_b, rows_i, counts)
    return code


def polish(hess, grad, cmat, lower, upper, z, active_dual, tol, rounds, sign, idx, kkt, piv,
           sol, x):
    """The exact minimiser on ProxQP's active set, as :meth:`QPWorkspace._polish`; returns 1 and
    the minimiser in ``x`` when it checks out, 0 when it does not (dependent rows, cycling).

    The rows with |z| > ``active_dual`` start active (``sign``: +1 upper, −1 lower bound), then
    :func:`active_set` runs.

    Args:
        hess, grad: H (n, n), g (n,); cmat, lower, upper: the constraints.
        z: (n_in,) ProxQP's duals; active_dual, tol, rounds: |z| above which a row starts active,
            the feasibility and sign tolerance, the number of rounds.
        sign, idx, kkt, piv, sol: scratch (n_in,), (n_in,) int, (n + n_in, n + n_in),
            (n + n_in,) int, (n + n_in,); ``sign`` ends as the active set found.
        x: (n,) the result.
    """
    for r in range(cmat.shape[0]):
        sign[r] = 1.0 if z[r] > active_dual else (-1.0 if z[r] < -active_dual else 0.0)
    return active_set(hess, grad, cmat, lower, upper, tol, rounds, sign, idx, kkt, False, kkt, piv,
                      sol, x)


def cholesky_into(hess, lmat, n):
    """H = L Lᵀ: L into the lower triangle of ``lmat[:n, :n]``; False (and L unfinished) when H
    is not positive definite."""
    for j in range(n):
        acc = hess[j, j]
        for l in range(j):
            acc -= lmat[j, l] * lmat[j, l]
        if not acc > 0.0:
            return False
        d = math.sqrt(acc)
        lmat[j, j] = d
        for i in range(j + 1, n):
            acc = hess[i, j]
            for l in range(j):
                acc -= lmat[i, l] * lmat[j, l]
            lmat[i, j] = acc / d
    return True


def lower_solve(lmat, v, n):
    """v ← L⁻¹ v in place, L the lower triangle of ``lmat[:n, :n]``."""
    for i in range(n):
        acc = v[i]
        for l in range(i):
            acc -= lmat[i, l] * v[l]
        v[i] = acc / lmat[i, i]


def upper_solve(lmat, v, n):
    """v ← L⁻ᵀ v in place, L the lower triangle of ``lmat[:n, :n]``."""
    for i in range(n - 1, -1, -1):
        acc = v[i]
        for l in range(i + 1, n):
            acc -= lmat[l, i] * v[l]
        v[i] = acc / lmat[i, i]


def collect_active(sign, idx):
    """The active rows (``sign`` ≠ 0) into ``idx[:m]``, in order; returns m."""
    m = 0
    for r in range(sign.shape[0]):
        if sign[r] != 0.0:
            idx[m] = r
            m += 1
    return m


def schur_solve(kkt, n, m, v, off):
    """v[off:off + m] ← S⁻¹ v[off:off + m] in place, S = L_S L_Sᵀ with L_S the lower triangle of
    ``kkt[n:n + m, n:n + m]``."""
    for a in range(m):
        acc = v[off + a]
        for l in range(a):
            acc -= kkt[n + a, n + l] * v[off + l]
        v[off + a] = acc / kkt[n + a, n + a]
    for a in range(m - 1, -1, -1):
        acc = v[off + a]
        for l in range(a + 1, m):
            acc -= kkt[n + l, n + a] * v[off + l]
        v[off + a] = acc / kkt[n + a, n + a]


def w_back(lmat, kkt, n, m, lam, off, out):
    """out ← L⁻ᵀ W λ, W = ``kkt[:n, n:n + m]`` (L⁻¹Aᵀ), λ = ``lam[off:off + m]``."""
    for i in range(n):
        acc = 0.0
        for k in range(m):
            acc += kkt[i, n + k] * lam[off + k]
        out[i] = acc
    upper_solve(lmat, out, n)


def round_checks_out(cmat, lower, upper, tol, sign, idx, sol, x, m):
    """Whether a round's answer (``x``, its multipliers λ in ``sol[n:n + m]`` for the active rows
    ``idx[:m]``) satisfies the KKT conditions to ``tol``: λ ≥ 0 (after the rows' signs) and every
    row inside its bounds. When not, the violated rows join the set (``sign``) and the rows whose
    λ has the wrong sign leave it."""
    n = x.shape[0]
    done = True
    for k in range(m):                     # λ ≥ 0 on a correct active set
        sol[n + k] *= sign[idx[k]]
        if sol[n + k] < -tol:
            done = False
    for r in range(cmat.shape[0]):
        acc = 0.0
        for i in range(n):
            acc += cmat[r, i] * x[i]
        if acc > upper[r] + tol:
            sign[r] = 1.0
            done = False
        elif acc < lower[r] - tol:
            sign[r] = -1.0
            done = False
    if not done:
        for k in range(m):                 # rows with the wrong sign leave the set
            if sol[n + k] < -tol:
                sign[idx[k]] = 0.0
    return done


def active_set(hess, grad, cmat, lower, upper, tol, rounds, sign, idx, lmat, factored, kkt, piv,
               sol, x):
    """The QP's minimiser by active-set rounds from the rows ``sign`` marks: the Schur
    complement's rounds (:func:`active_set_schur`, ~2× cheaper), and where they do not check out
    the same rounds on the whole KKT system (:func:`active_set_lu`) from the same start; returns
    the number of rounds (≥ 1; the fallback's count after the first's ``rounds``) with the
    minimiser in ``x`` and its active set in ``sign``, or 0 when neither checks out.

    ``lmat``: where H's Cholesky factor L is (``factored``: the caller's, with v₀ = −H⁻¹g in
    ``x``) or is put (``lmat[:n, :n]``; ``kkt`` itself will do).
    """
    seed = sign.copy()
    done = active_set_schur(hess, grad, cmat, lower, upper, tol, rounds, sign, idx, lmat,
                            factored, kkt, sol, x)
    if done > 0:
        return done
    sign[:] = seed
    done = active_set_lu(hess, grad, cmat, lower, upper, tol, rounds, sign, idx, kkt, piv, sol, x)
    return rounds + done if done > 0 else 0


def active_set_schur(hess, grad, cmat, lower, upper, tol, rounds, sign, idx, lmat, factored,
                     kkt, sol, x):
    """The QP's minimiser by active-set rounds from the rows ``sign`` marks; returns the number
    of rounds (≥ 1) with the minimiser in ``x`` and its active set in ``sign`` when it checks out,
    0 when it does not within ``rounds`` (cycling, H not positive definite).

    Each round solves the KKT system [H Aᵀ; A 0] [v; λ] = [−g; b] of the active rows A at their
    bounds b through the Schur complement on H's Cholesky factor L (computed once per call):
    W = L⁻¹Aᵀ, (WᵀW) λ = A v₀ − b by Cholesky, v = v₀ − L⁻ᵀ W λ with v₀ = −H⁻¹g; then it adds
    violated rows and drops rows whose λ has the wrong sign (a row dependent on the active rows
    before it leaves the set, and the round is spent); the tolerances and the number of rounds
    are the Python polish's. Each round's answer gets one step of iterative refinement on the KKT
    residual (the Schur complement loses digits on an ill-conditioned H; refined, the answer
    agrees with the whole KKT solve to ~1e-13). ``lmat`` holds L (see :func:`active_set`),
    ``kkt[:n, n:]`` W and ``kkt[n:, n:]`` the Schur complement's factor, ``sol`` v₀ and λ.
    """
    n = grad.shape[0]
    n_in = cmat.shape[0]
    y = np.empty(n)
    t = np.empty(n)
    dl = np.empty(n_in)
    if factored:
        for i in range(n):
            sol[i] = x[i]
    else:
        if not cholesky_into(hess, lmat, n):    # H = L Lᵀ
            return 0
        for i in range(n):                      # v₀ = −H⁻¹ g: L y = −g, Lᵀ v₀ = y
            sol[i] = -grad[i]
        lower_solve(lmat, sol, n)
        upper_solve(lmat, sol, n)
    for rnd in range(rounds):
        m = collect_active(sign, idx)
        for k in range(m):                      # W[:, k] = L⁻¹ a_rᵀ; rhs_k = a_r v₀ − b_r
            r = idx[k]
            c = n + k
            acc_r = 0.0
            for i in range(n):
                acc = cmat[r, i]
                for l in range(i):
                    acc -= lmat[i, l] * kkt[l, c]
                kkt[i, c] = acc / lmat[i, i]
                acc_r += cmat[r, i] * sol[i]
            sol[c] = acc_r - (upper[r] if sign[r] > 0.0 else lower[r])
        dependent = -1
        for a in range(m):                      # S = WᵀW = A H⁻¹ Aᵀ (lower triangle), S = L_S L_Sᵀ
            for b in range(a + 1):
                acc = 0.0
                for i in range(n):
                    acc += kkt[i, n + a] * kkt[i, n + b]
                s_ab = acc
                for l in range(b):
                    acc -= kkt[n + a, n + l] * kkt[n + b, n + l]
                if a == b:
                    if not acc > 1e-12 * s_ab:  # a row dependent on the ones before it
                        dependent = a
                        break
                    kkt[n + a, n + a] = math.sqrt(acc)
                else:
                    kkt[n + a, n + b] = acc / kkt[n + b, n + b]
            if dependent >= 0:
                break
        if dependent >= 0:                      # it leaves the set; the next round goes on
            sign[idx[dependent]] = 0.0
            continue
        schur_solve(kkt, n, m, sol, n)          # S λ = rhs
        w_back(lmat, kkt, n, m, sol, n, x)      # v = v₀ − L⁻ᵀ W λ
        for i in range(n):
            x[i] = sol[i] - x[i]
        # one step of iterative refinement on the KKT residual, with the same factors
        for i in range(n):                      # r₁ = −g − H v − Aᵀ λ
            acc = -grad[i]
            for j in range(n):
                acc -= hess[i, j] * x[j]
            for k in range(m):
                acc -= cmat[idx[k], i] * sol[n + k]
            y[i] = acc
        lower_solve(lmat, y, n)                 # y = H⁻¹ r₁
        upper_solve(lmat, y, n)
        for k in range(m):                      # S δλ = A y − r₂, r₂ = b − A v
            r = idx[k]
            acc = 0.0
            for i in range(n):
                acc += cmat[r, i] * (y[i] + x[i])
            dl[k] = acc - (upper[r] if sign[r] > 0.0 else lower[r])
        schur_solve(kkt, n, m, dl, 0)
        w_back(lmat, kkt, n, m, dl, 0, t)       # δv = y − L⁻ᵀ W δλ
        for i in range(n):
            x[i] += y[i] - t[i]
        for k in range(m):
            sol[n + k] += dl[k]
        if round_checks_out(cmat, lower, upper, tol, sign, idx, sol, x, m):
            return rnd + 1
    return 0


def active_set_lu(hess, grad, cmat, lower, upper, tol, rounds, sign, idx, kkt, piv, sol, x):
    """:func:`active_set` with each round's KKT system solved whole: the fallback where the
    Schur complement's rounds do not check out; returns the number of rounds (≥ 1) with the
    minimiser in ``x`` and its active set in ``sign`` when it checks out, 0 when it does not
    within ``rounds`` (dependent rows, cycling).

    Each round solves the KKT system [H Aᵀ; A 0] [v; λ] = [−g; b] of the active rows A at their
    bounds b by LU with partial pivoting (the Python polish's LAPACK ``gesv``, the same pivots),
    then adds violated rows and drops rows whose λ has the wrong sign; the tolerances and the
    number of rounds are the Python polish's.
    """
    n = grad.shape[0]
    for rnd in range(rounds):
        m = collect_active(sign, idx)
        nk = n + m
        for i in range(nk):
            for j in range(nk):
                kkt[i, j] = 0.0
        for i in range(n):
            for j in range(n):
                kkt[i, j] = hess[i, j]
            sol[i] = -grad[i]
        for k in range(m):
            r = idx[k]
            for j in range(n):
                kkt[n + k, j] = cmat[r, j]
                kkt[j, n + k] = cmat[r, j]
            sol[n + k] = upper[r] if sign[r] > 0.0 else lower[r]
        for c in range(nk):                     # LU, partial pivoting (row swaps in place)
            p = c
            big = abs(kkt[c, c])
            for i in range(c + 1, nk):
                if abs(kkt[i, c]) > big:
                    big = abs(kkt[i, c])
                    p = i
            if big == 0.0:
                return 0
            piv[c] = p
            if p != c:
                for j in range(nk):
                    t = kkt[c, j]
                    kkt[c, j] = kkt[p, j]
                    kkt[p, j] = t
            inv = 1.0 / kkt[c, c]
            for i in range(c + 1, nk):
                kkt[i, c] *= inv
            for i in range(c + 1, nk):
                f = kkt[i, c]
                if f != 0.0:
                    for j in range(c + 1, nk):
                        kkt[i, j] -= f * kkt[c, j]
        for c in range(nk):                     # the same swaps on the right-hand side
            p = piv[c]
            if p != c:
                t = sol[c]
                sol[c] = sol[p]
                sol[p] = t
        for i in range(nk):                     # L y = P rhs (unit diagonal), U s = y
            acc = sol[i]
            for l in range(i):
                acc -= kkt[i, l] * sol[l]
            sol[i] = acc
        for i in range(nk - 1, -1, -1):
            acc = sol[i]
            for l in range(i + 1, nk):
                acc -= kkt[i, l] * sol[l]
            sol[i] = acc / kkt[i, i]
        for i in range(n):
            x[i] = sol[i]
        if round_checks_out(cmat, lower, upper, tol, sign, idx, sol, x, m):
            return rnd + 1
    return 0


def state_estimate(x, gain, dt, lag, q_meas, dq_meas, u_prev, extra, use_given, acc_given, minv,
                   grav, out):
    """One step of :meth:`ama_pin.control.state_estimator.JointStateEstimator.update`.

    Args:
        x: (3, 3) the estimate, rows joints, columns q, q̇, d (updated in place).
        gain: (3, 3, 2) the steady-state gains per joint.
        dt, lag: T [s] and the reported velocity's time constant [s].
        q_meas, dq_meas: (3,) the measurement.
        u_prev, extra: (3,) the torque held and the controller's model torque τ_x [N·m].
        use_given, acc_given: the model acceleration computed by the caller (a model other than
            the nominal one); else a = minv (u + τ_x + m g a sin q̂) (nominal n0 = −m g a sin q).
        minv: (3, 3) (M0 − Θ)⁻¹ of the nominal model; grav: (3,) m g a.
        out: (2, 3) → rows q̂, q̇̂.
    """
    acc = np.empty(3)
    if use_given:
        for i in range(3):
            acc[i] = acc_given[i]
    else:
        rhs = np.empty(3)
        for i in range(3):
            rhs[i] = (u_prev[i] + extra[i]) - (-grav[i] * math.sin(x[i, 0]))
        for i in range(3):
            s = 0.0
            for j in range(3):
                s += minv[i, j] * rhs[j]
            acc[i] = s
    half = 0.5 * dt * dt
    for j in range(3):
        pq = x[j, 0] + dt * x[j, 1] + half * x[j, 2] + half * acc[j]
        pv = x[j, 1] + dt * x[j, 2] + dt * acc[j]
        pd = x[j, 2]
        iq = q_meas[j] - pq
        iv = (dq_meas[j] + lag * acc[j]) - (pv - lag * pd)
        x[j, 0] = pq + (gain[j, 0, 0] * iq + gain[j, 0, 1] * iv)
        x[j, 1] = pv + (gain[j, 1, 0] * iq + gain[j, 1, 1] * iv)
        x[j, 2] = pd + (gain[j, 2, 0] * iq + gain[j, 2, 1] * iv)
        out[0, j] = x[j, 0]
        out[1, j] = x[j, 1]
