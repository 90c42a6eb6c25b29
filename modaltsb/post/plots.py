"""Figures of result datasets: envelopes, σ(t), evolutionary PSD maps, PEM against Monte
Carlo, sweeps and convergence curves (``modaltsb plot``, ``docs/figures.md``).

Every figure names what it shows and where in its title (response, element such as
"span 5" or "wheelset 3 left", the case title, the method and the speed from the dataset's
attributes) and labels its axes with the variables' ``long_name`` and ``units``.  Lines of
several elements are labelled where they are drawn, not in a legend.

matplotlib is an optional extra (``pip install modaltsb[plot]``), imported only when a
figure is drawn.  Figures are built on :class:`matplotlib.figure.Figure` directly, without
pyplot, so no display and no backend switch is needed (PNG through the Agg canvas).

The evolutionary PSD of a random result is one-sided in wavenumber, σ² = Σ_k S(Ω_k) ΔΩ_k
[unit² m rad-1]; at speed v it is drawn per temporal frequency f = vΩ/(2π) [Hz] as
S_f = S · 2π/v [unit² Hz-1], so that σ² = Σ_k S_f(f_k) Δf_k still holds.
"""

from __future__ import annotations

import math
import re
import textwrap
from pathlib import Path

import numpy as np
import xarray as xr

__all__ = ["KINDS", "plot", "figure"]

#: Figure kinds, in the order :func:`plot` draws them.
KINDS = ("envelope", "std", "epsd", "compare", "sweep", "convergence")

#: Standard responses, in the order of ``docs/results.md`` (the order figures are drawn).
RESPONSES = ("carbody_acc_z", "carbody_acc_y", "wheel_force_z", "wheel_force_y",
             "girder_disp_z", "girder_disp_y", "girder_acc_z", "girder_acc_y", "rail_disp_z",
             "rail_disp_y", "slab_disp_z", "pier_disp_y", "derailment_coefficient",
             "offload_factor", "wheel_rail_offset_y")

#: Dimensions that number the elements of a response (structure, train, rail side).
ELEMENT_DIMS = ("span", "pier", "car", "wheelset", "side")

#: Dimensions that are neither elements nor swept values.
_NOT_SWEPT = ELEMENT_DIMS + ("time", "step", "psd_time", "wavenumber", "component",
                             "sample", "truncation")

#: Statistics of a sweep result: suffix → what the value is.
SWEEP_STATISTICS = {
    "_max": "max over time of |mean| + kσ",
    "_peak": "expected maximum of |y|",
    "_mean_max": "max over time of |mean|",
    "_std_max": "max over time of σ",
}

#: Errors of a convergence result: suffix → what the value is (relative, 1).
CONVERGENCE_ERRORS = {
    "_err_mean_max": "mean: largest relative error",
    "_err_std_max": "σ: largest relative error",
    "_err_mean_rms": "mean: RMS relative error",
    "_err_std_rms": "σ: RMS relative error",
}

#: Resolution of the PNG files [dots per inch].
DPI = 110

#: Font size of the direct line labels [pt].
_LABEL_PT = 8.0

#: Elements drawn as separate labelled lines; more are drawn as a map over time.
_MAX_LINES = 10

#: Dynamic range of the PSD colour scale (largest / smallest value shown).
_PSD_RANGE = 1e5

_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")
_UNIT_TOKEN = re.compile(r"([A-Za-z]+)(-?\d+)?")


# --------------------------------------------------------------------------- public API


def plot(ds, responses=None, outdir=".", other=None, kinds=None) -> list[Path]:
    """Write the figures of a result as PNG files.

    One file per kind, response and (where the kind shows one element) element, named
    ``<kind>_<response>[_<element>].png`` (``docs/figures.md``): ``envelope`` and ``epsd``
    show the governing element (largest ``<name>_max``, else max over time of |y|) and
    ``compare`` the governing element of ``ds``; ``std`` shows every element; ``sweep``
    the largest over the elements; ``convergence`` is one file, ``convergence.png``, with
    every response.  Element tags: ``span5``, ``pier2``, ``car1``, ``wheelset3-left``.

    Parameters
    ----------
    ds : xarray.Dataset or path-like
        A result (``modaltsb.run``, a sweep or a convergence dataset), or its netCDF file.
    responses : list of str, optional
        Standard response names (``docs/results.md``); default: every standard response the
        dataset holds.
    outdir : path-like
        Folder of the PNG files (created if missing).
    other : xarray.Dataset or path-like, optional
        A second result of the same case (e.g. Monte Carlo beside PEM) for ``compare``.
    kinds : list of str, optional
        A subset of :data:`KINDS`; default: every kind that applies to the dataset
        (``compare`` only with ``other``).

    Returns
    -------
    list of pathlib.Path
        The files written, in the order of :data:`KINDS` and of ``responses``.

    Raises
    ------
    ImportError
        matplotlib is not installed (the message names ``pip install modaltsb[plot]``).
    ValueError
        An unknown kind or response, a response the dataset lacks, or a requested kind
        that applies to none of the responses (the message says what it needs).
    """
    _matplotlib()
    ds, other = _as_dataset(ds), None if other is None else _as_dataset(other)
    names = _check_responses(ds, responses)
    if kinds is None:
        wanted = [k for k in KINDS if k != "compare" or other is not None]
    else:
        wanted = _check_kinds(kinds)
    jobs = []
    for kind in wanted:
        some = _jobs(ds, kind, names, other)
        if not some and kinds is not None:
            raise ValueError(f"kind {kind!r}: {_NEEDS[kind]}; it applies to none of "
                             f"{', '.join(names)}")
        jobs += [(kind, *job) for job in some]
    if not jobs:
        raise ValueError(f"no figure kind applies to {', '.join(names)} "
                         f"({', '.join(wanted)})")
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    paths = []
    for kind, response, sel, stem in jobs:
        fig = _draw(ds, kind, response, other, sel)
        path = outdir / f"{stem}.png"
        fig.savefig(path, dpi=DPI)
        paths.append(path)
    return paths


