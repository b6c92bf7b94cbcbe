"""``spectrashade sweep``: colour error against run time, for N samples and placements.

For every setting (placement × N, plus RGB mode as its own row) the scene is rendered once to
warm up (numba kernels loaded or compiled, spectra sampled), then ``repeats`` times in each
of three ways, interleaved (one render of each way in turn, so that a change of the machine's
load reaches all three alike):

* XYZ only (what a PNG or an RGB/XYZ EXR needs). Its cost does not depend on N: every
  (material, light, term) product is contracted with the XYZ weights once per frame, so a
  pixel shades 3 channels at any N. It is reported, not plotted against the error.
* the per-pixel N-sample path (``render(..., per_pixel_samples=True)``): N + 3 channels a
  pixel, XYZ integrated per pixel, as transmission (and anything else that multiplies
  spectra per pixel) needs. Its cost grows with N.
* with the spectral buffer kept (``spectrum=True``, what a spectral EXR needs): the
  per-pixel path plus writing the (H, W, N) float32 buffer.

Times are the median and the range (min–max) of the repeats. Two settings **tie** when
their ranges, each widened by :data:`NOISE` of its median, overlap (:func:`tied`): with a
handful of repeats the range understates the noise of a shared machine. The Pareto front
(:func:`pareto_front`) is taken on the spectral-buffer time (the per-pixel time without a
spectral buffer), a setting being beaten only by one with no more error that is faster
beyond a tie, or tied and with less error. The error is CIEDE2000 against the exact mode
(the 1 nm integral, see :func:`engine.rendering.render` with ``mode="exact"``) over covered
pixels, on Lab relative to the scene's white (:func:`engine.tables.scene_white_xyz`): mean,
median, p95 and max.

Outputs in the folder: ``sweep.csv``, ``sweep.md`` (the table and the recommendations) and
``sweep.png``: mean ΔE against the N-dependent times (log axes, one line per placement and
path, points labelled by N, the timing ranges as bars, ties and the Pareto front marked) and
mean ΔE against N, with the target lines labelled.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import os
import statistics
import textwrap
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from spectra import delta_e_2000, delta_e_statistics

from ..output.atomic import atomic_write, check_output_folder, make_output_folder
from ..errors import SceneError
from ..rendering import RenderResult, render
from ..scene import Scene
from ..tables import scene_white_xyz

DEFAULT_SAMPLES = (3, 4, 5, 8, 10, 16, 31, 61, 121)
DEFAULT_PLACEMENTS = ("box", "midpoint")
TARGETS = (1.0, 0.5)
NOISE = 0.05
"""Relative widening of each timing range before ties are decided (:func:`tied`)."""
XYZ_NOTE = ("XYZ-only renders cost the same at every N: the spectra are contracted with the "
            "XYZ weights once per frame, so a pixel shades 3 channels at any N")


@dataclass(frozen=True)
class Timing:
    """Wall times of the repeats of one render, ms."""

    times: tuple[float, ...]

    @property
    def median(self) -> float:
        return statistics.median(self.times)

    @property
    def low(self) -> float:
        return min(self.times)

    @property
    def high(self) -> float:
        return max(self.times)


def tied(a: Timing, b: Timing, noise: float = NOISE) -> bool:
    """Whether two timings are equal within noise: their ranges [min, max], each widened by
    ``noise`` × its median on both sides, overlap."""
    return (a.low - noise * a.median <= b.high + noise * b.median
            and b.low - noise * b.median <= a.high + noise * a.median)


def tie_groups(timings: list[Timing], noise: float = NOISE) -> list[int]:
    """A group number per timing: the connected components of :func:`tied` (settings tied
    through a chain share a group), numbered in order of first appearance."""
    group = [-1] * len(timings)
    count = 0
    for i in range(len(timings)):
        if group[i] >= 0:
            continue
        group[i] = count
        stack = [i]
        while stack:
            k = stack.pop()
            for j in range(len(timings)):
                if group[j] < 0 and tied(timings[k], timings[j], noise):
                    group[j] = count
                    stack.append(j)
        count += 1
    return group


@dataclass
class SweepRow:
    """One setting of the sweep; times in ms (None: not measured for this setting), ΔE2000
    statistics over covered pixels."""

    mode: str
    placement: str
    samples: int
    xyz: Timing
    per_pixel: Timing | None
    spectrum: Timing | None
    mean: float
    median: float
    p95: float
    max: float
    pareto: bool = False
    tie: int = -1  # tie group on the front's time (:func:`tie_groups`); -1: none

    @property
    def label(self) -> str:
        return "rgb" if self.mode == "rgb" else f"{self.placement} N={self.samples}"

    @property
    def time_xyz_ms(self) -> float:
        return self.xyz.median

    @property
    def time_spectrum_ms(self) -> float | None:
        return None if self.spectrum is None else self.spectrum.median

    @property
    def front_timing(self) -> Timing | None:
        """The N-dependent time the front is taken on: spectral buffer, else per-pixel path."""
        return self.spectrum if self.spectrum is not None else self.per_pixel


@dataclass
class SweepResult:
    rows: list[SweepRow]
    exact_ms: float
    white_xyz: np.ndarray
    pixels: int
    recommendations: dict[float, SweepRow | None] = field(default_factory=dict)
    files: dict[str, Path] = field(default_factory=dict)


def error_stats(result: RenderResult, exact: RenderResult, white_xyz: np.ndarray) -> dict[str, float]:
    """CIEDE2000 of ``result`` against ``exact`` over covered pixels: mean, median, p95, max."""
    mask = exact.mask
    return delta_e_statistics(delta_e_2000(result.xyz[mask], exact.xyz[mask], white_xyz), empty=0.0)


def _timed(scene: Scene, repeats: int, ways: list[dict]) -> tuple[list[Timing], RenderResult]:
    """Time each of ``ways`` (render keyword arguments) ``repeats`` times, interleaved, after
    one warm-up render of each; returns the timings and the first way's last result."""
    results = [render(scene, **kw) for kw in ways]  # warm-up
    times: list[list[float]] = [[] for _ in ways]
    for _ in range(repeats):
        for k, kw in enumerate(ways):
            t = time.perf_counter()
            result = render(scene, **kw)
            times[k].append((time.perf_counter() - t) * 1e3)
            if k == 0:
                results[0] = result
    return [Timing(tuple(t)) for t in times], results[0]


