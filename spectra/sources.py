"""Spectrum references → values on the 1 nm grid (400–700 nm, and 360–830 nm for other ranges).

A *spectrum reference* is what a scene file (or a Python caller) writes for a light, a
material coefficient or the background:

===========================================  ==================================================
reference                                    meaning
===========================================  ==================================================
``0.5``                                      constant spectrum (50 % grey reflectance)
``"D65"``, ``"A"``, ``"FL11"``, ``"LED-B1"``  colour-science illuminant (``colour.SDS_ILLUMINANTS``)
``"Philips TL-84"``, ``"LPS"``, ...          colour-science light source (``colour.SDS_LIGHT_SOURCES``)
``"colorchecker:dark skin"``                 patch of colour-science's ``"ColorChecker N Ohta"``
                                             (or a unique start: ``"colorchecker:white 9.5"``)
``"babelcolor:dark skin"``, ``"tcs:TCS01"``   patch of another reflectance set (:data:`REFLECTANCE_SETS`)
``"blackbody:3200"``                         Planck radiator at 3200 K (``colour.sd_blackbody``)
``{csv = "file.csv"}``                       two columns, nm and value; relative to ``base_dir``
``{wavelengths = [...], values = [...]}``    inline table
``{rgb = [r, g, b]}``                        linear sRGB, recovered with Mallett & Yuksel 2019
``{hsv = [h, s, v]}``, ``{hsl = ...}``,       hue (degrees), saturation and value / lightness /
``{hsi = ...}``                              intensity (0–1) of encoded sRGB, then as ``rgb``
``{line = 589.0, width = 1.0}``              narrow emission line: centre and FWHM, nm
``colour.SpectralDistribution``              from Python callers
``numpy`` array of 301 (or 471) values       already on the grid, 400–700 (360–830) nm
===========================================  ==================================================

Tabulated spectra are brought onto the grid with colour-science's own
``SpectralDistribution.align`` (Sprague interpolation for uniform tables, cubic spline
otherwise). Both need at least 6 points, so a table of 2 to 5 points is interpolated
linearly (``colour.LinearInterpolator``, i.e. ``numpy.interp``); :attr:`Spectrum.interpolation`
records which was used. A table must cover 400–700 nm: colour-science would otherwise extrapolate it by
holding its end values, silently inventing data inside the integral, so a short table is an
error. Every spectrum is resolved onto the whole 360–830 nm grid (:attr:`Spectrum.full`), from
which a render over another :class:`~spectra.grid.WavelengthRange` takes its values
(:meth:`Spectrum.on`); beyond 400–700 nm a table that stops short of 360 or 830 nm is extended
with its end values, as colour-science's default extrapolator does, and
:meth:`Spectrum.extension` says where. Interpolation can overshoot below zero next to sharp
features; such values are set to 0 (a spectrum cannot be negative). Negative values in the
input itself are an error.

``{rgb = ...}`` uses :func:`colour.recovery.RGB_to_sd_Mallett2019`: a fixed basis of three
smooth spectra whose combination stays within [0, 1] for any in-gamut colour in [0, 1], costs
nothing per colour, and reproduces the colour under D65. (Jakob & Hanika 2019 gives smoother
spectra but costs about 0.4 s per colour; Smits 1999 is not in colour-science.) The recovered
reflectance is clipped to [0, 1] so that it stays physical for out-of-range inputs too. Its
basis covers 380–780 nm: beyond, it is extended with its end values.
"""

from __future__ import annotations

import csv
import difflib
import math
import os
import warnings
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from ._colour import colour, import_colour, is_spectral_distribution
from .errors import SpectrumError
from .grid import (DEFAULT_RANGE, FULL_RANGE, GRID_SIZE, WAVELENGTH_MAX, WAVELENGTH_MIN,
                   WavelengthRange)
from .naming import did_you_mean
from .table_cache import cached

COLORCHECKER = "ColorChecker N Ohta"
"""colour-science dataset that ``colorchecker:<patch>`` references read."""

_TABLE_KEYS = {
    "csv": {"csv"},
    "table": {"wavelengths", "values"},
    "rgb": {"rgb"},
    "hsv": {"hsv"},
    "hsl": {"hsl"},
    "hsi": {"hsi"},
    "line": {"line", "width"},
}
HUE_MODELS = ("hsv", "hsl", "hsi")
"""Colour-picker triples ``{ hsv = [h, s, v] }`` etc.: hue in degrees, the rest in 0–1, on
*encoded* sRGB (:func:`hsx_to_linear_srgb`)."""
_ALL_TABLE_KEYS = sorted(set().union(*_TABLE_KEYS.values()))


