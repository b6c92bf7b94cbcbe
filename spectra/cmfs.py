"""Colour matching functions on the 1 nm grid (over a render's wavelength range)."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from ._colour import colour, import_colour
from .errors import SpectrumError
from .grid import DEFAULT_RANGE, WavelengthRange
from .naming import did_you_mean
from .table_cache import cached

DEFAULT_OBSERVER = "CIE 1931 2 Degree Standard Observer"
"""The observer used everywhere unless another is asked for (DESIGN.md)."""

XYZ_OBSERVERS = (
    "CIE 1931 2 Degree Standard Observer",
    "CIE 1964 10 Degree Standard Observer",
    "CIE 2015 2 Degree Standard Observer",
    "CIE 2015 10 Degree Standard Observer",
)
"""The observers the engine accepts: colour-science's CIE XYZ colour matching functions
(x̄, ȳ, z̄, with ȳ the luminous efficiency function). The other ``colour.MSDS_CMFS`` entries
are RGB colour matching functions (Wright & Guild, Stiles & Burch) or cone fundamentals
(Stockman & Sharpe, Smith & Pokorny): integrating with them gives RGB or LMS, not XYZ, and
their second function is not luminance, so they cannot stand in for an XYZ observer."""


def observer_names() -> list[str]:
    """Observers the engine accepts (:data:`XYZ_OBSERVERS`, colour-science's names)."""
    return list(XYZ_OBSERVERS)


@lru_cache(maxsize=None)
def _datasets():
    import_colour()
    from colour.colorimetry.datasets import cmfs as datasets

    return datasets


@lru_cache(maxsize=None)
def _accepted() -> dict[str, str]:
    """Lower-case name or colour-science alias (``cie_2_1931``) → canonical XYZ observer
    (from the table cache when it holds it)."""
    return cached("observer names", (), _accepted_from_colour)


def _accepted_from_colour() -> dict[str, str]:
    names = {name.lower(): name for name in XYZ_OBSERVERS}
    standard = _datasets().MSDS_CMFS_STANDARD_OBSERVER
    for key in standard:
        if key.lower() not in names and standard[key].name in XYZ_OBSERVERS:
            names[key.lower()] = standard[key].name
    return names


def _kind(name: str) -> str:
    """What the colour-science CMFs ``name`` are, when they are not an XYZ observer."""
    datasets = _datasets()
    if name in datasets.MSDS_CMFS_RGB:
        return "RGB colour matching functions"
    if name in datasets.MSDS_CMFS_LMS:
        return "cone fundamentals (LMS)"
    return "colour matching functions of another kind"


def xyz_observer(observer: str) -> str:
    """The canonical colour-science name of a CIE XYZ observer.

    Accepts the names of :data:`XYZ_OBSERVERS` in any case and colour-science's aliases
    (``"cie_2_1931"``, ``"cie_10_1964"``). Raises :class:`SpectrumError` for other colour
    matching functions (RGB CMFs, cone fundamentals), naming what they are, and for unknown
    names; the message lists the accepted observers.
    """
    accepted = "; accepted observers: " + ", ".join(repr(n) for n in XYZ_OBSERVERS)
    if not isinstance(observer, str):
        raise SpectrumError(f"observer must be a string (a colour-science observer name), "
                            f"got {type(observer).__name__}{accepted}")
    name = _accepted().get(observer.strip().lower())
    if name is not None:
        return name
    if observer in colour.MSDS_CMFS:  # case-insensitive, like colour-science's own look-ups
        raise SpectrumError(f"observer {observer!r}: {_kind(observer)}, not CIE XYZ colour "
                            f"matching functions; its output would not be XYZ{accepted}")
    hint = did_you_mean(observer, XYZ_OBSERVERS, cutoff=0.4)
    raise SpectrumError(f"unknown observer {observer!r}{hint}{accepted}")


@lru_cache(maxsize=None)
def cmfs(observer: str = DEFAULT_OBSERVER, wavelengths: WavelengthRange = DEFAULT_RANGE) -> np.ndarray:
    """x̄, ȳ, z̄ of ``observer`` at 400, 401, ..., 700 nm: ``(301, 3)`` float64, read-only; over
    another :class:`~spectra.grid.WavelengthRange`, ``(wavelengths.size, 3)``.

    ``observer`` is a CIE XYZ observer (see :func:`xyz_observer`; SpectrumError otherwise).
    colour-science tabulates the CIE observers at 1 nm (1931 and 1964 over 360–830 nm, the
    2015 observers over 390–830 nm), so restricting them to a range is a trim, not an
    interpolation. Where a range reaches beyond an observer's table (360–389 nm of the 2015
    observers) the functions are 0: the integral covers the observer's own domain, as
    colour-science's ``sd_to_XYZ`` does (it aligns the spectrum to the CMFs' shape). Values
    beyond the range never enter an integral.
    """
    name = xyz_observer(observer)
    values = cached("cmfs", (name, wavelengths.start, wavelengths.end),
                    lambda: _cmfs_from_colour(name, wavelengths))
    values.setflags(write=False)
    return values


def _cmfs_from_colour(name: str, wavelengths: WavelengthRange) -> np.ndarray:
    """:func:`cmfs` computed by colour-science (``MSDS_CMFS[name]`` aligned to the range)."""
    table = colour.MSDS_CMFS[name]
    if wavelengths.is_default:
        values = np.asarray(table.copy().align(wavelengths.shape).values, dtype=np.float64)
    else:
        wl = wavelengths.wavelengths()
        known = np.asarray(table.wavelengths, dtype=np.float64)
        values = np.zeros((wl.size, 3))
        inside = (wl >= known[0]) & (wl <= known[-1])
        lo, hi = wl[inside][0], wl[inside][-1]
        values[inside] = table.copy().align(colour.SpectralShape(lo, hi, 1)).values
    return np.ascontiguousarray(values, dtype=np.float64)
