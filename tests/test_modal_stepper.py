"""The diagonal-modal fast path equals the general stepper on the same modal model."""

import dataclasses

import numpy as np
import pytest

import modaltsb
from modaltsb.solvers.coupled import Excitation, integrate
from modaltsb.solvers.deterministic import setup
from modaltsb.solvers.modal import integrate_modal, is_diagonal_modal
from modaltsb.solvers.newmark import Scheme

from cases import ONE_SPAN

TINY = {
    **ONE_SPAN, "analysis.duration": 0.05, "reduction.cutoff_hz": 200.0,
    "reduction.system_modes": "truncated", "reduction.system_cutoff_hz": 1000.0,
    "reduction.system_damping": "diagonal",
}


def _records(model, exc, rs, scheme, fn):
    """The records, copied (the arrays of a StepRecord are valid during the callback)."""
    recs = []
    fn(model, exc, rs.dt, rs.n_steps, scheme,
       lambda rec: recs.append(dataclasses.replace(rec, **{
           f.name: np.array(getattr(rec, f.name)) for f in dataclasses.fields(rec)
           if f.name != "t"})))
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
        "analysis.check_stability": False, "reduction.system_cutoff_hz": 200.0,
        "analysis.duration": 0.45}


def _rail_records(over):
    rs = setup(modaltsb.load_case(overrides={**SLOW, **over}))
    return rs, _records(rs.model, Excitation(np.ones(1)), rs, rs.scheme, integrate)


def _err(recs, ref, name, k, sel):
    a, b = getattr(recs[k], name)[sel], getattr(ref[k], name)[sel]
    return float(np.abs(a - b).max() / np.abs(b).max())


def test_static_residual_restores_the_local_rail_flexibility():
    """Unreduced reference; 200 Hz of system modes drops the rail's bowl under the wheels
    (the contact displacements r are 25 % off at rest), the static residual R = K⁻¹ − ΦΛ⁻¹Φᵀ
    restores it: exact at the static start (r and, with the bowl moving with its wheel,
    ṙ), and for a slow train (quasi-static) within the small dynamic transient of the
    start, vertical and lateral, over 450 steps (the dropping of passed rail DOFs runs
    twice).  The lateral forces need the convective part of the elastic rail velocity."""
    rs, ref = _rail_records({"reduction.system_modes": "none"})
    _, trunc = _rail_records({"reduction.system_residual": "none"})
    _, res = _rail_records({"reduction.system_residual": "static"})
    z = rs.input_dir == "Z"
    every = slice(None)
    assert _err(res, ref, "r", 0, every) < 1e-10
    assert _err(res, ref, "r_dot", 0, every) < 1e-10
    assert _err(trunc, ref, "r", 0, every) > 0.2
    for sel in (z, ~z):
        assert max(_err(res, ref, "r", k, sel) for k in range(len(ref))) < 2e-3
        assert max(_err(trunc, ref, "r", k, sel) for k in range(len(ref))) > 5e-2
    f_res = max(_err(res, ref, "F_r", k, ~z) for k in range(len(ref)))
    f_trunc = max(_err(trunc, ref, "F_r", k, ~z) for k in range(len(ref)))
    assert f_res < 1e-2 and f_res < f_trunc / 5


def test_dropping_passed_rail_dofs_changes_nothing(monkeypatch):
    from modaltsb.solvers import modal
    dropped = []
    forget = modal._StaticCompliance.forget

    def counting(self, x_min):
        n = self.n
        forget(self, x_min)
        dropped.append(n - self.n)

    monkeypatch.setattr(modal._StaticCompliance, "forget", counting)
    monkeypatch.setattr(modal._StaticCompliance, "compact_fraction", 0.0)  # every call
    _, kept = _rail_records({"reduction.system_residual": "static"})
    assert sum(dropped) > 0                       # the run did drop passed DOFs
    monkeypatch.setattr(modal._StaticCompliance, "forget", lambda self, x_min: None)
    _, never = _rail_records({"reduction.system_residual": "static"})
    for a, b in zip(kept, never):
        assert np.allclose(a.F_r, b.F_r, rtol=1e-12, atol=1e-9)


def test_static_residual_needs_newmark_in_the_stepper_too():
    rs = setup(modaltsb.load_case(overrides={**TINY, "reduction.system_residual": "static"}))
    with pytest.raises(modaltsb.errors.SolverError, match="Newmark"):
        integrate_modal(rs.model, Excitation(np.ones(1)), rs.dt, 1,
                        Scheme.generalized_alpha(0.8), lambda r: None)


@pytest.mark.parametrize("over, key", [
    ({"reduction.system_damping": "full"}, "reduction.system_damping"),
    ({"analysis.integrator": "generalized_alpha"}, "analysis.integrator"),
])
def test_static_residual_refuses_what_it_cannot_do(over, key):
    # refused when the case is read (case validation), before any setup
    with pytest.raises(modaltsb.errors.CaseError, match=key):
        modaltsb.load_case(overrides={**TINY, "reduction.system_residual": "static", **over})
