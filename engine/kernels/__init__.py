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
one specialisation, compiled once per installation (:data:`KERNELS`).
"""

from __future__ import annotations

import os

KERNELS = ("raster.project_vertices", "raster.classify_faces", "raster.clip_faces",
           "raster.bin_triangles", "raster._rasterize_tiles", "shading.back_facing",
           "shading.shade_points", "shading.shade_pixels", "visibility._build",
           "visibility.view_layers")
"""The kernels a render may run (each calls helpers compiled into it)."""

CONDITIONAL_KERNELS = ("raster.clip_faces", "visibility._build", "visibility.view_layers")
"""Kernels only some scenes run: ``clip_faces`` only when a face crosses the near plane,
``_build`` (the BVH) only when some light casts shadows or a material transmits,
``view_layers`` only when a material transmits."""

COLD_COMPILE_SECONDS = "20–25 s"
"""What compiling the demo's kernels takes on a cold cache on 2 idle cores, the shading pass
in a worker process (engine/compile_ahead.py; benchmarks/startup.py measures it)."""


def kernel(name: str):
    """The numba dispatcher of a :data:`KERNELS` entry, e.g. ``kernel("shading.shade_pixels")``."""
    from importlib import import_module

    module, function = name.split(".")
    return getattr(import_module(f"{__name__}.{module}"), function)


def kernels_cached(names=None) -> bool:
    """Whether numba's on-disk cache holds the kernels ``names`` (default: those every render
    runs, :data:`KERNELS` less :data:`CONDITIONAL_KERNELS`). False means the next render
    compiles some. Reads numba's cache index paths; True if that cannot be told."""
    if names is None:
        names = [k for k in KERNELS if k not in CONDITIONAL_KERNELS]
    try:
        return all(os.path.exists(kernel(k)._cache._cache_file._index_path) for k in names)
    except AttributeError:  # a numba without these internals: do not guess
        return True
