"""PEM's σ of the derailment coefficient Q/P to first order about the means Q̄(t), P̄(t):
σ of (Q̃ − (Q̄/P̄) P̃)/P̄ (``random_common.ratio_moments``), against Monte Carlo's Q_j/P_j."""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy import stats

from modaltsb import load_case
from modaltsb.solvers.deterministic import standard_outputs
from modaltsb.solvers.montecarlo import sample_moments
from modaltsb.solvers.pem import pseudo_moments, run_pem
from modaltsb.solvers.random_common import PairSums, random_setup, ratio_moments

#: One trailer on rigid track (no structure: seconds per run), a short band.
RIGID = {
    "track.kind": "rigid", "train.cars": ["trailer"], "analysis.duration": 0.5,
    "analysis.dt": 1e-3, "analysis.workers": 1, "irregularity.grid": "uniform",
    "irregularity.n_wavenumbers": 16, "irregularity.wavelength_min": 3.0,
    "irregularity.wavelength_max": 30.0, "irregularity.taper_length": 5.0,
}


def flat_spectrum(tmp_path, S0: float = 1e-8) -> dict:
    """A flat PSD S0 [m² / (rad m-1)] for every component (small enough that P stays within
    a few per cent of P̄: the first-order form is then accurate to O(σ_P²/P̄²))."""
    path = tmp_path / "flat.csv"
    path.write_text(f"0.05,{S0}\n10,{S0}\n")
    return {"irregularity.spectrum": "table", "irregularity.table": str(path)}


def test_ratio_moments_against_the_pseudo_response_of_the_linearised_ratio():
    """σ², σ̇² and Σ conj(z̃) dz̃/dt from the Gram sums equal the sums over columns of
    z̃ = (x̃ − (x̄/ȳ) ỹ)/ȳ formed directly, with exact time derivatives (analytic signals);
    the only error is ratio_moments' central differences of the mean coefficients, O(h²)."""
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 2.0, 2001)
    h = t[1] - t[0]
    B = 6
    w = rng.uniform(1.0, 9.0, B)
    cx, cy = (rng.normal(size=(B, 1)) + 1j * rng.normal(size=(B, 1)) for _ in range(2))
    ex, ey = np.exp(1j * w[:, None] * t), np.exp(1j * (1.7 * w[:, None] * t + 0.3))
    X = cx * ex                                                    # x̃, ỹ per column
    Y = cy * ey + 0.2 * X                                          # correlated with x̃
    dX = 1j * w[:, None] * X
    dY = 1.7j * w[:, None] * cy * ey + 0.2 * dX
    xm, ym = 0.4 + 0.3 * np.sin(3 * t), 2.0 + np.cos(2 * t)
    dxm, dym = 0.9 * np.cos(3 * t), -2 * np.sin(2 * t)
    a, b = 1 / ym, -xm / ym**2
    da, db = -dym / ym**2, -dxm / ym**2 + 2 * xm * dym / ym**3
    Z = a * X + b * Y
    dZ = da * X + a * dX + db * Y + b * dY
    s = PairSums(
        xx=np.sum(abs(X) ** 2, 0), yy=np.sum(abs(Y) ** 2, 0), xy=np.sum(np.conj(X) * Y, 0),
        dxdx=np.sum(abs(dX) ** 2, 0), dydy=np.sum(abs(dY) ** 2, 0),
        dxdy=np.sum(np.conj(dX) * dY, 0), xdx=np.sum(np.conj(X) * dX, 0),
        ydy=np.sum(np.conj(Y) * dY, 0), xdy=np.sum(np.conj(X) * dY, 0),
        ydx=np.sum(np.conj(Y) * dX, 0))
    var, var_dot, cross = ratio_moments(t, xm, ym, s)
    assert np.allclose(var, np.sum(abs(Z) ** 2, 0), rtol=1e-12, atol=0)
    # ȧ, ḃ by central differences (interior): error δ ≤ h² max(|a‴|, |b‴|)/6, so
    # |σ̇² − ref| ≤ 2 Σ|dz̃| (|x̃| + |ỹ|) δ and |cross − ref| ≤ Σ|z̃| (|x̃| + |ỹ|) δ (+ O(δ²))
    inner = slice(1, -1)
    d3 = max(np.abs(np.gradient(np.gradient(np.gradient(f, t), t), t))[5:-5].max()
             for f in (a, b))
    delta = h**2 * d3 / 6
    ref_dot, ref_cross = np.sum(abs(dZ) ** 2, 0), np.sum(np.conj(Z) * dZ, 0)
    size = abs(X) + abs(Y)
    assert np.all((np.abs(var_dot - ref_dot) <= 2.2 * delta * np.sum(abs(dZ) * size, 0))[inner])
    assert np.all((np.abs(cross - ref_cross) <= 1.1 * delta * np.sum(abs(Z) * size, 0))[inner])
    assert delta < 1e-5 * np.abs(da).max()          # and the check is not vacuous
    # the form is not the old σ_x/ȳ (it would differ here by the −(x̄/ȳ) ỹ term)
    assert not np.allclose(var, s.xx / ym**2, rtol=0.05)


