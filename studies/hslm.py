"""HSLM: do the EN 1991-2 HSLM-A1 … A10 trains exceed the EN 1990 deck limits on the
bridge between 150 and 420 km/h, and at which resonance speeds do the peaks lie?

Each HSLM-A train (Annex E, Table E.1: N coaches of length D, axle loads P) crosses the
bridge as moving axle loads on the girders (``track.kind = "none"``, rigid supports; the
fast moving-load path, docs/solver.md), deterministic, every 5 km/h from 150 to 420 km/h
(up to 1.2 × a 350 km/h line speed).  The span is modelled with:

- the track's mass (slab and rails of the default case) added to the girder's, as the
  permanent load it is for a design check;
- EN 1991-2 Table 6.6 damping of a prestressed concrete span: ζ = 1.0 % for L ≥ 20 m,
  ζ = 1.0 + 0.07 (20 − L) % below, as Rayleigh damping exact at f1 and f3 = 9 f1 of the
  span (and lower between them: conservative for the modes in between);
- the structure in its system modes up to twice the check's frequency band f_c =
  max(30 Hz, 1.5 f1, f3) (EN 1990 A2.4.4.2.1(4)P), diagonal damping (exact here: only the
  girders are damped) and the static residual of the higher modes; Δt resolving f_c.

The girder's midspan vertical acceleration, low-pass filtered at f_c (zero-phase
Butterworth, ``modaltsb.post.verdicts.lowpass``), against EN 1990 A2.4.4.2.1: 3.5 m s-2
for ballasted and 5.0 m s-2 for ballastless (direct-fastened) track — the paper's bridge
carries a slab track, so 5.0 governs; the midspan deflection beside L/600 (EN 1990
A2.4.4.2.3 sets it for LM71 × Φ: drawn for scale, not checked).  Resonance speeds
v_i = f1 D / i (f1 of the model, ``modaltsb.modes``) are marked.  The approaches play no
part: with no track the loads act on the girders only, so a ~400 m train needs no track
before or after the bridge.

    python studies/hslm.py            small default (seconds)
    python studies/hslm.py --full     nine spans, A1 … A10, 150 … 420 km/h (550 runs)

Small default: one 32.5 m span, HSLM-A1, 300, 330 and 360 km/h.  ``--full``: the nine
spans of the default case, the ten trains, 55 speeds.  The points run through
``modaltsb.sweep`` (a local Dask cluster; the system modes are computed once and shared),
and each point's deck value is its EN 1990 verdict (``verdict_value`` of
``deck_acceleration``).
"""

from __future__ import annotations

import warnings

import _study
import numpy as np
import xarray as xr

import modaltsb
from modaltsb.post.verdicts import LIMITS, deck_cutoff
from modaltsb.vehicle.axle_loads import HSLM_A

#: The built-in HSLM-A train names, A1 … A10.
TRAINS = tuple(f"hslm_a{k}" for k in range(1, 11))

#: EN 1990 A2.4.4.2.1(4)P deck acceleration limits [m s-2].
LIMIT_BALLASTED = LIMITS["deck_acceleration_ballasted"][0]
LIMIT_BALLASTLESS = LIMITS["deck_acceleration_ballastless"][0]


def en1991_damping(span_length: float) -> float:
    """EN 1991-2 Table 6.6 lower-limit damping of a prestressed concrete span.

    Parameters
    ----------
    span_length : float
        L [m].

    Returns
    -------
    float
        ζ [1]: 0.010 for L ≥ 20 m, 0.010 + 0.0007 (20 − L) below.
    """
    return 0.01 + (0.0007 * (20.0 - span_length) if span_length < 20.0 else 0.0)


