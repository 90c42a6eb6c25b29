"""Reduction cache keys: a changed structure never reuses a stale entry (modaltsb.cache).

:func:`~modaltsb.reduction.synthesis.build_structure` looks reduced components up by
(component key, ``[reduction]`` table), :func:`~modaltsb.solvers.deterministic.setup` the
system modes by the structural tables; :class:`~modaltsb.cache.DiskCache` stores both under
the SHA-256 of the key's ``repr``.  A key that forgot a field the component depends on would
silently hand the old structure to a new case.  The properties checked here, for every
structural key (``track.*``, ``bridge.*``, ``approach.*``, ``reduction.*``, enumerated from
the case dataclasses, so a key added later is covered too):

* one key changed (every key in turn): a component that build_structure takes from a cache
  holding the base's entries is identical to the one the new case builds (matrices to
  round-off, DOFs, interfaces, member geometry) under the same reduction table — a changed
  component or table is a miss, reduced anew;
* 1–3 keys changed at once (hypothesis): a structure built with a warm cache — an
  in-memory dict or a DiskCache shared by every structure built so far — has the dynamics
  of the structure built from scratch;
* an unchanged structure, or a change outside the structure (placements only, analysis,
  train), reuses every entry (a hit: nothing is reduced again);
* setup(): the system modes follow every structural change and are reused otherwise.

Member.origin (the absolute height of a member) is not compared: nothing reads it (the
approach key leaves out bridge.girder_top, which only moves the approach's origins).
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
import typing
from contextlib import contextmanager
from unittest import mock

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from modaltsb.cache import DiskCache
from modaltsb.case import Approach, Bridge, Reduction, Track, load_case
from modaltsb.errors import CaseError
from modaltsb.reduction import synthesis
from modaltsb.reduction.synthesis import build_structure, component_reduction
from modaltsb.solvers import deterministic
from modaltsb.solvers.deterministic import setup

from cases import ONE_SPAN

#: Two 5 m spans on one pier, 2.5 m approach segments and fasteners: every component kind
#: (span, approach, pier) in a fraction of a second; Craig–Bampton, so that the reduction
#: keys (cutoff, modes, enrichment) shape the cached entries.
TINY = {
    "reduction.method": "craig_bampton",
    "bridge.n_spans": 2, "bridge.span_length": 5.0, "bridge.girder_elements": 2,
    "bridge.pier_elements": 1, "bridge.pier_height": 5.0,
    "approach.length_before": 2.5, "approach.length_after": 2.5,
    "approach.segment_length": 2.5, "track.fastener_spacing": 2.5,
}
SECTIONS = {"track": Track, "bridge": Bridge, "approach": Approach, "reduction": Reduction}


def _fields():
    out = []
    for sec, cls in SECTIONS.items():
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            out.append((sec, f.name, hints[f.name], f.metadata))
    return out


FIELDS = _fields()
FIELD_NAMES = [f"{s}.{n}" for s, n, _, _ in FIELDS]
FACTORS = (0.5, 0.8, 1.25, 1.6)


def perturb(case, dotted: str, factor: float = 1.25, index: int = 0):
    """A valid different value of a structural key (``factor``, ``index`` select which)."""
    sec, name = dotted.split(".")
    hint = next(h for s, n, h, _ in FIELDS if s == sec and n == name)
    meta = next(m for s, n, _, m in FIELDS if s == sec and n == name)
    value = getattr(getattr(case, sec), name)
    if hint is bool:
        return not value
    if hint is str:
        others = [c for c in meta["choices"] if c != value
                  and not (dotted == "track.kind" and c == "rigid")]   # no structure
        return others[index % len(others)]
    if hint is list:
        if meta.get("choices"):                            # a set of choices: toggle one
            c = meta["choices"][index % len(meta["choices"])]
            new = [v for v in value if v != c] if c in value else [*value, c]
            return new or [v for v in meta["choices"] if v not in value][:1]
        new = list(value)
        new[index % len(new)] *= factor
        return new
    if hint is int:
        return value + 1 + index % 2
    if value == 0 or math.isinf(value):
        return 0.5 if value == 0 else 300.0
    new = value * factor
    return new if meta.get("le") is None or new <= meta["le"] else value * 0.5


def same_component(a, b) -> bool:
    """Identical in everything the solvers read (Member.origin is read nowhere), the
    matrices to round-off (levels are differences of heights: 1e-16 relative)."""
    if (a.name, a.length, a.labels, a.interface) != (b.name, b.length, b.labels, b.interface):
        return False
    for X, Y in ((a.K, b.K), (a.M, b.M), (a.C, b.C)):
        if X.shape != Y.shape or abs(X - Y).max() > 1e-12 * max(abs(Y).max(), 1e-300):
            return False
    if a.members.keys() != b.members.keys():
        return False
    for name, m in a.members.items():
        n = b.members[name]
        if type(m) is not type(n) or not np.array_equal(m.node_dof, n.node_dof):
            return False
        if hasattr(m, "s") and (not np.array_equal(m.s, n.s) or m.vertical != n.vertical
                                or m.section != n.section):
            return False
        if not hasattr(m, "s") and m.position != n.position:
            return False
    return True


@contextmanager
def count_reductions():
    """Record the component key of every reduce_component call made by build_structure."""
    calls = []
    original = synthesis.reduce_component

    def counting(comp, red):
        calls.append(comp.key)
        return original(comp, red)

    with mock.patch.object(synthesis, "reduce_component", counting):
        yield calls


def assert_same_structure(a, b):
    """Same placements and components, and the same assembled dynamics.  Components equal
    only to round-off may be reduced to different bases of the same subspace (the two rails
    give degenerate fixed-interface modes), so the assembled matrices are compared through
    basis-invariant spectra: the eigenvalues of (K, M) and of (C, M)."""
    assert a.n_dofs == b.n_dofs and a.interface == b.interface
    for pa, pb in zip(a.parts, b.parts, strict=True):
        assert pa.placement == pb.placement
        assert same_component(pa.component, pb.component)
    M = b.M.toarray()
    for attr in ("K", "C"):
        ev_a = sla.eigh(getattr(a, attr).toarray(), a.M.toarray(), eigvals_only=True)
        ev_b = sla.eigh(getattr(b, attr).toarray(), M, eigvals_only=True)
        assert np.allclose(ev_a, ev_b, rtol=1e-8, atol=1e-10 * np.abs(ev_b).max()), attr


@pytest.fixture(scope="module")
def base():
    return load_case(overrides=TINY)


@pytest.fixture(scope="module")
def base_cache(base):
    """The base's layout and a cache holding its reduced components."""
    cache: dict = {}
    with record_layouts() as layouts:
        build_structure(base, cache)
    return layouts[0], cache


