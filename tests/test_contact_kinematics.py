"""Contact kinematics end to end: a trailer car on rigid track with a measured profile.

MODEL.md §3 and §11: a wheelset that follows a misaligned rigid rail exactly has zero
lateral creepage; on an offset or uniformly inclined straight rail it feels no creep force
at all, on a curving one the yaw couple −2 f11 b_0² y_a″; a widened gauge lowers a centred
wheelset by λ_e y_g/2 without a yaw couple; a wheelset shifted left rolls left side up.
Runs go through ``modaltsb.run`` (the reported responses) and, where the vehicle state is
needed, through ``setup`` + ``integrate`` on the same case.  References are derived here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import modaltsb
from modaltsb.conventions import GRAVITY
from modaltsb.solvers.coupled import Excitation, integrate
from modaltsb.solvers.deterministic import profile_excitation, setup, standard_outputs
from modaltsb.vehicle import car23
from modaltsb.vehicle.train import vehicle_spec

KMH = 100.0
V = KMH / 3.6
TAPER = 20.0          # the profile starts at x = 0 and is fully on at x = TAPER [m]

COMPONENTS = ("vertical", "alignment", "cross_level", "gauge")


def _profile(path, **components):
    """Write a profile CSV (x, vertical, alignment, cross_level, gauge) on x ∈ [−50, 800] m.

    2 m spacing: the cubic spline of a 100 m sine is exact to (kh)⁴/384 ≈ 4e-6, and the
    shortest wavelength the run must resolve is 4 m (7 Hz at 100 km/h).
    """
    x = np.arange(-50.0, 800.0, 2.0)
    cols = [components.get(c, lambda s: 0.0 * s)(x) for c in COMPONENTS]
    np.savetxt(path, np.column_stack([x, *cols]), delimiter=",",
               header="x," + ",".join(COMPONENTS), comments="")
    return str(path)


def _rigid_case(profile, duration, dt, taper=TAPER):
    return modaltsb.load_case(overrides={
        "track.kind": "rigid", "train.cars": ["trailer"], "analysis.speed_kmh": KMH,
        "analysis.dt": dt, "analysis.duration": duration, "analysis.run_in": 0.0,
        "irregularity.profile": profile, "irregularity.start": 0.0,
        "irregularity.taper_length": taper,
        "analysis.resolve_hz": 20.0})     # the profiles' waves are below 5 Hz here


def _states(case):
    """Vehicle states and standard outputs of the case's run (same path as ``run``)."""
    rs = setup(case)
    fn, _ = profile_excitation(case.irregularity.profile, rs.modulation, rs.input_side,
                               rs.input_dir)
    keep = {"t": [], "u": [], "v": [], "a": [], "Q": []}

    def record(rec):
        keep["t"].append(rec.t)
        keep["u"].append(rec.u_v[:, 0].copy())
        keep["v"].append(rec.v_v[:, 0].copy())
        keep["a"].append(rec.a_v[:, 0].copy())
        keep["Q"].append(standard_outputs(rs, rec)["wheel_force_y"][..., 0])

    integrate(rs.model, Excitation(np.ones(1), fn), rs.dt, rs.n_steps, rs.scheme, record)
    return rs, {k: np.array(v) for k, v in keep.items()}


def _params(case):
    kind, params, _ = vehicle_spec(case, "trailer")
    assert kind == "car23"
    return params


def _wheelset_x(params, t):
    """x of the four wheelsets at times t (leading axle at x = 0 at t = 0), shape (t, 4)."""
    x_w = car23.wheelset_x(params)
    return V * np.asarray(t)[:, None] + (x_w - x_w[0])[None, :]


def _creep_forces(params, u, v):
    """Lateral creep force F_y = −f22 ξ_y of each wheel from the states (rigid rail)."""
    s = car23.creepages(params, V)
    return -params.f22 * (v @ s.xi_y_qdot.T + u @ s.xi_y_q.T)


