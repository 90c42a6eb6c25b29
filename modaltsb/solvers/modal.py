"""Coupled integration on a structure in diagonal system modes: the fast path for many columns.

With the structure in its undamped system modes and classical (diagonal) modal damping,
``reduction.system_modes = "truncated"`` and ``reduction.system_damping = "diagonal"``
(:mod:`modaltsb.reduction.system_modes`), the structural effective matrix
S = c_m I + c_c diag(c̃) + c_k diag(ω²) is diagonal.  The step of
:func:`modaltsb.solvers.coupled.integrate` then needs no factorisation and no sparse
product: with the dense contact rows B̂ = [B; B′; B″] Φ at the step's positions
(3 n_r × n_m), Z = S⁻¹ Bᵀ and G = B̂ Z (once per step, independent of the columns), and for
the columns

    h  = −S⁻¹ (α_m a + c̃ ∘ v_w + ω² ∘ u_w)       (the structure's own part, diagonal)
    p0 = B̂ h + G F_r                              (the contact kinematics of S⁻¹ g_s)
    x_s = h + Z (F_r − μ),   B̂ x_s = p0 − G μ,

μ from the same n_r × n_r contact system as the general elimination.  The rail kinematics
that the residual needs come from B̂ u_w, [B; B′] v_w and B a (three products), and, for
Newmark (α_f = 0), the kinematics recorded after the step follow from these and B̂ x_s
without further products.  Everything is BLAS-3 over the columns: nine products of size
n_r × n_m per column and step (ten with α_m ≠ 0, where B a enters the inputs).

The result equals that of the general stepper on the same modal model to round-off
(tests/test_modal_stepper.py).

Memory traffic.  The modal states (n_m × n_col, 63 MB each for the default PEM block) are
updated in place: the Newmark predictors and correctors by BLAS axpy, the acceleration
x_s = h + Z (F_r − μ) by a GEMM that accumulates into h, and h takes the buffer of the
previous acceleration, so no state-sized array is allocated in the loop (a fresh 63 MB
array costs its page faults every step; the in-place path took the default PEM step from
0.78 s to 0.70 s, docs/random.md).  The arrays of a StepRecord are therefore valid
during the record callback only.

Static residual (``reduction.system_residual = "static"``, Newmark schemes only).  The
truncated modes carry the rail's local flexibility under each wheel, to which the wheel
forces are most sensitive; their modal sum converges slowly with the cut-off.  With the
residual, the modes above the cut-off respond quasi-statically: the structure's
displacement is Φ η + R Bᵀ F with the residual flexibility R = K⁻¹ − Φ Λ⁻¹ Φᵀ, so the rail
inputs see in addition y = H F, H(t) = B R Bᵀ (n_r × n_r; the static compliance between the
touched rail DOFs comes from one factorisation of K, the modal part from B Φ).  y is
integrated as a Newmark variable of the contact unknowns: ÿ_{n+1} = (H (F_r − μ) − y_p)/(βΔt²)
adds H/(βΔt²) to the displacement block of G and (H F_r − y_p)/(βΔt²) to p0; the rail
kinematics get r += y, ṙ += ẏ, r̈ += ÿ, and the elastic rail velocity of the creepages
ṙ_e += ẏ − v B′ R Bᵀ F (the bowl moving with its wheel; F of the previous step, and the
same term in the recorded forces).  At the static start ẏ = v B′ R Bᵀ F (ṙ_e = 0).  The
residual modes have no inertia and no damping of their own.  Accuracy against the
unreduced model: docs/theory.md §6.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import scipy.sparse as sp
from scipy.linalg.blas import dgemm

from modaltsb.errors import SolverError
from modaltsb.solvers.compliance import Compliance
from modaltsb.solvers.factor import factorize
from modaltsb.solvers.newmark import Scheme
from modaltsb.solvers.system import (
    CoupledModel,
    Excitation,
    StepRecord,
    check_finite,
    contact_solve,
    irregularity,
    predict,
    predictor_coefficients,
    rail_force,
    small_ops,
    step_irregularity,
    total_inputs,
    vehicle_terms,
)
from modaltsb.solvers.system import axpy as _axpy

__all__ = ["is_diagonal_modal", "integrate_modal"]


def is_diagonal_modal(model: CoupledModel) -> bool:
    """Whether the structure of ``model`` is modal with diagonal damping.

    Parameters
    ----------
    model : CoupledModel
        The coupled system.

    Returns
    -------
    bool
        True when :func:`integrate_modal` applies.
    """
    return model.modal is not None and model.n_s > 0 and model.modal.damping == "diagonal"


def _blas_ok(*arrays) -> bool:
    return all(a.dtype == np.float64 and a.flags.c_contiguous for a in arrays)




def _gemm_acc(Z: np.ndarray, f: np.ndarray, h: np.ndarray) -> None:
    """h += Z f in place (no temporary of the size of h for real C-ordered arrays)."""
    if _blas_ok(f, h) and Z.dtype == np.float64:
        dgemm(1.0, f.T, Z.T, beta=1.0, c=h.T, overwrite_c=1)     # hᵀ += fᵀ Zᵀ
    else:
        h += Z @ f


def _diag(A) -> np.ndarray:
    return np.asarray(A.diagonal() if sp.issparse(A) else np.diag(A), dtype=float)


class _Rows:
    """Dense contact rows B̂ Φ of the modal structure at one set of positions."""

    def __init__(self, model: CoupledModel, t: float, Phi: np.ndarray):
        rows = model.reader.at(model.positions(t))
        self.rows = rows
        n_r = model.n_r
        self.Bh = np.ascontiguousarray(rows.Bh @ Phi)          # (3 n_r, n_m)
        self.n_r = n_r

    @property
    def B(self) -> np.ndarray:
        return self.Bh[:self.n_r]

    def kinematics(self, u, v, a=None):
        """(B u, B′ u, B″ u, B v, B′ v, B a) of modal states (3 products; B a = 0 when ``a``
        is None, for the callers that weight it by α_m = 0)."""
        n = self.n_r
        Pu = self.Bh @ u
        Pv = self.Bh[:2 * n] @ v
        Pa = 0.0 if a is None else self.B @ a
        return Pu[:n], Pu[n:2 * n], Pu[2 * n:], Pv[:n], Pv[n:], Pa


class _StaticCompliance(Compliance):
    """Static compliance D[d, e] = R_d K⁻¹ R_eᵀ of the touched rail DOFs (no columns kept)
    and the residual H = B K⁻¹ Bᵀ − (B Φ) Λ⁻¹ (B Φ)ᵀ of the contact inputs."""

    def __init__(self, K, reader, lam: np.ndarray) -> None:
        super().__init__(factorize(K), reader, K.shape[0])
        self.inv_lam = 1.0 / lam

    def residual(self, rows: "_Rows") -> tuple[np.ndarray, np.ndarray]:
        """H = B R Bᵀ [m N-1] and H′ = B′ R Bᵀ [N-1] at the rows' positions, (n_r, n_r)."""
        n_r = rows.rows.n_r
        G = self.G(self.coefficients(rows.rows))              # [B; B'; B''] K⁻¹ Bᵀ
        H, H1 = G[:n_r], G[n_r:2 * n_r]
        BP = rows.B
        BL = BP * self.inv_lam
        H -= BL @ BP.T
        H1 -= rows.Bh[n_r:2 * n_r] @ BL.T
        return 0.5 * (H + H.T), H1


