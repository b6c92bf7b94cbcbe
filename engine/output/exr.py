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
  float32) are clamped to it, with their sign, instead of becoming Inf.
- Values below the stored type's normal range are counted: non-zero values that become 0
  (underflow: |v| <= 2**-25 for half) and values stored as subnormals (2**-25 < |v| <
  2**-14 for half, i.e. below 6.1e-5, with fewer than 11 significant bits: relative errors up
  to 100 %). Spectral radiances of ordinary scenes (1e-8 to 1e-4 W.m^-2.sr^-1.nm^-1) lie
  there, so a half spectral layout multiplies its spectral channels by a power of two (see
  `write_spectral_exr`, header attribute `spectralScale`) whenever that loses fewer values.
  RGB and XYZ channels (and the spectral layout's R, G, B previews) are never scaled; their
  losses are counted.
- Every writer returns a `WriteStats`: an int equal to the number of clamped values (what
  the writers have always returned), which also carries the underflow and subnormal counts,
  the scale applied and a list of notes for the user (empty when nothing was lost).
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
import re
from collections.abc import Mapping

import numpy as np
import OpenEXR

from engine.output.atomic import atomic_write
from spectra.colourspaces import chromaticities

__all__ = [
    "REC709_D65_CHROMATICITIES",
    "XYZ_CHROMATICITIES",
    "SPECTRAL_LAYOUT_VERSION",
    "SPECTRAL_SCALE_ATTRIBUTE",
    "WriteStats",
    "read_exr",
    "read_spectral_exr",
    "spectral_channel_name",
    "write_rgb_exr",
    "write_spectral_exr",
    "write_xyz_exr",
]

#: (xr, yr, xg, yg, xb, yb, xw, yw): Rec.709 primaries and D65 white of colour-science's sRGB
#: (through the table cache: writing an EXR does not import colour-science).
REC709_D65_CHROMATICITIES: tuple[float, ...] = chromaticities("sRGB")

#: (xr, yr, xg, yg, xb, yb, xw, yw) for channels that hold CIE X, Y, Z (equal-energy white).
XYZ_CHROMATICITIES: tuple[float, ...] = (1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1 / 3, 1 / 3)

#: Value of the `spectralLayoutVersion` attribute (Fichet et al. 2021).
SPECTRAL_LAYOUT_VERSION = "1.0"

#: Header attribute (float) of the spectral layout: the factor the spectral channels were
#: multiplied by before storing, an exact power of two; divide by it to get `emissiveUnits`.
#: Fichet et al. define no scale attribute (their `EV` is an exposure compensation of the RGB
#: image a viewer derives from the spectral channels, not a statement about the stored
#: values), so this one is the engine's own; it is 1.0 when nothing was scaled.
SPECTRAL_SCALE_ATTRIBUTE = "spectralScale"

_HALF_MAX = float(np.finfo(np.float16).max)  # 65504.0
_FLOAT_MAX = float(np.finfo(np.float32).max)
_INT32 = (-(2**31), 2**31 - 1)
# Half-float rounding limits (round to nearest even): |v| <= 2**-25 becomes 0; below
# 2**-14 - 2**-25 the result is subnormal; 2**-14 (6.1e-5) is the smallest normal half.
_HALF_UNDERFLOW = 2.0**-25
_HALF_SUBNORMAL = 2.0**-14 - 2.0**-25
# Where scaling puts the largest |value| of the spectral channels: within (2**14, 2**15], a
# factor 2 to 4 below 65504, so that a reader summing or brightening a little stays finite.
_HALF_SCALED_TOP = 2.0**15
# Rows per block when converting: about 4 MB of input, so that temporaries stay in cache.
_BLOCK_BYTES = 1 << 22

# Attributes every file gets from the bindings or from this module; user attributes may not
# replace them (that would break the layout or the file).
_RESERVED = frozenset(
    {
        "channels", "compression", "dataWindow", "displayWindow", "lineOrder",
        "pixelAspectRatio", "screenWindowCenter", "screenWindowWidth", "type", "tiles",
        "chromaticities", "spectralLayoutVersion", "emissiveUnits", SPECTRAL_SCALE_ATTRIBUTE,
    }
)


class WriteStats(int):
    """What an EXR writer stored. An ``int`` equal to ``clamped`` (so ``n == 0`` still tests
    "nothing clamped"), with these read-only attributes:

    clamped   : values beyond the stored type's range, clamped to ±max (65504 for half).
    underflow : non-zero values stored as 0 (below half's smallest subnormal, 6e-8).
    subnormal : values stored as subnormals (for half: below 6.1e-5), which keep fewer than
                11 significant bits.
    values    : number of values written (pixels × channels).
    scale     : the power of two the spectral channels were multiplied by (1.0: none).
    notes     : tuple of sentences for the user, one per group of channels that lost values
                (and one saying how the spectral channels were scaled); empty when nothing
                was lost.
    """

    clamped: int
    underflow: int
    subnormal: int
    values: int
    scale: float
    notes: tuple[str, ...]

    def __new__(cls, clamped: int = 0, underflow: int = 0, subnormal: int = 0, values: int = 0,
                scale: float = 1.0, notes=()):
        self = super().__new__(cls, int(clamped))
        for key, value in (("clamped", int(clamped)), ("underflow", int(underflow)),
                           ("subnormal", int(subnormal)), ("values", int(values)),
                           ("scale", float(scale)), ("notes", tuple(notes))):
            object.__setattr__(self, key, value)
        return self

    def __setattr__(self, key, value):
        raise AttributeError("WriteStats is read-only")

    def __repr__(self) -> str:
        return (f"WriteStats(clamped={self.clamped}, underflow={self.underflow}, "
                f"subnormal={self.subnormal}, values={self.values}, scale={self.scale:g})")

    @property
    def lost(self) -> int:
        """Values stored with less than the stored type's precision: clamped, underflowed to
        0 or subnormal."""
        return self.clamped + self.underflow + self.subnormal


def _add(*stats: WriteStats, scale: float = 1.0) -> WriteStats:
    return WriteStats(sum(s.clamped for s in stats), sum(s.underflow for s in stats),
                      sum(s.subnormal for s in stats), sum(s.values for s in stats), scale,
                      tuple(n for s in stats for n in s.notes))


def _validate(name: str, array, depth: int) -> np.ndarray:
    """An (H, W, depth) (or (H, W, N) for depth 0) finite float array, else ValueError."""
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
    return a


def _blocks(a: np.ndarray):
    """Row blocks ``a[r0:r1]`` of about _BLOCK_BYTES each, C-contiguous."""
    rows = max(1, _BLOCK_BYTES // max(1, a.shape[1] * a.shape[2] * a.itemsize))
    for r0 in range(0, a.shape[0], rows):
        yield r0, np.ascontiguousarray(a[r0:r0 + rows])


def _half_losses(a: np.ndarray, scales: tuple[float, ...]) -> list[int]:
    """For each power of two in ``scales``: how many values of ``a`` × scale would be clamped
    or stored as 0 or subnormal as half. Thresholds divided by a power of two are exact, so
    this compares ``a`` itself, one pass over it in row blocks."""
    # thresholds in at least float32 (in half, 6.1e-5 / 2**30 would be 0)
    wide = np.promote_types(a.dtype, np.float32)
    limits = [(wide.type(_HALF_MAX / s), wide.type(_HALF_SUBNORMAL / s)) for s in scales]
    lost = [0] * len(scales)
    for _, block in _blocks(a):
        mag = np.abs(block).astype(wide, copy=False)
        nonzero = int(np.count_nonzero(mag))
        for i, (over, normal) in enumerate(limits):
            # clamped + (non-zero and below the normal range)
            lost[i] += (int(np.count_nonzero(mag > over)) + nonzero
                        - int(np.count_nonzero(mag >= normal)))
    return lost


def choose_half_scale(array) -> float:
    """The power of two to multiply ``array`` by before storing it as half floats.

    1.0 when every non-zero value already lies in half's normal range (6.1e-5 to 65504) or
    when there is nothing to gain. Otherwise the power of two that puts the largest |value|
    in [2**14, 2**15), a factor 2 to 4 below 65504 (headroom for a reader that sums or
    brightens), so that every value down to 2**-28 (3.7e-9) of the largest one stays a normal
    half — provided that loses fewer values (clamped, 0 or subnormal) than storing the data as
    it is. Within 2**±126 (the factor is stored as a float32 attribute).
    """
    a = np.asarray(array)
    if a.size == 0:
        return 1.0
    top = max(abs(float(a.max())), abs(float(a.min())))
    if top == 0.0 or not math.isfinite(top):
        return 1.0
    # top = m * 2**e with 0.5 <= m < 1, so top * 2**(15 - e) lies in [2**14, 2**15)
    exponent = max(-126, min(126, 15 - math.frexp(top)[1]))
    if exponent == 0:
        return 1.0
    scale = math.ldexp(1.0, exponent)
    as_is, scaled = _half_losses(a, (1.0, scale))
    return scale if scaled < as_is else 1.0


# Integer view, |x| bit mask and the bits of the smallest normal number of each stored type:
# a value is 0 when its magnitude bits are 0 and subnormal when they are below the smallest
# normal's (IEEE 754), which counts without float16 arithmetic (slow in numpy).
_BITS = {np.dtype(np.float16): (np.uint16, 0x7FFF, 0x0400),
         np.dtype(np.float32): (np.uint32, 0x7FFFFFFF, 0x00800000)}


def _to_channels(name: str, array, depth: int, half: bool, *, scale: float = 1.0,
                 what: str | None = None) -> tuple[list[np.ndarray], WriteStats]:
    """Validate an (H, W, depth) float array; return its planes in the stored dtype, (H, W)
    C-contiguous each, and the WriteStats of the conversion.

    ``scale`` (a power of two) multiplies the values first (exact). ``what`` names the
    channels in the notes (default ``name``).
    """
    a = _validate(name, array, depth)
    dtype, limit = (np.float16, _HALF_MAX) if half else (np.float32, _FLOAT_MAX)
    # Counting the values that leave the normal range only costs something when the stored
    # type is narrower than the input's.
    narrowing = np.dtype(dtype).itemsize < a.itemsize
    tiny = float(np.finfo(dtype).tiny)
    uint, magnitude, smallest_normal = _BITS[np.dtype(dtype)]
    h, w, n = a.shape
    # One (N, H, W) block of output: plane i is out[i], C-contiguous (the bindings ignore
    # strides, a strided view would be written as garbage). Rows are converted in blocks of
    # whole pixels, read contiguously, so the input is traversed once.
    out = np.empty((n, h, w), dtype=dtype)
    clamped = underflow = subnormal = 0
    for r0, block in _blocks(a):
        if scale != 1.0:  # exact (a power of two), in at least float32: 2**30 is inf in half
            wide = np.promote_types(block.dtype, np.float32)
            block = block.astype(wide, copy=False) * wide.type(scale)
        over = np.abs(block) > limit
        k = int(np.count_nonzero(over))
        if k:
            clamped += k
            block = np.clip(block, -limit, limit)
        with np.errstate(under="ignore"):
            stored = block.astype(dtype)
        if narrowing:
            bits = stored.view(uint) & uint(magnitude)
            zeros = block.size - int(np.count_nonzero(bits))
            underflow += zeros - (block.size - int(np.count_nonzero(block)))
            subnormal += int(np.count_nonzero(bits < uint(smallest_normal))) - zeros
        out[:, r0:r0 + block.shape[0], :] = np.moveaxis(stored, 2, 0)
    notes = []
    label = what or name
    kind = "half" if half else "float32"
    if clamped:
        notes.append(f"{label}: {clamped} of {a.size} values beyond the {kind} range clamped to "
                     f"±{limit:g}")
    if underflow or subnormal:
        after = f" after scaling by 2^{round(math.log2(scale))}" if scale != 1.0 else ""
        notes.append(f"{label}: {underflow + subnormal} of {a.size} values below the {kind} "
                     f"normal range ({tiny:.3g}){after}: {underflow} stored as 0, {subnormal} as "
                     f"subnormals (reduced precision); write float32 (without --half) to keep them")
    stats = WriteStats(clamped, underflow, subnormal, a.size, scale, notes)
    return [out[i] for i in range(n)], stats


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
        **({} if chromaticities is None else
           {"chromaticities": tuple(float(c) for c in chromaticities)}),
        **extra,
        **_check_attributes(attributes),
    }
    atomic_write(path, lambda tmp: OpenEXR.File(header, channels).write(tmp))


def _layer_channels(layers, letters: str, half: bool, shape) -> tuple[dict[str, np.ndarray], WriteStats]:
    """Channels ``<layer>.<letter>`` of extra 3-channel layers (per-term outputs, AOVs):
    ``layers`` maps a layer name to an (H, W, 3) float array of the image's size."""
    channels: dict[str, np.ndarray] = {}
    stats = []
    for name, array in (layers or {}).items():
        if not name or name.startswith(".") or name.endswith("."):
            raise ValueError(f"layer name {name!r} must be non-empty and not start or end with '.'")
        planes, st = _to_channels(name, array, 3, half, what=f"layer {name} ({', '.join(letters)})")
        if planes[0].shape != tuple(shape):
            raise ValueError(f"layer {name!r} is {planes[0].shape} pixels but the image is {tuple(shape)}")
        channels.update({f"{name}.{c}": plane for c, plane in zip(letters, planes)})
        stats.append(st)
    return channels, _add(*stats) if stats else WriteStats()


def write_rgb_exr(path, rgb, *, half: bool = False, attributes=None,
                  chromaticities=REC709_D65_CHROMATICITIES, layers=None) -> WriteStats:
    """Write scene-linear sRGB as an EXR with channels R, G, B.

    path       : str or os.PathLike.
    rgb        : (H, W, 3) float, linear sRGB (Rec.709 primaries, D65 white), row 0 = top;
                 any scale (relative luminance Y = 1 for the reference white).
    half       : store float16 (HALF) instead of float32 (FLOAT); |values| > 65504 are
                 clamped to ±65504, values below 6.1e-5 lose precision (counted, not scaled).
    attributes : extra header attributes, name -> str | int | float.
    chromaticities : the 8 floats (primaries and white) of the RGB space, default
                 REC709_D65_CHROMATICITIES; None writes no `chromaticities` attribute (camera
                 RGB, which is no colorimetric space).
    layers     : optional extra layers, name -> (H, W, 3) float in the same RGB, stored as
                 channels `<name>.R`, `<name>.G`, `<name>.B` (per-term outputs).

    Returns a WriteStats (an int: the number of clamped values).
    """
    return _write_three(path, "rgb", rgb, "RGB", half, chromaticities, attributes, layers)


def write_xyz_exr(path, xyz, *, half: bool = False, attributes=None, layers=None) -> WriteStats:
    """Write CIE XYZ as an EXR with channels X, Y, Z.

    path       : str or os.PathLike.
    xyz        : (H, W, 3) float, CIE 1931 XYZ on the 0-1 scale (Y = 1 for the reference
                 white), row 0 = top.
    half       : store float16 (HALF) instead of float32 (FLOAT); |values| > 65504 are
                 clamped to ±65504, values below 6.1e-5 lose precision (counted, not scaled).
    attributes : extra header attributes, name -> str | int | float.
    layers     : optional extra layers, name -> (H, W, 3) XYZ, stored as `<name>.X`, ...

    Header `chromaticities` = XYZ_CHROMATICITIES (R=(1,0), G=(0,1), B=(0,0), W=(1/3,1/3)), so
    readers that interpret chromaticities recover XYZ. Returns a WriteStats (an int: the
    number of clamped values).
    """
    return _write_three(path, "xyz", xyz, "XYZ", half, XYZ_CHROMATICITIES, attributes, layers)


def _write_three(path, key, image, names, half, chromaticities, attributes, layers) -> WriteStats:
    """An (H, W, 3) image as the channels ``names`` (and its per-term layers), counted."""
    planes, stats = _to_channels(key, image, 3, half, what=", ".join(names))
    channels = dict(zip(names, planes))
    extra, stats_l = _layer_channels(layers, names, half, planes[0].shape)
    channels.update(extra)
    _write(path, channels, chromaticities, {}, attributes)
    return _add(stats, stats_l)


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
    scale: float | str = "auto",
    attributes=None,
    chromaticities=REC709_D65_CHROMATICITIES,
    layers=None,
    spectral_layers=None,
) -> WriteStats:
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
    scale          : factor the spectral channels are multiplied by before storing, a power
                     of two (exact), written as the `spectralScale` attribute (always, 1.0
                     when unscaled): stored value = spectrum × spectralScale. "auto" (default)
                     is 1.0 for float32 and `choose_half_scale(spectrum)` for half: spectral
                     radiances of ordinary scenes (1e-8 to 1e-4) lie below half's normal range
                     (6.1e-5), where half keeps few or no significant bits, so they are
                     scaled up to it. The R, G, B previews are never scaled.
    attributes     : extra header attributes, name -> str | int | float.
    chromaticities : of the R, G, B previews (default Rec.709/D65; None: no attribute).
    layers         : optional extra layers, name -> (H, W, 3) float in the previews' RGB,
                     stored as `<name>.R`, `<name>.G`, `<name>.B` (per-term outputs).
    spectral_layers : optional extra spectral layers, name -> (H, W, N) float on the same
                     wavelengths and scale as `spectrum`, stored as `<name>.S0.<wl>nm`
                     (`diffuse.S0.555,000000nm`), multiplied by the same `spectralScale`
                     (per-term spectra: they sum to the main channels as the terms do).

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
      value the paper defines and the one colour-science and pbrt-v4 write. The layout has no
      attribute for a scale of the stored values (`EV` is the exposure compensation of the
      RGB image a viewer computes from the spectral channels), hence `spectralScale`: a
      reader that ignores it sees radiances × spectralScale. `read_spectral_exr` undoes it.
    - `polarisationHandedness` ("left" | "right") only for polarised images (S1-S3): not
      written, this image is unpolarised.
    - Optional `lensTransmission`, `cameraResponse`, per-channel sensitivity (attribute named
      like the channel) as "<wl>nm:<value>;..." strings, and `EV`: not written.
    - R, G, B channels are recommended for viewers that do not know the layout; they get the
      Rec.709/D65 `chromaticities`.

    Returns a WriteStats over all channels (an int: the number of clamped values; `scale` is
    the spectralScale written; `notes` name the channels that lost values).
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
    spectrum = _validate("spectrum", spectrum, 0)
    if spectrum.shape[2] != wl.size:
        raise ValueError(
            f"spectrum has {spectrum.shape[2]} samples on its last axis but {wl.size} wavelengths"
        )
    if isinstance(scale, str):
        if scale != "auto":
            raise ValueError(f"scale must be 'auto' or a power of two, got {scale!r}")
        factor = choose_half_scale(spectrum) if half else 1.0
    else:
        factor = float(scale)
        if not (math.isfinite(factor) and factor > 0 and math.frexp(factor)[0] == 0.5
                and abs(math.frexp(factor)[1] - 1) <= 126):
            raise ValueError(f"scale must be a power of two within 2**±126, got {scale!r}")
    preview, stats_p = _to_channels("rgb_preview", rgb_preview, 3, half, what="R, G, B preview")
    if preview[0].shape != spectrum.shape[:2]:
        raise ValueError(
            f"rgb_preview is {preview[0].shape} pixels but spectrum is {spectrum.shape[:2]}"
        )
    names = [spectral_channel_name(w) for w in wl]
    if len(set(names)) != len(names):
        raise ValueError("wavelengths closer than 1e-6 nm give the same channel name")
    spectral, stats_s = _to_channels("spectrum", spectrum, 0, half, scale=factor,
                                     what="spectral channels")
    notes = []
    if factor != 1.0:
        notes.append(f"spectral channels stored × 2^{round(math.log2(factor))} "
                     f"(header {SPECTRAL_SCALE_ATTRIBUTE} = {factor:g}; divide by it for "
                     f"{emissive_units}) to keep them in the half-float normal range")
    channels = dict(zip("RGB", preview))
    channels.update(zip(names, spectral))
    extra, stats_l = _layer_channels(layers, "RGB", half, preview[0].shape)
    channels.update(extra)
    stats_t = []
    for layer, array in (spectral_layers or {}).items():
        if not layer or layer.startswith(".") or layer.endswith("."):
            raise ValueError(f"layer name {layer!r} must be non-empty and not start or end with '.'")
        a = _validate(f"spectral layer {layer}", array, wl.size)
        if a.shape != spectrum.shape:
            raise ValueError(f"spectral layer {layer!r} has shape {a.shape}, the spectrum "
                             f"{spectrum.shape}")
        planes, st = _to_channels(layer, a, 0, half, scale=factor,
                                  what=f"layer {layer} (spectral channels)")
        channels.update({f"{layer}.{nm}": plane for nm, plane in zip(names, planes)})
        stats_t.append(st)
    extra = {"spectralLayoutVersion": SPECTRAL_LAYOUT_VERSION, "emissiveUnits": emissive_units,
             SPECTRAL_SCALE_ATTRIBUTE: factor}
    _write(path, channels, chromaticities, extra, attributes)
    return _add(WriteStats(notes=notes), stats_s, stats_p, stats_l, *stats_t, scale=factor)


