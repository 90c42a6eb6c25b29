"""The track–bridge structure against closed forms and invariants (property tests too)."""

import math

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from modaltsb.case import load_case
from modaltsb.modes import modes
from modaltsb.reduction.synthesis import build_structure
from modaltsb.structure.builder import build_span, rail_nodes

from conftest import SMALL


def _ss_frequency(n, L, EI, m):
    """Simply supported Euler–Bernoulli beam: f_n = (n²π / 2L²) √(EI/m)."""
    return n**2 * math.pi / (2 * L**2) * math.sqrt(EI / m)


def test_girder_alone_on_rigid_supports_matches_closed_form_and_S1():
    case = load_case(overrides={"track.kind": "none", "bridge.supports": "rigid",
                                "bridge.n_spans": 1, "bridge.girder_elements": 16})
    b = case.bridge
    ds = modes(case, n_modes=12)
    f = ds.frequency.values
    vertical = f[ds.label.values == "girder vertical"]
    EI, m = b.girder_E * b.girder_I_vertical, b.girder_mass
    f1, f2 = _ss_frequency(1, b.span_length, EI, m), _ss_frequency(2, b.span_length, EI, m)
    assert vertical[0] == pytest.approx(f1, rel=1e-5)     # mesh error of 16 elements
    assert vertical[1] == pytest.approx(f2, rel=1e-4)
    # S1 (PARAMETERS.md) tabulates 5.72 and 22.88 Hz for this girder
    assert f1 == pytest.approx(5.72, abs=0.01) and f2 == pytest.approx(22.88, abs=0.02)
    lateral = f[ds.label.values == "girder lateral"]
    assert lateral[0] == pytest.approx(_ss_frequency(1, b.span_length,
                                                     b.girder_E * b.girder_I_lateral, m),
                                       rel=1e-5)
    torsion = f[ds.label.values == "girder torsion"]
    ft = 1 / (2 * b.span_length) * math.sqrt(b.girder_G * b.girder_torsion_constant
                                             / b.girder_polar_inertia)
    assert torsion[0] == pytest.approx(ft, rel=2e-3)


def test_track_adds_its_mass_to_the_girder_on_rigid_supports():
    """The CA mortar is stiff: below ~20 Hz the track moves with the girder, so the first
    vertical frequency is the closed form with the rails' and slab's mass added."""
    case = load_case(overrides={"bridge.supports": "rigid", "bridge.n_spans": 1,
                                "approach.length_before": 0.0, "approach.length_after": 0.0})
    t, b = case.track, case.bridge
    ds = modes(case, n_modes=4)
    m = b.girder_mass + t.slab_mass + 2 * t.rail_mass
    f1 = _ss_frequency(1, b.span_length, b.girder_E * b.girder_I_vertical, m)
    first = ds.frequency.values[ds.label.values == "girder vertical"][0]
    assert first == pytest.approx(f1, rel=5e-3)


def test_elastic_bearings_lower_the_first_vertical_mode():
    """Bearings in series with the girder: Dunkerley's lower bound 1/f² ≤ 1/f_b² + 1/f_g²
    (f_b: the span bouncing rigidly on its four bearings) and the rigid-support value above."""
    case = load_case(overrides={"bridge.n_spans": 1, "approach.length_before": 0.0,
                                "approach.length_after": 0.0})
    t, b = case.track, case.bridge
    m = b.girder_mass + t.slab_mass + 2 * t.rail_mass
    f_g = _ss_frequency(1, b.span_length, b.girder_E * b.girder_I_vertical, m)
    f_b = math.sqrt(4 * b.bearing_stiffness_z / (m * b.span_length)) / (2 * math.pi)
    dunkerley = 1 / math.sqrt(1 / f_g**2 + 1 / f_b**2)
    ds = modes(case, n_modes=4)
    first = ds.frequency.values[ds.label.values == "girder vertical"][0]
    assert dunkerley < first < f_g


