"""Output RGB colourspaces: look-up, XYZ → RGB matrices, chromaticities and PNG signalling.

The engine's XYZ is relative to D65 (the white of today's sRGB output: a perfect white
diffuser under D65 has D65's chromaticity). An output in another colourspace is
``colour.XYZ_to_RGB(xyz, space, illuminant=D65, chromatic_adaptation_transform=cat)``: when the
space's white differs from D65 (ACES ≈ D60, ProPhoto D50, DCI-P3 ≈ 6300 K) the XYZ is first
adapted from D65 to the space's white with ``cat`` (colour-science's default, CAT02, unless
another is named). That function is linear, so its 3×3 matrix is obtained by applying it to
the unit vectors, once (:func:`xyz_to_rgb_matrix`), and images are multiplied by it.

White balance (``[render] white_balance``) instead adapts the scene's own white directly to
the space's white and applies the space's matrix without a further adaptation
(:func:`balanced_matrix`). No transfer function is applied here: outputs are scene-linear in the
space's primaries (a PNG's display mapping encodes them, see :func:`png_cicp`).

docs/colour.md ("Output colourspaces") is the user's view; docs/design.md the conventions.
"""

from __future__ import annotations

import difflib
from functools import lru_cache

from ._colour import colour
import numpy as np

from .errors import SpectrumError
from .srgb import SRGB_WHITEPOINT, XYZ_TO_SRGB_MATRIX
from .table_cache import cached

DEFAULT_COLOURSPACE = "sRGB"
"""The output colourspace unless another is asked for (the engine's linear sRGB, bitwise)."""

DEFAULT_CAT = "CAT02"
"""colour-science's default chromatic adaptation transform of ``XYZ_to_RGB``."""

SCENE_WHITE_XY = SRGB_WHITEPOINT
"""xy of the white the engine's XYZ is relative to: D65 (CIE 1931 2°), as for sRGB output."""


def colourspace_names() -> list[str]:
    """The canonical names of colour-science's RGB colourspaces (``colour.RGB_COLOURSPACES``,
    without its lower-case aliases such as ``"aces"`` or ``"lin_ap1_scene"``, which are
    accepted too)."""
    return sorted({cs.name for cs in colour.RGB_COLOURSPACES.values()}, key=str.lower)


@lru_cache(maxsize=None)
def _lookup() -> dict[str, str]:
    """Lower-case name or alias → canonical name (from the table cache when it holds it)."""
    return cached("colourspace names", (), _lookup_from_colour)


def _lookup_from_colour() -> dict[str, str]:
    table = {}
    for key, cs in colour.RGB_COLOURSPACES.items():
        table[key.lower()] = cs.name
        table[cs.name.lower()] = cs.name
    return table


def _close(word: str, choices: list[str], n: int = 5) -> str:
    lowered = {c.lower(): c for c in choices}
    close = difflib.get_close_matches(word.lower(), list(lowered), n=n, cutoff=0.4)
    if not close:
        # a name that contains the word ("p3" → "Display P3", "DCI-P3", ...)
        close = [low for low in lowered if word.lower() in low][:n]
    return (" (did you mean " + ", ".join(repr(lowered[c]) for c in close) + "?)") if close else ""


def resolve_colourspace(name: str) -> str:
    """The canonical colour-science name of the RGB colourspace ``name`` (any case, or an
    alias). :class:`SpectrumError` listing close matches for an unknown name."""
    if not isinstance(name, str):
        raise SpectrumError(f"colourspace must be the name of a colour-science RGB colourspace, "
                            f"got {type(name).__name__} {name!r}")
    found = _lookup().get(name.strip().lower())
    if found is None:
        raise SpectrumError(f"unknown RGB colourspace {name!r}{_close(name.strip(), colourspace_names())}; "
                            f"expected one of the {len(colourspace_names())} names of "
                            "colour.RGB_COLOURSPACES ('sRGB', 'ACEScg', 'ACES2065-1', "
                            "'ITU-R BT.2020', 'Display P3', 'ProPhoto RGB', ...)")
    return found


def cat_names() -> list[str]:
    """Chromatic adaptation transforms colour-science knows (``CHROMATIC_ADAPTATION_TRANSFORMS``)."""
    return list(cached("CAT names", (), lambda: list(colour.CHROMATIC_ADAPTATION_TRANSFORMS)))


def resolve_cat(name: str) -> str:
    """The canonical name of a colour-science CAT (any case); SpectrumError with close matches."""
    names = {n.lower(): n for n in cat_names()}
    found = names.get(name.strip().lower()) if isinstance(name, str) else None
    if found is None:
        hint = _close(name.strip(), cat_names()) if isinstance(name, str) else ""
        raise SpectrumError(f"unknown chromatic adaptation transform {name!r}{hint}; known: "
                            + ", ".join(cat_names()))
    return found


