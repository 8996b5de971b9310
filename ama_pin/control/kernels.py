"""The compiled control step: ``kernel = "auto"`` (the default) or ``"compiled"`` in the settings.

The Python step of :class:`~ama_pin.control.mpc.MPCController` (and of the estimator) stays the
oracle; this module runs the same arithmetic as compiled kernels
(:mod:`ama_pin.control._kernel_src`) on buffers allocated once per controller:

- :class:`CompiledMPC` — on the nominal model, the whole step in one kernel call
  (``control_step``: the velocity filter, the uncertainty estimate, linearisation, zero-order
  hold, condensing, H on its nonzero structure and g, the exact unconstrained shortcut, the warm
  active set, the clipping and the on-the-limit flags). Otherwise (another model, the base
  feed-forward) the estimator's and the MPC's kernels are called one after the other, with
  Pinocchio's linearisation before the MPC's. When the warm active set does not converge, the
  QP terms left in the buffers go to the controller's proxsuite workspace (created once,
  warm-started), a kernel polishes its answer and another clips the result; the steps of each
  kind are counted (``ControlStats``, the ``qp_solver`` info).
- :class:`CompiledEstimator` — the measured residual, Θ, the RBF at x̄ and x, the NLMS update
  and its projection, the observer, the clipped sum: one kernel call per step (inside the fused
  step when the MPC's is fused). For a model other than the nominal one the residual's inverse
  dynamics is Pinocchio's, called before the kernel.
- :class:`CompiledStateEstimator` — the joint-state Kalman filter's step.

The kernels come from one extension module compiled ahead of time into the user cache
(:mod:`ama_pin.control.kernel_module`: built once per machine, imported in well under a
millisecond, no numba at run time). Where it cannot be built (no C compiler), numba's JIT
compiles them on first use, cached in ``<user cache>/numba`` (``NUMBA_CACHE_DIR``, set before
numba loads unless the user set it). ``kernel = "auto"`` uses the compiled step when the module
is built or numba is installed, else the Python step with a one-line note; ``kernel =
"compiled"`` without either raises a :class:`~ama_pin.core.errors.ConfigError` that says so.
"""

from __future__ import annotations

import os
import sys
import types
from functools import lru_cache

import numpy as np

from ama_pin.control import _kernel_src, kernel_module
from ama_pin.control.linear_model import linearise, with_mass_offset
from ama_pin.control.mpc_qp import ACTIVE_DUAL, POLISH_ROUNDS, POLISH_TOL
from ama_pin.control.settings import AT_LIMIT
from ama_pin.core.errors import ConfigError
from ama_pin.core.resources import user_cache_dir
from ama_pin.model.dynamics import NominalDynamics

__all__ = ["KERNELS", "check_kernel", "use_compiled", "load_kernels", "numba_available",
           "CompiledEstimator", "CompiledMPC", "CompiledPolish", "CompiledStateEstimator"]

KERNELS = ("auto", "python", "compiled")
"""The values of ``ControllerSettings.kernel``: "auto" is "compiled" where it can run."""

_HELPERS = kernel_module.HELPERS
_KERNELS = ("control_step_into", "polish", "state_estimate")


def numba_available() -> bool:
    """Whether numba can be imported (without importing it)."""
    import importlib.util
    return importlib.util.find_spec("numba") is not None


def _import_array_math_without_scipy_linalg() -> None:
    """numba's array-math registry, imported while ``scipy.linalg`` is hidden.

    On import, ``numba.np.arraymath`` imports ``scipy.linalg`` (0.2 s here, a third of the
    compiled path's start-up) only to choose how it compiles ``np.vdot`` (BLAS or a plain loop);
    the kernels use no BLAS. Hidden, that check finds no BLAS and nothing else changes: numba's
    linear-algebra functions still import scipy when one is compiled, and when scipy.linalg is
    already imported (training imports it) the registry is imported as usual.
    """
    if "scipy.linalg" in sys.modules or "numba.np.arraymath" in sys.modules:
        return
    sys.modules["scipy.linalg"] = None          # import scipy.linalg… → ImportError
    try:
        import numba.np.arraymath  # noqa: F401
    finally:
        del sys.modules["scipy.linalg"]


