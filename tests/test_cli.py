"""The command line: modes and run on small cases, netCDF round trips."""

import subprocess
import sys

import numpy as np
import xarray as xr

from modaltsb.cli import main
from modaltsb.results import open_result

SMALL = ["--set", "bridge.n_spans=1", "--set", "approach.length_before=0",
         "--set", "approach.length_after=0", "--set", "reduction.method=craig_bampton"]


def test_modes_prints_table_and_writes_netcdf(tmp_path, capsys):
    out = tmp_path / "modes.nc"
    assert main(["modes", *SMALL, "--full", "-n", "5", "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "girder vertical" in text and "rel. error" in text
    ds = open_result(out)
    assert ds.frequency.attrs["units"] == "Hz" and ds.sizes["mode"] == 5
    assert np.all(np.abs(ds.relative_error.values) < 1e-4)
    assert int(ds.n_dofs_full) > int(ds.n_dofs_reduced)
    assert "[bridge]" in ds.attrs["case"]


def test_run_axle_load_on_girder(tmp_path, capsys):
    out = tmp_path / "run.nc"
    args = ["run", "--set", "track.kind=none", "--set", "bridge.n_spans=1",
            "--set", "bridge.supports=rigid", "--set", 'train.cars=["p"]',
            "--set", "vehicles.p.kind=axle_loads", "--set", "vehicles.p.positions=[0.0]",
            "--set", "vehicles.p.loads=[1e5]", "--set", "analysis.dt=0.002",
            "--set", "analysis.run_in=0", "-o", str(out)]
    assert main(args) == 0
    assert "girder_disp_z" in capsys.readouterr().out
    ds = open_result(out)
    assert ds.girder_disp_z.attrs["units"] == "m" and ds.time.attrs["units"] == "s"
    assert float(ds.girder_disp_z.min()) < 0.0            # z up: the girder sags
    xr.testing.assert_allclose(ds.wheel_force_z.isel(time=0, drop=True),
                               ds.static_wheel_load, rtol=1e-9)


def test_python_m_entry_point_reports_bad_override():
    out = subprocess.run([sys.executable, "-m", "modaltsb", "run", "--set",
                          "analysis.speed_kmh=-5"], capture_output=True, text=True)
    assert out.returncode == 2
    assert "analysis.speed_kmh = -5.0: must be > 0" in out.stderr
