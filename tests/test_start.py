"""The start of a run: the settle before t = 0 and wheels read exactly at rail nodes
(docs/solver.md, "Start and end").

The references are the model's own invariances: the track is the same every fastener bay,
so a train started whole bays further back must give the same forces at the same places
once its start has settled; a wheel 1e-13 m either side of a node is at the node.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import modaltsb
from modaltsb.solvers.deterministic import setup

#: One trailer at 300 km/h on the approach of one 10 m span (slab track, the default
#: 0.625 m fasteners, Δt = 0.5 ms): v Δt = 0.625 m / 15, so a shift of 2.5 m is 60 whole
#: steps and four bays.
START = {"bridge.n_spans": 1, "bridge.span_length": 10.0, "bridge.girder_elements": 4,
         "approach.length_before": 50.0, "approach.length_after": 10.0,
         "approach.segment_length": 10.0, "train.cars": ["trailer"],
         "analysis.speed_kmh": 300.0, "analysis.dt": 5e-4, "analysis.run_in": 1.0,
         "analysis.duration": 0.15}
SHIFT_M, SHIFT_STEPS = 2.5, 60


def _forces(settle: float, shift: float = 0.0) -> np.ndarray:
    """wheel_force_z (wheelset, side, time) from the instant the leading axle is at x = -1 m
    (the shifted run: its record from step SHIFT_STEPS on)."""
    v = 300.0 / 3.6
    case = modaltsb.load_case(overrides={
        **START, "analysis.settle_time": settle, "analysis.run_in": 1.0 + shift,
        "analysis.duration": START["analysis.duration"] + shift / v})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        P = modaltsb.run(case).wheel_force_z.values
    skip = SHIFT_STEPS if shift else 0
    return P[..., skip:skip + int(round(START["analysis.duration"] / 5e-4)) + 1]


def test_a_start_whole_bays_earlier_gives_the_same_forces_once_settled():
    """With the default settle (0.2 s), the wheel forces of a train started 2.5 m (four
    fastener bays, 60 steps) earlier equal those of the first run at the same places: the
    start from the static equilibrium has settled to the moving one by t = 0.  What is
    left is the slow transient of the car body and bogies (9e-6 of the wheel load,
    measured; 3e-4 after 0.1 s); the bound 1e-4 P sits between it and the settle-free
    start's 1-3 % of P (the wheel on the rail-on-pad modes, 300-500 Hz), which the same
    comparison shows with settle_time = 0."""
    settle = modaltsb.load_case().analysis.settle_time
    assert settle == 0.2
    P0 = float(np.abs(_forces(settle)).mean())
    settled = np.abs(_forces(settle) - _forces(settle, SHIFT_M)).max() / P0
    assert settled < 1e-4
    raw = np.abs(_forces(0.0) - _forces(0.0, SHIFT_M)).max() / P0
    assert raw > 1e-2
    assert raw > 100 * settled


def test_a_wheel_at_a_node_reads_the_node_whatever_the_rounding():
    """x = node ± 1e-13 m (the rounding of x0 + v t) gives the rows B, B′, B″ of the node
    itself, read from the element that starts there.  Cubic Hermite elements are C¹, so
    B and B′ agree either side anyway, but B″ (the curvature, in the wheel's convective
    acceleration v² B″ u) jumps at a node: without this, a wheel landing on a node picked
    a side by rounding, and a train started whole bays further back differed by 0.2 % of
    the wheel load at the bridge's first node (docs/solver.md)."""
    case = modaltsb.load_case(overrides={**START, "analysis.settle_time": 0.0})
    model = setup(case).model
    x = model.x0 - model.x0[0]           # the leading wheelset on the abutment's node x = 0
    n_r = len(x)
    on = np.flatnonzero(x == 0.0)        # its inputs (the other wheels lie between nodes)
    rows_of = np.concatenate([on, n_r + on, 2 * n_r + on])     # B, B′, B″ of those inputs
    rows = [np.asarray(model.reader.at(x + d).Bh.todense())[rows_of]
            for d in (-1e-13, 0.0, 1e-13)]
    assert on.size == 4
    assert np.array_equal(rows[0], rows[1]) and np.array_equal(rows[2], rows[1])
    # the curvature rows of the elements either side of the node do differ
    left = np.asarray(model.reader.at(x - 1e-6).Bh.todense())[2 * n_r + on]
    right = rows[1][2 * on.size:]
    assert np.abs(left - right).max() > 1e-3 * np.abs(right).max()


