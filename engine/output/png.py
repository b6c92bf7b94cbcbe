"""8-bit PNG output, written atomically.

The image is already display-mapped (sRGB curve, gamma, log or linear, clipped) and quantised
to uint8 by the colour side; this module only stores it. Row 0 of the array is the top row of
the image, as PNG stores scanlines top to bottom, so no flip is applied.

The file is laid out here (PNG, ISO/IEC 15948 and its third edition for cICP): the signature,
IHDR, the colour chunks, the text chunks, the image data (every scanline with filter type 2,
"Up", then zlib) and IEND, each chunk with its CRC-32 (``zlib.crc32``). Pillow wrote it
before; its import (PIL.Image, its EXIF tags and the PNG plug-in) took 45 ms of the 0.8 s
of a warm render of the demo, more than the encoding. Pillow still reads texture images,
and the tests decode every file written here with it.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np

from engine.output.atomic import atomic_write

__all__ = ["COMPRESS_LEVEL", "encode_png", "write_png"]

COMPRESS_LEVEL = 3
"""zlib level of the image data. Levels 1–3 are zlib's fast ones (greedy matching); 3 is the
best of them: the demo's 640×480 PNG in 12 ms and 96 kB, where level 6 (Pillow's default)
takes 24 ms for 82 kB (docs/benchmarks.md). The level changes only the compressed bytes;
the decoded pixels are the same at every level."""

FILTER = 2
"""The PNG filter type of every scanline: 2, "Up" (each byte minus the byte above it).
Rendered images are smooth from row to row: the demo's image compresses to 95.7 kB with it,
98.5 kB with the per-row choice libpng and Pillow make (the least sum of absolute filtered
bytes among the five filters), 98.0 kB with "Sub", 101.3 kB with "Paeth" and 175.9 kB
unfiltered, and it costs one subtraction."""

IDAT_BYTES = 1 << 20
"""The zlib stream is split into IDAT chunks of at most this many bytes (a chunk may hold up
to 2³¹ − 1)."""

_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _text_chunk(key: str, value: str) -> tuple[bytes, bytes]:
    """A tEXt chunk for a Latin-1 value, else an uncompressed iTXt chunk (UTF-8, no language
    tag and no translated keyword), as Pillow's ``PngInfo.add_text`` writes them."""
    # PNG keywords are 1-79 Latin-1 characters (PNG spec, section 11.3.4.2).
    if not isinstance(key, str) or not 1 <= len(key) <= 79:
        raise ValueError(f"PNG metadata key {key!r} must be a string of 1 to 79 characters")
    try:
        keyword = key.encode("latin-1")
    except UnicodeEncodeError:
        raise ValueError(f"PNG metadata key {key!r} must be Latin-1 text") from None
    if not isinstance(value, str):
        raise ValueError(f"PNG metadata value for {key!r} must be a string, got {value!r}")
    try:
        return b"tEXt", keyword + b"\0" + value.encode("latin-1")
    except UnicodeEncodeError:
        # keyword, compression flag 0, method 0, empty language tag, empty translated keyword
        return b"iTXt", keyword + b"\0\0\0\0\0" + value.encode("utf-8")


def _chunk(kind: bytes, data: bytes) -> bytes:
    """A PNG chunk: length, type, data and the CRC-32 of type and data (no copy of the data
    to compute it)."""
    crc = zlib.crc32(data, zlib.crc32(kind))
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)


def write_png(path, image: np.ndarray, *, metadata: dict[str, str] | None = None,
              chunks: list[tuple[bytes, bytes]] | None = None) -> None:
    """Write an 8-bit PNG atomically.

    path     : str or os.PathLike, destination (written via engine.output.atomic.atomic_write).
    image    : (H, W, 3) uint8 -> 8-bit RGB, or (H, W) uint8 -> 8-bit greyscale;
               display-referred code values 0-255, row 0 = top of the image.
    metadata : optional text chunks, keyword -> value (tEXt; iTXt for non-Latin-1 values).
    chunks   : optional colour chunks, (type, data), written in this order after IHDR, before
               the text and the image data: b"cICP" (ITU-T H.273 code points), b"cHRM",
               b"gAMA".

    Raises ValueError for another dtype or shape, an empty image or bad metadata, before any
    file is touched; SceneError (from atomic_write) for a missing or unwritable folder.
    """
    data = encode_png(image, metadata=metadata, chunks=chunks)

    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            f.write(data)

    atomic_write(path, write)


def encode_png(image: np.ndarray, *, metadata: dict[str, str] | None = None,
               chunks: list[tuple[bytes, bytes]] | None = None) -> bytes:
    """The bytes of the PNG file :func:`write_png` writes for ``image``, ``metadata`` and
    ``chunks`` (same arguments and checks), in memory."""
    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ValueError(f"PNG image must be uint8 (display-mapped), got dtype {image.dtype}")
    if not (image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3)):
        raise ValueError(f"PNG image must have shape (H, W, 3) or (H, W), got {image.shape}")
    if image.shape[0] == 0 or image.shape[1] == 0:
        raise ValueError(f"PNG image must not be empty, got shape {image.shape}")
    text = [_text_chunk(key, value) for key, value in (metadata or {}).items()]
    for kind, data in chunks or ():
        if kind not in _COLOUR_CHUNKS or not isinstance(data, bytes):
            raise ValueError(f"PNG chunk {kind!r}: expected one of {_COLOUR_CHUNKS} with bytes")
    height, width = image.shape[:2]
    colour_type = 2 if image.ndim == 3 else 0  # truecolour or greyscale, 8 bits a sample
    rows = image.reshape(height, -1)
    scanlines = np.empty((height, rows.shape[1] + 1), np.uint8)
    scanlines[:, 0] = FILTER
    scanlines[0, 1:] = rows[0]  # "Up" of the first row: the row above is zeros
    np.subtract(rows[1:], rows[:-1], out=scanlines[1:, 1:])  # modulo 256, as PNG's filters
    stream = zlib.compress(scanlines, COMPRESS_LEVEL)
    parts = [_SIGNATURE,
             _chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, colour_type, 0, 0, 0))]
    parts += [_chunk(kind, data) for kind, data in chunks or ()]
    parts += [_chunk(kind, data) for kind, data in text]
    parts += [_chunk(b"IDAT", stream[i:i + IDAT_BYTES])
              for i in range(0, len(stream), IDAT_BYTES)]
    parts.append(_chunk(b"IEND", b""))
    return b"".join(parts)


_COLOUR_CHUNKS = (b"cICP", b"cHRM", b"gAMA")
