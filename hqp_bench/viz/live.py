"""Watching a run while it goes: ``hqp-bench run SCENARIO --view | --connect ADDR | --rrd FILE``.

:class:`LiveStream` is a listener of the run loop's trace batches (the same hand-off that
feeds the MCAP recorder, every ``runner.BATCH_TICKS`` ticks, between two control steps). The
loop only hands over "rows < stop are complete" (a lock and a notify); a background thread
logs those rows into Rerun with :class:`hqp_bench.viz.logger.RunLogger`, the code ``hqp-bench view``
uses, under the same :func:`hqp_bench.viz.blueprint.blueprint`. The stream is thinned: every
:data:`PLOT_EVERY`-th tick for the plots (the torque-continuity series and Δτ keep each
block's largest step, so no step is lost) and every :data:`ARM_EVERY`-th tick for the 3-D arm.
The full-rate record stays the MCAP file.

Sinks, any combination: a spawned viewer (``--view``), a running viewer (``--connect``), an
``.rrd`` file (``--rrd``). A viewer that goes away mid-run costs the run nothing: the SDK drops
what it cannot send, :meth:`LiveStream.close` waits at most ``flush_timeout`` seconds and
reports it; the run and its MCAP go on.
"""

from __future__ import annotations

import re
import threading
import uuid
from pathlib import Path
from typing import Any, Callable, Sequence

from hqp_bench.signals.trace import Trace
from hqp_bench.signals.registry import SIGNALS
from hqp_bench.viz.blueprint import EE_ERROR, RunInfo, blueprint, diagnostic_views
from hqp_bench.viz.logger import RunLogger

__all__ = ["LiveStream", "LiveFeed", "live_listener", "grpc_url", "live_signals", "PLOT_EVERY",
           "ARM_EVERY", "DEFAULT_PORT"]

PLOT_EVERY = 10  # plots: one row per 10 ticks (200 Hz at 2 kHz), peaks kept
ARM_EVERY = 40  # 3-D arm: one pose per 40 ticks (50 Hz at 2 kHz)
DEFAULT_PORT = 9876  # Rerun's own default viewer port


def grpc_url(addr: str) -> str:
    """The viewer URL of ``--connect ADDR``: ``rerun+http://host:port/proxy`` as given, or
    built from ``host:port``, ``:port`` or ``port``. Raises ValueError on anything else."""
    a = addr.strip()
    if re.fullmatch(r"rerun(\+https?)?://[^/\s]+/proxy", a):
        return a
    m = re.fullmatch(r"(?:([A-Za-z0-9_.\-]+|\[[0-9A-Fa-f:]+\])?:)?(\d{1,5})", a)
    if m and 0 < int(m.group(2)) < 65536:
        return f"rerun+http://{m.group(1) or '127.0.0.1'}:{m.group(2)}/proxy"
    raise ValueError(f"--connect {addr}: not a viewer address (host:port, :port, port or "
                     f"rerun+http://host:port/proxy)")


def live_signals(built: Any) -> list[str]:
    """The diagnostics a built scenario (:class:`hqp_bench.scenario.build.Built`) will have data for:
    what the live blueprint shows (the finished-run view decides from the data itself)."""
    has = {"": True, "ee_task": built.ee_task is not None, "obstacles": bool(built.obstacles)}
    out = [sig.plot.entity for sig in SIGNALS.values()
           if sig.plot is not None and has[sig.plot.needs]]
    if built.ee_task is not None:
        out.append(EE_ERROR)
    return out