def colourspace(name: str) -> colour.RGB_Colourspace:
    """colour-science's :class:`colour.RGB_Colourspace` called ``name``."""
    return colour.RGB_COLOURSPACES[resolve_colourspace(name)]


def chromaticities(name: str) -> tuple[float, ...]:
    """(xr, yr, xg, yg, xb, yb, xw, yw): the space's primaries and white, as an EXR's
    ``chromaticities`` attribute holds them."""
    space = _space(name)
    return tuple(float(v) for v in np.concatenate([np.ravel(space["primaries"]),
                                                   np.ravel(space["whitepoint"])]))


def white_xyz(name: str) -> np.ndarray:
    """XYZ (Y = 1) of the space's white (``colour.xy_to_XYZ`` of its xy)."""
    return _space(name)["white_xyz"].copy()


def adapts(name: str) -> bool:
    """True when the space's white differs from D65 (the scene's XYZ is adapted to it)."""
    return not np.allclose(_space(name)["whitepoint"], SCENE_WHITE_XY, rtol=0, atol=1e-6)


def _space(name: str) -> dict[str, np.ndarray]:
    """Primaries (3, 2), white xy (2,) and white XYZ (3,) of the colourspace ``name``, from
    colour-science through the table cache."""
    name = resolve_colourspace(name)

    def compute():
        cs = colour.RGB_COLOURSPACES[name]
        return {"primaries": np.asarray(cs.primaries, dtype=np.float64),
                "whitepoint": np.asarray(cs.whitepoint, dtype=np.float64),
                "white_xyz": np.asarray(colour.xy_to_XYZ(cs.whitepoint), dtype=np.float64)}

    return cached("colourspace", name, compute)


@lru_cache(maxsize=256)
def _matrix(name: str, cat: str | None) -> np.ndarray:
    m = cached("colourspace matrix", (name, cat), lambda: _matrix_from_colour(name, cat))
    m.setflags(write=False)
    return m


def _matrix_from_colour(name: str, cat: str | None) -> np.ndarray:
    cs = colour.RGB_COLOURSPACES[name]
    if cat is None:
        m = np.asarray(colour.XYZ_to_RGB(np.eye(3), cs, illuminant=None), dtype=np.float64).T
    else:
        m = np.asarray(colour.XYZ_to_RGB(np.eye(3), cs, illuminant=SCENE_WHITE_XY,
                                         chromatic_adaptation_transform=cat), dtype=np.float64).T
    return np.ascontiguousarray(m)


def xyz_to_rgb_matrix(name: str, cat: str | None = DEFAULT_CAT) -> np.ndarray:
    """(3, 3) M with ``rgb = M @ xyz`` equal to ``colour.XYZ_to_RGB(xyz, name,
    illuminant=D65, chromatic_adaptation_transform=cat)`` (``cat=None``: no adaptation,
    ``illuminant=None``). For sRGB the engine's own matrix (:mod:`spectra.srgb`) is used
    elsewhere; this is colour-science's, equal to it to ~1e-15."""
    return _matrix(resolve_colourspace(name), None if cat is None else resolve_cat(cat))


def balanced_matrix(name: str, source_white: np.ndarray, transform: str) -> np.ndarray:
    """(3, 3): adapt XYZ seen under ``source_white`` (XYZ, any Y) to the space's white with
    ``transform`` (von Kries-type, :func:`spectra.white_balance`), then the space's XYZ → RGB
    matrix without a further adaptation: the white balance of an output in this space."""
    from .colorimetry import white_balance

    target = white_xyz(name)
    adapt = white_balance(np.eye(3), source_white, transform=resolve_cat(transform),
                          target_white=target).T
    return xyz_to_rgb_matrix(name, None) @ adapt


def xyz_to_rgb(xyz: np.ndarray, name: str, cat: str | None = DEFAULT_CAT) -> np.ndarray:
    """``(..., 3)`` XYZ (relative to D65) → linear RGB in the space, float64 (see
    :func:`xyz_to_rgb_matrix`)."""
    return np.asarray(xyz, dtype=np.float64) @ xyz_to_rgb_matrix(name, cat).T


def rgb_to_xyz(rgb: np.ndarray, name: str, cat: str | None = DEFAULT_CAT) -> np.ndarray:
    """The exact inverse of :func:`xyz_to_rgb` (linear RGB in the space → XYZ relative to D65)."""
    return np.asarray(rgb, dtype=np.float64) @ np.linalg.inv(xyz_to_rgb_matrix(name, cat)).T


