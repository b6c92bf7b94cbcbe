"""``spectrashade compare``: spectral vs RGB rendering of one scene, pixel by pixel.

:func:`compare` renders a scene twice with identical geometry and settings, once in spectral
mode (N wavelength samples) and once in the classic 3-channel RGB mode, and measures where and
by how much the RGB renderer departs from the spectral result: a per-pixel CIEDE2000 map
between the spectral XYZ and the RGB render's XYZ (its linear sRGB converted back to XYZ),
over the pixels covered by geometry.

White point. CIEDE2000 is computed on CIE Lab, which needs a reference white. The white used
is :func:`engine.tables.scene_white`: the XYZ of the perfect white diffuser lit head-on by
every light of the scene and the ambient light, 1 nm reference (for one light of intensity 1
and no ambient, that light's XYZ with Y = 1), the same white ``sweep`` and ``--samples auto``
use. XYZ is divided by the white's Y, and the white's chromaticity is the Lab reference white
(:func:`spectra.delta_e_2000`). ``white=`` overrides it. The white used is written into
``stats.json`` (XYZ and xy) and printed.

Outputs written into ``out_dir`` (each file atomically, through :mod:`engine.output.atomic`):

``spectral.png``, ``rgb.png``
    the two renders, display-mapped as ``render`` would (the scene's display settings);
``delta_e.png``
    the CIEDE2000 heatmap with a labelled colour bar (0 to max(max ΔE, 1)), background pixels
    drawn in a flat grey and labelled as such, each object's name and mean ΔE written on it;
    next to it the amplified difference (:func:`amplified_difference`);
``side_by_side.png``
    spectral, RGB, the heatmap and the amplified difference, labelled;
``spectral.exr``, ``rgb.exr``
    scene-linear float32 (or half with the scene's ``half``) EXRs, channels R, G, B (linear
    sRGB), exposure applied as ``render`` does;
``stats.json``
    mean, median, 95th percentile and max ΔE2000 over the covered pixels, per-object stats,
    the white point, N, placement, observer and both render times.

No NaN reaches an output: ``delta_e`` is 0 on background pixels and comes with ``mask``;
statistics of an image without covered pixels are ``null`` in the JSON.

Render times are steady-state: a 1×1 RGB-mode render of the scene runs first so that
neither timed render pays numba's one-off loading of the compiled kernels.

matplotlib is imported only inside the plotting functions, through its object-oriented API on
an Agg canvas (``Figure`` + ``FigureCanvasAgg``): no pyplot, no change to the global backend,
so headless runs work and an interactive session's backend is left alone.
"""

from __future__ import annotations

import json
import math
import os
import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from spectra._colour import colour  # without colour.plotting (matplotlib)
from spectra import (Spectrum, SpectrumError, delta_e_2000, delta_e_statistics,
                     encode, resolve_spectrum, spectrum_xyz, xyz_to_lab, xyz_to_linear_srgb)

from ..output.atomic import atomic_write, check_output_folder, make_output_folder
from ..errors import SceneError
from ..rendering import RenderResult, effective_settings, render
from ..scene import Scene, load_scene
from ..tables import scene_white

FILES = ("spectral.png", "rgb.png", "delta_e.png", "side_by_side.png", "spectral.exr", "rgb.exr",
         "stats.json")
"""The files :func:`compare` writes into its output folder."""

BACKGROUND_COLOUR = "#c8c8c8"
"""Flat grey of background (not covered) pixels in the ΔE heatmaps."""

AMPLIFY_GAIN = 10.0
"""Gain of the amplified-difference panel: a difference of ΔE 1 moves 10 Lab units."""
AMPLIFY_L_OFFSET = 50.0
"""L* of "no difference" in the amplified-difference panel (a mid grey)."""

_DPI = 100
SRGB_WHITE_XY = np.asarray(colour.RGB_COLOURSPACES["sRGB"].whitepoint, dtype=np.float64)
"""xy of sRGB's D65 white: the reference white of the amplified-difference panel's Lab."""


