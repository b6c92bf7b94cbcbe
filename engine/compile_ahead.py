"""Compiling the shading pass ahead, in a worker process, while a cold-cache render compiles
the other kernels.

On a cold numba cache a render compiles its kernels one after the other, in the order it
runs them; the shading pass (:func:`~engine.kernels.shading.shade_pixels`) is the largest
(about 40 % of the demo's compile time) and is needed last. When it is not cached for the
scene (:func:`needed`) and more than one CPU is available, :func:`start` runs
one worker process (``python -c`` calling :func:`main`) that compiles it for the render's
argument types
(:func:`engine.rendering.shading_arguments`), which writes numba's cache file, while the
render compiles and runs its other stages; before the shading pass the render waits for the
worker (:meth:`Worker.wait`) and numba loads the kernel from the cache.

Nothing depends on the worker: if it cannot start, fails, or its cache file cannot be read
(a read-only cache folder: numba then caches under the user's cache folder, in both
processes alike), the render's own call compiles the kernel, as without a worker. The worker
is killed when the render ends before waiting for it (an error, Ctrl-C), and exits by itself
when its parent process dies (its stdin reaches end of file). Its output is discarded.
"""

from __future__ import annotations

import os
import pickle
import struct
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

WAIT_SECONDS = 900.0
"""How long a render waits for the worker before killing it and compiling in-process."""

_ROOT = str(Path(__file__).resolve().parents[1])
_WORKER_CODE = (f"import sys; sys.path.insert(0, {_ROOT!r}); "
                "from engine.compile_ahead import main; main()")


class Worker:
    """A running worker process (:func:`start`)."""

    def __init__(self, process: subprocess.Popen) -> None:
        self.process = process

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
        try:
            self.process.stdin.close()
        except OSError:
            pass


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def shading_cached(scene: Any) -> bool:
    """Whether numba's cache holds the specialisation of the shading pass a render of
    ``scene`` runs, the lean or the full one (its last argument, kt, None or not:
    :func:`engine.rendering.full_shading`); True if that cannot be told."""
    from numba.core import types

    from .kernels import cached_signatures
    from .rendering import full_shading

    signatures = cached_signatures("shading.shade_pixel_rows")
    if signatures is None:  # cannot be told: do not guess
        return True
    full = full_shading(scene)
    return any((not isinstance(sig[-1], types.NoneType)) == full for sig in signatures)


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
                                   stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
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


def main() -> None:
    """The worker: read ``(scene, spectrum, overrides)`` from stdin, compile the shading pass
    for them, exit 0."""
    scene, spectrum, overrides = pickle.loads(_read_payload())

    from .kernels.shading import shade_pixels
    from .rendering import shading_arguments

    shade_pixels(*shading_arguments(scene, spectrum, **overrides))
