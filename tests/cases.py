"""Small cases shared by the tests (dotted overrides of the default case)."""

#: One 10 m span between short slab-track approaches, 1.25 m fasteners, one trailer at
#: 200 km/h, Δt = 1 ms: seconds per run, every structural part present.
ONE_SPAN = {
    "bridge.n_spans": 1, "bridge.span_length": 10.0, "bridge.girder_elements": 4,
    "approach.length_before": 40.0, "approach.length_after": 10.0,
    "approach.segment_length": 10.0, "track.fastener_spacing": 1.25,
    "train.cars": ["trailer"], "analysis.run_in": 1.0, "analysis.speed_kmh": 200.0,
    "analysis.dt": 1e-3,
    # the Craig-Bampton model explicitly: the tests built on this case compare it with the
    # unreduced one (the default case runs unreduced, docs/performance.md)
    "reduction.method": "craig_bampton",
}
