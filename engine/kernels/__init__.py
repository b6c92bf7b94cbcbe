"""The numba code of the renderer, one stage per module.

* :mod:`engine.kernels.raster` — visibility: projection, near-plane clipping, tile binning
  and z-buffered rasterization into a G-buffer (face id, perspective-correct barycentrics).
* :mod:`engine.kernels.lighting` — the lighting equation: :func:`phong_radiance` for one
  point, and the SIMD passes that compute the same terms over a row of points.
* :mod:`engine.kernels.shading` — the shading passes: flat faces and Gouraud vertices
  (:func:`shade_points`) and the pass over the G-buffer (:func:`shade_pixels`).
* :mod:`engine.kernels.texturing` — texture lookup and the textured terms, compiled into
  :func:`shade_pixels` (:func:`~engine.kernels.texturing.texture_row`).
* :mod:`engine.kernels.visibility` — shadow rays: the BVH over the scene's triangles
  (:func:`build_bvh`) and its traversal (:func:`shadow_ray`), compiled into the shading
  kernels.

Every kernel is compiled with ``cache=True`` and takes arguments of fixed types, so each has
one specialisation, compiled once per installation (:data:`KERNELS`); the shading kernels
have two, a lean one without the code of textures and transmission (their feature bundles
None) and the full one (docs/design.md, "Compiled once"), each compiled when a scene first
needs it.
"""

from __future__ import annotations

import hashlib
import os

from ..numba_setup import (at_first_refresh, import_numba, installed_kernels_cache,
                           lean_cache_loads, passive_omp_threads, replace_cache_file,
                           safe_cache_writes, use_default_opt_level)

use_default_opt_level()  # before the kernel modules import numba (engine/numba_setup.py)
passive_omp_threads()  # before numba can load libgomp
import_numba()  # without scipy and yaml
safe_cache_writes()  # before any kernel is compiled and saved to numba's cache
installed_kernels_cache()  # before the kernel modules' functions choose their cache folder
lean_cache_loads()  # before any kernel is loaded from it
at_first_refresh()  # before any kernel is compiled (it installs faster_inlining)

KERNELS = ("raster.camera_coordinates", "raster.project_vertices", "raster.classify_faces",
           "raster.clip_faces", "raster._count_tiles", "raster._fill_tiles",
           "raster._rasterize_tiles", "shading.back_facing", "shading.shade_point_chunks", "shading.shade_pixel_rows",
           "visibility._build_nodes", "visibility._view_layer_rows")
"""The kernels a render may run (each calls helpers compiled into it)."""

CONDITIONAL_KERNELS = ("raster.camera_coordinates", "raster.project_vertices",
                       "raster.classify_faces", "shading.back_facing", "raster._count_tiles",
                       "raster._fill_tiles", "raster.clip_faces", "visibility._build_nodes",
                       "visibility._view_layer_rows")
"""Kernels only some scenes run: the per-vertex and per-face maps ``camera_coordinates``,
``project_vertices``, ``classify_faces`` and ``back_facing`` and the tile binning
(``_count_tiles``, ``_fill_tiles``) only for meshes of :data:`NUMPY_BELOW` vertices, faces
or triangles drawn or more, ``clip_faces`` only when a face crosses the near plane,
``_build_nodes`` (the BVH) only when some light casts shadows or a material transmits,
``_view_layer_rows`` (view rays through the transmitting layers) only when a material
transmits."""

NUMPY_BELOW = 10_000
"""Vertex, face or triangle count below which the per-vertex and per-face maps before
rasterization (camera coordinates, projection, near-plane classes, back faces) and the
binning of triangles to tiles run as numpy expressions instead of their kernels, with
bitwise the same values. Why: the six kernels cost a cold first run 3 s of CPU to compile,
on the critical path of the demo (docs/benchmarks.md, "Start-up and compile time"), and
numpy does such a map of a few thousand elements in tens of microseconds; from about ten
thousand its temporaries (15 passes over the array for the camera coordinates) cost more
than the kernels' single pass (0.3 ms against 6 ms at 164k vertices)."""


