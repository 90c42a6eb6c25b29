"""Mode truncation: which component-mode cut-off does the reduced model need for each
standard response, wheel–rail forces and rail displacements included, and what does it
cost?  And the bridge's first natural frequencies beside the paper's.

``modaltsb convergence`` (:func:`modaltsb.convergence.convergence`) of the Craig–Bampton
fixed-interface cut-off ``reduction.cutoff_hz`` against the unreduced FE model: the
relative error of the mean and of σ of every standard response, the coordinates, wall
time and peak memory of each run.  Then ``modaltsb.modes`` of the bridge: the first
vertical bending frequency and the second frequency beside the paper's 3D model (S2 of
../shared/docs/PARAMETERS.md: 5.58 Hz and 13.26 Hz) and the closed form of the girder alone
on rigid supports (S1: 5.72 Hz at 32.5 m).

    python studies/mode_truncation.py            small default (seconds)
    python studies/mode_truncation.py --full     default bridge, PEM, 8 wavenumbers

Small default: one 10 m span on slab track, one trailer, deterministic, 40 ms, cut-offs 50
and 200 Hz; the frequencies of one 32.5 m span of the default bridge.  ``--full``: the
default case by PEM, compared on 8 wavenumbers per component (a log-wavelength grid over
the band, column by column too), cut-offs 100, 200, 400, 800 Hz against the unreduced
model (hours per run on the project's machine today); the frequencies of the nine-span
bridge.
"""

from __future__ import annotations

import math

import _study
import xarray as xr

import modaltsb
from modaltsb.convergence import convergence, convergence_table

#: Small default: one 10 m span on slab track, 40 ms of the trailer's crossing.
SMALL = {**_study.SMALL, "analysis.duration": 0.04}

#: The paper's numbers (../shared/docs/PARAMETERS.md, Bridge): quantity → (value [Hz],
#: source).
PAPER = {
    "f1": (5.58, "S2 Table 1, 3D model: girder fundamental frequency"),
    "f2": (13.26, "S2 Table 1, 3D model: second frequency (probably lateral or pier)"),
    "f1_girder": (5.72, "S1: the girder alone on rigid supports"),
}


def girder_alone_f1(case) -> float:
    """f1 = (π / 2L²) √(EI/m) of the simply supported girder alone [Hz].

    Parameters
    ----------
    case : modaltsb.Case
        Uses ``bridge.span_length``, ``girder_E``, ``girder_I_vertical``, ``girder_mass``.

    Returns
    -------
    float
        First vertical bending frequency [Hz].
    """
    b = case.bridge
    return math.pi / (2 * b.span_length**2) * math.sqrt(b.girder_E * b.girder_I_vertical
                                                         / b.girder_mass)


def frequencies(full: bool, n_modes: int = 12) -> tuple:
    """The bridge's modes: the default bridge (``full``) or one 32.5 m span of it.

    Parameters
    ----------
    full : bool
        Nine spans with approaches (the default case) or one span without approaches.
    n_modes : int
        Modes computed.

    Returns
    -------
    tuple
        (modes dataset of :func:`modaltsb.modes`, the case).
    """
    over = {} if full else {"bridge.n_spans": 1, "approach.length_before": 0.0,
                            "approach.length_after": 0.0}
    case = modaltsb.load_case(overrides=over)
    return modaltsb.modes(case, n_modes=n_modes), case


def paper_table(modes: xr.Dataset, case) -> list:
    """Rows (quantity, paper [Hz], ours [Hz], difference [%], what ours is, likely cause).

    Parameters
    ----------
    modes : xarray.Dataset
        From :func:`modaltsb.modes`.
    case : modaltsb.Case
        The case of ``modes``.

    Returns
    -------
    list of list
    """
    f, label = modes.frequency.values, list(modes.label.values)
    i1 = label.index("girder vertical") if "girder vertical" in label else 0
    # the second kind of motion: nine equal spans give nine girder-vertical modes first
    i2 = next((i for i, lab in enumerate(label) if lab != label[i1]), len(label) - 1)
    n1 = sum(1 for lab in label[:i2] if lab == label[i1])
    t = case.track
    m_track = t.slab_mass + 2 * t.rail_mass if t.kind == "slab" else 0.0
    with_track = girder_alone_f1(case) * math.sqrt(case.bridge.girder_mass
                                                    / (case.bridge.girder_mass + m_track))

    def row(key, ours, what, cause):
        paper = PAPER[key][0]
        return [PAPER[key][1], paper, ours, 100 * (ours / paper - 1), what, cause]

    return [
        row("f1", float(f[i1]), f"mode {i1 + 1}, {label[i1]}",
            f"the girder with the track's mass on rigid supports gives {with_track:.4g} Hz "
            f"({100 * (with_track / PAPER['f1'][0] - 1):+.2g} % from the paper's): the "
            "paper's value fits rigid supports, and our elastic bearings "
            f"(bridge.bearing_stiffness_z = {case.bridge.bearing_stiffness_z:.3g} N/m each) "
            "lower f1"),
        row("f2", float(f[i2]), f"mode {i2 + 1}, {label[i2]}: the lowest mode of another "
            f"motion than f1" + (f" (after {n1} {label[i1]} modes of the equal spans, "
                                 f"{f[i1]:.4g}-{f[i2 - 1]:.4g} Hz)" if n1 > 1 else ""),
            "the paper does not say which motion its second frequency is; lateral girder "
            "modes depend on the bearings' lateral stiffness and the piers (assumed "
            "values, PARAMETERS.md)"),
        row("f1_girder", girder_alone_f1(case), "closed form of our girder inputs",
            "checks span length, E, I and mass: the girder alone, no track, rigid supports"),
    ]


