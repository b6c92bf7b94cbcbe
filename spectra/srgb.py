"""The linear sRGB ↔ CIE XYZ matrices every part of the colour side uses (no adaptation).

``XYZ_TO_SRGB_MATRIX`` is colour-science's sRGB XYZ → RGB matrix, IEC 61966-2-1's (rounded to
4 decimals); colour-science's RGB → XYZ matrix is derived from the primaries, and the two are
inverses only to ~4e-5. The engine uses the exact inverse of the former
(``SRGB_TO_XYZ_MATRIX``), so that XYZ → RGB → XYZ round-trips exactly.
"""

from __future__ import annotations

import colour
import numpy as np

SRGB = colour.RGB_COLOURSPACES["sRGB"]
"""colour-science's sRGB colourspace (Rec.709 primaries, D65 white)."""

XYZ_TO_SRGB_MATRIX = np.asarray(SRGB.matrix_XYZ_to_RGB, dtype=np.float64)
SRGB_TO_XYZ_MATRIX = np.linalg.inv(XYZ_TO_SRGB_MATRIX)
