"""Craig–Bampton: the 4-DOF chain, and its properties on the real track–bridge components."""

import math

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from modaltsb.reduction.craig_bampton import reduce_component, split_dofs
from modaltsb.reduction.synthesis import build_structure
from modaltsb.structure.assembly import Component
from modaltsb.structure.builder import build_approach, build_pier, build_span


def _chain():
    K = np.array([[2, -1, 0, 0], [-1, 2, -1, 0], [0, -1, 2, -1], [0, 0, -1, 1]], float)
    M = np.diag([2.0, 2, 2, 1])
    return Component("chain", 0.0, sp.csr_matrix(K), sp.csr_matrix(M), sp.csr_matrix((4, 4)),
                     ("a", "b", "c", "d"), {}, {"d": 3}, ("chain",))


def _red(case, **kw):
    return case.reduction.__class__(**{**case.reduction.__dict__, **kw})


def test_four_dof_chain(small_case):
    chain = _chain()
    full = sla.eigh(chain.K.toarray(), chain.M.toarray(), eigvals_only=True)
    # MODEL.md §11 quotes 0.076120, 0.617317, 1.382683, 1.923880 (6 digits)
    assert np.allclose(full, [0.076120, 0.617317, 1.382683, 1.923880], atol=1e-6)
    every = reduce_component(chain, _red(small_case, cutoff_hz=math.inf, n_modes=0,
                                         enrichment="none"))
    lam = sla.eigh(every.K, every.M, eigvals_only=True)
    assert np.allclose(lam, full, rtol=1e-13)
    # Guyan alone (no internal mode): the static shape (1/4, 1/2, 3/4, 1) gives
    # λ = (4 springs × (1/4)²) / (2 (1/16 + 1/4 + 9/16) + 1) = (1/4)/(11/4) = 1/11
    guyan = reduce_component(chain, _red(small_case, cutoff_hz=1e-9, n_modes=0,
                                         enrichment="none"))
    assert guyan.n_modes == 0
    assert sla.eigh(guyan.K, guyan.M, eigvals_only=True)[0] == pytest.approx(1 / 11, rel=1e-13)
    # one mode: between the two
    one = reduce_component(chain, _red(small_case, cutoff_hz=math.inf, n_modes=1,
                                       enrichment="none"))
    lam1 = sla.eigh(one.K, one.M, eigvals_only=True)[0]
    assert full[0] < lam1 < 1 / 11


@pytest.fixture
def plain(small_case):
    return small_case.replace({"reduction.enrichment": "none"})


@pytest.mark.parametrize("builder", [build_span, build_approach, build_pier])
def test_all_modes_reproduce_component_and_modal_blocks(plain, builder):
    comp = builder(plain)
    rc = reduce_component(comp, _red(plain, cutoff_hz=math.inf, n_modes=0))
    i, b, _ = split_dofs(comp)
    assert rc.n_modes == len(i)
    # modal K block = Λ (diagonal), modal M block = I
    m = rc.n_internal
    lam = (2 * np.pi * rc.mode_frequency) ** 2
    assert np.allclose(rc.M[:m, :m], np.eye(m), atol=1e-10)
    assert np.allclose(rc.K[:m, :m], np.diag(lam), atol=1e-9 * lam.max())
    # the same eigenvalues as the component with its interface free; the massless bearing
    # seats of a span are held (grounding an interface DOF deletes the same row and column
    # of both the physical and the CB matrices, since CB keeps interface DOFs as they are)
    seat = [n for n in rc.interface if n.startswith("support")]
    keep_f = np.setdiff1d(np.arange(comp.n_dofs), [comp.interface[n] for n in seat])
    keep_r = np.setdiff1d(np.arange(rc.n_reduced), [m + rc.interface.index(n) for n in seat])
    Kf, Mf = comp.K.toarray()[np.ix_(keep_f, keep_f)], comp.M.toarray()[np.ix_(keep_f, keep_f)]
    ref = sla.eigh(Kf, Mf, eigvals_only=True)
    red = sla.eigh(rc.K[np.ix_(keep_r, keep_r)], rc.M[np.ix_(keep_r, keep_r)],
                   eigvals_only=True)
    scale = np.abs(ref).max()
    assert np.allclose(red, ref, rtol=1e-8, atol=1e-10 * scale)


