"""Verdicts against the standards (modaltsb.post.verdicts): Sperling's index against its
closed form, the deck filter against the Butterworth gain, the limits and their choice
from the case, the statistic of each method, the stored form in a result file."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
import xarray as xr

from modaltsb.case import case_to_toml, load_case
from modaltsb.post.verdicts import (
    attach_verdicts,
    butterworth_gain,
    deck_cutoff,
    lowpass,
    read_verdicts,
    sperling_bound_from_std,
    sperling_from_history,
    sperling_from_psd,
    sperling_index,
    verdict_records,
    verdicts,
)
from modaltsb.results import open_result, write_netcdf
from modaltsb.solvers.pem import run_pem

TWO_PI = 2 * math.pi


def sperling_closed_form(a: float, f: float, direction: str) -> float:
    """W = 0.896 (A³ F(f)/f)^(1/10), A in cm s-2 (Sperling; GB 5599-85), with the weighting
    F(f) written out from the standard's table."""
    if direction == "z":
        F = 0.325 * f**2 if f < 5.9 else (400 / f**2 if f < 20 else 1.0)
    else:
        F = 0.8 * f**2 if f < 5.4 else (650 / f**2 if f < 26 else 1.0)
    A = 100 * a
    return 0.896 * (A**3 * F / f) ** 0.1


def result(method: str, over=None, n_t: int = 2001, dt: float = 1e-3, n_span: int = 1,
           n_wheelset: int = 4, **variables) -> xr.Dataset:
    """A result dataset in the layout of docs/results.md, one trailer, given variables
    (name → (dims, values)); the case of ``over`` in its ``case`` attribute."""
    case = load_case(overrides=over or {})
    t = np.arange(n_t) * dt
    ds = xr.Dataset(
        {k: (d, np.asarray(v, float), {"units": u}) for k, (d, v, u) in variables.items()},
        coords={"time": ("time", t, {"units": "s"}), "car": [1], "car_name": ("car", ["trailer"]),
                "wheelset": np.arange(1, n_wheelset + 1),
                "wheelset_car": ("wheelset", np.ones(n_wheelset, int)),
                "side": ["left", "right"], "span": np.arange(1, n_span + 1)})
    ds.attrs.update(method=method, case=case_to_toml(case), dt=dt, speed=300 / 3.6, k=3.0,
                    title="synthetic result", modaltsb_version="test")
    return ds


def by_check(ds, **kw) -> dict:
    out = {}
    for v in verdict_records(ds, **kw):
        out.setdefault(v.check, []).append(v)
    return out


# ---------------------------------------------------------------------------- Sperling


@pytest.mark.parametrize("direction,f", [("z", 2.0), ("z", 10.0), ("z", 25.0), ("y", 3.0),
                                         ("y", 8.0), ("y", 30.0)])
def test_sperling_of_a_pure_sine_is_the_closed_form(direction, f):
    """A sine of amplitude a at f (whole cycles in the record) through the FFT: Sperling's
    W = 0.896 (A³ F(f)/f)^(1/10), one branch of the weighting per frequency."""
    dt, T, a = 1e-3, 4.0, 0.3
    t = np.arange(int(round(T / dt))) * dt
    W = sperling_from_history(a * np.sin(TWO_PI * f * t + 0.4), dt, direction)
    assert W == pytest.approx(sperling_closed_form(a, f, direction), rel=1e-9)


def test_sperling_combines_harmonics_and_ignores_the_band_outside():
    """Two harmonics combine as (W1¹⁰ + W2¹⁰)^(1/10); below 0.5 Hz nothing counts."""
    dt = 1e-3
    t = np.arange(8000) * dt
    x = 0.2 * np.sin(TWO_PI * 1.5 * t) + 0.5 * np.cos(TWO_PI * 12.0 * t) + 0.4 * np.sin(
        TWO_PI * 0.25 * t)
    W1, W2 = sperling_closed_form(0.2, 1.5, "z"), sperling_closed_form(0.5, 12.0, "z")
    assert sperling_from_history(x, dt, "z") == pytest.approx((W1**10 + W2**10) ** 0.1,
                                                              rel=1e-9)
    assert sperling_index([0.4], [0.25], "z") == 0.0


