"""Compiling the shading pass ahead, in a worker process, while a cold-cache render compiles
the other kernels.

On a cold numba cache a render compiles its kernels one after the other, in the order it
runs them; the shading pass (:func:`~engine.kernels.shading.shade_pixels`) is the largest
(about half of the demo's compile time) and is needed last. When it is not cached for the
scene (:func:`needed`) and more than one CPU is available, :func:`start` runs
one worker process (``python -c`` calling :func:`main`) that compiles, for the render's
argument types (:func:`engine.rendering.kernel_arguments`), first the kernel of the flat
faces and Gouraud vertices (:func:`~engine.kernels.shading.shade_points`, which shares the
row pass :func:`~engine.kernels.lighting.shade_row` with the shading pass, so compiling both
in one process compiles the row pass once), then the shading pass, each of which writes
numba's cache file, while the render compiles and runs its other stages (rasterizer, BVH).
Before the points the render waits for the first (:meth:`Worker.wait_points`), before the
shading pass for the worker to end (:meth:`Worker.wait`), and numba loads each kernel from
the cache.

Nothing depends on the worker: if it cannot start, fails, or its cache file cannot be read
(a read-only cache folder: numba then caches under the user's cache folder, in both
processes alike), the render's own call compiles the kernel, as without a worker. The worker
is killed when the render ends before waiting for it (an error, Ctrl-C), and exits by itself
when its parent process dies (its stdin reaches end of file). Of its output the render reads
only the line saying the points' kernel is done (:data:`POINTS_DONE`).
"""

from __future__ import annotations

import gc
import os
import pickle
import struct
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

COLD_COMPILE_SECONDS = "about 15-45 s"
"""What compiling the demo's kernels takes on a cold cache on 2 cores, in the render and its
worker, as the message the first render prints says it: the README's first command after a
fresh install took 12.9-15.1 s (25-27 s of CPU) on the project's AMD EPYC VM in a fast hour,
and its slow hours double that (docs/benchmarks.md, "Start-up and compile time", has the
history). Kept here, not in the kernels package, whose every edit drops the kernel cache
(:func:`engine.kernels.drop_stale_cache`)."""
COLD_COMPILE_SECONDS_FULL = "about 35-90 s"
"""The same for a scene whose shading pass is the full specialisation (textured or
transmitting materials, :func:`engine.rendering.full_shading`): a cold ``spectrashade
render`` of data/scenes/stained_glass.toml took 35.3-42.9 s of wall clock (67-76 s of CPU)
on the Intel VM whose demo took 13.6-16.8 s, and 67.9 s (132 s of CPU) on the AMD VM in the
hour its demo took 50-64 s."""


def cold_compile_estimate(scene: Any) -> str:
    """:data:`COLD_COMPILE_SECONDS`, or :data:`COLD_COMPILE_SECONDS_FULL` for a scene that
    needs the full shading kernel."""
    from .rendering import full_shading

    return COLD_COMPILE_SECONDS_FULL if full_shading(scene) else COLD_COMPILE_SECONDS


WAIT_SECONDS = 900.0
"""How long a render waits for the worker before killing it and compiling in-process."""

_ROOT = str(Path(__file__).resolve().parents[1])
_WORKER_CODE = (f"import os, sys; sys.path.insert(0, {_ROOT!r}); "
                "from engine.compile_ahead import main; main(); os._exit(0)")
"""The worker's program. It ends with ``os._exit``: its work is in numba's cache files, each
written and renamed by the time the kernel returns, while the interpreter's own exit would
free the compiles' million objects and LLVM modules one by one (0.4-0.8 s of CPU after the
demo's compile), and the render waits for the worker to exit. An error in ``main`` exits
through the traceback with status 1, as before."""


POINTS_DONE = b"points\n"
"""What the worker writes to its stdout when the points' kernel is compiled (or was not needed)."""


