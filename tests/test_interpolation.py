"""The lecture's generic problems of interpolated shading (docs/shading.md, "Interpolation
problems"), each claim checked on rendered numbers against an independent computation:
ray casting and screen-space barycentrics in numpy, bilinear and piecewise-linear reference
functions, the lighting equation by hand, point-in-triangle coverage."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh
from conftest import SCENES

from engine import load_scene, render, scene_from_dict
from engine.errors import SceneError
from engine.meshes import Mesh, build_mesh, make_primitive, surface_mesh
from engine.scene import SceneObject
from engine.tjunctions import find_t_junctions, fix_t_junctions, split_t_junctions
from engine.tools import shading_problems as sp

LECTURE = SCENES / "lecture"


def _scene(width, height, camera, lights, **render_keys):
    return scene_from_dict({"render": {"width": width, "height": height, "samples": 16, **render_keys},
                            "camera": camera, "light": lights,
                            "material": {"white": {"kd": 1.0, "ka": 0.0}}})


def _add(scene, mesh, shading="gouraud"):
    scene.objects.append(SceneObject(mesh=mesh, material="white", shading=shading))
    return scene


def _look_at(eye, target, fov, width, height):
    """Independent pinhole camera: (right, up, forward) and the raster projection."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    f = (target - eye) / np.linalg.norm(target - eye)
    r = np.cross(f, [0.0, 1.0, 0.0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    sy = 1.0 / math.tan(math.radians(fov) / 2)
    sx = sy * height / width
    return eye, r, u, f, sx, sy


def _screen_barycentrics(p, a, b, c):
    """Barycentrics of 2-D points p (..., 2) in the triangle a, b, c."""
    d = (b[1] - c[1]) * (a[0] - c[0]) + (c[0] - b[0]) * (a[1] - c[1])
    l0 = ((b[1] - c[1]) * (p[..., 0] - c[0]) + (c[0] - b[0]) * (p[..., 1] - c[1])) / d
    l1 = ((c[1] - a[1]) * (p[..., 0] - c[0]) + (a[0] - c[0]) * (p[..., 1] - c[1])) / d
    return l0, l1, 1.0 - l0 - l1


# ------------------------------------------------------------------ perspective distortion


def _plane_expectations(mesh, width, height):
    """Per pixel, the Gouraud value perspective-correctly (the pixel's ray meets the plane
    y = 0: interpolate in the world triangle there) and affinely (interpolate in the
    projected triangle), NaN where no triangle holds the point."""
    cam = sp.PERSPECTIVE_CAMERA
    eye, r, u, f, sx, sy = _look_at(cam["eye"], cam["target"], cam["fov"], width, height)
    values = mesh.vertex_normals[:, 1]  # N·L under the light from straight above
    jj, ii = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    xn, yn = 2 * jj / width - 1, 1 - 2 * ii / height
    ray = (xn / sx)[..., None] * r + (yn / sy)[..., None] * u + f
    hit = eye - (eye[1] / ray[..., 1])[..., None] * ray  # on y = 0
    rel = mesh.vertices - eye
    depth = rel @ f
    screen = np.column_stack([((rel @ r) * sx / depth + 1) / 2 * width,
                              (1 - (rel @ u) * sy / depth) / 2 * height])
    world = np.full((height, width), np.nan)
    affine = np.full((height, width), np.nan)
    pix = np.stack([jj, ii], axis=-1)
    for face in mesh.faces:
        a, b, c = mesh.vertices[face][:, [0, 2]]
        l = _screen_barycentrics(hit[..., [0, 2]], a, b, c)
        inside = (np.min(l, axis=0) >= -1e-12) & (ray[..., 1] < 0)
        world[inside] = (l[0] * values[face[0]] + l[1] * values[face[1]] + l[2] * values[face[2]])[inside]
        l = _screen_barycentrics(pix, *screen[face])
        inside = np.min(l, axis=0) >= -1e-12
        affine[inside] = (l[0] * values[face[0]] + l[1] * values[face[1]] + l[2] * values[face[2]])[inside]
    return world, affine


def test_affine_is_screen_linear_and_perspective_is_world_linear():
    width, height = 96, 72
    mesh = sp.checker_plane(2)
    world, affine = _plane_expectations(mesh, width, height)
    ys = {}
    for mode in ("perspective", "affine"):
        result = render(_add(_scene(width, height, sp.PERSPECTIVE_CAMERA, sp.SUN,
                                    interpolation=mode), mesh))
        ys[mode], mask = result.xyz[..., 1].astype(float), result.mask
        assert result.settings.interpolation == mode
        expected = world if mode == "perspective" else affine
        both = mask & np.isfinite(expected)
        assert both.sum() > 0.95 * mask.sum()
        np.testing.assert_allclose(ys[mode][both], expected[both], atol=2e-6)
    # the two differ where the slant is strong (measured: up to 0.1 at this size)
    assert np.abs(ys["affine"] - ys["perspective"])[mask].max() > 0.05


def test_affine_changes_nothing_for_an_orthographic_camera_nor_the_coverage():
    camera = {"projection": "orthographic", "eye": [0, 3, 3], "target": [0, 0, 0], "height": 3.0}
    results = [render(_add(_scene(48, 40, camera, sp.SUN, interpolation=mode), sp.checker_plane(2)))
               for mode in ("perspective", "affine")]
    np.testing.assert_array_equal(results[0].xyz, results[1].xyz)
    persp = [render(_add(_scene(48, 40, sp.PERSPECTIVE_CAMERA, sp.SUN, interpolation=mode),
                         sp.checker_plane(2)))
             for mode in ("perspective", "affine")]
    np.testing.assert_array_equal(persp[0].mask, persp[1].mask)


def test_affine_phong_interpolates_positions_in_screen_space():
    """Phong under a point light: affine moves the shaded point (position interpolated in
    screen space), so the image changes; perspective-correct matches the ray-cast point."""
    lights = [{"type": "point", "position": [0.3, 0.4, 0.2], "attenuation": [0, 0, 1],
               "intensity": 0.3}]
    mesh = build_mesh(make_primitive("plane", {"size": 2.0}))
    width, height = 64, 48
    out = {m: render(_add(_scene(width, height, sp.PERSPECTIVE_CAMERA, lights, interpolation=m),
                          mesh, "phong")) for m in ("perspective", "affine")}
    cam = sp.PERSPECTIVE_CAMERA
    eye, r, u, f, sx, sy = _look_at(cam["eye"], cam["target"], cam["fov"], width, height)
    jj, ii = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    ray = ((2 * jj / width - 1) / sx)[..., None] * r + ((1 - 2 * ii / height) / sy)[..., None] * u + f
    hit = eye - (eye[1] / ray[..., 1])[..., None] * ray
    d = np.asarray(lights[0]["position"]) - hit
    dist = np.linalg.norm(d, axis=-1)
    expected = 0.3 * np.clip(d[..., 1] / dist, 0, None) * np.minimum(1 / dist**2, 1)
    m = out["perspective"].mask
    np.testing.assert_allclose(out["perspective"].xyz[..., 1][m], expected[m], rtol=1e-5, atol=1e-7)
    assert np.abs(out["affine"].xyz[..., 1] - out["perspective"].xyz[..., 1])[m].max() > 0.01


# ------------------------------------------------------------------ orientation dependence


def _quad_references(u, v):
    """The barycentric rule (linear on triangles 0-1-2 and 0-2-3 of the quad) and the
    scanline rule on the unturned square (bilinear), at quad coordinates (u, v) in [0, 1]²."""
    y = np.cos(np.radians(sp.QUAD_TILT))
    bilinear = (1 - u) * (1 - v) * y[0] + u * (1 - v) * y[1] + u * v * y[2] + (1 - u) * v * y[3]
    piecewise = np.where(v <= u, (1 - u) * y[0] + (u - v) * y[1] + v * y[2],
                         (1 - v) * y[0] + (v - u) * y[3] + u * y[2])
    return piecewise, bilinear


@pytest.mark.parametrize("theta", [0, 30, 45, 90])
def test_scanline_gouraud_changes_as_the_quad_turns_and_barycentric_does_not(theta):
    size = 64
    camera = {"projection": "orthographic", "eye": [0, 0, 5], "target": [0, 0, 0], "height": 3.0}
    light = [{"type": "directional", "direction": [0, 0, -1], "intensity": 1.0}]
    x = ((np.arange(size) + 0.5) / size - 0.5) * 3.0
    xx, yy = np.meshgrid(x, -x)
    t = np.radians(theta)
    u = np.clip((np.cos(t) * xx + np.sin(t) * yy + 1) / 2, 0, 1)
    v = np.clip((-np.sin(t) * xx + np.cos(t) * yy + 1) / 2, 0, 1)
    piecewise, bilinear = _quad_references(u, v)
    err = {}
    for rule, reference in (("barycentric", piecewise), ("scanline", bilinear)):
        result = render(_add(_scene(size, size, camera, light, gouraud=rule), sp.rotated_quad(theta)))
        m = result.mask
        err[rule] = np.abs(result.xyz[..., 1][m] - reference[m]).max()
    assert err["barycentric"] < 1e-6  # the triangles' interpolation turns with the quad
    if theta in (0, 90):  # scanlines along the square's edges: bilinear, both ways
        assert err["scanline"] < 1e-6
    else:
        assert err["scanline"] > 0.1  # measured 0.22 at 30°, 0.37 at 45°


def test_scanline_on_single_triangles_is_the_barycentric_rule():
    """A mesh without polygons: each triangle is its own, and the scanline rule (edges, then
    spans, 1/w-weighted) is the perspective-correct barycentric one; the same in affine."""
    mesh = sp.checker_plane(2)
    mesh = Mesh(mesh.vertices, mesh.faces, mesh.vertex_normals, mesh.face_normals)
    for mode in ("perspective", "affine"):
        ys = [render(_add(_scene(80, 60, sp.PERSPECTIVE_CAMERA, sp.SUN, gouraud=g,
                                 interpolation=mode), mesh)).xyz[..., 1]
              for g in ("barycentric", "scanline")]
        np.testing.assert_allclose(ys[1], ys[0], atol=1e-6)


def test_scanline_quad_in_perspective_is_its_own_rule():
    """A perspective quad under scanline Gouraud differs from the triangles' rule, and the
    polygon crossing the near plane falls back to it (finite values, no crack)."""
    scene = _add(_scene(80, 60, sp.PERSPECTIVE_CAMERA, sp.SUN, gouraud="scanline"), sp.checker_plane(2))
    base = _add(_scene(80, 60, sp.PERSPECTIVE_CAMERA, sp.SUN), sp.checker_plane(2))
    a, b = render(scene), render(base)
    np.testing.assert_array_equal(a.mask, b.mask)
    assert np.abs(a.xyz - b.xyz).max() > 0.02
    near = {"eye": [0.0, 0.3, 0.2], "target": [0.0, 0.0, -1.0], "fov": 90.0}
    c = render(_add(_scene(40, 30, near, sp.SUN, gouraud="scanline"), sp.checker_plane(2)))
    d = render(_add(_scene(40, 30, near, sp.SUN), sp.checker_plane(2)))
    assert np.isfinite(c.xyz).all()
    np.testing.assert_array_equal(c.mask, d.mask)


def test_scanline_on_a_concave_polygon_takes_the_span_through_the_pixel():
    """An L-shaped polygon (6 vertices, 4 triangles): a scanline through both arms crosses
    four edges; each pixel takes the crossings nearest to it. Vertex values linear in x make
    every rule linear in x, so the image must be exactly that function."""
    pts = np.array([[-1, -1], [1, -1], [1, 0], [0, 0], [0, 1], [-1, 1]], dtype=float)
    faces = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 5]], dtype=np.int64)
    # value = cos(tilt) = 0.6 + 0.3 x: linear along every edge and every span
    values = 0.6 + 0.3 * pts[:, 0]
    tilt = np.arccos(values)
    normals = np.column_stack([np.sin(tilt), np.zeros(6), np.cos(tilt)])
    mesh = Mesh(np.column_stack([pts, np.zeros(6)]), faces, normals, np.tile([0.0, 0, 1], (4, 1)),
                polygons=np.zeros(4, dtype=np.int64))
    camera = {"projection": "orthographic", "eye": [0, 0, 5], "target": [0, 0, 0], "height": 2.5}
    light = [{"type": "directional", "direction": [0, 0, -1], "intensity": 1.0}]
    size = 50
    result = render(_add(_scene(size, size, camera, light, gouraud="scanline"), mesh))
    x = ((np.arange(size) + 0.5) / size - 0.5) * 2.5
    expected = np.broadcast_to(0.6 + 0.3 * x, (size, size))
    m = result.mask
    np.testing.assert_allclose(result.xyz[..., 1][m], expected[m], atol=1e-6)


