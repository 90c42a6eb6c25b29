"""Reports of a result: the case summary, the summary of every standard response and the
verdicts against the standards, as text, Markdown, CSV or one self-contained HTML page
(``modaltsb report OUT.nc --format …``, ``docs/verdicts.md``).

The tables are built once (:func:`case_summary`, :func:`summary_table`,
:func:`verdict_table`, pandas DataFrames that :mod:`modaltsb.post.export` writes too) and
rendered by :func:`report`.  The HTML page inlines its CSS and its figures (PNG as base64
``data:`` URIs, from :func:`modaltsb.post.plots.plot`, imported only then): one file that
opens in any browser, with nothing beside it.
"""

from __future__ import annotations

import base64
import html
import math
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from modaltsb.post.verdicts import result_case, verdicts

__all__ = ["FORMATS", "STANDARD_RESPONSES", "report", "case_summary", "summary_table",
           "verdict_table", "figure_responses"]

#: Output formats of :func:`report`.
FORMATS = ("text", "markdown", "csv", "html")

#: The standard responses (``docs/results.md``), in the order of the tables.
STANDARD_RESPONSES = ("girder_disp_z", "girder_disp_y", "girder_acc_z", "girder_acc_y",
                      "rail_disp_z", "rail_disp_y", "slab_disp_z", "pier_disp_y",
                      "carbody_acc_z", "carbody_acc_y", "wheel_force_z", "wheel_force_y",
                      "wheel_rail_offset_y", "derailment_coefficient", "offload_factor")

#: Columns of the verdict table, in order.
VERDICT_COLUMNS = ("check", "quantity", "statistic", "location", "value", "limit", "units",
                   "utilization", "status", "grade", "source", "filter", "note")

#: Significant digits of the numbers in the rendered tables.
DIGITS = 6

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 2em;
       color: #1a1a1a; max-width: 1400px; }
h1 { font-size: 1.45em; } h2 { font-size: 1.2em; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.86em; }
th, td { border: 1px solid #c8c8c8; padding: 0.25em 0.55em; text-align: left;
         vertical-align: top; }
