"""Tests of the irregularity spectra, grids, modulation, samples and pseudo-excitation.

Reference values are written here from the formulas and the coefficients of PARAMETERS.md,
independently of the module's own tables.
"""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from scipy import integrate

from modaltsb.errors import CaseError
from modaltsb.interaction.irregularity import (
    COMPONENTS,
    DEFAULT_MAX_SPACING,
    LONG_WAVE_RATIO,
    MEMORY_LENGTH,
    RAIL_MAP,
    Modulation,
    TabulatedSpectrum,
    aliasing_spacing,
    automatic_count,
    check_band,
    default_spacing,
    interference_spacing,
    psd_per_cycle,
    pseudo_excitation,
    rail_irregularities,
    rail_map,
    sample_profiles,
    spectrum,
    temporal_psd,
    wavenumber_grid,
)

TWO_PI = 2.0 * math.pi
OMEGA = np.geomspace(TWO_PI / 300.0, TWO_PI / 1.0, 97)  # 1-300 m

# ---- PARAMETERS.md coefficients, typed in again ----------------------------------------
G_OC, G_OR, G_OS, G_B = 0.8246, 0.0206, 0.4380, 0.75
GERMAN = {
    "german_low": dict(Av=4.032e-7, Aa=2.119e-7, Ag=5.32e-8),
    "german_high": dict(Av=1.080e-6, Aa=6.125e-7, Ag=1.032e-7),
}
F_K, F_OC = 0.25, 0.8245
F_AV = [1.2107, 1.0181, 0.6816, 0.5376, 0.2095, 0.0339]
F_AA = [3.3634, 1.2107, 0.4128, 0.3027, 0.0762, 0.0339]
F_OS = [0.6046, 0.9308, 0.8520, 1.1312, 0.8209, 0.4380]
CHINA = {
    "vertical": ([0.0187, 0.0474, 0.1533], [1.0544e-5, 3.5588e-3, 1.9784e-2, 3.9488e-4],
                 [3.3891, 1.9271, 1.3643, 3.4516]),
    "alignment": ([0.0450, 0.1234], [3.9513e-3, 1.1047e-2, 7.5633e-4], [1.8670, 1.5354, 2.8171]),
    "cross_level": ([0.0258, 0.1163], [3.6148e-3, 4.3685e-2, 4.5867e-3], [1.7278, 1.0461, 2.0939]),
    "gauge": ([0.1090, 0.2938], [5.4978e-2, 5.0701e-3, 1.8778e-4], [0.8282, 1.9037, 4.5948]),
}


def german_ref(name, component, W):
    c = GERMAN[name]
    W2 = W**2
    base = G_OC**2 / ((W2 + G_OR**2) * (W2 + G_OC**2))
    shaped = base * W2 / (W2 + G_OS**2)
    if component == "vertical":
        return c["Av"] * base
    if component == "alignment":
        return c["Aa"] * base
    if component == "cross_level":
        S_theta = c["Av"] / G_B**2 * shaped  # rad²/(rad/m)
        return (2 * G_B) ** 2 * S_theta  # Δh = 2bθ
    return c["Ag"] * shaped


def fra_ref(cls, component, W):
    Av, Aa, Os = F_AV[cls - 1], F_AA[cls - 1], F_OS[cls - 1]
    if component in ("vertical", "alignment"):
        A = Av if component == "vertical" else Aa
        S_cm2 = F_K * A * F_OC**2 / (W**2 * (W**2 + F_OC**2))
    else:
        S_cm2 = 4 * F_K * Av * F_OC**2 / ((W**2 + F_OC**2) * (W**2 + Os**2))
    return S_cm2 * 1e-4  # cm² -> m²


def china_Sf_mm2(component, f):
    brk, A, n = CHINA[component]
    f = np.atleast_1d(f)
    out = np.empty_like(f)
    for i, fi in enumerate(f):
        piece = sum(fi >= b for b in brk)
        out[i] = A[piece] / fi ** n[piece]
    return out


# ---- spectra ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["german_low", "german_high"])
@pytest.mark.parametrize("component", COMPONENTS)
def test_german_against_formula(name, component):
    sp = spectrum(name, component)
    np.testing.assert_allclose(sp(OMEGA), german_ref(name, component, OMEGA), rtol=1e-12)
    assert sp.wavelength_range == (1.0, 300.0)
    assert sp.name == name and sp.component == component


