"""Shadows (issue 14): rendered shadows against exact visibility computed here by ray casting
(numpy, :mod:`shadow_reference`) and against the analytic ray–sphere shadow; shadow acne on a
coarse sphere; contact shadows; what a render leaves out.

Shadowed pixels are found by rendering each scene twice, with ``shadows = true`` and
``false``: a pixel is shadowed where the shadowed render is darker. Images are small (the
figures at 640×480 are benchmarks/shadows.py's)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import top_camera, top_ground_points
from engine import render, scene_from_dict
from engine.rendering import shadow_plan
from shadow_reference import boundary_band, camera_rays, ground_points, occluded, shadow_errors

GROUND = {"mesh": "plane", "params": {"size": 12.0, "subdivisions": 6}, "material": "ground",
          "name": "ground"}
MATERIALS = {"ground": {"kd": 0.6, "ka": 0.6}, "ball": {"kd": 0.7, "ka": 0.7, "ks": 0.3,
                                                          "shininess": 20.0}}


def scene(objects, lights, camera, width=160, height=120, ambient=0.05, shadows=True):
    lights = [dict(l, shadows=shadows) for l in lights]
    return scene_from_dict({"render": {"width": width, "height": height, "samples": 8},
                            "camera": camera, "ambient": {"spectrum": "D65", "intensity": ambient},
                            "light": lights, "material": MATERIALS, "object": objects})


def shadow_mask(objects, lights, camera, **kw):
    """(result with shadows, shadowed (H, W) bool): where the shadowed render is darker."""
    on = render(scene(objects, lights, camera, **kw))
    off = render(scene(objects, lights, camera, shadows=False, **kw))
    y_on, y_off = on.xyz[..., 1].astype(float), off.xyz[..., 1].astype(float)
    return on, y_on < y_off * (1.0 - 1e-6)


def sphere_blocks(points, centre, radius, light):
    """Analytic ray–sphere test: the segment from each point to the light meets the sphere."""
    d = light - points
    dist = np.linalg.norm(d, axis=-1)
    d = d / dist[..., None]
    w = centre - points
    s = np.einsum("...k,...k", w, d)
    closest = np.linalg.norm(w - s[..., None] * d, axis=-1)
    return (closest < radius) & (s > 0) & (s < dist)


def test_hard_shadow_outline_and_umbra_radiance():
    """A sphere above a plane, a point light: the shadow on the plane is the analytic ray–sphere
    shadow to within one pixel (every differing pixel lies in the 1-pixel band along the
    outline) and the umbra's radiance is the ambient term alone, k_a·I_a."""
    view, W, H = 4.0, 160, 160
    centre, radius = np.array([0.2, 1.2, -0.1]), 0.6
    light = np.array([1.5, 4.0, 1.0])
    objects = [GROUND, {"mesh": "sphere", "params": {"radius": radius, "subdivisions": 5},
                        "translate": centre.tolist(), "material": "ball"}]
    lights = [{"type": "point", "position": light.tolist(), "intensity": 3.0}]
    on, shadowed = shadow_mask(objects, lights, top_camera(view), width=W, height=H)
    ground = on.object_id == 0
    points = top_ground_points(view, W, H)
    expected = sphere_blocks(points, centre, radius, light)
    wrong, band, n = shadow_errors(shadowed, expected, ground)
    assert expected[ground].sum() > 500 and (~expected[ground]).sum() > 5000
    assert wrong == 0, f"{wrong} pixels off the analytic shadow by more than a pixel"
    umbra = ground & expected & ~boundary_band(expected, ground)
    assert umbra.sum() > 300
    np.testing.assert_allclose(on.xyz[umbra][:, 1], 0.6 * 0.05, rtol=1e-5)


ACCURACY_SCENES = {
    "sphere above plane, point light": (
        [GROUND, {"mesh": "sphere", "params": {"radius": 0.7, "subdivisions": 3},
                  "translate": [0.0, 1.0, 0.0], "material": "ball"}],
        [{"type": "point", "position": [2.0, 5.0, 2.5], "intensity": 2.0}]),
    "thin slab 0.05 above the plane": (
        [GROUND, {"mesh": "box", "params": {"extents": [1.6, 0.02, 1.0]},
                  "translate": [0.0, 0.06, 0.0], "rotate": [0.0, 25.0, 0.0], "material": "ball"}],
        [{"type": "point", "position": [-3.0, 1.0, 1.5], "intensity": 2.0}]),
    "grazing light, 84° from the normal": (
        [GROUND, {"mesh": "box", "params": {"extents": [0.6, 0.8, 0.6]}, "translate": [0.3, 0.4, 0.0],
                  "material": "ball"},
         {"mesh": "torus", "params": {"major_radius": 0.5, "minor_radius": 0.15},
          "translate": [-1.2, 0.15, 0.8], "material": "ball"}],
        [{"type": "directional", "intensity": 2.0,
          "direction": [-math.sin(math.radians(84)), -math.cos(math.radians(84)), 0.3]}]),
    "spot light over a torus": (
        [GROUND, {"mesh": "torus", "params": {"major_radius": 0.8, "minor_radius": 0.25},
                  "translate": [0.0, 0.9, 0.0], "rotate": [30.0, 0.0, 0.0], "material": "ball"}],
        [{"type": "spot", "position": [0.5, 4.0, 1.0], "direction": [-0.1, -1.0, -0.2],
          "cone": 40.0, "intensity": 3.0}]),
}
CAMERA = {"eye": [0.0, 4.5, 6.5], "target": [0.0, 0.2, 0.0], "up": [0.0, 1.0, 0.0], "fov": 45.0}


