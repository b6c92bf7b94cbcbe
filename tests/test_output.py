"""Output files: atomic writes, PNG (Pillow) and EXR layouts (OpenEXR), read back for real."""

from __future__ import annotations

import math
import os
import zlib

import colour
import numpy as np
import OpenEXR
import pytest
from PIL import Image

from engine.output import atomic
from engine.output.atomic import atomic_write, check_output_path
from engine.errors import SceneError
from engine.output import exr
from engine.output.png import write_png

RNG = np.random.default_rng(1234)


def _hdr(h=4, w=5, c=3):
    """Scene-linear test values with negatives (out of gamut) and values above 1."""
    a = RNG.normal(0.0, 3.0, size=(h, w, c))
    a[0, 0, 0] = -0.25
    a[-1, -1, -1] = 17.5
    return a


def _leftovers(folder):
    return sorted(n for n in os.listdir(folder) if ".tmp-" in n)


def _f32(values):
    return tuple(float(np.float32(v)) for v in values)


# --------------------------------------------------------------------------- atomic


def test_atomic_write_creates_file_with_same_folder_temp_keeping_extension(tmp_path):
    target = tmp_path / "out.png"
    seen = []

    def write(tmp):
        seen.append(tmp)
        with open(tmp, "wb") as f:
            f.write(b"new")

    atomic_write(target, write)
    assert target.read_bytes() == b"new"
    (tmp,) = seen
    assert os.path.dirname(tmp) == str(tmp_path)
    assert os.path.basename(tmp).startswith(".out.png.tmp-") and tmp.endswith(".png")
    assert _leftovers(tmp_path) == []


def test_atomic_write_failure_leaves_existing_file_byte_identical(tmp_path):
    target = tmp_path / "out.exr"
    original = b"\x76\x2f\x31\x01 previous render"
    target.write_bytes(original)

    def write(tmp):
        with open(tmp, "wb") as f:
            f.write(b"half a file")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        atomic_write(target, write)
    assert target.read_bytes() == original
    assert _leftovers(tmp_path) == []
    assert sorted(os.listdir(tmp_path)) == ["out.exr"]


def test_atomic_write_replaces_existing_file(tmp_path):
    target = tmp_path / "out.png"
    target.write_bytes(b"old")

    def write(tmp):
        with open(tmp, "wb") as f:
            f.write(b"new")

    atomic_write(target, write)
    assert target.read_bytes() == b"new"
    assert _leftovers(tmp_path) == []


def test_atomic_write_missing_folder_raises_scene_error(tmp_path):
    folder = tmp_path / "no_such_dir"
    called = []
    with pytest.raises(SceneError, match="output folder '.*no_such_dir' does not exist"):
        atomic_write(folder / "out.png", called.append)
    assert called == []
    assert isinstance(SceneError("x"), ValueError)


def test_atomic_write_permission_denied(tmp_path, monkeypatch):
    # Root ignores permission bits, so simulate an unwritable folder through os.access.
    monkeypatch.setattr(atomic.os, "access", lambda p, mode: False)
    with pytest.raises(SceneError, match=r"cannot write to '.*out\.png': permission denied"):
        atomic_write(tmp_path / "out.png", lambda tmp: None)
    assert _leftovers(tmp_path) == []


def test_atomic_write_where_prefixes_message(tmp_path):
    with pytest.raises(SceneError, match=r"^-o: output folder"):
        atomic_write(tmp_path / "missing" / "a.png", lambda tmp: None, where="-o")


def test_check_output_path(tmp_path):
    assert check_output_path(tmp_path / "Render.PNG", (".png", ".exr")) == ".png"
    assert check_output_path(str(tmp_path / "r.exr"), ("png", "EXR")) == ".exr"
    with pytest.raises(SceneError, match=r"'\.jpg'.*allowed: \.exr, \.png"):
        check_output_path(tmp_path / "r.jpg", (".png", ".exr"))
    with pytest.raises(SceneError, match="no suffix"):
        check_output_path(tmp_path / "render", (".png",))
    with pytest.raises(SceneError, match="output folder '.*nope' does not exist"):
        check_output_path(tmp_path / "nope" / "r.png", (".png",))
    (tmp_path / "d.png").mkdir()
    with pytest.raises(SceneError, match="it is a folder"):
        check_output_path(tmp_path / "d.png", (".png",))
    assert os.listdir(tmp_path) == ["d.png"]  # validation writes nothing


# --------------------------------------------------------------------------- PNG


