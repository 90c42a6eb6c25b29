"""Shared fixtures: small but complete cases built from the default one."""

import os

# The solvers do many small dense solves per time step; on this 2-core machine threaded
# BLAS makes them ~100× slower under load (measured), so the tests run single-threaded.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import pytest  # noqa: E402

from modaltsb.case import load_case  # noqa: E402

SMALL = {
    "bridge.n_spans": 2,
    "bridge.span_length": 10.0,
    "bridge.girder_elements": 4,
    "bridge.pier_elements": 2,
    "approach.length_before": 5.0,
    "approach.length_after": 5.0,
    "approach.segment_length": 5.0,
    "track.fastener_spacing": 1.25,
    "reduction.method": "craig_bampton",     # the reduction tests reduce this case
}


@pytest.fixture
def small_case():
    """Two 10 m spans on one pier, 5 m approaches, coarse fasteners: every component kind."""
    return load_case(overrides=SMALL)
