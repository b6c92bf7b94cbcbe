"""Mesh files with their materials, cameras and lights, and rendering a mesh file directly.

Expected colours are colour-science's: the Mallett & Yuksel 2019 uplift of the file's linear
RGB (``colour.recovery.RGB_to_sd_Mallett2019``), integrated at 1 nm under the light
(conftest.colour_xyz); the renders are in exact mode (the same 1 nm integral).
"""

from __future__ import annotations

import base64
import json

import colour
import numpy as np
import pytest
import trimesh

from conftest import SHAPE, colour_xyz, white_xyz
from engine import render, scene_from_dict
from engine.assets import gltf_material, load_asset, mtl_material
from engine.cli import main
from engine.errors import SceneError
from engine.file_scene import FRAMING_FOV, mesh_file_scene

RTOL = 1e-5


def uplift(rgb) -> colour.SpectralDistribution:
    """The scene format's ``{ rgb = ... }`` reflectance, as colour-science makes it."""
    sd = colour.recovery.RGB_to_sd_Mallett2019(np.asarray(rgb, dtype=float))
    return colour.SpectralDistribution(np.clip(sd.copy().align(SHAPE).values, 0, 1), SHAPE)


def head_on(mesh: str, **object_keys) -> dict:
    """An orthographic view down −z of the square −1..1 in z = 0, lit head-on by a D65
    directional light of intensity 1, no ambient light."""
    return {"render": {"width": 20, "height": 10, "mode": "exact"},
            "camera": {"projection": "orthographic", "eye": [0.0, 0.0, 5.0],
                       "target": [0.0, 0.0, 0.0], "height": 1.0},
            "light": [{"type": "directional", "direction": [0.0, 0.0, -1.0], "spectrum": "D65",
                       "intensity": 1.0, "shadows": False}],
            "object": [{"mesh": mesh, **object_keys}]}


TWO_QUADS_OBJ = """mtllib two.mtl
v -1 -0.5 0
v 0 -0.5 0
v 0 0.5 0
v -1 0.5 0
v 0 -0.5 0
v 1 -0.5 0
v 1 0.5 0
v 0 0.5 0
usemtl brick
f 1 2 3 4
usemtl teal
f 5 6 7 8
"""
TWO_QUADS_MTL = """# as Blender writes it: linear RGB
newmtl brick
Ns 10.0
Ka 0.1 0.05 0.02
Kd 0.6 0.2 0.1
Ks 0.0 0.0 0.0
newmtl teal
Kd 0.05 0.4 0.35
Ks 0.25 0.25 0.25
Ns 40
"""


def two_quads(tmp_path, mtl=TWO_QUADS_MTL):
    (tmp_path / "two.obj").write_text(TWO_QUADS_OBJ)
    (tmp_path / "two.mtl").write_text(mtl)
    return tmp_path / "two.obj"


def test_mtl_values_become_material_tables(tmp_path):
    asset = load_asset(two_quads(tmp_path))
    assert sorted(p.material for p in asset.parts) == ["brick", "teal"]
    assert asset.materials["brick"] == {"kd": {"rgb": [0.6, 0.2, 0.1]}, "ka": {"rgb": [0.1, 0.05, 0.02]},
                                        "ks": {"rgb": [0.0, 0.0, 0.0]}, "shininess": 10.0}
    assert asset.materials["teal"]["ka"] == {"rgb": [0.05, 0.4, 0.35]}  # ka defaults to kd
    # dissolve: d scales the surface and lets 1 - d through
    table = mtl_material({"kd": ["0.5"], "d": ["0.25"]}, tmp_path / "x.mtl", "x")
    assert table["kd"] == {"rgb": [0.125] * 3} and table["kt"] == 0.75
    assert mtl_material({"tr": ["0.25"]}, tmp_path / "x.mtl", "x")["kt"] == 0.25


def test_obj_with_mtl_renders_its_materials(tmp_path):
    scene = scene_from_dict(head_on(str(two_quads(tmp_path))), base_dir=tmp_path)
    assert len(scene.objects) == 2
    r = render(scene)
    assert r.mask.all()
    brick = colour_xyz(uplift([0.6, 0.2, 0.1]), "D65")
    teal = colour_xyz(uplift([0.05, 0.4, 0.35]), "D65") + colour_xyz(uplift([0.25] * 3), "D65")
    np.testing.assert_allclose(r.xyz[:, :10].reshape(-1, 3), np.broadcast_to(brick, (100, 3)),
                               rtol=RTOL)
    np.testing.assert_allclose(r.xyz[:, 10:].reshape(-1, 3), np.broadcast_to(teal, (100, 3)),
                               rtol=RTOL)


