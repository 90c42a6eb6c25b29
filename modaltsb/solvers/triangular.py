"""Sparse LU of a symmetric positive definite matrix, solved for many columns by compiled
triangular substitutions.

SuperLU (symmetric mode: a minimum-degree ordering of A + Aᵀ and diagonal pivots) gives
P_r A P_c = L U.  The solve x = P_c U⁻¹ L⁻¹ P_r b is two row-oriented substitutions over
the rows of L and U, compiled with numba: each nonzero of L or U updates one row of the
right-hand sides, a contiguous run of columns held in vector registers.  The columns are
swept in chunks of 32-48 (:func:`_chunks`); each chunk is gathered into the factor's row
order (:func:`_gather_lower`) and scattered back after the substitutions
(:func:`_upper_scatter`), so that the rows a row's entries reach lie close in memory.  On
the mirror halves of the default FE model this runs at 4–7 Gflop/s with one thread,
1.5–3× the rate of CHOLMOD linked to the reference BLAS (docs/performance.md).
"""

from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from modaltsb.solvers.simd import WIDTH, load8, mul8, store8, tile1, tile4

__all__ = ["CHUNK", "TriangularFactor", "StagedSolve", "sparse_spd_lu"]

#: The narrowest chunk of the tiled sweeps, one register tile of four vectors (real
#: columns: a complex one counts twice): chunks of 32-48 columns ran the block step's
#: structure kernels about 10 % faster than chunks of about 104 in the default PEM
#: (docs/performance.md, ninth round).
CHUNK = 4 * WIDTH


@numba.njit(cache=True, nogil=True, inline="always")
def _solve_row(Tp, Ti, Tx, d, i, src, dst, m, scale):  # pragma: no cover
    """Row i of a substitution on flat (n, m) rows, m a multiple of 8, in register tiles:
    dst[i] = (src[i] − Σ_p T[i, p] dst[Ti[p]]) · d (times d only with ``scale``)."""
    p0, p1 = Tp[i], Tp[i + 1]
    bi = i * m
    c0 = 0
    while c0 + 32 <= m:
        b = bi + c0
        a0, a1, a2, a3 = tile4(load8(src, b), load8(src, b + 8), load8(src, b + 16),
                                load8(src, b + 24), Ti, Tx, p0, p1, dst, m, c0)
        if scale:
            a0, a1, a2, a3 = mul8(a0, d), mul8(a1, d), mul8(a2, d), mul8(a3, d)
        store8(dst, b, a0)
        store8(dst, b + 8, a1)
        store8(dst, b + 16, a2)
        store8(dst, b + 24, a3)
        c0 += 32
    while c0 < m:
        a = tile1(load8(src, bi + c0), Ti, Tx, p0, p1, dst, m, c0)
        store8(dst, bi + c0, mul8(a, d) if scale else a)
        c0 += 8


@numba.njit(cache=True, nogil=True)
def _lower(Lp, Li, Lx, w):  # pragma: no cover
    """w ← L⁻¹ w for the unit lower L given by its strictly lower rows (register tiles
    when the columns are a multiple of 8, else a loop over the columns per nonzero)."""
    n, m = w.shape
    if m % WIDTH == 0:
        f = w.reshape(-1)
        for i in range(n):
            _solve_row(Lp, Li, Lx, 1.0, i, f, f, m, False)
        return
    for i in range(n):
        for p in range(Lp[i], Lp[i + 1]):
            j = Li[p]
            v = Lx[p]
            for c in range(m):
                w[i, c] -= v * w[j, c]


