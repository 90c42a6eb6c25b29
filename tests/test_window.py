"""The active window (modaltsb.solvers.window): the structure integrated only near the
train, checked against the whole structure."""

from functools import partial

import numpy as np
import pytest

import modaltsb.solvers.deterministic as det
import modaltsb.solvers.window as window
from modaltsb.case import load_case
from modaltsb.errors import ModelError
from modaltsb.reduction.synthesis import build_structure
from modaltsb.solvers.mirror import structure_mirror
from modaltsb.solvers.pem import pseudo_moments
from modaltsb.solvers.random_common import random_setup

from cases import ONE_SPAN

#: One 10 m span, unreduced, with an 80 m approach before it and 100 m after: the trailer
#: starts 1 m before the bridge and ends 99 m past its start, so the approach behind it
#: comes to rest while the bridge rings.
CASE = {**ONE_SPAN, "reduction.method": "none", "approach.length_before": 80.0,
        "approach.length_after": 100.0, "analysis.duration": 1.8, "analysis.window_m": 0.0}
#: The same by PEM on 12 wavenumbers of each component.
PEM = {**CASE, "analysis.method": "pem", "irregularity.n_wavenumbers": 12,
       "irregularity.grid": "log_wavelength", "analysis.workers": 1}
#: The window's reach behind and ahead of the train [m] (the default).
REACH = 40.0


def _ranges(monkeypatch) -> list:
    """Record every active range (lo, hi, n) the runs form."""
    seen = []
    real = window.ActiveWindow._set

    def spy(self, lo, hi):
        seen.append((lo, hi, len(self.x)))
        return real(self, lo, hi)

    monkeypatch.setattr(window.ActiveWindow, "_set", spy)
    return seen


def _assert_near(got, want, bounds) -> None:
    """Each sum ``kind`` of every response in ``got`` within ``bound`` of its max in
    ``want``; the lateral girder and car-body means, 0 by symmetry (round-off in both
    runs), are left out."""
    zero = ("girder_disp_y", "girder_acc_y", "carbody_acc_y")
    for kind, bound in bounds:
        for name, ref in getattr(want, kind).items():
            if kind == "mean" and name in zero:
                continue
            diff = np.abs(getattr(got, kind)[name] - ref).max()
            assert diff <= bound * np.abs(ref).max(), (kind, name)


def test_structure_positions_and_the_sorted_half_bases():
    """Every coordinate of an unreduced structure has a position on the line; the mirror
    halves list their coordinates in ascending position, and a half coordinate's position
    is that of the DOFs it combines."""
    S = build_structure(load_case(overrides=CASE))
    x = S.coordinate_x()
    assert np.all(np.isfinite(x))
    end = CASE["bridge.span_length"] + CASE["approach.length_after"]
    assert x.min() == -CASE["approach.length_before"] and x.max() == end
    rs = det.setup(load_case(overrides=CASE))
    m = rs.model.mirror
    Ms = structure_mirror(S)
    for p in (1, -1):
        P, xp = m.bases[p], m.positions[p]
        assert np.all(np.diff(xp) >= 0)
        A = abs(P).tocsc()
        for j in range(0, P.shape[1], 97):
            dofs = A.indices[A.indptr[j]:A.indptr[j + 1]]
            assert np.all(x[dofs] == xp[j])
        # still an orthonormal basis of the same half
        assert abs(P.T @ P - np.eye(P.shape[1])).max() < 1e-14
        assert abs(Ms.matrix() @ P - p * P).max() < 1e-14


#: The responses compared.
NAMES = ("girder_disp_z", "girder_acc_z", "rail_disp_z", "slab_disp_z", "wheel_force_z",
         "wheel_force_y", "carbody_acc_z", "derailment_coefficient", "offload_factor")


def _errors(ds, ref) -> dict:
    """max |ds − ref| / max |ref| of every compared response."""
    return {n: float(np.abs(ds[n].values - ref[n].values).max()
                     / np.abs(ref[n].values).max()) for n in NAMES}


