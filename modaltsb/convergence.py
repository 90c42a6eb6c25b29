"""Mode-truncation convergence: one case at several truncations against a reference.

``modaltsb.convergence.convergence(case, cutoff_hz=[...])`` (and the ``modaltsb
convergence`` verb, :func:`add_parser` and :func:`main`) runs the case once per truncation
and once as the reference, and returns for every standard response (``docs/results.md``)
the relative error of the mean and of σ against the reference (``docs/convergence.md``):

    e_max = max over t and elements |y(t) − y_ref(t)| / max over t and elements |y_ref(t)|
    e_rms = RMS over t and elements of (y − y_ref) / RMS over t and elements of y_ref

with y the mean (``<name>``) or σ (``<name>_std``).  For a deterministic run the mean is
the time history itself and σ is absent.  The truncations swept:

- ``cutoff_hz``: ``reduction.method = "craig_bampton"`` with the fixed-interface
  (component) modes up to ``reduction.cutoff_hz`` [Hz];
- ``n_modes``: Craig–Bampton with at most ``reduction.n_modes`` fixed-interface modes per
  component (``cutoff_hz = inf``, so the count alone truncates; 0 keeps all);
- ``system_cutoff_hz``: the structure of the case in its system modes up to
  ``reduction.system_cutoff_hz`` [Hz] (``reduction.system_modes = "truncated"``).

The reference is the unreduced FE model on the exact sparse stepper (``"none"``) or the
finest truncation of the list (``"finest"``).  PEM can be compared on a stratified subset
of the wavenumbers (``wavenumbers = K``): every run then uses the same K cells of equal
width in log wavelength over the case's band (``irregularity.grid = "log_wavelength"``),
and the amplitude of each wavenumber's pseudo response is compared column by column too.
"""

from __future__ import annotations

import argparse
import math
import resource
import sys
import time
import traceback
import warnings
from collections.abc import MutableMapping
from dataclasses import dataclass
from typing import Callable

import numpy as np
import xarray as xr

from modaltsb.case import Case, CaseWarning, load_case
from modaltsb.errors import CaseError, ModelError, SolverError
from modaltsb.results import OutputPathError

__all__ = ["TRUNCATIONS", "REFERENCES", "STANDARD_RESPONSES", "ERROR_SUFFIXES",
           "COLUMN_SUFFIX", "ROUNDOFF_FLOOR", "ConvergenceInputError", "ConvergencePlan",
           "plan", "value_text", "Measured", "measure", "truncation_overrides",
           "reference_overrides", "relative_errors", "convergence", "convergence_table",
           "add_parser", "main"]

#: Truncation keyword → (case key, unit of its values, long name).
TRUNCATIONS = {
    "cutoff_hz": ("reduction.cutoff_hz", "Hz", "fixed-interface (component) mode cut-off"),
    "n_modes": ("reduction.n_modes", "1", "fixed-interface modes kept per component"),
    "system_cutoff_hz": ("reduction.system_cutoff_hz", "Hz", "system mode cut-off"),
}

#: Reference models: name → what it is.
REFERENCES = {
    "none": "the unreduced FE model on the exact sparse stepper (reduction.method = none, "
            "system_modes = none)",
    "finest": "the finest truncation of the list",
}

#: Standard responses with a time dim (``docs/results.md``), in table order.
STANDARD_RESPONSES = ("girder_disp_z", "girder_disp_y", "girder_acc_z", "girder_acc_y",
                      "rail_disp_z", "rail_disp_y", "slab_disp_z", "pier_disp_y",
                      "carbody_acc_z", "carbody_acc_y", "wheel_force_z", "wheel_force_y",
                      "wheel_rail_offset_y", "derailment_coefficient", "offload_factor")

#: Error variables per response: suffix → (statistic compared, norm over time).
ERROR_SUFFIXES = {
    "_err_mean_max": ("mean", "max"),
    "_err_std_max": ("std", "max"),
    "_err_mean_rms": ("mean", "rms"),
    "_err_std_rms": ("std", "rms"),
}

#: Suffix of the column-by-column (per wavenumber) amplitude error of PEM subsets.
COLUMN_SUFFIX = "_err_column_max"

#: Round-off floor per unit: a reference whose largest |value| stays below it is zero to
#: round-off (e.g. lateral responses of a symmetric deterministic run, 1e-22 m; the
#: first-order σ of Q/P under a vertical profile, which cancels to 1e-9), and no relative
#: error is formed (NaN).  Far below anything of engineering weight: 1 pm, 1 nm s-2,
#: 1 µN, 1e-6 of a ratio.
ROUNDOFF_FLOOR = {"m": 1e-12, "m s-2": 1e-9, "N": 1e-6, "1": 1e-6}


class ConvergenceInputError(ValueError):
    """Bad arguments of a convergence check (exit status 2 on the command line)."""


