"""Trace regression testing: compact golden traces and a tolerance-aware comparison.

A *golden* is a decimated copy of a reference run (``.npz``, compressed): the tick times and
indices, the joint-space channels ``q`` and ``tau``, the per-task ``beta`` and ``task_error``
columns (NaN where the task is not in use), and a JSON header with the scenario, overrides,
abrupt flag, duration, decimation, versions and the command that made it. :func:`save_golden`
writes one, :func:`load_golden` reads it back as a :class:`Golden`.

:func:`compare` aligns a run (a :class:`~hqp_bench.signals.trace.Trace`, a ``RunResult``, an MCAP
recording or another golden) with a reference (usually a golden) by *tick index*, and checks
every channel column by column against ``|a - b| <= atol + rtol * |b|`` (``b`` the reference).
A task in use on one side and not on the other (NaN on one side only) is an exceedance too.
The :class:`Report` gives, per channel and column, the largest difference, where it is, and
the first time the tolerance is exceeded. ``hqp-bench compare RUN GOLDEN`` is
:func:`compare_main`. Format and the choice of tolerances: ``docs/regression.md``.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import os
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

__all__ = [
    "CHANNELS", "GOLDEN_CHANNELS", "DEFAULT_ATOL", "DEFAULT_RTOL", "DEFAULT_DECIMATION",
    "FORMAT", "Golden", "ColumnResult", "ChannelResult", "Report",
    "golden_from_trace", "save_golden", "load_golden", "load_any", "compare",
    "parse_tolerance", "add_compare_arguments", "compare_main",
]

FORMAT = "hqp_bench.golden/1"
#: every channel :func:`compare` knows; ``qd`` is not stored in goldens by default
CHANNELS = ("q", "qd", "tau", "beta", "task_error")
GOLDEN_CHANNELS = ("q", "tau", "beta", "task_error")
TASK_CHANNELS = ("beta", "task_error")  # columns are tasks (by name)
DEFAULT_DECIMATION = 10  # 2 kHz -> 200 Hz

#: Default tolerances: ``|a - b| <= atol[channel] + rtol * |b|`` (units: rad, rad/s, N m, 1,
#: task-error units). Measured in docs/regression.md: the drift between CPUs' BLAS kernels
#: uses < 1e-5 of them, the performance rewrite of the HQP (two states of it) < 0.06, a
#: 1e-9-relative perturbation of every torque on every tick < 0.04; a 1 % change of a gain
#: that acts on the motion exceeds them 20-3e6 times, a swapped transition profile 6e5 times.
DEFAULT_ATOL: dict[str, float] = {
    "q": 3e-7,
    "qd": 3e-6,
    "tau": 3e-5,
    "beta": 3e-6,
    "task_error": 3e-7,
}
DEFAULT_RTOL = 3e-7  # of the reference's value, every channel

_UNITS = {"q": "rad", "qd": "rad/s", "tau": "N m", "beta": "", "task_error": ""}


# =========================================================================== golden traces


@dataclass
class Golden:
    """A decimated reference trace: ``tick`` (int64) and ``t`` per row, channel arrays
    ``(rows, columns)`` whose columns are ``joint_names`` (q, qd, tau) or ``task_names``
    (beta, task_error), and the JSON ``header`` (metadata)."""

    tick: np.ndarray
    t: np.ndarray
    dt: float
    joint_names: list[str]
    task_names: list[str]
    arrays: dict[str, np.ndarray]
    header: dict = field(default_factory=dict)
    path: Path | None = None

    @property
    def meta(self) -> dict:
        return self.header.get("meta", {})

    @property
    def decimation(self) -> int:
        return int(self.header.get("decimation", 1))

    @property
    def channels(self) -> tuple[str, ...]:
        return tuple(self.arrays)

    @property
    def duration(self) -> float:
        """Simulated time covered: last row's time + dt (the run's duration for a golden whose
        last tick is stored; otherwise at most ``decimation * dt`` short of it)."""
        default = (self.tick[-1] + 1) * self.dt if len(self.tick) else 0.0
        return float(self.header.get("duration", default))

    def column(self, channel: str, name: str) -> np.ndarray:
        names = self.task_names if channel in TASK_CHANNELS else self.joint_names
        return self.arrays[channel][:, names.index(name)]


def _versions() -> dict[str, str]:
    import hqp_bench

    out = {"hqp_bench": getattr(hqp_bench, "__version__", ""),
           "python": sys.version.split()[0], "numpy": np.__version__}
    for mod in ("mujoco", "proxsuite", "quadprog", "scipy"):
        try:
            from importlib.metadata import version

            out[mod] = version(mod)
        except Exception:  # noqa: BLE001 - a missing package is just not listed
            pass
    return out


def golden_from_trace(trace: Any, meta: Mapping[str, Any] | None = None,
                      decimation: int = DEFAULT_DECIMATION,
                      channels: Sequence[str] = GOLDEN_CHANNELS) -> Golden:
    """Decimate a trace (every ``decimation``-th tick, counted from tick 0; the last tick is
    always kept so that the golden covers the whole run) into a :class:`Golden`."""
    tr = _as_trace(trace)
    if decimation < 1:
        raise ValueError("decimation must be >= 1")
    bad = [c for c in channels if c not in CHANNELS]
    if bad:
        raise ValueError(f"unknown channel(s) {', '.join(bad)} (known: {', '.join(CHANNELS)})")
    n = int(tr.n_ticks)
    ticks = _ticks(np.asarray(tr.t[:n], float), float(tr.dt))
    keep = ticks % decimation == 0
    if n:
        keep[n - 1] = True
    rows = np.flatnonzero(keep)
    arrays = {c: np.ascontiguousarray(np.asarray(getattr(tr, c))[:n][rows], dtype=np.float64)
              for c in channels}
    header: dict[str, Any] = {
        "format": FORMAT,
        "dt": float(tr.dt),
        "decimation": int(decimation),
        "n_ticks": n,
        "duration": n * float(tr.dt),
        "joint_names": list(tr.joint_names),
        "task_names": list(tr.task_names),
        "channels": list(channels),
        "events": [[float(e.t), str(e.kind), str(e.detail)] for e in getattr(tr, "events", [])],
        "error": str(getattr(tr, "error", "") or ""),
        "versions": _versions(),
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "meta": _jsonable(dict(meta or {})),
    }
    return Golden(ticks[rows].astype(np.int64), np.asarray(tr.t[:n], float)[rows], float(tr.dt),
                  list(tr.joint_names), list(tr.task_names), arrays, header)


def save_golden(trace: Any, path: str | Path, meta: Mapping[str, Any] | None = None,
                decimation: int = DEFAULT_DECIMATION,
                channels: Sequence[str] = GOLDEN_CHANNELS) -> Path:
    """Write a golden of ``trace`` (a Trace, RunResult or :class:`Golden`) to ``path``
    (``.npz``, compressed). ``meta``: what made it (scenario, overrides, abrupt, duration,
    command, ...), stored in the header under ``meta``. Written atomically."""
    g = trace if isinstance(trace, Golden) else golden_from_trace(trace, meta, decimation, channels)
    if isinstance(trace, Golden) and meta:
        g.header = dict(g.header, meta=_jsonable(dict(meta)))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    payload = {"header": np.array(json.dumps(g.header, sort_keys=True)),
               "tick": g.tick.astype(np.int64), "t": g.t.astype(np.float64)}
    payload.update({f"ch_{c}": a for c, a in g.arrays.items()})
    with open(tmp, "wb") as f:
        np.savez_compressed(f, **payload)
    os.replace(tmp, path)
    g.path = path
    return path


def load_golden(path: str | Path) -> Golden:
    """Read a golden written by :func:`save_golden`.

    Raises FileNotFoundError for a missing file and ValueError for anything that is not a
    readable golden (not an npz, no header, unknown format, inconsistent shapes)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"{path}: no such file")
    if not path.is_file():
        raise ValueError(f"{path}: not a file")
    try:
        with np.load(path, allow_pickle=False) as z:
            files = set(z.files)
            if "header" not in files:
                raise ValueError(f"{path}: not an hqp_bench golden (no header)")
            header = json.loads(str(z["header"][()]))
            tick, t = z["tick"], z["t"]
            arrays = {k[3:]: z[k] for k in sorted(files) if k.startswith("ch_")}
    except ValueError as exc:
        if str(exc).startswith(str(path)):
            raise
        raise ValueError(f"{path}: not a readable golden ({_one_line(exc)})") from None
    except (OSError, zipfile.BadZipFile, EOFError, KeyError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not a readable golden ({type(exc).__name__}: "
                         f"{_one_line(exc)})") from None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        fmt = header.get("format") if isinstance(header, dict) else None
        raise ValueError(f"{path}: unknown golden format {fmt!r} (expected {FORMAT!r})")
    try:
        jn, tn = list(header["joint_names"]), list(header["task_names"])
        dt = float(header["dt"])
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"{path}: golden header lacks joint_names/task_names/dt") from None
    n = len(tick)
    if tick.ndim != 1 or t.shape != (n,) or not np.issubdtype(tick.dtype, np.integer):
        raise ValueError(f"{path}: golden tick/t arrays are malformed")
    for c, a in arrays.items():
        cols = len(tn) if c in TASK_CHANNELS else len(jn)
        if c not in CHANNELS or a.shape != (n, cols):
            raise ValueError(f"{path}: golden channel {c!r} has shape {a.shape}, "
                             f"expected ({n}, {cols})")
    return Golden(tick.astype(np.int64), t.astype(np.float64), dt, jn, tn, arrays, header, path)


