"""What ``render`` keeps between calls (the concatenated geometry, the G-buffer) never leaks
into another render: each result equals that of a render in a fresh state."""

from __future__ import annotations

import sys

import numpy as np

from engine import render, scene_from_dict


def _scene(mesh: str, material: str = "a", shading: str = "phong", width: int = 48):
    return scene_from_dict({
        "render": {"width": width, "height": 32, "background": 0.0},
        "camera": {"eye": [0.0, 0.5, 4.0], "target": [0.0, 0.0, 0.0], "fov": 45.0},
        "ambient": {"spectrum": "D65", "intensity": 0.05},
        "light": [{"type": "point", "position": [2.0, 3.0, 3.0], "spectrum": "D65",
                   "intensity": 1.0}],
        "material": {"a": {"kd": "colorchecker:red"}, "b": {"kd": "colorchecker:blue", "ks": 0.5}},
        "object": [{"mesh": mesh, "material": material, "shading": shading}],
    })


def _fresh(scene, **kw):
    mod = sys.modules["engine.rendering"]
    mod._MESHES_CACHE.clear()
    mod._GBUFFERS.__dict__.clear()
    return render(scene, **kw)


def test_alternating_scenes_materials_shading_and_sizes_match_fresh_renders():
    cases = [(_scene("sphere"), {}), (_scene("box"), {}), (_scene("sphere", "b"), {}),
             (_scene("sphere", shading="flat"), {}), (_scene("sphere", width=40), {}),
             (_scene("torus"), {"shading": "gouraud"})]
    expected = [_fresh(s, mode="rgb", **kw).rgb for s, kw in cases]
    for _ in range(2):  # every order of reuse: each case after every other one
        for (s, kw), want in zip(cases, expected, strict=True):
            got = render(s, mode="rgb", **kw).rgb
            assert np.array_equal(got, want)
    assert not np.array_equal(expected[0], expected[1])  # the cases do differ


def test_results_do_not_share_arrays():
    s = _scene("sphere")
    a = render(s, mode="rgb")
    b = render(s, mode="rgb")
    for name in ("xyz", "rgb", "mask", "object_id"):
        assert not np.shares_memory(getattr(a, name), getattr(b, name)), name