def test_the_windowed_deterministic_run_equals_the_whole_structure(monkeypatch):
    """The train's weight, one span between long approaches: every standard response with
    the window equals the run on the whole structure to 2e-5 of its max (measured: at
    most 1.05e-5, wheel_force_y at t = 2 ms: the start's lateral ringing spreads along the
    rails while the window forms during the settle before t = 0; 4.9e-6 without the
    settle), while the window held a part of the structure only.
    The error falls with the reach, the decay of the track's response ahead of and behind
    the train: 20 m gives 5.6 times more (5.85e-5 measured, offload_factor), 60 m fifty
    times less (2.04e-7, wheel_force_y)."""
    seen = _ranges(monkeypatch)
    whole = det.run_deterministic(load_case(overrides=CASE))
    assert not seen                                     # the reference: no window
    err = _errors(det.run_deterministic(load_case(overrides={**CASE,
                                                             "analysis.window_m": REACH})),
                  whole)
    assert len(seen) >= 2 and all(hi - lo < n for lo, hi, n in seen)
    assert 0 < max(err.values()) <= 2e-5, err
    short = _errors(det.run_deterministic(load_case(overrides={**CASE,
                                                               "analysis.window_m": 20.0})),
                    whole)
    assert max(short.values()) >= 3 * max(err.values()), (short, err)
    longer = _errors(det.run_deterministic(load_case(overrides={**CASE,
                                                                "analysis.window_m": 60.0})),
                     whole)
    assert max(longer.values()) <= max(err.values()) / 10, (longer, err)


def test_the_track_behind_the_train_leaves_once_at_rest(monkeypatch):
    """With a rest tolerance of 1e-4 the approach behind this trailer leaves the window
    while the run goes on (with the default 1e-6 it still rings above it when the run
    ends): the back edge moves on, and the responses stay within 2e-5 of the whole
    structure's (measured: at most 1.05e-5, as in the test above)."""
    monkeypatch.setattr(det, "WindowSpec", partial(window.WindowSpec, tol=1e-4))
    seen = _ranges(monkeypatch)
    whole = det.run_deterministic(load_case(overrides=CASE))
    assert not seen
    err = _errors(det.run_deterministic(load_case(overrides={**CASE,
                                                             "analysis.window_m": REACH})),
                  whole)
    assert seen[-1][0] > seen[0][0]
    assert 0 < max(err.values()) <= 2e-5, err


def test_the_windowed_pem_equals_the_whole_structure(monkeypatch):
    """PEM, four components, the default reach: σ², its rate and the mean of every
    standard response with the window equal the whole structure's, each to its bound of
    its max (measured: σ² 8.9e-6, girder_acc_y; σ̇² 8.3e-5, girder_acc_y; mean 1.05e-5,
    wheel_force_y, as in the deterministic test).  The lateral girder and car-body means
    are 0 by symmetry (round-off in both runs) and are left out."""
    seen = _ranges(monkeypatch)
    whole = pseudo_moments(random_setup(load_case(overrides=PEM)))
    assert not seen
    windowed = pseudo_moments(random_setup(load_case(overrides={**PEM,
                                                                "analysis.window_m": REACH})))
    assert seen and all(hi - lo < n for lo, hi, n in seen)
    _assert_near(windowed, whole, (("var", 2e-5), ("var_dot", 2e-4), ("mean", 2e-5)))
    assert any(np.abs(windowed.var[n] - v).max() > 0 for n, v in whole.var.items())


def test_the_windowed_monte_carlo_equals_the_whole_structure(monkeypatch):
    """Monte Carlo, four components, 8 samples split onto the halves, the default reach:
    Σ f, Σ f², each sample's max |y| and the mean of every standard response with the
    window equal the whole structure's, each to its bound of its max (measured: Σ f²
    3.6e-5, Σ f 2.4e-5 and max |y| 2.4e-5, all girder_acc_y; mean 1.05e-5,
    wheel_force_y, as in the deterministic test).  The lateral girder and car-body means
    are 0 by symmetry and are left out."""
    from modaltsb.solvers.montecarlo import sample_moments

    mc = {**PEM, "analysis.method": "monte_carlo", "analysis.n_samples": 8}
    seen = _ranges(monkeypatch)
    whole = sample_moments(random_setup(load_case(overrides=mc)), 8)
    assert not seen
    windowed = sample_moments(random_setup(load_case(overrides={**mc,
                                                                "analysis.window_m": REACH})), 8)
    assert seen and all(hi - lo < n for lo, hi, n in seen)
    _assert_near(windowed, whole, (("s1", 1e-4), ("s2", 1e-4), ("sample_max", 1e-4),
                                   ("mean", 2e-5)))
    assert any(np.abs(windowed.s2[n] - v).max() > 0 for n, v in whole.s2.items())


