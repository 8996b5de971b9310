"""The RBF compensator of the lumped uncertainty f0 (paper Eq. 24–29).

f̂0 = Θ q̈ + Ŵᵀ h(x), x = [q; q̇]: a Gaussian RBF network (:class:`ama_pin.core.rbf.RBFNetwork`, with
a bias neuron) for the state-dependent part, and a constant symmetric matrix Θ for the ΔM q̈ term
of Eq. 26 (the paper's nominal M0 is a point-mass model, 2–3× lighter than the arm: an RBF on
(q, q̇) cannot represent a term proportional to q̈, and an MPC whose inertia is that wrong goes
unstable against the slew limit; with Θ the controllers use M0 − Θ). Sign convention:
f0 = M0 q̈ + n0(q, q̇) − τ (see :mod:`ama_pin.control.estimation`).

- **Pre-training** (:func:`fit_compensator`): from logged runs, the measured residual with q̈ from
  a central difference of q̇ over ±``window`` steps (offline, so non-causal smoothing is allowed:
  it divides the noise on q̈ by ``window``), τ averaged over the same span; centres by
  farthest-point sampling of the visited states (and of the references), widths from the centre
  spacing (per centre); Ŵ and Θ jointly by weighted ridge regression (linear in both: one
  least-squares solve; no ridge on Θ; samples weighted by their closeness to the reference), Θ
  then symmetrised and projected so that 0.5 M0 ≤ M0 − Θ ≤ 5 M0.
- **Online law** (:meth:`Compensator.learn`): a normalised gradient step (NLMS) on the weights,
  Ŵ ← Π(Ŵ + γ h eᵀ / (ε + hᵀh)), e = f0_meas − Ŵᵀ h, Π the projection onto |Ŵ| ≤ W_max. This is
  gradient descent on ½‖e‖², normalised so that 0 < γ < 2 is stable whatever the scale of h (the
  prototype's plain gradient gain diverged only 20–50× above a working one). Chosen over a
  Lyapunov adaptive law because the MPC has no CTC error dynamics to build the Lyapunov function
  on, and the measured residual is available directly.
- The output is clipped to |f̂0_i| ≤ ``output_limit_nm``.

Weights are saved with a metadata dict (e.g. the hashes of the arm description and scenario they
were trained for); :meth:`Compensator.load` refuses a file whose metadata differ.
"""

from __future__ import annotations

import dataclasses
import io
import json
import zipfile
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from ama_pin.control.settings import CompensatorSettings
from ama_pin.core.cache import META_MEMBER
from ama_pin.core.errors import ConfigError, WeightsMismatch
from ama_pin.core.io import save_npz_atomic
from ama_pin.model.dynamics import Dynamics
from ama_pin.core.rbf import RBFNetwork
from ama_pin.core.rms import rms

_NLMS_EPS = 1e-6


def _clip_in_place(x: np.ndarray, limit: float) -> np.ndarray:
    """x clipped to [−limit, limit] in place (= np.clip; two ufunc calls are cheaper on small
    arrays)."""
    np.minimum(x, limit, out=x)
    np.maximum(x, -limit, out=x)
    return x


