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
without further products.  Everything is BLAS-3 over the columns: about ten products of
size n_r × n_m per column and step.

The result equals that of the general stepper on the same modal model to round-off
(tests/test_modal_stepper.py).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from modaltsb.errors import SolverError
from modaltsb.solvers.coupled import (
    CoupledModel,
    Excitation,
    StepRecord,
    _irregularity,
    _lu_solve,
    _rail_force,
    _small_ops,
)
from modaltsb.solvers.newmark import Scheme

__all__ = ["is_diagonal_modal", "integrate_modal"]


def is_diagonal_modal(model: CoupledModel) -> bool:
    """Whether the structure of ``model`` is modal with diagonal damping."""
    return (model.modal is not None and model.n_s > 0
            and getattr(model.modal, "damping", "") == "diagonal")


def _diag(A) -> np.ndarray:
    return np.asarray(A.diagonal() if sp.issparse(A) else np.diag(A), dtype=float)


class _Rows:
    """Dense contact rows B̂ Φ of the modal structure at one set of positions."""

    def __init__(self, model: CoupledModel, t: float):
        rows = model.reader.at(model.positions(t))
        Phi = model.modal.Phi
        n_r = model.n_r
        self.Bh = np.empty((3 * n_r, Phi.shape[1]))
        for j, A in enumerate((rows.B, rows.B1, rows.B2)):
            self.Bh[j * n_r:(j + 1) * n_r] = A @ Phi
        self.n_r = n_r

    @property
    def B(self) -> np.ndarray:
        return self.Bh[:self.n_r]

    def kinematics(self, u, v, a):
        """(B u, B′ u, B″ u, B v, B′ v, B a) of modal states (3 products)."""
        n = self.n_r
        Pu = self.Bh @ u
        Pv = self.Bh[:2 * n] @ v
        Pa = self.B @ a
        return Pu[:n], Pu[n:2 * n], Pu[2 * n:], Pv[:n], Pv[n:], Pa


def _vehicle_side(model, ops, gam, irr, kin, wa, a_v, uw_v, vw_v):
    """ρ-inputs, F_r and g_v of the residual from the rail kinematics ``kin``."""
    Bu, B1u, B2u, Bv, B1v, Ba = kin
    r_irr, rd_irr, rdd_irr = irr
    v = model.speed
    ra = wa * Ba + 2 * v * B1v + v * v * B2u + rdd_irr
    rv = Bv + v * B1u + rd_irr
    re = Bv
    ru = Bu + r_irr
    rho = (model.M_rr @ ra + wa * (model.M_rq @ a_v) + model.C_rr @ rv + model.C_re @ re
           + model.C_rq @ vw_v + model.K_rr @ ru + model.K_rq @ uw_v)
    g_v = (np.outer(model.f_q, gam) - wa * (model.M_v @ a_v) - model.C_v @ vw_v
           - model.K_v @ uw_v - model.M_qr @ ra - model.C_qr @ rv - model.C_qe @ re
           - model.K_qr @ ru)
    F_r = np.outer(model.f_r, gam) - rho
    return F_r, g_v


def _contact_solve(model, ops, G, p0, g_v):
    """μ, x_v of the contact system (as ``coupled._eliminate``)."""
    n_r, n_v = model.n_r, model.n_v
    A = np.eye(n_r) + ops.X @ G
    rhs = ops.X @ p0
    Svg = None
    if n_v:
        Svg = _lu_solve(ops.Sv_lu, g_v)
        A -= ops.Y @ (ops.SvW @ G)
        rhs = rhs + ops.Y @ (Svg - ops.SvW @ p0)
    try:
        lu = sla.lu_factor(A, check_finite=False)
    except (ValueError, np.linalg.LinAlgError) as exc:
        raise SolverError(f"coupled contact system is singular: {exc}") from None
    mu = _lu_solve(lu, rhs)
    x_v = (Svg - ops.SvW @ (p0 - G @ mu)) if n_v else np.zeros((0, p0.shape[1]), p0.dtype)
    return mu, x_v


def _solve(model, rows: _Rows, s, ops, gam, irr, wa, u, v, a, u_v, v_v, a_v, diag_terms):
    """x_s, x_v, B̂ x_s of (c_m M + c_c C + c_k K) x = g with S = diag(s).

    ``diag_terms`` is the structure's own part of g_s (−α_m a − c̃ v − ω² u, weighted)."""
    kin = rows.kinematics(u, v, a)
    F_r, g_v = _vehicle_side(model, ops, gam, irr, kin, wa, a_v, u_v, v_v)
    Z = rows.B.T / s[:, None]
    G = rows.Bh @ Z
    h = diag_terms / s[:, None]
    p0 = rows.Bh @ h + G @ F_r
    mu, x_v = _contact_solve(model, ops, G, p0, g_v)
    x_s = h + Z @ (F_r - mu)
    return x_s, x_v, p0 - G @ mu, kin


