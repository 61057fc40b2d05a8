"""The record of one run: preallocated per-tick numpy arrays, filled without any I/O.

One array per registered signal (:data:`hqp_bench.signals.registry.SIGNALS`: its name, shape,
dtype and initial value); :meth:`Trace.record` copies the signals that ``read`` a field of the
controller's tick output, the run loop writes the others.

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
from typing import Any, Protocol

import numpy as np

from hqp_bench.signals.events import Event
from hqp_bench.signals.registry import SIGNALS

_ALIGN = 64


def _layout(N: int, n: int, T: int) -> dict[str, tuple[int, str, tuple[int, ...]]]:
    """Offset, dtype and shape of every per-tick array inside one buffer."""
    out, off = {}, 0
    for name, sig in SIGNALS.items():
        trail = sig.shape
        shape = (N,) if trail == "" else (N, {"n": n, "T": T}.get(trail, trail))  # type: ignore[arg-type]
        out[name] = (off, sig.dtype, shape)
        nbytes = int(np.prod(shape)) * np.dtype(sig.dtype).itemsize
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
    # one array per registered signal (hqp_bench.signals.registry.SIGNALS), set in
    # __post_init__: trace.t, trace.q, trace.tau, trace.beta, ...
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
        self._bind_reads()

    def _bind_reads(self) -> None:
        """The arrays Trace.record fills from a tick's output, by the fields the signals
        ``read`` (looked up once here, not per tick)."""
        reads = [sig for sig in SIGNALS.values() if sig.read]
        self._reads = [(getattr(self, sig.name), sig.read) for sig in reads if sig.shape != "T"]
        self._task_reads = [(getattr(self, sig.name), sig.read) for sig in reads
                            if sig.shape == "T"]
        self._held = [getattr(self, sig.name) for sig in SIGNALS.values() if sig.held
                      and sig.name != "stack_id"]

    def _map_arrays(self, buf: Any, lay: dict, fill: bool) -> None:
        for name, (off, dtype, shape) in lay.items():
            if name == "_size":
                continue
            count = int(np.prod(shape))
            arr = np.frombuffer(buf, dtype=dtype, count=count, offset=off).reshape(shape)
            if fill:
                arr[...] = SIGNALS[name].init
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
        out._bind_reads()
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
    def record(self, i: int, t: float, q: np.ndarray, qd: np.ndarray, out: Any,
               tau_applied: np.ndarray, saturated: bool) -> None:
        """Store tick i: the measured state and the drive's values given here, the signals
        that ``read`` a field of ``out`` (a :class:`~hqp_bench.control.output.ControlOutput`)
        from it, and the stack's index. No allocation beyond the diagnostics dicts."""
        self.t[i] = t
        self.q[i] = q
        self.qd[i] = qd
        self.tau_applied[i] = tau_applied
        self.saturated[i] = saturated
        for arr, attr in self._reads:
            arr[i] = getattr(out, attr)
        idx = self._task_index
        for arr, attr in self._task_reads:
            row = arr[i]
            for name, v in getattr(out, attr).items():
                j = idx.get(name)
                if j is not None:
                    row[j] = v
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
        command; the ``held`` signals (the running step's stack, status, fallback) keep the
        previous row's value, the others stay unwritten (no solve time: NaN; no QPs)."""
        self.t[i] = t
        self.q[i] = q
        self.qd[i] = qd
        self.tau[i] = tau
        self.tau_applied[i] = tau_applied
        self.saturated[i] = saturated
        if i > 0:
            self.stack_id[i] = self.stack_id[i - 1]
            for arr in self._held:
                arr[i] = arr[i - 1]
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
