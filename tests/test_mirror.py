"""The mirror split (modaltsb.solvers.mirror): exact half-size solves of a model that is
symmetric about the track centreline, checked against the whole model."""

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp

import modaltsb.solvers.deterministic as det
from modaltsb.case import load_case
from modaltsb.reduction.synthesis import build_structure
from modaltsb.solvers.coupled import integrate
from modaltsb.solvers.factor import factorize
from modaltsb.solvers.mirror import model_mirror, structure_mirror
from modaltsb.solvers.pem import _parity_blocks, _pseudo_irregularity, pseudo_moments
from modaltsb.solvers.random_common import random_setup
from modaltsb.solvers.system import Excitation

from cases import ONE_SPAN
from conftest import SMALL

#: One span unreduced, 0.3 s: the coupled runs of this file.
CASE = {**ONE_SPAN, "reduction.method": "none", "analysis.duration": 0.3}
#: Few wavenumbers on a log grid: every component, seconds per PEM run.
PEM = {**CASE, "irregularity.n_wavenumbers": 12, "irregularity.grid": "log_wavelength"}


@pytest.fixture(scope="module")
def small_fe():
    """Two spans on one pier with approaches, unreduced: every member kind."""
    return build_structure(load_case(overrides={**SMALL, "reduction.method": "none"}))


def _unsplit(monkeypatch):
    monkeypatch.setattr(det, "model_mirror", lambda *a, **k: None)


def test_structure_mirror_is_an_involution_that_leaves_the_matrices_invariant(small_fe):
    """R² = I, R K R = K (and M, C), the two bases orthonormal, complementary and
    uncoupled by S; a reduced structure has no DOF-by-DOF mirror."""
    m = structure_mirror(small_fe)
    n = small_fe.n_dofs
    assert np.array_equal(m.index[m.index], np.arange(n))
    assert np.all(m.sign[m.index] == m.sign)
    R = m.matrix()
    for A in (small_fe.K, small_fe.M, small_fe.C):
        assert abs(R @ A @ R - A).max() <= 1e-12 * abs(A).max()
    Pp, Pm = m.basis(1), m.basis(-1)
    assert Pp.shape[1] + Pm.shape[1] == n
    P = sp.hstack([Pp, Pm]).toarray()
    assert np.allclose(P.T @ P, np.eye(n), rtol=0, atol=1e-14)
    assert np.allclose(R @ Pp.toarray(), Pp.toarray(), rtol=0, atol=1e-15)
    assert np.allclose(R @ Pm.toarray(), -Pm.toarray(), rtol=0, atol=1e-15)
    S = small_fe.M + 1e-4 * small_fe.C + 1e-7 * small_fe.K
    assert abs(Pp.T @ S @ Pm).max() <= 1e-12 * abs(S).max()
    cb = build_structure(load_case(overrides=SMALL))             # Craig–Bampton
    assert structure_mirror(cb) is None


def test_the_half_bases_solve_their_parity_exactly_and_drop_the_other(small_fe):
    """P_p S_p⁻¹ P_pᵀ b = S⁻¹ b for b of parity p (S_p = P_pᵀ S P_p; real and complex,
    many columns); the two halves together give S⁻¹ b for any b."""
    m = structure_mirror(small_fe)
    S = small_fe.M + 1e-4 * small_fe.C + 1e-7 * small_fe.K
    full = factorize(S)
    P = {p: m.basis(p) for p in (1, -1)}
    halves = {p: factorize((P[p].T @ S @ P[p]).tocsr()) for p in (1, -1)}
    assert halves[1].n + halves[-1].n == small_fe.n_dofs

    def solve(p, b):
        return P[p] @ halves[p].solve(P[p].T @ b)

    rng = np.random.default_rng(3)
    b = rng.standard_normal((small_fe.n_dofs, 5)) + 1j * rng.standard_normal((small_fe.n_dofs, 5))
    x = full.solve(b)
    scale = np.abs(x).max()
    for p in (1, -1):
        bp = 0.5 * (b + p * m.apply(b))                           # the parity-p part of b
        assert np.abs(solve(p, bp) - full.solve(bp)).max() <= 1e-12 * scale
        assert np.abs(solve(p, b - bp)).max() <= 1e-12 * scale
    assert np.abs(solve(1, b) + solve(-1, b) - x).max() <= 1e-12 * scale


