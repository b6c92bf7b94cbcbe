"""The linear sRGB ↔ CIE XYZ matrices every part of the colour side uses (no adaptation).

``XYZ_TO_SRGB_MATRIX`` is colour-science's sRGB XYZ → RGB matrix, IEC 61966-2-1's (rounded to
4 decimals); colour-science's RGB → XYZ matrix is derived from the primaries, and the two are
inverses only to ~4e-5. The engine uses the exact inverse of the former
(``SRGB_TO_XYZ_MATRIX``), so that XYZ → RGB → XYZ round-trips exactly. The matrix and the
white come from colour-science's sRGB colourspace through the table cache
(:mod:`spectra.table_cache`); ``SRGB``, the colourspace object itself, is looked up (importing
colour-science) on first use.
"""

from __future__ import annotations

import numpy as np

from ._colour import colour
from .table_cache import cached


def _srgb_tables() -> dict[str, np.ndarray]:
    srgb = colour.RGB_COLOURSPACES["sRGB"]
    return {"matrix_XYZ_to_RGB": np.asarray(srgb.matrix_XYZ_to_RGB, dtype=np.float64),
            "whitepoint": np.asarray(srgb.whitepoint, dtype=np.float64)}


_TABLES = cached("srgb", (), _srgb_tables)

XYZ_TO_SRGB_MATRIX = _TABLES["matrix_XYZ_to_RGB"]
SRGB_TO_XYZ_MATRIX = np.linalg.inv(XYZ_TO_SRGB_MATRIX)

SRGB_WHITEPOINT = _TABLES["whitepoint"]
"""xy ``(2,)`` of the sRGB white, D65 (CIE 1931 2°), as colour-science's sRGB colourspace has it."""


def __getattr__(name: str):
    if name == "SRGB":  # colour-science's sRGB colourspace (Rec.709 primaries, D65 white)
        return colour.RGB_COLOURSPACES["sRGB"]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
