"""Scene files (TOML) → plain dataclasses, validated.

Every error is a :class:`~engine.errors.SceneError` whose message starts with
``<file>: <key>:`` and says what was found and what was expected; unknown keys come with the
closest known key. The file format is documented in the README ("Scene files") and in
``DESIGN.md``; the defaults live in the dataclasses below.
"""

from __future__ import annotations

import math
import numbers
import os
import tomllib
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from spectra import (DEFAULT_RANGE, FULL_RANGE, GRID_SIZE, Spectrum, SpectrumError, WavelengthRange,
                     resolve_spectrum, wavelength_range)
from spectra.cmfs import DEFAULT_OBSERVER, xyz_observer
from spectra.display import DEFAULT_GAMMA, DEFAULT_LOG_MIN, DISPLAY_MAPPINGS
from spectra.sampling import PLACEMENTS

from .errors import SceneError
from .values import as_bool as _as_bool
from .values import as_choice as _as_choice
from .values import as_int as _as_int
from .values import as_number as _as_number
from .values import as_string as _as_string
from .values import as_vector as _as_vector
from .values import describe as _describe
from .values import field_error as _field_error
from .values import suggest as _suggest
from .meshes import (PRIMITIVES, Mesh, build_mesh, load_mesh_file, make_primitive, primitive_arrays,
                     surface_mesh, transform_matrix)
from .tjunctions import fix_t_junctions

MODES = ("spectral", "rgb", "exact")
SHADING_MODELS = ("flat", "gouraud", "phong")
SPECULAR_MODELS = ("phong", "blinn")
PROJECTIONS = ("perspective", "orthographic")
LIGHT_TYPES = ("point", "directional", "spot", "area")
AREA_SHAPES = ("rect", "disk")
MAX_AREA_SAMPLES = 4096
"""Largest number of point-light samples of an area light (``samples``)."""
EXR_LAYOUTS = ("rgb", "xyz", "spectral")
NORMAL_MODES = ("angle", "average", "file", "surface")
INTERPOLATIONS = ("perspective", "affine")
"""How attributes are interpolated across a triangle on screen (docs/shading.md, "Interpolation
problems"): perspective-correct (1/w-weighted) or affine (screen-space linear)."""
GOURAUD_RULES = ("barycentric", "scanline")
"""How Gouraud faces interpolate their vertex colours: over each triangle, or along a polygon's
edges and then across each scanline (docs/shading.md, "Interpolation problems")."""
MAX_SAMPLES = 301
"""Largest number of wavelength samples over the default 400–700 nm (the 1 nm grid); over
another ``wavelengths`` range, its number of 1 nm values (at most 471, 360–830 nm)."""


# ----------------------------------------------------------------------------- field checks
#
# The dataclasses below check every field on assignment, in their generated ``__init__`` as
# well as afterwards (``scene.materials["red"].kd = "colorchecker:blue"``): each converter
# takes the value and the field's name for messages (``material.red.kd``) and returns the
# stored value (a Spectrum for any spectrum reference, a float for a number, a tuple for a
# vector) or raises SceneError naming the field and what was expected. The scene-file reader
# validates first, with the file name in its messages, so these only catch Python callers.

def _as_spectrum(value: Any, where: str, base_dir: Path | None = None) -> Spectrum:
    """Any spectrum reference (:func:`spectra.resolve_spectrum`: a number, a name,
    ``"colorchecker:<patch>"``, ``{csv = ...}``, ``{rgb = [...]}``, a Spectrum, ...) → a
    :class:`Spectrum` whose ``values`` are (301,) finite and >= 0 (400–700 nm, 1 nm)."""
    if isinstance(value, Spectrum):
        v, full = value.values, value.full
        if not (isinstance(v, np.ndarray) and v.shape == (GRID_SIZE,) and np.all(np.isfinite(v))
                and np.all(v >= 0) and isinstance(full, np.ndarray)
                and full.shape == (FULL_RANGE.size,) and np.all(np.isfinite(full)) and np.all(full >= 0)):
            raise _field_error(where, f"Spectrum {value.label!r}: expected {GRID_SIZE} finite "
                                      "values >= 0 (400–700 nm at 1 nm)")
        return value
    try:
        return resolve_spectrum(value, base_dir=base_dir, where=where)
    except SpectrumError as exc:
        raise SceneError(str(exc)) from None
    except OverflowError:  # an integer beyond float64 inside a reference
        raise _field_error(where, f"spectrum {value!r}: a number is too large (beyond ±1.8e308); "
                                  "expected finite numbers") from None


def _as_textures(value: Any, where: str) -> dict:
    """A dict of coefficient name ("ka", "kd", "ks", "kt") → :class:`~engine.textures.Texture`."""
    from .textures import TEXTURED_COEFFICIENTS, TRANSMITTANCE, Texture

    if not isinstance(value, dict):
        raise _field_error(where, f"expected a dict of coefficient → Texture, got {_describe(value)}")
    keys = TEXTURED_COEFFICIENTS + (TRANSMITTANCE,)
    for key, tex in value.items():
        if key not in keys or not isinstance(tex, Texture):
            raise _field_error(where, f"expected keys {', '.join(keys)} with "
                                      f"engine.textures.Texture values, got {key!r}: {_describe(tex)}")
    return dict(value)


def _as_optional_spectrum(value: Any, where: str) -> Spectrum | None:
    return None if value is None else _as_spectrum(value, where)


def _as_samples(value: Any, where: str) -> int | str:
    if isinstance(value, str) and value.lower() == "auto":
        return "auto"
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise _field_error(where, f"expected 'auto' or a whole number from 1 to {MAX_SAMPLES}, "
                                  f"got {_describe(value)}")
    return _as_int(value, where, minimum=1, maximum=FULL_RANGE.size)


def _as_wavelengths(value: Any, where: str) -> WavelengthRange:
    """``[start, end]`` nm (whole numbers, 360 <= start < end <= 830) or a WavelengthRange →
    a :class:`spectra.WavelengthRange`."""
    try:
        return wavelength_range(value, where)
    except SpectrumError as exc:
        raise SceneError(str(exc)) from None


def _as_white_balance(value: Any, where: str) -> str | None:
    """None, or a colour-science CAT name (any case) → its canonical spelling."""
    if value is None:
        return None
    from spectra.colorimetry import chromatic_adaptation_names

    known = chromatic_adaptation_names()
    names = {n.lower(): n for n in known}
    if not isinstance(value, str) or value.lower() not in names:
        hint = _suggest(value, known) if isinstance(value, str) else ""
        raise _field_error(where, f"unknown chromatic adaptation transform {value!r}{hint}; "
                                  f"known: {', '.join(known)}")
    return names[value.lower()]


