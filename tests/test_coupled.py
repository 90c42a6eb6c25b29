"""End-to-end tests of the coupled train–structure solver (MODEL.md §7, §11).

Every reference is computed here, independently of the package: Frýba's series for a
moving force, the static influence line for a slow train, a modal sprung-mass model
integrated by ``solve_ivp``, single-column runs for the batched columns, the unreduced
model for the reduction, Newmark for generalized-α.  Tolerances are justified where they
are set (time-step error, mesh error, modal truncation).
"""

from __future__ import annotations

import functools
import math
import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

import modaltsb
from modaltsb.conventions import GRAVITY
from modaltsb.solvers.coupled import Excitation, integrate
from modaltsb.solvers.deterministic import setup, standard_outputs
from modaltsb.solvers.newmark import Scheme

# ------------------------------------------------------------------ a bare simply supported beam
# track.kind = "none" puts the wheels on the girder deck, bridge.supports = "rigid" gives fork
# supports: one span is then Frýba's simply supported Euler–Bernoulli beam.  With
# girder_elements = 16 the midspan is a node, and Hermite elements give exact nodal
# displacements for point loads, so the quasi-static part of every response is exact.
BEAM = {
    "track.kind": "none",
    "bridge.supports": "rigid",
    "bridge.n_spans": 1,
    "bridge.girder_elements": 16,
    "approach.length_before": 0.0,
    "approach.length_after": 0.0,
    "analysis.run_in": 0.0,
    "reduction.method": "none",
}


def _beam(case):
    """(L, EI, m, f_1) of the girder of ``case``, the first bending frequency by closed form."""
    b = case.bridge
    L, EI, m = b.span_length, b.girder_E * b.girder_I_vertical, b.girder_mass
    return L, EI, m, math.pi / (2 * L * L) * math.sqrt(EI / m)


def _one_axle(P):
    return {"train.cars": ["load"], "vehicles.load.kind": "axle_loads",
            "vehicles.load.positions": [0.0], "vehicles.load.loads": [P]}


# ------------------------------------------------------------------ 1. Frýba


def fryba_midspan(t, L, EI, m, v, P, n_terms=99):
    """Frýba's moving constant force on a simply supported beam, deflection (down +) at x.

    w(x, t) = w0 Σ_j [sin(jωt) − (α/j) sin(ω_j t)] sin(jπx/L) / (j² (j² − α²)) while the
    force is on the beam (t ≤ L/v), ω = πv/L, ω_j = j²π²√(EI/m)/L², α = v/(2 f_1 L),
    w0 = 2PL³/(π⁴EI); afterwards each mode continues as a free undamped vibration from its
    displacement and velocity at t = L/v.  Evaluated at midspan.
    """
    t = np.asarray(t, dtype=float)[None, :]
    j = np.arange(1, n_terms + 1, dtype=float)[:, None]
    om = math.pi * v / L
    om_j = j**2 * math.pi**2 * math.sqrt(EI / m) / L**2
    alpha = v / (2 * (om_j[0, 0] / (2 * math.pi)) * L)
    w0 = 2 * P * L**3 / (math.pi**4 * EI)
    A = w0 / (j**2 * (j**2 - alpha**2))

    def q(s):
        return A * (np.sin(j * om * s) - alpha / j * np.sin(om_j * s))

    def q_dot(s):
        return A * (j * om * np.cos(j * om * s) - alpha / j * om_j * np.cos(om_j * s))

    t_e = L / v
    q_e, qd_e = q(np.array([[t_e]])), q_dot(np.array([[t_e]]))
    tau = t - t_e
    free = q_e * np.cos(om_j * tau) + qd_e / om_j * np.sin(om_j * tau)
    modal = np.where(t <= t_e, q(t), free)
    return (modal * np.sin(j * math.pi / 2)).sum(axis=0)


@functools.lru_cache(maxsize=None)
def _fryba_error(alpha: float, dt: float) -> float:
    """max |w − w_Frýba| / max |w_Frýba| over the passage and 3 free periods."""
    P = 1.0e5
    case = modaltsb.load_case(overrides={**BEAM, **_one_axle(P), "bridge.damping_ratio": 0.0})
    L, EI, m, f1 = _beam(case)
    v = alpha * 2 * f1 * L
    case = case.replace({"analysis.speed_kmh": 3.6 * v, "analysis.dt": dt,
                         "analysis.run_out": 3.0 / f1 * v})
    ds = modaltsb.run(case)
    t = ds.time.values
    assert t[-1] >= L / v + 2.9 / f1          # the free vibration is in the record
    w = -ds.girder_disp_z.sel(span=1).values  # z up: sagging negative; Frýba: down positive
    ref = fryba_midspan(t, L, EI, m, v, P)
    return float(np.abs(w - ref).max() / np.abs(ref).max())