def test_the_half_model_is_the_whole_one_on_the_half_basis():
    """Mirror.half: its matrices are P_pᵀ A P_p, its contact rows (at several instants)
    and DOF rows are those of the whole model times P_p, and it is formed once per
    parity."""
    rs = det.setup(load_case(overrides=CASE))
    model, mirror = rs.model, rs.model.mirror
    X = model.x0[None, :] + model.speed * np.array([0.0, 0.11, 0.27])[:, None]
    keys = np.flatnonzero(np.isfinite(model.reader.key_x))[::7]
    for p in (1, -1):
        P = mirror.bases[p]
        half = mirror.half(model, p)
        assert mirror.half(model, p) is half and half.mirror is None
        assert half.n_s == P.shape[1]
        for name in ("M_s", "C_s", "K_s"):
            A = getattr(model, name)
            assert abs(getattr(half, name) - P.T @ A @ P).max() <= 1e-15 * abs(A).max()
        for whole, on_half in zip(model.reader.at_many(X), half.reader.at_many(X)):
            ref = (whole.Bh @ P).toarray()
            assert np.abs(on_half.Bh.toarray() - ref).max() <= 1e-15 * np.abs(ref).max()
        R = model.reader.dof_matrix(keys)
        assert abs(half.reader.dof_matrix(keys) - P.T @ R).max() <= 1e-15


def test_the_split_deterministic_run_equals_the_whole_one(monkeypatch):
    """The train's weight on perfect track, one span unreduced: every standard response of
    the split run equals the unsplit run; the antisymmetric ones are exactly zero there
    (round-off in the whole run)."""
    case = load_case(overrides=CASE)
    assert det.setup(case).model.mirror is not None
    split = det.run_deterministic(case)
    _unsplit(monkeypatch)
    whole = det.run_deterministic(case)
    for name in ("girder_disp_z", "girder_acc_z", "rail_disp_z", "rail_disp_y", "slab_disp_z",
                 "wheel_force_z", "wheel_force_y", "carbody_acc_z", "derailment_coefficient",
                 "offload_factor"):
        ref = whole[name].values
        assert np.abs(split[name].values - ref).max() <= 1e-10 * np.abs(ref).max(), name
    for name, sym in (("girder_disp_y", "girder_disp_z"), ("girder_acc_y", "girder_acc_z"),
                      ("carbody_acc_y", "carbody_acc_z")):
        scale = np.abs(whole[sym].values).max()
        assert np.abs(split[name].values).max() <= 1e-15 * scale
        assert np.abs(whole[name].values).max() <= 1e-9 * scale


def test_the_split_pem_equals_the_whole_one(monkeypatch):
    """PEM, four components in blocks of at most 7 columns: blocks keep one parity
    (vertical and gauge +1, alignment and cross level −1, the mean's block +1) and have
    equal sizes, and σ², σ̇², the cross
    sums and the mean of every standard response equal the unsplit run's."""
    rsr = random_setup(load_case(overrides=PEM))
    blocks, parities = _parity_blocks(rsr, np.array([(c, k) for c in range(4)
                                                    for k in range(12)]), 7)
    assert parities[0] == 1 and sorted(set(parities)) == [-1, 1]
    # 24 columns of each parity in the fewest blocks of at most 7, of equal sizes: 4 × 6
    assert [len(b) for b in blocks] == [6] * 8
    expected = {0: 1, 1: -1, 2: -1, 3: 1}              # COMPONENTS: z_v, y_a, Δh, y_g
    for block, p in zip(blocks, parities):
        assert all(expected[c] == p for c in block[:, 0])
    split = pseudo_moments(rsr, block_columns=7)
    _unsplit(monkeypatch)
    rsr0 = random_setup(load_case(overrides=PEM))
    assert rsr0.run.model.mirror is None
    whole = pseudo_moments(rsr0, block_columns=7)
    for name, ref in whole.var.items():
        assert np.abs(split.var[name] - ref).max() <= 1e-10 * np.abs(ref).max(), name
        d = whole.var_dot[name]
        assert np.abs(split.var_dot[name] - d).max() <= 1e-10 * np.abs(d).max(), name
        c = whole.cross[name]
        assert np.abs(split.cross[name] - c).max() <= 1e-10 * np.abs(c).max(), name
    for name in ("girder_disp_z", "wheel_force_z", "wheel_force_y", "carbody_acc_z"):
        ref = whole.mean[name]
        assert np.abs(split.mean[name] - ref).max() <= 1e-10 * np.abs(ref).max(), name


