"""What a sweep varies: the swept case keys, their values, and the dims they become.

A sweep is the outer product of the values of one or more dotted case keys; point
``(i, j, …)`` is the base case with key 1 set to its value ``i``, key 2 to its value ``j``,
and so on (C order: the last key varies fastest).  On the command line a key's values are
written as a SPEC (:func:`parse_spec`): a list ``200,250,300`` or an inclusive range
``200:350:10``, each value parsed as TOML like a ``--set`` value.

Each swept key becomes a dimension of the result named after the key's last part
(``analysis.speed_kmh`` → ``speed_kmh``), or after the whole key with ``.`` → ``__`` where
two keys share their last part or the last part is a name the results use already
(:data:`RESERVED`).
"""

from __future__ import annotations

import json
import math
import re
from collections import Counter
from dataclasses import dataclass
from decimal import Decimal, InvalidOperation
from typing import Any, Iterator, Mapping

import numpy as np

from modaltsb.case import Case, parse_value, schema
from modaltsb.errors import CaseError, CaseKeyError

__all__ = ["Parameter", "SweepSpec", "parse_spec", "make_spec", "dim_names", "RESERVED",
           "MAX_POINTS"]

#: Names of the sweep result that a swept key's dim may not take (the response dims and
#: the sweep's own variables).
RESERVED = frozenset({"time", "step", "car", "car_name", "wheelset", "wheelset_car",
                      "wheelset_in_car", "side", "span", "pier", "sample", "component",
                      "wavenumber", "psd_time", "frequency", "mode", "status", "error",
                      "wall_time", "warnings", "point"})

#: Most points one sweep may hold.
MAX_POINTS = 100_000

_NUMBER = (int, float)


@dataclass(frozen=True)
class Parameter:
    """One swept key.

    Attributes
    ----------
    key : str
        The dotted case key (``"analysis.speed_kmh"``).
    values : tuple
        Its values, in sweep order.
    dim : str
        The result's dimension name for it.
    unit : str or None
        The key's unit (UDUNITS, from the case schema); None for text or unknown keys.
    doc : str
        The key's description (the case schema), or the key itself.
    """

    key: str
    values: tuple
    dim: str
    unit: str | None
    doc: str

    def coordinate(self) -> np.ndarray:
        """The dim's coordinate values: numbers as numbers, lists as text labels.

        Returns
        -------
        numpy.ndarray
            bool, int64 or float64 for numeric values; object (str) otherwise: a list
            value of strings as ``"a,b"``, another value as its JSON text.
        """
        v = self.values
        if all(isinstance(x, bool) for x in v):
            return np.array(v, dtype=bool)
        if all(isinstance(x, int) and not isinstance(x, bool) for x in v):
            return np.array(v, dtype=np.int64)
        if all(isinstance(x, _NUMBER) and not isinstance(x, bool) for x in v):
            return np.array(v, dtype=np.float64)
        labels = [_label(x) for x in v]
        if len(set(labels)) < len(labels):
            labels = [json.dumps(x) for x in v]
        return np.array(labels, dtype=object)


def _label(value: Any) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, (list, tuple)) and value and all(isinstance(x, str) for x in value):
        return ",".join(value)
    return json.dumps(value)


@dataclass(frozen=True)
class SweepSpec:
    """The swept keys of a sweep, in dimension order.

    Attributes
    ----------
    parameters : tuple of Parameter
        One per swept key; the first is the outermost dimension.
    """

    parameters: tuple[Parameter, ...]

    @property
    def dims(self) -> tuple[str, ...]:
        """The sweep's dimension names."""
        return tuple(p.dim for p in self.parameters)

    @property
    def shape(self) -> tuple[int, ...]:
        """Number of values of each swept key."""
        return tuple(len(p.values) for p in self.parameters)

    @property
    def size(self) -> int:
        """Number of points [1]."""
        return math.prod(self.shape)

    def indices(self) -> Iterator[tuple[int, ...]]:
        """The points' grid indices in C order (the last key fastest)."""
        return iter(np.ndindex(*self.shape))

    def overrides(self, index: tuple[int, ...]) -> dict[str, Any]:
        """The dotted overrides of the point at grid ``index`` (a tuple of value indices)."""
        return {p.key: p.values[i] for p, i in zip(self.parameters, index)}

    def label(self, index: tuple[int, ...]) -> str:
        """The point in words, e.g. ``"speed_kmh=250, n_spans=2"``."""
        return ", ".join(f"{p.dim}={_label(p.values[i])}"
                         for p, i in zip(self.parameters, index))

    def to_json(self) -> dict:
        """The specification as plain JSON data: ``{key: [values…]}`` in dim order."""
        return {p.key: list(p.values) for p in self.parameters}


# --------------------------------------------------------------------------- SPEC text
_RANGE = re.compile(r"^([^:]+):([^:]+):([^:]+)$")


