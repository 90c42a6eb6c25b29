"""Parameters: how sensitive are the maxima of the standard responses to the fastener
stiffness, the CA mortar stiffness, the bearing stiffness and the car suspension (±50 %)?

One parameter group at a time is scaled by 0.5 and 1.5 (the others at their default
values):

- fastener stiffness: ``track.fastener_stiffness_z``, ``_y`` and ``_roll``;
- CA mortar stiffness: ``track.cam_stiffness_z`` and ``_y``;
- bearing stiffness: ``bridge.bearing_stiffness_z`` and ``_y``;
- car suspension: the primary and secondary stiffnesses ``k_px``, ``k_py``, ``k_pz``,
  ``k_sx``, ``k_sy``, ``k_sz`` of every car of the train (a ``[vehicles.<car>_k50]`` /
  ``_k150`` table copied from the car with them scaled).

Dampers stay as they are.  The maximum of a response is the largest over its elements of
``<name>_max`` (max over time of |mean| + 3σ) for PEM, of max |y| over time for a
deterministic run; the tornado figure shows the relative change of each maximum against
the baseline, the widest bar on top.

    python studies/parameters.py            small default (seconds)
    python studies/parameters.py --full     default case, PEM (nine runs)
    python studies/parameters.py --full --group "fastener stiffness"   the baseline and
                                            one group's two runs (``--group`` repeatable)

Small default: one 10 m span on slab track (2.5 m fasteners), one trailer, deterministic,
40 ms.  ``--full``: the default case by PEM (about 30 min per run on the project's machine
today: 29 min 53 s for the baseline, docs/performance.md).  A loop of runs, not
``modaltsb.sweep``: a sweep is the outer product of single keys' values, while each point
here scales a group of keys together (the car suspension through new vehicle tables).
With ``--full`` the summary of every run (its ``<name>_max``, about 42 kB:
:func:`summary`) is saved in ``docs/results/parameters/runs/``, which is committed, and
read back when the study runs again with the same package code and summary function
(``_study.run``), so a stopped study resumes where it stopped, in a later session too.
"""

from __future__ import annotations

import dataclasses

import _study
import numpy as np
import xarray as xr

from modaltsb.convergence import ROUNDOFF_FLOOR, STANDARD_RESPONSES
from modaltsb.vehicle.train import vehicle_spec

#: Small default: 40 ms of one trailer on the one-span case (2.5 m fasteners), deterministic.
SMALL = {**_study.SMALL, "analysis.duration": 0.04, "track.fastener_spacing": 2.5}

#: Parameter group → the case keys scaled together.
GROUPS = {
    "fastener stiffness": ("track.fastener_stiffness_z", "track.fastener_stiffness_y",
                           "track.fastener_stiffness_roll"),
    "CA mortar stiffness": ("track.cam_stiffness_z", "track.cam_stiffness_y"),
    "bearing stiffness": ("bridge.bearing_stiffness_z", "bridge.bearing_stiffness_y"),
    "car suspension": ("k_px", "k_py", "k_pz", "k_sx", "k_sy", "k_sz"),
}

#: The saved summaries of the ``--full`` runs (:func:`summary`; committed, unlike the
#: whole runs of ``_study.SAVED``).
SAVED = _study.RESULTS / "parameters" / "runs"

#: Responses drawn in the tornado figure (where present).
FIGURE_RESPONSES = ("girder_acc_z", "rail_disp_z", "wheel_force_z", "carbody_acc_z")


def scaled(case, group: str, factor: float):
    """The case with one parameter group scaled.

    Parameters
    ----------
    case : modaltsb.Case
        The baseline.
    group : str
        A key of :data:`GROUPS`.
    factor : float
        Scale factor [1].

    Returns
    -------
    modaltsb.Case
    """
    if group != "car suspension":
        return case.replace({k: factor * _value(case, k) for k in GROUPS[group]})
    over, cars = {}, []
    for name in case.train.cars:
        kind, params, clearance = vehicle_spec(case, name)
        if kind != "car23":
            cars.append(name)
            continue
        new = f"{name}_k{round(100 * factor)}"
        fields = {k: v for k, v in dataclasses.asdict(params).items() if k != "name"}
        fields.update({k: factor * fields[k] for k in GROUPS[group]})
        over.update({f"vehicles.{new}.{k}": v for k, v in fields.items()})
        over[f"vehicles.{new}.kind"] = "car23"
        over[f"vehicles.{new}.flange_clearance"] = clearance
        cars.append(new)
    over["train.cars"] = cars
    return case.replace(over)


