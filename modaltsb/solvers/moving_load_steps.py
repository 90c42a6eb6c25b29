"""The moving-load time loop on a sparse structure, compiled (numba).

A moving-load step on the FE structure (:mod:`modaltsb.solvers.moving_load`) is a few
vector updates, products with C and K, an optional one with M and one solve with the
factor of S.  On the 576 DOFs of the default bridge without track the arithmetic is
microseconds and the Python and SciPy call overhead of a step (about 75 µs) was the cost:
HSLM-A1 over the nine spans took 1.3 s for 16 801 steps.  :meth:`CompiledSteps.run` runs a chunk of
steps in one compiled call, with the factor's substitutions of
:mod:`modaltsb.solvers.triangular`.  It computes the same recursion as the Python loop
(separate C and K products and SuperLU's factor instead of one [C K] product and CHOLMOD:
equal to round-off, not bit for bit).
"""

from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp

from modaltsb.solvers.triangular import TriangularFactor, _lower, _lower1, _upper, _upper1

__all__ = ["CompiledSteps"]


@numba.njit(cache=True, nogil=True)
def _run(Fw, gam, u, v, a, coef, Cp, Ci, Cx, Kp, Ki, Kx, Mp, Mi, Mx, Lp, Li, Lx, Up, Ui, Ux,
         dinv, q_in, q_out, U, Acc):  # pragma: no cover
    """Advance u, v, a (n, k) in place over the n_t loads of Fw (n_t, n); the states of
    each step go to U[t], Acc[t].  coef = (c_uv, c_ua, c_va, α_f, α_m, β Δt², γ Δt)."""
    c_uv, c_ua, c_va, af, am, bu, bv = coef
    n, k = u.shape
    up = np.empty((n, k))
    vp = np.empty((n, k))
    uw = np.empty((n, k))
    vw = np.empty((n, k))
    w = np.empty((n, k))
    for t in range(Fw.shape[0]):
        for i in range(n):
            for c in range(k):
                up[i, c] = u[i, c] + c_uv * v[i, c] + c_ua * a[i, c]
                vp[i, c] = v[i, c] + c_va * a[i, c]
                uw[i, c] = af * u[i, c] + (1.0 - af) * up[i, c] if af else up[i, c]
                vw[i, c] = af * v[i, c] + (1.0 - af) * vp[i, c] if af else vp[i, c]
        for i in range(n):                     # w = P_r g, g = F γ − C v_w − K u_w − α_m M a
            r = q_in[i]
            for c in range(k):
                s = Fw[t, r] * gam[c]
                for p in range(Cp[r], Cp[r + 1]):
                    s -= Cx[p] * vw[Ci[p], c]
                for p in range(Kp[r], Kp[r + 1]):
                    s -= Kx[p] * uw[Ki[p], c]
                if am:
                    for p in range(Mp[r], Mp[r + 1]):
                        s -= am * Mx[p] * a[Mi[p], c]
                w[i, c] = s
        if k == 1:                             # one column: scalar recurrences
            _lower1(Lp, Li, Lx, w[:, 0])
            _upper1(Up, Ui, Ux, dinv, w[:, 0])
        else:
            _lower(Lp, Li, Lx, w)
            _upper(Up, Ui, Ux, dinv, w)
        for i in range(n):
            r = q_out[i]
            for c in range(k):
                a[r, c] = w[i, c]
        for i in range(n):
            for c in range(k):
                u[i, c] = up[i, c] + bu * a[i, c]
                v[i, c] = vp[i, c] + bv * a[i, c]
                U[t, i, c] = u[i, c]
                Acc[t, i, c] = a[i, c]


class CompiledSteps:
    """The moving-load recursion on sparse M, C, K with S's triangular factor.

    Parameters
    ----------
    M, C, K : scipy.sparse matrix (n, n)
        Structural matrices.
    factor : TriangularFactor
        The factor of S = c_m M + c_c C + c_k K.
    coef : tuple of float
        (c_uv, c_ua, c_va, α_f, α_m, β Δt², γ Δt): the predictor coefficients of
        :func:`~modaltsb.solvers.system.predictor_coefficients`, the scheme's α_f and α_m
        and the corrector weights.
    """

    def __init__(self, M, C, K, factor: TriangularFactor, coef: tuple) -> None:
        self._CKM = []
        for X in (C, K, M):
            X = sp.csr_matrix(X, dtype=float, copy=True)    # sorted here, not the caller's
            X.sort_indices()
            self._CKM += [X.indptr, X.indices, X.data]
        self._factor = factor
        self._coef = np.asarray(coef, dtype=float)

    def run(self, Fw: np.ndarray, gam: np.ndarray, u: np.ndarray, v: np.ndarray,
            a: np.ndarray):
        """Advance the state (u, v, a updated in place) over a chunk of steps.

        Parameters
        ----------
        Fw : ndarray (n_t, n)
            The load vector at each step's weighted time [N].
        gam : ndarray (k,)
            The columns' load factors γ.
        u, v, a : ndarray (n, k)
            The state before the chunk (float64, C-ordered); overwritten by the state after.

        Returns
        -------
        U, Acc : ndarray (n_t, n, k)
            Displacements and accelerations after each step.
        """
        f = self._factor
        n_t = Fw.shape[0]
        U = np.empty((n_t,) + u.shape)
        Acc = np.empty_like(U)
        _run(np.ascontiguousarray(Fw, dtype=float), np.asarray(gam, dtype=float), u, v, a,
             self._coef, *self._CKM, *f._L, *f._U, f._dinv, f._q_in, f._q_out,
             U, Acc)
        return U, Acc
