"""Bad input is refused on one line, naming the key, before any work starts (issue 10.8).

The solvers are replaced by a sentinel wherever a case might get through, so an accepted
case shows at once (the sentinel escapes) instead of running for minutes.
"""

import json
import math
import os
import warnings
from datetime import timedelta
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import modaltsb.solvers.deterministic
import modaltsb.solvers.montecarlo
import modaltsb.solvers.pem
from modaltsb.cache import DiskCache
from modaltsb.case import (
    CaseWarning,
    IgnoredKeyWarning,
    ModeCutoffWarning,
    case_to_toml,
    ignored_keys,
    load_case,
    schema,
)
from modaltsb.cli import main
from modaltsb.errors import CaseError, CaseKeyError, CaseTypeError, ModelError
from modaltsb.run import MAX_TIME_STEPS, check_case, response_names, run, track_extent
from modaltsb.solvers.deterministic import setup
from modaltsb.solvers.random_common import available_outputs


class Accepted(BaseException):
    """Raised by the patched solvers: the case got past every check."""


@pytest.fixture
def no_solver(monkeypatch):
    """Replace the three solvers by the sentinel."""
    def accept(*args, **kwargs):
        raise Accepted

    for module, name in ((modaltsb.solvers.deterministic, "run_deterministic"),
                         (modaltsb.solvers.pem, "run_pem"),
                         (modaltsb.solvers.montecarlo, "run_monte_carlo")):
        monkeypatch.setattr(module, name, accept)


#: A small valid case (one 10 m span, short approaches, one trailer), as TOML tables.
BASE = {
    "bridge": {"n_spans": 1, "span_length": 10.0, "girder_elements": 4},
    "approach": {"length_before": 50.0, "length_after": 10.0, "segment_length": 10.0},
    "track": {"fastener_spacing": 1.25},
    "train": {"cars": ["trailer"]},
    "analysis": {"run_in": 1.0, "speed_kmh": 200.0, "dt": 1e-3, "duration": 0.05},
}
OVERRIDES = {f"{t}.{k}": v for t, keys in BASE.items() for k, v in keys.items()}


