"""The ``modaltsb`` command line.

Verbs (``modaltsb VERB --help`` shows each with an example)::

    modaltsb run [CASE | --from OUT.nc] [--set KEY=VALUE ...] [-o OUT.nc] [--force]
                 [--cache DIR] [-q]
    modaltsb describe [CASE | --from OUT.nc] [--set KEY=VALUE ...]
    modaltsb modes [CASE] [--set KEY=VALUE ...] [--full] [-n N] [-o OUT.nc] [--force]
    modaltsb init [PATH] [--force]
    modaltsb report OUT.nc [--format text|markdown|csv|html] [-o PATH] [--force]
    modaltsb plot OUT.nc [--response NAME ...] [-o DIR] [--compare OTHER.nc]
    modaltsb export OUT.nc --format csv|xlsx [-o PATH] [--time] [--force]
    modaltsb convergence CASE (--cutoff LIST | --modes LIST) [--reference none|finest]
                         [-o OUT.nc]
    modaltsb sweep CASE --param KEY=SPEC [--param ...] [--workers N | --scheduler ADDRESS]
                   [-o OUT.nc] [--resume DIR]

``CASE`` is a TOML case file merged over the embedded default case (omit it for the
default case); ``--set`` applies dotted overrides whose values are parsed as TOML.
Exit status: 0 success; 2 bad input (one line on standard error, before any work starts:
the case, the output path, a memory estimate above what the machine has); 1 a run that
failed (``SolverError``) or an internal error.  ``--debug`` (before or after the verb)
adds the traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
import time
import tomllib
import traceback
import warnings
from pathlib import Path

from modaltsb.case import CaseWarning, dotted_overrides, load_case, parse_override
from modaltsb.errors import CaseError, ModelError, SolverError
from modaltsb.results import OutputPathError, check_output_path

__all__ = ["main", "UsageError", "case_template"]

class UsageError(ValueError):
    """Bad input found by the command line itself (exit status 2)."""


_BAD_INPUT = (CaseError, ModelError, OutputPathError, UsageError)


# --------------------------------------------------------------------------- parser
_EXAMPLES = {
    "run": """examples:
  modaltsb run -o default.nc                      the default case
  modaltsb run case.toml --set analysis.speed_kmh=250 -o v250.nc
  modaltsb run --set analysis.method=pem --cache ~/.cache/modaltsb -o pem.nc
  modaltsb run --from default.nc -o again.nc      re-run the case stored in a result""",
    "describe": """examples:
  modaltsb describe                               the default case: sizes, time, memory
  modaltsb describe case.toml --set analysis.method=pem""",
    "modes": """examples:
  modaltsb modes --full                           the bridge's frequencies, FE beside
  modaltsb modes --set bridge.n_spans=1 -n 10 -o modes.nc""",
    "init": """examples:
  modaltsb init my-case.toml                      every key with its unit and range
  modaltsb init -                                 the same on standard output""",
    "report": """examples:
  modaltsb report default.nc                      summary and verdicts as text
  modaltsb report default.nc --format html -o default.html""",
    "plot": """examples:
  modaltsb plot default.nc -o figures
  modaltsb plot pem.nc --response girder_acc_z --compare mc.nc -o figures""",
    "export": """examples:
  modaltsb export default.nc --format xlsx -o default.xlsx
  modaltsb export default.nc --format csv --time -o tables/default.csv""",
}


def _sub(sub, name: str, help_: str, description: str) -> argparse.ArgumentParser:
    p = sub.add_parser(name, help=help_, description=description, epilog=_EXAMPLES[name],
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="show the traceback of an error")
    return p


def _case_args(p: argparse.ArgumentParser, from_: bool = True) -> None:
    p.add_argument("case", nargs="?", metavar="CASE",
                   help="TOML case file (default: the embedded default case)")
    if from_:
        p.add_argument("--from", dest="from_result", metavar="OUT.nc",
                       help="take the case from a result file's case attribute")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="override a case key (repeatable)")


def _parser() -> argparse.ArgumentParser:
    from modaltsb import __version__

    p = argparse.ArgumentParser(prog="modaltsb",
                                description="Modal train-slab track-bridge dynamics: runs, "
                                            "estimates, modes, reports, figures, exports.",
                                epilog="modaltsb VERB --help shows each verb with examples")
    p.add_argument("--debug", action="store_true", help="show the traceback of an error")
    p.add_argument("--version", action="version", version=f"modaltsb {__version__}",
                   help="the modaltsb version")
    sub = p.add_subparsers(dest="verb", required=True, metavar="VERB")

    r = _sub(sub, "run", "run a case (analysis.method) and write the result file",
             "Run a case and write its result as netCDF. The output path is checked and "
             "the time and memory are estimated before any work starts; a run whose "
             "memory would exceed what the machine has is refused unless --force.")
    _case_args(r)
    r.add_argument("-o", "--output", metavar="OUT.nc",
                   help="result file (default: modaltsb-default.nc for the default case, "
                        "CASE.nc for a case file, OUT-rerun.nc for --from)")
    r.add_argument("--force", action="store_true",
                   help="overwrite an existing result file; run despite the memory estimate")
    r.add_argument("--cache", metavar="DIR",
                   help="keep reduced components and system modes in this folder and reuse "
                        "them in later runs of the same structure")
    r.add_argument("-q", "--quiet", action="store_true",
                   help="no estimate and no progress bar on standard error")

    d = _sub(sub, "describe", "the model and the estimated cost of a run, without running it",
             "Describe a case without running it: components, DOFs and coordinates, modes "
             "kept, the train, time steps, columns, and the estimated time and memory "
             "(docs/getting-started.md, How long will it take).")
    _case_args(d)

    m = _sub(sub, "modes", "natural frequencies of the (reduced) structure",
             "The first natural frequencies of the structure with the dominant motion of "
             "each mode.")
    _case_args(m, from_=False)
    m.add_argument("--full", action="store_true",
                   help="also solve the unreduced model and show the relative error")
    m.add_argument("-n", "--n-modes", type=int, default=20, help="number of modes (20)")
    m.add_argument("-o", "--output", help="write the dataset to this netCDF file")
    m.add_argument("--force", action="store_true", help="overwrite an existing file")

    i = _sub(sub, "init", "write the default case as a commented TOML file to start from",
             "Write the default case with every key, its unit, its allowed values and its "
             "source, and the keys where the paper's analysis differs from the default "
             "marked 'paper:'. The written file loads back to the default case.")
    i.add_argument("path", nargs="?", default="modaltsb-case.toml", metavar="PATH",
                   help="file to write (default modaltsb-case.toml; - for standard output)")
    i.add_argument("--force", action="store_true", help="overwrite an existing file")

    rp = _sub(sub, "report", "the summary and the verdicts of a result file",
              "The case summary and the verdicts against the standards of a result file.")
    rp.add_argument("result", metavar="OUT.nc", help="a result file of modaltsb run")
    rp.add_argument("--format", choices=("text", "markdown", "csv", "html"), default="text",
                    help="text (default), markdown, csv or a self-contained html page")
    rp.add_argument("-o", "--output", metavar="PATH",
                    help="write here (default: standard output; html: OUT-report.html)")
    rp.add_argument("--force", action="store_true", help="overwrite an existing file")

    pl = _sub(sub, "plot", "figures of a result file (PNG)",
              "Figures of a result file: envelopes, sigma(t), PSD maps, comparisons.")
    pl.add_argument("result", metavar="OUT.nc", help="a result file of modaltsb run")
    pl.add_argument("--response", action="append", default=[], metavar="NAME",
                    help="a standard response to plot (repeatable; default: all)")
    pl.add_argument("-o", "--output", default=".", metavar="DIR",
                    help="folder for the figures (default: the current folder)")
    pl.add_argument("--compare", metavar="OTHER.nc",
                    help="a second result to overlay (e.g. Monte Carlo over PEM)")
    pl.add_argument("--kind", action="append", default=[],
                    choices=["envelope", "std", "epsd", "compare", "sweep", "convergence"],
                    help="only these kinds of figure (repeatable; default: every kind that "
                         "applies, docs/figures.md)")

    ex = _sub(sub, "export", "the summary tables (and time histories) as CSV or XLSX",
              "Export the summary tables of a result file, and on request its time "
              "histories, as CSV files or one XLSX workbook.")
    ex.add_argument("result", metavar="OUT.nc", help="a result file of modaltsb run")
    ex.add_argument("--format", choices=("csv", "xlsx"), required=True, help="csv or xlsx")
    ex.add_argument("-o", "--output", metavar="PATH",
                    help="file to write (default: OUT.csv or OUT.xlsx)")
    ex.add_argument("--time", action="store_true", help="also export the time histories")
    ex.add_argument("--force", action="store_true", help="overwrite existing files")

    from modaltsb.convergence import add_parser as add_convergence
    from modaltsb.sweep.command import add_parser as add_sweep
    add_convergence(sub)                         # modaltsb convergence (docs/convergence.md)
    add_sweep(sub)                               # modaltsb sweep (docs/sweep.md)
    return p


# --------------------------------------------------------------------------- helpers
def _open(path: str):
    """A result file, or a one-line UsageError."""
    from modaltsb.results import open_result

    try:
        return open_result(path)
    except (OSError, ValueError) as exc:
        raise UsageError(str(exc)) from None


def _load(args):
    """The case of ``args``: CASE or --from OUT.nc, then --set."""
    source = getattr(args, "from_result", None)
    if source is None:
        return load_case(args.case, args.overrides)
    if args.case is not None:
        raise UsageError(f"give a case file or --from, not both (got {args.case!r} and "
                         f"--from {source!r})")
    ds = _open(source)
    if "case" not in ds.attrs:
        raise UsageError(f"result file {source!r} holds no case attribute to re-run")
    try:
        data = tomllib.loads(ds.attrs["case"])
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"the case attribute of {source!r} is not TOML ({exc})") from None
    overrides = dotted_overrides(data)
    for text in args.overrides:
        k, v = parse_override(text)
        overrides[k] = v
    return load_case(overrides=overrides)


def _default_output(args) -> Path:
    if getattr(args, "from_result", None):
        return Path(Path(args.from_result).stem + "-rerun.nc")
    if args.case:
        return Path(Path(args.case).stem + ".nc")
    return Path("modaltsb-default.nc")


def _check_folder(path: str) -> Path:
    """A folder for output files: existing and writable, or creatable."""
    p = Path(path).expanduser()
    if p.exists() and not p.is_dir():
        raise UsageError(f"output folder {path!r} is a file")
    check_output_path(p / ".modaltsb-folder-check", overwrite=True)
    return p


def _write_text(text: str, path: str | Path, force: bool) -> Path:
    p = check_output_path(path, force)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text, encoding="utf-8")
    return p


@contextlib.contextmanager
def _one_line_warnings():
    """Warnings as one ``modaltsb: warning: ...`` line on stderr."""
    def show(message, category, filename, lineno, file=None, line=None):
        text = " ".join(str(message).split())
        print(f"modaltsb: warning: {text}", file=sys.stderr, flush=True)

    old = warnings.showwarning
    warnings.showwarning = show
    try:
        yield
    finally:
        warnings.showwarning = old


class _Progress:
    """``progress(step, total)`` as a tqdm bar with ETA on a terminal (nothing off one).

    Without tqdm installed, a line with the share done and the ETA every 10 %."""

    def __init__(self, enabled: bool, label: str):
        self.enabled, self.label = enabled, label
        self.bar, self.shown, self.t0 = None, -1, time.perf_counter()

    def __call__(self, step: int, total: int) -> None:
        if not self.enabled or total <= 0:
            return
        if self.bar is None:
            try:
                from tqdm import tqdm
            except ImportError:
                self.bar = False
            else:
                try:                               # a pseudo-terminal may report 0 columns
                    wide = os.get_terminal_size(sys.stderr.fileno()).columns > 0
                except (OSError, ValueError):
                    wide = False
                self.bar = tqdm(total=total, desc=self.label, unit="step", file=sys.stderr,
                                dynamic_ncols=wide, ncols=None if wide else 80,
                                nrows=None if wide else 20,
                                mininterval=0.5, smoothing=0.05)
        if self.bar is False:
            tenth = (10 * step) // total
            if tenth > self.shown:
                self.shown = tenth
                el = time.perf_counter() - self.t0
                eta = el * (total - step) / step if step else math.nan
                print(f"modaltsb: {self.label}: step {step}/{total} ({10 * tenth} %), "
                      f"{el:.0f} s, ETA {eta:.0f} s", file=sys.stderr, flush=True)
            return
        if self.bar.total != total:
            self.bar.total = total
        self.bar.update(step - self.bar.n)

    def close(self) -> None:
        if self.bar:
            self.bar.close()


def _check_memory(memory: float, memory_parts: dict, force: bool, what: str = "run") -> None:
    from modaltsb.estimate import available_memory, format_bytes

    avail = available_memory()
    if memory > avail and not force:
        parts = ", ".join(f"{k} {format_bytes(v)}" for k, v in memory_parts.items()
                          if v >= 0.05 * memory)
        raise UsageError(f"this {what} would need about {format_bytes(memory)} of memory "
                         f"({parts}; an estimate, modaltsb describe) and this machine has "
                         f"{format_bytes(avail)} available: make the model smaller or "
                         "coarser, or use --force to try anyway")


def _summary(ds, elapsed: float) -> str:
    """The summary printed after a run: the report's text, else the extreme values."""
    try:
        from modaltsb.post.report import report
    except ImportError:
        report = None
    if report is not None:
        try:
            return report(ds, "text").rstrip("\n")
        except Exception as exc:                         # the result is written already
            warnings.warn(f"the report failed ({type(exc).__name__}: {exc}); the extreme "
                          "values follow", stacklevel=2)
    lines = [f"# {ds.attrs.get('title', '')}",
             f"# {ds.attrs.get('method', '')}, dt = {ds.attrs.get('dt', float('nan')):.3g} s, "
             f"{ds.sizes.get('time', 0)} times, {elapsed:.1f} s",
             f"{'response':24s} {'min':>12s} {'max':>12s}  unit"]
    for name, da in ds.data_vars.items():
        if "time" in da.dims and not str(name).endswith("_std"):
            lines.append(f"{name:24s} {float(da.min()):12.4g} {float(da.max()):12.4g}  "
                         f"{da.attrs.get('units', '')}")
    return "\n".join(lines)


