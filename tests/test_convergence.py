"""modaltsb.convergence: the error metric against closed forms, exact truncations against
the unreduced model, the finest reference against the unreduced one, system-mode counts
against an independent eigensolution, the PEM wavenumber subset, the command line."""

import argparse
import math

import numpy as np
import pytest
import scipy.linalg as sla
import xarray as xr

import modaltsb
from modaltsb.convergence import (
    ERROR_SUFFIXES,
    ConvergenceInputError,
    add_parser,
    convergence,
    convergence_table,
    main,
    plan,
    relative_errors,
)
from modaltsb.results import open_result, write_netcdf

from cases import ONE_SPAN

#: One 10 m span, 50 ms: the train's weight enters the span; plain Craig-Bampton (no
#: enrichment), whose all-mode basis is exact.
SHORT = {**ONE_SPAN, "analysis.duration": 0.05, "reduction.enrichment": "none"}

#: The same span without track: the wheels act on the girder (25 DOFs, fractions of a
#: second per run).
GIRDER = {**SHORT, "track.kind": "none", "analysis.duration": 0.06}

#: Exactness of a truncation that keeps every mode (round-off of the reduced solve).
EXACT = 1e-9


# --------------------------------------------------------------------------- the metric
def _pair(eps: float):
    """A reference and a perturbed result whose errors have closed forms."""
    t = np.linspace(0.0, 1.0, 101)
    s = np.sin(2 * np.pi * t)
    y_ref = np.stack([s, 0.5 * s])                       # (span, time) [m]
    sig_ref = np.stack([1.0 + t, 2.0 + 0 * t])            # σ_ref > 0 [m]
    attrs = {"units": "m"}
    coords = {"span": [1, 2], "time": t}
    ref = xr.Dataset({"girder_disp_z": (("span", "time"), y_ref, attrs),
                      "girder_disp_z_std": (("span", "time"), sig_ref, attrs),
                      "girder_disp_y": (("span", "time"), 1e-20 * y_ref, attrs)}, coords)
    ds = ref.copy(deep=True)
    ds["girder_disp_z"] = ref.girder_disp_z + eps * np.stack([t, 0 * t])
    ds["girder_disp_z_std"] = 1.1 * ref.girder_disp_z_std
    ds["girder_disp_y"] = 1e-19 * ref.girder_disp_y
    return ds, ref, t


def test_errors_against_closed_forms():
    eps = 1e-3
    ds, ref, t = _pair(eps)
    e = relative_errors(ds, ref)
    # max over time and spans: |Δ| = eps t peaks at t = 1; max |y_ref| = 1
    assert e["girder_disp_z_err_mean_max"] == pytest.approx(eps, rel=1e-12)
    # RMS over the 2 x 101 points: mean Δ² = eps² (Σ t_k²/101)/2, mean y² = 1.25 (Σ sin²/101)/2
    n = t.size
    mean_t2 = (100 * 101 * 201 / 6) / 100**2 / n
    mean_s2 = 50.0 / n                                   # Σ_k sin²(2πk/100), k = 0..100
    expected = math.sqrt(eps**2 * mean_t2 / 2) / math.sqrt(1.25 * mean_s2 / 2)
    assert e["girder_disp_z_err_mean_rms"] == pytest.approx(expected, rel=1e-12)
    # σ scaled by 1.1 everywhere: both norms give 0.1
    assert e["girder_disp_z_err_std_max"] == pytest.approx(0.1, rel=1e-12)
    assert e["girder_disp_z_err_std_rms"] == pytest.approx(0.1, rel=1e-12)
    # a reference that is zero to round-off (1e-20 m) has no relative error
    assert math.isnan(e["girder_disp_y_err_mean_max"])
    assert set(e) == {f"girder_disp_{c}{s}" for c in "zy" for s in ERROR_SUFFIXES} - {
        "girder_disp_y_err_std_max", "girder_disp_y_err_std_rms"}


def test_column_error_is_the_amplitude_error_per_wavenumber():
    t = np.linspace(0.0, 1.0, 11)
    S = np.stack([np.full((2, t.size), 4.0), np.full((2, t.size), 1.0)])   # (k, span, t)
    w = np.array([0.5, 2.0])                              # ΔΩ_k [rad m-1]
    coords = {"wavenumber": [1.0, 3.0], "span": [1, 2], "time": t}
    base = {"girder_disp_z": (("span", "time"), np.ones((2, t.size)), {"units": "m"}),
            "wavenumber_width": (("wavenumber",), w)}
    ref = xr.Dataset({**base, "girder_disp_z_psd": (("wavenumber", "span", "time"), S)},
                     coords)
    # amplitude √(S ΔΩ): 10 % high at k = 0 (S × 1.21), 3 % low at k = 1 (S × 0.97²)
    ds = ref.copy(deep=True)
    ds["girder_disp_z_psd"] = ref.girder_disp_z_psd * xr.DataArray([1.21, 0.97**2],
                                                                   dims="wavenumber")
    e = relative_errors(ds, ref)
    assert e["girder_disp_z_err_column_max"] == pytest.approx(0.1, rel=1e-12)