def accuracy(name, width, height):
    """(wrong outside the band, band, ground pixels, shadowed) for one of ACCURACY_SCENES."""
    objects, lights = ACCURACY_SCENES[name]
    on, shadowed = shadow_mask(objects, lights, CAMERA, width=width, height=height)
    ground = on.object_id == 0
    points = ground_points(CAMERA["eye"], camera_rays(CAMERA["eye"], CAMERA["target"], CAMERA["up"],
                                                      CAMERA["fov"], width, height))
    s = scene(objects, lights, CAMERA)
    tri = np.concatenate([o.mesh.vertices[o.mesh.faces] for o in s.objects[1:]])
    light = lights[0]
    p = points[ground]
    if light["type"] == "directional":
        blocked = occluded(p, tri, -np.asarray(s.lights[0].direction), directional=True)
    else:
        blocked = occluded(p, tri, light["position"])
    reference = np.zeros(ground.shape, bool)
    reference[ground] = blocked
    if light["type"] == "spot":  # outside the cone nothing is lit, so nothing is shadowed
        axis = np.asarray(s.lights[0].direction)
        to_p = points - np.asarray(light["position"])
        cos = np.einsum("...k,k", to_p / np.linalg.norm(to_p, axis=-1, keepdims=True), axis)
        inside = cos > math.cos(math.radians(light["cone"]))
        reference &= inside
        ground &= inside
    wrong, band, n = shadow_errors(shadowed, reference, ground)
    return wrong, band, n, int(reference.sum())


@pytest.mark.parametrize("name", list(ACCURACY_SCENES))
def test_shadows_match_exact_ray_casting(name):
    """Outside a 1-pixel band along the shadow boundaries, at most 0.1 % of the ground's
    pixels are wrongly shadowed or wrongly lit against exact visibility."""
    wrong, band, n, shadowed = accuracy(name, 160, 120)
    assert shadowed > 50, "the scene must cast a visible shadow"
    assert wrong <= 0.001 * n, f"{wrong} wrong of {n}"


def test_no_shadow_acne_on_a_coarse_sphere():
    """An 80-triangle icosphere, Phong shaded, with a plane far below it (so shadow rays are
    traced) and nothing between it and the light: no pixel of its lit side where N·L > 0.05
    (N the interpolated normal) is shadowed (Hanika's terminator offset)."""
    from engine.camera import camera_frame
    from engine.kernels.raster import rasterize

    W = H = 128
    light = np.array([3.0, 1.0, 2.0])
    cam = {"eye": [0.0, 0.3, 5.0], "target": [0.0, 0.0, 0.0], "up": [0.0, 1.0, 0.0], "fov": 30.0}
    objects = [{"mesh": "sphere", "params": {"radius": 1.0, "subdivisions": 1}, "material": "ball"},
               dict(GROUND, translate=[0.0, -3.0, 0.0])]
    lights = [{"type": "point", "position": light.tolist(), "intensity": 2.0}]
    on, shadowed = shadow_mask(objects, lights, cam, width=W, height=H)
    s = scene(objects, lights, cam, width=W, height=H)
    assert shadow_plan(s)[0][0]   # shadows are traced
    mesh = s.objects[0].mesh
    frame = camera_frame(s.camera, W, H)
    face_id, bary, _ = rasterize(frame.to_camera(mesh.vertices), mesh.faces, frame.projection())
    ball = on.object_id == 0
    f = face_id[ball]
    b1, b2 = bary[ball][:, 0], bary[ball][:, 1]
    b = np.stack([1 - b1 - b2, b1, b2], axis=1)
    P = np.einsum("pi,pik->pk", b, mesh.vertices[mesh.faces[f]])
    N = np.einsum("pi,pik->pk", b, mesh.vertex_normals[mesh.faces[f]])
    N /= np.linalg.norm(N, axis=1)[:, None]
    L = light - P
    L /= np.linalg.norm(L, axis=1)[:, None]
    n_dot_l = np.einsum("pk,pk->p", N, L)
    assert (n_dot_l > 0.05).sum() > 2000
    acne = shadowed[ball] & (n_dot_l > 0.05)
    assert acne.sum() == 0, f"{acne.sum()} shadowed pixels where N·L > 0.05"