def load_any(source: Any) -> Any:
    """A Trace or Golden from a path (``.npz`` golden, else MCAP), a RunResult, a Trace or a
    Golden. Raises FileNotFoundError / ValueError for unreadable files."""
    if isinstance(source, (str, Path)):
        from hqp_bench.io.files import check_input_file

        p = check_input_file(source, "recording or golden")  # not a FIFO, device or folder
        with open(p, "rb") as f:
            head = f.read(8)
        if p.suffix == ".npz" or head[:4] == b"PK\x03\x04":
            return load_golden(p)
        from hqp_bench.io.record import load

        tr = load(p)
        tr.meta.setdefault("path", str(p))
        return tr
    if isinstance(source, Golden):
        return source
    return _as_trace(source)


# =========================================================================== comparison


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
        return {k: _num(v) for k, v in self.__dict__.items()} | {"ok": self.ok}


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
            "n_compared": self.n_compared, "t_start": _num(self.t_start),
            "t_end": _num(self.t_end), "run_span": [_num(x) for x in self.run_span],
            "golden_span": [_num(x) for x in self.golden_span],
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


def parse_tolerance(value: Any, default: Mapping[str, float] | float) -> dict[str, float]:
    """A per-channel tolerance from ``None`` (the default), a number (every channel), a
    mapping, or a string ``"1e-6"`` / ``"tau=1e-5,q=1e-7"`` (others keep the default)."""
    base = dict(default) if isinstance(default, Mapping) else {c: float(default) for c in CHANNELS}
    if value is None:
        return base
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return {c: _check_tol(float(value), "tolerance") for c in CHANNELS}
    if isinstance(value, Mapping):
        items = list(value.items())
    elif isinstance(value, str):
        text = value.strip()
        if "=" not in text:
            try:
                return {c: _check_tol(float(text), "tolerance") for c in CHANNELS}
            except ValueError:
                raise ValueError(f"bad tolerance {value!r} (expected a number or "
                                 "CHANNEL=NUMBER[,...])") from None
        items = []
        for part in text.split(","):
            k, sep, v = part.partition("=")
            if not sep:
                raise ValueError(f"bad tolerance {part!r} (expected CHANNEL=NUMBER)")
            try:
                items.append((k.strip(), float(v)))
            except ValueError:
                raise ValueError(f"bad tolerance {part!r} (not a number)") from None
    else:
        raise ValueError(f"bad tolerance {value!r}")
    for k, v in items:
        if k not in CHANNELS:
            raise ValueError(f"unknown channel {k!r} in tolerance (known: {', '.join(CHANNELS)})")
        base[k] = _check_tol(float(v), f"tolerance of {k}")
    return base


