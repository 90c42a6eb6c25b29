"""Parametric sweeps on Dask distributed (modaltsb.sweep, issue 12).

Every sweep here is checked against the same points run one by one in this process with
``modaltsb.run`` (one BLAS thread in both): the cluster must change nothing.  The cases are
tiny (axle loads on a 3-span girder without track, 0.25 s: about 0.1 s a point; a car on
rigid track for the critical-speed failure).  One LocalCluster of 2 worker processes with
one thread each serves the module; a scheduler and a worker started as processes on
127.0.0.1 serve the loopback and command-line tests; every process is stopped at the end.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import stat
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import modaltsb
from modaltsb.case import IgnoredKeyWarning
from modaltsb.errors import CaseError, CaseKeyError, ModelError
from modaltsb.results import OutputPathError, open_result
from modaltsb.sweep import point_case, sweep
from modaltsb.sweep.command import add_parser, main
from modaltsb.sweep.engine import local_cluster
from modaltsb.sweep.merge import merge
from modaltsb.sweep.spec import dim_names, make_spec, parse_spec
from modaltsb.sweep.store import CASE_FILE, MANIFEST, write_manifest, write_sweep
from modaltsb.sweep.summary import summarize
from modaltsb.threads import blas_threads

distributed = pytest.importorskip("distributed")
dask = pytest.importorskip("dask")

REPO = Path(__file__).resolve().parents[1]

#: Three 20 m spans without track on fork supports, three axle loads, 0.25 s.
LOADS = {
    "track.kind": "none", "bridge.supports": "rigid", "bridge.n_spans": 3,
    "bridge.span_length": 20.0, "bridge.girder_elements": 10,
    "approach.length_before": 0.0, "approach.length_after": 0.0, "analysis.run_in": 0.0,
    "analysis.speed_kmh": 250.0, "analysis.dt": 1e-3, "analysis.duration": 0.25,
    "reduction.method": "none",
    "train.cars": ["loads"], "vehicles.loads.kind": "axle_loads",
    "vehicles.loads.positions": [0.0, -2.5, -11.0],
    "vehicles.loads.loads": [1.7e5, 1.9e5, 1.2e5],
}
#: The same on diagonal system modes (a second reduction per structure).
MODAL = {**LOADS, "reduction.system_modes": "truncated", "reduction.system_damping": "diagonal",
         "reduction.system_cutoff_hz": 300.0}
#: One trailer car on rigid track, 0.2 s (its linear critical speed is about 617 km/h).
CAR = {"track.kind": "rigid", "train.cars": ["trailer"], "analysis.duration": 0.2,
       "analysis.dt": 1e-3}
#: A one-mass vehicle on rigid track, PEM with 6 wavenumbers.
PEM = {"track.kind": "rigid", "train.cars": ["qc"], "vehicles.qc.kind": "sprung_mass",
       "vehicles.qc.m_s": 1e4, "vehicles.qc.k_s": 4e5, "vehicles.qc.c_s": 2e4,
       "vehicles.qc.m_u": 300.0, "irregularity.components": ["vertical"],
       "analysis.duration": 0.2, "analysis.dt": 1e-3, "analysis.resolve_hz": 50.0,
       "analysis.method": "pem", "irregularity.n_wavenumbers": 6, "irregularity.grid": "uniform",
       "irregularity.wavelength_min": 5.0}


def _env() -> dict:
    return {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(REPO), *filter(None, [os.environ.get("PYTHONPATH")])])}


def _stop(procs) -> None:
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait(timeout=15)


@pytest.fixture(scope="module")
def client():
    """The sweep's LocalCluster of 2 worker processes, 1 thread each, on 127.0.0.1."""
    with local_cluster(2) as cluster, distributed.Client(cluster, set_as_default=False) as c:
        yield c


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    """``dask scheduler`` and one ``dask worker`` (1 thread) as processes on loopback."""
    folder = tmp_path_factory.mktemp("scheduler")
    info = folder / "scheduler.json"
    start = dict(cwd=folder, env=_env(), start_new_session=True, stdout=subprocess.DEVNULL,
                 stderr=subprocess.DEVNULL)
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler",
                               "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(info)], **start)]
    try:
        address, t0 = None, time.monotonic()
        while address is None:
            assert time.monotonic() - t0 < 60, "the scheduler did not start within 60 s"
            assert procs[0].poll() is None, "the scheduler exited"
            try:
                address = json.loads(info.read_text())["address"]
            except (OSError, ValueError, KeyError):
                time.sleep(0.1)
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker",
                                       address, "--nthreads", "1", "--nworkers", "1",
                                       "--no-dashboard", "--host", "127.0.0.1"], **start))
        yield address
    finally:
        _stop(procs)


