"""Parametric sweeps on Dask distributed: ``modaltsb.sweep(case, params) -> Dataset``.

A sweep runs the base case at every point of the outer product of the swept keys' values
(``modaltsb.sweep.spec``) on a Dask cluster (``modaltsb.sweep.engine``: a local cluster by
default, or a running scheduler), keeps a summary of each point (``modaltsb.sweep.summary``),
writes each finished point to its own file in the sweep folder (``modaltsb.sweep.store``)
and combines the files into one Dataset (``modaltsb.sweep.combine``).  Rerunning with the
same folder computes only the missing points.  ``docs/sweep.md`` is the user's page; the
command line is ``modaltsb sweep`` (``modaltsb.sweep.command``).
"""

from __future__ import annotations

import contextlib
import sys
import tempfile
import warnings
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

import xarray as xr

from modaltsb.cache import check_folder as check_cache_folder
from modaltsb.case import Case
from modaltsb.errors import CaseError
from modaltsb.results import case_title
from modaltsb.sweep.combine import combine, sweep_attrs
from modaltsb.sweep.command import add_parser, main
from modaltsb.sweep.engine import (
    Progress,
    Task,
    check_options,
    compute,
    open_client,
    worker_count,
)
from modaltsb.sweep.point import PointResult, error_text, structure_key
from modaltsb.sweep.spec import SweepSpec, make_spec, parse_spec
from modaltsb.sweep.store import (
    CACHE_FOLDER,
    check_folder,
    point_id,
    point_path,
    point_status,
    read_point,
    write_manifest,
    write_point,
)
from modaltsb.sweep.summary import summarize

__all__ = ["sweep", "point_case", "parse_spec", "summarize", "add_parser", "main",
           "ERRORS", "KEEP"]

#: What a failed point does: recorded (the sweep goes on) or raised.
ERRORS = ("record", "raise")
#: What may be kept besides the summaries.
KEEP = ("time",)

def point_case(case: Case, overrides: Mapping[str, Any]) -> Case:
    """The case of one point: the base case with the point's values.

    PEM and Monte Carlo points run with ``analysis.workers = 1``: the cluster's worker
    processes are the parallelism, and a point must not fork workers of its own.

    Parameters
    ----------
    case : Case
        The base case.
    overrides : mapping
        Dotted key → value of the point.

    Returns
    -------
    Case
        The validated case.

    Raises
    ------
    CaseError
        For a value the case refuses (naming the key and the value).
    """
    pc = case.replace(dict(overrides))
    if pc.analysis.method != "deterministic" and pc.analysis.workers != 1:
        pc = pc.replace({"analysis.workers": 1})
    return pc


@contextlib.contextmanager
def _sweep_folder(folder):
    if folder is not None:
        yield check_folder(Path(folder))
        return
    with tempfile.TemporaryDirectory(prefix="modaltsb-sweep-") as tmp:
        yield Path(tmp)


def _say(enabled: bool, text: str) -> None:
    if enabled:
        print(f"modaltsb: sweep: {text}", file=sys.stderr, flush=True)