def _value(case, dotted: str) -> float:
    table, key = dotted.split(".")
    return getattr(getattr(case, table), key)


def summary(ds: xr.Dataset) -> xr.Dataset:
    """The part of a result the study needs: ``<name>_max`` of every standard response.

    For a random run that is its ``<name>_max`` (max over time of |mean| + kσ); for a
    deterministic run, max over time of |y|.  Each keeps the response's units; the global
    attributes (the case, the method, the history) are kept too.  A full run of the
    default PEM is about 80 MB; this summary is a few kB, small enough to commit, so the
    nine half-hour runs of ``--full`` can be made over several sessions.

    Parameters
    ----------
    ds : xarray.Dataset
        A result of ``modaltsb.run``.

    Returns
    -------
    xarray.Dataset
    """
    out = xr.Dataset(attrs=dict(ds.attrs))
    for r in STANDARD_RESPONSES:
        if r not in ds:
            continue
        name = f"{r}_max"
        m = ds[name] if name in ds else abs(ds[r]).max("time")
        attrs = {"units": ds[r].attrs.get("units", ""),
                 "long_name": m.attrs.get("long_name", f"max over time of |{r}|"),
                 "cell_methods": "time: maximum"}
        if "k" in m.attrs:
            attrs["k"] = m.attrs["k"]
        out[name] = (m.dims, np.asarray(m.values, float), attrs)
    return out


def maxima(ds: xr.Dataset) -> dict:
    """The maximum of every standard response of a result (see the module docstring).

    Parameters
    ----------
    ds : xarray.Dataset
        A result of ``modaltsb.run``, or its :func:`summary`.

    Returns
    -------
    dict
        Response → maximum [unit of the response]; responses below the round-off floor
        (zero by symmetry) left out.
    """
    part = summary(ds) if any(r in ds for r in STANDARD_RESPONSES) else ds
    out = {}
    for r in STANDARD_RESPONSES:
        if f"{r}_max" in part:
            v = float(part[f"{r}_max"].max())
            if v > ROUNDOFF_FLOOR.get(part[f"{r}_max"].attrs.get("units", ""), 0.0):
                out[r] = v
    return out


def main(full: bool = False, outdir=None, overrides=None, factors=(0.5, 1.5),
         groups=None, saved=None) -> xr.Dataset:
    """Baseline and each group scaled by each factor; table, tornado figure, dataset.

    Parameters
    ----------
    full : bool
        The default case by PEM instead of the small default.
    outdir : path-like, optional
        Output folder (default ``docs/results/parameters``).
    overrides : dict or list of str, optional
        Case keys applied last (dotted keys, or ``KEY=VALUE`` strings as ``--set``).
    factors : sequence of float
        Scale factors [1] (default 0.5 and 1.5: ±50 %).
    groups : sequence of str, optional
        Keys of :data:`GROUPS` (default all).
    saved : path-like, optional
        Folder of saved run summaries to write and read back (``_study.run`` with
        :func:`summary`; default :data:`SAVED` for ``full``, none for the small default).

    Returns
    -------
    xarray.Dataset
        ``maximum`` (response, group, factor) and ``baseline`` (response) [unit of the
        response], ``change`` (response, group, factor) [1] relative to the baseline.
    """
    groups = list(groups or GROUPS)
    base = _study.load(full, SMALL, _study.PAPER_PEM, overrides)
    out = _study.folder("parameters", outdir)
    cache = _study.CACHE
    saved = _study.saved_folder(full, saved, SAVED)
    ref = _study.run(base, cache, saved, keep=summary)
    made = [("baseline", ref)]
    m0 = maxima(ref.result)
    names = list(m0)
    mx = np.full((len(names), len(groups), len(factors)), np.nan)
    warns = set(ref.warnings)
    for g, group in enumerate(groups):
        for f, factor in enumerate(factors):
            r = _study.run(scaled(base, group, factor), cache, saved, keep=summary)
            made.append((f"{group} × {factor:g}", r))
            warns |= set(r.warnings)
            m = maxima(r.result)
            mx[:, g, f] = [m.get(n, np.nan) for n in names]
    b = np.array([m0[n] for n in names])
    ds = xr.Dataset(
        {"maximum": (("response", "group", "factor"), mx,
                     {"long_name": "maximum of the response (unit of the response)"}),
         "baseline": ("response", b, {"long_name": "maximum at the default values"}),
         "change": (("response", "group", "factor"), mx / b[:, None, None] - 1.0,
                    {"units": "1", "long_name": "relative change of the maximum"})},
        coords={"response": ("response", np.array(names, dtype=object)),
                "group": ("group", np.array(groups, dtype=object)),
                "factor": ("factor", np.asarray(factors, float),
                           {"units": "1", "long_name": "scale factor of the group"}),
                "units": ("response", np.array([ref.result[f"{n}_max"].attrs["units"]
                                                for n in names], dtype=object))})
    ds.attrs["read_back"] = _study.read_back(made)
    k = ref.result.attrs.get("k", 3.0)
    ds.attrs["statistic"] = ("max over time and elements of |y|"
                             if ref.result.attrs.get("method") == "deterministic" else
                             f"largest over the elements of <name>_max (|mean| + {k:g} sigma)")
    files = [_study.write_dataset(ds, out / "parameters.nc", base)]
    if _study.plots_module() is not None:
        files.append(_tornado(out, ds, full))
    cmd = _study.command("parameters", full, overrides) + "".join(
        f' --group "{g}"' for g in groups if groups != list(GROUPS))
    files.append(_readme(out, ds, full, sorted(warns), cmd))
    _study.done(out, files)
    return ds


