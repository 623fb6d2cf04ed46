"""The worker processes of Gauss-Newton integration (``integrate_gn(..., workers=k)``).

One pool per worker count, started on first use and kept for later calls of
the process (starting one costs about 0.3 s: each worker imports numpy and
scipy). Workers are spawned, not forked, and run single-threaded BLAS: many
small dense factorisations gain nothing from threads, and threads that wait
for cores others hold make them far slower.
"""

from __future__ import annotations

import atexit
import multiprocessing
import os
import signal
import sys
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager

_POOLS: dict[int, ProcessPoolExecutor] = {}


def cores() -> int:
    """The cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def pool_size(workers: int) -> int:
    """``workers`` capped at the cores: more processes only share them, and each costs its start-up and
    memory (``reconstruct --workers 100000`` started one per mesh)."""
    return max(1, min(int(workers), cores()))


def worker_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of worker processes, started once and kept for later calls (starting
    one costs about 0.3 s: each worker imports numpy and scipy; it was seconds
    while the solver imported torch). Workers are spawned, not forked, with
    single-threaded BLAS, at most one per core (:func:`pool_size`), and die with this process
    (:func:`_tie_to_parent`): a ``kill -9`` of the command left them running for minutes."""
    workers = pool_size(workers)
    pool = _POOLS.get(workers)
    if pool is None:
        with single_threaded_env():
            pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"),
                                       initializer=_tie_to_parent, initargs=(os.getpid(),))
            # start every process now, while the environment is set
            for f in [pool.submit(int, 0) for _ in range(workers)]:
                f.result()
        _POOLS[workers] = pool
        atexit.register(pool.shutdown, cancel_futures=True)
    return pool


def _tie_to_parent(parent: int) -> None:
    """In a worker: end when the parent process ends, however it ends (SIGKILL included).

    Linux sends the worker SIGKILL when its parent dies (``PR_SET_PDEATHSIG``); a
    watchdog thread checks the parent's pid twice a second as well (other
    systems, and a parent that died before the call).
    """
    import ctypes

    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # 1: PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass  # the watchdog below still ends it
    if os.getppid() != parent:
        os._exit(1)

    def watch():
        while True:
            time.sleep(0.5)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="shapemesh-parent-watchdog", daemon=True).start()


def drop_pool(workers: int) -> None:
    """Terminate the pool's worker processes and forget it (a later call starts a new one)."""
    pool = _POOLS.pop(pool_size(workers), None)
    if pool is None:
        return
    for proc in list(getattr(pool, "_processes", {}).values()):  # ProcessPoolExecutor keeps them here
        proc.terminate()
    pool.shutdown(wait=False, cancel_futures=True)
    # Let the pool's manager thread see the terminated workers and close its
    # wake-up pipe now: left running, it can close it while Python's exit hook
    # writes to it (a race in Python 3.11's concurrent.futures), which printed
    # "OSError: Bad file descriptor" under the one-line error of an interrupt.
    manager = getattr(pool, "_executor_manager_thread", None)
    if manager is not None:
        manager.join(timeout=2)


@contextmanager
def single_threaded_env():
    """BLAS thread counts of 1 for processes started inside (restored after)."""
    keys = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    old = {k: os.environ.get(k) for k in keys}
    os.environ.update({k: "1" for k in keys})
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


__all__ = ["cores", "drop_pool", "pool_size", "single_threaded_env", "worker_pool"]
