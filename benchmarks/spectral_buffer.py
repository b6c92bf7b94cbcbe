"""What the per-pixel spectral buffer costs, against the time to write its bytes.

    python benchmarks/spectral_buffer.py [--repeats 9] [--samples 31] [--scenes benchmark,coverage]
                                         [--subdivisions 5]

For each scene of ``render_speed.py`` at 1920×1080, spectral N samples, renders in
interleaved rounds (one of each way per round, so that a change of load reaches all alike):

* ``xyz``: XYZ only (the contraction: 3 channels a pixel);
* ``per-pixel``: ``per_pixel_samples=True``, N + 3 channels a pixel, no buffer kept;
* ``buffer, fresh``: ``spectrum=True`` into a new (H, W, N) float32 array;
* ``buffer, out=``: ``spectrum=True, out=previous``, into the previous result's arrays;

and, in the same rounds, the time to write the buffer's bytes: filling a warm (H, W, N)
float32 array (``write, warm``) and a new one (``write, fresh``: the page faults of fresh
memory included). Prints the medians and the buffer's cost (a buffer render less the XYZ-only
render, and less the per-pixel render: what the store alone adds) over the warm write time.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for _p in (ROOT, ROOT / "benchmarks"):
    if str(_p) not in sys.path:
        sys.path.insert(0, str(_p))

from engine import render, scene_from_dict  # noqa: E402
from render_speed import SCENES  # noqa: E402


def measure(scene, samples: int, repeats: int) -> dict[str, list[float]]:
    """ms of each way, one list per way, interleaved rounds after a warm-up round."""
    kw = {"mode": "spectral", "samples": samples}
    previous = render(scene, spectrum=True, **kw)
    shape = previous.spectrum.shape
    warm = np.empty(shape, dtype=np.float32)
    warm.fill(0.0)

    def fresh_write():
        a = np.empty(shape, dtype=np.float32)
        a.fill(1.0)
        return a

    ways = {
        "xyz": lambda: render(scene, **kw),
        "per-pixel": lambda: render(scene, per_pixel_samples=True, **kw),
        "buffer, fresh": lambda: render(scene, spectrum=True, **kw),
        "buffer, out=": lambda: render(scene, spectrum=True, out=previous, **kw),
        "write, warm": lambda: warm.fill(1.0),
        "write, fresh": fresh_write,
    }
    times: dict[str, list[float]] = {k: [] for k in ways}
    for r in range(repeats + 1):
        for name, fn in ways.items():
            t = time.perf_counter()
            fn()
            if r:
                times[name].append((time.perf_counter() - t) * 1e3)
    return times


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=9)
    ap.add_argument("--samples", type=int, default=31)
    ap.add_argument("--scenes", default="benchmark,coverage")
    ap.add_argument("--subdivisions", type=int, default=5)
    args = ap.parse_args()
    print(f"1920×1080, spectral N = {args.samples}, ms (median of {args.repeats} interleaved rounds; "
          "range in brackets); buffer = (H, W, N) float32\n")
    print("| scene | MB | xyz | per-pixel | buffer, fresh | buffer, out= | write, warm | write, fresh | "
          "(fresh − xyz) / write | (out= − xyz) / write | (out= − per-pixel) / write |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for name in args.scenes.split(","):
        scene = scene_from_dict(SCENES[name](args.subdivisions, 1920, 1080))
        t = measure(scene, args.samples, args.repeats)
        med = {k: statistics.median(v) for k, v in t.items()}
        cell = {k: f"{med[k]:.0f} ({min(v):.0f}–{max(v):.0f})" for k, v in t.items()}
        mb = 1920 * 1080 * args.samples * 4 / 1e6
        w = med["write, warm"]
        print(f"| {name} | {mb:.0f} | {cell['xyz']} | {cell['per-pixel']} | {cell['buffer, fresh']} | "
              f"{cell['buffer, out=']} | {cell['write, warm']} | {cell['write, fresh']} | "
              f"{(med['buffer, fresh'] - med['xyz']) / w:.2f} | {(med['buffer, out='] - med['xyz']) / w:.2f} | "
              f"{(med['buffer, out='] - med['per-pixel']) / w:.2f} |", flush=True)


if __name__ == "__main__":
    main()
