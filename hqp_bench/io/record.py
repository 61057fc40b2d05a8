"""Recording a run to MCAP (ROS 2 CDR messages) and loading it back as a :class:`Trace`.

One file per run, zstd-compressed chunks, ``ros2`` profile, ``ros2msg`` schemas and ``cdr``
messages, so Foxglove, Rerun (``rerun logs/x.mcap``) and ``mcap-ros2-support`` read it as they
read a rosbag2 recording. Topics (one message per tick unless said otherwise):

==================  ===================================  ========================================
topic               type                                 content
==================  ===================================  ========================================
/joint_states       sensor_msgs/msg/JointState           q, q̇, commanded τ
/hqp/status         hqp_bench_msgs/msg/ControllerStatus  stack, β, task errors, solver diagnostics
/hqp/ee_pose        geometry_msgs/msg/PoseStamped        end-effector pose (controller's model)
/hqp/ee_target      geometry_msgs/msg/PoseStamped        EE target (ticks with an EE task only)
/hqp/events         hqp_bench_msgs/msg/Event             one message per controller event
==================  ===================================  ========================================

Header stamps and MCAP log times are *simulated* time since the start of the run (ns); the MCAP
``sequence`` of the per-tick topics is the tick index. The messages are packed from numpy
arrays directly (fixed layouts, vectorised over a batch of ticks), not through
``mcap_ros2``'s per-message encoder, and :func:`load` decodes them the same way.

Writing never happens inside the control step: :class:`McapRecorder` takes rows of a
:class:`~hqp_bench.signals.trace.Trace` in batches (``write_ticks``, waited for or queued), writes
them on its own thread (so a signal can never interrupt a half-written record), and is a
context manager whose exit always finishes the file, so an interrupted run
(KeyboardInterrupt, an exception, a signal turned into an exception by the caller) still
leaves a complete, indexed MCAP up to the last batch written. Nothing here installs signal
handlers. See docs/recording.md.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import io
import json
import math
import os
import struct
import subprocess
import sys
from pathlib import Path
from typing import Any, Iterator, Sequence

import numpy as np

from hqp_bench.signals.events import Event
from hqp_bench.signals.trace import Trace

__all__ = [
    "write_mcap", "McapRecorder", "recording", "load", "run_metadata", "provenance",
    "TOPIC_JOINT_STATES", "TOPIC_STATUS", "TOPIC_EVENTS", "TOPIC_EE_POSE", "TOPIC_EE_TARGET",
    "SCHEMAS",
]

TOPIC_JOINT_STATES = "/joint_states"
TOPIC_STATUS = "/hqp/status"
TOPIC_EVENTS = "/hqp/events"
TOPIC_EE_POSE = "/hqp/ee_pose"
TOPIC_EE_TARGET = "/hqp/ee_target"

METADATA_NAME = "hqp_bench"  # written when the first ticks are written (or at finish)
RUN_METADATA_NAME = "hqp_bench.run"  # written by finish(): n_ticks, stacks, interruption
FORMAT = "hqp_bench.mcap/1"
FRAME_ID = "world"

# --------------------------------------------------------------------------- message definitions
_SEP = "=" * 80 + "\n"

_TIME_MSG = "int32 sec\nuint32 nanosec\n"
_HEADER_MSG = (
    "# Standard metadata for higher-level stamped data types.\n"
    "builtin_interfaces/Time stamp\n"
    "string frame_id\n"
)
_HEADER_DEPS = (
    f"{_SEP}MSG: std_msgs/Header\n{_HEADER_MSG}"
    f"{_SEP}MSG: builtin_interfaces/Time\n{_TIME_MSG}"
)

JOINT_STATE_MSG = (
    "# State of a set of torque-controlled joints (ROS 2 sensor_msgs/msg/JointState).\n"
    "std_msgs/Header header\n"
    "string[] name\n"
    "float64[] position\n"
    "float64[] velocity\n"
    "float64[] effort\n"
)

CONTROLLER_STATUS_MSG = (
    "# Per-tick diagnostics of the hqp_bench hierarchical-QP inverse-dynamics controller.\n"
    "# header.stamp: simulated time since the start of the run.\n"
    "std_msgs/Header header\n"
    "# Tasks of this tick: the structural stack (highest priority first), then the tasks in use\n"
    "# outside it during a transition (being inserted or removed), in task-declaration order.\n"
    "string[] tasks\n"
    "# The first stack_size entries of tasks are the structural stack.\n"
    "uint32 stack_size\n"
    "# Activation beta of each entry of tasks (NaN: not in use this tick).\n"
    "float64[] activation\n"
    "# Task-error norm of each entry of tasks (NaN: not in use this tick).\n"
    "float64[] task_error\n"
    "# Number of QPs solved this tick.\n"
    "uint32 n_qp\n"
    "# Wall-clock time of the controller step [s].\n"
    "float64 solve_time\n"
    "# 0 solved, 1 max_iter, 2 infeasible, 3 numerical (hqp_bench.qp.problem.HQPStatus).\n"
    "uint8 status\n"
    "# The controller fell back to its safe torque this tick.\n"
    "bool fallback\n"
    "# At least one drive saturated this tick.\n"
    "bool saturated\n"
    "# Realtime runs: no new torque reached the drives by this tick's deadline, so they held the\n"
    "# previous one (always false in the default, unpaced simulation).\n"
    "bool deadline_missed\n"
    "# Yoshikawa manipulability of the EE Jacobian (NaN without an EE task).\n"
    "float64 manipulability\n"
    "# Smallest arm-obstacle distance [m] (NaN when there are no obstacles).\n"
    "float64 min_obstacle_distance\n"
    "# Torque after the drives' saturation [N m], joint order of /joint_states.\n"
    "float64[] effort_applied\n"
)

EVENT_MSG = (
    "# A controller event: transition_start, transition_end, task_inserted, task_removed,\n"
    "# fallback, recovered, saturation.\n"
    "std_msgs/Header header\n"
    "string kind\n"
    "string detail\n"
)

POSE_STAMPED_MSG = (
    "# A pose with reference coordinate frame and timestamp.\n"
    "std_msgs/Header header\n"
    "Pose pose\n"
)
_POSE_DEPS = (
    f"{_SEP}MSG: geometry_msgs/Pose\nPoint position\nQuaternion orientation\n"
    f"{_SEP}MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n"
    f"{_SEP}MSG: geometry_msgs/Quaternion\nfloat64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
)

#: schema name -> full ros2msg text (main definition, then its dependencies, ROS 2 style)
SCHEMAS: dict[str, str] = {
    "sensor_msgs/msg/JointState": JOINT_STATE_MSG + _HEADER_DEPS,
    "hqp_bench_msgs/msg/ControllerStatus": CONTROLLER_STATUS_MSG + _HEADER_DEPS,
    "hqp_bench_msgs/msg/Event": EVENT_MSG + _HEADER_DEPS,
    "geometry_msgs/msg/PoseStamped": POSE_STAMPED_MSG + _HEADER_DEPS + _POSE_DEPS,
}

_TOPICS = {
    TOPIC_JOINT_STATES: "sensor_msgs/msg/JointState",
    TOPIC_STATUS: "hqp_bench_msgs/msg/ControllerStatus",
    TOPIC_EE_POSE: "geometry_msgs/msg/PoseStamped",
    TOPIC_EE_TARGET: "geometry_msgs/msg/PoseStamped",
    TOPIC_EVENTS: "hqp_bench_msgs/msg/Event",
}


# --------------------------------------------------------------------------- CDR layouts
class _Layout:
    """A fixed little-endian CDR layout: template bytes and the offsets of numeric slots.

    Built field by field like a CDR writer (alignment relative to the byte after the 4-byte
    encapsulation header); numeric fields that change from message to message are named
    *slots*, so a batch of messages is a ``(n, size)`` uint8 array filled column-wise.
    """

    def __init__(self) -> None:
        self.buf = bytearray(b"\x00\x01\x00\x00")  # CDR_LE encapsulation
        self.slots: dict[str, tuple[int, np.dtype, int, bool]] = {}  # offset, dtype, count, seq

    def _align(self, n: int) -> None:
        pad = (-(len(self.buf) - 4)) % n
        self.buf += b"\x00" * pad

    def _prim(self, fmt: str, size: int, value: Any, slot: str | None, dtype: str) -> None:
        self._align(size)
        if slot is not None:
            self.slots[slot] = (len(self.buf), np.dtype(dtype), 1, False)
        self.buf += struct.pack("<" + fmt, value)

    def u8(self, value: int = 0, slot: str | None = None) -> None:
        self._prim("B", 1, value, slot, "u1")

    def u32(self, value: int = 0, slot: str | None = None) -> None:
        self._prim("I", 4, value, slot, "<u4")

    def i32(self, value: int = 0, slot: str | None = None) -> None:
        self._prim("i", 4, value, slot, "<i4")

    def f64(self, value: float = 0.0, slot: str | None = None) -> None:
        self._prim("d", 8, value, slot, "<f8")

    def string(self, s: str) -> None:
        data = s.encode()
        self.u32(len(data) + 1)
        self.buf += data + b"\x00"

    def strings(self, items: Sequence[str]) -> None:
        self.u32(len(items))
        for s in items:
            self.string(s)

    def f64_seq(self, count: int, slot: str) -> None:
        self.u32(count)
        if count:
            self._align(8)
        self.slots[slot] = (len(self.buf), np.dtype("<f8"), count, True)
        self.buf += b"\x00" * (8 * count)

    def header(self, frame_id: str = FRAME_ID) -> None:
        self.i32(0, "sec")
        self.u32(0, "nanosec")
        self.string(frame_id)

    @property
    def size(self) -> int:
        return len(self.buf)

    # -- batch encode / decode
    def fill(self, n: int, values: dict[str, np.ndarray]) -> np.ndarray:
        """``n`` messages as an ``(n, size)`` uint8 array; ``values[slot]``: (n,) or (n, count)."""
        out = np.empty((n, self.size), dtype=np.uint8)
        out[:] = np.frombuffer(bytes(self.buf), dtype=np.uint8)
        for name, (off, dt, count, _) in self.slots.items():
            if count == 0:
                continue
            v = np.ascontiguousarray(np.asarray(values[name]).reshape(n, count), dtype=dt)
            out[:, off:off + dt.itemsize * count] = v.view(np.uint8).reshape(n, -1)
        return out

    def extract(self, rows: np.ndarray, name: str) -> np.ndarray:
        """Slot ``name`` of an ``(n, size)`` uint8 array: (n,) or (n, count)."""
        off, dt, count, seq = self.slots[name]
        raw = np.ascontiguousarray(rows[:, off:off + dt.itemsize * count])
        vals = raw.view(dt).reshape(len(rows), count).astype(dt.newbyteorder("="))
        return vals if seq else vals[:, 0]


def _joint_state_layout(names: Sequence[str]) -> _Layout:
    lay = _Layout()
    lay.header()
    lay.strings(list(names))
    n = len(names)
    lay.f64_seq(n, "position")
    lay.f64_seq(n, "velocity")
    lay.f64_seq(n, "effort")
    return lay


def _status_layout(tasks: Sequence[str], stack_size: int, n_joints: int,
                   frame_id: str = FRAME_ID) -> _Layout:
    lay = _Layout()
    lay.header(frame_id)
    lay.strings(list(tasks))
    lay.u32(stack_size)
    lay.f64_seq(len(tasks), "activation")
    lay.f64_seq(len(tasks), "task_error")
    lay.u32(0, "n_qp")
    lay.f64(0.0, "solve_time")
    lay.u8(0, "status")
    lay.u8(0, "fallback")
    lay.u8(0, "saturated")
    lay.u8(0, "deadline_missed")  # in the padding before the next float64: same size as before
    lay.f64(0.0, "manipulability")
    lay.f64(0.0, "min_obstacle_distance")
    lay.f64_seq(n_joints, "effort_applied")
    return lay


def _pose_layout(frame_id: str = FRAME_ID) -> _Layout:
    lay = _Layout()
    lay.header(frame_id)
    for name in ("px", "py", "pz", "qx", "qy", "qz", "qw"):
        lay.f64(0.0, name)
    return lay


def _encode_event(sec: int, nanosec: int, kind: str, detail: str) -> bytes:
    lay = _Layout()
    lay.i32(sec)
    lay.u32(nanosec)
    lay.string(FRAME_ID)
    lay.string(kind)
    lay.string(detail)
    return bytes(lay.buf)


def _stamps(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Seconds -> (ns int64, sec int32, nanosec uint32); negative or NaN times are an error."""
    t = np.asarray(t, dtype=float)
    if not np.all(np.isfinite(t)) or (t.size and t.min() < 0):
        raise ValueError("tick times must be finite and >= 0 to be recorded")
    ns = np.round(t * 1e9).astype(np.int64)
    return ns, (ns // 1_000_000_000).astype(np.int32), (ns % 1_000_000_000).astype(np.uint32)


# --------------------------------------------------------------------------- metadata
def _jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, (set, frozenset, tuple)):
        return list(x)
    return str(x)


