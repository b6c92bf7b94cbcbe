"""The lecture gallery's machinery (``spectrashade lecture``): figures, panels, the HTML page.

A figure is a function ``make(ctx: Context) -> Figure``: it builds its scenes (small, at
``ctx.size`` pixels a panel), renders them, measures the numbers its claim is about on those
renders, writes its image(s) with :meth:`Context.save` and returns a :class:`Figure`. The
gallery (:func:`build_gallery`) runs the figures of a list of :class:`FigureSpec` in order,
times each, and writes ``index.html`` (plain HTML, no scripts, no server) and a contact sheet
of every figure. Text stays out of the images: titles, claims and the measured numbers are in
the HTML captions, so no font is needed.

The figures themselves, in the lecture's order, are :data:`engine.tools.lecture.FIGURES`.
"""

from __future__ import annotations

import dataclasses
import html
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SceneError

PANEL_GAP = 6
"""Pixels between two panels of a figure (and around them)."""
GAP_GREY = 40
"""The grey (code value) of the gaps, darker than most panels so their edges show."""
CONTACT_SHEET = "contact_sheet.png"
INDEX = "index.html"


@dataclass(frozen=True)
class Figure:
    """What a figure function returns.

    slug     : the figure's short name (file names, ``--only``), as in its :class:`FigureSpec`.
    title    : a few words.
    claim    : the equation or claim the figure shows (plain text; HTML-escaped on the page).
    caption  : the numbers measured on this render, stated against the claim.
    images   : the file names written into the gallery folder (by :meth:`Context.save`).
    measured : the measured numbers by name (floats, lists, arrays), for the tests and the
               caption; never constants copied from the claim.
    data     : what a test needs to check the claim independently (the scenes, the renders);
               not shown.
    seconds  : wall time of the figure (filled in by :func:`build_gallery`).
    """

    slug: str
    title: str
    claim: str
    caption: str
    images: tuple[str, ...]
    measured: dict[str, Any] = field(default_factory=dict)
    data: dict[str, Any] = field(default_factory=dict, repr=False)
    seconds: float = 0.0


@dataclass(frozen=True)
class FigureSpec:
    """One entry of the gallery: ``make(ctx)`` renders the figure ``slug``."""

    slug: str
    title: str
    make: Callable[["Context"], Figure]


@dataclass(frozen=True)
class Context:
    """What a figure function gets: the output folder and the panel size in pixels."""

    out: Path
    size: int = 192

    def save(self, name: str, panels: Sequence[np.ndarray], columns: int | None = None) -> str:
        """Compose ``panels`` ((H, W, 3) uint8 display images) side by side (``columns`` per
        row; all in one row by default) and write ``<out>/<name>`` atomically; returns
        ``name``."""
        from ..output.png import write_png

        write_png(self.out / name, compose(panels, columns),
                  metadata={"Software": "spectrashade lecture"})
        return name


