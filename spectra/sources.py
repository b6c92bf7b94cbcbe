"""Spectrum references → values on the 1 nm grid (400–700 nm).

A *spectrum reference* is what a scene file (or a Python caller) writes for a light, a
material coefficient or the background:

===========================================  ==================================================
reference                                    meaning
===========================================  ==================================================
``0.5``                                      constant spectrum (50 % grey reflectance)
``"D65"``, ``"A"``, ``"FL11"``, ``"LED-B1"``  colour-science illuminant (``colour.SDS_ILLUMINANTS``)
``"Philips TL-84"``, ``"LPS"``, ...          colour-science light source (``colour.SDS_LIGHT_SOURCES``)
``"colorchecker:dark skin"``                 patch of colour-science's ``"ColorChecker N Ohta"``
``"blackbody:3200"``                         Planck radiator at 3200 K (``colour.sd_blackbody``)
``{csv = "file.csv"}``                       two columns, nm and value; relative to ``base_dir``
``{wavelengths = [...], values = [...]}``    inline table
``{rgb = [r, g, b]}``                        linear sRGB, recovered with Mallett & Yuksel 2019
``{line = 589.0, width = 1.0}``              narrow emission line: centre and FWHM, nm
``colour.SpectralDistribution``              from Python callers
``numpy`` array of 301 values                already on the grid (Python callers)
===========================================  ==================================================

Tabulated spectra are brought onto the grid with colour-science's own
``SpectralDistribution.align`` (Sprague interpolation for uniform tables, cubic spline
otherwise). A table must cover 400–700 nm: colour-science would otherwise extrapolate it by
holding its end values, silently inventing data inside the integral, so a short table is an
error. Interpolation can overshoot below zero next to sharp features; such values are set to
0 (a spectrum cannot be negative). Negative values in the input itself are an error.

``{rgb = ...}`` uses :func:`colour.recovery.RGB_to_sd_Mallett2019`: a fixed basis of three
smooth spectra whose combination stays within [0, 1] for any in-gamut colour in [0, 1], costs
nothing per colour, and reproduces the colour under D65. (Jakob & Hanika 2019 gives smoother
spectra but costs about 0.4 s per colour; Smits 1999 is not in colour-science.) The recovered
reflectance is clipped to [0, 1] so that it stays physical for out-of-range inputs too.
"""

from __future__ import annotations

import csv
import difflib
import math
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import colour
import numpy as np

from .errors import SpectrumError
from .grid import GRID_SIZE, SHAPE, WAVELENGTH_MAX, WAVELENGTH_MIN, cell_edges

COLORCHECKER = "ColorChecker N Ohta"
"""colour-science dataset that ``colorchecker:<patch>`` references read."""

