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
from typing import TYPE_CHECKING, Any

import numpy as np

from spectra.display import DEFAULT_LOG_MIN, display_map, encode_log

from .gallery import Context, Figure, FigureSpec
from .lecture_problems import FIGURES as PROBLEM_FIGURES

if TYPE_CHECKING:
    from ..rendering import RenderResult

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
    """A measured number for a caption: ``digits`` significant digits."""
    return f"{x:.{digits}g}"


def render_scene(s, **overrides: Any) -> RenderResult:
    """:func:`engine.render` (imported when the first figure renders)."""
    from ..rendering import render

    return render(s, **overrides)


# ----------------------------------------------------------------------------- figures

def lambert_sphere() -> dict:
    """A grey Lambertian sphere (k_d = 0.8) lit from the upper left, no ambient light: a dark
    end for the display mappings."""
    return {"camera": front_camera(),
            "ambient": {"spectrum": "D65", "intensity": 0.0},
            "light": [{"type": "directional", "direction": [0.6, -0.5, -0.62], "spectrum": "D65",
                       "intensity": 1.0}],
            "material": {"m": {"kd": 0.8, "ks": 0.0}},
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
    deviation = float(np.abs(ratios / r - 1.0).max())
    # linear levels: code value k shows k/255, so successive levels are in ratio (k+1)/k
    result = render_scene(scene(ctx, lambert_sphere()))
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
        f"level thresholds run from {fmt(thresholds[0])} to {fmt(thresholds[-1])}, and the 254 "
        f"successive ratios all equal r to within {deviation:.1e}. On the sphere's "
        f"{dark_pixels} pixels below a tenth of its peak the linear mapping uses {lin_levels} levels, the log mapping "
        f"{log_levels}.",
        (name,),
        {"log_min": i1, "r": r, "thresholds": thresholds, "ratios": ratios,
         "linear_levels": lin_levels, "log_levels": log_levels, "dark_pixels": dark_pixels})


GAMMA_DEVICES = (("a Macintosh-style display", 1.8), ("a CRT", 2.5))


def fig_gamma(ctx: Context) -> Figure:
    """Gamma correction for two devices."""
    n = panel_size(ctx)
    result = render_scene(scene(ctx, lambert_sphere()))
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


def terms_scene() -> dict:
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
    s = scene(ctx, terms_scene())
    result = render_scene(s, terms="ambient,diffuse,specular,background")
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


def highlight_scene(n: float, *, specular: str = "phong", kd: float = 0.15) -> dict:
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
        result = render_scene(scene(ctx, highlight_scene(n)), terms="specular")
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


HUE_ROWS = (
    ("hsv", "hue", [[h, 0.8, 0.9] for h in range(0, 360, 45)]),
    ("hsv", "saturation", [[210, s / 7, 0.9] for s in range(8)]),
    ("hsl", "lightness", [[30, 0.8, 0.1 + 0.8 * k / 7] for k in range(8)]),
    ("hsi", "intensity", [[120, 0.5, 0.06 * (k + 1)] for k in range(8)]),
)
"""The rows of the colour-picker figure: the model, the coordinate that varies, the triples."""


def _patch_grid(columns: int, rows: int, materials: list[str], *, pitch: float = 1.0,
                side: float = 0.86) -> list[dict]:
    """Square patches facing +z (the plane primitive turned by 90° about x), ``columns`` ×
    ``rows`` on a ``pitch`` grid centred at the origin, row 0 at the top."""
    objects = []
    for k, m in enumerate(materials):
        r, c = divmod(k, columns)
        objects.append({"mesh": "plane", "params": {"size": side}, "material": m,
                        "rotate": [90.0, 0.0, 0.0], "shading": "flat",
                        "translate": [(c - (columns - 1) / 2) * pitch,
                                      ((rows - 1) / 2 - r) * pitch, 0.0]})
    return objects


def patch_means(result: RenderResult, count: int, what: str = "rgb") -> np.ndarray:
    """(count, 3) mean of ``result.<what>`` over each object's pixels."""
    a = np.asarray(getattr(result, what), dtype=np.float64)
    return np.array([a[result.object_id == k].mean(axis=0) for k in range(count)])