@contextmanager
def record_layouts():
    """Record the layout that build_structure builds (the components behind each key)."""
    seen = []
    original = synthesis.build_layout

    def recording(case):
        seen.append(original(case))
        return seen[-1]

    with mock.patch.object(synthesis, "build_layout", recording):
        yield seen


# ------------------------------------------------------------------ every key, one change


@pytest.mark.parametrize("dotted", FIELD_NAMES)
def test_a_cache_hit_is_never_stale(base, base_cache, dotted):
    """Change one structural key and build with a cache holding only the base's reduced
    components: every component taken from the cache (not reduced again) is identical to
    the one the new case builds, under the same reduction table (the system-mode keys
    aside: they shape the second reduction only) — a changed component or table is a
    miss.  Keys that only place components (n_spans, approach lengths) miss
    nothing."""
    base_layout, cache = base_cache
    new = base.replace({dotted: perturb(base, dotted)})
    with record_layouts() as layouts, count_reductions() as calls:
        S = build_structure(new, dict(cache))
    (layout,) = layouts
    for part in S.parts:
        kind = part.placement.kind
        comp = layout.components[kind]
        if comp.key in calls:
            continue                                        # a miss: reduced anew
        old = base_layout.components[kind]                  # a hit: the base's entry
        assert part.reduced.component is old, kind
        assert same_component(comp, old), f"{dotted}: stale {kind} from the cache"
        assert component_reduction(new.reduction) == component_reduction(base.reduction), \
            f"{dotted}: {kind} reduced for another table"
    if dotted in ("bridge.n_spans", "approach.length_before", "approach.length_after"):
        assert calls == [], dotted


_WARM = {}


def warm_caches():
    """A dict and a DiskCache holding the base structure and, as the examples run, every
    structure built since; with the base structure.  Built once per module."""
    if not _WARM:
        base = load_case(overrides=TINY)
        folder = tempfile.TemporaryDirectory(prefix="modaltsb-cache-keys-")
        dict_cache: dict = {}
        disk = DiskCache(folder.name)
        _WARM.update(base=base, folder=folder, dict=dict_cache, disk=disk,
                     structure=build_structure(base, dict_cache))
        build_structure(base, disk)
    return _WARM


@st.composite
def changes(draw):
    names = draw(st.lists(st.sampled_from(FIELD_NAMES), min_size=1, max_size=3, unique=True))
    return [(n, draw(st.sampled_from(FACTORS)), draw(st.integers(0, 4))) for n in names]