def test_a_scene_material_replaces_the_file_materials(tmp_path):
    data = head_on(str(two_quads(tmp_path)), material="grey")
    data["material"] = {"grey": {"kd": 0.5, "ks": 0.0}}
    scene = scene_from_dict(data, base_dir=tmp_path)
    assert len(scene.objects) == 1 and scene.objects[0].mesh.polygons.tolist() == [0, 0, 1, 1]
    np.testing.assert_allclose(render(scene).xyz[5, 5], 0.5 * white_xyz("D65"), rtol=RTOL)


def glb_two_quads(path, factors):
    """A GLB of the two quads, each with a PBR material (trimesh's exporter)."""
    from trimesh.visual.material import PBRMaterial

    geoms = []
    for k, (base, metallic, roughness) in enumerate(factors):
        x0 = -1.0 + k
        quad = trimesh.Trimesh([[x0, -0.5, 0], [x0 + 1, -0.5, 0], [x0 + 1, 0.5, 0], [x0, 0.5, 0]],
                               [[0, 1, 2], [0, 2, 3]], process=False)
        quad.visual = trimesh.visual.TextureVisuals(material=PBRMaterial(
            name=f"m{k}", baseColorFactor=base, metallicFactor=metallic,
            roughnessFactor=roughness))
        geoms.append(quad)
    trimesh.Scene(geoms).export(path)
    return path


def test_glb_renders_its_materials(tmp_path):
    path = glb_two_quads(tmp_path / "two.glb", [([0.8, 0.3, 0.1, 1.0], 0.0, 1.0),
                                                ([0.2, 0.5, 0.9, 1.0], 0.25, 0.5)])
    from engine.mesh_files import read_gltf_json

    written = [m["pbrMetallicRoughness"] for m in read_gltf_json(str(path))["materials"]]
    scene = scene_from_dict(head_on(str(path)), base_dir=tmp_path)
    r = render(scene)
    assert r.mask.all()
    for columns, pbr in zip((slice(0, 10), slice(10, 20)), written):
        b = np.asarray(pbr["baseColorFactor"][:3])  # as written: trimesh rounds to 8 bits
        m = pbr["metallicFactor"]
        kd, ks = (1 - m) * b, 0.04 * (1 - m) + m * b
        # head-on light and viewer: N·L = N·H = 1, whatever the shininess
        expected = colour_xyz(uplift(kd), "D65") + colour_xyz(uplift(ks), "D65")
        np.testing.assert_allclose(r.xyz[:, columns].reshape(-1, 3),
                                   np.broadcast_to(expected, (100, 3)), rtol=RTOL)


def test_gltf_material_mapping():
    t = gltf_material({"pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.4, 0.3, 1.0],
                                                "metallicFactor": 0.5, "roughnessFactor": 0.5}},
                      {}, None, "x")
    np.testing.assert_allclose(t["kd"]["rgb"], [0.25, 0.2, 0.15])
    np.testing.assert_allclose(t["ks"]["rgb"], [0.27, 0.22, 0.17])
    assert t["shininess"] == pytest.approx(2 / 0.5 ** 4 - 2) and t["specular"] == "blinn"
    # glTF's defaults: metallic 1, roughness 1 (a rough metal: no diffuse)
    d = gltf_material({}, {}, None, "x")
    assert d["kd"] == {"rgb": [0.0, 0.0, 0.0]} and d["ks"] == {"rgb": [1.0, 1.0, 1.0]}
    assert d["shininess"] == 0.0
    assert gltf_material({"pbrMetallicRoughness": {"roughnessFactor": 0.0}}, {}, None,
                         "x")["shininess"] == 10000.0
    blend = gltf_material({"alphaMode": "BLEND", "pbrMetallicRoughness": {
        "baseColorFactor": [1, 1, 1, 0.25], "metallicFactor": 0}}, {}, None, "x")
    assert blend["kt"] == 0.75 and blend["kd"] == {"rgb": [0.25] * 3}