@numba.njit(cache=True, nogil=True)
def _upper(Up, Ui, Ux, dinv, w):  # pragma: no cover
    """w ← U⁻¹ w for U given by its strictly upper rows and its inverted diagonal
    (register tiles when the columns are a multiple of 8)."""
    n, m = w.shape
    if m % WIDTH == 0:
        f = w.reshape(-1)
        for i in range(n - 1, -1, -1):
            _solve_row(Up, Ui, Ux, dinv[i], i, f, f, m, True)
        return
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
def _gather_lower(Lp, Li, Lx, q_in, b, c0, wc):  # pragma: no cover
    """wc = L⁻¹ P_r b[:, c0:c0 + m] for one chunk wc (n, m); columns past b's are 0."""
    n, m = wc.shape
    mm = min(m, b.shape[1] - c0)
    for i in range(n):
        src = q_in[i]
        for c in range(mm):
            wc[i, c] = b[src, c0 + c]
        for c in range(mm, m):
            wc[i, c] = 0.0
    _lower(Lp, Li, Lx, wc)


@numba.njit(cache=True, nogil=True)
def _upper_scatter(Up, Ui, Ux, dinv, q_out, wc, c0, x):  # pragma: no cover
    """x[:, c0:c0 + m] = P_c U⁻¹ wc for one chunk wc (n, m), overwritten."""
    n, m = wc.shape
    _upper(Up, Ui, Ux, dinv, wc)
    mm = min(m, x.shape[1] - c0)
    for i in range(n):
        dst = q_out[i]
        for c in range(mm):
            x[dst, c0 + c] = wc[i, c]


@numba.njit(cache=True, nogil=True)
def _substitute(Lp, Li, Lx, Up, Ui, Ux, dinv, q_in, q_out, b, x, m):  # pragma: no cover
    """x = P_c U⁻¹ L⁻¹ P_r b, chunk by chunk of m columns in one (n, m) buffer."""
    wc = np.empty((b.shape[0], m))
    for c0 in range(0, b.shape[1], m):
        _gather_lower(Lp, Li, Lx, q_in, b, c0, wc)
        _upper_scatter(Up, Ui, Ux, dinv, q_out, wc, c0, x)