def test_german_low_high_the_right_way_round():
    assert spectrum("german_low", "vertical").parameters["A_v"] == 4.032e-7
    assert spectrum("german_high", "vertical").parameters["A_v"] == 1.080e-6
    for c in COMPONENTS:
        assert np.all(spectrum("german_high", c)(OMEGA) > spectrum("german_low", c)(OMEGA))
    # Ω_c (0.8246) and Ω_s (0.4380) not swapped: at Ω = Ω_c the vertical form is A/(2(Ω_c²+Ω_r²))
    sv = spectrum("german_low", "vertical")(np.array([G_OC]))[0]
    assert sv == pytest.approx(4.032e-7 / (2 * (G_OC**2 + G_OR**2)), rel=1e-12)


def test_german_vertical_variance_closed_form():
    # ∫ A Ωc²/((Ω²+Ωr²)(Ω²+Ωc²)) dΩ = A Ωc²/(Ωc²-Ωr²) [atan(Ω/Ωr)/Ωr - atan(Ω/Ωc)/Ωc]
    A = 4.032e-7

    def F(W):
        atans = math.atan(W / G_OR) / G_OR - math.atan(W / G_OC) / G_OC
        return A * G_OC**2 / (G_OC**2 - G_OR**2) * atans

    lam_min, lam_max = 2.0, 200.0
    exact = F(TWO_PI / lam_min) - F(TWO_PI / lam_max)
    var = spectrum("german_low", "vertical").variance(lam_min, lam_max)
    assert var == pytest.approx(exact, rel=1e-9)


@pytest.mark.parametrize("cls", range(1, 7))
@pytest.mark.parametrize("component", COMPONENTS)
def test_fra_against_formula(cls, component):
    sp = spectrum(f"fra_class{cls}", component)
    np.testing.assert_allclose(sp(OMEGA), fra_ref(cls, component, OMEGA), rtol=1e-12)
    assert sp.wavelength_range == (1.524, 304.8)


@pytest.mark.parametrize("component", COMPONENTS)
def test_fra_class_ordering_class6_smoothest(component):
    S = np.array([spectrum(f"fra_class{c}", component)(OMEGA) for c in range(1, 7)])
    assert np.all(np.diff(S, axis=0) < 0.0)  # pointwise: rougher class above
    var = [spectrum(f"fra_class{c}", component).variance(1.524, 304.8) for c in range(1, 7)]
    assert np.all(np.diff(var) < 0.0)


@pytest.mark.parametrize("component", COMPONENTS)
def test_china_against_formula_and_units(component):
    sp = spectrum("china_hsr", component)
    f = OMEGA / TWO_PI
    S_omega_ref = china_Sf_mm2(component, f) / TWO_PI * 1e-6  # per rad/m, m²
    np.testing.assert_allclose(sp(OMEGA), S_omega_ref, rtol=1e-12)
    # per cycle/m: S_n(n) = 2π S_Ω(2πn) is the standard's S(f) in m²/(1/m)
    np.testing.assert_allclose(psd_per_cycle(sp, f), china_Sf_mm2(component, f) * 1e-6, rtol=1e-12)
    assert sp.wavelength_range == (2.0, 200.0)


@pytest.mark.parametrize("component", COMPONENTS)
def test_china_breakpoint_continuity(component):
    sp = spectrum("china_hsr", component)
    for fb in CHINA[component][0]:
        below, above = sp(TWO_PI * fb * np.array([1 - 1e-12, 1 + 1e-12]))
        assert abs(above - below) / below < 0.005


@pytest.mark.parametrize(
    "name,component",
    [("german_high", "cross_level"), ("fra_class4", "vertical"), ("china_hsr", "vertical")],
)
def test_spatial_temporal_and_cycle_conversions_keep_the_variance(name, component):
    sp = spectrum(name, component)
    lam_min, lam_max = sp.wavelength_range
    var = sp.variance(lam_min, lam_max)
    v = 350 / 3.6
    w1, w2 = v * TWO_PI / lam_max, v * TWO_PI / lam_min
    kinks = [v * k for k in sp.kinks]
    var_t, _ = integrate.quad(
        lambda w: temporal_psd(sp, np.array([w]), v)[0], w1, w2,
        points=kinks or None, limit=400, epsabs=0, epsrel=1e-10,
    )
    assert var_t == pytest.approx(var, rel=1e-7)
    n_pts = [k / TWO_PI for k in sp.kinks]
    var_n, _ = integrate.quad(
        lambda n: psd_per_cycle(sp, np.array([n]))[0], 1 / lam_max, 1 / lam_min,
        points=n_pts or None, limit=400, epsabs=0, epsrel=1e-10,
    )
    assert var_n == pytest.approx(var, rel=1e-7)


