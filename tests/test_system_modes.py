"""Second reduction to system modes: exact with every mode kept, convergent when truncated,
and no mode missed by the sliced eigensolver (inertia counts)."""

import math

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.sparse as sp

import modaltsb
import modaltsb.reduction.system_modes as sm
from modaltsb.errors import SolverError
from modaltsb.reduction.synthesis import build_structure
from modaltsb.reduction.system_modes import count_below, inertia, system_modes

from cases import ONE_SPAN

TINY = {**ONE_SPAN, "analysis.duration": 0.08, "reduction.cutoff_hz": 200.0}
NAMES = ("girder_disp_z", "rail_disp_z", "wheel_force_z", "wheel_force_y", "carbody_acc_z")
#: Nine identical 10 m spans, unreduced (1161 DOFs): a spectrum of tight clusters (pairs
#: 2.6e-12, 5.9e-8 and 3.6e-7 apart relatively, forty modes within 48–52 Hz).
NINE = {**TINY, "bridge.n_spans": 9, "reduction.method": "none",
        "approach.length_before": 10.0, "track.fastener_spacing": 2.5}
W2 = (2 * math.pi) ** 2


def _run(**kw):
    return modaltsb.run(modaltsb.load_case(overrides={**TINY, **kw}))


def test_modal_blocks_are_identity_and_eigenvalues():
    S = build_structure(modaltsb.load_case(overrides=TINY))
    ms = system_modes(S, 300.0)
    Phi = ms.Phi
    assert np.allclose(Phi.T @ (S.M @ Phi), np.eye(ms.n_modes), atol=1e-9)
    assert np.allclose(Phi.T @ (S.K @ Phi), np.diag(ms.omega2), rtol=1e-9,
                       atol=1e-9 * ms.omega2.max())
    assert ms.frequency.max() <= 300.0


def test_every_system_mode_kept_reproduces_the_sparse_stepper():
    """A change of basis with every mode and the full ΦᵀCΦ is the same linear system."""
    ref = _run()
    full = _run(**{"reduction.system_modes": "truncated",
                   "reduction.system_cutoff_hz": math.inf})
    for n in NAMES:
        scale = float(np.abs(ref[n]).max())
        assert float(np.abs(full[n] - ref[n]).max()) <= 1e-7 * scale, n


def test_truncation_converges_and_diagonal_damping_is_an_approximation():
    ref = _run()

    def err(ds, n):
        return float(np.abs(ds[n] - ref[n]).max() / (ref[n].max() - ref[n].min()))

    low = _run(**{"reduction.system_modes": "truncated", "reduction.system_cutoff_hz": 300.0})
    high = _run(**{"reduction.system_modes": "truncated", "reduction.system_cutoff_hz": 3000.0})
    diag = _run(**{"reduction.system_modes": "truncated", "reduction.system_cutoff_hz": 3000.0,
                   "reduction.system_damping": "diagonal"})
    for n in ("wheel_force_z", "rail_disp_z", "girder_disp_z"):
        assert err(high, n) < err(low, n), n
    # dropping the off-diagonal (non-proportional) damping is an approximation of its own:
    # at 3000 Hz its error exceeds the truncation error (measured 5.9 % against 1.6 % of
    # the range for the worst response)
    assert max(err(diag, n) for n in NAMES) > max(err(high, n) for n in NAMES)
    # absolute bounds: max error over the run / range of the reference, measured (comment)
    # and bounded with a margin of 1.5x for the large 300 Hz errors and 2x for the small
    # 3000 Hz ones (rounding and solver changes move the small ones relatively more)
    bounds = {  # name: (300 Hz, 3000 Hz full damping, 3000 Hz diagonal damping)
        "girder_disp_z": (0.032, 7.0e-4, 0.023),   # measured 2.12 %, 0.034 %, 1.13 %
        "rail_disp_z": (0.46, 2.5e-3, 0.025),      # measured 30.7 %, 0.122 %, 1.22 %
        "wheel_force_z": (0.46, 0.033, 0.115),     # measured 30.4 %, 1.61 %, 5.72 %
        "wheel_force_y": (0.028, 1.2e-3, 0.015),   # measured 1.86 %, 0.057 %, 0.73 %
        "carbody_acc_z": (0.34, 0.012, 0.12),      # measured 22.3 %, 0.56 %, 5.93 %
    }
    for n, (b_low, b_high, b_diag) in bounds.items():
        assert err(low, n) <= b_low, (n, err(low, n))
        assert err(high, n) <= b_high, (n, err(high, n))
        assert err(diag, n) <= b_diag, (n, err(diag, n))


