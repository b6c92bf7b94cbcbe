"""Render speed at 1920×1080 on three scenes (``--scenes``): ``benchmark`` (an icosphere on a
plane, two point lights, Phong interpolation), ``coverage`` (a ground plane filling the lower
half and a large icosphere, 68 % of the pixels covered) and ``many`` (256 small icospheres on a
plane, four point lights); 20480 and 327680 triangles (``--subdivisions 5,7``) in each.

    python benchmarks/render_speed.py [--repeats 5] [--width 1920 --height 1080] [--subdivisions 5,7]
                                      [--scenes benchmark,coverage,many] [--no-peer] [--no-cli]

Prints a Markdown table of milliseconds per frame (median of the repeats, after one warm-up
render that also loads or compiles the numba kernels) for RGB mode, spectral N = 31 to XYZ
only, spectral N = 31 with the per-pixel spectral buffer kept and exact mode, with the time
of each stage; then, in the same run, the peer (``peer_llvmpipe.py``: the same scene on Mesa's
llvmpipe, when moderngl and EGL are installed; skipped otherwise) and the ratios ours / peer;
then the wall-clock time of ``spectrashade render`` on the README demo with a warm JIT cache
(a fresh process, so it includes Python start-up and imports). ``--no-peer`` skips the peer,
``--no-cli`` the command-line timing.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from engine import render, scene_from_dict  # noqa: E402


def benchmark_scene(subdivisions: int, width: int, height: int) -> dict:
    """The speed benchmark's scene. Its lights cast no shadows (``shadows = false``): the peer
    (llvmpipe) draws the unshadowed local model, and the figures stay comparable with those
    measured before shadows existed; benchmarks/shadows.py measures what shadows cost."""
    return {
        "render": {"width": width, "height": height, "background": 0.02},
        "camera": {"eye": [0.0, 1.2, 4.5], "target": [0.0, 0.2, 0.0], "fov": 40.0},
        "ambient": {"spectrum": "D65", "intensity": 0.03},
        "light": [
            {"type": "point", "position": [-3.0, 4.0, 3.0], "spectrum": "A", "intensity": 0.8,
             "attenuation": [1.0, 0.0, 0.01], "shadows": False},
            {"type": "point", "position": [3.0, 2.0, 2.0], "spectrum": "FL11", "intensity": 0.4,
             "shadows": False},
        ],
        "material": {
            "ball": {"kd": "colorchecker:orange", "ks": 0.5, "shininess": 40.0, "specular": "blinn"},
            "floor": {"kd": "colorchecker:neutral 6.5 (.44 D)"},
        },
        "object": [
            {"mesh": "sphere", "params": {"subdivisions": subdivisions}, "material": "ball",
             "shading": "phong"},
            {"mesh": "plane", "params": {"size": 10.0}, "translate": [0.0, -1.0, 0.0],
             "material": "floor", "shading": "phong"},
        ],
    }


def coverage_scene(subdivisions: int, width: int, height: int) -> dict:
    """A high-coverage scene: a ground plane filling the lower half of the frame and a large
    icosphere (20 · 4^subdivisions triangles) in front of it, about 70 % of the pixels
    covered; two point lights, Blinn-Phong, Phong interpolation, no shadows."""
    raw = benchmark_scene(subdivisions, width, height)
    raw["camera"] = {"eye": [0.0, 0.9, 3.2], "target": [0.0, 0.3, 0.0], "fov": 45.0}
    raw["object"][1]["params"] = {"size": 60.0}
    return raw


MANY_GRID = 16
""":func:`many_objects_scene` has MANY_GRID² spheres."""


def many_objects_scene(subdivisions: int, width: int, height: int) -> dict:
    """Many small objects: 16 × 16 = 256 icospheres of radius 0.2 on a ground plane, four
    point lights of different spectra, Blinn-Phong, Phong interpolation, no shadows.
    ``subdivisions`` counts as for the other scenes (5: 20480 triangles, 7: 327680): each
    sphere has subdivisions − 4 (80 or 1280 triangles), so the scene has the same triangle count."""
    sub = subdivisions - 4
    if sub < 0:
        raise SystemExit(f"--subdivisions: the many-objects scene needs at least 4, got {subdivisions}")
    raw = benchmark_scene(subdivisions, width, height)
    raw["camera"] = {"eye": [0.0, 4.0, 6.5], "target": [0.0, -0.6, 0.0], "fov": 45.0}
    raw["light"] += [
        {"type": "point", "position": [0.0, 3.0, -4.0], "spectrum": "D65", "intensity": 0.5,
         "attenuation": [1.0, 0.0, 0.02], "shadows": False},
        {"type": "point", "position": [-4.0, 1.5, 0.0], "spectrum": "FL2", "intensity": 0.3,
         "shadows": False},
    ]
    raw["material"]["ball2"] = {"kd": "colorchecker:purplish blue", "ks": 0.3, "shininess": 20.0,
                                "specular": "blinn"}
    spacing = 0.55
    offset = (MANY_GRID - 1) * spacing / 2
    spheres = [{"mesh": "sphere", "params": {"subdivisions": sub, "radius": 0.2},
                "translate": [i * spacing - offset, -0.8, j * spacing - offset],
                "material": "ball" if (i + j) % 2 else "ball2", "shading": "phong"}
               for i in range(MANY_GRID) for j in range(MANY_GRID)]
    raw["object"] = spheres + [raw["object"][1]]
    return raw


SCENES = {"benchmark": benchmark_scene, "coverage": coverage_scene, "many": many_objects_scene}
"""The scenes by ``--scenes`` name: the icosphere on a plane, a high-coverage frame, many
small objects."""


def time_render(scene, repeats: int, **kwargs) -> tuple[float, dict]:
    render(scene, **kwargs)  # warm-up: kernels loaded from the numba cache or compiled
    totals, stages = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        result = render(scene, **kwargs)
        totals.append(time.perf_counter() - t)
        stages.append(result.timings)
    median = statistics.median(totals)
    keys = ("raster", "shade", "colour")
    return median, {k: statistics.median(s[k] for s in stages) for k in keys}


def paired(first, second, repeats: int) -> tuple[list[float], list[float]]:
    """Call ``first()`` then ``second()`` back to back ``repeats`` times, after one warm-up call
    of each; return (seconds of each ``second()``, time(second) / time(first) per pair). On a
    shared machine the load drifts within minutes, and a pair sees one load."""
    first()
    second()
    times, ratios = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        first()
        t1 = time.perf_counter()
        second()
        t2 = time.perf_counter()
        times.append(t2 - t1)
        ratios.append((t2 - t1) / (t1 - t0))
    return times, ratios


def cli_wall(repeats: int) -> tuple[float, float]:
    scene = ROOT / "data" / "scenes" / "spheres.toml"
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "demo.png"
        cmd = [sys.executable, "-m", "engine.cli", "render", str(scene), "-o", str(out), "-q"]
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        subprocess.run(cmd, check=True, env=env)  # make sure the cache is warm
        walls = []
        for _ in range(repeats):
            t = time.perf_counter()
            subprocess.run(cmd, check=True, env=env)
            walls.append(time.perf_counter() - t)
    return statistics.median(walls), min(walls)


def peer_comparison(ours: dict, name: str, subdivisions: tuple[int, ...], args) -> None:
    """Run the llvmpipe peer on scene ``name`` in this process and print ours / peer."""
    import peer_llvmpipe

    ok, reason = peer_llvmpipe.available()
    if not ok:
        print(f"\npeer (llvmpipe) skipped: {reason}")
        return
    report = peer_llvmpipe.measure(subdivisions, args.width, args.height, args.repeats, name)
    print(f"\n{name}: peer {report.renderer}, {report.threads} threads; ms per frame with read-back "
          "(our output is an in-memory array too)\n")
    print("| scene | triangles | case | ours ms | llvmpipe ms | ours / peer | ours / peer, back-to-back pairs: median (range) |")
    print("|---|---:|---|---:|---:|---:|---:|")
    scenes = {sub: scene_from_dict(SCENES[name](sub, args.width, args.height)) for sub in subdivisions}
    settings = {"rgb": {"mode": "rgb"}, "spectral": {"mode": "spectral", "samples": 31}}
    pairs = peer_llvmpipe.paired_ratios(
        lambda case, sub: (lambda: render(scenes[sub], **settings[case])),
        subdivisions, args.width, args.height, 2 * args.repeats, name)
    for sub in subdivisions:
        tris = report.triangles[sub]
        for label, case in (("rgb", "rgb"), ("spectral N=31, XYZ", "spectral")):
            peer = report.with_readback[(case, sub)]
            r = pairs[(case, sub)]
            print(f"| {name} | {tris} | {label} | {ours[(name, label, sub)]:.0f} | {peer:.0f} | "
                  f"{ours[(name, label, sub)] / peer:.2f} | {statistics.median(r):.2f} "
                  f"({min(r):.2f}–{max(r):.2f}) |", flush=True)


def cpu_description() -> str:
    """The processor's model (/proc/cpuinfo, where there is one) and what numba compiles for:
    LLVM's name of the host CPU and its widest vector extension. The project's VM has
    changed between Intel with AVX-512 and AMD with AVX2, and every figure with it."""
    import llvmlite.binding as llvm

    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            model = next((line.split(":", 1)[1].strip() for line in fh
                          if line.startswith("model name")), model)
    except OSError:
        pass
    features = llvm.get_host_cpu_features()
    widest = next((name for key, name in (("avx512f", "AVX-512"), ("avx2", "AVX2"), ("avx", "AVX"))
                   if features.get(key)), "SSE")
    return f"{model} (LLVM target {llvm.get_host_cpu_name()}, {widest})"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--width", type=int, default=1920)
    ap.add_argument("--height", type=int, default=1080)
    ap.add_argument("--subdivisions", default="5,7")
    ap.add_argument("--scenes", default=",".join(SCENES), help="comma-separated: " + ", ".join(SCENES))
    ap.add_argument("--no-peer", action="store_true", help="do not run the llvmpipe peer")
    ap.add_argument("--no-cli", action="store_true", help="do not time the command line")
    args = ap.parse_args()
    names = args.scenes.split(",")
    for name in names:
        if name not in SCENES:
            ap.error(f"--scenes: unknown scene {name!r}; expected some of {', '.join(SCENES)}")
    print(f"machine: {cpu_description()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, numba threads "
          f"{__import__('numba').config.NUMBA_NUM_THREADS}")
    print(f"\n{args.width}×{args.height}, Phong shading; ms per frame, median of {args.repeats} "
          "after a warm-up; coverage: share of the pixels covered\n")
    print("| scene | triangles | coverage | mode | total ms | raster ms | shade ms | colour ms |")
    print("|---|---:|---:|---|---:|---:|---:|---:|")
    subdivisions = tuple(int(s) for s in args.subdivisions.split(","))
    ours: dict[tuple[str, str, int], float] = {}
    for name in names:
        for sub in subdivisions:
            scene = scene_from_dict(SCENES[name](sub, args.width, args.height))
            tris = sum(o.mesh.faces.shape[0] for o in scene.objects)
            cases = [("rgb", {"mode": "rgb"}), ("spectral N=31, XYZ", {"mode": "spectral", "samples": 31}),
                     ("spectral N=31 + spectral buffer", {"mode": "spectral", "samples": 31, "spectrum": True}),
                     ("exact (1 nm)", {"mode": "exact"})]
            coverage = float(render(scene, mode="rgb").mask.mean())
            for label, kw in cases:
                total, st = time_render(scene, args.repeats, **kw)
                ours[(name, label, sub)] = total * 1e3
                print(f"| {name} | {tris} | {coverage:.0%} | {label} | {total * 1e3:.0f} | "
                      f"{st['raster'] * 1e3:.0f} | {st['shade'] * 1e3:.0f} | {st['colour'] * 1e3:.0f} |",
                      flush=True)
    if not args.no_peer:
        for name in names:
            peer_comparison(ours, name, subdivisions, args)
    if not args.no_cli:
        median, best = cli_wall(args.repeats)
        print(f"\n`spectrashade render data/scenes/spheres.toml -o demo.png` (640×480, N=31), warm JIT "
              f"cache: median {median:.2f} s, best {best:.2f} s wall clock")


if __name__ == "__main__":
    main()