def _check_tol(v: float, what: str) -> float:
    if not math.isfinite(v) or v < 0:
        raise ValueError(f"{what} must be a finite number >= 0 (got {v})")
    return v


def compare(run: Any, golden: Any, atol: Any = None, rtol: Any = None,
            channels: Iterable[str] | str | None = CHANNELS) -> Report:
    """Compare ``run`` with the reference ``golden`` (each: Trace, RunResult, Golden, or a
    path to an MCAP recording or a golden ``.npz``).

    Rows are aligned by tick index (``round(t / dt)``): a full-rate run is sampled at the
    golden's ticks; two decimated traces are compared on their common ticks. When the spans
    differ the overlap is compared and a note says so; a run that ends before the golden is a
    failure (``coverage_ok``). ``atol``/``rtol``: None (``DEFAULT_ATOL``/``DEFAULT_RTOL``),
    a number for every channel, a ``{channel: value}`` mapping or ``"tau=1e-5,q=1e-7"``.
    A channel the reference (or run) lacks, such as ``qd`` in a golden, is skipped with a note.
    Raises ValueError for unknown channels, different time steps or different joints.
    """
    a, b = load_any(run), load_any(golden)
    chans = _parse_channels(channels)
    atols = parse_tolerance(atol, DEFAULT_ATOL)
    rtols = parse_tolerance(rtol, DEFAULT_RTOL)
    sa, sb = _Series.of(a), _Series.of(b)
    if not math.isclose(sa.dt, sb.dt, rel_tol=1e-9):
        raise ValueError(f"different time steps: run dt = {sa.dt:g} s, golden dt = {sb.dt:g} s")
    if sa.joint_names != sb.joint_names:
        raise ValueError(f"different joints: run {sa.joint_names}, golden {sb.joint_names}")
    notes: list[str] = []
    if sa.error:
        notes.append(f"run ended with an error: {sa.error}")
    common, ia, ib = np.intersect1d(sa.tick, sb.tick, assume_unique=True, return_indices=True)
    t_b = sb.t[ib]
    span_a, span_b = sa.span, sb.span
    coverage_ok = True
    if not len(common):
        notes.append("run and golden have no tick in common")
        coverage_ok = False
    else:
        if sa.tick[-1] < sb.tick[-1]:
            coverage_ok = False
            notes.append(f"run ends at t = {span_a[1]:.4f} s, before the golden "
                         f"(t = {span_b[1]:.4f} s): only the overlap was compared")
        elif sa.tick[-1] > sb.tick[-1]:
            notes.append(f"run goes on to t = {span_a[1]:.4f} s, the golden ends at "
                         f"t = {span_b[1]:.4f} s: compared the overlap")
        if sa.tick[0] > sb.tick[0]:
            coverage_ok = False
            notes.append(f"run starts at t = {span_a[0]:.4f} s, after the golden "
                         f"(t = {span_b[0]:.4f} s)")
        inside = (sb.tick >= sa.tick[0]) & (sb.tick <= sa.tick[-1])
        missing = int(np.count_nonzero(inside)) - len(common)
        if missing > 0:
            notes.append(f"{missing} golden tick(s) inside the run's span are not in the run")
    results: list[ChannelResult] = []
    for ch in chans:
        cr = ChannelResult(ch, atols[ch], rtols[ch])
        results.append(cr)
        if ch not in sb.arrays:
            cr.skipped = "not in the golden"
            notes.append(f"channel {ch} skipped: not stored in the golden")
            continue
        if ch not in sa.arrays:
            cr.skipped = "not in the run"
            cr.skipped_as_failure = True
            notes.append(f"channel {ch} is in the golden but not in the run")
            continue
        if ch in TASK_CHANNELS:
            names = list(sb.task_names) + [n for n in sa.task_names if n not in sb.task_names]
        else:
            names = list(sb.joint_names)
        for name in names:
            col_a = sa.column(ch, name)
            col_b = sb.column(ch, name)
            note = ""
            if col_a is None:
                note = "task not in the run"
                col_a = np.full(len(sa.tick), np.nan)
            if col_b is None:
                note = "task not in the golden"
                col_b = np.full(len(sb.tick), np.nan)
            cr.columns.append(_compare_column(ch, name, col_a[ia], col_b[ib], t_b,
                                              cr.atol, cr.rtol, note))
        if ch in TASK_CHANNELS:
            for c in cr.columns:
                if c.note and c.nan_mismatch:
                    notes.append(f"{ch}: {c.column}: {c.note}")
    if all(c.skipped and not c.skipped_as_failure for c in results):
        raise ValueError(f"none of the channels {', '.join(chans)} is in the golden "
                         f"(it has {', '.join(sb.arrays) or 'none'})")
    if not len(common):
        t0 = t1 = float("nan")
    else:
        t0, t1 = float(t_b[0]), float(t_b[-1])
    return Report(sa.label, sb.label, results, int(len(common)), t0, t1, span_a, span_b,
                  notes, coverage_ok)


