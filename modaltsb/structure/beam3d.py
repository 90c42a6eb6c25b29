"""3D Euler–Bernoulli beam element (pure functions on arrays).

Local axes: x' along the element from node 1 to node 2 (length L), y', z' principal axes.
Nodal DOFs in the order of :data:`modaltsb.conventions.DOF_NAMES`
``(ux, uy, uz, rx, ry, rz)``, node 1 then node 2 (12 DOFs).

* axial ``ux``: linear shape functions, stiffness EA/L, consistent mass m L/6 [2 1; 1 2];
* torsion ``rx``: linear shape functions, GJ/L, polar mass (ρI_p) L/6 [2 1; 1 2];
* bending in the x'–y' plane: v = uy with rz = +dv/dx (Hermite cubics, EI_z);
* bending in the x'–z' plane: w = uz with ry = −dw/dx (Hermite cubics, EI_y).

Rotary inertia of the bending sections is neglected (Euler–Bernoulli), the translational
mass is consistent.  See ``docs/theory.md`` for the derivation and references
(Przemieniecki 1968, Theory of Matrix Structural Analysis, §5 and §11).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "beam_matrices",
    "hermite",
    "point_matrix",
    "point_matrices",
    "rotation_vertical",
    "transform",
]

# local DOF indices of the four field components
_V = (1, 5, 7, 11)   # v1, rz1, v2, rz2   (rz = +v')
_W = (2, 4, 8, 10)   # w1, ry1, w2, ry2   (ry = -w')
_AX = (0, 6)
_TO = (3, 9)


def _hermite_k(L: float) -> np.ndarray:
    return np.array([[12, 6 * L, -12, 6 * L],
                     [6 * L, 4 * L**2, -6 * L, 2 * L**2],
                     [-12, -6 * L, 12, -6 * L],
                     [6 * L, 2 * L**2, -6 * L, 4 * L**2]]) / L**3


def _hermite_m(L: float) -> np.ndarray:
    return np.array([[156, 22 * L, 54, -13 * L],
                     [22 * L, 4 * L**2, 13 * L, -3 * L**2],
                     [54, 13 * L, 156, -22 * L],
                     [-13 * L, -3 * L**2, -22 * L, 4 * L**2]]) * L / 420


def beam_matrices(L: float, E: float, G: float, A: float, I_y: float, I_z: float, J: float,
                  m: float, rho_Ip: float) -> tuple[np.ndarray, np.ndarray]:
    """Local stiffness and consistent mass matrices of a 3D Euler–Bernoulli beam.

    Parameters
    ----------
    L : float
        Element length [m].
    E, G : float
        Young's and shear moduli [Pa].
    A : float
        Area for the axial stiffness [m²] (0 gives no axial stiffness).
    I_y, I_z : float
        Second moments of area about y' (bending in x'–z') and z' (bending in x'–y') [m⁴].
    J : float
        St-Venant torsion constant [m⁴].
    m : float
        Mass per unit length [kg m-1].
    rho_Ip : float
        Polar mass moment of inertia per unit length [kg m].

    Returns
    -------
    K, M : ndarray, shape (12, 12)
        Symmetric local stiffness [N m-1 …] and mass [kg …] matrices.
    """
    K = np.zeros((12, 12))
    M = np.zeros((12, 12))
    bar = np.array([[1.0, -1.0], [-1.0, 1.0]])
    bar_m = np.array([[2.0, 1.0], [1.0, 2.0]]) * L / 6
    K[np.ix_(_AX, _AX)] = E * A / L * bar
    M[np.ix_(_AX, _AX)] = m * bar_m
    K[np.ix_(_TO, _TO)] = G * J / L * bar
    M[np.ix_(_TO, _TO)] = rho_Ip * bar_m
    K[np.ix_(_V, _V)] = E * I_z * _hermite_k(L)
    M[np.ix_(_V, _V)] = m * _hermite_m(L)
    s = np.diag([1.0, -1.0, 1.0, -1.0])           # ry = -w'
    K[np.ix_(_W, _W)] = s @ (E * I_y * _hermite_k(L)) @ s
    M[np.ix_(_W, _W)] = s @ (m * _hermite_m(L)) @ s
    return K, M


def hermite(xi: np.ndarray, L: float) -> np.ndarray:
    """Hermite cubic shape functions and their first two x-derivatives.

    Parameters
    ----------
    xi : array_like
        Local coordinates s/L in [0, 1].
    L : float
        Element length [m].

    Returns
    -------
    ndarray, shape (3, n, 4)
        ``[N, dN/dx, d²N/dx²]`` for the nodal values (f1, f1', f2, f2') of a field f.
    """
    xi = np.atleast_1d(np.asarray(xi, dtype=float))
    N = np.stack([1 - 3 * xi**2 + 2 * xi**3, L * (xi - 2 * xi**2 + xi**3),
                  3 * xi**2 - 2 * xi**3, L * (-xi**2 + xi**3)], axis=-1)
    dN = np.stack([(-6 * xi + 6 * xi**2) / L, 1 - 4 * xi + 3 * xi**2,
                   (6 * xi - 6 * xi**2) / L, -2 * xi + 3 * xi**2], axis=-1)
    d2N = np.stack([(-6 + 12 * xi) / L**2, (-4 + 6 * xi) / L,
                    (6 - 12 * xi) / L**2, (-2 + 6 * xi) / L], axis=-1)
    return np.stack([N, dN, d2N])


def point_matrix(xi: np.ndarray, L: float, offset=(0.0, 0.0, 0.0),
                 derivative: int = 0) -> np.ndarray:
    """Motion of a point rigidly attached to the beam axis, from the 12 local nodal DOFs.

    The point lies at offset ``d = (0, d_y, d_z)`` from the axis at s = xi L; its
    displacement is u + θ × d (small rotations), its rotation θ.

    Parameters
    ----------
    xi : array_like
        Local coordinates s/L in [0, 1] (n points).
    L : float or array_like
        Element length [m] (one per point, or one for all).
    offset : array_like, shape (3,) or (n, 3)
        (d_x, d_y, d_z) of the point(s) from the axis [m], one for all points or one per
        point; d_x must be 0.
    derivative : {0, 1, 2}
        0: the motion; 1, 2: its first/second derivative with respect to x (used for
        the convective terms of a point moving along the beam).

    Returns
    -------
    ndarray, shape (n, 6, 12)
        Rows (ux, uy, uz, rx, ry, rz) of the point (or their x-derivatives).
    """
    xi, L, dy, dz = _points(xi, L, offset)
    return _point_matrix(xi, L, dy, dz, derivative, hermite(xi, L))


def point_matrices(xi: np.ndarray, L, offset=(0.0, 0.0, 0.0)) -> np.ndarray:
    """:func:`point_matrix` for derivatives 0, 1 and 2 at once (one Hermite evaluation).

    Parameters
    ----------
    xi : array_like
        Local coordinates s/L in [0, 1] (n points).
    L : float or array_like
        Element length [m].
    offset : array_like, shape (3,) or (n, 3)
        Offsets of the points from the axis [m] (d_x = 0).

    Returns
    -------
    ndarray, shape (3, n, 6, 12)
        ``point_matrix(xi, L, offset, d)`` for d = 0, 1, 2.
    """
    xi, L, dy, dz = _points(xi, L, offset)
    H = hermite(xi, L)
    return np.stack([_point_matrix(xi, L, dy, dz, d, H) for d in range(3)])


def _points(xi, L, offset):
    """xi (n,), L (n,) and the offsets dy, dz (n, 1) of points on a beam axis, checked."""
    xi = np.atleast_1d(np.asarray(xi, dtype=float))
    L = np.broadcast_to(np.asarray(L, dtype=float), xi.shape)
    off = np.asarray(offset, dtype=float)
    if off.shape not in ((3,), (xi.size, 3)):
        raise ValueError(f"offset of shape {off.shape}: expected (3,) or ({xi.size}, 3)")
    if np.any(off[..., 0] != 0.0):
        raise ValueError(f"offset = {offset!r}: the x-offset of a beam point must be 0")
    dy = np.broadcast_to(off[..., 1], xi.shape)[:, None]
    dz = np.broadcast_to(off[..., 2], xi.shape)[:, None]
    return xi, L, dy, dz


def _point_matrix(xi, L, dy, dz, derivative: int, H: np.ndarray) -> np.ndarray:
    """Rows (n, 6, 12) of :func:`point_matrix` from the Hermite values H (3, n, 4)."""
    n = xi.size
    P = np.zeros((n, 6, 12))
    if derivative == 0:
        dlin = np.stack([1 - xi, xi], axis=-1)
    elif derivative == 1:
        dlin = np.stack([-1.0 / L, 1.0 / L], axis=-1)
    else:
        dlin = np.zeros((n, 2))
    s = np.array([1.0, -1.0, 1.0, -1.0])   # w nodal values are (w1, -ry1, w2, -ry2)
    slope = H[derivative + 1] if derivative < 2 else _hermite_d3(L)
    v = np.zeros((n, 12)); v[:, _V] = H[derivative]
    w = np.zeros((n, 12)); w[:, _W] = H[derivative] * s
    rz = np.zeros((n, 12)); rz[:, _V] = slope            # rz = +v'
    ry = np.zeros((n, 12)); ry[:, _W] = -slope * s       # ry = -w'
    tx = np.zeros((n, 12)); tx[:, _TO] = dlin
    ux = np.zeros((n, 12)); ux[:, _AX] = dlin
    # u + θ × d with d = (0, dy, dz): (ry dz - rz dy, -rx dz, rx dy)
    P[:, 0] = ux + ry * dz - rz * dy
    P[:, 1] = v - tx * dz
    P[:, 2] = w + tx * dy
    P[:, 3] = tx
    P[:, 4] = ry
    P[:, 5] = rz
    return P


def translation_rows(xi: np.ndarray, L, offset, row: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Row ``uy`` (row 1) or ``uz`` (row 2) of :func:`point_matrix` (derivative 0) of each
    point, on the six element DOFs that the row reads.

    Parameters
    ----------
    xi : array_like
        Local coordinates s/L in [0, 1] (n points).
    L : float or array_like
        Element length [m].
    offset : array_like, shape (3,) or (n, 3)
        Offsets of the points from the axis [m] (d_x = 0).
    row : array_like of int, shape (n,)
        1 (lateral uy) or 2 (vertical uz) for each point.

    Returns
    -------
    dofs : ndarray of int, shape (n, 6)
        Element DOFs (0…11) the row reads: the bending pair of both nodes, then the two
        twists.
    coef : ndarray, shape (n, 6)
        Their coefficients: ``point_matrix(xi, L, offset, 0)[k, row[k], dofs[k]]``.
    """
    xi, L, dy, dz = _points(xi, L, offset)
    row = np.broadcast_to(np.asarray(row), xi.shape)
    if np.any((row != 1) & (row != 2)):
        raise ValueError("translation_rows: row must be 1 (uy) or 2 (uz)")
    lateral = row == 1
    arm = np.where(lateral, -dz[:, 0], dy[:, 0])         # uy = v − θx dz, uz = w + θx dy
    coef = translation_coefficients(xi, L, arm, lateral)
    dofs = np.where(lateral[:, None], np.array(_V + _TO), np.array(_W + _TO))
    return dofs, coef


