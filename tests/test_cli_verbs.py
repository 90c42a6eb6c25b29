"""The command line's verbs, exit codes, guards and the cost estimate (modaltsb.estimate)."""

import json
import math
import re
import sys
import time
import tomllib
import types

import numpy as np
import pytest
import xarray as xr

import modaltsb.estimate
import modaltsb.solvers.deterministic
import modaltsb.solvers.random_common
from modaltsb.case import case_to_dict, load_case, schema
from modaltsb.cli import PAPER, case_template, main
from modaltsb.errors import SolverError
from modaltsb.estimate import estimate, structure_counts
from modaltsb.reduction.synthesis import build_structure
from modaltsb.results import open_result
from modaltsb.run import check_case

from cases import ONE_SPAN

SHORT = {**ONE_SPAN, "analysis.duration": 0.03}
VERBS = ("run", "describe", "modes", "init", "report", "plot", "export")


def sets(overrides: dict) -> list[str]:
    """``--set KEY=VALUE`` arguments (values as TOML)."""
    out = []
    for k, v in overrides.items():
        value = json.dumps(v) if isinstance(v, (str, list)) else repr(v)
        out += ["--set", f"{k}={value}"]
    return out


class Reached(BaseException):
    """The solver was called: every check before it passed."""


@pytest.fixture
def sentinel(monkeypatch):
    """The deterministic solver replaced by a sentinel (nothing runs)."""
    def reach(*a, **k):
        raise Reached

    monkeypatch.setattr(modaltsb.solvers.deterministic, "run_deterministic", reach)


def one_line_error(capsys, rc, code=2):
    err = capsys.readouterr().err
    lines = [x for x in err.splitlines() if x.strip()]
    assert rc == code, err
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


# ------------------------------------------------------------------ help and exit codes
@pytest.mark.parametrize("verb", VERBS)
def test_every_verb_has_help_with_an_example(verb, capsys):
    assert main([verb, "--help"]) == 0
    out = capsys.readouterr().out
    assert "example" in out and f"modaltsb {verb}" in out.split("example", 1)[1]


def test_bad_input_is_one_line_exit_2_and_debug_adds_the_traceback(capsys):
    line = one_line_error(capsys, main(["run", "--set", "analysis.speed_kmh=-5"]))
    assert line.startswith("modaltsb: error: analysis.speed_kmh")
    assert main(["--debug", "describe", "--set", "analysis.speed_kmh=-5"]) == 2
    assert "Traceback" in capsys.readouterr().err
    assert main(["run", "--no-such-option"]) == 2


def test_run_failure_exit_1_and_internal_error_one_line(tmp_path, capsys, monkeypatch):
    def fail(*a, **k):
        raise SolverError("NaN in the state at t = 0.01 s")

    monkeypatch.setattr(modaltsb.solvers.deterministic, "run_deterministic", fail)
    line = one_line_error(capsys, main(["run", *sets(SHORT), "-o", str(tmp_path / "a.nc")]),
                          code=1)
    assert line == "modaltsb: run failed: NaN in the state at t = 0.01 s"

    def bug(*a, **k):
        raise KeyError("oops")

    monkeypatch.setattr(modaltsb.solvers.deterministic, "run_deterministic", bug)
    line = one_line_error(capsys, main(["run", *sets(SHORT), "-o", str(tmp_path / "a.nc")]),
                          code=1)
    assert "internal error (KeyError" in line and "--debug" in line
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ run
def test_run_writes_and_run_from_reproduces_the_numbers(tmp_path, capsys):
    a, b = tmp_path / "a.nc", tmp_path / "b.nc"
    assert main(["run", *sets(SHORT), "-o", str(a)]) == 0
    out = capsys.readouterr()
    assert f"# wrote {a}" in out.out and out.err == ""          # off a terminal: quiet
    assert main(["run", "--from", str(a), "-o", str(b)]) == 0
    first, again = open_result(a), open_result(b)
    assert set(first.data_vars) == set(again.data_vars)
    for name in first.data_vars:
        np.testing.assert_array_equal(again[name].values, first[name].values, err_msg=name)
    assert again.attrs["case"] == first.attrs["case"]
    stamp = r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ"
    assert re.fullmatch(rf"{stamp} modaltsb run .*-o {re.escape(str(a))}",
                        first.attrs["history"])
    assert re.fullmatch(rf"{stamp} modaltsb run --from {re.escape(str(a))} -o "
                        rf"{re.escape(str(b))}", again.attrs["history"])
    # --from with --set changes the stored case
    from modaltsb.cli import _load, _parser

    args = _parser().parse_args(["run", "--from", str(a), "--set", "analysis.speed_kmh=150.0"])
    case = _load(args)
    assert case.analysis.speed_kmh == 150.0
    assert case.replace({"analysis.speed_kmh": 200.0}) == load_case(overrides=SHORT)


