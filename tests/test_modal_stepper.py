"""The diagonal-modal fast path equals the general stepper on the same modal model."""

import dataclasses

import numpy as np
import pytest

import modaltsb
from modaltsb.solvers.coupled import Excitation, integrate
from modaltsb.solvers.deterministic import setup
from modaltsb.solvers.modal import integrate_modal, is_diagonal_modal
from modaltsb.solvers.newmark import Scheme

TINY = {
    "bridge.n_spans": 1, "bridge.span_length": 10.0, "bridge.girder_elements": 4,
    "approach.length_before": 30.0, "approach.length_after": 10.0,
    "approach.segment_length": 10.0, "track.fastener_spacing": 1.25,
    "train.cars": ["trailer"], "analysis.run_in": 1.0, "analysis.speed_kmh": 200.0,
    "analysis.dt": 1e-3, "analysis.duration": 0.05, "reduction.cutoff_hz": 200.0,
    "reduction.system_modes": "truncated", "reduction.system_cutoff_hz": 1000.0,
    "reduction.system_damping": "diagonal",
}


def _records(model, exc, rs, scheme, fn):
    recs = []
    fn(model, exc, rs.dt, rs.n_steps, scheme, recs.append)
    return recs


def _irregularity(x):
    """A smooth deterministic profile on every input, three columns (one zero)."""
    w = np.array([0.0, 2 * np.pi / 3.0, 2 * np.pi / 7.0])
    a = np.array([0.0, 1e-3, 5e-4])
    arg = np.outer(x, w)
    return a * np.sin(arg), a * w * np.cos(arg), -a * w * w * np.sin(arg)


@pytest.mark.parametrize("scheme", [Scheme.newmark(), Scheme.generalized_alpha(0.8)],
                         ids=["newmark", "generalized-alpha"])
def test_fast_path_equals_general_stepper(scheme):
    rs = setup(modaltsb.load_case(overrides=TINY))
    assert is_diagonal_modal(rs.model)
    # the same model through the general code: flag the (diagonal) damping as "full"
    general = dataclasses.replace(rs.model,
                                  modal=dataclasses.replace(rs.model.modal, damping="full"))
    assert not is_diagonal_modal(general)
    exc = Excitation(np.array([1.0, 0.0, 1.0]), _irregularity)
    fast = _records(rs.model, exc, rs, scheme, integrate_modal)
    ref = _records(general, exc, rs, scheme, integrate)
    assert len(fast) == len(ref) == rs.n_steps + 1
    for f, r in zip(fast, ref):
        for name in ("u_s", "v_s", "a_s", "u_v", "v_v", "a_v", "r", "r_dot", "r_ddot", "F_r"):
            a, b = getattr(f, name), getattr(r, name)
            scale = max(float(np.abs(b).max()), 1e-300)
            assert float(np.abs(a - b).max()) <= 1e-9 * scale, (name, f.t)


def test_dispatch_and_refusal():
    rs = setup(modaltsb.load_case(overrides=TINY))
    recs = _records(rs.model, Excitation(np.ones(1)), rs, rs.scheme, integrate)
    direct = _records(rs.model, Excitation(np.ones(1)), rs, rs.scheme, integrate_modal)
    assert np.array_equal(recs[-1].F_r, direct[-1].F_r)
    general = dataclasses.replace(rs.model, modal=None)
    with pytest.raises(modaltsb.errors.SolverError, match="diagonal"):
        integrate_modal(general, Excitation(np.ones(1)), rs.dt, 1, rs.scheme, lambda r: None)


SLOW = {**TINY, "reduction.method": "none", "analysis.speed_kmh": 20.0,
        "analysis.check_stability": False, "reduction.system_cutoff_hz": 200.0}


def _rail_records(over):
    rs = setup(modaltsb.load_case(overrides={**SLOW, **over}))
    recs = []
    integrate(rs.model, Excitation(np.ones(1)), rs.dt, rs.n_steps, rs.scheme, recs.append)
    return rs, recs


def test_static_residual_restores_the_local_rail_flexibility():
    """Unreduced reference; 200 Hz of system modes drops the rail's bowl under the wheels
    (the contact displacements r are 25 % off at rest), the static residual R = K⁻¹ − ΦΛ⁻¹Φᵀ
    restores it: exact at the static start, and for a slow train (quasi-static) within the
    small dynamic transient of the start, vertical and lateral (the lateral inputs need the
    convective part of the elastic rail velocity)."""
    rs, ref = _rail_records({"reduction.system_modes": "none"})
    _, trunc = _rail_records({"reduction.system_residual": "none"})
    _, res = _rail_records({"reduction.system_residual": "static"})
    z = rs.input_dir == "Z"

    def err(recs, k, sel):
        return float(np.abs(recs[k].r[sel] - ref[k].r[sel]).max()
                     / np.abs(ref[k].r[sel]).max())

    assert err(res, 0, slice(None)) < 1e-10
    assert err(trunc, 0, slice(None)) > 0.2
    for k in range(1, len(ref)):
        for sel in (z, ~z):
            assert err(res, k, sel) < 1e-2 * err(trunc, k, sel) + 5e-3, k
    assert max(err(res, k, ~z) for k in range(len(ref))) < 2e-3
    # the wheel forces follow the same static rail: consistent with the reference
    assert float(np.abs(res[-1].F_r - ref[-1].F_r).max()) < 1e-2 * float(
        np.abs(ref[-1].F_r).max())


@pytest.mark.parametrize("over, key", [
    ({"reduction.system_damping": "full"}, "reduction.system_damping"),
    ({"analysis.integrator": "generalized_alpha"}, "analysis.integrator"),
])
def test_static_residual_refuses_what_it_cannot_do(over, key):
    case = modaltsb.load_case(overrides={**TINY, "reduction.system_residual": "static",
                                         **over})
    with pytest.raises(modaltsb.errors.CaseError, match=key):
        setup(case)