def figure(ds, kind, response=None, other=None, **sel):
    """One figure of a result.

    Parameters
    ----------
    ds : xarray.Dataset or path-like
        A result (``modaltsb.run``, a sweep or a convergence dataset), or its netCDF file.
    kind : str
        One of :data:`KINDS`.
    response : str, optional
        Standard response name; default: the first standard response the kind applies to
        (for ``convergence``: every response, one line each).
    other : xarray.Dataset or path-like, optional
        The second result of ``compare`` (required there).
    **sel
        Coordinate labels that pick elements or swept values, e.g. ``span=5`` or
        ``wheelset=3, side="left"``; a list of labels keeps several (``std``: the lines
        drawn; ``sweep``: the elements maximised over).  Element dims left free are chosen
        as in :func:`plot` (the governing element).

    Returns
    -------
    matplotlib.figure.Figure
        The figure (no pyplot state; save it with ``fig.savefig(path)``).

    Raises
    ------
    ImportError
        matplotlib is not installed.
    TypeError
        A keyword in ``sel`` that is not a dim of the response.
    ValueError
        An unknown kind or response, a kind that does not apply to the response (the
        message says what it needs), or a label not in its coordinate.
    """
    _matplotlib()
    ds, other = _as_dataset(ds), None if other is None else _as_dataset(other)
    (kind,) = _check_kinds([kind])
    if response is None:
        if kind == "convergence":
            if not _applies(ds, kind, None, other):
                raise ValueError(f"kind 'convergence': {_NEEDS[kind]}")
        else:
            names = [n for n in _present(ds) if _applies(ds, kind, n, other)]
            if not names:
                raise ValueError(f"kind {kind!r}: {_NEEDS[kind]}")
            response = names[0]
    else:
        (response,) = _check_responses(ds, [response])
        if not _applies(ds, kind, response, other):
            raise ValueError(f"kind {kind!r} does not apply to {response!r}: {_NEEDS[kind]}")
    return _draw(ds, kind, response, other, sel)


# --------------------------------------------------------------------------- checks


#: What each kind needs, for the error messages.
_NEEDS = {
    "envelope": "needs a response with a time dim",
    "std": "needs <name>_std with a time dim (PEM or Monte Carlo results)",
    "epsd": "needs <name>_psd (a PEM result with output.psd naming the response)",
    "compare": "needs a second result (other=..., --compare OTHER.nc) holding the response "
               "with a time dim, beside the first",
    "sweep": "needs <name>_max, _peak, _mean_max or _std_max along a swept dim "
             "(a sweep result)",
    "convergence": "needs a truncation dim and <name>_err_mean_max, _err_std_max, "
                   "_err_mean_rms or _err_std_rms (a convergence result)",
}


def _matplotlib():
    """Import matplotlib, or fail with the extra to install."""
    try:
        import matplotlib  # noqa: F401
        import matplotlib.figure  # noqa: F401
    except ImportError as err:
        raise ModuleNotFoundError("figures need matplotlib, an optional extra: "
                                  "pip install modaltsb[plot]", name="matplotlib") from err


def _as_dataset(ds) -> xr.Dataset:
    """A dataset, or the result file it names."""
    if isinstance(ds, xr.Dataset):
        return ds
    if isinstance(ds, (str, Path)):
        from modaltsb.results import open_result
        return open_result(ds)
    raise TypeError(f"expected an xarray.Dataset or a result file, got {type(ds).__name__}")


def _check_kinds(kinds) -> list[str]:
    """Kinds as a list, refusing unknown ones."""
    if isinstance(kinds, str):
        kinds = [kinds]
    out = list(kinds)
    bad = [k for k in out if k not in KINDS]
    if bad:
        raise ValueError(f"unknown figure kind {bad[0]!r}; allowed: {', '.join(KINDS)}")
    return out


def _forms(ds: xr.Dataset, name: str) -> list[str]:
    """Variables of ``ds`` that belong to the response ``name``."""
    suffixes = ("", "_std", "_psd", *SWEEP_STATISTICS, *CONVERGENCE_ERRORS)
    return [name + s for s in suffixes if name + s in ds.data_vars]


def _finite(da: xr.DataArray) -> bool:
    """Whether the variable holds at least one finite number."""
    return bool(np.isfinite(np.asarray(da.values, dtype=float)).any())


def _present(ds: xr.Dataset) -> list[str]:
    """Standard responses of ``ds`` with at least one finite value."""
    return [n for n in RESPONSES if any(_finite(ds[v]) for v in _forms(ds, n))]


def _check_responses(ds: xr.Dataset, responses) -> list[str]:
    """Responses to draw: the given ones (checked) or every one present."""
    present = _present(ds)
    if responses is None:
        if not present:
            raise ValueError("the dataset holds none of the standard responses "
                             "(docs/results.md)")
        return present
    if isinstance(responses, str):
        responses = [responses]
    out = []
    for n in responses:
        if not _forms(ds, n):
            raise ValueError(f"response {n!r} is not in the dataset; present: "
                             f"{', '.join(present) or 'none'}")
        out.append(n)
    return out


def _has_time(ds: xr.Dataset, var: str) -> bool:
    """Whether ``var`` is a time history of elements (no swept or other dims)."""
    if var not in ds.data_vars or "time" not in ds[var].dims:
        return False
    return all(d == "time" or d in ELEMENT_DIMS for d in ds[var].dims) and _finite(ds[var])


def _sweep_dims(da: xr.DataArray) -> list[str]:
    """Swept dims of a sweep variable: its dims that are neither elements nor time."""
    return [d for d in da.dims if d not in _NOT_SWEPT]


def _sweep_vars(ds: xr.Dataset, name: str) -> list[str]:
    return [name + s for s in SWEEP_STATISTICS
            if name + s in ds.data_vars and _sweep_dims(ds[name + s])]


