"""Polygons through triangulation: the lecture's flat shading, one colour per polygon.

Expected values are computed here in numpy from the polygon's own vertices: Newell's normal
(Σ v_i × v_i+1 over the boundary) and the area centroid of its fan, and the lighting
equation of tests/test_render_physics.py evaluated there.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import white_xyz
from engine import render
from engine.meshes import POLYGONS, build_mesh, load_mesh_file, make_primitive, transform_matrix
from engine.mesh_files import match_polygons
from test_render_physics import RTOL, _phong_equation, make_scene, unit

# A non-planar quad (corner 3 lifted 0.3 out of the others' plane) and a planar convex
# pentagon beside it, both facing +z, and one plain triangle.
POLYGON_OBJ = """# two polygons and a triangle
v -1.6 -0.6 0
v -0.4 -0.7 0
v -0.3 0.6 0.3
v -1.5 0.5 0
v 0.3 -0.6 0
v 1.4 -0.5 0
v 1.7 0.3 0
v 1.0 0.9 0
v 0.3 0.5 0
v -0.2 -0.9 0
v 0.2 -0.9 0
v 0.0 -0.75 0
f 1 2 3 4
f 5 6 7 8 9
f 10 11 12
"""


def newell_normal(loop: np.ndarray) -> np.ndarray:
    """Newell's normal of a polygon (n, 3): Σ v_i × v_i+1, normalised."""
    return unit(np.cross(loop, np.roll(loop, -1, axis=0)).sum(axis=0))