def _as_colourspace(value: Any, where: str) -> str:
    """A colour-science RGB colourspace name (any case, or an alias) → its canonical name."""
    from spectra.colourspaces import resolve_colourspace

    try:
        return resolve_colourspace(value)
    except SpectrumError as exc:
        raise _field_error(where, str(exc)) from None


def _as_rgb_space(value: Any, where: str) -> str:
    """RGB mode's rendering primaries: "XYZ" or a colour-science RGB colourspace name."""
    from spectra.sampling import resolve_rgb_space

    try:
        return resolve_rgb_space(value)
    except SpectrumError as exc:
        raise _field_error(where, str(exc)) from None


def _as_rgb_prefilter(value: Any, where: str) -> str:
    """RGB mode's prefiltering: "none", "dominant" or a light's name (checked against the
    scene's lights when rendering)."""
    if not isinstance(value, str) or not value.strip():
        raise _field_error(where, f"expected 'none', 'dominant' or the name of a light of the "
                                  f"scene, got {_describe(value)}")
    low = value.strip().lower()
    return low if low in ("none", "dominant") else value.strip()


def _as_cat(value: Any, where: str) -> str:
    """A colour-science chromatic adaptation transform name (any case) → its canonical name."""
    from spectra.colourspaces import resolve_cat

    if not isinstance(value, str):
        raise _field_error(where, f"expected the name of a chromatic adaptation transform, "
                                  f"got {_describe(value)}")
    try:
        return resolve_cat(value)
    except SpectrumError as exc:
        raise _field_error(where, str(exc)) from None


def _as_sensor(value: Any, where: str, base_dir: Path | None = None) -> Any:
    """None, or a camera's sensitivities (:func:`spectra.sensors.resolve_sensor`: a
    colour-science name, ``{csv = ...}``, a Sensor) → a :class:`spectra.sensors.Sensor`."""
    if value is None:
        return None
    from spectra.sensors import resolve_sensor

    try:
        return resolve_sensor(value, base_dir=base_dir, where=where)
    except SpectrumError as exc:
        raise SceneError(str(exc)) from None


def _as_optional_number(value: Any, where: str, **bounds: Any) -> float | None:
    return None if value is None else _as_number(value, where, **bounds)


def _as_size(value: Any, where: str) -> tuple[float, float] | None:
    """None, or two finite numbers > 0 (a rectangle's width and height) → a tuple."""
    if value is None:
        return None
    if isinstance(value, str | bytes | dict) or not hasattr(value, "__len__") or len(value) != 2:
        raise _field_error(where, f"expected a list of 2 numbers [w, h] > 0, got {_describe(value)}")
    return tuple(_as_number(v, f"{where}[{i}]", positive=True) for i, v in enumerate(value))


def _as_transmittance(value: Any, where: str, base_dir: Path | None = None) -> Spectrum:
    """A spectrum reference whose values are transmittances: between 0 and 1 everywhere."""
    spectrum = _as_spectrum(value, where, base_dir)
    i = int(np.argmax(spectrum.full))  # every wavelength a render may use, 360–830 nm
    if spectrum.full[i] > 1.0:
        raise _field_error(where, f"a transmittance must be between 0 and 1 at every wavelength; "
                                  f"{spectrum.label!r} reaches {spectrum.full[i]:.6g} at "
                                  f"{FULL_RANGE.start + i:g} nm")
    return spectrum


def _as_observer(value: Any, where: str) -> str:
    """A CIE XYZ observer's name (any case, or a colour-science alias) → colour-science's name."""
    if not isinstance(value, str):
        raise _field_error(where, f"expected the name of a CIE XYZ observer, got {_describe(value)}")
    try:
        return xyz_observer(value)
    except SpectrumError as exc:
        raise _field_error(where, str(exc)) from None


def _as_instance(cls: type, what: str):
    def check(value: Any, where: str) -> Any:
        if not isinstance(value, cls):
            raise _field_error(where, f"expected {what}, got {_describe(value)}")
        return value
    return check


class _Checked:
    """Base of the scene dataclasses: assignments go through the class's ``_checks``
    (field name → converter(value, where)), so a bad value fails where it is set, with a
    :class:`SceneError` naming the field (``material.red.kd: ...``)."""

    _checks: dict[str, Callable[[Any, str], Any]] = {}

    def __setattr__(self, name: str, value: Any) -> None:
        check = self._checks.get(name)
        if check is not None:
            value = check(value, self._field_name(name))
        object.__setattr__(self, name, value)

    def _field_name(self, key: str) -> str:
        return key