def test_variance_quadrature_matches_fine_midpoint_sum():
    for name in ("german_low", "fra_class6", "china_hsr"):
        for c in COMPONENTS:
            sp = spectrum(name, c)
            lam = sp.wavelength_range
            Om, dO = wavenumber_grid(*lam, 4000, kind="log_wavelength")
            assert np.sum(sp(Om) * dO) == pytest.approx(sp.variance(*lam), rel=2e-4)


def test_spectrum_pickles_and_is_frozen():
    sp = spectrum("china_hsr", "gauge")
    back = pickle.loads(pickle.dumps(sp))
    np.testing.assert_array_equal(back(OMEGA), sp(OMEGA))
    with pytest.raises(AttributeError):
        sp.name = "x"


def test_unknown_spectrum_and_component_messages():
    msg = r"irregularity\.spectrum = 'german'.*german_low.*fra_class6.*china_hsr"
    with pytest.raises(CaseError, match=msg):
        spectrum("german", "vertical")
    with pytest.raises(CaseError, match=r"'crosslevel'.*vertical, alignment, cross_level, gauge"):
        spectrum("german_low", "crosslevel")
    with pytest.raises(CaseError, match="> 0"):
        spectrum("german_low", "vertical")(np.array([0.0, 1.0]))
    with pytest.raises(CaseError, match="wavelength_max"):
        spectrum("german_low", "vertical").variance(10.0, 5.0)


# ---- tabulated -------------------------------------------------------------------------


def test_tabulated_power_law_is_exact():
    c, p = 2e-7, -3.0
    W = np.geomspace(0.05, 5.0, 7)
    tab = TabulatedSpectrum(W, c * W**p, component="alignment", name="mine")
    Wq = np.geomspace(0.05, 5.0, 41)
    np.testing.assert_allclose(tab(Wq), c * Wq**p, rtol=1e-12)
    lam_min, lam_max = TWO_PI / 4.0, TWO_PI / 0.1
    exact = c * (0.1**(p + 1) - 4.0**(p + 1)) / -(p + 1)
    assert tab.variance(lam_min, lam_max) == pytest.approx(exact, rel=1e-12)
    assert tab.wavelength_range == pytest.approx((TWO_PI / 5.0, TWO_PI / 0.05))
    # p = -1 segment: ∫ c/Ω dΩ = c ln(b/a)
    tab1 = TabulatedSpectrum([0.1, 1.0], [c / 0.1, c / 1.0])
    assert tab1.variance(TWO_PI / 0.8, TWO_PI / 0.2) == pytest.approx(c * math.log(4.0), rel=1e-12)


def test_tabulated_loglog_interpolation_and_csv(tmp_path):
    W = np.array([0.1, 0.4, 2.0])
    S = np.array([1e-4, 3e-6, 1e-8])
    path = tmp_path / "my_psd.csv"
    rows = "".join(f"{w},{s}\n" for w, s in zip(W, S))
    path.write_text("# measured\nwavenumber_rad_m,psd_m2_rad_m\n" + rows)
    tab = TabulatedSpectrum.from_csv(path, component="vertical")
    assert tab.name == "my_psd" and tab.component == "vertical"
    np.testing.assert_allclose(tab(W), S, rtol=1e-12)
    gm = np.sqrt(W[:-1] * W[1:])  # geometric mean of nodes -> geometric mean of values
    np.testing.assert_allclose(tab(gm), np.sqrt(S[:-1] * S[1:]), rtol=1e-12)
    # quadrature of the interpolant agrees with the closed form
    q, _ = integrate.quad(
        lambda w: tab(np.array([w]))[0], 0.1, 2.0, points=[0.4], epsabs=0, epsrel=1e-12
    )
    assert tab.variance(TWO_PI / 2.0, TWO_PI / 0.1) == pytest.approx(q, rel=1e-9)


def test_tabulated_errors(tmp_path):
    with pytest.raises(CaseError, match="strictly increasing"):
        TabulatedSpectrum([1.0, 0.5], [1.0, 1.0])
    with pytest.raises(CaseError, match="> 0"):
        TabulatedSpectrum([0.5, 1.0], [1.0, 0.0])
    with pytest.raises(CaseError, match="same length"):
        TabulatedSpectrum([0.5, 1.0, 2.0], [1.0, 1.0])
    with pytest.raises(CaseError, match="'lateral'"):
        TabulatedSpectrum([0.5, 1.0], [1.0, 1.0], component="lateral")
    bad = tmp_path / "bad.csv"
    bad.write_text("w,s\n0.1,1e-5,3\n")
    with pytest.raises(CaseError, match="line 2: expected two columns"):
        TabulatedSpectrum.from_csv(bad)
    with pytest.raises(CaseError, match="cannot be read"):
        TabulatedSpectrum.from_csv(tmp_path / "missing.csv")


# ---- band check ------------------------------------------------------------------------


