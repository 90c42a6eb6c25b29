"""PEM against Monte Carlo: how many samples does Monte Carlo need to match PEM, and at what
cost?

σ(t) of every standard response by the pseudo-excitation method and by Monte Carlo with N
samples on the same wavenumber grid; Monte Carlo's error against N beside the sampling
scatter 1/√(2N) of a sample standard deviation; the wall time of each run; the N that
Monte Carlo needs to match PEM to 2 % (max over the record of |σ_MC/σ_PEM − 1| ≤ 2 %, over
the times where σ_PEM is at least 10 % of its maximum), measured where a run reaches it and
otherwise extrapolated along c/√(2N) from the measured N; the cost ratio at that N.

    python studies/pem_vs_monte_carlo.py            small default (seconds)
    python studies/pem_vs_monte_carlo.py --full     default case, PEM, N = 50, 200, 1000

Small default: rigid track (the vehicle alone), one trailer at 200 km/h, the vertical
profile on 8 wavenumbers, 0.1 s, N = 8 and 32.  ``--full``: the default case (nine spans,
eight cars, four components, the automatic 296 wavenumbers) with
``analysis.method = "pem"``; hours on the project's machine today (docs/random.md).  With
``--full`` every run is saved in ``docs/results/runs/`` and read back when a study runs the
same case again (the README lists those runs with their ``history``).
"""

from __future__ import annotations

import math

import _study
import numpy as np
import xarray as xr

#: Small default: the vehicle on rigid track, 0.1 s.
SMALL = {**_study.SMALL, **_study.SMALL_RANDOM, "track.kind": "rigid",
         "analysis.duration": 0.1, "irregularity.n_wavenumbers": 8}

#: Not compared: PEM's σ of Q/P is linearised about P̄, Monte Carlo's is that of Q_j/P_j.
NOT_COMPARABLE = ("derailment_coefficient",)


def ratio_errors(s_mc: xr.DataArray, s_pem: xr.DataArray, threshold: float) -> tuple:
    """max and median over the record of |σ_MC/σ_PEM − 1| where σ_PEM ≥ threshold · max_t.

    Parameters
    ----------
    s_mc, s_pem : xarray.DataArray
        σ(t) of one response (elements × time) by Monte Carlo and PEM.
    threshold : float
        Share of each element's max over time below which σ_PEM is left out [1].

    Returns
    -------
    tuple of float
        (max, median) [1]; NaN where nothing is left.
    """
    p = s_pem.transpose(..., "time").values
    m = s_mc.transpose(*s_pem.transpose(..., "time").dims).values
    top = np.nanmax(p, axis=-1, keepdims=True)
    keep = np.isfinite(p) & (p >= threshold * top) & (p > 0)
    if not keep.any():
        return math.nan, math.nan
    r = np.abs(m[keep] / p[keep] - 1.0)
    return float(np.max(r)), float(np.median(r))


def samples_needed(n: np.ndarray, worst: np.ndarray, tol: float) -> tuple:
    """The N that reaches ``tol``: measured if a run reached it, else extrapolated.

    The max over a record of |σ̂/σ − 1| of a sample σ̂ scales as 1/√(2N): with c the
    geometric mean of worst·√(2N) over the runs, N = (c/tol)²/2.

    Parameters
    ----------
    n : ndarray
        Sample counts run.
    worst : ndarray
        The largest ratio error over the responses of each run [1].
    tol : float
        Target [1].

    Returns
    -------
    tuple
        (N [1], "measured" or "extrapolated", c [1], fitted slope of log worst against
        log N [1] (NaN for one run)).
    """
    ok = np.isfinite(worst) & (worst > 0)
    c = float(np.exp(np.mean(np.log(worst[ok] * np.sqrt(2 * n[ok]))))) if ok.any() else math.nan
    slope = float(np.polyfit(np.log(n[ok]), np.log(worst[ok]), 1)[0]) if ok.sum() > 1 \
        else math.nan
    reached = n[ok & (worst <= tol)]
    if reached.size:
        return int(reached.min()), "measured", c, slope
    return int(math.ceil((c / tol) ** 2 / 2 - 1e-9)), "extrapolated", c, slope