# --------------------------------------------------------------------------- cases
def truncation_overrides(kind: str, value: float) -> dict:
    """Case overrides of one truncation.

    Parameters
    ----------
    kind : {"cutoff_hz", "n_modes", "system_cutoff_hz"}
        What is truncated (:data:`TRUNCATIONS`).
    value : float
        The cut-off [Hz] or the mode count per component [1] (0: all modes).

    Returns
    -------
    dict
        Dotted case keys → values.

    Raises
    ------
    ConvergenceInputError
        An unknown kind.
    """
    if kind == "cutoff_hz":
        return {"reduction.method": "craig_bampton", "reduction.cutoff_hz": float(value)}
    if kind == "n_modes":
        return {"reduction.method": "craig_bampton", "reduction.cutoff_hz": math.inf,
                "reduction.n_modes": int(value)}
    if kind == "system_cutoff_hz":
        return {"reduction.system_modes": "truncated",
                "reduction.system_cutoff_hz": float(value)}
    raise ConvergenceInputError(f"truncation {kind!r} is unknown; allowed: "
                                f"{', '.join(TRUNCATIONS)}")


def value_text(kind: str, value: float) -> str:
    """One truncation in words, e.g. ``reduction.cutoff_hz = 200 Hz``.

    Parameters
    ----------
    kind : {"cutoff_hz", "n_modes", "system_cutoff_hz"}
        What is truncated.
    value : float
        The truncation [Hz or 1].

    Returns
    -------
    str
    """
    key, units, _ = TRUNCATIONS[kind]
    if kind == "n_modes":
        return f"{key} = {int(value)}" + (" (all modes)" if value == 0 else "")
    return f"{key} = {value:g} {units}"


def _finest(kind: str, values: list) -> float:
    """The finest truncation of ``values`` (n_modes = 0 keeps every mode)."""
    if kind == "n_modes" and 0 in values:
        return 0
    return max(values)


def reference_overrides(kind: str, values, reference: str = "none") -> dict:
    """Case overrides of the reference run.

    Parameters
    ----------
    kind : {"cutoff_hz", "n_modes", "system_cutoff_hz"}
        What is truncated.
    values : sequence of float
        The truncations of the sweep [Hz or 1].
    reference : {"none", "finest"}
        The unreduced FE model (``reduction.method = "none"``, ``system_modes = "none"``,
        the exact sparse stepper) or the finest of ``values``.

    Returns
    -------
    dict
        Dotted case keys → values.

    Raises
    ------
    ConvergenceInputError
        An unknown reference.
    """
    if reference == "none":
        return {"reduction.method": "none", "reduction.system_modes": "none"}
    if reference == "finest":
        return truncation_overrides(kind, _finest(kind, list(values)))
    raise ConvergenceInputError(f"reference {reference!r} is unknown; allowed: "
                                f"{', '.join(REFERENCES)}")


# --------------------------------------------------------------------------- errors
def _norm_error(a: np.ndarray, r: np.ndarray, norm: str, floor: float = 0.0) -> float:
    """Relative error of ``a`` against ``r`` over all their entries (NaN-aware); NaN where
    max |r| ≤ ``floor`` (a reference that is zero to round-off)."""
    d = np.abs(a - r)
    if not np.nanmax(np.abs(r)) > floor:
        return math.nan
    if norm == "max":
        num, den = np.nanmax(d), np.nanmax(np.abs(r))
    else:
        num, den = np.sqrt(np.nanmean(d * d)), np.sqrt(np.nanmean(r * r))
    return float(num / den)


def _values(ds: xr.Dataset, ref: xr.Dataset, var: str) -> tuple | None:
    """The arrays of ``var`` in both datasets, in the same dim order (None if absent)."""
    if var not in ds.data_vars or var not in ref.data_vars:
        return None
    a, r = ds[var], ref[var]
    if set(a.dims) != set(r.dims):
        raise ValueError(f"{var}: dims {a.dims} against the reference's {r.dims}")
    r = r.transpose(*a.dims)
    if a.shape != r.shape:
        raise ValueError(f"{var}: shape {a.shape} against the reference's {r.shape}")
    floor = ROUNDOFF_FLOOR.get(str(r.attrs.get("units", "")), 0.0)
    a, r = np.asarray(a.values, dtype=float), np.asarray(r.values, dtype=float)
    if not np.isfinite(r).any():
        return None
    return a, r, floor


def _column_error(ds: xr.Dataset, ref: xr.Dataset, name: str) -> float | None:
    """max over wavenumbers k of max |A_k − A_ref,k| / max A_ref,k, A_k = √(S_k ΔΩ_k)."""
    pair = _values(ds, ref, f"{name}_psd")
    if pair is None or "wavenumber_width" not in ref.data_vars:
        return None
    dims = ds[f"{name}_psd"].dims
    w = np.asarray(ref["wavenumber_width"].values, dtype=float)
    w = w.reshape((-1,) + (1,) * (len(dims) - 1))
    a, r = (np.sqrt(np.maximum(x, 0.0) * w) for x in pair[:2])
    floor = ROUNDOFF_FLOOR.get(str(ds[name].attrs.get("units", "")), 0.0) \
        if name in ds.data_vars else 0.0
    k = dims.index("wavenumber")
    a, r = np.moveaxis(a, k, 0), np.moveaxis(r, k, 0)
    errors = [_norm_error(a[i], r[i], "max", floor) for i in range(a.shape[0])]
    return math.nan if all(math.isnan(e) for e in errors) else float(np.nanmax(errors))


