"""The Gaussian RBF network both layers use (paper Eq. 12–13).

h_j(x) = exp(−‖x − c_j‖² / (2 b_j²)),   f(x) = Wᵀ h(x) (+ bias, optional).

Inputs are scaled by a fixed affine map (``input_offset``, ``input_scale``) before the distance,
so centres and widths live in normalised units. This module holds the network and its exact
gradients; training procedures live with their users (``ama_pin.planning.ik.training`` for the IK
modules, ``ama_pin.control.compensator`` for the online compensator).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


_EXP_FLOOR = -700.0


@dataclass
class RBFNetwork:
    """A Gaussian RBF network with a linear output layer.

    Attributes:
        centres: (m, d) centres c_j in normalised input units.
        log_widths: (m,) log b_j (widths kept positive by construction).
        weights: (m, n_out) output weights W (plus one bias row if ``bias``).
        input_offset: (d,) subtracted from raw inputs.
        input_scale: (d,) raw inputs are divided by it after the offset.
        bias: whether the last row of ``weights`` multiplies a constant 1.
    """

    centres: np.ndarray
    log_widths: np.ndarray
    weights: np.ndarray
    input_offset: np.ndarray
    input_scale: np.ndarray
    bias: bool = False
    meta: dict = field(default_factory=dict)

    @property
    def n_centres(self) -> int:
        """Number of hidden neurons m."""
        return self.centres.shape[0]

    def normalise(self, x: np.ndarray) -> np.ndarray:
        """Raw inputs (..., d) → normalised inputs."""
        return (np.asarray(x, float) - self.input_offset) / self.input_scale

    def hidden(self, x: np.ndarray, normalised: bool = False) -> np.ndarray:
        """Hidden-layer outputs h (N, m) (+ a column of ones with ``bias``) for inputs (N, d)."""
        z = np.atleast_2d(x if normalised else self.normalise(x))
        m = self.n_centres
        # one (N, m [+1]) buffer, every pass in place: fresh N × m temporaries cost more than the
        # arithmetic (page faults)
        out = np.empty((z.shape[0], m + 1 if self.bias else m))
        arg = out[:, :m]
        np.matmul(z, -2.0 * self.centres.T, out=arg)
        arg += np.sum(z * z, axis=1)[:, None]
        arg += np.sum(self.centres * self.centres, axis=1)[None, :]
        np.maximum(arg, 0.0, out=arg)
        arg *= (-0.5 * np.exp(-2.0 * self.log_widths))[None, :]
        # exponents below −700 give h < 1e-304 either way; clipping them avoids libm's slow
        # underflow path (40× slower than a normal exp on this machine)
        np.maximum(arg, _EXP_FLOOR, out=arg)
        np.exp(arg, out=arg)
        if self.bias:
            out[:, m] = 1.0
        return out

    def predict(self, x: np.ndarray) -> np.ndarray:
        """Network output (N, n_out) for raw inputs (N, d); a single input (d,) gives (n_out,)."""
        x = np.asarray(x, float)
        out = self.hidden(x) @ self.weights
        return out[0] if x.ndim == 1 else out

    def predict_batched(self, x: np.ndarray, chunk: int = 256, dtype=np.float64) -> np.ndarray:
        """:meth:`predict` for large batches (N, d) → (N, n_out), in cache-sized chunks.

        Same numbers as :meth:`predict` (to rounding) in float64; the distance, exponent and product
        run in place on two reused (chunk, m) buffers instead of allocating N × m arrays.
        ``dtype=np.float32`` halves the memory traffic for a guess that is refined afterwards
        (its error is ~1e-7 relative to Σ|w h|, i.e. larger than float64's by ~1e9).
        """
        z = np.atleast_2d(self.normalise(x)).astype(dtype)
        m = self.n_centres
        neg_a = (-0.5 * np.exp(-2.0 * self.log_widths)).astype(dtype)
        centres = self.centres.astype(dtype)
        w, out = self.weights[:m].astype(dtype), np.empty((z.shape[0], self.weights.shape[1]), dtype)
        buf, tmp = np.empty((chunk, m), dtype), np.empty((chunk, m), dtype)
        for start in range(0, z.shape[0], chunk):
            zc = z[start:start + chunk]
            b, t = buf[: len(zc)], tmp[: len(zc)]
            np.subtract(zc[:, :1], centres[:, 0], out=b)
            np.multiply(b, b, out=b)
            for k in range(1, z.shape[1]):
                np.subtract(zc[:, k:k + 1], centres[:, k], out=t)
                np.multiply(t, t, out=t)
                b += t
            b *= neg_a
            np.maximum(b, _EXP_FLOOR, out=b)
            np.exp(b, out=b)
            np.matmul(b, w, out=out[start:start + len(zc)])
        if self.bias:
            out += self.weights[m].astype(dtype)
        return out.astype(np.float64)

    def gradients(self, x: np.ndarray, residual: np.ndarray,
                  h: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Gradients of E = ½ Σ‖y − f(x)‖² / N w.r.t. (weights, centres, log_widths).

        Args:
            x: raw inputs (N, d).
            residual: y − f(x) (N, n_out).
            h: ``hidden(x)`` if the caller has it already (saves recomputing it).

        Returns:
            (dE/dW, dE/dc, dE/dlog b), shaped like the attributes.
        """
        z = np.atleast_2d(self.normalise(x))
        h_full = self.hidden(z, normalised=True) if h is None else h
        n = z.shape[0]
        g_w = -(h_full.T @ residual) / n
        w = self.weights[: self.n_centres]
        h = h_full[:, : self.n_centres]
        # dE/dh_j = −Σ_k r_k W_jk ; dh_j/dc_j = h_j (z − c_j)/b_j² ; dh_j/dlog b_j = h_j ‖z − c_j‖²/b_j²
        s = residual @ w.T                                 # (N, m), in place from here on
        s *= h
        s *= -1.0 / n
        inv_b2 = np.exp(-2.0 * self.log_widths)
        g_c = (s.T @ z - s.sum(axis=0)[:, None] * self.centres) * inv_b2[:, None]
        sq = z @ (-2.0 * self.centres.T)
        sq += np.sum(z * z, axis=1)[:, None]
        sq += np.sum(self.centres * self.centres, axis=1)[None, :]
        np.maximum(sq, 0.0, out=sq)
        g_lb = np.einsum("ij,ij->j", s, sq) * inv_b2
        return g_w, g_c, g_lb

    def copy(self) -> "RBFNetwork":
        """A deep copy."""
        return RBFNetwork(self.centres.copy(), self.log_widths.copy(), self.weights.copy(),
                          self.input_offset.copy(), self.input_scale.copy(), self.bias,
                          dict(self.meta))

    def to_arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        """The parameters as named arrays (for ``np.savez``)."""
        return {f"{prefix}centres": self.centres, f"{prefix}log_widths": self.log_widths,
                f"{prefix}weights": self.weights, f"{prefix}input_offset": self.input_offset,
                f"{prefix}input_scale": self.input_scale, f"{prefix}bias": np.array(self.bias)}

    @classmethod
    def from_arrays(cls, arrays, prefix: str = "") -> "RBFNetwork":
        """Inverse of :meth:`to_arrays`."""
        return cls(np.array(arrays[f"{prefix}centres"]), np.array(arrays[f"{prefix}log_widths"]),
                   np.array(arrays[f"{prefix}weights"]), np.array(arrays[f"{prefix}input_offset"]),
                   np.array(arrays[f"{prefix}input_scale"]), bool(arrays[f"{prefix}bias"]))


def grid_centres(lower: np.ndarray, upper: np.ndarray, per_axis: int | list[int]) -> np.ndarray:
    """Centres on a regular grid over the box [lower, upper] (normalised units), (Π n_i, d)."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    counts = [per_axis] * len(lower) if isinstance(per_axis, int) else list(per_axis)
    axes = [np.linspace(lo, hi, n) for lo, hi, n in zip(lower, upper, counts)]
    return np.stack([g.ravel() for g in np.meshgrid(*axes, indexing="ij")], axis=1)
