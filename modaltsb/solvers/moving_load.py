"""Moving loads on a linear structure: the whole force history at once, then a lean loop.

A train of axle loads (no vehicle DOFs, no rail-side blocks: ``SmallOps.uncoupled``) makes
the coupled equations of :mod:`modaltsb.solvers.coupled` time-invariant on the structure
side with a known right-hand side,

    M_s q̈ + C_s q̇ + K_s q = F(t) γ,   F(t) = B(t)ᵀ f_r,

the loads f_r [N] at the inputs' positions x_k(t) = x_k(0) + v t.  Nothing in a step depends
on the state except through the structure's own matrices, so:

* the force history F(t_w) of every step (t_w = t_n + (1 − α_f) Δt, as in the general
  stepper) is formed in chunks of steps by one vectorised evaluation of the contact rows
  (:meth:`~modaltsb.interaction.contact.ContactReader.load_forces`), with no per-step
  contact rows, compliance or contact system;
* the step is the generalized-α recursion of the general stepper and nothing else: on a
  sparse (FE) structure two sparse products and one solve with the factor of
  S = c_m M + c_c C + c_k K; on diagonal system modes a handful of vector operations over
  the modes;
* the states are kept for a chunk of steps and the output rows applied to the chunk at once
  (one BLAS-3 product per state and chunk).

The result equals the general stepper's on the same model to round-off
(``tests/test_moving_load.py``); the general stepper remains the path for vehicles.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import scipy.sparse as sp

from modaltsb.errors import SolverError
from modaltsb.solvers.factor import factorize
from modaltsb.solvers.moving_load_steps import CompiledSteps
from modaltsb.solvers.newmark import Scheme
from modaltsb.solvers.system import CoupledModel, predictor_coefficients, small_ops
from modaltsb.solvers.triangular import sparse_spd_lu
from modaltsb.threads import blas_threads

__all__ = ["is_moving_load", "LoadHistory", "integrate_loads"]

#: Steps per chunk of the force history and of the recorded states.
_CHUNK = 512

#: Largest (steps × modes × columns) filtered at once on diagonal modes; above it the loop.
_FILTER_SIZE = 40_000_000


def is_moving_load(model: CoupledModel) -> bool:
    """Whether ``model`` is a train of moving loads on a structure that the fast path reads.

    Parameters
    ----------
    model : CoupledModel
        The coupled system.

    Returns
    -------
    bool
        True for no vehicle DOFs, no rail-side blocks, a structure, and contact rows that
        select physical DOFs directly (unreduced components, or system modes of them).
    """
    if model.n_v or not model.n_s or model.reader is None or not model.reader.direct:
        return False
    return small_ops(model, 1.0, 1.0, 1.0).uncoupled


@dataclass(frozen=True)
class LoadHistory:
    """Histories of the output rows of a moving-load run.

    Attributes
    ----------
    t : ndarray (n_t,)
        Recorded times [s] (t = 0 and every step).
    u : ndarray (n_t, n_u, n_col)
        Displacement output rows ``A_u q`` at the recorded times.
    a : ndarray (n_t, n_a, n_col)
        Acceleration output rows ``A_a q̈``.
    """

    t: np.ndarray
    u: np.ndarray
    a: np.ndarray


def _diagonal(A) -> np.ndarray | None:
    """The diagonal of A when A is diagonal, else None."""
    if sp.issparse(A):
        A = sp.csr_matrix(A)
        d = A.diagonal()
        return d if abs(A).sum() == abs(d).sum() else None
    A = np.asarray(A)
    d = np.diag(A).copy()
    return d if np.count_nonzero(A - np.diag(d)) == 0 else None


class _Forces:
    """F(t)ᵀ of the structure's coordinates for chunks of times (n_t, n_s)."""

    def __init__(self, model: CoupledModel):
        self.model = model
        self.Phi = self.cols = None
        if model.modal is not None:          # the loaded rows of Φ only
            self.cols = model.reader.load_columns()
            self.Phi = np.ascontiguousarray(np.asarray(model.modal.Phi)[self.cols])

    def __call__(self, times: np.ndarray) -> np.ndarray:
        m = self.model
        F = m.reader.load_forces(m.x0, m.speed, times, m.f_r, self.cols)
        return F if self.Phi is None else F @ self.Phi