@pytest.mark.parametrize("alpha", [0.1, 0.3, 0.6])
def test_moving_force_on_simply_supported_beam_matches_fryba(alpha):
    # dt = 5e-4 s is 350 steps per fundamental period.  Average acceleration has no
    # amplitude error and a phase error ω_j t (ω_j Δt)²/12 on each mode's free vibration;
    # summed over the modes with their free amplitudes (α/j)/(j²(j² − α²)) w0 this bounds
    # the error by ≈ 0.6e-3 (α = 0.1), 1.1e-3 (0.3), 1.5e-3 (0.6) of the peak, dominated by
    # mode 3 (51 Hz, ω_3Δt = 0.16).  The mesh (16 elements) changes f_3 by < 1e-5 and the
    # quasi-static part is exact at the midspan node.  Measured: 6.3e-4, 9.0e-4, 7.2e-4.
    assert _fryba_error(alpha, 5e-4) < 2e-3


def test_fryba_error_is_second_order_time_step_error():
    # What is left is time-step error: halving dt divides it by ≈ 4 (average acceleration
    # is second order; ratio 3.55 measured at α = 0.3), not by 1 (a modelling error).
    coarse, fine = _fryba_error(0.3, 1e-3), _fryba_error(0.3, 5e-4)
    assert coarse / fine > 3.0


# ------------------------------------------------------------------ 2. slow train


def test_slow_train_follows_static_influence_line():
    positions = [0.0, -3.0, -14.0, -17.0]
    loads = [1.7e5, 1.9e5, 2.1e5, 1.5e5]          # unequal: the sum must weight each axle
    kmh = 1.0
    case = modaltsb.load_case(overrides={
        **BEAM, "train.cars": ["loads"], "vehicles.loads.kind": "axle_loads",
        "vehicles.loads.positions": positions, "vehicles.loads.loads": loads,
        "analysis.speed_kmh": kmh, "analysis.dt": 0.5, "analysis.run_out": 1.0,
        "analysis.resolve_hz": 0.5})             # quasi-static: nothing faster to resolve
    L, EI, m, f1 = _beam(case)
    v = kmh / 3.6
    ds = modaltsb.run(case)
    t = ds.time.values
    assert t[-1] * v > L - positions[-1]        # every axle has crossed

    def influence(a):
        """Midspan deflection (down +) of the simply supported beam for a unit load at a."""
        b = np.where(a <= L / 2, a, L - a)
        return np.where((a >= 0) & (a <= L), b * (3 * L**2 - 4 * b**2) / (48 * EI), 0.0)

    ref = sum(P * influence(v * t + a) for P, a in zip(loads, positions))
    w = -ds.girder_disp_z.sel(span=1).values
    # Dynamic part: each load entering or leaving the span leaves a free vibration of
    # amplitude ≈ α/(1 − α²) × its static midspan deflection × 96/π⁴ (Frýba's first free
    # term), α = v/(2 f_1 L); with all 2 × 4 such vibrations added without decay the error
    # is below 2 (96/π⁴) α ΣP δ(L/2) / (1 − α²).  α = 7.5e-4 here: bound 2.0e-3 of the
    # peak (measured 3e-4; the girder damping and the dynamic amplification ≈ α² are
    # smaller).  Nodal values are exact for the Hermite mesh (midspan is a node).
    alpha = v / (2 * f1 * L)
    bound = 2 * (96 / math.pi**4) * alpha / (1 - alpha**2) * sum(loads) * influence(
        np.array(L / 2)) / ref.max()
    assert np.abs(w - ref).max() / ref.max() < bound
    # the maximum is the influence-line maximum over the axle positions
    a_grid = np.linspace(0.0, L - positions[-1], 20001)
    ref_max = max(sum(P * influence(x + a) for P, a in zip(loads, positions)) for x in a_grid)
    assert w.max() == pytest.approx(ref_max, rel=bound)


# ------------------------------------------------------------------ 3. sprung mass


