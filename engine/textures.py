"""Image textures for material coefficients: decoding, mipmaps and the lookup convention.

A material's ``kd``, ``ka`` or ``ks`` may be ``{ texture = "file", ... }`` (docs/scene-format.md):

* **8/16-bit PNG or JPEG**: encoded sRGB, decoded to linear sRGB with colour-science's
  ``cctf_decoding`` (IEC 61966-2-1); alpha is ignored, greyscale is R = G = B.
* **RGB EXR** (R, G, B channels): linear sRGB as stored.
* **An image inside a glTF / GLB file** (``image = <index>`` into its ``images``, stored in a
  buffer or as a data URI): its PNG or JPEG bytes decoded exactly as the image file would be.
* **Spectral EXR** (``S0.<wavelength>nm`` channels, the layout :mod:`engine.output.exr`
  writes): a reflectance per texel at the file's wavelengths, brought to the 1 nm grid by
  linear interpolation (end values held) and then to the render's sampling with its
  reflectance operator (:func:`spectral_operator`).

An RGB texel ``t`` is uplifted to ``t @ rgb_basis()`` (:func:`spectra.sources.rgb_basis`), the
Mallett–Yuksel basis of ``{ rgb = [...] }`` materials; being linear in ``t`` it is applied to
the channel tables, not per texel (engine/tables.py), so a flat texture renders like the
``{ rgb }`` material of its colour. ``tint`` (linear RGB) multiplies RGB texels.

Lookup convention (:mod:`engine.kernels.texturing` implements it): texture coordinates
``(s, t) = (u·su + ou, v·sv + ov)``; v = 0 is the image's *bottom* row; texel (row r,
column i) of an H × W image is centred at ``s = (i + 0.5)/W``, ``t = 1 − (r + 0.5)/H``. Wrap
modes per axis: ``repeat`` (period 1), ``clamp`` (edge texels extend), ``mirror`` (period 2,
reflected). Filters: ``nearest``, ``bilinear`` (of the four nearest texel centres) and
``trilinear`` (bilinear in the two mip levels around the level of detail, blended). Every
filter works on linear values. Mip level l + 1 is level l box-filtered to
``max(1, n // 2)`` texels per axis (:func:`downsample`: each new texel the exact area
average of the old texels it covers).
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import SceneError

WRAPS = ("repeat", "clamp", "mirror")
FILTERS = ("nearest", "bilinear", "trilinear")
TEXTURE_KEYS = ("texture", "image", "wrap", "filter", "scale", "offset", "tint")
TEXTURED_COEFFICIENTS = ("ka", "kd", "ks")
"""Material coefficients that may be textures, in the kernels' term order (ambient, diffuse,
specular)."""
TRANSMITTANCE = "kt"
"""The transmittance may be a texture too; it enters the shadow rays and the layer compositing
(:func:`engine.kernels.texturing.textured_transmittance`), not the lighting terms."""
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")
EXR_SUFFIXES = (".exr",)
GLTF_SUFFIXES = (".glb", ".gltf")
"""Files whose images a texture names by index (``{ texture = "model.glb", image = 0 }``)."""
MAX_TEXTURE_SIDE = 16384


@dataclass(frozen=True, eq=False)
class Texture:
    """A decoded texture with its options.

    ``levels``: the mip chain, level 0 the image, each (h, w, K) float32 C-contiguous, row 0
    the image's top row; K = 3 linear sRGB for ``kind = "rgb"``, K = the file's wavelengths
    for ``kind = "spectral"`` (``wavelengths`` (K,) nm, increasing). ``wrap``, ``filter``,
    ``scale`` (su, sv), ``offset`` (ou, ov) and ``tint`` (linear RGB, RGB textures only) as
    in the scene file; ``label`` for messages (the file name as written)."""

    label: str
    kind: str
    levels: tuple[np.ndarray, ...]
    wavelengths: np.ndarray | None = None
    wrap: str = "repeat"
    filter: str = "bilinear"
    scale: tuple[float, float] = (1.0, 1.0)
    offset: tuple[float, float] = (0.0, 0.0)
    tint: tuple[float, float, float] = (1.0, 1.0, 1.0)
    _cache: dict = field(default_factory=dict, repr=False)  # mean, flat, max: computed once

    @property
    def shape(self) -> tuple[int, int]:
        return self.levels[0].shape[:2]

    def mean(self) -> np.ndarray:
        """``(K,)`` float64 mean texel of level 0 (tint applied to RGB textures)."""
        if "mean" not in self._cache:
            m = self.levels[0].reshape(-1, self.levels[0].shape[2]).astype(np.float64).mean(axis=0)
            self._cache["mean"] = m * np.asarray(self.tint) if self.kind == "rgb" else m
        return self._cache["mean"]

    def flat(self) -> np.ndarray:
        """Every mip level flattened into one float32 array (:func:`flat_levels`), computed
        once (a render of an RGB texture reads its levels as they are; copying 1024² × 3
        texels each frame cost 2–3 ms). The kernels only read it (a read-only flag would make
        numba compile a second specialisation)."""
        if "flat" not in self._cache:
            self._cache["flat"] = flat_levels(self.levels)
        return self._cache["flat"]

    def texel_max(self) -> float:
        """The largest texel magnitude over every mip level (float64; an RGB texture's before
        its tint, which the basis tables carry), computed once: it bounds every filtered
        lookup (a convex combination of texels), so the frame's bound
        (:func:`engine.kernels.shading.frame_bound`) covers textured terms."""
        if "max" not in self._cache:
            self._cache["max"] = levels_max(self.levels)
        return self._cache["max"]


def flat_levels(levels) -> np.ndarray:
    """The mip ``levels`` (each (h, w, K)) flattened one after the other into one float32
    array, the kernels' texel store (:func:`engine.rendering.texel_store`)."""
    return np.ascontiguousarray(np.concatenate([level.ravel() for level in levels]),
                                dtype=np.float32)


