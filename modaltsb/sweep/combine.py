"""The sweep's result: the points' summaries side by side along the sweep dims.

Each variable of the points' summaries gets the sweep dims in front of its own.  Where a
swept key changes a dim's size (``bridge.n_spans`` → ``span``, the train → ``wheelset``),
the dim holds the union of the points' coordinates (an outer join) and a point's missing
entries are NaN (``""`` for text).  A non-index coordinate that every point has whole and
the same stays a coordinate of its own dims; one that differs (``car_name`` when the train
is swept) or that some points have only in part (an outer join) gets the sweep dims too.
Time histories (``keep_time``) lie along a ``step`` dim (0, 1, …) with a ``time``
coordinate per point, since each point has its own time grid; a shorter record is
NaN-padded.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pandas as pd
import xarray as xr

from modaltsb.case import Case
from modaltsb.errors import CaseError
from modaltsb.results import case_title, global_attrs
from modaltsb.sweep.point import PointResult
from modaltsb.sweep.spec import SweepSpec

__all__ = ["combine", "with_step_dim", "sweep_attrs", "point_titles"]

#: Coordinates kept per point even where the points agree (the layout must not depend on
#: whether two time grids happen to coincide).
_PER_POINT = ("time",)

#: Attributes of a point's result that describe the point, not the sweep.
_POINT_ONLY = {"title", "history", "date_created", "case", "time_grid", "source"}


@dataclass
class _Var:
    dims: tuple
    attrs: dict
    text: bool
    coord: bool
    dtype: np.dtype


def with_step_dim(ds: xr.Dataset) -> xr.Dataset:
    """A point's summary with ``time`` as a coordinate along a ``step`` dim (0, 1, …).

    Parameters
    ----------
    ds : xarray.Dataset
        A point's summary (with or without a ``time`` dim).

    Returns
    -------
    xarray.Dataset
        The same data; ``time(step)`` a non-index coordinate.
    """
    if "time" not in ds.dims:
        return ds
    step = xr.DataArray(np.arange(ds.sizes["time"]), dims="time",
                        attrs={"long_name": "time step index of the point's own time grid",
                               "units": "1"})
    return ds.assign_coords(step=step).swap_dims({"time": "step"})


def _union(values: list[np.ndarray]) -> np.ndarray:
    """The union of index values: sorted for numbers, first appearance for text."""
    flat = pd.unique(np.concatenate(values))
    if flat.dtype.kind in "iuf":
        return np.sort(flat)
    return np.asarray(flat, dtype=object)


def _variables(datasets: list[xr.Dataset]) -> tuple[dict, dict]:
    """(variables by name, index values by dim) over all points."""
    out: dict[str, _Var] = {}
    index: dict[str, list] = {}
    for ds in datasets:
        for dim in ds.dims:
            if dim in ds.indexes:
                index.setdefault(dim, []).append(np.asarray(ds.indexes[dim]))
        for name, var in ds.variables.items():
            if name in ds.dims:
                continue
            if name not in out:
                out[name] = _Var(var.dims, dict(var.attrs), var.dtype.kind in "OSU",
                                 name in ds.coords, var.dtype)
            elif out[name].dims != var.dims:
                raise ValueError(f"variable {name!r} has dims {var.dims} in one point and "
                                 f"{out[name].dims} in another")
    return out, {d: _union(v) for d, v in index.items()}


def _positions(ds: xr.Dataset, dims: tuple, union: dict) -> tuple:
    return tuple(pd.Index(union[d]).get_indexer(np.asarray(ds.indexes[d])) if d in ds.indexes
                 else np.arange(ds.sizes[d]) for d in dims)


def _agree(arr: np.ndarray, text: bool) -> np.ndarray | None:
    """``arr`` (point, …) over the points that have a summary: the one value per element
    on which all points agree, or None where two points differ or where some points have
    an element that others lack (an outer join: the coordinate then keeps the sweep dims,
    so that each point's own entries, and its padding, stay its own)."""
    if arr.shape[0] == 0:
        return None
    missing = (arr == "") if text else np.isnan(arr)
    if not bool((missing.all(axis=0) | (~missing).all(axis=0)).all()):
        return None
    first = arr[0]
    return first if bool((missing | (arr == first[None])).all()) else None


def combine(spec: SweepSpec, results: list[PointResult | None]) -> xr.Dataset:
    """The sweep's result from the points' results (module docstring).

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    results : list of PointResult or None
        One per point in C order of the grid (:meth:`SweepSpec.indices`); ``summary`` None
        for a failed point.

    Returns
    -------
    xarray.Dataset
        The summaries along ``spec.dims`` and the points' dims, with the sweep coordinates
        (``units``, ``long_name``, ``key``), ``status`` (``"ok"`` / ``"failed"``),
        ``error`` (the failure's text, ``""`` when ok), ``warnings`` (the run's warnings,
        one per line, ``""`` for none) and ``wall_time`` [s] per point.
        No global attributes (the caller sets them).
    """
    shape = spec.shape
    summaries = [with_step_dim(r.summary) if r is not None and r.summary is not None
                 else None for r in results]
    present = [s for s in summaries if s is not None]
    variables, union = _variables(present)
    sizes = {d: len(v) for d, v in union.items()}
    for ds in present:
        for d in ds.dims:
            sizes[d] = max(sizes.get(d, 0), ds.sizes[d])
    arrays = {}
    for name, var in variables.items():
        full = shape + tuple(sizes[d] for d in var.dims)
        arrays[name] = (np.full(full, "", dtype=object) if var.text
                        else np.full(full, np.nan))
    for flat, ds in enumerate(summaries):
        if ds is None:
            continue
        idx = np.unravel_index(flat, shape)
        for name in ds.variables:
            if name in ds.dims:
                continue
            values = np.asarray(ds[name].values)
            pos = _positions(ds, variables[name].dims, union)
            arrays[name][tuple(idx) + np.ix_(*pos)] = values
    have = np.array([s is not None for s in summaries], dtype=bool)
    data_vars, coords = {}, {}
    for d, values in union.items():
        attrs = next(dict(ds[d].attrs) for ds in present if d in ds.indexes)
        coords[d] = (d, values, attrs)
    for name, var in variables.items():
        arr = arrays[name]
        if var.coord:
            one = None if name in _PER_POINT else \
                _agree(arr.reshape((-1,) + arr.shape[len(shape):])[have], var.text)
            coords[name] = ((spec.dims + var.dims, arr, var.attrs) if one is None
                            else (var.dims, _restore(one, var), var.attrs))
        else:
            data_vars[name] = (spec.dims + var.dims, arr, var.attrs)
    for p in spec.parameters:
        attrs = {"long_name": p.doc, "key": p.key}
        if p.unit is not None:
            attrs["units"] = p.unit
        coords[p.dim] = (p.dim, p.coordinate(), attrs)
    status = np.array(["failed" if r is None or r.status != "ok" else "ok" for r in results],
                      dtype=object).reshape(shape)
    error = np.array(["" if r is None else r.error for r in results],
                     dtype=object).reshape(shape)
    wall = np.array([np.nan if r is None else r.wall_time for r in results]).reshape(shape)
    said = np.array(["" if r is None else "\n".join(m for _, m in r.warnings) for r in results],
                    dtype=object).reshape(shape)
    data_vars["status"] = (spec.dims, status, {"long_name": "outcome of the point: ok or "
                                                            "failed"})
    data_vars["error"] = (spec.dims, error, {"long_name": "error of a failed point "
                                                          "(ExceptionType: message)"})
    data_vars["wall_time"] = (spec.dims, wall, {"long_name": "wall time of the point's run "
                                                             "on its worker", "units": "s"})
    data_vars["warnings"] = (spec.dims, said, {"long_name": "warnings of the point's run, one "
                                                            "per line"})
    return xr.Dataset(data_vars, coords=coords)


def _restore(values: np.ndarray, var: _Var) -> np.ndarray:
    """A coordinate back in its points' dtype (integers, booleans) where nothing is
    missing."""
    if var.text or var.dtype.kind not in "iub" or not np.all(np.isfinite(values)):
        return values
    return values.astype(var.dtype)


def sweep_attrs(case: Case, spec: SweepSpec, final: list, titles: list[str], n_run: int,
                reused: int, stored: int, n_workers: int, keep_time: bool = False) -> dict:
    """The sweep result's global attributes.

    Parameters
    ----------
    case : Case
        The base case.
    spec : SweepSpec
        The sweep.
    final : list of PointResult or None
        The points' results, in C order of the grid.
    titles : list of str
        The titles of the points whose case is valid (:func:`point_titles`).
    n_run, reused, stored, n_workers : int
        Points run by this call, found in the folder, reduction cache entries computed,
        worker processes [1].
    keep_time : bool
        Whether the points keep their time histories.

    Returns
    -------
    dict
        Those of a run of the base case (``title`` prefixed with the sweep), the run
        attributes that every ok point shares, and ``sweep``, ``sweep_dims``,
        ``sweep_points``, ``sweep_points_failed``, ``sweep_points_run``,
        ``sweep_points_reused``, ``sweep_reductions``, ``sweep_workers``, ``sweep_keep``
        (``"time"`` or ``""``).
    """
    ok = [r.summary.attrs for r in final if r is not None and r.summary is not None]
    attrs = global_attrs(case, case.analysis.method)
    keys = ", ".join(f"{p.key} ({len(p.values)} values)" for p in spec.parameters)
    attrs["title"] = f"sweep of {spec.size} points over {keys}: " + \
        (_sweep_title(titles) or f"{attrs['title']} (the base case)")
    attrs["history"] = attrs["history"].replace("modaltsb.run() from", "modaltsb.sweep() from",
                                                1)
    if ok:
        for k, v in ok[0].items():
            if k not in attrs and k not in _POINT_ONLY and all(
                    k in a and _same(a[k], v) for a in ok[1:]):
                attrs[k] = v
    attrs.update({
        "sweep": json.dumps(spec.to_json()),
        "sweep_dims": " ".join(spec.dims),
        "sweep_points": spec.size,
        "sweep_points_failed": int(sum(1 for r in final if r is None or r.status != "ok")),
        "sweep_points_run": n_run,
        "sweep_points_reused": reused,
        "sweep_reductions": stored,
        "sweep_workers": n_workers,
        "sweep_keep": "time" if keep_time else "",
    })
    return attrs


def point_titles(case: Case, spec: SweepSpec) -> list[str]:
    """The titles (:func:`modaltsb.results.case_title`) of the points whose case is valid.

    Parameters
    ----------
    case : Case
        The base case.
    spec : SweepSpec
        The sweep.

    Returns
    -------
    list of str
        One per point in C order, leaving out the values the case refuses.
    """
    titles = []
    for index in spec.indices():
        try:
            pc = case.replace(spec.overrides(index))
        except CaseError:                 # a value the case refuses: that point failed
            continue
        titles.append(case_title(pc, pc.analysis.method))
    return titles


def _sweep_title(texts: list[str]) -> str | None:
    """The points' titles made one: the words that differ between points given as their
    range (numbers: ``200-350 km/h``) or their values (``a/b``); None where the titles do
    not line up word for word (or there are none)."""
    titles = [t.split(" ") for t in texts]
    if not titles or len({len(t) for t in titles}) != 1:
        return None
    words = []
    for column in zip(*titles):
        values = list(dict.fromkeys(column))
        if len(values) == 1:
            words.append(values[0])
            continue
        cores = [w.rstrip(",;:)") for w in values]
        tails = {w[len(c):] for w, c in zip(values, cores)}
        try:
            numbers = [float(c) for c in cores]
        except ValueError:
            numbers = None
        if numbers is not None and len(tails) == 1:
            words.append(f"{min(numbers):g}-{max(numbers):g}{tails.pop()}")
        else:
            words.append("/".join(values))
    return " ".join(words)


def _same(a, b) -> bool:
    if isinstance(a, str) or isinstance(b, str):
        return a == b
    return bool(np.array_equal(np.asarray(a), np.asarray(b)))
