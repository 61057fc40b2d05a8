"""Result rows, the journal that makes a campaign resumable, and ``results.csv`` / ``.json``.

A row holds every scalar metric of ``hqp-bench report --json``
(:class:`~hqp_bench.runs.metrics.RunMetrics`): scalars as they are, per-joint lists as their
largest value (``max_torque_rate_per_joint`` -> ``max_torque_rate``, ``peak_torque_per_joint``
-> ``peak_torque``, ``max_abs_q_deg`` -> the worst joint), mappings flattened with a dot
(``tracking_rms.T1``). Values are strict JSON: NaN and infinities become ``null`` (an empty
CSV cell).

Every finished row is appended to ``DIR/rows.jsonl`` at once (flushed and fsync'ed), so a
Ctrl-C or a crash loses no finished run; ``results.csv``, ``results.json`` and ``summary.md``
are written from it (atomically) at the end and on interruption. A rerun into the same DIR
reads the journal and skips every variant whose scenario hash has a row with status ``ok`` or
``fallback`` (``failed`` ones run again).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import os
from pathlib import Path
from typing import Any, Iterable

from hqp_bench.io.jsonout import dumps, strict

JOURNAL = "rows.jsonl"
STATUSES = ("ok", "fallback", "failed")
COMPLETE = ("ok", "fallback")
# columns measured with the wall clock: they differ from run to run, also on one engine
TIMING_COLUMNS = ("tick_mean_s", "tick_p50_s", "tick_p99_s", "tick_max_s", "over_budget_share",
                  "wall_s")
_TIMING_WORDS = ("budget", "deadline", "realtime", "wall", "host_")  # host_: the host probe


def is_timing(column: str) -> bool:
    """A wall-clock column (seconds of computation, budget / deadline counts), not a result."""
    return column in TIMING_COLUMNS or column.endswith("_s") or any(w in column for w in _TIMING_WORDS)
TRAILING = ("wall_s", "hash", "recording")


def _scalar_name(name: str) -> str:
    return name[: -len("_per_joint")] if name.endswith("_per_joint") else name


def metric_columns() -> list[str]:
    """The metric columns every row has, in RunMetrics order (mappings come on top, per task)."""
    from hqp_bench.runs.metrics import RunMetrics

    out: list[str] = []
    for f in dataclasses.fields(RunMetrics):
        if f.name in ("extra", "tracking_rms"):
            continue
        name = _scalar_name(f.name)
        if name not in out:
            out.append(name)
    return out


def metric_row(m) -> dict:
    """The row of one run's metrics, with its status: ``failed`` (the run stopped on an error),
    ``fallback`` (it finished, with ticks on the safe fallback) or ``ok``."""
    row: dict[str, Any] = {}
    d = m.as_dict()
    for name, v in d.items():
        if isinstance(v, dict):
            for k, x in v.items():
                if isinstance(x, (int, float, str, bool)) or hasattr(x, "item"):
                    row[f"{name}.{k}"] = strict(x)
        elif isinstance(v, (list, tuple)):
            col = _scalar_name(name)
            if col in d:  # max_dtau_per_joint: max_dtau is already a metric
                continue
            vals = [float(x) for x in v if x is not None]
            row[col] = strict(max(vals)) if vals else None
        else:
            row[name] = strict(v)
    status = "failed" if m.error else ("fallback" if m.solver_failures else "ok")
    return {"status": status, "error": m.error or "", **row}


def failed_row(error: str) -> dict:
    """The row of a variant that did not produce metrics at all."""
    return {"status": "failed", "error": error}


# ============================================================================ the journal


def read_journal(out: Path) -> dict[str, dict]:
    """hash -> the last row written for it (a torn last line, from a hard kill, is skipped)."""
    rows: dict[str, dict] = {}
    p = out / JOURNAL
    if not p.exists():
        return rows
    with p.open(encoding="utf-8") as f:
        for line in f:
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(row, dict) and isinstance(row.get("hash"), str):
                rows[row["hash"]] = row
    return rows


def drop_torn_tail(path: Path) -> int:
    """Cut a torn last line (a row half written when the sweep was killed) off ``path``, so that
    the next row starts on a line of its own instead of being glued to the torn one (and lost
    with it); returns the bytes cut. The torn row's variant has no row and runs again."""
    try:
        f = path.open("r+b")
    except FileNotFoundError:
        return 0
    with f:
        size = f.seek(0, os.SEEK_END)
        if size == 0:
            return 0
        f.seek(size - 1)
        if f.read(1) == b"\n":
            return 0
        keep, step = 0, 1 << 16  # the end of the last complete line: search back a block at a time
        pos = size
        while pos > 0:
            start = max(0, pos - step)
            f.seek(start)
            nl = f.read(pos - start).rfind(b"\n")
            if nl >= 0:
                keep = start + nl + 1
                break
            pos = start
        f.truncate(keep)
        f.flush()
        os.fsync(f.fileno())
        return size - keep


class Journal:
    """Append-only ``rows.jsonl``: one strict-JSON row per line, on disk when ``add`` returns."""

    def __init__(self, out: Path) -> None:
        out.mkdir(parents=True, exist_ok=True)
        path = out / JOURNAL
        drop_torn_tail(path)
        self._f = path.open("a", encoding="utf-8")

    def add(self, row: dict) -> None:
        self._f.write(dumps(row) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self) -> None:
        self._f.close()


# ============================================================================ the tables


def assemble(variants: Iterable, rows: dict[str, dict], keys: list[str]) -> tuple[list[str], list[dict]]:
    """The output columns and rows (in variant order) of every variant that has a row: variant,
    the swept keys (as given), seed, status, error, the metrics, wall_s, hash, recording."""
    metric_cols = metric_columns()
    out_rows: list[dict] = []
    extra: list[str] = []
    for v in variants:
        r = rows.get(v.hash)
        if r is None:
            continue
        row: dict[str, Any] = {"variant": v.id}
        for k in keys:
            row[k] = v.values.get(k)
        row["seed"] = v.plant_seed
        row["status"] = r.get("status", "failed")
        row["error"] = r.get("error", "")
        for name, x in r.items():
            if name in ("status", "error", "hash", "interrupted") or name in TRAILING:
                continue
            col = f"metric.{name}" if name in keys or name in ("variant", "seed") else name
            row[col] = x
            if col not in metric_cols and col not in extra:
                extra.append(col)
        for name in TRAILING:
            row[name] = r.get(name, v.hash if name == "hash" else "")
        out_rows.append(row)
    head = ["variant", *keys, "seed", "status", "error"]
    metric_present = [c for c in metric_cols if any(c in r for r in out_rows)]
    extra.sort(key=lambda c: (not c.startswith("tracking_rms."), c))
    columns = head + [c for c in metric_present if c not in head] + [c for c in extra if c not in head] \
        + list(TRAILING)
    return columns, out_rows


def _cell(x: Any) -> str:
    x = strict(x)
    if x is None:
        return ""
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, float):
        return repr(x)
    if isinstance(x, (list, dict)):
        return json.dumps(x, allow_nan=False)
    return str(x)


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def write_tables(out: Path, columns: list[str], rows: list[dict], campaign: dict) -> None:
    """``results.csv`` (one row per variant, empty cell = no value) and ``results.json``."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in columns])
    _atomic_write(out / "results.csv", buf.getvalue())
    doc = {"campaign": campaign, "columns": columns,
           "rows": [{c: r.get(c) for c in columns} for r in rows]}
    _atomic_write(out / "results.json", dumps(doc, indent=1) + "\n")