def test_existing_output_needs_force_and_nothing_runs(tmp_path, capsys, sentinel):
    out = tmp_path / "r.nc"
    out.write_text("an earlier result")
    line = one_line_error(capsys, main(["run", *sets(SHORT), "-o", str(out)]))
    assert "exists: use --force" in line
    assert out.read_text() == "an earlier result"
    with pytest.raises(Reached):                 # --force gets to the solver
        main(["run", *sets(SHORT), "-o", str(out), "--force"])


@pytest.mark.parametrize("target, needle", [
    ("{tmp}", "is a directory"),
    ("/proc/result.nc", "/proc is a system folder"),
    ("{tmp}/file.txt/result.nc", "is not a directory"),
])
def test_output_path_checked_before_any_work(tmp_path, capsys, sentinel, target, needle):
    (tmp_path / "file.txt").write_text("x")
    t0 = time.perf_counter()
    line = one_line_error(capsys, main(["run", *sets(SHORT), "-o",
                                        target.format(tmp=tmp_path)]))
    assert needle in line and time.perf_counter() - t0 < 5.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt"]


def test_default_output_names(tmp_path, monkeypatch, sentinel):
    from modaltsb.cli import _default_output, _parser

    monkeypatch.chdir(tmp_path)
    p = _parser()
    assert str(_default_output(p.parse_args(["run"]))) == "modaltsb-default.nc"
    assert str(_default_output(p.parse_args(["run", "dir/bridge.toml"]))) == "bridge.nc"
    assert str(_default_output(p.parse_args(["run", "--from", "x/old.nc"]))) == "old-rerun.nc"


def test_case_and_from_together_is_bad_input(tmp_path, capsys):
    line = one_line_error(capsys, main(["run", "case.toml", "--from", "a.nc"]))
    assert "not both" in line


def test_huge_case_refused_by_the_memory_estimate_in_seconds(tmp_path, capsys, sentinel):
    t0 = time.perf_counter()
    rc = main(["run", "--set", "bridge.n_spans=100", "--set", "bridge.span_length=200.0",
               "--set", "track.fastener_spacing=0.1", "-o", str(tmp_path / "big.nc")])
    line = one_line_error(capsys, rc)
    assert time.perf_counter() - t0 < 10.0
    gb = [float(x) for x in re.findall(r"([\d.]+) GB", line)]
    assert "would need about" in line and "available" in line and "--force" in line
    assert gb[0] > modaltsb.estimate.available_memory() / 1e9
    assert list(tmp_path.iterdir()) == []


def test_memory_refusal_and_force(tmp_path, capsys, sentinel, monkeypatch):
    monkeypatch.setattr(modaltsb.estimate, "available_memory", lambda: 1e6)   # 1 MB
    line = one_line_error(capsys, main(["run", *sets(SHORT), "-o", str(tmp_path / "a.nc")]))
    assert "and this machine has 1 MB available" in line
    with pytest.raises(Reached):
        main(["run", *sets(SHORT), "-o", str(tmp_path / "a.nc"), "--force"])


def test_warnings_are_one_line(tmp_path, capsys, sentinel):
    with pytest.raises(Reached):
        main(["run", *sets({**SHORT, "analysis.n_samples": 7}), "-o", str(tmp_path / "a.nc")])
    err = capsys.readouterr().err.splitlines()
    assert [x for x in err if "n_samples" in x] == [
        next(x for x in err if x.startswith("modaltsb: warning: analysis.n_samples"))]