def read_exr(path) -> tuple[dict[str, np.ndarray], dict]:
    """Read an EXR (first part) for tests and users.

    Returns (channels, header): channels maps each channel name to its own (H, W) array in the
    stored dtype (float16 for HALF, float32 for FLOAT, uint32 for UINT), row 0 = top; header is
    the bindings' header dict (e.g. header["chromaticities"] is a tuple of 8 floats stored as
    float32, header["compression"] an OpenEXR.Compression).
    Channels are read separately, never merged into "RGB", so mixed pixel types are fine.
    Values are as stored: the spectral channels of a spectral file are radiance ×
    header["spectralScale"]; `read_spectral_exr` divides it out.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no such EXR file: '{path}'")
    with OpenEXR.File(path, separate_channels=True) as f:
        header = dict(f.header())
        channels = {name: np.array(ch.pixels) for name, ch in f.channels().items()}
    return channels, header


_SPECTRAL_CHANNEL = re.compile(r"^S0\.(\d*,?\d*(?:[Ee][+-]?\d+)?)nm$")


def read_spectral_exr(path, layer: str | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, dict]:
    """Read an emissive spectral EXR (the S0 channels of the Fichet et al. layout, in nm).

    ``layer`` (e.g. ``"diffuse"``) reads that per-term layer's channels instead,
    ``<layer>.S0.<wl>nm``, and its ``<layer>.R/G/B``.

    Returns (spectrum, wavelengths, rgb, header):

    spectrum    : (H, W, N) float32, the spectral channels divided by the header's
                  `spectralScale` (1 when absent), i.e. in the file's `emissiveUnits`.
    wavelengths : (N,) float64 nm, increasing (channels are sorted by wavelength).
    rgb         : (H, W, 3) float32 R, G, B preview, or None when the file has none.
    header      : the bindings' header dict.

    Raises ValueError for a file without S0.<wavelength>nm channels.
    """
    channels, header = read_exr(path)
    prefix = "" if layer is None else f"{layer}."
    found = []
    for name in channels:
        m = _SPECTRAL_CHANNEL.match(name[len(prefix):]) if name.startswith(prefix) else None
        if m:
            found.append((float(m.group(1).replace(",", ".")), name))
    if not found:
        raise ValueError(f"{os.fspath(path)}: no spectral channels ({prefix}S0.<wavelength>nm)")
    found.sort()
    scale = float(header.get(SPECTRAL_SCALE_ATTRIBUTE, 1.0))
    if not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"{os.fspath(path)}: {SPECTRAL_SCALE_ATTRIBUTE} = {scale!r} is not a "
                         "positive number")
    h, w = channels[found[0][1]].shape
    spectrum = np.empty((h, w, len(found)), dtype=np.float32)
    inverse = np.float32(1.0 / scale)  # a power of two for this writer's files: exact
    for i, (_, name) in enumerate(found):
        spectrum[:, :, i] = channels[name].astype(np.float32) * inverse
    rgb = None
    if all(prefix + c in channels for c in "RGB"):
        rgb = np.stack([channels[prefix + c].astype(np.float32) for c in "RGB"], axis=-1)
    return spectrum, np.array([wl for wl, _ in found]), rgb, header