def relative_errors(ds: xr.Dataset, ref: xr.Dataset, names=STANDARD_RESPONSES) -> dict:
    """Relative errors of every standard response of ``ds`` against ``ref``.

    For each response ``<name>`` present in both: ``<name>_err_mean_max`` =
    max |y − y_ref| / max |y_ref| over time and elements, ``<name>_err_mean_rms`` = RMS of
    y − y_ref / RMS of y_ref over time and elements, with y the mean ``<name>``; the same
    with σ (``<name>_std``) as ``_err_std_max`` and ``_err_std_rms`` where both have σ.
    NaN entries (e.g. car bodies of axle loads) are left out; where the reference's
    largest |value| is below :data:`ROUNDOFF_FLOOR` of its unit (zero to round-off, e.g.
    by symmetry) the error is NaN.  Where both hold the
    evolutionary PSD ``<name>_psd`` (PEM), ``<name>_err_column_max`` is the largest over
    the wavenumbers Ω_k of the same max-norm error of the pseudo-response amplitude
    A_k = √(S_y(Ω_k, t) ΔΩ_k) = √(Σ_p |ỹ_pk(t)|²) (wavenumbers whose reference amplitude
    is below the floor left out).

    Parameters
    ----------
    ds, ref : xarray.Dataset
        Results of the same case and time grid (``modaltsb.run``), ``ref`` the reference.
    names : sequence of str
        Responses to compare (default: all standard responses).

    Returns
    -------
    dict
        Variable name → relative error [1], in the order of ``names`` and
        :data:`ERROR_SUFFIXES`.

    Raises
    ------
    ValueError
        When the time grids or a response's dims differ.
    """
    if "time" in ds.coords and "time" in ref.coords:
        t, t_ref = np.asarray(ds.time.values, float), np.asarray(ref.time.values, float)
        if t.shape != t_ref.shape or not np.allclose(t, t_ref, rtol=0, atol=1e-9):
            raise ValueError(f"the time grids differ ({t.size} and {t_ref.size} times): "
                             "compare runs with the same analysis.dt and duration")
    out = {}
    for name in names:
        for suffix, (stat, norm) in ERROR_SUFFIXES.items():
            pair = _values(ds, ref, name if stat == "mean" else f"{name}_std")
            if pair is not None:
                a, r, floor = pair
                out[name + suffix] = _norm_error(a, r, norm, floor)
        col = _column_error(ds, ref, name)
        if col is not None:
            out[name + COLUMN_SUFFIX] = col
    return out


# --------------------------------------------------------------------------- measuring
def _read_hwm() -> float | None:
    """Peak resident set of this process since the last reset [B] (None off Linux)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        return None
    return None


def _reset_hwm() -> bool:
    """Reset the peak resident set to the current one (Linux ``clear_refs`` 5)."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


@dataclass(frozen=True)
class Measured:
    """What :func:`measure` returns.

    Attributes
    ----------
    result : object
        The return value of the function measured.
    wall_time : float
        Wall time [s].
    peak_memory : float
        Peak resident memory [B]: of this process during the call where the peak can be
        reset (Linux), else the largest resident set of the process so far.
    own_peak : bool
        Whether ``peak_memory`` is the call's own peak (Linux ``VmHWM`` after a reset).
    """

    result: object
    wall_time: float
    peak_memory: float
    own_peak: bool