def wall_time_at(n: np.ndarray, walls: np.ndarray, n_target: float) -> tuple:
    """Monte Carlo's wall time at ``n_target`` samples from the measured runs.

    A straight line t = a + b N through the runs (fixed set-up and mean column, then a
    cost per sample) where it has a ≥ 0 and b > 0; otherwise (timing noise larger than
    the growth, or a single run) t proportional to N through the largest run, which
    counts the fixed cost again for every sample and so overestimates.

    Parameters
    ----------
    n : ndarray
        Sample counts run.
    walls : ndarray
        Their wall times [s].
    n_target : float
        Sample count to estimate [1].

    Returns
    -------
    tuple
        (wall time [s], the model used in words).
    """
    if len(n) > 1:
        b, a = np.polyfit(n, walls, 1)
        if a >= 0 and b > 0:
            return float(a + b * n_target), (f"straight line through the runs: "
                                              f"{a:.3g} s + {b:.3g} s per sample")
    k = int(np.argmax(n))
    return float(walls[k] * n_target / n[k]), (f"proportional to N through the run with "
                                               f"N = {int(n[k])} (an overestimate)")


def main(full: bool = False, outdir=None, overrides=None, n_samples=None, tol: float = 0.02,
         threshold: float = 0.1, figures: int | None = None, saved=None) -> xr.Dataset:
    """Run PEM and Monte Carlo with each N; write the table, figures and dataset.

    Parameters
    ----------
    full : bool
        The default case (PEM, N = 50, 200, 1000) instead of the small default.
    outdir : path-like, optional
        Output folder (default ``docs/results/pem_vs_monte_carlo``).
    overrides : dict or list of str, optional
        Case keys applied last (dotted keys, or ``KEY=VALUE`` strings as ``--set``).
    n_samples : sequence of int, optional
        Monte Carlo sample counts (default 8, 32; full 50, 200, 1000).
    tol : float
        Accuracy Monte Carlo must reach: max |σ_MC/σ_PEM − 1| [1].
    threshold : float
        Share of max σ_PEM below which a time is left out of the ratio [1].
    figures : int, optional
        σ(t) figures drawn, the responses with the largest error first (default 1; full
        4).
    saved : path-like, optional
        Folder of saved runs to write and read back (``_study.run``; default
        ``_study.SAVED`` for ``full``, none for the small default).

    Returns
    -------
    xarray.Dataset
        ``err_max``, ``ratio_max``, ``ratio_median`` (response, n_samples) [1],
        ``wall_time`` (n_samples) [s]; attrs ``wall_time_pem`` [s], ``n_needed``,
        ``n_needed_how``, ``cost_ratio``.
    """
    ns = list(n_samples or ((50, 200, 1000) if full else (8, 32)))
    base = _study.load(full, SMALL, _study.PAPER_PEM, overrides)
    out = _study.folder("pem_vs_monte_carlo", outdir)
    cache = _study.CACHE
    saved = _study.saved_folder(full, saved)
    pem = _study.run(base.replace({"analysis.method": "pem"}), cache, saved)
    mcs = [_study.run(base.replace({"analysis.method": "monte_carlo",
                                    "analysis.n_samples": int(n)}), cache, saved) for n in ns]
    read_back = _study.read_back([("PEM", pem)] + [(f"Monte Carlo, N = {n}", m)
                                                   for n, m in zip(ns, mcs)])
    names = _study.random_responses(pem.result, exclude=NOT_COMPARABLE)
    err = np.full((len(names), len(ns)), np.nan)
    rmax, rmed = err.copy(), err.copy()
    for i, r in enumerate(names):
        for j, mc in enumerate(mcs):
            err[i, j] = _study.sup_error(mc.result[f"{r}_std"], pem.result[f"{r}_std"])
            rmax[i, j], rmed[i, j] = ratio_errors(mc.result[f"{r}_std"],
                                                  pem.result[f"{r}_std"], threshold)
    n_arr = np.asarray(ns, dtype=float)
    worst = np.nanmax(rmax, axis=0)
    n_need, how, c, slope = samples_needed(n_arr, worst, tol)
    walls = np.array([m.wall_time for m in mcs])
    t_need, cost_model = wall_time_at(n_arr, walls, n_need)
    ds = xr.Dataset(
        {"err_max": (("response", "n_samples"), err, {"units": "1", "long_name":
                     "max over time and elements |sigma_MC - sigma_PEM| / max sigma_PEM"}),
         "ratio_max": (("response", "n_samples"), rmax, {"units": "1", "long_name":
                       "max over the record of |sigma_MC / sigma_PEM - 1|"}),
         "ratio_median": (("response", "n_samples"), rmed, {"units": "1", "long_name":
                          "median over the record of |sigma_MC / sigma_PEM - 1|"}),
         "wall_time": ("n_samples", walls, {"units": "s",
                                            "long_name": "wall time of the Monte Carlo run"}),
         "peak_memory": ("n_samples", np.array([m.peak_memory for m in mcs]),
                         {"units": "B", "long_name": "peak memory of the Monte Carlo run"})},
        coords={"response": ("response", np.array(names, dtype=object)),
                "n_samples": ("n_samples", np.asarray(ns), {"units": "1",
                                                            "long_name": "Monte Carlo samples"})})
    ds.attrs.update({
        "wall_time_pem": pem.wall_time, "peak_memory_pem": pem.peak_memory,
        "n_pseudo_columns": int(pem.result.attrs.get("n_pseudo_columns", 0)),
        "tolerance": tol, "threshold": threshold, "n_needed": n_need, "n_needed_how": how,
        "scatter_constant": c, "fitted_slope": slope,
        "wall_time_at_n_needed": t_need, "cost_model": cost_model,
        "cost_ratio": t_need / pem.wall_time,
        "read_back": read_back,
        "compared": "responses whose sigma rises above the round-off floor; "
                    "derailment_coefficient not compared: PEM's sigma is linearised about the "
                   "static wheel load, Monte Carlo's is that of Q_j/P_j per sample"})
    files = [_study.write_dataset(ds, out / "pem_vs_monte_carlo.nc", base)]
    count = figures if figures is not None else (4 if full else 1)
    files += _figures(out, ds, pem.result, [m.result for m in mcs], ns, tol, count, full)
    files.append(_readme(out, ds, full, pem, mcs))
    _study.done(out, files)
    return ds