class LiveStream:
    """Streams one running trace to Rerun from a background thread (see the module text).

    ``on_batch(trace, stop, events)`` is called by the run loop between ticks; ``close(trace)``
    after it, with the final trace. Neither ever raises: a failure of the stream is kept in
    :attr:`error` (and returned by :meth:`close`) so the run and its recording go on.
    """

    def __init__(self, label: str, joint_names: Sequence[str], task_names: Sequence[str],
                 signals: Sequence[str], meta: dict | None = None, *, spawn: bool = False,
                 connect: str | None = None, rrd: str | Path | None = None,
                 model_path: str | Path | None = None, plot_every: int = PLOT_EVERY,
                 arm_every: int = ARM_EVERY, flush_timeout: float = 2.0) -> None:
        import rerun as rr

        if not (spawn or connect or rrd):
            raise ValueError("LiveStream: no sink (spawn, connect or rrd)")
        self.label = label
        self.meta = dict(meta or {})
        self.flush_timeout = flush_timeout
        self.error = ""
        self.rrd = Path(rrd) if rrd is not None else None
        info = RunInfo(label, 0, len(joint_names), list(task_names),
                       [k for k in diagnostic_views() if k in signals])
        self.rec = rec = rr.RecordingStream("hqp-bench", recording_id=uuid.uuid4())
        sinks: list[Any] = []
        if spawn:
            from hqp_bench.viz.viewer import viewer_executable

            # the venv's, also when not on PATH (the caller checked viewer.cannot_spawn first)
            rr.spawn(port=DEFAULT_PORT, connect=False, hide_welcome_screen=True, recording=rec,
                     executable_path=viewer_executable())
            sinks.append(rr.GrpcSink(f"rerun+http://127.0.0.1:{DEFAULT_PORT}/proxy"))
        if connect:
            url = grpc_url(connect)
            if all(getattr(s, "url", None) != url for s in sinks):
                sinks.append(rr.GrpcSink(url))
        if self.rrd is not None:
            self.rrd.parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(self.rrd)))
        rec.set_sinks(*sinks, default_blueprint=blueprint([info]))
        self.logger = RunLogger(rec, info, model_path=model_path, plot_every=plot_every,
                                arm_every=arm_every)
        self._cond = threading.Condition()
        self._pending: tuple[Trace, int, list] | None = None
        self._final: tuple[Trace, list] | None = None
        self._started = False
        self._done = 0  # rows logged so far
        self._thread = threading.Thread(target=self._work, name="hqp-bench-live", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ loop side
    def on_batch(self, trace: Trace, stop: int, events: Sequence[Any]) -> None:
        """Rows ``< stop`` of ``trace`` are complete (called between two control steps).
        Constant time: a batch not yet taken by the thread is replaced (its rows come with
        the newer one)."""
        with self._cond:
            self._pending = (trace, stop, list(events))
            self._cond.notify()

    def close(self, trace: Trace | None) -> str:
        """Log the rows not logged yet and the final parts, flush and close the sinks (the
        ``.rrd`` footer is written). Returns "" or what went wrong with the stream."""
        with self._cond:
            self._final = (trace, list(trace.events) if trace is not None else [])
            self._cond.notify()
        self._thread.join()
        try:
            self.rec.flush(timeout_sec=self.flush_timeout)
        except Exception as exc:  # noqa: BLE001 - e.g. the viewer went away
            self.error = self.error or f"viewer stream not flushed: {exc}"
        try:
            self.rec.disconnect()
        except Exception as exc:  # noqa: BLE001
            self.error = self.error or f"closing the stream: {exc}"
        return self.error

    # ------------------------------------------------------------------ stream side
    def _work(self) -> None:
        while True:
            with self._cond:
                while self._pending is None and self._final is None:
                    self._cond.wait()
                job, self._pending = self._pending, None
                final = self._final
            if final is not None:
                tr, events = final
                if tr is not None:
                    self._log(tr, tr.n_ticks, events, last=True)
                return
            if job is not None:
                self._log(*job)

    def _log(self, trace: Trace, stop: int, events: list, last: bool = False) -> None:
        if self.error:
            return
        lg = self.logger
        try:
            if not self._started:
                lg.start(trace, meta=self.meta)
                self._started = True
            lg.rows(trace, self._done, stop, events=events, last=last)
            lg.events(events)
            self._done = max(self._done, stop)
            if last:
                lg.finish(trace)
        except Exception as exc:  # noqa: BLE001 - the stream never stops the run
            self.error = f"live stream stopped: {type(exc).__name__}: {exc}"


class LiveFeed:
    """A :class:`LiveStream` as a listener of the run loop (``run_scenario(add_listeners=...)``,
    made by :func:`live_listener`): each batch of rows is handed to the stream's thread
    (constant time). The stream is closed by :meth:`after_run`, which the runner calls once
    the recording is complete and the loop's clock has stopped, since flushing may wait for
    the viewer."""

    def __init__(self, stream: LiveStream | None, error: str = "") -> None:
        self.stream, self.error = stream, error  # no stream: only `error`, why there is none

    def start(self, trace: Trace) -> None:
        pass

    def rows(self, trace: Trace, start: int, stop: int) -> None:
        if self.stream is not None:
            self.stream.on_batch(trace, stop, trace.events)

    def close(self, trace: Trace, interrupted: bool, error: str) -> None:
        pass

    def after_run(self, trace: Trace | None) -> str:
        """Close the stream (waits at most its flush timeout); "" or what went wrong."""
        return self.stream.close(trace) if self.stream is not None else self.error


def live_listener(**options: Any) -> Callable[[Any, dict], LiveFeed]:
    """A listener factory for ``run_scenario(add_listeners=[...])``: streams the built
    scenario (:class:`hqp_bench.scenario.build.Built`) to Rerun; ``options`` are the keyword
    arguments of :class:`LiveStream` (``spawn``, ``connect``, ``rrd``, ...). A stream that
    cannot open (no viewer) leaves the run alone: its feed only says why."""

    def make(built: Any, meta: dict) -> LiveFeed:
        try:
            stream = LiveStream(meta["label"], built.robot.joint_names,
                                built.controller.diagnostic_names, live_signals(built),
                                meta=meta, **options)
        except Exception as exc:  # noqa: BLE001 - no viewer: the run still goes (and records)
            first = (str(exc).strip().splitlines() or [""])[0]
            return LiveFeed(None, f"no live stream: {type(exc).__name__}: {first}")
        return LiveFeed(stream)

    return make
