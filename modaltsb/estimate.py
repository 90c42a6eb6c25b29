"""What a run will cost, from the case alone: sizes, steps, columns, time and memory.

Nothing big is built.  The DOF counts of the structure follow in closed form from the mesh
rules of :mod:`modaltsb.structure.builder` (the tests check them against
:func:`~modaltsb.reduction.synthesis.build_structure`); the time step and the step count
come from :func:`~modaltsb.solvers.deterministic.time_step` and the train's geometry (the
vehicle blocks: milliseconds); the columns from the irregularity grid (PEM) or the sample
count (Monte Carlo).  Time and memory then come from a cost model calibrated on measured
runs of the project's 2-core machine (``docs/performance.md``, ``docs/random.md``; the model
and its constants are in ``docs/getting-started.md``).  It is an estimate: expect a factor
of about two either way, more on another machine.

``modaltsb describe CASE`` prints it; ``modaltsb run`` prints it before a long run and
refuses a run whose memory would exceed what the machine has (unless ``--force``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from modaltsb.case import Case
from modaltsb.errors import CaseError

__all__ = ["ComponentCount", "Estimate", "structure_counts", "structure_memory", "estimate",
           "available_memory",
           "format_bytes", "format_seconds", "COST"]

#: The cost model's constants: (value, unit, where it was measured).
COST = {
    "ref_dofs": (20616, "1", "unreduced FE model of the default case"),
    "ref_inputs": (128, "1", "wheel-rail inputs of the default 8-car train (16 per car)"),
    "ref_modes": (4887, "1", "system modes up to 300 Hz of the default FE model"),
    "ref_cutoff_hz": (300.0, "Hz", "cut-off of those system modes"),
    "step_base": (0.73e-3, "s", "per-step overhead (Python, contact rows), fitted to the FE "
                  "default case (3.75 ms per step) and a one-span, one-car case (1.43 ms), "
                  "mirror split on"),
    "step_per_dof": (3.1e-8, "s", "two half-size Cholesky solves per step (mirror split), "
                     "2 x 0.32 ms at 20 616 DOFs"),
    "step_per_dof_whole": (1.02e-7, "s", "two whole Cholesky solves per step (a profile: no "
                           "mirror parity), 2 x 1.05 ms at 20 616 DOFs"),
    "step_per_input": (18.6e-6, "s", "compliance products and contact system per wheel-rail "
                       "input and step"),
    "moving_load_step": (1.5e-5, "s", "moving loads, the fixed part of a step (force history, "
                         "compiled steps): HSLM-A1 over 9 spans, 576 DOFs, 0.8 s for 16 801 "
                         "steps with the half of step_per_dof_whole, warm (a fresh process "
                         "adds 0.3-0.9 s to load the compiled kernels)"),
    "cb_step_per_entry": (13.4e-9, "s", "Craig-Bampton dense component blocks, per n^2 of "
                          "the placed components' FE DOFs n (250 ms per step, default case)"),
    "build_per_dof": (5.8e-5, "s", "model build and mirror check, 1.2 s for the default FE "
                      "model"),
    "slot_solve": (3.7e-4, "s", "compliance column of one rail DOF under the train (one "
                   "column of a many-column solve; 0.37 ms over 4 610 columns)"),
    "column_fe_per_dof": (0.0730e-3 / 20616, "s", "exact stepper: solves and sparse "
                          "products per column and step on the mirror halves (0.073 ms at "
                          "20 616 DOFs), refitted with the next term kept to the whole "
                          "default PEM of the ninth round (chunks of 32-48 columns): "
                          "18 min 25 s on 2 workers"),
    "column_fe_per_input": (0.046e-3 / 128, "s", "exact stepper: contact rows and system "
                            "per column and step (0.046 ms at 128 inputs); the two split "
                            "62 : 38 as a profile of the step, fitted to the whole default "
                            "PEM of the seventh round: 23 min 59 s on 2 workers, 116 ms per "
                            "step for 1 601 columns in a window of 54 %"),
    "column_fe_whole": (2.2, "1", "solves and products per column on the whole structure "
                        "over a mirror half's (Monte Carlo with a measured profile): Monte "
                        "Carlo N = 200 on the whole structure, 76 ms per step on 2 workers"),
    "column_modal": (0.44e-3, "s", "system-mode stepper per column and step at 4 887 modes "
                     "and 128 inputs (PEM, one worker: 0.70 s per step for 1 601 columns)"),
    "mc_harmonic": (0.29e-9, "s", "Monte Carlo sample synthesis per input, harmonic and step "
                    "(3 ms per step for 100 samples, 128 inputs, 4 x 200 harmonics, evaluated "
                    "at the 32 distinct wheel positions)"),
    "peak_point": (5.4e-6, "s", "PEM's expected maxima per response element and time in "
                   "one process (the default PEM: 13.9 s on 2 workers for 425 elements and "
                   "12 057 times), divided among the workers; the dataset and file add "
                   "seconds"),
    "eigen": (800.0, "s", "system-mode eigensolution of the default FE model to 300 Hz"),
    "worker_exponent": (0.83, "1", "speed-up W^0.83 with W workers (2 workers: PEM 1.6, "
                        "Monte Carlo 2.0)"),
    "mem_base": (0.2e9, "B", "Python, numpy, scipy, xarray loaded"),
    "mem_per_dof": (15e3, "B", "structure matrices and factors per DOF, fitted to the FE "
                    "default case (1.19 GB peak)"),
    "mem_record": (3 * 8, "B", "recorded responses per element and time (three copies)"),
    "mem_column_unknown": (80, "B", "block state per real column and unknown (ten float64 "
                           "arrays)"),
    "mem_worker": (0.15e9, "B", "a forked worker's own pages"),
    "mem_eigen_factor": (7.0, "1", "eigensolution peak over the modes' size (5.5 GB for "
                         "0.8 GB of modes)"),
}


def _c(name: str) -> float:
    return COST[name][0]


@dataclass(frozen=True)
class ComponentCount:
    """One distinct component of the structure.

    Attributes
    ----------
    kind : str
        ``span``, ``approach`` or ``pier``.
    count : int
        Placed copies [1].
    n_dofs : int
        DOFs of one copy, interface included [1].
    n_interface : int
        Interface DOFs of one copy [1].
    n_reduced : int or None
        Craig–Bampton coordinates of one copy (modes + enrichment + interface), when counted.
    n_modes : int or None
        Fixed-interface modes kept in one copy, when counted.
    """

    kind: str
    count: int
    n_dofs: int
    n_interface: int
    n_reduced: int | None = None
    n_modes: int | None = None


@dataclass(frozen=True)
class Estimate:
    """Sizes and the estimated cost of a run (see the module docstring).

    Attributes
    ----------
    method : str
        ``analysis.method``.
    components : tuple of ComponentCount
        Distinct components.
    n_dofs : int
        DOFs of the unreduced FE model [1].
    n_coordinates : int or None
        Structural coordinates of the time integration (None: not known before the run).
    n_system_modes : int or None
        System modes (``reduction.system_modes = "truncated"``; an estimate) [1].
    n_vehicles, n_wheelsets, n_vehicle_dofs, n_inputs : int
        Train sizes [1]; inputs are the wheel-rail contact rows.
    dt : float
        Time step [s].
    n_steps : int
        Time steps [1].
    duration : float
        Simulated time [s].
    n_columns : int
        Right-hand-side columns integrated (deterministic 1; PEM 2 C K + 1; Monte Carlo
        N + one mean per block) [1].
    columns_text : str
        How the columns arise.
    n_blocks, workers : int
        Blocks of columns and worker processes [1].
    time_s : float
        Estimated wall time [s].
    time_parts : dict
        name → seconds.
    memory : float
        Estimated peak memory [B].
    memory_parts : dict
        name → bytes.
    notes : tuple of str
        Remarks (what is not counted).
    window : float
        Time-averaged share of the structure in the active window (1: none).
    n_settle : int
        Steps integrated before t = 0 and not recorded (``analysis.settle_time``).
    """

    method: str
    components: tuple
    n_dofs: int
    n_coordinates: int | None
    n_system_modes: int | None
    n_vehicles: int
    n_wheelsets: int
    n_vehicle_dofs: int
    n_inputs: int
    dt: float
    n_steps: int
    duration: float
    n_columns: int
    columns_text: str
    n_blocks: int
    workers: int
    time_s: float
    time_parts: dict = field(default_factory=dict)
    memory: float = 0.0
    memory_parts: dict = field(default_factory=dict)
    notes: tuple = ()
    window: float = 1.0
    n_settle: int = 0

    def lines(self, available: float | None = None) -> list[str]:
        """The estimate as the lines ``modaltsb describe`` prints.

        Parameters
        ----------
        available : float, optional
            Memory available on this machine [B], shown beside the estimate.

        Returns
        -------
        list of str
        """
        out = []
        comps = ", ".join(
            f"{c.kind} × {c.count} ({c.n_dofs:,} DOFs, {c.n_interface} interface)"
            for c in self.components) or "none (rigid track)"
        out.append(f"components     {comps}")
        if self.n_system_modes is not None:
            coords = f"about {self.n_system_modes:,} system modes"
        elif self.n_coordinates is None:
            coords = "coordinates counted in the run"
        else:
            coords = f"{self.n_coordinates:,} coordinates"
        active = (f", {self.window:.0%} of them on average in the active window"
                  if self.window < 1.0 else "")
        out.append(f"structure      {self.n_dofs:,} DOFs (unreduced FE model); "
                   f"{coords} in the time integration{active}")
        kept = [f"{c.kind} {c.n_modes}" for c in self.components if c.n_modes is not None]
        if kept:
            out.append(f"modes kept     fixed-interface modes per component: {', '.join(kept)}")
        if self.n_system_modes is not None:
            out.append(f"system modes   about {self.n_system_modes:,} (estimated from the DOFs "
                       "and the cut-off; counted in the run)")
        out.append(f"train          {self.n_vehicles} vehicles, {self.n_wheelsets} wheelsets, "
                   f"{self.n_vehicle_dofs} vehicle DOFs, {self.n_inputs} wheel-rail inputs")
        settle = (f"; {self.n_settle:,} more before t = 0, unrecorded: analysis.settle_time"
                  if self.n_settle else "")
        out.append(f"time steps     {self.n_steps:,} of {self.dt:.4g} s "
                   f"({self.duration:.4g} s simulated, {self.n_steps + 1:,} output times"
                   f"{settle})")
        out.append(f"columns        {self.n_columns:,} ({self.columns_text}); "
                   f"{self.n_blocks} block(s) on {self.workers} worker(s)")
        parts = ", ".join(f"{k} {format_seconds(v)}" for k, v in self.time_parts.items()
                          if v >= 0.5)
        out.append(f"time           about {format_seconds(self.time_s)}"
                   + (f" ({parts})" if parts else ""))
        mparts = ", ".join(f"{k} {format_bytes(v)}" for k, v in self.memory_parts.items()
                           if v >= 0.05e9)
        mem = f"memory         about {format_bytes(self.memory)} at the peak"
        if mparts:
            mem += f" ({mparts})"
        if available is not None:
            mem += f"; {format_bytes(available)} available on this machine"
        out.append(mem)
        for n in self.notes:
            out.append(f"note           {n}")
        out.append("               (an estimate from the cost model of docs/getting-started.md,"
                   " calibrated on the project's 2-core machine: expect a factor of about 2)")
        return out


def format_seconds(s: float) -> str:
    """A duration for people: ``"45 s"``, ``"4 min 31 s"``, ``"2 h 10 min"``, ``"3e+05 days"``.

    Parameters
    ----------
    s : float
        Seconds [s].

    Returns
    -------
    str
    """
    if not math.isfinite(s):
        return "forever"
    if s < 10:
        return f"{s:.1f} s"
    if s < 60:
        return f"{s:.0f} s"
    if s < 3600:
        m, r = divmod(int(round(s)), 60)
        return f"{m} min {r} s"
    if s < 86400 * 3:
        h, r = divmod(int(round(s)), 3600)
        return f"{h} h {r // 60} min"
    return f"{s / 86400:.3g} days"


def format_bytes(b: float) -> str:
    """A size for people in decimal units: ``"850 MB"``, ``"1.2 GB"``, ``"4.3e+04 GB"``.

    Parameters
    ----------
    b : float
        Bytes [B].

    Returns
    -------
    str
    """
    if b < 1e9:
        return f"{b / 1e6:.0f} MB"
    if b < 1e13:
        return f"{b / 1e9:.3g} GB"
    return f"{b / 1e9:.2g} GB"


def available_memory() -> float:
    """Memory this machine can give a new run now [B].

    ``MemAvailable`` of /proc/meminfo (Linux), else the physical memory from
    :func:`os.sysconf`.

    Returns
    -------
    float
        Bytes; inf when unknown.
    """
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except (OSError, ValueError, IndexError):
        pass
    try:
        return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return math.inf


# --------------------------------------------------------------------------- structure
def _n_fasteners(length: float, spacing: float) -> int:
    """Fasteners of a component (:func:`~modaltsb.structure.builder.rail_nodes`)."""
    return max(1, int(round(length / spacing)))


def _track_dofs(case: Case, length: float) -> int:
    """Two rails and the slab of a component: (fasteners + 2 ends) nodes × 5 DOFs each."""
    return 3 * (_n_fasteners(length, case.track.fastener_spacing) + 2) * 5


def structure_counts(case: Case) -> tuple[tuple[ComponentCount, ...], int]:
    """Components and the DOFs of the unreduced FE model, in closed form.

    Members along x keep 5 DOFs per node (uy, uz, rx, ry, rz), piers 3 (uy, uz, rx); a
    component of length ℓ carries round(ℓ / fastener_spacing) fasteners and so that many
    + 2 rail and slab nodes; rigid supports fix uy, uz, rx at both girder ends; bearing
    seats (elastic supports) add 3 DOFs per girder end; neighbouring components share the
    15 track DOFs of their joint and the 3 DOFs of a bearing line; abutments (and every
    bearing line when ``pier_height = 0``) are grounded.

    Parameters
    ----------
    case : Case
        The case.

    Returns
    -------
    components : tuple of ComponentCount
    n_dofs : int
        DOFs of the unreduced FE model [1] (0 for rigid track).
    """
    t, b, a = case.track, case.bridge, case.approach
    if t.kind == "rigid":
        return (), 0
    slab, elastic = t.kind == "slab", b.supports == "elastic"
    n_s = b.n_spans
    span = (b.girder_elements + 1) * 5 - (0 if elastic else 6)
    span_iface = 0
    if slab:
        span += _track_dofs(case, b.span_length)
        span_iface += 30
    if elastic:
        span += 6
        span_iface += 6
    comps = [ComponentCount("span", n_s, span, span_iface)]
    n_before = n_after = 0
    if slab:
        seg = a.segment_length
        n_before = math.ceil(a.length_before / seg - 1e-9)
        n_after = math.ceil(a.length_after / seg - 1e-9)
        if n_before + n_after:
            comps.append(ComponentCount("approach", n_before + n_after,
                                        _track_dofs(case, seg), 30))
    n_pier = n_s - 1 if (elastic and b.pier_height > 0 and n_s > 1) else 0
    if n_pier:
        comps.append(ComponentCount("pier", n_pier, 3 * b.pier_elements, 3))
    shared = 15 * (n_before + n_s + n_after + 1) if slab else 0
    if elastic:
        ground_lines = 2 if n_pier else n_s + 1
        shared += 3 * (n_s + 1) - 3 * ground_lines
    n = sum(c.count * (c.n_dofs - c.n_interface) for c in comps) + shared
    return tuple(comps), n


def structure_memory(case: Case) -> dict:
    """Memory of building the structure and factorising it once (``modaltsb modes``).

    Parameters
    ----------
    case : Case
        The case.

    Returns
    -------
    dict
        ``{"base": B, "structure": B}``: the interpreter and the matrices with one factor
        (twice the per-DOF cost of a run's structure) [B].
    """
    _, n = structure_counts(case)
    return {"base": _c("mem_base"), "structure": 2 * _c("mem_per_dof") * n}


def reduced_counts(case: Case, components: tuple, max_dofs: int = 5000) -> tuple:
    """The Craig–Bampton sizes of small components, by reducing them (a few seconds).

    Parameters
    ----------
    case : Case
        The case (``reduction.method = "craig_bampton"``).
    components : tuple of ComponentCount
        From :func:`structure_counts`.
    max_dofs : int
        Components with more DOFs are left uncounted [1].

    Returns
    -------
    tuple of ComponentCount
        With ``n_reduced`` and ``n_modes`` where counted.
    """
    from dataclasses import replace

    from modaltsb.reduction.craig_bampton import reduce_component
    from modaltsb.structure.builder import build_approach, build_pier, build_span

    builders = {"span": build_span, "approach": build_approach, "pier": build_pier}
    out = []
    for c in components:
        if c.n_dofs > max_dofs:
            out.append(c)
            continue
        rc = reduce_component(builders[c.kind](case), case.reduction)
        out.append(replace(c, n_reduced=int(rc.n_reduced), n_modes=int(rc.n_modes)))
    return tuple(out)


# --------------------------------------------------------------------------- the run
def _profile_spacing(path: str) -> float | None:
    """Smallest x spacing of a profile CSV [m], or None when it cannot be read (the run
    reports that)."""
    import numpy as np

    p = Path(path)
    if not p.is_file():
        return None
    try:
        x = np.loadtxt(p, delimiter=",", skiprows=1, usecols=0, ndmin=1)
        dx = np.diff(x)
    except (ValueError, OSError):
        return None
    if dx.size == 0 or not np.all(np.isfinite(dx)) or np.min(dx) <= 0:
        return None
    return float(np.min(dx))


def _component_map(case: Case, blocks):
    """The rail map T (Z_L, Z_R, Y_L, Y_R) × C, the components that reach at least one
    wheel-rail input of the train (live), and the mirror-symmetric (vertical, gauge) and
    antisymmetric (alignment, cross level) columns of T."""
    import numpy as np

    from modaltsb.interaction.irregularity import rail_map

    row = {("Z", "left"): 0, ("Z", "right"): 1, ("Y", "left"): 2, ("Y", "right"): 3}
    rows = sorted({row[(d, s)] for b, _ in blocks for d, s in zip(b.input_dir, b.input_side)})
    T = rail_map(tuple(case.irregularity.components))
    live = np.any(T[rows] != 0.0, axis=0) if rows else np.zeros(T.shape[1], bool)
    sym = (T[0] == T[1]) & (T[2] == -T[3])
    anti = (T[0] == -T[1]) & (T[2] == T[3]) & ~sym
    return T, live, sym, anti


def _live_components(case: Case, blocks) -> int:
    """Irregularity components that reach at least one wheel-rail input."""
    return int(_component_map(case, blocks)[1].sum())


def _parity_groups(case: Case, blocks) -> list[int]:
    """Live components per mirror parity group of PEM (``solvers.pem._parity_blocks``): the
    symmetric ones (vertical, gauge), the antisymmetric ones (alignment, cross level), any
    other; empty groups left out."""
    _, live, sym, anti = _component_map(case, blocks)
    groups = (live & sym, live & anti, live & ~sym & ~anti)
    return [int(g.sum()) for g in groups if g.any()]


def _monte_carlo_halves(case: Case, blocks, whole: bool) -> tuple[int, int]:
    """(half runs per block, halves per sample) of a Monte Carlo run
    (:mod:`modaltsb.solvers.montecarlo`): the mean and the symmetric components (vertical,
    gauge) on the symmetric half, the antisymmetric ones (alignment, cross level) on the
    other; (1, 1) for a ``whole`` structure (modal, none) or a run with a profile."""
    import numpy as np

    if whole or case.irregularity.profile:
        return 1, 1
    T, _, sym, anti = _component_map(case, blocks)
    nonzero = np.any(T != 0.0, axis=0)      # a column both sym and anti is all zero
    anti, sym = bool(np.any(anti & nonzero)), bool(np.any(sym & nonzero))
    return 1 + anti, int(sym) + int(anti)


def _time_grid(case: Case, blocks) -> tuple[float, int, float]:
    from modaltsb.solvers.deterministic import time_step

    a, ir = case.analysis, case.irregularity
    v = a.speed_kmh / 3.6
    axles = [front + x for b, front in blocks for x in b.axle_x]
    x_last = min(axles)
    if a.duration > 0:
        duration = a.duration
    elif case.track.kind == "rigid":
        raise CaseError("analysis.duration = 0: a run on rigid track (track.kind = 'rigid') "
                        "needs analysis.duration > 0 [s]")
    else:
        duration = (case.bridge.n_spans * case.bridge.span_length + a.run_out - x_last) / v
    f_exc = v / ir.wavelength_min if a.method in ("pem", "monte_carlo") else 0.0
    if ir.profile:
        dx = _profile_spacing(ir.profile)
        if dx is not None:
            f_exc = max(f_exc, v / (2 * dx))
    dt = time_step(case, f_exc)
    return dt, max(1, int(math.ceil(duration / dt - 1e-9))), duration


def window_fraction(case: Case, blocks, duration: float) -> float:
    """Time average of the share of the track inside the active window
    (:mod:`modaltsb.solvers.window`) over the run, or 1 without a window.

    The front edge is ``analysis.window_m`` (plus the 10 m step) beyond the first wheel or
    the bridge's end, whichever is further; the back edge the same distance behind the last
    wheel, but no further than the bridge's start: the approach next to a bridge moves with
    it (on the default case the edge stopped 2.8 m before the bridge, measured).

    Parameters
    ----------
    case : Case
        The case.
    blocks : list
        (vehicle block, x of its front at t = 0 [m]) of each vehicle.
    duration : float
        Simulated time [s].

    Returns
    -------
    float
        In (0, 1].
    """
    import numpy as np

    from modaltsb.solvers.window import WindowSpec

    w = case.analysis.window_m
    x0 = -case.approach.length_before
    bridge = case.bridge.n_spans * case.bridge.span_length
    x1 = bridge + case.approach.length_after
    axles = [front + x for b, front in blocks for x in b.axle_x]
    if w <= 0 or not axles or x1 <= x0:
        return 1.0
    t = np.linspace(0.0, duration, 201)
    v = case.analysis.speed_kmh / 3.6
    hi = np.minimum(x1, np.maximum(max(axles) + v * t, bridge) + w + WindowSpec(w, w).step)
    lo = np.maximum(x0, np.minimum(min(axles) + v * t - w, 0.0))
    return float(np.mean(np.clip(hi - lo, 0.0, x1 - x0)) / (x1 - x0))


def _response_elements(case: Case, n_cars: int, n_wheelsets: int) -> int:
    """Response values per output time (the standard responses of docs/results.md)."""
    b = case.bridge
    n = 2 * n_cars + 5 * 2 * n_wheelsets
    if case.track.kind != "rigid":
        n += 4 * b.n_spans
        if case.track.kind == "slab":
            n += 5 * b.n_spans
        if b.supports == "elastic" and b.pier_height > 0 and b.n_spans > 1:
            n += b.n_spans - 1
    return n


def estimate(case: Case, count_modes: bool = False) -> Estimate:
    """Sizes, steps, columns and the estimated time and memory of running ``case``.

    Parameters
    ----------
    case : Case
        The case.
    count_modes : bool
        Reduce the (small) Craig–Bampton components to count their modes (a few seconds;
        ``modaltsb describe`` does).

    Returns
    -------
    Estimate

    Raises
    ------
    CaseError, ModelError
        When the train cannot be built or a rigid-track run has no duration.
    """
    from modaltsb.solvers.random_common import _ARRAYS_PER_COLUMN, irregularity_grid
    from modaltsb.threads import machine_cores, resolve_workers
    from modaltsb.vehicle.train import build_train

    a, r = case.analysis, case.reduction
    method = a.method
    blocks = build_train(case, a.speed_kmh / 3.6)
    n_vehicles = len(blocks)
    n_wheelsets = sum(b.n_axles for b, _ in blocks)
    n_q = sum(b.n_q for b, _ in blocks)
    n_r = sum(b.n_r for b, _ in blocks)
    moving_loads = n_q == 0
    comps, n_dofs = structure_counts(case)
    if count_modes and r.method == "craig_bampton":
        comps = reduced_counts(case, comps)
    dt, n_steps, duration = _time_grid(case, blocks)
    # the active window runs on the mirror halves of the FE model (a deterministic or
    # Monte Carlo run with a profile runs whole)
    window = (window_fraction(case, blocks, duration)
              if r.method == "none" and r.system_modes != "truncated"
              and a.integrator == "newmark"
              and not (method in ("deterministic", "monte_carlo")
                       and case.irregularity.profile) else 1.0)
    n_t = n_steps + 1
    notes = []

    # structural coordinates
    n_modes = None
    if case.track.kind == "rigid":
        n_coord = 0
    elif r.method == "none":
        n_coord = n_dofs
    elif all(c.n_reduced is not None for c in comps):
        n_coord = sum(c.count * (c.n_reduced - c.n_interface) for c in comps) \
            + (n_dofs - sum(c.count * (c.n_dofs - c.n_interface) for c in comps))
    else:
        n_coord = None
    modal = r.system_modes == "truncated" and n_dofs > 0
    if modal:
        n_modes = max(1, min(n_dofs, int(round(
            _c("ref_modes") * n_dofs / _c("ref_dofs")
            * math.sqrt(r.system_cutoff_hz / _c("ref_cutoff_hz"))))))

    # columns and blocks
    workers = 1 if method == "deterministic" else \
        max(1, min(resolve_workers(a.workers), machine_cores()))
    n_unknown = (n_modes if modal else (n_coord if n_coord is not None else n_dofs)) \
        + n_q + 3 * n_r
    per_block = max(8, int(a.block_memory_mb * 2**20
                           // (16 * _ARRAYS_PER_COLUMN * max(n_unknown, 1))))
    # the grid's count (irregularity.n_wavenumbers = 0: the automatic one)
    n_k = irregularity_grid(case).Omega.size if method in ("pem", "monte_carlo") else 0
    if method == "pem":
        C, K = _live_components(case, blocks), n_k
        pseudo = C * K
        # the run shares the columns among the workers asked for, not the cores
        asked = max(1, resolve_workers(a.workers))
        share = per_block if asked <= 1 else max(1, min(per_block, -(-pseudo // asked)))
        # on the mirror halves each parity group is cut into blocks of its own
        mirrored = r.method == "none" and not modal and n_dofs > 0
        groups = [g * K for g in _parity_groups(case, blocks)] if mirrored else [pseudo]
        n_blocks = max(1, sum(-(-g // share) for g in groups))
        n_col = 2 * pseudo + 1
        block_cols = 2 * min(share, pseudo) + 1
        auto = " (automatic)" if case.irregularity.n_wavenumbers == 0 else ""
        col_text = f"2 × {C} components × {K:,} wavenumbers{auto} + the mean"
    elif method == "monte_carlo":
        N = a.n_samples
        B = max(1, per_block - 1)
        share = B if workers <= 1 else max(1, min(B, -(-N // workers)))
        n_blocks = max(1, -(-N // share))
        n_col = N + n_blocks
        block_cols = min(share, N) + 1
        col_text = f"{N:,} samples + one mean column per block"
    else:
        n_blocks, n_col, block_cols = 1, 1, 1
        col_text = "the train's weight" + (" and the profile" if case.irregularity.profile
                                           else "")
    w_eff = max(1, min(workers, n_blocks))
    speedup = w_eff ** _c("worker_exponent")

    # time
    tp: dict[str, float] = {}
    slots = 0.0
    if n_dofs and not moving_loads and not modal and r.method == "none":
        # rail (or girder) DOFs read by the wheels within the train's length + 4 m
        length = sum(b.length for b, _ in blocks) + case.train.gap * (n_vehicles - 1) + 4.0
        if case.track.kind == "slab":
            per_m = 2 * 5 / case.track.fastener_spacing
        else:
            per_m = 5 * case.bridge.girder_elements / case.bridge.span_length
        slots = min(float(n_dofs), length * per_m)
    tp["build"] = _c("build_per_dof") * n_dofs
    if modal:
        tp["system modes"] = (_c("eigen") * (n_dofs / _c("ref_dofs"))
                              * (n_modes / _c("ref_modes")))
        notes.append("the system-mode eigensolution is skipped when --cache already holds "
                     "the modes of this structure")
    if r.method == "craig_bampton" and n_coord is None:
        notes.append("Craig-Bampton coordinates are counted when the components are reduced "
                     "(modaltsb describe counts components up to 5 000 DOFs)")
    tp["compliance"] = slots * _c("slot_solve")
    # one column (the deterministic run, and the per-block base of the random runs)
    if r.method == "craig_bampton" and n_dofs:
        entries = sum(c.count * c.n_dofs ** 2 for c in comps)
        base_step = _c("step_base") + _c("cb_step_per_entry") * entries
    elif moving_loads:
        base_step = _c("moving_load_step") + 0.5 * _c("step_per_dof_whole") * n_dofs
    else:
        # a profile has no mirror parity: the whole structure is solved
        per_dof = _c("step_per_dof_whole" if case.irregularity.profile else "step_per_dof")
        base_step = (_c("step_base") + per_dof * (n_modes if modal else n_dofs * (
                         1.0 if case.irregularity.profile else window))
                     + _c("step_per_input") * n_r)
    # the steps before t = 0 (analysis.settle_time): every block with the train's weight
    # (the deterministic run, every Monte Carlo block, PEM's first block) integrates them,
    # PEM's other blocks too when a wheel is in the irregular zone before t = 0; moving
    # loads skip them when they stand before the bridge on rigid ground (no track)
    from modaltsb.solvers.deterministic import settle_steps
    n_settle = settle_steps(a.settle_time, dt)
    if moving_loads and case.track.kind == "none" and a.run_in > 0:
        n_settle = 0
    start = case.irregularity.start
    excited_early = start != "auto" and float(start) < -a.run_in
    if method == "deterministic":
        tp["time steps"] = (n_steps + n_settle) * base_step
    else:
        if modal:
            per_col = (_c("column_modal") * (n_modes / _c("ref_modes"))
                       * (max(n_r, 1) / _c("ref_inputs")))
        else:
            # a real column on its mirror half, in the window; a Monte Carlo sample is a
            # column on each half (its symmetric and antisymmetric components, stepped in
            # turn), or with a profile one column on the whole structure
            whole = method == "monte_carlo" and bool(case.irregularity.profile)
            per_col = (_c("column_fe_per_dof") * (n_coord if n_coord is not None else n_dofs)
                       * (_c("column_fe_whole") if whole else window)
                       + _c("column_fe_per_input") * n_r)
        runs = 1
        if method == "monte_carlo":
            # half runs of a block and halves a sample is solved on (its parities)
            runs, halves = _monte_carlo_halves(case, blocks, modal or not n_dofs)
            per_col = (halves * per_col + _c("mc_harmonic") * n_r
                       * n_k * len(case.irregularity.components))
        tp["time steps"] = n_steps * (n_blocks * runs * base_step + n_col * per_col) / speedup
        settled = n_blocks if method == "monte_carlo" or excited_early else 1
        tp["time steps"] += n_settle * settled * (runs * base_step + n_col / n_blocks
                                                   * per_col) / min(speedup, settled)
        if method == "pem":
            # the elements shared out among the workers (random_common.expected_maxima)
            tp["expected maxima"] = (_c("peak_point")
                                     * _response_elements(case, n_vehicles, n_wheelsets) * n_t
                                     / max(1, workers))
    time_s = sum(tp.values())

    # memory
    mp: dict[str, float] = {"base": _c("mem_base")}
    mp["structure"] = _c("mem_per_dof") * n_dofs
    if modal:
        modes_b = 8.0 * n_dofs * n_modes
        mp["system modes"] = modes_b
    mp["compliance"] = 8.0 * slots * n_dofs * (w_eff if method != "deterministic" else 1)
    elements = _response_elements(case, n_vehicles, n_wheelsets)
    if method == "deterministic":
        mp["records"] = _c("mem_record") * elements * n_t
    else:
        sums = 6 if method == "pem" else 4
        mp["statistics"] = 8.0 * sums * elements * n_t * 2
        if method == "monte_carlo":
            mp["statistics"] += 8.0 * a.n_samples * elements
        if method == "pem" and case.output.psd:
            psd_t = n_t // case.output.psd_every + 1
            mp["statistics"] += 8.0 * n_k * psd_t * \
                elements * 2
        mp["blocks"] = w_eff * (_c("mem_column_unknown") * block_cols * n_unknown
                                + (_c("mem_worker") if workers > 1 else 0.0))
    run_peak = sum(mp.values())
    memory = run_peak
    if modal:
        eigen_peak = mp["base"] + mp["structure"] + _c("mem_eigen_factor") * modes_b
        if eigen_peak > run_peak:
            memory = eigen_peak
            notes.append(f"the peak is the system-mode eigensolution "
                         f"({format_bytes(eigen_peak)}); the time stepping needs "
                         f"{format_bytes(run_peak)}")
    return Estimate(method, comps, n_dofs, n_coord, n_modes, n_vehicles, n_wheelsets, n_q,
                    n_r, dt, n_steps, duration, n_col, col_text, n_blocks, workers, time_s,
                    tp, memory, mp, tuple(notes), window, n_settle)
