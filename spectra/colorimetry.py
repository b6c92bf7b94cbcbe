"""Colorimetry: spectra → CIE XYZ → linear sRGB, light normalisation, white balance.

Conventions (docs/design.md, "Numerical conventions"):

* XYZ is on the 0–1 scale (a perfect white diffuser under a light of intensity 1 has Y = 1),
  not colour-science's 0–100 scale of ``sd_to_XYZ``.
* The 1 nm reference for a diffuse reflectance R lit by a light S is
  ``colour.sd_to_XYZ(R, cmfs, illuminant=S, method='Integration')/100`` over 400–700 nm, i.e.
  ``sum(R·S·cmf) / sum(S·ȳ)`` on the grid (:func:`reference_xyz`); over another wavelength
  range (``wavelengths=``, a :class:`~spectra.grid.WavelengthRange`) the same sums over it.
* A light is scaled so that *its* luminance, computed in the representation that is rendered
  (the N samples and their weights), equals its ``intensity`` (:func:`normalise_light`).
* XYZ ↔ linear sRGB uses colour-science's sRGB colourspace with no chromatic adaptation; white
  balancing is a separate, explicit step (:func:`white_balance`).
"""

from __future__ import annotations

import math
from typing import Any

from ._colour import colour
import numpy as np

from .cmfs import DEFAULT_OBSERVER, cmfs
from .errors import SpectrumError
from .grid import DEFAULT_RANGE, WavelengthRange
from .sampling import Sampling
from .sources import Spectrum
from .srgb import SRGB_TO_XYZ_MATRIX, SRGB_WHITEPOINT, XYZ_TO_SRGB_MATRIX  # noqa: F401  (re-exported)
from .table_cache import cached


LUMINANCE_FLOOR = 1e-300
"""A sampled light luminance at or below this is zero: no sample sees the light."""


def _values(spectrum: Spectrum | np.ndarray,
            wavelengths: WavelengthRange = DEFAULT_RANGE) -> np.ndarray:
    """A Spectrum's values over ``wavelengths``, or an array already on it (its last axis)."""
    if isinstance(spectrum, Spectrum):
        return spectrum.on(wavelengths)
    values = np.asarray(spectrum, dtype=np.float64)
    if values.shape[-1:] != (wavelengths.size,):
        raise SpectrumError(f"a spectrum over {wavelengths} has {wavelengths.size} values, got "
                            f"shape {values.shape}")
    return values


def spectrum_xyz(spectrum: Spectrum | np.ndarray, observer: str = DEFAULT_OBSERVER,
                 wavelengths: WavelengthRange = DEFAULT_RANGE) -> np.ndarray:
    """Unnormalised tristimulus ``sum(S·cmf)·1 nm`` of ``(..., 301)`` values (``(..., M)``
    over another range) → ``(..., 3)``."""
    return _values(spectrum, wavelengths) @ cmfs(observer, wavelengths)


def reference_xyz(reflectance: Spectrum | np.ndarray, light: Spectrum | np.ndarray,
                  observer: str = DEFAULT_OBSERVER,
                  wavelengths: WavelengthRange = DEFAULT_RANGE) -> np.ndarray:
    """1 nm XYZ of a diffuse reflectance lit head-on by a light of unit luminance.

    ``sum(R·S·cmf) / sum(S·ȳ)``, which is ``colour.sd_to_XYZ(R, cmfs, S,
    method='Integration')/100`` restricted to 400–700 nm (to ``wavelengths``).
    ``reflectance`` may have leading axes ``(..., 301)``; returns ``(..., 3)``.
    """
    s = _values(light, wavelengths)
    cmf = cmfs(observer, wavelengths)
    y = float(s @ cmf[:, 1])
    if not y > LUMINANCE_FLOOR:
        raise SpectrumError(f"light has zero luminance over {wavelengths}")
    return (_values(reflectance, wavelengths) * s) @ cmf / y


def sampled_luminance(sampled_light: np.ndarray, sampling: Sampling) -> float:
    """Luminance Y of an N-sample light in that sampling: ``s @ xyz_weights[:, 1]``."""
    return float(np.asarray(sampled_light) @ sampling.xyz_weights[:, 1])