def fig_hue(ctx: Context) -> Figure:
    """Hue, saturation and value / lightness / intensity: the colour pickers' coordinates."""
    from spectra._colour import colour

    triples = [(model, t) for model, _, row in HUE_ROWS for t in row]
    materials = {f"p{k}": {"ka": {model: t}, "kd": 0.0, "ks": 0.0}
                 for k, (model, t) in enumerate(triples)}
    n = panel_size(ctx)
    data = {"camera": {**front_camera(4.0)}, "ambient": {"spectrum": "D65", "intensity": 1.0},
            "material": materials, "object": _patch_grid(8, 4, list(materials))}
    result = render_scene(scene(ctx, data, width=2 * n, height=n, background=0.0))
    rgb = np.clip(patch_means(result, len(triples)), 0.0, 1.0)
    encoded = np.asarray(colour.cctf_encoding(rgb, function="sRGB"), dtype=np.float64)
    hsv, hsl = colour.RGB_to_HSV(encoded), colour.RGB_to_HSL(encoded)
    intensity = encoded.mean(axis=1)
    got = {"hue": hsv[0:8, 0] * 360.0, "saturation": hsv[8:16, 1], "lightness": hsl[16:24, 2],
           "intensity": intensity[24:32]}
    asked = {name: np.array([t[0] if name == "hue" else t[1] if name == "saturation" else t[2]
                             for t in row]) for _, name, row in HUE_ROWS}
    hue_error = (got["hue"] - asked["hue"] + 180.0) % 360.0 - 180.0
    errors = {"hue": float(np.abs(hue_error).max()),
              **{k: float(np.abs(got[k] - asked[k]).max()) for k in ("saturation", "lightness",
                                                                      "intensity")}}
    name = ctx.save("hue.png", [image(result)])
    return Figure(
        "hue", "Hue, saturation, value, lightness, intensity",
        "Colour pickers address encoded sRGB by hue (degrees around the hexagon), saturation "
        "and a brightness: value V = max(R′, G′, B′) ({ hsv }), lightness L = (max + min)/2 "
        "({ hsl }) or intensity I = (R′ + G′ + B′)/3 ({ hsi }).",
        "Patches given as reflectances { hsv = [h, s, v] } etc., lit by D65 ambient light of "
        "intensity 1 and read back from the render. Rows: hue 0–315° (s 0.8, v 0.9); saturation "
        "0–1 (h 210°, v 0.9); HSL lightness 0.1–0.9 (h 30°, s 0.8); HSI intensity 0.06–0.48 "
        f"(h 120°, s 0.5). Largest departure of the rendered colour from what was asked: hue "
        f"{errors['hue']:.2f}°, saturation {errors['saturation']:.3f}, lightness "
        f"{errors['lightness']:.3f}, intensity {errors['intensity']:.3f} (the reflectances are "
        f"Mallett & Yuksel's spectra of the colours, integrated over 400–700 nm).",
        (name,), {"asked": asked, "got": got, "errors": errors}, data={"result": result})


def fig_phong_blinn(ctx: Context) -> Figure:
    """R = 2N(N·L) − L against Blinn's H."""
    n_exp = 32.0
    light_dir = [0.55, -0.45, -0.7]  # travelling down-right-back: lit from the upper left
    cases = (("phong", n_exp), ("blinn", n_exp), ("blinn", 4 * n_exp))
    panels, peaks, areas, results = [], [], [], []
    for model, n in cases:
        data = highlight_scene(n, specular=model, kd=0.15)
        data["light"][0]["direction"] = light_dir
        res = render_scene(scene(ctx, data), terms="specular")
        p, _, a = highlight(res)
        peaks.append(p), areas.append(a), results.append(res)
        panels.append(image(res))
    name = ctx.save("phong-blinn.png", panels)
    return Figure(
        "phong-blinn", "Phong's R against Blinn's H",
        "Phong: spec = (R·V)^n with R = 2N(N·L) − L. Blinn: spec = (N·H)^n with "
        "H = (L + V)/|L + V|. "
        "The angle between N and H is half that between R and V (in the plane of L and V), so at "
        "equal n Blinn's highlight is wider; n_Blinn ≈ 4·n_Phong matches it.",
        f"Left to right: Phong n = {n_exp:g}, Blinn n = {n_exp:g}, Blinn n = {4 * n_exp:g}, lit from "
        f"the upper left. Pixels at or above half the specular peak: {areas[0]}, {areas[1]}, "
        f"{areas[2]}; peaks (Y) {peaks[0]:.4f}, {peaks[1]:.4f}, {peaks[2]:.4f} (k_s·I_L = 0.48).",
        (name,),
        {"cases": cases, "peaks": peaks, "half_areas": areas, "light_direction": light_dir,
         "ks": 0.6, "intensity": 0.8, "view": 2.3},
        data={"results": results})


