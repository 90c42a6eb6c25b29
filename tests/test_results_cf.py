"""Result files: CF attributes, the IOOS compliance checker, provenance, paths and modes."""

import json
import os
import re
import stat

import numpy as np
import pytest
import xarray as xr

from modaltsb import run
from modaltsb.case import case_to_toml, load_case
from modaltsb.results import (
    TIME_UNITS_ON_DISK,
    OutputPathError,
    case_title,
    check_output_path,
    finalize,
    open_result,
    write_netcdf,
)

from cases import ONE_SPAN

SHORT = {**ONE_SPAN, "analysis.duration": 0.03}
RANDOM = {**SHORT, "analysis.workers": 1, "irregularity.n_wavenumbers": 4,
          "irregularity.grid": "log_wavelength", "irregularity.wavelength_min": 5.0,
          "irregularity.components": ["vertical"]}
CASES = {
    "deterministic": SHORT,
    "pem": {**RANDOM, "analysis.method": "pem", "output.psd": ["girder_acc_z"]},
    "monte_carlo": {**RANDOM, "analysis.method": "monte_carlo", "analysis.n_samples": 3},
}


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """One small result of each method, in memory and written."""
    folder = tmp_path_factory.mktemp("results")
    out = {}
    for method, overrides in CASES.items():
        ds = run(load_case(overrides=overrides))
        out[method] = (ds, write_netcdf(ds, folder / f"{method}.nc"))
    return out


#: The checker's run time grows with the square of the variable count (40 s for a whole
#: small random result): it checks every kind of variable once, in one response family.
CHECKED = ("girder_acc_z",)


def _checked_subset(ds: xr.Dataset) -> xr.Dataset:
    from modaltsb.solvers.deterministic import RESPONSE_ATTRS

    def keep(name):
        base = next((b for b in RESPONSE_ATTRS if name == b or name.startswith(b + "_")), None)
        return base is None or base in CHECKED

    return ds[[n for n in ds.data_vars if keep(n)]]


def _tiny(**attrs) -> xr.Dataset:
    """A result-shaped dataset without a run."""
    t = np.linspace(0.0, 0.01, 11)
    return xr.Dataset(
        {"girder_disp_z": (("span", "time"), np.sin(t)[None] * 1e-3,
                           {"units": "m", "long_name": "vertical displacement"})},
        coords={"time": ("time", t, {"units": "s", "long_name": "time", "standard_name": "time"}),
                "span": ("span", [1], {"long_name": "span number"})},
        attrs={"modaltsb_version": "test", "method": "deterministic", "dt": 0.001, **attrs})


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


# ------------------------------------------------------------------ CF and the checker
@pytest.mark.parametrize("method", list(CASES))
def test_compliance_checker_reports_no_errors(files, method, tmp_path):
    """IOOS compliance checker, suite cf:1.11: no error (high priority) at all; the only
    warnings are the documented cell_methods names 'time' / 'realization' that CF §7.3
    allows as standard names (docs/results.md)."""
    runner = pytest.importorskip("compliance_checker.runner",
                                 reason="compliance-checker is not installed (test extra)")
    runner.CheckSuite.load_all_available_checkers()
    report = tmp_path / "report.json"
    path = write_netcdf(_checked_subset(files[method][0]), tmp_path / "checked.nc")
    runner.ComplianceChecker.run_checker(str(path), ["cf:1.11"], 0, "normal",
                                         output_filename=str(report), output_format="json")
    result = next(iter(json.loads(report.read_text()).values()))
    failing = lambda group: [r for r in result[group] if r["value"][0] < r["value"][1]]  # noqa: E731
    assert failing("high_priorities") == []
    for r in failing("medium_priorities") + failing("low_priorities"):
        assert r["name"] == "§7.3 Cell Methods", r
        for msg in r["msgs"]:
            assert re.search(r"name component (time|realization) does not match", msg), msg


