"""Assembly of reduced components into the structure, and recovery at any point.

Global coordinates q = [η of every placed component (in placement order), shared interface
DOFs (sorted by name, grounded ones removed)].  Each placed component's reduced matrices are
scattered onto its block of η and onto the global interface DOFs it shares with its
neighbours — the usual primal assembly of component mode synthesis.  With
``reduction.method = "none"`` the same code assembles the unreduced FE model (η are then the
internal physical DOFs), so every convergence check compares like with like.

Identical components (equal :attr:`Component.key`) are reduced once; a ``cache`` mapping
passed by the caller is reused across structures that share components (parametric
studies), keyed by (component key, reduction settings).
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import MutableMapping

import numpy as np
import scipy.sparse as sp

from modaltsb.case import Case
from modaltsb.reduction.craig_bampton import ReducedComponent, reduce_component
from modaltsb.structure.builder import Layout, Placement, build_layout

__all__ = ["Structure", "PlacedComponent", "build_structure", "component_key",
           "component_reduction", "SYSTEM_KEYS"]

#: The ``[reduction]`` keys of the second reduction (system modes): they shape the system
#: modes, never a component's Craig–Bampton basis.
SYSTEM_KEYS = ("system_modes", "system_cutoff_hz", "system_damping", "system_residual")


def component_reduction(red):
    """The ``[reduction]`` table as a component's reduction sees it: the system-mode keys
    (:data:`SYSTEM_KEYS`) blanked (None), so that runs differing only in those share
    their reduced components.

    Parameters
    ----------
    red : Reduction
        A case's ``[reduction]`` table.

    Returns
    -------
    Reduction
        The same table with the system-mode keys None.
    """
    return replace(red, **{f.name: None for f in fields(red) if f.name in SYSTEM_KEYS})


def component_key(comp, red) -> tuple:
    """The cache key of one reduced component: its own key and the reduction it needs.

    Parameters
    ----------
    comp : Component
        The component (``build_layout(case).components[kind]``).
    red : Reduction
        The case's ``[reduction]`` table.

    Returns
    -------
    tuple
        ``(comp.key, component_reduction(red))``.
    """
    return (comp.key, component_reduction(red))


def _component_x(red) -> np.ndarray:
    """x of each reduced coordinate of a component relative to its start [m]: the mean x
    of the DOFs it moves (NaN for none)."""
    comp = red.component
    xd = np.empty(len(comp.labels))
    for i, label in enumerate(comp.labels):
        name, node = label.split(".")[:2]
        m = comp.members[name]
        if not hasattr(m, "s"):                     # a node (bearing seat)
            xd[i] = m.position[0]
        else:
            xd[i] = 0.0 if m.vertical else m.s[int(node)]
    P = (sp.csc_matrix(red.T) != 0).astype(float)    # the DOFs each coordinate moves
    count = np.asarray(P.sum(axis=0)).ravel()
    total = P.T @ xd
    return np.divide(total, count, out=np.full(len(count), np.nan), where=count > 0)


@dataclass(frozen=True, eq=False)
class PlacedComponent:
    """A reduced component on the line with the global index of each reduced coordinate.

    ``index[k]`` is the global coordinate of local reduced coordinate k, or -1 when it is a
    grounded interface DOF.
    """

    placement: Placement
    reduced: ReducedComponent
    index: np.ndarray

    @property
    def component(self):
        return self.reduced.component


@dataclass(frozen=True, eq=False)
class Structure:
    """The assembled (reduced or unreduced) track–bridge structure.

    Attributes
    ----------
    K, M, C : scipy.sparse.csr_matrix, shape (n, n)
        Global matrices in the coordinates q.
    parts : tuple of PlacedComponent
        Every placed component.
    interface : tuple of str
        Names of the global interface DOFs (the last coordinates).
    n_dofs_full : int
        DOFs of the unreduced FE model (shared interfaces once, grounded ones removed).
    layout : Layout
        The component layout.
    method : str
        ``craig_bampton`` or ``none``.
    """

    K: sp.csr_matrix
    M: sp.csr_matrix
    C: sp.csr_matrix
    parts: tuple
    interface: tuple
    n_dofs_full: int
    layout: Layout
    method: str

    @property
    def n_dofs(self) -> int:
        return self.K.shape[0]

    def find(self, kind: str, x: float) -> PlacedComponent:
        """The placed component of ``kind`` (span/approach) that contains global x."""
        best = None
        for part in self.parts:
            p = part.placement
            if p.kind == kind and p.x0 - 1e-9 <= x <= p.x0 + part.component.length + 1e-9:
                best = part
                break
        if best is None:
            raise ValueError(f"x = {x!r} m lies on no {kind} component")
        return best

    def member_at(self, member: str, x: float) -> PlacedComponent:
        """The placed component that carries ``member`` at global position x [m]."""
        for part in self.parts:
            p = part.placement
            if (member in part.component.members and p.kind != "pier"
                    and p.x0 - 1e-9 <= x <= p.x0 + part.component.length + 1e-9):
                return part
        raise ValueError(f"no component carries member {member!r} at x = {x!r} m "
                         f"(the track runs from {self.layout.x_start} to "
                         f"{self.layout.x_end} m)")

    def point_vectors(self, member: str, x, offset=(0.0, 0.0, 0.0),
                      derivative: int = 0) -> sp.csr_matrix:
        """Rows that read the motion of points on a member from q.

        Parameters
        ----------
        member : str
            ``rail_left``, ``rail_right``, ``slab`` or ``girder``.
        x : array_like
            Global positions along the track [m] (n points).
        offset : sequence of 3 floats
            Offset of the points from the member axis [m] (d_x = 0).
        derivative : {0, 1, 2}
            Order of the x-derivative (for points moving along the member).

        Returns
        -------
        scipy.sparse.csr_matrix, shape (6 n, n_dofs)
            Rows 6k … 6k+5 give (ux, uy, uz, rx, ry, rz) of point k: u = B q.
        """
        xs = np.atleast_1d(np.asarray(x, dtype=float))
        rows, cols, vals = [], [], []
        for k, xk in enumerate(xs):
            part = self.member_at(member, float(xk))
            m = part.component.members[member]
            dofs, coef = m.point_rows([xk - part.placement.x0], offset, derivative)
            keep = dofs[0] >= 0
            d, c = dofs[0][keep], coef[0][:, keep]            # (n_e,), (6, n_e)
            T = part.reduced.T
            local = c @ (T[d].toarray() if sp.issparse(T) else T[d])  # (6, n_reduced)
            g = part.index
            ok = g >= 0
            r, cc = np.nonzero(local[:, ok])
            rows.append(6 * k + r)
            cols.append(g[ok][cc])
            vals.append(local[:, ok][r, cc])
        B = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows),
                           np.concatenate(cols))), shape=(6 * len(xs), self.n_dofs))
        return B.tocsr()

    def node_vector(self, kind: str, index: int, node: int = -1) -> sp.csr_matrix:
        """Rows (ux … rz) of a pier node (``kind="pier"``, pier ``index``) from q."""
        for part in self.parts:
            if part.placement.kind == kind and part.placement.index == index:
                m = next(iter(part.component.members.values()))
                d = m.node_dof[node]
                T = part.reduced.T
                rows = np.zeros((6, part.reduced.n_reduced))
                for r in range(6):
                    if d[r] >= 0:
                        rows[r] = T[d[r]].toarray().ravel() if sp.issparse(T) else T[d[r]]
                out = np.zeros((6, self.n_dofs))
                ok = part.index >= 0
                out[:, part.index[ok]] = rows[:, ok]
                return sp.csr_matrix(out)
        raise ValueError(f"there is no {kind} number {index}")

    def coordinate_x(self) -> np.ndarray | None:
        """Position along the track of every coordinate q_i of an unreduced structure [m].

        A DOF of a member node sits at its node's x; a pier DOF and a bearing seat at the
        support's x; an interface DOF shared by two components at their joint.

        Returns
        -------
        ndarray (n,) or None
            None for a reduced structure (a component mode has no single position).
        """
        if self.method != "none":
            return None
        x = np.full(self.n_dofs, np.nan)
        local = {}                  # x of each reduced coordinate in its component, once
        for part in self.parts:     # per distinct reduction (the spans share one)
            rel = local.get(id(part.reduced))
            if rel is None:
                rel = local[id(part.reduced)] = _component_x(part.reduced)
            ok = part.index >= 0
            x[part.index[ok]] = part.placement.x0 + rel[ok]
        return x

    def physical(self, q: np.ndarray) -> list[np.ndarray]:
        """Physical DOF vectors u_c = T_c q_c of every part (q: (n,) or (n, ncol))."""
        out = []
        for part in self.parts:
            ok = part.index >= 0
            qc = np.zeros((part.reduced.n_reduced,) + q.shape[1:], dtype=q.dtype)
            qc[ok] = q[part.index[ok]]
            out.append(part.reduced.T @ qc)
        return out


def build_structure(case: Case, cache: MutableMapping | None = None) -> Structure:
    """Build, reduce and assemble the structure of a case.

    Parameters
    ----------
    case : Case
        The case (``track.kind`` must not be ``"rigid"``).
    cache : mutable mapping, optional
        Reduced components by (component key, reduction table); reused when given.

    Returns
    -------
    Structure
        The assembled structure.
    """
    layout = build_layout(case)
    red = case.reduction
    cache = {} if cache is None else cache
    reduced = {}
    for kind, comp in layout.components.items():
        ckey = component_key(comp, red)
        if ckey not in cache:
            cache[ckey] = reduce_component(comp, red)
        reduced[kind] = cache[ckey]
    names = sorted({g for p in layout.placements for g in p.interface.values()}
                   - layout.grounded)
    gidx = {n: k for k, n in enumerate(names)}
    n_eta = sum(reduced[p.kind].n_internal for p in layout.placements)
    offset = 0
    parts = []
    for p in layout.placements:
        rc = reduced[p.kind]
        g_names = (p.interface[name] for name in rc.interface)
        iface = np.array([n_eta + gidx[g] if g in gidx else -1 for g in g_names], dtype=int)
        index = np.concatenate([offset + np.arange(rc.n_internal), iface]).astype(int)
        parts.append(PlacedComponent(p, rc, index))
        offset += rc.n_internal
    n = n_eta + len(names)
    mats = []
    for attr in ("K", "M", "C"):
        rows, cols, vals = [], [], []
        for part in parts:
            A = sp.coo_matrix(getattr(part.reduced, attr))
            g = part.index
            keep = (g[A.row] >= 0) & (g[A.col] >= 0)
            rows.append(g[A.row[keep]])
            cols.append(g[A.col[keep]])
            vals.append(A.data[keep])
        A = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(n, n)).tocsr()
        A.sum_duplicates()
        mats.append(A)
    n_full = sum(p.component.n_dofs - len(p.component.interface) for p in parts) + len(names)
    return Structure(*mats, tuple(parts), tuple(names), n_full, layout, red.method)
