"""What the studies share: the small cases, the output folder, timed runs that keep their
warnings, Markdown tables, figures (matplotlib, imported when a figure is drawn) and the
command line (``--full``, ``-o``).

Every study writes into ``docs/results/<study>/`` (or the ``outdir`` it is given): a netCDF
file of its numbers, PNG figures and ``README.md`` with the question, the tables, the
figures and how the numbers were made.  Outputs of the small defaults say so in their first
lines: they exercise the code on a case that runs in seconds and answer nothing about the
paper's bridge.
"""

from __future__ import annotations

import argparse
import hashlib
import math
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import xarray as xr

import modaltsb
from modaltsb.case import case_to_toml
from modaltsb.convergence import measure

#: The repository's root and the folder of the study results.
ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "results"

#: One 10 m span between short slab-track approaches, 1.25 m fasteners, one trailer at
#: 200 km/h, Δt = 1 ms, one worker process: every structural part, seconds per run
#: (the ``ONE_SPAN`` case of the tests, on the unreduced FE model).
SMALL = {
    "bridge.n_spans": 1, "bridge.span_length": 10.0, "bridge.girder_elements": 4,
    "approach.length_before": 40.0, "approach.length_after": 10.0,
    "approach.segment_length": 10.0, "track.fastener_spacing": 1.25,
    "train.cars": ["trailer"], "analysis.run_in": 1.0, "analysis.speed_kmh": 200.0,
    "analysis.dt": 1e-3, "analysis.workers": 1,
}

#: A small PEM/Monte Carlo grid: the vertical profile on 4 wavenumbers of a log-wavelength
#: grid over 1-80 m, the irregular zone starting 0.5 m ahead of the leading axle (at
#: x = −run_in = −1 m) and tapered in over 3 m, so that σ grows from the first steps
#: (a shorter taper makes its own transient: g″ ∝ 1/taper²).
SMALL_RANDOM = {
    "irregularity.components": ["vertical"], "irregularity.n_wavenumbers": 4,
    "irregularity.grid": "log_wavelength", "irregularity.taper_length": 3.0,
    "irregularity.start": -0.5,
}

#: The paper's analysis on the default case (docs/random.md): PEM over the nine spans.
PAPER_PEM = {"analysis.method": "pem"}

#: Banner of the README of a small-default output.
SMALL_NOTE = ("**Small-default output**: made by `main()` with the study's small default "
              "(seconds, a one-span test case); it shows the layout of the results and "
              "answers nothing about the paper's bridge. `--full` runs the real case.")


#: The saved whole full runs of the studies (``run(saved=SAVED)``), one netCDF file per
#: case: a study reads back a run that it or another study made with the same case (the
#: default PEM of ``frequency_count`` is the PEM of ``pem_vs_monte_carlo``).  Not committed.
#: (``parameters`` keeps summaries of its runs in a committed folder of its own.)
SAVED = RESULTS / "runs"

#: Reduced components and structures shared by the studies run in one process (the tests
#: run them all in one): ``modaltsb.run``'s cache.
CACHE: dict = {}


@dataclass
class Run:
    """One timed run: result, wall time [s], peak memory [B], its warnings, and where a
    saved run was read back from (None for a run made now)."""

    result: xr.Dataset
    wall_time: float
    peak_memory: float
    warnings: list = field(default_factory=list)
    read_from: Path | None = None