def test_orientation_table_is_symmetric_about_45_degrees():
    rows = sp.orientation(angles=(0, 30, 45, 60, 90), size=48).numbers["rows"]
    by = {r["angle"]: r for r in rows}
    assert by[45]["scanline_max_dY"] > by[30]["scanline_max_dY"] > by[0]["scanline_max_dY"]
    assert by[30]["scanline_max_dY"] == pytest.approx(by[60]["scanline_max_dY"], rel=1e-6)
    assert max(r["barycentric_max_dY"] for r in rows) < 1e-6


# --------------------------------------------------------------------------- T-junctions


def _t_values():
    """The light's Y at the T mesh's vertices (I · N·L · min(1/d², 1)), by hand."""
    light = np.array([0.0, 0.0, 1.0])
    d = light - sp.T_MESH_VERTICES
    dist = np.linalg.norm(d, axis=1)
    return d[:, 2] / dist * np.minimum(1 / dist**2, 1)


def _linear(p, tri, vals):
    l = _screen_barycentrics(np.asarray(p)[None], *tri[:, :2])
    return float(l[0][0] * vals[0] + l[1][0] * vals[1] + l[2][0] * vals[2])


@pytest.mark.parametrize("fix", [False, True])
def test_t_junction_shading_jump_and_its_fix(fix):
    size = 64
    scene = _add(_scene(size, size, sp.T_CAMERA, sp.T_LIGHT), build_mesh(sp.t_junction_mesh(0.0, fix)))
    y = render(scene).xyz[..., 1].astype(float)
    values = _t_values()
    V = sp.T_MESH_VERTICES
    col = size // 2
    px = (col + 0.5) / size * 2 - 1
    above, below = (px, 1 - (31.5 / size) * 2), (px, 1 - (33.5 / size) * 2)
    top = [0, 1, 2] if not fix else [3, 1, 2]  # P-Q-C; after the split, M-Q-C holds the pixel
    expect_above = _linear(above, V[top], values[top])
    expect_below = _linear(below, V[[3, 4, 1]], values[[3, 4, 1]])
    assert y[31, col] == pytest.approx(expect_above, abs=1e-5)
    assert y[33, col] == pytest.approx(expect_below, abs=1e-5)
    jump = abs(y[31, col] - y[33, col])
    if fix:
        assert jump < 0.02  # two pixels of gradient
    else:  # the vertex values' jump 1 − 0.354 = 0.646, less two pixels of gradient
        assert jump > 0.55


