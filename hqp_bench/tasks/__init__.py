"""Tasks: each turns the robot model's state into acceleration-level rows.

Every module named in :data:`TASK_MODULES` defines one task type and registers its spec
(:mod:`hqp_bench.tasks.registry`). Importing this package registers them all. The avoidance
kinds, which are not tasks, are in :mod:`hqp_bench.limits`.
"""

from importlib import import_module

from hqp_bench.tasks.base import Task, TaskRows
from hqp_bench.tasks.frame import FrameTask
from hqp_bench.tasks.posture import JointTask, PostureTask

#: the modules of the built-in task types (each registers itself when imported)
TASK_MODULES = ("frame", "posture", "position", "orientation")

for _name in TASK_MODULES:
    import_module(f"hqp_bench.tasks.{_name}")

__all__ = ["Task", "TaskRows", "FrameTask", "JointTask", "PostureTask", "TASK_MODULES"]
