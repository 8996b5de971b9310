"""The drone as a flown body: gusts, a hover controller, and what the arm's reaction does to it.

With ``[drone] model = "flown"`` (MuJoCo engine) the iris is no longer driven along a prescribed
path: it is a free body of its true inertia (drone + arm), held at its hover point by its own
controller, pushed by gusts, and moved by the arm's reaction (two-way coupling through MuJoCo's
free joint, nothing of ours in between).

**Gusts** (:class:`DrydenGusts`): per world axis a wind speed u_g(t) with the Dryden spectrum's
first-order form at hover, a Gauss–Markov process of intensity σ_u [m/s] and time constant
T_g = L/V [s]:

    Φ(f) = 4 σ_u² T_g / (1 + (2π f T_g)²)   (one-sided PSD, ∫Φ df = σ_u²),

sampled exactly on a fixed grid of the plant step h: u_{k+1} = e^(−h/T_g) u_k + σ_u √(1 − e^(−2h/T_g)) n_k
(n_k ~ N(0, 1) from the run's seed, u_0 drawn from the stationary law), linearly interpolated at
the integrator's stage times. The force on the drone is linear drag, F = c_d · u_g [N] (c_d
[N·s/m]), at the drone's origin; gusts put no torque on it.

**Hover controller** (:class:`HoverController`): a geometric position + attitude loop of the kind a
multicopter runs (thrust along the body z axis and three body torques — the only wrench a
quadrotor makes):

    F_d = c_lin + m (ω_p² (p_d − p) − 2 ζ ω_p ṗ)          (world) ,   thrust T = F_d · R e_3
    R_d: b_3 = F_d / |F_d|, yaw 0 ;   e_R = ½ vee(R_dᵀ R − Rᵀ R_d)
    τ = c_rot − J (ω_a² e_R + 2 ζ ω_a ω)                  (body)

with m the whole body's mass, J the diagonal of the rotational block of MuJoCo's mass matrix at
the start (drone + arm about the drone's origin), c = MuJoCo's bias force on the drone's six
DoFs (its own and the arm's weight and velocity terms: the drone's computer knows the arm's
joint state), p_d the hover point. Defaults: position loop 1 Hz, attitude loop 5 Hz, ζ = 0.7 (as
the Pinocchio plant's two-way coupling, :mod:`ama_pin.sim.coupling`). What it does not
anticipate is the arm's acceleration reaction (M_ba q̈) and the gusts.

The wrench is a flight computer's output: sampled from MuJoCo's state at the start of each
physics step (``step_s``, 1 kHz by default) and held over the step's four RK4 stages
(zero-order hold; MuJoCo integrates the physics, gusts included, at every stage).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["GustSpec", "FlownDroneSpec", "DrydenGusts", "HoverController", "DRONE_MODELS"]

DRONE_MODELS = ("prescribed", "flown")
GUST_BLOCK = 4096
"""Gust samples drawn per block: the stream is the same whatever times are asked."""


@dataclass(frozen=True)
class GustSpec:
    """Dryden-like gusts on the flown drone (see the module docstring).

    Attributes:
        sigma_m_s: gust speed intensity σ_u per world axis [m/s] (0: no gusts).
        time_constant_s: T_g = L/V of the first-order spectrum [s].
        drag_n_s_m: linear drag coefficient c_d of the drone (force = c_d u_g) [N·s/m].
    """

    sigma_m_s: float = 0.0
    time_constant_s: float = 1.0
    drag_n_s_m: float = 0.5


@dataclass(frozen=True)
class FlownDroneSpec:
    """The drone of a scenario (``[drone]``).

    Attributes:
        model: "prescribed" (the base follows ``[[sway]]``, the default) or "flown".
        position_hz, attitude_hz: natural frequencies of the hover loops [Hz].
        damping: damping ratio of both loops.
        hover: false: no hover wrench at all (a free-floating drone, for tests).
        gusts: the gusts.
    """

    model: str = "prescribed"
    position_hz: float = 1.0
    attitude_hz: float = 5.0
    damping: float = 0.7
    hover: bool = True
    gusts: GustSpec = GustSpec()

    @property
    def flown(self) -> bool:
        """Whether the drone is a flown body."""
        return self.model == "flown"


class DrydenGusts:
    """The gust force on the drone, F(t) (3,) [N] in the world (module docstring).

    Args:
        spec: intensity, time constant, drag.
        step_s: sampling grid h [s] (the plant's step).
        seed: the noise's seed (a run's own stream).
    """

    def __init__(self, spec: GustSpec, step_s: float, seed):
        self.spec, self.step_s = spec, float(step_s)
        self._seed = seed
        self.reset()

    def reset(self) -> None:
        """Restart the same realisation from t = 0."""
        s = self.spec
        self._rng = np.random.default_rng(self._seed)
        self._phi = float(np.exp(-self.step_s / s.time_constant_s))
        self._gain = s.sigma_m_s * float(np.sqrt(1.0 - self._phi ** 2))
        self._u = (s.sigma_m_s * self._rng.standard_normal(3))[None, :]

    def _extend(self, n: int) -> None:
        while len(self._u) < n:
            noise = self._gain * self._rng.standard_normal((GUST_BLOCK, 3))
            block = np.empty((GUST_BLOCK, 3))
            u = self._u[-1]
            for k in range(GUST_BLOCK):
                u = self._phi * u + noise[k]
                block[k] = u
            self._u = np.vstack([self._u, block])

    def speed(self, t_s) -> np.ndarray:
        """Gust speeds u_g (n, 3) [m/s] at times ``t_s`` (n,) ≥ 0 [s] (linear interpolation)."""
        t = np.atleast_1d(np.asarray(t_s, float)) / self.step_s
        i = np.floor(t).astype(int)
        self._extend(int(i.max()) + 2)
        w = (t - i)[:, None]
        return (1.0 - w) * self._u[i] + w * self._u[i + 1]

    def force(self, t_s) -> np.ndarray:
        """Gust forces (n, 3) [N] at times ``t_s`` (n,) [s]."""
        return self.spec.drag_n_s_m * self.speed(t_s)


class HoverController:
    """The drone's hover wrench in MuJoCo's free-joint coordinates (module docstring).

    Args:
        spec: loop frequencies and damping.
        mass_kg: the whole body's mass m [kg].
        inertia_kg_m2: J (3,), the rotational diagonal of the mass matrix at the start [kg·m²].
        hover_m: the hover point p_d (3,) [m].
    """

    def __init__(self, spec: FlownDroneSpec, mass_kg: float, inertia_kg_m2, hover_m):
        self.spec = spec
        self.mass = float(mass_kg)
        self.inertia = np.asarray(inertia_kg_m2, float).copy()
        self.hover = np.asarray(hover_m, float).copy()
        wp, wa = 2.0 * np.pi * spec.position_hz, 2.0 * np.pi * spec.attitude_hz
        self.kp, self.kd = wp * wp, 2.0 * spec.damping * wp
        self.kr, self.kw = self.inertia * wa * wa, self.inertia * 2.0 * spec.damping * wa
        self.hover_list = self.hover.tolist()
        self.kr_list, self.kw_list = self.kr.tolist(), self.kw.tolist()

    def wrench(self, pos, rot, vel_world, omega_body, bias) -> np.ndarray:
        """The generalised force (6,) on the free joint: world force [N] (thrust along the body
        z axis) and body torque [N·m]; ``rot`` the body's rotation (9,) row-major (or (3, 3)),
        ``bias`` MuJoCo's bias force on the six DoFs. (Written on floats: a flight computer's
        few dozen operations, once per physics step.)"""
        if not self.spec.hover:
            return np.zeros(6)
        m, kp, kd = self.mass, self.kp, self.kd
        px, py, pz = pos.tolist()
        vx, vy, vz = vel_world.tolist()
        b = bias.tolist()
        hx, hy, hz = self.hover_list
        fx = b[0] + m * (kp * (hx - px) - kd * vx)
        fy = b[1] + m * (kp * (hy - py) - kd * vy)
        fz = b[2] + m * (kp * (hz - pz) - kd * vz)
        norm = (fx * fx + fy * fy + fz * fz) ** 0.5
        zx, zy, zz = fx / norm, fy / norm, fz / norm                # z_d = F_d / |F_d|
        ny = (zz * zz + zy * zy) ** 0.5                            # y_d = z_d × e_x, normalised
        yy, yz = zz / ny, -zy / ny                                 # (y_x = 0)
        xx, xy, xz = yy * zz - yz * zy, yz * zx, -yy * zx          # x_d = y_d × z_d
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = np.ravel(rot).tolist()
        # e_R = ½ vee(R_dᵀR − RᵀR_d): (R_dᵀR)_ij = (column i of R_d) · (column j of R)
        e21 = zx * r01 + zy * r11 + zz * r21
        e12 = yy * r12 + yz * r22
        e02 = xx * r02 + xy * r12 + xz * r22
        e20 = zx * r00 + zy * r10 + zz * r20
        e10 = yy * r10 + yz * r20
        e01 = xx * r01 + xy * r11 + xz * r21
        wx, wy, wz = omega_body.tolist()
        thrust = fx * r02 + fy * r12 + fz * r22                    # F_d · R e_3
        (kr0, kr1, kr2), (kw0, kw1, kw2) = self.kr_list, self.kw_list
        return np.array([thrust * r02, thrust * r12, thrust * r22,
                         b[3] - kr0 * 0.5 * (e21 - e12) - kw0 * wx,
                         b[4] - kr1 * 0.5 * (e02 - e20) - kw1 * wy,
                         b[5] - kr2 * 0.5 * (e10 - e01) - kw2 * wz])
