"""Every study of ``studies/`` runs its small default and writes its files; each is checked
against the physics it is about (orders, trends, closed forms)."""

import math
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import modaltsb
from modaltsb.errors import CaseError

STUDIES = Path(__file__).resolve().parents[1] / "studies"
sys.path.insert(0, str(STUDIES))

import frequency_count  # noqa: E402
import hslm  # noqa: E402
import mode_truncation  # noqa: E402
import parameters  # noqa: E402
import pem_vs_monte_carlo  # noqa: E402
import speed_sweep  # noqa: E402
import time_step  # noqa: E402

pytest.importorskip("matplotlib")


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)     # contact loss of the tiny cases
        yield


def _written(out: Path, *names):
    for n in names:
        assert (out / n).is_file(), n
    text = (out / "README.md").read_text(encoding="utf-8")
    assert "Small-default output" in text and "**Question.**" in text
    return text


def test_every_study_has_a_question_and_a_small_default():
    scripts = sorted(p.stem for p in STUDIES.glob("*.py") if not p.stem.startswith("_"))
    assert scripts == ["frequency_count", "hslm", "mode_truncation", "parameters",
                       "pem_vs_monte_carlo", "speed_sweep", "time_step"]
    for name in scripts:
        mod = sys.modules[name]
        assert "?" in mod.__doc__.split("\n\n")[0] and "--full" in mod.__doc__
        assert mod.main.__defaults__[0] is False          # full=False: the small default


def test_pem_vs_monte_carlo(tmp_path):
    ds = pem_vs_monte_carlo.main(outdir=tmp_path)
    _written(tmp_path, "pem_vs_monte_carlo.nc", "error_against_samples.png")
    assert list(ds.n_samples.values) == [8, 32]
    assert "derailment_coefficient" not in ds.response.values
    # a sample σ scatters as 1/√(2(N − 1)) about σ_PEM: at N = 32 the median of
    # |σ_MC/σ_PEM − 1| stays within twice that for every response (a σ wrong by √2, a PSD
    # off by a factor 2, would give 0.41), and the worst over the record shrinks with N
    assert (ds.ratio_median.sel(n_samples=32) < 2 / math.sqrt(2 * 31)).all()
    worst = ds.ratio_max.max("response").values
    assert worst[1] < worst[0]
    assert ds.attrs["n_needed"] > 32 and ds.attrs["cost_ratio"] > 0


def test_samples_needed_and_cost_closed_forms():
    n = np.array([50.0, 200.0, 1000.0])
    worst = 3.0 / np.sqrt(2 * n)                       # exactly c/√(2N), c = 3
    N, how, c, slope = pem_vs_monte_carlo.samples_needed(n, worst, 0.02)
    assert how == "extrapolated" and c == pytest.approx(3.0)
    assert slope == pytest.approx(-0.5) and N == math.ceil((3.0 / 0.02) ** 2 / 2)
    assert pem_vs_monte_carlo.samples_needed(n, worst, 0.1)[:2] == (1000, "measured")
    t, model = pem_vs_monte_carlo.wall_time_at(n, 2.0 + 0.5 * n, 4000.0)
    assert t == pytest.approx(2002.0) and "straight line" in model


def test_frequency_count(tmp_path):
    ds = frequency_count.main(outdir=tmp_path)
    _written(tmp_path, "frequency_count.nc", "error_against_count.png")
    # the German spectrum falls as Ω⁻⁴: four log-spaced cells follow it, four uniform ones
    # put three quarters of the grid where there is little power
    worst = ds.worst.sel(n_wavenumbers=4)
    assert float(worst.sel(grid="log_wavelength")) < float(worst.sel(grid="uniform"))
    assert ds.attrs["reference"] == "log_wavelength, 8 wavenumbers"


