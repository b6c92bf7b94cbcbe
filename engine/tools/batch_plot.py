"""The figures of ``spectrashade batch``: the study's ΔE as a heatmap, and a ranking.

``heatmap.png``: rows are the values of one axis (the lights by default), columns the values
of another or the scenes' objects (the patches of a chart); a cell is the mean ΔE2000 of RGB
mode against the spectral side over the cell's pixels (``de2000_mean``, or an object's
``object{k}_de2000_mean``), averaged over the cases that share the cell (the other axes).
Next to it, the rows ranked by the mean of their cells: how far RGB rendering is from
spectral under each light. ``ranking.csv`` holds that ranking.

matplotlib is used through its object-oriented API on an Agg canvas (as in ``compare``).
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

import numpy as np

from ..output.atomic import atomic_write
from .study import Study


def default_axes(study: Study) -> tuple[str, str]:
    """The heatmap's (rows, columns) axes: the study's ``[plot]`` choice, else the lights
    (or materials) as rows and the objects (or materials, or the next axis that varies) as
    columns."""
    varied = [a for a in study.varied() if a != "size" or len(study.sizes) > 1]
    rows = study.plot_rows
    if rows is None:
        rows = ("light" if study.lights else "material" if study.materials
                else next(iter(varied), "scene"))
    cols = study.plot_columns
    if cols is None:
        if study.max_objects > 1:
            cols = "object"
        elif study.materials and rows != "material":
            cols = "material"
        else:
            cols = next((a for a in varied if a != rows), "object")
    return rows, cols


def _axis_of(row: dict[str, Any], axis: str) -> str:
    if axis == "size":
        return f"{row['width']}x{row['height']}"
    return str(row[axis])


def heatmap_data(study: Study, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Cells of the heatmap: ``row_labels``, ``col_labels``, ``cells`` (R, C) float with NaN
    where no case gives a value (only in this in-memory matrix), and the two axes."""
    row_axis, col_axis = default_axes(study)
    several = study.max_objects > 1
    object_labels: dict[tuple[int, int], str] = {}
    if col_axis == "object":
        names = [(si, k, o.name) for si, s in enumerate(study.scenes) for k, o in enumerate(s.objects)]
        clash = len({n for _, _, n in names}) < len(names)
        for si, k, name in names:
            object_labels[(si, k)] = f"{Path(study.scene_refs[si]).stem}: {name}" if clash else name
    scene_index = {ref: i for i, ref in enumerate(study.scene_refs)}
    sums: dict[tuple[str, str], list[float]] = {}
    row_labels: list[str] = []
    col_labels: list[str] = list(dict.fromkeys(object_labels.values()))
    for r in rows:
        rl = _axis_of(r, row_axis)
        if rl not in row_labels:
            row_labels.append(rl)
        if col_axis == "object":
            si = scene_index[r["scene"]]
            for k in range(len(study.scenes[si].objects)):
                v = r.get(f"object{k}_de2000_mean") if several else r.get("de2000_mean")
                if v is not None:
                    sums.setdefault((rl, object_labels[(si, k)]), []).append(v)
        else:
            cl = _axis_of(r, col_axis)
            if cl not in col_labels:
                col_labels.append(cl)
            if r.get("de2000_mean") is not None:
                sums.setdefault((rl, cl), []).append(r["de2000_mean"])
    cells = np.full((len(row_labels), len(col_labels)), np.nan)
    for (rl, cl), vs in sums.items():
        cells[row_labels.index(rl), col_labels.index(cl)] = float(np.mean(vs))
    averaged = [a for a in study.varied() if a not in (row_axis, col_axis)
                and not (a == "scene" and col_axis == "object")
                and not (a == "size" and len(study.sizes) == 1)]
    return {"row_axis": row_axis, "col_axis": col_axis, "row_labels": row_labels,
            "col_labels": col_labels, "cells": cells, "averaged": averaged}


