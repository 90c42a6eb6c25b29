"""Tests of modaltsb.solvers.newmark against closed forms and independent computations.

Every reference number is derived here (closed-form solutions, an independently written
textbook recurrence, scipy's ODE solver, the book's published table); none is pasted from the
integrator's own output.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse
from scipy.integrate import solve_ivp

from modaltsb.errors import SolverError
from modaltsb.solvers.newmark import Scheme, State, integrate_lti, step

# -- Chopra, Dynamics of Structures, Example 5.3 ------------------------------------------------
# m = 0.2533 kip s²/in, k = 10 kip/in, ζ = 0.05, p(t) = 10 sin(πt/0.6) kip for t ≤ 0.6 s,
# Δt = 0.1 s, average acceleration (γ = 1/2, β = 1/4).

M_EX, K_EX, ZETA_EX, P0_EX, TD_EX = 0.2533, 10.0, 0.05, 10.0, 0.6
C_EX = 2.0 * ZETA_EX * np.sqrt(K_EX * M_EX)  # 0.1592 in the book

# Book's numerical solution (Chopra, Table E5.3, column u_i), t = 0.1, 0.2, ..., 1.0 s.  The
# brief for this module quotes the first three (0.0437, 0.2326, 0.6121); the book carries four
# decimals and rounds its intermediate constants, hence the tolerance used below.
CHOPRA_TABLE_E5_3_U = [
    0.0437, 0.2326, 0.6121, 1.0825, 1.4309, 1.4231, 0.9622, 0.1908, -0.6044, -1.1442,
]


def half_sine_load(t: np.ndarray) -> np.ndarray:
    """p(t) = p0 sin(π t / t_d) for t ≤ t_d, else 0 [kip]."""
    t = np.asarray(t, dtype=float)
    return np.where(t <= TD_EX + 1e-12, P0_EX * np.sin(np.pi * t / TD_EX), 0.0)


def half_sine_exact(t: np.ndarray) -> np.ndarray:
    """Exact displacement of the damped SDOF at rest under the half-sine pulse.

    Forced phase (t ≤ t_d): steady-state harmonic part C sin ϖt + D cos ϖt plus the damped
    homogeneous part fitted to u(0) = v(0) = 0; free phase: damped free vibration from
    u(t_d), v(t_d) (Chopra §3.2 and §2.2).
    """
    m, k, z = M_EX, K_EX, ZETA_EX
    wn = np.sqrt(k / m)
    wd = wn * np.sqrt(1.0 - z * z)
    w = np.pi / TD_EX
    r = w / wn
    den = (1.0 - r * r) ** 2 + (2.0 * z * r) ** 2
    Cs = P0_EX / k * (1.0 - r * r) / den
    Ds = P0_EX / k * (-2.0 * z * r) / den
    A = -Ds
    B = (z * wn * A - Cs * w) / wd

    def forced(s):
        e = np.exp(-z * wn * s)
        u = e * (A * np.cos(wd * s) + B * np.sin(wd * s)) + Cs * np.sin(w * s) + Ds * np.cos(w * s)
        v = (
            e * ((wd * B - z * wn * A) * np.cos(wd * s) - (wd * A + z * wn * B) * np.sin(wd * s))
            + Cs * w * np.cos(w * s)
            - Ds * w * np.sin(w * s)
        )
        return u, v

    u1, v1 = forced(TD_EX)
    t = np.asarray(t, dtype=float)
    s = np.maximum(t - TD_EX, 0.0)
    free = np.exp(-z * wn * s) * (u1 * np.cos(wd * s) + (v1 + z * wn * u1) / wd * np.sin(wd * s))
    return np.where(t <= TD_EX, forced(np.minimum(t, TD_EX))[0], free)


def chopra_incremental(m, c, k, p, dt, beta=0.25, gamma=0.5):
    """Newmark's method in incremental form, written after Chopra Table 5.4.2 (SDOF, at rest)."""
    u = np.zeros(len(p))
    v = np.zeros(len(p))
    a = np.zeros(len(p))
    a[0] = (p[0] - c * v[0] - k * u[0]) / m
    k_hat = k + gamma / (beta * dt) * c + m / (beta * dt * dt)
    A = m / (beta * dt) + gamma / beta * c
    B = m / (2.0 * beta) + dt * (gamma / (2.0 * beta) - 1.0) * c
    for i in range(len(p) - 1):
        dp_hat = (p[i + 1] - p[i]) + A * v[i] + B * a[i]
        du = dp_hat / k_hat
        dv = (gamma / (beta * dt) * du - gamma / beta * v[i]
              + dt * (1.0 - gamma / (2.0 * beta)) * a[i])
        da = du / (beta * dt * dt) - v[i] / (beta * dt) - a[i] / (2.0 * beta)
        u[i + 1], v[i + 1], a[i + 1] = u[i] + du, v[i] + dv, a[i] + da
    return u, v, a