def test_png_rgb_round_trip_with_metadata_and_row_order(tmp_path):
    img = RNG.integers(0, 256, size=(6, 7, 3), dtype=np.uint8)
    img[0, :, :] = (255, 0, 0)  # top row red
    img[-1, :, :] = (0, 0, 255)  # bottom row blue
    path = tmp_path / "out.png"
    write_png(path, img, metadata={"Software": "spectrashade", "Scene": "patch.toml"})
    with Image.open(path) as im:
        assert im.format == "PNG" and im.mode == "RGB" and im.size == (7, 6)
        assert im.text["Software"] == "spectrashade" and im.text["Scene"] == "patch.toml"
        back = np.asarray(im)
        assert im.getpixel((0, 0)) == (255, 0, 0)  # (x, y) = (0, 0) is the top-left pixel
    np.testing.assert_array_equal(back, img)
    assert _leftovers(tmp_path) == []


def _idat(data: bytes) -> bytes:
    """The concatenated IDAT payloads of a PNG file (the zlib stream), read chunk by chunk."""
    import struct

    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, stream = 8, b""
    while pos < len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        if kind == b"IDAT":
            stream += data[pos + 8:pos + 8 + length]
        pos += 12 + length
    return stream


def test_png_at_the_compress_level_holds_colour_sciences_srgb_image(tmp_path):
    """The PNG is written at zlib level COMPRESS_LEVEL (its zlib header says a fast level,
    where Pillow's default level 6 says "default"), and Pillow decodes it to the same pixels
    as the file at Pillow's default level: colour-science's sRGB encoding of the float
    image, clipped, as 8-bit codes."""
    from engine.output.png import COMPRESS_LEVEL
    from spectra import display_map

    rgb = RNG.normal(0.4, 0.45, size=(96, 131, 3))
    rgb[10:40, 20:90] = 0.25  # flat areas, where the level changes the compressed bytes most
    expected = np.round(255 * colour.cctf_encoding(np.clip(rgb, 0, 1), function="sRGB"))
    write_png(tmp_path / "new.png", display_map(rgb, "srgb"))
    Image.fromarray(expected.astype(np.uint8)).save(tmp_path / "old.png", format="PNG")
    new, old = (tmp_path / "new.png").read_bytes(), (tmp_path / "old.png").read_bytes()
    assert new != old
    # zlib header FLEVEL (RFC 1950): 0 for level 1, 1 for levels 2-5, 2 for 6 (the default)
    assert COMPRESS_LEVEL in (1, 2, 3)
    assert _idat(new)[1] >> 6 == (0 if COMPRESS_LEVEL == 1 else 1) and _idat(old)[1] >> 6 == 2
    for path in ("new.png", "old.png"):
        with Image.open(tmp_path / path) as im:
            np.testing.assert_array_equal(np.asarray(im), expected.astype(np.uint8))


def _png_chunk_list(data: bytes) -> list[tuple[bytes, bytes]]:
    """(type, data) of every chunk of a PNG file, each chunk's CRC-32 checked."""
    import struct

    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, found = 8, []
    while pos < len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        (crc,) = struct.unpack(">I", data[pos + 8 + length:pos + 12 + length])
        assert crc == zlib.crc32(kind + body), kind
        found.append((kind, body))
        pos += 12 + length
    assert pos == len(data)
    return found