def fan_centroid(loop: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Area centroid of the fan (v0, v_i, v_i+1), areas projected on the Newell plane."""
    tris = np.array([[loop[0], loop[i], loop[i + 1]] for i in range(1, len(loop) - 1)])
    w = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]) @ normal
    return (w[:, None] * tris.mean(axis=1)).sum(axis=0) / w.sum()


def test_obj_polygons_survive_triangulation(tmp_path):
    path = tmp_path / "poly.obj"
    path.write_text(POLYGON_OBJ)
    for process in (True, False):
        mesh = build_mesh(load_mesh_file(path, process=process))
        assert mesh.faces.shape == (6, 3)
        np.testing.assert_array_equal(mesh.polygons, [0, 0, 1, 1, 1, 2])


def test_ply_polygon_face_lists(tmp_path):
    path = tmp_path / "quads.ply"
    # ASCII PLY with one quad and one triangle
    path.write_text("ply\nformat ascii 1.0\nelement vertex 5\nproperty float x\nproperty float y\n"
                    "property float z\nelement face 2\nproperty list uchar int vertex_indices\n"
                    "end_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n2 0 0\n4 0 1 2 3\n3 1 4 2\n")
    mesh = build_mesh(load_mesh_file(path, process=False))
    assert mesh.faces.shape == (3, 3)
    in_quad = (mesh.faces == 0).any(axis=1) | (mesh.faces == 3).any(axis=1)  # trimesh reorders
    assert in_quad.sum() == 2 and np.unique(mesh.polygons[in_quad]).size == 1
    assert np.unique(mesh.polygons).size == 2
    # binary PLY of two quads (trimesh's binary reader needs one list length throughout)
    import struct

    header = ("ply\nformat binary_little_endian 1.0\nelement vertex 6\nproperty float x\n"
              "property float y\nproperty float z\nelement face 2\n"
              "property list uchar int vertex_indices\nend_header\n").encode()
    corners = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [2, 1, 0]],
                       dtype=np.float32)
    quads = struct.pack("<B4i", 4, 0, 1, 2, 3) + struct.pack("<B4i", 4, 1, 4, 5, 2)
    (tmp_path / "bin.ply").write_bytes(header + corners.tobytes() + quads)
    mesh = build_mesh(load_mesh_file(tmp_path / "bin.ply"))
    left = mesh.vertices[mesh.faces].mean(axis=1)[:, 0] < 1.0
    assert np.unique(mesh.polygons[left]).size == 1 and np.unique(mesh.polygons[~left]).size == 1
    assert mesh.polygons[left][0] != mesh.polygons[~left][0]


def test_triangle_only_files_have_no_polygons(tmp_path):
    path = tmp_path / "tri.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n")
    assert build_mesh(load_mesh_file(path)).polygons is None


def test_match_polygons_gives_unexplained_triangles_their_own_polygon():
    vertices = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=float)
    faces = np.array([[0, 1, 3], [1, 2, 3]])  # the other diagonal than the file's fan
    np.testing.assert_array_equal(match_polygons(vertices, faces, vertices, [[0, 1, 2, 3]]), [1, 2])
    np.testing.assert_array_equal(
        match_polygons(vertices, np.array([[2, 3, 0], [0, 1, 2]]), vertices, [[0, 1, 2, 3]]), [0, 0])


@pytest.mark.parametrize("name, params, count", [
    ("plane", {"subdivisions": 3}, 9), ("box", {}, 6), ("cylinder", {"sections": 8}, 10),
    ("torus", {"major_sections": 6, "minor_sections": 4}, 24), ("sphere", {"subdivisions": 1}, None)])
def test_primitive_quads_are_planar_polygons(name, params, count):
    tm = make_primitive(name, params)
    mesh = build_mesh(tm, matrix=transform_matrix(rotate=[10, 20, 30], scale=[1, 2, 3]))
    if count is None:
        assert mesh.polygons is None and POLYGONS not in tm.face_attributes
        return
    assert mesh.polygons.max() + 1 == count and np.unique(mesh.polygons).size == count
    for p in range(count):
        normals = mesh.face_normals[mesh.polygons == p]
        np.testing.assert_allclose(normals, np.broadcast_to(normals[0], normals.shape), atol=1e-12)


def test_mirror_keeps_polygons():
    tm = make_primitive("box")
    m = build_mesh(tm)
    mirrored = build_mesh(tm, matrix=transform_matrix(scale=[-1, 1, 1]))
    np.testing.assert_array_equal(m.polygons, mirrored.polygons)


def _point_light_scene(objects, eye=(0.3, 0.2, 4.0)):
    return make_scene(
        width=96, height=64, samples=301,
        camera={"eye": list(eye), "target": [0, 0, 0], "up": [0, 1, 0], "fov": 40.0},
        lights=[{"type": "point", "position": [0.5, 1.5, 1.2], "spectrum": "D65",
                 "intensity": 2.0, "attenuation": [0.5, 0.2, 0.1]}],
        materials={"m": {"kd": 0.6, "ks": 0.4, "ka": 0.0, "shininess": 8.0}},
        objects=objects)


def test_flat_polygon_is_one_colour_at_newell_normal_and_centroid(tmp_path):
    path = tmp_path / "poly.obj"
    path.write_text(POLYGON_OBJ)
    eye = np.array([0.3, 0.2, 4.0])
    scene = _point_light_scene([{"mesh": str(path), "material": "m", "shading": "flat"}],
                               eye=tuple(eye))
    r = render(scene)
    mesh = scene.objects[0].mesh
    from engine.camera import camera_frame
    from engine.kernels.raster import Projection, rasterize

    cam = camera_frame(scene.camera, 96, 64)
    face_id, _, _ = rasterize(cam.to_camera(mesh.vertices), mesh.faces,
                              Projection(near=cam.near, perspective=True, scale_x=cam.scale_x,
                                         scale_y=cam.scale_y, width=96, height=64))
    file_v = np.array([[float(x) for x in line.split()[1:]] for line in POLYGON_OBJ.splitlines()
                       if line.startswith("v ")])
    loops = {0: file_v[[0, 1, 2, 3]], 1: file_v[[4, 5, 6, 7, 8]], 2: file_v[[9, 10, 11]]}
    for p, loop in loops.items():
        shown = np.isin(face_id, np.flatnonzero(mesh.polygons == p))
        assert shown.sum() > 5
        px = r.xyz[shown]
        assert np.all(px == px[0]), f"polygon {p} shows {np.unique(px, axis=0).shape[0]} colours"
        n = newell_normal(loop)
        c = fan_centroid(loop, n) if len(loop) > 3 else loop.mean(axis=0)
        expected = _phong_equation(c, n, unit(eye - c), np.array([0.5, 1.5, 1.2]),
                                   2.0 * white_xyz("D65"), 0.6, 0.4, 8.0, att=(0.5, 0.2, 0.1))
        np.testing.assert_allclose(px[0], expected, rtol=RTOL, err_msg=f"polygon {p}")
    # the quad is not planar: its two triangles' own normals differ from the Newell normal
    quad = mesh.face_normals[mesh.polygons == 0]
    assert quad[0] @ quad[1] < 0.99


def test_quad_plane_has_no_diagonal_seam():
    # a point light close to a one-quad plane: per-triangle flat shading shows two values
    scene = make_scene(width=40, height=40, samples=31,
                       lights=[{"type": "point", "position": [0.8, 0.3, 0.6], "spectrum": "D65",
                                "intensity": 1.0}],
                       objects=[{"mesh": "plane", "rotate": [90, 0, 0], "material": "white",
                                 "params": {"size": 1.5}, "shading": "flat"}])
    y = render(scene).xyz[..., 1]
    values = np.unique(y[y > 0])
    assert values.size == 1
    # the quad's centre (0, 0, 0), normal +z: the equation there
    expected = _phong_equation(np.zeros(3), np.array([0, 0, 1.0]), np.array([0, 0, 1.0]),
                               np.array([0.8, 0.3, 0.6]), white_xyz("D65"), 1.0, 0.0, 1.0)[1]
    np.testing.assert_allclose(values[0], expected, rtol=1e-4)  # 31 samples vs the 1 nm sum


def test_flat_polygon_shadow_rays_skip_its_own_triangles(tmp_path):
    # a non-planar quad lit from where its centroid's ray would cross its own other
    # triangle: lit all the same (only another object's face may shadow it)
    path = tmp_path / "fold.obj"
    path.write_text("v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 1.5\nf 1 2 3 4\n")
    loop = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 1.5]], dtype=float)
    n = newell_normal(loop)
    c = fan_centroid(loop, n)
    # towards the lifted corner, 11° above the Newell plane: a ray from the centroid skipping
    # only the first triangle meets the second (checked below), so it must skip both
    t = loop[3] - c
    t = unit(t - (t @ n) * n)
    d = unit(t + 0.2 * n)
    light = c + 3.0 * d
    from engine.kernels.visibility import build_bvh, make_occluders, occluded_rays

    mesh = build_mesh(load_mesh_file(path))
    bvh = build_bvh(mesh.vertices, mesh.faces)
    ray = ((c + 1e-7 * n)[None], d[None], np.array([3.0]), np.array([0]), np.array([-1]))
    assert occluded_rays(make_occluders(bvh, mesh.faces), *ray)[0] == -1
    assert occluded_rays(make_occluders(bvh, mesh.faces, polygon=mesh.polygons), *ray)[0] == 0
    base = dict(width=32, height=32, samples=31,
                camera={"eye": (c + 4 * n).tolist(), "target": c.tolist(), "up": [0, 1, 0],
                        "fov": 60.0},
                materials={"m": {"kd": 1.0, "ks": 0.0, "ka": 0.0}},
                objects=[{"mesh": str(path), "material": "m", "shading": "flat"}])
    lit = [{"type": "point", "position": light.tolist(), "spectrum": "D65", "intensity": 1.0,
            "shadows": s} for s in (True, False)]
    with_shadows = render(make_scene(lights=lit[:1], **base))
    without = render(make_scene(lights=lit[1:], **base))
    assert with_shadows.mask.any() and with_shadows.xyz[with_shadows.mask][:, 1].min() > 0
    np.testing.assert_array_equal(with_shadows.xyz, without.xyz)


def test_gouraud_and_phong_ignore_polygons():
    # the same triangles without polygon ids render bitwise the same in Gouraud and Phong
    tm = make_primitive("plane", {"size": 1.5, "subdivisions": 2})
    plain = tm.copy()
    plain.face_attributes.pop(POLYGONS)
    assert build_mesh(plain).polygons is None
    for shading in ("gouraud", "phong"):
        scene = _point_light_scene([{"mesh": "plane", "rotate": [90, 0, 0], "material": "m",
                                     "params": {"size": 1.5, "subdivisions": 2},
                                     "shading": shading}])
        a = render(scene)
        mesh = scene.objects[0].mesh
        scene.objects[0].mesh = build_mesh(plain, matrix=transform_matrix(rotate=[90, 0, 0]))
        assert scene.objects[0].mesh.polygons is None and mesh.polygons is not None
        np.testing.assert_array_equal(a.xyz, render(scene).xyz)
