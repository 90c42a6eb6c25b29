"""Time step: how do the mean and σ of the standard responses converge with Δt, and what
order does the time integrator show?

The case at Δt, Δt/2, Δt/4, … (each step dividing the coarsest one, so that the coarsest
grid's times are output times of every run); the error of the mean and of σ against the
finest run, e = max over the coarsest grid's times and the elements |y − y_ref| / max
|y_ref|; the observed order p = log2(‖y_h − y_h/2‖ / ‖y_h/2 − y_h/4‖) from the three finest
runs (Richardson, no reference needed) and the slope of log e against log Δt.  Newmark's
average-acceleration rule is of second order.

    python studies/time_step.py            small default (seconds)
    python studies/time_step.py --full     default case, PEM, Δt = 2, 1, 0.5, 0.25 ms

Small default: one 10 m span on slab track, one trailer, 30 ms, Monte Carlo with 8 samples
(the same samples at every Δt, so that their σ differ by the time step alone; PEM's σ in
``--full``), Δt = 1, 0.5 and 0.25 ms.  ``--full``: the default case by PEM at Δt = 2, 1, 0.5
and 0.25 ms (about 24 min at 0.5 ms on the project's machine today, twice that at 0.25 ms).
With ``--full`` every run is saved in ``docs/results/runs/`` and read back when the study
runs again with the same code, so a stopped study resumes (``_study.run``).
"""

from __future__ import annotations

import math

import _study
import numpy as np
import xarray as xr

from modaltsb.convergence import ROUNDOFF_FLOOR, STANDARD_RESPONSES

#: Small default: 30 ms on the one-span case, Monte Carlo with 8 samples.
SMALL = {**_study.SMALL, **_study.SMALL_RANDOM, "analysis.duration": 0.03,
         "analysis.method": "monte_carlo", "analysis.n_samples": 8}


def on_grid(da: xr.DataArray, t: np.ndarray) -> np.ndarray:
    """Values of ``da`` at the times ``t`` (output times of ``da``, matched to 1e-9 s)."""
    i = np.searchsorted(da.time.values, t - 1e-9)
    if np.any(np.abs(da.time.values[np.minimum(i, da.time.size - 1)] - t) > 1e-9):
        raise ValueError("the coarsest grid's times are not output times of every run: "
                         "each time step must divide the coarsest one")
    return np.asarray(da.isel(time=i).transpose(..., "time").values, dtype=float)


def observed_order(y_h, y_h2, y_h4) -> float:
    """p = log2(max |y_h − y_h/2| / max |y_h/2 − y_h/4|) [1] (NaN when undefined).

    Parameters
    ----------
    y_h, y_h2, y_h4 : ndarray
        One response at steps h, h/2, h/4 on common times.

    Returns
    -------
    float
    """
    a, b = np.nanmax(np.abs(y_h - y_h2)), np.nanmax(np.abs(y_h2 - y_h4))
    return float(np.log2(a / b)) if a > 0 and b > 0 else math.nan


def main(full: bool = False, outdir=None, overrides=None, dts=None,
         saved=None) -> xr.Dataset:
    """Run the case at each Δt; errors against the finest, the observed order.

    Parameters
    ----------
    full : bool
        The default case by PEM instead of the small default.
    outdir : path-like, optional
        Output folder (default ``docs/results/time_step``).
    overrides : dict or list of str, optional
        Case keys applied last (dotted keys, or ``KEY=VALUE`` strings as ``--set``).
    dts : sequence of float, optional
        Time steps [s], each dividing the largest (default 1, 0.5, 0.25 ms; full 2, 1,
        0.5, 0.25 ms).
    saved : path-like, optional
        Folder of saved runs to write and read back (``_study.run``; default
        ``_study.SAVED`` for ``full``, none for the small default).

    Returns
    -------
    xarray.Dataset
        ``error`` (statistic, response, dt) [1] against the finest Δt, ``order``
        (statistic, response) [1] from the three finest, ``slope`` (statistic, response)
        [1] of log error against log Δt, ``wall_time`` (dt) [s].
    """
    dts = sorted(dts or ((2e-3, 1e-3, 5e-4, 2.5e-4) if full else (1e-3, 5e-4, 2.5e-4)),
                 reverse=True)
    if len(dts) < 3:
        raise ValueError(f"dts = {dts}: at least three time steps for the observed order")
    base = _study.load(full, SMALL, _study.PAPER_PEM, overrides)
    out = _study.folder("time_step", outdir)
    cache = _study.CACHE
    saved = _study.saved_folder(full, saved)
    runs = [_study.run(base.replace({"analysis.dt": float(h)}), cache, saved) for h in dts]
    t_end = min(float(r.result.time[-1]) for r in runs)      # a duration that is not a
    t = runs[0].result.time.values                            # multiple of every step
    t = t[t <= t_end + 1e-9]
    stats = [("mean", "")] + ([("std", "_std")] if "wheel_force_z_std" in runs[0].result
                              else [])
    names = [r for r in STANDARD_RESPONSES if r in runs[-1].result]
    err = np.full((len(stats), len(names), len(dts)), np.nan)
    order = np.full((len(stats), len(names)), np.nan)
    slope = order.copy()
    for s, (_, suffix) in enumerate(stats):
        for i, r in enumerate(names):
            ys = [on_grid(run.result[r + suffix], t) for run in runs]
            floor = ROUNDOFF_FLOOR.get(runs[-1].result[r].attrs.get("units", ""), 0.0)
            top = np.nanmax(np.abs(ys[-1]))
            if not top > floor:
                continue
            err[s, i] = [np.nanmax(np.abs(y - ys[-1])) / top for y in ys]
            order[s, i] = observed_order(*ys[-3:])
            ok = err[s, i, :-1] > 0
            if ok.sum() > 1:
                slope[s, i] = np.polyfit(np.log(np.asarray(dts[:-1])[ok]),
                                         np.log(err[s, i, :-1][ok]), 1)[0]
    ds = xr.Dataset(
        {"error": (("statistic", "response", "dt"), err,
                   {"units": "1", "long_name": "max |y - y_finest| / max |y_finest| on the "
                    "coarsest grid"}),
         "order": (("statistic", "response"), order,
                   {"units": "1", "long_name": "observed order from the three finest steps"}),
         "slope": (("statistic", "response"), slope,
                   {"units": "1", "long_name": "slope of log error against log dt"}),
         "wall_time": ("dt", np.array([r.wall_time for r in runs]),
                       {"units": "s", "long_name": "wall time of the run"})},
        coords={"statistic": ("statistic", np.array([s for s, _ in stats], dtype=object)),
                "response": ("response", np.array(names, dtype=object)),
                "dt": ("dt", np.asarray(dts), {"units": "s", "long_name": "time step"})})
    ds.attrs.update({"method": base.analysis.method, "integrator": base.analysis.integrator,
                     "median_order": float(np.nanmedian(order)),
                     "read_back": _study.read_back([(f"dt = {h * 1e3:g} ms", r)
                                                    for h, r in zip(dts, runs)])})
    files = [_study.write_dataset(ds, out / "time_step.nc", base)]
    if _study.plots_module() is not None:
        files.append(_figure(out, ds, full))
    files.append(_readme(out, ds, full, sorted({w for r in runs for w in r.warnings}),
                         _study.command("time_step", full, overrides)))
    _study.done(out, files)
    return ds


