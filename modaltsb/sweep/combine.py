"""The sweep's result: the points' summaries side by side along the sweep dims.

Each variable of the points' summaries gets the sweep dims in front of its own.  Where a
swept key changes a dim's size (``bridge.n_spans`` → ``span``, the train → ``wheelset``),
the dim holds the union of the points' coordinates (an outer join) and a point's missing
entries are NaN (``""`` for text).  A non-index coordinate that agrees between all points
where they have it stays a coordinate of its own dims; one that differs (``car_name`` when
the train is swept) gets the sweep dims too.  Time histories (``keep_time``) lie along a
``step`` dim (0, 1, …) with a ``time`` coordinate per point, since each point has its own
time grid; a shorter record is NaN-padded.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
import xarray as xr

from modaltsb.sweep.point import PointResult
from modaltsb.sweep.spec import SweepSpec

__all__ = ["combine", "with_step_dim"]

#: Coordinates kept per point even where the points agree (the layout must not depend on
#: whether two time grids happen to coincide).
_PER_POINT = ("time",)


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
    """``arr`` (point, …): the one value per element on which all points that have it
    agree, or None where two points differ."""
    missing = (arr == "") if text else np.isnan(arr)
    first = np.take_along_axis(arr, np.argmax(~missing, axis=0)[None], axis=0)[0]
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
        ``error`` (the failure's text, ``""`` when ok) and ``wall_time`` [s] per point.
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
    data_vars, coords = {}, {}
    for d, values in union.items():
        attrs = next(dict(ds[d].attrs) for ds in present if d in ds.indexes)
        coords[d] = (d, values, attrs)
    for name, var in variables.items():
        arr = arrays[name]
        if var.coord:
            one = None if name in _PER_POINT else \
                _agree(arr.reshape((-1,) + arr.shape[len(shape):]), var.text)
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
    data_vars["status"] = (spec.dims, status, {"long_name": "outcome of the point: ok or "
                                                            "failed"})
    data_vars["error"] = (spec.dims, error, {"long_name": "error of a failed point "
                                                          "(ExceptionType: message)"})
    data_vars["wall_time"] = (spec.dims, wall, {"long_name": "wall time of the point's run "
                                                             "on its worker", "units": "s"})
    return xr.Dataset(data_vars, coords=coords)


def _restore(values: np.ndarray, var: _Var) -> np.ndarray:
    """A coordinate back in its points' dtype (integers, booleans) where nothing is
    missing."""
    if var.text or var.dtype.kind not in "iub" or not np.all(np.isfinite(values)):
        return values
    return values.astype(var.dtype)
