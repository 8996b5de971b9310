"""The MPC's QP workspace: one proxsuite dense ProxQP, created once, updated and warm-started.

    min ½ vᵀ H v + gᵀ v   s.t.   l ≤ C v ≤ u      (no equality constraints)

C is fixed (:attr:`MPCProblem.constraint_matrix`), so each cycle only H, g, l, u are passed to
``update``. From the second solve on, ProxQP warm-starts from its previous result (primal and
duals; the blocked moves change little from one step to the next). proxsuite 0.8.0 segfaults if
``WARM_START_WITH_PREVIOUS_RESULT`` is set before the first ``solve()``, so it is set after it.
After a failed solve the next one starts cold.

Shortcut (``shortcut=True``, the MPC's default): H is positive definite (R > 0), so when the
unconstrained minimiser v = −H⁻¹ g (one dense solve, numpy's LAPACK ``gesv``: no scipy on the
run path) satisfies l ≤ C v ≤ u it is the QP's unique solution (KKT with zero multipliers) and
ProxQP is not called; otherwise ProxQP solves the constrained problem.

Polish (``polish=True``, the MPC's default): ProxQP stops within its tolerance, so its answer
depends on where it stopped — the iteration count, a discontinuous function of H and g. The
exact minimiser on ProxQP's active set (one KKT solve, checked for feasibility and the duals'
signs) replaces it; the MPC's torques then no longer depend on the solver's stopping point (the
compiled and the Python step agree to rounding on every step, not only on the shortcut's). The
compiled step passes its own polish (the same rounds and KKT solves, compiled:
:func:`ama_pin.control._kernel_src.polish`) to :meth:`QPWorkspace.solve_qp`.

:meth:`QPWorkspace.reset` (the MPC calls it at the start of every run) drops the warm start:
a new ProxQP is created, so a reused controller's run is the same as a fresh one's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import proxsuite

from ama_pin.control.mpc_problem import QPTerms


POLISH_ROUNDS = 10
"""Active-set corrections of the polish (rows added where violated, dropped where λ < 0)."""
POLISH_TOL = 1e-9
"""Feasibility and dual-sign tolerance of the polish's check (unit-scaled rows and duals)."""
_TIGHT_EPS = 1e-12
"""Tolerance of the cold re-solve when the polish fails (a few steps in a thousand)."""
ACTIVE_DUAL = 1e-8
"""|z| above this marks an active row in the polish (duals of the unit-scaled problem are
1e-5 … 1 where a limit binds)."""


@dataclass(frozen=True)
class QPSolution:
    """One solve's outcome.

    Attributes:
        x: primal solution (n,) (meaningless when ``ok`` is False).
        ok: ProxQP reported PROXQP_SOLVED.
        iterations: ProxQP iterations.
        status: the solver's status name.
    """

    x: np.ndarray
    ok: bool
    iterations: int
    status: str