def test_all_modes_reproduce_assembled_structure(plain):
    every = plain.replace({"reduction.cutoff_hz": math.inf})
    S = build_structure(every)
    F = build_structure(every.replace({"reduction.method": "none"}))
    assert S.n_dofs == F.n_dofs == S.n_dofs_full
    ref = sla.eigh(F.K.toarray(), F.M.toarray(), eigvals_only=True)[:40]
    red = sla.eigh(S.K.toarray(), S.M.toarray(), eigvals_only=True)[:40]
    assert np.allclose(red, ref, rtol=1e-9)
    # static response to rail loads read at points on every member
    x = np.array([-3.1, 2.2, 10.0, 13.7, 22.0])
    for member in ("rail_left", "rail_right", "slab"):
        for F_, S_ in [(F, S)]:
            Bf = F_.point_vectors(member, x).toarray()
            Bs = S_.point_vectors(member, x).toarray()
            load = np.zeros(Bf.shape[0]); load[2::6] = -1e5; load[1::6] = 2e4
            uf = Bf @ spla.spsolve(F_.K.tocsc(), Bf.T @ load)
            us = Bs @ spla.spsolve(S_.K.tocsc(), Bs.T @ load)
            assert np.allclose(us, uf, rtol=1e-9, atol=1e-12 * abs(uf).max())
    xg = np.array([2.0, 15.0])
    Bf, Bs = F.point_vectors("girder", xg).toarray(), S.point_vectors("girder", xg).toarray()
    assert np.allclose(Bs @ np.linalg.pinv(S.K.toarray()) @ Bs.T,
                       Bf @ np.linalg.pinv(F.K.toarray()) @ Bf.T, rtol=1e-8)


def test_reduced_eigenvalues_are_upper_bounds_falling_with_mode_count(plain):
    F = build_structure(plain.replace({"reduction.method": "none"}))
    ref = sla.eigh(F.K.toarray(), F.M.toarray(), eigvals_only=True)[:12]
    previous = None
    for n in (2, 5, 10, 20, 40):
        S = build_structure(plain.replace({"reduction.cutoff_hz": math.inf,
                                           "reduction.n_modes": n}))
        lam = sla.eigh(S.K.toarray(), S.M.toarray(), eigvals_only=True)[:12]
        assert np.all(lam >= ref * (1 - 1e-10))
        if previous is not None:
            assert np.all(lam <= previous * (1 + 1e-10))
            assert np.any(lam < previous * (1 - 1e-6))
        previous = lam


def test_static_enrichment_makes_nodal_rail_statics_exact(small_case):
    """With few modes plus the rail_static enrichment, nodal rail loads are exact statics."""
    S = build_structure(small_case.replace({"reduction.cutoff_hz": 50.0}))
    F = build_structure(small_case.replace({"reduction.method": "none"}))
    P = build_structure(small_case.replace({"reduction.cutoff_hz": 50.0,
                                            "reduction.enrichment": "none"}))
    x = np.array([0.625, 3.125, 14.375, 21.875])      # rail nodes (fasteners) inside spans
    err = {}
    for name, T in (("enriched", S), ("plain", P)):
        Bf = F.point_vectors("rail_left", x).toarray()[2::6]
        Bs = T.point_vectors("rail_left", x).toarray()[2::6]
        uf = Bf @ spla.spsolve(F.K.tocsc(), Bf.T @ np.full(len(x), -1e5))
        us = Bs @ spla.spsolve(T.K.tocsc(), Bs.T @ np.full(len(x), -1e5))
        err[name] = np.abs(us - uf).max() / np.abs(uf).max()
    assert err["enriched"] < 1e-8
    assert err["plain"] > 1e-2     # the truncated modes alone lose the rail's local bowl


def test_identical_components_are_reduced_once(small_case):
    cache = {}
    S = build_structure(small_case, cache)
    spans = [p.reduced for p in S.parts if p.placement.kind == "span"]
    assert len(spans) == 2 and spans[0] is spans[1]
    assert len(cache) == len(S.layout.components)
    S2 = build_structure(small_case.replace({"bridge.n_spans": 3}), cache)
    assert next(p.reduced for p in S2.parts if p.placement.kind == "span") is spans[0]
