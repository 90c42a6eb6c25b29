"""Factorisations of the structural matrices, solved for many right-hand sides at once.

:func:`factorize` picks the fastest exact factorisation that applies:

- a sparse symmetric positive definite matrix (S = c_m M + c_c C + c_k K of a Newmark or
  generalized-α step, K and M of the static start), by the number of columns of a solve:
  - fewer than :data:`MANY_COLUMNS`: a supernodal Cholesky factor (CHOLMOD with a
    nested-dissection ordering, from the ``cholespy`` wheel).  On the default FE model
    (20 616 DOFs) one right-hand side takes 2.9 ms against 10.7 ms for SuperLU;
  - :data:`MANY_COLUMNS` or more: SuperLU's L U of the same matrix (minimum degree on
    A + Aᵀ, diagonal pivots) applied by compiled row substitutions
    (:mod:`modaltsb.solvers.triangular`), 1.5–3× faster per column than CHOLMOD on the
    mirror halves of the default model, on par on the whole at 16–32 columns and 1.4×
    faster beyond (docs/performance.md).  It is formed at the first such solve;
- any other sparse matrix: SuperLU (minimum degree on AᵀA);
- a dense matrix (a modal structure with full damping): LAPACK LU.

Every factor solves real or complex right-hand sides of shape (n,) or (n, k) with a real
factor; a complex one is solved as its interleaved real and imaginary parts (the float
view of its C-ordered columns) in one multi-column solve.
"""

from __future__ import annotations

import warnings

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from modaltsb.errors import SolverError
from modaltsb.solvers.triangular import sparse_spd_lu

__all__ = ["Factor", "factorize", "MANY_COLUMNS"]

#: Real columns from which a symmetric positive definite solve goes through the compiled
#: substitutions instead of CHOLMOD.  Per column on the default S and its mirror halves
#: (one thread, docs/performance.md): with 8 columns CHOLMOD 0.31 / 0.081 / 0.127 ms
#: against 0.59 / 0.076 / 0.17 ms, with 16 columns 0.32 / 0.081 / 0.13 ms against
#: 0.37 / 0.052 / 0.11 ms, with 400 columns 0.47 / 0.12 / 0.20 ms against
#: 0.35 / 0.066 / 0.12 ms.
MANY_COLUMNS = 16


class Factor:
    """A factorised real matrix A with ``solve(b) = A⁻¹ b``.

    Attributes
    ----------
    kind : str
        ``cholesky`` (sparse SPD: CHOLMOD, and the compiled substitutions for many
        columns), ``superlu`` (sparse) or ``dense_lu``.
    n : int
        Order of A.
    """

    def __init__(self, kind: str, n: int, solve_real, start=None, begin=None) -> None:
        self.kind, self.n, self._solve_real, self._start = kind, n, solve_real, start
        self._begin = begin

    def begin(self, k: int, dtype=np.float64):
        """A staged solve for k real columns that the caller fills
        (:meth:`~modaltsb.solvers.triangular.TriangularFactor.begin`), or None where
        :meth:`start` would give none.

        Parameters
        ----------
        k : int
            Number of columns.
        dtype : numpy dtype
            The columns' dtype (only float64 has staged solves).

        Returns
        -------
        StagedSolve or None
        """
        if self._begin is None or k < MANY_COLUMNS or np.dtype(dtype) != np.float64:
            return None
        return self._begin(k)

    def start(self, b: np.ndarray):
        """The staged solves of a step (:class:`~modaltsb.solvers.triangular.StagedSolve`)
        for real right-hand sides b, or None where this factor has none (fewer than
        :data:`MANY_COLUMNS` columns, complex columns, no compiled factor).

        Parameters
        ----------
        b : ndarray (n, k)
            Right-hand sides.

        Returns
        -------
        StagedSolve or None
        """
        if (self._start is None or b.ndim != 2 or b.shape[1] < MANY_COLUMNS
                or b.dtype != np.float64):
            return None
        return self._start(np.ascontiguousarray(b))

    def solve(self, b: np.ndarray) -> np.ndarray:
        """A⁻¹ b for b of shape (n,) or (n, k), real or complex.

        Parameters
        ----------
        b : ndarray
            Right-hand side(s).

        Returns
        -------
        ndarray
            The solution, of b's shape and dtype kind (float or complex).
        """
        b = np.asarray(b)
        if np.iscomplexobj(b):
            # the C-ordered complex columns read as interleaved real ones (Re, Im, Re, …):
            # one real multi-column solve, no copies to split and join the parts
            bc = np.ascontiguousarray(b.reshape(self.n, -1), dtype=np.complex128)
            x = np.ascontiguousarray(self._solve_real(bc.view(np.float64)))
            return x.view(np.complex128).reshape(b.shape)
        x = self._solve_real(np.ascontiguousarray(b.reshape(self.n, -1), dtype=float))
        return x.reshape(b.shape)