def _compare_column(ch: str, name: str, a: np.ndarray, b: np.ndarray, t: np.ndarray,
                    atol: float, rtol: float, note: str) -> ColumnResult:
    na, nb = np.isnan(a), np.isnan(b)
    nan_mis = na != nb
    both = ~(na | nb)
    # numpy.isclose: |a - b| <= atol + rtol |b| (b the golden), inf == inf, NaN == NaN
    exceed = ~np.isclose(a, b, rtol=rtol, atol=atol, equal_nan=True)
    with np.errstate(invalid="ignore", over="ignore"):
        diff = np.abs(a - b)
    finite = both & np.isfinite(diff)
    if finite.any():
        d = np.where(finite, diff, -1.0)
        k = int(np.argmax(d))
        max_diff, t_max = float(d[k]), float(t[k])
    else:
        max_diff, t_max = 0.0, float("nan")
    n_ex = int(np.count_nonzero(exceed))
    if n_ex:
        k = int(np.argmax(exceed))
        fe_t = float(t[k])
        fe_d = float(diff[k]) if both[k] else float("nan")
    else:
        fe_t = fe_d = None
    n_nan = int(np.count_nonzero(nan_mis))
    fn_t = float(t[int(np.argmax(nan_mis))]) if n_nan else None
    return ColumnResult(ch, name, max_diff, t_max, n_ex, fe_t, fe_d, n_nan, fn_t, note)