def test_the_split_monte_carlo_equals_the_whole_one(monkeypatch):
    """Monte Carlo, four components, 6 samples in blocks of 4 columns: each sample's
    symmetric part (vertical, gauge, with the mean) and antisymmetric part (alignment, cross
    level) run in lockstep on the two halves, and Σ f, Σ f², every sample's max |y| and the
    mean of each standard response (the ratios Q/P and ΔP/P per sample included) equal
    the samples run on the whole structure.  The lateral means are 0 by symmetry
    (round-off in both runs) and are left out."""
    import modaltsb.solvers.montecarlo as mc

    case = load_case(overrides={**PEM, "analysis.method": "monte_carlo",
                                "analysis.n_samples": 6, "analysis.workers": 1})
    rsr = random_setup(case)
    assert mc._split(rsr) == ([0, 3], [1, 2])          # COMPONENTS: z_v, y_a, Δh, y_g
    together = []
    real = mc.integrate_together
    widths = []
    monkeypatch.setattr(mc, "integrate_together",
                        lambda parts, *a, **k: together.append(len(parts)) or
                        widths.append([e.n_col for _, e, _ in parts]) or
                        real(parts, *a, **k))
    split = mc.sample_moments(rsr, 6, block_columns=4)
    assert together == [2, 2]                           # two blocks, each on both halves
    whole = mc.sample_moments(rsr, 6, block_columns=4, split=False)
    assert together == [2, 2]
    assert set(split.s1) == set(whole.s1) >= {"derailment_coefficient", "offload_factor"}
    for kind in ("s1", "s2", "sample_max"):
        for name, ref in getattr(whole, kind).items():
            got = getattr(split, kind)[name]
            assert np.abs(got - ref).max() <= 1e-10 * np.abs(ref).max(), (kind, name)
    for name, ref in whole.mean.items():
        if name not in ("girder_disp_y", "girder_acc_y", "carbody_acc_y"):
            assert np.abs(split.mean[name] - ref).max() <= 1e-10 * np.abs(ref).max(), name
    # one parity only: vertical alone runs on the symmetric half alone; alignment alone
    # runs its samples on the antisymmetric half beside the mean on the symmetric one
    for comps, names, n_parts in ((["vertical"], ("girder_disp_z", "wheel_force_z"), 0),
                                  (["alignment"], ("girder_disp_y", "wheel_force_y"), 2)):
        rsr = random_setup(case.replace({"irregularity.components": comps}))
        together.clear()
        widths.clear()
        split = mc.sample_moments(rsr, 3, block_columns=4)
        assert together == ([n_parts] if n_parts else [])
        # alignment alone: the symmetric half carries the mean only, the other the samples
        assert widths == ([[1, 3]] if n_parts else [])
        whole = mc.sample_moments(rsr, 3, block_columns=4, split=False)
        for name in names:
            ref = whole.s2[name]
            assert np.abs(split.s2[name] - ref).max() <= 1e-10 * np.abs(ref).max(), name


def test_an_unsymmetric_model_gets_no_mirror():
    """One rail DOF stiffer, one car with an unsymmetric roll–bounce term, or inputs not
    in left/right pairs: model_mirror refuses, and the run is solved whole."""
    rs = det.setup(load_case(overrides=CASE))
    model, S = rs.model, rs.structure
    labels = [lab for b, _ in rs.vehicles for lab in b.labels]
    args = (labels, rs.input_vehicle, rs.input_axle, rs.input_side, rs.input_dir, S)
    assert model_mirror(model, *args) is not None
    m = structure_mirror(S)
    j = next(i for i in range(S.n_dofs) if m.index[i] != i)    # a DOF of one rail
    bump = sp.csr_matrix(([1e-6 * abs(S.K).max()], ([j], [j])), shape=S.K.shape)
    assert model_mirror(dataclasses.replace(model, K_s=model.K_s + bump), *args) is None
    K_v = model.K_v.copy()
    z, roll = labels.index("body.z"), labels.index("body.roll")
    K_v[z, roll] = K_v[roll, z] = 1e-3 * abs(K_v).max()
    assert model_mirror(dataclasses.replace(model, K_v=K_v), *args) is None
    sides = np.full_like(rs.input_side, "left")
    assert model_mirror(model, labels, rs.input_vehicle, rs.input_axle, sides,
                        rs.input_dir, S) is None


def test_a_wrong_parity_claim_is_refused_before_any_step():
    """Alignment columns claimed symmetric, or a gravity column claimed antisymmetric:
    a clear ValueError before the time loop (the record callback is never called)."""
    rsr = random_setup(load_case(overrides=PEM))
    run = rsr.run
    block = np.array([(1, k) for k in range(3)])                # alignment: parity −1
    seen = []
    bad = Excitation(np.zeros(6), _pseudo_irregularity(rsr, block, False), 1)
    with pytest.raises(ValueError, match=r"parity = \+1.*parity -1"):
        integrate(run.model, bad, run.dt, 5, run.scheme, seen.append)
    weight = Excitation(np.ones(1), None, -1)
    with pytest.raises(ValueError, match="gravity column"):
        integrate(run.model, weight, run.dt, 5, run.scheme, seen.append)
    assert seen == []
    ok = Excitation(np.zeros(6), _pseudo_irregularity(rsr, block, False), -1)
    integrate(run.model, ok, run.dt, 5, run.scheme, seen.append)
    assert len(seen) == 6
