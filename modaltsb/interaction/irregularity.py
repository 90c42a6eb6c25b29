"""Track irregularity: band checks, wavenumber grids, modulation, samples, pseudo-excitation.

Random irregularity of component p (MODEL.md §8) is a stationary Gaussian field r_p(x)
with the one-sided PSD S_p(Ω) of :mod:`modaltsb.interaction.spectra`, made to start at
``irregularity.start`` by a smooth modulation g(x): wheel j at x_j(t) = x_j(0) + v t sees
g(x_j) r_p(x_j).

On a grid of wavenumbers Ω_k with cell widths ΔΩ_k (:func:`wavenumber_grid`):

- Monte Carlo samples (spectral representation, MODEL.md §8):
  r(x) = Σ_k √(2 S(Ω_k) ΔΩ_k) cos(Ω_k x + φ_k), φ_k uniform on [0, 2π)
  (:func:`sample_profiles`);
- pseudo-excitation (MODEL.md §9): r̃_k(x) = g(x) √(S(Ω_k) ΔΩ_k) exp(iΩ_k x)
  (:func:`pseudo_excitation`), so that σ² = Σ_k |r̃_k|² = Σ_k S ΔΩ_k.

Both use the same Ω_k, ΔΩ_k; both have the variance Σ_k S(Ω_k) ΔΩ_k ≈ ∫ S dΩ.

Rails (MODEL.md §8): Z_L = z_v + Δh/2, Z_R = z_v − Δh/2, Y_L = y_a + y_g/2,
Y_R = y_a − y_g/2 (:data:`RAIL_MAP`, :func:`rail_irregularities`).

Files (:func:`read_profile`, :func:`read_psd_table`): a measured profile
(``irregularity.profile``) and a tabulated PSD (``irregularity.table``) are read and checked
here, every refusal one line naming the key and the path.
"""

from __future__ import annotations

import io
import math
import numbers
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy import optimize

from modaltsb.errors import CaseError
from modaltsb.interaction.spectra import (
    COMPONENTS,
    SPECTRUM_NAMES,
    Spectrum,
    TabulatedSpectrum,
    psd_per_cycle,
    spectrum,
    temporal_psd,
)

__all__ = [
    "COMPONENTS",
    "SPECTRUM_NAMES",
    "Spectrum",
    "TabulatedSpectrum",
    "spectrum",
    "temporal_psd",
    "psd_per_cycle",
    "check_band",
    "GRID_KINDS",
    "REFERENCE_WHEEL_DISTANCE",
    "POINTS_PER_PERIOD",
    "DEFAULT_MAX_SPACING",
    "interference_spacing",
    "MEMORY_LENGTH",
    "LONG_WAVE_RATIO",
    "aliasing_spacing",
    "default_spacing",
    "automatic_count",
    "minimum_count",
    "WavenumberGrid",
    "wavenumber_grid",
    "Modulation",
    "IrregularitySamples",
    "sample_profiles",
    "RAILS",
    "RAIL_MAP",
    "rail_map",
    "rail_irregularities",
    "PseudoExcitation",
    "pseudo_excitation",
    "PROFILE_COLUMNS",
    "read_profile",
    "read_psd_table",
]


# --------------------------------------------------------------------------------------
# Band check
# --------------------------------------------------------------------------------------