def test_sperling_from_the_psd_is_the_harmonic_of_each_cell():
    """A PSD with one nonzero cell is the harmonic √(2 S ΔΩ) at f = vΩ/(2π)."""
    v = 300 / 3.6
    Om = np.array([0.3, 0.6, 0.9])
    dOm = np.full(3, 0.3)
    S = np.array([0.0, 0.02, 0.0])
    f = v * 0.6 / TWO_PI
    a = math.sqrt(2 * 0.02 * 0.3)
    assert sperling_from_psd(S, dOm, Om, v, "y") == pytest.approx(
        sperling_closed_form(a, f, "y"), rel=1e-12)


def test_sperling_bound_from_sigma():
    """Of all harmonic sets with the same mean square σ² = Σ a_i²/2 none exceeds the bound,
    which one harmonic √2 σ at the peak of F(f)/f reaches."""
    rng = np.random.default_rng(3)
    for direction, f_worst in (("z", 5.9), ("y", 5.4)):
        sigma = 0.35
        assert sperling_bound_from_std(sigma, direction) == pytest.approx(
            sperling_closed_form(math.sqrt(2) * sigma, f_worst, direction), rel=1e-12)
        for _ in range(200):
            n = rng.integers(1, 30)
            a = rng.random(n)
            a *= math.sqrt(2) * sigma / math.sqrt(np.sum(a**2))
            f = rng.uniform(0.5, 40.0, n)
            assert sperling_index(a, f, direction) <= sperling_bound_from_std(sigma,
                                                                              direction)


# ----------------------------------------------------------------------- deck filter


def test_deck_cutoff_and_span_frequencies():
    """f1 of the simply supported span: the girder alone gives the paper's 5.72 Hz
    (PARAMETERS.md: 32.5 m), girder + slab track 5.58 Hz of the 3D model within 0.5 %;
    f3 = 9 f1; f_c = max(30 Hz, 1.5 f1, f3)."""
    f1, f3, fc = deck_cutoff(load_case(overrides={"track.kind": "none"}))
    assert f1 == pytest.approx(5.72, abs=0.005)
    assert f3 == pytest.approx(9 * f1) and fc == pytest.approx(f3)
    f1, _, _ = deck_cutoff(load_case())
    assert f1 == pytest.approx(5.58, rel=5e-3)
    f1, f3, fc = deck_cutoff(load_case(overrides={"bridge.span_length": 80.0}))
    assert f3 < 30.0 and fc == 30.0


def test_lowpass_follows_the_butterworth_gain():
    """A sine through the zero-phase filter keeps √(|H|⁴) = |H|² of its amplitude (away
    from the ends): 1/2 at f_c, ≈ 1 well below; at 3 f_c the digital filter's gain is the
    analog one at the pre-warped frequency tan(π f Δt)/tan(π f_c Δt) (bilinear transform),
    not 1/(1 + 3⁸)."""
    dt, fc = 1e-3, 40.0
    t = np.arange(4000) * dt
    mid = slice(1000, 3000)
    for f in (10.0, 40.0, 120.0):
        y = lowpass(np.sin(TWO_PI * f * t), dt, fc)
        warped = math.tan(math.pi * f * dt) / math.tan(math.pi * fc * dt)
        gain = 1 / (1 + warped**8)
        assert float(butterworth_gain(f, fc, dt=dt)) == pytest.approx(gain**2, rel=1e-12)
        assert np.max(np.abs(y[mid])) == pytest.approx(gain, rel=2e-3)
    assert butterworth_gain(fc, fc) == pytest.approx(0.25)
    assert butterworth_gain(3 * fc, fc) == pytest.approx(1 / (1 + 3**8) ** 2)
    # f_c at the Nyquist frequency: nothing to remove
    assert np.array_equal(lowpass(np.sin(TWO_PI * 7 * t), dt, 500.0), np.sin(TWO_PI * 7 * t))


