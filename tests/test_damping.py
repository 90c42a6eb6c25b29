"""Damping of the structure against closed forms (MODEL.md §4–§5).

* Rayleigh damping C = αM + βK of every member (rails, slab, girder, pier): each mode's
  modal damping φᵀCφ = 2ζ(ω)ω with ζ(ω) = α/(2ω) + βω/2, α and β solved here from the
  member's damping ratio at its two band frequencies (not taken from the package), and free
  decays integrated by the package's Newmark scheme whose decay rate is the closed form of
  the trapezoidal rule applied to that mode.
* The discrete dashpots (fasteners, CA mortar, bearings): the dissipation vᵀCv of rigid
  motions of each member equals the sum of c·(relative velocity)² over the connectors,
  with the case's c values; a mass on one dashpot, a rigid body on two (the bearing
  arrangement) and a beam on a damped layer decay at ζ = c/(2√(km)).

The decoupled structure (``DECOUPLED``): connectors of 1 N/m (and 1 N/m² for the mortar
layers) tie rails, slab and girder so loosely that each flexible mode lives in one member
(checked: its mass fraction there is > 1 − 1e-6), so its damping is that member's Rayleigh
curve alone.  The connector springs shift φᵀKφ of a mode by at most Σk φ² ≤ 4 k_tot/(mL)
(a free–free beam mode, mass-normalised, has |φ| ≤ 2/√(mL)); the largest such term, the
rails' 4·8/(60.64·20) ≈ 0.026 s⁻², times β ≈ 4e-5 s, is ~1e-6 against α ≈ 1.9 s⁻¹, so
the modal damping matches α + βω² to a relative 1e-5 or better.  Distinct damping ratios
and bands per member make every mix-up of coefficients visible.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sla

from modaltsb.case import load_case
from modaltsb.reduction.synthesis import build_structure
from modaltsb.solvers.newmark import integrate_lti
from modaltsb.structure.assembly import Assembler, Member, Node, Section, rayleigh
from modaltsb.structure.builder import build_approach, build_pier, build_span, levels
from modaltsb.structure.connectors import add_layer, add_spring

NO_DASHPOTS = {
    "track.fastener_damping_z": 0.0, "track.fastener_damping_y": 0.0,
    "track.cam_damping_z": 0.0, "track.cam_damping_y": 0.0,
    "bridge.bearing_damping_z": 0.0, "bridge.bearing_damping_y": 0.0,
}
#: Distinct ratios and bands per member, so that a coefficient taken from the wrong member
#: (or the wrong band) changes the modal damping.
RATIOS = {
    "track.rail_damping_ratio": 0.02, "track.slab_damping_ratio": 0.035,
    "track.rayleigh_band_hz": [8.0, 150.0],
    "bridge.damping_ratio": 0.05, "bridge.pier_damping_ratio": 0.03,
    "bridge.rayleigh_band_hz": [10.0, 60.0],
}
#: One 20 m span on fork supports, its track tied by 1 N/m connectors: rails, slab and
#: girder vibrate independently (module docstring).
DECOUPLED = {
    "bridge.n_spans": 1, "bridge.span_length": 20.0, "bridge.girder_elements": 6,
    "bridge.supports": "rigid", "approach.length_before": 0.0,
    "approach.length_after": 0.0, "track.fastener_spacing": 2.5,
    "track.fastener_stiffness_z": 1.0, "track.fastener_stiffness_y": 1.0,
    "track.fastener_stiffness_roll": 0.0, "track.cam_stiffness_z": 1.0,
    "track.cam_stiffness_y": 1.0, **NO_DASHPOTS, **RATIOS,
}
#: Free members (two rails, slab) on the 1 N/m connectors: 5 rigid-body modes each, all
#: far below 0.5 Hz; every other mode is a flexible mode of one member.
N_SUSPENDED = 15


def rayleigh_reference(zeta: float, band) -> tuple[float, float]:
    """(α, β) with α/(2ω) + βω/2 = ζ at both band frequencies: the 2×2 linear system."""
    wa, wb = (2 * math.pi * f for f in band)
    A = np.array([[1 / (2 * wa), wa / 2], [1 / (2 * wb), wb / 2]])
    alpha, beta = np.linalg.solve(A, [zeta, zeta])
    return float(alpha), float(beta)


def member_coefficients(case) -> dict[str, tuple[float, float]]:
    t, b = case.track, case.bridge
    return {"rail": rayleigh_reference(t.rail_damping_ratio, t.rayleigh_band_hz),
            "slab": rayleigh_reference(t.slab_damping_ratio, t.rayleigh_band_hz),
            "girder": rayleigh_reference(b.damping_ratio, b.rayleigh_band_hz),
            "pier": rayleigh_reference(b.pier_damping_ratio, b.rayleigh_band_hz)}


def zeta_of(alpha: float, beta: float, omega):
    return alpha / (2 * omega) + beta * omega / 2


def member_fractions(S, phi: np.ndarray) -> tuple[list[str], np.ndarray]:
    """Share of each mode's φᵀMφ in every member group (rails together), one-part structure."""
    (part,) = S.parts
    comp = part.component
    psi = S.physical(phi)[0]
    group = np.array([m.split("_")[0] for m in comp.dof_members()])
    names = sorted(set(group))
    M = comp.M.tocsr()
    frac = np.array([np.einsum("ij,ij->j", psi[group == g],
                               M[group == g][:, group == g] @ psi[group == g])
                     for g in names])
    return names, frac