def test_sliced_lanczos_finds_every_mode_of_the_dense_solution():
    """The sparse slices (several shifts) return the same spectrum and subspace as the
    dense eigensolution, M-orthonormal, with nothing missed or doubled at the seams."""
    S = build_structure(modaltsb.load_case(overrides={**TINY, "bridge.n_spans": 2,
                                                      "reduction.method": "none"}))
    dense = system_modes(S, 400.0, dense_limit=10**9)
    sparse = system_modes(S, 400.0, dense_limit=0)
    assert dense.n_modes > 300                      # more than one slice of 300
    assert sparse.n_modes == dense.n_modes
    # every slice boundary closed by a certified inertia count, the last one above 400 Hz
    assert sparse.inertia_checked and not dense.inertia_checked
    assert len(sparse.inertia) >= 2
    assert sparse.inertia[-1][0] > 400.0 ** 2 * W2
    lam = sla.eigh(S.K.toarray(), S.M.toarray(), eigvals_only=True)
    for c, n_c in sparse.inertia:
        assert n_c == int(np.count_nonzero(lam < c))
    assert np.allclose(sparse.omega2, dense.omega2, rtol=1e-8)
    Phi = sparse.Phi
    assert np.allclose(Phi.T @ (S.M @ Phi), np.eye(sparse.n_modes), atol=1e-8)
    # same subspace: the dense modes are reproduced by projection onto the sparse ones
    P = dense.Phi - Phi @ (Phi.T @ (S.M @ dense.Phi))
    assert np.linalg.norm(P) <= 1e-6 * np.linalg.norm(dense.Phi)


# --- inertia (Sturm) counts -----------------------------------------------------------

@pytest.fixture(scope="module")
def nine():
    """The nine-span structure and its dense eigenvalues up to 160 Hz [rad² s-2]."""
    S = build_structure(modaltsb.load_case(overrides=NINE))
    lam = sla.eigh(S.K.toarray(), S.M.toarray(), eigvals_only=True,
                   subset_by_value=(-np.inf, 160.0 ** 2 * W2), driver="gvx")
    return S, lam


def test_inertia_count_equals_the_dense_count_in_clusters(nine):
    """Sylvester: negative pivots of the symmetric LDLᵀ of K − σM = eigenvalues below σ,
    for shifts in ordinary gaps and inside tight clusters of the nine-span spectrum."""
    S, lam = nine
    rel = np.diff(lam) / lam[1:]
    mid = 0.5 * (lam[1:] + lam[:-1])
    inner = np.arange(rel.size - 1)                 # gaps with a known eigenvalue above
    rng = np.random.default_rng(3)
    ordinary = rng.choice(inner[rel[inner] > 1e-3], 6, replace=False)
    # the two tightest gaps between 3e-8 and 1e-5 (the 48.92 Hz and 22.60 Hz pairs): the
    # shift lies within 3e-8 (relative) of two eigenvalues
    tight = [j for j in np.argsort(rel) if 3e-8 < rel[j] < 1e-5][:2]
    assert rel[tight[0]] < 1e-7
    # a shift inside the 48–52 Hz cluster (forty modes): between its members
    in_cluster = [j for j in inner if 48.0 ** 2 * W2 < mid[j] < 52.0 ** 2 * W2][::7]
    for j in [*ordinary, *tight, *in_cluster]:
        res = inertia(S.K, S.M, mid[j])
        assert res.certified and res.method == "ldlt", (j, res)
        assert res.n_below == j + 1, (j, res.n_below)
        assert count_below(S.K, S.M, mid[j]) == j + 1
    assert count_below(S.K, S.M, 0.5 * lam[0]) == 0
    # below the cut-off of the sliced tests
    assert count_below(S.K, S.M, 55.0 ** 2 * W2) == int(np.sum(lam < 55.0 ** 2 * W2))


def test_inertia_count_refuses_a_shift_within_rounding_of_an_eigenvalue(nine):
    """Between the members of a pair 2.6e-12 apart the count is rounding-dependent: it is
    not certified, and count_below raises instead of returning a guess."""
    S, lam = nine
    rel = np.diff(lam) / lam[1:]
    j = int(np.argmin(rel))
    assert rel[j] < 1e-11
    sigma = 0.5 * (lam[j] + lam[j + 1])
    res = inertia(S.K, S.M, sigma)
    assert not res.certified and res.margin > sm.INERTIA_MARGIN and res.reason
    with pytest.raises(SolverError, match="not certified"):
        count_below(S.K, S.M, sigma)


