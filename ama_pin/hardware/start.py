"""The safe start on real motors: from a pose read with the motors disabled to a torque hand-over
at the path's first point, never holding the arm with a model that has not been checked on it.

Sequence (one MIT frame per motor and control period, every reply checked by the
:class:`~ama_pin.hardware.safety.SafetyMonitor`; the joint-side gains below become
kp / gear², kd / gear² on the motor)::

    1 hold     enable into τ = kp·(q_meas − q) + kd·(0 − q̇) + g(q_meas) for ``settle_s``;
               the stiffness's share kp·(q_des − q) + kd·(v_des − q̇), averaged over the last
               half, is what the hold needs beyond the model g: above ``hold_margin_nm`` on
               any joint → refused (the model is not the arm)
    2 approach q_des(t) of :func:`~ama_pin.planning.approach.plan_approach` (bounded speed and
               acceleration) to the path's first point, τ_ff = g(q_des), same kp/kd;
               |q − q_des| above ``hold_max_error_rad`` → stop
    3 hold     at the first point for ``settle_s``, the same check as 1
    4 ramp     over ``ramp_s``: kp, kd → 0 linearly, τ_ff = g(q_first) + s·(the excess
               measured in 3: at most ``hold_margin_nm``); |q − q_first| above
               ``hold_max_error_rad`` → stop
    5 hand-over: pure torque frames, the control loop takes over

g is the best gravity model the run has (an identified arm, else the full model of the arm
description; never the paper's nominal model unless the scenario asks for it by name). With
``approach = false`` the arm must be placed by hand within ``safety.start_tolerance_rad`` of the
first point (steps 2–3 skipped, checked before enable).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ama_pin.hardware import mit_codec as mc
from ama_pin.hardware.motors import MotorConfig
from ama_pin.hardware.safety import SafetyFault, clamp_torque
from ama_pin.hardware.start_config import StartConfig, read_start
from ama_pin.planning.approach import plan_approach

__all__ = ["StartConfig", "StartReport", "hold_frame", "run_start", "read_start"]


@dataclass
class StartReport:
    """What the start did (``stats()["start"]``; JSON-able once :meth:`as_dict`).

    Attributes:
        q_measured_rad: the pose read with the motors disabled [rad].
        approach_s: length of the approach move [s] (0: none).
        excess_nm: per hold, what the stiffness supplied beyond the model [N·m].
        max_error_rad: largest |q − q_des| of the approach and the ramp [rad].
        tau_handover_nm: the pure torque the loop took over from [N·m].
        model: the gravity model's name.
    """

    q_measured_rad: list
    approach_s: float = 0.0
    excess_nm: list | None = None
    max_error_rad: float = 0.0
    tau_handover_nm: list | None = None
    model: str = ""

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def hold_frame(m: MotorConfig, q_des: float, v_des: float, kp: float, kd: float,
               tau_ff_nm: float) -> bytes:
    """The MIT frame of one joint's hold: joint-side setpoint ``q_des`` [rad], ``v_des``
    [rad/s], gains ``kp`` [N·m/rad], ``kd`` [N·m·s/rad] and feed-forward ``tau_ff_nm`` [N·m],
    mapped to the motor (gains ÷ gear², torque clamped to the joint's limit)."""
    k = m.direction * m.gear_ratio
    g2 = m.gear_ratio ** 2
    kp_m = float(np.clip(kp / g2, *m.ranges.kp))
    kd_m = float(np.clip(kd / g2, *m.ranges.kd))
    return mc.encode_command(mc.MitCommand(
        position_rad=m.joint_to_motor_position(q_des), velocity_rad_s=k * v_des, kp=kp_m,
        kd=kd_m, torque_nm=clamp_torque(m, m.joint_to_motor_torque(tau_ff_nm))), m.ranges)


def _frames(motors, q_des, v_des, kp, kd, tau_ff) -> list[bytes]:
    return [hold_frame(m, q, v, kp, kd, t) for m, q, v, t in zip(motors, q_des, v_des, tau_ff)]


def _who(m: MotorConfig) -> str:
    return f"joint {m.joint} ({m.name})"


def run_start(motors, cfg: StartConfig, q_first_rad, tau_hold_nm, gravity_nm: Callable | None,
              cycle: Callable[[list[bytes]], None], reading: Callable[[], tuple],
              period_s: float, enable: Callable[[list[bytes]], None], model_name: str = "",
              torque_limit_nm=None, report: StartReport | None = None) -> StartReport:
    """The sequence of the module docstring, from disabled motors whose pose was read.

    Args:
        motors: the motors (joint order).
        cfg: the ``[start]`` settings.
        q_first_rad: the path's first point [rad].
        tau_hold_nm: the run's start torque at ``q_first_rad`` [N·m], the feed-forward
            everywhere when there is no ``gravity_nm``.
        gravity_nm: q → the model's gravity torque [N·m].
        cycle: sends one frame per motor, checks the replies, waits for the next period.
        reading: () → (q [rad], q̇ [rad/s]) the last valid reading.
        period_s: the control period [s].
        enable: sends the first hold frames, then the enable frames (checked "enabled").
        model_name: the gravity model's name, for messages.
        torque_limit_nm: (n,) joint limits [N·m]; a hold beyond them is refused.
        report: filled as the sequence goes (the caller keeps what a refused start did).

    Raises:
        SafetyFault: the arm too far for the approach, a hold needing more than the model, or
            the arm off its setpoint by more than ``hold_max_error_rad``.
    """
    n = len(motors)
    q_first = np.asarray(q_first_rad, float)
    tau_hold = np.asarray(tau_hold_nm, float)
    g = gravity_nm if gravity_nm is not None else (lambda q: tau_hold)
    q_meas = np.array(reading()[0], float)
    report = report if report is not None else StartReport(q_measured_rad=[])
    report.q_measured_rad, report.model, report.excess_nm = q_meas.tolist(), model_name, []
    far = np.abs(q_meas - q_first)
    if np.any(far > cfg.max_approach_rad):
        j = int(np.argmax(far))
        raise SafetyFault(f"{_who(motors[j])} at {q_meas[j]:.3f} rad, {far[j]:.3f} rad from the "
                          f"path's first point {q_first[j]:.3f} rad (start.max_approach_rad = "
                          f"{cfg.max_approach_rad:g} rad): place the arm closer before the run")
    n_settle = max(2, int(round(cfg.settle_s / period_s)))
    zeros = np.zeros(n)
    kp, kd = cfg.hold_kp, cfg.hold_kd

    def hold(q_des, what: str) -> np.ndarray:
        tau_ff = np.asarray(g(q_des), float)
        excess = []
        for k in range(n_settle):
            cycle(_frames(motors, q_des, zeros, kp, kd, tau_ff))
            q, dq = reading()
            if k >= n_settle // 2:
                excess.append(kp * (q_des - q) - kd * dq)
        excess = np.mean(excess, axis=0)
        report.excess_nm.append(excess.tolist())
        _check_excess(motors, cfg, q_des, tau_ff, excess, what, model_name, torque_limit_nm)
        return excess

    def watch(q_des, what: str) -> None:
        err = np.abs(np.asarray(reading()[0]) - q_des)
        report.max_error_rad = max(report.max_error_rad, float(np.max(err)))
        if np.any(err > cfg.hold_max_error_rad):
            j = int(np.argmax(err))
            raise SafetyFault(f"{_who(motors[j])} {err[j]:.3f} rad off its setpoint during the "
                              f"{what} (start.hold_max_error_rad = {cfg.hold_max_error_rad:g} "
                              f"rad): the hold model ({model_name}) does not hold this arm")

    enable(_frames(motors, q_meas, zeros, kp, kd, np.asarray(g(q_meas), float)))
    excess = hold(q_meas, "hold at the measured pose")
    q_end = q_meas
    if cfg.approach and np.any(far > 0):
        move = plan_approach(q_meas, q_first, cfg.approach_velocity_rad_s,
                             cfg.approach_acceleration_rad_s2)
        report.approach_s = move.duration_s
        for k in range(1, int(np.ceil(move.duration_s / period_s)) + 1):
            q_des, v_des, _ = move.at(k * period_s)
            cycle(_frames(motors, q_des, v_des, kp, kd, np.asarray(g(q_des), float)))
            watch(q_des, "approach")
        excess = hold(q_first, "hold at the path's first point")
        q_end = q_first
    tau_end = np.asarray(g(q_end), float)
    n_ramp = max(1, int(round(cfg.ramp_s / period_s)))
    for k in range(1, n_ramp + 1):
        s = k / n_ramp
        tau_ff = tau_end + s * excess
        cycle(_frames(motors, q_end, zeros, (1 - s) * kp, (1 - s) * kd, tau_ff))
        watch(q_end, "kp/kd ramp-down")
    report.tau_handover_nm = (tau_end + excess).tolist()
    return report


def _check_excess(motors, cfg: StartConfig, q_des, tau_model, excess, what: str,
                  model_name: str, torque_limit_nm) -> None:
    """Refuse a hold that needs more than the model by ``hold_margin_nm``, or beyond a limit."""
    need = tau_model + excess
    if torque_limit_nm is not None:
        over = np.abs(need) > np.asarray(torque_limit_nm, float)
        if np.any(over):
            j = int(np.argmax(over))
            raise SafetyFault(f"{_who(motors[j])} needs {need[j]:+.2f} N·m to hold "
                              f"{q_des[j]:.3f} rad ({what}), beyond its torque limit "
                              f"{float(np.asarray(torque_limit_nm)[j]):g} N·m")
    bad = np.abs(excess) > cfg.hold_margin_nm
    if np.any(bad):
        j = int(np.argmax(np.abs(excess) * bad))
        raise SafetyFault(
            f"{_who(motors[j])} needs {need[j]:+.2f} N·m to hold {q_des[j]:.3f} rad ({what}); "
            f"the hold model ({model_name or 'the given start torque'}) predicts "
            f"{tau_model[j]:+.2f} N·m: {abs(excess[j]):.2f} N·m more than predicted, above "
            f"start.hold_margin_nm = {cfg.hold_margin_nm:g} N·m. Missing: a model of this arm — "
            "identify it (`ama identify`, then [controller] model = \"identified\") or correct "
            "the arm description (masses, payload)")
