"""Track–bridge builder: components along the line (MODEL.md §4–§6).

Components follow the line, not the layers:

* ``span``: one simply supported span with its two rails, fasteners, slab, CA mortar lines,
  girder and the four bearings (two per girder end at y = ±bearing_spacing/2) up to the
  bearing seats (``support_start``, ``support_end``: uy, uz, rx);
* ``approach``: one segment of slab track on a rigid base (CA mortar to the ground);
* ``pier``: a pier fixed at its base, from the base to the bearing seat on its top.

Every component is built in its own frame (x from 0) so that identical components
(the spans, the approach segments, the piers) share one key and are reduced once.
:func:`build_layout` places them along the line and names the shared interfaces:
``joint{j}.<member>.<dof>`` for the rail and slab cross-section between the j-th and
(j+1)-th components, ``support{k}.<dof>`` for the bearing seat of bearing line k
(k = 0 … n_spans).  Bearing lines 0 and n_spans stand on abutments (rigid ground); the
interior ones on piers, or on rigid ground when ``bridge.pier_height = 0``.

Vertical levels, relative to the girder axis (z = 0): deck top at ``girder_top``, slab axis
``slab_axis_height`` above it, CA mortar acting at the slab bottom, rail axis
``rail_axis_height`` above the slab axis, fasteners at the rail foot, contact at the rail
head, bearings ``girder_bottom`` below the girder axis.  On the approaches the rigid base
stands where the deck top would be.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from modaltsb.case import Case
from modaltsb.conventions import DOF_INDEX
from modaltsb.errors import ModelError
from modaltsb.structure.assembly import (
    DOF_HORIZONTAL,
    DOF_PIER,
    Assembler,
    Component,
    Member,
    Node,
    Section,
    rayleigh,
)
from modaltsb.structure.connectors import add_layer, add_spring

__all__ = ["Levels", "levels", "rail_nodes", "build_span", "build_approach", "build_pier",
           "Placement", "Layout", "build_layout", "RAILS"]

#: Rail member names and the sign of their lateral position.
RAILS = {"rail_left": 1.0, "rail_right": -1.0}


@dataclass(frozen=True)
class Levels:
    """Heights [m] relative to the girder axis of every level used by the connectors."""

    deck: float
    cam: float
    slab: float
    fastener: float
    rail: float
    rail_head: float
    bearing: float


def levels(case: Case) -> Levels:
    """The vertical levels of the cross-section (see the module docstring).

    Parameters
    ----------
    case : Case
        The case.

    Returns
    -------
    Levels
        Heights relative to the girder axis [m].
    """
    t, b = case.track, case.bridge
    slab = b.girder_top + t.slab_axis_height
    rail = slab + t.rail_axis_height
    return Levels(deck=b.girder_top, cam=slab - t.slab_thickness / 2, slab=slab,
                  fastener=rail - t.rail_foot_depth, rail=rail,
                  rail_head=rail + t.rail_head_height, bearing=-b.girder_bottom)


def rail_nodes(length: float, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Rail/slab node coordinates and fastener positions of one component.

    n = max(1, round(length/spacing)) fasteners sit at (i + ½) length/n, so a component is
    symmetric and neighbours continue the spacing across a joint; the nodes are the
    fasteners plus the two ends.

    Parameters
    ----------
    length : float
        Component length [m].
    spacing : float
        Nominal fastener spacing [m].

    Returns
    -------
    nodes, fasteners : ndarray
        Positions along x [m] from the component start.
    """
    n = max(1, int(round(length / spacing)))
    fasteners = (np.arange(n) + 0.5) * length / n
    return np.concatenate([[0.0], fasteners, [length]]), fasteners


def _sections(case: Case) -> dict[str, Section]:
    t, b = case.track, case.bridge
    ar, br = rayleigh(t.rail_damping_ratio, *t.rayleigh_band_hz)
    as_, bs = rayleigh(t.slab_damping_ratio, *t.rayleigh_band_hz)
    ag, bg = rayleigh(b.damping_ratio, *b.rayleigh_band_hz)
    ap, bp = rayleigh(b.pier_damping_ratio, *b.rayleigh_band_hz)
    return {
        "rail": Section(t.rail_E, t.rail_G, 0.0, t.rail_I_vertical, t.rail_I_lateral,
                        t.rail_torsion_constant, t.rail_mass, t.rail_polar_inertia, ar, br),
        "slab": Section(t.slab_E, t.slab_G, 0.0, t.slab_I_vertical, t.slab_I_lateral,
                        t.slab_torsion_constant, t.slab_mass, t.slab_polar_inertia, as_, bs),
        "girder": Section(b.girder_E, b.girder_G, 0.0, b.girder_I_vertical,
                          b.girder_I_lateral, b.girder_torsion_constant, b.girder_mass,
                          b.girder_polar_inertia, ag, bg),
        # pier: local y' = global y (lateral bending, I), z' = -x (longitudinal, absent)
        "pier": Section(b.pier_E, b.pier_E / 2.4, b.pier_area, b.pier_I, b.pier_I, 1.0,
                        b.pier_mass, 0.0, ap, bp),
    }


