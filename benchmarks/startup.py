"""Start-up costs: the first run of a fresh install, a warm command-line render, imports, and
what each numba kernel costs to compile.

    python benchmarks/startup.py [--repeats 5] [--cold-repeats 3] [--skip-cold] [--skip-kernels]

Every figure is measured in fresh processes (``python -m engine.cli``, ``python -c``) and
reported as the median of the runs with their range (min–max); the machine's load average
(``os.getloadavg``) is printed before and after, since a shared machine changes every figure.

* cold first run: ``spectrashade render data/scenes/spheres.toml -o <tmp>.png`` (the README's
  first command, pip install excluded) with an empty ``NUMBA_CACHE_DIR`` and an empty
  colour-table cache, as after a fresh install, so that every kernel the demo needs is
  compiled and every table computed by colour-science; wall clock, and the CPU seconds of
  the process and its children (the compile-ahead worker, engine/compile_ahead.py).
* warm render: the same command with the numba cache and the colour-table cache
  (spectra/table_cache.py, in a temporary ``SPECTRASHADE_CACHE_DIR`` filled by a first run)
  filled; and with the numba cache filled but an empty table cache (the first render after
  an install or an upgrade of colour-science, numpy or trimesh: the tables are computed by
  colour-science, which is imported, and stored).
* where the warm render's CPU goes: one process doing what the command does, timed per phase
  (process CPU seconds; the garbage collector held off until numba is set up, as the
  program does): the imports, reading the scene, numba's first-use set-up
  (engine/numba_setup.py: its patches; numba's target refresh, which imports and registers
  all of numba's implementations, is left to the first compile, and the cached kernels load
  without it, ``lean_cache_loads``), loading the cached kernels (numba's
  ``Cache.load_overload``), the rest of the render, and writing the PNG.
* imports: ``import engine``, ``import spectra``, ``from engine import render`` (numba, the
  kernels and the colour side) and ``import engine.cli``.
* per-kernel compile table: one process per scene on an empty cache, compiling in-process
  (the worker is switched off, so that every kernel is timed where it runs): the CPU seconds
  of each kernel's first call (thread CPU time between numba's ``numba:compile`` events;
  helpers are counted in the first kernel that needs them), its wall seconds, and how much of
  all compile CPU went to LLVM (optimisation and machine code) rather than numba's typing
  and lowering. Scenes: the demo (flat, Gouraud and Phong faces, shadows), an opaque scene
  without shadows (benchmarks/render_speed.py's), and filters.toml (transmission).

CPU seconds are the figures to compare between versions on a loaded machine (they grow less
with the load than wall clock does); instruction counts would be steadier, but the project's
VM exposes no hardware counters to ``perf``. The child processes may write ``.pyc`` files
(``PYTHONDONTWRITEBYTECODE`` is dropped from their environment), as an installed package has
them (pip compiles them at install): without them every start-up compiles the engine's
sources again, about 0.3 s of CPU.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "data" / "scenes" / "spheres.toml"
ENV = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
ENV.pop("PYTHONDONTWRITEBYTECODE", None)
TABLE_CACHE = "SPECTRASHADE_CACHE_DIR"  # spectra/table_cache.py's ENV_VAR


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def timed(cmd: list[str], env: dict | None = None) -> tuple[float, float]:
    """(wall s, CPU s of the process and its waited-for children) of one run of ``cmd``."""
    cpu = _children_cpu()
    t = time.perf_counter()
    subprocess.run(cmd, env=env or ENV, check=True, cwd=ROOT, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    return time.perf_counter() - t, _children_cpu() - cpu


def _render_cmd(out: Path) -> list[str]:
    return [sys.executable, "-m", "engine.cli", "render", str(DEMO), "-o", str(out), "-q"]


def cold_runs(repeats: int) -> list[tuple[float, float]]:
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeats):
            env = dict(ENV, NUMBA_CACHE_DIR=str(Path(tmp) / f"cache{i}"),
                       **{TABLE_CACHE: str(Path(tmp) / f"tables{i}")})
            runs.append(timed(_render_cmd(Path(tmp) / "cold.png"), env))
    return runs


def warm_runs(repeats: int) -> list[tuple[float, float]]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "warm.png"
        env = dict(ENV, **{TABLE_CACHE: str(Path(tmp) / "tables")})
        timed(_render_cmd(out), env)  # fills the caches if they are cold
        return [timed(_render_cmd(out), env) for _ in range(repeats)]


def cold_table_runs(repeats: int) -> list[tuple[float, float]]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "warm.png"
        timed(_render_cmd(out))  # fills the numba cache if it is cold
        return [timed(_render_cmd(out), dict(ENV, **{TABLE_CACHE: str(Path(tmp) / f"tables{i}")}))
                for i in range(repeats)]


_PHASES = r"""
import gc, json, sys, time
gc.disable()  # as the program does until numba is set up (engine/cli.py, _hold_collection)
c0 = time.process_time()
import engine.cli
from engine import load_scene, render
from engine.output import save_result
c1 = time.process_time()
scene = load_scene(sys.argv[1])
c2 = time.process_time()
from numba.core import caching
from engine.numba_setup import set_up_numba
set_up_numba()
gc.freeze()
gc.enable()
c3 = time.process_time()
loading = [0.0]
load_overload = caching.Cache.load_overload


