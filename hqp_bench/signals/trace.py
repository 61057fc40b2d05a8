"""The record of one run: preallocated per-tick numpy arrays, filled without any I/O.

Recording (MCAP), viewing (Rerun), metrics and regression comparison all read a
:class:`Trace`; none of them ever calls the controller.

While a run goes on, the loop hands the rows it has completed to its *listeners*
(:class:`TraceListener`: the MCAP recorder, a progress bar, a live viewer) in batches, between
two ticks. A trace can live in shared memory (``Trace(..., shared=True)``) so that a listener
in another process reads the rows where the loop wrote them (:meth:`Trace.share` /
:meth:`Trace.attach`; see :mod:`hqp_bench.runs.listeners`): the hand-off is then a few indices.
"""

from __future__ import annotations

import mmap
import os
import tempfile
import weakref
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from hqp_bench.signals.events import Event

if TYPE_CHECKING:  # a type hint only: reading a trace needs no controller
    from hqp_bench.control.controller import ControlOutput

# The per-tick arrays: name -> (trailing shape: "" scalar, "n" joints, "T" tasks or a number;
# dtype; initial value). Row i is tick i.
_FIELDS: dict[str, tuple[str | int, str, Any]] = {
    "t": ("", "f8", np.nan),
    "q": ("n", "f8", np.nan),
    "qd": ("n", "f8", np.nan),
    "tau": ("n", "f8", np.nan),  # torque commanded to the drives on this tick
    "tau_applied": ("n", "f8", np.nan),  # after the drive's saturation
    "saturated": ("", "?", False),  # any joint saturated on this tick
    "deadline_missed": ("", "?", False),  # the drive held the previous torque (realtime runs)
    "solve_time": ("", "f8", np.nan),  # seconds of wall clock in Controller.step (NaN: none ran)
    "n_qp": ("", "i4", 0),
    "status": ("", "u1", 0),
    "fallback": ("", "?", False),
    "beta": ("T", "f8", np.nan),  # (N, tasks), NaN where the task is not in use
    "task_error": ("T", "f8", np.nan),  # (N, tasks), NaN where not in use
    "ee_pos": (3, "f8", np.nan),
    "ee_quat": (4, "f8", np.nan),  # w, x, y, z
    "ee_target": (3, "f8", np.nan),
    "ee_target_quat": (4, "f8", np.nan),  # w, x, y, z (the EE task's held R_ref)
    "manipulability": ("", "f8", np.nan),
    "min_obstacle_distance": ("", "f8", np.nan),
    "stack_id": ("", "i4", 0),  # index into `stacks`
}
_ALIGN = 64


