"""Physics of ``engine.rendering``: rendered values against the lighting equation of docs/design.md.

Every expected value here is computed independently in the test: analytic formulas for the
geometry (pixel centres of the camera, ray–plane intersections, the Phong equation) and
colour-science for the colorimetry (``colour.sd_to_XYZ(..., method='Integration')/100`` over
400–700 nm at 1 nm). No expected value is copied from the engine's own output.

Conventions used by the helpers (docs/design.md): pixel (row i, column j) is sampled at raster
(j + 0.5, i + 0.5), row 0 at the top; the camera's ``up`` points to the top of the image;
an orthographic camera's ``height`` is the view height in world units; the perspective
``fov`` is vertical.
"""

from __future__ import annotations

import math

import colour
import numpy as np
import pytest

from conftest import (OHTA, SCENES, SRGB, cmfs_aligned, colour_xyz, illuminant_aligned, patch_aligned,
                      white_xyz)
from engine import load_scene, render, scene_from_dict
from engine.errors import SceneError

SHADINGS = ("flat", "gouraud", "phong")

# float32 output: 2^-24 ≈ 6e-8 relative per rounding; 1e-5 leaves room for the float64
# sums of a 301-sample spectrum and the float32 storage of the result.
RTOL = 1e-5


def illuminant(name: str) -> colour.SpectralDistribution:
    return illuminant_aligned(name)


def patch(name: str) -> colour.SpectralDistribution:
    return patch_aligned(name)


def rgb_mode_white_y(light: str, intensity: float) -> float:
    """Y of a white diffuser lit head-on in RGB mode, from docs/design.md's definition of RGB mode.

    A reflectance's RGB is the linear sRGB of its XYZ under D65 (Y_D65 = 1); a light's RGB is
    the linear sRGB of its XYZ, scaled so that its Y (in RGB) is ``intensity``; the rendered
    RGB is their product, converted back to XYZ.
    """
    m = np.asarray(SRGB.matrix_XYZ_to_RGB)
    m_inv = np.linalg.inv(m)   # colour's matrix_RGB_to_XYZ is rounded to 4 decimals
    white_rgb = m @ white_xyz("D65")
    s = illuminant(light).values
    light_rgb = m @ (s @ cmfs_aligned().values)
    light_rgb *= intensity / (m_inv @ light_rgb)[1]
    return float((m_inv @ (white_rgb * light_rgb))[1])


# ----------------------------------------------------------------------------- scene building

def ortho_camera(view_height: float, eye=(0.0, 0.0, 5.0), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0)):
    return {"projection": "orthographic", "eye": list(eye), "target": list(target),
            "up": list(up), "height": view_height}


def make_scene(*, width=32, height=32, camera=None, lights=(), materials=None, objects=None,
               ambient=None, samples=31, background=0.0):
    data = {
        "render": {"width": width, "height": height, "samples": samples, "background": background},
        "camera": camera or ortho_camera(2.0),
        "light": list(lights),
        "material": materials or {"white": {"kd": 1.0, "ka": 0.0, "ks": 0.0}},
        "object": objects if objects is not None else [
            {"mesh": "plane", "rotate": [90.0, 0.0, 0.0], "material": "white",
             "params": {"size": 4.0, "subdivisions": 2}}],
    }
    if ambient is not None:
        data["ambient"] = ambient
    return scene_from_dict(data)


def facing_plane(material: str, size: float, subdivisions: int = 1, shading: str = "phong"):
    """A plane in z = 0 facing +z (the x–z primitive turned by 90° about x)."""
    return {"mesh": "plane", "rotate": [90.0, 0.0, 0.0], "material": material,
            "params": {"size": size, "subdivisions": subdivisions}, "shading": shading}


def ortho_pixel_centres(view_height: float, width: int, height: int):
    """World (x, y) of every pixel centre of an orthographic camera at (0, 0, z > 0) looking
    down −z with up = +y: arrays of shape (H, W)."""
    j = np.arange(width) + 0.5
    i = np.arange(height) + 0.5
    half_h = view_height / 2.0
    half_w = half_h * width / height
    x = (2.0 * j / width - 1.0) * half_w
    y = (1.0 - 2.0 * i / height) * half_h
    return np.meshgrid(x, y, indexing="xy")


def look_at_basis(eye, target, up):
    """(eye, forward, right, true_up) of a look-at camera, computed independently of the engine."""
    eye = np.asarray(eye, float)
    forward = np.asarray(target, float) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    return eye, forward, right, np.cross(right, forward)


def perspective_rays(eye, target, up, fov_deg: float, width: int, height: int):
    """Unit-free ray directions (H, W, 3) through every pixel centre of a look-at camera."""
    eye, forward, right, true_up = look_at_basis(eye, target, up)
    t = math.tan(math.radians(fov_deg) / 2.0)
    aspect = width / height
    xn = 2.0 * (np.arange(width) + 0.5) / width - 1.0
    yn = 1.0 - 2.0 * (np.arange(height) + 0.5) / height
    xn, yn = np.meshgrid(xn, yn, indexing="xy")
    return (forward[None, None, :] + (xn * t * aspect)[..., None] * right
            + (yn * t)[..., None] * true_up)


