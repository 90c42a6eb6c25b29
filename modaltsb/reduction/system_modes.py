"""Second reduction: the assembled structure in its own (system) modes.

For many right-hand-side columns (PEM frequencies, Monte Carlo samples) the cost per column
and step of the exact stepper is one sparse triangular solve with the factor of
S_s = c_m M + c_c C + c_k K and three sparse products — slow BLAS-2 work on the dense blocks
of the Craig–Bampton matrices.  In the structure's own undamped modes q_s = Φ η
(Φᵀ M Φ = I, Φᵀ K Φ = Λ, lowest modes up to ``reduction.system_cutoff_hz``) the mass and
stiffness are diagonal; the damping C̃ = Φᵀ C Φ is kept full (``system_damping = "full"``:
the non-proportional fastener, CA-mortar and bearing dampers exactly, within the kept
modes) or replaced by its diagonal (``"diagonal"``: classical modal damping, an
approximation whose cost the tests measure against the full model).  The step then works on
dense n_m × n_m (or diagonal) blocks: BLAS-3 over the columns.

The modes come from a dense symmetric eigensolution for small structures and, above
:data:`DENSE_LIMIT` coordinates, from shift-invert Lanczos (ARPACK through
``scipy.sparse.linalg.eigsh``) in slices of the spectrum: each slice returns the modes
nearest its shift σ, so every eigenvalue within their largest distance d of σ should be
found, and the next shift is placed so that its interval overlaps the one before (a slice
that leaves a gap is repeated with a lower shift).  Lanczos can miss a member of a tight
cluster (identical spans) without any residual showing it, so every slice boundary c is
checked with an inertia (Sturm) count: by Sylvester's law the number of eigenvalues below
c is the number of negative pivots of an LDLᵀ of K − cM (:func:`inertia`,
:func:`count_below`), and it must equal the number of modes found below c; a slice that
comes up short is searched again with the modes found deflated, and an error names it if
that does not close the count.  A final Rayleigh–Ritz step on all the vectors found makes
them exactly M-orthonormal and K-diagonal; their residuals are checked.

Truncating system modes removes the quasi-static flexibility that the higher modes carry
(the rail's local bowl under a wheel); keep the cut-off well above the excitation band and
check the convergence (``docs/theory.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from modaltsb.errors import ModelError, SolverError
from modaltsb.reduction.synthesis import Structure

__all__ = ["ModalStructure", "system_modes", "system_modes_key", "DENSE_LIMIT", "Inertia",
           "inertia",
           "count_below", "INERTIA_MARGIN", "DENSE_INERTIA_LIMIT"]

#: Structures with more coordinates than this use the sparse (sliced Lanczos) eigensolver.
DENSE_LIMIT = 3000


def system_modes_key(case) -> tuple:
    """The cache key of a structure's system modes: everything that shapes them (track,
    bridge, approaches, the whole ``[reduction]`` table), nothing of the train or the run.

    Parameters
    ----------
    case : Case
        The case.

    Returns
    -------
    tuple
        ``("system_modes", track, bridge, approach, reduction)``.
    """
    return ("system_modes", case.track, case.bridge, case.approach, case.reduction)


@dataclass(frozen=True, eq=False)
class ModalStructure:
    """The structure in its lowest system modes.

    Attributes
    ----------
    Phi : ndarray (n_dofs, n_m)
        Mass-normalised modes in the structure's coordinates.
    omega2 : ndarray (n_m,)
        Eigenvalues ω² [rad² s-2].
    M, C, K : scipy.sparse or ndarray (n_m, n_m)
        I, C̃ (full or diagonal), Λ.
    damping : str
        ``full`` or ``diagonal``.
    residual_K : scipy.sparse or None
        The structure's stiffness, kept for the static residual of the truncated modes
        (``reduction.system_residual = "static"``); None without it.
    inertia : tuple of (float, int)
        The certified inertia counts that closed the sliced eigensolution: (c, N) with N the
        number of eigenvalues of (K, M) below c [rad² s-2], one per slice boundary, each
        equal to the number of modes found below c (the last c lies above the cut-off, so
        no mode below the cut-off is missing).  Empty where no count was made (dense
        eigensolution).
    """

    Phi: np.ndarray
    omega2: np.ndarray
    M: object
    C: object
    K: object
    damping: str
    residual_K: object = None
    inertia: tuple = ()

    @property
    def n_modes(self) -> int:
        return self.Phi.shape[1]

    @property
    def inertia_checked(self) -> bool:
        """Whether an inertia count proved that no mode below the cut-off is missing."""
        return bool(self.inertia)

    @property
    def frequency(self) -> np.ndarray:
        """Natural frequencies [Hz]."""
        return np.sqrt(np.maximum(self.omega2, 0.0)) / (2 * math.pi)


#: Certification threshold of :func:`inertia`: the bound β on the scaled perturbation times
#: the estimate of ‖(W(K − σM)W)⁻¹‖₂ must not exceed this (Weyl needs < 1; the factor 4
#: covers an estimate low by up to 2× and the second-order terms of the bound).
INERTIA_MARGIN = 0.25

#: Up to this many coordinates an uncertified sparse count is redone densely (symmetric
#: eigenvalues of W(K − σM)W, backward stable whatever the pivots).
DENSE_INERTIA_LIMIT = 1000

_U = np.finfo(float).eps / 2          # unit roundoff


@dataclass(frozen=True)
class Inertia:
    """Sylvester inertia count of K − σM, with its certificate.

    Attributes
    ----------
    sigma : float
        The shift σ [rad² s-2].
    n_below : int
        Negative pivots (or eigenvalues) of K − σM: the number of eigenvalues λ < σ of
        (K, M) when ``certified``; -1 where no factorisation was obtained.
    certified : bool
        Whether the count is proved: the rounding of the factorisation is too small to
        move an eigenvalue of W(K − σM)W across zero.
    margin : float
        β · ‖(W(K − σM)W)⁻¹‖₂ [-]; certified needs ≤ :data:`INERTIA_MARGIN`; inf where it
        could not be formed.
    backward_error : float
        β [-]: bound on the 2-norm of the perturbation of W(K − σM)W whose inertia was
        counted, W = diag(K + |σ|M)^-1/2 (unit diagonal of K + |σ|M).
    method : str
        ``"ldlt"`` (sparse LDLᵀ, SuperLU in symmetric mode) or ``"dense"`` (symmetric
        eigenvalues, the fallback up to :data:`DENSE_INERTIA_LIMIT` coordinates).
    reason : str
        Why the count is not certified; empty when it is.
    """

    sigma: float
    n_below: int
    certified: bool
    margin: float
    backward_error: float
    method: str = "ldlt"
    reason: str = ""


def _sym_csc(A):
    A = sp.csc_matrix(A, dtype=float)
    return sp.csc_matrix((A + A.T) * 0.5)


def _inertia_ldlt(K, M, A, w, sigma: float) -> Inertia:
    """The sparse LDLᵀ count of A = K − σM and its a-posteriori certificate."""
    n = A.shape[0]

    def fail(reason, count=-1, margin=math.inf, beta=math.inf):
        return Inertia(sigma, count, False, margin, beta, "ldlt", reason)

    lu = None
    for spec in ("MMD_AT_PLUS_A", "COLAMD"):
        try:
            f = spla.splu(A, permc_spec=spec, diag_pivot_thresh=0.0,
                          options=dict(SymmetricMode=True))
        except RuntimeError as exc:         # an exactly zero column: σ is an eigenvalue
            return fail(f"K − σM is singular to working precision ({exc})")
        if np.array_equal(f.perm_r, f.perm_c):
            lu = f
            break
    if lu is None:
        return fail("an exactly zero pivot forced an off-diagonal pivot in both orderings")
    L, U = lu.L.tocsc(), lu.U.tocsc()
    d = U.diagonal()
    count = int(np.count_nonzero(d < 0))
    if not np.all(np.isfinite(d)) or np.any(d == 0):
        return fail("a zero or non-finite pivot", count)
    wp = np.empty(n)
    wp[lu.perm_c] = w                       # row/column p[i] of P A Pᵀ is i of A
    aL = abs(L)
    k = min(int(np.diff(L.tocsr().indptr).max()), int(np.diff(U.indptr).max())) + 2
    gamma = k * _U / (1 - k * _U)
    DLt = sp.csc_matrix(sp.diags(d) @ L.T)
    dU = abs(U - DLt) + _U * abs(DLt)
    beta = float(gamma * np.max(wp * (aL @ (abs(U) @ wp)))
                 + np.max(wp * (aL @ (dU @ wp)))
                 + 2 * _U * np.max(w * (abs(K) @ w + abs(sigma) * (abs(M) @ w))))
    if not math.isfinite(beta):
        return fail("non-finite backward error bound", count)

    def inv_scaled(x):                      # (W A W)⁻¹ x
        return lu.solve(np.ravel(x) / w) / w

    if n <= 50:
        mu = np.linalg.eigvalsh((A.toarray() * w[:, None]) * w[None, :])
        inv_norm = 1.0 / float(np.min(np.abs(mu)))
    else:
        op = spla.LinearOperator((n, n), matvec=inv_scaled, dtype=float)
        v0 = np.random.default_rng(12345).standard_normal(n)
        try:
            nu = spla.eigsh(op, k=1, which="LM", ncv=min(n - 1, 20), tol=1e-3, v0=v0,
                            maxiter=100, return_eigenvectors=False)
        except spla.ArpackNoConvergence as exc:
            nu = exc.eigenvalues
        if len(nu) == 0:
            return fail("no estimate of ‖(K − σM)⁻¹‖", count, beta=beta)
        inv_norm = float(np.max(np.abs(nu)))
    margin = float(beta * inv_norm)
    if not margin <= INERTIA_MARGIN:
        return fail(f"σ lies within rounding of an eigenvalue, or the pivots grew (margin "
                    f"{margin:.3g} > {INERTIA_MARGIN})", count, margin, beta)
    return Inertia(sigma, count, True, margin, beta, "ldlt")


def _inertia_dense(A, w, sigma: float) -> Inertia:
    """Dense count: eigenvalues of W A W (LAPACK, backward stable: the computed ones are
    exact for a perturbation of 2-norm ≤ p(n) u ‖W A W‖₂, taken as 8 n u ‖W A W‖₂)."""
    n = A.shape[0]
    mu = np.linalg.eigvalsh((A.toarray() * w[:, None]) * w[None, :])
    count = int(np.count_nonzero(mu < 0))
    beta = 8 * n * _U * float(np.max(np.abs(mu)))
    small = float(np.min(np.abs(mu)))
    margin = beta / small if small > 0 else math.inf
    if not margin <= INERTIA_MARGIN:
        return Inertia(sigma, count, False, margin, beta, "dense",
                       f"σ lies within rounding of an eigenvalue (margin {margin:.3g} > "
                       f"{INERTIA_MARGIN})")
    return Inertia(sigma, count, True, margin, beta, "dense")


def inertia(K, M, sigma: float) -> Inertia:
    """Count the eigenvalues of K φ = λ M φ below σ, with a certificate.

    By Sylvester's law of inertia, K − σM = M^½(M^-½ K M^-½ − σI)M^½ has as many negative
    eigenvalues as the pencil has eigenvalues below σ, and a congruence P(K − σM)Pᵀ =
    L D Lᵀ (L unit lower triangular) has as many as D has negative entries.  The LDLᵀ is
    SuperLU's sparse LU in symmetric mode with ``diag_pivot_thresh = 0``: a symmetric
    fill-reducing ordering, after which SuperLU takes the diagonal pivot of every column
    unless it is exactly zero (``dpivotL``: threshold 0 · max).  Whether it did is checked
    (``perm_r == perm_c``; otherwise the other ordering is tried); then U = D Lᵀ and
    D = diag(U).  Without pivoting, the factorisation of an indefinite matrix is not
    backward stable in general (a tiny pivot can grow the factors), so the count is
    certified a posteriori: with W = diag(K + |σ|M)^-½, the computed factors satisfy
    L D Lᵀ = P(K − σM + F)Pᵀ with ‖WFW‖₂ ≤ ‖WFW‖∞ ≤ β (F symmetric),

        β = γ_k ‖W|L||U|W‖∞ + ‖W|L|(|U − D Lᵀ| + u|D||Lᵀ|)W‖∞ + 2u‖W(|K| + |σ||M|)W‖∞

    (the rounding of the LU, |L U − P A Pᵀ| ≤ γ_k |L||U| with k the longest inner
    product, Higham Thm 9.3; the departure of the computed U from D Lᵀ; the rounding of
    K − σM), all evaluated from nonnegative matrix–vector products.  L D Lᵀ is congruent to
    D, so it has exactly the counted inertia, and by Weyl's theorem W(K − σM)W has the same
    one when β ‖(W(K − σM)W)⁻¹‖₂ < 1; that norm is estimated by Lanczos on the factors, and
    the count is certified when the product is ≤ :data:`INERTIA_MARGIN`.  Large pivot growth
    shows up in β, so an unstable factorisation is refused rather than trusted; otherwise
    the certificate fails only when σ lies within rounding of an eigenvalue (measured on a
    nine-span model: relative distances below about 3e-9).  Up to
    :data:`DENSE_INERTIA_LIMIT` coordinates a refused sparse count is redone densely.

    Parameters
    ----------
    K, M : sparse or ndarray (n, n)
        Symmetric stiffness [N m-1] and positive definite mass [kg] (any consistent units;
        their symmetric parts are used).
    sigma : float
        The shift σ [rad² s-2].

    Returns
    -------
    Inertia
        The count and its certificate.
    """
    K, M = _sym_csc(K), _sym_csc(M)
    sigma = float(sigma)
    A = sp.csc_matrix(K - sigma * M)
    A.sort_indices()
    w = 1.0 / np.sqrt(np.maximum(K.diagonal() + abs(sigma) * M.diagonal(), 1e-300))
    res = _inertia_ldlt(K, M, A, w, sigma)
    if not res.certified and A.shape[0] <= DENSE_INERTIA_LIMIT:
        dense = _inertia_dense(A, w, sigma)
        if dense.certified:
            return dense
    return res


def count_below(K, M, sigma: float) -> int:
    """Number of eigenvalues λ < σ of K φ = λ M φ (certified inertia count).

    Parameters
    ----------
    K, M : sparse (n, n)
        Symmetric stiffness and positive definite mass (consistent units).
    sigma : float
        The shift σ [rad² s-2].

    Returns
    -------
    int
        The number of eigenvalues below σ.

    Raises
    ------
    SolverError
        If the count cannot be certified (σ within rounding of an eigenvalue, or an
        unstable factorisation); see :func:`inertia`.
    """
    res = inertia(K, M, sigma)
    if not res.certified:
        raise SolverError(f"inertia count at σ = {sigma:.6g} rad²/s² "
                          f"({_hz(sigma):.6g} Hz) not certified: {res.reason}; "
                          "move σ away from the eigenvalue")
    return res.n_below


def _hz(lam: float) -> float:
    return math.sqrt(max(lam, 0.0)) / (2 * math.pi)


def _eigsh(K, M, k: int, sigma: float, OPinv=None):
    """Shift-invert Lanczos (one call; the tests starve it through this name)."""
    try:
        return spla.eigsh(K, k=k, M=M, sigma=sigma, which="LM", OPinv=OPinv)
    except (spla.ArpackNoConvergence, RuntimeError) as exc:
        raise SolverError(f"system modes: Lanczos failed at σ = {sigma:.4g} ({exc})") \
            from None


def _boundary(K, M, w, lo: float, hi: float) -> Inertia:
    """A certified count point c in (lo, hi]-ish, in a gap between the slice's eigenvalues.

    The slice is complete (if Lanczos found every eigenvalue within d of σ) up to hi, and
    the eigenvalue just above hi (the farthest one) or hi itself closes the last gap.  The
    widest relative gaps of the top twentieth of the slice are tried first, so that the count
    point is well away from every eigenvalue (and the kept part of the slice large).
    """
    above = w[w >= hi]
    inner = np.sort(w[(w >= lo) & (w < hi)])
    pts = np.concatenate([[lo], inner, [above.min() if above.size else hi]])
    a, b = pts[:-1], pts[1:]
    rel = (b - a) / np.maximum(np.abs(b), 1e-300)
    top = max(1, a.size // 20)
    first = list(np.argsort(-rel[-top:]) + (a.size - top))
    order = first + [j for j in np.argsort(-rel) if j < a.size - top]
    tried = 0
    last = None
    for j in order:
        if not rel[j] > 0:
            continue
        c = 0.5 * (a[j] + b[j])
        if not c > lo:
            continue
        last = inertia(K, M, c)
        if last.certified:
            return last
        tried += 1
        if tried == 6:
            break
    why = last.reason if last is not None else "no gap between the slice's eigenvalues"
    raise SolverError(f"system modes: no certified inertia count in the slice "
                      f"{_hz(lo):.6g}–{_hz(hi):.6g} Hz ({why})")


def _recover(K, M, sigma: float, w, V, lo: float, c: float, expected: int,
             rounds: int = 3):
    """Search the slice [lo, c) again with everything found so far deflated.

    The operator P (K − σM)⁻¹ Pᵀ, P = I − Q Qᵀ M with Q the M-orthonormalised vectors of
    the slice, is M-symmetric and annihilates the modes found, so Lanczos sees only the
    others, nearest σ first: the missing members of a cluster (which a Krylov space of one
    starting vector may not contain) become the dominant eigenvalues.
    """
    n = K.shape[0]
    inside = (w >= lo) & (w < c)
    have_w, have_V = [w[inside]], [V[:, inside]]
    basis = [V]
    found = int(inside.sum())
    lu = spla.splu(sp.csc_matrix(K - sigma * M))
    for _ in range(rounds):
        if found > expected:
            break
        B = np.hstack(basis)
        G = B.T @ (M @ B)
        try:
            R = sla.cholesky((G + G.T) / 2, lower=False)
        except sla.LinAlgError:
            break                            # dependent vectors: spurious copies
        Q = sla.solve_triangular(R, B.T, trans="T", lower=False).T      # B R⁻¹
        MQ = M @ Q

        def opinv(y, Q=Q, MQ=MQ):
            y = np.ravel(y)
            x = lu.solve(y - MQ @ (Q.T @ y))
            return x - Q @ (MQ.T @ x)

        k = min(expected - found + 5, n - 2 - Q.shape[1])
        if k < 1:
            break
        op = spla.LinearOperator((n, n), matvec=opinv, dtype=float)
        w2, V2 = _eigsh(K, M, k, sigma, OPinv=op)
        sel = (w2 >= lo) & (w2 < c)
        have_w.append(w2[sel])
        have_V.append(V2[:, sel])
        basis.append(V2)
        found += int(sel.sum())
        if found == expected:
            return np.concatenate(have_w), np.hstack(have_V)
    raise SolverError(f"system modes: slice {_hz(lo):.6g}–{_hz(c):.6g} Hz: the inertia "
                      f"count gives {expected} modes there, sliced Lanczos found {found} "
                      f"(after deflated searches at σ = {sigma:.6g} rad²/s²)")


def _sliced_lanczos(K, M, lam_max: float, chunk: int = 300,
                    rtol: float = 1e-6) -> tuple[np.ndarray, np.ndarray, tuple]:
    """All eigenpairs K φ = λ M φ with λ ≤ lam_max of a sparse SPD pair, counts checked.

    Parameters
    ----------
    K, M : sparse (n, n)
        Stiffness (positive definite) and mass.
    lam_max : float
        Upper end of the wanted part of the spectrum [rad² s-2].
    chunk : int
        Eigenpairs per shift.
    rtol : float
        Relative residual ‖Kφ − λMφ‖/‖Kφ‖ required of every returned pair.

    Returns
    -------
    lam, Phi, counts
        Eigenvalues (ascending), M-orthonormal modes, and the certified inertia counts
        (c [rad² s-2], number of eigenvalues below c) of the slice boundaries, each equal to
        the number of modes found below c; the last c exceeds lam_max.

    Raises
    ------
    SolverError
        If Lanczos fails, a slice stays short of its inertia count after the deflated
        searches (the message names the slice and both counts), or a residual is too large.
    """
    n = K.shape[0]
    K, M = _sym_csc(K), _sym_csc(M)
    lo, n_lo, sigma = 0.0, 0, 0.0   # every eigenvalue below lo (n_lo of them) has been found
    vals, vecs, counts = [], [], []
    while lo <= lam_max:
        k = min(chunk, n - 2 - n_lo)
        if k < 1:
            raise SolverError(f"system modes: the cut-off {_hz(lam_max):.4g}"
                              " Hz reaches the top of the spectrum; use a lower "
                              "reduction.system_cutoff_hz or system_cutoff_hz = inf (dense)")
        w, V = _eigsh(K, M, k, sigma)
        d = float(np.max(np.abs(w - sigma)))
        if not d > 0:
            raise SolverError(f"system modes: degenerate Lanczos slice at σ = {sigma:.4g}")
        if sigma - d > lo and vals:          # a gap between this slice and the last
            sigma = 0.5 * (lo + sigma)
            continue
        hi = sigma + d * (1.0 - 1e-9)
        count = _boundary(K, M, w, lo, hi)   # certified count at c, lo < c ≤ hi-ish
        c = count.sigma
        keep = (w >= lo) & (w < c)
        wk, Vk = w[keep], V[:, keep]
        expected = count.n_below - n_lo
        if wk.size != expected:              # a mode missed (or doubled) in [lo, c)
            wk, Vk = _recover(K, M, sigma, w, V, lo, c, expected)
        vals.append(wk)
        vecs.append(Vk)
        counts.append((c, count.n_below))
        lo, n_lo = c, count.n_below
        sigma = lo + 0.8 * d
    lam = np.concatenate(vals)
    Phi = np.hstack(vecs)
    sel = lam <= lam_max * (1 + 1e-6)
    Phi = Phi[:, sel]
    # Rayleigh–Ritz on everything found: exact M-orthonormality and a diagonal K
    Kr = Phi.T @ (K @ Phi)
    Mr = Phi.T @ (M @ Phi)
    lam, Y = sla.eigh((Kr + Kr.T) / 2, (Mr + Mr.T) / 2)
    Phi = Phi @ Y
    KP, MP = K @ Phi, M @ Phi
    res = np.linalg.norm(KP - MP * lam, axis=0) / np.maximum(np.linalg.norm(KP, axis=0),
                                                               1e-300)
    if np.any(res > rtol):
        j = int(np.argmax(res))
        raise SolverError(f"system modes: residual {res[j]:.2e} of mode {j + 1} "
                          f"({_hz(lam[j]):.2f} Hz) above {rtol}")
    keep = lam <= lam_max
    return lam[keep], Phi[:, keep], tuple(counts)


def system_modes(structure: Structure, cutoff_hz: float,
                 damping: str = "full", dense_limit: int | None = None) -> ModalStructure:
    """Lowest undamped modes of the assembled structure up to ``cutoff_hz``.

    Parameters
    ----------
    structure : Structure
        The assembled (reduced or unreduced) structure.
    cutoff_hz : float
        Keep the modes with f ≤ cutoff_hz [Hz] (inf: all).
    damping : {"full", "diagonal"}
        Keep Φᵀ C Φ full or only its diagonal.
    dense_limit : int, optional
        Use the dense eigensolver up to this many coordinates (default
        :data:`DENSE_LIMIT`), sliced Lanczos above (a finite cut-off is needed there).

    Returns
    -------
    ModalStructure
        The modal structure.

    Raises
    ------
    ModelError
        If no mode lies below the cut-off.
    SolverError
        If the sliced eigensolution fails (Lanczos, a slice short of its inertia count, a
        residual).
    """
    lam_max = (2 * math.pi * cutoff_hz) ** 2 if math.isfinite(cutoff_hz) else None
    limit = DENSE_LIMIT if dense_limit is None else dense_limit
    n = structure.K.shape[0]
    counts = ()
    if lam_max is not None and n > limit:
        lam, Phi, counts = _sliced_lanczos(structure.K, structure.M, lam_max)
    else:
        K = structure.K.toarray()
        M = structure.M.toarray()
        if lam_max is None:
            lam, Phi = sla.eigh(K, M)
        else:
            lam, Phi = sla.eigh(K, M, subset_by_value=(-np.inf, lam_max), driver="gvx")
        if lam.size:
            Phi = Phi / np.sqrt(np.einsum("ij,ij->j", Phi, M @ Phi))
    if lam.size == 0:
        raise ModelError(f"reduction.system_cutoff_hz = {cutoff_hz!r}: no system mode below "
                         "the cut-off")
    Ct = Phi.T @ (structure.C @ Phi)
    Ct = (Ct + Ct.T) / 2
    n = lam.size
    C = sp.diags(np.diag(Ct)).tocsr() if damping == "diagonal" else Ct
    Phi = np.ascontiguousarray(Phi)         # rows gathered by the contact rows each step
    return ModalStructure(Phi, lam, sp.identity(n, format="csr"), C,
                          sp.diags(lam).tocsr(), damping, inertia=counts)
