"""Scene-linear HDR EXR output: RGB, XYZ and spectral layouts (OpenEXR 3.x Python bindings).

The engine imports this module lazily, only when an EXR is written, because it imports
OpenEXR at the top.

Layouts (see docs "EXR outputs" in DESIGN.md):

- RGB: channels R, G, B, linear sRGB (scene-referred), `chromaticities` = Rec.709 primaries
  and D65 white, taken from colour-science's sRGB colourspace.
- XYZ: channels X, Y, Z, CIE XYZ, `chromaticities` of the XYZ primaries
  R = (1, 0), G = (0, 1), B = (0, 0), white = (1/3, 1/3) (the OpenEXR convention for XYZ
  files, as in the openexr-images file Chromaticities/XYZ.exr).
- Spectral: A. Fichet, R. Pacanowski, A. Wilkie, "An OpenEXR Layout for Spectral Images",
  JCGT 10(3), 2021, https://jcgt.org/published/0010/03/01/ (reference implementation
  https://github.com/afichet/spectral-exr). See `write_spectral_exr`.

Common to all writers:

- Pixels are float32 (EXR FLOAT) or, with half=True, float16 (EXR HALF); any float dtype is
  accepted. Negative and > 1 values are kept (HDR, out of gamut).
- NaN or Inf in the input raise ValueError (the engine guarantees finite values; this is a
  safety net).
- Values beyond the largest finite value of the stored type (65504 for half, about 3.4e38 for
  float32) are clamped to it, with their sign, instead of becoming Inf. Every writer returns
  the number of clamped values (0 when nothing was clamped).
- ZIP compression (lossless, one scanline block of 16 lines), scanline image, row 0 = top
  (INCREASING_Y line order, as in the EXR pixel space where y grows downwards).
- Extra `attributes` (name -> str | int | float) are added to the header. The bindings store
  a Python float as a 32-bit float attribute and an int as a 32-bit int, so floats must lie
  within float32 range and ints within int32 (ValueError otherwise, rather than the silent
  Inf / wrap-around the bindings would produce). Names the layout sets itself are refused.
- The file is written through engine.output.atomic.atomic_write (temp file in the same folder, then
  rename), so a failed write leaves any previous file intact.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping

import colour
import numpy as np
import OpenEXR

from engine.output.atomic import atomic_write

__all__ = [
    "REC709_D65_CHROMATICITIES",
    "XYZ_CHROMATICITIES",
    "SPECTRAL_LAYOUT_VERSION",
    "read_exr",
    "spectral_channel_name",
    "write_rgb_exr",
    "write_spectral_exr",
    "write_xyz_exr",
]

_SRGB = colour.RGB_COLOURSPACES["sRGB"]

#: (xr, yr, xg, yg, xb, yb, xw, yw): Rec.709 primaries and D65 white of colour-science's sRGB.
REC709_D65_CHROMATICITIES: tuple[float, ...] = tuple(
    float(v) for v in np.concatenate([np.ravel(_SRGB.primaries), np.ravel(_SRGB.whitepoint)])
)

#: (xr, yr, xg, yg, xb, yb, xw, yw) for channels that hold CIE X, Y, Z (equal-energy white).
XYZ_CHROMATICITIES: tuple[float, ...] = (1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1 / 3, 1 / 3)

#: Value of the `spectralLayoutVersion` attribute (Fichet et al. 2021).
SPECTRAL_LAYOUT_VERSION = "1.0"

_HALF_MAX = float(np.finfo(np.float16).max)  # 65504.0
_FLOAT_MAX = float(np.finfo(np.float32).max)
_INT32 = (-(2**31), 2**31 - 1)

# Attributes every file gets from the bindings or from this module; user attributes may not
# replace them (that would break the layout or the file).
_RESERVED = frozenset(
    {
        "channels", "compression", "dataWindow", "displayWindow", "lineOrder",
        "pixelAspectRatio", "screenWindowCenter", "screenWindowWidth", "type", "tiles",
        "chromaticities", "spectralLayoutVersion", "emissiveUnits",
    }
)


def _to_channels(name: str, array, depth: int, half: bool) -> tuple[list[np.ndarray], int]:
    """Validate an (H, W, depth) float array; return its planes in the stored dtype and the
    number of clamped values."""
    a = np.asarray(array)
    if not np.issubdtype(a.dtype, np.floating):
        raise ValueError(f"{name} must be a float array, got dtype {a.dtype}")
    if a.ndim != 3 or (depth and a.shape[2] != depth):
        want = f"(H, W, {depth})" if depth else "(H, W, N)"
        raise ValueError(f"{name} must have shape {want}, got {a.shape}")
    if a.shape[0] == 0 or a.shape[1] == 0 or a.shape[2] == 0:
        raise ValueError(f"{name} must not be empty, got shape {a.shape}")
    bad = a.size - int(np.count_nonzero(np.isfinite(a)))
    if bad:
        raise ValueError(f"{name} has {bad} NaN or infinite values; EXR outputs must be finite")
    dtype, limit = (np.float16, _HALF_MAX) if half else (np.float32, _FLOAT_MAX)
    over = np.abs(a) > limit
    clamped = int(np.count_nonzero(over))
    if clamped:
        a = np.clip(a, -limit, limit)
    # One C-contiguous plane per channel: the bindings ignore strides (a strided view is
    # written as garbage), so every plane is copied.
    planes = [np.ascontiguousarray(a[:, :, i], dtype=dtype) for i in range(a.shape[2])]
    return planes, clamped


def _check_attributes(attributes: Mapping | None) -> dict:
    out = {}
    for key, value in (attributes or {}).items():
        if not isinstance(key, str) or not key:
            raise ValueError(f"EXR attribute name {key!r} must be a non-empty string")
        if key in _RESERVED:
            raise ValueError(f"EXR attribute {key!r} is set by the writer and cannot be given")
        if isinstance(value, (bool, np.bool_)):
            raise ValueError(f"EXR attribute {key!r}: booleans are not supported, use 0/1 or a string")
        if isinstance(value, str):
            out[key] = value
        elif isinstance(value, (int, np.integer)):
            if not _INT32[0] <= int(value) <= _INT32[1]:
                raise ValueError(f"EXR attribute {key!r} = {value} does not fit a 32-bit int")
            out[key] = int(value)
        elif isinstance(value, (float, np.floating)):
            if not (math.isfinite(value) and abs(value) <= _FLOAT_MAX):
                raise ValueError(f"EXR attribute {key!r} = {value} is not a finite 32-bit float")
            out[key] = float(value)
        else:
            raise ValueError(
                f"EXR attribute {key!r} must be str, int or float, got {type(value).__name__}"
            )
    return out


def _write(path, channels: dict[str, np.ndarray], chromaticities, extra: dict, attributes) -> None:
    # A fresh dict per file: OpenEXR.File adds dataWindow etc. to the dict it is given.
    header = {
        "compression": OpenEXR.ZIP_COMPRESSION,
        "type": OpenEXR.scanlineimage,
        "lineOrder": OpenEXR.INCREASING_Y,
        "chromaticities": tuple(float(c) for c in chromaticities),
        **extra,
        **_check_attributes(attributes),
    }
    atomic_write(path, lambda tmp: OpenEXR.File(header, channels).write(tmp))


def write_rgb_exr(path, rgb, *, half: bool = False, attributes=None) -> int:
    """Write scene-linear sRGB as an EXR with channels R, G, B.

    path       : str or os.PathLike.
    rgb        : (H, W, 3) float, linear sRGB (Rec.709 primaries, D65 white), row 0 = top;
                 any scale (relative luminance Y = 1 for the reference white).
    half       : store float16 (HALF) instead of float32 (FLOAT); |values| > 65504 are
                 clamped to ±65504.
    attributes : extra header attributes, name -> str | int | float.

    Header `chromaticities` = REC709_D65_CHROMATICITIES. Returns the number of clamped values.
    """
    planes, clamped = _to_channels("rgb", rgb, 3, half)
    channels = dict(zip("RGB", planes))
    _write(path, channels, REC709_D65_CHROMATICITIES, {}, attributes)
    return clamped


def write_xyz_exr(path, xyz, *, half: bool = False, attributes=None) -> int:
    """Write CIE XYZ as an EXR with channels X, Y, Z.

    path       : str or os.PathLike.
    xyz        : (H, W, 3) float, CIE 1931 XYZ on the 0-1 scale (Y = 1 for the reference
                 white), row 0 = top.
    half       : store float16 (HALF) instead of float32 (FLOAT); |values| > 65504 are
                 clamped to ±65504.
    attributes : extra header attributes, name -> str | int | float.

    Header `chromaticities` = XYZ_CHROMATICITIES (R=(1,0), G=(0,1), B=(0,0), W=(1/3,1/3)), so
    readers that interpret chromaticities recover XYZ. Returns the number of clamped values.
    """
    planes, clamped = _to_channels("xyz", xyz, 3, half)
    channels = dict(zip("XYZ", planes))
    _write(path, channels, XYZ_CHROMATICITIES, {}, attributes)
    return clamped


def spectral_channel_name(wavelength_nm: float) -> str:
    """Channel name of an emissive, unpolarised sample in the Fichet et al. (2021) layout.

    "S0" is the first Stokes component (total radiance), "." separates the layer from the
    channel, the wavelength is written with 6 decimals and a comma as decimal separator (a dot
    would start a new EXR layer), followed by the unit "nm": 555.0 -> "S0.555,000000nm".
    The 6 decimals match the reference implementation (C++ std::to_string).
    """
    wl = float(wavelength_nm)
    if not (math.isfinite(wl) and wl > 0):
        raise ValueError(f"wavelength must be a positive finite number of nm, got {wavelength_nm!r}")
    return "S0." + f"{wl:.6f}".replace(".", ",") + "nm"


def write_spectral_exr(
    path,
    spectrum,
    wavelengths,
    rgb_preview,
    *,
    half: bool = False,
    emissive_units: str = "W.m^-2.sr^-1",
    attributes=None,
) -> int:
    """Write a spectral image in the OpenEXR layout of Fichet, Pacanowski & Wilkie (2021).

    path           : str or os.PathLike.
    spectrum       : (H, W, N) float, per-pixel emitted spectrum (spectral radiance in
                     `emissive_units`, or the engine's relative scale), row 0 = top.
    wavelengths    : (N,) nm, strictly increasing, the sample (bin-centre) wavelength of each
                     channel; no two may give the same 6-decimal name.
    rgb_preview    : (H, W, 3) float, linear sRGB of the same image, stored as R, G, B.
    half           : store every channel as float16 (HALF); |values| > 65504 are clamped
                     to ±65504.
    emissive_units : value of the `emissiveUnits` attribute.
    attributes     : extra header attributes, name -> str | int | float.

    What the layout (JCGT 10(3), 2021; https://github.com/afichet/spectral-exr) prescribes and
    what this writer uses of it:

    - One channel per wavelength, named `S<k>.<value><prefix><unit>`: k = 0..3 is the Stokes
      component (only S0 here: unpolarised), the value uses a comma as decimal separator and
      may carry an exponent, the unit is m or Hz with an optional SI prefix; the reference
      implementation's regex is ``^((S([0-3]))|T)\\.(\\d*,?\\d*([Ee][+-]?\\d+)?)
      (Y|Z|E|P|T|G|M|k|h|da|d|c|m|u|n|p)?(m|Hz)$``. Written here as `S0.555,000000nm`
      (see `spectral_channel_name`). Reflective images use `T.<wl>nm` instead (not written).
    - `spectralLayoutVersion` (string) = "1.0".
    - `emissiveUnits` (string) for emissive images; "W.m^-2.sr^-1" (spectral radiance) is the
      value the paper defines and the one colour-science and pbrt-v4 write.
    - `polarisationHandedness` ("left" | "right") only for polarised images (S1-S3): not
      written, this image is unpolarised.
    - Optional `lensTransmission`, `cameraResponse`, per-channel sensitivity (attribute named
      like the channel) as "<wl>nm:<value>;..." strings, and `EV`: not written.
    - R, G, B channels are recommended for viewers that do not know the layout; they get the
      Rec.709/D65 `chromaticities`.

    Returns the number of clamped values over all channels.
    """
    wl = np.asarray(wavelengths, dtype=np.float64)
    if wl.ndim != 1 or wl.size == 0:
        raise ValueError(f"wavelengths must be a non-empty (N,) array, got shape {wl.shape}")
    if not np.all(np.isfinite(wl)):
        raise ValueError("wavelengths must be finite")
    if wl.size > 1 and not np.all(np.diff(wl) > 0):
        raise ValueError(f"wavelengths must be strictly increasing, got {wl.tolist()}")
    if not isinstance(emissive_units, str) or not emissive_units:
        raise ValueError(f"emissive_units must be a non-empty string, got {emissive_units!r}")
    spectral, clamped_s = _to_channels("spectrum", spectrum, 0, half)
    if len(spectral) != wl.size:
        raise ValueError(
            f"spectrum has {len(spectral)} samples on its last axis but {wl.size} wavelengths"
        )
    preview, clamped_p = _to_channels("rgb_preview", rgb_preview, 3, half)
    if preview[0].shape != spectral[0].shape:
        raise ValueError(
            f"rgb_preview is {preview[0].shape} pixels but spectrum is {spectral[0].shape}"
        )
    names = [spectral_channel_name(w) for w in wl]
    if len(set(names)) != len(names):
        raise ValueError("wavelengths closer than 1e-6 nm give the same channel name")
    channels = dict(zip("RGB", preview))
    channels.update(zip(names, spectral))
    extra = {"spectralLayoutVersion": SPECTRAL_LAYOUT_VERSION, "emissiveUnits": emissive_units}
    _write(path, channels, REC709_D65_CHROMATICITIES, extra, attributes)
    return clamped_s + clamped_p


def read_exr(path) -> tuple[dict[str, np.ndarray], dict]:
    """Read an EXR (first part) for tests and users.

    Returns (channels, header): channels maps each channel name to its own (H, W) array in the
    stored dtype (float16 for HALF, float32 for FLOAT, uint32 for UINT), row 0 = top; header is
    the bindings' header dict (e.g. header["chromaticities"] is a tuple of 8 floats stored as
    float32, header["compression"] an OpenEXR.Compression).
    Channels are read separately, never merged into "RGB", so mixed pixel types are fine.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no such EXR file: '{path}'")
    with OpenEXR.File(path, separate_channels=True) as f:
        header = dict(f.header())
        channels = {name: np.array(ch.pixels) for name, ch in f.channels().items()}
    return channels, header
