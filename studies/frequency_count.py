"""Wavenumber count and grid: how many wavenumbers, on which grid, does PEM need for σ
within 1 % of its converged value?

σ(t) of every standard response by PEM for each grid kind (``hybrid``, ``log_wavelength``,
``uniform``) and wavenumber count, against a reference run on a much finer grid; the error
e = max over time and elements |σ − σ_ref| / max σ_ref per response; the cheapest grid and
count that keep every response within the tolerance, beside the case file's default (the
hybrid grid with its automatic count, docs/irregularity.md: 296 cells on the default case).
This is the check the paper's authors describe to choose their frequency count.

    python studies/frequency_count.py            small default (seconds)
    python studies/frequency_count.py --full     default case, PEM, counts 250 ... 400

Small default: rigid track (the vehicle alone), the vertical profile, 60 ms, 4
wavenumbers on the log-wavelength and the uniform grid against 8 (log-wavelength).
``--full``: the default case (``analysis.method = "pem"``), counts 250, 296, 350, 400 on
the three grids against 700 on the hybrid grid with the cap 2π/400 m
(:data:`REFERENCE_SPACING`; thirteen PEM runs of the nine-span case: about 8 h on the
project's machine).  A count too small for the hybrid grid's spacing cap is recorded as
not run, with the reason.  With ``--full`` every
run is also saved in ``docs/results/runs/`` (``_study.SAVED``) and read back when a study
runs the same case again, so a stopped study resumes; the README lists the runs read back
with the command that made each (their ``history``).
"""

from __future__ import annotations

import math
import warnings

import _study
import numpy as np
import xarray as xr

from modaltsb.errors import CaseError
from modaltsb.run import check_case
from modaltsb.solvers.random_common import irregularity_grid

#: Small default: the vehicle on rigid track, 60 ms.
SMALL = {**_study.SMALL, **_study.SMALL_RANDOM, "track.kind": "rigid",
         "analysis.duration": 0.06}

#: The default grid kind of the case file (its count is automatic: irregularity.n_wavenumbers
#: = 0; main() resolves it for the study's case).
DEFAULT = "hybrid"
#: The full reference's cap on ΔΩ [rad/m]: its equal cells repeat every 400 m, twice the
#: default train's wheel spread (docs/irregularity.md, aliasing of distant wheels).
REFERENCE_SPACING = 2.0 * math.pi / 400.0


def main(full: bool = False, outdir=None, overrides=None, counts=None, grids=None, reference=None,
         tol: float = 0.01, saved=None) -> xr.Dataset:
    """PEM for each grid and count against a fine reference; table, figure, dataset.

    Parameters
    ----------
    full : bool
        The default case instead of the small default.
    outdir : path-like, optional
        Output folder (default ``docs/results/frequency_count``).
    overrides : dict or list of str, optional
        Case keys applied last (dotted keys, or ``KEY=VALUE`` strings as ``--set``).
    counts : sequence of int, optional
        Wavenumber counts (default 4; full 250, 296, 350, 400).
    grids : sequence of str, optional
        Grid kinds (default log_wavelength, uniform; full hybrid, log_wavelength, uniform).
    reference : tuple, optional
        (grid, count) of the reference (default ("log_wavelength", 8); full
        ("hybrid", 700) with the cap :data:`REFERENCE_SPACING`).
    tol : float
        Accuracy asked of σ: max error over the responses [1].
    saved : path-like, optional
        Folder of saved runs to write and read back (``_study.run``; default
        ``_study.SAVED`` for ``full``, none for the small default).

    Returns
    -------
    xarray.Dataset
        ``error`` (response, grid, n_wavenumbers) [1], ``worst`` (grid, n_wavenumbers)
        [1], ``wall_time`` (grid, n_wavenumbers) [s]; attrs ``reference``,
        ``recommended``, ``default_count``, ``default_error``, ``tolerance``; ``not_run``
        lists the grids and counts the case refused, with the reason.
    """
    counts = list(counts or ((250, 296, 350, 400) if full else (4,)))
    grids = list(grids or (("hybrid", "log_wavelength", "uniform") if full
                           else ("log_wavelength", "uniform")))
    ref_grid, ref_n = reference or (("hybrid", 700) if full else ("log_wavelength", 8))
    base = _study.load(full, SMALL, _study.PAPER_PEM, overrides)
    # the case file's grid for this case: hybrid, automatic count, the train's cap
    default_n = irregularity_grid(base.replace({
        "irregularity.grid": DEFAULT, "irregularity.n_wavenumbers": 0,
        "irregularity.max_spacing": 0.0})).Omega.size
    out = _study.folder("frequency_count", outdir)
    cache = _study.CACHE
    saved = _study.saved_folder(full, saved)
    made = []                                      # (label, Run) of every run

    def grid_case(g, n, cap=0.0):
        return base.replace({"irregularity.grid": g, "irregularity.n_wavenumbers": int(n),
                             "irregularity.max_spacing": float(cap) if g == "hybrid" else 0.0,
                             "analysis.method": "pem"})

    def timed(g, n, cap=0.0):
        r = _study.run(grid_case(g, n, cap), cache, saved)
        made.append((f"{g}, {n}", r))
        return r

    ref_cap = REFERENCE_SPACING if full and reference is None else 0.0
    ref = timed(ref_grid, ref_n, ref_cap)
    names = _study.random_responses(ref.result)
    err = np.full((len(names), len(grids), len(counts)), np.nan)
    wall = np.full((len(grids), len(counts)), np.nan)
    refused, warns = [], set(ref.warnings)
    for j, g in enumerate(grids):
        for k, n in enumerate(counts):
            try:
                c = grid_case(g, n)
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    check_case(c)
            except CaseError as exc:
                refused.append(f"{g}, {n}: {' '.join(str(exc).split())}")
                continue
            r = timed(g, n)
            warns |= set(r.warnings)
            wall[j, k] = r.wall_time
            for i, name in enumerate(names):
                err[i, j, k] = _study.sup_error(r.result[f"{name}_std"],
                                                ref.result[f"{name}_std"])
    worst = np.nanmax(np.where(np.isnan(err), -np.inf, err), axis=0)
    worst[~np.isfinite(worst)] = np.nan
    # the fewest wavenumbers within tol; among equal counts the grid listed first
    ok = [(counts[k], j) for j in range(len(grids)) for k in range(len(counts))
          if np.isfinite(worst[j, k]) and worst[j, k] <= tol]
    best = (min(ok)[0], grids[min(ok)[1]]) if ok else None
    default_err = (float(worst[grids.index(DEFAULT), counts.index(default_n)])
                   if DEFAULT in grids and default_n in counts else math.nan)
    ds = xr.Dataset(
        {"error": (("response", "grid", "n_wavenumbers"), err,
                   {"units": "1", "long_name": "max over time and elements |sigma - "
                    "sigma_ref| / max sigma_ref"}),
         "worst": (("grid", "n_wavenumbers"), worst,
                   {"units": "1", "long_name": "largest error over the responses"}),
         "wall_time": (("grid", "n_wavenumbers"), wall,
                       {"units": "s", "long_name": "wall time of the PEM run"})},
        coords={"response": ("response", np.array(names, dtype=object)),
                "grid": ("grid", np.array(grids, dtype=object)),
                "n_wavenumbers": ("n_wavenumbers", np.asarray(counts),
                                  {"units": "1", "long_name": "wavenumbers of the grid"})})
    ds.attrs.update({
        "reference": f"{ref_grid}, {ref_n} wavenumbers"
                     + (f", cap {ref_cap:.4g} rad/m" if ref_cap else ""),
        "reference_wall_time": ref.wall_time,
        "tolerance": tol, "default_count": default_n, "default_error": default_err,
        "recommended": (f"{best[1]}, {best[0]} wavenumbers" if best else
                        "none of the grids run reaches the tolerance"),
        "not_run": "; ".join(refused) or "none",
        "read_back": _study.read_back(made)})
    files = [_study.write_dataset(ds, out / "frequency_count.nc", base)]
    if _study.plots_module() is not None:
        files.append(_figure(out, ds, tol, full))
    files.append(_readme(out, ds, full, sorted(warns)))
    _study.done(out, files)
    return ds