@lru_cache(maxsize=1)
def load_kernels() -> types.SimpleNamespace:
    """The compiled kernels: the ahead-of-time module from the user cache (built on first use),
    else numba's JIT (compiled on first call, or loaded from its on-disk cache).

    Raises:
        ConfigError: neither can run (no numba and no module built).
    """
    module = kernel_module.load_module()
    if module is not None:
        return types.SimpleNamespace(**{name: getattr(module, name)
                                        for name in kernel_module.SIGNATURES}, source="module")
    return _jit_kernels()


def _jit_kernels() -> types.SimpleNamespace:
    """The kernels compiled by numba's JIT (cached on disk in ``<user cache>/numba``)."""
    os.environ.setdefault("NUMBA_CACHE_DIR", str(user_cache_dir() / "numba"))
    try:
        import numba
    except ImportError as exc:
        raise ConfigError("controller.settings.kernel", "kernel = 'compiled' needs numba "
                          "(pip install numba, or the package's dependencies); use kernel = "
                          f"'python' without it ({exc})", "settings") from exc
    _import_array_math_without_scipy_linalg()
    src = _kernel_src
    out = {}
    # helpers first: the kernels then resolve them as compiled functions from the module globals
    for name in _HELPERS + _KERNELS:
        func = getattr(src, name)
        func = getattr(func, "py_func", func)
        jitted = numba.njit(cache=True, **kernel_module.JIT_OPTIONS)(func)
        setattr(src, name, jitted)
        out[name] = jitted
    return types.SimpleNamespace(**out, source="jit")


def check_kernel(kernel: str) -> None:
    """Refuse a ``kernel`` setting that is not one of :data:`KERNELS` (ConfigError)."""
    if kernel not in KERNELS:
        raise ConfigError("controller.settings.kernel", f"expected one of {', '.join(KERNELS)}, "
                          f"got {kernel!r}", "settings")


def use_compiled(kernel: str) -> bool:
    """Whether the ``kernel`` setting runs the compiled step ("auto": when the kernels' module
    is built or numba is installed; else False, with a one-line note on stderr, once)."""
    check_kernel(kernel)
    if kernel != "auto":
        return kernel == "compiled"
    return _auto_compiled()


@lru_cache(maxsize=1)
def _auto_compiled() -> bool:
    if kernel_module.find_module() is not None or numba_available():
        return True
    print("ama: numba is not installed: the Python control step runs (pip install numba for "
          "the compiled one)", file=sys.stderr, flush=True)
    return False