@pytest.mark.parametrize("offset, cracks", [(0.0, 0), (-1e-9, 64), (1e-9, 0)])
def test_t_junction_crack_under_the_top_left_rule(offset, cracks):
    """The edge P-Q lies on pixel row 32's centres. P-Q-C above does not draw centres on its
    bottom edge (top-left rule); the triangles below draw those on their top edges P-M, M-Q
    only if M is on the line: 1e-9 below it, the whole row is left uncovered. Split, the
    triangles share P-M and M-Q and the watertight rule covers every pixel."""
    size = 64
    for fix, expected in ((False, cracks), (True, 0)):
        scene = _add(_scene(size, size, sp.T_CAMERA, sp.T_LIGHT),
                     build_mesh(sp.t_junction_mesh(offset, fix)))
        mask = render(scene).mask
        assert np.count_nonzero(~mask[32]) == expected
        assert mask[31, 2:-2].all() and mask[33, 2:-2].all()  # the rows beside it are whole


def test_t_junction_scene_file_and_its_switch(tmp_path):
    scene = load_scene(LECTURE / "t_junction.toml")
    broken = render(scene)
    assert np.count_nonzero(~broken.mask[32]) == 64  # M is 1e-9 below the edge in the file
    text = (LECTURE / "t_junction.toml").read_text()
    text = text.replace("fix_t_junctions = false", "fix_t_junctions = true")
    text = text.replace("../../meshes/", (SCENES.parent / "meshes").as_posix() + "/")
    (tmp_path / "fixed.toml").write_text(text)
    fixed_scene = load_scene(tmp_path / "fixed.toml")
    assert len(fixed_scene.objects[0].mesh.faces) == 4
    assert render(fixed_scene).mask[32].all()