def sweep(case: Case, params: Mapping[str, Any], client=None, folder=None, *,
          workers: int | None = None, keep: Iterable[str] = (), errors: str = "record",
          cache=None, retry_failed: bool = False, progress: bool | None = None
          ) -> xr.Dataset:
    """Run a case at every point of a parametric sweep on Dask distributed.

    Parameters
    ----------
    case : Case
        The base case.
    params : mapping
        Swept dotted key → its values (a sequence, or a SPEC string such as
        ``"200:350:10"`` or ``"200,250,300"``, :func:`parse_spec`).  The first key is the
        outermost dim; point (i, j, …) sets key 1 to its i-th value, key 2 to its j-th, ….
    client : distributed.Client or str, optional
        A client to use, or a scheduler address (``"tcp://host:8786"``); None starts a
        ``distributed.LocalCluster`` of ``workers`` processes with one thread each.
    folder : str or Path, optional
        The sweep folder: a file per finished point, written as soon as it arrives, the
        sweep's record and the reduction cache.  A folder that holds points of this sweep
        (same point case) resumes it: only the missing points run.  None: a temporary
        folder, removed at the end (no resume).
    workers : int, optional
        Worker processes of the local cluster [1] (default: the machine's cores).
    keep : iterable of str
        ``("time",)`` keeps every point's time histories (a ``step`` dim with a per-point
        ``time`` coordinate).
    errors : str
        ``"record"``: a failed point is recorded (``status``, ``error``) and the sweep goes
        on; ``"raise"``: the first failure stops the sweep and raises its error (the points
        finished so far keep their files).
    cache : str or Path, optional
        The reduction cache folder (default: ``cache/`` in the sweep folder); on a
        cluster, a path every worker can write (shared storage, or one per machine).
    retry_failed : bool
        Run the points again whose files record a failure (default: reuse them).
    progress : bool, optional
        A progress bar with ETA and a line with the dashboard address on standard error;
        None: the bar only on a terminal, the lines always; False: nothing.

    Returns
    -------
    xarray.Dataset
        One dim per swept key (named after the key's last part, with its units and a
        ``key`` attribute), each point's summary (``<name>_max``, and for PEM and Monte
        Carlo ``<name>_peak``, ``<name>_mean_max``, ``<name>_std_max``; outer join where a
        key changes a dim's size), optionally the time histories, ``status``, ``error`` and
        ``wall_time`` [s] per point.  Attributes as for a run of the base case, plus
        ``sweep`` (the swept keys and values as JSON), ``sweep_dims``, ``sweep_points``,
        ``sweep_points_failed``, ``sweep_points_run`` (run by this call),
        ``sweep_points_reused`` (found in the folder), ``sweep_reductions`` (reduction
        cache entries computed by this call), ``sweep_workers`` and ``sweep_keep``
        (``"time"`` with ``keep``, else ``""``).

    Raises
    ------
    CaseError
        Before any work: an unknown key, bad SPEC, bad option (``workers`` with a client,
        ``workers < 1``), a folder that cannot hold the files; before the points: a
        scheduler that does not answer, Dask distributed not installed.
        With ``errors = "raise"``: a point's bad value.
    Exception
        With ``errors = "raise"``: the failed point's error (ModelError, SolverError, …).
    """
    keep = tuple(keep)
    bad = [k for k in keep if k not in KEEP]
    if bad:
        raise CaseError(f"keep = {bad[0]!r}: allowed: {', '.join(KEEP)}")
    if errors not in ERRORS:
        raise CaseError(f"errors = {errors!r}: allowed: {', '.join(ERRORS)}")
    check_options(client, workers)
    keep_time = "time" in keep
    spec = make_spec(case, params)
    if cache is not None:
        check_cache_folder(cache)
    with _sweep_folder(folder) as root:
        write_manifest(root, case, spec.to_json(), keep_time)
        cache_folder = str(Path(cache).expanduser() if cache is not None
                           else root / CACHE_FOLDER)
        plan = _plan(case, spec, root, keep_time, errors, retry_failed)
        stored, n_workers = 0, 0
        if plan.tasks:
            stored, n_workers = _run(plan, spec, client, workers, cache_folder, keep_time,
                                     errors, progress)
        final = [r if p is None or r is not None else _read(p)
                 for r, p in zip(plan.results, plan.paths)]
        ds = combine(spec, final)
    ds.attrs.update(sweep_attrs(case, spec, final, plan.titles, len(plan.tasks), plan.reused,
                                stored, n_workers, keep_time))
    return ds


@dataclass
class _Plan:
    """The points of a sweep: their files, which to run, and those already known.

    ``results[k]`` is set for a point known without a file (a value the case refuses, or
    lost on the cluster); ``paths[k]`` is the file of every point with a valid case, and
    ``titles`` the titles of those cases (:func:`modaltsb.results.case_title`)."""

    root: Path
    results: list
    paths: list
    tasks: list
    titles: list

    @property
    def reused(self) -> int:
        """Points found in the folder."""
        return sum(1 for p in self.paths if p is not None) - len(self.tasks)


def _read(path: Path) -> PointResult:
    result = read_point(path)
    if result is None:
        return PointResult("failed", error=f"point file {str(path)!r} is missing or not "
                                           "readable: rerun the sweep to compute it")
    return result


def _plan(case, spec: SweepSpec, root: Path, keep_time: bool, errors: str,
          retry_failed: bool) -> _Plan:
    """Point cases, files, and the points to run (the others are in the folder)."""
    plan = _Plan(root, [None] * spec.size, [None] * spec.size, [], [])
    for flat, index in enumerate(spec.indices()):
        try:
            pc = point_case(case, spec.overrides(index))
        except CaseError as exc:
            if errors == "raise":
                raise
            plan.results[flat] = PointResult("failed", error=error_text(exc), exception=exc)
            continue
        plan.titles.append(case_title(pc, pc.analysis.method))
        path = plan.paths[flat] = point_path(root, point_id(pc, keep_time))
        status = point_status(path)
        if status == "ok" or (status == "failed" and not retry_failed):
            continue
        plan.tasks.append(Task(flat, pc, structure_key(pc)))
    return plan


def _run(plan: _Plan, spec: SweepSpec, client, workers, cache_folder: str, keep_time: bool,
         errors: str, progress: bool | None) -> tuple[int, int]:
    """Run the plan's points on the cluster, writing each file as its result arrives.

    Returns (reduction cache entries computed, workers)."""
    seen: Counter = Counter()
    with open_client(client, workers) as c:
        n_workers = worker_count(c)
        _say(progress is not False,
             f"{spec.size} points, {len(plan.tasks)} to run ({plan.reused} found in "
             f"{str(plan.root)!r}), {n_workers} workers; dashboard {c.dashboard_link}")
        bar = Progress(spec.size, spec.size - len(plan.tasks),
                       sys.stderr.isatty() if progress is None else bool(progress))

        def on_result(task: Task, result: PointResult) -> None:
            if result.lost:
                plan.results[task.flat] = result
            else:
                write_point(plan.paths[task.flat], task.case, result)
            seen.update(result.warnings)
            bar.update(result.status != "ok")

        try:
            stored = compute(c, plan.tasks, cache_folder, keep_time, errors, on_result)
        finally:
            bar.close()
    for (category, message), n in seen.items():
        warnings.warn(f"{message} ({n} of {len(plan.tasks)} points run)", category,
                      stacklevel=3)
    return stored, n_workers