@dataclass
class ComparisonResult:
    """What :func:`compare` returns.

    Attributes
    ----------
    spectral, rgb : RenderResult
        The spectral-mode and RGB-mode renders (same geometry, same settings otherwise).
    delta_e : (H, W) float64
        CIEDE2000 between the spectral and the RGB-mode XYZ per pixel; 0 where ``mask`` is
        False (background).
    mask : (H, W) bool
        Pixels covered by geometry in both renders: the pixels the statistics are over.
    white_xyz : (3,) float64
        The Lab reference white (XYZ, 0–1 scale; see the module docstring).
    white_source : str
        How the white was chosen, in words.
    stats : dict
        What ``stats.json`` holds (JSON-ready: floats, ints, strings, lists, None).
    objects : list[dict]
        Per visible object: ``id`` (index into ``scene.objects``), ``label``, ``pixels``,
        ``mean``, ``median``, ``max`` ΔE2000, and the mean XYZ of both renders.
    paths : dict[str, Path]
        File name → path of every file written (empty without ``out_dir``).
    """

    spectral: RenderResult
    rgb: RenderResult
    delta_e: np.ndarray
    mask: np.ndarray
    white_xyz: np.ndarray
    white_source: str
    stats: dict[str, Any]
    objects: list[dict[str, Any]]
    paths: dict[str, Path] = field(default_factory=dict)

    def summary(self) -> str:
        """The short table ``compare`` prints: ΔE statistics, times, the 5 worst objects."""
        return summary_table(self)


# ----------------------------------------------------------------------------- white point

def _resolve_white(white: Any, scene: Scene, observer: str) -> tuple[np.ndarray, str]:
    """The white to use: the scene's (``white=None``), an XYZ triple, or a spectrum reference
    (scaled to the scene white's luminance)."""
    default, source = scene_white(scene)
    if white is None:
        return default, source
    if isinstance(white, list | tuple | np.ndarray) and np.size(white) == 3:
        xyz = np.asarray(white, dtype=np.float64).reshape(3)
        if not (np.all(np.isfinite(xyz)) and xyz[1] > 0):
            raise SceneError(f"white: expected an XYZ triple with Y > 0, got {white!r}")
        return xyz, "given as XYZ"
    try:
        spectrum = white if isinstance(white, Spectrum) else resolve_spectrum(white, where="white")
    except SpectrumError as exc:
        raise SceneError(str(exc)) from None
    wavelengths = scene.render.wavelengths
    xyz = spectrum_xyz(spectrum.on(wavelengths), observer, wavelengths)
    if not xyz[1] > 0:
        raise SceneError(f"white: spectrum {spectrum.label!r} has zero luminance over {wavelengths}")
    return xyz * (default[1] / xyz[1]), f"given: {spectrum.label} (scaled to Y={default[1]:g})"


# ----------------------------------------------------------------------------- statistics

def _stats(values: np.ndarray) -> dict[str, float | None]:
    return delta_e_statistics(values, empty=None)


def _object_stats(scene: Scene, delta_e: np.ndarray, mask: np.ndarray, object_id: np.ndarray,
                  xyz_s: np.ndarray, xyz_r: np.ndarray) -> list[dict[str, Any]]:
    out = []
    ids = object_id[mask]
    for k in np.unique(ids):
        sel = mask & (object_id == k)
        d = delta_e[sel]
        label = (scene.objects[k].name if 0 <= k < len(scene.objects) else "") or f"object {k}"
        rows, cols = np.nonzero(sel)
        out.append({"id": int(k), "label": label, "pixels": int(d.size),
                    "mean": float(d.mean()), "median": float(np.median(d)), "max": float(d.max()),
                    "xyz_spectral": [float(v) for v in xyz_s[sel].mean(axis=0)],
                    "xyz_rgb": [float(v) for v in xyz_r[sel].mean(axis=0)],
                    "centre_px": [float(rows.mean()), float(cols.mean())]})
    return out


# ----------------------------------------------------------------------------- compare