def test_split_t_junctions_keeps_area_winding_and_shares_the_vertex():
    # a square split into a big triangle and a fan whose vertices lie on two of its edges
    v = np.array([[0, 0, 0], [4, 0, 0], [0, 4, 0], [1, 0, 0], [3, 0, 0], [0, 2, 0],
                  [0, -1, 0], [-1, 2, 0]], dtype=float)
    big = [0, 1, 2]
    others = [[0, 6, 3], [3, 6, 4], [4, 6, 1], [0, 5, 7], [5, 2, 7]]
    faces = np.array([big] + others, dtype=np.int64)
    found = find_t_junctions(v, faces)
    assert sorted((f, q) for f, _, q, _ in found) == [(0, 3), (0, 4), (0, 5)]
    new, parent = split_t_junctions(v, faces)
    def area(f):
        a, b, c = v[f]
        return np.cross(b - a, c - a)[2] / 2
    pieces = new[parent == 0]
    assert len(pieces) == 4
    assert all(area(f) > 0 for f in pieces)  # counter-clockwise like the original, none flat
    assert sum(area(f) for f in pieces) == pytest.approx(area(faces[0]))
    np.testing.assert_array_equal(new[parent != 0], faces[1:])
    # every edge of the split big triangle on the square's sides is now an edge of a neighbour
    edges = {tuple(sorted((f[k], f[(k + 1) % 3]))) for f in new for k in range(3)}
    for e in [(0, 3), (3, 4), (1, 4), (0, 5), (2, 5)]:
        assert e in edges
    assert find_t_junctions(v, new) == []


