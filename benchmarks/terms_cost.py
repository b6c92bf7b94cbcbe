"""What per-term outputs cost: ``render(scene)`` against ``render(scene, terms=...)``.

    python benchmarks/terms_cost.py [--repeats 5] [--width 1920 --height 1080] [--terms ambient,diffuse,specular]

The scene is ``render_speed.py``'s (an icosphere of 20480 triangles on a plane, two point
lights, D65 ambient, Blinn-Phong, Phong interpolation). For RGB mode, spectral N = 31 and
exact mode, prints the median ms per frame without and with the terms (back-to-back pairs,
after a warm-up of each), their ratio, the full render's ``shade`` stage (one shading pass)
and the ``terms`` stage (the extra passes), in all and per term.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from engine import render, scene_from_dict  # noqa: E402
from render_speed import benchmark_scene  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--width", type=int, default=1920)
    parser.add_argument("--height", type=int, default=1080)
    parser.add_argument("--subdivisions", type=int, default=5)
    parser.add_argument("--terms", default="ambient,diffuse,specular")
    args = parser.parse_args()
    scene = scene_from_dict(benchmark_scene(args.subdivisions, args.width, args.height))
    n_terms = len(args.terms.split(","))
    print(f"{args.width}×{args.height}, {args.subdivisions=}, terms {args.terms!r}, "
          f"median of {args.repeats} back-to-back pairs, ms per frame\n")
    print("| mode | without terms | with terms | ratio | shade stage | terms stage | per term |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for label, kw in (("RGB", {"mode": "rgb"}), ("spectral N = 31", {"mode": "spectral", "samples": 31}),
                      ("exact (1 nm)", {"mode": "exact"})):
        render(scene, **kw)
        render(scene, terms=args.terms, **kw)
        plain, split, stage, shade = [], [], [], []
        for _ in range(args.repeats):
            t = time.perf_counter()
            shade.append(render(scene, **kw).timings["shade"])
            plain.append(time.perf_counter() - t)
            t = time.perf_counter()
            r = render(scene, terms=args.terms, **kw)
            split.append(time.perf_counter() - t)
            stage.append(r.timings["terms"])
        a, b, s, sh = (statistics.median(x) * 1e3 for x in (plain, split, stage, shade))
        print(f"| {label} | {a:.0f} | {b:.0f} | {b / a:.2f} | {sh:.0f} | {s:.0f} | {s / n_terms:.0f} |")


if __name__ == "__main__":
    main()