def _decay_bound(params):
    """exp(σ_max) per second: the slowest decay of a free motion of the car on rigid track.

    σ_max < 0 is the largest real part of the eigenvalues of the state matrix
    [[0, I], [−M⁻¹K, −M⁻¹C]] (creep included); a transient left by the taper decays at least
    as fast as exp(σ_max t) (a 0.39 Hz body mode with σ_max ≈ −0.36 s⁻¹ for the trailer).
    """
    M, C, K = car23.rigid_track_matrices(params, V)
    n = M.shape[0]
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Mi @ K, -Mi @ C]])
    sigma = np.linalg.eigvals(A).real.max()
    assert sigma < 0
    return sigma


# ------------------------------------------------------------------ exact follower, matrices


def test_exact_follower_zero_lateral_creepage_and_curving_yaw_couple():
    """Plug y_w = y_a(x_w), ψ_w = y_a′(x_w) (ẏ_w = v y_a′, ψ̇_w = v y_a″) into the creepages.

    ξ_y = ẏ_w/v − ψ_w − Ẏ_e/v = y_a′ − y_a′ − 0 = 0 for any alignment (Ẏ_e = 0: rigid rail).
    With e = y_w − Ȳ = 0 the yaw couple M_z = −2 f11 b_0 (b_0 ψ̇_w/v + λ_e e/r_0) is
    −2 f11 b_0² y_a″, the couple of the longitudinal creep forces F_x = ∓f11 b_0 y_a″ (left,
    right) at y = ±b_0.  A gauge y_g (Y_L,R = y_a ± y_g/2) leaves Ȳ and hence M_z unchanged.
    """
    case = modaltsb.load_case(overrides={"train.cars": ["trailer"]})
    p = _params(case)
    A, lam = 5e-3, 100.0
    k = 2 * math.pi / lam
    y, y1, y2 = (lambda x: A * np.sin(k * x), lambda x: A * k * np.cos(k * x),
                 lambda x: -A * k * k * np.sin(k * x))
    m = car23.car23_model(p)
    s = m.creepages(V)
    cr = m.creep(V)
    rng = np.random.default_rng(3)
    for x_lead in rng.uniform(0.0, 200.0, 5):
        x_w = x_lead + car23.wheelset_x(p) - car23.wheelset_x(p)[0]
        q, qd, r = np.zeros(23), np.zeros(23), np.zeros(16)
        gauge = rng.uniform(-3e-3, 3e-3)
        for h in range(1, 5):
            xi = x_w[h - 1]
            q[car23.dof_index(f"wheelset{h}.y")] = y(xi)
            q[car23.dof_index(f"wheelset{h}.yaw")] = y1(xi)
            qd[car23.dof_index(f"wheelset{h}.y")] = V * y1(xi)
            qd[car23.dof_index(f"wheelset{h}.yaw")] = V * y2(xi)
            r[car23.rail_input_index(h, "Y_left")] = y(xi) + gauge / 2
            r[car23.rail_input_index(h, "Y_right")] = y(xi) - gauge / 2
        # the body and bogies may do anything: creep does not see them
        q[:5], qd[:5] = rng.normal(size=5) * 1e-3, rng.normal(size=5) * 1e-3
        xi_y = s.xi_y_qdot @ qd + s.xi_y_q @ q + s.xi_y_re_dot @ np.zeros(16)
        np.testing.assert_allclose(xi_y, 0.0, atol=1e-16)
        f = -cr.C @ qd - cr.K @ q + cr.D_r @ r
        expect = np.zeros(23)
        for h in range(1, 5):
            expect[car23.dof_index(f"wheelset{h}.yaw")] = -2 * p.f11 * p.b_0**2 * y2(x_w[h - 1])
        scale = 2 * p.f11 * p.b_0**2 * A * k * k
        np.testing.assert_allclose(f, expect, rtol=0, atol=1e-10 * scale)


# ------------------------------------------------------------------ following, end to end