def project_perspective(point, eye, target, up, fov_deg: float, width: int, height: int):
    """Raster (x, y) of a world point for the camera of :func:`perspective_rays`."""
    eye, forward, right, true_up = look_at_basis(eye, target, up)
    d = np.asarray(point, float) - eye
    depth = d @ forward
    t = math.tan(math.radians(fov_deg) / 2.0)
    xn = (d @ right) / depth / (t * width / height)
    yn = (d @ true_up) / depth / t
    return (xn + 1.0) * 0.5 * width, (1.0 - yn) * 0.5 * height


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


# ============================================================ 1. white diffuser, head-on: Y = I

# box sampling at N = 1, 16, 31, 301 with each light; midpoint sampling with D65
SAMPLINGS = [(light, n, "box") for light in ("D65", "A", "FL11") for n in (1, 16, 31, 301)]
SAMPLINGS.append(("D65", 31, "midpoint"))


@pytest.mark.parametrize("shading", SHADINGS)
@pytest.mark.parametrize("light, n, placement", SAMPLINGS)
def test_white_diffuser_head_on_has_y_equal_intensity(light, n, placement, shading):
    intensity = 0.7
    scene = make_scene(lights=[{"type": "directional", "direction": [0, 0, -1],
                                "spectrum": light, "intensity": intensity}],
                       objects=[facing_plane("white", 4.0, 2, shading)])
    r = render(scene, samples=n, placement=placement)
    assert r.mask.all()
    assert r.xyz.dtype == np.float32 and r.xyz.shape == (32, 32, 3)
    np.testing.assert_allclose(r.xyz[..., 1], intensity, rtol=RTOL)
    if n == 301:  # the 1 nm reference: X and Z too
        np.testing.assert_allclose(r.xyz, np.broadcast_to(intensity * white_xyz(light), r.xyz.shape),
                                   rtol=RTOL)


@pytest.mark.parametrize("shading", SHADINGS)
@pytest.mark.parametrize("light", ["D65", "A", "FL11"])
def test_white_diffuser_head_on_rgb_mode(light, shading):
    """RGB mode: the white reflector's RGB is the sRGB of the 400–700 nm D65 white, ≈ (1,1,1)
    but not exactly (|RGB − 1| ≤ 3.2e-3), so Y is not exactly I. The measured deviation is
    4.7e-5 (D65), 4.8e-4 (A), 1.8e-4 (FL11) relative; 1e-3 bounds it. The exact RGB-mode value,
    from docs/design.md's definition, is matched to float32 precision."""
    intensity = 0.7
    scene = make_scene(lights=[{"type": "directional", "direction": [0, 0, -1],
                                "spectrum": light, "intensity": intensity}],
                       objects=[facing_plane("white", 4.0, 2, shading)])
    r = render(scene, mode="rgb")
    assert r.mask.all()
    y = r.xyz[..., 1]
    np.testing.assert_allclose(y, intensity, rtol=1e-3)
    np.testing.assert_allclose(y, rgb_mode_white_y(light, intensity), rtol=RTOL)
    # the rgb output is the linear sRGB the XYZ was computed from (with the exact inverse of
    # colour's XYZ → sRGB matrix; colour's own RGB → XYZ matrix is rounded, off by ~4e-5)
    back = r.rgb.astype(float) @ np.linalg.inv(np.asarray(SRGB.matrix_XYZ_to_RGB)).T
    np.testing.assert_allclose(back, r.xyz, rtol=1e-6, atol=1e-8)


# ============================================================ 2. ColorChecker patches

@pytest.mark.parametrize("light", ["D65", "FL11", "A"])
@pytest.mark.parametrize("name", ["red", "blue sky", "dark skin", "cyan", "black 2 (1.5 D)"])
def test_colorchecker_patch_matches_colour_science(name, light):
    intensity = 0.8
    scene = make_scene(
        lights=[{"type": "directional", "direction": [0, 0, -1], "spectrum": light,
                 "intensity": intensity}],
        materials={"p": {"kd": f"colorchecker:{name}", "ka": 0.0}},
        objects=[facing_plane("p", 4.0, 1, "phong")], width=16, height=16)
    r = render(scene, samples=301)
    expected = intensity * colour_xyz(patch(name), light)
    assert r.mask.all()
    np.testing.assert_allclose(r.xyz.reshape(-1, 3), np.broadcast_to(expected, (256, 3)), rtol=RTOL)


