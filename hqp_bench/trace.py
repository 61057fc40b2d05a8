"""The record of one run: preallocated per-tick numpy arrays, filled without any I/O.

Recording (MCAP), viewing (Rerun), metrics and regression comparison all read a
:class:`Trace`; none of them ever calls the controller.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from hqp_bench.events import Event

if TYPE_CHECKING:  # a type hint only: reading a trace needs no controller
    from hqp_bench.controller import ControlOutput


@dataclass
class Trace:
    """Per-tick arrays of a run (row i is tick i); ``n_ticks`` rows are valid."""

    joint_names: list[str]
    task_names: list[str]
    capacity: int
    dt: float
    t: np.ndarray = field(init=False)
    q: np.ndarray = field(init=False)
    qd: np.ndarray = field(init=False)
    tau: np.ndarray = field(init=False)  # commanded torque (what the controller asked for)
    tau_applied: np.ndarray = field(init=False)  # after the drive's saturation
    saturated: np.ndarray = field(init=False)  # any joint saturated on this tick
    solve_time: np.ndarray = field(init=False)  # seconds of wall clock in Controller.step
    n_qp: np.ndarray = field(init=False)
    status: np.ndarray = field(init=False)
    fallback: np.ndarray = field(init=False)
    beta: np.ndarray = field(init=False)  # (N, tasks), NaN where the task is not in use
    task_error: np.ndarray = field(init=False)  # (N, tasks), NaN where not in use
    ee_pos: np.ndarray = field(init=False)
    ee_quat: np.ndarray = field(init=False)  # w, x, y, z
    ee_target: np.ndarray = field(init=False)
    manipulability: np.ndarray = field(init=False)
    min_obstacle_distance: np.ndarray = field(init=False)
    stack_id: np.ndarray = field(init=False)  # index into `stacks`
    stacks: list[tuple[str, ...]] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    meta: dict = field(default_factory=dict)
    n_ticks: int = 0
    interrupted: bool = False
    error: str = ""

    def __post_init__(self) -> None:
        N, n, T = self.capacity, len(self.joint_names), len(self.task_names)
        f = lambda *shape: np.full(shape, np.nan)  # noqa: E731
        self.t = f(N)
        self.q, self.qd, self.tau, self.tau_applied = f(N, n), f(N, n), f(N, n), f(N, n)
        self.saturated = np.zeros(N, dtype=bool)
        self.solve_time = f(N)
        self.n_qp = np.zeros(N, dtype=np.int32)
        self.status = np.zeros(N, dtype=np.uint8)
        self.fallback = np.zeros(N, dtype=bool)
        self.beta, self.task_error = f(N, T), f(N, T)
        self.ee_pos, self.ee_quat, self.ee_target = f(N, 3), f(N, 4), f(N, 3)
        self.manipulability, self.min_obstacle_distance = f(N), f(N)
        self.stack_id = np.zeros(N, dtype=np.int32)
        self._task_index = {name: i for i, name in enumerate(self.task_names)}
        self._stack_index: dict[tuple[str, ...], int] = {}

    def record(self, i: int, t: float, q: np.ndarray, qd: np.ndarray, out: ControlOutput,
               tau_applied: np.ndarray, saturated: bool) -> None:
        """Store tick i (no allocation beyond the diagnostics dicts)."""
        self.t[i] = t
        self.q[i] = q
        self.qd[i] = qd
        self.tau[i] = out.tau
        self.tau_applied[i] = tau_applied
        self.saturated[i] = saturated
        self.solve_time[i] = out.solve_time
        self.n_qp[i] = out.n_qp
        self.status[i] = int(out.status)
        self.fallback[i] = out.fallback
        idx = self._task_index
        for name, b in out.betas.items():
            j = idx.get(name)
            if j is not None:
                self.beta[i, j] = b
        for name, e in out.errors.items():
            j = idx.get(name)
            if j is not None:
                self.task_error[i, j] = e
        sid = self._stack_index.get(out.stack)
        if sid is None:
            sid = self._stack_index[out.stack] = len(self.stacks)
            self.stacks.append(out.stack)
        self.stack_id[i] = sid
        self.n_ticks = i + 1

    def truncated(self) -> "Trace":
        """A view with only the valid rows (arrays sliced, lists shared)."""
        out = Trace.__new__(Trace)
        out.__dict__.update(self.__dict__)
        N = self.n_ticks
        for key, val in self.__dict__.items():
            if isinstance(val, np.ndarray) and val.shape[:1] == (self.capacity,):
                setattr(out, key, val[:N])
        out.capacity = N
        return out

    def column(self, task: str, what: str = "beta") -> np.ndarray:
        """The β or error column of one task."""
        arr = self.beta if what == "beta" else self.task_error
        return arr[: self.n_ticks, self._task_index[task]]