# --------------------------------------------------------------------------- verbs
def _run(args) -> int:
    from modaltsb.estimate import available_memory, estimate
    from modaltsb.results import finalize, write_netcdf
    from modaltsb.run import check_case, run

    case = _load(args)
    out = Path(args.output) if args.output else _default_output(args)
    check_output_path(out, args.force)
    cache = None
    if args.cache:
        from modaltsb.cache import DiskCache
        cache = DiskCache(args.cache)
    with warnings.catch_warnings():            # run() repeats the checks with the warnings
        warnings.simplefilter("ignore", CaseWarning)
        check_case(case)
    est = estimate(case)
    _check_memory(est.memory, est.memory_parts, args.force)
    if not args.quiet and (est.time_s >= 10.0 or est.memory >= 1e9):
        print("modaltsb: estimate (docs/getting-started.md):", file=sys.stderr)
        for line in est.lines(available_memory()):
            print(f"  {line}", file=sys.stderr)
    label = {"deterministic": "deterministic", "pem": f"PEM, {est.n_columns} columns",
             "monte_carlo": f"Monte Carlo, N = {case.analysis.n_samples}"}[case.analysis.method]
    progress = _Progress(not args.quiet and sys.stderr.isatty(), label)
    t0 = time.perf_counter()
    try:
        ds = run(case, cache, progress=progress)
    finally:
        progress.close()
    elapsed = time.perf_counter() - t0
    finalize(ds)
    _attach_verdicts(ds)
    try:
        written = write_netcdf(ds, out, overwrite=args.force)
    except OutputPathError as exc:            # the path went bad during the run: keep it
        stamp = time.strftime("%Y%m%dT%H%M%S")
        written = write_netcdf(ds, out.with_name(f"{out.stem}-{stamp}{out.suffix or '.nc'}"))
        warnings.warn(f"{exc}; wrote {written} instead", stacklevel=2)
    print(_summary(ds, elapsed))
    print(f"# wrote {written} ({elapsed:.1f} s)")
    return 0