def test_png_layout_chunk_by_chunk(tmp_path):
    """The file is PNG's layout: IHDR (size, 8 bits, truecolour, no interlace), the colour
    chunks in the order given, tEXt for Latin-1 text and iTXt (UTF-8) otherwise, the image in
    IDAT chunks of at most IDAT_BYTES whose zlib stream holds every scanline with filter
    type FILTER, IEND; Pillow decodes the same pixels and text and verifies the CRCs."""
    import struct

    from engine.output.png import FILTER, IDAT_BYTES

    img = RNG.integers(0, 256, size=(700, 720, 3), dtype=np.uint8)  # noise: > 1 MiB of zlib
    gama = struct.pack(">I", 45455)
    path = tmp_path / "layout.png"
    write_png(path, img, metadata={"Software": "spectrashade", "Title": "Ljós – λ 550 nm"},
              chunks=[(b"gAMA", gama), (b"cICP", bytes([1, 13, 0, 1]))])
    found = _png_chunk_list(path.read_bytes())
    kinds = [kind for kind, _ in found]
    assert kinds[:5] == [b"IHDR", b"gAMA", b"cICP", b"tEXt", b"iTXt"] and kinds[-1] == b"IEND"
    assert found[0][1] == struct.pack(">IIBBBBB", 720, 700, 8, 2, 0, 0, 0)
    assert found[3][1] == b"Software\0spectrashade"
    assert found[4][1] == b"Title\0\0\0\0\0" + "Ljós – λ 550 nm".encode("utf-8")
    idat = [body for kind, body in found if kind == b"IDAT"]
    assert len(idat) == 2 and [len(body) for body in idat][0] == IDAT_BYTES
    assert kinds[5:-1] == [b"IDAT"] * 2
    scanlines = np.frombuffer(zlib.decompress(b"".join(idat)), np.uint8).reshape(700, 1 + 720 * 3)
    assert np.all(scanlines[:, 0] == FILTER)
    # filter 2 ("Up"): each byte minus the byte above, modulo 256; the first row as it is
    np.testing.assert_array_equal(np.cumsum(scanlines[:, 1:], axis=0, dtype=np.uint8),
                                  img.reshape(700, -1))
    with Image.open(path) as im:
        im.verify()
    with Image.open(path) as im:
        assert im.mode == "RGB" and im.text == {"Software": "spectrashade",
                                                "Title": "Ljós – λ 550 nm"}
        assert abs(im.info["gamma"] - 0.45455) < 1e-9
        np.testing.assert_array_equal(np.asarray(im), img)


def test_png_greyscale_round_trip(tmp_path):
    img = np.arange(4 * 64, dtype=np.uint8).reshape(4, 64)
    path = tmp_path / "grey.png"
    write_png(path, img)
    with Image.open(path) as im:
        assert im.mode == "L"
        np.testing.assert_array_equal(np.asarray(im), img)


def test_png_non_contiguous_input(tmp_path):
    img = RNG.integers(0, 256, size=(5, 8, 3), dtype=np.uint8)[:, ::2]
    write_png(tmp_path / "v.png", img)
    with Image.open(tmp_path / "v.png") as im:
        np.testing.assert_array_equal(np.asarray(im), img)


@pytest.mark.parametrize(
    "bad",
    [
        np.zeros((4, 4, 3), np.float32),
        np.zeros((4, 4, 3), np.uint16),
        np.zeros((4, 4, 4), np.uint8),
        np.zeros((4,), np.uint8),
        np.zeros((0, 4, 3), np.uint8),
    ],
)
def test_png_rejects_bad_arrays(tmp_path, bad):
    with pytest.raises(ValueError):
        write_png(tmp_path / "bad.png", bad)
    assert os.listdir(tmp_path) == []


def test_png_missing_folder(tmp_path):
    with pytest.raises(SceneError, match="does not exist"):
        write_png(tmp_path / "missing" / "a.png", np.zeros((2, 2), np.uint8))


# --------------------------------------------------------------------------- EXR


def test_chromaticity_constants_come_from_colour():
    srgb = colour.RGB_COLOURSPACES["sRGB"]
    expected = (*np.ravel(srgb.primaries), *np.ravel(srgb.whitepoint))
    assert exr.REC709_D65_CHROMATICITIES == pytest.approx(expected, abs=0)
    assert exr.XYZ_CHROMATICITIES == (1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1 / 3, 1 / 3)


def test_rgb_exr_float32_exact_round_trip(tmp_path):
    rgb = _hdr()
    path = tmp_path / "out.exr"
    assert exr.write_rgb_exr(path, rgb, attributes={"renderer": "spectrashade", "samples": 31,
                                                    "exposure": 0.5}) == 0
    channels, header = exr.read_exr(path)
    assert set(channels) == {"R", "G", "B"}
    for i, name in enumerate("RGB"):
        assert channels[name].dtype == np.float32 and channels[name].shape == (4, 5)
        np.testing.assert_array_equal(channels[name], rgb[..., i].astype(np.float32))
    assert channels["R"][0, 0] == np.float32(-0.25)  # out of gamut kept
    assert channels["B"][-1, -1] == np.float32(17.5)  # HDR kept
    srgb = colour.RGB_COLOURSPACES["sRGB"]
    expected = (*np.ravel(srgb.primaries), *np.ravel(srgb.whitepoint))
    assert tuple(header["chromaticities"]) == _f32(expected)  # stored as 8 float32
    assert header["compression"] == OpenEXR.ZIP_COMPRESSION
    assert header["renderer"] == "spectrashade" and header["samples"] == 31
    assert header["exposure"] == 0.5
    assert _leftovers(tmp_path) == []