def test_colorchecker_scene_patch_centres_match_colour_science():
    scene = load_scene(SCENES / "colorchecker.toml")
    r = render(scene, samples=301, width=132, height=92)
    names = list(colour.SDS_COLOURCHECKERS[OHTA])
    assert len(scene.objects) == 24
    seen = set()
    for k, obj in enumerate(scene.objects):
        name = obj.name
        assert name in names
        seen.add(name)
        rows, cols = np.nonzero(r.object_id == k)
        assert rows.size > 20, name
        # the pixel nearest the centroid of the patch's pixels
        ci, cj = rows.mean(), cols.mean()
        c = np.argmin((rows - ci) ** 2 + (cols - cj) ** 2)
        expected = colour_xyz(patch(name), "D65")  # light: D65, intensity 1, head-on
        np.testing.assert_allclose(r.xyz[rows[c], cols[c]], expected, rtol=RTOL, err_msg=name)
        # flat shading, head-on: the whole patch is that colour
        np.testing.assert_allclose(r.xyz[rows, cols], np.broadcast_to(expected, (rows.size, 3)),
                                   rtol=RTOL, err_msg=name)
    assert seen == set(names)
    # background 0.02: a reflectance under unit-Y D65
    bg = r.object_id < 0
    assert bg.any()
    np.testing.assert_allclose(r.xyz[bg], np.broadcast_to(0.02 * white_xyz("D65"), (bg.sum(), 3)),
                               rtol=RTOL)


# ============================================================ 3. attenuation

ATTENUATIONS = [
    (1.0, 0.2, 0.05),   # ordinary
    (0.5, 0.0, 0.1),    # clamp at 1 near the light (d < sqrt(5)), 1/denominator further out
    (0.0, 0.0, 0.0),    # zero denominator: f = 1 everywhere
    (0.5, 0.0, 0.0),    # constant, clamped: f = 1
    (2.0, 0.0, 0.0),    # constant: f = 1/2
    (0.0, 0.0, 1.0),    # inverse square, clamped where d < 1
]


@pytest.mark.parametrize("att", ATTENUATIONS)
def test_point_light_attenuation_and_cosine(att):
    W = H = 33                      # odd: the centre pixel's centre is the origin
    view = 6.6                      # 0.2 world units per pixel
    h, kd, intensity = 1.5, 0.5, 2.0
    # light straight above the centre of pixel (row 20, column 12)
    xs, ys = ortho_pixel_centres(view, W, H)
    xl, yl = xs[20, 12], ys[20, 12]
    scene = make_scene(
        width=W, height=H, camera=ortho_camera(view),
        lights=[{"type": "point", "position": [xl, yl, h], "spectrum": "D65",
                 "intensity": intensity, "attenuation": list(att)}],
        materials={"m": {"kd": kd, "ka": 0.0, "ks": 0.0}},
        objects=[facing_plane("m", 8.0, 1, "phong")])
    r = render(scene, samples=16)
    assert r.mask.all()
    c1, c2, c3 = att
    d = np.sqrt((xs - xl) ** 2 + (ys - yl) ** 2 + h * h)
    denom = c1 + c2 * d + c3 * d * d
    with np.errstate(divide="ignore"):
        f = np.where(denom <= 1.0, 1.0, 1.0 / np.maximum(denom, 1e-300))
    expected = kd * intensity * f * (h / d)
    np.testing.assert_allclose(r.xyz[..., 1], expected, rtol=RTOL)
    # the pixel right below the light: cos = 1, d = h
    assert r.xyz[20, 12, 1] == pytest.approx(kd * intensity * min(1.0 / (c1 + c2 * h + c3 * h * h), 1.0)
                                             if c1 + c2 * h + c3 * h * h > 0 else kd * intensity,
                                             rel=RTOL)
    if att == (0.5, 0.0, 0.1):  # both regimes are in the image
        assert (denom < 1).any() and (denom > 1.2).any()


# ============================================================ 4. specular peaks

@pytest.mark.parametrize("model", ["phong", "blinn"])
def test_specular_peak_orthographic(model):
    W, H = 64, 48
    view = 4.8                         # 0.1 world units per pixel
    xl, yl, h = 0.437, -0.613, 1.2     # not above a pixel centre
    n, intensity = 40.0, 1.5
    scene = make_scene(
        width=W, height=H, camera=ortho_camera(view),
        lights=[{"type": "point", "position": [xl, yl, h], "spectrum": "D65",
                 "intensity": intensity}],
        materials={"s": {"kd": 0.0, "ka": 0.0, "ks": 1.0, "shininess": n, "specular": model}},
        objects=[facing_plane("s", 8.0, 1, "phong")])
    r = render(scene, samples=8)
    xs, ys = ortho_pixel_centres(view, W, H)
    L = unit(np.stack([xl - xs, yl - ys, np.full_like(xs, h)], axis=-1))
    lz = L[..., 2]                      # N = V = (0, 0, 1)
    if model == "phong":
        spec = lz ** n                  # V·R = 2(N·L)(N·V) − V·L = L_z
    else:
        spec = np.sqrt((1.0 + lz) / 2.0) ** n   # N·H with H = (L + V)/|L + V|
    expected = intensity * spec
    np.testing.assert_allclose(r.xyz[..., 1], expected, rtol=RTOL, atol=1e-7)
    # the mirror point is directly below the light; the peak is the pixel containing it
    i_peak, j_peak = np.unravel_index(np.argmax(r.xyz[..., 1]), (H, W))
    j_expect = int(math.floor((xl + view * W / H / 2) / (view / H)))
    i_expect = int(math.floor((view / 2 - yl) / (view / H)))
    assert (i_peak, j_peak) == (i_expect, j_expect)
    # peak value ks·I·1 up to the offset of the pixel centre from the mirror point
    assert r.xyz[i_peak, j_peak, 1] == pytest.approx(expected[i_expect, j_expect], rel=RTOL)
    # the pixel centre is at most half a pixel diagonal from the mirror point
    r_max = math.sqrt(0.5) * view / H
    lz_min = h / math.hypot(h, r_max)
    floor = lz_min ** n if model == "phong" else math.sqrt((1 + lz_min) / 2) ** n
    assert intensity >= r.xyz[i_peak, j_peak, 1] >= intensity * floor * (1 - RTOL)