def integrate_modal(model: CoupledModel, excitation: Excitation, dt: float, n_steps: int,
                    scheme: Scheme, record: Callable[[StepRecord], None],
                    record_every: int = 1, progress: Callable[[int, int], None] | None = None
                    ) -> None:
    """:func:`~modaltsb.solvers.coupled.integrate` for a diagonal modal structure.

    Same arguments, static start, records and errors as the general stepper (whose
    module docstring gives the equations); see the module docstring for the algebra.
    """
    if not is_diagonal_modal(model):
        raise SolverError("integrate_modal needs a modal structure with diagonal damping")
    am, af, beta, gamma_n = scheme.alpha_m, scheme.alpha_f, scheme.beta, scheme.gamma
    cm = 1.0 - am
    cc = (1.0 - af) * gamma_n * dt
    ck = (1.0 - af) * beta * dt * dt
    gam = np.asarray(excitation.gravity, dtype=float)
    n_col = len(gam)
    c = _diag(model.C_s)
    lam = _diag(model.K_s)
    m = _diag(model.M_s)
    n_s, n_v = model.n_s, model.n_v
    irr0 = _irregularity(model, excitation, 0.0)
    dtype = np.result_type(float, *irr0)
    rows = _Rows(model, 0.0)
    zs = np.zeros((n_s, n_col), dtype)
    zv = np.zeros((n_v, n_col), dtype)
    # static equilibrium (K, no convective terms), then the initial accelerations (M)
    ops_k = _small_ops(model, 0.0, 0.0, 1.0, False)
    u_s, u_v, _, _ = _solve(model, rows, lam, ops_k, gam, irr0, 0.0, zs, zs, zs, zv, zv, zv,
                            np.zeros_like(zs))
    ops_m = _small_ops(model, 1.0, 0.0, 0.0)
    v_s, v_v = zs, zv.copy()
    a_s, a_v, p, kin = _solve(model, rows, m, ops_m, gam, irr0, 0.0, u_s, v_s, zs, u_v, v_v,
                              zv, -lam[:, None] * u_s)
    _emit_from(model, record, 0.0, rows, gam, irr0, u_s, v_s, a_s, u_v, v_v, a_v)
    ops = _small_ops(model, cm, cc, ck)
    s = cm * m + cc * c + ck * lam
    for n in range(1, n_steps + 1):
        t1 = n * dt
        rows = _Rows(model, t1 - af * dt)
        irr = _irregularity(model, excitation, t1)
        if af:
            irr_old = _irregularity(model, excitation, t1 - dt)
            irr = tuple((1 - af) * b + af * a for a, b in zip(irr_old, irr))
        up_s = u_s + dt * v_s + dt * dt * (0.5 - beta) * a_s
        vp_s = v_s + dt * (1 - gamma_n) * a_s
        up_v = u_v + dt * v_v + dt * dt * (0.5 - beta) * a_v
        vp_v = v_v + dt * (1 - gamma_n) * a_v
        if af:
            uw_s, vw_s = af * u_s + (1 - af) * up_s, af * v_s + (1 - af) * vp_s
            uw_v, vw_v = af * u_v + (1 - af) * up_v, af * v_v + (1 - af) * vp_v
        else:
            uw_s, vw_s, uw_v, vw_v = up_s, vp_s, up_v, vp_v
        own = (am * m)[:, None] * a_s
        own += c[:, None] * vw_s
        own += lam[:, None] * uw_s
        own *= -1.0
        x_s, x_v, p, kin = _solve(model, rows, s, ops, gam, irr, am, uw_s, vw_s, a_s, uw_v,
                                  vw_v, a_v, own)
        del own
        bdt2, gdt = beta * dt * dt, gamma_n * dt
        up_s += bdt2 * x_s
        vp_s += gdt * x_s
        u_s, v_s, a_s = up_s, vp_s, x_s
        u_v, v_v, a_v = up_v + bdt2 * x_v, vp_v + gdt * x_v, x_v
        if not (np.all(np.isfinite(x_s)) and np.all(np.isfinite(x_v))):
            raise SolverError(f"non-finite state at step {n}, t = {t1:.5f} s (the leading "
                              f"input at x = {model.positions(t1).max():.3f} m)")
        if progress is not None:
            progress(n, n_steps)
        if n % record_every == 0:
            if af:
                irr_n = _irregularity(model, excitation, t1)
                _emit_from(model, record, t1, _Rows(model, t1), gam, irr_n, u_s, v_s, a_s,
                           u_v, v_v, a_v)
            else:   # the step's rows: kinematics of u = u_p + βΔt² a from the products
                nr = model.n_r
                Bu, B1u, B2u, Bv, B1v, _ = kin
                pa, p1, p2 = p[:nr], p[nr:2 * nr], p[2 * nr:]
                k1 = (Bu + bdt2 * pa, B1u + bdt2 * p1, B2u + bdt2 * p2, Bv + gdt * pa,
                      B1v + gdt * p1, pa)
                _record(model, record, t1, k1, gam, irr, u_s, v_s, a_s, u_v, v_v, a_v)


def _emit_from(model, record, t, rows: _Rows, gam, irr, u_s, v_s, a_s, u_v, v_v, a_v):
    _record(model, record, t, rows.kinematics(u_s, v_s, a_s), gam, irr, u_s, v_s, a_s, u_v,
            v_v, a_v)


def _record(model, record, t, kin, gam, irr, u_s, v_s, a_s, u_v, v_v, a_v):
    Bu, B1u, B2u, Bv, B1v, Ba = kin
    r_irr, rd_irr, rdd_irr = irr
    v = model.speed
    r = Bu + r_irr
    r_dot = Bv + v * B1u + rd_irr
    r_ddot = Ba + 2 * v * B1v + v * v * B2u + rdd_irr
    F_r = _rail_force(model, gam, u_v, v_v, a_v, r, r_dot, r_ddot, Bv)
    record(StepRecord(t, u_s, v_s, a_s, u_v, v_v, a_v, r, r_dot, r_ddot, F_r))
