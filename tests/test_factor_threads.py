"""Factorisations (solvers/factor.py) and the package's BLAS threads and workers (threads.py)."""

import dataclasses
import sys

import numpy as np
import pytest
import scipy.sparse as sp
from threadpoolctl import threadpool_info

from modaltsb.errors import SolverError
from modaltsb.solvers.factor import factorize
from modaltsb.threads import blas_threads, default_workers, machine_cores, resolve_workers


def _spd(n=60, seed=0):
    """A sparse SPD matrix: a beam-like banded stiffness plus a diagonal mass."""
    rng = np.random.default_rng(seed)
    main = 2.0 + rng.random(n)
    off = -0.9 * np.ones(n - 1)
    A = sp.diags([off, main, off], [-1, 0, 1]) + sp.diags(rng.random(n - 3) * 0.1, 3)
    return sp.csr_matrix(A + A.T)


def test_cholesky_solves_real_and_complex_columns_like_a_dense_solve():
    A = _spd()
    f = factorize(A)
    assert f.kind == "cholesky"
    rng = np.random.default_rng(1)
    dense = A.toarray()
    for b in (rng.random(60), rng.random((60, 5)),
              rng.random((60, 3)) + 1j * rng.random((60, 3))):
        x = f.solve(b)
        assert x.shape == b.shape and np.iscomplexobj(x) == np.iscomplexobj(b)
        ref = np.linalg.solve(dense, b)
        assert np.abs(x - ref).max() <= 1e-12 * np.abs(ref).max()


