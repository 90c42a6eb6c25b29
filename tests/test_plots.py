"""Tests of the figures (modaltsb.post.plots), rendered headless.

Three small runs of one case (deterministic, PEM with an evolutionary PSD, Monte Carlo) and
synthetic sweep and convergence datasets built here with their documented schema.  Every
kind is written to PNG and the file is checked (PNG signature, IHDR size against the
decoded image, not blank); the figures' content is checked against the datasets, with the
governing element, the unit scaling and the PSD's frequency conversion worked out here
independently (Σ_k S_f(f_k) Δf_k = σ² at every PSD time).
"""

from __future__ import annotations

import math
import struct
import sys
import warnings

import numpy as np
import pytest
import xarray as xr

from modaltsb import load_case
from modaltsb.post import plots
from modaltsb.run import run

from conftest import SMALL

#: Two 10 m spans on one pier, one trailer at 300 km/h, a short band on a coarse grid.
CASE = {**SMALL, "reduction.enrichment": "none", "approach.length_before": 40.0,
        "approach.length_after": 25.0, "train.cars": ["trailer"], "analysis.run_in": 1.0,
        "analysis.run_out": 1.0, "analysis.dt": 2e-3, "analysis.speed_kmh": 300.0}
RANDOM = {"analysis.workers": 1, "irregularity.wavelength_min": 3.0,
          "irregularity.wavelength_max": 30.0, "irregularity.grid": "uniform",
          "irregularity.n_wavenumbers": 4, "irregularity.taper_length": 5.0,
          "irregularity.start": -1.0}
PSD = ["girder_acc_z", "wheel_force_z"]


@pytest.fixture(scope="module")
def mpl():
    return pytest.importorskip("matplotlib")


@pytest.fixture(scope="module")
def results(mpl):
    """(deterministic, PEM, Monte Carlo) results of the same small case (~12 s)."""
    cache = {}
    out = []
    for method, extra in (("deterministic", {}),
                          ("pem", {**RANDOM, "output.psd": PSD, "output.psd_every": 2}),
                          ("monte_carlo", {**RANDOM, "analysis.n_samples": 6})):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")      # contact loss of a 6-sample σ, unread keys
            out.append(run(load_case(overrides={**CASE, **extra,
                                                "analysis.method": method}), cache))
    return tuple(out)


def sweep_dataset(two_dims=True):
    """A sweep result: dims (damping, speed_kmh, span, side) or (speed_kmh, span, side)."""
    rng = np.random.default_rng(7)
    coords = {"speed_kmh": ("speed_kmh", [200.0, 250.0, 300.0, 350.0, 400.0],
                            {"units": "km h-1", "long_name": "train speed"}),
              "span": [1, 2, 3], "side": ["left", "right"]}
    dims, shape = ("speed_kmh", "span", "side"), (5, 3, 2)
    if two_dims:
        coords["damping"] = ("damping", [0.01, 0.02], {"units": "1",
                                                        "long_name": "damping ratio"})
        dims, shape = ("damping",) + dims, (2,) + shape
    ds = xr.Dataset(coords=coords, attrs={"title": "synthetic sweep", "method": "pem"})
    for suffix in ("_max", "_peak", "_mean_max", "_std_max"):
        ds["rail_disp_z" + suffix] = (dims, rng.uniform(0.1, 1.0, shape) * 1e-3,
                                      {"units": "m"})
    return ds


def convergence_dataset():
    """A convergence result: errors ∝ n^-p of three responses along ``truncation``."""
    n = np.array([40, 80, 160, 320])
    ds = xr.Dataset(coords={"truncation": np.arange(4)},
                    attrs={"title": "synthetic convergence", "method": "pem"})
    ds = ds.assign_coords(n_coordinates=("truncation", n, {
        "units": "1", "long_name": "structural coordinates kept"}))
    for j, name in enumerate(("girder_acc_z", "wheel_force_z", "carbody_acc_z")):
        for c, suffix in enumerate(("_err_mean_max", "_err_std_max", "_err_mean_rms",
                                    "_err_std_rms")):
            e = (c + 1) * (j + 1) * (n / 40.0) ** -(1.0 + j)
            ds[name + suffix] = ("truncation", e, {"units": "1"})
    ds["carbody_acc_z_err_std_rms"][-1] = 0.0           # exact: not drawn on a log axis
    return ds


def assert_png(path, mpl):
    """A valid, non-blank PNG: signature, IHDR size = decoded size, pixel variance."""
    import matplotlib.image

    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", path
    assert data[12:16] == b"IHDR", path
    width, height = struct.unpack(">II", data[16:24])
    img = matplotlib.image.imread(path)
    assert img.shape[:2] == (height, width), path
    assert width >= 800 and height >= 500, (path, width, height)
    assert float(np.std(img[..., :3])) > 0.02, path        # not one flat colour


