"""Tests for engine.meshes: primitives, mesh files, transforms and normals."""

from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from engine.errors import SceneError
from engine.meshes import (
    FILE_NORMALS,
    PRIMITIVES,
    Mesh,
    build_mesh,
    load_mesh_file,
    make_primitive,
    transform_matrix,
)

DATA = Path(__file__).resolve().parents[1] / "data" / "meshes"
WHERE = "scene.toml: object[2].mesh"
S3 = 1 / np.sqrt(3)


def unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def outward_fraction(mesh: Mesh, centre=None) -> float:
    """Share of faces whose normal points away from the centre (through the face centroid)."""
    centre = mesh.vertices.mean(axis=0) if centre is None else centre
    to_face = mesh.vertices[mesh.faces].mean(axis=1) - centre
    return float(np.mean(np.einsum("ij,ij->i", mesh.face_normals, to_face) > 0))


def signed_volume(mesh: Mesh) -> float:
    return trimesh.Trimesh(mesh.vertices, mesh.faces, process=False).volume


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


# ---------------------------------------------------------------------------- primitives


def test_primitive_names():
    assert {"plane", "sphere", "box", "cylinder", "torus", "icosphere"} <= set(PRIMITIVES)
    assert PRIMITIVES["icosphere"] is PRIMITIVES["sphere"]
    # builders can be called directly with keyword arguments
    assert np.allclose(PRIMITIVES["box"](extents=[1, 2, 3]).extents, [1, 2, 3])


@pytest.mark.parametrize("n", [1, 3])
def test_plane_counts_bounds_and_normal(n):
    tm = make_primitive("plane", {"size": 4.0, "subdivisions": n})
    assert len(tm.vertices) == (n + 1) ** 2
    assert len(tm.faces) == 2 * n * n
    assert np.allclose(tm.bounds, [[-2, 0, -2], [2, 0, 2]])
    assert np.isclose(tm.area, 16.0)
    m = build_mesh(tm)
    assert np.array_equal(m.face_normals, np.tile([0.0, 1.0, 0.0], (2 * n * n, 1)))
    assert np.allclose(m.vertex_normals, [0, 1, 0], atol=1e-15)


def test_plane_default_and_rotated_to_z():
    tm = make_primitive("plane", {})
    assert np.allclose(tm.bounds, [[-1, 0, -1], [1, 0, 1]])
    m = build_mesh(tm, matrix=transform_matrix(rotate=[90, 0, 0]))
    assert np.array_equal(m.face_normals, [[0, 0, 1], [0, 0, 1]])
    assert np.array_equal(m.vertex_normals, np.tile([0.0, 0.0, 1.0], (4, 1)))
    assert np.array_equal(m.vertices[:, 2], np.zeros(4))  # exact quarter turn: still flat


@pytest.mark.parametrize("s", [0, 1, 3])
def test_sphere_counts_radius_watertight_outward(s):
    tm = make_primitive("sphere", {"radius": 2.5, "subdivisions": s})
    assert len(tm.vertices) == 10 * 4**s + 2
    assert len(tm.faces) == 20 * 4**s
    assert np.allclose(np.linalg.norm(tm.vertices, axis=1), 2.5, atol=1e-12)
    # the icosahedron's vertices (0, +-1, +-phi) are off the axes; edge midpoints are on them
    phi = (1 + np.sqrt(5)) / 2
    half = 2.5 if s > 0 else 2.5 * phi / np.sqrt(1 + phi**2)
    assert np.allclose(tm.bounds, [[-half] * 3, [half] * 3], atol=1e-12)
    assert tm.is_watertight
    assert outward_fraction(build_mesh(tm), centre=np.zeros(3)) == 1.0


def test_sphere_default_and_alias():
    tm = make_primitive("sphere", {})
    assert len(tm.faces) == 1280 and np.allclose(tm.bounds, [[-1] * 3, [1] * 3])
    assert len(make_primitive("icosphere", {"subdivisions": 1}).faces) == 80


def test_box_counts_bounds_watertight_outward():
    tm = make_primitive("box", {"extents": [1, 2, 3]})
    assert (len(tm.vertices), len(tm.faces)) == (8, 12)
    assert np.allclose(tm.bounds, [[-0.5, -1, -1.5], [0.5, 1, 1.5]])
    assert tm.is_watertight
    m = build_mesh(tm)
    assert outward_fraction(m, np.zeros(3)) == 1.0
    assert np.isclose(signed_volume(m), 6.0)
    # every face normal is an axis
    assert np.allclose(np.sort(np.abs(m.face_normals), axis=1), [0, 0, 1])
    assert np.allclose(make_primitive("box", {}).bounds, [[-1] * 3, [1] * 3])
    assert np.allclose(make_primitive("box", {"extents": 3}).extents, [3, 3, 3])


def test_cylinder_axis_y():
    tm = make_primitive("cylinder", {"radius": 0.5, "height": 3.0, "sections": 16})
    assert (len(tm.vertices), len(tm.faces)) == (2 * 16 + 2, 4 * 16)
    assert np.allclose(tm.bounds, [[-0.5, -1.5, -0.5], [0.5, 1.5, 0.5]])
    assert tm.is_watertight
    m = build_mesh(tm)
    assert signed_volume(m) > 0
    assert outward_fraction(m, np.zeros(3)) == 1.0
    # side faces are vertical and caps face +-y: the axis is y
    caps = np.abs(m.face_normals[:, 1]) > 0.5
    assert caps.sum() == 2 * 16
    assert np.allclose(np.abs(m.face_normals[caps, 1]), 1.0)
    assert np.allclose(m.face_normals[~caps, 1], 0.0, atol=1e-12)
    d = make_primitive("cylinder", {})
    assert len(d.faces) == 128 and np.allclose(d.bounds, [[-1] * 3, [1] * 3])