def test_pem_columns_at_rest_before_the_irregular_zone_skip_the_settle():
    """The irregular zone begins 2 m ahead of the leading wheel (irregularity.start =
    "auto"), so the pseudo columns are at rest until t = 0 and only the block with the
    mean integrates the settle: σ of the linear responses is the same to round-off with
    and without the settle, while the mean changes at the start."""
    random = {**START, "analysis.method": "pem", "analysis.workers": 1,
              "analysis.duration": 0.05, "irregularity.components": ["vertical"],
              "irregularity.n_wavenumbers": 6, "irregularity.grid": "log_wavelength",
              "irregularity.taper_length": 3.0}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = modaltsb.run(modaltsb.load_case(overrides={**random,
                                                       "analysis.settle_time": 0.2}))
        b = modaltsb.run(modaltsb.load_case(overrides={**random,
                                                       "analysis.settle_time": 0.0}))
    for r in ("wheel_force_z", "rail_disp_z", "girder_disp_z", "carbody_acc_z"):
        s = a[f"{r}_std"].values
        np.testing.assert_allclose(s, b[f"{r}_std"].values, rtol=0, atol=1e-9 * s.max())
        assert s.max() > 0
    mean_change = np.abs(a.wheel_force_z - b.wheel_force_z).max()        # the means
    assert float(mean_change) > 1e-3 * float(np.abs(b.wheel_force_z).max())


@pytest.mark.parametrize("settle", [0.0, 0.2])
def test_the_record_starts_at_t0_whatever_the_settle(settle):
    """The time axis is 0 … duration in steps of Δt with or without the settle; the
    steps before t = 0 are counted in the setup, not recorded."""
    case = modaltsb.load_case(overrides={**START, "analysis.settle_time": settle})
    rs = setup(case)
    assert rs.n_settle == round(settle / 5e-4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t = modaltsb.run(case).time.values
    np.testing.assert_allclose(t, np.arange(rs.n_steps + 1) * 5e-4, rtol=0, atol=1e-12)


def test_moving_loads_off_the_bridge_before_t0_need_no_settle():
    """Axle loads on rigid ground before t = 0 (track.kind = "none", the bridge starts at
    x = 0 ahead of the leading load) leave the structure at rest until then: the run with
    the settle is the run without it, number for number."""
    base = {"track.kind": "none", "bridge.n_spans": 1, "bridge.girder_elements": 8,
            "bridge.supports": "rigid", "train.cars": ["hslm_a1"], "analysis.dt": 1e-3,
            "analysis.duration": 0.2}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        a = modaltsb.run(modaltsb.load_case(overrides={**base, "analysis.settle_time": 0.2}))
        b = modaltsb.run(modaltsb.load_case(overrides={**base, "analysis.settle_time": 0.0}))
    for r in ("girder_disp_z", "girder_acc_z"):
        assert np.array_equal(a[r].values, b[r].values)
        assert np.abs(a[r].values).max() > 0


def test_the_estimate_counts_the_settle_steps_the_run_integrates():
    """``modaltsb describe`` (the estimate) counts the steps before t = 0 where the run
    integrates them: the default case's 0.2 s at 0.5 ms, axle loads on slab track; none for
    axle loads standing before the bridge on rigid ground.  The run's own count agrees, and
    PEM's time grows when every block settles (a wheel in the irregular zone before t = 0)
    against the block with the mean alone."""
    from modaltsb.estimate import estimate
    from modaltsb.solvers.moving_load import is_moving_load
    assert estimate(modaltsb.load_case()).n_settle == 400
    hslm = {**START, "train.cars": ["hslm_a1"], "approach.length_before": 450.0,
            "analysis.duration": 0.05}
    on_slab = modaltsb.load_case(overrides=hslm)
    rs = setup(on_slab)
    assert is_moving_load(rs.model)
    assert estimate(on_slab).n_settle == rs.n_settle == 400
    loose = modaltsb.load_case(overrides={**hslm, "track.kind": "none",
                                          "bridge.supports": "rigid"})
    assert estimate(loose).n_settle == 0
    pem = {**START, "analysis.method": "pem", "analysis.workers": 1,
           "analysis.block_memory_mb": 1.0}
    late = estimate(modaltsb.load_case(overrides=pem))
    early = estimate(modaltsb.load_case(overrides={**pem, "irregularity.start": -60.0}))
    assert late.n_blocks > 1
    assert early.time_parts["time steps"] > late.time_parts["time steps"]