@pytest.mark.parametrize("model", ["phong", "blinn"])
def test_specular_peak_perspective(model):
    W, H = 64, 48
    eye, target, up, fov = (0.3, -0.4, 3.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 50.0
    light = np.array([-0.5, 0.6, 1.5])
    n, intensity = 200.0, 1.0
    scene = make_scene(
        width=W, height=H,
        camera={"eye": list(eye), "target": list(target), "up": list(up), "fov": fov},
        lights=[{"type": "point", "position": light.tolist(), "spectrum": "D65",
                 "intensity": intensity}],
        materials={"s": {"kd": 0.0, "ka": 0.0, "ks": 1.0, "shininess": n, "specular": model}},
        objects=[facing_plane("s", 8.0, 1, "phong")])
    r = render(scene, samples=8)
    assert r.mask.all()
    # analytic image: the world point of each pixel is the ray's hit on z = 0
    E = np.asarray(eye)
    rays = perspective_rays(eye, target, up, fov, W, H)
    P = E + (-E[2] / rays[..., 2])[..., None] * rays
    L = unit(light - P)
    V = unit(E - P)
    N = np.array([0.0, 0.0, 1.0])
    if model == "phong":
        R = 2.0 * (L @ N)[..., None] * N - L
        x = np.einsum("...k,...k", V, R)
    else:
        x = unit(L + V) @ N
    expected = intensity * np.clip(x, 0, 1) ** n
    np.testing.assert_allclose(r.xyz[..., 1], expected, rtol=RTOL, atol=1e-7)
    # the mirror point: where the line from the eye to the light's mirror image crosses z = 0
    mirror = light * np.array([1.0, 1.0, -1.0])
    t = E[2] / (E[2] - mirror[2])
    Pm = E + t * (mirror - E)
    # check: at Pm the reflected light direction points at the eye
    Lm, Vm = unit(light - Pm), unit(E - Pm)
    np.testing.assert_allclose(2 * Lm[2] * N - Lm, Vm, atol=1e-12)
    rx, ry = project_perspective(Pm, eye, target, up, fov, W, H)
    i_peak, j_peak = np.unravel_index(np.argmax(r.xyz[..., 1]), (H, W))
    assert (i_peak, j_peak) == (int(math.floor(ry)), int(math.floor(rx)))
    assert r.xyz[i_peak, j_peak, 1] == pytest.approx(expected[i_peak, j_peak], rel=RTOL)
    assert r.xyz[i_peak, j_peak, 1] > 0.9 * intensity


# ============================================================ 5. Gouraud = Phong at vertices

def _phong_equation(P, N, V, light_pos, light_xyz, kd, ks, n, att=(1.0, 0.0, 0.0)):
    """XYZ of the lighting equation (no ambient) at points P (..., 3) for one point light."""
    Lv = light_pos - P
    d = np.linalg.norm(Lv, axis=-1)
    L = Lv / d[..., None]
    denom = att[0] + att[1] * d + att[2] * d * d
    f = np.where(denom <= 1.0, 1.0, 1.0 / np.where(denom > 0, denom, 1.0))
    ndl = np.einsum("...k,...k", N, L)
    R = 2.0 * ndl[..., None] * N - L
    vr = np.clip(np.einsum("...k,...k", V, R), 0.0, None)
    spec = np.where(ndl > 0, vr ** n, 0.0)
    g = f * (kd * np.maximum(ndl, 0.0) + ks * spec)
    return g[..., None] * light_xyz


def test_gouraud_equals_phong_at_vertices():
    W = H = 33
    view = 4.125                        # 0.125 world units per pixel (exact in binary)
    # plane of size 3 with 4 subdivisions: vertices every 0.75 = 6 pixels, on pixel centres
    light = np.array([0.3, 0.2, 0.4])   # close to the surface: strong variation
    kd, ks, n, intensity = 0.6, 0.4, 10.0, 1.0
    base = dict(width=W, height=H, camera=ortho_camera(view), samples=301,
                lights=[{"type": "point", "position": light.tolist(), "spectrum": "D65",
                         "intensity": intensity, "attenuation": [0.2, 0.3, 0.4]}],
                materials={"m": {"kd": kd, "ks": ks, "ka": 0.0, "shininess": n}})
    g = render(make_scene(objects=[facing_plane("m", 3.0, 4, "gouraud")], **base))
    p = render(make_scene(objects=[facing_plane("m", 3.0, 4, "phong")], **base))
    xs, ys = ortho_pixel_centres(view, W, H)
    grid = -1.5 + 0.75 * np.arange(5)
    vertex_px = []
    for vx in grid[1:-1]:               # interior vertices (the outer edge follows the
        for vy in grid[1:-1]:           # top-left rule and may not be drawn)
            j = int(np.argmin(np.abs(xs[0] - vx)))
            i = int(np.argmin(np.abs(ys[:, 0] - vy)))
            # the vertex is on a pixel centre (up to the rounding of the centre's coordinate)
            assert abs(xs[i, j] - vx) < 1e-12 and abs(ys[i, j] - vy) < 1e-12
            vertex_px.append((i, j))
    ii, jj = np.array(vertex_px).T
    np.testing.assert_allclose(g.xyz[ii, jj], p.xyz[ii, jj], rtol=RTOL)
    # both equal the equation at the vertex
    P = np.stack([xs[ii, jj], ys[ii, jj], np.zeros(ii.size)], axis=-1)
    expected = _phong_equation(P, np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.0]), light,
                               intensity * white_xyz("D65"), kd, ks, n, att=(0.2, 0.3, 0.4))
    np.testing.assert_allclose(p.xyz[ii, jj], expected, rtol=RTOL)
    # Phong shading everywhere is the equation at the pixel's point
    P_all = np.stack([xs, ys, np.zeros_like(xs)], axis=-1)
    inside = (np.abs(xs) < 1.5) & (np.abs(ys) < 1.5)
    exp_all = _phong_equation(P_all, np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.0]), light,
                              intensity * white_xyz("D65"), kd, ks, n, att=(0.2, 0.3, 0.4))
    np.testing.assert_allclose(p.xyz[inside], exp_all[inside], rtol=RTOL)
    # ... and between the vertices Gouraud's linear interpolation differs measurably
    both = g.mask & p.mask
    rel = np.abs(g.xyz[..., 1] - p.xyz[..., 1])[both] / p.xyz[..., 1][both]
    assert rel.max() > 0.05