def test_torus_in_xz_plane():
    # section counts divisible by 4 put vertices on the extremes of the bounding box
    tm = make_primitive("torus", {"major_radius": 2.0, "minor_radius": 0.5,
                                  "major_sections": 20, "minor_sections": 12})
    assert (len(tm.vertices), len(tm.faces)) == (240, 480)
    assert np.allclose(tm.bounds, [[-2.5, -0.5, -2.5], [2.5, 0.5, 2.5]], atol=1e-12)
    assert tm.is_watertight
    m = build_mesh(tm)
    assert signed_volume(m) > 0
    # outward = away from the nearest point of the tube's centre circle
    centroid = m.vertices[m.faces].mean(axis=1)
    ring = centroid * [1, 0, 1]
    ring = 2.0 * ring / np.linalg.norm(ring, axis=1, keepdims=True)
    assert np.all(np.einsum("ij,ij->i", m.face_normals, centroid - ring) > 0)
    d = make_primitive("torus", {})
    assert (len(d.vertices), len(d.faces)) == (48 * 24, 2 * 48 * 24)
    assert np.allclose(d.bounds, [[-1.3, -0.3, -1.3], [1.3, 0.3, 1.3]], atol=1e-12)


def test_unknown_primitive_suggests():
    with pytest.raises(SceneError) as e:
        make_primitive("spher", {}, where=WHERE)
    msg = str(e.value)
    assert msg.startswith(WHERE + ": ")
    assert "did you mean 'sphere'?" in msg
    for name in ("box", "cylinder", "plane", "torus"):
        assert f"'{name}'" in msg


def test_unknown_param_suggests():
    with pytest.raises(SceneError) as e:
        make_primitive("sphere", {"radus": 2}, where=WHERE)
    msg = str(e.value)
    assert msg.startswith(WHERE + ": ") and "'radus'" in msg
    assert "did you mean 'radius'?" in msg
    with pytest.raises(SceneError, match="did you mean 'minor_radius'"):
        make_primitive("torus", {"minor_radiu": 0.1})
    with pytest.raises(SceneError, match="unknown sphere parameter 'where'"):
        make_primitive("sphere", {"where": "x"})


@pytest.mark.parametrize(
    "name, params, expected, found",
    [
        ("sphere", {"radius": -1}, "'radius': expected a finite number > 0", "got -1"),
        ("sphere", {"radius": 0}, "> 0", "got 0"),
        ("sphere", {"radius": "big"}, "expected a finite number", "got the string 'big'"),
        ("sphere", {"radius": True}, "expected a finite number", "got bool True"),
        ("sphere", {"radius": float("nan")}, "finite", "got nan"),
        ("sphere", {"subdivisions": 9}, "whole number from 0 to 8", "got 9"),
        ("sphere", {"subdivisions": 2.5}, "whole number", "got float 2.5"),
        ("box", {"extents": [1, 2]}, "list of 3 numbers", "got a list of 2"),
        ("box", {"extents": [1, -2, 3]}, "'extents'[1]: expected a finite number > 0", "got -2"),
        ("box", {"extents": "123"}, "list of 3 numbers", "got the string '123'"),
        ("plane", {"subdivisions": 0}, "whole number from 1", "got 0"),
        ("cylinder", {"sections": 2}, "whole number from 3", "got 2"),
        ("cylinder", {"height": -2}, "> 0", "got -2"),
        ("torus", {"minor_radius": 1.5}, "smaller than 'major_radius'", "found 1.5"),
    ],
)
def test_bad_params(name, params, expected, found):
    with pytest.raises(SceneError) as e:
        make_primitive(name, params, where=WHERE)
    msg = str(e.value)
    assert msg.startswith(WHERE + ": ")
    assert expected in msg and found in msg


def test_bad_params_container():
    with pytest.raises(SceneError, match="table"):
        make_primitive("box", [1, 2, 3])
    with pytest.raises(SceneError, match="string"):
        make_primitive(3, {})
    assert len(make_primitive("box", None).faces) == 12


# ------------------------------------------------------------------------------- normals


def test_sphere_vertex_normals_radial():
    # On icospheres with 0 or 1 subdivisions every vertex has a symmetric fan, so both
    # rules give the radial direction exactly.
    for s in (0, 1):
        tm = make_primitive("sphere", {"radius": 3.0, "subdivisions": s})
        for mode in ("angle", "average"):
            m = build_mesh(tm, normals=mode)
            assert np.allclose(m.vertex_normals, tm.vertices / 3.0, rtol=0, atol=1e-9)
    # Further subdivision makes the fans unequal: neither rule is exactly radial, the
    # angle-weighted one is closer (about 5e-3 and 8e-3 here).
    tm = make_primitive("sphere", {"radius": 3.0, "subdivisions": 3})
    err = {mode: np.abs(build_mesh(tm, normals=mode).vertex_normals - tm.vertices / 3.0).max()
           for mode in ("angle", "average")}
    assert err["angle"] < 6e-3 and err["average"] < 1e-2
    assert err["angle"] < err["average"]


