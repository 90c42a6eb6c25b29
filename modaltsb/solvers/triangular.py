"""Sparse LU of a symmetric positive definite matrix, solved for many columns by compiled
triangular substitutions.

SuperLU (symmetric mode: a minimum-degree ordering of A + Aᵀ and diagonal pivots) gives
P_r A P_c = L U.  The solve x = P_c U⁻¹ L⁻¹ P_r b is two row-oriented substitutions over
the rows of L and U, compiled with numba: each nonzero of L or U updates one row of the
right-hand sides, a contiguous run of columns that the compiler vectorises.  The row
permutations are folded into the substitutions (the right-hand side is read, and the
solution written, through the permutation's index), so no permuted copy of the columns is
made, and the columns are swept in chunks of :data:`CHUNK` so that a chunk's rows stay in
cache.  On the mirror halves of the default FE model this runs at 4–7 Gflop/s with one
thread, 1.5–3× the rate of CHOLMOD linked to the reference BLAS (docs/performance.md).
"""

from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

__all__ = ["CHUNK", "TriangularFactor", "sparse_spd_lu"]

#: Columns per sweep of the substitutions (real columns: a complex one counts twice).
CHUNK = 128


@numba.njit(cache=True, nogil=True)
def _lower(Lp, Li, Lx, w):  # pragma: no cover
    """w ← L⁻¹ w for the unit lower L given by its strictly lower rows."""
    n, m = w.shape
    for i in range(n):
        for p in range(Lp[i], Lp[i + 1]):
            j = Li[p]
            v = Lx[p]
            for c in range(m):
                w[i, c] -= v * w[j, c]


@numba.njit(cache=True, nogil=True)
def _upper(Up, Ui, Ux, dinv, w):  # pragma: no cover
    """w ← U⁻¹ w for U given by its strictly upper rows and its inverted diagonal."""
    n, m = w.shape
    for i in range(n - 1, -1, -1):
        for p in range(Up[i], Up[i + 1]):
            j = Ui[p]
            v = Ux[p]
            for c in range(m):
                w[i, c] -= v * w[j, c]
        d = dinv[i]
        for c in range(m):
            w[i, c] *= d


@numba.njit(cache=True, nogil=True)
def _lower1(Lp, Li, Lx, w):  # pragma: no cover
    """:func:`_lower` for one column (w of shape (n,)): a scalar accumulator per row, so
    that the row's updates do not wait on a store and reload of w[i]."""
    for i in range(w.shape[0]):
        s = w[i]
        for p in range(Lp[i], Lp[i + 1]):
            s -= Lx[p] * w[Li[p]]
        w[i] = s


@numba.njit(cache=True, nogil=True)
def _upper1(Up, Ui, Ux, dinv, w):  # pragma: no cover
    """:func:`_upper` for one column (w of shape (n,))."""
    for i in range(w.shape[0] - 1, -1, -1):
        s = w[i]
        for p in range(Up[i], Up[i + 1]):
            s -= Ux[p] * w[Ui[p]]
        w[i] = s * dinv[i]


@numba.njit(cache=True, nogil=True)
def _substitute(Lp, Li, Lx, Up, Ui, Ux, dinv, q_in, q_out, b, x, chunk):  # pragma: no cover
    """x = P_c U⁻¹ L⁻¹ P_r b, in chunks of ``chunk`` columns.

    Row i of L U reads b row ``q_in[i]`` and gives x row ``q_out[i]``; a chunk is
    gathered into the factor's order first, so that the substitutions walk rows that lie
    close in memory."""
    n, k = b.shape
    for c0 in range(0, k, chunk):
        m = min(chunk, k - c0)
        w = np.empty((n, m))
        for i in range(n):
            src = q_in[i]
            for c in range(m):
                w[i, c] = b[src, c0 + c]
        _lower(Lp, Li, Lx, w)
        _upper(Up, Ui, Ux, dinv, w)
        for i in range(n):
            dst = q_out[i]
            for c in range(m):
                x[dst, c0 + c] = w[i, c]


class TriangularFactor:
    """P_r A P_c = L U held for :func:`_substitute`.

    Parameters
    ----------
    lu : scipy.sparse.linalg.SuperLU
        The factor of A.

    Attributes
    ----------
    n : int
        Order of A.
    nnz : int
        Stored entries of L and U (their flops per column are twice this).
    """

    def __init__(self, lu) -> None:
        L = sp.tril(lu.L.tocsr(), -1, format="csr")
        U = lu.U.tocsr()
        diag = U.diagonal()
        U = sp.triu(U, 1, format="csr")
        for X in (L, U):
            X.sort_indices()
        self.n = L.shape[0]
        self.nnz = int(L.nnz + U.nnz + self.n)
        self._L = (L.indptr.astype(np.int64), L.indices.astype(np.int64), L.data)
        self._U = (U.indptr.astype(np.int64), U.indices.astype(np.int64), U.data)
        self._dinv = 1.0 / diag
        # SciPy's convention: A = P_rᵀ L U P_cᵀ with (P_r b)[perm_r[j]] = b[j] and
        # x[i] = z[perm_c[i]], so row i of L U reads b[q_in[i]] and writes x[q_out[i]]
        self._q_in = np.argsort(lu.perm_r).astype(np.int64)
        self._q_out = np.argsort(lu.perm_c).astype(np.int64)
        self.positive = bool(np.all(diag > 0))

    def solve(self, b: np.ndarray) -> np.ndarray:
        """A⁻¹ b for real b of shape (n, k), C-ordered.

        Parameters
        ----------
        b : ndarray (n, k)
            Right-hand sides (float64, C-contiguous).

        Returns
        -------
        ndarray (n, k)
        """
        x = np.empty_like(b)
        _substitute(*self._L, *self._U, self._dinv, self._q_in, self._q_out, b, x, CHUNK)
        return x


def sparse_spd_lu(A: sp.spmatrix) -> TriangularFactor | None:
    """The factor of a sparse symmetric matrix, or None when it is not positive definite
    (a pivot ≤ 0) or singular.

    Parameters
    ----------
    A : scipy.sparse matrix (n, n)
        Symmetric.

    Returns
    -------
    TriangularFactor or None
    """
    try:
        lu = spla.splu(sp.csc_matrix(A), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
    except RuntimeError:
        return None
    f = TriangularFactor(lu)
    if not f.positive or not np.array_equal(np.sort(lu.perm_r), np.arange(f.n)):
        return None
    return f