@dataclass(frozen=True)
class Spectrum:
    """A spectrum on the 1 nm grid.

    Attributes
    ----------
    values
        ``(301,)`` float64, non-negative, at 400, 401, ..., 700 nm. Units are whatever the
        source uses (reflectance factor for materials, relative spectral power for lights:
        lights are normalised later by :func:`spectra.colorimetry.normalise_light`).
    label
        The reference as the user wrote it, for messages and ``info``.
    interpolation
        How the source was brought onto the grid: ``"none"`` (defined on the grid: constants,
        arrays, blackbodies, lines, tables that hold every grid wavelength), ``"sprague"``
        (uniform table of >= 6 points), ``"cubic spline"`` (non-uniform table of >= 6
        points) or ``"linear"`` (a table of 2 to 5 points: colour-science's interpolators
        need 6).
    full
        ``(471,)`` float64 at 360, 361, ..., 830 nm; ``values`` is its 400–700 nm part.
        Default: ``values`` extended with its end values.
    domain
        ``(lo, hi)`` nm that the source's data cover (a table's first and last wavelength;
        400–700 for an array of 301 values), or None for a spectrum defined at every
        wavelength (constants, blackbodies, lines). Beyond it, ``full`` holds the end values.
    """

    values: np.ndarray
    label: str
    interpolation: str = "none"
    full: np.ndarray | None = None
    domain: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        self.values.setflags(write=False)
        if self.full is None:
            v = np.asarray(self.values, dtype=np.float64)
            below = DEFAULT_RANGE.start - FULL_RANGE.start
            above = FULL_RANGE.end - DEFAULT_RANGE.end
            full = np.concatenate([np.full(below, v[0]), v, np.full(above, v[-1])]) if v.size else v
            object.__setattr__(self, "full", full)
            if self.domain is None and v.size:
                object.__setattr__(self, "domain", (WAVELENGTH_MIN, WAVELENGTH_MAX))
        self.full.setflags(write=False)

    def __reduce__(self):
        # ``values`` is a view of ``full``; pickling both would copy the 400–700 nm part twice
        # (a study sends spectra to its workers: half the bytes).
        part = self.full[DEFAULT_RANGE.full_slice]
        if np.shares_memory(self.values, self.full) and np.array_equal(self.values, part):
            return (_spectrum_from_full, (self.full, self.label, self.interpolation, self.domain))
        return (Spectrum, (self.values, self.label, self.interpolation, self.full, self.domain))

    def on(self, wavelengths: WavelengthRange = DEFAULT_RANGE) -> np.ndarray:
        """``(wavelengths.size,)`` values over a range: ``values`` itself for 400–700 nm."""
        return self.values if wavelengths.is_default else self.full[wavelengths.full_slice]

    def extension(self, wavelengths: WavelengthRange = DEFAULT_RANGE) -> str | None:
        """Where, within ``wavelengths``, the values are the source's end values held beyond
        its data (``"780–830 nm held at the 780 nm value"``), or None (no extension)."""
        if self.domain is None:
            return None
        lo, hi = self.domain
        parts = []
        if lo > wavelengths.start:
            parts.append(f"{wavelengths.start}–{lo:g} nm held at the {lo:g} nm value")
        if hi < wavelengths.end:
            parts.append(f"{hi:g}–{wavelengths.end} nm held at the {hi:g} nm value")
        return ", ".join(parts) or None

    def __repr__(self) -> str:
        v = np.asarray(self.values)
        if v.size == 0:
            return f"Spectrum({self.label!r}, empty)"
        if np.all(v == v.flat[0]):
            return f"Spectrum({self.label!r}, constant {float(v.flat[0]):.4g})"
        return (f"Spectrum({self.label!r}, {v.size} values, min {float(v.min()):.4g}, "
                f"max {float(v.max()):.4g} at {WAVELENGTH_MIN + int(np.argmax(v)):g} nm)")

    @property
    def is_constant(self) -> bool:
        """True when every grid value is the same (a grey)."""
        return bool(np.all(self.values == self.values[0]))



def _spectrum_from_full(full, label, interpolation, domain) -> Spectrum:
    """A :class:`Spectrum` whose ``values`` is the 400–700 nm view of ``full`` (unpickling)."""
    full = np.array(full, dtype=np.float64)
    return Spectrum(full[DEFAULT_RANGE.full_slice], label, interpolation, full, domain)

def _fail(where: str, ref: Any, problem: str) -> SpectrumError:
    prefix = f"{where}: " if where else ""
    return SpectrumError(f"{prefix}spectrum {ref!r}: {problem}")


def _suggest(word: str, choices: list[str]) -> str:
    return did_you_mean(word, choices)


@lru_cache(maxsize=None)
def _illuminant_names() -> dict[str, str]:
    return {name.lower(): name for name in colour.SDS_ILLUMINANTS}


@lru_cache(maxsize=None)
def _light_source_names() -> dict[str, str]:
    return {name.lower(): name for name in colour.SDS_LIGHT_SOURCES}


def illuminant_names() -> list[str]:
    """Names accepted as illuminant references (colour-science's ``SDS_ILLUMINANTS``)."""
    return list(colour.SDS_ILLUMINANTS)


def light_source_names() -> list[str]:
    """Names accepted as light-source references (colour-science's ``SDS_LIGHT_SOURCES``:
    measured lamps such as ``"Philips TL-84"``, ``"LPS"``, ``"3-LED-1 (457/540/605)"``)."""
    return list(colour.SDS_LIGHT_SOURCES)


