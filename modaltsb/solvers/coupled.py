"""Coupled train–structure time integration, batched over right-hand-side columns.

Unknowns: structural coordinates q_s (reduced or not) and the vehicle DOFs q_v.  With the
rail inputs r = B(t) q_s + r_irr(t) of the moving contacts (:mod:`modaltsb.interaction.contact`),
ṙ = B q̇_s + v B' q_s + ṙ_irr, r̈ = B q̈_s + 2v B' q̇_s + v² B'' q_s + r̈_irr (the convective
terms of a point moving at speed v) and ṙ_e = B q̇_s, the equations are
(:mod:`modaltsb.vehicle.train` for the vehicle blocks)

    M_s q̈_s + C_s q̇_s + K_s q_s = Bᵀ F_r
    F_r = γ f_r − M_rq q̈_v − M_rr r̈ − C_rq q̇_v − C_rr ṙ − C_re ṙ_e − K_rq q_v − K_rr r
    M_v q̈_v + C_v q̇_v + K_v q_v + M_qr r̈ + C_qr ṙ + C_qe ṙ_e + K_qr r = γ f_q,

γ = 1 for a column that carries the train's weight, 0 for one that carries only an
irregularity (PEM pseudo-excitations, Monte Carlo fluctuations); a column is real or complex.
The system is linear and time-varying.

**A step** (generalized-α family of :mod:`modaltsb.solvers.newmark`, acceleration form;
the time-varying coupling is evaluated at t_w = t_n + (1 − α_f) Δt, which is t_{n+1} for
Newmark and keeps second order for generalized-α): with S = c_m M + c_c C + c_k K the
effective matrix, S_s = c_m M_s + c_c C_s + c_k K_s is constant and factorised once.  The
structure is eliminated onto the contact unknowns p = [B; B'; B''] a_s:

    a_s = S_s⁻¹ g_s − Z (X p + Y a_v),   Z = S_s⁻¹ Bᵀ,
    [[I + G X, G Y], [W, S_v]] [p; a_v] = [B̂ S_s⁻¹ g_s; g_v],   G = B̂ Z,

an n_r × n_r system per step, shared by all columns, once the (constant) vehicle blocks are
eliminated too.  G is formed from a cache of the rail DOFs that the wheels touch: for each
physical DOF d its column S_s⁻¹ R_dᵀ (R_d: the row of DOF d in q_s) and the DOF-to-DOF
compliance R_d S_s⁻¹ R_eᵀ, computed once when a wheel first reaches the DOF and dropped once
the last wheel has passed, so no factorisation happens inside the time loop.  The static equilibrium
of the train at t = 0 starts the run (convective terms off), and a_0 follows from the
equation of motion at t = 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from modaltsb.errors import SolverError
from modaltsb.interaction.contact import ContactReader, ContactRows
from modaltsb.solvers.factor import factorize
from modaltsb.solvers.newmark import Scheme
from modaltsb.threads import blas_threads

__all__ = ["CoupledModel", "Excitation", "integrate", "StepRecord"]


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

    @property
    def n_s(self) -> int:
        return 0 if self.M_s is None else self.M_s.shape[0]

    @property
    def n_v(self) -> int:
        return self.M_v.shape[0]

    @property
    def n_r(self) -> int:
        return len(self.x0)

    def positions(self, t: float) -> np.ndarray:
        """x of every rail input at time t [m]."""
        return self.x0 + self.speed * t

    def contact(self, t: float) -> ContactRows | None:
        """Contact rows at time t (None on rigid track); in modal coordinates B Φ when the
        structure is modal."""
        if self.reader is None:
            return None
        rows = self.reader.at(self.positions(t))
        if self.modal is None:
            return rows
        return ContactRows(sp.csr_matrix(np.asarray(rows.Bh @ self.modal.Phi)), rows.keys,
                           rows.coef, rows.x)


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
    """

    gravity: np.ndarray
    irregularity: Callable | None = None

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


class _Compliance:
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


def _factor(A):
    """The structural matrix factorised for repeated solves (:mod:`modaltsb.solvers.factor`)."""
    return factorize(A)


def _irregularity(model: CoupledModel, exc: Excitation, t: float):
    v = model.speed
    shape = (model.n_r, exc.n_col)
    if exc.irregularity is None:
        z = np.zeros(shape)
        return z, z, z
    r, r1, r2 = exc.irregularity(model.positions(t))
    return r, v * r1, v * v * r2


