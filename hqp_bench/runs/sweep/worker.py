"""Run one variant in a worker and return its result row (the one code path of both engines).

A task is plain data (:func:`make_task`): the variant's validated scenario YAML, so a worker
needs hqp-bench installed but not the scenario file. The worker validates it again (the
scenario hash must match the one the campaign validated), runs it without a progress bar and
turns the metrics into a row (:func:`hqp_bench.runs.sweep.results.metric_row`).

This module imports nothing heavy at the top: :func:`init_worker` first limits every worker to
one BLAS/OpenMP thread (environment variables before numpy is loaded, and ``threadpoolctl``
for whatever is loaded already), so that N workers use N cores, not N x cores.
"""

from __future__ import annotations

import os
import signal
import time
import traceback

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
               "BLIS_NUM_THREADS", "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")


def limit_threads() -> None:
    """One BLAS / OpenMP thread in this process."""
    for var in THREAD_VARS:
        os.environ[var] = "1"
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)


_started = None  # the pool's queue of started tasks (init_worker)


def init_worker(parent_pid: int | None = None, started=None) -> None:
    """Process-pool initializer: one BLAS thread; Ctrl-C is the parent's to handle (it ends the
    workers), so a worker does not print a traceback of its own. With ``parent_pid`` the worker
    ends when the sweep does, however it ends (``kill -9`` included: :func:`die_with_parent`);
    with ``started`` (a queue) every task announces its hash there before it runs, so that the
    sweep can tell the variants a dead worker was running from those that never started."""
    global _started
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parent_pid is not None:
        die_with_parent(parent_pid)
    _started = started
    limit_threads()


def die_with_parent(parent_pid: int, poll_s: float = 1.0) -> None:
    """End this process when ``parent_pid`` ends: Linux's parent-death signal (SIGKILL, so
    at once), and everywhere a daemon thread that polls the parent's pid (``os.getppid``
    changes when the parent is gone) and leaves with ``os._exit``."""
    import threading

    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass  # not Linux: the thread below does it
    if os.getppid() != parent_pid:  # the parent ended before the signal was armed
        os._exit(1)

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def announce(task: dict) -> None:
    """Put the task's hash on the pool's started queue (if this worker has one)."""
    if _started is not None:
        _started.put(task["hash"])


def run_announced(task: dict) -> dict:
    """:func:`run_variant`, announced first (:func:`announce`)."""
    announce(task)
    return run_variant(task)


def blas_threads() -> list[int]:
    """The thread counts of the thread pools loaded in this process (tests)."""
    from threadpoolctl import threadpool_info

    import numpy  # noqa: F401  (loads numpy's BLAS)

    return [int(p["num_threads"]) for p in threadpool_info()]


def make_task(variant, record_path: str | None, record_mode: str, command_line: str) -> dict:
    sc = variant.scenario
    return {
        "variant": variant.id, "hash": variant.hash, "text": sc.text, "source": sc.source,
        "base_dir": os.path.dirname(os.path.abspath(sc.source)),
        "record_path": record_path, "record_mode": record_mode, "command_line": command_line,
    }


def run_variant(task: dict) -> dict:
    """Run one task; never raises for a failing run (the row says ``failed`` and why)."""
    from hqp_bench.runs.runner import run_scenario
    from hqp_bench.scenario.loading import parse_scenario
    from hqp_bench.runs.sweep.results import failed_row, metric_row
    from hqp_bench.runs.sweep.spec import scenario_hash

    t0 = time.perf_counter()
    argv = [task["command_line"], f"(variant {task['variant']})"]
    try:
        sc = parse_scenario(task["text"], task["source"], base_dir=task["base_dir"])
        if scenario_hash(sc) != task["hash"]:
            raise RuntimeError("the scenario does not validate to the campaign's scenario on this "
                               "worker (another hqp-bench version or model file?)")
        mode, path = task["record_mode"], task["record_path"]
        # (measure_priority, abrupt: set by hqp-bench strategies, not by a sweep)
        res = run_scenario(sc, record=mode == "all", out=path if mode == "all" else None,
                           quiet=True, argv=argv, abrupt=task.get("abrupt", False),
                           measure_priority=task.get("measure_priority", False))
        if res.trace.interrupted:
            return {"hash": task["hash"], "interrupted": True}
        row = metric_row(res.metrics)
        recording = str(res.path) if res.path is not None else ""
        if row["status"] == "failed" and mode == "failed" and path:
            # the run is deterministic: run it again, recorded, for the post-mortem
            recording = str(run_scenario(sc, record=True, out=path, quiet=True, argv=argv).path)
    except KeyboardInterrupt:
        return {"hash": task["hash"], "interrupted": True}
    except Exception as exc:  # a failed variant is a row, not the end of the campaign
        tb = traceback.extract_tb(exc.__traceback__)
        where = f" ({os.path.basename(tb[-1].filename)}:{tb[-1].lineno})" if tb else ""
        row, recording = failed_row(f"{type(exc).__name__}: {exc}{where}"), ""
    row["wall_s"] = time.perf_counter() - t0
    row["hash"] = task["hash"]
    row["recording"] = recording
    return row