class CompiledEstimator:
    """:class:`~ama_pin.control.estimation.UncertaintyEstimator` with a compiled ``update``.

    Shares the estimator's compensator and observer: the online weights and the observer state
    are updated in place, so ``compensator.weights`` and ``observer.estimate`` read the same as
    with the Python step.
    """

    def __init__(self, estimator):
        self._k = load_kernels()
        self.inner = estimator
        self.dynamics, self.dt_s = estimator.dynamics, float(estimator.dt_s)
        self.compensator, self.observer = estimator.compensator, estimator.observer
        self._nominal = isinstance(self.dynamics, NominalDynamics)
        if self._nominal:
            par = self.dynamics.params
            self._m_diag = np.diag(self.dynamics.mass_matrix(np.zeros(3))).copy()
            self._grav = np.array(par.mass_kg) * par.gravity_m_s2 * np.array(par.lever_m)
        else:
            self._m_diag, self._grav = np.ones(3), np.zeros(3)
        theta = self.mass_offset
        self._theta = np.zeros((3, 3)) if theta is None else np.ascontiguousarray(theta, float)
        self._par = np.empty(6)
        self._out = np.zeros((4, 3))
        self._x_now = np.empty(6)
        self._x_prev = np.zeros(6)
        self._f0 = np.zeros(3)
        self._dob = np.zeros(3)
        self._empty2 = np.zeros((0, 6))
        self._empty1 = np.zeros(0)
        self._w = np.zeros((0, 3))

    @property
    def mass_offset(self):
        """Θ (3, 3) [kg·m²] or None (as the estimator's)."""
        return self.inner.mass_offset

    def reset(self, q, dq, tau_prev) -> None:
        """Start a run (pre-trained weights restored, observer zeroed)."""
        self.inner.reset(q, dq, tau_prev)
        self._x_prev[:3], self._x_prev[3:] = q, dq
        comp, obs = self.compensator, self.observer
        par = self._par
        par[:] = (0.0, 0.0, 0.0, -1.0, 0.0, self.inner.total_limit_nm)
        if comp is not None:
            par[0] = comp.settings.online_gain
            par[1] = comp.settings.weight_limit
            par[2] = comp.settings.output_limit_nm
            net = comp._online
            self._net = (np.ascontiguousarray(net.centres, float),
                         np.ascontiguousarray(comp._neg_inv_2b2, float),
                         np.asarray(net.input_offset, float), np.asarray(net.input_scale, float),
                         bool(net.bias))
            self._w = comp.weights                       # updated in place by the kernel
            if not self._w.flags.c_contiguous:
                raise ValueError("compensator weights must be C-contiguous")
        else:
            self._net = (self._empty2, self._empty1, np.zeros(6), np.ones(6), False)
            self._w = np.zeros((0, 3))
        if obs is not None:
            par[3] = obs.gain
            par[4] = obs.settings.output_limit_nm
            obs.estimate = np.zeros(3)
            self._dob = obs.estimate                     # updated in place by the kernel

    def update(self, q, dq, tau_prev):
        """As :meth:`UncertaintyEstimator.update`: (f̂ (3,), info)."""
        x_now = self._x_now
        x_now[:3], x_now[3:] = q, dq
        use_given = not self._nominal
        if use_given:
            x_bar = 0.5 * (self._x_prev + x_now)
            ddq = (x_now[3:] - self._x_prev[3:]) / self.dt_s
            self._f0 = self.dynamics.inverse_dynamics(x_bar[:3], x_bar[3:], ddq) - tau_prev
        centres, neg, off, scale, bias = self._net
        out = self._out
        self._k.estimate(x_now, self._x_prev, np.asarray(tau_prev, float), self._f0, use_given,
                         self._m_diag, self._grav, self.dt_s, self._theta,
                         self.mass_offset is not None, self.compensator is not None, centres,
                         neg, off, scale, bias, self._w, self._par, self._dob, out)
        total, rbf, dob, f0 = out.copy()
        return total, {"f0_hat_nm": total, "f0_rbf_nm": rbf, "f0_dob_nm": dob,
                       "f0_meas_nm": f0}


class CompiledStateEstimator:
    """:class:`~ama_pin.control.state_estimator.JointStateEstimator` with a compiled ``update``
    (the filter's gains and state are the estimator's: ``inner.x`` is updated in place)."""

    def __init__(self, estimator):
        self._k = load_kernels()
        self.inner = estimator
        self._nominal = isinstance(estimator.dynamics, NominalDynamics)
        if self._nominal:
            dyn = estimator.dynamics
            mass = dyn.mass_matrix(np.zeros(3))
            if estimator.mass_offset is not None:
                mass = mass - estimator.mass_offset
            self._minv = np.ascontiguousarray(np.linalg.inv(mass))
            self._grav = np.array(dyn.params.mass_kg) * dyn.params.gravity_m_s2 * np.array(
                dyn.params.lever_m)
        else:
            self._minv, self._grav = np.eye(3), np.zeros(3)
        self._gain = np.ascontiguousarray(estimator.gain, float)
        self._lag = float(estimator.noise.velocity_lag_s)
        self._acc = np.zeros(3)
        self._out = np.zeros((2, 3))

    def reset(self, q_rad, dq_rad_s) -> None:
        """As :meth:`JointStateEstimator.reset`."""
        self.inner.reset(q_rad, dq_rad_s)
        self.inner.x = np.ascontiguousarray(self.inner.x)

    def update(self, q_meas, dq_meas, tau_held_nm, tau_model_nm):
        """As :meth:`JointStateEstimator.update`: (q̂, q̇̂)."""
        inner = self.inner
        if not self._nominal:
            self._acc = inner.model_acceleration(tau_held_nm, tau_model_nm)
        self._k.state_estimate(inner.x, self._gain, inner.dt_s, self._lag,
                               np.asarray(q_meas, float), np.asarray(dq_meas, float),
                               np.asarray(tau_held_nm, float), np.asarray(tau_model_nm, float),
                               not self._nominal, self._acc, self._minv, self._grav, self._out)
        return self._out[0].copy(), self._out[1].copy()