def is_srgb(name: str) -> bool:
    """True for colour-science's sRGB colourspace (the engine's own linear sRGB is used)."""
    return resolve_colourspace(name) == DEFAULT_COLOURSPACE


# ------------------------------------------------------------------------------ PNG signalling
#
# PNG (3rd edition) signals a colour space with the cICP chunk: the ITU-T H.273 code points of
# the colour primaries and the transfer characteristics (matrix 0: RGB; full range). A space
# gets a code when its primaries and white match H.273's to 5e-4.

_H273_PRIMARIES = {
    1: ((0.640, 0.330), (0.300, 0.600), (0.150, 0.060), (0.3127, 0.3290)),   # BT.709 / sRGB
    5: ((0.640, 0.330), (0.290, 0.600), (0.150, 0.060), (0.3127, 0.3290)),   # BT.601 625
    6: ((0.630, 0.340), (0.310, 0.595), (0.155, 0.070), (0.3127, 0.3290)),   # SMPTE 170M / 240M
    9: ((0.708, 0.292), (0.170, 0.797), (0.131, 0.046), (0.3127, 0.3290)),   # BT.2020 / 2100
    11: ((0.680, 0.320), (0.265, 0.690), (0.150, 0.060), (0.314, 0.351)),    # SMPTE RP 431-2 (DCI-P3)
    12: ((0.680, 0.320), (0.265, 0.690), (0.150, 0.060), (0.3127, 0.3290)),  # SMPTE EG 432-1 (Display P3)
    22: ((0.630, 0.340), (0.295, 0.605), (0.155, 0.077), (0.3127, 0.3290)),  # EBU Tech. 3213-E
}
_H273_TRANSFER = {"srgb": 13, "linear": 8}
"""H.273 transfer characteristics of the display mappings that have one: the sRGB curve
(IEC 61966-2-1) and linear. ``gamma`` and ``log`` have no code (gamma 2.2 is only assumed by
code 4), so a wide-gamut PNG needs one of these two."""


def primaries_code(name: str) -> int | None:
    """The H.273 colour-primaries code of the space, or None when it has none."""
    c = np.asarray(chromaticities(name)).reshape(4, 2)
    for code, table in _H273_PRIMARIES.items():
        if np.allclose(c, np.asarray(table), rtol=0, atol=5e-4):
            return code
    return None


def png_cicp(name: str, display: str) -> bytes:
    """The 4 bytes of a PNG cICP chunk for an image in colourspace ``name`` encoded with the
    display mapping ``display``: (primaries, transfer, 0 = RGB, 1 = full range).

    SpectrumError, saying what works, when the space's primaries or the mapping have no H.273
    code (a viewer could not be told how to show the PNG)."""
    space = resolve_colourspace(name)
    primaries = primaries_code(space)
    if primaries is None:
        with_code = [n for n in ("sRGB", "Display P3", "DCI-P3", "ITU-R BT.2020")]
        raise SpectrumError(
            f"a PNG in {space!r} cannot say its colours: PNG signals a colourspace with a cICP "
            f"chunk (ITU-T H.273 primaries), and {space!r} has no H.273 primaries (no ICC "
            "profile is written either); write an EXR, which carries the chromaticities, or a "
            "PNG in " + ", ".join(with_code))
    transfer = _H273_TRANSFER.get(display)
    if transfer is None:
        raise SpectrumError(
            f"a PNG in {space!r} with display mapping {display!r} cannot say its colours: the "
            "cICP chunk names the transfer function and H.273 has none for it; use --display "
            "srgb or linear")
    return bytes([primaries, transfer, 0, 1])


def png_chrm(name: str) -> bytes:
    """The 32 bytes of a PNG cHRM chunk (white, red, green, blue x and y × 100000), for
    viewers that do not read cICP."""
    c = np.asarray(chromaticities(name)).reshape(4, 2)
    order = [c[3], c[0], c[1], c[2]]
    return b"".join(int(round(v * 100000)).to_bytes(4, "big") for xy in order for v in xy)


__all__ = ["DEFAULT_CAT", "DEFAULT_COLOURSPACE", "SCENE_WHITE_XY", "adapts", "balanced_matrix",
           "cat_names", "chromaticities", "colourspace", "colourspace_names", "is_srgb",
           "png_chrm", "png_cicp", "primaries_code", "resolve_cat", "resolve_colourspace",
           "rgb_to_xyz", "white_xyz", "xyz_to_rgb", "xyz_to_rgb_matrix", "XYZ_TO_SRGB_MATRIX"]
