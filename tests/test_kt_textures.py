"""Textured transmittances (issue 15): ``kt = { texture }`` filters what is seen through the
surface and the light that crosses it, texel by texel.

Expected values are computed here: where a pixel's view ray and a ground point's shadow ray
cross the gel (an orthographic top view, a directional light, numpy ray–plane
intersections), which texel is there (the lookup convention of engine/textures.py), its kt
as colour-science makes it (the Mallett–Yuksel uplift of the sRGB-decoded texel,
``colour.recovery.RGB_to_sd_Mallett2019``, clipped to [0, 1]) and the pixels' XYZ as
colour-science integrals at 1 nm of light × kt × reflectance (exact mode)."""

from __future__ import annotations

import math

import colour
import numpy as np
import pytest
from PIL import Image

from conftest import SHAPE, colour_xyz, patch_aligned, top_view_ground_xz
from engine import render, scene_from_dict

VIEW, W, H = 4.0, 64, 64
PX = VIEW / W
GEL_SIZE, GEL_X, GEL_Y, GEL_Z = 1.0, -1.0, 1.0, 0.1
KD = 0.8
CHECKER = np.array([[[230, 40, 40], [40, 220, 60]], [[50, 80, 240], [240, 230, 40]]], np.uint8)


def linear(encoded_8bit) -> np.ndarray:
    return colour.cctf_decoding(np.asarray(encoded_8bit, dtype=np.float64) / 255.0, function="sRGB")


def uplift(rgb) -> np.ndarray:
    """(301,) the ``{ rgb = ... }`` spectrum of linear sRGB ``rgb``, as colour-science makes it."""
    sd = colour.recovery.RGB_to_sd_Mallett2019(np.asarray(rgb, dtype=float))
    return np.clip(sd.copy().align(SHAPE).values, 0.0, 1.0)


def ground_xz():
    """World (x, z) of the pixel centres of the top view on y = 0: arrays (H, W)."""
    return top_view_ground_xz(VIEW, W, H)


def gel_texel(x, z, n=2):
    """The texel (row, column) of an n × n texture on the gel at world (x, z), and the distance
    in world units to the nearest texel or gel edge (the plane's u runs along +x, v along −z;
    image row 0 is v = 1)."""
    u = (x - GEL_X) / GEL_SIZE + 0.5
    v = (GEL_Z - z) / GEL_SIZE + 0.5
    s, t = u * n, (1.0 - v) * n
    inside = (u > 0) & (u < 1) & (v > 0) & (v < 1)
    edge = np.minimum(np.abs(s - np.round(s)), np.abs(t - np.round(t))) * GEL_SIZE / n
    return np.floor(t).astype(int), np.floor(s).astype(int), np.where(inside, edge, -1.0)


def gel_scene(folder, kt, *, angle=30.0, mode="exact", gel=None, ground=KD, ambient=0.0,
              shading="phong", width=W, height=H):
    travel = [math.sin(math.radians(angle)), -math.cos(math.radians(angle)), 0.0]
    return scene_from_dict({
        "render": {"width": width, "height": height, "samples": 31, "mode": mode},
        "camera": {"projection": "orthographic", "eye": [0.0, 10.0, 0.0], "target": [0.0, 0.0, 0.0],
                   "up": [0.0, 0.0, -1.0], "height": VIEW},
        "ambient": {"spectrum": "D65", "intensity": ambient},
        "light": [{"type": "directional", "direction": travel, "spectrum": "D65", "intensity": 1.0}],
        "material": {"ground": {"kd": ground},
                     "gel": {"kd": 0.0, "ka": 0.0, **(gel or {}), "kt": kt}},
        "object": [{"mesh": "plane", "params": {"size": 20.0}, "material": "ground"},
                   {"mesh": "plane", "params": {"size": GEL_SIZE}, "translate": [GEL_X, GEL_Y, GEL_Z],
                    "material": "gel", "shading": shading}],
    }, base_dir=folder, source="gel")


@pytest.mark.parametrize("mode,shading", [("rgb", "phong"), ("spectral", "phong"),
                                          ("exact", "phong"), ("spectral", "flat")])
