"""What each lighting feature costs: the same scene rendered with and without it.

    python benchmarks/features.py [--width 1920 --height 1080] [--repeats 5] [--jit]

The base scene is an icosphere (subdivisions 5, 20480 triangles) on a plane with two point
lights and per-pixel Phong shading. Each row switches one feature off (or on) and reports the
median render time after a warm-up, and the difference from the base. The engine leaves out
what a scene does not need at run time, per material and per light: no specular work for a
material whose ks is 0 everywhere, no distance attenuation for a light whose c2 = c3 = 0 (the
constant factor is folded into its tables), no N-wide buffer unless a spectral output is
asked for, no per-vertex or per-face pass for shading models the scene does not use, and no
rasterization of the back faces of a closed object the camera sees from outside (the row
"hidden back faces drawn too" turns that off; the image is the same).

With ``--jit`` it also compiles every kernel from a cold cache (in a temporary
NUMBA_CACHE_DIR, in a subprocess, so the project's cache is untouched) and reports the number
of compiled specialisations and the cold compile time.
"""

from __future__ import annotations

import argparse
import copy
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from render_speed import benchmark_scene, paired  # noqa: E402

from engine import render, scene_from_dict  # noqa: E402


def variants(base: dict) -> list[tuple[str, dict, dict]]:
    """(label, scene dict, render keywords) for the base scene and one change each."""
    out = [("base: 2 point lights, Blinn specular, attenuation on light 1, Phong shading", base, {})]

    def changed(label, edit, **kw):
        d = copy.deepcopy(base)
        edit(d)
        out.append((label, d, kw))

    changed("no specular (ks = 0 on every material)",
            lambda d: [m.update(ks=0.0) for m in d["material"].values()])
    changed("Phong (V·R)^n instead of Blinn (N·H)^n",
            lambda d: [m.update(specular="phong") for m in d["material"].values()])
    changed("constant attenuation (c2 = c3 = 0) on every light",
            lambda d: [l.update(attenuation=[1.0, 0.0, 0.0]) for l in d["light"]])
    changed("one light instead of two", lambda d: d["light"].pop())
    changed("four lights", lambda d: d["light"].extend(copy.deepcopy(d["light"])))
    changed("directional lights instead of point lights",
            lambda d: [l.clear() or l.update(type="directional", direction=[0.3, -1.0, -0.5],
                                              spectrum="D65", intensity=0.5) for l in d["light"]])
    changed("no ambient", lambda d: d["ambient"].update(intensity=0.0))
    changed("Gouraud shading", lambda d: [o.update(shading="gouraud") for o in d["object"]])
    changed("flat shading", lambda d: [o.update(shading="flat") for o in d["object"]])
    changed("hidden back faces drawn too (the closed sphere not culled)", lambda d: None,
            draw_hidden=True)
    changed("hidden back faces drawn too, sphere of 327680 triangles",
            lambda d: d["object"][0]["params"].update(subdivisions=7), draw_hidden=True)
    changed("sphere of 327680 triangles (culled, for the row above)",
            lambda d: d["object"][0]["params"].update(subdivisions=7))
    changed("spectral buffer kept (N = 31)", lambda d: None, spectrum=True)
    changed("spectral buffer kept (N = 301)", lambda d: None, spectrum=True, samples=301)
    changed("RGB mode", lambda d: None, mode="rgb")
    changed("exact mode (1 nm)", lambda d: None, mode="exact")
    return out


def _render(scene, draw_hidden: bool = False, **kw) -> None:
    module = sys.modules["engine.rendering"]
    keep = module.hidden_back_faces
    if draw_hidden:  # benchmark-only switch: rasterize every face
        module.hidden_back_faces = lambda *args: None
    try:
        render(scene, **kw)
    finally:
        module.hidden_back_faces = keep


def paired_ms(base_scene, scene, repeats: int, **kw) -> tuple[float, float]:
    """(median ms of the variant, median of variant time / base time over back-to-back
    pairs, :func:`render_speed.paired`)."""
    times, ratios = paired(lambda: _render(base_scene), lambda: _render(scene, **kw), repeats)
    return statistics.median(times) * 1e3, statistics.median(ratios)


_JIT_SCRIPT = r"""
import time, json
t0 = time.perf_counter()
from engine import render, scene_from_dict
import sys
sys.path.insert(0, {bench!r})
from render_speed import benchmark_scene
scene = scene_from_dict(benchmark_scene(3, 64, 48))
t1 = time.perf_counter()
for kw in ({{"mode": "rgb"}}, {{"mode": "spectral", "samples": 31}},
           {{"mode": "spectral", "samples": 31, "spectrum": True}}, {{"mode": "exact"}},
           {{"shading": "flat"}}, {{"shading": "gouraud"}}):
    render(scene, **kw)
t2 = time.perf_counter()
from engine.kernels import KERNELS, kernel
kernels = {{k: len(kernel(k).signatures) for k in KERNELS}}
print(json.dumps({{"import_s": t1 - t0, "compile_s": t2 - t1, "kernels": kernels}}))
"""


def cold_jit() -> dict:
    import json

    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(ROOT))
        code = _JIT_SCRIPT.format(bench=str(ROOT / "benchmarks"))
        out = subprocess.run([sys.executable, "-c", code], env=env, check=True,
                             capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--width", type=int, default=1920)
    ap.add_argument("--height", type=int, default=1080)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--jit", action="store_true", help="also measure cold JIT compile time")
    args = ap.parse_args()
    base = benchmark_scene(5, args.width, args.height)
    print(f"{args.width}×{args.height}, icosphere (20480 triangles) on a plane; spectral N = 31 "
          f"to XYZ unless stated; median of {args.repeats} after a warm-up; 'vs base' is the "
          "median over back-to-back pairs (base render, then the variant)\n")
    print("| variant | ms | vs base |")
    print("|---|---:|---:|")
    base_scene = scene_from_dict(base)
    for label, data, kw in variants(base):
        ms, ratio = paired_ms(base_scene, scene_from_dict(data), args.repeats, **kw)
        print(f"| {label} | {ms:.0f} | {ratio:.2f}× |", flush=True)
    if args.jit:
        r = cold_jit()
        total = sum(r["kernels"].values())
        print(f"\ncold JIT (empty numba cache): {r['compile_s']:.1f} s to compile {total} "
              f"specialisations ({', '.join(f'{k} {v}' for k, v in r['kernels'].items())}); "
              f"imports {r['import_s']:.1f} s")


if __name__ == "__main__":
    main()