def test_pair_sums_add_up_over_blocks():
    """The cross sums of (Q̃, P̃) are sums over columns: blocks of 5 columns give the sums
    of one block of all 16, and so σ of Q/P."""
    rsr = random_setup(load_case(overrides={**RIGID, "analysis.duration": 0.15,
                                            "irregularity.n_wavenumbers": 4}))
    one = pseudo_moments(rsr)
    five = pseudo_moments(rsr, block_columns=5)
    for key in ("xx", "yy", "xy", "dxdx", "dydy", "dxdy", "xdx", "ydy", "xdy", "ydx"):
        ref = getattr(one.pair, key)
        assert np.allclose(getattr(five.pair, key), ref, rtol=1e-10,
                           atol=1e-12 * np.abs(ref).max()), key


def test_vertical_irregularity_alone_keeps_q_proportional_to_p():
    """Vertical irregularity alone on rigid track excites no lateral motion of a symmetric
    car, so each wheel's Q stays ±λ_e P at every instant (the close-contact constraint:
    z_w depends on Y through λ_e): Q/P is constant and its σ is zero.  The first-order form
    gives 0 to round-off; the old σ_Q/P̄ gives λ_e σ_P/P̄, the term it drops.  Monte Carlo's
    Q_j/P_j agrees: its σ is zero to round-off too."""
    case = load_case(overrides={**RIGID, "irregularity.components": ["vertical"],
                                "analysis.duration": 0.3, "irregularity.n_wavenumbers": 8})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        ds = run_pem(case)
    lam = random_setup(case).run.vehicles[0][0].params.lambda_e
    P_bar = ds.static_wheel_load
    ratio = ds.derailment_coefficient
    assert np.allclose(np.abs(ratio), lam, rtol=1e-9)                       # Q̄ = ±λ_e P̄
    old = ds.wheel_force_y_std / P_bar
    assert np.allclose(old, lam * ds.wheel_force_z_std / P_bar, rtol=1e-6,
                       atol=1e-9 * float(old.max()))
    assert float(old.max()) > 1e-3
    assert float(ds.derailment_coefficient_std.max()) < 1e-6 * float(old.max())
    mc = sample_moments(random_setup(case), 4)
    s2 = mc.s2["derailment_coefficient"]                  # Σ_j (Q_j/P_j − Q̄/P̄)²
    assert math.sqrt(float(s2.max()) / 4) < 1e-6 * float(old.max())