def test_mode_truncation_and_the_papers_frequencies(tmp_path):
    ds = mode_truncation.main(outdir=tmp_path)
    text = _written(tmp_path, "mode_truncation.nc", "frequencies.nc", "convergence.png")
    assert list(ds.truncation.values) == [50.0, 200.0]
    assert "wheel_force_z" in text and "5.58" in text
    modes, case = mode_truncation.frequencies(False)
    rows = {r[0]: r for r in mode_truncation.paper_table(modes, case)}
    # our girder inputs give S1's 5.72 Hz for the girder alone on rigid supports
    assert rows[mode_truncation.PAPER["f1_girder"][1]][2] == pytest.approx(5.72, rel=1e-3)
    # the span's first vertical mode lies below the girder with the track's mass on rigid
    # supports (the elastic bearings soften it), and within 10 % of it
    t = case.track
    rigid = mode_truncation.girder_alone_f1(case) * math.sqrt(
        case.bridge.girder_mass / (case.bridge.girder_mass + t.slab_mass + 2 * t.rail_mass))
    f1 = rows[mode_truncation.PAPER["f1"][1]][2]
    assert 0.9 * rigid < f1 < rigid


def test_time_step_shows_second_order(tmp_path):
    ds = time_step.main(outdir=tmp_path)
    _written(tmp_path, "time_step.nc", "error_against_dt.png")
    # Newmark's average acceleration is of second order: the σ of the car body and the
    # wheel force converge with p ≈ 2 from the three finest steps
    for r in ("carbody_acc_z", "wheel_force_z"):
        assert 1.6 < float(ds.order.sel(statistic="std", response=r)) < 2.4
    assert 1.7 < float(ds.order.sel(statistic="std").median()) < 2.3


def test_speed_sweep(tmp_path):
    ds = speed_sweep.main(outdir=tmp_path)
    text = _written(tmp_path, "speed_sweep.nc", "sweep_girder_acc_z.png")
    assert list(ds.speed_kmh.values) == [200.0, 300.0]
    assert "deck_acceleration" in text
    # faster: the same profile excites higher frequencies (S(ω) = S(Ω)/v, a ~ ω²)
    s = ds.girder_acc_z_std_max.max("span")
    assert float(s.sel(speed_kmh=300.0)) > float(s.sel(speed_kmh=200.0))


def test_speed_sweep_extends_a_previous_result(tmp_path, monkeypatch):
    first = speed_sweep.main(outdir=tmp_path / "a")
    ds = speed_sweep.main(outdir=tmp_path / "b", speeds=(250.0, 200.0),
                          previous=[tmp_path / "a" / "speed_sweep.nc"])
    assert list(ds.speed_kmh.values) == [200.0, 250.0, 300.0]
    assert ds.attrs["sweep_points_run"] == 3          # 2 in the first call, 1 now
    assert " at 200-300 km/h" in ds.attrs["title"]     # the speeds swept, not the base's
    for v in (200.0, 300.0):                          # the earlier points, unchanged
        xr.testing.assert_identical(ds.girder_acc_z_max.sel(speed_kmh=v),
                                    first.girder_acc_z_max.sel(speed_kmh=v))
    assert "| 200 km/h | 250 km/h | 300 km/h |" in (tmp_path / "b" / "README.md").read_text()
    import modaltsb.sweep

    def no_run(*args, **kwargs):
        raise AssertionError("the sweep ran before the refusal")

    monkeypatch.setattr(modaltsb.sweep, "sweep", no_run)      # refused before any work
    with pytest.raises(CaseError, match="another case"):
        speed_sweep.main(outdir=tmp_path / "c", overrides=["analysis.dt=5e-4"],
                         previous=[tmp_path / "a" / "speed_sweep.nc"])
    with pytest.raises(CaseError, match="holds the point speed_kmh=200"):
        speed_sweep.main(outdir=tmp_path / "c", speeds=(350.0,),
                         previous=[tmp_path / "a" / "speed_sweep.nc",
                                   tmp_path / "b" / "speed_sweep.nc"])
    assert not (tmp_path / "c" / "README.md").exists()


