"""8-bit PNG output (Pillow), written atomically.

The image is already display-mapped (sRGB curve, gamma, log or linear, clipped) and quantised
to uint8 by the colour side; this module only stores it. Row 0 of the array is the top row of
the image, as PNG stores scanlines top to bottom, so no flip is applied.
"""

from __future__ import annotations

import io

import numpy as np
from PIL import Image
from PIL.PngImagePlugin import PngInfo

from engine.output.atomic import atomic_write

__all__ = ["COMPRESS_LEVEL", "encode_png", "write_png"]

COMPRESS_LEVEL = 3
"""zlib level of the image data. Levels 1–3 are zlib's fast ones (greedy matching); 3 is the
best of them: the demo's 640×480 PNG in 12 ms and 98 kB, where Pillow's default, level 6,
takes 24 ms for 82 kB (docs/benchmarks.md). The level changes only the compressed bytes;
the decoded pixels are the same at every level."""


def _png_info(metadata: dict[str, str]) -> PngInfo:
    info = PngInfo()
    for key, value in metadata.items():
        # PNG keywords are 1-79 Latin-1 characters (PNG spec, section 11.3.4.2).
        if not isinstance(key, str) or not 1 <= len(key) <= 79:
            raise ValueError(f"PNG metadata key {key!r} must be a string of 1 to 79 characters")
        try:
            key.encode("latin-1")
        except UnicodeEncodeError:
            raise ValueError(f"PNG metadata key {key!r} must be Latin-1 text") from None
        if not isinstance(value, str):
            raise ValueError(f"PNG metadata value for {key!r} must be a string, got {value!r}")
        # Pillow writes tEXt for Latin-1 values and falls back to iTXt (UTF-8) otherwise.
        info.add_text(key, value)
    return info


def write_png(path, image: np.ndarray, *, metadata: dict[str, str] | None = None,
              chunks: list[tuple[bytes, bytes]] | None = None) -> None:
    """Write an 8-bit PNG atomically.

    path     : str or os.PathLike, destination (written via engine.output.atomic.atomic_write).
    image    : (H, W, 3) uint8 -> 8-bit RGB, or (H, W) uint8 -> 8-bit greyscale (L);
               display-referred code values 0-255, row 0 = top of the image.
    metadata : optional text chunks, keyword -> value (tEXt; iTXt for non-Latin-1 values).
    chunks   : optional colour chunks, (type, data), written before the image data: b"cICP"
               (ITU-T H.273 code points), b"cHRM", b"gAMA" (Pillow places them).

    Raises ValueError for another dtype or shape, an empty image or bad metadata, before any
    file is touched; SceneError (from atomic_write) for a missing or unwritable folder.
    """
    pil, info = _prepare(image, metadata, chunks)
    # format="PNG": do not rely on the temp file's extension.
    atomic_write(path, lambda tmp: pil.save(tmp, format="PNG", pnginfo=info,
                                            compress_level=COMPRESS_LEVEL))


def encode_png(image: np.ndarray, *, metadata: dict[str, str] | None = None,
               chunks: list[tuple[bytes, bytes]] | None = None) -> bytes:
    """The bytes of the PNG file :func:`write_png` writes for ``image``, ``metadata`` and
    ``chunks`` (same arguments and checks), in memory."""
    pil, info = _prepare(image, metadata, chunks)
    buffer = io.BytesIO()
    pil.save(buffer, format="PNG", pnginfo=info, compress_level=COMPRESS_LEVEL)
    return buffer.getvalue()


_COLOUR_CHUNKS = (b"cICP", b"cHRM", b"gAMA")


def _prepare(image: np.ndarray, metadata: dict[str, str] | None,
             chunks: list[tuple[bytes, bytes]] | None = None) -> tuple[Image.Image, PngInfo]:
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ValueError(f"PNG image must be uint8 (display-mapped), got dtype {image.dtype}")
    if not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)):
        raise ValueError(f"PNG image must have shape (H, W, 3) or (H, W), got {image.shape}")
    if image.shape[0] == 0 or image.shape[1] == 0:
        raise ValueError(f"PNG image must not be empty, got shape {image.shape}")
    info = _png_info(metadata or {})
    for kind, data in chunks or ():
        if kind not in _COLOUR_CHUNKS or not isinstance(data, bytes):
            raise ValueError(f"PNG chunk {kind!r}: expected one of {_COLOUR_CHUNKS} with bytes")
        info.add(kind, data)
    # Pillow infers "RGB" from (H, W, 3) uint8 and "L" from (H, W) uint8.
    return Image.fromarray(np.ascontiguousarray(image)), info
