"""The golden format: compact, decimated copies of reference runs (``.npz``, compressed).

A golden holds the tick times and indices, the joint-space channels ``q`` and ``tau``, the
per-task ``beta`` and ``task_error`` columns (NaN where the task is not in use), and a JSON
header with the scenario, overrides, abrupt flag, duration, decimation, versions and the
command that made it. :func:`save_golden` writes one, :func:`load_golden` reads it back as a
:class:`Golden`, :func:`load_any` reads a golden or an MCAP recording. The comparison is
:mod:`hqp_bench.io.compare`; the format: ``docs/regression.md``.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

__all__ = ["CHANNELS", "DEFAULT_DECIMATION", "FORMAT", "GOLDEN_CHANNELS", "Golden",
           "TASK_CHANNELS", "as_trace", "golden_from_trace", "jsonable", "load_any",
           "load_golden", "one_line", "save_golden", "tick_indices"]

FORMAT = "hqp_bench.golden/1"
#: every channel :func:`~hqp_bench.io.compare.compare` knows; ``qd`` is not stored in goldens by default
CHANNELS = ("q", "qd", "tau", "beta", "task_error")
GOLDEN_CHANNELS = ("q", "tau", "beta", "task_error")
TASK_CHANNELS = ("beta", "task_error")  # columns are tasks (by name)
DEFAULT_DECIMATION = 10  # 2 kHz -> 200 Hz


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
    tr = as_trace(trace)
    if decimation < 1:
        raise ValueError("decimation must be >= 1")
    bad = [c for c in channels if c not in CHANNELS]
    if bad:
        raise ValueError(f"unknown channel(s) {', '.join(bad)} (known: {', '.join(CHANNELS)})")
    n = int(tr.n_ticks)
    ticks = tick_indices(np.asarray(tr.t[:n], float), float(tr.dt))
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
        "meta": jsonable(dict(meta or {})),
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
        g.header = dict(g.header, meta=jsonable(dict(meta)))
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
        raise ValueError(f"{path}: not a readable golden ({one_line(exc)})") from None
    except (OSError, zipfile.BadZipFile, EOFError, KeyError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not a readable golden ({type(exc).__name__}: "
                         f"{one_line(exc)})") from None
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
    return as_trace(source)


def tick_indices(t: np.ndarray, dt: float) -> np.ndarray:
    """The tick index ``round(t / dt)`` of each time (ValueError for a bad dt or time)."""
    if dt <= 0:
        raise ValueError(f"bad time step dt = {dt}")
    if not np.all(np.isfinite(t)):
        raise ValueError("trace has non-finite tick times")
    return np.rint(t / dt).astype(np.int64)


def as_trace(x: Any) -> Any:
    """A Golden as it is, a RunResult's trace, or a Trace (TypeError for anything else)."""
    if isinstance(x, Golden):
        return x
    tr = getattr(x, "trace", x)  # RunResult
    for attr in ("t", "dt", "n_ticks", "joint_names", "task_names"):
        if not hasattr(tr, attr):
            raise TypeError(f"cannot compare a {type(x).__name__}: expected a Trace, RunResult, "
                            "Golden or a path")
    return tr


def jsonable(x: Any) -> Any:
    """``x`` as plain JSON values (arrays as lists, anything else unknown as its str)."""
    def default(o: Any) -> Any:
        return o.tolist() if hasattr(o, "tolist") else str(o)

    return json.loads(json.dumps(x, default=default))


def one_line(exc: Any) -> str:
    """An exception's message on one line (its type's name if it has none)."""
    return " ".join(str(exc).split()) or type(exc).__name__