@pytest.mark.parametrize("method", list(CASES))
def test_every_variable_has_units_long_name_and_statistics_cell_methods(files, method):
    ds = open_result(files[method][1])
    for name, var in ds.variables.items():
        assert var.attrs.get("long_name"), name
        if var.dtype.kind in "iufcb":
            assert var.attrs.get("units"), name
    stats = {"_std": "realization: standard_deviation", "_max": "time: maximum",
             "_peak": "time: maximum_absolute_value realization: mean",
             "_sample_max": "time: maximum_absolute_value"}
    found = 0
    for name in ds.data_vars:
        for suffix, expected in stats.items():
            base = name[:-len(suffix)]
            if name.endswith(suffix) and base in ds and not base.endswith("_sample"):
                assert expected in ds[name].attrs["cell_methods"], name
                found += 1
        if name in ("wheel_force_z", "girder_acc_z"):
            cm = ds[name].attrs["cell_methods"]
            assert cm == ("time: point" if method == "deterministic"
                          else "time: point realization: mean")
    assert found > 0 or method == "deterministic"
    assert "cell_methods" not in ds.get("irregularity_psd", xr.DataArray()).attrs


def test_time_reads_back_as_seconds_and_as_cf_time(files):
    ds, path = files["pem"]
    back = open_result(path)
    np.testing.assert_array_equal(back.time.values, ds.time.values)
    assert back.time.attrs["units"] == "s" and back.psd_time.attrs["units"] == "s"
    with xr.open_dataset(path, decode_times=False) as raw:
        assert raw.time.attrs["units"] == TIME_UNITS_ON_DISK
        assert "_FillValue" not in raw.time.encoding or raw.time.encoding["_FillValue"] is None
        np.testing.assert_array_equal(raw.time.values, ds.time.values)
    with xr.open_dataset(path) as decoded:               # plain xarray: CF datetimes
        seconds = (decoded.time.values - np.datetime64("1970-01-01")) / np.timedelta64(1, "s")
        np.testing.assert_allclose(seconds, ds.time.values, rtol=0, atol=1e-9)


@pytest.mark.parametrize("method", list(CASES))
def test_round_trip_keeps_the_numbers_and_the_case(files, method):
    ds, path = files[method]
    back = open_result(path)
    for name in ds.data_vars:
        np.testing.assert_array_equal(back[name].values, ds[name].values, err_msg=name)
    assert back.attrs["case"] == ds.attrs["case"] == case_to_toml(load_case(
        overrides=CASES[method]))


