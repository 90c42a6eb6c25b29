"""The summary a sweep keeps of each point's result.

For every standard response ``<name>`` (``docs/results.md``: the result's variables along
``time`` other than the ``_std`` ones), with ``x(t)`` the response of a deterministic run,
``m(t)`` and ``σ(t)`` the mean and standard deviation of a PEM or Monte Carlo run:

========================  ==============================  ==============================
variable                  deterministic                   PEM / Monte Carlo
========================  ==============================  ==============================
``<name>_max``            max_t |x(t)|                    max_t (|m(t)| + k σ(t)), the run's
``<name>_peak``           —                               the run's expected peak
``<name>_mean_max``       —                               max_t |m(t)|
``<name>_std_max``        —                               max_t σ(t)
========================  ==============================  ==============================

each along the response's own dims (``span``, ``wheelset``, ``side``, ``car``), plus
``static_wheel_load`` and the verdicts of :func:`modaltsb.post.verdicts.verdict_records`
along a ``verdict`` dim (:func:`verdict_summary`: value, limit, utilization and status of
each check, e.g. ``deck_acceleration girder_acc_z_max``, the EN 1990 deck acceleration
filtered as the clause asks).  Responses that do not apply (the car body of an axle-load train:
NaN at every time) give NaN.  With ``keep_time`` the time histories (``<name>`` and, for
random runs, ``<name>_std``) are kept as well.
"""

from __future__ import annotations

import warnings
from collections import Counter

import numpy as np
import xarray as xr

__all__ = ["summarize", "response_names_of", "verdict_summary", "SUMMARY_SUFFIXES"]

#: Summary variables of each response, by method.
SUMMARY_SUFFIXES = {"deterministic": ("_max",),
                    "pem": ("_max", "_peak", "_mean_max", "_std_max"),
                    "monte_carlo": ("_max", "_peak", "_mean_max", "_std_max")}

#: Variables passed through unchanged.
_PASSED = ("static_wheel_load",)


def response_names_of(ds: xr.Dataset) -> list[str]:
    """The standard responses in a result: variables along ``time``, not ``_std``.

    Parameters
    ----------
    ds : xarray.Dataset
        A result of :func:`modaltsb.run`.

    Returns
    -------
    list of str
        Names in the result's order.
    """
    return [str(n) for n, da in ds.data_vars.items()
            if "time" in da.dims and not str(n).endswith("_std")]


def _abs_max(da: xr.DataArray) -> xr.DataArray:
    with warnings.catch_warnings():                 # all-NaN responses stay NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        return abs(da).max("time", skipna=True)


def _with(da: xr.DataArray, units: str | None, long_name: str,
          cell_methods: str) -> xr.DataArray:
    da = da.copy()
    da.attrs = {"long_name": long_name, "cell_methods": cell_methods}
    if units is not None:
        da.attrs["units"] = units
    return da


def verdict_label(check: str, statistic: str) -> str:
    """The ``verdict`` coordinate of a record: the check, and the statistic's variable
    where the statistic names one (PEM and Monte Carlo: ``<name>_max`` or ``_peak``)."""
    head = statistic.split(":")[0].strip()
    return f"{check} {head}" if ":" in statistic and " " not in head else check


def verdict_summary(ds: xr.Dataset) -> dict:
    """The verdicts of a result as variables along a ``verdict`` dim.

    Parameters
    ----------
    ds : xarray.Dataset
        A result of :func:`modaltsb.run`.

    Returns
    -------
    dict of str to xarray.DataArray
        ``verdict_value`` (the value found, in the units of the ``verdict_units``
        coordinate), ``verdict_limit``, ``verdict_utilization`` (value over limit [1]) and
        ``verdict_status`` (``pass``, ``fail``, …); empty when the result gives no verdicts.
    """
    from modaltsb.post.verdicts import verdict_records
    rows = verdict_records(ds)
    if not rows:
        return {}
    labels, seen = [], Counter()
    for r in rows:
        label = verdict_label(r.check, r.statistic)
        seen[label] += 1
        labels.append(label if seen[label] == 1 else f"{label} ({seen[label]})")
    coords = {"verdict": ("verdict", np.array(labels, dtype=object),
                          {"long_name": "check against a standard's limit (docs/verdicts.md)"}),
              "verdict_units": ("verdict", np.array([r.units for r in rows], dtype=object),
                                {"long_name": "units of verdict_value and verdict_limit"}),
              "verdict_statistic": ("verdict", np.array([r.statistic for r in rows],
                                                        dtype=object),
                                    {"long_name": "the statistic the check reads"}),
              "verdict_comparison": ("verdict", np.array([r.comparison for r in rows],
                                                         dtype=object),
                                     {"long_name": "how the value must compare with the "
                                                   "limit to pass"})}
    def var(values, attrs):
        return xr.DataArray(np.asarray(values), dims="verdict", coords=coords, attrs=attrs)
    return {
        "verdict_value": var([r.value for r in rows], {
            "long_name": "value found by the check (units: verdict_units)"}),
        "verdict_limit": var([r.limit for r in rows], {
            "long_name": "limit of the check (units: verdict_units)"}),
        "verdict_utilization": var([r.utilization for r in rows], {
            "long_name": "value over limit", "units": "1"}),
        "verdict_status": var(np.array([r.status for r in rows], dtype=object), {
            "long_name": "pass or fail against the limit"}),
    }


def summarize(ds: xr.Dataset, keep_time: bool = False) -> xr.Dataset:
    """The per-point summary of one run's result (module docstring).

    Parameters
    ----------
    ds : xarray.Dataset
        A result of :func:`modaltsb.run` (its ``method`` attribute says which).
    keep_time : bool
        Also keep the time histories along ``time``.

    Returns
    -------
    xarray.Dataset
        The summary variables with units, ``long_name`` and ``cell_methods``; the run's
        non-time coordinates; the run's attributes.

    Raises
    ------
    ValueError
        When ``ds`` has no ``method`` attribute of a run.
    """
    method = ds.attrs.get("method")
    if method not in SUMMARY_SUFFIXES:
        raise ValueError(f"a result of modaltsb.run has method deterministic, pem or "
                         f"monte_carlo in its attributes (got {method!r})")
    random = method != "deterministic"
    out = {}
    for name in response_names_of(ds):
        x = ds[name]
        units, what = x.attrs.get("units"), x.attrs.get("long_name", name)
        if not random:
            out[f"{name}_max"] = _with(_abs_max(x), units, f"max over time of |{what}|",
                                       "time: maximum_absolute_value")
            continue
        for stat in ("_max", "_peak"):               # the run's own statistics
            if f"{name}{stat}" in ds:
                out[f"{name}{stat}"] = ds[f"{name}{stat}"].copy()
        out[f"{name}_mean_max"] = _with(_abs_max(x), units,
                                        f"max over time of |mean| of {what}",
                                        "time: maximum_absolute_value realization: mean")
        out[f"{name}_std_max"] = _with(
            ds[f"{name}_std"].max("time"), units,
            f"max over time of the standard deviation of {what}",
            "realization: standard_deviation time: maximum")
    for name in _PASSED:
        if name in ds:
            out[name] = ds[name].copy()
    out.update(verdict_summary(ds))
    if keep_time:
        for name in response_names_of(ds):
            out[name] = ds[name].copy()
            if f"{name}_std" in ds:
                out[f"{name}_std"] = ds[f"{name}_std"].copy()
    return xr.Dataset(out, attrs=dict(ds.attrs))