def run_example(dt: float, t_end: float, scheme: Scheme | None = None) -> tuple[np.ndarray, State]:
    n_steps = int(round(t_end / dt))
    t = dt * np.arange(n_steps + 1)
    f = half_sine_load(t)[:, None, None]
    res = integrate_lti([[M_EX]], [[C_EX]], [[K_EX]], f, dt, n_steps, [[0.0]], [[0.0]], scheme)
    return t, res


def test_reference_half_sine_solution_solves_the_ode():
    """The closed form used as reference agrees with scipy's DOP853 at tight tolerance."""
    def rhs(t, y):
        return [y[1], (float(half_sine_load(t)) - C_EX * y[1] - K_EX * y[0]) / M_EX]

    t1 = np.linspace(0.0, TD_EX, 7)
    t2 = np.linspace(TD_EX, 2.0, 15)
    s1 = solve_ivp(rhs, (0.0, TD_EX), [0.0, 0.0], method="DOP853", rtol=1e-12, atol=1e-14,
                   t_eval=t1)
    s2 = solve_ivp(rhs, (TD_EX, 2.0), s1.y[:, -1], method="DOP853", rtol=1e-12, atol=1e-14,
                   t_eval=t2)
    np.testing.assert_allclose(half_sine_exact(t1), s1.y[0], atol=1e-10)
    np.testing.assert_allclose(half_sine_exact(t2), s2.y[0], atol=1e-10)


def test_chopra_example_5_3_book_table():
    t, res = run_example(0.1, 1.0)
    u = res.u[:, 0, 0]
    assert u[0] == 0.0
    # 0.5e-4 for the book's rounding to four decimals, 1e-4 for its rounded constants
    # (c = 0.1592, k̂, a, b to four or five digits).
    np.testing.assert_allclose(u[1:], CHOPRA_TABLE_E5_3_U, rtol=0.0, atol=1.5e-4)
    # The peak of the book's column: 1.4309 at t = 0.5 s.
    assert int(np.argmax(u)) == 5


def test_chopra_example_5_3_matches_incremental_recurrence():
    """The kernel reproduces Chopra's incremental algorithm (Table 5.4.2) to round-off."""
    dt = 0.1
    t, res = run_example(dt, 3.0)
    u_ref, v_ref, a_ref = chopra_incremental(M_EX, C_EX, K_EX, half_sine_load(t), dt)
    for got, ref in ((res.u, u_ref), (res.v, v_ref), (res.a, a_ref)):
        np.testing.assert_allclose(got[:, 0, 0], ref, rtol=0.0, atol=1e-12 * np.max(np.abs(ref)))


def test_chopra_example_5_3_against_exact_solution():
    """At Δt = 0.1 s (ωΔt = 0.63) the error is the known period error of the method.

    The phase error grows like ω t (ωΔt)²/12, so over [0, t_end] the displacement error is
    bounded by u_peak ω t_end (ωΔt)²/12; the error is also not negligible (it is the method's,
    not round-off).
    """
    dt, t_end = 0.1, 1.0
    t, res = run_example(dt, t_end)
    u_exact = half_sine_exact(t)
    wn = np.sqrt(K_EX / M_EX)
    bound = np.max(np.abs(u_exact)) * wn * t_end * (wn * dt) ** 2 / 12.0
    err = np.max(np.abs(res.u[:, 0, 0] - u_exact))
    assert 0.2 * bound < err <= bound