def _is_int(value) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _is_real(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _positive_float(value, key: str, unit: str, zero: bool = False) -> float:
    """``value`` as a finite float > 0 (≥ 0 with ``zero``), else a CaseError naming ``key``."""
    if not _is_real(value):
        raise CaseError(f"{key} = {value!r} must be a number [{unit}]")
    value = float(value)
    if not (math.isfinite(value) and (value >= 0.0 if zero else value > 0.0)):
        raise CaseError(f"{key} = {value!r} {unit} must be finite and {'>=' if zero else '>'} 0")
    return value


def _band(lambda_min, lambda_max) -> tuple[float, float]:
    lambda_min = _positive_float(lambda_min, "irregularity.wavelength_min", "m")
    lambda_max = _positive_float(lambda_max, "irregularity.wavelength_max", "m")
    if not lambda_min < lambda_max:
        raise CaseError(
            f"irregularity.wavelength_min = {lambda_min!r} m must be smaller than "
            f"irregularity.wavelength_max = {lambda_max!r} m"
        )
    return lambda_min, lambda_max


def check_band(spectrum, lambda_min: float, lambda_max: float, allow_extrapolation: bool = False):
    """Refuse a wavelength band that leaves the spectrum's fitted range.

    Parameters
    ----------
    spectrum : Spectrum or TabulatedSpectrum
        Anything with ``wavelength_range`` (λ_min, λ_max) [m] (and ``name``, ``component``).
    lambda_min, lambda_max : float
        Requested band [m], 0 < lambda_min < lambda_max.
    allow_extrapolation : bool
        If true, a band outside the fitted range is accepted (``irregularity.allow_extrapolation``).

    Returns
    -------
    tuple of float
        The band (lambda_min, lambda_max) [m] as floats.

    Raises
    ------
    CaseError
        Naming ``irregularity.wavelength_min`` or ``irregularity.wavelength_max``, the value
        and the fitted range, when the band leaves the range and extrapolation is not
        allowed; or when the band itself is invalid.
    """
    lambda_min, lambda_max = _band(lambda_min, lambda_max)
    if allow_extrapolation:
        return lambda_min, lambda_max
    fit_min, fit_max = spectrum.wavelength_range
    label = f"{getattr(spectrum, 'name', 'spectrum')}/{getattr(spectrum, 'component', '?')}"
    fitted = f"the fitted range [{fit_min:g}, {fit_max:g}] m of spectrum {label}"
    hint = "; set irregularity.allow_extrapolation = true to use it anyway"
    tol = 1e-9
    if lambda_min < fit_min * (1.0 - tol):
        raise CaseError(f"irregularity.wavelength_min = {lambda_min:g} m is below {fitted}{hint}")
    if lambda_max > fit_max * (1.0 + tol):
        raise CaseError(f"irregularity.wavelength_max = {lambda_max:g} m is above {fitted}{hint}")
    return lambda_min, lambda_max


# --------------------------------------------------------------------------------------
# Wavenumber grids
# --------------------------------------------------------------------------------------

#: The largest count :func:`automatic_count` returns (the case key's upper bound).
MAX_AUTOMATIC_COUNT: int = 20000
#: Grid kinds accepted by :func:`wavenumber_grid`.
GRID_KINDS: tuple[str, ...] = ("uniform", "log_wavelength", "hybrid")
#: Longest wheel distance whose interference the default hybrid cap resolves [m]: one
#: 32.5 m span of the default bridge, longer than every wheel distance within a car
#: (≤ 2(l_c + l_t) = 19.875 m) and than the car length (24.275 m).
REFERENCE_WHEEL_DISTANCE: float = 32.5
#: Grid cells per oscillation period 2π/s of a response PSD for the default cap.
POINTS_PER_PERIOD: int = 4


def interference_spacing(distance: float, points_per_period: float = POINTS_PER_PERIOD) -> float:
    """Largest ΔΩ [rad/m] resolving interference between wheels ``distance`` apart.

    Response PSDs oscillate in Ω with period 2π/s for wheels a distance s apart; the cap
    puts ``points_per_period`` cells in each period: ΔΩ_max = 2π / (points_per_period · s).

    Parameters
    ----------
    distance : float
        Wheel distance s [m], > 0.
    points_per_period : float
        Cells per period [-], > 0.

    Returns
    -------
    float
        ΔΩ_max [rad/m].
    """
    s = _positive_float(distance, "distance", "m")
    m = _positive_float(points_per_period, "points_per_period", "-")
    return 2.0 * math.pi / (m * s)


#: Interference cap ΔΩ_max = 2π/(4 × 32.5 m) ≈ 0.0483 rad/m: the hybrid grid's cap for a
#: train whose wheels span less than 2π/ΔΩ_max − :data:`MEMORY_LENGTH` ≈ 70 m
#: (:func:`default_spacing`).
DEFAULT_MAX_SPACING: float = interference_spacing(REFERENCE_WHEEL_DISTANCE)
#: Length added to a train's wheel spread for the structure's memory [m]: the response at
#: t still carries the irregularity the wheels met this far behind them (0.72 s at
#: 300 km/h; docs/irregularity.md, "Aliasing of distant wheels").
MEMORY_LENGTH: float = 60.0
#: ΔΩ_k/Ω_k of the geometric cells of an automatic count (:func:`automatic_count`): the
#: default's 200 cells had 0.0294, measured within 0.25 % of σ_max for every standard
#: response against 600 cells (docs/performance.md, "Defaults from evidence").
LONG_WAVE_RATIO: float = 0.03


def aliasing_spacing(spread: float, memory: float = MEMORY_LENGTH) -> float:
    """Largest ΔΩ [rad/m] of equal cells that keeps distant wheels uncorrelated.

    Equal cells of width h make the synthesised profile (and the midpoint rule of PEM)
    periodic in x with period 2π/h: wheels 2π/h apart meet the same irregularity. The
    period must exceed the longest distance over which a response gathers the profile,
    the train's wheel spread plus the structure's memory: h ≤ 2π/(spread + memory).

    Parameters
    ----------
    spread : float
        Distance between the first and the last wheel of the train [m], ≥ 0.
    memory : float
        Length for the structure's memory [m], ≥ 0 (:data:`MEMORY_LENGTH`).

    Returns
    -------
    float
        ΔΩ_max [rad/m].

    Raises
    ------
    CaseError
        For a negative or non-finite length, or spread + memory = 0.
    """
    total = (_positive_float(spread, "spread", "m", zero=True)
             + _positive_float(memory, "memory", "m", zero=True))
    if not total > 0.0:
        raise CaseError("spread + memory = 0 m: the aliasing rule needs a positive length")
    return 2.0 * math.pi / total


def default_spacing(spread: float) -> float:
    """The hybrid grid's cap when ``irregularity.max_spacing = 0`` [rad/m].

    min(:data:`DEFAULT_MAX_SPACING`, :func:`aliasing_spacing` (spread)): four cells per
    period of the interference between wheels up to one span apart, and a period 2π/ΔΩ of
    the equal cells beyond the train's wheel spread and the structure's memory.

    Parameters
    ----------
    spread : float
        The train's wheel spread [m], ≥ 0.

    Returns
    -------
    float
        ΔΩ_max [rad/m].
    """
    return min(DEFAULT_MAX_SPACING, aliasing_spacing(spread))


def minimum_count(lambda_min: float, lambda_max: float, max_spacing: float) -> int:
    """The fewest cells of width ≤ ``max_spacing`` [rad/m] that tile the band (to round-off).

    Parameters
    ----------
    lambda_min, lambda_max : float
        Wavelength band [m], 0 < lambda_min < lambda_max (not checked here).
    max_spacing : float
        Cap on ΔΩ [rad/m], > 0.

    Returns
    -------
    int
        ⌈(2π/λ_min − 2π/λ_max) / max_spacing⌉.
    """
    bandwidth = 2.0 * math.pi / lambda_min - 2.0 * math.pi / lambda_max
    return math.ceil(bandwidth / max_spacing * (1.0 - 1e-12))


def automatic_count(lambda_min: float, lambda_max: float, max_spacing: float,
                    ratio: float = LONG_WAVE_RATIO) -> int:
    """The smallest hybrid grid with every ΔΩ_k ≤ ``max_spacing`` and ΔΩ_k/Ω_k ≤ ``ratio``.

    ``irregularity.n_wavenumbers = 0``: the count follows from two resolutions, the
    relative one at long wavelengths (where the spectra fall as Ω⁻² to Ω⁻⁴) and the cap
    at short ones.

    Parameters
    ----------
    lambda_min, lambda_max : float
        Wavelength band [m].
    max_spacing : float
        Cap on ΔΩ [rad/m], > 0.
    ratio : float
        Largest ΔΩ_k/Ω_k [-], > 0 (:data:`LONG_WAVE_RATIO`).

    Returns
    -------
    int
        The count n (the grid is ``wavenumber_grid(lambda_min, lambda_max, n, "hybrid",
        max_spacing)``).

    Raises
    ------
    CaseError
        For an invalid band, cap or ratio, or when more than :data:`MAX_AUTOMATIC_COUNT`
        cells would be needed.
    """
    lambda_min, lambda_max = _band(lambda_min, lambda_max)
    cap = _positive_float(max_spacing, "irregularity.max_spacing", "rad/m")
    rho = _positive_float(ratio, "ratio", "-")
    Omega_min, Omega_max = 2.0 * math.pi / lambda_max, 2.0 * math.pi / lambda_min

    def fine(n: int) -> bool:
        g = wavenumber_grid(lambda_min, lambda_max, n, "hybrid", cap)
        return bool(np.max(g.dOmega / g.Omega) <= rho)

    lo = max(2, minimum_count(lambda_min, lambda_max, cap))
    if fine(lo):
        return lo
    # a geometric grid alone meets the ratio with this many cells: the hybrid one too
    hi = lo + math.ceil(math.log(Omega_max / Omega_min) / math.log1p(rho)) + 1
    if hi > MAX_AUTOMATIC_COUNT:
        hi = MAX_AUTOMATIC_COUNT
        if lo >= hi or not fine(hi):
            raise CaseError(f"irregularity.n_wavenumbers = 0 (automatic) needs more than "
                            f"{MAX_AUTOMATIC_COUNT} wavenumbers for the band "
                            f"[{lambda_min:g}, {lambda_max:g}] m with a spacing cap of "
                            f"{cap:.4g} rad/m: narrow the band or set "
                            "irregularity.max_spacing")
    while hi - lo > 1:          # fine(lo) is False, fine(hi) True
        mid = (lo + hi) // 2
        if fine(mid):
            hi = mid
        else:
            lo = mid
    return hi


class WavenumberGrid(NamedTuple):
    """Midpoint-rule wavenumber grid; unpacks as ``Omega, dOmega = grid``.

    Attributes
    ----------
    Omega : numpy.ndarray
        Cell midpoints Ω_k [rad/m], increasing, shape (n,).
    dOmega : numpy.ndarray
        Cell widths ΔΩ_k [rad/m], shape (n,); the cells tile [Ω_min, Ω_max].
    """

    Omega: np.ndarray
    dOmega: np.ndarray


def _geometric_edges(a: float, b: float, m: int) -> np.ndarray:
    edges = a * (b / a) ** (np.arange(m + 1) / m)
    edges[0], edges[-1] = a, b
    return edges


def _hybrid_edges(Omega_min: float, Omega_max: float, n: int, cap: float) -> np.ndarray:
    """Geometric cells from Ω_min, then equal cells of width h ≤ cap up to Ω_max.

    For m geometric cells the break Ω_b is where the last geometric cell equals the width
    of the n − m equal cells; the largest m with h(m) ≤ cap is taken (bisection).
    """
    bandwidth = Omega_max - Omega_min

    def split(m: int) -> tuple[float, float]:
        if m == 0:
            return Omega_min, bandwidth / n

        def mismatch(Ob: float) -> float:
            last = Ob * (1.0 - (Omega_min / Ob) ** (1.0 / m))
            return last - (Omega_max - Ob) / (n - m)

        Ob = optimize.brentq(mismatch, Omega_min, Omega_max, xtol=1e-14 * Omega_max, rtol=1e-14)
        return Ob, (Omega_max - Ob) / (n - m)

    lo, hi = 0, n - 1  # h(lo) <= cap holds (checked by the caller); search the largest m
    while hi > lo:
        mid = (lo + hi + 1) // 2
        if split(mid)[1] <= cap:
            lo = mid
        else:
            hi = mid - 1
    m = lo
    Ob, _ = split(m)
    uniform = np.linspace(Ob, Omega_max, n - m + 1)
    if m == 0:
        edges = uniform
    else:
        edges = np.concatenate((_geometric_edges(Omega_min, Ob, m), uniform[1:]))
    edges[0], edges[-1] = Omega_min, Omega_max
    return edges


def wavenumber_grid(
    lambda_min: float,
    lambda_max: float,
    n: int,
    kind: str = "hybrid",
    max_spacing: float | None = None,
) -> WavenumberGrid:
    """Wavenumber cells tiling the band Ω ∈ [2π/λ_max, 2π/λ_min].

    Parameters
    ----------
    lambda_min, lambda_max : float
        Wavelength band [m], 0 < lambda_min < lambda_max.
    n : int
        Number of cells, ≥ 2.
    kind : {"hybrid", "uniform", "log_wavelength"}
        ``"uniform"``: equal ΔΩ. ``"log_wavelength"``: cell edges log-spaced in wavelength
        (equivalently in Ω: ΔΩ_k ∝ Ω_k). ``"hybrid"``: log-spaced at long wavelengths, but
        no cell wider than ``max_spacing``: the short-wavelength end becomes uniform with
        ΔΩ ≤ max_spacing, the split chosen so that the total count is ``n`` and the log
        part is as long as the cap allows.
    max_spacing : float, optional
        Cap on ΔΩ [rad/m] for ``"hybrid"``; default :data:`DEFAULT_MAX_SPACING` =
        2π/(4 × 32.5 m) ≈ 0.0483 rad/m, i.e. four cells per period 2π/s of the
        interference between wheels up to one span (s = 32.5 m) apart. A case's
        ``irregularity.max_spacing = 0`` passes :func:`default_spacing` of its train
        instead (``solvers.random_common.irregularity_grid``).

    Returns
    -------
    WavenumberGrid
        ``(Omega, dOmega)``: midpoints Ω_k and widths ΔΩ_k [rad/m], shape (n,), with
        Σ ΔΩ_k = Ω_max − Ω_min to round-off.

    Raises
    ------
    CaseError
        For an invalid band, n, kind or max_spacing, or when n cells cannot respect the
        cap (n < (Ω_max − Ω_min)/max_spacing; the message gives the minimum n).
    """
    lambda_min, lambda_max = _band(lambda_min, lambda_max)
    if not _is_int(n) or n < 2:
        raise CaseError(f"irregularity.n_wavenumbers = {n!r} must be an integer >= 2")
    n = int(n)
    if kind not in GRID_KINDS:
        raise CaseError(
            f"irregularity.grid = {kind!r} is unknown; allowed values: " + ", ".join(GRID_KINDS)
        )
    if max_spacing is not None:
        max_spacing = _positive_float(max_spacing, "irregularity.max_spacing", "rad/m")
        if kind != "hybrid":
            raise CaseError(
                f"irregularity.max_spacing = {max_spacing!r} rad/m applies only to "
                f"irregularity.grid = 'hybrid' (got {kind!r})"
            )
    Omega_min = 2.0 * math.pi / lambda_max
    Omega_max = 2.0 * math.pi / lambda_min
    if kind == "uniform":
        edges = np.linspace(Omega_min, Omega_max, n + 1)
    else:
        edges = _geometric_edges(Omega_min, Omega_max, n)
        if kind == "hybrid":
            cap = DEFAULT_MAX_SPACING if max_spacing is None else max_spacing
            if np.max(np.diff(edges)) > cap:
                needed = minimum_count(lambda_min, lambda_max, cap)
                if n < needed:
                    raise CaseError(
                        f"irregularity.n_wavenumbers = {n} is too small for the band "
                        f"[{lambda_min:g}, {lambda_max:g}] m with a spacing cap of "
                        f"{cap:.4g} rad/m (irregularity.max_spacing): at least {needed} "
                        "are needed"
                    )
                edges = _hybrid_edges(Omega_min, Omega_max, n, cap)
    return WavenumberGrid(0.5 * (edges[:-1] + edges[1:]), np.diff(edges))


# --------------------------------------------------------------------------------------
# Uniform modulation
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Modulation:
    """Modulation g(x) that lets the irregularity start smoothly (MODEL.md §8).

    g = 0 for x < start, the quintic smoothstep g = 10s³ − 15s⁴ + 6s⁵ with
    s = (x − start)/taper_length on the taper, and g = 1 beyond start + taper_length.
    g is C²: g′ = 30 s²(1 − s)²/L and g″ = 60 s(1 − s)(1 − 2s)/L² vanish at both ends of
    the taper, so g″ is bounded and continuous; max g′ = 1.875/L, max |g″| = 5.77/L².

    Parameters
    ----------
    start : float
        Position where the irregular zone starts [m] (``irregularity.start``).
    taper_length : float
        Length L of the taper from 0 to 1 [m], > 0.
    """

    start: float
    taper_length: float

    def __post_init__(self) -> None:
        start = self.start
        if not _is_real(start) or not math.isfinite(start):
            raise CaseError(f"irregularity.start = {start!r} m must be a finite number")
        object.__setattr__(self, "start", float(start))
        object.__setattr__(
            self,
            "taper_length",
            _positive_float(self.taper_length, "irregularity.taper_length", "m"),
        )

    def _s(self, x) -> np.ndarray:
        return np.clip((np.asarray(x, dtype=float) - self.start) / self.taper_length, 0.0, 1.0)

    def g(self, x) -> np.ndarray:
        """g(x) [-] at positions x.

        Parameters
        ----------
        x : array_like
            Positions [m], any shape.

        Returns
        -------
        numpy.ndarray
            g(x) [-], same shape as x.
        """
        s = self._s(x)
        return s**3 * (10.0 + s * (-15.0 + 6.0 * s))

    def dg_dx(self, x) -> np.ndarray:
        """g′(x) [1/m] at positions x.

        Parameters
        ----------
        x : array_like
            Positions [m], any shape.

        Returns
        -------
        numpy.ndarray
            g′(x) [1/m], same shape as x.
        """
        s = self._s(x)
        return 30.0 * s**2 * (1.0 - s) ** 2 / self.taper_length

    def d2g_dx2(self, x) -> np.ndarray:
        """g″(x) [1/m²] at positions x.

        Parameters
        ----------
        x : array_like
            Positions [m], any shape.

        Returns
        -------
        numpy.ndarray
            g″(x) [1/m²], same shape as x.
        """
        s = self._s(x)
        return 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / self.taper_length**2

    def __call__(self, x) -> np.ndarray:
        """g(x) [-] at positions x [m]; same as :meth:`g`."""
        return self.g(x)


# --------------------------------------------------------------------------------------
# Rail mapping
# --------------------------------------------------------------------------------------

#: Rail irregularities, in the order of the rows of :data:`RAIL_MAP`: vertical Z_L, Z_R and
#: lateral Y_L, Y_R [m].
RAILS: tuple[str, ...] = ("vertical_left", "vertical_right", "lateral_left", "lateral_right")

#: (Z_L, Z_R, Y_L, Y_R) = RAIL_MAP @ (z_v, y_a, Δh, y_g) — columns in COMPONENTS order.
RAIL_MAP: np.ndarray = np.array(
    [
        [1.0, 0.0, 0.5, 0.0],
        [1.0, 0.0, -0.5, 0.0],
        [0.0, 1.0, 0.0, 0.5],
        [0.0, 1.0, 0.0, -0.5],
    ]
)
RAIL_MAP.flags.writeable = False


def _components(components: Sequence[str]) -> tuple[str, ...]:
    components = tuple(components)
    for c in components:
        if c not in COMPONENTS:
            raise CaseError(
                f"irregularity component {c!r} is unknown; allowed values: " + ", ".join(COMPONENTS)
            )
    if len(set(components)) != len(components):
        raise CaseError(f"irregularity components {components!r} contain duplicates")
    return components


def rail_map(components: Sequence[str] = COMPONENTS) -> np.ndarray:
    """The 4 × C matrix mapping the given components to (Z_L, Z_R, Y_L, Y_R).

    Parameters
    ----------
    components : sequence of str
        Component names (subset of :data:`COMPONENTS`, any order): the columns.

    Returns
    -------
    numpy.ndarray
        Shape (4, len(components)); rows in :data:`RAILS` order.
    """
    components = _components(components)
    return RAIL_MAP[:, [COMPONENTS.index(c) for c in components]]


def rail_irregularities(values, components: Sequence[str] = COMPONENTS, axis: int = 0):
    """Map component irregularities to the four rail irregularities (a linear map).

    Z_L = z_v + Δh/2, Z_R = z_v − Δh/2, Y_L = y_a + y_g/2, Y_R = y_a − y_g/2; absent
    components count as zero. Works for real samples and complex pseudo-excitations alike.

    Parameters
    ----------
    values : array_like
        Component values [m] (or their x- or t-derivatives), real or complex, with the
        component axis ``axis`` of length len(components).
    components : sequence of str
        Components along ``axis``, subset of :data:`COMPONENTS`.
    axis : int
        The component axis.

    Returns
    -------
    numpy.ndarray
        Same shape with ``axis`` of length 4, in :data:`RAILS` order.
    """
    T = rail_map(components)
    values = np.asarray(values)
    if values.shape[axis] != T.shape[1]:
        raise CaseError(
            f"rail_irregularities: axis {axis} has length {values.shape[axis]}, expected "
            f"{T.shape[1]} components {tuple(components)!r}"
        )
    out = np.tensordot(T, np.moveaxis(values, axis, 0), axes=(1, 0))
    return np.moveaxis(out, 0, axis)


# --------------------------------------------------------------------------------------
# Monte Carlo samples
# --------------------------------------------------------------------------------------

#: Elements of one cos/sin block (K-chunk × positions) evaluated at once.
_CHUNK_ELEMENTS = 2**21


def _grid_arrays(Omega, dOmega) -> tuple[np.ndarray, np.ndarray]:
    Omega = np.asarray(Omega, dtype=float)
    dOmega = np.asarray(dOmega, dtype=float)
    if Omega.ndim != 1 or Omega.shape != dOmega.shape or Omega.size == 0:
        raise CaseError("Omega and dOmega must be 1-D arrays of the same length [rad/m]")
    if not (np.all(np.isfinite(Omega)) and np.all(Omega > 0.0)):
        raise CaseError("Omega [rad/m] must be finite and > 0")
    if not (np.all(np.isfinite(dOmega)) and np.all(dOmega > 0.0)):
        raise CaseError("dOmega [rad/m] must be finite and > 0")
    return Omega, dOmega


@dataclass(frozen=True, eq=False)
class IrregularitySamples:
    """Random irregularity profiles r(x) = Σ_k A_ck cos(Ω_k x + φ_jck) (MODEL.md §8).

    Built by :func:`sample_profiles`. Evaluation is vectorised over x and chunked over k
    (the cos/sin blocks hold at most ~2·10⁶ elements at once).

    Attributes
    ----------
    components : tuple of str
        Components c, in :data:`COMPONENTS` order.
    Omega : numpy.ndarray
        Wavenumbers Ω_k [rad/m], shape (K,).
    amplitude : numpy.ndarray
        A_ck = √(2 S_c(Ω_k) ΔΩ_k) [m], shape (C, K) (the same for every sample).
    phase : numpy.ndarray
        φ_jck [rad] in [0, 2π), shape (N, C, K).
    sample_indices : tuple of int
        Global index j of each sample (its SeedSequence child).
    seed : int
        Entropy of the root ``numpy.random.SeedSequence``.
    """

    components: tuple[str, ...]
    Omega: np.ndarray
    amplitude: np.ndarray
    phase: np.ndarray
    sample_indices: tuple[int, ...]
    seed: int

    @property
    def variance(self) -> np.ndarray:
        """Ensemble variance Σ_k A_ck²/2 = Σ_k S_c ΔΩ_k per component [m²], shape (C,)."""
        return 0.5 * np.sum(self.amplitude**2, axis=-1)

    def select(self, samples: Sequence[int]) -> IrregularitySamples:
        """A subset of the samples.

        Parameters
        ----------
        samples : sequence of int
            Global sample indices (as in :attr:`sample_indices`), in the order wanted.

        Returns
        -------
        IrregularitySamples
        """
        where = {j: i for i, j in enumerate(self.sample_indices)}
        try:
            rows = [where[int(j)] for j in samples]
        except KeyError as exc:
            raise CaseError(
                f"sample {exc.args[0]} is not held (have {self.sample_indices})"
            ) from None
        return IrregularitySamples(
            self.components,
            self.Omega,
            self.amplitude,
            self.phase[rows],
            tuple(int(j) for j in samples),
            self.seed,
        )

    def evaluate(self, x, derivative: int = 0) -> np.ndarray:
        """r, r′ or r″ at positions x.

        d^m r/dx^m = Re Σ_k A_ck (iΩ_k)^m e^{iφ_jck} e^{iΩ_k x}, evaluated as two real
        matrix products (cos and sin blocks) per chunk of k.

        Parameters
        ----------
        x : array_like
            Positions [m], any shape X.
        derivative : {0, 1, 2}
            Order m of the x-derivative (units m, 1, 1/m).

        Returns
        -------
        numpy.ndarray
            Shape (N, C) + X.
        """
        if derivative not in (0, 1, 2):
            raise CaseError(f"derivative = {derivative!r} must be 0, 1 or 2")
        x = np.asarray(x, dtype=float)
        xf = x.ravel()
        N, C, K = self.phase.shape
        coef = self.amplitude[None] * np.exp(1j * self.phase) * (1j * self.Omega) ** derivative
        coef = coef.reshape(N * C, K)
        out = np.zeros((N * C, xf.size))
        chunk = max(1, _CHUNK_ELEMENTS // max(1, xf.size))
        for k0 in range(0, K, chunk):
            arg = np.multiply.outer(self.Omega[k0 : k0 + chunk], xf)
            c = coef[:, k0 : k0 + chunk]
            out += c.real @ np.cos(arg) - c.imag @ np.sin(arg)
        return out.reshape((N, C) + x.shape)

    def rails(self, x, derivative: int = 0) -> np.ndarray:
        """Rail irregularities Z_L, Z_R, Y_L, Y_R (or their x-derivatives) at x.

        Parameters
        ----------
        x : array_like
            Positions [m], any shape X.
        derivative : {0, 1, 2}
            Order of the x-derivative.

        Returns
        -------
        numpy.ndarray
            Shape (N, 4) + X, rails in :data:`RAILS` order [m, 1, 1/m].
        """
        return rail_irregularities(self.evaluate(x, derivative), self.components, axis=1)


def sample_profiles(
    spectrum_by_component: Mapping[str, object],
    Omega,
    dOmega,
    n_samples: int | None,
    seed: int,
    *,
    sample_indices: Sequence[int] | None = None,
) -> IrregularitySamples:
    """Random-phase samples of the irregularity on the grid (Ω_k, ΔΩ_k).

    r_jc(x) = Σ_k √(2 S_c(Ω_k) ΔΩ_k) cos(Ω_k x + φ_jck).

    Random numbers: sample j uses the generator
    ``numpy.random.default_rng(numpy.random.SeedSequence(seed).spawn(J)[j])`` (the j-th
    child, identical to ``SeedSequence(seed, spawn_key=(j,))``), and draws exactly once:
    ``uniform(0, 2π, size=(4, K))``, rows in the order vertical, alignment, cross_level,
    gauge, columns in grid order. Rows of components not requested are drawn and
    discarded, so a component's phases do not depend on which other components are
    simulated, and every sample (or subset) is reproducible on its own.

    Parameters
    ----------
    spectrum_by_component : mapping
        Component name → spectrum (callable Ω [rad/m] → S [m²/(rad/m)]); a spectrum's own
        ``component`` attribute, if any, must match its key.
    Omega, dOmega : array_like
        Grid midpoints and widths [rad/m] (:func:`wavenumber_grid`), shape (K,).
    n_samples : int or None
        Number of samples: indices 0 … n_samples − 1. May be None when
        ``sample_indices`` is given.
    seed : int
        Entropy of the root SeedSequence (≥ 0); recorded in the result.
    sample_indices : sequence of int, optional
        Global sample indices to generate instead of 0 … n_samples − 1.

    Returns
    -------
    IrregularitySamples
    """
    if not spectrum_by_component:
        raise CaseError("spectrum_by_component must name at least one component")
    names = _components(spectrum_by_component)
    components = tuple(c for c in COMPONENTS if c in names)
    for c in components:
        own = getattr(spectrum_by_component[c], "component", c)
        if own != c:
            raise CaseError(f"spectrum for component {c!r} is a {own!r} spectrum")
    Omega, dOmega = _grid_arrays(Omega, dOmega)
    if not _is_int(seed) or seed < 0:
        raise CaseError(f"seed = {seed!r} must be an integer >= 0")
    if sample_indices is None:
        if not _is_int(n_samples) or n_samples < 1:
            raise CaseError(f"n_samples = {n_samples!r} must be an integer >= 1")
        indices = tuple(range(int(n_samples)))
    else:
        indices = tuple(int(j) for j in sample_indices)
        if not indices or min(indices) < 0:
            raise CaseError(f"sample_indices = {sample_indices!r} must be non-empty and >= 0")
        if n_samples is not None and n_samples != len(indices):
            raise CaseError(
                f"n_samples = {n_samples!r} disagrees with len(sample_indices) = {len(indices)}"
            )
    amplitude = np.stack(
        [np.sqrt(2.0 * np.asarray(spectrum_by_component[c](Omega)) * dOmega) for c in components]
    )
    rows = [COMPONENTS.index(c) for c in components]
    K = Omega.size
    phase = np.empty((len(indices), len(components), K))
    for i, j in enumerate(indices):
        rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(j,)))
        phase[i] = rng.uniform(0.0, 2.0 * math.pi, size=(len(COMPONENTS), K))[rows]
    return IrregularitySamples(components, Omega.copy(), amplitude, phase, indices, int(seed))


