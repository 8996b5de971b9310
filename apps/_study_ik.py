"""Study Q4: inverse kinematics when the real arm's lengths differ from the nominal geometry.

The planner knows the nominal lengths (a2, a3, d3, d4); the real arm has lengths off by a
relative error ε (each length × (1 + ε s_k), fixed seeded signs s_k = ±1). Three IK methods are
compared on targets the real arm can reach, by the position error of the real arm at the
returned joint angles, |FK_real(q) − p*|:

- the closed form of the nominal geometry (``solve_ik(..., method="analytic")``);
- the RBF IK module of the branch, trained on the nominal geometry (H2's ``RBFIK``);
- the same module after online updates: a stream of measured pairs (p_meas, q) taken while the
  arm moves in the task region (p_meas = FK_real(q) + measurement noise), each one a normalised
  LMS step on the module's output weights (the RBF IK is data-driven, so it can learn the real
  arm; the closed form cannot).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ama_pin.model.kinematics import Geometry, branch_of, wrist_position_closed_form
from ama_pin.planning.ik import solve_ik
from ama_pin.planning.ik_features import features, to_offsets
from ama_pin.planning.ik_rbf import RBFIK
from ama_pin.planning.workspace import singular_clearance_m


@dataclass(frozen=True)
class IKStudySettings:
    """Settings of Q4.

    Attributes:
        errors_rel: relative length errors ε to test.
        n_online: measured pairs streamed into the online update.
        online_gain: NLMS step γ (0 < γ < 2).
        noise_m: σ of the wrist-position measurement [m].
        joint_spread_rad: task region = reference configurations ± this (uniform, per joint).
        n_test: held-out targets in the task region (besides the reference path's points).
        clearance_m: targets and measurements at least this far from singular surfaces [m].
        seed: signs of the length errors, samples, noise.
    """

    errors_rel: tuple[float, ...] = (0.0, 0.005, 0.01, 0.02, 0.03, 0.05)
    n_online: int = 3000
    online_gain: float = 0.2
    noise_m: float = 5e-4
    joint_spread_rad: float = 0.2
    n_test: int = 500
    clearance_m: float = 0.02
    seed: int = 11


def perturbed_geometry(geom: Geometry, error_rel: float, signs: np.ndarray) -> Geometry:
    """The real arm: every length × (1 + error_rel · sign)."""
    return Geometry(*(v * (1 + error_rel * s) for v, s in
                      zip((geom.a2, geom.a3, geom.d3, geom.d4), signs)))


def task_configurations(real: Geometry, q_ref: np.ndarray, branch: str, n: int, spread_rad: float,
                        clearance_m: float, rng: np.random.Generator) -> np.ndarray:
    """n configurations near the reference (± spread), on ``branch`` of the real arm, clear of
    its singular surfaces."""
    out, have = [], 0
    while have < n:
        q = q_ref[rng.integers(0, len(q_ref), 2 * n)] + rng.uniform(-spread_rad, spread_rad, (2 * n, 3))
        p = wrist_position_closed_form(real, q)
        ok = (np.asarray(branch_of(real, q)) == branch) & (singular_clearance_m(real, p) >= clearance_m)
        out.append(q[ok])
        have += int(ok.sum())
    return np.concatenate(out)[:n]


def online_update(ik: RBFIK, branch: str, p_meas: np.ndarray, q: np.ndarray, gain: float,
                  curve_every: int = 0, evaluate=None) -> tuple[RBFIK, list[tuple[int, float]]]:
    """Stream (p_meas, q) pairs into NLMS steps on the branch module's output weights.

    W ← W + γ hᵀ (y − h W) / (hᵀ h + δ), y = the module's output encoding of q at p_meas.

    Returns:
        (a new RBFIK with the updated module — ``ik`` is not changed, learning curve
        [(n_updates, evaluate(ik_now))] every ``curve_every`` updates).
    """
    net = ik.modules[branch].copy()
    new = dataclasses.replace(ik, modules={**ik.modules, branch: net})
    x = features(p_meas, ik.input_kind)
    y = to_offsets(q, p_meas, ik.centres_rad[branch], ik.input_kind)
    curve = [(0, evaluate(new))] if evaluate and curve_every else []
    for k in range(len(x)):
        h = net.hidden(x[k:k + 1])
        err = y[k:k + 1] - h @ net.weights
        net.weights = net.weights + gain * h.T @ err / (float(np.sum(h * h)) + 1e-9)
        if evaluate and curve_every and (k + 1) % curve_every == 0:
            curve.append((k + 1, evaluate(new)))
    return new, curve


def position_errors(real: Geometry, q: np.ndarray, p_target: np.ndarray) -> dict:
    """RMS and max of |FK_real(q) − p*| [m]."""
    err = np.linalg.norm(wrist_position_closed_form(real, q) - p_target, axis=1)
    return {"rms_m": float(np.sqrt(np.mean(err**2))), "max_m": float(np.max(err))}


def run_q4(nominal: Geometry, ik: RBFIK, reference, settings: IKStudySettings) -> dict:
    """Q4 over the error levels; returns rows (one per ε and method) and learning curves."""
    rng = np.random.default_rng(settings.seed)
    signs = rng.choice([-1.0, 1.0], 4)
    branch = reference.branch
    rows, curves = [], {}
    for eps in settings.errors_rel:
        real = perturbed_geometry(nominal, eps, signs)
        q_test = task_configurations(real, reference.q_rad, branch, settings.n_test,
                                     settings.joint_spread_rad, settings.clearance_m, rng)
        path_q = reference.q_rad[np.asarray(branch_of(real, reference.q_rad)) == branch]
        targets = wrist_position_closed_form(real, np.concatenate([path_q, q_test]))
        q_meas = task_configurations(real, reference.q_rad, branch, settings.n_online,
                                     settings.joint_spread_rad, settings.clearance_m, rng)
        p_meas = wrist_position_closed_form(real, q_meas) + rng.normal(0, settings.noise_m,
                                                                        q_meas.shape)

        def evaluate(model: RBFIK) -> float:
            return position_errors(real, model.predict(targets, branch), targets)["rms_m"]

        updated, curve = online_update(ik, branch, p_meas, q_meas, settings.online_gain,
                                       max(1, settings.n_online // 20), evaluate)
        curves[eps] = curve
        methods = {
            "closed form (nominal geometry)": solve_ik(nominal, targets, branch, "analytic"),
            "RBF IK (trained on nominal)": ik.predict(targets, branch),
            f"RBF IK + {settings.n_online} online updates": updated.predict(targets, branch),
        }
        for method, q in methods.items():
            rows.append({"error_rel": eps, "method": method, "n_targets": len(targets),
                         **position_errors(real, q, targets)})
    return {"rows": rows, "curves": {str(k): v for k, v in curves.items()},
            "signs": signs.tolist(), "branch": branch, "settings": dataclasses.asdict(settings)}


FLOOR_MM = 1e-4  # plot floor: the closed form is exact (~1e-13 mm) at ε = 0


def plot_q4(result: dict, path_errors, path_curve) -> None:
    """Position error vs geometric error per method; learning curves of the online update."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.8), constrained_layout=True)
    for method in dict.fromkeys(r["method"] for r in result["rows"]):
        rows = [r for r in result["rows"] if r["method"] == method]
        ax.plot([100 * r["error_rel"] for r in rows],
                [max(1e3 * r["rms_m"], FLOOR_MM) for r in rows], "o-", label=method)
    ax.set_xlabel("relative length error ε [%]")
    ax.set_ylabel(f"RMS position error [mm]\n(< {FLOOR_MM * 1e3:g} µm drawn at {FLOOR_MM * 1e3:g} µm)")
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.savefig(path_errors, dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6.4, 3.8), constrained_layout=True)
    for eps, curve in result["curves"].items():
        if curve:
            n, e = zip(*curve)
            ax.plot(n, 1e3 * np.array(e), label=f"ε = {100 * float(eps):.1f} %")
    ax.set_xlabel("online updates (measured pairs)")
    ax.set_ylabel("RMS position error [mm]")
    ax.set_yscale("log")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.savefig(path_curve, dpi=110)
    plt.close(fig)