def test_progress_bar_on_a_terminal_only(capsys):
    from modaltsb.cli import _Progress

    quiet = _Progress(False, "deterministic")
    for k in range(1, 11):
        quiet(k, 10)
    quiet.close()
    assert capsys.readouterr().err == ""
    pytest.importorskip("tqdm")
    bar = _Progress(True, "deterministic")
    for k in range(1, 11):
        bar(k, 10)
    assert bar.bar.n == 10 and bar.bar.total == 10
    bar(5, 20)                                      # the total may grow (blocks of columns)
    assert bar.bar.total == 20 and bar.bar.n == 5
    bar.close()
    assert "deterministic" in capsys.readouterr().err


# ------------------------------------------------------------------ the estimate
@pytest.mark.parametrize("overrides", [
    ONE_SPAN, {**ONE_SPAN, "track.kind": "none"}, {**ONE_SPAN, "bridge.supports": "rigid"},
    {**ONE_SPAN, "bridge.n_spans": 3, "bridge.pier_height": 0.0},
    {**ONE_SPAN, "bridge.n_spans": 3, "bridge.pier_elements": 3, "approach.length_after": 0.0},
    {**ONE_SPAN, "bridge.n_spans": 2, "track.kind": "none", "bridge.supports": "rigid"},
])
def test_dof_counts_match_the_built_structure(overrides):
    case = load_case(overrides={**overrides, "reduction.method": "none"})
    comps, n = structure_counts(case)
    S = build_structure(case)
    assert n == S.n_dofs == S.n_dofs_full
    built = {}
    for p in S.parts:
        built.setdefault(p.placement.kind, []).append(p.component.n_dofs)
    assert {c.kind: [c.n_dofs] * c.count for c in comps} == built


def test_counted_craig_bampton_coordinates_match_the_built_structure():
    case = load_case(overrides={**ONE_SPAN, "bridge.n_spans": 2})
    est = estimate(case, count_modes=True)
    assert est.n_coordinates == build_structure(case).n_dofs
    assert all(c.n_modes is not None and c.n_modes > 0 for c in est.components
               if c.kind != "pier")


@pytest.mark.parametrize("method", ["deterministic", "pem"])
def test_estimated_steps_are_those_of_the_run(method):
    case = load_case(overrides={**ONE_SPAN, "approach.length_after": 40.0, "analysis.dt": 0.0,
                                "analysis.method": method})       # the whole crossing
    plan, est = check_case(case), estimate(case)
    assert est.dt == plan.dt and est.n_steps == plan.n_steps
    assert est.duration == pytest.approx(plan.duration, rel=1e-12)


def test_pem_columns_are_those_the_run_integrates():
    from modaltsb.solvers.random_common import random_setup

    case = load_case(overrides={
        **ONE_SPAN, "analysis.method": "pem", "train.cars": ["qc"],
        "vehicles.qc.kind": "sprung_mass", "vehicles.qc.m_s": 4.0e4, "vehicles.qc.k_s": 2.5e7,
        "vehicles.qc.c_s": 2.0e5, "vehicles.qc.m_u": 6000.0, "irregularity.n_wavenumbers": 150,
        "analysis.workers": 1})
    rsr = random_setup(case)
    live = int(np.sum(np.any(rsr.T != 0.0, axis=0)))
    assert 0 < live < 4                              # a sprung mass feels no alignment
    est = estimate(case)
    assert est.n_columns == 2 * live * 150 + 1 and est.n_blocks >= 1