def _total_inputs(v, Bu, B1u, B2u, Bv, B1v, Ba, irr):
    """Total r, ṙ, r̈ at the inputs from the rail products (B u, B′u, B″u, B v, B′v, B a)
    and the irregularity (r, ṙ, r̈); v the speed [m s-1]."""
    r_irr, rd_irr, rdd_irr = irr
    return (Bu + r_irr, Bv + v * B1u + rd_irr,
            Ba + 2 * v * B1v + v * v * B2u + rdd_irr)


def _step_irregularity(model: CoupledModel, exc: Excitation, t1: float, dt: float,
                       af: float):
    """Irregularity inputs of the step to t1, weighted as the loads in newmark.py:
    (1 − α_f) f_{n+1} + α_f f_n."""
    irr = _irregularity(model, exc, t1)
    if af:
        irr_old = _irregularity(model, exc, t1 - dt)
        irr = tuple((1 - af) * b + af * a for a, b in zip(irr_old, irr))
    return irr


def _predictor_coefficients(dt: float, scheme: Scheme) -> tuple[float, float, float]:
    """(c_uv, c_ua, c_va) of the Newmark predictors u_p = u + c_uv v + c_ua a and
    v_p = v + c_va a (newmark.py's convention)."""
    return dt, dt * dt * (0.5 - scheme.beta), dt * (1 - scheme.gamma)


def _predict(u, v, a, dt: float, scheme: Scheme):
    """Newmark predictors u_p, v_p (newmark.py's convention) and the α_f-weighted states
    u_w = α_f u + (1 − α_f) u_p, v_w likewise (the predictors themselves when α_f = 0)."""
    af = scheme.alpha_f
    c_uv, c_ua, c_va = _predictor_coefficients(dt, scheme)
    up = u + c_uv * v + c_ua * a
    vp = v + c_va * a
    if not af:
        return up, vp, up, vp
    return up, vp, af * u + (1 - af) * up, af * v + (1 - af) * vp


def _check_finite(model: CoupledModel, n: int, t1: float, *states: np.ndarray) -> None:
    """Raise SolverError when a state of step n (at t1 [s]) holds a non-finite entry.

    One pass per state: its sum is finite unless an entry is not (or the sum overflows,
    then every entry is checked)."""
    for x in states:
        if not (np.isfinite(np.sum(x)) or np.all(np.isfinite(x))):
            raise SolverError(f"non-finite state at step {n}, t = {t1:.5f} s (the leading "
                              f"input at x = {model.positions(t1).max():.3f} m)")


def _rho_inputs(model, rows, u_s, v_s, a_s, r_irr, rd_irr, rdd_irr):
    """Total r, ṙ, r̈ and ṙ_e at the inputs from a structural state (and irregularity)."""
    if rows is None:
        z = np.zeros_like(r_irr)
        return r_irr, rd_irr, rdd_irr, z
    B, B1, B2 = rows.B, rows.B1, rows.B2
    re_dot = B @ v_s
    r, r_dot, r_ddot = _total_inputs(model.speed, B @ u_s, B1 @ u_s, B2 @ u_s, re_dot,
                                     B1 @ v_s, B @ a_s, (r_irr, rd_irr, rdd_irr))
    return r, r_dot, r_ddot, re_dot


def _rail_force(model, gamma, u_v, v_v, a_v, r, r_dot, r_ddot, re_dot):
    """F_r: force of the vehicles on the rails along +z/+y at each input [N]."""
    return (np.outer(model.f_r, gamma) - model.M_rq @ a_v - model.M_rr @ r_ddot
            - model.C_rq @ v_v - model.C_rr @ r_dot - model.C_re @ re_dot
            - model.K_rq @ u_v - model.K_rr @ r)