def _figure(out, ds, full):
    from matplotlib.ticker import NullLocator

    fig = _study.figure((10.0, 4.6))
    axes = fig.subplots(1, ds.sizes["statistic"], sharey=True, squeeze=False)[0]
    h = ds.dt.values[:-1]
    for ax, s in zip(axes, ds.statistic.values):
        for j, r in enumerate(ds.response.values):
            e = ds.error.sel(statistic=s, response=r).values[:-1]
            if np.isfinite(e).any():
                ax.plot(h * 1e3, e, "o-", lw=0.9, ms=3, color=f"C{j % 10}", label=r)
        ref = np.nanmedian(ds.error.sel(statistic=s).values[:, 0])
        if np.isfinite(ref) and ref > 0:
            ax.plot(h * 1e3, ref * (h / h[0]) ** 2, "k--", lw=1, label="Δt² (order 2)")
        ax.set_xscale("log"); ax.set_yscale("log")
        ax.set_xticks(h * 1e3, [f"{x * 1e3:g}" for x in h])
        ax.xaxis.set_minor_locator(NullLocator())
        ax.set_xlabel("time step Δt [ms]")
        ax.set_title("mean" if s == "mean" else "σ", fontsize=10, loc="left")
        ax.grid(True, which="both", lw=0.3, alpha=0.5)
    axes[0].set_ylabel("max |y − y_finest| / max |y_finest| [-]")
    handles, labels = axes[-1].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=7, frameon=False, loc="outside right center")
    fig.suptitle(f"Convergence in the time step ({ds.attrs['integrator']}, "
                 f"{ds.attrs['method']})", fontsize=11)
    return _study.save(fig, out / "error_against_dt.png", full)


def _readme(out, ds, full, warns, command):
    dts = ds.dt.values
    sections = []
    for s in ds.statistic.values:
        rows = [[r] + [float(x) for x in ds.error.sel(statistic=s, response=r).values[:-1]]
                + [float(ds.order.sel(statistic=s, response=r)),
                   float(ds.slope.sel(statistic=s, response=r))]
                for r in ds.response.values]
        head = ["response"] + [f"Δt = {h * 1e3:g} ms" for h in dts[:-1]] + \
               ["observed order", "slope"]
        sections.append(("Mean" if s == "mean" else "σ",
                         f"Error against Δt = {dts[-1] * 1e3:g} ms.\n\n"
                         + _study.md_table(head, rows)))
    sections += [
        ("Result", f"Median observed order over the responses: "
         f"{ds.attrs['median_order']:.3g} ({ds.attrs['integrator']}: 2 expected). "
         "Wall times: " + ", ".join(f"{h * 1e3:g} ms {w:.3g} s"
                                    for h, w in zip(dts, ds.wall_time.values)) + "."),
        ("Figure", "![error against dt](error_against_dt.png)"),
        ("Warnings", "\n".join(f"- {w}" for w in warns) or "None.")]
    if ds.attrs["read_back"] != "none":
        sections.append(("Saved runs", "Read back from saved runs (their wall time is the "
                         f"one they were made with): {ds.attrs['read_back']}."))
    return _study.write_readme(
        out, "Time step", __doc__.split("\n\n")[0].replace("\n", " "), full, sections,
        command)


if __name__ == "__main__":
    args = _study.parser(__doc__).parse_args()
    main(full=args.full, outdir=args.outdir, overrides=args.overrides)