@pytest.mark.parametrize("with_profile", [False, True])
def test_pem_blocks_are_those_the_run_cuts(tmp_path, with_profile):
    """On the mirror halves PEM cuts each parity group (vertical and gauge; alignment and
    cross level) into blocks of its own, with a measured profile too (only the mean's
    block runs whole): the estimate counts the same blocks as ``pem._parity_blocks`` for
    block sizes that do not divide the groups evenly."""
    from modaltsb.solvers.parallel import columns_for_workers
    from modaltsb.solvers.pem import _parity_blocks
    from modaltsb.solvers.random_common import columns_per_block, random_setup

    base = {**ONE_SPAN, "reduction.method": "none", "analysis.method": "pem",
            "irregularity.grid": "log_wavelength", "irregularity.n_wavenumbers": 37,
            "analysis.duration": 0.05}
    if with_profile:
        x = np.linspace(-40.0, 30.0, 141)
        path = tmp_path / "profile.csv"
        np.savetxt(path, np.column_stack([x] + [1e-4 * np.sin(x / (3.0 + i))
                                                for i in range(4)]),
                   delimiter=",", header="x,vertical,alignment,cross_level,gauge",
                   comments="")
        base["irregularity.profile"] = str(path)
    rsr = random_setup(load_case(overrides={**base, "analysis.workers": 1}))
    assert rsr.run.model.mirror is not None
    cols = np.array([(c, k) for c in range(4) for k in range(37)])
    n = rsr.run.model.n_s + rsr.run.model.n_v + 3 * rsr.run.model.n_r
    # four workers asked on fewer cores: the run still shares the columns four ways
    for workers, per_block in ((1, 30), (2, 30), (2, 50), (1, 200), (4, 30)):
        # the block memory that gives per_block columns (columns_per_block's rule)
        mb = (per_block + 0.5) * 16 * modaltsb.solvers.random_common._ARRAYS_PER_COLUMN * n
        case = load_case(overrides={**base, "analysis.workers": workers,
                                    "analysis.block_memory_mb": mb / 2**20})
        B = columns_per_block(random_setup(case).run)
        assert B == per_block
        blocks, _ = _parity_blocks(rsr, cols, columns_for_workers(len(cols), B, workers))
        assert estimate(case).n_blocks == len(blocks), (workers, per_block)


def test_monte_carlo_estimate_counts_its_halves_and_the_window():
    """A Monte Carlo sample is a column on each mirror half (its symmetric and antisymmetric
    components): the estimate counts the window (shorter with it on), two halves for all
    four components, one for vertical alone (the symmetric half) and for alignment alone
    (its samples on the antisymmetric half, the mean beside them), and one whole run with
    a measured profile."""
    from modaltsb.estimate import _monte_carlo_halves
    from modaltsb.vehicle.train import build_train

    mc = load_case(overrides={"analysis.method": "monte_carlo"})
    on, off = estimate(mc), estimate(mc.replace({"analysis.window_m": 0.0}))
    assert on.time_s < 0.8 * off.time_s
    blocks = build_train(mc, mc.analysis.speed_kmh / 3.6)
    for comps, want in (((), (2, 2)), (("vertical", "gauge"), (1, 1)),
                        (("alignment",), (2, 1)), (("cross_level", "vertical"), (2, 2))):
        case = mc.replace({"irregularity.components": list(comps)}) if comps else mc
        assert _monte_carlo_halves(case, blocks, False) == want, comps
    assert _monte_carlo_halves(mc, blocks, True) == (1, 1)


def test_default_case_estimate_matches_the_measured_run():
    """docs/performance.md: the README main job took 47.8 s and 0.88 GB (2026-12-23, the
    mirror split on); the cost model is calibrated there and must stay within its stated
    factor of two."""
    est = estimate(load_case())
    assert est.n_dofs == 20616 and est.n_inputs == 128 and est.n_columns == 1
    assert 47.8 / 2 < est.time_s < 47.8 * 2
    assert 0.88e9 / 2 < est.memory < 0.88e9 * 2


def test_estimate_does_not_grow_with_the_case(monkeypatch):
    """A huge model is sized in milliseconds: nothing proportional to it is built."""
    big = load_case(overrides={"bridge.n_spans": 100, "bridge.span_length": 200.0,
                               "track.fastener_spacing": 0.1, "bridge.girder_elements": 1000})
    t0 = time.perf_counter()
    est = estimate(big)
    assert time.perf_counter() - t0 < 2.0
    assert est.n_dofs > 1_000_000 and est.memory > 1e11


def test_describe_prints_the_model_and_the_estimate(capsys):
    assert main(["describe", *sets(SHORT)]) == 0
    out = capsys.readouterr().out
    n = build_structure(load_case(overrides=SHORT)).n_dofs
    assert f"{n:,} coordinates" in out
    for word in ("components", "modes kept", "time steps", "columns", "memory", "estimate"):
        assert word in out, word