def _git_commit() -> str:
    """``git rev-parse HEAD`` of the source checkout (``-dirty`` if tracked files changed);
    "" when not run from a checkout or git is unavailable. Never raises."""
    from hqp_bench.resources import checkout_root

    root = checkout_root()
    if root is None:  # an installed copy: no checkout of ours
        return ""
    try:
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=2.0, check=False)
        commit = out.stdout.strip() if out.returncode == 0 else ""
        if commit:
            dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                    "--untracked-files=no"], capture_output=True, text=True,
                                   timeout=2.0, check=False)
            if dirty.returncode == 0 and dirty.stdout.strip():
                commit += "-dirty"
        return commit
    except (OSError, subprocess.SubprocessError):
        return ""


def _dist_version(name: str) -> str:
    try:
        from importlib.metadata import version

        return version(name)
    except Exception:  # noqa: BLE001 - a missing package is "unknown", never an error
        return ""


_RESERVED = {"format", "hqp_bench_version", "git_commit", "mujoco_version", "proxsuite_version",
             "python_version", "command_line", "created_utc", "joint_names", "task_names", "dt",
             "meta_encoding"}


def provenance() -> dict[str, str]:
    """Versions, git commit, command line and creation time (the fixed part of the
    ``hqp_bench`` metadata record; computed once, when a recorder is created)."""
    import hqp_bench

    try:
        import mujoco

        mj_version = mujoco.__version__
    except Exception:  # noqa: BLE001
        mj_version = ""
    return {
        "format": FORMAT,
        "hqp_bench_version": getattr(hqp_bench, "__version__", ""),
        "git_commit": _git_commit(),
        "mujoco_version": mj_version,
        "proxsuite_version": _dist_version("proxsuite"),
        "python_version": sys.version.split()[0],
        "command_line": json.dumps(list(sys.argv)),
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }


_provenance = provenance


def run_metadata(joint_names: Sequence[str], task_names: Sequence[str], dt: float,
                 meta: dict | None = None, prov: dict[str, str] | None = None) -> dict[str, str]:
    """The ``hqp_bench`` MCAP metadata record: provenance, the run's layout and ``meta``.

    ``meta`` values are stored as-is when they are strings (so a scenario's YAML text reads
    naturally in Foxglove/Rerun) and as JSON otherwise; ``meta_encoding`` says which, so
    :func:`load` gives the dict back. Keys that clash with the record's own get a ``meta.``
    prefix.
    """
    rec = dict(prov if prov is not None else provenance())
    rec.update({
        "joint_names": json.dumps(list(joint_names)),
        "task_names": json.dumps(list(task_names)),
        "dt": repr(float(dt)),
    })
    encoding: dict[str, list[str]] = {}
    for key, value in (meta or {}).items():
        key = str(key)
        stored = f"meta.{key}" if key in _RESERVED or key.startswith("meta.") else key
        if isinstance(value, str):
            rec[stored] = value
            encoding[stored] = [key, "text"]
        else:
            rec[stored] = json.dumps(value, default=_jsonable)
            encoding[stored] = [key, "json"]
    rec["meta_encoding"] = json.dumps(encoding)
    return rec


def _meta_from_record(rec: dict[str, str]) -> dict:
    try:
        encoding = json.loads(rec.get("meta_encoding", "{}"))
    except json.JSONDecodeError:
        encoding = {}
    meta: dict = {}
    for stored, (key, how) in encoding.items():
        if stored not in rec:
            continue
        if how == "json":
            try:
                meta[key] = json.loads(rec[stored])
            except json.JSONDecodeError:
                meta[key] = rec[stored]
        else:
            meta[key] = rec[stored]
    return meta


