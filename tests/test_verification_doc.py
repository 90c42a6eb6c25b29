"""docs/verification.md cannot drift from the test suite.

The page lists every closed-form and cross-method check of the suite, one table row per
check, with its tolerance, its measured value where the test states one, and the test's node
id.  Read with ``ast`` and regular expressions only (no solver runs, well under a second):

1. every node id on the page (``tests/test_x.py::test_name``, parametrized tests by their
   base name) is a test function of the suite;
2. every number in a code span of a row's *tolerance* cell is a numeric literal of that
   test function (its body, decorators and defaults, or a module-level constant it names),
   and every number in a code span of the *measured* cell is written in the test function's
   source or in the comment block right above it;
3. every test function of a covered file (every ``tests/test_*.py`` the page does not list
   under "Test files this page does not cover") is either a row of a check table or listed
   under "Tests in the covered files that are not verification checks"; a test file that
   is neither covered nor listed is reported too, so a new file must be classified.

The last test feeds the checker a made-up page and module and checks that it reports each
kind of drift.
"""

from __future__ import annotations

import ast
import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "verification.md"

#: A node id as the page writes it (base name: no parametrization).
NODE = re.compile(r"^tests/(test_\w+\.py)::(\w+)$")
#: A decimal or scientific number not glued to a name (``f_1``, ``x2`` are not numbers).
NUMBER = re.compile(r"(?<![A-Za-z_0-9.])(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?")
CODE = re.compile(r"`([^`]+)`")
CELL = re.compile(r"(?<!\\)\|")

#: Headings of the two lists that are not check tables.
NOT_CHECKS = "Tests in the covered files that are not verification checks"
NOT_COVERED = "Test files this page does not cover"


# ------------------------------------------------------------------ the page


@dataclass
class Row:
    """One table row: its cells by (lower-case) header, its heading and its line."""

    cells: dict[str, str]
    heading: str
    line: int


@dataclass
class Page:
    """The page's check rows, its list of non-check tests and its list of uncovered files."""

    checks: list[Row] = field(default_factory=list)
    not_checks: list[Row] = field(default_factory=list)
    not_covered: list[Row] = field(default_factory=list)


def _cells(line: str) -> list[str]:
    """Cells of a Markdown table line, outer pipes dropped, escaped pipes restored."""
    parts = CELL.split(line.strip())[1:-1]
    return [p.strip().replace("\\|", "|") for p in parts]


def parse_page(text: str) -> Page:
    """Tables of the page, sorted by kind.

    A check table has a ``tolerance`` and a ``test`` column; the tables under the headings
    :data:`NOT_CHECKS` and :data:`NOT_COVERED` are the two lists.
    """
    page = Page()
    heading, header = "", None
    for number, line in enumerate(text.splitlines(), start=1):
        if line.startswith("#"):
            heading, header = line.lstrip("#").strip(), None
            continue
        if not line.startswith("|"):
            header = None
            continue
        cells = _cells(line)
        if header is None:
            header = [c.lower() for c in cells]
            continue
        if all(set(c) <= set("-: ") for c in cells):
            continue                                        # the separator line
        row = Row(dict(zip(header, cells)), heading, number)
        if heading == NOT_CHECKS:
            page.not_checks.append(row)
        elif heading == NOT_COVERED:
            page.not_covered.append(row)
        elif "tolerance" in header and "test" in header:
            page.checks.append(row)
    return page


def node_id(row: Row) -> tuple[str, str] | None:
    """(file, function) of the row's ``test`` cell, None when it is not one node id."""
    spans = CODE.findall(row.cells.get("test", ""))
    match = NODE.match(spans[0]) if len(spans) == 1 else None
    return (match[1], match[2]) if match else None


def column(row: Row, word: str) -> str:
    """The cell whose header contains ``word`` ('' if none)."""
    return next((v for k, v in row.cells.items() if word in k), "")


def numbers(text: str) -> list[float]:
    """The numbers written in ``text``."""
    return [float(m) for m in NUMBER.findall(text)]


def span_numbers(cell: str) -> list[float]:
    """The numbers inside the code spans of a cell."""
    return [x for span in CODE.findall(cell) for x in numbers(span)]


# ------------------------------------------------------------------ the suite


@dataclass
class SuiteFunction:
    """A test function: its numeric literals and the text of its source and comments."""

    constants: list[float]
    source: str


