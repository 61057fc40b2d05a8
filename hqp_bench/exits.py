"""The command line's exit codes, and SIGTERM handled as an interrupt."""

from __future__ import annotations

import contextlib
import signal
from typing import Iterator

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


#: the signals that end a command like Ctrl-C (SIGINT is Python's KeyboardInterrupt already)
INTERRUPT_SIGNALS = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n))


def _raise_interrupt(signum, frame):  # noqa: ARG001
    raise KeyboardInterrupt


def sigterm_as_interrupt() -> None:
    """SIGTERM (and SIGHUP: the terminal closed) end a run like Ctrl-C: the recording is
    finished, the exit code is 130. A signal ignored when the command started (SIGHUP under
    ``nohup``) stays ignored."""
    for sig in INTERRUPT_SIGNALS:
        if signal.getsignal(sig) is not signal.SIG_IGN:
            signal.signal(sig, _raise_interrupt)


@contextlib.contextmanager
def held_interrupts() -> Iterator[list]:
    """Inside the block Ctrl-C, SIGTERM and SIGHUP only take note (the list it yields gets the
    signal); when the block ends, a noted signal is raised as KeyboardInterrupt. For the
    outputs written after the work (a sweep's tables, summary and figure): a signal then must
    not leave them half written or missing."""
    got: list = []
    sigs = [s for s in (signal.SIGINT, *INTERRUPT_SIGNALS)
            if signal.getsignal(s) is not signal.SIG_IGN]  # (nohup's SIGHUP stays ignored)
    old = {s: signal.getsignal(s) for s in sigs}

    def note(signum, frame):  # noqa: ARG001
        got.append(signum)

    for s in sigs:
        signal.signal(s, note)
    try:
        yield got
    finally:
        for s, h in old.items():
            signal.signal(s, h)
    if got:
        raise KeyboardInterrupt