# --------------------------------------------------------------------------- writer
class McapRecorder:
    """Writes the rows of a :class:`Trace` to one MCAP file, batch by batch.

    Feed it from the run loop between ticks: ``write_ticks(trace)`` every N ticks writes the
    rows not yet written, 15-20 µs a tick, so every 200 ticks is a pause of ~3 ms (rarely tens
    of ms, when a chunk is compressed) between two control steps, never inside one. With
    ``background=True`` ``write_ticks`` only queues the row range and returns at once (the
    encoding then competes with the loop for the GIL, which shows up as jitter in measured
    solve times; the default keeps the loop waiting, so its timing is untouched).

    All writing happens on one private writer thread, even in the default (waiting) mode:
    Python raises the exceptions of signal handlers (KeyboardInterrupt for Ctrl-C, whatever
    the runner's SIGTERM handler raises) only in the main thread, so a signal can never cut a
    message record in half. One that arrives during ``write_ticks`` or :meth:`finish` is held
    back until that call's work is in the file, then re-raised.

    Rows ``[start, stop)`` must be complete when written (in ``sim.run`` a row is complete
    once the tick's kinematic diagnostics are stored, i.e. after the ``trace.record`` call
    *and* the ``ee_*`` assignments). Use it as a context manager (or :func:`recording`): the
    exit always calls :meth:`finish`, also on an exception or KeyboardInterrupt, so the file is
    complete and indexed up to the last batch written.
    """

    def __init__(self, path: str | Path, meta: dict | None = None, *, background: bool = False,
                 chunk_size: int = 1 << 20, compression: str = "zstd",
                 provenance: dict[str, str] | None = None) -> None:
        from concurrent.futures import ThreadPoolExecutor

        from mcap.writer import CompressionType, Writer

        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}.get(compression)
        if comp is None:
            raise ValueError(f"compression must be zstd, lz4 or none, not {compression!r}")
        from hqp_bench.io.files import check_output_file, temp_path_for

        self.path = Path(path)
        check_output_file(self.path, "recording")  # its folder made and writable, not a folder
        self._meta = dict(meta or {})
        # git etc. now, not during the first batch; a recorder in a child process is given the
        # run's own (its command line is the run's, not the child's)
        self._provenance = dict(provenance) if provenance is not None else _provenance()
        # written under a name of this process's own, renamed to `path` by finish(): two runs
        # with the same --out never write into one file, and `path` is never half a file
        self.temp_path = temp_path_for(self.path)
        self._file = open(self.temp_path, "wb")
        try:
            self._writer = Writer(self._file, chunk_size=chunk_size, compression=comp)
            self._writer.start(profile="ros2", library=f"hqp_bench {_pkg_version()}")
            schema_ids = {name: self._writer.register_schema(name, "ros2msg", text.encode())
                          for name, text in SCHEMAS.items()}
            self._ch = {topic: self._writer.register_channel(topic, "cdr", schema_ids[name])
                        for topic, name in _TOPICS.items()}
        except BaseException:
            self._file.close()
            self.temp_path.unlink(missing_ok=True)
            raise
        self.background = background
        self._wrote_meta = False
        self._layout_key: tuple | None = None
        self._js_layout: _Layout | None = None
        self._pose_layout = _pose_layout()
        self._status_layouts: dict[tuple, _Layout] = {}
        self.ticks_written = 0  # rows handed to the recorder (queued or written)
        self._rows_done = 0  # rows encoded into the file (writer thread)
        self.events_written = 0
        self.finished = False
        self._trace: Trace | None = None
        self._last_t = -math.inf
        self._pending: list = []  # futures of background batches not yet checked
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="mcap-writer")

    @classmethod
    def for_trace(cls, path: str | Path, trace: Trace, meta: dict | None = None,
                  **kw: Any) -> "McapRecorder":
        """A recorder whose metadata holds ``trace.meta`` updated with ``meta``."""
        merged = dict(trace.meta)
        merged.update(meta or {})
        return cls(path, merged, **kw)

    # -- context manager
    def __enter__(self) -> "McapRecorder":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        interrupted = exc_type is not None and issubclass(exc_type, KeyboardInterrupt)
        error = "" if exc_type is None else f"{exc_type.__name__}: {exc}"
        self.finish(interrupted=interrupted or None, error=error or None)

    # -- as a TraceListener of the loop (hqp_bench.signals.trace.TraceListener; in a child process via
    #    hqp_bench.runs.listeners.ProcessListener, see hqp_bench.runs.runner)
    def start(self, trace: Trace) -> None:
        """Nothing to do before the first tick (the file was opened by the constructor)."""

    def rows(self, trace: Trace, start: int, stop: int) -> None:
        """Write rows ``[start, stop)`` and the events up to the last of them."""
        self.write_ticks(trace, start, stop, events=trace.events)

    def close(self, trace: Trace, interrupted: bool, error: str) -> None:
        """Write the remaining rows and events, the run record and the summary; finish."""
        self.finish(trace, interrupted=interrupted, error=error)

    # -- feeding
    def write_ticks(self, trace: Trace, start: int | None = None, stop: int | None = None,
                    events: Sequence[Event] | None = None) -> int:
        """Write rows ``[start, stop)`` of ``trace`` (default: from the first row not yet
        written to ``trace.n_ticks``) and the ``events`` (default ``trace.events``) not yet
        written whose time is not after the last row. Returns the number of rows."""
        if self.finished:
            raise RuntimeError(f"recorder for {self.path} is already finished")
        self._check_pending()
        start = self.ticks_written if start is None else int(start)
        stop = trace.n_ticks if stop is None else int(stop)
        if stop <= start:
            return 0
        ev = None if events is None else list(events)
        fut = self._pool.submit(self._write, trace, start, stop, ev)
        self.ticks_written = max(self.ticks_written, stop)
        if self.background:
            self._pending.append(fut)
        else:
            with self._naming_the_file():
                _wait(fut)
        return stop - start

    @contextlib.contextmanager
    def _naming_the_file(self) -> Iterator[None]:
        """An OSError of the writing (a full disk) names the recording, not a bare errno."""
        try:
            yield
        except OSError as exc:
            if exc.filename is not None:
                raise
            raise OSError(exc.errno, exc.strerror or str(exc), str(self.path)) from None

    def finish(self, trace: Trace | None = None, *, interrupted: bool | None = None,
               error: str | None = None) -> None:
        """Write what is pending (and the remaining rows and events of ``trace`` if given),
        the ``hqp_bench.run`` record, the MCAP summary and footer; close the file. Idempotent.
        Raises the error of a failed background batch (the file is finished anyway)."""
        if self.finished:
            return
        self.finished = True
        try:
            with self._naming_the_file():
                _wait(self._pool.submit(self._finish, trace, interrupted, error))
        finally:
            self._pool.shutdown(wait=True)
            try:
                if not self._file.closed:
                    self._file.close()  # (its last flush fails again on a full disk)
            except OSError:
                pass
            finally:
                # the file takes its name also when finishing failed (a full disk): what was
                # written is readable as a truncated recording, never left under a temporary name
                os.replace(self.temp_path, self.path)
        self._check_pending()

    # -- internals (all run on the writer thread)
    def _check_pending(self) -> None:
        done = [f for f in self._pending if f.done()]
        self._pending = [f for f in self._pending if not f.done()]
        for f in done:
            exc = f.exception()
            if exc is not None:
                self._pending = []
                raise RuntimeError(f"writing {self.path} failed in the background") from exc

    def _finish(self, trace: Trace | None, interrupted: bool | None, error: str | None) -> None:
        failed = [f.exception() for f in self._pending if f.exception() is not None]
        try:
            if not failed:
                if trace is not None:
                    if trace.n_ticks > self._rows_done:
                        self._write(trace, self._rows_done, trace.n_ticks, None)
                    self._write_events(trace.events, upto=math.inf)
                elif self._trace is not None:
                    self._write_events(self._trace.events, upto=self._last_t)
        finally:
            tr = trace if trace is not None else self._trace
            if not self._wrote_meta:
                names = (tr.joint_names, tr.task_names, tr.dt) if tr is not None else ([], [], 0.0)
                self._write_meta(*names)
            run = {
                "n_ticks": str(self._rows_done),
                "n_events": str(self.events_written),
                "interrupted": json.dumps(bool(interrupted if interrupted is not None
                                               else getattr(tr, "interrupted", False))),
                "error": error if error is not None else getattr(tr, "error", ""),
                "stacks": json.dumps([list(x) for x in tr.stacks] if tr is not None else []),
                "finished_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            }
            if failed:
                run["error"] = (run["error"] + "; " if run["error"] else "") + \
                    f"a batch failed to be written: {failed[0]!r}"
            self._writer.add_metadata(RUN_METADATA_NAME, run)
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()

    def _write_meta(self, joint_names, task_names, dt) -> None:
        self._writer.add_metadata(METADATA_NAME, run_metadata(joint_names, task_names, dt,
                                                              self._meta, self._provenance))
        self._wrote_meta = True

    def _write_events(self, events: Sequence[Event], upto: float) -> None:
        add = self._writer.add_message
        ch = self._ch[TOPIC_EVENTS]
        for ev in list(events)[self.events_written:]:
            if ev.t > upto:
                break
            ns = int(round(max(float(ev.t), 0.0) * 1e9))
            add(ch, ns, _encode_event(ns // 1_000_000_000, ns % 1_000_000_000,
                                      str(ev.kind), str(ev.detail)), ns,
                self.events_written)
            self.events_written += 1

    def _write(self, trace: Trace, start: int, stop: int, events: Sequence[Event] | None) -> None:
        self._trace = trace
        if not self._wrote_meta:
            merged = dict(trace.meta)
            merged.update(self._meta)
            self._meta = merged
            self._write_meta(trace.joint_names, trace.task_names, trace.dt)
        if start > self._rows_done:
            raise ValueError(f"{self.path}: rows {self._rows_done}..{start - 1} were never "
                             f"written; batches must follow each other")
        start = self._rows_done  # rows already in the file are not written twice
        if stop <= start:
            return
        self._encode_and_add(trace, start, stop)
        self._rows_done = max(self._rows_done, stop)
        self._write_events(trace.events if events is None else events, upto=self._last_t)

    def _encode_and_add(self, tr: Trace, a: int, b: int) -> None:
        n = b - a
        sl = slice(a, b)
        ns, sec, nsec = _stamps(tr.t[sl])
        key = (tuple(tr.joint_names), tuple(tr.task_names))
        if self._layout_key is None:
            self._layout_key = key
            self._js_layout = _joint_state_layout(tr.joint_names)
        elif key != self._layout_key:
            raise ValueError("joint or task names changed between batches of one recording")
        nj = len(tr.joint_names)
        stamp = {"sec": sec, "nanosec": nsec}

        js = self._js_layout.fill(n, {**stamp, "position": tr.q[sl], "velocity": tr.qd[sl],
                                      "effort": tr.tau[sl]}).tobytes()
        js_size = self._js_layout.size

        status = self._encode_status(tr, a, b, nj, stamp)

        pl = self._pose_layout
        pos, quat = tr.ee_pos[sl], tr.ee_quat[sl]
        pose_ok = np.isfinite(pos).all(1) & np.isfinite(quat).all(1)
        pose = pl.fill(n, {**stamp, "px": pos[:, 0], "py": pos[:, 1], "pz": pos[:, 2],
                           "qx": quat[:, 1], "qy": quat[:, 2], "qz": quat[:, 3],
                           "qw": quat[:, 0]}).tobytes()
        tgt = tr.ee_target[sl]
        tgt_ok = np.isfinite(tgt).all(1)
        # The target's orientation (the EE task's held R_ref); the identity where the trace
        # has none (a hand-made trace, a recording from before the field existed).
        tq = getattr(tr, "ee_target_quat", None)
        tq = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)) if tq is None else tq[sl].copy()
        tq[~np.isfinite(tq).all(1)] = [1.0, 0.0, 0.0, 0.0]
        target = pl.fill(n, {**stamp, "px": tgt[:, 0], "py": tgt[:, 1], "pz": tgt[:, 2],
                             "qx": tq[:, 1], "qy": tq[:, 2], "qz": tq[:, 3],
                             "qw": tq[:, 0]}).tobytes()
        ps = pl.size

        add = self._writer.add_message
        c_js, c_st = self._ch[TOPIC_JOINT_STATES], self._ch[TOPIC_STATUS]
        c_pose, c_tgt = self._ch[TOPIC_EE_POSE], self._ch[TOPIC_EE_TARGET]
        ns_l = ns.tolist()
        pose_l, tgt_l = pose_ok.tolist(), tgt_ok.tolist()
        for j in range(n):
            t_ns = ns_l[j]
            seq = a + j
            add(c_js, t_ns, js[j * js_size:(j + 1) * js_size], t_ns, seq)
            add(c_st, t_ns, status[j], t_ns, seq)
            if pose_l[j]:
                add(c_pose, t_ns, pose[j * ps:(j + 1) * ps], t_ns, seq)
            if tgt_l[j]:
                add(c_tgt, t_ns, target[j * ps:(j + 1) * ps], t_ns, seq)
        if n:
            self._last_t = float(tr.t[b - 1])

    def _encode_status(self, tr: Trace, a: int, b: int, nj: int,
                       stamp: dict[str, np.ndarray]) -> list[bytes]:
        n = b - a
        T = len(tr.task_names)
        beta, err = tr.beta[a:b], tr.task_error[a:b]
        sid = np.asarray(tr.stack_id[a:b], dtype=np.int64)
        index = {name: k for k, name in enumerate(tr.task_names)}
        # Layout key per tick: (stack id, bitmask of tasks in use outside the stack).
        in_use = ~(np.isnan(beta) & np.isnan(err)) if T else np.zeros((n, 0), bool)
        stack_cols = {s: [index[name] for name in tr.stacks[s] if name in index]
                      for s in np.unique(sid).tolist()}
        extra = in_use.copy()
        for s, cols in stack_cols.items():
            rows = sid == s
            if cols:
                extra[np.ix_(rows, cols)] = False
        if T > 62:
            raise ValueError("more than 62 tasks are not supported by the recorder")
        bits = (extra.astype(np.int64) << np.arange(T, dtype=np.int64)).sum(1) if T else \
            np.zeros(n, np.int64)
        combos, inverse = np.unique(np.stack([sid, bits], axis=1), axis=0, return_inverse=True)
        inverse = inverse.reshape(-1)
        out: list[bytes] = [b""] * n
        for g_idx, (s, mask) in enumerate(combos.tolist()):
            rows = np.flatnonzero(inverse == g_idx)
            stack = [str(x) for x in tr.stacks[s]]
            extras = [tr.task_names[k] for k in range(T) if mask >> k & 1]
            tasks = stack + extras
            lkey = (tuple(tasks), len(stack), nj)
            lay = self._status_layouts.get(lkey)
            if lay is None:
                lay = self._status_layouts[lkey] = _status_layout(tasks, len(stack), nj)
            cols = [index.get(name, -1) for name in tasks]
            nan_col = np.full((len(rows), 1), np.nan)

            def pick(arr: np.ndarray) -> np.ndarray:
                sub = arr[rows]
                if not cols:
                    return np.zeros((len(rows), 0))
                return np.hstack([sub[:, [c]] if c >= 0 else nan_col for c in cols])

            g = lambda arr: np.asarray(arr[a:b])[rows]  # noqa: E731
            blob = lay.fill(len(rows), {
                "sec": stamp["sec"][rows], "nanosec": stamp["nanosec"][rows],
                "activation": pick(beta), "task_error": pick(err),
                "n_qp": g(tr.n_qp).astype(np.uint32),
                "solve_time": g(tr.solve_time),
                "status": g(tr.status).astype(np.uint8),
                "fallback": g(tr.fallback).astype(np.uint8),
                "saturated": g(tr.saturated).astype(np.uint8),
                "deadline_missed": g(tr.deadline_missed).astype(np.uint8),
                "manipulability": g(tr.manipulability),
                "min_obstacle_distance": g(tr.min_obstacle_distance),
                "effort_applied": g(tr.tau_applied),
            }).tobytes()
            size = lay.size
            for j, i in enumerate(rows.tolist()):
                out[i] = blob[j * size:(j + 1) * size]
        return out


