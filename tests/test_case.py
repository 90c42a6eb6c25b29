"""Case files: defaults, overrides, round trips and bad input (each message checked)."""

import dataclasses
import pickle
import re
import subprocess
import sys
from pathlib import Path

import pytest

from modaltsb.case import (
    SECTIONS,
    case_to_toml,
    load_case,
    parse_override,
    parse_value,
    reference_markdown,
    schema,
)
from modaltsb.errors import CaseError, CaseKeyError, CaseTypeError

DOCS = Path(__file__).resolve().parents[1] / "docs" / "case-file.md"


def test_default_case_is_the_paper_bridge():
    case = load_case()
    assert case.bridge.n_spans == 9 and case.bridge.span_length == 32.5
    assert case.track.kind == "slab" and case.reduction.method == "none"


def test_overrides_parse_as_toml_values():
    assert parse_override("bridge.n_spans=1") == ("bridge.n_spans", 1)
    assert parse_value("2.5e9") == 2.5e9
    assert parse_value("true") is True
    assert parse_value('"slab"') == "slab"
    assert parse_value('["trailer", "motor"]') == ["trailer", "motor"]
    assert parse_value("slab") == "slab"                 # bare string fallback
    case = load_case(overrides=["bridge.n_spans=1", "track.kind=none",
                                'reduction.enrichment_directions=["z"]'])
    assert case.bridge.n_spans == 1 and case.track.kind == "none"
    assert case.reduction.enrichment_directions == ("z",)


def test_integer_accepted_for_float():
    case = load_case(overrides={"bridge.span_length": 30})
    assert case.bridge.span_length == 30.0 and isinstance(case.bridge.span_length, float)


def test_case_file_merges_over_default_and_round_trips(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text('title = "short"\n[bridge]\nn_spans = 2\n')
    case = load_case(f)
    assert case.bridge.n_spans == 2 and case.track == load_case().track
    g = tmp_path / "back.toml"
    g.write_text(case_to_toml(case))
    assert load_case(g) == case
    assert pickle.loads(pickle.dumps(case)) == case
    with pytest.raises(dataclasses.FrozenInstanceError):
        case.bridge.n_spans = 3


BAD = [
    ({"bridge.n_spans": 0}, CaseError, r"bridge\.n_spans = 0: must be >= 1"),
    ({"bridge.span_length": 0.0}, CaseError, r"bridge\.span_length = 0\.0: must be > 0"),
    ({"track.rail_mass": -60.0}, CaseError, r"track\.rail_mass = -60\.0: must be > 0"),
    ({"bridge.n_spans": 2.5}, CaseTypeError, r"bridge\.n_spans = 2\.5: expected an integer"),
    ({"bridge.span_length": True}, CaseTypeError,
     r"bridge\.span_length = True: expected a number \[m\]"),
    ({"bridge.n_spans": True}, CaseTypeError, r"bridge\.n_spans = True: expected an integer"),
    ({"track.kind": "ballast"}, CaseError,
     r"track\.kind = 'ballast': allowed values are 'slab', 'none', 'rigid'"),
    ({"bridge.spans": 3}, CaseKeyError, r"unknown key bridge\.spans: allowed keys of \[bridge\]"),
    ({"deck.n_spans": 3}, CaseKeyError, r"unknown key 'deck\.n_spans': expected TABLE\.KEY"),
    ({"reduction.method": "guyan"}, CaseError,
     r"reduction\.method = 'guyan': allowed values are 'craig_bampton', 'none'"),
    ({"bridge.damping_ratio": 1.5}, CaseError, r"bridge\.damping_ratio = 1\.5: must be <= 1"),
    ({"track.rayleigh_band_hz": [200.0, 10.0]}, CaseError,
     r"track\.rayleigh_band_hz = \[200\.0, 10\.0\]: the first frequency must be below"),
    ({"track.rayleigh_band_hz": [10.0]}, CaseError, r"expected a list of 2 values"),
    ({"reduction.enrichment_directions": ["z", "x"]}, CaseError,
     r"reduction\.enrichment_directions = 'x': allowed values are 'z', 'y', 'ry', 'rz', "
     r"'roll'"),
    ({"reduction.enrichment_directions": []}, CaseError, r"name at least one of"),
    ({"track.fastener_spacing": 40.0}, CaseError,
     r"track\.fastener_spacing = 40\.0: must not exceed bridge\.span_length"),
    ({"bridge.pier_height": -1}, CaseError, r"bridge\.pier_height = -1\.0: must be >= 0"),
    ({"bridge.pier_height": 0.002}, CaseError,
     r"bridge\.pier_height = 0\.002: a pier shorter than 1 m is not a slender beam"),
    ({"reduction.cutoff_hz": "nan"}, CaseTypeError, r"reduction\.cutoff_hz = 'nan'"),
    ({"title": 3}, CaseTypeError, r"title must be a string"),
]


@pytest.mark.parametrize("overrides,exc,message", BAD)
def test_bad_input_names_key_and_value(overrides, exc, message):
    with pytest.raises(exc, match=message):
        load_case(overrides=overrides)


def test_bad_files(tmp_path):
    with pytest.raises(CaseError, match=r"case file '.*missing\.toml' does not exist"):
        load_case(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[bridge\nn_spans = 2")
    with pytest.raises(CaseError, match="is not valid TOML"):
        load_case(bad)
    unknown = tmp_path / "unknown.toml"
    unknown.write_text("[girder]\nmass = 2\n")
    with pytest.raises(CaseKeyError, match=r"unknown table \[girder\]"):
        load_case(unknown)
    with pytest.raises(CaseError, match="expected KEY=VALUE"):
        load_case(overrides=["bridge.n_spans"])


def test_errors_are_builtin_subclasses():
    assert issubclass(CaseError, ValueError)
    assert issubclass(CaseKeyError, KeyError) and issubclass(CaseTypeError, TypeError)


def test_every_key_is_documented_with_its_unit():
    text = DOCS.read_text()
    assert reference_markdown() in text, "regenerate docs/case-file.md from reference_markdown()"
    for table, keys in schema().items():
        assert f"[{table}]" in text
        for name, meta in keys.items():
            row = re.search(rf"^\| `{name}` \|.*$", text, re.M)
            assert row, f"{table}.{name} missing from docs/case-file.md"
            assert f"| {meta['unit']} |" in row.group(0), f"{table}.{name}: unit"
    assert set(SECTIONS) == set(schema())


def test_cli_reports_bad_input_before_work(tmp_path):
    out = subprocess.run([sys.executable, "-m", "modaltsb", "modes", "--set",
                          "bridge.n_spans=-2"], capture_output=True, text=True)
    assert out.returncode == 2
    assert "bridge.n_spans = -2: must be >= 1" in out.stderr