def test_rail_nodes_symmetric_with_whole_fasteners():
    nodes, fasteners = rail_nodes(32.5, 0.625)
    assert len(fasteners) == 52
    assert np.allclose(np.diff(fasteners), 0.625)
    assert np.allclose(nodes, nodes[-1] - nodes[::-1])


@settings(deadline=None, max_examples=8, suppress_health_check=[HealthCheck.too_slow])
@given(span=st.floats(4.0, 12.0), spacing=st.floats(0.8, 2.0), k_f=st.floats(1e7, 1e8),
       k_cam=st.floats(1e8, 5e9), kind=st.sampled_from(["slab", "none"]))
def test_free_span_component_properties(span, spacing, k_f, k_cam, kind):
    """A span component alone is a free body: K symmetric PSD with exactly five rigid
    modes (y, z, roll, pitch, yaw; no longitudinal DOF); M symmetric, positive definite
    except at the massless bearing seats."""
    case = load_case(overrides={**SMALL, "bridge.span_length": span,
                                "track.fastener_spacing": spacing,
                                "track.fastener_stiffness_z": k_f,
                                "track.cam_stiffness_z": k_cam, "track.kind": kind})
    comp = build_span(case)
    K, M = comp.K.toarray(), comp.M.toarray()
    assert np.allclose(K, K.T, rtol=0, atol=1e-12 * abs(K).max())
    assert np.allclose(M, M.T, rtol=0, atol=1e-12 * abs(M).max())
    seat = np.array([lab.startswith("support") for lab in comp.labels])
    assert np.linalg.eigvalsh(M[np.ix_(~seat, ~seat)]).min() > 0
    assert np.allclose(M[seat], 0.0)
    # scale rotations and translations alike before counting zero eigenvalues
    ev = sla.eigh(K, M + np.diag(seat.astype(float) * abs(M).max()), eigvals_only=True)
    assert ev.min() > -1e-8 * ev.max()
    assert np.sum(ev < 1e-9 * ev.max()) == 5


@settings(deadline=None, max_examples=6, suppress_health_check=[HealthCheck.too_slow])
@given(cutoff=st.floats(20.0, 400.0), enrichment=st.sampled_from(["none", "rail_static"]),
       pier=st.one_of(st.just(0.0), st.floats(1.0, 15.0)),
       supports=st.sampled_from(["elastic", "rigid"]))
def test_assembled_and_reduced_matrices_symmetric_definite(cutoff, enrichment, pier,
                                                           supports):
    case = load_case(overrides={**SMALL, "reduction.cutoff_hz": cutoff,
                                "reduction.enrichment": enrichment,
                                "bridge.pier_height": pier, "bridge.supports": supports})
    for method in ("craig_bampton", "none"):
        S = build_structure(case.replace({"reduction.method": method}))
        K, M = S.K.toarray(), S.M.toarray()
        assert np.allclose(K, K.T, rtol=0, atol=1e-11 * abs(K).max())
        assert np.allclose(M, M.T, rtol=0, atol=1e-11 * abs(M).max())
        assert np.linalg.eigvalsh(M).min() > 0          # grounded structure, no massless DOF
        assert sla.eigh(K, M, eigvals_only=True)[0] > 0  # no rigid-body mode left


def test_pier_tops_and_supports_are_placed(small_case):
    S = build_structure(small_case)
    kinds = [p.placement.kind for p in S.parts]
    assert kinds.count("span") == 2 and kinds.count("pier") == 1
    assert kinds.count("approach") == 2
    assert any(n.startswith("support1.") for n in S.interface)
    assert not any(n.startswith("support0.") or n.startswith("support2.") for n in S.interface)
    B = S.node_vector("pier", 1)
    assert B.shape == (6, S.n_dofs)
    with pytest.raises(ValueError, match="no pier number 5"):
        S.node_vector("pier", 5)
    with pytest.raises(ValueError, match="no component carries member 'rail_left'"):
        S.point_vectors("rail_left", [1000.0])