def toml_text(data: dict) -> str:
    """TOML text of nested dicts (tables) holding bool, int, float, str, list, dict."""
    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, float):
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") \
                if math.isinf(v) else repr(v)
        if isinstance(v, int):
            return str(v)
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return "{" + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + "}"

    lines = [f"{k} = {value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for table, keys in data.items():
        if isinstance(keys, dict):
            lines.append(f"[{table}]")
            lines += [f"{k} = {value(v)}" for k, v in keys.items()]
    return "\n".join(lines) + "\n"


def cli_refusal(args, capsys, *needles):
    """Run the CLI; it must exit 2 with one line on stderr that holds every needle."""
    rc = main(args)
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


def refusal(exc, call, *needles):
    """``call()`` raises ``exc`` with a one-line message holding every needle."""
    with pytest.raises(exc) as info:
        call()
    msg = str(info.value)
    assert "\n" not in msg
    for needle in needles:
        assert needle in msg, msg
    return msg


def only_files(folder: Path, names) -> bool:
    return sorted(p.name for p in folder.rglob("*")) == sorted(names)


# ------------------------------------------------------------------ case files


def test_base_case_reaches_the_solver(tmp_path, no_solver):
    """The harness itself: the small base case passes every check (else the refusals
    below would prove nothing)."""
    f = tmp_path / "base.toml"
    f.write_text(toml_text(BASE))
    with warnings.catch_warnings():
        warnings.simplefilter("error", CaseWarning)
        with pytest.raises(Accepted):
            main(["run", str(f), "-o", str(tmp_path / "out.nc")])
    assert only_files(tmp_path, ["base.toml"])


@pytest.mark.parametrize("text", ["", "\n\n", "# a comment only\n", "[bridge]\n[analysis]\n"])
def test_empty_case_file_refused(tmp_path, capsys, no_solver, text):
    f = tmp_path / "empty.toml"
    f.write_text(text)
    cli_refusal(["run", str(f), "-o", str(tmp_path / "out.nc")], capsys, "empty.toml",
                "holds no keys")
    assert only_files(tmp_path, ["empty.toml"])


LATIN = "title = 'Brücke'\n".encode("latin-1")


def test_binary_and_non_utf8_case_files(tmp_path, capsys, no_solver):
    for name, data, needle in (("bin.toml", bytes(range(256)), "not UTF-8 text (byte 0x80"),
                               ("latin.toml", LATIN, f"not UTF-8 text (byte 0xfc at offset "
                                                      f"{LATIN.index(0xfc)})"),
                               ("nul.toml", b"title = 'a'\x00\n", "is not valid TOML")):
        f = tmp_path / name
        f.write_bytes(data)
        cli_refusal(["run", str(f), "-o", str(tmp_path / "out.nc")], capsys, name, needle)
    assert not (tmp_path / "out.nc").exists()


def test_directory_named_as_case_file(tmp_path, capsys, no_solver):
    cli_refusal(["run", str(tmp_path), "-o", str(tmp_path / "out.nc")], capsys,
                "is a directory, not a TOML case file")
    refusal(CaseError, lambda: load_case("."), "case file '.' is a directory")


def test_utf8_byte_order_mark_is_skipped(tmp_path):
    plain, bom = tmp_path / "plain.toml", tmp_path / "bom.toml"
    plain.write_text(toml_text(BASE), encoding="utf-8")
    bom.write_text(toml_text(BASE), encoding="utf-8-sig")
    assert bom.read_bytes()[:3] == b"\xef\xbb\xbf"
    assert load_case(bom) == load_case(plain) == load_case(overrides=OVERRIDES)


# ------------------------------------------------------------------ sizes and types


def test_every_size_key_has_a_finite_range():
    for table, keys in schema().items():
        for name, meta in keys.items():
            if meta["type"] == "int":
                assert meta["le"] is not None and math.isfinite(meta["le"]), f"{table}.{name}"
                assert meta["ge"] is not None, f"{table}.{name}"
    sizes = ["bridge.span_length", "approach.length_before", "approach.length_after",
             "approach.segment_length", "analysis.speed_kmh", "analysis.run_in",
             "analysis.run_out", "analysis.duration", "analysis.resolve_hz", "train.gap",
             "analysis.block_memory_mb"]
    for dotted in sizes:
        t, k = dotted.split(".")
        assert math.isfinite(schema()[t][k]["le"]), dotted


def _above(meta):
    return meta["le"] + 1 if meta["type"] == "int" else meta["le"] * 2.0


@pytest.mark.parametrize("dotted", [f"{t}.{k}" for t, keys in schema().items()
                                    for k, m in keys.items() if m["le"] is not None])
def test_above_the_range_is_refused_naming_the_key(dotted):
    t, k = dotted.split(".")
    meta = schema()[t][k]
    bound = f"{meta['le']:g}" if isinstance(meta["le"], float) else str(meta["le"])
    refusal(CaseError, lambda: load_case(overrides={dotted: _above(meta)}),
            f"{dotted} = ", f"must be <= {bound}")


def test_huge_counts_and_floats_for_integers():
    refusal(CaseError, lambda: load_case(overrides={"bridge.n_spans": 1000}),
            "bridge.n_spans = 1000: must be <= 100", "allowed: >= 1 and <= 100")
    twenty = 12345678901234567890
    refusal(CaseError, lambda: load_case(overrides=[f"bridge.n_spans={twenty}"]),
            f"bridge.n_spans = {twenty}: must be <= 100")
    refusal(CaseTypeError, lambda: load_case(overrides=["bridge.girder_elements=1e8"]),
            "bridge.girder_elements = 100000000.0: expected an integer",
            "allowed: >= 1 and <= 1000")
    refusal(CaseTypeError, lambda: load_case(overrides=["irregularity.n_wavenumbers=1e9"]),
            "irregularity.n_wavenumbers = 1000000000.0: expected an integer")
    refusal(CaseError, lambda: load_case(overrides={"irregularity.n_wavenumbers": 10**9}),
            "irregularity.n_wavenumbers = 1000000000: must be <= 20000")
    refusal(CaseError, lambda: load_case(overrides={"train.cars": ["trailer"] * 51}),
            "train.cars: a list of 51 values; at most 50")


def test_non_finite_floats_name_key_and_unit():
    refusal(CaseError, lambda: load_case(overrides=["analysis.speed_kmh=inf"]),
            "analysis.speed_kmh = inf [km h-1]: must be a finite number",
            "allowed: > 0 and <= 1000 [km h-1]")
    refusal(CaseError, lambda: load_case(overrides=["track.rail_E=-inf"]),
            "track.rail_E = -inf [Pa]: must be a finite number")
    refusal(CaseError, lambda: load_case(overrides=["bridge.pier_height=nan"]),
            "bridge.pier_height = nan: expected a number [m]")
    assert math.isinf(load_case(overrides=["reduction.cutoff_hz=inf"]).reduction.cutoff_hz)


def test_too_many_time_steps():
    case = load_case(overrides={**OVERRIDES, "analysis.duration": 0.0,
                                "analysis.speed_kmh": 0.005})
    v = 0.005 / 3.6
    a = case.analysis
    shortest = (case.bridge.span_length + a.run_out + a.run_in) / v   # the leading axle's
    assert shortest / a.dt > MAX_TIME_STEPS
    refusal(CaseError, lambda: check_case(case),
            "the crossing at analysis.speed_kmh = 0.005 km h-1", "at most 1e+07")
    refusal(CaseError, lambda: check_case(case.replace({"analysis.duration": 3600.0,
                                                        "analysis.dt": 1e-5})),
            "analysis.duration = 3600 s takes 3.6e+08 time steps")


# ------------------------------------------------------------------ the time step


def test_dt_coarser_than_the_resolved_band_is_refused(tmp_path, capsys, no_solver):
    """dt ≤ 1/(4 f_max), f_max = max(resolve_hz, v/λ_min for random runs, v/(2Δx))."""
    out = tmp_path / "out.nc"
    cli_refusal(["run", "--set", "analysis.dt=0.5", "-o", str(out)], capsys,
                "analysis.dt = 0.5 s", f"<= {1 / (4 * 100.0):.3g} s", "resolve_hz = 100 Hz")
    assert not out.exists()
    v = 300 / 3.6
    pem = {**OVERRIDES, "analysis.method": "pem", "analysis.speed_kmh": 300.0,
           "analysis.resolve_hz": 50.0, "irregularity.wavelength_min": 1.0}
    limit = 1.0 / (4 * v / 1.0)                                 # 3 ms: v/λ_min = 83.3 Hz
    refusal(CaseError, lambda: check_case(load_case(overrides={**pem, "analysis.dt": 1.01
                                                                * limit})),
            "analysis.dt = ", f"<= {limit:.3g} s", "v/irregularity.wavelength_min = 83.33 Hz")
    assert check_case(load_case(overrides={**pem, "analysis.dt": limit})).dt == limit
    x = np.arange(-20.0, 60.0, 0.25)                            # Δx = 0.25 m: v/(2Δx)
    profile = tmp_path / "p.csv"
    np.savetxt(profile, np.c_[x, 1e-3 * np.sin(x), 0 * x, 0 * x, 0 * x], delimiter=",",
               header="x,vertical,alignment,cross_level,gauge", comments="")
    det = {**OVERRIDES, "analysis.speed_kmh": 300.0, "irregularity.profile": str(profile)}
    limit = 1.0 / (4 * v / (2 * 0.25))                          # 1.5 ms
    refusal(CaseError, lambda: check_case(load_case(overrides={**det, "analysis.dt": 2e-3})),
            "analysis.dt = 0.002 s", f"<= {limit:.3g} s", "profile's sampling dx = 0.25 m")
    plan = check_case(load_case(overrides={**det, "analysis.dt": 0.0}))
    assert plan.f_max == pytest.approx(v / 0.5)
    assert plan.dt == pytest.approx(1 / (20 * v / 0.5))         # steps_per_period = 20


# ------------------------------------------------------------------ unclear messages


def test_missing_vehicle_kind():
    msg = refusal(CaseKeyError, lambda: load_case(overrides={
        "train.cars": ["x"], "vehicles.x.m_s": 1e4}),
        "missing key vehicles.x.kind", "'car23', 'axle_loads', 'sprung_mass'")
    assert "None" not in msg


def test_toml_syntax_error_in_an_override(tmp_path, capsys, no_solver):
    cli_refusal(["run", "--set", 'train.cars=["trailer"', "-o", str(tmp_path / "o.nc")],
                capsys, "override 'train.cars=[\"trailer\"'", "TOML syntax error",
                "Unclosed array")
    for text in ("{a = 1", '"unclosed', "[1, 2,, 3]"):
        refusal(CaseError, lambda: load_case(overrides=[f"irregularity.components={text}"]),
                "irregularity.components=", "TOML syntax error")
    case = load_case(overrides=["track.kind=none", "analysis.integrator=generalized_alpha"])
    assert case.track.kind == "none"                             # bare strings still work


def test_missing_or_bad_table_names_the_key(tmp_path, no_solver):
    pem = {**OVERRIDES, "analysis.method": "pem", "irregularity.spectrum": "table"}
    refusal(CaseError, lambda: run(load_case(overrides={
        **pem, "irregularity.table": str(tmp_path / "psd.csv")})),
        f"irregularity.table = '{tmp_path / 'psd.csv'}': file not found")
    for text, needle in (("", "holds no data rows"), ("Omega,S\n0.1,1e-6\n1,nan\n",
                                                        "PSD values [m2/(rad/m)] must be finite"),
                         ("0.1,1e-6\n0.2\n", "line 2 has 1 columns")):
        (tmp_path / "psd.csv").write_text(text)
        refusal(CaseError, lambda: run(load_case(overrides={
            **pem, "irregularity.table": str(tmp_path / "psd.csv")})),
            "irregularity.table = ", needle)


@pytest.mark.parametrize("rows,needle", [
    ("", "holds no data rows"),
    ("x,vertical,alignment,cross_level,gauge\n", "holds no data rows"),
    ("h\n0,0,0,0,0\nnan,0,0,0,0\n2,0,0,0,0\n3,0,0,0,0\n", "data row 2 has x = nan"),
    ("h\n0,0,0,0,0\n1,0,0,nan,0\n2,0,0,0,0\n3,0,0,0,0\n", "data row 2 has cross_level = nan"),
    ("h\n0,0,0,0,0\n1,0,0,0,0\n1,0,0,0,0\n3,0,0,0,0\n", "x must increase strictly (data row 3"),
    ("h\n0,0,0,0\n1,0,0,0\n2,0,0,0\n3,0,0,0\n", "4 columns"),
    ("h\n0,0,0,0,0\n1,0,0,0,0\n", "2 data rows; at least 4"),
    ("h\n0,a,0,0,0\n", "not a CSV of 5 numeric columns"),
])
def test_bad_profile_refused_before_the_model(tmp_path, no_solver, rows, needle):
    path = tmp_path / "profile.csv"
    path.write_text(rows)
    case = load_case(overrides={**OVERRIDES, "irregularity.profile": str(path)})
    with warnings.catch_warnings():
        warnings.simplefilter("error")                # no numpy warning comes first
        refusal(CaseError, lambda: run(case), f"irregularity.profile = '{path}'", needle)


def test_cache_naming_a_file(tmp_path, capsys, no_solver):
    f = tmp_path / "cache.pkl"
    f.write_text("not a folder")
    refusal(CaseError, lambda: DiskCache(f), f"cache folder '{f}' is a file")
    refusal(CaseError, lambda: DiskCache(f / "sub"), f"lies under '{f}', which is a file")
    cli_refusal(["run", "--cache", str(f), "-o", str(tmp_path / "o.nc"), "--set",
                 "bridge.n_spans=1000"], capsys)
    case = tmp_path / "c.toml"
    case.write_text(toml_text(BASE))
    cli_refusal(["run", str(case), "--cache", str(f), "-o", str(tmp_path / "o.nc")], capsys,
                f"cache folder '{f}' is a file")
    assert only_files(tmp_path, ["cache.pkl", "c.toml"])


def test_cache_folder_is_created_only_by_the_first_entry(tmp_path):
    folder = tmp_path / "a" / "b"
    c = DiskCache(folder)
    assert not (tmp_path / "a").exists() and len(c) == 0 and list(c) == []
    c["k"] = 1
    assert folder.is_dir() and DiskCache(folder)["k"] == 1
    if os.geteuid() != 0:                              # root may write anywhere
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o500)
        refusal(CaseError, lambda: DiskCache(ro / "c"), f"its parent '{ro}' is not writable")