def _wait(fut) -> Any:
    """The result of a writer-thread future. An exception raised in this (main) thread while
    waiting, i.e. by a signal handler, is held back until the work is done, then re-raised."""
    held: BaseException | None = None
    while True:
        try:
            result = fut.result()
            break
        except BaseException as exc:  # noqa: BLE001
            if fut.done():  # the work itself failed
                if held is not None:
                    raise held from exc
                raise
            held = exc if held is None else held
    if held is not None:
        raise held
    return result


def _pkg_version() -> str:
    import hqp_bench

    return getattr(hqp_bench, "__version__", "")


@contextlib.contextmanager
def recording(path: str | Path, meta: dict | None = None, **kw: Any) -> Iterator[McapRecorder]:
    """``with recording(path, meta) as rec: ... rec.write_ticks(trace) ...``: the file is
    finished (summary, index, footer) however the block ends; the exception propagates."""
    rec = McapRecorder(path, meta, **kw)
    try:
        yield rec
    except BaseException as exc:
        rec.finish(interrupted=isinstance(exc, KeyboardInterrupt),
                   error=f"{type(exc).__name__}: {exc}")
        raise
    else:
        rec.finish()


def write_mcap(trace: Trace, path: str | Path, meta: dict | None = None, **kw: Any) -> Path:
    """Write a whole (finished or truncated) trace to ``path``; ``meta`` is merged over
    ``trace.meta``. Returns the path."""
    rec = McapRecorder.for_trace(path, trace, meta, **kw)
    with rec:
        rec.write_ticks(trace, 0, trace.n_ticks, events=trace.events)
        rec.finish(trace)
    return rec.path