def test_angle_mode_is_trimesh_rule():
    for tm in (make_primitive("sphere", {"subdivisions": 2}), make_primitive("cylinder", {}),
               make_primitive("torus", {}), load_mesh_file(DATA / "wedge.ply")):
        ref = trimesh.geometry.weighted_vertex_normals(
            len(tm.vertices), tm.faces, tm.face_normals, tm.face_angles)
        assert np.allclose(build_mesh(tm).vertex_normals, ref, rtol=0, atol=1e-12)


def test_two_face_fan_by_hand():
    # O = (0,0,0), A = (1,0,0), B = (0,1,0), C = (0,1,1).
    # face OAB: normal +z, angles 90 deg at O, 45 at A, 45 at B
    # face OBC: normal +x, angles 45 deg at O, 90 at B, 45 at C
    tm = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 1, 1]], [[0, 1, 2], [0, 2, 3]],
                         process=False)
    angle = build_mesh(tm, normals="angle")
    average = build_mesh(tm, normals="average")
    assert np.allclose(angle.face_normals, [[0, 0, 1], [1, 0, 0]], atol=1e-15)
    # O: (pi/4 x + pi/2 z) -> (1, 0, 2)/sqrt5; B: (pi/2 x + pi/4 z) -> (2, 0, 1)/sqrt5
    s5 = np.sqrt(5)
    expected_angle = [[1 / s5, 0, 2 / s5], [0, 0, 1], [2 / s5, 0, 1 / s5], [1, 0, 0]]
    expected_average = [[S3 * np.sqrt(1.5), 0, S3 * np.sqrt(1.5)], [0, 0, 1],
                        [np.sqrt(0.5), 0, np.sqrt(0.5)], [1, 0, 0]]
    assert np.allclose(angle.vertex_normals, expected_angle, rtol=0, atol=1e-15)
    assert np.allclose(average.vertex_normals, expected_average, rtol=0, atol=1e-15)


def test_box_corner_fan_by_hand():
    # Corner O of the unit cube [0,1]^3 with outward normals -x, -y, -z. The x = 0 side is
    # split into two triangles at O (45 deg each), the others are one 90-degree triangle.
    v = [[0, 0, 0], [0, 1, 0], [0, 1, 1], [0, 0, 1], [1, 0, 0]]
    f = [[0, 2, 1],   # x = 0, angle 45 at O
         [0, 3, 2],   # x = 0, angle 45 at O
         [0, 4, 3],   # y = 0
         [0, 1, 4]]   # z = 0
    tm = trimesh.Trimesh(v, f, process=False)
    angle = build_mesh(tm, normals="angle")
    average = build_mesh(tm, normals="average")
    assert np.allclose(angle.face_normals, [[-1, 0, 0], [-1, 0, 0], [0, -1, 0], [0, 0, -1]])
    # angle: 2 * 45 deg of -x, 90 of -y, 90 of -z -> the diagonal, as for an unsplit side
    assert np.allclose(angle.vertex_normals[0], [-S3, -S3, -S3], rtol=0, atol=1e-15)
    # average: -x counted twice -> (-2, -1, -1)/sqrt6
    assert np.allclose(average.vertex_normals[0], -np.array([2, 1, 1]) / np.sqrt(6), atol=1e-15)


def test_box_corners_angle_vs_average():
    tm = make_primitive("box", {})
    corner = tm.vertices / np.linalg.norm(tm.vertices, axis=1, keepdims=True)
    # angle weighting gives the diagonal at every corner whatever the split of the sides
    assert np.allclose(build_mesh(tm, normals="angle").vertex_normals, corner, atol=1e-15)
    # average: each side counts once per triangle it has at the corner (1 or 2)
    axis_of_face = np.argmax(np.abs(tm.face_normals), axis=1)
    counts = np.zeros((8, 3))
    for face, axis in zip(tm.faces, axis_of_face):
        counts[face, axis] += 1
    assert set(counts.sum(axis=1)) <= {4, 5, 6} and (counts == 2).any()
    avg = build_mesh(tm, normals="average").vertex_normals
    assert np.allclose(avg, unit(np.sign(tm.vertices) * counts), rtol=0, atol=1e-15)
    assert np.abs(avg - corner).max() > 0.2


def test_cancelling_normals_are_exactly_zero():
    v = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 5, 5]]  # the last vertex is unused
    tm = trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 1]], process=False)
    for mode in ("angle", "average"):
        for matrix in (None, transform_matrix(rotate=[10, 20, 30], scale=[1, 2, -3])):
            m = build_mesh(tm, normals=mode, matrix=matrix)
            assert np.array_equal(m.vertex_normals, np.zeros((4, 3)))
            assert np.allclose(np.abs(m.face_normals @ unit(np.cross(
                m.vertices[1] - m.vertices[0], m.vertices[2] - m.vertices[0]))), 1.0)
            assert np.isfinite(m.face_normals).all()


def test_zero_area_faces_get_zero_normals():
    v = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0], [0.1, 0.2, 0.3], [0.3, 0.6, 0.9]]
    f = [[0, 1, 2], [0, 1, 3], [1, 1, 2], [0, 4, 5]]  # collinear, repeated index, collinear
    m = build_mesh(trimesh.Trimesh(v, f, process=False))
    assert np.array_equal(m.face_normals[0], [0, 0, 1])
    assert np.array_equal(m.face_normals[1:], np.zeros((3, 3)))
    # degenerate faces do not disturb the vertex normals; vertices 4, 5 have none
    assert np.allclose(m.vertex_normals[:3], [0, 0, 1])
    assert np.array_equal(m.vertex_normals[3:], np.zeros((3, 3)))


