"""Sweeps run in pieces, made one: ``modaltsb.sweep.merge(pieces) -> Dataset``.

A long sweep may be run in pieces: on two machines, in two sessions, or extended later
when the first sweep's folder is gone.  Each piece is a result of
:func:`modaltsb.sweep.sweep` (a Dataset, or the file ``modaltsb sweep -o`` wrote).  The
pieces must share the base case and the swept keys; the values of one key may differ
between them (they must not overlap), and every other key has the same values in each
piece.  The merged sweep holds the union of that key's values (sorted where they are
numbers) and is rebuilt point by point through :func:`modaltsb.sweep.combine.combine`,
so it has exactly the layout one sweep over all the values gives: outer joins,
coordinates that take the sweep dims where the points differ, ``status``, ``error`` and
``wall_time`` per point.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path
from typing import Iterable

import numpy as np
import xarray as xr

from modaltsb.case import dotted_overrides, load_case
from modaltsb.errors import CaseError
from modaltsb.results import open_result
from modaltsb.sweep.combine import combine, point_titles, sweep_attrs
from modaltsb.sweep.point import PointResult
from modaltsb.sweep.spec import make_spec

__all__ = ["merge"]

#: Per-point variables of a sweep result that are not part of a point's summary.
_PER_POINT_RECORD = ("status", "error", "wall_time", "warnings")


def merge(pieces: Iterable) -> xr.Dataset:
    """One sweep from sweeps of the same base case over parts of one key's values.

    Parameters
    ----------
    pieces : iterable of xarray.Dataset or path-like
        Results of :func:`modaltsb.sweep.sweep`, or their netCDF files.

    Returns
    -------
    xarray.Dataset
        As :func:`modaltsb.sweep.sweep` returns over the union of the values, with the
        attributes of a sweep of the base case; ``sweep_points_run``,
        ``sweep_points_reused`` and ``sweep_reductions`` are the pieces' sums,
        ``sweep_workers`` their largest, ``history`` every piece's history followed by
        the merge's line, and ``sweep_merged`` says which pieces were merged (their
        creation dates and points).

    Raises
    ------
    CaseError
        Before any work: a piece that is not a sweep result (or not readable), pieces with
        other base cases (naming a key that differs) or other swept keys, a key other than
        one whose values differ, a point held by two pieces, time histories kept in some
        pieces only.
    """
    datasets, names = _read(pieces)
    base, keys = _base(datasets, names)
    params = _params(datasets, names, keys)
    case = load_case(overrides=dotted_overrides(base))
    spec = make_spec(case, params)
    results: list = [None] * spec.size
    for ds, name in zip(datasets, names):
        _check_layout(ds, name, case)
    for ds, name in zip(datasets, names):
        for index, point in _points(ds):
            flat = int(np.ravel_multi_index(
                tuple(p.values.index(v) for p, v in zip(spec.parameters, index)), spec.shape))
            if results[flat] is not None:
                raise CaseError(f"merge: {name} holds the point "
                                f"{spec.label(np.unravel_index(flat, spec.shape))} that an "
                                "earlier piece holds already: the pieces must not overlap")
            results[flat] = point
    ds = combine(spec, results)
    attrs = sweep_attrs(case, spec, results, point_titles(case, spec),
                        sum(int(d.attrs.get("sweep_points_run", 0)) for d in datasets),
                        sum(int(d.attrs.get("sweep_points_reused", 0)) for d in datasets),
                        sum(int(d.attrs.get("sweep_reductions", 0)) for d in datasets),
                        max(int(d.attrs.get("sweep_workers", 0)) for d in datasets),
                        _keeps_time(datasets[0]))
    line = attrs["history"].replace("modaltsb.sweep() from", "modaltsb.sweep.merge() from", 1)
    attrs["history"] = "\n".join([*(str(d.attrs.get("history", "")) for d in datasets), line])
    attrs["sweep_merged"] = f"{len(datasets)} sweeps: " + "; ".join(
        f"{d.attrs.get('date_created', '?')} ({d.attrs.get('sweep_points', '?')} points)"
        for d in datasets)
    ds.attrs.update(attrs)
    return ds


def _read(pieces) -> tuple[list[xr.Dataset], list[str]]:
    datasets, names = [], []
    for k, piece in enumerate(pieces, start=1):
        if isinstance(piece, xr.Dataset):
            ds, name = piece, f"piece {k}"
        else:
            name = f"piece {k} ({str(piece)!r})"
            try:
                ds = open_result(Path(piece))
            except (OSError, ValueError) as exc:
                raise CaseError(f"merge: {name}: {exc}") from None
        for attr in ("sweep", "sweep_dims", "case"):
            if attr not in ds.attrs:
                raise CaseError(f"merge: {name} is not a sweep result (no {attr!r} "
                                "attribute)")
        datasets.append(ds)
        names.append(name)
    if not datasets:
        raise CaseError("merge: no sweep results to merge")
    return datasets, names


def _base(datasets, names) -> tuple[dict, list[str]]:
    """The pieces' common base case (parsed TOML) and swept keys; refuse any other."""
    cases, keys = [], []
    for ds, name in zip(datasets, names):
        try:
            cases.append(tomllib.loads(ds.attrs["case"]))
            keys.append(list(json.loads(ds.attrs["sweep"])))
        except (tomllib.TOMLDecodeError, ValueError, TypeError) as exc:
            raise CaseError(f"merge: {name}: its 'case' or 'sweep' attribute is not "
                            f"readable ({exc})") from None
    first = dotted_overrides(cases[0])
    for case, key, ds, name in zip(cases[1:], keys[1:], datasets[1:], names[1:]):
        if key != keys[0]:
            raise CaseError(f"merge: {name} sweeps {', '.join(key)}; {names[0]} sweeps "
                            f"{', '.join(keys[0])}: the pieces must sweep the same keys")
        other = dotted_overrides(case)
        diff = sorted(k for k in set(first) | set(other) if first.get(k) != other.get(k))
        if diff:
            k = diff[0]
            raise CaseError(f"merge: {name} has another base case than {names[0]}: {k} = "
                            f"{other.get(k)!r} against {first.get(k)!r}")
        if _keeps_time(ds) != _keeps_time(datasets[0]):
            raise CaseError(f"merge: {name} and {names[0]} differ in keeping time "
                            "histories (keep = time): keep them in all pieces or in none")
    return cases[0], keys[0]


