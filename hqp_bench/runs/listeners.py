"""Trace listeners that run in a child process, reading the rows from shared memory.

The loop (``sim.run``) fills a :class:`~hqp_bench.signals.trace.Trace` and hands completed rows to its
:class:`~hqp_bench.signals.trace.TraceListener` s between ticks. A listener that does real work (MCAP
encoding, a live Rerun stream) would compete with the loop for the GIL if it ran in a thread,
and show up as jitter in the controller's step times. :class:`ProcessListener` runs such a
listener in a child process instead:

* the trace lives in an anonymous shared-memory file that the child maps read-only, so the
  rows are never copied or pickled;
* a batch hand-off is one small pickled message on a pipe (the row range and the new
  ``stacks``/``events`` entries), sent with SIGINT/SIGTERM blocked so a signal can never cut a
  message in half; about 20-40 µs;
* the child is in its own session (a Ctrl-C at the terminal does not reach it) and ends when
  the parent closes it, or, if the parent dies, when its pipe reaches end of file; either way
  it closes its listener, so e.g. an MCAP recording is always finished.

Any picklable factory that builds a listener in the child works (``ProcessListener(
McapRecorder, path, meta)``); the child imports only the factory's module, numpy and this
package's ``trace``/``listeners``. Such a listener must finish its output in ``close``: once
``close`` has returned and the parent has its reply, the child leaves by ``os._exit`` (an
interpreter's teardown cost the parent 35-45 ms at the end of every run), so atexit handlers,
finalisers and non-daemon threads of the child do not run.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import pickle
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any, Callable, Iterator, NamedTuple

from hqp_bench.signals.trace import Trace

_SIGNALS = {signal.SIGINT, signal.SIGTERM}
CHILD_NICE = 10  # the child's niceness increment


class EventRow(NamedTuple):
    """A controller event as the child sees it (``t``, ``kind``, ``detail`` like ``Event``)."""

    t: float
    kind: str
    detail: str


@contextlib.contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT/SIGTERM are blocked inside the block and delivered (their Python handlers run,
    e.g. KeyboardInterrupt is raised) right after it, so no message is ever cut in half."""
    old = signal.pthread_sigmask(signal.SIG_BLOCK, _SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _send(f, msg: tuple) -> None:
    """Write one message (with signals held, see :func:`_signals_held`)."""
    data = pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL)
    with _signals_held():
        f.write(len(data).to_bytes(8, "little") + data)
        f.flush()


def _recv(f) -> tuple | None:
    head = f.read(8)
    if len(head) < 8:
        return None
    n = int.from_bytes(head, "little")
    data = f.read(n)
    if len(data) < n:
        return None
    return pickle.loads(data)


class ListenerError(RuntimeError):
    """A listener in its process failed while the run went on (a full disk under the
    recorder); one line, the child's exception's type and message."""


class ListenerStartError(RuntimeError):
    """A listener's child process could not build its listener (e.g. a recording path that
    cannot be written); raised before the loop's first tick."""