def normalise_light(spectrum: Spectrum | np.ndarray, intensity: float, sampling: Sampling, *,
                    label: str = "", where: str = "") -> np.ndarray:
    """Sample a light and scale it so that its luminance in ``sampling`` is ``intensity``.

    Returns ``(N,)`` float64 sample values. A white diffuser (reflectance 1) lit head-on by the
    result has ``Y = intensity`` exactly, in every placement and at every N.

    Raises :class:`SpectrumError` for a negative or non-finite intensity, and for a light whose
    sampled luminance is zero (e.g. a narrow line between midpoint samples).
    """
    prefix = f"{where}: " if where else ""
    name = label or (spectrum.label if isinstance(spectrum, Spectrum) else "light")
    try:
        intensity = float(intensity)
    except (TypeError, ValueError):
        raise SpectrumError(f"{prefix}intensity of light {name!r} must be a number, "
                            f"got {intensity!r}") from None
    if not math.isfinite(intensity) or intensity < 0:
        raise SpectrumError(f"{prefix}intensity of light {name!r} must be a finite number >= 0, "
                            f"got {intensity!r}")
    sampled = sampling.sample_light(spectrum)
    y = sampled_luminance(sampled, sampling)
    if (not y > LUMINANCE_FLOOR and isinstance(spectrum, Spectrum) and np.any(spectrum.full > 0)
            and not np.any(spectrum.on(sampling.wavelength_range) > 0)):
        raise SpectrumError(
            f"{prefix}light {name!r} has zero luminance: it has no power within "
            f"{sampling.wavelength_range}, the render's wavelengths (its spectrum lies outside "
            "them); widen render.wavelengths")
    if not y > LUMINANCE_FLOOR:
        raise SpectrumError(
            f"{prefix}light {name!r} has zero luminance in the {sampling.placement} sampling "
            f"with N={sampling.n}: no sample sees its spectrum (a narrow line between sample "
            "wavelengths?). Use the 'box' placement, which never misses a line, or more samples.")
    return sampled * (intensity / y)


def spectral_to_xyz(radiance: np.ndarray, sampling: Sampling) -> np.ndarray:
    """``(..., N)`` per-sample radiance → ``(..., 3)`` CIE XYZ (0–1 scale)."""
    return sampling.to_xyz(radiance)


def xyz_to_linear_srgb(xyz: np.ndarray) -> np.ndarray:
    """CIE XYZ (0–1) → scene-linear sRGB, no chromatic adaptation; out-of-gamut values kept.

    This is ``colour.XYZ_to_RGB(xyz, 'sRGB', illuminant=None)``: colour-science's sRGB matrix
    applied directly, which keeps float32 images in float32 and avoids colour-science's
    per-call overhead on multi-megapixel frames. Shape ``(..., 3)`` in and out.
    """
    xyz = np.asarray(xyz)
    dtype = xyz.dtype if xyz.dtype in (np.float32, np.float64) else np.float64
    return xyz.astype(dtype, copy=False) @ XYZ_TO_SRGB_MATRIX.T.astype(dtype)


def linear_srgb_to_xyz(rgb: np.ndarray) -> np.ndarray:
    """Scene-linear sRGB → CIE XYZ (0–1), no chromatic adaptation: the exact inverse of
    :func:`xyz_to_linear_srgb` (colour-science's ``RGB_to_XYZ`` differs by up to ~4e-5)."""
    rgb = np.asarray(rgb)
    dtype = rgb.dtype if rgb.dtype in (np.float32, np.float64) else np.float64
    return rgb.astype(dtype, copy=False) @ SRGB_TO_XYZ_MATRIX.T.astype(dtype)


def srgb_white_xyz() -> np.ndarray:
    """XYZ of the sRGB white (D65 chromaticity, Y = 1): ``colour.xy_to_XYZ`` of its xy."""
    return cached("sRGB white XYZ", (), lambda: colour.xy_to_XYZ(SRGB_WHITEPOINT)).copy()


def chromatic_adaptation_names() -> list[str]:
    """Names accepted by :func:`white_balance` (colour-science's CAT matrices)."""
    return list(cached("CAT names", (), lambda: list(colour.CHROMATIC_ADAPTATION_TRANSFORMS)))


def white_balance(xyz: np.ndarray, source_white: Any, *, transform: str = "CAT02",
                  target_white: Any = None) -> np.ndarray:
    """Adapt XYZ seen under ``source_white`` to ``target_white`` (default: the sRGB D65 white).

    A von Kries-type adaptation in the cone space of the named colour-science transform
    (``"CAT02"``, ``"Bradford"``, ``"CAT16"``, ``"Von Kries"``, ...), through
    ``colour.adaptation.matrix_chromatic_adaptation_VonKries``. Whites are XYZ triples; only
    their chromaticity matters (both are scaled to Y = 1), so luminance is preserved.
    """
    names = {n.lower(): n for n in chromatic_adaptation_names()}
    name = names.get(str(transform).lower())
    if name is None:
        raise SpectrumError(f"unknown chromatic adaptation transform {transform!r}; known: "
                            + ", ".join(chromatic_adaptation_names()))
    src = np.asarray(source_white, dtype=np.float64)
    dst = srgb_white_xyz() if target_white is None else np.asarray(target_white, dtype=np.float64)
    if src.shape != (3,) or dst.shape != (3,) or not (src[1] > 0 and dst[1] > 0):
        raise SpectrumError("white points must be XYZ triples with Y > 0")
    m = colour.adaptation.matrix_chromatic_adaptation_VonKries(src / src[1], dst / dst[1], transform=name)
    return np.asarray(xyz, dtype=np.float64) @ np.asarray(m).T


def luminance_rgb(xyz: np.ndarray) -> np.ndarray:
    """Achromatic (luminance-only) output: linear RGB ``(Y, Y, Y)`` of ``(..., 3)`` XYZ."""
    xyz = np.asarray(xyz)
    return np.repeat(xyz[..., 1:2], 3, axis=-1)
