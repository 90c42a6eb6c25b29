"""Result datasets and files: CF attributes, provenance, checked and atomic netCDF writes.

Every result carries, besides its variables (``docs/results.md``):

* on every variable ``units`` (UDUNITS; text variables have none) and ``long_name``, and
  on the statistics ``cell_methods`` (CF §7.3);
* the global attributes ``Conventions``, ``title`` (what was run, built from the case),
  ``history`` (UTC timestamp and the command line), ``source``, ``date_created``,
  ``method``, ``reduction`` (a summary), ``seed`` (Monte Carlo), ``time_grid`` and, for
  random runs, ``wavenumber_grid``, and the whole case as TOML text (``case``), so a result
  file can be re-run (``modaltsb run --from OUT.nc``).

:func:`write_netcdf` checks the output path first (:func:`check_output_path`), writes a
hidden ``.<name>.<pid>.part`` beside the target and renames it (nothing half-written is
left under the target's name; leftovers of killed writes are removed by the next write to
the same folder), with the user's umask.  On disk the time coordinates are encoded as
``seconds since 1970-01-01 00:00:00`` (CF §4.4 asks for a reference time; the epoch is
nominal); :func:`open_result` reads them back as seconds from the start of the run.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
import re
import shlex
import sys
import tempfile
import tomllib
from collections import Counter
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import xarray as xr

from modaltsb.case import Case, case_to_toml, default_case_text
from modaltsb.files import with_umask

__all__ = ["OutputPathError", "global_attrs", "case_title", "reduction_summary",
           "finalize", "check_output_path", "write_netcdf", "open_result", "command_line",
           "TIME_UNITS_ON_DISK"]

#: Units of the time coordinates in the file (CF §4.4: "<unit> since <epoch>").
TIME_UNITS_ON_DISK = "seconds since 1970-01-01 00:00:00"
_TIME_COMMENT = ("elapsed time since the start of the record (t = 0: the leading axle at x = "
                 "-analysis.run_in) [s]; the epoch of the units is "
                 "nominal (CF needs a reference time): modaltsb.open_result(path) or "
                 "xarray.open_dataset(path, decode_times=False) give seconds")
_TIME_COORDS = ("time", "psd_time")
_PSEUDO_FS = ("/proc", "/sys", "/dev")
_COMMAND: contextvars.ContextVar[str | None] = contextvars.ContextVar("modaltsb_command",
                                                                       default=None)


class OutputPathError(ValueError):
    """The output path cannot take a result file (checked before any work starts)."""


# --------------------------------------------------------------------------- provenance
@contextlib.contextmanager
def command_line(argv: list[str]):
    """Record ``argv`` as the command line that the ``history`` attribute names.

    Parameters
    ----------
    argv : list of str
        The command and its arguments (``["modaltsb", "run", "-o", "out.nc"]``).
    """
    token = _COMMAND.set(shlex.join(argv))
    try:
        yield
    finally:
        _COMMAND.reset(token)


def _history_line(method: str) -> str:
    stamp = datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    command = _COMMAND.get()
    if command is None:
        verb = "modes" if method == "modes" else "run"
        command = f"modaltsb.{verb}() from python {shlex.join(sys.argv)}".rstrip()
    return f"{stamp} {command}"


def _default_title() -> str:
    return tomllib.loads(default_case_text()).get("title", "")


def _plural(n: int, word: str) -> str:
    return f"{n} {word}" if n == 1 else f"{n} {word}s"


def _structure_text(case: Case) -> str:
    t, b, a = case.track, case.bridge, case.approach
    if t.kind == "rigid":
        return "rigid track (no structure)"
    spans = "span" if b.n_spans == 1 else "spans"
    text = f"{b.n_spans} × {b.span_length:g} m simply supported {spans}"
    text += " on slab track" if t.kind == "slab" else " without track (wheels on the girders)"
    if b.supports == "rigid":
        text += ", rigid supports"
    elif b.pier_height > 0 and b.n_spans > 1:
        text += f", elastic bearings on {b.pier_height:g} m piers"
    else:
        text += ", elastic bearings"
    if t.kind == "slab" and (a.length_before > 0 or a.length_after > 0):
        text += f", approaches {a.length_before:g} m / {a.length_after:g} m"
    return text


def _train_text(case: Case) -> str:
    cars = list(case.train.cars)
    counts = Counter(cars)
    parts = ", ".join(f"{n} {name}" for name, n in counts.items())
    return f"{_plural(len(cars), 'vehicle')} ({parts}) at {case.analysis.speed_kmh:g} km/h"


def case_title(case: Case, method: str) -> str:
    """What was run, in one line: method, spans, track, supports, train and speed.

    Built from the case's values (a user's own ``title`` other than the default case's
    stands in front), so overridden keys show.

    Parameters
    ----------
    case : Case
        The case.
    method : str
        ``modes``, ``deterministic``, ``pem``, ``monte_carlo``.

    Returns
    -------
    str
        E.g. ``"PEM random response: 9 × 32.5 m simply supported spans on slab track, …;
        8 vehicles (4 trailer, 4 motor) at 300 km/h; german_low spectrum, 4 components"``.
    """
    ir = case.irregularity
    what = {"modes": "natural frequencies",
            "deterministic": "deterministic run",
            "pem": "PEM random response",
            "monte_carlo": f"Monte Carlo, N = {case.analysis.n_samples}"}.get(method, method)
    text = f"{what}: {_structure_text(case)}"
    if method != "modes":
        text += f"; {_train_text(case)}"
    if method in ("pem", "monte_carlo"):
        text += (f"; {ir.spectrum} spectrum, {_plural(len(ir.components), 'component')}, "
                 f"wavelengths {ir.wavelength_min:g}-{ir.wavelength_max:g} m")
    elif method == "deterministic" and ir.profile:
        text += f"; measured profile {Path(ir.profile).name}"
    if case.title and case.title != _default_title():
        text = f"{case.title} ({text})"
    return text


def reduction_summary(case: Case) -> str:
    """The structural model in words (``[reduction]`` of the case).

    Parameters
    ----------
    case : Case
        The case.

    Returns
    -------
    str
        E.g. ``"unreduced FE model; system modes: none"``.
    """
    r = case.reduction
    if case.track.kind == "rigid":
        return "no structure (rigid track)"
    if r.method == "none":
        text = "unreduced FE model"
    else:
        text = f"Craig-Bampton: fixed-interface modes up to {r.cutoff_hz:g} Hz"
        if r.n_modes:
            text += f", at most {r.n_modes} per component"
        if r.enrichment != "none":
            text += f", {r.enrichment} enrichment ({', '.join(r.enrichment_directions)})"
    if r.system_modes == "truncated":
        text += (f"; system modes up to {r.system_cutoff_hz:g} Hz, {r.system_damping} "
                 f"damping, residual {r.system_residual}")
    else:
        text += "; system modes: none"
    return text


def global_attrs(case: Case, method: str) -> dict:
    """Global attributes of a result: conventions, provenance and the case as TOML.

    Parameters
    ----------
    case : Case
        The case that produced the result.
    method : str
        ``modes``, ``deterministic``, ``pem``, ``monte_carlo``.

    Returns
    -------
    dict
        Attributes for ``Dataset.attrs`` (``docs/results.md``).
    """
    from modaltsb import __version__

    attrs = {
        "Conventions": "CF-1.11",
        "title": case_title(case, method),
        "history": _history_line(method),
        "source": f"modaltsb {__version__} ({method}), Python {sys.version.split()[0]}, "
                  f"numpy {np.__version__}, xarray {xr.__version__}",
        "date_created": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "references": "modaltsb docs/results.md (names, dims, units of the variables)",
        "modaltsb_version": __version__,
        "method": method,
        "reduction": reduction_summary(case),
        "case": case_to_toml(case),
    }
    if method == "monte_carlo":
        attrs["seed"] = case.analysis.seed
    return attrs


# --------------------------------------------------------------------------- CF attributes
#: cell_methods of the statistics of a standard response, by suffix (longest first).
_STAT_CELL_METHODS = {
    "_sample_max": "time: maximum_absolute_value",
    "_peak": "time: maximum_absolute_value realization: mean",
    "_std": "time: point realization: standard_deviation",
    "_max": "time: maximum",
    "_psd": "psd_time: point realization: mean",
}
_STAT_SUFFIX = tuple(_STAT_CELL_METHODS)


def _cell_methods(name: str, da: xr.DataArray, random: bool, names) -> str | None:
    """CF cell_methods of a result variable from its name (None: not a statistic).

    A suffix counts only when the name without it is a variable of the result too (a
    standard response and its statistics): ``irregularity_psd`` is not a statistic."""
    suffix = next((s for s in _STAT_SUFFIX if name.endswith(s)), None)
    if suffix is not None:
        if name[:-len(suffix)] not in names:
            return None
        return _STAT_CELL_METHODS[suffix]
    if "time" in da.dims:
        return "time: point realization: mean" if random else "time: point"
    return None


def _default_long_name(name: str) -> str:
    return name.replace("_", " ")


def finalize(ds: xr.Dataset) -> xr.Dataset:
    """Complete the CF attributes of a result (in place; idempotent).

    Adds ``cell_methods`` to the statistics (``<name>_std``: ``time: point realization:
    standard_deviation``; ``_max``: ``time: maximum``; ``_peak``: ``time:
    maximum_absolute_value realization: mean``; ``_sample_max``: ``time:
    maximum_absolute_value``; responses in time: ``time: point``, and for random runs
    ``realization: mean``), a ``long_name`` where one is missing, ``units = "1"`` on
    integer and boolean variables without units (counts, indices, flags), the
    ``time_grid`` / ``wavenumber_grid`` summaries and a ``history`` line when there is none.

    Parameters
    ----------
    ds : xarray.Dataset
        A result of :func:`modaltsb.run` or :func:`modaltsb.modes`.

    Returns
    -------
    xarray.Dataset
        ``ds`` itself.
    """
    random = ds.attrs.get("method") in ("pem", "monte_carlo")
    for name, da in ds.variables.items():
        attrs = da.attrs
        attrs.setdefault("long_name", _default_long_name(str(name)))
        if da.dtype.kind in "iub" and "units" not in attrs:     # counts, indices, flags
            attrs["units"] = "1"
        if name not in ds.coords:
            cm = _cell_methods(str(name), da, random, ds.variables)
            if cm is not None:
                attrs.setdefault("cell_methods", cm)
    if "time" in ds.coords:
        t = ds["time"]
        t.attrs.setdefault("standard_name", "time")
        t.attrs.setdefault("axis", "T")
        if t.ndim == 1 and t.size:          # a sweep keeps a time per point (2-D)
            dt = ds.attrs.get("dt")
            text = (f"{t.size} output times from {float(t[0]):g} to {float(t[-1]):g} s")
            if dt is not None:
                text += f", time step {float(dt):g} s"
            if "integrator" in ds.attrs:
                text += f" ({ds.attrs['integrator']})"
            ds.attrs.setdefault("time_grid", text)
    if "n_wavenumbers" in ds.attrs:
        a, nan = ds.attrs, float("nan")
        ds.attrs.setdefault(
            "wavenumber_grid",
            f"{a['n_wavenumbers']} wavenumbers, {a.get('grid', '?')} grid, wavelengths "
            f"{a.get('wavelength_min', nan):g}-{a.get('wavelength_max', nan):g} m")
    if "history" not in ds.attrs:
        ds.attrs["history"] = _history_line(str(ds.attrs.get("method", "")))
    ds.attrs.setdefault("Conventions", "CF-1.11")
    return ds


def _encode(ds: xr.Dataset) -> xr.Dataset:
    """The dataset as written: no _FillValue on coordinates, CF time units."""
    out = ds.copy(deep=False)
    for name in list(out.variables):
        var = out.variables[name]
        var.attrs = dict(var.attrs)
        var.encoding = dict(var.encoding)
        if name in out.coords and var.dtype.kind in "iufcb":
            var.encoding["_FillValue"] = None
        if name in _TIME_COORDS and var.attrs.get("units") == "s":
            var.attrs["units"] = TIME_UNITS_ON_DISK
            var.attrs["calendar"] = "standard"
            var.attrs["units_metadata"] = "leap_seconds: none"
            var.attrs["comment"] = _TIME_COMMENT
    return out


def _decode(ds: xr.Dataset) -> xr.Dataset:
    for name in _TIME_COORDS:
        if name in ds.variables and ds[name].attrs.get("units") == TIME_UNITS_ON_DISK:
            attrs = ds[name].attrs
            attrs["units"] = "s"
            attrs.pop("calendar", None)
            attrs.pop("units_metadata", None)
            if attrs.get("comment") == _TIME_COMMENT:
                del attrs["comment"]
    return ds


# --------------------------------------------------------------------------- files
def check_output_path(path: str | Path, overwrite: bool = False) -> Path:
    """Check that a result file can be written at ``path``, before any work starts.

    The path must not be a directory, nor under /proc, /sys or /dev; an existing file is
    refused unless ``overwrite``; the nearest existing folder above it must be a folder in
    which a file can be created (tried with a probe file, removed at once).

    Parameters
    ----------
    path : str or Path
        The netCDF file to write.
    overwrite : bool
        Allow replacing an existing file.

    Returns
    -------
    Path
        The path.

    Raises
    ------
    OutputPathError
        Naming the path and what is wrong with it.
    """
    text = str(path)
    if not text.strip():
        raise OutputPathError("output file '': give a file name, e.g. result.nc")
    p = Path(path).expanduser()
    real = Path(os.path.realpath(p))
    for pseudo in _PSEUDO_FS:
        if real == Path(pseudo) or Path(pseudo) in real.parents:
            raise OutputPathError(f"output file {text!r}: {pseudo} is a system folder, not "
                                  "a place for result files")
    if p.is_dir():
        raise OutputPathError(f"output file {text!r} is a directory: give a file name, e.g. "
                              f"{str(p / 'result.nc')!r}")
    if p.exists() or p.is_symlink():
        if not p.is_file():
            raise OutputPathError(f"output file {text!r} exists and is not a regular file")
        if not overwrite:
            raise OutputPathError(f"output file {text!r} exists: use --force to overwrite it, "
                                  "or choose another name with -o")
    folder = p.absolute().parent
    while not folder.exists():
        if folder.is_symlink():
            raise OutputPathError(f"output file {text!r}: {str(folder)!r} is a broken link")
        folder = folder.parent
    if not folder.is_dir():
        raise OutputPathError(f"output file {text!r}: {str(folder)!r} is not a directory")
    try:
        fd, probe = tempfile.mkstemp(dir=folder, prefix=".modaltsb-probe-")
    except OSError as exc:
        raise OutputPathError(f"output file {text!r}: cannot create files in "
                              f"{str(folder)!r} ({exc.strerror})") from None
    os.close(fd)
    os.remove(probe)
    return p


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove_leftovers(folder: Path, name: str) -> list[Path]:
    """Remove ``.<name>.<pid>.part`` files of processes that no longer run and the
    ``tmp*.nc.part`` files of versions before 0.2 (their writer is gone)."""
    removed = []
    pattern = re.compile(rf"^\.{re.escape(name)}\.(\d+)\.part$")
    for f in folder.glob(f".{name}.*.part"):
        m = pattern.match(f.name)
        if m and not _alive(int(m.group(1))):
            f.unlink(missing_ok=True)
            removed.append(f)
    for f in folder.glob("tmp*.nc.part"):
        f.unlink(missing_ok=True)
        removed.append(f)
    return removed


def write_netcdf(ds: xr.Dataset, path: str | Path, overwrite: bool = True) -> Path:
    """Write a result to ``path`` atomically, with the user's umask.

    The path is checked first (:func:`check_output_path`); the data go to a hidden
    ``.<name>.<pid>.part`` in the same folder, which is then renamed to ``path``.  A
    leftover part file of a killed write is removed by the next write in that folder.
    ``ds`` is not modified: the written copy is completed by :func:`finalize` and its time
    coordinates carry CF units (``TIME_UNITS_ON_DISK``).

    Parameters
    ----------
    ds : xarray.Dataset
        The result.
    path : str or Path
        The netCDF file to write (missing folders are created).
    overwrite : bool
        Replace an existing file (the command line passes ``--force``).

    Returns
    -------
    Path
        The written file.

    Raises
    ------
    OutputPathError
        When the path cannot take the file.
    """
    path = check_output_path(path, overwrite)
    path.parent.mkdir(parents=True, exist_ok=True)
    _remove_leftovers(path.parent, path.name)
    tmp = path.parent / f".{path.name}.{os.getpid()}.part"
    out = ds.copy(deep=False)
    out.attrs = dict(ds.attrs)
    for name in out.variables:
        out.variables[name].attrs = dict(ds.variables[name].attrs)
    out = _encode(finalize(out))
    try:
        out.to_netcdf(tmp, engine="netcdf4")
        with_umask(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def open_result(path: str | Path) -> xr.Dataset:
    """Open a result file written by modaltsb (loaded into memory, file closed).

    Time coordinates come back as seconds from the start of the run (``units = "s"``),
    as :func:`modaltsb.run` returned them.

    Parameters
    ----------
    path : str or Path
        The netCDF file.

    Returns
    -------
    xarray.Dataset
        The result.

    Raises
    ------
    FileNotFoundError, IsADirectoryError
        When there is no such file.
    ValueError
        When the file is not netCDF or not a modaltsb result.
    """
    p = Path(path)
    if p.is_dir():
        raise IsADirectoryError(f"result file {str(p)!r} is a directory")
    if not p.is_file():
        raise FileNotFoundError(f"result file {str(p)!r} does not exist")
    try:
        with xr.open_dataset(p, engine="netcdf4", decode_times=False) as ds:
            ds = ds.load()
    except (OSError, ValueError) as exc:
        raise ValueError(f"result file {str(p)!r} is not a readable netCDF file ({exc})") \
            from None
    if "modaltsb_version" not in ds.attrs:
        raise ValueError(f"result file {str(p)!r} was not written by modaltsb (no "
                         "modaltsb_version attribute)")
    return _decode(ds)
