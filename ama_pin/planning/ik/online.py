"""Online update of an RBF IK module from observed (q, p) pairs, and why it is worth having.

The paper's data-driven online precision enhancement: the module's output weights adapt by
recursive least squares (RLS) to pairs (q measured by the encoders, p measured by an external
sensor) of the *real* arm, whose geometry differs from the nominal one. Centres and widths stay
fixed, so each update is linear and cheap (a block RLS step, Woodbury identity).

:func:`geometric_error_demo` makes the case: on an arm with a documented fixed perturbation of
the link lengths (±2 mm) and joint offsets (±0.5°), the closed-form IK of the *nominal*
geometry misses the target by millimetres, while the RBF module, after at most 2,000 observed
pairs, misses it by a small fraction of that. The learned module is evaluated on its own (a
refinement on the nominal FK would pull it back to the nominal geometry).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from ama_pin.core.rbf import RBFNetwork
from ama_pin.core.rms import rms
from ama_pin.model.kinematics import Geometry, wrist_position_closed_form
from ama_pin.planning.ik.analytic import analytic_ik_branch
from ama_pin.planning.ik.features import features, from_offsets, to_offsets
from ama_pin.planning.singular import branch_region_samples
from ama_pin.planning.workspace import singular_clearance_m


@dataclass(frozen=True)
class GeometricPerturbation:
    """The "real" arm of the demonstration: nominal lengths + deltas, joint zero offsets.

    The real wrist centre at encoder reading q is FK_real(q + offset). Defaults: each length
    off by 2 mm (signs alternating), each joint zero off by 0.5° (signs alternating).

    Attributes:
        d_a2_m, d_a3_m, d_d3_m, d_d4_m: length errors [m].
        joint_offset_rad: (3,) encoder zero errors [rad].
    """

    d_a2_m: float = 0.002
    d_a3_m: float = -0.002
    d_d3_m: float = 0.002
    d_d4_m: float = -0.002
    joint_offset_rad: tuple[float, float, float] = (np.deg2rad(0.5), np.deg2rad(-0.5),
                                                     np.deg2rad(0.5))

    def real_geometry(self, nominal: Geometry) -> Geometry:
        """The perturbed lengths."""
        return Geometry(nominal.a2 + self.d_a2_m, nominal.a3 + self.d_a3_m,
                        nominal.d3 + self.d_d3_m, nominal.d4 + self.d_d4_m)

    def real_fk(self, nominal: Geometry, q_rad: np.ndarray) -> np.ndarray:
        """Wrist centre (N, 3) [m] of the real arm at encoder readings q (N, 3)."""
        return wrist_position_closed_form(self.real_geometry(nominal),
                                          np.atleast_2d(q_rad) + np.array(self.joint_offset_rad))


class OnlineRLS:
    """Block recursive least squares on the output weights of one RBF module.

    The current weights act as a prior worth ``prior_pseudo_samples`` observations spread like
    the given reference inputs: P₀ = (s·HᵀH/N + ε·I)⁻¹ with s = prior_pseudo_samples.

    Args:
        network: the module (copied; the original is not changed).
        centre_rad: its output centre (3,); ``input_kind``: "rhoz" or "xyz".
        reference_inputs: inputs (N, d) that describe the domain (e.g. the training inputs).
        prior_pseudo_samples: strength of the prior.
        forgetting: λ ≤ 1 per block (1 = no forgetting).
    """

    def __init__(self, network: RBFNetwork, centre_rad: np.ndarray, input_kind: str,
                 reference_inputs: np.ndarray, prior_pseudo_samples: float = 50.0,
                 forgetting: float = 1.0):
        self.network = network.copy()
        self.centre_rad = np.asarray(centre_rad, dtype=float)
        self.input_kind = input_kind
        self.forgetting = forgetting
        h = self.network.hidden(reference_inputs)
        gram = prior_pseudo_samples * (h.T @ h) / len(h)
        gram[np.diag_indices_from(gram)] += 1e-9 * np.mean(np.diag(gram)) + 1e-12
        self.p = np.linalg.inv(gram)
        self.p = 0.5 * (self.p + self.p.T)
        self.n_observed = 0

    def update(self, q_rad: np.ndarray, p_m: np.ndarray) -> None:
        """Absorb observed pairs (encoder angles q (k, 3) [rad], measured wrist p (k, 3) [m])."""
        q, p = np.atleast_2d(q_rad), np.atleast_2d(p_m)
        h = self.network.hidden(features(p, self.input_kind))
        y = to_offsets(q, p, self.centre_rad, self.input_kind)
        w = self.network.weights
        ph = self.p @ h.T
        s = self.forgetting * np.eye(len(h)) + h @ ph
        gain = np.linalg.solve(s, ph.T).T                  # P Hᵀ S⁻¹
        self.network.weights = w + gain @ (y - h @ w)
        self.p = (self.p - gain @ ph.T) / self.forgetting
        self.p = 0.5 * (self.p + self.p.T)
        self.n_observed += len(h)

    def predict(self, p_m: np.ndarray) -> np.ndarray:
        """Joint angles (N, 3) [rad] of the updated module."""
        p = np.atleast_2d(p_m)
        return from_offsets(self.network.predict(features(p, self.input_kind)), p, self.centre_rad,
                            self.input_kind)


def geometric_error_demo(ik, geom: Geometry, branch: str = "RD", n_pairs: int = 2000,
                         n_eval: int = 2000, block: int = 50, clearance_m: float = 0.03,
                         perturbation: GeometricPerturbation = GeometricPerturbation(),
                         seed: int = 0) -> dict:
    """Position error on the real arm: nominal closed form vs the RBF module before/after RLS.

    Observed pairs: encoder readings q uniform over the branch region (wrist at least
    ``clearance_m`` from the nominal singular surfaces) and the real wrist FK_real(q + offset).
    Evaluation targets: the real wrist at fresh such configurations; the error of an IK answer
    q̂ is |FK_real(q̂ + offset) − p*|.

    Returns:
        A JSON-able dict of medians / RMS [m], the error after each block, and the perturbation.
    """
    rng = np.random.default_rng(seed)

    def configurations(n):
        q = branch_region_samples(geom, branch, 4 * n, rng)
        ok = singular_clearance_m(geom, wrist_position_closed_form(geom, q)) >= clearance_m
        return q[ok][:n]

    q_obs, q_eval = configurations(n_pairs), configurations(n_eval)
    p_obs, p_eval = perturbation.real_fk(geom, q_obs), perturbation.real_fk(geom, q_eval)

    def err(q_hat):
        return np.linalg.norm(perturbation.real_fk(geom, q_hat) - p_eval, axis=1)

    net = ik.modules[branch]
    ref_inputs = features(wrist_position_closed_form(geom, configurations(3000)), ik.input_kind)
    rls = OnlineRLS(net, ik.centres_rad[branch], ik.input_kind, ref_inputs)
    e_cf = err(analytic_ik_branch(geom, p_eval, branch))
    e_before = err(rls.predict(p_eval))
    curve = []
    for start in range(0, n_pairs, block):
        rls.update(q_obs[start:start + block], p_obs[start:start + block])
        curve.append((rls.n_observed, float(np.median(err(rls.predict(p_eval))))))
    e_after = err(rls.predict(p_eval))
    return {"branch": branch, "n_pairs": rls.n_observed, "n_eval": len(p_eval),
            "perturbation": {k: (list(v) if isinstance(v, tuple) else v)
                             for k, v in asdict(perturbation).items()},
            "closed_form_nominal_median_m": float(np.median(e_cf)),
            "closed_form_nominal_rms_m": rms(e_cf),
            "rbf_before_update_median_m": float(np.median(e_before)),
            "rbf_after_update_median_m": float(np.median(e_after)),
            "rbf_after_update_rms_m": rms(e_after),
            "improvement_median_ratio": float(np.median(e_cf) / np.median(e_after)),
            "improvement_rms_ratio": rms(e_cf) / rms(e_after),
            "median_error_after_pairs_m": curve}