def test_many_columns_take_the_compiled_substitutions_and_agree_with_cholmod():
    """From MANY_COLUMNS real columns the SPD factor solves by SuperLU's L U and the
    compiled substitutions (permuted rows, column chunks): the same solution as CHOLMOD's
    few-column solve and a dense solve, for real and complex columns and for more columns
    than one chunk."""
    from modaltsb.solvers import triangular
    from modaltsb.solvers.factor import MANY_COLUMNS
    A = _spd(n=300, seed=4)
    A = A + sp.random(300, 300, density=0.01, random_state=4) * 0.05
    A = sp.csr_matrix(A + A.T + 2.0 * sp.identity(300))      # SPD, scattered coupling
    f = factorize(A)
    assert f.kind == "cholesky"
    tri = triangular.sparse_spd_lu(A)
    assert tri is not None and not np.array_equal(tri._q_in, np.arange(300))
    rng = np.random.default_rng(2)
    dense = A.toarray()
    k = triangular.CHUNK + 37                                 # two chunks, the last short
    n_ch, width = triangular._chunks(k)
    assert n_ch == 2 and n_ch * width > k
    for b in (rng.standard_normal((300, k)),
              rng.standard_normal((300, MANY_COLUMNS // 2))
              + 1j * rng.standard_normal((300, MANY_COLUMNS // 2))):
        ref = np.linalg.solve(dense, b)
        x = f.solve(b)
        assert np.abs(x - ref).max() <= 1e-12 * np.abs(ref).max()
        few = np.concatenate([f.solve(b[:, j:j + 1]) for j in range(4)], axis=1)
        assert np.abs(x[:, :4] - few).max() <= 1e-13 * np.abs(ref).max()
    b = rng.standard_normal((300, MANY_COLUMNS))
    assert np.array_equal(f.solve(b), tri.solve(b))           # the compiled path was taken
    indefinite = sp.csr_matrix(A - 50.0 * sp.identity(300))
    assert triangular.sparse_spd_lu(indefinite) is None
    swap = sp.block_diag([sp.csr_matrix([[0.0, 1.0], [1.0, 0.0]])] * 20, format="csr")
    assert triangular.sparse_spd_lu(swap) is None              # needs off-diagonal pivots


def test_indefinite_and_unsymmetric_fall_back_to_superlu_and_dense_to_lu():
    A = _spd()
    shift = sp.identity(60) * 3.5                    # indefinite: some pivots negative
    for M, kind in ((A - shift, "superlu"), (A + sp.diags(np.ones(59), 1), "superlu")):
        f = factorize(M)
        assert f.kind == kind
        b = np.arange(60.0)
        assert np.abs(M @ f.solve(b) - b).max() <= 1e-9 * np.abs(b).max()
    f = factorize(A.toarray())
    assert f.kind == "dense_lu"
    assert np.allclose(A @ f.solve(np.ones(60)), np.ones(60), atol=1e-12)


def test_singular_matrix_is_a_solver_error():
    with pytest.raises(SolverError, match="singular"):
        factorize(sp.csr_matrix(np.diag([1.0, 0.0, 2.0])), spd=False)
    with pytest.raises(SolverError, match="singular"):
        factorize(np.zeros((3, 3)))


def test_blas_threads_limits_inside_and_restores_after():
    before = [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
    with blas_threads(1):
        inside = [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
        assert inside and all(n == 1 for n in inside)
    after = [i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"]
    assert after == before


def test_workers_zero_means_the_cores_on_linux():
    assert resolve_workers(3) == 3
    expected = machine_cores() if sys.platform.startswith("linux") else 1
    assert default_workers() == expected == resolve_workers(0)


def test_spmm_applies_a_real_sparse_matrix_to_complex_columns_exactly():
    """spmm (complex columns read as real ones) equals SciPy's upcast product, for 1-D,
    2-D and non-contiguous operands, and passes real operands through."""
    from modaltsb.solvers.system import spmm
    rng = np.random.default_rng(5)
    A = sp.random(40, 30, density=0.2, random_state=rng, format="csr")
    X = rng.standard_normal((30, 7)) + 1j * rng.standard_normal((30, 7))
    for x in (X, X[:, 0], X[:, ::2], np.asfortranarray(X)):
        assert np.array_equal(spmm(A, x), A @ x)
    assert np.array_equal(spmm(A, X.real), A @ X.real)


def test_internal_force_equals_the_two_sparse_products():
    """The compiled −(wu K u + wv C v) equals SciPy's products for many real columns, with
    wv = 0 skipping C, and falls back for one column and complex columns."""
    from modaltsb.solvers.products import internal_force
    rng = np.random.default_rng(7)
    K = _spd(n=80, seed=1)
    C = sp.csr_matrix(0.01 * K + sp.diags(rng.random(80)))
    u, v = rng.standard_normal((80, 9)), rng.standard_normal((80, 9))
    for wu, wv in ((1.0, 1.0), (0.5, 0.0), (1.0, 2.5)):
        ref = -(wu * (K @ u) + wv * (C @ v))
        assert np.abs(internal_force(K, C, wu, u, wv, v) - ref).max() <= 1e-13 * np.abs(ref).max()
    C_nan = C.copy()
    C_nan.data[:] = np.nan                                     # wv = 0: C is never read
    assert np.all(np.isfinite(internal_force(K, C_nan, 1.0, u, 0.0, v)))
    uc = u + 1j * v
    for x, y in ((u[:, :1], v[:, :1]), (uc, uc)):
        ref = -(K @ x + C @ y)
        assert np.abs(internal_force(K, C, 1.0, x, 1.0, y) - ref).max() <= 1e-13 * np.abs(ref).max()


def test_spread_add_adds_the_transposed_contact_rows_in_place():
    """ContactRows.spread_add(F, out, s) = out + s Bᵀ F on a real model's rows."""
    import modaltsb.solvers.deterministic as det
    from modaltsb.case import load_case

    from cases import ONE_SPAN
    rs = det.setup(load_case(overrides={**ONE_SPAN, "reduction.method": "none",
                                        "analysis.duration": 0.3}))
    rows = rs.model.contact(0.05)
    rng = np.random.default_rng(8)
    F = rng.standard_normal((rows.n_r, 6))
    out = rng.standard_normal((rows.n_q, 6))
    ref = out - 2.0 * (rows.B.T @ F)
    assert rows.spread_add(F, out, -2.0) is out
    assert np.abs(out - ref).max() <= 1e-13 * np.abs(ref).max()


def test_contact_rows_read_many_columns_as_the_sparse_rows():
    """ContactRows.read of many columns (compiled), of few (gathered) and of one equals
    [B; B'; B''] q built as a sparse matrix, for every block of derivatives asked."""
    import modaltsb.solvers.deterministic as det
    from modaltsb.case import load_case

    from cases import ONE_SPAN
    rs = det.setup(load_case(overrides={**ONE_SPAN, "reduction.method": "none",
                                        "analysis.duration": 0.3}))
    rows = rs.model.contact(0.05)
    rng = np.random.default_rng(9)
    n = rows.n_r
    for k in (9, 3, 1):
        u = rng.standard_normal((rows.n_q, k))
        for first, count in ((0, 3), (0, 2), (0, 1), (1, 2)):
            ref = rows.Bh[first * n:(first + count) * n] @ u
            got = rows.read(u, first, count)
            assert got.shape == ref.shape
            assert np.abs(got - ref).max() <= 1e-13 * np.abs(ref).max()


def test_staged_solves_equal_two_full_solves():
    """StagedSolve: the contact rows of S⁻¹ g and then S⁻¹ (g − Bᵀ μ) equal two full
    solves with the rows applied, on a model's half and whole S (several chunks of
    columns, the last one short)."""
    import modaltsb.solvers.deterministic as det
    from modaltsb.case import load_case
    from modaltsb.solvers import triangular

    from cases import ONE_SPAN
    rs = det.setup(load_case(overrides={**ONE_SPAN, "reduction.method": "none",
                                        "analysis.duration": 0.3}))
    model = rs.model
    rng = np.random.default_rng(9)
    k = 3 * triangular.CHUNK + 7                   # 3 chunks, the last one short
    n_ch, width = triangular._chunks(k)
    assert n_ch == 3 and n_ch * width > k
    for m in (model, model.mirror.half(model, 1), model.mirror.half(model, -1)):
        S = (m.M_s + 2e-4 * m.C_s + 1e-7 * m.K_s).tocsr()
        f = factorize(S)
        rows = m.contact(0.17)
        g = rng.standard_normal((m.n_s, k))
        mu = rng.standard_normal((rows.n_r, k))
        # a DOF read by a derivative row only (B = 0, B' ≠ 0, as for a wheel on a node)
        vals = rows.vals.copy()
        r, j = np.argwhere((vals[0] != 0) & (vals[1] != 0))[0]
        vals[0, r, j] = 0.0
        rows = dataclasses.replace(rows, vals=vals)
        p_ref = rows.read(f.solve(g))
        x_ref = f.solve(rows.spread_add(mu, g.copy(), -1.0))
        staged = f.start(g)
        assert staged is not None and f.start(g[:, :4]) is None
        p = staged.read(rows)
        assert np.abs(p - p_ref).max() <= 1e-13 * np.abs(p_ref).max()
        x = staged.finish(rows, mu)
        assert np.abs(x - x_ref).max() <= 1e-13 * np.abs(x_ref).max()
        with pytest.raises(RuntimeError, match="out of order"):
            staged.finish(rows, mu)                            # once only
        first, second = f.start(g), f.start(g)
        with pytest.raises(RuntimeError, match="out of order"):
            first.read(rows)                                   # ended by the second start
        assert np.abs(second.read(rows) - p_ref).max() <= 1e-13 * np.abs(p_ref).max()


def test_the_fused_step_equals_the_separate_passes_bit_for_bit():
    """A step whose internal force is written straight into the staged solve's buffer
    (Factor.begin, predict_internal(into=), add_rows, forward) and whose correctors ride
    on the solution's write (finish(correct=)) gives the predictors, the contact rows, the
    solution and the corrected states of the separate passes (predict_internal, spread_add,
    start, read, finish, correct_in_place) bit for bit, with its finite-check sum; on the
    whole S and a half (several chunks of columns, the last one short)."""
    import modaltsb.solvers.deterministic as det
    from modaltsb.case import load_case
    from modaltsb.solvers import triangular
    from modaltsb.solvers.products import correct_in_place, predict_internal

    from cases import ONE_SPAN
    rs = det.setup(load_case(overrides={**ONE_SPAN, "reduction.method": "none",
                                        "analysis.duration": 0.3}))
    model = rs.model
    rng = np.random.default_rng(12)
    k = 3 * triangular.CHUNK + 7                   # 3 chunks, the last one short
    n_ch, width = triangular._chunks(k)
    assert n_ch == 3 and n_ch * width > k
    c_pred, c_u, c_v = (0.3, 0.02, 0.5), 0.25, 0.5
    for m in (model, model.mirror.half(model, -1)):
        K, C = sp.csr_matrix(m.K_s), sp.csr_matrix(m.C_s)
        f = factorize((m.M_s + 2e-4 * m.C_s + 1e-7 * m.K_s).tocsr())
        rows = m.contact(0.17)
        u, v, a = (rng.standard_normal((m.n_s, k)) for _ in range(3))
        F, mu = (rng.standard_normal((rows.n_r, k)) for _ in range(2))
        u1, v1 = u.copy(), v.copy()
        g = predict_internal(K, C, u1, v1, a, *c_pred)
        up, vp = u1.copy(), v1.copy()
        rows.spread_add(F, g)
        staged = f.start(g)
        p1 = staged.read(rows)
        x1 = staged.finish(rows, mu)
        correct_in_place(u1, v1, x1, c_u, c_v)
        u2, v2 = u.copy(), v.copy()
        into = f.begin(k)
        assert f.begin(4) is None and f.begin(k, complex) is None
        assert predict_internal(K, C, u2, v2, a, *c_pred, into=into.target()) is None
        assert np.array_equal(u2, up) and np.array_equal(v2, vp)        # the predictors
        into.add_rows(*rows.spread_rows(F))
        with pytest.raises(RuntimeError, match="out of order"):
            into.read(rows)                                    # forward first
        p2 = into.forward().read(rows)
        x2 = into.finish(rows, mu, np.empty_like(u), (u2, v2, c_u, c_v))
        assert np.array_equal(p2, p1) and np.array_equal(x2, x1)
        assert np.array_equal(u2, u1) and np.array_equal(v2, v1)        # the correctors
        assert abs(into.total - x1.sum()) <= 1e-12 * np.abs(x1).sum()
        with pytest.raises(RuntimeError, match="begin"):
            into.target()                                      # filled once, before forward
        # dense K and C take the NumPy form of the same layout
        rows_in, w = f.begin(k).target()
        predict_internal(K, C, u.copy(), v.copy(), a, *c_pred, into=(rows_in, w))
        w_ref = w.copy()
        w[...] = np.nan
        predict_internal(K.toarray(), C.toarray(), u.copy(), v.copy(), a, *c_pred,
                         into=(rows_in, w))
        assert np.abs(w - w_ref).max() <= 1e-12 * np.abs(w_ref).max()


def test_the_fused_stepper_writes_the_separate_passes_file_bit_for_bit(monkeypatch):
    """The stepper's fused path (the window's rows written in place, the correctors in the
    solution's pass, the finite check by the sum) against the same run with the fused
    step switched off (Factor.begin gives None): every variable of the two results equal,
    on a many-column PEM run of both parities with the active window."""
    from modaltsb.case import load_case
    from modaltsb.solvers import factor, triangular
    from modaltsb.solvers.pem import run_pem

    from cases import ONE_SPAN
    case = load_case(overrides={**ONE_SPAN, "reduction.method": "none",
                                "analysis.method": "pem", "analysis.workers": 1,
                                "irregularity.components": ["vertical", "alignment"],
                                "irregularity.n_wavenumbers": 12,
                                "irregularity.grid": "log_wavelength",
                                "analysis.duration": 0.05})
    calls = []
    fused_kernel = triangular._backward_correct
    monkeypatch.setattr(triangular, "_backward_correct",
                        lambda *a: calls.append(1) or fused_kernel(*a))
    fused = run_pem(case)
    # both halves' blocks took the fused step: 50 steps each, and the settle before t = 0
    # in the block with the mean only (the other one's columns are at rest until then)
    settle = round(case.analysis.settle_time / case.analysis.dt)
    assert settle > 0
    assert len(calls) == 2 * 50 + settle
    monkeypatch.setattr(factor.Factor, "begin", lambda self, k, dtype=None: None)
    separate = run_pem(case)
    assert len(calls) == 2 * 50 + settle
    assert set(fused.data_vars) == set(separate.data_vars)
    for name in fused.data_vars:
        assert np.array_equal(fused[name].values, separate[name].values,
                              equal_nan=True), name


def test_a_fused_step_whose_solution_turns_non_finite_stops_with_step_and_time(
        monkeypatch):
    """The fused step checks the structural acceleration by the sum its solution's write
    leaves: a NaN put into that solution only (not into the vehicle's) at the 5th step
    after t = 0 of a many-column PEM run stops it with the step and the time."""
    from modaltsb.case import load_case
    from modaltsb.solvers import triangular
    from modaltsb.solvers.pem import run_pem

    from cases import ONE_SPAN
    calls = []
    original = triangular._backward_correct
    # the steps before t = 0 (analysis.settle_time) take the fused step too
    settle = round(load_case().analysis.settle_time / ONE_SPAN["analysis.dt"])

    def poisoned(Up, Ui, Ux, dinv, q_out, w, *rest):
        calls.append(1)
        if len(calls) == settle + 5:
            w[0, w.shape[1] // 2, 1] = np.nan
        return original(Up, Ui, Ux, dinv, q_out, w, *rest)

    monkeypatch.setattr(triangular, "_backward_correct", poisoned)
    case = load_case(overrides={**ONE_SPAN, "reduction.method": "none",
                                "analysis.method": "pem", "analysis.workers": 1,
                                "irregularity.components": ["vertical"],
                                "irregularity.n_wavenumbers": 12,
                                "irregularity.grid": "log_wavelength",
                                "analysis.duration": 0.05})
    with pytest.raises(SolverError, match=r"non-finite state at step 5, t = 0\.00500 s"):
        run_pem(case)
    assert len(calls) == settle + 5         # the fused step ran, and stopped at once


def test_newmark_updates_in_one_pass_equal_the_axpy_form():
    """The compiled predictors (u + c_uv v + c_ua a, v + c_va a) and correctors (u + c_u a,
    v + c_v a) equal the NumPy expressions for real and complex C-ordered states and for
    strided views (the fallback), to round-off."""
    from modaltsb.solvers.products import correct_in_place, predict_in_place
    rng = np.random.default_rng(3)
    for cplx in (False, True):
        u, v, a = (rng.standard_normal((50, 6)) + (1j * rng.standard_normal((50, 6))
                                                   if cplx else 0) for _ in range(3))
        for view in (slice(None), slice(None, None, 2)):
            uu, vv = u.copy(), v.copy()
            predict_in_place(uu[view], vv[view], a[view], 0.3, 0.02, 0.5)
            assert np.allclose(uu[view], u[view] + 0.3 * v[view] + 0.02 * a[view],
                               rtol=1e-15, atol=1e-15)
            assert np.allclose(vv[view], v[view] + 0.5 * a[view], rtol=1e-15, atol=1e-15)
            correct_in_place(uu[view], vv[view], a[view], 0.25, 0.5)
            assert np.allclose(uu[view], u[view] + 0.3 * v[view] + 0.27 * a[view],
                               rtol=1e-14, atol=1e-14)
            assert np.allclose(vv[view], v[view] + 1.0 * a[view], rtol=1e-14, atol=1e-14)


def test_predictors_in_the_sweep_of_the_internal_force_equal_the_two_passes():
    """predict_internal (each row predicted just before the first row of K or C that reads
    it) gives the same predictors and −(K u + C v) as predict_in_place followed by
    internal_force, bit for bit, on a pattern whose rows read rows far ahead and behind."""
    from modaltsb.solvers.products import internal_force, predict_in_place, predict_internal
    rng = np.random.default_rng(11)
    n = 90
    A = sp.random(n, n, density=0.08, random_state=5, format="csr")
    K = sp.csr_matrix(A + A.T + sp.eye(n))
    C = sp.csr_matrix(sp.random(n, n, density=0.05, random_state=6) + sp.eye(n))
    assert max(K.indices[K.indptr[i]:K.indptr[i + 1]].max() - i for i in range(n)) > n // 2
    for k in (7, 2):
        u, v, a = (rng.standard_normal((n, k)) for _ in range(3))
        u1, v1 = u.copy(), v.copy()
        predict_in_place(u1, v1, a, 0.3, 0.02, 0.5)
        ref = internal_force(K, C, 1.0, u1, 1.0, v1)
        u2, v2 = u.copy(), v.copy()
        got = predict_internal(K, C, u2, v2, a, 0.3, 0.02, 0.5)
        assert np.array_equal(u2, u1) and np.array_equal(v2, v1)
        assert np.array_equal(got, ref)
