"""Beam members, DOF maps and sparse assembly of one component.

A *member* is a straight line of beam elements (a rail, the slab, a girder, a pier) with a
node table; every node carries the six DOFs of :data:`~modaltsb.conventions.DOF_NAMES`,
of which a member keeps a subset (the others are absent, i.e. zero).  A *component* is a set
of members plus the connectors between them, assembled into sparse K, M, C with one label
per DOF (``"rail_left.12.uz"``) and a list of named interface DOFs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from modaltsb.conventions import DOF_INDEX
from modaltsb.structure import beam3d

__all__ = ["Section", "Member", "Node", "Assembler", "Component", "rayleigh"]


@dataclass(frozen=True)
class Section:
    """Beam section properties (SI): E, G [Pa], A [m²], I_y, I_z, J [m⁴], m [kg m-1],
    rho_Ip [kg m] and the Rayleigh coefficients alpha [s-1], beta [s] of C = αM + βK."""

    E: float
    G: float
    A: float
    I_y: float
    I_z: float
    J: float
    m: float
    rho_Ip: float
    alpha: float = 0.0
    beta: float = 0.0


def rayleigh(zeta: float, f_a: float, f_b: float) -> tuple[float, float]:
    """Rayleigh coefficients (α, β) giving damping ratio ``zeta`` at f_a and f_b [Hz].

    ζ(ω) = α/(2ω) + βω/2, so α = 2ζω_aω_b/(ω_a + ω_b) and β = 2ζ/(ω_a + ω_b).

    Parameters
    ----------
    zeta : float
        Damping ratio [1].
    f_a, f_b : float
        The two frequencies [Hz].

    Returns
    -------
    alpha, beta : float
        Coefficients of C = αM + βK [s-1], [s].
    """
    wa, wb = 2 * np.pi * f_a, 2 * np.pi * f_b
    return 2 * zeta * wa * wb / (wa + wb), 2 * zeta / (wa + wb)


@dataclass(frozen=True)
class Member:
    """A straight beam member in a component.

    Attributes
    ----------
    name : str
        Member name (``rail_left``, ``rail_right``, ``slab``, ``girder``, ``pier``).
    s : ndarray
        Node coordinates along the member axis [m] (x for horizontal members, height above
        the base for a pier).
    origin : tuple
        Global position (x, y, z) of s = 0 in the component frame [m].
    vertical : bool
        True for a member along +z (pier), False for one along +x.
    section : Section
        Section properties.
    node_dof : ndarray of int, shape (n_nodes, 6)
        Component DOF index of each nodal DOF, -1 where the DOF is absent or fixed.
    """

    name: str
    s: np.ndarray
    origin: tuple
    vertical: bool
    section: Section
    node_dof: np.ndarray = field(repr=False)

    @property
    def rotation(self) -> np.ndarray:
        return beam3d.rotation_vertical() if self.vertical else np.eye(3)

    def element_dofs(self, e: int) -> np.ndarray:
        """The 12 component DOF indices (or -1) of element e."""
        return np.concatenate([self.node_dof[e], self.node_dof[e + 1]])

    def locate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Element index and local coordinate xi in [0, 1] of positions s along the axis.

        Raises
        ------
        ValueError
            If a position lies outside the member (tolerance 1e-9 m).
        """
        s = np.atleast_1d(np.asarray(s, dtype=float))
        lo, hi = self.s[0], self.s[-1]
        if np.any(s < lo - 1e-9) or np.any(s > hi + 1e-9):
            bad = s[(s < lo - 1e-9) | (s > hi + 1e-9)][0]
            raise ValueError(f"position {bad!r} m lies outside member {self.name} "
                             f"[{lo}, {hi}] m")
        e = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.s) - 2)
        L = self.s[e + 1] - self.s[e]
        return e, np.clip((s - self.s[e]) / L, 0.0, 1.0)

    def point_rows(self, s: np.ndarray, offset=(0.0, 0.0, 0.0), derivative: int = 0):
        """Motion of points attached to the axis, as coefficients on component DOFs.

        Parameters
        ----------
        s : array_like
            Positions along the axis [m] (n points).
        offset : sequence of 3 floats
            Offset of the points from the axis in member-local axes [m] (d_x = 0).
        derivative : {0, 1, 2}
            Order of the derivative along the axis.

        Returns
        -------
        dofs : ndarray of int, shape (n, 12)
            Component DOF indices (-1: absent, the coefficient must be ignored).
        coef : ndarray, shape (n, 6, 12)
            Global (ux, uy, uz, rx, ry, rz) of each point per element DOF.
        """
        e, xi = self.locate(s)
        L = self.s[e + 1] - self.s[e]
        R = self.rotation
        T = np.kron(np.eye(4), R)
        blk = np.kron(np.eye(2), R.T)     # local point motion -> global
        P = beam3d.point_matrix(xi, L, offset, derivative)            # (n, 6, 12)
        coef = P if not self.vertical else np.einsum("ab,nbc,cd->nad", blk, P, T)
        dofs = np.concatenate([self.node_dof[e], self.node_dof[e + 1]], axis=1)
        return dofs, coef


