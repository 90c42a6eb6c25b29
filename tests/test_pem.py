"""Tests of the time-domain pseudo-excitation method (modaltsb.solvers.pem).

Every reference is computed here, independently of the solver: closed-form impulse and
frequency responses of a sprung mass, the 23-DOF car's own matrices in the frequency domain
with the wheel time lags, Rice/Vanmarcke first-passage distributions by quadrature.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy import integrate, special

from modaltsb import load_case
from modaltsb.errors import CaseError
from modaltsb.interaction.irregularity import DEFAULT_MAX_SPACING, Modulation, automatic_count
from modaltsb.run import run
from modaltsb.solvers.pem import pseudo_moments, run_pem
from modaltsb.solvers.random_common import (
    expected_maximum,
    random_setup,
    squared_unit,
)
from modaltsb.vehicle import car23
from modaltsb.vehicle.parameters import BUILTIN_CARS
from modaltsb.vehicle.stability import check_speed

TWO_PI = 2.0 * math.pi
# German low-interference vertical profile (PARAMETERS.md), typed in again
A_V, OMEGA_C, OMEGA_R = 4.032e-7, 0.8246, 0.0206


def german_vertical(W):
    W2 = np.square(W)
    return A_V * OMEGA_C**2 / ((W2 + OMEGA_R**2) * (W2 + OMEGA_C**2))


def sprung(m, k, c, m_u=0.0, **extra):
    """Overrides: one sprung mass on rigid track."""
    return {"track.kind": "rigid", "train.cars": ["qc"], "vehicles.qc.kind": "sprung_mass",
            "vehicles.qc.m_s": m, "vehicles.qc.k_s": k, "vehicles.qc.c_s": c,
            "vehicles.qc.m_u": m_u, "irregularity.components": ["vertical"], **extra}


# ------------------------------------------------------------------ suddenly applied noise


def test_sdof_suddenly_applied_white_noise(tmp_path):
    """Caughey & Stumpf (1961): SDOF under white noise switched on at t_s.

    A sprung mass m, k, c on rigid track: m z̈ + c ż + k z = k r + c ṙ, so z = h_r * r with
    h_r = k h + c ḣ (h the unit impulse response; h(0) = 0, so the ṙ of the switched input
    needs no delta).  With r white and one-sided PSD S1 in wavenumber, the two-sided temporal
    PSD is S0 = S1/(2v) and σ²(t) = ∫ 2 S0 |H_t(ω)|² dω over the band,
    H_t(ω) = ∫_0^t h_r(τ) g(t − τ) e^{−iωτ} dτ: the closed form for the part after the
    taper (Caughey–Stumpf's step) plus Gauss–Legendre on the short taper.
    """
    m, f_n, zeta, v, S1 = 1000.0, 2.0, 0.1, 50.0, 1e-6
    wn = TWO_PI * f_n
    k, c = m * wn**2, 2 * zeta * m * wn
    wd = wn * math.sqrt(1 - zeta**2)
    w_min, w_max = 0.05 * wn, 100 * wn                    # band [rad/s]
    table = tmp_path / "flat.csv"
    table.write_text(f"wavenumber,psd\n1e-3,{S1}\n100,{S1}\n")
    start, L, run_in, dt = -9.0, 0.25, 10.0, 2.5e-4
    case = load_case(overrides=sprung(
        m, k, c, **{"irregularity.spectrum": "table", "irregularity.table": str(table),
                    "irregularity.wavelength_min": TWO_PI * v / w_max,
                    "irregularity.wavelength_max": TWO_PI * v / w_min,
                    "irregularity.grid": "log_wavelength", "irregularity.n_wavenumbers": 300,
                    "irregularity.start": start, "irregularity.taper_length": L,
                    "analysis.duration": 2.5, "analysis.dt": dt,
                    "analysis.speed_kmh": v * 3.6, "analysis.run_in": run_in}))
    rsr = random_setup(case)
    pm = pseudo_moments(rsr, outputs=lambda run_, rec: {"z": rec.u_v[:1]})
    var, t = pm.var["z"][0], pm.t

    s = complex(-zeta * wn, wd)
    S0 = S1 / (2 * v)
    t_s = (start + run_in) / v                            # the axle reaches g > 0
    T_r = L / v                                           # taper duration

    def h_r(tau):
        e = np.exp(-zeta * wn * tau)
        return (k * e * np.sin(wd * tau) + c * e * (wd * np.cos(wd * tau)
                                                    - zeta * wn * np.sin(wd * tau))) / (m * wd)

    def H_step(u, w):      # ∫_0^u h_r e^{-iωτ} dτ, h_r = Im((k + c s) e^{sτ}) / (m ωd)
        sc = np.conj(s)
        a = (k + c * s) * (np.exp((s - 1j * w) * u) - 1) / (s - 1j * w)
        b = (k + c * sc) * (np.exp((sc - 1j * w) * u) - 1) / (sc - 1j * w)
        return (a - b) / (2j * m * wd)

    mod = Modulation(start, L)
    xg, wg = np.polynomial.legendre.leggauss(40)

    def H_t(tt, w):
        u0 = tt - t_s - T_r                               # g = 1 on τ ∈ [0, u0]
        tau = u0 + T_r * (xg + 1) / 2
        f = h_r(tau) * mod.g(-run_in + v * (tt - tau)) * T_r / 2 * wg
        return H_step(u0, w) + np.exp(-1j * np.multiply.outer(w, tau)) @ f

    w_k, dw_k = v * rsr.Omega, v * rsr.dOmega
    w_dense = np.geomspace(w_min, w_max, 40001)
    for u in (0.05, 0.1, 0.25, 0.5, 1.0, 2.0, 2.45):
        n = int(round((t_s + T_r + u) / dt))
        ref_grid = 2 * S0 * np.sum(np.abs(H_t(t[n], w_k)) ** 2 * dw_k)
        ref = 2 * S0 * integrate.trapezoid(np.abs(H_t(t[n], w_dense)) ** 2, w_dense)
        # the time integration (Newmark, ω_max Δt = 0.31) is the only difference from the
        # same-grid sum: 1e-3 leaves room for its O((ωΔt)²/12) error on the band's top
        assert var[n] == pytest.approx(ref_grid, rel=1e-3), u
        # and the 300-point grid resolves the transient spectrum (midpoint rule)
        assert ref_grid == pytest.approx(ref, rel=2e-3), u
    # stationary limit: Caughey–Stumpf's πS0 (k/c + c/m) for white noise, less the part of
    # the spectrum outside the band (computed here by quadrature of |H(ω)|²)
    H2 = lambda w: (k**2 + (c * w) ** 2) / ((k - m * w**2) ** 2 + (c * w) ** 2)  # noqa: E731
    outside = integrate.quad(H2, 0, w_min)[0] + integrate.quad(H2, w_max, np.inf, limit=200)[0]
    stationary = math.pi * S0 * (k / c + c / m) - 2 * S0 * outside
    # at t_end the free transient has decayed by e^{-2ζωn (t - t_s)} ≈ 2e-3
    assert var[-1] == pytest.approx(stationary, rel=5e-3)


# ------------------------------------------------------------------ stationary quarter car


@pytest.fixture(scope="module")
def quarter_car():
    m, f_n, zeta, m_u, v = 1.0e4, 1.5, 0.25, 500.0, 200 / 3.6
    k, c = m * (TWO_PI * f_n) ** 2, 2 * zeta * m * TWO_PI * f_n
    case = load_case(overrides=sprung(m, k, c, m_u, **{
        "analysis.duration": 3.0, "analysis.speed_kmh": v * 3.6,
        "output.psd": ["carbody_acc_z", "offload_factor"], "output.psd_every": 50}))
    return case, run_pem(case), (m, k, c, m_u, v)


def test_quarter_car_stationary_sigma(quarter_car):
    """Long-time PEM σ of a quarter car = ∫ |H(vΩ)|² S(Ω) dΩ (one-sided in Ω)."""
    case, ds, (m, k, c, m_u, v) = quarter_car

    def H(W):
        w = v * W
        Hz = (k + 1j * c * w) / (k - m * w**2 + 1j * c * w)
        acc = -(w**2) * Hz
        P = 0.5 * (-m_u * w**2 + (k + 1j * c * w) * (1 - Hz))   # per wheel (half the axle)
        return acc, P

    ir = case.irregularity
    a, b = TWO_PI / ir.wavelength_max, TWO_PI / ir.wavelength_min
    pts = np.geomspace(a, b, 200)
    Om, dOm = ds.wavenumber.values, ds.wavenumber_width.values
    for i, name in enumerate(("carbody_acc_z", "wheel_force_z")):
        f = lambda W: np.abs(H(W)[i]) ** 2 * german_vertical(W)  # noqa: E731
        ref = sum(integrate.quad(f, lo, hi)[0] for lo, hi in zip(pts[:-1], pts[1:]))
        grid = np.sum(f(Om) * dOm)
        sig = ds[f"{name}_std"].values.reshape(-1, ds.time.size)[0]
        # last 0.5 s: the start transient (ζ = 0.25, 1/(ζω_n) = 0.42 s) has decayed to
        # < 1e-3; Newmark with dt = 5e-4 s errs by (ωΔt)²/12 < 3e-3 on the band's top
        tail = sig[ds.time.values > 2.5]
        assert np.allclose(tail**2, grid, rtol=3e-3), name
        # the default hybrid grid (automatic count: 198 cells for one mass) against the
        # continuous integral
        assert grid == pytest.approx(ref, rel=5e-3), name
        if name == "carbody_acc_z":
            # the evolutionary PSD at the end is the stationary |H|² S at every Ω_k
            psd = ds.carbody_acc_z_psd.values[:, 0, -1]
            assert np.allclose(psd, f(Om), rtol=3e-3, atol=1e-3 * np.max(psd))
    # left and right wheel see the same vertical profile
    P = ds.wheel_force_z_std.values
    assert np.allclose(P[:, 0], P[:, 1])
    # the linearised offload factor σ is σ_P / P̄, P̄ = (m + m_u) g / 2
    P_bar = (m + m_u) * 9.81 / 2
    assert np.allclose(ds.offload_factor_std.values, P / P_bar)


def test_quarter_car_derivative_moments(quarter_car):
    """λ2 = Σ|dỹ/dt|² and λ1 = Im Σ conj(ỹ) dỹ/dt of the carbody acceleration equal the
    stationary ∫ |H|² S with the central difference's factor sin(ωΔt)/Δt in place of ω
    (exact for a sampled harmonic), and E[y′ẏ′] = Re Σ conj(ỹ) dỹ/dt → 0."""
    case, _, (m, k, c, m_u, v) = quarter_car
    rsr = random_setup(case)
    pm = pseudo_moments(rsr)
    dt = rsr.run.dt
    Om, dOm = rsr.Omega, rsr.dOmega
    w = v * Om
    Hz = (k + 1j * c * w) / (k - m * w**2 + 1j * c * w)
    A2 = np.abs(w**2 * Hz) ** 2 * german_vertical(Om) * dOm
    wd = np.sin(w * dt) / dt
    late = (pm.t > 2.5) & (pm.t < pm.t[-1])   # the end uses a one-sided difference
    lam2 = pm.var_dot["carbody_acc_z"][0, late]
    cross = pm.cross["carbody_acc_z"][0, late]
    assert np.allclose(lam2, np.sum(wd**2 * A2), rtol=3e-3)
    assert np.allclose(cross.imag, np.sum(wd * A2), rtol=3e-3)
    assert np.max(np.abs(cross.real)) < 3e-3 * np.sum(wd * A2)


def test_psd_integrates_to_variance(quarter_car):
    """Σ_k S_y(Ω_k, t) ΔΩ_k = σ_y²(t) at the PSD times; units and convention stated."""
    _, ds, _ = quarter_car
    for name in ("carbody_acc_z", "offload_factor"):
        psd = ds[f"{name}_psd"]
        assert psd.dims[0] == "wavenumber" and psd.dims[-1] == "psd_time"
        var = (psd * ds.wavenumber_width).sum("wavenumber")
        std = ds[f"{name}_std"].sel(time=ds.psd_time.values)
        assert np.allclose(var.values, std.values**2, rtol=1e-10, atol=0)
        assert "one-sided" in psd.attrs["convention"]
    assert ds.carbody_acc_z_psd.attrs["units"] == "m3 s-4 rad-1"
    assert ds.offload_factor_psd.attrs["units"] == "m rad-1"
    assert squared_unit("N") == "N2" and squared_unit("m", "m rad-1") == "m3 rad-1"


def test_max_and_attrs(quarter_car):
    """<name>_max = max_t |mean| + kσ; the result carries the method and the case."""
    case, ds, _ = quarter_car
    expect = (np.abs(ds.wheel_force_z) + 3.0 * ds.wheel_force_z_std).max("time")
    assert np.allclose(ds.wheel_force_z_max, expect)
    assert ds.wheel_force_z_max.attrs["k"] == 3.0
    assert ds.attrs["method"] == "pem"
    assert "peak_factor" in ds.attrs and ds.carbody_acc_z_peak.attrs["estimator"] == "vanmarcke"
    # peak: at least the mean's maximum, below |mean| + 6σ
    assert np.all(ds.wheel_force_z_peak >= np.abs(ds.wheel_force_z).max("time"))
    assert np.all(ds.wheel_force_z_peak <= ds.wheel_force_z_max + 3 * ds.wheel_force_z_std.max())


def test_blocks_do_not_change_the_result():
    """Integrating the columns in blocks of 41 gives the same sums as one block."""
    case = load_case(overrides=sprung(1e4, 4e5, 2e4, 300.0, **{
        "analysis.duration": 0.3, "irregularity.n_wavenumbers": 130}))
    rsr = random_setup(case)
    one = pseudo_moments(rsr)
    many = pseudo_moments(rsr, block_columns=41)
    # the same blocks in two worker processes, with the steps of both counted
    seen = []
    forked = pseudo_moments(random_setup(case.replace({"analysis.workers": 2})),
                            block_columns=41, progress=lambda n, total: seen.append((n, total)))
    assert seen[-1] == (4 * rsr.run.n_steps, 4 * rsr.run.n_steps)      # 130 → 4 blocks
    for other in (many, forked):
        for name in ("carbody_acc_z", "wheel_force_z"):
            assert np.allclose(one.var[name], other.var[name], rtol=1e-10, atol=0)
            assert np.allclose(one.var_dot[name], other.var_dot[name], rtol=1e-10, atol=0)
            assert np.allclose(one.cross[name], other.cross[name], rtol=1e-10, atol=0)
            assert np.allclose(one.mean[name], other.mean[name], rtol=1e-12, atol=0)


# ------------------------------------------------------------------ 23-DOF car, wheel lags


def test_car23_rigid_track_frequency_domain():
    """Steady σ of carbody_acc_z of a car on rigid track = ∫ |H(Ω)|² S(Ω) dΩ with H from
    the car23 matrices and the wheel time lags e^{iΩ x_h} (vertical profile only)."""
    v = 200 / 3.6
    case = load_case(overrides={
        "track.kind": "rigid", "train.cars": ["trailer"], "analysis.duration": 5.0,
        "analysis.dt": 1e-3, "analysis.speed_kmh": v * 3.6,
        "irregularity.components": ["vertical"], "irregularity.wavelength_min": 2.0})
    ds = run_pem(case)
    p = BUILTIN_CARS["trailer"]
    check_speed(p, v, name="trailer")
    mdl = car23.car23_model(p)
    cr = mdl.creep(v)
    M, C, K = mdl.M, mdl.C + cr.C, mdl.K + cr.K
    Mqr, Cqr, Kqr = mdl.M_qr, mdl.C_qr, mdl.K_qr - cr.D_r
    x_h = car23.wheelset_x(p)
    iz = car23.dof_index("body.z")
    rows_L = [car23.rail_input_index(h, "Z_left") for h in range(1, 5)]
    rows_R = [car23.rail_input_index(h, "Z_right") for h in range(1, 5)]

    def H(W):
        out = np.empty(len(W), complex)
        for j, Wj in enumerate(W):
            w = v * Wj
            R = np.zeros(car23.N_RAIL_INPUTS, complex)
            R[rows_L] = R[rows_R] = np.exp(1j * Wj * x_h)       # Z_L = Z_R = z_v(x_h)
            rhs = -(Kqr + 1j * w * Cqr - w**2 * Mqr) @ R
            q = np.linalg.solve(K + 1j * w * C - w**2 * M, rhs)
            out[j] = -(w**2) * q[iz]
        return out

    Om, dOm = ds.wavenumber.values, ds.wavenumber_width.values
    grid = np.sum(np.abs(H(Om)) ** 2 * german_vertical(Om) * dOm)
    Wd = np.linspace(Om[0] - dOm[0] / 2, Om[-1] + dOm[-1] / 2, 20001)
    dense = integrate.trapezoid(np.abs(H(Wd)) ** 2 * german_vertical(Wd), Wd)
    sig = ds.carbody_acc_z_std.values[0]
    tail = sig[ds.time.values > 4.5]
    # the last wheelset enters at 0.36 s; the slowest vertical body mode decays as
    # e^{-1.35 t} (car23 eigenvalues), so its transient is < 0.5 % of the amplitude after
    # 4 s; Newmark at the band's top (27.8 Hz, Δt = 1 ms) errs by (ωΔt)²/12 = 2.5e-3
    assert np.allclose(tail**2, grid, rtol=1e-2)
    # the hybrid grid resolves the wheelbase interference (period 2π/2.5 m … 2π/20 m)
    assert grid == pytest.approx(dense, rel=1e-2)
    # lateral responses stay at round-off under a vertical profile on a symmetric car
    assert float(ds.carbody_acc_y_std.max()) < 1e-9 * float(ds.carbody_acc_z_std.max())


# ------------------------------------------------------------------ peak estimator


def _vanmarcke_reference(N_z, qe, A_factor):
    """E[max]/σ of Vanmarcke's (1975) double-barrier distribution (zero-mean stationary,
    N_z = 2 ν0 T zero crossings, initial factor A(r))."""
    def cdf(r):
        rate = N_z * (-math.expm1(-math.sqrt(math.pi / 2) * qe * r)) / math.expm1(r * r / 2)
        return A_factor(r) * math.exp(-rate)
    return integrate.quad(lambda r: 1 - cdf(r), 0, 12, limit=200)[0]


@pytest.mark.parametrize("method", ["vanmarcke", "davenport"])
def test_expected_maximum_stationary(method):
    """For constant σ, σ̇, λ1 and zero mean the estimator reduces to the Davenport /
    Vanmarcke distributions, P(max ≤ rσ) = A(r) exp(−2ν0T e^{−r²/2} c(r)),
    A(r) = P(|y(0)| ≤ rσ) = erf(r/√2)."""
    sigma, f0, T, q = 2.0, 3.0, 40.0, 0.5
    t = np.linspace(0.0, T, 4001)
    sd = TWO_PI * f0 * sigma                           # ν0 = σ̇/(2πσ) = f0
    lam1 = math.sqrt(1 - q**2) * sigma * sd
    ones = np.ones_like(t)
    got = expected_maximum(t, 0 * ones, sigma**2 * ones, sd**2 * ones, 0 * ones, lam1 * ones,
                           method=method)
    N_z = 2 * f0 * T
    A = lambda r: math.erf(r / math.sqrt(2))  # noqa: E731
    if method == "vanmarcke":
        ref = _vanmarcke_reference(N_z, q**1.2, A)
    else:
        ref = integrate.quad(lambda r: 1 - A(r) * math.exp(-N_z * math.exp(-r * r / 2)),
                             0, 12, limit=200)[0]
        # Davenport's asymptotic peak factor √(2 ln N) + γ/√(2 ln N), N = 2ν0T, errs by
        # O((2 ln N)^{-3/2}) ≈ 0.02 here
        root = math.sqrt(2 * math.log(N_z))
        assert ref == pytest.approx(root + 0.5772 / root, abs=0.05)
    # the level quadrature (241 levels up to 12σ) is accurate to ~1e-4
    assert float(got) / sigma == pytest.approx(ref, rel=1e-3)


def _direct_expected_maximum(t, mu, var, var_dot, cov, lam1, n_levels=241, max_level=12.0):
    """Vanmarcke's estimate the plain way: Rice's rate (_crossing_rate) of both barriers at
    every instant and every level of the grid, the trapezoidal rule in t and in b."""
    from modaltsb.solvers.random_common import _crossing_rate
    sig, sd = np.sqrt(var), np.sqrt(var_dot)
    rho, q = cov / (sig * sd), np.sqrt(1 - (lam1 / (sig * sd)) ** 2)
    mu_dot = np.gradient(mu, t)
    b0, s_max = np.max(np.abs(mu)), np.sqrt(np.max(var))
    levels = np.linspace(0.0, max_level, n_levels)
    exceed = []
    for lv in levels:
        b = b0 + lv * s_max
        lam = 0.0
        for m, md in ((mu, mu_dot), (-mu, -mu_dot)):      # +b up, −b down (−y up)
            nu, r = _crossing_rate(b, m, md, sig, sd, rho)
            r = np.maximum(r, 1e-9)
            lam = lam + nu * -np.expm1(-math.sqrt(math.pi / 2) * q**1.2 * r) / -np.expm1(
                -r * r / 2)
        inside = special.ndtr((b - mu) / sig) - special.ndtr((-b - mu) / sig)
        exceed.append(1 - min(inside[0] * math.exp(-integrate.trapezoid(lam, t)),
                              inside.min()))
    return b0 + s_max * integrate.trapezoid(exceed, levels)


def test_expected_maximum_nonstationary_equals_the_direct_rule():
    """A non-stationary record with a mean (σ growing and dying, ρ ≠ 0, a quiet stretch
    whose instants no level reaches): the refined quadrature on the instants that can cross
    (random_common._Levels, _exceedance_integral) gives the direct rule's number on the
    whole 241-level grid to its documented tolerance, with fewer levels evaluated."""
    from modaltsb.solvers.random_common import _LEVEL_TOL
    t = np.linspace(0.0, 3.0, 3001)
    sig = 0.02 + np.exp(-((t - 1.2) / 0.4) ** 2) + 0.5 * np.exp(-((t - 2.2) / 0.2) ** 2)
    var = sig**2
    sd = TWO_PI * (5.0 + 2.0 * t) * sig
    var_dot = sd**2
    cov = 0.5 * np.gradient(var, t)                   # E[y' ẏ'] = d(σ²)/dt / 2
    lam1 = 0.6 * sig * sd
    mu = 0.8 * np.sin(2.0 * t)
    got = expected_maximum(t, mu, var, var_dot, cov, lam1)
    ref = _direct_expected_maximum(t, mu, var, var_dot, cov, lam1)
    assert abs(float(got) - ref) <= _LEVEL_TOL * sig.max()
    assert float(got) > np.max(np.abs(mu)) + sig.max()


def test_exceedance_quadrature_refines_until_two_grids_agree():
    """_exceedance_integral on curves of known integral: a smooth step stops refining
    early and agrees with the whole grid's trapezoidal rule; a jump between grid levels
    refines to the whole grid and equals its rule to the last bit."""
    from modaltsb.solvers.random_common import _LEVEL_TOL, _exceedance_integral
    levels = np.linspace(0.0, 12.0, 241)

    class Curve:
        def __init__(self, f):
            self.f, self.evaluated = f, 0

        def __call__(self, x):
            self.evaluated += 1
            return float(self.f(x))

    smooth = Curve(lambda x: 0.5 * special.erfc((x - 4.0) / 0.6))
    got = _exceedance_integral(smooth, levels)
    assert abs(got - 4.0) <= _LEVEL_TOL         # ∫_0^∞ erfc((x − 4)/0.6)/2 dx ≈ 4
    assert smooth.evaluated < 130
    jump = Curve(lambda x: 1.0 if x < 4.01 else 0.0)
    assert _exceedance_integral(jump, levels) == integrate.trapezoid(
        [jump.f(x) for x in levels], levels)


def test_expected_maximum_mean_and_zero_sigma():
    """σ ≡ 0 gives max |μ|; with a constant mean μ ≫ σ only the barrier +b counts:
    P(max ≤ μ + rσ) = Φ(r) exp(−ν0 T e^{−r²/2}) (Davenport, one barrier)."""
    t = np.linspace(0, 5, 1001)
    z, ones = np.zeros_like(t), np.ones_like(t)
    mu = 3.0 * np.sin(t)
    assert expected_maximum(t, mu, z, z, z, z) == np.max(np.abs(mu))
    nu0T = 10.0 / TWO_PI * 5.0                    # σ = 1, σ̇ = 10
    got = expected_maximum(t, 1e3 * ones, ones, 100 * ones, z, 5 * ones, method="davenport")
    ref = integrate.quad(lambda r: 1 - special.ndtr(r) * math.exp(-nu0T * math.exp(-r * r / 2)),
                         0, 12)[0]
    assert float(got) - 1e3 == pytest.approx(ref, rel=1e-3)
    assert np.isnan(expected_maximum(t, np.full_like(t, np.nan), ones, ones, z, z))


# ------------------------------------------------------------------ bad input, dispatch


def test_band_outside_fitted_range_refused(tmp_path):
    base = sprung(1e4, 4e5, 2e4, **{"analysis.duration": 0.1})
    with pytest.raises(CaseError, match="irregularity.wavelength_max"):
        run_pem(load_case(overrides={**base, "irregularity.wavelength_max": 400.0}))
    with pytest.raises(CaseError, match="irregularity.wavelength_min"):
        run_pem(load_case(overrides={**base, "irregularity.spectrum": "china_hsr"}))
    table = tmp_path / "t.csv"
    table.write_text("0.1,1e-6\n3.0,1e-8\n")          # fitted 2.09 … 62.8 m
    with pytest.raises(CaseError, match="irregularity.wavelength_min"):
        random_setup(load_case(overrides={**base, "irregularity.spectrum": "table",
                                          "irregularity.table": str(table)}))
    ok = random_setup(load_case(overrides={**base, "irregularity.spectrum": "table",
                                           "irregularity.table": str(table),
                                           "irregularity.allow_extrapolation": True}))
    # one sprung mass: the automatic count at the interference cap (no wheel spread)
    assert ok.S.shape == (1, automatic_count(1.0, 80.0, DEFAULT_MAX_SPACING))


def test_unknown_psd_name_refused():
    base = sprung(1e4, 4e5, 2e4, **{"analysis.duration": 0.1})
    for name in ("nonsense", "girder_disp_z"):      # the latter: no bridge on rigid track
        with pytest.raises(CaseError, match="output.psd"):
            run_pem(load_case(overrides={**base, "output.psd": [name]}))


def test_dispatch_and_contact_loss_warning(tmp_path):
    """run() dispatches "pem"; a rough enough profile under a light wheel warns."""
    table = tmp_path / "rough.csv"
    table.write_text("0.05,1e-2\n10,1e-2\n")
    case = load_case(overrides=sprung(1e3, 4e5, 1e4, 50.0, **{
        "analysis.method": "pem", "analysis.duration": 0.3,
        "irregularity.spectrum": "table", "irregularity.table": str(table),
        "irregularity.grid": "uniform", "irregularity.n_wavenumbers": 20}))
    with pytest.warns(UserWarning, match="contact loss"):
        ds = run(case)
    assert ds.attrs["method"] == "pem"
    low = (ds.wheel_force_z - 3 * ds.wheel_force_z_std).min()
    assert float(low) <= 0.0


def test_flange_clearance_warning():
    """A car with a tiny flange clearance on an alignment spectrum warns."""
    case = load_case(overrides={
        "track.kind": "rigid", "train.cars": ["tight"], "vehicles.tight.kind": "car23",
        "vehicles.tight.flange_clearance": 1e-4, "analysis.duration": 0.3,
        "irregularity.components": ["alignment"], "irregularity.grid": "uniform",
        "irregularity.n_wavenumbers": 12, "irregularity.wavelength_min": 5.0,
        "irregularity.wavelength_max": 50.0})
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        ds = run_pem(case)
    assert any("flange clearance" in str(x.message) for x in w)
    e = (np.abs(ds.wheel_rail_offset_y) + 3 * ds.wheel_rail_offset_y_std).max()
    assert float(e) > 1e-4
    # the offload factor's σ is σ_P / P̄ exactly; the derailment coefficient's is the
    # first-order σ of (Q̃ − (Q̄/P̄) P̃)/P̄ (tests/test_qp_first_order.py)
    P_bar = ds.static_wheel_load
    assert np.allclose(ds.offload_factor_std, ds.wheel_force_z_std / P_bar)
    assert "first-order" in ds.derailment_coefficient_std.attrs["comment"]


def test_mean_is_the_deterministic_run_with_the_profile(tmp_path):
    """The mean column carries the weight and the measured profile: it equals
    run_deterministic of the same case (same Δt) to round-off."""
    from modaltsb.solvers.deterministic import run_deterministic

    x = np.arange(-20.0, 60.0, 0.25)
    prof = np.c_[x, 1e-3 * np.sin(TWO_PI * x / 7.0), 0 * x, 0 * x, 0 * x]
    path = tmp_path / "profile.csv"
    np.savetxt(path, prof, delimiter=",", comments="",
               header="x,vertical,alignment,cross_level,gauge")
    case = load_case(overrides=sprung(1e4, 4e5, 2e4, 300.0, **{
        "irregularity.grid": "uniform", "irregularity.n_wavenumbers": 16,
        "analysis.duration": 0.5, "analysis.dt": 5e-4, "irregularity.profile": str(path)}))
    det, pem = run_deterministic(case), run_pem(case)
    assert float(np.abs(det.carbody_acc_z).max()) > 0.1       # the profile is felt
    for name in ("carbody_acc_z", "wheel_force_z", "offload_factor"):
        scale = float(np.abs(det[name]).max())
        assert np.allclose(pem[name].values, det[name].values, rtol=0, atol=1e-10 * scale)