class _Series:
    """Either side of a comparison, reduced to ticks, times, names and channel arrays."""

    def __init__(self, label, tick, t, dt, joint_names, task_names, arrays, error=""):
        self.label, self.tick, self.t, self.dt = label, tick, t, dt
        self.joint_names, self.task_names, self.arrays = joint_names, task_names, arrays
        self.error = error
        self._tindex = {n: i for i, n in enumerate(task_names)}
        self._jindex = {n: i for i, n in enumerate(joint_names)}

    @classmethod
    def of(cls, x: Any) -> "_Series":
        if isinstance(x, Golden):
            label = _short(x.path) if x.path is not None else x.meta.get("case", "golden")
            return cls(label, x.tick, x.t, x.dt, list(x.joint_names), list(x.task_names),
                       dict(x.arrays), str(x.header.get("error", "")))
        n = int(x.n_ticks)
        t = np.asarray(x.t[:n], float)
        tick = _ticks(t, float(x.dt))
        if n > 1 and np.any(np.diff(tick) <= 0):
            raise ValueError("trace tick times are not strictly increasing")
        arrays = {c: np.asarray(getattr(x, c))[:n] for c in CHANNELS if hasattr(x, c)}
        meta = getattr(x, "meta", {}) or {}
        prov = getattr(x, "provenance", {}) or {}
        label = prov.get("path") or meta.get("path") or meta.get("label") or "run"
        if prov.get("path") or meta.get("path"):
            label = _short(label)
        return cls(str(label), tick, t, float(x.dt), list(x.joint_names), list(x.task_names),
                   arrays, str(getattr(x, "error", "") or ""))

    @property
    def span(self) -> tuple[float, float]:
        return (float(self.t[0]), float(self.t[-1])) if len(self.t) else (math.nan, math.nan)

    def column(self, ch: str, name: str) -> np.ndarray | None:
        idx = (self._tindex if ch in TASK_CHANNELS else self._jindex).get(name)
        return None if idx is None else self.arrays[ch][:, idx]


def _short(path: Any) -> str:
    """A path relative to the working directory when it is inside it."""
    p = Path(path)
    try:
        return str(p.resolve().relative_to(Path.cwd().resolve()))
    except (ValueError, OSError):
        return str(p)


