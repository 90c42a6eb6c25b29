"""Verdicts of a result against the standards: limit, source, value found, statistic,
pass or fail (``docs/verdicts.md``).

:func:`verdicts` reads a result dataset of any method (``deterministic``, ``pem``,
``monte_carlo``; ``docs/results.md``, ``docs/random.md``) and its case (the ``case``
attribute, TOML text) and checks

- the deck vertical acceleration (``girder_acc_z``) against EN 1990:2002+A1:2005 Annex A2,
  A2.4.4.2.1(4)P: 3.5 m s-2 for ballasted track, 5.0 m s-2 for direct-fastened
  (ballastless, slab) track, frequencies up to max(30 Hz, 1.5 f1, f3) of the span
  (also EN 1991-2:2003 6.4.6.5(3)); the acceleration is low-pass filtered at that
  frequency (:func:`lowpass`, :func:`deck_cutoff`);
- the vertical car-body acceleration against the comfort levels of EN 1990 A2 Table A2.9
  (1.0 very good, 1.3 good, 2.0 acceptable m s-2) and the lateral one against 1.0 m s-2
  (TB 10621-2014, train–bridge dynamic-response criteria);
- Sperling's ride index W_z, vertical and lateral (:func:`sperling_index`), against the
  passenger-car grades of GB 5599-85 (2.5 excellent, 2.75 good, 3.0 acceptable);
- the derailment coefficient |Q/P| ≤ 0.8 and the offload factor ΔP/P̄ ≤ 0.6
  (TB 10621-2014);
- the contact-loss and flange warnings of the solvers (P > 0, or mean P − 3σ_P > 0;
  |e| or |mean| + 3σ of the lateral wheel-to-rail offset within the flange clearance).

Deterministic runs are judged on max |y| over time; PEM on ``<name>_max`` (max over time of
|mean| + kσ) and ``<name>_peak`` (expected maximum), one verdict each; Monte Carlo on its
sample statistics (``<name>_max`` with the sample mean and σ, ``<name>_peak`` the sample
mean of max_t |y_j|).  Every verdict names the statistic it used.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import asdict, dataclass

import numpy as np
import xarray as xr

__all__ = ["Verdict", "verdicts", "verdict_records", "attach_verdicts", "read_verdicts",
           "result_case",
           "sperling_weighting", "sperling_index", "sperling_from_history",
           "sperling_from_psd", "sperling_bound_from_std", "deck_cutoff", "lowpass",
           "butterworth_gain", "LIMITS"]

#: The limits and their sources: check → (limit, unit, source).
LIMITS = {
    "deck_acceleration_ballasted": (3.5, "m s-2", "EN 1990:2002+A1:2005 A2.4.4.2.1(4)P "
                                    "(gamma_bt, ballasted track)"),
    "deck_acceleration_ballastless": (5.0, "m s-2", "EN 1990:2002+A1:2005 A2.4.4.2.1(4)P "
                                      "(gamma_df, direct-fastened / ballastless track)"),
    "carbody_acc_z": (None, "m s-2", "EN 1990:2002+A1:2005 A2.4.4.3.1, Table A2.9 (b_v)"),
    "carbody_acc_y": (1.0, "m s-2", "TB 10621-2014, train-bridge dynamic response: car-body "
                      "lateral acceleration"),
    "sperling": (3.0, "1", "GB 5599-85, Sperling ride index W_z of passenger cars"),
    "derailment_coefficient": (0.8, "1", "TB 10621-2014, train-bridge dynamic response: "
                               "derailment coefficient Q/P"),
    "offload_factor": (0.6, "1", "TB 10621-2014, train-bridge dynamic response: wheel "
                       "load reduction rate dP/P"),
    "contact_loss": (0.0, "N", "modaltsb: linear close-contact model valid only while P > 0 "
                     "(MODEL.md section 3)"),
    "flange_contact": (None, "m", "modaltsb: flange clearance of the vehicle "
                       "(vehicles.<name>.flange_clearance)"),
}

#: EN 1990 A2 Table A2.9: level of comfort → vertical car-body acceleration b_v [m s-2].
COMFORT_LEVELS = {"very good": 1.0, "good": 1.3, "acceptable": 2.0}

#: GB 5599-85 passenger cars: grade → upper bound of W_z.
SPERLING_GRADES = {"excellent": 2.5, "good": 2.75, "acceptable": 3.0}

#: Sperling frequency band evaluated [Hz] (the weighting F(f) starts at 0.5 Hz).
SPERLING_BAND = (0.5, 40.0)

#: Order of the Butterworth low-pass of the deck acceleration (applied forward and back).
FILTER_ORDER = 4

#: Standard deviations of the contact-loss and flange checks of random results (as the
#: solvers' warnings, ``check_random_limits``).
WARNING_K = 3.0

_METHODS = ("deterministic", "pem", "monte_carlo")
_FIELDS = ("check", "quantity", "response", "statistic", "location", "value", "units",
           "limit", "comparison", "utilization", "status", "grade", "source", "filter",
           "note")


@dataclass(frozen=True)
class Verdict:
    """One check of a result against a limit.

    Attributes
    ----------
    check : str
        Identifier (``deck_acceleration``, ``carbody_acc_z``, ``carbody_acc_y``,
        ``sperling_z``, ``sperling_y``, ``derailment_coefficient``, ``offload_factor``,
        ``contact_loss``, ``flange_contact``).
    quantity : str
        What is checked, in words.
    response : str
        The result variable(s) the value comes from.
    statistic : str
        How the value was formed (max |y|, ``<name>_max``, ``<name>_peak``, …).
    location : str
        The governing element (``span 3``, ``car 2 (trailer)``, ``wheelset 5, left``).
    value : float
        The value found [units].
    units : str
        UDUNITS spelling of the unit of value and limit.
    limit : float
        The limit [units].
    comparison : str
        ``"<="`` (value must not exceed the limit) or ``">"`` (value must exceed it).
    utilization : float
        value / limit for ``"<="``; NaN for ``">"``.
    status : str
        ``"pass"`` or ``"fail"``.
    grade : str
        Comfort level or ride grade reached (empty where the standard has none).
    source : str
        Standard and clause of the limit.
    filter : str
        Filter applied before the value was formed (``"none"`` if none).
    note : str
        Assumptions behind the value.
    """

    check: str
    quantity: str
    response: str
    statistic: str
    location: str
    value: float
    units: str
    limit: float
    comparison: str
    utilization: float
    status: str
    grade: str
    source: str
    filter: str
    note: str


# ------------------------------------------------------------------------------ Sperling


def sperling_weighting(f, direction: str) -> np.ndarray:
    """Sperling's frequency weighting F(f) (GB 5599-85).

    Vertical: F = 0.325 f² (0.5–5.9 Hz), 400/f² (5.9–20 Hz), 1 (> 20 Hz);
    lateral: F = 0.8 f² (0.5–5.4 Hz), 650/f² (5.4–26 Hz), 1 (> 26 Hz); 0 below 0.5 Hz.

    Parameters
    ----------
    f : array_like
        Frequencies [Hz].
    direction : {"z", "y"}
        Vertical or lateral.

    Returns
    -------
    numpy.ndarray
        F(f) [1].
    """
    f = np.asarray(f, dtype=float)
    if direction == "z":
        f1, c1, c2, f2 = 5.9, 0.325, 400.0, 20.0
    elif direction == "y":
        f1, c1, c2, f2 = 5.4, 0.8, 650.0, 26.0
    else:
        raise ValueError(f"direction = {direction!r}: expected 'z' (vertical) or 'y' (lateral)")
    with np.errstate(divide="ignore"):
        F = np.where(f < f1, c1 * f * f, np.where(f < f2, c2 / (f * f), 1.0))
    return np.where(f >= SPERLING_BAND[0], F, 0.0)


def sperling_index(amplitude, f, direction: str) -> float:
    """Sperling's ride index of a sum of harmonics.

    W = 0.896 (Σ_i a_i³ F(f_i)/f_i)^(1/10), a_i the amplitude of harmonic i in cm s-2 and
    f_i its frequency in Hz (for one harmonic Sperling's W = 0.896 (a³ F(f)/f)^(1/10);
    harmonics combine as W = (Σ W_i¹⁰)^(1/10)).  Harmonics outside
    :data:`SPERLING_BAND` are left out.

    Parameters
    ----------
    amplitude : array_like
        Amplitudes a_i of the acceleration harmonics [m s-2].
    f : array_like
        Their frequencies [Hz].
    direction : {"z", "y"}
        Vertical or lateral weighting.

    Returns
    -------
    float
        W [1] (0 for no harmonic in the band; NaN for a NaN amplitude).
    """
    a = 100.0 * np.abs(np.asarray(amplitude, dtype=float))          # cm s-2
    f = np.asarray(f, dtype=float)
    if not np.all(np.isfinite(a)):
        return math.nan
    band = (f >= SPERLING_BAND[0]) & (f <= SPERLING_BAND[1])
    total = float(np.sum(a[band] ** 3 * sperling_weighting(f[band], direction) / f[band]))
    return 0.896 * total ** 0.1 if total > 0 else 0.0


def sperling_from_history(acc, dt: float, direction: str) -> float:
    """Sperling's index of an acceleration time history, from its FFT.

    The record's mean is removed; harmonic i of the discrete Fourier transform X_i of the n
    samples has the amplitude a_i = 2|X_i|/n at f_i = i/(n Δt) (exact for a harmonic that
    completes whole cycles in the record).

    Parameters
    ----------
    acc : array_like
        Acceleration samples [m s-2], shape (n,); NaN gives NaN.
    dt : float
        Sampling interval [s].
    direction : {"z", "y"}
        Vertical or lateral weighting.

    Returns
    -------
    float
        W [1].
    """
    x = np.asarray(acc, dtype=float)
    if not np.all(np.isfinite(x)):
        return math.nan
    n = x.size
    X = np.fft.rfft(x - x.mean())
    a = 2.0 * np.abs(X) / n
    f = np.fft.rfftfreq(n, dt)
    if n % 2 == 0:
        a[-1] /= 2.0                          # the Nyquist term is not doubled
    return sperling_index(a[1:], f[1:], direction)


def sperling_from_psd(S, dOmega, Omega, speed: float, direction: str) -> float:
    """Sperling's index of a random acceleration from its PSD on the PEM grid.

    Cell k is the harmonic of the spectral representation at f_k = vΩ_k/(2π) with the
    amplitude a_k = √(2 S(Ω_k) ΔΩ_k) (its mean square is S ΔΩ_k).

    Parameters
    ----------
    S : array_like
        One-sided PSD in wavenumber [m2 s-4 / (rad m-1)], shape (K,).
    dOmega, Omega : array_like
        Cell widths and midpoints [rad m-1], shape (K,).
    speed : float
        Train speed v [m s-1].
    direction : {"z", "y"}
        Vertical or lateral weighting.

    Returns
    -------
    float
        W [1].
    """
    S = np.maximum(np.asarray(S, dtype=float), 0.0)
    a = np.sqrt(2.0 * S * np.asarray(dOmega, dtype=float))
    f = speed * np.asarray(Omega, dtype=float) / (2 * math.pi)
    return sperling_index(a, f, direction)


def _worst_frequency(direction: str) -> float:
    """The frequency where F(f)/f is largest [Hz] (the end of the f² branch)."""
    return 5.9 if direction == "z" else 5.4


def sperling_bound_from_std(sigma: float, direction: str) -> float:
    """Upper bound of Sperling's index for a random acceleration of standard deviation σ.

    Of all sums of harmonics with Σ a_i²/2 = σ², W is largest for one harmonic of amplitude
    a = √2 σ at the frequency where F(f)/f peaks (5.9 Hz vertical, 5.4 Hz lateral):
    Σ a_i³ F_i/f_i ≤ max(F/f) Σ a_i³ ≤ max(F/f) (Σ a_i²)^(3/2).

    Parameters
    ----------
    sigma : float
        Standard deviation of the acceleration [m s-2].
    direction : {"z", "y"}
        Vertical or lateral weighting.

    Returns
    -------
    float
        W [1], an upper bound.
    """
    return sperling_index([math.sqrt(2.0) * sigma], [_worst_frequency(direction)], direction)


# ------------------------------------------------------------------- deck acceleration


def deck_cutoff(case) -> tuple[float, float, float]:
    """f1, f3 of a span and the highest frequency the deck check considers.

    Simply supported Euler–Bernoulli span: f_n = (n²π / 2L²) √(EI/m), with E I the girder's
    vertical bending stiffness and m the girder's mass per length plus, on slab track, the
    slab and both rails (they move with the deck below their own resonances); f3 = 9 f1
    (the third vertical bending mode).  EN 1990 A2.4.4.2.1(4)P: up to max(30 Hz, 1.5 f1,
    f3).  For natural frequencies of the model itself run ``modaltsb modes`` and pass the
    cut-off to :func:`verdicts`.

    Parameters
    ----------
    case : Case
        Uses ``bridge.span_length``, ``girder_E``, ``girder_I_vertical``, ``girder_mass``,
        ``track.kind``, ``slab_mass``, ``rail_mass``.

    Returns
    -------
    tuple of float
        (f1, f3, f_c) [Hz].
    """
    b, t = case.bridge, case.track
    m = b.girder_mass + ((t.slab_mass + 2 * t.rail_mass) if t.kind == "slab" else 0.0)
    f1 = math.pi / (2 * b.span_length ** 2) * math.sqrt(b.girder_E * b.girder_I_vertical / m)
    f3 = 9.0 * f1
    return f1, f3, max(30.0, 1.5 * f1, f3)


def butterworth_gain(f, cutoff_hz: float, order: int = FILTER_ORDER,
                     dt: float | None = None) -> np.ndarray:
    """Power gain of the zero-phase Butterworth low-pass of :func:`lowpass`.

    Forward and backward, the magnitude is |H|², so the power gain is |H|⁴, with
    |H|² = 1/(1 + (f/f_c)^(2n)) for the analog filter and, for the digital filter of
    :func:`lowpass` at sampling interval Δt (bilinear transform, pre-warped at f_c),
    |H|² = 1/(1 + (tan(π f Δt)/tan(π f_c Δt))^(2n)) below the Nyquist frequency.

    Parameters
    ----------
    f : array_like
        Frequencies [Hz].
    cutoff_hz : float
        f_c [Hz].
    order : int
        n.
    dt : float, optional
        Sampling interval Δt [s] of the digital filter; None: the analog gain.

    Returns
    -------
    numpy.ndarray
        |H(f)|⁴ [1]; 1 where :func:`lowpass` leaves the samples unchanged (f_c at or above
        0.99 × the Nyquist frequency), 0 at and above the Nyquist frequency otherwise.
    """
    f = np.abs(np.asarray(f, dtype=float))
    if dt is None:
        r = f / cutoff_hz
    else:
        if cutoff_hz >= 0.99 * 0.5 / dt:
            return np.ones_like(f)
        with np.errstate(invalid="ignore"):
            r = np.where(f * dt < 0.5, np.tan(math.pi * np.minimum(f * dt, 0.5 - 1e-12))
                         / math.tan(math.pi * cutoff_hz * dt), np.inf)
    return 1.0 / (1.0 + r ** (2 * order)) ** 2


def lowpass(y, dt: float, cutoff_hz: float, order: int = FILTER_ORDER) -> np.ndarray:
    """Zero-phase Butterworth low-pass along the last axis (``scipy.signal.sosfiltfilt``).

    Parameters
    ----------
    y : array_like
        Samples, time along the last axis.
    dt : float
        Sampling interval [s].
    cutoff_hz : float
        Cut-off f_c [Hz] (−3 dB of one pass, −6 dB forward and back).
    order : int
        Order n of the Butterworth filter.

    Returns
    -------
    numpy.ndarray
        The filtered samples; ``y`` unchanged where f_c is at or above 0.99 × the Nyquist
        frequency (nothing to remove).
    """
    from scipy.signal import butter, sosfiltfilt

    y = np.asarray(y, dtype=float)
    nyquist = 0.5 / dt
    if cutoff_hz >= 0.99 * nyquist:
        return y.copy()
    sos = butter(order, cutoff_hz, btype="low", fs=1.0 / dt, output="sos")
    n = y.shape[-1]
    pad = min(3 * (2 * len(sos) + 1), max(n - 1, 0))
    return sosfiltfilt(sos, y, axis=-1, padlen=pad)


# ---------------------------------------------------------------------------- helpers


def result_case(ds: xr.Dataset):
    """The case of a result, loaded from its ``case`` attribute (TOML text).

    Parameters
    ----------
    ds : xarray.Dataset
        A result.

    Returns
    -------
    tuple
        (Case or None, reason): the case, or None and why it could not be loaded.
    """
    from modaltsb.case import load_case
    from modaltsb.errors import CaseError

    text = ds.attrs.get("case")
    if not text:
        return None, "the result has no case attribute"
    fd, path = tempfile.mkstemp(suffix=".toml", prefix="modaltsb-case-")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(str(text))
        return load_case(path), ""
    except CaseError as exc:
        return None, f"the case attribute does not load ({exc})"
    finally:
        os.unlink(path)


def _method(ds: xr.Dataset) -> str:
    method = ds.attrs.get("method")
    if method not in _METHODS:
        raise ValueError(f"result method {method!r}: verdicts need a result of "
                         f"{', '.join(_METHODS)} (attribute 'method')")
    return method


def _location(ds: xr.Dataset, da: xr.DataArray, index: dict) -> str:
    """Words for the element ``index`` (dim → position) of ``da``."""
    parts = []
    for dim in da.dims:
        i = index[dim]
        value = ds[dim].values[i] if dim in ds.coords else i
        if dim == "car" and "car_name" in ds.coords:
            parts.append(f"car {value} ({ds.car_name.values[i]})")
        elif dim == "wheelset" and "wheelset_car" in ds.coords:
            parts.append(f"wheelset {value} (car {ds.wheelset_car.values[i]})")
        elif dim == "side":
            parts.append(str(value))
        else:
            parts.append(f"{dim} {value}")
    return ", ".join(parts) if parts else "-"


def _extreme(ds: xr.Dataset, da: xr.DataArray, lowest: bool = False):
    """(value, location) of the largest (or lowest) finite element of ``da``."""
    arr = np.asarray(da.values, dtype=float)
    if arr.size == 0 or not np.any(np.isfinite(arr)):
        return math.nan, "-"
    flat = np.nanargmin(arr) if lowest else np.nanargmax(arr)
    idx = dict(zip(da.dims, np.unravel_index(flat, arr.shape)))
    return float(arr.flat[flat]), _location(ds, da, idx)


def _record(check, quantity, response, statistic, location, value, units, limit, source,
            comparison="<=", grade="", filt="none", note="") -> dict:
    if comparison == "<=":
        ok = bool(value <= limit)
        util = value / limit if limit else math.nan
    else:
        ok = bool(value > limit)
        util = math.nan
    return dict(check=check, quantity=quantity, response=response, statistic=statistic,
                location=location, value=float(value), units=units, limit=float(limit),
                comparison=comparison, utilization=float(util),
                status="pass" if ok else "fail", grade=grade, source=source, filter=filt,
                note=note)


def _k(ds: xr.Dataset, name: str) -> float:
    var = ds.get(f"{name}_max")
    if var is not None and "k" in var.attrs:
        return float(var.attrs["k"])
    return float(ds.attrs.get("k", 3.0))


def _statistics(ds: xr.Dataset, name: str, method: str, absolute: bool = True):
    """[(statistic label, values over the elements)] of a response for its method."""
    if name not in ds:
        return []
    if method == "deterministic":
        da = ds[name]
        vals = (np.abs(da) if absolute else da).max("time")
        return [("max |y| over time" if absolute else "max y over time", vals)]
    out = []
    if f"{name}_max" in ds:
        k = _k(ds, name)
        who = "mean and sigma" if method == "pem" else "sample mean and sample sigma"
        out.append((f"{name}_max: max over time of |mean| + {k:g} sigma ({who})",
                    ds[f"{name}_max"]))
    if f"{name}_peak" in ds:
        if method == "pem":
            est = ds[f"{name}_peak"].attrs.get("estimator", "")
            label = f"{name}_peak: expected maximum of |y| ({est})".replace(" ()", "")
        else:
            label = f"{name}_peak: sample mean of max over time of |y_j|"
        out.append((label, ds[f"{name}_peak"]))
    return out


# --------------------------------------------------------------------------- the checks


def _deck(ds, method, case, cutoff, case_note) -> list[dict]:
    name = "girder_acc_z"
    if name not in ds:
        return []
    kind = case.track.kind if case is not None else None
    if kind == "slab":
        limit, units, source = LIMITS["deck_acceleration_ballastless"]
        note = "slab track: direct-fastened (ballastless) limit"
    else:
        limit, units, source = LIMITS["deck_acceleration_ballasted"]
        note = ("track.kind = 'none': the track is not modelled, the stricter ballasted "
                "limit is used" if kind == "none" else
                f"track type unknown ({case_note}): the stricter ballasted limit is used")
    source += "; EN 1991-2:2003 6.4.6.5(3)"
    if cutoff is not None:
        fc, how = cutoff, f"f_c = {cutoff:g} Hz given"
    elif case is not None:
        f1, f3, fc = deck_cutoff(case)
        how = (f"f_c = max(30 Hz, 1.5 f1, f3) = {fc:.3g} Hz, f1 = {f1:.3g} Hz and f3 = 9 f1 "
               f"of a simply supported span (girder + track mass)")
    else:
        fc, how = None, f"no cut-off: {case_note}"
    quantity = "deck vertical acceleration (girder axis at midspan)"
    filt_text = (f"zero-phase Butterworth low-pass, order {FILTER_ORDER} forward and back, "
                 f"{how}") if fc is not None else "none"
    dt = float(ds.attrs.get("dt", np.diff(ds.time.values[:2])[0]))
    out = []
    if method == "deterministic":
        y = lowpass(ds[name].values, dt, fc) if fc is not None else ds[name].values
        da = xr.DataArray(np.abs(y), dims=ds[name].dims).max("time")
        value, where = _extreme(ds, da)
        out.append(_record("deck_acceleration", quantity, name, "max |y| over time of the "
                           "filtered acceleration", where, value, units, limit, source,
                           filt=filt_text, note=note))
        return out
    psd = f"{name}_psd"
    if method == "pem" and fc is not None and psd in ds:
        out += _deck_pem_filtered(ds, name, fc, dt, quantity, units, limit, source,
                                  filt_text, note)
        return out
    if fc is None:
        why = case_note
    elif method == "monte_carlo":
        why = "Monte Carlo keeps no sample time histories"
    else:
        why = f"the result has no {psd} (add 'girder_acc_z' to output.psd)"
    for label, da in _statistics(ds, name, method):
        value, where = _extreme(ds, da)
        out.append(_record("deck_acceleration", quantity, name, label, where, value, units,
                           limit, source, filt="none", note=f"{note}; unfiltered ({why}): "
                           "conservative, the content above f_c is included"
                           + (f" ({how})" if fc is not None else "")))
    return out


def _deck_pem_filtered(ds, name, fc, dt, quantity, units, limit, source, filt, note):
    """PEM deck verdicts from the evolutionary PSD: σ_f² = Σ_k S ΔΩ |H(f_k)|⁴."""
    from modaltsb.solvers.random_common import expected_maximum

    S = ds[f"{name}_psd"].transpose("wavenumber", ..., "psd_time").values
    v = float(ds.attrs["speed"])
    Om, dOm = ds.wavenumber.values, ds.wavenumber_width.values
    f = v * Om / (2 * math.pi)
    w = (butterworth_gain(f, fc, dt=dt) * dOm).reshape((-1,) + (1,) * (S.ndim - 1))
    var = np.sum(S * w, axis=0)
    var_dot = np.sum(S * w * ((2 * math.pi * f) ** 2).reshape(w.shape), axis=0)
    lam1 = np.sum(S * w * (2 * math.pi * f).reshape(w.shape), axis=0)
    t_psd = ds.psd_time.values
    mean_f = lowpass(ds[name].values, dt, fc)
    mean_p = np.stack([np.interp(t_psd, ds.time.values, m) for m in
                       mean_f.reshape(-1, mean_f.shape[-1])]).reshape(var.shape)
    cov = 0.5 * np.gradient(var, t_psd, axis=-1) if t_psd.size > 1 else np.zeros_like(var)
    k = _k(ds, name)
    dims = ds[name].dims[:-1]
    mx = xr.DataArray(np.max(np.abs(mean_p) + k * np.sqrt(var), axis=-1), dims=dims)
    method = ds[f"{name}_peak"].attrs.get("estimator", "vanmarcke") \
        if f"{name}_peak" in ds else "vanmarcke"
    peak = xr.DataArray(expected_maximum(t_psd, mean_p, var, var_dot, cov, lam1, method),
                        dims=dims)
    assume = ("sigma_f from the evolutionary PSD with each wavenumber at f = v Omega/(2 pi) "
              "(exact for a time-invariant system; the free vibration of a time-varying "
              "one is assigned to the exciting wavenumber), the mean filtered in time, on "
              "psd_time")
    out = []
    for label, da in ((f"max over psd_time of |mean_f| + {k:g} sigma_f (filtered "
                       f"{name}_max)", mx),
                      (f"expected maximum of the filtered |y| ({method}; filtered "
                       f"{name}_peak, spectral moments from the PSD)", peak)):
        value, where = _extreme(ds, da)
        out.append(_record("deck_acceleration", quantity, name, label, where, value, units,
                           limit, source, filt=filt, note=f"{note}; {assume}"))
    return out


def _carbody(ds, method, comfort) -> list[dict]:
    out = []
    req = COMFORT_LEVELS[comfort]
    for name, direction in (("carbody_acc_z", "vertical"), ("carbody_acc_y", "lateral")):
        for label, da in _statistics(ds, name, method):
            value, where = _extreme(ds, da)
            if not math.isfinite(value):
                continue                          # axle-load vehicles: no car body
            _, units, source = LIMITS[name]
            if name == "carbody_acc_z":
                limit = req
                grade = next((lvl for lvl, b in COMFORT_LEVELS.items() if value <= b),
                             "below acceptable")
                note = f"required level of comfort: {comfort} ({req:g} m s-2)"
            else:
                limit, grade, note = LIMITS[name][0], "", ""
            out.append(_record(name, f"{direction} car-body acceleration", name, label,
                               where, value, units, limit, source, grade=grade, note=note))
    return out


def _sperling(ds, method) -> list[dict]:
    out = []
    limit, units, source = LIMITS["sperling"]
    dt = float(ds.attrs.get("dt", 0.0)) or float(np.diff(ds.time.values[:2])[0])
    for name, d in (("carbody_acc_z", "z"), ("carbody_acc_y", "y")):
        if name not in ds:
            continue
        da = ds[name].transpose(..., "time")          # elements (car, swept dims…), time
        dims, shape = da.dims[:-1], da.shape[:-1]
        mean = da.values.reshape(-1, da.shape[-1])
        W_mean = np.array([sperling_from_history(m, dt, d) for m in mean])
        if method == "deterministic":
            W, stat, note = W_mean, "W from the FFT of the time history (whole record)", ""
        elif method == "pem" and f"{name}_psd" in ds:
            S = ds[f"{name}_psd"].transpose(*dims, "psd_time", "wavenumber").values
            S = S.reshape((len(mean),) + S.shape[-2:])
            v = float(ds.attrs["speed"])
            W_r = np.array([[sperling_from_psd(s, ds.wavenumber_width.values,
                                               ds.wavenumber.values, v, d) for s in el]
                            for el in S]).max(axis=-1)
            W = (W_mean ** 10 + W_r ** 10) ** 0.1
            stat = ("W from the evolutionary PSD (harmonics sqrt(2 S dOmega) at f = v "
                    "Omega/(2 pi)) at the instant of largest W, combined with the mean's FFT")
            note = "(sum of W^10 of the mean and the random harmonics)"
        else:
            sig = ds[f"{name}_std"].max("time").transpose(*dims).values.reshape(-1)
            W_r = np.array([sperling_bound_from_std(s, d) if np.isfinite(s) else math.nan
                            for s in sig])
            W = (W_mean ** 10 + W_r ** 10) ** 0.1
            src = "sample sigma" if method == "monte_carlo" else "sigma"
            stat = (f"upper bound of W from the max over time of the {src}: one harmonic "
                    f"sqrt(2) sigma at {_worst_frequency(d):g} Hz, combined with the mean's "
                    "FFT")
            note = ("no PSD of the car-body acceleration in the result"
                    + (" (add it to output.psd)" if method == "pem" else ""))
        value, where = _extreme(ds, xr.DataArray(W.reshape(shape), dims=dims))
        if not math.isfinite(value):
            continue
        grade = next((g for g, b in SPERLING_GRADES.items() if value <= b), "unacceptable")
        word = "vertical" if d == "z" else "lateral"
        out.append(_record(f"sperling_{d}", f"Sperling ride index W_z, {word}", name, stat,
                           where, value, units, limit, source, grade=grade,
                           filt=f"Sperling weighting F(f), {SPERLING_BAND[0]:g}-"
                                f"{SPERLING_BAND[1]:g} Hz", note=note))
    return out


def _wheels(ds, method) -> list[dict]:
    out = []
    for name, quantity, absolute in (("derailment_coefficient", "derailment coefficient "
                                      "|Q/P|", True),
                                     ("offload_factor", "offload factor dP/P_static",
                                      False)):
        limit, units, source = LIMITS[name]
        note = ""
        if name == "derailment_coefficient" and method == "pem":
            note = "first-order sigma of Q/P about the mean wheel forces (docs/random.md)"
        elif name == "derailment_coefficient" and method == "monte_carlo":
            note = "Q_j/P_j per sample, not linearised"
        elif name == "offload_factor" and method != "deterministic":
            note = "|mean| + k sigma: the loading side counts too (conservative)"
        for label, da in _statistics(ds, name, method, absolute):
            value, where = _extreme(ds, da)
            if math.isfinite(value):
                out.append(_record(name, quantity, name, label, where, value, units, limit,
                                   source, note=note))
    return out


def _warnings(ds, method, case, case_note) -> list[dict]:
    out = []
    if "wheel_force_z" in ds:
        _, units, source = LIMITS["contact_loss"]
        P = ds.wheel_force_z
        if method == "deterministic" or "wheel_force_z_std" not in ds:
            low, stat = P.min("time"), "min P over time"
        else:
            low = (P - WARNING_K * ds.wheel_force_z_std).min("time")
            stat = f"min over time of mean P - {WARNING_K:g} sigma_P"
        value, where = _extreme(ds, low, lowest=True)
        if math.isfinite(value):
            out.append(_record("contact_loss", "vertical wheel-rail contact force P > 0",
                               "wheel_force_z", stat, where, value, units, 0.0, source,
                               comparison=">", note="contact loss: the linear model is "
                               "not valid where this fails"))
    if "wheel_rail_offset_y" in ds:
        from modaltsb.vehicle.train import FLANGE_CLEARANCE, vehicle_spec

        _, units, source = LIMITS["flange_contact"]
        e = np.abs(ds.wheel_rail_offset_y)
        if method == "deterministic" or "wheel_rail_offset_y_std" not in ds:
            stat = "max |e| over time"
        else:
            e = e + WARNING_K * ds.wheel_rail_offset_y_std
            stat = f"max over time of |mean e| + {WARNING_K:g} sigma_e"
        emax = e.max("time")
        if case is not None:
            names = list(case.train.cars)
            clearance = np.array([vehicle_spec(case, names[int(c) - 1])[2]
                                  for c in ds.wheelset_car.values])
            note = "flange contact is outside the linear model"
        else:
            clearance = np.full(ds.sizes["wheelset"], FLANGE_CLEARANCE)
            note = (f"the default flange clearance {FLANGE_CLEARANCE:g} m ({case_note}); "
                    "flange contact is outside the linear model")
        ratio = emax / xr.DataArray(clearance, dims=("wheelset",))
        _, where = _extreme(ds, ratio)
        idx = np.unravel_index(int(np.nanargmax(ratio.values)), ratio.shape)
        j = idx[list(ratio.dims).index("wheelset")]
        out.append(_record("flange_contact", "lateral wheel-to-rail offset within the "
                           "flange clearance", "wheel_rail_offset_y", stat, where,
                           float(emax.values[idx]), units, float(clearance[j]), source,
                           note=note))
    return out


# --------------------------------------------------------------------------- public API


def verdict_records(ds: xr.Dataset, comfort: str = "good",
                    deck_cutoff_hz: float | None = None) -> list[Verdict]:
    """The verdicts of a result as a list of :class:`Verdict` (see :func:`verdicts`).

    Parameters
    ----------
    ds : xarray.Dataset
        A result of :func:`modaltsb.run` (or :func:`modaltsb.open_result`).
    comfort : {"very good", "good", "acceptable"}
        Level of comfort the vertical car-body acceleration must reach (EN 1990 A2 Table
        A2.9; the project specifies it).
    deck_cutoff_hz : float, optional
        Highest frequency of the deck check [Hz] (default from :func:`deck_cutoff`).

    Returns
    -------
    list of Verdict
    """
    if comfort not in COMFORT_LEVELS:
        raise ValueError(f"comfort = {comfort!r}: allowed levels are "
                         f"{', '.join(repr(c) for c in COMFORT_LEVELS)}")
    if deck_cutoff_hz is not None and not deck_cutoff_hz > 0:
        raise ValueError(f"deck_cutoff_hz = {deck_cutoff_hz!r}: must be > 0 [Hz]")
    method = _method(ds)
    case, case_note = result_case(ds)
    rows = (_deck(ds, method, case, deck_cutoff_hz, case_note) + _carbody(ds, method, comfort)
            + _sperling(ds, method) + _wheels(ds, method) + _warnings(ds, method, case, case_note))
    return [Verdict(**r) for r in rows]


def verdicts(ds: xr.Dataset, comfort: str = "good",
             deck_cutoff_hz: float | None = None) -> xr.Dataset:
    """The verdicts of a result against the standards (``docs/verdicts.md``).

    Parameters
    ----------
    ds : xarray.Dataset
        A result of :func:`modaltsb.run` of method ``deterministic``, ``pem`` or
        ``monte_carlo`` (its ``case`` attribute gives the track type, the span and the
        vehicles' flange clearances).
    comfort : {"very good", "good", "acceptable"}
        Required level of comfort (EN 1990 A2 Table A2.9).
    deck_cutoff_hz : float, optional
        Highest frequency of the deck-acceleration check [Hz]; default
        max(30 Hz, 1.5 f1, f3) from :func:`deck_cutoff`.

    Returns
    -------
    xarray.Dataset
        Dim ``verdict`` (one per check and statistic), variables ``check``, ``quantity``,
        ``response``, ``statistic``, ``location``, ``units``, ``comparison``, ``status``
        (``pass``/``fail``), ``grade``, ``source``, ``filter``, ``note`` (text) and
        ``value``, ``limit`` [in ``units`` of the same verdict], ``utilization`` (value /
        limit, 1).  Attributes ``n_pass``, ``n_fail`` and ``method``.  Checks whose
        response the result lacks are absent.

    Raises
    ------
    ValueError
        A dataset that is not a result of the three methods; an unknown comfort level.
    """
    rows = verdict_records(ds, comfort, deck_cutoff_hz)
    data = {f: [getattr(r, f) for r in rows] for f in _FIELDS}
    out = xr.Dataset(
        {f: (("verdict",), np.array(v, dtype=float if f in ("value", "limit", "utilization")
                                    else object)) for f, v in data.items()},
        coords={"verdict": np.arange(len(rows))})
    out["value"].attrs["long_name"] = "value found (unit: units of the same verdict)"
    out["limit"].attrs["long_name"] = "limit (unit: units of the same verdict)"
    out["utilization"].attrs.update(long_name="value / limit", units="1")
    status = [r.status for r in rows]
    out.attrs.update(method=ds.attrs.get("method", ""), n_pass=status.count("pass"),
                     n_fail=status.count("fail"))
    return out


def attach_verdicts(ds: xr.Dataset, comfort: str = "good",
                    deck_cutoff_hz: float | None = None) -> xr.Dataset:
    """Store the verdicts in a result's attributes (in place), for the netCDF file.

    ``verdicts``: the records of :func:`verdicts` as JSON text (a list of objects with the
    fields of :class:`Verdict`); ``verdict_summary``: e.g. ``"9 pass, 1 fail: fail:
    deck_acceleration"``.  Attributes, because the values of different checks carry
    different units (a netCDF variable has one).

    Parameters
    ----------
    ds : xarray.Dataset
        A result (see :func:`verdicts`).
    comfort : {"very good", "good", "acceptable"}
        Required level of comfort.
    deck_cutoff_hz : float, optional
        Highest frequency of the deck check [Hz].

    Returns
    -------
    xarray.Dataset
        ``ds`` itself.
    """
    rows = verdict_records(ds, comfort, deck_cutoff_hz)
    ds.attrs["verdicts"] = json.dumps([_jsonable(asdict(r)) for r in rows])
    failed = sorted({r.check for r in rows if r.status == "fail"})
    n_fail = sum(r.status == "fail" for r in rows)
    text = f"{len(rows) - n_fail} pass, {n_fail} fail"
    ds.attrs["verdict_summary"] = text + (f": fail: {', '.join(failed)}" if failed else "")
    return ds


def _jsonable(record: dict) -> dict:
    return {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in record.items()}


def read_verdicts(ds: xr.Dataset) -> list[Verdict]:
    """The verdicts stored by :func:`attach_verdicts` (e.g. in a result file).

    Parameters
    ----------
    ds : xarray.Dataset
        A result with the ``verdicts`` attribute.

    Returns
    -------
    list of Verdict

    Raises
    ------
    KeyError
        When the result holds no stored verdicts.
    """
    if "verdicts" not in ds.attrs:
        raise KeyError("the result holds no verdicts (attribute 'verdicts'); compute them "
                       "with modaltsb.post.verdicts.verdicts(ds)")
    rows = json.loads(ds.attrs["verdicts"])
    return [Verdict(**{k: (math.nan if v is None else v) for k, v in r.items()})
            for r in rows]