def serial(case, params):
    """The sweep's points run here one by one: {grid index: summary}, and the cache."""
    spec, cache, out = make_spec(case, params), {}, {}
    with blas_threads():
        for index in spec.indices():
            out[index] = summarize(modaltsb.run(point_case(case, spec.overrides(index)), cache))
    return spec, out, cache


def assert_matches_serial(ds, spec, points, rtol=1e-12):
    """Every summary value of every point equals the serial run (relative to the
    response's largest value; text equal), and the outer join pads the rest with NaN."""
    for index, ref in points.items():
        at = ds.isel(dict(zip(spec.dims, index)))
        assert at.status.item() == "ok" and at.error.item() == ""
        for name, r in ref.data_vars.items():
            got = at[name]
            inside = got.sel({d: r[d].values for d in r.dims})
            if r.dtype.kind in "OUS":                # text (verdict_status): equal
                assert inside.values.tolist() == r.values.tolist(), (name, index)
                continue
            scale = float(np.nanmax(np.abs(r.values), initial=0.0))
            diff = np.abs(inside.values - r.values)
            np.testing.assert_array_equal(np.isnan(inside.values), np.isnan(r.values))
            assert np.nanmax(diff, initial=0.0) <= rtol * scale, (name, index)
            assert int(np.isnan(got.values).sum()) - int(np.isnan(r.values).sum()) == \
                got.size - r.size, name


# --------------------------------------------------------------------------- SPEC, names
def test_spec_lists_and_inclusive_ranges():
    assert parse_spec("200:350:10") == list(range(200, 351, 10))
    assert len(parse_spec("200:350:10")) == 16
    assert parse_spec("150:420:5")[-1] == 420 and len(parse_spec("150:420:5")) == 55
    assert parse_spec("0.1:0.3:0.1") == [0.1, 0.2, 0.3]           # decimal, 0.3 included
    assert parse_spec("350:200:-50") == [350, 300, 250, 200]
    assert parse_spec("0:1:0.3") == [0.0, 0.3, 0.6, 0.9]          # stop off the grid
    assert parse_spec("200,250.5,3e2") == [200, 250.5, 300.0]
    assert parse_spec('["hslm_a1"],["hslm_a2", "hslm_a3"]') == [["hslm_a1"],
                                                               ["hslm_a2", "hslm_a3"]]
    assert parse_spec("slab, none") == ["slab", "none"]
    assert parse_spec("true,false") == [True, False]
    for bad, why in [("1:2:0", "must not be 0"), ("2:1:1", "away from stop"), ("", "empty"),
                     ("1,,2", "empty value"), ("1,1", "repeats"), ('["a"', "TOML syntax"),
                     ("0:inf:1", "finite"), ("0:1e6:1e-3", "at most")]:
        with pytest.raises(CaseError, match=why):
            parse_spec(bad)


def test_dim_names_units_and_unknown_keys():
    assert dim_names(["analysis.speed_kmh", "bridge.n_spans"]) == ["speed_kmh", "n_spans"]
    assert dim_names(["track.rayleigh_band_hz", "bridge.rayleigh_band_hz", "bridge.n_spans"]) \
        == ["track__rayleigh_band_hz", "bridge__rayleigh_band_hz", "n_spans"]
    assert dim_names(["vehicles.x.time"]) == ["vehicles__x__time"]
    case = modaltsb.load_case(overrides=LOADS)
    spec = make_spec(case, {"analysis.speed_kmh": "200:300:50", "train.cars": [["a"], ["b"]]})
    speed, cars = spec.parameters
    assert (speed.dim, speed.unit, speed.values) == ("speed_kmh", "km h-1", (200, 250, 300))
    assert cars.unit is None and list(cars.coordinate()) == ["a", "b"]
    assert spec.shape == (3, 2) and spec.size == 6
    with pytest.raises(CaseKeyError, match="speed_kmh"):
        make_spec(case, {"analysis.sped_kmh": [200]})
    with pytest.raises(CaseError, match="at least one"):
        make_spec(case, {})
    for bad, why in [({"client": "tcp://127.0.0.1:9", "workers": 2}, "not both"),
                     ({"workers": 0}, "at least 1"), ({"keep": ["psd"]}, "keep"),
                     ({"errors": "ignore"}, "errors")]:
        with pytest.raises(CaseError, match=why):               # before any work
            sweep(case, {"analysis.speed_kmh": [200.0]}, **bad)


