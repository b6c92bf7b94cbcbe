"""Scene files: the shipped scenes load, and bad input gets a SceneError that names the file
and the key (DESIGN.md: "bad input gets a clear error that names the file, the key and what
was expected")."""

from __future__ import annotations

import os
import re
import textwrap
from pathlib import Path

import colour
import numpy as np
import pytest

from engine import SceneError, load_scene, scene_from_dict
from engine.scene import Camera, RenderSettings

ROOT = Path(__file__).resolve().parents[1]
SCENE_FILES = sorted((ROOT / "data" / "scenes").glob("*.toml"))

BASE = textwrap.dedent("""\
    [render]
    width = 32
    height = 24

    [camera]
    eye = [0.0, 0.0, 5.0]
    target = [0.0, 0.0, 0.0]

    [[light]]
    type = "point"
    position = [1.0, 2.0, 3.0]
    spectrum = "D65"
    intensity = 1.0

    [material.m]
    kd = 0.5
    ks = 0.1

    [[object]]
    mesh = "sphere"
    material = "m"
    """)


def write(tmp_path: Path, text: str, name: str = "scene.toml") -> Path:
    p = tmp_path / name
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text, encoding="utf-8")
    return p


def load_error(tmp_path: Path, text: str) -> str:
    path = write(tmp_path, text)
    with pytest.raises(SceneError) as info:
        load_scene(path)
    message = str(info.value)
    assert str(path) in message          # the file is named
    assert "Traceback" not in message
    return message


# ----------------------------------------------------------------------------- good scenes

def test_the_shipped_scenes_exist():
    names = {p.name for p in SCENE_FILES}
    assert {"colorchecker.toml", "spheres.toml", "knot.toml"} <= names


@pytest.mark.parametrize("path", SCENE_FILES, ids=lambda p: p.name)
def test_shipped_scene_loads(path):
    scene = load_scene(path)
    assert scene.path == path
    assert scene.objects, "a demo scene with nothing in it"
    assert scene.lights
    for obj in scene.objects:
        m = obj.mesh
        assert m.faces.shape[0] > 0
        assert np.all(np.isfinite(m.vertices)) and np.all(np.isfinite(m.vertex_normals))
        assert obj.material in scene.materials
    for light in scene.lights:
        assert light.type in ("point", "directional", "spot", "area")
        assert light.intensity >= 0
        if light.type != "directional":
            assert light.position is not None
        if light.type != "point":
            assert np.linalg.norm(light.direction) == pytest.approx(1.0)


def test_colorchecker_scene_has_the_24_patches_lit_head_on():
    scene = load_scene(ROOT / "data" / "scenes" / "colorchecker.toml")
    names = list(colour.SDS_COLOURCHECKERS["ColorChecker N Ohta"])
    assert sorted(o.name for o in scene.objects) == sorted(names)
    assert [l.type for l in scene.lights] == ["directional"]
    np.testing.assert_allclose(scene.lights[0].direction, [0.0, 0.0, -1.0])
    assert scene.camera.projection == "orthographic"
    for o in scene.objects:   # quads facing the camera (+z)
        np.testing.assert_allclose(o.mesh.face_normals, np.broadcast_to([0, 0, 1.0],
                                                                       o.mesh.face_normals.shape),
                                   atol=1e-12)


def test_defaults_fill_in_what_a_file_leaves_out(tmp_path):
    scene = load_scene(write(tmp_path, BASE))
    assert scene.render.width == 32 and scene.render.height == 24
    d = RenderSettings()
    assert scene.render.mode == d.mode and scene.render.samples == d.samples
    assert scene.camera.fov == Camera().fov and scene.camera.up == (0.0, 1.0, 0.0)
    assert scene.lights[0].attenuation == (1.0, 0.0, 0.0)
    m = scene.materials["m"]
    np.testing.assert_array_equal(m.ka.values, m.kd.values)   # ka defaults to kd
    assert m.specular == "phong"
    assert scene.objects[0].shading == "phong"


