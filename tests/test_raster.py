"""``engine.kernels.raster.rasterize``: coverage, perspective-correct barycentrics, near clipping,
watertight shared edges and the depth test, checked against per-pixel analytic geometry.

Camera space (the rasterizer's input) is ``(x_c, y_c, depth)`` with depth > 0 in front of
the camera; raster x = (x_ndc + 1)/2·W, raster y = (1 − y_ndc)/2·H, with
x_ndc = scale_x·x_c/depth (perspective) or scale_x·x_c (orthographic). Pixel (i, j) is
sampled at raster (j + 0.5, i + 0.5).
"""

from __future__ import annotations

import numpy as np
import pytest

from engine.kernels.raster import Projection, rasterize


def ndc_centres(width, height):
    """x_ndc, y_ndc of every pixel centre, (H, W) each."""
    xn = 2.0 * (np.arange(width) + 0.5) / width - 1.0
    yn = 1.0 - 2.0 * (np.arange(height) + 0.5) / height
    return np.meshgrid(xn, yn, indexing="xy")


def project(points, sx, sy, width, height, perspective=True):
    p = np.asarray(points, float)
    if perspective:
        xn, yn = sx * p[..., 0] / p[..., 2], sy * p[..., 1] / p[..., 2]
    else:
        xn, yn = sx * p[..., 0], sy * p[..., 1]
    return np.stack([(xn + 1.0) * 0.5 * width, (1.0 - yn) * 0.5 * height], axis=-1)


def reconstruct(cam, faces, face_id, bary):
    """Camera-space point b0·v0 + b1·v1 + b2·v2 of every covered pixel: (K, 3) and the
    pixel indices (K,), (K,)."""
    ii, jj = np.nonzero(face_id >= 0)
    f = face_id[ii, jj]
    b1, b2 = bary[ii, jj, 0], bary[ii, jj, 1]
    b0 = 1.0 - b1 - b2
    v = cam[faces[f]]                          # (K, 3, 3)
    P = b0[:, None] * v[:, 0] + b1[:, None] * v[:, 1] + b2[:, None] * v[:, 2]
    return P, ii, jj, np.stack([b0, b1, b2], axis=-1)


# ============================================================ 7. perspective-correct barycentrics

TILTED_QUAD = np.array([[-1.5, -1.0, 2.0], [1.5, -1.0, 2.0], [1.5, 1.0, 7.0], [-1.5, 1.0, 7.0]])
QUAD_FACES = np.array([[0, 1, 2], [0, 2, 3]])


def test_perspective_barycentrics_reconstruct_the_point_on_the_pixel_ray():
    W = H = 64
    sx = sy = 1.2
    face_id, bary, zkey = rasterize(TILTED_QUAD, QUAD_FACES, Projection(near=0.1, perspective=True, scale_x=sx, scale_y=sy, width=W, height=H))
    P, ii, jj, b = reconstruct(TILTED_QUAD, QUAD_FACES, face_id, bary)
    assert ii.size > 500
    # the point projects back to the pixel centre
    r = project(P, sx, sy, W, H)
    np.testing.assert_allclose(r[:, 0], jj + 0.5, atol=1e-9)
    np.testing.assert_allclose(r[:, 1], ii + 0.5, atol=1e-9)
    # ... lies on the quad's plane and inside its face
    n = np.cross(TILTED_QUAD[1] - TILTED_QUAD[0], TILTED_QUAD[2] - TILTED_QUAD[0])
    assert abs(n @ (TILTED_QUAD[3] - TILTED_QUAD[0])) < 1e-12   # the quad is planar
    np.testing.assert_allclose((P - TILTED_QUAD[0]) @ n, 0.0, atol=1e-9)
    assert b.min() > -1e-9 and b.max() < 1 + 1e-9
    # depth key = 1/depth of that point
    np.testing.assert_allclose(zkey[ii, jj], 1.0 / P[:, 2], rtol=1e-9)
    assert np.all(np.isinf(zkey[face_id < 0]))