def named_light(name: str) -> colour.SpectralDistribution | None:
    """colour-science's spectrum called ``name`` (case-insensitive, surrounding spaces
    ignored): an illuminant (``SDS_ILLUMINANTS``) or else a light source
    (``SDS_LIGHT_SOURCES``; the two sets share no name); None when neither has it.

    The one place where spectrum names are looked up in colour-science's light datasets."""
    key = " ".join(name.split()).lower()
    illuminant = _illuminant_names().get(key)
    if illuminant is not None:
        return colour.SDS_ILLUMINANTS[illuminant]
    source = _light_source_names().get(key)
    return colour.SDS_LIGHT_SOURCES[source] if source is not None else None


def _colour_checkers(name: str):
    return lambda: colour.SDS_COLOURCHECKERS[name]


def _quality(kind: str, name: str):
    def load():
        import_colour()
        from colour.quality import datasets

        return getattr(datasets, kind)[name]
    return load


def _rawtoaces():
    msds = colour.characterisation.read_training_data_rawtoaces_v1()
    return {label: sd for label, sd in zip(msds.labels, msds.to_sds())}


REFLECTANCE_SETS: dict[str, tuple[str, Any]] = {
    "colorchecker": (COLORCHECKER, _colour_checkers(COLORCHECKER)),
    "ohta": (COLORCHECKER, _colour_checkers(COLORCHECKER)),
    "babelcolor": ("BabelColor Average", _colour_checkers("BabelColor Average")),
    "iso17321": ("ISO 17321-1", _colour_checkers("ISO 17321-1")),
    "pmc": ("PMC", _colour_checkers("PMC")),
    "tcs": ("CIE 1995 test colour samples", _quality("SDS_TCS", "CIE 1995")),
    "tcs2024": ("CIE 2024 test colour samples", _quality("SDS_TCS", "CIE 2024")),
    "vs": ("NIST CQS 9.0 colour samples", _quality("SDS_VS", "NIST CQS 9.0")),
    "vs74": ("NIST CQS 7.4 colour samples", _quality("SDS_VS", "NIST CQS 7.4")),
    "rawtoaces": ("rawtoaces v1 training data (190 patches)", _rawtoaces),
}
"""Reflectance datasets colour-science ships, by the prefix that names them in a reference
(``"babelcolor:dark skin"``): prefix → (dataset, loader of its name → SpectralDistribution
mapping). ``colorchecker:`` is the ColorChecker N Ohta, as it always was; ``ohta:`` says so."""


@lru_cache(maxsize=None)
def reflectance_set(prefix: str) -> dict[str, colour.SpectralDistribution]:
    """The spectra of the dataset ``prefix`` names (:data:`REFLECTANCE_SETS`), in its order."""
    return dict(REFLECTANCE_SETS[prefix][1]())


def reflectance_set_names(prefix: str) -> list[str]:
    """The patch names of the dataset ``prefix`` names, in its order."""
    return list(reflectance_set(prefix))


@lru_cache(maxsize=None)
def _patch_names(prefix: str = "colorchecker") -> dict[str, str]:
    return {" ".join(name.lower().split()): name for name in reflectance_set(prefix)}


@lru_cache(maxsize=None)
def _all_names() -> dict[str, str]:
    """Lower-case → as written, for every name a string reference may use: illuminants, light
    sources and ``prefix:patch`` of every reflectance set (for suggestions)."""
    names = {n.lower(): n for n in illuminant_names() + light_source_names()}
    for prefix in REFLECTANCE_SETS:
        if prefix == "ohta":
            continue
        for patch in reflectance_set(prefix):
            names[f"{prefix}:{patch}".lower()] = f"{prefix}:{patch}"
    return names


def close_names(word: str, n: int = 5) -> list[str]:
    """Close matches of ``word`` across every named spectrum (illuminants, light sources and
    the patches of every reflectance set, as ``prefix:patch``): the whole reference, and the
    patch name in every set ("colorchecker:dark skni" → "colorchecker:dark skin",
    "babelcolor:dark skin", ...; "dark skin" → the sets that have it)."""
    names = _all_names()
    key = " ".join(word.lower().split())
    close = difflib.get_close_matches(key, list(names), n=n, cutoff=0.6)
    patch = key.partition(":")[2].strip() if ":" in key else key
    bare: dict[str, list[str]] = {}
    for low in names:
        if ":" in low:
            bare.setdefault(low.partition(":")[2], []).append(low)
    for match in difflib.get_close_matches(patch, list(bare), n=3, cutoff=0.75):
        close += bare[match]
    return list(dict.fromkeys(names[c] for c in close))[:n + 3]


def _suggest_all(word: str) -> str:
    close = close_names(word)
    return (" (did you mean " + ", ".join(repr(c) for c in close) + "?)") if close else ""


