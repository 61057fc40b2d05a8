"""The row kernels, one module per concern, gathered: what
:func:`hqp_bench.kernels.build.rows_kernel` returns (``rows_kernel().frame_bounds(...)``).

* :mod:`.task_rows` -- the frame and joint tasks' rows with their trajectories;
* :mod:`.obstacle_rows` -- the obstacle pairs' distance bounds, exact distances and rows;
* :mod:`.limit_rows` -- the joint-limit depths and the singular split;
* :mod:`.model_rows` -- the robot model's update, the end-effector diagnostics, the
  manipulability;
* :mod:`.mujoco_calls` -- MuJoCo's C functions as the kernels call them (:data:`MUJOCO_CALLS`).

Imported only through :func:`hqp_bench.kernels.build.load` (which reports numba's absence or a
failed build in one line).
"""

from __future__ import annotations

from hqp_bench.kernels import limit_rows, model_rows, mujoco_calls, obstacle_rows, task_rows
from hqp_bench.kernels.limit_rows import complete_q, joint_depths, split_rows
from hqp_bench.kernels.model_rows import manipulability, robot_update, site_diagnostics
from hqp_bench.kernels.mujoco_calls import MUJOCO_CALLS
from hqp_bench.kernels.obstacle_rows import close_pairs, pair_row
from hqp_bench.kernels.task_rows import frame_bounds, joint_bounds, rotation_log

#: the modules that define the row kernels' compiled functions
MODULES = (task_rows, obstacle_rows, limit_rows, model_rows, mujoco_calls)

__all__ = ["MUJOCO_CALLS", "MODULES", "frame_bounds", "joint_bounds", "rotation_log",
           "close_pairs", "pair_row", "joint_depths", "complete_q", "split_rows",
           "robot_update", "site_diagnostics", "manipulability"]
