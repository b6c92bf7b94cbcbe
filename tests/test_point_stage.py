"""The flat and Gouraud points (rendering._point_stage): shaded in a space-filling-curve
order and only where a pixel can show them, with the image of shading every point in mesh
order."""

from __future__ import annotations

import numpy as np
import pytest

import engine.rendering as rendering
from engine import render, scene_from_dict
from engine.rendering import spatial_order


def _scene(shading: str, kt: float = 0.0):
    ball = {"kd": "colorchecker:orange", "ks": 0.4, "shininess": 30.0}
    if kt:
        ball["kt"] = kt
    return scene_from_dict({
        "render": {"width": 96, "height": 64, "background": 0.05},
        "camera": {"eye": [0.0, 1.0, 4.0], "target": [0.0, 0.0, 0.0], "fov": 45.0},
        "ambient": {"spectrum": "D65", "intensity": 0.05},
        "light": [{"type": "point", "position": [2.0, 3.0, 2.0], "spectrum": "D65",
                   "intensity": 1.0, "shadows": True},
                  {"type": "point", "position": [-2.0, 1.0, -3.0], "spectrum": "A",
                   "intensity": 0.7, "shadows": True}],
        "material": {"ball": ball, "floor": {"kd": "colorchecker:neutral 8 (.23 D)"}},
        "object": [{"mesh": "sphere", "params": {"subdivisions": 3}, "material": "ball",
                    "shading": shading},
                   {"mesh": "box", "scale": [0.4, 0.4, 0.4], "translate": [0.9, 0.2, 0.9],
                    "material": "ball", "shading": shading},
                   {"mesh": "plane", "params": {"size": 6.0}, "translate": [0.0, -1.0, 0.0],
                    "material": "floor", "shading": shading}],
    })


def test_spatial_order_is_the_morton_order_of_the_points():
    """A permutation that sorts the points by their Morton key (computed here bit by bit);
    consecutive points are far closer than in the given (random) order."""
    rng = np.random.default_rng(5)
    p = rng.random((5000, 3)) * [4.0, 1.0, 2.0] - 1.0
    order = spatial_order(p)
    assert np.array_equal(np.sort(order), np.arange(p.shape[0]))
    lo, span = p.min(axis=0), p.max(axis=0) - p.min(axis=0)
    q = np.clip((p - lo) * (1023.0 / span), 0, 1023).astype(np.uint64)
    key = np.zeros(p.shape[0], dtype=np.uint64)
    for bit in range(10):
        for axis in range(3):
            key |= ((q[:, axis] >> np.uint64(bit)) & np.uint64(1)) << np.uint64(3 * bit + axis)
    assert np.all(np.diff(key[order].astype(np.int64)) >= 0)
    step = np.linalg.norm(np.diff(p[order], axis=0), axis=1).mean()
    assert step < 0.2 * np.linalg.norm(np.diff(p, axis=0), axis=1).mean()
    assert spatial_order(np.zeros((0, 3))).shape == (0,)
    assert np.array_equal(np.sort(spatial_order(np.ones((4, 3)))), np.arange(4))  # no extent


@pytest.mark.parametrize("shading", ["gouraud", "flat"])
@pytest.mark.parametrize("kt", [0.0, 0.5])
def test_points_shaded_in_order_and_where_seen_give_the_full_image(monkeypatch, shading, kt):
    """Every point shaded, in mesh order, on both sides (spatial_order the identity,
    unseen_faces None) gives bitwise the image of the default: a closed sphere and box whose
    back faces no pixel shows (opaque) or which show them through their front faces
    (kt = 0.5, seen as transmitting layers), on a plane seen from above, in RGB and
    spectral mode."""
    scene = _scene(shading, kt)
    fast = [render(scene, mode=m) for m in ("rgb", "spectral")]
    monkeypatch.setattr(rendering, "spatial_order", lambda p: np.arange(p.shape[0]))
    monkeypatch.setattr(rendering, "unseen_faces", lambda *args: None)
    full = [render(scene, mode=m) for m in ("rgb", "spectral")]
    for a, b in zip(fast, full):
        assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.xyz, b.xyz)
    assert np.ptp(fast[0].rgb[fast[0].mask]) > 0.1


def test_unseen_faces_are_the_opaque_hidden_back_faces():
    """The faces no pixel can show (the visibility stage's, unseen_faces): the back faces of
    the closed sphere and box (the camera outside both), not the plane's (open), and none
    of a transmitting object's."""
    for kt, expect_any in ((0.0, True), (0.5, False)):
        scene = _scene("gouraud", kt)
        settings = rendering.effective_settings(scene)
        sampling = rendering.render_sampling(settings, scene)
        tables, names = rendering._tables_stage(scene, sampling, False,
                                                rendering.light_entries(scene), None)
        geometry, camera, _ = rendering._vertex_stage(scene, settings, names)
        _, _, unseen = rendering._visibility_stage(scene, geometry, camera, settings, names, tables)
        objects = geometry.face_object
        if not expect_any:
            assert unseen is None or not unseen[objects < 2].any()
            continue
        closed = objects < 2
        assert np.array_equal(unseen[closed], geometry.face_back[closed])
        assert not unseen[~closed].any() and unseen.any()