def measure(fn: Callable[[], object]) -> Measured:
    """Call ``fn()`` and measure its wall time and peak resident memory.

    The peak is that of this process (Linux: ``/proc/self/status`` VmHWM after resetting
    it through ``/proc/self/clear_refs``); worker processes that ``fn`` forks are not
    counted.

    Parameters
    ----------
    fn : callable
        Called without arguments (e.g. ``lambda: modaltsb.run(case)``).

    Returns
    -------
    Measured
        The result, wall time [s] and peak memory [B].
    """
    own = _reset_hwm()
    t0 = time.perf_counter()
    result = fn()
    wall = time.perf_counter() - t0
    peak = _read_hwm() if own else None
    if peak is None:
        own = False
        scale = 1.0 if sys.platform == "darwin" else 1024.0
        peak = float(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * scale
    return Measured(result, wall, peak, own)


class _ModeCount(MutableMapping):
    """A cache that passes everything to ``inner`` and notes the system modes it sees."""

    def __init__(self, inner: MutableMapping):
        self.inner, self.n_modes = inner, None

    def _note(self, value):
        from modaltsb.reduction.system_modes import ModalStructure

        if isinstance(value, ModalStructure):
            self.n_modes = value.n_modes
        return value

    def __getitem__(self, key):
        return self._note(self.inner[key])

    def __setitem__(self, key, value):
        self.inner[key] = self._note(value)

    def __delitem__(self, key):
        del self.inner[key]

    def __iter__(self):
        return iter(self.inner)

    def __len__(self):
        return len(self.inner)


def _pem_subset(case: Case, wavenumbers: int) -> dict:
    """Overrides of the stratified wavenumber subset of a PEM comparison."""
    from modaltsb.run import response_names

    if case.analysis.method != "pem":
        raise ConvergenceInputError(f"wavenumbers = {wavenumbers}: the wavenumber subset "
                                    "applies to analysis.method = 'pem' (got "
                                    f"{case.analysis.method!r})")
    if not (isinstance(wavenumbers, (int, np.integer)) and wavenumbers >= 2):
        raise ConvergenceInputError(f"wavenumbers = {wavenumbers!r}: an integer >= 2")
    names = sorted(n for n in response_names(case) if n in STANDARD_RESPONSES)
    return {"irregularity.grid": "log_wavelength", "irregularity.max_spacing": 0.0,
            "irregularity.n_wavenumbers": int(wavenumbers), "output.psd": names,
            "output.psd_every": 1}


def _sweep(cutoff_hz, n_modes, system_cutoff_hz) -> tuple[str, list]:
    given = {k: v for k, v in (("cutoff_hz", cutoff_hz), ("n_modes", n_modes),
                               ("system_cutoff_hz", system_cutoff_hz)) if v is not None}
    if len(given) != 1:
        raise ConvergenceInputError("give exactly one of cutoff_hz, n_modes and "
                                    f"system_cutoff_hz (got {', '.join(given) or 'none'})")
    (kind, values), = given.items()
    values = list(np.atleast_1d(values).tolist())
    if not values:
        raise ConvergenceInputError(f"{kind}: at least one truncation")
    for v in values:
        ok = (isinstance(v, int) and v >= 0) if kind == "n_modes" else \
            (isinstance(v, (int, float)) and v > 0)
        if not ok:
            what = "integers >= 0" if kind == "n_modes" else "numbers > 0 (inf allowed)"
            raise ConvergenceInputError(f"{kind} = {v!r}: the truncations are {what}")
    if len(set(values)) != len(values):
        raise ConvergenceInputError(f"{kind} = {values}: a truncation is repeated")
    return kind, values


@dataclass(frozen=True)
class ConvergencePlan:
    """The validated runs of a convergence check (:func:`plan`).

    Attributes
    ----------
    kind : str
        The truncation swept (a key of :data:`TRUNCATIONS`).
    values : list
        The truncations compared, coarsest first [Hz or 1] (n_modes = 0, all modes, last).
    reference : str
        ``"none"`` or ``"finest"``.
    reference_value : float or None
        The truncation of the reference for ``"finest"`` (None for ``"none"``).
    reference_case : Case
        The case of the reference run.
    cases : list of Case
        The case of each truncation, in the order of ``values``.
    """

    kind: str
    values: list
    reference: str
    reference_value: float | None
    reference_case: Case
    cases: list


def plan(case: Case, cutoff_hz=None, n_modes=None, system_cutoff_hz=None,
         reference: str = "none", wavenumbers: int | None = None) -> ConvergencePlan:
    """The cases of a convergence check, validated, before anything is run.

    Parameters
    ----------
    case : Case
        The case (its analysis method, train, structure and time grid are kept).
    cutoff_hz, n_modes, system_cutoff_hz : sequence, optional
        Exactly one: the truncations swept (:func:`truncation_overrides`).
    reference : {"none", "finest"}
        The reference (:func:`reference_overrides`).
    wavenumbers : int, optional
        PEM only: compare on this many wavenumbers (a log-wavelength grid over the case's
        band, the same in every run).

    Returns
    -------
    ConvergencePlan
        The reference's own value left out of the truncations for ``"finest"``.

    Raises
    ------
    ConvergenceInputError
        Bad arguments.
    CaseError
        Overrides the case refuses.
    """
    kind, values = _sweep(cutoff_hz, n_modes, system_cutoff_hz)
    if case.track.kind == "rigid":
        raise ConvergenceInputError("track.kind = 'rigid': there is no structure to "
                                    "truncate")
    ref_over = reference_overrides(kind, values, reference)
    ref_value = None
    if reference == "finest":
        if len(values) < 2:
            raise ConvergenceInputError("reference = 'finest' needs at least two "
                                        f"truncations (got {kind} = {values})")
        ref_value = _finest(kind, values)
        values = [v for v in values if v != ref_value]
    common = {} if wavenumbers is None else _pem_subset(case, wavenumbers)
    order = sorted(values, key=lambda v: math.inf if (kind == "n_modes" and v == 0) else v)
    return ConvergencePlan(
        kind, order, reference, ref_value, case.replace({**common, **ref_over}),
        [case.replace({**common, **truncation_overrides(kind, v)}) for v in order])


def _run(case: Case, cache, progress) -> xr.Dataset:
    from modaltsb.run import run

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CaseWarning)   # the sweep cuts below the band
        return run(case, cache, progress=progress)