# --------------------------------------------------------------------------- reader
_MAGIC = b"\x89MCAP0\r\n"


def _check_file(path: Path) -> None:
    from hqp_bench.io.files import check_input_file

    check_input_file(path, "recording")  # a FIFO would block the read, /dev/zero never end
    with open(path, "rb") as f:
        head = f.read(8)
    if head != _MAGIC:
        raise ValueError(f"{path}: not an MCAP file (bad magic bytes {head[:8]!r})")


class _Raw:
    """Messages of one file grouped by topic: data (list of bytes) and log times."""

    def __init__(self) -> None:
        self.schemas: dict[int, Any] = {}
        self.channels: dict[int, Any] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.by_channel: dict[int, tuple[list, list]] = {}
        self.truncated = ""

    def add_chunk_records(self, data: bytes) -> None:
        """Walk the records of a decompressed chunk (messages fast, schemas/channels via mcap)."""
        from mcap.data_stream import ReadDataStream
        from mcap.records import Channel, Schema

        unpack = struct.unpack_from
        pos, end = 0, len(data)
        by = self.by_channel
        while pos + 9 <= end:
            op, length = unpack("<BQ", data, pos)
            body = pos + 9
            if body + length > end:  # the last record of a chunk cut off (a truncated file)
                break
            if op == 0x05:  # message
                cid, _seq, log_time = unpack("<HIQ", data, body)
                lst = by.get(cid)
                if lst is None:
                    lst = by[cid] = ([], [])
                lst[0].append(data[body + 22:body + length])
                lst[1].append(log_time)
            elif op == 0x03:
                s = Schema.read(ReadDataStream(io.BytesIO(data[body:body + length])))
                self.schemas[s.id] = s
            elif op == 0x04:
                c = Channel.read(ReadDataStream(io.BytesIO(data[body:body + length])))
                self.channels[c.id] = c
            pos = body + length


class _Corrupt(ValueError):
    """A recording whose bytes are not what was written (a chunk's CRC, a record's length)."""


def _chunk_data(compression: str, data: bytes, size: int, crc: int, where: str,
                partial: bool = False) -> bytes:
    """A chunk's records, decompressed; checked against the chunk's CRC of them (``crc`` 0:
    none was written). ``partial``: the chunk was cut off (a truncated file), so decompress
    what there is (zstd: up to its last complete block) and check nothing."""
    import zlib

    try:
        if compression == "zstd":
            import zstandard

            if partial:
                out = zstandard.ZstdDecompressor().decompressobj().decompress(data)
            else:
                out = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        elif compression == "lz4":
            if partial:
                return b""
            import lz4.frame

            out = lz4.frame.decompress(data)
        elif compression == "":
            out = data
        else:
            raise _Corrupt(f"{where} has an unknown compression {compression[:20]!r}")
    except _Corrupt:
        raise
    except Exception as exc:  # noqa: BLE001 - zstd / lz4 errors of damaged data
        if partial:
            return b""
        raise _Corrupt(f"{where} does not decompress ({type(exc).__name__}: "
                       f"{(str(exc).splitlines() or [''])[0]})") from None
    if not partial:
        if len(out) != size:
            raise _Corrupt(f"{where} decompresses to {len(out)} bytes, not the {size} it says")
        if crc and zlib.crc32(out) != crc:
            raise _Corrupt(f"{where} fails its CRC check (stored {crc:#010x}, computed "
                           f"{zlib.crc32(out):#010x}): the file is corrupt")
    return out


def _parse_chunk(body: bytes, where: str, partial: bool = False) -> bytes:
    """The records of a Chunk record's ``body`` (MCAP: start, end time, uncompressed size and
    CRC, compression, records), CRC-checked unless ``partial``."""
    if len(body) < 32:
        return b""
    size, crc = struct.unpack_from("<QI", body, 16)
    (n,) = struct.unpack_from("<I", body, 28)
    pos = 32 + n
    if pos + 8 > len(body):
        return b""
    compression = body[32:pos].decode("utf-8", "replace")
    (rec_len,) = struct.unpack_from("<Q", body, pos)
    data = body[pos + 8:pos + 8 + rec_len]
    if not partial and len(data) != rec_len:
        raise _Corrupt(f"{where} is shorter than its length says")
    return _chunk_data(compression, data, size, crc, where, partial=partial or len(data) < rec_len)