# ------------------------------------------------------------------ checks before the model


def test_checks_run_before_the_model_is_built(no_solver):
    """output.psd, wheels off the track, a missing duration and too few samples are
    refused by run() itself, before the solver starts (the solvers are the sentinel)."""
    pem = {**OVERRIDES, "analysis.method": "pem"}
    refusal(CaseError, lambda: run(load_case(overrides={**pem, "output.psd": ["pier_disp_y"]})),
            "output.psd: 'pier_disp_y' is not a response of this run")
    refusal(ModelError, lambda: run(load_case(overrides={**OVERRIDES,
                                                         "approach.length_before": 10.0})),
            "at t = -0.2000 s the wheel of rail input", "off the modelled track [-10.000,",
            "analysis.run_in/settle_time")
    refusal(CaseError, lambda: run(load_case(overrides={
        "track.kind": "rigid", "train.cars": ["trailer"]})),
        "analysis.duration = 0: a run on rigid track")
    refusal(CaseError, lambda: run(load_case(overrides={
        **OVERRIDES, "analysis.method": "monte_carlo", "analysis.n_samples": 1})),
        "analysis.n_samples = 1: Monte Carlo needs at least 2")


SMALL = {"bridge.n_spans": 2, "bridge.span_length": 10.0, "bridge.girder_elements": 2,
         "bridge.pier_elements": 1, "approach.length_before": 37.0,
         "approach.length_after": 7.0, "approach.segment_length": 10.0,
         "track.fastener_spacing": 2.5, "train.cars": ["trailer"], "analysis.run_in": 1.0,
         "analysis.duration": 1e-3, "analysis.dt": 1e-3}