def test_rgb_exr_half(tmp_path):
    rgb = _hdr()
    path = tmp_path / "half.exr"
    assert exr.write_rgb_exr(path, rgb, half=True) == 0
    channels, _ = exr.read_exr(path)
    for i, name in enumerate("RGB"):
        assert channels[name].dtype == np.float16
        # half keeps 11 significant bits: relative error <= 2^-11 (normal range)
        np.testing.assert_allclose(channels[name], rgb[..., i], rtol=2**-11, atol=2**-24)
    assert channels["R"][0, 0] == -0.25 and channels["B"][-1, -1] == 17.5


def test_half_clamps_beyond_65504_and_counts(tmp_path):
    rgb = np.ones((2, 3, 3))
    rgb[0, 0, 0] = 1e6
    rgb[1, 2, 2] = -70000.0
    rgb[0, 1, 1] = 65504.0  # exactly the largest half: not clamped
    path = tmp_path / "clamp.exr"
    assert exr.write_rgb_exr(path, rgb, half=True) == 2
    channels, _ = exr.read_exr(path)
    assert channels["R"][0, 0] == 65504.0
    assert channels["B"][1, 2] == -65504.0
    assert channels["G"][0, 1] == 65504.0
    assert all(np.isfinite(c).all() for c in channels.values())
    # float32 stores the same values exactly, nothing clamped
    assert exr.write_rgb_exr(tmp_path / "full.exr", rgb) == 0
    assert exr.read_exr(tmp_path / "full.exr")[0]["R"][0, 0] == 1e6


def test_xyz_exr(tmp_path):
    xyz = _hdr(3, 2)
    path = tmp_path / "xyz.exr"
    assert exr.write_xyz_exr(path, xyz.astype(np.float32)) == 0
    channels, header = exr.read_exr(path)
    assert set(channels) == {"X", "Y", "Z"}
    for i, name in enumerate("XYZ"):
        assert channels[name].dtype == np.float32
        np.testing.assert_array_equal(channels[name], xyz[..., i].astype(np.float32))
    assert tuple(header["chromaticities"]) == _f32((1, 0, 0, 1, 0, 0, 1 / 3, 1 / 3))
    assert exr.write_xyz_exr(tmp_path / "xyz16.exr", xyz, half=True) == 0
    assert exr.read_exr(tmp_path / "xyz16.exr")[0]["Y"].dtype == np.float16


def test_spectral_channel_name():
    assert exr.spectral_channel_name(555.0) == "S0.555,000000nm"
    assert exr.spectral_channel_name(449.5) == "S0.449,500000nm"
    assert exr.spectral_channel_name(np.float32(400)) == "S0.400,000000nm"
    with pytest.raises(ValueError):
        exr.spectral_channel_name(-1.0)


def test_spectral_exr_layout(tmp_path):
    wl = [400.0, 449.5, 700.0]
    spectrum = _hdr(4, 5, 3)
    preview = _hdr(4, 5, 3)
    path = tmp_path / "spec.exr"
    assert exr.write_spectral_exr(path, spectrum, wl, preview, attributes={"scene": "a.toml"}) == 0
    channels, header = exr.read_exr(path)
    names = ["S0.400,000000nm", "S0.449,500000nm", "S0.700,000000nm"]
    assert set(channels) == {"R", "G", "B", *names}
    for i, name in enumerate(names):
        assert channels[name].dtype == np.float32
        np.testing.assert_array_equal(channels[name], spectrum[..., i].astype(np.float32))
    for i, name in enumerate("RGB"):
        np.testing.assert_array_equal(channels[name], preview[..., i].astype(np.float32))
    assert header["spectralLayoutVersion"] == "1.0"
    assert header["emissiveUnits"] == "W.m^-2.sr^-1"
    srgb = colour.RGB_COLOURSPACES["sRGB"]
    assert tuple(header["chromaticities"]) == _f32((*np.ravel(srgb.primaries),
                                                    *np.ravel(srgb.whitepoint)))
    assert header["compression"] == OpenEXR.ZIP_COMPRESSION
    assert header["scene"] == "a.toml"


def test_spectral_exr_half_and_units(tmp_path):
    spectrum = _hdr(2, 2, 2)
    spectrum[0, 0, 1] = 1e5
    preview = np.zeros((2, 2, 3), np.float32)
    preview[1, 1, 0] = -1e5
    path = tmp_path / "spec16.exr"
    # scale=1.0: no rescaling, so the 1e5 sample is clamped (scale="auto" would avoid that)
    n = exr.write_spectral_exr(path, spectrum, [500, 600], preview, half=True, scale=1.0,
                               emissive_units="W.m^-2.sr^-1.nm^-1")
    assert n == 2
    channels, header = exr.read_exr(path)
    assert {c.dtype for c in channels.values()} == {np.dtype(np.float16)}
    assert channels["S0.600,000000nm"][0, 0] == 65504.0
    assert channels["R"][1, 1] == -65504.0
    assert header["emissiveUnits"] == "W.m^-2.sr^-1.nm^-1"


