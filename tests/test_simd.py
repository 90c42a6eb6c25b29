"""The register tiles of the many-column kernels (modaltsb/solvers/simd.py): each column's
sum is the scalar loop's, bit for bit, whichever path (tile of 32, vector of 8, scalar
tail) a column takes."""

import numba
import numpy as np
import pytest
import scipy.sparse as sp

from modaltsb.solvers import products, triangular
from modaltsb.solvers.simd import WIDTH, load8, store8, sub_mul8


def _factor(n=300, seed=0):
    """The triangular factor of a random sparse SPD matrix (a chain with random links)."""
    rng = np.random.default_rng(seed)
    A = sp.random(n, n, density=6 / n, random_state=rng)
    A = A + A.T + sp.diags(np.arange(1.0, n), 1) * 0.1
    A = (A + A.T).tocsr()
    A = A + sp.diags(np.abs(A).sum(axis=1).A1 + 1.0)
    return triangular.sparse_spd_lu(A), A


@pytest.mark.parametrize("m", [8, 16, 32, 40, 72, 104, 128])
def test_tiled_substitutions_equal_the_column_loops_bit_for_bit(m):
    # a width that is a multiple of 8 takes the tiles; one more (zero) column takes the
    # loop over the columns per nonzero: the first m columns must agree to the last bit
    f, A = _factor()
    rng = np.random.default_rng(m)
    w = np.zeros((f.n, m + 1))
    w[:, :m] = rng.standard_normal((f.n, m))
    tiled = np.ascontiguousarray(w[:, :m])
    triangular._lower(*f._L, tiled)
    triangular._lower(*f._L, w)
    np.testing.assert_array_equal(tiled, w[:, :m])
    triangular._upper(*f._U, f._dinv, tiled)
    triangular._upper(*f._U, f._dinv, w)
    np.testing.assert_array_equal(tiled, w[:, :m])
    # and it is a solve: P_c U⁻¹ L⁻¹ P_r b = A⁻¹ b
    b = rng.standard_normal((f.n, m))
    x = f.solve(b)
    np.testing.assert_allclose(A @ x, b, rtol=0, atol=1e-10 * np.abs(b).max())


def test_partial_backward_rows_tiled_equal_the_column_loops():
    f, _ = _factor(seed=3)
    rng = np.random.default_rng(1)
    mark = np.zeros(f.n, np.int64)
    rows = triangular._reach(f._U[0], f._U[1], np.array([5, 120]), mark, 1)
    for m in (40, 104):
        w = np.zeros((2, f.n, m + 1))
        w[:, :, :m] = rng.standard_normal((2, f.n, m))
        z_loop = np.zeros_like(w)
        triangular._backward_rows(*f._U, f._dinv, rows, w, z_loop)
        wt = np.ascontiguousarray(w[:, :, :m])
        z_tile = np.zeros_like(wt)
        triangular._backward_rows(*f._U, f._dinv, rows, wt, z_tile)
        np.testing.assert_array_equal(z_tile[:, rows], z_loop[:, rows, :m])


def test_the_contact_correction_tiled_equals_the_column_loops():
    # w ← w − L⁻¹ P_r Bᵀ μ on the rows Bᵀ μ reaches through L
    f, _ = _factor(seed=5)
    rng = np.random.default_rng(2)
    cols = rng.integers(0, f.n, (3, 4))
    vals0 = rng.standard_normal((3, 4))
    for m in (40, 104):
        mu = rng.standard_normal((3, m))
        mark = np.zeros(f.n, np.int64)
        rows = triangular._reach(*f._Lt, f._pin[cols.ravel()], mark, 1)
        out = []
        for width in (m, m + 1):
            w = np.zeros((2, f.n, width))
            w[:, :, :m] = np.random.default_rng(m).standard_normal((2, f.n, m))
            d = np.zeros_like(w)
            before = w[0].copy()
            triangular._subtract_spread(*f._L, rows, mark, 1, f._pin, cols, vals0, mu,
                                        w[:1], d[:1])
            changed = np.flatnonzero(np.any(w[0] != before, axis=1))
            assert len(changed) > 0 and set(changed) <= set(rows)
            out.append(w[0, :, :m].copy())
        np.testing.assert_array_equal(out[0], out[1])


@pytest.mark.parametrize("k", [1, 7, 8, 31, 41, 77, 130])
def test_internal_force_sums_do_not_depend_on_a_columns_path(k):
    # rolling the columns by one moves each column into another path (tile, vector,
    # scalar tail); its sum must not change, and it equals the NumPy products
    rng = np.random.default_rng(k)
    n = 200
    K = sp.random(n, n, density=0.03, random_state=rng, format="csr") + sp.eye(n, format="csr")
    C = sp.random(n, n, density=0.02, random_state=rng, format="csr")
    u, v, a = (rng.standard_normal((n, k)) for _ in range(3))
    c = (1e-3, 2.5e-7, 5e-4)

    def run(shift):
        us, vs, as_ = (np.ascontiguousarray(np.roll(x, shift, axis=1)) for x in (u, v, a))
        n_ch, m = triangular._chunks(k)
        w = np.full((n_ch, n, m), np.nan)
        products._predict_internal(K.indptr, K.indices, K.data, C.indptr, C.indices, C.data,
                                   us, vs, as_, *c, np.arange(n), w)
        out = np.concatenate(list(w), axis=1)[:, :k]
        assert np.all(np.concatenate(list(w), axis=1)[:, k:] == 0.0)   # the padding
        return np.roll(out, -shift, axis=1), np.roll(us, -shift, axis=1)

    g0, u0 = run(0)
    for shift in (1, 9, 33):
        g, _ = run(shift % k if k > 1 else 0)
        np.testing.assert_array_equal(g, g0)
    up = u + (c[0] * v + c[1] * a)                 # the predictor's order of sums
    vp = v + c[2] * a
    np.testing.assert_array_equal(u0, up)
    ref = -(K @ up) - (C @ vp)
    np.testing.assert_allclose(g0, ref, rtol=0, atol=1e-13 * np.abs(ref).max())


def test_the_vector_operations_refuse_arrays_they_cannot_address():
    @numba.njit
    def two_d(a):
        store8(a, 0, sub_mul8(load8(a, 0), 2.0, load8(a, 0)))

    with pytest.raises(numba.core.errors.TypingError):
        two_d(np.zeros((2, 8)))

    @numba.njit
    def flat(a):
        store8(a, 8, sub_mul8(load8(a, 0), 2.0, load8(a, 8)))

    x = np.arange(16.0)
    flat(x)
    np.testing.assert_array_equal(x[8:], np.arange(8.0) - 2.0 * np.arange(8.0, 16.0))


def test_chunks_cover_the_columns_in_register_tiles():
    # every column in exactly one chunk, no chunk of padding alone, and from CHUNK columns
    # on widths of whole register tiles (a multiple of the vector width, at least 4 vectors)
    for k in range(1, 1200):
        n_ch, m = triangular._chunks(k)
        assert n_ch * m >= k and (n_ch - 1) * m < k
        if k < triangular.CHUNK:
            assert (n_ch, m) == (1, k)
        else:
            assert m % WIDTH == 0 and 4 * WIDTH <= m <= 6 * WIDTH
            assert n_ch * m - k < triangular.CHUNK      # fewer padding columns than 32 a chunk
