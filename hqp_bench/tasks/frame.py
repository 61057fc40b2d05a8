"""6-D end-effector pose task: PD on the SE(3) error with feed-forward (eqs. 6-8).

Frame convention: the position error, the orientation error and the Jacobian are all in the
**world frame** at the site origin (MuJoCo's ``mj_jacSite`` convention): linear rows first,
then angular rows. The orientation error is the rotation vector ``log(R_ref Rᵀ)`` (world frame),
so ``ω̇_des = K_p e_R - K_d ω`` drives R towards R_ref along the shortest rotation.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from hqp_bench.model.robot import RobotModel
from hqp_bench.kernels.build import mujoco_at, rows_kernel
from hqp_bench.tasks.base import GainRow, Task, TaskRows, TracksSiteTarget, pd_gains
from hqp_bench.tasks.registry import ModelFacts, TaskShape, TaskSpecBase, register_task_type
from hqp_bench.trajectory import Hold, Trajectory


def rotation_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector (axis × angle) of a rotation matrix, robust near 0 and π."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R.tolist()
    cos = min(max((r00 + r11 + r22 - 1.0) * 0.5, -1.0), 1.0)
    angle = math.acos(cos)
    skew = np.array([r21 - r12, r02 - r20, r10 - r01])
    if angle < 1e-6:
        return 0.5 * skew
    if math.pi - angle < 1e-4:
        # near π: axis from the symmetric part
        B = 0.5 * (R + np.eye(3))
        i = int(np.argmax(np.diag(B)))
        axis = B[:, i] / math.sqrt(max(B[i, i], 1e-12))
        if axis @ skew < 0:
            axis = -axis
        return axis * angle
    return skew * (angle / (2.0 * math.sin(angle)))


class FrameTask(Task, TracksSiteTarget):
    """Track a site's pose: position follows ``origin + trajectory``, orientation is held.

    The desired acceleration is ``a_ref + K_d (v_ref - v) + K_p e`` (6-D, world frame) with
    ``v = J q̇``; the rows are ``J q̈ + J̇ q̇ = a_des`` (an equality task).
    """

    kp = GainRow(0)
    kd = GainRow(1)

    def __init__(self, name: str, site: str = "ee", kp: float | np.ndarray = 400.0,
                 kd: float | np.ndarray | None = None, trajectory: Trajectory | None = None,
                 position_only: bool = False) -> None:
        super().__init__(name)
        self.site = site
        self.dim = 3 if position_only else 6
        self.position_only = position_only
        self._gains = pd_gains(kp, kd, 6, name)  # (kp, kd): task.kp, task.kd are its rows
        self.trajectory = trajectory if trajectory is not None else Hold(3)
        if self.trajectory.dim != 3:
            raise ValueError(f"task {name!r}: trajectory must be 3-D, got {self.trajectory.dim}")
        self.origin: np.ndarray | None = None
        self.R_ref: np.ndarray | None = None
        self.target_pos = np.zeros(3)
        # for the compiled row assembly: the reference, the error, and (set by _bind) the
        # site's place in the model's data and J̇
        self._ref = np.zeros((3, 3))
        self._e = np.zeros(6)
        self._site: tuple | None = None
        self._jd: np.ndarray | None = None

    pose_target = True

    @property
    def target_rotation(self) -> np.ndarray | None:
        """The held target orientation (world frame), set when the task starts."""
        return self.R_ref

    def start(self, robot: RobotModel, t: float) -> None:
        self.origin, self.R_ref = robot.site_pose(self.site)

    def _bind(self, robot: RobotModel) -> tuple:
        """The site in the robot's data: (data, site name, id, body id, position, rotation),
        the last two views that stay valid (MjData builds new views at every attribute
        access)."""
        sid = robot.site_id(self.site)
        d = robot.data
        self._site = (d, self.site, sid, int(robot.model.site_bodyid[sid]), d.site_xpos[sid],
                      d.site_xmat[sid].reshape(3, 3))
        self._jd = np.zeros((6, robot.n))
        return self._site

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference position, velocity and acceleration (world frame) at time t."""
        off, vel, acc = self.trajectory.sample(t)
        return self.origin + off, vel, acc

    def rows(self, robot: RobotModel, t: float) -> TaskRows:
        if self.origin is None:
            self.start(robot, t)
        p, R = robot.site_pose(self.site)
        J = robot.site_jacobian(self.site)
        jdqd = robot.site_jdot_qdot(self.site)
        p_ref, v_ref, a_ref = self.reference(t)
        self.target_pos = p_ref
        e = np.empty(6)
        e[:3] = p_ref - p
        e[3:] = rotation_log(self.R_ref @ R.T)
        v = J @ robot.qd
        a = self.kp * e - self.kd * v
        a[:3] += a_ref + self.kd[:3] * v_ref
        if self.position_only:
            J, jdqd, a, e = J[:3], jdqd[:3], a[:3], e[:3]
        self.error = e
        return TaskRows(J=J, Jdqd=jdqd, lower=a, upper=a)

    def write_rows(self, robot: RobotModel, t: float, A: np.ndarray, lower: np.ndarray,
                   upper: np.ndarray) -> None:
        """:meth:`rows`, assembled by the compiled core into the row buffer."""
        if self.origin is None:
            self.start(robot, t)
        site = self._site
        if site is None or site[0] is not robot.data or site[1] != self.site:
            site = self._bind(robot)
        _, _, sid, body, p, R = site
        ref = self._ref  # the trajectory's samples in, (p_ref, v_ref, a_ref) out
        kind, p0, p1, vec = self.trajectory.kernel_input(t, ref)
        # J and J̇ (mj_jacSite, mj_jacDot) are taken by the kernel itself
        norm = rows_kernel().frame_bounds(mujoco_at, robot.handles, sid, body, A, self._jd,
                                          robot.qd, p, R, self.R_ref, self.origin, kind, p0, p1,
                                          vec, float(t), ref, self._gains, lower, upper, self._e)
        self.target_pos = ref[0].copy()
        self.set_error(self._e[:3] if self.position_only else self._e, norm)


@register_task_type
class FrameTaskSpec(TaskSpecBase):
    """6-D (or 3-D, ``position_only``) world-frame pose of a site."""

    type: Literal["frame"]
    site: str = "ee"
    position_only: bool = False

    def shape(self, model: ModelFacts) -> TaskShape:
        model.check_site(self.site)
        return TaskShape(dim=3 if self.position_only else 6, trajectory_dim=3, gain_dim=6)

    def make(self, model: ModelFacts, trajectory: Trajectory) -> FrameTask:
        return FrameTask(self.name, site=self.site, kp=self.kp, kd=self.kd, trajectory=trajectory,
                         position_only=self.position_only)
