"""BLAS threads and worker processes: the package chooses them, no environment variable.

The time loops do many small dense products and solves per step (contact systems of a
few hundred unknowns, vehicle blocks of 23 DOFs); on this project's 2-core reference
machine a threaded BLAS made them slower, up to ~100× under load (measured, see
docs/performance.md).  So every time integration runs with **one BLAS thread**
(:func:`blas_threads`, through threadpoolctl, whatever ``OPENBLAS_NUM_THREADS`` says), and
the cores are used by running blocks of PEM/Monte Carlo columns in worker processes
(``analysis.workers``; 0 = :func:`default_workers`).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys

from threadpoolctl import threadpool_limits

__all__ = ["blas_threads", "machine_cores", "default_workers", "resolve_workers",
           "TIME_LOOP_THREADS"]

#: BLAS threads inside a time integration.
TIME_LOOP_THREADS = 1


def blas_threads(n: int = TIME_LOOP_THREADS):
    """Context manager that limits the BLAS libraries of this process to ``n`` threads.

    Parameters
    ----------
    n : int
        Threads [1].

    Returns
    -------
    threadpoolctl.threadpool_limits
        Use as ``with blas_threads(): ...``; the previous limits are restored on exit.
    """
    return threadpool_limits(limits=n, user_api="blas")


def machine_cores() -> int:
    """Cores this process may run on [1]."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:       # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def default_workers() -> int:
    """Worker processes of ``analysis.workers = 0``: the cores of the machine on Linux
    (where forked workers are safe with every BLAS the wheels ship), else 1 [1]."""
    if not sys.platform.startswith("linux") or "fork" not in mp.get_all_start_methods():
        return 1
    return machine_cores()


def resolve_workers(workers: int) -> int:
    """``analysis.workers`` with 0 (automatic) replaced by :func:`default_workers`.

    Parameters
    ----------
    workers : int
        ``analysis.workers`` [1], ≥ 0.

    Returns
    -------
    int
        Worker processes to use [1], ≥ 1.
    """
    return default_workers() if workers == 0 else int(workers)