# --------------------------------------------------------------------------------------
# Pseudo-excitation
# --------------------------------------------------------------------------------------


class PseudoExcitation(NamedTuple):
    """Complex pseudo-irregularity and its x-derivatives, each of shape S.shape + X.

    Attributes
    ----------
    r : numpy.ndarray
        r̃ = g √(S ΔΩ) e^{iΩx} [m].
    dr_dx : numpy.ndarray
        r̃′ = √(S ΔΩ) e^{iΩx} (g′ + iΩ g) [-].
    d2r_dx2 : numpy.ndarray
        r̃″ = √(S ΔΩ) e^{iΩx} (g″ + 2iΩ g′ − Ω² g) [1/m].
    """

    r: np.ndarray
    dr_dx: np.ndarray
    d2r_dx2: np.ndarray


def pseudo_excitation(
    S_values, dOmega, Omega, x, modulation: Modulation | None = None
) -> PseudoExcitation:
    """Pseudo-irregularity r̃_k(x) = g(x) √(S(Ω_k) ΔΩ_k) exp(iΩ_k x) and its derivatives.

    For a wheel moving at constant speed v, x = x_0 + v t, the time derivatives are
    dr̃/dt = v r̃′ and d²r̃/dt² = v² r̃″ (multiply the returned x-derivatives by v and v²).
    The g′ and g″ terms are included, so the start of the irregular zone puts no impulse
    into the wheel acceleration.

    Parameters
    ----------
    S_values : array_like
        S(Ω_k) [m²/(rad/m)], shape (..., K) (e.g. (C, K) for several components).
    dOmega, Omega : array_like
        Cell widths and midpoints [rad/m], shape (K,).
    x : array_like
        Positions [m], any shape X (e.g. the wheel positions at one time step).
    modulation : Modulation, optional
        g(x); None means g ≡ 1.

    Returns
    -------
    PseudoExcitation
        ``(r, dr_dx, d2r_dx2)``, complex, each of shape S_values.shape + X.
    """
    Omega, dOmega = _grid_arrays(Omega, dOmega)
    S_values = np.asarray(S_values, dtype=float)
    if S_values.shape[-1:] != Omega.shape or np.any(S_values < 0.0):
        raise CaseError(
            f"S_values must be >= 0 with last axis of length {Omega.size} "
            f"(got shape {S_values.shape})"
        )
    x = np.asarray(x, dtype=float)
    a = np.sqrt(S_values * dOmega)
    E = np.exp(1j * np.multiply.outer(Omega, x))  # (K,) + X
    if modulation is None:
        g, g1, g2 = np.ones_like(x), np.zeros_like(x), np.zeros_like(x)
    else:
        g, g1, g2 = modulation.g(x), modulation.dg_dx(x), modulation.d2g_dx2(x)
    W = Omega.reshape(Omega.shape + (1,) * x.ndim)
    aE = a.reshape(a.shape + (1,) * x.ndim) * E
    return PseudoExcitation(
        aE * g,
        aE * (g1 + 1j * W * g),
        aE * (g2 + 2j * W * g1 - W**2 * g),
    )