def _vehicle_terms(model, gamma, ra, rv, re, ru, wa, wv, wu, a_v, v_v, u_v):
    """F_r = f_r γ − ρ (the force on the rails) and g_v of the residual, from the inputs'
    r̈, ṙ, ṙ_e, r (``ra``, ``rv``, ``re``, ``ru``) and the weighted vehicle states."""
    rho = (model.M_rr @ ra + model.C_rr @ rv + model.C_re @ re + model.K_rr @ ru
           + _weighted(wv, model.C_rq, v_v) + _weighted(wu, model.K_rq, u_v))
    g_v = (np.outer(model.f_q, gamma) - _weighted(wv, model.C_v, v_v)
           - _weighted(wu, model.K_v, u_v) - model.M_qr @ ra - model.C_qr @ rv
           - model.C_qe @ re - model.K_qr @ ru)
    if wa:                     # α_m = 0 (Newmark): the accelerations carry no weight
        rho += wa * (model.M_rq @ a_v)
        g_v -= wa * (model.M_v @ a_v)
    return np.outer(model.f_r, gamma) - rho, g_v


def _weighted(w: float, A, x: np.ndarray):
    """w A x, or 0 without forming A x when w = 0."""
    return w * (A @ x) if w else 0.0


def _residual(model, rows, gamma, irr, wu, wv, wa, u_s, v_s, a_s, u_v, v_v, a_v):
    """g = F − (wa M a + wv C v + wu K u) of the coupled system, by blocks.

    wu, wv, wa weight the structural/vehicle products; the inputs' kinematics follow the
    weighted states (the convective terms belong to the operators)."""
    r_irr, rd_irr, rdd_irr = irr
    v = model.speed
    if rows is not None:
        n_r = model.n_r
        Pu = rows.Bh @ u_s                                  # B u, B' u, B'' u
        Pv = rows.B01 @ v_s if wv else np.zeros((2 * n_r,) + u_s.shape[1:])
        ra = wv * 2 * v * Pv[n_r:] + wu * v * v * Pu[2 * n_r:]
        if wa:
            ra = ra + wa * (rows.B @ a_s)
        rv = wv * Pv[:n_r] + wu * v * Pu[n_r:2 * n_r]
        re = wv * Pv[:n_r]
        ru = wu * Pu[:n_r]
    else:
        ra = rv = re = ru = np.zeros_like(r_irr)
    F_r, g_v = _vehicle_terms(model, gamma, ra + rdd_irr, rv + rd_irr, re, ru + r_irr,
                              wa, wv, wu, a_v, v_v, u_v)
    if model.n_s:
        g_s = rows.B.T @ F_r - _weighted(wv, model.C_s, v_s) - _weighted(wu, model.K_s, u_s)
        if wa:
            g_s = g_s - wa * (model.M_s @ a_s)
    else:
        g_s = np.zeros((0, len(gamma)))
    return g_s, g_v


@dataclass(frozen=True)
class _SmallOps:
    """Time-invariant blocks of cm M + cc C + ck K of the coupled system (module docstring):
    X, Y on the rail side, W and S_v on the vehicle side, S_v⁻¹ W, and
    Q = X − Y S_v⁻¹ W (the contact system is I + Q G)."""

    X: np.ndarray
    Y: np.ndarray
    W: np.ndarray
    Sv_lu: object
    SvW: np.ndarray
    Q: np.ndarray

    @property
    def uncoupled(self) -> bool:
        """No vehicle DOFs and no rail-side blocks (moving loads): the structure's
        acceleration needs no contact system, μ = 0."""
        return self.SvW.shape[0] == 0 and not np.any(self.Q)


def _small_ops(model: CoupledModel, cm: float, cc: float, ck: float,
               v_terms: bool = True) -> _SmallOps:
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
    return _SmallOps(X, Y, W, Sv_lu, SvW, X - Y @ SvW if model.n_v else X)


def _lu_solve(lu, b: np.ndarray) -> np.ndarray:
    """Dense LU solve for real or complex right-hand sides with a real factor."""
    if np.iscomplexobj(b):
        re, im = np.ascontiguousarray(b.real), np.ascontiguousarray(b.imag)
        return sla.lu_solve(lu, re, check_finite=False) + 1j * sla.lu_solve(
            lu, im, check_finite=False)
    return sla.lu_solve(lu, b, check_finite=False)


def _contact_solve(model, ops, G, p0, g_v):
    """μ and x_v of the contact system (the n_r unknowns of :func:`_eliminate`)."""
    n_r, n_v = model.n_r, model.n_v
    A = ops.Q @ G
    A[np.diag_indices(n_r)] += 1.0
    rhs = ops.Q @ p0
    Svg = None
    if n_v:
        Svg = _lu_solve(ops.Sv_lu, g_v)
        rhs = rhs + ops.Y @ Svg
    try:
        lu = sla.lu_factor(A, check_finite=False)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise SolverError(f"coupled contact system is singular: {exc}") from None
    mu = _lu_solve(lu, rhs)
    x_v = (Svg - ops.SvW @ (p0 - G @ mu)) if n_v else np.zeros((0, p0.shape[1]), p0.dtype)
    return mu, x_v