def decoupled_modes(S):
    K, M = S.K.toarray(), S.M.toarray()
    lam, phi = sla.eigh(K, M)
    return np.sqrt(np.maximum(lam, 0.0)), phi


# ------------------------------------------------------------------ 1. Rayleigh, modal


@pytest.fixture(scope="module")
def decoupled_case():
    return load_case(overrides=DECOUPLED)


@pytest.fixture(scope="module")
def decoupled_unreduced(decoupled_case):
    return build_structure(decoupled_case.replace({"reduction.method": "none"}))


def test_reference_coefficients_reproduce_the_ratio_at_the_band_ends():
    """The reference (α, β): ζ at both band frequencies equals the ratio, below it between;
    the package's rayleigh() gives the same pair."""
    for (zeta, band) in ((0.02, (8.0, 150.0)), (0.05, (10.0, 60.0))):
        a, b = rayleigh_reference(zeta, band)
        assert rayleigh(zeta, *band) == pytest.approx((a, b), rel=1e-12)
        w = 2 * math.pi * np.array(band)
        assert np.allclose(zeta_of(a, b, w), zeta, rtol=1e-12)
        assert zeta_of(a, b, math.sqrt(w[0] * w[1])) < zeta
        # the closed forms α = 2ζω_aω_b/(ω_a + ω_b), β = 2ζ/(ω_a + ω_b)
        assert a == pytest.approx(2 * zeta * w[0] * w[1] / w.sum(), rel=1e-12)
        assert b == pytest.approx(2 * zeta / w.sum(), rel=1e-12)