def test_car_follows_long_wavelength_misaligned_rigid_rail(tmp_path):
    A, lam = 5e-3, 100.0
    k = 2 * math.pi / lam
    # a half-wavelength taper: its curvature (≤ 5.8 A/taper² = 1.2e-5 m-1) stays below the
    # sine's A k² = 2.0e-5 m-1, so the taper adds no larger curving transient
    taper = lam / 2
    case = _rigid_case(_profile(tmp_path / "a.csv", alignment=lambda x: A * np.sin(k * x)),
                       duration=8.0, dt=5e-3, taper=taper)
    p = _params(case)
    ds = modaltsb.run(case)
    _, st = _states(case)
    t = ds.time.values
    np.testing.assert_allclose(st["Q"], np.moveaxis(ds.wheel_force_y.values, -1, 0), rtol=1e-12,
                               atol=1e-9)
    on = _wheelset_x(p, t).min(axis=1) > taper              # every wheelset past the taper
    assert on.sum() > 900
    # y_w follows y_a: the wheel-to-rail offset e = y_w − Y stays ≪ A.  The offset that
    # steers the bogie's wheelsets through the curve (rolling-radius difference against the
    # primary yaw stiffness; pure rolling alone needs r_0 b_0 y_a″/λ_e = 0.06 mm) is a few %
    # of A (measured 0.32 mm); a wheelset that did not follow would have e ~ A.
    e = ds.wheel_rail_offset_y.values
    assert np.abs(e[..., on]).max() < 0.1 * A
    assert np.abs(e[..., on]).max() > 0      # (not trivially zero)
    # Small lateral creep force: F_y = −f22 ξ_y from the states.  A wheelset moving with the
    # rail but not yawing (ψ_w = 0) would have ξ_y = y_a′ and F_y = f22 A k = 3.1 kN.  The
    # follower needs only the forces that accelerate the car laterally (m_car ÿ_a/8 ≈ 110 N
    # a wheel, doubled by the 0.39 Hz body mode) and steer the wheelsets (angle of attack
    # ≈ l_t y_a″: f22 l_t A k² ≈ 250 N): below 0.2 f22 A k (measured 0.11).
    F = _creep_forces(p, st["u"], st["v"])
    assert np.abs(F[on]).max() < 0.2 * p.f22 * A * k
    # Newton for the car laterally: the rails' lateral forces −ΣQ accelerate its bodies
    # (suspension forces are internal), Σ m_b ÿ_b, to round-off at every step.
    i_y = [car23.dof_index(d) for d in ("body.y", "bogie1.y", "bogie2.y")] + [
        car23.dof_index(f"wheelset{h}.y") for h in range(1, 5)]
    masses = np.array([p.m_c, p.m_t, p.m_t, p.m_w, p.m_w, p.m_w, p.m_w])
    inertia = st["a"][:, i_y] @ masses
    net = ds.wheel_force_y.sum(("wheelset", "side")).values
    assert np.abs(net + inertia).max() < 1e-9 * np.abs(inertia).max()
    # On level track each coned wheel pushes its rail outward with the lateral component
    # of its normal force, contact angle ≈ λ_e: Q = ±λ_e P̄ (left +y, right −y) at rest.
    P_bar = (p.m_c + 2 * p.m_t + 4 * p.m_w) * GRAVITY / 8
    np.testing.assert_allclose(ds.static_wheel_load.values, P_bar, rtol=1e-12)
    np.testing.assert_allclose(ds.wheel_force_y.isel(time=0).values,
                               np.array([[1.0, -1.0]] * 4) * p.lambda_e * P_bar, rtol=1e-9)