def test_gouraud_sphere_equals_phong_at_projected_vertices():
    """A coarse icosphere, orthographic: the sphere is moved so that one chosen vertex projects
    exactly onto the centre of pixel (16, 16); there Gouraud (the vertex colour) and Phong
    (the equation with the interpolated normal, which is the vertex normal) agree."""
    W = H = 33
    view = 3.3
    xs, ys = ortho_pixel_centres(view, W, H)
    cx, cy = xs[16, 16], ys[16, 16]
    kw = dict(width=W, height=H, camera=ortho_camera(view), samples=8,
              lights=[{"type": "point", "position": [1.0, 1.5, 2.0], "spectrum": "D65",
                       "intensity": 2.0, "attenuation": [0.3, 0.2, 0.1]}],
              materials={"m": {"kd": 0.7, "ks": 0.3, "ka": 0.0, "shininess": 8.0}})

    def sphere(shading, shift=(0.0, 0.0)):
        return [{"mesh": "sphere", "params": {"radius": 1.0, "subdivisions": 1}, "material": "m",
                 "shading": shading, "translate": [shift[0], shift[1], 0.0]}]

    verts = make_scene(objects=sphere("phong"), **kw).objects[0].mesh.vertices
    light = np.array(kw["lights"][0]["position"])
    chosen = []
    for v in verts:
        shift = (cx - v[0], cy - v[1])
        lit = unit(v) @ unit(light - (v + [shift[0], shift[1], 0.0]))  # radial ≈ vertex normal
        if v[2] > 0.7 and lit > 0.2:   # z > 0.7: the whole vertex fan faces the camera
            chosen.append((v, shift))
    assert len(chosen) >= 4
    largest_gap = 0.0
    for v, shift in chosen[:6]:
        g = render(make_scene(objects=sphere("gouraud", shift), **kw))
        p = render(make_scene(objects=sphere("phong", shift), **kw))
        assert g.mask[16, 16] and p.xyz[16, 16, 1] > 0.01
        np.testing.assert_allclose(g.xyz[16, 16], p.xyz[16, 16], rtol=RTOL)
        both = g.mask & p.mask
        gap = np.abs(g.xyz[..., 1] - p.xyz[..., 1])[both] / np.maximum(p.xyz[..., 1][both], 1e-3)
        largest_gap = max(largest_gap, gap.max())
    assert largest_gap > 0.05   # elsewhere the two models differ


# ============================================================ 6. flat shading

