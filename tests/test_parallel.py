"""Blocks in worker processes: results in order, errors raised in the caller, progress."""

import os
import time

import numpy as np
import pytest

from modaltsb.errors import SolverError
from modaltsb.solvers.parallel import columns_for_workers, map_blocks


def _square_block(i, step):
    for n in range(1, 6):
        if step is not None:
            step(n, 5)
    return i * i, os.getpid()


def test_results_in_block_order_from_other_processes():
    seen = []
    out = map_blocks(_square_block, 5, 5, workers=2,
                     progress=lambda n, total: seen.append((n, total)))
    assert [r[0] for r in out] == [0, 1, 4, 9, 16]
    assert os.getpid() not in {r[1] for r in out}
    assert seen[-1] == (25, 25) and all(t == 25 for _, t in seen)
    here = map_blocks(_square_block, 5, 5, workers=1)
    assert [r[0] for r in here] == [0, 1, 4, 9, 16] and {r[1] for r in here} == {os.getpid()}


def test_a_failing_block_raises_its_error_in_the_caller():
    data = np.arange(4.0)             # inherited by the forked workers, not pickled

    def fn(i, step):
        if i == 2:
            raise SolverError(f"non-finite state in block {i} ({data[i]})")
        return data[i]

    with pytest.raises(SolverError, match=r"block 2 \(2.0\)"):
        map_blocks(fn, 4, 1, workers=2)


def test_a_failing_block_does_not_wait_for_the_others():
    def fn(i, step):
        if i == 0:
            time.sleep(120.0)
        raise SolverError("block 1 failed")

    t0 = time.perf_counter()
    with pytest.raises(SolverError, match="block 1 failed"):
        map_blocks(fn, 2, 1, workers=2, poll_s=0.1)
    assert time.perf_counter() - t0 < 60.0


def test_every_worker_gets_a_block():
    assert columns_for_workers(800, 1000, 1) == 1000
    assert columns_for_workers(800, 1000, 2) == 400
    assert columns_for_workers(801, 1000, 2) == 401
    assert columns_for_workers(800, 300, 2) == 300
    assert columns_for_workers(3, 300, 8) == 1


def test_workers_refused_without_fork_before_any_work(monkeypatch):
    import modaltsb
    from modaltsb.errors import CaseError
    from modaltsb.solvers import parallel

    monkeypatch.setattr(parallel.mp, "get_all_start_methods", lambda: ["spawn"])
    case = modaltsb.load_case(overrides={"analysis.method": "pem", "analysis.workers": 2})
    with pytest.raises(CaseError, match=r"analysis.workers = 2: .*fork"):
        modaltsb.run(case)            # the default bridge: refused before the setup
    parallel.check_workers(1)         # one process needs no fork


def _slow_first(i, step):
    time.sleep(0.4 if i == 0 else 0.0)
    return 10 * i


def test_combine_folds_in_block_order_and_keeps_nothing():
    for workers in (1, 2):
        seen = []
        out = map_blocks(_slow_first, 4, 1, workers=workers, poll_s=0.05,
                         combine=lambda i, r: seen.append((i, r)))
        assert out == [] and seen == [(0, 0), (1, 10), (2, 20), (3, 30)], workers


def test_expected_maxima_in_workers_equal_each_response_alone():
    """expected_maxima cuts the responses' elements into pieces for the workers; every
    response's expected maxima equal expected_maximum on its elements alone, bit for bit,
    with one worker, two and more workers than pieces (forked), for elements of 0, 1 and 2
    dims and a response with no elements; a bad method is refused before any work."""
    from modaltsb.errors import CaseError
    from modaltsb.solvers.random_common import expected_maxima, expected_maximum
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 2.0, 801)
    stats = {}
    for name, shape in (("a", (5,)), ("b", (3, 2)), ("c", ()), ("none", (0,))):
        sig = 1.0 + rng.random(shape + (1,)) * np.exp(-(t - 1.0) ** 2)
        sd = 2 * np.pi * 8.0 * sig
        stats[name] = (rng.standard_normal(shape + (1,)) * np.sin(3 * t), sig ** 2, sd ** 2,
                       0.1 * sig * sd, 0.6 * sig * sd)
    for workers in (1, 2, 40):
        got = expected_maxima(t, stats, "vanmarcke", workers)
        assert set(got) == set(stats)
        for name, arrays in stats.items():
            ref = expected_maximum(t, *arrays, "vanmarcke")
            assert got[name].shape == ref.shape and np.array_equal(got[name], ref), name
    with pytest.raises(CaseError, match="peak_factor"):
        expected_maxima(t, {"none": stats["none"]}, "rice", 2)
