"""Textures (issue 15): decoding, mipmaps, the lookup convention, and textured renders checked
against ray casting, colour-science and the equivalent ``{ rgb }`` materials.

Independent references: pixel centres are cast against the plane in numpy (the camera
written out from its definition), texel colours come from Pillow's bytes through
colour-science's sRGB decoding and matrix, spectral texels are integrated with
``colour.sd_to_XYZ``.
"""

from __future__ import annotations

import struct
import zlib

import colour
import numpy as np
import pytest
from PIL import Image

from conftest import SHAPE, cmfs_aligned, illuminant_aligned, patch_aligned, top_camera
from engine import scene_from_dict
from engine.errors import SceneError
from engine.rendering import render
from engine.textures import decode_srgb_image, downsample, mip_chain

CHECK_A = (200, 40, 40)
CHECK_B = (30, 120, 220)
N_TEXELS = 8


def checker_png(path, n=N_TEXELS, a=CHECK_A, b=CHECK_B, square=1):
    """An n × n checkerboard of squares of ``square`` texels, A at the top-left."""
    image = np.zeros((n, n, 3), np.uint8)
    rows, cols = np.indices((n, n)) // square
    image[(rows + cols) % 2 == 0] = a
    image[(rows + cols) % 2 == 1] = b
    Image.fromarray(image).save(path)
    return image


def linear(encoded_8bit) -> np.ndarray:
    return colour.cctf_decoding(np.asarray(encoded_8bit, dtype=np.float64) / 255.0, function="sRGB")


def plane_scene(folder, kd, *, camera=None, size=2.0, ambient=0.0, light=True, width=160,
                height=120, shading="phong", ks=0.0, light_spectrum="D65", **render):
    data = {
        "render": {"width": width, "height": height, "samples": 31, **render},
        "camera": camera or {"eye": [0.3, 1.6, 2.1], "target": [0.0, 0.0, -0.1], "fov": 50.0},
        "ambient": {"spectrum": "D65", "intensity": ambient},
        "light": [{"type": "directional", "direction": [0.0, -1.0, 0.0], "spectrum": light_spectrum,
                   "intensity": 1.0}] if light else [],
        "material": {"m": {"kd": kd, "ks": ks, "shininess": 8.0}},
        "object": [{"mesh": "plane", "params": {"size": size}, "material": "m",
                    "shading": shading}],
    }
    return scene_from_dict(data, base_dir=folder, source="textured plane")


def cast_plane(camera: dict, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """World points (H, W, 3) where the pixel centres' rays meet y = 0, and whether they do
    (t > 0): the perspective camera written out from its definition."""
    eye = np.asarray(camera["eye"], float)
    forward = np.asarray(camera["target"], float) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    tan = np.tan(np.radians(camera["fov"]) / 2)
    x = (2 * (np.arange(width) + 0.5) / width - 1) * tan * width / height
    y = (1 - 2 * (np.arange(height) + 0.5) / height) * tan
    d = forward + x[None, :, None] * right + y[:, None, None] * up
    t = -eye[1] / d[..., 1]
    return eye + t[..., None] * d, t > 0


# ------------------------------------------------------------------------- decoding, mipmaps

def _png16(rgb16: np.ndarray, filters: list[int]) -> bytes:
    """A 16-bit RGB PNG with the given filter type per row (0 none, 1 sub, 2 up, 4 Paeth),
    encoded here from the PNG specification."""
    h, w, _ = rgb16.shape
    rows = [rgb16[i].astype(">u2").tobytes() for i in range(h)]
    bpp = 6
    out = b""
    prev = bytes(len(rows[0]))
    for raw, f in zip(rows, filters):
        enc = bytearray(len(raw))
        for x in range(len(raw)):
            a = raw[x - bpp] if x >= bpp else 0
            b = prev[x]
            c = prev[x - bpp] if x >= bpp else 0
            if f == 1:
                pred = a
            elif f == 2:
                pred = b
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
            else:
                pred = 0
            enc[x] = (raw[x] - pred) % 256
        out += bytes([f]) + bytes(enc)
        prev = raw

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(out)) + chunk(b"IEND", b""))


def test_16_bit_png_keeps_16_bits(tmp_path):
    values = np.random.default_rng(3).integers(0, 65536, (4, 5, 3)).astype(np.uint16)
    path = tmp_path / "deep.png"
    path.write_bytes(_png16(values, [0, 1, 2, 4]))
    decoded = decode_srgb_image(path, where="test")
    expected = colour.cctf_decoding(values / 65535.0, function="sRGB")
    np.testing.assert_allclose(decoded, expected, rtol=0, atol=1e-12)


def test_8_bit_png_and_jpeg_decode_to_linear_srgb(tmp_path):
    image = checker_png(tmp_path / "c.png")
    np.testing.assert_allclose(decode_srgb_image(tmp_path / "c.png", where="t"), linear(image),
                               atol=1e-12)
    Image.fromarray(np.full((8, 8, 3), 128, np.uint8)).save(tmp_path / "g.jpg", quality=100)
    jpeg = decode_srgb_image(tmp_path / "g.jpg", where="t")
    assert np.allclose(jpeg, linear(128), atol=2e-3)  # JPEG of a flat grey: within a level


