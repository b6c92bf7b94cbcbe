"""Hidden back faces of closed objects are skipped, and the image does not change.

``engine.meshes.is_closed_solid`` decides which meshes bound a solid;
``engine.rendering.hidden_back_faces`` skips their back faces only where no pixel can show one
(the object lies wholly beyond the near plane, so the camera is outside it and nothing is
cut open). Each render here is compared with the same render drawing every face.
"""

from __future__ import annotations

import numpy as np
import pytest

from engine import load_scene, render, scene_from_dict
from engine.meshes import build_mesh, is_closed_solid, make_primitive
from engine.kernels.raster import Projection, rasterize

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("name, params", [("sphere", {}), ("box", {}), ("cylinder", {}),
                                          ("torus", {}), ("sphere", {"subdivisions": 1})])
def test_primitive_solids_are_closed(name, params):
    mesh = build_mesh(make_primitive(name, params))
    assert mesh.closed
    mirrored = build_mesh(make_primitive(name, params), matrix=np.diag([-1.0, 2.0, 1.0, 1.0]))
    assert mirrored.closed  # a mirror reverses the winding, so the normals stay outward


def test_open_inverted_and_non_manifold_meshes_are_not_closed():
    assert not build_mesh(make_primitive("plane", {})).closed
    box = build_mesh(make_primitive("box", {}))
    v, f = box.vertices, box.faces
    assert is_closed_solid(v, f)
    assert not is_closed_solid(v, f[:, [0, 2, 1]])          # inward normals: negative volume
    assert not is_closed_solid(v, f[1:])                    # a hole
    assert not is_closed_solid(v, np.vstack([f, f[:1]]))    # an edge used twice one way
    assert not is_closed_solid(v, f[:3])


def _two_renders(scene, monkeypatch, **kw):
    import sys

    mod = sys.modules["engine.rendering"]
    culled = render(scene, **kw)
    with monkeypatch.context() as m:
        m.setattr(mod, "hidden_back_faces", lambda *a: None)
        full = render(scene, **kw)
    return culled, full


@pytest.mark.parametrize("scene_file", ["knot.toml", "spheres.toml"])
@pytest.mark.parametrize("shading", ["phong", "gouraud", "flat"])
def test_culling_does_not_change_the_image(scene_file, shading, monkeypatch):
    scene = load_scene(ROOT / "data" / "scenes" / scene_file)
    culled, full = _two_renders(scene, monkeypatch, mode="rgb", shading=shading,
                                width=160, height=120)
    assert np.array_equal(culled.rgb, full.rgb)
    assert np.array_equal(culled.object_id, full.object_id)


def _sphere_scene(eye, near=None, subdivisions=3):
    camera = {"eye": list(eye), "target": [0.0, 0.0, 0.0], "fov": 60.0}
    if near is not None:
        camera["near"] = near
    return scene_from_dict({
        "render": {"width": 64, "height": 48, "background": 0.0},
        "camera": camera,
        "ambient": {"spectrum": "D65", "intensity": 0.1},
        "light": [{"type": "point", "position": [0.3, 0.2, 0.1], "spectrum": "D65",
                   "intensity": 1.0}],
        "material": {"m": {"kd": 0.5}},
        "object": [{"mesh": "sphere", "params": {"subdivisions": subdivisions},
                    "material": "m"}],
    })


def test_back_faces_of_a_sphere_seen_from_outside_are_skipped(monkeypatch):
    import sys

    mod = sys.modules["engine.rendering"]
    seen = {}
    real = mod.hidden_back_faces

    def spy(*args):
        seen["hidden"] = real(*args)
        return seen["hidden"]

    monkeypatch.setattr(mod, "hidden_back_faces", spy)
    render(_sphere_scene((0.0, 0.0, 4.0)), mode="rgb")
    hidden = seen["hidden"]
    assert hidden is not None and 0.3 < hidden.mean() < 0.7  # about half the sphere faces away


@pytest.mark.parametrize("eye, near", [((0.0, 0.0, 0.2), None),   # inside the sphere
                                       ((0.0, 0.0, 1.3), 0.5)])    # near plane cuts it open
def test_no_culling_where_back_faces_can_show(eye, near, monkeypatch):
    scene = _sphere_scene(eye, near)
    import sys

    mod = sys.modules["engine.rendering"]
    from engine.camera import camera_frame

    obj = scene.objects[0]
    cam = camera_frame(scene.camera, 64, 48)
    cam_coords = cam.to_camera(obj.mesh.vertices)
    back = np.ones(obj.mesh.faces.shape[0], dtype=bool)
    assert mod.hidden_back_faces(scene, cam_coords, back, cam.near) is None
    culled, full = _two_renders(scene, monkeypatch, mode="rgb")
    assert np.array_equal(culled.rgb, full.rgb)
    assert (culled.object_id >= 0).mean() > 0.5  # the inside of the sphere fills the view


def test_rasterize_skip():
    cam = np.array([[-1.0, -1.0, 2.0], [1.0, -1.0, 2.0], [0.0, 1.0, 2.0]])
    faces = np.array([[0, 1, 2], [0, 1, 2]])
    kw = {"near": 0.1, "perspective": True, "scale_x": 1.0, "scale_y": 1.0, "width": 16, "height": 16}
    fid, _, _ = rasterize(cam, faces, Projection(**kw))
    assert set(np.unique(fid)) == {-1, 0}        # the tie keeps the lower index
    fid, _, _ = rasterize(cam, faces, Projection(**kw), skip=np.array([True, False]))
    assert set(np.unique(fid)) == {-1, 1}
    with pytest.raises(ValueError, match="skip has 3 entries for 2 faces"):
        rasterize(cam, faces, Projection(**kw), skip=np.zeros(3, bool))