@pytest.mark.parametrize("extra", [{}, {"bridge.pier_height": 0.0}, {"bridge.n_spans": 1},
                                   {"bridge.supports": "rigid"}, {"track.kind": "none"},
                                   {"track.kind": "rigid"}])
def test_cheap_checks_agree_with_the_built_model(extra):
    """response_names and track_extent (no model) against the built run's own."""
    case = load_case(overrides={**SMALL, **extra})
    rs = setup(case)
    assert response_names(case) == set(available_outputs(rs))
    if case.track.kind == "slab":
        assert track_extent(case) == pytest.approx(rs.model.reader.extent(), abs=1e-9)


def test_static_residual_needs_diagonal_damping_at_load():
    refusal(CaseError, lambda: load_case(overrides={
        "reduction.system_modes": "truncated", "reduction.system_residual": "static"}),
        "reduction.system_residual = 'static' needs reduction.system_damping = 'diagonal'")


# ------------------------------------------------------------------ suggestions


def test_misspelt_keys_suggest_the_nearest(tmp_path):
    refusal(CaseKeyError, lambda: load_case(overrides={"bridge.n_span": 2}),
            "unknown key bridge.n_span", "did you mean 'bridge.n_spans'?")
    refusal(CaseKeyError, lambda: load_case(overrides={"analysis.sped_kmh": 2}),
            "did you mean 'analysis.speed_kmh'?")
    refusal(CaseKeyError, lambda: load_case(overrides={"brige.n_spans": 2}),
            "unknown key 'brige.n_spans'", "did you mean 'bridge.n_spans'?")
    refusal(CaseKeyError, lambda: load_case(overrides={"track.n_spans": 2}),
            "unknown key track.n_spans", "did you mean bridge.n_spans?")
    refusal(CaseError, lambda: load_case(overrides={"track.kind": "slabb"}),
            "track.kind = 'slabb'", "did you mean 'slab'?")
    f = tmp_path / "c.toml"
    f.write_text("[brige]\nn_spans = 2\n")
    refusal(CaseKeyError, lambda: load_case(f), "unknown table [brige]",
            "did you mean 'bridge'?")
    f.write_text("n_spans = 2\n")
    refusal(CaseKeyError, lambda: load_case(f), "unknown table [n_spans]",
            "did you mean [bridge] n_spans")