def test_a_moving_coordinate_behind_the_train_stays_in_the_window():
    """The back edge stops at the first coordinate behind the train that still moves (the
    start of its position), and a row outside the window is refused by name."""
    rs = det.setup(load_case(overrides={**CASE, "analysis.window_m": REACH}))
    half = rs.model.mirror.half(rs.model, 1)
    w = window.ActiveWindow.of(half, 1.0, 1e-3, 1e-6)
    assert w is not None
    x = half.x_s
    w.start(np.array([-10.0, 10.0]))
    assert x[w.lo] == -50.0 and x[w.lo - 1] < -50.0     # REACH behind the last wheel
    n = len(x)
    u, v, a = (np.ones((n, 3)) for _ in range(3))
    moving = int(np.searchsorted(x, -40.0))            # first row at x = -40 m
    for s in (u, v, a):
        s[w.lo:] = 0.0
    v[moving + 1, 2] = 1.0                              # a row at -40 m still moves
    v[np.searchsorted(x, 0.0)] = 1e5                    # the state's peak, on the bridge
    lo0 = w.lo
    assert w.update(np.array([30.0, 50.0]), (u, v, a))
    assert w.lo == moving and x[w.lo] == -40.0
    assert not u[lo0:moving].any() and u[:lo0].all()    # the rows that left are zeroed
    assert w.hi - w.lo == w.model.n_s == w.S.n
    rows = half.contact(0.0)
    with pytest.raises(ModelError, match="outside the active window"):
        rows.window(int(np.searchsorted(x, 0.0)), 10)


def test_the_edges_only_move_on_and_a_failed_back_edge_waits_a_step():
    """Over a train moving on, the front edge never moves back and always reaches the
    reach ahead; a back edge that stopped on a moving coordinate is not tested again until
    the last wheel is a step further on, and then leaves the rows at rest."""
    rs = det.setup(load_case(overrides={**CASE, "analysis.window_m": REACH}))
    half = rs.model.mirror.half(rs.model, 1)
    w = window.ActiveWindow.of(half, 1.0, 1e-3, 1e-6)
    x = half.x_s
    w.start(np.array([-10.0, 10.0]))
    n = len(x)
    u, v, a = (np.zeros((n, 2)) for _ in range(3))
    v[np.searchsorted(x, 0.0)] = 1.0                    # the state's peak, on the bridge
    still = int(np.searchsorted(x, -40.0))
    v[still] = 1.0                                      # a row at -40 m still moves
    his = [w.hi]
    for front in (12.0, 20.0, 31.0, 37.0):
        w.update(np.array([front - 20.0, front]), (u, v, a))
        his.append(w.hi)
        assert x[w.hi - 1] >= max(front, 10.0) + REACH
    assert his == sorted(his)
    assert w.lo == still                                # stopped on the moving row
    retry = w._retry
    v[still] = 0.0                                      # now at rest, but the train has
    assert not w.update(np.array([retry - 0.5, retry + 9.5]), (u, v, a))    # not moved on
    assert w.lo == still
    assert w.update(np.array([retry, retry + 10.0]), (u, v, a))
    assert w.lo > still and not u[still:w.lo].any()


@pytest.mark.parametrize("reach", [20.0, REACH])
def test_the_compliance_at_the_wheels_is_the_whole_half_s(reach):
    """The compliance D = R S⁻¹ Rᵀ of the rail DOFs under the wheels, formed with a
    window's factor (the cache keeps such entries across windows), equals the one formed
    with the whole half's factor to 1e-13 of its max (measured: 4.5e-18 at 20 and 40 m)."""
    from modaltsb.solvers.compliance import Compliance
    from modaltsb.solvers.factor import factorize
    rs = det.setup(load_case(overrides={**CASE, "analysis.window_m": reach}))
    half = rs.model.mirror.half(rs.model, 1)
    dt = 5e-4
    c = (1.0, 0.5 * dt, 0.25 * dt * dt)                 # Newmark's S at Δt = 0.5 ms
    w = window.ActiveWindow.of(half, *c)
    w.start(np.array([-30.0, -10.0]))
    assert w.hi - w.lo < half.n_s
    whole = factorize(c[0] * half.M_s + c[1] * half.C_s + c[2] * half.K_s)
    n_in = len(half.x0)
    keys = half.reader.keys_between(np.full(n_in, -30.0), np.full(n_in, -10.0))
    got, want = (Compliance(lu, half.reader, half.n_s) for lu in (w.solver, whole))
    got._add(keys)
    want._add(keys)
    n = want.n
    assert n == got.n > 0
    D = want._D[:n, :n]
    assert np.abs(got._D[:n, :n] - D).max() <= 1e-13 * np.abs(D).max()
