"""Motor profiles: the MIT ranges and reply format of the supported joint motors.

Ranges from the vendors' manuals and open drivers (typical firmware defaults, docs/hardware.md;
re-check against the vendor manual and, on Damiao, against the motor's PMAX/VMAX/TMAX registers
21/22/23). Every range can be overridden per motor in the motors file.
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
            V1/V2, Katz firmware: D0 = id, optional temperature and error code).
        ranges: default MIT ranges.
    """

    name: str
    protocol: str
    ranges: MitRanges


PROFILES: dict[str, MotorProfile] = {
    "DM-J4310": MotorProfile("DM-J4310", "damiao",
                             MitRanges((-12.5, 12.5), (-30.0, 30.0), (-10.0, 10.0))),
    "AK80-6": MotorProfile("AK80-6", "katz",
                           MitRanges((-12.5, 12.5), (-76.0, 76.0), (-12.0, 12.0))),
    "AK70-10": MotorProfile("AK70-10", "katz",
                            MitRanges((-12.5, 12.5), (-50.0, 50.0), (-25.0, 25.0))),
}

DEFAULT_PROFILE = "DM-J4310"