# ------------------------------------------------------------------ warnings


def _warnings_of(case) -> list:
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        check_case(case)
    return [x for x in w if issubclass(x.category, CaseWarning)]


def test_keys_the_method_ignores_warn(tmp_path):
    pem = {**OVERRIDES, "analysis.method": "pem"}
    w = _warnings_of(load_case(overrides={**pem, "analysis.n_samples": 5}))
    assert [x.category for x in w] == [IgnoredKeyWarning]
    assert "analysis.n_samples is set but not read: analysis.method = 'pem'" in str(w[0].message)
    assert _warnings_of(load_case(overrides=pem)) == []
    det = load_case(overrides={**OVERRIDES, "output.psd": ["wheel_force_z"],
                               "irregularity.n_wavenumbers": 100})
    assert set(ignored_keys(det)) == {"output.psd", "irregularity.n_wavenumbers"}
    mc = load_case(overrides={**OVERRIDES, "analysis.method": "monte_carlo",
                              "output.psd": ["wheel_force_z"], "analysis.rho_inf": 0.5})
    assert set(ignored_keys(mc)) == {"output.psd", "analysis.rho_inf"}
    assert ignored_keys(mc.replace({"analysis.integrator": "generalized_alpha"})) == {
        "output.psd": "analysis.method = 'monte_carlo'"}
    # the active window is read by Newmark runs on the unreduced model's halves: Monte
    # Carlo too, unless a measured profile keeps its samples on the whole structure
    assert "analysis.window_m" not in ignored_keys(mc.replace({"analysis.window_m": 80.0}))
    profile = tmp_path / "p.csv"
    x = np.linspace(-20.0, 600.0, 2481)
    np.savetxt(profile, np.c_[x, 1e-3 * np.sin(x), 0 * x, 0 * x, 0 * x], delimiter=",",
               header="x,vertical,alignment,cross_level,gauge", comments="")
    measured = mc.replace({"analysis.window_m": 80.0, "irregularity.profile": str(profile)})
    assert ignored_keys(measured)["analysis.window_m"].startswith(
        "analysis.method = 'monte_carlo' with irregularity.profile")
    det_measured = load_case(overrides={**OVERRIDES, "analysis.window_m": 80.0,
                                        "irregularity.profile": str(profile)})
    assert ignored_keys(det_measured)["analysis.window_m"].startswith(
        "analysis.method = 'deterministic' with irregularity.profile")
    assert "analysis.window_m" not in ignored_keys(load_case(overrides={
        **OVERRIDES, "analysis.method": "pem", "analysis.window_m": 80.0,
        "irregularity.profile": str(profile)}))
    assert "analysis.window_m" in ignored_keys(load_case(overrides={
        **OVERRIDES, "analysis.window_m": 0.0, "reduction.method": "craig_bampton"}))
    assert "analysis.window_m" not in ignored_keys(load_case(overrides={
        **OVERRIDES, "analysis.window_m": 80.0, "reduction.method": "none"}))
    # a file that spells out every key at its default warns about none of them
    assert ignored_keys(load_case(overrides={"analysis.method": "pem"})) == {}
    full = load_case(overrides={"analysis.method": "pem"})
    assert ignored_keys(load_case(overrides=_dotted(case_to_toml(full)))) == {}


