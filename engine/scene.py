"""Scene files (TOML) → plain dataclasses, validated.

Every error is a :class:`~engine.errors.SceneError` whose message starts with
``<file>: <key>:`` and says what was found and what was expected; unknown keys come with the
closest known key. The file format is documented in the README ("Scene files") and in
``DESIGN.md``; the defaults live in the dataclasses below.
"""

from __future__ import annotations

import difflib
import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spectra import Spectrum, SpectrumError, resolve_spectrum
from spectra.cmfs import DEFAULT_OBSERVER, xyz_observer
from spectra.display import DEFAULT_GAMMA, DEFAULT_LOG_MIN, DISPLAY_MAPPINGS
from spectra.sampling import PLACEMENTS

from .errors import SceneError
from .meshes import PRIMITIVES, Mesh, build_mesh, load_mesh_file, make_primitive, transform_matrix

MODES = ("spectral", "rgb", "exact")
SHADING_MODELS = ("flat", "gouraud", "phong")
SPECULAR_MODELS = ("phong", "blinn")
PROJECTIONS = ("perspective", "orthographic")
LIGHT_TYPES = ("point", "directional")
EXR_LAYOUTS = ("rgb", "xyz", "spectral")
NORMAL_MODES = ("angle", "average", "file")


@dataclass
class RenderSettings:
    """``[render]``: defaults for the command-line flags (which override them)."""

    width: int = 640
    height: int = 480
    mode: str = "spectral"
    samples: int | str = 31       # or "auto": chosen from the scene's spectra (target_de)
    target_de: float = 1.0        # ΔE2000 target of samples = "auto"
    placement: str = "box"
    observer: str = DEFAULT_OBSERVER  # a CIE XYZ observer (spectra.cmfs.XYZ_OBSERVERS)
    display: str = "srgb"
    exposure: float = 1.0
    gamma: float = DEFAULT_GAMMA
    log_min: float = DEFAULT_LOG_MIN
    background: Spectrum = field(default_factory=lambda: resolve_spectrum(0.0))
    exr_layout: str = "rgb"
    half: bool = False
    shading: str | None = None   # overrides every object's shading when set
    specular: str | None = None  # overrides every material's specular model when set
    white_balance: str | None = None  # colour-science CAT name, e.g. "CAT02"
    white: Spectrum | None = None     # adopted white for white balancing (default: first light)
    achromatic: bool = False


@dataclass
class Camera:
    """``[camera]``: a look-at camera. ``fov`` is the vertical field of view in degrees
    (perspective); ``height`` the view height in world units (orthographic); ``near`` the
    near clipping distance in world units."""

    eye: tuple[float, float, float] = (0.0, 0.0, 5.0)
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)
    fov: float = 40.0
    projection: str = "perspective"
    height: float = 2.0
    near: float = 0.01


@dataclass
class Ambient:
    """``[ambient]``: ambient light Ia, normalised to luminance ``intensity``."""

    spectrum: Spectrum
    intensity: float = 0.0


@dataclass
class Light:
    """``[[light]]``. ``direction`` is the way a directional light travels (unit vector);
    ``attenuation`` the (c1, c2, c3) of f = min(1 / (c1 + c2·d + c3·d²), 1), point lights."""

    type: str
    spectrum: Spectrum
    intensity: float
    position: tuple[float, float, float] | None = None
    direction: tuple[float, float, float] | None = None
    attenuation: tuple[float, float, float] = (1.0, 0.0, 0.0)
    name: str = ""


@dataclass
class Material:
    """``[material.<name>]``: Phong coefficients as spectra (reflectance factors)."""

    name: str
    kd: Spectrum
    ks: Spectrum
    ka: Spectrum
    shininess: float = 32.0
    specular: str = "phong"


@dataclass
class SceneObject:
    """``[[object]]`` after loading: a world-space mesh with its material and shading."""

    mesh: Mesh
    material: str
    shading: str = "phong"
    label: str = ""