def governing(da):
    """Labels of the element where ``da`` (element dims only) is largest."""
    idx = np.unravel_index(int(np.nanargmax(da.values)), da.shape)
    return {d: plain(da[d].values[i]) for d, i in zip(da.dims, idx)}


def plain(v):
    return v.item() if isinstance(v, np.generic) else v


def tag(el):
    order = ("span", "pier", "car", "wheelset", "side")
    return "-".join(str(el[d]) if d == "side" else f"{d}{el[d]}" for d in order if d in el)


# --------------------------------------------------------------------------- files


def test_plot_writes_every_kind_of_a_pem_result_beside_monte_carlo(results, tmp_path, mpl):
    det, pem, mc = results
    names = ["wheel_force_z"]
    paths = plots.plot(pem, responses=names, outdir=tmp_path / "figs", other=mc)
    expected = []
    for kind in ("envelope", "std", "epsd", "compare"):
        for n in names:
            suffix = "" if kind == "std" else "_" + tag(governing(pem[f"{n}_max"]))
            expected.append(tmp_path / "figs" / f"{kind}_{n}{suffix}.png")
    assert paths == expected
    for p in paths:
        assert_png(p, mpl)


def test_plot_of_deterministic_and_monte_carlo_results(results, tmp_path, mpl):
    det, pem, mc = results
    d = plots.plot(det, responses=["girder_disp_z"], outdir=tmp_path)
    el = governing(abs(det.girder_disp_z).max("time"))
    assert d == [tmp_path / f"envelope_girder_disp_z_{tag(el)}.png"]   # no σ, no PSD
    assert_png(d[0], mpl)
    m = plots.plot(mc, responses=["carbody_acc_z"], outdir=tmp_path, kinds=["std"])
    assert m == [tmp_path / "std_carbody_acc_z.png"]


def test_plot_of_sweep_and_convergence_results(tmp_path, mpl):
    s = plots.plot(sweep_dataset(), outdir=tmp_path)
    c = plots.plot(convergence_dataset(), outdir=tmp_path)
    assert s == [tmp_path / "sweep_rail_disp_z.png"]
    assert c == [tmp_path / "convergence.png"]
    for p in s + c:
        assert_png(p, mpl)


# --------------------------------------------------------------------------- content


def test_envelope_is_mean_and_k_sigma_of_the_governing_element(results, mpl):
    _, pem, _ = results
    el = governing(pem.wheel_force_z_max)
    k = float(pem.attrs["k"])
    m = pem.wheel_force_z.sel(el).values / 1e3                   # drawn in kN
    s = pem.wheel_force_z_std.sel(el).values / 1e3
    fig = plots.figure(pem, "envelope", "wheel_force_z")
    ax = fig.axes[0]
    mean_line, peak_line = ax.lines[0], ax.lines[1]
    np.testing.assert_allclose(mean_line.get_ydata(), m, rtol=1e-12)
    np.testing.assert_allclose(mean_line.get_xdata(), pem.time.values, rtol=1e-12)
    band = ax.collections[0].get_paths()[0].vertices[:, 1]
    assert band.max() == pytest.approx(np.max(m + k * s), rel=1e-12)
    assert band.min() == pytest.approx(np.min(m - k * s), rel=1e-12)
    assert abs(peak_line.get_ydata()[0]) == pytest.approx(
        float(pem.wheel_force_z_peak.sel(el)) / 1e3, rel=1e-12)
    assert "[kN]" in ax.get_ylabel() and "[s]" in ax.get_xlabel()
    title = fig.get_suptitle()
    assert f"wheelset {el['wheelset']} {el['side']}" in title
    assert "PEM" in title and "300 km/h" in title and f"± {k:g} σ" in title
    # an element picked by hand
    fig = plots.figure(pem, "envelope", "wheel_force_z", wheelset=1, side="left")
    np.testing.assert_allclose(fig.axes[0].lines[0].get_ydata(),
                               pem.wheel_force_z.sel(wheelset=1, side="left").values / 1e3)
    assert "wheelset 1 left" in fig.get_suptitle()


def test_deterministic_envelope_is_the_time_history(results, mpl):
    det, _, _ = results
    fig = plots.figure(det, "envelope", "girder_disp_z", span=1)
    ax = fig.axes[0]
    y = det.girder_disp_z.sel(span=1).values
    np.testing.assert_allclose(ax.lines[0].get_ydata(), y * 1e3)   # drawn in mm
    assert "[mm]" in ax.get_ylabel()
    assert f"{np.max(np.abs(y)) * 1e3:.4g} mm" in ax.texts[0].get_text()
    assert "span 1: time history" in fig.get_suptitle()
    assert "deterministic" in fig.get_suptitle()