def test_affine_barycentrics_would_miss_the_pixel_ray():
    """Screen-space (affine) barycentrics put the reconstructed point measurably off the
    pixel ray on this tilted quad, so the test above can fail."""
    W = H = 64
    sx = sy = 1.2
    face_id, bary, _ = rasterize(TILTED_QUAD, QUAD_FACES, Projection(near=0.1, perspective=True, scale_x=sx, scale_y=sy, width=W, height=H))
    ii, jj = np.nonzero(face_id >= 0)
    f = face_id[ii, jj]
    tri = project(TILTED_QUAD, sx, sy, W, H)[QUAD_FACES[f]]   # (K, 3, 2) raster vertices
    p = np.stack([jj + 0.5, ii + 0.5], axis=-1)

    def cross(a, b):
        return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]

    area = cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    l1 = cross(p - tri[:, 0], tri[:, 2] - tri[:, 0]) / area
    l2 = cross(tri[:, 1] - tri[:, 0], p - tri[:, 0]) / area
    l0 = 1.0 - l1 - l2
    v = TILTED_QUAD[QUAD_FACES[f]]
    P_affine = l0[:, None] * v[:, 0] + l1[:, None] * v[:, 1] + l2[:, None] * v[:, 2]
    r = project(P_affine, sx, sy, W, H)
    off = np.hypot(r[:, 0] - (jj + 0.5), r[:, 1] - (ii + 0.5))
    assert off.max() > 2.0                     # pixels, not rounding
    gap = np.abs(np.stack([l1, l2], -1) - bary[ii, jj])
    assert gap.max() > 0.05


def test_orthographic_barycentrics_are_affine():
    W, H = 48, 40
    sx, sy = 0.5, 0.6
    face_id, bary, zkey = rasterize(TILTED_QUAD, QUAD_FACES, Projection(near=0.1, perspective=False, scale_x=sx, scale_y=sy, width=W, height=H))
    P, ii, jj, _ = reconstruct(TILTED_QUAD, QUAD_FACES, face_id, bary)
    assert ii.size > 300
    r = project(P, sx, sy, W, H, perspective=False)
    np.testing.assert_allclose(r[:, 0], jj + 0.5, atol=1e-9)
    np.testing.assert_allclose(r[:, 1], ii + 0.5, atol=1e-9)
    np.testing.assert_allclose(zkey[ii, jj], -P[:, 2], rtol=1e-12)


# ============================================================ 8. near-plane clipping

GROUND_Y = -1.0
NEAR = 2.0


