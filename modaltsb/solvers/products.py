"""The structural internal force of many columns, −(w_u K u + w_v C v), in one pass.

Every step of the sparse stepper forms K u and C v for all its columns.  Two SciPy products
and the sums write three state-sized arrays and read two more; the compiled kernel below
walks the rows of K and C once, accumulates each output row in a buffer of one row, and
writes it once.  On the symmetric mirror half of the default FE model (9 566 rows, 62 638
entries in K, 62 800 in C) with 401 real columns it takes 15 ms against 36 ms for
``-(K @ u) - (C @ v)`` (one thread; docs/performance.md).
"""

from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp

from modaltsb.solvers.simd import store8, tile1, tile4, zero8
from modaltsb.solvers.system import spmm

__all__ = ["internal_force", "predict_in_place", "predict_internal", "correct_in_place"]


@numba.njit(cache=True, nogil=True)
def _internal(Kp, Ki, Kx, wu, u, Cp, Ci, Cx, wv, v, out):  # pragma: no cover
    """out = −(wu K u + wv C v) by rows (CSR K and C; wv = 0 skips C)."""
    n, k = u.shape
    acc = np.empty(k)
    for i in range(n):
        for c in range(k):
            acc[c] = 0.0
        for p in range(Kp[i], Kp[i + 1]):
            j = Ki[p]
            a = wu * Kx[p]
            for c in range(k):
                acc[c] -= a * u[j, c]
        if wv != 0.0:
            for p in range(Cp[i], Cp[i + 1]):
                j = Ci[p]
                a = wv * Cx[p]
                for c in range(k):
                    acc[c] -= a * v[j, c]
        for c in range(k):
            out[i, c] = acc[c]


@numba.njit(cache=True, nogil=True)
def _predict_internal(Kp, Ki, Kx, Cp, Ci, Cx, u, v, a, c_uv, c_ua, c_va, rows,
                      w):  # pragma: no cover
    """u, v ← the predictors, −(K u + C v) of the predicted states into w, in one sweep.

    Row p is predicted just before the first row of K or C that reads it, so the rows the
    product reads are recent in the cache instead of a second pass over the states.  Row
    i of the result goes to row ``rows[i]`` of w, held in chunks of columns (n_ch, n, m):
    columns c0 … c0 + m − 1 in w[c0 // m] (the staged solves' layout,
    :mod:`modaltsb.solvers.triangular`; padding columns past k are set to 0).  A plain
    (n, k) result is w of one chunk with rows = 0 … n − 1.  Each row's columns are summed
    in register tiles of 32 and 8 columns (:mod:`modaltsb.solvers.simd`), the rest one by
    one: the sums of a loop over the columns per nonzero, bit for bit."""
    n, k = u.shape
    n_ch, _, m = w.shape
    fu, fv, fw = u.reshape(-1), v.reshape(-1), w.reshape(-1)
    done = 0                          # rows predicted: 0 … done − 1
    for i in range(n):
        last = -1
        for q in range(Kp[i], Kp[i + 1]):
            last = max(last, Ki[q])
        for q in range(Cp[i], Cp[i + 1]):
            last = max(last, Ci[q])
        while done <= last:
            _predict(u[done], v[done], a[done], c_uv, c_ua, c_va)
            done += 1
        k0, k1, q0, q1 = Kp[i], Kp[i + 1], Cp[i], Cp[i + 1]
        for ch in range(n_ch):       # row i's columns of each chunk, in register tiles
            c0 = ch * m
            mm = min(m, k - c0)
            out = (ch * n + rows[i]) * m
            t = 0
            while t + 32 <= mm:
                z = zero8()
                s0, s1, s2, s3 = tile4(z, z, z, z, Ki, Kx, k0, k1, fu, k, c0 + t)
                s0, s1, s2, s3 = tile4(s0, s1, s2, s3, Ci, Cx, q0, q1, fv, k, c0 + t)
                store8(fw, out + t, s0)
                store8(fw, out + t + 8, s1)
                store8(fw, out + t + 16, s2)
                store8(fw, out + t + 24, s3)
                t += 32
            while t + 8 <= mm:
                s0 = tile1(zero8(), Ki, Kx, k0, k1, fu, k, c0 + t)
                store8(fw, out + t, tile1(s0, Ci, Cx, q0, q1, fv, k, c0 + t))
                t += 8
            while t < mm:
                acc = 0.0
                for q in range(k0, k1):
                    acc -= Kx[q] * fu[Ki[q] * k + c0 + t]
                for q in range(q0, q1):
                    acc -= Cx[q] * fv[Ci[q] * k + c0 + t]
                fw[out + t] = acc
                t += 1
            while t < m:
                fw[out + t] = 0.0
                t += 1
    while done < n:
        _predict(u[done], v[done], a[done], c_uv, c_ua, c_va)
        done += 1


