"""The scenario error, ``file:line: [--set K=V: ]key: reason``, and the key-path format
(``tasks[1].kp``) every message uses.
"""

from __future__ import annotations

import re

from hqp_bench.spec_base import show as _show


class ScenarioError(Exception):
    """One readable problem of a scenario: ``file:line: [--set K=V: ]key: reason``.

    ``path`` is the scenario file, ``key`` the key path (``tasks[1].trajectory.duration``,
    ``""`` for the whole document), ``line`` the 1-based YAML line (``None`` when there is none,
    e.g. a value that came from an override), ``reason`` one line, ``override`` the ``--set``
    argument the problem comes from (or ``None``).
    """

    def __init__(self, path: str, key: str, line: int | None, reason: str,
                 override: str | None = None) -> None:
        self.path = str(path)
        self.key = _one_line(key)
        self.line = line
        self.reason = _one_line(reason)
        self.override = override
        super().__init__(str(self))

    def __str__(self) -> str:
        parts = [f"{self.path}:{self.line}" if self.line else self.path]
        if self.override is not None:  # (a long one shortened: the line stays readable)
            o = self.override if len(self.override) <= 100 else self.override[:97] + "..."
            parts.append(f"--set {_one_line(o)}")
        if self.key:
            parts.append(self.key)
        parts.append(self.reason)
        return ": ".join(parts)

    def __reduce__(self):
        return (type(self), (self.path, self.key, self.line, self.reason, self.override))


class StrategyNotApplicable(ScenarioError):
    """A transition the scenario asks of a strategy that cannot carry it out (the strategy's own
    reason, :meth:`hqp_bench.transition.strategies.Strategy.applicable`); bad input like any
    other scenario error (exit 2), told apart by ``hqp-bench strategies``."""


def _one_line(s: str) -> str:
    return str(s).replace("\r", "\\r").replace("\n", "\\n")


_PLAIN_KEY = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_-]*$")


def format_key(path: tuple) -> str:
    """``("tasks", 1, "kp")`` -> ``tasks[1].kp`` (odd keys quoted: ``plant['a b']``)."""
    out = ""
    for p in path:
        if isinstance(p, int) and not isinstance(p, bool):
            out += f"[{p}]"
        elif isinstance(p, str) and _PLAIN_KEY.match(p):
            out += ("." if out else "") + p
        else:
            out += f"[{_show(p, 30)}]"
    return out


__all__ = ["ScenarioError", "StrategyNotApplicable", "format_key"]
