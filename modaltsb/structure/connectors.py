"""Connectors: discrete spring–dampers between points and continuous spring–damper layers.

Both are written with the relative displacement of their two attachment points, each point
rigidly attached to a beam axis (u_P = u + θ × d, :func:`modaltsb.structure.beam3d.point_matrix`):

* a discrete spring of stiffness k and damper c along direction n (a translation row of the
  point motion, or a rotation row for a rotational spring) adds k bᵀb to K and c bᵀb to C,
  with δ = b u = n·(P_B − P_A);
* a continuous layer of stiffness k [N m-2] between two parallel beams adds
  ∫ k bᵀ(x) b(x) dx, integrated exactly by 4-point Gauss–Legendre on each element of the
  interval between the merged nodes of both beams (the integrand is a polynomial of degree
  ≤ 6 there, so the integral is exact) — the consistent layer matrix, not a lumped one.
"""

from __future__ import annotations

import numpy as np

from modaltsb.structure.assembly import Assembler

__all__ = ["add_spring", "add_layer", "ROW"]

#: Row of the point motion that each connector direction acts on.
ROW = {"x": 0, "y": 1, "z": 2, "roll": 3}

_GAUSS_XI, _GAUSS_W = np.polynomial.legendre.leggauss(4)


def _relative_rows(a: tuple | None, b: tuple | None, row: int):
    """(dofs, coefficients) of n·(P_b − P_a) for one point pair; None means ground."""
    dofs, coefs = [], []
    for sign, end in ((-1.0, a), (1.0, b)):
        if end is None:
            continue
        member, s, offset = end
        d, c = member.point_rows([s], offset)
        dofs.append(d[0])
        coefs.append(sign * c[0, row])
    return np.concatenate(dofs), np.concatenate(coefs)


def add_spring(asm: Assembler, a: tuple | None, b: tuple | None, direction: str,
               k: float, c: float = 0.0) -> None:
    """Add a discrete spring–damper between two attached points.

    Parameters
    ----------
    asm : Assembler
        The component being assembled.
    a, b : tuple (Member, s, offset) or None
        The two points: a member, the position along its axis [m] and the offset from the
        axis [m]; None is the rigid ground.
    direction : {"x", "y", "z", "roll"}
        Global direction of the spring (roll: a rotational spring about x).
    k : float
        Stiffness [N m-1] (or [N m rad-1] for roll).
    c : float
        Viscous damping [N s m-1] (or [N m s rad-1]).
    """
    dofs, b_row = _relative_rows(a, b, ROW[direction])
    outer = np.outer(b_row, b_row)
    asm.add("K", dofs, k * outer)
    if c:
        asm.add("C", dofs, c * outer)


def add_layer(asm: Assembler, top: tuple, bottom: tuple | None, direction: str,
              k: float, c: float = 0.0) -> None:
    """Add a continuous spring–damper layer between two beams (or a beam and the ground).

    Parameters
    ----------
    asm : Assembler
        The component being assembled.
    top : tuple (Member, offset)
        The beam along whose elements the layer is integrated and the offset of the layer's
        line from its axis [m].
    bottom : tuple (Member, offset) or None
        The other beam and the offset of the same line from its axis; None is the ground.
    direction : {"y", "z"}
        Global direction of the layer's springs.
    k : float
        Stiffness per unit length [N m-2].
    c : float
        Damping per unit length [N s m-2].
    """
    row = ROW[direction]
    m_top, off_top = top
    breaks = m_top.s
    if bottom is not None:
        inner = bottom[0].s[(bottom[0].s > breaks[0]) & (bottom[0].s < breaks[-1])]
        breaks = np.unique(np.concatenate([breaks, inner]))
    # the four Gauss points of an interval lie on one element of each beam, so the
    # interval's matrix is Σ_g w_g b_gᵀ b_g on one set of DOFs
    L = np.diff(breaks)
    xs = (breaks[:-1, None] + (1 + _GAUSS_XI) / 2 * L[:, None]).ravel()
    ws = (_GAUSS_W * L[:, None] / 2)                                # (n_int, 4)
    d_top, c_top = m_top.point_rows(xs, off_top)
    dofs, rows = d_top, c_top[:, row]
    if bottom is not None:
        d_bot, c_bot = bottom[0].point_rows(xs, bottom[1])
        dofs = np.concatenate([d_bot, d_top], axis=1)
        rows = np.concatenate([-c_bot[:, row], rows], axis=1)
    n_int, n_e = len(L), dofs.shape[1]
    rows = rows.reshape(n_int, 4, n_e)
    mats = np.einsum("ig,igj,igk->ijk", ws, rows, rows)
    for i in range(n_int):
        d = dofs[4 * i]
        asm.add("K", d, k * mats[i])
        if c:
            asm.add("C", d, c * mats[i])
