"""Monte Carlo (MCM) random runs: deterministic crossings of generated irregularity profiles.

Sample j of component p (MODEL.md §8) is the spectral representation
r_jp(x) = Σ_k √(2 S_p(Ω_k) ΔΩ_k) cos(Ω_k x + φ_jpk) on the same grid (Ω_k, ΔΩ_k) as PEM,
with phases from ``numpy.random.SeedSequence(analysis.seed, spawn_key=(j,))``
(:func:`~modaltsb.interaction.irregularity.sample_profiles`), modulated by the same g(x)
and mapped to the rail inputs by RAIL_MAP.  The system is linear, so sample j's response is
the mean (the train's weight and the measured profile, one column with γ = 1) plus the
response to the sample's irregularity alone (a column with γ = 0); all columns of a block
are integrated together.  Per response and time the run keeps Σ_j f_j and Σ_j f_j² of the
fluctuations f_j = y_j − mean and each sample's running maximum of |y_j|, never all samples
at all steps.  ``derailment_coefficient`` is formed per sample as Q_j/P_j (not linearised),
``offload_factor`` as (P̄ − P_j)/P̄.

On a mirror-symmetric model each block runs as two half runs stepped in turn
(:func:`~modaltsb.solvers.coupled.integrate_together`): the mean and the samples'
symmetric components (vertical, gauge) on the symmetric half, their antisymmetric ones
(alignment, cross level) on the other, added at every record into each sample's whole
response (docs/solver.md, "Monte Carlo on the mirror halves").

With ``analysis.errors = "ignore"`` a block that fails (SolverError) is split until the
failing samples are isolated; they are recorded in ``failed`` and left out of the
statistics.  See ``docs/random.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, MutableMapping

import numpy as np
import xarray as xr

from modaltsb.case import Case
from modaltsb.errors import CaseError, SolverError
from modaltsb.interaction.irregularity import sample_profiles
from modaltsb.results import global_attrs
from modaltsb.solvers.coupled import integrate, integrate_together
from modaltsb.solvers.deterministic import on_half, settle_for, standard_outputs
from modaltsb.solvers.parallel import check_workers, columns_for_workers, map_blocks
from modaltsb.solvers.random_common import (
    RandomSetup,
    add_statistics,
    check_random_limits,
    columns_per_block,
    grid_coords,
    grid_variables,
    mean_dataset,
    random_attrs,
    random_setup,
    static_wheel_loads,
)
from modaltsb.solvers.system import Excitation, StepRecord
from modaltsb.threads import resolve_workers

__all__ = ["SampleMoments", "sample_moments", "run_monte_carlo"]

_RATIOS = ("derailment_coefficient", "offload_factor")


@dataclass(frozen=True, eq=False)
class SampleMoments:
    """Sums over the successful samples, per response and time.

    Attributes
    ----------
    t : numpy.ndarray
        Times [s], shape (n_t,).
    mean : dict
        Name → deterministic mean (the γ = 1 column), (dims…, n_t).
    s1, s2 : dict
        Name → Σ_j f_j and Σ_j f_j², f_j = y_j − mean, (dims…, n_t).
    sample_max : dict
        Name → max over time of |y_j|, (dims…, N); NaN for failed samples.
    failed : numpy.ndarray of bool
        Shape (N,).
    messages : dict
        Failed sample index → error message.
    """

    t: np.ndarray
    mean: dict
    s1: dict
    s2: dict
    sample_max: dict
    failed: np.ndarray
    messages: dict

    @property
    def n_ok(self) -> int:
        """Number of successful samples."""
        return int(np.sum(~self.failed))


def _sample_irregularity(rsr: RandomSetup, samples, with_mean: bool, components=None):
    """Irregularity callable of one block: x (n_r,) → (r, r′, r″), each (n_r, n_col);
    columns [mean], then the samples in the order given.

    The phases are those of :func:`~modaltsb.interaction.irregularity.sample_profiles`;
    with a_jck = A_ck e^{iφ_jck}, d^m r_jc/dx^m = Re Σ_k a_jck (iΩ_k)^m e^{iΩ_k x}, evaluated
    as real products with the coefficients formed once per block.  ``components`` (indices
    in the case's order) keeps only those components of each sample, with the same phases:
    the parts of a sample over a partition of its components add up to the sample."""
    run = rsr.run
    mod = run.modulation
    n_r = run.model.n_r
    mean_fn = rsr.mean_irregularity
    N = len(samples)
    keep = list(range(len(rsr.components)) if components is None else components)
    if N and keep:
        prof = sample_profiles(rsr.spectra, rsr.Omega, rsr.dOmega, None,
                               run.case.analysis.seed, sample_indices=list(samples))
        order = [prof.components.index(rsr.components[c]) for c in keep]   # case order
        a = (prof.amplitude[None] * np.exp(1j * prof.phase))[:, order]   # (N, C, K)
        C = a.shape[1]
        Om = rsr.Omega
        cr = a.real.reshape(N * C, -1)
        ci = a.imag.reshape(N * C, -1)
        coef = (cr, ci, cr * Om, ci * Om, cr * Om**2, ci * Om**2)
        T = rsr.T[:, keep]                                                # (n_r, C)

    def irregularity(x):
        if N and keep:
            # the profiles at the distinct positions only (a wheel's inputs share its x)
            xu, at = np.unique(x, return_inverse=True)
            arg = np.multiply.outer(Om, xu)                                # (K, n_x)
            cs, sn = np.cos(arg), np.sin(arg)
            c0 = coef[0] @ cs - coef[1] @ sn
            c1 = -(coef[2] @ sn) - coef[3] @ cs
            c2 = -(coef[4] @ cs) + coef[5] @ sn
            # input i reads its own position: r_i = Σ_c T_ic r_c(x_i)
            c0, c1, c2 = (np.einsum("ic,jci->ij", T, c.reshape(N, C, len(xu))[:, :, at])
                          for c in (c0, c1, c2))
            g, g1, g2 = (f(x)[:, None] for f in (mod.g, mod.dg_dx, mod.d2g_dx2))
            out = [g * c0, g1 * c0 + g * c1, g2 * c0 + 2 * g1 * c1 + g * c2]
        else:
            out = [np.zeros((n_r, N))] * 3
        if with_mean:
            m = mean_fn(x) if mean_fn is not None else (np.zeros((n_r, 1)),) * 3
            out = [np.hstack([mi, oi]) for mi, oi in zip(m, out)]
        return tuple(out)

    return irregularity


class _Sums:
    """Per-block sums (merged into the run's totals only when the block succeeds)."""

    def __init__(self, n_t: int):
        self.n_t = n_t
        self.t = np.zeros(n_t)
        self.mean, self.s1, self.s2, self.smax = {}, {}, {}, {}

    def merge(self, other: "_Sums", samples, N: int, mean_too: bool) -> None:
        if mean_too:
            self.t = other.t
            self.mean.update(other.mean)
        for name in other.s1:
            if name not in self.s1:
                dims = other.s1[name].shape[:-1]
                self.s1[name] = np.zeros(dims + (self.n_t,))
                self.s2[name] = np.zeros(dims + (self.n_t,))
                self.smax[name] = np.full(dims + (N,), np.nan)
            self.s1[name] += other.s1[name]
            self.s2[name] += other.s2[name]
            self.smax[name][..., list(samples)] = other.smax[name]


class _HalfRecords:
    """The record callbacks of a block split by parity (:func:`_split`): the symmetric
    half's record keeps its responses (the mean, then each sample's symmetric part), the
    antisymmetric half's adds its own to the samples' columns and hands the sum, each
    sample's whole response, to the block's recorder."""

    def __init__(self, recorder: "_BlockRecorder", rs_sym, rs_anti, outputs: Callable):
        self.recorder, self.outputs = recorder, outputs
        self.rs_sym, self.rs_anti = rs_sym, rs_anti
        self.kept: dict | None = None
        self.t = 0.0

    def sym(self, rec: StepRecord) -> None:
        """Keep the symmetric half's responses of this instant."""
        self.kept = self.outputs(self.rs_sym, rec)
        self.t = rec.t

    def anti(self, rec: StepRecord) -> None:
        """Add the antisymmetric half's responses and hand the sums to the recorder."""
        kept, self.kept = self.kept, None
        if kept is None or rec.t != self.t:
            raise RuntimeError("Monte Carlo halves out of step")     # integrate_together
        for name, val in self.outputs(self.rs_anti, rec).items():
            if kept[name].shape[-1] == 1:        # the mean alone on the symmetric half
                kept[name] = np.concatenate([kept[name], val], axis=-1)
            else:
                kept[name][..., 1:] += val
        self.recorder.add(rec.t, kept)


def _split(rsr: RandomSetup):
    """(symmetric, antisymmetric) component indices of the case when a sample splits into
    halves of the structure: a mirror model, a non-modal structure, no measured profile
    (the mean is the train's weight, symmetric) and every component of one parity; else
    None (the samples run on the whole structure)."""
    from modaltsb.solvers.modal import is_diagonal_modal

    model = rsr.run.model
    if model.mirror is None or is_diagonal_modal(model) or rsr.mean_irregularity is not None:
        return None
    par = [model.mirror.parity(rsr.T[:, c]) for c in range(len(rsr.components))]
    if 0 in par:
        return None
    return ([c for c, p in enumerate(par) if p == 1], [c for c, p in enumerate(par) if p == -1])


class _BlockRecorder:
    """Record callback of one block (column 0 the mean, then the samples): the mean,
    Σ f, Σ f² and the running max of |mean + f|."""

    def __init__(self, rsr: RandomSetup, sums: _Sums, n_samples: int, outputs: Callable):
        self.rsr, self.sums = rsr, sums
        self.N, self.outputs = n_samples, outputs
        self.P_bar = static_wheel_loads(rsr.run)[:, :, None]
        self.n = 0

    def _add(self, name: str, n: int, f: np.ndarray, y: np.ndarray) -> None:
        s = self.sums
        if name not in s.s1:
            dims = f.shape[:-1]
            s.s1[name] = np.zeros(dims + (s.n_t,))
            s.s2[name] = np.zeros(dims + (s.n_t,))
            s.smax[name] = np.zeros(dims + (self.N,))
        s.s1[name][..., n] += f.sum(axis=-1)
        s.s2[name][..., n] += np.square(f).sum(axis=-1)
        np.maximum(s.smax[name], np.abs(y), out=s.smax[name])

    def __call__(self, rec: StepRecord) -> None:
        self.add(rec.t, self.outputs(self.rsr.run, rec))

    def add(self, t: float, out: dict) -> None:
        """Add the responses ``out`` (name → (dims…, 1 + N): the mean, then the samples'
        fluctuations) of the instant t."""
        n = self.n
        self.n += 1
        s = self.sums
        s.t[n] = t
        for name, val in out.items():
            s.mean.setdefault(name, np.zeros(val.shape[:-1] + (s.n_t,)))[..., n] = \
                val[..., 0]
        means = {name: s.mean[name][..., n] for name in out}
        if self.N == 0:
            return
        ys = {}
        for name, val in out.items():
            f = val[..., 1:]
            y = means[name][..., None] + f
            self._add(name, n, f, y)
            ys[name] = y
        if "wheel_force_z" in ys and "wheel_force_y" in ys:
            P, Q = ys["wheel_force_z"], ys["wheel_force_y"]
            Pm, Qm = means["wheel_force_z"][..., None], means["wheel_force_y"][..., None]
            with np.errstate(divide="ignore", invalid="ignore"):
                dc = Q / P
                self._add("derailment_coefficient", n, dc - Qm / Pm, dc)
            of = (self.P_bar - P) / self.P_bar
            self._add("offload_factor", n, of - (self.P_bar - Pm) / self.P_bar, of)


def sample_moments(rsr: RandomSetup, n_samples: int, errors: str = "raise",
                   outputs: Callable = standard_outputs,
                   block_columns: int | None = None,
                   progress: Callable[[int, int], None] | None = None,
                   split: bool = True) -> SampleMoments:
    """Integrate the mean and ``n_samples`` sample columns and reduce them on the fly.

    Parameters
    ----------
    rsr : RandomSetup
        The random run; the seed is ``rsr.run.case.analysis.seed``.
    n_samples : int
        Number of samples N (indices 0 … N − 1).
    errors : {"raise", "ignore"}
        What a failing sample does: abort, or be recorded and left out.
    outputs : callable
        ``outputs(run, rec) -> {name: array (dims…, n_col)}``, linear in the columns
        (default the standard responses).  With the mirror split it is called with each
        half's run (:func:`~modaltsb.solvers.deterministic.on_half`), whose ``rec.u_s``
        are half coordinates: read the structure through ``run.output_stack``, not from
        ``rec.u_s`` directly; the two halves' responses are added.
    block_columns : int, optional
        Columns per integration (default from the memory budget).

    progress : callable, optional
        ``progress(step, total)`` after every step of every block (total = blocks × steps;
        blocks repeated after a failure report nothing).
    split : bool
        On a mirror-symmetric model, integrate each sample's symmetric components on the
        symmetric half of the structure and its antisymmetric ones on the other half, in
        lockstep, and add them per record (the default); False runs every sample on the
        whole structure (the same sums to round-off: the system is linear).

    Returns
    -------
    SampleMoments

    Raises
    ------
    SolverError
        With ``errors = "raise"`` when a block fails; always when the mean column fails or
        every sample fails.
    """
    run = rsr.run
    n_t = run.n_steps + 1
    workers = resolve_workers(run.case.analysis.workers)
    # every block carries the mean column (its sums are about its own mean) and B samples
    B = max(1, int(block_columns or columns_per_block(run)) - 1)
    B = columns_for_workers(n_samples, B, workers)
    idx = list(range(n_samples))
    blocks = [idx[s:s + B] for s in range(0, n_samples, B)] or [[]]

    parts = _split(rsr) if split else None

    def integrate_block(samples: list, rec: "_BlockRecorder", prog) -> None:
        N = len(samples)
        gamma = np.zeros(N + 1)
        gamma[0] = 1.0
        if parts is None:
            integrate(run.model, Excitation(gamma, _sample_irregularity(rsr, samples, True)),
                      run.dt, run.n_steps, run.scheme, rec, progress=prog,
                      settle=run.n_settle)
            return
        # each sample as its symmetric part (with the mean) on one half of the structure
        # and its antisymmetric part on the other, stepped in turn and added per record;
        # the symmetric half carries the mean alone when no component is symmetric
        sym, anti = parts
        on_sym = samples if sym else []
        e_sym = Excitation(gamma[:len(on_sym) + 1],
                           _sample_irregularity(rsr, on_sym, True, sym), 1)
        rs_sym = on_half(run, e_sym)
        if not N or not anti:        # the mean alone, or no antisymmetric component
            integrate(rs_sym.model, e_sym, run.dt, run.n_steps, run.scheme,
                      lambda r: rec.add(r.t, outputs(rs_sym, r)), progress=prog,
                      settle=run.n_settle)
            return
        e_anti = Excitation(np.zeros(N), _sample_irregularity(rsr, samples, False, anti), -1)
        rs_anti = on_half(run, e_anti)
        halves = _HalfRecords(rec, rs_sym, rs_anti, outputs)
        integrate_together([(rs_sym.model, e_sym, halves.sym),
                            (rs_anti.model, e_anti, halves.anti)],
                           run.dt, run.n_steps, run.scheme, progress=prog,
                           settle=(run.n_settle, settle_for(rs_anti, e_anti.gravity)))

    def run_block(samples: list, first: bool, prog=None):
        """([(sums, samples, first)], {sample: message}) of one block; a failing block is
        split in halves until the failing samples are isolated (``errors = "ignore"``)."""
        local = _Sums(n_t)
        rec = _BlockRecorder(rsr, local, len(samples), outputs)
        try:
            integrate_block(samples, rec, prog)
        except SolverError as exc:
            if not samples:
                raise SolverError(f"the mean column (train weight) failed: {exc}") from None
            if errors == "raise":
                raise
            message = str(exc)       # retried below, once the failed block's frames are freed
        else:
            return [(local, samples, first)], {}
        parts, fails = [], {}
        if first:                    # the mean alone (raises if it is what fails)
            parts, fails = run_block([], True)
        if len(samples) == 1:
            return parts, {**fails, int(samples[0]): message}
        half = len(samples) // 2
        for sub in (samples[:half], samples[half:]):
            p, f = run_block(sub, False)
            parts, fails = parts + p, {**fails, **f}
        return parts, fails

    total = _Sums(n_t)
    failed = np.zeros(n_samples, dtype=bool)
    messages: dict[int, str] = {}
    def combine(i: int, result) -> None:
        parts, fails = result
        for local, samples, first in parts:
            total.merge(local, samples, n_samples, first)
        for j, msg in fails.items():
            failed[j] = True
            messages[j] = msg

    map_blocks(lambda i, step: run_block(blocks[i], i == 0, step), len(blocks), run.n_steps,
               workers, progress, combine=combine)
    if failed.all():
        raise SolverError(f"every Monte Carlo sample failed; the first: {messages[0]}")
    return SampleMoments(total.t, total.mean, total.s1, total.s2, total.smax, failed,
                         messages)


def run_monte_carlo(case: Case, cache: MutableMapping | None = None,
                    progress: Callable[[int, int], None] | None = None) -> xr.Dataset:
    """Random response of the train crossing by Monte Carlo simulation.

    Parameters
    ----------
    case : Case
        The case (``analysis.method = "monte_carlo"``, ``analysis.n_samples`` ≥ 2,
        ``analysis.seed``, ``analysis.errors``; ``[irregularity]``).
    cache : mutable mapping, optional
        Reduced components to reuse.

    progress : callable, optional
        ``progress(step, total)`` after every time step of every block of samples.

    Returns
    -------
    xarray.Dataset
        For every standard response ``<name>`` (as :func:`~modaltsb.solvers.pem.run_pem`):

        - ``<name>``: the sample mean over the successful samples;
        - ``<name>_std``: the sample standard deviation (N − 1 in the denominator);
        - ``<name>_max``: max over time of |mean| + k std (attr ``k``);
        - ``<name>_peak``: mean over the samples of max_t |y_j(t)|;
        - ``<name>_sample_max``: max_t |y_j(t)| per sample (dim ``sample``; NaN if failed).

        ``failed`` (sample) marks failed samples (``analysis.errors = "ignore"``); the
        attrs hold ``seed``, ``n_samples``, ``n_failed`` and the failure messages.
        ``derailment_coefficient`` and ``offload_factor`` are formed per sample (Q_j/P_j,
        (P̄ − P_j)/P̄), not linearised.

    Raises
    ------
    CaseError
        ``analysis.n_samples`` < 2, or as :func:`~modaltsb.solvers.pem.run_pem`.
    SolverError
        A failed block with ``analysis.errors = "raise"``; the mean failing; every sample
        failing.
    """
    a = case.analysis
    if a.n_samples < 2:
        raise CaseError(f"analysis.n_samples = {a.n_samples}: Monte Carlo needs at least 2 "
                        "samples for a standard deviation")
    check_workers(resolve_workers(a.workers))
    rsr = random_setup(case, cache)
    run = rsr.run
    sm = sample_moments(rsr, a.n_samples, a.errors, progress=progress)
    N = sm.n_ok
    ok = ~sm.failed
    P_bar = static_wheel_loads(run)[:, :, None]
    det = dict(sm.mean)
    sample_mean = {name: det[name] + sm.s1[name] / N for name in det}
    ds = mean_dataset(run, sm.t, sample_mean)
    with np.errstate(divide="ignore", invalid="ignore"):
        det["derailment_coefficient"] = det["wheel_force_y"] / det["wheel_force_z"]
    det["offload_factor"] = (P_bar - det["wheel_force_z"]) / P_bar
    for name in _RATIOS:       # sample means of the per-sample ratios
        if name in sm.s1:
            ds[name] = (ds[name].dims, det[name] + sm.s1[name] / N, ds[name].attrs)
    k = case.output.k
    peak_attrs = {"estimator": "sample mean of max over time of |y_j| over the samples"}
    for name in sm.s1:
        var = (sm.s2[name] - np.square(sm.s1[name]) / N) / (N - 1)
        std = np.sqrt(np.maximum(var, 0.0))
        smax = sm.sample_max[name]
        peak = np.mean(smax[..., ok], axis=-1)
        add_statistics(ds, name, std, k, peak, peak_attrs,
                       "per-sample ratio, not linearised" if name in _RATIOS else "")
        units = ds[name].attrs["units"]
        ds[f"{name}_sample_max"] = (("sample",) + ds[name].dims[:-1],
                                    np.moveaxis(smax, -1, 0),
                                    {"units": units, "long_name": f"max over time of "
                                     f"|{name}| in each sample"})
    ds = ds.assign_coords(grid_coords(rsr))
    ds = ds.assign_coords(
        sample=("sample", np.arange(a.n_samples), {"long_name": "sample index j (its "
                                                  "SeedSequence spawn key)"}),
        component=("component", np.array(rsr.components, dtype=object),
                   {"long_name": "irregularity component"}))
    for vname, (dims, val, attrs) in grid_variables(rsr).items():
        ds[vname] = (dims, val, attrs)
    ds["failed"] = (("sample",), sm.failed, {"long_name": "the sample failed and is left "
                                             "out of the statistics", "units": "1"})
    ds.attrs.update(global_attrs(case, "monte_carlo"))
    ds.attrs.update(random_attrs(rsr))
    ds.attrs.update({"seed": a.seed, "n_samples": a.n_samples, "n_failed": int(sm.failed.sum()),
                     "errors": a.errors, "k": k,
                     "failures": "; ".join(f"sample {j}: {m}" for j, m in
                                           sorted(sm.messages.items())) or "none",
                     "std_estimator": "sample standard deviation over the successful "
                                      "samples, N - 1 in the denominator"})
    check_random_limits(ds, run)
    return ds