def test_point_case_runs_random_points_single_process():
    pem = point_case(modaltsb.load_case(overrides=PEM), {"analysis.speed_kmh": 200.0})
    assert pem.analysis.workers == 1 and pem.analysis.speed_kmh == 200.0
    det = point_case(modaltsb.load_case(overrides=LOADS), {"analysis.speed_kmh": 200.0})
    assert det.analysis.workers == modaltsb.load_case().analysis.workers   # not read there


def test_the_sweep_folder_is_written_with_the_users_umask(tmp_path):
    case = modaltsb.load_case(overrides=LOADS)
    old = os.umask(0o022)
    try:
        write_manifest(tmp_path / "s", case, {"analysis.speed_kmh": [200.0]}, False)
    finally:
        os.umask(old)
    for name in (MANIFEST, CASE_FILE):
        assert stat.S_IMODE((tmp_path / "s" / name).stat().st_mode) == 0o644, name


# --------------------------------------------------------------------------- summaries
def test_summary_of_a_deterministic_run_is_the_largest_magnitude():
    with blas_threads():
        ds = modaltsb.run(modaltsb.load_case(overrides=LOADS))
    s = summarize(ds)
    axis = ds.girder_acc_z.dims.index("time")
    np.testing.assert_array_equal(s.girder_acc_z_max.values,
                                  np.abs(ds.girder_acc_z.values).max(axis=axis))
    np.testing.assert_array_equal(s.wheel_force_z_max.values,
                                  np.abs(ds.wheel_force_z.values).max(axis=-1))
    assert s.girder_acc_z_max.attrs["units"] == "m s-2"
    assert np.isnan(s.carbody_acc_z_max.values).all()      # axle loads have no car body
    assert not any("time" in v.dims for v in s.variables.values())
    assert {n for n in s.data_vars if n.endswith("_peak")} == set()
    kept = summarize(ds, keep_time=True)
    xr.testing.assert_identical(kept.girder_acc_z, ds.girder_acc_z)


def test_summary_of_a_pem_run_has_mean_and_std_maxima():
    with blas_threads():
        ds = modaltsb.run(modaltsb.load_case(overrides={**PEM, "analysis.workers": 1}))
    s = summarize(ds)
    for name in ("wheel_force_z", "carbody_acc_z"):
        xr.testing.assert_identical(s[f"{name}_max"], ds[f"{name}_max"])
        xr.testing.assert_identical(s[f"{name}_peak"], ds[f"{name}_peak"])
        np.testing.assert_array_equal(s[f"{name}_mean_max"].values,
                                      np.abs(ds[name].values).max(axis=-1))
        np.testing.assert_array_equal(s[f"{name}_std_max"].values,
                                      ds[f"{name}_std"].values.max(axis=-1))
        assert s[f"{name}_std_max"].attrs["units"] == ds[name].attrs["units"]
    # |mean| + k sigma at each time is bounded by the two maxima
    k = ds.attrs["k"]
    assert np.all(s.wheel_force_z_max <= s.wheel_force_z_mean_max + k * s.wheel_force_z_std_max)


