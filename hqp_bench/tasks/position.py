"""3-D position of a site (world frame), orientation left free: PD with feed-forward (eq. 7).

``a_des = a_ref + K_d (v_ref - v) + K_p (p_ref - p)`` with ``v = J_p q̇``; the rows are
``J_p q̈ + J̇_p q̇ = a_des`` (an equality task, 3 rows), ``J_p`` the linear rows of MuJoCo's site
Jacobian. The reference is the position at start plus the trajectory's offset (m).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from hqp_bench.model.robot import RobotModel
from hqp_bench.tasks.base import SiteTask3, TracksSiteTarget, TaskRows
from hqp_bench.tasks.registry import ModelFacts, TaskShape, TaskSpecBase, register_task_type
from hqp_bench.trajectory import Trajectory


class PositionTask(SiteTask3, TracksSiteTarget):
    """Track a site's position: ``origin + trajectory`` (world frame, m)."""

    def __init__(self, name: str, site: str = "ee", kp: float | np.ndarray = 400.0,
                 kd: float | np.ndarray | None = None, trajectory: Trajectory | None = None) -> None:
        super().__init__(name, site, kp, kd, trajectory)
        self.origin: np.ndarray | None = None
        self.target_pos = np.zeros(3)

    def start(self, robot: RobotModel, t: float) -> None:
        self.origin = robot.site_pose(self.site)[0].copy()

    def rows(self, robot: RobotModel, t: float) -> TaskRows:
        if self.origin is None:
            self.start(robot, t)
        p = robot.site_pose(self.site)[0]
        J = robot.site_jacobian(self.site)[:3]
        jdqd = robot.site_jdot_qdot(self.site)[:3]
        off, v_ref, a_ref = self.trajectory.sample(t)
        self.target_pos = self.origin + off
        e = self.target_pos - p
        a = a_ref + self.kd * (v_ref - J @ robot.qd) + self.kp * e
        self.error = e
        return TaskRows(J=J, Jdqd=jdqd, lower=a, upper=a)


@register_task_type
class PositionTaskSpec(TaskSpecBase):
    """3-D world-frame position of a site; its orientation is left to lower levels."""

    type: Literal["position"]
    site: str = "ee"

    def shape(self, model: ModelFacts) -> TaskShape:
        model.check_site(self.site)
        return TaskShape(dim=3, trajectory_dim=3, gain_dim=3)

    def make(self, model: ModelFacts, trajectory: Trajectory) -> PositionTask:
        return PositionTask(self.name, site=self.site, kp=self.kp, kd=self.kd, trajectory=trajectory)
