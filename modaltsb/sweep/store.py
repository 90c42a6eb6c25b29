"""The sweep folder: one netCDF file per finished point, and what the sweep was.

Layout of a sweep folder::

    sweep.json            the swept keys and values, keep, the modaltsb version
    case.toml             the base case
    point-<id>.nc         one per finished point (ok or failed), written atomically
    cache/                the reduction cache (modaltsb.cache.DiskCache) of the workers

``<id>`` is the SHA-256 (24 hex digits) of the point's whole case as TOML and of whether
time histories are kept (:func:`point_id`), so a point file belongs to exactly one point:
a rerun with the same folder finds the points already done, whatever order or grid the
new sweep has, and a changed case never reuses a stale file.  Files are written by the
client as soon as a point's result arrives, through :func:`modaltsb.results.write_netcdf`
(a hidden part file, then a rename): a killed sweep leaves finished points whole and
nothing else under a point's name.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import xarray as xr

from modaltsb.case import (
    Case,
    CaseWarning,
    IgnoredKeyWarning,
    ModeCutoffWarning,
    WavenumberGridWarning,
    case_to_toml,
    load_case,
)
from modaltsb.errors import CaseError
from modaltsb.files import atomic_write
from modaltsb.results import (
    OutputPathError,
    check_output_path,
    global_attrs,
    open_result,
    write_netcdf,
)
from modaltsb.sweep.point import PointResult

__all__ = ["MANIFEST", "CASE_FILE", "CACHE_FOLDER", "point_id", "point_path", "write_point",
           "point_status", "read_point", "write_manifest", "read_manifest", "check_folder",
           "write_sweep"]

MANIFEST = "sweep.json"
CASE_FILE = "case.toml"
CACHE_FOLDER = "cache"
_STATUS, _ERROR, _WALL = "sweep_point_status", "sweep_point_error", "sweep_point_wall_time"
_WARNINGS = "sweep_point_warnings"
#: The warning categories a point file's warnings are read back as, by name.
_CATEGORIES = {c.__name__: c for c in (UserWarning, RuntimeWarning, CaseWarning,
                                       IgnoredKeyWarning, ModeCutoffWarning,
                                       WavenumberGridWarning)}


def point_id(case: Case, keep_time: bool) -> str:
    """The identity of a point: a hash of its case and of ``keep_time``.

    Parameters
    ----------
    case : Case
        The point's case, as run.
    keep_time : bool
        Whether the point keeps its time histories.

    Returns
    -------
    str
        24 hexadecimal digits.
    """
    text = f"{case_to_toml(case)}\n# keep_time = {bool(keep_time)}\n"
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def point_path(folder: Path, pid: str) -> Path:
    """The file of point ``pid`` in the sweep folder.

    Parameters
    ----------
    folder : Path
        The sweep folder.
    pid : str
        :func:`point_id`.

    Returns
    -------
    Path
        ``folder / "point-<pid>.nc"``.
    """
    return Path(folder) / f"point-{pid}.nc"


def write_point(path: Path, case: Case, result: PointResult) -> Path:
    """Write a finished point's file atomically.

    Parameters
    ----------
    path : Path
        :func:`point_path`.
    case : Case
        The point's case (for the attributes of a failed point).
    result : PointResult
        The worker's result.

    Returns
    -------
    Path
        The written file.
    """
    if result.summary is not None:
        ds = result.summary.copy()
        ds.attrs = dict(result.summary.attrs)
    else:
        ds = xr.Dataset(attrs=global_attrs(case, case.analysis.method))
    ds.attrs.update({_STATUS: result.status, _ERROR: result.error,
                     _WALL: float(result.wall_time),
                     _WARNINGS: json.dumps([[c.__name__, m] for c, m in result.warnings])})
    return write_netcdf(ds, path, overwrite=True)


def point_status(path: Path) -> str | None:
    """The status of a point file without reading its data.

    Parameters
    ----------
    path : Path
        :func:`point_path`.

    Returns
    -------
    str or None
        ``"ok"`` or ``"failed"``; None when there is no readable point file.
    """
    if not path.is_file():
        return None
    try:
        with xr.open_dataset(path, engine="netcdf4", decode_times=False) as ds:
            status = ds.attrs.get(_STATUS)
    except (OSError, ValueError):
        return None
    return status if status in ("ok", "failed") else None


def read_point(path: Path) -> PointResult | None:
    """Read a point's file back.

    Parameters
    ----------
    path : Path
        :func:`point_path`.

    Returns
    -------
    PointResult or None
        The point (``summary`` None when it failed); None when there is no readable point
        file (the point is then run again).
    """
    try:
        ds = open_result(path)
    except (OSError, ValueError):
        return None
    status = ds.attrs.pop(_STATUS, None)
    if status not in ("ok", "failed"):
        return None
    error = str(ds.attrs.pop(_ERROR, ""))
    wall = float(ds.attrs.pop(_WALL, float("nan")))
    return PointResult(status, summary=ds if status == "ok" else None, error=error,
                       wall_time=wall, warnings=_warnings(ds.attrs.pop(_WARNINGS, "[]")))


def _warnings(text: str) -> list:
    """A point file's warnings back as (category, message); a category this package does
    not know (or a file written before warnings were kept: none) reads as UserWarning."""
    try:
        return [(_CATEGORIES.get(str(c), UserWarning), str(m)) for c, m in json.loads(text)]
    except (ValueError, TypeError):
        return []


def _write_text(path: Path, text: str) -> None:
    with atomic_write(path) as f:
        f.write(text)


def write_manifest(folder: Path, case: Case, params: dict, keep_time: bool) -> None:
    """Record the sweep in its folder (``sweep.json`` and ``case.toml``).

    Parameters
    ----------
    folder : Path
        The sweep folder (created).
    case : Case
        The base case.
    params : dict
        ``{key: [values…]}`` (:meth:`SweepSpec.to_json`).
    keep_time : bool
        Whether time histories are kept.
    """
    from modaltsb import __version__

    folder.mkdir(parents=True, exist_ok=True)
    _write_text(folder / CASE_FILE, case_to_toml(case))
    _write_text(folder / MANIFEST, json.dumps(
        {"modaltsb_version": __version__, "params": params,
         "keep": ["time"] if keep_time else []}, indent=1) + "\n")


def read_manifest(folder: Path) -> tuple[Case, dict, bool]:
    """The sweep recorded in a folder.

    Parameters
    ----------
    folder : Path
        A sweep folder.

    Returns
    -------
    tuple
        (base case, ``{key: [values…]}``, keep_time).

    Raises
    ------
    CaseError
        When the folder holds no readable sweep record.
    """
    where = f"sweep folder {str(folder)!r}"
    try:
        data = json.loads((Path(folder) / MANIFEST).read_text(encoding="utf-8"))
        params, keep = data["params"], data.get("keep", [])
    except FileNotFoundError:
        raise CaseError(f"{where} holds no {MANIFEST}: give the swept keys with --param, "
                        "or name the folder of an earlier sweep") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CaseError(f"{where}: {MANIFEST} is not readable ({exc})") from None
    return load_case(Path(folder) / CASE_FILE), dict(params), "time" in keep


def check_folder(folder: Path) -> Path:
    """Refuse a sweep folder that cannot hold point files, before any work starts.

    Parameters
    ----------
    folder : Path
        The sweep folder (created later if missing).

    Returns
    -------
    Path
        The folder.

    Raises
    ------
    CaseError
        Naming the folder: a file, or not writable.
    """
    p = Path(folder).expanduser()
    if p.exists() and not p.is_dir():
        raise CaseError(f"sweep folder {str(folder)!r} is a file, not a folder")
    try:
        check_output_path(p / MANIFEST, overwrite=True)
    except OutputPathError as exc:
        raise CaseError(f"sweep folder {str(folder)!r}: {exc}") from None
    return p


def write_sweep(ds: xr.Dataset, path, overwrite: bool = False) -> Path:
    """Write a sweep's result atomically (:func:`modaltsb.results.write_netcdf`).

    A per-point ``time(…, step)`` coordinate (``keep_time``) is written as a variable that
    the time histories name in their ``coordinates`` attribute (CF §5.2), so that
    :func:`modaltsb.results.open_result` reads it back as a coordinate, in seconds.

    Parameters
    ----------
    ds : xarray.Dataset
        The result of :func:`modaltsb.sweep`.
    path : str or Path
        The netCDF file.
    overwrite : bool
        Replace an existing file.

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    OutputPathError
        When the path cannot take the file.
    """
    out = ds
    if "time" in ds.coords and ds["time"].ndim > 1:
        out = ds.reset_coords("time").copy(deep=False)
        others = [c for c in out.coords if c not in out.dims]
        for name, var in out.data_vars.items():
            if name != "time" and set(out["time"].dims) <= set(var.dims):
                near = [c for c in others if set(out[c].dims) <= set(var.dims)]
                var.encoding["coordinates"] = " ".join([*near, "time"])
    return write_netcdf(out, path, overwrite)
