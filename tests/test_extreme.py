"""Stiff and extreme cases, each against its analytic value (issue: numerical stability).

Every render here is small (16×12) and, unless a case needs perspective, seen through an
orthographic camera at z = 5 looking down −z with a view height of 12 world units, so that
pixel (row i, column j) is centred on the world point

    x_j = j + 0.5 − 8,   y_i = 6 − (i + 0.5)

of the plane z = 0, and the view vector is V = (0, 0, 1) everywhere. Materials and lights use
constant spectra (or say why not), so the luminance of every term is its scalar factor times
the light's intensity, independently of N: for a light of intensity I and a material
(kd, ks), Y = I·(kd·g + ks·h) with g = f·max(N·L, 0), h = f·spec (docs/shading.md).

Expected values are computed here from the geometry and the equation, never copied from the
engine; colorimetric ones come from colour-science directly. float32 outputs: RTOL = 2e-6.
"""

from __future__ import annotations

import math
from pathlib import Path

import colour
import numpy as np
import pytest
from PIL import Image

import spectra
from engine import render, scene_from_dict
from engine.output.exr import read_exr, write_rgb_exr
from engine.output import save_result

W, H = 16, 12
RTOL = 2e-6
FLOAT32_MAX = float(np.finfo(np.float32).max)
OBSERVER = "CIE 1931 2 Degree Standard Observer"
SHAPE = colour.SpectralShape(400, 700, 1)
CMF = colour.MSDS_CMFS[OBSERVER].copy().align(SHAPE).values  # (301, 3), 400..700 nm
SRGB_M = np.asarray(colour.RGB_COLOURSPACES["sRGB"].matrix_XYZ_to_RGB)
SHADINGS = ("flat", "gouraud", "phong")

X = np.arange(W) + 0.5 - W / 2          # world x of the pixel-centre columns
Y = H / 2 - (np.arange(H) + 0.5)        # world y of the pixel-centre rows
PX, PY = np.meshgrid(X, Y)              # (H, W)


# --------------------------------------------------------------------------- scene helpers

def ortho(view_height: float = 12.0, **kw) -> dict:
    return {"projection": "orthographic", "eye": [0.0, 0.0, 5.0], "target": [0.0, 0.0, 0.0],
            "up": [0.0, 1.0, 0.0], "height": view_height, **kw}


def plane(material: str = "m", size: float = 40.0, shading: str = "phong", **kw) -> dict:
    """The plane primitive turned to z = 0, facing +z (towards the camera)."""
    return {"mesh": "plane", "rotate": [90.0, 0.0, 0.0], "material": material,
            "params": {"size": size}, "shading": shading, **kw}


def directional(travel, intensity: float = 1.0, **kw) -> dict:
    return {"type": "directional", "direction": list(map(float, travel)), "intensity": intensity, **kw}


def point(position, intensity: float = 1.0, attenuation=(1.0, 0.0, 0.0), **kw) -> dict:
    return {"type": "point", "position": list(map(float, position)), "intensity": intensity,
            "attenuation": list(map(float, attenuation)), **kw}


def make(objects, lights=(), materials=None, camera=None, ambient=None, base_dir=".", **render_kw):
    data = {"render": {"width": W, "height": H, **render_kw}, "camera": camera or ortho(),
            "light": list(lights), "material": materials or {"m": {"kd": 1.0, "ka": 0.0}},
            "object": list(objects)}
    if ambient is not None:
        data["ambient"] = ambient
    return scene_from_dict(data, base_dir=base_dir)


def luminance(scene, **kw) -> np.ndarray:
    r = render(scene, **kw)
    assert np.isfinite(r.xyz).all() and np.isfinite(r.rgb).all()
    return r.xyz[..., 1].astype(np.float64)


def write_obj(path: Path, vertices, faces, normals=None) -> Path:
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in vertices]
    if normals is not None:
        lines += [f"vn {x!r} {y!r} {z!r}" for x, y, z in normals]
        lines += [f"f {a}//{a} {b}//{b} {c}//{c}" for a, b, c in (np.asarray(faces) + 1)]
    else:
        lines += [f"f {a} {b} {c}" for a, b, c in (np.asarray(faces) + 1)]
    path.write_text("\n".join(lines) + "\n")
    return path


def light_at_angle(theta: float) -> list[float]:
    """Travel direction of a directional light whose L makes angle theta with N = +z in x–z."""
    return [math.sin(theta), 0.0, -math.cos(theta)]


# ------------------------------------------------------------------------------ specular

