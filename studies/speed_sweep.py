"""Speed: how do the 3σ maxima and the expected peaks of the standard responses change with
the train speed from 200 to 350 km/h, and do they pass the standards' limits?

The paper's speed study: PEM at each speed; per standard response the largest over the
elements of ``<name>_max`` (max over time of |mean| + 3σ), ``<name>_peak`` (expected
maximum of |y|), max σ and max |mean|; the verdicts of ``modaltsb.post.verdicts`` (deck
acceleration EN 1990, car body, Q/P, ΔP/P) at each speed.

    python studies/speed_sweep.py            small default (seconds)
    python studies/speed_sweep.py --full     default case, PEM, 200 ... 350 km/h
    python studies/speed_sweep.py --full --previous docs/results/speed_sweep/speed_sweep.nc
                                             only the speeds that file lacks, then merged

Small default: one 10 m span without track (the wheels act on the girder), one trailer,
60 ms, the vertical profile on 4 wavenumbers, 200 and 300 km/h.  ``--full``: the default
case by PEM at 200, 225, …, 350 km/h (seven runs, hours each on the project's machine
today).  The speeds run through ``modaltsb.sweep`` (a local Dask cluster, one point per
speed; the structure is reduced once and shared), which also gives the verdicts of each
point.
"""

from __future__ import annotations

import json
import warnings

import _study
import numpy as np
import xarray as xr

from modaltsb.case import case_to_toml
from modaltsb.convergence import ROUNDOFF_FLOOR, STANDARD_RESPONSES
from modaltsb.errors import CaseError
from modaltsb.results import open_result

#: Small default: 60 ms of one trailer on one 10 m girder, PEM.
SMALL = {**_study.SMALL, **_study.SMALL_RANDOM, "track.kind": "none",
         "analysis.duration": 0.06, "analysis.method": "pem"}

#: Figures drawn in the small default (every response in --full).
SMALL_FIGURES = ("girder_acc_z",)


def without_zero_responses(ds: xr.Dataset) -> xr.Dataset:
    """The sweep's result without the responses that stay below the round-off floor at
    every speed (zero by symmetry, e.g. the lateral responses of a vertical profile).

    Parameters
    ----------
    ds : xarray.Dataset
        A PEM speed sweep (:func:`modaltsb.sweep.sweep`).

    Returns
    -------
    xarray.Dataset
        The same without ``<name>_max``, ``_peak``, ``_std_max`` and ``_mean_max`` of those
        responses.
    """
    drop = []
    for r in STANDARD_RESPONSES:
        if f"{r}_max" not in ds:
            continue
        floor = ROUNDOFF_FLOOR.get(ds[f"{r}_max"].attrs.get("units", ""), 0.0)
        if not float(ds[f"{r}_max"].max()) > floor:
            drop += [f"{r}{s}" for s in ("_max", "_peak", "_std_max", "_mean_max")
                     if f"{r}{s}" in ds]
    return ds.drop_vars(drop)


def main(full: bool = False, outdir=None, overrides=None, speeds=None, folder=None,
         workers=None, previous=None) -> xr.Dataset:
    """PEM at each speed through :func:`modaltsb.sweep.sweep`; the sweep dataset, verdict
    table, figures.

    Parameters
    ----------
    full : bool
        The default case by PEM instead of the small default.
    outdir : path-like, optional
        Output folder (default ``docs/results/speed_sweep``).
    overrides : dict or list of str, optional
        Case keys applied last (dotted keys, or ``KEY=VALUE`` strings as ``--set``).
    speeds : sequence of float, optional
        Train speeds [km h-1] (default 200, 300; full 200, 225, …, 350).
    folder : path-like, optional
        The sweep folder (a file per finished speed; rerunning resumes); default a
        temporary folder.
    workers : int, optional
        Worker processes of the local Dask cluster (default: the machine's cores).
    previous : sequence of path-like, optional
        Earlier results of this study (``speed_sweep.nc``) for the same case: their speeds
        are not run again, and the result is their merge with the speeds run now
        (:func:`modaltsb.sweep.merge.merge`, which refuses another case).

    Returns
    -------
    xarray.Dataset
        Dim ``speed_kmh``; ``<name>_max``, ``<name>_peak``, ``<name>_std_max``,
        ``<name>_mean_max`` (speed_kmh, elements…) [unit of the response]; the verdicts
        (``verdict_value``, ``verdict_status``, … along ``verdict``); ``wall_time``
        (speed_kmh) [s].

    Raises
    ------
    RuntimeError
        When a speed failed (its error text).
    CaseError
        When a ``previous`` file is not a sweep of the same case.
    """
    from modaltsb.sweep import sweep
    from modaltsb.sweep.merge import merge
    speeds = [float(v) for v in (speeds or (np.arange(200.0, 351.0, 25.0) if full
                                             else (200.0, 300.0)))]
    base = _study.load(full, SMALL, _study.PAPER_PEM, overrides)
    out = _study.folder("speed_sweep", outdir)
    pieces = [open_result(p) for p in previous or ()]
    for p, piece in zip(previous or (), pieces):           # refused before any work
        if piece.attrs.get("case") != case_to_toml(base):
            raise CaseError(f"speed sweep: {str(p)!r} is a sweep of another case than this "
                            "one (its case attribute differs)")
        if list(json.loads(piece.attrs.get("sweep", "{}"))) != ["analysis.speed_kmh"]:
            raise CaseError(f"speed sweep: {str(p)!r} is not a sweep over "
                            "analysis.speed_kmh alone")
        failed = [f"{v:g}" for v, st in zip(piece.speed_kmh.values, piece.status.values)
                  if st != "ok"]
        if failed:
            raise CaseError(f"speed sweep: {str(p)!r} records failed speeds "
                            f"({', '.join(failed)} km/h): rerun the study without it")
    merged = merge(pieces) if pieces else None   # overlapping previous files refused here
    done = {float(v) for piece in pieces for v in piece.speed_kmh.values}
    todo = [v for v in speeds if v not in done]
    sw = merged
    if todo:
        with warnings.catch_warnings():       # the points keep theirs (sw.warnings)
            warnings.simplefilter("ignore")
            new = sweep(base, {"analysis.speed_kmh": todo}, folder=folder, workers=workers,
                        progress=False)
        sw = merge([*pieces, new]) if pieces else new
    speeds = [float(v) for v in sw.speed_kmh.values]
    warns = _warnings(sw)
    bad = [f"{v:g} km/h: {e}" for v, st, e in zip(speeds, sw.status.values, sw.error.values)
           if st != "ok"]
    if bad:
        raise RuntimeError("speed sweep: " + "; ".join(bad))
    files = [_study.write_dataset(sw, out / "speed_sweep.nc", base)]
    ds = without_zero_responses(sw)           # the tables and figures; the file keeps all
    plots = _study.plots_module()
    if plots is not None:
        names = [r for r in STANDARD_RESPONSES if f"{r}_max" in ds
                 and (full or r in SMALL_FIGURES)]
        for r in names:
            files.append(_study.save(plots.figure(ds, "sweep", r), out / f"sweep_{r}.png",
                                     full))
    files.append(_readme(out, ds, _verdicts(ds), speeds, full, warns))
    _study.done(out, files)
    return sw


