"""The command line's exit codes, and SIGTERM handled as an interrupt."""

from __future__ import annotations

import signal

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


def sigterm_as_interrupt() -> None:
    """SIGTERM ends a run like Ctrl-C: the recording is finished, the exit code is 130."""
    def handler(signum, frame):  # noqa: ARG001
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)