def pareto_front(rows: list[SweepRow], noise: float = NOISE) -> None:
    """Mark the spectral rows that no other beats on (N-dependent time, mean ΔE), a time
    difference within noise counting as none (:func:`tied`); sets ``pareto`` and ``tie``
    (the tie groups of those times). Rows without an N-dependent time are not on it."""
    timed = [r for r in rows if r.front_timing is not None]
    for r, g in zip(timed, tie_groups([r.front_timing for r in timed], noise)):
        r.tie = g
    for r in rows:
        r.pareto = False
    for r in timed:
        def beats(o: SweepRow) -> bool:
            if tied(o.front_timing, r.front_timing, noise):
                return o.mean < r.mean
            return o.front_timing.median < r.front_timing.median and o.mean <= r.mean
        r.pareto = not any(beats(o) for o in timed if o is not r)


def recommend(rows: list[SweepRow], target: float) -> SweepRow | None:
    """The spectral row with the smallest N whose mean ΔE2000 is at most ``target`` (ties: the
    lower error); None when no row qualifies."""
    ok = [r for r in rows if r.mode == "spectral" and r.mean <= target]
    return min(ok, key=lambda r: (r.samples, r.mean)) if ok else None


def sweep(scene: Scene, out_dir: str | os.PathLike | None = None, *,
          samples: tuple[int, ...] = DEFAULT_SAMPLES, placements: tuple[str, ...] = DEFAULT_PLACEMENTS,
          repeats: int = 3, include_rgb: bool = True, spectral_buffer: bool = True,
          progress: Callable[[str], None] | None = print, **overrides) -> SweepResult:
    """Run the sweep (see the module docstring); write the files when ``out_dir`` is given."""
    if repeats < 1:
        raise SceneError(f"repeats: expected a whole number >= 1, got {repeats}")
    if overrides.get("wavelengths") is not None:  # the white and the exact reference read the scene's
        scene = dataclasses.replace(scene, render=dataclasses.replace(
            scene.render, wavelengths=overrides.pop("wavelengths")))
    size = scene.render.wavelengths.size
    for n in samples:
        if not 1 <= int(n) <= size:
            raise SceneError(f"samples: every N must be from 1 to {size} (the 1 nm grid over "
                             f"{scene.render.wavelengths}), got {n}")
    if scene.render.sensor is not None:
        raise SceneError(f"{scene.name}: render.sensor: sweep measures ΔE2000 between XYZ "
                         "renders and a camera sensor gives camera RGB; remove the sensor for sweep")
    say = progress or (lambda _msg: None)
    white = scene_white_xyz(scene)
    (exact_t,), exact = _timed(scene, repeats, [dict(overrides, mode="exact")])
    exact_ms = exact_t.median
    say(f"exact reference: {exact_ms:.0f} ms, {int(exact.mask.sum())} covered pixels")
    settings = [("spectral", p, int(n)) for p in placements for n in samples]
    if include_rgb:
        settings.append(("rgb", "rgb", 3))
    rows: list[SweepRow] = []
    for k, (mode, placement, n) in enumerate(settings, start=1):
        kw = dict(overrides, mode=mode)
        ways = [kw]
        if mode == "spectral":
            kw.update(samples=n, placement=placement)
            ways.append(dict(kw, per_pixel_samples=True))
            if spectral_buffer:
                ways.append(dict(kw, spectrum=True))
        timings, result = _timed(scene, repeats, ways)
        timings += [None] * (3 - len(timings))
        stats = error_stats(result, exact, white)
        row = SweepRow(mode, placement, n, *timings, **stats)
        rows.append(row)
        say(f"[{k}/{len(settings)}] {row.label}: {row.xyz.median:.0f} ms XYZ only"
            + (f", {row.per_pixel.median:.0f} ms per-pixel N" if row.per_pixel is not None else "")
            + (f", {row.spectrum.median:.0f} ms with the spectral buffer" if row.spectrum is not None else "")
            + f"; ΔE2000 mean {row.mean:.3f}, p95 {row.p95:.3f}, max {row.max:.3f}")
    pareto_front(rows)
    out = SweepResult(rows, exact_ms, white, int(exact.mask.sum()),
                      {t: recommend(rows, t) for t in TARGETS})
    if out_dir is not None:
        out.files = write_sweep(out, Path(out_dir), scene)
    return out