def test_check_band():
    sp = spectrum("china_hsr", "vertical")
    assert check_band(sp, 2.0, 200.0) == (2.0, 200.0)
    msg = r"irregularity\.wavelength_min = 1 m .*\[2, 200\] m.*china_hsr"
    with pytest.raises(CaseError, match=msg):
        check_band(sp, 1.0, 80.0)
    with pytest.raises(CaseError, match=r"irregularity\.wavelength_max = 300 m .*\[2, 200\] m"):
        check_band(sp, 2.0, 300.0)
    assert check_band(sp, 1.0, 300.0, allow_extrapolation=True) == (1.0, 300.0)
    with pytest.raises(CaseError, match="smaller than"):
        check_band(sp, 50.0, 20.0)
    with pytest.raises(CaseError, match="wavelength_min"):
        check_band(sp, -1.0, 20.0)
    tab = TabulatedSpectrum([0.1, 1.0], [1e-6, 1e-8])
    with pytest.raises(CaseError, match="wavelength_min"):
        check_band(tab, 1.0, 60.0)  # table reaches 2π/1.0 = 6.28 m only


# ---- grids -----------------------------------------------------------------------------


def edges_of(Om, dO):
    left, right = Om - dO / 2, Om + dO / 2
    np.testing.assert_allclose(left[1:], right[:-1], rtol=1e-12)  # contiguous cells
    return np.concatenate(([left[0]], right))


@pytest.mark.parametrize("kind", ["uniform", "log_wavelength", "hybrid"])
@pytest.mark.parametrize("band", [(1.0, 80.0), (2.0, 200.0), (1.0, 300.0)])
def test_grid_tiles_band(kind, band):
    n = 500
    Om, dO = wavenumber_grid(*band, n, kind=kind)
    assert Om.shape == dO.shape == (n,)
    Wmin, Wmax = TWO_PI / band[1], TWO_PI / band[0]
    assert np.sum(dO) == pytest.approx(Wmax - Wmin, rel=1e-13)
    e = edges_of(Om, dO)
    assert e[0] == pytest.approx(Wmin, rel=1e-14) and e[-1] == pytest.approx(Wmax, rel=1e-14)
    assert np.all(dO > 0)


def test_grid_kinds_shape():
    Om, dO = wavenumber_grid(1.0, 100.0, 50, kind="uniform")
    np.testing.assert_allclose(dO, dO[0], rtol=1e-10)
    Om, dO = wavenumber_grid(1.0, 100.0, 50, kind="log_wavelength")
    e = edges_of(Om, dO)
    lam_edges = TWO_PI / e
    np.testing.assert_allclose(lam_edges[:-1] / lam_edges[1:], (100.0) ** (1 / 50), rtol=1e-10)


def test_hybrid_cap_and_count():
    cap = DEFAULT_MAX_SPACING
    assert cap == pytest.approx(TWO_PI / (4 * 32.5))
    for n in (130, 200, 400, 1000):
        Om, dO = wavenumber_grid(1.0, 80.0, n)
        assert Om.size == n
        assert np.max(dO) <= cap * (1 + 1e-12)
        # log part: widths grow geometrically; capped part: constant width
        i = int(np.argmax(dO >= 0.999 * np.max(dO)))
        if i > 1:
            r = dO[1:i] / dO[: i - 1]
            np.testing.assert_allclose(r, r[0], rtol=1e-8)
        np.testing.assert_allclose(dO[i:], dO[-1], rtol=1e-8)
    own = interference_spacing(19.875, points_per_period=6)
    Om, dO = wavenumber_grid(2.0, 200.0, 300, max_spacing=own)
    assert np.max(dO) <= own * (1 + 1e-12)
    # cap inactive -> plain log grid
    Om_h, dO_h = wavenumber_grid(50.0, 100.0, 100, max_spacing=1.0)
    Om_l, dO_l = wavenumber_grid(50.0, 100.0, 100, kind="log_wavelength")
    np.testing.assert_allclose(Om_h, Om_l, rtol=1e-14)


def _two_wheel_variance(Omega, dOmega, D):
    """σ² of z(x) + z(x − D) on a grid, under S(Ω) Ω⁴ (German low vertical): the
    midpoint rule of 2 ∫ S Ω⁴ (1 + cos ΩD) dΩ."""
    S = spectrum("german_low", "vertical")(Omega) * Omega**4
    return 2.0 * np.sum(S * dOmega * (1.0 + np.cos(Omega * D)))