def test_flat_shading_constant_per_face_and_equals_centroid_equation():
    from engine.camera import camera_frame
    from engine.kernels.raster import Projection, rasterize

    W, H = 80, 64
    eye, fov = np.array([0.5, 0.8, 4.0]), 35.0
    light = np.array([2.0, 3.0, 2.5])
    kd, ks, ka, n = 0.6, 0.5, 0.3, 20.0
    intensity, amb_i = 3.0, 0.1
    att = (0.5, 0.1, 0.05)
    scene = make_scene(
        width=W, height=H, samples=301,
        camera={"eye": eye.tolist(), "target": [0, 0, 0], "up": [0, 1, 0], "fov": fov},
        lights=[{"type": "point", "position": light.tolist(), "spectrum": "A",
                 "intensity": intensity, "attenuation": list(att)}],
        ambient={"spectrum": "D65", "intensity": amb_i},
        materials={"m": {"kd": kd, "ks": ks, "ka": ka, "shininess": n}},
        objects=[{"mesh": "sphere", "params": {"radius": 1.0, "subdivisions": 1},
                  "material": "m", "shading": "flat"}])
    r = render(scene)
    mesh = scene.objects[0].mesh
    cam = camera_frame(scene.camera, W, H)
    face_id, _, _ = rasterize(cam.to_camera(mesh.vertices), mesh.faces, Projection(near=cam.near, perspective=True, scale_x=cam.scale_x, scale_y=cam.scale_y, width=W, height=H))
    np.testing.assert_array_equal(face_id >= 0, r.mask)
    faces = np.unique(face_id[face_id >= 0])
    assert faces.size > 15
    tri = mesh.vertices[mesh.faces[faces]]
    centroid = tri.mean(axis=1)
    normal = unit(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]))
    # a closed sphere: every visible face is seen from the front
    assert np.all(np.einsum("ij,ij->i", normal, eye - centroid) > 0)
    V = unit(eye - centroid)
    expected = (_phong_equation(centroid, normal, V, light, intensity * white_xyz("A"),
                                kd, ks, n, att=att)
                + ka * amb_i * white_xyz("D65"))
    for k, f in enumerate(faces):
        px = r.xyz[face_id == f]
        assert np.all(px == px[0]), f"face {f} is not constant"
        np.testing.assert_allclose(px[0], expected[k], rtol=RTOL, err_msg=f"face {f}")
    # specular matters for at least one face (so the check covers that term)
    ndl = np.einsum("ij,ij->i", normal, unit(light - centroid))
    R = 2 * ndl[:, None] * normal - unit(light - centroid)
    assert np.max(np.einsum("ij,ij->i", V, R)) > 0.9


# ============================================================ 10. two-sided lighting

@pytest.mark.parametrize("shading", SHADINGS)
def test_plane_seen_from_behind_is_lit_from_the_viewer_side(shading):
    kd, ka, amb_i, intensity = 0.8, 0.5, 0.05, 1.2
    travel = unit([0.3, -0.2, 1.0])   # travels towards +z: from the viewer's side (z < 0)
    cam = ortho_camera(2.0, eye=(0.0, 0.0, -5.0))   # behind a plane that faces +z
    mats = {"m": {"kd": kd, "ka": ka, "ks": 0.0}}
    amb = {"spectrum": "D65", "intensity": amb_i}
    objs = [facing_plane("m", 4.0, 2, shading)]
    lit = render(make_scene(camera=cam, materials=mats, ambient=amb, objects=objs,
                            lights=[{"type": "directional", "direction": travel.tolist(),
                                     "spectrum": "D65", "intensity": intensity}]), samples=16)
    assert lit.mask.all()
    cos = travel[2]                    # flipped normal (0, 0, −1) · L, L = −travel
    np.testing.assert_allclose(lit.xyz[..., 1], intensity * kd * cos + ka * amb_i, rtol=RTOL)
    far = travel * np.array([1.0, 1.0, -1.0])   # travels towards −z: lights only the front
    dark = render(make_scene(camera=cam, materials=mats, ambient=amb, objects=objs,
                             lights=[{"type": "directional", "direction": far.tolist(),
                                      "spectrum": "D65", "intensity": intensity}]), samples=16)
    np.testing.assert_allclose(dark.xyz[..., 1], ka * amb_i, rtol=RTOL)
    # seen from the front, the far-side light is the lit one
    front = render(make_scene(materials=mats, ambient=amb, objects=objs,
                              lights=[{"type": "directional", "direction": far.tolist(),
                                       "spectrum": "D65", "intensity": intensity}]), samples=16)
    np.testing.assert_allclose(front.xyz[..., 1], intensity * kd * cos + ka * amb_i, rtol=RTOL)


def test_point_light_behind_viewed_plane_perspective_phong():
    """Perspective, seen from behind, point light on the viewer's side: Y = kd·I·cos θ."""
    W, H = 40, 30
    eye, fov = np.array([0.2, 0.1, -3.0]), 45.0
    light = np.array([-0.4, 0.5, -1.0])
    kd, intensity = 0.9, 1.0
    scene = make_scene(
        width=W, height=H, camera={"eye": eye.tolist(), "target": [0, 0, 0], "up": [0, 1, 0],
                                   "fov": fov},
        lights=[{"type": "point", "position": light.tolist(), "spectrum": "D65",
                 "intensity": intensity}],
        materials={"m": {"kd": kd, "ka": 0.0, "ks": 0.0}},
        objects=[facing_plane("m", 8.0, 1, "phong")])
    r = render(scene, samples=8)
    assert r.mask.all()
    rays = perspective_rays(eye, [0, 0, 0], [0, 1, 0], fov, W, H)
    P = eye + (-eye[2] / rays[..., 2])[..., None] * rays
    L = unit(light - P)
    expected = kd * intensity * (L @ np.array([0.0, 0.0, -1.0]))
    np.testing.assert_allclose(r.xyz[..., 1], expected, rtol=RTOL)