def test_different_time_grids_are_refused():
    ds, ref, _ = _pair(0.0)
    with pytest.raises(ValueError, match="time grids differ"):
        relative_errors(ds.isel(time=slice(0, 50)), ref)


def test_plan_refuses_bad_arguments():
    case = modaltsb.load_case(overrides=SHORT)
    with pytest.raises(ConvergenceInputError, match="exactly one"):
        plan(case, cutoff_hz=[50], n_modes=[2])
    with pytest.raises(ConvergenceInputError, match="exactly one"):
        plan(case)
    with pytest.raises(ConvergenceInputError, match="repeated"):
        plan(case, cutoff_hz=[50, 50])
    with pytest.raises(ConvergenceInputError, match="at least two"):
        plan(case, cutoff_hz=[50], reference="finest")
    with pytest.raises(ConvergenceInputError, match="integers >= 0"):
        plan(case, n_modes=[2.5])
    with pytest.raises(ConvergenceInputError, match="pem"):
        plan(case, cutoff_hz=[50], wavenumbers=8)
    with pytest.raises(ConvergenceInputError, match="rigid"):
        plan(case.replace({"track.kind": "rigid"}), cutoff_hz=[50])


def test_plan_of_a_pem_subset_uses_one_grid_everywhere():
    case = modaltsb.load_case(overrides={**SHORT, "analysis.method": "pem"})
    pl = plan(case, n_modes=[0, 3, 1], wavenumbers=8)
    assert pl.values == [1, 3, 0]                     # coarsest first, all modes last
    for c in [pl.reference_case, *pl.cases]:
        assert (c.irregularity.grid, c.irregularity.n_wavenumbers) == ("log_wavelength", 8)
        assert c.output.psd_every == 1 and "wheel_force_z" in c.output.psd
    assert pl.reference_case.reduction.method == "none"
    assert [c.reduction.n_modes for c in pl.cases] == [1, 3, 0]
    assert all(c.reduction.cutoff_hz == math.inf for c in pl.cases)


# --------------------------------------------------------------------------- runs
@pytest.fixture(scope="module")
def modes_sweep():
    """Two and all fixed-interface modes per component against the unreduced model."""
    case = modaltsb.load_case(overrides=SHORT)
    return case, convergence(case, n_modes=[2, 0])


def test_all_modes_equal_the_unreduced_model(modes_sweep):
    case, ds = modes_sweep
    assert list(ds.truncation.values) == [2, 0]
    from modaltsb.estimate import estimate
    n_fe = estimate(case).n_dofs
    assert ds.attrs["reference_n_coordinates"] == n_fe
    assert int(ds.n_coordinates.sel(truncation=0)) == n_fe
    assert int(ds.n_coordinates.sel(truncation=2)) < n_fe
    errs = {v: float(ds[v].sel(truncation=0)) for v in ds.data_vars if "_err_" in v}
    finite = {v: e for v, e in errs.items() if np.isfinite(e)}
    assert len(finite) >= 10 and max(finite.values()) < EXACT
    # two modes per component miss the span's dynamics: girder and wheel-rail force
    assert float(ds.girder_acc_z_err_mean_max.sel(truncation=2)) > 1e-2
    assert float(ds.wheel_force_z_err_mean_max.sel(truncation=2)) > 1e-3
    # a deterministic run has no σ; the lateral girder response is zero by symmetry
    assert not any(v.endswith(("_err_std_max", "_err_std_rms")) for v in ds.data_vars)
    assert np.isnan(ds.girder_disp_y_err_mean_max).all()
    assert (ds.wall_time > 0).all() and (ds.peak_memory > 1e7).all()


def test_finest_reference_agrees_with_the_unreduced_one(modes_sweep):
    case, ds = modes_sweep
    fine = convergence(case, n_modes=[2, 0], reference="finest")
    assert list(fine.truncation.values) == [2]
    assert "finest" in fine.attrs["reference"] and "all modes" in fine.attrs["reference"]
    for v in fine.data_vars:
        if "_err_" in v and np.isfinite(fine[v]).all():
            # the finest (all modes) is the unreduced model to round-off
            assert float(fine[v][0]) == pytest.approx(float(ds[v].sel(truncation=2)),
                                                      rel=1e-6)