class ProcessListener:
    """A :class:`~hqp_bench.signals.trace.TraceListener` whose work runs in a child process.

    ``factory(*args, **kwargs)`` (a module-level callable, e.g. a class) is called in the child
    to build the real listener; :meth:`start` waits until it is built, so its errors (a path
    that cannot be written, ...) are raised here, before the loop starts. :meth:`close` waits
    until the child's listener is closed; a Ctrl-C/SIGTERM that arrives meanwhile is delivered
    right after. It raises RuntimeError if the child failed.
    """

    needs_shared_trace = True

    def __init__(self, factory: Callable[..., Any], *args: Any, **kwargs: Any) -> None:
        self.factory = (factory.__module__, factory.__qualname__)
        self.args, self.kwargs = args, kwargs
        self.name = f"{factory.__qualname__} process"
        self._proc: subprocess.Popen | None = None
        self._to = self._from = None
        self._stacks_sent = self._events_sent = 0
        self._closed = False

    def _deltas(self, trace: Trace) -> tuple[list, list]:
        stacks = list(trace.stacks[self._stacks_sent:])
        events = [EventRow(float(e.t), str(e.kind), str(e.detail))
                  for e in trace.events[self._events_sent:]]
        self._stacks_sent += len(stacks)
        self._events_sent += len(events)
        return stacks, events

    def start(self, trace: Trace) -> None:
        share = trace.share()
        to_r, to_w = os.pipe()
        from_r, from_w = os.pipe()
        root = str(Path(__file__).resolve().parents[2])  # the folder that holds hqp_bench/
        env = dict(os.environ)
        env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
        try:
            self._proc = subprocess.Popen(
                [sys.executable, "-m", "hqp_bench.runs.listeners", str(to_r), str(from_w)],
                pass_fds=(to_r, from_w, share.fd), stdin=subprocess.DEVNULL,
                start_new_session=True, env=env)
        finally:
            os.close(to_r)
            os.close(from_w)
        self._to = os.fdopen(to_w, "wb")
        self._from = os.fdopen(from_r, "rb")
        with _signals_held():
            _send(self._to, ("start", share, self.factory, self.args, self.kwargs))
            reply = self._reply()
            if reply[0] != "ok":
                self._end_child()
        if reply[0] != "ok":
            raise ListenerStartError(f"{self.name} could not start: {reply[1]}")

    def rows(self, trace: Trace, start: int, stop: int) -> None:
        if self._proc is None or self._closed:
            return
        stacks, events = self._deltas(trace)
        try:
            _send(self._to, ("rows", start, stop, stacks, events))
        except BrokenPipeError:
            self._closed = True
            code = self._proc.wait()
            raise ListenerError(f"{self.name} ended early (exit code {code})") from None

    def close(self, trace: Trace, interrupted: bool, error: str) -> None:
        if self._proc is None or self._closed:
            return
        self._closed = True
        stacks, events = self._deltas(trace)
        with _signals_held():  # a Ctrl-C now waits until the child has closed its listener
            try:
                _send(self._to, ("close", trace.n_ticks, stacks, events, bool(interrupted),
                                 str(error), dict(trace.meta)))
                reply = self._reply()
            except BrokenPipeError:
                reply = ("error", "its pipe was closed")
            self._end_child()
        if reply[0] != "ok":
            raise ListenerError(f"{self.name} failed: {reply[1]}")

    def _reply(self) -> tuple:
        """The child's next reply (call with signals held)."""
        reply = _recv(self._from)
        if reply is None:
            code = self._proc.wait() if self._proc is not None else None
            reply = ("error", f"the process ended without answering (exit code {code})")
        return reply

    def _end_child(self) -> None:
        for f in (self._to, self._from):
            if f is not None:
                try:
                    f.close()
                except OSError:
                    pass
        self._to = self._from = None
        if self._proc is not None:
            self._proc.wait()


# --------------------------------------------------------------------------- the child
def _child(to_fd: int, from_fd: int) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when we stop
    # Background work: a lower priority, so that where the child and the loop want the same
    # core the loop gets it. (On a saturated machine a hand-off can still cost the loop a few
    # ms between two ticks: the write wakes the child, which may then take the loop's core.)
    try:
        os.nice(CHILD_NICE)
    except OSError:
        pass
    inbox, outbox = os.fdopen(to_fd, "rb"), os.fdopen(from_fd, "wb")
    msg = _recv(inbox)
    if msg is None or msg[0] != "start":
        return 1
    _, share, (module, qualname), args, kwargs = msg
    trace = Trace.attach(share)
    os.close(share.fd)
    try:
        obj: Any = importlib.import_module(module)
        for part in qualname.split("."):
            obj = getattr(obj, part)
        listener = obj(*args, **kwargs)
        listener.start(trace)
    except BaseException as exc:  # noqa: BLE001 - reported to the parent
        _send(outbox, ("error", f"{type(exc).__name__}: {exc}"))
        return 1
    _send(outbox, ("ok",))
    failure = ""

    def take(stacks: list, events: list) -> None:
        for s in stacks:
            trace._stack_index[tuple(s)] = len(trace.stacks)
            trace.stacks.append(tuple(s))
        trace.events.extend(events)

    while True:
        msg = _recv(inbox)
        if msg is None:  # the parent died without closing us: finish what we have
            trace.interrupted = True
            trace.error = "the run's process ended without closing the listener"
            try:
                listener.close(trace, True, trace.error)
            except BaseException as exc:  # noqa: BLE001 - no parent to report it: one line
                print(f"hqp-bench: {type(exc).__name__}: {exc}", file=sys.stderr)
            return 1
        if msg[0] == "rows":
            _, start, stop, stacks, events = msg
            take(stacks, events)
            trace.n_ticks = stop
            if not failure:
                try:
                    listener.rows(trace, start, stop)
                except BaseException as exc:  # noqa: BLE001 - the parent reports it, once
                    failure = f"{type(exc).__name__}: {exc}"
        elif msg[0] == "close":
            _, n_ticks, stacks, events, interrupted, error, meta = msg
            take(stacks, events)
            trace.n_ticks, trace.interrupted, trace.error = n_ticks, interrupted, error
            trace.meta.update(meta)
            try:
                listener.close(trace, interrupted, error)
            except BaseException as exc:  # noqa: BLE001 - the parent reports it, in one line
                failure = failure or f"{type(exc).__name__}: {exc}"
            _send(outbox, ("error", failure) if failure else ("ok",))
            return 0


def _main() -> None:
    """The child's entry point: it leaves by ``os._exit`` once its listener is closed (see
    the module docstring)."""
    code = _child(int(sys.argv[1]), int(sys.argv[2]))
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    _main()
