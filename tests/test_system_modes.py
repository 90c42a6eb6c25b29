"""Second reduction to system modes: exact with every mode kept, convergent when truncated."""

import math

import numpy as np

import modaltsb
from modaltsb.reduction.synthesis import build_structure
from modaltsb.reduction.system_modes import system_modes

from cases import ONE_SPAN

TINY = {**ONE_SPAN, "analysis.duration": 0.08, "reduction.cutoff_hz": 200.0}
NAMES = ("girder_disp_z", "rail_disp_z", "wheel_force_z", "wheel_force_y", "carbody_acc_z")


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


def test_sliced_lanczos_finds_every_mode_of_the_dense_solution():
    """The sparse slices (several shifts) return the same spectrum and subspace as the
    dense eigensolution, M-orthonormal, with nothing missed or doubled at the seams."""
    S = build_structure(modaltsb.load_case(overrides={**TINY, "bridge.n_spans": 2,
                                                      "reduction.method": "none"}))
    dense = system_modes(S, 400.0, dense_limit=10**9)
    sparse = system_modes(S, 400.0, dense_limit=0)
    assert dense.n_modes > 300                      # more than one slice of 300
    assert sparse.n_modes == dense.n_modes
    assert np.allclose(sparse.omega2, dense.omega2, rtol=1e-8)
    Phi = sparse.Phi
    assert np.allclose(Phi.T @ (S.M @ Phi), np.eye(sparse.n_modes), atol=1e-8)
    # same subspace: the dense modes are reproduced by projection onto the sparse ones
    P = dense.Phi - Phi @ (Phi.T @ (S.M @ dense.Phi))
    assert np.linalg.norm(P) <= 1e-6 * np.linalg.norm(dense.Phi)
