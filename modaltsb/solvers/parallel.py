"""Blocks of columns integrated one after another, or at the same time in worker processes.

PEM and Monte Carlo split their columns into blocks whose sums over the columns add up
(``docs/random.md``), so the blocks are independent: :func:`map_blocks` runs
``fn(i, step)`` for every block i, in this process (``analysis.workers = 1``) or in a pool
of forked worker processes (``analysis.workers > 1``).  A forked worker inherits the run's
setup (the coupled model, the system modes, the factorisations) without pickling it; only
the block index goes to the worker and only the block's sums come back.  The steps done by
all workers are counted in shared memory so that ``progress`` sees the whole run.

The workers are forked while this process holds its BLAS libraries to one thread
(:func:`modaltsb.threads.blas_threads`, so that no BLAS thread pool is busy across the
fork), and each worker's time loop runs on one BLAS thread (``coupled.integrate``): the
cores are shared by the workers, not by BLAS threads.  No environment variable is needed.
"""

from __future__ import annotations

import multiprocessing as mp
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
from typing import Callable

from modaltsb.errors import CaseError
from modaltsb.threads import blas_threads

__all__ = ["check_workers", "columns_for_workers", "map_blocks"]

# (fn, counter) of the block task, set by the initializer in each worker process only
_WORKER: tuple | None = None


def columns_for_workers(n_columns: int, per_block: int, workers: int) -> int:
    """Columns per block so that there are at least ``workers`` blocks.

    Parameters
    ----------
    n_columns : int
        Columns to integrate.
    per_block : int
        Columns per block that fit the memory budget.
    workers : int
        Worker processes.

    Returns
    -------
    int
        Columns per block: ``per_block``, or fewer so that every worker has a block.
    """
    if workers <= 1:
        return per_block
    return max(1, min(per_block, -(-n_columns // workers)))


def check_workers(workers: int) -> None:
    """Refuse ``analysis.workers > 1`` where worker processes cannot be forked.

    Parameters
    ----------
    workers : int
        ``analysis.workers``.

    Raises
    ------
    CaseError
        ``workers > 1`` without the fork start method (Windows).
    """
    if workers > 1 and "fork" not in mp.get_all_start_methods():
        raise CaseError(f"analysis.workers = {workers}: worker processes need the fork start "
                        "method, which this platform lacks; use analysis.workers = 1")


def _init(fn, counter) -> None:
    global _WORKER
    _WORKER = (fn, counter)


def _count(counter):
    def step(n, n_steps):
        with counter.get_lock():
            counter.value += 1
    return step


def _task(i: int):
    fn, counter = _WORKER
    return fn(i, _count(counter))


def map_blocks(fn: Callable, n_blocks: int, n_steps: int, workers: int = 1,
               progress: Callable[[int, int], None] | None = None,
               poll_s: float = 0.5, combine: Callable | None = None) -> list:
    """``[fn(i, step) for i in range(n_blocks)]``, in this process or in worker processes.

    Parameters
    ----------
    fn : callable
        ``fn(i, step) -> result`` integrates block i; ``step(n, n_steps)`` is its progress
        callback (for :func:`~modaltsb.solvers.coupled.integrate`).  With workers the
        result is pickled back to this process.
    n_blocks : int
        Number of blocks.
    n_steps : int
        Time steps of one block (for the progress total).
    workers : int
        Worker processes (1: all blocks here, in order).
    progress : callable, optional
        ``progress(done, total)`` with the steps of all blocks together.
    poll_s : float
        Seconds between progress reports while workers run.
    combine : callable, optional
        ``combine(i, result)``, called in block order as the results arrive; the results
        are then not kept (the memory of a run does not grow with its number of blocks).

    Returns
    -------
    list
        The results in block order (empty with ``combine``).

    Raises
    ------
    CaseError
        ``workers > 1`` where the fork start method is not available.
    Exception
        The first exception raised by a block (the other blocks are cancelled or stopped).
    """
    total = n_blocks * n_steps
    out: list = []
    take = combine or (lambda i, r: out.append(r))
    if workers <= 1 or n_blocks <= 1:
        for i in range(n_blocks):
            step = None
            if progress is not None:
                step = (lambda n, _, base=i * n_steps: progress(base + n, total))
            take(i, fn(i, step))
        return out
    check_workers(workers)
    with blas_threads(1):
        return _map_forked(fn, n_blocks, workers, progress, poll_s, total, take, out)


def _map_forked(fn, n_blocks, workers, progress, poll_s, total, take, out) -> list:
    ctx = mp.get_context("fork")
    counter = ctx.Value("q", 0)
    with ProcessPoolExecutor(max_workers=min(workers, n_blocks), mp_context=ctx,
                             initializer=_init, initargs=(fn, counter)) as pool:
        futures = [pool.submit(_task, i) for i in range(n_blocks)]
        pending, nxt = set(futures), 0
        try:
            while nxt < n_blocks:
                done, pending = wait(pending, timeout=poll_s, return_when=FIRST_EXCEPTION)
                if progress is not None:      # read without the lock (a killed worker
                    progress(min(counter.get_obj().value, total), total)   # may hold it)
                for f in done:
                    if f.exception() is not None:
                        raise f.exception()
                # fold the finished blocks in block order and let go of their results
                while nxt < n_blocks and futures[nxt].done():
                    take(nxt, futures[nxt].result())
                    futures[nxt] = None
                    nxt += 1
        except BaseException:
            # stop at once: cancel the queued blocks and end the running ones (the pool
            # would otherwise wait for them, up to a whole crossing each)
            for f in futures:
                if f is not None:
                    f.cancel()
            for proc in list(getattr(pool, "_processes", {}).values()):
                proc.terminate()
            raise
    return out