def convergence(case: Case, cutoff_hz=None, n_modes=None, system_cutoff_hz=None,
                reference: str = "none", wavenumbers: int | None = None,
                cache: MutableMapping | None = None, progress=None,
                log: Callable[[str], None] | None = None) -> xr.Dataset:
    """Run a case at several truncations and against a reference; errors per response.

    Parameters
    ----------
    case : Case
        The case: its analysis method (deterministic, PEM or Monte Carlo with the same
        samples in every run), train, structure and time grid are kept; only the
        ``[reduction]`` keys of the truncation (and, with ``wavenumbers``, the grid) change.
    cutoff_hz : sequence of float, optional
        Craig–Bampton fixed-interface mode cut-offs [Hz] (``inf``: all modes).
    n_modes : sequence of int, optional
        Fixed-interface modes kept per component [1] (0: all), with ``cutoff_hz = inf``.
    system_cutoff_hz : sequence of float, optional
        System-mode cut-offs [Hz] of the case's structure (``system_modes =
        "truncated"``).  Give exactly one of the three.
    reference : {"none", "finest"}
        The unreduced FE model on the exact stepper, or the finest truncation given (then
        left out of the ``truncation`` dim).
    wavenumbers : int, optional
        PEM: every run on the same ``wavenumbers`` cells of equal width in log wavelength
        over the case's band (one wavenumber per stratum), with the per-wavenumber
        amplitude errors ``<name>_err_column_max``.
    cache : mutable mapping, optional
        Reduced components and system modes reused across runs (a dict, or
        :class:`modaltsb.cache.DiskCache`); a dict is used when none is given.
    progress : callable, optional
        ``progress(step, n_steps)`` of each run (``modaltsb.run``).
    log : callable, optional
        Called with one line of text after each run (what ran, its time and memory).

    Returns
    -------
    xarray.Dataset
        Dim ``truncation`` (the swept values, attrs ``units`` and ``long_name``; the case
        key in the attr ``truncation_key``), variables

        - ``n_coordinates`` (truncation) [1]: structural coordinates of the time
          integration (system modes for ``system_cutoff_hz``);
        - ``wall_time`` (truncation) [s] and ``peak_memory`` (truncation) [B]: of each run
          (peak resident set of this process during the run, worker processes not
          counted);
        - ``<name>_err_mean_max``, ``<name>_err_std_max``, ``<name>_err_mean_rms``,
          ``<name>_err_std_rms`` (truncation) [1] for every standard response of the run
          (:func:`relative_errors`; the ``_std`` ones absent for deterministic runs);
        - ``<name>_err_column_max`` (truncation) [1] with ``wavenumbers``;
        - ``<name>_ref_mean_max``, ``<name>_ref_std_max`` [unit of the response]: the
          reference's max |mean| and max σ, the denominators of the errors.

        Attributes: those of a result (``case``, ``method``, provenance), ``reference``,
        ``reference_n_coordinates``, ``reference_wall_time`` [s],
        ``reference_peak_memory`` [B], ``f_max`` [Hz] (the highest frequency the run
        resolves), ``metric``, ``peak_memory_scope``.

    Raises
    ------
    ConvergenceInputError
        Bad arguments (none or several truncation lists, a repeated value, ``finest``
        with one value, rigid track, ``wavenumbers`` without PEM).
    CaseError, ModelError
        From the case checks, before any run.
    SolverError
        From a run.
    """
    from modaltsb.results import global_attrs
    from modaltsb.run import check_case

    pl = plan(case, cutoff_hz, n_modes, system_cutoff_hz, reference, wavenumbers)
    kind, values, ref_case = pl.kind, pl.values, pl.reference_case
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CaseWarning)
        run_plan = check_case(ref_case)
        for c in pl.cases:
            check_case(c)
    say = log or (lambda text: None)
    store = _ModeCount({} if cache is None else cache)
    key, units, long_name = TRUNCATIONS[kind]
    modal = kind == "system_cutoff_hz"

    def count(ds, c) -> int:
        if modal and c.reduction.system_modes == "truncated" and store.n_modes is not None:
            return int(store.n_modes)
        return int(ds.attrs.get("n_structural_coordinates", 0))

    store.n_modes = None
    m = measure(lambda: _run(ref_case, store, progress))
    ref, ref_wall, ref_peak, own = m.result, m.wall_time, m.peak_memory, m.own_peak
    ref_n = count(ref, ref_case)
    say(f"reference ({reference}): {ref_n} coordinates, {ref_wall:.1f} s, "
        f"{ref_peak / 1e6:.0f} MB")
    rows, n_coord, walls, peaks = [], [], [], []
    for v, c in zip(values, pl.cases):
        store.n_modes = None
        m = measure(lambda c=c: _run(c, store, progress))
        ds, wall, peak, own = m.result, m.wall_time, m.peak_memory, own and m.own_peak
        rows.append(relative_errors(ds, ref))
        n_coord.append(count(ds, c)); walls.append(wall); peaks.append(peak)
        say(f"{value_text(kind, v)}: {n_coord[-1]} coordinates, {wall:.1f} s, "
            f"{peak / 1e6:.0f} MB")
        del ds
    out = xr.Dataset(coords={"truncation": ("truncation", np.asarray(values),
                                            {"units": units, "long_name": long_name})})
    out["n_coordinates"] = ("truncation", np.asarray(n_coord, dtype=np.int64),
                            {"units": "1", "long_name": "structural coordinates of the "
                             "time integration"})
    out["wall_time"] = ("truncation", np.asarray(walls),
                        {"units": "s", "long_name": "wall time of the run"})
    out["peak_memory"] = ("truncation", np.asarray(peaks),
                          {"units": "B", "long_name": "peak resident memory of the run"})
    names = [n for n in rows[0]] if rows else []
    for var in names:
        stat, norm = ERROR_SUFFIXES.get(var[var.rfind("_err_"):], ("column", "max"))
        what = {"mean": "mean", "std": "standard deviation",
                "column": "pseudo-response amplitude per wavenumber"}[stat]
        out[var] = ("truncation", np.asarray([r.get(var, np.nan) for r in rows]),
                    {"units": "1", "long_name": f"relative error of the {what} "
                     f"({'largest' if norm == 'max' else 'RMS'} over time and elements)"})
    for name in STANDARD_RESPONSES:
        for stat, var in (("mean", name), ("std", f"{name}_std")):
            if f"{name}_err_{stat}_max" in out and var in ref:
                out[f"{name}_ref_{stat}_max"] = (
                    (), float(np.nanmax(np.abs(ref[var].values))),
                    {"units": ref[var].attrs.get("units", ""),
                     "long_name": f"reference: largest |{stat}| of {name}"})
    method = ref_case.analysis.method
    out.attrs.update(global_attrs(case, method))
    out.attrs.update({
        "title": f"Convergence in {key}: {out.attrs['title']}",
        "truncation_key": key,
        "reference": f"{reference}: {REFERENCES[reference]}"
                     + (f" ({value_text(kind, pl.reference_value)})"
                        if reference == "finest" else ""),
        "reference_n_coordinates": ref_n,
        "reference_wall_time": ref_wall,
        "reference_peak_memory": ref_peak,
        "f_max": float(run_plan.f_max),
        "dt": float(ref.attrs.get("dt", run_plan.dt)),
        "metric": "e_max = max over time and elements of |y - y_ref| / max over time and "
                  "elements of |y_ref|; e_rms = RMS of (y - y_ref) / RMS of y_ref over time "
                  "and elements; y the mean, or sigma (_std)"
                  + ("; deterministic run: the mean is the time history, sigma is absent"
                     if method == "deterministic" else ""),
        "peak_memory_scope": ("peak resident set of this process during each run (Linux "
                              "VmHWM, reset before the run); worker processes not counted"
                              if own else "largest resident set of this process so far "
                              "(ru_maxrss; the per-run peak was not available)"),
    })
    if wavenumbers is not None:
        out.attrs["wavenumbers"] = (f"{wavenumbers} wavenumbers, log_wavelength grid over "
                                    f"{case.irregularity.wavelength_min:g}-"
                                    f"{case.irregularity.wavelength_max:g} m, the same in "
                                    "every run; column errors on the amplitude "
                                    "sqrt(sum over components of |pseudo response|^2)")
    return out