def _describe(args) -> int:
    from modaltsb.estimate import available_memory, estimate
    from modaltsb.results import case_title, reduction_summary
    from modaltsb.run import check_case

    case = _load(args)
    check_case(case)
    est = estimate(case, count_modes=True)
    print(f"# {case_title(case, case.analysis.method)}")
    print(f"# reduction: {reduction_summary(case)}")
    print("\n".join(est.lines(available_memory())))
    return 0


def _modes(args) -> int:
    from modaltsb.estimate import structure_memory
    from modaltsb.modes import modes
    from modaltsb.results import write_netcdf

    case = _load(args)
    if args.output:
        check_output_path(args.output, args.force)
    if case.track.kind == "rigid":
        raise UsageError("track.kind = 'rigid': there is no structure to compute modes of")
    parts = structure_memory(case)
    _check_memory(sum(parts.values()), parts, args.force, "modes computation")
    t0 = time.perf_counter()
    ds = modes(case, n_modes=args.n_modes, full=args.full)
    elapsed = time.perf_counter() - t0
    print(f"# {case.title}")
    print(f"# reduction: {case.reduction.method}; coordinates {int(ds.n_dofs_reduced)} "
          f"(unreduced FE model {int(ds.n_dofs_full)} DOFs)")
    for k in ds.component.values:
        c = ds.sel(component=k)
        print(f"# {k:8s} x{int(c.component_count):3d}: {int(c.component_dofs)} DOFs -> "
              f"{int(c.component_modes)} modes + {int(c.component_enrichment)} enrichment + "
              f"{int(c.component_interface)} interface")
    head = f"{'mode':>4}  {'f [Hz]':>10}"
    if args.full:
        head += f"  {'f_full [Hz]':>11}  {'rel. error':>10}"
    print(head + "  dominant motion")
    for i in range(ds.sizes["mode"]):
        line = f"{int(ds.mode[i]):4d}  {float(ds.frequency[i]):10.4f}"
        if args.full:
            line += (f"  {float(ds.frequency_full[i]):11.4f}"
                     f"  {float(ds.relative_error[i]):10.2e}")
        print(line + f"  {ds.label.values[i]}")
    print(f"# computed in {elapsed:.1f} s")
    if args.output:
        write_netcdf(ds, args.output, overwrite=args.force)
        print(f"# wrote {args.output}")
    return 0


