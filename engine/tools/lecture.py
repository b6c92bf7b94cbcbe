"""The shading lecture as a gallery (``spectrashade lecture -o DIR``; issue 16).

One figure per idea, in the lecture's order (:data:`FIGURES`). Each figure is a function
``make(ctx) -> Figure`` (:mod:`engine.tools.gallery`): it builds small scenes with
:func:`engine.scene_from_dict`, renders them at ``ctx.size`` pixels a panel, measures the
numbers its claim is about on those renders, and writes one PNG of panels side by side. To add
a figure: write such a function and put a :class:`~engine.tools.gallery.FigureSpec` for it in
:data:`FIGURES` where it belongs in the lecture.

Conventions shared by the figures: orthographic cameras looking down −z (so V = (0, 0, 1)
everywhere) or straight down at a ground plane, odd panel sizes (a pixel centre lies on the
optical axis), directional lights where the claim is about the lobe, constant (grey)
reflectances where a test evaluates the equation in numpy. docs/lecture.md lists the figures.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from spectra.display import DEFAULT_LOG_MIN, display_map, encode_log

from ..rendering import RenderResult
from .gallery import Context, Figure, FigureSpec

SAMPLES = 31
"""Wavelength samples of the figures' spectral renders (box)."""


# ----------------------------------------------------------------------------- scene helpers

def panel_size(ctx: Context) -> int:
    """The panel side in pixels: ``ctx.size`` made odd, so that the centre pixel's centre is on
    the optical axis."""
    return ctx.size | 1


def front_camera(view: float = 2.3) -> dict:
    """An orthographic camera on +z looking at the origin, ``view`` world units tall."""
    return {"projection": "orthographic", "eye": [0.0, 0.0, 10.0], "target": [0.0, 0.0, 0.0],
            "up": [0.0, 1.0, 0.0], "height": view}


def sphere(material: str, *, shading: str = "phong", subdivisions: int = 4,
           translate=(0.0, 0.0, 0.0), radius: float = 1.0) -> dict:
    """A unit icosphere object (subdivisions ≥ 1 put a vertex exactly at (0, 0, r))."""
    return {"mesh": "sphere", "params": {"subdivisions": subdivisions, "radius": radius},
            "material": material, "shading": shading, "translate": list(translate)}


def scene(ctx: Context, data: dict, *, width: int | None = None, height: int | None = None,
          **render_keys: Any):
    """A scene from ``data`` (a scene file's tables) at the panel size, spectral N = 31."""
    from .. import scene_from_dict

    n = panel_size(ctx)
    render = {"width": width or n, "height": height or n, "mode": "spectral",
              "samples": SAMPLES, "background": 0.02, **data.get("render", {}), **render_keys}
    return scene_from_dict({**data, "render": render}, source="lecture")


def image(result: RenderResult, **output: Any) -> np.ndarray:
    """The 8-bit display image of a render (:func:`engine.output.display_image`)."""
    from ..output import display_image

    return display_image(result, **output)


def luminance(result: RenderResult) -> np.ndarray:
    """Y of a render, (H, W) float64."""
    return np.asarray(result.xyz[:, :, 1], dtype=np.float64)