def levels_max(levels) -> float:
    """max |texel| over the mip ``levels`` (each (h, w, K)), as a float64; 0 for none."""
    return max((float(np.abs(level).max(initial=0.0)) for level in levels), default=0.0)


def texture_from_array(image: np.ndarray, *, kind: str = "rgb", wavelengths=None,
                       label: str = "<array>", **options) -> Texture:
    """A :class:`Texture` from linear values ``image`` (H, W, K), row 0 the top row (Python
    callers and tests); ``options`` are ``wrap``, ``filter``, ``scale``, ``offset``, ``tint``."""
    image = np.asarray(image, dtype=np.float64)
    if image.ndim != 3 or image.shape[0] < 1 or image.shape[1] < 1:
        raise ValueError(f"texture image must be (H, W, K), got {image.shape}")
    if not np.all(np.isfinite(image)) or np.any(image < 0):
        raise ValueError("texture values must be finite and >= 0 (reflectances)")
    if kind == "rgb" and image.shape[2] != 3:
        raise ValueError(f"an RGB texture has 3 channels, got {image.shape[2]}")
    if kind == "spectral":
        wavelengths = np.asarray(wavelengths, dtype=np.float64)
        if wavelengths.shape != (image.shape[2],) or np.any(np.diff(wavelengths) <= 0):
            raise ValueError("a spectral texture needs increasing wavelengths, one per channel")
    return Texture(label, kind, mip_chain(image), wavelengths, **options)


def mip_chain(image: np.ndarray) -> tuple[np.ndarray, ...]:
    """Levels 0.. of ``image`` (H, W, K) down to 1 × 1, float32 (:func:`downsample`)."""
    levels = [np.ascontiguousarray(image, dtype=np.float32)]
    current = np.asarray(image, dtype=np.float64)
    while current.shape[0] > 1 or current.shape[1] > 1:
        current = downsample(current)
        levels.append(np.ascontiguousarray(current, dtype=np.float32))
    return tuple(levels)


def downsample(image: np.ndarray) -> np.ndarray:
    """``image`` (H, W, K) box-filtered to (max(1, H // 2), max(1, W // 2), K): each new texel is
    the area average of the old texels it covers (texels read as constant over their square),
    exactly the 2 × 2 mean for even sizes."""
    out = _downsample_axis(np.asarray(image, dtype=np.float64), 0)
    return _downsample_axis(out, 1)


