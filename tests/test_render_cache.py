"""What ``render`` keeps between calls (the concatenated geometry, the G-buffer) never leaks
into another render: each result equals that of a render in a fresh state."""

from __future__ import annotations

import sys

import numpy as np

from engine import render, scene_from_dict
from engine.buffers import free_buffers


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
    free_buffers()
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


def _same_bits(a, b):
    assert a.dtype == b.dtype and a.shape == b.shape
    assert np.array_equal(a.view(np.uint8), b.view(np.uint8))  # NaN-safe, sign of zero too


def test_render_into_a_previous_result_reuses_its_arrays_and_gives_the_same_bits():
    scenes = [_scene("sphere"), _scene("box", "b"), _scene("torus")]
    cases = [{"mode": "rgb"}, {"samples": 16}, {"samples": 16, "spectrum": True},
             {"mode": "exact", "spectrum": True}, {"samples": 16, "white_balance": "CAT02"},
             {"samples": 16, "spectrum": True, "per_pixel_samples": True},
             {"samples": 16, "sensor": "Nikon 5100 (NPL)"}]  # camera RGB: no xyz to reuse
    for kw in cases:
        previous = render(scenes[0], **kw)
        ids = {k: id(getattr(previous, k)) for k in ("xyz", "rgb", "spectrum", "object_id", "mask")}
        for scene in scenes[1:] + scenes[:1]:  # the buffers hold another image first
            want = _fresh(scene, **kw)
            got = render(scene, out=previous, **kw)
            assert {k: id(getattr(got, k)) for k in ids} == ids, kw
            for k in ("xyz", "rgb", "object_id", "mask"):
                if want.xyz is None and k == "xyz":
                    assert got.xyz is None
                    continue
                _same_bits(getattr(got, k), getattr(want, k))
            if kw.get("spectrum"):
                _same_bits(got.spectrum, want.spectrum)
            previous = got


def test_render_into_a_result_without_a_spectrum_keeps_its_images_and_allocates_nothing_else():
    scene = _scene("sphere")
    previous = render(scene, samples=8, spectrum=True)
    got = render(scene, samples=8, out=previous)  # no spectrum asked: the buffer is left alone
    assert got.spectrum is None and got.xyz is previous.xyz
    _same_bits(got.xyz, _fresh(scene, samples=8).xyz)


def test_render_into_an_unfit_result_names_the_array():
    import pytest
    from engine.errors import SceneError

    scene = _scene("sphere")
    small = render(scene, samples=8, spectrum=True, width=40)
    with pytest.raises(SceneError, match=r"out\.xyz: this render needs a \(32, 48, 3\) float32 array, "
                                         r"the earlier result has \(32, 40, 3\) float32"):
        render(scene, samples=8, out=small)
    n8 = render(scene, samples=8, spectrum=True)
    with pytest.raises(SceneError, match=r"out\.spectrum: this render needs a \(32, 48, 16\) float32"):
        render(scene, samples=16, spectrum=True, out=n8)
    with pytest.raises(SceneError, match="the earlier result has no spectrum to reuse"):
        render(scene, samples=8, spectrum=True, out=render(scene, samples=8))
    with pytest.raises(SceneError, match="out: expected a RenderResult from an earlier render, got dict"):
        render(scene, out={"xyz": n8.xyz})
    import dataclasses
    bad = dataclasses.replace(n8, rgb=n8.rgb.astype(np.float64))
    with pytest.raises(SceneError, match=r"out\.rgb: .* the earlier result has \(32, 48, 3\) float64"):
        render(scene, samples=8, out=bad)
    alias = dataclasses.replace(n8, rgb=n8.xyz)
    with pytest.raises(SceneError, match="its arrays overlap in memory"):
        render(scene, samples=8, out=alias)
    frozen = dataclasses.replace(n8, mask=n8.mask.copy())
    frozen.mask.flags.writeable = False
    with pytest.raises(SceneError, match=r"out\.mask: expected a C-contiguous, writeable array"):
        render(scene, samples=8, out=frozen)
