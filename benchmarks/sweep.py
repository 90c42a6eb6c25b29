"""Wall times of the two sweeps of issue 12, printed (not run by the tests).

    python benchmarks/sweep.py [--only hslm pem] [--workers N ...] [--trains N]
                               [--speed-step KMH] [--pem-steps N] [--pem-speeds A,B]
                               [--pem-set KEY=VALUE ...]

``hslm``: HSLM-A1 … A10 × 150–420 km/h every 5 km/h (550 points), deterministic, over the
nine 32.5 m spans without track on rigid supports (the moving-load path), the EN 1991-2
damping of the span (ζ = 1 %: Table 6.6, prestressed concrete, L ≥ 20 m), on the system
modes to 500 Hz with diagonal damping (the fast path of docs/performance.md: its error
against the exact FE run is in the table there).  Run whole, through ``modaltsb.sweep`` on
a LocalCluster of ``--workers`` processes (default 2); the printed wall time includes
starting the cluster, the structure's reduction (computed once for all points) and the
combine from the point files.

``pem``: the default case's PEM speed sweep (the embedded default case with
``analysis.method = "pem"``: exact FE, the automatic 296 wavenumbers × 4 components, Δt = 0.5 ms),
200–350 km/h every 10 km/h (16 points), with 1 and with 2 workers.  A point takes hours
here, so the sweep is **measured on a shortened case and extrapolated**: the sweep runs over
``--pem-speeds`` (default the two ends, 200 and 350 km/h) with ``analysis.duration`` of
``--pem-steps`` and of twice as many time steps; each point's wall time (on its worker)
separates into a setup s and a cost c per step; the full point at speed v is s + c N(v)
with N(v) the steps of its whole crossing (``modaltsb.run.check_case``), s and c the means
over the measured points; the sweep's wall time is the cluster's overhead (the short
sweep's wall time less its points' schedule) plus the schedule of the 16 estimated points
on the workers (each point to the first free worker, in order, as the scheduler does).
Both are printed, the extrapolation marked as such.

The numbers are this machine's (2 cores, shared with other jobs); ``docs/sweep.md`` keeps
the measured values.
"""

from __future__ import annotations

import argparse
import contextlib
import heapq
import os
import tempfile
import time
import warnings

import numpy as np

import modaltsb
from modaltsb.case import parse_override
from modaltsb.run import check_case
from modaltsb.sweep import parse_spec, sweep
from modaltsb.sweep.engine import local_cluster

#: HSLM trains over the nine spans: no track, rigid supports, EN 1991-2 damping, system
#: modes to 500 Hz.
HSLM = {"track.kind": "none", "bridge.supports": "rigid", "bridge.damping_ratio": 0.01,
        "approach.length_before": 0.0, "approach.length_after": 0.0, "analysis.run_in": 0.0,
        "train.cars": ["hslm_a1"], "reduction.system_modes": "truncated",
        "reduction.system_damping": "diagonal", "reduction.system_cutoff_hz": 500.0}

#: The default case's PEM.
PEM = {"analysis.method": "pem"}
PEM_SPEEDS = "200:350:10"


def _minutes(s: float) -> str:
    return f"{s:.0f} s ({int(s // 60)} min {s % 60:02.0f} s)"


def _worker_cpu() -> float:
    """CPU time of this worker process [s] (run on the workers)."""
    import psutil
    t = psutil.Process().cpu_times()
    return t.user + t.system


@contextlib.contextmanager
def _cluster(workers: int):
    """The sweep's own LocalCluster, started here so that its start is timed apart."""
    from distributed import Client

    t0 = time.perf_counter()
    with local_cluster(workers) as cluster, Client(cluster, set_as_default=False) as client:
        client.start_s = time.perf_counter() - t0
        yield client


def _timed_sweep(client, case, params, folder):
    """(dataset, wall [s], workers' CPU [s], client's CPU [s]) of one sweep."""
    cpu0, mine0 = sum(client.run(_worker_cpu).values()), time.process_time()
    t0 = time.perf_counter()
    ds = sweep(case, params, client=client, folder=folder, progress=False)
    wall = time.perf_counter() - t0
    cpu = sum(client.run(_worker_cpu).values()) - cpu0
    return ds, wall, cpu, time.process_time() - mine0


def _load() -> str:
    return "load average " + " ".join(f"{x:.1f}" for x in os.getloadavg())