@pytest.mark.parametrize("specular", ["phong", "blinn"])
def test_shininess_0_is_constant_on_lit_side_and_0_pow_0_is_1(specular):
    """0^0 = 1: with n = 0, spec = 1 wherever N·L > 0 — also where V·R < 0 (Phong) — and
    with n = 1 the same geometry gives max(V·R, 0) = 0 / (N·H)^1 = N·H.

    Plane tilted 60° about y: N = (sin 60°, 0, cos 60°); light from the camera, L = V = +z:
    N·L = 1/2, R = 2(N·L)N − L is 120° from V (V·R = −1/2), H = V (N·H = 1/2)."""
    kd, ks, intensity = 0.5, 0.3, 2.0
    mats = {"m": {"kd": kd, "ks": ks, "ka": 0.0, "shininess": 0.0, "specular": specular},
            "m1": {"kd": kd, "ks": ks, "ka": 0.0, "shininess": 1.0, "specular": specular}}
    lights = [directional([0, 0, -1], intensity)]
    tilted = dict(plane(), rotate=[90.0, 60.0, 0.0])
    far = ortho(eye=[0.0, 0.0, 50.0])  # the tilted plane reaches z = ±17
    y0 = luminance(make([tilted], lights, mats, camera=far))
    y1 = luminance(make([dict(tilted, material="m1")], lights, mats, camera=far))
    np.testing.assert_allclose(y0, intensity * (kd * 0.5 + ks * 1.0), rtol=RTOL)
    spec1 = 0.0 if specular == "phong" else 0.5
    np.testing.assert_allclose(y1, intensity * (kd * 0.5 + ks * spec1), rtol=RTOL, atol=1e-7)


@pytest.mark.parametrize("shading", SHADINGS)
@pytest.mark.parametrize("specular", ["phong", "blinn"])
def test_shininess_1(shading, specular):
    """n = 1: spec = V·R = cos θ (Phong) or N·H = cos(θ/2) (Blinn) for L at θ = 50° from N = V."""
    theta, kd, ks, intensity = math.radians(50.0), 0.4, 0.5, 3.0
    mats = {"m": {"kd": kd, "ks": ks, "ka": 0.0, "shininess": 1.0, "specular": specular}}
    y = luminance(make([plane(shading=shading)], [directional(light_at_angle(theta), intensity)], mats))
    spec = math.cos(theta) if specular == "phong" else math.cos(theta / 2)
    np.testing.assert_allclose(y, intensity * (kd * math.cos(theta) + ks * spec), rtol=RTOL)


@pytest.mark.parametrize("n", [128.0, 1e4, 1e6])
@pytest.mark.parametrize("specular", ["phong", "blinn"])
def test_high_shininess_off_axis_head_on_and_underflow(n, specular):
    """x^n for huge n: exactly 1 head-on (x = 1, no 1^∞ trouble), cos^n at θ = 1/√n (≈ e^-1/2
    for Phong), and exactly 0 where it underflows (θ = 60°), never NaN."""
    ks, intensity = 1.0, 1.0
    mats = {"m": {"kd": 0.0, "ks": ks, "ka": 0.0, "shininess": n, "specular": specular}}

    def spec_y(theta):
        return luminance(make([plane()], [directional(light_at_angle(theta), intensity)], mats))

    np.testing.assert_allclose(spec_y(0.0), intensity * ks, rtol=RTOL)
    theta = 1.0 / math.sqrt(n)
    x = math.cos(theta) if specular == "phong" else math.cos(theta / 2)
    np.testing.assert_allclose(spec_y(theta), intensity * ks * x ** n, rtol=1e-5)
    far = spec_y(math.radians(60.0))
    expected = (0.5 if specular == "phong" else math.cos(math.radians(30.0))) ** n
    np.testing.assert_allclose(far, expected, rtol=1e-5, atol=1e-37)
    if n >= 1e4:
        assert np.all(far == 0.0)  # underflows in float64 already


@pytest.mark.parametrize("specular", ["phong", "blinn"])
@pytest.mark.parametrize("n", [0.0, 32.0])
def test_light_exactly_opposite_the_viewer(tmp_path, specular, n):
    """L = −V: the Blinn half-vector L + V has zero length. A quad facing the camera carries
    file normals N = −z (pointing away from it), so a light behind it (travelling +z, L = −z)
    gives N·L = 1. Expected: diffuse kd·I, and spec = 0 for n > 0 (no highlight: H undefined;
    Phong's R = −z is opposite V); for n = 0 the term is 1 on the whole lit side (0^0 = 1)."""
    write_obj(tmp_path / "quad.obj", [(-9, -7, 0), (9, -7, 0), (9, 7, 0), (-9, 7, 0)],
                     [(0, 1, 2), (0, 2, 3)], normals=[(0, 0, -1)] * 4)
    kd, ks, intensity = 0.5, 0.25, 2.0
    mats = {"m": {"kd": kd, "ks": ks, "ka": 0.0, "shininess": n, "specular": specular}}
    obj = {"mesh": "quad.obj", "material": "m", "normals": "file", "shading": "phong"}
    y = luminance(make([obj], [directional([0, 0, 1], intensity)], mats, base_dir=tmp_path))
    np.testing.assert_allclose(y, intensity * (kd + (ks if n == 0.0 else 0.0)), rtol=RTOL)


# ----------------------------------------------------------------------- grazing, N·L = 0