# ------------------------------------------------------------------ init
def test_init_writes_a_commented_case_that_loads_back(tmp_path, capsys):
    path = tmp_path / "case.toml"
    assert main(["init", str(path)]) == 0
    text = path.read_text()
    assert load_case(path) == load_case()
    data = tomllib.loads(text)                    # every key is in the file, with its value
    default = case_to_dict(load_case())
    for table, keys in schema().items():
        assert set(data[table]) == set(keys), table
        for k in keys:
            assert data[table][k] == default[table][k], f"{table}.{k}"
    lines = text.splitlines()
    for i, line in enumerate(lines):                 # a comment with the unit above each key
        m = re.match(r"^(\w+) = ", line)
        if m and i > 0 and m.group(1) != "title":
            above = lines[i - 1] if not lines[i - 1].startswith("# paper:") else lines[i - 2]
            assert above.startswith("# "), line
    assert "# rail Young's modulus [Pa]; allowed: > 0" in text
    assert 'allowed: "slab", "none", "rigid"' in text
    for dotted, (value, _) in PAPER.items():
        table, key = dotted.split(".")
        marked = f"# paper: {key} = " in text
        assert marked == (default[table][key] != value), dotted
    assert one_line_error(capsys, main(["init", str(path)])).endswith(
        "exists: use --force to overwrite it, or choose another name with -o")
    assert main(["init", str(path), "--force"]) == 0


def test_init_to_standard_output(capsys):
    assert main(["init", "-"]) == 0
    assert capsys.readouterr().out == case_template()


# ------------------------------------------------------------------ report, plot, export
@pytest.fixture(scope="module")
def result(tmp_path_factory):
    path = tmp_path_factory.mktemp("result") / "r.nc"
    assert main(["run", *sets(SHORT), "-o", str(path)]) == 0
    return path


@pytest.fixture
def stand_ins(monkeypatch):
    """Stand-in post modules that record their calls (the CLI's wiring only)."""
    calls = {}

    def report(ds, format):
        calls["report"] = (ds, format)
        return f"<{format}>{ds.attrs['method']}"

    def plot(ds, responses=None, outdir=".", other=None, kinds=None):
        for name in responses or []:           # as the real module refuses an unknown name
            if name not in ds.data_vars:
                raise ValueError(f"response {name!r} is not a variable of this result; it "
                                 f"has {', '.join(sorted(map(str, ds.data_vars)))}")
        calls["plot"] = (ds, responses, outdir, other, kinds)
        return [outdir / "f.png"]

    def export(ds, path, format, time_histories=False):
        calls["export"] = (ds, path, format, time_histories)
        return [path]

    for name, fn in (("report", report), ("plots", plot), ("export", export)):
        mod = types.ModuleType(f"modaltsb.post.{name}")
        setattr(mod, fn.__name__, fn)
        monkeypatch.setitem(sys.modules, f"modaltsb.post.{name}", mod)
    return calls


def test_report_plot_export_wiring(result, tmp_path, capsys, stand_ins):
    capsys.readouterr()
    assert main(["report", str(result), "--format", "markdown"]) == 0
    assert capsys.readouterr().out == "<markdown>deterministic\n"
    assert stand_ins["report"][0].attrs["case"] == open_result(result).attrs["case"]
    html = tmp_path / "r.html"
    assert main(["report", str(result), "--format", "html", "-o", str(html)]) == 0
    assert html.read_text() == "<html>deterministic"
    figs = tmp_path / "figs"
    assert main(["plot", str(result), "--response", "girder_acc_z", "-o", str(figs),
                 "--compare", str(result)]) == 0
    ds, responses, outdir, other, kinds = stand_ins["plot"]
    assert responses == ["girder_acc_z"] and outdir == figs and isinstance(other, xr.Dataset)
    assert kinds is None
    assert main(["plot", str(result), "--kind", "std", "-o", str(figs)]) == 0
    assert stand_ins["plot"][4] == ["std"]
    assert main(["export", str(result), "--format", "csv", "--time", "-o",
                 str(tmp_path / "t.csv")]) == 0
    assert stand_ins["export"][1:] == (tmp_path / "t.csv", "csv", True)
    assert f"# wrote {tmp_path / 't.csv'}" in capsys.readouterr().out