def test_mip_levels_are_area_averages():
    rng = np.random.default_rng(0)
    image = rng.random((6, 4, 3))
    half = downsample(image)
    np.testing.assert_allclose(half, image.reshape(3, 2, 2, 2, 3).mean(axis=(1, 3)), atol=1e-15)
    odd = rng.random((3, 1, 2))
    np.testing.assert_allclose(downsample(odd)[0, 0], odd.mean(axis=(0, 1)), atol=1e-15)
    levels = mip_chain(image)
    assert [lv.shape[:2] for lv in levels] == [(6, 4), (3, 2), (1, 1)]
    np.testing.assert_allclose(levels[-1][0, 0], image.mean(axis=(0, 1)), rtol=1e-6)


# ------------------------------------------------------------------------- renders

@pytest.mark.parametrize("shading", ["phong", "flat", "gouraud"])
def test_checkerboard_texel_edges_at_their_projected_positions(tmp_path, shading):
    """Nearest filtering: every pixel shows the texel its centre's ray meets (ray cast in
    numpy); pixels within 1e-6 texel of an edge are not judged. So each texel edge is where
    it projects, to within half a pixel, and the UVs are interpolated perspective-correctly
    (the plane is two triangles). Flat and Gouraud faces show their texture too."""
    checker_png(tmp_path / "c.png")
    scene = plane_scene(tmp_path, {"texture": "c.png", "filter": "nearest"}, ambient=1.0,
                        light=False, shading=shading)
    result = render(scene)
    cam = {"eye": [0.3, 1.6, 2.1], "target": [0.0, 0.0, -0.1], "fov": 50.0}
    points, ahead = cast_plane(cam, 160, 120)
    u = (points[..., 0] + 1.0) / 2.0
    v = (1.0 - points[..., 2]) / 2.0
    inside = ahead & (u > 0) & (u < 1) & (v > 0) & (v < 1)
    col, row = u * N_TEXELS, (1 - v) * N_TEXELS
    clear = (np.abs(col - np.round(col)) > 1e-6) & (np.abs(row - np.round(row)) > 1e-6)
    expected_a = ((np.floor(col) + np.floor(row)) % 2 == 0)
    # classify rendered pixels by their red/blue ratio (A is red, B blue)
    rgb = result.rgb
    shows_a = rgb[..., 0] > rgb[..., 2]
    judged = inside & clear
    assert judged.sum() > 5000
    assert np.array_equal(result.mask[judged], np.ones(judged.sum(), bool))
    assert np.count_nonzero(shows_a[judged] != expected_a[judged]) == 0
    # coverage: the plane's outline is where it projects too
    assert np.count_nonzero(result.mask & ~inside & (np.abs(u - 0.5) < 0.499)
                            & (np.abs(v - 0.5) < 0.499)) == 0