def sprung_mass_modal(t_eval, L, EI, m, v, m_s, k_s, c_s, m_u, n_modes=10):
    """Independent modal solution: quarter car on a simply supported beam (z up).

    Beam w(x, t) = Σ q_j sin(jπx/L), modal mass mL/2, ω_j² = (jπ/L)⁴ EI/m; contact at
    x = vt.  Rail input r = w(vt, t), ṙ = Σ q̇_j φ_j + v q_j φ_j',
    r̈ = Σ q̈_j φ_j + 2v q̇_j φ_j' + v² q_j φ_j''.  Sprung mass:
    m_s z̈ = −m_s g + F_s, F_s = −k_s (z − r) − c_s (ż − ṙ); contact force (compression +)
    P = m_u (g + r̈) + F_s; beam: (mL/2)(q̈_j + ω_j² q_j) = −P φ_j(vt).  The unsprung inertia
    m_u φ φᵀ q̈ goes to the mass matrix.  Starts from static equilibrium on the support
    (z = −m_s g/k_s, beam at rest).  Returns midspan deflection, z̈ and P at t_eval.
    """
    J = n_modes
    k = np.arange(1, J + 1) * math.pi / L
    om2 = k**4 * EI / m
    Mm = m * L / 2

    def phi(x):
        on = float(0.0 <= x <= L)
        return on * np.sin(k * x), on * k * np.cos(k * x), -on * k**2 * np.sin(k * x)

    def accelerations(t, y):
        q, z, qd, zd = y[:J], y[J], y[J + 1:2 * J + 1], y[2 * J + 1]
        p0, p1, p2 = phi(v * t)
        r, rd = p0 @ q, p0 @ qd + v * (p1 @ q)
        conv = 2 * v * (p1 @ qd) + v * v * (p2 @ q)
        Fs = -k_s * (z - r) - c_s * (zd - rd)
        zdd = -GRAVITY + Fs / m_s
        A = Mm * np.eye(J) + m_u * np.outer(p0, p0)
        qdd = np.linalg.solve(A, -Mm * om2 * q - p0 * (m_u * GRAVITY + m_u * conv + Fs))
        P = m_u * (GRAVITY + p0 @ qdd + conv) + Fs
        return qd, zd, qdd, zdd, P

    def rhs(t, y):
        qd, zd, qdd, zdd, _ = accelerations(t, y)
        return np.concatenate([qd, [zd], qdd, [zdd]])

    y0 = np.zeros(2 * J + 2)
    y0[J] = -m_s * GRAVITY / k_s
    sol = solve_ivp(rhs, (0.0, t_eval[-1]), y0, method="DOP853", rtol=1e-10, atol=1e-13,
                    t_eval=t_eval)
    assert sol.success
    w_mid = np.sin(np.arange(1, J + 1) * math.pi / 2) @ sol.y[:J]
    extra = [accelerations(t, sol.y[:, i]) for i, t in enumerate(t_eval)]
    return w_mid, np.array([e[3] for e in extra]), np.array([e[4] for e in extra])