def _init(args) -> int:
    text = case_template()
    if args.path == "-":
        sys.stdout.write(text)
        return 0
    p = _write_text(text, args.path, args.force)
    print(f"# wrote {p}: the default case with every key; edit it, then "
          f"modaltsb describe {p} and modaltsb run {p}")
    return 0


def _post(module: str, name: str):
    """A function of modaltsb.post, or a one-line error naming what is missing."""
    import importlib

    try:
        return getattr(importlib.import_module(f"modaltsb.post.{module}"), name)
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.startswith("modaltsb"):
            raise RuntimeError(f"this installation has no modaltsb.post.{module}") from None
        raise UsageError(_missing(exc.name)) from None


def _missing(package: str | None) -> str:
    extra = {"matplotlib": "plot", "openpyxl": "xlsx"}.get(package or "")
    hint = (f" (pip install 'modaltsb[{extra}]' or pip install {package})" if extra
            else f" (pip install {package})")
    return f"this needs the Python package {package!r}, which is not installed{hint}"


def _attach_verdicts(ds) -> None:
    """The verdicts into the result's attributes (``verdicts``, ``verdict_summary``) when
    they can be formed; a result without them is still written."""
    try:
        from modaltsb.post.verdicts import attach_verdicts
        attach_verdicts(ds)
    except (ImportError, ValueError, KeyError) as exc:
        warnings.warn(f"verdicts not stored in the file: {exc}", stacklevel=2)


