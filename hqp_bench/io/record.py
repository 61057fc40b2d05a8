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

This module is the writer, and the public import path of the others (its ``__all__``): the
message definitions and layouts are :mod:`hqp_bench.io.schema`, the batch encoding
:mod:`hqp_bench.io.encoder`, the metadata record :mod:`hqp_bench.io.provenance`, reading an
MCAP's records :mod:`hqp_bench.io.chunks`, and :func:`load` :mod:`hqp_bench.io.loader`.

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
import json
import math
import os
from pathlib import Path
from typing import Any, Iterator, Sequence

from hqp_bench.io.encoder import TickEncoder
from hqp_bench.io.loader import load
from hqp_bench.io.provenance import METADATA_NAME, RUN_METADATA_NAME, provenance, run_metadata
from hqp_bench.io.schema import (CHANNELS, SCHEMAS, TOPIC_EE_POSE, TOPIC_EE_TARGET, TOPIC_EVENTS,
                                 TOPIC_JOINT_STATES, TOPIC_STATUS, encode_event)
from hqp_bench.signals.events import Event
from hqp_bench.signals.trace import Trace

_provenance = provenance  # (McapRecorder's argument of that name hides the function)

__all__ = [
    "write_mcap", "McapRecorder", "recording", "load", "run_metadata", "provenance",
    "TOPIC_JOINT_STATES", "TOPIC_STATUS", "TOPIC_EVENTS", "TOPIC_EE_POSE", "TOPIC_EE_TARGET",
    "SCHEMAS",
]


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
                        for topic, name in CHANNELS.items()}
        except BaseException:
            self._file.close()
            self.temp_path.unlink(missing_ok=True)
            raise
        self.background = background
        self._wrote_meta = False
        self._encoder = TickEncoder()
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
            add(ch, ns, encode_event(ns // 1_000_000_000, ns % 1_000_000_000,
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
        add = self._writer.add_message
        ch = self._ch
        for topic, t_ns, seq, data in self._encoder.messages(tr, a, b):
            add(ch[topic], t_ns, data, t_ns, seq)
        if b > a:
            self._last_t = float(tr.t[b - 1])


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