def _vehicle_side(model, gam, irr, kin, wa, a_v, uw_v, vw_v, re_corr=None):
    """F_r and g_v of the residual from the rail products ``kin``
    (``re_corr`` is added to the elastic rail velocity only)."""
    Bu, B1u, B2u, Bv, B1v, Ba = kin
    ru, rv, ra = total_inputs(model.speed, Bu, B1u, B2u, Bv, B1v, wa * Ba, irr)
    re = Bv if re_corr is None else Bv + re_corr
    return vehicle_terms(model, gam, ra, rv, re, ru, wa, 1.0, 1.0, a_v, vw_v, uw_v)


def _solve(model, rows: _Rows, s, ops, gam, irr, wa, u, v, a, u_v, v_v, a_v, h, res=None):
    """x_s, x_v, B̂ x_s, the kinematics and F_r − μ of (c_m M + c_c C + c_k K) x = g, S = diag(s).

    ``h`` = S⁻¹ times the structure's own part of g_s (−α_m a − c̃ v − ω² u, weighted); it
    is overwritten by x_s.  B a enters the inputs weighted by ``wa`` only (not formed when
    ``wa`` = 0).
    ``res`` = (y_p, ẏ_p, H, c_k, c_e) adds the static residual: its predicted displacement
    and velocity to the rail kinematics, c_e to the elastic rail velocity and, when H is
    given, ÿ = (H (F_r − μ) − y_p)/c_k to the unknowns (module docstring)."""
    kin = rows.kinematics(u, v, a if wa else None)
    re_corr = None
    if res is not None:
        y_p, yd_p = res[0], res[1]
        kin = (kin[0] + y_p, kin[1], kin[2], kin[3] + yd_p, kin[4], kin[5])
        re_corr = res[4]
    F_r, g_v = _vehicle_side(model, gam, irr, kin, wa, a_v, u_v, v_v, re_corr)
    Z = rows.B.T / s[:, None]
    G = rows.Bh @ Z
    p0 = rows.Bh @ h + G @ F_r
    if res is not None and res[2] is not None:
        H, ck = res[2], res[3]
        n = model.n_r
        G[:n] += H / ck
        p0[:n] += (H @ F_r - res[0]) / ck
    mu, x_v = contact_solve(model, ops, G, p0, g_v)
    f = F_r - mu
    _gemm_acc(Z, f, h)
    return h, x_v, p0 - G @ mu, kin, f