def _convergence_vars(ds: xr.Dataset, name: str) -> list[str]:
    if "truncation" not in ds.dims:
        return []
    return [name + s for s in CONVERGENCE_ERRORS
            if name + s in ds.data_vars and "truncation" in ds[name + s].dims]


def _applies(ds, kind, name, other) -> bool:
    """Whether ``kind`` can be drawn for response ``name`` (None: any response)."""
    if kind == "convergence":
        names = _present(ds) if name is None else [name]
        return any(_convergence_vars(ds, n) for n in names)
    if kind == "envelope":
        return _has_time(ds, name)
    if kind == "std":
        return _has_time(ds, f"{name}_std")
    if kind == "epsd":
        psd = ds.get(f"{name}_psd")
        return (psd is not None and {"wavenumber", "psd_time"} <= set(psd.dims)
                and all(d in ELEMENT_DIMS + ("wavenumber", "psd_time") for d in psd.dims)
                and _finite(psd))
    if kind == "compare":
        return other is not None and _has_time(ds, name) and _has_time(other, name)
    return bool(_sweep_vars(ds, name))


def _jobs(ds, kind, names, other) -> list[tuple]:
    """(response, selection, file stem) of every figure of ``kind``."""
    if kind == "convergence":
        with_errors = [n for n in names if _convergence_vars(ds, n)]
        return [(with_errors, {}, "convergence")] if with_errors else []
    out = []
    for n in names:
        if not _applies(ds, kind, n, other):
            continue
        if kind in ("envelope", "epsd", "compare"):
            el = _governing(ds, n, {})
            out.append((n, el, f"{kind}_{n}" + (f"_{_element_tag(el)}" if el else "")))
        else:
            out.append((n, {}, f"{kind}_{n}"))
    return out


# --------------------------------------------------------------------------- elements


def _select(da: xr.DataArray, sel: dict, name: str) -> xr.DataArray:
    """``da.sel`` on the keys of ``sel`` that are dims of ``da``, with clear errors."""
    picked = {}
    for key, value in sel.items():
        if key not in da.dims:
            continue
        labels = list(np.atleast_1d(value))
        have = list(da[key].values) if key in da.coords else list(range(da.sizes[key]))
        missing = [_label(v) for v in labels if v not in have]
        if missing:
            raise ValueError(f"{key} = {missing[0]!r} is not an element of {name}; "
                             f"available: {', '.join(str(h) for h in have)}")
        picked[key] = value
    return da.sel(picked) if picked else da


def _check_sel(ds, name, sel) -> None:
    """Refuse selection keys that are neither element nor swept dims of the response."""
    dims = set()
    for v in _forms(ds, name):
        dims.update(ds[v].dims)
    ok = [d for d in dims if d in ELEMENT_DIMS or d not in _NOT_SWEPT]
    bad = [k for k in sel if k not in ok]
    if bad:
        raise TypeError(f"{bad[0]!r} is not a dim of {name}; it has "
                        f"{', '.join(sorted(ok)) or 'none'}")


def _k(ds: xr.Dataset, name: str) -> float:
    """The factor k of mean ± kσ: the ``k`` of ``<name>_max`` or of the dataset (else 3)."""
    var = ds.get(f"{name}_max")
    if var is not None and "k" in var.attrs:
        return float(var.attrs["k"])
    return float(ds.attrs.get("k", 3.0))


def _score(ds: xr.Dataset, name: str) -> xr.DataArray:
    """Per element, the value that makes it govern: ``<name>_max``, else max_t |mean| + kσ,
    else max_t |y|."""
    mx = ds.get(f"{name}_max")
    if mx is not None and all(d in ELEMENT_DIMS for d in mx.dims):
        return mx
    y = abs(ds[name])
    if f"{name}_std" in ds.data_vars:
        y = y + _k(ds, name) * ds[f"{name}_std"]
    return y.max("time")


def _governing(ds: xr.Dataset, name: str, sel: dict) -> dict:
    """Element labels of the governing element, within the labels fixed by ``sel``."""
    score = _select(_score(ds, name), sel, name)
    dims = [d for d in score.dims if d in ELEMENT_DIMS]
    if not dims:
        return {d: sel[d] for d in sel if d in ELEMENT_DIMS and np.ndim(sel[d]) == 0}
    vals = np.nan_to_num(np.asarray(score.transpose(*dims).values, dtype=float), nan=-np.inf)
    idx = np.unravel_index(int(np.argmax(vals)), vals.shape)
    out = {d: sel[d] for d in sel if d in ELEMENT_DIMS and np.ndim(sel[d]) == 0}
    for d, i in zip(dims, idx):
        out[d] = _label(score[d].values[i])
    return out


def _label(v):
    """A coordinate label as a plain Python value."""
    return v.item() if isinstance(v, np.generic) else v


def _element_text(ds: xr.Dataset, el: dict) -> str:
    """E.g. ``span 5``, ``wheelset 3 left (car 1, axle 3)``, ``car 2 (motor)``."""
    parts = []
    for d in ELEMENT_DIMS:
        if d not in el or d == "side":
            continue
        v = el[d]
        text = f"{d} {v}"
        if d == "car" and "car_name" in ds.coords:
            text += f" ({ds.car_name.sel(car=v).item()})"
        if d == "wheelset":
            if "side" in el:
                text += f" {el['side']}"
            if "wheelset_car" in ds.coords:
                extra = f"car {ds.wheelset_car.sel(wheelset=v).item()}"
                if "wheelset_in_car" in ds.coords:
                    extra += f", axle {ds.wheelset_in_car.sel(wheelset=v).item()}"
                text += f" ({extra})"
        parts.append(text)
    if "side" in el and "wheelset" not in el:
        parts.append(f"{el['side']} rail")
    return ", ".join(parts)


def _element_tag(el: dict) -> str:
    """File-name tag of an element: ``span5``, ``wheelset3-left``, ``span1-right``."""
    return "-".join(str(el[d]) if d == "side" else f"{d}{el[d]}"
                    for d in ELEMENT_DIMS if d in el)