def test_hslm(tmp_path):
    ds = hslm.main(outdir=tmp_path)
    _written(tmp_path, "hslm.nc", "envelope.png")
    # on rigid supports the model's f1 is the Euler-Bernoulli closed form
    assert ds.attrs["f1"] == pytest.approx(ds.attrs["f1_closed_form"], rel=1e-3)
    assert hslm.en1991_damping(32.5) == 0.01
    assert hslm.en1991_damping(10.0) == pytest.approx(0.017)
    (i, v1), *_ = hslm.resonance_speeds(ds.attrs["f1"], 18.0)
    assert i == 1 and v1 == pytest.approx(3.6 * ds.attrs["f1"] * 18.0)
    # HSLM-A1 (D = 18 m) resonates at f1 D = 363 km/h: the 360 km/h run is the largest
    acc = ds.acc_max.sel(train="hslm_a1")
    assert float(acc.sel(speed_kmh=360.0)) > 2 * float(acc.sel(speed_kmh=300.0))
    # the sweep's deck verdict is the midspan acceleration low-pass filtered at f_c: the
    # same as filtering the run's own history here
    from modaltsb.post.verdicts import lowpass
    one = modaltsb.run(hslm.bridge_case(1).replace(
        {"train.cars": ["hslm_a1"], "analysis.speed_kmh": 360.0}))
    a_z = one.girder_acc_z.transpose(..., "time").values
    direct = np.max(np.abs(lowpass(a_z, float(one.attrs["dt"]), ds.attrs["f_c"])))
    assert float(acc.sel(speed_kmh=360.0)) == pytest.approx(direct, rel=1e-12)


def test_parameters(tmp_path):
    ds = parameters.main(outdir=tmp_path)
    _written(tmp_path, "parameters.nc", "tornado.png")
    # softer bearings let the girder deflect more, stiffer ones less
    c = ds.change.sel(response="girder_disp_z", group="bearing stiffness")
    assert float(c.sel(factor=0.5)) > 0 > float(c.sel(factor=1.5))
    assert ds.attrs["read_back"] == "none"


def test_parameters_resume_from_saved_runs(tmp_path):
    """With a folder of saved runs the study saves its nine runs; run again, it reads all
    of them back (a stopped study resumes) and gives the same table."""
    runs = tmp_path / "runs"
    first = parameters.main(outdir=tmp_path / "a", groups=["bearing stiffness"], saved=runs)
    assert len(list(runs.glob("*.nc"))) == 3 and first.attrs["read_back"] == "none"
    again = parameters.main(outdir=tmp_path / "b", groups=["bearing stiffness"], saved=runs)
    assert all(f"{label}:" in again.attrs["read_back"]
               for label in ("baseline", "bearing stiffness × 0.5", "bearing stiffness × 1.5"))
    assert np.array_equal(again.maximum.values, first.maximum.values)
    readme = (tmp_path / "b" / "README.md").read_text()
    assert "Saved runs" in readme
    # a subset of the groups says so, and its command names the group
    assert "not run: fastener stiffness, CA mortar stiffness, car suspension." in readme
    assert 'python studies/parameters.py --group "bearing stiffness"' in readme
    # each saved file is the summary: the maxima alone, with their units and the case
    for path in runs.glob("*.nc"):
        ds = modaltsb.open_result(path)
        assert ds.data_vars and all(v.endswith("_max") for v in ds.data_vars)
        assert all(ds[v].attrs["units"] for v in ds.data_vars)
        assert ds.attrs["study_part"].startswith("summary ") and "case" in ds.attrs
        assert path.stat().st_size < 100_000


