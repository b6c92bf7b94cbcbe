"""Per-term outputs (engine.terms, render(..., terms=...), save_result's layers): each term of
the equation as its own image; the terms sum to the full render."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from engine import render, scene_from_dict
from engine.errors import SceneError
from engine.output import display_image, save_result, term_path
from engine.output.exr import read_exr
from engine.terms import parse_terms

WHOLE = ("ambient", "diffuse", "specular", "background")
LIGHTS = ("key", "fill", "sun")


def lit_scene(**render_keys):
    """Three lights (a point light with distance attenuation, one with a constant factor below
    1, a directional one), an ambient light, a background, specular materials and flat, Gouraud
    and Phong objects, so that every path of the shading pass is split."""
    data = {
        "render": {"width": 64, "height": 48, "background": 0.1, **render_keys},
        "camera": {"eye": [0, 0.5, 6], "target": [0, 0, 0], "fov": 45},
        "ambient": {"spectrum": "D65", "intensity": 0.1},
        "light": [
            {"name": "key", "type": "point", "position": [2, 3, 4], "spectrum": "A",
             "intensity": 8, "attenuation": [1.0, 0.1, 0.05]},
            {"name": "fill", "type": "point", "position": [-3, 1, 3], "spectrum": "FL11",
             "intensity": 2, "attenuation": [2.0, 0.0, 0.0]},
            {"name": "sun", "type": "directional", "direction": [0.3, -1, -0.4], "spectrum": "D65",
             "intensity": 0.7},
        ],
        "material": {
            "red": {"kd": "colorchecker:red", "ks": 0.3, "shininess": 20},
            "blue": {"kd": {"rgb": [0.1, 0.2, 0.7]}, "ks": 0.5, "shininess": 60,
                     "specular": "blinn", "ka": 0.3},
        },
        "object": [
            {"mesh": "sphere", "params": {"subdivisions": 2}, "translate": [-1.3, 0, 0],
             "material": "red", "shading": "phong"},
            {"mesh": "sphere", "params": {"subdivisions": 2}, "translate": [1.3, 0, 0],
             "material": "blue", "shading": "gouraud"},
            {"mesh": "box", "params": {"extents": 0.8}, "translate": [0, -0.9, 0.5],
             "rotate": [20, 30, 0], "material": "red", "shading": "flat"},
        ],
    }
    return scene_from_dict(data, source="terms scene")


def assert_sums(parts, full):
    """Float32 images whose float64 sum is ``full`` to rounding: each image is a float64 value
    rounded once to float32 (relative 6e-8 of its size), so the sum of k of them is within
    k · 6e-8 · max|value| of the rounded total, plus the total's own rounding."""
    total = sum(np.asarray(p, dtype=np.float64) for p in parts)
    scale = float(np.abs(full).max())
    assert scale > 0
    np.testing.assert_allclose(total, full, rtol=0, atol=(len(parts) + 1) * 6e-8 * scale)


@pytest.mark.parametrize("mode", ["spectral", "exact", "rgb"])
def test_terms_sum_to_the_full_render(mode):
    scene = lit_scene()
    result = render(scene, mode=mode, terms="ambient,diffuse,specular,background,lights")
    terms = result.terms
    assert list(terms) == [*WHOLE, *(f"{t}.{n}" for n in LIGHTS for t in ("diffuse", "specular"))]
    for what in ("xyz", "rgb"):
        full = getattr(result, what)
        assert_sums([getattr(terms[k], what) for k in WHOLE], full)
        for t in ("diffuse", "specular"):  # the lights' parts sum to the term
            assert_sums([getattr(terms[f"{t}.{n}"], what) for n in LIGHTS], getattr(terms[t], what))
    # every term is there (no empty layer that would sum trivially)
    for k, t in terms.items():
        assert np.abs(t.xyz).max() > 1e-4, k
    # background only where no geometry is; the other terms only on geometry
    assert np.all(terms["background"].xyz[result.mask] == 0)
    for k in ("ambient", "diffuse", "specular"):
        assert np.all(terms[k].xyz[~result.mask] == 0)
        assert terms[k].mask is result.mask and terms[k].object_id is result.object_id


@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_every_shading_model_splits(shading):
    result = render(lit_scene(), mode="exact", shading=shading, terms="ambient,diffuse,specular,background")
    assert_sums([result.terms[k].xyz for k in WHOLE], result.xyz)


