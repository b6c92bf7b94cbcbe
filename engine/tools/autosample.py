"""``--samples auto``: choose N and the placement from the scene's own spectra.

No image is rendered. Every pixel of a render is a non-negative combination of a few
*terms*, each the product of one material spectrum and one light spectrum (docs/design.md's
equation): ka·Ia, kd·I_L and ks·I_L for every material in use and every light. For each
candidate sampling the error of a term is the CIEDE2000 between its XYZ in that sampling
and its exact 1 nm XYZ, on Lab relative to the scene's white (:func:`scene_white_xyz`), with
the term at full strength (head-on, unattenuated, the brightest it can appear unless
specular highlights add up). The estimate also includes each material lit head-on by all
lights at once (ambient + diffuse + specular). The chosen setting is the smallest N, among
:data:`CANDIDATE_SAMPLES` and the placements, whose *worst* term error is at most the
target; rendered pixels are mostly dimmer mixtures of these terms, so the image's ΔE comes out
below the target (the tests check its maximum on the demo scenes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spectra import SpectrumError, delta_e_2000, make_sampling, normalise_light
from spectra.cmfs import cmfs

from ..errors import SceneError
from ..scene import Scene
from ..tables import scene_light_spectrum, scene_white_xyz

CANDIDATE_SAMPLES = (1, 2, 3, 4, 5, 6, 8, 10, 12, 16, 20, 24, 31, 40, 50, 61, 81, 101, 151, 201, 301)
"""The values of N that ``auto`` considers, smallest first."""

AUTO_PLACEMENTS = ("prefiltered", "box", "midpoint")
"""Placements ``auto`` considers; at equal N the one with the smallest error wins."""


@dataclass(frozen=True)
class SamplingChoice:
    """The result of :func:`choose_sampling`: ``samples``, ``placement``, the estimated worst
    term ΔE2000 of that choice, and ``table``: (placement, N, worst ΔE) for every candidate
    evaluated."""

    samples: int
    placement: str
    estimate: float
    table: tuple[tuple[str, int, float], ...]


def _terms(scene: Scene) -> tuple[list, list, tuple]:
    """(kd, ks, ka) of every material in use, (spectrum, intensity) of every light that is on,
    and the ambient's (spectrum, intensity)."""
    used = {o.material for o in scene.objects}
    wl = scene.render.wavelengths
    reflectances = []
    for name, m in scene.materials.items():
        if name in used:
            reflectances.append((m.kd.on(wl), m.ks.on(wl), m.ka.on(wl)))
    lights = [(l.spectrum.on(wl), l.intensity) for l in scene.lights if l.intensity > 0]
    ambient = (scene.ambient.spectrum.on(wl), scene.ambient.intensity)
    return reflectances, lights, ambient


def estimate_error(scene: Scene, samples: int, placement: str) -> float:
    """Worst per-term CIEDE2000 of ``scene``'s spectral products in one sampling."""
    observer, wavelengths = scene.render.observer, scene.render.wavelengths
    cmf = cmfs(observer, wavelengths)
    reference = scene_light_spectrum(scene)
    sampling = make_sampling(int(samples), placement, observer, reference, wavelengths)
    white = scene_white_xyz(scene)
    reflectances, lights, ambient = _terms(scene)
    exact_l, sampled_l = [], []
    for values, intensity in lights + ([ambient] if ambient[1] > 0 else []):
        y = float(values @ cmf[:, 1])
        exact_l.append(values * (intensity / y))
        sampled_l.append(normalise_light(values, intensity, sampling))
    n_lights = len(lights)
    exact_xyz, approx_xyz = [], []
    for kd, ks, ka in reflectances:
        refl_exact = {"kd": kd, "ks": ks, "ka": ka}
        refl_samp = {k: sampling.sample_reflectance(v) for k, v in refl_exact.items()}
        total_e = np.zeros(3)
        total_a = np.zeros(3)
        for j, (le, ls) in enumerate(zip(exact_l, sampled_l)):
            keys = ("ka",) if j >= n_lights else ("kd", "ks")
            for k in keys:
                if not np.any(refl_exact[k] > 0):
                    continue
                e = (refl_exact[k] * le) @ cmf
                a = sampling.to_xyz(refl_samp[k] * ls)
                exact_xyz.append(e)
                approx_xyz.append(a)
                total_e += e
                total_a += a
        exact_xyz.append(total_e)
        approx_xyz.append(total_a)
    if not exact_xyz:
        return 0.0
    return float(np.max(delta_e_2000(np.array(approx_xyz), np.array(exact_xyz), white)))


def choose_sampling(scene: Scene, target_de: float, *, placements: tuple[str, ...] = AUTO_PLACEMENTS,
                    candidates: tuple[int, ...] = CANDIDATE_SAMPLES) -> SamplingChoice:
    """The smallest N (and best placement at that N) whose estimated worst term ΔE2000 is at
    most ``target_de``; N = 301 box (exact; the size of ``render.wavelengths``) if nothing
    smaller qualifies. Candidates beyond the range's size are skipped.

    Raises :class:`SceneError` for a target that is not a positive number.
    """
    if isinstance(target_de, bool) or not isinstance(target_de, int | float) or not target_de > 0:
        raise SceneError(f"target_de: expected a ΔE2000 > 0, got {target_de!r}")
    table = []
    size = scene.render.wavelengths.size
    for n in candidates:
        if n > size:
            continue
        best = None
        for placement in placements:
            try:
                err = estimate_error(scene, n, placement)
            except SpectrumError:  # e.g. a line that midpoint samples cannot see
                continue
            table.append((placement, n, err))
            if best is None or err < best[1]:
                best = (placement, err)
        if best is not None and best[1] <= target_de:
            return SamplingChoice(n, best[0], best[1], tuple(table))
    return SamplingChoice(size, "box", 0.0, tuple(table))
