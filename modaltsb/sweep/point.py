"""One point of a sweep, as a worker runs it: no Dask here, plain functions of a case.

A worker gets a case (small, picklable) and the path of the reduction cache folder, and
sends back a :class:`PointResult`: the summary of the run (``modaltsb.sweep.summary``), its
wall time, and how many reduction cache entries it computed.  The reductions, keyed
structurally as in :func:`modaltsb.solvers.deterministic.setup`, are computed before the
points that need them: each distinct component once (:func:`reduce_into_cache`, whichever
structures share it), then each distinct structure's system modes once
(:func:`prepare_system_modes`); the points read them from the
:class:`~modaltsb.cache.DiskCache` folder, so nothing big travels through the scheduler.
A point runs with one BLAS thread and ``analysis.workers = 1`` (set by the sweep for PEM
and Monte Carlo), so that the cluster's worker processes are the only parallelism.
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
from modaltsb.reduction.system_modes import system_modes_key
from modaltsb.sweep.summary import summarize
from modaltsb.threads import blas_threads

__all__ = ["PointResult", "CountingCache", "structure_key", "system_modes_key",
           "component_keys", "reduce_into_cache", "prepare_system_modes", "run_point",
           "import_solvers", "error_text"]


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


def import_solvers() -> None:
    """Import the solvers on a worker before its first point (so that a point's wall time
    is its run, not the worker's first imports)."""
    import modaltsb.reduction.system_modes  # noqa: F401
    import modaltsb.run  # noqa: F401
    import modaltsb.solvers.deterministic  # noqa: F401
    import modaltsb.solvers.montecarlo  # noqa: F401
    import modaltsb.solvers.pem  # noqa: F401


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


def component_keys(case: Case) -> dict[str, tuple]:
    """The cache key of each component of a case's structure, as
    :func:`~modaltsb.reduction.synthesis.build_structure` uses them.

    Parameters
    ----------
    case : Case
        A case with a structure (not rigid track).

    Returns
    -------
    dict
        Component kind (``span``, ``approach``, ``pier``) → its cache key
        (:func:`modaltsb.reduction.synthesis.component_key`, as ``build_structure`` uses
        it); equal keys are one reduction, whichever structure needs it.
    """
    from modaltsb.reduction.synthesis import component_key
    from modaltsb.structure.builder import build_layout
    return {kind: component_key(comp, case.reduction)
            for kind, comp in build_layout(case).components.items()}


def _failed(prepared) -> PointResult | None:
    return next((p for p in prepared if p is not None and p.status != "ok"), None)


def reduce_into_cache(case: Case, kind: str, cache_folder: str) -> PointResult:
    """Reduce one component of a case's structure into the cache (a worker's task).

    Parameters
    ----------
    case : Case
        A case whose structure has the component.
    kind : str
        The component kind (:func:`component_keys`).
    cache_folder : str
        The reduction cache folder.

    Returns
    -------
    PointResult
        ok with ``stored`` the entries computed (0 when it was there already), or failed.
    """
    from modaltsb.reduction.craig_bampton import reduce_component
    from modaltsb.reduction.synthesis import component_key
    from modaltsb.structure.builder import build_layout

    t0 = time.perf_counter()
    cache = None
    try:
        with blas_threads():
            cache = CountingCache(cache_folder)
            comp = build_layout(case).components[kind]
            key = component_key(comp, case.reduction)
            if key not in cache:
                cache[key] = reduce_component(comp, case.reduction)
    except Exception as exc:
        return _failure(exc, t0, 0 if cache is None else cache.stored)
    return PointResult("ok", wall_time=time.perf_counter() - t0, stored=cache.stored)


def prepare_system_modes(case: Case, cache_folder: str, *components: PointResult
                         ) -> PointResult:
    """Compute a structure's system modes into the cache, after its components.

    Assembles the structure from the reduced components in the cache
    (:func:`~modaltsb.reduction.synthesis.build_structure`) and stores its system modes
    under :func:`system_modes_key`, exactly as ``setup`` would
    (``reduction.system_modes = "truncated"``).

    Parameters
    ----------
    case : Case
        Any point's case of that structure (:func:`structure_key`).
    cache_folder : str
        The reduction cache folder.
    *components : PointResult
        The results of the structure's :func:`reduce_into_cache` tasks; a failed one fails
        this task with its error.

    Returns
    -------
    PointResult
        ok with ``stored`` the entries computed, or failed with the error.
    """
    from modaltsb.reduction.synthesis import build_structure
    from modaltsb.reduction.system_modes import system_modes

    failed = _failed(components)
    if failed is not None:
        return failed
    t0 = time.perf_counter()
    cache = None
    try:
        with blas_threads():
            cache = CountingCache(cache_folder)
            S = build_structure(case, cache)
            red = case.reduction
            if system_modes_key(case) not in cache:
                modal = system_modes(S, red.system_cutoff_hz, red.system_damping)
                if red.system_residual == "static":
                    modal = dataclasses.replace(modal, residual_K=S.K)
                cache[system_modes_key(case)] = modal
    except Exception as exc:
        return _failure(exc, t0, 0 if cache is None else cache.stored)
    return PointResult("ok", wall_time=time.perf_counter() - t0, stored=cache.stored)


def run_point(case: Case, cache_folder: str, keep_time: bool,
              *prepared: PointResult) -> PointResult:
    """Run one point and summarise it (on a worker).

    Parameters
    ----------
    case : Case
        The point's case (``analysis.workers = 1`` for random runs).
    cache_folder : str
        The reduction cache folder.
    keep_time : bool
        Keep the time histories in the summary.
    *prepared : PointResult
        The results of the structure's preparation tasks (:func:`reduce_into_cache`,
        :func:`prepare_system_modes`); a failed one fails the point with its error,
        without running.

    Returns
    -------
    PointResult
        ok with the summary, or failed with the error; any exception of the run is caught
        and recorded, so the sweep goes on.
    """
    from modaltsb.run import run

    failed = _failed(prepared)
    if failed is not None:
        return PointResult("failed", error=failed.error, exception=failed.exception)
    t0 = time.perf_counter()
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
