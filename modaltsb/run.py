"""``modaltsb.run(case) -> xarray.Dataset``: one pure function of a picklable case.

Dispatches on ``analysis.method``; the result carries the whole case (TOML) in its
``case`` attribute, so it can be re-run.
"""

from __future__ import annotations

from typing import MutableMapping

import xarray as xr

from modaltsb.case import Case
from modaltsb.errors import CaseError

__all__ = ["run", "critical_speed"]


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
        Before any work starts, for input that cannot be run.
    SolverError
        When the integration goes numerically wrong (the message says where and when).
    """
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
    import numpy as np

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
