"""``engine.render``: RenderResult's short repr; huge values render finite (no NaN from the
float32 per-face / per-vertex colours or from the white-balance white)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from engine import SceneError, load_scene, render

SCENES = Path(__file__).resolve().parents[1] / "data" / "scenes"


@pytest.mark.parametrize("kw", [{"samples": 16}, {"mode": "rgb"}, {"samples": 8, "spectrum": True}],
                         ids=["spectral", "rgb", "with-spectrum"])
def test_render_result_repr_is_short_and_says_what_was_rendered(kw):
    r = render(load_scene(SCENES / "spheres.toml"), width=48, height=36, **kw)
    text = repr(r)
    lines = text.splitlines()
    assert 2 <= len(lines) <= 5 and all(len(line) <= 130 for line in lines), text
    assert len(text) <= 600
    assert "48×36" in lines[0] and r.settings.mode in lines[0]
    assert f"{int(r.mask.sum())} of {48 * 36} pixels covered" in lines[0]
    if r.settings.mode == "spectral":
        assert f"N={kw['samples']}" in lines[0]
    if kw.get("spectrum"):
        assert "(36, 48, 8)" in lines[0]
    for stage in ("tables", "raster", "shade", "total"):
        assert stage in text
    assert "array(" not in text            # no array dumps
    assert str(r) == text


def test_render_result_repr_shows_the_first_note():
    scene = load_scene(SCENES / "spheres.toml")
    scene.materials["floor"].kd = 4.0
    r = render(scene, width=16, height=12, samples=8)
    text = repr(r)
    assert "notes: material floor: kd = 4" in text and len(text.splitlines()) <= 5


# ----------------------------------------------------------------------------- huge values

FLOAT32_MAX = float(np.finfo(np.float32).max)


@pytest.mark.parametrize("key", ["kd", "ks"])
def test_a_coefficient_of_1e308_renders_finite_on_flat_gouraud_and_phong_faces(key):
    """Per-face and per-vertex colours are float32: beyond ±3.4e38 they used to become inf,
    and inf − inf in the XYZ → RGB step gave NaN pixels on the flat and Gouraud spheres. They
    are clamped to the float32 range now, counted in the result's notes like the pixels."""
    scene = load_scene(SCENES / "spheres.toml")
    for name in ("phong_white", "blinn_white"):
        setattr(scene.materials[name], key, 1e308)
    for mode in ("spectral", "rgb"):
        r = render(scene, width=64, height=48, samples=8, mode=mode)
        assert np.isfinite(r.xyz).all() and np.isfinite(r.rgb).all(), mode
        assert np.isfinite(r.display_image()).all()
        assert any("clamped" in n for n in r.notes) and any("exceeds 1" in n for n in r.notes)
        for k in range(6):   # every sphere, flat, Gouraud and Phong: its brightest pixel saturates
            assert np.abs(r.xyz[r.object_id == k]).max() == FLOAT32_MAX, (mode, k)


def test_huge_intensities_and_ambient_render_finite():
    scene = load_scene(SCENES / "spheres.toml")
    scene.lights[0].intensity = 1e308
    scene.ambient.intensity = 1e308
    r = render(scene, width=32, height=24, samples=8)
    assert np.isfinite(r.xyz).all() and np.isfinite(r.rgb).all()


def test_white_balance_white_uses_the_chromaticity_only():
    """A white spectrum of 1e308 (or a light of that scale) is the same white as 1: only its
    chromaticity is used, so the values cannot overflow."""
    scene = load_scene(SCENES / "spheres.toml")
    scene.render.white_balance = "CAT02"
    results = {}
    for white in (1.0, 1e308, 1e-300):
        scene.render.white = white
        results[white] = render(scene, width=32, height=24, samples=8).rgb
        assert np.isfinite(results[white]).all()
    np.testing.assert_allclose(results[1e308], results[1.0], rtol=1e-6)
    np.testing.assert_allclose(results[1e-300], results[1.0], rtol=1e-6)
    scene.render.white = 0.0
    with pytest.raises(SceneError, match=r"render\.white: .*luminance Y > 0"):
        render(scene, width=8, height=6)
