"""Study Q1: how wrong is the paper's nominal model (Eq. 8) against Pinocchio's RNEA?

The error of the nominal inverse dynamics, e = τ_nominal − τ_full, is split with Pinocchio into
the terms the nominal model gets wrong (they sum exactly to −e):

    τ_full − τ_nominal = (diag M − M0) q̈        inertia, diagonal
                       + (M − diag M) q̈         inertia coupling (off-diagonal)
                       + (C q̇ + G − G)          Coriolis / centrifugal (nonLinearEffects − gravity)
                       + (G − G0)               gravity

M from CRBA, C q̇ + G from nonLinearEffects, G from computeGeneralizedGravity (FullDynamics).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ama_pin.core.rms import rms as core_rms
from ama_pin.model.dynamics import Dynamics

TERMS = ("inertia_diagonal", "inertia_coupling", "coriolis_centrifugal", "gravity")


@dataclass(frozen=True)
class MotionCondition:
    """A joint motion at which the model error is evaluated (q̇, q̈ equal in every grid cell).

    Attributes:
        name: label ("rest", "moving").
        dq_rad_s: joint velocities (3,) [rad/s].
        ddq_rad_s2: joint accelerations (3,) [rad/s²].
    """

    name: str
    dq_rad_s: tuple[float, float, float]
    ddq_rad_s2: tuple[float, float, float]


def error_terms(full: Dynamics, nominal: Dynamics, q, dq, ddq) -> dict[str, np.ndarray]:
    """The terms of τ_full − τ_nominal at one state (each (3,) [N·m]) and their sum ``total``."""
    m_full = full.mass_matrix(q)
    diag = np.diag(np.diag(m_full))
    m0 = nominal.mass_matrix(q)
    g_full = full.gravity(q)
    terms = {
        "inertia_diagonal": (diag - m0) @ ddq,
        "inertia_coupling": (m_full - diag) @ ddq,
        "coriolis_centrifugal": full.nonlinear_effects(q, dq) - g_full,
        "gravity": g_full - nominal.gravity(q),
    }
    terms["total"] = full.inverse_dynamics(q, dq, ddq) - nominal.inverse_dynamics(q, dq, ddq)
    return terms


def states_error(full: Dynamics, nominal: Dynamics, q, dq, ddq) -> dict[str, np.ndarray]:
    """:func:`error_terms` over N states (each input (N, 3)); each output (N, 3) [N·m]."""
    out = {k: np.empty((len(q), 3)) for k in (*TERMS, "total")}
    for i in range(len(q)):
        for key, value in error_terms(full, nominal, q[i], dq[i], ddq[i]).items():
            out[key][i] = value
    return out


@dataclass(frozen=True)
class GridError:
    """The error on a (θ2, θ3) grid at one motion condition (θ1 does not enter M, C, G).

    Attributes:
        theta2_rad, theta3_rad: grid axes (n2,), (n3,) [rad].
        terms: term name → (n2, n3, 3) array [N·m] (``total`` = τ_full − τ_nominal).
        tau_full_nm: (n2, n3, 3) full-model torque [N·m] (for relative errors).
    """

    theta2_rad: np.ndarray
    theta3_rad: np.ndarray
    terms: dict[str, np.ndarray]
    tau_full_nm: np.ndarray


def grid_error(full: Dynamics, nominal: Dynamics, condition: MotionCondition,
               n_grid: int) -> GridError:
    """Evaluate the error over θ2, θ3 ∈ [−π, π] on an ``n_grid`` × ``n_grid`` grid."""
    axis = np.linspace(-np.pi, np.pi, n_grid)
    t2, t3 = np.meshgrid(axis, axis, indexing="ij")
    q = np.column_stack([np.zeros(t2.size), t2.ravel(), t3.ravel()])
    dq = np.tile(condition.dq_rad_s, (len(q), 1))
    ddq = np.tile(condition.ddq_rad_s2, (len(q), 1))
    terms = states_error(full, nominal, q, dq, ddq)
    tau = np.array([full.inverse_dynamics(q[i], dq[i], ddq[i]) for i in range(len(q))])
    shape = (n_grid, n_grid, 3)
    return GridError(axis, axis, {k: v.reshape(shape) for k, v in terms.items()},
                     tau.reshape(shape))


def rms(x: np.ndarray, axis=None) -> np.ndarray:
    """Root mean square; below 1e-12 (round-off of a term that is zero) reported as 0."""
    value = core_rms(x, axis=axis)
    return np.where(value < 1e-12, 0.0, value)


def summarise(terms: dict[str, np.ndarray], tau_full_nm: np.ndarray) -> dict:
    """Per joint: RMS and max |error|, RMS of each term, the dominant term, RMS of τ_full."""
    flat = {k: v.reshape(-1, 3) for k, v in terms.items()}
    tau = tau_full_nm.reshape(-1, 3)
    joints = []
    for j in range(3):
        term_rms = {t: float(rms(flat[t][:, j])) for t in TERMS}
        joints.append({
            "joint": j + 1,
            "rms_error_nm": float(rms(flat["total"][:, j])),
            "max_abs_error_nm": float(np.max(np.abs(flat["total"][:, j]).round(12))),
            "rms_tau_full_nm": float(rms(tau[:, j])),
            "term_rms_nm": term_rms,
            "dominant_term": (max(term_rms, key=term_rms.get)
                              if max(term_rms.values()) > 1e-12 else "none"),
        })
    return {"joints": joints}


def plot_heatmaps(grids: dict[str, GridError], path) -> None:
    """One row per condition, one column per joint: |τ_nominal − τ_full| over (θ2, θ3)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(grids), 3, figsize=(12, 3.4 * len(grids)), squeeze=False,
                             constrained_layout=True)
    for row, (label, grid) in enumerate(grids.items()):
        err = np.abs(grid.terms["total"])
        err = np.where(err < 1e-12, 0.0, err)  # round-off of an exactly zero error
        extent = np.degrees([grid.theta3_rad[0], grid.theta3_rad[-1], grid.theta2_rad[0],
                             grid.theta2_rad[-1]])
        for j in range(3):
            ax = axes[row, j]
            im = ax.imshow(err[:, :, j], origin="lower", extent=extent, aspect="auto",
                           cmap="viridis")
            ax.set_title(f"{label}: joint {j + 1}", fontsize=9)
            ax.set_xlabel("θ3 [deg]")
            ax.set_ylabel("θ2 [deg]")
            fig.colorbar(im, ax=ax, label="|τ_nom − τ_full| [N·m]")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_term_bars(summaries: dict[str, dict], path) -> None:
    """Grouped bars: RMS of each error term per joint, one panel per condition."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(summaries), figsize=(4.2 * len(summaries), 3.4),
                             squeeze=False, constrained_layout=True)
    width = 0.2
    for col, (label, summary) in enumerate(summaries.items()):
        ax = axes[0, col]
        for t_idx, term in enumerate(TERMS):
            values = [j["term_rms_nm"][term] for j in summary["joints"]]
            ax.bar(np.arange(3) + (t_idx - 1.5) * width, values, width, label=term)
        ax.set_xticks(range(3), [f"joint {j}" for j in (1, 2, 3)])
        ax.set_ylabel("RMS [N·m]")
        ax.set_title(label, fontsize=9)
    axes[0, 0].legend(fontsize=7)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_trajectory_error(t_s: np.ndarray, terms: dict[str, np.ndarray], path) -> None:
    """Time series of the total error and its terms along a trajectory, one panel per joint."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True, constrained_layout=True)
    for j in range(3):
        ax = axes[j]
        ax.plot(t_s, terms["total"][:, j], "k", lw=1.8, label="total (τ_full − τ_nom)")
        for term in TERMS:
            ax.plot(t_s, terms[term][:, j], lw=1, label=term)
        ax.set_ylabel(f"joint {j + 1} [N·m]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=3)
    axes[-1].set_xlabel("t [s]")
    fig.savefig(path, dpi=110)
    plt.close(fig)


FAST = MotionCondition("fast", (1.0, 1.0, 1.0), (3.0, 3.0, 3.0))
"""A fast manoeuvre (our assumption): 1 rad/s and 3 rad/s² on every joint, ~3× the standard
trajectory's peak speed and ~7× its peak acceleration."""


def moving_condition_of(name: str, dq_rad_s: np.ndarray, ddq_rad_s2: np.ndarray) -> MotionCondition:
    """The motion of a trajectory at its most demanding: per joint, the peak |q̇| and |q̈|."""
    return MotionCondition(name, tuple(float(v) for v in np.max(np.abs(dq_rad_s), axis=0).round(3)),
                           tuple(float(v) for v in np.max(np.abs(ddq_rad_s2), axis=0).round(3)))


def run_q1(models: dict[str, Dynamics], nominal: Dynamics, conditions: list[MotionCondition],
           n_grid: int, out_dir, trajectory=None) -> dict:
    """Q1: grid summaries and figures for each full model and condition, and the trajectory.

    Args:
        models: label → full model (e.g. "unloaded", "plant (payload, mass ×1.15)").
        nominal: the paper's nominal model.
        conditions: motion conditions of the grid.
        n_grid: grid points per axis.
        out_dir: where the PNG figures go.
        trajectory: optional (t_s (N,), q (N, 3), dq, ddq) of the standard reference.

    Returns:
        JSON-able dict: ``grid`` (model → condition → summary), ``trajectory`` (model → summary),
        ``figures`` (file names) and ``conditions``.
    """
    from pathlib import Path

    out_dir = Path(out_dir)
    result = {"conditions": [c.__dict__ for c in conditions], "n_grid": n_grid, "grid": {},
              "trajectory": {}, "figures": []}
    for label, full in models.items():
        grids = {c.name: grid_error(full, nominal, c, n_grid) for c in conditions}
        result["grid"][label] = {name: summarise(g.terms, g.tau_full_nm)
                                 for name, g in grids.items()}
        result.setdefault("gravity_shape", {})[label] = gravity_shape(full, nominal, n_grid)
        slug = _slug(label)
        short = label.split(" (")[0]
        plot_heatmaps({f"{short}, {n}": g for n, g in grids.items()},
                      out_dir / f"q1_heatmap_{slug}.png")
        result["figures"].append(f"q1_heatmap_{slug}.png")
        summaries = {f"{short}, {n}": s for n, s in result["grid"][label].items()}
        if trajectory is not None:
            t_s, q, dq, ddq = trajectory
            terms = states_error(full, nominal, q, dq, ddq)
            tau = np.array([full.inverse_dynamics(q[i], dq[i], ddq[i]) for i in range(len(q))])
            result["trajectory"][label] = summarise(terms, tau)
            summaries[f"{short}, standard trajectory"] = result["trajectory"][label]
            plot_trajectory_error(t_s, terms, out_dir / f"q1_trajectory_{slug}.png")
            result["figures"].append(f"q1_trajectory_{slug}.png")
        plot_term_bars(summaries, out_dir / f"q1_terms_{slug}.png")
        result["figures"].append(f"q1_terms_{slug}.png")
    return result


def gravity_shape(full: Dynamics, nominal: Dynamics, n_grid: int) -> list[dict]:
    """How well the shape of Eq. 8's gravity matches: per joint, over the (θ2, θ3) grid, the
    correlation of G0 with G_full and the least-squares scale k (G_full ≈ k·G0) with the RMS
    of what the best scale leaves unexplained [N·m]."""
    axis = np.linspace(-np.pi, np.pi, n_grid)
    t2, t3 = np.meshgrid(axis, axis, indexing="ij")
    q = np.column_stack([np.zeros(t2.size), t2.ravel(), t3.ravel()])
    g_full = np.array([full.gravity(qi) for qi in q])
    g_nom = np.array([nominal.gravity(qi) for qi in q])
    out = []
    for j in range(3):
        a, b = g_nom[:, j], g_full[:, j]
        if np.allclose(a, 0) or np.allclose(b, 0):
            out.append({"joint": j + 1, "correlation": None, "best_scale": None,
                        "rms_unexplained_nm": float(rms(b - a))})
            continue
        k = float(a @ b / (a @ a))
        out.append({"joint": j + 1, "correlation": float(np.corrcoef(a, b)[0, 1]),
                    "best_scale": k, "rms_unexplained_nm": float(rms(b - k * a)),
                    "rms_gravity_full_nm": float(rms(b))})
    return out


def _slug(label: str) -> str:
    return "".join(c if c.isalnum() else "_" for c in label.split(" (")[0]).strip("_")
