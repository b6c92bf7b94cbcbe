"""Look-at cameras: world → camera space → normalised device coordinates → raster space.

Camera space, as the rasterizer takes it: (x_c, y_c, depth) with x_c to the right, y_c up
and depth > 0 in front of the camera, along the unit view direction ``forward`` (a
right-handed world; OpenGL's eye space is the same with z = −depth). Raster space has x to the
right and y *down*, row 0 at the top; pixel (row i, column j) is sampled at (j + 0.5, i + 0.5),
as in OpenGL, pbrt and Mitsuba. The projection to raster space is
:func:`engine.kernels.raster.project_vertices`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .kernels.raster import Projection
from .scene import Camera


@dataclass(frozen=True)
class CameraFrame:
    """A camera ready for projection.

    ``eye`` (3,), orthonormal ``right``, ``up``, ``forward`` (3,) world vectors; ``scale_x``
    and ``scale_y`` map camera-space x, y to NDC: for a perspective camera
    ``x_ndc = scale_x · x_c / depth``, for an orthographic one ``x_ndc = scale_x · x_c``,
    with ``depth = (P − eye) · forward``.
    """

    eye: np.ndarray
    right: np.ndarray
    up: np.ndarray
    forward: np.ndarray
    perspective: bool
    scale_x: float
    scale_y: float
    near: float
    width: int
    height: int

    def view_direction(self) -> np.ndarray:
        """Unit vector from the surface towards an orthographic camera (−forward)."""
        return -self.forward

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """``(..., 3)`` world points → ``(..., 3)`` (x_c, y_c, depth) with depth along forward."""
        d = np.asarray(points, dtype=np.float64) - self.eye
        out = np.empty(d.shape)
        # element-wise, not a matrix product: BLAS would start threads that then spin while
        # the numba kernels run, and take a core from them
        for k, axis in enumerate((self.right, self.up, self.forward)):
            out[..., k] = d[..., 0] * axis[0] + d[..., 1] * axis[1] + d[..., 2] * axis[2]
        return out

    def projection(self) -> Projection:
        """The rasterizer's :class:`~engine.kernels.raster.Projection` of this camera."""
        return Projection(float(self.near), bool(self.perspective), float(self.scale_x),
                          float(self.scale_y), int(self.width), int(self.height))


def camera_frame(camera: Camera, width: int, height: int) -> CameraFrame:
    """Build the :class:`CameraFrame` of ``camera`` for a ``width`` × ``height`` image."""
    eye = np.asarray(camera.eye, dtype=np.float64)
    forward = np.asarray(camera.target, dtype=np.float64) - eye
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, np.asarray(camera.up, dtype=np.float64))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    aspect = width / height
    if camera.projection == "perspective":
        f = 1.0 / math.tan(math.radians(camera.fov) / 2.0)
        sx, sy = f / aspect, f
    else:
        sy = 2.0 / camera.height
        sx = sy / aspect
    return CameraFrame(eye, right, up, forward, camera.projection == "perspective", sx, sy,
                       camera.near, width, height)