def test_deck_limit_from_the_track_and_the_filter():
    """Deterministic: 4 sin(2π 5 t) + 3 sin(2π 200 t) on the girder.  Filtered at
    f_c ≈ 50 Hz the value is ≈ 4 (slab track: limit 5.0, pass); without the filter it
    would be ≈ 7 (fail); with track.kind = 'none' the ballasted 3.5 applies (fail)."""
    n_t, dt = 2001, 1e-3
    t = np.arange(n_t) * dt
    acc = 4.0 * np.sin(TWO_PI * 5 * t) + 3.0 * np.sin(TWO_PI * 200 * t)
    ds = result("deterministic", girder_acc_z=(("span", "time"), acc[None], "m s-2"))
    (v,) = by_check(ds)["deck_acceleration"]
    fc = deck_cutoff(load_case())[2]
    assert v.limit == 5.0 and v.status == "pass" and "A2.4.4.2.1" in v.source
    expected = 4.0 * math.sqrt(float(butterworth_gain(5.0, fc)))
    assert v.value == pytest.approx(expected, rel=2e-3)
    assert f"{fc:.3g} Hz" in v.filter
    (raw,) = by_check(ds, deck_cutoff_hz=1e4)["deck_acceleration"]
    assert raw.value == pytest.approx(np.max(np.abs(acc))) and raw.status == "fail"
    ds_none = result("deterministic", {"track.kind": "none"},
                     girder_acc_z=(("span", "time"), acc[None], "m s-2"))
    (v,) = by_check(ds_none)["deck_acceleration"]
    assert v.limit == 3.5 and v.status == "fail" and "ballasted" in v.note


def pem_deck(with_psd: bool) -> xr.Dataset:
    """A PEM result whose deck acceleration has two random harmonics, 10 Hz and 200 Hz,
    constant in time, and zero mean."""
    v = 300 / 3.6
    f = np.array([10.0, 200.0])
    Om = TWO_PI * f / v
    dOm = np.array([0.01, 0.02])
    S = np.array([2.0, 50.0])                                # [m2 s-4 / (rad m-1)]
    n_t = 401
    sigma = math.sqrt(np.sum(S * dOm))
    ds = result("pem", n_t=n_t,
                girder_acc_z=(("span", "time"), np.zeros((1, n_t)), "m s-2"),
                girder_acc_z_std=(("span", "time"), np.full((1, n_t), sigma), "m s-2"),
                girder_acc_z_max=(("span",), [3 * sigma], "m s-2"),
                girder_acc_z_peak=(("span",), [2.9 * sigma], "m s-2"))
    ds = ds.assign_coords(wavenumber=Om, psd_time=ds.time.values[::4])
    ds["wavenumber_width"] = ("wavenumber", dOm)
    ds["girder_acc_z_max"].attrs["k"] = 3.0
    if with_psd:
        ds["girder_acc_z_psd"] = (("wavenumber", "span", "psd_time"),
                                  np.broadcast_to(S[:, None, None], (2, 1, ds.psd_time.size)))
    return ds, S * dOm, f


def test_pem_deck_filtered_from_the_evolutionary_psd():
    """σ_f² = Σ_k S ΔΩ |H(f_k)|⁴ with f_k = vΩ_k/(2π): the 200 Hz harmonic is removed,
    the 10 Hz one kept; the value is |mean_f| + 3σ_f (mean 0).  Without the PSD the
    verdicts take ``_max`` and ``_peak`` as they are, marked unfiltered."""
    ds, var_k, f = pem_deck(True)
    fc = deck_cutoff(load_case())[2]
    rows = by_check(ds)["deck_acceleration"]
    assert len(rows) == 2
    sig_f = math.sqrt(float(np.sum(var_k * butterworth_gain(f, fc, dt=1e-3))))
    assert rows[0].value == pytest.approx(3 * sig_f, rel=1e-9)
    assert "filtered girder_acc_z_max" in rows[0].statistic
    assert "filtered girder_acc_z_peak" in rows[1].statistic
    assert 0 < rows[1].value < 3 * sig_f
    ds, _, _ = pem_deck(False)
    rows = by_check(ds)["deck_acceleration"]
    assert [r.value for r in rows] == [float(ds.girder_acc_z_max[0]),
                                       float(ds.girder_acc_z_peak[0])]
    assert all("unfiltered" in r.note and r.filter == "none" for r in rows)
    assert rows[0].statistic.startswith("girder_acc_z_max")
    assert rows[1].statistic.startswith("girder_acc_z_peak")


# ------------------------------------------------------------------- car body, wheels