def gltf_quad_with_camera_and_light(path, camera_node, light):
    """A glTF (JSON, buffer as a data URI) of the square −1..1 in z = 0 facing +z, with a
    camera node and a KHR_lights_punctual light node."""
    positions = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=np.float32)
    indices = np.array([0, 1, 2, 0, 2, 3], dtype=np.uint32)
    blob = positions.tobytes() + indices.tobytes()
    doc = {
        "asset": {"version": "2.0"}, "scene": 0,
        "scenes": [{"nodes": [0, 1, 2]}],
        "nodes": [{"mesh": 0}, camera_node,
                  {"translation": [0, 0, 2], "extensions": {"KHR_lights_punctual": {"light": 0}}}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1, "material": 0}]}],
        "materials": [{"name": "white", "pbrMetallicRoughness": {
            "baseColorFactor": [1, 1, 1, 1], "metallicFactor": 0.0, "roughnessFactor": 1.0}}],
        "cameras": [{"type": "perspective", "perspective": {"yfov": 0.6, "aspectRatio": 1.5,
                                                             "znear": 0.1}}],
        "extensions": {"KHR_lights_punctual": {"lights": [light]}},
        "extensionsUsed": ["KHR_lights_punctual"],
        "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64,"
                     + base64.b64encode(blob).decode()}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48},
                        {"buffer": 0, "byteOffset": 48, "byteLength": 24}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                       "min": [-1, -1, 0], "max": [1, 1, 0]},
                      {"bufferView": 1, "componentType": 5125, "count": 6, "type": "SCALAR"}],
    }
    path.write_text(json.dumps(doc))
    return path


def test_gltf_camera_and_lights_are_used(tmp_path):
    # camera 4 units up +z, turned 90° about z (its up is −x); a spot light at z = 2
    s = np.sin(np.pi / 4)
    camera_node = {"camera": 0, "translation": [0.1, 0.0, 4.0], "rotation": [0.0, 0.0, s, s]}
    light = {"type": "spot", "color": [1.0, 1.0, 1.0], "intensity": 3.0,
             "spot": {"innerConeAngle": 0.2, "outerConeAngle": 0.5}}
    path = gltf_quad_with_camera_and_light(tmp_path / "quad.gltf", camera_node, light)
    scene = mesh_file_scene(str(path))
    cam = scene.camera
    np.testing.assert_allclose(cam.eye, [0.1, 0.0, 4.0])
    np.testing.assert_allclose(np.asarray(cam.target) - cam.eye, [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(cam.up, [-1, 0, 0], atol=1e-12)
    assert cam.fov == pytest.approx(np.degrees(0.6))
    assert (scene.render.width, scene.render.height) == (720, 480)
    (spot,) = scene.lights
    assert spot.type == "spot" and spot.intensity == 3.0
    np.testing.assert_allclose(spot.position, [0, 0, 2])
    np.testing.assert_allclose(spot.direction, [0, 0, -1], atol=1e-12)
    assert spot.cone == pytest.approx(np.degrees(0.5))
    assert spot.falloff == pytest.approx(np.degrees(0.3))
    assert tuple(spot.attenuation) == (0.0, 0.0, 1.0)
    # the point under the light, head-on at distance 2: 1/d² = 1/4 of the intensity, kd = 1,
    # plus the dielectric specular 0.04 (roughness 1: exponent 0), ambient 0.1 × kd
    r = render(scene, width=36, height=24, mode="exact")
    centre = r.xyz[12, 18]  # the camera looks at (0.1, 0, 0); pixel (12, 18) is beside it
    assert r.mask[12, 18]
    y = r.xyz[..., 1][r.mask]
    assert y.max() == pytest.approx(3.0 / 4 * 1.04 + 0.1, rel=2e-2) and centre[1] > 0.5


def test_a_mesh_file_without_camera_is_framed_and_lit_by_the_rig(tmp_path):
    box = trimesh.creation.box(extents=[2.0, 1.0, 0.5])
    box.apply_translation([10.0, 3.0, -2.0])
    box.export(tmp_path / "box.stl")
    scene = mesh_file_scene(str(tmp_path / "box.stl"))
    np.testing.assert_allclose(scene.camera.target, [10.0, 3.0, -2.0])
    # every corner of the box inside the vertical and horizontal field of view
    eye = np.asarray(scene.camera.eye)
    forward = np.asarray(scene.camera.target) - eye
    forward /= np.linalg.norm(forward)
    for corner in box.vertices:
        d = corner - eye
        assert np.degrees(np.arccos(d @ forward / np.linalg.norm(d))) < FRAMING_FOV / 2
    assert [l.name for l in scene.lights] == ["key", "fill"]
    assert all(l.spectrum.label == "D65" for l in scene.lights)
    assert [l.shadows for l in scene.lights] == [True, False]
    assert scene.ambient.intensity == pytest.approx(0.1)
    assert scene.objects[0].material == "default"  # no materials in STL: the neutral grey
    lit = mesh_file_scene(str(tmp_path / "box.stl"), light="A")
    assert all(l.spectrum.label == "A" for l in lit.lights) and lit.ambient.spectrum.label == "A"


def test_cli_renders_and_describes_a_mesh_file(tmp_path, capsys):
    path = glb_two_quads(tmp_path / "two.glb", [([0.8, 0.3, 0.1, 1.0], 0.0, 1.0),
                                                ([0.2, 0.5, 0.9, 1.0], 0.25, 0.5)])
    out = tmp_path / "out.png"
    assert main(["render", str(path), "-o", str(out), "--width", "32", "--height", "24",
                 "-q"]) == 0
    from PIL import Image

    image = np.asarray(Image.open(out))
    assert image.shape == (24, 32, 3) and image.max() > 0
    capsys.readouterr()
    assert main(["info", str(path)]) == 0
    text = capsys.readouterr().out
    assert "mesh file" in text and "material  m0" in text and "2 polygons, 2 triangles" in text
    assert "scene " in text and "light     key" in text


def test_info_counts_polygons_of_a_scene(tmp_path, capsys):
    (tmp_path / "s.toml").write_text('[[object]]\nmesh = "box"\n')
    assert main(["info", str(tmp_path / "s.toml")]) == 0
    assert "6 polygons, 12 triangles" in capsys.readouterr().out


def test_obj_uvs_kept_with_v_up(tmp_path):
    path = tmp_path / "uv.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
                    "f 1/1 2/2 3/3 4/4\n")
    from engine.meshes import build_mesh, load_mesh_file

    mesh = build_mesh(load_mesh_file(path))
    np.testing.assert_array_equal(mesh.uvs, mesh.vertices[:, :2])  # vt as written, v up


def test_glb_uvs_are_flipped_to_v_up(tmp_path):
    # glTF's TEXCOORD_0 has v = 0 at the image's top row; Mesh.uvs the bottom row
    quad = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]],
                           process=False)
    quad.visual = trimesh.visual.TextureVisuals(uv=quad.vertices[:, :2].copy())
    quad.export(tmp_path / "uv.glb")
    from engine.meshes import build_mesh, load_mesh_file

    mesh = build_mesh(load_mesh_file(tmp_path / "uv.glb", process=False))
    np.testing.assert_allclose(mesh.uvs, mesh.vertices[:, :2], atol=1e-7)