def _figures(out, ds, pem, mcs, ns, tol, count, full) -> list:
    if _study.plots_module() is None:
        return []
    fig = _study.figure()
    ax = fig.add_subplot()
    n = np.asarray(ns, float)
    for r in ds.response.values:
        ax.plot(n, ds.ratio_max.sel(response=r), "o-", lw=0.8, ms=3, color="0.6")
    ax.plot(n, ds.ratio_max.max("response"), "o-", color="C3", lw=1.6,
            label="max over the record, worst response")
    ax.plot(n, ds.ratio_median.median("response"), "s-", color="C0", lw=1.6,
            label="median over the record and the responses")
    nn = np.geomspace(n.min() / 1.5, max(n.max(), ds.attrs["n_needed"]) * 1.5, 50)
    ax.plot(nn, 1 / np.sqrt(2 * nn), "k--", lw=1, label="1/√(2N)")
    ax.plot(nn, 0.6745 / np.sqrt(2 * nn), "k:", lw=1,
            label="0.6745/√(2N), median of a Gaussian sample σ")
    ax.plot(nn, ds.attrs["scatter_constant"] / np.sqrt(2 * nn), "-", color="C3", lw=0.7,
            alpha=0.6, label=f"c/√(2N), c = {ds.attrs['scatter_constant']:.3g} (fit)")
    ax.axhline(tol, color="C2", lw=1, label=f"target {tol:.0%}")
    ax.set_xscale("log"); ax.set_yscale("log")
    ax.set_xlabel("Monte Carlo samples N [-]")
    ax.set_ylabel("|σ_MC / σ_PEM − 1| [-]")
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    ax.legend(fontsize=8, frameon=False)
    fig.suptitle("Monte Carlo against PEM: error of σ against the number of samples",
                 fontsize=11)
    files = [_study.save(fig, out / "error_against_samples.png", full)]
    order = ds.response.values[np.argsort(-ds.ratio_max.isel(n_samples=-1).values)]
    for r in order[:count]:
        s = pem[f"{r}_std"]
        el = s.max("time").argmax(...) if s.ndim > 1 else {}
        fig = _study.figure()
        ax = fig.add_subplot()
        ax.plot(pem.time, s.isel(el), color="k", lw=1.6, label="PEM")
        for j, (mc, n_) in enumerate(zip(mcs, ns)):
            ax.plot(mc.time, mc[f"{r}_std"].isel(el), lw=0.9, color=f"C{j}",
                    label=f"Monte Carlo, N = {n_}")
        where = ", ".join(f"{d} {s[d].values[i.item()]}" for d, i in el.items())
        ax.set_xlabel("time [s]")
        ax.set_ylabel(f"σ of {r} [{s.attrs.get('units', '')}]")
        ax.legend(fontsize=8, frameon=False)
        ax.grid(True, lw=0.3, alpha=0.5)
        fig.suptitle(f"σ(t) of {r}" + (f", {where}" if where else ""), fontsize=11)
        files.append(_study.save(fig, out / f"sigma_{r}.png", full))
    return files


