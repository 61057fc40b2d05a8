"""Joint-space tasks: the full posture (n-D) and a subset of joints (e.g. joints 1 and 4)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated, ClassVar, Literal

import numpy as np
from pydantic import Field

from hqp_bench.model.robot import RobotModel
from hqp_bench.kernels.build import rows_kernel
from hqp_bench.spec_base import unknown
from hqp_bench.tasks.base import GainRow, Task, TaskRows, pd_gains
from hqp_bench.tasks.registry import (
    ModelFacts, SpecProblem, TaskShape, TaskSpecBase, register_task_type,
)
from hqp_bench.trajectory import Hold, Trajectory


def repeated(items: Sequence) -> tuple[int, int] | None:
    """``(first, k)``: the first item listed twice, at ``k`` and first at ``first``; or None."""
    seen: dict = {}
    for k, x in enumerate(items):
        if x in seen:
            return seen[x], k
        seen[x] = k
    return None


class JointTask(Task):
    """PD on selected joints: ``q̈_i = q̈_ref + K_d (q̇_ref - q̇_i) + K_p (q_ref - q_i)``.

    ``joints`` are 0-based indices; the reference is the configuration at start plus the
    trajectory's offset (a ``Hold`` keeps the start configuration).
    """

    kp = GainRow(0)
    kd = GainRow(1)

    def __init__(self, name: str, joints: Sequence[int], kp: float | np.ndarray = 400.0,
                 kd: float | np.ndarray | None = None, trajectory: Trajectory | None = None,
                 target: np.ndarray | None = None) -> None:
        super().__init__(name)
        self.joints = np.asarray(list(joints), dtype=int)
        if self.joints.size == 0:
            raise ValueError(f"task {name!r}: joints must be non-empty")
        if (twice := repeated(self.joints.tolist())) is not None:
            raise ValueError(f"task {name!r}: joints must be distinct: joint index {twice[1]} is "
                             f"listed twice (also joints[{twice[0]}]), got {joints!r}")
        self.dim = int(self.joints.size)
        self._gains = pd_gains(kp, kd, self.dim, name)  # (kp, kd): task.kp, task.kd are its rows
        self.trajectory = trajectory if trajectory is not None else Hold(self.dim)
        if self.trajectory.dim != self.dim:
            raise ValueError(f"task {name!r}: trajectory has dimension {self.trajectory.dim}, "
                             f"task has {self.dim}")
        self.origin: np.ndarray | None = None
        if target is not None:
            self.set_target(target)
        self._J: np.ndarray | None = None
        self._e = np.zeros(self.dim)
        self._ref = np.zeros((3, self.dim))  # the trajectory's offset, velocity, acceleration

    def start(self, robot: RobotModel, t: float) -> None:
        if self.joints.max() >= robot.n or self.joints.min() < 0:
            raise ValueError(f"task {self.name!r}: joint index out of range 0..{robot.n - 1}")
        if self.origin is None:
            self.origin = robot.q[self.joints].copy()
        self._J = np.zeros((self.dim, robot.n))
        self._J[np.arange(self.dim), self.joints] = 1.0

    def set_target(self, q_target: np.ndarray) -> None:
        """Move the reference origin (the trajectory offset is added on top)."""
        q_target = np.asarray(q_target, dtype=float)
        if q_target.shape != (self.dim,):
            raise ValueError(f"task {self.name!r}: target must be {self.dim} joint positions, "
                             f"got shape {q_target.shape}")
        self.origin = q_target.copy()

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

    def write_rows(self, robot: RobotModel, t: float, A: np.ndarray, lower: np.ndarray,
                   upper: np.ndarray) -> None:
        """:meth:`rows`, assembled by the compiled core into the row buffer."""
        if self._J is None:
            self.start(robot, t)
        kind, p0, p1, vec = self.trajectory.kernel_input(t, self._ref)
        norm = rows_kernel().joint_bounds(robot.q, robot.qd, self.joints, self.origin, kind, p0,
                                          p1, vec, float(t), self._ref, self._gains, A, lower,
                                          upper, self._e)
        self.set_error(self._e, norm)


class PostureTask(JointTask):
    """All joints (the paper's 7-D posture task)."""

    def __init__(self, name: str, n: int = 7, **kw) -> None:
        super().__init__(name, joints=range(n), **kw)


class _JointSpaceSpec(TaskSpecBase):
    """Joint-space tasks: offsets are angles; subclasses have ``target`` (rad) / ``target_deg``
    (declared after their own keys, in the order the error messages list the allowed keys)."""

    angular: ClassVar[bool] = True

    def target_rad(self) -> np.ndarray | None:
        """The target configuration of the task's joints (rad), or None (hold the start)."""
        if getattr(self, "target", None) is not None:
            return np.asarray(self.target, float)
        if getattr(self, "target_deg", None) is not None:
            return np.radians(self.target_deg)
        return None


@register_task_type
class PostureTaskSpec(_JointSpaceSpec):
    """All joints (7-D on the Panda)."""

    type: Literal["posture"]
    target: list[float] | None = None  # rad; default: the configuration at start
    target_deg: list[float] | None = None

    def shape(self, model: ModelFacts) -> TaskShape:
        n = model.n
        return TaskShape(dim=n, trajectory_dim=n, gain_dim=n, target_joints=tuple(range(n)))

    def make(self, model: ModelFacts, trajectory: Trajectory) -> PostureTask:
        return PostureTask(self.name, n=model.n, kp=self.kp, kd=self.kd, trajectory=trajectory,
                           target=self.target_rad())


@register_task_type
class JointsTaskSpec(_JointSpaceSpec):
    """A subset of joints, by name (``joint1`` .. ``joint7``)."""

    type: Literal["joints"]
    joints: Annotated[list[str], Field(min_length=1)]
    target: list[float] | None = None
    target_deg: list[float] | None = None

    def shape(self, model: ModelFacts) -> TaskShape:
        for k, j in enumerate(self.joints):
            if j not in model.joint_index:
                raise SpecProblem(("joints", k), unknown("joint", j, model.joint_names))
        if (twice := repeated(self.joints)) is not None:
            first, k = twice
            raise SpecProblem(("joints", k), f"joint {self.joints[k]!r} is listed twice "
                              f"(also joints[{first}])")
        d = len(self.joints)
        return TaskShape(dim=d, trajectory_dim=d, gain_dim=d,
                         target_joints=tuple(model.joint_index[j] for j in self.joints))

    def make(self, model: ModelFacts, trajectory: Trajectory) -> JointTask:
        return JointTask(self.name, joints=[model.joint_index[j] for j in self.joints], kp=self.kp,
                         kd=self.kd, trajectory=trajectory, target=self.target_rad())
