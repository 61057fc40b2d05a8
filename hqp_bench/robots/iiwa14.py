"""KUKA LBR iiwa 14 R820-like arm: the published joint ranges, torque and velocity limits
(``../shared/NOTES.md`` §7; ``models/iiwa14.xml``). KUKA's figures give no torque-rate,
acceleration or jerk limit and no identified friction, so the profile has none: its drives
check the velocity reflex only, unless a scenario gives a limit and asks for its reflex
(``drives: {torque_rate: 1000, reflexes: [torque_rate, velocity]}``)."""

from __future__ import annotations

import math

from hqp_bench.robots.limits import DriveLimits
from hqp_bench.robots.description import RobotDescription, register_robot

_VELOCITY_DEG = (85.0, 85.0, 100.0, 75.0, 130.0, 135.0, 135.0)  # deg/s, published

IIWA14_LIMITS = DriveLimits(
    torque=(320.0, 320.0, 176.0, 176.0, 110.0, 40.0, 40.0),  # Nm
    velocity=tuple(math.radians(v) for v in _VELOCITY_DEG),  # rad/s
    brake_torque=None,  # not published: taken as the torque limit
    reflexes=("velocity",),
    source="KUKA LBR iiwa 14 R820 published torque and velocity limits",
)

IIWA14 = register_robot(RobotDescription(
    name="iiwa14", model_file="iiwa14.xml", limits=IIWA14_LIMITS, friction=None,
    about="KUKA LBR iiwa 14 R820-like: published kinematics, inertials and limits"))

__all__ = ["IIWA14", "IIWA14_LIMITS"]
