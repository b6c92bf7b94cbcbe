"""Look-at cameras: world → camera space → normalised device coordinates → raster space.

Camera space is right-handed with the camera looking down −z, x to the right and y up (the
OpenGL convention). Raster space has x to the right and y *down*, row 0 at the top; pixel
(row i, column j) is sampled at (j + 0.5, i + 0.5), as in OpenGL, pbrt and Mitsuba.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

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

    def to_raster(self, points: np.ndarray) -> np.ndarray:
        """``(..., 3)`` world points in front of the camera → ``(..., 2)`` raster (x, y)."""
        c = self.to_camera(points)
        if self.perspective:
            xn, yn = self.scale_x * c[..., 0] / c[..., 2], self.scale_y * c[..., 1] / c[..., 2]
        else:
            xn, yn = self.scale_x * c[..., 0], self.scale_y * c[..., 1]
        return np.stack([(xn + 1.0) * 0.5 * self.width, (1.0 - yn) * 0.5 * self.height], axis=-1)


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