def ground_coverage(tri_xz, near, sx, sy, width, height):
    """Analytic coverage of a triangle in the plane y_c = GROUND_Y: per pixel, the view ray
    (x_ndc/sx, y_ndc/sy, 1)·t meets the plane at depth t = GROUND_Y/(y_ndc/sy) (y_ndc < 0);
    the pixel is covered when that point is inside the triangle and t ≥ near.
    Returns (covered, depth, x, margin, inside) with margin the smallest distance to a
    boundary and inside the pixels whose ray meets the triangle's plane region at any t > 0."""
    xn, yn = ndc_centres(width, height)
    dy = yn / sy
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(dy < 0, GROUND_Y / dy, np.inf)
    x = t * xn / sx
    a, b, c = (np.asarray(v, float) for v in tri_xz)
    orient = np.sign((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
    inside = np.ones_like(t, dtype=bool)
    margin = np.abs(t - near)
    for p, q in ((a, b), (b, c), (c, a)):
        e = q - p
        with np.errstate(invalid="ignore"):
            s = orient * (e[0] * (t - p[1]) - e[1] * (x - p[0])) / np.hypot(*e)
        inside &= s > 0
        margin = np.minimum(margin, np.abs(np.where(np.isfinite(s), s, np.inf)))
    inside &= np.isfinite(t)
    covered = inside & (t >= near)
    return covered, t, x, margin, inside


@pytest.mark.parametrize("tri_xz", [
    [(-30.0, -10.0), (30.0, -10.0), (0.0, 40.0)],     # two vertices behind the camera
    [(-30.0, 40.0), (30.0, 40.0), (0.0, -10.0)],      # one vertex behind: clipped to a quad
    [(-3.3, -6.1), (25.7, 30.2), (-20.4, 12.9)],      # oblique
])
def test_triangle_crossing_the_near_plane(tri_xz):
    W, H = 64, 48
    sx, sy = 0.75, 1.0
    cam = np.array([[x, GROUND_Y, z] for x, z in tri_xz])
    faces = np.array([[0, 1, 2]])
    face_id, bary, zkey = rasterize(cam, faces, Projection(near=NEAR, perspective=True, scale_x=sx, scale_y=sy, width=W, height=H))
    covered, t, x, margin, inside = ground_coverage(tri_xz, NEAR, sx, sy, W, H)
    assert margin.min() > 1e-6           # no pixel centre on a boundary: the count is exact
    np.testing.assert_array_equal(face_id >= 0, covered)
    assert covered.sum() > 200
    # some of the triangle is in front of the camera but nearer than the near plane: clipped
    assert np.count_nonzero(inside & (t < NEAR)) > 20
    assert np.all(np.isfinite(bary)) and np.all(np.isfinite(zkey[covered]))
    assert np.all(zkey[covered] > 0)
    np.testing.assert_allclose(zkey[covered], 1.0 / t[covered], rtol=1e-9)
    # the barycentrics in the *original* face (vertices behind the camera included) give the
    # point the pixel ray hits
    P, ii, jj, _ = reconstruct(cam, faces, face_id, bary)
    np.testing.assert_allclose(P[:, 2], t[ii, jj], rtol=1e-9)
    np.testing.assert_allclose(P[:, 0], x[ii, jj], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(P[:, 1], GROUND_Y, atol=1e-9)


@pytest.mark.parametrize("depths", [(1.0, 1.5, 1.99), (-1.0, -3.0, -0.5), (-2.0, 0.5, 1.9)])
def test_triangle_wholly_behind_the_near_plane_covers_nothing(depths):
    cam = np.array([[-5.0, -5.0, depths[0]], [5.0, -5.0, depths[1]], [0.0, 5.0, depths[2]]])
    face_id, bary, zkey = rasterize(cam, np.array([[0, 1, 2]]), Projection(near=NEAR, perspective=True, scale_x=1.0, scale_y=1.0, width=32, height=32))
    assert np.all(face_id == -1)
    assert np.all(np.isneginf(zkey))


def test_vertex_exactly_on_the_near_plane_and_huge_coordinates_stay_finite():
    cam = np.array([[0.0, 0.0, NEAR], [1e12, -1e12, 1e6], [-1e12, -1e12, -1e6]])
    face_id, bary, zkey = rasterize(cam, np.array([[0, 1, 2]]), Projection(near=NEAR, perspective=True, scale_x=1.0, scale_y=1.0, width=32, height=32))
    assert np.all(np.isfinite(bary))
    assert np.all(zkey[face_id >= 0] > 0)


# ============================================================ 9. watertight shared edges

def ortho_cam_from_raster(raster_xy, width, height, depth=5.0):
    """Camera-space points (orthographic, scale 1) that land on the given raster points."""
    r = np.asarray(raster_xy, float)
    x = 2.0 * r[:, 0] / width - 1.0
    y = 1.0 - 2.0 * r[:, 1] / height
    return np.column_stack([x, y, np.full(len(r), depth)])


def coverage_per_face(cam, faces, width, height, perspective=False, s=1.0):
    """Per-pixel number of faces covering it, rasterizing each face on its own."""
    count = np.zeros((height, width), dtype=int)
    per_face = []
    for f in faces:
        fid, _, _ = rasterize(cam, f[None, :], Projection(near=0.1, perspective=perspective, scale_x=s, scale_y=s, width=width, height=height))
        per_face.append(int((fid >= 0).sum()))
        count += fid >= 0
    return count, per_face


@pytest.mark.parametrize("faces", [[[0, 1, 2], [0, 2, 3]], [[0, 1, 3], [1, 2, 3]]],
                         ids=["diagonal-down", "diagonal-up"])
def test_two_triangles_sharing_an_edge_through_pixel_centres(faces):
    W = H = 16
    # corners on pixel centres; both diagonals pass through pixel centres (slope ±1)
    corners = [(2.5, 1.5), (12.5, 1.5), (12.5, 11.5), (2.5, 11.5)]
    cam = ortho_cam_from_raster(corners, W, H)
    faces = np.array(faces)
    count, per_face = coverage_per_face(cam, faces, W, H)
    assert count.max() == 1                             # nothing drawn twice
    # top-left rule: the left and top edges belong to the quad, the right and bottom not:
    # centres x = 2.5 .. 11.5 and y = 1.5 .. 10.5, 10 × 10 pixels
    expected = np.zeros((H, W), dtype=bool)
    expected[1:11, 2:12] = True
    np.testing.assert_array_equal(count == 1, expected)
    assert sum(per_face) == 100
    # drawn together: each pixel gets the face that covers it alone
    fid, _, _ = rasterize(cam, faces, Projection(near=0.1, perspective=False, scale_x=1.0, scale_y=1.0, width=W, height=H))
    assert (fid >= 0).sum() == 100
    assert [(fid == k).sum() for k in range(2)] == per_face
    # the diagonal's 10 pixel centres are shared; each went to exactly one face
    assert min(per_face) >= 40


def _grid_mesh(n, spacing, origin, width, height, jitter=0.0, seed=0, depth=None):
    rng = np.random.default_rng(seed)
    pts = []
    for k in range(n + 1):
        for i in range(n + 1):
            x, y = origin[0] + i * spacing, origin[1] + k * spacing
            if 0 < i < n and 0 < k < n and jitter:
                x += rng.uniform(-jitter, jitter)
                y += rng.uniform(-jitter, jitter)
            pts.append((x, y))
    faces = []
    for k in range(n):
        for i in range(n):
            a = k * (n + 1) + i
            b, d = a + 1, a + n + 1
            c = d + 1
            faces += [[a, b, c], [a, c, d]] if rng.random() < 0.5 else [[a, b, d], [b, c, d]]
    cam = ortho_cam_from_raster(pts, width, height)
    if depth is not None:
        cam[:, 2] = depth(cam)
    return cam, np.array(faces)


@pytest.mark.parametrize("jitter", [0.0, 1.3])
def test_triangulated_square_is_covered_exactly_once(jitter):
    """A 5 × 5 grid of quads (vertices every 3 pixels on pixel centres, interior vertices
    optionally jittered off them) with random diagonals: every pixel of the square once.
    W = H = 32 so that the raster → camera → raster round trip of the vertices is exact."""
    W = H = 32
    cam, faces = _grid_mesh(5, 3.0, (3.5, 2.5), W, H, jitter=jitter, seed=7)
    count, per_face = coverage_per_face(cam, faces, W, H)
    expected = np.zeros((H, W), dtype=int)
    expected[2:17, 3:18] = 1                            # x = 3.5 .. 17.5, y = 2.5 .. 16.5
    np.testing.assert_array_equal(count, expected)
    assert sum(per_face) == 15 * 15


def test_perspective_mesh_is_watertight():
    """The same kind of mesh with varying depth, in perspective: no pixel drawn twice, and
    every pixel strictly inside the projected outline drawn once."""
    W = H = 32
    cam, faces = _grid_mesh(6, 4.0, (4.5, 4.5), W, H, jitter=1.1, seed=3)
    depth = 3.0 + 0.8 * cam[:, 0] - 0.5 * cam[:, 1] + 0.2 * np.sin(7 * cam[:, 0])
    cam = np.column_stack([cam[:, 0] * depth, cam[:, 1] * depth, depth])  # same raster points
    count, _ = coverage_per_face(cam, faces, W, H, perspective=True, s=1.0)
    assert count.max() == 1
    np.testing.assert_allclose(project(cam[[0, 6, 48, 42]], 1.0, 1.0, W, H),
                               [[4.5, 4.5], [28.5, 4.5], [28.5, 28.5], [4.5, 28.5]], atol=1e-12)
    expected_inside = np.zeros((H, W), dtype=bool)
    expected_inside[5:28, 5:28] = True      # centres strictly between 4.5 and 28.5
    np.testing.assert_array_equal(count[expected_inside], 1)
    assert count.sum() >= expected_inside.sum()


# ============================================================ depth test

def test_nearest_face_wins_and_ties_keep_the_first():
    W = H = 16
    square = [(0.0, 0.0), (16.0, 0.0), (16.0, 16.0), (0.0, 16.0)]
    far = ortho_cam_from_raster(square, W, H, depth=5.0)
    near = ortho_cam_from_raster(square, W, H, depth=3.0)
    cam = np.vstack([far, near])
    faces = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    for perspective in (False, True):
        c = cam.copy()
        if perspective:   # keep the same raster positions in perspective
            c[:, 0] *= c[:, 2]
            c[:, 1] *= c[:, 2]
        fid, _, zkey = rasterize(c, faces, Projection(near=0.1, perspective=perspective, scale_x=1.0, scale_y=1.0, width=W, height=H))
        assert np.all(fid >= 2)
        expected = 1 / 3.0 if perspective else -3.0
        np.testing.assert_allclose(zkey, expected, rtol=1e-12)
    # exact ties: the lower face index is kept
    cam2 = np.vstack([far, far])
    fid, _, _ = rasterize(cam2, faces, Projection(near=0.1, perspective=False, scale_x=1.0, scale_y=1.0, width=W, height=H))
    assert np.all(fid <= 1)


def test_degenerate_and_empty_input():
    fid, bary, z = rasterize(np.zeros((0, 3)), np.zeros((0, 3), np.int64), Projection(near=0.1, perspective=True, scale_x=1.0, scale_y=1.0, width=8, height=4))
    assert fid.shape == (4, 8) and np.all(fid == -1) and bary.shape == (4, 8, 2)
    # a zero-area triangle covers nothing
    cam = np.array([[0.0, 0.0, 2.0], [0.5, 0.5, 2.0], [1.0, 1.0, 2.0]])
    fid, _, _ = rasterize(cam, np.array([[0, 1, 2]]), Projection(near=0.1, perspective=True, scale_x=1.0, scale_y=1.0, width=8, height=8))
    assert np.all(fid == -1)


def test_camera_coordinates_are_to_camera_bit_for_bit():
    """The kernel behind every render's camera-space vertices gives
    ``CameraFrame.to_camera``'s values exactly, for perspective and orthographic cameras in
    general positions, and the known frame of a camera on the +z axis looking at the origin."""
    from engine.camera import camera_frame
    from engine.kernels.raster import camera_coordinates
    from engine.scene import Camera

    rng = np.random.default_rng(11)
    points = rng.normal(scale=20.0, size=(5000, 3))
    for projection in ("perspective", "orthographic"):
        for _ in range(5):
            eye = rng.normal(scale=10.0, size=3)
            camera = Camera(eye=tuple(eye), target=tuple(eye + rng.normal(size=3)), up=(0.0, 1.0, 0.0),
                            fov=50.0, projection=projection, height=4.0, near=0.1)
            frame = camera_frame(camera, 64, 48)
            got = camera_coordinates(points, frame.eye, frame.right, frame.up, frame.forward)
            assert np.array_equal(got, frame.to_camera(points))
    frame = camera_frame(Camera(eye=(0.0, 0.0, 5.0), target=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0),
                                fov=50.0, projection="perspective", height=2.0, near=0.1), 64, 48)
    got = camera_coordinates(np.array([[1.0, 2.0, 3.0]]), frame.eye, frame.right, frame.up,
                             frame.forward)
    assert np.array_equal(got, [[1.0, 2.0, 2.0]])   # x right, y up, depth 5 − 3


def test_small_meshes_numpy_maps_are_the_kernels_bit_for_bit():
    """Below kernels.NUMPY_BELOW vertices or faces the projection, the near-plane classes and
    the back faces are numpy expressions: the kernels' values exactly, for perspective and
    orthographic projections, with vertices behind the near plane, on the eye's plane
    (depth 0: 1/0) and behind the eye, and with and without faces to skip."""
    from engine.kernels.raster import (classify_faces, classify_faces_numpy, project_vertices,
                                       project_vertices_numpy)
    from engine.kernels.lighting import View
    from engine.kernels.shading import back_facing, back_facing_numpy

    rng = np.random.default_rng(5)
    cam = rng.normal(scale=3.0, size=(3000, 3))
    cam[:10, 2] = 0.0
    cam[10:20, 2] = 0.1  # on the near plane: in front
    faces = rng.integers(0, cam.shape[0], size=(5000, 3))
    normals = rng.normal(size=(faces.shape[0], 3))
    skip = rng.random(faces.shape[0]) < 0.3
    for perspective in (True, False):
        projection = Projection(0.1, perspective, 1.7, 2.1, 640, 480)
        with np.errstate(divide="ignore", invalid="ignore"):
            expected = project_vertices(cam, projection)
        got = project_vertices_numpy(cam, projection)
        for a, b in zip(got, expected):
            assert a.dtype == b.dtype and np.array_equal(a, b, equal_nan=True)
        view = View(rng.normal(size=3), rng.normal(size=3), perspective)
        assert np.array_equal(back_facing_numpy(cam, faces, normals, view),
                              back_facing(cam, faces, normals, view))
    for s in (np.zeros(0, dtype=bool), skip):
        kind = classify_faces_numpy(cam, faces, 0.1, s)
        assert kind.dtype == np.int8 and np.array_equal(kind, classify_faces(cam, faces, 0.1, s))
    # the classes themselves: all in front, one behind, all behind
    kind = classify_faces_numpy(np.array([[0, 0, 1.0], [0, 0, 0.1], [0, 0, 0.0]]),
                                np.array([[0, 1, 0], [0, 1, 2], [2, 2, 2]]), 0.1, np.zeros(0, bool))
    assert kind.tolist() == [1, 2, 0]  # _DIRECT, _CLIPPED, _CULLED


def test_a_small_scene_renders_the_same_through_the_kernels(monkeypatch):
    """The demo (small meshes: the numpy maps) renders bit for bit as with every map run by
    its kernel (NUMPY_BELOW 0), in RGB and spectral mode."""
    from conftest import SCENES
    from engine import load_scene, render
    from engine import rendering
    from engine.kernels import raster

    scene = load_scene(SCENES / "spheres.toml")
    for mode in ("rgb", "spectral"):
        small = render(scene, mode=mode, width=96, height=72)
        with monkeypatch.context() as patch:
            patch.setattr(raster, "NUMPY_BELOW", 0)
            patch.setattr(rendering, "NUMPY_BELOW", 0)
            kernels = render(scene, mode=mode, width=96, height=72)
        assert np.array_equal(small.xyz, kernels.xyz) and np.array_equal(small.rgb, kernels.rgb)
        assert np.array_equal(small.object_id, kernels.object_id)


def test_few_triangles_numpy_binning_is_the_kernels():
    """Below kernels.NUMPY_BELOW triangles the tile lists are built in numpy: the kernels'
    offsets and items exactly, for triangles inside, across and outside the image, huge and
    NaN coordinates, culled faces and clipped pieces (used and unused slots), at two tile
    sizes and an image whose size is not a multiple of the tile."""
    from engine.kernels.raster import (_CLIPPED, _CULLED, _DIRECT, Triangles,
                                       bin_triangles_numpy, bin_triangles_threads)

    rng = np.random.default_rng(3)
    vxy = rng.uniform(-80.0, 400.0, size=(600, 2))
    vxy[:5] = np.nan
    vxy[5:10] = [1e300, -1e300]
    vxy[10:15] = np.inf
    faces = rng.integers(0, vxy.shape[0], size=(1500, 3))
    kind = rng.choice(np.array([_DIRECT, _CULLED, _CLIPPED], dtype=np.int8), size=1500,
                      p=[0.8, 0.1, 0.1])
    n_slots = 2 * int((kind == _CLIPPED).sum())
    cxy = rng.uniform(-50.0, 350.0, size=(n_slots, 3, 2))
    cface = np.where(rng.random(n_slots) < 0.7, np.repeat(np.flatnonzero(kind == _CLIPPED), 2), -1)
    tris = Triangles(vxy, np.ones(vxy.shape[0]), faces, kind, cxy, np.ones((n_slots, 3)),
                     np.zeros((n_slots, 3, 3)), cface.astype(np.int64))
    for width, height, tile in ((300, 200, 32), (317, 203, 16)):
        offsets, items = bin_triangles_threads(tris, width, height, tile)
        got_offsets, got_items = bin_triangles_numpy(tris, width, height, tile)
        assert got_offsets.dtype == offsets.dtype and got_items.dtype == items.dtype
        assert np.array_equal(got_offsets, offsets) and np.array_equal(got_items, items)
        assert items.size > 1000  # the case is not empty
    # one triangle over the pixel centres of tiles (0, 0) and (1, 0) only
    one = Triangles(np.array([[1.0, 1.0], [40.0, 1.0], [1.0, 20.0]]), np.ones(3),
                    np.array([[0, 1, 2]]), np.array([_DIRECT], dtype=np.int8),
                    np.zeros((0, 3, 2)), np.zeros((0, 3)), np.zeros((0, 3, 3)),
                    np.zeros(0, dtype=np.int64))
    offsets, items = bin_triangles_numpy(one, 64, 64, 32)
    assert offsets.tolist() == [0, 1, 2, 2, 2] and items.tolist() == [0, 0]


def test_the_g_buffer_is_the_nearest_face_whatever_the_tiles_and_threads():
    """Overlapping triangles in depth over an image whose size is no multiple of any tile:
    every pixel centre gets the nearest face covering it, found here by brute force (edge
    functions and depth of every face at every centre, in numpy), and the G-buffer is bit for
    bit the same for tiles of 16, 64 (the default) and 128 pixels and for one and two
    threads (a tile's depth test keeps the nearer face, or the lower index when as near,
    whatever the order tiles and triangles are drawn in)."""
    import numba

    from engine.kernels.raster import TILE

    W, H = 317, 203
    rng = np.random.default_rng(11)
    n = 60
    centre = rng.uniform([-20.0, -20.0], [W + 20.0, H + 20.0], size=(n, 1, 2))
    raster_xy = centre + rng.uniform(-70.0, 70.0, size=(n, 3, 2))
    depth = rng.uniform(2.0, 9.0, size=(n, 3))
    x_ndc = 2.0 * raster_xy[..., 0] / W - 1.0
    y_ndc = 1.0 - 2.0 * raster_xy[..., 1] / H
    cam = np.stack([x_ndc * depth, y_ndc * depth, depth], axis=-1).reshape(-1, 3)
    faces = np.arange(3 * n).reshape(n, 3)
    projection = Projection(near=0.1, perspective=True, scale_x=1.0, scale_y=1.0, width=W,
                            height=H)

    def g_buffer(tile, threads):
        before = numba.get_num_threads()
        numba.set_num_threads(threads)
        try:
            fid, bary, key = rasterize(cam, faces, projection, tile=tile)
        finally:
            numba.set_num_threads(before)
        return fid, bary, key

    fid, bary, key = g_buffer(TILE, 1)
    # brute force: the centres inside each face (either winding) and its 1/depth there
    px, py = np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5)
    a, b, c = (raster_xy[:, k, None, None, :] for k in range(3))
    def edge(p, q):
        return (q[..., 0] - p[..., 0]) * (py - p[..., 1]) - (q[..., 1] - p[..., 1]) * (px - p[..., 0])
    e0, e1, e2 = edge(b, c), edge(c, a), edge(a, b)
    area = e0 + e1 + e2
    inside = ((e0 > 0) & (e1 > 0) & (e2 > 0)) | ((e0 < 0) & (e1 < 0) & (e2 < 0))
    inv_depth = (e0 / depth[:, 0, None, None] + e1 / depth[:, 1, None, None]
                 + e2 / depth[:, 2, None, None]) / area
    inv_depth = np.where(inside, inv_depth, -np.inf)
    nearest = np.where(np.isfinite(inv_depth.max(axis=0)), inv_depth.argmax(axis=0), -1)
    # leave out centres within 1e-9 of an edge or of an equal depth: the rules decide there
    margin = np.abs(np.stack([e0, e1, e2])).min(axis=0) / np.abs(area)
    near_edge = (margin < 1e-9).any(axis=0)
    top2 = np.sort(inv_depth, axis=0)[-2:]
    with np.errstate(invalid="ignore"):  # −inf − (−inf) where fewer than two faces cover
        close = np.isfinite(top2[0]) & (top2[1] - top2[0] < 1e-9)
    clear = ~near_edge & ~close
    assert clear.mean() > 0.99 and (nearest[clear] >= 0).mean() > 0.4  # a real case
    assert np.array_equal(fid[clear], nearest[clear])
    np.testing.assert_allclose(key[clear & (nearest >= 0)],
                               inv_depth.max(axis=0)[clear & (nearest >= 0)], rtol=1e-12)
    most = min(2, numba.config.NUMBA_NUM_THREADS)  # two where the machine allows
    for tile, threads in ((16, 1), (64, most), (128, most), (16, most)):
        other = g_buffer(tile, threads)
        assert all(np.array_equal(x, y) for x, y in zip((fid, bary, key), other)), (tile, threads)


def test_interleaved_bands_are_a_permutation_of_whole_bands():
    """The order tiles are drawn and rows shaded in: every item once, in bands of consecutive
    items (the last band shorter), the bands in interleaved_order."""
    from engine.kernels.raster import interleaved_bands, interleaved_order

    order = interleaved_bands(20, 5)  # a row of 5 tiles a band: 4 rows of tiles
    assert np.array_equal(order.reshape(4, 5), interleaved_order(4)[:, None] * 5 + np.arange(5))
    for n, band in ((1080, 32), (1081, 32), (7, 16), (1, 1), (0, 4)):
        order = interleaved_bands(n, band)
        assert order.dtype == np.int64 and sorted(order.tolist()) == list(range(n))
        starts = [i for i in range(n) if i == 0 or order[i] != order[i - 1] + 1]
        assert all(order[s] % band == 0 for s in starts)  # runs start at band boundaries
        expected = [b * band for b in interleaved_order((n + band - 1) // band)]
        assert [int(order[s]) for s in starts] == expected