def test_mesh_arrays():
    m = build_mesh(make_primitive("torus", {}), matrix=transform_matrix(translate=[1, 2, 3]))
    assert m.vertices.dtype == np.float64 and m.faces.dtype == np.int64
    assert m.vertex_normals.dtype == np.float64 and m.face_normals.dtype == np.float64
    for a in (m.vertices, m.faces, m.vertex_normals, m.face_normals):
        assert a.flags.c_contiguous and a.flags.writeable and np.isfinite(a).all()
    assert np.allclose(np.linalg.norm(m.vertex_normals, axis=1), 1.0)
    assert np.allclose(np.linalg.norm(m.face_normals, axis=1), 1.0)


def test_unknown_normals_mode():
    with pytest.raises(SceneError) as e:
        build_mesh(make_primitive("box", {}), normals="angel", where=WHERE)
    assert str(e.value).startswith(WHERE + ": ") and "did you mean 'angle'?" in str(e.value)


def test_file_normals_missing_on_primitive():
    with pytest.raises(SceneError, match="no vertex normals from a file") as e:
        build_mesh(make_primitive("sphere", {}), normals="file", where=WHERE)
    assert str(e.value).startswith(WHERE + ": ")


def test_build_mesh_bad_input():
    box = make_primitive("box", {})
    with pytest.raises(SceneError, match="4x4"):
        build_mesh(box, matrix=np.eye(3))
    with pytest.raises(SceneError, match="affine"):
        build_mesh(box, matrix=np.ones((4, 4)))
    with pytest.raises(SceneError, match="singular"):
        build_mesh(box, matrix=np.diag([1.0, 0.0, 1.0, 1.0]))
    with pytest.raises(SceneError, match="4x4"):
        build_mesh(box, matrix="identity")
    with pytest.raises(SceneError, match="Trimesh"):
        build_mesh("box")
    with pytest.raises(SceneError, match="no triangles"):
        build_mesh(trimesh.Trimesh(np.zeros((3, 3)), np.zeros((0, 3), int)))
    bad = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, np.nan, 0]], [[0, 1, 2]], process=False)
    with pytest.raises(SceneError, match="non-finite"):
        build_mesh(bad)


# ---------------------------------------------------------------------------- transforms


def apply(m, p):
    return (m @ np.append(p, 1.0))[:3]


def test_rotation_axes_and_direction():
    assert np.array_equal(apply(transform_matrix(rotate=[0, 0, 90]), [1, 0, 0]), [0, 1, 0])
    assert np.array_equal(apply(transform_matrix(rotate=[90, 0, 0]), [0, 1, 0]), [0, 0, 1])
    assert np.array_equal(apply(transform_matrix(rotate=[0, 90, 0]), [0, 0, 1]), [1, 0, 0])
    r = transform_matrix(rotate=[0, 0, 30])
    assert np.allclose(apply(r, [1, 0, 0]), [np.cos(np.pi / 6), 0.5, 0])


def test_rotation_order_x_then_y_then_z():
    m = transform_matrix(rotate=[90, 0, 90])
    # x first: (0,1,0) -Rx-> (0,0,1) -Rz-> (0,0,1); z first would give (-1,0,0)
    assert np.array_equal(apply(m, [0, 1, 0]), [0, 0, 1])
    assert np.array_equal(apply(m, [1, 0, 0]), [0, 1, 0])
    m = transform_matrix(rotate=[90, 90, 0])
    # (0,1,0) -Rx-> (0,0,1) -Ry-> (1,0,0)
    assert np.array_equal(apply(m, [0, 1, 0]), [1, 0, 0])
    rx, ry, rz = (transform_matrix(rotate=r) for r in ([20, 0, 0], [0, 30, 0], [0, 0, 40]))
    assert np.allclose(transform_matrix(rotate=[20, 30, 40]), rz @ ry @ rx, atol=1e-15)


def test_scale_rotate_translate_order():
    m = transform_matrix(translate=[1, 2, 3], rotate=[0, 0, 90], scale=[2, 1, 1])
    # scale (1,0,0) -> (2,0,0), rotate -> (0,2,0), translate -> (1,4,3)
    assert np.array_equal(apply(m, [1, 0, 0]), [1, 4, 3])
    assert np.array_equal(transform_matrix(scale=2.0), np.diag([2.0, 2, 2, 1]))
    assert np.array_equal(transform_matrix(), np.eye(4))
    assert np.array_equal(transform_matrix(rotate=[0, 0, -270]),
                          transform_matrix(rotate=[0, 0, 90]))


@pytest.mark.parametrize(
    "kwargs, fragment",
    [
        ({"scale": 0}, "non-zero"),
        ({"scale": [1, 0, 1]}, "non-zero"),
        ({"scale": [1, 2]}, "3 numbers"),
        ({"translate": [0, float("inf"), 0]}, "finite"),
        ({"translate": "up"}, "3 numbers"),
        ({"rotate": [0, None, 0]}, "number"),
    ],
)
def test_transform_matrix_validation(kwargs, fragment):
    with pytest.raises(SceneError, match=fragment) as e:
        transform_matrix(**kwargs, where=WHERE)
    assert str(e.value).startswith(WHERE + ": ")


def test_transform_moves_mesh():
    m = build_mesh(make_primitive("box", {"extents": [1, 2, 3]}),
                   matrix=transform_matrix(translate=[10, 0, 0], rotate=[0, 0, 90], scale=2))
    # extents (1,2,3) * 2 = (2,4,6); the quarter turn swaps x and y extents; shift 10 in x
    assert np.allclose(m.vertices.min(axis=0), [8, -1, -3])
    assert np.allclose(m.vertices.max(axis=0), [12, 1, 3])
    assert outward_fraction(m) == 1.0


