"""The state-driven avoidance level at the top of every cascade (paper Sec. IV: joint limits,
obstacles): this tick's rows of every avoidance source, the events when rows appear or go, the
level they make, and the per-source β and distances the tick reports."""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from hqp_bench.control import stack_edits
from hqp_bench.limits.avoidance import AvoidanceRow, AvoidanceSource
from hqp_bench.qp.problem import Level
from hqp_bench.signals.events import Event

AVOID = stack_edits.AVOIDANCE_LEVEL  # the level's name in the specs


class AvoidanceLevel:
    """The rows of ``sources`` tick by tick: :meth:`update` gathers them (in source order) and
    records ``task_inserted`` / ``task_removed`` events as rows appear and go; :meth:`level`
    and :meth:`write` give them as one level (eqs. 19-24, J̇q̇ moved to the bounds)."""

    def __init__(self, sources: Sequence[AvoidanceSource]) -> None:
        self.sources = list(sources)
        self.rows: list[tuple[AvoidanceSource, AvoidanceRow]] = []  # this tick's rows
        self.keys: tuple[str, ...] = ()  # their keys, in order
        self._present: set[str] = set()

    def update(self, robot, t: float, events: list[Event]) -> list[tuple[AvoidanceSource, AvoidanceRow]]:
        """This tick's rows (the sources' ``rows(robot, t)``), an event per row that appeared
        or went since the last tick."""
        if not self.sources:
            return self.rows
        rows = []
        for src in self.sources:
            rows.extend((src, r) for r in src.rows(robot, t))
        keys = tuple([r.key for _, r in rows])
        if keys != self.keys:  # rows appeared or went: say which
            present = set(keys)
            for key in sorted(present - self._present):
                events.append(Event(t, "task_inserted", key))
            for key in sorted(self._present - present):
                events.append(Event(t, "task_removed", key))
            self._present = present
            self.keys = keys
        self.rows = rows
        return rows

    def write(self, A: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        """This tick's rows into ``A``, ``lower``, ``upper`` (a tick program's buffer)."""
        for i, (_, r) in enumerate(self.rows):
            A[i] = r.J
            lower[i] = r.lower - r.Jdqd
            upper[i] = r.upper - r.Jdqd

    def level(self, n: int) -> Level | None:
        """This tick's rows as a :class:`Level` of ``n`` columns (None without rows)."""
        m = len(self.rows)
        if not m:
            return None
        A, lo, hi = np.empty((m, n)), np.empty(m), np.empty(m)
        self.write(A, lo, hi)
        return Level(A, lo, hi, AVOID)

    def source_betas(self, ramp: float, betas: dict[str, float]) -> None:
        """Each source's β into ``betas``: its largest row's, times ``ramp`` (0 without rows)."""
        for src in self.sources:
            betas[src.name] = 0.0
        for src, r in self.rows:
            b = r.beta * ramp
            if b > betas[src.name]:
                betas[src.name] = b

    def min_distance(self) -> float:
        """The least distance any source measured this tick (NaN: none measures one)."""
        dmin = math.nan
        for src in self.sources:
            d = src.min_distance  # AvoidanceSource: NaN when the source measures no distance
            if not math.isnan(d):
                dmin = d if math.isnan(dmin) else min(dmin, d)
        return dmin


__all__ = ["AVOID", "AvoidanceLevel"]