def test_flat_kt_texture_equals_the_rgb_kt(tmp_path, mode, shading):
    """A one-colour kt texture renders like ``kt = { rgb }`` of its decoded colour: the ground
    seen through the gel, the gel's shadow and the gel's own (untextured) terms, in every
    mode, to float rounding (the texel is float32)."""
    colour_8 = (200, 120, 60)
    Image.fromarray(np.full((2, 2, 3), colour_8, np.uint8)).save(tmp_path / "flat.png")
    keys = dict(mode=mode, gel={"kd": 0.1, "ks": 0.3, "shininess": 10.0}, ambient=0.1,
                shading=shading)
    textured = render(gel_scene(tmp_path, {"texture": "flat.png"}, **keys))
    plain = render(gel_scene(tmp_path, {"rgb": [float(v) for v in linear(colour_8)]}, **keys))
    scale = float(np.abs(plain.xyz).max())
    np.testing.assert_allclose(textured.xyz, plain.xyz, rtol=0, atol=2e-6 * scale)
    np.testing.assert_allclose(textured.rgb, plain.rgb, rtol=0, atol=2e-6 * scale)
    # not vacuous: the gel's shadow (+x by tan 30°) is darker than the lit ground beside it
    xx, zz = ground_xz()
    crossing = gel_texel(xx - GEL_Y * math.tan(math.radians(30.0)), zz, n=1)[2]
    shadow = crossing > 2 * PX
    seen = gel_texel(xx, zz, n=1)[2] >= 0
    lit = (crossing < 0) & ~seen
    y = textured.xyz[..., 1]
    assert (shadow & ~seen).sum() > 50
    assert y[shadow & ~seen].max() < 0.8 * y[lit].min()


def test_checker_gel_filters_the_view_and_the_shadow_texel_by_texel(tmp_path):
    """A 2 × 2 checker kt (nearest): each ground pixel seen through the gel is kt(texel under
    it) ⊙ the lit ground; each ground pixel of the shadow is lit through the texel where its
    shadow ray crosses the gel (the light 60° from the vertical puts the shadow beside the
    gel). Pixels within 1.5 pixels of a texel or gel edge are left out."""
    Image.fromarray(CHECKER).save(tmp_path / "gel.png")
    angle = 60.0
    r = render(gel_scene(tmp_path, {"texture": "gel.png", "filter": "nearest"}, angle=angle))
    xx, zz = ground_xz()
    cos = math.cos(math.radians(angle))
    kt = {(a, b): uplift(linear(CHECKER[a, b])) for a in range(2) for b in range(2)}
    # view rays go straight down: the gel point above the pixel
    row, col, edge = gel_texel(xx, zz)
    # shadow rays from the ground point towards the light, to the gel's plane y = GEL_Y
    to_light = np.array([-math.sin(math.radians(angle)), cos, 0.0])
    t = GEL_Y / to_light[1]
    s_row, s_col, s_edge = gel_texel(xx + t * to_light[0], zz + t * to_light[2])
    lit_ground = KD * cos * colour_xyz(np.ones(301), "D65")
    counts = {}
    for (a, b), spectrum in kt.items():
        through = (edge > 1.5 * PX) & (row == a) & (col == b) & (s_edge < 0)
        shadowed = (s_edge > 1.5 * PX) & (s_row == a) & (s_col == b) & (edge < 0)
        want = KD * cos * colour_xyz(spectrum, "D65")
        counts[a, b] = (int(through.sum()), int(shadowed.sum()))
        np.testing.assert_allclose(r.xyz[through], np.broadcast_to(want, (through.sum(), 3)),
                                   rtol=1e-5, atol=1e-7)
        np.testing.assert_allclose(r.xyz[shadowed], np.broadcast_to(want, (shadowed.sum(), 3)),
                                   rtol=1e-5, atol=1e-7)
    assert all(n_through > 15 and n_shadow > 15 for n_through, n_shadow in counts.values()), counts
    open_ground = (edge < 0) & (s_edge < 0)
    np.testing.assert_allclose(r.xyz[open_ground], np.broadcast_to(lit_ground, (open_ground.sum(), 3)),
                               rtol=1e-5)