@pytest.mark.parametrize("m_u", [0.0, 6000.0])
def test_sprung_mass_on_beam_matches_independent_modal_solution(m_u):
    m_s, f_v, c_s = 5.0e4, 4.0, 2.0e5        # a heavy quarter car (5 % of the span's mass)
    k_s = m_s * (2 * math.pi * f_v) ** 2
    kmh, dt = 360.0, 4e-4
    case = modaltsb.load_case(overrides={
        **BEAM, "bridge.damping_ratio": 0.0, "train.cars": ["qc"],
        "vehicles.qc.kind": "sprung_mass", "vehicles.qc.m_s": m_s, "vehicles.qc.k_s": k_s,
        "vehicles.qc.c_s": c_s, "vehicles.qc.m_u": m_u, "analysis.speed_kmh": kmh,
        "analysis.dt": dt})
    L, EI, m, _ = _beam(case)
    v = kmh / 3.6
    # while the axle is on the span (leaving it onto rigid ground is a kink in r(t))
    case = case.replace({"analysis.duration": L / v})
    ds = modaltsb.run(case)
    t = ds.time.values
    w_ref, acc_ref, P_ref = sprung_mass_modal(t, L, EI, m, v, m_s, k_s, c_s, m_u)
    w = ds.girder_disp_z.sel(span=1).values
    acc = ds.carbody_acc_z.sel(car=1).values
    P = ds.wheel_force_z.sel(wheelset=1).sum("side").values
    assert ds.static_wheel_load.sum().item() == pytest.approx((m_s + m_u) * GRAVITY, rel=1e-12)
    # Differences are time-step error: at dt = 4e-4, 2e-4, 1e-4 the deflection error was
    # 2.6e-4, 8.4e-5, 3.0e-5 and the z̈ error 1.5e-3, 8.5e-4, 2.3e-4 of the peak (order ≈ 2;
    # the beam modes seen at the moving contact dominate z̈).  The modal truncation at 10
    # modes adds ≈ 1e-4 (static tail Σ_{j>10} 1/j⁴ of the deflection); the 16-element mesh
    # < 1e-5.  Tolerances: 1e-3 for the deflection, 5e-3 for z̈.
    assert np.abs(w - w_ref).max() / np.abs(w_ref).max() < 1e-3
    assert np.abs(acc - acc_ref).max() / np.abs(acc_ref).max() < 5e-3
    dP = P - (m_s + m_u) * GRAVITY
    dP_ref = P_ref - (m_s + m_u) * GRAVITY
    if m_u == 0.0:
        # P = F_s: as smooth as z̈, same tolerance
        assert np.abs(dP - dP_ref).max() / np.abs(dP_ref).max() < 5e-3
    else:
        # With m_u the force carries m_u r̈, and r̈ at a moving point converges slowly in
        # both models (the reference changes by 500 N from 12 to 24 modes; the FE result
        # by as much from 16 to 32 elements or from dt to dt/2): pointwise they differ by
        # ≈ 5 % of the dynamic range in high-frequency content.  The impulse ∫(P − P̄) dt
        # filters it (measured 5.5e-4 of its peak); tolerance 2e-3.
        imp, imp_ref = (np.concatenate([[0.0], np.cumsum((d[1:] + d[:-1]) / 2 * np.diff(t))])
                        for d in (dP, dP_ref))
        assert np.abs(imp - imp_ref).max() / np.abs(imp_ref).max() < 2e-3
    # the interaction is real: the sprung mass is excited (not a static load)
    assert np.abs(acc_ref).max() > 0.1


# ------------------------------------------------------------------ 4. many columns


SHORT_SLAB = {
    "bridge.n_spans": 1, "bridge.span_length": 10.0, "bridge.girder_elements": 4,
    "approach.length_before": 40.0, "approach.length_after": 10.0,
    "approach.segment_length": 10.0, "track.fastener_spacing": 1.25,
    "train.cars": ["trailer"], "analysis.run_in": 1.0,
    "reduction.method": "craig_bampton",      # reduced against unreduced below
}
_FIELDS = ("u_s", "v_s", "a_s", "u_v", "v_v", "a_v", "r", "r_dot", "r_ddot", "F_r")


@functools.lru_cache(maxsize=None)
def _short_slab_setup():
    case = modaltsb.load_case(overrides={
        **SHORT_SLAB, "analysis.speed_kmh": 250.0, "analysis.dt": 1e-3,
        "analysis.duration": 0.15, "reduction.cutoff_hz": 100.0})
    return setup(case)


def _columns(rs, excitation):
    """Integrate and keep every StepRecord field, shape (time, n, n_col).

    The standard outputs are fixed linear maps of these fields (``standard_outputs``), so
    equal fields give equal outputs.
    """
    out = {f: [] for f in _FIELDS}

    def record(rec):
        for f in _FIELDS:
            out[f].append(np.array(getattr(rec, f)))

    integrate(rs.model, excitation, rs.dt, rs.n_steps, rs.scheme, record)
    return {f: np.array(v) for f, v in out.items()}


def _sine_profiles(is_z, amp_z, lam_z, amp_y, lam_y):
    """r(x) per column: amp_z sin(2πx/λ_z) on the Z inputs, amp_y cos(2πx/λ_y) on Y."""
    kz, ky = 2 * np.pi / lam_z, 2 * np.pi / lam_y

    def irregularity(x):
        X = x[:, None]
        z = amp_z * np.sin(kz * X), amp_z * kz * np.cos(kz * X), -amp_z * kz**2 * np.sin(kz * X)
        y = amp_y * np.cos(ky * X), -amp_y * ky * np.sin(ky * X), -amp_y * ky**2 * np.cos(ky * X)
        return tuple(np.where(is_z[:, None], a, b) for a, b in zip(z, y))

    return irregularity


def _rel(a, b):
    nb = np.linalg.norm(b)
    return np.linalg.norm(a - b) / nb if nb else np.linalg.norm(a)