# --------------------------------------------------------------------------- text


def _units(da: xr.DataArray) -> str:
    """The ``units`` attr with superscript exponents (``m s-2`` → ``m s⁻²``); ``-`` for 1."""
    u = str(da.attrs.get("units", "")).strip()
    if u in ("", "1"):
        return "-"
    out = []
    for tok in u.split():
        m = _UNIT_TOKEN.fullmatch(tok)
        out.append(m.group(1) + m.group(2).translate(_SUPERSCRIPT) if m and m.group(2)
                   else tok)
    return " ".join(out)


#: Display units for large forces and small displacements: SI unit → (factor, unit, test);
#: values v [SI] are drawn as v / factor when test(max |v|) holds.
_DISPLAY = {"N": (1e3, "kN", lambda a: a >= 1e3), "m": (1e-3, "mm", lambda a: a < 1.0)}


def _display(da: xr.DataArray, *values) -> tuple[float, str]:
    """Factor and pretty unit to draw ``values`` of ``da`` in (kN for forces of kN and more,
    mm for displacements below 1 m, else the variable's own unit with factor 1)."""
    u = str(da.attrs.get("units", "")).strip()
    if u in _DISPLAY:
        a = [np.abs(np.asarray(v, dtype=float)) for v in values]
        top = max((float(np.nanmax(x)) for x in a if np.isfinite(x).any()), default=0.0)
        factor, unit, test = _DISPLAY[u]
        if test(top):
            return factor, unit
    return 1.0, _units(da)


def _squared_units(da: xr.DataArray, per: str) -> str:
    """Units of the square of ``da`` times ``per`` (pretty), e.g. ``N² Hz⁻¹``."""
    from modaltsb.solvers.random_common import squared_unit
    base = str(da.attrs.get("units", "1")).strip() or "1"
    return _units(xr.DataArray(0, attrs={"units": squared_unit(base, per)}))


def _long_name(ds: xr.Dataset, name: str) -> str:
    """Long name of a response (from the variable, else from the standard table)."""
    if name in ds.data_vars and "long_name" in ds[name].attrs:
        return str(ds[name].attrs["long_name"])
    from modaltsb.solvers.deterministic import RESPONSE_ATTRS
    return RESPONSE_ATTRS.get(name, (None, name.replace("_", " ")))[1]


def _axis_label(text: str, units: str, width: int = 45) -> str:
    """``text [units]``, wrapped to ``width`` characters."""
    return "\n".join(textwrap.wrap(f"{text} [{units}]", width))


def _cap(text: str) -> str:
    return text[:1].upper() + text[1:]


def _method_text(ds: xr.Dataset) -> str:
    """``PEM``, ``Monte Carlo, N = 200``, ``deterministic`` (or the raw attr)."""
    method = str(ds.attrs.get("method", "")).strip()
    if method == "pem":
        return "PEM"
    if method == "monte_carlo":
        n = ds.attrs.get("n_samples")
        if n is None:
            return "Monte Carlo"
        return f"Monte Carlo, N = {int(n) - int(ds.attrs.get('n_failed', 0))}"
    return method.replace("_", " ")


def _case_text(ds: xr.Dataset) -> str:
    """Second title line: case title, method, speed [km/h]."""
    parts = [str(ds.attrs["title"])] if ds.attrs.get("title") else []
    method = _method_text(ds)
    if method:
        parts.append(method)
    if "speed" in ds.attrs:
        parts.append(f"{float(ds.attrs['speed']) * 3.6:.0f} km/h")
    return "\n".join(textwrap.wrap(" · ".join(parts), 110))


def _title(fig, ds: xr.Dataset, what: str) -> None:
    """Figure title: what and where, then the case."""
    case = _case_text(ds)
    fig.suptitle(what + (f"\n{case}" if case else ""), fontsize=11)


def _fmt(value: float, units: str) -> str:
    return f"{value:.4g}" + ("" if units == "-" else f" {units}")


def _seconds(coord: xr.DataArray) -> np.ndarray:
    """Time coordinate as seconds from the start of the run (floats, timedeltas or dates)."""
    v = np.asarray(coord.values)
    if np.issubdtype(v.dtype, np.timedelta64):
        return v / np.timedelta64(1, "s")
    if np.issubdtype(v.dtype, np.datetime64):
        return (v - v[0]) / np.timedelta64(1, "s")
    return v.astype(float)


def _time_label(ds: xr.Dataset, dim: str = "time") -> str:
    long = ds[dim].attrs.get("long_name", "time since the start of the record")
    return _axis_label(str(long), "s", 80)


# --------------------------------------------------------------------------- drawing


def _new_figure(size=(10.0, 5.6), **kw):
    from matplotlib.figure import Figure
    return Figure(figsize=size, layout="constrained", **kw)


def _draw(ds, kind, name, other, sel):
    """Dispatch to the drawing function of ``kind``."""
    if kind == "convergence":
        return _draw_convergence(ds, name, sel)
    _check_sel(ds, name, sel)
    if kind == "envelope":
        return _draw_envelope(ds, name, sel)
    if kind == "std":
        return _draw_std(ds, name, sel)
    if kind == "epsd":
        return _draw_epsd(ds, name, sel)
    if kind == "compare":
        return _draw_compare(ds, other, name, sel)
    return _draw_sweep(ds, name, sel)