def translation_coefficients(xi: np.ndarray, L, arm, lateral, derivative: int = 0
                             ) -> np.ndarray:
    """The six coefficients of :func:`translation_rows` for arrays of points, or of their
    x-derivatives.

    Parameters
    ----------
    xi : ndarray
        Local coordinates s/L in [0, 1], any shape.
    L : float or ndarray
        Element lengths [m], broadcast with ``xi``.
    arm : float or ndarray
        Lever arm of the twist: −d_z for a lateral row, d_y for a vertical row [m].
    lateral : bool or ndarray of bool
        True for the lateral row uy, False for the vertical row uz.
    derivative : int
        0, 1 or 2: the row of the translation or of its first or second x-derivative.

    Returns
    -------
    ndarray, shape xi.shape + (6,)
        Coefficients of (bending pair of node 1, bending pair of node 2, twist 1, twist 2).
    """
    x2 = xi * xi
    sign = np.where(lateral, 1.0, -1.0)                  # w nodal values (w1, -ry1, w2, -ry2)
    if derivative == 0:
        x3 = x2 * xi
        sL = sign * L
        return np.stack([1 - 3 * x2 + 2 * x3, sL * (xi - 2 * x2 + x3), 3 * x2 - 2 * x3,
                         sL * (x3 - x2), arm * (1 - xi), arm * xi], axis=-1)
    if derivative == 1:
        g = (6 * x2 - 6 * xi) / L
        tw = arm / L
        return np.stack([g, sign * (1 - 4 * xi + 3 * x2), -g, sign * (3 * x2 - 2 * xi),
                         -tw * np.ones_like(xi), tw * np.ones_like(xi)], axis=-1)
    if derivative == 2:
        h = (12 * xi - 6) / (L * L)
        z = np.zeros(np.broadcast(xi, L).shape)
        return np.stack([h, sign * (6 * xi - 4) / L, -h, sign * (6 * xi - 2) / L, z, z],
                        axis=-1)
    raise ValueError(f"derivative = {derivative}: must be 0, 1 or 2")


def _hermite_d3(L) -> np.ndarray:
    L = np.asarray(L, dtype=float)
    return np.stack([12 / L**3, 6 / L**2, -12 / L**3, 6 / L**2], axis=-1)


def rotation_vertical() -> np.ndarray:
    """Direction cosines of a member along global +z (a pier, base to top).

    Local x' = global z, y' = global y, z' = x' × y' = −global x.

    Returns
    -------
    ndarray, shape (3, 3)
        Rows are the local axes in global components.
    """
    return np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])


def transform(K_local: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Global element matrix ``Tᵀ K T`` with T = blockdiag(R, R, R, R).

    Parameters
    ----------
    K_local : ndarray (12, 12)
        Element matrix in local axes.
    R : ndarray (3, 3)
        Direction cosines (rows: local axes in global components).

    Returns
    -------
    ndarray (12, 12)
        The element matrix in global axes.
    """
    T = np.kron(np.eye(4), R)
    return T.T @ K_local @ T
