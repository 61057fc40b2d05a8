"""Where the variants run: a local process pool (``processes``) or Ray tasks (``ray``).

Both call :func:`hqp_bench.runs.sweep.worker.run_variant` on the same plain-data tasks, so both
give the same rows (apart from the wall-clock columns). Each engine is a generator of rows in
completion order; closing it (the end, Ctrl-C, an error) stops what still runs.
"""

from __future__ import annotations

import logging
import multiprocessing
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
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


def processes(tasks: list[dict], workers: int) -> Iterator[dict]:
    """A pool of ``workers`` fresh (spawned) processes, one BLAS thread each."""
    if not tasks:
        return
    ctx = multiprocessing.get_context("spawn")
    ex = ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=ctx,
                             initializer=worker.init_worker)
    futures = {ex.submit(worker.run_variant, t): t for t in tasks}
    pending = set(futures)
    clean = False
    try:
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                try:
                    yield f.result()
                except Exception as exc:  # e.g. a worker process died (BrokenProcessPool)
                    yield _lost(futures[f], f"the worker process failed: {type(exc).__name__}: {exc}")
        clean = True
    finally:
        if clean:
            ex.shutdown(wait=True)
        else:  # interrupted: cancel what has not started and end the workers that run
            ex.shutdown(wait=False, cancel_futures=True)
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