def test_primitive_plane_uvs():
    from engine.meshes import build_mesh, make_primitive

    mesh = build_mesh(make_primitive("plane", {"size": 2.0, "subdivisions": 4}))
    np.testing.assert_allclose(mesh.uvs[:, 0], (mesh.vertices[:, 0] + 1) / 2)
    np.testing.assert_allclose(mesh.uvs[:, 1], (1 - mesh.vertices[:, 2]) / 2)


# ------------------------------------------------------------------ textures (engine.textures)


def textured_obj(tmp_path, with_uvs=True):
    from PIL import Image

    Image.fromarray(np.array([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 255]]],
                             dtype=np.uint8)).save(tmp_path / "tex.png")
    uv = "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n" if with_uvs else ""
    face = "f 1/1 2/2 3/3 4/4\n" if with_uvs else "f 1 2 3 4\n"
    (tmp_path / "t.obj").write_text("mtllib t.mtl\nv -1 -0.5 0\nv 1 -0.5 0\nv 1 0.5 0\nv -1 0.5 0\n"
                                    + uv + "usemtl tex\n" + face)
    (tmp_path / "t.mtl").write_text("newmtl tex\nKd 0.8 0.8 0.8\nmap_Kd tex.png\n")
    return tmp_path / "t.obj"


def test_map_kd_becomes_a_texture_reference(tmp_path):
    asset = load_asset(textured_obj(tmp_path))
    assert asset.materials["tex"]["kd"] == {"texture": str(tmp_path / "tex.png")}
    assert asset.textured == {"tex"}


