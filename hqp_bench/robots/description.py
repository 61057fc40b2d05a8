"""A robot description: its model file, its drives' limit profile and its joint friction.

One home for what is specific to an arm (formerly constants in the plant and the viewer). A
scenario's ``model: <name>`` names a registered description; a model given as a path is
matched to a description by its MJCF model name (``<mujoco model="panda">``). Adding an arm is
one module in this package plus its name in :data:`hqp_bench.robots.ROBOT_MODULES`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from hqp_bench.registry import Registry
from hqp_bench.robots.limits import DriveLimits
from hqp_bench.resources import models_dir

#: friction model: joint velocities (rad/s) -> the torque the motors supply against friction (Nm)
FrictionModel = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True, repr=False)
class RobotDescription:
    """What the testbench knows about one arm beyond its MJCF file."""

    name: str  # the scenario's ``model:`` value and the MJCF ``<mujoco model=...>`` name
    model_file: str  # under models/
    limits: DriveLimits  # the drives' published limits and the reflexes they check
    friction: FrictionModel | None = None  # identified joint friction, None if not published
    about: str = ""  # one line: where the numbers come from

    def __repr__(self) -> str:
        return f"RobotDescription({self.name!r})"

    @property
    def model_path(self) -> Path:
        return models_dir() / self.model_file


ROBOTS: Registry[RobotDescription] = Registry("robot")


def register_robot(robot: RobotDescription) -> RobotDescription:
    """Enter ``robot`` under its name (another description under a taken name: ``ValueError``)."""
    return ROBOTS.register(robot.name, robot)


def robot_named(name: str) -> RobotDescription | None:
    """The registered description called ``name`` (a scenario's ``model:``), or None."""
    return ROBOTS.get(name)


def mjcf_model_name(model) -> str:
    """The ``<mujoco model=...>`` name of a compiled MjModel (the first of its names)."""
    return bytes(model.names).split(b"\0", 1)[0].decode(errors="replace")


def robot_of_model(model) -> RobotDescription | None:
    """The description of a compiled model, by its MJCF model name, if it is registered and
    has as many joints as the description's limits."""
    robot = ROBOTS.get(mjcf_model_name(model))
    return robot if robot is not None and robot.limits.n == model.nv else None


__all__ = ["RobotDescription", "ROBOTS", "register_robot", "robot_named", "robot_of_model",
           "mjcf_model_name", "FrictionModel"]