def test_comfort_levels_and_lateral_limit():
    """EN 1990 A2 Table A2.9: 1.2 m s-2 is 'good' (pass at the required 'good', fail at
    'very good'); lateral 1.1 m s-2 fails 1.0."""
    t = np.arange(2001) * 1e-3
    ds = result("deterministic",
                carbody_acc_z=(("car", "time"), 1.2 * np.sin(TWO_PI * 1.5 * t)[None], "m s-2"),
                carbody_acc_y=(("car", "time"), 1.1 * np.sin(TWO_PI * 1.0 * t)[None], "m s-2"))
    v = by_check(ds)
    (z,) = v["carbody_acc_z"]
    assert z.value == pytest.approx(1.2, rel=1e-5) and z.grade == "good" and z.status == "pass"
    assert z.limit == 1.3 and "Table A2.9" in z.source and z.location == "car 1 (trailer)"
    (z,) = by_check(ds, comfort="very good")["carbody_acc_z"]
    assert z.status == "fail" and z.limit == 1.0
    (y,) = v["carbody_acc_y"]
    assert y.status == "fail" and y.limit == 1.0
    (s,) = v["sperling_z"]          # 1.2 m/s² at 1.5 Hz: whole cycles in the 2 s record
    assert s.value == pytest.approx(sperling_closed_form(1.2, 1.5, "z"), rel=1e-3)
    with pytest.raises(ValueError, match="comfort"):
        verdicts(ds, comfort="excellent")


def wheels(method="deterministic", over=None, **extra):
    n_t = 101
    t = np.linspace(0, 1, n_t)
    base = np.ones((4, 2, n_t))
    P = 7e4 * base
    P[2, 1, 50] = -100.0                          # wheelset 3, right: contact loss
    dc = 0.1 * base
    dc[1, 0, 30] = -0.9                           # |Q/P| = 0.9 at wheelset 2, left
    of = 0.5 * np.sin(TWO_PI * t) * base
    e = 1e-3 * base
    e[3, 1, 10] = 0.009                           # 9 mm at wheelset 4, right
    return result(method, over, n_t=n_t, dt=0.01,
                  wheel_force_z=(("wheelset", "side", "time"), P, "N"),
                  derailment_coefficient=(("wheelset", "side", "time"), dc, "1"),
                  offload_factor=(("wheelset", "side", "time"), of, "1"),
                  wheel_rail_offset_y=(("wheelset", "side", "time"), e, "m"), **extra)


def test_wheel_checks_and_warnings():
    """|Q/P| 0.9 > 0.8 fails; ΔP/P̄ 0.5 ≤ 0.6 passes (its sign counts: the loading half
    of the sine does not unload); P ≤ 0 is contact loss; 9 mm exceeds the 8 mm flange
    clearance of the built-in trailer, not a vehicle's own 10 mm."""
    v = by_check(wheels())
    (dc,) = v["derailment_coefficient"]
    assert dc.value == pytest.approx(0.9) and dc.status == "fail" and dc.limit == 0.8
    assert dc.location == "wheelset 2 (car 1), left" and "TB 10621" in dc.source
    (of,) = v["offload_factor"]
    assert of.value == pytest.approx(0.5 * np.sin(TWO_PI * 0.25), rel=1e-3)
    assert of.status == "pass" and of.limit == 0.6
    (cl,) = v["contact_loss"]
    assert cl.value == -100.0 and cl.status == "fail" and cl.comparison == ">"
    assert cl.location == "wheelset 3 (car 1), right"
    (fl,) = v["flange_contact"]
    assert fl.value == 0.009 and fl.limit == 0.008 and fl.status == "fail"
    own = {"train.cars": ["wide"], "vehicles.wide.kind": "car23",
           "vehicles.wide.flange_clearance": 0.01}
    (fl,) = by_check(wheels(over=own))["flange_contact"]
    assert fl.limit == 0.01 and fl.status == "pass"


def test_random_results_use_their_statistics():
    """PEM: one verdict per ``_max`` and ``_peak``, their values verbatim; Monte Carlo the
    same variables named as sample statistics; random contact loss is mean P − 3σ_P."""
    n = 101
    for method, word in (("pem", "expected maximum"), ("monte_carlo", "sample mean")):
        ds = wheels(method, wheel_force_z_std=(("wheelset", "side", "time"),
                                               np.full((4, 2, n), 2.5e4), "N"),
                    derailment_coefficient_max=(("wheelset", "side"), np.full((4, 2), 0.5),
                                                "1"),
                    derailment_coefficient_peak=(("wheelset", "side"), np.full((4, 2), 0.4),
                                                 "1"))
        ds.derailment_coefficient_peak.attrs["estimator"] = "vanmarcke"
        ds["derailment_coefficient_max"][2, 0] = 0.85
        rows = by_check(ds)["derailment_coefficient"]
        assert [r.value for r in rows] == [0.85, 0.4]
        assert [r.status for r in rows] == ["fail", "pass"]
        assert rows[0].statistic.startswith("derailment_coefficient_max")
        assert word in rows[1].statistic
        (cl,) = by_check(ds)["contact_loss"]
        assert cl.value == pytest.approx(-100 - 3 * 2.5e4) and "3 sigma_P" in cl.statistic