class QPWorkspace:
    """A dense ProxQP with a fixed inequality matrix.

    Args:
        constraint_matrix: C (n_in, n).
        max_iter: iteration limit (reaching it is a failure).
        eps_abs: absolute tolerance.
        shortcut: return the unconstrained minimiser when it is feasible (see the module).
        polish: replace ProxQP's answer by the exact minimiser on its active set
            (:meth:`_polish`; the MPC's default).
    """

    def __init__(self, constraint_matrix: np.ndarray, max_iter: int = 200, eps_abs: float = 1e-7,
                 shortcut: bool = False, polish: bool = False):
        self._c = np.ascontiguousarray(constraint_matrix, float)
        self._max_iter, self._eps_abs = max_iter, eps_abs
        self._shortcut, self._polish_on = shortcut, polish
        self.reset()

    def reset(self) -> None:
        """Forget the previous solves: a new ProxQP, started cold (no warm start)."""
        n_in, n = self._c.shape
        self._qp = proxsuite.proxqp.dense.QP(n, 0, n_in)
        self._qp.settings.eps_abs = self._eps_abs
        self._qp.settings.eps_rel = 0.0
        self._qp.settings.max_iter = self._max_iter
        self._qp.settings.verbose = False
        self._initialised = False
        self._warm = False

    def solve(self, terms: QPTerms) -> QPSolution:
        """Solve the QP with new H, g, l, u (C unchanged)."""
        if self._shortcut:
            try:  # H is positive definite (R > 0): the solve fails only on a broken H
                x = np.linalg.solve(terms.hessian, -terms.gradient)
            except np.linalg.LinAlgError:
                x = None
            if x is not None:
                cx = self._c.dot(x)
                if (cx >= terms.lower).all() and (cx <= terms.upper).all():
                    return QPSolution(x, True, 0, "UNCONSTRAINED")
        return self.solve_qp(terms.hessian, terms.gradient, terms.lower, terms.upper)

    def solve_qp(self, hessian: np.ndarray, gradient: np.ndarray, lower: np.ndarray,
                 upper: np.ndarray, polish=None) -> QPSolution:
        """ProxQP on the constrained problem (no shortcut), warm-started as described.

        ``polish``: used instead of :meth:`_polish`, called with ProxQP's duals z (n_in,) and
        returning the polished solution (n,) or None (the compiled step's)."""
        qp = self._qp
        if not self._initialised:
            qp.init(hessian, gradient, None, None, self._c, lower, upper)
            self._initialised = True
        else:
            qp.update(H=hessian, g=gradient, l=lower, u=upper)
        qp.solve()
        status = qp.results.info.status
        ok = status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
        if ok and not self._warm:
            guess = proxsuite.proxqp.InitialGuess
            qp.settings.initial_guess = guess.WARM_START_WITH_PREVIOUS_RESULT
            self._warm = True
        elif not ok and self._warm:
            qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
            self._warm = False
        x = np.array(qp.results.x)
        if ok and self._polish_on:
            z = np.asarray(qp.results.z)
            polished = (self._polish(hessian, gradient, lower, upper, z) if polish is None
                        else polish(z))
            if polished is None:       # degenerate or cycling active set: solve to 1e-12, cold
                polished = self._tight(hessian, gradient, lower, upper)
            x = x if polished is None else polished
        return QPSolution(x, bool(ok), int(qp.results.info.iter), status.name)

    def _tight(self, hessian, gradient, lower, upper) -> np.ndarray | None:
        """A cold ProxQP solve to 1e-12 (independent of the warm start and of the stopping point
        to ~1e-11), polished when its active set checks out; None if it fails."""
        n_in, n = self._c.shape
        qp = proxsuite.proxqp.dense.QP(n, 0, n_in)
        qp.settings.eps_abs, qp.settings.eps_rel = _TIGHT_EPS, 0.0
        qp.settings.max_iter, qp.settings.verbose = 100 * self._max_iter, False
        qp.init(hessian, gradient, None, None, self._c, lower, upper)
        qp.solve()
        if qp.results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
            return None
        polished = self._polish(hessian, gradient, lower, upper, np.asarray(qp.results.z))
        return np.array(qp.results.x) if polished is None else polished

    def _polish(self, hessian, gradient, lower, upper, z) -> np.ndarray | None:
        """The exact minimiser on ProxQP's active set (one KKT solve), when it checks out.

        ProxQP stops within its tolerance, so its answer depends on where it stopped (on the
        iteration count, a discontinuous function of H, g): with the active rows A (|z| > 1e-8;
        the warm start leaves decaying duals of 1e-300 … 1e-9 on rows that left the set) at
        their bounds b, [H Aᵀ; A 0] [v; λ] = [−g; b] gives the QP's exact solution if v is
        feasible and λ has the duals' signs; if not, violated rows join the set and rows with
        the wrong sign leave it (a few rounds); failing that (dependent active rows, cycling)
        None.
        """
        n = len(gradient)
        sign = np.where(np.abs(z) > ACTIVE_DUAL, np.sign(z), 0.0)   # +1 upper, −1 lower bound
        tol = POLISH_TOL
        for _ in range(POLISH_ROUNDS):
            active = np.flatnonzero(sign)
            m = len(active)
            a = self._c[active]
            kkt = np.zeros((n + m, n + m))
            kkt[:n, :n] = hessian
            kkt[:n, n:] = a.T
            kkt[n:, :n] = a
            rhs = np.concatenate([-gradient, np.where(sign[active] > 0, upper[active],
                                                      lower[active])])
            try:
                sol = np.linalg.solve(kkt, rhs)
            except np.linalg.LinAlgError:
                return None
            v, lam = sol[:n], sol[n:] * sign[active]        # lam ≥ 0 on a correct active set
            cv = self._c.dot(v)
            over, under = cv > upper + tol, cv < lower - tol
            wrong = lam < -tol
            if not (over.any() or under.any() or wrong.any()):
                return v
            sign[over], sign[under] = 1.0, -1.0
            sign[active[wrong]] = 0.0
        return None
