"""Franka Emika Panda: limits as published by Franka (libfranka, ``../shared/NOTES.md`` §7)
and the joint friction identified by Gaz et al. (RA-L 2019)."""

from __future__ import annotations

import numpy as np

from hqp_bench.robots.limits import DriveLimits
from hqp_bench.robots.description import RobotDescription, register_robot

# Identified Panda joint friction (Gaz et al., RA-L 2019), one value per joint:
#   τ_f(q̇) = φ1 / (1 + exp(-φ2 (q̇ + φ3))) - φ1 / (1 + exp(-φ2 φ3))
# τ_f is the torque the motor must supply to overcome friction (τ = M q̈ + h + τ_f).
FRICTION_PHI1 = np.array([0.546, 0.872, 0.641, 1.279, 0.839, 0.303, 0.565])  # Nm
FRICTION_PHI2 = np.array([5.12, 9.07, 10.14, 5.59, 8.35, 17.13, 10.34])  # s/rad
FRICTION_PHI3 = np.array([0.0395, 0.0259, -0.0461, 0.0362, 0.0262, -0.0210, 0.0036])  # rad/s
for _a in (FRICTION_PHI1, FRICTION_PHI2, FRICTION_PHI3):
    _a.flags.writeable = False


def panda_friction(qd: np.ndarray) -> np.ndarray:
    """The identified friction torque τ_f(q̇) (Nm) of the 7 Panda joints at velocities ``qd``.

    Zero at rest, increasing in q̇ and of the sign of q̇; for large |q̇| it tends to
    ``φ1 (1 - 1/(1 + exp(-φ2 φ3)))`` (about ``φ1/2``) for q̇ > 0 and to
    ``-φ1/(1 + exp(-φ2 φ3))`` for q̇ < 0. The plant applies ``-τ_f`` (friction opposes motion).
    """
    qd = np.asarray(qd, dtype=float)
    if qd.shape[-1:] != (7,):
        raise ValueError(f"panda_friction: needs 7 joint velocities, got shape {qd.shape}")
    p1, p2, p3 = FRICTION_PHI1, FRICTION_PHI2, FRICTION_PHI3
    # 1/(1+exp(-x)) written with tanh: no overflow for large |q̇|
    return p1 * (0.5 * (1.0 + np.tanh(0.5 * p2 * (qd + p3)))) - p1 / (1.0 + np.exp(-p2 * p3))


#: Franka's published Panda joint limits (libfranka), per joint 1..7
PANDA_LIMITS = DriveLimits(
    torque=(87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0),  # Nm
    torque_rate=(1000.0,) * 7,  # Nm/s: controller_torque_discontinuity above it
    velocity=(2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61),  # rad/s
    acceleration=(15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0),  # rad/s²
    jerk=(7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0),  # rad/s³
    # the brakes' holding torque is not published: taken as the torque limit
    brake_torque=None,
    # what the robot checks on a torque command (libfranka's acceleration and jerk limits
    # are those of its motion generators; they can be switched on with drives.reflexes)
    reflexes=("torque_rate", "velocity"),
    source="Franka Emika, libfranka's published Panda limits",
)

PANDA = register_robot(RobotDescription(
    name="panda", model_file="panda.xml", limits=PANDA_LIMITS, friction=panda_friction,
    about="Franka Emika Panda: Franka's published limits, Gaz et al. (RA-L 2019) dynamics "
          "and friction"))

__all__ = ["PANDA", "PANDA_LIMITS", "panda_friction", "FRICTION_PHI1", "FRICTION_PHI2",
           "FRICTION_PHI3"]