def integrate_modal(model: CoupledModel, excitation: Excitation, dt: float, n_steps: int,
                    scheme: Scheme, record: Callable[[StepRecord], None],
                    record_every: int = 1, progress: Callable[[int, int], None] | None = None,
                    settle: int = 0) -> None:
    """:func:`~modaltsb.solvers.coupled.integrate` for a diagonal modal structure.

    Same static start (``settle`` steps before t = 0), records and errors as the general
    stepper (whose module docstring
    gives the equations); see this module's docstring for the algebra.

    Parameters
    ----------
    model : CoupledModel
        The coupled system; ``model.modal`` with diagonal damping (and ``residual_K`` for
        the static residual).
    excitation : Excitation
        Gravity weights and irregularity of the columns.
    dt : float
        Time step [s].
    n_steps : int
        Number of steps.
    scheme : Scheme
        Integration scheme (the static residual needs Newmark).
    record : callable
        Called with a :class:`~modaltsb.solvers.coupled.StepRecord` at t = 0 and every
        ``record_every`` steps.
    record_every : int
        Keep every n-th step.
    progress : callable, optional
        Called as ``progress(step, n_steps)`` after every step from t = 0 on.
    settle : int
        Unrecorded steps before t = 0 (``analysis.settle_time``).

    Raises
    ------
    SolverError
        Not a diagonal modal structure, the static residual with α ≠ 0, a non-finite state
        (step, time and position in the message) or a singular contact system.
    """
    if not is_diagonal_modal(model):
        raise SolverError("integrate_modal needs a modal structure with diagonal damping")
    am, af, beta, gamma_n = scheme.alpha_m, scheme.alpha_f, scheme.beta, scheme.gamma
    K_res = model.modal.residual_K
    if K_res is not None and (am or af):
        raise SolverError("the static residual of the system modes needs the Newmark scheme "
                          "(analysis.integrator = 'newmark')")
    cm = 1.0 - am
    cc = (1.0 - af) * gamma_n * dt
    ck = (1.0 - af) * beta * dt * dt
    gam = np.asarray(excitation.gravity, dtype=float)
    n_col = len(gam)
    c = _diag(model.C_s)
    lam = _diag(model.K_s)
    m = _diag(model.M_s)
    n_s, n_v, n_r = model.n_s, model.n_v, model.n_r
    # the contact rows gather rows of Φ every step: C order (a copy if it came otherwise)
    Phi = np.ascontiguousarray(model.modal.Phi)
    if settle < 0:
        raise ValueError(f"settle = {settle}: steps before t = 0 must be >= 0")
    n0 = -int(settle)            # the static start at t0 = n0 Δt, recorded from t = 0
    t0 = n0 * dt
    irr0 = irregularity(model, excitation, t0)
    dtype = np.result_type(float, *irr0)
    rows = _Rows(model, t0, Phi)
    zs = np.zeros((n_s, n_col), dtype)
    zv = np.zeros((n_v, n_col), dtype)
    zr = np.zeros((n_r, n_col), dtype)
    stat = _StaticCompliance(K_res, model.reader, lam) if K_res is not None else None
    # static equilibrium (K, no convective terms), then the initial accelerations (M)
    ops_k = small_ops(model, 0.0, 0.0, 1.0, False)
    H0, H1 = (None, None) if stat is None else stat.residual(rows)
    res = None if stat is None else (zr, zr, H0, 1.0, None)
    u_s, u_v, _, _, F0 = _solve(model, rows, lam, ops_k, gam, irr0, 0.0, zs, zs, zs, zv, zv,
                                zv, np.zeros_like(zs), res)
    y = yd = ydd = zr
    re_y = None              # the convective part −v H′ F of the residual's elastic velocity
    if stat is not None:       # at rest: the bowl moves with its wheel, ṙ_e = 0, ṙ = v B′ y
        y = H0 @ F0
        re_y = -model.speed * (H1 @ F0)
        yd = -re_y
    ops_m = small_ops(model, 1.0, 0.0, 0.0)
    v_s, v_v = np.zeros_like(zs), zv.copy()
    res = None if stat is None else (y, yd, None, 1.0, re_y)
    a_s, a_v, p, kin, _ = _solve(model, rows, m, ops_m, gam, irr0, 0.0, u_s, v_s, zs, u_v,
                                 v_v, zv, -(lam / m)[:, None] * u_s, res)
    F_prev = F0
    if n0 == 0:
        _emit_from(model, record, 0.0, rows, gam, irr0, u_s, v_s, a_s, u_v, v_v, a_v, y, yd,
                   ydd, re_y)
    ops = small_ops(model, cm, cc, ck)
    s = cm * m + cc * c + ck * lam
    bdt2, gdt = beta * dt * dt, gamma_n * dt
    c_uv, c_ua, c_va = predictor_coefficients(dt, scheme)
    c_u, c_v, c_a = (-(lam / s))[:, None], (-(c / s))[:, None], (-(am * m / s))[:, None]
    # the modal states are updated in place: a scratch array and the buffer of the next
    # acceleration (swapped with a_s every step), so that no state-sized array is allocated
    work, h = np.empty_like(u_s), np.empty_like(u_s)
    for n in range(n0 + 1, n_steps + 1):
        t1 = n * dt
        rows = _Rows(model, t1 - af * dt, Phi)
        irr = step_irregularity(model, excitation, t1, dt, af)
        if af:
            up_s, vp_s, uw_s, vw_s = predict(u_s, v_s, a_s, dt, scheme)
        else:       # Newmark: the predictors in place of u_s, v_s (the records are made)
            _axpy(c_uv, v_s, u_s)
            _axpy(c_ua, a_s, u_s)
            _axpy(c_va, a_s, v_s)
            up_s = uw_s = u_s
            vp_s = vw_s = v_s
        up_v, vp_v, uw_v, vw_v = predict(u_v, v_v, a_v, dt, scheme)
        np.multiply(uw_s, c_u, out=h)              # S⁻¹ (−α_m M a − C̃ v_w − Λ u_w)
        h += np.multiply(vw_s, c_v, out=work)
        if am:
            h += np.multiply(a_s, c_a, out=work)
        res = None
        if stat is not None:
            y_p, yd_p = predict(y, yd, ydd, dt, scheme)[:2]
            H, H1 = stat.residual(rows)
            res = (y_p, yd_p, H, ck, -model.speed * (H1 @ F_prev))
        x_s, x_v, p, kin, F1 = _solve(model, rows, s, ops, gam, irr, am, uw_s, vw_s, a_s,
                                      uw_v, vw_v, a_v, h, res)
        if stat is not None:
            F_prev = F1
            y = H @ F1
            re_y = res[4]          # the lagged convective term this step was solved with
            ydd = (y - y_p) / bdt2
            yd = yd_p + gdt * ydd
            if n % 200 == 0:
                stat.forget(model.positions(t1).min() - 2.0)
        _axpy(bdt2, x_s, up_s)
        _axpy(gdt, x_s, vp_s)
        h = a_s                     # the old acceleration's buffer takes the next h
        u_s, v_s, a_s = up_s, vp_s, x_s
        u_v, v_v, a_v = up_v + bdt2 * x_v, vp_v + gdt * x_v, x_v
        check_finite(model, n, t1, x_s, x_v)
        if progress is not None and n > 0:
            progress(n, n_steps)
        if n >= 0 and n % record_every == 0:
            if af:
                irr_n = irregularity(model, excitation, t1)
                _emit_from(model, record, t1, _Rows(model, t1, Phi), gam, irr_n, u_s, v_s, a_s,
                           u_v, v_v, a_v, y, yd, ydd, re_y)
            else:   # the step's rows: kinematics of u = u_p + βΔt² a from the products
                Bu, B1u, B2u, Bv, B1v, _ = kin
                pa, p1, p2 = p[:n_r], p[n_r:2 * n_r], p[2 * n_r:]
                k1 = (Bu + bdt2 * pa, B1u + bdt2 * p1, B2u + bdt2 * p2, Bv + gdt * pa,
                      B1v + gdt * p1, pa)
                _record(model, record, t1, k1, gam, irr, u_s, v_s, a_s, u_v, v_v, a_v, re_y)


def _emit_from(model, record, t, rows: _Rows, gam, irr, u_s, v_s, a_s, u_v, v_v, a_v,
               y, yd, ydd, re_y=None):
    Bu, B1u, B2u, Bv, B1v, Ba = rows.kinematics(u_s, v_s, a_s)
    _record(model, record, t, (Bu + y, B1u, B2u, Bv + yd, B1v, Ba + ydd), gam, irr, u_s,
            v_s, a_s, u_v, v_v, a_v, re_y)


def _record(model, record, t, kin, gam, irr, u_s, v_s, a_s, u_v, v_v, a_v, re_corr=None):
    r, r_dot, r_ddot = total_inputs(model.speed, *kin, irr)
    Bv = kin[3]
    re_dot = Bv if re_corr is None else Bv + re_corr
    F_r = rail_force(model, gam, u_v, v_v, a_v, r, r_dot, r_ddot, re_dot)
    record(StepRecord(t, u_s, v_s, a_s, u_v, v_v, a_v, r, r_dot, r_ddot, F_r))