# --------------------------------------------------------------------------- table
def _cell(x: float) -> str:
    return "ref≈0" if np.isnan(x) else f"{x:.2e}"


def _label(ds: xr.Dataset, v) -> str:
    units = ds.truncation.attrs.get("units", "")
    if ds.attrs.get("truncation_key") == "reduction.n_modes" and v == 0:
        return "all"
    text = f"{v:g}" + ("" if units in ("", "1") else f" {units}")
    f_max = ds.attrs.get("f_max")
    below = units == "Hz" and f_max is not None and v < float(f_max)
    return text + ("*" if below else "")


def convergence_table(ds: xr.Dataset, format: str = "text") -> str:
    """The convergence result as a table: responses by truncations.

    One row per response and statistic (mean, σ; the column errors of PEM subsets) with
    the max-norm error of each truncation, then the coordinates, wall time and peak
    memory; the header names the key, the reference and the metric.

    Parameters
    ----------
    ds : xarray.Dataset
        A result of :func:`convergence`.
    format : {"text", "markdown"}
        Aligned plain text or a Markdown table.

    Returns
    -------
    str
        The table (lines ending in newlines).

    Raises
    ------
    ValueError
        An unknown format, or a dataset without a ``truncation`` dim.
    """
    if format not in ("text", "markdown"):
        raise ValueError(f"format = {format!r}: allowed 'text', 'markdown'")
    if "truncation" not in ds.dims:
        raise ValueError("not a convergence result (no truncation dim)")
    heads = [_label(ds, v) for v in ds.truncation.values.tolist()]
    rows = []
    for name in STANDARD_RESPONSES:
        for suffix, what in (("_err_mean_max", "mean"), ("_err_std_max", "σ"),
                             (COLUMN_SUFFIX, "columns")):
            if name + suffix in ds:
                rows.append((name, what, [_cell(x) for x in ds[name + suffix].values]))
    rows.append(("coordinates", "", [str(int(n)) for n in ds.n_coordinates.values]))
    rows.append(("wall time [s]", "", [f"{t:.1f}" for t in ds.wall_time.values]))
    rows.append(("peak memory [MB]", "", [f"{m / 1e6:.0f}" for m in ds.peak_memory.values]))
    a = ds.attrs
    notes = [f"convergence in {a.get('truncation_key', '?')} ({a.get('method', '')}); "
             f"reference: {a.get('reference', '?')}: {a.get('reference_n_coordinates', '?')} "
             f"coordinates, {float(a.get('reference_wall_time', math.nan)):.1f} s, "
             f"{float(a.get('reference_peak_memory', math.nan)) / 1e6:.0f} MB",
             "error: max over time and elements of |y - y_ref| / max of |y_ref| (mean: the "
             "time history of a deterministic run; σ: the standard deviation)"]
    if any(h.endswith("*") for h in heads):
        notes.append(f"* below the highest frequency the run resolves, "
                     f"f_max = {float(a['f_max']):.4g} Hz")
    if any("ref≈0" in c for _, _, cells in rows for c in cells):
        notes.append("ref≈0: the reference stays below the round-off floor of its unit "
                     "(zero, e.g. by symmetry): no relative error")
    if "wavenumbers" in a:
        notes.append(f"PEM on {a['wavenumbers']}")
    if format == "markdown":
        lines = ["| response | statistic | " + " | ".join(heads) + " |",
                 "|---|---|" + "---|" * len(heads)]
        lines += [f"| {n} | {w} | " + " | ".join(c) + " |" for n, w, c in rows]
        return "\n".join(lines + [""] + [f"{n}." if not n.endswith(".") else n
                                          for n in notes]) + "\n"
    width = max(9, *(len(h) for h in heads))
    lines = [f"# {n}" for n in notes]
    lines.append(f"{'response':22s} {'':8s}" + "".join(f" {h:>{width}s}" for h in heads))
    lines += [f"{n:22s} {w:8s}" + "".join(f" {c:>{width}s}" for c in cells)
              for n, w, cells in rows]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- command line