@pytest.mark.parametrize("shape", ["offset", "inclined"])
def test_offset_or_inclined_straight_rail_is_followed_without_creep_force(tmp_path, shape):
    """After the taper the rail is straight: y_a = A (offset) or s·x (uniformly inclined).

    The exact follower — every body at y = y_a(x_b), yawed by y_a′ — is then a rigid motion
    of the car (no suspension strain) with e = 0, ξ_y = 0 and ψ̇_w = 0: no creep force, no
    yaw couple, no lateral acceleration.  Once the transient of the taper has decayed the
    run must be that motion.
    """
    A, slope = 5e-3, 1e-4
    f = (lambda x: A + 0.0 * x) if shape == "offset" else (lambda x: slope * x)
    duration = 20.0
    case = _rigid_case(_profile(tmp_path / "p.csv", alignment=f), duration=duration, dt=1e-2)
    p = _params(case)
    ds = modaltsb.run(case)
    _, st = _states(case)
    t = ds.time.values
    # the transient is a free motion of the car once the last wheelset leaves the taper
    t1 = (TAPER + car23.wheelset_x(p)[0] - car23.wheelset_x(p)[-1]) / V
    # bound at the end: its peak × exp(σ_max (t_end − t1)) × 10 (a sum of decaying modes can
    # exceed the peak of their sum; 10 covers it) — 1.3e-2 of the peak here.  A model in
    # which the alignment acted through the creepage would keep a steady force f22 y_a′.
    decay = 10 * math.exp(_decay_bound(p) * (duration - t1))
    assert decay < 0.05
    F = _creep_forces(p, st["u"], st["v"])
    e = ds.wheel_rail_offset_y.values
    acc = ds.carbody_acc_y.sel(car=1).values
    for name, x in (("creep", F), ("offset", np.moveaxis(e, -1, 0)), ("acc", acc)):
        x = np.abs(x.reshape(len(t), -1)).max(axis=1)
        assert x.max() > 0, name
        assert x[-1] <= decay * x.max(), (name, x[-1], x.max())
    # the follower's yaw: every body yawed by y_a′ (0 for the offset, s for the incline)
    u_end = st["u"][-1]
    yaw = [car23.dof_index(d) for d in ("body.yaw", "bogie1.yaw", "bogie2.yaw")] + [
        car23.dof_index(f"wheelset{h}.yaw") for h in range(1, 5)]
    expected_yaw = 0.0 if shape == "offset" else slope
    dev = np.abs(st["u"][:, yaw] - expected_yaw).max(axis=1)
    assert dev[-1] <= decay * dev.max()
    # and laterally at the rail: body centre at y_a(x_body)
    x_body = V * t[-1] - (car23.wheelset_x(p)[0])
    assert u_end[car23.dof_index("body.y")] == pytest.approx(float(f(np.array(x_body))),
                                                              rel=decay)


# ------------------------------------------------------------------ gauge


def test_widened_gauge_lowers_car_by_half_conicity_times_gauge(tmp_path):
    """Gauge y_g = g after the taper: Y_L = +g/2, Y_R = −g/2 (MODEL.md §8).

    A centred wheelset (y_w = 0) has e_L = −g/2, e_R = +g/2, so z_w = λ_e (e_L − e_R)/2 =
    −λ_e g/2 and θ_w = λ_e (e_L + e_R)/(2 b_0) = 0: both rolling radii shrink by λ_e g/2.
    All four wheelsets drop alike, so the static state of the car is its old one moved down
    rigidly by λ_e g/2: every spring keeps its force, the static wheel loads are unchanged
    and the body and bogies end λ_e g/2 lower.  The input is symmetric about the centre
    line (Ȳ = 0): no yaw couple, no lateral motion at all.
    """
    g = 4e-3
    duration = 12.0
    case = _rigid_case(_profile(tmp_path / "g.csv", gauge=lambda x: g + 0.0 * x),
                       duration=duration, dt=1e-2)
    p = _params(case)
    ds = modaltsb.run(case)
    _, st = _states(case)
    t = ds.time.values
    drop = p.lambda_e * g / 2
    lateral = [i for i, lab in enumerate(car23.LABELS)
               if lab.rsplit(".", 1)[1] in ("y", "roll", "yaw")]
    # no lateral motion, no yaw couple: exactly zero up to round-off
    assert np.abs(st["u"][:, lateral]).max() < 1e-9 * drop
    np.testing.assert_allclose(ds.wheel_force_y.sum("side").values, 0.0,
                               atol=1e-9 * float(ds.static_wheel_load.max()))
    assert np.abs(ds.carbody_acc_y.values).max() < 1e-9
    # wheel-to-rail offsets e = y_w − Y = ∓g/2 once the wheelset is past the taper
    on = _wheelset_x(p, t) > TAPER                         # (time, wheelset)
    e = np.moveaxis(ds.wheel_rail_offset_y.values, -1, 0)  # (time, wheelset, side)
    np.testing.assert_allclose(e[on], np.array([-g / 2, g / 2])[None, :].repeat(on.sum(), 0),
                               rtol=1e-12)
    # after the transient: the car is λ_e g/2 lower, the wheel loads are static again
    t1 = (TAPER + car23.wheelset_x(p)[0] - car23.wheelset_x(p)[-1]) / V
    decay = 10 * math.exp(_decay_bound(p) * (duration - t1))   # as for the alignment test
    z = [car23.dof_index(d) for d in ("body.z", "bogie1.z", "bogie2.z")]
    dz = st["u"][:, z] - st["u"][0, z]
    np.testing.assert_allclose(dz[-1], -drop, rtol=decay)
    assert np.abs(dz).max() < 2 * drop              # a gentle drop, no big transient
    P = ds.wheel_force_z.values
    P_bar = (p.m_c + 2 * p.m_t + 4 * p.m_w) * GRAVITY / 8
    np.testing.assert_allclose(ds.static_wheel_load.values, P_bar, rtol=1e-12)
    dP = np.abs(P - P_bar).max(axis=(0, 1))
    assert dP.max() > 0
    assert dP[-1] <= decay * dP.max()