def test_64_columns_equal_single_column_runs():
    rs = _short_slab_setup()
    assert rs.structure.n_dofs > rs.model.n_r > 0
    rng = np.random.default_rng(20261214)
    n = 64
    gamma = np.linspace(0.0, 2.0, n)
    amp_z, lam_z = rng.uniform(-1e-3, 1e-3, n), rng.uniform(2.0, 20.0, n)
    amp_y, lam_y = rng.uniform(-1e-3, 1e-3, n), rng.uniform(3.0, 30.0, n)
    is_z = rs.input_dir == "Z"
    assert is_z.any() and (~is_z).any()
    together = _columns(rs, Excitation(gamma, _sine_profiles(is_z, amp_z, lam_z, amp_y, lam_y)))
    for k in (0, 23, 63):   # γ = 0 (irregularity only), an interior one, γ = 2
        sl = slice(k, k + 1)
        alone = _columns(rs, Excitation(gamma[sl], _sine_profiles(
            is_z, amp_z[sl], lam_z[sl], amp_y[sl], lam_y[sl])))
        for f, value in alone.items():
            # same operations on each column; only the BLAS blocking differs (round-off)
            assert _rel(together[f][..., k], value[..., 0]) <= 1e-12, (k, f)


def test_complex_columns_equal_real_and_imaginary_parts():
    rs = _short_slab_setup()
    is_z = rs.input_dir == "Z"
    Om = np.array([2 * np.pi / 4.0, 2 * np.pi / 9.0])     # PEM-style exp(iΩx) on the Z inputs
    amp = np.array([1e-3, 0.4e-3])

    def pem(x):
        e = np.where(is_z[:, None], amp * np.exp(1j * Om * x[:, None]), 0.0)
        return e, 1j * Om * e, -(Om**2) * e

    def parts(x):
        r, r1, r2 = pem(x)
        return tuple(np.hstack([a.real, a.imag]) for a in (r, r1, r2))

    cplx = _columns(rs, Excitation(np.zeros(2), pem))
    real = _columns(rs, Excitation(np.zeros(4), parts))
    assert np.iscomplexobj(cplx["u_s"])
    assert np.abs(cplx["u_s"].imag).max() > 0
    for f, value in cplx.items():
        for k in range(2):
            assert _rel(value[..., k].real, real[f][..., k]) <= 1e-12, (f, k, "real")
            assert _rel(value[..., k].imag, real[f][..., 2 + k]) <= 1e-12, (f, k, "imag")


# ------------------------------------------------------------------ 5. reduced vs unreduced


CUTOFFS = (50.0, 200.0, 400.0, 800.0)


@pytest.fixture(scope="module")
def reduction_ladder(tmp_path_factory):
    """Standard responses of the unreduced model and of CB models along a cut-off ladder.

    One 10 m span between slab-track approaches, one trailer car at 300 km/h, a smooth
    vertical, alignment, cross-level and gauge profile.  Coarse fasteners (1.25 m) keep the
    model small and put the rail's pinned–pinned modes (≈ 330 Hz) inside the ladder.
    """
    x = np.arange(-40.0, 41.0, 0.25)
    profile = np.column_stack([
        x,
        0.5e-3 * np.sin(2 * np.pi * x / 7.0) + 0.15e-3 * np.sin(2 * np.pi * x / 2.9 + 0.4),
        1.0e-3 * np.sin(2 * np.pi * x / 11.0 + 0.3) + 0.3e-3 * np.sin(2 * np.pi * x / 4.3),
        0.3e-3 * np.sin(2 * np.pi * x / 5.3),
        0.2e-3 * np.sin(2 * np.pi * x / 6.1)])
    path = tmp_path_factory.mktemp("profile") / "profile.csv"
    np.savetxt(path, profile, delimiter=",", header="x,vertical,alignment,cross_level,gauge",
               comments="")
    base = {**SHORT_SLAB, "analysis.speed_kmh": 300.0, "analysis.dt": 1e-3,
            "analysis.duration": 0.13,        # the leading bogie crosses the midspan
            "irregularity.profile": str(path), "irregularity.taper_length": 3.0}

    def run(**kw):
        return modaltsb.run(modaltsb.load_case(overrides={**base, **kw}))

    full = run(**{"reduction.method": "none"})
    reduced = {c: run(**{"reduction.cutoff_hz": c, "reduction.enrichment": "rail_static"})
               for c in CUTOFFS}
    with warnings.catch_warnings():
        # the unenriched 50 Hz model loses contact (its wheel forces are 250 % off)
        warnings.simplefilter("ignore", UserWarning)
        bare = run(**{"reduction.cutoff_hz": CUTOFFS[0], "reduction.enrichment": "none"})
    names = [n for n in full.data_vars if "time" in full[n].dims]

    def err(ds):
        return {n: float(np.abs(ds[n] - full[n]).max() / (full[n].max() - full[n].min()))
                for n in names}

    return {"names": names, "full": full, "err": {c: err(ds) for c, ds in reduced.items()},
            "bare": err(bare)}