def _member(asm: Assembler, name: str, s: np.ndarray, origin: tuple, section: Section,
            active=DOF_HORIZONTAL, vertical: bool = False, fixed=None) -> Member:
    table = asm.add_dofs(name, len(s), active, fixed)
    return Member(name, np.asarray(s, dtype=float), origin, vertical, section, table)


def _add_track(asm: Assembler, case: Case, length: float, lv: Levels, sec: dict,
               girder: Member | None) -> dict[str, Member]:
    """Rails, fasteners, slab and CA mortar of one component; girder None = rigid base."""
    t = case.track
    nodes, fasteners = rail_nodes(length, t.fastener_spacing)
    members = {}
    for name, sgn in RAILS.items():
        members[name] = _member(asm, name, nodes, (0.0, sgn * t.rail_half_gauge, lv.rail),
                                sec["rail"])
    slab = _member(asm, "slab", nodes, (0.0, 0.0, lv.slab), sec["slab"])
    members["slab"] = slab
    for m in members.values():
        asm.add_member(m)
    for name, sgn in RAILS.items():
        rail = members[name]
        y = sgn * t.rail_half_gauge
        rail_pt = (0.0, 0.0, lv.fastener - lv.rail)
        slab_pt = (0.0, y, lv.fastener - lv.slab)
        for x in fasteners:
            a, b = (slab, x, slab_pt), (rail, x, rail_pt)
            add_spring(asm, a, b, "z", t.fastener_stiffness_z, t.fastener_damping_z)
            add_spring(asm, a, b, "y", t.fastener_stiffness_y, t.fastener_damping_y)
            if t.fastener_stiffness_roll:
                add_spring(asm, a, b, "roll", t.fastener_stiffness_roll)
        top = (slab, (0.0, y, lv.cam - lv.slab))
        bottom = None if girder is None else (girder, (0.0, y, lv.cam))
        add_layer(asm, top, bottom, "z", t.cam_stiffness_z, t.cam_damping_z)
        add_layer(asm, top, bottom, "y", t.cam_stiffness_y, t.cam_damping_y)
    return members


def _track_interface(members: dict, interface: dict) -> None:
    for end, node in (("start", 0), ("end", -1)):
        for name in (*RAILS, "slab"):
            m = members[name]
            for dof in DOF_HORIZONTAL:
                interface[f"{end}.{name}.{dof}"] = int(m.node_dof[node, DOF_INDEX[dof]])


def _key(case: Case, kind: str) -> tuple:
    """Everything a component depends on, as a hashable tuple."""
    t, b = case.track, case.bridge
    if kind == "approach":
        return (kind, case.approach.segment_length, t)
    if kind == "pier":
        return (kind, b.pier_height, b.pier_elements, b.pier_E, b.pier_I, b.pier_area,
                b.pier_mass, b.pier_damping_ratio, b.rayleigh_band_hz, b.girder_bottom)
    span_fields = tuple((f.name, getattr(b, f.name)) for f in dataclasses.fields(b)
                        if f.name != "n_spans" and not f.name.startswith("pier_"))
    return (kind, t if t.kind == "slab" else t.kind, span_fields)


def build_span(case: Case) -> Component:
    """One simply supported span with its track and bearings, in its own frame.

    Parameters
    ----------
    case : Case
        The case.

    Returns
    -------
    Component
        The assembled component.
    """
    t, b = case.track, case.bridge
    lv, sec = levels(case), _sections(case)
    asm = Assembler()
    L = b.span_length
    x_g = np.linspace(0.0, L, b.girder_elements + 1)
    fixed = None
    if b.supports == "rigid":
        fixed = {0: ("uy", "uz", "rx"), b.girder_elements: ("uy", "uz", "rx")}
    girder = _member(asm, "girder", x_g, (0.0, 0.0, 0.0), sec["girder"], fixed=fixed)
    asm.add_member(girder)
    members = {"girder": girder}
    interface: dict[str, int] = {}
    if t.kind == "slab":
        members.update(_add_track(asm, case, L, lv, sec, girder))
        _track_interface(members, interface)
    if b.supports == "elastic":
        e = b.bearing_spacing / 2
        for end, x in (("support_start", 0.0), ("support_end", L)):
            seat = Node(end, (x, 0.0, lv.bearing), asm.add_dofs(end, 1, DOF_PIER))
            members[end] = seat
            for y in (e, -e):
                a = (seat, 0.0, (0.0, y, 0.0))
                g = (girder, x, (0.0, y, lv.bearing))
                add_spring(asm, a, g, "z", b.bearing_stiffness_z, b.bearing_damping_z)
                add_spring(asm, a, g, "y", b.bearing_stiffness_y, b.bearing_damping_y)
            for dof in DOF_PIER:
                interface[f"{end}.{dof}"] = int(seat.node_dof[0, DOF_INDEX[dof]])
    K, M, C = asm.matrices()
    return Component("span", L, K, M, C, tuple(asm.labels), members, interface,
                     _key(case, "span"))


