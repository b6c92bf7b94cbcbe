"""The wavelength grid: 1 nm steps, 400–700 nm by default, any range inside 360–830 nm.

Every spectrum in spectrashade is brought onto the 1 nm grid before anything else happens to
it. Each value stands for the 1 nm cell centred on its wavelength, which is the rectangle rule
colour-science's ``'Integration'`` method uses (``sum(values * cmf) * 1 nm``); the cells of a
range start–end tile [start − 0.5, end + 0.5] nm (the 301 nm span [399.5, 700.5] nm by
default), and the N sampling bins partition that span (see :mod:`spectra.sampling`). With this
convention the box sampling with one bin per cell is *exactly* the 1 nm reference.

A render integrates over one :class:`WavelengthRange` (``[render] wavelengths``): the
lecture's 400–700 nm unless another is asked for; every range lies on the 1 nm grid inside
:data:`FULL_RANGE`, 360–830 nm, where colour-science tabulates the CIE observers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from ._colour import colour
import numpy as np

from .errors import SpectrumError

WAVELENGTH_MIN = 400.0
"""First wavelength of the default range, nm."""

WAVELENGTH_MAX = 700.0
"""Last wavelength of the default range, nm."""

GRID_SIZE = 301
"""Number of values of the default range (1 nm spacing)."""

# SHAPE, colour-science's shape of the default range (for ``align`` and ``shape=``
# arguments), is made on first use (module ``__getattr__``): it needs colour-science.

FULL_MIN = 360
"""First wavelength any range may start at, nm (colour-science's CIE observers start here)."""

FULL_MAX = 830
"""Last wavelength any range may end at, nm."""


@dataclass(frozen=True)
class WavelengthRange:
    """A range of the 1 nm grid: ``start``, start + 1, ..., ``end`` nm (whole numbers,
    360 <= start < end <= 830). Build checked ones with :func:`wavelength_range`."""

    start: int = 400
    end: int = 700

    @property
    def size(self) -> int:
        """Number of 1 nm values, end − start + 1 (301 for 400–700 nm)."""
        return self.end - self.start + 1

    @property
    def is_default(self) -> bool:
        """True for the lecture's 400–700 nm."""
        return self.start == 400 and self.end == 700

    @property
    def shape(self) -> colour.SpectralShape:
        """colour-science shape of the range, 1 nm interval."""
        return _default_shape() if self.is_default else colour.SpectralShape(self.start, self.end, 1)

    @property
    def full_slice(self) -> slice:
        """Where the range sits in values on :data:`FULL_RANGE` (360–830 nm)."""
        return slice(self.start - FULL_MIN, self.end - FULL_MIN + 1)

    def wavelengths(self) -> np.ndarray:
        """The range's wavelengths, nm: ``(size,)`` float64, start, start + 1, ..., end."""
        return np.linspace(float(self.start), float(self.end), self.size)

    def cell_edges(self) -> np.ndarray:
        """Edges of the 1 nm cells, nm: ``(size + 1,)`` float64, start − 0.5, ..., end + 0.5."""
        return np.linspace(self.start - 0.5, self.end + 0.5, self.size + 1)

    def __str__(self) -> str:
        return f"{self.start}–{self.end} nm"


DEFAULT_RANGE = WavelengthRange(400, 700)
"""The lecture's range, the default of every render."""

FULL_RANGE = WavelengthRange(FULL_MIN, FULL_MAX)
"""The widest range; spectra are resolved onto it (:class:`spectra.sources.Spectrum`)."""


def wavelength_range(value: Any, where: str = "wavelengths") -> WavelengthRange:
    """A :class:`WavelengthRange` from ``[start, end]`` (two whole numbers of nm, a list, a
    tuple or ``"start,end"``), a WavelengthRange, or None (the default 400–700 nm).

    Raises :class:`SpectrumError` starting with ``where`` for anything else: not two values,
    values that are not whole numbers, start >= end, or a range outside 360–830 nm.
    """
    if value is None:
        return DEFAULT_RANGE
    if isinstance(value, WavelengthRange):
        return value
    expected = (f"expected [start, end]: two whole numbers of nm with {FULL_MIN} <= start < end "
                f"<= {FULL_MAX} (the 1 nm grid colour-science's observers cover)")
    given = value
    if isinstance(value, str):
        parts = [p.strip() for p in value.replace("–", ",").split(",")]
        try:
            value = [float(p) for p in parts]
        except ValueError:
            raise SpectrumError(f"{where}: {given!r} is not two numbers; {expected}") from None
    if isinstance(value, bytes | dict) or not hasattr(value, "__len__") or len(value) != 2:
        raise SpectrumError(f"{where}: got {given!r}; {expected}")
    ends = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
            raise SpectrumError(f"{where}: {v!r} is not a number; {expected}")
        if not (math.isfinite(float(v)) and float(v) == int(v)):
            raise SpectrumError(f"{where}: {v!r} is not a whole number of nm; {expected}")
        ends.append(int(v))
    start, end = ends
    if start >= end:
        raise SpectrumError(f"{where}: start {start} nm is not below end {end} nm; {expected}")
    if start < FULL_MIN or end > FULL_MAX:
        raise SpectrumError(f"{where}: {start}–{end} nm reaches outside {FULL_MIN}–{FULL_MAX} nm; "
                            f"{expected}")
    return WavelengthRange(start, end)


def _default_shape():
    shape = globals().get("SHAPE")
    if shape is None:
        shape = globals()["SHAPE"] = colour.SpectralShape(WAVELENGTH_MIN, WAVELENGTH_MAX, 1)
    return shape


def __getattr__(name: str):
    if name == "SHAPE":
        return _default_shape()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def wavelength_grid(wavelengths: WavelengthRange = DEFAULT_RANGE) -> np.ndarray:
    """The grid wavelengths, nm: ``(301,)`` float64, 400, 401, ..., 700 (or the range's)."""
    return wavelengths.wavelengths()


def cell_edges(wavelengths: WavelengthRange = DEFAULT_RANGE) -> np.ndarray:
    """Edges of the 1 nm cells, nm: ``(302,)`` float64, 399.5, 400.5, ..., 700.5 (or the range's)."""
    return wavelengths.cell_edges()