@settings(deadline=None, max_examples=12, suppress_health_check=[HealthCheck.too_slow])
@given(change=changes())
def test_warm_caches_give_the_structure_built_from_scratch(change):
    """1–3 structural keys changed at once, against caches holding every structure built so
    far (the base and the earlier examples): the dict and the DiskCache give the structure
    built from scratch, and each component that differs from the base's (or whose reduction
    table changed) was reduced anew, not taken from the base's entry."""
    w = warm_caches()
    base, dict_cache, disk, S_base = w["base"], w["dict"], w["disk"], w["structure"]
    new = base
    for dotted, factor, index in change:
        try:
            new = new.replace({dotted: perturb(new, dotted, factor, index)})
        except CaseError:       # a combination the case refuses (e.g. a static residual
            assume(False)       # on full system damping) is no structure to cache
    fresh = build_structure(new, {})
    base_parts = {p.placement.kind: p for p in S_base.parts}
    for cache in (dict_cache, disk):
        with count_reductions() as calls:
            warm = build_structure(new, cache)
        assert_same_structure(warm, fresh)
        for part in warm.parts:
            old = base_parts.get(part.placement.kind)
            if old is not None and (not same_component(part.component, old.component)
                                    or component_reduction(new.reduction)
                                    != component_reduction(base.reduction)):
                assert part.reduced is not old.reduced
        # only kinds whose cache key is new were reduced, each once
        assert len(calls) == len(set(calls)) <= len(warm.layout.components)


def test_unchanged_placement_and_non_structural_changes_hit(base, tmp_path):
    """The same structure again, more spans, longer approaches, another train, speed or
    spectrum: every component is reused from the dict (the very objects) and from the
    DiskCache (nothing reduced, no entry written)."""
    cache: dict = {}
    disk = DiskCache(tmp_path)
    S = build_structure(base, cache)
    build_structure(base, disk)
    n, files = len(cache), sorted(p.name for p in tmp_path.iterdir())
    with count_reductions() as calls:
        again = build_structure(base, cache)
        for over in ({}, {"bridge.n_spans": 3}, {"approach.length_before": 7.5},
                     {"analysis.speed_kmh": 250.0, "train.cars": ["motor"]},
                     {"irregularity.spectrum": "german_high"}):
            build_structure(base.replace(over), cache)
            build_structure(base.replace(over), disk)
    assert calls == [] and len(cache) == n
    assert sorted(p.name for p in tmp_path.iterdir()) == files
    for p, q in zip(again.parts, S.parts):
        assert p.reduced is q.reduced


@pytest.mark.parametrize("over", [{"reduction.system_modes": "truncated"},
                                  {"reduction.system_cutoff_hz": 150.0},
                                  {"reduction.system_damping": "diagonal"}])
def test_system_mode_keys_reuse_the_components(base, over):
    """The system-mode keys shape the second reduction only: the components of a case
    that differs in them alone are the very objects of the base's (nothing reduced)."""
    cache: dict = {}
    S = build_structure(base, cache)
    with count_reductions() as calls:
        T = build_structure(base.replace(over), cache)
    assert calls == []
    for p, q in zip(T.parts, S.parts):
        assert p.reduced is q.reduced
    assert component_reduction(base.replace(over).reduction) == \
        component_reduction(base.reduction)


# ------------------------------------------------------------------ system modes (setup)

SYSTEM = {**ONE_SPAN, "analysis.duration": 0.02, "track.fastener_spacing": 2.5,
          "reduction.method": "craig_bampton",
          "reduction.system_modes": "truncated", "reduction.system_cutoff_hz": 300.0}


def dense(X):
    return X.toarray() if sp.issparse(X) else np.asarray(X)


@pytest.fixture(scope="module")
def system_base():
    case = load_case(overrides=SYSTEM)
    cache: dict = {}
    return case, cache, setup(case, cache).model.modal


@pytest.mark.parametrize("over", [
    {"track.slab_damping_ratio": 0.02},          # C only
    {"bridge.bearing_stiffness_z": 2.0e9},       # the span's K
    {"approach.segment_length": 5.0},            # the approach and the placements
    {"reduction.system_cutoff_hz": 200.0},       # the modes kept, not the components
    {"reduction.system_damping": "diagonal"},    # the modal damping only
])
def test_system_modes_follow_every_structural_change(system_base, over):
    """setup() with the cache that holds the base's system modes: a structural change
    gives the system modes computed from scratch (not the base's), the base again its
    own, and a non-structural change (speed) the base's very object."""
    case, cache, base_modal = system_base
    new = case.replace(over)
    warm = setup(new, cache).model.modal
    fresh = setup(new, None).model.modal
    assert warm is not base_modal
    np.testing.assert_allclose(warm.omega2, fresh.omega2, rtol=1e-10)
    for attr in ("M", "C", "K"):
        X, Y = dense(getattr(warm, attr)), dense(getattr(fresh, attr))
        np.testing.assert_allclose(X, Y, rtol=1e-9, atol=1e-9 * np.abs(Y).max())
    differs = (warm.omega2.shape != base_modal.omega2.shape
               or not np.allclose(warm.omega2, base_modal.omega2, rtol=1e-12)
               or not np.allclose(dense(warm.C), dense(base_modal.C), rtol=1e-12))
    assert differs, "the change should reach the system modes"
    with mock.patch.object(deterministic, "system_modes",
                           side_effect=AssertionError("recomputed")):
        assert setup(case, cache).model.modal is base_modal
        assert setup(case.replace({"analysis.speed_kmh": 180.0}), cache).model.modal \
            is base_modal
