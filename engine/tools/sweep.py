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

Times are the median and the interquartile range (25th–75th percentile) of the repeats,
each way rendering into its own previous result's arrays (``render(..., out=...)``), so that
a repeat times the render and not the kernel's first touch of fresh pages. Two settings
**tie** when their medians' notches, each widened by :data:`NOISE` of its median, overlap
(:func:`tied`): the notch of a box plot, median ± 1.58 · IQR / √n (McGill, Tukey and Larsen
1978; matplotlib's ``boxplot(notch=True)``), outside of which two medians differ at roughly
95 % confidence. The notch rests on the quartiles, so one slow repeat (a page fault storm,
another process) does not tie a setting with every other as a min–max range does. Tie groups
are taken fastest first, each group's members all tied with its fastest (:func:`tie_groups`).
The N-dependent times are drift-corrected (:func:`correct_drift`): each round's time scaled
by the sweep's median XYZ-only time over that round's XYZ-only time, since the XYZ-only
render does the same work at every setting and its changes are the machine's.
The Pareto front (:func:`pareto_front`) is taken on the spectral-buffer time (the per-pixel
time without a spectral buffer), a setting being beaten only by one of another tie group
that is faster with no more error, or by one of its own group with less error. The error is CIEDE2000 against the exact mode
(the 1 nm integral, see :func:`engine.rendering.render` with ``mode="exact"``) over covered
pixels, on Lab relative to the scene's white (:func:`engine.tables.scene_white_xyz`): mean,
median, p95 and max.

Outputs in the folder: ``sweep.csv``, ``sweep.md`` (the table and the recommendations) and
``sweep.png``: mean ΔE against the N-dependent times (log axes, one line per placement and
path, points labelled by N, the interquartile ranges as bars, ties and the Pareto front marked) and
mean ΔE against N, with the target lines labelled.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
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
"""Relative widening of each median's notch before ties are decided (:func:`tied`)."""
NOTCH = 1.58
"""Half-width of a median's notch in units of IQR / √n (McGill, Tukey and Larsen 1978)."""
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

    @property
    def quartiles(self) -> tuple[float, float]:
        """(q1, q3), the 25th and 75th percentiles of the repeats, interpolated linearly
        between order statistics (``statistics.quantiles(method="inclusive")``, numpy's
        default ``percentile``); both the value itself for a single repeat."""
        if len(self.times) < 2:
            return self.times[0], self.times[0]
        q1, _, q3 = statistics.quantiles(self.times, n=4, method="inclusive")
        return q1, q3

    @property
    def notch(self) -> tuple[float, float]:
        """The median's notch, median ± :data:`NOTCH` · IQR / √n, ms."""
        q1, q3 = self.quartiles
        half = NOTCH * (q3 - q1) / math.sqrt(len(self.times))
        return self.median - half, self.median + half


def tied(a: Timing, b: Timing, noise: float = NOISE) -> bool:
    """Whether two timings are equal within noise: their medians' notches
    (:attr:`Timing.notch`), each widened by ``noise`` × its median on both sides, overlap."""
    a_lo, a_hi = a.notch
    b_lo, b_hi = b.notch
    return (a_lo - noise * a.median <= b_hi + noise * b.median
            and b_lo - noise * b.median <= a_hi + noise * a.median)


def tie_groups(timings: list[Timing], noise: float = NOISE) -> list[int]:
    """A group number per timing. Taken fastest first (by median): a group is the fastest
    timing not yet in one and every other not yet in one that ties with it (:func:`tied`), so
    every member ties with its group's fastest and a chain of ties, each a little slower than
    the last, does not join the fastest setting to the slowest. Numbered in order of first
    appearance in ``timings``."""
    group = [-1] * len(timings)
    order = sorted(range(len(timings)), key=lambda i: timings[i].median)
    count = 0
    for i in order:
        if group[i] >= 0:
            continue
        group[i] = count
        count += 1
        for j in order:
            if group[j] < 0 and tied(timings[i], timings[j], noise):
                group[j] = group[i]
    first: dict[int, int] = {}
    for g in group:
        first.setdefault(g, len(first))
    return [first[g] for g in group]


@dataclass
class SweepRow:
    """One setting of the sweep; times in ms (None: not measured for this setting), ΔE2000
    statistics over covered pixels. ``per_pixel`` and ``spectrum`` are drift-corrected by
    :func:`correct_drift` once the sweep is done; ``per_pixel_measured`` and
    ``spectrum_measured`` keep the times as measured (None before the correction)."""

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
    per_pixel_measured: Timing | None = None
    spectrum_measured: Timing | None = None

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


def correct_drift(rows: list[SweepRow]) -> float | None:
    """Take the machine's drift out of the spectral rows' N-dependent times; returns the
    reference, ms (None without spectral rows).

    An XYZ-only render does the same work at every N and placement, so the changes of its
    time from one setting to the next are the machine's (its clock, other processes), which
    moves over seconds while the ways of one setting are timed in interleaved rounds. Each
    round's per-pixel and spectral-buffer times are scaled by reference / that round's
    XYZ-only time, the reference being the median of every spectral row's XYZ-only repeats:
    a setting is then timed as if the machine ran at its median speed throughout. The
    measured times move to ``per_pixel_measured`` and ``spectrum_measured``; a row already
    corrected is left as it is."""
    spectral = [r for r in rows if r.mode == "spectral"]
    if not spectral:
        return None
    reference = statistics.median(t for r in spectral for t in r.xyz.times)
    for r in spectral:
        if r.per_pixel_measured is not None or r.spectrum_measured is not None:
            continue
        scale = [reference / x for x in r.xyz.times]
        r.per_pixel_measured, r.spectrum_measured = r.per_pixel, r.spectrum
        if r.per_pixel is not None:
            r.per_pixel = Timing(tuple(t * k for t, k in zip(r.per_pixel.times, scale)))
        if r.spectrum is not None:
            r.spectrum = Timing(tuple(t * k for t, k in zip(r.spectrum.times, scale)))
    return reference


@dataclass
class SweepResult:
    rows: list[SweepRow]
    exact_ms: float
    white_xyz: np.ndarray
    pixels: int
    recommendations: dict[float, SweepRow | None] = field(default_factory=dict)
    files: dict[str, Path] = field(default_factory=dict)
    reference_ms: float | None = None  # the XYZ-only median the drift is corrected to


def error_stats(result: RenderResult, exact: RenderResult, white_xyz: np.ndarray) -> dict[str, float]:
    """CIEDE2000 of ``result`` against ``exact`` over covered pixels: mean, median, p95, max."""
    mask = exact.mask
    return delta_e_statistics(delta_e_2000(result.xyz[mask], exact.xyz[mask], white_xyz), empty=0.0)


def _timed(scene: Scene, repeats: int, ways: list[dict]) -> tuple[list[Timing], RenderResult]:
    """Time each of ``ways`` (render keyword arguments) ``repeats`` times, interleaved, after
    one warm-up render of each, each way rendering into its previous result's arrays
    (``out``); returns the timings and the first way's last result."""
    results = [render(scene, **kw) for kw in ways]  # warm-up
    times: list[list[float]] = [[] for _ in ways]
    for _ in range(repeats):
        for k, kw in enumerate(ways):
            t = time.perf_counter()
            results[k] = render(scene, out=results[k], **kw)
            times[k].append((time.perf_counter() - t) * 1e3)
    return [Timing(tuple(t)) for t in times], results[0]


def pareto_front(rows: list[SweepRow], noise: float = NOISE) -> None:
    """Mark the spectral rows that no other beats on (N-dependent time, mean ΔE), settings of
    one tie group (:func:`tie_groups`) counting as equally fast; sets ``pareto`` and ``tie``.
    A row is beaten by one of its group with less error, or by one of another group that is
    faster (by median) with no more error. Rows without an N-dependent time are not on it."""
    timed = [r for r in rows if r.front_timing is not None]
    for r, g in zip(timed, tie_groups([r.front_timing for r in timed], noise)):
        r.tie = g
    for r in rows:
        r.pareto = False
    for r in timed:
        def beats(o: SweepRow) -> bool:
            if o.tie == r.tie:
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
          repeats: int = 5, include_rgb: bool = True, spectral_buffer: bool = True,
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
    reference = correct_drift(rows)
    pareto_front(rows)
    out = SweepResult(rows, exact_ms, white, int(exact.mask.sum()),
                      {t: recommend(rows, t) for t in TARGETS}, reference_ms=reference)
    if out_dir is not None:
        out.files = write_sweep(out, Path(out_dir), scene)
    return out


def _ms(t: Timing | None) -> str:
    if t is None:
        return "–"
    q1, q3 = t.quartiles
    return f"{t.median:.0f} ({q1:.0f}–{q3:.0f})"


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
    lines = [f"Times: ms, median (25th–75th percentile) of the repeats, the three ways "
             f"interleaved; sweep.csv has every repeat's min and max too. {XYZ_NOTE}"]
    if spectral:
        lines[0] += (f" (here {min(t.median for t in spectral):.0f}–{max(t.median for t in spectral):.0f} "
                     "ms over all settings: the machine's drift)")
    lines[0] += (". The per-pixel path shades N + 3 channels a pixel (as transmission needs); the "
                 "spectral buffer adds writing N floats a pixel.")
    if result.reference_ms is not None:
        lines[0] += (" Both are drift-corrected: each round's time scaled by the XYZ-only median "
                     f"of the whole sweep ({result.reference_ms:.1f} ms) over the XYZ-only time "
                     "of the same round (sweep.csv has the measured medians too).")
    lines[0] += (" 'tie': settings with the same "
                 "number have N-dependent times equal within noise (their medians' notches, median ± "
                 f"{NOTCH:g} · IQR / √n, widened by {NOISE:.0%}, overlap with the group's "
                 "fastest); the Pareto front is taken on those times.")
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
        columns += [f"time_{way}_ms", f"time_{way}_q1_ms", f"time_{way}_q3_ms",
                    f"time_{way}_min_ms", f"time_{way}_max_ms"]
    columns += ["time_per_pixel_measured_ms", "time_spectrum_measured_ms"]
    w.writerow(["mode", "placement", "samples", *columns, "tie", "mean_de2000", "median_de2000",
                "p95_de2000", "max_de2000", "pareto"])
    for r in result.rows:
        times = []
        for t in (r.xyz, r.per_pixel, r.spectrum):
            times += ([""] * 5 if t is None else
                      [f"{v:.3f}" for v in (t.median, *t.quartiles, t.low, t.high)])
        times += ["" if t is None else f"{t.median:.3f}" for t in (r.per_pixel_measured,
                                                                   r.spectrum_measured)]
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
    from matplotlib.ticker import LogLocator, NullFormatter, ScalarFormatter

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
            ax_t.errorbar(x, y, xerr=[[t.median - t.quartiles[0] for t, _, _ in pts],
                                      [t.quartiles[1] - t.median for t, _, _ in pts]],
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
        ax_t.fill_between([min(x.notch[0] for x in t), max(x.notch[1] for x in t)], min(e) / 1.25,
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
        lo = min(r.xyz.quartiles[0] for r in spectral)
        hi = max(r.xyz.quartiles[1] for r in spectral)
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
                          xytext=(9, 3), ha="left", fontsize=7, color="red")
    corrected = "" if result.reference_ms is None else ", drift-corrected"
    ax_t.set_xlabel(f"render time that grows with N, ms (median{corrected}; bars: quartiles)")
    ax_n.set_xlabel("N (samples)")
    ax_t.set_title("error against the N-dependent render time", fontsize=9)
    ax_n.set_title("error against N", fontsize=9)
    # times often span less than a decade: label 1, 2, 3, 5 and 7 of each decade
    ax_t.xaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 3.0, 5.0, 7.0)))
    for ax in (ax_t, ax_n):
        ax.xaxis.set_major_formatter(ScalarFormatter())
        ax.xaxis.set_minor_formatter(NullFormatter())
    ax_t.legend(fontsize=7, loc="best", framealpha=0.8)
    ax_n.legend(fontsize=7, loc="upper right")
    fig.suptitle(f"{title}: error against run time", fontsize=10)
    fig.text(0.5, 0.01, "\n".join(textwrap.wrap(
        XYZ_NOTE + " (the green band: its times are not plotted against the error). N costs time "
        "where a pixel carries N samples: the spectral buffer, and the per-pixel path of "
        "transmission." + ("" if result.reference_ms is None else
                           f" Its times are drift-corrected: each round scaled by the sweep's "
                           f"XYZ-only median ({result.reference_ms:.1f} ms) over that round's "
                           "XYZ-only time."), 150)), ha="center", fontsize=8)
    fig.tight_layout(rect=(0, 0.06, 1, 0.96))
    return fig
