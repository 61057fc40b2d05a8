"""Robot descriptions (:mod:`.description`): one module per arm, each registers itself.

Importing this package registers every module of :data:`ROBOT_MODULES`."""

from importlib import import_module

#: the modules of the built-in arms (each registers its description when imported)
ROBOT_MODULES = ("panda", "iiwa14")

for _name in ROBOT_MODULES:
    import_module(f"hqp_bench.robots.{_name}")

from hqp_bench.robots.description import (  # noqa: E402
    ROBOTS, RobotDescription, robot_named, robot_of_model,
)

__all__ = ["ROBOTS", "ROBOT_MODULES", "RobotDescription", "robot_named", "robot_of_model"]
