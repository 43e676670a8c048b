"""Run independent tasks serially, in local worker processes, or on a Dask cluster.

    results = run_tasks(fn, tasks, backend="processes", workers=2, on_result=lambda i, r: ...)

* ``"serial"``: in this process, in order.
* ``"processes"``: a local pool of ``workers`` processes (spawned, so numba and torch start clean).
* ``"dask"``: ``dask.distributed`` — the cluster at ``scheduler`` (``"tcp://host:8786"``, or a
  scheduler file path ending in ``.json``), or a ``LocalCluster`` of ``workers`` single-threaded worker
  processes when none is given. Install with ``pip install 'usv-gym[distributed]'``.

Every backend calls ``on_result(index, result)`` in this process as tasks finish (in completion
order), so callers can write partial results as they arrive, and returns the results in task order.
A task that raises is retried up to ``retries`` times; a worker that dies has its tasks rescheduled
(Dask does this itself; the process pool is rebuilt). Results do not depend on the backend: each task
must be a pure function of its arguments (the callers pass every seed explicitly).
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

__all__ = ["BACKENDS", "BackendError", "run_tasks", "default_workers"]

BACKENDS = ("serial", "processes", "dask")


class BackendError(ValueError):
    """A backend cannot be used as asked (unknown name, Dask not installed, unreachable scheduler)."""


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def run_tasks(
    fn: Callable[[Any], Any],
    tasks: Sequence[Any],
    backend: str = "serial",
    workers: int | None = None,
    scheduler: str | None = None,
    retries: int = 2,
    on_result: Callable[[int, Any], None] | None = None,
) -> list:
    """Run ``fn(task)`` for every task on ``backend``; see the module docstring."""
    if backend not in BACKENDS:
        raise BackendError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise BackendError(f"workers must be an integer >= 1, got {workers!r}")
    if not isinstance(retries, int) or retries < 0:
        raise BackendError(f"retries must be an integer >= 0, got {retries!r}")
    if scheduler is not None and backend != "dask":
        raise BackendError("--scheduler is only used with the dask backend")
    tasks = list(tasks)
    results: list = [None] * len(tasks)

    def done(i, r):
        results[i] = r
        if on_result is not None:
            on_result(i, r)

    if not tasks:
        return results
    if backend == "serial":
        for i, t in enumerate(tasks):
            done(i, _with_retries(fn, t, retries))
    elif backend == "processes":
        _run_processes(fn, tasks, workers or default_workers(), retries, done)
    else:
        _run_dask(fn, tasks, workers or default_workers(), scheduler, retries, done)
    return results


def _with_retries(fn, task, retries):
    for attempt in range(retries + 1):
        try:
            return fn(task)
        except Exception:
            if attempt == retries:
                raise
    raise AssertionError("unreachable")  # pragma: no cover


def _run_processes(fn, tasks, workers, retries, done) -> None:
    ctx = mp.get_context("spawn")
    pending = dict(enumerate(tasks))
    attempts = dict.fromkeys(pending, 0)
    while pending:
        with ProcessPoolExecutor(max_workers=min(workers, len(pending)), mp_context=ctx) as pool:
            futs = {pool.submit(fn, t): i for i, t in pending.items()}
            broken = False
            while futs:
                finished, _ = wait(futs, return_when=FIRST_COMPLETED)
                for f in finished:
                    i = futs.pop(f)
                    try:
                        r = f.result()
                    except BrokenProcessPool:  # a worker died: rebuild the pool, resubmit what is left
                        broken = True
                        continue
                    except Exception:
                        attempts[i] += 1
                        if attempts[i] > retries:
                            raise
                        futs[pool.submit(fn, pending[i])] = i
                        continue
                    del pending[i]
                    done(i, r)
                if broken:
                    for f in futs:
                        f.cancel()
                    break
            if broken:
                for i in pending:
                    attempts[i] += 1
                    if attempts[i] > retries + 1:
                        raise BackendError("worker processes keep dying; giving up")


def _run_dask(fn, tasks, workers, scheduler, retries, done) -> None:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise BackendError("the dask backend needs dask.distributed: pip install 'usv-gym[distributed]'") from None
    cluster = None
    try:
        if scheduler is None:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
            client = Client(cluster)
        elif scheduler.endswith(".json"):
            client = Client(scheduler_file=scheduler, timeout="20s")
        else:
            client = Client(scheduler, timeout="20s")
    except OSError as exc:
        if cluster is not None:
            cluster.close()
        raise BackendError(f"cannot reach the Dask scheduler {scheduler!r}: {exc}") from None
    try:
        futs = [client.submit(fn, t, retries=retries, pure=False) for t in tasks]
        index = {f.key: i for i, f in enumerate(futs)}
        for f in as_completed(futs):
            done(index[f.key], f.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