@dataclass
class Scene:
    """A whole scene. ``path`` is the file it came from (None when built in Python)."""

    render: RenderSettings
    camera: Camera
    ambient: Ambient
    lights: list[Light]
    materials: dict[str, Material]
    objects: list[SceneObject]
    path: Path | None = None

    @property
    def name(self) -> str:
        return str(self.path) if self.path else "<scene>"


DEFAULT_MATERIAL = "default"
"""Material used by objects that name none: grey diffuse kd = 0.8, no specular."""


def default_material() -> Material:
    grey = resolve_spectrum(0.8)
    return Material(DEFAULT_MATERIAL, kd=grey, ks=resolve_spectrum(0.0), ka=grey,
                    shininess=32.0, specular="phong")


# ----------------------------------------------------------------------------- validation

class _Reader:
    """Reads typed values out of one TOML table, naming ``file: key`` in every error."""

    def __init__(self, table: Any, where: str, allowed: tuple[str, ...], source: str):
        self.where = where
        self.source = source
        if not isinstance(table, dict):
            raise self.error(f"expected a table, got {_describe(table)}")
        self.table = table
        for key in table:
            if key not in allowed:
                raise SceneError(f"{source}: {self._key(key)}: unknown key" + _suggest(key, allowed)
                                 + f"; known keys: {', '.join(allowed)}")

    def _key(self, key: str | None) -> str:
        if key is None:
            return self.where
        return f"{self.where}.{key}" if self.where else key

    def error(self, message: str, key: str | None = None) -> SceneError:
        return SceneError(f"{self.source}: {self._key(key)}: {message}")

    def loc(self, key: str) -> str:
        return f"{self.source}: {self._key(key)}"

    def has(self, key: str) -> bool:
        return key in self.table

    def raw(self, key: str, default: Any = None) -> Any:
        return self.table.get(key, default)

    def number(self, key: str, default: float, *, minimum: float | None = None,
               positive: bool = False, maximum: float | None = None) -> float:
        value = self.table.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(f"expected a number, got {_describe(value)}", key)
        x = float(value)
        if not math.isfinite(x):
            raise self.error(f"expected a finite number, got {value!r}", key)
        if positive and not x > 0:
            raise self.error(f"expected a number > 0, got {value!r}", key)
        if minimum is not None and x < minimum:
            raise self.error(f"expected a number >= {minimum:g}, got {value!r}", key)
        if maximum is not None and x > maximum:
            raise self.error(f"expected a number <= {maximum:g}, got {value!r}", key)
        return x

    def integer(self, key: str, default: int, *, minimum: int = 1) -> int:
        value = self.table.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(f"expected a whole number, got {_describe(value)}", key)
        if value < minimum:
            raise self.error(f"expected a whole number >= {minimum}, got {value}", key)
        return int(value)

    def boolean(self, key: str, default: bool) -> bool:
        value = self.table.get(key, default)
        if not isinstance(value, bool):
            raise self.error(f"expected true or false, got {_describe(value)}", key)
        return value

    def choice(self, key: str, default: str | None, choices: tuple[str, ...]) -> str | None:
        value = self.table.get(key, default)
        if value is None:
            return None
        if not isinstance(value, str) or value.lower() not in choices:
            hint = _suggest(str(value), choices) if isinstance(value, str) else ""
            raise self.error(f"expected one of {', '.join(map(repr, choices))}, got {value!r}{hint}", key)
        return value.lower()

    def string(self, key: str, default: str | None) -> str | None:
        value = self.table.get(key, default)
        if value is not None and not isinstance(value, str):
            raise self.error(f"expected a string, got {_describe(value)}", key)
        return value

    def vector(self, key: str, default: tuple[float, ...] | None, *, size: int = 3,
               non_negative: bool = False) -> tuple[float, ...] | None:
        value = self.table.get(key, default)
        if value is None:
            return None
        if (not isinstance(value, list | tuple) or len(value) != size
                or any(isinstance(v, bool) or not isinstance(v, int | float) for v in value)):
            raise self.error(f"expected a list of {size} numbers, got {_describe(value)}", key)
        out = tuple(float(v) for v in value)
        if not all(math.isfinite(v) for v in out):
            raise self.error(f"expected finite numbers, got {value!r}", key)
        if non_negative and any(v < 0 for v in out):
            raise self.error(f"expected numbers >= 0, got {value!r}", key)
        return out

    def spectrum(self, key: str, default: Any, base_dir: Path) -> Spectrum:
        value = self.table.get(key, default)
        try:
            return resolve_spectrum(value, base_dir=base_dir, where=self.loc(key))
        except SpectrumError as exc:
            raise SceneError(str(exc)) from None