def _eliminate(model, rows, comp: _Compliance | None, S_s_lu, ops: _SmallOps, g_s, g_v):
    """Solve (cm M + cc C + ck K) [x_s; x_v] = [g_s; g_v] of the coupled system.

    With μ = X p + Y a_v (n_r unknowns), p = p0 − G μ and a_v = S_v⁻¹ (g_v − W p):
    (I + X G − Y S_v⁻¹ W G) μ = X p0 + Y S_v⁻¹ (g_v − W p0)."""
    if not model.n_s or rows is None:
        # rigid track: only the vehicle DOFs remain
        return np.zeros((0, g_v.shape[1]), g_v.dtype), _lu_solve(ops.Sv_lu, g_v)
    if ops.uncoupled:                # moving loads: a_s = S_s⁻¹ g_s, nothing to eliminate
        return _solve_lu(S_s_lu, g_s), np.zeros((0, g_s.shape[1]), g_s.dtype)
    Bh = rows.Bh
    if comp is not None:
        C, C_h, used = comp.coefficients(rows)
        G = comp.G(C, C_h, used)                         # (3 n_r, n_r)
    else:
        Z = S_s_lu.solve(_dense(rows.B.T))
        G = np.asarray(Bh @ Z)
    x0 = _solve_lu(S_s_lu, g_s)
    p0 = Bh @ x0
    mu, x_v = _contact_solve(model, ops, G, p0, g_v)
    if comp is None:
        x_s = x0 - Z @ mu
    elif mu.shape[1] <= 4:       # a second solve is cheaper than Wᵀ Cᵀ μ for few columns
        x_s = _solve_lu(S_s_lu, g_s - rows.B.T @ mu)
    else:
        x_s = x0 - comp.apply(C, used, mu)
    return x_s, x_v


def _combine(cm, M, cc, C, ck, K):
    """cm M + cc C + ck K, sparse when all three are, else a dense array."""
    if all(sp.issparse(X) for X in (M, C, K)):
        return cm * M + cc * C + ck * K
    return np.asarray(cm * _dense(M) + cc * _dense(C) + ck * _dense(K))


def _dense(A) -> np.ndarray:
    return A.toarray() if sp.issparse(A) else np.asarray(A)


def _solve_lu(lu, b: np.ndarray) -> np.ndarray:
    return lu.solve(b)


def integrate(model: CoupledModel, excitation: Excitation, dt: float, n_steps: int,
              scheme: Scheme, record: Callable[[StepRecord], None],
              record_every: int = 1, progress: Callable[[int, int], None] | None = None
              ) -> None:
    """Integrate the coupled system from the static equilibrium at t = 0.

    Parameters
    ----------
    model : CoupledModel
        The coupled system.
    excitation : Excitation
        Gravity weights and irregularity of the columns.
    dt : float
        Time step [s].
    n_steps : int
        Number of steps.
    scheme : Scheme
        Integration scheme (Newmark or generalized-α).
    record : callable
        Called with a :class:`StepRecord` at t = 0 and every ``record_every`` steps.
    record_every : int
        Keep every n-th step.
    progress : callable, optional
        Called as ``progress(step, n_steps)`` after every step.

    Raises
    ------
    SolverError
        If the state becomes non-finite (the message gives the step and time) or a matrix
        is singular.
    """
    with blas_threads():             # many small products per step: one BLAS thread
        _integrate(model, excitation, dt, n_steps, scheme, record, record_every, progress)