def _numeric(node: ast.AST) -> list[float]:
    return [float(n.value) for n in ast.walk(node) if isinstance(n, ast.Constant)
            and isinstance(n.value, (int, float)) and not isinstance(n.value, bool)]


def index_module(source: str) -> dict[str, SuiteFunction]:
    """Test functions of one module (module level and in ``Test*`` classes) by name.

    Constants: the literals of the function (decorators and defaults included) and of every
    module-level assignment whose name the function reads.  Source: the function's lines
    with the comment block directly above them.
    """
    tree = ast.parse(source)
    lines = source.splitlines()
    module_values: dict[str, list[float]] = {}
    for node in tree.body:
        targets = (node.targets if isinstance(node, ast.Assign)
                   else [node.target] if isinstance(node, ast.AnnAssign) and node.value
                   else [])
        for t in targets:
            if isinstance(t, ast.Name):
                module_values[t.id] = _numeric(node.value)
    functions = [n for n in tree.body if isinstance(n, ast.FunctionDef)]
    for cls in tree.body:
        if isinstance(cls, ast.ClassDef) and cls.name.startswith("Test"):
            functions += [n for n in cls.body if isinstance(n, ast.FunctionDef)]
    out = {}
    for fn in functions:
        if not fn.name.startswith("test"):
            continue
        consts = _numeric(fn)
        for n in ast.walk(fn):
            if isinstance(n, ast.Name) and n.id in module_values:
                consts += module_values[n.id]
        first = min([fn.lineno] + [d.lineno for d in fn.decorator_list]) - 1
        while first > 0 and lines[first - 1].lstrip().startswith("#"):
            first -= 1
        out[fn.name] = SuiteFunction(consts, "\n".join(lines[first:fn.end_lineno]))
    return out


def index_suite(sources: dict[str, str]) -> dict[str, dict[str, SuiteFunction]]:
    """{file name: {test name: SuiteFunction}} of the given test modules' sources."""
    return {name: index_module(text) for name, text in sources.items()}


def _found(x: float, values: list[float]) -> bool:
    return any(math.isclose(abs(x), abs(v), rel_tol=1e-12, abs_tol=0.0) for v in values)


# ------------------------------------------------------------------ the checks


def id_problems(page: Page, suite) -> list[str]:
    """Rows whose node id is malformed or names no test function of the suite."""
    out = []
    for row in page.checks + page.not_checks:
        nid = node_id(row)
        if nid is None:
            out.append(f"line {row.line}: the test cell holds no single node id "
                       f"tests/test_x.py::test_name: {row.cells.get('test', '')!r}")
        elif nid[0] not in suite or nid[1] not in suite[nid[0]]:
            out.append(f"line {row.line}: tests/{nid[0]}::{nid[1]} is not in the suite")
    for row in page.not_covered:
        name = "".join(CODE.findall(row.cells.get("file", "")))
        if not re.fullmatch(r"tests/test_\w+\.py", name) or name[6:] not in suite:
            out.append(f"line {row.line}: {name!r} is not a test file of the suite")
    return out


def tolerance_problems(page: Page, suite) -> list[str]:
    """Tolerance numbers that are not literals, measured numbers not in the source."""
    out = []
    for row in page.checks:
        nid = node_id(row)
        if nid is None or nid[0] not in suite or nid[1] not in suite[nid[0]]:
            continue                                        # reported by id_problems
        fn = suite[nid[0]][nid[1]]
        where = f"line {row.line} (tests/{nid[0]}::{nid[1]})"
        tol = column(row, "tolerance")
        if not CODE.findall(tol):
            out.append(f"{where}: the tolerance cell has no code span")
        for x in span_numbers(tol):
            if not _found(x, fn.constants):
                out.append(f"{where}: tolerance {x:g} is not a literal of the test")
        written = numbers(fn.source)
        for x in span_numbers(column(row, "measured")):
            if not _found(x, written):
                out.append(f"{where}: measured {x:g} is not written in the test")
    return out