@pytest.mark.parametrize("method", ["none", "craig_bampton"])
def test_rayleigh_modal_damping_of_rails_slab_and_girder(decoupled_case, decoupled_unreduced,
                                                         method):
    """Every flexible mode of the decoupled span: φᵀCφ = α_m + β_m ω² = 2ζ_m(ω)ω with the
    coefficients of the member m it lives in (unreduced and Craig–Bampton structures)."""
    S = (decoupled_unreduced if method == "none"
         else build_structure(decoupled_case.replace({"reduction.method": method})))
    coef = member_coefficients(decoupled_case)
    omega, phi = decoupled_modes(S)
    flexible = omega > 2 * math.pi * 0.5
    assert np.sum(~flexible) == N_SUSPENDED
    assert omega[~flexible].max() < 2 * math.pi * 0.05         # far below the first bending
    names, frac = member_fractions(S, phi[:, flexible])
    assert np.allclose(frac.sum(0), 1.0, rtol=1e-10)             # connectors are massless
    owner = np.array(names)[np.argmax(frac, axis=0)]
    assert np.all(frac.max(0) > 1 - 1e-6), "a mode shared between members"
    w = omega[flexible]
    c = np.einsum("ij,ij->j", phi[:, flexible], S.C.toarray() @ phi[:, flexible])
    for g in ("rail", "slab", "girder"):
        a, b = coef[g]
        sel = owner == g
        ref = a + b * w[sel] ** 2
        assert np.allclose(c[sel], ref, rtol=1e-5, atol=0), (g, np.max(np.abs(c[sel] / ref - 1)))
        zeta = c[sel] / (2 * w[sel])
        assert np.allclose(zeta, zeta_of(a, b, w[sel]), rtol=1e-5, atol=0)
        # both terms are exercised: modes below and above ω_c = √(α/β), where they are equal
        wc = math.sqrt(a / b)
        assert np.sum(w[sel] < wc) >= 1 and np.sum(w[sel] > wc) >= 2, (g, w[sel] / wc)
    # the modes are decoupled by the damping too (no member's C reaches another's modes)
    Cm = phi[:, flexible].T @ S.C.toarray() @ phi[:, flexible]
    cross = owner[:, None] != owner[None, :]
    scale = np.sqrt(np.abs(np.outer(np.diag(Cm), np.diag(Cm))))
    assert np.all(np.abs(Cm[cross]) <= 1e-5 * scale[cross])


def test_pier_and_bare_girder_damping_is_exactly_rayleigh(decoupled_case):
    """A pier alone, and a girder alone on fork supports, carry no connector: C = αM + βK
    to round-off, and every mode has ζ = α/(2ω) + βω/2 with their own ratios."""
    coef = member_coefficients(decoupled_case)
    pier = build_pier(decoupled_case.replace({"bridge.pier_height": 30.0,
                                              "bridge.pier_elements": 6}))
    girder = build_span(decoupled_case.replace({"track.kind": "none"}))
    for comp, g in ((pier, "pier"), (girder, "girder")):
        a, b = coef[g]
        K, M, C = comp.K.toarray(), comp.M.toarray(), comp.C.toarray()
        R = a * M + b * K
        assert np.allclose(C, R, rtol=0, atol=1e-12 * np.abs(R).max()), g
        lam, phi = sla.eigh(K, M)
        w = np.sqrt(lam)
        c = np.einsum("ij,ij->j", phi, C @ phi)
        assert np.allclose(c / (2 * w), zeta_of(a, b, w), rtol=1e-9), g
        wc = math.sqrt(a / b)
        assert np.sum(w < wc) >= 1 and np.sum(w > wc) >= 2, (g, w[:4] / wc)


# ------------------------------------------------------------------ 2. Rayleigh, free decay


def prony(y: np.ndarray) -> complex:
    """The discrete eigenvalue z (Im z > 0) of a sampled single damped mode: least-squares
    fit of y_{k+1} = p y_k − r y_{k−1} (exact for y_k = Re(A z^k)), z² − p z + r = 0."""
    A = np.column_stack([y[1:-1], -y[:-2]])
    (p, r), *_ = np.linalg.lstsq(A, y[2:], rcond=None)
    return complex(p / 2, math.sqrt(max(4 * r - p * p, 0.0)) / 2)


