"""Progress of a run or a campaign: a tqdm bar on a terminal, plain lines anywhere else.

A bar redraws itself with carriage returns; in a log file or a pipe (``make run > log 2>&1``,
CI) every redraw stays, thousands of frames run together on one line. So the bar is drawn
only when its stream is a terminal; elsewhere :class:`Progress` writes one plain line every
``every`` seconds while the work goes on, and one at its end if it wrote any before (a short
run writes none: the summary that follows says it all).
"""

from __future__ import annotations

import sys
import time
from typing import Callable, TextIO

__all__ = ["Progress", "PLAIN_EVERY_S"]

PLAIN_EVERY_S = 10.0  # seconds between two plain progress lines


class Progress:
    """``update(n, postfix)`` sets the progress (absolute), ``write(msg)`` prints a line that
    does not break the bar, ``close()`` ends it. ``text(n, total, postfix)`` is the plain
    line's content after ``desc: ``; ``bar_format`` the bar's (tqdm's syntax)."""

    def __init__(self, total: float, desc: str, *, unit: str = "it",
                 text: Callable[[float, float, str], str] | None = None,
                 bar_format: str | None = None, initial: float = 0,
                 stream: TextIO | None = None, tty: bool | None = None,
                 every: float = PLAIN_EVERY_S, clock: Callable[[], float] = time.monotonic,
                 **tqdm_kw) -> None:
        self.stream = stream if stream is not None else sys.stderr
        if tty is None:
            isatty = getattr(self.stream, "isatty", None)
            tty = bool(isatty()) if callable(isatty) else False
        self.tty = tty
        self.total, self.desc, self.n, self.postfix = total, desc, initial, ""
        self._text = text or (lambda n, total, postfix: f"{n:g}/{total:g} {unit}"
                              + (f", {postfix}" if postfix else ""))
        self.every, self._clock = every, clock
        self._last = clock()
        self.lines = 0  # plain lines written
        self._closed = False
        self.bar = None
        if tty:
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=desc, unit=unit, initial=initial, file=self.stream,
                            bar_format=bar_format, **tqdm_kw)

    def update(self, n: float, postfix: str = "") -> None:
        self.n, self.postfix = n, postfix
        if self.bar is not None:
            self.bar.n = n
            self.bar.set_postfix_str(postfix, refresh=False)
            self.bar.refresh()  # one redraw per update (set_postfix_str's own was a second)
            return
        now = self._clock()
        if now - self._last >= self.every:
            self._line()
            self._last = now

    def write(self, msg: str) -> None:
        if self.bar is not None:
            self.bar.write(msg, file=self.stream)
        else:
            print(msg, file=self.stream, flush=True)

    def close(self) -> None:
        """End the bar, or write the final plain line if any was written before. Idempotent."""
        if self._closed:
            return
        self._closed = True
        if self.bar is not None:
            self.bar.close()
        elif self.lines:
            self._line()

    def _line(self) -> None:
        print(f"{self.desc}: {self._text(self.n, self.total, self.postfix)}", file=self.stream,
              flush=True)
        self.lines += 1