def test_fix_t_junctions_keeps_attributes_and_is_identity_without_junctions():
    tm = trimesh.Trimesh(sp.T_MESH_VERTICES, sp.T_MESH_FACES, process=False)
    tm.face_attributes["polygon"] = np.array([7, 8, 9])
    tm.vertex_attributes["surface_normals"] = np.tile([0.0, 0.0, 1.0], (5, 1))
    out = fix_t_junctions(tm)
    assert len(out.faces) == 4
    np.testing.assert_array_equal(out.face_attributes["polygon"], [7, 7, 8, 9])
    assert out.vertex_attributes["surface_normals"].shape == (5, 3)
    plain = trimesh.Trimesh(sp.T_MESH_VERTICES[[0, 1, 2]], [[0, 1, 2]], process=False)
    assert fix_t_junctions(plain) is plain


# ------------------------------------------------------------------- unrepresentative normals


@pytest.mark.parametrize("normals", ["average", "angle"])
def test_corrugated_averaged_normals_are_parallel(normals):
    mesh = build_mesh(make_primitive("corrugated"), normals=normals)
    inner = np.abs(mesh.vertices[:, 0]) < 0.99  # the end rows have faces on one side only
    np.testing.assert_allclose(mesh.vertex_normals[inner], np.tile([0, 1, 0], (inner.sum(), 1)),
                               atol=1e-12)
    # the faces themselves are steep: ±atan(2A / (P/2)) = ±38.7°
    tilt = np.degrees(np.arccos(mesh.face_normals[:, 1]))
    np.testing.assert_allclose(tilt, math.degrees(math.atan(0.2 / 0.25)), atol=1e-9)