def _keeps_time(ds: xr.Dataset) -> bool:
    """Whether a sweep result keeps time histories (its ``sweep_keep``; older files: a
    ``step`` dim)."""
    if "sweep_keep" in ds.attrs:
        return "time" in str(ds.attrs["sweep_keep"]).split()
    return "step" in ds.dims


def _same_values(a: list, b: list) -> bool:
    """The same values of a swept key, in any order."""
    return sorted(json.dumps(x, sort_keys=True) for x in a) == \
        sorted(json.dumps(x, sort_keys=True) for x in b)


def _params(datasets, names, keys) -> dict:
    """The merged sweep's values: the union along the one key whose values differ."""
    values = [json.loads(ds.attrs["sweep"]) for ds in datasets]
    differ = [k for k in keys if any(not _same_values(v[k], values[0][k])
                                     for v in values[1:])]
    if len(differ) > 1:
        raise CaseError(f"merge: the pieces differ in the values of {', '.join(differ)}: "
                        "only one swept key's values may differ between the pieces")
    params = dict(values[0])
    if differ:
        key = differ[0]
        union: list = []
        for v in values:
            union += [x for x in v[key] if x not in union]
        if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in union):
            union = sorted(union)
        params[key] = union
    return params


def _check_layout(ds: xr.Dataset, name: str, case) -> None:
    """Refuse a piece whose sweep coordinates do not follow its ``sweep`` attribute (a
    result sorted, subset or relabelled after the sweep): its points would be misread."""
    spec = make_spec(case, json.loads(ds.attrs["sweep"]))
    if tuple(ds.attrs["sweep_dims"].split()) != spec.dims:
        raise CaseError(f"merge: {name}: its sweep_dims {ds.attrs['sweep_dims']!r} do not "
                        f"follow its sweep attribute ({' '.join(spec.dims)})")
    for p in spec.parameters:
        got = np.asarray(ds[p.dim].values) if p.dim in ds.dims else None
        want = p.coordinate()
        if got is None or got.shape != want.shape or \
                [str(x) for x in got] != [str(x) for x in want]:
            raise CaseError(f"merge: {name}: its {p.dim} coordinate does not follow its "
                            f"'sweep' attribute {list(p.values)} (sorted, subset or "
                            "relabelled after the sweep?): merge sweep results as the sweep "
                            "wrote them")
    for v in _PER_POINT_RECORD:
        if v in ds and ds[v].dims != spec.dims:
            raise CaseError(f"merge: {name}: its {v} has dims {ds[v].dims}, not the sweep "
                            f"dims {spec.dims}")


def _points(ds: xr.Dataset):
    """(values of the swept keys, PointResult) of each point of a sweep result."""
    spec = json.loads(ds.attrs["sweep"])
    dims = ds.attrs["sweep_dims"].split()
    record = [v for v in _PER_POINT_RECORD if v in ds]
    summary = ds.drop_vars(record)
    for index in np.ndindex(*(len(v) for v in spec.values())):
        at = dict(zip(dims, index))
        values = tuple(v[i] for v, i in zip(spec.values(), index))
        status = str(ds["status"].isel(at).item()) if "status" in ds else "ok"
        error = str(ds["error"].isel(at).item()) if "error" in ds else ""
        wall = float(ds["wall_time"].isel(at).item()) if "wall_time" in ds else float("nan")
        said = str(ds["warnings"].isel(at).item()) if "warnings" in ds else ""
        point = None
        if status == "ok":
            point = summary.isel(at).drop_vars(dims, errors="ignore")
        yield values, PointResult(status, summary=point, error=error, wall_time=wall,
                                  warnings=[(UserWarning, m) for m in said.splitlines()])