def _figure(out, ds, tol, full):
    fig = _study.figure()
    ax = fig.add_subplot()
    n = ds.n_wavenumbers.values.astype(float)
    for j, g in enumerate(ds.grid.values):
        ax.plot(n, ds.worst.sel(grid=g), "o-", color=f"C{j}", lw=1.4,
                label=f"{g}: worst response")
        for r in ds.response.values:
            ax.plot(n, ds.error.sel(grid=g, response=r), "-", color=f"C{j}", lw=0.5,
                    alpha=0.4)
    ax.axhline(tol, color="k", ls="--", lw=1, label=f"tolerance {tol:.0%}")
    ax.set_xscale("log"); ax.set_yscale("log")
    ax.set_xlabel("wavenumbers [-]")
    ax.set_ylabel("max |σ − σ_ref| / max σ_ref [-]")
    ax.grid(True, which="both", lw=0.3, alpha=0.5)
    ax.legend(fontsize=8, frameon=False)
    fig.suptitle(f"PEM: σ against the wavenumber count (reference {ds.attrs['reference']})",
                 fontsize=11)
    return _study.save(fig, out / "error_against_count.png", full)


def _readme(out, ds, full, warns):
    counts = [int(n) for n in ds.n_wavenumbers.values]
    sections = []
    for g in ds.grid.values:
        rows = [[r] + [float(ds.error.sel(response=r, grid=g, n_wavenumbers=n))
                       for n in counts] for r in ds.response.values]
        rows.append(["wall time [s]"] + [float(ds.wall_time.sel(grid=g, n_wavenumbers=n))
                                         for n in counts])
        sections.append((f"Grid {g}", _study.md_table(["response"] + [f"{n}" for n in counts],
                                                      rows)))
    a = ds.attrs
    summary = (f"Reference: {a['reference']} ({a['reference_wall_time']:.3g} s). "
               f"Cheapest grid within {a['tolerance']:.0%} for every response: "
               f"**{a['recommended']}**. The default (hybrid, automatic: "
               f"{a['default_count']} wavenumbers): "
               + (f"worst error {a['default_error']:.3g}." if np.isfinite(a['default_error'])
                  else "not in this sweep.")
               + f" Not run: {a['not_run']}."
               + (f" Read back from saved runs (their wall time is the one they were made "
                  f"with): {a['read_back']}." if a["read_back"] != "none" else ""))
    sections = [("Result", summary)] + sections + [
        ("Figure", "![error against count](error_against_count.png)"),
        ("The paper", "The paper's authors chose their frequency count by a convergence "
         "check of this kind; their count is not in the excerpt we hold. docs/random.md: "
         "from 200 to 400 wavenumbers (hybrid) σ changes by at most 8e-5 of its maximum "
         "on the one-span bridge; docs/irregularity.md: the default grid's count and cap "
         "follow from two resolution rules."),
        ("Warnings", "\n".join(f"- {w}" for w in warns) or "None.")]
    return _study.write_readme(
        out, "Wavenumber count and grid", __doc__.split("\n\n")[0].replace("\n", " "), full,
        sections, "python studies/frequency_count.py" + (" --full" if full else ""))


if __name__ == "__main__":
    args = _study.parser(__doc__).parse_args()
    main(full=args.full, outdir=args.outdir, overrides=args.overrides)