def predict_internal(K, C, u: np.ndarray, v: np.ndarray, a: np.ndarray, c_uv: float,
                     c_ua: float, c_va: float, into: tuple | None = None) -> np.ndarray | None:
    """The Newmark predictors in place and then −(K u + C v) of the predicted states.

    One compiled sweep for many columns: each row is predicted just before the first row
    of K or C that reads it, so the product finds it in the cache (about 16 against 20 ms
    for the symmetric half of the default model with 401 columns; docs/performance.md).
    The numbers equal :func:`predict_in_place` followed by :func:`internal_force`.

    Parameters
    ----------
    K, C : sparse or dense matrix (n, n)
        Stiffness and damping.
    u, v, a : ndarray (n, k)
        Displacement, velocity and acceleration; u and v become the predictors.
    c_uv, c_ua, c_va : float
        Predictor coefficients (:func:`modaltsb.solvers.system.predictor_coefficients`).
    into : tuple, optional
        (rows, w): write row i of the result into row ``rows[i]`` of w, held in chunks of
        columns (n_ch, n, m) (a staged solve's buffer,
        :meth:`modaltsb.solvers.triangular.StagedSolve.target`) instead of a new array.

    Returns
    -------
    ndarray (n, k) or None
        −(K u + C v), a new array; None with ``into``.
    """
    fits = (_fits(K, u) and _fits(C, v) and v.shape == u.shape and a.shape == u.shape
            and a.dtype == np.float64 and a.flags.c_contiguous)
    if into is not None:             # the compiled writer does not check bounds
        rows, w = into
        n, k = u.shape
        if (w.ndim != 3 or w.dtype != np.float64 or not w.flags.c_contiguous
                or w.shape[1] != n or w.shape[0] * w.shape[2] < k or rows.shape != (n,)):
            raise ValueError(f"predict_internal: into must be (rows of shape ({n},), a "
                             f"C-ordered float64 w of shape (n_ch, {n}, m) with n_ch m ≥ {k})")
    if fits:
        if into is None:
            out = np.empty_like(u)
            rows, w = np.arange(u.shape[0]), out.reshape((1,) + out.shape)
        else:
            out, (rows, w) = None, into
        _predict_internal(K.indptr, K.indices, K.data, C.indptr, C.indices, C.data, u, v, a,
                          float(c_uv), float(c_ua), float(c_va), rows, w)
        return out
    predict_in_place(u, v, a, c_uv, c_ua, c_va)
    out = internal_force(K, C, 1.0, u, 1.0, v)
    if into is None:
        return out
    rows, w = into                   # the layout of the compiled kernel, by NumPy
    m = w.shape[2]
    for ch in range(w.shape[0]):
        part = out[:, ch * m:(ch + 1) * m]
        w[ch, rows, :part.shape[1]] = part
        w[ch, :, part.shape[1]:] = 0.0
    return None


