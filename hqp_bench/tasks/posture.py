"""Joint-space tasks: the full posture (n-D) and a subset of joints (e.g. joints 1 and 4)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hqp_bench.robot import RobotModel
from hqp_bench.tasks.base import Task, TaskRows, as_gain
from hqp_bench.trajectory import Hold, Trajectory


class JointTask(Task):
    """PD on selected joints: ``q̈_i = q̈_ref + K_d (q̇_ref - q̇_i) + K_p (q_ref - q_i)``.

    ``joints`` are 0-based indices; the reference is the configuration at start plus the
    trajectory's offset (a ``Hold`` keeps the start configuration).
    """

    def __init__(self, name: str, joints: Sequence[int], kp: float | np.ndarray = 400.0,
                 kd: float | np.ndarray | None = None, trajectory: Trajectory | None = None,
                 target: np.ndarray | None = None) -> None:
        super().__init__(name)
        self.joints = np.asarray(list(joints), dtype=int)
        if self.joints.size == 0 or len(set(self.joints.tolist())) != self.joints.size:
            raise ValueError(f"task {name!r}: joints must be distinct and non-empty, got {joints!r}")
        self.dim = int(self.joints.size)
        self.kp = as_gain(kp, self.dim, f"task {name!r}: kp")
        self.kd = as_gain(2.0 * np.sqrt(self.kp) if kd is None else kd, self.dim, f"task {name!r}: kd")
        self.trajectory = trajectory if trajectory is not None else Hold(self.dim)
        if self.trajectory.dim != self.dim:
            raise ValueError(f"task {name!r}: trajectory has dimension {self.trajectory.dim}, "
                             f"task has {self.dim}")
        self.origin: np.ndarray | None = None if target is None else np.asarray(target, float)
        self._J: np.ndarray | None = None

    def start(self, robot: RobotModel, t: float) -> None:
        if self.joints.max() >= robot.n or self.joints.min() < 0:
            raise ValueError(f"task {self.name!r}: joint index out of range 0..{robot.n - 1}")
        if self.origin is None:
            self.origin = robot.q[self.joints].copy()
        self._J = np.zeros((self.dim, robot.n))
        self._J[np.arange(self.dim), self.joints] = 1.0

    def set_target(self, q_target: np.ndarray) -> None:
        """Move the reference origin (the trajectory offset is added on top)."""
        self.origin = np.asarray(q_target, dtype=float).copy()

    def rows(self, robot: RobotModel, t: float) -> TaskRows:
        if self._J is None:
            self.start(robot, t)
        off, vel, acc = self.trajectory.sample(t)
        q = robot.q[self.joints]
        qd = robot.qd[self.joints]
        e = self.origin + off - q
        a = acc + self.kd * (vel - qd) + self.kp * e
        self.error = e
        return TaskRows(J=self._J, Jdqd=np.zeros(self.dim), lower=a, upper=a)


class PostureTask(JointTask):
    """All joints (the paper's 7-D posture task)."""

    def __init__(self, name: str, n: int = 7, **kw) -> None:
        super().__init__(name, joints=range(n), **kw)