def _cholesky(A: sp.spmatrix) -> Factor | None:
    """CHOLMOD factor of a sparse SPD matrix, or None when it is not positive definite
    (or cholespy is missing)."""
    try:
        from cholespy import CholeskySolverD, MatrixType
    except ImportError:          # pragma: no cover - a dependency of the package
        return None
    n = A.shape[0]
    csr = sp.csr_matrix(A)
    csr.sum_duplicates()
    csr.sort_indices()
    try:
        solver = CholeskySolverD(n, csr.indptr.astype(np.int32), csr.indices.astype(np.int32),
                                 csr.data.astype(float), MatrixType.CSR)
    except ValueError:           # not positive definite
        return None

    many = []                    # the compiled-substitution factor, formed when first needed

    def compiled():
        if not many:
            many.append(sparse_spd_lu(csr))
        return many[0]

    def start(b: np.ndarray):
        f = compiled()
        return None if f is None else f.start(b)

    def begin(k: int):
        f = compiled()
        return None if f is None else f.begin(k)

    def solve(b: np.ndarray) -> np.ndarray:
        if b.shape[1] >= MANY_COLUMNS and compiled() is not None:
            return many[0].solve(b)
        x = np.empty_like(b)
        if b.shape[1] == 1:
            solver.solve(b[:, 0], x[:, 0])
        else:
            solver.solve(b, x)
        return x

    return Factor("cholesky", n, solve, start, begin)


def _is_symmetric(A: sp.spmatrix) -> bool:
    d = (A - A.T).tocoo()
    if d.nnz == 0:
        return True
    return float(np.abs(d.data).max()) <= 1e-13 * float(np.abs(A.data).max())


def factorize(A, spd: bool | None = None) -> Factor:
    """Factorise a structural matrix once, for repeated solves.

    Parameters
    ----------
    A : scipy.sparse matrix or ndarray, shape (n, n)
        The matrix (real).
    spd : bool, optional
        Whether A is known to be symmetric positive definite (True), known not to be
        (False), or unknown (None: sparse symmetric matrices are tried with Cholesky first).

    Returns
    -------
    Factor
        The factorisation.

    Raises
    ------
    SolverError
        If A is singular.
    """
    if not sp.issparse(A):
        try:
            with warnings.catch_warnings():      # a zero pivot is reported just below
                warnings.simplefilter("ignore", sla.LinAlgWarning)
                lu = sla.lu_factor(np.asarray(A, dtype=float), check_finite=False)
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise SolverError(f"structural effective matrix is singular: {exc}") from None
        if not np.all(np.isfinite(lu[0])) or np.any(np.diag(lu[0]) == 0):
            raise SolverError("structural effective matrix is singular")
        return Factor("dense_lu", A.shape[0],
                      lambda b: sla.lu_solve(lu, b, check_finite=False))
    if spd is not False and _is_symmetric(A):
        f = _cholesky(A)
        if f is not None:
            return f
    try:   # minimum degree on AᵀA: the least fill for both the CB and the FE matrices
        lu = spla.splu(sp.csc_matrix(A), permc_spec="MMD_ATA")
    except RuntimeError as exc:
        raise SolverError(f"structural effective matrix is singular: {exc}") from None
    return Factor("superlu", A.shape[0], lu.solve)