# ============================================================ 11. linearity in the lights

def _two_light_scene(lights, material=None, **kw):
    return make_scene(
        width=48, height=40,
        camera={"eye": [0.0, 0.5, 4.0], "target": [0, 0, 0], "up": [0, 1, 0], "fov": 40.0},
        lights=lights,
        materials={"m": material or {"kd": "colorchecker:orange", "ks": 0.5, "ka": 0.0,
                                     "shininess": 30.0}},
        objects=[{"mesh": "sphere", "params": {"radius": 1.0, "subdivisions": 2},
                  "material": "m", "shading": "phong"}], **kw)


LIGHT_A = {"type": "point", "position": [2.0, 2.0, 3.0], "spectrum": "FL11", "intensity": 0.8,
           "attenuation": [0.5, 0.1, 0.02]}
LIGHT_B = {"type": "directional", "direction": [-0.5, -0.2, -1.0], "spectrum": "A",
           "intensity": 0.6}


@pytest.mark.parametrize("mode", ["spectral", "rgb"])
@pytest.mark.parametrize("shading", SHADINGS)
def test_doubling_intensity_doubles_radiance_exactly(mode, shading):
    one = render(_two_light_scene([LIGHT_A]), mode=mode, shading=shading)
    two = render(_two_light_scene([dict(LIGHT_A, intensity=2 * LIGHT_A["intensity"])]),
                 mode=mode, shading=shading)
    assert one.mask.sum() > 500
    assert np.max(one.xyz) > 0.05
    np.testing.assert_array_equal(two.xyz, 2.0 * one.xyz)


@pytest.mark.parametrize("mode", ["spectral", "rgb"])
def test_two_lights_add(mode):
    a = render(_two_light_scene([LIGHT_A]), mode=mode)
    b = render(_two_light_scene([LIGHT_B]), mode=mode)
    ab = render(_two_light_scene([LIGHT_A, LIGHT_B]), mode=mode)
    assert np.max(a.xyz) > 0.05 and np.max(b.xyz) > 0.05
    np.testing.assert_allclose(ab.xyz, a.xyz + b.xyz, rtol=1e-6, atol=1e-7)


def test_ambient_adds_to_lights():
    mat = {"kd": "colorchecker:orange", "ks": 0.5, "shininess": 30.0}   # ka defaults to kd
    lit = render(_two_light_scene([LIGHT_A], material=mat), samples=301)
    amb = render(_two_light_scene([LIGHT_A], material=mat,
                                  ambient={"spectrum": "D65", "intensity": 0.2}), samples=301)
    # ambient term: ka ⊙ Ia; ka defaults to kd (the orange patch)
    term = 0.2 * colour_xyz(patch("orange"), "D65")
    m = lit.mask
    np.testing.assert_allclose(amb.xyz[m] - lit.xyz[m], np.broadcast_to(term, (m.sum(), 3)),
                               rtol=RTOL, atol=1e-6)  # atol: float32 rounding of the sums


# ============================================================ 12. spectral output

@pytest.mark.parametrize("n, placement", [(31, "box"), (8, "box"), (16, "midpoint"), (301, "box")])
def test_spectrum_output_integrates_to_xyz(n, placement):
    scene = _two_light_scene([LIGHT_A, LIGHT_B], background=0.3)
    plain = render(scene, samples=n, placement=placement)
    assert plain.spectrum is None
    r = render(scene, spectrum=True, samples=n, placement=placement)
    assert r.spectrum is not None
    assert r.spectrum.shape == (40, 48, n) and r.spectrum.dtype == np.float32
    assert np.all(np.isfinite(r.spectrum))
    np.testing.assert_allclose(r.spectrum.astype(float) @ r.sampling.xyz_weights, r.xyz,
                               rtol=RTOL, atol=1e-7)
    np.testing.assert_allclose(r.xyz, plain.xyz, rtol=RTOL, atol=1e-7)
    # bin centres of N equal bins over [399.5, 700.5] nm
    edges = np.linspace(399.5, 700.5, n + 1)
    np.testing.assert_allclose(r.wavelengths, 0.5 * (edges[1:] + edges[:-1]), atol=1e-9)


def test_spectrum_output_white_diffuser_is_the_normalised_light():
    """A white diffuser lit head-on by D65 (I = 1) at N = 301: the pixel spectrum is D65
    scaled to unit luminance, i.e. S / sum(S·ȳ) per nm."""
    scene = make_scene(lights=[{"type": "directional", "direction": [0, 0, -1],
                                "spectrum": "D65", "intensity": 1.0}], width=8, height=8)
    r = render(scene, spectrum=True, samples=301)
    s = illuminant("D65").values
    expected = s / (s @ cmfs_aligned().values[:, 1])
    np.testing.assert_allclose(r.spectrum.reshape(-1, 301), np.broadcast_to(expected, (64, 301)),
                               rtol=RTOL)


