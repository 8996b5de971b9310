"""Study Q4: inverse kinematics when the real arm's geometry differs from the nominal one.

The planner knows the nominal geometry; the real arm differs by the documented
:class:`~ama_pin.planning.ik.online.GeometricPerturbation` (link-length errors and joint-zero
offsets), scaled by a factor s (s = 1: the documented default, ±2 mm on every length and
±0.5° on every joint zero). Three IK methods are compared on targets the real arm reaches, by
the real arm's position error at the returned encoder angles, |FK_real(q̂) − p*|:

- the closed form of the nominal geometry (``solve_ik(..., method="analytic")``);
- the RBF IK module of the branch, trained on the nominal geometry (the shipped ``RBFIK``);
- the same module after online updates: the upper layer's :class:`~ama_pin.planning.ik.online.OnlineRLS`
  fed with measured pairs (encoder q, p_meas = FK_real(q) + sensor noise) taken while the arm
  moves in the task region (the RBF IK is data-driven and can learn the real arm; the closed
  form of the nominal geometry cannot).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ama_pin.model.kinematics import Geometry, branch_of, wrist_position_closed_form
from ama_pin.planning.ik.solve import solve_ik
from ama_pin.planning.ik.features import features
from ama_pin.planning.ik.online import GeometricPerturbation, OnlineRLS
from ama_pin.planning.ik.rbf_ik import RBFIK
from ama_pin.planning.workspace import singular_clearance_m


@dataclass(frozen=True)
class IKStudySettings:
    """Settings of Q4.

    Attributes:
        error_scales: factors s on the default geometric perturbation.
        n_online: measured pairs fed to the online update.
        block: pairs per RLS update.
        noise_m: σ of the wrist-position measurement, per axis [m].
        joint_spread_rad: task region = reference configurations ± this (uniform, per joint).
        n_test: held-out targets in the task region (besides the reference path's points).
        clearance_m: configurations at least this far from singular surfaces [m].
        seed: samples and noise.
    """

    error_scales: tuple[float, ...] = (0.0, 0.25, 0.5, 1.0, 2.0, 4.0)
    n_online: int = 2000
    block: int = 50
    noise_m: float = 5e-4
    joint_spread_rad: float = 0.2
    n_test: int = 500
    clearance_m: float = 0.02
    seed: int = 11


def scaled_perturbation(scale: float) -> GeometricPerturbation:
    """the default perturbation × ``scale`` (lengths and joint offsets)."""
    base = GeometricPerturbation()
    return GeometricPerturbation(base.d_a2_m * scale, base.d_a3_m * scale, base.d_d3_m * scale,
                                 base.d_d4_m * scale,
                                 tuple(v * scale for v in base.joint_offset_rad))


def task_configurations(geom: Geometry, q_ref: np.ndarray, branch: str, n: int, spread_rad: float,
                        clearance_m: float, rng: np.random.Generator) -> np.ndarray:
    """n encoder configurations near the reference (± spread) on ``branch``, clear of the
    singular surfaces of ``geom``."""
    out, have = [], 0
    while have < n:
        q = q_ref[rng.integers(0, len(q_ref), 2 * n)] + rng.uniform(-spread_rad, spread_rad, (2 * n, 3))
        p = wrist_position_closed_form(geom, q)
        ok = (np.asarray(branch_of(geom, q)) == branch) & (singular_clearance_m(geom, p) >= clearance_m)
        out.append(q[ok])
        have += int(ok.sum())
    return np.concatenate(out)[:n]


def branch_inputs(geom: Geometry, ik: RBFIK, branch: str, n: int, clearance_m: float,
                  rng: np.random.Generator) -> np.ndarray:
    """Module inputs over the whole branch region (the RLS prior's domain, as in the upper-layer demo)."""
    from ama_pin.planning.singular import branch_region_samples

    q = branch_region_samples(geom, branch, 4 * n, rng)
    p = wrist_position_closed_form(geom, q)
    return features(p[singular_clearance_m(geom, p) >= clearance_m][:n], ik.input_kind)


def position_errors(nominal: Geometry, pert: GeometricPerturbation, q: np.ndarray,
                    p_target: np.ndarray) -> dict:
    """RMS and max of |FK_real(q) − p*| [m]."""
    err = np.linalg.norm(pert.real_fk(nominal, q) - p_target, axis=1)
    return {"rms_m": float(np.sqrt(np.mean(err**2))), "max_m": float(np.max(err))}


def run_q4(nominal: Geometry, ik: RBFIK, reference, settings: IKStudySettings) -> dict:
    """Q4 over the error scales; returns rows (one per scale and method) and learning curves."""
    rng = np.random.default_rng(settings.seed)
    branch = reference.branch
    rows, curves = [], {}
    for scale in settings.error_scales:
        pert = scaled_perturbation(scale)

        def sample(n):
            return task_configurations(nominal, reference.q_rad, branch, n,
                                       settings.joint_spread_rad, settings.clearance_m, rng)

        q_test = np.concatenate([reference.q_rad, sample(settings.n_test)])
        targets = pert.real_fk(nominal, q_test)
        q_meas = sample(settings.n_online)
        p_meas = pert.real_fk(nominal, q_meas) + rng.normal(0, settings.noise_m, q_meas.shape)
        ref_inputs = branch_inputs(nominal, ik, branch, 3000, settings.clearance_m, rng)
        rls = OnlineRLS(ik.modules[branch], ik.centres_rad[branch], ik.input_kind, ref_inputs)
        curve = [(0, position_errors(nominal, pert, rls.predict(targets), targets)["rms_m"])]
        for start in range(0, settings.n_online, settings.block):
            rls.update(q_meas[start:start + settings.block], p_meas[start:start + settings.block])
            curve.append((rls.n_observed,
                          position_errors(nominal, pert, rls.predict(targets), targets)["rms_m"]))
        curves[scale] = curve
        methods = {
            "closed form (nominal geometry)": solve_ik(nominal, targets, branch, "analytic"),
            "RBF IK (trained on nominal)": ik.predict(targets, branch),
            f"RBF IK + online RLS ({rls.n_observed} pairs)": rls.predict(targets),
        }
        for method, q in methods.items():
            rows.append({"error_scale": scale, "d_length_mm": 1e3 * abs(pert.d_a2_m),
                         "d_joint_deg": float(np.degrees(abs(pert.joint_offset_rad[0]))),
                         "method": method, "n_targets": len(targets),
                         **position_errors(nominal, pert, q, targets)})
    return {"rows": rows, "curves": {str(k): v for k, v in curves.items()}, "branch": branch,
            "settings": dataclasses.asdict(settings)}


FLOOR_MM = 1e-4  # plot floor: the closed form is exact (~1e-13 mm) at ε = 0


def plot_q4(result: dict, path_errors, path_curve) -> None:
    """Position error vs geometric error per method; learning curves of the online update."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.8), constrained_layout=True)
    for method in dict.fromkeys(r["method"] for r in result["rows"]):
        rows = [r for r in result["rows"] if r["method"] == method]
        ax.plot([r["error_scale"] for r in rows],
                [max(1e3 * r["rms_m"], FLOOR_MM) for r in rows], "o-", label=method)
    ax.set_xlabel("geometric error s (× 2 mm on each length, × 0.5° on each joint zero)")
    ax.set_ylabel(f"RMS position error [mm]\n(< {FLOOR_MM * 1e3:g} µm drawn at {FLOOR_MM * 1e3:g} µm)")
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.savefig(path_errors, dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6.4, 3.8), constrained_layout=True)
    for scale, curve in result["curves"].items():
        if curve and float(scale) > 0:
            n, e = zip(*curve)
            ax.plot(n, 1e3 * np.array(e), label=f"s = {float(scale):g}")
    ax.set_xlabel("online updates (measured pairs)")
    ax.set_ylabel("RMS position error [mm]")
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.savefig(path_curve, dpi=110)
    plt.close(fig)