@pytest.mark.slow
def test_reduced_model_converges_to_unreduced_for_every_response(reduction_ladder):
    names, E = reduction_ladder["names"], reduction_ladder["err"]
    full = reduction_ladder["full"]
    for n in ("girder_disp_z", "girder_acc_y", "rail_disp_z", "rail_disp_y", "slab_disp_z",
              "wheel_force_z", "wheel_force_y", "carbody_acc_z", "carbody_acc_y",
              "wheel_rail_offset_y", "derailment_coefficient", "offload_factor"):
        assert n in names
        assert float(full[n].max() - full[n].min()) > 0, n   # non-trivial (lateral too)
    # Tolerance at 800 Hz: the truncated fixed-interface modes lie above 800 Hz, > 10× the
    # fastener-passing frequency v/s_f = 67 Hz and the profile's v/λ_min ≤ 29 Hz, so they
    # respond quasi-statically; that static part is carried by the rail enrichment at the
    # nodes, and the local rail bending between fasteners by the kept pinned–pinned modes
    # (≈ 330 Hz).  Expected error ~ (f_exc/f_cut)² × (share of the truncated modes) ≲ 1e-3;
    # measured max 1.6e-4 (slab_disp_z, girder_acc_z).
    for n in names:
        assert E[CUTOFFS[-1]][n] < 1e-3, (n, E[CUTOFFS[-1]][n])
    # The worst response improves at every step of the ladder …
    worst = [max(E[c].values()) for c in CUTOFFS]
    assert all(a > b for a, b in zip(worst, worst[1:])), worst
    # … and every response is best with the most modes.  (Single responses need not fall
    # monotonically: CB bounds eigenvalues, not responses; slab_disp_z rises at 200 Hz.)
    for n in names:
        assert all(E[CUTOFFS[-1]][n] < E[c][n] for c in CUTOFFS[:-1]), n
    # wheel–rail forces and rail displacements converge, not only girder and car body
    for n in ("wheel_force_z", "rail_disp_z", "wheel_force_y", "rail_disp_y"):
        seq = [E[c][n] for c in CUTOFFS[1:]]
        assert all(a > b for a, b in zip(seq, seq[1:])), (n, seq)
        assert E[CUTOFFS[-1]][n] < 1e-2 * E[CUTOFFS[0]][n], n


@pytest.mark.slow
def test_rail_enrichment_improves_wheel_force_and_rail_response(reduction_ladder):
    E, bare = reduction_ladder["err"][CUTOFFS[0]], reduction_ladder["bare"]
    # Without the static rail shapes the 50 Hz basis has no rail flexibility under the
    # wheel at all (rail modes start ≈ 130 Hz): its wheel force and rail deflection errors
    # are of the order of the response itself (measured 250 % and 95 %); with them the
    # static bowl is restored at the nodes (28 % and 16 % measured; see the xfail below).
    for n in ("wheel_force_z", "rail_disp_z", "wheel_force_y", "rail_disp_y"):
        assert bare[n] > 3 * E[n], (n, bare[n], E[n])
    assert bare["wheel_force_z"] > 1.0 and bare["rail_disp_z"] > 0.5


def _static_rail_deflection(x_load, **overrides):
    """Vertical rail-head deflection at a static axle load standing at x_load < 0 (approach)."""
    case = modaltsb.load_case(overrides={
        **SHORT_SLAB, **_one_axle(1.0e5), "analysis.run_in": -x_load,
        "analysis.speed_kmh": 1.0, "analysis.dt": 1e-3, "analysis.duration": 1e-3,
        **overrides})
    rs = setup(case)
    recs = []
    integrate(rs.model, Excitation(np.ones(1)), rs.dt, 0, rs.scheme, recs.append)
    return recs[0].r[:, 0]


# Approach segments are 10 m long with fasteners (rail nodes) at (i + ½) 1.25 m from their
# start: x = −4.375 is a rail node, x = −5.0 lies midway between two nodes.


def test_rail_enrichment_exact_static_deflection_at_a_rail_node():
    full = _static_rail_deflection(-4.375, **{"reduction.method": "none"})
    red = _static_rail_deflection(-4.375, **{"reduction.cutoff_hz": 50.0})
    assert full.min() < -1e-4                            # a real bowl (≈ 0.7 mm)
    np.testing.assert_allclose(red, full, rtol=1e-8)     # exact whatever the modes