def test_textured_obj_renders_its_image(tmp_path):
    pytest.importorskip("engine.textures")
    scene = scene_from_dict(head_on(str(textured_obj(tmp_path))), base_dir=tmp_path)
    r = render(scene)
    # the 2×2 image's texels in the four quadrants, upright (v up): red, green over blue,
    # white; at each quadrant's centre the texel's own channel leads (bilinear filtering
    # mixes in at most 10 % of the neighbours there)
    for (row, col), channel in zip(((2, 5), (2, 15), (7, 5)), (0, 1, 2)):
        assert r.rgb[row, col].argmax() == channel, (row, col, r.rgb[row, col])
    assert r.rgb[7, 15].min() > 0.8 * r.rgb[7, 15].max()  # white


def uniform_png(path, srgb8):
    from PIL import Image

    Image.fromarray(np.full((4, 4, 3), srgb8, dtype=np.uint8)).save(path)
    return colour.cctf_decoding(np.asarray(srgb8) / 255.0, function="sRGB")  # linear RGB


def test_map_kd_is_decoded_from_srgb(tmp_path):
    pytest.importorskip("engine.textures")
    path = textured_obj(tmp_path)
    linear = uniform_png(tmp_path / "tex.png", [200, 120, 40])  # in place of the 2×2 image
    r = render(scene_from_dict(head_on(str(path)), base_dir=tmp_path))
    expected = colour_xyz(uplift(linear), "D65")  # map_Kd replaces Kd 0.8; no Ks
    np.testing.assert_allclose(r.xyz.reshape(-1, 3), np.broadcast_to(expected, (200, 3)),
                               rtol=1e-4)


@pytest.mark.parametrize("stored", ["file", "data URI"])
def test_gltf_base_colour_texture_times_factor(tmp_path, stored):
    pytest.importorskip("engine.textures")
    linear = uniform_png(tmp_path / "paint.png", [90, 160, 220])
    image = {"uri": "paint.png"}
    if stored == "data URI":
        image = {"uri": "data:image/png;base64,"
                 + base64.b64encode((tmp_path / "paint.png").read_bytes()).decode()}
        (tmp_path / "paint.png").unlink()
    factor = np.array([0.5, 0.8, 1.0])
    positions = np.array([[-1, -0.5, 0], [1, -0.5, 0], [1, 0.5, 0], [-1, 0.5, 0]], np.float32)
    uvs = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)  # glTF: v down
    indices = np.array([0, 1, 2, 0, 2, 3], np.uint32)
    blob = positions.tobytes() + uvs.tobytes() + indices.tobytes()
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
           "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1},
                                       "indices": 2, "material": 0}]}],
           "materials": [{"name": "paint", "pbrMetallicRoughness": {
               "baseColorFactor": [*factor.tolist(), 1.0], "baseColorTexture": {"index": 0},
               "metallicFactor": 0.0, "roughnessFactor": 1.0}}],
           "textures": [{"source": 0}], "images": [image],
           "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64,"
                        + base64.b64encode(blob).decode()}],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48},
                           {"buffer": 0, "byteOffset": 48, "byteLength": 32},
                           {"buffer": 0, "byteOffset": 80, "byteLength": 24}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                          "min": [-1, -0.5, 0], "max": [1, 0.5, 0]},
                         {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
                         {"bufferView": 2, "componentType": 5125, "count": 6, "type": "SCALAR"}]}
    (tmp_path / "paint.gltf").write_text(json.dumps(doc))
    r = render(scene_from_dict(head_on(str(tmp_path / "paint.gltf")), base_dir=tmp_path))
    # kd = factor × texture (linear), ks = 0.04 (head-on: exponent irrelevant)
    expected = colour_xyz(uplift(factor * linear), "D65") + colour_xyz(uplift([0.04] * 3), "D65")
    np.testing.assert_allclose(r.xyz.reshape(-1, 3), np.broadcast_to(expected, (200, 3)),
                               rtol=1e-4)