def trapezoidal_decay(zeta: float, omega: float, h: float) -> tuple[complex, float]:
    """Average-acceleration Newmark on a linear system is the trapezoidal rule on (u, v):
    a mode with eigenvalue λ = ω(−ζ + i√(1 − ζ²)) advances by z = (1 + hλ/2)/(1 − hλ/2) per
    step.  Returns z and the bound ε on |log(z)/(hλ) − 1| = |artanh(x)/x − 1|, x = hλ/2:
    ε ≤ |x|²/3 / (1 − |x|²) = (hω)²/12 / (1 − (hω)²/4)."""
    lam = omega * complex(-zeta, math.sqrt(1 - zeta * zeta))
    z = (1 + h * lam / 2) / (1 - h * lam / 2)
    x2 = (h * omega / 2) ** 2
    return z, x2 / 3 / (1 - x2)


@pytest.mark.parametrize("member", ["girder", "rail", "slab"])
def test_free_decay_of_a_member_mode_matches_its_rayleigh_ratio(decoupled_case,
                                                                decoupled_unreduced, member):
    """Release the unreduced decoupled span from the member's first flexible mode above its
    lower band frequency and integrate with Newmark (average acceleration), h = T/200, over
    6 periods.  The measured discrete eigenvalue (Prony fit of the modal coordinate) is the
    trapezoidal map of λ(ζ(ω), ω), and the measured ζ_h = −Re λ_h/|λ_h| (λ_h = log z / h)
    and log decrement 2πζ_h/√(1 − ζ_h²) match the Rayleigh formula within the integrator's
    error: |λ_h/λ − 1| ≤ ε = (hω)²/12/(1 − (hω)²/4) moves arg λ by ≤ asin ε, so
    |ζ_h − ζ| ≤ asin ε and |ω_h/ω − 1| ≤ ε."""
    S = decoupled_unreduced
    case = decoupled_case
    a, b = member_coefficients(case)[member]
    band = case.bridge.rayleigh_band_hz if member == "girder" else case.track.rayleigh_band_hz
    omega, phi = decoupled_modes(S)
    names, frac = member_fractions(S, phi)
    mine = frac[names.index(member)] > 1 - 1e-6
    k = int(np.flatnonzero(mine & (omega > 2 * math.pi * band[0]))[0])
    w = omega[k]
    zeta = zeta_of(a, b, w)
    h = 2 * math.pi / w / 200
    n = 1200
    M = S.M
    u0 = 1e-3 * phi[:, k]
    out = integrate_lti(M, S.C, S.K, np.zeros((n + 1, S.n_dofs)), h, n, u0, np.zeros_like(u0))
    y = out.u @ (M @ phi[:, k])                      # modal coordinate (Φᵀ M Φ = I)
    assert y[0] == pytest.approx(1e-3, rel=1e-9)
    z = prony(y)
    z_ref, eps = trapezoidal_decay(zeta, w, h)
    assert abs(z - z_ref) < 1e-9, (z, z_ref)      # |z| ≈ 1: round-off and leakage
    lam_h = np.log(z) / h
    zeta_h = -lam_h.real / abs(lam_h)
    assert abs(zeta_h - zeta) <= math.asin(eps), (zeta_h, zeta, eps)
    assert abs(abs(lam_h) / w - 1) <= eps
    delta_h = 2 * math.pi * zeta_h / math.sqrt(1 - zeta_h ** 2)
    delta = 2 * math.pi * zeta / math.sqrt(1 - zeta ** 2)
    assert delta_h == pytest.approx(delta, rel=2 * math.asin(eps) / zeta)
    # the decay is visible: 6 periods reduce the amplitude by e^{-6δ}
    # (a sampled peak lies within h/2 of the true one: amplitude error ≤ (ωh/2)²/2 each)
    peaks = np.abs(y[:-1]).reshape(6, 200).max(1)
    tol = (w * h) ** 2 / 4 + 2 * math.pi * math.asin(eps) / (1 - zeta ** 2) ** 1.5
    assert np.allclose(np.log(peaks[:-1] / peaks[1:]), delta, rtol=0, atol=tol)


# ------------------------------------------------------------------ 3. discrete dashpots

