"""What textures cost: ``render_speed.py``'s scene with its floor textured, against untextured.

    python benchmarks/textures.py [--repeats 3] [--width 1920 --height 1080] [--size 1024]

The floor (a plane of size 10 under an icosphere of 20480 triangles, two point lights, D65
ambient, Phong interpolation; ``render_speed.benchmark_scene``) gets, in turn: its untextured
ColorChecker reflectance; an RGB texture (a ``--size``² PNG of coloured noise, repeated 4 × 4,
bilinear, then trilinear); a spectral EXR texture (``--size``/4 squared, 31 wavelengths,
trilinear). For RGB mode, spectral N = 31 and exact mode, prints the median ms per frame
(``total``) and of the ``shade`` stage, after a warm-up render of each, and the ratio of the
frame to the untextured frame of the same mode. The floor covers about 45 % of the pixels.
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


def time_frames(scene, repeats: int, **kw) -> tuple[float, float]:
    render(scene, **kw)  # warm-up: kernels from the numba cache, texture tables
    total, shade = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        result = render(scene, **kw)
        total.append(time.perf_counter() - t)
        shade.append(result.timings["shade"])
    return statistics.median(total) * 1e3, statistics.median(shade) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--width", type=int, default=1920)
    parser.add_argument("--height", type=int, default=1080)
    parser.add_argument("--size", type=int, default=1024)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        make_textures(folder, args.size)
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
              f"{max(args.size // 4, 1)}² × 31 wavelengths, median of {args.repeats}, ms per frame\n")
        print("| mode | floor | frame | shade stage | frame / untextured |")
        print("|---|---|---:|---:|---:|")
        for label, kw in (("RGB", {"mode": "rgb"}),
                          ("spectral N = 31", {"mode": "spectral", "samples": 31}),
                          ("exact (1 nm)", {"mode": "exact"})):
            base = None
            for name, scene in scenes.items():
                total, shade = time_frames(scene, args.repeats, **kw)
                base = total if base is None else base
                print(f"| {label} | {name} | {total:.0f} | {shade:.0f} | {total / base:.2f} |",
                      flush=True)


if __name__ == "__main__":
    main()