def test_spectrum_output_needs_spectral_mode():
    with pytest.raises(SceneError, match="spectral"):
        render(_two_light_scene([LIGHT_A]), spectrum=True, mode="rgb")


# ============================================================ background, finiteness

@pytest.mark.parametrize("background", [0.0, 0.5, 1.0])
def test_background_is_reflectance_under_unit_d65(background):
    scene = make_scene(objects=[], background=background, width=8, height=6)
    r = render(scene, samples=301)
    assert not r.mask.any() and np.all(r.object_id == -1)
    np.testing.assert_allclose(r.xyz.reshape(-1, 3),
                               np.broadcast_to(background * white_xyz("D65"), (48, 3)),
                               rtol=RTOL, atol=1e-12)


def test_render_results_are_finite_for_edge_cases():
    """Light on the surface, shininess 0, light opposite the viewer (Blinn H = 0): finite."""
    scene = make_scene(
        width=33, height=33, camera=ortho_camera(2.0),
        lights=[{"type": "point", "position": [0.0, 0.0, 0.0], "spectrum": "D65", "intensity": 1.0,
                 "attenuation": [0.0, 0.0, 0.0]},
                {"type": "directional", "direction": [0.0, 0.0, 1.0], "spectrum": "A",
                 "intensity": 1.0}],
        materials={"m": {"kd": 0.5, "ks": 0.5, "shininess": 0.0, "specular": "blinn"}},
        objects=[facing_plane("m", 4.0, 2, "phong")])
    for shading in SHADINGS:
        r = render(scene, shading=shading)
        assert np.all(np.isfinite(r.xyz)) and np.all(np.isfinite(r.rgb))


@pytest.mark.parametrize("model", ["phong", "blinn"])
def test_shininess_zero_gives_full_specular_where_lit(model):
    """x^0 = 1: with n = 0 the specular factor is 1 wherever N·L > 0 (shading.py)."""
    travel = unit([0.5, 0.2, -1.0])
    intensity, kd, ks = 0.9, 0.3, 0.4
    scene = make_scene(
        lights=[{"type": "directional", "direction": travel.tolist(), "spectrum": "D65",
                 "intensity": intensity}],
        materials={"m": {"kd": kd, "ks": ks, "ka": 0.0, "shininess": 0.0, "specular": model}},
        objects=[facing_plane("m", 4.0, 1, "phong")], width=16, height=16)
    r = render(scene, samples=8)
    np.testing.assert_allclose(r.xyz[..., 1], intensity * (kd * -travel[2] + ks), rtol=RTOL)


# ------------------------------------------------------------------------- ambient only

@pytest.mark.parametrize("mode", ["spectral", "exact", "rgb"])
@pytest.mark.parametrize("shading", SHADINGS)
def test_ambient_only_scene_renders_ka_times_ia_exactly(mode, shading):
    """No [[light]] at all (the lecture's first model, I = k_a·I_a): every covered pixel is
    the ambient term, the same at every pixel and in every shading model, and finite. A grey
    k_a = 0.5 under ambient D65 of intensity 0.2 has Y = 0.1 (RGB mode: half its white
    diffuser's Y, :func:`rgb_mode_white_y`); in exact mode a
    ColorChecker k_a gives colour-science's XYZ of the patch under D65, scaled to Y_white = 0.2."""
    materials = {"grey": {"kd": 0.5}, "red": {"kd": 0.5, "ka": "colorchecker:red"}}
    objects = [{"mesh": "plane", "params": {"size": 1.0}, "material": "grey", "shading": shading,
                "translate": [-0.6, 0.0, 0.0], "rotate": [90.0, 0.0, 0.0]},
               {"mesh": "sphere", "params": {"subdivisions": 2, "radius": 0.5},
                "material": "red", "shading": shading, "translate": [0.6, 0.0, 0.0]}]
    scene = scene_from_dict({"render": {"width": 48, "height": 24},
                             "camera": ortho_camera(1.5), "ambient": {"intensity": 0.2},
                             "material": materials, "object": objects})
    for _ in range(2):  # uninitialised memory showed differently from one run to the next
        result = render(scene, mode=mode)
        assert np.isfinite(result.xyz).all() and np.isfinite(result.rgb).all()
        grey = result.xyz[result.object_id == 0]
        red = result.xyz[result.object_id == 1]
        assert grey.shape[0] > 50 and red.shape[0] > 50
        assert np.ptp(grey, axis=0).max() == 0.0 and np.ptp(red, axis=0).max() == 0.0
        y_white = rgb_mode_white_y("D65", 0.2) if mode == "rgb" else 0.2
        np.testing.assert_allclose(grey[0, 1], 0.5 * y_white, rtol=RTOL)
        if mode == "exact":
            expected = 0.2 * colour_xyz(patch("red"), "D65") / white_xyz("D65")[1]
            np.testing.assert_allclose(red[0], expected, rtol=RTOL)