def build_approach(case: Case) -> Component:
    """One segment of slab track on a rigid base, in its own frame.

    Parameters
    ----------
    case : Case
        The case.

    Returns
    -------
    Component
        The assembled component.
    """
    lv, sec = levels(case), _sections(case)
    asm = Assembler()
    L = case.approach.segment_length
    members = _add_track(asm, case, L, lv, sec, None)
    interface: dict[str, int] = {}
    _track_interface(members, interface)
    K, M, C = asm.matrices()
    return Component("approach", L, K, M, C, tuple(asm.labels), members, interface,
                     _key(case, "approach"))


def build_pier(case: Case) -> Component:
    """A pier fixed at its base; its top node is the bearing seat (uy, uz, rx).

    Parameters
    ----------
    case : Case
        The case.

    Returns
    -------
    Component
        The assembled component.
    """
    b = case.bridge
    lv, sec = levels(case), _sections(case)
    asm = Assembler()
    s = np.linspace(0.0, b.pier_height, b.pier_elements + 1)
    pier = _member(asm, "pier", s, (0.0, 0.0, lv.bearing - b.pier_height), sec["pier"],
                   active=DOF_PIER, vertical=True, fixed={0: DOF_PIER})
    asm.add_member(pier)
    interface = {f"top.{dof}": int(pier.node_dof[-1, DOF_INDEX[dof]]) for dof in DOF_PIER}
    K, M, C = asm.matrices()
    return Component("pier", 0.0, K, M, C, tuple(asm.labels), {"pier": pier}, interface,
                     _key(case, "pier"))


@dataclass(frozen=True)
class Placement:
    """A component placed on the line.

    Attributes
    ----------
    kind : str
        ``span``, ``approach`` or ``pier``.
    index : int
        Number within its kind (spans and piers from 1, approach segments from 1 in the
        travel direction).
    x0 : float
        Global x of the component's start [m] (pier: x of its bearing line).
    interface : dict
        Local interface name → global interface name.
    """

    kind: str
    index: int
    x0: float
    interface: dict


@dataclass(frozen=True)
class Layout:
    """The components along the line and their shared interfaces.

    Attributes
    ----------
    components : dict
        Kind → :class:`~modaltsb.structure.assembly.Component` (one per distinct kind).
    placements : tuple of Placement
        In the order: approach segments before, spans, approach segments after, piers.
    grounded : frozenset of str
        Global interface names held fixed (bearing seats on abutments or rigid ground).
    x_start, x_end : float
        Extent of the modelled track [m].
    """

    components: dict
    placements: tuple
    grounded: frozenset
    x_start: float
    x_end: float


def build_layout(case: Case) -> Layout:
    """Build every distinct component once and place the line (see the module docstring).

    Parameters
    ----------
    case : Case
        The case.

    Returns
    -------
    Layout
        Components, placements and grounded interfaces.

    Raises
    ------
    ModelError
        For ``track.kind = "rigid"`` (there is no structure to build).
    """
    t, b, a = case.track, case.bridge, case.approach
    if t.kind == "rigid":
        raise ModelError("track.kind = 'rigid': there is no structure to build")
    comps = {"span": build_span(case)}
    n_s, L = b.n_spans, b.span_length
    seg = a.segment_length
    n_before = n_after = 0
    if t.kind == "slab":
        n_before = math.ceil(a.length_before / seg - 1e-9)
        n_after = math.ceil(a.length_after / seg - 1e-9)
        if n_before or n_after:
            comps["approach"] = build_approach(case)
    line = ([("approach", i + 1, -(n_before - i) * seg) for i in range(n_before)]
            + [("span", k + 1, k * L) for k in range(n_s)]
            + [("approach", n_before + i + 1, n_s * L + i * seg) for i in range(n_after)])
    placements = []
    for j, (kind, idx, x0) in enumerate(line):
        local = comps[kind].interface
        gmap = {}
        for name in local:
            end, rest = name.split(".", 1)
            if end == "start":
                gmap[name] = f"joint{j}.{rest}"
            elif end == "end":
                gmap[name] = f"joint{j + 1}.{rest}"
            elif end == "support_start":
                gmap[name] = f"support{idx - 1}.{rest}"
            else:
                gmap[name] = f"support{idx}.{rest}"
        placements.append(Placement(kind, idx, x0, gmap))
    grounded = set()
    if b.supports == "elastic":
        lines = range(n_s + 1)
        pier_lines = [k for k in lines if 0 < k < n_s] if b.pier_height > 0 else []
        ground_lines = [k for k in lines if k not in pier_lines]
        grounded = {f"support{k}.{d}" for k in ground_lines for d in DOF_PIER}
        if pier_lines:
            comps["pier"] = build_pier(case)
            for k in pier_lines:
                gmap = {f"top.{d}": f"support{k}.{d}" for d in DOF_PIER}
                placements.append(Placement("pier", k, k * L, gmap))
    return Layout(comps, tuple(placements), frozenset(grounded),
                  -n_before * seg, n_s * L + n_after * seg)
