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
equation of motion at t = 0.  On a model symmetric about the track centreline
(``model.mirror``) the callers integrate columns of one parity (``excitation.parity``) on
that half of the structure, a model of its own (:meth:`modaltsb.solvers.mirror.Mirror.half`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Callable

import numpy as np
import scipy.sparse as sp

from modaltsb.solvers.compliance import Compliance
from modaltsb.solvers.factor import factorize
from modaltsb.solvers.mirror import excitation_parity
from modaltsb.solvers.newmark import Scheme
from modaltsb.solvers.products import correct_in_place, internal_force, predict_internal
from modaltsb.solvers.system import (
    CoupledModel,
    Excitation,
    SmallOps,
    StepRecord,
    check_finite,
    contact_solve,
    irregularity,
    is_complex,
    lu_solve,
    predict,
    predictor_coefficients,
    rail_force,
    small_ops,
    spmm,
    step_irregularity,
    total_inputs,
    vehicle_terms,
)
from modaltsb.solvers.triangular import StagedSolve
from modaltsb.solvers.window import ActiveWindow, embed
from modaltsb.threads import blas_threads

__all__ = ["CoupledModel", "Excitation", "integrate", "integrate_together", "StepRecord"]


def _rho_inputs(model, rows, u_s, v_s, a_s, r_irr, rd_irr, rdd_irr):
    """Total r, ṙ, r̈ and ṙ_e at the inputs from a structural state (and irregularity)."""
    if rows is None:
        z = np.zeros_like(r_irr)
        return r_irr, rd_irr, rdd_irr, z
    n = model.n_r
    Pu = rows.read(u_s)                                     # B u, B' u, B'' u
    Pv = rows.read(v_s, 0, 2)                               # B v, B' v
    re_dot = Pv[:n]
    r, r_dot, r_ddot = total_inputs(model.speed, Pu[:n], Pu[n:2 * n], Pu[2 * n:], re_dot,
                                    Pv[n:], rows.read(a_s, 0, 1), (r_irr, rd_irr, rdd_irr))
    return r, r_dot, r_ddot, re_dot


def _residual(model, rows, gamma, irr, wu, wv, wa, u_s, v_s, a_s, u_v, v_v, a_v,
              predict=None, staged=None):
    """g = F − (wa M a + wv C v + wu K u) of the coupled system, by blocks.

    wu, wv, wa weight the structural/vehicle products; the inputs' kinematics follow the
    weighted states (the convective terms belong to the operators).  With ``predict`` =
    (c_uv, c_ua, c_va) (Newmark in place, wu = wv = 1), u_s and v_s are the last step's
    states and become the structural predictors first, in the sweep of K u + C v
    (:func:`~modaltsb.solvers.products.predict_internal`).  With ``staged`` (a staged
    solve from :meth:`~modaltsb.solvers.factor.Factor.begin`; ``predict`` given, wa = 0)
    g_s is written into its buffer and returned as that staged solve."""
    if staged is not None and (predict is None or wa):
        raise ValueError("_residual: a staged solve is filled by the predictors' sweep only "
                         "(predict given, wa = 0)")
    r_irr, rd_irr, rdd_irr = irr
    v = model.speed
    g_s = None
    if predict is not None:
        g_s = predict_internal(model.K_s, model.C_s, u_s, v_s, a_s, *predict,
                               into=None if staged is None else staged.target())
        if staged is not None:
            g_s = staged
    if rows is not None:
        n_r = model.n_r
        Pu = rows.read(u_s)                                 # B u, B' u, B'' u
        Pv = rows.read(v_s, 0, 2) if wv else np.zeros((2 * n_r,) + u_s.shape[1:])
        ra = wv * 2 * v * Pv[n_r:] + wu * v * v * Pu[2 * n_r:]
        if wa:
            ra = ra + wa * rows.read(a_s, 0, 1)
        rv = wv * Pv[:n_r] + wu * v * Pu[n_r:2 * n_r]
        re = wv * Pv[:n_r]
        ru = wu * Pu[:n_r]
    else:
        ra = rv = re = ru = np.zeros_like(r_irr)
    F_r, g_v = vehicle_terms(model, gamma, ra + rdd_irr, rv + rd_irr, re, ru + r_irr,
                              wa, wv, wu, a_v, v_v, u_v)
    if model.n_s:
        if g_s is None:
            g_s = internal_force(model.K_s, model.C_s, wu, u_s, wv, v_s)
        if staged is not None:
            staged.add_rows(*rows.spread_rows(F_r))
        else:
            rows.spread_add(F_r, g_s)
        if wa:
            g_s -= wa * spmm(model.M_s, a_s)
    else:
        g_s = np.zeros((0, len(gamma)))
    return g_s, g_v


def _eliminate(model, rows, comp: Compliance | None, S_s_lu, ops: SmallOps, g_s, g_v,
               out=None, correct=None):
    """Solve (cm M + cc C + ck K) [x_s; x_v] = [g_s; g_v] of the coupled system (g_s is
    overwritten; x_s is written to ``out`` when given).  g_s may be a staged solve filled
    by :func:`_residual` (``staged``); then ``correct`` = (u, v, c_u, c_v) applies the
    Newmark correctors with x_s in the same pass
    (:meth:`~modaltsb.solvers.triangular.StagedSolve.finish`).

    With μ = X p + Y a_v (n_r unknowns), p = p0 − G μ and a_v = S_v⁻¹ (g_v − W p):
    (I + X G − Y S_v⁻¹ W G) μ = X p0 + Y S_v⁻¹ (g_v − W p0)."""
    if not model.n_s or rows is None:
        # rigid track: only the vehicle DOFs remain
        return np.zeros((0, g_v.shape[1]), g_v.dtype), lu_solve(ops.Sv_lu, g_v)
    if ops.uncoupled:                # moving loads: a_s = S_s⁻¹ g_s, nothing to eliminate
        return _into(S_s_lu.solve(g_s), out), np.zeros((0, g_s.shape[1]), g_s.dtype)
    if comp is not None:
        cg = comp.coefficients(rows)
        G = comp.G(cg)                                   # (3 n_r, n_r)
    else:
        Z = S_s_lu.solve(_dense(rows.B.T))
        G = np.asarray(rows.read(Z))
    if isinstance(g_s, StagedSolve):                 # filled in the factor's row order
        staged = g_s.forward()
    else:
        correct = None
        staged = None if comp is None or rows.cols is None else S_s_lu.start(g_s)
    if staged is not None:           # S⁻¹ g at the contact rows only, then S⁻¹ (g − Bᵀ μ)
        mu, x_v = contact_solve(model, ops, G, staged.read(rows), g_v)
        return staged.finish(rows, mu, out, correct), x_v
    x0 = S_s_lu.solve(g_s)
    p0 = rows.read(x0)
    mu, x_v = contact_solve(model, ops, G, p0, g_v)
    if comp is None:
        x_s = x0 - Z @ mu
    else:                            # a second solve: cheaper than the cached columns
        x_s = S_s_lu.solve(rows.spread_add(mu, g_s, -1.0))       # g_s is spent here
    return _into(x_s, out), x_v


def _into(x: np.ndarray, out: np.ndarray | None) -> np.ndarray:
    """x, copied into ``out`` when given."""
    if out is None:
        return x
    out[...] = x
    return out


def _combine(cm, M, cc, C, ck, K):
    """cm M + cc C + ck K, sparse when all three are, else a dense array."""
    if all(sp.issparse(X) for X in (M, C, K)):
        return cm * M + cc * C + ck * K
    return np.asarray(cm * _dense(M) + cc * _dense(C) + ck * _dense(K))


def _dense(A) -> np.ndarray:
    return A.toarray() if sp.issparse(A) else np.asarray(A)


def integrate(model: CoupledModel, excitation: Excitation, dt: float, n_steps: int,
              scheme: Scheme, record: Callable[[StepRecord], None],
              record_every: int = 1, progress: Callable[[int, int], None] | None = None,
              settle: int = 0) -> None:
    """Integrate the coupled system from the static equilibrium at t = −settle Δt.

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
        Called as ``progress(step, n_steps)`` after every step from t = 0 on.
    settle : int
        Steps integrated before t = 0 and not recorded (``analysis.settle_time``): the
        start from the static equilibrium has settled to the moving one when the record
        starts at t = 0 (docs/solver.md, "Start and end").

    Raises
    ------
    SolverError
        If the state becomes non-finite (the message gives the step and time) or a matrix
        is singular.
    """
    from modaltsb.solvers.modal import integrate_modal, is_diagonal_modal
    with blas_threads():             # many small products per step: one BLAS thread
        if is_diagonal_modal(model):     # diagonal modal structure: the BLAS-3 fast path
            integrate_modal(model, excitation, dt, n_steps, scheme, record, record_every,
                            progress, settle)
            return
        for _ in _steps(model, excitation, dt, n_steps, scheme, record, record_every,
                        progress, settle):
            pass


def integrate_together(parts, dt: float, n_steps: int, scheme: Scheme,
                       record_every: int = 1,
                       progress: Callable[[int, int], None] | None = None,
                       settle: int | Sequence[int] = 0) -> None:
    """Integrate several coupled systems in lockstep, one step of each in turn.

    At t = 0 and every ``record_every`` steps the parts' records are called in the order
    of ``parts``, all for the same instant, before any part takes its next step: the last
    part's record can combine what the others kept (Monte Carlo integrates a sample's
    symmetric and antisymmetric halves this way, :mod:`modaltsb.solvers.montecarlo`).

    Parameters
    ----------
    parts : sequence of (CoupledModel, Excitation, callable)
        Each system, its columns and its record callback (as :func:`integrate`).
    dt : float
        Time step [s].
    n_steps : int
        Number of steps.
    scheme : Scheme
        Integration scheme (Newmark or generalized-α).
    record_every : int
        Keep every n-th step.
    progress : callable, optional
        Called as ``progress(step, n_steps)`` after every step of the last part.
    settle : int or sequence of int
        Unrecorded steps before t = 0 (as :func:`integrate`), for every part or one per
        part: the parts step in turn from t = 0 on, each having settled on its own first.

    Raises
    ------
    ValueError
        If a part's structure is diagonal modal (its fast path records a whole run at
        once, so it cannot step in turn with others).
    SolverError
        As :func:`integrate`, from the part that fails.
    """
    from modaltsb.solvers.modal import is_diagonal_modal
    parts = list(parts)
    if any(is_diagonal_modal(m) for m, _, _ in parts):
        raise ValueError("integrate_together: a diagonal modal structure cannot be stepped "
                         "in turn with others; integrate it alone")
    last = len(parts) - 1
    settles = [settle] * len(parts) if np.ndim(settle) == 0 else list(settle)
    if len(settles) != len(parts):
        raise ValueError(f"integrate_together: {len(settles)} settle counts for "
                         f"{len(parts)} parts")
    with blas_threads():
        runs = [_steps(m, e, dt, n_steps, scheme, rec, record_every,
                       progress if i == last else None, s)
                for i, ((m, e, rec), s) in enumerate(zip(parts, settles))]
        try:
            for _ in zip(*runs):
                pass
            for run in runs[1:]:     # the steps after the last record (zip stops at the
                for _ in run:        # first part that ends)
                    pass
        finally:                     # a failed part frees the others' suspended frames
            for run in runs:
                run.close()


def _steps(model, excitation, dt, n_steps, scheme, record, record_every, progress,
           settle=0):
    """The time loop of the sparse stepper, as a generator: it yields after each record
    (t = 0, then every ``record_every`` steps).  It starts ``settle`` steps before t = 0,
    from the static equilibrium there, and records nothing before t = 0."""
    am, af, beta, gamma_n = scheme.alpha_m, scheme.alpha_f, scheme.beta, scheme.gamma
    cm = 1.0 - am
    cc = (1.0 - af) * gamma_n * dt
    ck = (1.0 - af) * beta * dt * dt
    gam = np.asarray(excitation.gravity, dtype=float)
    n_col = len(gam)
    dtype = complex if is_complex(model, excitation) else float
    n_s, n_v = model.n_s, model.n_v
    if settle < 0:
        raise ValueError(f"settle = {settle}: steps before t = 0 must be >= 0")
    n0 = -int(settle)                # the first step: the static start at t0 = n0 Δt
    t0 = n0 * dt
    rows0 = model.contact(t0)
    irr0 = irregularity(model, excitation, t0)
    # a claimed mirror parity is checked before any work (the caller integrates such
    # columns on the half model, modaltsb.solvers.mirror.Mirror.half)
    excitation_parity(model, excitation)
    # Newmark (α_f = 0): the structural predictors and correctors update u and v in place
    # (one compiled pass each), so the arrays of a StepRecord are valid during the record
    # callback only
    in_place = af == 0 and n_s > 0
    # the active window (Newmark only): the structure is integrated on the coordinates
    # lo … hi − 1 near the train (model_w, rows.window), the rest held at rest
    win = ActiveWindow.of(model, cm, cc, ck) if in_place else None
    if win is not None:
        win.start(model.positions(t0))
    model_w, lo, hi = (model, 0, n_s) if win is None else (win.model, win.lo, win.hi)
    rows0_w = rows0 if win is None else rows0.window(lo, hi - lo)
    n_w = hi - lo
    # static equilibrium at t0 (no velocity, no convective terms)
    if n_s:
        K_lu = factorize(model_w.K_s)
        M_lu = factorize(model_w.M_s)
        S_lu = (factorize(_combine(cm, model.M_s, cc, model.C_s, ck, model.K_s))
                if win is None else win.S)
    else:
        K_lu = M_lu = S_lu = None
    zeros_s = np.zeros((n_w, n_col), dtype)
    zeros_v = np.zeros((n_v, n_col), dtype)
    g_s, g_v = _residual(model_w, rows0_w, gam, irr0, 1.0, 0.0, 0.0, zeros_s, zeros_s,
                         zeros_s, zeros_v, zeros_v, zeros_v)
    # with zero states, g is the load; static: K x = F with v-terms off
    u_s, u_v = _eliminate(model_w, rows0_w, None, K_lu,
                          small_ops(model, 0.0, 0.0, 1.0, False), g_s, g_v)
    v_s, v_v = zeros_s.copy(), zeros_v.copy()
    g_s, g_v = _residual(model_w, rows0_w, gam, irr0, 1.0, 1.0, 0.0, u_s, v_s, zeros_s, u_v,
                         v_v, zeros_v)
    a_s, a_v = _eliminate(model_w, rows0_w, None, M_lu, small_ops(model, 1.0, 0.0, 0.0),
                          g_s, g_v)
    if win is not None:              # full-length states, zero outside the window
        u_s, v_s, a_s = (embed(np.asarray(w, dtype), lo, n_s) for w in (u_s, v_s, a_s))
    ops = small_ops(model, cm, cc, ck)
    if n0 == 0:
        _emit(model, record, 0.0, rows0, gam, irr0, u_s, v_s, a_s, u_v, v_v, a_v)
        yield
    # cached compliance columns for the physical rail DOFs (sparse structures); a modal
    # structure solves S_s⁻¹ Bᵀ directly (diagonal or small dense blocks)
    comp = (Compliance(S_lu if win is None else win.solver, model.reader, n_s)
            if n_s and model.modal is None else None)
    if in_place and win is None:     # (the window's states are C-ordered copies already)
        u_s, v_s = np.array(u_s, dtype, order="C"), np.array(v_s, dtype, order="C")
    c_uv, c_ua, c_va = predictor_coefficients(dt, scheme)
    c_u, c_v = beta * dt * dt, gamma_n * dt
    # the fused step (Newmark in place on a sparse structure with its cached compliance)
    fused = in_place and comp is not None and am == 0 and not ops.uncoupled
    steps = np.arange(n0 + 1, n_steps + 1)
    stream = model.contacts(steps * dt - af * dt)            # rows at t_{n+1-α_f}
    kept = steps[(steps >= 0) & (steps % record_every == 0)]
    stream_n = model.contacts(kept * dt) if af else None     # and at t_{n+1} to record
    for n in range(n0 + 1, n_steps + 1):
        t1 = n * dt
        rows = next(stream)
        if win is not None and win.update(model.positions(t1), (u_s, v_s, a_s),
                                          n % win.spec.every == 0):
            model_w, S_lu, lo, hi = win.model, win.S, win.lo, win.hi
            comp.lu = win.solver
        rows_w = rows if win is None else rows.window(lo, hi - lo)
        u_w, v_w, a_w = u_s[lo:hi], v_s[lo:hi], a_s[lo:hi]   # the window's rows (views)
        irr = step_irregularity(model, excitation, t1, dt, af)
        pred = None
        if in_place:                 # u, v become the predictors (in the residual's sweep of
            pred = (c_uv, c_ua, c_va)    # K u + C v): no state-sized temporaries
            up_s = uw_s = u_w
            vp_s = vw_s = v_w
        else:
            up_s, vp_s, uw_s, vw_s = predict(u_w, v_w, a_w, dt, scheme)
        up_v, vp_v, uw_v, vw_v = predict(u_v, v_v, a_v, dt, scheme)
        # many real columns: the internal force goes straight into the staged solve's
        # buffer, and the correctors ride on the solution's write
        staged = S_lu.begin(n_col, dtype) if fused and rows_w.cols is not None else None
        g_s, g_v = _residual(model_w, rows_w, gam, irr, 1.0, 1.0, am, uw_s, vw_s, a_w, uw_v,
                             vw_v, a_v, pred, staged)
        # in the window the new acceleration overwrites a (the predictors and the residual
        # have read it)
        a1_s, a1_v = _eliminate(model_w, rows_w, comp, S_lu, ops, g_s, g_v,
                                None if win is None else a_w,
                                None if staged is None else (up_s, vp_s, c_u, c_v))
        if staged is None and in_place:
            correct_in_place(up_s, vp_s, a1_s, c_u, c_v)
        elif staged is None:
            u_s, v_s = up_s + c_u * a1_s, vp_s + c_v * a1_s
        u_v, v_v = up_v + c_u * a1_v, vp_v + c_v * a1_v
        if win is None:
            a_s = a1_s
        a_v = a1_v
        # the fused step summed a1_s as it wrote it: the whole check only when that sum is
        # not finite
        finite_sum = staged is not None and np.isfinite(staged.total)
        check_finite(model, n, t1, *((a_v,) if finite_sum else (a1_s, a_v)))
        if comp is not None and n % 200 == 0:
            comp.forget(model.positions(t1).min() - 2.0)
        if progress is not None and n > 0:
            progress(n, n_steps)
        if n >= 0 and n % record_every == 0:
            rows_n = rows if af == 0 else next(stream_n)
            irr_n = irr if af == 0 else irregularity(model, excitation, t1)
            _emit(model, record, t1, rows_n, gam, irr_n, u_s, v_s, a_s, u_v, v_v, a_v)
            yield


def _emit(model, record, t, rows, gam, irr, u_s, v_s, a_s, u_v, v_v, a_v):
    r, r_dot, r_ddot, re_dot = _rho_inputs(model, rows, u_s, v_s, a_s, *irr)
    F_r = rail_force(model, gam, u_v, v_v, a_v, r, r_dot, r_ddot, re_dot)
    record(StepRecord(t, u_s, v_s, a_s, u_v, v_v, a_v, r, r_dot, r_ddot, F_r))


