"""The ``[start]`` table of the motors file: how the CAN backend brings the arm from the pose
read with the motors disabled to the torque hand-over (:mod:`ama_pin.hardware.start`)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["StartConfig", "read_start"]


@dataclass(frozen=True)
class StartConfig:
    """The ``[start]`` table of the motors file (joint side).

    Attributes:
        hold: enable into the MIT hold of the module docstring (False: the direct start — zero
            torque, enable, the start torque at once; only for a supported arm or the emulator,
            and with hand placement).
        approach: move from the measured pose to the first point (False: hand placement within
            ``safety.start_tolerance_rad``).
        hold_kp: stiffness of the hold [N·m/rad].
        hold_kd: damping of the hold [N·m·s/rad].
        settle_s: length of each hold before its check [s].
        ramp_s: length of the kp/kd ramp-down [s].
        hold_margin_nm: the most the hold may need beyond the model, per joint [N·m].
        hold_max_error_rad: the largest |q − q_des| during the approach and the ramp [rad].
        approach_velocity_rad_s: joint speed bound of the approach [rad/s].
        approach_acceleration_rad_s2: joint acceleration bound of the approach [rad/s²].
        max_approach_rad: a measured pose farther than this from the first point (any joint) is
            refused before enable [rad].
    """

    hold: bool = True
    approach: bool = True
    hold_kp: float = 40.0
    hold_kd: float = 3.0
    settle_s: float = 0.4
    ramp_s: float = 0.5
    hold_margin_nm: float = 0.5
    hold_max_error_rad: float = 0.05
    approach_velocity_rad_s: float = 0.3
    approach_acceleration_rad_s2: float = 0.5
    max_approach_rad: float = 1.0


def read_start(f) -> StartConfig:
    """The ``[start]`` table from ``f`` (a :class:`~ama_pin.core.config.Fields` of it)."""
    d = StartConfig()
    values = {"hold": f.bool("hold", d.hold), "approach": f.bool("approach", d.approach)}
    for name in ("hold_kp", "hold_kd", "settle_s", "ramp_s", "hold_margin_nm",
                 "hold_max_error_rad", "approach_velocity_rad_s",
                 "approach_acceleration_rad_s2", "max_approach_rad"):
        values[name] = f.float(name, getattr(d, name), positive=True)
    return StartConfig(**values)