def main(full: bool = False, outdir=None, overrides=None, cutoffs=None, reference: str = "none",
         wavenumbers: int | None = None) -> xr.Dataset:
    """The convergence check and the frequency comparison; table, figures, datasets.

    Parameters
    ----------
    full : bool
        The default case by PEM instead of the small default.
    outdir : path-like, optional
        Output folder (default ``docs/results/mode_truncation``).
    overrides : dict or list of str, optional
        Case keys applied last (dotted keys, or ``KEY=VALUE`` strings as ``--set``).
    cutoffs : sequence of float, optional
        Fixed-interface mode cut-offs [Hz] (default 50, 200; full 100, 200, 400, 800).
    reference : {"none", "finest"}
        The unreduced FE model or the finest cut-off.
    wavenumbers : int, optional
        PEM: wavenumbers compared per component (full default 8).

    Returns
    -------
    xarray.Dataset
        The convergence dataset (:func:`modaltsb.convergence.convergence`).
    """
    cutoffs = list(cutoffs or ((100.0, 200.0, 400.0, 800.0) if full else (50.0, 200.0)))
    case = _study.load(full, SMALL, _study.PAPER_PEM, overrides)
    if full and wavenumbers is None:
        wavenumbers = 8
    out = _study.folder("mode_truncation", outdir)
    ds = convergence(case, cutoff_hz=cutoffs, reference=reference, wavenumbers=wavenumbers,
                     cache=_study.CACHE, log=lambda text: print(f"# {text}"))
    files = [_study.write_dataset(ds, out / "mode_truncation.nc")]
    modes, mcase = frequencies(full, 24 if full else 12)
    files.append(_study.write_dataset(modes, out / "frequencies.nc"))
    plots = _study.plots_module()
    if plots is not None:
        fig = plots.figure(ds, "convergence")
        files.append(_study.save(fig, out / "convergence.png", full))
    rows = paper_table(modes, mcase)
    files.append(_readme(out, ds, modes, mcase, rows, full, plots is not None))
    _study.done(out, files)
    return ds


def _readme(out, ds, modes, mcase, rows, full, figure):
    freq = _study.md_table(
        ["mode", "f [Hz]", "dominant motion"],
        [[int(m), float(f), lab] for m, f, lab in zip(modes.mode.values,
                                                      modes.frequency.values,
                                                      modes.label.values)])
    paper = _study.md_table(["quantity (source)", "paper [Hz]", "ours [Hz]",
                             "difference [%]", "ours is", "likely cause"], rows)
    where = ("the default bridge: nine 32.5 m spans, piers, approaches" if full else
             "one 32.5 m span of the default bridge, no approaches")
    sections = [
        ("Convergence table", "Relative error against the reference, max over time and "
         "elements (`modaltsb convergence`, docs/convergence.md); the RMS variants are in "
         "`mode_truncation.nc`.\n\n" + convergence_table(ds, "markdown")),
        ("Figure", "![convergence](convergence.png)" if figure else
         "matplotlib is not installed: no figure."),
        ("The paper's frequencies", f"`modaltsb.modes` of {where} "
         f"({int(modes.n_dofs_full)} DOFs).\n\n" + paper + "\n" + freq),
    ]
    return _study.write_readme(
        out, "Mode truncation", __doc__.split("\n\n")[0].replace("\n", " "), full, sections,
        "python studies/mode_truncation.py" + (" --full" if full else ""))


if __name__ == "__main__":
    args = _study.parser(__doc__).parse_args()
    main(full=args.full, outdir=args.outdir, overrides=args.overrides)