# --------------------------------------------------------------------------- on a cluster
def test_sweep_on_a_local_cluster_equals_the_points_run_serially(client, tmp_path, capsys):
    case = modaltsb.load_case(overrides=MODAL)
    params = {"analysis.speed_kmh": [200.0, 250.0, 300.0], "bridge.n_spans": [1, 3]}
    ds = sweep(case, params, client=client, folder=tmp_path / "s", progress=True)
    spec, points, cache = serial(case, params)
    assert ds.status.dims == ("speed_kmh", "n_spans") and ds.status.shape == (3, 2)
    assert ds.girder_acc_z_max.dims == ("speed_kmh", "n_spans", "span")
    assert list(ds.span.values) == [1, 2, 3]                  # the outer join over n_spans
    assert np.isnan(ds.girder_acc_z_max.sel(n_spans=1, span=[2, 3])).all()
    assert ds.speed_kmh.attrs["units"] == "km h-1" and ds.speed_kmh.attrs["key"] == \
        "analysis.speed_kmh"
    assert_matches_serial(ds, spec, points)
    assert (ds.wall_time > 0).all() and ds.wall_time.attrs["units"] == "s"
    assert json.loads(ds.attrs["sweep"]) == params and ds.attrs["sweep_points_run"] == 6
    # each reduction once: the span component (shared by both structures) and the system
    # modes of each structure, the same entries as the serial runs' cache; no point
    # computed one again
    assert len(cache) == 3
    assert ds.attrs["sweep_reductions"] == len(cache)
    assert len(list((tmp_path / "s" / "cache").glob("*.pkl"))) == len(cache)
    err = capsys.readouterr().err
    assert "dashboard http://" in err and "6/6" in err and "point" in err


def test_a_failed_point_is_recorded_and_the_others_complete(client, tmp_path, capsys):
    case = modaltsb.load_case(overrides=CAR)
    params = {"analysis.speed_kmh": [200.0, 700.0, -5.0]}
    ds = sweep(case, params, client=client, folder=tmp_path / "f")
    assert list(ds.status.values) == ["ok", "failed", "failed"]
    assert ds.error.values[1].startswith("ModelError: car 1 (trailer): requested speed 700.0 "
                                         "km/h is above its linear critical")
    assert ds.error.values[2].startswith("CaseError: analysis.speed_kmh = -5.0")
    assert ds.attrs["sweep_points_failed"] == 2
    spec, points, _ = serial(case, {"analysis.speed_kmh": [200.0]})
    assert_matches_serial(ds.isel(speed_kmh=[0]), spec, points)
    assert np.isnan(ds.wheel_force_z_max.isel(speed_kmh=[1, 2])).all()
    assert "dashboard" in capsys.readouterr().err            # no bar off a terminal
    # rerun: the recorded failure is reused, the invalid value refused again in ms
    again = sweep(case, params, client=client, folder=tmp_path / "f", progress=False)
    assert again.attrs["sweep_points_run"] == 0 and again.attrs["sweep_points_reused"] == 2
    assert list(again.error.values) == list(ds.error.values)
    assert capsys.readouterr().err == ""
    with pytest.raises(ModelError, match="critical"):
        sweep(case, {"analysis.speed_kmh": [200.0, 700.0]}, client=client, errors="raise",
              progress=False)


def test_kept_time_histories_have_a_time_coordinate_per_point(client, tmp_path):
    case = modaltsb.load_case(overrides=LOADS)
    params = {"analysis.dt": [1e-3, 2e-3]}
    ds = sweep(case, params, client=client, keep=["time"], progress=False)
    assert ds.time.dims == ("dt", "step") and ds.girder_acc_z.dims == ("dt", "span", "step")
    with blas_threads():
        for k, dt in enumerate(params["analysis.dt"]):
            ref = modaltsb.run(case.replace({"analysis.dt": dt}))
            n = ref.sizes["time"]
            np.testing.assert_array_equal(ds.time.values[k, :n], ref.time.values)
            np.testing.assert_array_equal(ds.girder_acc_z.values[k][..., :n],
                                          ref.girder_acc_z.values)
            assert np.isnan(ds.time.values[k, n:]).all()
    assert int(np.isfinite(ds.time.values).sum(axis=1)[1]) == 126     # 0.25 s / 2 ms + 1
    write_sweep(ds, tmp_path / "t.nc")
    back = open_result(tmp_path / "t.nc")
    assert "time" in back.coords and back.time.attrs["units"] == "s"
    xr.testing.assert_allclose(back.girder_acc_z, ds.girder_acc_z, rtol=0, atol=0)


