"""What textures cost: ``render_speed.py``'s scene with its floor textured, against untextured.

    python benchmarks/textures.py [--repeats 5] [--width 1920 --height 1080] [--size 1024]
    python benchmarks/textures.py --figure docs/textures.png
    NUMBA_NUM_THREADS=1 python benchmarks/textures.py --pass [--repeats 7]

The floor (a plane of size 10 under an icosphere of 20480 triangles, two point lights, D65
ambient, Phong interpolation; ``render_speed.benchmark_scene``) gets, in turn: its untextured
ColorChecker reflectance; an RGB texture (a ``--size``² PNG of coloured noise, repeated 4 × 4,
bilinear, then trilinear); a spectral EXR texture (``--size``/4 squared, 31 wavelengths,
trilinear). For RGB mode, spectral N = 31 and exact mode, each textured floor is timed in
``--repeats`` back-to-back pairs with the untextured one (after a warm-up render of each):
the median ms per frame (``total``) and of the ``shade`` stage, the median (range) of the
pairs' ratios of the textured frame to the untextured one, then the same for the process's
CPU time (run with ``NUMBA_NUM_THREADS=1`` to count no idle worker threads). The floor
covers about 45 % of the pixels.

``--pass`` times the texture pass alone (``texture_row`` over every row of the RGB frame,
bilinear and trilinear, from a small driver with fixed light factors; the thread's CPU ms,
minimum and median of ``--repeats``) and prints a digest of its sums, which any rewrite of
the pass must leave unchanged.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from engine import render, scene_from_dict  # noqa: E402
from engine.output.exr import write_spectral_exr  # noqa: E402
from render_speed import benchmark_scene  # noqa: E402


def make_textures(folder: Path, size: int) -> None:
    rng = np.random.default_rng(1)
    Image.fromarray(rng.integers(0, 256, (size, size, 3), dtype=np.uint8)).save(folder / "noise.png")
    small = max(size // 4, 1)
    wavelengths = np.linspace(400.0, 700.0, 31)
    # smooth random reflectances: a few Gaussian bumps per texel
    centres = rng.uniform(400, 700, (small, small, 1, 1))
    spectra = 0.1 + 0.8 * np.exp(-0.5 * ((wavelengths[None, None, :, None] - centres) / 60.0) ** 2)
    write_spectral_exr(folder / "spectral.exr", spectra[..., 0].astype(np.float32), wavelengths,
                       np.zeros((small, small, 3), np.float32))


def textured_scene(folder: Path, kd, width: int, height: int):
    data = benchmark_scene(5, width, height)
    data["material"]["floor"]["kd"] = kd
    return scene_from_dict(data, base_dir=folder, source="benchmarks/textures.py")


def one_frame(scene, **kw) -> tuple[float, float, float]:
    """One frame's wall clock, shade stage and process CPU time, in ms."""
    t, c = time.perf_counter(), time.process_time()
    result = render(scene, **kw)
    total, cpu = time.perf_counter() - t, time.process_time() - c
    return total * 1e3, result.timings["shade"] * 1e3, cpu * 1e3


def paired_frames(plain, textured, repeats: int, **kw):
    """``repeats`` back-to-back pairs, an untextured frame then a textured one (after a warm-up
    render of each: kernels from the numba cache, texture tables): the textured frame's and
    the untextured frame's medians (wall, shade, CPU; ms) and the per-pair ratios (wall, CPU).
    A pair's two frames meet the same minute of a shared machine, whose speed drifts by
    1.5 × within an hour; separate medians of each would measure the drift."""
    render(plain, **kw)
    render(textured, **kw)
    a, b = [], []
    for _ in range(repeats):
        a.append(one_frame(plain, **kw))
        b.append(one_frame(textured, **kw))
    med = lambda rows: tuple(statistics.median(x) for x in zip(*rows))  # noqa: E731
    wall = [y[0] / x[0] for x, y in zip(a, b)]
    cpu = [y[2] / x[2] for x, y in zip(a, b)]
    return med(b), med(a), wall, cpu


def texture_pass(folder: Path, repeats: int) -> None:
    """The ``--pass`` table (module docstring)."""
    import hashlib

    from numba import njit

    import engine.rendering as rendering
    from engine.kernels.texturing import texture_row

    @njit(cache=False, error_model="numpy")
    def every_row(face_id, bary, geometry, tx, n_lights, tq, acc):
        height, width = face_id.shape
        gh = np.empty((max(n_lights, 1), 3, width))  # light factors, some 0 (skipped lights)
        for li in range(n_lights):
            for t in range(3):
                for j in range(width):
                    gh[li, t, j] = 0.25 + 0.5 * ((j * 7 + li * 3 + t) % 11) / 11.0 if (j + li) % 13 else 0.0
        point_of = np.arange(width)
        q = np.empty((3, acc.shape[2]))
        texel = np.empty(3)
        for i in range(height):
            texture_row(i, face_id[i], bary[i].reshape(2 * width), point_of, gh, tq, n_lights,
                        geometry, tx, acc[i], q, texel)

    captured = {}
    original = rendering.shade_pixels

    def spy(*args):
        captured["args"] = args
        return original(*args)

    rendering.shade_pixels = spy
    try:
        print("| filter | CPU ms, min | median | digest of the sums |")
        print("|---|---:|---:|---|")
        for name, kd in (("bilinear", {"texture": "noise.png", "scale": [4.0, 4.0]}),
                         ("trilinear", {"texture": "noise.png", "scale": [4.0, 4.0],
                                        "filter": "trilinear"})):
            render(textured_scene(folder, kd, 1920, 1080), mode="rgb")
            (surfaces, geometry, _colours, _polygons, _view, lights, _materials, tables,
             _occluders, _frame, tx, _kt) = captured["args"]
            nch = tables.background.shape[0]
            tq = np.empty((0, 2, 3, nch))  # no filtered shadow rays
            acc = np.zeros((*surfaces.face_id.shape, nch))
            n_lights = lights.kind.shape[0]
            times = []
            for _ in range(repeats + 1):  # the first compiles the driver
                acc[:] = 0.0
                t = time.thread_time()
                every_row(surfaces.face_id, surfaces.bary, geometry, tx, n_lights, tq, acc)
                times.append(time.thread_time() - t)
            digest = hashlib.sha256(acc.tobytes()).hexdigest()[:16]
            print(f"| {name} | {min(times[1:]) * 1e3:.1f} | {statistics.median(times[1:]) * 1e3:.1f} "
                  f"| {digest} |", flush=True)
    finally:
        rendering.shade_pixels = original