@pytest.mark.parametrize(
    "wl", [[400.0, 400.0, 700.0], [700.0, 550.0, 400.0], [400.0, 500.0], [[400.0, 500.0, 600.0]]]
)
def test_spectral_exr_rejects_bad_wavelengths(tmp_path, wl):
    with pytest.raises(ValueError):
        exr.write_spectral_exr(tmp_path / "s.exr", _hdr(2, 2, 3), wl, _hdr(2, 2, 3))
    assert os.listdir(tmp_path) == []


def test_spectral_exr_rejects_mismatched_preview(tmp_path):
    with pytest.raises(ValueError, match="pixels"):
        exr.write_spectral_exr(tmp_path / "s.exr", _hdr(2, 2, 3), [1, 2, 3], _hdr(3, 2, 3))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_exr_rejects_non_finite(tmp_path, bad):
    rgb = _hdr()
    rgb[2, 3, 1] = bad
    with pytest.raises(ValueError, match="NaN or infinite"):
        exr.write_rgb_exr(tmp_path / "nan.exr", rgb)
    with pytest.raises(ValueError, match="NaN or infinite"):
        exr.write_xyz_exr(tmp_path / "nan.exr", rgb, half=True)
    with pytest.raises(ValueError, match="NaN or infinite"):
        exr.write_spectral_exr(tmp_path / "nan.exr", rgb, [400, 500, 600], _hdr())
    assert os.listdir(tmp_path) == []


@pytest.mark.parametrize(
    "bad",
    [np.zeros((4, 5, 3), np.uint8), np.zeros((4, 5), np.float32), np.zeros((4, 5, 4), np.float32)],
)
def test_exr_rejects_bad_arrays(tmp_path, bad):
    with pytest.raises(ValueError):
        exr.write_rgb_exr(tmp_path / "bad.exr", bad)


@pytest.mark.parametrize(
    "attributes",
    [{"compression": "none"}, {"chromaticities": "x"}, {"big": 2**40}, {"flag": True},
     {"inf": float("inf")}, {"list": [1, 2]}],
)
def test_exr_rejects_bad_attributes(tmp_path, attributes):
    with pytest.raises(ValueError):
        exr.write_rgb_exr(tmp_path / "a.exr", _hdr(), attributes=attributes)


def test_exr_failed_write_keeps_previous_file(tmp_path, monkeypatch):
    path = tmp_path / "out.exr"
    exr.write_rgb_exr(path, _hdr())
    before = path.read_bytes()

    class Exploding:
        def __init__(self, header, channels):
            pass

        def write(self, tmp):
            with open(tmp, "wb") as f:
                f.write(b"partial")
            raise RuntimeError("write failed")

    monkeypatch.setattr(exr.OpenEXR, "File", Exploding)
    with pytest.raises(RuntimeError, match="write failed"):
        exr.write_rgb_exr(path, _hdr())
    assert path.read_bytes() == before
    assert _leftovers(tmp_path) == []


def test_exr_missing_folder(tmp_path):
    with pytest.raises(SceneError, match="output folder '.*missing' does not exist"):
        exr.write_spectral_exr(tmp_path / "missing" / "s.exr", _hdr(2, 2, 1), [555], _hdr(2, 2))


@pytest.mark.skipif(not hasattr(os, "geteuid") or os.geteuid() == 0,
                    reason="root ignores permission bits")
def test_atomic_write_real_read_only_folder(tmp_path):
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        with pytest.raises(SceneError, match="permission denied"):
            atomic_write(folder / "out.png", lambda tmp: None)
    finally:
        folder.chmod(0o755)


def test_output_gets_ordinary_permissions(tmp_path):
    # The temp file must not keep a private 0o600 mode through the rename.
    umask = os.umask(0o022)
    os.umask(umask)
    write_png(tmp_path / "p.png", np.zeros((2, 2), np.uint8))
    assert (tmp_path / "p.png").stat().st_mode & 0o777 == 0o666 & ~umask