def test_a_points_warnings_are_kept_in_its_file_and_the_result(client, tmp_path):
    case = modaltsb.load_case(overrides={**LOADS, "analysis.rho_inf": 0.5})
    params = {"analysis.speed_kmh": [200.0, 250.0, -5.0]}
    with pytest.warns(IgnoredKeyWarning, match=r"rho_inf.*\(2 of 2 points run\)"):
        ds = sweep(case, params, client=client, folder=tmp_path / "w", progress=False)
    with blas_threads(), pytest.warns(IgnoredKeyWarning) as said:
        modaltsb.run(point_case(case, {"analysis.speed_kmh": 200.0}))
    expected = "\n".join(str(w.message) for w in said)
    assert list(ds.warnings.values) == [expected, expected, ""]
    # a resumed sweep reads them back from the points' files
    again = sweep(case, params, client=client, folder=tmp_path / "w", progress=False)
    assert again.attrs["sweep_points_reused"] == 2           # -5 is refused, not run
    assert list(again.warnings.values) == list(ds.warnings.values)
    write_sweep(again, tmp_path / "w.nc")
    assert list(open_result(tmp_path / "w.nc").warnings.values) == list(ds.warnings.values)


def test_killed_sweep_resumes_with_only_the_missing_points(client, tmp_path):
    """The sweep process (with its own LocalCluster, of one worker to start fast) is
    terminated after some points have their files; a rerun with the same folder (on the
    2-worker cluster) runs only the others and equals an uninterrupted sweep."""
    longer = {**LOADS, "analysis.duration": 0.5}
    case = modaltsb.load_case(overrides=longer)
    params = {"analysis.speed_kmh": "150:260:10"}                     # 12 points
    whole = sweep(case, params, client=client, folder=tmp_path / "whole", progress=False)
    folder = tmp_path / "killed"
    script = ("import json, sys, modaltsb; from modaltsb.sweep import sweep; "
              "a = json.loads(sys.argv[1]); "
              "sweep(modaltsb.load_case(overrides=a['o']), a['p'], workers=1, "
              "folder=a['f'], progress=False)")
    arg = json.dumps({"o": longer, "p": params, "f": str(folder)})
    proc = subprocess.Popen([sys.executable, "-c", script, arg], cwd=tmp_path, env=_env(),
                            start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    try:
        t0 = time.monotonic()
        while len(list(folder.glob("point-*.nc"))) < 2:
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() - t0 < 90, "no point finished within 90 s"
            time.sleep(0.01)
        proc.terminate()
        proc.wait(timeout=30)
    finally:
        _stop([proc])
    done = len(list(folder.glob("point-*.nc")))
    assert 2 <= done < 12
    ds = sweep(case, params, client=client, folder=folder, progress=False)
    assert ds.attrs["sweep_points_reused"] == done
    assert ds.attrs["sweep_points_run"] == 12 - done
    assert len(list(folder.glob("point-*.nc"))) == 12
    print(f"killed with {done} of 12 point files; the rerun ran {12 - done} and reused {done}")
    xr.testing.assert_equal(ds.drop_vars("wall_time"), whole.drop_vars("wall_time"))


def test_a_worker_killed_mid_sweep_loses_only_its_running_point(client, tmp_path):
    """A worker process is killed (SIGKILL) while it runs a point: the nanny restarts it,
    the scheduler runs the lost point again, every point ends ok and equals the serial
    run, and the files of the points finished before the kill are not written again."""
    import threading
    longer = {**LOADS, "analysis.duration": 1.0, "analysis.dt": 2e-4}   # ~0.5 s a point
    case = modaltsb.load_case(overrides=longer)
    params = {"analysis.speed_kmh": "150:220:10"}                     # 8 points
    folder = tmp_path / "k"
    killed: dict = {}

    def kill_a_busy_worker():
        t0 = time.monotonic()
        while time.monotonic() - t0 < 60:
            if list(folder.glob("point-*.nc")):
                busy = [w for w, keys in client.processing().items() if keys]
                if busy:
                    pid = client.run(os.getpid, workers=[busy[0]])[busy[0]]
                    killed["files"] = {f.name: f.stat().st_mtime_ns
                                       for f in folder.glob("point-*.nc")}
                    os.kill(pid, signal.SIGKILL)
                    killed["worker"] = busy[0]
                    return
            time.sleep(0.005)

    thread = threading.Thread(target=kill_a_busy_worker)
    thread.start()
    try:
        ds = sweep(case, params, client=client, folder=folder, progress=False)
    finally:
        thread.join()
        client.wait_for_workers(2, timeout=60)
    assert "worker" in killed, "no worker was busy after the first point"
    assert 1 <= len(killed["files"]) < 8
    assert (ds.status == "ok").all() and ds.attrs["sweep_points_run"] == 8
    for name, mtime in killed["files"].items():
        assert (folder / name).stat().st_mtime_ns == mtime, name
    spec, points, _ = serial(case, params)
    assert_matches_serial(ds, spec, points)
    print(f"killed a worker with {len(killed['files'])} of 8 point files written; "
          "all 8 points ok")


# --------------------------------------------------------------------------- loopback
def test_sweep_on_a_scheduler_started_on_loopback(scheduler, tmp_path):
    case = modaltsb.load_case(overrides=LOADS)
    params = {"analysis.speed_kmh": [200.0, 300.0]}
    ds = sweep(case, params, client=scheduler, folder=tmp_path / "l", progress=False)
    spec, points, _ = serial(case, params)
    assert_matches_serial(ds, spec, points)
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}), \
            pytest.raises(CaseError, match="cannot connect to the Dask scheduler"):
        sweep(case, params, client="tcp://127.0.0.1:9", progress=False)