def _patch_name(arg: str, *, where: str, ref: Any, prefix: str = "colorchecker") -> str:
    """The patch of the set ``prefix`` that ``arg`` names: its full name or a unique start of
    it, in any case and with any spacing ("white 9.5" is "white 9.5 (.05 D)"); a full name
    wins over the longer names it starts ("blue" is not "blue sky"). SpectrumError listing the
    candidates when the start is ambiguous ("neutral"), with close matches across every set
    when nothing matches."""
    dataset = "ColorChecker" if prefix == "colorchecker" else REFLECTANCE_SETS[prefix][0]
    key = " ".join(arg.lower().split())
    names = _patch_names(prefix)
    if key in names:
        return names[key]
    matches = [name for low, name in names.items() if key and low.startswith(key)]
    if len(matches) == 1:
        return matches[0]
    if matches:
        raise _fail(where, ref, f"{arg!r} is the start of {len(matches)} {dataset} patch names: "
                    + ", ".join(repr(m) for m in matches) + "; write more of the name")
    listed = reflectance_set_names(prefix)
    shown = ", ".join(listed) if len(listed) <= 40 else ", ".join(listed[:20]) + f", … ({len(listed)} patches)"
    close = close_names(f"{prefix}:{arg}")
    here = [c.partition(":")[2] for c in close if c.lower().startswith(prefix + ":")]
    other = [c for c in close if not c.lower().startswith(prefix + ":")]
    hint = ""
    if here or other:
        hint = " (did you mean " + ", ".join(repr(c) for c in here)
        hint += ("; " if here else "") + ("in other sets: " + ", ".join(repr(c) for c in other)
                                          if other else "") + "?)"
    raise _fail(where, ref, f"no {dataset} patch named {arg!r}{hint}; patches: {shown}")


def colorchecker_patch_names() -> list[str]:
    """The 24 patch names of ``"ColorChecker N Ohta"``, in chart order."""
    return list(colour.SDS_COLOURCHECKERS[COLORCHECKER])


MIN_POINTS_SMOOTH = 6
"""Fewest points colour-science's Sprague and cubic spline interpolators take; tables with
fewer are interpolated linearly."""


def interpolation_of(sd: colour.SpectralDistribution) -> str:
    """How :func:`align_to_grid` brings ``sd`` onto the grid (see :attr:`Spectrum.interpolation`):
    as colour-science's ``align`` does, with the interpolator the spectrum carries when that is
    not one of its two defaults (colour-science's illuminants and light sources carry
    ``LinearInterpolator``), else Sprague (uniform) or a cubic spline."""
    wl = np.asarray(sd.wavelengths, dtype=np.float64)
    if np.isin(np.arange(WAVELENGTH_MIN, WAVELENGTH_MAX + 1), wl).all():
        return "none"
    if wl.size < MIN_POINTS_SMOOTH:
        return "linear"
    carried = sd.interpolator
    if carried not in (colour.SpragueInterpolator, colour.CubicSplineInterpolator):
        return "linear" if carried is colour.LinearInterpolator else getattr(carried, "__name__", "carried")
    return "sprague" if sd.is_uniform() else "cubic spline"


def align_to_grid(sd: colour.SpectralDistribution, *, where: str = "", ref: Any = None) -> np.ndarray:
    """Bring a colour-science spectrum onto the grid; ``(301,)`` float64.

    The spectrum must cover 400–700 nm (no extrapolation); it is aligned with
    ``SpectralDistribution.align`` (its default interpolator, or ``LinearInterpolator`` for
    fewer than 6 points, see :func:`interpolation_of`) and negative interpolation overshoot
    is set to 0.
    """
    return _align(sd, where=where, ref=ref)[0][DEFAULT_RANGE.full_slice]


_Resolved = tuple[np.ndarray, str, "tuple[float, float] | None"]
"""What the resolvers return: ``(471,)`` values on 360–830 nm, the interpolation, the domain."""


def _align(sd: colour.SpectralDistribution, *, where: str, ref: Any) -> _Resolved:
    """``sd`` on the whole 360–830 nm grid, with :func:`interpolation_of` and its domain.

    Aligned once onto 360–830 nm with colour-science's ``align`` (interpolation inside the
    table, its default extrapolator, which holds the end values, outside): the 400–700 nm part
    is the same, bit for bit, as an alignment onto 400–700 nm alone (checked for every
    colour-science illuminant, light source and reflectance set that covers 400–700 nm)."""
    ref = sd.name if ref is None else ref
    lo, hi = float(sd.wavelengths[0]), float(sd.wavelengths[-1])
    if lo > WAVELENGTH_MIN or hi < WAVELENGTH_MAX:
        raise _fail(
            where, ref,
            f"covers {lo:g}–{hi:g} nm but must cover {WAVELENGTH_MIN:g}–{WAVELENGTH_MAX:g} nm "
            "(colour-science would extrapolate it by holding its end values; extend the table)",
        )
    raw = np.asarray(sd.values, dtype=np.float64)
    if not np.all(np.isfinite(raw)):
        raise _fail(where, ref, "has NaN or infinite values")
    if np.any(raw < 0):
        i = int(np.argmin(raw))
        raise _fail(where, ref, f"has a negative value {raw[i]:g} at {sd.wavelengths[i]:g} nm; "
                                "spectra must be >= 0")
    interpolation = interpolation_of(sd)
    # None: colour-science's default (Sprague for uniform tables, cubic spline otherwise)
    interpolator = colour.LinearInterpolator if interpolation == "linear" else None
    with warnings.catch_warnings():
        # "not uniform, using minimum interval": only the default interval of the table's own
        # shape, which the explicit 1 nm SHAPE replaces; nothing for the user to act on
        warnings.filterwarnings("ignore", message=".*is not uniform", category=Warning)
        values = np.asarray(sd.copy().align(FULL_RANGE.shape, interpolator=interpolator).values,
                            dtype=np.float64)
    return np.maximum(values, 0.0), interpolation, (lo, hi)