@dataclass(repr=False)
class RenderSettings(_Checked):
    """``[render]``: defaults for the command-line flags (which override them).

    ``width``, ``height`` in pixels; ``background`` a spectrum reference seen as a reflectance
    under unit-luminance D65; ``white`` the adopted white of ``white_balance`` (a spectrum
    reference, default the first light). Every field is checked when it is set."""

    width: int = 640
    height: int = 480
    mode: str = "spectral"
    samples: int | str = 31       # or "auto": chosen from the scene's spectra (target_de)
    target_de: float = 1.0        # ΔE2000 target of samples = "auto"
    placement: str = "box"
    observer: str = DEFAULT_OBSERVER  # a CIE XYZ observer (spectra.cmfs.XYZ_OBSERVERS)
    background: Spectrum = field(default_factory=lambda: resolve_spectrum(0.0))
    shading: str | None = None   # overrides every object's shading when set
    specular: str | None = None  # overrides every material's specular model when set
    white_balance: str | None = None  # colour-science CAT name, e.g. "CAT02"
    white: Spectrum | None = None     # adopted white for white balancing (default: first light)
    achromatic: bool = False
    sensor: Any = None                # a spectra.sensors.Sensor: camera RGB instead of XYZ
    rgb_space: str = "sRGB"           # RGB mode: the rendering primaries (docs/rgb-strategies.md)
    rgb_prefilter: str = "none"       # RGB mode: none, dominant or a light's name
    interpolation: str = "perspective"  # or "affine": screen-space linear (docs/shading.md)
    gouraud: str = "barycentric"      # or "scanline": along polygon edges, then across spans
    wavelengths: WavelengthRange = DEFAULT_RANGE  # the integral's range, 1 nm grid in 360–830 nm

    _checks = {
        "width": _as_int, "height": _as_int, "samples": _as_samples,
        "mode": partial(_as_choice, choices=MODES),
        "target_de": partial(_as_number, positive=True),
        "placement": partial(_as_choice, choices=tuple(PLACEMENTS)),
        "observer": _as_observer,
        "background": _as_spectrum, "white": _as_optional_spectrum,
        "achromatic": _as_bool,
        "shading": partial(_as_choice, choices=SHADING_MODELS, optional=True),
        "specular": partial(_as_choice, choices=SPECULAR_MODELS, optional=True),
        "white_balance": _as_white_balance,
        "sensor": _as_sensor,
        "rgb_space": _as_rgb_space,
        "rgb_prefilter": _as_rgb_prefilter,
        "interpolation": partial(_as_choice, choices=INTERPOLATIONS),
        "gouraud": partial(_as_choice, choices=GOURAUD_RULES),
        "wavelengths": _as_wavelengths,
    }

    def _field_name(self, key: str) -> str:
        return f"render.{key}"

    def __setattr__(self, name: str, value: Any) -> None:
        # samples beyond the range's size: checked when set on a built settings object (in
        # __init__ samples is set before wavelengths; a render checks them together)
        if name == "samples" and "wavelengths" in self.__dict__:
            size = self.wavelengths.size
            if isinstance(value, numbers.Integral) and not isinstance(value, bool) and value > size:
                raise _field_error("render.samples", f"expected 'auto' or a whole number from 1 to "
                                                     f"{size} (the 1 nm grid over {self.wavelengths}), "
                                                     f"got {value}")
        super().__setattr__(name, value)

    def __repr__(self) -> str:
        s = self
        n = f" N={s.samples} {s.placement}" if s.mode == "spectral" else ""
        extra = "".join(f", {k}={getattr(s, k)!r}" for k in ("shading", "specular", "white_balance")
                        if getattr(s, k) is not None)
        extra += "".join(f", {k}={getattr(s, k)!r}" for k, d in (("interpolation", "perspective"),
                                                                 ("gouraud", "barycentric"))
                         if getattr(s, k) != d)
        extra += f", sensor {s.sensor.name!r}" if s.sensor is not None else ""
        extra += f", {s.wavelengths}" if not s.wavelengths.is_default else ""
        return (f"RenderSettings({s.width}×{s.height} {s.mode}{n}, "
                f"background {s.background.label!r}{extra})")


@dataclass(repr=False)
class OutputSettings(_Checked):
    """How a render is written (the file keys ``display``, ``exposure``, ``gamma``,
    ``log_min``, ``exr_layout``, ``half``, ``colourspace``, ``cat`` of ``[render]``): the PNG
    display mapping and its parameters, the exposure (a factor on the scene-linear image, PNG
    and EXR), the EXR layout and half floats, and the RGB colourspace of the output with the
    CAT that adapts D65 to its white (docs/colour.md, "Output colourspaces"). They do not
    change the render; :func:`engine.output.save_result` takes overrides of them. Every field
    is checked when it is set."""

    display: str = "srgb"
    exposure: float = 1.0
    gamma: float = DEFAULT_GAMMA
    log_min: float = DEFAULT_LOG_MIN
    exr_layout: str = "rgb"
    half: bool = False
    colourspace: str = "sRGB"  # any colour.RGB_COLOURSPACES name
    cat: str = "CAT02"         # D65 → the colourspace's white, when they differ

    _checks = {
        "display": partial(_as_choice, choices=DISPLAY_MAPPINGS),
        "exposure": partial(_as_number, minimum=0.0),
        "gamma": partial(_as_number, positive=True),
        "log_min": partial(_as_number, positive=True, below=1.0),
        "exr_layout": partial(_as_choice, choices=EXR_LAYOUTS),
        "half": _as_bool,
        "colourspace": _as_colourspace,
        "cat": _as_cat,
    }

    def _field_name(self, key: str) -> str:
        return f"output.{key}"

    def __repr__(self) -> str:
        s = self
        space = f", {s.colourspace} ({s.cat})" if s.colourspace != "sRGB" else ""
        return (f"OutputSettings(display {s.display}, exposure {s.exposure:g}, EXR {s.exr_layout}"
                f"{' half' if s.half else ''}{space})")


@dataclass
class Camera(_Checked):
    """``[camera]``: a look-at camera. ``eye``, ``target`` are world points and ``up`` a world
    direction (3 numbers each); ``fov`` is the vertical field of view in degrees
    (perspective, 0 < fov <= 179); ``height`` the view height in world units (orthographic);
    ``near`` the near clipping distance in world units. Every field is checked when it is
    set; that eye and target differ and up is not along the view is checked at render."""

    eye: tuple[float, float, float] = (0.0, 0.0, 5.0)
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)
    up: tuple[float, float, float] = (0.0, 1.0, 0.0)
    fov: float = 40.0
    projection: str = "perspective"
    height: float = 2.0
    near: float = 0.01

    _checks = {
        "eye": _as_vector, "target": _as_vector, "up": _as_vector,
        "fov": partial(_as_number, positive=True, maximum=179.0),
        "projection": partial(_as_choice, choices=PROJECTIONS),
        "height": partial(_as_number, positive=True),
        "near": partial(_as_number, positive=True),
    }

    def _field_name(self, key: str) -> str:
        return f"camera.{key}"


@dataclass(repr=False)
class Ambient(_Checked):
    """``[ambient]``: ambient light Ia (a spectrum reference), normalised to luminance
    ``intensity`` (>= 0)."""

    spectrum: Spectrum
    intensity: float = 0.0

    _checks = {"spectrum": _as_spectrum, "intensity": partial(_as_number, minimum=0.0)}

    def _field_name(self, key: str) -> str:
        return f"ambient.{key}"

    def __repr__(self) -> str:
        return f"Ambient({self.spectrum.label!r}, intensity {self.intensity:g})"


