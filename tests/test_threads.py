"""engine.kernels.threads.run_parts: the shading passes' parts on threads."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import threading

import numba
import numpy as np
import pytest

from engine.kernels.threads import run_parts


def test_every_part_runs_once_and_the_results_are_summed():
    seen = []
    lock = threading.Lock()

    def part(p, parts, scale):
        with lock:
            seen.append((p, parts, threading.get_ident()))
        return scale * (p + 1)

    parts = numba.get_num_threads()
    assert run_parts(part, 10) == 10 * parts * (parts + 1) // 2
    assert sorted(p for p, _, _ in seen) == list(range(parts))
    assert {n for _, n, _ in seen} == {parts}
    # part 0 on the calling thread
    assert [t for p, _, t in seen if p == 0] == [threading.get_ident()]


def test_numbas_thread_count_limits_the_parts():
    calls = []
    old = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        assert run_parts(lambda p, parts: calls.append((p, parts)) or 7) == 7
    finally:
        numba.set_num_threads(old)
    assert calls == [(0, 1)]


def test_an_error_in_any_part_is_raised_after_every_part_finished():
    if numba.get_num_threads() < 2:
        pytest.skip("needs two threads")
    finished = []

    def part(p, parts):
        if p == parts - 1:
            raise ValueError(f"part {p}")
        finished.append(p)
        return 0

    with pytest.raises(ValueError, match=f"part {numba.get_num_threads() - 1}"):
        run_parts(part)
    assert sorted(finished) == list(range(numba.get_num_threads() - 1))


def test_a_forked_child_runs_its_parts():
    """A process forked after the pool was made (its threads are not in the child) makes its
    own pool instead of waiting for threads that do not exist."""
    if not hasattr(os, "fork") or numba.get_num_threads() < 2:
        pytest.skip("needs fork and two threads")
    run_parts(lambda p, parts: 0)  # the pool exists
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: report and leave at once, whatever happens
        try:
            total = run_parts(lambda p, parts: p + 1)
            os.write(write, str(total).encode())
        finally:
            os._exit(0)
    os.close(write)
    ready, _, _ = select.select([read], [], [], 60.0)
    got = os.read(read, 64) if ready else b"no answer: the child waits for threads it lacks"
    if not ready:
        os.kill(pid, signal.SIGKILL)
    os.waitpid(pid, 0)
    parts = numba.get_num_threads()
    assert got == str(parts * (parts + 1) // 2).encode()


def test_the_shading_pass_gives_the_same_image_on_one_thread_and_on_all():
    """The parts split the rows, not the arithmetic: a render on one thread is bitwise the
    render on every thread (shadows, flat, Gouraud and Phong faces)."""
    from conftest import SCENES
    from engine import load_scene, render

    scene = load_scene(SCENES / "spheres.toml")
    everywhere = render(scene, width=64, height=48)
    old = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        alone = render(scene, width=64, height=48)
    finally:
        numba.set_num_threads(old)
    assert np.array_equal(alone.xyz, everywhere.xyz)
    assert np.array_equal(alone.object_id, everywhere.object_id)


def test_transmission_on_threads_equals_one_thread():
    """A render with transmitting materials (layers, filtered shadow rays traced a row at a
    time by filtered_towards through uncounted views of the occluders' arrays) on numba's
    threads is bitwise the one-thread render, in spectral and RGB mode."""
    from pathlib import Path

    import numba
    import numpy as np

    from engine import load_scene, render

    scene = load_scene(Path(__file__).resolve().parents[1] / "data" / "scenes" / "filters.toml")
    for mode in ("spectral", "rgb"):
        threaded = render(scene, width=48, height=36, mode=mode)
        old = numba.get_num_threads()
        numba.set_num_threads(1)
        try:
            alone = render(scene, width=48, height=36, mode=mode)
        finally:
            numba.set_num_threads(old)
        assert np.array_equal(alone.xyz, threaded.xyz) and np.array_equal(alone.rgb, threaded.rgb)
        assert np.ptp(threaded.rgb) > 0.1


def _uncounted_sources(sources: dict[str, str] | None = None
                       ) -> list[tuple[str, str, int, str, bool]]:
    """(file, function, line, argument, held) for every ``uncounted(x)`` or
    ``_uncounted_triangles(x)`` in engine/kernels: ``held`` when x is a parameter of the
    function, a field of one, or a name bound to one of those (``o = occluders``), and the
    function binds that name to nothing else (but views: ``tris = _uncounted_triangles(tris)``)."""
    import ast
    from pathlib import Path

    viewers = ("uncounted", "_uncounted_triangles")
    if sources is None:
        kernels = Path(__file__).resolve().parents[1] / "engine" / "kernels"
        sources = {p.name: p.read_text() for p in sorted(kernels.glob("*.py"))}
    found = []
    for name, text in sources.items():
        for fn in ast.walk(ast.parse(text)):
            if not isinstance(fn, ast.FunctionDef):
                continue
            params = {a.arg for a in fn.args.args}
            aliases, rebound = set(), set()
            for node in ast.walk(fn):
                if isinstance(node, ast.Assign) and len(node.targets) == 1 \
                        and isinstance(node.targets[0], ast.Name):
                    v = node.value.value if isinstance(node.value, ast.Attribute) else node.value
                    if isinstance(v, ast.Name) and v.id in params:
                        aliases.add(node.targets[0].id)
                        continue
                targets = (node.targets if isinstance(node, ast.Assign) else [node.target]
                           if isinstance(node, (ast.AugAssign, ast.AnnAssign, ast.For)) else [])
                value = getattr(node, "value", None)
                calls = value.elts if isinstance(value, ast.Tuple) else [value]
                if all(isinstance(c, ast.Call) and getattr(c.func, "id", None) in viewers
                       for c in calls):
                    continue
                while targets:  # names bound (not a[i] = ..., which binds none)
                    t = targets.pop()
                    if isinstance(t, ast.Name):
                        rebound.add(t.id)
                    elif isinstance(t, (ast.Tuple, ast.List, ast.Starred)):
                        targets += t.elts if not isinstance(t, ast.Starred) else [t.value]
            for node in ast.walk(fn):
                if isinstance(node, ast.Call) and getattr(node.func, "id", None) in viewers:
                    arg = node.args[0]
                    base = arg.value if isinstance(arg, ast.Attribute) else arg
                    held = (isinstance(base, ast.Name) and base.id not in rebound
                            and (base.id in params or base.id in aliases))
                    found.append((name, fn.name, node.lineno, ast.unparse(arg), held))
    return found


def test_every_uncounted_view_is_of_an_array_its_caller_holds():
    """numba frees a local array after its last use, not at the end of its function, so an
    uncounted view of an array made in the same function points into freed memory (the
    rasterizer's tile scratch and the view layers' insertion scratch did, until 2026-12-17).
    Every view in the kernels is taken of an argument or an argument's field."""
    found = _uncounted_sources()
    assert len(found) > 50  # the scan sees the kernels' views
    assert [f for f in found if not f[4]] == []


def test_the_uncounted_check_tells_held_arrays_from_local_ones():
    code = """
def good(a, bundle, n):
    o = bundle
    x, y = uncounted(a), uncounted(o.lo)
    t = _uncounted_triangles(bundle.tris)
    a[0] = 1.0
def local(n):
    a = np.empty(n)
    return uncounted(a)
def rebound(a, n):
    a = np.empty(n)
    return uncounted(a)
def unpacked(a, n):
    a, b = np.empty(n), np.empty(n)
    return uncounted(a)
"""
    held = {(f[1], f[3]): f[4] for f in _uncounted_sources({"example.py": code})}
    assert held == {("good", "a"): True, ("good", "o.lo"): True, ("good", "bundle.tris"): True,
                    ("local", "a"): False, ("rebound", "a"): False, ("unpacked", "a"): False}


def test_numba_frees_a_local_array_after_its_last_use():
    """The premise of the check above, measured: an array allocated after a local array's
    last use gets its memory (glibc's allocator), and an uncounted view of the local then
    reads the new array's zeros, not the ones written through it."""
    from numba import njit

    from engine.kernels.threads import uncounted

    @njit
    def sum_through_view(n):
        a = np.empty(n)
        view = uncounted(a)
        view[:] = 1.0
        b = np.zeros(n)  # a is dead here: b may take its memory
        return view.sum(), view.ctypes.data == b.ctypes.data

    total, reused = sum_through_view(64)
    # glibc hands a freed block of this size to the next allocation of its size at once
    assert reused and total == 0.0


_ALLOCATING_THREAD = """
import sys
import numpy as np
stop = False
sys.setswitchinterval(1e-5)
def allocate():  # arrays of the kernels' scratch sizes and more, float64s, until stop
    kept = []
    while not stop:
        for n in (64, 130, 512, 518, 1024, 1030, 2048, 4100):
            kept.append(np.full(n, 7.0))
        del kept[:-60]
"""
"""The child scripts' other thread: it allocates from the heap while the kernels run."""


_RASTERIZE_AGAIN_AND_AGAIN = _ALLOCATING_THREAD + """
import threading
from engine.kernels.raster import Projection, rasterize
from engine.meshes import icosphere_arrays
vertices, faces = icosphere_arrays(3, 1.0)
cam = vertices + np.array([0.0, 0.0, 4.0])
projection = Projection(near=0.1, perspective=True, scale_x=3.0, scale_y=3.0, width=96, height=96)
face_ref, bary_ref, _ = rasterize(cam, faces, projection)
if sys.argv[1] == "allocating":
    thread = threading.Thread(target=allocate, daemon=True)
    thread.start()
differ = 0
for _ in range(int(sys.argv[2])):
    face_id, bary, _ = rasterize(cam, faces, projection)
    differ += not (np.array_equal(face_id, face_ref) and np.array_equal(bary, bary_ref))
stop = True
print(differ)
"""


@pytest.mark.parametrize("arenas, other_thread, times",
                         [("2", "none", 1000), ("1", "allocating", 300)])
def test_the_rasterizer_is_exact_when_threads_share_the_heap(arenas, other_thread, times):
    """The use-after-free above, as a user met it: the tile scratch was freed before the tiles
    were drawn, so another thread allocating from the same heap took it while it was written.
    glibc gives threads their own heaps ("arenas") up to 8 per core; MALLOC_ARENA_MAX, which
    containers often set to 2, makes them share. With 2 arenas and the rasterizer's two parts
    on two threads, 4-300 of 300 rasterizations were wrong in each of 8 runs before the fix
    (and 133 of 300 renders of the demo at 320×240, whole tiles drawn from the other part's
    triangles); with 1 arena and a thread allocating, the child aborted on heap corruption
    within 100. Now every G-buffer is the first one bit for bit."""
    env = dict(os.environ, MALLOC_ARENA_MAX=arenas, NUMBA_NUM_THREADS="2")
    out = subprocess.run([sys.executable, "-c", _RASTERIZE_AGAIN_AND_AGAIN, other_thread,
                          str(times)], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, (out.returncode, out.stderr[-2000:])
    assert out.stdout.split() == ["0"]


_RENDER_AGAIN_AND_AGAIN = _ALLOCATING_THREAD + """
import threading
from engine import load_scene, render
threading.Thread(target=allocate, daemon=True).start()
differ = {}
for name, (w, h) in (("spheres.toml", (160, 120)), ("filters.toml", (96, 72))):
    scene = load_scene(f"{sys.argv[1]}/data/scenes/{name}")
    for mode in ("rgb", "spectral"):
        first = render(scene, mode=mode, width=w, height=h)
        rgb, ids = first.rgb.copy(), first.object_id.copy()
        differ[f"{name} {mode}"] = sum(
            not (np.array_equal(r.rgb, rgb) and np.array_equal(r.object_id, ids))
            for r in (render(scene, mode=mode, width=w, height=h) for _ in range(int(sys.argv[2]))))
stop = True
print(differ)
"""


def test_renders_are_exact_when_threads_share_the_heap():
    """Every kernel of a render, not only the rasterizer's: the demo (point lights, shadow
    rays) and filters.toml (transmission: view layers, filtered shadow rays), RGB and
    spectral, rendered 25 times each on numba's two threads with one heap for every thread
    and another thread allocating, are all bitwise their first render. Before 5685ca8 the
    child died of a segfault in its first renders."""
    from conftest import ROOT

    env = dict(os.environ, MALLOC_ARENA_MAX="1", NUMBA_NUM_THREADS="2")
    out = subprocess.run([sys.executable, "-c", _RENDER_AGAIN_AND_AGAIN, str(ROOT), "25"], env=env,
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, (out.returncode, out.stderr[-2000:])
    assert out.stdout.strip() == str({f"{s} {m}": 0 for s in ("spheres.toml", "filters.toml")
                                      for m in ("rgb", "spectral")})
