"""Cached compliance of the rail DOFs that the wheels touch (docs/solver.md).

Shared by the sparse stepper (:mod:`~modaltsb.solvers.coupled`: D = R S⁻¹ Rᵀ and the
columns S⁻¹ Rᵀ of the effective matrix) and the modal one (:mod:`~modaltsb.solvers.modal`:
the static residual flexibility R K⁻¹ Rᵀ).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from modaltsb.interaction.contact import ContactReader, ContactRows

__all__ = ["Compliance"]


class Compliance:
    """Compliance of the rail DOFs that the wheels touch, for one factorised S.

    For every physical DOF d (global key) reached by a wheel it keeps the DOF-to-DOF
    compliance D[d, e] = R_d S⁻¹ R_eᵀ (R_d: the row of DOF d in q_s) and, when
    ``keep_columns``, the column w_d = S⁻¹ R_dᵀ.  A DOF enters when a wheel first reaches
    it, together with every DOF the wheels reach within the next ``ahead`` metres (one
    multi-column solve per batch instead of one solve per DOF), and leaves once the last
    wheel has passed.  With the contact coefficients C (B = C R, and C_h for
    [B; B'; B'']) the step needs G = C_h D Cᵀ and S⁻¹ Bᵀ μ = Wᵀ Cᵀ μ only.

    Parameters
    ----------
    lu : Factor
        The factorised S (``solve`` for many columns).
    reader : ContactReader
        The contact reader of the structure.
    n_s : int
        Structural coordinates.
    keep_columns : bool
        Keep the columns w_d (needed by :meth:`apply`, for many right-hand sides).
    ahead : float
        Look-ahead of a batch of new DOFs [m].
    """

    def __init__(self, lu, reader: ContactReader, n_s: int, keep_columns: bool = True,
                 ahead: float = 4.0) -> None:
        self.lu, self.reader, self.n_s = lu, reader, n_s
        self.ahead = float(ahead)
        self.slot_of = -np.ones(reader.n_keys, dtype=int)     # slot of each key, -1: none
        self.keys = np.zeros(0, dtype=int)                     # key of each slot
        self._Wt = np.zeros((64, n_s)) if keep_columns else None   # row j: w of slot j
        self._D = np.zeros((64, 64))
        self.R = sp.csc_matrix((n_s, 0))                       # column j: R_dᵀ of slot j
        self.n = 0

    def _add(self, keys: np.ndarray, x: np.ndarray | None = None) -> None:
        """Cache the DOFs of ``keys`` not cached yet, and those of the next ``ahead`` metres
        of the inputs at ``x`` with them."""
        k = np.unique(keys[keys >= 0])
        new = k[self.slot_of[k] < 0]
        if not new.size:
            return
        if x is not None and self.ahead > 0:
            more = self.reader.keys_between(x, x + self.ahead)
            new = np.union1d(new, more[self.slot_of[more] < 0])
        R = self.reader.dof_matrix(new)                        # (n_s, m)
        W = self.lu.solve(R.toarray(order="C"))
        base, m = self.n, len(new)
        n = base + m
        if n > self._D.shape[0]:
            cap = 2 * n
            D = np.zeros((cap, cap))
            D[:base, :base] = self._D[:base, :base]
            self._D = D
            if self._Wt is not None:
                grown = np.zeros((cap, self.n_s))
                grown[:base] = self._Wt[:base]
                self._Wt = grown
        self.R = sp.hstack([self.R, R], format="csc")
        block = np.asarray(self.R.T @ W)                       # (n, m): R_i S⁻¹ R_jᵀ
        self._D[:n, base:n] = block
        self._D[base:n, :n] = block.T                          # S is symmetric
        if self._Wt is not None:
            self._Wt[base:n] = W.T
        self.slot_of[new] = base + np.arange(m)
        self.keys = np.concatenate([self.keys, new])
        self.n = n

    def coefficients(self, rows: ContactRows):
        """(C, C_h, used): B = C R and [B; B'; B''] = C_h R on the cached slots ``used``
        that the rows touch (sparse, columns in the order of ``used``)."""
        self._add(rows.keys, rows.x)
        keys = rows.keys
        ok = keys >= 0
        slots = self.slot_of[np.where(ok, keys, 0)]
        used = np.unique(slots[ok])
        n_r, k = keys.shape
        if not used.size:                 # every input off the structure
            return sp.csr_matrix((n_r, 0)), sp.csr_matrix((3 * n_r, 0)), used
        pos = np.where(ok, np.searchsorted(used, slots), 0)
        data = np.where(ok, rows.coef, 0.0)
        ptr = np.arange(0, 3 * n_r * k + 1, k)
        C_h = sp.csr_matrix((data.reshape(-1), np.tile(pos, (3, 1)).reshape(-1), ptr),
                            shape=(3 * n_r, len(used)))
        C = sp.csr_matrix((data[0].reshape(-1), pos.reshape(-1), ptr[:n_r + 1]),
                          shape=(n_r, len(used)))
        return C, C_h, used

    def D_used(self, used: np.ndarray) -> np.ndarray:
        """D on the slots ``used``, (n_used, n_used) (one flat gather)."""
        cap = self._D.shape[1]
        return self._D.reshape(-1).take(used[:, None] * cap + used[None, :])

    def G(self, C, C_h, used) -> np.ndarray:
        """[B; B'; B''] S⁻¹ Bᵀ = C_h D Cᵀ, shape (3 n_r, n_r)."""
        CD = np.asarray(C @ self.D_used(used))                # (n_r, n_used); D symmetric
        return np.asarray(C_h @ CD.T)

    def apply(self, C, used, mu: np.ndarray) -> np.ndarray:
        """S⁻¹ Bᵀ μ = Wᵀ (Cᵀ μ), shape (n_s, n_col)."""
        c = np.asarray(C.T @ mu)                               # (n_used, n_col)
        W = self._Wt[used]
        if np.iscomplexobj(c):
            return W.T @ c.real + 1j * (W.T @ c.imag)
        return W.T @ c

    def forget(self, x_min: float) -> None:
        """Drop the slots of nodes behind x_min [m] (every wheel has passed them)."""
        if not self.n:
            return
        keep = self.reader.key_x[self.keys] >= x_min
        if keep.all():
            return
        idx = np.flatnonzero(keep)
        m = len(idx)
        self._D[:m, :m] = self._D[np.ix_(idx, idx)]
        if self._Wt is not None:
            self._Wt[:m] = self._Wt[idx]
        self.R = self.R[:, idx]
        self.slot_of[self.keys[~keep]] = -1
        self.keys = self.keys[idx]
        self.slot_of[self.keys] = np.arange(m)
        self.n = m