def test_table_and_file(modes_sweep, tmp_path):
    _, ds = modes_sweep
    text = convergence_table(ds)
    assert "girder_acc_z" in text and "ref≈0" in text and "all" in text
    md = convergence_table(ds, "markdown")
    assert md.startswith("| response | statistic | 2 | all |")
    back = open_result(write_netcdf(ds, tmp_path / "conv.nc"))
    xr.testing.assert_allclose(back.girder_acc_z_err_mean_max, ds.girder_acc_z_err_mean_max)
    assert back.truncation.attrs["long_name"] == "fixed-interface modes kept per component"
    # modaltsb.post.plots draws this layout (kind "convergence"): tests/test_studies.py,
    # the mode_truncation study


def test_system_modes_counted_against_an_eigensolution():
    from modaltsb.reduction.synthesis import build_structure

    case = modaltsb.load_case(overrides={**GIRDER, "reduction.method": "none",
                                         "reduction.system_damping": "full"})
    ds = convergence(case, system_cutoff_hz=[40.0, math.inf])
    S = build_structure(case)
    f = np.sqrt(np.maximum(sla.eigh(S.K.toarray(), S.M.toarray(), eigvals_only=True),
                           0)) / (2 * np.pi)
    assert 0 < int(ds.n_coordinates.sel(truncation=40.0)) == int(np.sum(f <= 40.0)) < f.size
    assert int(ds.n_coordinates.sel(truncation=math.inf)) == f.size
    # every system mode with the full modal damping is the unreduced model
    exact = [float(ds[v].sel(truncation=math.inf)) for v in ds.data_vars if "_err_" in v]
    assert max(e for e in exact if np.isfinite(e)) < 1e-7
    assert float(ds.girder_acc_z_err_mean_max.sel(truncation=40.0)) > 1e-3


def test_pem_subset_compares_sigma_and_columns():
    case = modaltsb.load_case(overrides={
        **GIRDER, "analysis.method": "pem", "analysis.workers": 1,
        "irregularity.components": ["vertical"], "irregularity.taper_length": 1.0,
        "irregularity.start": -0.5})
    ds = convergence(case, cutoff_hz=[math.inf], wavenumbers=3)
    assert "3 wavenumbers" in ds.attrs["wavenumbers"]
    for name in ("girder_acc_z", "girder_disp_z", "wheel_force_z", "carbody_acc_z"):
        for suffix in ("_err_std_max", "_err_std_rms", "_err_column_max"):
            e = float(ds[name + suffix][0])
            assert e < EXACT, (name, suffix, e)
        assert float(ds[f"{name}_ref_std_max"]) > 0


# --------------------------------------------------------------------------- command line
def _args(argv):
    p = argparse.ArgumentParser(prog="modaltsb")
    add_parser(p.add_subparsers(dest="verb", required=True))
    return p.parse_args(["convergence", *argv])


GIRDER_ARGS = [a for k, v in GIRDER.items() if k.startswith(("bridge", "track", "train",
                                                              "analysis"))
               for a in ("--set", f"{k}={v!r}".replace("'", '"'))]


def test_command_line_runs_prints_and_writes(tmp_path, capsys):
    out = tmp_path / "conv.nc"
    assert main(_args([*GIRDER_ARGS, "--modes", "4,8,0", "--reference", "finest",
                       "-o", str(out)])) == 0
    cap = capsys.readouterr()
    assert "girder_disp_z" in cap.out and f"# wrote {out}" in cap.out
    assert "modaltsb: convergence: 3 runs" in cap.err
    ds = open_result(out)
    assert list(ds.truncation.values) == [4, 8]
    assert "reduction.n_modes = 0 (all modes)" in ds.attrs["reference"]
    e = ds.girder_disp_z_err_mean_max          # the girder's vertical modes come in by 8
    assert 1e-4 < float(e.sel(truncation=8)) < float(e.sel(truncation=4)) < 1


@pytest.mark.parametrize("argv,message", [
    (["--cutoff", "100", "--set", "bridge.spans=3"], "did you mean 'bridge.n_spans'"),
    (["--cutoff", "100", "--reference", "finest"], "at least two truncations"),
    (["--cutoff", "100", "--wavenumbers", "8"], "analysis.method = 'pem'"),
    (["--cutoff", "100", "--set", "track.kind=rigid", "--set", "analysis.duration=0.1"],
     "no structure"),
    (["--modes", "1", "-o", "EXISTING"], "exists"),
])
def test_command_line_refuses_bad_input(argv, message, tmp_path, capsys):
    existing = tmp_path / "old.nc"
    existing.write_text("keep")
    argv = [str(existing) if a == "EXISTING" else a for a in argv]
    assert main(_args([*GIRDER_ARGS, *argv])) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("modaltsb: error:") and message in err[0]
    assert existing.read_text() == "keep"


def test_command_line_usage_errors_exit_2():
    with pytest.raises(SystemExit) as exc:
        _args(["--cutoff", "50", "--modes", "2"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        _args(["--cutoff", "50,x"])
    assert exc.value.code == 2