class Worker:
    """A running worker process (:func:`start`)."""

    def __init__(self, process: subprocess.Popen) -> None:
        self.process = process
        self._points = threading.Event()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        try:
            for line in self.process.stdout:
                if line == POINTS_DONE:
                    self._points.set()
        except (OSError, ValueError):  # closed by close()
            pass
        self._points.set()  # the worker ended: nothing more to wait for

    def wait_points(self) -> None:
        """Wait until the worker has compiled the points' kernel (or ended, or
        :data:`WAIT_SECONDS` passed); a render then loads it from the cache, or compiles it."""
        self._points.wait(WAIT_SECONDS)

    def wait(self) -> bool:
        """Wait for the worker to finish (at most :data:`WAIT_SECONDS`); True if it compiled
        the kernel. Kills it on time-out or interruption."""
        try:
            return self.process.wait(timeout=WAIT_SECONDS) == 0
        except subprocess.TimeoutExpired:
            return False
        finally:
            self.close()

    def close(self) -> None:
        """Kill the worker if it still runs, and reap it."""
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()
        for stream in (self.process.stdin, self.process.stdout):
            try:
                stream.close()
            except OSError:
                pass


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def shading_cached(scene: Any) -> bool:
    """Whether this process has, or numba's cache holds, the specialisation of the shading
    pass a render of ``scene`` runs: the lean or the full one (its last argument, kt, None or
    not: :func:`engine.rendering.full_shading`), with or without the spot and area-sample code
    (its lights' ``directed`` field None or not: :func:`engine.rendering.scene_directed_lights`);
    True if that cannot be told. The process's own dispatcher is asked first: reading a cache
    index costs 1 ms a frame."""
    from numba.core import types

    from .kernels import cached_signatures, kernel
    from .kernels.lighting import Lights
    from .rendering import full_shading, scene_directed_lights

    full = full_shading(scene)
    directed = scene_directed_lights(scene)

    def lights_directed(sig) -> bool:
        for t in sig:
            if getattr(t, "instance_class", None) is Lights:
                return not isinstance(t.types[Lights._fields.index("directed")], types.NoneType)
        return directed  # no lights' type to tell by

    def has_one(signatures) -> bool:
        return any((not isinstance(sig[-1], types.NoneType)) == full
                   and lights_directed(sig) == directed for sig in signatures)

    name = "shading.shade_pixel_rows"
    loaded = getattr(kernel(name), "signatures", None)
    if loaded is None:  # a plain function (NUMBA_DISABLE_JIT): nothing is compiled
        return True
    if has_one(loaded):
        return True
    signatures = cached_signatures(name)
    return signatures is None or has_one(signatures)  # None: cannot be told


def needed(scene: Any) -> bool:
    """Whether compiling ahead can gain anything for a render of ``scene``: numba compiles at
    all, another CPU is free to compile on, and the shading pass's specialisation for the
    scene is not cached (:func:`shading_cached`)."""
    from numba.core import config

    return _cpus() > 1 and not config.DISABLE_JIT and not shading_cached(scene)


def start(scene: Any, spectrum: bool, overrides: dict[str, Any]) -> Worker | None:
    """Start a worker compiling the shading pass of ``render(scene, spectrum=spectrum,
    **overrides)``, or return None when that is not :func:`needed` or cannot be done (the
    render then compiles in-process)."""
    if not needed(scene):
        return None
    try:
        payload = pickle.dumps((scene, spectrum, overrides), protocol=pickle.HIGHEST_PROTOCOL)
    except Exception:  # an unpicklable override (a sensor object made in a session): no worker
        return None
    try:
        process = subprocess.Popen([sys.executable, "-c", _WORKER_CODE],
                                   stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                   stderr=subprocess.DEVNULL)
    except OSError:
        return None
    # written by a thread: the pipe holds 64 kB and the render must not wait for the worker
    # to read the rest (a worker that never reads is killed in Worker.close)
    threading.Thread(target=_send, args=(process.stdin, struct.pack("<Q", len(payload)) + payload),
                     daemon=True).start()
    return Worker(process)


def _send(stream, data: bytes) -> None:
    try:
        stream.write(data)
        stream.flush()
    except (OSError, ValueError):  # the worker died or was killed (and its stdin closed)
        pass


