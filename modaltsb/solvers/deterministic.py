"""Deterministic runs: the train's weight (and an optional measured profile) crossing.

:func:`setup` turns a case into a :class:`RunSetup` (structure, coupled model, times, output
rows), checking everything before any work starts: the speed against each car's critical
speed, the wheels staying on the modelled track for the whole run, the time step against
the excitation band.  :func:`run_deterministic` integrates one column (γ = 1) and returns the
standard responses (``docs/results.md``).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass
from types import SimpleNamespace
from typing import MutableMapping

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import xarray as xr
from scipy.interpolate import CubicSpline

from modaltsb.case import Case
from modaltsb.conventions import SIDES
from modaltsb.errors import CaseError
from modaltsb.interaction.contact import ContactReader
from modaltsb.interaction.irregularity import COMPONENTS, Modulation, rail_map, read_profile
from modaltsb.reduction.synthesis import Structure, build_structure
from modaltsb.reduction.system_modes import system_modes, system_modes_key
from modaltsb.results import global_attrs
from modaltsb.solvers.coupled import integrate
from modaltsb.solvers.mirror import excitation_parity, model_mirror
from modaltsb.solvers.moving_load import integrate_loads, is_moving_load
from modaltsb.solvers.newmark import Scheme
from modaltsb.solvers.system import CoupledModel, Excitation, StepRecord, spmm
from modaltsb.solvers.window import WindowSpec
from modaltsb.vehicle.stability import check_speed
from modaltsb.vehicle.train import VehicleBlock, build_train

__all__ = ["RunSetup", "setup", "run_deterministic", "time_step", "profile_excitation",
           "standard_outputs", "response_dataset", "RESPONSE_DIMS", "RESPONSE_ATTRS"]

_RAIL_ROW = {("Z", "left"): 0, ("Z", "right"): 1, ("Y", "left"): 2, ("Y", "right"): 3}


@dataclass(frozen=True, eq=False)
class RunSetup:
    """Everything a run needs, built and checked from a case."""

    case: Case
    structure: Structure | None
    model: CoupledModel
    vehicles: list
    dt: float
    n_steps: int
    scheme: Scheme
    outputs: dict
    input_vehicle: np.ndarray
    input_axle: np.ndarray
    input_side: np.ndarray
    input_dir: np.ndarray
    axle_vehicle: np.ndarray
    axle_in_vehicle: np.ndarray
    modulation: Modulation
    vehicle_offset: np.ndarray
    lateral_dof: np.ndarray | None
    output_stack: tuple          # the output rows stacked per state (_stack_rows)
    n_settle: int = 0            # unrecorded steps before t = 0 (analysis.settle_time)


def time_step(case: Case, f_excitation: float = 0.0) -> float:
    """The time step: ``analysis.dt``, or 1/(steps_per_period · f_max).

    Parameters
    ----------
    case : Case
        The case.
    f_excitation : float
        Highest excitation frequency [Hz]; f_max is the larger of it and
        ``analysis.resolve_hz``.

    Returns
    -------
    float
        Δt [s].
    """
    a = case.analysis
    if a.dt > 0:
        return a.dt
    return 1.0 / (a.steps_per_period * max(a.resolve_hz, f_excitation))


def _stack(blocks: list[VehicleBlock], attr: str) -> np.ndarray:
    mats = [getattr(b, attr) for b in blocks]
    return sla.block_diag(*mats) if mats else np.zeros((0, 0))


def _output_rows(case: Case, S: Structure | None) -> dict:
    """Sparse rows of the structural outputs (midspan, pier tops) on q_s."""
    out = {}
    if S is None:
        return out
    b = case.bridge
    mid = (np.arange(b.n_spans) + 0.5) * b.span_length
    G = S.point_vectors("girder", mid)
    out["girder_z"], out["girder_y"] = G[2::6], G[1::6]
    if case.track.kind == "slab":
        for side in SIDES:
            R = S.point_vectors(f"rail_{side}", mid)
            out[f"rail_z_{side}"], out[f"rail_y_{side}"] = R[2::6], R[1::6]
        out["slab_z"] = S.point_vectors("slab", mid)[2::6]
    piers = [p.placement.index for p in S.parts if p.placement.kind == "pier"]
    if piers:
        out["pier_y"] = sp.vstack([S.node_vector("pier", k)[1] for k in piers]).tocsr()
        out["pier_index"] = np.array(piers)
    return out


def profile_excitation(path: str, modulation: Modulation, side: np.ndarray,
                       direction: np.ndarray):
    """Irregularity callable of a deterministic profile CSV (x and the four components).

    The file has a header line and columns x [m], vertical, alignment, cross_level, gauge
    [m]; each component is interpolated by a cubic spline (C²), multiplied by the
    modulation g and mapped to the rails (MODEL.md §8).

    Parameters
    ----------
    path : str
        The CSV file.
    modulation : Modulation
        The uniform modulation g(x).
    side, direction : ndarray of str (n_r,)
        Side and direction (``Z``/``Y``) of each rail input.

    Returns
    -------
    callable
        x (n_r,) -> (r, dr/dx, d²r/dx²), each (n_r, 1) [m, 1, m-1].
    float
        The smallest sampling interval of the profile [m].
    """
    data = read_profile(path)
    spline = CubicSpline(data[:, 0], data[:, 1:], axis=0, extrapolate=False)
    d1, d2 = spline.derivative(1), spline.derivative(2)
    Rm = rail_map(COMPONENTS)                                   # (4, 4)
    rows = np.array([_RAIL_ROW[(d, s)] for d, s in zip(direction, side)])

    def irregularity(x):
        g, g1, g2 = modulation.g(x), modulation.dg_dx(x), modulation.d2g_dx2(x)
        c = np.nan_to_num(spline(x)); c1 = np.nan_to_num(d1(x)); c2 = np.nan_to_num(d2(x))
        r = g[:, None] * c
        r1 = g1[:, None] * c + g[:, None] * c1
        r2 = g2[:, None] * c + 2 * g1[:, None] * c1 + g[:, None] * c2
        pick = lambda comp: np.einsum("ij,ij->i", Rm[rows], comp)[:, None]  # noqa: E731
        return pick(r), pick(r1), pick(r2)

    return irregularity, float(np.min(np.diff(data[:, 0])))


def setup(case: Case, cache: MutableMapping | None = None,
          f_excitation: float = 0.0) -> RunSetup:
    """Build and check everything a run of ``case`` needs (no time stepping yet).

    Parameters
    ----------
    case : Case
        The case.
    cache : mutable mapping, optional
        Reduced components to reuse (see :func:`~modaltsb.reduction.synthesis.build_structure`).
    f_excitation : float
        Highest excitation frequency of the run [Hz] (for the automatic time step); a
        profile's v/(2Δx) is added here.

    Raises
    ------
    ModelError
        A car above its critical speed, or a wheel off the modelled track during the run.
    CaseError
        Missing duration on rigid track.
    """
    a = case.analysis
    red = case.reduction
    if red.system_modes == "truncated" and red.system_residual == "static":
        if red.system_damping != "diagonal":
            raise CaseError(f"reduction.system_residual = 'static' needs "
                            f"reduction.system_damping = 'diagonal' (got "
                            f"{red.system_damping!r})")
        if a.integrator != "newmark":
            raise CaseError(f"reduction.system_residual = 'static' needs analysis.integrator "
                            f"= 'newmark' (got {a.integrator!r})")
    v = a.speed_kmh / 3.6
    train = build_train(case, v)
    blocks = [b for b, _ in train]
    if a.check_stability:
        for k, b in enumerate(blocks, start=1):
            if b.kind == "car23":
                check_speed(b.params, v, name=f"car {k} ({b.name})")
    x0, i_veh, i_axle, i_side, i_dir, ax_veh, ax_in = [], [], [], [], [], [], []
    for k, (b, front) in enumerate(train):
        x0.append(front + b.axle_x[b.input_axle])
        i_veh.append(np.full(b.n_r, k)); i_axle.append(b.input_axle + len(ax_veh))
        i_side.append(b.input_side); i_dir.append(b.input_dir)
        ax_veh += [k] * b.n_axles
        ax_in += list(range(1, b.n_axles + 1))
    x0 = np.concatenate(x0)
    i_side, i_dir = np.concatenate(i_side), np.concatenate(i_dir)
    S = None if case.track.kind == "rigid" else build_structure(case, cache)
    reader = None if S is None else ContactReader(S, case, i_side, i_dir)
    modal = None
    if S is not None and case.reduction.system_modes == "truncated":
        # the modes depend on the structure only: reused from the cache like the components
        mkey = system_modes_key(case)
        modal = None if cache is None else cache.get(mkey)
        if modal is None:
            modal = system_modes(S, case.reduction.system_cutoff_hz,
                                 case.reduction.system_damping)
            if red.system_residual == "static":
                modal = dataclasses.replace(modal, residual_K=S.K)
            if cache is not None:
                cache[mkey] = modal
    # duration
    x_last = x0.min()
    if a.duration > 0:
        duration = a.duration
    elif case.track.kind == "rigid":
        raise CaseError("analysis.duration = 0: a run on rigid track (track.kind = 'rigid') "
                        "needs analysis.duration > 0 [s]")
    else:
        x_end_bridge = case.bridge.n_spans * case.bridge.span_length
        duration = (x_end_bridge + a.run_out - x_last) / v
    lead = x0.max()
    start = lead + 2.0 if case.irregularity.start == "auto" else case.irregularity.start
    modulation = Modulation(start, case.irregularity.taper_length)
    if case.irregularity.profile:      # the profile's sampling is an excitation band too
        dx = float(np.min(np.diff(read_profile(case.irregularity.profile)[:, 0])))
        f_excitation = max(f_excitation, v / (2 * dx))
    dt = time_step(case, f_excitation)
    n_steps = max(1, int(math.ceil(duration / dt - 1e-9)))
    n_settle = settle_steps(a.settle_time, dt)
    if reader is not None:
        reader.check_positions(x0 - v * n_settle * dt, -n_settle * dt)
        reader.check_positions(x0 + v * n_steps * dt, n_steps * dt)
    scheme = (Scheme.newmark() if a.integrator == "newmark"
              else Scheme.generalized_alpha(a.rho_inf))
    mats = (None, None, None) if S is None else (S.M, S.C, S.K)
    if modal is not None:
        mats = (modal.M, modal.C, modal.K)
    model = CoupledModel(
        *mats,
        _stack(blocks, "M"), _stack(blocks, "C"), _stack(blocks, "K"),
        _stack(blocks, "M_qr"), _stack(blocks, "C_qr"), _stack(blocks, "C_qe"),
        _stack(blocks, "K_qr"), _stack(blocks, "M_rq"), _stack(blocks, "C_rq"),
        _stack(blocks, "K_rq"), _stack(blocks, "M_rr"), _stack(blocks, "C_rr"),
        _stack(blocks, "C_re"), _stack(blocks, "K_rr"),
        np.concatenate([b.f_q for b in blocks]), np.concatenate([b.f_r for b in blocks]),
        x0, v, reader, modal)
    outputs = _output_rows(case, S)
    if modal is not None:
        outputs = {k: np.asarray(o @ modal.Phi) if sp.issparse(o) else o
                   for k, o in outputs.items()}
    i_veh, i_axle = np.concatenate(i_veh), np.concatenate(i_axle)
    ax_in = np.array(ax_in)
    if S is not None and modal is None:   # the half-size solves of a symmetric model
        labels = [lab for b in blocks for lab in b.labels]
        check_t = np.linspace(-n_settle * dt, n_steps * dt, 5)
        w = case.analysis.window_m
        model = dataclasses.replace(model, mirror=model_mirror(
            model, labels, i_veh, i_axle, i_side, i_dir, S, check_t),
            window=WindowSpec(w, w, keep_to=case.bridge.n_spans * case.bridge.span_length)
            if w > 0 else None)
    v_off = np.cumsum([0] + [b.n_q for b in blocks])
    lateral = -np.ones(len(i_dir), dtype=int)
    for i in range(len(i_dir)):
        b = blocks[i_veh[i]]
        if i_dir[i] == "Y" and b.lateral_dofs is not None:
            lateral[i] = v_off[i_veh[i]] + b.lateral_dofs[ax_in[i_axle[i]] - 1]
    return RunSetup(case, S, model, train, dt, n_steps, scheme, outputs,
                    i_veh, i_axle, i_side, i_dir, np.array(ax_veh), ax_in, modulation,
                    v_off, lateral if np.any(lateral >= 0) else None, _stack_rows(outputs),
                    n_settle)


def settle_steps(settle_time: float, dt: float) -> int:
    """Steps before t = 0 that cover ``settle_time`` [s] at the step ``dt`` [s]."""
    return int(math.ceil(settle_time / dt - 1e-9)) if settle_time > 0 else 0


def settle_for(rs: RunSetup, gravity) -> int:
    """The unrecorded steps before t = 0 that columns of weights ``gravity`` need: none
    when they carry no weight and no wheel reaches the irregular zone before t = 0 (their
    state is then exactly zero at t = 0), else ``rs.n_settle``."""
    if np.any(np.asarray(gravity) != 0) or not rs.n_settle:
        return rs.n_settle
    return rs.n_settle if rs.model.positions(0.0).max() > rs.modulation.start else 0


_DISP_ROWS = ("girder_z", "girder_y", "rail_z_left", "rail_z_right", "rail_y_left",
              "rail_y_right", "slab_z", "pier_y")
_ACC_ROWS = ("girder_z", "girder_y")


def _stack_rows(outputs: dict) -> tuple:
    """The output rows on the structure, stacked so that one product per state gives all:
    (rows on u_s, slices by name, rows on a_s, slices by name)."""
    def stack(names):
        names = [n for n in names if n in outputs]
        mats = [outputs[n] for n in names]
        if not mats:
            return None, {}
        ends = np.cumsum([m.shape[0] for m in mats])
        sl = {n: slice(e - m.shape[0], e) for n, m, e in zip(names, mats, ends)}
        A = sp.vstack(mats).tocsr() if sp.issparse(mats[0]) else np.vstack(mats)
        return A, sl
    return stack(_DISP_ROWS) + stack(_ACC_ROWS)


def on_half(rs: RunSetup, excitation: Excitation) -> RunSetup:
    """The run on which to integrate columns of ``excitation``: the half of the structure
    that their mirror parity keeps, or ``rs`` itself.

    The claimed ``excitation.parity`` is checked first
    (:func:`~modaltsb.solvers.mirror.excitation_parity`).  On the half, the structural
    state is y with q_s = P_p y (:meth:`~modaltsb.solvers.mirror.Mirror.half`), and the
    output rows are A P_p, so that :func:`standard_outputs` of a record on the half gives
    the responses of the whole model.

    Parameters
    ----------
    rs : RunSetup
        The run on the whole model.
    excitation : Excitation
        The columns to integrate.

    Returns
    -------
    RunSetup
        ``rs`` when the model has no mirror or the parity is 0, else the half run.

    Raises
    ------
    ValueError
        When the excitation does not have the parity it claims.
    """
    parity = excitation_parity(rs.model, excitation)
    if not parity:
        return rs
    P = rs.model.mirror.bases[parity]
    A_u, sl_u, A_a, sl_a = rs.output_stack
    stack = tuple(None if A is None else (A @ P).tocsr() if sp.issparse(A) else A @ P
                  for A in (A_u, A_a))
    return dataclasses.replace(rs, model=rs.model.mirror.half(rs.model, parity),
                               output_stack=(stack[0], sl_u, stack[1], sl_a))


def standard_outputs(rs: RunSetup, rec: StepRecord) -> dict[str, np.ndarray]:
    """The standard responses of every column at one instant.

    Parameters
    ----------
    rs : RunSetup
        The run.
    rec : StepRecord
        The state at that instant.

    Returns
    -------
    dict
        name → array of shape (dims of the response…, n_col) (``RESPONSE_DIMS`` gives the dims);
        real or complex like the columns.  ``derailment_coefficient`` and
        ``offload_factor`` are formed from these by the caller (they are not linear).
    """
    A_u, _, A_a, _ = rs.output_stack
    U = None if A_u is None else spmm(A_u, rec.u_s)      # one pass over each state
    Acc = None if A_a is None else spmm(A_a, rec.a_s)
    out = structural_outputs(rs, U, Acc)
    out.update(_contact_outputs(rs, rec))
    return out


def structural_outputs(rs: RunSetup, U, Acc) -> dict[str, np.ndarray]:
    """The structural standard responses from the stacked output rows' values.

    Parameters
    ----------
    rs : RunSetup
        The run.
    U, Acc : ndarray (n_u, ...), (n_a, ...) or None
        ``A_u q`` and ``A_a q̈`` of :attr:`RunSetup.output_stack` (any trailing axes, e.g.
        columns, or time and columns).

    Returns
    -------
    dict
        name → array (dims of the response…, trailing axes…).
    """
    o = rs.outputs
    _, sl_u, _, sl_a = rs.output_stack
    out: dict[str, np.ndarray] = {}
    if "girder_z" in o:
        out["girder_disp_z"] = U[sl_u["girder_z"]]
        out["girder_disp_y"] = U[sl_u["girder_y"]]
        out["girder_acc_z"] = Acc[sl_a["girder_z"]]
        out["girder_acc_y"] = Acc[sl_a["girder_y"]]
    if "rail_z_left" in o:
        out["rail_disp_z"] = np.stack([U[sl_u[f"rail_z_{s}"]] for s in SIDES], 1)
        out["rail_disp_y"] = np.stack([U[sl_u[f"rail_y_{s}"]] for s in SIDES], 1)
        out["slab_disp_z"] = U[sl_u["slab_z"]]
    if "pier_y" in o:
        out["pier_disp_y"] = U[sl_u["pier_y"]]
    return out


def _contact_outputs(rs: RunSetup, rec: StepRecord) -> dict[str, np.ndarray]:
    """Wheel forces, car-body accelerations and wheel-to-rail offsets at one instant."""
    out: dict[str, np.ndarray] = {}
    n_ax = len(rs.axle_vehicle)
    n_col = rec.F_r.shape[1]
    P = np.zeros((n_ax, 2, n_col), rec.F_r.dtype)
    Q = np.zeros((n_ax, 2, n_col), rec.F_r.dtype)
    e = np.zeros((n_ax, 2, n_col), np.result_type(rec.u_v, rec.r))
    side = (rs.input_side == SIDES[1]).astype(int)            # SIDES = (left, right)
    z, y = rs.input_dir == "Z", rs.input_dir == "Y"
    P[rs.input_axle[z], side[z]] = -rec.F_r[z]
    Q[rs.input_axle[y], side[y]] = rec.F_r[y]
    out["wheel_force_z"], out["wheel_force_y"] = P, Q
    n_car = len(rs.vehicles)
    acc_z = np.full((n_car, n_col), np.nan, rec.a_v.dtype)
    acc_y = np.full((n_car, n_col), np.nan, rec.a_v.dtype)
    for k, (b, _) in enumerate(rs.vehicles):
        if "z" in b.body_dofs:
            acc_z[k] = rec.a_v[rs.vehicle_offset[k] + b.body_dofs["z"]]
        if "y" in b.body_dofs:
            acc_y[k] = rec.a_v[rs.vehicle_offset[k] + b.body_dofs["y"]]
    out["carbody_acc_z"], out["carbody_acc_y"] = acc_z, acc_y
    if rs.lateral_dof is not None:          # wheel-to-rail offsets e = y_w − Y (car23)
        ok = rs.lateral_dof >= 0
        e[rs.input_axle[ok], side[ok]] = rec.u_v[rs.lateral_dof[ok]] - rec.r[ok]
    out["wheel_rail_offset_y"] = e
    return out


class _Recorder:
    """Keeps the standard responses of every column at the recorded times."""

    def __init__(self, rs: RunSetup):
        self.rs = rs
        self.t, self.data = [], {}

    def __call__(self, rec: StepRecord) -> None:
        self.t.append(rec.t)
        for name, value in standard_outputs(self.rs, rec).items():
            self.data.setdefault(name, []).append(value)


def _moving_load_record(rs: RunSetup, gravity: np.ndarray, progress=None):
    """The standard responses of a moving-load run (:mod:`modaltsb.solvers.moving_load`) in
    the layout of :class:`_Recorder` (arrays with time first)."""
    A_u, _, A_a, _ = rs.output_stack
    m = rs.model
    h = integrate_loads(m, gravity, rs.dt, rs.n_steps, rs.scheme, A_u, A_a, progress,
                        rs.n_settle)
    n_t, n_col = len(h.t), len(gravity)
    U = np.moveaxis(h.u, 0, -2) if A_u is not None else None      # (n_u, n_t, n_col)
    Acc = np.moveaxis(h.a, 0, -2) if A_a is not None else None
    data = {k: np.moveaxis(x, -2, 0) for k, x in structural_outputs(rs, U, Acc).items()}
    z_s = np.zeros((m.n_s, n_col))
    z_v = np.zeros((0, n_col))
    z_r = np.zeros((m.n_r, n_col))
    still = StepRecord(0.0, z_s, z_s, z_s, z_v, z_v, z_v, z_r, z_r, z_r,
                       m.f_r[:, None] * gravity[None, :])        # F_r = γ f_r at all times
    for k, x in _contact_outputs(rs, still).items():
        data[k] = np.broadcast_to(x, (n_t,) + x.shape)
    return SimpleNamespace(t=h.t, data=data)


RESPONSE_ATTRS = {
    "carbody_acc_z": ("m s-2", "vertical acceleration of the car body centre"),
    "carbody_acc_y": ("m s-2", "lateral acceleration of the car body centre"),
    "wheel_force_z": ("N", "vertical wheel-rail contact force P (compression positive)"),
    "wheel_force_y": ("N", "lateral wheel-rail force Q exerted by the wheel on the rail, +y"),
    "girder_disp_z": ("m", "vertical displacement of the girder axis at midspan"),
    "girder_disp_y": ("m", "lateral displacement of the girder axis at midspan"),
    "girder_acc_z": ("m s-2", "vertical acceleration of the girder axis at midspan"),
    "girder_acc_y": ("m s-2", "lateral acceleration of the girder axis at midspan"),
    "rail_disp_z": ("m", "vertical displacement of the rail axis at midspan"),
    "rail_disp_y": ("m", "lateral displacement of the rail axis at midspan"),
    "slab_disp_z": ("m", "vertical displacement of the slab axis at midspan"),
    "pier_disp_y": ("m", "lateral displacement of the pier top"),
    "derailment_coefficient": ("1", "derailment coefficient Q/P"),
    "offload_factor": ("1", "wheel unloading ratio (P_static - P)/P_static"),
    "wheel_rail_offset_y": ("m", "lateral wheel-to-rail offset y_w - Y at the contact"),
}
RESPONSE_DIMS = {
    "carbody_acc_z": ("car",), "carbody_acc_y": ("car",),
    "wheel_force_z": ("wheelset", "side"), "wheel_force_y": ("wheelset", "side"),
    "wheel_rail_offset_y": ("wheelset", "side"),
    "girder_disp_z": ("span",), "girder_disp_y": ("span",), "girder_acc_z": ("span",),
    "girder_acc_y": ("span",), "rail_disp_z": ("span", "side"),
    "rail_disp_y": ("span", "side"), "slab_disp_z": ("span",), "pier_disp_y": ("pier",),
}


def response_dataset(rs: RunSetup, rec, column: int = 0) -> xr.Dataset:
    """The standard responses of one column as a labelled Dataset.

    Parameters
    ----------
    rs : RunSetup
        The run.
    rec : object
        With ``t`` (list of times [s]) and ``data`` (name → list of arrays (…, n_col)).
    column : int
        The column to return.

    Returns
    -------
    xarray.Dataset
        The layout of ``docs/results.md``.
    """
    t = np.array(rec.t)
    data = {}
    for name, seq in rec.data.items():
        if isinstance(seq, np.ndarray):          # (time, dims…, columns)
            arr = np.moveaxis(seq[..., column], 0, -1)
        else:
            arr = np.stack([x[..., column] for x in seq], axis=-1)
        data[name] = (RESPONSE_DIMS[name] + ("time",), arr)
    P_static = np.concatenate([b.static_wheel_loads for b, _ in rs.vehicles])[:, :, None]
    P = data["wheel_force_z"][1]
    Q = data["wheel_force_y"][1]
    data["derailment_coefficient"] = (("wheelset", "side", "time"), Q / P)
    data["offload_factor"] = (("wheelset", "side", "time"), (P_static - P) / P_static)
    ds = xr.Dataset({k: (d, v, {"units": RESPONSE_ATTRS[k][0], "long_name": RESPONSE_ATTRS[k][1]})
                     for k, (d, v) in data.items()})
    n_ax = len(rs.axle_vehicle)
    coords = {
        "time": ("time", t, {"units": "s", "long_name": "time since the start of the record",
                             "standard_name": "time"}),
        "car": ("car", np.arange(1, len(rs.vehicles) + 1), {"long_name": "car number"}),
        "wheelset": ("wheelset", np.arange(1, n_ax + 1),
                     {"long_name": "wheelset (axle) number in the train"}),
        "wheelset_car": ("wheelset", rs.axle_vehicle + 1, {"long_name": "car of the wheelset"}),
        "wheelset_in_car": ("wheelset", rs.axle_in_vehicle,
                            {"long_name": "wheelset number within its car"}),
        "side": ("side", np.array(SIDES, dtype=object), {"long_name": "rail side (left = +y)"}),
        "car_name": ("car", np.array([b.name for b, _ in rs.vehicles], dtype=object),
                     {"long_name": "vehicle name"}),
    }
    if "girder_disp_z" in ds:
        coords["span"] = ("span", np.arange(1, rs.case.bridge.n_spans + 1),
                          {"long_name": "span number"})
    if "pier_disp_y" in ds:
        coords["pier"] = ("pier", rs.outputs["pier_index"], {"long_name": "pier number"})
    ds = ds.assign_coords({k: v for k, v in coords.items() if v[0] in ds.dims})
    ds["static_wheel_load"] = (("wheelset", "side"), P_static[:, :, 0],
                               {"units": "N", "long_name": "static wheel load P_static"})
    return ds


def _warnings(ds: xr.Dataset, rs: RunSetup) -> None:
    P = ds.wheel_force_z
    if float(P.min()) <= 0.0:
        i = P.argmin(...)
        warnings.warn(f"contact loss: wheel_force_z reaches {float(P.min()):.4g} N "
                      f"(wheelset {int(ds.wheelset[i['wheelset']])}, side "
                      f"{ds.side.values[i['side']]}, t = {float(ds.time[i['time']]):.4f} s); "
                      "the linear close-contact model is not valid there", stacklevel=3)
    clearance = np.array([rs.vehicles[k][0].flange_clearance for k in rs.axle_vehicle])
    e = np.abs(ds.wheel_rail_offset_y).max(("side", "time")).values
    if np.any(e > clearance):
        j = int(np.argmax(e - clearance))
        warnings.warn(f"lateral wheel-to-rail offset {e[j]:.4g} m of wheelset {j + 1} exceeds "
                      f"its flange clearance {clearance[j]:.4g} m", stacklevel=3)


def run_deterministic(case: Case, cache: MutableMapping | None = None,
                      progress=None) -> xr.Dataset:
    """Run the train over the structure under its weight (and the optional profile).

    Parameters
    ----------
    case : Case
        The case (``analysis.method = "deterministic"``).
    cache : mutable mapping, optional
        Reduced components to reuse.
    progress : callable, optional
        ``progress(step, n_steps)`` after every time step.

    Returns
    -------
    xarray.Dataset
        The standard responses with dims (car | wheelset, side | span[, side] | pier, time):
        ``carbody_acc_z``, ``carbody_acc_y`` [m s-2]; ``wheel_force_z``, ``wheel_force_y``
        [N]; ``girder_disp_z``, ``girder_disp_y`` [m]; ``girder_acc_z``, ``girder_acc_y``
        [m s-2]; ``rail_disp_z``, ``rail_disp_y`` [m]; ``slab_disp_z`` [m];
        ``pier_disp_y`` [m]; ``derailment_coefficient``, ``offload_factor`` [1];
        ``wheel_rail_offset_y`` [m] and ``static_wheel_load`` [N].  Structural variables
        are absent where the structure lacks the member (no track, rigid track, no piers).
    """
    rs0 = setup(case, cache)
    irregularity = None
    if case.irregularity.profile:
        fn, dx = profile_excitation(case.irregularity.profile, rs0.modulation,
                                    rs0.input_side, rs0.input_dir)
        irregularity = fn
        f_exc = rs0.model.speed / (2 * dx)
        if case.analysis.dt > 0 and case.analysis.dt > 1 / (4 * f_exc):
            warnings.warn(f"analysis.dt = {case.analysis.dt} s resolves the profile's "
                          f"shortest wavelength ({2 * dx:.3g} m at {rs0.model.speed:.3g} m/s) "
                          "with fewer than 4 steps per period", stacklevel=2)
    if is_moving_load(rs0.model):     # axle loads: the force history at once
        rec = _moving_load_record(rs0, np.ones(1), progress)
    else:
        # the train's weight on perfect track is mirror-symmetric (parity +1)
        exc = Excitation(np.ones(1), irregularity, 1 if irregularity is None else 0)
        rs = on_half(rs0, exc)
        rec = _Recorder(rs)
        integrate(rs.model, exc, rs.dt, rs.n_steps, rs.scheme, rec, progress=progress,
                  settle=rs.n_settle)
    ds = response_dataset(rs0, rec)
    _warnings(ds, rs0)
    ds.attrs.update(global_attrs(case, "deterministic"))
    ds.attrs.update({"dt": rs0.dt, "speed": rs0.model.speed,
                     "integrator": case.analysis.integrator,
                     "n_structural_coordinates": rs0.model.n_s})     # modes when modal
    return ds