def compare(scene: Scene | str | os.PathLike, out_dir: str | os.PathLike | None = None, *,
            samples: int | None = None, placement: str | None = None, width: int | None = None,
            height: int | None = None, white: Any = None, rgb_space: str | None = None,
            rgb_prefilter: str | None = None,
            progress: Callable[[str], Any] | None = print) -> ComparisonResult:
    """Render ``scene`` in spectral and in RGB mode and compare them pixel by pixel.

    Parameters
    ----------
    scene
        A :class:`~engine.scene.Scene` or the path of a scene file.
    out_dir
        Folder for the outputs (:data:`FILES`); created if missing (its parent must exist).
        None: compute only, write nothing.
    samples, placement, width, height
        Overrides of the scene's ``[render]`` settings (None = keep), used by both renders;
        ``samples`` / ``placement`` only affect the spectral one.
    rgb_space, rgb_prefilter
        The RGB render's strategy (docs/rgb-strategies.md; None = the scene's, default naive
        sRGB); ``compare --strategies`` (:mod:`engine.tools.strategies`) compares them all.
    white
        Lab reference white: None (the scene's lights, see the module docstring), an XYZ
        triple (0–1 scale), or a spectrum reference scaled to the scene white's luminance.
    progress
        Called with the summary table at the end (``print`` by default; None for silence).

    Raises :class:`SceneError` for bad settings or an unusable output folder (checked before
    rendering).
    """
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    if scene.render.sensor is not None:
        raise SceneError(f"{scene.name}: render.sensor: compare measures ΔE2000 between XYZ "
                         "renders and a camera sensor gives camera RGB; remove the sensor for compare")
    overrides = {"samples": samples, "placement": placement, "width": width, "height": height}
    strategy = {"rgb_space": rgb_space, "rgb_prefilter": rgb_prefilter}
    # the scene's strategy keys apply to its RGB render only
    spectral_overrides = {**overrides, "rgb_space": "sRGB", "rgb_prefilter": "none"}
    settings = {"spectral": effective_settings(scene, mode="spectral", **spectral_overrides),
                "rgb": effective_settings(scene, mode="rgb", **overrides, **strategy)}
    white_xyz, white_source = _resolve_white(white, scene, settings["spectral"].observer)
    folder = check_output_folder(out_dir) if out_dir is not None else None

    # Steady-state timings: load numba's compiled kernels outside the timed renders.
    render(scene, **{**overrides, **strategy, "mode": "rgb", "width": 1, "height": 1})
    spectral = render(scene, mode="spectral", **spectral_overrides)
    rgb = render(scene, mode="rgb", **overrides, **strategy)

    notes = [f"spectral: {n}" for n in spectral.notes] + [f"rgb: {n}" for n in rgb.notes]
    mask = spectral.mask & rgb.mask
    if not np.array_equal(spectral.mask, rgb.mask):
        notes.append("the two renders cover different pixels; statistics use the pixels both cover")
    xyz_s = spectral.xyz.astype(np.float64)
    xyz_r = rgb.xyz.astype(np.float64)
    delta_e = np.zeros(mask.shape, dtype=np.float64)
    if np.any(mask):
        values = delta_e_2000(xyz_s[mask], xyz_r[mask], white_xyz)
        bad = ~np.isfinite(values)
        if np.any(bad):
            notes.append(f"{int(np.count_nonzero(bad))} ΔE values were not finite and were set to 0")
            values = np.where(bad, 0.0, values)
        delta_e[mask] = values
    else:
        notes.append("no pixel is covered by geometry: nothing to compare")
    objects = _object_stats(scene, delta_e, mask, spectral.object_id, xyz_s, xyz_r)

    s = spectral.settings
    white_xy = white_xyz[:2] / white_xyz.sum()
    stats: dict[str, Any] = {
        "scene": scene.name,
        "width": int(s.width), "height": int(s.height),
        "samples": int(spectral.sampling.n), "placement": spectral.sampling.placement,
        "observer": s.observer, "wavelengths": [s.wavelengths.start, s.wavelengths.end],
        "rgb_strategy": {"space": rgb.settings.rgb_space, "prefilter": rgb.settings.rgb_prefilter},
        "delta_e_2000": {**_stats(delta_e[mask]), "pixels": int(np.count_nonzero(mask))},
        "covered_pixels": int(np.count_nonzero(mask)),
        "background_pixels": int(mask.size - np.count_nonzero(mask)),
        "white": {"XYZ": [float(v) for v in white_xyz], "xy": [float(v) for v in white_xy],
                  "source": white_source},
        "delta_e_method": "CIEDE2000 (colour.delta_E 'CIE 2000') on CIE Lab: XYZ / white Y, "
                          "reference white = the white's xy; spectral XYZ vs RGB-mode XYZ "
                          "(linear sRGB to XYZ)",
        "render_seconds": {"spectral": float(spectral.timings["total"]),
                           "rgb": float(rgb.timings["total"])},
        "timings": {"spectral": {k: float(v) for k, v in spectral.timings.items()},
                    "rgb": {k: float(v) for k, v in rgb.timings.items()}},
        "timing_note": "steady state: a 1x1 warm-up render loads the numba kernels first",
        "objects": objects,
        "notes": notes,
    }
    result = ComparisonResult(spectral=spectral, rgb=rgb, delta_e=delta_e, mask=mask,
                              white_xyz=white_xyz, white_source=white_source, stats=stats,
                              objects=objects)
    if folder is not None:
        make_output_folder(folder)
        result.paths = write_outputs(result, folder, scene)
    if progress is not None:
        progress(result.summary())
    return result