class CompiledPolish:
    """:meth:`~ama_pin.control.mpc_qp.QPWorkspace._polish` compiled, with its scratch buffers.

    Args:
        constraint_matrix: C (n_in, n).

    Attributes:
        sign: (n_in,) the active set the last call ended on (+1 upper, −1 lower, 0 inactive).
        last_ok: whether the last call checked out.
    """

    def __init__(self, constraint_matrix: np.ndarray):
        self._k = load_kernels()
        self.cmat = np.ascontiguousarray(constraint_matrix, float)
        n_in, n = self.cmat.shape
        self.sign = np.zeros(n_in)
        self._idx = np.zeros(n_in, np.int64)
        self._kkt = np.zeros((n + n_in, n + n_in))
        self._piv = np.zeros(n + n_in, np.int64)
        self._sol = np.zeros(n + n_in)
        self.last_ok = False

    def __call__(self, hessian, gradient, lower, upper, z,
                 rounds: int = POLISH_ROUNDS) -> np.ndarray | None:
        """The exact minimiser (n,) on the active set that ProxQP's duals ``z`` (n_in,) start
        from, or None when it does not check out within ``rounds`` (as the Python polish)."""
        x = np.empty(len(gradient))
        ok = self._k.polish(np.ascontiguousarray(hessian, float),
                            np.ascontiguousarray(gradient, float), self.cmat,
                            np.ascontiguousarray(lower, float), np.ascontiguousarray(upper, float),
                            np.ascontiguousarray(z, float), ACTIVE_DUAL, POLISH_TOL,
                            rounds, self.sign, self._idx, self._kkt, self._piv,
                            self._sol, x)
        self.last_ok = bool(ok)
        return x if ok else None


SOLVER_NONE, SOLVER_ACTIVE_SET, SOLVER_PROXQP = 0, 1, 2
"""How a step's QP was solved (``qp_solver`` in the step's info): the unconstrained minimiser
was feasible (no QP), the warm active set, ProxQP (+ polish)."""