def _cli(argv):
    parser = argparse.ArgumentParser(prog="modaltsb")
    add_parser(parser.add_subparsers(dest="verb"))
    return main(parser.parse_args(["sweep", *argv]))


def test_command_line_sweep_and_resume(scheduler, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    case = tmp_path / "loads.toml"
    case.write_text(_toml(LOADS))
    argv = [str(case), "--param", "analysis.speed_kmh=200:300:100", "--param",
            "bridge.n_spans=1,2", "--scheduler", scheduler, "-q"]
    assert _cli(argv) == 0
    out = capsys.readouterr()
    assert "# points: 4 (4 ok, 0 failed); run now 4" in out.out and out.err == ""
    ds = open_result(tmp_path / "loads-sweep.nc")
    assert ds.girder_acc_z_max.dims == ("speed_kmh", "n_spans", "span")
    assert list(ds.speed_kmh.values) == [200, 300] and (ds.status == "ok").all()
    assert (tmp_path / "loads-sweep.sweep" / "sweep.json").is_file()
    with pytest.raises(OutputPathError, match="exists"):        # before any work
        _cli(argv)
    # --resume DIR alone: the sweep recorded there, every point found
    assert _cli(["--resume", "loads-sweep.sweep", "-q", "--force"]) == 0
    assert "run now 0, found in 'loads-sweep.sweep' 4" in capsys.readouterr().out
    xr.testing.assert_equal(open_result(tmp_path / "loads-sweep.nc").drop_vars("wall_time"),
                            ds.drop_vars("wall_time"))
    with pytest.raises(CaseError, match="--param"):
        _cli([str(case)])
    with pytest.raises(CaseKeyError, match="did you mean"):
        _cli(["--param", "analysis.sped_kmh=1,2", "-o", "x.nc"])
    with pytest.raises(CaseError, match="holds no sweep.json"):
        _cli(["--resume", str(tmp_path)])
    with pytest.raises(SystemExit):
        _cli(["--help"])
    assert "examples:" in capsys.readouterr().out


# --------------------------------------------------------------------------- merge
def _point_values(ds, dims, index):
    """Every variable of one point of a sweep result, its own NaN/"" padding dropped."""
    at = ds.isel(dict(zip(dims, index)))
    return {name: at[name] for name in at.data_vars if name != "wall_time"}


@pytest.mark.filterwarnings("ignore::modaltsb.case.IgnoredKeyWarning")
def test_merged_pieces_are_the_sweep_over_all_values(client, tmp_path, capsys, monkeypatch):
    case = modaltsb.load_case(overrides={**LOADS, "analysis.rho_inf": 0.5})    # a warning
    whole = {"analysis.speed_kmh": [-5.0, 200.0, 250.0, 300.0], "bridge.n_spans": [1, 3]}
    ref = sweep(case, whole, client=client, progress=False)
    low = sweep(case, {"analysis.speed_kmh": [300.0, 200.0], "bridge.n_spans": [1, 3]},
                client=client, progress=False)
    high = sweep(case, {"analysis.speed_kmh": [250.0, -5.0], "bridge.n_spans": [1, 3]},
                 client=client, progress=False)
    write_sweep(low, tmp_path / "low.nc")
    ds = merge([tmp_path / "low.nc", high])
    # the layout of one sweep over all the values: dims, coordinates, variables, dtypes
    assert json.loads(ds.attrs["sweep"]) == whole
    assert list(ds.speed_kmh.values) == whole["analysis.speed_kmh"]    # sorted
    assert set(ds.variables) == set(ref.variables)
    for name in ref.variables:
        assert ds[name].dims == ref[name].dims, name
    assert list(ds.status.values[:, 0]) == ["failed", "ok", "ok", "ok"]
    assert ds.warnings.values.tolist() == ref.warnings.values.tolist()
    assert ds.error.values[0, 0].startswith("CaseError: analysis.speed_kmh = -5.0")
    # each point is its piece's point, bit for bit (merging is a relayout) ...
    for piece in (low, high):
        for i, v in enumerate(piece.speed_kmh.values):
            for j in range(2):
                k = whole["analysis.speed_kmh"].index(float(v))
                mine = _point_values(ds, ("speed_kmh", "n_spans"), (k, j))
                theirs = _point_values(piece, ("speed_kmh", "n_spans"), (i, j))
                for name, got in theirs.items():
                    np.testing.assert_array_equal(
                        mine[name].sel({d: got[d].values for d in got.dims
                                        if d in got.indexes}).values, got.values, name)
        assert float(ds.wall_time.sel(speed_kmh=piece.speed_kmh[0]).values[0]) == \
            float(piece.wall_time.values[0, 0])
    # ... and equals the sweep run over all the values at once
    record = ["wall_time", "status", "error", "warnings"]
    xr.testing.assert_allclose(ds.drop_vars(record), ref.drop_vars(record),
                               rtol=1e-12, atol=0)
    a = ds.attrs
    assert a["sweep_points"] == 8 and a["sweep_points_failed"] == 2
    # the refused speed -5 is never run: 4 + 2 points
    assert a["sweep_points_run"] == low.attrs["sweep_points_run"] + \
        high.attrs["sweep_points_run"] == 6 and a["sweep_merged"].startswith("2 sweeps: ")
    assert len(a["history"].splitlines()) == 3 and "modaltsb.sweep.merge()" in a["history"]
    assert a["title"].startswith("sweep of 8 points over analysis.speed_kmh (4 values), "
                                 "bridge.n_spans (2 values)")
    # the words the points differ in are given as their range (the refused -5 is no point)
    assert "1-3 × 20 m" in a["title"] and a["title"].endswith("at 200-300 km/h")
    # the command line: no run, one file
    monkeypatch.chdir(tmp_path)
    write_sweep(high, tmp_path / "high.nc")
    assert _cli(["--merge", "low.nc", "high.nc", "-o", "all.nc"]) == 0
    assert "# merged 2 sweeps: 8 points (6 ok, 2 failed)" in capsys.readouterr().out
    back = open_result(tmp_path / "all.nc")
    xr.testing.assert_equal(back.drop_vars("wall_time"), open_result(
        write_sweep(ds, tmp_path / "again.nc")).drop_vars("wall_time"))
    with pytest.raises(CaseError, match="takes only the result files"):
        _cli(["--merge", "low.nc", "--param", "analysis.dt=1e-3", "-o", "x.nc"])
    with pytest.raises(OutputPathError, match="exists"):
        _cli(["--merge", "low.nc", "high.nc", "-o", "all.nc"])


def test_merge_split_on_the_train_keeps_each_points_own_cars(client, tmp_path):
    case = modaltsb.load_case(overrides=CAR)
    trains = [["trailer"], ["trailer", "motor"], ["motor", "trailer"]]
    ref = sweep(case, {"train.cars": trains}, client=client, progress=False)
    first = sweep(case, {"train.cars": trains[:2]}, client=client, progress=False)
    second = sweep(case, {"train.cars": trains[2:]}, client=client, progress=False)
    # within the first piece the one-car train has no car 2: car_name is per point
    assert first.car_name.dims == ("cars", "car")
    assert first.car_name.values.tolist() == [["trailer", ""], ["trailer", "motor"]]
    ds = merge([first, second])
    assert ds.car_name.values.tolist() == ref.car_name.values.tolist() == \
        [["trailer", ""], ["trailer", "motor"], ["motor", "trailer"]]
    for name in ref.coords:
        xr.testing.assert_identical(ds[name], ref[name])
    record = ["wall_time", "status", "error", "warnings"]
    xr.testing.assert_allclose(ds.drop_vars(record), ref.drop_vars(record), rtol=1e-12,
                               atol=0)
    for name in ref.variables:
        assert ds[name].dtype.kind == ref[name].dtype.kind, name


def test_merge_refuses_pieces_that_are_not_one_sweep(client, tmp_path):
    case = modaltsb.load_case(overrides=LOADS)
    one = sweep(case, {"analysis.speed_kmh": [200.0]}, client=client, progress=False)
    two = sweep(case, {"analysis.speed_kmh": [250.0, 200.0]}, client=client, progress=False)
    other = sweep(case.replace({"analysis.dt": 2e-3}), {"analysis.speed_kmh": [300.0]},
                  client=client, progress=False)
    kept = sweep(case, {"analysis.speed_kmh": [300.0]}, client=client, keep=["time"],
                 progress=False)
    spans = sweep(case, {"bridge.n_spans": [1]}, client=client, progress=False)
    grid = sweep(case, {"analysis.speed_kmh": [300.0], "bridge.n_spans": [2]}, client=client,
                 progress=False)
    grid3 = sweep(case, {"analysis.speed_kmh": [250.0], "bridge.n_spans": [2, 1]},
                  client=client, progress=False)
    grid4 = sweep(case, {"analysis.speed_kmh": [200.0], "bridge.n_spans": [1, 2]},
                  client=client, progress=False)
    both = merge([grid3, grid4])           # the same n_spans in another order: one key
    assert list(both.speed_kmh.values) == [200.0, 250.0]
    assert list(both.n_spans.values) == [2, 1]                # the first piece's order
    np.testing.assert_array_equal(both.girder_acc_z_max.sel(speed_kmh=200.0).values,
                                  grid4.girder_acc_z_max.sel(speed_kmh=200.0)
                                  .sel(n_spans=[2, 1]).values)
    grid2 = grid.copy()
    grid2.attrs["sweep"] = json.dumps({"analysis.speed_kmh": [350.0], "bridge.n_spans": [1]})
    with blas_threads():
        run = modaltsb.run(case)
    with pytest.raises(CaseError, match="holds the point speed_kmh=200"):
        merge([one, two])
    with pytest.raises(CaseError, match=r"another base case .*analysis\.dt = 0\.002 against "
                                        r"0\.001"):
        merge([one, other])
    with pytest.raises(CaseError, match="differ in keeping time histories"):
        merge([one, kept])
    with pytest.raises(CaseError, match="must sweep the same keys"):
        merge([one, spans])
    with pytest.raises(CaseError, match="only one swept key's values may differ"):
        merge([grid, grid2])
    with pytest.raises(CaseError, match="is not a sweep result"):
        merge([one, run])
    with pytest.raises(CaseError, match="speed_kmh coordinate does not follow"):
        merge([one.assign_coords(speed_kmh=[300.0]), two])       # relabelled by hand
    with pytest.raises(CaseError, match="speed_kmh coordinate does not follow"):
        merge([two.sortby("speed_kmh")])                          # sorted after the sweep
    with pytest.raises(CaseError, match="does not exist"):
        merge([one, tmp_path / "missing.nc"])
    with pytest.raises(CaseError, match="no sweep results"):
        merge([])


def _toml(overrides: dict) -> str:
    tables: dict = {}
    for k, v in overrides.items():
        *table, key = k.split(".")
        tables.setdefault(".".join(table), {})[key] = v
    return "\n".join(f"[{t}]\n" + "\n".join(f"{k} = {json.dumps(v)}" for k, v in keys.items())
                     for t, keys in tables.items()) + "\n"
