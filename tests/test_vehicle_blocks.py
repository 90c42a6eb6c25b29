"""The vehicle-side operator by car blocks (modaltsb.solvers.system.VehicleOperator)
against the fourteen dense products it replaces."""

import dataclasses

import numpy as np

import modaltsb.solvers.deterministic as det
import modaltsb.solvers.system as system
from modaltsb.case import load_case

from cases import ONE_SPAN

#: Three cars on the one-span case: three blocks of 16 inputs and 23 DOFs.
CASE = {**ONE_SPAN, "train.cars": ["motor", "trailer", "motor"],
        "approach.length_before": 90.0, "analysis.duration": 0.2}


def _dense(model, parts, a_v):
    """(ρ, h) by the dense blocks of the coupled model."""
    names = list(zip(system._RAIL_ROWS, system._VEHICLE_ROWS))
    rho = sum(getattr(model, r) @ x for (r, _), x in zip(names, parts + (a_v,)))
    h = sum(getattr(model, q) @ x for (_, q), x in zip(names, parts + (a_v,)))
    return rho, h


def test_the_car_blocks_equal_the_dense_products():
    """Three cars: ρ and h of the blocked operator equal the dense products to round-off
    (1e-14 of their max), for real and complex columns, with and without q̈_v; the
    residual's vehicle terms and the rail force equal their dense forms."""
    model = det.setup(load_case(overrides=CASE)).model
    op = model.vehicle_blocks
    assert (op.n_b, op.w_r, op.w_v) == (3, 16, 23)
    rng = np.random.default_rng(7)
    for k, cplx in ((1, False), (9, False), (9, True)):
        def draw(n):
            x = rng.standard_normal((n, k))
            return x + 1j * rng.standard_normal((n, k)) if cplx else x
        parts = tuple(draw(model.n_r) for _ in range(4)) + tuple(draw(model.n_v)
                                                              for _ in range(2))
        a_v = draw(model.n_v)
        rho, h = op.apply(parts, a_v)
        rho_d, h_d = _dense(model, parts, a_v)
        assert np.abs(rho - rho_d).max() <= 1e-14 * np.abs(rho_d).max()
        assert np.abs(h - h_d).max() <= 1e-14 * np.abs(h_d).max()
        rho0, h0 = op.apply(parts)
        rho0_d, h0_d = _dense(model, parts, np.zeros_like(a_v))
        assert np.abs(rho0 - rho0_d).max() <= 1e-14 * np.abs(rho0_d).max()
        assert np.abs(h0 - h0_d).max() <= 1e-14 * np.abs(h0_d).max()
        rail, none = op.apply(parts, a_v, rail_only=True)
        assert none is None and np.array_equal(rail, rho)
        gamma = np.ones(k)
        blocked = (system.vehicle_terms(model, gamma, *parts[:4], 0.5, 0.7, 1.0, a_v,
                                        *parts[4:]),
                   system.rail_force(model, gamma, parts[5], parts[4], a_v, parts[3],
                                     parts[1], parts[0], parts[2]))
        model.__dict__["vehicle_blocks"] = None              # the dense forms
        dense = (system.vehicle_terms(model, gamma, *parts[:4], 0.5, 0.7, 1.0, a_v,
                                      *parts[4:]),
                 system.rail_force(model, gamma, parts[5], parts[4], a_v, parts[3],
                                   parts[1], parts[0], parts[2]))
        model.__dict__["vehicle_blocks"] = op
        for got, want in zip((*blocked[0], blocked[1]), (*dense[0], dense[1])):
            assert np.abs(got - want).max() <= 1e-14 * np.abs(want).max()


def test_one_car_or_unequal_cars_keep_the_dense_products():
    """One car is a single block, cars of unequal sizes are not a stack of equal blocks,
    and equal cars with interleaved inputs are not numbered car by car: all keep the
    dense products (no operator)."""
    one = det.setup(load_case(overrides={**ONE_SPAN, "analysis.duration": 0.2})).model
    assert one.vehicle_blocks is None
    model = det.setup(load_case(overrides=CASE)).model
    n_r = model.n_r
    keep = np.r_[0:n_r - 1]                        # drop the last car's last input
    cut = dataclasses.replace(
        model, x0=model.x0[keep], f_r=model.f_r[keep],
        **{name: getattr(model, name)[np.ix_(keep, keep)]
           for name in ("M_rr", "C_rr", "C_re", "K_rr")},
        **{name: getattr(model, name)[keep] for name in ("M_rq", "C_rq", "K_rq")},
        **{name: getattr(model, name)[:, keep] for name in ("M_qr", "C_qr", "C_qe",
                                                             "K_qr")})
    assert system.vehicle_operator(cut) is None
    # equal cars whose inputs are not numbered car by car (two cars' inputs interleaved)
    p = np.arange(n_r)
    p[:32] = np.arange(32).reshape(2, 16).T.reshape(-1)
    mixed = dataclasses.replace(
        model, x0=model.x0[p], f_r=model.f_r[p],
        **{name: getattr(model, name)[np.ix_(p, p)]
           for name in ("M_rr", "C_rr", "C_re", "K_rr")},
        **{name: getattr(model, name)[p] for name in ("M_rq", "C_rq", "K_rq")},
        **{name: getattr(model, name)[:, p] for name in ("M_qr", "C_qr", "C_qe", "K_qr")})
    assert system.vehicle_operator(mixed) is None


def test_the_contact_system_by_car_blocks_equals_the_dense_one():
    """Three cars: the contact system's vehicle side by car blocks (S_v⁻¹ from each car's
    inverse, Y and S_v⁻¹ W by blocks) gives the contact unknowns μ and the vehicle
    accelerations of the dense LU and products to 1e-12 of their max, with a step's
    weights, the static start's and the initial acceleration's; a train without equal
    car blocks keeps the dense ones."""
    model = det.setup(load_case(overrides=CASE)).model
    rng = np.random.default_rng(5)
    n_r = model.n_r
    G = 1e-9 * rng.standard_normal((3 * n_r, n_r))
    # a step's weights, the static start's (K alone, no convective terms) and a_0's (M)
    for weights in ((1.0, 2.5e-4, 6.25e-8), (0.0, 0.0, 1.0, False), (1.0, 0.0, 0.0)):
        ops = system.small_ops(model, *weights)
        assert [c.shape for c in ops.cars] == [(3, 16, 23), (3, 23, 23), (3, 23, 48)]
        dense = dataclasses.replace(ops, cars=None)
        p0 = 1e-4 * rng.standard_normal((3 * n_r, 9))
        g_v = 1e4 * rng.standard_normal((model.n_v, 9))
        got = system.contact_solve(model, ops, G, p0, g_v)
        want = system.contact_solve(model, dense, G, p0, g_v)
        for x, y in zip(got, want):
            assert np.abs(x - y).max() <= 1e-12 * np.abs(y).max(), weights
    one = det.setup(load_case(overrides={**ONE_SPAN, "analysis.duration": 0.2})).model
    assert system.small_ops(one, 1.0, 2.5e-4, 6.25e-8).cars is None