def _fits(A, x) -> bool:
    return (sp.isspmatrix_csr(A) and A.dtype == np.float64 and x.ndim == 2
            and x.dtype == np.float64 and x.flags.c_contiguous and x.shape[1] > 1)


def internal_force(K, C, wu: float, u: np.ndarray, wv: float, v: np.ndarray) -> np.ndarray:
    """−(wu K u + wv C v), with no product formed for a zero weight.

    Parameters
    ----------
    K, C : sparse or dense matrix (n, n)
        Stiffness and damping.
    wu, wv : float
        Weights (1 in a step; wv = 0 for the static start).
    u, v : ndarray (n,) or (n, k)
        Displacement and velocity columns (real or complex).

    Returns
    -------
    ndarray
        Of u's shape; a new array.
    """
    if wu and _fits(K, u) and (not wv or (_fits(C, v) and v.shape == u.shape)):
        out = np.empty_like(u)
        Cm = C if wv else K                        # unused when wv = 0
        _internal(K.indptr, K.indices, K.data, float(wu), u, Cm.indptr, Cm.indices,
                  Cm.data, float(wv), v if wv else u, out)
        return out
    out = -wu * spmm(K, u) if wu else np.zeros_like(u)
    if wv:
        out -= wv * spmm(C, v)
    return out


@numba.njit(cache=True, nogil=True)
def _predict(u, v, a, c_uv, c_ua, c_va):  # pragma: no cover
    """u += c_uv v + c_ua a, v += c_va a, in one pass (flat arrays)."""
    for i in range(u.shape[0]):
        ai = a[i]
        vi = v[i]
        u[i] += c_uv * vi + c_ua * ai
        v[i] = vi + c_va * ai


@numba.njit(cache=True, nogil=True)
def _correct(u, v, a, c_u, c_v):  # pragma: no cover
    """u += c_u a, v += c_v a, in one pass (flat arrays)."""
    for i in range(u.shape[0]):
        ai = a[i]
        u[i] += c_u * ai
        v[i] += c_v * ai


def _flat(*xs) -> tuple | None:
    """The arrays as flat views when all are C-ordered of one float64 or complex128
    dtype and shape, else None."""
    x0 = xs[0]
    if x0.dtype not in (np.float64, np.complex128) or any(
            x.dtype != x0.dtype or x.shape != x0.shape or not x.flags.c_contiguous
            for x in xs):
        return None
    return tuple(x.reshape(-1) for x in xs)


def predict_in_place(u: np.ndarray, v: np.ndarray, a: np.ndarray, c_uv: float,
                     c_ua: float, c_va: float) -> None:
    """The Newmark predictors in place: u ← u + c_uv v + c_ua a, v ← v + c_va a.

    One compiled pass over the three states instead of three BLAS axpy (docs/performance.md).

    Parameters
    ----------
    u, v, a : ndarray
        Displacement, velocity and acceleration (same shape and dtype); u and v updated.
    c_uv, c_ua, c_va : float
        Coefficients (:func:`modaltsb.solvers.system.predictor_coefficients`).
    """
    flat = _flat(u, v, a)
    if flat is None:
        u += c_uv * v + c_ua * a
        v += c_va * a
    else:
        _predict(*flat, float(c_uv), float(c_ua), float(c_va))


def correct_in_place(u: np.ndarray, v: np.ndarray, a: np.ndarray, c_u: float,
                     c_v: float) -> None:
    """The Newmark correctors in place: u ← u + c_u a, v ← v + c_v a, in one pass.

    Parameters
    ----------
    u, v : ndarray
        Predicted displacement and velocity, updated.
    a : ndarray
        The new acceleration (same shape and dtype).
    c_u, c_v : float
        β Δt² and γ Δt.
    """
    flat = _flat(u, v, a)
    if flat is None:
        u += c_u * a
        v += c_v * a
    else:
        _correct(*flat, float(c_u), float(c_v))