def _direct_labels(ax, items, at_end: bool = False) -> None:
    """Label lines where they are drawn, nudging labels apart so that none overlap.

    ``items``: (x, y, text, colour) in data coordinates.  ``at_end``: labels to the right
    of the axes at the height of (x, y) (the last point of a line), with a leader line;
    else just above (x, y) (the peak of a line), raised where labels would overlap.  Call
    it once the axes' limits are final (after every panel sharing them is drawn)."""
    pts = [(x, y, text, colour) for x, y, text, colour in items
           if np.isfinite(x) and np.isfinite(y)]
    if not pts:
        return
    ax.autoscale_view()
    to_axes = ax.transScale + ax.transLimits
    fig = ax.figure
    pos = ax.get_position()
    w_in, h_in = pos.width * fig.get_figwidth(), pos.height * fig.get_figheight()
    step = 1.3 * _LABEL_PT / 72.0 / h_in          # one label height [axes fraction]
    placed = []
    located = [(*to_axes.transform((x, y))[::-1], x, y, text, colour)
               for x, y, text, colour in pts]
    for ya, xa, x, y, text, colour in sorted(located):
        width = 0.6 * _LABEL_PT * len(text) / 72.0 / w_in
        tx, ty = (1.02, ya) if at_end else (xa, ya + 0.3 * step)
        for _ in range(len(placed) + 1):        # each pass clears one more label at most
            hits = [py for px, py, pw in placed
                    if (at_end or abs(tx - px) < 0.5 * (width + pw)) and abs(ty - py) < step]
            if not hits:
                break
            ty = max(hits) + step
        placed.append((tx, ty, width))
        if at_end:
            ax.annotate(text, xy=(x, y), xytext=(tx, ty), textcoords="axes fraction",
                        fontsize=_LABEL_PT, color=colour, ha="left", va="center",
                        annotation_clip=False,
                        arrowprops=dict(arrowstyle="-", lw=0.5, color=colour))
        else:
            raised = ty - ya > 0.31 * step
            ax.annotate(text, xy=(x, y), xytext=(0.0, (ty - ya) * h_in * 72.0),
                        textcoords="offset points", fontsize=_LABEL_PT, color=colour,
                        ha="center", va="bottom", annotation_clip=False,
                        arrowprops=dict(arrowstyle="-", lw=0.5, color=colour)
                        if raised else None)


def _draw_envelope(ds, name, sel):
    """Mean ± kσ in time (random results) or the time history (deterministic)."""
    el = _governing(ds, name, sel)
    y = _select(ds[name], el, name).values
    t = _seconds(ds.time)
    long = _long_name(ds, name)
    fig = _new_figure()
    ax = fig.add_subplot()
    std_name = f"{name}_std"
    mc = ds.attrs.get("method") == "monte_carlo"
    if _has_time(ds, std_name):
        k = _k(ds, name)
        s = _select(ds[std_name], el, name).values
        scale, units = _display(ds[name], np.abs(y) + k * s)
        m, s = y / scale, s / scale
        mean = "sample mean" if mc else "mean"
        sig = "sample σ" if mc else "σ"
        ax.fill_between(t, m - k * s, m + k * s, color="C0", alpha=0.25, lw=0,
                        label=f"{mean} ± {k:g} {sig}")
        ax.plot(t, m, color="C0", lw=1.2, label=mean)
        peak = ds.get(f"{name}_peak")
        if peak is not None and _finite(peak):
            p = float(_select(peak, el, name)) / scale
            i = int(np.nanargmax(np.abs(m) + k * s))
            sign = 1.0 if m[i] >= 0 else -1.0
            est = _cap(str(peak.attrs.get("estimator", "")))
            what = ("mean of the samples' max |y|" if mc else
                    f"expected max |y| ({est})" if est else "expected max |y|")
            ax.axhline(sign * p, color="C3", ls="--", lw=1.0,
                       label=f"{what} = {_fmt(p, units)}")
        ax.legend(loc="best", fontsize=9, frameon=False)
        what = f"{mean} ± {k:g} {sig}"
    else:
        scale, units = _display(ds[name], y)
        v = y / scale
        ax.plot(t, v, color="C0", lw=1.0)
        i = int(np.nanargmax(np.abs(v)))
        ax.plot(t[i], v[i], "o", color="C3", ms=4)
        right = t[i] > 0.5 * (t[0] + t[-1])
        ax.annotate(f"max |y| = {_fmt(abs(v[i]), units)} at t = {t[i]:.3f} s",
                    xy=(t[i], v[i]), xytext=(-6 if right else 6, 0),
                    textcoords="offset points", fontsize=9, color="C3", va="center",
                    ha="right" if right else "left")
        what = "time history"
    ax.set_xlabel(_time_label(ds))
    ax.set_ylabel(_axis_label(long, units))
    ax.grid(True, lw=0.3, alpha=0.6)
    where = _element_text(ds, el)
    _title(fig, ds, f"{_cap(long)}" + (f", {where}" if where else "") + f": {what}")
    return fig


def _line_dim(da: xr.DataArray) -> str | None:
    """The element dim drawn as separate lines (any element dim but side)."""
    dims = [d for d in da.dims if d in ELEMENT_DIMS and d != "side"]
    return dims[0] if dims else None


