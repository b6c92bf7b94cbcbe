"""Shared helpers of the test suite: paths, and colour-science references computed
independently of the engine (datasets aligned onto 400–700 nm at 1 nm with colour's own
``align``, integrated with ``colour.sd_to_XYZ(..., method='Integration', shape=SHAPE) / 100``).

Test modules import these as ``from conftest import ...`` (pytest puts this folder on the
import path).
"""

from __future__ import annotations

import atexit
import copy
import os
import shutil
import tempfile
import tomllib
from functools import lru_cache
from pathlib import Path

import colour
import numpy as np

# The suite's own colour-table cache (spectra/table_cache.py), empty at the start: every table
# is computed by colour-science in this run (the path a fresh install takes) and nothing is
# written to the user's ~/.cache. Subprocesses inherit it. A cache named by the caller wins.
if "SPECTRASHADE_CACHE_DIR" not in os.environ:
    _TABLE_CACHE = tempfile.mkdtemp(prefix="spectrashade-tables-")
    os.environ["SPECTRASHADE_CACHE_DIR"] = _TABLE_CACHE
    atexit.register(shutil.rmtree, _TABLE_CACHE, True)

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "data" / "scenes"
SPECTRA = ROOT / "data" / "spectra"

SHAPE = colour.SpectralShape(400, 700, 1)
WL = np.arange(400, 701, dtype=float)
OBSERVER = "CIE 1931 2 Degree Standard Observer"
OHTA = "ColorChecker N Ohta"
SRGB = colour.RGB_COLOURSPACES["sRGB"]


@lru_cache(maxsize=None)
def cmfs_aligned() -> colour.MultiSpectralDistributions:
    """The CIE 1931 2° CMFs on 400–700 nm at 1 nm."""
    return colour.MSDS_CMFS[OBSERVER].copy().align(SHAPE)


@lru_cache(maxsize=None)
def illuminant_aligned(name: str) -> colour.SpectralDistribution:
    """``colour.SDS_ILLUMINANTS[name]`` on 400–700 nm at 1 nm."""
    return colour.SDS_ILLUMINANTS[name].copy().align(SHAPE)


@lru_cache(maxsize=None)
def patch_aligned(name: str) -> colour.SpectralDistribution:
    """A ColorChecker N Ohta patch on 400–700 nm at 1 nm."""
    return colour.SDS_COLOURCHECKERS[OHTA][name].copy().align(SHAPE)


def colour_xyz(reflectance, light) -> np.ndarray:
    """colour-science's 1 nm XYZ (0–1 scale) of a reflectance (a SpectralDistribution or a
    (..., 301) array) under ``light`` (an illuminant name or a SpectralDistribution) of unit
    luminance: a perfect white diffuser has Y = 1."""
    if isinstance(light, str):
        light = illuminant_aligned(light)
    if not isinstance(reflectance, colour.SpectralDistribution):
        reflectance = np.asarray(reflectance, dtype=float)
    return np.asarray(colour.sd_to_XYZ(reflectance, cmfs_aligned(), light, method="Integration",
                                       shape=SHAPE), dtype=np.float64) / 100


def white_xyz(light) -> np.ndarray:
    """XYZ of the perfect white diffuser under ``light`` normalised to Y = 1 (over 400–700)."""
    return colour_xyz(colour.sd_ones(SHAPE), light)


LIGHTS = ("D65", "A", "FL2", "FL11", "LED-RGB1")
"""Lights the colorimetric tests run under: a daylight, tungsten, two fluorescents, an LED."""


def colorchecker_board(light: str = "D65", **render_keys):
    """``data/scenes/colorchecker.toml`` (24 patches lit head-on) under ``light``, with
    ``[render]`` keys replaced."""
    from engine import scene_from_dict

    data = copy.deepcopy(tomllib.loads((SCENES / "colorchecker.toml").read_text()))
    data["light"][0]["spectrum"] = light
    data["render"].update(render_keys)
    return scene_from_dict(data, base_dir=SCENES, source=f"colorchecker under {light}")


def patch_centres(result, scene) -> np.ndarray:
    """(K,) XYZ at the centre pixel of each object (patch), found through result.object_id."""
    out = []
    for k in range(len(scene.objects)):
        rows, cols = np.nonzero(result.object_id == k)
        out.append(result.xyz[int(np.median(rows)), int(np.median(cols))])
    return np.array(out, dtype=np.float64)


def colorchecker_reference(light: str) -> np.ndarray:
    """(24, 3) colour-science XYZ of the ColorChecker N Ohta patches under unit-Y ``light``."""
    return np.array([colour_xyz(patch_aligned(name), light)
                     for name in colour.SDS_COLOURCHECKERS[OHTA]])


def top_camera(view_height: float) -> dict:
    """An orthographic camera looking straight down (−y) at the ground y = 0, image up = −z."""
    return {"projection": "orthographic", "eye": [0.0, 10.0, 0.0], "target": [0.0, 0.0, 0.0],
            "up": [0.0, 0.0, -1.0], "height": view_height}


def top_ground_points(view_height: float, width: int, height: int) -> np.ndarray:
    """World points (H, W, 3) on y = 0 under the pixel centres (j + 0.5, i + 0.5) of
    :func:`top_camera`."""
    half_h = view_height / 2
    half_w = half_h * width / height
    x = (2.0 * (np.arange(width) + 0.5) / width - 1.0) * half_w
    u = (1.0 - 2.0 * (np.arange(height) + 0.5) / height) * half_h
    xx, uu = np.meshgrid(x, u, indexing="xy")
    return np.stack([xx, np.zeros_like(xx), -uu], axis=-1)   # image up is world −z


def top_view_ground_xz(view: float, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """World (x, z) of the pixel centres, arrays (height, width), of an orthographic camera
    looking straight down at y = 0 (eye above the origin, up = −z) with a view ``view`` wide."""
    half = view / 2
    x = (2.0 * (np.arange(width) + 0.5) / width - 1.0) * half
    u = (1.0 - 2.0 * (np.arange(height) + 0.5) / height) * half
    xx, uu = np.meshgrid(x, u, indexing="xy")
    return xx, -uu


FULL_KERNEL_FILES = frozenset({"test_textures.py", "test_assets.py", "test_kt_textures.py",
                               "test_transmission.py", "test_interpolation.py"})
"""Test files whose renders run the full specialisation of the shading pass (textured or
transmitting materials, ``engine.rendering.full_shading``), whose cold compile is the
longest of all (50-75 s of CPU in the fresh-clone suite)."""


def pytest_xdist_make_scheduler(config, log):
    """With ``--dist loadfile`` (the default, pyproject.toml), :data:`FULL_KERNEL_FILES` are one
    unit of work, run by one xdist worker, so that the full shading kernel is compiled by that
    worker alone and not by both at once (in a cold suite both did: test_textures.py and
    test_assets.py each spent 50-75 s compiling it); the other worker loads it from numba's
    cache when it needs it later. Other files are distributed a file at a time, as usual."""
    if config.getoption("dist", None) != "loadfile":
        return None
    from xdist.scheduler import LoadFileScheduling

    class FullKernelTogether(LoadFileScheduling):
        def _split_scope(self, nodeid: str) -> str:
            file = super()._split_scope(nodeid)
            return "full shading kernel" if Path(file).name in FULL_KERNEL_FILES else file

    return FullKernelTogether(config, log)