# --------------------------------------------------------------------------------------
# Profile and table files
# --------------------------------------------------------------------------------------

#: Columns of a profile file, after its header line: x [m] and the four components [m].
PROFILE_COLUMNS: tuple[str, ...] = ("x",) + COMPONENTS


def _read_text(path, key: str) -> str:
    """The UTF-8 text of the file named by case key ``key`` (a byte-order mark skipped)."""
    p = Path(path)
    where = f"{key} = {str(path)!r}"
    if p.is_dir():
        raise CaseError(f"{where}: is a directory, not a CSV file")
    if not p.exists():
        rel = "" if p.is_absolute() else f" (relative to the working directory {str(Path.cwd())!r})"
        raise CaseError(f"{where}: file not found{rel}")
    if not p.is_file():
        raise CaseError(f"{where}: not a regular file")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise CaseError(f"{where}: cannot be read ({exc.strerror or exc})") from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise CaseError(f"{where}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset "
                        f"{exc.start}): expected a CSV text file") from None


def read_profile(path, key: str = "irregularity.profile") -> np.ndarray:
    """Read and check a measured profile: a header line, then rows of five numbers.

    Columns (comma separated) :data:`PROFILE_COLUMNS`: x [m], strictly increasing, and the
    vertical, alignment, cross_level and gauge irregularities [m]; at least 4 rows, every
    value finite.

    Parameters
    ----------
    path : str or path-like
        The CSV file (UTF-8; a byte-order mark is skipped).
    key : str
        The case key that names the file, for the messages.

    Returns
    -------
    numpy.ndarray
        Shape (n, 5): the rows, columns in :data:`PROFILE_COLUMNS` order [m].

    Raises
    ------
    CaseError
        One line naming ``key`` and the path: missing, unreadable, not text, empty, not five
        numeric columns, fewer than 4 rows, a non-finite value (row and column named), or x
        not strictly increasing.
    """
    text = _read_text(path, key)
    where = f"{key} = {str(path)!r}"
    layout = "a header line, then rows " + ", ".join(PROFILE_COLUMNS) + " [m]"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # numpy's "input contained no data"
        try:
            data = np.loadtxt(io.StringIO(text), delimiter=",", skiprows=1, ndmin=2)
        except (ValueError, IndexError) as exc:
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise CaseError(f"{where}: not a CSV of 5 numeric columns ({first}); expected "
                            f"{layout}") from None
    if data.size == 0:
        raise CaseError(f"{where}: holds no data rows; expected {layout}")
    if data.shape[1] != len(PROFILE_COLUMNS):
        raise CaseError(f"{where}: {data.shape[1]} columns; expected {layout}")
    if data.shape[0] < 4:
        raise CaseError(f"{where}: {data.shape[0]} data rows; at least 4 are needed "
                        "(cubic spline)")
    bad = np.argwhere(~np.isfinite(data))
    if bad.size:
        i, j = bad[0]
        raise CaseError(f"{where}: data row {i + 1} has {PROFILE_COLUMNS[j]} = "
                        f"{float(data[i, j])!r}; every value must be finite")
    step = np.diff(data[:, 0])
    if np.any(step <= 0.0):
        i = int(np.flatnonzero(step <= 0.0)[0]) + 1
        raise CaseError(f"{where}: x must increase strictly (data row {i + 1}: x = "
                        f"{float(data[i, 0])!r} m after {float(data[i - 1, 0])!r} m)")
    return data