@pytest.mark.parametrize("mtl, fragment", [
    ("newmtl tex\nmap_Kd gone.png\n", "texture file not found"),
    ("newmtl tex\nmap_Kd tex.tga\n", "unsupported image format '.tga'"),
    ("newmtl tex\nKd 0.5 red 0.1\n", "expected 3 non-negative numbers"),
    ("newmtl tex\nd 1.5\n", "from 0 to 1"),
])
def test_bad_mtl_values(tmp_path, mtl, fragment):
    path = textured_obj(tmp_path)
    (tmp_path / "tex.tga").write_bytes(b"x")
    (tmp_path / "t.mtl").write_text(mtl)
    with pytest.raises(SceneError, match="t.mtl: material 'tex'") as e:
        load_asset(path, where="scene.toml: object[0].mesh")
    assert fragment in str(e.value) and str(e.value).startswith("scene.toml: object[0].mesh: ")


def test_texture_without_uvs(tmp_path):
    with pytest.raises(SceneError, match="material 'tex' has an image texture but its geometry "
                                         "has no texture coordinates"):
        load_asset(textured_obj(tmp_path, with_uvs=False))


def test_missing_mtl_file(tmp_path):
    path = two_quads(tmp_path)
    (tmp_path / "two.mtl").unlink()
    with pytest.raises(SceneError, match="material library 'two.mtl', which is not there"):
        load_asset(path)
    assert load_asset(path, materials=False).parts[0].material is None


FOUR_TEXELS = np.array([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 255]]], np.uint8)


def trimesh_textured_glb(path, pixels):
    """The −1..1 × −0.5..0.5 quad of :func:`head_on` with the 8-bit image ``pixels`` (H, W, 3)
    as its baseColorTexture, exported by trimesh as a GLB (the image embedded as PNG in the
    binary buffer; metallic 0, roughness 1)."""
    from PIL import Image
    from trimesh.visual.material import PBRMaterial

    quad = trimesh.Trimesh([[-1, -0.5, 0], [1, -0.5, 0], [1, 0.5, 0], [-1, 0.5, 0]],
                           [[0, 1, 2], [0, 2, 3]], process=False)
    quad.visual = trimesh.visual.TextureVisuals(
        uv=np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]),
        material=PBRMaterial(name="painted", baseColorTexture=Image.fromarray(pixels),
                             metallicFactor=0.0, roughnessFactor=1.0))
    quad.export(path, file_type="glb")
    return path


def test_glb_embedded_texture_is_read_from_the_file(tmp_path, capsys):
    path = trimesh_textured_glb(tmp_path / "tex.glb", FOUR_TEXELS)
    from engine.mesh_files import read_gltf_json

    document = read_gltf_json(str(path))
    assert "uri" not in document["images"][0] and "bufferView" in document["images"][0]
    asset = load_asset(path)
    kd = asset.materials["painted"]["kd"]
    assert kd["texture"] == str(path) and kd["image"] == 0
    assert asset.textured == {"painted"}
    assert main(["info", str(path)]) == 0
    text = capsys.readouterr().out
    assert f"kd texture {path} image 0 × [1.0, 1.0, 1.0]" in text
    assert f"kd texture:{path}#image=0" in text


def test_glb_embedded_texture_renders_like_the_image_file(tmp_path):
    """The GLB's material, once as the file gives it (image inside the GLB) and once with the
    same pixels written by Pillow as a PNG file: the renders are identical."""
    from PIL import Image

    path = trimesh_textured_glb(tmp_path / "tex.glb", FOUR_TEXELS)
    embedded = render(scene_from_dict(head_on(str(path)), base_dir=tmp_path))
    Image.fromarray(FOUR_TEXELS).save(tmp_path / "tex.png")
    table = dict(load_asset(path).materials["painted"])
    external = {k: v for k, v in table["kd"].items() if k != "image"}
    table["kd"] = table["ka"] = {**external, "texture": "tex.png"}
    scene = head_on(str(path), material="m")
    scene["material"] = {"m": table}
    separate = render(scene_from_dict(scene, base_dir=tmp_path))
    np.testing.assert_array_equal(embedded.xyz, separate.xyz)
    np.testing.assert_array_equal(embedded.rgb, separate.rgb)
    for (row, col), channel in zip(((2, 5), (2, 15), (7, 5)), (0, 1, 2)):  # upright, v up
        assert embedded.rgb[row, col].argmax() == channel, (row, col, embedded.rgb[row, col])


