"""``modaltsb.run(case) -> xarray.Dataset``: one pure function of a picklable case.

Dispatches on ``analysis.method``; the result carries the whole case (TOML) in its
``case`` attribute, so it can be re-run.  :func:`check_case` runs first: every check that
needs no structure (the files the case names, the time step against the frequencies the
run resolves, the number of time steps, the wheels staying on the modelled track,
``output.psd``) refuses bad input in milliseconds, before any work starts, and warns about
keys the run does not read and mode cut-offs below the resolved band
(``docs/case-file.md``, Checks before a run).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import MutableMapping

import numpy as np
import xarray as xr

from modaltsb.case import (
    Case,
    IgnoredKeyWarning,
    ModeCutoffWarning,
    WavenumberGridWarning,
    ignored_keys,
)
from modaltsb.errors import CaseError, ModelError

__all__ = ["run", "critical_speed", "check_case", "RunPlan", "response_names", "track_extent",
           "MIN_STEPS_PER_PERIOD", "MAX_TIME_STEPS"]

#: A time step is refused when it gives fewer steps per period of the highest frequency the
#: run resolves (the lower bound of ``analysis.steps_per_period``).
MIN_STEPS_PER_PERIOD = 4
#: Most time steps a run may take (about a day of the default deterministic run's steps).
MAX_TIME_STEPS = 10_000_000

_RANDOM = ("pem", "monte_carlo")


@dataclass(frozen=True)
class RunPlan:
    """What a run of a case will do, found by :func:`check_case` without building anything.

    Attributes
    ----------
    speed : float
        Train speed v [m s-1].
    f_excitation : float
        Highest excitation frequency [Hz]: v/λ_min for PEM and Monte Carlo, v/(2Δx) of a
        measured profile's sampling Δx, whichever is higher (0 for neither).
    f_max : float
        Highest frequency the run resolves [Hz]: the larger of ``analysis.resolve_hz`` and
        ``f_excitation``.
    dt : float
        Time step [s] (``analysis.dt``, or the automatic one).
    n_steps : int
        Number of time steps.
    duration : float
        Duration of the run [s].
    """

    speed: float
    f_excitation: float
    f_max: float
    dt: float
    n_steps: int
    duration: float


def run(case: Case, cache: MutableMapping | None = None, progress=None) -> xr.Dataset:
    """Run a case.

    Parameters
    ----------
    case : Case
        The validated case.
    cache : mutable mapping, optional
        Reduced components to reuse between runs that share a structure.
    progress : callable, optional
        ``progress(step, n_steps)`` after every time step (PEM and Monte Carlo: steps of all
        blocks of columns together).

    Returns
    -------
    xarray.Dataset
        The standard responses of the method (``docs/results.md``).

    Raises
    ------
    CaseError, ModelError
        Before any work starts, for input that cannot be run (:func:`check_case`).
    SolverError
        When the integration goes numerically wrong (the message says where and when).

    Warns
    -----
    IgnoredKeyWarning, ModeCutoffWarning
        From :func:`check_case`.
    """
    check_case(case)
    method = case.analysis.method
    if method == "deterministic":
        from modaltsb.solvers.deterministic import run_deterministic
        return run_deterministic(case, cache, progress=progress)
    if method == "pem":
        from modaltsb.solvers.pem import run_pem
        return run_pem(case, cache, progress=progress)
    if method == "monte_carlo":
        from modaltsb.solvers.montecarlo import run_monte_carlo
        return run_monte_carlo(case, cache, progress=progress)
    raise CaseError(f"analysis.method = {method!r}: not available")


def check_case(case: Case) -> RunPlan:
    """Every check of a run that needs no structure, in milliseconds, before any work.

    In order: Monte Carlo's sample count; the spectrum table (its file, the band against
    its fitted range) and the wavenumber grid of PEM and Monte Carlo; the measured profile
    (``irregularity.profile``); the time step: an explicit ``analysis.dt`` must give at
    least :data:`MIN_STEPS_PER_PERIOD` steps per period of f_max = max(resolve_hz, v/λ_min
    for random runs, v/(2Δx) of a profile); the duration (rigid track needs one) and at most
    :data:`MAX_TIME_STEPS` steps; every wheel on the modelled slab track at the first and
    the last step (:func:`track_extent`); ``output.psd`` against :func:`response_names`.

    Parameters
    ----------
    case : Case
        The validated case.

    Returns
    -------
    RunPlan
        Speed, excitation and resolved frequencies, time step, steps and duration.

    Raises
    ------
    CaseError
        Naming the key, the value and what is allowed.
    ModelError
        A wheel off the modelled track (the message as the run's own check).

    Warns
    -----
    IgnoredKeyWarning
        For each key set away from its default that the chosen methods do not read
        (:func:`modaltsb.case.ignored_keys`).
    ModeCutoffWarning
        When ``reduction.cutoff_hz`` (Craig–Bampton) or ``reduction.system_cutoff_hz``
        (truncated system modes) lies below f_max.
    WavenumberGridWarning
        For PEM and Monte Carlo, when the widest wavenumber cell ΔΩ_max repeats the profile
        within the train's wheel spread plus the structure's memory (2π/ΔΩ_max < spread +
        :data:`~modaltsb.interaction.irregularity.MEMORY_LENGTH`).
    """
    a, ir = case.analysis, case.irregularity
    for dotted, why in ignored_keys(case).items():
        warnings.warn(f"{dotted} is set but not read: {why}", IgnoredKeyWarning, stacklevel=3)
    if a.method == "monte_carlo" and a.n_samples < 2:
        raise CaseError(f"analysis.n_samples = {a.n_samples}: Monte Carlo needs at least 2 "
                        "samples for a standard deviation")
    v = a.speed_kmh / 3.6
    sources = {}
    if a.method in _RANDOM:
        _warn_grid(case, _check_spectra(case))
        sources[f"v/irregularity.wavelength_min = {v / ir.wavelength_min:.4g} Hz"] = \
            v / ir.wavelength_min
    if ir.profile:
        from modaltsb.interaction.irregularity import read_profile
        dx = float(np.min(np.diff(read_profile(ir.profile)[:, 0])))
        sources[f"v/(2 dx) = {v / (2 * dx):.4g} Hz of the profile's sampling dx = "
                f"{dx:.4g} m"] = v / (2 * dx)
    f_exc = max(sources.values(), default=0.0)
    f_max = max(a.resolve_hz, f_exc)
    band = ", ".join([f"analysis.resolve_hz = {a.resolve_hz:g} Hz", *sources])
    limit = 1.0 / (MIN_STEPS_PER_PERIOD * f_max)
    if a.dt > 0 and a.dt > limit * (1 + 1e-9):
        raise CaseError(f"analysis.dt = {a.dt!r} s is coarser than the {MIN_STEPS_PER_PERIOD} "
                        f"steps per period of the highest frequency this run resolves, "
                        f"{f_max:.4g} Hz (the largest of {band}); allowed: 0 (automatic) or "
                        f"<= {limit:.3g} s, or lower analysis.resolve_hz")
    _warn_cutoffs(case, f_max, band)
    from modaltsb.solvers.deterministic import time_step
    from modaltsb.vehicle.train import build_train
    dt = time_step(case, f_exc)
    x0 = np.concatenate([front + b.axle_x[b.input_axle] for b, front in build_train(case, v)])
    if a.duration > 0:
        duration = a.duration
    elif case.track.kind == "rigid":
        raise CaseError("analysis.duration = 0: a run on rigid track (track.kind = 'rigid') "
                        "needs analysis.duration > 0 [s]")
    else:
        duration = (case.bridge.n_spans * case.bridge.span_length + a.run_out - x0.min()) / v
    n_steps = max(1, int(math.ceil(duration / dt - 1e-9)))
    from modaltsb.solvers.deterministic import settle_steps
    n_settle = settle_steps(a.settle_time, dt)
    if n_steps + n_settle > MAX_TIME_STEPS:
        what = (f"analysis.duration = {a.duration:g} s" if a.duration > 0 else
                f"the crossing at analysis.speed_kmh = {a.speed_kmh:g} km h-1 "
                f"({duration:.4g} s)")
        settle = (f" and {n_settle:.3g} before t = 0 (analysis.settle_time = "
                  f"{a.settle_time:g} s)" if n_settle else "")
        raise CaseError(f"{what} takes {n_steps:.3g} time steps of {dt:.3g} s{settle}; at "
                        f"most {MAX_TIME_STEPS:.0e} are allowed: shorten the run, raise the "
                        "speed or coarsen analysis.dt")
    if case.track.kind == "slab":
        _check_wheels(case, x0, v, n_steps, n_settle, dt)
    if a.method == "pem" and case.output.psd:
        from modaltsb.solvers.random_common import check_psd_names
        check_psd_names(case, response_names(case))
    return RunPlan(v, f_exc, f_max, dt, n_steps, float(duration))


def _check_spectra(case: Case):
    """The spectrum of every component (a table read from its file) and the grid (returned:
    a WavenumberGrid)."""
    from modaltsb.interaction.irregularity import check_band, read_psd_table, spectrum
    from modaltsb.solvers.random_common import irregularity_grid
    ir = case.irregularity
    for c in ir.components:
        s = read_psd_table(ir.table, c) if ir.spectrum == "table" else spectrum(ir.spectrum, c)
        check_band(s, ir.wavelength_min, ir.wavelength_max, ir.allow_extrapolation)
    return irregularity_grid(case)


def _warn_grid(case: Case, grid) -> None:
    """:class:`WavenumberGridWarning` when the cells of ``grid`` (the case's
    WavenumberGrid) alias distant wheels (aliasing rule)."""
    from modaltsb.interaction.irregularity import MEMORY_LENGTH
    from modaltsb.solvers.random_common import gathered_spread
    h = float(np.max(grid.dOmega))
    period, spread = 2.0 * math.pi / h, gathered_spread(case)
    if period < spread + MEMORY_LENGTH:
        warnings.warn(f"irregularity: wavenumber cells up to {h:.4g} rad/m wide repeat the "
                      f"profile every 2π/ΔΩ = {period:.4g} m (exactly where they are equal), "
                      f"less than the train's wheel spread {spread:.4g} m plus "
                      f"{MEMORY_LENGTH:g} m of the structure's memory: wheels that far apart "
                      "meet correlated irregularities (aliasing, "
                      "docs/irregularity.md); keep every cell within "
                      f"2π/{spread + MEMORY_LENGTH:.4g} m = "
                      f"{2.0 * math.pi / (spread + MEMORY_LENGTH):.4g} rad/m "
                      "(irregularity.grid = 'hybrid' with irregularity.max_spacing = 0 and "
                      "irregularity.n_wavenumbers = 0 does)", WavenumberGridWarning, stacklevel=4)


def _warn_cutoffs(case: Case, f_max: float, band: str) -> None:
    r = case.reduction
    if case.track.kind == "rigid":
        return
    cutoffs = []
    if r.method == "craig_bampton":
        cutoffs.append(("reduction.cutoff_hz", r.cutoff_hz))
    if r.system_modes == "truncated":
        cutoffs.append(("reduction.system_cutoff_hz", r.system_cutoff_hz))
    for dotted, f_c in cutoffs:
        if f_c < f_max:
            warnings.warn(f"{dotted} = {f_c:g} Hz is below the highest frequency this run "
                          f"resolves, {f_max:.4g} Hz (the largest of {band}): the modes "
                          "between them are left out; raise the cut-off to at least "
                          f"{f_max:.4g} Hz", ModeCutoffWarning, stacklevel=4)


def track_extent(case: Case) -> tuple[float, float]:
    """The x range of the modelled slab track [m]: the approaches in whole segments.

    Parameters
    ----------
    case : Case
        The case (``track.kind = "slab"``).

    Returns
    -------
    tuple of float
        (x_start, x_end) [m]: −⌈length_before/segment_length⌉ segment_length and
        n_spans span_length + ⌈length_after/segment_length⌉ segment_length.
    """
    ap, b = case.approach, case.bridge
    seg = ap.segment_length
    n_before = math.ceil(ap.length_before / seg - 1e-9)
    n_after = math.ceil(ap.length_after / seg - 1e-9)
    return -n_before * seg, b.n_spans * b.span_length + n_after * seg


def _check_wheels(case: Case, x0: np.ndarray, v: float, n_steps: int, n_settle: int,
                  dt: float) -> None:
    lo, hi = track_extent(case)
    for t in (-n_settle * dt, n_steps * dt):
        x = x0 + v * t
        bad = np.flatnonzero((x < lo - 1e-9) | (x > hi + 1e-9))
        if bad.size:
            i = bad[0]
            raise ModelError(f"at t = {t:.4f} s the wheel of rail input {i} is at x = "
                             f"{x[i]:.3f} m, off the modelled track [{lo:.3f}, {hi:.3f}] m: "
                             "lengthen approach.length_before/after or shorten "
                             "analysis.run_in/settle_time/run_out/duration")


def response_names(case: Case) -> set[str]:
    """The standard responses a run of ``case`` produces (``docs/results.md``).

    Parameters
    ----------
    case : Case
        The case.

    Returns
    -------
    set of str
        The vehicle responses and ratios always; the girder's with a structure; rails and
        slab on slab track; ``pier_disp_y`` where piers stand (elastic supports, pier height
        > 0, at least two spans).
    """
    names = {"carbody_acc_z", "carbody_acc_y", "wheel_force_z", "wheel_force_y",
             "wheel_rail_offset_y", "derailment_coefficient", "offload_factor"}
    t, b = case.track, case.bridge
    if t.kind != "rigid":
        names |= {"girder_disp_z", "girder_disp_y", "girder_acc_z", "girder_acc_y"}
        if t.kind == "slab":
            names |= {"rail_disp_z", "rail_disp_y", "slab_disp_z"}
        if b.supports == "elastic" and b.pier_height > 0 and b.n_spans >= 2:
            names.add("pier_disp_y")
    return names


def critical_speed(case: Case, v_max_kmh: float = 720.0) -> xr.Dataset:
    """Linear critical (hunting) speed of every car of the train on rigid track.

    From the eigenvalues of each 23-DOF car's state matrix against speed
    (:func:`modaltsb.vehicle.stability.hunting_onset`); other vehicle kinds cannot hunt.

    Parameters
    ----------
    case : Case
        The case (``train.cars`` and ``[vehicles.*]``).
    v_max_kmh : float
        Highest speed scanned [km h-1].

    Returns
    -------
    xarray.Dataset
        ``critical_speed(car)`` [m s-1] and ``critical_speed_kmh(car)`` [km h-1] (inf when
        stable up to ``v_max_kmh``, NaN for a vehicle without wheelset DOFs),
        ``hunting_frequency(car)`` [Hz], coordinate ``car_name``.
    """
    from modaltsb.vehicle.stability import hunting_onset
    from modaltsb.vehicle.train import vehicle_spec

    names = list(case.train.cars)
    speed, freq = np.full(len(names), np.nan), np.full(len(names), np.nan)
    memo: dict = {}
    for k, name in enumerate(names):
        kind, obj, _ = vehicle_spec(case, name)
        if kind != "car23":
            continue
        if name not in memo:
            memo[name] = hunting_onset(obj, v_max=v_max_kmh / 3.6)
        speed[k], freq[k] = memo[name].speed, memo[name].frequency
    return xr.Dataset(
        {"critical_speed": ("car", speed, {"units": "m s-1",
                                           "long_name": "linear critical (hunting) speed"}),
         "critical_speed_kmh": ("car", speed * 3.6, {"units": "km h-1",
                                                     "long_name": "linear critical speed"}),
         "hunting_frequency": ("car", freq, {"units": "Hz",
                                             "long_name": "frequency of the hunting mode"})},
        coords={"car": ("car", np.arange(1, len(names) + 1), {"long_name": "car number"}),
                "car_name": ("car", np.array(names, dtype=object))})