def bridge_case(n_spans: int, overrides=None):
    """The HSLM model of the default bridge: ``n_spans`` girders, track mass on the girders,
    rigid supports, EN damping, system modes (see the module docstring).

    Parameters
    ----------
    n_spans : int
        Number of spans.
    overrides : dict or list of str, optional
        Case keys applied last (dotted keys, or ``KEY=VALUE`` strings).

    Returns
    -------
    modaltsb.Case
        The case without train and speed.
    """
    d = modaltsb.load_case()
    m = d.bridge.girder_mass + d.track.slab_mass + 2 * d.track.rail_mass
    case = modaltsb.load_case(overrides={
        "bridge.n_spans": n_spans, "track.kind": "none", "bridge.supports": "rigid",
        "bridge.girder_mass": m, "analysis.method": "deterministic",
        "bridge.damping_ratio": en1991_damping(d.bridge.span_length)})
    f1, f3, fc = deck_cutoff(case)
    case = case.replace({
        "bridge.rayleigh_band_hz": [f1, f3], "analysis.resolve_hz": fc,
        "reduction.system_modes": "truncated", "reduction.system_cutoff_hz": 2 * fc,
        "reduction.system_damping": "diagonal", "reduction.system_residual": "static"})
    return case.replace(_study.as_overrides(overrides)) if overrides else case


def first_frequency(case) -> float:
    """f1 of the model: its lowest ``girder vertical`` mode [Hz] (``modaltsb.modes``).

    Parameters
    ----------
    case : modaltsb.Case
        The HSLM model.

    Returns
    -------
    float
        f1 [Hz].
    """
    m = modaltsb.modes(case.replace({"reduction.system_modes": "none"}), n_modes=6)
    labels = list(m.label.values)
    return float(m.frequency.values[labels.index("girder vertical")])


def resonance_speeds(f1: float, D: float, v_range=(150.0, 420.0), i_max: int = 4) -> list:
    """Speeds v_i = f1 D / i [km h-1] of the load train's regular spacing D inside a range.

    Parameters
    ----------
    f1 : float
        First vertical frequency [Hz].
    D : float
        Regular load spacing (coach length) [m].
    v_range : tuple of float
        Speeds considered [km h-1].
    i_max : int
        Highest order i.

    Returns
    -------
    list of tuple
        (i, v_i [km h-1]).
    """
    return [(i, 3.6 * f1 * D / i) for i in range(1, i_max + 1)
            if v_range[0] <= 3.6 * f1 * D / i <= v_range[1]]