@dataclass
class Compensator:
    """A pre-trained RBF estimate of f0 with its online law.

    Attributes:
        network: the pre-trained network (never changed; :meth:`reset` restores it).
        settings: online gain and bounds.
        meta: what the weights were trained for (JSON-able).
    """

    network: RBFNetwork
    settings: CompensatorSettings = field(default_factory=CompensatorSettings)
    meta: dict = field(default_factory=dict)
    mass_offset: np.ndarray | None = None

    def __post_init__(self):
        if self.mass_offset is not None:
            self.mass_offset = np.array(self.mass_offset, float).reshape(3, 3)
            self.mass_offset.setflags(write=False)
        self.reset()

    @classmethod
    def empty(cls, settings: CompensatorSettings | None = None) -> "Compensator":
        """No neurons, a zero bias and Θ = 0: an online bias estimate only (to bootstrap data)."""
        net = RBFNetwork(np.zeros((0, 6)), np.zeros(0), np.zeros((1, 3)), np.zeros(6),
                         np.ones(6), bias=True)
        return cls(net, settings or CompensatorSettings(), {"empty": True})

    def configured(self, settings: CompensatorSettings) -> "Compensator":
        """A fresh copy with other settings (the pre-trained weights shared read-only)."""
        return Compensator(self.network, settings, dict(self.meta), self.mass_offset)

    def reset(self) -> None:
        """Restore the pre-trained weights (start of a run)."""
        self._online = self.network.copy()
        net = self._online
        self._inv_2b2 = 0.5 * np.exp(-2.0 * net.log_widths)
        self._neg_inv_2b2 = -self._inv_2b2
        # per-step buffers of :meth:`learn_and_predict` (two inputs: learn at x̄, predict at x)
        m = net.n_centres
        self._z = np.empty((2, net.centres.shape[1]))
        self._diff = np.empty((2, m, net.centres.shape[1]))
        self._h = np.ones((2, m + 1)) if net.bias else np.empty((2, m))
        self._dw = np.empty_like(net.weights)

    def _hidden(self, x: np.ndarray) -> np.ndarray:
        """h(x) (m [+1],) for one input: the network's ``hidden`` without its batch overhead."""
        net = self._online
        z = (x - net.input_offset) / net.input_scale
        diff = net.centres - z
        h = np.exp(-np.einsum("ij,ij->i", diff, diff) * self._inv_2b2)
        return np.append(h, 1.0) if net.bias else h

    @property
    def weights(self) -> np.ndarray:
        """The current (online-updated) weights."""
        return self._online.weights

    def predict(self, x: np.ndarray) -> np.ndarray:
        """f̂0 at x = [q; q̇] (6,) → (3,) [N·m], clipped to the output limit."""
        lim = self.settings.output_limit_nm
        return np.clip(self._hidden(x) @ self._online.weights, -lim, lim)

    def learn_and_predict(self, x_learn: np.ndarray, f0_meas: np.ndarray,
                          x_now: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`learn` at ``x_learn`` then :meth:`predict` at ``x_now``, sharing one evaluation
        of the hidden layer (into buffers allocated by :meth:`reset`). Returns (estimate at
        x_learn before the step, estimate at x_now)."""
        net = self._online
        z, diff, h = self._z, self._diff, self._h
        z[0], z[1] = x_learn, x_now
        z -= net.input_offset
        z /= net.input_scale
        np.subtract(net.centres, z[:, None, :], out=diff)
        m = net.n_centres
        d2 = np.einsum("kij,kij->ki", diff, diff)
        d2 *= self._neg_inv_2b2
        np.exp(d2, out=h[:, :m])
        before = self._step(h[0], f0_meas)
        lim = self.settings.output_limit_nm
        return before, _clip_in_place(h[1].dot(net.weights), lim)

    def _step(self, h: np.ndarray, f0_meas: np.ndarray) -> np.ndarray:
        w = self._online.weights
        raw = h.dot(w)
        gain = self.settings.online_gain
        if gain > 0.0:
            err = f0_meas - raw
            err *= gain / (_NLMS_EPS + h.dot(h))
            dw = self._dw if self._dw.shape == w.shape else np.empty_like(w)
            np.multiply(h[:, None], err[None, :], out=dw)
            w += dw
            lim_w = self.settings.weight_limit
            _clip_in_place(w, lim_w)
        lim = self.settings.output_limit_nm
        return _clip_in_place(raw, lim)

    def learn(self, x: np.ndarray, f0_meas: np.ndarray) -> np.ndarray:
        """One online step on a measured residual at x; returns the estimate at x before it."""
        return self._step(self._hidden(x), f0_meas)

    def save(self, path: str | Path, meta: dict | None = None) -> Path:
        """Write the pre-trained network and ``meta`` (default: ``self.meta``) to an npz file.

        Written atomically (:func:`ama_pin.core.io.save_npz_atomic`).
        """
        path = Path(path)
        meta = dict(self.meta if meta is None else meta)
        arrays = self.network.to_arrays("net_")
        arrays[META_MEMBER] = np.array(json.dumps(meta, sort_keys=True))
        arrays["mass_offset"] = (np.zeros((3, 3)) if self.mass_offset is None
                                 else np.asarray(self.mass_offset))
        save_npz_atomic(path, arrays, compressed=False)
        self.meta = meta
        return path

    @classmethod
    def load(cls, path: str | Path, expected_meta: dict | None = None,
             settings: CompensatorSettings | None = None) -> "Compensator":
        """Read weights; every key of ``expected_meta`` must match the file's metadata.

        The archive is parsed once per content and process (:func:`_read_weights`); every
        call returns a new compensator (its own metadata and online state) whose pre-trained
        arrays, shared, are read-only.

        Raises:
            WeightsMismatch: missing/corrupt file or metadata mismatch (run ``ama train-comp``).
        """
        path = Path(path)
        hint = "run `ama train-comp` to retrain the compensator"
        if not path.is_file():
            raise WeightsMismatch("compensator", f"no weights file {path}; {hint}", str(path))
        try:
            network, meta_json, theta = _read_weights(path.read_bytes())
        except (OSError, KeyError, ValueError, zipfile.BadZipFile) as exc:
            raise WeightsMismatch("compensator", f"unreadable weights ({exc}); {hint}",
                                  str(path)) from exc
        meta = json.loads(meta_json)
        for key, want in (expected_meta or {}).items():
            if meta.get(key) != want:
                raise WeightsMismatch(f"compensator.meta.{key}", f"weights were trained for "
                                      f"{meta.get(key)!r}, expected {want!r}; {hint}", str(path))
        return cls(dataclasses.replace(network, meta=dict(network.meta)),
                   settings or CompensatorSettings(), meta, theta if np.any(theta) else None)


@lru_cache(maxsize=16)
def _read_weights(content: bytes) -> tuple[RBFNetwork, str, np.ndarray]:
    """(network, metadata JSON, Θ) of a weights file's bytes, the arrays read-only. Memoised on
    the bytes themselves (a ~30 kB file read and compared in tens of µs, parsed in
    milliseconds): equal bytes are the same weights, whatever the file's name or time."""
    with np.load(io.BytesIO(content), allow_pickle=False) as data:
        network = RBFNetwork.from_arrays(data, "net_")
        meta_json = str(data[META_MEMBER])
        theta = np.array(data["mass_offset"], float)
    for arr in (network.centres, network.log_widths, network.weights, network.input_offset,
                network.input_scale, theta):
        arr.setflags(write=False)
    return network, meta_json, theta


@dataclass(frozen=True)
class TrainingSet:
    """States X (N, 6) [rad, rad/s], accelerations A (N, 3) [rad/s²], residuals F (N, 3) [N·m]."""

    x: np.ndarray
    ddq: np.ndarray
    f0: np.ndarray


DIFFERENCE_HALF_WIDTH_S = 0.03
"""Half-width of the central difference that gives the fit its q̈ [s] (3 steps at 100 Hz): in
time, not in steps, so that a faster control rate does not divide the span — and multiply the
velocity noise on q̈ — by its rate (at 500 Hz, 3 steps left ~5× the noise on q̈ in the
regressor, and the errors-in-variables bias turned Θ's sign: MPC + RBF lost the path)."""


POSITION_FIT_HALF_WIDTH_S = 0.1
"""Half-width of the local quadratic fit of the positions that gives the fit its q̇ and q̈ when
the velocity is the encoder's difference [s] (10 steps at 100 Hz): q̈ from a central difference
of Δq/T is a second difference of the positions, σ_q̈ = σ_q / (w T²) (0.77 rad/s² for
σ_q = 0.23 mrad, w = 3 steps), as large as the path's accelerations, and the errors-in-variables
bias of that regressor took Θ to ≈ 0 (the inertia error lost). A quadratic over ±10 steps has
σ_q̈ = σ_q √(720 / (N (N² − 1) (N² − 4))) · 2 / T² ≈ 0.06 rad/s² (N = 21)."""


def quadratic_fit_kernels(half_width: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The least-squares quadratic through 2w + 1 equally spaced samples i = −w … w (w =
    ``half_width``), at its centre, per unit period T = 1: (slope weights (2w+1,), curvature
    weights (2w+1,), torque weights (2w,)). q̇ = Σ s_i q_i / T, q̈ = Σ c_i q_i / T²; the torque
    weights ω_j (j = −w … w − 1, the period from sample j to j + 1) are those of the
    acceleration held over each period in that q̈ (q̈ = Σ ω_j a_j exactly for piecewise-constant
    accelerations; Σ ω_j = 1), so τ̄ = Σ ω_j τ_j is the torque that produced it."""
    i = np.arange(-half_width, half_width + 1, dtype=float)
    slope = i / np.sum(i * i)
    centred = i * i - np.mean(i * i)
    curvature = 2.0 * centred / np.sum(centred * centred)
    # a unit acceleration over period j moves sample i > j by (i − j − ½) (T = 1)
    periods = np.arange(-half_width, half_width, dtype=float)
    lever = np.clip(i[None, :] - periods[:, None] - 0.5, 0.0, None)
    return slope, curvature, lever @ curvature


def training_set(logs, nominal: Dynamics, dt_s: float | None = None,
                 window: int | None = None, positions_only: bool = False) -> TrainingSet:
    """Measured residuals f0 = M0 q̈ + n0 − τ of logged runs (measured q, q̇, torque sent).

    q̈_k = (q̇_{k+w} − q̇_{k−w}) / (2 w T) and τ̄_k = mean(τ_{k−w} … τ_{k+w−1}) (the torques held
    over that span), for k = w … N−1−w. With ``positions_only`` (a velocity that is the encoder's
    difference, which holds nothing the positions do not), q̇_k and q̈_k are the slope and
    curvature of the least-squares quadratic through q_{k−w} … q_{k+w} and τ̄_k the torques
    weighted as that q̈ weights the periods (:func:`quadratic_fit_kernels`; w from
    :data:`POSITION_FIT_HALF_WIDTH_S` unless ``window`` is given).

    A run whose controller fed the drone base's motion forward (``log.info["tau_base_ff_nm"]``,
    τ_b of :mod:`ama_pin.control.base_feedforward`, logged per step) learns online from u − τ_b,
    τ_b averaged over the period (:meth:`ama_pin.control.mpc.MPCController.step`); its residual
    here is taken the same way, τ_i − ½ (τ_b,i + τ_b,i+1) for the torque τ_i held over period i,
    so that the pre-trained network and the observer see the same f0 as online, not the base's
    torque a second time.

    Args:
        logs: :class:`ama_pin.records.run_log.RunLog` objects.
        nominal: the controller's model (defines f0).
        dt_s: control period [s] (default: from the logs' time stamps).
        window: w ≥ 1 (None: :data:`DIFFERENCE_HALF_WIDTH_S` at the control period, or
            :data:`POSITION_FIT_HALF_WIDTH_S` with ``positions_only``).
        positions_only: q̇ and q̈ from the positions alone (above).
    """
    if window is not None and window < 1:
        raise ConfigError("window", f"must be ≥ 1, got {window}")
    xs, accs, fs = [], [], []
    for log in logs:
        q, dq, tau = log.q_meas_rad, log.dq_meas_rad_s, log.tau_sent_nm
        if len(q) < 2:
            continue
        dt = dt_s or float(np.median(np.diff(log.t_s)))
        half = POSITION_FIT_HALF_WIDTH_S if positions_only else DIFFERENCE_HALF_WIDTH_S
        w = window or max(1, int(round(half / dt)))
        if len(q) <= 2 * w:
            continue
        tau = tau - _period_base_torque(getattr(log, "info", {}), len(tau))
        k = np.arange(w, len(q) - w)
        if positions_only:
            slope, curvature, weights = quadratic_fit_kernels(w)
            rows = k[:, None] + np.arange(-w, w + 1)[None, :]   # the samples of each fit
            q_win = q[rows]
            dq = np.zeros_like(q)
            dq[k] = np.einsum("i,kij->kj", slope, q_win) / dt
            ddq = np.einsum("i,kij->kj", curvature, q_win) / (dt * dt)
            tau_bar = np.einsum("i,kij->kj", weights, tau[rows[:, :-1]])
        else:
            ddq = (dq[k + w] - dq[k - w]) / (2 * w * dt)
            csum = np.vstack([np.zeros(3), np.cumsum(tau, axis=0)])
            tau_bar = (csum[k + w] - csum[k - w]) / (2 * w)
        f0 = np.array([nominal.inverse_dynamics(q[i], dq[i], a) for i, a in zip(k, ddq)]) - tau_bar
        xs.append(np.hstack([q[k], dq[k]]))
        accs.append(ddq)
        fs.append(f0)
    if not xs:
        raise ConfigError("logs", "no run long enough to train on (more than twice the "
                          "difference's half-width in steps)")
    return TrainingSet(np.vstack(xs), np.vstack(accs), np.vstack(fs))


def _period_base_torque(info: dict, n: int) -> np.ndarray | float:
    """½ (τ_b,i + τ_b,i+1) per period i (the last period: τ_b,N−1) of a run's logged base
    feed-forward, (n, 3) [N·m]; 0 for a run without one."""
    tau_b = info.get("tau_base_ff_nm") if info else None
    if tau_b is None:
        return 0.0
    tau_b = np.asarray(tau_b, float)
    if tau_b.shape != (n, 3):
        raise ConfigError("logs", f"tau_base_ff_nm has shape {tau_b.shape}, expected ({n}, 3)")
    return 0.5 * (tau_b + np.vstack([tau_b[1:], tau_b[-1:]]))


def fit_compensator(logs, reference_list, nominal: Dynamics, n_centres: int = 80,
                    width_factor: float = 1.5, ridge: float = 1e-3, fit_inertia: bool = True,
                    window: int | None = None, locality: tuple[float, float] = (0.05, 0.5),
                    settings: CompensatorSettings | None = None,
                    meta: dict | None = None, dt_s: float | None = None,
                    positions_only: bool = False) -> Compensator:
    """Pre-train the compensator on logged runs (paper: "(state, control) data from MPC runs").

    Args:
        logs: run logs (measured state and sent torque), from seeds other than the measured one.
        reference_list: the runs' :class:`JointReference` objects (their states are candidate
            centres too, so the network covers the reference where a run strayed); may be empty.
        nominal: the controller's model.
        n_centres: number of Gaussian neurons.
        width_factor: width b_j = factor × distance from centre j to its nearest neighbour
            (clipped to 0.5–2 × the median of those distances).
        ridge: Tikhonov weight of the least-squares fit (relative to mean(diag hᵀh)).
        fit_inertia: also fit Θ (the ΔM q̈ term); False leaves Θ = 0 (the paper's pure RBF).
        window: half-width of the central difference giving q̈ [steps] (None:
            :data:`DIFFERENCE_HALF_WIDTH_S` at the control period).
        locality: (σ_q [rad], σ_q̇ [rad/s]): with references, each sample is weighted by
            exp(−½ d²), d² = Σ (Δq/σ_q)² + Σ (Δq̇/σ_q̇)² to the nearest reference state, so the
            fit (Θ above all: the inertia error is local) is that of the region the controllers
            track in; samples of runs that strayed far count little.
        settings: online settings of the returned compensator.
        meta: metadata stored with the weights (add hashes of what they were trained for).
        dt_s: control period [s] (default: from the logs).
        positions_only: q̇ and q̈ from a quadratic fit of the positions (a differenced velocity
            sensor; :func:`training_set`).
    """
    data = training_set(logs, nominal, dt_s, window, positions_only)
    refs = [np.hstack([r.q_rad, r.dq_rad_s]) for r in reference_list]
    pool = np.vstack([data.x] + refs)
    lo, hi = pool.min(axis=0), pool.max(axis=0)
    offset = 0.5 * (lo + hi)
    scale = np.maximum(0.5 * (hi - lo), 1e-3) * 1.1
    z_data = (data.x - offset) / scale
    if refs:
        # half of the centres along the references (where the controllers will be), the rest
        # where the data went
        z_ref = (np.vstack(refs) - offset) / scale
        seed_centres = farthest_points(z_ref, min(n_centres // 2, len(z_ref)))
        centres = farthest_points(z_data, n_centres - len(seed_centres), seed_centres)
    else:
        centres = farthest_points(z_data, min(n_centres, len(z_data)))
    d2 = np.sum((centres[:, None, :] - centres[None, :, :]) ** 2, axis=2)
    np.fill_diagonal(d2, np.inf)
    nearest = np.sqrt(d2.min(axis=1))
    med = float(np.median(nearest))
    widths = width_factor * np.clip(nearest, 0.5 * med, 2.0 * med)
    net = RBFNetwork(centres, np.log(widths), np.zeros((len(centres) + 1, 3)), offset, scale,
                     bias=True)
    h = net.hidden(data.x)
    n_h = h.shape[1]
    feats = np.hstack([h, data.ddq]) if fit_inertia else h
    weight = (np.ones(len(data.x)) if not refs
              else sample_weights(data.x, np.vstack(refs), locality))
    gram = feats.T @ (weight[:, None] * feats)
    reg = np.zeros(len(gram))
    reg[:n_h] = ridge * np.trace(gram[:n_h, :n_h]) / n_h
    sol = np.linalg.solve(gram + np.diag(reg), feats.T @ (weight[:, None] * data.f0))
    net.weights = sol[:n_h]
    theta = None
    if fit_inertia:
        m0 = nominal.mass_matrix(np.mean(data.x[:, :3], axis=0))
        theta = project_mass_offset(sol[n_h:].T, m0)
    pred = h @ net.weights + (0.0 if theta is None else data.ddq @ theta.T)
    fit_rms = float(np.sqrt(np.average(np.mean((pred - data.f0) ** 2, axis=1), weights=weight)))
    info = {"n_samples": len(data.x), "effective_samples": float(weight.sum()),
            "n_centres": len(centres), "width_median": width_factor * med,
            "fit_rms_nm": fit_rms, "target_rms_nm": rms(data.f0),
            "mass_offset": None if theta is None else np.round(theta, 6).tolist()}
    return Compensator(net, settings or CompensatorSettings(), {**(meta or {}), "fit": info},
                       theta)


def sample_weights(x: np.ndarray, ref_states: np.ndarray, locality: tuple[float, float],
                   chunk: int = 2048) -> np.ndarray:
    """exp(−½ d²) with d the scaled distance of each state (N, 6) to the nearest reference state."""
    scale = np.array([locality[0]] * 3 + [locality[1]] * 3)
    r = ref_states / scale
    out = np.empty(len(x))
    for i in range(0, len(x), chunk):
        z = x[i:i + chunk] / scale
        d2 = (np.sum(z * z, axis=1)[:, None] - 2.0 * z @ r.T + np.sum(r * r, axis=1)[None, :])
        out[i:i + chunk] = np.exp(-0.5 * np.maximum(d2.min(axis=1), 0.0))
    return out


def project_mass_offset(theta: np.ndarray, m0: np.ndarray, lower: float = 0.5,
                        upper: float = 5.0) -> np.ndarray:
    """Θ symmetrised, the eigenvalues of M0^{-1/2} (M0 − Θ) M0^{-1/2} clipped to [lower, upper]."""
    theta = 0.5 * (theta + theta.T)
    evals, evecs = np.linalg.eigh(m0)
    root = evecs @ np.diag(np.sqrt(evals)) @ evecs.T
    root_inv = np.linalg.inv(root)
    rel = root_inv @ (m0 - theta) @ root_inv
    w, v = np.linalg.eigh(0.5 * (rel + rel.T))
    rel = v @ np.diag(np.clip(w, lower, upper)) @ v.T
    return m0 - root @ rel @ root


def farthest_points(z: np.ndarray, n: int, chosen: np.ndarray | None = None) -> np.ndarray:
    """Greedy farthest-point sampling of rows of z (deterministic).

    Args:
        z: candidates (N, d).
        n: number of rows to pick (≤ N).
        chosen: points already picked (k, d): the result is ``chosen`` followed by n new rows
            (without it, the first row is the one nearest the mean).

    Returns:
        (k + n, d) points.
    """
    picked = [] if chosen is None else list(chosen)
    if chosen is None or len(chosen) == 0:
        dist = np.full(len(z), np.inf)
    else:
        dist = np.min(np.sum((z[:, None, :] - chosen[None, :, :]) ** 2, axis=2), axis=1)
    for i in range(min(n, len(z))):
        nxt = int(np.argmin(np.sum((z - z.mean(axis=0)) ** 2, axis=1))) if not picked \
            else int(np.argmax(dist))
        picked.append(z[nxt].copy())
        dist = np.minimum(dist, np.sum((z - z[nxt]) ** 2, axis=1))
    return np.array(picked)