@pytest.mark.parametrize(
    "scheme", [Scheme.newmark(), Scheme.generalized_alpha(0.8)], ids=["avg_acc", "ga_0.8"]
)
def test_observed_order_two(scheme):
    dts = 0.05 / 2.0 ** np.arange(4)  # keeps t_d = 0.6 s on the grid
    errs = []
    for dt in dts:
        t, res = run_example(dt, 2.0, scheme)
        errs.append(np.max(np.abs(res.u[:, 0, 0] - half_sine_exact(t))))
    slope = np.polyfit(np.log(dts), np.log(errs), 1)[0]
    assert 1.8 <= slope <= 2.2


# -- multi-DOF helpers --------------------------------------------------------------------------


def random_spd(rng: np.random.Generator, n: int, scale: float = 1.0) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return scale * (Q * rng.uniform(0.5, 2.0, n)) @ Q.T


def random_system(rng, n=8, damped=True):
    M = random_spd(rng, n)
    K = random_spd(rng, n, scale=400.0)
    if damped:
        L = rng.standard_normal((n, 2))
        C = 0.02 * K + 0.5 * L @ L.T  # non-proportional
    else:
        C = np.zeros((n, n))
    return M, C, K


def test_energy_conserved_undamped_mdof():
    """Average acceleration conserves ½ vᵀMv + ½ uᵀKu exactly for free vibration."""
    rng = np.random.default_rng(1)
    n, ncol = 6, 3
    M, _, K = random_system(rng, n, damped=False)
    C = np.zeros((n, n))
    w2 = np.linalg.eigvals(np.linalg.solve(M, K)).real
    dt = 5.0 / np.sqrt(w2.max())  # ω_max Δt = 5: stable, inaccurate, still conservative
    u0 = rng.standard_normal((n, ncol))
    v0 = rng.standard_normal((n, ncol))
    res = integrate_lti(M, C, K, np.zeros((501, n, ncol)), dt, 500, u0, v0, Scheme.newmark())
    E = 0.5 * np.einsum("kic,ij,kjc->kc", res.v, M, res.v) + 0.5 * np.einsum(
        "kic,ij,kjc->kc", res.u, K, res.u
    )
    np.testing.assert_allclose(E, np.broadcast_to(E[0], E.shape), rtol=1e-11)


def zero_crossings(t: np.ndarray, u: np.ndarray) -> np.ndarray:
    idx = np.nonzero(np.sign(u[:-1]) * np.sign(u[1:]) < 0)[0]
    return t[idx] - u[idx] * (t[idx + 1] - t[idx]) / (u[idx + 1] - u[idx])


@pytest.mark.parametrize("steps_per_period", [10, 20, 40])
def test_period_elongation_average_acceleration(steps_per_period):
    """Free undamped SDOF: T̄/T − 1 ≈ (ωΔt)²/12 (next term −(ωΔt)⁴/180)."""
    omega = 2.0 * np.pi
    period = 2.0 * np.pi / omega
    dt = period / steps_per_period
    n_steps = 50 * steps_per_period
    res = integrate_lti([[1.0]], [[0.0]], [[omega**2]], np.zeros((n_steps + 1, 1)), dt,
                        n_steps, [1.0], [0.0])
    t = dt * np.arange(n_steps + 1)
    tz = zero_crossings(t, res.u[:, 0])
    half_period = np.polyfit(np.arange(len(tz)), tz, 1)[0]
    elongation = 2.0 * half_period / period - 1.0
    x = omega * dt
    assert abs(elongation - x * x / 12.0) <= x**4 / 90.0
    # Closed form of the method: T̄/T = ωΔt / (2 arctan(ωΔt/2)).
    assert elongation == pytest.approx(x / (2.0 * np.arctan(x / 2.0)) - 1.0, rel=1e-3)
    if steps_per_period >= 20:
        assert elongation < 0.01  # the ≈ 20 steps per period rule of docs/integrator.md


