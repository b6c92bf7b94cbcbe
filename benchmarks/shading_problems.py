"""The lecture's generic problems of interpolated shading, measured (engine/tools/shading_problems.py),
and what scanline Gouraud costs.

    python benchmarks/shading_problems.py [--figures DIR] [--repeats 5]

Prints Markdown tables of every problem's numbers (docs/shading.md, "Interpolation problems"
quotes them): the silhouette's distance from the true circle per subdivision level, the
largest |ΔY| between affine and perspective-correct interpolation, the orientation table
(largest |ΔY| against the unturned quad's rule, 0–90°), the T-junction's shading jump and
crack pixels before and after the fix, and the corrugated sheet's normal angles and Y
spread. Then ms per frame of a Gouraud-shaded 64 × 64-quad plane at 1920×1080 with
``gouraud = "barycentric"`` and ``"scanline"`` (median of back-to-back pairs after a
warm-up). ``--figures DIR`` also writes the figures of docs/shading.md (PNG, one per problem).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from engine.tools import shading_problems as sp  # noqa: E402


def _table(rows: list[dict]) -> str:
    keys = list(rows[0])
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    for r in rows:
        lines.append("| " + " | ".join(f"{r[k]:.3g}" if isinstance(r[k], float) else str(r[k])
                                       for k in keys) + " |")
    return "\n".join(lines)


def _numbers(problem) -> str:
    numbers = dict(problem.numbers)
    rows = numbers.pop("rows", None)
    out = [f"### {problem.name}", "", problem.caption, ""]
    if rows:
        out += [_table(rows), ""]
    if numbers:
        out += [_table([{"measure": k, "value": v} for k, v in numbers.items()]), ""]
    return "\n".join(out)


def figure(problem, path: Path, columns: int = 4) -> None:
    """The problem's images in a grid with their names, as a small PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(problem.images)
    n = len(names)
    cols = min(columns, n)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(1.9 * cols, 2.15 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, name in zip(axes.ravel(), names):
        ax.imshow(problem.images[name], interpolation="nearest")
        ax.set_title(name, fontsize=7)
    fig.tight_layout(pad=0.3, h_pad=0.8)
    fig.savefig(path, dpi=80)
    plt.close(fig)


def scanline_cost(repeats: int) -> str:
    from engine.rendering import render

    rows = []
    scenes = {}
    for rule in ("barycentric", "scanline"):
        scene = sp.white_scene(1920, 1080, sp.PERSPECTIVE_CAMERA, sp.SUN, gouraud=rule)
        scenes[rule] = sp.with_mesh(scene, sp.checker_plane(64), "gouraud")
        render(scenes[rule])  # warm-up: kernels loaded
    times = {rule: [] for rule in scenes}
    for _ in range(repeats):
        for rule, scene in scenes.items():
            t = time.perf_counter()
            result = render(scene)
            times[rule].append((time.perf_counter() - t, result.timings["shade"]))
    for rule, ts in times.items():
        rows.append({"gouraud": rule, "ms per frame": 1e3 * statistics.median(t for t, _ in ts),
                     "shade ms": 1e3 * statistics.median(s for _, s in ts)})
    return "### scanline cost (1920×1080, 8192 triangles in 4096 quads, spectral N = 16)\n\n" + _table(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--figures", type=Path, help="write one PNG per problem into this folder")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    for make in sp.PROBLEMS:
        problem = make()
        print(_numbers(problem))
        if args.figures:
            args.figures.mkdir(parents=True, exist_ok=True)
            figure(problem, args.figures / f"problem_{problem.name}.png",
                   columns=3 if problem.name in ("silhouette", "corrugated", "perspective") else 4)
    print(scanline_cost(args.repeats))


if __name__ == "__main__":
    main()
