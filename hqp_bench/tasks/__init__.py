"""Tasks: each turns the robot model's state into acceleration-level rows."""

from hqp_bench.tasks.base import Task, TaskRows
from hqp_bench.tasks.frame import FrameTask
from hqp_bench.tasks.posture import JointTask, PostureTask

__all__ = ["Task", "TaskRows", "FrameTask", "JointTask", "PostureTask"]