def compose(panels: Sequence[np.ndarray], columns: int | None = None, *,
            gap: int = PANEL_GAP, grey: int = GAP_GREY) -> np.ndarray:
    """Panels ((H_i, W_i, 3) or (H_i, W_i) uint8) on a grid of ``columns`` per row (default
    all in one row), each cell as large as the largest panel, panels centred in their cells,
    ``gap`` pixels of ``grey`` between and around them: (H, W, 3) uint8."""
    if not panels:
        raise ValueError("compose: no panels")
    tiles = [np.repeat(p[:, :, None], 3, axis=2) if p.ndim == 2 else p for p in panels]
    columns = len(tiles) if columns is None else max(1, min(columns, len(tiles)))
    rows = -(-len(tiles) // columns)
    ch = max(t.shape[0] for t in tiles)
    cw = max(t.shape[1] for t in tiles)
    out = np.full((rows * ch + (rows + 1) * gap, columns * cw + (columns + 1) * gap, 3), grey,
                  dtype=np.uint8)
    for k, t in enumerate(tiles):
        r, c = divmod(k, columns)
        y = gap + r * (ch + gap) + (ch - t.shape[0]) // 2
        x = gap + c * (cw + gap) + (cw - t.shape[1]) // 2
        out[y:y + t.shape[0], x:x + t.shape[1]] = t
    return out


def select(specs: Sequence[FigureSpec], only: str | Iterable[str] | None) -> list[FigureSpec]:
    """The specs named in ``only`` (comma-separated slugs or a list; None: all), in gallery
    order; SceneError naming ``--only`` for an unknown slug."""
    if only is None:
        return list(specs)
    wanted = [s.strip() for s in (only.split(",") if isinstance(only, str) else only) if s.strip()]
    slugs = [s.slug for s in specs]
    if not wanted:
        raise SceneError(f"--only: no figure named; expected slugs among {', '.join(slugs)}")
    for w in wanted:
        if w not in slugs:
            from spectra.naming import did_you_mean

            raise SceneError(f"--only: unknown figure {w!r}" + did_you_mean(w, slugs)
                             + f"; the figures are {', '.join(slugs)} (spectrashade lecture --list)")
    return [s for s in specs if s.slug in wanted]


def build_gallery(specs: Sequence[FigureSpec], out: str | Path, *, size: int = 192,
                  progress: Callable[[str], None] | None = None) -> list[Figure]:
    """Render ``specs`` into the folder ``out`` (created if missing; its parent must exist),
    then write ``index.html`` and ``contact_sheet.png``. Returns the figures, timed.
    ``progress`` gets one line per figure."""
    from ..output.atomic import check_output_folder, make_output_folder

    folder = check_output_folder(out, where="-o")
    folder = make_output_folder(folder, where="-o")
    ctx = Context(folder, size)
    figures = []
    t_all = time.perf_counter()
    for spec in specs:
        t0 = time.perf_counter()
        fig = spec.make(ctx)
        if fig.slug != spec.slug:
            raise ValueError(f"figure function of {spec.slug!r} returned slug {fig.slug!r}")
        fig = dataclasses.replace(fig, seconds=time.perf_counter() - t0)
        figures.append(fig)
        if progress:
            progress(f"{fig.slug:<18} {fig.seconds:6.2f} s  {', '.join(fig.images)}")
    write_contact_sheet(folder, figures)
    write_index(folder, figures)
    if progress:
        progress(f"{len(figures)} figures in {time.perf_counter() - t_all:.1f} s: "
                 f"{folder / INDEX}")
    return figures


def write_contact_sheet(folder: Path, figures: Sequence[Figure], *, columns: int = 3,
                        box: tuple[int, int] = (300, 150)) -> str:
    """Every figure's first image scaled down (Pillow's box filter, aspect kept) to fit a
    ``box`` (width, height) of pixels, ``columns`` to a row in the gallery's order:
    ``<folder>/contact_sheet.png``; returns its name."""
    from PIL import Image

    from ..output.png import write_png

    thumbs = []
    for fig in figures:
        with Image.open(folder / fig.images[0]) as im:
            im = im.convert("RGB")
            scale = min(1.0, box[0] / im.width, box[1] / im.height)
            size = (max(1, round(im.width * scale)), max(1, round(im.height * scale)))
            thumbs.append(np.asarray(im.resize(size, Image.Resampling.BOX)))
    sheet = compose(thumbs, columns=columns) if thumbs else np.zeros((1, 1, 3), np.uint8)
    write_png(folder / CONTACT_SHEET, sheet, metadata={"Software": "spectrashade lecture"})
    return CONTACT_SHEET


def index_html(figures: Sequence[Figure]) -> str:
    """The gallery page: one section per figure, in order, with its claim and caption."""
    e = html.escape
    parts = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
             "<title>spectrashade: the shading lecture</title>",
             "<style>body{font-family:sans-serif;max-width:70em;margin:auto;padding:1em;"
             "background:#fafafa} figure{margin:2em 0} img{max-width:100%} "
             ".claim{font-family:serif;font-size:1.1em} figcaption{max-width:60em}</style>",
             "</head>", "<body>", "<h1>The shading lecture</h1>",
             "<p>One figure per idea, in the lecture's order. Every number in a caption is "
             "measured on that figure's render.</p>", "<ol>"]
    parts += [f'<li><a href="#{e(f.slug)}">{e(f.title)}</a></li>' for f in figures]
    parts.append("</ol>")
    for k, f in enumerate(figures, 1):
        parts.append(f'<figure id="{e(f.slug)}">')
        parts.append(f"<h2>{k}. {e(f.title)}</h2>")
        parts.append(f'<p class="claim">{e(f.claim)}</p>')
        parts += [f'<img src="{e(name)}" alt="{e(f.title)}">' for name in f.images]
        parts.append(f"<figcaption>{e(f.caption)}</figcaption>")
        parts.append("</figure>")
    parts += ["</body>", "</html>", ""]
    return "\n".join(parts)


def write_index(folder: Path, figures: Sequence[Figure]) -> str:
    """``<folder>/index.html`` (:func:`index_html`), written atomically; returns its name."""
    from ..output.atomic import atomic_write

    text = index_html(figures)
    atomic_write(folder / INDEX, lambda tmp: Path(tmp).write_text(text, encoding="utf-8"))
    return INDEX
