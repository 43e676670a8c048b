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
must be a pure function of its arguments (the callers pass every seed explicitly). A task function whose
failures are deterministic (a controller fault) should catch and record them itself rather than raise:
retrying them only repeats them.

Worker processes of the ``"processes"`` backend exit within about a second when the process that started
them dies, even by SIGKILL: on Linux the kernel sends them SIGKILL (``prctl(PR_SET_PDEATHSIG)``), and on
every platform a watchdog thread polls the parent's PID. A Dask scheduler is given ``timeout`` seconds
(default :data:`CONNECT_TIMEOUT`) to answer and to have at least one worker; a missing or unreadable
scheduler file fails at once. Both raise :class:`BackendError`.
"""

from __future__ import annotations

import json
import math
import multiprocessing as mp
import os
import sys
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any

__all__ = ["BACKENDS", "CONNECT_TIMEOUT", "BackendError", "run_tasks", "default_workers"]

BACKENDS = ("serial", "processes", "dask")
CONNECT_TIMEOUT = 20.0  # s, for a Dask scheduler to answer and to show a worker
PARENT_POLL = 0.5  # s, period of the worker's parent-death watchdog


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
    timeout: float = CONNECT_TIMEOUT,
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
    if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not 0 < timeout < math.inf:
        raise BackendError(f"timeout must be a finite number of seconds > 0, got {timeout!r}")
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
        _run_dask(fn, tasks, workers or default_workers(), scheduler, retries, done, float(timeout))
    return results


def _with_retries(fn, task, retries):
    for attempt in range(retries + 1):
        try:
            return fn(task)
        except Exception:
            if attempt == retries:
                raise
    raise AssertionError("unreachable")  # pragma: no cover


def _exit_with_parent(parent: int) -> None:
    """Worker initializer: end this process when ``parent`` (the process that started the pool) dies.

    Linux: the kernel sends SIGKILL at the parent's death (PR_SET_PDEATHSIG, set through libc's prctl).
    Everywhere: a daemon thread polls ``os.getppid()`` (re-parenting changes it) every :data:`PARENT_POLL` s
    and exits at once, so an orphaned worker does not finish a task nobody will read."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal

            libc = ctypes.CDLL(None, use_errno=True)
            PR_SET_PDEATHSIG = 1
            libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # pragma: no cover - no libc prctl: the watchdog alone
            pass
    if os.getppid() != parent:  # the parent died before the death signal was armed
        os._exit(1)

    def watch():
        while True:
            time.sleep(PARENT_POLL)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="usv-gym-parent-watchdog", daemon=True).start()


def _run_processes(fn, tasks, workers, retries, done) -> None:
    ctx = mp.get_context("spawn")
    pending = dict(enumerate(tasks))
    attempts = dict.fromkeys(pending, 0)
    while pending:
        with ProcessPoolExecutor(
            max_workers=min(workers, len(pending)),
            mp_context=ctx,
            initializer=_exit_with_parent,
            initargs=(os.getpid(),),
        ) as pool:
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


def _scheduler_address(scheduler: str) -> str:
    """The address in a Dask scheduler file, read now: distributed itself waits forever for a missing file."""
    try:
        with open(scheduler, encoding="utf-8") as f:
            info = json.loads(f.read(1 << 20))
    except FileNotFoundError:
        raise BackendError(f"the Dask scheduler file {scheduler} does not exist") from None
    except (OSError, ValueError, RecursionError) as exc:
        raise BackendError(f"cannot read the Dask scheduler file {scheduler}: {exc}") from None
    address = info.get("address") if isinstance(info, dict) else None
    if not isinstance(address, str) or not address:
        raise BackendError(f"the Dask scheduler file {scheduler} has no 'address'")
    return address


def _run_dask(fn, tasks, workers, scheduler, retries, done, timeout) -> None:
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise BackendError("the dask backend needs dask.distributed: pip install 'usv-gym[distributed]'") from None
    cluster = client = None
    where = "a local cluster" if scheduler is None else repr(scheduler)
    try:
        if scheduler is None:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
            client = Client(cluster)
        else:
            address = _scheduler_address(scheduler) if scheduler.endswith(".json") else scheduler
            client = Client(address, timeout=f"{timeout}s")
            client.wait_for_workers(1, timeout=timeout)  # a scheduler without workers would wait forever
    except BackendError:
        raise
    except Exception as exc:  # OSError for a dead address; anything at all from a port that is not Dask's
        for c in (client, cluster):
            if c is not None:
                c.close()
        reason = "no worker joined" if "worker" in str(exc).lower() else f"{type(exc).__name__}: {exc}"
        raise BackendError(f"cannot use the Dask scheduler {where} within {timeout:g} s: {reason}") from None
    try:
        futs = [client.submit(fn, t, retries=retries, pure=False) for t in tasks]
        index = {f.key: i for i, f in enumerate(futs)}
        for f in as_completed(futs):
            done(index[f.key], f.result())
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
