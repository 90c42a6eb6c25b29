"""Performance targets of the project (issue 9): target, measured value, ratio.

    python benchmarks/performance.py [--only KEY ...] [--repeat N] [--full]

KEY: deterministic, deterministic-cb, pem, monte-carlo, two-span-pem, two-span-pem-modal,
hslm, hslm-modal, scaling-cars, scaling-wavenumbers, flops.

Every run happens in a fresh child process, so that its peak memory (``ru_maxrss`` of the
child, plus the largest forked worker's times the workers: an upper bound, from the OS) is
its own; wall times are medians over ``--repeat`` runs.  Without
``--full`` the long targets (the default case's crossing, PEM, Monte Carlo) run over a
short stretch of the crossing (``analysis.duration``) and the printed time is that run's
wall time plus the time loop's cost per step (measured from the run's progress calls, its
first quarter left out) times the remaining steps of the whole crossing, with the work
after the time loop (statistics, expected maxima) scaled to the whole record, marked
``(extrapolated)``; with ``--full`` they run whole.  The dgemm rate of this machine (one
thread, n = 2000) is measured in the same run and printed first; ``flops`` prints the flop
rates of the time loop's kernels (the structural solves with 400 columns, whole and on
each mirror half, and K times 200 complex columns) against it.

The numbers are this 2-core machine's; see docs/performance.md for the measured tables.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time

_CHILD = r"""
import json, resource, sys, time
import modaltsb
from modaltsb.solvers.deterministic import setup
spec = json.loads(sys.argv[1])
case = modaltsb.load_case(overrides=spec["overrides"])
cache = {}
if spec.get("warm"):          # the structure's reduction cached, as in a sweep
    modaltsb.run(case, cache)
stamps = []
t0 = time.perf_counter()
ds = modaltsb.run(case, cache,
                  progress=lambda n, N: stamps.append((time.perf_counter(), n, N)))
wall = time.perf_counter() - t0
steps = int(ds.sizes["time"]) - 1
# the time loop's cost per crossing step from the progress calls (n of N: block steps with
# PEM and Monte Carlo, polled from the workers), the first quarter left out: the first
# steps of a block cache the compliance under the train
step_s = None
if stamps and steps:
    N = stamps[-1][2]
    late = [s for s in stamps if s[1] >= N / 4]
    if len(late) >= 2 and late[-1][1] > late[0][1]:
        step_s = ((late[-1][0] - late[0][0]) / (late[-1][1] - late[0][1])) * N / steps
full_steps = None
if spec.get("full_case") is not None:
    full = modaltsb.load_case(overrides=spec["full_case"])
    rs = setup(full)
    full_steps = rs.n_steps
# this process plus, for each forked worker (blocks of PEM and Monte Carlo), the largest
# worker's peak: an upper bound, since forked pages are shared
from modaltsb.threads import resolve_workers
workers = resolve_workers(case.analysis.workers)
children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
peak_mb = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
           + (workers * children if children else 0)) / 1024
# after the time loop: the statistics, expected maxima and dataset, in proportion to the
# record's length
tail_s = (t0 + wall - stamps[-1][0]) if stamps else 0.0
print(json.dumps({"wall_s": wall, "steps": steps, "step_s": step_s, "tail_s": tail_s,
                  "full_steps": full_steps,
                  "coordinates": int(ds.attrs.get("n_structural_coordinates", 0)),
                  "peak_rss_mb": peak_mb}))
"""

_DGEMM = r"""
import time, numpy as np
from threadpoolctl import threadpool_limits
with threadpool_limits(1, "blas"):
    a = np.random.rand(2000, 2000); b = np.random.rand(2000, 2000)
    a @ b
    t = time.perf_counter(); a @ b; dt = time.perf_counter() - t
print(2 * 2000**3 / dt / 1e9)
"""

#: The time loop's kernels on the default FE model, one thread: flops counted, time
#: measured.  The solve's flops are 4 nnz(L) per column (forward and back substitution),
#: with nnz(L) of SuperLU's symmetric-mode factor on a minimum-degree ordering of A + Aᵀ (a
#: proxy: cholespy does not report its own fill); a product K x costs 2 nnz(K) per column.
_FLOPS = r"""
import json, time, numpy as np, scipy.sparse.linalg as spla
from threadpoolctl import threadpool_limits
import modaltsb
from modaltsb.reduction.synthesis import build_structure
from modaltsb.solvers.factor import factorize
from modaltsb.solvers.mirror import structure_mirror
from modaltsb.solvers.system import spmm
case = modaltsb.load_case()
S = build_structure(case)
dt = 5e-4
A = (S.M + 0.5 * dt * S.C + 0.25 * dt * dt * S.K).tocsc()
m = structure_mirror(S)
def nnz_L(B):
    lu = spla.splu(B.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                   options={"SymmetricMode": True})
    return int(lu.L.nnz)