@pytest.mark.parametrize("shading", SHADINGS)
def test_grazing_light_n_dot_l_1e_minus_7(shading):
    """N·L = 1e-7: Y = I·(kd·1e-7 + ks·(V·R)^1) with V·R = N·L = 1e-7 (n = 1), no loss."""
    c = 1e-7
    travel = [math.sqrt(1.0 - c * c), 0.0, -c]
    mats = {"m": {"kd": 0.6, "ks": 0.4, "ka": 0.0, "shininess": 1.0}}
    y = luminance(make([plane(shading=shading)], [directional(travel, 5.0)], mats))
    np.testing.assert_allclose(y, 5.0 * (0.6 + 0.4) * c, rtol=1e-6)


@pytest.mark.parametrize("shading", SHADINGS)
@pytest.mark.parametrize("nl", [0.0, -1e-9])
def test_n_dot_l_zero_or_just_negative_gives_ambient_only(shading, nl):
    """N·L = 0 exactly (and just below): no diffuse and no specular — even with n = 0, whose
    0^0 = 1 applies only where N·L > 0. Only the ambient term ka·Ia remains."""
    travel = [math.sqrt(1.0 - nl * nl), 0.0, -nl]  # L = −travel: N·L = nl
    mats = {"m": {"kd": 1.0, "ks": 1.0, "ka": 0.5, "shininess": 0.0}}
    y = luminance(make([plane(shading=shading)], [directional(travel, 100.0)], mats,
                       ambient={"spectrum": "D65", "intensity": 0.2}))
    np.testing.assert_allclose(y, 0.5 * 0.2, rtol=RTOL)


# ---------------------------------------------------------------- point lights, attenuation