def test_parameters_summary_holds_the_maxima_of_the_whole_result(tmp_path):
    """The summary's maxima are those of the whole result, and a saved whole run is not
    taken for a summary (nor a summary for a whole run)."""
    import _study

    case = modaltsb.load_case(overrides=parameters.SMALL)
    whole = _study.run(case, saved=tmp_path).result
    part = parameters.summary(whole)
    assert parameters.maxima(part) == parameters.maxima(whole)
    assert all(part[f"{r}_max"].attrs["units"] == whole[r].attrs["units"]
               for r in parameters.maxima(whole))
    kept = _study.run(case, saved=tmp_path, keep=parameters.summary)
    assert kept.read_from is None and set(kept.result.data_vars) == set(part.data_vars)
    # the summary has a file of its own: the whole run is still there, and both read back
    assert len(list(tmp_path.glob("*.nc"))) == 2
    assert _study.run(case, saved=tmp_path, keep=parameters.summary).read_from is not None
    assert _study.run(case, saved=tmp_path).read_from is not None
    assert (_study.run(case, saved=tmp_path).read_from
            != _study.run(case, saved=tmp_path, keep=parameters.summary).read_from)

    # another keep does not read back the summary
    def other(ds):
        return parameters.summary(ds)[["wheel_force_z_max"]]

    assert _study.run(case, saved=tmp_path, keep=other).read_from is None
    assert _study._part(other) != _study._part(parameters.summary)
    # the same summary loaded under another module name (as a script it is __main__,
    # whose guarded command line cannot run here):
    # the same part, so what the command line saved the tests read back, and the reverse
    import importlib.util

    spec = importlib.util.spec_from_file_location("a_script", STUDIES / "parameters.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    assert script.summary.__module__ == "a_script"
    assert _study._part(script.summary) == _study._part(parameters.summary)


def test_parameters_summary_of_a_random_run(tmp_path):
    """On a PEM result the summary passes <name>_max through (|mean| + k sigma, with its
    k), and the study labels its statistic with that k."""
    import _study

    SMALL_RANDOM = _study.SMALL_RANDOM
    case = modaltsb.load_case(overrides={**parameters.SMALL, **SMALL_RANDOM,
                                         "analysis.method": "pem", "output.k": 2.5})
    whole = _study.run(case).result
    part = parameters.summary(whole)
    for r in parameters.maxima(whole):
        np.testing.assert_array_equal(part[f"{r}_max"].values, whole[f"{r}_max"].values)
        assert part[f"{r}_max"].attrs["k"] == 2.5
    assert parameters.maxima(part) == parameters.maxima(whole)
    ds = parameters.main(outdir=tmp_path, groups=["bearing stiffness"], factors=(1.5,),
                         overrides={**SMALL_RANDOM, "analysis.method": "pem",
                                    "output.k": 2.5})
    assert ds.attrs["statistic"] == "largest over the elements of <name>_max (|mean| + 2.5 sigma)"


def test_scaled_suspension_copies_the_car():
    from modaltsb.vehicle.train import vehicle_spec

    case = modaltsb.load_case(overrides={"train.cars": ["trailer", "motor", "trailer"]})
    soft = parameters.scaled(case, "car suspension", 0.5)
    assert soft.train.cars == ("trailer_k50", "motor_k50", "trailer_k50")
    for new, old in (("trailer_k50", "trailer"), ("motor_k50", "motor")):
        a, b = vehicle_spec(soft, new)[1], vehicle_spec(case, old)[1]
        assert a.k_pz == 0.5 * b.k_pz and a.k_sy == 0.5 * b.k_sy and a.c_pz == b.c_pz
    stiff = parameters.scaled(case, "bearing stiffness", 1.5)
    assert stiff.bridge.bearing_stiffness_z == 1.5 * case.bridge.bearing_stiffness_z


def test_time_step_resumes_from_saved_runs(tmp_path):
    """With a folder of saved runs the time-step study saves one run per Δt; run again,
    it reads them all back and gives the same errors."""
    runs = tmp_path / "runs"
    first = time_step.main(outdir=tmp_path / "a", saved=runs)
    assert len(list(runs.glob("*.nc"))) == 3 and first.attrs["read_back"] == "none"
    again = time_step.main(outdir=tmp_path / "b", saved=runs)
    assert all(f"dt = {h:g} ms:" in again.attrs["read_back"] for h in (1, 0.5, 0.25))
    assert np.array_equal(again.error.values, first.error.values, equal_nan=True)


def test_a_saved_run_is_read_back_for_the_same_case_only(tmp_path, monkeypatch):
    """A study's saved run is read back, with its wall time and warnings, for the same case
    and code; another case, an edited file, a run made by other code and an unreadable
    file are run again."""
    import _study

    case = modaltsb.load_case(overrides={**_study.SMALL, "track.kind": "rigid",
                                         "analysis.duration": 0.02,
                                         "irregularity.n_wavenumbers": 100})
    first = _study.run(case, saved=tmp_path)
    assert first.read_from is None and len(list(tmp_path.glob("*.nc"))) == 1
    assert len(first.warnings) == 2                   # two keys a deterministic run ignores
    calls = []
    monkeypatch.setattr(modaltsb, "run", lambda *a, **k: calls.append(a) or first.result)
    again = _study.run(case, saved=tmp_path)
    assert not calls and again.read_from is not None
    assert again.wall_time == first.wall_time and again.warnings == first.warnings
    np.testing.assert_array_equal(again.result.carbody_acc_z.values,
                                  first.result.carbody_acc_z.values)
    # another case (another digest), and a file whose case text was edited: both run
    other = case.replace({"analysis.speed_kmh": 190.0})
    assert _study.run(other, saved=tmp_path).read_from is None and len(calls) == 1
    path = again.read_from
    ds = modaltsb.open_result(path)
    ds.attrs["case"] = ds.attrs["case"].replace("200", "210")
    from modaltsb.results import write_netcdf
    write_netcdf(ds, path, overwrite=True)
    assert _study.run(case, saved=tmp_path).read_from is None and len(calls) == 2
    assert _study.run(case, saved=tmp_path).read_from == path      # rewritten: read back
    # made by other code, or unreadable: run again
    monkeypatch.setattr(_study, "code_identity", lambda: "modaltsb 0.0, commit other")
    assert _study.run(case, saved=tmp_path).read_from is None and len(calls) == 3
    path.write_bytes(b"not a netCDF file")
    assert _study.run(case, saved=tmp_path).read_from is None and len(calls) == 4


def test_code_identity_follows_the_package_files(tmp_path):
    """A saved run is keyed on the files of the package that runs: an edit, a new module,
    a removed one and a data file each change the identity; compiled caches and files
    outside the package do not; odd names, broken links and nested folders do not stop
    it."""
    import os

    import _study

    pkg = tmp_path / "modaltsb"
    (pkg / "data").mkdir(parents=True)
    (pkg / "a.py").write_text("x = 1\n")
    (pkg / "data" / "case.toml").write_text("n = 1\n")
    (tmp_path / "docs.md").write_text("one\n")
    first = _study.code_identity(pkg)
    assert first.startswith(f"modaltsb {modaltsb.__version__}, package ")
    assert _study.code_identity(pkg) == first                     # deterministic
    (tmp_path / "docs.md").write_text("two\n")                   # outside the package
    (pkg / "__pycache__").mkdir()
    (pkg / "__pycache__" / "a.cpython-311.pyc").write_bytes(b"\0compiled")
    (pkg / "b.pyc").write_bytes(b"\0compiled")
    assert _study.code_identity(pkg) == first
    seen = {first}
    (pkg / "a.py").write_text("x = 2\n")
    seen.add(_study.code_identity(pkg))
    (pkg / "data" / "case.toml").write_text("n = 2\n")
    seen.add(_study.code_identity(pkg))
    (pkg / "c.py").write_text("")
    seen.add(_study.code_identity(pkg))
    (pkg / "c.py").unlink()
    (pkg / "d.py").write_text("")                        # same content, another name
    seen.add(_study.code_identity(pkg))
    assert len(seen) == 5
    (pkg / "sub" / "deep").mkdir(parents=True)
    (pkg / "sub" / "deep" / "e.py").write_text("y = 1\n")
    os.symlink(tmp_path / "missing", pkg / "broken")
    odd = os.fsencode(str(pkg)) + b"/caf\xe9.py"                   # not UTF-8
    try:
        with open(odd, "wb") as f:
            f.write(b"z = 1\n")
    except OSError:                                      # a file system that refuses it
        pass
    last = _study.code_identity(pkg)
    assert last not in seen and _study.code_identity(pkg) == last
    # the default is the package that is imported
    assert _study.code_identity() == _study.code_identity(Path(modaltsb.__file__).parent)
