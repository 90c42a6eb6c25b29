"""PEM against Monte Carlo on the same case: σ per standard response, side by side.

Usage::

    python benchmarks/pem_vs_mcm.py PEM.nc MCM.nc [--t-min 1.0] [--windows 20]

Both files are ``modaltsb run`` outputs of the same case (``analysis.method = "pem"`` and
``"monte_carlo"``).  For every ``<name>_std`` in both it prints the maximum over elements
and time of σ for each method, their ratio, and the median over elements and t > t_min of
the pointwise ratio σ_MCM/σ_PEM.  The maximum over time of a sample σ is biased upwards
(it picks the largest of many estimates, each with a relative scatter of about
1/√(2(N − 1))), so it also prints the ratio of the maxima of the RMS σ over windows of
``--smooth`` seconds, whose scatter is smaller.  It also compares the window-averaged variances
(``--windows`` equal windows over t > t_min): the ratio of the Monte Carlo variance to the
PEM variance averaged over a window of m steps has a standard deviation of about
√(2/(N − 1)) (less for m steps that are not fully correlated); the printed band is the
simultaneous z √(2/(N − 1)) with the Bonferroni z for α = 1 % over all elements and
windows, as in ``test_pem_agrees_with_monte_carlo`` (tests/test_montecarlo.py).
Responses whose σ is a linearisation in PEM and a per-sample quotient in Monte Carlo
(``derailment_coefficient``, ``offload_factor``) are printed but left out of the band.
"""

from __future__ import annotations

import argparse

import numpy as np
import xarray as xr
from scipy.stats import norm

NONLINEAR = ("derailment_coefficient", "offload_factor")


def _window_rms_max(std: xr.DataArray, dt: float, smooth: float) -> float:
    """Max over elements and windows of √(mean σ² over a window of ``smooth`` s)."""
    s2 = np.square(std.values)
    n = max(1, int(round(smooth / dt)))
    m = s2.shape[-1] // n
    w = s2[..., :m * n].reshape(s2.shape[:-1] + (m, n)).mean(-1)
    return float(np.sqrt(np.nanmax(w)))


def compare(pem: xr.Dataset, mc: xr.Dataset, t_min: float, n_windows: int,
            smooth: float = 0.1) -> list[dict]:
    """Rows of the comparison table (see the module docstring)."""
    N = int(mc.attrs["n_samples"]) - int(mc.attrs.get("n_failed", 0))
    dt = float(np.diff(pem.time.values[:2])[0])
    names = [v[:-4] for v in pem.data_vars if v.endswith("_std") and v in mc.data_vars]
    rows = []
    for name in names:
        sp, sm = pem[f"{name}_std"], mc[f"{name}_std"]
        late = sp.time > t_min
        a, b = sp.where(late, drop=True).values, sm.where(late, drop=True).values
        ok = np.isfinite(a) & np.isfinite(b) & (a > 0)
        a2 = np.moveaxis(a, -1, 0).reshape(a.shape[-1], -1)
        b2 = np.moveaxis(b, -1, 0).reshape(b.shape[-1], -1)
        edges = np.linspace(0, a2.shape[0], n_windows + 1).astype(int)
        win = []
        for lo, hi in zip(edges[:-1], edges[1:]):
            va, vb = np.square(a2[lo:hi]).mean(0), np.square(b2[lo:hi]).mean(0)
            good = np.isfinite(va) & np.isfinite(vb) & (va > 0)
            win.append(vb[good] / va[good])
        win = np.concatenate(win) if win else np.zeros(0)
        rows.append({
            "name": name, "units": sp.attrs.get("units", ""),
            "pem_max": float(np.nanmax(sp.values)), "mc_max": float(np.nanmax(sm.values)),
            "smooth_ratio": (_window_rms_max(sm, dt, smooth) / _window_rms_max(sp, dt, smooth)),
            "median_ratio": float(np.median(b[ok] / a[ok])) if ok.any() else np.nan,
            "window_ratio_min": float(win.min()) if win.size else np.nan,
            "window_ratio_max": float(win.max()) if win.size else np.nan,
            "n_windows": int(win.size), "nonlinear": name in NONLINEAR, "N": N})
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("pem")
    ap.add_argument("mc")
    ap.add_argument("--t-min", type=float, default=1.0, help="leave out t ≤ this [s]")
    ap.add_argument("--windows", type=int, default=20, help="time windows")
    ap.add_argument("--smooth", type=float, default=0.1,
                    help="window of the RMS σ whose maxima are compared [s]")
    args = ap.parse_args(argv)
    pem, mc = xr.open_dataset(args.pem), xr.open_dataset(args.mc)
    rows = compare(pem, mc, args.t_min, args.windows, args.smooth)
    N = rows[0]["N"]
    n_tests = sum(r["n_windows"] for r in rows if not r["nonlinear"])
    z = norm.isf(0.01 / (2 * max(n_tests, 1)))
    band = z * np.sqrt(2.0 / (N - 1))
    print(f"N = {N}; simultaneous band on window variance ratios: 1 ± {band:.3f} "
          f"(z = {z:.2f}, {n_tests} ratios)")
    print("| response | unit | max σ PEM | max σ MCM | MCM/PEM (max) | "
          f"MCM/PEM (max of {args.smooth:g} s RMS) | median MCM/PEM | "
          "window var ratio min … max | in band |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        inside = (abs(r["window_ratio_min"] - 1) <= band and
                  abs(r["window_ratio_max"] - 1) <= band)
        flag = "(not comparable)" if r["nonlinear"] else ("yes" if inside else "NO")
        print(f"| {r['name']} | {r['units']} | {r['pem_max']:.4g} | {r['mc_max']:.4g} | "
              f"{r['mc_max'] / r['pem_max']:.3f} | {r['smooth_ratio']:.3f} | "
              f"{r['median_ratio']:.3f} | "
              f"{r['window_ratio_min']:.3f} … {r['window_ratio_max']:.3f} | {flag} |")


if __name__ == "__main__":
    main()