def test_equal_cells_alias_wheels_one_period_apart():
    """Two wheels D apart, the acceleration-weighted German spectrum on 1–80 m: σ² of the
    sum of their irregularities against the closed form by QAWO (scipy's Fourier-weight
    quadrature).  Equal cells of width h repeat the profile every 2π/h: wheels that far
    apart meet the same irregularity.  The grid of the default cap for the default train
    (2π/(spread + MEMORY_LENGTH)) keeps σ² within 0.5 % for every D up to the wheel spread;
    the former cap 2π/(4 × 32.5 m) errs by more than 30 % at D = 2π/h (130.6 m)."""
    from modaltsb.case import load_case
    from modaltsb.vehicle.train import wheel_spread

    a, b = TWO_PI / 80.0, TWO_PI / 1.0
    f = lambda O: spectrum("german_low", "vertical")(O) * O**4          # noqa: E731
    total = integrate.quad(f, a, b, limit=200)[0]

    def exact(D):
        if D == 0.0:
            return 4.0 * total
        return 2.0 * (total + integrate.quad(f, a, b, weight="cos", wvar=D, limit=400)[0])

    spread = wheel_spread(load_case())
    cap = default_spacing(spread)
    assert cap == pytest.approx(TWO_PI / (spread + MEMORY_LENGTH), rel=1e-14)
    grid = wavenumber_grid(1.0, 80.0, automatic_count(1.0, 80.0, cap), "hybrid", cap)
    worst = max(abs(_two_wheel_variance(*grid, D) - exact(D)) / exact(0.0)
                for D in np.linspace(0.0, spread, 241))
    assert worst < 5e-3, worst
    old = wavenumber_grid(1.0, 80.0, 200, "hybrid", DEFAULT_MAX_SPACING)
    period = TWO_PI / np.max(old.dOmega)
    assert period < spread
    aliased = abs(_two_wheel_variance(*old, period) - exact(period)) / exact(0.0)
    assert aliased > 0.3, aliased


def test_automatic_count_is_the_smallest_grid_meeting_both_resolutions():
    """n = automatic_count: the hybrid grid of n cells keeps every ΔΩ ≤ cap and
    ΔΩ/Ω ≤ LONG_WAVE_RATIO; n − 1 cells break one of the two (the cap by refusal)."""
    for band, cap in (((1.0, 80.0), default_spacing(189.8)), ((1.0, 80.0), DEFAULT_MAX_SPACING),
                      ((2.0, 80.0), DEFAULT_MAX_SPACING), ((0.5, 200.0), 0.1),
                      ((50.0, 100.0), 1.0)):
        n = automatic_count(*band, cap)
        Om, dO = wavenumber_grid(*band, n, "hybrid", cap)
        assert np.max(dO) <= cap * (1 + 1e-12) and np.max(dO / Om) <= LONG_WAVE_RATIO
        try:
            Om, dO = wavenumber_grid(*band, n - 1, "hybrid", cap)
        except CaseError:
            continue                                            # the cap needs n cells
        assert np.max(dO / Om) > LONG_WAVE_RATIO, (band, cap, n)
    assert default_spacing(0.0) == DEFAULT_MAX_SPACING          # short trains: the old cap
    assert aliasing_spacing(189.8, 60.0) == pytest.approx(TWO_PI / 249.8, rel=1e-15)
    with pytest.raises(CaseError, match="spread = -1.0 m must be finite and >= 0"):
        aliasing_spacing(-1.0)
    with pytest.raises(CaseError, match="needs a positive length"):
        aliasing_spacing(0.0, 0.0)
    with pytest.raises(CaseError, match="needs more than 20000 wavenumbers"):
        automatic_count(0.01, 1000.0, 1e-3)


