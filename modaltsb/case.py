"""Case files: TOML text → validated, frozen, picklable dataclasses.

A case is the embedded default case (``modaltsb/data/default_case.toml``) with a user's
TOML file merged over it, then the dotted ``overrides`` merged over that.  Every key is
declared once in the ``Section`` dataclasses below, with its unit, its allowed range or
choices and a one-line description; validation, the error messages and the case-file
reference (``docs/case-file.md``, checked by a test) all come from these declarations.

Rules (``docs/case-file.md``):

* a case file is UTF-8 TOML text (a byte-order mark is skipped) holding at least one key;
* unknown tables or keys are errors (:class:`~modaltsb.errors.CaseKeyError`) that suggest
  the nearest allowed name;
* a float key accepts an integer, never a boolean, and is finite unless it says ``inf``; an
  integer key accepts only integers;
* every size key (counts, lengths, speed, frequencies that set the number of elements,
  modes, columns or time steps) has a finite allowed range;
* a value outside its range or choices is a :class:`~modaltsb.errors.CaseError` naming
  the dotted key, the value and what is allowed;
* an override value is parsed as a TOML value (``3``, ``2.5e9``, ``true``, ``"slab"``,
  ``["trailer", "motor"]``) and falls back to a bare string, unless it opens a TOML list,
  table or quoted string that does not parse (a TOML syntax error of the override);
* :func:`ignored_keys` lists the keys a case sets away from their default that its methods
  do not read (:func:`modaltsb.run.check_case` warns about them with
  :class:`IgnoredKeyWarning`).
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import functools
import math
import tomllib
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Mapping

from modaltsb.errors import CaseError, CaseKeyError, CaseTypeError

__all__ = [
    "Case",
    "Track",
    "Bridge",
    "Approach",
    "Reduction",
    "Train",
    "Analysis",
    "Irregularity",
    "Output",
    "load_case",
    "parse_override",
    "case_to_toml",
    "dotted_overrides",
    "default_case_text",
    "schema",
    "allowed_text",
    "ignored_keys",
    "CaseWarning",
    "IgnoredKeyWarning",
    "ModeCutoffWarning",
    "WavenumberGridWarning",
]


class CaseWarning(UserWarning):
    """A case that runs but probably not as meant (``docs/case-file.md``, Warnings)."""


class IgnoredKeyWarning(CaseWarning):
    """A key set away from its default that the chosen methods do not read."""


class ModeCutoffWarning(CaseWarning):
    """A mode cut-off below the highest frequency the run resolves."""


class WavenumberGridWarning(CaseWarning):
    """Wavenumber cells too wide for the train: distant wheels meet correlated profiles."""


def key(doc: str, unit: str = "1", *, ge: float | None = None, gt: float | None = None,
        le: float | None = None, choices: tuple | None = None, length: int | None = None,
        max_length: int | None = None, auto: bool = False, inf: bool = False,
        zero: bool = False):
    """Declare one case key (dataclass field metadata).

    Parameters
    ----------
    doc : str
        One-line description for the case-file reference.
    unit : str
        Unit of the value ("1" for dimensionless, "-" for text).
    ge, gt, le : float, optional
        Allowed range: value ≥ ge, value > gt, value ≤ le (elementwise for lists).
    choices : tuple, optional
        Allowed values (elementwise for lists).
    length : int, optional
        Required length of a list value.
    max_length : int, optional
        Longest list value allowed.
    auto : bool
        Also accept the string ``"auto"`` (the value is then chosen by the program).
    inf : bool
        Also accept +inf for a float key (otherwise float values must be finite).
    zero : bool
        Also accept 0 beside the range ``ge``/``gt``/``le`` (0 then selects an automatic
        value).
    """
    return field(metadata=dict(doc=doc, unit=unit, ge=ge, gt=gt, le=le, choices=choices,
                               length=length, max_length=max_length, auto=auto, inf=inf,
                               zero=zero))


# --------------------------------------------------------------------------- sections
@dataclass(frozen=True)
class Track:
    """``[track]``: rails, fasteners, slab and CA mortar (MODEL.md §4)."""

    kind: str = key("track model: slab track, none (wheels act on the girder axis), "
                    "rigid (no structure)", "-", choices=("slab", "none", "rigid"))
    fastener_spacing: float = key("fastener spacing; rounded so that a whole number of "
                                  "fasteners fits each component", "m", ge=0.1)
    rail_half_gauge: float = key("half the distance between the rail centrelines (= the "
                                 "contact points of a centred wheelset)", "m", gt=0)
    rail_E: float = key("rail Young's modulus", "Pa", gt=0)
    rail_G: float = key("rail shear modulus", "Pa", gt=0)
    rail_I_vertical: float = key("rail second moment of area for vertical bending (about y)",
                                 "m4", gt=0)
    rail_I_lateral: float = key("rail second moment of area for lateral bending (about z)",
                                "m4", gt=0)
    rail_torsion_constant: float = key("rail St-Venant torsion constant", "m4", gt=0)
    rail_mass: float = key("rail mass per unit length", "kg m-1", gt=0)
    rail_polar_inertia: float = key("rail polar mass moment of inertia per unit length",
                                    "kg m", gt=0)
    rail_head_height: float = key("height of the rail head (contact point) above the rail "
                                  "axis, h_r", "m", ge=0)
    rail_foot_depth: float = key("depth of the rail foot (fastener level) below the rail "
                                 "axis", "m", ge=0)
    rail_axis_height: float = key("height of the rail axis above the slab axis", "m", gt=0)
    rail_damping_ratio: float = key("Rayleigh damping ratio of the rails", "1", ge=0, le=1)
    fastener_stiffness_z: float = key("fastener vertical stiffness, per fastener and rail",
                                      "N m-1", gt=0)
    fastener_damping_z: float = key("fastener vertical damping, per fastener and rail",
                                    "N s m-1", ge=0)
    fastener_stiffness_y: float = key("fastener lateral stiffness, per fastener and rail",
                                      "N m-1", gt=0)
    fastener_damping_y: float = key("fastener lateral damping, per fastener and rail",
                                    "N s m-1", ge=0)
    fastener_stiffness_roll: float = key("fastener rotational stiffness about x (rail roll), "
                                         "per fastener and rail", "N m rad-1", ge=0)
    slab_E: float = key("slab Young's modulus", "Pa", gt=0)
    slab_G: float = key("slab shear modulus", "Pa", gt=0)
    slab_I_vertical: float = key("slab second moment of area, vertical bending", "m4", gt=0)
    slab_I_lateral: float = key("slab second moment of area, lateral bending", "m4", gt=0)
    slab_torsion_constant: float = key("slab St-Venant torsion constant", "m4", gt=0)
    slab_mass: float = key("slab mass per unit length", "kg m-1", gt=0)
    slab_polar_inertia: float = key("slab polar mass moment of inertia per unit length",
                                    "kg m", gt=0)
    slab_thickness: float = key("slab thickness (the CA mortar acts at the slab bottom)",
                                "m", gt=0)
    slab_axis_height: float = key("height of the slab axis above the girder top (or the "
                                  "rigid base on the approaches)", "m", gt=0)
    slab_damping_ratio: float = key("Rayleigh damping ratio of the slab", "1", ge=0, le=1)
    cam_stiffness_z: float = key("CA mortar vertical stiffness per unit length, per rail line",
                                 "N m-2", gt=0)
    cam_damping_z: float = key("CA mortar vertical damping per unit length, per rail line",
                               "N s m-2", ge=0)
    cam_stiffness_y: float = key("CA mortar lateral stiffness per unit length, per rail line",
                                 "N m-2", gt=0)
    cam_damping_y: float = key("CA mortar lateral damping per unit length, per rail line",
                               "N s m-2", ge=0)
    rayleigh_band_hz: list = key("two frequencies at which rail and slab Rayleigh damping "
                                 "equals their ratio", "Hz", gt=0, length=2)


@dataclass(frozen=True)
class Bridge:
    """``[bridge]``: simply supported girders, bearings and piers (MODEL.md §5)."""

    n_spans: int = key("number of simply supported spans", "1", ge=1, le=100)
    span_length: float = key("span length (bearing line to bearing line)", "m", gt=0,
                             le=200)
    girder_elements: int = key("beam elements per girder", "1", ge=1, le=1000)
    girder_E: float = key("girder Young's modulus", "Pa", gt=0)
    girder_G: float = key("girder shear modulus", "Pa", gt=0)
    girder_I_vertical: float = key("girder second moment of area, vertical bending", "m4",
                                   gt=0)
    girder_I_lateral: float = key("girder second moment of area, lateral bending", "m4",
                                  gt=0)
    girder_torsion_constant: float = key("girder St-Venant torsion constant", "m4", gt=0)
    girder_mass: float = key("girder mass per unit length", "kg m-1", gt=0)
    girder_polar_inertia: float = key("girder polar mass moment of inertia per unit length",
                                      "kg m", gt=0)
    girder_top: float = key("distance from the girder axis up to the deck top (CA mortar "
                            "level on the bridge)", "m", ge=0)
    girder_bottom: float = key("distance from the girder axis down to the bearings", "m",
                               ge=0)
    damping_ratio: float = key("Rayleigh damping ratio of the girders", "1", ge=0, le=1)
    rayleigh_band_hz: list = key("two frequencies at which girder and pier Rayleigh damping "
                                 "equals their ratio", "Hz", gt=0, length=2)
    supports: str = key("elastic bearings (and piers), or rigid fork supports at the girder "
                        "ends", "-", choices=("elastic", "rigid"))
    bearing_spacing: float = key("lateral distance between the two bearings of a girder end",
                                 "m", gt=0)
    bearing_stiffness_z: float = key("vertical stiffness per bearing", "N m-1", gt=0)
    bearing_damping_z: float = key("vertical damping per bearing", "N s m-1", ge=0)
    bearing_stiffness_y: float = key("lateral stiffness per bearing", "N m-1", gt=0)
    bearing_damping_y: float = key("lateral damping per bearing", "N s m-1", ge=0)
    pier_height: float = key("pier height, base to bearing level (0: bearings on rigid "
                             "ground); piers stand at the interior bearing lines", "m", ge=0)
    pier_elements: int = key("beam elements per pier", "1", ge=1, le=200)
    pier_E: float = key("pier Young's modulus", "Pa", gt=0)
    pier_I: float = key("pier second moment of area (both bending directions)", "m4", gt=0)
    pier_area: float = key("pier cross-section area (axial stiffness)", "m2", gt=0)
    pier_mass: float = key("pier mass per unit length", "kg m-1", gt=0)
    pier_damping_ratio: float = key("Rayleigh damping ratio of the piers", "1", ge=0, le=1)


@dataclass(frozen=True)
class Approach:
    """``[approach]``: slab track on a rigid base before and after the bridge."""

    length_before: float = key("length of the entry approach (x < 0); rounded up to whole "
                               "segments", "m", ge=0, le=5000)
    length_after: float = key("length of the exit approach; rounded up to whole segments",
                              "m", ge=0, le=5000)
    segment_length: float = key("length of one approach component (identical segments are "
                                "reduced once)", "m", ge=1, le=200)


@dataclass(frozen=True)
class Reduction:
    """``[reduction]``: Craig–Bampton component mode synthesis (MODEL.md §6)."""

    method: str = key("reduction of the substructures", "-",
                      choices=("craig_bampton", "none"))
    cutoff_hz: float = key("keep fixed-interface modes up to this frequency (inf: no limit)",
                           "Hz", gt=0, inf=True)
    n_modes: int = key("keep at most this many fixed-interface modes per component "
                       "(0: no limit)", "1", ge=0, le=100000)
    enrichment: str = key("enrichment of the basis: rail_static adds the fixed-interface "
                          "static shapes of unit rail loads at the rail nodes", "-",
                          choices=("none", "rail_static"))
    enrichment_directions: list = key("rail nodal loads of the static enrichment: forces z, "
                                      "y; bending moments ry, rz (exact statics for a load "
                                      "between nodes); torque roll", "-",
                                      choices=("z", "y", "ry", "rz", "roll"))
    enrichment_tolerance: float = key("relative singular-value tolerance below which an "
                                      "enrichment vector counts as linearly dependent", "1",
                                      gt=0, le=1)
    system_modes: str = key("time stepping on the assembled structure (none: exact, sparse) "
                            "or on its system modes up to system_cutoff_hz (truncated: fast "
                            "for many columns)", "-", choices=("none", "truncated"))
    system_cutoff_hz: float = key("keep the system modes up to this frequency (inf: all)",
                                  "Hz", gt=0, inf=True)
    system_damping: str = key("damping in system modes: full Φᵀ C Φ (exact within the kept "
                              "modes) or its diagonal (modal damping)", "-",
                              choices=("full", "diagonal"))
    system_residual: str = key("the truncated system modes as a static residual flexibility "
                               "at the wheels (static: needs system_damping = 'diagonal' and "
                               "the newmark integrator) or dropped (none)", "-",
                               choices=("none", "static"))


@dataclass(frozen=True)
class Train:
    """``[train]``: the cars in running order (MODEL.md §3)."""

    cars: list = key("vehicles in running order (car 1 leads): names of [vehicles.<name>] "
                     "tables or built-ins 'trailer', 'motor', 'hslm_a1' … 'hslm_a10'", "-",
                     max_length=50)
    gap: float = key("distance between the ends of neighbouring cars", "m", ge=0, le=100)


@dataclass(frozen=True)
class Analysis:
    """``[analysis]``: what to compute and how to integrate (MODEL.md §7)."""

    method: str = key("analysis method: the train's weight (and profile) only; the "
                      "pseudo-excitation method; Monte Carlo", "-",
                      choices=("deterministic", "pem", "monte_carlo"))
    n_samples: int = key("Monte Carlo samples", "1", ge=1, le=100000)
    seed: int = key("seed of the Monte Carlo samples (numpy SeedSequence)", "1", ge=0,
                    le=2**63 - 1)
    errors: str = key("Monte Carlo: a failed sample aborts the run (raise) or is recorded "
                      "(ignore)", "-", choices=("raise", "ignore"))
    block_memory_mb: float = key("PEM and Monte Carlo: memory for the state of one block "
                                 "of columns integrated together (more columns per block: "
                                 "fewer passes over the crossing)", "MB", gt=0, le=1e6)
    workers: int = key("PEM and Monte Carlo: worker processes that integrate blocks of "
                       "columns at the same time (0: one per core on Linux, else 1; 1: all "
                       "blocks in this process; > 1 needs the fork start method)", "1", ge=0,
                       le=1024)
    speed_kmh: float = key("train speed", "km h-1", gt=0, le=1000)
    dt: float = key("time step (0: automatic, steps_per_period steps per period of the "
                    "highest frequency to resolve); at most a quarter period of that "
                    "frequency", "s", ge=1e-6, zero=True)
    steps_per_period: int = key("time steps per period of the highest frequency to resolve, "
                                "for the automatic dt", "1", ge=4, le=1000)
    resolve_hz: float = key("highest structural frequency to resolve (wheel-track P2 band): "
                            "sets the automatic dt and the coarsest dt allowed", "Hz", gt=0,
                            le=10000)
    window_m: float = key("active window: only the structure from this far behind the "
                          "last wheel to this far ahead of the first wheel or the bridge's "
                          "end is integrated, the rest held at rest (coordinates behind "
                          "leave once at rest to 1e-6; Newmark; 0: off, the whole "
                          "structure)", "m", ge=20, le=10000, zero=True)
    run_in: float = key("the leading axle is at x = -run_in at t = 0, where the record "
                        "starts", "m", ge=0, le=5000)
    settle_time: float = key("the train runs this long before t = 0, unrecorded, from the "
                             "static equilibrium, so that the record starts on the moving "
                             "one (0: the record starts at the static equilibrium)", "s",
                             ge=0, le=10)
    run_out: float = key("the run ends when the last axle is run_out past the last bearing "
                         "line", "m", ge=0, le=5000)
    duration: float = key("duration of the run (0: until the run-out is reached)", "s", ge=0,
                          le=3600)
    integrator: str = key("time integrator", "-", choices=("newmark", "generalized_alpha"))
    rho_inf: float = key("spectral radius at infinite frequency of generalized-alpha", "1",
                         ge=0, le=1)
    check_stability: bool = key("refuse a run above a car's linear critical speed", "-")


@dataclass(frozen=True)
class Irregularity:
    """``[irregularity]``: track irregularities (MODEL.md §8)."""

    spectrum: str = key("irregularity spectrum (PEM and Monte Carlo); table: "
                        "irregularity.table", "-",
                        choices=("german_low", "german_high", "fra_class1", "fra_class2",
                                 "fra_class3", "fra_class4", "fra_class5", "fra_class6",
                                 "china_hsr", "table"))
    components: list = key("irregularity components excited", "-",
                           choices=("vertical", "alignment", "cross_level", "gauge"))
    wavelength_min: float = key("shortest wavelength of the band", "m", gt=0)
    wavelength_max: float = key("longest wavelength of the band", "m", gt=0)
    n_wavenumbers: int = key("wavenumbers of the grid (0: automatic from the resolution rules "
                             "of docs/irregularity.md, hybrid grid)", "1", ge=2, le=20000,
                             zero=True)
    grid: str = key("wavenumber grid: log-spaced in wavelength with the spacing capped at "
                    "short wavelengths (hybrid), log-spaced, uniform", "-",
                    choices=("hybrid", "log_wavelength", "uniform"))
    max_spacing: float = key("cap on the wavenumber spacing of the hybrid grid (0: the "
                             "default for the train's wheel spread, docs/irregularity.md)",
                             "rad m-1", ge=0)
    table: str = key("CSV of a user PSD (wavenumber [rad m-1], PSD [m2/(rad m-1)]) for "
                     "spectrum = table", "-")
    allow_extrapolation: bool = key("allow a band outside the spectrum's fitted range", "-")
    profile: str = key("CSV file of a deterministic rail profile: x [m] and the vertical, "
                       "alignment, cross_level, gauge components [m] ('' : none)", "-")
    start: float = key("x where the irregular zone begins ('auto': 2 m ahead of the leading "
                       "axle at t = 0)", "m", auto=True)
    taper_length: float = key("length of the smooth (C2) taper of the modulation g", "m",
                              gt=0)


@dataclass(frozen=True)
class Output:
    """``[output]``: what random runs keep (MODEL.md §9)."""

    psd: list = key("responses whose evolutionary PSD <name>_psd is kept (PEM)", "-")
    psd_every: int = key("keep the evolutionary PSD every n-th time step", "1", ge=1,
                         le=1000000)
    k: float = key("factor k of <name>_max = max over time of |mean| + k sigma", "1", gt=0)
    peak_factor: str = key("estimator of <name>_peak (docs/random.md)", "-",
                           choices=("vanmarcke", "davenport"))


@dataclass(frozen=True)
class Case:
    """A whole case: one frozen, picklable value per table.

    ``vehicles`` holds the ``[vehicles.<name>]`` tables as a tuple of
    ``(name, ((key, value), ...))`` pairs, validated by :mod:`modaltsb.vehicle.train`.
    """

    title: str
    track: Track
    bridge: Bridge
    approach: Approach
    reduction: Reduction
    train: Train
    analysis: Analysis
    irregularity: Irregularity
    output: Output
    vehicles: tuple = ()

    def vehicle_table(self, name: str) -> dict | None:
        """The ``[vehicles.<name>]`` table as a dict, or None."""
        for n, items in self.vehicles:
            if n == name:
                return dict(items)
        return None

    def replace(self, overrides: Mapping[str, Any]) -> "Case":
        """Return a new case with dotted ``overrides`` applied (validated)."""
        return _build(_apply_overrides(case_to_dict(self), overrides))


SECTIONS: dict[str, type] = {
    "track": Track,
    "bridge": Bridge,
    "approach": Approach,
    "reduction": Reduction,
    "train": Train,
    "analysis": Analysis,
    "irregularity": Irregularity,
    "output": Output,
}
#: Tables of tables: ``[vehicles.<name>]``, validated where they are used.
TABLE_GROUPS = ("vehicles",)
TOP_LEVEL = {"title": "a free text title of the case"}


def schema() -> dict[str, dict[str, dict]]:
    """The declared keys: ``{table: {key: metadata(+ 'type')}}``."""
    out = {}
    for name, cls in SECTIONS.items():
        hints = typing.get_type_hints(cls)
        out[name] = {f.name: dict(f.metadata, type=hints[f.name].__name__)
                     for f in dataclasses.fields(cls)}
    return out


# --------------------------------------------------------------------------- loading
def default_case_text() -> str:
    """The embedded default case as TOML text."""
    return resources.files("modaltsb").joinpath("data/default_case.toml").read_text()


#: First characters of a value that is meant as TOML (a list, an inline table, a quoted
#: string): such a value that does not parse is a syntax error, not a bare string.
_TOML_OPENERS = ("[", "{", '"', "'")


def parse_override(text: str) -> tuple[str, Any]:
    """Split ``KEY=VALUE`` and parse VALUE as TOML, falling back to a bare string.

    Parameters
    ----------
    text : str
        ``"table.key=value"``.

    Returns
    -------
    tuple
        (dotted key, parsed value).

    Raises
    ------
    CaseError
        Without ``=``, or for a VALUE that opens a TOML list, table or quoted string but does
        not parse (the message quotes the override and the TOML error).
    """
    if "=" not in text:
        raise CaseError(f"override {_show(text)}: expected KEY=VALUE, e.g. bridge.n_spans=1")
    k, v = text.split("=", 1)
    try:
        return k.strip(), parse_value(v.strip())
    except CaseError as exc:
        raise CaseError(f"override {_show(text)}: {exc}") from None


def parse_value(text: str) -> Any:
    """Parse one value as TOML (``3``, ``2.5e9``, ``true``, ``"a"``, ``[..]``) or a string.

    Parameters
    ----------
    text : str
        The value as written on the command line.

    Returns
    -------
    object
        int, float, bool, str, list or dict.

    Raises
    ------
    CaseError
        A value that starts like a TOML list, table or quoted string (``[``, ``{``, ``"``,
        ``'``) but is not valid TOML, e.g. ``["trailer"`` (an unclosed list).
    """
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError as exc:
        if text.lstrip().startswith(_TOML_OPENERS):
            raise CaseError(f"TOML syntax error in the value {_show(text)}: "
                            f"{_one_line(str(exc))}; close lists with ] and tables with }}, "
                            'quote strings, e.g. train.cars=["trailer"]') from None
        return text


def read_case_file(path: str | Path) -> dict:
    """Read a case file as a TOML table, refusing what is not a TOML case file.

    Parameters
    ----------
    path : str or Path
        The file: UTF-8 TOML text (a leading byte-order mark is skipped).

    Returns
    -------
    dict
        The file's tables and keys (not yet merged or validated).

    Raises
    ------
    CaseError
        One line naming the path: missing, a directory or not a regular file, unreadable,
        not UTF-8 text, not valid TOML, or holding no keys.
    """
    p = Path(path)
    name = _one_line(repr(str(p)))
    if p.is_dir():
        raise CaseError(f"case file {name} is a directory, not a TOML case file")
    if not p.exists():
        raise CaseError(f"case file {name} does not exist")
    if not p.is_file():
        raise CaseError(f"case file {name} is not a regular file")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise CaseError(f"case file {name} cannot be read: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise CaseError(f"case file {name} is not UTF-8 text (byte 0x{raw[exc.start]:02x} at "
                        f"offset {exc.start}): a case file is TOML text") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"case file {name} is not valid TOML: {_one_line(str(exc))}") from None
    except RecursionError:
        raise CaseError(f"case file {name} is not a usable TOML case file: its lists or "
                        "tables are nested too deeply") from None
    if not _has_keys(data):
        raise CaseError(f"case file {name} holds no keys (it is empty, or only comments and "
                        "empty tables): write the keys that differ from the default case "
                        "(docs/case-file.md), or leave the case file out to run the default "
                        "case")
    return data


def _has_keys(table: dict) -> bool:
    return any(not isinstance(v, dict) or _has_keys(v) for v in table.values())


def load_case(path: str | Path | None = None,
              overrides: Mapping[str, Any] | list[str] | None = None) -> Case:
    """Load and validate a case.

    Parameters
    ----------
    path : str or Path, optional
        A TOML case file merged over the embedded default case; None gives the default case.
    overrides : mapping or list of str, optional
        Dotted keys and values (``{"bridge.n_spans": 1}``) or ``"KEY=VALUE"`` strings, whose
        values are parsed as TOML.

    Returns
    -------
    Case
        The validated case.

    Raises
    ------
    CaseError
        (and its subclasses CaseKeyError, CaseTypeError) naming the key and the value, or
        the case file (:func:`read_case_file`).
    """
    data = tomllib.loads(default_case_text())
    if path is not None:
        user = read_case_file(path)
        _check_known(user)
        data = _merge(data, user)
    return _build(_apply_overrides(data, overrides))


def _apply_overrides(data: dict, overrides) -> dict:
    data = copy.deepcopy(data)
    if not overrides:
        return data
    items = (parse_override(o) for o in overrides) if isinstance(overrides, list) \
        else overrides.items()
    for dotted, value in items:
        parts = dotted.split(".")
        if parts[0] in TOP_LEVEL and len(parts) == 1:
            data[parts[0]] = value
            continue
        if parts[0] in TABLE_GROUPS and len(parts) == 3:
            data.setdefault(parts[0], {}).setdefault(parts[1], {})[parts[2]] = value
            continue
        if len(parts) != 2 or parts[0] not in SECTIONS:
            raise CaseKeyError(f"unknown key {_show(dotted)}: expected TABLE.KEY with TABLE one "
                               f"of {sorted(SECTIONS)}{_suggest(dotted, _dotted_names())}")
        _check_known({parts[0]: {parts[1]: value}})
        data.setdefault(parts[0], {})[parts[1]] = value
    return data


def _merge(base: dict, top: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in top.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _dotted_names() -> list[str]:
    return list(TOP_LEVEL) + [f"{t}.{f.name}" for t, cls in SECTIONS.items()
                              for f in dataclasses.fields(cls)]


def _suggest(name: str, candidates) -> str:
    """``"; did you mean 'x'?"`` for the nearest candidate (difflib), or ``""``."""
    near = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.6)
    return f"; did you mean {near[0]!r}?" if near else ""


def _owners(name: str) -> list[str]:
    """The tables that declare a key ``name``."""
    return [t for t, cls in SECTIONS.items() if name in {f.name for f in dataclasses.fields(cls)}]


def _table_hint(table: str) -> str:
    """The nearest table name, or the table of a key written without its table."""
    hint = _suggest(table, list(SECTIONS) + list(TABLE_GROUPS) + list(TOP_LEVEL))
    if hint or not isinstance(table, str):
        return hint
    owners = _owners(table)
    return f"; did you mean [{owners[0]}] {table} = …?" if owners else ""


def _check_known(data: dict) -> None:
    for table, content in data.items():
        if table in TOP_LEVEL:
            continue
        if table in TABLE_GROUPS:
            if not isinstance(content, dict) or not all(isinstance(v, dict)
                                                        for v in content.values()):
                raise CaseTypeError(f"[{table}] must hold tables [{table}.<name>], got "
                                    f"{_show(content)}")
            continue
        if table not in SECTIONS:
            raise CaseKeyError(f"unknown table [{_show(table)[1:-1]}]: allowed tables are "
                               f"{sorted(SECTIONS) + [g + '.<name>' for g in TABLE_GROUPS]} "
                               f"and the top-level keys {sorted(TOP_LEVEL)}"
                               f"{_table_hint(table)}")
        if not isinstance(content, dict):
            raise CaseTypeError(f"[{table}] must be a table, got {_show(content)}")
        names = {f.name for f in dataclasses.fields(SECTIONS[table])}
        for k in content:
            if k not in names:
                owners = _owners(k)
                hint = (f"; did you mean {owners[0]}.{k}?" if owners
                        else _suggest(f"{table}.{k}", [f"{table}.{n}" for n in names]))
                raise CaseKeyError(f"unknown key {table}.{_show(k)[1:-1]}: allowed keys of "
                                   f"[{table}] are {sorted(names)}{hint}")


def _build(data: dict) -> Case:
    _check_known(data)
    title = data.get("title", "")
    if not isinstance(title, str):
        raise CaseTypeError(f"title must be a string, got {_show(title)}")
    sections = {name: _build_section(name, cls, data.get(name, {}))
                for name, cls in SECTIONS.items()}
    vehicles = tuple(sorted((name, tuple(sorted(table.items())))
                            for name, table in data.get("vehicles", {}).items()))
    vehicles = tuple((n, tuple((k, tuple(v) if isinstance(v, list) else v) for k, v in items))
                     for n, items in vehicles)
    case = Case(title=title, vehicles=vehicles, **sections)
    _check_consistency(case)
    return case


def _build_section(name: str, cls: type, content: dict):
    hints = typing.get_type_hints(cls)
    values = {}
    for f in dataclasses.fields(cls):
        dotted = f"{name}.{f.name}"
        if f.name not in content:
            raise CaseKeyError(f"missing key {dotted} ({f.metadata['doc']})")
        values[f.name] = _check_value(dotted, content[f.name], hints[f.name], f.metadata)
    return cls(**values)


def _check_value(dotted: str, value: Any, typ: type, meta: dict) -> Any:
    if typ is list:
        if not isinstance(value, (list, tuple)):
            raise CaseTypeError(f"{dotted} = {_show(value)}: expected a list")
        if meta.get("length") is not None and len(value) != meta["length"]:
            raise CaseError(f"{dotted} = {_show(value)}: expected a list of {meta['length']} "
                            "values")
        if meta.get("max_length") is not None and len(value) > meta["max_length"]:
            raise CaseError(f"{dotted}: a list of {len(value)} values; at most "
                            f"{meta['max_length']} are allowed")
        if meta.get("choices") is not None or dotted in ("train.cars", "output.psd"):
            items = [_check_scalar(dotted, v, str, meta) for v in value]
        else:
            items = [_check_scalar(dotted, v, float, meta) for v in value]
        return tuple(items)
    return _check_scalar(dotted, value, typ, meta)


def _check_scalar(dotted: str, value: Any, typ: type, meta: dict) -> Any:
    unit = meta.get("unit", "1")
    in_unit = f" [{unit}]" if unit not in ("1", "-") else ""
    allowed = allowed_text(meta, ascii=True)
    also = f"; allowed: {allowed}{in_unit}" if allowed else ""
    if meta.get("auto") and value == "auto":
        return value
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise CaseTypeError(f"{dotted} = {_show(value)}: expected a number [{unit}]{also}")
        try:
            value = float(value)
        except OverflowError:
            raise CaseError(f"{dotted} = {_show(value)}: too large{also}") from None
        if math.isnan(value):
            raise CaseError(f"{dotted} = nan: expected a number [{unit}]{also}")
        if math.isinf(value) and not (meta.get("inf") and value > 0):
            raise CaseError(f"{dotted} = {value!r}{in_unit}: must be a finite number{also}")
    elif typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise CaseTypeError(f"{dotted} = {_show(value)}: expected an integer{also}")
    elif typ is str:
        if not isinstance(value, str):
            raise CaseTypeError(f"{dotted} = {_show(value)}: expected a string")
    elif typ is bool:
        if not isinstance(value, bool):
            raise CaseTypeError(f"{dotted} = {_show(value)}: expected true or false")
    if meta.get("choices") is not None and value not in meta["choices"]:
        raise CaseError(f"{dotted} = {_show(value)}: allowed values are "
                        f"{', '.join(repr(c) for c in meta['choices'])}"
                        f"{_suggest(value, meta['choices'])}")
    if typ in (float, int) and not (meta.get("zero") and value == 0):
        for name, op, ok in (("ge", ">=", lambda b: value >= b), ("gt", ">", lambda b: value > b),
                             ("le", "<=", lambda b: value <= b)):
            bound = meta.get(name)
            if bound is not None and not ok(bound):
                rule = f"{op} {_num(bound)}"
                rest = also if allowed != rule else ""
                raise CaseError(f"{dotted} = {_show(value)}: must be {rule}{in_unit}{rest}")
    return value


def _num(x: float) -> str:
    """A bound as written in messages and docs: integers in full, floats by ``:g``."""
    return str(x) if isinstance(x, int) else f"{x:g}"


def allowed_text(meta: Mapping[str, Any], ascii: bool = False) -> str:
    """What a key allows, from its metadata: ``"> 0; ≤ 1000"``, ``"0 or ≥ 1e-06"``, ….

    Parameters
    ----------
    meta : mapping
        The key's metadata (:func:`schema`).
    ascii : bool
        ``>=``/``<=`` and ``and`` (error messages) instead of ``≥``/``≤`` and ``;`` (docs).

    Returns
    -------
    str
        The allowed values or range ("" when anything of the type is allowed).
    """
    ops = {"ge": ">=" if ascii else "≥", "gt": ">", "le": "<=" if ascii else "≤"}
    parts = []
    if meta.get("choices"):
        parts.append(", ".join(f"{c!r}" if ascii else f"`{c}`" for c in meta["choices"]))
    bounds = [f"{ops[s]} {_num(meta[s])}" for s in ("ge", "gt", "le")
              if meta.get(s) is not None]
    if bounds:
        text = (" and " if ascii else "; ").join(bounds)
        parts.append(f"0 or {text}" if meta.get("zero") else text)
    if meta.get("inf"):
        parts.append("inf")
    if meta.get("length"):
        parts.append(f"{meta['length']} values")
    if meta.get("max_length"):
        parts.append(f"at most {meta['max_length']} values")
    if meta.get("auto"):
        parts.append("'auto'" if ascii else "`auto`")
    return "; ".join(parts)


def _show(value: Any, width: int = 60) -> str:
    """``repr(value)`` on one line, shortened to about ``width`` characters."""
    text = _one_line(repr(value))
    return text if len(text) <= width else text[:width - 1] + "…"


def _one_line(text: str) -> str:
    """The text with line breaks and other unprintable characters escaped."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def _check_consistency(case: Case) -> None:
    """Checks that involve several keys."""
    for table in ("track", "bridge"):
        band = getattr(case, table).rayleigh_band_hz
        if not band[0] < band[1]:
            raise CaseError(f"{table}.rayleigh_band_hz = {list(band)!r}: the first frequency "
                            "must be below the second")
    r = case.reduction
    if r.enrichment == "rail_static" and not r.enrichment_directions:
        raise CaseError("reduction.enrichment_directions = []: name at least one of "
                        "'z', 'y', 'ry', 'rz', 'roll' for enrichment = 'rail_static'")
    if len(set(r.enrichment_directions)) != len(r.enrichment_directions):
        raise CaseError(f"reduction.enrichment_directions = {list(r.enrichment_directions)!r}:"
                        " repeated direction")
    if r.system_modes == "truncated" and r.system_residual == "static":
        if r.system_damping != "diagonal":
            raise CaseError(f"reduction.system_residual = 'static' needs "
                            f"reduction.system_damping = 'diagonal' (got "
                            f"{r.system_damping!r})")
        if case.analysis.integrator != "newmark":
            raise CaseError(f"reduction.system_residual = 'static' needs analysis.integrator "
                            f"= 'newmark' (got {case.analysis.integrator!r})")
    ir = case.irregularity
    if not ir.wavelength_min < ir.wavelength_max:
        raise CaseError(f"irregularity.wavelength_min = {ir.wavelength_min!r} must be below "
                        f"irregularity.wavelength_max = {ir.wavelength_max!r}")
    if ir.spectrum == "table" and not ir.table:
        raise CaseError("irregularity.spectrum = 'table' needs irregularity.table (a CSV file)")
    if not ir.components:
        raise CaseError("irregularity.components = []: name at least one of 'vertical', "
                        "'alignment', 'cross_level', 'gauge'")
    if len(set(ir.components)) != len(ir.components):
        raise CaseError(f"irregularity.components = {list(ir.components)!r}: repeated "
                        "component")
    if not case.train.cars:
        raise CaseError("train.cars = []: name at least one vehicle")
    from modaltsb.vehicle.train import KINDS, validate_train  # vehicles are validated there
    for name, items in case.vehicles:
        if "kind" not in dict(items):
            raise CaseKeyError(f"missing key vehicles.{name}.kind: allowed values are "
                               f"{', '.join(repr(k) for k in KINDS)}")
    validate_train(case)
    t, b = case.track, case.bridge
    if 0.0 < b.pier_height < 1.0:
        raise CaseError(f"bridge.pier_height = {b.pier_height!r}: a pier shorter than 1 m is "
                        "not a slender beam; use 0 (bearings on rigid ground) or ≥ 1 m")
    if t.kind == "slab" and t.fastener_spacing > b.span_length:
        raise CaseError(f"track.fastener_spacing = {t.fastener_spacing!r}: must not exceed "
                        f"bridge.span_length = {b.span_length!r}")
    if t.rail_foot_depth >= t.rail_axis_height + t.slab_thickness / 2 + 1.0:
        raise CaseError(f"track.rail_foot_depth = {t.rail_foot_depth!r}: implausibly deep "
                        "below the rail axis")


# --------------------------------------------------------------------------- ignored keys
_RANDOM_ONLY = ("analysis.block_memory_mb", "analysis.workers", "irregularity.spectrum",
                "irregularity.components", "irregularity.wavelength_min",
                "irregularity.wavelength_max", "irregularity.n_wavenumbers",
                "irregularity.grid", "irregularity.max_spacing", "irregularity.table",
                "irregularity.allow_extrapolation")
_MONTE_CARLO_ONLY = ("analysis.n_samples", "analysis.seed", "analysis.errors")
_PEM_ONLY = ("output.psd", "output.psd_every", "output.peak_factor")


def _ignored_rules(case: Case) -> list[tuple[str, tuple[str, ...]]]:
    """(why, keys) pairs: the keys that the case's choices leave unread."""
    a, r, ir = case.analysis, case.reduction, case.irregularity
    rules = []
    if a.method == "deterministic":
        rules.append(("analysis.method = 'deterministic' (no spectrum, samples or statistics)",
                      _RANDOM_ONLY + _MONTE_CARLO_ONLY + _PEM_ONLY + ("output.k",)))
        if not ir.profile:
            rules.append(("a deterministic run without irregularity.profile",
                          ("irregularity.start", "irregularity.taper_length")))
    elif a.method == "pem":
        rules.append(("analysis.method = 'pem'", _MONTE_CARLO_ONLY))
    else:
        rules.append(("analysis.method = 'monte_carlo'", _PEM_ONLY))
    if a.integrator == "newmark":
        rules.append(("analysis.integrator = 'newmark'", ("analysis.rho_inf",)))
    if a.dt > 0:
        rules.append((f"analysis.dt = {a.dt!r} (not automatic)", ("analysis.steps_per_period",)))
    if r.system_modes == "none":
        rules.append(("reduction.system_modes = 'none'",
                      ("reduction.system_cutoff_hz", "reduction.system_damping",
                       "reduction.system_residual")))
    # the active window: Newmark runs on the mirror halves of the unreduced model
    if a.method in ("deterministic", "monte_carlo") and ir.profile:
        rules.append((f"analysis.method = {a.method!r} with irregularity.profile (a measured "
                      "profile has no mirror parity: the run is on the whole structure)",
                      ("analysis.window_m",)))
    if a.integrator != "newmark":
        rules.append((f"analysis.integrator = {a.integrator!r}", ("analysis.window_m",)))
    if r.method != "none" or r.system_modes != "none":
        rules.append(("a reduced structure (reduction.method or system_modes)",
                      ("analysis.window_m",)))
    return rules


@functools.lru_cache(maxsize=1)
def _default_values() -> dict:
    d = case_to_dict(load_case())
    return {f"{t}.{k}": v for t, keys in d.items() if isinstance(keys, dict)
            for k, v in keys.items()}


def ignored_keys(case: Case) -> dict[str, str]:
    """Keys the case sets away from their default that its chosen methods do not read.

    The choices are ``analysis.method`` (the spectrum and grid are read only by PEM and
    Monte Carlo, the samples and seed only by Monte Carlo, ``output.psd``, ``psd_every`` and
    ``peak_factor`` only by PEM, ``output.k`` by neither deterministic run; the modulation
    of a deterministic run only with a profile), ``analysis.integrator`` (``rho_inf`` only
    for generalized-α), ``analysis.dt`` (``steps_per_period`` only for the automatic step),
    ``reduction.system_modes`` (the ``system_*`` keys only for truncated system modes), and
    ``analysis.window_m``, read only by Newmark runs on the unreduced model (a
    deterministic or Monte Carlo run with a measured profile runs whole and does not read
    it either).

    Parameters
    ----------
    case : Case
        The case.

    Returns
    -------
    dict
        Dotted key → the choice that makes it unread, in declaration order.
    """
    defaults = _default_values()
    d = case_to_dict(case)
    out = {}
    for why, keys in _ignored_rules(case):
        for dotted in keys:
            t, k = dotted.split(".")
            if d[t][k] != defaults[dotted]:
                out[dotted] = why
    return out


def case_to_dict(case: Case) -> dict:
    """The case as nested plain dicts (lists for tuples), ready for TOML."""
    out: dict[str, Any] = {"title": case.title}
    for name in SECTIONS:
        sec = dataclasses.asdict(getattr(case, name))
        out[name] = {k: list(v) if isinstance(v, tuple) else v for k, v in sec.items()}
    if case.vehicles:
        out["vehicles"] = {n: {k: list(v) if isinstance(v, tuple) else v for k, v in items}
                           for n, items in case.vehicles}
    return out


def dotted_overrides(data: Mapping[str, Any]) -> dict:
    """Nested case tables (a parsed case file, :func:`case_to_dict`) as dotted overrides.

    Parameters
    ----------
    data : mapping
        ``{"bridge": {"n_spans": 9, …}, "vehicles": {name: {key: value}}, …}``.

    Returns
    -------
    dict
        ``{"bridge.n_spans": 9, "vehicles.<name>.<key>": …, …}``, which
        ``load_case(overrides=…)`` takes.
    """
    flat = {}
    for table, content in data.items():
        if not isinstance(content, dict):
            flat[table] = content
        elif table == "vehicles":
            for name, keys in content.items():
                for k, v in keys.items():
                    flat[f"vehicles.{name}.{k}"] = v
        else:
            for k, v in content.items():
                flat[f"{table}.{k}"] = v
    return flat


def case_to_toml(case: Case) -> str:
    """Serialise a case as TOML text that :func:`load_case` reads back to an equal case.

    Parameters
    ----------
    case : Case
        The case.

    Returns
    -------
    str
        TOML text.
    """
    d = case_to_dict(case)
    lines = [f"title = {_toml_value(d.pop('title'))}", ""]
    vehicles = d.pop("vehicles", {})
    for table, content in d.items():
        lines.append(f"[{table}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in content.items()]
        lines.append("")
    for name, content in vehicles.items():
        lines.append(f"[vehicles.{name}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in content.items()]
        lines.append("")
    return "\n".join(lines)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def reference_markdown() -> str:
    """The key tables of ``docs/case-file.md``: key, type, unit, default, allowed, meaning."""
    default = case_to_dict(load_case())
    out = []
    for table, keys in schema().items():
        out += [f"### [{table}]", "", f"{SECTIONS[table].__doc__.split(':', 1)[1].strip()}", "",
                "| key | type | unit | default | allowed | meaning |",
                "|---|---|---|---|---|---|"]
        for name, meta in keys.items():
            value = default[table][name]
            shown = f"{value:.6g}" if isinstance(value, float) else _toml_value(value)
            out.append(f"| `{name}` | {meta['type']} | {meta['unit']} | `{shown}` | "
                       f"{allowed_text(meta)} | {meta['doc']} |")
        out.append("")
    return "\n".join(out)