# ----------------------------------------------------------------------------- outputs

def _display(result: RenderResult) -> np.ndarray:
    from ..output.save import display_image

    return display_image(result)


def amplified_difference(result: ComparisonResult, gain: float = AMPLIFY_GAIN) -> np.ndarray:
    """The amplified-difference image: ``(H, W, 3)`` float64 display sRGB in [0, 1].

    Per pixel, the difference spectral − RGB mode in CIE Lab (the ΔE map's Lab: XYZ / white
    Y, the white's chromaticity as reference white) is amplified by ``gain`` around a mid
    grey, L* = 50 + gain·ΔL*, a* = gain·Δa*, b* = gain·Δb*, and that colour is shown as an
    sRGB display would (Lab relative to the sRGB D65 white → XYZ → linear sRGB, clipped to
    [0, 1], sRGB-encoded). Equal colours are the grey L* = 50; with the default gain 10 a
    difference of ΔE 1 is a 10-unit step, plainly visible. Background pixels (``mask``
    False) are :data:`BACKGROUND_COLOUR`.
    """
    xyz_s = result.spectral.xyz.astype(np.float64)
    xyz_r = result.rgb.xyz.astype(np.float64)
    diff = xyz_to_lab(xyz_s, result.white_xyz) - xyz_to_lab(xyz_r, result.white_xyz)
    lab = np.stack([AMPLIFY_L_OFFSET + gain * diff[..., 0], gain * diff[..., 1], gain * diff[..., 2]],
                   axis=-1)
    lab = np.nan_to_num(lab, nan=AMPLIFY_L_OFFSET, posinf=1e6, neginf=-1e6)
    xyz = colour.Lab_to_XYZ(lab, SRGB_WHITE_XY)
    image = encode(xyz_to_linear_srgb(xyz), "srgb")       # clips to [0, 1], then the sRGB curve
    image[~result.mask] = [int(BACKGROUND_COLOUR[i:i + 2], 16) / 255.0 for i in (1, 3, 5)]
    return image


def write_outputs(result: ComparisonResult, folder: Path, scene: Scene) -> dict[str, Path]:
    """Write :data:`FILES` into ``folder`` (each atomically); returns name → path."""
    from ..output import save_result

    paths = {name: folder / name for name in FILES}
    clip = {}
    for key, r in (("spectral", result.spectral), ("rgb", result.rgb)):
        clip[key] = save_result(r, paths[f"{key}.png"])
        written = save_result(r, paths[f"{key}.exr"], exr_layout="rgb")
        # a half EXR of a dim scene loses values: say so in stats.json and the summary
        result.stats["notes"].extend(f"{key}.exr: {note}" for note in written["notes"])
    images = {"spectral": _display(result.spectral), "rgb": _display(result.rgb)}
    plot_delta_e(result, paths["delta_e.png"])
    plot_side_by_side(result, images, paths["side_by_side.png"], scene)
    result.stats["display_clipping"] = clip
    result.stats["files"] = {name: str(p) for name, p in paths.items()}
    text = json.dumps(result.stats, indent=2, allow_nan=False, ensure_ascii=False) + "\n"

    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)

    atomic_write(paths["stats.json"], write)
    return paths


def _vmax(result: ComparisonResult) -> float:
    m = result.stats["delta_e_2000"]["max"]
    return max(float(m) if m is not None else 0.0, 1.0)


def _new_figure(width_in: float, height_in: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save_figure(fig, path: Path) -> None:
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=_DPI,
                                               metadata={"Software": "spectrashade compare"}))