def _dotted(text: str) -> dict:
    import tomllib
    d = tomllib.loads(text)
    return {f"{t}.{k}": v for t, keys in d.items() if isinstance(keys, dict)
            for k, v in keys.items()}


def test_mode_cutoff_below_the_band_warns():
    cb = {**OVERRIDES, "reduction.method": "craig_bampton"}
    w = _warnings_of(load_case(overrides={**cb, "reduction.cutoff_hz": 80.0}))
    assert [x.category for x in w] == [ModeCutoffWarning]
    assert "reduction.cutoff_hz = 80 Hz is below the highest frequency this run resolves, " \
           "100 Hz" in str(w[0].message)
    assert _warnings_of(load_case(overrides={**cb, "reduction.cutoff_hz": 100.0})) == []
    pem = {**OVERRIDES, "analysis.method": "pem", "analysis.speed_kmh": 300.0,
           "reduction.system_modes": "truncated", "reduction.system_cutoff_hz": 90.0,
           "analysis.resolve_hz": 50.0, "irregularity.wavelength_min": 1.0}
    w = _warnings_of(load_case(overrides=pem))               # v/λ_min = 83.3 Hz < 90 Hz
    assert w == []
    w = _warnings_of(load_case(overrides={**pem, "analysis.speed_kmh": 360.0}))  # 100 Hz
    assert [x.category for x in w] == [ModeCutoffWarning]
    assert "reduction.system_cutoff_hz = 90 Hz" in str(w[0].message)


# ------------------------------------------------------------------ random malformed cases

KEYS = [(t, k, m) for t, keys in schema().items() for k, m in keys.items()]
NUMERIC = [(t, k, m) for t, k, m in KEYS if m["type"] in ("int", "float")]
INTS = [(t, k, m) for t, k, m in KEYS if m["type"] == "int"]
BOUNDED_BELOW = [(t, k, m) for t, k, m in NUMERIC
                 if (m["ge"] is not None and m["ge"] >= 0) or m["gt"] is not None]