def test_scene_from_dict_equals_the_file(tmp_path):
    import tomllib

    path = write(tmp_path, BASE)
    a = load_scene(path)
    b = scene_from_dict(tomllib.loads(BASE), base_dir=tmp_path, source=str(path))
    assert (a.render.width, a.render.height, a.render.samples) == (b.render.width, b.render.height,
                                                                     b.render.samples)
    assert a.camera == b.camera
    np.testing.assert_array_equal(a.objects[0].mesh.vertices, b.objects[0].mesh.vertices)
    assert a.lights[0].position == b.lights[0].position


def test_scene_from_dict_errors_name_the_source():
    with pytest.raises(SceneError, match=r"^my-scene: render\.width"):
        scene_from_dict({"render": {"width": 0}}, source="my-scene")


# ----------------------------------------------------------------------------- bad scenes

def test_malformed_toml_names_the_file_and_line(tmp_path):
    message = load_error(tmp_path, "[render]\nwidth = 64\nheight = = 3\n")
    assert "line 3" in message


def test_unclosed_table_header(tmp_path):
    message = load_error(tmp_path, BASE + "\n[material.x\nkd = 1\n")
    assert "line" in message


def test_missing_scene_file(tmp_path):
    path = tmp_path / "nothing.toml"
    with pytest.raises(SceneError, match="not found") as info:
        load_scene(path)
    assert str(path) in str(info.value)