def test_png_and_atomic_do_not_import_openexr():
    import subprocess
    import sys

    code = "import sys, engine.output.png, engine.output.atomic; print('OpenEXR' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    assert out.stdout.strip() == "False", out.stderr


# --------------------------------------------------------------------------- half precision

HALF_TINY = float(np.finfo(np.float16).tiny)  # 2**-14, the smallest normal half


def _half_losses(values):
    """(underflow, subnormal) of storing ``values`` as half, by numpy's own conversion."""
    v = np.asarray(values, dtype=np.float64)
    with np.errstate(over="ignore"):
        h = v.astype(np.float16).astype(np.float64)
    return (int(np.count_nonzero((h == 0) & (v != 0))),
            int(np.count_nonzero((h != 0) & (np.abs(h) < HALF_TINY))))


def _radiance_like(h=24, w=30, n=31, seed=7):
    """Spectral radiances of an ordinary render, W.m^-2.sr^-1.nm^-1: about 2e-8 to 3e-5 (below
    half's normal range), with exact zeros for the background."""
    rng = np.random.default_rng(seed)
    shape = np.exp(-((np.arange(n) - n / 2) / (n / 3)) ** 2)
    a = rng.uniform(1e-3, 1.0, (h, w, 1)) * 3e-5 * shape
    a[:4] = 0.0
    return a.astype(np.float32)


def test_half_spectral_exr_is_scaled_into_the_normal_range_and_read_back(tmp_path):
    spectrum = _radiance_like()
    assert spectrum[spectrum > 0].max() < HALF_TINY  # all of it would be subnormal or 0
    underflow_as_is, subnormal_as_is = _half_losses(spectrum)
    assert subnormal_as_is > 0.9 * np.count_nonzero(spectrum)
    wl = np.linspace(405, 695, spectrum.shape[2])
    preview = np.full(spectrum.shape[:2] + (3,), 0.5, np.float32)
    path = tmp_path / "s16.exr"
    stats = exr.write_spectral_exr(path, spectrum, wl, preview, half=True)
    # the factor: the power of two that puts the largest value in [2**14, 2**15)
    exponent = 15 - math.frexp(float(spectrum.max()))[1]
    assert stats.scale == 2.0**exponent and stats == 0
    assert stats.underflow == 0 and stats.subnormal == 0
    assert any("2^%d" % exponent in n and "spectralScale" in n for n in stats.notes)
    channels, header = exr.read_exr(path)
    assert header[exr.SPECTRAL_SCALE_ATTRIBUTE] == 2.0**exponent
    stored = np.stack([channels[exr.spectral_channel_name(x)] for x in wl], -1)
    assert stored.dtype == np.float16
    assert 2**14 <= float(stored.max()) < 2**15
    np.testing.assert_array_equal(stored, (spectrum.astype(np.float64) * 2.0**exponent).astype(np.float16))
    back, wavelengths, rgb, _ = exr.read_spectral_exr(path)
    np.testing.assert_allclose(wavelengths, wl, rtol=0, atol=5e-7)   # names hold 6 decimals
    assert back.dtype == np.float32 and back.shape == spectrum.shape
    nz = spectrum > 0
    rel = np.abs(back[nz].astype(np.float64) - spectrum[nz]) / spectrum[nz]
    assert rel.max() <= 2.0**-11             # half rounding of a normal number, no worse
    assert np.all(back[~nz] == 0)
    np.testing.assert_array_equal(rgb, preview)  # previews are never scaled


def test_half_spectral_exr_from_half_input(tmp_path):
    spectrum = _radiance_like(h=8, w=4, n=3) * np.float32(100)   # normal float16 values...
    spectrum = spectrum.astype(np.float16)                       # ...and subnormal ones
    assert 0 < spectrum[spectrum > 0].min() < HALF_TINY < spectrum.max()
    stats = exr.write_spectral_exr(tmp_path / "h.exr", spectrum, [450, 550, 650],
                                   np.zeros((8, 4, 3), np.float16), half=True)
    assert stats.scale > 1
    back = exr.read_spectral_exr(tmp_path / "h.exr")[0]
    np.testing.assert_array_equal(back, spectrum.astype(np.float32))   # exact: powers of two


