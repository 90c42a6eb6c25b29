"""Mirror symmetry about the track centreline, and the half-size solves it gives.

The reflection y → −y maps the left rail onto the right one and every member on the axis
(slab, girder, bearing seats, piers) onto itself.  On the six DOFs of a node it acts as
(ux, uy, uz, rx, ry, rz) → (ux, −uy, uz, −rx, ry, −rz) (rotations are pseudo-vectors); on
a car's DOFs as y, roll, yaw → −, z, pitch → +; on the rail inputs as Z_left ↔ Z_right and
Y_left ↔ −Y_right.  Each of these is a signed permutation R (R² = I).  When R_s K R_s = K
(and M, C), the vehicle blocks and the contact rows are invariant in the same way, the
coupled system commutes with the reflection and splits exactly into a symmetric part
(R u = u) and an antisymmetric part (R u = −u).  A column whose excitation has one parity
keeps it for all time.

With the orthonormal bases P₊ and P₋ of the two subspaces (a DOF pair (i, m(i)) gives
(e_i ± s_i e_m(i))/√2; a DOF on the axis belongs to the parity of its sign),
S = P₊ S₊ P₊ᵀ + P₋ S₋ P₋ᵀ with S± = P±ᵀ S P±, so that for a column of parity p

    S⁻¹ b = P_p S_p⁻¹ P_pᵀ b,

one factor and one solve of about half the order.  Since every operator of a step commutes
with R, a column of parity p stays in the span of P_p for the whole crossing, so the
integration itself runs on the half coordinates y (q_s = P_p y, :meth:`Mirror.half`): the
factor of S_p, the products with P_pᵀ K P_p and P_pᵀ C P_p, the contact rows B P_p and a
state of n_p rows.  On the default FE model (20 616 DOFs: 9 566 symmetric, 11 050
antisymmetric) a solve with 400 columns takes 0.26 ms per column on the symmetric half and
0.38 ms on the antisymmetric one, against 0.75 ms on the whole (docs/performance.md).  The
vertical profile and the gauge are symmetric excitations, alignment and cross level
antisymmetric; the train's weight is symmetric.

:func:`model_mirror` builds the three maps and checks every invariance numerically; a model
that fails any check (an unsymmetric vehicle, a reduced structure whose internal modes are
not mapped DOF by DOF) gets no mirror and is solved whole.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

__all__ = ["SignedPermutation", "Mirror", "structure_mirror",
           "vehicle_mirror", "input_mirror", "model_mirror", "excitation_parity", "parity_of"]

#: Sign of each node DOF under y → −y.
NODE_SIGNS = {"ux": 1.0, "uy": -1.0, "uz": 1.0, "rx": -1.0, "ry": 1.0, "rz": -1.0}
#: Sign of each rigid-body DOF of a vehicle under y → −y (by the label's last part).
VEHICLE_SIGNS = {"x": 1.0, "y": -1.0, "z": 1.0, "roll": -1.0, "pitch": 1.0, "yaw": -1.0}
#: Sign of each rail-input direction under y → −y.
INPUT_SIGNS = {"Z": 1.0, "Y": -1.0}
#: Relative size below which a difference R A R − A counts as round-off.
TOLERANCE = 1e-12


@dataclass(frozen=True, eq=False)
class SignedPermutation:
    """An involution (R x)_i = s_i x_{m(i)} with R² = I.

    Attributes
    ----------
    index : ndarray of int (n,)
        m(i), the image of each coordinate.
    sign : ndarray (n,)
        s_i = ±1.
    """

    index: np.ndarray
    sign: np.ndarray

    @property
    def n(self) -> int:
        return len(self.index)

    def matrix(self) -> sp.csr_matrix:
        """R as a sparse matrix."""
        n = self.n
        return sp.csr_matrix((self.sign, (np.arange(n), self.index)), shape=(n, n))

    def apply(self, x: np.ndarray) -> np.ndarray:
        """R x along the first axis.

        Parameters
        ----------
        x : ndarray (n, ...)
            Vector or columns.

        Returns
        -------
        ndarray
            R x, of x's shape.
        """
        x = np.asarray(x)
        return self.sign.reshape((-1,) + (1,) * (x.ndim - 1)) * x[self.index]

    def basis(self, parity: int) -> sp.csr_matrix:
        """Orthonormal basis of the subspace R u = parity · u.

        Parameters
        ----------
        parity : {1, -1}
            The subspace.

        Returns
        -------
        scipy.sparse.csr_matrix (n, n_p)
            P_p: a column (e_i + parity s_i e_m(i))/√2 per pair, e_i per DOF with
            m(i) = i and s_i = parity.
        """
        i = np.arange(self.n)
        pair = self.index > i
        own = (self.index == i) & (self.sign == parity)
        first = np.flatnonzero(pair | own)                   # one column per pair or own DOF
        col = np.arange(len(first))
        is_pair = pair[first]
        c = np.where(is_pair, np.sqrt(0.5), 1.0)
        rows = np.concatenate([first, self.index[first[is_pair]]])
        cols = np.concatenate([col, col[is_pair]])
        vals = np.concatenate([c, parity * self.sign[first[is_pair]] * np.sqrt(0.5)])
        return sp.csr_matrix((vals, (rows, cols)), shape=(self.n, len(first)))


def _invariant(R_left: sp.csr_matrix, A, R_right: sp.csr_matrix) -> bool:
    """Whether R_left A R_right = A to round-off (A sparse or dense)."""
    A = sp.csr_matrix(A)
    scale = abs(A).max() if A.nnz else 0.0
    if scale == 0.0:
        return True
    d = (R_left @ A @ R_right - A).tocsr()
    return (abs(d).max() if d.nnz else 0.0) <= TOLERANCE * scale


def _mirror_label(label: str) -> str:
    return (label.replace("rail_left", "\0").replace("rail_right", "rail_left")
            .replace("\0", "rail_right"))


def structure_mirror(structure) -> SignedPermutation | None:
    """The reflection y → −y on the coordinates of an unreduced structure.

    Parameters
    ----------
    structure : Structure
        An assembled structure (:func:`modaltsb.reduction.synthesis.build_structure`).

    Returns
    -------
    SignedPermutation or None
        The map, or None when the structure is reduced (its internal coordinates are modes,
        not DOFs) or a DOF has no mirror image.
    """
    from modaltsb.reduction.craig_bampton import split_dofs
    if structure.method != "none":
        return None
    labels = [None] * structure.n_dofs
    for part in structure.parts:
        comp, p = part.component, part.placement
        i, b, _ = split_dofs(comp)
        order = np.concatenate([i, b])
        n_int = part.reduced.n_internal
        for k, g in enumerate(part.index):
            if g < 0:
                continue
            if k < n_int:
                labels[g] = f"{p.kind}{p.index}/{comp.labels[order[k]]}"
            else:
                labels[g] = "@" + p.interface[part.reduced.interface[k - n_int]]
    where = {lab: k for k, lab in enumerate(labels)}
    try:
        index = np.array([where[_mirror_label(lab)] for lab in labels], dtype=int)
        sign = np.array([NODE_SIGNS[lab.rsplit(".", 1)[1]] for lab in labels])
    except (KeyError, TypeError, AttributeError, IndexError):
        return None
    return SignedPermutation(index, sign)


def vehicle_mirror(labels) -> SignedPermutation | None:
    """The reflection on the train's DOFs: every rigid-body DOF maps onto itself.

    Parameters
    ----------
    labels : sequence of str
        DOF labels ``body.dof`` of all vehicles, in the order of q_v.

    Returns
    -------
    SignedPermutation or None
        None when a label's DOF has no known sign.
    """
    try:
        sign = np.array([VEHICLE_SIGNS[lab.rsplit(".", 1)[-1]] for lab in labels])
    except KeyError:
        return None
    return SignedPermutation(np.arange(len(sign)), sign.reshape(-1))


def input_mirror(vehicle, axle, side, direction) -> SignedPermutation | None:
    """The reflection on the rail inputs: left ↔ right of the same wheelset and direction.

    Parameters
    ----------
    vehicle, axle : ndarray of int (n_r,)
        Vehicle and axle of each input.
    side : ndarray of str (n_r,)
        ``left`` / ``right``.
    direction : ndarray of str (n_r,)
        ``Z`` / ``Y``.

    Returns
    -------
    SignedPermutation or None
        None when an input has no partner on the other rail.
    """
    other = {"left": "right", "right": "left"}
    where = {(int(v), int(a), str(s), str(d)): i
             for i, (v, a, s, d) in enumerate(zip(vehicle, axle, side, direction))}
    try:
        index = np.array([where[(int(v), int(a), other[str(s)], str(d))]
                          for v, a, s, d in zip(vehicle, axle, side, direction)], dtype=int)
        sign = np.array([INPUT_SIGNS[str(d)] for d in direction])
    except KeyError:
        return None
    return SignedPermutation(index, sign)


@dataclass(frozen=True, eq=False)
class Mirror:
    """The reflection y → −y of a coupled model whose every part is symmetric.

    Attributes
    ----------
    structure, vehicle, inputs : SignedPermutation
        The maps of q_s, q_v and the rail inputs r.
    bases : dict
        Parity (1, −1) → the orthonormal basis P_p of that half of q_s (formed once), its
        columns in the order of their position along the track when ``positions`` has it.
    halves : dict
        Parity → (whole model, its half model): :meth:`half`'s store.
    positions : dict
        Parity → x of each column of P_p [m], ascending (empty when not known): the half
        model's ``x_s``, which its active window needs (:mod:`modaltsb.solvers.window`).
    """

    structure: SignedPermutation
    vehicle: SignedPermutation
    inputs: SignedPermutation
    bases: dict
    halves: dict = field(default_factory=dict)
    positions: dict = field(default_factory=dict)

    def parity(self, r: np.ndarray, tol: float = TOLERANCE) -> int:
        """The parity of values at the rail inputs (:func:`parity_of` with the inputs' map).

        Parameters
        ----------
        r : ndarray (n_r, ...)
            Values at the inputs.
        tol : float
            Relative tolerance.

        Returns
        -------
        int
            +1, −1, or 0 for neither.
        """
        return parity_of(self.inputs, r, tol)

    def half(self, model, parity: int):
        """The coupled model restricted to the half of one parity (module docstring).

        Its structural coordinates are y with q_s = P_p y: the matrices P_pᵀ A P_p, the
        contact rows B P_p; the vehicle, its blocks and the inputs are unchanged.  Columns
        of parity p integrate on it exactly as on the whole model.  Formed once per parity
        and kept (every block of a run shares it).

        Parameters
        ----------
        model : CoupledModel
            The whole model this mirror belongs to.
        parity : {1, -1}
            The columns' parity.

        Returns
        -------
        CoupledModel
            On n_p coordinates, with no mirror of its own.
        """
        if parity not in (1, -1):
            raise ValueError(f"parity = {parity!r}: allowed 1 or -1")
        hit = self.halves.get(parity)
        if hit is not None and hit[0] is model:
            return hit[1]
        P = self.bases[parity]
        Pt = P.T.tocsr()
        A = {name: (Pt @ sp.csr_matrix(getattr(model, name)) @ P).tocsr()
             for name in ("M_s", "C_s", "K_s")}
        half = dataclasses.replace(model, **A, reader=model.reader.on_basis(P), mirror=None,
                                   x_s=self.positions.get(parity))
        self.halves[parity] = (model, half)
        return half


def model_mirror(model, vehicle_labels, input_vehicle, input_axle, input_side,
                 input_dir, structure, times: np.ndarray | None = None) -> Mirror | None:
    """The mirror of a coupled model, or None when any part of it is not symmetric.

    Checks, each to :data:`TOLERANCE` relative: R_s A R_s = A for the structure's K, M, C;
    R_v A R_v = A for the vehicle's M, C, K; the coupling blocks (R_v A R_r, R_r A R_v,
    R_r A R_r); the weights (R_v f_q = f_q, R_r f_r = f_r); mirrored inputs at the same x;
    and the contact rows R_r [B; B'; B''] R_s = [B; B'; B''] at ``times``.

    Parameters
    ----------
    model : CoupledModel
        The coupled model (FE structure, no system modes).
    vehicle_labels : sequence of str
        The train's DOF labels.
    input_vehicle, input_axle : ndarray of int (n_r,)
    input_side, input_dir : ndarray of str (n_r,)
        What each rail input is.
    structure : Structure
        The assembled structure of the model.
    times : ndarray, optional
        Instants at which the contact rows are checked [s] (default: t = 0).

    Returns
    -------
    Mirror or None
    """
    if structure is None or model.modal is not None or model.reader is None:
        return None
    Ms = structure_mirror(structure)
    Mv = vehicle_mirror(vehicle_labels)
    Mr = input_mirror(input_vehicle, input_axle, input_side, input_dir)
    if Ms is None or Mv is None or Mr is None or Ms.n != model.n_s:
        return None
    Rs, Rv, Rr = Ms.matrix(), Mv.matrix(), Mr.matrix()
    pairs = [(Rs, model.K_s, Rs), (Rs, model.M_s, Rs), (Rs, model.C_s, Rs)]
    pairs += [(Rv, getattr(model, a), Rv) for a in ("M_v", "C_v", "K_v")]
    pairs += [(Rv, getattr(model, a), Rr) for a in ("M_qr", "C_qr", "C_qe", "K_qr")]
    pairs += [(Rr, getattr(model, a), Rv) for a in ("M_rq", "C_rq", "K_rq")]
    pairs += [(Rr, getattr(model, a), Rr) for a in ("M_rr", "C_rr", "C_re", "K_rr")]
    if not all(_invariant(L, A, R) for L, A, R in pairs):
        return None
    if parity_of(Mr, model.f_r) != 1 or parity_of(Mv, model.f_q) != 1:
        return None
    if not np.array_equal(model.x0[Mr.index], model.x0):
        return None
    Rr3 = sp.block_diag([Rr] * 3, format="csr")
    times = np.zeros(1) if times is None else np.asarray(times, dtype=float)
    X = model.x0[None, :] + model.speed * times[:, None]
    if not all(_invariant(Rr3, rows.Bh, Rs) for rows in model.reader.at_many(X)):
        return None
    bases, positions = {}, {}
    x = structure.coordinate_x()
    for p in (1, -1):
        P = Ms.basis(p)
        A = abs(P).T.tocsr()                      # a column: one DOF or a mirror pair
        xc = (A @ x) / (A @ np.ones(len(x)))      # (the pair's DOFs share their x)
        order = np.argsort(xc, kind="stable")
        bases[p], positions[p] = P[:, order].tocsr(), xc[order]
    if not all(np.all(np.isfinite(xp)) for xp in positions.values()):
        positions = {}                            # no position for some coordinate: no window
    return Mirror(Ms, Mv, Mr, bases, positions=positions)


def parity_of(perm: SignedPermutation, x: np.ndarray, tol: float = TOLERANCE) -> int:
    """The parity of x under a signed permutation.

    Parameters
    ----------
    perm : SignedPermutation
        The map R.
    x : ndarray (n, ...)
        Vector or columns, mapped along the first axis.
    tol : float
        Relative tolerance of R x = ±x (to max |x|).

    Returns
    -------
    int
        +1 if R x = x (also for x = 0), −1 if R x = −x, else 0.
    """
    x = np.asarray(x)
    scale = float(np.abs(x).max()) if x.size else 0.0
    if scale == 0.0:
        return 1
    Rx = perm.apply(x)
    for p in (1, -1):
        if float(np.abs(Rx - p * x).max()) <= tol * scale:
            return p
    return 0


def excitation_parity(model, excitation) -> int:
    """The parity the columns of an excitation keep on a model (0: none, or no mirror).

    The claimed ``excitation.parity`` is checked against the model's mirror: the weight of
    a gravity column is symmetric, and the irregularity at the inputs is sampled at eight
    positions spread over the first 200 m beyond the train.

    Parameters
    ----------
    model : CoupledModel
        The coupled model.
    excitation : Excitation
        The columns' excitation.

    Returns
    -------
    int
        ``excitation.parity`` when the model has a mirror, else 0.

    Raises
    ------
    ValueError
        When the excitation does not have the parity it claims.
    """
    p, mirror = int(excitation.parity), model.mirror
    if p == 0 or mirror is None:
        return 0
    if p not in (1, -1):
        raise ValueError(f"Excitation.parity = {p!r}: allowed 1, -1 or 0")
    if p == -1 and np.any(np.asarray(excitation.gravity) != 0):
        raise ValueError("Excitation.parity = -1 with a gravity column: the train's "
                         "weight is mirror-symmetric (parity +1)")
    if excitation.irregularity is not None:
        for d in np.linspace(0.0, 200.0, 8):
            r = excitation.irregularity(model.x0 + d)
            for part in r:
                q = mirror.parity(part)
                if q != p and np.any(part != 0):
                    raise ValueError(
                        f"Excitation.parity = {p:+d}, but the irregularity at the inputs "
                        f"{d:g} m ahead of the start has parity {q:+d} (0: neither)")
    return p