def test_texel_colours_under_d65_match_their_srgb(tmp_path):
    """Spectral mode, lit head-on by D65 of Y = 1: each texel's XYZ is within ΔE2000 0.5 of
    the XYZ of its sRGB (colour-science), for saturated and neutral colours."""
    colours = np.array([[200, 40, 40], [30, 120, 220], [240, 200, 30], [60, 160, 70],
                        [128, 128, 128], [250, 250, 250], [20, 20, 20], [150, 60, 160]], np.uint8)
    Image.fromarray(colours.reshape(2, 4, 3)).save(tmp_path / "p.png")
    scene = plane_scene(tmp_path, {"texture": "p.png", "filter": "nearest"},
                        camera=top_camera(2.0), width=40, height=40, mode="spectral")
    result = render(scene)
    white = colour.xy_to_XYZ(colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"])
    for r in range(2):      # texel row r: image rows 20r..20r+19 (v = 1 at the top, world −z)
        for c in range(4):  # texel column c: image columns 10c..10c+9
            got = result.xyz[10 + 20 * r, 5 + 10 * c].astype(np.float64)
            want = colour.sRGB_to_XYZ(colours[4 * r + c] / 255.0, apply_cctf_decoding=True)
            lab = colour.XYZ_to_Lab(np.array([got, want]), colour.XYZ_to_xy(white))
            assert colour.delta_E(lab[0], lab[1], method="CIE 2000") < 0.5, (r, c)


@pytest.mark.parametrize("mode", ["spectral", "rgb", "exact"])
@pytest.mark.parametrize("shading", ["phong", "flat", "gouraud"])
def test_flat_texture_equals_the_rgb_material(tmp_path, mode, shading):
    """A one-colour texture (kd, and ka by default) renders like ``{ rgb = [...] }`` of its
    linear colour, up to float rounding; with a specular texture too."""
    Image.fromarray(np.full((4, 4, 3), (180, 90, 30), np.uint8)).save(tmp_path / "f.png")
    Image.fromarray(np.full((2, 2, 3), (90, 140, 200), np.uint8)).save(tmp_path / "s.png")
    rgb = [float(x) for x in linear([180, 90, 30])]
    rgb_s = [float(x) for x in linear([90, 140, 200])]
    keys = dict(mode=mode, ambient=0.3, shading=shading, width=48, height=36)
    cam = {"eye": [0.4, 1.2, 1.8], "target": [0.0, 0.0, 0.0], "fov": 60.0}
    textured = render(plane_scene(tmp_path, {"texture": "f.png"}, camera=cam,
                                  ks={"texture": "s.png"}, **keys))
    plain = render(plane_scene(tmp_path, {"rgb": rgb}, camera=cam, ks={"rgb": rgb_s}, **keys))
    assert textured.mask.sum() > 500
    scale = float(np.abs(plain.rgb).max())
    np.testing.assert_allclose(textured.rgb, plain.rgb, rtol=0, atol=2e-6 * scale)
    np.testing.assert_allclose(textured.xyz, plain.xyz, rtol=0, atol=2e-6 * scale)


@pytest.mark.parametrize("mode", ["spectral", "rgb"])
def test_three_textures_on_many_faces_equal_the_rgb_material(tmp_path, mode):
    """ka, kd and ks each with a one-colour texture of its own, on a plane of 512 faces lit by
    two point lights: the pass that takes a row's pixels of one material a run at a time
    (runs across faces, a texel for each term, Q summed over the lights) renders like
    ``{ rgb = [...] }`` of the texels' linear colours."""
    colours = {"a": (40, 200, 90), "d": (180, 90, 30), "s": (90, 140, 200)}
    for name, c in colours.items():
        Image.fromarray(np.full((4, 4, 3), c, np.uint8)).save(tmp_path / f"{name}.png")

    def scene(coefficient):
        data = {
            "render": {"width": 64, "height": 48, "samples": 31, "mode": mode},
            "camera": {"eye": [0.4, 1.2, 1.8], "target": [0.0, 0.0, 0.0], "fov": 60.0},
            "ambient": {"spectrum": "D65", "intensity": 0.3},
            "light": [{"type": "point", "position": [0.5, 1.0, 0.5], "spectrum": "D65",
                       "intensity": 2.0},
                      {"type": "point", "position": [-0.7, 0.6, -0.2], "spectrum": "A",
                       "intensity": 1.0}],
            "material": {"m": {"ka": coefficient("a"), "kd": coefficient("d"),
                               "ks": coefficient("s"), "shininess": 8.0}},
            "object": [{"mesh": "plane", "params": {"size": 2.0, "subdivisions": 16},
                        "material": "m"}],
        }
        return scene_from_dict(data, base_dir=tmp_path, source="three textures")

    textured = render(scene(lambda n: {"texture": f"{n}.png"}))
    plain = render(scene(lambda n: {"rgb": [float(x) for x in linear(colours[n])]}))
    assert textured.mask.sum() > 1000
    scale = float(np.abs(plain.rgb).max())
    np.testing.assert_allclose(textured.rgb, plain.rgb, rtol=0, atol=2e-6 * scale)
    np.testing.assert_allclose(textured.xyz, plain.xyz, rtol=0, atol=2e-6 * scale)


def test_spectral_output_of_a_textured_render_integrates_to_its_xyz(tmp_path):
    """With the per-pixel spectrum kept (N = 31 samples + XYZ channels), the spectrum of a
    textured pixel integrates (the sampling's XYZ weights) to the XYZ the render reports."""
    checker_png(tmp_path / "c.png")
    result = render(plane_scene(tmp_path, {"texture": "c.png"}, ambient=0.2, ks=0.3, width=48,
                                height=36), spectrum=True)
    xyz = result.sampling.to_xyz(result.spectrum.astype(np.float64))
    np.testing.assert_allclose(xyz, result.xyz, rtol=0, atol=2e-6 * float(result.xyz.max()))
    assert result.mask.sum() > 500


@pytest.mark.parametrize("kind", ["rgb", "spectral"])
def test_flat_texture_over_another_wavelength_range(tmp_path, kind):
    """Over [render] wavelengths = [380, 780] a one-colour texture still renders like the
    material of its colour (the basis and the spectral texel are taken over the range)."""
    from engine.output.exr import write_spectral_exr

    if kind == "rgb":
        Image.fromarray(np.full((2, 2, 3), (180, 90, 30), np.uint8)).save(tmp_path / "f.png")
        tex, plain_kd = {"texture": "f.png"}, {"rgb": [float(x) for x in linear([180, 90, 30])]}
    else:
        values = patch_aligned("orange").values.astype(np.float32)
        write_spectral_exr(tmp_path / "f.exr", values.reshape(1, 1, 301), np.arange(400.0, 701.0),
                           np.zeros((1, 1, 3), np.float32))
        # the texel's end values held beyond 400–700 nm, as the table's would be
        wl = list(range(380, 781))
        held = np.interp(np.arange(380.0, 781.0), np.arange(400.0, 701.0), values)
        tex, plain_kd = {"texture": "f.exr"}, {"wavelengths": wl, "values": [float(v) for v in held]}
    keys = dict(ambient=0.2, width=40, height=30, ks=0.3, wavelengths=[380, 780])
    textured = render(plane_scene(tmp_path, tex, **keys))
    plain = render(plane_scene(tmp_path, plain_kd, **keys))
    assert textured.mask.sum() > 300
    scale = float(np.abs(plain.xyz).max())
    np.testing.assert_allclose(textured.xyz, plain.xyz, rtol=0, atol=2e-6 * scale)


def test_tint_multiplies_the_texels(tmp_path):
    Image.fromarray(np.full((2, 2, 3), (200, 200, 200), np.uint8)).save(tmp_path / "w.png")
    tint = [0.5, 0.8, 0.25]
    texel = linear(200)
    keys = dict(mode="rgb", ambient=0.2, width=32, height=24)
    textured = render(plane_scene(tmp_path, {"texture": "w.png", "tint": tint}, **keys))
    plain = render(plane_scene(tmp_path, {"rgb": [texel * t for t in tint]}, **keys))
    np.testing.assert_allclose(textured.rgb, plain.rgb, atol=2e-6)


TRILINEAR_CAMERA = {"eye": [0.0, 0.5, 0.0], "target": [0.0, 0.1, -10.0], "fov": 50.0}


def receding_checker(folder, filt, camera, width, height):
    """An endless-looking ground (400 × 400, the checker repeated 50 times per side: squares of
    0.5) lit by ambient light only, in RGB mode: each pixel is its filtered texel colour."""
    tex = {"texture": "c.png", "filter": filt, "scale": [50.0, 50.0]}
    return plane_scene(folder, tex, camera=camera, size=400.0, ambient=1.0, light=False,
                       width=width, height=height, mode="rgb")


def test_trilinear_converges_to_the_mean_far_away(tmp_path):
    """A checkerboard receding to the horizon, ambient light only (each pixel is its filtered
    texel colour): far away trilinear filtering gives the mean colour of the two texels
    (within 2 % per channel), where bilinear filtering aliases (moiré)."""
    checker_png(tmp_path / "c.png", n=64, square=8)
    cam, width, height = TRILINEAR_CAMERA, 320, 180
    results = {}
    for filt in ("bilinear", "trilinear"):
        scene = receding_checker(tmp_path, filt, cam, width, height)
        results[filt] = render(scene).rgb.astype(np.float64)
    mean = 0.5 * (linear(CHECK_A) + linear(CHECK_B))
    points, ahead = cast_plane(cam, width, height)
    distance = np.where(ahead, np.hypot(points[..., 0], points[..., 2]), np.inf)
    far = (distance > 20) & (distance < 150)  # squares of 0.5: many per pixel there
    assert far.sum() > 1000
    tri = results["trilinear"][far]
    bil = results["bilinear"][far]
    assert np.all(np.abs(tri - mean) <= 0.02 * mean.max())
    assert np.abs(bil - mean).max() > 0.2 * mean.max()  # aliasing without mipmaps
    near = ahead & (distance < 2.0)  # magnified (a texel over several pixels): level 0 only
    assert near.sum() > 1000
    np.testing.assert_allclose(results["trilinear"][near], results["bilinear"][near], atol=1e-6)


def test_wrap_modes(tmp_path):
    """A 2 × 1 texture (black, white) seen head-on with u over [−1, 2] (scale 3, offset −1),
    nearest filtering: repeat, clamp and mirror give the texel each u maps to."""
    Image.fromarray(np.array([[[0, 0, 0], [255, 255, 255]]], np.uint8)).save(tmp_path / "bw.png")
    width = 120
    for wrap, pattern in (("repeat", [0, 1, 0, 1, 0, 1]), ("clamp", [0, 0, 0, 1, 1, 1]),
                          ("mirror", [1, 0, 0, 1, 1, 0])):
        tex = {"texture": "bw.png", "filter": "nearest", "wrap": wrap, "scale": [3.0, 1.0],
               "offset": [-1.0, 0.0]}
        scene = plane_scene(tmp_path, tex, camera=top_camera(2.0), width=width, height=4,
                            ambient=1.0, light=False, mode="rgb")
        scene.camera.height = 2.0 * 4 / width  # a strip of 2 world units across
        row = render(scene).rgb[2, :, 1]
        # u = (x + 1)/2, s = 3u − 1: six half-texel intervals of 20 pixels each
        got = [int(row[10 + 20 * k] > 0.5) for k in range(6)]
        assert got == pattern, wrap


@pytest.mark.parametrize("mode", ["rgb", "spectral"])
def test_repeated_power_of_two_texture_equals_its_tiles_clamped(tmp_path, mode):
    """Bilinear, ``repeat`` and power-of-two sides take their own tap loop
    (``texturing._repeat_taps``): an 8 × 4 random texture repeated 2 × 2 over the plane
    renders bitwise like the 16 × 8 image of its four tiles, clamped and scaled 1 × 1 (the
    general per-point taps, same s·w), away from the plane's border, where clamp and repeat
    differ; and a 6 × 4 texture (not a power of two) repeated likewise equals its tiles too."""
    rng = np.random.default_rng(5)
    for name, (h, w) in (("pow2", (4, 8)), ("odd", (4, 6))):
        image = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        Image.fromarray(image).save(tmp_path / f"{name}.png")
        Image.fromarray(np.tile(image, (2, 2, 1))).save(tmp_path / f"{name}_tiles.png")
        renders = []
        for texture in ({"texture": f"{name}.png", "filter": "bilinear", "wrap": "repeat",
                         "scale": [2.0, 2.0]},
                        {"texture": f"{name}_tiles.png", "filter": "bilinear", "wrap": "clamp"}):
            scene = plane_scene(tmp_path, texture, camera=top_camera(2.0), width=64, height=64,
                                ambient=0.3, mode=mode)
            renders.append(render(scene))
        inner = (slice(5, -5), slice(5, -5))  # half a texel of the tiles: 4 and 2.7 pixels
        for a, b in ((renders[0].xyz, renders[1].xyz), (renders[0].rgb, renders[1].rgb)):
            assert np.array_equal(a[inner], b[inner]), name
        assert np.ptp(renders[0].rgb[inner][..., 1]) > 0.3  # the texels vary: a real test
        assert not np.array_equal(renders[0].rgb, renders[1].rgb)  # the border differs


def test_repeat_taps_equal_the_general_taps_bitwise():
    """``texturing._repeat_taps`` (the vectorised taps of ``repeat``-wrapped power-of-two
    levels, floor mod n taken in float64) gives each point the tap offsets and weights of
    ``_bilinear_taps`` (the general per-point form, int64 floors), bit for bit: ordinary and
    negative coordinates, integers and half-integers, coordinates past 2³¹ and 2⁵³ texels and
    past the ±10¹⁸ bound, infinities and NaN, on levels of 1 × 1 up to 2²⁰ × 4 texels."""
    from engine.kernels.texturing import REPEAT, _bilinear_taps, _repeat_taps

    rng = np.random.default_rng(11)
    special = np.array([0.0, -0.0, 0.5, 1.0, -1.0, 0.25, 1e-300, -1e-300, 2.0**31 + 0.25,
                        -(2.0**40) - 0.75, 2.0**53, 3e17, -3e17, 1e18, -1e18, 1e19, -1e19,
                        1e300, np.inf, -np.inf, np.nan])
    u = np.concatenate([rng.uniform(-5, 5, 300), rng.uniform(-1e9, 1e9, 60),
                        rng.integers(-64, 64, 40) / 8.0, special, rng.permutation(special)])
    v = np.concatenate([rng.uniform(-5, 5, 300), rng.uniform(-1e9, 1e9, 60),
                        rng.integers(-64, 64, 40) / 8.0, rng.permutation(special), special])
    n = u.size
    for w, h, su, ou, sv, ov, off in ((1, 1, 1.0, 0.0, 1.0, 0.0, 0), (8, 4, 2.0, -0.3, 3.0, 0.1, 30),
                                      (1024, 256, 4.0, 0.0, 4.0, 0.0, 7),
                                      (2**20, 4, 1.0, 0.5, 1.0, 0.0, 0)):
        rows = [np.full(n, -1.0) for _ in range(2)] + [np.full(n, -1, np.int64) for _ in range(8)]
        weights = [np.full(n, -1.0) for _ in range(4)]
        _repeat_taps(n, u, v, su, ou, sv, ov, w, h, off, *rows, *weights)
        offsets = np.array(rows[6:10])
        got = np.array(weights)
        for r in range(n):
            a, b, c, d, wa, wb, wc, wd = _bilinear_taps(w, h, REPEAT, u[r] * su + ou, v[r] * sv + ov)
            want = off + 3 * np.array([a, b, c, d])
            assert np.array_equal(offsets[:, r], want), (w, h, u[r], v[r])
            assert np.array_equal(got[:, r].view(np.int64),
                                  np.array([wa, wb, wc, wd]).view(np.int64)), (w, h, u[r], v[r])
            assert np.all((0 <= want - off) & (want - off < 3 * w * h))


def test_spectral_exr_texture_round_trip(tmp_path):
    """A spectral EXR (ColorChecker patches at 1 nm, the engine's layout) seen head-on under
    illuminant A: in exact mode each texel's XYZ is colour-science's integral of texel × A; at
    31 samples within ΔE2000 0.5 of it."""
    from engine.output.exr import write_spectral_exr

    names = ["dark skin", "blue", "yellow", "cyan"]
    texels = np.array([patch_aligned(n).values for n in names]).reshape(2, 2, 301)
    write_spectral_exr(tmp_path / "spec.exr", texels.astype(np.float32), np.arange(400.0, 701.0),
                       np.zeros((2, 2, 3), np.float32))
    scene = plane_scene(tmp_path, {"texture": "spec.exr", "filter": "nearest"},
                        camera=top_camera(2.0), width=40, height=40, mode="exact",
                        light_spectrum="A")
    light = illuminant_aligned("A")
    white = colour.sd_to_XYZ(colour.sd_ones(SHAPE), cmfs_aligned(), light, method="Integration",
                             shape=SHAPE) / 100
    results = {mode: render(scene, mode=mode) for mode in ("exact", "spectral")}
    for r in range(2):
        for c in range(2):
            sd = colour.SpectralDistribution(texels[r, c].astype(np.float32).astype(np.float64),
                                             np.arange(400.0, 701.0))
            want = colour.sd_to_XYZ(sd, cmfs_aligned(), light, method="Integration",
                                    shape=SHAPE) / 100
            got = results["exact"].xyz[10 + 20 * r, 10 + 20 * c].astype(np.float64)
            np.testing.assert_allclose(got, want, rtol=2e-6)
            got31 = results["spectral"].xyz[10 + 20 * r, 10 + 20 * c].astype(np.float64)
            lab = colour.XYZ_to_Lab(np.array([got31, want]), colour.XYZ_to_xy(white))
            assert colour.delta_E(lab[0], lab[1], method="CIE 2000") < 0.5


@pytest.mark.parametrize("mode", ["spectral", "rgb", "exact"])
def test_flat_spectral_texture_equals_the_spectral_material(tmp_path, mode):
    """A one-texel spectral EXR at 1 nm renders like the material whose kd (and ka) is that
    spectrum, in every mode (up to float rounding: the texel is float32, and its XYZ is
    integrated per pixel instead of contracted ahead)."""
    from engine.output.exr import write_spectral_exr

    values = patch_aligned("orange").values.astype(np.float32)
    write_spectral_exr(tmp_path / "o.exr", values.reshape(1, 1, 301), np.arange(400.0, 701.0),
                       np.zeros((1, 1, 3), np.float32))
    keys = dict(mode=mode, ambient=0.2, width=40, height=30, ks=0.3)
    textured = render(plane_scene(tmp_path, {"texture": "o.exr"}, **keys))
    plain = render(plane_scene(tmp_path, {"wavelengths": list(range(400, 701)),
                                          "values": [float(v) for v in values]}, **keys))
    assert textured.mask.sum() > 300
    scale = float(np.abs(plain.xyz).max())
    np.testing.assert_allclose(textured.xyz, plain.xyz, rtol=0, atol=2e-6 * scale)
    np.testing.assert_allclose(textured.rgb, plain.rgb, rtol=0, atol=2e-6 * scale)


def test_bad_texture_on_a_mesh_without_uvs(tmp_path):
    """A textured scene material on a mesh file without UVs (primitives get theirs)."""
    checker_png(tmp_path / "c.png")
    (tmp_path / "tri.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    data = {"material": {"m": {"kd": {"texture": "c.png"}}},
            "object": [{"mesh": "tri.obj", "material": "m", "name": "tri"}]}
    with pytest.raises(SceneError, match="object 'tri' uses material 'm'.*no texture coordinates"):
        scene_from_dict(data, base_dir=tmp_path, source="s.toml")
    data["object"][0]["mesh"] = "sphere"  # a primitive gets its default UVs
    assert scene_from_dict(data, base_dir=tmp_path).objects[0].mesh.uvs is not None


def _glb_with_image(image: bytes, mime: str) -> bytes:
    """A GLB (glTF 2.0 §4.4) holding only ``image``'s bytes, in a bufferView of its binary
    chunk (after 3 bytes of padding, so the view has an offset)."""
    import json

    binary = b"pad" + image
    binary += b"\0" * (-len(binary) % 4)
    doc = {"asset": {"version": "2.0"}, "buffers": [{"byteLength": len(binary)}],
           "bufferViews": [{"buffer": 0, "byteOffset": 3, "byteLength": len(image)}],
           "images": [{"bufferView": 0, "mimeType": mime}]}
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    chunks = (struct.pack("<II", len(text), 0x4E4F534A) + text
              + struct.pack("<II", len(binary), 0x004E4942) + binary)
    return struct.pack("<III", 0x46546C67, 2, 12 + len(chunks)) + chunks


def test_images_inside_gltf_decode_like_their_files(tmp_path):
    """A 16-bit PNG inside a GLB, a JPEG as a data URI of a .gltf and a PNG in a .gltf's
    buffers (a .bin file, a data URI) decode to the same texels as the files themselves; the
    16-bit one keeps its 16 bits (colour-science's decoding)."""
    import base64
    import json

    from engine.textures import load_texture

    values = np.random.default_rng(5).integers(0, 65536, (3, 4, 3)).astype(np.uint16)
    png = _png16(values, [0, 1, 2, 4])
    (tmp_path / "deep.png").write_bytes(png)
    (tmp_path / "deep.glb").write_bytes(_glb_with_image(png, "image/png"))
    Image.fromarray(np.random.default_rng(6).integers(0, 256, (8, 8, 3)).astype(np.uint8)).save(
        tmp_path / "g.jpg", quality=90)
    uri = "data:image/jpeg;base64," + base64.b64encode((tmp_path / "g.jpg").read_bytes()).decode()
    (tmp_path / "g.gltf").write_text(json.dumps({"asset": {"version": "2.0"},
                                                 "images": [{"uri": "g.jpg"}, {"uri": uri}]}))
    # a bufferView of a .gltf's buffers: an external .bin file (percent-escaped name), a data URI
    (tmp_path / "my data.bin").write_bytes(b"xy" + png)
    packed = "data:application/octet-stream;base64," + base64.b64encode(b"xy" + png).decode()
    (tmp_path / "b.gltf").write_text(json.dumps({
        "asset": {"version": "2.0"},
        "buffers": [{"uri": "my%20data.bin", "byteLength": len(png) + 2},
                    {"uri": packed, "byteLength": len(png) + 2}],
        "bufferViews": [{"buffer": 0, "byteOffset": 2, "byteLength": len(png)},
                        {"buffer": 1, "byteOffset": 2, "byteLength": len(png)}],
        "images": [{"bufferView": 0, "mimeType": "image/png"},
                   {"bufferView": 1, "mimeType": "image/png"}]}))
    for file, inside, index in (("deep.png", "deep.glb", 0), ("g.jpg", "g.gltf", 1),
                                ("g.jpg", "g.gltf", 0), ("deep.png", "b.gltf", 0),
                                ("deep.png", "b.gltf", 1)):
        a = load_texture(tmp_path / file, where="t")
        b = load_texture(tmp_path / inside, where="t", image=index)
        assert len(a.levels) == len(b.levels)
        for la, lb in zip(a.levels, b.levels):
            np.testing.assert_array_equal(la, lb)
    deep = load_texture(tmp_path / "deep.glb", where="t", image=0)
    np.testing.assert_allclose(deep.levels[0], colour.cctf_decoding(values / 65535.0, function="sRGB"),
                               rtol=0, atol=1e-7)  # float32 levels
    assert deep.label == f"{tmp_path / 'deep.glb'}#image=0"


@pytest.mark.parametrize("doc, fragment", [
    ({"images": [5]}, "image 0 is 5, not a glTF image object"),
    ({"images": [{"bufferView": 9}]}, "neither a uri nor a valid bufferView"),
    ({"images": [{"bufferView": 0}], "bufferViews": [{"buffer": 0, "byteLength": 99}],
      "buffers": [{"uri": "data:application/octet-stream;base64,AAAA"}]},
     "bytes 0 to 99) runs past its buffer of 3 bytes"),
    ({"images": [{"bufferView": 0}], "bufferViews": [{"buffer": 0, "byteLength": 1}],
      "buffers": [{"byteLength": 1}]}, "no uri and the file no binary chunk"),
    ({"images": [{"uri": "data:image/png,xx"}]}, "a data URI without ';base64,'"),
    ({"images": [{"uri": "gone.png"}]}, "cannot read image 0"),
])
def test_broken_image_references_inside_gltf(tmp_path, doc, fragment):
    import json

    from engine.textures import load_texture

    (tmp_path / "a.gltf").write_text(json.dumps(doc))
    with pytest.raises(SceneError) as e:
        load_texture(tmp_path / "a.gltf", where="s.toml: material.m.kd", label="a.gltf", image=0)
    assert str(e.value).startswith("s.toml: material.m.kd: texture 'a.gltf': ")
    assert fragment in str(e.value)


# ------------------------------------------------------------------ with transmitting surfaces

def gel_scene(folder, plane_kd, gel_material, *, ambient, light, shading="phong", mode="exact",
              gel=True):
    """A 2 × 2 plane of kd ``plane_kd`` (ks 0.3) seen straight down through a 6 × 6 gel 0.5
    above it that covers the whole view and every shadow ray (the light is 11° off the
    vertical); ``gel_material`` the gel's keys."""
    objects = [{"mesh": "plane", "params": {"size": 2.0}, "material": "m", "shading": shading}]
    if gel:
        objects.append({"mesh": "plane", "params": {"size": 6.0}, "translate": [0.0, 0.5, 0.0],
                        "material": "gel", "shading": shading})
    data = {"render": {"width": 40, "height": 40, "mode": mode, "samples": 31},
            "camera": top_camera(2.4),
            "ambient": {"spectrum": "D65", "intensity": ambient},
            "light": [{"type": "directional", "direction": [0.2, -1.0, 0.1], "spectrum": "D65",
                       "intensity": light}],
            "material": {"m": {"kd": plane_kd, "ks": 0.3, "shininess": 10.0}, "gel": gel_material},
            "object": objects}
    return scene_from_dict(data, base_dir=folder, source="gel over a plane")


@pytest.mark.parametrize("shading, kind", [("phong", "rgb"), ("flat", "rgb"), ("gouraud", "rgb"),
                                           ("phong", "spectral")])
def test_textured_plane_through_a_gel(tmp_path, shading, kind):
    """A checker-textured plane (an RGB PNG, or a spectral EXR of two ColorChecker patches)
    seen through a non-reflecting yellow gel that also filters the light: per sample,
    I = kt ⊙ (I_ambient + kt ⊙ I_light) with I_ambient and I_light the plane rendered without
    the gel under the ambient light alone and the light alone (exact mode, pixel by pixel, to
    float32 rounding). kt from the gel's CSV through colour-science."""
    from conftest import SPECTRA

    if kind == "rgb":
        checker_png(tmp_path / "c.png")
        tex = {"texture": "c.png"}
    else:
        from engine.output.exr import write_spectral_exr

        a, b = patch_aligned("orange").values, patch_aligned("blue").values
        rows, cols = np.indices((4, 4))
        texels = np.where(((rows + cols) % 2 == 0)[..., None], a, b).astype(np.float32)
        write_spectral_exr(tmp_path / "c.exr", texels, np.arange(400.0, 701.0),
                           np.zeros((4, 4, 3), np.float32))
        tex = {"texture": "c.exr", "filter": "nearest"}
    data = np.loadtxt(SPECTRA / "gel_yellow.csv", delimiter=",", comments="#", skiprows=2)
    kt = colour.SpectralDistribution(dict(zip(data[:, 0], data[:, 1]))).align(SHAPE).values
    gel = {"kd": 0.0, "ka": 0.0, "kt": {"csv": str(SPECTRA / "gel_yellow.csv")}}
    keys = dict(shading=shading)
    amb = render(gel_scene(tmp_path, tex, gel, ambient=0.3, light=0.0, gel=False, **keys),
                 spectrum=True)
    lit = render(gel_scene(tmp_path, tex, gel, ambient=0.0, light=1.0, gel=False, **keys),
                 spectrum=True)
    both = render(gel_scene(tmp_path, tex, gel, ambient=0.3, light=1.0, **keys), spectrum=True)
    want = kt * (amb.spectrum.astype(np.float64) + kt * lit.spectrum.astype(np.float64))
    plane = amb.mask
    assert plane.sum() > 1000
    # the checker shows: the two texel colours differ by far more than the tolerance
    assert np.ptp(want[plane][:, 200]) > 0.1 * want[plane][:, 200].max()
    scale = float(want.max())
    np.testing.assert_allclose(both.spectrum[plane], want[plane], rtol=0, atol=2e-6 * scale)


@pytest.mark.parametrize("mode", ["spectral", "rgb", "exact"])
@pytest.mark.parametrize("shading", ["phong", "flat"])
def test_flat_texture_on_a_gel_equals_the_rgb_gel(tmp_path, mode, shading):
    """A gel (kt 0.5) whose kd (ka by default) and ks are one-colour textures renders like the
    gel of ``{ rgb }`` materials, over a checker-textured plane, up to float rounding."""
    checker_png(tmp_path / "c.png")
    Image.fromarray(np.full((4, 4, 3), (180, 90, 30), np.uint8)).save(tmp_path / "f.png")
    Image.fromarray(np.full((2, 2, 3), (90, 140, 200), np.uint8)).save(tmp_path / "s.png")
    rgb = [float(x) for x in linear([180, 90, 30])]
    rgb_s = [float(x) for x in linear([90, 140, 200])]
    keys = dict(ambient=0.3, light=1.0, shading=shading, mode=mode)
    textured = render(gel_scene(tmp_path, {"texture": "c.png"},
                                {"kd": {"texture": "f.png"}, "ks": {"texture": "s.png"},
                                 "shininess": 5.0, "kt": 0.5}, **keys))
    plain = render(gel_scene(tmp_path, {"texture": "c.png"},
                             {"kd": {"rgb": rgb}, "ks": {"rgb": rgb_s}, "shininess": 5.0,
                              "kt": 0.5}, **keys))
    assert textured.mask.all()
    scale = float(np.abs(plain.xyz).max())
    np.testing.assert_allclose(textured.xyz, plain.xyz, rtol=0, atol=2e-6 * scale)
    np.testing.assert_allclose(textured.rgb, plain.rgb, rtol=0, atol=2e-6 * scale)


# ------------------------------------------------------------------ the store pass's bound

def _frame_clamps(monkeypatch):
    """Record each render's Frame.clamp (what shade_pixels is given)."""
    import engine.rendering as rendering

    seen = []
    original = rendering.shade_pixels

    def spy(*args):
        seen.append(bool(args[9].clamp))
        return original(*args)

    monkeypatch.setattr(rendering, "shade_pixels", spy)
    return seen


@pytest.mark.parametrize("mode, spectrum, shading", [("rgb", False, "phong"),
                                                     ("spectral", True, "phong"),
                                                     ("spectral", False, "gouraud"),
                                                     ("exact", False, "flat")])
def test_textured_frame_takes_the_plain_store_bitwise_as_the_clamped_one(tmp_path, monkeypatch,
                                                                         mode, spectrum, shading):
    """A textured frame with bounded texels (its largest texel times its Q tables, frame_bound)
    skips clamping; forcing the clamping store must give bit-identical images and no note."""
    import engine.rendering as rendering

    checker_png(tmp_path / "c.png", square=2)
    Image.fromarray(np.full((2, 2, 3), (90, 140, 200), np.uint8)).save(tmp_path / "s.png")
    scene = plane_scene(tmp_path, {"texture": "c.png", "filter": "trilinear"}, ambient=0.3,
                        ks={"texture": "s.png"}, shading=shading, mode=mode, width=64, height=48)
    seen = _frame_clamps(monkeypatch)
    fast = render(scene, spectrum=spectrum)
    monkeypatch.setattr(rendering, "frame_bound", lambda *a: False)
    safe = render(scene, spectrum=spectrum)
    assert seen == [False, True]
    assert fast.mask.sum() > 1000
    assert np.array_equal(fast.xyz, safe.xyz) and np.array_equal(fast.rgb, safe.rgb)
    if spectrum:
        assert np.array_equal(fast.spectrum, safe.spectrum)
    assert not fast.notes and not safe.notes


@pytest.mark.parametrize("value, bounded", [(1.0e30, True), (3.0e38, False)])
def test_huge_exr_texels_take_the_clamped_store(tmp_path, monkeypatch, value, bounded):
    """EXR texels have no bound ahead: the frame's bound uses the texture's largest texel, so
    a texel near float32's largest (whose products overflow float32) keeps the clamping
    store, and the output stays finite with a note; one well inside the range does not."""
    import OpenEXR

    texels = np.full((2, 2, 3), 0.5, np.float32)
    texels[0, 0] = value
    OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage},
                 {"RGB": texels}).write(str(tmp_path / "big.exr"))
    scene = plane_scene(tmp_path, {"texture": "big.exr", "filter": "nearest"}, ambient=2.0,
                        mode="rgb", width=32, height=24)
    seen = _frame_clamps(monkeypatch)
    result = render(scene)
    assert seen == [not bounded]
    assert np.isfinite(result.rgb).all() and np.isfinite(result.xyz).all()
    assert np.abs(result.rgb).max() > (value * 0.01 if bounded else 1e38)
    assert any("clamped" in note for note in result.notes) == (not bounded)
