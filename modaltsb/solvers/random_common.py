"""What the two random methods (PEM and Monte Carlo) share.

- :func:`random_setup`: the spectra of the requested components (band-checked against their
  fitted ranges), the wavenumber grid (Ω_k, ΔΩ_k), the run set-up with a time step that
  resolves the band (``f_excitation = v / λ_min``), the map from components to the rail
  inputs and the deterministic part of the excitation (the train's weight and the optional
  measured profile), all checked before any time stepping.
- :func:`expected_maximum`: the expected maximum over the record of |y(t)| for a
  non-stationary Gaussian response with mean μ(t), from the Rice crossing rates of the
  levels ±b and a Poisson (Davenport) or clump-corrected (Vanmarcke) first-passage law
  (``docs/random.md``).
- Small helpers for the result datasets (the mean responses in the deterministic layout,
  units of a squared quantity, the checks on contact loss and flange clearance).

Conventions (MODEL.md §2, §8, §9): one-sided spectra in wavenumber Ω [rad m-1],
σ² = ∫ S(Ω) dΩ; wheel input i at x_i(t) sees g(x_i) r(x_i), with (Z_L, Z_R, Y_L, Y_R) =
RAIL_MAP (z_v, y_a, Δh, y_g).
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Callable, MutableMapping

import numpy as np
import xarray as xr
from scipy.special import ndtr

from modaltsb.case import Case
from modaltsb.errors import CaseError
from modaltsb.interaction.irregularity import (
    WavenumberGrid,
    automatic_count,
    check_band,
    default_spacing,
    minimum_count,
    rail_map,
    read_psd_table,
    spectrum,
    wavenumber_grid,
)
from modaltsb.solvers.deterministic import (
    RESPONSE_ATTRS,
    RESPONSE_DIMS,
    RunSetup,
    profile_excitation,
    response_dataset,
    setup,
    standard_outputs,
)
from modaltsb.solvers.system import StepRecord
from modaltsb.vehicle.train import build_train, wheel_spread

__all__ = [
    "RandomSetup",
    "random_setup",
    "irregularity_spectra",
    "irregularity_grid",
    "gathered_spread",
    "input_map",
    "available_outputs",
    "DERIVED",
    "PEAK_METHODS",
    "expected_maximum",
    "expected_maxima",
    "squared_unit",
    "RATIO_PAIR",
    "PairSums",
    "ratio_moments",
    "ratio_psd",
]

#: Row of each rail input (direction, side) in RAIL_MAP / RAILS order.
RAIL_ROW = {("Z", "left"): 0, ("Z", "right"): 1, ("Y", "left"): 2, ("Y", "right"): 3}

#: Derived wheel ratios: name → (force they are formed from, σ description).
DERIVED = {
    "derailment_coefficient": ("wheel_force_y", "first-order (linearised) sigma of Q/P: "
                               "std of (Q~ - (Q_mean/P_mean) P~)/P_mean, Q_mean and P_mean "
                               "the mean wheel forces at each time"),
    "offload_factor": ("wheel_force_z", "sigma_P / P_static (exact: the factor is linear "
                       "in P)"),
}

#: The two forces the derailment coefficient Q/P is formed from (numerator, denominator).
RATIO_PAIR = ("wheel_force_y", "wheel_force_z")

#: Estimators of ``<name>_peak`` (``output.peak_factor``).
PEAK_METHODS = ("vanmarcke", "davenport")

#: State arrays of the coupled integrator per column, counted generously (u, v, a,
#: predictors, weighted states, residuals, eliminated unknowns, the record).
_ARRAYS_PER_COLUMN = 24


@dataclass(frozen=True, eq=False)
class RandomSetup:
    """A random run, built and checked from a case.

    Attributes
    ----------
    run : RunSetup
        Structure, coupled model, time step and output rows (:func:`setup`).
    components : tuple of str
        Irregularity components excited (``irregularity.components``, case order).
    spectra : dict
        Component → spectrum (callable Ω [rad m-1] → S [m² / (rad m-1)]).
    Omega, dOmega : numpy.ndarray
        Wavenumber grid: cell midpoints Ω_k and widths ΔΩ_k [rad m-1], shape (K,).
    S : numpy.ndarray
        S_c(Ω_k) [m² / (rad m-1)], shape (C, K).
    T : numpy.ndarray
        T[i, c]: how component c enters rail input i (RAIL_MAP row of the input), (n_r, C).
    mean_irregularity : callable or None
        Irregularity of the mean column (the measured profile, ``irregularity.profile``),
        x (n_r,) → (r, r′, r″) each (n_r, 1); None for none.
    """

    run: RunSetup
    components: tuple
    spectra: dict
    Omega: np.ndarray
    dOmega: np.ndarray
    S: np.ndarray
    T: np.ndarray
    mean_irregularity: Callable | None

    @property
    def n_wavenumbers(self) -> int:
        """K, the number of wavenumbers of the grid."""
        return len(self.Omega)

    @property
    def variance(self) -> np.ndarray:
        """Σ_k S_c(Ω_k) ΔΩ_k per component [m²], shape (C,)."""
        return np.sum(self.S * self.dOmega, axis=-1)


def irregularity_spectra(case: Case) -> dict:
    """The spectrum of every requested component, refused outside its fitted range.

    Parameters
    ----------
    case : Case
        Uses ``irregularity.spectrum``, ``table`` (the same table serves every component),
        ``components``, ``wavelength_min``, ``wavelength_max``, ``allow_extrapolation``.

    Returns
    -------
    dict
        Component → spectrum, in ``irregularity.components`` order.

    Raises
    ------
    CaseError
        A band outside a spectrum's fitted range (the message names
        ``irregularity.wavelength_min`` or ``irregularity.wavelength_max``), an unreadable
        table, an unknown spectrum or component.
    """
    ir = case.irregularity
    out = {}
    for c in ir.components:
        if ir.spectrum == "table":
            s = read_psd_table(ir.table, component=c)
        else:
            s = spectrum(ir.spectrum, c)
        check_band(s, ir.wavelength_min, ir.wavelength_max, ir.allow_extrapolation)
        out[c] = s
    return out


def irregularity_grid(case: Case) -> WavenumberGrid:
    """The wavenumber grid of the case.

    ``irregularity.max_spacing = 0`` takes the hybrid grid's cap from the train
    (:func:`~modaltsb.interaction.irregularity.default_spacing` of its wheel spread), and
    ``irregularity.n_wavenumbers = 0`` the count
    (:func:`~modaltsb.interaction.irregularity.automatic_count`; hybrid grid only).

    Parameters
    ----------
    case : Case
        Uses ``irregularity.wavelength_min``, ``wavelength_max`` [m], ``n_wavenumbers``,
        ``grid`` and ``max_spacing`` [rad m-1], ``track.kind`` and the train
        (``train.cars``, ``train.gap``, the vehicles' axles: :func:`gathered_spread`).

    Returns
    -------
    WavenumberGrid
        (Omega, dOmega) [rad m-1].

    Raises
    ------
    CaseError
        For an automatic count on a grid other than hybrid, an explicit count too small for
        the cap (the message gives the minimum and the automatic count), an automatic count
        above 20 000, or an invalid band, count or cap (:func:`wavenumber_grid`).
    """
    ir = case.irregularity
    n = ir.n_wavenumbers
    if ir.grid != "hybrid":
        if n == 0:
            raise CaseError(f"irregularity.n_wavenumbers = 0 (automatic) applies to "
                            f"irregularity.grid = 'hybrid' only (got {ir.grid!r}): give the "
                            "count (an integer >= 2)")
        cap = ir.max_spacing if ir.max_spacing > 0 else None   # refused unless hybrid
        return wavenumber_grid(ir.wavelength_min, ir.wavelength_max, n, ir.grid, cap)
    if ir.max_spacing > 0:
        cap, where = ir.max_spacing, "irregularity.max_spacing"
    else:
        spread = gathered_spread(case)
        cap = default_spacing(spread)
        where = (f"the default cap for wheels {spread:.4g} m apart, "
                 "irregularity.max_spacing = 0")
    if n == 0:
        n = automatic_count(ir.wavelength_min, ir.wavelength_max, cap)
    else:
        needed = minimum_count(ir.wavelength_min, ir.wavelength_max, cap)
        if n < needed:
            try:
                auto = (f"; 0 (automatic) gives "
                        f"{automatic_count(ir.wavelength_min, ir.wavelength_max, cap)}")
            except CaseError:
                auto = ""
            raise CaseError(f"irregularity.n_wavenumbers = {n} is too small for the band "
                            f"[{ir.wavelength_min:g}, {ir.wavelength_max:g}] m with a spacing "
                            f"cap of {cap:.4g} rad/m ({where}; docs/irregularity.md): at "
                            f"least {needed} are needed{auto}")
    return wavenumber_grid(ir.wavelength_min, ir.wavelength_max, n, "hybrid", cap)


def gathered_spread(case: Case) -> float:
    """The longest distance between two wheels whose irregularities one response gathers [m].

    On a track or a bridge (``track.kind`` slab or none) every response can gather the
    whole train: its wheel spread (:func:`~modaltsb.vehicle.train.wheel_spread`). On rigid
    track the vehicles are not coupled: the largest spread of one vehicle's axles.

    Parameters
    ----------
    case : Case
        The case (``track.kind``, ``train.cars``, ``train.gap``, the vehicles' axles).

    Returns
    -------
    float
        The spread [m], ≥ 0.
    """
    if case.track.kind != "rigid":
        return wheel_spread(case)
    return max(float(np.ptp(b.axle_x))
               for b, _ in build_train(case, case.analysis.speed_kmh / 3.6))


def input_map(run: RunSetup, components) -> np.ndarray:
    """T[i, c]: coefficient of component c in rail input i (MODEL.md §8).

    Parameters
    ----------
    run : RunSetup
        Gives the direction (``Z``/``Y``) and side of every rail input.
    components : sequence of str
        Components (columns).

    Returns
    -------
    numpy.ndarray
        Shape (n_r, C): the RAIL_MAP row of each input.
    """
    R = rail_map(components)
    rows = [RAIL_ROW[(d, s)] for d, s in zip(run.input_dir, run.input_side)]
    return R[rows]


def random_setup(case: Case, cache: MutableMapping | None = None) -> RandomSetup:
    """Build and check a random run (spectra, grid, time step, structure, train).

    The automatic time step resolves the highest excitation frequency v/λ_min [Hz] (and a
    measured profile's shortest wavelength, if one is given).

    Parameters
    ----------
    case : Case
        The case (``analysis.method`` is not read).
    cache : mutable mapping, optional
        Reduced components to reuse.

    Returns
    -------
    RandomSetup

    Raises
    ------
    CaseError, ModelError
        Before any work starts (band, grid, speed, wheels off the track, …).
    """
    spectra = irregularity_spectra(case)
    Omega, dOmega = irregularity_grid(case)
    ir = case.irregularity
    v = case.analysis.speed_kmh / 3.6
    f_exc = v / ir.wavelength_min
    run = setup(case, cache, f_excitation=f_exc)
    mean_irr = None
    if ir.profile:
        mean_irr, _ = profile_excitation(ir.profile, run.modulation, run.input_side,
                                         run.input_dir)
    components = tuple(ir.components)
    S = np.stack([np.asarray(spectra[c](Omega), dtype=float) for c in components])
    return RandomSetup(run, components, spectra, Omega, dOmega, S,
                       input_map(run, components), mean_irr)


def available_outputs(run: RunSetup) -> dict[str, tuple]:
    """The standard responses this run produces.

    Found by evaluating :func:`standard_outputs` on a zero state, so it always agrees with
    what the integration returns; the derived ratios (:data:`DERIVED`) are added.

    Parameters
    ----------
    run : RunSetup
        The run.

    Returns
    -------
    dict
        Name → dims of the response (without ``time``).
    """
    n_s, n_v, n_r = run.model.n_s, run.model.n_v, run.model.n_r
    zs, zv, zr = np.zeros((n_s, 1)), np.zeros((n_v, 1)), np.zeros((n_r, 1))
    rec = StepRecord(0.0, zs, zs, zs, zv, zv, zv, zr, zr, zr, zr)
    names = {k: RESPONSE_DIMS[k] for k in standard_outputs(run, rec)}
    for k, (base, _) in DERIVED.items():
        if base in names:
            names[k] = RESPONSE_DIMS[base]
    return names


def check_psd_names(case: Case, available) -> tuple:
    """``output.psd`` as a tuple, refusing names this run does not produce.

    Parameters
    ----------
    case : Case
        Gives ``output.psd``.
    available : collection of str
        Names of the responses of the run (:func:`available_outputs`).

    Returns
    -------
    tuple of str

    Raises
    ------
    CaseError
        Naming ``output.psd``, the unknown name and the allowed ones.
    """
    names = tuple(case.output.psd)
    for n in names:
        if n not in available:
            raise CaseError(f"output.psd: {n!r} is not a response of this run; allowed: "
                            f"{', '.join(sorted(available))}")
    if len(set(names)) != len(names):
        raise CaseError(f"output.psd = {list(names)!r}: repeated name")
    return names


def columns_per_block(run: RunSetup, budget: int | None = None) -> int:
    """Columns of one integration block so that its state fits a memory budget.

    Parameters
    ----------
    run : RunSetup
        Gives the sizes n_s, n_v, n_r.
    budget : int
        Bytes the block's state arrays may hold (default ``analysis.block_memory_mb`` of
        the run's case).

    Returns
    -------
    int
        Columns per block, at least 8.
    """
    if budget is None:
        budget = int(run.case.analysis.block_memory_mb * 2**20)
    n = run.model.n_s + run.model.n_v + 3 * run.model.n_r
    return max(8, int(budget // (16 * _ARRAYS_PER_COLUMN * max(n, 1))))


def static_wheel_loads(run: RunSetup) -> np.ndarray:
    """Static wheel loads P̄ of the train.

    Parameters
    ----------
    run : RunSetup
        The run.

    Returns
    -------
    numpy.ndarray
        P̄ per wheelset and side (left, right) [N], shape (n_wheelsets, 2).
    """
    return np.concatenate([b.static_wheel_loads for b, _ in run.vehicles])


# --------------------------------------------------------------------------- peaks


def _crossing_rate(b, mu, mu_dot, sig, sig_dot, rho):
    """Rice's mean up-crossing rate of level b by a Gaussian y(t) [1/s].

    y ~ N(μ, σ²), ẏ ~ N(μ̇, σ̇²) with correlation ρ; given y = b, ẏ is normal with mean
    m = μ̇ + ρ σ̇ (b − μ)/σ and standard deviation s = σ̇ √(1 − ρ²), and
    ν⁺ = φ(r)/σ · [s φ(m/s) + m Φ(m/s)], r = (b − μ)/σ."""
    r = (b - mu) / sig
    m = mu_dot + rho * sig_dot * r
    s = sig_dot * np.sqrt(np.clip(1.0 - rho * rho, 0.0, 1.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        z = m / s
        part = np.where(s > 0, s * np.exp(-0.5 * z * z) / math.sqrt(2 * math.pi)
                        + m * ndtr(z), np.maximum(m, 0.0))
    return np.exp(-0.5 * r * r) / (math.sqrt(2 * math.pi) * sig) * part, r


def expected_maximum(t, mean, var, var_dot, cov, lambda1, method: str = "vanmarcke",
                     n_levels: int = 241, max_level: float = 12.0) -> np.ndarray:
    """Expected maximum over the record of |y(t)|, y Gaussian with time-varying statistics.

    P(max |y| ≤ b) = min(A(b) exp(−Λ(b)), min_t P(|y(t)| ≤ b)) for b ≥ b_0 = max_t |μ(t)|
    (0 below), with
    Λ(b) = ∫ α(b, t) dt over the record, α the rate of up-crossings of +b plus down-crossings
    of −b (Rice's formula for a non-stationary Gaussian process: mean μ, μ̇, standard
    deviations σ, σ̇ and the correlation ρ = E[y′ẏ′]/(σσ̇), :func:`_crossing_rate`) and
    A(b) = P(|y(0)| ≤ b).  ``"davenport"``: crossings as Poisson events.  ``"vanmarcke"``:
    each barrier's rate is multiplied by Vanmarcke's (1975) clump factor
    (1 − exp(−√(π/2) q^1.2 r))/(1 − exp(−r²/2)), r = (b ∓ μ)/σ the barrier's distance in
    σ, q = √(1 − λ1²/(λ0 λ2)) the local bandwidth.  For a stationary zero-mean process the
    two reduce to the Davenport and Vanmarcke double-barrier distributions.
    E[max] = ∫_0^∞ (1 − P(max ≤ b)) db by the trapezoidal rule on b = b_0 + ρ σ_max,
    ρ ∈ [0, ``max_level``], on a grid refined until two grids agree to 1e-7 σ_max
    (:func:`_exceedance_integral`).

    Parameters
    ----------
    t : array_like
        Times [s], shape (n_t,), increasing.
    mean : array_like
        μ(t) [unit of y], shape (..., n_t).
    var, var_dot : array_like
        σ²(t) [unit²] and σ̇²(t) = E[ẏ′²] [unit² s-2], shape (..., n_t).
    cov : array_like
        E[y′ ẏ′] [unit² s-1], shape (..., n_t).
    lambda1 : array_like
        First spectral moment λ1(t) [unit² s-1], shape (..., n_t) (0 ≤ λ1 ≤ σσ̇).
    method : {"vanmarcke", "davenport"}
        First-passage law.
    n_levels : int
        Levels of the finest b-grid (the refinement stops there).
    max_level : float
        Highest level above b_0, in units of max_t σ.

    Returns
    -------
    numpy.ndarray
        E[max_t |y(t)|] [unit of y], shape (...).  Equals max |μ| where σ ≡ 0; NaN where
        the inputs are NaN.
    """
    if method not in PEAK_METHODS:
        raise CaseError(f"output.peak_factor = {method!r}: allowed values are "
                        f"{', '.join(PEAK_METHODS)}")
    t = np.asarray(t, dtype=float)
    mean = np.asarray(mean, dtype=float)
    shape = mean.shape[:-1]
    n_t = mean.shape[-1]
    flat = [np.asarray(x, dtype=float).reshape(-1, n_t)
            for x in (mean, var, var_dot, cov, lambda1)]
    out = np.empty(flat[0].shape[0])
    chunk = max(1, _PEAK_CHUNK // max(n_t, 1))
    for e0 in range(0, len(out), chunk):
        out[e0:e0 + chunk] = _expected_maximum(t, *(x[e0:e0 + chunk] for x in flat),
                                               method, n_levels, max_level)
    return out.reshape(shape)


def expected_maxima(t, stats: dict, method: str = "vanmarcke", workers: int = 1) -> dict:
    """:func:`expected_maximum` of several responses, their elements shared out among
    worker processes.

    The elements of a response are independent, so each response's elements are cut into
    pieces, about two per worker over all the responses together, and the pieces run in
    forked workers (:func:`~modaltsb.solvers.parallel.map_blocks`, which inherit the
    arrays without pickling them); each piece gives the numbers that
    :func:`expected_maximum` gives for its elements.  With one worker the pieces run here,
    one after another.

    Parameters
    ----------
    t : array_like
        Times [s], shape (n_t,).
    stats : dict
        Response name → (mean, var, var_dot, cov, lambda1), each of shape (..., n_t), as
        :func:`expected_maximum`'s arguments.
    method : {"vanmarcke", "davenport"}
        First-passage law.
    workers : int
        Worker processes.

    Returns
    -------
    dict
        Response name → E[max_t |y(t)|] [unit of y], shape (...).

    Raises
    ------
    CaseError
        An unknown ``method`` (before any worker starts).
    """
    from modaltsb.solvers.parallel import map_blocks
    if method not in PEAK_METHODS:
        raise CaseError(f"output.peak_factor = {method!r}: allowed values are "
                        f"{', '.join(PEAK_METHODS)}")
    n_t = len(np.asarray(t))
    flat = {name: [np.asarray(x, dtype=float).reshape(-1, n_t) for x in arrays]
            for name, arrays in stats.items()}
    total = sum(x[0].shape[0] for x in flat.values())
    per = max(1, -(-total // (2 * max(1, int(workers)))))
    pieces = [(name, lo, min(lo + per, x[0].shape[0]))
              for name, x in flat.items() for lo in range(0, x[0].shape[0], per)]

    def piece(i: int, step) -> np.ndarray:
        name, lo, hi = pieces[i]
        return expected_maximum(t, *(x[lo:hi] for x in flat[name]), method)

    parts: dict = {name: [] for name in flat}
    map_blocks(piece, len(pieces), 1, workers,
               combine=lambda i, peak: parts[pieces[i][0]].append(peak))
    return {name: (np.concatenate(parts[name]) if parts[name] else np.empty(0)).reshape(
        np.shape(stats[name][0])[:-1]) for name in flat}


#: Elements × times evaluated at once by :func:`expected_maximum`.
_PEAK_CHUNK = 2**21
_SQRT_2PI = math.sqrt(2 * math.pi)


def _expected_maximum(t, mu, var, var_dot, cov, lam1, method, n_levels, max_level):
    """:func:`expected_maximum` on (E, n_t) arrays.

    The level-independent parts are formed for all the elements at once; the levels are
    then evaluated element by element (:class:`_Levels`), on the instants that can still
    cross them and on the levels the quadrature needs (:func:`_exceedance_integral`).
    """
    n_t = mu.shape[-1]
    bad = ~(np.all(np.isfinite(mu), -1) & np.all(np.isfinite(var), -1))
    mu = np.where(bad[:, None], 0.0, mu)
    var = np.where(bad[:, None], 0.0, np.maximum(var, 0.0))
    mu_dot = np.gradient(mu, t, axis=-1) if n_t > 1 else np.zeros_like(mu)
    b0 = np.max(np.abs(mu), axis=-1)
    s_max = np.sqrt(np.max(var, axis=-1))
    active = var > (1e-12 * s_max[:, None]) ** 2
    sig = np.where(active, np.sqrt(var), 1.0)
    sd = np.where(active, np.sqrt(np.maximum(np.nan_to_num(var_dot), 0.0)), 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = np.where(sd > 0, cov / (sig * sd), 0.0)
        q2 = np.where(sd > 0, 1.0 - (lam1 / (sig * sd)) ** 2, 1.0)
    rho = np.clip(np.nan_to_num(rho), -1.0, 1.0)
    qe = np.clip(np.nan_to_num(q2, nan=1.0), 0.0, 1.0) ** 0.6          # q^1.2
    w = np.zeros(n_t)                                  # trapezoidal weights in time
    if n_t > 1:
        dt = np.diff(t)
        w[:-1] += dt / 2
        w[1:] += dt / 2
    # the level-independent parts of Rice's rate (_crossing_rate), formed once: with
    # r = (b ∓ μ)/σ, m = ±μ̇ + ρ σ̇ r and s = σ̇ √(1 − ρ²), ν = φ(r)/σ [s φ(m/s) + m Φ(m/s)]
    inv_sig = 1.0 / sig
    s = sd * np.sqrt(np.clip(1.0 - rho * rho, 0.0, 1.0))
    pos = s > 0
    parts = {"mus": mu * inv_sig, "mu_dot": mu_dot, "pos": pos,
             "inv_s": np.where(pos, 1.0 / np.where(pos, s, 1.0), 0.0),
             "s_phi": s / _SQRT_2PI, "c_r": rho * sd, "amp": inv_sig / _SQRT_2PI,
             "k_q": math.sqrt(math.pi / 2) * qe, "inv_sig": inv_sig,
             "W": np.broadcast_to(w, mu.shape), "reach": _R_ZERO * sig + np.abs(mu)}
    levels = np.linspace(0.0, max_level, n_levels)
    peak = b0.copy()
    for e in np.flatnonzero(s_max > 0):
        # inactive instants (σ ≈ 0) have no weight and P(|y| ≤ b) = 1: they drop out; the
        # others are sorted by their reach, so that the instants a level reaches are the
        # first ones
        keep = np.flatnonzero(active[e])
        keep = keep[np.argsort(-parts["reach"][e, keep], kind="stable")]
        first = np.flatnonzero(keep == 0)
        at = _Levels({k: v[e, keep] for k, v in parts.items()},
                     int(first[0]) if len(first) else -1, b0[e], s_max[e], method)
        peak[e] = b0[e] + s_max[e] * _exceedance_integral(at, levels)
    return np.where(bad, np.nan, peak)


#: r = (b ∓ μ)/σ beyond which φ(r) = exp(−r²/2) is 0 to the last bit (exp(−760) underflows)
#: and P(|y| ≤ b) is 1: an instant with r > _R_ZERO at both barriers adds nothing.
_R_ZERO = 39.0
#: The b-quadrature stops refining when two successive grids agree to this, in σ_max.
_LEVEL_TOL = 1e-7


class _Levels:
    """The exceedance probability 1 − P(max |y| ≤ b) of one element at level b.

    Parameters
    ----------
    parts : dict
        The element's level-independent parts on its active instants, in the order of
        decreasing ``reach`` (the largest b with r ≤ _R_ZERO at one barrier at least).
    first : int
        Where instant 0 is among them, −1 if it is not (A(b) = P(|y(0)| ≤ b) is then 1).
    b0, s_max : float
        max |μ| and max σ [unit of y]; level ρ is b = b0 + ρ σ_max.
    method : str
        First-passage law.
    """

    def __init__(self, parts, first, b0, s_max, method):
        self.p, self.first, self.b0, self.s_max, self.method = parts, first, b0, s_max, method

    def __call__(self, level: float) -> float:
        p = self.p
        b = self.b0 + level * self.s_max
        # only the instants with r ≤ _R_ZERO at one barrier at least (the first n); at the
        # others ν and 1 − P(|y| ≤ b) are 0 to the last bit
        n = int(np.searchsorted(-p["reach"], -b, side="right"))
        if not n:
            return 0.0
        q = {k: v[:n] for k, v in p.items()}
        bs = b * q["inv_sig"]
        total = np.zeros(n)
        for sgn in (1.0, -1.0):               # +b up-crossings, −b down-crossings
            r = bs - sgn * q["mus"]
            m = sgn * q["mu_dot"] + q["c_r"] * r
            z = m * q["inv_s"]
            part = np.where(q["pos"], q["s_phi"] * np.exp(-0.5 * z * z) + m * ndtr(z),
                            np.maximum(m, 0.0))
            nu = np.exp(-0.5 * r * r) * q["amp"] * part
            if self.method == "vanmarcke":
                r = np.maximum(r, 1e-9)
                nu = nu * (-np.expm1(-q["k_q"] * r)) / (-np.expm1(-0.5 * r * r))
            total += nu
        Lam = np.sum(q["W"] * total)
        # P(|y(t)| ≤ b) per instant; A(b) = its value at t = 0.  max ≤ b implies |y(t)| ≤ b
        # at every instant, which bounds the Poisson law where a short record holds few
        # crossings
        inside = ndtr(bs - q["mus"]) - ndtr(-bs - q["mus"])
        first = inside[self.first] if 0 <= self.first < n else 1.0
        return 1.0 - min(first * math.exp(-Lam), min(float(np.min(inside)), 1.0))


def _exceedance_integral(at, levels) -> float:
    """∫ (1 − P(max ≤ b)) dρ over ``levels`` (b = b0 + ρ σ_max), the trapezoidal rule on
    successively finer grids.

    The levels 0, 8, 16, … of the grid are evaluated first, up to the first level where
    the exceedance is 0 to the last bit (it is non-increasing in b, so every level above
    is 0 too).  Each refinement then halves the spacing: a new level between two
    neighbours that are both exactly 1 or both exactly 0 takes their value, any other is
    evaluated.  The integral is accepted when two successive grids agree to
    ``_LEVEL_TOL`` (the finer grid's error is then about a third of that where the rule's
    error goes as h², and far smaller on the smooth exceedance curves of a random
    response); otherwise the refinement goes on to the whole grid, whose integral is then
    the answer.

    Parameters
    ----------
    at : callable
        Level ρ → exceedance probability (:class:`_Levels`).
    levels : numpy.ndarray
        The whole grid of levels ρ, equally spaced from 0.

    Returns
    -------
    float
        The integral [in σ_max].
    """
    n = len(levels)
    ex = np.full(n, np.nan)
    coarse = 8 if (n - 1) % 8 == 0 and n > 8 else 1
    for j in range(0, n, coarse):
        ex[j] = at(levels[j])
        if ex[j] == 0.0:
            ex[j:] = 0.0
            break
    step = coarse
    integral = np.trapezoid(ex[::step], levels[::step])
    while step > 1:
        step //= 2
        for j in range(step, n, 2 * step):
            lo, hi = ex[j - step], ex[j + step]
            ex[j] = lo if lo == hi and lo in (0.0, 1.0) else at(levels[j])
        finer = np.trapezoid(ex[::step], levels[::step])
        if abs(finer - integral) <= _LEVEL_TOL:
            return float(finer)
        integral = finer
    return float(integral)


# ------------------------------------------------------------- first-order Q/P


@dataclass(frozen=True, eq=False)
class PairSums:
    """Sums over the pseudo columns of the products of two responses x̃, ỹ and their time
    derivatives, per element and time (the Gram matrix of (x̃, ỹ, dx̃/dt, dỹ/dt)).

    For the derailment coefficient x̃ = Q̃ (``wheel_force_y``) and ỹ = P̃
    (``wheel_force_z``).  Every attribute has the shape (dims…, n_t); the unit of x times
    the unit of y, per s for each derivative.

    Attributes
    ----------
    xx, yy : numpy.ndarray
        Σ |x̃|², Σ |ỹ|² (real).
    xy : numpy.ndarray
        Σ conj(x̃) ỹ (complex).
    dxdx, dydy : numpy.ndarray
        Σ |dx̃/dt|², Σ |dỹ/dt|² (real).
    dxdy : numpy.ndarray
        Σ conj(dx̃/dt) dỹ/dt (complex).
    xdx, ydy, xdy, ydx : numpy.ndarray
        Σ conj(x̃) dx̃/dt, Σ conj(ỹ) dỹ/dt, Σ conj(x̃) dỹ/dt, Σ conj(ỹ) dx̃/dt (complex).
    """

    xx: np.ndarray
    yy: np.ndarray
    xy: np.ndarray
    dxdx: np.ndarray
    dydy: np.ndarray
    dxdy: np.ndarray
    xdx: np.ndarray
    ydy: np.ndarray
    xdy: np.ndarray
    ydx: np.ndarray


def _ratio_coefficients(t, x_mean, y_mean):
    """a = 1/ȳ, b = −x̄/ȳ² and their time derivatives (np.gradient in t)."""
    a = 1.0 / y_mean
    b = -x_mean * a * a
    if y_mean.shape[-1] > 1:
        da, db = np.gradient(a, t, axis=-1), np.gradient(b, t, axis=-1)
    else:
        da, db = np.zeros_like(a), np.zeros_like(b)
    return a, b, da, db


def ratio_moments(t, x_mean, y_mean, s: PairSums):
    """First-order moments of the ratio z = x/y about the means, from the pseudo responses.

    To first order in the fluctuations x′, y′ about the means x̄(t), ȳ(t),
    z − x̄/ȳ = (x′ − (x̄/ȳ) y′)/ȳ = a x′ + b y′ with a = 1/ȳ and b = −x̄/ȳ², so each pseudo
    column's z̃ = a x̃ + b ỹ and dz̃/dt = ȧ x̃ + a dx̃/dt + ḃ ỹ + b dỹ/dt.  Summed over the
    columns:

        σ_z² = a² Σ|x̃|² + b² Σ|ỹ|² + 2ab Re Σ conj(x̃)ỹ,
        σ̇_z² = cᵀ Re G c,  c = (ȧ, a, ḃ, b),  G the Gram matrix of (x̃, dx̃/dt, ỹ, dỹ/dt),
        Σ conj(z̃) dz̃/dt = Σ_ij z_i c_j G_ij,  z = (a, 0, b, 0).

    For the derailment coefficient x = Q, y = P: σ of (Q̃ − (Q̄/P̄) P̃)/P̄.  Dropping the
    second term (σ_Q/P̄) misses a term of the same order where Q̄ ≈ λ_e P̄ at a coned wheel.

    Parameters
    ----------
    t : numpy.ndarray
        Times [s], shape (n_t,).
    x_mean, y_mean : numpy.ndarray
        Means x̄(t), ȳ(t) [unit of x, of y], shape (dims…, n_t); ȳ ≠ 0.
    s : PairSums
        Sums over the pseudo columns.

    Returns
    -------
    var : numpy.ndarray
        σ_z² [(unit x / unit y)²].
    var_dot : numpy.ndarray
        σ̇_z² = Σ |dz̃/dt|² [(unit x / unit y)² s-2].
    cross : numpy.ndarray
        Σ conj(z̃) dz̃/dt, complex [(unit x / unit y)² s-1]: real part E[z′ż′], imaginary
        part the first spectral moment λ1.
    """
    a, b, da, db = _ratio_coefficients(t, x_mean, y_mean)
    xy = s.xy
    var = a * a * s.xx + b * b * s.yy + 2 * a * b * xy.real
    var_dot = (da * da * s.xx + a * a * s.dxdx + db * db * s.yy + b * b * s.dydy
               + 2 * (da * a * s.xdx.real + da * db * xy.real + da * b * s.xdy.real
                      + a * db * s.ydx.real + a * b * s.dxdy.real + db * b * s.ydy.real))
    cross = (a * da * s.xx + a * a * s.xdx + a * db * xy + a * b * s.xdy
             + b * da * np.conj(xy) + b * a * s.ydx + b * db * s.yy + b * b * s.ydy)
    return np.maximum(var, 0.0), np.maximum(var_dot, 0.0), cross


def ratio_psd(x_mean, y_mean, Sxx, Syy, Sxy_real):
    """First-order evolutionary PSD of z = x/y: a² S_xx + b² S_yy + 2ab Re S_xy.

    a = 1/ȳ and b = −x̄/ȳ² as in :func:`ratio_moments`.

    Parameters
    ----------
    x_mean, y_mean : numpy.ndarray
        Means x̄, ȳ at the PSD times, shape (dims…, n_psd).
    Sxx, Syy : numpy.ndarray
        Evolutionary PSDs of x and y, shape (K, dims…, n_psd) [unit² m rad-1].
    Sxy_real : numpy.ndarray
        Re Σ_p conj(x̃_pk) ỹ_pk / ΔΩ_k, same shape.

    Returns
    -------
    numpy.ndarray
        S_z(Ω_k, t), shape (K, dims…, n_psd) [(unit x / unit y)² m rad-1], ≥ 0.
    """
    a = 1.0 / y_mean
    b = -x_mean * a * a
    return np.maximum(a * a * Sxx + b * b * Syy + 2 * a * b * Sxy_real, 0.0)


# ---------------------------------------------------------------------- datasets


_UNIT_TOKEN = re.compile(r"^([A-Za-z]+)(-?\d+)?$")


def squared_unit(unit: str, per: str = "") -> str:
    """UDUNITS spelling of unit² (times ``per``), e.g. ``"m s-2"`` → ``"m2 s-4"``.

    Parameters
    ----------
    unit : str
        Unit as products of ``name[exponent]`` tokens, or ``"1"``.
    per : str
        Further tokens to multiply (e.g. ``"m rad-1"`` for a PSD per rad m-1).

    Returns
    -------
    str
    """
    powers: dict[str, int] = {}
    order: list[str] = []

    def add(tokens: str, factor: int) -> None:
        for tok in tokens.split():
            if tok == "1":
                continue
            m = _UNIT_TOKEN.match(tok)
            if m is None:
                raise ValueError(f"unit token {tok!r} of {tokens!r} not understood")
            name, exp = m.group(1), int(m.group(2) or 1)
            if name not in powers:
                order.append(name)
                powers[name] = 0
            powers[name] += factor * exp

    add(unit, 2)
    add(per, 1)
    parts = [n if powers[n] == 1 else f"{n}{powers[n]}" for n in order if powers[n] != 0]
    return " ".join(parts) if parts else "1"


def mean_dataset(run: RunSetup, t: np.ndarray, mean: dict[str, np.ndarray]) -> xr.Dataset:
    """The mean responses in the deterministic layout (coordinates, derived ratios, attrs).

    Parameters
    ----------
    run : RunSetup
        The run.
    t : numpy.ndarray
        Times [s], shape (n_t,).
    mean : dict
        Name → real array (dims…, n_t) of the standard responses.

    Returns
    -------
    xarray.Dataset
        As :func:`~modaltsb.solvers.deterministic.run_deterministic` builds it.
    """
    data = {name: [arr[..., n, None] for n in range(arr.shape[-1])]
            for name, arr in mean.items()}
    return response_dataset(run, SimpleNamespace(t=list(t), data=data))


def add_statistics(ds: xr.Dataset, name: str, std: np.ndarray, k: float,
                   peak: np.ndarray | None, peak_attrs: dict, std_note: str = "") -> None:
    """Add ``<name>_std``, ``<name>_max`` (and ``<name>_peak``) next to the mean ``name``.

    Parameters
    ----------
    ds : xarray.Dataset
        Holds the mean ``name`` (dims…, time); modified in place.
    name : str
        Standard response name.
    std : numpy.ndarray
        σ(t) [unit of the response], same shape as the mean.
    k : float
        Factor of ``<name>_max`` = max_t |mean| + kσ [-].
    peak : numpy.ndarray or None
        Expected maximum [unit of the response], dims of the mean without time.
    peak_attrs : dict
        Attributes of ``<name>_peak``.
    std_note : str
        ``comment`` attribute of ``<name>_std`` (empty: none).
    """
    mean = ds[name]
    units, long = RESPONSE_ATTRS[name]
    attrs = {"units": units, "long_name": f"standard deviation of the {long}"}
    if std_note:
        attrs["comment"] = std_note
    ds[f"{name}_std"] = (mean.dims, std, attrs)
    mx = np.max(np.abs(mean.values) + k * std, axis=-1)
    ds[f"{name}_max"] = (mean.dims[:-1], mx,
                         {"units": units, "k": k,
                          "long_name": f"max over time of |mean| + k std of the {long}"})
    if peak is not None:
        ds[f"{name}_peak"] = (mean.dims[:-1], peak,
                              {"units": units, **peak_attrs,
                               "long_name": f"expected maximum over the record of |{name}|"})


def check_random_limits(ds: xr.Dataset, run: RunSetup, k: float = 3.0,
                        stacklevel: int = 3) -> None:
    """Warn on contact loss and on lateral offsets beyond the flange clearance.

    Parameters
    ----------
    ds : xarray.Dataset
        A random result (means and ``_std`` of ``wheel_force_z``, ``wheel_rail_offset_y``).
    run : RunSetup
        Gives each wheelset's vehicle and its flange clearance [m].
    k : float
        Number of standard deviations (3: mean P − 3σ_P ≤ 0 is contact loss).
    stacklevel : int
        Passed to :func:`warnings.warn`.

    Warns
    -----
    UserWarning
        When mean P − kσ_P ≤ 0 somewhere, or |mean| + kσ of the lateral wheel-to-rail
        offset exceeds the flange clearance.
    """
    if "wheel_force_z_std" in ds:
        low = ds.wheel_force_z - k * ds.wheel_force_z_std
        if float(low.min()) <= 0.0:
            i = low.argmin(...)
            warnings.warn(
                f"contact loss: mean wheel_force_z - {k:g} std reaches {float(low.min()):.4g} N "
                f"(wheelset {int(ds.wheelset[i['wheelset']])}, side "
                f"{ds.side.values[i['side']]}, t = {float(ds.time[i['time']]):.4f} s); the "
                "linear close-contact model is not valid there", stacklevel=stacklevel)
    if "wheel_rail_offset_y_std" in ds:
        clearance = np.array([run.vehicles[c][0].flange_clearance for c in run.axle_vehicle])
        e = (np.abs(ds.wheel_rail_offset_y) + k * ds.wheel_rail_offset_y_std).max(
            ("side", "time")).values
        if np.any(e > clearance):
            j = int(np.argmax(e - clearance))
            warnings.warn(
                f"lateral wheel-to-rail offset |mean| + {k:g} std = {e[j]:.4g} m of wheelset "
                f"{j + 1} exceeds its flange clearance {clearance[j]:.4g} m",
                stacklevel=stacklevel)


def random_attrs(rsr: RandomSetup) -> dict:
    """Attributes shared by PEM and Monte Carlo results (run and irregularity).

    Parameters
    ----------
    rsr : RandomSetup
        The random run.

    Returns
    -------
    dict
    """
    case, run = rsr.run.case, rsr.run
    ir = case.irregularity
    return {
        "dt": run.dt, "speed": run.model.speed, "integrator": case.analysis.integrator,
        "n_structural_coordinates": 0 if run.structure is None else run.structure.n_dofs,
        "spectrum": ir.spectrum, "components": list(rsr.components),
        "wavelength_min": ir.wavelength_min, "wavelength_max": ir.wavelength_max,
        "n_wavenumbers": rsr.n_wavenumbers, "grid": ir.grid,
        "irregularity_start": run.modulation.start,
        "taper_length": run.modulation.taper_length,
        "psd_convention": "one-sided in wavenumber Omega [rad m-1]: "
                          "variance = integral of S dOmega",
    }


def grid_coords(rsr: RandomSetup) -> dict:
    """The ``wavenumber`` coordinate of a random result.

    Parameters
    ----------
    rsr : RandomSetup
        The random run.

    Returns
    -------
    dict
        For :meth:`xarray.Dataset.assign_coords`.
    """
    return {
        "wavenumber": ("wavenumber", rsr.Omega,
                       {"units": "rad m-1", "long_name": "irregularity wavenumber Omega_k "
                        "(cell midpoints)"}),
    }


def grid_variables(rsr: RandomSetup) -> dict:
    """Variables describing the grid and the spectra on it.

    Parameters
    ----------
    rsr : RandomSetup
        The random run.

    Returns
    -------
    dict
        ``wavenumber_width`` ΔΩ_k [rad m-1] and ``irregularity_psd`` S_c(Ω_k)
        [m² / (rad m-1)] as (dims, values, attrs).
    """
    return {
        "wavenumber_width": (("wavenumber",), rsr.dOmega,
                             {"units": "rad m-1", "long_name": "cell width dOmega_k"}),
        "irregularity_psd": (("component", "wavenumber"), rsr.S,
                             {"units": squared_unit("m", "m rad-1"),
                              "long_name": "one-sided irregularity PSD S_c(Omega_k) per "
                                           "rad m-1"}),
    }