# A wheel between rail nodes loads the nodal rotations (ry/rz) through the Hermite shape
# functions: the enrichment needs the nodal-moment shapes too (enrichment_directions "ry",
# "rz", default) for the static bowl between fasteners to be exact.  With forces only it was
# −12 % too stiff at 1.25 m spacing (found by this test).
def test_rail_enrichment_exact_static_deflection_between_rail_nodes():
    full = _static_rail_deflection(-5.0, **{"reduction.method": "none"})
    red = _static_rail_deflection(-5.0, **{"reduction.cutoff_hz": 50.0})
    np.testing.assert_allclose(red, full, rtol=1e-6)
    forces_only = _static_rail_deflection(
        -5.0, **{"reduction.cutoff_hz": 50.0, "reduction.enrichment_directions": ["z", "y"]})
    assert np.abs(forces_only - full).max() > 0.05 * np.abs(full).max()


# ------------------------------------------------------------------ 6. generalized-α


@functools.lru_cache(maxsize=None)
def _ga_setup():
    # Quarter car with an unsprung mass on a damped simply supported span: M(t), C(t), K(t)
    # vary through the moving contact (moving mass, convective terms).  The CB basis keeps
    # the fixed-interface modes ≤ 60 Hz (3 vertical bending modes, lateral and torsion), so
    # that dt = 1e-3 s resolves every mode with ≥ 17 steps per period: a resolved run.
    m_s = 5.0e4
    case = modaltsb.load_case(overrides={
        **BEAM, "bridge.girder_elements": 8, "bridge.damping_ratio": 0.02,
        "reduction.method": "craig_bampton", "reduction.cutoff_hz": 60.0,
        "train.cars": ["qc"], "vehicles.qc.kind": "sprung_mass", "vehicles.qc.m_s": m_s,
        "vehicles.qc.k_s": m_s * (2 * math.pi * 4.0) ** 2, "vehicles.qc.c_s": 2.0e5,
        "vehicles.qc.m_u": 6000.0, "analysis.speed_kmh": 360.0, "analysis.dt": 1e-3,
        "analysis.duration": 0.32})
    rs = setup(case)
    freqs = np.concatenate([p.reduced.mode_frequency for p in rs.structure.parts])
    assert freqs.max() * 1e-3 < 1 / 17
    return rs


GA_OUT = ("girder_disp_z", "girder_acc_z", "carbody_acc_z", "wheel_force_z")


@functools.lru_cache(maxsize=None)
def _ga_run(rho_inf, dt):
    """Standard outputs (time, n) of the quarter-car run; rho_inf None = Newmark."""
    rs = _ga_setup()
    scheme = Scheme.newmark() if rho_inf is None else Scheme.generalized_alpha(rho_inf)
    n_steps = int(round(0.32 / dt))
    out = []
    integrate(rs.model, Excitation(np.ones(1)), dt, n_steps, scheme,
              lambda rec: out.append(standard_outputs(rs, rec)))
    return {k: np.array([o[k][..., 0] for o in out]).reshape(n_steps + 1, -1) for k in GA_OUT}


def _norm_diff(a, b, ref):
    return float((np.abs(a - b).max(0) / (ref.max(0) - ref.min(0))).max())


def _richardson(coarse, fine, ref):
    """Newmark's own time-step error at the coarse dt, (4/3) |u_Δt − u_Δt/2| (order 2)."""
    return 4 / 3 * _norm_diff(coarse, fine[::2], ref)


def test_generalized_alpha_rho1_matches_newmark_on_time_varying_run():
    dt = 1e-3
    nm, nm2 = _ga_run(None, dt), _ga_run(None, dt / 2)
    ga, ga2 = _ga_run(1.0, dt), _ga_run(1.0, dt / 2)
    for k in GA_OUT:
        d, d2 = _norm_diff(ga[k], nm[k], nm[k]), _norm_diff(ga2[k], nm2[k], nm2[k])
        e_nm = _richardson(nm[k], nm2[k], nm[k])
        # With ρ∞ = 1 the two schemes differ only in where the time-varying contact is
        # sampled (t_{n+1} against the mean of the balances at t_n and t_{n+1}, contact at
        # t_{n+½}): an O(Δt²) difference (measured 1e-5 … 6e-5 of the range) that must stay
        # below Newmark's own time-step error (1.5e-4 … 1e-2) and fall when dt is halved.
        assert d < e_nm, (k, d, e_nm)
        assert d2 < d / 2, (k, d, d2)


