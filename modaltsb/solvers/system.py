"""The coupled train–structure system and the algebra every stepper shares.

:class:`CoupledModel` (structure + train in the form of :mod:`modaltsb.solvers.coupled`'s
docstring), :class:`Excitation` (what drives the columns) and :class:`StepRecord` (the state
handed to the output callback), plus the pieces that do not depend on how the structure is
represented: the irregularity inputs, the Newmark predictors, the vehicle side of the
residual, the time-invariant vehicle blocks of the contact system and its solve.  The
steppers (:mod:`~modaltsb.solvers.coupled` for a sparse or dense structure,
:mod:`~modaltsb.solvers.modal` for diagonal system modes) import from here and never
from each other, except for the one dispatch in :func:`modaltsb.solvers.coupled.integrate`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Callable

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.linalg.blas import daxpy, zaxpy

from modaltsb.errors import SolverError
from modaltsb.interaction.contact import ContactReader, ContactRows
from modaltsb.solvers.newmark import Scheme

__all__ = ["CoupledModel", "Excitation", "StepRecord", "SmallOps", "small_ops",
           "contact_solve", "lu_solve", "irregularity", "step_irregularity",
           "total_inputs", "axpy", "predict", "predictor_coefficients", "check_finite",
           "rail_force", "vehicle_terms", "weighted", "spmm", "is_complex"]


@dataclass(frozen=True, eq=False)
class CoupledModel:
    """Structure + train in the form of the module docstring.

    Attributes
    ----------
    M_s, C_s, K_s : sparse (n_s, n_s)
        Structural matrices (n_s = 0 for rigid track).
    M_v, C_v, K_v : ndarray (n_v, n_v)
        Block-diagonal vehicle matrices.
    M_qr, C_qr, C_qe, K_qr : ndarray (n_v, n_r)
    M_rq, C_rq, K_rq : ndarray (n_r, n_v)
    M_rr, C_rr, C_re, K_rr : ndarray (n_r, n_r)
    f_q : ndarray (n_v,); f_r : ndarray (n_r,)
        Weight on the vehicle DOFs and passed to the rails [N].
    x0 : ndarray (n_r,)
        Position of each rail input at t = 0 [m].
    speed : float
        Train speed v [m s-1].
    reader : ContactReader or None
        Contact rows on the structure (None for rigid track).
    modal : ModalStructure or None
        When given, q_s are the system-modal coordinates η (q = Φ η) and M_s, C_s, K_s
        are the modal matrices.
    mirror : Mirror or None
        The reflection y → −y when every part of the model is mirror-symmetric
        (:func:`modaltsb.solvers.mirror.model_mirror`): columns of one parity are then
        solved on half the structure.
    x_s : ndarray (n_s,) or None
        Position along the track of each structural coordinate [m], ascending, when the
        coordinates are ordered so (the mirror halves of an FE structure).
    window : WindowSpec or None
        The active window (:mod:`modaltsb.solvers.window`): with ``x_s``, the stepper
        integrates only the coordinates near the train and keeps the rest at rest.
    """

    M_s: object
    C_s: object
    K_s: object
    M_v: np.ndarray
    C_v: np.ndarray
    K_v: np.ndarray
    M_qr: np.ndarray
    C_qr: np.ndarray
    C_qe: np.ndarray
    K_qr: np.ndarray
    M_rq: np.ndarray
    C_rq: np.ndarray
    K_rq: np.ndarray
    M_rr: np.ndarray
    C_rr: np.ndarray
    C_re: np.ndarray
    K_rr: np.ndarray
    f_q: np.ndarray
    f_r: np.ndarray
    x0: np.ndarray
    speed: float
    reader: ContactReader | None
    modal: object = None
    mirror: object = None
    x_s: np.ndarray | None = None
    window: object = None

    @property
    def n_s(self) -> int:
        return 0 if self.M_s is None else self.M_s.shape[0]

    @property
    def n_v(self) -> int:
        return self.M_v.shape[0]

    @property
    def n_r(self) -> int:
        return len(self.x0)

    @cached_property
    def vehicle_blocks(self):
        """The vehicle-side operator by car blocks (:func:`vehicle_operator`), or None."""
        return vehicle_operator(self)

    def positions(self, t: float) -> np.ndarray:
        """x of every rail input at time t [m]."""
        return self.x0 + self.speed * t

    def contact(self, t: float) -> ContactRows | None:
        """Contact rows at time t (None on rigid track); in modal coordinates B Φ when the
        structure is modal."""
        if self.reader is None:
            return None
        return self._modal_rows(self.reader.at(self.positions(t)))

    def contacts(self, times: np.ndarray, chunk: int = 256):
        """The contact rows at each of ``times`` [s], evaluated in chunks of instants
        (one vectorised call per chunk); yields None on rigid track.

        Parameters
        ----------
        times : ndarray (n_t,)
            Instants [s], in the order the stepper needs them.
        chunk : int
            Instants per vectorised evaluation.

        Yields
        ------
        ContactRows or None
        """
        times = np.asarray(times, dtype=float)
        for lo in range(0, len(times), chunk):
            t = times[lo:lo + chunk]
            if self.reader is None:
                yield from (None for _ in t)
                continue
            for rows in self.reader.at_many(self.x0[None, :] + self.speed * t[:, None]):
                yield self._modal_rows(rows)

    def _modal_rows(self, rows: ContactRows) -> ContactRows:
        if self.modal is None:
            return rows
        return ContactRows(rows.keys, rows.coef, rows.x, None, None, self.modal.Phi.shape[1],
                           dense=np.asarray(rows.Bh @ self.modal.Phi))


@dataclass(frozen=True)
class Excitation:
    """What drives the columns.

    Attributes
    ----------
    gravity : ndarray (n_col,)
        γ of each column (1: the train's weight acts, 0: not).
    irregularity : callable or None
        ``irregularity(x) -> (r, dr/dx, d²r/dx²)``, each (n_r, n_col), the rail irregularity
        at the inputs' positions x (n_r,) [m, -, m-1]; None for perfect track.
    parity : int
        +1 when every column is mirror-symmetric about the track centreline (the train's
        weight, vertical profile, gauge), −1 when every column is antisymmetric (alignment,
        cross level), 0 for neither or unknown.  On a model with a ``mirror`` the claim is
        checked before any step (:func:`modaltsb.solvers.mirror.excitation_parity`), and
        :func:`modaltsb.solvers.deterministic.on_half` integrates such columns on that half
        of the structure.
    """

    gravity: np.ndarray
    irregularity: Callable | None = None
    parity: int = 0

    @property
    def n_col(self) -> int:
        return len(self.gravity)


@dataclass
class StepRecord:
    """State handed to the output callback at every stored time.

    The arrays may be the integrator's working state, updated in place after the callback
    returns (the modal fast path does so): a callback that keeps them must copy them."""

    t: float
    u_s: np.ndarray
    v_s: np.ndarray
    a_s: np.ndarray
    u_v: np.ndarray
    v_v: np.ndarray
    a_v: np.ndarray
    r: np.ndarray
    r_dot: np.ndarray
    r_ddot: np.ndarray
    F_r: np.ndarray


def irregularity(model: CoupledModel, exc: Excitation, t: float):
    """Irregularity inputs (r, ṙ, r̈) of every column at time t.

    Parameters
    ----------
    model : CoupledModel
        The coupled system (input positions, speed).
    exc : Excitation
        The columns' excitation.
    t : float
        Time [s].

    Returns
    -------
    tuple of ndarray, each (n_r, n_col)
        r [m], ṙ = v dr/dx [m s-1], r̈ = v² d²r/dx² [m s-2] (zeros for perfect track).
    """
    v = model.speed
    shape = (model.n_r, exc.n_col)
    if exc.irregularity is None:
        z = np.zeros(shape)
        return z, z, z
    r, r1, r2 = exc.irregularity(model.positions(t))
    return r, v * r1, v * v * r2


def total_inputs(v, Bu, B1u, B2u, Bv, B1v, Ba, irr):
    """Total r, ṙ, r̈ at the inputs from the rail products and the irregularity.

    Parameters
    ----------
    v : float
        Speed [m s-1].
    Bu, B1u, B2u, Bv, B1v, Ba : ndarray or float
        B u, B′u, B″u, B v, B′v, B a of the structural state.
    irr : tuple of ndarray
        Irregularity (r, ṙ, r̈) at the inputs.

    Returns
    -------
    tuple of ndarray
        r [m], ṙ [m s-1], r̈ [m s-2] at the inputs.
    """
    r_irr, rd_irr, rdd_irr = irr
    return (Bu + r_irr, Bv + v * B1u + rd_irr,
            Ba + 2 * v * B1v + v * v * B2u + rdd_irr)


def step_irregularity(model: CoupledModel, exc: Excitation, t1: float, dt: float,
                       af: float):
    """Irregularity inputs of the step to t1, weighted as the loads in newmark.py:
    (1 − α_f) f_{n+1} + α_f f_n.

    Parameters
    ----------
    model : CoupledModel
        The coupled system.
    exc : Excitation
        The columns' excitation.
    t1 : float
        End of the step [s].
    dt : float
        Time step [s].
    af : float
        α_f of the scheme [1].

    Returns
    -------
    tuple of ndarray
        Weighted (r, ṙ, r̈), each (n_r, n_col).
    """
    irr = irregularity(model, exc, t1)
    if af:
        irr_old = irregularity(model, exc, t1 - dt)
        irr = tuple((1 - af) * b + af * a for a, b in zip(irr_old, irr))
    return irr


def predictor_coefficients(dt: float, scheme: Scheme) -> tuple[float, float, float]:
    """(c_uv, c_ua, c_va) of the Newmark predictors u_p = u + c_uv v + c_ua a and
    v_p = v + c_va a (newmark.py's convention).

    Parameters
    ----------
    dt : float
        Time step [s].
    scheme : Scheme
        The integration scheme.

    Returns
    -------
    tuple of float
        c_uv [s], c_ua [s²], c_va [s].
    """
    return dt, dt * dt * (0.5 - scheme.beta), dt * (1 - scheme.gamma)


def axpy(alpha: float, x: np.ndarray, y: np.ndarray) -> None:
    """y += α x in place, in one pass (BLAS for C-ordered float64 or complex128 arrays of
    one dtype), without a temporary of the size of x.

    Parameters
    ----------
    alpha : float
        Real factor.
    x, y : ndarray
        Same shape; y is updated.
    """
    if (x.dtype == y.dtype and x.flags.c_contiguous and y.flags.c_contiguous
            and x.dtype in (np.float64, np.complex128)):
        f = daxpy if x.dtype == np.float64 else zaxpy
        f(x.reshape(-1), y.reshape(-1), a=alpha)
    else:
        y += alpha * x


def predict(u, v, a, dt: float, scheme: Scheme):
    """Newmark predictors u_p, v_p (newmark.py's convention) and the α_f-weighted states
    u_w = α_f u + (1 − α_f) u_p, v_w likewise (the predictors themselves when α_f = 0).

    Parameters
    ----------
    u, v, a : ndarray
        Displacement, velocity and acceleration at t_n.
    dt : float
        Time step [s].
    scheme : Scheme
        The integration scheme.

    Returns
    -------
    tuple of ndarray
        (u_p, v_p, u_w, v_w).
    """
    af = scheme.alpha_f
    c_uv, c_ua, c_va = predictor_coefficients(dt, scheme)
    up = u + c_uv * v + c_ua * a
    vp = v + c_va * a
    if not af:
        return up, vp, up, vp
    return up, vp, af * u + (1 - af) * up, af * v + (1 - af) * vp


def check_finite(model: CoupledModel, n: int, t1: float, *states: np.ndarray) -> None:
    """Raise SolverError when a state of step n (at t1 [s]) holds a non-finite entry.

    One pass per state: its sum is finite unless an entry is not (or the sum overflows,
    then every entry is checked).

    Parameters
    ----------
    model : CoupledModel
        The coupled system (for the leading input's position in the message).
    n : int
        Step number.
    t1 : float
        Time of the step [s].
    *states : ndarray
        The states to check.

    Raises
    ------
    SolverError
        With the step, the time and the leading input's position.
    """
    for x in states:
        if not (np.isfinite(np.sum(x)) or np.all(np.isfinite(x))):
            raise SolverError(f"non-finite state at step {n}, t = {t1:.5f} s (the leading "
                              f"input at x = {model.positions(t1).max():.3f} m)")


#: The vehicle-side operator's blocks, in the order of its operand
#: [r̈; ṙ; ṙ_e; r; q̇_v; q_v; q̈_v]: rows on the rails, rows on the vehicle DOFs.
_RAIL_ROWS = ("M_rr", "C_rr", "C_re", "K_rr", "C_rq", "K_rq", "M_rq")
_VEHICLE_ROWS = ("M_qr", "C_qr", "C_qe", "K_qr", "C_v", "K_v", "M_v")


@dataclass(frozen=True, eq=False)
class VehicleOperator:
    """[ρ; h] = [[M_rr C_rr C_re K_rr C_rq K_rq M_rq]; [M_qr C_qr C_qe K_qr C_v K_v M_v]]
    [r̈; ṙ; ṙ_e; r; q̇_v; q_v; q̈_v] by the blocks of a train's cars.

    A car's inputs and DOFs couple only among themselves, so the fourteen dense blocks of
    the coupled model are block-diagonal by car.  When every car has as many inputs and
    DOFs as the others, numbered car after car, an operand part is a stack of the cars'
    parts (a reshape, no copy), and one batched product per part does the work of two
    dense ones: the residual's vehicle terms and the rail force for 400 columns of the
    default train took 1.5 + 0.7 ms against 3.6 + 1.7 ms (an eighth of the flops;
    measured, docs/performance.md).

    Attributes
    ----------
    blocks : tuple of ndarray
        Per operand part, the cars' blocks (n_b, w_r + w_v, w_j): rows on the car's w_r
        inputs, then on its w_v DOFs; w_j = w_r for the input parts, w_v for the others.
    n_b, w_r, w_v : int
        Cars, inputs of a car and DOFs of a car.
    """

    blocks: tuple
    n_b: int
    w_r: int
    w_v: int

    def apply(self, parts: tuple, a_v=None, rail_only: bool = False):
        """(ρ, h) for the operand parts (r̈, ṙ, ṙ_e, r, q̇_v, q_v) and q̈_v (None: no
        acceleration term).

        Parameters
        ----------
        parts : tuple of ndarray
            Six arrays (n_r or n_v, n_col), in the operand's order.
        a_v : ndarray (n_v, n_col), optional
            Vehicle accelerations.
        rail_only : bool
            Form ρ only (h is then None).

        Returns
        -------
        rho : ndarray (n_r, n_col)
        h : ndarray (n_v, n_col) or None
        """
        parts = parts + ((a_v,) if a_v is not None else ())
        if any(x.ndim != 2 for x in parts):
            raise ValueError("VehicleOperator.apply: operands of shape (rows, columns)")
        k = parts[0].shape[1:]
        rows = slice(0, self.w_r) if rail_only else slice(None)
        acc = tmp = None
        for A, x in zip(self.blocks, parts):
            y = x.reshape((self.n_b, -1) + k)
            if acc is None:
                acc = np.matmul(A[:, rows], y)
                tmp = np.empty_like(acc)
            elif np.result_type(A, y) == acc.dtype:
                acc += np.matmul(A[:, rows], y, out=tmp)
            else:
                acc = acc + np.matmul(A[:, rows], y)
        rho = acc[:, :self.w_r].reshape((-1,) + k)
        return rho, None if rail_only else acc[:, self.w_r:].reshape((-1,) + k)


def vehicle_operator(model: CoupledModel) -> VehicleOperator | None:
    """The car blocks of the model's vehicle-side operator, or None when the inputs and
    DOFs form a single block, or blocks of unequal sizes or not numbered car by car.

    Parameters
    ----------
    model : CoupledModel
        The coupled system.

    Returns
    -------
    VehicleOperator or None
    """
    from scipy.sparse.csgraph import connected_components
    n_r, n_v = model.n_r, model.n_v
    if not n_r or not n_v:
        return None
    A = np.zeros((n_r + n_v, n_r + n_v), bool)       # inputs, then vehicle DOFs
    for i, (rname, qname) in enumerate(zip(_RAIL_ROWS, _VEHICLE_ROWS)):
        cols = slice(0, n_r) if i < 4 else slice(n_r, None)
        A[:n_r, cols] |= getattr(model, rname) != 0
        A[n_r:, cols] |= getattr(model, qname) != 0
    n_b, label = connected_components(sp.csr_matrix(A | A.T), directed=False)
    if n_b < 2 or n_r % n_b or n_v % n_b:
        return None
    w_r, w_v = n_r // n_b, n_v // n_b
    # car b must own inputs b w_r … and DOFs b w_v …, in the order of its label
    first = label[np.arange(n_b) * w_r]
    if (not np.array_equal(label[:n_r], np.repeat(first, w_r))
            or not np.array_equal(label[n_r:], np.repeat(first, w_v))):
        return None
    blocks = []
    for j, (rname, qname) in enumerate(zip(_RAIL_ROWS, _VEHICLE_ROWS)):
        w = w_r if j < 4 else w_v
        blocks.append(np.ascontiguousarray(np.concatenate(
            [_car_diagonal(getattr(model, rname), n_b, w_r, w),
             _car_diagonal(getattr(model, qname), n_b, w_v, w)], axis=1)))
    return VehicleOperator(tuple(blocks), n_b, w_r, w_v)


def _car_diagonal(A: np.ndarray, n_b: int, w_i: int, w_j: int) -> np.ndarray:
    """The diagonal blocks (n_b, w_i, w_j) of A (n_b w_i × n_b w_j), car by car."""
    b = np.arange(n_b)
    return np.ascontiguousarray(A.reshape(n_b, w_i, n_b, w_j)[b, :, b])


def rail_force(model, gamma, u_v, v_v, a_v, r, r_dot, r_ddot, re_dot):
    """F_r: force of the vehicles on the rails along +z/+y at each input [N].

    Parameters
    ----------
    model : CoupledModel
        The coupled system (vehicle blocks).
    gamma : ndarray (n_col,)
        Gravity weight of each column.
    u_v, v_v, a_v : ndarray (n_v, n_col)
        Vehicle displacement, velocity, acceleration.
    r, r_dot, r_ddot : ndarray (n_r, n_col)
        Total rail inputs and their rates.
    re_dot : ndarray (n_r, n_col)
        Elastic rail velocity ṙ_e = B q̇_s.

    Returns
    -------
    ndarray (n_r, n_col)
        F_r [N].
    """
    op = model.vehicle_blocks
    if op is not None and r.ndim == 2:
        rho, _ = op.apply((r_ddot, r_dot, re_dot, r, v_v, u_v), a_v, rail_only=True)
        return np.outer(model.f_r, gamma) - rho
    return (np.outer(model.f_r, gamma) - model.M_rq @ a_v - model.M_rr @ r_ddot
            - model.C_rq @ v_v - model.C_rr @ r_dot - model.C_re @ re_dot
            - model.K_rq @ u_v - model.K_rr @ r)


def vehicle_terms(model, gamma, ra, rv, re, ru, wa, wv, wu, a_v, v_v, u_v):
    """F_r = f_r γ − ρ (the force on the rails) and g_v of the residual.

    Parameters
    ----------
    model : CoupledModel
        The coupled system.
    gamma : ndarray (n_col,)
        Gravity weight of each column.
    ra, rv, re, ru : ndarray (n_r, n_col)
        The inputs' r̈, ṙ, ṙ_e, r (already weighted).
    wa, wv, wu : float
        Weights of the vehicle's acceleration, velocity and displacement products.
    a_v, v_v, u_v : ndarray (n_v, n_col)
        Vehicle states.

    Returns
    -------
    F_r : ndarray (n_r, n_col)
        Force on the rails [N].
    g_v : ndarray (n_v, n_col)
        Vehicle part of the residual [N].
    """
    op = model.vehicle_blocks
    if op is not None and ra.ndim == 2:
        rho, h = op.apply((ra, rv, re, ru, _scaled(wv, v_v), _scaled(wu, u_v)),
                          _scaled(wa, a_v) if wa else None)
        return np.outer(model.f_r, gamma) - rho, np.outer(model.f_q, gamma) - h
    rho = (model.M_rr @ ra + model.C_rr @ rv + model.C_re @ re + model.K_rr @ ru
           + weighted(wv, model.C_rq, v_v) + weighted(wu, model.K_rq, u_v))
    g_v = (np.outer(model.f_q, gamma) - weighted(wv, model.C_v, v_v)
           - weighted(wu, model.K_v, u_v) - model.M_qr @ ra - model.C_qr @ rv
           - model.C_qe @ re - model.K_qr @ ru)
    if wa:                     # α_m = 0 (Newmark): the accelerations carry no weight
        rho += wa * (model.M_rq @ a_v)
        g_v -= wa * (model.M_v @ a_v)
    return np.outer(model.f_r, gamma) - rho, g_v


def _scaled(w: float, x: np.ndarray) -> np.ndarray:
    """w x, without a copy for w = 1."""
    return x if w == 1.0 else w * x


def spmm(A, x: np.ndarray) -> np.ndarray:
    """A x, with a complex x applied to a real sparse A as real columns.

    SciPy upcasts a real sparse matrix to complex (a copy of its entries) for a complex
    operand; reading the C-ordered complex columns as interleaved real ones (``view``)
    gives the same product with the real kernel: 45 → 31 ms for K (190 616 entries) times
    200 complex columns, measured (docs/performance.md).

    Parameters
    ----------
    A : sparse or dense matrix (m, n)
        Operator.
    x : ndarray (n,) or (n, k)
        Operand, real or complex.

    Returns
    -------
    ndarray (m,) or (m, k)
        A x.
    """
    if sp.issparse(A) and A.dtype.kind != "c" and x.dtype == np.complex128:
        x2 = np.ascontiguousarray(x.reshape(x.shape[0], -1))
        y = np.ascontiguousarray(A @ x2.view(np.float64)).view(np.complex128)
        return y.reshape((A.shape[0],) + x.shape[1:])
    return A @ x


def weighted(w: float, A, x: np.ndarray):
    """w A x, or 0 without forming A x when w = 0.

    Parameters
    ----------
    w : float
        Weight.
    A : matrix
        Sparse or dense operator.
    x : ndarray
        Operand.

    Returns
    -------
    ndarray or float
        w A x, or 0.0.
    """
    return w * spmm(A, x) if w else 0.0


@dataclass(frozen=True)
class SmallOps:
    """Time-invariant blocks of cm M + cc C + ck K of the coupled system (module docstring):
    X, Y on the rail side, W and S_v on the vehicle side, S_v⁻¹ W, and
    Q = X − Y S_v⁻¹ W (the contact system is I + Q G)."""

    X: np.ndarray
    Y: np.ndarray
    W: np.ndarray
    Sv_lu: object
    SvW: np.ndarray
    Q: np.ndarray

    #: No vehicle DOFs and no rail-side blocks (moving loads): the structure's
    #: acceleration needs no contact system, μ = 0.
    uncoupled: bool
    #: Q by blocks of inputs that couple only among themselves (one block per car):
    #: (rows (n_b, b_i), columns (n_b, b_j), values (n_b, b_i, b_j)), padded with the
    #: index n_r (rows) and 3 n_r (columns) of a zero row; None when Q has one block.
    blocks: tuple | None = None
    #: Y, S_v⁻¹ and S_v⁻¹ W by the cars of :class:`VehicleOperator` (inputs and DOFs
    #: numbered car by car): (Y (n_b, w_r, w_v), S_v⁻¹ (n_b, w_v, w_v), S_v⁻¹ W
    #: (n_b, w_v, 3 w_r)); None when the train is not in equal car blocks.
    cars: tuple | None = None

    def vehicle_solve(self, g_v: np.ndarray) -> np.ndarray:
        """S_v⁻¹ g_v, by the car blocks for many columns.

        Parameters
        ----------
        g_v : ndarray (n_v, n_col)
            Vehicle right-hand sides (real or complex) [N, N m].

        Returns
        -------
        ndarray (n_v, n_col)
            [m s-2, rad s-2] for a step's weights.
        """
        if self.cars is None or g_v.ndim != 2 or g_v.shape[1] <= 4:
            return lu_solve(self.Sv_lu, g_v)
        n_b, w_v = self.cars[1].shape[:2]
        return np.matmul(self.cars[1], g_v.reshape(n_b, w_v, -1)).reshape(g_v.shape)

    def Y_times(self, x_v: np.ndarray) -> np.ndarray:
        """Y x_v (n_r, n_col), by the car blocks for many columns.

        Parameters
        ----------
        x_v : ndarray (n_v, n_col)
            Vehicle accelerations [m s-2, rad s-2] (or another vehicle-DOF operand).

        Returns
        -------
        ndarray (n_r, n_col)
            Forces at the inputs [N] for accelerations.
        """
        if self.cars is None or x_v.ndim != 2 or x_v.shape[1] <= 4:
            return self.Y @ x_v
        Yb = self.cars[0]
        n_b, w_r, w_v = Yb.shape
        return np.matmul(Yb, x_v.reshape(n_b, w_v, -1)).reshape(n_b * w_r, -1)

    def SvW_times(self, p: np.ndarray) -> np.ndarray:
        """S_v⁻¹ W p (n_v, n_col) for p = [B; B'; B''] parts (3 n_r, n_col), by the car
        blocks for many columns.

        Parameters
        ----------
        p : ndarray (3 n_r, n_col)
            Contact-row values (accelerations [m s-2] and their x-derivatives [s-2],
            [m-1 s-2] for a step).

        Returns
        -------
        ndarray (n_v, n_col)
            [m s-2, rad s-2] for a step's weights.
        """
        if self.cars is None or p.ndim != 2 or p.shape[1] <= 4:
            return self.SvW @ p
        Wb = self.cars[2]
        n_b, w_v, w3 = Wb.shape
        k = p.shape[1]
        pb = p.reshape(3, n_b, w3 // 3, k).transpose(1, 0, 2, 3).reshape(n_b, w3, k)
        return np.matmul(Wb, pb).reshape(n_b * w_v, k)

    def Q_times(self, X: np.ndarray) -> np.ndarray:
        """Q X for X of shape (3 n_r, n_col), by the blocks of Q where it has them.

        Parameters
        ----------
        X : ndarray (3 n_r, n_col)
            Operand (real or complex).

        Returns
        -------
        ndarray (n_r, n_col)
        """
        if self.blocks is None or X.ndim == 1 or X.shape[1] <= 4:
            return self.Q @ X                    # a few columns: one dense product is faster
        rows, cols, vals = self.blocks
        Xp = np.concatenate([X, np.zeros((1,) + X.shape[1:], X.dtype)])
        out = np.empty((self.Q.shape[0] + 1,) + X.shape[1:], np.result_type(X, vals))
        out[rows] = np.matmul(vals, Xp[cols])
        return out[:-1]


def _input_blocks(Q: np.ndarray) -> tuple | None:
    """The blocks of inputs that Q (n_r × 3 n_r, column blocks B, B', B'') couples only
    among themselves, for :meth:`SmallOps.Q_times`; None for a single block."""
    from scipy.sparse.csgraph import connected_components
    n = Q.shape[0]
    if n < 2:
        return None
    nz = Q != 0
    A = nz[:, :n] | nz[:, n:2 * n] | nz[:, 2 * n:]
    n_b, label = connected_components(sp.csr_matrix(A | A.T), directed=False)
    if n_b < 2:
        return None
    members = [np.flatnonzero(label == b) for b in range(n_b)]
    w = max(len(m) for m in members)
    rows = np.full((n_b, w), n)
    cols = np.full((n_b, 3 * w), 3 * n)
    for b, m in enumerate(members):
        rows[b, :len(m)] = m
        cols[b, :3 * len(m)] = np.concatenate([m, m + n, m + 2 * n])
    Qp = np.zeros((n + 1, 3 * n + 1))
    Qp[:n, :3 * n] = Q
    vals = Qp[rows[:, :, None], cols[:, None, :]]
    return rows, cols, vals


def small_ops(model: CoupledModel, cm: float, cc: float, ck: float,
               v_terms: bool = True) -> SmallOps:
    """The time-invariant vehicle-side blocks of c_m M + c_c C + c_k K.

    Parameters
    ----------
    model : CoupledModel
        The coupled system.
    cm, cc, ck : float
        Weights of M [1], C [s], K [s²].
    v_terms : bool
        Include the convective (speed) terms (False for the static start).

    Returns
    -------
    SmallOps
        X, Y, W, the LU of S_v, S_v⁻¹ W and Q = X − Y S_v⁻¹ W.

    Raises
    ------
    SolverError
        If the vehicle effective matrix is singular.
    """
    v = model.speed if v_terms else 0.0
    S_v = cm * model.M_v + cc * model.C_v + ck * model.K_v
    W = np.hstack([cm * model.M_qr + cc * (model.C_qr + model.C_qe) + ck * model.K_qr,
                   cc * 2 * v * model.M_qr + ck * v * model.C_qr, ck * v * v * model.M_qr])
    X = np.hstack([cm * model.M_rr + cc * (model.C_rr + model.C_re) + ck * model.K_rr,
                   cc * 2 * v * model.M_rr + ck * v * model.C_rr, ck * v * v * model.M_rr])
    Y = cm * model.M_rq + cc * model.C_rq + ck * model.K_rq
    Sv_lu, SvW = None, np.zeros((0, W.shape[1]))
    if model.n_v:
        try:
            Sv_lu = sla.lu_factor(S_v, check_finite=False)
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise SolverError(f"vehicle effective matrix is singular: {exc}") from None
        if not np.all(np.isfinite(Sv_lu[0])) or np.any(np.diag(Sv_lu[0]) == 0):
            raise SolverError("vehicle effective matrix is singular")
        SvW = sla.lu_solve(Sv_lu, W, check_finite=False)
    Q = X - Y @ SvW if model.n_v else X
    return SmallOps(X, Y, W, Sv_lu, SvW, Q, not model.n_v and not np.any(Q), _input_blocks(Q),
                    _car_blocks(model, Y, S_v, SvW))


def _car_blocks(model, Y, S_v, SvW) -> tuple | None:
    """(Y, S_v⁻¹, S_v⁻¹ W) by the cars of ``model.vehicle_blocks``
    (:attr:`SmallOps.cars`), or None when the train has no equal car blocks.

    The cars are the blocks that the vehicle matrices themselves couple
    (:func:`vehicle_operator`), so Y, S_v and W, sums of those matrices, have no entry
    outside them, and neither has S_v⁻¹ W."""
    op = model.vehicle_blocks if model.n_v else None
    if op is None:
        return None
    n_b, w_r, w_v = op.n_b, op.w_r, op.w_v
    W3 = SvW.reshape(n_b * w_v, 3, n_b * w_r)                 # the B, B', B'' parts
    Wb = np.stack([_car_diagonal(W3[:, d], n_b, w_v, w_r) for d in range(3)], axis=2)
    return (_car_diagonal(Y, n_b, w_r, w_v),
            np.linalg.inv(_car_diagonal(S_v, n_b, w_v, w_v)),
            Wb.reshape(n_b, w_v, 3 * w_r))


def lu_solve(lu, b: np.ndarray) -> np.ndarray:
    """Dense LU solve for real or complex right-hand sides with a real factor.

    Parameters
    ----------
    lu : tuple
        ``scipy.linalg.lu_factor`` of a real matrix.
    b : ndarray
        Right-hand side(s), real or complex.

    Returns
    -------
    ndarray
        The solution.
    """
    if np.iscomplexobj(b):
        re, im = np.ascontiguousarray(b.real), np.ascontiguousarray(b.imag)
        return sla.lu_solve(lu, re, check_finite=False) + 1j * sla.lu_solve(
            lu, im, check_finite=False)
    return sla.lu_solve(lu, b, check_finite=False)


def contact_solve(model, ops, G, p0, g_v):
    """μ and x_v of the contact system (I + Q G) μ = Q p0 + Y S_v⁻¹ g_v.

    Parameters
    ----------
    model : CoupledModel
        The coupled system.
    ops : SmallOps
        Its time-invariant blocks.
    G : ndarray (3 n_r, n_r)
        [B; B'; B''] S_s⁻¹ Bᵀ at this step.
    p0 : ndarray (3 n_r, n_col)
        [B; B'; B''] S_s⁻¹ g_s.
    g_v : ndarray (n_v, n_col)
        Vehicle residual.

    Returns
    -------
    mu : ndarray (n_r, n_col)
        The contact unknowns [N].
    x_v : ndarray (n_v, n_col)
        Vehicle accelerations.

    Raises
    ------
    SolverError
        If the contact system is singular.
    """
    n_r, n_v = model.n_r, model.n_v
    A = ops.Q_times(G)
    A[np.diag_indices(n_r)] += 1.0
    rhs = ops.Q_times(p0)
    Svg = None
    if n_v:
        Svg = ops.vehicle_solve(g_v)
        rhs = rhs + ops.Y_times(Svg)
    try:
        lu = sla.lu_factor(A, check_finite=False)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise SolverError(f"coupled contact system is singular: {exc}") from None
    mu = lu_solve(lu, rhs)
    x_v = (Svg - ops.SvW_times(p0 - G @ mu)) if n_v else np.zeros((0, p0.shape[1]), p0.dtype)
    return mu, x_v


def is_complex(model: CoupledModel, excitation: Excitation) -> bool:
    """Whether the excitation's columns are complex (PEM pseudo-excitations).

    Parameters
    ----------
    model : CoupledModel
        The coupled system.
    excitation : Excitation
        The columns' excitation.

    Returns
    -------
    bool
        True for complex columns.
    """
    if excitation.irregularity is None:
        return False
    probe = excitation.irregularity(model.positions(0.0))[0]
    return np.iscomplexobj(probe)