def _downsample_axis(a: np.ndarray, axis: int) -> np.ndarray:
    n = a.shape[axis]
    m = max(1, n // 2)
    if m == n:
        return a
    a = np.moveaxis(a, axis, 0)
    # integral of the piecewise-constant row at the new texels' edges, x in old texels
    prefix = np.concatenate([np.zeros((1,) + a.shape[1:]), np.cumsum(a, axis=0)])
    edges = np.arange(m + 1) * (n / m)
    cell = np.minimum(np.floor(edges).astype(np.int64), n - 1)
    frac = (edges - cell)[(...,) + (None,) * (a.ndim - 1)]
    integral = prefix[cell] + frac * a[cell]
    out = (integral[1:] - integral[:-1]) / (n / m)
    return np.moveaxis(out, 0, axis)


def spectral_operator(wavelengths: np.ndarray, reflectance_operator: np.ndarray,
                      grid_range=None) -> np.ndarray:
    """``(K, N)``: a spectral texel at ``wavelengths`` (K,) → its N values in a sampling with
    ``reflectance_operator`` (N, M) over the 1 nm grid of ``grid_range`` (a
    :class:`spectra.grid.WavelengthRange`, default 400–700 nm, M values): linear interpolation
    onto that grid (end values held beyond the file's wavelengths), then the operator."""
    from spectra.grid import DEFAULT_RANGE, wavelength_grid

    grid = wavelength_grid(DEFAULT_RANGE if grid_range is None else grid_range)
    k = wavelengths.shape[0]
    interp = np.empty((grid.shape[0], k))
    for i in range(k):  # interpolation is linear: column i is the response to channel i
        unit = np.zeros(k)
        unit[i] = 1.0
        interp[:, i] = np.interp(grid, wavelengths, unit)
    return (reflectance_operator @ interp).T


# ------------------------------------------------------------------------------- decoding

def load_texture(path: Path, *, where: str, label: str | None = None, image: int | None = None,
                 image_where: str | None = None, **options) -> Texture:
    """Decode the file ``path`` (PNG, JPEG, RGB or spectral EXR), or with ``image`` the image of
    that index inside the glTF / GLB file ``path``, into a :class:`Texture` with ``options``.
    SceneError naming ``where`` (``file: material.x.kd``) and the file when it is missing,
    unreadable, of an unsupported format, empty or holds non-finite values, or (``image``)
    when the index is out of range or the image cannot be read or decoded (those name
    ``image_where``, default ``where``, the ``image`` key's place). Negative values
    (an EXR's out-of-gamut colours) are set to 0: a reflectance is >= 0."""
    label = label or str(path)
    if not path.is_file():
        raise SceneError(f"{where}: texture file {label!r} not found ({path})")
    suffix = path.suffix.lower()
    if image is not None:
        image_where = image_where or where
        if suffix not in GLTF_SUFFIXES:
            raise SceneError(f"{image_where}: texture {label!r} is not a glTF file; expected "
                             f"image only with a {' or '.join(GLTF_SUFFIXES)} file")
        image_data, kind, wavelengths = _gltf_image_data(path, image, label, image_where), "rgb", None
        label = f"{label}#image={image}"
    elif suffix in IMAGE_SUFFIXES:
        image_data, kind, wavelengths = decode_srgb_image(path, where=where), "rgb", None
    elif suffix in EXR_SUFFIXES:
        image_data, kind, wavelengths = decode_exr(path, where=where)
    elif suffix in GLTF_SUFFIXES:
        raise SceneError(f"{where}: texture {label!r} is a glTF file; expected the index of one "
                         f"of its images, {{ texture = {label!r}, image = 0 }}")
    else:
        raise SceneError(f"{where}: texture {label!r}: unsupported format {suffix or '(none)'!r}; "
                         "expected .png, .jpg, .jpeg (8/16-bit sRGB), .exr (linear RGB or "
                         "spectral S0.<wavelength>nm channels) or .glb/.gltf with image = <index>")
    h, w = image_data.shape[:2]
    if h * w == 0 or max(h, w) > MAX_TEXTURE_SIDE:
        raise SceneError(f"{where}: texture {label!r} is {w}×{h} texels; expected 1 to "
                         f"{MAX_TEXTURE_SIDE} per side")
    if not np.all(np.isfinite(image_data)):
        raise SceneError(f"{where}: texture {label!r} has NaN or infinite values")
    return Texture(label, kind, mip_chain(np.maximum(image_data, 0.0)), wavelengths, **options)


def _gltf_image_data(path: Path, index: int, label: str, where: str) -> np.ndarray:
    """(H, W, 3) linear sRGB of image ``index`` of a glTF / GLB file
    (:func:`engine.mesh_files.read_gltf_image`, then :func:`decode_srgb_bytes`)."""
    import json
    import struct

    from .mesh_files import read_gltf_image

    try:
        data = read_gltf_image(path, index)
    except (ValueError, struct.error, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SceneError(f"{where}: texture {label!r}: {exc}") from None
    except OSError as exc:
        raise SceneError(f"{where}: texture {label!r}: cannot read image {index} "
                         f"({exc.strerror or exc})") from None
    return decode_srgb_bytes(data, name=f"image {index} of {label!r}", where=where)


def decode_srgb_image(path: Path, *, where: str) -> np.ndarray:
    """(H, W, 3) float64 linear sRGB of an 8- or 16-bit PNG or a JPEG file
    (:func:`decode_srgb_bytes` of its bytes)."""
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SceneError(f"{where}: cannot read the texture image {path.name!r} ({exc})") from None
    return decode_srgb_bytes(data, name=f"image {path.name!r}", where=where)


def decode_srgb_bytes(data: bytes, *, name: str, where: str) -> np.ndarray:
    """(H, W, 3) float64 linear sRGB of the bytes of an 8- or 16-bit PNG or a JPEG (Pillow),
    row 0 the top; ``name`` says what they are in messages.

    Pillow reduces 16-bit RGB(A) PNGs to 8 bits when it unpacks them; the zip decoder
    unfilters the raw bytes before unpacking, so the image is decoded twice, with the
    big-endian raw mode (high bytes) and the little-endian one (low bytes), and the two are
    combined into the 16-bit values."""
    from spectra._colour import colour
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(io.BytesIO(data)) as im:
            im.load()
            mode, tile = im.mode, None
            bits16 = im.format == "PNG" and _png_bit_depth(data) == 16
            if bits16 and mode in ("RGB", "RGBA"):
                high = np.asarray(im, dtype=np.uint16)[..., :3]
                with Image.open(io.BytesIO(data)) as low_im:
                    tile = low_im.tile[0]
                    raw = tile.args if isinstance(tile.args, str) else tile.args[0]
                    args = raw.replace("16B", "16L")
                    low_im.tile = [tile._replace(args=args if isinstance(tile.args, str)
                                                 else (args,) + tuple(tile.args[1:]))]
                    low = np.asarray(low_im, dtype=np.uint16)[..., :3]
                encoded = (high * 256 + low) / 65535.0
            elif mode in ("I;16", "I;16B", "I;16L", "I"):
                grey = np.asarray(im, dtype=np.float64) / 65535.0
                encoded = np.repeat(grey[..., None], 3, axis=2)
            else:
                encoded = np.asarray(im.convert("RGB"), dtype=np.float64) / 255.0
    except UnidentifiedImageError:
        raise SceneError(f"{where}: cannot decode the texture {name} (not a PNG or JPEG "
                         "image)") from None
    except (OSError, ValueError, SyntaxError) as exc:
        raise SceneError(f"{where}: cannot decode the texture {name} ({exc})") from None
    return np.asarray(colour.cctf_decoding(np.clip(encoded, 0.0, 1.0), function="sRGB"),
                      dtype=np.float64)


def _png_bit_depth(data: bytes) -> int:
    """The bit depth byte of a PNG's IHDR (byte 24 of the file)."""
    return data[24] if len(data) > 24 and data[12:16] == b"IHDR" else 8


def decode_exr(path: Path, *, where: str) -> tuple[np.ndarray, str, np.ndarray | None]:
    """An EXR texture: ``(image (H, W, K), kind, wavelengths)``; spectral when the file has
    ``S0.<wavelength>nm`` channels (the engine's spectral layout, divided by its
    ``spectralScale``), else linear RGB from its R, G, B channels."""
    from .output.exr import read_exr, read_spectral_exr

    try:
        channels, _ = read_exr(path)
    except Exception as exc:  # the bindings raise RuntimeError, OSError, ...
        raise SceneError(f"{where}: cannot read the EXR texture {path.name!r} ({exc})") from None
    if any(name.startswith("S0.") and name.endswith("nm") for name in channels):
        try:
            spectrum, wavelengths, _, _ = read_spectral_exr(path)
        except ValueError as exc:
            raise SceneError(f"{where}: spectral EXR texture: {exc}") from None
        return spectrum.astype(np.float64), "spectral", wavelengths
    if all(c in channels for c in "RGB"):
        return np.stack([channels[c].astype(np.float64) for c in "RGB"], axis=-1), "rgb", None
    raise SceneError(f"{where}: EXR texture {path.name!r} has channels {sorted(channels)[:6]}; "
                     "expected R, G, B (linear sRGB) or S0.<wavelength>nm (spectral)")


# ------------------------------------------------------------------------------- scene keys

def is_texture_reference(value) -> bool:
    """Whether a coefficient's value is a texture table (``{ texture = ... }``)."""
    return isinstance(value, dict) and "texture" in value


def read_texture_reference(value: dict, *, where: str, base_dir: Path | None) -> Texture:
    """Check the inline table ``value`` (:data:`TEXTURE_KEYS`) and load its file, relative to
    ``base_dir``. SceneError naming ``where`` and the option for every bad value."""
    from .values import as_choice, as_number, as_string

    unknown = sorted(set(value) - set(TEXTURE_KEYS))
    if unknown:
        from .values import suggest

        raise SceneError(f"{where}: unknown texture option {unknown[0]!r}"
                         + suggest(unknown[0], TEXTURE_KEYS) + f"; known: {', '.join(TEXTURE_KEYS)}")
    name = as_string(value["texture"], f"{where}.texture")
    if not name:
        raise SceneError(f"{where}.texture: expected a file name, got an empty string")

    def pair(key, default, positive=False):
        raw = value.get(key, default)
        if isinstance(raw, str | dict) or not hasattr(raw, "__len__") or len(raw) != 2:
            raise SceneError(f"{where}.{key}: expected a list of 2 numbers, got {raw!r}")
        out = tuple(as_number(x, f"{where}.{key}[{i}]") for i, x in enumerate(raw))
        if positive and not all(x != 0.0 for x in out):
            raise SceneError(f"{where}.{key}: expected non-zero numbers (a zero scale maps the "
                             f"whole surface to one texel line), got {list(raw)}")
        return out

    options = dict(
        wrap=as_choice(value.get("wrap", "repeat"), f"{where}.wrap", WRAPS),
        filter=as_choice(value.get("filter", "bilinear"), f"{where}.filter", FILTERS),
        scale=pair("scale", (1.0, 1.0), positive=True),
        offset=pair("offset", (0.0, 0.0)),
    )
    if "tint" in value:
        raw = value["tint"]
        if isinstance(raw, str | dict) or not hasattr(raw, "__len__") or len(raw) != 3:
            raise SceneError(f"{where}.tint: expected a list of 3 numbers (linear RGB), got {raw!r}")
        options["tint"] = tuple(as_number(x, f"{where}.tint[{i}]", minimum=0.0)
                                for i, x in enumerate(raw))
    image = None
    if "image" in value:
        from .values import as_int

        image = as_int(value["image"], f"{where}.image", minimum=0)
    path = Path(name)
    if not path.is_absolute() and base_dir is not None:
        path = Path(base_dir) / path
    texture = load_texture(path, where=f"{where}.texture", label=name, image=image,
                           image_where=f"{where}.image", **options)
    if texture.kind == "spectral" and "tint" in value:
        raise SceneError(f"{where}.tint: a spectral texture takes no tint (tint is a linear RGB "
                         "multiplier of RGB textures)")
    return texture


def representative_spectrum(texture: Texture, maximum: float | None = None):
    """The texture's mean reflectance as a :class:`spectra.Spectrum` (label ``texture:<file>``):
    what a textured coefficient's Spectrum field holds, for notes, ``info`` and
    ``samples = "auto"``; the render uses the texels. ``maximum`` clips it (1 for a
    transmittance)."""
    from spectra import Spectrum
    from spectra.grid import wavelength_grid
    from spectra.sources import rgb_basis

    from spectra.grid import DEFAULT_RANGE, FULL_RANGE

    mean = texture.mean()
    if texture.kind == "rgb":
        full = mean @ rgb_basis(FULL_RANGE)
        domain = (380.0, 780.0)  # the basis' table
    else:
        full = np.interp(wavelength_grid(FULL_RANGE), texture.wavelengths, mean)
        domain = (float(texture.wavelengths[0]), float(texture.wavelengths[-1]))
    full = np.ascontiguousarray(np.clip(full, 0.0, np.inf if maximum is None else maximum))
    return Spectrum(np.ascontiguousarray(full[DEFAULT_RANGE.full_slice]), f"texture:{texture.label}",
                    full=full, domain=domain)


def level_of_detail(dsdx: float, dtdx: float, dsdy: float, dtdy: float, w: int, h: int) -> float:
    """log2 of the larger screen-space footprint axis in level-0 texels (the OpenGL rule,
    ρ = max(|∂(s·W, t·H)/∂x|, |∂(s·W, t·H)/∂y|)); −inf for a zero footprint. The kernel's
    ``_lod`` is this formula."""
    rho = max(math.hypot(dsdx * w, dtdx * h), math.hypot(dsdy * w, dtdy * h))
    return math.log2(rho) if rho > 0 else -math.inf