def _ticks(t: np.ndarray, dt: float) -> np.ndarray:
    if dt <= 0:
        raise ValueError(f"bad time step dt = {dt}")
    if not np.all(np.isfinite(t)):
        raise ValueError("trace has non-finite tick times")
    return np.rint(t / dt).astype(np.int64)


def _as_trace(x: Any) -> Any:
    if isinstance(x, Golden):
        return x
    tr = getattr(x, "trace", x)  # RunResult
    for attr in ("t", "dt", "n_ticks", "joint_names", "task_names"):
        if not hasattr(tr, attr):
            raise TypeError(f"cannot compare a {type(x).__name__}: expected a Trace, RunResult, "
                            "Golden or a path")
    return tr


def _parse_channels(channels: Iterable[str] | str | None) -> tuple[str, ...]:
    if channels is None:
        return CHANNELS
    if isinstance(channels, str):
        channels = [c.strip() for c in channels.split(",") if c.strip()]
    out = tuple(channels)
    bad = [c for c in out if c not in CHANNELS]
    if bad:
        raise ValueError(f"unknown channel(s) {', '.join(map(repr, bad))} "
                         f"(known: {', '.join(CHANNELS)})")
    if not out:
        raise ValueError("no channel to compare")
    return tuple(dict.fromkeys(out))


def _num(v: Any) -> Any:
    if isinstance(v, (float, np.floating)):
        v = float(v)
        return v if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def _jsonable(x: Any) -> Any:
    def default(o: Any) -> Any:
        return o.tolist() if hasattr(o, "tolist") else str(o)

    return json.loads(json.dumps(x, default=default))


def _one_line(exc: Any) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


# =========================================================================== command line


def add_compare_arguments(p: Any) -> Any:
    """The options of ``hqp-bench compare`` on an argparse (sub)parser."""
    p.add_argument("run", help="the run: an MCAP recording (hqp-bench run) or a golden .npz")
    p.add_argument("golden", help="the reference: a golden .npz (or an MCAP recording)")
    p.add_argument("--atol", default=None, metavar="TOL",
                   help="absolute tolerance: a number for every channel or CHANNEL=TOL[,...] "
                   "(default " + ",".join(f"{k}={v:g}" for k, v in DEFAULT_ATOL.items()) + ")")
    p.add_argument("--rtol", default=None, metavar="TOL",
                   help=f"relative tolerance, same forms (default {DEFAULT_RTOL:g})")
    p.add_argument("--channels", default=None, metavar="LIST",
                   help="comma-separated channels to compare (default: " + ",".join(CHANNELS) + ")")
    p.add_argument("--json", action="store_true", help="print the report as JSON")
    if not getattr(p, "epilog", None):
        p.epilog = ("Exit status: 0 within tolerance, 1 a regression, 2 bad input (missing or "
                    "corrupt file, unknown channel, bad tolerance). See docs/regression.md.")
    return p


def compare_main(args: Any) -> int:
    """``hqp-bench compare RUN GOLDEN [--atol] [--rtol] [--channels] [--json]``.

    ``args`` needs ``run`` and ``golden``; ``atol``, ``rtol``, ``channels``, ``json`` are
    optional (None: defaults). Prints the report; returns 0 within tolerance, 1 when not,
    2 on bad input (missing/corrupt file, unknown channel, bad tolerance) with one line on
    stderr."""
    prog = "hqp-bench compare"
    try:
        chans = getattr(args, "channels", None)  # '' or ',' is no channel: an error, not OK
        channels = _parse_channels(chans)
        atol = parse_tolerance(getattr(args, "atol", None), DEFAULT_ATOL)
        rtol = parse_tolerance(getattr(args, "rtol", None), DEFAULT_RTOL)
        run = load_any(args.run)
        golden = load_any(args.golden)
        report = compare(run, golden, atol=atol, rtol=rtol, channels=channels)
    except (FileNotFoundError, ValueError, TypeError, OSError) as exc:
        print(f"{prog}: {_one_line(exc)}", file=sys.stderr)
        return 2
    if getattr(args, "json", False):
        from hqp_bench.io.jsonout import dumps

        print(dumps(report.as_dict(), indent=2))
    else:
        print(report.format())
    return 0 if report.ok else 1