def _ms(t: Timing | None) -> str:
    return "–" if t is None else f"{t.median:.0f} ({t.low:.0f}–{t.high:.0f})"


def markdown_table(result: SweepResult) -> str:
    lines = ["| setting | N | ms XYZ only | ms per-pixel N | ms + spectral buffer | tie | mean ΔE | "
             "median | p95 | max | Pareto |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|:---:|"]
    for r in result.rows:
        lines.append(f"| {'rgb' if r.mode == 'rgb' else r.placement} | {r.samples} | {_ms(r.xyz)} | "
                     f"{_ms(r.per_pixel)} | {_ms(r.spectrum)} | {'' if r.tie < 0 else r.tie} | "
                     f"{r.mean:.3f} | {r.median:.3f} | {r.p95:.3f} | {r.max:.3f} | "
                     f"{'●' if r.pareto else ''} |")
    return "\n".join(lines)


def table_notes(result: SweepResult) -> list[str]:
    """What the table's columns mean, with the XYZ-only spread that shows N does not matter."""
    spectral = [r.xyz for r in result.rows if r.mode == "spectral"]
    lines = [f"Times: ms, median (min–max) of the repeats, the three ways interleaved. {XYZ_NOTE}"]
    if spectral:
        lines[0] += (f" (here {min(t.median for t in spectral):.0f}–{max(t.median for t in spectral):.0f} "
                     "ms over all settings)")
    lines[0] += (". The per-pixel path shades N + 3 channels a pixel (as transmission needs); the "
                 "spectral buffer adds writing N floats a pixel. 'tie': settings with the same "
                 f"number have N-dependent times equal within noise (ranges widened by "
                 f"{NOISE:.0%} overlap); the Pareto front is taken on those times.")
    return lines