def _heatmap(fig, ax, result: ComparisonResult, *, annotate: bool, fontsize: float):
    """Draw the ΔE map on ``ax`` with its colour bar and the background legend."""
    import matplotlib
    from matplotlib.patches import Patch

    vmax = _vmax(result)
    cmap = matplotlib.colormaps["viridis"].with_extremes(bad=BACKGROUND_COLOUR)
    data = np.ma.masked_array(result.delta_e, mask=~result.mask)
    im = ax.imshow(data, cmap=cmap, vmin=0.0, vmax=vmax, interpolation="nearest")
    ax.set_xticks([])
    ax.set_yticks([])
    xy = result.stats["white"]["xy"]
    bar = fig.colorbar(im, ax=ax, shrink=0.9, pad=0.02)
    bar.set_label(f"CIEDE2000 ΔE₀₀ (white xy {xy[0]:.4f}, {xy[1]:.4f})", fontsize=fontsize)
    bar.ax.tick_params(labelsize=fontsize)
    ax.legend(handles=[Patch(facecolor=BACKGROUND_COLOUR, edgecolor="0.3",
                             label="background (no geometry, not compared)")],
              loc="upper center", bbox_to_anchor=(0.5, -0.01), frameon=False, fontsize=fontsize)
    if annotate:
        # a character of `fontsize` points is about 0.6 em wide; in image pixels at this scale
        scale = ax.get_window_extent().width / result.delta_e.shape[1]
        for row, col, text, mean in object_labels(result, char_px=0.6 * fontsize * _DPI / 72 / scale):
            ax.text(col, row, text, ha="center", va="center", fontsize=fontsize,
                    color="white" if mean < 0.6 * vmax else "black")
    return im


def object_labels(result: ComparisonResult, *, min_pixels: int = 150, max_objects: int = 60,
                  char_px: float = 7.0) -> list[tuple[float, float, str, float]]:
    """The per-object labels of the ΔE map: ``(row, column, text, mean ΔE)`` per object of
    at least ``min_pixels`` covered pixels (none when more than ``max_objects`` are seen).

    ``text`` is the object's name (its scene-file ``name``, else ``object[k] (<mesh>)``,
    ``object k`` for an unnamed one) over its mean ΔE2000, the name wrapped onto at most two
    lines as wide as the object (``char_px``: the width of a character in image pixels). The
    label sits on the object's pixel nearest the centre of its pixels, so that it is on the
    object even where the object is not convex (a floor behind spheres)."""
    if not 0 < len(result.objects) <= max_objects:
        return []
    object_id = result.spectral.object_id
    labels = []
    for obj in result.objects:
        if obj["pixels"] < min_pixels:
            continue
        rows, cols = np.nonzero(result.mask & (object_id == obj["id"]))
        r0, c0 = obj["centre_px"]
        k = int(np.argmin((rows - r0) ** 2 + (cols - c0) ** 2))
        width = max(6, int((cols.max() - cols.min() + 1) / char_px))
        name = "\n".join(textwrap.wrap(obj["label"], width, max_lines=2, placeholder="…",
                                        break_long_words=False, break_on_hyphens=False))
        labels.append((float(rows[k]), float(cols[k]), f"{name}\n{obj['mean']:.1f}", obj["mean"]))
    return labels


def _amplified_panel(ax, result: ComparisonResult, *, fontsize: float, gain: float = AMPLIFY_GAIN):
    """Draw :func:`amplified_difference` on ``ax``, its gain in the title."""
    ax.imshow(amplified_difference(result, gain), interpolation="nearest")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(f"spectral − RGB in CIE Lab, ×{gain:g}\n"
                 f"L* = {AMPLIFY_L_OFFSET:g} + {gain:g}·ΔL*, a* = {gain:g}·Δa*, b* = {gain:g}·Δb* "
                 "(grey: equal)", fontsize=fontsize)


def plot_delta_e(result: ComparisonResult, path: Path) -> None:
    """``delta_e.png``: :func:`delta_e_figure`, written atomically."""
    _save_figure(delta_e_figure(result), path)