def integrate_loads(model: CoupledModel, gravity: np.ndarray, dt: float, n_steps: int,
                    scheme: Scheme, A_u, A_a,
                    progress: Callable[[int, int], None] | None = None,
                    settle: int = 0) -> LoadHistory:
    """Integrate a train of moving loads from the static equilibrium at t = −settle Δt.

    Parameters
    ----------
    model : CoupledModel
        A moving-load model (:func:`is_moving_load`).
    gravity : ndarray (n_col,)
        γ of each column: the loads' weight factor [1].
    dt : float
        Time step [s].
    n_steps : int
        Number of steps.
    scheme : Scheme
        Integration scheme (Newmark or generalized-α).
    A_u, A_a : sparse or ndarray (n_u, n_s), (n_a, n_s), or None
        Output rows on the displacements and on the accelerations.
    progress : callable, optional
        ``progress(step, n_steps)`` after every chunk of steps.
    settle : int
        Steps integrated before t = 0 and not returned (``analysis.settle_time``); none
        when no load is on the structure before t = 0 (the loads on rigid ground off the
        bridge: the structure is then at rest at t = 0 exactly).

    Returns
    -------
    LoadHistory
        Times (from t = 0) and the output rows' histories.

    Raises
    ------
    SolverError
        A non-finite state (the message gives the step and time), or a singular matrix.
    """
    s = int(settle)
    if s < 0:
        raise ValueError(f"settle = {settle}: steps before t = 0 must be >= 0")
    lo, hi = model.reader.extent()
    if s and (np.all(model.x0 < lo - 1e-9)
              or np.all(model.x0 - model.speed * s * dt > hi + 1e-9)):
        s = 0                        # no load on the structure before t = 0: at rest there
    with blas_threads():
        h = _integrate(model, np.asarray(gravity, dtype=float), dt, n_steps + s, scheme,
                       A_u, A_a, progress, s)
    return LoadHistory(h.t[s:], h.u[s:], h.a[s:]) if s else h     # from t = 0


def _rows(A, n_s: int):
    if A is None:
        return np.zeros((0, n_s))
    return A.tocsr() if sp.issparse(A) else np.asarray(A)