def test_std_draws_every_element_with_its_label(results, mpl):
    _, _, mc = results
    fig = plots.figure(mc, "std", "wheel_force_z")
    assert len(fig.axes) == 2                                  # left and right wheels
    for ax, side in zip(fig.axes, ("left", "right")):
        assert len(ax.lines) == mc.sizes["wheelset"]
        for line, w in zip(ax.lines, mc.wheelset.values):
            np.testing.assert_allclose(line.get_ydata(),
                                       mc.wheel_force_z_std.sel(wheelset=w, side=side) / 1e3)
        assert sorted(t.get_text() for t in ax.texts) == [f"wheelset {w}"
                                                          for w in mc.wheelset.values]
    assert "Sample standard deviation" in fig.get_suptitle()
    assert "Monte Carlo, N = 6" in fig.get_suptitle()


def test_std_of_many_elements_is_a_map_over_time(mpl):
    """More than ten wheelsets (a long train): σ as colour over (wheelset, time) per side."""
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 1.0, 50)
    std = rng.uniform(1e3, 2e4, (12, 2, t.size))
    ds = xr.Dataset({"wheel_force_z_std": (("wheelset", "side", "time"), std,
                                           {"units": "N"})},
                    coords={"wheelset": np.arange(1, 13), "side": ["left", "right"],
                            "time": ("time", t, {"units": "s"})},
                    attrs={"method": "pem", "speed": 80.0})
    fig = plots.figure(ds, "std", "wheel_force_z")
    panels = [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]
    (bar,) = [ax for ax in fig.axes if ax.get_label() == "<colorbar>"]   # one scale
    assert len(panels) == 2 and bar.get_ylabel() == "σ [kN]"
    for ax, j in zip(panels, (0, 1)):
        mesh = ax.collections[0]
        np.testing.assert_allclose(np.asarray(mesh.get_array()).reshape(12, t.size),
                                   std[:, j] / 1e3)
        assert ax.get_ylabel() == "wheelset number"
    assert "wheelsets 1–12" in fig.get_suptitle() and "288 km/h" in fig.get_suptitle()


def test_time_as_timedelta_is_drawn_in_seconds(results, mpl):
    det, _, _ = results
    td = det.assign_coords(time=("time", (det.time.values * 1e9).astype("timedelta64[ns]"),
                                 det.time.attrs))
    fig = plots.figure(td, "envelope", "girder_disp_z", span=2)
    np.testing.assert_allclose(fig.axes[0].lines[0].get_xdata(), det.time.values,
                               atol=1e-9)


def test_epsd_map_is_per_hertz_and_integrates_to_the_variance(results, mpl):
    _, pem, _ = results
    el = governing(pem.girder_acc_z_max)
    fig = plots.figure(pem, "epsd", "girder_acc_z")
    mesh = fig.axes[0].collections[0]
    S_f = np.ma.filled(mesh.get_array(), 0.0).reshape(pem.sizes["wavenumber"], -1)
    f_edges = mesh.get_coordinates()[:, 0, 1]
    v = pem.attrs["speed"]
    f = pem.wavenumber.values * v / (2 * math.pi)
    np.testing.assert_allclose(0.5 * (f_edges[1:] + f_edges[:-1]), f, rtol=1e-12)
    var = (S_f * np.diff(f_edges)[:, None]).sum(0)             # Σ_k S_f Δf_k
    std = pem.girder_acc_z_std.sel(el).sel(time=pem.psd_time).values
    np.testing.assert_allclose(var, std**2, rtol=1e-9, atol=1e-12 * np.max(std**2))
    assert "Hz" in fig.axes[0].get_ylabel()
    assert f"span {el['span']}" in fig.get_suptitle()


def test_compare_overlays_pem_and_monte_carlo(results, mpl):
    _, pem, mc = results
    el = governing(pem.girder_acc_z_max)
    fig = plots.figure(pem, "compare", "girder_acc_z", other=mc)
    top, mid, low = fig.axes
    s_p = pem.girder_acc_z_std.sel(el).values
    s_m = mc.girder_acc_z_std.sel(el).values
    np.testing.assert_allclose(mid.lines[0].get_ydata(), s_p)
    np.testing.assert_allclose(mid.lines[1].get_ydata(), s_m)
    ratio = low.lines[0].get_ydata()
    keep = s_p > 0.05 * s_p.max()
    np.testing.assert_allclose(ratio[keep], s_m[keep] / s_p[keep], rtol=1e-12)
    assert np.all(np.isnan(ratio[~keep]))
    half = 1.96 / math.sqrt(2 * (6 - 1))                       # 95 % band of a sample σ
    assert f"±{half:.2f}" in low.texts[0].get_text()
    assert "PEM against Monte Carlo, N = 6" in fig.get_suptitle()