def test_corrugated_renders_flat_with_averaged_normals_and_not_with_surface_normals():
    numbers = sp.corrugated(size=64).numbers
    assert numbers["average: Y spread"] < 1e-6 and numbers["angle: Y spread"] < 1e-6
    assert numbers["surface: Y spread"] < 1e-6  # ridges and valleys are level on the surface too
    assert numbers["flat: Y spread"] > 0.5      # the facets
    assert numbers["surface, segments 8: Y spread"] > 0.5


@pytest.mark.parametrize("params", [{}, {"segments": 8, "amplitude": 0.2, "period": 0.7, "periods": 3},
                                    {"segments": 3}])
def test_corrugated_surface_normals_are_the_analytic_derivative(params):
    a = params.get("amplitude", 0.1)
    p = params.get("period", 0.5)
    tm = surface_mesh("corrugated", make_primitive("corrugated", params))
    mesh = build_mesh(tm, normals="surface")
    x = mesh.vertices[:, 0]
    phase = 2 * np.pi * x / p  # y = A cos(2π x / P)
    np.testing.assert_allclose(mesh.vertices[:, 1], a * np.cos(phase), atol=1e-14)
    slope = -a * 2 * np.pi / p * np.sin(phase)
    n = np.column_stack([-slope, np.ones_like(x), np.zeros_like(x)])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    np.testing.assert_allclose(mesh.vertex_normals, n, atol=1e-12)
    assert np.all(mesh.face_normals[:, 1] > 0)  # fronts up


def test_surface_normals_of_the_other_primitives():
    sphere = build_mesh(surface_mesh("sphere", make_primitive("sphere", {"radius": 2.0})), normals="surface")
    np.testing.assert_allclose(sphere.vertex_normals, sphere.vertices / 2.0, atol=1e-12)
    torus = build_mesh(surface_mesh("torus", make_primitive("torus")), normals="surface")
    v = torus.vertices
    rho = np.hypot(v[:, 0], v[:, 2])
    # the normal points from the tube's centre circle (radius 1) and has length 1/0.3 · offset
    centre = np.column_stack([v[:, 0] / rho, np.zeros(len(v)), v[:, 2] / rho])
    np.testing.assert_allclose(torus.vertex_normals, (v - centre) / 0.3, atol=1e-9)
    cyl = build_mesh(surface_mesh("cylinder", make_primitive("cylinder", {"sections": 16})),
                     normals="surface", matrix=np.diag([2.0, 1.0, 1.0, 1.0]))
    side = np.abs(cyl.vertex_normals[:, 1]) < 0.5
    assert side.sum() == 32 and (~side).sum() == 34  # rims split: 2·16 side, 2·(16 + 1) cap vertices
    # under the stretch, the side normal is the ellipse's: ∝ (x/4, 0, z)
    n = cyl.vertices[side] * [0.25, 0.0, 1.0]
    np.testing.assert_allclose(cyl.vertex_normals[side], n / np.linalg.norm(n, axis=1, keepdims=True),
                               atol=1e-12)
    np.testing.assert_array_equal(np.abs(cyl.vertex_normals[~side]), np.tile([0, 1.0, 0], (34, 1)))
    with pytest.raises(SceneError, match="'box' has none"):
        surface_mesh("box", make_primitive("box"))


# ----------------------------------------------------------------------- polygon silhouette