def recommendation_lines(result: SweepResult) -> list[str]:
    lines = []
    for target, row in result.recommendations.items():
        if row is None:
            lines.append(f"- mean ΔE2000 ≤ {target:g}: no setting of this sweep reaches it; use --mode exact")
        else:
            cost = (f"{row.time_spectrum_ms:.0f} ms with the spectral buffer, " if row.spectrum is not None
                    else "")
            lines.append(f"- mean ΔE2000 ≤ {target:g}: N = {row.samples}, {row.placement} placement "
                         f"(mean {row.mean:.3f}, p95 {row.p95:.3f}; {cost}{row.time_xyz_ms:.0f} ms XYZ only)")
    return lines


def write_sweep(result: SweepResult, out_dir: Path, scene: Scene) -> dict[str, Path]:
    """Write sweep.csv, sweep.md and sweep.png into ``out_dir`` (created if missing)."""
    make_output_folder(check_output_folder(out_dir, where="-o"), where="-o")
    files = {name: out_dir / name for name in ("sweep.csv", "sweep.md", "sweep.png")}
    buf = io.StringIO()
    w = csv.writer(buf)
    columns = []
    for way in ("xyz", "per_pixel", "spectrum"):
        columns += [f"time_{way}_ms", f"time_{way}_min_ms", f"time_{way}_max_ms"]
    w.writerow(["mode", "placement", "samples", *columns, "tie", "mean_de2000", "median_de2000",
                "p95_de2000", "max_de2000", "pareto"])
    for r in result.rows:
        times = []
        for t in (r.xyz, r.per_pixel, r.spectrum):
            times += ["", "", ""] if t is None else [f"{t.median:.3f}", f"{t.low:.3f}", f"{t.high:.3f}"]
        w.writerow([r.mode, r.placement, r.samples, *times, "" if r.tie < 0 else r.tie,
                    f"{r.mean:.6f}", f"{r.median:.6f}", f"{r.p95:.6f}", f"{r.max:.6f}", int(r.pareto)])
    _write_text(files["sweep.csv"], buf.getvalue())
    s = scene.render
    white = result.white_xyz
    md = [f"# Sweep of {scene.name}", "",
          f"{s.width}×{s.height}, {result.pixels} covered pixels; error: CIEDE2000 against the exact "
          f"mode (1 nm, {result.exact_ms:.0f} ms) on Lab with white XYZ "
          f"({white[0]:.4f}, {white[1]:.4f}, {white[2]:.4f}).",
          "", markdown_table(result), "", *table_notes(result), "",
          "Smallest N for each target:", *recommendation_lines(result), ""]
    _write_text(files["sweep.md"], "\n".join(md))
    _plot(result, files["sweep.png"], scene)
    return files


def _write_text(path: Path, text: str) -> None:
    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)

    atomic_write(path, write)


def _plot(result: SweepResult, path: Path, scene: Scene) -> None:
    fig = sweep_figure(result, Path(scene.name).name)

    def write(tmp: str) -> None:
        fig.savefig(tmp, format="png")

    atomic_write(path, write)