# ------------------------------------------------------------------ roll on a coned profile


def test_wheelset_shifted_left_on_coned_profile_rolls_left_side_up():
    """Constraint rows of z_w and θ_w against the wheel geometry.

    Rolling radii r_L = r_0 + λ_e e_L, r_R = r_0 − λ_e e_R (e = y_w − Y; a wheelset
    shifted left runs on a larger left radius).  The axle centre sits r above each contact:
    at the left wheel Z_L + r_L, at the right Z_R + r_R, so (relative to r_0)
    z_w = (Z_L + r_L + Z_R + r_R)/2 − r_0 and θ_w = (Z_L + r_L − Z_R − r_R)/(2 b_0),
    θ > 0 lifting the left side (a point at +b_0 rises by θ b_0, right-hand rule about x).
    """
    case = modaltsb.load_case(overrides={"train.cars": ["trailer"]})
    p = _params(case)
    G, H = car23.constraint_matrices(p)
    lam, b0 = p.lambda_e, p.b_0
    free = {lab: i for i, lab in enumerate(car23.LABELS_FREE)}
    rng = np.random.default_rng(11)
    for h in range(1, 5):
        iz, iroll = free[f"wheelset{h}.z"], free[f"wheelset{h}.roll"]
        # a pure shift to the left: left side up, θ_w = λ_e y_w / b_0 > 0, z_w unchanged
        q = np.zeros(23)
        q[car23.dof_index(f"wheelset{h}.y")] = 2e-3
        u = G @ q
        assert u[iroll] > 0
        assert u[iroll] * b0 == pytest.approx(lam * 2e-3, rel=1e-12)   # left contact: +λ_e y
        assert u[iz] == pytest.approx(0.0, abs=1e-18)
        # any shift and rail motion: both rows from the rolling radii
        for _ in range(5):
            q = rng.normal(size=23) * 1e-3
            r = rng.normal(size=16) * 1e-3
            u = G @ q + H @ r
            y_w = q[car23.dof_index(f"wheelset{h}.y")]
            Z_L, Z_R, Y_L, Y_R = (r[car23.rail_input_index(h, n)]
                                  for n in ("Z_left", "Z_right", "Y_left", "Y_right"))
            r_L = p.r_0 + lam * (y_w - Y_L)
            r_R = p.r_0 - lam * (y_w - Y_R)
            left, right = Z_L + r_L - p.r_0, Z_R + r_R - p.r_0
            assert u[iz] == pytest.approx((left + right) / 2, rel=1e-12, abs=1e-18)
            assert u[iroll] == pytest.approx((left - right) / (2 * b0), rel=1e-12, abs=1e-18)