def test_sweep_draws_the_largest_element_against_the_longer_swept_dim(mpl):
    ds = sweep_dataset()
    fig = plots.figure(ds, "sweep", "rail_disp_z")
    assert len(fig.axes) == 4                                  # max, peak, mean_max, std_max
    for ax, suffix in zip(fig.axes, ("_max", "_peak", "_mean_max", "_std_max")):
        values = ds["rail_disp_z" + suffix].values             # (damping, speed, span, side)
        assert len(ax.lines) == 2                              # one per damping ratio
        for j, line in enumerate(ax.lines):
            np.testing.assert_allclose(line.get_xdata(), ds.speed_kmh.values)
            np.testing.assert_allclose(line.get_ydata(), values[j].max(axis=(1, 2)) * 1e3)
        assert {t.get_text() for t in ax.texts} == {"damping = 0.01", "damping = 0.02"}
        assert "[mm]" in ax.get_ylabel()
    assert "[km h⁻¹]" in fig.axes[-1].get_xlabel()
    assert fig.axes[0].get_title(loc="left").startswith("max over time of |mean| + 3σ")
    one = sweep_dataset(two_dims=False)[["rail_disp_z_max"]]          # a deterministic sweep
    fig = plots.figure(one, "sweep", "rail_disp_z", side="left")
    (ax,) = fig.axes
    np.testing.assert_allclose(ax.lines[0].get_ydata(),
                               one.rail_disp_z_max.sel(side="left").max("span") * 1e3)
    assert ax.get_title(loc="left") == "max over time of |y|, largest over the spans"


def test_convergence_is_log_log_one_line_per_response(mpl):
    ds = convergence_dataset()
    fig = plots.figure(ds, "convergence")
    assert len(fig.axes) == 4
    n = ds.n_coordinates.values
    for ax, suffix in zip(fig.axes, plots.CONVERGENCE_ERRORS):
        assert ax.get_xscale() == "log" and ax.get_yscale() == "log"
        # one line per response, in the order of docs/results.md
        assert [line.get_label() for line in ax.lines] == ["carbody_acc_z", "wheel_force_z",
                                                           "girder_acc_z"]
        for line in ax.lines:
            e = ds[line.get_label() + suffix].values
            np.testing.assert_allclose(line.get_xdata(), n)
            np.testing.assert_allclose(line.get_ydata(), np.where(e > 0, e, np.nan))
        assert {t.get_text() for t in ax.texts} == {"girder_acc_z", "wheel_force_z",
                                                    "carbody_acc_z"}
    fig = plots.figure(ds, "convergence", "wheel_force_z")
    assert all([line.get_label() for line in ax.lines] == ["wheel_force_z"]
               for ax in fig.axes)


# --------------------------------------------------------------------------- refusals


def test_refusals_name_what_is_missing(results, tmp_path, mpl):
    det, pem, mc = results
    with pytest.raises(ValueError, match="unknown figure kind 'map'"):
        plots.plot(pem, kinds=["map"], outdir=tmp_path)
    with pytest.raises(ValueError, match="'girder_acc_x' is not in the dataset"):
        plots.plot(pem, responses=["girder_acc_x"], outdir=tmp_path)
    with pytest.raises(ValueError, match="compare.*second result"):
        plots.plot(pem, kinds=["compare"], responses=["girder_acc_z"], outdir=tmp_path)
    with pytest.raises(ValueError, match="output.psd"):
        plots.figure(mc, "epsd", "girder_acc_z")
    with pytest.raises(ValueError, match="std"):
        plots.figure(det, "std", "girder_acc_z")
    with pytest.raises(TypeError, match="'wheelset' is not a dim of girder_acc_z"):
        plots.figure(pem, "envelope", "girder_acc_z", wheelset=1)
    with pytest.raises(ValueError, match="span = 7 is not an element"):
        plots.figure(pem, "envelope", "girder_acc_z", span=7)
    assert not list(tmp_path.iterdir())                        # nothing written


def test_missing_matplotlib_names_the_extra(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "matplotlib", None)          # import fails
    with pytest.raises(ImportError, match=r"pip install modaltsb\[plot\]"):
        plots.plot(convergence_dataset(), outdir=tmp_path)
    with pytest.raises(ImportError, match=r"modaltsb\[plot\]"):
        plots.figure(convergence_dataset(), "convergence")