def sweep_figure(result: SweepResult, title: str):
    """The sweep's matplotlib Figure (see the module docstring)."""
    # the object-oriented API: no global backend or pyplot state (as in engine.tools.compare)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    fig = Figure(figsize=(12.0, 5.6), dpi=100)
    FigureCanvasAgg(fig)
    ax_t, ax_n = fig.subplots(1, 2)
    floor = 1e-4  # log axis: a zero error is drawn at the floor
    spectral = [r for r in result.rows if r.mode == "spectral"]
    placements = list(dict.fromkeys(r.placement for r in spectral))
    colours = {p: f"C{i}" for i, p in enumerate(placements)}
    ways = (("spectrum", "o-", "+ spectral buffer"), ("per_pixel", "^--", "per-pixel N, no buffer"))
    for placement in placements:
        rows = sorted((r for r in spectral if r.placement == placement), key=lambda r: r.samples)
        for way, style, name in ways:
            pts = [(getattr(r, way), max(r.mean, floor), r) for r in rows if getattr(r, way) is not None]
            if not pts:
                continue
            x = [t.median for t, _, _ in pts]
            y = [e for _, e, _ in pts]
            ax_t.errorbar(x, y, xerr=[[t.median - t.low for t, _, _ in pts],
                                      [t.high - t.median for t, _, _ in pts]],
                          fmt=style, color=colours[placement], ms=4, lw=1, capsize=2,
                          mfc="white" if way == "per_pixel" else colours[placement],
                          label=f"{placement}, {name}")
            if way == "spectrum" or all(r.spectrum is None for r in rows):
                for t, e, r in pts:
                    ax_t.annotate(str(r.samples), (t.median, e), textcoords="offset points",
                                  xytext=(4, 4), fontsize=7)
        ax_n.plot([r.samples for r in rows], [max(r.mean, floor) for r in rows], "o-",
                  color=colours[placement], ms=4, label=placement)
    # ties: the members of a tie group (two or more) joined by a grey band at their error span
    groups: dict[int, list[SweepRow]] = {}
    for r in spectral:
        if r.tie >= 0:
            groups.setdefault(r.tie, []).append(r)
    tie_label = "tie: times equal within noise"
    for members in groups.values():
        if len(members) < 2:
            continue
        t = [m.front_timing for m in members]
        e = [max(m.mean, floor) for m in members]
        ax_t.fill_between([min(x.low for x in t), max(x.high for x in t)], min(e) / 1.25,
                          max(e) * 1.25, color="grey", alpha=0.15, lw=0, label=tie_label)
        tie_label = None
    front = sorted((r for r in spectral if r.pareto), key=lambda r: r.front_timing.median)
    ax_t.scatter([r.front_timing.median for r in front], [max(r.mean, floor) for r in front], s=130,
                 facecolors="none", edgecolors="black", lw=0.8, label="Pareto front (ties count as equal)")
    for r in result.rows:
        if r.mode == "rgb":
            for ax, x in ((ax_t, r.xyz.median), (ax_n, 3)):
                ax.plot([x], [max(r.mean, floor)], "s", color="black", label="rgb mode (3 channels)")
    if spectral:
        lo = min(r.xyz.low for r in spectral)
        hi = max(r.xyz.high for r in spectral)
        ax_t.axvspan(lo, hi, color="tab:green", alpha=0.12,
                     label=f"XYZ only, every N: {lo:.0f}–{hi:.0f} ms")
    for ax in (ax_t, ax_n):
        for target in TARGETS:
            ax.axhline(target, color="red", lw=0.7, ls=":")
            ax.annotate(f"target: mean ΔE2000 ≤ {target:g}", (0.01, target), xycoords=("axes fraction", "data"),
                        textcoords="offset points", xytext=(0, 2), fontsize=7, color="red")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
        ax.set_ylabel("mean CIEDE2000 vs exact (covered pixels)")
    chosen: dict[int, list[float]] = {}
    for target, row in result.recommendations.items():
        if row is not None:
            chosen.setdefault(id(row), []).append(target)
    for row in spectral:
        if id(row) in chosen:
            y = max(row.mean, floor)
            ax_n.scatter([row.samples], [y], s=130, facecolors="none", edgecolors="red", lw=0.8)
            targets = " and ".join(f"≤ {t:g}" for t in chosen[id(row)])
            ax_n.annotate(f"smallest N for {targets}", (row.samples, y), textcoords="offset points",
                          xytext=(-8, -12), ha="right", fontsize=7, color="red")
    ax_t.set_xlabel("render time that grows with N (ms; median, bars: min–max of the repeats)")
    ax_n.set_xlabel("N (samples)")
    ax_t.set_title("error against the N-dependent render time", fontsize=9)
    ax_n.set_title("error against N", fontsize=9)
    for ax in (ax_t, ax_n):
        ax.xaxis.set_major_formatter(ScalarFormatter())
        ax.xaxis.set_minor_formatter(NullFormatter())
    ax_t.legend(fontsize=7, loc="best", framealpha=0.8)
    ax_n.legend(fontsize=7, loc="upper right")
    fig.suptitle(f"{title}: error against run time", fontsize=10)
    fig.text(0.5, 0.01, "\n".join(textwrap.wrap(
        XYZ_NOTE + " (the green band: its times are not plotted against the error). N costs time "
        "where a pixel carries N samples: the spectral buffer, and the per-pixel path of "
        "transmission.", 150)), ha="center", fontsize=8)
    fig.tight_layout(rect=(0, 0.06, 1, 0.96))
    return fig
