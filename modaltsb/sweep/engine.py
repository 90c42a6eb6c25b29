"""The points on Dask distributed: a local cluster by default, or a running scheduler.

:func:`open_client` gives a ``distributed.Client``: on a ``LocalCluster`` of worker
processes with one thread each (as many as the machine's cores unless told), on a
scheduler at an address (``dask scheduler`` / ``dask worker`` started by the user), or the
caller's own client.  :func:`compute` submits the reductions first (each
distinct component once, :func:`~modaltsb.sweep.point.reduce_into_cache`, then each
distinct structure's system modes, :func:`~modaltsb.sweep.point.prepare_system_modes`)
and one task per point that depends on its structure's, then takes the results as
they arrive and hands each to a callback, which writes the point's file at once.  A worker
lost mid-point (killed, out of memory) makes the scheduler run that point again elsewhere;
a point that fails in the run comes back as a failed :class:`~modaltsb.sweep.point.
PointResult` and the sweep goes on, unless ``errors = "raise"``.

``distributed`` (and ``tqdm`` for the progress bar) are imported only here, when a sweep
runs.
"""

from __future__ import annotations

import contextlib
import math
import sys
import time
import uuid
from dataclasses import dataclass
from typing import Callable

from modaltsb.case import Case
from modaltsb.errors import CaseError
from modaltsb.sweep.point import (
    PointResult,
    component_keys,
    error_text,
    import_solvers,
    prepare_system_modes,
    reduce_into_cache,
    run_point,
)
from modaltsb.threads import machine_cores

__all__ = ["Task", "open_client", "check_options", "local_cluster", "LOCAL_CLUSTER_CONFIG",
           "compute", "Progress", "worker_count"]


@dataclass(frozen=True)
class Task:
    """One point to run.

    Attributes
    ----------
    flat : int
        The point's position in C order of the grid.
    case : Case
        Its case.
    structure : tuple or None
        :func:`~modaltsb.sweep.point.structure_key` of the case.
    """

    flat: int
    case: Case
    structure: tuple | None


def _distributed():
    try:
        import distributed
    except ModuleNotFoundError:
        raise CaseError("a sweep runs on Dask distributed, which is not installed: pip "
                        "install 'modaltsb[sweep]' (or pip install distributed)") from None
    return distributed


