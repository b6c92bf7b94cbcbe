"""Bad input through the command line: exit status 2, one clear message, no traceback, and an
existing output file left byte for byte as it was.

Every case runs ``engine.cli.main([...])`` in-process (argparse's own errors arrive as
``SystemExit(2)``) on a small valid scene with one edit, and checks that stderr

* holds exactly one ``spectrashade: error:`` message and no ``Traceback`` (nor a Python warning),
* names the file (scene, mesh, CSV or output path), the key and what was expected,

and that an output file that existed before the run is unchanged and no temporary file is
left next to it. One case runs in a real subprocess to check the process's exit status.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import pytest

from engine.cli import main

BASE = textwrap.dedent("""\
    [render]
    width = 16
    height = 12
    samples = 31

    [camera]
    projection = "orthographic"
    eye = [0.0, 0.0, 5.0]
    target = [0.0, 0.0, 0.0]
    height = 2.0

    [[light]]
    type = "point"
    position = [1.0, 2.0, 3.0]
    attenuation = [1.0, 0.0, 0.0]
    spectrum = "D65"
    intensity = 2.0

    [material.m]
    kd = 0.5
    ks = 0.2
    shininess = 32.0

    [[object]]
    mesh = "plane"
    rotate = [90.0, 0.0, 0.0]
    material = "m"
    """)

PREVIOUS = b"an image from an earlier run: a failed render must not touch it\n"


def _png_bytes() -> bytes:
    import io

    from PIL import Image

    buffer = io.BytesIO()
    Image.new("RGB", (2, 2), (200, 100, 50)).save(buffer, format="PNG")
    return buffer.getvalue()


TEXTURE = {"t.png": _png_bytes()}


def _glb_bytes(image: bytes) -> bytes:
    """A GLB file (glTF 2.0 §4.4) with no geometry and one image, ``image``'s bytes, in its
    binary chunk (a bufferView with a mimeType, as exporters store textures)."""
    import json
    import struct

    binary = image + b"\0" * (-len(image) % 4)
    doc = {"asset": {"version": "2.0"}, "buffers": [{"byteLength": len(binary)}],
           "bufferViews": [{"buffer": 0, "byteLength": len(image)}],
           "images": [{"bufferView": 0, "mimeType": "image/png"}]}
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    chunks = (struct.pack("<II", len(text), 0x4E4F534A) + text
              + struct.pack("<II", len(binary), 0x004E4942) + binary)
    return struct.pack("<III", 0x46546C67, 2, 12 + len(chunks)) + chunks


def _textured_glb_bytes(corrupt: bool) -> bytes:
    """A quad exported by trimesh as a GLB with a 2×2 PNG baseColorTexture inside; ``corrupt``
    breaks the PNG's signature (same length, so the file's structure stays valid)."""
    import numpy as np
    import trimesh
    from PIL import Image
    from trimesh.visual.material import PBRMaterial

    quad = trimesh.Trimesh([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], [[0, 1, 2], [0, 2, 3]],
                           process=False)
    quad.visual = trimesh.visual.TextureVisuals(
        uv=np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]),
        material=PBRMaterial(name="paint", baseColorTexture=Image.new("RGB", (2, 2), (200, 100, 50))))
    data = quad.export(file_type="glb")
    assert data.count(b"\x89PNG") == 1
    return data.replace(b"\x89PNG", b"\x00PNG") if corrupt else data


GLB_TEXTURE = {"t.glb": _glb_bytes(_png_bytes())}


def replace(old: str, new: str) -> Callable[[str], str]:
    def edit(text: str) -> str:
        assert text.count(old) == 1, old
        return text.replace(old, new)
    return edit


@dataclass
class Case:
    id: str
    expect: list[str]                  # substrings of the message; {scene}, {dir} are filled in
    edit: Callable[[str], str] = lambda t: t
    files: dict[str, bytes] = field(default_factory=dict)
    args: list[str] = field(default_factory=list)
    output: str = "out.png"            # relative to the test's folder; made to exist beforehand
    existing: bool = True              # whether the output exists before the run
    scene: str = "scene.toml"          # the scene argument (relative to the folder)


CASES = [
    # ------------------------------------------------------------------ TOML and keys
    Case("malformed TOML (line number)", ["{scene}", "TOML syntax error", "line 3"],
         replace("height = 12\n", "height 12\n")),
    Case("unknown top-level table", ["{scene}", "lights", "did you mean 'light'"],
         replace("[[light]]", "[[lights]]")),
    Case("unknown key in [render]", ["{scene}", "render.widht", "did you mean 'width'"],
         replace("width = 16", "widht = 16")),
    Case("unknown key in a material", ["{scene}", "material.m.shinyness", "did you mean 'shininess'"],
         replace("shininess = 32.0", "shinyness = 32.0")),
    Case("unknown key in a light", ["{scene}", "light[0].positon", "did you mean 'position'"],
         replace("position = [", "positon = [")),
    Case("unknown key in an object", ["{scene}", "object[0].materail", "did you mean 'material'"],
         replace('material = "m"', 'materail = "m"')),
    # ------------------------------------------------------------------ wrong types
    Case("wrong type: width a string", ["{scene}", "render.width", "expected a whole number", "'640'"],
         replace("width = 16", 'width = "640"')),
    Case("wrong type: eye a string", ["{scene}", "camera.eye", "expected a list of 3 numbers"],
         replace("eye = [0.0, 0.0, 5.0]", 'eye = "front"')),
    Case("wrong type: shininess a string", ["{scene}", "material.m.shininess", "expected a finite number"],
         replace("shininess = 32.0", 'shininess = "very"')),
    Case("wrong type: attenuation of 2", ["{scene}", "light[0].attenuation", "list of 3 numbers"],
         replace("attenuation = [1.0, 0.0, 0.0]", "attenuation = [1.0, 0.0]")),
    Case("unknown choice: mode", ["{scene}", "render.mode", "expected one of", "did you mean 'spectral'"],
         replace("samples = 31", 'samples = 31\nmode = "spectrl"')),
    # ------------------------------------------------------------------ negative / NaN numbers
    Case("negative kd", ["{scene}", "material.m.kd", ">= 0"], replace("kd = 0.5", "kd = -0.5")),
    Case("NaN ks", ["{scene}", "material.m.ks", "finite"], replace("ks = 0.2", "ks = nan")),
    Case("negative shininess", ["{scene}", "material.m.shininess", ">= 0"],
         replace("shininess = 32.0", "shininess = -1.0")),
    Case("NaN shininess", ["{scene}", "material.m.shininess", "finite number"],
         replace("shininess = 32.0", "shininess = nan")),
    Case("negative intensity", ["{scene}", "light[0].intensity", ">= 0"],
         replace("intensity = 2.0", "intensity = -2.0")),
    Case("infinite intensity", ["{scene}", "light[0].intensity", "finite number"],
         replace("intensity = 2.0", "intensity = inf")),
    Case("NaN attenuation", ["{scene}", "light[0].attenuation[1]", "finite number", "got nan"],
         replace("attenuation = [1.0, 0.0, 0.0]", "attenuation = [1.0, nan, 0.0]")),
    Case("negative attenuation", ["{scene}", "light[0].attenuation[1]", ">= 0", "got -0.5"],
         replace("attenuation = [1.0, 0.0, 0.0]", "attenuation = [1.0, -0.5, 0.0]")),
    # ------------------------------------------------------------------ spectra
    Case("unknown illuminant name", ["{scene}", "light[0].spectrum", "'D56'", "'D65'"],
         replace('spectrum = "D65"', 'spectrum = "D56"')),
    Case("unknown ColorChecker patch", ["{scene}", "material.m.kd", "no ColorChecker patch", "did you mean"],
         replace("kd = 0.5", 'kd = "colorchecker:moderate redd"')),
    Case("ambiguous ColorChecker patch prefix", ["{scene}", "material.m.kd", "'neutral'",
                                                 "'neutral 8 (.23 D)'", "'neutral 3.5 (1.05 D)'"],
         replace("kd = 0.5", 'kd = "colorchecker:neutral"')),
    Case("CSV spectrum: a row that is not numbers", ["{scene}", "material.m.kd", "bad.csv", "line 3",
                                                     "not two numbers"],
         replace("kd = 0.5", 'kd = { csv = "bad.csv" }'),
         files={"bad.csv": b"nm,value\n400,0.5\n550,half\n700,0.5\n"}),
    Case("CSV spectrum: three columns", ["{scene}", "material.m.kd", "bad.csv", "expected 2 columns"],
         replace("kd = 0.5", 'kd = { csv = "bad.csv" }'),
         files={"bad.csv": b"400,0.5,1\n700,0.5,1\n"}),
    Case("CSV spectrum: does not cover 400-700 nm", ["{scene}", "material.m.kd", "short.csv",
                                                     "must cover 400–700 nm"],
         replace("kd = 0.5", 'kd = { csv = "short.csv" }'),
         files={"short.csv": b"450,0.5\n650,0.5\n"}),
    Case("CSV spectrum: a single point", ["{scene}", "material.m.kd", "one.csv", "1 data row",
                                          "at least 2"],
         replace("kd = 0.5", 'kd = { csv = "one.csv" }'), files={"one.csv": b"nm,value\n550,0.5\n"}),
    Case("CSV spectrum: unsorted wavelengths", ["{scene}", "material.m.kd", "unsorted.csv",
                                                "strictly increasing", "sort the table"],
         replace("kd = 0.5", 'kd = { csv = "unsorted.csv" }'),
         files={"unsorted.csv": b"400,0.5\n700,0.5\n550,0.2\n"}),
    Case("inline spectrum: duplicate wavelength", ["{scene}", "light[0].spectrum", "550 nm appears twice"],
         replace('spectrum = "D65"',
                 'spectrum = { wavelengths = [400, 550, 550, 700], values = [1, 1, 2, 1] }')),
    Case("inline spectrum: lengths differ", ["{scene}", "material.m.ks", "wavelengths (3) and values (2)"],
         replace("ks = 0.2", "ks = { wavelengths = [400, 550, 700], values = [0.1, 0.2] }")),
    Case("CSV spectrum: missing file", ["{scene}", "material.m.kd", "gone.csv", "file not found"],
         replace("kd = 0.5", 'kd = { csv = "gone.csv" }')),
    Case("observer: RGB colour matching functions", ["{scene}", "render.observer",
                                                       "RGB colour matching functions",
                                                       "'CIE 1964 10 Degree Standard Observer'"],
         replace("samples = 31", 'samples = 31\nobserver = "Wright & Guild 1931 2 Degree RGB CMFs"')),
    Case("observer: cone fundamentals", ["{scene}", "render.observer", "cone fundamentals",
                                         "'CIE 2015 2 Degree Standard Observer'"],
         replace("samples = 31", 'samples = 31\nobserver = "Stockman & Sharpe 2 Degree Cone Fundamentals"')),
    Case("unknown observer", ["{scene}", "render.observer", "unknown observer",
                              "'CIE 1931 2 Degree Standard Observer'"],
         replace("samples = 31", 'samples = 31\nobserver = "CIE 1931"')),
    Case("--observer: cone fundamentals", ["--observer", "cone fundamentals",
                                           "'CIE 2015 10 Degree Standard Observer'"],
         args=["--observer", "Smith & Pokorny 1975 Normal Trichromats"]),
    Case("light no sample sees (midpoint)", ["{scene}", "light[0]", "zero luminance", "'box' placement"],
         replace('spectrum = "D65"', 'spectrum = { line = 550.5, width = 0.1 }'),
         args=["--samples", "2", "--placement", "midpoint"]),
    # ------------------------------------------------------------------ meshes
    Case("missing mesh file", ["{scene}", "object[0].mesh", "{dir}/nothere.obj", "not found",
                               "relative paths are taken from the scene file's folder {dir}"],
         replace('mesh = "plane"', 'mesh = "nothere.obj"')),
    Case("unreadable mesh file (garbage PLY)", ["{scene}", "object[0].mesh", "bad.ply", "cannot read"],
         replace('mesh = "plane"', 'mesh = "bad.ply"'), files={"bad.ply": b"ply\n\x00\x01garbage"}),
    Case("mesh file with a NaN vertex", ["{scene}", "object[0].mesh", "nan.obj", "non-finite"],
         replace('mesh = "plane"', 'mesh = "nan.obj"\nprocess = false'),
         files={"nan.obj": b"v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n"}),
    Case("mesh file with a NaN vertex (process = true)", ["{scene}", "object[0].mesh", "nan.obj",
                                                          "1 non-finite", "vertex index 2"],
         replace('mesh = "plane"', 'mesh = "nan.obj"'),
         files={"nan.obj": b"v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n"}),
    Case("mesh file of an unknown type", ["{scene}", "object[0].mesh", "model.fbx", "expected one of"],
         replace('mesh = "plane"', 'mesh = "model.fbx"'), files={"model.fbx": b"x"}),
    # ------------------------------------------------------------------ mesh files with materials
    Case("OBJ naming a missing MTL", ["{scene}", "object[0].mesh", "t.obj", "material library 'gone.mtl'",
                                       "not there", "a material for the object"],
         replace('mesh = "plane"\nrotate = [90.0, 0.0, 0.0]\nmaterial = "m"', 'mesh = "t.obj"'),
         files={"t.obj": b"mtllib gone.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\n"}),
    Case("MTL: missing texture file", ["{scene}", "object[0].mesh", "t.mtl: material 'a'",
                                        "texture file not found", "{dir}/gone.png"],
         replace('mesh = "plane"\nrotate = [90.0, 0.0, 0.0]\nmaterial = "m"', 'mesh = "t.obj"'),
         files={"t.obj": b"mtllib t.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nusemtl a\nf 1/1 2/1 3/1\n",
                "t.mtl": b"newmtl a\nmap_Kd gone.png\n"}),
    Case("MTL: unsupported image format", ["{scene}", "object[0].mesh", "t.mtl: material 'a'",
                                           "unsupported image format '.tga'", ".png"],
         replace('mesh = "plane"\nrotate = [90.0, 0.0, 0.0]\nmaterial = "m"', 'mesh = "t.obj"'),
         files={"t.obj": b"mtllib t.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nusemtl a\nf 1/1 2/1 3/1\n",
                "t.mtl": b"newmtl a\nmap_Kd wood.tga\n", "wood.tga": b"x"}),
    Case("MTL: texture on a mesh without UVs", ["{scene}", "object[0].mesh", "t.obj", "material 'a'",
                                                "no texture coordinates", "vt"],
         replace('mesh = "plane"\nrotate = [90.0, 0.0, 0.0]\nmaterial = "m"', 'mesh = "t.obj"'),
         files={"t.obj": b"mtllib t.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\n",
                "t.mtl": b"newmtl a\nmap_Kd wood.png\n", "wood.png": b"x"}),
    Case("MTL: a colour that is not numbers", ["{scene}", "object[0].mesh", "t.mtl: material 'a'", "Kd",
                                               "expected 3 non-negative numbers"],
         replace('mesh = "plane"\nrotate = [90.0, 0.0, 0.0]\nmaterial = "m"', 'mesh = "t.obj"'),
         files={"t.obj": b"mtllib t.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\n",
                "t.mtl": b"newmtl a\nKd 0.5 red\n"}),
    Case("MTL: shininess not finite", ["{scene}", "object[0].mesh: t.mtl: material 'a'", "Ns '1e400'",
                                       "expected a non-negative number"],
         replace('mesh = "plane"\nrotate = [90.0, 0.0, 0.0]\nmaterial = "m"', 'mesh = "t.obj"'),
         files={"t.obj": b"mtllib t.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl a\nf 1 2 3\n",
                "t.mtl": b"newmtl a\nNs 1e400\n"}),
    Case("mesh file rendered directly: missing", ["{dir}/gone.glb", "not found"], scene="gone.glb"),
    Case("mesh file rendered directly: unknown --light", ["--light", "A2"], scene="t.stl",
         files={"t.stl": b"solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
                         b"vertex 0 1 0\nendloop\nendfacet\nendsolid t\n"},
         args=["--light", "A2"]),
    Case("--light with a scene file", ["--light 'A'", "applies to rendering a mesh file directly",
                                       "{scene}"], args=["--light", "A"]),
    Case("unknown material reference", ["{scene}", "object[0].material", "'mm'", "did you mean 'm'"],
         replace('material = "m"', 'material = "mm"')),
    Case("point light without position", ["{scene}", "light[0].position", "needs position = [x, y, z]"],
         replace("position = [1.0, 2.0, 3.0]\n", "")),
    # ------------------------------------------------------------------ shadows, spot and area lights
    Case("shadows not a boolean", ["{scene}", "light[0].shadows", "expected True or False"],
         replace('type = "point"', 'type = "point"\nshadows = "yes"')),
    Case("unknown light type", ["{scene}", "light[0].type", "did you mean 'spot'"],
         replace('type = "point"', 'type = "spott"')),
    Case("cone on a point light", ["{scene}", "light[0].cone", "a point light has no cone", "spot"],
         replace('type = "point"', 'type = "point"\ncone = 20.0')),
    Case("spot light: negative cone", ["{scene}", "light[0].cone", "> 0", "-10"],
         replace('type = "point"', 'type = "spot"\ndirection = [0.0, -1.0, 0.0]\ncone = -10.0')),
    Case("spot light: cone over 180°", ["{scene}", "light[0].cone", "<= 180"],
         replace('type = "point"', 'type = "spot"\ndirection = [0.0, -1.0, 0.0]\ncone = 200.0')),
    Case("spot light: no cone", ["{scene}", "light[0].cone", "missing", "half-angle in degrees"],
         replace('type = "point"', 'type = "spot"\ndirection = [0.0, -1.0, 0.0]')),
    Case("spot light: falloff wider than the cone", ["{scene}", "light[0].falloff", "0 <= falloff <= cone"],
         replace('type = "point"', 'type = "spot"\ndirection = [0.0, -1.0, 0.0]\ncone = 20.0\nfalloff = 25.0')),
    Case("spot light: negative falloff", ["{scene}", "light[0].falloff", ">= 0"],
         replace('type = "point"', 'type = "spot"\ndirection = [0.0, -1.0, 0.0]\ncone = 20.0\nfalloff = -1.0')),
    Case("spot light: no direction", ["{scene}", "light[0].direction", "missing", "where it points"],
         replace('type = "point"', 'type = "spot"\ncone = 20.0')),
    Case("spot light: zero direction", ["{scene}", "light[0].direction", "zero vector"],
         replace('type = "point"', 'type = "spot"\ncone = 20.0\ndirection = [0.0, 0.0, 0.0]')),
    Case("area light: no shape", ["{scene}", "light[0].shape", "missing", "'rect'", "'disk'"],
         replace('type = "point"', 'type = "area"\ndirection = [0.0, -1.0, 0.0]\nsize = [1.0, 1.0]')),
    Case("area light: unknown shape", ["{scene}", "light[0].shape", "expected one of", "'disk'"],
         replace('type = "point"', 'type = "area"\ndirection = [0.0, -1.0, 0.0]\nshape = "circle"')),
    Case("area light: K = 0 samples", ["{scene}", "light[0].samples", ">= 1", "got 0"],
         replace('type = "point"', 'type = "area"\ndirection = [0.0, -1.0, 0.0]\nshape = "rect"\nsize = [1.0, 1.0]\nsamples = 0')),
    Case("area light: too many samples", ["{scene}", "light[0].samples", "1 to 4096"],
         replace('type = "point"', 'type = "area"\ndirection = [0.0, -1.0, 0.0]\nshape = "rect"\nsize = [1.0, 1.0]\nsamples = 5000')),
    Case("area light: zero size", ["{scene}", "light[0].size", "> 0", "zero area"],
         replace('type = "point"', 'type = "area"\ndirection = [0.0, -1.0, 0.0]\nshape = "rect"\nsize = [1.0, 0.0]')),
    Case("area light: size of one number", ["{scene}", "light[0].size", "list of 2 numbers"],
         replace('type = "point"', 'type = "area"\ndirection = [0.0, -1.0, 0.0]\nshape = "rect"\nsize = [1.0]')),
    Case("area light: rect without size", ["{scene}", "light[0].size", "missing", "[w, h]"],
         replace('type = "point"', 'type = "area"\ndirection = [0.0, -1.0, 0.0]\nshape = "rect"')),
    Case("area light: zero radius", ["{scene}", "light[0].radius", "> 0", "zero area"],
         replace('type = "point"', 'type = "area"\ndirection = [0.0, -1.0, 0.0]\nshape = "disk"\nradius = 0.0')),
    Case("area light: disk with a size", ["{scene}", "light[0].size", "radius, not a size"],
         replace('type = "point"', 'type = "area"\ndirection = [0.0, -1.0, 0.0]\nshape = "disk"\nsize = [1.0, 1.0]')),
    Case("area light: up along the normal", ["{scene}", "light[0].up", "along the light's direction"],
         replace('type = "point"', 'type = "area"\ndirection = [0.0, -1.0, 0.0]\nshape = "rect"\nsize = [1.0, 1.0]\nup = [0.0, 2.0, 0.0]')),
    Case("area light: cone", ["{scene}", "light[0].cone", "an area light has no cone", "cosine lobe"],
         replace('type = "point"', 'type = "area"\ndirection = [0.0, -1.0, 0.0]\nshape = "rect"\nsize = [1.0, 1.0]\ncone = 30.0')),
    Case("directional light: samples", ["{scene}", "light[0].samples", "a directional light has no samples"],
         replace('type = "point"\nposition = [1.0, 2.0, 3.0]\nattenuation = [1.0, 0.0, 0.0]',
                 'type = "directional"\ndirection = [0.0, 0.0, -1.0]\nsamples = 4')),
    # ------------------------------------------------------------------ transmission
    Case("kt above 1", ["{scene}", "material.m.kt", "between 0 and 1", "1.2"],
         replace("kd = 0.5", "kd = 0.5\nkt = 1.2")),
    Case("kt negative", ["{scene}", "material.m.kt", ">= 0"], replace("kd = 0.5", "kd = 0.5\nkt = -0.1")),
    Case("kt NaN", ["{scene}", "material.m.kt", "finite"], replace("kd = 0.5", "kd = 0.5\nkt = nan")),
    Case("kt spectrum above 1 somewhere", ["{scene}", "material.m.kt", "between 0 and 1", "at 600 nm"],
         replace("kd = 0.5", "kd = 0.5\nkt = { wavelengths = [400, 500, 600, 700], values = [0.2, 0.5, 1.5, 0.5] }")),
    Case("camera up parallel to the view", ["{scene}", "camera.up", "parallel"],
         replace("height = 2.0", "height = 2.0\nup = [0.0, 0.0, 1.0]")),
    # ------------------------------------------------------------------ resolution, samples
    Case("resolution 0 in the scene", ["{scene}", "render.width", ">= 1", "got 0"],
         replace("width = 16", "width = 0")),
    Case("resolution 0 on the command line", ["--width", ">= 1", "got 0"], args=["--width", "0"]),
    Case("resolution too large for memory", ["{scene}", "render.width", "render.height",
                                             "1000000×1000000", "GiB", "available memory"],
         replace("width = 16\nheight = 12", "width = 1000000\nheight = 1000000")),
    Case("N = 0 in the scene", ["{scene}", "render.samples", ">= 1", "got 0"],
         replace("samples = 31", "samples = 0")),
    Case("N < 0 in the scene", ["{scene}", "render.samples", ">= 1", "got -5"],
         replace("samples = 31", "samples = -5")),
    Case("N = 0 on the command line", ["--samples", ">= 1", "got 0"], args=["--samples", "0"]),
    Case("N = 302", ["{scene}", "render.samples", "1 to 301"], replace("samples = 31", "samples = 302")),
    # ------------------------------------------------------------------ wavelength range
    Case("wavelengths reach below 360 nm", ["{scene}", "render.wavelengths", "300–700 nm",
                                            "outside 360–830 nm"],
         replace("samples = 31", "samples = 31\nwavelengths = [300, 700]")),
    Case("wavelengths reach beyond 830 nm", ["{scene}", "render.wavelengths", "outside 360–830 nm"],
         replace("samples = 31", "samples = 31\nwavelengths = [400, 900]")),
    Case("wavelengths start >= end", ["{scene}", "render.wavelengths", "start 830 nm is not below "
                                      "end 360 nm"],
         replace("samples = 31", "samples = 31\nwavelengths = [830, 360]")),
    Case("wavelengths start = end", ["{scene}", "render.wavelengths", "not below end 500 nm"],
         replace("samples = 31", "samples = 31\nwavelengths = [500, 500]")),
    Case("wavelengths not whole numbers", ["{scene}", "render.wavelengths", "400.5",
                                           "not a whole number"],
         replace("samples = 31", "samples = 31\nwavelengths = [400.5, 700]")),
    Case("wavelengths of one value", ["{scene}", "render.wavelengths", "[400]", "[start, end]"],
         replace("samples = 31", "samples = 31\nwavelengths = [400]")),
    Case("wavelengths of three values", ["{scene}", "render.wavelengths", "[start, end]"],
         replace("samples = 31", "samples = 31\nwavelengths = [400, 500, 600]")),
    Case("wavelengths not numbers", ["{scene}", "render.wavelengths", "'a'", "not a number"],
         replace("samples = 31", "samples = 31\nwavelengths = [\"a\", 700]")),
    Case("N beyond the range's values", ["{scene}", "render.samples", "1 to 101",
                                         "400–500 nm", "got 121"],
         replace("samples = 31", "samples = 121\nwavelengths = [400, 500]")),
    Case("--wavelengths outside 360–830 nm", ["--wavelengths", "render.wavelengths", "outside 360–830"],
         args=["--wavelengths", "350,700"]),
    Case("--wavelengths not two numbers", ["--wavelengths", "render.wavelengths", "'400'",
                                           "[start, end]"], args=["--wavelengths", "400"]),
    Case("--wavelengths start >= end", ["--wavelengths", "start 700 nm is not below end 400 nm"],
         args=["--wavelengths", "700,400"]),
    Case("--wavelengths narrower than --samples", ["samples", "1 to 21", "400–420 nm", "got 31"],
         args=["--wavelengths", "400,420"]),
    Case("display gamma 0 on the command line", ["gamma", "> 0", "got 0.0"],
         args=["--display", "gamma", "--gamma", "0"]),
    Case("log mapping I_1 >= 1 on the command line", ["log_min", "between 0 and 1", "got 2.0"],
         args=["--display", "log", "--log-min", "2"]),
    Case("NaN exposure on the command line", ["exposure", "finite number >= 0", "nan"],
         args=["--exposure", "nan"]),
    # ------------------------------------------------------------------ scene and output files
    Case("missing scene file", ["{dir}/nothere.toml", "scene file not found"], scene="nothere.toml"),
    Case("scene file not UTF-8", ["{scene}", "UTF-8"], lambda t: "\udcff" + t),
    Case("missing output folder", ["output", "{dir}/nodir", "does not exist"],
         output="nodir/out.png", existing=False),
    Case("output path is a folder", ["output", "{dir}/out.png", "it is a folder"], output="out.png/"),
    Case("unknown output extension", ["output", "{dir}/out.jpg", "'.jpg'", "allowed: .exr, .png"],
         output="out.jpg"),
    Case("output without extension", ["output", "{dir}/out", "no suffix", "allowed: .exr, .png"],
         output="out"),
    # ------------------------------------------------------------------ RGB strategies
    Case("unknown --rgb-space", ["--rgb-space", "unknown RGB colourspace 'ACEScgg'", "ACEScg"],
         args=["--mode", "rgb", "--rgb-space", "ACEScgg"]),
    Case("--rgb-space outside RGB mode", ["--rgb-space", "'ACEScg'", "--mode rgb only", "spectral"],
         args=["--rgb-space", "ACEScg"]),
    Case("--rgb-prefilter outside RGB mode", ["--rgb-prefilter", "'dominant'", "--mode rgb only"],
         args=["--mode", "exact", "--rgb-prefilter", "dominant"]),
    Case("--rgb-prefilter names no light", ["rgb_prefilter 'sun'", "no light of that name",
                                            "'light[0]'"],
         args=["--mode", "rgb", "--rgb-prefilter", "sun"]),
    Case("render.rgb_space not a string", ["{scene}", "render.rgb_space", "expected a string"],
         replace("samples = 31", "samples = 31\nrgb_space = 3")),
    Case("render.rgb_prefilter empty", ["render.rgb_prefilter", "'none', 'dominant' or the name"],
         replace("samples = 31", 'samples = 31\nrgb_prefilter = " "')),
    # ------------------------------------------------------------------ textures
    Case("texture file missing", ["{scene}", "material.m.kd.texture", "'wood.png' not found"],
         replace("kd = 0.5", 'kd = { texture = "wood.png" }')),
    Case("texture of an unsupported format", ["{scene}", "material.m.kd.texture", "'t.bmp'",
                                              "unsupported format '.bmp'", "expected .png"],
         replace("kd = 0.5", 'kd = { texture = "t.bmp" }'), files={"t.bmp": b"BM not really"}),
    Case("texture not an image", ["{scene}", "material.m.ks.texture", "cannot decode", "'t.png'"],
         replace("ks = 0.2", 'ks = { texture = "t.png" }'), files={"t.png": b"not a png"}),
    Case("unknown texture option", ["{scene}", "material.m.kd", "unknown texture option 'wrapp'",
                                    "did you mean 'wrap'"],
         replace("kd = 0.5", 'kd = { texture = "t.png", wrapp = "clamp" }'), files=TEXTURE),
    Case("unknown texture wrap", ["{scene}", "material.m.kd.wrap", "expected one of 'repeat'"],
         replace("kd = 0.5", 'kd = { texture = "t.png", wrap = "tile" }'), files=TEXTURE),
    Case("texture scale zero", ["{scene}", "material.m.kd.scale", "non-zero"],
         replace("kd = 0.5", 'kd = { texture = "t.png", scale = [1.0, 0.0] }'), files=TEXTURE),
    Case("texture tint negative", ["{scene}", "material.m.kd.tint[1]", ">= 0"],
         replace("kd = 0.5", 'kd = { texture = "t.png", tint = [1.0, -1.0, 1.0] }'), files=TEXTURE),
    Case("kt texture file missing", ["{scene}", "material.m.kt.texture", "'gel.png' not found"],
         replace("kd = 0.5", 'kd = 0.5\nkt = { texture = "gel.png" }')),
    Case("kt texture not an image", ["{scene}", "material.m.kt.texture", "cannot decode", "'t.png'"],
         replace("kd = 0.5", 'kd = 0.5\nkt = { texture = "t.png" }'), files={"t.png": b"not a png"}),
    Case("kt texture of an unsupported format", ["{scene}", "material.m.kt.texture", "'t.bmp'",
                                                 "unsupported format '.bmp'"],
         replace("kd = 0.5", 'kd = 0.5\nkt = { texture = "t.bmp" }'), files={"t.bmp": b"BM no"}),
    Case("unknown kt texture option", ["{scene}", "material.m.kt", "unknown texture option 'filer'",
                                       "filter"],
         replace("kd = 0.5", 'kd = 0.5\nkt = { texture = "t.png", filer = "nearest" }'), files=TEXTURE),
    Case("kt texture tint negative", ["{scene}", "material.m.kt.tint[2]", ">= 0"],
         replace("kd = 0.5", 'kd = 0.5\nkt = { texture = "t.png", tint = [1.0, 1.0, -0.5] }'),
         files=TEXTURE),
    Case("kt texture on a mesh without UVs", ["{scene}", "object", "material 'm'", "kt is a texture",
                                              "no texture coordinates"],
         lambda t: replace('kd = 0.5', 'kd = 0.5\nkt = { texture = "t.png" }')(
             replace('mesh = "plane"', 'mesh = "t.obj"')(t)),
         files={**TEXTURE, "t.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"}),
    Case("texture image index out of range", ["{scene}", "material.m.kd.image", "'t.glb'",
                                              "image 1 is out of range", "has 1 image"],
         replace("kd = 0.5", 'kd = { texture = "t.glb", image = 1 }'), files=GLB_TEXTURE),
    Case("texture image index negative", ["{scene}", "material.m.kd.image", "whole number >= 0"],
         replace("kd = 0.5", 'kd = { texture = "t.glb", image = -1 }'), files=GLB_TEXTURE),
    Case("texture image of a file that is not glTF", ["{scene}", "material.m.kd.image", "'t.png'",
                                                      "not a glTF file", ".glb or .gltf"],
         replace("kd = 0.5", 'kd = { texture = "t.png", image = 0 }'), files=TEXTURE),
    Case("texture glTF file without an image index", ["{scene}", "material.m.kd.texture", "'t.glb'",
                                                      "is a glTF file", "image = 0"],
         replace("kd = 0.5", 'kd = { texture = "t.glb" }'), files=GLB_TEXTURE),
    Case("texture image inside a glTF not decodable", ["{scene}", "material.m.ks.image", "cannot decode",
                                                       "image 0 of 't.glb'"],
         replace("ks = 0.2", 'ks = { texture = "t.glb", image = 0 }'),
         files={"t.glb": _glb_bytes(b"not a png at all")}),
    Case("GLB with an undecodable embedded texture", ["{scene}", "object[0].mesh", "material 'paint'",
                                                      "kd.image", "cannot decode", "image 0 of",
                                                      "t.glb"],
         replace('mesh = "plane"\nrotate = [90.0, 0.0, 0.0]\nmaterial = "m"', 'mesh = "t.glb"'),
         files={"t.glb": _textured_glb_bytes(corrupt=True)}),
    Case("textured material on a mesh without UVs", ["{scene}", "object[0].material",
                                                     "uses material 'm'", "no texture coordinates"],
         lambda t: replace('mesh = "plane"', 'mesh = "tri.obj"')(
             replace("kd = 0.5", 'kd = { texture = "t.png" }')(t)),
         files={**TEXTURE, "tri.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"}),
    # ------------------------------------------------------------------ interpolation problems
    Case("unknown render.interpolation", ["{scene}", "render.interpolation", "'perspective', 'affine'",
                                          "did you mean 'affine'"],
         replace("samples = 31", 'samples = 31\ninterpolation = "afine"')),
    Case("render.interpolation not a string", ["{scene}", "render.interpolation", "expected one of"],
         replace("samples = 31", "samples = 31\ninterpolation = true")),
    Case("unknown render.gouraud", ["{scene}", "render.gouraud", "'barycentric', 'scanline'",
                                    "did you mean 'scanline'"],
         replace("samples = 31", 'samples = 31\ngouraud = "scanlines"')),
    Case("unknown --interpolation", ["--interpolation", "invalid choice", "'affine'"],
         args=["--interpolation", "linear"]),
    Case("unknown --gouraud", ["--gouraud", "invalid choice", "'scanline'"],
         args=["--gouraud", "polygon"]),
    Case("surface normals of a box", ["{scene}", "object[0].normals", "'surface'", "'box' has none"],
         replace('mesh = "plane"', 'mesh = "box"\nnormals = "surface"')),
    Case("surface normals of a mesh file", ["{scene}", "object[0].normals", "a mesh file has none",
                                            "'file'"],
         replace('mesh = "plane"', 'mesh = "tri.obj"\nnormals = "surface"'),
         files={"tri.obj": b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"}),
    Case("unknown normals mode", ["{scene}", "object[0].normals", "did you mean 'surface'"],
         replace('mesh = "plane"', 'mesh = "plane"\nnormals = "surfce"')),
    Case("fix_t_junctions not a boolean", ["{scene}", "object[0].fix_t_junctions", "expected True or False"],
         replace('mesh = "plane"', 'mesh = "plane"\nfix_t_junctions = "yes"')),
    Case("corrugated: 0 segments", ["{scene}", "object[0].params", "corrugated parameter 'segments'",
                                    "from 1 to 256", "got 0"],
         replace('mesh = "plane"', 'mesh = "corrugated"\nparams = { segments = 0 }')),
    Case("corrugated: negative amplitude", ["{scene}", "object[0].params",
                                            "corrugated parameter 'amplitude'", ">= 0"],
         replace('mesh = "plane"', 'mesh = "corrugated"\nparams = { amplitude = -0.1 }')),
    Case("corrugated: unknown parameter", ["{scene}", "object[0].params", "unknown corrugated parameter 'perod'",
                                           "did you mean 'period'"],
         replace('mesh = "plane"', 'mesh = "corrugated"\nparams = { perod = 0.5 }')),
    Case("spectral EXR asked of an RGB render", ["output", "{dir}/out.exr", "spectral output", "--exr-layout spectral", "--mode"],
         args=["--mode", "rgb", "--exr-layout", "spectral"], output="out.exr"),
]


def one_message(err: str) -> bool:
    """Exactly one "spectrashade[ render]: error: ..." line (argparse adds a usage line)."""
    return len(re.findall(r"^spectrashade( \w+)?: error: ", err, flags=re.M)) == 1


def run_cli(argv: list[str], capsys) -> tuple[int, str]:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse reports bad flags this way (status 2)
        code = exc.code
    return code, capsys.readouterr().err


def _setup(case: Case, folder: Path) -> tuple[list[str], Path]:
    text = case.edit(BASE)
    (folder / "scene.toml").write_bytes(text.encode("utf-8", "surrogateescape"))
    for name, data in case.files.items():
        (folder / name).write_bytes(data)
    out = folder / case.output
    if case.output.endswith("/"):
        out.mkdir()
        (out / "keep.txt").write_bytes(PREVIOUS)
    elif case.existing:
        out.write_bytes(PREVIOUS)
    return ["render", str(folder / case.scene), "-o", str(out), "-q", *case.args], out


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_exit_2_with_one_clear_message(case, tmp_path, capsys):
    argv, out = _setup(case, tmp_path)
    before = sorted(os.listdir(tmp_path))
    code, err = run_cli(argv, capsys)
    assert code == 2, err
    assert "Traceback" not in err and "Warning" not in err, err
    assert one_message(err), err
    for want in case.expect:
        want = want.format(scene=tmp_path / case.scene, dir=tmp_path)
        assert want in err, f"{want!r} not in {err!r}"
    assert sorted(os.listdir(tmp_path)) == before  # nothing new: no temp file, no output
    if case.output.endswith("/"):
        assert out.is_dir() and (out / "keep.txt").read_bytes() == PREVIOUS
    elif case.existing:
        assert out.read_bytes() == PREVIOUS
    else:
        assert not out.exists()


def test_unwritable_output_folder(tmp_path, capsys, monkeypatch):
    """A folder without write permission. The suite may run as root, which ignores
    permission bits, so the permission check (os.access) is made to answer as it would for
    an ordinary user on a read-only folder."""
    (tmp_path / "scene.toml").write_text(BASE)
    locked = tmp_path / "locked"
    locked.mkdir()
    out = locked / "out.png"
    out.write_bytes(PREVIOUS)
    real_access = os.access

    def access(path, mode, *args, **kwargs):
        if Path(path).resolve() in (locked.resolve(), out.resolve()) and mode & os.W_OK:
            return False
        return real_access(path, mode, *args, **kwargs)

    monkeypatch.setattr(os, "access", access)
    code, err = run_cli(["render", str(tmp_path / "scene.toml"), "-o", str(out)], capsys)
    assert code == 2 and "Traceback" not in err and one_message(err)
    assert "output" in err and str(out) in err and "permission denied" in err
    assert out.read_bytes() == PREVIOUS and os.listdir(locked) == ["out.png"]


def test_valid_scene_renders_and_replaces_the_file(tmp_path, capsys):
    """The base scene is valid: the failures above come from the one edit each makes."""
    (tmp_path / "scene.toml").write_text(BASE)
    out = tmp_path / "out.png"
    out.write_bytes(PREVIOUS)
    code, err = run_cli(["render", str(tmp_path / "scene.toml"), "-o", str(out), "-q"], capsys)
    assert code == 0, err
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_real_process_exit_status(tmp_path):
    """The process itself exits with status 2 (not only main()'s return value)."""
    (tmp_path / "scene.toml").write_text(BASE.replace("kd = 0.5", "kd = -0.5"))
    out = tmp_path / "out.exr"
    out.write_bytes(PREVIOUS)
    proc = subprocess.run([sys.executable, "-m", "engine.cli", "render", str(tmp_path / "scene.toml"),
                           "-o", str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "material.m.kd" in proc.stderr and ">= 0" in proc.stderr
    assert str(tmp_path / "scene.toml") in proc.stderr
    assert out.read_bytes() == PREVIOUS
