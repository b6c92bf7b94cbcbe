"""``spectrashade compare --strategies``: every RGB strategy against exact spectral rendering.

An RGB strategy (docs/rgb-strategies.md) is RGB mode with a choice of rendering primaries
(``rgb_space``) and of prefiltering (``rgb_prefilter``). :func:`compare_strategies` renders
each scene once in exact mode (the 1 nm integral, the truth) and once per strategy, with the
same geometry and size, and measures CIEDE2000 between the exact XYZ and the strategy's XYZ
over the pixels both cover. The Lab white is the scene's white as ``compare`` uses it
(:func:`engine.tables.scene_white`). Statistics: :func:`spectra.delta_e_statistics`.

Outputs written into ``out_dir`` (each atomically, :mod:`engine.output.atomic`):
``strategies.csv`` (one row per scene and strategy: mean, median, p95, max ΔE2000),
``strategies.md`` (the mean / p95 / max table, one row per scene) and ``strategies.png``
(a scenes × strategies grid coloured by mean ΔE2000, each cell labelled mean / p95 / max).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from spectra import delta_e_2000, delta_e_statistics, resolve_spectrum

from ..errors import SceneError
from ..output.atomic import atomic_write, check_output_folder, make_output_folder
from ..rendering import render
from ..scene import Scene, load_scene
from ..tables import scene_white

FILES = ("strategies.csv", "strategies.md", "strategies.png")
"""The files :func:`compare_strategies` writes."""

DEFAULT_SPACES = ("sRGB", "XYZ", "ITU-R BT.2020", "ACEScg", "Sharp RGB")
"""Rendering primaries compared by default, each naive and prefiltered."""


@dataclass(frozen=True)
class Strategy:
    """One RGB strategy: rendering primaries and prefiltering ("none", "dominant", a light)."""

    space: str
    prefilter: str = "none"

    @property
    def label(self) -> str:
        kind = "naive" if self.prefilter == "none" else (
            "prefiltered" if self.prefilter == "dominant" else f"prefiltered ({self.prefilter})")
        return f"{kind} {self.space}"


def default_strategies(spaces: tuple[str, ...] = DEFAULT_SPACES) -> tuple[Strategy, ...]:
    """Naive in every space, then prefiltered (dominant light) in the same spaces."""
    return (tuple(Strategy(s) for s in spaces) + tuple(Strategy(s, "dominant") for s in spaces))


@dataclass
class StrategiesResult:
    """What :func:`compare_strategies` returns: ``rows`` (one dict per scene and strategy:
    ``scene``, ``strategy``, ``space``, ``prefilter``, ``pixels``, ``mean``, ``median``,
    ``p95``, ``max``), the scene names and strategies in order, and the files written."""

    rows: list[dict[str, Any]]
    scenes: list[str]
    strategies: tuple[Strategy, ...]
    paths: dict[str, Path] = field(default_factory=dict)

    def table(self, statistic: str = "mean") -> np.ndarray:
        """(scenes, strategies) array of one statistic."""
        out = np.full((len(self.scenes), len(self.strategies)), np.nan)
        index = {s.label: j for j, s in enumerate(self.strategies)}
        for row in self.rows:
            out[self.scenes.index(row["scene"]), index[row["strategy"]]] = (
                np.nan if row[statistic] is None else row[statistic])
        return out


def with_light(scene: Scene, spectrum: str) -> Scene:
    """``scene`` with every light's spectrum replaced by ``spectrum`` (a spectrum reference):
    how the FL2 and LED variants of the ColorChecker scene are made without new files."""
    s = resolve_spectrum(spectrum)
    return dataclasses.replace(scene, lights=[dataclasses.replace(l, spectrum=s) for l in scene.lights])


def _labelled(item: Any) -> tuple[str, Scene]:
    """(label, scene) of a Scene, a path or a (label, Scene-or-path) pair."""
    if isinstance(item, tuple):
        label, scene = item
        return str(label), scene if isinstance(scene, Scene) else load_scene(scene)
    scene = item if isinstance(item, Scene) else load_scene(item)
    return Path(scene.name).stem, scene


def compare_strategies(scenes: list[Any], out_dir: str | os.PathLike | None = None, *,
                       strategies: tuple[Strategy, ...] | None = None, width: int | None = None,
                       height: int | None = None,
                       progress: Callable[[str], Any] | None = print) -> StrategiesResult:
    """ΔE2000 of every strategy against exact mode, per scene (see the module docstring).

    ``scenes``: Scenes, scene paths or (label, Scene or path) pairs (the table's row names).
    ``width`` / ``height`` override the scenes' sizes (None = keep). Raises SceneError for a
    bad scene or setting, or an unusable output folder (checked before rendering).
    """
    strategies = default_strategies() if strategies is None else tuple(strategies)
    folder = check_output_folder(out_dir) if out_dir is not None else None
    loaded = [_labelled(s) for s in scenes]
    if not loaded:
        raise SceneError("compare --strategies: no scene given")
    size = {"width": width, "height": height}
    rows: list[dict[str, Any]] = []
    names = []
    for label, scene in loaded:
        if scene.render.sensor is not None:
            raise SceneError(f"{scene.name}: render.sensor: compare measures ΔE2000 between XYZ "
                             "renders; remove the sensor for compare")
        if label in names:
            label = f"{label} #{len(names) + 1}"
        names.append(label)
        white, _ = scene_white(scene)
        exact = render(scene, mode="exact", rgb_space="sRGB", rgb_prefilter="none", **size)
        xyz_e = exact.xyz.astype(np.float64)
        for strategy in strategies:
            result = render(scene, mode="rgb", rgb_space=strategy.space,
                            rgb_prefilter=strategy.prefilter, **size)
            mask = exact.mask & result.mask
            values = delta_e_2000(xyz_e[mask], result.xyz.astype(np.float64)[mask], white) \
                if np.any(mask) else np.zeros(0)
            values = np.where(np.isfinite(values), values, 0.0)
            rows.append({"scene": label, "strategy": strategy.label, "space": strategy.space,
                         "prefilter": strategy.prefilter, "pixels": int(np.count_nonzero(mask)),
                         **delta_e_statistics(values, empty=None)})
    out = StrategiesResult(rows, names, strategies)
    if folder is not None:
        make_output_folder(folder)
        out.paths = write_outputs(out, folder)
    if progress is not None:
        progress(markdown_table(out))
    return out


def _fmt(v: float | None) -> str:
    return "—" if v is None or not np.isfinite(v) else f"{v:.2f}"


def markdown_table(result: StrategiesResult) -> str:
    """Rows: scenes; columns: strategies; cells: mean / p95 / max ΔE2000 against exact."""
    head = "| scene | " + " | ".join(s.label for s in result.strategies) + " |"
    rule = "|---|" + "---:|" * len(result.strategies)
    stats = {k: result.table(k) for k in ("mean", "p95", "max")}
    lines = ["ΔE2000 against exact spectral (1 nm), mean / p95 / max over covered pixels", "",
             head, rule]
    for i, scene in enumerate(result.scenes):
        cells = [f"{_fmt(stats['mean'][i, j])} / {_fmt(stats['p95'][i, j])} / {_fmt(stats['max'][i, j])}"
                 for j in range(len(result.strategies))]
        lines.append(f"| {scene} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_outputs(result: StrategiesResult, folder: Path) -> dict[str, Path]:
    """Write :data:`FILES` into ``folder`` (each atomically); returns name → path."""
    paths = {name: folder / name for name in FILES}
    buf = io.StringIO()
    keys = ("scene", "strategy", "space", "prefilter", "pixels", "mean", "median", "p95", "max")
    writer = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    writer.writeheader()
    for row in result.rows:
        writer.writerow({k: ("" if row[k] is None else row[k]) for k in keys})
    texts = {"strategies.csv": buf.getvalue(), "strategies.md": markdown_table(result) + "\n"}
    for name, text in texts.items():
        def write(tmp: str, text: str = text) -> None:
            with open(tmp, "w", encoding="utf-8", newline="") as fh:
                fh.write(text)
        atomic_write(paths[name], write)
    plot_strategies(result, paths["strategies.png"])
    return paths


def plot_strategies(result: StrategiesResult, path: Path) -> None:
    """The scenes × strategies grid, coloured by mean ΔE2000 (log scale), labelled."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import LogNorm
    from matplotlib.figure import Figure

    mean, p95, mx = (result.table(k) for k in ("mean", "p95", "max"))
    n_s, n_t = mean.shape
    fig = Figure(figsize=(1.25 * n_t + 2.8, 0.62 * n_s + 2.3), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    finite = mean[np.isfinite(mean)]
    lo = max(float(finite.min()) if finite.size else 1e-3, 1e-3)
    hi = max(float(finite.max()) if finite.size else 1.0, lo * 10)
    image = ax.imshow(np.clip(mean, lo, hi), cmap="magma_r", norm=LogNorm(lo, hi), aspect="auto")
    for i in range(n_s):
        for j in range(n_t):
            light = np.isfinite(mean[i, j]) and mean[i, j] < np.sqrt(lo * hi)
            ax.text(j, i, f"{_fmt(mean[i, j])}\n{_fmt(p95[i, j])} / {_fmt(mx[i, j])}",
                    ha="center", va="center", fontsize=7, color="black" if light else "white")
    ax.set_xticks(range(n_t), [s.label.replace(" ", "\n", 1) for s in result.strategies], fontsize=7)
    ax.set_yticks(range(n_s), result.scenes, fontsize=8)
    ax.set_title("RGB strategies vs exact spectral: ΔE2000 mean (colour), p95 / max below", fontsize=10)
    fig.colorbar(image, ax=ax, label="mean ΔE2000 (log scale)", shrink=0.9)
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110,
                                               metadata={"Software": "spectrashade compare --strategies"}))


def shipped_scenes(folder: str | os.PathLike) -> list[tuple[str, Scene]]:
    """The shipped scenes of the strategies table: the ColorChecker under D65, A, FL2, FL11 and
    an LED (CIE LED-B3; FL2 and the LED made with :func:`with_light`), the two-light spheres
    scene and the two metamer scenes."""
    folder = Path(folder)
    cc = load_scene(folder / "colorchecker.toml")
    return [("ColorChecker D65", cc),
            ("ColorChecker A", load_scene(folder / "colorchecker_a.toml")),
            ("ColorChecker FL2", with_light(cc, "FL2")),
            ("ColorChecker FL11", load_scene(folder / "colorchecker_fl11.toml")),
            ("ColorChecker LED-B3", with_light(cc, "LED-B3")),
            ("spheres (2 lights)", load_scene(folder / "spheres.toml")),
            ("metamers D65", load_scene(folder / "metamers_d65.toml")),
            ("metamers A", load_scene(folder / "metamers_a.toml"))]
