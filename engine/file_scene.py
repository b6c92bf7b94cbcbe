"""A scene around one mesh file, for ``spectrashade render model.glb`` and ``info model.glb``.

The file's objects and materials as a scene object keeps them (:mod:`engine.assets`; the
default grey where the file has none), the file's first glTF camera and its
KHR_lights_punctual lights when it has them, else:

* a camera framing the bounds (:func:`framing_camera`): perspective, fov 40°, looking at the
  centre of the bounding box from the front, right and above (direction (1, 0.6, 1.6) from
  the centre, y up), far enough that the bounding sphere fits the vertical field of view;
* the default light rig (:func:`light_rig`), in the camera's frame (right R, up U, towards
  the camera B): a key light from the upper left, from −0.5 R + 0.8 U + 0.6 B, intensity 1,
  with shadows; a fill light from the right, from 0.7 R + 0.1 U + 0.7 B, intensity 0.35,
  without shadows; and ambient light of intensity 0.1. All D65, or the spectrum ``--light``
  names.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from spectra import SpectrumError, resolve_spectrum

from .errors import SceneError
from .mesh_files import read_gltf_json
from .meshes import MESH_FILE_EXTENSIONS
from .scene import Scene, scene_from_dict

__all__ = ["FRAMING_FOV", "is_mesh_file", "framing_camera", "light_rig", "mesh_file_scene"]

FRAMING_FOV = 40.0
"""Vertical field of view of the framing camera, degrees."""
_VIEW_FROM = np.array([1.0, 0.6, 1.6])
_KEY = ((-0.5, 0.8, 0.6), 1.0, True)
_FILL = ((0.7, 0.1, 0.7), 0.35, False)
AMBIENT = 0.1
"""Intensity of the rig's ambient light."""


def is_mesh_file(path: str) -> bool:
    """Whether ``path`` names a mesh file (by its extension) rather than a scene."""
    return Path(path).suffix.lower() in MESH_FILE_EXTENSIONS


def framing_camera(lo: np.ndarray, hi: np.ndarray) -> dict:
    """A ``[camera]`` table framing the box ``lo``..``hi`` (module docstring)."""
    centre = (lo + hi) / 2.0
    radius = max(float(np.linalg.norm(hi - lo)) / 2.0, 1e-9)
    distance = 1.1 * radius / math.sin(math.radians(FRAMING_FOV) / 2.0)
    eye = centre + distance * _VIEW_FROM / np.linalg.norm(_VIEW_FROM)
    return {"eye": eye.tolist(), "target": centre.tolist(), "up": [0.0, 1.0, 0.0],
            "fov": FRAMING_FOV, "near": 0.05 * radius}


def light_rig(camera: dict, spectrum) -> list[dict]:
    """The key and fill lights (module docstring) for ``camera`` (a ``[camera]`` table)."""
    eye, target = np.asarray(camera["eye"], float), np.asarray(camera["target"], float)
    back = eye - target
    back /= np.linalg.norm(back)
    right = np.cross(np.asarray(camera.get("up", [0.0, 1.0, 0.0]), float), back)
    right /= np.linalg.norm(right)
    up = np.cross(back, right)
    lights = []
    for name, ((r, u, b), intensity, shadows) in (("key", _KEY), ("fill", _FILL)):
        towards = r * right + u * up + b * back
        lights.append({"type": "directional", "name": name, "spectrum": spectrum,
                       "intensity": intensity, "shadows": shadows,
                       "direction": (-towards / np.linalg.norm(towards)).tolist()})
    return lights


def mesh_file_scene(path: str, light: str | None = None) -> Scene:
    """The scene of a direct render of the mesh file ``path`` (module docstring); ``light``
    a spectrum name for every light (default "D65"). SceneError as a scene object with this
    mesh raises them, naming the file."""
    source = str(path)
    folder = Path(path).parent
    spectrum = light or "D65"
    if light is not None:  # checked first: the message names the flag, not a table key
        try:
            resolve_spectrum(light, where=f"--light {light!r}")
        except SpectrumError as exc:
            raise SceneError(str(exc)) from None
    objects = scene_from_dict({"object": [{"mesh": Path(path).name}]}, base_dir=folder,
                              source=source)
    vertices = np.concatenate([o.mesh.vertices for o in objects.objects])
    camera, lights = framing_camera(vertices.min(axis=0), vertices.max(axis=0)), None
    render: dict = {}
    if Path(path).suffix.lower() in (".glb", ".gltf"):
        from .assets import gltf_cameras, gltf_lights

        document = read_gltf_json(source, source)
        cameras = gltf_cameras(document)
        if cameras:
            camera = dict(cameras[0])
            aspect = camera.pop("aspect", None)
            if aspect is not None and aspect > 0:
                render = {"width": max(1, round(480 * aspect)), "height": 480}
        lights = gltf_lights(document) or None
        if lights and light:
            lights = [{**l, "spectrum": spectrum} for l in lights]
    if lights is None:
        lights = light_rig(camera, spectrum)
    setting = scene_from_dict({"render": render, "camera": camera, "light": lights,
                               "ambient": {"spectrum": spectrum, "intensity": AMBIENT}},
                              base_dir=folder, source=f"{source} (its glTF camera and lights, "
                                                      f"or the framing camera and light rig)")
    return dataclasses.replace(setting, objects=objects.objects, materials=objects.materials,
                               path=Path(path))