def test_non_uniform_scale_ellipsoid_normals():
    a = np.array([3.0, 1.0, 0.5])
    matrix = transform_matrix(translate=[1, -2, 0.5], rotate=[30, 40, 50], scale=a)
    linear, t = matrix[:3, :3], matrix[:3, 3]
    tm = make_primitive("sphere", {"subdivisions": 1})  # object normals exactly radial
    m = build_mesh(tm, matrix=matrix)
    # analytic ellipsoid normal: gradient of |L^-1 (p - t)|^2 ~ L^-T L^-1 (p - t)
    inv = np.linalg.inv(linear)
    exact = unit((m.vertices - t) @ inv.T @ inv)
    assert np.allclose(m.vertex_normals, exact, rtol=0, atol=1e-12)
    # transforming normals like points would be far off: the test can tell
    naive = unit(tm.vertices @ linear.T)
    assert np.abs(naive - exact).max() > 0.3
    # face normals are perpendicular to the transformed edges, and outward
    tri = m.vertices[m.faces]
    for i, j in ((0, 1), (1, 2), (2, 0)):
        edge = unit(tri[:, j] - tri[:, i])
        assert np.abs(np.einsum("ij,ij->i", m.face_normals, edge)).max() < 1e-12
    assert outward_fraction(m, t) == 1.0
    # finer sphere: vertex normals still close to the analytic ones
    m3 = build_mesh(make_primitive("sphere", {"subdivisions": 3}), matrix=matrix)
    exact3 = unit((m3.vertices - t) @ inv.T @ inv)
    assert np.einsum("ij,ij->i", m3.vertex_normals, exact3).min() > np.cos(np.radians(3))


@pytest.mark.parametrize("scale", [[-1, 1, 1], [1, -2, 1], [-1, -1, -1], -0.5])
def test_mirror_keeps_faces_outward(scale):
    for name in ("box", "sphere", "torus"):
        tm = make_primitive(name, {})
        m = build_mesh(tm, matrix=transform_matrix(scale=scale, translate=[1, 2, 3]))
        assert signed_volume(m) > 0
        # the first corner stays, the other two swap
        assert np.array_equal(m.faces, tm.faces[:, [0, 2, 1]])
        if name != "torus":
            assert outward_fraction(m, np.array([1.0, 2, 3])) == 1.0
        # vertex normals point to the same side as the faces around them
        fn_at_vertex = np.zeros_like(m.vertices)
        np.add.at(fn_at_vertex, m.faces.ravel(), np.repeat(m.face_normals, 3, axis=0))
        assert np.einsum("ij,ij->i", m.vertex_normals, unit(fn_at_vertex)).min() > 0.8


@settings(max_examples=40, deadline=None)
@given(
    rotate=st.lists(st.floats(-360, 360), min_size=3, max_size=3),
    scale=st.lists(st.floats(0.2, 5) | st.floats(-5, -0.2), min_size=3, max_size=3),
    translate=st.lists(st.floats(-100, 100), min_size=3, max_size=3),
)
def test_any_transform_keeps_box_closed_and_outward(rotate, scale, translate):
    tm = make_primitive("box", {"extents": [1, 2, 3]})
    m = build_mesh(tm, matrix=transform_matrix(translate, rotate, scale))
    assert np.isclose(signed_volume(m), 6.0 * abs(np.prod(scale)))
    assert outward_fraction(m, np.array(translate)) == 1.0
    assert np.allclose(np.linalg.norm(m.face_normals, axis=1), 1.0)


# ---------------------------------------------------------------------------- mesh files

OBJ_QUAD = """v 0 0 0
v 1 0 0
v 0 1 0
v 1 1 0
{vn}f 1{a} 2{b} 3{c}
f 2{b} 4{d} 3{c}
"""


def obj_with_normals(path):
    vn = "vn 0 0 1\nvn 0 0 1\nvn 0 0 2\nvn 0.6 0 0.8\n"  # not all unit, one tilted
    return write(path, OBJ_QUAD.format(vn=vn, a="//1", b="//2", c="//3", d="//4"))


def obj_without_normals(path):
    return write(path, OBJ_QUAD.format(vn="", a="", b="", c="", d=""))


def test_obj_with_normals(tmp_path):
    tm = load_mesh_file(obj_with_normals(tmp_path / "quad.obj"))
    assert FILE_NORMALS in tm.vertex_attributes
    m = build_mesh(tm, normals="file")
    assert np.allclose(m.vertex_normals, [[0, 0, 1], [0, 0, 1], [0, 0, 1], [0.6, 0, 0.8]])
    # computed normals ignore the file: a flat quad has +z everywhere
    assert np.allclose(build_mesh(tm).vertex_normals, [0, 0, 1])
    # file normals transform with the normal matrix: x scaled by 2 halves their x part
    ms = build_mesh(tm, normals="file", matrix=transform_matrix(scale=[2, 1, 1]))
    assert np.allclose(ms.vertex_normals[3], unit([0.3, 0, 0.8]))
    # they survive a copy, unlike trimesh's normal cache
    assert np.allclose(build_mesh(tm.copy(), normals="file").vertex_normals[3], [0.6, 0, 0.8])


def test_obj_without_normals(tmp_path):
    tm = load_mesh_file(obj_without_normals(tmp_path / "quad.obj"))
    assert FILE_NORMALS not in tm.vertex_attributes
    _ = tm.vertex_normals  # trimesh now caches computed normals: still not "from the file"
    with pytest.raises(SceneError, match="no vertex normals from a file"):
        build_mesh(tm, normals="file")
    assert np.allclose(build_mesh(tm).vertex_normals, [0, 0, 1])