def kernel(name: str):
    """The numba dispatcher of a :data:`KERNELS` entry, e.g. ``kernel("shading.shade_pixel_rows")``."""
    from importlib import import_module

    module, function = name.split(".")
    return getattr(import_module(f"{__name__}.{module}"), function)


def kernels_cached(names=None) -> bool:
    """Whether numba's on-disk cache holds the kernels ``names`` (default: those every render
    runs, :data:`KERNELS` less :data:`CONDITIONAL_KERNELS`). False means the next render
    compiles some. Reads numba's cache index paths; True if that cannot be told."""
    if names is None:
        names = [k for k in KERNELS if k not in CONDITIONAL_KERNELS]
    check_cache()
    try:
        return all(os.path.exists(kernel(k)._cache._cache_file._index_path) for k in names)
    except AttributeError:  # a numba without these internals: do not guess
        return True


def cached_signatures(name: str) -> list[tuple] | None:
    """The argument types of every specialisation of the :data:`KERNELS` entry ``name`` that
    numba's on-disk cache holds for the current sources (read from its cache index), or None
    if that cannot be told. ``shade_pixels`` has a lean and a full one (docs/design.md,
    "Compiled once"), so whether it is cached depends on the scene."""
    check_cache()
    try:
        index = kernel(name)._cache._cache_file._load_index()
    except AttributeError:  # a numba without these internals
        return None
    except Exception:  # an unreadable index: numba itself would compile
        return []
    return [key[0] for key in index]


_SOURCES_STAMP = "spectrashade-kernels.sha256"
_checked = False


def sources_digest(folder: str | None = None) -> str:
    """SHA-256 of every module of ``folder`` (default: this package), names and bytes."""
    folder = folder or os.path.dirname(os.path.abspath(__file__))
    digest = hashlib.sha256()
    for name in sorted(os.listdir(folder)):
        if name.endswith(".py"):
            digest.update(name.encode())
            with open(os.path.join(folder, name), "rb") as f:
                digest.update(f.read())
    return digest.hexdigest()


def drop_stale_cache(cache_dir: str, digest: str) -> int:
    """Delete the kernels' cache files in ``cache_dir`` when they were compiled from other
    sources than ``digest`` (:func:`sources_digest`); returns how many files were deleted.

    Why: numba's cache checks only the source file of the function it caches, while
    ``shade_pixels`` and ``shade_points`` inline code from lighting.py, visibility.py and
    texturing.py; after an edit of those (or an upgrade in place) numba would load the old
    machine code. The digest of every kernel module is kept next to the cache files, and a
    mismatch drops them all, so the next render compiles from the current sources."""
    stamp = os.path.join(cache_dir, _SOURCES_STAMP)
    try:
        with open(stamp) as f:
            if f.read().strip() == digest:
                return 0
    except OSError:
        pass
    modules = {name[:-3] for name in os.listdir(os.path.dirname(os.path.abspath(__file__)))
               if name.endswith(".py")}
    dropped = 0
    try:
        names = os.listdir(cache_dir)
    except OSError:
        return 0
    for name in names:
        if name.endswith((".nbi", ".nbc")) and name.split(".", 1)[0] in modules:
            try:
                os.remove(os.path.join(cache_dir, name))
                dropped += 1
            except OSError:
                pass
    replace_cache_file(stamp, digest.encode())  # a concurrent process reads the old or the new
    return dropped


def check_cache() -> None:
    """Once per process, before the first kernel runs: :func:`drop_stale_cache` in the folder
    numba caches these kernels in. Silent when that folder cannot be found or written. Called
    by the Python entry points that run kernels (``render``, ``rasterize``, ``build_bvh``,
    ``shade_pixels``, ``shade_points``): a kernel compiled in this process before the check
    would have its fresh cache files dropped with the stale ones."""
    global _checked
    if _checked:
        return
    _checked = True
    try:
        cache_dir = kernel("shading.shade_pixel_rows")._cache._cache_path
    except AttributeError:  # a numba without these internals
        return
    drop_stale_cache(cache_dir, sources_digest())
