"""``modaltsb sweep``: the command-line verb (hooked into ``modaltsb.cli``).

:func:`add_parser` adds the verb to the command line's sub-parsers and :func:`main` runs
it on the parsed arguments.  Bad input raises :class:`~modaltsb.errors.CaseError` (or
:class:`~modaltsb.results.OutputPathError`) before any work starts, which ``modaltsb.cli``
reports in one line with exit status 2; with ``--errors raise`` a failed point's own error
propagates (exit 2 for bad input, 1 for a SolverError).
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np

from modaltsb.case import load_case
from modaltsb.errors import CaseError
from modaltsb.results import check_output_path

__all__ = ["add_parser", "main", "EXAMPLES"]

EXAMPLES = """examples:
  modaltsb sweep --set analysis.method=pem --param analysis.speed_kmh=200:350:10 -o speed.nc
      the default case's PEM speed sweep, 200 to 350 km/h (included) every 10 km/h, on a
      local cluster with one worker per core; points go to speed.sweep/ as they finish
  modaltsb sweep hslm.toml --param 'train.cars=["hslm_a1"],["hslm_a2"],["hslm_a3"]' \\
      --param analysis.speed_kmh=150:420:5 --workers 2 -o hslm.nc
  modaltsb sweep --resume speed.sweep -o speed.nc     continue a sweep that was stopped
  modaltsb sweep case.toml --param bridge.n_spans=1,2,3 --scheduler tcp://10.0.0.5:8786
      on a running Dask scheduler (dask scheduler; dask worker tcp://10.0.0.5:8786)
  modaltsb sweep --param analysis.speed_kmh=200,300 --keep time -o v.nc   with histories
  modaltsb sweep --merge low.nc high.nc -o speed.nc
      one sweep from two run apart (same base case and keys; one key's values split)"""


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``sweep`` verb to the command line's sub-parsers.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        What ``ArgumentParser.add_subparsers()`` returned.

    Returns
    -------
    argparse.ArgumentParser
        The verb's parser.
    """
    from modaltsb.sweep import ERRORS, KEEP

    p = subparsers.add_parser(
        "sweep", help="run a case over a grid of parameter values (Dask distributed)",
        description="Run a case at every point of the outer product of the swept keys' "
                    "values on Dask distributed (a local cluster, or --scheduler), and write "
                    "one result with a dim per swept key. Each finished point is written to "
                    "the sweep folder at once; rerunning with the same folder runs only the "
                    "missing points (docs/sweep.md).",
        epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="show the traceback of an error")
    p.add_argument("case", nargs="?", metavar="CASE",
                   help="TOML case file (default: the embedded default case)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="override a case key of the base case "
                                             "(repeatable)")
    p.add_argument("--param", dest="params", action="append", default=[], metavar="KEY=SPEC",
                   help="a swept key: SPEC is a list 200,250,300 or an inclusive range "
                        "200:350:10, values parsed as in --set (repeatable: one dim each)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=int, metavar="N",
                       help="worker processes of the local cluster (default: one per core)")
    where.add_argument("--scheduler", metavar="ADDRESS",
                       help="run on a running Dask scheduler, e.g. tcp://10.0.0.5:8786")
    p.add_argument("-o", "--output", metavar="OUT.nc",
                   help="result file (default: modaltsb-sweep.nc, CASE-sweep.nc, or DIR.nc "
                        "for --resume DIR alone)")
    p.add_argument("--resume", metavar="DIR",
                   help="the sweep folder (default: OUT.sweep beside the output); alone, "
                        "it resumes the sweep recorded there")
    p.add_argument("--keep", action="append", default=[], choices=KEEP,
                   help="also keep every point's time histories")
    p.add_argument("--errors", choices=ERRORS, default="record",
                   help="record (default): a failed point is recorded and the sweep goes on; "
                        "raise: the first failure stops the sweep")
    p.add_argument("--retry-failed", action="store_true",
                   help="run again the points that the folder records as failed")
    p.add_argument("--cache", metavar="DIR",
                   help="reduction cache folder (default: DIR/cache of the sweep folder)")
    p.add_argument("--merge", nargs="+", metavar="SWEEP.nc",
                   help="run nothing: merge sweep results of the same base case and swept "
                        "keys, whose values of one key differ, into one (-o, default "
                        "modaltsb-sweep.nc)")
    p.add_argument("--force", action="store_true", help="overwrite an existing result file")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no progress bar and no messages on standard error")
    return p


def _params(texts: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for text in texts:
        if "=" not in text:
            raise CaseError(f"--param {text!r}: expected KEY=SPEC, e.g. "
                            "analysis.speed_kmh=200:350:10")
        key, spec = (s.strip() for s in text.split("=", 1))
        if key in out:
            raise CaseError(f"--param {key} is given twice: one --param per key")
        out[key] = spec
    return out


def _inputs(args):
    """(case, params, keep, output, folder) from the arguments."""
    from modaltsb.sweep.store import read_manifest

    keep = list(args.keep)
    if args.resume and not args.params:
        if args.case or args.overrides:
            raise CaseError("--resume DIR alone takes the case and the swept keys from DIR; "
                            "with CASE or --set, give the swept keys with --param too")
        case, params, keep_time = read_manifest(Path(args.resume))
        keep = keep or (["time"] if keep_time else [])
        output = args.output or str(Path(args.resume).with_suffix(".nc"))
    else:
        if not args.params:
            raise CaseError("give at least one swept key: --param KEY=SPEC, e.g. "
                            "--param analysis.speed_kmh=200:350:10")
        case = load_case(args.case, args.overrides)
        params = _params(args.params)
        output = args.output or (f"{Path(args.case).stem}-sweep.nc" if args.case
                                 else "modaltsb-sweep.nc")
    out = check_output_path(output, args.force)
    folder = Path(args.resume) if args.resume else out.with_suffix(".sweep")
    return case, params, keep, out, folder


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """SIGTERM stops the sweep like Ctrl-C, so that the cluster is shut down."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum, frame):
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _failed_lines(ds, limit: int = 10) -> list[str]:
    status = np.asarray(ds["status"].values)
    dims = ds["status"].dims
    lines = []
    for index in zip(*np.nonzero(status != "ok")):
        where = ", ".join(f"{d}={ds[d].values[i]}" for d, i in zip(dims, index))
        lines.append(f"#   {where}: {ds['error'].values[index]}")
    if len(lines) > limit:
        lines = lines[:limit] + [f"#   … and {len(lines) - limit} more (the error variable)"]
    return lines


def main(args) -> int:
    """Run ``modaltsb sweep`` on parsed arguments (:func:`add_parser`).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments.

    Returns
    -------
    int
        0 when the result file is written (failed points are recorded in it and listed on
        standard output).

    Raises
    ------
    CaseError, OutputPathError
        Bad input, before any work starts (exit status 2 in ``modaltsb.cli``).
    Exception
        With ``--errors raise``, a failed point's error.
    """
    from modaltsb.sweep import sweep
    from modaltsb.sweep.store import write_sweep

    if getattr(args, "merge", None):
        return _merge(args)
    case, params, keep, out, folder = _inputs(args)
    t0 = time.perf_counter()
    with _sigterm_as_interrupt():
        ds = sweep(case, params, client=args.scheduler, folder=folder, workers=args.workers,
                   keep=keep, errors=args.errors, cache=args.cache,
                   retry_failed=args.retry_failed, progress=False if args.quiet else None)
    written = write_sweep(ds, out, overwrite=args.force)
    a = ds.attrs
    n, failed = a["sweep_points"], a["sweep_points_failed"]
    _report(ds, f"# points: {n} ({n - failed} ok, {failed} failed); run now "
                f"{a['sweep_points_run']}, found in {str(folder)!r} {a['sweep_points_reused']}; "
                f"reductions computed {a['sweep_reductions']}; {a['sweep_workers']} workers",
            f"# wrote {written} ({time.perf_counter() - t0:.1f} s)")
    return 0


def _report(ds, counts: str, wrote: str) -> None:
    """The title, the counts, each failed point with its error, the file written."""
    print(f"# {ds.attrs['title']}")
    print(counts)
    if ds.attrs["sweep_points_failed"]:
        print("# failed points:")
        print("\n".join(_failed_lines(ds)))
    print(wrote)
    sys.stdout.flush()


def _merge(args) -> int:
    """``modaltsb sweep --merge A.nc B.nc … [-o OUT.nc]``: no run, one file."""
    from modaltsb.sweep.merge import merge
    from modaltsb.sweep.store import write_sweep

    options = {"case": "CASE", "overrides": "--set", "params": "--param", "resume": "--resume",
               "keep": "--keep", "scheduler": "--scheduler", "workers": "--workers",
               "cache": "--cache", "retry_failed": "--retry-failed"}
    given = [shown for k, shown in options.items() if getattr(args, k, None)]
    if getattr(args, "errors", "record") != "record":
        given.append(f"--errors {args.errors}")
    if given:
        raise CaseError(f"--merge runs nothing: it takes only the result files, -o and "
                        f"--force (got {', '.join(given)})")
    out = check_output_path(args.output or "modaltsb-sweep.nc", args.force)
    ds = merge(args.merge)
    written = write_sweep(ds, out, overwrite=args.force)
    n, failed = ds.attrs["sweep_points"], ds.attrs["sweep_points_failed"]
    _report(ds, f"# merged {len(args.merge)} sweeps: {n} points ({n - failed} ok, {failed} "
                "failed)", f"# wrote {written}")
    return 0
