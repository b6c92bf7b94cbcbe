"""Mesh files with their materials, cameras and lights: what a scene object or a direct render
of a file (``spectrashade render model.glb``) takes from the file.

The file's geometries keep their materials (OBJ + MTL, glTF): :func:`load_asset` returns one
:class:`AssetPart` per (geometry, material) and the materials as scene-file material tables
(``{"kd": {"rgb": [r, g, b]}, ...}``), which the scene reader checks like its own
(docs/scene-format.md, "Materials from mesh files", states the mappings). glTF cameras and
KHR_lights_punctual lights become ``[camera]`` and ``[[light]]`` tables.

Colours in mesh files are linear RGB (MTL as Blender writes it, glTF by its specification),
the same as the scene format's ``{ rgb = [...] }``; image textures are sRGB-encoded and are
referenced as ``{ texture = "<path>", tint = [r, g, b] }`` (tint: a linear RGB multiplier);
an image stored inside a glTF / GLB file as ``{ texture = "<the file>", image = <index>, ... }``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from .errors import SceneError
from .mesh_files import file_polygons, obj_material_library, read_gltf_json, read_mtl
from .meshes import UVS, assemble_parts, load_mesh_parts

__all__ = ["AssetPart", "MeshAsset", "TEXTURE_EXTENSIONS", "gltf_material", "load_asset",
           "mtl_material"]

TEXTURE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".exr")
"""Image formats a texture of a mesh file may have: sRGB-encoded PNG and JPEG, linear EXR
(the formats of the scene format's ``{ texture = ... }``)."""

GLTF_DIELECTRIC_F0 = 0.04
"""Specular reflectance at normal incidence of glTF's non-metals (glTF 2.0, Appendix B)."""
MAX_SHININESS = 10000.0
"""The Phong exponent a glTF roughness of 0 (a mirror) is held to."""


def _fail(where: str, message: str) -> SceneError:
    return SceneError(f"{where}: {message}" if where else message)


@dataclass
class AssetPart:
    """One geometry of a mesh file with one material: ``mesh`` in the file's space (glTF node
    transforms applied; file normals, UVs and polygons kept as
    :func:`engine.meshes.load_mesh_file` keeps them) and ``material``, the key of its
    material in :attr:`MeshAsset.materials`, or None (the file gives it none)."""

    mesh: trimesh.Trimesh
    material: str | None


@dataclass
class MeshAsset:
    """What :func:`load_asset` found in a mesh file.

    Attributes:
        path: the file.
        parts: its geometries, each with one material (or none).
        materials: the file's materials used by the parts, name → scene material table.
        textured: names of the materials whose kd is an image texture.
        cameras: glTF cameras as ``[camera]`` tables (eye, target, up, fov or height,
            projection; ``aspect``, width / height, when the file gives one), in node order.
        lights: KHR_lights_punctual lights as ``[[light]]`` tables.
    """

    path: str
    parts: list[AssetPart]
    materials: dict[str, dict] = field(default_factory=dict)
    textured: set[str] = field(default_factory=set)
    cameras: list[dict] = field(default_factory=list)
    lights: list[dict] = field(default_factory=list)


# ---------------------------------------------------------------------------------- loading


def load_asset(path: str | os.PathLike, *, process: bool = True, where: str = "",
               relative_to: str | os.PathLike | None = None, materials: bool = True) -> MeshAsset:
    """Read a mesh file with its materials (``materials=False``: geometry only), and for glTF
    its cameras and lights. Errors are SceneErrors starting with ``where``: those of
    :func:`engine.meshes.load_mesh_file`, a missing MTL file, a material value that is not a
    number, a missing texture image or one of a format not in :data:`TEXTURE_EXTENSIONS`,
    and a textured material on a geometry without UVs."""
    parts, name, ext = load_mesh_parts(path, process=process, where=where, relative_to=relative_to)
    polygons = file_polygons(name, ext)
    if not materials:
        return MeshAsset(name, [AssetPart(assemble_parts(parts, name, polygons, where), None)])
    if ext == ".obj":
        keys, tables = _obj_materials(name, parts, where)
    elif ext in (".glb", ".gltf"):
        keys, tables = _gltf_materials(name, parts, where)
    else:  # PLY and STL carry no materials the engine reads
        keys, tables = [None] * len(parts), {}
    asset = MeshAsset(name, [], tables)
    grouped: dict[str | None, list] = {}
    for key, part in zip(keys, parts):
        grouped.setdefault(key, []).append(part)
    order = list(tables)  # the file's order of its materials (trimesh reverses OBJ groups)
    for key, group in sorted(grouped.items(),
                             key=lambda kv: order.index(kv[0]) if kv[0] in order else len(order)):
        asset.parts.append(AssetPart(assemble_parts(group, name, polygons, where), key))
    asset.textured = {k for k, t in tables.items() if isinstance(t.get("kd"), dict)
                      and "texture" in t["kd"]}
    for part in asset.parts:
        if part.material in asset.textured and UVS not in part.mesh.vertex_attributes:
            raise _fail(where, f"mesh file '{name}': material '{part.material}' has an image "
                               f"texture but its geometry has no texture coordinates (OBJ 'vt', "
                               f"glTF TEXCOORD_0); expected UVs on every vertex, or a material "
                               f"without map_Kd / baseColorTexture")
    if ext in (".glb", ".gltf"):
        document = read_gltf_json(name, where)
        asset.cameras, asset.lights = gltf_cameras(document), gltf_lights(document)
    return asset


def _part_material(tm: trimesh.Trimesh):
    """The material trimesh gave a geometry (a SimpleMaterial or PBRMaterial), or None."""
    return getattr(tm.visual, "material", None) if tm.visual.kind == "texture" else None


# ---------------------------------------------------------------------------------- OBJ, MTL


def _obj_materials(name: str, parts, where: str) -> tuple[list[str | None], dict[str, dict]]:
    """Each part's MTL material name (trimesh splits an OBJ by ``usemtl``) and the tables of
    those materials (:func:`mtl_material`)."""
    library, used = obj_material_library(name)
    if library is None or not used:
        return [None] * len(parts), {}
    mtl_path = Path(name).parent / library
    if not mtl_path.is_file():
        raise _fail(where, f"mesh file '{name}' names the material library '{library}', which is "
                           f"not there ('{mtl_path}'); expected the .mtl file next to the OBJ, or "
                           f"a material for the object in the scene")
    records = read_mtl(mtl_path, where)
    keys: list[str | None] = []
    for _, tm in parts:
        material = _part_material(tm)
        key = getattr(material, "name", None)
        keys.append(key if key in records else None)
    tables = {k: mtl_material(records[k], mtl_path, f"{where}: {Path(mtl_path).name}: "
                                                     f"material '{k}'")
              for k in used if k in keys}  # in order of first use
    return keys, tables


def _numbers(words: list[str], count: int, what: str, where: str) -> list[float]:
    try:
        values = [float(w) for w in words[:count]]
    except ValueError:
        values = []
    if len(values) == 1 and count == 3:
        values *= 3  # "Kd 0.5" is grey
    if len(values) != count or not all(math.isfinite(v) and v >= 0 for v in values):
        expected = "a non-negative number" if count == 1 else f"{count} non-negative numbers"
        raise _fail(where, f"{what} {' '.join(words)!r}: expected {expected}")
    return values


def mtl_material(record: dict[str, list[str]], mtl_path: str | os.PathLike, where: str) -> dict:
    """A scene material table of one MTL material (``record``: :func:`read_mtl`'s words).

    Kd, Ka, Ks are linear RGB (as Blender writes them) → kd, ka, ks (ka defaults to kd, the
    scene format's rule); Ns → shininess; the opacity d (or 1 − Tr) scales kd, ka and ks and
    lets 1 − d through as a grey kt (dissolve: d × the surface + (1 − d) × what is behind it);
    map_Kd, an sRGB image relative to the MTL file, replaces Kd (as Blender's OBJ importer
    reads it) as ``{texture = path}`` (absolute), and Ka too unless the MTL gives one. Other keywords (illum, Ke, Ni, bump maps) are
    ignored."""
    colours = {}
    for key in ("kd", "ka", "ks"):
        if key in record:
            colours[key] = _numbers(record[key], 3, key.capitalize(), where)
    opacity = 1.0
    if "d" in record:
        opacity = _numbers(record["d"], 1, "d", where)[0]
    elif "tr" in record:
        opacity = 1.0 - _numbers(record["tr"], 1, "Tr", where)[0]
    if not 0.0 <= opacity <= 1.0:
        raise _fail(where, f"opacity d = {opacity:g}: expected a number from 0 to 1")
    kd = colours.get("kd", [0.8] * 3)
    table: dict = {"kd": {"rgb": [opacity * c for c in kd]},
                   "ka": {"rgb": [opacity * c for c in colours.get("ka", kd)]},
                   "ks": {"rgb": [opacity * c for c in colours.get("ks", [0.0] * 3)]}}
    if "ns" in record:
        table["shininess"] = _numbers(record["ns"], 1, "Ns", where)[0]
    if opacity < 1.0:
        table["kt"] = 1.0 - opacity
    if "map_kd" in record:
        if not record["map_kd"]:
            raise _fail(where, "map_Kd names no image; expected a file name")
        image = texture_path(Path(mtl_path).parent / record["map_kd"][-1], where)
        table["kd"] = {"texture": image} if opacity == 1.0 else {"texture": image,
                                                                 "tint": [opacity] * 3}
        if "ka" not in colours:
            table["ka"] = table["kd"]  # ka defaults to kd, the texture included
    return table


def texture_path(path: str | os.PathLike, where: str) -> str:
    """``path`` as a string, checked: it exists and its format is one of
    :data:`TEXTURE_EXTENSIONS`."""
    path = Path(path)
    if path.suffix.lower() not in TEXTURE_EXTENSIONS:
        raise _fail(where, f"texture '{path}' has the unsupported image format "
                           f"'{path.suffix or '(none)'}'; expected one of "
                           f"{', '.join(TEXTURE_EXTENSIONS)}")
    if not path.is_file():
        raise _fail(where, f"texture file not found: '{path.resolve()}'")
    return str(path.resolve())  # absolute: the scene reader resolves relative paths elsewhere


# ---------------------------------------------------------------------------------- glTF


def _gltf_materials(name: str, parts, where: str) -> tuple[list[str | None], dict[str, dict]]:
    """Each part's glTF material (by index, ``"<name or material N>"``) and their tables.

    trimesh keeps a part's material as a PBRMaterial with 8-bit colours; it is matched to the
    file's material of the same name and the same rounded base colour, whose exact values
    (:func:`gltf_material`) are used."""
    document = read_gltf_json(name, where)
    file_materials = document.get("materials", [])
    labels = [m.get("name") or f"material {i}" for i, m in enumerate(file_materials)]
    keys: list[str | None] = []
    for _, tm in parts:
        found = _part_material(tm)
        index = _gltf_material_index(found, file_materials) if found is not None else None
        keys.append(None if index is None else labels[index])
    tables = {}
    for i, label in enumerate(labels):
        if label in keys:
            tables[label] = gltf_material(file_materials[i], document, Path(name),
                                          f"{where}: {Path(name).name}: material '{label}'")
    return keys, tables


def _gltf_material_index(material, file_materials: list[dict]) -> int | None:
    name = getattr(material, "name", None)
    factor = getattr(material, "baseColorFactor", None)
    candidates = [i for i, m in enumerate(file_materials) if m.get("name") == name]
    if len(candidates) > 1 and factor is not None:
        def rounded(m):
            f = m.get("pbrMetallicRoughness", {}).get("baseColorFactor", [1, 1, 1, 1])
            return np.round(np.asarray(f, dtype=float) * 255).astype(int).tolist()
        candidates = [i for i in candidates if rounded(file_materials[i]) == list(factor)] or candidates
    return candidates[0] if candidates else None


def gltf_material(material: dict, document: dict, path: Path, where: str) -> dict:
    """A scene material table of one glTF material (glTF 2.0 §3.9, metallic-roughness).

    With base colour b (baseColorFactor, linear RGB), metallic m and roughness r (factors;
    glTF's defaults 1, 1, 1; their textures are not read):

    * kd = (1 − m) b, times baseColorTexture (sRGB) when there is one: ``{texture, tint}``,
      with ``image`` when the image is stored inside the file (:func:`_gltf_image`);
    * ks = 0.04 (1 − m) + m b, the specular colour at normal incidence of the glTF BRDF;
    * shininess = 2 / α² − 2 with α = r² (the Blinn-Phong exponent whose lobe matches a
      microfacet distribution of roughness α, Walter et al. 2007), at most
      :data:`MAX_SHININESS`, and specular = "blinn";
    * ka = kd (the texture included); alphaMode "BLEND" lets 1 − alpha through as a grey kt and scales the rest by
      alpha, as MTL's d.
    """
    pbr = material.get("pbrMetallicRoughness", {})
    base = _gltf_numbers(pbr.get("baseColorFactor", [1.0, 1.0, 1.0, 1.0]), 4,
                         "baseColorFactor", where)
    metallic = _gltf_numbers([pbr.get("metallicFactor", 1.0)], 1, "metallicFactor", where)[0]
    roughness = _gltf_numbers([pbr.get("roughnessFactor", 1.0)], 1, "roughnessFactor", where)[0]
    if metallic > 1 or roughness > 1 or base[3] > 1:
        raise _fail(where, "metallicFactor, roughnessFactor and the alpha of baseColorFactor "
                           "must lie in [0, 1]")
    alpha = base[3] if material.get("alphaMode") == "BLEND" else 1.0
    rgb = np.asarray(base[:3])
    kd = (1.0 - metallic) * rgb * alpha
    ks = (GLTF_DIELECTRIC_F0 * (1.0 - metallic) + metallic * rgb) * alpha
    a2 = roughness ** 4
    shininess = MAX_SHININESS if a2 <= 2.0 / (MAX_SHININESS + 2.0) else 2.0 / a2 - 2.0
    table: dict = {"kd": {"rgb": kd.tolist()}, "ka": {"rgb": kd.tolist()},
                   "ks": {"rgb": ks.tolist()}, "shininess": shininess, "specular": "blinn"}
    if alpha < 1.0:
        table["kt"] = 1.0 - alpha
    texture = pbr.get("baseColorTexture")
    if texture is not None:
        table["kd"] = table["ka"] = {**_gltf_image(texture, document, path, where),
                                     "tint": kd.tolist()}
    return table


def _gltf_numbers(values, count: int, what: str, where: str) -> list[float]:
    ok = (isinstance(values, list) and len(values) == count
          and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                  and v >= 0 for v in values))
    if not ok:
        raise _fail(where, f"{what} {values!r}: expected {count} non-negative numbers")
    return [float(v) for v in values]