def parse_spec(text: str) -> list:
    """The values of one swept key from its SPEC text.

    Parameters
    ----------
    text : str
        ``start:stop:step`` (an inclusive range: ``200:350:10`` is 200, 210, …, 350; stop
        is included when it lies on the grid; integers when all three are integers, else
        floats computed in decimal, so ``0.1:0.3:0.1`` is 0.1, 0.2, 0.3), or a list of
        values separated by commas outside brackets and quotes (``200,250,300``,
        ``["hslm_a1"],["hslm_a2"]``), each parsed as TOML like a ``--set`` value
        (:func:`modaltsb.case.parse_value`: a bare word is a string).

    Returns
    -------
    list
        The values, in order.

    Raises
    ------
    CaseError
        An empty SPEC or value, a range with step 0, a step pointing away from stop, a
        non-finite bound, more than :data:`MAX_POINTS` values, a repeated value, or a
        value with a TOML syntax error.
    """
    text = text.strip()
    if not text:
        raise CaseError("empty SPEC: give values a,b,c or a range start:stop:step")
    m = _RANGE.match(text)
    if m and all(_is_number(g.strip()) for g in m.groups()):
        values = _inclusive_range(*(g.strip() for g in m.groups()))
    else:
        items = _split_top_level(text)
        if any(not s.strip() for s in items):
            raise CaseError(f"SPEC {text!r} has an empty value: write values separated by "
                            "single commas, e.g. 200,250,300")
        values = [parse_value(s.strip()) for s in items]
    _check_unique(values, text)
    return values


def _is_number(s: str) -> bool:
    v = parse_value(s)
    return isinstance(v, _NUMBER) and not isinstance(v, bool)


def _inclusive_range(start: str, stop: str, step: str) -> list:
    try:
        a, b, h = Decimal(start), Decimal(stop), Decimal(step)
    except InvalidOperation:                  # TOML numbers that Decimal does not read
        a, b, h = (Decimal(repr(float(parse_value(s)))) for s in (start, stop, step))
    where = f"range {start}:{stop}:{step}"
    if not all(x.is_finite() for x in (a, b, h)):
        raise CaseError(f"{where}: start, stop and step must be finite numbers")
    if h == 0:
        raise CaseError(f"{where}: the step must not be 0")
    if (b - a) * h < 0:
        raise CaseError(f"{where}: the step points away from stop (use a step of the "
                        f"other sign)")
    n = int((b - a) / h) + 1
    if n > MAX_POINTS:
        raise CaseError(f"{where} has {n} values; a sweep holds at most {MAX_POINTS} points")
    ints = all(isinstance(parse_value(s), int) for s in (start, stop, step))
    return [int(a + i * h) if ints else float(a + i * h) for i in range(n)]


def _split_top_level(text: str) -> list[str]:
    """Split at commas outside brackets, braces and quotes."""
    out, depth, quote, cur = [], 0, None, []
    for ch in text:
        if quote:
            quote = None if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append("".join(cur))
            cur = []
            continue
        cur.append(ch)
    out.append("".join(cur))
    return out


def _check_unique(values: list, where: str) -> None:
    seen = Counter(json.dumps(v, sort_keys=True) for v in values)
    dup = [k for k, n in seen.items() if n > 1]
    if dup:
        raise CaseError(f"SPEC {where!r} repeats the value {dup[0]}: each value once")


# --------------------------------------------------------------------------- the spec
def dim_names(keys: list[str]) -> list[str]:
    """The result's dimension name of each swept key.

    Parameters
    ----------
    keys : list of str
        Dotted case keys.

    Returns
    -------
    list of str
        The key's last part (``speed_kmh``), or the whole key with ``.`` → ``__``
        (``track__rayleigh_band_hz``) where two keys share their last part or the last part
        is in :data:`RESERVED`.
    """
    last = [k.split(".")[-1] for k in keys]
    count = Counter(last)
    return [k.replace(".", "__") if count[s] > 1 or s in RESERVED else s
            for k, s in zip(keys, last)]


def _key_meta(key: str) -> tuple[str | None, str]:
    parts = key.split(".")
    if len(parts) == 2:
        meta = schema().get(parts[0], {}).get(parts[1])
        if meta is not None:
            unit = meta["unit"]
            return (None if unit in ("-", "") else unit), meta["doc"]
    return None, key


def make_spec(case: Case, params: Mapping[str, Any]) -> SweepSpec:
    """The sweep's specification from ``{key: values or SPEC text}``.

    Parameters
    ----------
    case : Case
        The base case; each key is tried on it with its first value, so that an unknown
        key is refused before any work (a bad value is left to its point, which fails).
    params : mapping
        Dotted case key → a sequence of values, or a SPEC string (:func:`parse_spec`); the
        first key is the outermost dimension.

    Returns
    -------
    SweepSpec
        The specification.

    Raises
    ------
    CaseError
        No keys, an empty or repeated list of values, more than :data:`MAX_POINTS` points;
        CaseKeyError for an unknown key (with the nearest key suggested).
    """
    if not params:
        raise CaseError("a sweep needs at least one swept key, e.g. "
                        "--param analysis.speed_kmh=200:350:10")
    keys = list(params)
    dims = dim_names(keys)
    out = []
    for key, dim in zip(keys, dims):
        raw = params[key]
        values = parse_spec(raw) if isinstance(raw, str) else list(raw)
        if not values:
            raise CaseError(f"swept key {key!r} has no values")
        _check_unique(values, f"{key}={values}")
        try:
            case.replace({key: values[0]})
        except CaseKeyError:
            raise
        except CaseError:
            pass                            # a bad value: its point fails and says why
        unit, doc = _key_meta(key)
        out.append(Parameter(key, tuple(values), dim, unit, doc))
    spec = SweepSpec(tuple(out))
    if spec.size > MAX_POINTS:
        raise CaseError(f"the sweep has {spec.size} points ({' x '.join(map(str, spec.shape))}); "
                        f"at most {MAX_POINTS} are allowed")
    return spec