@dataclass(repr=False)
class Light(_Checked):
    """``[[light]]``. ``spectrum`` a spectrum reference, normalised to luminance ``intensity``
    (>= 0); ``position`` a world point (point, spot and area lights: an area light's centre);
    ``direction`` the way the light travels, normalised to a unit vector when set (directional
    lights; a spot light's axis; an area light's emitting normal); ``attenuation`` the (c1,
    c2, c3) >= 0 of f = min(1 / (c1 + c2·d + c3·d²), 1), point, spot and area lights, d in
    world units; ``shadows`` whether opaque surfaces between a point and the light block it.

    Spot lights: ``cone`` the half-angle in degrees (0 < cone <= 180) at which the light
    ends, ``falloff`` the degrees (0 <= falloff <= cone) of a smooth edge inside the cone.
    Area lights: ``shape`` "rect" (``size`` = (w, h) > 0, ``up`` orienting h; default world
    +y projected onto the light's plane, +z when the normal is ±y) or "disk" (``radius`` >
    0), ``samples`` K point-light samples (1 to 4096, default 16). docs/scene-format.md has
    the full contract."""

    type: str
    spectrum: Spectrum
    intensity: float
    position: tuple[float, float, float] | None = None
    direction: tuple[float, float, float] | None = None
    attenuation: tuple[float, float, float] = (1.0, 0.0, 0.0)
    name: str = ""
    shadows: bool = True
    cone: float | None = None
    falloff: float = 0.0
    shape: str | None = None
    size: tuple[float, float] | None = None
    radius: float | None = None
    up: tuple[float, float, float] | None = None
    samples: int = 16

    _checks = {
        "type": partial(_as_choice, choices=LIGHT_TYPES),
        "spectrum": _as_spectrum,
        "intensity": partial(_as_number, minimum=0.0),
        "position": partial(_as_vector, optional=True),
        "direction": partial(_as_vector, optional=True, unit=True),
        "attenuation": partial(_as_vector, non_negative=True),
        "name": _as_string,
        "shadows": _as_bool,
        "cone": partial(_as_optional_number, positive=True, maximum=180.0),
        "falloff": partial(_as_number, minimum=0.0, maximum=180.0),
        "shape": partial(_as_choice, choices=AREA_SHAPES, optional=True),
        "size": _as_size,
        "radius": partial(_as_optional_number, positive=True),
        "up": partial(_as_vector, optional=True, unit=True),
        "samples": partial(_as_int, minimum=1, maximum=MAX_AREA_SAMPLES),
    }

    def _field_name(self, key: str) -> str:
        name = self.__dict__.get("name")
        return f"light {name!r}.{key}" if name else f"light.{key}"

    def __repr__(self) -> str:
        where = (f"at {list(self.position)}" if self.type != "directional" and self.position is not None
                 else f"direction {[round(v, 4) for v in self.direction]}"
                 if self.direction is not None else "unplaced")
        extra = ""
        if self.type == "spot":
            extra = f", cone {self.cone:g}°, falloff {self.falloff:g}°" if self.cone is not None else ""
        elif self.type == "area":
            extent = (f"{self.size[0]:g}×{self.size[1]:g}" if self.shape == "rect" and self.size
                      else f"radius {self.radius:g}" if self.radius is not None else "")
            extra = f", {self.shape} {extent}, {self.samples} samples"
        return (f"Light({self.name!r}, {self.type} {self.spectrum.label!r}, intensity "
                f"{self.intensity:g}, {where}{extra}{'' if self.shadows else ', no shadows'})")


@dataclass(repr=False)
class Material(_Checked):
    """``[material.<name>]``: Phong coefficients as spectra (reflectance factors, any spectrum
    reference; >= 0, values above 1 are accepted with a note: energy-non-conserving Phong
    materials are legal), ``shininess`` the Phong exponent n >= 0, ``specular`` "phong" or
    "blinn", ``kt`` a spectral transmittance in [0, 1] (default 0: opaque; a surface with
    kt > 0 lets kt times the radiance from behind it through, and filters the light that
    passes it on its way to other surfaces). ``textures`` maps "ka", "kd", "ks", "kt" to a
    :class:`~engine.textures.Texture` that replaces that coefficient per pixel (the
    coefficient's Spectrum then holds the texture's mean, clipped to 1 for kt, for notes,
    ``info`` and whether the material transmits; :func:`engine.textures.representative_spectrum`)."""

    name: str
    kd: Spectrum
    ks: Spectrum
    ka: Spectrum
    shininess: float = 32.0
    specular: str = "phong"
    kt: Spectrum = field(default_factory=lambda: resolve_spectrum(0.0))
    textures: dict = field(default_factory=dict)

    _checks = {
        "name": _as_string,
        "kd": _as_spectrum, "ks": _as_spectrum, "ka": _as_spectrum,
        "shininess": partial(_as_number, minimum=0.0),
        "specular": partial(_as_choice, choices=SPECULAR_MODELS),
        "kt": _as_transmittance,
        "textures": _as_textures,
    }

    @property
    def transmits(self) -> bool:
        """Whether the material lets light through: kt > 0 somewhere in 360–830 nm, or kt is
        a texture."""
        return bool(np.any(self.kt.full > 0)) or "kt" in self.textures

    def _field_name(self, key: str) -> str:
        name = self.__dict__.get("name")
        return f"material.{name}.{key}" if name else f"material.{key}"

    def __repr__(self) -> str:
        kt = f", kt={self.kt.label!r}" if self.transmits else ""
        return (f"Material({self.name!r}, kd={self.kd.label!r}, ks={self.ks.label!r}, "
                f"ka={self.ka.label!r}, shininess={self.shininess:g}, specular={self.specular!r}{kt})")


@dataclass(repr=False)
class SceneObject(_Checked):
    """``[[object]]`` after loading: a world-space mesh with its material and shading.

    The fields are named like the scene file's keys: ``material`` is the name of a material
    of the scene, ``name`` the object's ``name`` (for messages, ``info`` and ``compare``;
    from a file without one, ``"object[<i>] (<mesh>)"``). The file's ``mesh``, ``params``,
    ``translate``, ``rotate``, ``scale``, ``normals``, ``process`` and ``fix_t_junctions``
    are baked into ``mesh``."""

    mesh: Mesh
    material: str
    shading: str = "phong"
    name: str = ""

    _checks = {
        "mesh": _as_instance(Mesh, "an engine.meshes.Mesh"),
        "material": _as_string,
        "shading": partial(_as_choice, choices=SHADING_MODELS),
        "name": _as_string,
    }

    def _field_name(self, key: str) -> str:
        name = self.__dict__.get("name")
        return f"object {name!r}.{key}" if name else f"object.{key}"

    @property
    def label(self) -> str:
        """Deprecated alias of :attr:`name` (read-only)."""
        warnings.warn("SceneObject.label is deprecated; use SceneObject.name (the scene "
                      "file's key)", DeprecationWarning, stacklevel=2)
        return self.name

    def __repr__(self) -> str:
        return (f"SceneObject({self.name!r}, {self.mesh.faces.shape[0]} triangles, "
                f"material {self.material!r}, {self.shading})")