def _gltf_image(texture: dict, document: dict, path: Path, where: str) -> dict:
    """The texture reference of a glTF texture: ``{"texture": <image file>}`` for an image
    with an external ``uri`` (relative to the glTF file), ``{"texture": <the glTF file>,
    "image": <index>}`` for one stored inside it (a ``bufferView``, as in a GLB, or a data
    URI), which :mod:`engine.textures` reads from the file. Paths are absolute."""
    try:
        source = document["textures"][texture["index"]]["source"]
        image = document["images"][source]
    except (KeyError, IndexError, TypeError):
        raise _fail(where, f"baseColorTexture {texture!r} names no image of the file") from None
    uri = image.get("uri")
    if isinstance(uri, str) and not uri.startswith("data:"):
        return {"texture": texture_path(path.parent / uri, where)}
    return {"texture": str(path.resolve()), "image": source}


def _node_matrix(node: dict) -> np.ndarray:
    """A glTF node's local (4, 4) matrix: ``matrix`` (column-major) or T · R · S."""
    if "matrix" in node:
        return np.asarray(node["matrix"], dtype=np.float64).reshape(4, 4).T
    x, y, z, w = node.get("rotation", [0.0, 0.0, 0.0, 1.0])
    rotation = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                         [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                         [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m = np.eye(4)
    m[:3, :3] = rotation @ np.diag(node.get("scale", [1.0, 1.0, 1.0]))
    m[:3, 3] = node.get("translation", [0.0, 0.0, 0.0])
    return m


def gltf_node_matrices(document: dict) -> dict[int, np.ndarray]:
    """Node index → its world (4, 4) matrix, over the default scene's node trees."""
    nodes = document.get("nodes", [])
    scenes = document.get("scenes", [])
    roots = scenes[document.get("scene", 0)].get("nodes", []) if scenes else range(len(nodes))
    out: dict[int, np.ndarray] = {}
    stack = [(int(i), np.eye(4)) for i in roots]
    while stack:
        i, parent = stack.pop()
        if i in out or not 0 <= i < len(nodes):
            continue
        out[i] = parent @ _node_matrix(nodes[i])
        stack.extend((int(c), out[i]) for c in nodes[i].get("children", []))
    return out


def _frame(matrix: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, forward (local −z) and up (local +y) of a node, unit vectors."""
    forward = -matrix[:3, 2]
    up = matrix[:3, 1]
    return matrix[:3, 3], forward / np.linalg.norm(forward), up / np.linalg.norm(up)


def gltf_cameras(document: dict) -> list[dict]:
    """The file's cameras placed by their nodes, as ``[camera]`` tables: perspective yfov
    (radians) → fov (degrees, vertical as the scene format's); orthographic ymag → height
    = 2 ymag; ``aspect`` from aspectRatio when given. The target is one unit ahead."""
    cameras = document.get("cameras", [])
    nodes = document.get("nodes", [])
    out = []
    for i, matrix in sorted(gltf_node_matrices(document).items()):
        c = nodes[i].get("camera")
        if c is None or not 0 <= c < len(cameras):
            continue
        eye, forward, up = _frame(matrix)
        cam = cameras[c]
        table = {"eye": eye.tolist(), "target": (eye + forward).tolist(), "up": up.tolist()}
        if cam.get("type") == "orthographic":
            table.update(projection="orthographic",
                         height=2.0 * float(cam.get("orthographic", {}).get("ymag", 1.0)))
        else:
            p = cam.get("perspective", {})
            table.update(projection="perspective", fov=math.degrees(float(p.get("yfov", 0.8))))
            if "aspectRatio" in p:
                table["aspect"] = float(p["aspectRatio"])
        out.append(table)
    return out


def gltf_lights(document: dict) -> list[dict]:
    """The file's KHR_lights_punctual lights placed by their nodes, as ``[[light]]`` tables.

    Spectrum D65 for a white ``color``, else ``{rgb = color}`` (linear RGB); intensity as
    written (lux for a directional light, candela for point and spot lights, which fall off
    as 1/d², attenuation [0, 0, 1]); a spot's outerConeAngle → cone and outer − inner →
    falloff (degrees). Lights point along their node's −z."""
    lights = document.get("extensions", {}).get("KHR_lights_punctual", {}).get("lights", [])
    nodes = document.get("nodes", [])
    out = []
    for i, matrix in sorted(gltf_node_matrices(document).items()):
        ref = nodes[i].get("extensions", {}).get("KHR_lights_punctual", {}).get("light")
        if ref is None or not 0 <= ref < len(lights):
            continue
        light = lights[ref]
        position, forward, _ = _frame(matrix)
        colour = [float(c) for c in light.get("color", [1.0, 1.0, 1.0])]
        table: dict = {"type": light.get("type", "point"),
                       "spectrum": "D65" if colour == [1.0, 1.0, 1.0] else {"rgb": colour},
                       "intensity": float(light.get("intensity", 1.0)),
                       "name": light.get("name") or f"gltf light {ref}"}
        if table["type"] == "directional":
            table["direction"] = forward.tolist()
        else:
            table.update(position=position.tolist(), attenuation=[0.0, 0.0, 1.0])
        if table["type"] == "spot":
            spot = light.get("spot", {})
            outer = math.degrees(float(spot.get("outerConeAngle", math.pi / 4)))
            inner = math.degrees(float(spot.get("innerConeAngle", 0.0)))
            table.update(direction=forward.tolist(), cone=outer, falloff=max(outer - inner, 0.0))
        out.append(table)
    return out