def test_half_spectral_exr_counts_what_even_scaling_cannot_keep(tmp_path):
    spectrum = _radiance_like(h=8, w=9, n=5).astype(np.float64)
    spectrum[5, 0, :] = [1e-20, 3e-14, 1e-12, 1e-11, 2e-13]   # 1e9 below the largest value
    path = tmp_path / "wide.exr"
    stats = exr.write_spectral_exr(path, spectrum, [450, 500, 550, 600, 650],
                                   np.zeros((8, 9, 3)), half=True)
    expected = _half_losses(spectrum * stats.scale)
    assert (stats.underflow, stats.subnormal) == expected
    assert expected[0] > 0 and expected[1] > 0
    assert any(f"{expected[0]} stored as 0, {expected[1]} as subnormals" in n for n in stats.notes)
    back = exr.read_spectral_exr(path)[0]
    np.testing.assert_array_equal(back[5, 0, 0], 0.0)          # lost, and said so


def test_half_spectral_exr_scales_down_rather_than_clamp(tmp_path):
    spectrum = np.full((2, 3, 2), 1.0)
    spectrum[0, 0, 1] = 2.0e5                                  # beyond 65504
    stats = exr.write_spectral_exr(tmp_path / "b.exr", spectrum, [500, 600], np.zeros((2, 3, 3)),
                                   half=True)
    assert stats.scale == 2.0**-3 and stats.clamped == 0       # 2e5 / 8 = 25000
    back = exr.read_spectral_exr(tmp_path / "b.exr")[0]
    np.testing.assert_allclose(back, spectrum, rtol=2.0**-11)


def test_spectral_exr_scale_is_one_when_nothing_is_lost(tmp_path):
    spectrum = np.linspace(0.01, 100.0, 2 * 3 * 4).reshape(2, 3, 4)   # all normal halves
    spectrum[0, 0, 0] = 0.0
    for half in (True, False):
        stats = exr.write_spectral_exr(tmp_path / "n.exr", spectrum, [1, 2, 3, 4],
                                       np.zeros((2, 3, 3)), half=half)
        assert stats.scale == 1.0 and stats.lost == 0 and stats.notes == ()
        assert exr.read_exr(tmp_path / "n.exr")[1][exr.SPECTRAL_SCALE_ATTRIBUTE] == 1.0
    # float32 is never scaled, however small the values
    stats = exr.write_spectral_exr(tmp_path / "f.exr", _radiance_like(), np.arange(31) + 400.0,
                                   np.zeros((24, 30, 3)))
    assert stats.scale == 1.0 and stats.lost == 0


def test_choose_half_scale_edges():
    assert exr.choose_half_scale(np.zeros((2, 2, 1))) == 1.0
    assert exr.choose_half_scale(np.full((1, 1, 1), HALF_TINY)) == 1.0       # smallest normal
    assert exr.choose_half_scale(np.full((1, 1, 1), 65504.0)) == 1.0
    assert exr.choose_half_scale(np.full((1, 1, 1), 2.0**-20)) == 2.0**34    # -> 2**14
    assert exr.choose_half_scale(np.full((1, 1, 1), -3e-6)) == 2.0**33       # sign ignored
    # a range too wide for any factor to help: 1e-12 .. 6e4 loses as much either way
    a = np.array([1e-12, 6e4]).reshape(1, 1, 2)
    assert exr.choose_half_scale(a) == 1.0


@pytest.mark.parametrize("writer", [exr.write_rgb_exr, exr.write_xyz_exr])
def test_half_rgb_and_xyz_of_a_dim_image_count_their_losses(tmp_path, writer):
    rng = np.random.default_rng(3)
    dim = rng.uniform(0.0, 2e-4, (6, 7, 3)) * rng.choice([1.0, 1e-4], (6, 7, 3))
    dim[0, 0] = [2.0**-25, np.nextafter(2.0**-25, 1.0), 2.0**-14 - 2.0**-25]  # rounding edges
    path = tmp_path / "dim.exr"
    stats = writer(path, dim, half=True)
    underflow, subnormal = _half_losses(dim)
    assert (stats.underflow, stats.subnormal, stats.clamped) == (underflow, subnormal, 0)
    assert underflow > 0 and subnormal > 0 and stats.values == dim.size and stats.scale == 1.0
    (note,) = stats.notes
    assert f"{underflow + subnormal} of {dim.size} values below the half normal range" in note
    assert f"{underflow} stored as 0, {subnormal} as subnormals" in note
    channels, _ = exr.read_exr(path)
    names = "RGB" if writer is exr.write_rgb_exr else "XYZ"
    for i, c in enumerate(names):   # not scaled: the stored values are plain half roundings
        np.testing.assert_array_equal(channels[c], dim[..., i].astype(np.float16))
    # float32 keeps them all
    assert writer(tmp_path / "dim32.exr", dim).lost == 0


