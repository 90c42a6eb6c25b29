"""Accuracy and cost of the truncated system modes against the exact sparse stepper.

    OPENBLAS_NUM_THREADS=1 python benchmarks/system_modes_accuracy.py \
        [--duration S] [--samples N] CUTOFF:DAMPING:RESIDUAL ...

e.g. ``300:diagonal:static 300:diagonal:none 300:full:none``.  Two 32.5 m spans of the
default track and bridge with 65 m approaches (unreduced FE model), one trailer at 300 km/h,
German low interference 1–80 m, all four components; Monte Carlo with the same N samples
in both models, so their sample σ see the same profiles.  Prints, per setting, the wall
time and the error of max over time of σ (and of the mean wheel force) relative to the
unreduced run (docs/theory.md §6).
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

import modaltsb

COMPARED = ("wheel_force_z", "wheel_force_y", "wheel_rail_offset_y", "carbody_acc_z",
            "carbody_acc_y", "girder_disp_z", "girder_disp_y", "girder_acc_z", "girder_acc_y",
            "rail_disp_z", "rail_disp_y", "slab_disp_z")


def main(settings: list[str], duration: float = 0.6, samples: int = 8) -> None:
    base = {"reduction.method": "none", "bridge.n_spans": 2, "approach.length_before": 65.0,
            "approach.length_after": 65.0, "train.cars": ["trailer"],
            "analysis.method": "monte_carlo", "analysis.n_samples": samples}
    if duration > 0:
        base["analysis.duration"] = duration
    cache: dict = {}
    warnings.simplefilter("ignore")          # contact-loss warnings of the linear model
    t0 = time.perf_counter()
    ref = modaltsb.run(modaltsb.load_case(overrides=base), cache)
    print(f"unreduced {ref.attrs['n_structural_coordinates']} DOFs: "
          f"{time.perf_counter() - t0:.1f} s")
    for item in settings:
        fc, damping, residual = item.split(":")
        over = {**base, "reduction.system_modes": "truncated",
                "reduction.system_cutoff_hz": float(fc), "reduction.system_damping": damping,
                "reduction.system_residual": residual}
        t0 = time.perf_counter()
        ds = modaltsb.run(modaltsb.load_case(overrides=over), cache)
        wall = time.perf_counter() - t0
        errs = []
        for n in COMPARED:
            a = ref[f"{n}_std"].max("time")
            b = ds[f"{n}_std"].max("time")
            errs.append(f"{n} {float(np.nanmax(np.abs(b - a)) / np.nanmax(a)):.2e}")
        a, b = ref["wheel_force_z"], ds["wheel_force_z"]
        errs.append(f"mean wheel_force_z {float(np.abs(b - a).max() / np.abs(a).max()):.2e}")
        print(f"{item}: {wall:.1f} s (incl. eigensolution); " + ", ".join(errs), flush=True)


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("settings", nargs="+", help="CUTOFF_HZ:full|diagonal:none|static")
    p.add_argument("--duration", type=float, default=0.6, help="simulated s (0: crossing)")
    p.add_argument("--samples", type=int, default=8)
    a = p.parse_args()
    main(a.settings, a.duration, a.samples)