def _tornado(out, ds, full):
    names = [r for r in FIGURE_RESPONSES if r in ds.response.values] or \
        list(ds.response.values[:4])
    fig = _study.figure((10.0, 2.2 + 1.6 * ((len(names) + 1) // 2)))
    axes = np.atleast_1d(fig.subplots((len(names) + 1) // 2, 2, squeeze=False).ravel())
    for ax in axes[len(names):]:
        ax.set_visible(False)
    lo, hi = ds.factor.values.argmin(), ds.factor.values.argmax()
    for ax, r in zip(axes, names):
        c = 100 * ds.change.sel(response=r)
        span = np.abs(c.isel(factor=hi) - c.isel(factor=lo)).values
        order = np.argsort(span)
        y = np.arange(len(order))
        ax.barh(y, c.isel(factor=lo).values[order], color="C0",
                label=f"× {float(ds.factor[lo]):g}")
        ax.barh(y, c.isel(factor=hi).values[order], color="C3", alpha=0.8,
                label=f"× {float(ds.factor[hi]):g}")
        ax.set_yticks(y, [str(ds.group.values[i]) for i in order], fontsize=8)
        ax.axvline(0, color="k", lw=0.8)
        ax.set_title(f"{r} (baseline {float(ds.baseline.sel(response=r)):.3g} "
                     f"{ds.units.sel(response=r).item()})", fontsize=9, loc="left")
        ax.set_xlabel("change of the maximum [%]", fontsize=8)
        ax.grid(True, axis="x", lw=0.3, alpha=0.5)
    axes[0].legend(fontsize=7, frameon=False)
    fig.suptitle("Sensitivity of the maxima to ±50 % of each parameter group", fontsize=11)
    return _study.save(fig, out / "tornado.png", full)


def _readme(out, ds, full, warns, cmd):
    heads = ["response", "baseline"] + [f"{g}: × {f:g}" for g in ds.group.values
                                        for f in ds.factor.values]
    rows = [[f"{r} [{ds.units.sel(response=r).item()}]", float(ds.baseline.sel(response=r))]
            + [f"{100 * float(ds.change.sel(response=r, group=g, factor=f)):+.3g} %"
               for g in ds.group.values for f in ds.factor.values]
            for r in ds.response.values]
    missing = [g for g in GROUPS if g not in ds.group.values]
    subset = (f"Only the groups in the table were run; not run: {', '.join(missing)}.\n\n"
              if missing else "")
    sections = [
        ("Change of the maxima", subset + f"Statistic: {ds.attrs['statistic']}.\n\n"
         + _study.md_table(heads, rows)),
        ("Figure", "![tornado](tornado.png)"),
        ("Warnings", "\n".join(f"- {w}" for w in warns) or "None.")]
    if ds.attrs["read_back"] != "none":
        sections.append(("Saved runs", "Read back from saved runs (their wall time is the "
                         f"one they were made with): {ds.attrs['read_back']}."))
    return _study.write_readme(
        out, "Parameter sensitivity", __doc__.split("\n\n")[0].replace("\n", " "), full,
        sections, cmd)


if __name__ == "__main__":
    cli = _study.parser(__doc__)
    cli.add_argument("--group", dest="groups", action="append", choices=list(GROUPS),
                     help="a parameter group to scale (repeatable; default all four)")
    args = cli.parse_args()
    main(full=args.full, outdir=args.outdir, overrides=args.overrides, groups=args.groups)