def test_post_verbs_refuse_bad_input(result, tmp_path, capsys, stand_ins):
    line = one_line_error(capsys, main(["report", str(tmp_path / "none.nc")]))
    assert "does not exist" in line
    line = one_line_error(capsys, main(["plot", str(result), "--response", "girder_acc"]))
    assert "'girder_acc' is not a variable" in line and "girder_acc_z" in line
    (tmp_path / "x_verdicts.csv").write_text("old")        # a file that export would write
    line = one_line_error(capsys, main(["export", str(result), "--format", "csv", "-o",
                                        str(tmp_path / "x.csv")]))
    assert "x_verdicts.csv' exists" in line and "export" not in stand_ins


def test_missing_optional_package_is_named(result, capsys, monkeypatch):
    mod = types.ModuleType("modaltsb.post.plots")

    def plot(*a, **k):
        raise ModuleNotFoundError("No module named 'matplotlib'", name="matplotlib")

    mod.plot = plot
    monkeypatch.setitem(sys.modules, "modaltsb.post.plots", mod)
    line = one_line_error(capsys, main(["plot", str(result)]))
    assert "'matplotlib'" in line and "pip install" in line


def test_isfinite_estimate_formatting():
    from modaltsb.estimate import format_bytes, format_seconds

    assert format_seconds(271) == "4 min 31 s" and format_seconds(4670) == "1 h 17 min"
    assert format_seconds(math.inf) == "forever" and format_bytes(1.19e9) == "1.19 GB"
    assert format_bytes(523e6) == "523 MB"


def test_cost_model_constants_are_documented():
    """docs/getting-started.md lists every constant of the cost model with its value."""
    from pathlib import Path

    from modaltsb.estimate import COST

    doc = (Path(__file__).parents[1] / "docs" / "getting-started.md").read_text()
    rows = dict(re.findall(r"^\| `(\w+)` \| ([^|]+) \|", doc, flags=re.M))
    assert set(rows) == set(COST)
    for name, (value, _, _) in COST.items():
        shown = float(rows[name].replace(" ", ""))
        assert shown == pytest.approx(value, rel=0.01), name


# ------------------------------------------------------------------ the real post modules
def test_report_verb_with_the_report_module(result, tmp_path, capsys):
    from modaltsb.post.report import report

    capsys.readouterr()
    ds = open_result(result)
    assert main(["report", str(result)]) == 0
    assert capsys.readouterr().out == report(ds, "text").rstrip("\n") + "\n"
    csv = tmp_path / "r.csv"
    assert main(["report", str(result), "--format", "csv", "-o", str(csv)]) == 0
    assert csv.read_text() == report(ds, "csv")
    line = one_line_error(capsys, main(["report", str(result), "--format", "csv", "-o",
                                        str(csv)]))
    assert "exists: use --force" in line


def test_plot_verb_with_the_plots_module(result, tmp_path, capsys):
    pytest.importorskip("matplotlib")
    capsys.readouterr()
    figs = tmp_path / "figs"
    assert main(["plot", str(result), "--response", "girder_acc_z", "-o", str(figs)]) == 0
    written = [line.removeprefix("# wrote ") for line in capsys.readouterr().out.splitlines()]
    assert written and all(p.startswith(str(figs)) for p in written)
    for p in written:
        with open(p, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"


def test_export_verb_with_the_export_module(result, tmp_path, capsys):
    capsys.readouterr()
    base = tmp_path / "tables" / "r.csv"
    assert main(["export", str(result), "--format", "csv", "-o", str(base)]) == 0
    names = sorted(p.name for p in base.parent.iterdir())
    assert names == ["r_case.csv", "r_summary.csv", "r_verdicts.csv"]
    line = one_line_error(capsys, main(["export", str(result), "--format", "csv", "-o",
                                        str(base)]))
    assert "r_case.csv' exists" in line
    assert main(["export", str(result), "--format", "csv", "-o", str(base), "--force"]) == 0
    pytest.importorskip("openpyxl")
    book = tmp_path / "r.xlsx"
    assert main(["export", str(result), "--format", "xlsx", "-o", str(book)]) == 0
    assert book.read_bytes()[:2] == b"PK"                     # a zip container


def test_run_stores_the_verdicts_in_the_file(result):
    import json

    from modaltsb.post.verdicts import read_verdicts
    ds = open_result(result)
    rows = json.loads(ds.attrs["verdicts"])
    assert rows and {"check", "status", "limit"} <= set(rows[0])
    assert len(read_verdicts(ds)) == len(rows)
    assert "pass" in ds.attrs["verdict_summary"]
