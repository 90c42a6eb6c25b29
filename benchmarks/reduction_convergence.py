"""Reduced (Craig–Bampton + static rail enrichment) against unreduced, per response.

A call of :func:`modaltsb.convergence.convergence` (``docs/convergence.md``): for a ladder
of fixed-interface cut-offs, the relative error of every standard response against the
unreduced FE model, max over time and elements of |y − y_ref| / max |y_ref|, with the
coordinates, wall time and peak memory of each run, on one 10 m span of slab track with one
trailer car at 300 km/h over a smooth four-component profile (a deterministic run: the
mean is the time history itself).

    python benchmarks/reduction_convergence.py [--cutoffs 50 200 400 800] [-o conv.nc]

The same from the command line: ``modaltsb convergence --cutoff 50,200,400,800`` with the
case keys below as ``--set`` and the profile as ``irregularity.profile``.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

import modaltsb
from modaltsb.convergence import convergence, convergence_table

CASE = {
    "bridge.n_spans": 1, "bridge.span_length": 10.0, "bridge.girder_elements": 4,
    "approach.length_before": 30.0, "approach.length_after": 10.0,
    "approach.segment_length": 10.0, "track.fastener_spacing": 1.25,
    "train.cars": ["trailer"], "analysis.run_in": 1.0, "analysis.speed_kmh": 300.0,
    "analysis.dt": 1e-3, "analysis.duration": 0.13, "irregularity.taper_length": 3.0,
}


def _profile(folder: Path) -> str:
    x = np.arange(-40.0, 41.0, 0.25)
    data = np.column_stack([
        x, 0.5e-3 * np.sin(2 * np.pi * x / 7.0) + 0.15e-3 * np.sin(2 * np.pi * x / 2.9 + 0.4),
        1.0e-3 * np.sin(2 * np.pi * x / 11.0 + 0.3) + 0.3e-3 * np.sin(2 * np.pi * x / 4.3),
        0.3e-3 * np.sin(2 * np.pi * x / 5.3), 0.2e-3 * np.sin(2 * np.pi * x / 6.1)])
    path = folder / "profile.csv"
    np.savetxt(path, data, delimiter=",", header="x,vertical,alignment,cross_level,gauge",
               comments="")
    return str(path)


def main(cutoffs=(50.0, 200.0, 400.0, 800.0), output: str | None = None):
    """Run the ladder against the unreduced model and print the table.

    Parameters
    ----------
    cutoffs : sequence of float
        Fixed-interface mode cut-offs [Hz].
    output : str, optional
        netCDF file for the convergence dataset.

    Returns
    -------
    xarray.Dataset
        The convergence dataset (``modaltsb.convergence.convergence``).
    """
    with tempfile.TemporaryDirectory() as tmp:
        case = modaltsb.load_case(overrides={**CASE, "irregularity.profile": _profile(Path(tmp))})
        ds = convergence(case, cutoff_hz=list(cutoffs), reference="none", log=print)
    print(convergence_table(ds), end="")
    if output:
        from modaltsb.results import write_netcdf
        print(f"# wrote {write_netcdf(ds, output)}")
    return ds


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--cutoffs", type=float, nargs="+", default=[50.0, 200.0, 400.0, 800.0])
    p.add_argument("-o", "--output", help="write the convergence dataset to this file")
    a = p.parse_args()
    main(tuple(a.cutoffs), a.output)