def main(full: bool = False, outdir=None, overrides=None, trains=None, speeds=None,
         folder=None, workers=None) -> xr.Dataset:
    """Every train at every speed through :func:`modaltsb.sweep.sweep`; envelope,
    resonance speeds, limits; figure and table.

    Parameters
    ----------
    full : bool
        Nine spans, the ten trains and 150 … 420 km/h instead of the small default.
    outdir : path-like, optional
        Output folder (default ``docs/results/hslm``).
    overrides : dict or list of str, optional
        Case keys applied last (dotted keys, or ``KEY=VALUE`` strings as ``--set``).
    trains : sequence of str, optional
        Built-in train names (default hslm_a1; full hslm_a1 … hslm_a10).
    speeds : sequence of float, optional
        Speeds [km h-1] (default 300, 330, 360; full 150, 155, …, 420).
    folder : path-like, optional
        The sweep folder (a file per finished point; rerunning resumes); default a
        temporary folder.
    workers : int, optional
        Worker processes of the local Dask cluster (default: the machine's cores).

    Returns
    -------
    xarray.Dataset
        ``acc_max`` (train, speed_kmh) [m s-2]: max over spans and time of the filtered
        midspan acceleration, ``acc_max_unfiltered`` [m s-2], ``disp_max`` [m]; attrs
        ``f1``, ``f_c`` [Hz], ``damping_ratio``, the limits.

    Raises
    ------
    RuntimeError
        When a point failed (its error text).
    """
    from modaltsb.sweep import sweep
    trains = list(trains or (TRAINS if full else ("hslm_a1",)))
    speeds = [float(v) for v in (speeds or (np.arange(150.0, 421.0, 5.0) if full
                                             else (300.0, 330.0, 360.0)))]
    base = bridge_case(9 if full else 1, overrides)
    f1_cf, f3, fc = deck_cutoff(base)
    f1 = first_frequency(base)
    out = _study.folder("hslm", outdir)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        sw = sweep(base, {"train.cars": [[t] for t in trains], "analysis.speed_kmh": speeds},
                   folder=folder, workers=workers, progress=False)
    warns = sorted({" ".join(str(w.message).split()) for w in caught})
    bad = [f"{t} at {v:g} km/h: {sw.error.values[a, b]}"
           for a, t in enumerate(trains) for b, v in enumerate(speeds)
           if sw.status.values[a, b] != "ok"]
    if bad:
        raise RuntimeError("HSLM sweep: " + "; ".join(bad))
    sw = sw.rename({"cars": "train"})
    # the EN 1990 deck check of each point: the midspan acceleration low-pass filtered at
    # f_c = deck_cutoff(case), as modaltsb.post.verdicts does it (the same case, so the same
    # f_c as here)
    acc = sw.verdict_value.sel(verdict="deck_acceleration").transpose("train", "speed_kmh")
    acc_raw = sw.girder_acc_z_max.max("span").transpose("train", "speed_kmh")
    disp = sw.girder_disp_z_max.max("span").transpose("train", "speed_kmh")
    wall = sw.wall_time.transpose("train", "speed_kmh")
    L = base.bridge.span_length
    dims = ("train", "speed_kmh")
    res = xr.Dataset(
        {"acc_max": (dims, acc.values, {"units": "m s-2", "long_name": "max over spans and time of "
                                 f"the midspan vertical acceleration, low-pass {fc:.3g} Hz"}),
         "acc_max_unfiltered": (dims, acc_raw.values, {"units": "m s-2", "long_name": "max over "
                                "spans and time of the midspan vertical acceleration"}),
         "disp_max": (dims, disp.values, {"units": "m", "long_name": "max over spans and time of "
                                   "the midspan vertical deflection"}),
         "wall_time": (dims, wall.values, {"units": "s", "long_name": "wall time of the run"})},
        coords={"train": ("train", np.array(trains, dtype=object)),
                "speed_kmh": ("speed_kmh", np.asarray(speeds, float),
                              {"units": "km h-1", "long_name": "train speed"}),
                "coach_length": ("train", np.array([_coach(t) for t in trains]),
                                 {"units": "m", "long_name": "coach length D"})})
    res.attrs.update({"f1": f1, "f1_closed_form": f1_cf, "f3": f3, "f_c": fc,
                      "damping_ratio": base.bridge.damping_ratio, "span_length": L,
                      "n_spans": base.bridge.n_spans,
                      "limit_ballasted": LIMIT_BALLASTED,
                      "limit_ballastless": LIMIT_BALLASTLESS,
                      "deflection_reference": L / 600})
    files = [_study.write_dataset(res, out / "hslm.nc", base)]
    if _study.plots_module() is not None:
        files.append(_figure(out, res, full))
    files.append(_readme(out, res, full, warns))
    _study.done(out, files)
    return res


def _coach(name: str) -> float:
    return HSLM_A[name.split("_")[1].upper()].D


def _figure(out, res, full):
    fig = _study.figure((9.0, 7.0))
    ax_a, ax_d = fig.subplots(2, 1, sharex=True)
    v = res.speed_kmh.values
    for j, t in enumerate(res.train.values):
        ax_a.plot(v, res.acc_max.sel(train=t), lw=0.7, color=f"C{j % 10}", alpha=0.7,
                  label=t.replace("hslm_a", "A"))
        ax_d.plot(v, 1e3 * res.disp_max.sel(train=t), lw=0.7, color=f"C{j % 10}", alpha=0.7)
    ax_a.plot(v, res.acc_max.max("train"), "k-", lw=1.8, label="envelope")
    ax_d.plot(v, 1e3 * res.disp_max.max("train"), "k-", lw=1.8)
    ax_a.axhline(LIMIT_BALLASTLESS, color="C3", lw=1.2, label="EN 1990 ballastless 5.0")
    ax_a.axhline(LIMIT_BALLASTED, color="C3", ls="--", lw=1.0, label="ballasted 3.5")
    ref = 1e3 * res.attrs["deflection_reference"]
    if ref < 2 * 1e3 * float(res.disp_max.max()):
        ax_d.axhline(ref, color="0.4", ls=":", lw=1.0, label="L/600 (LM71 × Φ; for scale)")
    else:
        ax_d.text(0.99, 0.95, f"L/600 = {ref:.3g} mm (LM71 × Φ), off the scale",
                  transform=ax_d.transAxes, ha="right", va="top", fontsize=7, color="0.4")
    for j, t in enumerate(res.train.values):
        for i, vi in resonance_speeds(res.attrs["f1"], float(res.coach_length.sel(train=t)),
                                      (v.min(), v.max())):
            ax_a.axvline(vi, color=f"C{j % 10}", lw=0.6, ls=(0, (2, 3)))
            ax_a.annotate(f"{t.replace('hslm_a', 'A')}/{i}", (vi, 1.0),
                          xycoords=("data", "axes fraction"), fontsize=6,
                          color=f"C{j % 10}", rotation=90, va="top", ha="right")
    ax_a.set_ylabel("deck acceleration [m s⁻²]")
    ax_d.set_ylabel("midspan deflection [mm]")
    ax_d.set_xlabel("speed [km/h]")
    for ax in (ax_a, ax_d):
        ax.grid(True, lw=0.3, alpha=0.5)
    ax_a.legend(fontsize=7, frameon=False, ncol=4, loc="upper left")
    if ax_d.get_legend_handles_labels()[0]:
        ax_d.legend(fontsize=7, frameon=False, loc="upper left")
    fig.suptitle(f"HSLM-A on {res.attrs['n_spans']} × {res.attrs['span_length']:g} m "
                 f"(f1 = {res.attrs['f1']:.3g} Hz, ζ = {100 * res.attrs['damping_ratio']:.2g} "
                 "%): envelope against speed, resonance speeds f1·D/i dotted", fontsize=10)
    return _study.save(fig, out / "envelope.png", full)