def _integrate(model, excitation, dt, n_steps, scheme, record, record_every, progress):
    from modaltsb.solvers.modal import integrate_modal, is_diagonal_modal
    if is_diagonal_modal(model):     # diagonal modal structure: the BLAS-3 fast path
        return integrate_modal(model, excitation, dt, n_steps, scheme, record, record_every,
                               progress)
    am, af, beta, gamma_n = scheme.alpha_m, scheme.alpha_f, scheme.beta, scheme.gamma
    cm = 1.0 - am
    cc = (1.0 - af) * gamma_n * dt
    ck = (1.0 - af) * beta * dt * dt
    gam = np.asarray(excitation.gravity, dtype=float)
    n_col = len(gam)
    dtype = complex if _is_complex(model, excitation) else float
    n_s, n_v = model.n_s, model.n_v
    rows0 = model.contact(0.0)
    irr0 = _irregularity(model, excitation, 0.0)
    # static equilibrium at t = 0 (no velocity, no convective terms)
    if n_s:
        K_lu = _factor(model.K_s)
        M_lu = _factor(model.M_s)
        S_lu = _factor(_combine(cm, model.M_s, cc, model.C_s, ck, model.K_s))
    else:
        K_lu = M_lu = S_lu = None
    zeros_s = np.zeros((n_s, n_col), dtype)
    zeros_v = np.zeros((n_v, n_col), dtype)
    g_s, g_v = _residual(model, rows0, gam, irr0, 1.0, 0.0, 0.0, zeros_s, zeros_s, zeros_s,
                         zeros_v, zeros_v, zeros_v)
    # with zero states, g is the load; static: K x = F with v-terms off
    u_s, u_v = _eliminate(model, rows0, None, K_lu, _small_ops(model, 0.0, 0.0, 1.0, False),
                          g_s, g_v)
    v_s, v_v = zeros_s.copy(), zeros_v.copy()
    g_s, g_v = _residual(model, rows0, gam, irr0, 1.0, 1.0, 0.0, u_s, v_s, zeros_s, u_v, v_v,
                         zeros_v)
    a_s, a_v = _eliminate(model, rows0, None, M_lu, _small_ops(model, 1.0, 0.0, 0.0), g_s, g_v)
    ops = _small_ops(model, cm, cc, ck)
    _emit(model, record, 0.0, rows0, gam, irr0, u_s, v_s, a_s, u_v, v_v, a_v)
    # cached compliance columns for the physical rail DOFs (sparse structures); a modal
    # structure solves S_s⁻¹ Bᵀ directly (diagonal or small dense blocks)
    comp = (_Compliance(S_lu, model.reader, n_s, keep_columns=n_col > 4)
            if n_s and model.modal is None else None)
    for n in range(1, n_steps + 1):
        t1 = n * dt
        tw = t1 - af * dt
        rows = model.contact(tw)
        irr = _step_irregularity(model, excitation, t1, dt, af)
        up_s, vp_s, uw_s, vw_s = _predict(u_s, v_s, a_s, dt, scheme)
        up_v, vp_v, uw_v, vw_v = _predict(u_v, v_v, a_v, dt, scheme)
        g_s, g_v = _residual(model, rows, gam, irr, 1.0, 1.0, am, uw_s, vw_s, a_s, uw_v, vw_v,
                             a_v)
        a1_s, a1_v = _eliminate(model, rows, comp, S_lu, ops, g_s, g_v)
        u_s, v_s = up_s + beta * dt * dt * a1_s, vp_s + gamma_n * dt * a1_s
        u_v, v_v = up_v + beta * dt * dt * a1_v, vp_v + gamma_n * dt * a1_v
        a_s, a_v = a1_s, a1_v
        _check_finite(model, n, t1, a_s, a_v)
        if comp is not None and n % 200 == 0:
            comp.forget(model.positions(t1).min() - 2.0)
        if progress is not None:
            progress(n, n_steps)
        if n % record_every == 0:
            rows_n = rows if af == 0 else model.contact(t1)
            irr_n = irr if af == 0 else _irregularity(model, excitation, t1)
            _emit(model, record, t1, rows_n, gam, irr_n, u_s, v_s, a_s, u_v, v_v, a_v)


def _emit(model, record, t, rows, gam, irr, u_s, v_s, a_s, u_v, v_v, a_v):
    r, r_dot, r_ddot, re_dot = _rho_inputs(model, rows, u_s, v_s, a_s, *irr)
    F_r = _rail_force(model, gam, u_v, v_v, a_v, r, r_dot, r_ddot, re_dot)
    record(StepRecord(t, u_s, v_s, a_s, u_v, v_v, a_v, r, r_dot, r_ddot, F_r))


def _is_complex(model: CoupledModel, excitation: Excitation) -> bool:
    if excitation.irregularity is None:
        return False
    probe = excitation.irregularity(model.positions(0.0))[0]
    return np.iscomplexobj(probe)
