"""Reports (modaltsb.post.report) and exports (modaltsb.post.export): the tables hold the
dataset's numbers in every format, the HTML page is self-contained and renders in a real
headless browser, CSV and xlsx read back with pandas."""

from __future__ import annotations

import base64
import io
import shutil
import struct
import subprocess
import sys
import warnings
import zlib
from html.parser import HTMLParser

import numpy as np
import pandas as pd
import pytest

from modaltsb.case import load_case
from modaltsb.post.export import export, time_table
from modaltsb.post.report import report, summary_table
from modaltsb.post.verdicts import verdicts
from modaltsb.solvers.pem import run_pem


@pytest.fixture(scope="module")
def pem():
    """A real PEM result: one trailer on rigid track, car-body PSDs kept (~2 s)."""
    case = load_case(overrides={
        "track.kind": "rigid", "train.cars": ["trailer"], "analysis.duration": 0.3,
        "analysis.dt": 2e-3, "analysis.workers": 1, "irregularity.grid": "uniform",
        "irregularity.n_wavenumbers": 8, "irregularity.wavelength_min": 3.0,
        "irregularity.wavelength_max": 30.0,
        "output.psd": ["carbody_acc_z", "carbody_acc_y"], "output.psd_every": 5})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return run_pem(case)


def tiny_png(width: int = 12, height: int = 8) -> bytes:
    """A valid RGB PNG, written by hand (no imaging library)."""
    def chunk(kind, data):
        return (struct.pack(">I", len(data)) + kind + data
                + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))
    raw = b"".join(b"\x00" + b"\xc0\x20\x20" * width for _ in range(height))
    return (b"\x89PNG\r\n\x1a\n"
            + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


@pytest.fixture
def fake_plots(monkeypatch):
    """plots.plot replaced by one that writes two small PNGs (matplotlib is slow here;
    the embedding is what is tested)."""
    import modaltsb.post.plots as plots

    calls = []

    def plot(ds, responses=None, outdir=".", **kw):
        calls.append(list(responses))
        from pathlib import Path
        paths = []
        for name in ("envelope_a.png", "std_b.png"):
            p = Path(outdir) / name
            p.write_bytes(tiny_png())
            paths.append(p)
        return paths

    monkeypatch.setattr(plots, "plot", plot)
    return calls


class Tables(HTMLParser):
    """Cells of every <table> by its class; images' src."""

    def __init__(self):
        super().__init__()
        self.tables, self.images = {}, []
        self._table = self._row = self._cell = None
        self._row_class = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table":
            self._table = self.tables.setdefault(a.get("class", ""), [])
        elif tag == "tr" and self._table is not None:
            self._row, self._row_class = [], a.get("class")
        elif tag in ("td", "th") and self._row is not None:
            self._cell = []
        elif tag == "img":
            self.images.append(a.get("src", ""))

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None:
            self._row.append("".join(self._cell).strip())
            self._cell = None
        elif tag == "tr" and self._row is not None:
            if self._row_class != "detail":
                self._table.append(self._row)
            self._row = None
        elif tag == "table":
            self._table = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def parse(page: str) -> Tables:
    p = Tables()
    p.feed(page)
    return p


def check_tables_hold_the_numbers(tables: dict, ds) -> None:
    """The verdict and summary tables of a page against the dataset itself."""
    v = verdicts(ds)
    head, *rows = tables["verdicts"]
    assert len(rows) == v.sizes["verdict"] > 0
    col = {h: i for i, h in enumerate(head)}
    for r, i in zip(rows, range(v.sizes["verdict"])):
        assert r[col["check"]] == v.check.values[i]
        assert float(r[col["value"]]) == pytest.approx(float(v.value[i]), rel=1e-5)
        assert float(r[col["limit"]]) == pytest.approx(float(v.limit[i]), rel=1e-5)
        assert r[col["status"]] == v.status.values[i]
    head, *rows = tables["summary"]
    col = {h: i for i, h in enumerate(head)}
    seen = set()
    for r in rows:
        name = r[col["response"]]
        seen.add(name)
        expect = {"mean_min": ds[name].min(), "mean_max": ds[name].max(),
                  "std_max": ds[f"{name}_std"].max(), "max": ds[f"{name}_max"].max(),
                  "peak": ds[f"{name}_peak"].max()}
        for key, val in expect.items():
            val = float(val)
            if np.isfinite(val):
                assert float(r[col[key]]) == pytest.approx(val, rel=1e-5, abs=1e-300), \
                    (name, key)
        assert r[col["units"]] == ds[name].attrs["units"]
    assert {"carbody_acc_z", "wheel_force_z", "derailment_coefficient"} <= seen
    case = dict(tables["case"][1:])
    assert case["method"] == "pem" and case["speed"].startswith("300 km/h")


def test_html_page_holds_the_numbers_and_its_figures(pem, fake_plots):
    """One self-contained page: inline CSS, no external reference, the figures as data
    URIs of exactly the PNG files plot() wrote, for the responses the verdicts judge."""
    page = report(pem, "html")
    assert page.startswith("<!DOCTYPE html>") and "<style>" in page
    assert "http://" not in page and "https://" not in page and "<link" not in page
    p = parse(page)
    check_tables_hold_the_numbers(p.tables, pem)
    assert len(p.images) == 2
    for src in p.images:
        head, data = src.split(",", 1)
        assert head == "data:image/png;base64"
        assert base64.b64decode(data) == tiny_png()
    assert fake_plots == [["carbody_acc_z", "carbody_acc_y", "wheel_force_z",
                           "derailment_coefficient", "offload_factor"]]


def test_html_page_renders_without_the_figures(pem, monkeypatch):
    """No plots module (or no matplotlib): the page says why and still holds its tables."""
    monkeypatch.setitem(sys.modules, "modaltsb.post.plots", None)
    page = report(pem, "html")
    assert "figures not available: modaltsb.post.plots cannot be imported" in page
    check_tables_hold_the_numbers(parse(page).tables, pem)


def test_html_page_says_when_plotting_fails(pem, monkeypatch):
    import modaltsb.post.plots as plots

    def broken(*a, **k):
        raise ImportError("matplotlib is needed for figures: pip install modaltsb[plot]")

    monkeypatch.setattr(plots, "plot", broken)
    page = report(pem, "html")
    assert "figures not available: matplotlib is needed" in page


def _browser():
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


@pytest.mark.skipif(_browser() is None, reason="no chromium/chrome binary on PATH "
                    "(apt-get install chromium) for the headless render test")
def test_html_page_renders_in_a_headless_browser(pem, fake_plots, tmp_path):
    """Chromium loads the page from disk, headless: the DOM it built holds the tables with
    the dataset's numbers and the images, and it paints a screenshot of the page."""
    page = tmp_path / "report.html"
    page.write_text(report(pem, "html"), encoding="utf-8")
    flags = [_browser(), "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
             "--no-first-run", f"--user-data-dir={tmp_path / 'profile'}"]
    dom = subprocess.run(flags + ["--dump-dom", page.as_uri()], capture_output=True,
                         text=True, timeout=120, check=True).stdout
    p = parse(dom)
    check_tables_hold_the_numbers(p.tables, pem)
    assert len(p.images) == 2
    shot = tmp_path / "shot.png"
    subprocess.run(flags + ["--window-size=1200,1600", f"--screenshot={shot}",
                            page.as_uri()], capture_output=True, timeout=120, check=True)
    data = shot.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert struct.unpack(">II", data[16:24]) == (1200, 1600)
    assert len(data) > 20_000                    # text and tables painted, not a blank page


def test_text_markdown_and_csv_reports(pem):
    """Every format holds the verdicts; the CSV blocks read back with pandas."""
    v = verdicts(pem)
    text, md = report(pem, "text"), report(pem, "markdown")
    for out in (text, md):
        assert pem.attrs["title"] in out
        for c in set(v.check.values):
            assert c in out
    assert md.count("\n| ") > v.sizes["verdict"]
    csv = report(pem, "csv")
    blocks = dict(b.split("\n", 1) for b in csv.strip().split("\n\n"))
    blocks = {k.removeprefix("# "): b for k, b in blocks.items()}
    assert set(blocks) == {"case", "verdicts", "summary"}
    back = pd.read_csv(io.StringIO(blocks["verdicts"]))
    assert np.allclose(back["value"], v.value.values, rtol=1e-5)
    assert list(back["status"]) == list(v.status.values)
    summary = pd.read_csv(io.StringIO(blocks["summary"]))
    ref = summary_table(pem)
    assert np.allclose(summary["std_max"], ref["std_max"], rtol=1e-5, equal_nan=True)
    with pytest.raises(ValueError, match="format"):
        report(pem, "pdf")


def test_deterministic_summary_columns():
    """A deterministic result's summary: min, max, max |y| and where."""
    t = np.linspace(0, 1, 11)
    import xarray as xr

    from modaltsb.case import case_to_toml
    ds = xr.Dataset({"girder_acc_z": (("span", "time"), np.vstack([np.sin(6 * t),
                                                                   -2 * t]),
                                      {"units": "m s-2"})},
                    coords={"time": t, "span": [1, 2]},
                    attrs={"method": "deterministic", "case": case_to_toml(load_case()),
                           "dt": 0.1, "title": "two spans"})
    s = summary_table(ds)
    assert list(s.columns) == ["response", "units", "min", "max", "max_abs", "at"]
    assert s.loc[0, "min"] == -2 and s.loc[0, "max_abs"] == 2 and s.loc[0, "at"] == "span 2"
    assert s.loc[0, "max"] == pytest.approx(np.sin(6 * t).max())


# ------------------------------------------------------------------------------ export


def test_export_csv_reads_back(pem, tmp_path):
    """Summary, verdicts and the time histories (one tidy CSV per family) read back with
    pandas equal the dataset (CSV holds every digit: equal to the last bit or two of the
    parser)."""
    paths = export(pem, tmp_path / "out.csv", "csv", time_histories=True)
    names = sorted(p.name for p in paths)
    assert names == sorted(["out_case.csv", "out_verdicts.csv", "out_summary.csv",
                            "out_time_carbody.csv", "out_time_wheel.csv"])
    read = {p.name: pd.read_csv(p) for p in paths}
    v = verdicts(pem)
    close = dict(rtol=1e-15, atol=0)
    np.testing.assert_allclose(read["out_verdicts.csv"]["value"], v.value.values, **close)
    np.testing.assert_allclose(read["out_summary.csv"]["std_max"].values,
                               summary_table(pem)["std_max"].values, **close)
    wheel = read["out_time_wheel.csv"]
    assert len(wheel) == pem.sizes["time"] * pem.sizes["wheelset"] * 2
    for name, units in (("wheel_force_z", "N"), ("derailment_coefficient_std", "1")):
        table = wheel.pivot_table(index=["wheelset", "side"], columns="time [s]",
                                  values=f"{name} [{units}]")
        ref = pem[name].transpose("wheelset", "side", "time")
        np.testing.assert_allclose(table.values.reshape(ref.shape), ref.values, **close)
        np.testing.assert_allclose(table.columns.values, pem.time.values, **close)
    car = read["out_time_carbody.csv"]
    np.testing.assert_allclose(car["carbody_acc_y_std [m s-2]"],
                               pem.carbody_acc_y_std.isel(car=0).values, **close)
    assert time_table(pem, "girder") is None                     # rigid track
    with pytest.raises(ValueError, match="format"):
        export(pem, tmp_path / "x", "ods")


def test_export_xlsx_reads_back(pem, tmp_path):
    """One workbook, one sheet per table and per response family; Excel keeps 15
    significant digits."""
    pytest.importorskip("openpyxl")
    (path,) = export(pem, tmp_path / "out", "xlsx", time_histories=True)
    assert path.name == "out.xlsx"
    sheets = pd.read_excel(path, sheet_name=None)
    assert list(sheets) == ["case", "verdicts", "summary", "time_carbody", "time_wheel"]
    close = dict(rtol=1e-14, atol=0)
    np.testing.assert_allclose(sheets["verdicts"]["value"], verdicts(pem).value.values,
                               **close)
    wheel = sheets["time_wheel"]
    table = wheel.pivot_table(index=["wheelset", "side"], columns="time [s]",
                              values="wheel_force_y [N]")
    ref = pem.wheel_force_y.transpose("wheelset", "side", "time")
    np.testing.assert_allclose(table.values.reshape(ref.shape), ref.values, **close)
    (plain,) = export(pem, tmp_path / "plain.xlsx", "xlsx")
    assert list(pd.read_excel(plain, sheet_name=None)) == ["case", "verdicts", "summary"]


def test_export_xlsx_without_openpyxl(pem, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "openpyxl", None)
    with pytest.raises(ImportError, match=r"modaltsb\[xlsx\]"):
        export(pem, tmp_path / "out.xlsx", "xlsx")
    assert not (tmp_path / "out.xlsx").exists()