def _from_table(wavelengths: Any, values: Any, *, where: str, ref: Any) -> _Resolved:
    try:
        wl = np.asarray(wavelengths, dtype=np.float64)
        v = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise _fail(where, ref, "wavelengths and values must be lists of numbers") from None
    if wl.ndim != 1 or v.ndim != 1 or wl.size != v.size:
        raise _fail(where, ref, f"wavelengths ({wl.size}) and values ({v.size}) must be "
                                "1-D lists of the same length")
    if wl.size < 2:
        raise _fail(where, ref, f"has {wl.size} (wavelength, value) pair{'s' * (wl.size != 1)}; "
                                "a spectrum needs at least 2 (linear between them)")
    if not (np.all(np.isfinite(wl)) and np.all(np.isfinite(v))):
        raise _fail(where, ref, "has NaN or infinite entries")
    step = np.diff(wl)
    if np.any(step == 0):
        i = int(np.argmax(step == 0))
        raise _fail(where, ref, f"wavelength {wl[i]:g} nm appears twice (entries {i + 1} and "
                                f"{i + 2}); wavelengths must be strictly increasing, one value each")
    if np.any(step < 0):
        i = int(np.argmax(step < 0))
        raise _fail(where, ref, f"wavelengths must be strictly increasing: {wl[i + 1]:g} nm "
                                f"(entry {i + 2}) comes after {wl[i]:g} nm; sort the table")
    return cached("table", (wl.tobytes(), v.tobytes()),
                  lambda: _align(colour.SpectralDistribution(v, wl), where=where, ref=ref))


