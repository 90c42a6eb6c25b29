"""The train: vehicles from the case, in one common linear form for the coupled solver.

Every vehicle kind (23-DOF car, moving axle loads, sprung masses) is brought to the same
:class:`VehicleBlock`.  With q the vehicle DOFs and r its rail inputs (one per wheel and
direction, ``Z`` vertical / ``Y`` lateral rail-head position at the contact point, MODEL.md §3),
and ṙ_e the elastic part of ṙ (partial time derivative, used by the lateral creepage):

    vehicle:          M q̈ + C q̇ + K q + M_qr r̈ + C_qr ṙ + C_qe ṙ_e + K_qr r = f_q
    force on rails:   F_r = f_r − M_rq q̈ − M_rr r̈ − C_rq q̇ − C_rr ṙ − C_re ṙ_e − K_rq q − K_rr r

F_r is the force the vehicle exerts on the rails along +z / +y at each input.  Creep (car23)
is included at the run's speed: its generalized force on q moves to the left-hand side, and
the lateral creep forces act equal and opposite on the rails.  The longitudinal creep forces
that make the yaw couple would act on the rails along x, which the structure does not model
(longitudinal motion neglected): they are not applied to the rails (documented choice).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from modaltsb.conventions import GRAVITY, SIDES
from modaltsb.errors import CaseError, CaseKeyError, CaseTypeError
from modaltsb.vehicle import car23
from modaltsb.vehicle.axle_loads import AxleLoadTrain, hslm
from modaltsb.vehicle.parameters import BUILTIN_CARS, Car23Parameters
from modaltsb.vehicle.sprung_mass import SprungMassVehicle

__all__ = ["VehicleBlock", "vehicle_spec", "build_train", "wheel_spread", "validate_train",
           "BUILTINS"]

BUILTINS = tuple(BUILTIN_CARS) + tuple(f"hslm_a{i}" for i in range(1, 11))
KINDS = ("car23", "axle_loads", "sprung_mass")
_CAR_FIELDS = tuple(f.name for f in fields(Car23Parameters) if f.name != "name")
_COMMON = ("kind", "flange_clearance")
_KEYS = {
    "car23": _COMMON + ("base",) + _CAR_FIELDS,
    "axle_loads": _COMMON + ("builtin", "positions", "loads"),
    "sprung_mass": _COMMON + ("m_s", "k_s", "c_s", "m_u", "positions"),
}
#: Default flange clearance (lateral wheel-to-rail offset at flange contact) [m].
FLANGE_CLEARANCE = 0.008


@dataclass(frozen=True, eq=False)
class VehicleBlock:
    """One vehicle in the common linear form (module docstring).

    Attributes
    ----------
    name, kind : str
        Name in the train and vehicle kind.
    labels : tuple of str
        Labels of the vehicle DOFs q (empty for axle loads).
    M, C, K : ndarray (n_q, n_q)
        Vehicle matrices (creep included).
    M_qr, C_qr, C_qe, K_qr : ndarray (n_q, n_r)
        Coupling of the vehicle equations to r̈, ṙ, ṙ_e, r.
    M_rq, C_rq, K_rq : ndarray (n_r, n_q); M_rr, C_rr, C_re, K_rr : ndarray (n_r, n_r)
        Terms of the force on the rails.
    f_q : ndarray (n_q,); f_r : ndarray (n_r,)
        Weight on q and the weight passed to the rails [N].
    input_axle : ndarray of int (n_r,)
        Axle (wheelset) of each input, from 0 in the vehicle.
    input_side : ndarray of str (n_r,)
        ``left`` / ``right``.
    input_dir : ndarray of str (n_r,)
        ``Z`` or ``Y``.
    axle_x : ndarray (n_axles,)
        Axle positions from the vehicle's front end, ≤ 0 [m].
    length : float
        Length of the vehicle (front end to rear end) [m].
    static_wheel_loads : ndarray (n_axles, 2)
        P̄ per axle and side (left, right) [N].
    body_dofs : dict
        ``{"z": i, "y": j}``: the car-body DOFs whose accelerations are reported (may be
        empty).
    yaw_dofs, lateral_dofs : ndarray of int (n_axles,) or None
        Wheelset yaw and lateral DOFs (car23), for the wheel-to-rail offset outputs.
    flange_clearance : float
        Lateral wheel-to-rail offset at flange contact [m].
    critical_speed : float or None
        Linear critical speed on rigid track [m s-1] (car23), else None.
    """

    name: str
    kind: str
    labels: tuple
    M: np.ndarray
    C: np.ndarray
    K: np.ndarray
    M_qr: np.ndarray
    C_qr: np.ndarray
    C_qe: np.ndarray
    K_qr: np.ndarray
    M_rq: np.ndarray
    C_rq: np.ndarray
    K_rq: np.ndarray
    M_rr: np.ndarray
    C_rr: np.ndarray
    C_re: np.ndarray
    K_rr: np.ndarray
    f_q: np.ndarray
    f_r: np.ndarray
    input_axle: np.ndarray
    input_side: np.ndarray
    input_dir: np.ndarray
    axle_x: np.ndarray
    length: float
    static_wheel_loads: np.ndarray
    body_dofs: dict
    lateral_dofs: np.ndarray | None
    flange_clearance: float
    params: object = None

    @property
    def n_q(self) -> int:
        return len(self.labels)

    @property
    def n_r(self) -> int:
        return len(self.input_dir)

    @property
    def n_axles(self) -> int:
        return len(self.axle_x)


# ---------------------------------------------------------------------------- specs
def vehicle_spec(case, name: str):
    """The validated vehicle object named in ``train.cars`` (a table or a built-in).

    Parameters
    ----------
    case : Case
        The case.
    name : str
        A name of ``train.cars``.

    Returns
    -------
    tuple
        (kind, object, flange_clearance): object is a Car23Parameters, AxleLoadTrain or
        SprungMassVehicle.

    Raises
    ------
    CaseError
        Naming ``vehicles.<name>.<key>`` and the value.
    """
    table = case.vehicle_table(name)
    if table is None:
        if name in BUILTIN_CARS:
            return "car23", BUILTIN_CARS[name].validate(), FLANGE_CLEARANCE
        if name in BUILTINS:
            return "axle_loads", hslm(name.split("_")[1].upper()), FLANGE_CLEARANCE
        raise CaseError(f"train.cars: {name!r} is neither a [vehicles.{name}] table nor a "
                        f"built-in; built-ins are {', '.join(BUILTINS)}")
    where = f"vehicles.{name}"
    kind = table.get("kind")
    if kind not in KINDS:
        raise CaseError(f"{where}.kind = {kind!r}: allowed values are "
                        f"{', '.join(repr(k) for k in KINDS)}")
    unknown = sorted(set(table) - set(_KEYS[kind]))
    if unknown:
        raise CaseKeyError(f"unknown key {where}.{unknown[0]} for kind {kind!r}: allowed "
                           f"keys are {', '.join(_KEYS[kind])}")
    fc = table.get("flange_clearance", FLANGE_CLEARANCE)
    if isinstance(fc, bool) or not isinstance(fc, (int, float)) or not fc > 0:
        raise CaseError(f"{where}.flange_clearance = {fc!r}: must be a number > 0 [m]")
    try:
        if kind == "car23":
            base = table.get("base", "trailer")
            if base not in BUILTIN_CARS:
                raise CaseError(f"{where}.base = {base!r}: allowed values are "
                                f"{', '.join(repr(k) for k in BUILTIN_CARS)}")
            values = {k: v for k, v in table.items() if k in _CAR_FIELDS}
            for k, v in values.items():
                if isinstance(v, bool) or not isinstance(v, (int, float)):
                    raise CaseTypeError(f"{where}.{k} = {v!r}: expected a number")
            params = Car23Parameters(**{**BUILTIN_CARS[base].__dict__, **values,
                                        "name": name})
            return kind, params.validate(), float(fc)
        if kind == "axle_loads":
            if "builtin" in table:
                b = table["builtin"]
                if b not in BUILTINS[len(BUILTIN_CARS):]:
                    raise CaseError(f"{where}.builtin = {b!r}: allowed values are "
                                    f"hslm_a1 … hslm_a10")
                return kind, hslm(b.split("_")[1].upper()), float(fc)
            for k in ("positions", "loads"):
                if k not in table:
                    raise CaseKeyError(f"missing key {where}.{k} (or give {where}.builtin)")
            return kind, AxleLoadTrain(tuple(table["positions"]), tuple(table["loads"]),
                                       name=name), float(fc)
        for k in ("m_s", "k_s", "c_s"):
            if k not in table:
                raise CaseKeyError(f"missing key {where}.{k}")
        sm = SprungMassVehicle(table["m_s"], table["k_s"], table["c_s"],
                               table.get("m_u", 0.0), tuple(table.get("positions", (0.0,))),
                               name=name)
        return kind, sm, float(fc)
    except CaseError as exc:
        msg = str(exc)
        if not msg.startswith(where):
            raise type(exc)(f"{where}: {msg}") from None
        raise


def validate_train(case) -> None:
    """Validate every vehicle of ``train.cars``.

    Parameters
    ----------
    case : Case
        The case.

    Raises
    ------
    CaseError
        Naming the key and the value.
    """
    for name in case.train.cars:
        vehicle_spec(case, name)
    used = set(case.train.cars)
    for name, _ in case.vehicles:
        if name not in used:
            raise CaseError(f"[vehicles.{name}] is defined but not used in train.cars = "
                            f"{list(case.train.cars)!r}")


# ---------------------------------------------------------------------------- blocks
def _inputs(n_axles: int, dirs: tuple[str, ...]):
    axle, side, d = [], [], []
    for j in range(n_axles):
        for dd in dirs:
            for s in SIDES:
                axle.append(j); side.append(s); d.append(dd)
    return np.array(axle), np.array(side), np.array(d)


def _car23_block(name: str, params: Car23Parameters, v: float, fc: float) -> VehicleBlock:
    m = car23.car23_model(params)
    cr = m.creep(v)
    s = m.creepages(v)
    # reorder the car's r = per wheelset [Z_L, Z_R, Y_L, Y_R] — the same layout as _inputs
    axle, side, d = _inputs(4, ("Z", "Y"))
    perm = np.array([car23.rail_input_index(int(a) + 1, f"{dd}_{sd}")
                     for a, sd, dd in zip(axle, side, d)])
    P = np.eye(car23.N_RAIL_INPUTS)[perm]           # ours = P @ theirs
    # lateral creep reaction on the rails: +f22 ξ_y at the Y input of each wheel
    W = np.zeros((car23.N_RAIL_INPUTS, car23.N_WHEELS))
    for h in range(1, 5):
        for sd in SIDES:
            W[car23.rail_input_index(h, f"Y_{sd}"), car23.wheel_index(h, sd)] = 1.0
    f22 = params.f22
    C_rq = m.C_qr.T - f22 * W @ s.xi_y_qdot
    K_rq = m.K_qr.T - f22 * W @ s.xi_y_q
    C_re = -f22 * W @ s.xi_y_re_dot
    x_w = car23.wheelset_x(params)
    front = params.length / 2
    loads = m.static_wheel_loads.reshape(4, 2)
    lat = np.array([car23.dof_index(f"wheelset{h}.y") for h in range(1, 5)])
    return VehicleBlock(
        name, "car23", car23.dof_labels(), m.M, m.C + cr.C, m.K + cr.K,
        m.M_qr @ P.T, m.C_qr @ P.T, -cr.D_e @ P.T, (m.K_qr - cr.D_r) @ P.T,
        P @ m.M_qr.T, P @ C_rq, P @ K_rq, P @ m.M_rr @ P.T, P @ m.C_rr @ P.T,
        P @ C_re @ P.T, P @ m.K_rr @ P.T, m.gravity, P @ m.gravity_rail,
        axle, side, d, x_w - front, params.length, loads,
        {"z": car23.dof_index("body.z"), "y": car23.dof_index("body.y")}, lat, fc, params)


def _axle_block(name: str, train: AxleLoadTrain, fc: float) -> VehicleBlock:
    n = train.n_axles
    axle, side, d = _inputs(n, ("Z",))
    z0 = np.zeros((0, len(d)))
    zr = np.zeros((len(d), len(d)))
    f_r = -np.repeat(np.asarray(train.loads), 2) / 2
    loads = np.repeat(np.asarray(train.loads)[:, None] / 2, 2, axis=1)
    return VehicleBlock(name, "axle_loads", (), np.zeros((0, 0)), np.zeros((0, 0)),
                        np.zeros((0, 0)), z0, z0, z0, z0, z0.T, z0.T, z0.T, zr, zr, zr, zr,
                        np.zeros(0), f_r, axle, side, d, np.asarray(train.positions),
                        -train.positions[-1], loads, {}, None, fc)


def _sprung_block(name: str, sm: SprungMassVehicle, fc: float) -> VehicleBlock:
    n = sm.n_axles
    axle, side, d = _inputs(n, ("Z",))
    A = np.zeros((n, 2 * n))                    # z_u = (Z_L + Z_R)/2 per axle
    A[axle, np.arange(2 * n)] = 0.5
    k, c, mu = sm.k_s, sm.c_s, sm.m_u
    # unsprung mass: N = m_u (g + z̈_u) − k (z − z_u) − c (ż − ż_u); rail force −N, half each
    half = A.T                                   # (2n, n): each rail takes half
    loads = np.full((n, 2), (sm.m_s + mu) * GRAVITY / 2)
    return VehicleBlock(
        name, "sprung_mass", sm.labels, sm.M, sm.C, sm.K,
        np.zeros((n, 2 * n)), -c * A, np.zeros((n, 2 * n)), -k * A,
        np.zeros((2 * n, n)), -c * half, -k * half,
        mu * half @ A, c * half @ A, np.zeros((2 * n, 2 * n)), k * half @ A,
        sm.gravity, -mu * GRAVITY * np.full(2 * n, 0.5),
        axle, side, d, np.asarray(sm.positions), -sm.positions[-1], loads,
        {"z": 0}, None, fc)


def build_train(case, v: float) -> list[tuple[VehicleBlock, float]]:
    """The vehicles of ``train.cars`` as blocks with the x of their front end at t = 0.

    The leading axle of the train stands at x = −analysis.run_in at t = 0; cars follow with
    ``train.gap`` between their ends.

    Parameters
    ----------
    case : Case
        The case.
    v : float
        Speed [m s-1] (creep matrices depend on it).

    Returns
    -------
    list of (VehicleBlock, float)
        Each vehicle and the x of its front end at t = 0 [m].
    """
    blocks = []
    for name in case.train.cars:
        kind, obj, fc = vehicle_spec(case, name)
        if kind == "car23":
            blocks.append(_car23_block(name, obj, v, fc))
        elif kind == "axle_loads":
            blocks.append(_axle_block(name, obj, fc))
        else:
            blocks.append(_sprung_block(name, obj, fc))
    out, front = [], 0.0
    for b in blocks:
        out.append((b, front))
        front -= b.length + case.train.gap
    shift = -case.analysis.run_in - out[0][1] - out[0][0].axle_x[0]
    return [(b, x + shift) for b, x in out]


def wheel_spread(case) -> float:
    """Distance between the first and the last axle of ``train.cars`` [m].

    Parameters
    ----------
    case : Case
        The case (``train.cars``, ``train.gap`` and the vehicles' axle positions).

    Returns
    -------
    float
        max x − min x over every axle of the train at one instant [m].
    """
    x = np.concatenate([front + b.axle_x for b, front in build_train(case, case.analysis.speed_kmh
                                                                     / 3.6)])
    return float(x.max() - x.min())