def test_silhouette_is_the_polygon_under_every_shading():
    size = 64
    camera = {"projection": "orthographic", "eye": [0, 0, 5], "target": [0, 0, 0], "height": 2.4}
    light = [{"type": "directional", "direction": [-0.5, -0.6, -1.0], "intensity": 0.9}]
    mesh = build_mesh(make_primitive("sphere", {"subdivisions": 1}))
    masks = [render(_add(_scene(size, size, camera, light), mesh, s)).mask
             for s in ("flat", "gouraud", "phong")]
    assert all(np.array_equal(m, masks[0]) for m in masks)
    # independent coverage: pixel centres inside some projected front triangle
    x = ((np.arange(size) + 0.5) / size - 0.5) * 2.4
    pix = np.stack(np.meshgrid(x, -x), axis=-1)
    covered = np.zeros((size, size), bool)
    for face in mesh.faces[mesh.face_normals[:, 2] > 0]:
        l = _screen_barycentrics(pix, *mesh.vertices[face][:, :2])
        covered |= np.min(l, axis=0) > 1e-9
    assert np.count_nonzero(covered != masks[0]) <= 2  # centres exactly on an edge aside
    disc = np.hypot(pix[..., 0], pix[..., 1]) <= 1.0
    assert np.count_nonzero(disc & ~masks[0]) > 50  # the polygon lies inside the circle


def test_silhouette_numbers_shrink_with_subdivision():
    rows = sp.silhouette(subdivisions=(0, 1, 3), size=48).numbers["rows"]
    assert all(r["same_mask"] for r in rows)
    gaps = [r["max_gap_px"] for r in rows]
    assert gaps[0] > gaps[1] > gaps[2]
    # the sagitta of an edge subtending angle φ on the unit circle is 1 − cos(φ/2): the
    # icosahedron's silhouette edges (63.4°) leave up to 0.15 of the radius = 3 px at 48 px
    assert gaps[0] < 0.16 * 48 / 2.4 + 1


def test_lecture_scenes_render():
    for name in ("silhouette", "affine", "scanline", "corrugated", "t_junction"):
        result = render(load_scene(LECTURE / f"{name}.toml"), width=32, height=24)
        assert np.isfinite(result.xyz).all() and result.mask.any()
    # the scanline scene's plane is one quad (the primitive's polygons): the rules differ
    scene = load_scene(LECTURE / "scanline.toml")
    assert scene.objects[0].mesh.polygons.tolist() == [0, 0]
    a, b = render(scene, width=48, height=48), render(scene, width=48, height=48, gouraud="barycentric")
    assert np.abs(a.xyz - b.xyz).max() > 0.02


def test_the_flags_override_the_scene_file(tmp_path):
    from PIL import Image

    from engine.cli import main

    def read_png(path):
        return np.asarray(Image.open(path))

    scene = str(LECTURE / "affine.toml")
    paths = {}
    for name, flags in (("file", []), ("flag", ["--interpolation", "perspective"])):
        paths[name] = tmp_path / f"{name}.png"
        assert main(["render", scene, "-o", str(paths[name]), "-q", "--width", "48", "--height", "36"]
                    + flags) == 0
    assert not np.array_equal(read_png(paths["file"]), read_png(paths["flag"]))
    again = tmp_path / "again.png"
    assert main(["render", scene, "-o", str(again), "-q", "--width", "48", "--height", "36",
                 "--interpolation", "affine", "--gouraud", "barycentric"]) == 0
    np.testing.assert_array_equal(read_png(again), read_png(paths["file"]))


def test_affine_transmitting_layers_match_the_opaque_surface():
    """Transmitting layers are found by ray casting (perspective-correct barycentrics) and
    converted for affine; with nothing behind the filter (background 0) a pixel is the
    layer's own radiance, which must be what the rasterizer gives the same quad opaque."""
    out = {}
    for kt in (0.0, 0.5):
        for mode in ("perspective", "affine"):
            scene = scene_from_dict({
                "render": {"width": 64, "height": 48, "samples": 16, "interpolation": mode},
                "camera": sp.PERSPECTIVE_CAMERA, "light": sp.SUN,
                "material": {"white": {"kd": 1.0, "ka": 0.0, "kt": kt}}})
            out[kt, mode] = render(_add(scene, sp.checker_plane(2))).xyz[..., 1]
    for mode in ("perspective", "affine"):
        np.testing.assert_allclose(out[0.5, mode], out[0.0, mode], atol=2e-6)
    assert np.abs(out[0.5, "affine"] - out[0.5, "perspective"]).max() > 0.05