def _layout(N: int, n: int, T: int) -> dict[str, tuple[int, str, tuple[int, ...]]]:
    """Offset, dtype and shape of every per-tick array inside one buffer."""
    out, off = {}, 0
    for name, (trail, dtype, _) in _FIELDS.items():
        shape = (N,) if trail == "" else (N, {"n": n, "T": T}.get(trail, trail))  # type: ignore[arg-type]
        out[name] = (off, dtype, shape)
        nbytes = int(np.prod(shape)) * np.dtype(dtype).itemsize
        off += -(-nbytes // _ALIGN) * _ALIGN
    out["_size"] = (max(off, 1), "", ())
    return out


class _SharedBlock:
    """An anonymous memory file (memfd on Linux) mapped into this process; its descriptor can
    be passed to a child process (``subprocess.Popen(pass_fds=...)``), which maps it too."""

    def __init__(self, size: int) -> None:
        if hasattr(os, "memfd_create"):
            self.fd = os.memfd_create("hqp-bench-trace", os.MFD_CLOEXEC)
        else:  # pragma: no cover - non-Linux: an unlinked temporary file does the same
            self.fd = os.dup(tempfile.TemporaryFile().fileno())
        os.ftruncate(self.fd, size)
        self.size = size
        self.map = mmap.mmap(self.fd, size)
        weakref.finalize(self, os.close, self.fd)


@dataclass
class TraceShare:
    """What a process needs to map a shared trace (:meth:`Trace.attach`); picklable."""

    fd: int
    size: int
    layout: dict
    joint_names: list[str]
    task_names: list[str]
    capacity: int
    dt: float


@dataclass
class Trace:
    """Per-tick arrays of a run (row i is tick i); ``n_ticks`` rows are valid."""

    joint_names: list[str]
    task_names: list[str]
    capacity: int
    dt: float
    shared: bool = False  # allocate the arrays in memory another process can map
    t: np.ndarray = field(init=False)
    q: np.ndarray = field(init=False)
    qd: np.ndarray = field(init=False)
    tau: np.ndarray = field(init=False)  # torque commanded to the drives (see _FIELDS)
    tau_applied: np.ndarray = field(init=False)
    saturated: np.ndarray = field(init=False)
    deadline_missed: np.ndarray = field(init=False)
    solve_time: np.ndarray = field(init=False)
    n_qp: np.ndarray = field(init=False)
    status: np.ndarray = field(init=False)
    fallback: np.ndarray = field(init=False)
    beta: np.ndarray = field(init=False)
    task_error: np.ndarray = field(init=False)
    ee_pos: np.ndarray = field(init=False)
    ee_quat: np.ndarray = field(init=False)
    ee_target: np.ndarray = field(init=False)
    ee_target_quat: np.ndarray = field(init=False)  # w, x, y, z (the EE task's R_ref)
    manipulability: np.ndarray = field(init=False)
    min_obstacle_distance: np.ndarray = field(init=False)
    stack_id: np.ndarray = field(init=False)
    stacks: list[tuple[str, ...]] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    meta: dict = field(default_factory=dict)
    n_ticks: int = 0
    interrupted: bool = False
    error: str = ""
    wall_time: float = 0.0  # s of wall clock from the first tick to the listeners' close

    def __post_init__(self) -> None:
        N, n, T = self.capacity, len(self.joint_names), len(self.task_names)
        lay = _layout(N, n, T)
        size = lay["_size"][0]
        self._block = _SharedBlock(size) if self.shared else None
        buf = self._block.map if self._block is not None else bytearray(size)
        self._map_arrays(buf, lay, fill=True)
        self._task_index = {name: i for i, name in enumerate(self.task_names)}
        self._stack_index: dict[tuple[str, ...], int] = {}

    def _map_arrays(self, buf: Any, lay: dict, fill: bool) -> None:
        for name, (off, dtype, shape) in lay.items():
            if name == "_size":
                continue
            count = int(np.prod(shape))
            arr = np.frombuffer(buf, dtype=dtype, count=count, offset=off).reshape(shape)
            if fill:
                arr[...] = _FIELDS[name][2]
            setattr(self, name, arr)

    # -- sharing with another process
    def share(self) -> TraceShare:
        """The descriptor of this (``shared=True``) trace's memory, for :meth:`attach`."""
        if self._block is None:
            raise ValueError("this trace is not in shared memory (create it with shared=True)")
        n, T = len(self.joint_names), len(self.task_names)
        return TraceShare(self._block.fd, self._block.size, _layout(self.capacity, n, T),
                          list(self.joint_names), list(self.task_names), self.capacity, self.dt)

    @classmethod
    def attach(cls, share: TraceShare) -> "Trace":
        """A read-only view of a shared trace (in the process that received ``share.fd``).
        ``n_ticks``, ``stacks``, ``events`` and ``meta`` are this view's own: the feeder says
        how far the rows are complete and sends the list entries."""
        out = cls.__new__(cls)
        out.joint_names, out.task_names = list(share.joint_names), list(share.task_names)
        out.capacity, out.dt, out.shared = share.capacity, share.dt, True
        out.stacks, out.events, out.meta = [], [], {}
        out.n_ticks, out.interrupted, out.error, out.wall_time = 0, False, "", 0.0
        out._block = None
        out._map_arrays(mmap.mmap(share.fd, share.size, access=mmap.ACCESS_READ),
                        share.layout, fill=False)
        out._task_index = {name: i for i, name in enumerate(out.task_names)}
        out._stack_index = {}
        return out

    def __getstate__(self) -> dict:  # pickles as plain arrays; the memory block stays here
        state = dict(self.__dict__)
        state["_block"] = None
        state["shared"] = False
        for key, val in state.items():
            if isinstance(val, np.ndarray) and not val.flags.owndata:
                state[key] = np.array(val)
        return state

    # -- filling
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

    def record_without_step(self, i: int, t: float, q: np.ndarray, qd: np.ndarray,
                            tau: np.ndarray, tau_applied: np.ndarray, saturated: bool) -> None:
        """Store tick i of a realtime run on which no controller step was released (the
        controller was still busy with an earlier tick's): the measured state and the drive's
        command; no solve time (NaN), no QPs, task diagnostics NaN, the running step's stack."""
        self.t[i] = t
        self.q[i] = q
        self.qd[i] = qd
        self.tau[i] = tau
        self.tau_applied[i] = tau_applied
        self.saturated[i] = saturated
        if i > 0:
            self.stack_id[i] = self.stack_id[i - 1]
            self.status[i] = self.status[i - 1]
            self.fallback[i] = self.fallback[i - 1]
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


class TraceListener(Protocol):
    """Something that reads a run's trace while the loop fills it (recorder, progress bar,
    live viewer). ``sim.run`` calls, always in this order and never inside a control step:

    * ``start(trace)`` once, before the first tick (the trace is empty);
    * ``rows(trace, start, stop)`` every batch: rows ``[start, stop)`` are complete (also their
      kinematic diagnostics), ``trace.n_ticks == stop``, ``trace.events`` holds every event up
      to row ``stop - 1`` and ``trace.stacks`` every stack a row refers to;
    * ``close(trace, interrupted, error)`` once, however the run ends (normal end, Ctrl-C,
      an exception), after the last ``rows`` call.

    A listener never writes into the trace. A listener that needs the rows in another process
    sets ``needs_shared_trace = True`` (the loop then allocates the trace with
    ``shared=True``); :class:`hqp_bench.runs.listeners.ProcessListener` is that adapter.
    """

    def start(self, trace: Trace) -> None: ...

    def rows(self, trace: Trace, start: int, stop: int) -> None: ...

    def close(self, trace: Trace, interrupted: bool, error: str) -> None: ...
