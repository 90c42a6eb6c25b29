"""The moving-load path (:mod:`modaltsb.solvers.moving_load`) against the general stepper.

Axle loads on the girder make a run time-invariant on the structure side with a known force
history, and ``modaltsb.run`` takes the moving-load path for them.  It must give what the
general coupled stepper (:func:`modaltsb.solvers.coupled.integrate`, contact rows per step)
gives on the same model: on the unreduced FE structure (one sparse solve per step) and on
diagonal system modes (a linear filter per mode), for Newmark and generalized-α.  Frýba's
closed form for the same path is in ``test_coupled.py``.  The pieces are checked against
their definitions: the six-coefficient rows against :func:`beam3d.point_matrix`, the force
history against Bᵀ f from :meth:`ContactReader.at`.
"""

from __future__ import annotations

import numpy as np
import pytest

import modaltsb
from modaltsb.solvers import deterministic as D
from modaltsb.solvers.moving_load import is_moving_load
from modaltsb.solvers.system import Excitation
from modaltsb.structure import beam3d

#: Three spans, no track, fork supports, three unequal axle loads (one off-centre pair).
LOADS = {
    "track.kind": "none", "bridge.supports": "rigid", "bridge.n_spans": 3,
    "bridge.span_length": 20.0, "bridge.girder_elements": 10,
    "approach.length_before": 0.0, "approach.length_after": 0.0, "analysis.run_in": 0.0,
    "analysis.speed_kmh": 250.0, "analysis.dt": 1e-3, "analysis.duration": 0.25,
    "reduction.method": "none",
    "train.cars": ["loads"], "vehicles.loads.kind": "axle_loads",
    "vehicles.loads.positions": [0.0, -2.5, -11.0], "vehicles.loads.loads": [1.7e5, 1.9e5, 1.2e5],
}

MODAL = {"reduction.system_modes": "truncated", "reduction.system_damping": "diagonal",
         "reduction.system_cutoff_hz": 300.0}


def _both(overrides):
    case = modaltsb.load_case(overrides={**LOADS, **overrides})
    rs = D.setup(case, {})
    assert is_moving_load(rs.model)
    fast = D.response_dataset(rs, D._moving_load_record(rs, np.ones(1)))
    rec = D._Recorder(rs)
    D.integrate(rs.model, Excitation(np.ones(1)), rs.dt, rs.n_steps, rs.scheme, rec)
    return fast, D.response_dataset(rs, rec)


@pytest.mark.parametrize("structure", ["fe", "modal"])
@pytest.mark.parametrize("integrator", ["newmark", "generalized_alpha"])
def test_moving_load_path_equals_general_stepper(structure, integrator):
    fast, ref = _both({"analysis.integrator": integrator, **(MODAL if structure == "modal"
                                                            else {})})
    assert fast.sizes == ref.sizes
    np.testing.assert_array_equal(fast.time, ref.time)
    for name in ("girder_disp_z", "girder_disp_y", "girder_acc_z", "girder_acc_y"):
        # symmetric axle loads leave y at zero: measure it on the vertical response's scale
        scale = float(np.abs(ref[name.replace("_y", "_z")]).max())
        assert scale > 0
        err = float(np.abs(fast[name] - ref[name]).max()) / scale
        # FE: the same sparse solves in another order (round-off, measured < 1e-11);
        # modal: the per-mode filter's recursion is conditioned by 1/(ω Δt)² for the
        # displacement of the lowest modes (measured < 2e-9 over 6000 steps)
        assert err < 1e-8, (name, err)
    for name in ("wheel_force_z", "offload_factor"):
        np.testing.assert_allclose(fast[name], ref[name], rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize("derivative", [0, 1, 2])
def test_translation_rows_are_rows_of_point_matrix(derivative):
    rng = np.random.default_rng(3)
    n = 40
    xi, L = rng.random(n), 0.5 + rng.random(n)
    off = np.c_[np.zeros(n), rng.normal(size=n), rng.normal(size=n)]
    row = rng.integers(1, 3, n)
    dofs, coef = beam3d.translation_rows(xi, L, off, row)
    lateral = row == 1
    arm = np.where(lateral, -off[:, 2], off[:, 1])
    coef = beam3d.translation_coefficients(xi, L, arm, lateral, derivative)
    full = beam3d.point_matrix(xi, L, off, derivative)[np.arange(n), row]     # (n, 12)
    rebuilt = np.zeros_like(full)
    np.put_along_axis(rebuilt, dofs, coef, 1)
    np.testing.assert_allclose(rebuilt, full, rtol=0, atol=1e-14 * np.abs(full).max())


def test_load_forces_equal_transposed_contact_rows():
    case = modaltsb.load_case(overrides=LOADS)
    rs = D.setup(case, {})
    m = rs.model
    times = np.array([0.0, 0.0371, 0.11, 0.2466])
    F = m.reader.load_forces(m.x0, m.speed, times, m.f_r)
    for k, t in enumerate(times):
        rows = m.reader.at(m.positions(t))
        np.testing.assert_allclose(F[k], rows.B.T @ m.f_r, rtol=1e-13, atol=1e-6)
    # the loaded coordinates carry every nonzero, and a restriction to them is a selection
    cols = m.reader.load_columns()
    off = np.setdiff1d(np.arange(F.shape[1]), cols)
    assert np.all(F[:, off] == 0.0) and np.any(F[:, cols] != 0.0)
    np.testing.assert_array_equal(m.reader.load_forces(m.x0, m.speed, times, m.f_r, cols),
                                  F[:, cols])


def test_vehicles_do_not_take_the_moving_load_path():
    plain = {k: v for k, v in LOADS.items() if not k.startswith("vehicles.")}
    case = modaltsb.load_case(overrides={**plain, "train.cars": ["trailer"],
                                         "analysis.duration": 0.01})
    rs = D.setup(case, {})
    assert not is_moving_load(rs.model)