def test_case_grid_follows_the_train():
    """irregularity_grid: n_wavenumbers = 0 and max_spacing = 0 give the automatic count at
    the train's cap; an explicit count below the cap's minimum is refused, naming both
    counts; 0 is refused for the other grid kinds; cells that alias the train's wheels
    warn (WavenumberGridWarning), the default grid does not."""
    import warnings

    from modaltsb.case import WavenumberGridWarning, load_case
    from modaltsb.run import check_case
    from modaltsb.solvers.random_common import irregularity_grid
    from modaltsb.vehicle.train import wheel_spread

    case = load_case(overrides={"analysis.method": "pem"})
    assert case.irregularity.n_wavenumbers == 0 and case.irregularity.max_spacing == 0.0
    spread = wheel_spread(case)
    cap = TWO_PI / (spread + MEMORY_LENGTH)
    Om, dO = irregularity_grid(case)
    n = automatic_count(1.0, 80.0, cap)
    np.testing.assert_array_equal(Om, wavenumber_grid(1.0, 80.0, n, "hybrid", cap).Omega)
    needed = math.ceil((TWO_PI - TWO_PI / 80.0) / cap)
    with pytest.raises(CaseError, match=f"n_wavenumbers = 200 is too small.*at least {needed} "
                                        f"are needed; 0 \\(automatic\\) gives {n}"):
        irregularity_grid(case.replace({"irregularity.n_wavenumbers": 200}))
    with pytest.raises(CaseError, match="n_wavenumbers = 0 \\(automatic\\) applies to "
                                        "irregularity.grid = 'hybrid' only"):
        irregularity_grid(case.replace({"irregularity.grid": "uniform"}))
    with pytest.raises(CaseError, match="irregularity.n_wavenumbers = 1"):
        case.replace({"irregularity.n_wavenumbers": 1})
    one_car = case.replace({"train.cars": ["motor"]})
    assert np.max(irregularity_grid(one_car).dOmega) <= DEFAULT_MAX_SPACING
    # on rigid track the cars are not coupled: one car's axles set the cap
    rigid = case.replace({"track.kind": "rigid", "analysis.duration": 0.1})
    np.testing.assert_array_equal(irregularity_grid(rigid).Omega,
                                  irregularity_grid(one_car).Omega)
    with warnings.catch_warnings():
        warnings.simplefilter("error", WavenumberGridWarning)
        check_case(case)
        check_case(one_car)
        check_case(rigid)
    old = case.replace({"irregularity.n_wavenumbers": 200,
                        "irregularity.max_spacing": DEFAULT_MAX_SPACING})
    with pytest.warns(WavenumberGridWarning, match="wheel spread 189.8 m plus 60 m"):
        check_case(old)


def test_grid_errors():
    with pytest.raises(CaseError, match="n_wavenumbers = 1 must be an integer >= 2"):
        wavenumber_grid(1.0, 80.0, 1)
    with pytest.raises(CaseError, match="n_wavenumbers"):
        wavenumber_grid(1.0, 80.0, 10.5)
    with pytest.raises(CaseError, match="wavelength_min = 80.0 m must be smaller"):
        wavenumber_grid(80.0, 80.0, 10)
    msg = "irregularity.grid = 'log'.*uniform, log_wavelength, hybrid"
    with pytest.raises(CaseError, match=msg):
        wavenumber_grid(1.0, 80.0, 10, kind="log")
    needed = math.ceil((TWO_PI / 1.0 - TWO_PI / 80.0) / DEFAULT_MAX_SPACING)
    with pytest.raises(CaseError, match=f"at least {needed} are needed"):
        wavenumber_grid(1.0, 80.0, needed - 1)
    assert wavenumber_grid(1.0, 80.0, needed).Omega.size == needed
    with pytest.raises(CaseError, match="max_spacing"):
        wavenumber_grid(1.0, 80.0, 100, kind="uniform", max_spacing=0.1)
    with pytest.raises(CaseError, match="max_spacing"):
        wavenumber_grid(1.0, 80.0, 100, max_spacing=-0.1)


# ---- modulation ------------------------------------------------------------------------


def test_modulation_smoothness_and_integral():
    m = Modulation(start=-5.0, taper_length=8.0)
    a, b = m.start, m.start + m.taper_length
    assert m.g(np.array([a - 1.0, a, b, b + 3.0])).tolist() == [0.0, 0.0, 1.0, 1.0]
    eps = 1e-7
    for x0 in (a, b):  # g, g', g'' continuous at both ends of the taper
        L = m.taper_length
        for f, scale in ((m.g, 1.0), (m.dg_dx, 1 / L), (m.d2g_dx2, 1 / L**2)):
            lo, hi = f(np.array([x0 - eps, x0 + eps]))
            assert abs(hi - lo) < 1e-5 * scale
    x = np.linspace(a - 1, b + 1, 20001)
    assert integrate.trapezoid(m.dg_dx(x), x) == pytest.approx(1.0, rel=1e-8)
    h = 1e-5
    xi = np.linspace(a + 0.01, b - 0.01, 101)
    np.testing.assert_allclose((m.g(xi + h) - m.g(xi - h)) / (2 * h), m.dg_dx(xi), atol=1e-8)
    fd2 = (m.dg_dx(xi + h) - m.dg_dx(xi - h)) / (2 * h)
    np.testing.assert_allclose(fd2, m.d2g_dx2(xi), atol=1e-8)
    assert np.max(m.dg_dx(x)) == pytest.approx(30 / 16 / m.taper_length, rel=1e-6)


def test_modulation_errors():
    with pytest.raises(CaseError, match="taper_length"):
        Modulation(0.0, 0.0)
    with pytest.raises(CaseError, match="irregularity.start"):
        Modulation(float("nan"), 5.0)