def figure(path: Path) -> None:
    """docs/textures.png: a checkerboard (64² texels, squares of 8) on a ground of 400 × 400
    repeated 50 times per side, seen from 0.5 above it, ambient light only, RGB mode; top to
    bottom nearest, bilinear and trilinear filtering. Far away nearest and bilinear alias
    (moiré); trilinear converges to the mean of the two colours."""
    from PIL import ImageDraw

    width, height, crop = 480, 270, 100  # the top rows are sky
    camera = {"eye": [0.0, 0.5, 0.0], "target": [0.0, 0.1, -10.0], "fov": 50.0}
    panels = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        rows, cols = np.indices((64, 64)) // 8
        image = np.where(((rows + cols) % 2 == 0)[..., None], [200, 40, 40], [30, 120, 220])
        Image.fromarray(image.astype(np.uint8)).save(folder / "c.png")
        for filt in ("nearest", "bilinear", "trilinear"):
            data = {"render": {"width": width, "height": height, "mode": "rgb", "background": 0.0},
                    "camera": camera, "ambient": {"spectrum": "D65", "intensity": 1.0},
                    "material": {"m": {"kd": {"texture": "c.png", "filter": filt,
                                              "scale": [50.0, 50.0]}}},
                    "object": [{"mesh": "plane", "params": {"size": 400.0}, "material": "m"}]}
            panel = Image.fromarray(render(scene_from_dict(data, base_dir=folder)).display_image()[crop:])
            ImageDraw.Draw(panel).text((6, 4), filt, fill=(255, 255, 255))
            panels.append(np.asarray(panel))
    Image.fromarray(np.concatenate(panels, axis=0)).save(path)
    print(f"wrote {path}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--figure", type=Path, help="write the filtering figure there and stop")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--width", type=int, default=1920)
    parser.add_argument("--height", type=int, default=1080)
    parser.add_argument("--size", type=int, default=1024)
    parser.add_argument("--pass", dest="texture_pass", action="store_true",
                        help="time the texture pass alone (run with NUMBA_NUM_THREADS=1)")
    args = parser.parse_args()
    if args.figure:
        figure(args.figure)
        return
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        make_textures(folder, args.size)
        if args.texture_pass:
            texture_pass(folder, args.repeats)
            return
        floors = {
            "untextured": "colorchecker:neutral 6.5 (.44 D)",
            "RGB texture, bilinear": {"texture": "noise.png", "scale": [4.0, 4.0]},
            "RGB texture, trilinear": {"texture": "noise.png", "scale": [4.0, 4.0],
                                       "filter": "trilinear"},
            "spectral texture, trilinear": {"texture": "spectral.exr", "scale": [4.0, 4.0],
                                            "filter": "trilinear"},
        }
        scenes = {k: textured_scene(folder, v, args.width, args.height) for k, v in floors.items()}
        print(f"{args.width}×{args.height}, RGB texture {args.size}², spectral texture "
              f"{max(args.size // 4, 1)}² × 31 wavelengths; {args.repeats} back-to-back pairs "
              "(an untextured frame, then the textured one) per row: medians of ms per frame, "
              "and of the pairs' ratios (their range in brackets)\n")
        print("| mode | floor | frame | shade stage | frame / untextured | CPU | CPU / untextured |")
        print("|---|---|---:|---:|---:|---:|---:|")
        plain = scenes.pop("untextured")
        ratio = lambda r: f"{statistics.median(r):.2f} ({min(r):.2f}–{max(r):.2f})"  # noqa: E731
        for label, kw in (("RGB", {"mode": "rgb"}),
                          ("spectral N = 31", {"mode": "spectral", "samples": 31}),
                          ("exact (1 nm)", {"mode": "exact"})):
            rows, plain_times = [], []
            for name, scene in scenes.items():
                (total, shade, cpu), base, wall_r, cpu_r = paired_frames(plain, scene,
                                                                         args.repeats, **kw)
                plain_times.append(base)
                rows.append(f"| {label} | {name} | {total:.0f} | {shade:.0f} | {ratio(wall_r)} | "
                            f"{cpu:.0f} | {ratio(cpu_r)} |")
            total, shade, cpu = (statistics.median(x) for x in zip(*plain_times))
            print(f"| {label} | untextured | {total:.0f} | {shade:.0f} | 1 | {cpu:.0f} | 1 |")
            print("\n".join(rows), flush=True)

if __name__ == "__main__":
    main()
