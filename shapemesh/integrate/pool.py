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
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager

_POOLS: dict[int, ProcessPoolExecutor] = {}


def worker_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of worker processes, started once and kept for later calls (starting
    one costs about 0.3 s: each worker imports numpy and scipy; it was seconds
    while the solver imported torch). Workers are spawned, not forked, with
    single-threaded BLAS."""
    pool = _POOLS.get(workers)
    if pool is None:
        with single_threaded_env():
            pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context("spawn"))
            # start every process now, while the environment is set
            for f in [pool.submit(int, 0) for _ in range(workers)]:
                f.result()
        _POOLS[workers] = pool
        atexit.register(pool.shutdown, cancel_futures=True)
    return pool


def drop_pool(workers: int) -> None:
    """Terminate the pool's worker processes and forget it (a later call starts a new one)."""
    pool = _POOLS.pop(workers, None)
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


__all__ = ["drop_pool", "single_threaded_env", "worker_pool"]