def read_psd_table(path, component: str = "vertical",
                   key: str = "irregularity.table") -> TabulatedSpectrum:
    """Read and check a tabulated PSD: rows of wavenumber [rad/m] and PSD [m²/(rad/m)].

    The layout of :meth:`TabulatedSpectrum.from_csv`: two columns separated by commas,
    semicolons or white space, one optional header line, lines starting with ``#`` skipped;
    UTF-8 text (a byte-order mark is skipped).

    Parameters
    ----------
    path : str or path-like
        The CSV file.
    component : str
        The component the table serves (one of :data:`COMPONENTS`).
    key : str
        The case key that names the file, for the messages.

    Returns
    -------
    TabulatedSpectrum
        Named after the file's stem.

    Raises
    ------
    CaseError
        One line naming ``key`` and the path: missing, unreadable, not text, no data rows,
        a line that is not two numbers, or values that are not finite, positive and
        increasing in wavenumber.
    """
    text = _read_text(path, key)
    where = f"{key} = {str(path)!r}"
    rows: list[tuple[float, float]] = []
    header_seen = False
    for number, line in enumerate(text.splitlines(), start=1):
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        fields = stripped.replace(",", " ").replace(";", " ").split()
        try:
            values = [float(v) for v in fields]
        except ValueError:
            if rows or header_seen:
                raise CaseError(f"{where}: line {number} is not two numbers: "
                                f"{stripped[:40]!r}") from None
            header_seen = True
            continue
        if len(values) != 2:
            raise CaseError(f"{where}: line {number} has {len(values)} columns; expected two "
                            "(wavenumber rad/m, PSD m2/(rad/m))")
        rows.append((values[0], values[1]))
    if not rows:
        raise CaseError(f"{where}: holds no data rows; expected rows of wavenumber [rad/m] "
                        "and PSD [m2/(rad/m)]")
    table = np.array(rows)
    try:
        return TabulatedSpectrum(table[:, 0], table[:, 1], component=component,
                                 name=Path(path).stem)
    except CaseError as exc:
        reason = str(exc).split(": ", 1)[-1]
        raise CaseError(f"{where}: {reason}") from None