def _draw_std(ds, name, sel):
    """σ(t) of every element: one panel per rail side, labelled lines or a map."""
    da = _select(ds[f"{name}_std"], sel, name)
    for d in [d for d in da.dims if d != "time" and d not in ELEMENT_DIMS]:
        raise ValueError(f"{name}_std has the dim {d!r}: select one value ({d}=...)")
    t = _seconds(ds.time)
    scale, units = _display(da, da.values)
    da = da / scale
    long = _long_name(ds, name)
    sides = list(da.side.values) if "side" in da.dims else [None]
    line_dim = _line_dim(da)
    n_lines = da.sizes[line_dim] if line_dim else 1
    fig = _new_figure((10.0, 3.4 + 2.6 * len(sides)) if len(sides) > 1 else (10.0, 5.6))
    axes = fig.subplots(len(sides), 1, sharex=True, sharey=True, squeeze=False)[:, 0]
    mapped = n_lines > _MAX_LINES
    labels_of = []
    for ax, side in zip(axes, sides):
        part = da.sel(side=side) if side is not None else da
        if line_dim is None:
            ax.plot(t, part.values, color="C0", lw=1.0)
        elif mapped:
            top = float(np.nanmax(da.values)) if _finite(da) else 1.0
            mesh = _std_map(ax, part, line_dim, t, top if top > 0 else 1.0)
        else:
            items = []
            for j, lab in enumerate(part[line_dim].values):
                s = part.sel({line_dim: lab}).values
                colour = f"C{j % 10}"
                ax.plot(t, s, color=colour, lw=1.0)
                if np.isfinite(s).any():
                    i = int(np.nanargmax(s))
                    items.append((t[i], s[i], f"{line_dim} {_label(lab)}", colour))
            ax.set_ylim(bottom=0.0)
            labels_of.append((ax, items))
        if not mapped:
            ax.set_ylabel(_axis_label(f"σ of the {long}", units, 40))
        if side is not None:
            ax.set_title(f"{side} rail" if line_dim != "wheelset" else f"{side} wheel",
                         fontsize=10, loc="left")
        if not mapped:
            ax.grid(True, lw=0.3, alpha=0.6)
    axes[-1].set_xlabel(_time_label(ds))
    if mapped:              # one colour scale for every panel
        fig.colorbar(mesh, ax=list(axes), pad=0.01).set_label(f"σ [{units}]")
    for ax, items in labels_of:
        _direct_labels(ax, items)
    if line_dim is None:
        where = _element_text(ds, {d: _label(da[d].item()) for d in da.coords
                                   if d in ELEMENT_DIMS and da[d].ndim == 0})
    else:
        labels = da[line_dim].values
        where = (f"{line_dim}s {_label(labels[0])}–{_label(labels[-1])}" if len(labels) > 1
                 else f"{line_dim} {_label(labels[0])}")
    sig = "sample standard deviation" if ds.attrs.get("method") == "monte_carlo" else \
        "standard deviation"
    _title(fig, ds, f"{_cap(sig)} σ(t) of the {long}" + (f", {where}" if where else ""))
    return fig


def _std_map(ax, part, line_dim, t, vmax):
    """σ(t) of many elements as a colour map (elements × time) on [0, vmax]."""
    vals = part.transpose(line_dim, "time").values
    labels = part[line_dim].values
    rows = np.arange(len(labels) + 1) - 0.5
    mesh = ax.pcolormesh(_edges(t), rows, vals, shading="flat", cmap="viridis",
                         vmin=0.0, vmax=vmax)
    ax.set_ylabel(f"{line_dim} number")
    ticks = np.arange(0, len(labels), max(1, math.ceil(len(labels) / 12)))
    ax.set_yticks(ticks, [str(_label(labels[i])) for i in ticks])
    return mesh


def _edges(x: np.ndarray, widths: np.ndarray | None = None) -> np.ndarray:
    """Cell edges of midpoints ``x`` (with their ``widths`` when given)."""
    x = np.asarray(x, dtype=float)
    if widths is not None:
        return np.concatenate([x - 0.5 * widths, [x[-1] + 0.5 * widths[-1]]])
    if len(x) == 1:
        return np.array([x[0] - 0.5, x[0] + 0.5])
    mid = 0.5 * (x[1:] + x[:-1])
    return np.concatenate([[2 * x[0] - mid[0]], mid, [2 * x[-1] - mid[-1]]])


def _draw_epsd(ds, name, sel):
    """Evolutionary PSD of one element as a time × frequency map (log colour scale)."""
    from matplotlib.colors import LogNorm

    psd = ds[f"{name}_psd"]
    el = _governing(ds, name, sel)
    S = _select(psd, el, name).transpose("wavenumber", "psd_time").values
    Omega = np.asarray(ds.wavenumber.values, dtype=float)
    dOmega = ds["wavenumber_width"].values if "wavenumber_width" in ds.data_vars else None
    t = _seconds(ds.psd_time)
    v = float(ds.attrs["speed"]) if "speed" in ds.attrs else None
    long = _long_name(ds, name)
    base = ds[name] if name in ds.data_vars else psd
    if v:
        y_edges = _edges(Omega, dOmega) * v / (2 * math.pi)
        vals = S * 2 * math.pi / v
        y_label = "temporal frequency f = vΩ/(2π) [Hz]"
        c_units = _squared_units(base, "Hz-1")
    else:
        y_edges = _edges(Omega, dOmega)
        vals = S
        y_label = "wavenumber Ω [rad m⁻¹]"
        c_units = _squared_units(base, "m rad-1")
    top = float(np.nanmax(vals)) if np.isfinite(vals).any() else 1.0
    top = top if top > 0 else 1.0
    fig = _new_figure()
    ax = fig.add_subplot()
    from matplotlib import colormaps
    cmap = colormaps["magma"].with_extremes(bad=colormaps["magma"](0.0),
                                            under=colormaps["magma"](0.0))
    mesh = ax.pcolormesh(_edges(t), y_edges, np.ma.masked_less_equal(vals, 0.0),
                         shading="flat", cmap=cmap, norm=LogNorm(top / _PSD_RANGE, top))
    y_lo = max(y_edges[0], 1e-12 * y_edges[-1])
    if y_edges[-1] / y_lo > 10:
        ax.set_yscale("log")
        _plain_log(ax.yaxis)
    ax.set_ylim(y_lo, y_edges[-1])
    cb = fig.colorbar(mesh, ax=ax, pad=0.02)
    cb.set_label(f"one-sided PSD of the response [{c_units}]")
    if v:
        sec = ax.secondary_yaxis("right", functions=(_inverse(v), _inverse(v)))
        sec.set_ylabel("wavelength λ = v/f [m]")
        if ax.get_yscale() == "log":
            _plain_log(sec.yaxis)
    ax.set_xlabel(_time_label(ds, "psd_time"))
    ax.set_ylabel(y_label)
    where = _element_text(ds, el)
    _title(fig, ds, f"Evolutionary PSD of the {long}" + (f", {where}" if where else ""))
    return fig