def test_a_light_group_is_its_diffuse_plus_its_specular():
    result = render(lit_scene(), terms=["light:key", "diffuse:key", "specular:key"])
    assert_sums([result.terms["diffuse.key"].xyz, result.terms["specular.key"].xyz],
                result.terms["light.key"].xyz)


def test_a_light_term_is_the_scene_with_that_light_alone():
    """diffuse:key against an independent render: the scene with only the key light, no
    ambient light, no specular and a black background."""
    scene = lit_scene()
    result = render(scene, mode="exact", terms="diffuse:key,specular:fill")
    alone = dataclasses.replace(
        scene, lights=[scene.lights[0]], ambient=dataclasses.replace(scene.ambient, intensity=0.0),
        render=dataclasses.replace(scene.render, background=scene_from_dict({}).render.background),
        materials={k: dataclasses.replace(m, ks=scene_from_dict({"material": {"z": {"ks": 0.0}}})
                                          .materials["z"].ks) for k, m in scene.materials.items()})
    reference = render(alone, mode="exact")
    np.testing.assert_allclose(result.terms["diffuse.key"].xyz, reference.xyz, rtol=1e-6, atol=1e-7)


def test_the_spectrum_splits_too():
    result = render(lit_scene(), spectrum=True, samples=16, terms="ambient,diffuse,specular,background")
    assert result.terms["diffuse"].spectrum.shape == result.spectrum.shape
    assert_sums([result.terms[k].spectrum for k in WHOLE], result.spectrum)


def test_white_balance_and_achromatic_split():
    for over in ({"white_balance": "CAT02"}, {"achromatic": True}):
        result = render(lit_scene(), terms="ambient,diffuse,specular,background", **over)
        assert_sums([result.terms[k].rgb for k in WHOLE], result.rgb)


def test_no_terms_no_extra_work():
    result = render(lit_scene())
    assert result.terms == {}
    assert "terms" not in result.timings
    with_terms = render(lit_scene(), terms="diffuse")
    assert list(with_terms.terms) == ["diffuse"] and "terms" in with_terms.timings
    # and the full image does not change when terms are asked for
    np.testing.assert_array_equal(with_terms.xyz, result.xyz)


@pytest.mark.parametrize("spec, needle", [
    ("difuse", "unknown term 'difuse' (did you mean 'diffuse'?)"),
    ("diffuse:kee", "no light is named 'kee' (did you mean 'key'?)"),
    ("ambient:key", "ambient and background have no light"),
    ("glossy:key", "unknown term 'glossy'"),
    ("", "nothing to split"),
    (" , ", "nothing to split"),
    ([], "nothing to split"),
])
def test_bad_term_lists(spec, needle):
    with pytest.raises(SceneError, match="terms") as info:
        render(lit_scene(), terms=spec)
    assert needle in str(info.value)


def test_lights_without_lights_is_an_error():
    scene = scene_from_dict({"object": [{"mesh": "plane"}]})
    with pytest.raises(SceneError, match="no lights"):
        parse_terms("lights", scene)
    with pytest.raises(SceneError, match="no lights"):
        parse_terms("diffuse:key", scene)


def test_layer_names_of_lights():
    scene = scene_from_dict({"light": [{"type": "directional", "direction": [0, 0, -1]},
                                       {"type": "directional", "direction": [0, -1, 0],
                                        "name": "warm key"}]})
    names = [t.name for t in parse_terms("lights,diffuse:WARM KEY,specular", scene)]
    assert names == ["diffuse.light_0", "specular.light_0", "diffuse.warm_key", "specular.warm_key",
                     "specular"]


@pytest.mark.parametrize("layout, letters", [("rgb", "RGB"), ("xyz", "XYZ"), ("spectral", "RGB")])
def test_exr_holds_each_term_as_a_layer(tmp_path, layout, letters):
    result = render(lit_scene(), spectrum=layout == "spectral", terms="ambient,diffuse,specular:key")
    path = tmp_path / "out.exr"
    save_result(result, path, exr_layout=layout, exposure=2.0)
    channels, header = read_exr(path)
    assert header["spectrashadeTerms"] == "ambient,diffuse,specular.key"
    for name, term in result.terms.items():
        image = term.xyz if layout == "xyz" else term.rgb
        for i, c in enumerate(letters):
            np.testing.assert_array_equal(channels[f"{name}.{c}"], image[..., i] * np.float32(2.0))
    main = result.xyz if layout == "xyz" else result.rgb
    np.testing.assert_array_equal(channels[letters[0]], main[..., 0] * np.float32(2.0))