def _read_exactly(fd: int, size: int) -> bytes:
    chunks, left = [], size
    while left:
        chunk = os.read(fd, left)
        if not chunk:
            raise EOFError("the parent closed the worker's input")
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def _exit_with_parent(fd: int) -> None:
    """Block until ``fd`` (the worker's stdin, kept open by the parent) ends, then exit: the
    parent finished, was killed or no longer needs the worker. Raw reads: a thread blocked in
    a buffered ``sys.stdin`` read would hold its lock and abort the interpreter's exit."""
    while os.read(fd, 65536):
        pass
    os._exit(1)


def _read_payload() -> bytes:
    """The worker's input: an 8-byte length, then the pickle. Then stdin is watched
    (:func:`_exit_with_parent`)."""
    fd = sys.stdin.fileno()
    (size,) = struct.unpack("<Q", _read_exactly(fd, 8))
    payload = _read_exactly(fd, size)
    threading.Thread(target=_exit_with_parent, args=(fd,), daemon=True).start()
    return payload


PARENT_SHARE = ("lighting.light_factors", "lighting.combine_terms", "lighting.view_vectors",
                "shading.contract_xyz", "texturing.texture_row", "shading.gather_row",
                "shading.store_row", "lighting.shadow_light_rows")
"""Functions of the row pass the render compiles itself, first, while the worker compiles
:data:`WORKER_FIRST`: the worker's kernels then load them from the cache (numba loads a
called function's cached machine code and IR instead of compiling it). In the order the
worker needs them: ``light_factors``, ``combine_terms`` and ``view_vectors`` when it types
the row pass (``shade_row``, at the start of the points' kernel), ``contract_xyz`` for the
points' kernel, the others for the shading pass; ``texture_row`` (with the textured runs it
calls, 14 s of CPU) only for the full shading pass (scenes with textures or transmission).
The split evens out the two processes' compile: since small meshes' maps and binning stopped
compiling (:data:`engine.kernels.NUMPY_BELOW`, 3 s less on the render's side), the worker
ended 1.5–2 s after the render's last compile with the four small functions on its side;
with them here (1.6 s) the two end within about 0.5 s of each other (docs/benchmarks.md,
"Start-up and compile time")."""
WORKER_FIRST = ("lighting.shadow_factors", "lighting.filtered_terms")
"""What the worker compiles before the points' kernel, while the render compiles
:data:`PARENT_SHARE`: the row pass's shadow rays (``filtered_terms``, with the filtered rays
and textured transmittances, only for the full shading pass)."""