def run(case, cache=None, saved=None, keep=None) -> Run:
    """Run a case, timed, keeping its warnings (one line each).

    With ``saved``, the result is also written to ``saved/<digest>.nc`` (the digest of the
    case's TOML text and of its profile file, if any; ``<digest>.<part>.nc`` for the part
    that ``keep`` makes), with its wall time, peak memory, warnings, the code that made it
    (:func:`code_identity`) and what part of the result it holds as attributes, and a
    later call with the same case, code and ``keep`` reads it back instead of running
    again (with the warnings it recorded, not said again): a long study that is stopped
    resumes from the runs it has finished.  A file of another case (a digest collision, an
    edited file), made by other code or another ``keep``, or unreadable is run again and
    overwritten.

    Parameters
    ----------
    case : modaltsb.Case
        The case.
    cache : mutable mapping, optional
        Reduced components reused between runs (default :data:`CACHE`).
    saved : path-like, optional
        Folder of saved runs (created).
    keep : callable, optional
        ``keep(result) -> Dataset``: the part of the result the study needs (it keeps the
        global attributes). It is what is saved and what is returned, for a run made now
        and for one read back alike, so that a study can keep a small summary of each
        long run where a whole result would be too large to commit.

    Returns
    -------
    Run
        ``wall_time`` and ``peak_memory`` of a saved run are those it was made with.
    """
    path = code = None
    part = _part(keep)
    if saved is not None:
        text = case_to_toml(case)
        key = hashlib.sha256(text.encode())
        if case.irregularity.profile:            # the profile's numbers, not only its path
            key.update(Path(case.irregularity.profile).read_bytes())
        # a part has its own file: a summary never overwrites the whole run of its case
        tag = "" if keep is None else "." + hashlib.sha256(part.encode()).hexdigest()[:8]
        path = Path(saved) / f"{key.hexdigest()[:20]}{tag}.nc"
        code = code_identity()
        got = _read_saved(path, text, code, part)
        if got is not None:
            return got
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        m = measure(lambda: modaltsb.run(case, CACHE if cache is None else cache))
    for w in caught:
        if not issubclass(w.category, modaltsb.case.CaseWarning):
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    said = [" ".join(str(w.message).split()) for w in caught]
    result = m.result if keep is None else keep(m.result)
    if path is not None:
        from modaltsb.results import write_netcdf

        path.parent.mkdir(parents=True, exist_ok=True)
        ds = result.copy()
        ds.attrs.update({"study_wall_time": m.wall_time, "study_peak_memory": m.peak_memory,
                         "study_warnings": "\n".join(said), "study_code": code,
                         "study_part": part})
        write_netcdf(ds, path, overwrite=True)
    return Run(result, m.wall_time, m.peak_memory, said)


def saved_folder(full: bool, saved=None, default=None):
    """The folder of saved runs a study uses: ``saved``, else ``default`` (:data:`SAVED`
    when not given) for a full run and none for a small default."""
    return saved if saved is not None or not full else (SAVED if default is None else default)


def read_back(runs) -> str:
    """"label: history" of each (label, Run) read back from a saved run, "; "-joined, or
    "none"."""
    return "; ".join(f"{label}: {r.result.attrs.get('history', 'no history')}"
                     for label, r in runs if r.read_from is not None) or "none"


def _part(keep) -> str:
    """What a saved run holds: ``"whole"``, or the name of ``run``'s ``keep`` with a digest
    of its source (an edited ``keep`` does not read back what the old one saved)."""
    if keep is None:
        return "whole"
    import inspect

    # not the module's name: it is "__main__" when the study runs as a script
    name = getattr(keep, "__qualname__", None) or repr(keep)
    try:
        source = inspect.getsource(keep)
    except (OSError, TypeError):
        source = repr(keep)
    return f"{name} {hashlib.sha256(source.encode()).hexdigest()[:12]}"


def _read_saved(path: Path, text: str, code: str, part: str = "whole") -> Run | None:
    """The saved run at ``path`` when it holds the case ``text`` made by the code ``code``
    and the part ``part`` of its result (with the warnings it recorded), else None
    (missing, unreadable, another case, code or part)."""
    if not path.is_file():
        return None
    try:
        ds = modaltsb.open_result(path)
    except (OSError, ValueError, KeyError):
        return None                               # unreadable: run again and overwrite
    a = ds.attrs
    if (a.get("case") != text or a.get("study_code") != code
            or a.get("study_part", "whole") != part):
        return None
    said = [w for w in str(a.get("study_warnings", "")).split("\n") if w]
    return Run(ds, float(a["study_wall_time"]), float(a["study_peak_memory"]), said, path)


