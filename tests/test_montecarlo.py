"""Tests of the Monte Carlo runs (modaltsb.solvers.montecarlo) and of PEM against MCM."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy import special, stats

from modaltsb import load_case
from modaltsb.case import WavenumberGridWarning
from modaltsb.errors import CaseError, SolverError
from modaltsb.interaction.irregularity import sample_profiles
from modaltsb.run import run
from modaltsb.solvers import montecarlo
from modaltsb.solvers.montecarlo import sample_moments
from modaltsb.solvers.pem import run_pem
from modaltsb.solvers.random_common import random_setup

RAIL_ROW = {("Z", "left"): 0, ("Z", "right"): 1, ("Y", "left"): 2, ("Y", "right"): 3}


def quarter_car(**extra):
    return {"track.kind": "rigid", "train.cars": ["qc"], "vehicles.qc.kind": "sprung_mass",
            "vehicles.qc.m_s": 1e4, "vehicles.qc.k_s": 4e5, "vehicles.qc.c_s": 2e4,
            "vehicles.qc.m_u": 300.0, "irregularity.components": ["vertical"],
            "irregularity.grid": "uniform", "irregularity.n_wavenumbers": 24,
            "analysis.duration": 0.3, **extra}


def test_sample_irregularity_is_the_spectral_representation():
    """The block's columns are g(x) r_j(x) of sample_profiles (same phases, same seeds),
    mapped to each input by RAIL_MAP, with r′ and r″ by the product rule."""
    case = load_case(overrides={"track.kind": "rigid", "train.cars": ["trailer"],
                                "analysis.duration": 0.2, "irregularity.n_wavenumbers": 150})
    rsr = random_setup(case)
    run_ = rsr.run
    samples = [3, 0, 5]
    fn = montecarlo._sample_irregularity(rsr, samples, with_mean=True)
    prof = sample_profiles({c: rsr.spectra[c] for c in case.irregularity.components},
                           rsr.Omega, rsr.dOmega, None, case.analysis.seed,
                           sample_indices=samples)
    rows = [RAIL_ROW[(d, s)] for d, s in zip(run_.input_dir, run_.input_side)]
    mod = run_.modulation
    for t in (0.0, 0.05, 0.13):
        x = run_.model.positions(t)
        r, r1, r2 = fn(x)
        assert np.all(r[:, 0] == 0) and np.all(r2[:, 0] == 0)     # mean column: no profile
        c = [prof.rails(x, m)[:, rows, np.arange(len(x))].T for m in range(3)]
        g, g1, g2 = mod.g(x)[:, None], mod.dg_dx(x)[:, None], mod.d2g_dx2(x)[:, None]
        scale = np.max(np.abs(c[0])) + 1e-30
        assert np.allclose(r[:, 1:], g * c[0], atol=1e-9 * scale)
        assert np.allclose(r1[:, 1:], g1 * c[0] + g * c[1], atol=1e-9 * np.max(np.abs(c[1])))
        assert np.allclose(r2[:, 1:], g2 * c[0] + 2 * g1 * c[1] + g * c[2],
                           atol=1e-9 * np.max(np.abs(c[2])))


def test_reproducible_and_independent_of_blocks():
    """Same seed → same numbers; blocks of 5 columns → the same sums as one block."""
    case = load_case(overrides=quarter_car(**{"analysis.n_samples": 12}))
    rsr = random_setup(case)
    a = sample_moments(rsr, 12)
    b = sample_moments(rsr, 12, block_columns=5)
    forked = sample_moments(random_setup(case.replace({"analysis.workers": 3})), 12,
                            block_columns=5)
    for other in (b, forked):
        for name in ("carbody_acc_z", "wheel_force_z", "derailment_coefficient"):
            assert np.allclose(a.s1[name], other.s1[name], rtol=1e-10, atol=1e-12 * np.abs(
                a.s1[name]).max())
            assert np.allclose(a.s2[name], other.s2[name], rtol=1e-10, atol=0)
            assert np.allclose(a.sample_max[name], other.sample_max[name], rtol=1e-12, atol=0)
        for name in ("carbody_acc_z", "wheel_force_z"):
            assert np.allclose(a.mean[name], other.mean[name], rtol=1e-12, atol=0)
    ds1 = run(case.replace({"analysis.method": "monte_carlo"}))
    ds2 = run(case.replace({"analysis.method": "monte_carlo"}))
    assert ds1.attrs["method"] == "monte_carlo" and ds1.attrs["seed"] == case.analysis.seed
    assert np.array_equal(ds1.wheel_force_z_std.values, ds2.wheel_force_z_std.values)
    other = run(case.replace({"analysis.method": "monte_carlo", "analysis.seed": 1}))
    assert not np.allclose(other.wheel_force_z_std.values, ds1.wheel_force_z_std.values)
    # the std is the sample standard deviation of y_j = mean + f_j (N − 1)
    N = 12
    mean = a.mean["wheel_force_z"] + a.s1["wheel_force_z"] / N
    var = (a.s2["wheel_force_z"] - a.s1["wheel_force_z"] ** 2 / N) / (N - 1)
    assert np.allclose(ds1.wheel_force_z.values, mean)
    assert np.allclose(ds1.wheel_force_z_std.values, np.sqrt(var))
    assert np.allclose(ds1.wheel_force_z_peak.values,
                       ds1.wheel_force_z_sample_max.mean("sample").values)


def test_errors_ignore_records_a_failed_sample(monkeypatch):
    """A sample whose excitation turns non-finite is isolated, recorded and left out."""
    case = load_case(overrides=quarter_car(**{"analysis.n_samples": 8,
                                              "analysis.errors": "ignore"}))
    clean = sample_moments(random_setup(case), 8)
    original = montecarlo._sample_irregularity

    def poisoned(rsr, samples, with_mean):
        fn = original(rsr, samples, with_mean)
        if 3 not in samples:
            return fn
        j = list(samples).index(3) + (1 if with_mean else 0)

        def bad(x):
            out = [a.copy() for a in fn(x)]
            if x.max() > -5.0:                 # part-way through the run
                out[0][:, j] = np.nan
            return tuple(out)
        return bad

    monkeypatch.setattr(montecarlo, "_sample_irregularity", poisoned)
    ds = run(case.replace({"analysis.method": "monte_carlo"}))
    assert ds.failed.values.tolist() == [j == 3 for j in range(8)]
    assert ds.attrs["n_failed"] == 1 and "sample 3" in ds.attrs["failures"]
    keep = [j for j in range(8) if j != 3]
    smax = ds.wheel_force_z_sample_max.values
    assert np.all(np.isnan(smax[3]))
    assert np.allclose(smax[keep], np.moveaxis(clean.sample_max["wheel_force_z"], -1, 0)[keep])
    assert np.allclose(ds.wheel_force_z_peak.values,
                       np.moveaxis(clean.sample_max["wheel_force_z"], -1, 0)[keep].mean(0))
    with pytest.raises(SolverError):
        run(case.replace({"analysis.method": "monte_carlo", "analysis.errors": "raise"}))


def test_needs_two_samples():
    with pytest.raises(CaseError, match="analysis.n_samples"):
        run(load_case(overrides=quarter_car(**{"analysis.method": "monte_carlo",
                                               "analysis.n_samples": 1})))


# ------------------------------------------------------------------ PEM against MCM

SHORT = {
    "bridge.n_spans": 1, "bridge.span_length": 10.0, "bridge.girder_elements": 4,
    "bridge.pier_elements": 2, "approach.length_before": 40.0, "approach.length_after": 25.0,
    "approach.segment_length": 5.0, "track.fastener_spacing": 1.25,
    "reduction.enrichment": "none", "train.cars": ["trailer"], "analysis.run_in": 1.0,
    "analysis.run_out": 1.0, "analysis.dt": 1e-3, "analysis.speed_kmh": 300.0,
    "irregularity.wavelength_min": 3.0, "irregularity.wavelength_max": 30.0,
    "irregularity.grid": "uniform", "irregularity.n_wavenumbers": 16,
    "irregularity.taper_length": 5.0, "analysis.n_samples": 200,
}
#: Linear responses compared (the ratios are formed differently on purpose: PEM linearises
#: Q/P about P̄, MCM takes Q_j/P_j per sample).
COMPARED = ("wheel_force_z", "wheel_force_y", "wheel_rail_offset_y", "carbody_acc_z",
            "carbody_acc_y", "girder_disp_z", "girder_disp_y", "girder_acc_z", "girder_acc_y",
            "rail_disp_z", "rail_disp_y", "slab_disp_z")


def window_ratios(pem, mc, n_windows, psd_factor=1.0):
    """V̂_w / V_w per response element and window: σ² averaged over each window."""
    t = pem.time.values
    active = t > 0.03                        # the irregular zone has reached the first wheel
    edges = np.linspace(t[active][0], t[-1] + 1e-9, n_windows + 1)
    out = []
    for name in COMPARED:
        vp = psd_factor * pem[f"{name}_std"].values.reshape(-1, t.size) ** 2
        vm = mc[f"{name}_std"].values.reshape(-1, t.size) ** 2
        keep = vp.max(-1) > 1e-6 * np.nanmax(vp)          # drop identically zero elements
        for a, b in zip(edges[:-1], edges[1:]):
            w = (t >= a) & (t < b)
            out.append(vm[keep][:, w].mean(-1) / vp[keep][:, w].mean(-1))
    return np.concatenate(out)


#: Time from which the irregular zone has reached the first wheel (the windows' start).
T_ACTIVE = 0.03


def family_weights(pem) -> dict[str, np.ndarray]:
    """Per response family, the weights w_e = 1/(n_e Σ_t V_e(t)) (t > T_ACTIVE) over its
    elements, zero for identically zero elements: Σ_e w_e Σ_t V̂_e(t) is the mean over the
    family's elements of each element's time-averaged variance ratio, 1 for exact PEM."""
    t = pem.time.values
    out = {}
    for name in COMPARED:
        vp = pem[f"{name}_std"].values.reshape(-1, t.size) ** 2
        keep = vp.max(-1) > 1e-6 * np.nanmax(vp)
        total = np.where(keep, vp[:, t > T_ACTIVE].sum(-1), 1.0)
        out[name] = np.where(keep, 1.0 / (keep.sum() * total), 0.0)
    return out


def record_family_statistics(monkeypatch, weights: dict) -> dict:
    """Make run() of a Monte Carlo case also return, per family, every sample's
    X_j = Σ_e w_e Σ_{t > T_ACTIVE} f_je(t)², f_j = y_j − mean (and the run's Σ_j f²).

    X_j is carried as an extra response, added to each block's whole responses at every
    record (after the mirror halves are summed), whose mean column is 0 and whose sample
    columns are the running sum, so the package's own per-sample max over time (merged
    across blocks and worker processes by sample index) is X_j; the extra names are
    removed before the statistics are formed, so run() returns exactly what it returns
    without this."""
    original = montecarlo.sample_moments
    real_add = montecarlo._BlockRecorder.add
    got: dict = {}

    def add(self, t, out):
        running = self.__dict__.setdefault("_running", {})     # one per block
        for name in COMPARED:
            f = out[name][..., 1:]
            f = f.reshape(-1, f.shape[-1])
            X = running.get(name, np.zeros(f.shape[-1]))
            if t > T_ACTIVE:
                X = X + weights[name] @ np.square(f)
            running[name] = X
            out[f"_X_{name}"] = np.concatenate([[0.0], X])
        real_add(self, t, out)

    def sample_moments(rsr, n_samples, errors="raise", **kw):
        sm = original(rsr, n_samples, errors, **kw)
        for name in COMPARED:
            got[name] = sm.sample_max.pop(f"_X_{name}")
            for d in (sm.mean, sm.s1, sm.s2):
                d.pop(f"_X_{name}")
        got["moments"] = sm
        return sm

    monkeypatch.setattr(montecarlo._BlockRecorder, "add", add)
    monkeypatch.setattr(montecarlo, "sample_moments", sample_moments)
    return got


@pytest.mark.slow
def test_pem_agrees_with_monte_carlo(monkeypatch):
    """Short case with slab track and bridge, one car, all four components.

    For each response element and each of 4 time windows the MCM variance averaged over the
    window, V̂_w, is compared with PEM's V_w.  Per instant Var(σ̂²) = 2σ⁴/(N − 1) for a
    Gaussian response (the sum of random-phase cosines is lighter-tailed, so this is
    conservative), and the average over a window cannot scatter more than its members:
    |V̂_w/V_w − 1| ≤ z √(2/(N − 1)) with the Bonferroni factor z = Φ⁻¹(1 − α/(2m)), m
    comparisons, α = 1 % for the whole set.  The band is not loose: PEM with its PSD
    multiplied by 2 or by 1/2 fails it.

    That band (≈ ±0.39 at N = 200) is wide for one element at one window; a whole family
    wrong by 30 % would pass it.  So each response family is also compared as a whole:
    R = mean_j X_j with X_j = Σ_e w_e Σ_t f_je(t)² (family_weights), fluctuations about the
    exact (γ = 1) mean.  The samples are independent, so X_j are i.i.d. with E X_j = 1 when
    PEM's variance is the sampled process's (the spectral representation on PEM's grid
    has exactly PEM's variance), and R − 1 lies within t_{N−1} · s_X/√N of 0, s_X the
    samples' own standard deviation of X (Bonferroni over the 12 families, α = 1 %), the
    quantiles shifted by the Cornish–Fisher term (z² − 1)γ/6 for the skewness γ = γ_X/√N
    of a mean of squares.  The band follows from each family's own scatter: ±0.07 for the
    wheel forces, up to ±0.28 for the girder and slab, whose response over the short bridge
    holds few independent cycles.  PEM with any one family's variance scaled by 1.5 or 1/1.5
    fails its family.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("error")         # mean P − 3σ_P stays > 0: linear model valid
        # the short grid aliases distant wheels, for PEM and the samples alike (the samples
        # are drawn on PEM's grid): the comparison holds on any grid
        warnings.simplefilter("ignore", WavenumberGridWarning)
        pem = run_pem(load_case(overrides={**SHORT, "analysis.method": "pem"}))
        got = record_family_statistics(monkeypatch, family_weights(pem))
        mc = run(load_case(overrides={**SHORT, "analysis.method": "monte_carlo"}))
    N = mc.attrs["n_samples"] - mc.attrs["n_failed"]
    assert N == 200
    ratio = window_ratios(pem, mc, 4)
    m = ratio.size
    z = special.ndtri(1 - 0.01 / (2 * m))
    band = z * math.sqrt(2 / (N - 1))
    assert m > 100 and band < 0.42
    assert np.all(np.abs(ratio - 1) <= band), (np.min(ratio), np.max(ratio), band)
    for factor in (2.0, 0.5):
        wrong = window_ratios(pem, mc, 4, psd_factor=factor)
        assert np.mean(np.abs(wrong - 1) > band) > 0.9, factor
    # the time-averaged agreement is much tighter than the band (report-level check)
    assert abs(np.median(ratio) - 1) < 0.05

    # ---- per response family
    weights = family_weights(pem)
    t = mc.time.values
    sm = got["moments"]
    q = stats.t.ppf(1 - 0.01 / (2 * len(COMPARED)), N - 1)
    for name in COMPARED:
        X = got[name]
        assert X.shape == (N,) and np.all(X > 0)
        # the recorded samples are the run's: Σ_j X_j = Σ_e w_e Σ_t Σ_j f_je² of its sums
        s2 = sm.s2[name].reshape(-1, t.size)[:, t > T_ACTIVE].sum(-1)
        assert X.sum() == pytest.approx(weights[name] @ s2, rel=1e-10), name
        R = X.mean()
        se = X.std(ddof=1) / math.sqrt(N)
        gamma = stats.skew(X) / math.sqrt(N)                 # skewness of the mean
        hi = se * (q + (q * q - 1) * gamma / 6)
        lo = se * (q - (q * q - 1) * gamma / 6)
        assert -lo <= R - 1 <= hi, (name, R, -lo, hi)
        for factor in (1.5, 1 / 1.5):     # PEM's V of one family × factor: X, s_X / factor
            assert not (-lo / factor <= R / factor - 1 <= hi / factor), (name, factor)


@pytest.mark.slow
def test_wavenumber_count_convergence():
    """σ changes by < 1 % from the default n_wavenumbers (200) to 400, for every standard
    response, on a reduced case: one car on rigid track, all four components, the default
    band 1–80 m and hybrid grid (the bridge case costs minutes; docs/random.md)."""
    base = {"track.kind": "rigid", "train.cars": ["trailer"], "analysis.duration": 0.8,
            "analysis.dt": 1e-3}
    a = run_pem(load_case(overrides=base))
    b = run_pem(load_case(overrides={**base, "irregularity.n_wavenumbers": 400}))
    active = a.time.values > 0.2
    for name in ("wheel_force_z", "wheel_force_y", "wheel_rail_offset_y", "carbody_acc_z",
                 "carbody_acc_y", "derailment_coefficient", "offload_factor"):
        sa = a[f"{name}_std"].values[..., active]
        sb = b[f"{name}_std"].values[..., active]
        rel = np.max(np.abs(sa - sb)) / np.max(sb)
        assert rel < 1e-2, (name, rel)