@dataclass(repr=False)
class Scene(_Checked):
    """A whole scene. ``path`` is the file it came from (None when built in Python).

    The containers (``lights``, ``materials``, ``objects``) can be changed in place; what is
    in them is checked by :func:`check_scene` at render time."""

    render: RenderSettings
    camera: Camera
    ambient: Ambient
    lights: list[Light]
    materials: dict[str, Material]
    objects: list[SceneObject]
    path: Path | None = None
    output: OutputSettings = field(default_factory=OutputSettings)

    _checks = {
        "render": _as_instance(RenderSettings, "a RenderSettings"),
        "output": _as_instance(OutputSettings, "an OutputSettings"),
        "camera": _as_instance(Camera, "a Camera"),
        "ambient": _as_instance(Ambient, "an Ambient"),
        "lights": _as_instance(list | tuple, "a list of Light"),
        "materials": _as_instance(dict, "a dict of name → Material"),
        "objects": _as_instance(list | tuple, "a list of SceneObject"),
    }

    def _field_name(self, key: str) -> str:
        return f"scene.{key}"

    @property
    def name(self) -> str:
        return str(self.path) if self.path else "<scene>"

    def __repr__(self) -> str:
        triangles = sum(o.mesh.faces.shape[0] for o in self.objects if isinstance(o, SceneObject))
        return "\n".join([
            f"<Scene {self.name}",
            f"  {self.render!r}; {self.output!r}",
            f"  lights ({len(self.lights)}): " + _names_list(
                [l.name if isinstance(l, Light) else repr(l) for l in self.lights]),
            f"  materials ({len(self.materials)}): " + _names_list(list(self.materials)),
            f"  objects ({len(self.objects)}, {triangles} triangles): " + _names_list(
                [o.name if isinstance(o, SceneObject) else repr(o) for o in self.objects]) + ">",
        ])


def _names_list(names: list[str], limit: int = 6, width: int = 90) -> str:
    """``a, b, c, … (+N more)``: at most ``limit`` names and about ``width`` characters."""
    shown: list[str] = []
    for n in names[:limit]:
        n = n if len(n) <= 30 else n[:29] + "…"
        if shown and len(", ".join(shown + [n])) > width:
            break
        shown.append(n)
    rest = len(names) - len(shown)
    return (", ".join(shown) or "none") + (f", … (+{rest} more)" if rest else "")


DEFAULT_MATERIAL = "default"
"""Material used by objects that name none: grey diffuse kd = 0.8, no specular."""


def default_material() -> Material:
    grey = resolve_spectrum(0.8)
    return Material(DEFAULT_MATERIAL, kd=grey, ks=resolve_spectrum(0.0), ka=grey,
                    shininess=32.0, specular="phong")


def check_scene(scene: Scene) -> None:
    """Check what the field checks cannot see, before a render: the contents of the
    ``lights``, ``materials`` and ``objects`` containers (which can be changed in place),
    that point lights have a position and directional ones a direction, that every object's
    material exists, and the camera's view frame. Raises :class:`SceneError` starting with
    ``<scene name>: `` and naming the item (``objects[2].material``)."""
    if not isinstance(scene, Scene):
        raise SceneError(f"expected an engine.scene.Scene, got {_describe(scene)}")
    where = scene.name
    for i, light in enumerate(scene.lights):
        if not isinstance(light, Light):
            raise SceneError(f"{where}: lights[{i}]: expected a Light, got {_describe(light)}")
        problem = light_problem(light)
        if problem is not None:
            raise SceneError(f"{where}: lights[{i}] ({light.name or 'unnamed'}).{problem[0]}: "
                             f"{problem[1]}")
    for key, m in scene.materials.items():
        if not isinstance(key, str) or not isinstance(m, Material):
            raise SceneError(f"{where}: materials[{key!r}]: expected a Material named by a string, "
                             f"got {_describe(m)}")
    for i, obj in enumerate(scene.objects):
        if not isinstance(obj, SceneObject):
            raise SceneError(f"{where}: objects[{i}]: expected a SceneObject, got {_describe(obj)}")
        if obj.material not in scene.materials:
            hint = (" (add engine.scene.default_material() as materials['default'])"
                    if obj.material == DEFAULT_MATERIAL else _suggest(obj.material, scene.materials))
            raise SceneError(f"{where}: objects[{i}] ({obj.name or 'unnamed'}).material: no material "
                             f"named {obj.material!r}{hint}; materials: "
                             f"{', '.join(scene.materials) or 'none'}")
    for i, obj in enumerate(scene.objects):
        m = scene.materials[obj.material]
        if m.textures and obj.mesh.uvs is None:
            raise SceneError(f"{where}: objects[{i}].material: {_no_uvs_message(obj, m)}")
    problem = camera_problem(scene.camera)
    if problem is not None:
        raise SceneError(f"{where}: camera.{problem[0]}: {problem[1]}")


_LIGHT_NEEDS = {"point": ("position",), "directional": ("direction",),
                "spot": ("position", "direction", "cone"), "area": ("position", "direction", "shape")}


def light_problem(light: Light) -> tuple[str, str] | None:
    """What a light of its type lacks or gets wrong, as (key, message), or None: the keys its
    type needs (point: position; directional: direction; spot: position, direction, cone;
    area: position, direction, shape and size or radius), falloff <= cone, and an area
    light's up vector not along its normal."""
    for key in _LIGHT_NEEDS[light.type]:
        if getattr(light, key) is None:
            what = "[x, y, z]" if key in ("position", "direction") else (
                "a half-angle in degrees" if key == "cone" else "'rect' or 'disk'")
            return key, f"missing; a {light.type} light needs {key} = {what}"
    if light.type == "spot" and light.falloff > light.cone:
        return "falloff", (f"{light.falloff:g}° is wider than the cone ({light.cone:g}°); expected "
                           "0 <= falloff <= cone")
    if light.type == "area":
        key = "size" if light.shape == "rect" else "radius"
        if getattr(light, key) is None:
            what = "[w, h] (two lengths > 0)" if key == "size" else "a length > 0"
            return key, f"missing; a {light.shape} area light needs {key} = {what}"
        if light.up is not None and abs(float(np.dot(light.up, light.direction))) > 1.0 - 1e-9:
            return "up", (f"up {list(light.up)} is along the light's direction "
                          f"{list(light.direction)}; expected a vector across it")
    return None


