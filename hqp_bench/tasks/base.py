"""What every task is: robot state in, acceleration-level rows out.

A task of dimension m produces ``TaskRows(J, J̇q̇, lower, upper)`` meaning
``lower <= J q̈ + J̇ q̇ <= upper`` (the constraint lines of eq. 8). The controller turns them
into an HQP :class:`~hqp_bench.qp.hqp.Level` on q̈ by moving ``J̇ q̇`` to the bounds.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from hqp_bench.qp.problem import Level
from hqp_bench.model.robot import RobotModel
from hqp_bench.trajectory import Hold, Trajectory


@dataclass
class TaskRows:
    """``lower <= J q̈ + Jdqd <= upper``; an equality task passes one array as both bounds."""

    J: np.ndarray
    Jdqd: np.ndarray
    lower: np.ndarray
    upper: np.ndarray

    @property
    def m(self) -> int:
        return self.J.shape[0]

    def level(self, name: str = "") -> Level:
        """The HQP level on q̈: ``lower - J̇q̇ <= J q̈ <= upper - J̇q̇`` (eq. 8).

        Validated (shapes, finite J, lower <= upper): a task that produces NaN is named in the
        error instead of surfacing later as a failed solve. An equality task (``lower`` and
        ``upper`` the same array) takes the cheap :meth:`Level.equality` path.
        """
        if self.lower is self.upper:
            return Level.equality(self.J, self.lower - self.Jdqd, name)
        return Level(self.J, self.lower - self.Jdqd, self.upper - self.Jdqd, name)


class Task(ABC):
    """A named task. ``start`` fixes its reference origin; ``rows`` is called once per tick.

    ``dim`` is the number of rows the task gives (the controller sizes its row buffers by it);
    ``error`` is the task-space error of the last ``rows`` / ``write_rows`` call (the compiled
    row assembly writes it into one buffer, overwritten by the next call).
    """

    name: str
    dim: int

    def __init__(self, name: str) -> None:
        self.name = name
        self.error = np.zeros(0)  # task-space error of the last ``rows`` call

    @property
    def error(self) -> np.ndarray:
        """The task-space error of the last ``rows`` / ``write_rows`` call (assign a new
        array to change it: :attr:`error_norm` keeps the norm of the one assigned)."""
        return self._error

    @error.setter
    def error(self, e: np.ndarray) -> None:
        self._error = e
        self._error_norm: float | None = None  # taken when asked (error_norm)

    def set_error(self, e: np.ndarray, norm: float) -> None:
        """The error with its norm, as the compiled row assembly gives both."""
        self._error = e
        self._error_norm = norm

    def start(self, robot: RobotModel, t: float) -> None:
        """Called when the controller starts (or the task is first used) at time t."""

    @abstractmethod
    def rows(self, robot: RobotModel, t: float) -> TaskRows:
        """Acceleration-level rows at the robot model's current state and time t."""

    def write_rows(self, robot: RobotModel, t: float, A: np.ndarray, lower: np.ndarray,
                   upper: np.ndarray) -> None:
        """The rows as an HQP level, ``lower <= A q̈ <= upper`` (``J̇q̇`` moved to the bounds,
        eq. 8), written into views of the compiled core's row buffer (``A`` (m, n)).

        The default takes them from :meth:`rows`; a task type may assemble them with the
        compiled core instead (``hqp_bench.kernels.rows``), tested against :meth:`rows`.
        """
        rows = self.rows(robot, t)
        if rows.J.shape != A.shape:
            raise ValueError(f"task {self.name!r}: rows() gave a {rows.J.shape[0]}x"
                             f"{rows.J.shape[1]} J; its dim is {self.dim} rows of {A.shape[1]}")
        A[:] = rows.J
        np.subtract(rows.lower, rows.Jdqd, out=lower)
        np.subtract(rows.upper, rows.Jdqd, out=upper)

    @property
    def error_norm(self) -> float:
        """``‖error‖``, the trace's task-error column."""
        norm = self._error_norm
        if norm is None:
            e = self._error
            norm = self._error_norm = math.sqrt(float(e @ e)) if e.size else 0.0
        return norm

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, dim={self.dim})"


def as_gain(value: float | np.ndarray, dim: int, what: str) -> np.ndarray:
    """A scalar or per-axis gain as a (dim,) array of finite non-negative values."""
    arr = np.broadcast_to(np.asarray(value, dtype=float), (dim,)).copy()
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"{what} must be finite and non-negative, got {value!r}")
    return arr


class GainRow:
    """``task.kp`` / ``task.kd`` of a task that keeps its gains as one (2, dim) array
    ``task._gains`` = (kp, kd), which the compiled row assembly reads whole: a view of row
    ``row``; assigning writes into it (validated like the constructor's gains)."""

    def __init__(self, row: int) -> None:
        self.row = row

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, task: "Task | None", owner: type | None = None):
        return self if task is None else task._gains[self.row]

    def __set__(self, task: "Task", value: float | np.ndarray) -> None:
        gains = task._gains[self.row]
        gains[:] = as_gain(value, gains.size, f"task {task.name!r}: {self.name}")


def pd_gains(kp: float | np.ndarray, kd: float | np.ndarray | None, dim: int,
             name: str) -> np.ndarray:
    """(kp, kd) as one (2, dim) array; kd defaults to critical damping ``2 sqrt(kp)``."""
    kp_ = as_gain(kp, dim, f"task {name!r}: kp")
    return np.array([kp_, as_gain(2.0 * np.sqrt(kp_) if kd is None else kd, dim, f"task {name!r}: kd")])


class TracksSiteTarget:
    """Mixed into a task that tracks a target of a site: the trace records that target
    (``target_pos``, world frame, updated by the task each tick; ``target_rotation``, the held
    orientation, or None for a position-only task) as the end-effector target of a run."""

    site: str
    target_pos: np.ndarray
    #: the task's target is a full pose (position and orientation): a run's end-effector
    #: diagnostics follow the first such task of its scenario
    pose_target: ClassVar[bool] = False

    @property
    def target_rotation(self) -> np.ndarray | None:
        return None


class SiteTask3(Task):
    """A 3-row task on a site that PD-tracks a 3-D trajectory offset (the position and the
    orientation tasks): ``a = a_ref + kd (v_ref - J q̇) + kp e`` (the paper's eq. 6 rows)."""

    dim = 3

    kp = GainRow(0)
    kd = GainRow(1)

    def __init__(self, name: str, site: str = "ee", kp: float | np.ndarray = 400.0,
                 kd: float | np.ndarray | None = None, trajectory: Trajectory | None = None) -> None:
        super().__init__(name)
        self.site = site
        self._gains = pd_gains(kp, kd, 3, name)  # (kp, kd): task.kp, task.kd are its rows
        self.trajectory = trajectory if trajectory is not None else Hold(3)
        if self.trajectory.dim != 3:
            raise ValueError(f"task {name!r}: trajectory must be 3-D, got {self.trajectory.dim}")