def _describe(value: Any) -> str:
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, str):
        return f"the string {value!r}"
    return f"{type(value).__name__} {value!r}"


def _suggest(word: str, choices: Any) -> str:
    close = difflib.get_close_matches(str(word), list(choices), n=1, cutoff=0.5)
    return f" (did you mean {close[0]!r}?)" if close else ""


_TOP = ("render", "camera", "ambient", "light", "material", "object")
_RENDER = ("width", "height", "mode", "samples", "target_de", "placement", "observer", "display", "exposure",
           "gamma", "log_min", "background", "exr_layout", "half", "shading", "specular",
           "white_balance", "white", "achromatic")
_CAMERA = ("eye", "target", "up", "fov", "projection", "height", "near")
_AMBIENT = ("spectrum", "intensity")
_LIGHT = ("type", "position", "direction", "spectrum", "intensity", "attenuation", "name")
_MATERIAL = ("kd", "ks", "ka", "shininess", "specular")
_OBJECT = ("mesh", "material", "shading", "translate", "rotate", "scale", "normals", "params",
           "process", "name")


def load_scene(path: str | os.PathLike) -> Scene:
    """Read and validate a scene file; meshes are loaded and placed in world space.

    Raises :class:`SceneError` naming the file, the key and what was expected (with the line
    number for TOML syntax errors).
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise SceneError(f"{path}: scene file not found") from None
    except IsADirectoryError:
        raise SceneError(f"{path}: is a folder, expected a scene file (.toml)") from None
    except OSError as exc:
        raise SceneError(f"{path}: cannot read the scene file ({exc.strerror or exc})") from None
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise SceneError(f"{path}: not a text (UTF-8) file; expected a TOML scene") from None
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{path}: TOML syntax error: {exc}") from None
    return scene_from_dict(data, base_dir=path.parent, source=str(path), path=path)


def scene_from_dict(data: dict, *, base_dir: str | os.PathLike = ".", source: str = "<scene>",
                    path: Path | None = None) -> Scene:
    """Build a :class:`Scene` from the parsed TOML structure (Python callers may use this)."""
    base = Path(base_dir)
    top = _Reader(data, "", _TOP, source)
    render = _read_render(_Reader(top.raw("render", {}), "render", _RENDER, source), base)
    camera = _read_camera(_Reader(top.raw("camera", {}), "camera", _CAMERA, source))
    amb = _Reader(top.raw("ambient", {}), "ambient", _AMBIENT, source)
    ambient = Ambient(amb.spectrum("spectrum", "D65", base),
                      amb.number("intensity", 0.0, minimum=0.0))
    lights_raw = top.raw("light", [])
    if not isinstance(lights_raw, list):
        raise top.error("expected [[light]] entries (an array of tables)", "light")
    lights = [_read_light(_Reader(t, f"light[{i}]", _LIGHT, source), base)
              for i, t in enumerate(lights_raw)]
    materials_raw = top.raw("material", {})
    if not isinstance(materials_raw, dict):
        raise top.error("expected [material.<name>] tables", "material")
    materials = {name: _read_material(name, _Reader(t, f"material.{name}", _MATERIAL, source), base)
                 for name, t in materials_raw.items()}
    objects_raw = top.raw("object", [])
    if not isinstance(objects_raw, list):
        raise top.error("expected [[object]] entries (an array of tables)", "object")
    objects = [_read_object(_Reader(t, f"object[{i}]", _OBJECT, source), base, materials)
               for i, t in enumerate(objects_raw)]
    if any(o.material == DEFAULT_MATERIAL for o in objects) and DEFAULT_MATERIAL not in materials:
        materials[DEFAULT_MATERIAL] = default_material()
    return Scene(render, camera, ambient, lights, materials, objects, path)


def _read_render(r: _Reader, base: Path) -> RenderSettings:
    d = RenderSettings()
    s = RenderSettings(
        width=r.integer("width", d.width),
        height=r.integer("height", d.height),
        mode=r.choice("mode", d.mode, MODES),
        samples="auto" if r.raw("samples") == "auto" else r.integer("samples", d.samples),
        target_de=r.number("target_de", d.target_de, positive=True),
        placement=r.choice("placement", d.placement, tuple(PLACEMENTS)),
        observer=r.string("observer", d.observer),
        display=r.choice("display", d.display, DISPLAY_MAPPINGS),
        exposure=r.number("exposure", d.exposure, minimum=0.0),
        gamma=r.number("gamma", d.gamma, positive=True),
        log_min=r.number("log_min", d.log_min, positive=True, maximum=0.999999),
        background=r.spectrum("background", 0.0, base),
        exr_layout=r.choice("exr_layout", d.exr_layout, EXR_LAYOUTS),
        half=r.boolean("half", d.half),
        shading=r.choice("shading", None, SHADING_MODELS),
        specular=r.choice("specular", None, SPECULAR_MODELS),
        white_balance=r.string("white_balance", None),
        white=r.spectrum("white", None, base) if r.has("white") else None,
        achromatic=r.boolean("achromatic", d.achromatic),
    )
    if s.samples != "auto" and s.samples > 301:
        raise r.error(f"expected a whole number from 1 to 301 (the 1 nm grid), got {s.samples}", "samples")
    try:
        s.observer = xyz_observer(s.observer)
    except SpectrumError as exc:
        raise r.error(str(exc), "observer") from None
    if s.white_balance is not None:
        from spectra.colorimetry import chromatic_adaptation_names

        names = {n.lower(): n for n in chromatic_adaptation_names()}
        if s.white_balance.lower() not in names:
            raise r.error(f"unknown chromatic adaptation transform {s.white_balance!r}"
                          + _suggest(s.white_balance, chromatic_adaptation_names())
                          + f"; known: {', '.join(chromatic_adaptation_names())}", "white_balance")
        s.white_balance = names[s.white_balance.lower()]
    return s


def _read_camera(r: _Reader) -> Camera:
    d = Camera()
    cam = Camera(
        eye=r.vector("eye", d.eye), target=r.vector("target", d.target), up=r.vector("up", d.up),
        fov=r.number("fov", d.fov, positive=True, maximum=179.0),
        projection=r.choice("projection", d.projection, PROJECTIONS),
        height=r.number("height", d.height, positive=True),
        near=r.number("near", d.near, positive=True),
    )
    forward = np.subtract(cam.target, cam.eye)
    if not np.linalg.norm(forward) > 0:
        raise r.error("eye and target are the same point; the camera has no view direction", "target")
    up = np.asarray(cam.up)
    if not np.linalg.norm(up) > 0:
        raise r.error("up must not be the zero vector", "up")
    if np.linalg.norm(np.cross(forward / np.linalg.norm(forward), up / np.linalg.norm(up))) < 1e-9:
        raise r.error(f"up {list(cam.up)} is parallel to the view direction "
                      f"{list(np.round(forward, 6))}; choose another up vector", "up")
    return cam


def _read_light(r: _Reader, base: Path) -> Light:
    kind = r.choice("type", None, LIGHT_TYPES)
    if kind is None:
        raise r.error("missing; expected 'point' or 'directional'", "type")
    light = Light(
        type=kind,
        spectrum=r.spectrum("spectrum", "D65", base),
        intensity=r.number("intensity", 1.0, minimum=0.0),
        name=r.string("name", "") or r.where,
    )
    if kind == "point":
        if r.has("direction"):
            raise r.error("a point light has a position, not a direction", "direction")
        pos = r.vector("position", None)
        if pos is None:
            raise r.error("missing; a point light needs position = [x, y, z]", "position")
        light.position = pos
        light.attenuation = r.vector("attenuation", (1.0, 0.0, 0.0), non_negative=True)
    else:
        for key in ("position", "attenuation"):
            if r.has(key):
                raise r.error(f"a directional light has no {key} (it is infinitely far away)", key)
        direction = r.vector("direction", None)
        if direction is None:
            raise r.error("missing; a directional light needs direction = [x, y, z] "
                          "(the way the light travels)", "direction")
        n = float(np.linalg.norm(direction))
        if not n > 0:
            raise r.error("must not be the zero vector", "direction")
        light.direction = tuple(float(v) / n for v in direction)
    return light


def _read_material(name: str, r: _Reader, base: Path) -> Material:
    kd = r.spectrum("kd", 0.8, base)
    return Material(
        name=name,
        kd=kd,
        ks=r.spectrum("ks", 0.0, base),
        ka=r.spectrum("ka", r.raw("kd", 0.8), base) if not r.has("ka") else r.spectrum("ka", None, base),
        shininess=r.number("shininess", 32.0, minimum=0.0),
        specular=r.choice("specular", "phong", SPECULAR_MODELS),
    )


def _read_object(r: _Reader, base: Path, materials: dict[str, Material]) -> SceneObject:
    mesh_ref = r.raw("mesh")
    if not isinstance(mesh_ref, str) or not mesh_ref:
        raise r.error("missing or not a string; expected a primitive ("
                      + ", ".join(PRIMITIVES) + ") or a mesh file path", "mesh")
    material = r.string("material", DEFAULT_MATERIAL)
    if material != DEFAULT_MATERIAL and material not in materials:
        known = ", ".join(materials) or "none defined"
        raise r.error(f"no material named {material!r}" + _suggest(material, materials)
                      + f"; materials: {known}", "material")
    params = r.raw("params", {})
    if not isinstance(params, dict):
        raise r.error("expected a table of primitive parameters", "params")
    scale_raw = r.raw("scale", 1.0)
    if isinstance(scale_raw, list):
        scale: Any = r.vector("scale", None)
    else:
        scale = r.number("scale", 1.0)
    matrix = transform_matrix(r.vector("translate", (0.0, 0.0, 0.0)),
                              r.vector("rotate", (0.0, 0.0, 0.0)), scale, where=r.loc("scale"))
    normals = r.choice("normals", "angle", NORMAL_MODES)
    is_file = mesh_ref.lower() not in PRIMITIVES
    if is_file and not Path(mesh_ref).suffix:
        raise r.error(f"{mesh_ref!r} is neither a primitive nor a mesh file"
                      + _suggest(mesh_ref.lower(), PRIMITIVES) + "; primitives: "
                      + ", ".join(PRIMITIVES) + "; files: .obj, .ply, .stl, .glb, .gltf", "mesh")
    if is_file:
        if params:
            raise r.error("params are for primitives; a mesh file takes none", "params")
        file = Path(mesh_ref)
        relative_to = None if file.is_absolute() else base
        if relative_to is not None:
            file = base / file
        tm = load_mesh_file(file, process=r.boolean("process", True), where=r.loc("mesh"),
                            relative_to=relative_to)
    else:
        if r.has("process"):
            raise r.error("'process' applies to mesh files, not primitives", "process")
        tm = make_primitive(mesh_ref.lower(), params, where=r.loc("params"))
    mesh = build_mesh(tm, matrix=matrix, normals=normals, where=r.loc("normals"))
    return SceneObject(mesh=mesh, material=material,
                       shading=r.choice("shading", "phong", SHADING_MODELS),
                       label=r.string("name", None) or f"{r.where} ({mesh_ref})")