def _warnings(ds: xr.Dataset) -> list[str]:
    """The warnings of the points (the sweep's ``warnings``, reused points too), each
    with its speed."""
    return [f"{' '.join(m.split())} ({v:g} km/h)"
            for v, text in zip(ds.speed_kmh.values, ds.warnings.values)
            for m in str(text).splitlines()]


def _verdicts(ds: xr.Dataset) -> list | None:
    """Rows (check, statistic, value against the limit and status at each speed) of the
    sweep's verdicts (``modaltsb.post.verdicts``, docs/verdicts.md)."""
    if "verdict_status" not in ds:
        return None
    def first(at, name):              # a coordinate, per point where the points differ
        return str(np.ravel(at[name].values)[0])

    rows = []
    for label in ds.verdict.values:
        at = ds.sel(verdict=label)
        check = str(label).split(" ")[0]
        stat = first(at, "verdict_statistic").split(":")[0]
        units = first(at, "verdict_units")
        units = "" if units in ("", "1") else f" {units}"
        cells = []
        for value, limit, status in zip(at.verdict_value.values, at.verdict_limit.values,
                                        at.verdict_status.values):
            if status == "":                      # no such check at this speed
                cells.append("")
            elif first(at, "verdict_comparison") == "<=":
                cells.append(f"{value:.3g}{units} ≤ {limit:g}: {status}")
            else:
                cells.append(f"{value:.3g}{units}: {status}")
        rows.append([check, stat, *cells])
    return rows


def _readme(out, ds, verdict_rows, speeds, full, warns):
    heads = ["response", "statistic"] + [f"{v:g} km/h" for v in speeds]
    rows = []
    for r in STANDARD_RESPONSES:
        for stat, what in (("_max", "max |mean| + 3σ"), ("_peak", "expected peak"),
                           ("_std_max", "max σ")):
            if r + stat in ds:
                vals = ds[r + stat].max([d for d in ds[r + stat].dims if d != "speed_kmh"])
                rows.append([r, f"{what} [{ds[r + stat].attrs.get('units', '')}]",
                             *[float(x) for x in vals.values]])
    sections = [("Maxima against speed", "Largest over the elements.\n\n"
                 + _study.md_table(heads, rows))]
    if verdict_rows is not None:
        sections.append(("Verdicts", "`modaltsb.post.verdicts` of each run (docs/verdicts.md)."
                         "\n\n" + _study.md_table(["check", "statistic"]
                                                  + [f"{v:g} km/h" for v in speeds],
                                                  verdict_rows)))
    figs = sorted(p.name for p in out.glob("sweep_*.png"))
    sections += [
        ("Figures", "\n".join(f"![{f}]({f})" for f in figs) or "No figures."),
        ("The paper", "The paper studies the random response against speed; the excerpt we "
         "hold gives no figure or number of that trend to set ours beside."),
        ("Warnings", "\n".join(f"- {w}" for w in warns) or "None."),
        ("Run times", ", ".join(f"{v:g} km/h {w:.3g} s" for v, w in
                                zip(speeds, ds.wall_time.values)) + ".")]
    return _study.write_readme(
        out, "Speed sweep", __doc__.split("\n\n")[0].replace("\n", " "), full, sections,
        "python studies/speed_sweep.py" + (" --full" if full else ""))


if __name__ == "__main__":
    cli = _study.parser(__doc__, sweep=True)
    cli.add_argument("--previous", action="append", metavar="SPEED_SWEEP.nc",
                     help="an earlier result of this study for the same case: its speeds "
                          "are not run again (repeatable)")
    main(**vars(cli.parse_args()))