#: Rayleigh off, every dashpot and spring distinct, so that a value on the wrong connector
#: (or direction) changes the dissipation of some rigid motion below.
DASHPOTS = {
    "bridge.n_spans": 1, "bridge.span_length": 10.0, "bridge.girder_elements": 4,
    "approach.segment_length": 5.0, "track.fastener_spacing": 1.25,
    "track.rail_damping_ratio": 0.0, "track.slab_damping_ratio": 0.0,
    "bridge.damping_ratio": 0.0, "bridge.pier_damping_ratio": 0.0,
    "track.fastener_stiffness_z": 5.0e7, "track.fastener_damping_z": 3.1e4,
    "track.fastener_stiffness_y": 3.0e7, "track.fastener_damping_y": 1.7e4,
    "track.fastener_stiffness_roll": 2.8e5,
    "track.cam_stiffness_z": 1.5e9, "track.cam_damping_z": 8.3e4,
    "track.cam_stiffness_y": 1.1e9, "track.cam_damping_y": 5.9e4,
    "bridge.bearing_stiffness_z": 3.0e9, "bridge.bearing_damping_z": 1.1e6,
    "bridge.bearing_stiffness_y": 1.5e9, "bridge.bearing_damping_y": 0.7e6,
}


def rigid_motion(comp, moves: dict) -> np.ndarray:
    """Nodal vector of rigid motions: {member: {dof: value}} on every node of the member
    (a uniform translation, or a uniform rotation about the member's own axis)."""
    v = np.zeros(comp.n_dofs)
    member = comp.dof_members()
    dof = comp.dof_names()
    for name, d in moves.items():
        for which, val in d.items():
            v[(member == name) & (dof == which)] = val
    return v


def test_connector_dissipation_of_rigid_motions_uses_the_case_values():
    """vᵀCv of a rigid motion (Rayleigh off) is Σ c (n·Δv)² over the connectors it strains;
    vᵀKv the same with k (a rigid motion does not bend a beam).  A point at offset
    (0, d_y, d_z) from a member axis rotating at rx = 1 moves by (0, −d_z, d_y)."""
    case = load_case(overrides=DASHPOTS)
    t, b = case.track, case.bridge
    lv = levels(case)
    g = t.rail_half_gauge
    foot = lv.rail - lv.fastener                     # rail axis above the fastener
    dz_s = lv.fastener - lv.slab                     # fastener above the slab axis
    half = t.slab_thickness / 2                      # mortar below the slab axis
    ring = {"z": (t.fastener_damping_z, t.fastener_stiffness_z),
            "y": (t.fastener_damping_y, t.fastener_stiffness_y)}
    cam = {"z": (t.cam_damping_z, t.cam_stiffness_z), "y": (t.cam_damping_y, t.cam_stiffness_y)}
    brg = {"z": (b.bearing_damping_z, b.bearing_stiffness_z),
           "y": (b.bearing_damping_y, b.bearing_stiffness_y)}
    roll_k = t.fastener_stiffness_roll

    def both(terms):
        """(Σ c s², Σ k s²) of [(table, direction, count × s²)]."""
        return (sum(tab[d][0] * w for tab, d, w in terms),
                sum(tab[d][1] * w for tab, d, w in terms))

    approach = build_approach(case)
    L = approach.length
    n_f = round(L / t.fastener_spacing)
    cases = [
        ({"rail_left": {"uz": 1.0}}, both([(ring, "z", n_f)])),
        ({"rail_right": {"uy": 1.0}}, both([(ring, "y", n_f)])),
        ({"rail_left": {"rx": 1.0}}, (ring["y"][0] * n_f * foot**2,
                                      ring["y"][1] * n_f * foot**2 + roll_k * n_f)),
        ({"slab": {"uz": 1.0}}, both([(ring, "z", 2 * n_f), (cam, "z", 2 * L)])),
        ({"slab": {"uy": 1.0}}, both([(ring, "y", 2 * n_f), (cam, "y", 2 * L)])),
        ({"slab": {"rx": 1.0}}, (lambda c, k: (c, k + 2 * n_f * roll_k))(*both([
            (ring, "z", 2 * n_f * g**2), (ring, "y", 2 * n_f * dz_s**2),
            (cam, "z", 2 * L * g**2), (cam, "y", 2 * L * half**2)]))),
        # rails moving with the slab: the fasteners are not strained, only the mortar
        ({"slab": {"uz": 1.0}, "rail_left": {"uz": 1.0}, "rail_right": {"uz": 1.0}},
         both([(cam, "z", 2 * L)])),
    ]
    for moves, (c_ref, k_ref) in cases:
        v = rigid_motion(approach, moves)
        assert v @ (approach.C @ v) == pytest.approx(c_ref, rel=1e-10), ("approach", moves)
        assert v @ (approach.K @ v) == pytest.approx(k_ref, rel=1e-9), ("approach", moves)

    span = build_span(case)
    L = span.length
    e = b.bearing_spacing / 2
    gb = b.girder_bottom                             # bearings below the girder axis
    cam_z = lv.cam                                   # mortar above the girder axis
    cases = [
        ({"girder": {"uz": 1.0}}, both([(brg, "z", 4), (cam, "z", 2 * L)])),
        ({"girder": {"uy": 1.0}}, both([(brg, "y", 4), (cam, "y", 2 * L)])),
        ({"girder": {"rx": 1.0}}, both([(brg, "z", 4 * e**2), (brg, "y", 4 * gb**2),
                                        (cam, "z", 2 * L * g**2),
                                        (cam, "y", 2 * L * cam_z**2)])),
        ({"support_start": {"uz": 1.0}}, both([(brg, "z", 2)])),
        # the whole deck (girder, slab, rails) on its bearings: only the bearings work
        ({m: {"uz": 1.0} for m in ("girder", "slab", "rail_left", "rail_right")},
         both([(brg, "z", 4)])),
    ]
    for moves, (c_ref, k_ref) in cases:
        v = rigid_motion(span, moves)
        assert v @ (span.C @ v) == pytest.approx(c_ref, rel=1e-10), ("span", moves)
        assert v @ (span.K @ v) == pytest.approx(k_ref, rel=1e-9), ("span", moves)