def code_identity(package=None) -> str:
    """The code a saved run is made with: the package version and a digest of the files of
    the package that runs (``modaltsb/``: its modules and data files; ``__pycache__`` and
    compiled files left out).  It follows the code itself, not a git commit: a commit of
    docs or studies alone keeps the saved runs, while any edit of the package, committed or
    not, and any new or removed file in it, makes them be run again.  No git is needed.

    Parameters
    ----------
    package : path-like, optional
        The package directory (default the ``modaltsb`` that is imported).

    Returns
    -------
    str
        ``"modaltsb <version>, package <digest>"``.
    """
    import os

    top = Path(modaltsb.__file__).parent if package is None else Path(package)
    digest = hashlib.sha256()
    files = []
    for here, dirs, names in os.walk(top):
        dirs[:] = [d for d in dirs if d != "__pycache__"]
        files += [Path(here) / n for n in names if not n.endswith((".pyc", ".pyo"))]
    for path in sorted(files, key=lambda f: f.relative_to(top).as_posix()):
        try:
            body = (b"link " + os.fsencode(os.readlink(path)) if path.is_symlink()
                    else path.read_bytes())
        except OSError as err:                   # unreadable: its name and the error
            body = f"unreadable {type(err).__name__}".encode()
        name = os.fsencode(path.relative_to(top).as_posix())
        for part in (name, body):                # length-prefixed: no two lists alike
            digest.update(len(part).to_bytes(8, "little") + part)
    return f"modaltsb {modaltsb.__version__}, package {digest.hexdigest()[:16]}"


def command(script: str, full: bool, overrides=None) -> str:
    """The command line that makes a study's output: ``python studies/<script>.py``,
    ``--full`` and one ``--set KEY=VALUE`` per override."""
    sets = "".join(f" --set {k}={v}" for k, v in as_overrides(overrides).items())
    return f"python studies/{script}.py" + (" --full" if full else "") + sets


def folder(study: str, outdir=None) -> Path:
    """The output folder of a study (created): ``outdir`` or ``docs/results/<study>``."""
    p = Path(outdir) if outdir is not None else RESULTS / study
    p.mkdir(parents=True, exist_ok=True)
    return p


def as_overrides(overrides) -> dict:
    """Dotted keys from a dict or from ``KEY=VALUE`` strings (values parsed as TOML)."""
    from modaltsb.case import parse_override

    if overrides is None:
        return {}
    if isinstance(overrides, dict):
        return dict(overrides)
    return dict(parse_override(text) for text in overrides)


def load(full: bool, small: dict, full_overrides: dict | None = None, extra=None):
    """The study's case: the default case with ``full_overrides`` (``full``) or the
    small case ``small``, then ``extra`` (:func:`as_overrides`)."""
    over = dict(full_overrides or {}) if full else dict(small)
    over.update(as_overrides(extra))
    return modaltsb.load_case(overrides=over)


def max_abs(da: xr.DataArray, keep=()) -> xr.DataArray:
    """max |da| over every dim not in ``keep`` (NaN-aware)."""
    return abs(da).max([d for d in da.dims if d not in keep], skipna=True)


def sup_error(a: xr.DataArray, ref: xr.DataArray) -> float:
    """max over all dims |a − ref| / max |ref| [1] (NaN-aware); NaN for a zero reference."""
    r = np.asarray(ref.transpose(*a.dims).values, float)
    den = np.nanmax(np.abs(r)) if np.isfinite(r).any() else 0.0
    if not den > 0:
        return math.nan
    return float(np.nanmax(np.abs(np.asarray(a.values, float) - r)) / den)


def random_responses(ds: xr.Dataset, exclude=()) -> list:
    """The standard responses of a random result whose σ rises above the round-off floor
    of their unit (not zero by symmetry), in the order of ``STANDARD_RESPONSES``.

    Raises ValueError when there is none: the run ended before the wheels reached the
    irregular zone."""
    from modaltsb.convergence import ROUNDOFF_FLOOR, STANDARD_RESPONSES

    names = [r for r in STANDARD_RESPONSES if f"{r}_std" in ds and r not in exclude
             and np.nanmax(ds[f"{r}_std"].values)
             > ROUNDOFF_FLOOR.get(ds[f"{r}_std"].attrs.get("units", ""), 0.0)]
    if not names:
        raise ValueError("no response has a sigma above the round-off floor: the run ends "
                         "before the wheels reach the irregular zone (irregularity.start); "
                         "lengthen analysis.duration")
    return names


