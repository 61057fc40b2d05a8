"""3-D orientation of a site (world frame), position left free: PD on SO(3) (eq. 7).

The reference is ``R_ref(t) = exp([r(t)]×) R_0``: the orientation at start turned by the
trajectory's offset ``r(t)``, a rotation vector in the world frame (rad). For a ``quintic``
offset the axis of ``r`` is fixed, so ``ω_ref = ṙ`` and ``ω̇_ref = r̈`` exactly. The error is
``e = log(R_ref Rᵀ)`` (world frame, as in :mod:`hqp_bench.tasks.frame`) and the rows are
``J_ω q̈ + J̇_ω q̇ = ω̇_ref + K_d (ω_ref - ω) + K_p e`` (an equality task, 3 rows), ``J_ω`` the
angular rows of MuJoCo's site Jacobian.
"""

from __future__ import annotations

import math
from typing import ClassVar, Literal

import numpy as np

from hqp_bench.model.robot import RobotModel
from hqp_bench.tasks.base import SiteTask3, TaskRows
from hqp_bench.tasks.frame import rotation_log
from hqp_bench.tasks.registry import ModelFacts, TaskShape, TaskSpecBase, register_task_type
from hqp_bench.trajectory import Trajectory


def rotation_exp(r: np.ndarray) -> np.ndarray:
    """The rotation matrix of a rotation vector (Rodrigues)."""
    angle = math.sqrt(float(r @ r))
    K = np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])
    if angle < 1e-9:
        return np.eye(3) + K
    return np.eye(3) + (math.sin(angle) / angle) * K + ((1.0 - math.cos(angle)) / angle**2) * (K @ K)


class OrientationTask(SiteTask3):
    """Track a site's orientation: the start orientation turned by the trajectory's offset."""

    def __init__(self, name: str, site: str = "ee", kp: float | np.ndarray = 400.0,
                 kd: float | np.ndarray | None = None, trajectory: Trajectory | None = None) -> None:
        super().__init__(name, site, kp, kd, trajectory)
        self.R0: np.ndarray | None = None

    def start(self, robot: RobotModel, t: float) -> None:
        self.R0 = robot.site_pose(self.site)[1].copy()

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``R_ref``, ``ω_ref``, ``ω̇_ref`` (world frame) at time t."""
        r, w, dw = self.trajectory.sample(t)
        return rotation_exp(r) @ self.R0, w, dw

    def rows(self, robot: RobotModel, t: float) -> TaskRows:
        if self.R0 is None:
            self.start(robot, t)
        R = robot.site_pose(self.site)[1]
        J = robot.site_jacobian(self.site)[3:]
        jdqd = robot.site_jdot_qdot(self.site)[3:]
        R_ref, w_ref, dw_ref = self.reference(t)
        e = rotation_log(R_ref @ R.T)
        a = dw_ref + self.kd * (w_ref - J @ robot.qd) + self.kp * e
        self.error = e
        return TaskRows(J=J, Jdqd=jdqd, lower=a, upper=a)


@register_task_type
class OrientationTaskSpec(TaskSpecBase):
    """3-D world-frame orientation of a site; its position is left to lower levels. A
    ``quintic`` offset is a rotation vector (rad, or ``offset_deg``) about a fixed world axis."""

    angular: ClassVar[bool] = True
    trajectories: ClassVar[tuple[str, ...] | None] = ("hold", "quintic", "line")

    type: Literal["orientation"]
    site: str = "ee"

    def shape(self, model: ModelFacts) -> TaskShape:
        model.check_site(self.site)
        return TaskShape(dim=3, trajectory_dim=3, gain_dim=3)

    def make(self, model: ModelFacts, trajectory: Trajectory) -> OrientationTask:
        return OrientationTask(self.name, site=self.site, kp=self.kp, kd=self.kd, trajectory=trajectory)