def scene_notes(scene: Scene) -> list[str]:
    """What a render of ``scene`` should tell the user about its input: coefficients above 1
    (kd, ks or ka of a material an object uses). Such materials reflect more light than
    they receive; Phong allows them, so they are rendered as given, never refused."""
    notes = []
    used = {o.material for o in scene.objects}
    wavelengths = scene.render.wavelengths
    for name, m in scene.materials.items():
        if name not in used:
            continue
        over = []
        for key in ("kd", "ks", "ka"):
            spectrum = getattr(m, key)
            values = spectrum.on(wavelengths)
            i = int(np.argmax(values))
            peak = values[i]
            if peak > 1.0:
                over.append(f"{key} = {peak:.4g}" if spectrum.is_constant
                            else f"{key} up to {peak:.4g} (at {wavelengths.start + i:g} nm)")
        if over:
            notes.append(f"material {name}: {', '.join(over)} exceeds 1: not energy-conserving "
                         "(legal in Phong, rendered as given)")
    return notes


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
        return _as_number(self.table.get(key, default), self.loc(key), minimum=minimum,
                          positive=positive, maximum=maximum)

    def integer(self, key: str, default: int, *, minimum: int = 1) -> int:
        return _as_int(self.table.get(key, default), self.loc(key), minimum=minimum)

    def boolean(self, key: str, default: bool) -> bool:
        return _as_bool(self.table.get(key, default), self.loc(key))

    def choice(self, key: str, default: str | None, choices: tuple[str, ...]) -> str | None:
        return _as_choice(self.table.get(key, default), self.loc(key), choices, optional=True)

    def string(self, key: str, default: str | None) -> str | None:
        value = self.table.get(key, default)
        return None if value is None else _as_string(value, self.loc(key))

    def vector(self, key: str, default: tuple[float, ...] | None, *, size: int = 3,
               non_negative: bool = False) -> tuple[float, ...] | None:
        return _as_vector(self.table.get(key, default), self.loc(key), optional=True,
                          non_negative=non_negative, size=size)

    def spectrum(self, key: str, default: Any, base_dir: Path) -> Spectrum:
        return _as_spectrum(self.table.get(key, default), self.loc(key), base_dir)



_TOP = ("render", "camera", "ambient", "light", "material", "object")
_RENDER = ("width", "height", "mode", "samples", "target_de", "placement", "observer", "display", "exposure",
           "gamma", "log_min", "background", "exr_layout", "half", "shading", "specular",
           "white_balance", "white", "achromatic", "colourspace", "cat", "sensor",
           "rgb_space", "rgb_prefilter", "wavelengths", "interpolation", "gouraud")
_CAMERA = ("eye", "target", "up", "fov", "projection", "height", "near")
_AMBIENT = ("spectrum", "intensity")
_LIGHT = ("type", "position", "direction", "spectrum", "intensity", "attenuation", "name", "shadows",
          "cone", "falloff", "shape", "size", "radius", "up", "samples")
_MATERIAL = ("kd", "ks", "ka", "shininess", "specular", "kt")
# keys only some light types take, and the types that take them
_LIGHT_TYPE_KEYS = {"position": ("point", "spot", "area"), "attenuation": ("point", "spot", "area"),
                    "direction": ("directional", "spot", "area"), "cone": ("spot",),
                    "falloff": ("spot",), "shape": ("area",), "size": ("area",),
                    "radius": ("area",), "up": ("area",), "samples": ("area",)}
_OBJECT = ("mesh", "material", "shading", "translate", "rotate", "scale", "normals", "params",
           "process", "name", "fix_t_junctions")


def load_scene(path: str | os.PathLike) -> Scene:
    """Read and validate a scene file; meshes are loaded and placed in world space.

    Raises :class:`SceneError` naming the file, the key and what was expected (with the line
    number for TOML syntax errors).
    """
    path = Path(path)
    data = read_toml(path, "scene")
    return scene_from_dict(data, base_dir=path.parent, source=str(path), path=path)


def read_toml(path: Path, kind: str) -> dict:
    """The parsed TOML of a ``kind`` file ("scene", "study"); SceneError naming the file for a
    missing, unreadable, non-text or malformed one (TOML errors carry the line number)."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise SceneError(f"{path}: {kind} file not found") from None
    except IsADirectoryError:
        raise SceneError(f"{path}: is a folder, expected a {kind} file (.toml)") from None
    except OSError as exc:
        raise SceneError(f"{path}: cannot read the {kind} file ({exc.strerror or exc})") from None
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise SceneError(f"{path}: not a text (UTF-8) file; expected a TOML {kind}") from None
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{path}: TOML syntax error: {exc}") from None


def scene_from_dict(data: dict, *, base_dir: str | os.PathLike = ".", source: str = "<scene>",
                    path: Path | None = None) -> Scene:
    """Build a :class:`Scene` from the parsed TOML structure (Python callers may use this)."""
    base = Path(base_dir)
    top = _Reader(data, "", _TOP, source)
    render_table = _Reader(top.raw("render", {}), "render", _RENDER, source)
    render = _read_render(render_table, base)
    output = _read_output(render_table)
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
    objects = [obj for i, t in enumerate(objects_raw)
               for obj in _read_object(_Reader(t, f"object[{i}]", _OBJECT, source), base, materials)]
    if any(o.material == DEFAULT_MATERIAL for o in objects) and DEFAULT_MATERIAL not in materials:
        materials[DEFAULT_MATERIAL] = default_material()
    return Scene(render, camera, ambient, lights, materials, objects, path, output)


def _read_render(r: _Reader, base: Path) -> RenderSettings:
    d = RenderSettings()
    wavelengths = _as_wavelengths(r.raw("wavelengths"), r.loc("wavelengths"))
    samples = "auto" if r.raw("samples") == "auto" else r.integer("samples", d.samples)
    if samples != "auto" and samples > wavelengths.size:
        grid = "the 1 nm grid" if wavelengths.is_default else f"the 1 nm grid over {wavelengths}"
        raise r.error(f"expected a whole number from 1 to {wavelengths.size} ({grid}), got {samples}",
                      "samples")
    white_balance = r.string("white_balance", None)
    if white_balance is not None:
        white_balance = _as_white_balance(white_balance, r.loc("white_balance"))
    try:
        observer = xyz_observer(r.string("observer", d.observer))
    except SpectrumError as exc:
        raise r.error(str(exc), "observer") from None
    s = RenderSettings(
        width=r.integer("width", d.width),
        height=r.integer("height", d.height),
        mode=r.choice("mode", d.mode, MODES),
        samples=samples,
        target_de=r.number("target_de", d.target_de, positive=True),
        placement=r.choice("placement", d.placement, tuple(PLACEMENTS)),
        observer=observer,
        background=r.spectrum("background", 0.0, base),
        shading=r.choice("shading", None, SHADING_MODELS),
        specular=r.choice("specular", None, SPECULAR_MODELS),
        white_balance=white_balance,
        white=r.spectrum("white", None, base) if r.has("white") else None,
        achromatic=r.boolean("achromatic", d.achromatic),
        sensor=_as_sensor(r.raw("sensor"), r.loc("sensor"), base) if r.has("sensor") else None,
        rgb_space=_reader_check(r, "rgb_space", d.rgb_space, _as_rgb_space),
        rgb_prefilter=_reader_check(r, "rgb_prefilter", d.rgb_prefilter, _as_rgb_prefilter),
        interpolation=r.choice("interpolation", d.interpolation, INTERPOLATIONS),
        gouraud=r.choice("gouraud", d.gouraud, GOURAUD_RULES),
        wavelengths=wavelengths,
    )
    return s


def _read_output(r: _Reader) -> OutputSettings:
    """The output keys of ``[render]`` (:class:`OutputSettings`)."""
    d = OutputSettings()
    return OutputSettings(
        display=r.choice("display", d.display, DISPLAY_MAPPINGS),
        exposure=r.number("exposure", d.exposure, minimum=0.0),
        gamma=r.number("gamma", d.gamma, positive=True),
        log_min=r.number("log_min", d.log_min, positive=True, maximum=0.999999),
        exr_layout=r.choice("exr_layout", d.exr_layout, EXR_LAYOUTS),
        half=r.boolean("half", d.half),
        colourspace=_reader_check(r, "colourspace", d.colourspace, _as_colourspace),
        cat=_reader_check(r, "cat", d.cat, _as_cat),
    )


def _reader_check(r: "_Reader", key: str, default: Any, check: Callable[[Any, str], Any]) -> Any:
    """``check`` of the file's value of ``key`` (or ``default``), its error naming the file and key."""
    value = r.raw(key, default)
    if not isinstance(value, str):
        raise r.error(f"expected a string, got {_describe(value)}", key)
    return check(value, r.loc(key))