def free_decay_zeta(M, C, K, u0, mode, omega):
    """(ζ_h, |λ_h|, asin ε) of a Newmark free decay from u0 read on the coordinate
    ``mode @ u``: h = 2π/(200 ω) with ω the undamped frequency |λ|, 4 periods; ε as in
    :func:`trapezoidal_decay`."""
    h = 2 * math.pi / omega / 200
    n = 800
    out = integrate_lti(M, C, K, np.zeros((n + 1, len(u0))), h, n, u0, np.zeros_like(u0))
    lam_h = np.log(prony(out.u @ mode)) / h
    eps = trapezoidal_decay(0.0, omega, h)[1]
    return -lam_h.real / abs(lam_h), abs(lam_h), math.asin(eps)


def test_dashpot_under_a_mass_and_rigid_body_on_two_dashpots():
    """add_spring: a mass m on k, c to the ground has C = [c] and decays at
    ζ = c/(2√(km)); a rigid body (m, J) on two such connectors at y = ±e (a girder end on
    its bearings) bounces with 2k, 2c, m and rolls with 2ke², 2ce², J."""
    m, k, c = 2.0e3, 4.0e7, 1.2e4
    asm = Assembler()
    node = Node("mass", (0.0, 0.0, 0.0), asm.add_dofs("mass", 1, ("uz",)))
    asm.add("M", node.node_dof[0, 2:3], np.array([[m]]))
    add_spring(asm, None, (node, 0.0, (0.0, 0.0, 0.0)), "z", k, c)
    K, M, C = asm.matrices()
    assert C.toarray() == pytest.approx(np.array([[c]]), rel=1e-15)
    wn = math.sqrt(k / m)
    zh, wh, tol = free_decay_zeta(M, C, K, np.array([1e-3]), np.array([1.0]), wn)
    zeta = c / (2 * math.sqrt(k * m))
    assert abs(zh - zeta) <= tol and abs(wh / wn - 1) <= tol, (zh, zeta, tol)

    J, e = 3.0e2, 2.2
    asm = Assembler()
    node = Node("body", (0.0, 0.0, 0.0), asm.add_dofs("body", 1, ("uz", "rx")))
    d = node.node_dof[0, [2, 3]]
    asm.add("M", d, np.diag([m, J]))
    for y in (e, -e):
        add_spring(asm, None, (node, 0.0, (0.0, y, 0.0)), "z", k, c)
    K, M, C = asm.matrices()
    assert np.allclose(C.toarray(), np.diag([2 * c, 2 * c * e**2]), rtol=1e-14, atol=0)
    for i, (kk, cc, mm) in enumerate(((2 * k, 2 * c, m), (2 * k * e**2, 2 * c * e**2, J))):
        zeta = cc / (2 * math.sqrt(kk * mm))
        wn = math.sqrt(kk / mm)
        unit = np.eye(2)[i]
        zh, wh, tol = free_decay_zeta(M, C, K, 1e-3 * unit, unit, wn)
        assert abs(zh - zeta) <= tol and abs(wh / wn - 1) <= tol, (i, zh, zeta, tol)