def row_pass_calls(shading: tuple) -> dict[str, tuple]:
    """Calls that compile (or load) the row pass's largest functions for the types the
    shading pass (arguments ``shading``, :func:`engine.rendering.kernel_arguments`) calls
    them with, and do no work (no points, a row of background): ``"module.function"`` →
    ``(dispatcher, arguments)``. Without lights, no ``light_factors`` or ``shadow_factors``.

    Why: on 2 CPUs the row pass the worker compiles for the points and the shading pass is
    the longest chain of the demo's compile (light_factors, shadow_factors, shade_row, then
    the two kernels, in one process), while the render's own kernels (rasterizer, BVH) take
    less; compiling its functions but ``shadow_factors`` in the render evens the two out
    (docs/benchmarks.md, "Start-up and compile time"). tests/test_startup.py checks that these
    are the types of the render's own calls (one specialisation each)."""
    import numpy as np

    from .kernels.lighting import (POINT_FIELDS, combine_terms, filtered_terms, light_factors,
                                   shadow_factors, shadow_light_rows, view_vectors)
    from .kernels.shading import contract_xyz, gather_row, store_row
    from .kernels.texturing import texture_row

    (surfaces, geometry, colours, polygons, view, lights, materials, tables, occluders,
     frame, texturing, kt) = shading
    width = surfaces.face_id.shape[1]
    n_lights = lights.kind.shape[0]
    pt = np.zeros((POINT_FIELDS, width))
    gh = np.zeros((max(n_lights, 1), 3, width))
    zero = np.int64(0)
    acc = np.zeros((width, tables.background.shape[0]))
    pt_material = np.empty(width, dtype=np.int32)
    idx = np.empty(width, dtype=np.int64)
    calls = {"shading.gather_row": (gather_row, (
        zero, surfaces.face_id[0], surfaces.bary[0].reshape(2 * width), geometry, colours,
        polygons, np.zeros((0, 4)), occluders.epsilon, tables.background, acc, pt,
        pt_material, idx, materials)),
        "lighting.combine_terms": (combine_terms, (pt_material, idx, zero, gh, n_lights,
                                                   tables, acc)),
        "lighting.view_vectors": (view_vectors, (pt, zero, view)),
        "shading.contract_xyz": (contract_xyz, (acc, zero, tables.xyz_weights)),
        "shading.store_row": (store_row, (zero, acc, frame)),
        "lighting.shadow_light_rows": (shadow_light_rows, (lights,))}
    no_vertex = np.empty(0, dtype=np.int64)
    if n_lights:
        calls["lighting.light_factors"] = (light_factors, (pt, zero, zero, lights, False, gh[0],
                                                            lights.directed))
        calls["lighting.shadow_factors"] = (shadow_factors, (
            pt, zero, zero, lights, occluders, gh[0], no_vertex))
    if texturing is not None and kt is not None:  # the full shading pass (textures, kt)
        nch = tables.background.shape[0]
        tq = np.zeros((0, 2, 3, nch))
        calls["texturing.texture_row"] = (texture_row, (
            zero, surfaces.face_id[0], surfaces.bary[0].reshape(2 * width),
            np.zeros(width, dtype=np.int64), gh, tq, n_lights, geometry, texturing, acc,
            np.zeros((3, nch)), np.zeros(3)))
        if n_lights:
            calls["lighting.filtered_terms"] = (filtered_terms, (
                pt, pt_material, idx, zero, zero, lights, occluders, gh[0], tables, acc,
                texturing, tq, no_vertex))
    return calls


def compile_share(shading: tuple, names: tuple[str, ...]) -> None:
    """Compile (or load) the functions ``names`` of :func:`row_pass_calls`."""
    calls = row_pass_calls(shading)
    for name in names:
        if name in calls:
            function, arguments = calls[name]
            function(*arguments)


def compile_parent_share(scene: Any, spectrum: bool, overrides: dict[str, Any]) -> None:
    """In the render, after :func:`start` started a worker: compile :data:`PARENT_SHARE`.
    Errors are left to the render's own calls, which would meet them again."""
    from .rendering import kernel_arguments

    try:
        compile_share(kernel_arguments(scene, spectrum, **overrides)[1], PARENT_SHARE)
    except Exception:  # noqa: BLE001 - the render's own call of the same code reports it
        pass


def main() -> None:
    """The worker: read ``(scene, spectrum, overrides)`` from stdin, compile
    :data:`WORKER_FIRST`, then the points' kernel (if the scene has flat or Gouraud faces)
    and say so (:data:`POINTS_DONE`), then the shading pass; exit 0.

    The collector runs at :data:`~engine.numba_setup.COMPILE_GC_THRESHOLDS` for the worker's
    whole life, not only during compiles, and what its start-up made is frozen before the
    first compile: the worker does nothing else, lives for one compile, and its side of a
    cold demo render is as long as the render's; with Python's default thresholds between
    compiles its collections took 0.47-0.51 s of CPU, now 0.14-0.15 s."""
    from .numba_setup import COMPILE_GC_THRESHOLDS

    gc.set_threshold(*COMPILE_GC_THRESHOLDS)
    scene, spectrum, overrides = pickle.loads(_read_payload())

    from .kernels.shading import shade_pixels, shade_points
    from .numba_setup import set_up_numba
    from .rendering import kernel_arguments

    set_up_numba()

    points, shading = kernel_arguments(scene, spectrum, **overrides)
    gc.freeze()  # what start-up made: the compiles' collections need not scan it again
    compile_share(shading, WORKER_FIRST)
    if points is not None:
        shade_points(*points)
    os.write(sys.stdout.fileno(), POINTS_DONE)
    shade_pixels(*shading)