def test_float32_from_float64_counts_values_below_float32_range(tmp_path):
    a = np.full((1, 2, 3), 0.5)
    a[0, 0] = [1e-40, 1e-46, 1e-30]            # subnormal float32, 0 in float32, normal
    stats = exr.write_rgb_exr(tmp_path / "t.exr", a)
    assert (stats.underflow, stats.subnormal) == (1, 1)
    ch = exr.read_exr(tmp_path / "t.exr")[0]
    assert ch["R"][0, 0] == np.float32(1e-40) and ch["G"][0, 0] == 0


@pytest.mark.parametrize("scale", [3.0, 0.0, -2.0, float("nan"), 2.0**200, "big"])
def test_spectral_exr_rejects_bad_scale(tmp_path, scale):
    with pytest.raises(ValueError, match="scale"):
        exr.write_spectral_exr(tmp_path / "s.exr", _hdr(2, 2, 1), [555], _hdr(2, 2), scale=scale)
    assert os.listdir(tmp_path) == []


def test_spectral_scale_is_reserved(tmp_path):
    with pytest.raises(ValueError, match="spectralScale"):
        exr.write_spectral_exr(tmp_path / "s.exr", _hdr(2, 2, 1), [555], _hdr(2, 2),
                               attributes={"spectralScale": 2.0})


def test_read_spectral_exr_sorts_channels_and_needs_spectral_channels(tmp_path):
    wl = [700.0, 400.0, 555.5]
    planes = {exr.spectral_channel_name(w): np.full((2, 2), w, np.float32) for w in wl}
    OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage},
                 planes).write(str(tmp_path / "foreign.exr"))
    spectrum, wavelengths, rgb, _ = exr.read_spectral_exr(tmp_path / "foreign.exr")
    np.testing.assert_array_equal(wavelengths, sorted(wl))
    np.testing.assert_array_equal(spectrum[0, 0], sorted(wl))      # no spectralScale: 1
    assert rgb is None
    exr.write_rgb_exr(tmp_path / "rgb.exr", _hdr())
    with pytest.raises(ValueError, match="no spectral channels"):
        exr.read_spectral_exr(tmp_path / "rgb.exr")


# --------------------------------------------------------------------------- display image


def _spheres_result(**overrides):
    """A small render of the demo, with render overrides applied and output overrides made the
    result's own output settings."""
    import dataclasses
    from pathlib import Path

    from engine import load_scene, render
    from engine.rendering import OUTPUT_OPTIONS

    scene = load_scene(Path(__file__).resolve().parents[1] / "data" / "scenes" / "spheres.toml")
    output = {k: v for k, v in overrides.items() if k in OUTPUT_OPTIONS}
    result = render(scene, width=40, height=30,
                    **{k: v for k, v in overrides.items() if k not in OUTPUT_OPTIONS})
    return dataclasses.replace(result, output=dataclasses.replace(result.output, **output))


@pytest.mark.parametrize("overrides", [{}, {"display": "gamma", "gamma": 1.8, "exposure": 3.0},
                                       {"display": "log", "log_min": 0.01}, {"mode": "rgb"}],
                         ids=["srgb", "gamma-exposed", "log", "rgb-mode"])
def test_display_image_is_what_the_png_holds(tmp_path, overrides):
    from engine.output import display_image, save_result

    result = _spheres_result(**overrides)
    image = display_image(result)
    assert image.shape == (30, 40, 3) and image.dtype == np.uint8
    np.testing.assert_array_equal(result.display_image(), image)
    save_result(result, tmp_path / "out.png")
    with Image.open(tmp_path / "out.png") as im:
        assert im.mode == "RGB"
        written = np.asarray(im)
    np.testing.assert_array_equal(image, written)
    import io

    with Image.open(io.BytesIO(result._repr_png_())) as im:
        assert im.format == "PNG" and im.mode == "RGB"
        np.testing.assert_array_equal(np.asarray(im), image)
    s = result.output
    if s.display == "srgb":
        # colour-science's sRGB encoding of the exposed, clipped linear values
        expected = np.round(255 * colour.cctf_encoding(np.clip(result.rgb.astype(np.float64) * s.exposure,
                                                               0, 1), function="sRGB"))
        np.testing.assert_array_equal(image, expected.astype(np.uint8))
    elif s.display == "gamma":
        expected = np.round(255 * np.clip(result.rgb.astype(np.float64) * 3.0, 0, 1) ** (1 / 1.8))
        np.testing.assert_array_equal(image, expected.astype(np.uint8))
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 50   # a real picture, not a flat fill
