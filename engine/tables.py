"""Channel tables for the shading kernels: the scene's spectra, sampled and multiplied.

For material m and light L, the kernels need the per-channel products
``A[m] = k_a,m ⊙ I_a``, ``D[m, L] = f_L · k_d,m ⊙ I_L`` and ``S[m, L] = f_L · k_s,m ⊙ I_L``
(:class:`ChannelTables`), where
every spectrum has been brought to the render's :class:`~spectra.Sampling` (reflectances with
its reflectance operator, lights with its light operator and normalised to Y = intensity),
and ``f_L`` is a light's attenuation when it does not depend on distance (folded in here so
that the kernel skips it). Three channel layouts:

``"xyz"``       the products contracted with the sampling's XYZ weights (C = 3): the kernel
                output is CIE XYZ directly (spectral mode without a spectral output);
``"samples"``   the N sample values themselves (C = N; RGB mode: the 3 linear sRGB channels);
``"samples+xyz"`` both, concatenated (C = N + 3): the per-pixel spectrum and its XYZ.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np

from spectra import Sampling, normalise_light, resolve_spectrum, spectrum_xyz
from spectra.cmfs import cmfs

from .scene import Scene

LAYOUTS = ("xyz", "samples", "samples+xyz")
TABLE_LIMIT = 1e300
"""Largest magnitude a table entry may have (intensities near float64's limit are clamped)."""


ChannelTables = namedtuple("ChannelTables", "ambient diffuse specular background")
ChannelTables.__doc__ = """The kernels' channel tables, float64, C-contiguous: ``ambient``
A = k_a ⊙ I_a (M, C), ``diffuse`` D = f_L · k_d ⊙ I_L and ``specular`` S = f_L · k_s ⊙ I_L
(M, L, C), ``background`` (C,). A namedtuple, so that the numba kernels take it as one
argument."""


def constant_attenuation(attenuation: tuple[float, float, float]) -> float | None:
    """The attenuation factor when it does not depend on distance (c2 = c3 = 0), else None."""
    c1, c2, c3 = attenuation
    if c2 == 0.0 and c3 == 0.0:
        return 1.0 if c1 <= 1.0 else 1.0 / c1
    return None


def scene_light_spectrum(scene: Scene) -> np.ndarray:
    """``(301,)`` the light a white diffuser facing every light head-on would receive.

    The sum, on the 1 nm grid, of every light's spectrum and the ambient spectrum, each
    normalised to its own luminance ``intensity`` (distance attenuation ignored). It is the
    reference of the ``prefiltered`` placement and, integrated, the white of colour
    differences (:func:`scene_white_xyz`).
    """
    cmf_y = cmfs(scene.render.observer)[:, 1]
    total = np.zeros(cmf_y.shape[0])
    sources = [(l.spectrum.values, l.intensity) for l in scene.lights]
    sources.append((scene.ambient.spectrum.values, scene.ambient.intensity))
    for values, intensity in sources:
        y = float(values @ cmf_y)
        if intensity > 0 and y > 0:
            total += values * (intensity / y)
    return total


def scene_white(scene: Scene) -> tuple[np.ndarray, str]:
    """The white point for CIE Lab and ΔE of renders of ``scene``, and a description.

    XYZ (3,) of the perfect white diffuser (kd = ka = 1) lit head-on, unattenuated, by every
    light of the scene and by the ambient light at once, 1 nm reference: the integral of
    :func:`scene_light_spectrum`, so Y = the sum of the intensities. A scene with no light at
    all falls back to D65 with Y = 1 (the light the background is seen under).
    """
    observer = scene.render.observer
    xyz = spectrum_xyz(scene_light_spectrum(scene), observer)
    parts = [f"{l.spectrum.label} (Y={l.intensity:g})" for l in scene.lights if l.intensity > 0]
    if scene.ambient.intensity > 0:
        parts.append(f"ambient {scene.ambient.spectrum.label} (Y={scene.ambient.intensity:g})")
    if xyz[1] > 0:
        what = "the light" if len(parts) == 1 else "the sum of the lights"
        return xyz, f"white diffuser lit head-on by {what}: " + " + ".join(parts) + ", 1 nm reference"
    d65 = resolve_spectrum("D65").values
    xyz = spectrum_xyz(d65, observer) / float(d65 @ cmfs(observer)[:, 1])
    return xyz, "no lights: D65 with Y=1 (the background's light)"


def scene_white_xyz(scene: Scene) -> np.ndarray:
    """XYZ (3,) of :func:`scene_white`."""
    return scene_white(scene)[0]


def background_radiance(scene: Scene, sampling: Sampling) -> np.ndarray:
    """``(N,)`` sampled radiance seen where no geometry is.

    The ``background`` spectrum is read as a reflectance lit by D65 of luminance 1, so
    ``background = 0.5`` is a neutral grey of Y = 0.5 and ``background = 1`` is the sRGB white.
    """
    d65 = normalise_light(resolve_spectrum("D65"), 1.0, sampling, label="D65 (background)")
    return sampling.sample_reflectance(scene.render.background.values) * d65


def build_tables(scene: Scene, sampling: Sampling, layout: str = "xyz",
                 weights: np.ndarray | None = None) -> tuple[ChannelTables, tuple[str, ...]]:
    """Sample every material and light of ``scene`` and build the kernels' channel tables;
    returns them and the material names in the order of their rows (M). ``weights`` (N, 3)
    replace the sampling's XYZ weights in the contraction (a camera's sensor weights,
    :func:`spectra.sensors.sensor_weights`); lights are normalised to luminance either way."""
    names = tuple(scene.materials)
    mats = [scene.materials[n] for n in names]
    ambient = normalise_light(scene.ambient.spectrum, scene.ambient.intensity, sampling,
                              label=scene.ambient.spectrum.label, where=f"{scene.name}: ambient") \
        if scene.ambient.intensity > 0 else np.zeros(sampling.n)
    lights = np.zeros((len(scene.lights), sampling.n))
    for i, light in enumerate(scene.lights):
        lights[i] = normalise_light(light.spectrum, light.intensity, sampling, label=light.spectrum.label,
                                    where=f"{scene.name}: {light.name}")
        if light.type == "point":
            f = constant_attenuation(light.attenuation)
            if f is not None:
                lights[i] *= f
    k_d, k_s, k_a = (np.array([sampling.sample_reflectance(getattr(m, k).values) for m in mats])
                     .reshape(len(mats), sampling.n) for k in ("kd", "ks", "ka"))
    A = k_a * ambient[None, :]
    D = k_d[:, None, :] * lights[None, :, :]
    S = k_s[:, None, :] * lights[None, :, :]
    bg = background_radiance(scene, sampling)
    w = sampling.xyz_weights if weights is None else weights
    if layout == "xyz":
        A, D, S, bg = A @ w, D @ w, S @ w, bg @ w
    elif layout == "samples+xyz":
        A = np.concatenate([A, A @ w], axis=-1)
        D = np.concatenate([D, D @ w], axis=-1)
        S = np.concatenate([S, S @ w], axis=-1)
        bg = np.concatenate([bg, bg @ w])
    elif layout != "samples":
        raise ValueError(f"unknown channel layout {layout!r}; known: {LAYOUTS}")
    c = bg.shape[-1]
    # Bound the tables so that a pixel's sum of a few terms cannot overflow float64 (and so
    # can never become Inf or NaN in the kernels); float32 outputs are clamped there.
    A, D, S, bg = (np.clip(np.nan_to_num(a, nan=0.0), -TABLE_LIMIT, TABLE_LIMIT)
                   for a in (A, D, S, bg))
    tables = ChannelTables(np.ascontiguousarray(A.reshape(len(mats), c)),
                           np.ascontiguousarray(D.reshape(len(mats), len(scene.lights), c)),
                           np.ascontiguousarray(S.reshape(len(mats), len(scene.lights), c)),
                           np.ascontiguousarray(bg))
    return tables, names
