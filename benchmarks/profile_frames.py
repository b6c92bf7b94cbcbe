"""Render one of render_speed.py's scenes in a loop, with numba's kernels visible to ``perf``.

    python benchmarks/profile_frames.py [--scene benchmark|coverage|many] [--subdivisions 5]
                                        [--mode rgb|spectral|exact] [--spectrum] [--out] [--seconds 8]
                                        [--texture bilinear|trilinear|spectral]
                                        [--light "point"|directional|spot|"area K=16"]

numba's JIT code has no symbols, so ``perf report`` shows bare addresses. This script compiles
the kernels afresh (a temporary NUMBA_CACHE_DIR: cached code carries no LLVM module to read
names from), writes ``/tmp/perf-<pid>.map`` (address, size, name of every compiled function
of ``engine.kernels.raster``, ``.lighting``, ``.shading``, ``.texturing`` and ``.visibility``,
the file ``perf`` looks for), prints its process id and renders frames for ``--seconds``.
``--texture`` textures the floor as ``textures.py`` does (its RGB noise texture, bilinear or
trilinear, or its spectral EXR). ``--light`` replaces the scene's lights by one light of
benchmarks/shadows.py's cost table, with shadows. The kernels compile in this process (not in
render()'s compile-ahead worker, whose code would arrive from the cache, unnamed). In another
shell::

    perf record -F 2000 -p <pid> -- sleep 6
    perf report --no-children --sort sym

The names are numba's mangled ones: ``engine7shading10_store_row`` is
``engine.kernels.shading.store_row``; ``__numba_parfor_gufunc_…`` are the bodies of ``prange``
loops (the per-row pass of shade_pixels, the per-tile pass of the rasterizer).
"""

from __future__ import annotations

import argparse
import atexit
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))


def write_perf_map(modules) -> int:
    """Write /tmp/perf-<pid>.map for the compiled functions of ``modules``; return how many."""
    entries = set()
    for mod in modules:
        for obj in vars(mod).values():
            for cres in getattr(obj, "overloads", {}).values():
                module = getattr(cres.library, "_final_module", None)
                if module is None:
                    continue
                for fn in module.functions:
                    if not fn.is_declaration:
                        address = cres.library.get_pointer_to_function(fn.name)
                        if address:
                            entries.add((address, fn.name))
    ordered = sorted(entries)
    with open(f"/tmp/perf-{os.getpid()}.map", "w") as fh:
        for k, (address, name) in enumerate(ordered):
            size = ordered[k + 1][0] - address if k + 1 < len(ordered) else 0x10000
            fh.write(f"{address:x} {min(size, 0x100000):x} {name[:100]}\n")
    return len(ordered)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scene", default="benchmark", choices=("benchmark", "coverage", "many"),
                    help="one of render_speed.py's scenes")
    ap.add_argument("--subdivisions", type=int, default=5)
    ap.add_argument("--mode", default="rgb", choices=("rgb", "spectral", "exact"))
    ap.add_argument("--spectrum", action="store_true", help="keep the spectral buffer")
    ap.add_argument("--out", action="store_true",
                    help="render into the previous frame's arrays (render(..., out=previous))")
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--texture", choices=("bilinear", "trilinear", "spectral"),
                    help="texture the floor (textures.py's textures)")
    ap.add_argument("--light", default=None, help="one shadowed light of shadows.py's LIGHT_KINDS")
    args = ap.parse_args()
    if "NUMBA_CACHE_DIR" not in os.environ:  # must be set before numba is imported
        cache = tempfile.mkdtemp(prefix="spectrashade-profile-")
        atexit.register(shutil.rmtree, cache, ignore_errors=True)
        os.environ["NUMBA_CACHE_DIR"] = cache
    from render_speed import SCENES

    import engine.kernels.lighting
    import engine.kernels.raster
    import engine.kernels.shading
    import engine.kernels.texturing
    import engine.kernels.visibility
    from engine import compile_ahead, render, scene_from_dict

    # compile in this process: a kernel compiled by render()'s worker process comes here from
    # the cache, without the LLVM module that names its functions for perf
    compile_ahead.start = lambda *args, **kwargs: None

    data = SCENES[args.scene](args.subdivisions, 1920, 1080)
    folder = None
    if args.texture:
        if "floor" not in data["material"]:
            raise SystemExit(f"--texture: the {args.scene} scene has no floor to texture")
        from textures import make_textures

        folder = Path(tempfile.mkdtemp(prefix="spectrashade-profile-textures-"))
        atexit.register(shutil.rmtree, folder, ignore_errors=True)
        make_textures(folder, 1024)
        name = "spectral.exr" if args.texture == "spectral" else "noise.png"
        filt = "bilinear" if args.texture == "bilinear" else "trilinear"
        data["material"]["floor"]["kd"] = {"texture": name, "scale": [4.0, 4.0], "filter": filt}
    if args.light is not None:
        from shadows import LIGHT_KINDS

        data["light"] = [LIGHT_KINDS[args.light]]
    scene = scene_from_dict(data, base_dir=folder) if folder else scene_from_dict(data)
    kw = {"mode": args.mode, "spectrum": args.spectrum}
    print("compiling the kernels (a fresh cache, so that perf can be given their names)…", flush=True)
    previous = render(scene, **kw)
    if args.out:
        kw["out"] = previous
    n = write_perf_map([engine.kernels.raster, engine.kernels.lighting, engine.kernels.shading,
                        engine.kernels.texturing, engine.kernels.visibility])
    print(f"pid {os.getpid()}: {n} functions in /tmp/perf-{os.getpid()}.map; rendering for "
          f"{args.seconds:g} s", flush=True)
    frames, start = 0, time.perf_counter()
    while time.perf_counter() - start < args.seconds:
        previous = render(scene, **kw)
        if args.out:
            kw["out"] = previous
        frames += 1
    print(f"{frames} frames, {(time.perf_counter() - start) / frames * 1e3:.1f} ms each")


if __name__ == "__main__":
    main()