def coverage_problems(page: Page, suite) -> list[str]:
    """Test functions of covered files that the page does not list, and unclassified files."""
    rows = {node_id(r) for r in page.checks}
    listed = {node_id(r) for r in page.not_checks}
    skipped = {"".join(CODE.findall(r.cells.get("file", "")))[6:] for r in page.not_covered}
    covered_files = {nid[0] for nid in rows if nid}
    out = []
    for nid in sorted(rows & listed - {None}):
        out.append(f"tests/{nid[0]}::{nid[1]} is both a check and listed as not a check")
    for name in sorted(covered_files & skipped):
        out.append(f"tests/{name} has check rows but is listed as not covered")
    for name in sorted(suite):
        if name in skipped:
            continue
        if name not in covered_files:
            out.append(f"tests/{name} is neither covered by the page nor listed under "
                       f"'{NOT_COVERED}'")
            continue
        for test in sorted(suite[name]):
            if (name, test) not in rows | listed:
                out.append(f"tests/{name}::{test} is missing from the page (a check row, "
                           f"or '{NOT_CHECKS}')")
    return out


# ------------------------------------------------------------------ on the real page


@pytest.fixture(scope="module")
def real():
    sources = {p.name: p.read_text(encoding="utf-8")
               for p in sorted((ROOT / "tests").glob("test_*.py"))}
    return parse_page(PAGE.read_text(encoding="utf-8")), index_suite(sources)


def test_the_page_has_check_rows_and_both_lists(real):
    page, _ = real
    assert len(page.checks) > 100
    assert page.not_checks and page.not_covered


def test_every_node_id_on_the_page_is_a_test_of_the_suite(real):
    problems = id_problems(*real)
    assert not problems, "\n".join(problems)


def test_every_tolerance_and_measured_value_is_the_test_s_own(real):
    problems = tolerance_problems(*real)
    assert not problems, "\n".join(problems)


def test_every_check_of_the_covered_files_is_on_the_page(real):
    problems = coverage_problems(*real)
    assert not problems, "\n".join(problems)


# ------------------------------------------------------------------ the checker can fail

FAKE_MODULE = '''
import pytest

EXACT = 1e-9


@pytest.mark.parametrize("n", [4, 8])
def test_closed_form(n):
    # measured 6.3e-4 when written
    assert abs(n - 4.0) < 2e-3 * n


def test_exact():
    assert 0.0 < EXACT


def test_message():
    with pytest.raises(ValueError):
        raise ValueError("x")
'''

FAKE_PAGE = """# Verification

## A group

| check | reference | tolerance | why this size | measured when the test was written | test |
|---|---|---|---|---|---|
| a | b | `< 2e-3 n` | c | `6.3e-4` | `tests/test_fake.py::test_closed_form` |
| a | b | `< 5e-3` | c | `7.2e-4` | `tests/test_fake.py::test_closed_form` |
| a | b | `< 1e-9` | c | — | `tests/test_fake.py::test_exact` |
| a | b | `< 1e-9` | c | — | `tests/test_fake.py::test_gone` |

## Tests in the covered files that are not verification checks

| test | what it tests instead |
|---|---|
| `tests/test_fake.py::test_message` | an error message |

## Test files this page does not cover

| file | what it tests |
|---|---|
| `tests/test_other.py` | plumbing |
"""


def test_the_checker_reports_each_kind_of_drift():
    suite = index_suite({"test_fake.py": FAKE_MODULE, "test_other.py": "def test_x(): pass\n",
                         "test_new.py": "def test_y(): pass\n"})
    page = parse_page(FAKE_PAGE)
    assert len(page.checks) == 4 and len(page.not_checks) == 1 and len(page.not_covered) == 1
    assert id_problems(page, suite) == [
        "line 10: tests/test_fake.py::test_gone is not in the suite"]
    # 2e-3, 6.3e-4 and the module constant EXACT are the test's own; 5e-3 and 7.2e-4 not
    assert tolerance_problems(page, suite) == [
        "line 8 (tests/test_fake.py::test_closed_form): tolerance 0.005 is not a literal of "
        "the test",
        "line 8 (tests/test_fake.py::test_closed_form): measured 0.00072 is not written in "
        "the test"]
    # an unclassified new file; drop the message test from its list and it is missing
    assert coverage_problems(page, suite) == [
        "tests/test_new.py is neither covered by the page nor listed under "
        f"'{NOT_COVERED}'"]
    page.not_checks.clear()
    assert "tests/test_fake.py::test_message is missing from the page" in "\n".join(
        coverage_problems(page, suite))
