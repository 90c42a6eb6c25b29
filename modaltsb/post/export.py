"""Tables of a result for reports: CSV files or one Excel workbook, through pandas
(``modaltsb export OUT.nc --format csv|xlsx [-o PATH] [--time]``, ``docs/verdicts.md``).

The case summary, the verdicts and the summary of every standard response
(:mod:`modaltsb.post.report`), and on request the time histories, one tidy table per
response family (one row per time and element, one column per variable: the mean and, for
random results, ``<name>_std``).  Headers carry the units, ``girder_acc_z [m s-2]``.
xlsx needs openpyxl (``pip install modaltsb[xlsx]``), imported only then.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import xarray as xr

from modaltsb.post.report import case_summary, summary_table, verdict_table

__all__ = ["EXPORT_FORMATS", "FAMILIES", "export", "time_table"]

#: Formats of :func:`export`.
EXPORT_FORMATS = ("csv", "xlsx")

#: Response families of the time-history tables: family → standard responses.
FAMILIES = {
    "girder": ("girder_disp_z", "girder_disp_y", "girder_acc_z", "girder_acc_y"),
    "rail": ("rail_disp_z", "rail_disp_y"),
    "slab": ("slab_disp_z",),
    "pier": ("pier_disp_y",),
    "carbody": ("carbody_acc_z", "carbody_acc_y"),
    "wheel": ("wheel_force_z", "wheel_force_y", "wheel_rail_offset_y",
              "derailment_coefficient", "offload_factor"),
}

#: Rows of one Excel worksheet (the format's limit, header included).
EXCEL_MAX_ROWS = 1_048_576


def _header(ds: xr.Dataset, name: str) -> str:
    units = ds[name].attrs.get("units") if name in ds.variables else None
    return f"{name} [{units}]" if units else name


def time_table(ds: xr.Dataset, family: str) -> pd.DataFrame | None:
    """The time histories of one response family as a tidy table.

    Parameters
    ----------
    ds : xarray.Dataset
        A result.
    family : str
        A key of :data:`FAMILIES`.

    Returns
    -------
    pandas.DataFrame or None
        Columns ``time [s]``, the element coordinates (``span``; ``car``, ``car_name``;
        ``wheelset``, ``wheelset_car``, ``wheelset_in_car``, ``side``; …) and one column
        per variable with its units (the mean ``<name>``, and ``<name>_std`` for random
        results), one row per time and element; None when the result holds none of the
        family's responses.
    """
    if family not in FAMILIES:
        raise ValueError(f"family = {family!r}: allowed families are {', '.join(FAMILIES)}")
    names = []
    for n in FAMILIES[family]:
        if n in ds and "time" in ds[n].dims:
            names.append(n)
            if f"{n}_std" in ds:
                names.append(f"{n}_std")
    if not names:
        return None
    sub = ds[names]
    dims = [d for d in ds[names[0]].dims if d != "time"]
    sub = sub.drop_vars([c for c in sub.coords if set(sub[c].dims) - set(dims) - {"time"}])
    df = sub.to_dataframe(dim_order=["time"] + dims).reset_index()
    front = ["time"] + dims + [c for c in df.columns if c not in names and c != "time"
                               and c not in dims]
    df = df[front + names]
    return df.rename(columns={c: _header(ds, c) for c in df.columns})


def _tables(ds: xr.Dataset, time_histories: bool, comfort: str) -> dict[str, pd.DataFrame]:
    tables = {"case": pd.DataFrame(case_summary(ds), columns=["item", "value"]),
              "verdicts": verdict_table(ds, comfort),
              "summary": summary_table(ds)}
    if time_histories:
        for family in FAMILIES:
            df = time_table(ds, family)
            if df is not None:
                tables[f"time_{family}"] = df
    return tables


def export(ds: xr.Dataset, path, format: str = "csv", time_histories: bool = False,
           comfort: str = "good") -> list[Path]:
    """Write the tables of a result as CSV files or as one Excel workbook.

    Parameters
    ----------
    ds : xarray.Dataset
        A result of :func:`modaltsb.run` or :func:`modaltsb.open_result`.
    path : path-like
        ``csv``: the stem of the files (a trailing ``.csv`` is dropped):
        ``<stem>_case.csv``, ``<stem>_verdicts.csv``, ``<stem>_summary.csv`` and with
        ``time_histories`` ``<stem>_time_<family>.csv``.  ``xlsx``: the workbook (``.xlsx``
        is appended if missing), sheets ``case``, ``verdicts``, ``summary`` and
        ``time_<family>``.  Existing files are replaced; missing folders are created.
    format : {"csv", "xlsx"}
        File format.
    time_histories : bool
        Also write the time histories, one table per response family (:func:`time_table`).
    comfort : {"very good", "good", "acceptable"}
        Required level of comfort of the verdicts (EN 1990 A2 Table A2.9).

    Returns
    -------
    list of pathlib.Path
        The files written.

    Raises
    ------
    ValueError
        An unknown format; a time-history sheet longer than Excel's 1 048 576 rows.
    ImportError
        ``xlsx`` without openpyxl (the message names ``pip install modaltsb[xlsx]``).
    """
    if format not in EXPORT_FORMATS:
        raise ValueError(f"format = {format!r}: allowed formats are "
                         f"{', '.join(EXPORT_FORMATS)}")
    path = Path(path).expanduser()
    if format == "xlsx":
        try:
            import openpyxl  # noqa: F401
        except ImportError:
            raise ImportError("xlsx export needs openpyxl: pip install modaltsb[xlsx] (or "
                              "pip install openpyxl), or use --format csv") from None
    tables = _tables(ds, time_histories, comfort)
    if format == "csv":
        stem = path.with_suffix("") if path.suffix.lower() == ".csv" else path
        stem.parent.mkdir(parents=True, exist_ok=True)
        out = []
        for name, df in tables.items():
            p = stem.parent / f"{stem.name}_{name}.csv"
            df.to_csv(p, index=False)
            out.append(p)
        return out
    if path.suffix.lower() != ".xlsx":
        path = path.with_name(path.name + ".xlsx")
    for name, df in tables.items():
        if len(df) + 1 > EXCEL_MAX_ROWS:
            raise ValueError(f"sheet {name!r} would hold {len(df) + 1} rows, more than "
                             f"Excel's {EXCEL_MAX_ROWS}: export the time histories with "
                             "format='csv'")
    path.parent.mkdir(parents=True, exist_ok=True)
    with pd.ExcelWriter(path, engine="openpyxl") as writer:
        for name, df in tables.items():
            df.to_excel(writer, sheet_name=name, index=False)
    return [path]