@contextlib.contextmanager
def open_client(client=None, workers: int | None = None):
    """A ``distributed.Client`` for the sweep (closed on exit when opened here).

    Parameters
    ----------
    client : distributed.Client or str, optional
        The caller's client (used as is, left open), or a scheduler address
        (``"tcp://host:8786"``) to connect to; None starts a ``LocalCluster``.
    workers : int, optional
        Worker processes of the local cluster [1] (one thread each; default: the
        machine's cores).  Only with ``client=None``.

    Yields
    ------
    distributed.Client
        The client.

    Raises
    ------
    CaseError
        ``workers`` with a client or address, ``workers < 1``, or an address that does not
        answer (naming it).
    """
    distributed = _distributed()
    check_options(client, workers)
    if client is not None and not isinstance(client, str):
        yield client
        return
    if isinstance(client, str):
        try:                                  # timeout: distributed.comm.timeouts.connect
            c = distributed.Client(client, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise CaseError(f"cannot connect to the Dask scheduler at {client!r} "
                            f"({error_text(exc)}): start it with dask scheduler, or check "
                            "the address") from None
        with c:
            yield c
        return
    n = machine_cores() if workers is None else int(workers)
    with local_cluster(n) as cluster, distributed.Client(cluster, set_as_default=False) as c:
        yield c


def check_options(client=None, workers: int | None = None) -> None:
    """Refuse contradictory cluster options, before any work.

    Parameters
    ----------
    client : distributed.Client or str, optional
        As for :func:`open_client`.
    workers : int, optional
        As for :func:`open_client`.

    Raises
    ------
    CaseError
        ``workers`` together with a client or address, or ``workers < 1``.
    """
    if client is not None and workers is not None:
        raise CaseError("give either workers (a local cluster) or a client/scheduler "
                        "address, not both")
    if workers is not None and int(workers) < 1:
        raise CaseError(f"workers = {workers}: a local cluster needs at least 1 worker")


#: Dask configuration of the sweep's local cluster: the nanny's default
#: ``MALLOC_TRIM_THRESHOLD_=65536`` in the workers' environment turns off glibc's adaptive
#: mmap threshold, so every large numpy temporary is mapped and zeroed afresh: the time
#: loops ran 1.7x slower with it (HSLM points: 2.42 s CPU against 1.39 s, measured).
LOCAL_CLUSTER_CONFIG = {"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}


@contextlib.contextmanager
def local_cluster(workers: int):
    """The sweep's ``distributed.LocalCluster``.

    ``workers`` processes with one thread each on 127.0.0.1, the dashboard on a free port
    of 127.0.0.1, no per-worker memory limit (a point needs the memory of its run,
    ``modaltsb describe``; Dask's default would restart a worker past 1/workers of the
    machine's memory), and :data:`LOCAL_CLUSTER_CONFIG`.

    Parameters
    ----------
    workers : int
        Worker processes [1].

    Yields
    ------
    distributed.LocalCluster
        The running cluster (closed on exit).
    """
    import dask

    distributed = _distributed()
    with dask.config.set(LOCAL_CLUSTER_CONFIG):
        cluster = distributed.LocalCluster(
            n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
            dashboard_address="127.0.0.1:0", memory_limit=0)
    with cluster:
        yield cluster


def worker_count(client) -> int:
    """Workers connected to the client's scheduler now [1].

    Parameters
    ----------
    client : distributed.Client
        The client.

    Returns
    -------
    int
        The count.
    """
    return len(client.scheduler_info().get("workers", {}))


class Progress:
    """A progress bar over points with ETA on standard error (tqdm; lines without it).

    Parameters
    ----------
    total : int
        Points of the sweep [1].
    done : int
        Points already done (resumed) [1].
    enabled : bool
        Show it.
    """

    def __init__(self, total: int, done: int, enabled: bool) -> None:
        self.total, self.done, self.failed = total, done, 0
        self.enabled, self.bar, self.t0, self.shown = enabled, None, time.perf_counter(), -1
        self.start = done
        if not enabled:
            return
        try:
            from tqdm import tqdm
        except ModuleNotFoundError:
            return
        self.bar = tqdm(total=total, initial=done, desc="sweep", unit="point",
                        file=sys.stderr, dynamic_ncols=True, smoothing=0.1)

    def update(self, failed: bool) -> None:
        """One more point finished.

        Parameters
        ----------
        failed : bool
            It failed.
        """
        self.done += 1
        self.failed += int(failed)
        if not self.enabled:
            return
        if self.bar is not None:
            if failed:
                self.bar.set_postfix(failed=self.failed, refresh=False)
            self.bar.update(1)
            return
        tenth = (10 * self.done) // self.total
        if tenth > self.shown:
            self.shown = tenth
            el = time.perf_counter() - self.t0
            run = self.done - self.start
            eta = el * (self.total - self.done) / run if run else math.nan
            print(f"modaltsb: sweep: {self.done}/{self.total} points ({10 * tenth} %), "
                  f"{self.failed} failed, {el:.0f} s, ETA {eta:.0f} s", file=sys.stderr,
                  flush=True)

    def close(self) -> None:
        """Close the bar."""
        if self.bar is not None:
            self.bar.close()


def compute(client, tasks: list[Task], cache_folder: str, keep_time: bool, errors: str,
            on_result: Callable[[Task, PointResult], None]) -> int:
    """Run the points on the cluster; ``on_result`` gets each as it arrives.

    Parameters
    ----------
    client : distributed.Client
        The client.
    tasks : list of Task
        The points to run.
    cache_folder : str
        The reduction cache folder (a path every worker can write).
    keep_time : bool
        Keep time histories.
    errors : str
        ``"record"``: a failed point is handed on and the sweep goes on; ``"raise"``: the
        first failure cancels the rest and raises its exception.
    on_result : callable
        ``on_result(task, result)`` for every point, in the order they finish.

    Returns
    -------
    int
        Reduction cache entries computed by the preparations and the points [1].

    Raises
    ------
    Exception
        With ``errors = "raise"``: the failed point's exception (its own type, e.g.
        ModelError or SolverError).
    """
    distributed = _distributed()
    client.run(import_solvers, on_error="ignore")        # the workers connected now
    tag = uuid.uuid4().hex[:8]
    needs, preparations, refused = _preparations(client, tasks, cache_folder, tag)
    futures = {}
    stored = 0
    try:
        for t in tasks:
            if t.structure in refused:
                on_result(t, refused[t.structure])
                if errors == "raise":
                    raise refused[t.structure].exception
                continue
            f = client.submit(run_point, t.case, cache_folder, keep_time,
                              *needs.get(t.structure, ()), pure=False,
                              key=f"modaltsb-point-{t.flat}-{tag}")
            futures[f] = t
        for f in distributed.as_completed(list(futures), loop=client.loop):
            t = futures.pop(f)
            try:
                result = f.result()
            except Exception as exc:           # the worker was lost, the task cancelled
                result = _lost(exc)
            stored += result.stored
            on_result(t, result)
            if result.status != "ok" and errors == "raise":
                raise result.exception
        for p in preparations:
            try:
                stored += p.result().stored
            except Exception:                  # lost: its points said so already
                pass
    finally:
        client.cancel(list(futures) + preparations)
    return stored


def _preparations(client, tasks: list[Task], cache_folder: str, tag: str):
    """The reduction tasks: each distinct component once, then each distinct structure's
    system modes once (after its components).

    Returns ``(needs, preparations, refused)``: the futures each structure's points wait
    for, every preparation future, and the structures whose layout could not be built
    (their failed result)."""
    components: dict = {}
    needs: dict = {}
    refused: dict = {}
    preparations = []
    for t in tasks:
        if t.structure is None or t.structure in needs or t.structure in refused:
            continue
        t0 = time.perf_counter()
        try:
            keys = component_keys(t.case)
        except Exception as exc:                 # the structure cannot be built
            refused[t.structure] = PointResult(
                "failed", error=error_text(exc), exception=exc,
                wall_time=time.perf_counter() - t0)
            continue
        mine = []
        for kind, key in keys.items():
            if key not in components:
                components[key] = client.submit(
                    reduce_into_cache, t.case, kind, cache_folder, pure=False,
                    key=f"modaltsb-reduce-{kind}-{len(components)}-{tag}")
                preparations.append(components[key])
            mine.append(components[key])
        if t.case.reduction.system_modes == "truncated":
            modes = client.submit(prepare_system_modes, t.case, cache_folder, *mine,
                                  pure=False, key=f"modaltsb-modes-{len(needs)}-{tag}")
            preparations.append(modes)
            mine = [modes]
        needs[t.structure] = mine
    return needs, preparations, refused


def _lost(exc: BaseException) -> PointResult:
    return PointResult("failed", error=f"lost on the cluster: {error_text(exc)}",
                       exception=exc, lost=True)