def ranking(data: dict[str, Any]) -> list[dict[str, Any]]:
    """The heatmap's rows ranked by the mean of their cells, largest first: ``rank``,
    ``axis``, ``value``, ``mean``, ``max``, ``worst`` (the column of the max), ``cells``."""
    out = []
    for i, label in enumerate(data["row_labels"]):
        row = data["cells"][i]
        ok = np.isfinite(row)
        if not ok.any():
            continue
        j = int(np.nanargmax(row))
        out.append({"axis": data["row_axis"], "value": label, "mean": float(row[ok].mean()),
                    "max": float(row[j]), "worst": data["col_labels"][j], "cells": int(ok.sum())})
    out.sort(key=lambda r: r["mean"], reverse=True)
    for k, r in enumerate(out, start=1):
        r["rank"] = k
    return out


def write_ranking(rank: list[dict[str, Any]], col_axis: str, path: Path) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    axis = rank[0]["axis"] if rank else "value"
    w.writerow(["rank", axis, "mean_de2000", "max_de2000", f"worst_{col_axis}", "cells"])
    for r in rank:
        w.writerow([r["rank"], r["value"], repr(r["mean"]), repr(r["max"]), r["worst"], r["cells"]])
    text = buf.getvalue()

    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)

    atomic_write(path, write)


def plot_heatmap(study: Study, data: dict[str, Any], rank: list[dict[str, Any]], path: Path) -> None:
    """``heatmap.png``: the cells, rows in ranking order (largest mean ΔE at the top), and the
    ranking as bars on the right."""
    import matplotlib
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    order = [data["row_labels"].index(r["value"]) for r in rank]
    order += [i for i in range(len(data["row_labels"])) if i not in order]
    cells = data["cells"][order]
    labels = [data["row_labels"][i] for i in order]
    n_rows, n_cols = cells.shape
    fs = 7 if n_rows > 40 else 9
    fig = Figure(figsize=(max(6.0, 0.24 * n_cols + 5.5), max(3.0, 0.125 * n_rows + 2.2)), dpi=80,
                 layout="constrained")
    FigureCanvasAgg(fig)
    ax, bar_ax = fig.subplots(1, 2, sharey=True, width_ratios=[max(n_cols, 4), 6])
    cmap = matplotlib.colormaps["magma_r"].with_extremes(bad="#c8c8c8")
    finite = cells[np.isfinite(cells)]
    vmax = max(float(finite.max()) if finite.size else 1.0, 1.0)
    im = ax.imshow(np.ma.masked_invalid(cells), cmap=cmap, vmin=0.0, vmax=vmax, aspect="auto",
                   interpolation="nearest")
    ax.set_yticks(range(n_rows), labels, fontsize=fs)
    ax.set_xticks(range(n_cols), data["col_labels"], rotation=90, fontsize=fs)
    ax.set_xlabel(data["col_axis"], fontsize=fs + 1)
    ax.set_ylabel(data["row_axis"], fontsize=fs + 1)
    bar = fig.colorbar(im, ax=ax, location="top", shrink=0.6, pad=0.01)
    bar.set_label("mean ΔE2000, RGB mode against spectral", fontsize=fs + 1)
    bar.ax.tick_params(labelsize=fs)
    means = [r["mean"] for r in rank] + [0.0] * (n_rows - len(rank))
    bar_ax.barh(range(n_rows), means, color="#6a3d9a", height=0.8)
    bar_ax.set_xlabel(f"mean over {data['col_axis']}s", fontsize=fs + 1)
    bar_ax.tick_params(labelsize=fs)
    bar_ax.grid(True, axis="x", alpha=0.3)
    bar_ax.set_title("ranking", fontsize=fs + 1)
    title = f"{study.name}: ΔE2000 of RGB rendering against spectral"
    if data["averaged"]:
        title += f"\n(each cell: the mean over {', '.join(data['averaged'])})"
    fig.suptitle(title, fontsize=fs + 3)
    atomic_write(path, lambda tmp: fig.savefig(tmp, format="png",
                                               metadata={"Software": "spectrashade batch"}))


def write_plots(study: Study, rows: list[dict[str, Any]], out_dir: Path
                ) -> tuple[dict[str, Path], list[dict[str, Any]]]:
    """Write ``heatmap.png`` and ``ranking.csv``; return the files and the ranking."""
    data = heatmap_data(study, rows)
    rank = ranking(data)
    files = {"heatmap.png": out_dir / "heatmap.png", "ranking.csv": out_dir / "ranking.csv"}
    plot_heatmap(study, data, rank, files["heatmap.png"])
    write_ranking(rank, data["col_axis"], files["ranking.csv"])
    return files, rank
