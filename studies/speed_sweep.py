"""Speed: how do the 3σ maxima and the expected peaks of the standard responses change with
the train speed from 200 to 350 km/h, and do they pass the standards' limits?

The paper's speed study: PEM at each speed; per standard response the largest over the
elements of ``<name>_max`` (max over time of |mean| + 3σ), ``<name>_peak`` (expected
maximum of |y|), max σ and max |mean|; the verdicts of ``modaltsb.post.verdicts`` (deck
acceleration EN 1990, car body, Q/P, ΔP/P) at each speed.

    python studies/speed_sweep.py            small default (seconds)
    python studies/speed_sweep.py --full     default case, PEM, 200 ... 350 km/h

Small default: one 10 m span without track (the wheels act on the girder), one trailer,
60 ms, the vertical profile on 4 wavenumbers, 200 and 300 km/h.  ``--full``: the default
case by PEM at 200, 225, …, 350 km/h (seven runs, hours each on the project's machine
today).  A plain loop of runs; ``modaltsb.sweep`` takes it over once it has landed.
"""

from __future__ import annotations

import _study
import numpy as np
import xarray as xr

from modaltsb.convergence import ROUNDOFF_FLOOR, STANDARD_RESPONSES

#: Small default: 60 ms of one trailer on one 10 m girder, PEM.
SMALL = {**_study.SMALL, **_study.SMALL_RANDOM, "track.kind": "none",
         "analysis.duration": 0.06, "analysis.method": "pem"}

#: Figures drawn in the small default (every response in --full).
SMALL_FIGURES = ("girder_acc_z",)


def statistics(ds: xr.Dataset) -> xr.Dataset:
    """The speed-independent layout of one PEM result: per response and element
    ``<name>_max``, ``<name>_peak``, ``<name>_std_max`` and ``<name>_mean_max`` (responses
    that stay below the round-off floor, zero by symmetry, left out).

    Parameters
    ----------
    ds : xarray.Dataset
        A PEM result.

    Returns
    -------
    xarray.Dataset
        The four statistics of every standard response with σ [unit of the response].
    """
    out = xr.Dataset()
    for r in STANDARD_RESPONSES:
        if f"{r}_std" not in ds:
            continue
        units = ds[r].attrs.get("units", "")
        if not float(ds[f"{r}_max"].max()) > ROUNDOFF_FLOOR.get(units, 0.0):
            continue                                    # zero by symmetry
        out[f"{r}_max"] = ds[f"{r}_max"].assign_attrs(units=units)
        out[f"{r}_peak"] = ds[f"{r}_peak"].assign_attrs(units=units)
        out[f"{r}_std_max"] = ds[f"{r}_std"].max("time").assign_attrs(units=units)
        out[f"{r}_mean_max"] = abs(ds[r]).max("time").assign_attrs(units=units)
    return out


def main(full: bool = False, outdir=None, overrides=None, speeds=None) -> xr.Dataset:
    """PEM at each speed; the sweep dataset, verdict table, figures.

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

    Returns
    -------
    xarray.Dataset
        Dim ``speed_kmh``; ``<name>_max``, ``<name>_peak``, ``<name>_std_max``,
        ``<name>_mean_max`` (speed_kmh, elements…) [unit of the response]; ``wall_time``
        (speed_kmh) [s].
    """
    speeds = list(speeds or (np.arange(200.0, 351.0, 25.0) if full else (200.0, 300.0)))
    base = _study.load(full, SMALL, _study.PAPER_PEM, overrides)
    out = _study.folder("speed_sweep", outdir)
    cache = _study.CACHE
    runs = [_study.run(base.replace({"analysis.speed_kmh": float(v)}), cache)
            for v in speeds]
    ds = xr.concat([statistics(r.result) for r in runs], dim="speed_kmh",
                   coords="minimal", compat="override")
    ds = ds.assign_coords(speed_kmh=("speed_kmh", np.asarray(speeds, float),
                                     {"units": "km h-1", "long_name": "train speed"}))
    ds["wall_time"] = ("speed_kmh", np.array([r.wall_time for r in runs]),
                       {"units": "s", "long_name": "wall time of the PEM run"})
    verdict_rows = _verdicts(runs, speeds)
    files = [_study.write_dataset(ds, out / "speed_sweep.nc", base)]
    plots = _study.plots_module()
    if plots is not None:
        names = [r for r in STANDARD_RESPONSES if f"{r}_max" in ds
                 and (full or r in SMALL_FIGURES)]
        for r in names:
            files.append(_study.save(plots.figure(ds, "sweep", r), out / f"sweep_{r}.png",
                                     full))
    files.append(_readme(out, ds, verdict_rows, speeds, full,
                         sorted({w for r in runs for w in r.warnings})))
    _study.done(out, files)
    return ds


def _verdicts(runs, speeds) -> list | None:
    """Rows (check, statistic, status at each speed) of modaltsb.post.verdicts."""
    try:
        from modaltsb.post.verdicts import verdict_records
    except ImportError:
        return None
    table: dict = {}
    for k, r in enumerate(runs):
        for v in verdict_records(r.result):
            key = (v.check, v.statistic.split(":")[0])
            units = "" if v.units in ("", "1") else f" {v.units}"
            table.setdefault(key, [""] * len(speeds))[k] = \
                f"{v.value:.3g}{units} ≤ {v.limit:g}: {v.status}" \
                if v.comparison == "<=" else f"{v.value:.3g}{units}: {v.status}"
    return [[c, s, *cells] for (c, s), cells in table.items()]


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
    args = _study.parser(__doc__).parse_args()
    main(full=args.full, outdir=args.outdir, overrides=args.overrides)