def test_affine_texture_coordinates_follow_the_screen(tmp_path):
    """A checker texture on the plane primitive (2 triangles), nearest filtering: with
    interpolation = "affine" every pixel shows the texel at its screen-space interpolated UV
    (numpy: the pixel's barycentrics in the projected triangle), not the ray-cast one."""
    from PIL import Image

    n_tex = 8
    checker = ((np.add.outer(np.arange(n_tex), np.arange(n_tex)) % 2) * 255).astype(np.uint8)
    rgb = np.stack([checker, np.zeros_like(checker), 255 - checker], axis=-1)  # blue, red
    Image.fromarray(rgb).save(tmp_path / "c.png")
    width, height = 160, 120
    cam = {"eye": [0.3, 1.2, 2.1], "target": [0.0, 0.0, -0.1], "fov": 55.0}
    shown = {}
    for mode in ("perspective", "affine"):
        scene = scene_from_dict({
            "render": {"width": width, "height": height, "samples": 16, "interpolation": mode},
            "camera": cam, "ambient": {"intensity": 1.0},
            "material": {"t": {"kd": {"texture": "c.png", "filter": "nearest"}}},
            "object": [{"mesh": "plane", "material": "t", "shading": "phong"}]},
            base_dir=tmp_path)
        result = render(scene)
        shown[mode] = result.rgb[..., 0] > result.rgb[..., 2]  # red: texel (i + j) odd
        mask = result.mask
    eye, r, u, f, sx, sy = _look_at(cam["eye"], cam["target"], cam["fov"], width, height)
    corners = np.array([[-1, 0, -1], [1, 0, -1], [-1, 0, 1], [1, 0, 1]], dtype=float)
    uv = np.column_stack([(corners[:, 0] + 1) / 2, (1 - corners[:, 2]) / 2])
    rel = corners - eye
    depth = rel @ f
    screen = np.column_stack([((rel @ r) * sx / depth + 1) / 2 * width,
                              (1 - (rel @ u) * sy / depth) / 2 * height])
    jj, ii = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    pix = np.stack([jj, ii], axis=-1)
    tex = np.full((height, width, 2), np.nan)
    for face in ([0, 2, 1], [1, 2, 3]):
        l = _screen_barycentrics(pix, *screen[face])
        inside = np.min(l, axis=0) > 1e-9
        tex[inside] = np.einsum("kij,kc->ijc", np.stack(l), uv[face])[inside]
    col, row = tex[..., 0] * n_tex, (1 - tex[..., 1]) * n_tex
    judged = (mask & np.isfinite(col) & (np.abs(col - np.round(col)) > 1e-3)
              & (np.abs(row - np.round(row)) > 1e-3) & (col > 0) & (col < n_tex)
              & (row > 0) & (row < n_tex))
    expected = (np.floor(np.nan_to_num(col)) + np.floor(np.nan_to_num(row))) % 2 == 1
    assert judged.sum() > 4000
    assert np.count_nonzero(shown["affine"][judged] != expected[judged]) == 0
    # and perspective-correct UVs put the texels elsewhere: the warp of affine texturing
    assert np.count_nonzero(shown["perspective"][judged] != expected[judged]) > 200


def test_three_channel_gouraud_pixels_are_the_per_channel_blend_bit_for_bit():
    """Gouraud pixels with three table channels (XYZ only, RGB mode) take a run loop that
    loads the face's vertex colours once; with the spectral buffer (N + 3 channels) the same
    pixels take the per-channel blend. Both give the same XYZ, bit for bit, on the demo with
    every object Gouraud-shaded (Phong and Blinn specular), and the Gouraud faces really are
    interpolated (the image is not the flat one)."""
    scene = load_scene(SCENES / "spheres.toml")
    for kw in ({"shading": "gouraud"}, {"shading": "gouraud", "specular": "blinn"}):
        fast = render(scene, width=160, height=120, **kw)
        general = render(scene, width=160, height=120, spectrum=True, **kw)
        assert fast.mask.mean() > 0.2
        assert np.array_equal(fast.xyz, general.xyz)
        flat = render(scene, width=160, height=120, shading="flat")
        assert np.abs(fast.xyz - flat.xyz).max() > 0.01