def test_generalized_alpha_rho1_equals_average_acceleration():
    """ρ∞ = 1 (α_m = α_f = 1/2) is the trapezoidal rule: same history as β = 1/4, γ = 1/2."""
    ga = Scheme.generalized_alpha(1.0)
    assert (ga.alpha_m, ga.alpha_f, ga.beta, ga.gamma) == (0.5, 0.5, 0.25, 0.5)
    _, ref = run_example(0.1, 5.0, Scheme.newmark())
    _, got = run_example(0.1, 5.0, ga)
    for x_got, x_ref in zip(got, ref):
        np.testing.assert_allclose(x_got, x_ref, rtol=0.0, atol=1e-12 * np.max(np.abs(x_ref)))


def amplification_matrix(scheme: Scheme, omega_dt: float) -> np.ndarray:
    """Map (u, Δt v, Δt² a)_n → (…)_{n+1} of an undamped SDOF, read off the kernel.

    The three unit states are integrated at once as three columns of one step.
    """
    dt = 1.0
    w2 = (omega_dt / dt) ** 2
    M, C, K = [[1.0]], [[0.0]], [[w2]]
    D = np.diag([1.0, 1.0 / dt, 1.0 / dt**2]) * np.array([1.0, omega_dt, omega_dt**2])
    zero = np.zeros((1, 3))
    out = step(scheme, dt, M, C, K, zero, zero, D[0:1], D[1:2], D[2:3], M, C, K)
    return np.linalg.solve(D, np.vstack([out.u, out.v, out.a]))


@pytest.mark.parametrize("rho_inf", [0.0, 0.5, 0.8, 1.0])
def test_generalized_alpha_spectral_radius(rho_inf):
    scheme = Scheme.generalized_alpha(rho_inf)
    for x in (1e4, 1e6):
        radius = np.max(np.abs(np.linalg.eigvals(amplification_matrix(scheme, x))))
        # At ωΔt → ∞ the characteristic polynomial tends to (λ + ρ∞)³; the triple root
        # splits like (ωΔt)^(-2/3).
        assert abs(radius - rho_inf) <= 2.0 * x ** (-2.0 / 3.0)
    # Well-resolved modes are (almost) not damped.
    radius_low = np.max(np.abs(np.linalg.eigvals(amplification_matrix(scheme, 0.1))))
    assert 1.0 - 1e-4 < radius_low <= 1.0 + 1e-12


def test_generalized_alpha_damps_high_mode_keeps_low_mode():
    rng = np.random.default_rng(2)
    Q, _ = np.linalg.qr(rng.standard_normal((2, 2)))
    dt = 1e-3
    omega = np.array([50.0, 2e5])  # ωΔt = 0.05 and 200
    M, C, K = np.eye(2), np.zeros((2, 2)), (Q * omega**2) @ Q.T
    u0 = Q @ np.array([1.0, 1e-3])
    f = np.zeros((101, 2))

    def modal_energy(res, k):
        q, qd = res.u[k] @ Q, res.v[k] @ Q
        return 0.5 * qd**2 + 0.5 * omega**2 * q**2

    ga = integrate_lti(M, C, K, f, dt, 100, u0, np.zeros(2), Scheme.generalized_alpha(0.5))
    aa = integrate_lti(M, C, K, f, dt, 100, u0, np.zeros(2), Scheme.newmark())
    E0 = modal_energy(aa, 0)
    assert modal_energy(ga, 100)[1] < 1e-12 * E0[1]
    assert modal_energy(ga, 100)[0] > (1.0 - 1e-3) * E0[0]
    # Average acceleration keeps both; round-off is amplified by cond(S) ≈ (ω₂Δt)²/4 = 1e4.
    np.testing.assert_allclose(modal_energy(aa, 100), E0, rtol=1e-8)