def test_contact_shadow_without_a_gap():
    """A box standing on the plane, a light from the side, seen from above: its shadow starts
    at its foot, with no lit ground pixel between the box and its shadow (≤ 1 pixel)."""
    view, W, H = 3.0, 200, 200
    angle = math.radians(55.0)
    objects = [GROUND, {"mesh": "box", "params": {"extents": [0.8, 0.5, 0.8]},
                        "translate": [0.013, 0.25, 0.021], "material": "ball"}]
    lights = [{"type": "directional", "direction": [math.sin(angle), -math.cos(angle), 0.0],
               "intensity": 2.0}]
    on, shadowed = shadow_mask(objects, lights, top_camera(view), width=W, height=H)
    box = on.object_id == 1
    rows = np.flatnonzero(box.any(axis=1))[2:-2]
    gaps = []
    for i in rows:
        edge = np.flatnonzero(box[i]).max()   # the box's side away from the light (+x)
        run = shadowed[i, edge + 1:]
        gaps.append(int(np.argmax(run)))       # lit pixels before the first shadowed one
        assert run[:10].sum() >= 9             # and the shadow goes on from there
    assert max(gaps) <= 1, f"gap of {max(gaps)} pixels"


def _plane_mesh(vertices, normals):
    """What _in_one_plane reads of a Mesh."""
    from types import SimpleNamespace

    return SimpleNamespace(vertices=vertices, face_normals=normals,
                           bounds=np.stack([vertices.min(axis=0), vertices.max(axis=0)]))


def test_one_plane_test_matches_its_definition_past_the_first_faces():
    """``_in_one_plane`` (which tests each mesh's first faces before all of them) answers as
    the definition over every face and vertex at once does: planes of 300 faces, some with
    zero normals first, with one vertex lifted or one normal tilted past the first 64, in one
    mesh or split into two, and a mesh whose faces all have zero normals."""
    from engine.rendering import _in_one_plane

    def definition(meshes):
        points = np.concatenate([m.vertices for m in meshes])
        normals = np.concatenate([m.face_normals for m in meshes])
        normals = normals[np.any(normals != 0.0, axis=1)]
        if not normals.shape[0]:
            return False
        n = normals[0]
        size = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
        return bool(np.all(np.abs(normals @ n) >= 1.0 - 1e-12)
                    and np.all(np.abs((points - points[0]) @ n) <= 1e-12 * max(size, 1e-300)))

    rng = np.random.default_rng(3)
    tilt = np.array([0.0, np.sin(1e-5), np.cos(1e-5)])
    cases = []
    for change in ("none", "lift", "tilt", "flip", "zeros first", "all zero"):
        vertices = np.column_stack([rng.uniform(-5, 5, (450, 2)), np.full(450, 2.0)])
        normals = np.tile([0.0, 0.0, 1.0], (300, 1))
        if change == "lift":
            vertices[400, 2] += 1e-6
        elif change == "tilt":
            normals[200] = tilt
        elif change == "flip":
            normals[150:] *= -1.0   # antiparallel normals: still one plane
        elif change == "zeros first":
            normals[:70] = 0.0
        elif change == "all zero":
            normals[:] = 0.0
        one = [_plane_mesh(vertices, normals)]
        two = [_plane_mesh(vertices[:100], normals[:40]), _plane_mesh(vertices[100:], normals[40:])]
        cases += [(change, one), (change, two)]
    answers = {}
    for change, meshes in cases:
        assert _in_one_plane(meshes) is definition(meshes), change
        answers.setdefault(change, set()).add(_in_one_plane(meshes))
    assert answers == {"none": {True}, "lift": {False}, "tilt": {False}, "flip": {True},
                       "zeros first": {True}, "all zero": {False}}


def test_what_needs_no_shadow_work():
    """No shadow rays for lights with shadows = false, for a single convex object on its
    own, or for surfaces all in one plane; the images are those of unshadowed renders."""
    light = [{"type": "point", "position": [1.0, 2.0, 3.0], "intensity": 1.0}]
    cam = {"eye": [0.0, 1.0, 5.0], "target": [0.0, 0.0, 0.0], "up": [0.0, 1.0, 0.0], "fov": 40.0}
    ball = [{"mesh": "sphere", "params": {"subdivisions": 2}, "material": "ball"}]
    plan = shadow_plan(scene(ball, light, cam))
    assert plan == [(False, "nothing to shadow: a single convex solid seen from outside")]
    tiles = [dict(GROUND, translate=[x, 0.0, 0.0], params={"size": 0.9}) for x in (-1.0, 0.0, 1.0)]
    assert "one plane" in shadow_plan(scene(tiles, light, cam))[0][1]
    assert shadow_plan(scene(ball, light, cam, shadows=False))[0] == (False, "shadows = false")
    torus = [{"mesh": "torus", "material": "ball"}]
    assert shadow_plan(scene(torus, light, cam))[0][0]   # not convex: it can shadow itself
    for objects in (ball, tiles):
        a = render(scene(objects, light, cam)).xyz
        b = render(scene(objects, light, cam, shadows=False)).xyz
        assert np.array_equal(a, b)
