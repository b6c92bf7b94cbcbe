"""Colour differences: CIEDE2000 between XYZ arrays, on CIE Lab with a stated white, and the
statistics every report of them uses.

* :func:`xyz_to_lab` — Lab relative to a stated white.
* :func:`delta_e_2000` — CIEDE2000 (``colour.delta_E(..., method='CIE 2000')``).
* :func:`delta_e_statistics` — mean, median, 95th percentile and maximum.
"""

from __future__ import annotations

from ._colour import colour
import numpy as np

from .errors import SpectrumError


def xyz_to_lab(xyz: np.ndarray, white_xyz: np.ndarray) -> np.ndarray:
    """CIE L*a*b* of ``(..., 3)`` XYZ relative to the white ``white_xyz`` (3,).

    The white is the XYZ of the perfect diffuser under the scene's light (any luminance):
    XYZ is divided by the white's Y, and the white's chromaticity is the Lab reference white,
    through ``colour.XYZ_to_Lab``.
    """
    white = np.asarray(white_xyz, dtype=np.float64)
    if white.shape != (3,) or not np.all(np.isfinite(white)) or not white[1] > 0:
        raise SpectrumError(f"the Lab white must be an XYZ triple with Y > 0, got {white_xyz!r}")
    return colour.XYZ_to_Lab(np.asarray(xyz, dtype=np.float64) / white[1], colour.XYZ_to_xy(white))


def delta_e_2000(xyz_a: np.ndarray, xyz_b: np.ndarray, white_xyz: np.ndarray) -> np.ndarray:
    """CIEDE2000 between two ``(..., 3)`` XYZ arrays, on Lab relative to ``white_xyz``;
    returns ``(...)`` (``colour.delta_E(..., method='CIE 2000')``)."""
    return np.asarray(colour.delta_E(xyz_to_lab(xyz_a, white_xyz), xyz_to_lab(xyz_b, white_xyz),
                                     method="CIE 2000"), dtype=np.float64)


STATISTICS = ("mean", "median", "p95", "max")
"""The statistics :func:`delta_e_statistics` reports, in this order."""


def delta_e_statistics(values: np.ndarray, empty: float | None = None) -> dict[str, float | None]:
    """``{"mean", "median", "p95", "max"}`` of ``values`` (any shape, finite), as floats;
    ``p95`` is ``numpy.percentile(values, 95)`` (linear interpolation). Every statistic is
    ``empty`` when there are no values."""
    v = np.asarray(values, dtype=np.float64).ravel()
    if v.size == 0:
        return dict.fromkeys(STATISTICS, empty)
    return {"mean": float(v.mean()), "median": float(np.median(v)),
            "p95": float(np.percentile(v, 95)), "max": float(v.max())}