# -- many columns, sparse, time-varying kernel --------------------------------------------------


def harmonic_loads(rng, n, ncol, dt, n_steps):
    F = rng.standard_normal((n, ncol)) + 1j * rng.standard_normal((n, ncol))
    w = rng.uniform(1.0, 30.0, ncol)
    t = dt * np.arange(n_steps + 1)
    return F[None, :, :] * np.exp(1j * w[None, None, :] * t[:, None, None])


@pytest.mark.parametrize("sparse", [False, True], ids=["dense", "sparse"])
@pytest.mark.parametrize(
    "scheme", [Scheme.newmark(), Scheme.generalized_alpha(0.6)], ids=["avg_acc", "ga_0.6"]
)
def test_many_columns_equal_single_columns(scheme, sparse):
    rng = np.random.default_rng(3)
    n, ncol, dt, n_steps = 8, 64, 0.01, 200
    M, C, K = random_system(rng, n)
    mats = [scipy.sparse.csr_matrix(X) for X in (M, C, K)] if sparse else [M, C, K]
    f = harmonic_loads(rng, n, ncol, dt, n_steps)
    u0 = rng.standard_normal((n, ncol)) + 1j * rng.standard_normal((n, ncol))
    v0 = rng.standard_normal((n, ncol))
    block = integrate_lti(*mats, f, dt, n_steps, u0, v0, scheme)
    for j in range(ncol):
        single = integrate_lti(*mats, f[:, :, j], dt, n_steps, u0[:, j], v0[:, j], scheme)
        for x_block, x_single in zip(block, single):
            scale = np.max(np.abs(x_single))
            assert np.max(np.abs(x_block[:, :, j] - x_single)) <= 1e-12 * scale
    if sparse:
        dense = integrate_lti(M, C, K, f, dt, n_steps, u0, v0, scheme)
        np.testing.assert_allclose(block.u, dense.u, rtol=0, atol=1e-10 * np.max(np.abs(dense.u)))


@pytest.mark.parametrize("sparse", [False, True], ids=["dense", "sparse"])
@pytest.mark.parametrize(
    "scheme", [Scheme.newmark(), Scheme.generalized_alpha(0.8)], ids=["avg_acc", "ga_0.8"]
)
def test_time_varying_step_with_constant_matrices_equals_lti(scheme, sparse):
    rng = np.random.default_rng(4)
    n, ncol, dt, n_steps = 6, 5, 0.02, 150
    M, C, K = random_system(rng, n)
    mats = [scipy.sparse.csc_matrix(X) for X in (M, C, K)] if sparse else [M, C, K]
    f = harmonic_loads(rng, n, ncol, dt, n_steps)
    u0 = rng.standard_normal((n, ncol))
    v0 = rng.standard_normal((n, ncol))
    ref = integrate_lti(*mats, f, dt, n_steps, u0, v0, scheme)
    u, v, a = u0.astype(complex), v0.astype(complex), ref.a[0]
    for k in range(1, n_steps + 1):
        u, v, a = step(scheme, dt, *mats, f[k - 1], f[k], u, v, a, *mats)
        for x, x_ref in ((u, ref.u), (v, ref.v), (a, ref.a)):
            assert np.max(np.abs(x - x_ref[k])) <= 1e-12 * np.max(np.abs(x_ref))


