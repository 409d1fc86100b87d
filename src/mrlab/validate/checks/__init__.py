"""The check groups, by the name spec files use for them. Each maps to a `CheckDef`:
the function, the verdict names it may emit and the signals it reads."""

from __future__ import annotations

from mrlab.validate.checks import (
    compensation,
    fixture,
    frequency,
    insertion,
    integrity,
    kinematic,
    motion,
    mr,
    penetration,
    tracking,
)
from mrlab.validate.checks.base import CheckDef, Context

CHECKS: dict[str, CheckDef] = {
    "motion_transmission": motion.CHECK,
    "dynamic_tracking": tracking.CHECK,
    "frequency_response": frequency.CHECK,
    "insertion_motion": insertion.MOTION,
    "insertion_force": insertion.FORCE,
    "penetration": penetration.CHECK,
    "virtual_fixture": fixture.CHECK,
    "angle_compensation": compensation.CHECK,
    "kinematics": kinematic.KINEMATIC,
    "limits": kinematic.LIMITS,
    "integrity": integrity.CHECK,
    "mr_image_quality": mr.CHECK,
}

__all__ = ["CHECKS", "CheckDef", "Context"]
