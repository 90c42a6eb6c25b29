"""Pseudo-excitation method (PEM) in the time domain (MODEL.md §9).

For component p and wavenumber Ω_k (cell width ΔΩ_k) the pseudo-irregularity at rail input
i, at x_i(t) = x_i(0) + v t, is

    r̃_i(t) = T_ip g(x_i) √(S_p(Ω_k) ΔΩ_k) exp(i Ω_k x_i),

T_ip the RAIL_MAP coefficient of the input (Z_L = z_v + Δh/2, …) and g the modulation that
starts the irregular zone; its x-derivatives (with g′, g″) drive ṙ and r̈.  Every (p, k) is
one complex column of the linear time-varying coupled system; the train's weight is one
more real column (γ = 1).  The pseudo responses ỹ_pk(t) of every standard response give

    σ_y²(t) = Σ_pk |ỹ_pk(t)|²,    S_y(Ω_k, t) = Σ_p |ỹ_pk(t)|² / ΔΩ_k,

and the moments of (y, ẏ) for the expected maximum: σ̇² = Σ |dỹ/dt|²,
E[y′ẏ′] = Re Σ conj(ỹ) dỹ/dt and λ1 = Im Σ conj(ỹ) dỹ/dt, with dỹ/dt by central
differences of the recorded pseudo responses (second-order one-sided at the ends).  Columns
are integrated in blocks that fit ``analysis.block_memory_mb``; the
sums are formed on the fly, so memory does not grow with the number of columns times the
number of steps.
See ``docs/random.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, MutableMapping

import numpy as np
import xarray as xr

from modaltsb.case import Case
from modaltsb.interaction.irregularity import pseudo_excitation
from modaltsb.results import global_attrs
from modaltsb.solvers.coupled import integrate
from modaltsb.solvers.deterministic import RESPONSE_ATTRS, on_half, settle_for, standard_outputs
from modaltsb.solvers.parallel import check_workers, columns_for_workers, map_blocks
from modaltsb.solvers.random_common import (
    DERIVED,
    RATIO_PAIR,
    PairSums,
    RandomSetup,
    add_statistics,
    available_outputs,
    check_psd_names,
    check_random_limits,
    columns_per_block,
    expected_maxima,
    grid_coords,
    grid_variables,
    mean_dataset,
    random_attrs,
    random_setup,
    ratio_moments,
    ratio_psd,
    squared_unit,
    static_wheel_loads,
)
from modaltsb.solvers.system import Excitation, StepRecord
from modaltsb.threads import resolve_workers

__all__ = ["PseudoMoments", "pseudo_moments", "run_pem"]


@dataclass(frozen=True, eq=False)
class PseudoMoments:
    """Sums over the pseudo responses, per response and time.

    Attributes
    ----------
    t : numpy.ndarray
        Times [s], shape (n_t,).
    mean : dict
        Name → mean response (weight column), real, (dims…, n_t).
    var : dict
        Name → σ² = Σ |ỹ|², (dims…, n_t) [unit²].
    var_dot : dict
        Name → σ̇² = Σ |dỹ/dt|², (dims…, n_t) [unit² s-2].
    cross : dict
        Name → Σ conj(ỹ) dỹ/dt, complex, (dims…, n_t) [unit² s-1]: real part E[y′ẏ′],
        imaginary part λ1.
    psd : dict
        Name → S_y(Ω_k, t) = Σ_p |ỹ_pk|²/ΔΩ_k, (K, dims…, n_psd) [unit² m rad-1].
    psd_time : numpy.ndarray
        Times of the PSD records [s], shape (n_psd,).
    n_columns : int
        Pseudo columns integrated (components that reach no input are skipped).
    pair : PairSums or None
        Sums of the products of Q̃ and P̃ (:data:`~modaltsb.solvers.random_common.RATIO_PAIR`)
        and their derivatives, for the first-order σ of Q/P; None when the run has no
        wheel forces.
    pair_psd : numpy.ndarray or None
        Re Σ_p conj(Q̃_pk) P̃_pk / ΔΩ_k, (K, wheelset, side, n_psd) [N² m rad-1], when
        both wheel forces' PSDs are kept; else None.
    """

    t: np.ndarray
    mean: dict
    var: dict
    var_dot: dict
    cross: dict
    psd: dict
    psd_time: np.ndarray
    n_columns: int
    pair: PairSums | None = None
    pair_psd: np.ndarray | None = None


def _pseudo_irregularity(rsr: RandomSetup, cols: np.ndarray, with_mean: bool):
    """Irregularity callable of one block: x (n_r,) → (r, r′, r″), each (n_r, n_col).

    ``cols`` (B, 2) holds (component index, wavenumber index) per pseudo column.  The system
    is real, so each complex pseudo column is integrated as two real columns, Re r̃ then
    Im r̃ (columns [mean], Re_1 … Re_B, Im_1 … Im_B); the recorder puts ỹ = y_Re + i y_Im
    back together.  The mean column (first, when present) carries the measured profile or
    nothing."""
    run = rsr.run
    c_idx, k_idx = cols[:, 0], cols[:, 1]
    S = rsr.S[c_idx, k_idx]
    Om, dO = rsr.Omega[k_idx], rsr.dOmega[k_idx]
    Tc = rsr.T[:, c_idx]                                    # (n_r, B)
    mean_fn = rsr.mean_irregularity
    n_r = run.model.n_r

    def irregularity(x):
        pe = pseudo_excitation(S, dO, Om, x, run.modulation)   # each (B, n_r), complex
        out = []
        for j, part in enumerate(pe):
            z = Tc * part.T
            blocks = [z.real, z.imag]
            if with_mean:
                blocks.insert(0, np.zeros((n_r, 1)) if mean_fn is None else mean_fn(x)[j])
            out.append(np.hstack(blocks))
        return tuple(out)

    return irregularity


def _parity_blocks(rsr: RandomSetup, cols: np.ndarray, B: int) -> tuple[list, list]:
    """The pseudo columns in blocks of at most B that each keep one mirror parity (each
    group cut into blocks of equal sizes, differing by one at most).

    On a mirror-symmetric model (:mod:`modaltsb.solvers.mirror`) every component's rail
    map T[:, c] is symmetric (vertical, gauge: +1) or antisymmetric (alignment, cross
    level: −1), so its columns are solved on half the structure.  The columns are grouped
    by parity, the group of the mean's parity first (the mean, in block 0, is the train's
    weight, +1, unless a measured profile is its irregularity: 0), and each group is cut
    into blocks.  Without a mirror there is one group of parity 0.

    Returns
    -------
    blocks : list of ndarray (b, 2)
        (component, wavenumber) per column of each block.
    parities : list of int
        The parity of each block (Excitation.parity).
    """
    mirror = rsr.run.model.mirror
    if mirror is None or not len(cols):
        blocks = _even_blocks(cols, B) or [cols]
        return blocks, [0] * len(blocks)
    of = np.array([mirror.parity(rsr.T[:, c]) for c in cols[:, 0]])
    mean = 1 if rsr.mean_irregularity is None else 0
    order = [mean] + [p for p in (1, -1, 0) if p != mean]
    blocks, parities = [], []
    for p in order:
        group = _even_blocks(cols[of == p], B)
        blocks += group
        parities += [p] * len(group)
    if parities[0] != mean:          # the mean's block holds another parity's columns
        parities[0] = 0
    return blocks, parities


def _even_blocks(cols: np.ndarray, B: int) -> list:
    """``cols`` cut into the fewest blocks of at most B rows, of equal sizes differing by
    one at most (blocks of 263 and 137 columns would leave a worker idle at the end)."""
    if not len(cols):
        return []
    return np.array_split(cols, -(-len(cols) // B))


#: The cross sums of the Q/P pair kept besides each force's own sums (PairSums names).
_PAIR_SUMS = ("xy", "dxdy", "xdy", "ydx")


class _Totals:
    """Sums over all blocks (allocated at the first record of a response)."""

    def __init__(self, n_t: int, K: int, psd: set, psd_every: int):
        self.n_t, self.K, self.psd_names, self.psd_every = n_t, K, psd, psd_every
        self.n_psd = (n_t - 1) // psd_every + 1
        self.t = np.zeros(n_t)
        self.mean, self.var, self.var_dot, self.cross, self.psd = {}, {}, {}, {}, {}
        self.pair: dict[str, np.ndarray] = {}         # _PAIR_SUMS of (Q̃, P̃), complex
        self.pair_psd: np.ndarray | None = None

    def ensure_pair(self, dims: tuple) -> None:
        if not self.pair:
            self.pair = {k: np.zeros(dims + (self.n_t,), complex) for k in _PAIR_SUMS}
            if all(n in self.psd_names for n in RATIO_PAIR):
                self.pair_psd = np.zeros(dims + (self.K, self.n_psd))

    def ensure(self, name: str, dims: tuple) -> None:
        if name not in self.var:
            self.mean[name] = np.zeros(dims + (self.n_t,))
            self.var[name] = np.zeros(dims + (self.n_t,))
            self.var_dot[name] = np.zeros(dims + (self.n_t,))
            self.cross[name] = np.zeros(dims + (self.n_t,), complex)
            if name in self.psd_names:
                self.psd[name] = np.zeros(dims + (self.K, self.n_psd))

    def add(self, other: "_Totals", mean_too: bool) -> None:
        """Add the sums of another block (and take its mean and times)."""
        for name in other.var:
            self.ensure(name, other.var[name].shape[:-1])
            self.var[name] += other.var[name]
            self.var_dot[name] += other.var_dot[name]
            self.cross[name] += other.cross[name]
            if name in other.psd:
                self.psd[name] += other.psd[name]
            if mean_too:
                self.mean[name] = other.mean[name]
        if other.pair:
            self.ensure_pair(other.pair["xy"].shape[:-1])
            for key, val in other.pair.items():
                self.pair[key] += val
            if other.pair_psd is not None:
                self.pair_psd += other.pair_psd
        if mean_too:
            self.t = other.t

    def pair_sums(self) -> PairSums | None:
        """The Gram sums of (Q̃, P̃) with their derivatives, or None without wheel forces."""
        if not self.pair:
            return None
        x, y = RATIO_PAIR
        return PairSums(self.var[x], self.var[y], self.pair["xy"], self.var_dot[x],
                        self.var_dot[y], self.pair["dxdy"], self.cross[x], self.cross[y],
                        self.pair["xdy"], self.pair["ydx"])


class _BlockRecorder:
    """Record callback of one block: reduces the pseudo responses on the fly."""

    def __init__(self, rsr: RandomSetup, run, tot: _Totals, cols: np.ndarray,
                 with_mean: bool, outputs: Callable):
        self.rsr, self.run, self.tot, self.outputs = rsr, run, tot, outputs
        self.off = 1 if with_mean else 0
        self.B = len(cols)
        self.with_mean = with_mean
        self.dt = rsr.run.dt
        self.n = 0
        self.hist: dict[str, list] = {}
        k_idx = cols[:, 1]
        self.w = 1.0 / rsr.dOmega[k_idx]                        # (B,)
        self.onehot = np.zeros((len(k_idx), rsr.n_wavenumbers))
        self.onehot[np.arange(len(k_idx)), k_idx] = 1.0

    def _derivative(self, name: str, j: int, Y: np.ndarray, D: np.ndarray) -> None:
        self.tot.var_dot[name][..., j] += np.sum(D.real ** 2 + D.imag ** 2, axis=-1)
        self.tot.cross[name][..., j] += np.sum(np.conj(Y) * D, axis=-1)

    def _pair_derivatives(self, dx: list, dy: list) -> None:
        """Cross sums of (Q̃, P̃) with their derivatives, from the same differences
        (j, Y, D) as their own sums."""
        pair = self.tot.pair
        for (j, X, DX), (_, Y, DY) in zip(dx, dy):
            pair["dxdy"][..., j] += np.sum(np.conj(DX) * DY, axis=-1)
            pair["xdy"][..., j] += np.sum(np.conj(X) * DY, axis=-1)
            pair["ydx"][..., j] += np.sum(np.conj(Y) * DX, axis=-1)

    def _differences(self, h: list, n: int) -> list:
        """(j, Y_j, dY/dt at j) that the record n completes (central differences, a
        second-order one-sided one at the start)."""
        if n < 2:
            return []
        out = [(n - 1, h[-2], (h[-1] - h[-3]) / (2 * self.dt))]
        if n == 2:
            out.insert(0, (0, h[0], (4 * h[1] - 3 * h[0] - h[2]) / (2 * self.dt)))
        return out

    def _end_differences(self, h: list) -> list:
        """(j, Y_j, dY/dt at j) at the end of the record (and the start of a 2-point one)."""
        last = self.n - 1
        if last == 1:             # only two records: first-order differences
            D = (h[1] - h[0]) / self.dt
            return [(0, h[0], D), (1, h[1], D)]
        if last >= 2:             # second-order one-sided difference at the end
            return [(last, h[2], (3 * h[2] - 4 * h[1] + h[0]) / (2 * self.dt))]
        return []

    def __call__(self, rec: StepRecord) -> None:
        n = self.n
        self.n += 1
        tot = self.tot
        if self.with_mean:
            tot.t[n] = rec.t
        current, diffs = {}, {}
        for name, val in self.outputs(self.run, rec).items():
            tot.ensure(name, val.shape[:-1])
            if self.with_mean:
                tot.mean[name][..., n] = val[..., 0].real
            o, B = self.off, self.B
            Y = val[..., o:o + B] + 1j * val[..., o + B:o + 2 * B]
            A2 = Y.real ** 2 + Y.imag ** 2
            tot.var[name][..., n] += np.sum(A2, axis=-1)
            if name in tot.psd and n % tot.psd_every == 0:
                tot.psd[name][..., n // tot.psd_every] += (A2 * self.w) @ self.onehot
            h = self.hist.setdefault(name, [])                 # the last three Y
            h.append(Y)
            if len(h) > 3:
                del h[0]
            current[name] = Y
            diffs[name] = self._differences(h, n)
            for j, Yj, D in diffs[name]:
                self._derivative(name, j, Yj, D)
        x, y = RATIO_PAIR
        if x in current and y in current:
            tot.ensure_pair(current[x].shape[:-1])
            XY = np.conj(current[x]) * current[y]
            tot.pair["xy"][..., n] += np.sum(XY, axis=-1)
            if tot.pair_psd is not None and n % tot.psd_every == 0:
                tot.pair_psd[..., n // tot.psd_every] += (XY.real * self.w) @ self.onehot
            self._pair_derivatives(diffs[x], diffs[y])

    def finish(self) -> None:
        """Derivatives at the end of the record (and at the start of a 2-point record)."""
        diffs = {}
        for name, h in self.hist.items():
            diffs[name] = self._end_differences(h)
            for j, Y, D in diffs[name]:
                self._derivative(name, j, Y, D)
        x, y = RATIO_PAIR
        if x in diffs and y in diffs:
            self._pair_derivatives(diffs[x], diffs[y])


def pseudo_moments(rsr: RandomSetup, outputs: Callable = standard_outputs,
                   psd: tuple | set = (), psd_every: int = 1,
                   block_columns: int | None = None,
                   progress: Callable[[int, int], None] | None = None) -> PseudoMoments:
    """Integrate the mean and all pseudo columns and reduce them per response and time.

    Parameters
    ----------
    rsr : RandomSetup
        The random run (:func:`~modaltsb.solvers.random_common.random_setup`).
    outputs : callable
        ``outputs(run, rec) -> {name: array (dims…, n_col)}``, linear in the columns
        (default :func:`~modaltsb.solvers.deterministic.standard_outputs`).
    psd : collection of str
        Responses whose evolutionary PSD is kept.
    psd_every : int
        Keep the PSD every n-th step.
    block_columns : int, optional
        Columns per integration (default from ``analysis.block_memory_mb``, and at most a
        share of ``analysis.workers``).
    progress : callable, optional
        ``progress(step, total)`` after every step of every block (total = blocks × steps;
        every ``poll`` with worker processes).

    Returns
    -------
    PseudoMoments
    """
    run = rsr.run
    C, K = rsr.S.shape
    live = [c for c in range(C) if np.any(rsr.T[:, c] != 0.0)]
    cols = np.array([(c, k) for c in live for k in range(K)], dtype=int).reshape(-1, 2)
    workers = resolve_workers(run.case.analysis.workers)
    # B pseudo (complex) columns per block: 2 B real columns (+ the mean in block 0)
    B = block_columns or columns_per_block(run)
    B = columns_for_workers(len(cols), max(1, int(B)), workers)
    n_t = run.n_steps + 1
    blocks, parities = _parity_blocks(rsr, cols, B)

    def one_block(i: int, step) -> _Totals:
        block, with_mean = blocks[i], i == 0
        part = _Totals(n_t, K, set(psd), int(psd_every))
        gamma = np.zeros(2 * len(block) + (1 if with_mean else 0))
        if with_mean:
            gamma[0] = 1.0
        exc = Excitation(gamma, _pseudo_irregularity(rsr, block, with_mean), parities[i])
        rs = on_half(run, exc)            # one parity: integrated on that half
        rec = _BlockRecorder(rsr, rs, part, block, with_mean, outputs)
        integrate(rs.model, exc, rs.dt, rs.n_steps, rs.scheme, rec, progress=step,
                  settle=settle_for(rs, gamma))
        rec.finish()
        return part

    tot = _Totals(n_t, K, set(psd), int(psd_every))
    map_blocks(one_block, len(blocks), run.n_steps, workers, progress,
               combine=lambda i, part: tot.add(part, i == 0))
    psd_time = tot.t[::tot.psd_every]
    psd_out = {name: np.moveaxis(a, -2, 0) for name, a in tot.psd.items()}
    pair_psd = None if tot.pair_psd is None else np.moveaxis(tot.pair_psd, -2, 0)
    return PseudoMoments(tot.t, tot.mean, tot.var, tot.var_dot, tot.cross, psd_out, psd_time,
                         len(cols), tot.pair_sums(), pair_psd)


def run_pem(case: Case, cache: MutableMapping | None = None,
            progress: Callable[[int, int], None] | None = None) -> xr.Dataset:
    """Random response of the train crossing by the pseudo-excitation method.

    Parameters
    ----------
    case : Case
        The case (``analysis.method = "pem"``; ``[irregularity]`` and ``[output]`` tables).
    cache : mutable mapping, optional
        Reduced components to reuse.
    progress : callable, optional
        ``progress(step, total)`` after every time step of every block of columns.

    Returns
    -------
    xarray.Dataset
        For every standard response ``<name>`` of the run (``run_deterministic``'s list:
        ``carbody_acc_z`` … ``wheel_rail_offset_y``, ``derailment_coefficient``,
        ``offload_factor``), with its dims and ``time``:

        - ``<name>``: the mean (the train's weight and the measured profile, if any);
        - ``<name>_std``: σ(t), same dims and units;
        - ``<name>_max``: max over time of |mean| + kσ (attr ``k`` = ``output.k``);
        - ``<name>_peak``: expected maximum over the record of |y| (``output.peak_factor``,
          ``docs/random.md``);
        - ``<name>_psd`` for the names in ``output.psd``: S_y(Ω_k, t) with dims
          (``wavenumber``, dims…, ``psd_time``) [unit² m rad-1], one-sided per rad m-1,
          every ``output.psd_every`` steps.

        ``derailment_coefficient_std`` is the first-order σ of Q/P about the means Q̄(t),
        P̄(t): the σ of (Q̃ − (Q̄/P̄) P̃)/P̄ (``random_common.ratio_moments``);
        ``offload_factor_std`` = σ_P/P̄_static (exact: the factor is linear in P).  Also
        ``static_wheel_load`` [N], ``wavenumber_width`` ΔΩ_k and ``irregularity_psd``
        S_c(Ω_k).  Coordinates as ``run_deterministic`` plus ``wavenumber`` [rad m-1]
        and ``component``.

    Raises
    ------
    CaseError
        A band outside a spectrum's fitted range (unless ``irregularity.allow_extrapolation``),
        an unknown name in ``output.psd``, an invalid grid; ModelError, SolverError as
        :func:`~modaltsb.run`.

    Warns
    -----
    UserWarning
        When the mean P − 3σ_P ≤ 0 (contact loss) or |mean| + 3σ of the lateral wheel-to-rail
        offset exceeds the flange clearance.
    """
    check_workers(resolve_workers(case.analysis.workers))
    rsr = random_setup(case, cache)
    run = rsr.run
    available = available_outputs(run)
    psd_names = check_psd_names(case, available)
    internal_psd = {DERIVED[n][0] if n in DERIVED else n for n in psd_names}
    if "derailment_coefficient" in psd_names:        # Q/P needs both forces and their cross
        internal_psd |= set(RATIO_PAIR)
    pm = pseudo_moments(rsr, standard_outputs, internal_psd, case.output.psd_every,
                        progress=progress)
    ds = mean_dataset(run, pm.t, pm.mean)
    k, method = case.output.k, case.output.peak_factor
    peak_attrs = {"estimator": method,
                  "comment": "Rice crossing rates of the non-stationary Gaussian response, "
                             f"{method} first-passage law (docs/random.md)"}
    P_bar = static_wheel_loads(run)[:, :, None]
    x, y = RATIO_PAIR
    stats = {name: (pm.mean[name], pm.var[name], pm.var_dot[name], pm.cross[name])
             for name in pm.var}
    if "offload_factor" in ds:           # (P̄ − P)/P̄: linear in P, σ_P/P̄ is exact
        s2 = 1.0 / np.square(P_bar)
        stats["offload_factor"] = (ds.offload_factor.values, pm.var[y] * s2,
                                   pm.var_dot[y] * s2, pm.cross[y] * s2)
    if pm.pair is not None:              # Q/P to first order about the means Q̄(t), P̄(t)
        stats["derailment_coefficient"] = ((ds.derailment_coefficient.values,)
                                           + ratio_moments(pm.t, pm.mean[x], pm.mean[y],
                                                           pm.pair))
    # the expected maxima of all the responses, shared out among the run's workers
    peaks = expected_maxima(pm.t, {name: (mean, v, vd, cr.real, cr.imag)
                                   for name, (mean, v, vd, cr) in stats.items()},
                            method, resolve_workers(case.analysis.workers))
    for name, (mean, v, vd, cr) in stats.items():
        add_statistics(ds, name, np.sqrt(v), k, peaks[name], peak_attrs,
                       DERIVED[name][1] if name in DERIVED else "")
    every = case.output.psd_every
    for name in psd_names:
        if name == "derailment_coefficient":
            psd = ratio_psd(pm.mean[x][..., ::every], pm.mean[y][..., ::every], pm.psd[x],
                            pm.psd[y], pm.pair_psd)
        elif name == "offload_factor":
            psd = pm.psd[y] / np.square(P_bar[None])
        else:
            psd = pm.psd[name]
        units, long = RESPONSE_ATTRS[name]
        ds[f"{name}_psd"] = (("wavenumber",) + ds[name].dims[:-1] + ("psd_time",), psd,
                             {"units": squared_unit(units, "m rad-1"),
                              "long_name": f"evolutionary PSD of the {long}",
                              "convention": "one-sided in wavenumber Omega [rad m-1]: "
                                            "sum over wavenumber of psd * wavenumber_width "
                                            "= variance"})
    coords = grid_coords(rsr)
    if psd_names:
        coords["psd_time"] = ("psd_time", pm.psd_time,
                              {"units": "s", "long_name": "time of the PSD records"})
    ds = ds.assign_coords(coords)
    ds = ds.assign_coords(component=("component", np.array(rsr.components, dtype=object),
                                     {"long_name": "irregularity component"}))
    for vname, (dims, val, attrs) in grid_variables(rsr).items():
        ds[vname] = (dims, val, attrs)
    ds.attrs.update(global_attrs(case, "pem"))
    ds.attrs.update(random_attrs(rsr))
    ds.attrs.update({"n_pseudo_columns": pm.n_columns, "k": k, "peak_factor": method})
    check_random_limits(ds, run)
    return ds