# ------------------------------------------------------------------ provenance
@pytest.mark.parametrize("method", list(CASES))
def test_global_attributes(files, method):
    ds = open_result(files[method][1])
    a = ds.attrs
    assert a["Conventions"] == "CF-1.11" and a["method"] == method
    assert re.match(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ \S", a["history"])
    assert a["source"].startswith("modaltsb ")
    assert "unreduced" in a["reduction"] or "Craig-Bampton" in a["reduction"]
    assert "output times from 0" in a["time_grid"]
    if method != "deterministic":
        assert "4 wavenumbers, log_wavelength grid" in a["wavenumber_grid"]
    if method == "monte_carlo":
        assert a["seed"] == load_case(overrides=CASES[method]).analysis.seed
    assert "1 × 10 m simply supported span" in a["title"]
    assert "200 km/h" in a["title"] and "trailer" in a["title"]


def test_title_says_what_was_run_after_overrides():
    default = load_case()
    assert "9 × 32.5 m" in case_title(default, "deterministic")
    one = load_case(overrides={"bridge.n_spans": 1, "bridge.span_length": 25.0,
                               "track.kind": "none", "train.cars": ["hslm_a1"],
                               "analysis.speed_kmh": 250.0, "analysis.method": "pem"})
    title = case_title(one, "pem")
    assert title.startswith("PEM random response: 1 × 25 m simply supported span without "
                            "track")
    assert default.title not in title and "hslm_a1" in title and "250 km/h" in title
    own = load_case(overrides={"title": "my bridge", "bridge.n_spans": 2})
    assert case_title(own, "modes").startswith("my bridge (natural frequencies: 2 × 32.5 m")


def test_finalize_is_idempotent():
    ds = finalize(_tiny())
    again = finalize(ds.copy(deep=True))
    assert again.attrs == ds.attrs
    assert again.girder_disp_z.attrs["cell_methods"] == "time: point"


# ------------------------------------------------------------------ paths and files
def test_written_with_the_users_umask(tmp_path):
    ds = _tiny()
    old = os.umask(0o022)
    try:
        assert _mode(write_netcdf(ds, tmp_path / "a.nc")) == 0o644
        os.umask(0o077)
        assert _mode(write_netcdf(ds, tmp_path / "b.nc")) == 0o600
        os.umask(0o002)
        assert _mode(write_netcdf(ds, tmp_path / "c.nc")) == 0o664
    finally:
        os.umask(old)


def test_existing_output_is_kept_without_overwrite(tmp_path):
    path = tmp_path / "r.nc"
    path.write_text("precious")
    with pytest.raises(OutputPathError, match="exists: use --force"):
        write_netcdf(_tiny(), path, overwrite=False)
    assert path.read_text() == "precious"
    write_netcdf(_tiny(), path, overwrite=True)
    assert open_result(path).girder_disp_z.shape == (1, 11)


def test_output_path_checks(tmp_path):
    (tmp_path / "file.txt").write_text("x")
    for bad, needle in ((tmp_path, "is a directory"),
                        (tmp_path / "file.txt" / "r.nc", "is not a directory"),
                        ("/proc/r.nc", "/proc is a system folder"),
                        ("/sys/r.nc", "/sys is a system folder"),
                        ("/dev/null", "/dev is a system folder"),
                        ("", "give a file name")):
        with pytest.raises(OutputPathError, match=needle):
            check_output_path(bad, overwrite=True)
    deep = tmp_path / "new" / "folders" / "r.nc"
    assert check_output_path(deep) == deep
    assert not (tmp_path / "new").exists()               # checked, nothing created
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_unwritable_folder_is_refused(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(OutputPathError, match="cannot create files"):
            check_output_path(ro / "r.nc")
    finally:
        ro.chmod(0o700)


def _dead_pid() -> int:
    pid = 4_000_000
    while True:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return pid
        except PermissionError:
            pass
        pid += 1


def test_leftover_part_files_are_removed_by_the_next_write(tmp_path):
    dead = tmp_path / f".r.nc.{_dead_pid()}.part"
    legacy = tmp_path / "tmpab12cd.nc.part"
    live = tmp_path / f".r.nc.{os.getppid()}.part"        # a running writer: kept
    for f in (dead, legacy, live):
        f.write_bytes(b"")
    write_netcdf(_tiny(), tmp_path / "r.nc")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["r.nc", live.name])


def test_failed_write_leaves_nothing(tmp_path, monkeypatch):
    def fail(self, path, *a, **k):
        open(path, "wb").write(b"half")
        raise OSError("disk full")

    monkeypatch.setattr(xr.Dataset, "to_netcdf", fail)
    with pytest.raises(OSError, match="disk full"):
        write_netcdf(_tiny(), tmp_path / "r.nc")
    assert list(tmp_path.iterdir()) == []


def test_open_result_refuses_what_is_not_a_result(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        open_result(tmp_path / "none.nc")
    with pytest.raises(IsADirectoryError):
        open_result(tmp_path)
    (tmp_path / "text.nc").write_text("not netcdf")
    with pytest.raises(ValueError, match="not a readable netCDF file"):
        open_result(tmp_path / "text.nc")
    xr.Dataset({"x": ("i", [1.0])}).to_netcdf(tmp_path / "other.nc")
    with pytest.raises(ValueError, match="not written by modaltsb"):
        open_result(tmp_path / "other.nc")
