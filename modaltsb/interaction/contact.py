"""Moving wheel–rail contact points read through the (reduced) structure.

Every rail input of the train (one per wheel and direction, :mod:`modaltsb.vehicle.train`)
reads one motion row of a point on a structural member: the rail head of its rail
(``track.kind = "slab"``: offset (0, 0, h_r) from the rail axis, so the lateral row is
u_y − h_r θ_x, MODEL.md §3), or the deck top above the girder axis at y = ±rail_half_gauge
(``track.kind = "none"``).  Positions off the modelled structure read a rigid ground (zero)
for ``"none"`` (the approaches are rigid there); for ``"slab"`` they are an error, checked
before a run starts.

For inputs at positions x_i the contact rows are

    r_e = B q,   dr_e/dx = B' q,   d²r_e/dx² = B'' q,

from the elements' Hermite shape functions N, N', N''
(:func:`~modaltsb.structure.beam3d.point_matrix`)
times the component transformation T.  They are returned as the element DOFs touched by each
input with their coefficients, so that a solver can also combine cached per-DOF quantities.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from functools import cached_property

import numba
import numpy as np
import scipy.sparse as sp

from modaltsb.errors import ModelError
from modaltsb.reduction.synthesis import Structure
from modaltsb.structure import beam3d
from modaltsb.structure.builder import levels

__all__ = ["ContactRows", "ContactReader"]

_ROW = {"Z": 2, "Y": 1}


@numba.njit(cache=True, nogil=True)
def _read_columns(u, cols, vals, first, count, out):  # pragma: no cover
    """out[d n_r + r] = Σ_j vals[first + d, r, j] u[cols[r, j]] for d < count: each state
    row a row reads is loaded once for all its derivatives (no gathered copy)."""
    n_r, kp = cols.shape
    k = u.shape[1]
    for d in range(count):
        for r in range(n_r):
            for c in range(k):
                out[d * n_r + r, c] = 0.0
    for r in range(n_r):
        for j in range(kp):
            i = cols[r, j]
            for d in range(count):
                w = vals[first + d, r, j]
                if w != 0.0:
                    o = d * n_r + r
                    for c in range(k):
                        out[o, c] += w * u[i, c]


@dataclass(frozen=True, eq=False)
class ContactRows:
    """Contact rows at one instant.

    Every row is stored with a fixed number k of entries (``cols``, ``vals``; padded with
    zero values on column 0), so that the rows are applied to a state by one gather and
    one small contraction (:meth:`read`) and their transpose by one ``bincount``
    (:meth:`spread`), with no sparse matrix built per step; a row with a duplicate column
    sums its entries.  The sparse matrices (``Bh``, ``B``, ``B01``, …) are built only when
    asked for.  Rows through a dense basis (system modes) are given as ``dense`` instead.

    Attributes
    ----------
    keys : ndarray of int, shape (n_r, 12)
        Global key of each element DOF touched by each input (-1: none).
    coef : ndarray, shape (3, n_r, 12)
        Coefficients of the physical DOF rows for derivative 0, 1, 2.
    x : ndarray, shape (n_r,)
        Positions of the inputs [m].
    cols : ndarray of int, shape (n_r, k), or None
        Structural coordinate of each entry of each input's row.
    vals : ndarray, shape (3, n_r, k), or None
        Its value in the rows of r_e, dr_e/dx, d²r_e/dx².
    n_q : int
        Number of structural coordinates.
    dense : ndarray (3 n_r, n_q), optional
        [B; B'; B''] as a dense array (instead of ``cols`` and ``vals``).
    """

    keys: np.ndarray
    coef: np.ndarray
    x: np.ndarray
    cols: np.ndarray | None
    vals: np.ndarray | None
    n_q: int
    dense: np.ndarray | None = None

    @property
    def n_r(self) -> int:
        return self.keys.shape[0]

    @cached_property
    def Bh(self):
        """[B; B'; B''] on the structural coordinates, shape (3 n_r, n_q): rows of r_e,
        dr_e/dx, d²r_e/dx² (CSR)."""
        if self.dense is not None:
            return sp.csr_matrix(self.dense)
        n_r, k = self.cols.shape
        return sp.csr_matrix((self.vals.reshape(-1), np.tile(self.cols, (3, 1)).reshape(-1),
                              np.arange(0, 3 * n_r * k + 1, k)), shape=(3 * n_r, self.n_q))

    @cached_property
    def B(self) -> sp.csr_matrix:
        """Rows of r_e = B q, shape (n_r, n_q)."""
        return self._rows(0, 1)

    @cached_property
    def B1(self) -> sp.csr_matrix:
        """Rows of dr_e/dx = B' q."""
        return self._rows(1, 1)

    @cached_property
    def B2(self) -> sp.csr_matrix:
        """Rows of d²r_e/dx² = B'' q."""
        return self._rows(2, 1)

    @cached_property
    def B01(self) -> sp.csr_matrix:
        """[B; B'], shape (2 n_r, n_q)."""
        return self._rows(0, 2)

    def _rows(self, dv: int, n_blocks: int) -> sp.csr_matrix:
        """Rows of derivatives dv … dv + n_blocks − 1 (views of Bh's arrays)."""
        n, A = self.n_r, self.Bh
        lo, hi = A.indptr[dv * n], A.indptr[(dv + n_blocks) * n]
        return sp.csr_matrix((A.data[lo:hi], A.indices[lo:hi],
                              A.indptr[dv * n:(dv + n_blocks) * n + 1] - lo),
                             shape=(n * n_blocks, A.shape[1]))

    def read(self, u: np.ndarray, first: int = 0, count: int = 3) -> np.ndarray:
        """The rows of derivatives ``first`` … ``first + count − 1`` applied to u.

        Parameters
        ----------
        u : ndarray (n_q,) or (n_q, n_col)
            Structural state (real or complex).
        first, count : int
            First derivative (0, 1, 2) and number of derivative blocks.

        Returns
        -------
        ndarray (count n_r,) or (count n_r, n_col)
            e.g. [B u; B' u; B'' u] for first = 0, count = 3.
        """
        n = self.n_r
        if self.dense is not None:
            return self.dense[first * n:(first + count) * n] @ u
        if (u.ndim == 2 and u.shape[1] > 4 and u.dtype == np.float64
                and u.flags.c_contiguous and self.vals.dtype == np.float64):
            out = np.empty((count * n, u.shape[1]))           # many columns: compiled
            _read_columns(u, self.cols, self.vals, first, count, out)
            return out
        g = u[self.cols]                                      # (n_r, k[, n_col])
        v = self.vals[first:first + count]
        if u.ndim == 1:
            return np.einsum("dik,ik->di", v, g).reshape(count * n)
        if u.shape[1] == 1:
            return np.einsum("dik,ik->di", v, g[..., 0]).reshape(count * n, 1)
        out = np.matmul(v.transpose(1, 0, 2), g)              # (n_r, count, n_col)
        return out.transpose(1, 0, 2).reshape(count * n, u.shape[1])

    def spread(self, F: np.ndarray) -> np.ndarray:
        """Bᵀ F: the generalised forces of input forces F.

        Parameters
        ----------
        F : ndarray (n_r,) or (n_r, n_col)
            Force at each input along its row [N] (real or complex).

        Returns
        -------
        ndarray (n_q,) or (n_q, n_col)
        """
        if self.dense is not None:
            return self.dense[:self.n_r].T @ F
        if F.ndim == 2 and F.shape[1] > 4:
            return self.B.T @ F
        if np.iscomplexobj(F):
            return self.spread(F.real) + 1j * self.spread(F.imag)
        idx = self.cols.reshape(-1)
        w = self.vals[0]
        if F.ndim == 1:
            return np.bincount(idx, (w * F[:, None]).reshape(-1), minlength=self.n_q)
        return np.stack([np.bincount(idx, (w * F[:, j, None]).reshape(-1),
                                     minlength=self.n_q) for j in range(F.shape[1])], 1)


    def spread_add(self, F: np.ndarray, out: np.ndarray, scale: float = 1.0) -> np.ndarray:
        """out += scale · Bᵀ F in place, touching only the coordinates the rows read.

        Parameters
        ----------
        F : ndarray (n_r, n_col)
            Force at each input along its row [N].
        out : ndarray (n_q, n_col)
            Generalised forces to add to (same dtype kind as F or wider).
        scale : float
            Factor on Bᵀ F.

        Returns
        -------
        ndarray
            ``out``.
        """
        if self.dense is not None or F.ndim != 2 or F.shape[1] <= 4:
            out += scale * self.spread(F)                 # few columns: bincount rows
            return out
        touched, values = self.spread_rows(F, scale)
        out[touched] += values
        return out

    def spread_rows(self, F: np.ndarray, scale: float = 1.0) -> tuple:
        """scale · Bᵀ F on the coordinates the rows read only (sparse rows; rows held
        as a dense matrix have no such list: use :meth:`spread`).

        Parameters
        ----------
        F : ndarray (n_r, n_col)
            Force at each input along its row [N].
        scale : float
            Factor on Bᵀ F.

        Returns
        -------
        tuple
            (coordinates (t,) ascending and distinct, values (t, n_col)).
        """
        if self.dense is not None:
            raise ValueError("ContactRows.spread_rows: dense rows; use spread")
        n_r, k = self.cols.shape
        touched, row = np.unique(self.cols.reshape(-1), return_inverse=True)
        Bt = sp.csr_matrix((scale * self.vals[0].reshape(-1),
                            (row.reshape(-1), np.repeat(np.arange(n_r), k))),
                           shape=(len(touched), n_r))      # Bᵀ on the touched rows
        return touched, Bt @ F

    def window(self, lo: int, n: int) -> "ContactRows":
        """The rows on the coordinates lo … lo + n − 1 only (an active window,
        :mod:`modaltsb.solvers.window`), renumbered from 0.

        Parameters
        ----------
        lo, n : int
            First coordinate and number of coordinates of the window.

        Returns
        -------
        ContactRows

        Raises
        ------
        ModelError
            If a row reads a coordinate outside the window.
        """
        if self.cols is None:
            raise ValueError("ContactRows.window: rows through a dense basis have no "
                             "coordinates to renumber")
        live = np.any(self.vals != 0.0, axis=0)
        c = self.cols - lo
        if live.any() and (c[live].min() < 0 or c[live].max() >= n):
            raise ModelError(f"a wheel at x = {self.x.min():.2f} … {self.x.max():.2f} m "
                             f"reads a coordinate outside the active window "
                             f"[{lo}, {lo + n}) of the structure")
        return ContactRows(self.keys, self.coef, self.x, np.where(live, c, 0), self.vals, n)


#: Distance from a node within which a wheel reads the node itself [m].
_NODE_TOL = 1e-9


class ContactReader:
    """Reads the contact rows of a fixed set of inputs at any positions.

    At construction every element of the members the inputs read is tabulated along x
    (global position, length, its 12 DOF keys and their rows of the component
    transformation T), so that :meth:`at` is a handful of array operations: one search of
    the element table, the Hermite coefficients of all inputs at once and a gather of the
    T rows — no loop over inputs and no sparse conversion per call.

    Parameters
    ----------
    structure : Structure
        The assembled structure.
    case : Case
        The case (track kind, rail geometry).
    side : array of str, shape (n_r,)
        ``left`` / ``right`` of each input.
    direction : array of str, shape (n_r,)
        ``Z`` / ``Y`` of each input.
    """

    def __init__(self, structure: Structure, case, side: np.ndarray,
                 direction: np.ndarray) -> None:
        self.structure = structure
        self.kind = case.track.kind
        t = case.track
        if self.kind == "slab":
            self.member = np.array([f"rail_{s}" for s in side])
            self.offset = np.tile([0.0, 0.0, t.rail_head_height], (len(side), 1))
        else:
            lv = levels(case)
            self.member = np.array(["girder"] * len(side))
            y = np.where(side == "left", t.rail_half_gauge, -t.rail_half_gauge)
            self.offset = np.stack([np.zeros(len(side)), y, np.full(len(side), lv.deck)], 1)
        self.row = np.array([_ROW[d] for d in direction])
        self.n_r = len(side)
        self.n_q = structure.n_dofs                 # coordinates the rows are written on
        # global key of a physical DOF: offset of its part + local DOF index
        self._key_base = np.cumsum([0] + [p.component.n_dofs for p in structure.parts])
        self.n_keys = int(self._key_base[-1])
        self._rows_cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._groups_cache: list | None = None
        names = sorted(set(self.member))
        self._tables = [self._element_table(name) for name in names]   # by member id
        self._member_id = np.array([names.index(m) for m in self.member])
        self.key_x = self._node_x()
        # element DOFs with a structurally nonzero coefficient in each input's row (e.g.
        # uz, ry for a vertical input on the rail head; never the axial ux)
        probe = beam3d.point_matrices(np.array([0.3] * self.n_r), 0.7, self.offset)
        self._touch = np.any(probe[:, np.arange(self.n_r), self.row] != 0.0, axis=0)
        # the six element DOFs of each input's row and the twist's lever arm
        self._dofs6, _ = beam3d.translation_rows(np.zeros(self.n_r), 1.0, self.offset,
                                                 self.row)
        self._lateral = self.row == 1
        self._arm = np.where(self._lateral, -self.offset[:, 2], self.offset[:, 1])
        self._direct = all(_is_selection(p.reduced.T) for p in structure.parts)
        if self._direct:
            self._key_col, self._key_val = self._selection_rows()

    # ------------------------------------------------------------------ tables
    def _element_table(self, name: str) -> dict:
        """Elements of member ``name`` over every (non-pier) part, sorted by x."""
        x0, L, part, elem = [], [], [], []
        for k, p in enumerate(self.structure.parts):
            if name not in p.component.members or p.placement.kind == "pier":
                continue
            m = p.component.members[name]
            if m.vertical:
                raise ModelError(f"member {name!r} of part {k} is vertical: wheels cannot "
                                 "run on it")
            ne = len(m.s) - 1
            x0.append(p.placement.x0 + m.s[:-1])
            L.append(np.diff(m.s))
            part.append(np.full(ne, k))
            elem.append(np.arange(ne))
        x0, L = np.concatenate(x0), np.concatenate(L)
        part, elem = np.concatenate(part), np.concatenate(elem)
        order = np.argsort(x0, kind="stable")
        x0, L, part, elem = x0[order], L[order], part[order], elem[order]
        dofs = np.empty((len(x0), 12), dtype=int)
        for k in np.unique(part):
            sel = part == k
            m = self.structure.parts[k].component.members[name]
            e = elem[sel]
            dofs[sel] = np.concatenate([m.node_dof[e], m.node_dof[e + 1]], axis=1)
        keys = np.where(dofs >= 0, self._key_base[part][:, None] + dofs, -1)
        return {"x0": x0, "L": L, "part": part, "dofs": dofs, "keys": keys,
                "x_end": x0[-1] + L[-1]}

    def _node_x(self) -> np.ndarray:
        """x [m] of the node of every physical DOF key (inf for DOFs of no horizontal
        member, e.g. piers), for dropping compliance entries the train has passed."""
        out = np.full(self.n_keys, np.inf)
        for k, p in enumerate(self.structure.parts):
            if p.placement.kind == "pier":
                continue
            for m in p.component.members.values():
                if not hasattr(m, "s") or m.vertical:      # a single node, or a pier
                    continue
                nd = m.node_dof
                ok = nd >= 0
                xs = np.broadcast_to((p.placement.x0 + m.s)[:, None], nd.shape)
                out[self._key_base[k] + nd[ok]] = xs[ok]
        return out

    def _selection_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """Global coordinate and value of every physical DOF key when each row of every
        T has at most one entry (the unreduced model): u_d = val · q[col] (col -1: the DOF
        is grounded or absent)."""
        col = -np.ones(self.n_keys, dtype=int)
        val = np.zeros(self.n_keys)
        for k, p in enumerate(self.structure.parts):
            T = sp.csr_matrix(p.reduced.T)
            T.eliminate_zeros()
            rows = np.repeat(np.arange(T.shape[0]), np.diff(T.indptr))
            g = p.index[T.indices]
            ok = g >= 0
            col[self._key_base[k] + rows[ok]] = g[ok]
            val[self._key_base[k] + rows[ok]] = T.data[ok]
        return col, val

    # ------------------------------------------------------------------ geometry
    def extent(self) -> tuple[float, float]:
        """x range [m] covered by the members the inputs read."""
        lo = min(tab["x0"][0] for tab in self._tables)
        hi = max(tab["x_end"] for tab in self._tables)
        return float(lo), float(hi)

    def check_positions(self, x: np.ndarray, t: float) -> None:
        """Raise ModelError when a rail input lies off the modelled track (slab track)."""
        if self.kind != "slab":
            return
        lo, hi = self.extent()
        bad = np.flatnonzero((x < lo - 1e-9) | (x > hi + 1e-9))
        if bad.size:
            i = bad[0]
            raise ModelError(f"at t = {t:.4f} s the wheel of rail input {i} is at x = "
                             f"{x[i]:.3f} m, off the modelled track [{lo:.3f}, {hi:.3f}] m: "
                             "lengthen approach.length_before/after or shorten "
                             "analysis.run_in/settle_time/run_out/duration")

    def _locate(self, x: np.ndarray):
        """Element (row of its member's table, -1: rigid ground), xi and length of each
        input at positions x (shape (..., n_r): the last axis runs over the inputs)."""
        elem = -np.ones(x.shape, dtype=int)
        xi = np.zeros(x.shape)
        L = np.ones(x.shape)
        for j, tab in enumerate(self._tables):
            sel = np.flatnonzero(self._member_id == j)
            xs = x[..., sel]
            # a wheel within _NODE_TOL of a node reads the element that starts there, so
            # that the rounding of x = x0 + v t does not pick the side (B″ jumps at nodes)
            n_e = len(tab["x0"])
            e = np.clip(np.searchsorted(tab["x0"], xs + _NODE_TOL, side="right") - 1, 0,
                        n_e - 1)
            inside = (xs >= tab["x0"][0] - 1e-9) & (xs <= tab["x_end"] + 1e-9)
            Le = tab["L"][e]
            elem[..., sel] = np.where(inside, e, -1)
            s_e = np.clip((xs - tab["x0"][e]) / Le, 0.0, 1.0)
            xi[..., sel] = np.where(np.abs(xs - tab["x0"][e]) < _NODE_TOL, 0.0, s_e)
            L[..., sel] = Le
        return elem, xi, L

    def keys_between(self, x_lo: np.ndarray, x_hi: np.ndarray) -> np.ndarray:
        """Keys of the element DOFs that the inputs' rows read while each moves from x_lo
        to x_hi [m] (unique, sorted; DOFs no row reads, e.g. the axial ux, left out)."""
        out = []
        for j, tab in enumerate(self._tables):
            sel = self._member_id == j
            lo = np.searchsorted(tab["x0"], x_lo[sel], side="right") - 1
            hi = np.searchsorted(tab["x0"], x_hi[sel], side="right") - 1
            lo, hi = np.clip(lo, 0, None), np.clip(hi, -1, len(tab["x0"]) - 1)
            spans = np.unique(np.concatenate([np.arange(a, b + 1) for a, b in zip(lo, hi)]
                                             + [np.zeros(0, dtype=int)]))
            out.append(tab["keys"][spans][:, self._touch[sel].any(axis=0)].ravel())
        keys = np.unique(np.concatenate(out)) if out else np.zeros(0, dtype=int)
        return keys[keys >= 0]

    # ------------------------------------------------------------------ rows
    def dof_rows(self, key: int) -> tuple[np.ndarray, np.ndarray]:
        """(global columns, values) of the physical DOF with global ``key``: u_d = vals·q."""
        hit = self._rows_cache.get(key)
        if hit is not None:
            return hit
        p = int(np.searchsorted(self._key_base, key, side="right") - 1)
        d = key - self._key_base[p]
        part = self.structure.parts[p]
        T = part.reduced.T
        ok = part.index >= 0
        if sp.issparse(T):
            row = T.getrow(d)
            cols_local, vals = row.indices, row.data
            keep = ok[cols_local]
            out = (part.index[cols_local[keep]], vals[keep])
        else:
            out = (part.index[ok], T[d, ok])
        self._rows_cache[key] = out
        return out

    def dof_matrix(self, keys: np.ndarray) -> sp.csc_matrix:
        """R (n_q, m): column j holds the row R_d of the physical DOF ``keys[j]`` (u_d = R_d q)."""
        keys = np.asarray(keys, dtype=int)
        n_q = self.n_q
        if self._direct:
            col, val = self._key_col[keys], self._key_val[keys]
            ok = col >= 0
            return sp.csc_matrix((val[ok], (col[ok], np.flatnonzero(ok))),
                                 shape=(n_q, len(keys)))
        rows, cols, vals = [], [], []
        for j, k in enumerate(keys):
            c, v = self.dof_rows(int(k))
            rows.append(c); vals.append(v); cols.append(np.full(len(c), j))
        return sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows),
                              np.concatenate(cols))), shape=(n_q, len(keys)))

    def at(self, x: np.ndarray) -> ContactRows:
        """Contact rows of all inputs at positions ``x`` [m] (shape (n_r,))."""
        return self.at_many(np.asarray(x, dtype=float)[None, :])[0]

    def at_many(self, X: np.ndarray) -> list[ContactRows]:
        """Contact rows at many instants at once (one vectorised evaluation).

        Parameters
        ----------
        X : ndarray (n_t, n_r)
            Positions of the inputs at each instant [m].

        Returns
        -------
        list of ContactRows
            One per row of X.
        """
        X = np.asarray(X, dtype=float)
        n_t, n_r = X.shape
        elem, xi, L = self._locate(X)
        on = elem >= 0
        keys = -np.ones((n_t, n_r, 12), dtype=int)
        dofs = -np.ones((n_t, n_r, 12), dtype=int)
        part = -np.ones((n_t, n_r), dtype=int)
        for j, tab in enumerate(self._tables):
            sel = on & (self._member_id == j)[None, :]
            keys[sel] = tab["keys"][elem[sel]]
            dofs[sel] = tab["dofs"][elem[sel]]
            part[sel] = tab["part"][elem[sel]]
        keys[:, ~self._touch] = -1            # DOFs this input's row never reads
        live = keys >= 0
        coef = np.zeros((n_t, 3, n_r, 12))
        idx = np.broadcast_to(self._dofs6, (n_t, n_r, 6))
        for d in range(3):
            np.put_along_axis(coef[:, d], idx, beam3d.translation_coefficients(
                xi, L, self._arm, self._lateral, d), axis=2)
        coef *= live[:, None]
        if self._direct:
            safe = np.where(live, keys, 0)
            cols = self._key_col[safe]
            vals = coef * np.where(cols >= 0, self._key_val[safe], 0.0)[:, None]
            cols = np.where(cols >= 0, cols, 0)
            pairs = [(cols[i], vals[i]) for i in range(n_t)]
        else:
            pairs = [self._dense_rows(part[i], dofs[i], coef[i]) for i in range(n_t)]
        n_q = self.n_q
        return [ContactRows(keys[i], coef[i], X[i], c, v, n_q)
                for i, (c, v) in enumerate(pairs)]

    def touched_positions(self) -> np.ndarray:
        """Which of the 12 element DOF positions any input's row reads, shape (12,)."""
        return np.any(self._touch, axis=0)

    @property
    def direct(self) -> bool:
        """Whether every component is unreduced, so that a DOF key selects one coordinate."""
        return self._direct

    def on_basis(self, P) -> "ContactReader":
        """The same reader with its rows written on the coordinates y of q = P y.

        Every row of P must hold at most one entry (a DOF maps to one new coordinate,
        scaled, or to none), as the mirror halves' bases do
        (:meth:`modaltsb.solvers.mirror.SignedPermutation.basis`): the rows keep their
        padded width and a DOF outside the basis reads nothing.

        Parameters
        ----------
        P : scipy.sparse matrix (n_q, n_y)
            The basis, on this reader's coordinates.

        Returns
        -------
        ContactReader
            A shallow copy whose rows, DOF matrix and load forces are on y.

        Raises
        ------
        ModelError
            For a reduced structure (no direct DOF rows) or a P row with two entries.
        """
        P = sp.csr_matrix(P)
        if not self._direct:
            raise ModelError("on_basis needs unreduced components (direct DOF rows)")
        if P.shape[0] != self.n_q or np.any(np.diff(P.indptr) > 1):
            raise ModelError(f"on_basis: P must be ({self.n_q}, n) with at most one entry "
                             f"per row, got shape {P.shape}")
        one = np.diff(P.indptr) == 1
        col_of = np.full(self.n_q, -1)
        val_of = np.zeros(self.n_q)
        col_of[one] = P.indices
        val_of[one] = P.data
        out = copy.copy(self)
        c = self._key_col
        safe = np.maximum(c, 0)
        out._key_col = np.where(c >= 0, col_of[safe], -1)
        out._key_val = np.where(out._key_col >= 0, self._key_val * val_of[safe], 0.0)
        out.n_q = P.shape[1]
        out._rows_cache, out._groups_cache = {}, None
        return out

    def load_forces(self, x0: np.ndarray, speed: float, times: np.ndarray,
                    f: np.ndarray, columns: np.ndarray | None = None) -> np.ndarray:
        """Generalised forces Σ_k f_k B_k(x_k(t))ᵀ of inputs moving at one speed.

        Inputs on the same member, along the same direction and at the same position
        (the two wheels of an axle on a girder) are combined first: their bending
        coefficients add with Σ f and their twist coefficients with Σ f·arm, which is the
        same sum in half the operations.

        Parameters
        ----------
        x0 : ndarray (n_r,)
            Position of each input at t = 0 [m].
        speed : float
            Speed of all inputs [m s-1]: x_k(t) = x0_k + v t.
        times : ndarray (n_t,)
            Instants [s].
        f : ndarray (n_r,)
            Force of each input along its row's direction [N].
        columns : ndarray of int, optional
            Return only these coordinates (e.g. :meth:`load_columns`), in this order.

        Returns
        -------
        ndarray (n_t, n_q) or (n_t, len(columns))
            Row t: B(x(t))ᵀ f on the structure's coordinates (unreduced components only).
        """
        if not self._direct:
            raise ModelError("load_forces needs unreduced components (direct DOF rows)")
        times = np.asarray(times, dtype=float)
        n_t = len(times)
        n_q = self.n_q
        remap = None
        if columns is not None:
            remap = np.full(n_q, len(columns))                 # others: a dropped bin
            remap[np.asarray(columns)] = np.arange(len(columns))
            n_q = len(columns) + 1
        f = np.asarray(f, dtype=float)
        at, w = [], []
        for sel, col, val, arm, lateral, tab in self._load_groups():
            xu, merge = np.unique(np.asarray(x0, dtype=float)[sel], return_inverse=True)
            f_bend = np.bincount(merge, f[sel], minlength=len(xu))
            f_twist = np.bincount(merge, f[sel] * arm, minlength=len(xu))
            xs = xu[None, :] + speed * times[:, None]                  # (n_t, n_u)
            e = np.clip(np.searchsorted(tab["x0"], xs, side="right") - 1, 0,
                        len(tab["x0"]) - 1)
            inside = (xs >= tab["x0"][0] - 1e-9) & (xs <= tab["x_end"] + 1e-9)
            Le = tab["L"][e]
            xi = np.clip((xs - tab["x0"][e]) / Le, 0.0, 1.0)
            coef = beam3d.translation_coefficients(xi, Le, 1.0, lateral)    # (n_t, n_u, 6)
            coef[..., :4] *= (f_bend * inside)[..., None]
            coef[..., 4:] *= (f_twist * inside)[..., None]
            w.append((coef * val[e]).reshape(-1))
            c = col[e] if remap is None else remap[col[e]]
            at.append((c + (np.arange(n_t) * n_q)[:, None, None]).reshape(-1))
        F = np.bincount(np.concatenate(at), np.concatenate(w),
                        minlength=n_t * n_q).reshape(n_t, n_q)
        return F if remap is None else F[:, :-1]

    def load_columns(self) -> np.ndarray:
        """The coordinates :meth:`load_forces` can load (sorted): the six element DOFs of
        every input's row over its member."""
        cols = [np.unique(col[val != 0]) for _, col, val, *_ in self._load_groups()]
        return np.unique(np.concatenate(cols)) if cols else np.zeros(0, dtype=int)

    def _load_groups(self) -> list:
        """Inputs grouped by member and row, with the coordinates and values of the six
        element DOFs each group's row reads, per element (for :meth:`load_forces`)."""
        if self._groups_cache is None:
            groups = []
            for j, tab in enumerate(self._tables):
                for r in (1, 2):
                    sel = np.flatnonzero((self._member_id == j) & (self.row == r))
                    if not sel.size:
                        continue
                    dofs, _ = beam3d.translation_rows(np.zeros(1), 1.0, (0.0, 0.0, 0.0),
                                                      np.array([r]))
                    keys = tab["keys"][:, dofs[0]]                       # (n_elem, 6)
                    safe = np.where(keys >= 0, keys, 0)
                    col = self._key_col[safe]
                    ok = (keys >= 0) & (col >= 0)
                    val = np.where(ok, self._key_val[safe], 0.0)
                    off = self.offset[sel]
                    arm = -off[:, 2] if r == 1 else off[:, 1]
                    groups.append((sel, np.where(ok, col, 0), val, arm, r == 1, tab))
            self._groups_cache = groups
        return self._groups_cache

    def _dense_rows(self, part, dofs, coef):
        """Rows of the inputs through dense component transformations (reduced model):
        columns (n_r, k) and values (3, n_r, k), padded to the widest part (grounded
        interface columns carry zero)."""
        n_r = self.n_r
        parts = self.structure.parts
        here = np.unique(part[part >= 0])
        width = max([parts[p].reduced.n_reduced for p in here] + [1])
        cols = np.zeros((n_r, width), dtype=int)
        vals = np.zeros((3, n_r, width))
        groups: dict = {}
        for p in here:                       # identical components share one T
            groups.setdefault(id(parts[p].reduced), []).append(p)
        for plist in groups.values():
            T = parts[plist[0]].reduced.T
            T = T.toarray() if sp.issparse(T) else np.asarray(T)
            sel = np.flatnonzero(np.isin(part, plist))
            ok = dofs[sel] >= 0
            rows = T[np.where(ok, dofs[sel], 0)]                      # (n, 12, n_red)
            w = T.shape[1]
            for dv in range(3):
                vals[dv, sel, :w] = np.einsum("nk,nkl->nl", coef[dv, sel] * ok, rows)
            for p in plist:
                mine = sel[part[sel] == p]
                g = parts[p].index
                cols[mine, :w] = np.where(g >= 0, g, 0)
                vals[:, mine, :w] *= g >= 0
        return cols, vals


def _is_selection(T) -> bool:
    """Whether every row of T has at most one nonzero (a permutation/selection)."""
    if not sp.issparse(T):
        return False
    T = sp.csr_matrix(T, copy=True)
    T.eliminate_zeros()
    return bool(np.all(np.diff(T.indptr) <= 1))