def _read_raw(path: Path) -> _Raw:
    """The messages, channels, schemas and metadata of a recording. Every chunk is checked
    against its CRC (a damaged chunk is a :class:`_Corrupt` ValueError, never garbage loaded
    as data). A file without a summary (unfinished: killed, cut off, a full disk) is read front
    to back, a chunk cut off in the middle up to its last complete record, and
    ``raw.truncated`` says where it ends."""
    from mcap.data_stream import ReadDataStream
    from mcap.reader import make_reader
    from mcap.records import Channel, Chunk, Metadata, Schema

    raw = _Raw()
    size = path.stat().st_size
    with open(path, "rb") as f:
        summary = None
        try:
            reader = make_reader(f)
            summary = reader.get_summary()
        except Exception:  # noqa: BLE001 - no footer/summary: fall back to a linear scan
            summary = None
        if summary is not None and summary.chunk_indexes:
            raw.schemas.update(summary.schemas)
            raw.channels.update(summary.channels)
            for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
                where = f"{path}: the chunk at byte {ci.chunk_start_offset}"
                if ci.chunk_start_offset + ci.chunk_length > size:
                    raise _Corrupt(f"{where} ends past the end of the file")
                f.seek(ci.chunk_start_offset)
                head = f.read(9)
                if len(head) < 9 or head[0] != 0x06 or \
                        struct.unpack_from("<Q", head, 1)[0] != ci.chunk_length - 9:
                    raise _Corrupt(f"{where} is not where the file's index says it is")
                try:
                    chunk = Chunk.read(ReadDataStream(f))
                except Exception as exc:  # noqa: BLE001
                    raise _Corrupt(f"{where} cannot be read ({type(exc).__name__})") from None
                raw.add_chunk_records(_chunk_data(chunk.compression, chunk.data,
                                                  chunk.uncompressed_size, chunk.uncompressed_crc,
                                                  where))
            try:
                for m in reader.iter_metadata():
                    raw.metadata[m.name] = dict(m.metadata)
            except Exception as exc:  # noqa: BLE001 - a damaged metadata record or index
                raise _Corrupt(f"{path}: the metadata cannot be read ({type(exc).__name__}): "
                               "the file is corrupt") from None
            return raw
        # No summary (an unfinished file): scan front to back, keep what is complete.
        if summary is not None:  # (a finished file without chunks: no tick was written)
            raw.schemas.update(summary.schemas)
            raw.channels.update(summary.channels)
        pos = 8
        try:
            f.seek(pos)
            while True:
                head = f.read(9)
                if len(head) < 9:
                    if head or pos < size:
                        raw.truncated = f"file is truncated at byte {size} (a record header cut off)"
                    else:
                        raw.truncated = "file ends without its summary (not finished)"
                    break
                op, length = struct.unpack("<BQ", head)
                body = f.read(min(length, size - pos - 9))
                cut = len(body) < length
                where = f"{path}: the chunk at byte {pos}"
                if op == 0x06:  # chunk
                    raw.add_chunk_records(_parse_chunk(body, where, partial=cut))
                elif cut:
                    pass
                elif op == 0x03:
                    sc = Schema.read(ReadDataStream(io.BytesIO(body)))
                    raw.schemas[sc.id] = sc
                elif op == 0x04:
                    c = Channel.read(ReadDataStream(io.BytesIO(body)))
                    raw.channels[c.id] = c
                elif op == 0x0C:
                    m = Metadata.read(ReadDataStream(io.BytesIO(body)))
                    raw.metadata[m.name] = dict(m.metadata)
                elif op == 0x05 and len(body) >= 22:  # a message outside chunks
                    cid, _seq, log_time = struct.unpack_from("<HIQ", body, 0)
                    lst = raw.by_channel.setdefault(cid, ([], []))
                    lst[0].append(body[22:])
                    lst[1].append(log_time)
                elif op in (0x0F, 0x02):  # data end, footer: the end of the data
                    if summary is None:  # there is a footer, but its summary did not read
                        raw.truncated = ("file has no readable summary (not finished, or damaged "
                                         "after its data)")
                    break
                if cut:
                    raw.truncated = (f"file is truncated at byte {size} of a record of "
                                     f"{9 + length} bytes at byte {pos}; loaded what was complete")
                    break
                pos += 9 + length
        except _Corrupt:
            raise
        except Exception as exc:  # noqa: BLE001 - a record whose bytes do not parse
            raise _Corrupt(f"{path}: the record at byte {pos} cannot be read "
                           f"({type(exc).__name__}): the file is corrupt") from None
    return raw


def _topic(raw: _Raw, topic: str) -> tuple[list[bytes], np.ndarray]:
    datas: list[bytes] = []
    times: list[int] = []
    for cid, ch in raw.channels.items():
        if ch.topic == topic and cid in raw.by_channel:
            d, t = raw.by_channel[cid]
            datas.extend(d)
            times.extend(t)
    t_arr = np.asarray(times, dtype=np.int64)
    if len(t_arr) and np.any(np.diff(t_arr) < 0):
        order = np.argsort(t_arr, kind="stable")
        datas = [datas[i] for i in order.tolist()]
        t_arr = t_arr[order]
    return datas, t_arr


def _schema_name(raw: _Raw, topic: str) -> str | None:
    for ch in raw.channels.values():
        if ch.topic == topic:
            s = raw.schemas.get(ch.schema_id)
            return s.name if s is not None else None
    return None


def _read_string(data: bytes, pos: int) -> tuple[str, int]:
    pos += (-(pos - 4)) % 4
    (n,) = struct.unpack_from("<I", data, pos)
    pos += 4
    return data[pos:pos + n - 1].decode(), pos + n


def _read_strings(data: bytes, pos: int) -> tuple[list[str], int]:
    pos += (-(pos - 4)) % 4
    (count,) = struct.unpack_from("<I", data, pos)
    pos += 4
    out = []
    for _ in range(count):
        s, pos = _read_string(data, pos)
        out.append(s)
    return out, pos


def _check_encapsulation(data: bytes, path: Path, topic: str) -> None:
    if data[:2] != b"\x00\x01":
        raise ValueError(f"{path}: {topic} messages are not little-endian CDR "
                         f"(encapsulation {data[:4]!r})")


def _rows(datas: list[bytes], size: int, path: Path, topic: str) -> np.ndarray:
    if any(len(d) != size for d in datas):
        raise ValueError(f"{path}: {topic} messages do not all have the expected layout "
                         f"({size} bytes); not written by hqp_bench.io.record?")
    return np.frombuffer(b"".join(datas), dtype=np.uint8).reshape(len(datas), size)