def md_table(header: list, rows: list) -> str:
    """A Markdown table (cells formatted by :func:`cell`)."""
    lines = ["| " + " | ".join(str(h).replace("|", "\\|") for h in header) + " |",
             "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(c) for c in r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def cell(x) -> str:
    """A table cell: floats to 4 significant digits, NaN as a dash."""
    if isinstance(x, (float, np.floating)):
        if not np.isfinite(x):
            return "—" if np.isnan(x) else ("∞" if x > 0 else "−∞")
        return f"{x:.4g}"
    return str(x).replace("|", "\\|")


def write_readme(out: Path, title: str, question: str, full: bool, sections: list,
                 command: str) -> Path:
    """``README.md`` of a study: title, question, the small-default banner, sections
    (heading, text) and the command that made it."""
    parts = [f"# {title}", "", f"**Question.** {question}", ""]
    if not full:
        parts += [SMALL_NOTE, ""]
    for heading, text in sections:
        parts += [f"## {heading}", "", text.rstrip("\n"), ""]
    parts += ["## How this was made", "", f"    {command}", "",
              f"modaltsb {modaltsb.__version__}, {time.strftime('%Y-%m-%d')}.", ""]
    path = out / "README.md"
    path.write_text("\n".join(parts), encoding="utf-8")
    return path


def write_dataset(ds: xr.Dataset, path: Path, case_=None) -> Path:
    """Write a study dataset as netCDF (modaltsb attributes; the case when given)."""
    from modaltsb.results import global_attrs, write_netcdf

    ds = ds.copy()
    if case_ is not None:
        ds.attrs = {**global_attrs(case_, case_.analysis.method), **ds.attrs}
    ds.attrs.setdefault("modaltsb_version", modaltsb.__version__)
    return write_netcdf(ds, path, overwrite=True)


def figure(size=(8.0, 4.8)):
    """A matplotlib Figure without pyplot (saved through the Agg canvas)."""
    from matplotlib.figure import Figure

    return Figure(figsize=size, layout="constrained")


#: Resolution of the PNG files [dots per inch]: full runs, small defaults (kept small so
#: that the committed small-default outputs stay small).
DPI_FULL, DPI_SMALL = 110, 60


def save(fig, path: Path, full: bool = False) -> Path:
    """Save a figure as PNG (:data:`DPI_FULL` or :data:`DPI_SMALL`)."""
    fig.savefig(path, dpi=DPI_FULL if full else DPI_SMALL)
    return path


def plots_module():
    """``modaltsb.post.plots`` when it is installed with matplotlib, else None."""
    try:
        import matplotlib  # noqa: F401

        from modaltsb.post import plots
    except ImportError:
        return None
    return plots


def parser(doc: str, sweep: bool = False) -> argparse.ArgumentParser:
    """The command line of a study: ``--full``, ``-o DIR`` and ``--set KEY=VALUE``; with
    ``sweep`` (the studies that run through ``modaltsb.sweep``) also ``--folder DIR`` and
    ``--workers N``."""
    p = argparse.ArgumentParser(description=doc.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--full", action="store_true",
                   help="the real default case (long: minutes to hours; see the docstring)")
    p.add_argument("-o", "--outdir", help="output folder (default docs/results/<study>)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="override a case key (repeatable), after the "
                                             "study's own")
    if sweep:
        p.add_argument("--folder", help="sweep folder: a file per finished point; rerunning "
                                        "with it resumes (default: a temporary folder)")
        p.add_argument("--workers", type=int, help="worker processes (default: the cores)")
    return p


def done(out: Path, files: list) -> None:
    """Print where the study wrote its files."""
    print(f"# wrote {len(files)} files to {out}:", file=sys.stdout)
    for f in files:
        print(f"#   {Path(f).name}")
