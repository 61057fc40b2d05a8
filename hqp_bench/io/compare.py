"""Trace regression testing: a tolerance-aware comparison of a run with a reference.

:func:`compare` aligns a run (a :class:`~hqp_bench.signals.trace.Trace`, a ``RunResult``, an MCAP
recording or a golden) with a reference (usually a golden, :mod:`hqp_bench.io.golden_format`)
by *tick index*, and checks every channel column by column against
``|a - b| <= atol + rtol * |b|`` (``b`` the reference). A task in use on one side and not on the
other (NaN on one side only) is an exceedance too. The
:class:`~hqp_bench.io.compare_report.Report` gives, per channel and column, the largest
difference, where it is, and the first time the tolerance is exceeded. ``hqp-bench compare RUN
GOLDEN`` is :func:`compare_main`. The golden format's names (:class:`Golden`,
:func:`save_golden`, :func:`load_golden`, ...) and the report's are importable from here too.
Format and the choice of tolerances: ``docs/regression.md``.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any, Iterable, Mapping

import numpy as np

from hqp_bench.io.compare_report import ChannelResult, ColumnResult, Report
from hqp_bench.io.golden_format import (CHANNELS, DEFAULT_DECIMATION, FORMAT, GOLDEN_CHANNELS,
                                        TASK_CHANNELS, Golden, golden_from_trace, load_any,
                                        load_golden, one_line, save_golden, tick_indices)

__all__ = [
    "CHANNELS", "GOLDEN_CHANNELS", "DEFAULT_ATOL", "DEFAULT_RTOL", "DEFAULT_DECIMATION",
    "FORMAT", "Golden", "ColumnResult", "ChannelResult", "Report",
    "golden_from_trace", "save_golden", "load_golden", "load_any", "compare",
    "parse_tolerance", "add_compare_arguments", "compare_main",
]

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
        tick = tick_indices(t, float(x.dt))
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
        print(f"{prog}: {one_line(exc)}", file=sys.stderr)
        return 2
    if getattr(args, "json", False):
        from hqp_bench.io.jsonout import dumps

        print(dumps(report.as_dict(), indent=2))
    else:
        print(report.format())
    return 0 if report.ok else 1