def _read_camera(r: _Reader) -> Camera:
    d = Camera()
    cam = Camera(
        eye=r.vector("eye", d.eye), target=r.vector("target", d.target), up=r.vector("up", d.up),
        fov=r.number("fov", d.fov, positive=True, maximum=179.0),
        projection=r.choice("projection", d.projection, PROJECTIONS),
        height=r.number("height", d.height, positive=True),
        near=r.number("near", d.near, positive=True),
    )
    problem = camera_problem(cam)
    if problem is not None:
        raise r.error(problem[1], problem[0])
    return cam


def camera_problem(cam: Camera) -> tuple[str, str] | None:
    """Why ``cam`` has no usable view frame, as (key, message), or None: eye and target
    the same point (or so far apart that their distance overflows float64), up zero or
    parallel to the view direction."""
    with np.errstate(over="ignore", invalid="ignore"):
        forward = np.subtract(cam.target, cam.eye)
        distance = float(np.linalg.norm(forward))
    if not distance > 0:
        return "target", "eye and target are the same point; the camera has no view direction"
    if not math.isfinite(distance):
        return "target", (f"eye {list(cam.eye)} and target {list(cam.target)} are too far apart "
                          "(their distance overflows float64)")
    up = np.asarray(cam.up)
    if not np.linalg.norm(up) > 0:
        return "up", "up must not be the zero vector"
    if np.linalg.norm(np.cross(forward / distance, up / np.linalg.norm(up))) < 1e-9:
        return "up", (f"up {list(cam.up)} is parallel to the view direction "
                      f"{list(np.round(forward, 6))}; choose another up vector")
    return None


def _read_light(r: _Reader, base: Path) -> Light:
    kind = r.choice("type", None, LIGHT_TYPES)
    if kind is None:
        raise r.error("missing; expected one of " + ", ".join(map(repr, LIGHT_TYPES)), "type")
    for key, kinds in _LIGHT_TYPE_KEYS.items():
        if r.has(key) and kind not in kinds:
            why = {"position": " (it is infinitely far away)", "attenuation": " (it is infinitely far away)",
                   "direction": "; it shines in every direction from its position"}.get(key, "")
            if kind == "area" and key in ("cone", "falloff"):
                why = "; an area light emits a cosine lobe about its direction"
            takes = " and ".join(f"{k} lights" for k in kinds)
            article = "an" if kind == "area" else "a"
            raise r.error(f"{article} {kind} light has no {key}{why}; {key} is for {takes}", key)
    light = Light(
        type=kind,
        spectrum=r.spectrum("spectrum", "D65", base),
        intensity=r.number("intensity", 1.0, minimum=0.0),
        name=r.string("name", "") or r.where,
        shadows=r.boolean("shadows", True),
    )
    if kind != "directional":
        pos = r.vector("position", None)
        if pos is None:
            raise r.error(f"missing; a {kind} light needs position = [x, y, z]", "position")
        light.position = pos
        light.attenuation = r.vector("attenuation", (1.0, 0.0, 0.0), non_negative=True)
    if kind != "point":
        direction = r.vector("direction", None)
        what = {"directional": "(the way the light travels)", "spot": "(where it points)",
                "area": "(the normal of its emitting side)"}[kind]
        if direction is None:
            raise r.error(f"missing; a {kind} light needs direction = [x, y, z] {what}", "direction")
        if not any(direction):
            raise r.error(f"must not be the zero vector; expected a direction {what}", "direction")
        light.direction = direction  # normalised by Light
    if kind == "spot":
        if not r.has("cone"):
            raise r.error("missing; a spot light needs cone = the half-angle in degrees at which "
                          "its light ends (0 < cone <= 180)", "cone")
        cone = r.number("cone", 0.0, positive=True, maximum=180.0)
        falloff = r.number("falloff", 0.0, minimum=0.0)
        if falloff > cone:
            raise r.error(f"expected 0 <= falloff <= cone ({cone:g}°): the smooth edge lies inside "
                          f"the cone, got {falloff:g}", "falloff")
        light.cone, light.falloff = cone, falloff
    if kind == "area":
        shape = r.choice("shape", None, AREA_SHAPES)
        if shape is None:
            raise r.error("missing; an area light needs shape = 'rect' (with size = [w, h]) or "
                          "'disk' (with radius)", "shape")
        light.shape = shape
        if shape == "rect":
            if r.has("radius"):
                raise r.error("a rect area light has a size = [w, h], not a radius", "radius")
            size = r.vector("size", None, size=2)
            if size is None:
                raise r.error("missing; a rect area light needs size = [w, h]", "size")
            if not all(v > 0 for v in size):
                raise r.error(f"expected two lengths > 0 (a light of zero area emits nothing), got "
                              f"{list(size)}", "size")
            light.size = size
        else:
            if r.has("size"):
                raise r.error("a disk area light has a radius, not a size", "size")
            if not r.has("radius"):
                raise r.error("missing; a disk area light needs radius = a length > 0", "radius")
            radius = r.number("radius", 0.0)
            if not radius > 0:
                raise r.error(f"expected a length > 0 (a light of zero area emits nothing), got "
                              f"{radius!r}", "radius")
            light.radius = radius
        up = r.vector("up", None)
        if up is not None:
            if not any(up):
                raise r.error("must not be the zero vector", "up")
            light.up = up
        samples = r.integer("samples", 16, minimum=1)
        if samples > MAX_AREA_SAMPLES:
            raise r.error(f"expected a whole number from 1 to {MAX_AREA_SAMPLES}, got {samples}",
                          "samples")
        light.samples = samples
        problem = light_problem(light)
        if problem is not None:
            raise r.error(problem[1], problem[0])
    return light