_EXAMPLE = """examples:
  modaltsb convergence case.toml --cutoff 50,100,200,400 -o conv.nc
  modaltsb convergence --set bridge.n_spans=1 --modes 5,10,20,0 --reference finest
  modaltsb convergence case.toml --set analysis.method=pem --cutoff 100,200 --wavenumbers 8
  modaltsb plot conv.nc -o figures           error against coordinates (convergence.png)

Truncations: --cutoff sweeps the Craig-Bampton fixed-interface (component) mode cut-off
reduction.cutoff_hz [Hz]; --modes the fixed-interface modes per component
reduction.n_modes (with cutoff_hz = inf; 0 keeps all); --system-cutoff the system-mode
cut-off reduction.system_cutoff_hz [Hz] of the case's structure. The reference is the
unreduced FE model (--reference none, the default) or the finest truncation given
(--reference finest). Exit status: 0 done, 2 bad input, 1 a run failed."""


def _floats(text: str) -> list:
    try:
        out = [float(x) for x in text.replace(" ", "").split(",") if x]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of "
                                         "numbers, e.g. 50,100,200") from None
    return [int(x) if x.is_integer() else x for x in out]


def _ints(text: str) -> list:
    try:
        return [int(x) for x in text.replace(" ", "").split(",") if x]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a comma-separated list of "
                                         "integers, e.g. 5,10,20") from None


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``convergence`` verb to the command line's subparsers.

    Parameters
    ----------
    subparsers : argparse._SubParsersAction
        From ``ArgumentParser.add_subparsers``.

    Returns
    -------
    argparse.ArgumentParser
        The verb's parser (:func:`main` runs its arguments).
    """
    p = subparsers.add_parser(
        "convergence", help="errors of reduced models against a reference, per response",
        description="Run a case at several mode truncations and against a reference "
                    "(the unreduced FE model, or the finest truncation) and print the "
                    "relative error of the mean and of sigma of every standard response, "
                    "with the coordinates, time and memory of each run "
                    "(docs/convergence.md).",
        epilog=_EXAMPLE, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="show the traceback of an error")
    p.add_argument("case", nargs="?", metavar="CASE",
                   help="TOML case file (default: the embedded default case)")
    p.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="override a case key (repeatable)")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--cutoff", type=_floats, metavar="LIST",
                   help="fixed-interface mode cut-offs [Hz], e.g. 50,100,200 (inf: all)")
    g.add_argument("--modes", type=_ints, metavar="LIST",
                   help="fixed-interface modes per component, e.g. 5,10,20 (0: all)")
    g.add_argument("--system-cutoff", type=_floats, metavar="LIST",
                   help="system-mode cut-offs [Hz], e.g. 100,200,300")
    p.add_argument("--reference", choices=tuple(REFERENCES), default="none",
                   help="none: the unreduced FE model (default); finest: the finest "
                        "truncation given")
    p.add_argument("--wavenumbers", type=int, metavar="K",
                   help="PEM: compare on K wavenumbers (log-wavelength grid over the band), "
                        "column by column too")
    p.add_argument("-o", "--output", metavar="OUT.nc",
                   help="write the convergence dataset (modaltsb plot draws it)")
    p.add_argument("--force", action="store_true",
                   help="overwrite an existing file; run despite the memory estimate")
    p.add_argument("--cache", metavar="DIR", help="keep reduced components in this folder")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no estimate and no per-run lines on standard error")
    return p


def _estimate_lines(pl: ConvergencePlan, force: bool) -> list[str]:
    """The estimated cost of every run; refuse when one would exceed the memory."""
    from modaltsb.estimate import available_memory, estimate, format_bytes, format_seconds

    key, units, _ = TRUNCATIONS[pl.kind]
    avail = available_memory()
    lines, total = [], 0.0
    for label, c in [("reference", pl.reference_case)] + [
            (value_text(pl.kind, v), c) for v, c in zip(pl.values, pl.cases)]:
        est = estimate(c)
        total += est.time_s
        lines.append(f"  {label}: about {format_seconds(est.time_s)}, "
                     f"{format_bytes(est.memory)}")
        if est.memory > avail and not force:
            raise ConvergenceInputError(
                f"the run {label} would need about {format_bytes(est.memory)} of memory "
                f"(an estimate, modaltsb describe) and this machine has "
                f"{format_bytes(avail)} available: use a smaller case, another reference "
                "(--reference finest) or --force")
    lines.insert(0, f"modaltsb: convergence: {len(pl.cases) + 1} runs, about "
                    f"{format_seconds(total)} in all (estimates, docs/getting-started.md):")
    return lines


def _execute(args) -> int:
    from modaltsb.results import check_output_path, write_netcdf

    kw = {"cutoff_hz": args.cutoff, "n_modes": args.modes,
          "system_cutoff_hz": args.system_cutoff}
    case = load_case(args.case, args.overrides)
    if args.output:
        check_output_path(args.output, args.force)
    cache = None
    if args.cache:
        from modaltsb.cache import DiskCache
        cache = DiskCache(args.cache)
    pl = plan(case, reference=args.reference, wavenumbers=args.wavenumbers, **kw)
    lines = _estimate_lines(pl, args.force)
    if not args.quiet:
        for line in lines:
            print(line, file=sys.stderr, flush=True)
    log = None if args.quiet else \
        (lambda text: print(f"modaltsb: convergence: {text}", file=sys.stderr, flush=True))
    ds = convergence(case, reference=args.reference, wavenumbers=args.wavenumbers,
                     cache=cache, log=log, **kw)
    sys.stdout.write(convergence_table(ds))
    if args.output:
        print(f"# wrote {write_netcdf(ds, args.output, overwrite=args.force)}")
    return 0


def main(args) -> int:
    """Run the ``convergence`` verb on parsed arguments (:func:`add_parser`).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed arguments of the verb.

    Returns
    -------
    int
        Exit status: 0 done (the table on standard output), 2 bad input (one line on
        standard error, before any run), 1 a run that failed; ``--debug`` adds the
        traceback.
    """
    try:
        return _execute(args)
    except (ConvergenceInputError, CaseError, ModelError, OutputPathError) as exc:
        code, text, error = 2, f"error: {exc}", exc
    except SolverError as exc:
        code, text, error = 1, f"run failed: {exc}", exc
    except MemoryError as exc:
        code, text, error = 1, ("out of memory (modaltsb describe estimates the memory of "
                                "a case)"), exc
    except OSError as exc:
        code, text, error = 1, f"error: {exc}", exc
    if getattr(args, "debug", False):
        traceback.print_exception(error)
    print(f"modaltsb: {' '.join(text.split())}", file=sys.stderr, flush=True)
    return code


def _standalone(argv: list[str] | None = None) -> int:
    """``python -m modaltsb.convergence ARGS``: the verb without the rest of the CLI."""
    p = argparse.ArgumentParser(prog="modaltsb")
    add_parser(p.add_subparsers(dest="verb", required=True))
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        args = p.parse_args(["convergence", *argv])
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 2
    return main(args)


if __name__ == "__main__":                    # pragma: no cover
    raise SystemExit(_standalone())