@pytest.mark.parametrize("rho_inf", [None, 0.8, 0.5], ids=["avg_acc", "ga_0.8", "ga_0.5"])
def test_time_varying_system_second_order(rho_inf):
    """M(t), C(t), K(t) all varying: the step keeps order 2 (reference: DOP853)."""
    scheme = Scheme.newmark() if rho_inf is None else Scheme.generalized_alpha(rho_inf)

    def m(t):
        return 1.0 + 0.5 * np.sin(t)

    def c(t):
        return 0.3 + 0.2 * np.cos(0.7 * t)

    def k(t):
        return 40.0 * (1.0 + 0.3 * np.cos(1.3 * t))

    def f(t):
        return np.sin(2.0 * t)

    t_end, u_init = 4.0, 0.01
    ref = solve_ivp(lambda t, y: [y[1], (f(t) - c(t) * y[1] - k(t) * y[0]) / m(t)],
                    (0.0, t_end), [u_init, 0.0], method="DOP853", rtol=1e-13, atol=1e-15)
    u_ref = ref.y[0, -1]
    ns = np.array([200, 400, 800, 1600])
    errs = []
    for n_steps in ns:
        dt = t_end / n_steps
        u, v = np.array([u_init]), np.array([0.0])
        a = (f(0.0) - c(0.0) * v - k(0.0) * u) / m(0.0)
        for i in range(n_steps):
            t0, t1 = i * dt, (i + 1) * dt
            u, v, a = step(scheme, dt, [[m(t1)]], [[c(t1)]], [[k(t1)]], [f(t0)], [f(t1)],
                           u, v, a, [[m(t0)]], [[c(t0)]], [[k(t0)]])
        errs.append(abs(u[0] - u_ref))
    slope = np.polyfit(np.log(t_end / ns), np.log(errs), 1)[0]
    assert 1.8 <= slope <= 2.2


def test_step_one_dimensional_state_and_newmark_ignores_old_matrices():
    M, C, K = np.eye(2), 0.1 * np.eye(2), np.diag([4.0, 9.0])
    z = np.zeros(2)
    u0 = np.array([1.0, -1.0])
    a0 = -(K @ u0)
    one_d = step(Scheme.newmark(), 0.1, M, C, K, z, z, u0, z, a0)
    two_d = step(Scheme.newmark(), 0.1, M, C, K, z[:, None], z[:, None], u0[:, None],
                 z[:, None], a0[:, None], 5 * M, 5 * C, 5 * K)
    assert one_d.u.shape == (2,)
    for x1, x2 in zip(one_d, two_d):
        np.testing.assert_array_equal(x1, x2[:, 0])


def test_step_generalized_alpha_requires_old_matrices():
    M = np.eye(2)
    z = np.zeros(2)
    with pytest.raises(ValueError, match="M0, C0, K0"):
        step(Scheme.generalized_alpha(0.8), 0.1, M, M, M, z, z, z, z, z)


# -- errors -------------------------------------------------------------------------------------


def test_nan_in_load_array_names_step_and_time():
    n_steps, dt = 20, 0.1
    f = np.zeros((n_steps + 1, 1, 2))
    f[7, 0, 1] = np.nan
    with pytest.raises(SolverError, match=r"step 7, t = 0\.7 s.*column 1"):
        integrate_lti([[1.0]], [[0.1]], [[4.0]], f, dt, n_steps, [[0.0, 0.0]], [[0.0, 0.0]])


def test_inf_from_callable_load_names_step():
    def f(k):
        return np.array([np.inf if k == 3 else 0.0])

    with pytest.raises(SolverError, match=r"step 3, t = 0\.03 s"):
        integrate_lti([[1.0]], [[0.0]], [[4.0]], f, 0.01, 10, [1.0], [0.0],
                      Scheme.generalized_alpha(0.9))


def test_nan_in_initial_state_is_step_zero():
    with pytest.raises(SolverError, match=r"step 0"):
        integrate_lti([[1.0]], [[0.0]], [[4.0]], np.zeros((3, 1)), 0.1, 2, [np.nan], [0.0])


def test_step_nan_names_given_step():
    z = np.zeros(1)
    with pytest.raises(SolverError, match=r"step 12, t = 1\.2 s"):
        step(Scheme.newmark(), 0.1, [[1.0]], [[0.0]], [[1.0]], z, np.array([np.nan]),
             z, z, z, step_index=12, t1=1.2)