def test_spectral_exr_kt_head_on(tmp_path):
    """A 2 × 2 spectral EXR kt (ColorChecker patches used as transmittances, the engine's
    spectral layout) over a ground of another patch, light and view straight down: the
    ground seen through the gel in its own shadow is light × kt² × reflectance, kt once on
    the way in and once on the way out."""
    from engine.output.exr import write_spectral_exr

    names = ["orange", "blue", "yellow green", "cyan"]
    texels = np.array([patch_aligned(n).values for n in names]).reshape(2, 2, 301)
    write_spectral_exr(tmp_path / "gel.exr", texels.astype(np.float32), np.arange(400.0, 701.0),
                       np.zeros((2, 2, 3), np.float32))
    ground = patch_aligned("neutral 8 (.23 D)")
    r = render(gel_scene(tmp_path, {"texture": "gel.exr", "filter": "nearest"}, angle=0.0,
                         ground={"wavelengths": list(range(400, 701)),
                                 "values": [float(v) for v in ground.values]}))
    xx, zz = ground_xz()
    row, col, edge = gel_texel(xx, zz)
    for a in range(2):
        for b in range(2):
            region = (edge > 1.5 * PX) & (row == a) & (col == b)
            kt = texels[a, b].astype(np.float32).astype(np.float64)
            want = colour_xyz(kt * kt * ground.values, "D65")
            assert region.sum() > 15
            np.testing.assert_allclose(r.xyz[region], np.broadcast_to(want, (region.sum(), 3)),
                                       rtol=1e-5, atol=1e-8)


def test_kt_texels_above_one_are_clipped_like_rgb(tmp_path):
    """A linear RGB EXR texel beyond [0, 1] (and a tint above 1) is clipped to a transmittance
    sample by sample, as ``{ rgb }`` clips its spectrum: in exact mode (1 nm samples) both
    give the same image, and the gel passes at most all the light."""
    from engine.output.exr import write_rgb_exr

    rgb = np.array([1.6, 0.5, 0.2])
    write_rgb_exr(tmp_path / "hot.exr", np.broadcast_to(np.float32([0.8, 0.5, 0.2]), (2, 2, 3)))
    textured = render(gel_scene(tmp_path, {"texture": "hot.exr", "tint": [2.0, 1.0, 1.0]}))
    plain = render(gel_scene(tmp_path, {"rgb": [float(v) for v in rgb]}))
    assert uplift(rgb).max() == 1.0  # the clip is in play
    scale = float(np.abs(plain.xyz).max())
    np.testing.assert_allclose(textured.xyz, plain.xyz, rtol=0, atol=2e-6 * scale)


def test_per_term_outputs_of_a_kt_textured_scene_sum_to_the_image(tmp_path):
    """``--terms`` works with a textured kt (the texel filters every term alike): ambient,
    diffuse, specular and background layers sum to the render."""
    Image.fromarray(CHECKER).save(tmp_path / "gel.png")
    scene = gel_scene(tmp_path, {"texture": "gel.png"}, mode="spectral", ambient=0.2,
                      gel={"kd": 0.1, "ks": 0.4, "shininess": 20.0})
    r = render(scene, terms="ambient,diffuse,specular,background")
    total = sum(layer.xyz.astype(np.float64) for layer in r.terms.values())
    np.testing.assert_allclose(total, r.xyz, rtol=0, atol=1e-6 * float(np.abs(r.xyz).max()))


def test_trilinear_kt_seen_minified_is_the_mean_texel(tmp_path):
    """A 2 × 2 checker repeated 32 × 32 times over the gel, trilinear: the pixel footprint
    covers 4 texels (level of detail 2, clamped to the chain's last level, 1 × 1), so the view
    through the gel shows the ground filtered by the uplift of the mean texel."""
    Image.fromarray(CHECKER).save(tmp_path / "gel.png")
    angle = 60.0
    r = render(gel_scene(tmp_path, {"texture": "gel.png", "filter": "trilinear",
                                    "scale": [32.0, 32.0]}, angle=angle))
    xx, zz = ground_xz()
    inner = gel_texel(xx, zz, n=1)[2] > 1.5 * PX
    mean = linear(CHECKER).reshape(4, 3).mean(axis=0)
    want = KD * math.cos(math.radians(angle)) * colour_xyz(uplift(mean), "D65")
    assert inner.sum() > 100
    np.testing.assert_allclose(r.xyz[inner], np.broadcast_to(want, (inner.sum(), 3)), rtol=1e-5)