# ---- samples ---------------------------------------------------------------------------


def test_sample_reproducibility_and_draw_order():
    Om, dO = wavenumber_grid(1.0, 80.0, 150)
    specs = {c: spectrum("german_low", c) for c in ("gauge", "vertical", "alignment")}
    batch = sample_profiles(specs, Om, dO, 6, seed=2024)
    assert batch.components == ("vertical", "alignment", "gauge")
    alone = sample_profiles(specs, Om, dO, None, seed=2024, sample_indices=[4])
    np.testing.assert_array_equal(alone.phase[0], batch.phase[4])
    x = np.linspace(-20.0, 400.0, 57)
    # same phases and amplitudes; the sums differ only by BLAS summation order
    np.testing.assert_allclose(alone.evaluate(x)[0], batch.evaluate(x)[4], rtol=1e-12, atol=1e-17)
    np.testing.assert_array_equal(batch.select([4]).phase, alone.phase)
    # documented order: child j of SeedSequence(seed).spawn, one uniform((4, K)) draw
    child = np.random.SeedSequence(2024).spawn(6)[3]
    draw = np.random.default_rng(child).uniform(0.0, TWO_PI, size=(4, Om.size))
    np.testing.assert_array_equal(batch.phase[3], draw[[0, 1, 3]])
    # a component's phases do not depend on the other components simulated
    only = sample_profiles({"gauge": specs["gauge"]}, Om, dO, 6, seed=2024)
    np.testing.assert_array_equal(only.phase[:, 0], batch.phase[:, 2])
    np.testing.assert_allclose(batch.amplitude[0], np.sqrt(2 * specs["vertical"](Om) * dO))


def test_sample_variance_matches_band_quadrature():
    # r = Σ a_k cos θ_k at a fixed x, θ_k independent uniform: E r² = Σ a²/2 = σ_N², and
    # E r⁴ = 3σ_N⁴ - (3/8)Σ a⁴, so the mean of N values of r² has standard deviation
    # sqrt((2σ_N⁴ - (3/8)Σ a⁴)/N). Bound: 4 of those plus the grid (midpoint) error.
    lam = (1.0, 80.0)
    sp = spectrum("german_high", "vertical")
    Om, dO = wavenumber_grid(*lam, 400)
    N = 3000
    smp = sample_profiles({"vertical": sp}, Om, dO, N, seed=7)
    x = np.array([137.25])
    for m, weight in ((0, 1.0), (1, Om**2)):  # r and r′ (variance ∫Ω²S dΩ)
        values = smp.evaluate(x, derivative=m)[:, 0, 0]
        a = np.sqrt(2 * sp(Om) * dO * weight)
        var_grid = np.sum(a**2) / 2
        sd = math.sqrt((2 * var_grid**2 - 3 / 8 * np.sum(a**4)) / N)
        if m == 0:
            var_quad = sp.variance(*lam)
        else:
            var_quad, _ = integrate.quad(
                lambda w: w**2 * sp(np.array([w]))[0], TWO_PI / lam[1], TWO_PI / lam[0],
                limit=200, epsabs=0, epsrel=1e-10,
            )
        estimate = np.mean(values**2)
        assert abs(estimate - var_quad) <= 4 * sd + abs(var_grid - var_quad)
        assert abs(var_grid - var_quad) < 0.02 * var_quad