def timed_load(self, *args, **kwargs):
    t = time.process_time()
    try:
        return load_overload(self, *args, **kwargs)
    finally:
        loading[0] += time.process_time() - t


caching.Cache.load_overload = timed_load
result = render(scene)
c4 = time.process_time()
save_result(result, sys.argv[2])
c5 = time.process_time()
print(json.dumps({"imports": c1 - c0, "scene": c2 - c1, "numba set-up": c3 - c2,
                  "kernel cache load": loading[0], "render": c4 - c3 - loading[0],
                  "PNG write": c5 - c4, "total": c5,
                  "imported": [m for m in ("colour", "trimesh", "scipy.interpolate",
                                           "scipy.spatial") if m in sys.modules]}))
"""


def phase_runs(repeats: int) -> list[dict]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "phases.png"
        env = dict(ENV, **{TABLE_CACHE: str(Path(tmp) / "tables")})
        timed(_render_cmd(out), env)  # fills the caches
        runs = []
        for _ in range(repeats):
            done = subprocess.run([sys.executable, "-c", _PHASES, str(DEMO), str(out)], env=env,
                                  check=True, cwd=ROOT, capture_output=True, text=True)
            runs.append(json.loads(done.stdout.strip().splitlines()[-1]))
        return runs


def import_runs(statement: str, repeats: int) -> list[tuple[float, float]]:
    timed([sys.executable, "-c", statement])  # warms the file system cache and .pyc files
    return [timed([sys.executable, "-c", statement]) for _ in range(repeats)]


def spread(runs: list[tuple[float, float]], which: int = 0) -> str:
    values = [r[which] for r in runs]
    return f"{statistics.median(values):.2f} ({min(values):.2f}–{max(values):.2f})"


_PROFILE = r"""
import json, sys, time
from collections import Counter
from numba.core import codegen, event

from engine import load_scene, render, scene_from_dict

try:
    from engine import compile_ahead
    compile_ahead.needed = lambda *args: False  # every kernel compiled here, where it is timed
except ImportError:  # a version without the compile-ahead worker
    pass
llvm = Counter()


def timed_method(cls, name):
    method = getattr(cls, name)

    def wrapper(self, *args, **kwargs):
        t = time.thread_time()
        try:
            return method(self, *args, **kwargs)
        finally:
            llvm[name] += time.thread_time() - t

    setattr(cls, name, wrapper)


# LLVM's work: the function passes on each module, then (in finalize) linking the callees'
# modules, the module passes and machine code generation
timed_method(codegen.CPUCodeLibrary, "_optimize_functions")
timed_method(codegen.CPUCodeLibrary, "finalize")


class Recorder(event.Listener):
    def __init__(self):
        self.events = []

    def on_start(self, ev):
        self.events.append((time.thread_time(), time.perf_counter(), ev))

    def on_end(self, ev):
        self.events.append((time.thread_time(), time.perf_counter(), ev))


recorder = Recorder()
event.register("numba:compile", recorder)
source = sys.argv[1]
if source.endswith(".toml"):
    scene = load_scene(source)
else:
    sys.path.insert(0, {bench!r})
    from render_speed import benchmark_scene
    scene = scene_from_dict(benchmark_scene(3, 64, 48))
cpu0, wall0 = time.process_time(), time.perf_counter()
render(scene, width=64, height=48)
cpu1, wall1 = time.process_time(), time.perf_counter()
stack, kernels, compiled = [], {{}}, Counter()
for cpu, wall, ev in recorder.events:
    func = ev.data["dispatcher"].py_func
    name = func.__module__.rsplit(".", 1)[-1] + "." + func.__name__
    if ev.is_start:
        stack.append((name, cpu, wall))
        compiled[name] += 1
    else:
        name, c, w = stack.pop()
        if not stack and name.split(".")[0] in ("raster", "shading", "lighting", "visibility"):
            kernels[name] = (cpu - c, wall - w)