def test_generalized_alpha_rho08_agrees_with_newmark_within_time_step_error():
    dt = 1e-3
    s = Scheme.generalized_alpha(0.8)
    nm, nm2 = _ga_run(None, dt), _ga_run(None, dt / 2)
    ga, ga2 = _ga_run(0.8, dt), _ga_run(0.8, dt / 2)
    # Displacements: both schemes second order, GA's error constant a few % larger
    # (period error 0.86 % against 0.82 % at 20 steps per period): |GA − NM| ≤ NM's error.
    k = "girder_disp_z"
    d, d2 = _norm_diff(ga[k], nm[k], nm[k]), _norm_diff(ga2[k], nm2[k], nm2[k])
    assert d < _richardson(nm[k], nm2[k], nm[k])
    assert d / d2 > 3.0                                  # second order (4)
    # Accelerations: GA's a_n approximates a(t_n + (α_m − α_f) Δt) (docs/integrator.md §1).
    # Compared at that instant (cubic interpolation of Newmark's record, error ≪ Δt²) they
    # agree within Newmark's time-step error and converge at second order, once the
    # start-up error is gone: a_0 comes from the equilibrium at t = 0, not at (α_m − α_f)Δt,
    # an O(Δt) error carried by the spurious root |λ₃| = α_m/(1 − α_m) = 0.5, i.e. below
    # 1e-6 after 20 steps (skipped: t < 20 Δt of the coarse run).
    shift = s.alpha_m - s.alpha_f
    t_skip = 20 * dt
    for k in ("girder_acc_z", "carbody_acc_z"):
        diffs = []
        for a, b, h in ((ga[k], nm[k], dt), (ga2[k], nm2[k], dt / 2)):
            t = np.arange(len(b)) * h
            at_shift = CubicSpline(t, b, axis=0)(t + shift * h)
            diffs.append(_norm_diff(a[t >= t_skip], at_shift[t >= t_skip], b))
        e_nm = _richardson(nm[k], nm2[k], nm[k])
        assert diffs[0] < e_nm, (k, diffs, e_nm)
        assert diffs[0] / diffs[1] > 3.0, (k, diffs)


@pytest.mark.parametrize("settle", [0, (7, 2)])
def test_parts_stepped_together_record_as_each_alone(settle):
    """integrate_together: two parts (the train's weight and 8 irregularity columns) stepped
    in turn, keeping every 3rd step of a run whose length is not a multiple of 3, record
    the same instants and values as each integrated alone, in the order of the parts at
    each instant, and the last part's progress reaches the last step; with a settle of its
    own for each part (7 and 2 steps before t = 0) too."""
    from modaltsb.solvers.coupled import integrate_together

    rs = _short_slab_setup()
    is_z = rs.input_dir == "Z"
    rng = np.random.default_rng(3)
    n = 8
    irr = _sine_profiles(is_z, rng.uniform(-1e-3, 1e-3, n), rng.uniform(2.0, 20.0, n),
                         rng.uniform(-1e-3, 1e-3, n), rng.uniform(3.0, 30.0, n))
    excs = [Excitation(np.ones(1)), Excitation(np.zeros(n), irr)]
    n_steps = 3 * (rs.n_steps // 3) - 1 if rs.n_steps > 6 else 5
    order, seen, prog = [], [{}, {}], []

    def recorder(i):
        def rec(r):
            order.append((i, r.t))
            for f, value in standard_outputs(rs, r).items():
                seen[i].setdefault(f, []).append(value)
        return rec

    integrate_together([(rs.model, e, recorder(i)) for i, e in enumerate(excs)], rs.dt,
                       n_steps, rs.scheme, record_every=3,
                       progress=lambda s, total: prog.append((s, total)), settle=settle)
    settles = [settle] * 2 if np.ndim(settle) == 0 else list(settle)
    assert prog[-1] == (n_steps, n_steps) and n_steps % 3
    times = [t for i, t in order if i == 0]
    assert order == [(i, t) for t in times for i in (0, 1)]
    assert len(times) == n_steps // 3 + 1
    for i, e in enumerate(excs):
        alone = {}
        integrate(rs.model, e, rs.dt, n_steps, rs.scheme,
                  lambda r: [alone.setdefault(f, []).append(v)
                             for f, v in standard_outputs(rs, r).items()], record_every=3,
                  settle=settles[i])
        for f, values in alone.items():
            assert _rel(np.array(seen[i][f]), np.array(values)) <= 1e-13, (i, f)