def _call_post(fn, *a, **k):
    try:
        return fn(*a, **k)
    except ModuleNotFoundError as exc:
        if exc.name and not exc.name.startswith("modaltsb"):
            raise UsageError(_missing(exc.name)) from None
        raise
    except ImportError as exc:                    # an optional package, named by the module
        raise UsageError(str(exc)) from None
    except (ValueError, TypeError) as exc:        # a request the result cannot serve
        raise UsageError(str(exc)) from None


def _report(args) -> int:
    ds = _open(args.result)
    report = _post("report", "report")
    text = _call_post(report, ds, args.format)
    path = args.output
    if path is None and args.format == "html":
        path = Path(args.result).with_name(Path(args.result).stem + "-report.html").name
    if path is None:
        sys.stdout.write(text.rstrip("\n") + "\n")
        return 0
    print(f"# wrote {_write_text(text, path, args.force)}")
    return 0


def _plot(args) -> int:
    ds = _open(args.result)
    other = _open(args.compare) if args.compare else None
    outdir = _check_folder(args.output)
    plot = _post("plots", "plot")
    paths = _call_post(plot, ds, responses=args.response or None, outdir=outdir, other=other,
                       kinds=args.kind or None)
    for p in paths:
        print(f"# wrote {p}")
    return 0