@pytest.mark.parametrize("att", [(0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (0.0, 0.0, 0.0)])
@pytest.mark.parametrize("shading", SHADINGS)
def test_point_light_on_the_surface(att, shading):
    """A point light lying in the plane z = 0 (exactly on the pixel centre (0.5, 0.5)): L lies
    in the plane, N·L = 0 at every other point and d = 0 at its own, so the image is the
    ambient term everywhere — with c1 = 0 (f = 1/d² → ∞ clamped to 1) and with
    c1 = c2 = c3 = 0 (denominator 0 → f = 1)."""
    mats = {"m": {"kd": 1.0, "ks": 1.0, "ka": 0.5, "shininess": 0.0}}
    y = luminance(make([plane(shading=shading)], [point([0.5, 0.5, 0.0], 1e6, att)], mats,
                       ambient={"spectrum": "D65", "intensity": 0.2}))
    np.testing.assert_allclose(y, 0.1, rtol=RTOL)


@pytest.mark.parametrize("att", [(0.0, 0.0, 1.0), (0.0, 1.0, 0.0), (0.0, 0.0, 0.0)])
def test_point_light_just_above_the_surface(att):
    """Light at height h = 1e-9 above the pixel centre (0.5, 0.5); per pixel (Phong)
    d = √(ρ² + h²), N·L = h/d, f = min(1/(c1 + c2·d + c3·d²), 1): Y = I·kd·f·h/d. Right
    under the light d = h, f = 1 (clamped) and Y = I·kd; elsewhere Y ≈ I·kd·h/d^3 for c3."""
    h, intensity, kd = 1e-9, 2.0, 0.5
    mats = {"m": {"kd": kd, "ks": 0.0, "ka": 0.0}}
    y = luminance(make([plane()], [point([0.5, 0.5, h], intensity, att)], mats))
    d = np.sqrt((PX - 0.5) ** 2 + (PY - 0.5) ** 2 + h * h)
    denom = att[0] + att[1] * d + att[2] * d * d
    f = np.where(denom <= 1.0, 1.0, 1.0 / np.where(denom > 0, denom, 1.0))
    np.testing.assert_allclose(y, intensity * kd * f * h / d, rtol=1e-5)
    assert y[5, 8] == pytest.approx(intensity * kd, rel=RTOL)  # the pixel under the light


def test_attenuation_all_zero_is_no_attenuation():
    """c1 = c2 = c3 = 0: the denominator is 0 everywhere, f = 1 (the clamp), so a point light
    at height 2 gives Y = I·kd·N·L = I·kd·2/d at every pixel (Phong)."""
    mats = {"m": {"kd": 0.5, "ks": 0.0, "ka": 0.0}}
    y = luminance(make([plane()], [point([0.0, 0.0, 2.0], 3.0, (0, 0, 0))], mats))
    d = np.sqrt(PX ** 2 + PY ** 2 + 4.0)
    np.testing.assert_allclose(y, 3.0 * 0.5 * 2.0 / d, rtol=1e-5)


# ----------------------------------------------------------------------- degenerate meshes

def _head_on(intensity=2.0):
    return [directional([0, 0, -1], intensity)]


@pytest.mark.parametrize("process", [False, True])
@pytest.mark.parametrize("shading", SHADINGS)
def test_zero_area_and_duplicate_vertex_triangles_draw_nothing(tmp_path, process, shading):
    """Collinear vertices, two coincident vertices and a face naming one vertex twice have no
    area: no pixel is covered and the image is the background (0.25 → Y = 0.25)."""
    verts = [(-8, -3, 0), (8, -3, 0), (0, -3, 0),        # collinear
             (1, 1, 0), (1, 1, 0), (3, 3, 0),            # two coincident vertices
             (-5, 2, 0), (-2, 4, 0)]                     # used as (6, 6, 7)
    write_obj(tmp_path / "degenerate.obj", verts, [(0, 1, 2), (3, 4, 5), (6, 6, 7)])
    scene = make([{"mesh": "degenerate.obj", "material": "m", "process": process, "shading": shading}],
                 _head_on(), base_dir=tmp_path, background=0.25)
    r = render(scene)
    assert not r.mask.any()
    np.testing.assert_allclose(r.xyz[..., 1], 0.25, rtol=RTOL)
    assert np.isfinite(r.xyz).all() and np.isfinite(r.rgb).all()


@pytest.mark.parametrize("shading", SHADINGS)
def test_sliver_triangle(tmp_path, shading):
    """A 2e-6 thin sliver along the row of pixel centres y = 0.5 (row 5): A = (−8, 0.5−ε),
    B = (8, 0.5−ε), C = (8, 0.5+ε). The centre (x, 0.5) is inside iff it lies below AC, i.e.
    x > 0: exactly columns 8..15 of row 5 are covered, each with Y = I·kd (normal +z)."""
    eps = 1e-6
    write_obj(tmp_path / "sliver.obj", [(-8, 0.5 - eps, 0), (8, 0.5 - eps, 0), (8, 0.5 + eps, 0)],
              [(0, 1, 2)])
    scene = make([{"mesh": "sliver.obj", "material": "m", "shading": shading}], _head_on(2.0),
                 {"m": {"kd": 0.5, "ka": 0.0}}, base_dir=tmp_path)
    r = render(scene)
    expected = np.zeros((H, W), bool)
    expected[5, 8:] = True
    np.testing.assert_array_equal(r.mask, expected)
    np.testing.assert_allclose(r.xyz[..., 1][expected], 1.0, rtol=RTOL)
    assert np.all(r.xyz[..., 1][~expected] == 0.0)


@pytest.mark.parametrize("shading", SHADINGS)
def test_duplicate_vertices_render_like_the_clean_mesh(tmp_path, shading):
    """A quad whose two triangles use separate copies of the shared vertices (process = false
    keeps them) renders exactly like the welded quad: same coverage (watertight), same value."""
    corners = [(-5, -3, 0), (5, -3, 0), (5, 3, 0), (-5, 3, 0)]
    write_obj(tmp_path / "welded.obj", corners, [(0, 1, 2), (0, 2, 3)])
    write_obj(tmp_path / "split.obj", corners + [corners[0], corners[2]], [(0, 1, 2), (4, 5, 3)])
    kw = dict(lights=_head_on(), base_dir=tmp_path)
    a = render(make([{"mesh": "welded.obj", "material": "m", "shading": shading}], **kw))
    b = render(make([{"mesh": "split.obj", "material": "m", "shading": shading, "process": False}], **kw))
    inside = (np.abs(PX) < 5) & (np.abs(PY) < 3)
    np.testing.assert_array_equal(a.mask, inside)
    np.testing.assert_array_equal(b.mask, inside)
    np.testing.assert_array_equal(a.xyz, b.xyz)
    np.testing.assert_allclose(b.xyz[..., 1][inside], 2.0, rtol=RTOL)


@pytest.mark.parametrize("shading", SHADINGS)
def test_vertex_normals_that_cancel_to_zero(tmp_path, shading):
    """A sheet folded back onto itself (the same quad twice, once with each winding): every
    vertex's face normals cancel, so its vertex normal is undefined (exactly 0). Every shading
    falls back to the face normal and the sheet is lit like a plane: Y = I·kd·N·L."""
    corners = [(-9, -7, 0), (9, -7, 0), (9, 7, 0), (-9, 7, 0)]
    write_obj(tmp_path / "fold.obj", corners, [(0, 1, 2), (0, 2, 3), (0, 2, 1), (0, 3, 2)])
    theta = math.radians(40.0)
    scene = make([{"mesh": "fold.obj", "material": "m", "shading": shading, "process": False}],
                 [directional(light_at_angle(theta), 2.0)], {"m": {"kd": 0.5, "ka": 0.0}},
                 base_dir=tmp_path)
    assert np.all(scene.objects[0].mesh.vertex_normals == 0.0)
    y = luminance(scene)
    np.testing.assert_allclose(y, 2.0 * 0.5 * math.cos(theta), rtol=RTOL)


def test_zero_file_normals_fall_back_to_the_face_normal(tmp_path):
    """File normals (0, 0, 0) interpolate to a zero vector: Phong uses the face normal +z."""
    write_obj(tmp_path / "zero_n.obj", [(-9, -7, 0), (9, -7, 0), (9, 7, 0), (-9, 7, 0)],
              [(0, 1, 2), (0, 2, 3)], normals=[(0, 0, 0)] * 4)
    theta = math.radians(30.0)
    scene = make([{"mesh": "zero_n.obj", "material": "m", "normals": "file"}],
                 [directional(light_at_angle(theta), 1.0)], base_dir=tmp_path)
    np.testing.assert_allclose(luminance(scene), math.cos(theta), rtol=RTOL)


# --------------------------------------------------------------------- near plane, cameras

def perspective(eye=(0.0, 0.0, 0.0), target=(0.0, 0.0, -1.0), fov=90.0, near=0.01):
    return {"projection": "perspective", "eye": list(eye), "target": list(target),
            "up": [0.0, 1.0, 0.0], "fov": fov, "near": near}


@pytest.mark.parametrize("shading", SHADINGS)
def test_floor_crossing_the_near_plane(shading):
    """A 1e4-wide floor y = −1 centred under the camera (its two triangles reach far behind
    it, through the near plane). A pixel-centre ray hits the floor in front iff it points
    down: rows 6..11 covered, rows 0..5 not; flat floor lit from above: Y = I·kd."""
    floor = {"mesh": "plane", "material": "m", "params": {"size": 1e4}, "translate": [0, -1, 0],
             "shading": shading}
    r = render(make([floor], [directional([0, -1, 0], 2.0)], {"m": {"kd": 0.5, "ka": 0.0}},
                    camera=perspective()))
    expected = np.zeros((H, W), bool)
    expected[H // 2:] = True
    np.testing.assert_array_equal(r.mask, expected)
    np.testing.assert_allclose(r.xyz[..., 1][expected], 1.0, rtol=RTOL)
    assert np.isfinite(r.xyz).all()


def test_triangles_wholly_behind_the_camera(tmp_path):
    """Geometry entirely behind the eye (and a triangle entirely between eye and near plane)
    is clipped away: nothing covered, background everywhere, never a division by w ≤ 0."""
    write_obj(tmp_path / "behind.obj",
              [(-5, -5, 1), (5, -5, 1), (0, 5, 1),                  # behind (camera looks to −z)
               (-1, -1, -0.005), (1, -1, -0.005), (0, 1, -0.005)],  # in front, nearer than near
              [(0, 1, 2), (3, 4, 5)])
    r = render(make([{"mesh": "behind.obj", "material": "m"}], _head_on(), camera=perspective(),
                    base_dir=tmp_path, background=0.5))
    assert not r.mask.any()
    np.testing.assert_allclose(r.xyz[..., 1], 0.5, rtol=RTOL)


def test_triangle_through_the_eye_projects_to_nothing(tmp_path):
    """A triangle with a vertex exactly at the eye (w = 0) lies in a plane through the eye
    (x = 0): clipped, it projects to the segment x_raster = 8, a pixel boundary, so it covers
    no pixel centre — and produces no NaN from dividing by w = 0."""
    write_obj(tmp_path / "edge_on.obj", [(0, 0, 0), (0, -1, -3), (0, 1, -3)], [(0, 1, 2)])
    r = render(make([{"mesh": "edge_on.obj", "material": "m"}], _head_on(), camera=perspective(),
                    base_dir=tmp_path))
    assert not r.mask.any()
    assert np.isfinite(r.xyz).all()


def test_camera_inside_an_object():
    """Camera at the centre of a 2×2×2 box looking at its far wall z = −1 (fov 60°: every
    ray hits that wall, |x| ≤ tan 30°·4/3 < 1). The wall is seen from inside (a back face),
    shaded with its normal flipped to +z; a light travelling −z gives N·L = 1: Y = I·kd in the
    unshadowed model (shadows = false). With shadows the box's near wall blocks the light:
    the inside of a closed box is dark."""
    for shadows, y in ((False, 1.0), (True, 0.0)):
        r = render(make([{"mesh": "box", "material": "m", "shading": "flat"}],
                        [directional([0, 0, -1], 2.0, shadows=shadows)], {"m": {"kd": 0.5, "ka": 0.0}},
                        camera=perspective(fov=60.0)))
        assert r.mask.all()
        np.testing.assert_allclose(r.xyz[..., 1], y, rtol=RTOL)


# --------------------------------------------------------------------------- empty scenes

@pytest.mark.parametrize("mode", ["spectral", "rgb"])
def test_scene_with_no_objects(mode):
    """No objects: the image is the background, a reflectance under unit-luminance D65 —
    Y = 0.3 — and nothing is covered."""
    r = render(make([], _head_on(), background=0.3), mode=mode)
    assert not r.mask.any() and np.all(r.object_id == -1)
    np.testing.assert_allclose(r.xyz[..., 1], 0.3, rtol=1e-3 if mode == "rgb" else RTOL)


def test_objects_entirely_outside_the_view():
    """Spheres left of, above, and behind the orthographic view volume, and a perspective
    view that looks away from them: nothing covered, background everywhere."""
    objs = [{"mesh": "sphere", "translate": [100.0, 0, 0], "material": "m"},
            {"mesh": "sphere", "translate": [0, 50.0, 0], "material": "m"},
            {"mesh": "sphere", "translate": [0, 0, 20.0], "material": "m"}]   # behind z = 5
    r = render(make(objs, _head_on(), background=0.5))
    assert not r.mask.any()
    np.testing.assert_allclose(r.xyz[..., 1], 0.5, rtol=RTOL)
    r = render(make(objs, _head_on(), camera=perspective(target=(-1.0, 0.0, 0.0), fov=30.0)))
    assert not r.mask.any()


# ----------------------------------------------------------------------------- intensities

@pytest.mark.parametrize("intensity", [1e-30, 1e-10, 1.0, 1e10, 1e30, 1e38])
@pytest.mark.parametrize("mode", ["spectral", "rgb"])
def test_intensities_within_float32(intensity, mode):
    """float32 holds magnitudes up to 3.4e38 (normal numbers down to 1.2e-38): Y = I·kd
    exactly (to float32 rounding) from 1e-30 to 1e38, and nothing is clamped."""
    r = render(make([plane()], _head_on(intensity), {"m": {"kd": 0.5, "ka": 0.0}}), mode=mode)
    np.testing.assert_allclose(r.xyz[..., 1], 0.5 * intensity, rtol=1e-3 if mode == "rgb" else RTOL)
    assert np.isfinite(r.rgb).all() and not r.notes


@pytest.mark.parametrize("intensity", [1e39, 1e300])
def test_intensities_beyond_float32_are_clamped_and_noted(intensity, tmp_path):
    """Beyond float32: each value is clamped to ±3.4028235e38 (so the pixel's chromaticity is
    lost), a note says how many, and every output stays finite (float32 EXR, PNG)."""
    r = render(make([plane()], _head_on(intensity), {"m": {"kd": 1.0, "ka": 0.0}}))
    assert np.all(r.xyz == np.float32(FLOAT32_MAX))
    assert np.isfinite(r.rgb).all() and np.all(np.abs(r.rgb) <= FLOAT32_MAX)
    assert any("float32" in n for n in r.notes)
    save_result(r, tmp_path / "big.exr")
    ch, _ = read_exr(tmp_path / "big.exr")
    assert all(np.isfinite(v).all() for v in ch.values())
    save_result(r, tmp_path / "big.png")
    assert np.all(np.asarray(Image.open(tmp_path / "big.png")) == 255)


def test_intensity_below_float32_flushes_to_zero():
    """1e-300 is a float64 number but below float32's smallest subnormal (1.4e-45): Y = 0."""
    y = luminance(make([plane()], _head_on(1e-300)))
    assert np.all(y == 0.0)


# -------------------------------------------------------------------------- emission lines

@pytest.mark.parametrize("centre", [400.0, 550.5, 700.0])
def test_narrow_lines_keep_their_luminance_at_every_n(centre):
    """0.1 nm lines at the grid's ends and on a cell boundary (550.5 nm), box sampling,
    N = 1..301: the light is seen at every N (no zero-luminance error), its energy
    Σ values·bin width is conserved, and normalised it has Y = I, so a white diffuser lit
    head-on has Y = I. The normalisation the renderer uses is checked at every N, whole
    renders at a spread of N (each render costs a few ms of kernel launches)."""
    spectrum = {"line": centre, "width": 0.1}
    scene = make([plane()], [directional([0, 0, -1], 7.0, spectrum=spectrum)], width=2, height=2)
    line = scene.lights[0].spectrum
    assert line.values.sum() == pytest.approx(1.0, rel=1e-12)  # all inside 399.5–700.5 nm
    for n in range(1, 302):
        s = spectra.make_sampling(n, "box")
        assert s.sample_light(line.values).sum() * (301.0 / n) == pytest.approx(1.0, rel=1e-12)
        light = spectra.normalise_light(line, 7.0, s)
        assert light @ s.xyz_weights[:, 1] == pytest.approx(7.0, rel=1e-12)
    for n in (1, 2, 3, 4, 7, 16, 31, 60, 61, 100, 151, 256, 300, 301):
        np.testing.assert_allclose(render(scene, samples=n).xyz[..., 1], 7.0, rtol=RTOL)


@pytest.mark.parametrize("centre, cells", [(400.0, [0]), (550.5, [150, 151]), (700.0, [300])])
def test_narrow_line_colour_at_n_301_and_n_1(centre, cells):
    """N = 301 is the 1 nm integral: the line's energy sits in the listed cells (split
    equally at 550.5 nm), so XYZ = I·mean(cmf over those cells)/mean(ȳ over them). N = 1
    averages every spectrum over the whole span: XYZ = I·Σcmf/Σȳ, wherever the line is."""
    scene = make([plane()], [directional([0, 0, -1], 1.0, spectrum={"line": centre, "width": 0.1})])
    cmf = CMF[cells].mean(axis=0)
    np.testing.assert_allclose(render(scene, samples=301).xyz[5, 5], cmf / cmf[1], rtol=1e-5)
    total = CMF.sum(axis=0)
    np.testing.assert_allclose(render(scene, samples=1).xyz[5, 5], total / total[1], rtol=1e-5)


def test_line_between_midpoint_samples_is_a_clear_error():
    """Midpoint sampling can miss a narrow line: that is a SceneError, not a division by 0."""
    from engine import SceneError

    scene = make([plane()], [directional([0, 0, -1], spectrum={"line": 550.5, "width": 0.1})])
    with pytest.raises(SceneError, match="zero luminance"):
        render(scene, samples=2, placement="midpoint")


# ------------------------------------------------------------------------- N = 1, N = 301

def test_n_1_and_n_301():
    """N = 1: one bin, XYZ = mean(kd)·I·Σcmf/Σȳ for any light. N = 301: colour-science's
    1 nm integral, sd_to_XYZ(patch, cmfs, A, 'Integration')/100 over 400–700 nm."""
    name = "moderate red"
    mats = {"m": {"kd": f"colorchecker:{name}", "ka": 0.0}}
    scene = make([plane()], [directional([0, 0, -1], 2.0, spectrum="A")], mats)
    sd = colour.SDS_COLOURCHECKERS["ColorChecker N Ohta"][name].copy().align(SHAPE)
    total = CMF.sum(axis=0)
    np.testing.assert_allclose(render(scene, samples=1).xyz[5, 5],
                               2.0 * sd.values.mean() * total / total[1], rtol=1e-5)
    ref = colour.sd_to_XYZ(sd, colour.MSDS_CMFS[OBSERVER].copy().align(SHAPE),
                           colour.SDS_ILLUMINANTS["A"].copy().align(SHAPE),
                           method="Integration", shape=SHAPE) / 100
    np.testing.assert_allclose(render(scene, samples=301).xyz[5, 5], 2.0 * ref, rtol=1e-5)


# ------------------------------------------------------------------ out of gamut, outputs

def test_out_of_gamut_kept_in_exr_clipped_in_png(tmp_path):
    """A 520 nm line on a white diffuser: XYZ = I·cmf(520)/ȳ(520), whose linear sRGB
    M·XYZ has negative R and B. The EXR keeps them (bit for bit as float32); the PNG clips
    each negative channel to code 0 (docs/colour.md, "Display mapping") and counts the pixels."""
    scene = make([plane(size=8.0)], [directional([0, 0, -1], 0.5, spectrum={"line": 520.0, "width": 0.1})],
                 background=0.0)
    r = render(scene, samples=301)
    xyz = 0.5 * CMF[120] / CMF[120, 1]
    rgb = SRGB_M @ xyz
    assert rgb[0] < 0 and rgb[2] < 0 and rgb[1] > 0
    np.testing.assert_allclose(r.rgb[r.mask], np.broadcast_to(rgb, (r.mask.sum(), 3)), rtol=1e-5)
    counts = save_result(r, tmp_path / "green.png")
    assert counts["negative"] == r.mask.sum()
    png = np.asarray(Image.open(tmp_path / "green.png"))
    assert np.all(png[r.mask][:, [0, 2]] == 0) and np.all(png[r.mask][:, 1] > 0)
    save_result(r, tmp_path / "green.exr")
    ch, _ = read_exr(tmp_path / "green.exr")
    np.testing.assert_array_equal(np.stack([ch[c] for c in "RGB"], axis=-1), r.rgb)


def test_log_mapping_of_zero_negative_and_above_one():
    """I_j = I_1·r^(j−1), r = I_1^(−1/254): 0, negatives, NaN and values below I_1 → level 0;
    I_1 → 1; I_255 = 1 and anything above (even +inf) → 255."""
    i1 = 0.005
    r = i1 ** (-1.0 / 254.0)
    v = np.array([0.0, -0.0, -1.0, -1e30, np.nan, i1 * (1 - 1e-6), i1, i1 * r, 1.0, 1.5, 1e30, np.inf])
    levels = spectra.encode_log(v, i1)
    np.testing.assert_array_equal(levels, [0, 0, 0, 0, 0, 0, 1, 2, 255, 255, 255, 255])
    rgb = np.array([[[0.0, -1.0, 2.0]]])
    np.testing.assert_array_equal(spectra.display_map(rgb, "log"), [[[0, 0, 255]]])


def test_half_float_exr_above_65504_is_clamped_and_counted(tmp_path):
    """Half floats end at 65504: larger magnitudes are stored as ±65504 (not inf), counted;
    smaller ones round to the nearest half."""
    a = np.array([[[1e5, -1e5, 1.0], [65504.0, 70000.0, -3.0]]], dtype=np.float32)
    assert write_rgb_exr(tmp_path / "h.exr", a, half=True) == 3
    ch, _ = read_exr(tmp_path / "h.exr")
    got = np.stack([ch[c] for c in "RGB"], axis=-1)
    assert got.dtype == np.float16
    np.testing.assert_array_equal(got, [[[65504, -65504, 1], [65504, 65504, -3]]])
    # through a render: Y = 1e5 for a white diffuser; all three channels exceed 65504
    r = render(make([plane()], _head_on(1e5)))
    assert save_result(r, tmp_path / "r.exr", half=True, exr_layout="xyz")["clamped"] == 3 * W * H
    ch, _ = read_exr(tmp_path / "r.exr")
    assert np.all(ch["Y"] == np.float16(65504))


def test_huge_exposure_stays_finite_in_exr(tmp_path):
    """Exposure 1e39 overflows float32: the EXR gets ±3.4e38 where the image is non-zero and
    exactly 0 where it is black (0·exposure = 0, never 0·inf = NaN)."""
    scene = make([plane(size=8.0)], _head_on(1.0), background=0.0)
    r = render(scene)
    save_result(r, tmp_path / "x.exr", exposure=1e39)
    ch, _ = read_exr(tmp_path / "x.exr")
    img = np.stack([ch[c] for c in "RGB"], axis=-1)
    assert np.isfinite(img).all()
    assert np.all(img[~r.mask] == 0.0)
    assert np.all(img[r.mask] == np.float32(FLOAT32_MAX))


# ------------------------------------------------------------------------------ fastmath

def test_no_kernel_uses_fastmath():
    """fastmath lets LLVM assume no NaN/Inf and delete the guards (x != x, isfinite) the
    kernels rely on: no kernel of engine.kernels may enable it."""
    import engine.kernels.lighting
    import engine.kernels.raster
    import engine.kernels.shading

    kernels = [obj for mod in (engine.kernels.lighting, engine.kernels.shading,
                               engine.kernels.raster) for obj in vars(mod).values()
               if hasattr(obj, "targetoptions")]
    assert len(kernels) >= 6
    for k in kernels:
        assert not k.targetoptions.get("fastmath"), k.__name__


# ------------------------------------------------------------------------------ x^n

@pytest.mark.parametrize("n", [1.0, 2.0, 7.0, 32.0, 40.0, 255.0, 4096.0, 0.5, 13.7, 4097.0, 1e4])
def test_specular_power_matches_math_pow(n):
    """The kernels' x^n (repeated squaring for whole n ≤ 4096, else exp(n ln x)) against
    math.pow: relative error within max(n, n·|ln x|)·2⁻⁵² (squaring rounds once per product;
    exp(n ln x) carries the rounding of n ln x), plus a few ulps, and 0 at x = 0."""
    from engine.kernels.lighting import specular_power as _power

    xs = np.concatenate([np.linspace(0.0, 1.0, 257, endpoint=False)[1:], [1e-300, 0.999999999]])
    for x in xs:
        expected = math.pow(x, n)
        got = _power(x, n)
        assert math.isfinite(got)
        bound = (max(n, n * abs(math.log(x))) + 4) * 2.0**-52 * expected
        assert abs(got - expected) <= bound + 1e-300, (x, n, got, expected)
    assert _power(0.0, n) == 0.0


def test_specular_power_of_huge_exponents_underflows_to_zero():
    from engine.kernels.lighting import specular_power as _power

    assert _power(0.999, 1e6) == pytest.approx(math.pow(0.999, 1e6), rel=1e-9)
    assert _power(0.5, 1e6) == 0.0 and _power(0.5, 4096.0) == 0.0


# ------------------------------------------------------------------------- store-pass clamp

def test_frame_bound_decides_when_clamping_can_be_skipped():
    """frame_bound: |A| + Σ|D| + |S| (and the background, flat and Gouraud colours, and
    to_other times the lot) below float32's largest, with a 1 % margin."""
    from engine.kernels.shading import frame_bound
    from engine.tables import channel_tables

    z = np.zeros((0, 3), np.float32)
    zv = np.zeros((2, 0, 3), np.float32)
    amb = np.full((1, 3), 0.1)
    diff = np.full((1, 2, 3), 0.5)
    spec = np.full((1, 2, 3), 0.25)
    bg = np.full(3, 0.02)
    eye = np.eye(3)

    def bound(a, d, s, b, flat=z, gouraud=zv, to_other=eye):
        return frame_bound(channel_tables(a, d, s, b), (flat, gouraud), to_other)

    assert bound(amb, diff, spec, bg)
    # Σ_L |D| = 1 per channel here: scale it to just inside and just outside the margin
    assert bound(amb * 0, diff * FLOAT32_MAX * 0.98, spec * 0, bg)
    assert not bound(amb * 0, diff * FLOAT32_MAX * 0.995, spec * 0, bg)
    assert not bound(amb, diff, spec, bg, to_other=eye * FLOAT32_MAX)  # the other output
    assert not bound(amb, diff, spec, np.full(3, np.inf))
    flat = np.full((4, 3), np.float32(FLOAT32_MAX))
    assert not bound(amb, diff, spec, bg, flat=flat)


@pytest.mark.parametrize("mode, spectrum", [("rgb", False), ("spectral", False),
                                            ("spectral", True)])
def test_unclamped_store_pass_matches_the_clamping_one(mode, spectrum, monkeypatch):
    """Where frame_bound allows it the store pass skips clamping; forcing the clamping pass
    must give bit-identical images and no note."""
    import sys

    scene = make([plane()], _head_on(1.0), {"m": {"kd": 0.5, "ks": 0.3, "shininess": 20.0}})
    fast = render(scene, mode=mode, spectrum=spectrum)
    monkeypatch.setattr(sys.modules["engine.rendering"], "frame_bound", lambda *a: False)
    safe = render(scene, mode=mode, spectrum=spectrum)
    assert np.array_equal(fast.xyz, safe.xyz) and np.array_equal(fast.rgb, safe.rgb)
    if spectrum:
        assert np.array_equal(fast.spectrum, safe.spectrum)
    assert not fast.notes and not safe.notes
