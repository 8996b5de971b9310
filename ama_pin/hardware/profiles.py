"""Motor profiles: the MIT ranges, reply format and datasheet peak torque of the supported joint
motors.

Sources (every value can be overridden per motor in the motors file):

- Damiao DM-J4310-2EC V1.1, DM-J4340-2EC, DM-J8009-2EC: peak torque and the factory
  PMAX/VMAX/TMAX from the vendor's specification table (Seeed Studio wiki "Damiao Series
  Motors", product parameter table: J4310 7 N·m peak, 12.5 rad / 30 rad/s / 10 N·m; J4340 27 N·m
  peak, 12.5 / 8 / 28; J8009 40 N·m peak, 12.5 / 45 / 54); the same ranges are the defaults of
  Damiao's own host driver (DM_Control_Python, ``DM_CAN.py``, ``Limit_Param``). The 48 V J4340
  variant ships with VMAX 10 rad/s there: set ``velocity_range_rad_s = [-10, 10]``. On a Damiao
  motor the ranges must equal its PMAX/VMAX/TMAX registers 21/22/23 (checked at configure).
- CubeMars AK80-6 and AK70-10 (Katz firmware, V1/V2): ranges of the firmware's defaults, peak
  torque from the vendor's datasheet (AK80-6: 12 N·m; AK70-10: 24.8 N·m).

The peak torques are at the motor's output shaft. They are the default joint torque limit
(:mod:`ama_pin.hardware.motors`, times the external gear ratio): the codec range (TMAX) is a
scaling of the frame, not what the motor can deliver.
"""

from __future__ import annotations

from dataclasses import dataclass

from ama_pin.hardware.mit_codec import MitRanges


@dataclass(frozen=True)
class MotorProfile:
    """One motor type.

    Attributes:
        name: e.g. "DM-J4310".
        protocol: reply format, "damiao" (status nibble, two temperatures) or "katz" (CubeMars AK
            V1/V2, Katz firmware: D0 = id, then bus voltage or temperature and error code).
        ranges: default MIT ranges.
        peak_torque_nm: the datasheet's peak torque at the output shaft [N·m].
    """

    name: str
    protocol: str
    ranges: MitRanges
    peak_torque_nm: float


PROFILES: dict[str, MotorProfile] = {
    "DM-J4310": MotorProfile("DM-J4310", "damiao",
                             MitRanges((-12.5, 12.5), (-30.0, 30.0), (-10.0, 10.0)), 7.0),
    "DM-J4340": MotorProfile("DM-J4340", "damiao",
                             MitRanges((-12.5, 12.5), (-8.0, 8.0), (-28.0, 28.0)), 27.0),
    "DM-J8009": MotorProfile("DM-J8009", "damiao",
                             MitRanges((-12.5, 12.5), (-45.0, 45.0), (-54.0, 54.0)), 40.0),
    "AK80-6": MotorProfile("AK80-6", "katz",
                           MitRanges((-12.5, 12.5), (-76.0, 76.0), (-12.0, 12.0)), 12.0),
    "AK70-10": MotorProfile("AK70-10", "katz",
                            MitRanges((-12.5, 12.5), (-50.0, 50.0), (-25.0, 25.0)), 24.8),
}

DEFAULT_PROFILE = "DM-J4310"