def hslm(workers: int, trains: int, step: float) -> None:
    """Run the HSLM sweep whole and print its wall time, reductions and envelope."""
    case = modaltsb.load_case(overrides=HSLM)
    params = {"train.cars": [[f"hslm_a{i}"] for i in range(1, trains + 1)],
              "analysis.speed_kmh": f"150:420:{step:g}"}
    print(f"HSLM sweep on {workers} workers ({_load()} before)", flush=True)
    with tempfile.TemporaryDirectory(prefix="modaltsb-bench-") as folder, \
            _cluster(workers) as client:
        ds, wall, cpu, mine = _timed_sweep(client, case, params, folder)
        start = client.start_s
    w = ds.wall_time.values
    print(f"HSLM sweep: {ds.attrs['sweep_points']} points ({trains} trains x "
          f"{ds.sizes['speed_kmh']} speeds) on {workers} workers: "
          f"{_minutes(start + wall)} wall (cluster start {start:.1f} s, sweep {wall:.1f} s; "
          f"{_load()} after); {ds.attrs['sweep_points_failed']} failed; reductions computed "
          f"{ds.attrs['sweep_reductions']}; per point mean {np.nanmean(w):.2f} s, max "
          f"{np.nanmax(w):.2f} s; CPU: workers {cpu:.0f} s ({cpu / workers:.0f} s each), "
          f"client {mine:.0f} s", flush=True)
    acc = ds.girder_acc_z_max.max("span")
    disp = ds.girder_disp_z_max.max("span")
    for train in ds.cars.values:
        a, d = acc.sel(cars=train), disp.sel(cars=train)
        va, vd = float(a.idxmax("speed_kmh")), float(d.idxmax("speed_kmh"))
        print(f"  {train:9s} max girder_acc_z {float(a.max()):7.3f} m s-2 at {va:5.0f} km/h, "
              f"max girder_disp_z {1e3 * float(d.max()):6.2f} mm at {vd:5.0f} km/h")


def _schedule(times, workers: int) -> float:
    """Makespan of ``times`` given in order to the first free of ``workers``."""
    free = [0.0] * workers
    for t in times:
        heapq.heappush(free, heapq.heappop(free) + t)
    return max(free)


def pem(workers_list, steps: int, measured: list[float], extra: list[str]) -> None:
    """Measure the shortened PEM speed sweep and extrapolate it to the whole crossings."""
    base = modaltsb.load_case(overrides=PEM).replace(dict(map(parse_override, extra)))
    speeds = parse_spec(PEM_SPEEDS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plans = [check_case(base.replace({"analysis.speed_kmh": v})) for v in speeds]
    dt = plans[0].dt
    full_steps = [p.n_steps for p in plans]
    print(f"PEM speed sweep: {len(speeds)} points {speeds[0]}-{speeds[-1]} km/h, dt = "
          f"{1e3 * dt:g} ms, {min(full_steps)}-{max(full_steps)} steps per crossing; "
          f"measured on {measured} km/h with {steps} and {2 * steps} steps ({_load()})",
          flush=True)
    for workers in workers_list:
        walls, points = {}, {}
        with _cluster(workers) as client:
            start = client.start_s
            for n in (steps, 2 * steps):
                short = base.replace({"analysis.duration": n * dt})
                with tempfile.TemporaryDirectory(prefix="modaltsb-bench-") as folder:
                    ds, walls[n], cpu, _ = _timed_sweep(
                        client, short, {"analysis.speed_kmh": measured}, folder)
                if ds.attrs["sweep_points_failed"]:
                    raise RuntimeError(f"a point failed: {ds.error.values}")
                points[n] = ds.wall_time.values
                print(f"  {workers} workers, {n} steps: sweep {walls[n]:.1f} s, points "
                      f"{np.round(points[n], 1).tolist()} s, workers' CPU {cpu:.0f} s; "
                      f"reductions computed {ds.attrs['sweep_reductions']} ({_load()})",
                      flush=True)
        c = (points[2 * steps] - points[steps]) / steps
        s = points[steps] - c * steps
        overhead = start + walls[steps] - _schedule(points[steps], workers)
        estimate = [float(s.mean() + c.mean() * n) for n in full_steps]
        total = overhead + _schedule(estimate, workers)
        print(f"  {workers} workers: setup {s.mean():.1f} s + {c.mean():.2f} s per step per "
              f"point; sweep overhead {overhead:.1f} s (cluster start {start:.1f} s); whole "
              f"sweep {_minutes(total)} = {total / 3600:.1f} h (extrapolated)", flush=True)


def main() -> None:
    """Parse the arguments and run the measurements."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="+", choices=("hslm", "pem"), default=["hslm", "pem"])
    ap.add_argument("--workers", nargs="+", type=int, default=None,
                    help="worker processes (hslm: the first, default 2; pem: each, default "
                         "1 2)")
    ap.add_argument("--trains", type=int, default=10, help="HSLM-A1 ... A<trains> (10)")
    ap.add_argument("--speed-step", type=float, default=5.0, help="HSLM speed step (5 km/h)")
    ap.add_argument("--pem-steps", type=int, default=10, help="steps of the short PEM runs")
    ap.add_argument("--pem-speeds", default="200,350", help="speeds of the short PEM runs")
    ap.add_argument("--pem-set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a key of the PEM case, e.g. the paper's system modes: "
                         "reduction.system_modes=truncated (repeatable)")
    a = ap.parse_args()
    if "hslm" in a.only:
        hslm((a.workers or [2])[0], a.trains, a.speed_step)
    if "pem" in a.only:
        pem(a.workers or [1, 2], a.pem_steps, [float(v) for v in a.pem_speeds.split(",")],
            a.pem_set)


if __name__ == "__main__":
    main()