DUP_OBJ = """v 0 0 0
v 1 0 0
v 0 1 0
v 1 0 0
v 1 1 0
v 0 1 0
v 2 0 0
f 1 2 3
f 4 5 6
f 2 7 4
"""


def test_process_merges_duplicates(tmp_path):
    path = write(tmp_path / "dup.obj", DUP_OBJ)
    merged = load_mesh_file(path)
    assert len(merged.vertices) == 5
    m = build_mesh(merged)
    assert np.isfinite(m.face_normals).all()
    # the quad's two triangles now share an edge
    assert trimesh.Trimesh(m.vertices, m.faces[:2], process=False).edges_unique.shape[0] == 5


def test_process_false_keeps_file_as_is(tmp_path):
    tm = load_mesh_file(write(tmp_path / "dup.obj", DUP_OBJ), process=False)
    assert len(tm.vertices) == 7 and len(tm.faces) == 3
    assert np.array_equal(tm.faces, [[0, 1, 2], [3, 4, 5], [1, 6, 3]])
    m = build_mesh(tm, normals="average")
    assert np.array_equal(m.face_normals[:2], [[0, 0, 1], [0, 0, 1]])
    assert np.array_equal(m.face_normals[2], [0, 0, 0])  # zero-area (1,0,0)-(2,0,0)-(1,0,0)
    assert np.array_equal(m.vertex_normals[6], [0, 0, 0])  # used only by the zero-area face
    assert np.isfinite(m.vertex_normals).all()


def test_ply_wedge():
    tm = load_mesh_file(DATA / "wedge.ply")
    assert (len(tm.vertices), len(tm.faces)) == (6, 8)
    assert tm.is_watertight and np.isclose(tm.volume, 0.5)
    assert FILE_NORMALS not in tm.vertex_attributes
    m = build_mesh(tm)
    assert outward_fraction(m) == 1.0
    assert np.allclose(m.face_normals[-2:], [np.sqrt(0.5), np.sqrt(0.5), 0])


def test_ply_with_normals(tmp_path):
    text = ("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
            "property float z\nproperty float nx\nproperty float ny\nproperty float nz\n"
            "element face 1\nproperty list uchar int vertex_indices\nend_header\n"
            "0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0.6 0 0.8\n3 0 1 2\n")
    tm = load_mesh_file(write(tmp_path / "tri.ply", text))
    vn = build_mesh(tm, normals="file").vertex_normals
    assert np.allclose(vn, [[0, 0, 1], [0, 0, 1], [0.6, 0, 0.8]], atol=1e-7)


@pytest.mark.parametrize("process, n_vertices", [(True, 8), (False, 36)])
def test_stl(tmp_path, process, n_vertices):
    path = tmp_path / "box.stl"
    make_primitive("box", {"extents": [1, 2, 3]}).export(path)
    tm = load_mesh_file(path, process=process)
    assert (len(tm.vertices), len(tm.faces)) == (n_vertices, 12)
    assert np.allclose(tm.bounds, [[-0.5, -1, -1.5], [0.5, 1, 1.5]])
    assert np.isclose(signed_volume(build_mesh(tm)), 6.0)
    assert FILE_NORMALS not in tm.vertex_attributes  # STL stores face normals only


def test_glb_scene_flattened_with_transforms(tmp_path):
    box = make_primitive("box", {})
    sphere = make_primitive("sphere", {"subdivisions": 1})
    for g in (box, sphere):
        _ = g.vertex_normals  # so trimesh exports normals
    scene = trimesh.Scene()
    scene.add_geometry(box, node_name="box", transform=transform_matrix(translate=[0, 5, 0]))
    scene.add_geometry(sphere, node_name="ball", transform=transform_matrix(
        translate=[3, 0, 0], rotate=[0, 0, 90]))
    # the same box again, mirrored: instancing and winding reversal
    scene.add_geometry(box, node_name="mirror", geom_name="geometry_0",
                       transform=transform_matrix(translate=[-5, 0, 0], scale=[-1, 1, 1]))
    path = tmp_path / "scene.glb"
    path.write_bytes(trimesh.exchange.gltf.export_glb(scene, include_normals=True))

    tm = load_mesh_file(path)
    assert len(tm.faces) == 12 + 80 + 12
    assert np.allclose(tm.bounds, [[-6, -1, -1], [4, 6, 1]])
    m = build_mesh(tm)
    assert np.isclose(signed_volume(m), 8 + 8 + sphere.volume)
    # each part's faces point away from its own centre
    for part in trimesh.Trimesh(m.vertices, m.faces, process=False).split(only_watertight=False):
        pm = build_mesh(part)
        assert outward_fraction(pm) == 1.0
    # file normals were carried through the node transforms
    mf = build_mesh(tm, normals="file")
    on_ball = np.linalg.norm(m.vertices - [3, 0, 0], axis=1) < 1.01
    assert on_ball.sum() == 42
    assert np.allclose(mf.vertex_normals[on_ball], m.vertices[on_ball] - [3, 0, 0], atol=1e-6)


def test_glb_single_mesh_without_normals(tmp_path):
    path = tmp_path / "one.glb"
    trimesh.Scene(make_primitive("torus", {})).export(path)
    tm = load_mesh_file(path, process=False)
    assert (len(tm.vertices), len(tm.faces)) == (1152, 2304)
    assert FILE_NORMALS not in tm.vertex_attributes