def test_glb_embedded_texture_is_decoded_from_srgb(tmp_path):
    srgb8 = [200, 120, 40]
    path = trimesh_textured_glb(tmp_path / "tex.glb", np.full((4, 4, 3), srgb8, np.uint8))
    from engine.mesh_files import read_gltf_json

    pbr = read_gltf_json(str(path))["materials"][0]["pbrMetallicRoughness"]
    factor = np.asarray(pbr.get("baseColorFactor", [1.0, 1.0, 1.0, 1.0])[:3])
    linear = colour.cctf_decoding(np.asarray(srgb8) / 255.0, function="sRGB")
    r = render(scene_from_dict(head_on(str(path)), base_dir=tmp_path))
    # kd = factor × texture (linear), ks = 0.04 (head-on: exponent irrelevant)
    expected = colour_xyz(uplift(factor * linear), "D65") + colour_xyz(uplift([0.04] * 3), "D65")
    np.testing.assert_allclose(r.xyz.reshape(-1, 3), np.broadcast_to(expected, (200, 3)),
                               rtol=1e-4)


@pytest.mark.parametrize("name, params", [
    ("sphere", {"subdivisions": 2}), ("box", {"extents": [2.0, 1.0, 0.5]}),
    ("cylinder", {"sections": 12, "height": 3.0}),
    ("torus", {"major_sections": 12, "minor_sections": 8})])
def test_primitive_uvs_split_seams_without_changing_the_surface(name, params):
    from engine.meshes import UVS, WELD, build_mesh, make_primitive

    plain, split = make_primitive(name, params), make_primitive(name, params, uvs=True)
    assert UVS not in plain.vertex_attributes
    a, b = build_mesh(plain), build_mesh(split)
    weld = split.vertex_attributes[WELD]
    np.testing.assert_array_equal(b.vertices, a.vertices[weld])
    np.testing.assert_array_equal(b.vertices[b.faces], a.vertices[a.faces])
    np.testing.assert_array_equal(b.vertex_normals, a.vertex_normals[weld])  # no shading seam
    assert a.closed and b.closed
    np.testing.assert_array_equal(a.polygons if a.polygons is not None else [],
                                  b.polygons if b.polygons is not None else [])
    uv, v3 = b.uvs[b.faces], b.vertices[b.faces]
    # within a face the image is continuous: no face spans the seam backwards
    assert np.ptp(uv, axis=1).max() <= 1.0
    x, y, z = v3[..., 0], v3[..., 1], v3[..., 2]
    around = 0.5 + np.arctan2(x, z) / (2 * np.pi)
    ring = np.hypot(x, z)
    if name == "sphere":
        np.testing.assert_allclose(uv[..., 1], 0.5 + np.arcsin(y / np.linalg.norm(v3, axis=-1)) / np.pi)
        off = ring > 1e-9
        assert np.allclose(np.mod(uv[..., 0][off] - around[off] + 0.5, 1.0), 0.5)
    elif name == "box":
        front = b.face_normals[:, 2] > 0.5  # +z side: u = (x + 1) / 2, v = (y + 0.5) / 1
        np.testing.assert_allclose(uv[front, :, 0], (x[front] + 1) / 2)
        np.testing.assert_allclose(uv[front, :, 1], y[front] + 0.5)
        assert set(np.unique(uv)) == {0.0, 1.0}
    elif name == "cylinder":
        side = np.abs(b.face_normals[:, 1]) < 0.5
        np.testing.assert_allclose(uv[side, :, 1], (y[side] + 1.5) / 3.0)
        assert np.allclose(np.mod(uv[side, :, 0] - around[side] + 0.5, 1.0), 0.5)
        top = b.face_normals[:, 1] > 0.5
        np.testing.assert_allclose(uv[top, :, 1], (1 - z[top]) / 2)
    else:
        assert np.allclose(np.mod(uv[..., 0] - around + 0.5, 1.0), 0.5)
        psi = np.arctan2(y, ring - 1.0)
        assert np.allclose(np.mod(uv[..., 1] - (0.5 + psi / (2 * np.pi)) + 0.5, 1.0), 0.5)


def test_split_primitive_renders_the_same_image():
    from engine.meshes import build_mesh, make_primitive

    data = head_on("sphere", params={"subdivisions": 2})
    data["render"].update(width=24, height=24, mode="spectral")
    data["camera"]["height"] = 2.5
    data["light"][0]["direction"] = [0.3, -0.4, -1.0]
    scene = scene_from_dict(data)
    plain = render(scene)
    scene.objects[0].mesh = build_mesh(make_primitive("sphere", {"subdivisions": 2}, uvs=True))
    assert scene.objects[0].mesh.uvs is not None
    np.testing.assert_array_equal(plain.xyz, render(scene).xyz)


