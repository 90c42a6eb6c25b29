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

#: Element DOFs of a contact row (two nodes × six).
_K = 12


class Compliance:
    """Compliance of the rail DOFs that the wheels touch, for one factorised S.

    For every physical DOF d (global key) reached by a wheel it keeps the DOF-to-DOF
    compliance D[d, e] = R_d S⁻¹ R_eᵀ (R_d: the row of DOF d in q_s).  A DOF enters when
    a wheel first reaches it, together with every DOF the wheels reach within the next
    ``ahead`` metres (one multi-column solve per batch instead of one solve per DOF), and
    leaves once the last wheel has passed.  With the contact coefficients C (B = C R, and
    C_h for [B; B'; B'']) the step needs G = C_h D Cᵀ from it.  The columns S⁻¹ R_dᵀ are
    not kept: the stepper's second solve S⁻¹ (g − Bᵀ μ) costs less than applying them for
    any number of right-hand sides (measured, docs/performance.md), and they would hold
    n_s × 3 000 numbers under the default train.

    With the active window (:mod:`modaltsb.solvers.window`) the stepper hands the cache
    each new range's factor (``lu``); the entries already cached keep the factor they were
    formed with.  A range reaches ``analysis.window_m`` past every wheel, and S⁻¹ of a load
    at the rail decays to 4e-8 of its peak at 10 m and below 1e-15 at 40 m (default
    model, docs/performance.md), so the entries differ by less than their round-off
    (4.5e-18 of their max at 20 and 40 m, ``tests/test_window.py``).

    Parameters
    ----------
    lu : Factor
        The factorised S (``solve`` for many columns).
    reader : ContactReader
        The contact reader of the structure.
    n_s : int
        Structural coordinates.
    ahead : float
        Look-ahead of a batch of new DOFs [m].
    """

    #: Compact the cache once this fraction of its slots is behind the train.
    compact_fraction = 1.0 / 3.0

    def __init__(self, lu, reader: ContactReader, n_s: int, ahead: float = 4.0) -> None:
        self.lu, self.reader, self.n_s = lu, reader, n_s
        self.ahead = float(ahead)
        self.slot_of = -np.ones(reader.n_keys, dtype=int)     # slot of each key, -1: none
        self.keys = np.zeros(0, dtype=int)                     # key of each slot
        self._D = np.zeros((64, 64))
        self.R = sp.csc_matrix((n_s, 0))                       # column j: R_dᵀ of slot j
        self.n = 0
        self._group = None        # group of each input (inputs that read one element)
        self._layout = None       # slot of each layout position (-1: absent DOF)
        self._Dw = None           # D on the layout
        self._pos = self._ptr = None    # layout column and row pointers of C_h (fixed)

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
        self.R = sp.hstack([self.R, R], format="csc")
        block = np.asarray(self.R.T @ W)                       # (n, m): R_i S⁻¹ R_jᵀ
        self._D[:n, base:n] = block
        self._D[base:n, :n] = block.T                          # S is symmetric
        self.slot_of[new] = base + np.arange(m)
        self.keys = np.concatenate([self.keys, new])
        self.n = n

    def coefficients(self, rows: ContactRows) -> np.ndarray:
        """The contact coefficients by group on the layout of this step, (3, n_g, R, k).

        The inputs that read one element (the vertical and lateral input of a wheel) form
        a group, fixed for the run; group g owns positions k g … k g + k − 1 of the layout,
        the slots of the k element DOFs that some input reads (10 of 12 on a rail: never
        the axial ux; -1: absent), and its inputs are its ranks 0 … R − 1 (padded with
        zero rows).  Entry [dv, g, r, j] is the coefficient of layout position k g + j in
        the row of derivative dv of input r of group g, so that
        B = C R and [B; B'; B''] = C_h R with C, C_h block-diagonal by group.
        :meth:`_refresh` keeps D on the layout from step to step, gathering only the rows
        of the groups whose element changed."""
        keys = rows.keys
        live = keys[keys >= 0]
        if live.size and (self.slot_of[live] < 0).any():
            self._add(keys, rows.x)
        if self._group is None:
            self._groups(rows)
        member = self._member                                   # (n_g, R), n_r: padding
        used = self._used
        kp = np.concatenate([keys[:, used], -np.ones((1, len(used)), dtype=int)])
        gk = kp[member].max(axis=1)                             # the element's keys
        layout = np.where(gk >= 0, self.slot_of[np.maximum(gk, 0)], -1).reshape(-1)
        self._refresh(layout)
        data = np.where(keys >= 0, rows.coef, 0.0)[:, :, used]
        data = np.concatenate([data, np.zeros((3, 1, len(used)))], axis=1)
        return data[:, member]

    def _groups(self, rows: ContactRows) -> None:
        """Group the inputs that read one element (same member, same position: fixed for
        the run)."""
        ident = np.stack([self.reader._member_id.astype(float), rows.x], 1)
        _, group = np.unique(ident, axis=0, return_inverse=True)
        self._group = group.reshape(-1)
        n_r = len(self._group)
        n_g = int(self._group.max()) + 1
        order = np.argsort(self._group, kind="stable")
        size = np.bincount(self._group, minlength=n_g)
        start = np.concatenate([[0], np.cumsum(size)[:-1]])
        rank = np.empty(n_r, dtype=int)
        rank[order] = np.arange(n_r) - np.repeat(start, size)
        self._rank = rank
        self._member = np.full((n_g, int(size.max())), n_r)     # n_r: the zero padding row
        self._member[self._group, rank] = np.arange(n_r)
        # element DOF positions that some input reads (not the axial ux of a rail)
        self._used = np.flatnonzero(self.reader.touched_positions())
        k = len(self._used)
        self._layout = -2 * np.ones(k * n_g, dtype=int)         # all groups to refresh
        self._Dw = np.zeros((k * n_g, k * n_g))

    def _refresh(self, layout: np.ndarray) -> None:
        """Update D on the layout: the rows and columns of the groups whose slots changed."""
        k = len(self._used)
        changed = np.any((layout != self._layout).reshape(-1, k), axis=1)
        if not changed.any():
            return
        P = np.flatnonzero(np.repeat(changed, k))
        cap = self._D.shape[1]
        lay = np.maximum(layout, 0)
        rows = self._D.reshape(-1).take(lay[P][:, None] * cap + lay[None, :])
        rows *= (layout[P] >= 0)[:, None] & (layout >= 0)[None, :]
        self._Dw[P, :] = rows
        self._Dw[:, P] = rows.T                                 # D is symmetric
        self._layout = layout

    def G(self, cg: np.ndarray) -> np.ndarray:
        """[B; B'; B''] S⁻¹ Bᵀ = C_h D Cᵀ on the layout of the last :meth:`coefficients`
        call, shape (3 n_r, n_r); by group blocks (batched products of 12-wide blocks)."""
        n_g, R, k = cg.shape[1:]
        n_r = len(self._group)
        D4 = self._Dw.reshape(n_g, k, k * n_g)
        CD = np.matmul(cg[0], D4)                               # (n_g, R, n_L): rows C D
        CDi = CD[self._group, self._rank].reshape(n_r, n_g, k)  # by input
        Ch = cg.transpose(1, 0, 2, 3).reshape(n_g, 3 * R, k)    # rows (dv, r) of group g
        out = np.matmul(Ch, CDi.transpose(1, 2, 0))             # (n_g, 3R, n_r)
        out = out.reshape(n_g, 3, R, n_r)[self._group, :, self._rank]   # (n_r, 3, n_r)
        return out.transpose(1, 0, 2).reshape(3 * n_r, n_r)

    def forget(self, x_min: float) -> None:
        """Drop the slots of nodes behind x_min [m] (every wheel has passed them).

        The cache is compacted only once the fraction :attr:`compact_fraction` of its
        slots is behind x_min (a compaction copies the n × n block of D)."""
        if not self.n:
            return
        keep = self.reader.key_x[self.keys] >= x_min
        dead = len(keep) - int(np.count_nonzero(keep))
        if dead == 0 or dead < self.compact_fraction * len(keep):
            return
        idx = np.flatnonzero(keep)
        m = len(idx)
        self._D[:m, :m] = self._D[np.ix_(idx, idx)]
        self.R = self.R[:, idx]
        self.slot_of[self.keys[~keep]] = -1
        if self._layout is not None:
            self._layout = np.full_like(self._layout, -2)      # slots relabelled: refresh
        self.keys = self.keys[idx]
        self.slot_of[self.keys] = np.arange(m)
        self.n = m