_TABLE_KEYS = {
    "csv": {"csv"},
    "table": {"wavelengths", "values"},
    "rgb": {"rgb"},
    "line": {"line", "width"},
}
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
    """

    values: np.ndarray
    label: str

    def __post_init__(self) -> None:
        self.values.setflags(write=False)

    @property
    def is_constant(self) -> bool:
        """True when every grid value is the same (a grey)."""
        return bool(np.all(self.values == self.values[0]))


def _fail(where: str, ref: Any, problem: str) -> SpectrumError:
    prefix = f"{where}: " if where else ""
    return SpectrumError(f"{prefix}spectrum {ref!r}: {problem}")


def _suggest(word: str, choices: list[str]) -> str:
    lowered = {c.lower(): c for c in choices}
    close = difflib.get_close_matches(word.lower(), list(lowered), n=3, cutoff=0.5)
    if not close:
        return ""
    return " (did you mean " + ", ".join(repr(lowered[c]) for c in close) + "?)"


@lru_cache(maxsize=None)
def _illuminant_names() -> dict[str, str]:
    return {name.lower(): name for name in colour.SDS_ILLUMINANTS}


@lru_cache(maxsize=None)
def _patch_names() -> dict[str, str]:
    return {name.lower(): name for name in colour.SDS_COLOURCHECKERS[COLORCHECKER]}


def illuminant_names() -> list[str]:
    """Names accepted as illuminant references (colour-science's ``SDS_ILLUMINANTS``)."""
    return list(colour.SDS_ILLUMINANTS)


def light_source_names() -> list[str]:
    """Names accepted as light-source references (colour-science's ``SDS_LIGHT_SOURCES``:
    measured lamps such as ``"Philips TL-84"``, ``"LPS"``, ``"3-LED-1 (457/540/605)"``)."""
    return list(colour.SDS_LIGHT_SOURCES)


@lru_cache(maxsize=None)
def _light_source_names() -> dict[str, str]:
    return {name.lower(): name for name in colour.SDS_LIGHT_SOURCES}


def named_light(name: str) -> colour.SpectralDistribution | None:
    """colour-science's spectrum called ``name`` (case-insensitive, surrounding spaces
    ignored): an illuminant (``SDS_ILLUMINANTS``) or else a light source
    (``SDS_LIGHT_SOURCES``; the two sets share no name); None when neither has it.

    The one place where spectrum names are looked up in colour-science's light datasets."""
    key = name.strip().lower()
    illuminant = _illuminant_names().get(key)
    if illuminant is not None:
        return colour.SDS_ILLUMINANTS[illuminant]
    source = _light_source_names().get(key)
    return colour.SDS_LIGHT_SOURCES[source] if source is not None else None


def colorchecker_patch_names() -> list[str]:
    """The 24 patch names of ``"ColorChecker N Ohta"``, in chart order."""
    return list(colour.SDS_COLOURCHECKERS[COLORCHECKER])


def align_to_grid(sd: colour.SpectralDistribution, *, where: str = "", ref: Any = None) -> np.ndarray:
    """Bring a colour-science spectrum onto the grid; ``(301,)`` float64.

    The spectrum must cover 400–700 nm (no extrapolation); it is aligned with
    ``SpectralDistribution.align`` and negative interpolation overshoot is set to 0.
    """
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
    values = np.asarray(sd.copy().align(SHAPE).values, dtype=np.float64)
    return np.maximum(values, 0.0)


def _from_table(wavelengths: Any, values: Any, *, where: str, ref: Any) -> np.ndarray:
    try:
        wl = np.asarray(wavelengths, dtype=np.float64)
        v = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise _fail(where, ref, "wavelengths and values must be lists of numbers") from None
    if wl.ndim != 1 or v.ndim != 1 or wl.size != v.size:
        raise _fail(where, ref, f"wavelengths ({wl.size}) and values ({v.size}) must be "
                                "1-D lists of the same length")
    if wl.size < 2:
        raise _fail(where, ref, "needs at least two (wavelength, value) pairs")
    if not (np.all(np.isfinite(wl)) and np.all(np.isfinite(v))):
        raise _fail(where, ref, "has NaN or infinite entries")
    if np.any(np.diff(wl) <= 0):
        i = int(np.argmax(np.diff(wl) <= 0))
        raise _fail(where, ref, f"wavelengths must be strictly increasing ({wl[i]:g} then {wl[i + 1]:g})")
    return align_to_grid(colour.SpectralDistribution(v, wl), where=where, ref=ref)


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
        raise _fail(where, ref, "needs at least two data rows (nm, value)")
    return np.array(wl), np.array(val)


def _line(centre: Any, width: Any, *, where: str, ref: Any) -> np.ndarray:
    try:
        c, w = float(centre), float(width)
    except (TypeError, ValueError):
        raise _fail(where, ref, "line and width must be numbers (nm)") from None
    if not (math.isfinite(c) and WAVELENGTH_MIN <= c <= WAVELENGTH_MAX):
        raise _fail(where, ref, f"line centre {c:g} nm must lie within 400–700 nm")
    if not (math.isfinite(w) and w > 0):
        raise _fail(where, ref, f"line width {w:g} nm must be > 0")
    # Gaussian of the given FWHM, integrated exactly over each 1 nm cell, so that the grid holds
    # the line's energy whatever its width (a 0.1 nm line is not lost between grid points).
    sigma = w / (2.0 * math.sqrt(2.0 * math.log(2.0)))
    cdf = np.array([0.5 * (1.0 + math.erf((e - c) / (sigma * math.sqrt(2.0)))) for e in cell_edges()])
    values = np.diff(cdf)  # energy per 1 nm cell, total 1 for a line well inside the domain
    return np.maximum(values, 0.0)


def _from_string(ref: str, *, where: str) -> np.ndarray:
    text = ref.strip()
    prefix, sep, rest = text.partition(":")
    if sep:
        kind = prefix.strip().lower()
        arg = rest.strip()
        if kind == "colorchecker":
            name = _patch_names().get(arg.lower())
            if name is None:
                raise _fail(where, ref, f"no ColorChecker patch named {arg!r}"
                            + _suggest(arg, colorchecker_patch_names())
                            + "; patches: " + ", ".join(colorchecker_patch_names()))
            sd = colour.SDS_COLOURCHECKERS[COLORCHECKER][name]
            return align_to_grid(sd, where=where, ref=ref)
        if kind == "blackbody":
            try:
                kelvin = float(arg)
            except ValueError:
                raise _fail(where, ref, "expected 'blackbody:<temperature in kelvin>', e.g. 'blackbody:3200'") from None
            if not (math.isfinite(kelvin) and 1.0 <= kelvin <= 1e6):
                raise _fail(where, ref, f"blackbody temperature {kelvin:g} K must be within 1–1e6 K")
            return np.asarray(colour.sd_blackbody(kelvin, SHAPE).values, dtype=np.float64)
        raise _fail(where, ref, f"unknown prefix {prefix!r}" + _suggest(prefix, ["colorchecker", "blackbody"])
                    + "; expected 'colorchecker:<patch>' or 'blackbody:<kelvin>'")
    sd = named_light(text)
    if sd is None:
        raise _fail(where, ref, "is not a known illuminant or light source"
                    + _suggest(text, illuminant_names() + light_source_names())
                    + "; use a colour-science illuminant name (D65, A, FL11, LED-B1, ...) or "
                      "light source name (Philips TL-84, LPS, ...), 'colorchecker:<patch>', "
                      "'blackbody:<kelvin>', a number or a table")
    return align_to_grid(sd, where=where, ref=ref)


def _from_rgb(rgb: Any, *, where: str, ref: Any) -> np.ndarray:
    try:
        arr = np.asarray(rgb, dtype=np.float64)
    except (TypeError, ValueError):
        raise _fail(where, ref, "rgb must be three numbers (linear sRGB)") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise _fail(where, ref, "rgb must be three finite numbers (linear sRGB)")
    if np.any(arr < 0):
        raise _fail(where, ref, "rgb components must be >= 0")
    sd = colour.recovery.RGB_to_sd_Mallett2019(arr)
    return np.clip(align_to_grid(sd, where=where, ref=ref), 0.0, 1.0)


def _from_dict(ref: dict, *, base_dir: Path | None, where: str) -> np.ndarray:
    keys = set(ref)
    unknown = sorted(keys - set(_ALL_TABLE_KEYS))
    if unknown:
        k = unknown[0]
        raise _fail(where, ref, f"unknown key {k!r}" + _suggest(k, _ALL_TABLE_KEYS)
                    + "; a spectrum table has 'csv', 'wavelengths'+'values', 'rgb' or 'line' (+'width')")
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
    if "line" in keys:
        if not keys <= {"line", "width"}:
            raise _fail(where, ref, "'line' takes only 'width'")
        return _line(ref["line"], ref.get("width", 1.0), where=where, ref=ref)
    raise _fail(where, ref, "empty table; expected 'csv', 'wavelengths'+'values', 'rgb' or 'line'")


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
    if isinstance(ref, Spectrum):
        return ref
    if isinstance(ref, bool):
        raise _fail(where, ref, "expected a number, a name or a table, not a boolean")
    if isinstance(ref, int | float | np.integer | np.floating):
        x = float(ref)
        if not math.isfinite(x):
            raise _fail(where, ref, "a constant spectrum must be a finite number")
        if x < 0:
            raise _fail(where, ref, "a constant spectrum must be >= 0")
        values = np.full(GRID_SIZE, x)
        label = f"{x:g}"
    elif isinstance(ref, str):
        values = _from_string(ref, where=where)
        label = ref
    elif isinstance(ref, colour.SpectralDistribution):
        values = align_to_grid(ref, where=where, ref=ref.name)
        label = ref.name
    elif isinstance(ref, dict):
        values = _from_dict(ref, base_dir=base, where=where)
        label = _dict_label(ref)
    elif isinstance(ref, np.ndarray | list | tuple):
        arr = np.asarray(ref, dtype=np.float64) if np.size(ref) else np.zeros(0)
        if arr.shape != (GRID_SIZE,):
            raise _fail(where, "<array>", f"an array spectrum must have {GRID_SIZE} values "
                                          f"(400–700 nm at 1 nm), got shape {arr.shape}")
        if not np.all(np.isfinite(arr)) or np.any(arr < 0):
            raise _fail(where, "<array>", "an array spectrum must be finite and >= 0")
        values = arr.copy()
        label = "<array>"
    else:
        raise _fail(where, ref, f"expected a number, a name, a table or a SpectralDistribution, "
                                f"not {type(ref).__name__}")
    return Spectrum(np.ascontiguousarray(values, dtype=np.float64), label)


def _dict_label(ref: dict) -> str:
    if "csv" in ref:
        return str(ref["csv"])
    if "rgb" in ref:
        return "rgb:" + ",".join(f"{float(x):g}" for x in ref["rgb"])
    if "line" in ref:
        return f"line:{float(ref['line']):g}nm/{float(ref.get('width', 1.0)):g}nm"
    return "table"