def centre(a: np.ndarray):
    """The value at the centre pixel of an odd-sized image."""
    return a[a.shape[0] // 2, a.shape[1] // 2]


def fmt(x: float, digits: int = 4) -> str:
    return f"{x:.{digits}g}"


# ----------------------------------------------------------------------------- figures

def lambert_sphere(ctx: Context, kd: Any = 0.8, *, light_intensity: float = 1.0) -> dict:
    """A grey Lambertian sphere lit from the upper left, no ambient: a dark end to map."""
    return {"camera": front_camera(),
            "ambient": {"spectrum": "D65", "intensity": 0.0},
            "light": [{"type": "directional", "direction": [0.6, -0.5, -0.62], "spectrum": "D65",
                       "intensity": light_intensity}],
            "material": {"m": {"kd": kd, "ks": 0.0}},
            "object": [sphere("m")]}


def fig_log_ramp(ctx: Context) -> Figure:
    """Linear against logarithmic 256-level intensity mapping."""
    i1 = DEFAULT_LOG_MIN
    r = i1 ** (-1.0 / 254.0)
    n = panel_size(ctx)
    # a ramp of intensities I_1/2 .. 1, geometric across the panel, mapped both ways
    ramp = np.geomspace(i1 / 2, 1.0, 2 * n)
    strip = np.repeat(np.repeat(ramp[None, :, None], n // 3, axis=0), 3, axis=2)
    lin_strip = display_map(strip, "linear")
    log_strip = display_map(strip, "log", log_min=i1)
    # the lowest intensity of each log level, found on the mapping itself by bisection
    lo, hi = np.full(255, 1e-6), np.full(255, 2.0)
    levels = np.arange(1, 256)
    for _ in range(80):
        mid = np.sqrt(lo * hi)
        above = encode_log(mid, i1).astype(int) >= levels
        hi, lo = np.where(above, mid, hi), np.where(above, lo, mid)
    thresholds = hi
    ratios = thresholds[1:] / thresholds[:-1]
    # linear levels: code value k shows k/255, so successive levels are in ratio (k+1)/k
    result = _render(scene(ctx, lambert_sphere(ctx)))
    lin, log = image(result, display="linear"), image(result, display="log", log_min=i1)
    # the dark end: pixels of the sphere below a tenth of the peak intensity
    y = np.asarray(result.rgb[:, :, 1], dtype=np.float64)
    dark = result.mask & (y < 0.1 * y[result.mask].max())
    lin_levels = len(np.unique(lin[dark][:, 1]))
    log_levels = len(np.unique(log[dark][:, 1]))
    dark_pixels = int(np.count_nonzero(dark))
    name = ctx.save("log-ramp.png", [lin_strip, log_strip, lin, log], columns=2)
    return Figure(
        "log-ramp", "Linear and logarithmic intensity mapping",
        "256 levels. Linear: level k shows I = k/255, so successive levels are in ratio (k+1)/k "
        "(2 at the dark end). Logarithmic: I_j = I_1·r^(j−1), j = 1..255, with "
        "r = I_1^(−1/254), so that I_255 = 1 and every step is the same ratio r.",
        f"Top: a ramp from I_1/2 to 1 (geometric across the panel) mapped linearly (left) and "
        f"logarithmically (right); bottom: a Lambertian sphere mapped both ways. "
        f"I_1 = {fmt(i1)}, r = I_1^(−1/254) = {r:.6f}. Measured on the log mapping: the 255 "
        f"level thresholds run from {fmt(thresholds[0])} to {fmt(thresholds[-1])}, successive "
        f"ratios {ratios.min():.6f} to {ratios.max():.6f}. On the sphere's {dark_pixels} pixels "
        f"below a tenth of its peak the linear mapping uses {lin_levels} levels, the log mapping "
        f"{log_levels}.",
        (name,),
        {"log_min": i1, "r": r, "thresholds": thresholds, "ratios": ratios,
         "linear_levels": lin_levels, "log_levels": log_levels, "dark_pixels": dark_pixels})


GAMMA_DEVICES = (("a Macintosh-style display", 1.8), ("a CRT", 2.5))


def fig_gamma(ctx: Context) -> Figure:
    """Gamma correction for two devices."""
    n = panel_size(ctx)
    result = _render(scene(ctx, lambert_sphere(ctx)))
    ramp = np.linspace(0.0, 1.0, n)
    strip = np.repeat(np.repeat(ramp[None, :, None], n // 3, axis=0), 3, axis=2)
    half = int(np.argmin(np.abs(ramp - 0.5)))
    panels, measured, parts = [], {}, []
    linear = np.clip(np.asarray(result.rgb, dtype=np.float64), 0, 1)[result.mask]
    coded = {}
    for label, g in GAMMA_DEVICES:
        s = display_map(strip, "gamma", gamma=g)
        coded[g] = image(result, display="gamma", gamma=g)
        panels += [s]
        measured[f"mid_code_{g}"] = int(s[0, half, 1])
        measured[f"mid_intensity_{g}"] = float(ramp[half])
    panels += [coded[g] for _, g in GAMMA_DEVICES]
    (la, ga), (lb, gb) = GAMMA_DEVICES
    for shown, device in ((ga, ga), (gb, gb), (ga, gb), (gb, ga)):
        seen = (coded[shown][result.mask].astype(np.float64) / 255.0) ** device
        measured[f"error_{shown}_on_{device}"] = float(np.abs(seen - linear).max())
    for label, g in GAMMA_DEVICES:
        parts.append(f"γ = {g} ({label}): I = {measured[f'mid_intensity_{g}']:.3f} is sent as code "
                     f"{measured[f'mid_code_{g}']}")
    name = ctx.save("gamma.png", panels, columns=2)
    return Figure(
        "gamma", "Gamma correction for two devices",
        "A display shows code value V ∈ [0, 1] as intensity I = V^γ; to show I, send "
        "V = I^(1/γ). An image corrected for one device is wrong on another.",
        f"Left column γ = {ga}, right column γ = {gb}: a linear ramp of intensities 0..1 and the "
        f"sphere, each corrected for its device. {'; '.join(parts)}. Intensity each device shows "
        f"against the render's linear value, over the sphere: max error "
        f"{measured[f'error_{ga}_on_{ga}']:.4f} (γ {ga} image on its device) and "
        f"{measured[f'error_{gb}_on_{gb}']:.4f} (γ {gb} on its own), only quantisation; the γ {ga} "
        f"image on the γ {gb} device is off by up to {measured[f'error_{ga}_on_{gb}']:.3f} (too "
        f"dark), the γ {gb} image on the γ {ga} device by {measured[f'error_{gb}_on_{ga}']:.3f} "
        f"(too light).",
        (name,), measured)


def terms_scene(ctx: Context) -> dict:
    """A grey sphere (k_a = k_d = 0.6, k_s = 0.5, n = 30) under a bluish ambient light and a
    warm directional light: the three terms look different."""
    return {"camera": front_camera(),
            "ambient": {"spectrum": {"rgb": [0.3, 0.45, 1.0]}, "intensity": 0.15},
            "light": [{"name": "sun", "type": "directional", "direction": [0.45, -0.45, -0.77],
                       "spectrum": "blackbody:3200", "intensity": 0.9}],
            "material": {"m": {"kd": 0.6, "ka": 0.6, "ks": 0.5, "shininess": 30}},
            "object": [sphere("m")]}


def fig_terms(ctx: Context) -> Figure:
    """Ambient, diffuse and specular terms apart and summed."""
    s = scene(ctx, terms_scene(ctx))
    result = _render(s, terms="ambient,diffuse,specular,background")
    t = result.terms
    parts = [t[k] for k in ("ambient", "diffuse", "specular")]
    total = sum(np.asarray(t[k].xyz, dtype=np.float64) for k in t)
    full = np.asarray(result.xyz, dtype=np.float64)
    residual = float(np.abs(total - full).max() / np.abs(full).max())
    peaks = {k: float(luminance(t[k]).max()) for k in ("ambient", "diffuse", "specular")}
    name = ctx.save("terms.png", [image(p) for p in parts] + [image(result)])
    return Figure(
        "terms", "Ambient, diffuse and specular terms",
        "I = k_a·I_a + Σ_L f_L·I_L·[k_d·(N·L) + k_s·(R·V)^n]: three terms, each linear in "
        "its light; the image is their sum.",
        f"Left to right: the ambient term k_a·I_a (bluish sky, Y peak {fmt(peaks['ambient'])}), "
        f"the diffuse term (warm sun, Y peak {fmt(peaks['diffuse'])}), the specular term (Y peak "
        f"{fmt(peaks['specular'])}), and the render. Measured: ambient + diffuse + specular + "
        f"background differs from the render by at most {residual:.2g} of its peak "
        f"(float32 rounding).",
        (name,),
        {"residual": residual, "peaks": peaks},
        data={"scene": s, "result": result})


SHININESS = (1, 2, 4, 8, 16, 32, 64, 128, 256)


def highlight_scene(ctx: Context, n: float, *, specular: str = "phong", kd: float = 0.15) -> dict:
    """A sphere lit by a directional light from the viewer (L = V = (0, 0, 1)): R·V = cos 2θ
    and N·H = cos θ at a point whose normal is θ from the view, and the peak (θ = 0) is the
    centre pixel, a vertex of the icosphere with normal (0, 0, 1)."""
    return {"camera": front_camera(),
            "ambient": {"spectrum": "D65", "intensity": 0.0},
            "light": [{"name": "head", "type": "directional", "direction": [0.0, 0.0, -1.0],
                       "spectrum": "D65", "intensity": 0.8}],
            "material": {"m": {"kd": {"rgb": [0.2, 0.3, 0.7]} if kd else 0.0, "ks": 0.6,
                               "shininess": n, "specular": specular}},
            "object": [sphere("m")]}


def highlight(result: RenderResult) -> tuple[float, float, int]:
    """(peak of the specular term's Y, its value at the centre pixel, pixels at or above half
    the peak) of a render with ``terms="specular"``."""
    y = luminance(result.terms["specular"])
    peak = float(y.max())
    return peak, float(centre(y)), int(np.count_nonzero(y >= 0.5 * peak))


def fig_shininess(ctx: Context) -> Figure:
    """The shininess series: the highlight narrows, its peak stays."""
    panels, peaks, centres, areas = [], [], [], []
    for n in SHININESS:
        result = _render(scene(ctx, highlight_scene(ctx, n)), terms="specular")
        p, c, a = highlight(result)
        peaks.append(p), centres.append(c), areas.append(a)
        panels.append(image(result))
    peaks, areas = np.array(peaks), np.array(areas)
    spread = float((peaks.max() - peaks.min()) / peaks.max())
    name = ctx.save("shininess.png", panels)
    return Figure(
        "shininess", "The shininess exponent n",
        "The specular term k_s·I_L·(R·V)^n: as n grows the highlight narrows; its peak, where "
        "R = V, is k_s·I_L for every n.",
        f"n = {', '.join(map(str, SHININESS))}, lit from the viewer (k_s = 0.6, I_L = 0.8). "
        f"Measured peak of the specular term's Y: {peaks.min():.7f} to {peaks.max():.7f} "
        f"(relative spread {spread:.1e}); pixels at or above half the peak: "
        f"{', '.join(map(str, areas))} (the panel is {panel_size(ctx)} px square).",
        (name,),
        {"shininess": SHININESS, "peaks": peaks, "centres": np.array(centres),
         "half_areas": areas, "spread": spread, "ks": 0.6, "intensity": 0.8,
         "pixel": 2.3 / panel_size(ctx)})


def _render(s, **kw) -> RenderResult:
    from ..rendering import render

    return render(s, **kw)


# ----------------------------------------------------------------------------- the gallery

FIGURES: tuple[FigureSpec, ...] = (
    FigureSpec("log-ramp", "Linear and logarithmic intensity mapping", fig_log_ramp),
    FigureSpec("gamma", "Gamma correction for two devices", fig_gamma),
    FigureSpec("terms", "Ambient, diffuse and specular terms", fig_terms),
    FigureSpec("shininess", "The shininess exponent n", fig_shininess),
)
"""The lecture's figures, in its order."""


def run_lecture(out, *, size: int = 192, only=None, progress=None) -> list[Figure]:
    """Render the lecture gallery (or the figures ``only`` names) into ``out``."""
    from .gallery import build_gallery, select

    return build_gallery(select(FIGURES, only), out, size=size, progress=progress)