class CompiledMPC:
    """The buffers and the per-step calls of the compiled MPC step of one controller.

    Args:
        ctl: the :class:`~ama_pin.control.mpc.MPCController` (its problem, model builder,
            QP workspace, limits and estimator).

    Attributes:
        fused: whether :meth:`fused_step` can run (the nominal model, and a compiled estimator
            on the same model or none); the base feed-forward, when it acts, needs :meth:`step`.
        warm_rounds: active-set rounds of the warm start (0: ProxQP on every constrained step).
    """

    def __init__(self, ctl):
        self._k = load_kernels()
        problem, builder = ctl.problem, ctl._model
        s = ctl.settings.mpc
        n_p, n_var = s.prediction_steps, problem.n_var
        lens = np.asarray(s.move_blocks, np.int64)
        self.starts = np.concatenate([[0], np.cumsum(lens)[:-1]]).astype(np.int64)
        self.ends = (self.starts + lens).astype(np.int64)
        self.cmat = np.ascontiguousarray(problem.constraint_matrix, float)
        self.n_torque = int(problem._n_torque_rows)
        self.q_sqrt = np.sqrt(np.concatenate([s.weight_q, s.weight_dq])).astype(float)
        self.r_diag = np.ascontiguousarray(problem._r_diag, float)
        self.nominal = bool(builder._nominal)
        self.frozen = bool(builder.frozen)
        self.dt_s = float(builder.dt_s)
        self.ctl = ctl
        if builder._nominal:
            self.m_diag = np.ascontiguousarray(builder._m_diag, float)
            self.grav = np.ascontiguousarray(builder._grav, float)
            self.minv = np.ascontiguousarray(builder._minv, float)
            self.has_s = builder._s is not None
            self.s_mat = (np.ascontiguousarray(builder._s, float) if self.has_s
                          else np.eye(3))
        else:
            self.m_diag, self.grav, self.s_mat = np.ones(3), np.zeros(3), np.eye(3)
            self.minv = np.eye(3)
            self.has_s = False
        self.du_max = float(ctl._du_max)
        self.u_max = float(ctl._u_max)
        n_in = self.cmat.shape[0]
        self.ws = np.zeros((7, 6, 6))
        self.y = np.zeros((n_p, 6, 4))
        self.fy = np.zeros((n_p + 1, 6, 4))
        self.err = np.zeros((n_p, 6))
        self.hess = np.zeros((n_var, n_var))
        self.chol = np.zeros((n_var, n_var))
        self.grad = np.zeros(n_var)
        self.v = np.zeros(n_var)
        self.lower = np.zeros(n_in)
        self.upper = np.zeros(n_in)
        self.tau = np.zeros(3)
        self.tau_raw = np.zeros(3)
        self.du_at = np.zeros(3, np.bool_)
        self.u_at = np.zeros(3, np.bool_)
        self.sign = np.zeros(n_in)                   # the warm active set
        self._idx = np.zeros(n_in, np.int64)
        self._kkt = np.zeros((n_var + n_in, n_var + n_in))
        self._piv = np.zeros(n_var + n_in, np.int64)
        self._sol = np.zeros(n_var + n_in)
        self.warm_rounds = POLISH_ROUNDS
        self._zero3 = np.zeros(3)
        self._zero33 = np.zeros((3, 3))
        self._polisher = CompiledPolish(self.cmat)
        est = ctl.estimator
        self._est = est
        self.fused = self.nominal and (est is None or (
            isinstance(est, CompiledEstimator) and est._nominal
            and np.array_equal(est._m_diag, self.m_diag) and np.array_equal(est._grav, self.grav)))
        self._no_est = None if est is not None else _EmptyEstimate()
        self._fused_args = None

    def reset(self) -> None:
        """Start a run: no warm active set (the fused step's arguments are bound again at its
        first call: the estimator's reset replaces its weights and observer buffers)."""
        self.sign[:] = 0.0
        self._fused_args = None

    def _polish(self, z):
        """The compiled polish of the QP in the buffers, from ProxQP's duals ``z``."""
        return self._polisher(self.hess, self.grad, self.lower, self.upper, z)

    def _mpc_tail(self, x_ref, start):
        """The arguments that :func:`mpc_step` and :func:`control_step` share after ``dt``."""
        return (x_ref, start, self.q_sqrt, self.r_diag, self.starts, self.ends, self.cmat,
                self.n_torque, self.du_max, self.u_max, AT_LIMIT, self.ws, self.y, self.fy,
                self.err, self.hess, self.grad, self.lower, self.upper, self.chol,
                self.v, self.tau, self.tau_raw, self.du_at, self.u_at, self.sign, self._idx,
                self._kkt, self._piv, self._sol, POLISH_TOL, self.warm_rounds)

    def fused_step(self, q, dq_meas, vel_gain, dq_filt, u_prev, x_ref, start):
        """The whole step in one kernel call (velocity filter, estimate, MPC); returns (ok,
        iterations, solver); τ, the raw command and the flags are in the buffers, the estimate
        in the estimator's ``out`` (rows f̂, Ŵᵀh(x), d̂, f0_meas).

        The ~60 arguments other than the measurement, u(k−1) and the window's start are the
        same buffers on every step of a run: bound once per run (at its first step), so a step
        passes them as two prepared tuples."""
        args = self._fused_args
        if args is None:
            args = self._fused_args = self._bind_fused(vel_gain, dq_filt, x_ref)
        head, mid, tail = args
        code = self._k.control_step(q, dq_meas, *head, u_prev, *mid, start, *tail)
        return self._after_kernel(code, u_prev)

    def bind_rows(self, rows, u_prev, dq_filt, vel_gain, x_ref, start_max, counts):
        """The fused step bound to the recorder's ``rows``
        (:class:`~ama_pin.core.protocols.StepRows`, the layout of ``MPCController.row_layout``):
        returns (``kernel``, ``args``, ``fallback``). ``kernel(k, q, q̇, *args)`` runs step k in
        one call (the window from min(k + 1, ``start_max``)) and writes its torque, own command,
        failure flag, estimate, flags, iterations, solver and the counters so far into row k,
        the counters (``counts``, ``ControlStats``'s) and u(k−1) (``u_prev``, advanced in
        place); it returns a code ≤ 0 when it wrote nothing, and then ``fallback(k, code)``
        finishes the step: a QP the warm active set left to ProxQP solved and written by the
        same kernel (code 0), or an ``IndexError`` for a row outside the blocks (code −1)."""
        has_est = self._est is not None
        expected = {"floats": 6 + 12 * has_est, "flags": 7, "counts": 4}
        for block, width in expected.items():
            if getattr(rows, block).shape[1] != width:
                raise ValueError(f"rows.{block} has {getattr(rows, block).shape[1]} columns; "
                                 f"the compiled step writes {width}")
        head, mid, tail = self._bind_fused(vel_gain, dq_filt, x_ref)
        out = (rows.floats, rows.flags, rows.counts, counts)
        args = (start_max, *head, u_prev, *mid, *tail, *out)
        after = (has_est, self.tau, self.tau_raw, self.du_at, self.u_at, mid[15], u_prev, *out)
        record, solve = self._k.record_step, self._solve_qp

        def fallback(k, code):
            if code < 0:
                raise IndexError(f"step {k} outside the {len(rows.floats)} rows bound")
            ok, iters = solve(u_prev)
            record(k, ok, iters, SOLVER_PROXQP, *after)

        return self._k.control_step_into, args, fallback

    def _bind_fused(self, vel_gain, dq_filt, x_ref) -> tuple:
        """The fixed arguments of :func:`control_step` of this run: (before u(k−1), between
        u(k−1) and the window's start, after it)."""
        est = self._est if self._est is not None else self._no_est
        centres, neg, off, scale, bias = est._net
        mid = (self._est is not None, est._x_now, est._x_prev, est.dt_s, est._theta,
               est.mass_offset is not None, est.compensator is not None, centres, neg, off,
               scale, bias, est._w, est._par, est._dob, est._out, self.frozen, self.has_s,
               self.m_diag, self.grav, self.s_mat, self.minv, self.dt_s, x_ref)
        return (float(vel_gain), dq_filt), mid, self._mpc_tail(x_ref, 0)[2:]

    def step(self, q, dq, u_prev, tau_extra, x_ref, start, mass_offset):
        """One step after the estimate; returns (ok, iterations, solver); τ, the raw command
        and the flags are in the buffers."""
        if self.nominal:
            ddq, jq, jqd, minv = self._zero3, self._zero33, self._zero33, self.minv
        else:
            lin = linearise(self.ctl.dynamics, q, dq, u_prev + tau_extra)
            if mass_offset is not None:
                lin = with_mass_offset(lin, mass_offset, self.ctl._model._cache)
            ddq, jq, jqd, minv = (np.ascontiguousarray(a, float) for a in
                                  (lin.ddq, lin.ddq_dq, lin.ddq_dv, lin.minv))
        code = self._k.mpc_step(q, np.ascontiguousarray(dq, float), u_prev,
                                np.ascontiguousarray(tau_extra, float), self.nominal,
                                self.frozen, self.has_s, self.m_diag, self.grav, self.s_mat, ddq,
                                jq, jqd, minv, self.dt_s, *self._mpc_tail(x_ref, start))
        return self._after_kernel(code, u_prev)

    def _after_kernel(self, code, u_prev):
        """(ok, iterations, solver) of a kernel's return code; ProxQP (+ the compiled polish)
        when the kernel handed the QP over."""
        if code == 1:
            return True, 0, SOLVER_NONE
        if code == 2:
            return True, 1, SOLVER_ACTIVE_SET
        ok, iters = self._solve_qp(u_prev)
        return ok, iters, SOLVER_PROXQP

    def _solve_qp(self, u_prev):
        """ProxQP (+ the compiled polish) on the QP in the buffers, then τ and the flags from its
        answer; returns (ok, iterations). ProxQP starts cold: its last solve, the warm start
        it would take, is from an earlier hand-over, often many steps back (a stale start took
        it past 600 iterations to a failure on a QP it solves cold in a few)."""
        self.ctl.qp.reset()
        sol = self.ctl.qp.solve_qp(self.hess, self.grad, self.lower, self.upper, self._polish)
        if sol.ok and self._polisher.last_ok:        # the next step starts from this set
            self.sign[:] = self._polisher.sign
        self._k.finish(np.ascontiguousarray(sol.x, float), sol.ok, u_prev, self.du_max,
                       self.u_max, AT_LIMIT, self.tau, self.tau_raw, self.du_at, self.u_at)
        return sol.ok, sol.iterations


class _EmptyEstimate:
    """The estimator arguments of the fused step when there is no estimator (unused buffers)."""

    def __init__(self):
        self._net = (np.zeros((0, 6)), np.zeros(0), np.zeros(6), np.ones(6), False)
        self._x_now, self._x_prev = np.zeros(6), np.zeros(6)
        self.dt_s, self._theta, self.mass_offset, self.compensator = 1.0, np.zeros((3, 3)), None, None
        self._w, self._par, self._dob, self._out = (np.zeros((0, 3)), np.zeros(6), np.zeros(3),
                                                    np.zeros((4, 3)))