def _integrate(model, gam, dt, n_steps, scheme, A_u, A_a, progress, settle=0):
    am, af, beta, gamma_n = scheme.alpha_m, scheme.alpha_f, scheme.beta, scheme.gamma
    cm, cc, ck = 1.0 - am, (1.0 - af) * gamma_n * dt, (1.0 - af) * beta * dt * dt
    c_uv, c_ua, c_va = predictor_coefficients(dt, scheme)
    bu, bv = beta * dt * dt, gamma_n * dt
    n_s = model.n_s
    A_u, A_a = _rows(A_u, n_s), _rows(A_a, n_s)
    forces = _Forces(model)
    M, C, K = model.M_s, model.C_s, model.K_s
    diag = [_diagonal(X) for X in (M, C, K)]
    n_col = len(gam)
    t = (np.arange(n_steps + 1) - settle) * dt      # from the static start at t[0]
    chunk = int(np.clip(4_000_000 // max(model.reader.structure.n_dofs, 1), 16, _CHUNK))
    if all(d is not None for d in diag) and (n_steps + 1) * n_s * n_col <= _FILTER_SIZE:
        m, c, k = diag
        W = np.empty((n_steps + 1, n_s))
        W[0] = forces(t[:1])[0]
        for n0 in range(1, n_steps + 1, chunk):
            n1 = min(n_steps + 1, n0 + chunk)
            W[n0:n1] = forces(t[n0:n1] - af * dt)
        Yu, Ya = _modal_filter(m, c, k, scheme, dt, W, gam, A_u, A_a)
        if progress is not None:
            progress(n_steps - settle, n_steps - settle)
        return _checked(LoadHistory(t, Yu, Ya), -settle)
    compiled = None
    if all(d is not None for d in diag):
        m, c, k = (d[:, None] for d in diag)
        step = _DiagonalStep(m, c, k, cm * m + cc * c + ck * k, am)

        def K_solve(g):
            return g / k

        def M_solve(g):
            return g / m
    else:
        M, C, K = (sp.csr_matrix(X) if sp.issparse(X) else np.asarray(X) for X in (M, C, K))
        S = cm * M + cc * C + ck * K
        K_solve, M_solve = factorize(K).solve, factorize(M).solve
        tri = sparse_spd_lu(S) if all(sp.issparse(X) for X in (M, C, K)) else None
        if tri is not None:          # the whole chunk of steps in one compiled call
            compiled = CompiledSteps(M, C, K, tri, (c_uv, c_ua, c_va, af, am, bu, bv))
        else:
            step = _SparseStep(M, C, K, factorize(S), am)
    # static equilibrium at t[0], then a_0 from the equation of motion (as the general
    # stepper: K u = F γ, M a = F γ − K u)
    F0 = forces(t[:1])[0][:, None] * gam[None, :]
    u = np.array(K_solve(F0), dtype=float, order="C")
    v = np.zeros_like(u)
    a = np.array(M_solve(F0 - (K @ u if compiled is not None else step.K_apply(u))),
                 dtype=float, order="C")
    Yu = np.empty((n_steps + 1, A_u.shape[0], n_col))
    Ya = np.empty((n_steps + 1, A_a.shape[0], n_col))
    Yu[0], Ya[0] = A_u @ u, A_a @ a
    for n0 in range(1, n_steps + 1, chunk):
        n1 = min(n_steps + 1, n0 + chunk)
        Fw = forces(t[n0:n1] - af * dt)                    # (chunk, n_s)
        if compiled is not None:     # u, v, a advanced in place
            U, Acc = compiled.run(Fw, gam, u, v, a)
        else:
            U = np.empty((n1 - n0, n_s, n_col))
            Acc = np.empty_like(U)
            for i in range(n1 - n0):
                up = u + c_uv * v + c_ua * a
                vp = v + c_va * a
                if af:
                    uw, vw = af * u + (1 - af) * up, af * v + (1 - af) * vp
                else:
                    uw, vw = up, vp
                a = step.solve(Fw[i][:, None] * gam, uw, vw, a)
                u = up + bu * a
                v = vp + bv * a
                U[i], Acc[i] = u, a
        Yu[n0:n1], Ya[n0:n1] = _apply(A_u, U), _apply(A_a, Acc)
        _checked(LoadHistory(t[n0:n1], Yu[n0:n1], Ya[n0:n1]), first=n0 - settle)
        if progress is not None and n1 - 1 > settle:
            progress(n1 - 1 - settle, n_steps - settle)
    return LoadHistory(t, Yu, Ya)


def _checked(h: LoadHistory, first: int = 0) -> LoadHistory:
    """``h``, or SolverError naming the first step where an output is not finite (``h``
    starts at step ``first``)."""
    ok = np.isfinite(h.u).all((1, 2)) & np.isfinite(h.a).all((1, 2))
    if not ok.all():
        n = int(np.flatnonzero(~ok)[0])
        raise SolverError(f"the structure's response became non-finite at step {first + n} "
                          f"(t = {h.t[n]:.6g} s) under the moving loads")
    return h


def _modal_filter(m, c, k, scheme: Scheme, dt: float, W: np.ndarray, gam: np.ndarray,
                  A_u, A_a) -> tuple[np.ndarray, np.ndarray]:
    """The generalized-α recursion of every diagonal mode as a linear filter in time.

    Per mode (mass m, damping c, stiffness k) the step maps x = (u, v, a) linearly,
    x_{n+1} = A x_n + b w_{n+1}, w the modal force at t_w; from the static state at t = 0
    (a fixed point of the recursion for the force w_0) the deviation is the filter
    y = e (I − A z⁻¹)⁻¹ b (w − w_0), a third-order recursion per mode
    (:func:`scipy.signal.lfilter`), the same arithmetic as the step to round-off.

    Returns
    -------
    tuple of ndarray
        ``A_u u`` and ``A_a a`` histories, shapes (n_t, n_u, n_col), (n_t, n_a, n_col).
    """
    from scipy.signal import lfilter
    am, af, beta, gamma_n = scheme.alpha_m, scheme.alpha_f, scheme.beta, scheme.gamma
    c_uv, c_ua, c_va = predictor_coefficients(dt, scheme)
    cm, cc, ck = 1.0 - am, (1.0 - af) * gamma_n * dt, (1.0 - af) * beta * dt * dt
    bu, bv = beta * dt * dt, gamma_n * dt
    s = cm * m + cc * c + ck * k
    n_m = len(m)
    ra = -np.stack([k, c + k * (1 - af) * c_uv,
                    c * (1 - af) * c_va + k * (1 - af) * c_ua + am * m], -1) / s[:, None]
    A = np.empty((n_m, 3, 3))
    A[:, 0] = np.array([1.0, c_uv, c_ua]) + bu * ra
    A[:, 1] = np.array([0.0, 1.0, c_va]) + bv * ra
    A[:, 2] = ra
    b = np.stack([bu / s, bv / s, 1 / s], -1)
    den = _charpoly(A)
    # acceleration row (e = [0, 0, 1]): e (I − A z⁻¹)⁻¹ b = e b + z⁻¹ e (I − A z⁻¹)⁻¹ A b,
    # and with C = e, B = A b the second term is the SISO ratio
    # [det(I − (A − B e) z⁻¹) − det(I − A z⁻¹)] / det(I − A z⁻¹)
    Be = np.zeros((n_m, 3, 3))
    Be[:, :, 2] = np.einsum("mij,mj->mi", A, b)
    num = b[:, 2, None] * den + (_charpoly(A - Be) - den)
    dw = np.ascontiguousarray((W - W[:1]).T)                 # (n_m, n_t)
    acc = np.empty_like(dw)
    for j in range(n_m):
        acc[j] = lfilter(num[j], den[j], dw[j])
    # velocity and displacement by the scheme's own updates (running sums from the static
    # state): better conditioned than filtering them
    vel = np.zeros_like(acc)
    np.cumsum(dt * ((1 - gamma_n) * acc[:, :-1] + gamma_n * acc[:, 1:]), axis=1,
              out=vel[:, 1:])
    disp = np.zeros_like(acc)
    np.cumsum(dt * vel[:, :-1] + dt * dt * ((0.5 - beta) * acc[:, :-1] + beta * acc[:, 1:]),
              axis=1, out=disp[:, 1:])
    disp += (W[0] / k)[:, None]                             # the static state at t = 0
    g = gam[None, None, :]
    Yu = np.asarray(A_u @ disp).T[:, :, None] * g
    Ya = np.asarray(A_a @ acc).T[:, :, None] * g
    return Yu, Ya


def _charpoly(A: np.ndarray) -> np.ndarray:
    """Coefficients (1, c1, c2, c3) of det(I − A z⁻¹) for a stack of 3×3 matrices."""
    tr = np.einsum("mii->m", A)
    tr2 = np.einsum("mij,mji->m", A, A)
    return np.stack([np.ones_like(tr), -tr, 0.5 * (tr * tr - tr2), -np.linalg.det(A)], -1)


def _apply(A, X: np.ndarray) -> np.ndarray:
    """A applied to every state of a chunk: (n_t, n_s, n_col) → (n_t, n_out, n_col)."""
    n_t, n_s, n_col = X.shape
    Y = A @ np.moveaxis(X, 0, 1).reshape(n_s, n_t * n_col)
    return np.moveaxis(Y.reshape(A.shape[0], n_t, n_col), 1, 0)


class _DiagonalStep:
    """The step on diagonal M, C, K (system modes with classical damping)."""

    def __init__(self, m, c, k, s, am):
        self.m, self.c, self.k, self.s, self.am = m, c, k, s, am

    def K_apply(self, u):
        return self.k * u

    def solve(self, F, uw, vw, a):
        g = F - self.c * vw - self.k * uw
        if self.am:
            g -= self.am * self.m * a
        return g / self.s


class _SparseStep:
    """The step on sparse (or dense) M, C, K with the factor of S."""

    def __init__(self, M, C, K, S_lu, am):
        self.M, self.C, self.K, self.S_lu, self.am = M, C, K, S_lu, am
        # C v + K u as one product with [C K] on [v; u]: on these small models the sparse
        # dispatch (about 10 µs a call), not the arithmetic, is the cost of a product
        self.CK = (sp.hstack([C, K]).tocsr() if sp.issparse(C) and sp.issparse(K)
                   else np.hstack([np.asarray(C), np.asarray(K)]))

    def K_apply(self, u):
        return self.K @ u

    def solve(self, F, uw, vw, a):
        g = F - self.CK @ np.concatenate([vw, uw])
        if self.am:
            g -= self.am * (self.M @ a)
        return self.S_lu.solve(g)