def test_singular_mass_matrix_raises_solver_error():
    M = np.diag([1.0, 0.0])
    with pytest.raises(SolverError, match="mass matrix"):
        integrate_lti(M, np.zeros((2, 2)), np.eye(2), np.zeros((2, 2)), 0.1, 1, np.zeros(2),
                      np.zeros(2))


def test_shape_errors_name_the_argument():
    with pytest.raises(ValueError, match=r"f must have shape \(4, 2\)"):
        integrate_lti(np.eye(2), np.eye(2), np.eye(2), np.zeros((3, 2)), 0.1, 3, np.zeros(2),
                      np.zeros(2))
    with pytest.raises(ValueError, match=r"K must have shape \(2, 2\)"):
        integrate_lti(np.eye(2), np.eye(2), np.eye(3), np.zeros((2, 2)), 0.1, 1, np.zeros(2),
                      np.zeros(2))
    with pytest.raises(ValueError, match=r"dt must be > 0, got -0.1"):
        integrate_lti(np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2)), -0.1, 1, np.zeros(2),
                      np.zeros(2))
    with pytest.raises(ValueError, match=r"f\(1\) is complex"):
        integrate_lti([[1.0]], [[0.0]], [[1.0]], lambda k: np.array([1j * k if k else 0.0]),
                      0.1, 2, [0.0], [0.0])


# -- Scheme -------------------------------------------------------------------------------------


def test_scheme_constructors():
    assert Scheme.newmark() == Scheme(0.0, 0.0, 0.25, 0.5)
    lin = Scheme.newmark(beta=1 / 6)
    assert lin.second_order and not lin.unconditionally_stable
    for rho in (0.0, 0.3, 0.8, 1.0):
        s = Scheme.generalized_alpha(rho)
        assert s.alpha_m == pytest.approx((2 * rho - 1) / (rho + 1))
        assert s.alpha_f == pytest.approx(rho / (rho + 1))
        assert s.gamma == pytest.approx(0.5 - s.alpha_m + s.alpha_f)
        assert s.beta == pytest.approx(0.25 * (1 - s.alpha_m + s.alpha_f) ** 2)
        assert s.second_order and s.unconditionally_stable
    assert Scheme.from_name("newmark") == Scheme.newmark()
    assert Scheme.from_name("Newmark", beta=1 / 6) == lin
    assert Scheme.from_name("generalized-alpha", rho_inf=0.8) == Scheme.generalized_alpha(0.8)
    with pytest.raises(AttributeError):
        Scheme.newmark().beta = 0.3  # frozen


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: Scheme.generalized_alpha(1.5), r"rho_inf must lie in \[0, 1\], got 1.5"),
        (lambda: Scheme.generalized_alpha(-0.1), r"rho_inf .* got -0.1"),
        (lambda: Scheme.generalized_alpha("0.8"), r"rho_inf must be a real number, got '0.8'"),
        (lambda: Scheme.generalized_alpha(float("nan")), r"rho_inf must be finite"),
        (lambda: Scheme.newmark(gamma=0.4), r"gamma must be >= 1/2 .* got 0.4"),
        (lambda: Scheme.newmark(beta=-0.25), r"beta must be >= 0, got -0.25"),
        (lambda: Scheme(1.0, 0.0, 0.25, 0.5), r"alpha_m must be < 1, got 1.0"),
        (lambda: Scheme(0.0, 1.2, 0.25, 0.5), r"alpha_f must be < 1, got 1.2"),
        (lambda: Scheme.from_name("wilson"), r"name must be one of .* got 'wilson'"),
        (lambda: Scheme.from_name("generalized_alpha"), r"rho_inf is required"),
        (lambda: Scheme.from_name("newmark", rho_inf=0.8), r"rho_inf=0.8"),
        (lambda: Scheme.from_name("generalized_alpha", rho_inf=0.8, beta=0.3), r"beta=0.3"),
    ],
)
def test_scheme_validation(call, match):
    with pytest.raises(ValueError, match=match):
        call()
