"""The ``modaltsb`` command line.

Verbs::

    modaltsb modes [CASE] [--set KEY=VALUE ...] [--full] [-n N] [-o OUT.nc]
    modaltsb run [CASE] [--set KEY=VALUE ...] [-o OUT.nc] [-q] [--cache DIR]

``CASE`` is a TOML case file merged over the embedded default case (omit it for the
default case); ``--set`` applies dotted overrides whose values are parsed as TOML.
Errors in the input are reported on one line (exit status 2) before any work starts.
"""

from __future__ import annotations

import argparse
import sys
import time

from modaltsb.case import load_case
from modaltsb.errors import CaseError, ModelError

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="modaltsb", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="verb", required=True)
    m = sub.add_parser("modes", help="natural frequencies of the (reduced) structure")
    m.add_argument("case", nargs="?", help="TOML case file (default: the embedded case)")
    m.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="override a case key (repeatable)")
    m.add_argument("--full", action="store_true",
                   help="also solve the unreduced model and show the relative error")
    m.add_argument("-n", "--n-modes", type=int, default=20, help="number of modes (20)")
    m.add_argument("-o", "--output", help="write the dataset to this netCDF file")
    r = sub.add_parser("run", help="run the case (analysis.method)")
    r.add_argument("case", nargs="?", help="TOML case file (default: the embedded case)")
    r.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="override a case key (repeatable)")
    r.add_argument("-o", "--output", help="write the dataset to this netCDF file")
    r.add_argument("-q", "--quiet", action="store_true",
                   help="no progress lines on standard error")
    r.add_argument("--cache", metavar="DIR",
                   help="keep reduced components and system modes in this folder and reuse "
                        "them in later runs of the same structure")
    return p


def _progress(t0: float):
    """A progress callback printing a line to stderr at every 10 % of the steps."""
    shown = [-1]

    def report(step: int, n_steps: int) -> None:
        tenth = (10 * step) // n_steps
        if tenth > shown[0]:
            shown[0] = tenth
            elapsed = time.perf_counter() - t0
            print(f"modaltsb: step {step}/{n_steps} ({10 * tenth} %), {elapsed:.0f} s",
                  file=sys.stderr, flush=True)

    return report


def _run(args) -> int:
    from modaltsb.results import write_netcdf
    from modaltsb.run import run

    case = load_case(args.case, args.overrides)
    cache = None
    if args.cache:
        from modaltsb.cache import DiskCache
        cache = DiskCache(args.cache)
    t0 = time.perf_counter()
    ds = run(case, cache, progress=None if args.quiet else _progress(t0))
    elapsed = time.perf_counter() - t0
    print(f"# {case.title}")
    print(f"# method {case.analysis.method}, {case.analysis.speed_kmh:g} km/h, "
          f"dt = {ds.attrs['dt']:.3g} s, {ds.sizes['time']} times, {elapsed:.1f} s")
    print(f"{'response':24s} {'min':>12s} {'max':>12s}  unit")
    for name, da in ds.data_vars.items():
        if "time" in da.dims:
            print(f"{name:24s} {float(da.min()):12.4g} {float(da.max()):12.4g}  "
                  f"{da.attrs.get('units', '')}")
    if args.output:
        write_netcdf(ds, args.output)
        print(f"# wrote {args.output}")
    return 0


def _modes(args) -> int:
    from modaltsb.modes import modes
    from modaltsb.results import write_netcdf

    case = load_case(args.case, args.overrides)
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
        write_netcdf(ds, args.output)
        print(f"# wrote {args.output}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit status: 0 success, 2 bad input (message on stderr).
    """
    args = _parser().parse_args(argv)
    try:
        if args.verb == "modes":
            return _modes(args)
        if args.verb == "run":
            return _run(args)
    except (CaseError, ModelError) as exc:
        print(f"modaltsb: error: {exc}", file=sys.stderr)
        return 2
    return 1
