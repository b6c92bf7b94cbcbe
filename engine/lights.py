"""The scene's lights as the kernels see them: one entry per point-light source.

Point, directional and spot lights are one entry each. An area light of K samples is K
entries (docs/design.md, "Lights"): point lights at stratified positions over its shape,
each of intensity I/K, emitting with a cosine lobe about the light's direction
(I/K · max(cos θ_l, 0)), each attenuated with its own distance and shadowed with its own
visibility. The channel tables (:mod:`engine.tables`) treat each entry as a light, so the
XYZ-only contraction still holds.

Sampling pattern (deterministic, so renders are reproducible; no jitter):

* ``rect`` (w × h): K is factored as nx · ny with nx / ny as close as possible to w / h
  (nx along w); the samples are the centres of the nx × ny cells.
* ``disk`` (radius r): K = nx · ny as square as possible; the centres of the nx × ny cells of
  [−1, 1]² are mapped to the disk by Shirley & Chiu's concentric mapping (1997), which keeps
  the cells' areas equal, and scaled by r.

The light's frame: n = ``direction`` (unit), h-axis v = ``up`` (default world +y, or +z when n
is ±y) made orthogonal to n, w-axis u = v × n, so that (u, v, n) is right-handed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .scene import Light, Scene


@dataclass(frozen=True)
class LightEntries:
    """The kernels' light entries of a scene, E of them, in scene order (an area light's K
    samples one after another): ``source`` (E,) the index into ``scene.lights``; ``weight``
    (E,) the share of the light's intensity (1/K for area samples, else 1); ``position`` (E, 3);
    ``axis`` (E, 3) the unit direction the light travels along (directional lights, the spot
    axis, the area normal)."""

    source: np.ndarray
    weight: np.ndarray
    position: np.ndarray
    axis: np.ndarray

    def __len__(self) -> int:
        return int(self.source.shape[0])


def grid_shape(k: int, aspect: float = 1.0) -> tuple[int, int]:
    """(nx, ny) with nx · ny = k and nx / ny closest to ``aspect`` (ties: the larger nx)."""
    best, best_err = (k, 1), math.inf
    for ny in range(1, k + 1):
        if k % ny:
            continue
        nx = k // ny
        err = abs(math.log(nx / ny) - math.log(aspect))
        if err < best_err - 1e-12:
            best, best_err = (nx, ny), err
    return best


def concentric_disk(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shirley & Chiu's concentric mapping of the square [−1, 1]² onto the unit disk."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    x = np.zeros_like(a)
    y = np.zeros_like(a)
    outer = np.abs(a) > np.abs(b)
    nz = (a != 0) | (b != 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(outer, a, b)
        phi = np.where(outer, (math.pi / 4) * (b / a), math.pi / 2 - (math.pi / 4) * (a / b))
    x[nz] = (r * np.cos(phi))[nz]
    y[nz] = (r * np.sin(phi))[nz]
    return x, y


def light_frame(light: Light) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u, v, n) of an area light: n its direction, v its ``up`` (default world +y, or +z when
    n is ±y) made orthogonal to n, u = v × n (the w axis of a rect)."""
    n = np.asarray(light.direction, dtype=np.float64)
    up = np.asarray(light.up if light.up is not None else (0.0, 1.0, 0.0), dtype=np.float64)
    v = up - (up @ n) * n
    if light.up is None and np.linalg.norm(v) < 1e-9:
        up = np.array([0.0, 0.0, 1.0])
        v = up - (up @ n) * n
    v /= np.linalg.norm(v)
    u = np.cross(v, n)
    return u / np.linalg.norm(u), v, n


def area_samples(light: Light) -> np.ndarray:
    """(K, 3) world positions of an area light's samples (the module docstring's pattern)."""
    k = int(light.samples)
    u, v, _ = light_frame(light)
    if light.shape == "rect":
        w, h = light.size
        nx, ny = grid_shape(k, w / h)
        a = (np.arange(nx) + 0.5) / nx - 0.5
        b = (np.arange(ny) + 0.5) / ny - 0.5
        aa, bb = np.meshgrid(a * w, b * h, indexing="xy")
    else:
        nx, ny = grid_shape(k)
        a = 2.0 * (np.arange(nx) + 0.5) / nx - 1.0
        b = 2.0 * (np.arange(ny) + 0.5) / ny - 1.0
        aa, bb = np.meshgrid(a, b, indexing="xy")
        aa, bb = concentric_disk(aa, bb)
        aa, bb = aa * light.radius, bb * light.radius
    centre = np.asarray(light.position, dtype=np.float64)
    return centre + aa.reshape(-1, 1) * u + bb.reshape(-1, 1) * v


def light_area(light: Light) -> float:
    """The emitting area A of an area light (w·h or π r²)."""
    return float(light.size[0] * light.size[1]) if light.shape == "rect" else math.pi * light.radius ** 2


def light_entries(scene: Scene) -> LightEntries:
    """The kernels' light entries of ``scene`` (:class:`LightEntries`)."""
    source, weight, position, axis = [], [], [], []
    for i, light in enumerate(scene.lights):
        direction = np.asarray(light.direction if light.direction is not None else (0.0, 0.0, 0.0))
        if light.type == "area":
            points = area_samples(light)
            k = points.shape[0]
            source += [i] * k
            weight += [1.0 / k] * k
            position += list(points)
            axis += [direction] * k
        else:
            source.append(i)
            weight.append(1.0)
            position.append(np.asarray(light.position if light.position is not None else (0.0, 0.0, 0.0)))
            axis.append(direction)
    n = len(source)
    return LightEntries(np.array(source, dtype=np.int64), np.array(weight, dtype=np.float64),
                        np.array(position, dtype=np.float64).reshape(n, 3),
                        np.array(axis, dtype=np.float64).reshape(n, 3))