def test_stored_verdicts_survive_the_result_file(tmp_path):
    """attach_verdicts puts the records into the attributes as JSON; a written and re-read
    result gives them back unchanged."""
    ds = wheels()
    attach_verdicts(ds)
    assert ds.attrs["verdict_summary"].startswith("1 pass, 3 fail")
    path = write_netcdf(ds, tmp_path / "r.nc")
    back = read_verdicts(open_result(path))
    ref = verdict_records(ds)
    assert len(back) == len(ref)
    for a, b in zip(back, ref):
        assert a.check == b.check and a.status == b.status and a.location == b.location
        assert a.value == pytest.approx(b.value) and a.limit == b.limit
    with pytest.raises(KeyError, match="no verdicts"):
        read_verdicts(wheels())
    with pytest.raises(ValueError, match="method"):
        verdicts(xr.Dataset(attrs={"method": "modes"}))


def test_pem_run_car_body_verdicts():
    """A real PEM run (one trailer on rigid track, car-body PSDs kept): the car-body
    verdicts are the dataset's own ``_max`` and ``_peak``; Sperling from the PSD lies
    below the bound from σ at every PSD instant, as the bound's theorem says."""
    case = load_case(overrides={
        "track.kind": "rigid", "train.cars": ["trailer"], "analysis.duration": 0.3,
        "analysis.dt": 2e-3, "analysis.workers": 1, "irregularity.grid": "uniform",
        "irregularity.n_wavenumbers": 8, "irregularity.wavelength_min": 3.0,
        "irregularity.wavelength_max": 30.0,
        "output.psd": ["carbody_acc_z", "carbody_acc_y"], "output.psd_every": 5})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ds = run_pem(case)
    v = by_check(ds)
    assert "deck_acceleration" not in v                     # no structure
    z = v["carbody_acc_z"]
    assert [r.value for r in z] == [float(ds.carbody_acc_z_max.max()),
                                    float(ds.carbody_acc_z_peak.max())]
    (s,) = v["sperling_z"]
    assert "evolutionary PSD" in s.statistic and s.value > 0
    v_ = ds.attrs["speed"]
    S = ds.carbody_acc_z_psd.isel(car=0).transpose("psd_time", "wavenumber").values
    sig = ds.carbody_acc_z_std.isel(car=0).values[::5]
    for Sk, sk in zip(S, sig):
        W = sperling_from_psd(Sk, ds.wavenumber_width.values, ds.wavenumber.values, v_, "z")
        assert W <= sperling_bound_from_std(sk, "z") * (1 + 1e-12)


def test_without_a_case_and_without_a_car_body():
    """No ``case`` attribute: the stricter ballasted deck limit, no filter, the default
    8 mm flange clearance, each said in the note.  NaN car-body accelerations (axle-load
    vehicles) give no car-body or Sperling verdict."""
    t = np.linspace(0, 1, 101)                          # the time grid of wheels()
    ds = wheels(girder_acc_z=(("span", "time"), 4.0 * np.sin(TWO_PI * 3.25 * t)[None],
                              "m s-2"),
                carbody_acc_z=(("car", "time"), np.full((1, 101), np.nan), "m s-2"),
                carbody_acc_y=(("car", "time"), np.full((1, 101), np.nan), "m s-2"))
    del ds.attrs["case"]
    v = by_check(ds)
    (deck,) = v["deck_acceleration"]
    assert deck.limit == 3.5 and deck.filter == "none" and "no case attribute" in deck.note
    assert deck.value == pytest.approx(4.0, rel=1e-3) and deck.status == "fail"
    (fl,) = v["flange_contact"]
    assert fl.limit == 0.008 and "default flange clearance" in fl.note
    assert not {"carbody_acc_z", "carbody_acc_y", "sperling_z", "sperling_y"} & set(v)
    assert math.isnan(sperling_index([np.nan], [2.0], "z"))
