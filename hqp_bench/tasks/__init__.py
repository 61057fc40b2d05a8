"""Tasks: each turns the robot model's state into acceleration-level rows.

Every module named in :data:`TASK_MODULES` defines one task type and registers its spec
(:mod:`hqp_bench.tasks.registry`); every module in :data:`AVOIDANCE_MODULES` one avoidance kind
(:mod:`hqp_bench.tasks.avoidance`). Importing this package registers them all.
"""

from importlib import import_module

from hqp_bench.tasks.base import Task, TaskRows
from hqp_bench.tasks.frame import FrameTask
from hqp_bench.tasks.posture import JointTask, PostureTask

#: the modules of the built-in task types (each registers itself when imported)
TASK_MODULES = ("frame", "posture", "position", "orientation")

#: the modules of the built-in avoidance kinds, in the order of the ``avoidance`` keys
AVOIDANCE_MODULES = ("joint_limit", "singularity", "obstacle")

for _name in TASK_MODULES + AVOIDANCE_MODULES:
    import_module(f"hqp_bench.tasks.{_name}")

__all__ = ["Task", "TaskRows", "FrameTask", "JointTask", "PostureTask", "TASK_MODULES",
           "AVOIDANCE_MODULES"]