@dataclass(frozen=True)
class Node:
    """A single node (a bearing seat on a pier top) with its DOF table row.

    Attributes
    ----------
    name : str
        Node name.
    position : tuple
        (x, y, z) in the component frame [m].
    node_dof : ndarray of int, shape (1, 6)
        Component DOF index of each nodal DOF, -1 where absent or fixed.
    """

    name: str
    position: tuple
    node_dof: np.ndarray = field(repr=False)

    def point_rows(self, s, offset=(0.0, 0.0, 0.0), derivative: int = 0):
        """Rigid-body motion u + θ × d of a point at ``offset`` from the node (s unused)."""
        dx, dy, dz = offset
        skew = np.array([[0, dz, -dy], [-dz, 0, dx], [dy, -dx, 0]], dtype=float)
        coef = np.zeros((1, 6, 6))
        coef[0, :3, :3] = np.eye(3)
        coef[0, :3, 3:] = skew           # θ × d = -d × θ
        coef[0, 3:, 3:] = np.eye(3)
        if derivative:
            coef[:] = 0.0
        return self.node_dof.reshape(1, 6), coef


class Assembler:
    """Collects element contributions (COO triplets) for K, M and C of one component."""

    def __init__(self) -> None:
        self.labels: list[str] = []
        self._trip = {"K": ([], [], []), "M": ([], [], []), "C": ([], [], [])}

    def add_dofs(self, prefix: str, n_nodes: int, active: tuple[str, ...],
                 fixed: dict[int, tuple[str, ...]] | None = None) -> np.ndarray:
        """Create DOFs for n_nodes nodes; returns the (n_nodes, 6) node_dof table."""
        table = -np.ones((n_nodes, 6), dtype=int)
        fixed = fixed or {}
        for i in range(n_nodes):
            for name in active:
                if name in fixed.get(i, ()):
                    continue
                table[i, DOF_INDEX[name]] = len(self.labels)
                self.labels.append(f"{prefix}.{i}.{name}")
        return table

    def add(self, which: str, dofs: np.ndarray, mat: np.ndarray) -> None:
        """Add a dense element matrix on ``dofs`` (entries with index -1 are dropped)."""
        dofs = np.asarray(dofs)
        keep = dofs >= 0
        d = dofs[keep]
        sub = np.asarray(mat)[np.ix_(keep, keep)]
        r, c, v = self._trip[which]
        r.append(np.repeat(d, len(d)))
        c.append(np.tile(d, len(d)))
        v.append(sub.ravel())

    def add_member(self, member: Member) -> None:
        """Add the element stiffness, consistent mass and Rayleigh damping of a member."""
        sec = member.section
        R = member.rotation
        for e in range(len(member.s) - 1):
            L = member.s[e + 1] - member.s[e]
            K, M = beam3d.beam_matrices(L, sec.E, sec.G, sec.A, sec.I_y, sec.I_z, sec.J,
                                        sec.m, sec.rho_Ip)
            K, M = beam3d.transform(K, R), beam3d.transform(M, R)
            dofs = member.element_dofs(e)
            self.add("K", dofs, K)
            self.add("M", dofs, M)
            if sec.alpha or sec.beta:
                self.add("C", dofs, sec.alpha * M + sec.beta * K)

    def matrices(self) -> tuple[sp.csr_matrix, sp.csr_matrix, sp.csr_matrix]:
        """Summed sparse (CSR) K, M, C."""
        n = len(self.labels)
        out = []
        for which in ("K", "M", "C"):
            r, c, v = self._trip[which]
            if r:
                A = sp.coo_matrix((np.concatenate(v), (np.concatenate(r), np.concatenate(c))),
                                  shape=(n, n)).tocsr()
            else:
                A = sp.csr_matrix((n, n))
            A = ((A + A.T) * 0.5).tocsr()      # symmetric to round-off by construction
            A.sum_duplicates()
            A.eliminate_zeros()
            out.append(A)
        return tuple(out)


@dataclass(frozen=True, eq=False)
class Component:
    """An assembled substructure in its own frame (x from 0 at its start).

    Attributes
    ----------
    name : str
        Kind of component (``span``, ``approach``, ``pier``).
    length : float
        Length along x [m] (0 for a pier).
    K, M, C : scipy.sparse.csr_matrix
        Stiffness [N m-1], mass [kg] and damping [N s m-1] matrices (generalised units for
        rotations).
    labels : tuple of str
        One label per DOF, ``"<member>.<node>.<dof>"``.
    members : dict
        Member name → :class:`Member`.
    interface : dict
        Local interface name (e.g. ``"start.rail_left.uz"``) → component DOF index.
    key : tuple
        Hashable description: components with equal keys are identical.
    """

    name: str
    length: float
    K: sp.csr_matrix
    M: sp.csr_matrix
    C: sp.csr_matrix
    labels: tuple
    members: dict
    interface: dict
    key: tuple

    @property
    def n_dofs(self) -> int:
        return len(self.labels)

    def dof_names(self) -> np.ndarray:
        """The DOF name (``ux`` … ``rz``) of each DOF."""
        return np.array([lab.rsplit(".", 1)[1] for lab in self.labels])

    def dof_members(self) -> np.ndarray:
        """The member name of each DOF."""
        return np.array([lab.split(".", 1)[0] for lab in self.labels])


DOF_HORIZONTAL = ("uy", "uz", "rx", "ry", "rz")
"""DOFs kept for members along x: longitudinal motion (ux) is neglected (MODEL.md §3)."""

DOF_PIER = ("uy", "uz", "rx")
"""DOFs kept for piers: lateral bending (uy, rx) and axial (uz) — the bearings transmit no
longitudinal force and no torsion about the pier axis, so ux, ry, rz are not excited."""
