"""The RBF compensator of the lumped uncertainty f0 (paper Eq. 24–29).

f̂0(x) = Ŵᵀ h(x), x = [q; q̇], a Gaussian RBF network (:class:`ama_pin.rbf.RBFNetwork`, with a
bias neuron). Sign convention: f0 = M0 q̈ + n0(q, q̇) − τ (see :mod:`ama_pin.control.estimation`).

- **Pre-training** (:func:`fit_compensator`): from logged MPC runs, the measured residual over
  each control period (finite-differenced q̇) at the mid-period state; centres by farthest-point
  sampling of the visited states (and of the references), widths from the centre spacing,
  weights by ridge regression (linear in the weights: one least-squares solve).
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

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ama_pin.control.estimation import measured_residual
from ama_pin.control.settings import CompensatorSettings
from ama_pin.errors import ConfigError, WeightsMismatch
from ama_pin.model.dynamics import Dynamics
from ama_pin.rbf import RBFNetwork

DATA_DIR = Path(__file__).resolve().parent.parent / "data"
_NLMS_EPS = 1e-6


def compensator_path(name: str) -> Path:
    """Where the shipped weights for ``name`` (e.g. a scenario name) live."""
    return DATA_DIR / f"compensator_{name}.npz"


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

    def __post_init__(self):
        self.reset()

    def configured(self, settings: CompensatorSettings) -> "Compensator":
        """A fresh copy with other settings (the pre-trained weights shared read-only)."""
        return Compensator(self.network, settings, dict(self.meta))

    def reset(self) -> None:
        """Restore the pre-trained weights (start of a run)."""
        self._online = self.network.copy()

    @property
    def weights(self) -> np.ndarray:
        """The current (online-updated) weights."""
        return self._online.weights

    def predict(self, x: np.ndarray) -> np.ndarray:
        """f̂0 at x = [q; q̇] (6,) → (3,) [N·m], clipped to the output limit."""
        lim = self.settings.output_limit_nm
        return np.clip(self._online.hidden(x)[0] @ self._online.weights, -lim, lim)

    def learn(self, x: np.ndarray, f0_meas: np.ndarray) -> np.ndarray:
        """One online step on a measured residual at x; returns the estimate at x before it."""
        h = self._online.hidden(x)[0]
        raw = h @ self._online.weights
        gain = self.settings.online_gain
        if gain > 0.0:
            err = np.asarray(f0_meas, float) - raw
            w = self._online.weights
            w += np.outer(h, err) * (gain / (_NLMS_EPS + h @ h))
            np.clip(w, -self.settings.weight_limit, self.settings.weight_limit, out=w)
        lim = self.settings.output_limit_nm
        return np.clip(raw, -lim, lim)

    def save(self, path: str | Path, meta: dict | None = None) -> Path:
        """Write the pre-trained network and ``meta`` (default: ``self.meta``) to an npz file.

        Written to a temporary file and renamed (atomic, like ``write_text_atomic`` for text).
        """
        path = Path(path)
        meta = dict(self.meta if meta is None else meta)
        arrays = self.network.to_arrays("net_")
        arrays["meta_json"] = np.array(json.dumps(meta, sort_keys=True))
        tmp = path.with_name(path.name + ".tmp.npz")
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(tmp, **arrays)
        tmp.replace(path)
        self.meta = meta
        return path

    @classmethod
    def load(cls, path: str | Path, expected_meta: dict | None = None,
             settings: CompensatorSettings | None = None) -> "Compensator":
        """Read weights; every key of ``expected_meta`` must match the file's metadata.

        Raises:
            WeightsMismatch: missing/corrupt file or metadata mismatch (run ``ama train-comp``).
        """
        path = Path(path)
        hint = "run `ama train-comp` to retrain the compensator"
        if not path.is_file():
            raise WeightsMismatch("compensator", f"no weights file {path}; {hint}", str(path))
        try:
            with np.load(path, allow_pickle=False) as data:
                network = RBFNetwork.from_arrays(data, "net_")
                meta = json.loads(str(data["meta_json"]))
        except (OSError, KeyError, ValueError) as exc:
            raise WeightsMismatch("compensator", f"unreadable weights ({exc}); {hint}",
                                  str(path)) from exc
        for key, want in (expected_meta or {}).items():
            if meta.get(key) != want:
                raise WeightsMismatch(f"compensator.meta.{key}", f"weights were trained for "
                                      f"{meta.get(key)!r}, expected {want!r}; {hint}", str(path))
        return cls(network, settings or CompensatorSettings(), meta)


@dataclass(frozen=True)
class TrainingSet:
    """Mid-period states X (N, 6) [rad, rad/s] and measured residuals F (N, 3) [N·m]."""

    x: np.ndarray
    f0: np.ndarray


def training_set(logs, nominal: Dynamics, dt_s: float | None = None) -> TrainingSet:
    """Measured residuals of logged runs (measured q, q̇ and the torque sent).

    Args:
        logs: :class:`ama_pin.loop.RunLog` objects (≥ 2 steps each).
        nominal: the controller's model (defines f0).
        dt_s: control period [s] (default: from the logs' time stamps).
    """
    xs, fs = [], []
    for log in logs:
        x = np.hstack([log.q_meas_rad, log.dq_meas_rad_s])
        dt = dt_s or float(np.median(np.diff(log.t_s)))
        for k in range(len(x) - 1):
            x_bar, f0 = measured_residual(nominal, x[k], x[k + 1], log.tau_sent_nm[k], dt)
            xs.append(x_bar)
            fs.append(f0)
    if not xs:
        raise ConfigError("logs", "no logged steps to train the compensator on")
    return TrainingSet(np.array(xs), np.array(fs))


def fit_compensator(logs, reference_list, nominal: Dynamics, n_centres: int = 80,
                    width_factor: float = 1.5, ridge: float = 1e-3,
                    settings: CompensatorSettings | None = None, meta: dict | None = None,
                    dt_s: float | None = None) -> Compensator:
    """Pre-train the compensator on logged runs (paper: "(state, control) data from MPC runs").

    Args:
        logs: run logs (measured state and sent torque), from seeds other than the measured one.
        reference_list: the runs' :class:`JointReference` objects (their states are candidate
            centres too, so the network covers the reference where a run strayed); may be empty.
        nominal: the controller's model.
        n_centres: number of Gaussian neurons.
        width_factor: width b = factor × mean distance from a centre to its nearest neighbour.
        ridge: Tikhonov weight of the least-squares fit (relative to mean(diag hᵀh)).
        settings: online settings of the returned compensator.
        meta: metadata stored with the weights (add hashes of what they were trained for).
        dt_s: control period [s] (default: from the logs).
    """
    data = training_set(logs, nominal, dt_s)
    refs = [np.hstack([r.q_rad, r.dq_rad_s]) for r in reference_list]
    pool = np.vstack([data.x] + refs)
    lo, hi = pool.min(axis=0), pool.max(axis=0)
    offset = 0.5 * (lo + hi)
    scale = np.maximum(0.5 * (hi - lo), 1e-3) * 1.1
    z = (pool - offset) / scale
    centres = farthest_points(z, min(n_centres, len(z)))
    d2 = np.sum((centres[:, None, :] - centres[None, :, :]) ** 2, axis=2)
    np.fill_diagonal(d2, np.inf)
    width = width_factor * float(np.mean(np.sqrt(d2.min(axis=1))))
    net = RBFNetwork(centres, np.full(len(centres), np.log(width)),
                     np.zeros((len(centres) + 1, 3)), offset, scale, bias=True)
    h = net.hidden(data.x)
    gram = h.T @ h
    reg = ridge * np.trace(gram) / len(gram)
    net.weights = np.linalg.solve(gram + reg * np.eye(len(gram)), h.T @ data.f0)
    rms = float(np.sqrt(np.mean((h @ net.weights - data.f0) ** 2)))
    info = {"n_samples": len(data.x), "n_centres": len(centres), "width": width,
            "fit_rms_nm": rms, "target_rms_nm": float(np.sqrt(np.mean(data.f0 ** 2)))}
    return Compensator(net, settings or CompensatorSettings(), {**(meta or {}), "fit": info})


def farthest_points(z: np.ndarray, n: int) -> np.ndarray:
    """n rows of z spread out by greedy farthest-point sampling (deterministic, from the mean)."""
    first = int(np.argmin(np.sum((z - z.mean(axis=0)) ** 2, axis=1)))
    chosen = [first]
    dist = np.sum((z - z[first]) ** 2, axis=1)
    for _ in range(n - 1):
        nxt = int(np.argmax(dist))
        chosen.append(nxt)
        dist = np.minimum(dist, np.sum((z - z[nxt]) ** 2, axis=1))
    return z[chosen].copy()