def fig_lights(ctx: Context) -> Figure:
    """Several lights: the terms of each light add."""
    lights = [
        {"name": "red", "type": "directional", "direction": [0.8, -0.2, -0.55],
         "spectrum": {"rgb": [1.0, 0.08, 0.05]}, "intensity": 0.35},
        {"name": "green", "type": "directional", "direction": [0.0, -0.85, -0.5],
         "spectrum": {"rgb": [0.08, 1.0, 0.1]}, "intensity": 0.5},
        {"name": "blue", "type": "directional", "direction": [-0.8, -0.2, -0.55],
         "spectrum": {"rgb": [0.05, 0.15, 1.0]}, "intensity": 0.3},
    ]
    data = {"camera": front_camera(), "ambient": {"spectrum": "D65", "intensity": 0.03},
            "light": lights, "material": {"m": {"kd": 0.8, "ka": 0.8, "ks": 0.3, "shininess": 40}},
            "object": [sphere("m")]}
    s = scene(ctx, data)
    groups = ",".join(f"light:{light['name']}" for light in lights)
    result = render_scene(s, terms="ambient,background," + groups)
    t = result.terms
    total = sum(np.asarray(v.xyz, dtype=np.float64) for v in t.values())
    residual = float(np.abs(total - result.xyz).max() / np.abs(result.xyz).max())
    alone = {light["name"]: t[f"light.{light['name']}"] for light in lights}
    peaks = {k: float(luminance(v).max()) for k, v in alone.items()}
    name = ctx.save("lights.png", [image(v) for v in alone.values()] + [image(result)])
    return Figure(
        "lights", "Several lights",
        "I = k_a·I_a + Σ_L f_L·I_L·[k_d·(N·L) + k_s·spec_L]: every light adds its own diffuse "
        "and specular terms, computed with its own L.",
        "Left to right: a red light from the left, a green one from above, a blue one from the "
        "right, each alone, and the render with all three (and a faint ambient light). Peak Y "
        f"of each light's terms: red {peaks['red']:.3f}, green {peaks['green']:.3f}, blue "
        f"{peaks['blue']:.3f}; the three lights, the ambient term and the background sum to the "
        f"render to {residual:.2g} of its peak.",
        (name,), {"residual": residual, "peaks": peaks},
        data={"scene": s, "result": result})


ATTENUATION = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0), (0.2, 0.3, 0.1))
"""(c1, c2, c3) of the attenuation figure's panels."""
ATTENUATION_HEIGHT = 1.0
ATTENUATION_VIEW = 8.0