def test_first_order_sigma_against_monte_carlo(tmp_path):
    """All four components on a flat spectrum, no contact loss (warnings are errors).

    Per wheel e, sample j: X_je = mean_t Z_je(t)² / mean_t V_e(t) over t > 0.05 s (the
    irregular zone has reached every wheel), Z_je = Q_j/P_j − Q̄/P̄ from Monte Carlo's own
    samples, V_e PEM's variance.  The samples are independent, so R_e = mean_j X_je lies
    within t_{N−1} s_X/√N of E X (Bonferroni over the 8 wheels, α = 1 %, Cornish–Fisher
    skew term as in test_montecarlo).  Q/P is not linear: with ε = P′/P̄,
    Q/P − Q̄/P̄ = L/(1 + ε) exactly, L the first-order term whose variance PEM gives, so
    E Z² = σ_L² (1 + 3σ_ε²(1 + 2ρ²) + O(σ_ε⁴)) for Gaussian (L, ε) with correlation ρ:
    E X − 1 ∈ [0, 9σ_ε² + 75σ_ε⁴], σ_ε = max_t σ_P/P̄ (≈ 0.04 here: ≤ 1.5 %).  The old
    form σ_Q/P̄ fails the same check at every wheel."""
    N = 200
    over = {**RIGID, **flat_spectrum(tmp_path),
            "irregularity.components": ["vertical", "alignment", "cross_level", "gauge"],
            "output.psd": ["derailment_coefficient"], "output.psd_every": 5}
    case = load_case(overrides=over)
    rsr = random_setup(case)
    hist = []

    def outputs(run_, rec):
        out = standard_outputs(run_, rec)
        hist.append((out["wheel_force_y"].copy(), out["wheel_force_z"].copy()))
        return out

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        pem = run_pem(case)
        sm = sample_moments(rsr, N, outputs=outputs, block_columns=N + 1)
    Q = np.stack([q for q, _ in hist], -1)                  # (wheelset, side, 1 + N, t)
    P = np.stack([p for _, p in hist], -1)
    Qm, Pm = Q[:, :, 0], P[:, :, 0]                         # the mean (γ = 1) column
    Z = (Qm[:, :, None] + Q[:, :, 1:]) / (Pm[:, :, None] + P[:, :, 1:]) - (Qm / Pm)[:, :, None]
    # these are the package's Monte Carlo samples of Q_j/P_j (its own Σ_j)
    assert np.allclose(np.sum(Z**2, 2), sm.s2["derailment_coefficient"], rtol=1e-10)
    # the offload factor (P̄_static − P)/P̄_static is linear in P: σ_P/P̄ is exact, and so
    # it is for Monte Carlo's samples too
    P_bar = pem.static_wheel_load.values[:, :, None]
    assert np.allclose(pem.offload_factor_std, pem.wheel_force_z_std / P_bar, rtol=1e-12)
    assert np.allclose(sm.s2["offload_factor"] * P_bar**2, sm.s2["wheel_force_z"], rtol=1e-10)
    # the PSD of Q/P follows the same first-order form: Σ_k S ΔΩ = σ²
    psd = pem.derailment_coefficient_psd
    var_psd = (psd * pem.wavenumber_width).sum("wavenumber").values
    var = pem.derailment_coefficient_std.values[..., ::5] ** 2
    assert np.allclose(var_psd, var, rtol=1e-10, atol=1e-12 * var.max())

    t = pem.time.values
    active = t > 0.05
    eps = float((pem.wheel_force_z_std / pem.static_wheel_load).max())
    assert eps < 0.06
    nonlinear = 9 * eps**2 + 75 * eps**4
    q = stats.t.ppf(1 - 0.01 / (2 * 8), N - 1)
    V_new = pem.derailment_coefficient_std.values ** 2
    V_old = (pem.wheel_force_y_std / pem.static_wheel_load).values ** 2

    def within(V):
        X = np.mean(Z[..., active] ** 2, -1) / np.mean(V[..., active], -1)[:, :, None]
        X = X.reshape(-1, N)
        R = X.mean(-1)
        se = X.std(-1, ddof=1) / math.sqrt(N)
        gamma = stats.skew(X, axis=-1) / math.sqrt(N)
        hi = se * (q + (q * q - 1) * gamma / 6) + nonlinear
        lo = se * (q - (q * q - 1) * gamma / 6)
        return (-lo <= R - 1) & (R - 1 <= hi), R

    ok, R = within(V_new)
    assert np.all(ok), R
    bad, R_old = within(V_old)
    assert not np.any(bad), R_old
    assert np.all(R_old < 0.6)               # the old form overstates the variance ≥ 1.6×