def test_gltf_with_external_buffer(tmp_path):
    files = trimesh.Scene(make_primitive("box", {"extents": [1, 2, 3]})).export(file_type="gltf")
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    tm = load_mesh_file(tmp_path / "model.gltf")
    assert (len(tm.vertices), len(tm.faces)) == (8, 12)
    assert np.allclose(tm.extents, [1, 2, 3])
    (tmp_path / "gltf_buffer_0.bin").unlink()
    with pytest.raises(SceneError, match="cannot read"):
        load_mesh_file(tmp_path / "model.gltf")


def test_obj_not_utf8(tmp_path):
    # a Latin-1 comment must not stop the file from loading
    path = tmp_path / "latin.obj"
    path.write_bytes(b"# caf\xe9\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1\n")
    tm = load_mesh_file(path)
    assert np.array_equal(tm.faces, [[0, 1, 2]])
    assert np.allclose(build_mesh(tm, normals="file").vertex_normals, [0, 0, 1])


def test_knot_data_file():
    path = DATA / "knot.obj"
    assert path.stat().st_size < 500_000
    tm = load_mesh_file(path)
    assert 2000 <= len(tm.faces) <= 5000
    assert tm.is_watertight and tm.volume > 0
    assert np.all(np.abs(tm.bounds) < 1.2)
    file_n = build_mesh(tm, normals="file").vertex_normals
    angle_n = build_mesh(tm, normals="angle").vertex_normals
    assert np.allclose(np.linalg.norm(file_n, axis=1), 1.0)
    # analytic tube normals vs normals from the triangles: close, not equal
    cos = np.einsum("ij,ij->i", file_n, angle_n)
    assert cos.min() > np.cos(np.radians(2)) and cos.min() < 1 - 1e-6


@pytest.mark.parametrize(
    "name, content, fragment",
    [
        ("missing.obj", None, "not found"),
        ("model.txt", "v 0 0 0\n", "unsupported mesh file extension '.txt'"),
        ("noext", "v 0 0 0\n", "unsupported mesh file extension"),
        ("empty.obj", "", "empty"),
        ("empty.glb", "", "empty"),
        ("garbage.ply", b"\x00\xffnot a ply at all\x13" * 10, "cannot read"),
        ("garbage.glb", b"\x00\xff\x13garbage" * 10, "cannot read"),
        ("garbage.obj", b"\x00\xff\xfe\x13\x88" * 60, "no triangles"),
        ("garbage.stl", b"\x00\xff\xfe\x13\x88" * 60, "cannot read"),
        ("text.obj", "hello world\n", "no triangles"),
        ("points.obj", "v 0 0 0\nv 1 0 0\n", "no triangles"),
    ],
)
def test_bad_files(tmp_path, name, content, fragment):
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content)
    with pytest.raises(SceneError) as e:
        load_mesh_file(path, where=WHERE)
    msg = str(e.value)
    assert msg.startswith(WHERE + ": ")
    assert str(path) in msg
    assert fragment in msg


def test_directory_and_bad_path_type(tmp_path):
    d = tmp_path / "dir.obj"
    d.mkdir()
    with pytest.raises(SceneError, match="not a regular file"):
        load_mesh_file(d)
    with pytest.raises(SceneError, match="path"):
        load_mesh_file(42)


def test_missing_file_says_where_relative_paths_are_taken_from(tmp_path, monkeypatch):
    scenes = tmp_path / "scenes"
    scenes.mkdir()
    monkeypatch.chdir(tmp_path)
    # a relative folder (a scene loaded as "scenes/x.toml") is named as an absolute one
    with pytest.raises(SceneError) as e:
        load_mesh_file(Path("scenes") / "meshes" / "gone.obj", where=WHERE, relative_to="scenes")
    msg = str(e.value)
    assert msg.startswith(WHERE + ": mesh file not found: ")
    assert f"'{scenes / 'meshes' / 'gone.obj'}'" in msg
    assert msg.endswith(f"relative paths are taken from the scene file's folder {scenes}")
    # an absolute path in the scene was not joined to anything: no such hint
    with pytest.raises(SceneError) as e:
        load_mesh_file(tmp_path / "gone.obj", where=WHERE)
    assert "relative paths" not in str(e.value) and str(tmp_path / "gone.obj") in str(e.value)


def test_scene_with_a_missing_relative_mesh_names_the_scene_folder(tmp_path, monkeypatch):
    from engine.scene import load_scene

    folder = tmp_path / "project"
    folder.mkdir()
    (folder / "s.toml").write_text('[[object]]\nmesh = "meshes/knot.obj"\n')
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "knot.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    monkeypatch.chdir(tmp_path)          # the file exists relative to the cwd, not the scene
    with pytest.raises(SceneError) as e:
        load_scene("project/s.toml")
    msg = str(e.value)
    assert "object[0].mesh" in msg and f"'{folder / 'meshes' / 'knot.obj'}'" in msg
    assert f"relative paths are taken from the scene file's folder {folder}" in msg