def load(path: str | Path) -> Trace:
    """Read a run written by :func:`write_mcap` / :class:`McapRecorder` back as a :class:`Trace`.

    Every per-tick array of the trace is rebuilt (``q``, ``qd``, ``tau`` bit for bit; times to
    the nanosecond), plus ``stacks``/``stack_id``, ``events`` and ``meta``. The ticks are the
    ``/joint_states`` messages; other topics are matched to them by stamp. An unfinished file
    (no summary, e.g. the process was killed) is read front to back up to the last complete
    chunk and the trace's ``error`` says so.

    Raises FileNotFoundError for a missing file and ValueError for a file that is not an MCAP,
    has no ``/joint_states`` or does not have the layouts written here.
    """
    path = Path(path)
    _check_file(path)
    raw = _read_raw(path)
    datas, ns = _topic(raw, TOPIC_JOINT_STATES)
    if not datas:
        if raw.truncated:  # cut before its first complete tick: say that, not "not ours"
            raise ValueError(f"{path}: {raw.truncated.split(';')[0]}, before the first complete "
                             "tick: nothing to load")
        if _schema_name(raw, TOPIC_JOINT_STATES) is not None:
            raise ValueError(f"{path}: recording has no ticks (no /joint_states messages)")
        raise ValueError(f"{path}: MCAP file has no /joint_states channel; not an hqp_bench "
                         "recording")
    if _schema_name(raw, TOPIC_JOINT_STATES) != "sensor_msgs/msg/JointState":
        raise ValueError(f"{path}: /joint_states is not sensor_msgs/msg/JointState")
    _check_encapsulation(datas[0], path, TOPIC_JOINT_STATES)
    names, _ = _read_strings(datas[0], _read_string(datas[0], 12)[1])

    rec = raw.metadata.get(METADATA_NAME, {})
    run = raw.metadata.get(RUN_METADATA_NAME, {})
    joint_names = json.loads(rec["joint_names"]) if "joint_names" in rec else names
    task_names: list[str] = json.loads(rec["task_names"]) if "task_names" in rec else []
    N = len(datas)
    if "dt" in rec:
        dt = float(rec["dt"])
    else:
        dt = float(np.median(np.diff(ns))) * 1e-9 if N > 1 else 0.0

    # -- status first, to learn task names that the metadata may lack
    st_datas, st_ns = _topic(raw, TOPIC_STATUS)
    groups: dict[bytes, list[int]] = {}
    layouts: dict[bytes, tuple[_Layout, list[str], int]] = {}
    nj = len(names)
    prev_key, prev_end, prev_len = None, 0, -1
    keys: list[bytes] = []
    for k, d in enumerate(st_datas):
        if prev_key is not None and len(d) == prev_len and d[12:prev_end] == prev_key:
            groups[prev_key].append(k)
            continue
        frame_id, pos = _read_string(d, 12)
        tasks, pos = _read_strings(d, pos)
        pos += (-(pos - 4)) % 4
        (stack_size,) = struct.unpack_from("<I", d, pos)
        pos += 4
        key = d[12:pos]
        if key not in layouts:
            lay = _status_layout(tasks, stack_size, nj, frame_id)
            layouts[key] = (lay, tasks, stack_size)
            groups[key] = []
            keys.append(key)
        if layouts[key][0].size != len(d):
            raise ValueError(f"{path}: {TOPIC_STATUS} message {k} has an unexpected layout")
        groups[key].append(k)
        prev_key, prev_end, prev_len = key, pos, len(d)
    for _, tasks, _ in layouts.values():
        for name in tasks:
            if name not in task_names:
                task_names.append(name)

    tr = Trace(joint_names=list(joint_names), task_names=list(task_names), capacity=N, dt=dt)
    js_lay = _joint_state_layout(names)
    rows = _rows(datas, js_lay.size, path, TOPIC_JOINT_STATES)
    tr.t[:] = ns * 1e-9
    tr.q[:] = js_lay.extract(rows, "position")
    tr.qd[:] = js_lay.extract(rows, "velocity")
    tr.tau[:] = js_lay.extract(rows, "effort")
    tr.tau_applied[:] = np.nan

    def tick_index(times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tick of each stamp, and which stamps match a tick exactly."""
        if not len(times):
            return np.zeros(0, np.int64), np.zeros(0, bool)
        idx = np.clip(np.searchsorted(ns, times), 0, N - 1)
        return idx, ns[idx] == times

    tindex = {name: k for k, name in enumerate(task_names)}
    stack_index: dict[tuple[str, ...], int] = {}
    stacks: list[tuple[str, ...]] = []
    st_tick, st_ok = tick_index(st_ns)
    first_tick: dict[bytes, int] = {}
    for key in keys:
        members = np.asarray(groups[key])
        first_tick[key] = int(st_tick[members[0]])
    # stacks in order of first appearance (as Trace.record numbers them)
    for key in sorted(keys, key=lambda k_: first_tick[k_]):
        _, tasks, stack_size = layouts[key]
        stack = tuple(tasks[:stack_size])
        if stack not in stack_index:
            stack_index[stack] = len(stacks)
            stacks.append(stack)
    for key in keys:
        lay, tasks, stack_size = layouts[key]
        members = np.asarray(groups[key])
        ok = st_ok[members]
        members = members[ok]
        if not len(members):
            continue
        ticks = st_tick[members]
        r = _rows([st_datas[m] for m in members.tolist()], lay.size, path, TOPIC_STATUS)
        cols = [tindex[name] for name in tasks]
        if cols:
            tr.beta[np.ix_(ticks, cols)] = lay.extract(r, "activation")
            tr.task_error[np.ix_(ticks, cols)] = lay.extract(r, "task_error")
        tr.n_qp[ticks] = lay.extract(r, "n_qp").astype(np.int32)
        tr.solve_time[ticks] = lay.extract(r, "solve_time")
        tr.status[ticks] = lay.extract(r, "status")
        tr.fallback[ticks] = lay.extract(r, "fallback") != 0
        tr.saturated[ticks] = lay.extract(r, "saturated") != 0
        tr.deadline_missed[ticks] = lay.extract(r, "deadline_missed") != 0
        tr.manipulability[ticks] = lay.extract(r, "manipulability")
        tr.min_obstacle_distance[ticks] = lay.extract(r, "min_obstacle_distance")
        tr.tau_applied[ticks] = lay.extract(r, "effort_applied")
        tr.stack_id[ticks] = stack_index[tuple(tasks[:stack_size])]
    tr.stacks = stacks
    tr._stack_index = dict(stack_index)

    pl = _pose_layout()
    for topic, pos_arr, quat_arr in ((TOPIC_EE_POSE, tr.ee_pos, tr.ee_quat),
                                     (TOPIC_EE_TARGET, tr.ee_target, tr.ee_target_quat)):
        p_datas, p_ns = _topic(raw, topic)
        if not p_datas:
            continue
        idx, ok = tick_index(p_ns)
        r = _rows(p_datas, pl.size, path, topic)[ok]
        idx = idx[ok]
        pos_arr[idx] = np.stack([pl.extract(r, k) for k in ("px", "py", "pz")], axis=1)
        if quat_arr is not None:
            quat_arr[idx] = np.stack([pl.extract(r, k) for k in ("qw", "qx", "qy", "qz")], axis=1)

    ev_datas, ev_ns = _topic(raw, TOPIC_EVENTS)
    events = []
    for d, t_ns in zip(ev_datas, ev_ns.tolist()):
        _, pos = _read_string(d, 12)
        kind, pos = _read_string(d, pos)
        detail, pos = _read_string(d, pos)
        events.append(Event(t_ns * 1e-9, kind, detail))
    tr.events = events
    tr.n_ticks = N
    tr.meta = _meta_from_record(rec)
    # provenance of the file (versions, git commit, command line, ...), apart from meta
    tr.provenance = {k: v for k, v in rec.items() if k in _RESERVED and k != "meta_encoding"}
    tr.provenance["path"] = str(path)
    try:
        tr.interrupted = json.loads(run.get("interrupted", "false"))
    except json.JSONDecodeError:
        tr.interrupted = False
    tr.error = run.get("error", "")
    if raw.truncated:
        tr.error = (tr.error + "; " if tr.error else "") + raw.truncated
    elif not run:
        tr.error = (tr.error + "; " if tr.error else "") + "recording was not finished"
    return tr