@pytest.mark.parametrize("mode, half", [("spectral", False), ("exact", False), ("spectral", True)])
def test_spectral_exr_holds_each_terms_spectrum_and_they_sum(tmp_path, mode, half):
    from engine.output.exr import read_spectral_exr, spectral_channel_name

    result = render(lit_scene(), mode=mode, spectrum=True,
                    terms="ambient,diffuse,specular,background")
    path = tmp_path / "out.exr"
    save_result(result, path, exr_layout="spectral", half=half)
    channels, header = read_exr(path)
    full, wl, _, _ = read_spectral_exr(path)
    assert full.shape == result.spectrum.shape
    wanted = {f"{name}.{spectral_channel_name(w)}" for name in result.terms for w in wl}
    assert wanted <= set(channels)
    parts = {}
    for name, term in result.terms.items():
        spectrum, wl_t, rgb, _ = read_spectral_exr(path, layer=name)
        np.testing.assert_array_equal(wl_t, wl)
        np.testing.assert_array_equal(rgb, term.rgb.astype(np.float16 if half else np.float32))
        if not half:  # float32: exactly the term's spectrum in W·m⁻²·sr⁻¹ (engine scale / 683)
            np.testing.assert_array_equal(spectrum, term.spectrum * np.float32(1 / 683.0))
        assert np.abs(spectrum).max() > 0, name
        parts[name] = spectrum
    # the four terms sum to the full spectrum, to the stored type's rounding
    eps = 2.0 ** -10 if half else 2.0 ** -23
    scale = float(np.abs(full).max())
    np.testing.assert_allclose(sum(p.astype(np.float64) for p in parts.values()), full,
                               rtol=0, atol=(len(parts) + 1) * eps * scale)
    with pytest.raises(ValueError, match="no spectral channels \\(nope.S0"):
        read_spectral_exr(path, layer="nope")


def test_png_writes_each_term_next_to_the_output(tmp_path):
    result = render(lit_scene(), terms="ambient,diffuse,specular")
    path = tmp_path / "out.png"
    counts = save_result(result, path, display="gamma")
    from PIL import Image

    assert term_path(path, "diffuse") == str(tmp_path / "out.diffuse.png")
    assert set(counts["terms"]) == {"ambient", "diffuse", "specular"}
    for name, term in result.terms.items():
        written = np.array(Image.open(tmp_path / f"out.{name}.png"))
        np.testing.assert_array_equal(written, display_image(term, display="gamma"))
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "out.ambient.png", "out.diffuse.png", "out.png", "out.specular.png"]


def test_lights_whose_layer_names_clash_are_an_error_only_when_split():
    scene = scene_from_dict({"light": [
        {"type": "directional", "direction": [0, 0, -1], "name": "warm key"},
        {"type": "directional", "direction": [0, -1, 0], "name": "warm_key"}]})
    assert [t.name for t in parse_terms("ambient,diffuse", scene)] == ["ambient", "diffuse"]
    with pytest.raises(SceneError, match="'warm key' and 'warm_key' have the same layer name"):
        parse_terms("lights", scene)
    assert [t.light for t in parse_terms("diffuse:warm key,specular:warm_key", scene)] == [0, 1]


def test_spectral_layers_of_the_wrong_shape_or_name_are_refused(tmp_path):
    from engine.output.exr import write_spectral_exr

    spectrum = np.ones((2, 3, 4), np.float32)
    rgb = np.ones((2, 3, 3), np.float32)
    wl = [450.0, 500.0, 550.0, 600.0]
    with pytest.raises(ValueError, match="spectral layer diffuse must have shape \\(H, W, 4\\)"):
        write_spectral_exr(tmp_path / "a.exr", spectrum, wl, rgb,
                           spectral_layers={"diffuse": np.ones((2, 3, 3), np.float32)})
    with pytest.raises(ValueError, match="spectral layer 'diffuse' has shape \\(3, 3, 4\\)"):
        write_spectral_exr(tmp_path / "a.exr", spectrum, wl, rgb,
                           spectral_layers={"diffuse": np.ones((3, 3, 4), np.float32)})
    with pytest.raises(ValueError, match="layer name '.x'"):
        write_spectral_exr(tmp_path / "a.exr", spectrum, wl, rgb, spectral_layers={".x": spectrum})
    with pytest.raises(ValueError, match="NaN"):
        write_spectral_exr(tmp_path / "a.exr", spectrum, wl, rgb,
                           spectral_layers={"d": np.full((2, 3, 4), np.nan, np.float32)})
    assert not list(tmp_path.iterdir())