def test_sample_evaluation_chunks_and_derivatives():
    Om, dO = wavenumber_grid(1.0, 80.0, 1000)
    specs = {c: spectrum("german_low", c) for c in ("vertical", "cross_level")}
    smp = sample_profiles(specs, Om, dO, 2, seed=1)
    x = np.linspace(0.0, 300.0, 3000)  # forces several k-chunks
    r = smp.evaluate(x)
    j, c = 1, 1
    terms = smp.amplitude[c][:, None] * np.cos(np.outer(Om, x) + smp.phase[j, c][:, None])
    naive = np.sum(terms, axis=0)
    np.testing.assert_allclose(r[j, c], naive, atol=1e-12 * np.max(np.abs(naive)) * 10)
    h = 1e-4
    xs = np.array([3.3, 77.7, 250.0])
    d1 = (smp.evaluate(xs + h) - smp.evaluate(xs - h)) / (2 * h)
    d2 = (smp.evaluate(xs + h) - 2 * smp.evaluate(xs) + smp.evaluate(xs - h)) / h**2
    np.testing.assert_allclose(smp.evaluate(xs, 1), d1, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(smp.evaluate(xs, 2), d2, rtol=1e-3, atol=1e-6)
    assert smp.evaluate(x.reshape(30, 100)).shape == (2, 2, 30, 100)


def test_sample_errors():
    Om, dO = wavenumber_grid(1.0, 80.0, 200)
    with pytest.raises(CaseError, match="'alignment' spectrum"):
        sample_profiles({"vertical": spectrum("german_low", "alignment")}, Om, dO, 2, 0)
    with pytest.raises(CaseError, match="'roll'"):
        sample_profiles({"roll": spectrum("german_low", "alignment")}, Om, dO, 2, 0)
    with pytest.raises(CaseError, match="n_samples"):
        sample_profiles({"vertical": spectrum("german_low", "vertical")}, Om, dO, 0, 0)
    with pytest.raises(CaseError, match="seed"):
        sample_profiles({"vertical": spectrum("german_low", "vertical")}, Om, dO, 2, -3)
    with pytest.raises(CaseError, match="same length"):
        sample_profiles({"vertical": spectrum("german_low", "vertical")}, Om, dO[:-1], 2, 0)


# ---- rails -----------------------------------------------------------------------------


def test_rail_mapping():
    zv, ya, dh, yg = 0.004, -0.002, 0.001, 0.0006
    ZL, ZR, YL, YR = RAIL_MAP @ np.array([zv, ya, dh, yg])
    assert (ZL, ZR, YL, YR) == pytest.approx((zv + dh / 2, zv - dh / 2, ya + yg / 2, ya - yg / 2))
    assert ZL - ZR == pytest.approx(dh) and YL - YR == pytest.approx(yg)
    z = np.array([[1 + 2j, 3j], [0.5, -1j]])  # (components, points), complex
    out = rail_irregularities(z, components=("cross_level", "vertical"))
    np.testing.assert_allclose(out, rail_map(("cross_level", "vertical")) @ z)
    np.testing.assert_allclose(out[0], z[1] + z[0] / 2)
    np.testing.assert_allclose(out[2:], 0.0)
    Om, dO = wavenumber_grid(1.0, 80.0, 200)
    smp = sample_profiles({c: spectrum("german_low", c) for c in COMPONENTS}, Om, dO, 2, 3)
    x = np.array([1.0, 2.0])
    r = smp.evaluate(x)
    np.testing.assert_allclose(smp.rails(x)[:, 3], r[:, 1] - r[:, 3] / 2)


# ---- pseudo-excitation -----------------------------------------------------------------


def test_pseudo_excitation_formula_and_derivatives():
    Om, dO = wavenumber_grid(1.0, 80.0, 150)
    S = np.stack([spectrum("german_low", c)(Om) for c in ("vertical", "alignment")])
    mod = Modulation(start=0.0, taper_length=10.0)
    x = np.array([-3.0, 2.0, 5.0, 9.5, 40.0])
    pe = pseudo_excitation(S, dO, Om, x, mod)
    assert pe.r.shape == (2, 150, 5)
    ref = mod.g(x)[None, None] * np.sqrt(S * dO)[..., None] * np.exp(1j * np.outer(Om, x))[None]
    np.testing.assert_allclose(pe.r, ref, rtol=1e-13, atol=0)
    np.testing.assert_allclose(np.sum(np.abs(pe.r) ** 2, axis=1),
                               mod.g(x)[None] ** 2 * np.sum(S * dO, axis=1)[:, None], rtol=1e-12)
    h = 1e-5
    p, m0 = pseudo_excitation(S, dO, Om, x + h, mod), pseudo_excitation(S, dO, Om, x - h, mod)
    scale = np.max(np.abs(pe.dr_dx))
    np.testing.assert_allclose(pe.dr_dx, (p.r - m0.r) / (2 * h), atol=1e-7 * scale)
    scale2 = np.max(np.abs(pe.d2r_dx2))
    np.testing.assert_allclose(pe.d2r_dx2, (p.dr_dx - m0.dr_dx) / (2 * h), atol=1e-7 * scale2)
    # time derivatives at speed v: d/dt = v d/dx
    v, t, x0 = 80.0, 0.07, 1.0
    dt = 1e-7

    def at(tt):
        return pseudo_excitation(S[0], dO, Om, np.array([x0 + v * tt]), mod)

    fd_t = (at(t + dt).r[:, 0] - at(t - dt).r[:, 0]) / (2 * dt)
    np.testing.assert_allclose(v * at(t).dr_dx[:, 0], fd_t, rtol=1e-5, atol=1e-12)
    plain = pseudo_excitation(S[0], dO, Om, x)
    np.testing.assert_allclose(np.abs(plain.r), np.sqrt(S[0] * dO)[:, None] * np.ones(5),
                               rtol=1e-13)
    with pytest.raises(CaseError, match="last axis of length 150"):
        pseudo_excitation(S[:, :-1], dO, Om, x)