def _readme(out, ds, full, pem, mcs):
    ns = [int(n) for n in ds.n_samples.values]
    rows = [[r] + [float(ds.ratio_max.sel(response=r, n_samples=n)) for n in ns]
            + [float(ds.ratio_median.sel(response=r, n_samples=ns[-1]))]
            for r in ds.response.values]
    rows.append(["1/√(2N)"] + [1 / math.sqrt(2 * n) for n in ns] + [""])
    table = _study.md_table(["response"] + [f"N = {n}: max" for n in ns]
                            + [f"N = {ns[-1]}: median"], rows)
    cost = _study.md_table(
        ["run", "wall time [s]", "peak memory [MB]"],
        [["PEM", pem.wall_time, pem.peak_memory / 1e6]]
        + [[f"Monte Carlo, N = {n}", m.wall_time, m.peak_memory / 1e6]
           for n, m in zip(ns, mcs)])
    a = ds.attrs
    verdict = (f"Monte Carlo needs **N = {a['n_needed']}** ({a['n_needed_how']}) to reach "
               f"max |σ_MC/σ_PEM − 1| ≤ {a['tolerance']:.0%} for every compared response; "
               f"c = {a['scatter_constant']:.3g} in c/√(2N), fitted slope "
               f"{a['fitted_slope']:.3g} (−0.5 expected). Its wall time there: about "
               f"{a['wall_time_at_n_needed']:.3g} s ({a['cost_model']}), "
               f"**{a['cost_ratio']:.3g} ×** PEM's {a['wall_time_pem']:.3g} s "
               f"({a['n_pseudo_columns']} pseudo columns).")
    warn = sorted({w for r in [pem, *mcs] for w in r.warnings})
    sections = [
        ("Accuracy of Monte Carlo against PEM",
         "max and median over the record (times where σ_PEM ≥ "
         f"{a['threshold']:.0%} of each element's maximum, every element) of "
         "|σ_MC/σ_PEM − 1|, beside the sampling scatter 1/√(2N) of a sample σ "
         "(1/√(2(N−1)) with the N − 1 estimator). The maximum over a record of many "
         "correlated instants is a few times the pointwise scatter.\n\n" + table),
        ("Samples needed and cost", verdict + "\n\n" + cost + (
            "" if a["read_back"] == "none" else "\n\nRead back from saved runs (their wall "
            f"time and memory are those they were made with): {a['read_back']}.")),
        ("Figures", "![error against N](error_against_samples.png)\n\n" + "\n".join(
            f"![sigma {r}](sigma_{r}.png)" for r in ds.response.values
            if (out / f"sigma_{r}.png").exists())),
        ("The paper", "The paper verifies the reliability and efficiency of PEM by "
         "comparison with MCM on the nine-span bridge; the excerpt we hold (first pages) "
         "gives no number to set ours beside. docs/random.md has the measured comparison "
         "of the default case (N = 200: median pointwise ratio within 1 % of 1)."),
        ("Notes", "derailment_coefficient is not compared (PEM linearises σ of Q/P about "
         "the static wheel load, Monte Carlo forms Q_j/P_j per sample). Monte Carlo uses "
         "the same wavenumbers as PEM with random phases: with few dominant wavenumbers "
         "the samples are less than Gaussian and their σ scatters less than 1/√(2N).\n\n"
         + ("Warnings of the runs:\n\n" + "\n".join(f"- {w}" for w in warn) if warn
            else "No warnings.")),
    ]
    return _study.write_readme(
        out, "PEM against Monte Carlo", __doc__.split("\n\n")[0].replace("\n", " "), full,
        sections, "python studies/pem_vs_monte_carlo.py" + (" --full" if full else ""))


if __name__ == "__main__":
    args = _study.parser(__doc__).parse_args()
    main(full=args.full, outdir=args.outdir, overrides=args.overrides)