def test_demo_easel_asset():
    from pathlib import Path

    folder = Path(__file__).resolve().parents[1] / "data" / "meshes"
    asset = load_asset(folder / "easel.obj")
    assert sorted(p.material for p in asset.parts) == ["canvas", "wood"]
    assert asset.materials["canvas"]["kd"] == {"texture": str(folder / "easel_painting.png")}
    assert asset.materials["wood"]["kd"] == {"rgb": [0.3, 0.15, 0.06]}
    from engine.meshes import build_mesh

    parts = {p.material: build_mesh(p.mesh) for p in asset.parts}
    np.testing.assert_array_equal(parts["canvas"].uvs[:, 0] > 0.5, parts["canvas"].vertices[:, 0] > 0)
    assert parts["wood"].polygons.max() + 1 == 30  # five boxes of six quads
    from PIL import Image

    assert Image.open(folder / "easel_painting.png").size == (160, 120)


def test_ply_uvs(tmp_path):
    quad = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]],
                           process=False)
    quad.visual = trimesh.visual.TextureVisuals(uv=quad.vertices[:, :2].copy())
    quad.export(tmp_path / "uv.ply", encoding="ascii")  # vertex properties s, t
    from engine.meshes import build_mesh, load_mesh_file

    mesh = build_mesh(load_mesh_file(tmp_path / "uv.ply", process=False))
    np.testing.assert_array_equal(mesh.uvs, mesh.vertices[:, :2])


def test_gltf_parts_keep_their_node_transforms_and_materials(tmp_path):
    from trimesh.visual.material import PBRMaterial

    scene = trimesh.Scene()
    for k, shift in enumerate(([3.0, 0.0, 0.0], [0.0, -2.0, 1.0])):
        box = trimesh.creation.box()
        box.visual = trimesh.visual.TextureVisuals(material=PBRMaterial(
            name=f"m{k}", baseColorFactor=[0.2 * (k + 1), 0.5, 0.5, 1.0], metallicFactor=0.0))
        turn = trimesh.transformations.rotation_matrix(np.pi / 2, [0, 0, 1])
        turn[:3, 3] = shift
        scene.add_geometry(box, node_name=f"n{k}", transform=turn)
    scene.export(tmp_path / "two.glb")
    asset = load_asset(tmp_path / "two.glb")
    by_material = {p.material: p.mesh for p in asset.parts}
    assert sorted(by_material) == ["m0", "m1"]
    np.testing.assert_allclose(by_material["m0"].bounds.mean(axis=0), [3.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(by_material["m1"].bounds.mean(axis=0), [0.0, -2.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(asset.materials["m1"]["kd"]["rgb"][0], 0.4, atol=0.5 / 255)


def test_gltf_texture_reference_and_bad_factors(tmp_path):
    (tmp_path / "wood.png").write_bytes(b"\x89PNG")  # only its name and presence are checked here
    document = {"textures": [{"source": 0}], "images": [{"uri": "wood.png"}]}
    table = gltf_material({"pbrMetallicRoughness": {"baseColorTexture": {"index": 0},
                                                    "baseColorFactor": [0.5, 1, 1, 1],
                                                    "metallicFactor": 0.0}},
                          document, tmp_path / "m.gltf", "x")
    assert table["kd"] == {"texture": str(tmp_path / "wood.png"), "tint": [0.5, 1.0, 1.0]}
    assert table["ka"] == table["kd"]
    inside = {"textures": [{"source": 1}], "images": [{"uri": "wood.png"}, {"bufferView": 0}]}
    table = gltf_material({"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}},
                          inside, tmp_path / "m.glb", "x")
    assert table["kd"] == {"texture": str(tmp_path / "m.glb"), "image": 1, "tint": [0.0] * 3}
    with pytest.raises(SceneError, match=r"x: baseColorFactor \[1, 1\]: expected 4 non-negative"):
        gltf_material({"pbrMetallicRoughness": {"baseColorFactor": [1, 1]}}, {}, None, "x")
    with pytest.raises(SceneError, match="must lie in"):
        gltf_material({"pbrMetallicRoughness": {"metallicFactor": 2.0}}, {}, None, "x")
    with pytest.raises(SceneError, match="names no image"):
        gltf_material({"pbrMetallicRoughness": {"baseColorTexture": {"index": 3}}}, document,
                      tmp_path / "m.gltf", "x")