def _export_targets(path: Path, format: str, time_histories: bool) -> list[Path]:
    """The files :func:`modaltsb.post.export.export` writes for ``path`` (that exist now,
    for the time histories, whose families depend on the result)."""
    if format == "xlsx":
        return [path if path.suffix.lower() == ".xlsx" else path.with_name(path.name + ".xlsx")]
    stem = path.with_suffix("") if path.suffix.lower() == ".csv" else path
    out = [stem.with_name(f"{stem.name}_{t}.csv") for t in ("case", "verdicts", "summary")]
    if time_histories:
        out += sorted(stem.parent.glob(f"{stem.name}_time_*.csv"))
    return out


def _export(args) -> int:
    ds = _open(args.result)
    path = Path(args.output) if args.output else \
        Path(Path(args.result).stem + "." + args.format)
    for target in _export_targets(path, args.format, args.time):
        check_output_path(target, args.force)
    export = _post("export", "export")
    paths = _call_post(export, ds, path, args.format, time_histories=args.time)
    for p in paths:
        print(f"# wrote {p}")
    return 0


def _convergence(args) -> int:
    from modaltsb.convergence import main as convergence_main
    return convergence_main(args)


def _sweep(args) -> int:
    from modaltsb.sweep.command import main as sweep_main
    return sweep_main(args)


_VERBS = {"run": _run, "describe": _describe, "modes": _modes, "init": _init,
          "report": _report, "plot": _plot, "export": _export,
          "convergence": _convergence, "sweep": _sweep}


# --------------------------------------------------------------------------- init
#: The paper's analysis (issue 10, docs/random.md): key → (value, why).  ``init`` marks the
#: keys where the default case differs.  It runs on the unreduced FE model, the default:
#: the system modes (``reduction.system_modes = "truncated"``) are slower on the default
#: case and carry a σ error of 4.5–7 % (docs/random.md), so they are not marked.
PAPER = {
    "analysis.method": ("pem", "the paper's analysis is the pseudo-excitation method"),
    "analysis.speed_kmh": (300.0, "the paper's train speed"),
    "bridge.n_spans": (9, "the paper's nine spans"),
    "track.kind": ("slab", "the paper's CRTS slab track"),
    "irregularity.spectrum": ("german_low", "the paper's German low-interference spectrum"),
    "irregularity.components": (["vertical", "alignment", "cross_level", "gauge"],
                                "all four components, as the paper"),
}

#: Rules that tie several keys together (modaltsb.case and modaltsb.run check them).
_RULES = {
    "track.rayleigh_band_hz": "the first frequency below the second",
    "bridge.rayleigh_band_hz": "the first frequency below the second",
    "track.fastener_spacing": "at most bridge.span_length",
    "bridge.pier_height": "0 (bearings on rigid ground) or at least 1 m",
    "irregularity.wavelength_min": "below irregularity.wavelength_max",
    "irregularity.table": "needed for spectrum = \"table\"",
    "irregularity.components": "at least one, none repeated",
    "train.cars": "at least one vehicle",
    "reduction.enrichment_directions": "at least one for enrichment = \"rail_static\"",
    "reduction.system_residual": "\"static\" needs system_damping = \"diagonal\" and "
                                 "analysis.integrator = \"newmark\"",
    "analysis.dt": "at most a quarter period of the highest frequency resolved",
    "analysis.duration": "> 0 for track.kind = \"rigid\"",
    "analysis.n_samples": "at least 2 for Monte Carlo",
}


def _toml(v) -> str:
    import json

    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        text = repr(v)
        if v and not 1e-3 <= abs(v) < 1e6:            # 2.06e+11, not 206000000000.0
            mantissa, exp = f"{v:.15e}".split("e")
            short = f"{mantissa.rstrip('0').rstrip('.')}e{int(exp)}"
            text = short if float(short) == v else text
        return text if any(c in text for c in ".en") else text + ".0"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def _default_comments() -> dict:
    """Comments of the embedded default case: dotted key → (lines above, end of line)."""
    from modaltsb.case import default_case_text

    out, table, above = {}, "", []
    for raw in default_case_text().splitlines():
        line = raw.strip()
        if line.startswith("[") and line.endswith("]"):
            table, above = line.strip("[]"), []
        elif line.startswith("#"):
            if table:
                above.append(line)
        elif "=" in line:
            key, _, rest = line.partition("=")
            note = rest.split("#", 1)[1].strip() if "#" in rest and '"' not in rest else ""
            dotted = f"{table}.{key.strip()}" if table else key.strip()
            out[dotted] = (above, note)
            above = []
    return out