def test_beam_on_a_damped_layer_is_a_winkler_foundation():
    """add_layer under a free beam (uz, ry): with consistent (Hermite) mass and the exactly
    integrated layer, K_layer = (k/m) M and C_layer = (c/m) M, so every vertical mode has
    ω² = ω_b² + k/m (ω_b: the beam alone) and modal damping c/m, ζ = c/(2mω); the rigid
    bounce decays at ζ = c/(2√(km))."""
    m, EI, k, c, L = 1.2e3, 5.0e7, 1.5e9, 8.3e4, 6.0
    sec = Section(3.6e10, 1.5e10, 0.0, EI / 3.6e10, 0.2, 6e-3, m, 654.0)

    def beam(with_layer):
        asm = Assembler()
        s = np.array([0.0, 1.0, 2.5, 4.0, 6.0])      # unequal elements on purpose
        table = asm.add_dofs("beam", len(s), ("uz", "ry"))
        member = Member("beam", s, (0.0, 0.0, 0.0), False, sec, table)
        asm.add_member(member)
        if with_layer:
            add_layer(asm, (member, (0.0, 0.0, 0.0)), None, "z", k, c)
        return [A.toarray() for A in asm.matrices()]

    K, M, C = beam(True)
    Kb, Mb, _ = beam(False)
    assert np.allclose(C, c / m * M, rtol=0, atol=1e-12 * c / m * np.abs(M).max())
    assert np.allclose(K - Kb, k / m * M, rtol=0, atol=1e-12 * k / m * np.abs(M).max())
    lam, phi = sla.eigh(K, M)
    lam_b = sla.eigh(Kb, Mb, eigvals_only=True)
    assert np.allclose(lam, lam_b + k / m, rtol=1e-9)
    w = np.sqrt(lam)
    zeta = np.einsum("ij,ij->j", phi, C @ phi) / (2 * w)
    assert np.allclose(zeta, c / (2 * m * w), rtol=1e-9)
    # bounce: uniform uz, total stiffness kL, damping cL, mass mL
    v = np.zeros(len(M))
    v[::2] = 1.0
    assert v @ C @ v == pytest.approx(c * L, rel=1e-12)
    assert v @ M @ v == pytest.approx(m * L, rel=1e-12)
    zh, wh, tol = free_decay_zeta(M, C, K, 1e-3 * v, M @ v / (m * L), math.sqrt(k / m))
    assert abs(zh - c / (2 * math.sqrt(k * m))) <= tol, (zh, c / (2 * math.sqrt(k * m)), tol)
    assert abs(wh / math.sqrt(k / m) - 1) <= tol