def _readme(out, res, full, warns):
    a = res.attrs
    rows = []
    for t in res.train.values:
        acc, disp = res.acc_max.sel(train=t), res.disp_max.sel(train=t)
        D = float(res.coach_length.sel(train=t))
        vres = ", ".join(f"{vi:.0f} (i = {i})" for i, vi in resonance_speeds(a["f1"], D)) \
            or "—"
        rows.append([t.replace("hslm_a", "HSLM-A"), D, float(acc.max()),
                     float(acc.speed_kmh[int(np.argmax(acc.values))]), vres,
                     1e3 * float(disp.max()),
                     float(disp.speed_kmh[int(np.argmax(disp.values))])])
    table = _study.md_table(["train", "D [m]", "max acc. [m s-2]", "at [km/h]",
                             "resonance speeds f1·D/i in 150-420 km/h", "max deflection [mm]",
                             "at [km/h]"], rows)
    env = res.acc_max.max("train")
    k = int(np.argmax(env.values))
    gov = str(res.train.values[int(np.argmax(res.acc_max.isel(speed_kmh=k).values))])
    top = float(env.max())
    summary = (
        f"Envelope maximum: **{top:.3g} m s-2** at {float(res.speed_kmh[k]):g} km/h "
        f"({gov.replace('hslm_a', 'HSLM-A')}): "
        f"{'passes' if top <= LIMIT_BALLASTLESS else 'exceeds'} the ballastless limit "
        f"{LIMIT_BALLASTLESS:g} m s-2 (the paper's slab track) and "
        f"{'passes' if top <= LIMIT_BALLASTED else 'exceeds'} the ballasted "
        f"{LIMIT_BALLASTED:g} m s-2. Largest deflection "
        f"{1e3 * float(res.disp_max.max()):.3g} mm against L/600 = "
        f"{1e3 * a['deflection_reference']:.3g} mm (for scale).")
    model = (f"{a['n_spans']} × {a['span_length']:g} m, f1 = {a['f1']:.4g} Hz from the model "
             f"(closed form of the girder with the track mass {a['f1_closed_form']:.4g} Hz), "
             f"f3 = {a['f3']:.4g} Hz, check band f_c = {a['f_c']:.4g} Hz, "
             f"ζ = {100 * a['damping_ratio']:.3g} % (EN 1991-2 Table 6.6).")
    sections = [("Result", summary), ("Model", model), ("Per train", table),
                ("Figure", "![envelope](envelope.png)"),
                ("Warnings", "\n".join(f"- {w}" for w in warns) or "None."),
                ("Run times", f"{np.nanmean(res.wall_time):.3g} s per run on average, "
                 f"{np.nansum(res.wall_time):.3g} s in all.")]
    return _study.write_readme(
        out, "HSLM-A trains", __doc__.split("\n\n")[0].replace("\n", " "), full, sections,
        "python studies/hslm.py" + (" --full" if full else ""))


if __name__ == "__main__":
    main(**vars(_study.parser(__doc__, sweep=True).parse_args()))