def case_template() -> str:
    """The default case as a commented TOML file (``modaltsb init``).

    Every key with a comment line: meaning, unit, allowed values (``modaltsb.case.schema``
    and :data:`_RULES`), the source of its value (the comments of the embedded default
    case), and ``paper:`` where the paper's analysis (:data:`PAPER`) uses another value.

    Returns
    -------
    str
        TOML text that :func:`modaltsb.load_case` reads back to the default case.
    """
    from modaltsb.case import allowed_text, case_to_dict, schema

    default = case_to_dict(load_case())
    comments = _default_comments()
    differs = [k for k, (v, _) in PAPER.items()
               if default[k.split(".")[0]][k.split(".")[1]] != v]
    lines = [
        "# modaltsb case file: the embedded default case, every key with its meaning, unit,",
        "# allowed values and the source of its value (docs/case-file.md, docs/parameters.md).",
        "# Edit what you need, then:",
        "#     modaltsb describe THIS.toml          sizes, time and memory; nothing is run",
        "#     modaltsb run THIS.toml -o out.nc     the run",
        "# A key left out keeps its default value. Units are SI unless the key says otherwise.",
    ]
    if differs:
        lines += ["# Keys marked 'paper:' are where the paper's analysis (PEM, 8 cars at",
                  "# 300 km/h over nine 32.5 m spans on slab track, German low-interference",
                  "# spectrum, four components) uses another value than this default:",
                  "#     " + " ".join(f"--set {k}={_toml(PAPER[k][0])}" for k in differs)]
    lines += ["", f"title = {_toml(default['title'])}"]
    for table, keys in schema().items():
        lines += ["", f"[{table}]"]
        for name, meta in keys.items():
            dotted = f"{table}.{name}"
            above, note = comments.get(dotted, ([], ""))
            lines += above
            unit = meta["unit"]
            desc = f"# {meta['doc']}" + (f" [{unit}]" if unit not in ("-", "") else "")
            allowed = allowed_text(meta).replace("`", '"')
            rule = _RULES.get(dotted)
            extra = "; ".join(x for x in (allowed, rule) if x)
            lines.append(desc + (f"; allowed: {extra}" if extra else ""))
            if dotted in PAPER and dotted in differs:
                value, why = PAPER[dotted]
                lines.append(f"# paper: {name} = {_toml(value)} ({why})")
            value = _toml(default[table][name])
            lines.append(f"{name} = {value}" + (f"  # {note}" if note else ""))
    lines += ["", "# Vehicles of your own: a [vehicles.<name>] table per vehicle named in",
              "# train.cars (kinds car23, axle_loads, sprung_mass; keys in docs/vehicle.md).",
              ""]
    return "\n".join(lines)


# --------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status: 0 success, 2 bad input, 1 run failure (the message on stderr, one
        line; the traceback too with ``--debug``), 130 interrupted.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = _parser().parse_args(argv)
    except SystemExit as exc:                 # --help, --version (0) or a usage error (2)
        return exc.code if isinstance(exc.code, int) else 2
    debug = getattr(args, "debug", False)
    from modaltsb.results import command_line

    with command_line(["modaltsb", *argv]), _one_line_warnings():
        error: BaseException | None = None
        try:
            return _VERBS[args.verb](args)
        except _BAD_INPUT as exc:
            error = exc
            code, text = 2, f"error: {exc}"
        except SolverError as exc:
            error = exc
            code, text = 1, f"run failed: {exc}"
        except MemoryError as exc:
            error = exc
            code, text = 1, ("out of memory (modaltsb describe estimates the memory of a "
                             "case)")
        except KeyboardInterrupt as exc:
            error = exc
            code, text = 130, "interrupted"
        except OSError as exc:
            error = exc
            code, text = 1, f"error: {exc}"
        except Exception as exc:              # a bug: one line, the traceback with --debug
            error = exc
            code, text = 1, (f"internal error ({type(exc).__name__}: {exc}); --debug shows "
                             "the traceback")
        if debug and error is not None:
            traceback.print_exception(error)
        print(f"modaltsb: {' '.join(text.split())}", file=sys.stderr, flush=True)
        return code


if __name__ == "__main__":                    # pragma: no cover
    raise SystemExit(main())