def _chunks(k: int) -> tuple[int, int]:
    """(chunks, columns a chunk) for k columns.

    Below :data:`CHUNK` columns, one chunk of k.  From there, chunks of 32, 40 or 48
    columns (one 4-vector register tile, and one or two single vectors more), whichever
    pads the fewest zero columns, 32 where two tie: 401 columns in 13 chunks of 32, 400 in
    10 of 40, 33 in one of 40."""
    if k < CHUNK:
        return 1, k
    return min(((-(-k // m), m) for m in (CHUNK, CHUNK + WIDTH, CHUNK + 2 * WIDTH)),
               key=lambda c: c[0] * c[1])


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
        # for the staged solves: the factor row of each coordinate (as read by b and as
        # written to x: the inverses of q_in and q_out), L's pattern by columns, a visit
        # mark and reused chunk buffers
        self._pin = np.asarray(lu.perm_r, dtype=np.int64)
        self._pos = np.asarray(lu.perm_c, dtype=np.int64)
        Lt = L.tocsc()
        self._Lt = (Lt.indptr.astype(np.int64), Lt.indices.astype(np.int64))
        self._mark = np.zeros(self.n, np.int64)
        self._stamp = 0
        self._buffers: dict = {}
        self._generation = 0       # the StagedSolve that owns the buffers now

    def _buffer(self, name: str, shape: tuple) -> np.ndarray:
        """A scratch array kept between steps (fresh pages cost more than the kernels)."""
        buf = self._buffers.get(name)
        if buf is None or buf.shape != shape:
            buf = self._buffers[name] = np.empty(shape)
        return buf

    def start(self, b: np.ndarray) -> "StagedSolve":
        """The staged solves of a step for right-hand sides b (n, k): the forward
        substitution now, then :meth:`StagedSolve.read` and :meth:`StagedSolve.finish`.

        Parameters
        ----------
        b : ndarray (n, k)
            Right-hand sides (float64, C-contiguous).

        Returns
        -------
        StagedSolve
        """
        return StagedSolve(self, b)

    def begin(self, k: int) -> "StagedSolve":
        """A staged solve whose right-hand sides the caller writes into its buffer
        (:meth:`StagedSolve.target`, :meth:`StagedSolve.add_rows`) before
        :meth:`StagedSolve.forward`: no copy of a right-hand-side array into the factor's
        row order.

        Parameters
        ----------
        k : int
            Number of real columns.

        Returns
        -------
        StagedSolve
        """
        return StagedSolve(self, None, k)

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
        _substitute(*self._L, *self._U, self._dinv, self._q_in, self._q_out, b, x,
                    _chunks(b.shape[1])[1])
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
    # positive diagonal pivots only: the rows were permuted as the columns (no pivoting)
    if not f.positive or not np.array_equal(lu.perm_r, lu.perm_c):
        return None
    return f


# ---------------------------------------------------------------------- staged solves
# A step needs S⁻¹ g only at the contact rows (p0 = B̂ S⁻¹ g) and then S⁻¹ (g − Bᵀ μ) in
# full.  With w = L⁻¹ P_r g kept, the first needs the backward substitution on the rows
# that the contact rows reach through U only, and the second changes w only on the rows
# that Bᵀ μ reaches through L: 15-26 % of the rows (16-33 % of U's entries) on the
# default model's halves
# (docs/performance.md).  The columns are held in chunks, (n_chunks, n, m) C-ordered, so
# that each kernel sweeps contiguous rows of one chunk.


@numba.njit(cache=True, nogil=True)
def _reach(ptr, idx, start, mark, stamp):  # pragma: no cover
    """The rows reachable from ``start`` through the pattern (ptr, idx), sorted; marks
    them with ``stamp``."""
    stack = np.empty(len(mark), np.int64)
    out = np.empty(len(mark), np.int64)
    top = 0
    n_out = 0
    for s in start:
        if mark[s] != stamp:
            mark[s] = stamp
            stack[top] = s
            top += 1
    while top:
        top -= 1
        i = stack[top]
        out[n_out] = i
        n_out += 1
        for p in range(ptr[i], ptr[i + 1]):
            j = idx[p]
            if mark[j] != stamp:
                mark[j] = stamp
                stack[top] = j
                top += 1
    return np.sort(out[:n_out])


@numba.njit(cache=True, nogil=True)
def _forward_staged(Lp, Li, Lx, q_in, b, w):  # pragma: no cover
    """w[c] = L⁻¹ (P_r b) for each chunk c of columns."""
    m = w.shape[2]
    for ch in range(w.shape[0]):
        _gather_lower(Lp, Li, Lx, q_in, b, ch * m, w[ch])


@numba.njit(cache=True, nogil=True)
def _backward_rows(Up, Ui, Ux, dinv, rows, w, z):  # pragma: no cover
    """z = U⁻¹ w on ``rows`` (ascending, closed under U's pattern), in descending order.

    With the columns a multiple of 8 the rows go through :func:`_solve_row`, as in
    :func:`_upper`; otherwise the loop over the columns per nonzero repeats
    :func:`_upper`'s."""
    n_ch, n, m = w.shape
    if m % WIDTH == 0:
        for ch in range(n_ch):
            wf, zf = w[ch].reshape(-1), z[ch].reshape(-1)
            for t in range(len(rows) - 1, -1, -1):
                i = rows[t]
                _solve_row(Up, Ui, Ux, dinv[i], i, wf, zf, m, True)
        return
    for ch in range(n_ch):
        wc, zc = w[ch], z[ch]
        for t in range(len(rows) - 1, -1, -1):
            i = rows[t]
            for c in range(m):
                zc[i, c] = wc[i, c]
            for p in range(Up[i], Up[i + 1]):
                j = Ui[p]
                v = Ux[p]
                for c in range(m):
                    zc[i, c] -= v * zc[j, c]
            d = dinv[i]
            for c in range(m):
                zc[i, c] *= d


@numba.njit(cache=True, nogil=True)
def _read_rows(z, pos, cols, vals, out):  # pragma: no cover
    """out[d n_r + r] = Σ_j vals[d, r, j] z[pos[cols[r, j]]] (contact rows on z)."""
    n_ch, n, m = z.shape
    n_d, n_r, kp = vals.shape
    k = out.shape[1]
    for d in range(n_d):
        for r in range(n_r):
            o = d * n_r + r
            for c in range(k):
                out[o, c] = 0.0
            for j in range(kp):
                v = vals[d, r, j]
                if v == 0.0:
                    continue
                i = pos[cols[r, j]]
                for ch in range(n_ch):
                    c0 = ch * m
                    zc = z[ch]
                    for c in range(min(m, k - c0)):
                        out[o, c0 + c] += v * zc[i, c]


@numba.njit(cache=True, nogil=True)
def _subtract_spread(Lp, Li, Lx, rows, mark, stamp, pin, cols, vals0, mu, w, d):  # pragma: no cover
    """w ← w − L⁻¹ P_r Bᵀ μ, on ``rows`` (ascending: the rows Bᵀ μ reaches through L,
    marked ``stamp``); d is scratch."""
    n_ch, n, m = w.shape
    n_r, kp = cols.shape
    k = mu.shape[1]
    for ch in range(n_ch):
        dc = d[ch]
        for i in rows:
            for c in range(m):
                dc[i, c] = 0.0
    for r in range(n_r):                      # d = P_r Bᵀ μ
        for j in range(kp):
            v = vals0[r, j]
            if v == 0.0:
                continue
            i = pin[cols[r, j]]
            for ch in range(n_ch):
                c0 = ch * m
                dr = d[ch, i]
                for c in range(min(m, k - c0)):
                    dr[c] += v * mu[r, c0 + c]
    if m % WIDTH == 0:                        # the same in register tiles, on the
        size = 0                              # entries of L in the marks, as a CSR
        for i in rows:
            size += Lp[i + 1] - Lp[i]
        cp = np.empty(n + 1, np.int64)
        ci = np.empty(size, np.int64)
        cx = np.empty(size)
        q = t = 0
        for i in range(n):
            cp[i] = q
            if t < len(rows) and rows[t] == i:
                t += 1
                for p in range(Lp[i], Lp[i + 1]):
                    if mark[Li[p]] == stamp:
                        ci[q] = Li[p]
                        cx[q] = Lx[p]
                        q += 1
        cp[n] = q
        for ch in range(n_ch):
            dc, wc = d[ch], w[ch]
            df = dc.reshape(-1)
            for i in rows:
                _solve_row(cp, ci, cx, 1.0, i, df, df, m, False)
                for c in range(m):
                    wc[i, c] -= dc[i, c]
        return
    for ch in range(n_ch):                    # d ← L⁻¹ d on the rows, w ← w − d
        dc, wc = d[ch], w[ch]
        for i in rows:
            for p in range(Lp[i], Lp[i + 1]):
                j = Li[p]
                if mark[j] == stamp:
                    v = Lx[p]
                    for c in range(m):
                        dc[i, c] -= v * dc[j, c]
            for c in range(m):
                wc[i, c] -= dc[i, c]


@numba.njit(cache=True, nogil=True)
def _backward_staged(Up, Ui, Ux, dinv, q_out, w, x):  # pragma: no cover
    """x = P_c U⁻¹ w (w overwritten)."""
    m = w.shape[2]
    for ch in range(w.shape[0]):
        _upper_scatter(Up, Ui, Ux, dinv, q_out, w[ch], ch * m, x)


@numba.njit(cache=True, nogil=True)
def _lower_chunks(Lp, Li, Lx, w):  # pragma: no cover
    """w[c] ← L⁻¹ w[c] for each chunk c (the right-hand sides already in row order)."""
    for ch in range(w.shape[0]):
        _lower(Lp, Li, Lx, w[ch])


@numba.njit(cache=True, nogil=True)
def _add_rows(rows, values, w):  # pragma: no cover
    """w[:, rows[t]] += values[t] on the chunked layout (n_ch, n, m)."""
    n_ch, n, m = w.shape
    k = values.shape[1]
    for t in range(len(rows)):
        r = rows[t]
        for ch in range(n_ch):
            c0 = ch * m
            dst = w[ch, r]
            for c in range(min(m, k - c0)):
                dst[c] += values[t, c0 + c]


@numba.njit(cache=True, nogil=True)
def _backward_correct(Up, Ui, Ux, dinv, q_out, w, x, u, v, c_u, c_v):  # pragma: no cover
    """x = P_c U⁻¹ w (w overwritten), u += c_u x and v += c_v x as x is written, row by
    row; returns the sum of x."""
    n_ch, n, m = w.shape
    k = x.shape[1]
    for ch in range(n_ch):
        _upper(Up, Ui, Ux, dinv, w[ch])
    acc = np.zeros(m)                 # partial sums by column: the loop stays vectorised
    for i in range(n):
        dst = q_out[i]
        xr, ur, vr = x[dst], u[dst], v[dst]
        for ch in range(n_ch):
            c0 = ch * m
            src = w[ch, i]
            for c in range(min(m, k - c0)):
                y = src[c]
                xr[c0 + c] = y
                ur[c0 + c] += c_u * y
                vr[c0 + c] += c_v * y
                acc[c] += y
    return acc.sum()


class StagedSolve:
    """The two solves of a step with one factor: S⁻¹ g at the contact rows, then
    S⁻¹ (g − Bᵀ μ) in full (module section "staged solves").

    Made by :meth:`TriangularFactor.start`, which does the forward substitution of g, or
    by :meth:`TriangularFactor.begin`, whose caller writes g into the buffer in the
    factor's row order (:meth:`target`, :meth:`add_rows`) and then calls :meth:`forward`:
    the stepper's internal force goes there directly, with no copy of g.  It borrows the
    factor's scratch buffers: one staged solve at a time per factor (the next start or
    begin ends it), :meth:`read` then :meth:`finish`, once.

    Parameters
    ----------
    f : TriangularFactor
        The factor.
    b : ndarray (n, k) or None
        Right-hand sides, or None for a buffer the caller fills.
    k : int, optional
        Number of columns when b is None.
    """

    def __init__(self, f: "TriangularFactor", b: np.ndarray | None,
                 k: int | None = None) -> None:
        self.f = f
        k = b.shape[1] if b is not None else int(k)
        if k == 0:
            raise ValueError("StagedSolve needs at least one column")
        n_ch, m = _chunks(k)
        self.k = k
        f._generation += 1
        self._generation = f._generation
        self.w = f._buffer("w", (n_ch, f.n, m))
        #: the finite check's sum of the solution when :meth:`finish` corrected the states
        self.total = None
        if b is None:                 # the caller fills w (target, add_rows), then forward
            self._stage = "fill"
            return
        self._stage = "read"
        _forward_staged(*f._L, f._q_in, b, self.w)

    def target(self) -> tuple[np.ndarray, np.ndarray]:
        """Where the right-hand sides go: (rows, w) with row i of b in row ``rows[i]`` of
        w, columns in chunks (n_ch, n, m) (:func:`modaltsb.solvers.products.predict_internal`
        writes this layout).

        Returns
        -------
        tuple of ndarray
            (rows (n,) int64, w (n_ch, n, m) float64).
        """
        return self._fill("target")

    def _fill(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        if self._generation != self.f._generation or self._stage != "fill":
            raise RuntimeError(f"StagedSolve.{name}: only before forward, on a solve made "
                               "by TriangularFactor.begin")
        return self.f._pin, self.w

    def add_rows(self, idx: np.ndarray, values: np.ndarray) -> None:
        """b[idx] += values on the filled right-hand sides.

        Parameters
        ----------
        idx : ndarray of int (r,)
            Coordinates, distinct.
        values : ndarray (r, k)
            What to add (float64).
        """
        rows, w = self._fill("add_rows")
        idx = np.asarray(idx, dtype=np.int64)
        if values.shape != (len(idx), self.k) or (len(idx) and not (
                0 <= idx.min() and idx.max() < self.f.n)):
            raise ValueError(f"StagedSolve.add_rows: values of shape {(len(idx), self.k)} "
                             f"for coordinates 0 … {self.f.n - 1}; got {values.shape}")
        _add_rows(rows[idx], np.ascontiguousarray(values, dtype=float), w)

    def forward(self) -> "StagedSolve":
        """The forward substitution of the filled right-hand sides; then :meth:`read`.

        Returns
        -------
        StagedSolve
            Itself.
        """
        self._enter("fill", "read", "forward")
        _lower_chunks(*self.f._L, self.w)
        return self

    def _enter(self, stage: str, after: str, name: str | None = None) -> None:
        if self._generation != self.f._generation or self._stage != stage:
            raise RuntimeError(f"StagedSolve.{name or stage}: out of order (begin, fill and "
                               "forward, or start; then read, then finish, once; a later "
                               "start or begin on the same factor ends this one)")
        self._stage = after

    def read(self, rows) -> np.ndarray:
        """[B; B'; B''] S⁻¹ g: the contact rows applied to the first solve.

        Parameters
        ----------
        rows : ContactRows
            The step's contact rows (padded columns and values).

        Returns
        -------
        ndarray (3 n_r, k)
        """
        self._enter("read", "finish")
        f = self.f
        start = f._pos[np.unique(rows.cols[np.any(rows.vals != 0.0, axis=0)])]
        f._stamp += 1
        need = _reach(*f._U[:2], start, f._mark, f._stamp)
        z = f._buffer("z", self.w.shape)
        _backward_rows(*f._U, f._dinv, need, self.w, z)
        out = np.empty((3 * rows.n_r, self.k))
        _read_rows(z, f._pos, rows.cols, rows.vals, out)
        return out

    def finish(self, rows, mu: np.ndarray, out: np.ndarray | None = None,
               correct: tuple | None = None) -> np.ndarray:
        """S⁻¹ (g − Bᵀ μ) in full.

        Parameters
        ----------
        rows : ContactRows
            The step's contact rows.
        mu : ndarray (n_r, k)
            The contact unknowns.
        out : ndarray (n, k), optional
            Where to write the solution (C-ordered float64); a new array by default.
        correct : tuple, optional
            (u, v, c_u, c_v): the Newmark correctors u += c_u x, v += c_v x in the same
            pass as the solution's write (u, v C-ordered float64 of x's shape); the sum
            of x is then left in :attr:`total` for the finite check.

        Returns
        -------
        ndarray (n, k)
        """
        if np.iscomplexobj(mu):
            raise TypeError("StagedSolve.finish: real contact unknowns only")
        f = self.f
        shape = (f.n, self.k)
        for name, y in (("out", out),) + (() if correct is None else
                                          (("u", correct[0]), ("v", correct[1]))):
            if y is not None and (y.shape != shape or y.dtype != np.float64
                                  or not y.flags.c_contiguous):
                raise ValueError(f"StagedSolve.finish: {name} must be C-ordered float64 of "
                                 f"shape {shape}")
        self._enter("finish", "done")
        start = f._pin[np.unique(rows.cols[rows.vals[0] != 0.0])]
        f._stamp += 1
        reach = _reach(f._Lt[0], f._Lt[1], start, f._mark, f._stamp)
        d = f._buffer("z", self.w.shape)
        _subtract_spread(*f._L, reach, f._mark, f._stamp, f._pin, rows.cols, rows.vals[0],
                         np.ascontiguousarray(mu, dtype=float), self.w, d)
        x = np.empty(shape) if out is None else out
        if correct is None:
            _backward_staged(*f._U, f._dinv, f._q_out, self.w, x)
            return x
        u, v, c_u, c_v = correct
        self.total = _backward_correct(*f._U, f._dinv, f._q_out, self.w, x, u, v,
                                       float(c_u), float(c_v))
        return x