def best(f, r=3):
    f(); ts = []
    for _ in range(r):
        t = time.perf_counter(); f(); ts.append(time.perf_counter() - t)
    return min(ts)
k = 400
rng = np.random.default_rng(0)
b = rng.standard_normal((S.n_dofs, k))
out = {}
with threadpool_limits(1, "blas"):
    kernels = [("whole", A)]
    for p, label in ((1, "half+"), (-1, "half-")):
        P = m.basis(p)
        kernels.append((label, (P.T @ A @ P).tocsc()))      # the half model's S_p
    for label, Ak in kernels:
        fac, L, bk = factorize(Ak), nnz_L(Ak), b[:Ak.shape[0]]
        t = best(lambda: fac.solve(bk))
        out[label] = {"nnz_L": L, "solve_s": t, "gflops": 4 * L * k / t / 1e9}
    xc = b[:, :k // 2] + 1j * b[:, k // 2:]
    t = best(lambda: spmm(S.K, xc))
    out["K x"] = {"nnz": int(S.K.nnz), "s": t, "gflops": 2 * S.K.nnz * k / t / 1e9}
print(json.dumps(out))
"""

#: The default case's random runs on the exact FE model.
EXACT = {"reduction.method": "none"}

#: The issue's 2-span, one-motor-car PEM.
TWO_SPAN_PEM = {"bridge.n_spans": 2, "train.cars": ["motor"], "analysis.speed_kmh": 250.0,
                "analysis.method": "pem", "irregularity.spectrum": "german_high",
                "irregularity.wavelength_min": 2.0, "irregularity.wavelength_max": 80.0,
                "approach.length_before": 65.0, "approach.length_after": 65.0}

#: HSLM-A1 over the nine spans: no track, rigid supports, 300 km/h.
HSLM = {"track.kind": "none", "bridge.supports": "rigid", "train.cars": ["hslm_a1"],
        "approach.length_before": 0.0, "approach.length_after": 0.0,
        "analysis.run_in": 0.0, "analysis.speed_kmh": 300.0}

#: HSLM-A1 on the bridge's system modes to 500 Hz (classical damping: diagonal), the
#: eigensolution cached as in a sweep; its error against the FE run is in
#: docs/performance.md.
HSLM_MODAL = {**HSLM, "reduction.system_modes": "truncated",
              "reduction.system_damping": "diagonal", "reduction.system_cutoff_hz": 500.0}

#: The same on the structure's system modes to 500 Hz with diagonal damping and the
#: static residual (the fast path for many columns, docs/random.md).
TWO_SPAN_PEM_MODAL = {**TWO_SPAN_PEM, "reduction.system_modes": "truncated",
                      "reduction.system_damping": "diagonal",
                      "reduction.system_residual": "static",
                      "reduction.system_cutoff_hz": 500.0}

#: Targets run once before the timed run in the same process, as every point of a sweep
#: after its first: the structure's reduction cached, and the compiled kernels loaded
#: (numba's first call in a process costs about 0.3-0.9 s; docs/performance.md).
WARM = {"hslm", "hslm-modal"}

#: key: (description, overrides, target seconds, target MB or None, fraction of the
#: crossing run when not --full; 0: always whole)
TARGETS = {
    # whole: the compliance under the train at the start and its batches along the
    # crossing make a 25 % extrapolation read 115 s for a 90 s run
    "deterministic": ("default deterministic (README main job)", {}, 60.0, 2048.0, 0.0),
    "deterministic-cb": ("default deterministic, Craig-Bampton 200 Hz + enrichment",
                         {"reduction.method": "craig_bampton"}, 60.0, 2048.0, 0.02),
    "pem": ("default PEM, exact FE", {**EXACT, "analysis.method": "pem"}, 900.0, 4096.0,
            0.01),
    "monte-carlo": ("default Monte Carlo N = 200, exact FE",
                    {**EXACT, "analysis.method": "monte_carlo"}, 300.0, None, 0.02),
    "two-span-pem": ("2-span one-motor-car PEM", TWO_SPAN_PEM, 60.0, None, 0.05),
    "two-span-pem-modal": ("2-span one-motor-car PEM, system modes to 500 Hz",
                           TWO_SPAN_PEM_MODAL, 60.0, None, 0.05),
    "hslm": ("HSLM-A1 over 9 spans, exact FE (warm)", HSLM, 1.0, None, 0.0),
    "hslm-modal": ("HSLM-A1 over 9 spans, system modes to 500 Hz (cached)", HSLM_MODAL, 1.0,
                   None, 0.0),
}


def _child(overrides: dict, full_case: dict | None = None, warm: bool = False) -> dict:
    spec = {"overrides": overrides, "full_case": full_case, "warm": warm}
    out = subprocess.run([sys.executable, "-c", _CHILD, json.dumps(spec)],
                         capture_output=True, text=True)
    if out.returncode:
        raise RuntimeError(out.stderr.strip().splitlines()[-1])
    return json.loads(out.stdout.strip().splitlines()[-1])


def measure(name: str, full: bool, repeat: int) -> dict:
    """Run one target and return its measured row."""
    _, overrides, t_target, mb_target, fraction = TARGETS[name]
    short = dict(overrides)
    extrapolated = not full and fraction > 0
    if extrapolated:
        short["analysis.duration"] = _short_duration(overrides, fraction)
    runs = [_child(short, overrides if extrapolated else None, name in WARM)
            for _ in range(repeat)]
    wall = statistics.median(r["wall_s"] for r in runs)
    row = dict(runs[0], wall_s=wall, name=name, target_s=t_target, target_mb=mb_target,
               extrapolated=extrapolated)
    if extrapolated:
        # the short run as measured, plus the remaining steps at the time loop's rate (from
        # the progress calls of the short run: a difference of two runs' walls was swamped
        # by the noise of a long setup such as an eigensolution)
        if any(r["step_s"] is None for r in runs):
            raise RuntimeError("too few progress calls to measure the time loop's rate")
        per_step = statistics.median(r["step_s"] for r in runs)
        tail = statistics.median(r["tail_s"] for r in runs)
        steps, full_steps = runs[0]["steps"], runs[0]["full_steps"]
        row["per_step_ms"] = 1e3 * per_step
        row["setup_s"] = max(0.0, wall - tail - per_step * steps)
        row["tail_s"] = tail * full_steps / steps
        row["estimate_s"] = (wall - tail + per_step * (full_steps - steps)
                             + tail * full_steps / steps)
    return row


def _short_duration(overrides: dict, fraction: float) -> float:
    """``fraction`` of the crossing's duration [s] (at least 20 steps)."""
    import modaltsb
    from modaltsb.solvers.deterministic import time_step
    from modaltsb.vehicle.train import build_train
    case = modaltsb.load_case(overrides=overrides)
    dt = time_step(case)
    if case.analysis.duration > 0:
        return max(20 * dt, fraction * case.analysis.duration)
    v = case.analysis.speed_kmh / 3.6
    train_len = -min(front + b.axle_x.min() for b, front in build_train(case, v))
    span = case.bridge.n_spans * case.bridge.span_length
    return max(20 * dt, fraction * (span + case.analysis.run_out + train_len) / v)


#: Scaling studies (issue 9): the per-step cost against the number of cars on the
#: default track (the first n cars of the default train; the track and bridge unchanged),
#: and the per-step cost of the 2-span PEM against the number of wavenumbers.
SCALING = {
    "scaling-cars": ("per-step cost against cars, default deterministic", "train.cars",
                     [1, 2, 4, 8], {}),
    "scaling-wavenumbers": ("per-step cost against wavenumbers, 2-span PEM",
                            "irregularity.n_wavenumbers", [64, 100, 200, 400],
                            TWO_SPAN_PEM),
}


def per_step(overrides: dict, steps: int, repeat: int) -> float:
    """Cost of one time step [s] of a case, median over ``repeat`` runs of ``steps``
    steps: the time loop's rate from each run's progress calls (the first quarter left
    out; PEM: the steps of all blocks, so the cost of one crossing step)."""
    import modaltsb
    from modaltsb.solvers.deterministic import time_step
    dt = time_step(modaltsb.load_case(overrides=overrides))
    one = dict(overrides, **{"analysis.duration": steps * dt})
    rates = [_child(one)["step_s"] for _ in range(repeat)]
    if any(r is None for r in rates):
        raise RuntimeError("too few progress calls to measure the time loop's rate")
    return statistics.median(rates)


def scaling(name: str, repeat: int) -> dict:
    """Per-step cost at each value of a scaling study and its log-log slope."""
    import numpy as np
    label, key, values, base = SCALING[name]
    cars = ["trailer", "motor", "motor", "trailer", "trailer", "motor", "motor", "trailer"]
    costs = []
    for v in values:
        over = dict(base, **{key: cars[:v] if key == "train.cars" else v})
        costs.append(per_step(over, 1500 if key == "train.cars" else 60, repeat))
    slope = float(np.polyfit(np.log(values), np.log(costs), 1)[0])
    return {"name": name, "label": label, "values": values, "per_step_ms":
            [1e3 * c for c in costs], "slope": slope}


def label(name: str) -> str:
    """The target's description, with the wavenumber count of a random run (the automatic
    count of ``irregularity.n_wavenumbers = 0`` resolved, so that the line says which grid
    its time is for)."""
    text, overrides = TARGETS[name][0], TARGETS[name][1]
    import modaltsb
    from modaltsb.solvers.random_common import irregularity_grid
    case = modaltsb.load_case(overrides=overrides)
    if case.analysis.method not in ("pem", "monte_carlo"):
        return text
    n = irregularity_grid(case).Omega.size
    auto = ", automatic" if case.irregularity.n_wavenumbers == 0 else ""
    return f"{text} ({n} wavenumbers{auto})"


def main(only=None, repeat: int = 1, full: bool = False) -> list[dict]:
    """Measure the targets and print one line each; returns the rows."""
    out = subprocess.run([sys.executable, "-c", _DGEMM], capture_output=True, text=True,
                         check=True)
    dgemm = float(out.stdout)
    print(f"dgemm, one thread, n = 2000: {dgemm:.1f} Gflop/s", flush=True)
    print(f"{'target':80s} {'target':>9s} {'measured':>12s} {'ratio':>6s}  peak MB  notes",
          flush=True)
    rows = []
    for name in TARGETS:
        if only and name not in only:
            continue
        t0 = time.perf_counter()
        try:
            row = measure(name, full, repeat)
        except RuntimeError as exc:
            print(f"{label(name):80s} failed: {exc}", flush=True)
            continue
        value = row.get("estimate_s", row["wall_s"])
        note = (f"(extrapolated: setup {row['setup_s']:.1f} s + {row['per_step_ms']:.2f} ms "
                f"x {row['full_steps']} steps + after the loop {row['tail_s']:.0f} s)"
                if row["extrapolated"] else
                f"({row['steps']} steps, {1e3 * row['wall_s'] / max(row['steps'], 1):.2f} "
                "ms/step)")
        ok = value <= row["target_s"] and (row["target_mb"] is None
                                           or row["peak_rss_mb"] <= row["target_mb"])
        print(f"{label(name):80s} {row['target_s']:8.1f}s {value:11.1f}s "
              f"{value / row['target_s']:6.2f}  {row['peak_rss_mb']:7.0f}  "
              f"{'met' if ok else 'NOT met'} {note} "
              f"[{time.perf_counter() - t0:.0f} s]", flush=True)
        rows.append(row)
    if not only or "flops" in only:
        out = subprocess.run([sys.executable, "-c", _FLOPS], capture_output=True, text=True)
        if out.returncode:
            print(f"{'flop rates of the time loop':80s} failed: "
                  f"{out.stderr.strip().splitlines()[-1]}", flush=True)
        else:
            k = json.loads(out.stdout.strip().splitlines()[-1])
            parts = [f"{n} solve {v['gflops']:.1f} Gflop/s ({100 * v['gflops'] / dgemm:.0f} %"
                     f" of dgemm; nnz(L) {v['nnz_L']}, {1e3 * v['solve_s'] / 400:.3f} ms/col)"
                     for n, v in k.items() if "nnz_L" in v]
            v = k["K x"]
            parts.append(f"K x {v['gflops']:.1f} Gflop/s ({100 * v['gflops'] / dgemm:.0f} %)")
            print(f"{'flop rates of the time loop, 400 columns':80s} " + "; ".join(parts),
                  flush=True)
            rows.append({"name": "flops", **k})
    for name in SCALING:
        if only and name not in only:
            continue
        t0 = time.perf_counter()
        try:
            row = scaling(name, repeat)
        except RuntimeError as exc:
            print(f"{SCALING[name][0]:80s} failed: {exc}", flush=True)
            continue
        pts = ", ".join(f"{v}: {c:.2f} ms" for v, c in zip(row["values"], row["per_step_ms"]))
        print(f"{row['label']:80s} slope <= 1.10 {row['slope']:11.2f}  "
              f"{'met' if row['slope'] <= 1.1 else 'NOT met'} ({pts}) "
              f"[{time.perf_counter() - t0:.0f} s]", flush=True)
        rows.append(row)
    return rows


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--only", nargs="*", choices=list(TARGETS) + list(SCALING) + ["flops"],
                   help="run these targets")
    p.add_argument("--repeat", type=int, default=1)
    p.add_argument("--full", action="store_true", help="whole crossings, no extrapolation")
    a = p.parse_args()
    main(a.only, a.repeat, a.full)
