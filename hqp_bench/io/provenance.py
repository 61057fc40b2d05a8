"""Where a recording came from: versions, git commit, command line (the ``hqp_bench`` MCAP
metadata record), and the run's ``meta`` stored in it and read back."""

from __future__ import annotations

import datetime as _dt
import json
import subprocess
import sys
from typing import Any, Sequence

import numpy as np

__all__ = ["provenance", "run_metadata", "meta_from_record", "METADATA_NAME",
           "RUN_METADATA_NAME", "FORMAT", "RESERVED"]

METADATA_NAME = "hqp_bench"  # written when the first ticks are written (or at finish)
RUN_METADATA_NAME = "hqp_bench.run"  # written by finish(): n_ticks, stacks, interruption
FORMAT = "hqp_bench.mcap/1"


def jsonable(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, (set, frozenset, tuple)):
        return list(x)
    return str(x)


def git_commit() -> str:
    """``git rev-parse HEAD`` of the source checkout (``-dirty`` if tracked files changed);
    "" when not run from a checkout or git is unavailable. Never raises."""
    from hqp_bench.resources import checkout_root

    root = checkout_root()
    if root is None:  # an installed copy: no checkout of ours
        return ""
    try:
        out = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=2.0, check=False)
        commit = out.stdout.strip() if out.returncode == 0 else ""
        if commit:
            dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain",
                                    "--untracked-files=no"], capture_output=True, text=True,
                                   timeout=2.0, check=False)
            if dirty.returncode == 0 and dirty.stdout.strip():
                commit += "-dirty"
        return commit
    except (OSError, subprocess.SubprocessError):
        return ""


def dist_version(name: str) -> str:
    try:
        from importlib.metadata import version

        return version(name)
    except Exception:  # noqa: BLE001 - a missing package is "unknown", never an error
        return ""


RESERVED = {"format", "hqp_bench_version", "git_commit", "mujoco_version", "proxsuite_version",
             "python_version", "command_line", "created_utc", "joint_names", "task_names", "dt",
             "meta_encoding"}


def provenance() -> dict[str, str]:
    """Versions, git commit, command line and creation time (the fixed part of the
    ``hqp_bench`` metadata record; computed once, when a recorder is created)."""
    import hqp_bench

    try:
        import mujoco

        mj_version = mujoco.__version__
    except Exception:  # noqa: BLE001
        mj_version = ""
    return {
        "format": FORMAT,
        "hqp_bench_version": getattr(hqp_bench, "__version__", ""),
        "git_commit": git_commit(),
        "mujoco_version": mj_version,
        "proxsuite_version": dist_version("proxsuite"),
        "python_version": sys.version.split()[0],
        "command_line": json.dumps(list(sys.argv)),
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
    }


def run_metadata(joint_names: Sequence[str], task_names: Sequence[str], dt: float,
                 meta: dict | None = None, prov: dict[str, str] | None = None) -> dict[str, str]:
    """The ``hqp_bench`` MCAP metadata record: provenance, the run's layout and ``meta``.

    ``meta`` values are stored as-is when they are strings (so a scenario's YAML text reads
    naturally in Foxglove/Rerun) and as JSON otherwise; ``meta_encoding`` says which, so
    :func:`load` gives the dict back. Keys that clash with the record's own get a ``meta.``
    prefix.
    """
    rec = dict(prov if prov is not None else provenance())
    rec.update({
        "joint_names": json.dumps(list(joint_names)),
        "task_names": json.dumps(list(task_names)),
        "dt": repr(float(dt)),
    })
    encoding: dict[str, list[str]] = {}
    for key, value in (meta or {}).items():
        key = str(key)
        stored = f"meta.{key}" if key in RESERVED or key.startswith("meta.") else key
        if isinstance(value, str):
            rec[stored] = value
            encoding[stored] = [key, "text"]
        else:
            rec[stored] = json.dumps(value, default=jsonable)
            encoding[stored] = [key, "json"]
    rec["meta_encoding"] = json.dumps(encoding)
    return rec


def meta_from_record(rec: dict[str, str]) -> dict:
    try:
        encoding = json.loads(rec.get("meta_encoding", "{}"))
    except json.JSONDecodeError:
        encoding = {}
    meta: dict = {}
    for stored, (key, how) in encoding.items():
        if stored not in rec:
            continue
        if how == "json":
            try:
                meta[key] = json.loads(rec[stored])
            except json.JSONDecodeError:
                meta[key] = rec[stored]
        else:
            meta[key] = rec[stored]
    return meta
