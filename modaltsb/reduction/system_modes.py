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
nearest its shift σ, so every eigenvalue within their largest distance d of σ is found, and
the next shift is placed so that its interval overlaps the one before (a slice that leaves
a gap is repeated with a lower shift).  A final Rayleigh–Ritz step on all the vectors
found makes them exactly M-orthonormal and K-diagonal; their residuals are checked.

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

__all__ = ["ModalStructure", "system_modes", "DENSE_LIMIT"]

#: Structures with more coordinates than this use the sparse (sliced Lanczos) eigensolver.
DENSE_LIMIT = 3000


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
    """

    Phi: np.ndarray
    omega2: np.ndarray
    M: object
    C: object
    K: object
    damping: str
    residual_K: object = None

    @property
    def n_modes(self) -> int:
        return self.Phi.shape[1]

    @property
    def frequency(self) -> np.ndarray:
        """Natural frequencies [Hz]."""
        return np.sqrt(np.maximum(self.omega2, 0.0)) / (2 * math.pi)


def _sliced_lanczos(K, M, lam_max: float, chunk: int = 300,
                    rtol: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """All eigenpairs K φ = λ M φ with λ ≤ lam_max of a sparse SPD pair.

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
    lam, Phi
        Eigenvalues (ascending) and M-orthonormal modes.
    """
    n = K.shape[0]
    K, M = sp.csc_matrix(K), sp.csc_matrix(M)
    lo, sigma = 0.0, 0.0        # every eigenvalue below lo has been found
    vals, vecs = [], []
    while lo <= lam_max:
        k = min(chunk, n - 2 - sum(v.shape[1] for v in vecs))
        if k < 1:
            raise SolverError(f"system modes: the cut-off {math.sqrt(lam_max) / (2 * math.pi):.4g}"
                              " Hz reaches the top of the spectrum; use a lower "
                              "reduction.system_cutoff_hz or system_cutoff_hz = inf (dense)")
        try:
            w, V = spla.eigsh(K, k=k, M=M, sigma=sigma, which="LM")
        except (spla.ArpackNoConvergence, RuntimeError) as exc:
            raise SolverError(f"system modes: Lanczos failed at σ = {sigma:.4g} ({exc})") \
                from None
        d = float(np.max(np.abs(w - sigma)))
        if not d > 0:
            raise SolverError(f"system modes: degenerate Lanczos slice at σ = {sigma:.4g}")
        if sigma - d > lo and vals:          # a gap between this slice and the last
            sigma = 0.5 * (lo + sigma)
            continue
        hi = sigma + d * (1.0 - 1e-9)
        keep = (w >= lo) & (w < hi)
        vals.append(w[keep])
        vecs.append(V[:, keep])
        lo = hi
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
                          f"({math.sqrt(max(lam[j], 0)) / (2 * math.pi):.2f} Hz) above {rtol}")
    keep = lam <= lam_max
    return lam[keep], Phi[:, keep]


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
    """
    lam_max = (2 * math.pi * cutoff_hz) ** 2 if math.isfinite(cutoff_hz) else None
    limit = DENSE_LIMIT if dense_limit is None else dense_limit
    n = structure.K.shape[0]
    if lam_max is not None and n > limit:
        lam, Phi = _sliced_lanczos(structure.K, structure.M, lam_max)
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
                          sp.diags(lam).tocsr(), damping)