# the project's dispatchers (numba's own overloads share names such as "arrayobj.impl")
ours = {{k: n for k, n in compiled.items()
        if k.split(".")[0] in ("raster", "shading", "lighting", "visibility")}}
print(json.dumps({{"kernels": kernels, "cpu": cpu1 - cpu0, "wall": wall1 - wall0,
                  "llvm": llvm["_optimize_functions"] + llvm["finalize"],
                  "specialisations": sum(n for k, n in ours.items()),
                  "twice": sorted(k for k, n in ours.items() if n > 1)}}))
"""

PROFILE_SCENES = (("demo (spheres.toml: flat, Gouraud, Phong, shadows)", str(DEMO)),
                  ("opaque, no shadows (render_speed.py's scene)", "render_speed"),
                  ("transmission (filters.toml)", str(ROOT / "data" / "scenes" / "filters.toml")))


def kernel_profile(source: str) -> dict:
    with tempfile.TemporaryDirectory() as cache:
        env = dict(ENV, NUMBA_CACHE_DIR=cache)
        code = _PROFILE.format(bench=str(ROOT / "benchmarks"))
        out = subprocess.run([sys.executable, "-c", code, source], env=env, check=True, cwd=ROOT,
                             capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def load() -> str:
    return "load average " + " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5, help="runs of each warm figure")
    ap.add_argument("--cold-repeats", type=int, default=3, help="cold first runs")
    ap.add_argument("--skip-cold", action="store_true", help="no cold first runs")
    ap.add_argument("--skip-kernels", action="store_true", help="no per-kernel compile table")
    args = ap.parse_args()
    print(f"{os.cpu_count()} CPUs; {load()}; median (min–max) of the runs\n")
    print("| what | runs | wall s | CPU s |")
    print("|---|---:|---:|---:|")
    rows = []
    if not args.skip_cold:
        rows.append(("cold first run: `spectrashade render` of the demo, empty numba and table caches",
                     lambda: cold_runs(args.cold_repeats)))
    rows.append(("warm `spectrashade render` of the demo", lambda: warm_runs(args.repeats)))
    rows.append(("the same, empty colour-table cache", lambda: cold_table_runs(args.repeats)))
    for statement in ("import engine", "import spectra", "from engine import render",
                      "import engine.cli"):
        rows.append((f"`{statement}`", lambda s=statement: import_runs(s, args.repeats)))
    for label, measure in rows:
        runs = measure()
        print(f"| {label} | {len(runs)} | {spread(runs)} | {spread(runs, 1)} |", flush=True)
    print(f"\n{load()}")
    phases = phase_runs(args.repeats)
    print(f"\nWhere the warm render's CPU goes (one process, {len(phases)} runs; imported on "
          f"the way: {', '.join(phases[0]['imported']) or 'none of colour, trimesh, scipy.interpolate, scipy.spatial'}):\n")
    print("| phase | CPU s |")
    print("|---|---:|")
    for name in ("imports", "scene", "numba set-up", "kernel cache load", "render", "PNG write",
                 "total"):
        values = [p[name] for p in phases]
        label = "total, from the process's start" if name == "total" else name
        print(f"| {label} | {statistics.median(values):.3f} ({min(values):.3f}–{max(values):.3f}) |")
    print(f"\n{load()}", flush=True)
    if args.skip_kernels:
        return
    for label, source in PROFILE_SCENES:
        r = kernel_profile(source)
        print(f"\nCompiling the kernels of the {label} on an empty cache, in-process: "
              f"{r['cpu']:.1f} s CPU, {r['wall']:.1f} s wall for the render; "
              f"{r['specialisations']} specialisations"
              + (f" (compiled twice: {', '.join(r['twice'])})" if r["twice"] else "")
              + f"; LLVM {r['llvm']:.1f} s of the CPU\n")
        print("| kernel (with the helpers it compiles first) | CPU s | wall s |")
        print("|---|---:|---:|")
        for name, (cpu, wall) in sorted(r["kernels"].items(), key=lambda kv: -kv[1][0]):
            print(f"| {name} | {cpu:.2f} | {wall:.2f} |")
        print(f"\n{load()}", flush=True)


if __name__ == "__main__":
    main()