def read_spectrum_csv(path: str | os.PathLike, *, where: str = "") -> tuple[np.ndarray, np.ndarray]:
    """Read a two-column CSV (wavelength in nm, value); return ``(wavelengths, values)``.

    A first line that is not numeric is taken as a header; blank lines and lines starting with
    ``#`` are skipped; extra columns are an error (the file would be ambiguous).
    """
    path = Path(path)
    ref = str(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise _fail(where, ref, "file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise _fail(where, ref, f"cannot read the file ({exc.__class__.__name__}: {exc})") from None
    wl: list[float] = []
    val: list[float] = []
    header_seen = False
    for lineno, row in enumerate(csv.reader(text.splitlines()), start=1):
        cells = [c.strip() for c in row if c.strip()]
        if not cells or cells[0].startswith("#"):
            continue
        if len(cells) != 2:
            raise _fail(where, ref, f"line {lineno}: expected 2 columns (nm, value), found {len(cells)}")
        try:
            a, b = float(cells[0]), float(cells[1])
        except ValueError:
            if not wl and not header_seen:  # one header line before any data
                header_seen = True
                continue
            raise _fail(where, ref, f"line {lineno}: {', '.join(cells)!r} is not two numbers") from None
        wl.append(a)
        val.append(b)
    if len(wl) < 2:
        raise _fail(where, ref, f"has {len(wl)} data row{'s' * (len(wl) != 1)}; a spectrum needs "
                                "at least 2 (nm, value) rows (linear between them)")
    return np.array(wl), np.array(val)


def _line(centre: Any, width: Any, *, where: str, ref: Any) -> np.ndarray:
    try:
        c, w = float(centre), float(width)
    except (TypeError, ValueError, OverflowError):
        raise _fail(where, ref, "line and width must be numbers (nm)") from None
    if not (math.isfinite(c) and FULL_RANGE.start <= c <= FULL_RANGE.end):
        raise _fail(where, ref, f"line centre {c:g} nm must lie within {FULL_RANGE}")
    if not (math.isfinite(w) and w > 0):
        raise _fail(where, ref, f"line width {w:g} nm must be > 0")
    # Gaussian of the given FWHM, integrated exactly over each 1 nm cell, so that the grid holds
    # the line's energy whatever its width (a 0.1 nm line is not lost between grid points).
    sigma = w / (2.0 * math.sqrt(2.0 * math.log(2.0)))
    cdf = np.array([0.5 * (1.0 + math.erf((e - c) / (sigma * math.sqrt(2.0))))
                    for e in FULL_RANGE.cell_edges()])
    values = np.diff(cdf)  # energy per 1 nm cell, total 1 for a line well inside the domain
    return np.maximum(values, 0.0)


def _from_string(ref: str, *, where: str) -> _Resolved:
    """A string reference resolved by :func:`_from_string_colour`, through the table cache
    (the values depend on the text alone; failures are not stored)."""
    return cached("string", ref.strip(), lambda: _from_string_colour(ref, where=where))


def _from_string_colour(ref: str, *, where: str) -> _Resolved:
    text = ref.strip()
    prefix, sep, rest = text.partition(":")
    if sep:
        kind = prefix.strip().lower()
        arg = rest.strip()
        if kind in REFLECTANCE_SETS:
            sd = reflectance_set(kind)[_patch_name(arg, where=where, ref=ref, prefix=kind)]
            return _align(sd, where=where, ref=ref)
        if kind == "blackbody":
            try:
                kelvin = float(arg)
            except ValueError:
                raise _fail(where, ref, "expected 'blackbody:<temperature in kelvin>', e.g. 'blackbody:3200'") from None
            if not (math.isfinite(kelvin) and 1.0 <= kelvin <= 1e6):
                raise _fail(where, ref, f"blackbody temperature {kelvin:g} K must be within 1–1e6 K")
            return (np.asarray(colour.sd_blackbody(kelvin, FULL_RANGE.shape).values, dtype=np.float64),
                    "none", None)
        if named_light(text) is not None:  # a lamp whose name has a colon
            return _align(named_light(text), where=where, ref=ref)
        prefixes = [*REFLECTANCE_SETS, "blackbody"]
        raise _fail(where, ref, f"unknown prefix {prefix!r}" + _suggest(prefix, prefixes)
                    + "; expected '<set>:<patch>' with a set of " + ", ".join(REFLECTANCE_SETS)
                    + ", or 'blackbody:<kelvin>'")
    sd = named_light(text)
    if sd is None:
        raise _fail(where, ref, "is not a known illuminant or light source" + _suggest_all(text)
                    + "; use a colour-science illuminant (D65, A, FL11, LED-B1, ...) or light "
                      "source (Philips TL-84, LPS, ...), '<set>:<patch>' (colorchecker, "
                      "babelcolor, ...), 'blackbody:<kelvin>', a number or a table")
    return _align(sd, where=where, ref=ref)


def hsi_to_rgb(h: float, s: float, i: float) -> np.ndarray:
    """``(3,)`` RGB of hue ``h`` (degrees), saturation ``s`` and intensity ``i`` by the
    sector formulas of Gonzalez & Woods (Digital Image Processing, "Converting colors from
    HSI to RGB"): in the RG sector (0 <= H < 120) B = I(1 − S),
    R = I[1 + S cos H / cos(60° − H)], G = 3I − (R + B); the GB and BR sectors subtract 120°
    and 240° from H and rotate the roles of R, G, B. I = (R + G + B)/3, so a result may exceed 1
    (the HSI solid is larger than the RGB cube); callers check."""
    h = float(h) % 360.0
    sector, hh = divmod(h, 120.0)
    lo = i * (1.0 - s)
    hi = i * (1.0 + s * math.cos(math.radians(hh)) / math.cos(math.radians(60.0 - hh)))
    mid = 3.0 * i - (lo + hi)
    # RG sector: (R, G, B) = (hi, mid, lo); GB: (lo, hi, mid); BR: (mid, lo, hi)
    if sector == 0:
        return np.array([hi, mid, lo])
    if sector == 1:
        return np.array([lo, hi, mid])
    return np.array([mid, lo, hi])


def hsx_to_linear_srgb(model: str, triple: Any, *, where: str = "", ref: Any = None) -> np.ndarray:
    """``(3,)`` linear sRGB of a colour-picker triple: ``model`` is ``"hsv"``, ``"hsl"`` or
    ``"hsi"``, ``triple`` is [hue in degrees, s, v / l / i] with s and v / l / i in [0, 1].

    The triple is defined on *encoded* sRGB, as colour pickers use it: HSx → encoded R'G'B'
    (``colour.HSV_to_RGB`` / ``colour.HSL_to_RGB``, whose hue is in [0, 1], so h/360 after
    wrapping to [0, 360); HSI by :func:`hsi_to_rgb`, which colour-science does not have) → the
    sRGB decoding (``colour.cctf_decoding(..., function="sRGB")``, IEC 61966-2-1) → linear
    sRGB. SpectrumError naming ``where`` and the key for a bad triple, or an HSI triple
    outside the RGB cube."""
    ref = {model: triple} if ref is None else ref
    names = {"hsv": "[h, s, v]", "hsl": "[h, s, l]", "hsi": "[h, s, i]"}[model]
    third = names[-2]
    try:
        arr = np.asarray(triple, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        arr = None
    if arr is None or arr.shape != (3,):
        raise _fail(where, ref, f"{model!r} must be three numbers {names}: hue in degrees, "
                                f"s and {third} in 0–1")
    if not np.all(np.isfinite(arr)):
        raise _fail(where, ref, f"{model!r} must be three finite numbers {names}")
    h, sat, val = (float(x) for x in arr)
    for label, x in (("s", sat), (third, val)):
        if not 0.0 <= x <= 1.0:
            raise _fail(where, ref, f"{model!r}: {label} = {x:g} must be within 0–1")
    hue = h % 360.0
    if model in ("hsv", "hsl"):
        return cached("hsx", (model, hue, sat, val), lambda: _hsx_decoded(model, hue, sat, val))
    else:
        encoded = hsi_to_rgb(hue, sat, val)
        if encoded.max() > 1.0 + 1e-12:
            raise _fail(where, ref, f"'hsi': [h, s, i] = [{h:g}, {sat:g}, {val:g}] is outside the "
                                    f"RGB cube (its largest channel is {encoded.max():.4g} > 1): "
                                    "lower s or i")
    return cached("sRGB decoding", encoded.tobytes(), lambda: _decoded(encoded))


def _hsx_decoded(model: str, hue: float, sat: float, val: float) -> np.ndarray:
    """Linear sRGB of an HSV or HSL triple (hue in degrees in [0, 360)), by colour-science."""
    to_rgb = colour.HSV_to_RGB if model == "hsv" else colour.HSL_to_RGB
    return _decoded(np.asarray(to_rgb(np.array([hue / 360.0, sat, val])), dtype=np.float64))


def _decoded(encoded: np.ndarray) -> np.ndarray:
    encoded = np.clip(encoded, 0.0, 1.0)  # rounding of the conversions only
    return np.asarray(colour.cctf_decoding(encoded, function="sRGB"), dtype=np.float64)


def _from_rgb(rgb: Any, *, where: str, ref: Any) -> _Resolved:
    try:
        arr = np.asarray(rgb, dtype=np.float64)
    except (TypeError, ValueError, OverflowError):
        raise _fail(where, ref, "rgb must be three numbers (linear sRGB)") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise _fail(where, ref, "rgb must be three finite numbers (linear sRGB)")
    if np.any(arr < 0):
        raise _fail(where, ref, "rgb components must be >= 0")
    return cached("rgb", arr.tobytes(), lambda: _from_rgb_colour(arr, where=where, ref=ref))


def _from_rgb_colour(rgb: np.ndarray, *, where: str, ref: Any) -> _Resolved:
    sd = colour.recovery.RGB_to_sd_Mallett2019(rgb)
    values, interpolation, domain = _align(sd, where=where, ref=ref)
    return np.clip(values, 0.0, 1.0), interpolation, domain


@lru_cache(maxsize=None)
def rgb_basis(wavelengths: WavelengthRange = DEFAULT_RANGE) -> np.ndarray:
    """``(3, wavelengths.size)`` the Mallett & Yuksel 2019 sRGB basis spectra (red, green,
    blue) on the grid of ``wavelengths`` (aligned onto 360–830 nm like every spectrum, then
    sliced; beyond the basis' 380–780 nm its end values are held).

    :func:`colour.recovery.RGB_to_sd_Mallett2019` is ``Σ_c rgb_c · B_c`` on the basis' own
    380–780 nm, 5 nm table; aligning is linear, so ``rgb @ rgb_basis()`` is the ``{rgb = ...}``
    reflectance of ``rgb`` up to rounding and the final clip to [0, 1] (on 400–700 nm the
    aligned basis sums to 1 within 6.3e-9, every value is in [0.005, 0.98]). Textures uplift
    their texels with it (engine/textures.py), which keeps the uplift linear in the texel.
    Read-only."""
    out = cached("rgb basis", (wavelengths.start, wavelengths.end), lambda: _rgb_basis(wavelengths))
    out.setflags(write=False)
    return out


def _rgb_basis(wavelengths: WavelengthRange) -> np.ndarray:
    basis = colour.recovery.MSDS_BASIS_FUNCTIONS_sRGB_MALLETT2019
    rows = [_align(colour.SpectralDistribution(basis.values[:, i], basis.wavelengths),
                   where="", ref=f"Mallett 2019 basis {i}")[0][wavelengths.full_slice]
            for i in range(3)]
    return np.ascontiguousarray(np.array(rows))


def _from_dict(ref: dict, *, base_dir: Path | None, where: str) -> _Resolved:
    keys = set(ref)
    unknown = sorted(keys - set(_ALL_TABLE_KEYS))
    if unknown:
        k = unknown[0]
        raise _fail(where, ref, f"unknown key {k!r}" + _suggest(k, _ALL_TABLE_KEYS)
                    + "; a spectrum table has 'csv', 'wavelengths'+'values', 'rgb', 'hsv', 'hsl', 'hsi' or 'line' (+'width')")
    if "csv" in keys:
        if keys != {"csv"}:
            raise _fail(where, ref, "'csv' cannot be combined with other keys")
        path = ref["csv"]
        if not isinstance(path, str | os.PathLike):
            raise _fail(where, ref, "'csv' must be a file path string")
        path = Path(path)
        if not path.is_absolute() and base_dir is not None:
            path = Path(base_dir) / path
        wl, v = read_spectrum_csv(path, where=where)
        return _from_table(wl, v, where=where, ref=str(path))
    if "wavelengths" in keys or "values" in keys:
        if keys != {"wavelengths", "values"}:
            raise _fail(where, ref, "an inline table needs exactly 'wavelengths' and 'values'")
        return _from_table(ref["wavelengths"], ref["values"], where=where, ref=ref)
    if "rgb" in keys:
        if keys != {"rgb"}:
            raise _fail(where, ref, "'rgb' cannot be combined with other keys")
        return _from_rgb(ref["rgb"], where=where, ref=ref)
    for model in HUE_MODELS:
        if model in keys:
            if keys != {model}:
                raise _fail(where, ref, f"{model!r} cannot be combined with other keys")
            return _from_rgb(hsx_to_linear_srgb(model, ref[model], where=where, ref=ref),
                             where=where, ref=ref)
    if "line" in keys:
        if not keys <= {"line", "width"}:
            raise _fail(where, ref, "'line' takes only 'width'")
        return _line(ref["line"], ref.get("width", 1.0), where=where, ref=ref), "none", None
    raise _fail(where, ref, "empty table; expected 'csv', 'wavelengths'+'values', 'rgb', 'hsv', 'hsl', 'hsi' or 'line'")


def resolve_spectrum(ref: Any, *, base_dir: str | os.PathLike | None = None, where: str = "") -> Spectrum:
    """Resolve a spectrum reference to a :class:`Spectrum` on the 1 nm grid.

    Parameters
    ----------
    ref
        Any reference in the table of this module's docstring, or a :class:`Spectrum`.
    base_dir
        Folder that relative CSV paths are relative to (the scene file's folder).
    where
        Location for error messages, e.g. ``"scene.toml: material.red.kd"``.

    Raises
    ------
    SpectrumError
        With a message naming ``where``, the reference and what was expected; unknown names
        come with the closest known names.
    """
    base = Path(base_dir) if base_dir is not None else None
    interpolation, domain = "none", None
    if isinstance(ref, Spectrum):
        return ref
    if isinstance(ref, bool):
        raise _fail(where, ref, "expected a number, a name or a table, not a boolean")
    if isinstance(ref, int | float | np.integer | np.floating):
        try:
            x = float(ref)
        except OverflowError:  # an integer beyond float64
            x = math.inf
        if not math.isfinite(x):
            raise _fail(where, ref, "a constant spectrum must be a finite number")
        if x < 0:
            raise _fail(where, ref, "a constant spectrum must be >= 0")
        full = np.full(FULL_RANGE.size, x)
        label = f"{x:g}"
    elif isinstance(ref, str):
        full, interpolation, domain = _from_string(ref, where=where)
        label = ref
    elif is_spectral_distribution(ref):
        full, interpolation, domain = _align(ref, where=where, ref=ref.name)
        label = ref.name
    elif isinstance(ref, dict):
        full, interpolation, domain = _from_dict(ref, base_dir=base, where=where)
        label = _dict_label(ref)
    elif isinstance(ref, np.ndarray | list | tuple):
        sizes = (f"{GRID_SIZE} values (400–700 nm at 1 nm) or {FULL_RANGE.size} "
                 f"({FULL_RANGE} at 1 nm)")
        try:
            arr = np.asarray(ref, dtype=np.float64) if np.size(ref) else np.zeros(0)
        except (TypeError, ValueError, OverflowError):
            raise _fail(where, ref, f"an array spectrum must be {sizes}; for a named spectrum "
                                    "write the name without brackets") from None
        if arr.shape not in ((GRID_SIZE,), (FULL_RANGE.size,)):
            raise _fail(where, "<array>", f"an array spectrum must have {sizes}, got shape {arr.shape}")
        if not np.all(np.isfinite(arr)) or np.any(arr < 0):
            raise _fail(where, "<array>", "an array spectrum must be finite and >= 0")
        label = "<array>"
        if arr.shape == (GRID_SIZE,):  # 400–700 nm: extended with its end values beyond
            return Spectrum(np.ascontiguousarray(arr.copy()), label)
        full = arr.copy()
    else:
        raise _fail(where, ref, f"expected a number, a name, a table or a SpectralDistribution, "
                                f"not {type(ref).__name__}")
    full = np.ascontiguousarray(full, dtype=np.float64)
    values = np.ascontiguousarray(full[DEFAULT_RANGE.full_slice])
    return Spectrum(values, label, interpolation, full, domain)


def _dict_label(ref: dict) -> str:
    if "csv" in ref:
        return str(ref["csv"])
    if "rgb" in ref:
        return "rgb:" + ",".join(f"{float(x):g}" for x in ref["rgb"])
    for model in HUE_MODELS:
        if model in ref:
            return f"{model}:" + ",".join(f"{float(x):g}" for x in ref[model])
    if "line" in ref:
        return f"line:{float(ref['line']):g}nm/{float(ref.get('width', 1.0)):g}nm"
    return "table"