def test_inertia_count_on_small_pencils_with_hard_pivots():
    """Nine identical chains coupled by soft springs (clusters of nine with relative gaps
    down to 3e-11: every gap counted right), an exactly zero pivot and a tiny pivot (the
    sparse LDLᵀ refuses, the dense fallback counts)."""
    n0, copies = 12, 9
    T = sp.diags([-np.ones(n0 - 1), 2 * np.ones(n0), -np.ones(n0 - 1)], [-1, 0, 1])
    K = sp.kron(sp.identity(copies), T).tolil()
    for c in range(copies - 1):                     # a soft spring between the chain ends
        a, b = c * n0 + n0 - 1, (c + 1) * n0
        K[a, a] += 1e-7
        K[b, b] += 1e-7
        K[a, b] -= 1e-7
        K[b, a] -= 1e-7
    K = K.tocsc()
    M = sp.identity(n0 * copies, format="csc")
    lam = np.linalg.eigvalsh(K.toarray())
    gaps = 0.5 * (lam[1:] + lam[:-1])
    assert np.min(np.diff(lam) / lam[1:]) < 1e-10     # gaps within the clusters: 3e-11..
    for j in range(gaps.size):
        res = inertia(K, M, gaps[j])
        assert res.certified and res.method == "ldlt", (j, res)
        assert res.n_below == j + 1, (j, res)
    # A = K − 2M = [[0, 1], [1, 0]]: the first pivot is exactly zero (no symmetric
    # elimination in any ordering); the dense fallback counts the eigenvalue 1 below 2
    K2 = sp.csc_matrix(np.array([[2.0, 1.0], [1.0, 2.0]]))
    M2 = sp.identity(2, format="csc")
    assert sm._inertia_ldlt(K2, M2, sp.csc_matrix(K2 - 2.0 * M2), np.full(2, 0.5), 2.0)\
        .reason.startswith("an exactly zero pivot")
    res = inertia(K2, M2, 2.0)
    assert res.certified and res.method == "dense" and res.n_below == 1
    # K = [[1, ½], [½, 1]], σ = 1 − 2⁻⁵³: A = [[2⁻⁵³, ½], [½, 2⁻⁵³]], pivots 1.1e-16 and
    # -2.3e15: the growth of the sparse factors shows in the bound β, which refuses the
    # count (right here, but not by any guarantee); the dense fallback counts it
    K3 = sp.csc_matrix(np.array([[1.0, 0.5], [0.5, 1.0]]))
    s = 1.0 - 2.0 ** -53
    A = sp.csc_matrix(K3 - s * M2)
    assert A[0, 0] == 2.0 ** -53
    ldlt = sm._inertia_ldlt(K3, M2, A, 1 / np.sqrt(K3.diagonal() + s), s)
    assert ldlt.n_below == 1
    assert not ldlt.certified and ldlt.backward_error > 0.1
    assert inertia(K3, M2, s).method == "dense"
    assert count_below(K3, M2, s) == 1


def _drop_nearest(real, also_deflated):
    """A starved Lanczos: each slice misses the mode nearest its shift, which no residual
    can see (the modes it returns are exact)."""
    calls = []

    def eigsh(K, M, k, sigma, OPinv=None):
        w, V = real(K, M, k, sigma, OPinv)
        calls.append(OPinv is None)
        if OPinv is None or also_deflated:
            j = int(np.argmin(np.abs(w - sigma)))
            w, V = np.delete(w, j), np.delete(V, j, axis=1)
        return w, V

    return eigsh, calls


def test_starved_lanczos_is_caught_by_the_count_and_recovered(nine, monkeypatch):
    S, lam = nine
    lam_max = 55.0 ** 2 * W2
    eigsh, calls = _drop_nearest(sm._eigsh, also_deflated=False)
    monkeypatch.setattr(sm, "_eigsh", eigsh)
    w, Phi, counts = sm._sliced_lanczos(S.K, S.M, lam_max, chunk=60)
    ref = lam[lam <= lam_max]
    assert w.size == ref.size                       # nothing missing: recovered
    assert np.allclose(w, ref, rtol=1e-8)
    assert np.allclose(Phi.T @ (S.M @ Phi), np.eye(w.size), atol=1e-8)
    assert len(counts) >= 2 and counts[-1][0] > lam_max
    for c, n_c in counts:
        assert n_c == int(np.count_nonzero(lam < c))
    # one deflated search per slice (each plain slice dropped a mode)
    assert calls.count(False) >= len(counts) and calls.count(True) >= len(counts)


def test_starved_lanczos_that_cannot_recover_raises_naming_the_slice(nine, monkeypatch):
    S, lam = nine
    eigsh, _ = _drop_nearest(sm._eigsh, also_deflated=True)
    monkeypatch.setattr(sm, "_eigsh", eigsh)
    with pytest.raises(SolverError) as exc:
        sm._sliced_lanczos(S.K, S.M, 55.0 ** 2 * W2, chunk=60)
    msg = str(exc.value)
    assert "slice 0–" in msg and " Hz" in msg
    expected = int(msg.split("inertia count gives ")[1].split()[0])
    found = int(msg.split("sliced Lanczos found ")[1].split()[0])
    assert found == expected - 1
