"""The MPC's QP workspace: one proxsuite dense ProxQP, created once, updated and warm-started.

    min ½ vᵀ H v + gᵀ v   s.t.   l ≤ C v ≤ u      (no equality constraints)

C is fixed (:attr:`MPCProblem.constraint_matrix`), so each cycle only H, g, l, u are passed to
``update``. From the second solve on, ProxQP warm-starts from its previous result (primal and
duals; the blocked moves change little from one step to the next). proxsuite 0.8.0 segfaults if
``WARM_START_WITH_PREVIOUS_RESULT`` is set before the first ``solve()``, so it is set after it.
After a failed solve the next one starts cold.

Shortcut (``shortcut=True``, the MPC's default): H is positive definite (R > 0), so when the
unconstrained minimiser v = −H⁻¹ g (one dense solve) satisfies l ≤ C v ≤ u it is the QP's
unique solution (KKT with zero multipliers) and ProxQP is not called (the solve is LAPACK's
Cholesky ``dposv``); otherwise ProxQP solves the constrained problem. The shortcut's solution is exact where ProxQP's is within its
tolerance of it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import proxsuite
from scipy.linalg import lapack

from ama_pin.control.mpc_problem import QPTerms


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
    """

    def __init__(self, constraint_matrix: np.ndarray, max_iter: int = 200, eps_abs: float = 1e-7,
                 shortcut: bool = False):
        n_in, n = constraint_matrix.shape
        self._c = np.ascontiguousarray(constraint_matrix, float)
        self._qp = proxsuite.proxqp.dense.QP(n, 0, n_in)
        self._qp.settings.eps_abs = eps_abs
        self._qp.settings.eps_rel = 0.0
        self._qp.settings.max_iter = max_iter
        self._qp.settings.verbose = False
        self._initialised = False
        self._warm = False
        self._shortcut = shortcut

    def solve(self, terms: QPTerms) -> QPSolution:
        """Solve the QP with new H, g, l, u (C unchanged)."""
        if self._shortcut:
            _, x, info = lapack.dposv(terms.hessian, -terms.gradient)
            if info == 0:
                cx = self._c.dot(x)
                if (cx >= terms.lower).all() and (cx <= terms.upper).all():
                    return QPSolution(x, True, 0, "UNCONSTRAINED")
        qp = self._qp
        if not self._initialised:
            qp.init(terms.hessian, terms.gradient, None, None, self._c, terms.lower, terms.upper)
            self._initialised = True
        else:
            qp.update(H=terms.hessian, g=terms.gradient, l=terms.lower, u=terms.upper)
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
        return QPSolution(np.array(qp.results.x), bool(ok), int(qp.results.info.iter), status.name)