def _read_material(name: str, r: _Reader, base: Path) -> Material:
    from .textures import is_texture_reference, read_texture_reference, representative_spectrum

    textures = {}
    coefficients = {}
    for key, default in (("kd", 0.8), ("ks", 0.0), ("ka", r.raw("kd", 0.8))):
        value = r.raw(key, default)
        if is_texture_reference(value):
            if key == "ka" and not r.has("ka") and "kd" in textures:
                textures["ka"] = textures["kd"]  # ka defaults to kd: the same texture
            else:
                textures[key] = read_texture_reference(value, where=r.loc(key), base_dir=base)
            coefficients[key] = representative_spectrum(textures[key])
        else:
            coefficients[key] = _as_spectrum(value, r.loc(key), base)
    kt_value = r.raw("kt", 0.0)
    if is_texture_reference(kt_value):
        textures["kt"] = read_texture_reference(kt_value, where=r.loc("kt"), base_dir=base)
        kt = representative_spectrum(textures["kt"], maximum=1.0)
    else:
        kt = _as_transmittance(kt_value, r.loc("kt"), base)
    return Material(
        name=name,
        kd=coefficients["kd"],
        ks=coefficients["ks"],
        ka=coefficients["ka"],
        shininess=r.number("shininess", 32.0, minimum=0.0),
        specular=r.choice("specular", "phong", SPECULAR_MODELS),
        kt=kt,
        textures=textures,
    )


def _read_object(r: _Reader, base: Path, materials: dict[str, Material]) -> list[SceneObject]:
    """The object of an ``[[object]]`` table; a mesh file with materials and no ``material``
    key gives one object per file material (:func:`_file_objects`), whose materials are added
    to ``materials``."""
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
    fix = r.boolean("fix_t_junctions", False)
    if is_file and normals == "surface":
        raise r.error("'surface' normals come from a primitive's surface definition; a mesh "
                      "file has none (expected 'angle', 'average' or 'file')", "normals")
    if is_file:
        if params:
            raise r.error("params are for primitives; a mesh file takes none", "params")
        file = Path(mesh_ref)
        relative_to = None if file.is_absolute() else base
        if relative_to is not None:
            file = base / file
        process = r.boolean("process", True)
        if not r.has("material"):
            return _file_objects(r, file, process, relative_to, matrix, normals, materials, base,
                                 fix)
        tm = load_mesh_file(file, process=process, where=r.loc("mesh"), relative_to=relative_to)
    else:
        if r.has("process"):
            raise r.error("'process' applies to mesh files, not primitives", "process")
        textured = _textured(materials.get(material))
        if textured or fix:
            tm = make_primitive(mesh_ref.lower(), params, where=r.loc("params"), uvs=textured)
        else:  # planes and spheres without trimesh (its import is most of a warm start-up)
            tm = primitive_arrays(mesh_ref.lower(), params, where=r.loc("params"))
    if normals == "surface":
        tm = surface_mesh(mesh_ref.lower(), tm, where=r.loc("normals"))
    if fix:
        tm = fix_t_junctions(tm)
    mesh = build_mesh(tm, matrix=matrix, normals=normals, where=r.loc("normals"))
    obj = SceneObject(mesh=mesh, material=material,
                      shading=r.choice("shading", "phong", SHADING_MODELS),
                      name=r.string("name", None) or f"{r.where} ({mesh_ref})")
    m = materials.get(material)
    if m is not None and m.textures and mesh.uvs is None:
        raise r.error(_no_uvs_message(obj, m), "material")
    return [obj]


def _no_uvs_message(obj: SceneObject, material: Material) -> str:
    keys = ", ".join(sorted(material.textures))
    return (f"object {obj.name!r} uses material {material.name!r}, whose {keys} is a texture, "
            "but its mesh has no texture coordinates (UVs); give the mesh UVs (OBJ vt, glTF "
            "TEXCOORD_0) or use an untextured material")


def _textured(material: Material | None) -> bool:
    """Whether a material's colours vary over the surface (an image texture,
    :attr:`Material.textures`): a primitive with it needs UVs
    (:func:`engine.meshes.primitive_uvs`)."""
    return material is not None and bool(material.textures)


def _file_objects(r: _Reader, file: Path, process: bool, relative_to: Path | None,
                  matrix: np.ndarray, normals: str, materials: dict[str, Material],
                  base: Path, fix: bool = False) -> list[SceneObject]:
    """The objects of a mesh file that keeps its materials (:func:`engine.assets.load_asset`):
    one per file material, named ``"<object name> [<material>]"``, each material added as
    ``"<mesh>:<material>"`` and checked like a ``[material.<name>]`` table; the parts without
    a material get the default material. A file without materials is one object, as
    before. ``fix`` splits each part's T-junctions (:func:`engine.tjunctions.fix_t_junctions`)."""
    from .assets import load_asset

    mesh_ref = r.raw("mesh")
    asset = load_asset(file, process=process, where=r.loc("mesh"), relative_to=relative_to)
    shading = r.choice("shading", "phong", SHADING_MODELS)
    name = r.string("name", None) or f"{r.where} ({mesh_ref})"
    objects = []
    for part in asset.parts:
        material = DEFAULT_MATERIAL
        if part.material is not None:
            material = f"{mesh_ref}:{part.material}"
            if material not in materials:
                reader = _Reader(asset.materials[part.material],
                                 f"{r.where}.mesh: material {part.material!r}", _MATERIAL, r.source)
                materials[material] = _read_material(material, reader, base)
        tm = fix_t_junctions(part.mesh) if fix else part.mesh
        mesh = build_mesh(tm, matrix=matrix, normals=normals, where=r.loc("normals"))
        label = name if len(asset.parts) == 1 else f"{name} [{part.material or DEFAULT_MATERIAL}]"
        objects.append(SceneObject(mesh=mesh, material=material, shading=shading, name=label))
    return objects