NOT_FREE_TEXT = [(t, k, m) for t, k, m in KEYS if m["type"] != "str" or m["choices"]]
FINITE_ONLY = [(t, k, m) for t, k, m in NUMERIC if not m["inf"]]
RESPONSES = response_names(load_case(overrides={**OVERRIDES, "analysis.method": "pem"}))
names = st.text("abcdefghijklmnopqrstuvwxyz_", min_size=1, max_size=12)


def _set(data, t, k, v):
    data.setdefault(t, {})[k] = v
    return data


mutation = st.one_of(
    st.sampled_from(KEYS).map(lambda x: lambda d: _set(d, x[0], x[1], math.nan)),
    st.sampled_from(FINITE_ONLY).map(lambda x: lambda d: _set(d, x[0], x[1], math.inf)),
    st.sampled_from(NUMERIC).map(lambda x: lambda d: _set(d, x[0], x[1], -math.inf)),
    st.sampled_from(INTS).flatmap(lambda x: st.integers(x[2]["le"] + 1, 10**30).map(
        lambda n: lambda d: _set(d, x[0], x[1], n))),
    st.tuples(st.sampled_from(INTS), st.floats(1.5, 1e12)).map(
        lambda x: lambda d: _set(d, x[0][0], x[0][1], x[1])),
    st.tuples(st.sampled_from(BOUNDED_BELOW), st.floats(-1e12, -1e-3)).map(
        lambda x: lambda d: _set(d, x[0][0], x[0][1], x[1])),
    st.sampled_from(NOT_FREE_TEXT).map(lambda x: lambda d: _set(d, x[0], x[1], "")),
    st.tuples(st.sampled_from(KEYS), st.dictionaries(names, st.integers(), min_size=1,
                                                     max_size=2)).map(
        lambda x: lambda d: _set(d, x[0][0], x[0][1], x[1])),
    st.tuples(st.sampled_from(list(schema())), names).filter(
        lambda x: x[1] not in schema()[x[0]]).map(lambda x: lambda d: _set(d, x[0], x[1], 1)),
    names.filter(lambda n: n not in schema() and n not in ("title", "vehicles")).map(
        lambda n: lambda d: _set(d, n, "n_spans", 1)),
    st.floats(1.01 / (4 * 100.0), 10.0).map(
        lambda dt: lambda d: _set(d, "analysis", "dt", dt)),
    st.text(min_size=1, max_size=20).filter(lambda n: n not in RESPONSES).map(
        lambda n: lambda d: _set(_set(d, "analysis", "method", "pem"), "output", "psd", [n])),
)


@settings(max_examples=60, deadline=timedelta(seconds=3),
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(kind=st.sampled_from(["mutated"] * 4 + ["bytes", "profile"]),
       mutations=st.lists(mutation, min_size=1, max_size=2),
       raw=st.binary(max_size=64))
def test_random_malformed_cases_are_refused_cleanly(tmp_path_factory, capsys, no_solver,
                                                    kind, mutations, raw):
    """Mutated keys, wrong types, NaN/inf, huge integers, empty strings, unreadable
    profiles and random bytes through ``modaltsb run FILE -o OUT``: exit 2 and one line,
    no traceback, no file written.  Random bytes may by chance be a valid case: then the
    sentinel escapes, and still nothing is written."""
    folder = tmp_path_factory.mktemp("fuzz")
    case, out = folder / "case.toml", folder / "out.nc"
    written = ["case.toml"]
    if kind == "bytes":
        case.write_bytes(raw)
    else:
        data = json.loads(json.dumps(BASE))
        if kind == "profile":
            (folder / "p.csv").write_bytes(raw)
            written.append("p.csv")
            _set(data, "irregularity", "profile", str(folder / "p.csv"))
        else:
            for m in mutations:
                m(data)
        case.write_text(toml_text(data))
    try:
        rc = main(["run", str(case), "-o", str(out)])
    except Accepted:
        assert kind == "bytes", f"accepted: {case.read_text()}"
        rc = None
    err = capsys.readouterr().err
    if rc is not None:
        lines = [line for line in err.splitlines() if line.strip()]
        assert rc == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert only_files(folder, written)
