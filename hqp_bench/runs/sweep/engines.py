"""Where the variants run: a local process pool (``processes``) or Ray tasks (``ray``).

Both call :func:`hqp_bench.runs.sweep.worker.run_variant` on the same plain-data tasks, so both
give the same rows (apart from the wall-clock columns). Each engine is a generator of rows in
completion order; closing it (the end, Ctrl-C, an error) stops what still runs.
"""

from __future__ import annotations

import logging
import multiprocessing
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Iterator

from hqp_bench.machine import usable_cpus
from hqp_bench.runs.sweep import worker
from hqp_bench.runs.sweep.results import failed_row
from hqp_bench.runs.sweep.spec import CampaignError

RAY_MISSING = ("--engine ray needs Ray, an optional extra: pip install 'hqp-bench[ray]' "
               "(docs/campaigns.md)")


def default_workers() -> int:
    """The CPUs this process may use."""
    return usable_cpus()


def _lost(task: dict, why: str) -> dict:
    row = failed_row(why)
    row.update(hash=task["hash"], wall_s=None, recording="")
    return row


#: how many times a variant that was running when its worker died is started again before it is
#: a failed row (a variant that kills its worker every time must not take the sweep with it)
WORKER_DEATH_RETRIES = 1


def processes(tasks: list[dict], workers: int, run=None) -> Iterator[dict]:
    """A pool of ``workers`` fresh (spawned) processes, one BLAS thread each, that end with the
    sweep however it ends (:func:`worker.die_with_parent`).

    A worker that dies (``kill -9``, a crash in C) breaks the whole pool, and every future of it
    fails. Only the variants that had started then count the death (each task announces its
    start on a queue); the variants that never started go into a fresh pool as they were. A
    started variant runs again up to :data:`WORKER_DEATH_RETRIES` times, then is a failed row.
    ``run`` (default :func:`worker.run_announced`) is what a worker calls on a task; it must
    call :func:`worker.announce` first.
    """
    import os

    if not tasks:
        return
    ctx = multiprocessing.get_context("spawn")
    deaths: dict[str, int] = {}
    todo = list(tasks)
    while todo:
        started = ctx.SimpleQueue()
        ex = ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=ctx,
                                 initializer=worker.init_worker,
                                 initargs=(os.getpid(), started))
        futures = {ex.submit(run or worker.run_announced, t): t for t in todo}
        pending = set(futures)
        clean = False
        broken: list[dict] = []
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    try:
                        yield f.result()
                    except BrokenProcessPool:
                        broken.append(futures[f])
                    except Exception as exc:  # e.g. the task or its result does not pickle
                        yield _lost(futures[f], f"the worker process failed: {type(exc).__name__}: {exc}")
            clean = True
        finally:
            if clean:
                ex.shutdown(wait=True)
            else:  # interrupted: cancel what has not started and end the workers that run
                ex.shutdown(wait=False, cancel_futures=True)
                _end_children()
        ran: set[str] = set()
        while not started.empty():
            ran.add(started.get())
        started.close()
        todo = []
        for t in broken:
            if t["hash"] not in ran:
                todo.append(t)  # never started: not its fault
                continue
            deaths[t["hash"]] = deaths.get(t["hash"], 0) + 1
            if deaths[t["hash"]] > WORKER_DEATH_RETRIES:
                yield _lost(t, f"the worker process running it died {deaths[t['hash']]} times "
                            "(killed, or a crash outside Python)")
            else:
                todo.append(t)
        if broken and not ran:  # the pool broke before any task started: it would again
            for t in todo:
                yield _lost(t, "the worker processes died before they could start a variant")
            return


def _end_children() -> None:
    for p in multiprocessing.active_children():
        p.terminate()
    for p in multiprocessing.active_children():
        p.join(timeout=5)


def ray_available() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def ray_tasks(tasks: list[dict], workers: int | None, address: str | None,
              quiet: bool = False) -> Iterator[dict]:
    """One Ray task (1 CPU) per variant, on a local Ray instance started for the sweep (with
    ``workers`` CPUs) or on the cluster at ``address``. A Ray already initialised in this
    process is used as it is and left running."""
    try:
        import ray
    except ImportError:
        raise CampaignError(RAY_MISSING) from None
    started = False
    if not ray.is_initialized():
        kw = dict(log_to_driver=not quiet, logging_level=logging.WARNING if quiet else logging.INFO)
        try:
            if address:  # the cluster's (or the job's) runtime environment stays as it is
                ray.init(address=address, **kw)
            else:
                ray.init(num_cpus=workers or default_workers(), include_dashboard=False,
                         runtime_env={"env_vars": {v: "1" for v in worker.THREAD_VARS}}, **kw)
        except (ConnectionError, RuntimeError, ValueError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise CampaignError(f"--engine ray: cannot start or reach Ray"
                                f"{' at ' + address if address else ''}: {first}") from None
        started = True
    remote = ray.remote(num_cpus=1, max_retries=0)(_ray_run_variant)
    refs = {remote.remote(t): t for t in tasks}
    pending = list(refs)
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for r in done:
                try:
                    yield ray.get(r)
                except ray.exceptions.RayError as exc:
                    first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
                    yield _lost(refs[r], f"the Ray task failed: {type(exc).__name__}: {first}")
    finally:
        for r in pending:
            ray.cancel(r, force=True)
        if started:
            ray.shutdown()


def _ray_run_variant(task: dict) -> dict:
    """The Ray task: one BLAS thread (Ray reuses its worker processes), then the variant."""
    worker.limit_threads()
    return worker.run_variant(task)