def test_not_utf8(tmp_path):
    path = tmp_path / "binary.toml"
    path.write_bytes(b"\xff\xfe\x00 width = 3")
    with pytest.raises(SceneError) as info:
        load_scene(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize("typo, key, suggestion", [
    ("widht = 64", "render.widht", "width"),
    ("heigth = 64", "render.heigth", "height"),
    ("smaples = 8", "render.smaples", "samples"),
])
def test_unknown_render_key_gets_a_suggestion(tmp_path, typo, key, suggestion):
    message = load_error(tmp_path, BASE.replace("width = 32", f"width = 32\n{typo}"))
    assert key in message
    assert f"'{suggestion}'" in message


def test_unknown_keys_elsewhere(tmp_path):
    message = load_error(tmp_path, BASE.replace("kd = 0.5", "kd = 0.5\nshinyness = 3.0"))
    assert "material.m.shinyness" in message and "'shininess'" in message
    message = load_error(tmp_path, BASE.replace('type = "point"', 'type = "point"\npositon = [0, 0, 1]'))
    assert "light[0].positon" in message and "'position'" in message
    message = load_error(tmp_path, BASE + "\n[camrea]\nfov = 30\n")
    assert "camrea" in message and "'camera'" in message


@pytest.mark.parametrize("old, new, key, expected", [
    ("width = 32", 'width = "big"', "render.width", "whole number"),
    ("width = 32", "width = 0", "render.width", ">= 1"),
    ("width = 32", "width = 32.5", "render.width", "whole number"),
    ("height = 24", "height = true", "render.height", "whole number"),
    ("width = 32", "width = 32\nsamples = 302", "render.samples", "301"),
    ("width = 32", 'width = 32\nmode = "spectrale"', "render.mode", "spectral"),
    ("ks = 0.1", "ks = -0.1", "material.m.ks", ">= 0"),
    ("kd = 0.5", "kd = -0.5", "material.m.kd", ">= 0"),
    ("ks = 0.1", "ks = 0.1\nshininess = -2.0", "material.m.shininess", ">= 0"),
    ("intensity = 1.0", "intensity = -1.0", "light[0].intensity", ">= 0"),
    ("intensity = 1.0", 'intensity = "bright"', "light[0].intensity", "number"),
    ('target = [0.0, 0.0, 0.0]', 'target = [0.0, 0.0]', "camera.target", "3 numbers"),
    ('target = [0.0, 0.0, 0.0]', 'target = [0.0, 0.0, 0.0]\nfov = 0.0', "camera.fov", "> 0"),
    ('spectrum = "D65"', 'spectrum = "D6"', "light[0].spectrum", "D65"),
    ("kd = 0.5", 'kd = "colorchecker:redd"', "material.m.kd", "red"),
    ("kd = 0.5", 'kd = "nosuchthing"', "material.m.kd", "nosuchthing"),
    ('material = "m"', 'material = "mm"', "object[0].material", "'mm'"),
    ('mesh = "sphere"', 'mesh = "sphre"', "object[0].mesh", ".obj"),
    ('mesh = "sphere"', 'mesh = "missing/thing.obj"', "object[0].mesh", "not found"),
    ('position = [1.0, 2.0, 3.0]', "", "light[0].position", "missing"),
    ('type = "point"\nposition = [1.0, 2.0, 3.0]', 'type = "directional"\ndirection = [0.0, 0.0, 0.0]',
     "light[0].direction", "zero"),
    ('type = "point"\nposition = [1.0, 2.0, 3.0]', 'type = "directional"', "light[0].direction",
     "missing"),
    ('type = "point"', 'type = "laser"', "light[0].type", "point"),
    ('type = "point"', "", "light[0].type", "missing"),
    ('position = [1.0, 2.0, 3.0]', 'position = [1.0, 2.0, 3.0]\nattenuation = [1.0, -0.1, 0.0]',
     "light[0].attenuation", ">= 0"),
    ('target = [0.0, 0.0, 0.0]', 'target = [0.0, 0.0, 0.0]\nup = [0.0, 0.0, 2.0]', "camera.up",
     "parallel"),
    ('target = [0.0, 0.0, 0.0]', 'target = [0.0, 0.0, 5.0]', "camera.target", "same point"),
    ('target = [0.0, 0.0, 0.0]', 'target = [0.0, 0.0, 0.0]\nup = [0.0, 0.0, 0.0]', "camera.up",
     "zero"),
])
def test_bad_value_names_the_key(tmp_path, old, new, key, expected):
    assert old in BASE
    message = load_error(tmp_path, BASE.replace(old, new, 1))
    assert key in message, message
    assert expected in message, message


def test_error_message_starts_with_file_and_key(tmp_path):
    path = write(tmp_path, BASE.replace("ks = 0.1", "ks = -0.1"))
    with pytest.raises(SceneError) as info:
        load_scene(path)
    assert str(info.value).startswith(f"{path}: material.m.ks")


def test_render_overrides_are_validated(tmp_path):
    from engine import render

    scene = load_scene(write(tmp_path, BASE))
    for kw, key in [({"width": 0}, "width"), ({"samples": 0}, "samples"),
                    ({"mode": "cmyk"}, "mode"), ({"shading": "toon"}, "shading"),
                    ({"widht": 3}, "widht")]:
        with pytest.raises(SceneError, match=key):
            render(scene, **kw)


# ----------------------------------------------------------------------------- relative paths

def test_relative_paths_resolve_against_the_scene_folder(tmp_path, monkeypatch):
    scene_dir = tmp_path / "project" / "scenes"
    (tmp_path / "project" / "spectra").mkdir(parents=True)
    (tmp_path / "project" / "meshes").mkdir(parents=True)
    scene_dir.mkdir(parents=True)
    # a reflectance table: 0.2 below 550 nm, 0.8 from 550 nm (5 nm steps)
    wl = np.arange(380, 781, 5)
    values = np.where(wl < 550, 0.2, 0.8)
    (tmp_path / "project" / "spectra" / "step.csv").write_text(
        "wavelength,reflectance\n" + "".join(f"{w},{v}\n" for w, v in zip(wl, values)))
    # a one-triangle OBJ
    (tmp_path / "project" / "meshes" / "tri.obj").write_text(
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    text = BASE.replace("kd = 0.5", 'kd = { csv = "../spectra/step.csv" }').replace(
        'mesh = "sphere"', 'mesh = "../meshes/tri.obj"')
    path = write(scene_dir, text)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    assert not Path("../spectra/step.csv").exists() and not Path("../meshes/tri.obj").exists()
    scene = load_scene(path)
    kd = scene.materials["m"].kd.values
    # colour-science's interpolation of the table onto the 1 nm grid (DESIGN.md)
    expected = colour.SpectralDistribution(values.astype(float), wl).copy().align(
        colour.SpectralShape(400, 700, 1)).values
    np.testing.assert_allclose(kd, np.clip(expected, 0, None), atol=1e-12)
    # at the table's own wavelengths the values are the table's
    for w in (400, 450, 500, 600, 650, 700):
        assert kd[w - 400] == pytest.approx(0.2 if w < 550 else 0.8, abs=1e-12)
    mesh = scene.objects[0].mesh
    assert mesh.faces.shape == (1, 3)
    np.testing.assert_allclose(sorted(map(tuple, mesh.vertices)), [(0, 0, 0), (0, 1, 0), (1, 0, 0)])
    # the relative scene path itself, given from another folder
    rel = os.path.relpath(path, elsewhere)
    assert load_scene(rel).materials["m"].kd.values.tolist() == kd.tolist()


def test_missing_csv_names_the_resolved_path(tmp_path, monkeypatch):
    sub = tmp_path / "scenes"
    path = write(sub, BASE.replace("kd = 0.5", 'kd = { csv = "absent.csv" }'))
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SceneError) as info:
        load_scene(path)
    message = str(info.value)
    assert "material.m.kd" in message and "absent.csv" in message
    assert str(sub) in message     # resolved against the scene's folder, not the cwd


# ----------------------------------------------------------------------------- Python API: fields
#
# Spectrum-valued fields of the dataclasses take any spectrum reference, in the constructor
# and on assignment, resolved like the scene file's; bad values fail where they are set with
# a SceneError naming the field. Expected spectra are computed here with colour-science.

GRID = colour.SpectralShape(400, 700, 1)
OHTA = "ColorChecker N Ohta"


def _aligned(sd: colour.SpectralDistribution) -> np.ndarray:
    return np.clip(np.asarray(sd.copy().align(GRID).values, dtype=np.float64), 0, None)


def _reference_values(tmp_path: Path) -> list[tuple[object, np.ndarray]]:
    """(reference, expected 301 values on 400–700 nm) pairs of every kind of reference."""
    wl = np.arange(400, 701, 10)
    table = 0.1 + 0.8 * (wl - 400) / 300
    (tmp_path / "ramp.csv").write_text("nm,value\n" + "".join(f"{w},{v}\n" for w, v in zip(wl, table)))
    rgb = colour.recovery.RGB_to_sd_Mallett2019(np.array([0.2, 0.4, 0.6]))
    from spectra import Spectrum

    own = Spectrum(np.linspace(0.0, 0.5, 301), "my ramp")
    return [
        (0.25, np.full(301, 0.25)),
        (2, np.full(301, 2.0)),
        ("D65", _aligned(colour.SDS_ILLUMINANTS["D65"])),
        ("colorchecker:blue", _aligned(colour.SDS_COLOURCHECKERS[OHTA]["blue"])),
        ({"rgb": [0.2, 0.4, 0.6]}, np.clip(_aligned(rgb), 0, 1)),
        ({"csv": str(tmp_path / "ramp.csv")}, _aligned(colour.SpectralDistribution(table, wl))),
        (own, np.linspace(0.0, 0.5, 301)),
    ]


def test_material_fields_take_any_spectrum_reference_when_set(tmp_path):
    scene = load_scene(write(tmp_path, BASE))
    m = scene.materials["m"]
    for ref, expected in _reference_values(tmp_path):
        for key in ("kd", "ks", "ka"):
            setattr(m, key, ref)
            got = getattr(m, key)
            assert got.values.shape == (301,)
            np.testing.assert_allclose(got.values, expected, rtol=1e-12, atol=1e-12, err_msg=f"{key}={ref!r}")


def test_spectrum_fields_of_every_dataclass_take_references_in_the_constructor(tmp_path):
    from engine.scene import Ambient, Light, Material

    blue = _aligned(colour.SDS_COLOURCHECKERS[OHTA]["blue"])
    d65 = _aligned(colour.SDS_ILLUMINANTS["D65"])
    a = _aligned(colour.SDS_ILLUMINANTS["A"])
    m = Material("paint", kd="colorchecker:blue", ks=0.04, ka={"rgb": [0.2, 0.4, 0.6]})
    np.testing.assert_allclose(m.kd.values, blue, rtol=1e-12)
    np.testing.assert_array_equal(m.ks.values, np.full(301, 0.04))
    light = Light("directional", "A", 2.0, direction=(0.0, 0.0, -2.0))
    np.testing.assert_allclose(light.spectrum.values, a, rtol=1e-12)
    assert light.direction == (0.0, 0.0, -1.0)          # normalised
    np.testing.assert_allclose(Ambient("D65", 0.1).spectrum.values, d65, rtol=1e-12)
    s = RenderSettings(background=0.5, white="A", white_balance="cat02")
    np.testing.assert_array_equal(s.background.values, np.full(301, 0.5))
    np.testing.assert_allclose(s.white.values, a, rtol=1e-12)
    assert s.white_balance == "CAT02"                   # canonical colour-science name
    for key, value in (("spectrum", "colorchecker:blue"), ("intensity", 3)):
        setattr(light, key, value)
    np.testing.assert_allclose(light.spectrum.values, blue, rtol=1e-12)
    assert light.intensity == 3.0 and isinstance(light.intensity, float)


def test_assigned_kd_is_what_the_render_shows():
    """The issue's example: a colorchecker name assigned to kd, then rendered. An orthographic
    view of a plane lit head-on by a unit-luminance D65 light (N = 301 box, the 1 nm
    integral): every pixel's XYZ is colour-science's XYZ of the patch under D65."""
    from engine import render

    scene = scene_from_dict({
        "render": {"width": 8, "height": 6, "samples": 301},
        "camera": {"projection": "orthographic", "height": 1.0},
        "light": [{"type": "directional", "direction": [0, 0, -1], "spectrum": "D65", "intensity": 1.0}],
        "material": {"red": {"kd": "colorchecker:red", "ka": 0.0}},
        "object": [{"mesh": "plane", "rotate": [90, 0, 0], "material": "red", "params": {"size": 4.0}}],
    })
    scene.materials["red"].kd = "colorchecker:blue"
    r = render(scene)
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"].copy().align(GRID)
    d65 = colour.SDS_ILLUMINANTS["D65"].copy().align(GRID)
    blue = colour.SDS_COLOURCHECKERS[OHTA]["blue"].copy().align(GRID)
    expected = colour.sd_to_XYZ(blue, cmfs, d65, method="Integration") / 100
    assert r.mask.all()
    np.testing.assert_allclose(r.xyz.reshape(-1, 3), np.broadcast_to(expected, (48, 3)), rtol=1e-5)


@pytest.mark.parametrize("key, ref, expected", [
    ("kd", "colorchecker:bleu", ["material.m.kd", "'blue'"]),
    ("kd", "nosuchthing", ["material.m.kd", "nosuchthing", "illuminant"]),
    ("ks", -0.5, ["material.m.ks", ">= 0"]),
    ("ka", float("nan"), ["material.m.ka", "finite"]),
    ("kd", True, ["material.m.kd", "boolean"]),
    ("kd", {"csv": "absent.csv"}, ["material.m.kd", "absent.csv", "not found"]),
    ("kd", {"rgb": [1, 2]}, ["material.m.kd", "three"]),
    ("kd", object(), ["material.m.kd", "expected a number, a name"]),
    pytest.param("kd", 10 ** 400, ["material.m.kd", "finite"], id="kd-10**400"),
    pytest.param("kd", {"rgb": [10 ** 400, 0, 0]}, ["material.m.kd", "rgb must be three numbers"], id="rgb-10**400"),
    pytest.param("kd", ["D65"], ["material.m.kd", "without brackets"], id="list-of-a-name"),
])
def test_a_bad_spectrum_reference_is_refused_when_set(tmp_path, key, ref, expected):
    scene = load_scene(write(tmp_path, BASE))
    m = scene.materials["m"]
    before = getattr(m, key)
    with pytest.raises(SceneError) as info:
        setattr(m, key, ref)
    for word in expected:
        assert word in str(info.value), str(info.value)
    assert getattr(m, key) is before                    # the old value is kept


def test_a_bad_spectrum_reference_is_refused_by_the_constructor():
    from engine.scene import Ambient, Light, Material

    with pytest.raises(SceneError, match=r"material\.paint\.kd: .*'blue'"):
        Material("paint", kd="colorchecker:bleu", ks=0.0, ka=0.5)
    with pytest.raises(SceneError, match=r"light\.spectrum: .*D65"):
        Light("point", "D56", 1.0, position=(0, 0, 1))
    with pytest.raises(SceneError, match=r"ambient\.spectrum: .*>= 0"):
        Ambient(-1.0)
    with pytest.raises(SceneError, match=r"render\.background: .*finite"):
        RenderSettings(background=float("inf"))
    with pytest.raises(SceneError, match=r"render\.white: .*'A'"):
        RenderSettings(white="AA")


@pytest.mark.parametrize("where, key, value, expected", [
    ("material", "shininess", -1.0, ">= 0"),
    ("material", "shininess", "very", "number"),
    ("material", "shininess", float("nan"), "finite"),
    ("material", "specular", "phongg", "'phong'"),
    ("material", "name", 3, "string"),
    ("light", "intensity", -2.0, ">= 0"),
    ("light", "intensity", None, "number"),
    ("light", "position", (0.0, 1.0), "3 numbers"),
    ("light", "position", (0.0, float("inf"), 1.0), "finite"),
    ("light", "attenuation", (1.0, -0.5, 0.0), ">= 0"),
    ("light", "type", "laser", "'point'"),
    ("camera", "fov", 0.0, "> 0"),
    ("camera", "fov", 200.0, "<= 179"),
    ("camera", "near", -1.0, "> 0"),
    ("camera", "eye", "front", "3 numbers"),
    ("camera", "projection", "fisheye", "'orthographic'"),
    ("render", "width", 0, ">= 1"),
    ("render", "width", 3.5, "whole number"),
    ("render", "samples", 302, "1 to 301"),
    ("output", "exposure", float("nan"), "finite number >= 0"),
    ("output", "log_min", 1.5, "between 0 and 1"),
    ("output", "half", "yes", "True or False"),
    ("render", "white_balance", "CAT99", "CAT02"),
    ("render", "mode", "cmyk", "'spectral'"),
    ("ambient", "intensity", -0.1, ">= 0"),
    ("object", "shading", "toon", "'gouraud'"),
    ("object", "mesh", "sphere", "Mesh"),
])
def test_a_bad_field_value_fails_when_set_with_the_field_named(tmp_path, where, key, value, expected):
    scene = load_scene(write(tmp_path, BASE))
    target = {"material": scene.materials["m"], "light": scene.lights[0], "camera": scene.camera,
              "render": scene.render, "output": scene.output, "ambient": scene.ambient,
              "object": scene.objects[0]}[where]
    before = getattr(target, key)
    with pytest.raises(SceneError) as info:
        setattr(target, key, value)
    message = str(info.value)
    assert re.search(rf"^{where}\b.*\.{key}(\[\d\])?: ", message), message
    assert expected in message, message
    assert getattr(target, key) == before


def test_what_assignment_cannot_see_fails_at_render_with_a_scene_error(tmp_path):
    from engine import render
    from engine.scene import default_material

    path = write(tmp_path, BASE)
    cases = [
        (lambda s: setattr(s.objects[0], "material", "nosuch"), ["objects[0]", ".material", "'nosuch'", "materials: m"]),
        (lambda s: s.lights.append("a lamp"), ["lights[1]", "expected a Light"]),
        (lambda s: s.objects.append(None), ["objects[1]", "expected a SceneObject"]),
        (lambda s: s.materials.update(x=0.5), ["materials['x']", "Material"]),
        (lambda s: setattr(s.lights[0], "position", None), ["lights[0]", "position", "missing"]),
        (lambda s: setattr(s.lights[0], "type", "directional"), ["lights[0]", "direction", "missing"]),
        (lambda s: setattr(s.camera, "target", s.camera.eye), ["camera.target", "same point"]),
        (lambda s: setattr(s.camera, "up", (0.0, 0.0, 1.0)), ["camera.up", "parallel"]),
        (lambda s: setattr(s.objects[0], "material", "default"), ["'default'", "default_material()"]),
    ]
    for change, expected in cases:
        scene = load_scene(path)
        change(scene)
        with pytest.raises(SceneError) as info:
            render(scene, width=8, height=6)
        message = str(info.value)
        assert message.startswith(f"{path}: "), message
        for word in expected:
            assert word in message, message
    scene = load_scene(path)
    scene.materials["default"] = default_material()
    scene.objects[0].material = "default"
    assert render(scene, width=8, height=6).mask.any()
    with pytest.raises(SceneError, match=r"scene\.lights: expected a list of Light"):
        scene.lights = scene.lights[0]


def test_a_coefficient_above_1_is_rendered_with_a_note(tmp_path):
    """kd > 1 is not physical but legal in Phong: rendered as given (a diffuse 2.5 under a
    unit-luminance light head-on has Y = 2.5), with a note in the result and in ``info``."""
    from engine import render
    from engine.tools.info import scene_info

    scene = scene_from_dict({
        "render": {"width": 8, "height": 6, "samples": 301},
        "camera": {"projection": "orthographic", "height": 1.0},
        "light": [{"type": "directional", "direction": [0, 0, -1], "spectrum": "D65", "intensity": 1.0}],
        "material": {"bright": {"kd": 2.5, "ka": 0.0}},
        "object": [{"mesh": "plane", "rotate": [90, 0, 0], "material": "bright", "params": {"size": 4.0}}],
    })
    r = render(scene)
    np.testing.assert_allclose(r.xyz[..., 1], 2.5, rtol=1e-5)
    assert np.isfinite(r.rgb).all()
    (note,) = [n for n in r.notes if "bright" in n]
    assert "kd" in note and "2.5" in note and "exceeds 1" in note
    assert note in scene_info(scene)
    scene.materials["bright"].kd = 0.5
    assert not [n for n in render(scene).notes if "bright" in n]


# ----------------------------------------------------------------------------- reprs

def _short(text: str, lines: int, width: int = 130) -> None:
    assert len(text.splitlines()) <= lines and all(len(l) <= width for l in text.splitlines()), text
    assert "array(" not in text and "\n\n" not in text


@pytest.mark.parametrize("name", ["spheres.toml", "colorchecker.toml", "knot.toml"])
def test_reprs_are_short_and_name_things(name):
    scene = load_scene(ROOT / "data" / "scenes" / name)
    text = repr(scene)
    _short(text, 5)
    assert len(text) <= 600
    assert str(scene.path) in text
    assert f"lights ({len(scene.lights)})" in text and scene.lights[0].name in text
    assert f"materials ({len(scene.materials)})" in text and next(iter(scene.materials)) in text
    assert f"objects ({len(scene.objects)}, " in text and scene.objects[0].name in text
    assert str(sum(o.mesh.faces.shape[0] for o in scene.objects)) + " triangles" in text
    for name, m in scene.materials.items():
        r = repr(m)
        _short(r, 1, 200)
        assert repr(name) in r and m.kd.label in r and f"shininess={m.shininess:g}" in r
    for light in scene.lights:
        r = repr(light)
        _short(r, 1)
        assert light.name in r and light.spectrum.label in r and light.type in r
    for obj in scene.objects:
        r = repr(obj)
        _short(r, 1)
        assert obj.name in r and repr(obj.material) in r and f"{obj.mesh.faces.shape[0]} triangles" in r
    _short(repr(scene.render), 1)
    _short(repr(scene.ambient), 1)


def test_object_name_is_the_file_key_and_label_a_deprecated_alias(tmp_path):
    scene = load_scene(write(tmp_path, BASE.replace('material = "m"', 'material = "m"\nname = "ball"')))
    obj = scene.objects[0]
    assert obj.name == "ball"
    with pytest.warns(DeprecationWarning, match="SceneObject.name"):
        assert obj.label == "ball"
    with pytest.raises(AttributeError):
        obj.label = "other"
    assert load_scene(write(tmp_path, BASE)).objects[0].name == "object[0] (sphere)"
