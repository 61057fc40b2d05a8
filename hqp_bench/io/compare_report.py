"""What :func:`~hqp_bench.io.compare.compare` finds: per column (:class:`ColumnResult`), per
channel (:class:`ChannelResult`) and for the whole run (:class:`Report`: ``ok``, the notes, the
readable table of ``hqp-bench compare`` and its JSON form)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["ChannelResult", "ColumnResult", "Report", "json_number"]

_UNITS = {"q": "rad", "qd": "rad/s", "tau": "N m", "beta": "", "task_error": ""}


@dataclass
class ColumnResult:
    """One column (a joint or a task) of one channel."""

    channel: str
    column: str
    max_diff: float  # largest |a - b| over ticks where both are finite (0 if none)
    t_max: float  # time of max_diff (NaN if none)
    n_exceed: int  # compared ticks outside the tolerance (NaN-pattern mismatches included)
    first_exceed_t: float | None  # time of the first exceedance
    first_exceed_diff: float | None  # |a - b| there (NaN for a NaN-pattern mismatch)
    nan_mismatch: int  # ticks where exactly one side is NaN
    first_nan_mismatch_t: float | None
    note: str = ""

    @property
    def ok(self) -> bool:
        return self.n_exceed == 0

    def as_dict(self) -> dict:
        return {k: json_number(v) for k, v in self.__dict__.items()} | {"ok": self.ok}


@dataclass
class ChannelResult:
    channel: str
    atol: float
    rtol: float
    columns: list[ColumnResult] = field(default_factory=list)
    skipped: str = ""  # reason the channel was not compared
    skipped_as_failure: bool = False  # in the golden but not in the run

    @property
    def ok(self) -> bool:
        return not self.skipped_as_failure and all(c.ok for c in self.columns)

    @property
    def failed_columns(self) -> list[ColumnResult]:
        return [c for c in self.columns if not c.ok]

    @property
    def worst(self) -> ColumnResult | None:
        """The column with the largest difference (NaN mismatches rank first)."""
        if not self.columns:
            return None
        return max(self.columns, key=lambda c: (c.nan_mismatch > 0, c.max_diff))

    @property
    def first_exceedance(self) -> ColumnResult | None:
        bad = self.failed_columns
        return min(bad, key=lambda c: c.first_exceed_t) if bad else None

    def as_dict(self) -> dict:
        return {"channel": self.channel, "atol": self.atol, "rtol": self.rtol, "ok": self.ok,
                "skipped": self.skipped, "columns": [c.as_dict() for c in self.columns]}


@dataclass
class Report:
    """The outcome of :func:`compare`: ``ok``, per-channel results, notes."""

    run_label: str
    golden_label: str
    channels: list[ChannelResult]
    n_compared: int
    t_start: float
    t_end: float
    run_span: tuple[float, float]
    golden_span: tuple[float, float]
    notes: list[str] = field(default_factory=list)
    coverage_ok: bool = True  # False when the run ends before the golden (or no overlap)

    @property
    def ok(self) -> bool:
        return self.coverage_ok and all(c.ok for c in self.channels)

    @property
    def failed_channels(self) -> list[str]:
        return [c.channel for c in self.channels if not c.ok]

    def channel(self, name: str) -> ChannelResult:
        for c in self.channels:
            if c.channel == name:
                return c
        raise KeyError(name)

    def as_dict(self) -> dict:
        return {
            "ok": self.ok, "run": self.run_label, "golden": self.golden_label,
            "n_compared": self.n_compared, "t_start": json_number(self.t_start),
            "t_end": json_number(self.t_end), "run_span": [json_number(x) for x in self.run_span],
            "golden_span": [json_number(x) for x in self.golden_span],
            "coverage_ok": self.coverage_ok, "failed_channels": self.failed_channels,
            "notes": list(self.notes), "channels": [c.as_dict() for c in self.channels],
        }

    def format(self, details: int = 8) -> str:
        """A readable table; for failing channels up to ``details`` failing columns each."""
        verdict = "OK" if self.ok else "REGRESSION"
        lines = [f"compare {self.run_label}  vs  golden {self.golden_label}: {verdict}",
                 f"  {self.n_compared} common ticks, t = {self.t_start:.4f} .. {self.t_end:.4f} s"
                 if self.n_compared else "  no common ticks"]
        head = (f"  {'channel':<11}{'atol':>9}{'rtol':>9}  {'max |diff|':>11}  "
                f"{'at t [s]':>9}  {'column':<16}{'first exceeded':<26}status")
        lines += [head, "  " + "-" * (len(head) - 2)]
        for ch in self.channels:
            if ch.skipped:
                lines.append(f"  {ch.channel:<11}{'':>9}{'':>9}  {'-':>11}  {'-':>9}  {'-':<16}"
                             f"{'-':<26}{'FAIL' if ch.skipped_as_failure else 'skipped'}: "
                             f"{ch.skipped}")
                continue
            w = ch.worst
            first = ch.first_exceedance
            if first is not None:
                more = len(ch.failed_columns) - 1
                fe = f"{first.first_exceed_t:.4f} s {first.column}" + (f" +{more}" if more else "")
            else:
                fe = "never"
            md = f"{w.max_diff:11.3e}" if w is not None else f"{'-':>11}"
            tm = f"{w.t_max:9.4f}" if w is not None and math.isfinite(w.t_max) else f"{'-':>9}"
            col = w.column if w is not None else "-"
            if w is not None and w.nan_mismatch:
                col += " (NaN)"
            lines.append(f"  {ch.channel:<11}{ch.atol:>9.1e}{ch.rtol:>9.1e}  {md}  {tm}  "
                         f"{col:<16}{fe:<26}{'ok' if ch.ok else 'FAIL'}")
        for ch in self.channels:
            bad = ch.failed_columns
            if not bad:
                continue
            unit = _UNITS.get(ch.channel, "")
            lines.append(f"  {ch.channel}: {len(bad)} column(s) outside |a-b| <= "
                         f"{ch.atol:g} + {ch.rtol:g}*|b|" + (f" [{unit}]" if unit else ""))
            for c in sorted(bad, key=lambda c: c.first_exceed_t)[:details]:
                d0 = c.first_exceed_diff
                fd = ("NaN pattern" if d0 is None or not math.isfinite(d0)
                      else f"|diff| {d0:.3e}")
                extra = (f", {c.nan_mismatch} tick(s) in use on one side only (first at "
                         f"{c.first_nan_mismatch_t:.4f} s)" if c.nan_mismatch else "")
                lines.append(f"    {c.column:<16} first at {c.first_exceed_t:.4f} s ({fd}), "
                             f"{c.n_exceed} tick(s) exceed, max {c.max_diff:.3e} at "
                             f"{c.t_max:.4f} s{extra}{'; ' + c.note if c.note else ''}")
            if len(bad) > details:
                lines.append(f"    ... {len(bad) - details} more")
        for n in self.notes:
            lines.append(f"  note: {n}")
        return "\n".join(lines)

    __str__ = format


def json_number(v: Any) -> Any:
    """A number as JSON takes it: a float (None where not finite) or an int."""
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return v if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v