@pytest.mark.parametrize("first_vertex_depth", [2.0, 0.05])  # uncut, and cut by the near plane
def test_depth_ties_keep_the_lower_face_index(first_vertex_depth):
    """Duplicated faces tie at every pixel; the lower face index wins, for faces drawn from
    their vertices and for the pieces of faces cut by the near plane, whichever index the
    duplicate's vertices have."""
    tri = np.array([[-1.0, -1.0, first_vertex_depth], [1.0, -1.0, 2.0], [0.0, 1.0, 2.0]])
    cam = np.vstack([tri, tri])
    kw = {"near": 0.1, "perspective": True, "scale_x": 1.0, "scale_y": 1.0, "width": 32, "height": 32}
    for faces in (np.array([[0, 1, 2], [3, 4, 5]]), np.array([[3, 4, 5], [0, 1, 2]])):
        fid, _, _ = rasterize(cam, faces, Projection(**kw))
        assert set(np.unique(fid)) == {-1, 0}


def test_info_reports_the_skipped_back_faces(monkeypatch):
    import sys

    from engine.tools.info import scene_info
    from engine.rendering import hidden_face_count

    mod = sys.modules["engine.rendering"]
    seen = {}
    real = mod.hidden_back_faces
    monkeypatch.setattr(mod, "hidden_back_faces",
                        lambda *a: seen.setdefault("hidden", real(*a)))
    scene = _sphere_scene((0.0, 0.0, 4.0))
    render(scene, mode="rgb")
    n = int(seen["hidden"].sum())
    monkeypatch.setattr(mod, "hidden_back_faces", real)
    assert hidden_face_count(scene) == n > 0
    assert f"{n} hidden back faces" in scene_info(scene)
    assert hidden_face_count(_sphere_scene((0.0, 0.0, 0.2))) == 0


def test_rasterize_into_reused_buffers_clears_what_is_no_longer_covered():
    """``out=`` reuses a G-buffer: pixels covered before and not now get face −1; covered
    pixels get the barycentrics of fresh arrays, and the rest keep the finite values they had
    (the buffer comes filled with 0.5: ``np.empty``'s garbage may hold NaNs)."""
    kw = {"near": 0.1, "perspective": True, "scale_x": 1.0, "scale_y": 1.0, "width": 40,
          "height": 24}
    big = np.array([[-3.0, -3.0, 2.0], [3.0, -3.0, 2.0], [0.0, 3.0, 2.0]])
    small = np.array([[-0.2, -0.2, 2.0], [0.2, -0.2, 2.0], [0.0, 0.2, 2.0]])
    faces = np.array([[0, 1, 2]])
    out = (np.empty((24, 40), np.int32), np.full((24, 40, 2), 0.5))
    first = rasterize(big, faces, Projection(**kw), out=out)
    assert (first[0] == 0).mean() > 0.5
    never = first[0] < 0
    assert never.any() and np.all(first[1][never] == 0.5)
    fid, bary, _ = rasterize(small, faces, Projection(**kw), out=out)
    fresh_fid, fresh_bary, _ = rasterize(small, faces, Projection(**kw))
    assert fid is out[0] and np.array_equal(fid, fresh_fid)
    covered = fid >= 0
    assert np.array_equal(bary[covered], fresh_bary[covered]) and np.isfinite(bary).all()
    assert np.all(fresh_bary[~covered] == 0.0)
    with pytest.raises(ValueError, match="out: expected"):
        rasterize(small, faces, Projection(**kw), out=(out[0][:, :20], out[1]))


@pytest.mark.parametrize("shading", ["phong", "flat"])
def test_culling_does_not_change_an_orthographic_image(shading, monkeypatch):
    """Orthographic camera: a closed box and torus (and an open plane behind them) render the
    same with the hidden back faces skipped."""
    scene = scene_from_dict({
        "render": {"width": 96, "height": 64, "background": 0.05},
        "camera": {"projection": "orthographic", "eye": [2.0, 3.0, 5.0], "target": [0.0, 0.0, 0.0],
                   "height": 5.0},
        "ambient": {"spectrum": "D65", "intensity": 0.1},
        "light": [{"type": "point", "position": [3.0, 4.0, 2.0], "spectrum": "A",
                   "intensity": 1.0, "attenuation": [1.0, 0.0, 0.05]}],
        "material": {"m": {"kd": 0.6, "ks": 0.4, "shininess": 30.0}},
        "object": [
            {"mesh": "box", "material": "m", "shading": shading, "translate": [-1.0, 0.0, 0.0],
             "rotate": [20.0, 30.0, 0.0]},
            {"mesh": "torus", "material": "m", "shading": shading, "translate": [1.2, 0.0, 0.0]},
            {"mesh": "plane", "params": {"size": 8.0}, "material": "m", "translate": [0.0, -1.5, 0.0]},
        ],
    })
    from engine.rendering import hidden_face_count

    assert hidden_face_count(scene) > 0  # both solids lose their back faces
    culled, full = _two_renders(scene, monkeypatch, mode="rgb")
    assert np.array_equal(culled.rgb, full.rgb) and np.array_equal(culled.object_id, full.object_id)
    assert (culled.object_id == 0).any() and (culled.object_id == 1).any()
