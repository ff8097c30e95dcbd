"""The project's one process pool, :class:`TaskPool`: the experiment runner and the NSGA-II
process executor both evaluate through it.

Workers are ``spawn``ed (safe wherever numba and torch are loaded), run one numba/BLAS thread
each, die with the parent process whatever kills it (:func:`csc_env.runs.procs.pool_initializer`)
and return results in task order, so a result never depends on the worker count.

A pool holds only a few tasks ahead of the results read (two per worker), so a run of many tasks
queues little; if reading stops early (Ctrl-C, SIGTERM, a task's error), the queued tasks are
cancelled and the workers are stopped at once, not waited for: a worker still starting (imports,
numba's cache) or halfway through a task would otherwise hold the interrupt for its whole length.
"""

from __future__ import annotations

import multiprocessing as mp
import os
from collections import deque
from concurrent.futures import ProcessPoolExecutor
from itertools import islice
from typing import Optional

from csc_env.core.warmup import warmup
from csc_env.runs.procs import pool_initializer

__all__ = ["TaskPool", "pin_threads", "THREAD_VARS"]

#: Thread-count variables set to 1 in every worker, so ``workers`` processes use ``workers`` cores.
THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS")


def pin_threads() -> None:
    """One numba/BLAS thread per process (inherited by spawned workers)."""
    for var in THREAD_VARS:
        os.environ.setdefault(var, "1")


class TaskPool:
    """The project's one process pool: ``spawn`` context, one thread per worker, results in order.

    ``TaskPool(workers).imap(fn, tasks)`` yields ``fn(task)`` for every task in order (in this
    process when ``workers == 1``); ``fn`` must be a module-level function (picklable).
    """

    def __init__(self, workers: int = 1, initializer=None, initargs=(), warm_config=None):
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        self.workers = int(workers)
        self._init = (initializer, tuple(initargs))
        self._warm = warm_config  # a CSCConfig whose kernels are compiled before the pool starts
        self._pool: Optional[ProcessPoolExecutor] = None
        if self.workers == 1 and initializer is not None:
            initializer(*initargs)

    def _ensure(self) -> ProcessPoolExecutor:
        if self._pool is None:
            pin_threads()
            if self._warm is not None:  # compile once here; the workers then load numba's cache
                warmup(self._warm)

            init, args = self._init
            # workers die with this process, whatever kills it (csc_env.runs.procs)
            self._pool = ProcessPoolExecutor(max_workers=self.workers,
                                             mp_context=mp.get_context("spawn"),
                                             initializer=pool_initializer,
                                             initargs=(os.getpid(), init, args))
        return self._pool

    #: tasks submitted ahead of the result being read, per worker
    AHEAD = 2

    def imap(self, fn, tasks):
        if self.workers == 1:
            for t in tasks:
                yield fn(t)
            return
        pool = self._ensure()
        todo = iter(tasks)
        pending = deque(pool.submit(fn, t) for t in islice(todo, self.AHEAD * self.workers))
        try:
            while pending:
                result = pending.popleft().result()
                pending.extend(pool.submit(fn, t) for t in islice(todo, 1))
                yield result
        except BaseException:  # interrupted, a task failed, or the reader stopped early
            for f in pending:
                f.cancel()
            self.stop()
            raise

    def stop(self) -> None:
        """Stop the workers now (queued tasks are dropped) and release the pool."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        procs = list((getattr(pool, "_processes", None) or {}).values())
        for p in procs:
            try:
                p.terminate()
            except (OSError, ValueError):  # already gone, or closed
                pass
        pool.shutdown(wait=True, cancel_futures=True)
        for p in procs:
            p.join(timeout=5.0)

    def close(self) -> None:
        """Let the running tasks finish, then release the pool."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self):
        return self

    def __exit__(self, exc_type, *exc):
        if exc_type is None:
            self.close()
        else:  # an interrupt or error in the reader's loop: nothing more of the pool is wanted
            self.stop()