def delta_e_figure(result: ComparisonResult):
    """The figure of ``delta_e.png`` (a matplotlib ``Figure`` on an Agg canvas): the heatmap
    with a labelled colour bar and each object's name and mean ΔE (:func:`object_labels`),
    and next to it the amplified difference (:func:`amplified_difference`)."""
    h, w = result.delta_e.shape
    scale = max(1.0, 480.0 / w)
    fig = _new_figure(2 * w * scale / _DPI + 2.0, h * scale / _DPI + 1.3)
    ax, amp = fig.subplots(1, 2)
    _heatmap(fig, ax, result, annotate=True, fontsize=9)
    st = result.stats["delta_e_2000"]
    if st["mean"] is None:
        ax.set_title("ΔE2000 spectral vs RGB: no covered pixels", fontsize=10)
    else:
        ax.set_title(f"ΔE2000, spectral (N={result.stats['samples']}) vs RGB mode\nmean "
                     f"{st['mean']:.2f}, p95 {st['p95']:.2f}, max {st['max']:.2f}", fontsize=10)
    _amplified_panel(amp, result, fontsize=10)
    return fig


def plot_side_by_side(result: ComparisonResult, images: dict[str, np.ndarray], path: Path,
                      scene: Scene) -> None:
    """``side_by_side.png``: spectral render, RGB render, the ΔE map and the amplified
    difference, labelled."""
    h, w = result.delta_e.shape
    panel_w = min(max(w, 300), 480)
    panel_h = panel_w * h / w
    fig = _new_figure((4 * panel_w + 110) / _DPI, (panel_h + 130) / _DPI)
    axes = fig.subplots(1, 4)
    sampling = result.spectral.sampling
    titles = (f"spectral, N={sampling.n} ({sampling.placement})", "RGB mode (3 channels)",
              "ΔE2000 spectral vs RGB")
    for ax, key, title in zip(axes[:2], ("spectral", "rgb"), titles[:2]):
        ax.imshow(images[key], interpolation="nearest")
        ax.set_title(title, fontsize=10)
        ax.set_xticks([])
        ax.set_yticks([])
    _heatmap(fig, axes[2], result, annotate=False, fontsize=8)
    axes[2].set_title(titles[2], fontsize=10)
    _amplified_panel(axes[3], result, fontsize=9)
    st = result.stats["delta_e_2000"]
    lights = ", ".join(f"{l.spectrum.label}" for l in scene.lights) or "no lights"
    line = (f"mean {st['mean']:.2f}, median {st['median']:.2f}, p95 {st['p95']:.2f}, "
            f"max {st['max']:.2f}" if st["mean"] is not None else "no covered pixels")
    fig.suptitle(f"{Path(scene.name).name} — light: {lights} — ΔE2000 {line}", fontsize=11)
    _save_figure(fig, path)


# ----------------------------------------------------------------------------- summary

def _fmt(v: float | None, format_spec: str = ".2f") -> str:
    return "—" if v is None or not math.isfinite(v) else format(v, format_spec)


def summary_table(result: ComparisonResult, worst: int = 5) -> str:
    """A short text table: ΔE2000 statistics, white, render times, the worst objects."""
    st = result.stats
    d = st["delta_e_2000"]
    xy = st["white"]["xy"]
    lines = [
        f"{st['scene']}: {st['width']}×{st['height']}, spectral N={st['samples']} "
        f"{st['placement']} vs RGB mode, {st['covered_pixels']} covered pixels"
        + (f", {st['wavelengths'][0]}–{st['wavelengths'][1]} nm"
           if st.get("wavelengths", [400, 700]) != [400, 700] else ""),
        f"  white     XYZ ({', '.join(f'{v:.4f}' for v in st['white']['XYZ'])}), "
        f"xy ({xy[0]:.4f}, {xy[1]:.4f}): {st['white']['source']}",
        f"  {'ΔE2000':<9} {'mean':>7} {'median':>7} {'p95':>7} {'max':>7}",
        f"  {'':<9} {_fmt(d['mean']):>7} {_fmt(d['median']):>7} {_fmt(d['p95']):>7} "
        f"{_fmt(d['max']):>7}",
        f"  render    spectral {st['render_seconds']['spectral']:.3f} s, "
        f"RGB {st['render_seconds']['rgb']:.3f} s",
    ]
    ranked = sorted(result.objects, key=lambda o: o["mean"], reverse=True)[:worst]
    if ranked:
        width = max(len(o["label"]) for o in ranked)
        lines.append("  worst objects (mean ΔE2000):")
        lines += [f"    {o['label']:<{width}}  {o['mean']:6.2f}" for o in ranked]
    for note in st["notes"]:
        lines.append(f"  note: {note}")
    if result.paths:
        folder = next(iter(result.paths.values())).parent
        lines.append(f"  wrote {folder}/: " + ", ".join(result.paths))
    return "\n".join(lines)