def fig_attenuation(ctx: Context) -> Figure:
    """Distance attenuation f = min(1/(c1 + c2·d + c3·d²), 1)."""
    n = panel_size(ctx)
    h, view = ATTENUATION_HEIGHT, ATTENUATION_VIEW
    # the pixel whose centre lies nearest x = 2 on the centre row, and its distance to the light
    col = min(range(n), key=lambda j: abs((2.0 * (j + 0.5) / n - 1.0) * view / 2 - 2.0))
    x = (2.0 * (col + 0.5) / n - 1.0) * view / 2
    d = math.hypot(x, h)
    panels, values, at_centre = [], [], []
    results = []
    for c in ATTENUATION:
        data = {"camera": {"projection": "orthographic", "eye": [0.0, 10.0, 0.0],
                           "target": [0.0, 0.0, 0.0], "up": [0.0, 0.0, -1.0], "height": view},
                "ambient": {"spectrum": "D65", "intensity": 0.0},
                "light": [{"type": "point", "position": [0.0, h, 0.0], "spectrum": "D65",
                           "intensity": 1.0, "attenuation": list(c), "shadows": False}],
                "material": {"floor": {"kd": 0.8, "ks": 0.0}},
                "object": [{"mesh": "plane", "params": {"size": 1.5 * view}, "material": "floor"}]}
        res = render_scene(scene(ctx, data))
        y = luminance(res)
        # f measured: Y / (k_d · I · N·L), N·L = h / d
        values.append(float(y[n // 2, col] / (0.8 * 1.0 * h / d)))
        at_centre.append(float(centre(y) / 0.8))
        panels.append(image(res))
        results.append(res)
    name = ctx.save("attenuation.png", panels)
    parts = [f"(c1, c2, c3) = ({c[0]:g}, {c[1]:g}, {c[2]:g}): f = {v:.4f}"
             for c, v in zip(ATTENUATION, values)]
    return Figure(
        "attenuation", "Distance attenuation",
        "f_L = min(1/(c1 + c2·d + c3·d²), 1), d the distance from the light to the point: constant, "
        "linear, quadratic (the inverse-square law) or a mix; clamped at 1.",
        f"A grey floor (k_d = 0.8) under a point light {h:g} above its centre, seen from above; "
        f"left to right {', '.join(str(c) for c in ATTENUATION)}. Measured f at the pixel "
        f"d = {d:.4f} from the light (Y / (k_d·I·N·L)): {'; '.join(parts)}. At the centre (d = "
        f"{h:g}) f = {', '.join(f'{v:.4f}' for v in at_centre)}.",
        (name,),
        {"coefficients": ATTENUATION, "d": d, "f": values, "f_centre": at_centre, "kd": 0.8,
         "height": h, "view": view},
        data={"results": results})


def fig_samples(ctx: Context) -> Figure:
    """3 wavelength samples against N under a spiky light (FL11)."""
    from spectra._colour import colour

    from spectra import delta_e_2000, reference_xyz, resolve_spectrum

    names = list(colour.SDS_COLOURCHECKERS["ColorChecker N Ohta"])
    materials = {f"p{k}": {"kd": f"colorchecker:{nm}", "ka": 0.0, "ks": 0.0}
                 for k, nm in enumerate(names)}
    n = panel_size(ctx)
    data = {"camera": front_camera(4.0 * 1.05),
            "light": [{"type": "directional", "direction": [0.0, 0.0, -1.0], "spectrum": "FL11",
                       "intensity": 1.0}],
            "material": materials, "object": _patch_grid(6, 4, list(materials))}
    s = scene(ctx, data, width=(3 * n) // 2, height=n)
    white = reference_xyz(np.ones(301), resolve_spectrum("FL11").values)
    runs = {"exact": render_scene(s, mode="exact"), "3": render_scene(s, samples=3),
            str(SAMPLES): render_scene(s, samples=SAMPLES)}
    xyz = {k: patch_means(r, len(names), "xyz") for k, r in runs.items()}
    de = {k: delta_e_2000(xyz[k], xyz["exact"], white) for k in ("3", str(SAMPLES))}
    name = ctx.save("samples.png", [image(runs["exact"]), image(runs["3"]),
                                    image(runs[str(SAMPLES)])])
    return Figure(
        "samples", "3 samples against N under a spiky light",
        "Colour is ∫ k_d(λ)·I(λ)·x̄ȳz̄(λ) dλ. Three samples (box bins of 100 nm) average the "
        "reflectance over each bin before multiplying by the light; under a light whose power sits "
        "in narrow lines (FL11: 435, 545, 610 nm) that average is not what the lines see. N "
        "samples converge to the 1 nm integral.",
        f"The ColorChecker under FL11: the 1 nm reference (exact mode), N = 3, N = {SAMPLES} "
        f"(box). CIEDE2000 against the reference over the 24 patches: N = 3 mean "
        f"{de['3'].mean():.2f}, max {de['3'].max():.2f}; N = {SAMPLES} mean "
        f"{de[str(SAMPLES)].mean():.2f}, max {de[str(SAMPLES)].max():.2f}.",
        (name,),
        {"delta_e": de, "white": white, "xyz": xyz, "patches": names},
        data={"results": runs, "scene": s})


def fig_shading(ctx: Context) -> Figure:
    """Flat, Gouraud and Phong shading of one coarse sphere."""
    from ..meshes import make_primitive

    subdivisions = 2
    mesh = make_primitive("sphere", {"subdivisions": subdivisions})
    normals = mesh.face_normals
    # the highlight in the middle of a front face: L is V reflected about that face's normal
    c = normals[int(np.argmax(normals @ (np.array([-0.35, 0.35, 0.87]) / 1.0)))]
    v = np.array([0.0, 0.0, 1.0])
    to_light = 2.0 * c * (c @ v) - v
    panels, results, peaks = [], {}, {}
    for model in ("flat", "gouraud", "phong"):
        data = {"camera": front_camera(),
                "ambient": {"spectrum": "D65", "intensity": 0.05},
                "light": [{"type": "directional", "direction": list(-to_light), "spectrum": "D65",
                           "intensity": 0.8}],
                "material": {"m": {"kd": {"rgb": [0.55, 0.35, 0.15]}, "ks": 0.5, "shininess": 40}},
                "object": [sphere("m", shading=model, subdivisions=subdivisions)]}
        res = render_scene(scene(ctx, data), terms="specular")
        results[model] = res
        peaks[model] = float(luminance(res.terms["specular"]).max())
        panels.append(image(res))
    on = results["phong"].mask
    flat_colours = len(np.unique(results["flat"].xyz[on].round(7), axis=0))
    y = {k: luminance(r) for k, r in results.items()}
    diff = {k: float(np.abs(y[k] - y["phong"])[on].mean()) for k in ("flat", "gouraud")}
    name = ctx.save("shading.png", panels)
    return Figure(
        "shading", "Flat, Gouraud and Phong shading",
        "Flat: the equation once per face, with the face normal. Gouraud: at the vertices, the "
        "colours interpolated across the face. Phong: the normal interpolated and the equation "
        "evaluated at every pixel.",
        f"A {len(mesh.faces)}-triangle icosphere, the light placed so that the highlight falls "
        f"in the middle of a face. Flat: {flat_colours} distinct colours on the sphere (one per "
        f"visible face). Peak of the specular term: flat {peaks['flat']:.3f}, Gouraud "
        f"{peaks['gouraud']:.3f}, Phong {peaks['phong']:.3f} (k_s·I_L = 0.4): Gouraud "
        f"interpolates the vertices' values and misses a highlight inside a face. Mean |ΔY| "
        f"from Phong: flat {diff['flat']:.4f}, Gouraud {diff['gouraud']:.4f}.",
        (name,),
        {"flat_colours": flat_colours, "peaks": peaks, "mean_difference": diff,
         "faces": len(mesh.faces), "highlight_normal": c, "ks": 0.5, "intensity": 0.8},
        data={"results": results})


# ----------------------------------------------------------------------------- the gallery

FIGURES: tuple[FigureSpec, ...] = (
    FigureSpec("log-ramp", "Linear and logarithmic intensity mapping", fig_log_ramp),
    FigureSpec("gamma", "Gamma correction for two devices", fig_gamma),
    FigureSpec("hue", "Hue, saturation, value, lightness, intensity", fig_hue),
    FigureSpec("terms", "Ambient, diffuse and specular terms", fig_terms),
    FigureSpec("shininess", "The shininess exponent n", fig_shininess),
    FigureSpec("phong-blinn", "Phong's R against Blinn's H", fig_phong_blinn),
    FigureSpec("lights", "Several lights", fig_lights),
    FigureSpec("attenuation", "Distance attenuation", fig_attenuation),
    FigureSpec("samples", "3 samples against N under a spiky light", fig_samples),
    FigureSpec("shading", "Flat, Gouraud and Phong shading", fig_shading),
    *PROBLEM_FIGURES,  # the generic problems of interpolated shading (lecture_problems.py)
)
"""The lecture's figures, in its order."""


def run_lecture(out, *, size: int = 192, only=None, progress=None) -> list[Figure]:
    """Render the lecture gallery (or the figures ``only`` names) into ``out``."""
    from .gallery import build_gallery, select

    return build_gallery(select(FIGURES, only), out, size=size, progress=progress)
