"""``spectrashade sweep``: colour error against run time, for N samples and placements.

For every setting (placement × N, plus RGB mode as its own row) the scene is rendered once to
warm up (numba kernels loaded or compiled, spectra sampled), then ``repeats`` times; the
median wall time is reported twice: XYZ only (what a PNG or an RGB/XYZ EXR needs) and with
the per-pixel spectral buffer kept (what a spectral EXR needs; N-wide, so the cost grows
with N). The error is CIEDE2000 against the exact mode (the 1 nm integral, see
:func:`engine.rendering.render` with ``mode="exact"``) over covered pixels, on Lab relative to
the scene's white (:func:`engine.tables.scene_white_xyz`): mean, median, p95 and max.

Outputs in the folder: ``sweep.csv``, ``sweep.md`` (the table and the recommendations) and
``sweep.png`` (mean ΔE against XYZ time, log axes, one line per placement, points labelled
by N, the Pareto front marked).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import os
import statistics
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


@dataclass
class SweepRow:
    """One setting of the sweep; times in ms, ΔE2000 statistics over covered pixels."""

    mode: str
    placement: str
    samples: int
    time_xyz_ms: float
    time_spectrum_ms: float | None
    mean: float
    median: float
    p95: float
    max: float
    pareto: bool = False

    @property
    def label(self) -> str:
        return "rgb" if self.mode == "rgb" else f"{self.placement} N={self.samples}"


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


def _timed(scene: Scene, repeats: int, **kwargs) -> tuple[float, RenderResult]:
    result = render(scene, **kwargs)  # warm-up
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        result = render(scene, **kwargs)
        times.append(time.perf_counter() - t)
    return statistics.median(times) * 1e3, result


def pareto_front(rows: list[SweepRow]) -> None:
    """Mark the rows no other row beats in both XYZ time and mean ΔE."""
    for r in rows:
        r.pareto = not any((o.time_xyz_ms <= r.time_xyz_ms and o.mean <= r.mean)
                           and (o.time_xyz_ms < r.time_xyz_ms or o.mean < r.mean) for o in rows)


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
    exact_ms, exact = _timed(scene, repeats, mode="exact", **overrides)
    say(f"exact reference: {exact_ms:.0f} ms, {int(exact.mask.sum())} covered pixels")
    settings = [("spectral", p, int(n)) for p in placements for n in samples]
    if include_rgb:
        settings.append(("rgb", "rgb", 3))
    rows: list[SweepRow] = []
    for k, (mode, placement, n) in enumerate(settings, start=1):
        kw = dict(overrides, mode=mode)
        if mode == "spectral":
            kw.update(samples=n, placement=placement)
        t_xyz, result = _timed(scene, repeats, **kw)
        t_spec = _timed(scene, repeats, spectrum=True, **kw)[0] if spectral_buffer and mode == "spectral" else None
        stats = error_stats(result, exact, white)
        row = SweepRow(mode, placement, n, t_xyz, t_spec, **stats)
        rows.append(row)
        say(f"[{k}/{len(settings)}] {row.label}: {t_xyz:.0f} ms"
            + (f" ({t_spec:.0f} ms with the spectral buffer)" if t_spec is not None else "")
            + f", ΔE2000 mean {row.mean:.3f}, p95 {row.p95:.3f}, max {row.max:.3f}")
    pareto_front(rows)
    out = SweepResult(rows, exact_ms, white, int(exact.mask.sum()),
                      {t: recommend(rows, t) for t in TARGETS})
    if out_dir is not None:
        out.files = write_sweep(out, Path(out_dir), scene)
    return out


def markdown_table(result: SweepResult) -> str:
    lines = ["| setting | N | ms (XYZ) | ms (+spectral buffer) | mean ΔE | median | p95 | max | Pareto |",
             "|---|---:|---:|---:|---:|---:|---:|---:|:---:|"]
    for r in result.rows:
        spec = f"{r.time_spectrum_ms:.0f}" if r.time_spectrum_ms is not None else "–"
        lines.append(f"| {'rgb' if r.mode == 'rgb' else r.placement} | {r.samples} | {r.time_xyz_ms:.0f} | "
                     f"{spec} | {r.mean:.3f} | {r.median:.3f} | {r.p95:.3f} | {r.max:.3f} | "
                     f"{'●' if r.pareto else ''} |")
    return "\n".join(lines)


def recommendation_lines(result: SweepResult) -> list[str]:
    lines = []
    for target, row in result.recommendations.items():
        if row is None:
            lines.append(f"- mean ΔE2000 ≤ {target:g}: no setting of this sweep reaches it; use --mode exact")
        else:
            lines.append(f"- mean ΔE2000 ≤ {target:g}: N = {row.samples}, {row.placement} placement "
                         f"(mean {row.mean:.3f}, p95 {row.p95:.3f}, {row.time_xyz_ms:.0f} ms)")
    return lines


def write_sweep(result: SweepResult, out_dir: Path, scene: Scene) -> dict[str, Path]:
    """Write sweep.csv, sweep.md and sweep.png into ``out_dir`` (created if missing)."""
    make_output_folder(check_output_folder(out_dir, where="-o"), where="-o")
    files = {name: out_dir / name for name in ("sweep.csv", "sweep.md", "sweep.png")}
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["mode", "placement", "samples", "time_xyz_ms", "time_spectrum_ms", "mean_de2000",
                "median_de2000", "p95_de2000", "max_de2000", "pareto"])
    for r in result.rows:
        w.writerow([r.mode, r.placement, r.samples, f"{r.time_xyz_ms:.3f}",
                    "" if r.time_spectrum_ms is None else f"{r.time_spectrum_ms:.3f}",
                    f"{r.mean:.6f}", f"{r.median:.6f}", f"{r.p95:.6f}", f"{r.max:.6f}", int(r.pareto)])
    _write_text(files["sweep.csv"], buf.getvalue())
    s = scene.render
    white = result.white_xyz
    md = [f"# Sweep of {scene.name}", "",
          f"{s.width}×{s.height}, {result.pixels} covered pixels; error: CIEDE2000 against the exact "
          f"mode (1 nm, {result.exact_ms:.0f} ms) on Lab with white XYZ "
          f"({white[0]:.4f}, {white[1]:.4f}, {white[2]:.4f}); times: median wall clock after a warm-up.",
          "", markdown_table(result), "", "Smallest N for each target:", *recommendation_lines(result), ""]
    _write_text(files["sweep.md"], "\n".join(md))
    _plot(result, files["sweep.png"], scene)
    return files


def _write_text(path: Path, text: str) -> None:
    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)

    atomic_write(path, write)


def _plot(result: SweepResult, path: Path, scene: Scene) -> None:
    # the object-oriented API: no global backend or pyplot state (as in engine.tools.compare)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(7.5, 5.0), dpi=110)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    floor = 1e-4  # log axis: a zero error is drawn at the floor
    for placement in dict.fromkeys(r.placement for r in result.rows if r.mode == "spectral"):
        rows = sorted((r for r in result.rows if r.placement == placement and r.mode == "spectral"),
                      key=lambda r: r.samples)
        ax.plot([r.time_xyz_ms for r in rows], [max(r.mean, floor) for r in rows], "o-", label=placement)
        for r in rows:
            ax.annotate(str(r.samples), (r.time_xyz_ms, max(r.mean, floor)), textcoords="offset points",
                        xytext=(4, 4), fontsize=8)
    for r in result.rows:
        if r.mode == "rgb":
            ax.plot([r.time_xyz_ms], [max(r.mean, floor)], "s", color="black", label="rgb mode")
    front = sorted((r for r in result.rows if r.pareto), key=lambda r: r.time_xyz_ms)
    ax.plot([r.time_xyz_ms for r in front], [max(r.mean, floor) for r in front], "--", color="grey",
            lw=1, label="Pareto front")
    ax.scatter([r.time_xyz_ms for r in front], [max(r.mean, floor) for r in front], s=120,
               facecolors="none", edgecolors="grey")
    for target in TARGETS:
        ax.axhline(target, color="red", lw=0.6, ls=":")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("render time, XYZ only (ms, median)")
    ax.set_ylabel("mean CIEDE2000 vs exact (covered pixels)")
    ax.set_title(f"{Path(scene.name).name}: error against run time", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()

    def write(tmp: str) -> None:
        fig.savefig(tmp, format="png")

    atomic_write(path, write)

