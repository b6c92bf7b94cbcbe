"""``engine.render.RenderResult``: a short repr that names what was rendered."""

from __future__ import annotations

from pathlib import Path

import pytest

from engine import load_scene, render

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