def _inverse(v: float):
    """x ↦ v/x, the map between frequency [Hz] and wavelength [m] at speed v [m s-1]."""
    def f(x):
        x = np.asarray(x, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(x > 0, v / np.where(x > 0, x, 1.0), np.inf)
    return f


def _draw_compare(ds, other, name, sel):
    """Two results of one response and element: mean ± kσ, σ(t) and the σ ratio."""
    el = _governing(ds, name, sel)
    _check_sel(other, name, sel)
    a, b = _method_text(ds) or "first", _method_text(other) or "second"
    if a == b:
        a, b = f"{a} (first)", f"{b} (second)"
    long = _long_name(ds, name)
    with_std = _has_time(ds, f"{name}_std") and _has_time(other, f"{name}_std")
    fig = _new_figure((10.0, 8.6) if with_std else (10.0, 5.6))
    if with_std:
        ax, ax_s, ax_r = fig.subplots(3, 1, sharex=True, height_ratios=[3, 2, 1.4])
    else:
        ax = fig.add_subplot()
    series = []
    for d, label, style in ((ds, a, "-"), (other, b, "--")):
        y = _select(d[name], el, name)
        s = _select(d[f"{name}_std"], el, name).values if with_std else None
        series.append((_seconds(d.time), y.values, s, _k(d, name), label, style))
    scale, units = _display(ds[name], *(np.abs(m) + (0.0 if s is None else k * s)
                                        for _, m, s, k, *_ in series))
    series = [(t, m / scale, None if s is None else s / scale, k, label, style)
              for t, m, s, k, label, style in series]
    for j, (t, m, s, k, label, style) in enumerate(series):
        colour = f"C{j}"
        if s is not None:
            if j == 0:
                ax.fill_between(t, m - k * s, m + k * s, color=colour, alpha=0.2, lw=0,
                                label=f"{label}: mean ± {k:g}σ")
            else:
                ax.plot(t, m + k * s, style, color=colour, lw=0.9,
                        label=f"{label}: mean ± {k:g}σ")
                ax.plot(t, m - k * s, style, color=colour, lw=0.9)
            ax_s.plot(t, s, style, color=colour, lw=1.0, label=label)
        ax.plot(t, m, style, color=colour, lw=1.2, label=f"{label}: mean")
    ax.set_ylabel(_axis_label(long, units))
    ax.legend(loc="best", fontsize=9, frameon=False)
    ax.grid(True, lw=0.3, alpha=0.6)
    last = ax
    if with_std:
        ax_s.set_ylabel(_axis_label("σ", units))
        ax_s.set_ylim(bottom=0.0)
        ax_s.legend(loc="best", fontsize=9, frameon=False)
        ax_s.grid(True, lw=0.3, alpha=0.6)
        _ratio_panel(ax_r, series, (ds, other), a, b)
        last = ax_r
    last.set_xlabel(_time_label(ds))
    where = _element_text(ds, el)
    _title(fig, ds, f"{_cap(long)}" + (f", {where}" if where else "") + f": {a} against {b}")
    return fig


def _ratio_panel(ax, series, datasets, a, b) -> None:
    """σ_b/σ_a on a's time grid where σ_a is above 5 % of its maximum, with the 95 %
    sampling band 1 ± 1.96/√(2(N − 1)) of a sample σ when one result is Monte Carlo."""
    (t_a, _, s_a, *_), (t_b, _, s_b, *_) = series
    s_b_on_a = np.interp(t_a, t_b, s_b, left=np.nan, right=np.nan)
    keep = s_a > 0.05 * np.nanmax(s_a) if np.isfinite(s_a).any() else np.zeros_like(s_a, bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(keep, s_b_on_a / s_a, np.nan)
    ax.plot(t_a, ratio, color="k", lw=0.9)
    ax.axhline(1.0, color="0.5", lw=0.8)
    for d in datasets:
        if d.attrs.get("method") == "monte_carlo" and d.attrs.get("n_samples"):
            n = int(d.attrs["n_samples"]) - int(d.attrs.get("n_failed", 0))
            if n > 1:
                half = 1.96 / math.sqrt(2.0 * (n - 1))
                ax.axhspan(1 - half, 1 + half, color="C2", alpha=0.15, lw=0)
                ax.text(0.01, 0.04, f"95 % scatter of a sample σ, N = {n}: ±{half:.2f}",
                        transform=ax.transAxes, fontsize=8, color="C2")
                break
    ax.set_ylabel(f"σ ratio\n{b} / {a}", fontsize=9)
    ax.grid(True, lw=0.3, alpha=0.6)


def _draw_sweep(ds, name, sel):
    """Largest value over the elements against the swept value, one panel per statistic."""
    names = _sweep_vars(ds, name)
    first = ds[names[0]]
    sweep = _sweep_dims(first)
    chosen = {k: v for k, v in sel.items() if k in sweep and np.ndim(v) == 0}
    free = [d for d in sweep if d not in chosen]
    if not free:
        raise ValueError(f"every swept dim of {name} is fixed by the selection; leave one "
                         f"of {', '.join(sweep)} free")
    x_dim = max(free, key=lambda d: (first.sizes[d], -free.index(d)))
    line_dims = [d for d in free if d != x_dim]
    line_dim = line_dims[0] if line_dims else None
    reduced = line_dims[1:]
    long = _long_name(ds, name)
    n = len(names)
    cols = 1 if n == 1 else 2
    rows = math.ceil(n / cols)
    fig = _new_figure((10.0 if cols == 1 else 12.0, 5.6 if rows == 1 else 8.6))
    axes = fig.subplots(rows, cols, sharex=True, squeeze=False).ravel()
    for ax in axes[n:]:
        ax.set_visible(False)
    x_coord = ds[x_dim] if x_dim in ds.coords else xr.DataArray(np.arange(first.sizes[x_dim]))
    x_labels = np.asarray(x_coord.values)
    numeric = np.issubdtype(x_labels.dtype, np.number)
    x = x_labels.astype(float) if numeric else np.arange(len(x_labels), dtype=float)
    labels_of = []
    for ax, var in zip(axes, names):
        da = _select(ds[var], sel, name)
        over = [d for d in da.dims if d in ELEMENT_DIMS] + reduced
        da = da.max(over) if over else da
        scale, units = _display(ds[var], da.values)
        da = da / scale
        suffix = var[len(name):]
        if line_dim is None:
            ax.plot(x, da.transpose(x_dim).values, "o-", color="C0", lw=1.2, ms=4)
        else:
            items = []
            lab_units = _units(ds[line_dim]) if line_dim in ds.coords else "-"
            for j, lab in enumerate(da[line_dim].values):
                yv = da.sel({line_dim: lab}).transpose(x_dim).values
                colour = f"C{j % 10}"
                text = f"{line_dim} = {_label(lab)}" + ("" if lab_units == "-"
                                                          else f" {lab_units}")
                ax.plot(x, yv, "o-", color=colour, lw=1.2, ms=4, label=text)
                ok = np.isfinite(yv)
                if ok.any():
                    i = np.flatnonzero(ok)[-1]
                    items.append((x[i], yv[i], text, colour))
            labels_of.append((ax, items))
        ax.set_title(_sweep_statistic(ds, name, suffix) + _over_text(over), fontsize=10,
                     loc="left")
        if not numeric:
            ax.set_xticks(x, [str(v) for v in x_labels])
        ax.set_ylabel(_axis_label(long if suffix != "_std_max" else f"σ of the {long}",
                                  units, 40))
        ax.grid(True, lw=0.3, alpha=0.6)
    x_long = str(x_coord.attrs.get("long_name", x_dim.replace("_", " ")))
    for ax in axes[:n][-cols:]:
        ax.set_xlabel(_axis_label(x_long, _units(x_coord), 60))
    for ax, items in labels_of:
        _direct_labels(ax, items, at_end=True)
    fixed = ", ".join(f"{k} = {v}" for k, v in chosen.items())
    _title(fig, ds, f"{_cap(long)} against {x_long}" + (f" ({fixed})" if fixed else ""))
    return fig


def _sweep_statistic(ds: xr.Dataset, name: str, suffix: str) -> str:
    """What a sweep variable is: ``max over time of |mean| + 3σ`` for random runs, ``max
    over time of |y|`` for ``<name>_max`` of deterministic runs (no ``<name>_std_max``)."""
    if suffix == "_max":
        if f"{name}_std_max" not in ds.data_vars:
            return "max over time of |y|"
        return f"max over time of |mean| + {_k(ds, name):g}σ"
    return SWEEP_STATISTICS[suffix]


def _over_text(dims) -> str:
    """``, largest over the spans and the sides`` for the dims maximised over."""
    if not dims:
        return ""
    words = [f"the {d}s" if d in ELEMENT_DIMS else f"every {d.replace('_', ' ')}"
             for d in dims]
    return ", largest over " + (" and ".join(words) if len(words) < 3 else
                                ", ".join(words[:-1]) + " and " + words[-1])


def _plain_log(axis) -> None:
    """Log-axis tick labels as plain numbers (50, 100, 200), not powers of ten."""
    from matplotlib.ticker import FuncFormatter, LogFormatter
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(LogFormatter(labelOnlyBase=False, minor_thresholds=(2, 0.4)))


def _draw_convergence(ds, name, sel):
    """Relative errors against the number of coordinates, log–log, one line per response
    (``name``: one response, a list of them, or None for every response with errors)."""
    if sel:
        raise TypeError(f"convergence figures take no selection, got {', '.join(sel)}")
    if name is None:
        names = [n for n in _present(ds) if _convergence_vars(ds, n)]
    else:
        names = [name] if isinstance(name, str) else list(name)
    suffixes = [s for s in CONVERGENCE_ERRORS
                if any(n + s in ds.data_vars for n in names)]
    if "n_coordinates" in ds.variables:
        x_var = ds["n_coordinates"]
    elif "truncation" in ds.coords:
        x_var = ds["truncation"]
    else:
        x_var = xr.DataArray(np.arange(1, ds.sizes["truncation"] + 1), dims="truncation")
    x = np.asarray(x_var.values, dtype=float)
    n = len(suffixes)
    cols = 1 if n == 1 else 2
    rows = math.ceil(n / cols)
    fig = _new_figure((10.0 if cols == 1 else 13.0, 5.6 if rows == 1 else 9.0))
    axes = fig.subplots(rows, cols, sharex=True, sharey=True, squeeze=False).ravel()
    for ax in axes[n:]:
        ax.set_visible(False)
    labels_of = []
    for ax, suffix in zip(axes, suffixes):
        items = []
        for j, resp in enumerate(names):
            var = resp + suffix
            if var not in ds.data_vars:
                continue
            e = np.asarray(ds[var].transpose("truncation", ...).values, dtype=float)
            e = e.reshape(len(x), -1).max(axis=1) if e.ndim > 1 else e
            e = np.where(e > 0, e, np.nan)
            colour = f"C{j % 10}"
            ax.plot(x, e, "o-", color=colour, lw=1.1, ms=3.5, label=resp)
            ok = np.isfinite(e)
            if ok.any():
                i = np.flatnonzero(ok)[-1]
                items.append((x[i], e[i], resp, colour))
        ax.set_xscale("log")
        ax.set_yscale("log")
        _plain_log(ax.xaxis)
        ax.set_title(CONVERGENCE_ERRORS[suffix], fontsize=10, loc="left")
        ax.set_ylabel("relative error [-]")
        ax.grid(True, which="both", lw=0.3, alpha=0.5)
        labels_of.append((ax, items))
    x_long = str(x_var.attrs.get("long_name", "number of structural coordinates"))
    for ax in axes[:n][-cols:]:
        ax.set_xlabel(_axis_label(x_long, _units(x_var), 60))
    for ax, items in labels_of:
        _direct_labels(ax, items, at_end=True)
    _title(fig, ds, "Convergence: relative error against the number of coordinates"
           + (f" ({names[0]})" if len(names) == 1 else ""))
    return fig
