"""One point of a sweep, as a worker runs it: no Dask here, plain functions of a case.

A worker gets a case (small, picklable) and the path of the reduction cache folder, and
sends back a :class:`PointResult`: the summary of the run (``modaltsb.sweep.summary``), its
wall time, and how many reduction cache entries it computed.  The structure's reductions
(the Craig–Bampton components and the system modes, keyed structurally as in
:func:`modaltsb.solvers.deterministic.setup`) are computed once per distinct structure by
:func:`prepare_structure` before the points of that structure start, and the points read
them from the :class:`~modaltsb.cache.DiskCache` folder: nothing big travels through the
scheduler.  A point runs with one BLAS thread and ``analysis.workers = 1`` (set by the
sweep for PEM and Monte Carlo), so that the cluster's worker processes are the only
parallelism.
"""

from __future__ import annotations

import dataclasses
import pickle
import time
import warnings
from dataclasses import dataclass, field

import xarray as xr

from modaltsb.cache import DiskCache
from modaltsb.case import Case
from modaltsb.sweep.summary import summarize
from modaltsb.threads import blas_threads

__all__ = ["PointResult", "CountingCache", "structure_key", "system_modes_key",
           "prepare_structure", "run_point", "error_text"]


@dataclass
class PointResult:
    """What a worker sends back for one point (or for a structure's preparation).

    Attributes
    ----------
    status : str
        ``"ok"`` or ``"failed"``.
    summary : xarray.Dataset or None
        The point's summary (None when failed, and for a preparation).
    error : str
        ``"ExceptionType: message"`` of a failure, one line; ``""`` when ok.
    wall_time : float
        Wall time of the work on the worker [s].
    stored : int
        Reduction cache entries computed and stored by this work [1].
    warnings : list of (type, str)
        The warnings raised by the run (category, message), each once.
    exception : BaseException or None
        The exception of a failure (a RuntimeError with the same text where the original
        does not pickle).
    lost : bool
        The work was lost on the cluster (a worker gone, the task cancelled), not failed
        in the run: no point file is written, so a rerun runs it again.
    """

    status: str
    summary: xr.Dataset | None = None
    error: str = ""
    wall_time: float = 0.0
    stored: int = 0
    warnings: list = field(default_factory=list)
    exception: BaseException | None = None
    lost: bool = False


class CountingCache(DiskCache):
    """A :class:`~modaltsb.cache.DiskCache` that counts the entries it stores.

    Every store is a reduction computed (a reduced component or a structure's system
    modes): :attr:`stored` counts them in this process.

    Parameters
    ----------
    folder : str or Path
        The cache folder (shared by the sweep's workers).
    """

    def __init__(self, folder) -> None:
        super().__init__(folder)
        self.stored = 0

    def __setitem__(self, key, value) -> None:
        super().__setitem__(key, value)
        self.stored += 1


def structure_key(case: Case) -> tuple | None:
    """What the structure and its reductions depend on: the tables they are built from.

    Parameters
    ----------
    case : Case
        A point's case.

    Returns
    -------
    tuple or None
        ``(track, bridge, approach, reduction)`` (frozen, hashable); None for rigid track
        (no structure).
    """
    if case.track.kind == "rigid":
        return None
    return (case.track, case.bridge, case.approach, case.reduction)


def system_modes_key(case: Case) -> tuple:
    """The cache key of a structure's system modes, as :func:`~modaltsb.solvers.
    deterministic.setup` uses it.

    Parameters
    ----------
    case : Case
        The case.

    Returns
    -------
    tuple
        ``("system_modes", track, bridge, approach, reduction)``.
    """
    return ("system_modes", case.track, case.bridge, case.approach, case.reduction)


def error_text(exc: BaseException) -> str:
    """``"ExceptionType: message"`` on one line.

    Parameters
    ----------
    exc : BaseException
        The exception.

    Returns
    -------
    str
        The text.
    """
    return f"{type(exc).__name__}: {' '.join(str(exc).split())}"


def _failure(exc: BaseException, t0: float, stored: int = 0) -> PointResult:
    try:
        pickle.dumps(exc)
    except Exception:                        # a result must travel back to the client
        exc = RuntimeError(error_text(exc))
    return PointResult("failed", error=error_text(exc), wall_time=time.perf_counter() - t0,
                       stored=stored, exception=exc)


def prepare_structure(case: Case, cache_folder: str) -> PointResult:
    """Compute a structure's reductions into the cache before its points run.

    Builds and reduces the structure (:func:`~modaltsb.reduction.synthesis.build_structure`
    with the cache) and, for ``reduction.system_modes = "truncated"``, its system modes,
    stored under :func:`system_modes_key` exactly as ``setup`` would store them.

    Parameters
    ----------
    case : Case
        Any point's case of that structure (:func:`structure_key`).
    cache_folder : str
        The reduction cache folder.

    Returns
    -------
    PointResult
        ``status`` ok with ``stored`` the entries computed, or failed with the error.
    """
    from modaltsb.reduction.synthesis import build_structure
    from modaltsb.reduction.system_modes import system_modes

    t0 = time.perf_counter()
    cache = None
    try:
        with blas_threads():
            cache = CountingCache(cache_folder)
            S = build_structure(case, cache)
            red = case.reduction
            if red.system_modes == "truncated" and system_modes_key(case) not in cache:
                modal = system_modes(S, red.system_cutoff_hz, red.system_damping)
                if red.system_residual == "static":
                    modal = dataclasses.replace(modal, residual_K=S.K)
                cache[system_modes_key(case)] = modal
    except Exception as exc:
        return _failure(exc, t0, 0 if cache is None else cache.stored)
    return PointResult("ok", wall_time=time.perf_counter() - t0, stored=cache.stored)


def run_point(case: Case, cache_folder: str, keep_time: bool,
              prepared: PointResult | None = None) -> PointResult:
    """Run one point and summarise it (on a worker).

    Parameters
    ----------
    case : Case
        The point's case (``analysis.workers = 1`` for random runs).
    cache_folder : str
        The reduction cache folder.
    keep_time : bool
        Keep the time histories in the summary.
    prepared : PointResult, optional
        The result of the structure's :func:`prepare_structure`; a failed preparation fails
        the point with its error, without running.

    Returns
    -------
    PointResult
        ok with the summary, or failed with the error; any exception of the run is caught
        and recorded, so the sweep goes on.
    """
    from modaltsb.run import run

    t0 = time.perf_counter()
    if prepared is not None and prepared.status != "ok":
        return PointResult("failed", error=prepared.error, exception=prepared.exception)
    cache = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            with blas_threads():
                cache = CountingCache(cache_folder)
                summary = summarize(run(case, cache), keep_time)
        except Exception as exc:
            return _failure(exc, t0, 0 if cache is None else cache.stored)
    seen = list(dict.fromkeys((w.category, str(w.message)) for w in caught))
    return PointResult("ok", summary=summary, wall_time=time.perf_counter() - t0,
                       stored=cache.stored, warnings=seen)