@pytest.mark.parametrize("process", [True, False])
@pytest.mark.parametrize("name, text, count, vertices, first", [
    # one face, its third vertex NaN: trimesh's processing dropped it and said "no triangles"
    ("nan.obj", "v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n", 1, 1, 2),
    # two faces, one of them with the NaN vertex: processing silently dropped that face
    ("half.obj", "v 0 0 0\nv 1 0 0\nv 0 nan nan\nv 0 0 1\nf 1 2 3\nf 1 2 4\n", 2, 1, 2),
    ("inf.ply", "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                "property float z\nelement face 2\nproperty list uchar int vertex_indices\n"
                "end_header\n0 0 0\ninf 0 0\n0 1 0\n0 0 -inf\n3 0 1 2\n3 0 2 3\n", 2, 2, 1),
])
def test_non_finite_vertices_are_reported_before_processing(tmp_path, process, name, text,
                                                            count, vertices, first):
    path = write(tmp_path / name, text)
    expected_v = np.array([[float(x) for x in line.split()[-3:]]
                           for line in text.splitlines() if line.startswith("v ")]) \
        if name.endswith(".obj") else None
    if expected_v is not None:   # the counts, independently of the engine
        bad = ~np.isfinite(expected_v)
        assert (int(bad.sum()), int(bad.any(1).sum()), int(np.argmax(bad.any(1)))) == \
            (count, vertices, first)
    with pytest.raises(SceneError) as e:
        load_mesh_file(path, process=process, where=WHERE)
    msg = str(e.value)
    assert msg.startswith(WHERE + ": ") and str(path) in msg
    plural = "s" if count != 1 else ""
    assert f"has {count} non-finite (NaN or Inf) vertex coordinate{plural} in {vertices} of" in msg
    assert f"first at vertex index {first} (0-based" in msg
    assert "no triangles" not in msg


def test_processing_after_the_check_is_trimeshs(tmp_path):
    """Loading unprocessed, checking, then processing gives what trimesh.load(process=True)
    gives (merged vertices, file normals kept)."""
    cube = trimesh.creation.box()
    for ext in ("obj", "stl", "ply"):
        path = tmp_path / f"cube.{ext}"
        cube.export(path)
        ours = load_mesh_file(path, process=True)
        theirs = trimesh.load(path, process=True)
        np.testing.assert_array_equal(ours.vertices, theirs.vertices)
        np.testing.assert_array_equal(ours.faces, theirs.faces)
    ours = load_mesh_file(DATA / "knot.obj", process=True)
    theirs = trimesh.load(DATA / "knot.obj", process=True)
    np.testing.assert_array_equal(ours.vertices, theirs.vertices)
    np.testing.assert_array_equal(ours.vertex_attributes[FILE_NORMALS],
                                  theirs._cache["vertex_normals"])


def test_mesh_repr_is_one_short_line():
    mesh = build_mesh(make_primitive("sphere", {"subdivisions": 4}))
    text = repr(mesh)
    assert text == ("Mesh(2562 vertices, 5120 faces, closed, bounds [-1.0, -1.0, -1.0] to "
                    "[1.0, 1.0, 1.0])")


def test_mesh_bounds_are_the_vertices_extremes():
    """Mesh.bounds: the least and greatest coordinate on each axis, the same object on every
    read (kept), NaN without vertices."""
    from engine.meshes import Mesh

    rng = np.random.default_rng(3)
    v = rng.normal(size=(500, 3)) * [1.0, 5.0, 0.1]
    f = np.array([[0, 1, 2]])
    m = Mesh(v, f, np.zeros_like(v), np.zeros((1, 3)))
    np.testing.assert_array_equal(m.bounds, np.stack([v.min(axis=0), v.max(axis=0)]))
    assert m.bounds is m.bounds
    empty = Mesh(np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros((0, 3)), np.zeros((0, 3)))
    assert np.isnan(empty.bounds).all() and empty.bounds.shape == (2, 3)


def test_face_normals_alone_are_the_bits_of_the_face_geometry():
    # build_mesh's second pass (after the transform) takes the normals without the angles
    from engine.meshes import _face_geometry, _face_normals

    rng = np.random.default_rng(0)
    v = rng.normal(size=(3000, 3)) * 10.0 ** rng.integers(-8, 8, size=(3000, 1))
    f = rng.integers(0, 3000, size=(20000, 3))
    f[:50, 1] = f[:50, 0]  # zero-area faces
    v[10] = 2.0 * v[11] - v[12]  # three collinear corners
    f[50] = [10, 11, 12]
    normals = _face_normals(v, f)
    np.testing.assert_array_equal(normals, _face_geometry(v, f)[0])
    assert (normals[:51] == 0.0).all()
    # the rest unit, or 0 where corners 10^16 apart in scale make a face collinear in float64
    length = np.linalg.norm(normals[51:], axis=1)
    assert (np.abs(length - 1.0) < 1e-15).sum() > 19000
    assert ((np.abs(length - 1.0) < 1e-15) | (length == 0.0)).all()


def test_icospheres_are_trimeshs_bit_for_bit_and_its_version_is_read_once():
    """icosphere_arrays gives trimesh.creation.icosphere's vertices and faces exactly (from
    the table cache or computed), finer spheres included; the cache key's trimesh version is
    the installed distribution's, read once a process."""
    from importlib import metadata

    from engine.meshes import CACHED_SUBDIVISIONS, icosphere_arrays, trimesh_version

    for subdivisions in range(CACHED_SUBDIVISIONS + 2):
        vertices, faces = icosphere_arrays(subdivisions, 0.75)
        tm = trimesh.creation.icosphere(subdivisions=subdivisions, radius=0.75)
        assert vertices.tobytes() == np.asarray(tm.vertices, dtype=np.float64).tobytes()
        np.testing.assert_array_equal(faces, tm.faces)
    assert trimesh_version() == metadata.version("trimesh") == trimesh.__version__
    trimesh_version.cache_clear()
    trimesh_version()
    trimesh_version()
    assert trimesh_version.cache_info().misses == 1