th { background: #eef1f5; }
td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td.pass { background: #e3f4e1; color: #14501a; font-weight: 600; }
td.fail { background: #fbe2e0; color: #8a1410; font-weight: 600; }
p.note { color: #6b4e00; background: #fff6d6; padding: 0.5em; border: 1px solid #e8d48a; }
figure { display: inline-block; margin: 0.5em; vertical-align: top; }
figure img { max-width: 640px; border: 1px solid #ddd; }
figcaption { font-size: 0.8em; color: #555; }
tr.detail td { font-size: 0.9em; color: #444; background: #fafafa; border-top: none; }
table.verdicts td.num, table.summary td.num { min-width: 6em; }
"""


# ------------------------------------------------------------------------------ tables


def _num(value) -> str:
    """A number with :data:`DIGITS` significant digits ("" for NaN)."""
    if value is None:
        return ""
    v = float(value)
    if not math.isfinite(v):
        return "" if math.isnan(v) else str(v)
    return f"{v:.{DIGITS}g}"


def _location(ds: xr.Dataset, da: xr.DataArray, flat: int) -> str:
    from modaltsb.post.verdicts import _location as where

    return where(ds, da, dict(zip(da.dims, np.unravel_index(flat, da.shape))))


def case_summary(ds: xr.Dataset) -> list[tuple[str, str]]:
    """What was run: title, method, speed, train, spans, track, time step, grids, reduction.

    Parameters
    ----------
    ds : xarray.Dataset
        A result of :func:`modaltsb.run` (its attributes and its ``case``).

    Returns
    -------
    list of (str, str)
        (item, value) pairs in reading order.
    """
    a = ds.attrs
    case, why = result_case(ds)
    method = str(a.get("method", "?"))
    rows = [("title", str(a.get("title", ""))), ("method", method)]
    if method == "pem":
        rows.append(("statistics", f"mean, sigma(t), <name>_max = max |mean| + "
                                   f"{_num(a.get('k', 3.0))} sigma, <name>_peak "
                                   f"({a.get('peak_factor', 'vanmarcke')})"))
    elif method == "monte_carlo":
        rows.append(("samples", f"N = {a.get('n_samples', '?')}, seed {a.get('seed', '?')}, "
                                f"{a.get('n_failed', 0)} failed"))
    if "speed" in a:
        v = float(a["speed"])
        rows.append(("speed", f"{v * 3.6:.6g} km/h ({v:.6g} m/s)"))
    if case is not None:
        cars = list(case.train.cars)
        rows.append(("train", f"{len(cars)} vehicle{'s' if len(cars) != 1 else ''}: "
                              f"{', '.join(cars)}"))
        b, t = case.bridge, case.track
        if t.kind != "rigid":
            rows.append(("spans", f"{b.n_spans} x {b.span_length:g} m simply supported, "
                                  f"{b.supports} supports"
                                  + (f", piers {b.pier_height:g} m" if b.pier_height > 0
                                     and b.supports == "elastic" and b.n_spans > 1
                                     else "")))
        rows.append(("track", {"slab": "slab track (ballastless)",
                               "none": "none (wheels on the girder axis)",
                               "rigid": "rigid (no structure)"}[t.kind]))
    else:
        rows.append(("case", f"not available: {why}"))
    if "dt" in a:
        rows.append(("time step", f"{_num(a['dt'])} s ({a.get('integrator', '?')})"))
    if "time" in ds.coords and ds.time.size:
        rows.append(("time grid", str(a.get("time_grid") or
                                      f"{ds.time.size} output times from "
                                      f"{_num(ds.time[0])} to {_num(ds.time[-1])} s")))
    if method in ("pem", "monte_carlo"):
        grid = a.get("wavenumber_grid") or (
            f"{a.get('n_wavenumbers', '?')} wavenumbers, {a.get('grid', '?')} grid, "
            f"wavelengths {_num(a.get('wavelength_min'))}-{_num(a.get('wavelength_max'))} m")
        comps = a.get("components", "")
        comps = ", ".join(comps) if isinstance(comps, (list, tuple, np.ndarray)) else comps
        rows.append(("irregularity", f"{a.get('spectrum', '?')} spectrum: {comps}"))
        rows.append(("wavenumber grid", str(grid)))
    if "reduction" in a:
        rows.append(("reduction", str(a["reduction"])))
    if "n_structural_coordinates" in a:
        rows.append(("structural coordinates", str(a["n_structural_coordinates"])))
    for key in ("source", "date_created"):
        if key in a:
            rows.append((key.replace("_", " "), str(a[key])))
    return rows


def summary_table(ds: xr.Dataset) -> pd.DataFrame:
    """One row per standard response of the result.

    Parameters
    ----------
    ds : xarray.Dataset
        A result.

    Returns
    -------
    pandas.DataFrame
        Deterministic: ``response``, ``units``, ``min``, ``max``, ``max_abs`` (over the
        elements and time) and ``at`` (the element of max |y|).  PEM and Monte Carlo:
        ``response``, ``units``, ``mean_min``, ``mean_max`` (of the mean over elements and
        time), ``std_max`` (largest σ), ``max`` (largest ``<name>_max``), ``peak``
        (largest ``<name>_peak``) and ``at`` (the element of the largest ``<name>_max``).
        NaN where a response has no value (car bodies of axle-load vehicles).
    """
    random = ds.attrs.get("method") in ("pem", "monte_carlo")
    rows = []
    for name in STANDARD_RESPONSES:
        if name not in ds:
            continue
        da = ds[name]
        units = str(da.attrs.get("units", ""))
        vals = np.asarray(da.values, dtype=float)
        finite = np.isfinite(vals)
        lo = float(np.min(vals[finite])) if finite.any() else math.nan
        hi = float(np.max(vals[finite])) if finite.any() else math.nan
        if not random:
            red = np.abs(da).max("time")
            arr = np.asarray(red.values, dtype=float)
            ok = np.isfinite(arr).any()
            flat = int(np.nanargmax(arr)) if ok else 0
            rows.append({"response": name, "units": units, "min": lo, "max": hi,
                         "max_abs": float(arr.flat[flat]) if ok else math.nan,
                         "at": _location(ds, red, flat) if ok else "-"})
            continue
        std = ds.get(f"{name}_std")
        mx, pk = ds.get(f"{name}_max"), ds.get(f"{name}_peak")
        row = {"response": name, "units": units, "mean_min": lo, "mean_max": hi,
               "std_max": _nanmax(std), "max": _nanmax(mx), "peak": _nanmax(pk), "at": "-"}
        if mx is not None and np.isfinite(mx.values).any():
            row["at"] = _location(ds, mx, int(np.nanargmax(np.asarray(mx.values, float))))
        rows.append(row)
    cols = (["response", "units", "mean_min", "mean_max", "std_max", "max", "peak", "at"]
            if random else ["response", "units", "min", "max", "max_abs", "at"])
    return pd.DataFrame(rows, columns=cols)


def _nanmax(da) -> float:
    if da is None:
        return math.nan
    v = np.asarray(da.values, dtype=float)
    return float(np.nanmax(v)) if np.isfinite(v).any() else math.nan


def verdict_table(ds: xr.Dataset, comfort: str = "good",
                  deck_cutoff_hz: float | None = None) -> pd.DataFrame:
    """The verdicts of :func:`~modaltsb.post.verdicts.verdicts` as a table.

    Parameters
    ----------
    ds : xarray.Dataset
        A result.
    comfort : {"very good", "good", "acceptable"}
        Required level of comfort (EN 1990 A2 Table A2.9).
    deck_cutoff_hz : float, optional
        Highest frequency of the deck check [Hz].

    Returns
    -------
    pandas.DataFrame
        Columns :data:`VERDICT_COLUMNS`, one row per verdict.
    """
    v = verdicts(ds, comfort, deck_cutoff_hz)
    return pd.DataFrame({c: v[c].values for c in VERDICT_COLUMNS}, columns=list(VERDICT_COLUMNS))


# ------------------------------------------------------------------------- rendering


def _cells(df: pd.DataFrame) -> list[list[str]]:
    out = []
    for _, row in df.iterrows():
        out.append([_num(v) if isinstance(v, (float, np.floating)) else str(v) for v in row])
    return out


def _text_table(header, rows, width_cap: int = 60) -> str:
    def cut(s):
        return s if len(s) <= width_cap else s[:width_cap - 1] + "…"

    rows = [[cut(c) for c in r] for r in rows]
    widths = [max([len(h)] + [len(r[i]) for r in rows]) for i, h in enumerate(header)]
    line = "  ".join(h.ljust(w) for h, w in zip(header, widths)).rstrip()
    body = ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    return "\n".join([line, "  ".join("-" * w for w in widths)] + body)


def _md_table(header, rows) -> str:
    def esc(s):
        return s.replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(esc(h) for h in header) + " |",
             "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(esc(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def _html_row(row: pd.Series) -> str:
    cells = []
    for col, v in row.items():
        if isinstance(v, (float, np.floating)):
            cells.append(f'<td class="num">{_num(v)}</td>')
        elif col == "status":
            cells.append(f'<td class="{html.escape(str(v))}">{html.escape(str(v))}</td>')
        else:
            cells.append(f"<td>{html.escape(str(v))}</td>")
    return "<tr>" + "".join(cells) + "</tr>"


def _html_head(columns) -> str:
    return ("<thead><tr>" + "".join(f"<th>{html.escape(str(c))}</th>" for c in columns)
            + "</tr></thead>")


def _html_table(df: pd.DataFrame, css_class: str) -> str:
    body = "".join(_html_row(row) for _, row in df.iterrows())
    return f'<table class="{css_class}">{_html_head(df.columns)}<tbody>{body}</tbody></table>'


#: Columns of the verdict rows of the HTML page; the rest goes to a detail line below.
_HTML_VERDICT_COLUMNS = ("check", "quantity", "statistic", "location", "value", "limit",
                         "units", "utilization", "status", "grade")


def _html_verdicts(df: pd.DataFrame) -> str:
    """The verdict table: one row of values per verdict, then a line with its source,
    filter and note."""
    cols = list(_HTML_VERDICT_COLUMNS)
    body = []
    for _, r in df.iterrows():
        detail = "; ".join(f"<b>{k}</b>: {html.escape(str(r[k]))}"
                           for k in ("source", "filter", "note") if str(r[k]))
        body.append(_html_row(r[cols]))
        body.append(f'<tr class="detail"><td colspan="{len(cols)}">{detail}</td></tr>')
    return f'<table class="verdicts">{_html_head(cols)}<tbody>{"".join(body)}</tbody></table>'


def _case_frame(ds) -> pd.DataFrame:
    return pd.DataFrame(case_summary(ds), columns=["item", "value"])


def figure_responses(ds: xr.Dataset) -> list[str]:
    """The responses whose figures the HTML report shows: those the verdicts judge.

    Parameters
    ----------
    ds : xarray.Dataset
        A result.

    Returns
    -------
    list of str
        ``girder_acc_z``, ``carbody_acc_z``, ``carbody_acc_y``, ``wheel_force_z``,
        ``derailment_coefficient``, ``offload_factor`` where present and finite.
    """
    names = ("girder_acc_z", "carbody_acc_z", "carbody_acc_y", "wheel_force_z",
             "derailment_coefficient", "offload_factor")
    return [n for n in names if n in ds and np.isfinite(np.asarray(ds[n].values, float)).any()]


def _figures_html(ds: xr.Dataset) -> str:
    """The figures as inline PNG, or a note saying why there are none."""
    try:
        from modaltsb.post.plots import plot
    except ImportError as exc:
        return _no_figures(f"modaltsb.post.plots cannot be imported ({exc})")
    with tempfile.TemporaryDirectory(prefix="modaltsb-report-") as tmp:
        try:
            paths = plot(ds, responses=figure_responses(ds), outdir=tmp)
        except ImportError as exc:
            return _no_figures(str(exc))
        except Exception as exc:  # noqa: BLE001 - the page renders without its figures
            return _no_figures(f"{type(exc).__name__}: {exc}")
        if not paths:
            return _no_figures("no figure applies to this result")
        parts = []
        for p in paths:
            data = base64.b64encode(Path(p).read_bytes()).decode("ascii")
            name = html.escape(Path(p).name)
            parts.append(f'<figure><img alt="{name}" src="data:image/png;base64,{data}">'
                         f"<figcaption>{name}</figcaption></figure>")
    return "\n".join(parts)


def _no_figures(reason: str) -> str:
    return f'<p class="note">figures not available: {html.escape(reason)}</p>'


def _html_page(ds, case, summary, verdict, figures: bool) -> str:
    title = html.escape(str(ds.attrs.get("title", "modaltsb result")))
    n_fail = int((verdict["status"] == "fail").sum())
    tally = f"{len(verdict) - n_fail} pass, {n_fail} fail"
    fig = _figures_html(ds) if figures else _no_figures("not requested (figures=False)")
    return "\n".join([
        "<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
        f"<title>modaltsb report: {title}</title>", f"<style>{_CSS}</style>", "</head>",
        "<body>", f"<h1>{title}</h1>",
        '<h2 id="case">Case</h2>', _html_table(case, "case"),
        f'<h2 id="verdicts">Verdicts against the standards ({tally})</h2>',
        _html_verdicts(verdict),
        '<h2 id="summary">Summary of the standard responses</h2>',
        _html_table(summary, "summary"),
        '<h2 id="figures">Figures</h2>', fig,
        "<p><small>modaltsb report; limits, sources and statistics: docs/verdicts.md"
        "</small></p>", "</body>", "</html>", ""])


def report(ds: xr.Dataset, format: str = "text", comfort: str = "good",
           deck_cutoff_hz: float | None = None, figures: bool = True) -> str:
    """The report of a result: case summary, verdicts and the summary of every response.

    Parameters
    ----------
    ds : xarray.Dataset
        A result of :func:`modaltsb.run` or :func:`modaltsb.open_result`.
    format : {"text", "markdown", "csv", "html"}
        ``text``: aligned columns (long cells cut at 60 characters); ``markdown``: pipe
        tables; ``csv``: three CSV blocks (case, verdicts, summary), each after a line
        ``# <name>`` and separated by a blank line; ``html``: one self-contained page
        (inline CSS, figures as base64 PNG).
    comfort : {"very good", "good", "acceptable"}
        Required level of comfort of the car-body check (EN 1990 A2 Table A2.9).
    deck_cutoff_hz : float, optional
        Highest frequency of the deck-acceleration check [Hz] (default
        max(30 Hz, 1.5 f1, f3)).
    figures : bool
        HTML only: embed the figures of :func:`modaltsb.post.plots.plot` (matplotlib); if
        they cannot be drawn the page says ``figures not available: <reason>``.

    Returns
    -------
    str
        The report.

    Raises
    ------
    ValueError
        An unknown format, or a dataset that is not a result (see
        :func:`~modaltsb.post.verdicts.verdicts`).
    """
    if format not in FORMATS:
        raise ValueError(f"format = {format!r}: allowed formats are {', '.join(FORMATS)}")
    case, summary = _case_frame(ds), summary_table(ds)
    verdict = verdict_table(ds, comfort, deck_cutoff_hz)
    if format == "html":
        return _html_page(ds, case, summary, verdict, figures)
    if format == "csv":
        blocks = []
        for name, df in (("case", case), ("verdicts", verdict), ("summary", summary)):
            blocks.append(f"# {name}\n" + df.to_csv(index=False, float_format=f"%.{DIGITS}g"))
        return "\n".join(blocks)
    n_fail = int((verdict["status"] == "fail").sum())
    tally = f"{len(verdict) - n_fail} pass, {n_fail} fail"
    short = ["check", "statistic", "location", "value", "limit", "units", "status", "grade",
             "source"]
    if format == "markdown":
        title = str(ds.attrs.get("title", "modaltsb result"))
        return "\n\n".join([
            f"# {title}", "## Case", _md_table(list(case.columns), _cells(case)),
            f"## Verdicts against the standards ({tally})",
            _md_table(list(verdict.columns), _cells(verdict)),
            "## Summary of the standard responses",
            _md_table(list(summary.columns), _cells(summary)), ""])
    title = str(ds.attrs.get("title", "modaltsb result"))
    return "\n\n".join([
        title, "Case", _text_table(list(case.columns), _cells(case), width_cap=120),
        f"Verdicts against the standards ({tally})",
        _text_table(short, _cells(verdict[short])),
        "Summary of the standard responses",
        _text_table(list(summary.columns), _cells(summary)), ""])
