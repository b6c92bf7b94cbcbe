"""Large arrays kept between renders, so that a frame does not pay for fresh memory.

A 1080p frame writes about 60 MB of output (RGB and XYZ float32, object ids, the mask) and
reads and writes a 41 MB G-buffer. Fresh pages cost a page fault per 4 KiB on their first
write, and on this project's VM a frame whose outputs were fresh took 65-78 ms against 33
ms when they were not (benchmark scene, RGB mode; glibc returns blocks of that size to the
system on ``free``, so every frame or every other one got fresh pages; with numpy's
transparent-huge-page advice the first frames of a process cost 0.3-0.5 s more, the kernel
compacting memory for them: docs/benchmarks.md, "Fresh pages").

Two kinds of arrays are kept, per thread (threads render concurrently):

* **scratch** (:func:`gbuffer`, :func:`layer_buffers`): the G-buffers, which never leave a
  render; the last image size's are kept;
* **released outputs** (:func:`released_outputs`, :func:`remember_outputs`): the arrays of
  the last :data:`KEPT_RESULTS` results this thread returned. A render writes into a kept
  set only when nothing outside this module refers to any of its arrays any more (the
  result, the arrays, any view of them or buffer exported from them are gone), which
  CPython's reference count tells exactly; a set still referred to is never touched. Two
  sets, so that ``result = render(...)`` in a loop, which holds the previous result while
  the next one renders, reuses the one before it. ``render(..., out=previous)`` is the
  explicit form (docs/design.md, "Buffers kept between renders"). At most
  :data:`KEPT_BYTES` are kept.

:func:`free_buffers` drops this thread's arrays (the memory then goes back to the allocator).
"""

from __future__ import annotations

import sys
import threading
from typing import NamedTuple

import numpy as np

KEPT_RESULTS = 2
"""Output sets kept per thread: the previous result, still held while the next renders, and
the one before it, which is free to be written again."""
KEPT_BYTES = 1 << 30
"""At most this many bytes of output sets are kept per thread (1 GiB: two 1080p sets with a
31-sample spectrum take 0.64 GB); the oldest sets go first, and a larger set is not kept (a
4K spectrum at N = 301 is 10 GB, which a one-off render must not leave held)."""

_KEPT = threading.local()


class Outputs(NamedTuple):
    """A render's output arrays: (H, W, 3) float32 ``xyz`` (None for camera RGB) and ``rgb``,
    (H, W, N) float32 ``spectrum`` (None without one), (H, W) int32 ``object_id`` and (H, W)
    bool ``mask``."""

    xyz: np.ndarray | None
    rgb: np.ndarray
    spectrum: np.ndarray | None
    object_id: np.ndarray
    mask: np.ndarray

    def arrays(self) -> tuple[np.ndarray, ...]:
        return tuple(a for a in self if a is not None)


def _reference_counts(outputs: Outputs) -> list[int]:
    arrays = list(outputs.arrays())
    return [sys.getrefcount(arrays[i]) for i in range(len(arrays))]


def _baseline() -> int:
    """The count :func:`_reference_counts` gives an array that only its set refers to (3 on
    CPython 3.11-3.13: the set's, the list's there and the call's argument), measured on
    arrays made here rather than assumed."""
    return max(_reference_counts(Outputs(np.empty(1), np.empty(1), None, np.empty(1),
                                         np.empty(1))))


_ONLY_KEPT = _baseline()


def _released(outputs: Outputs) -> bool:
    """Whether nothing but the kept set refers to any of its arrays (a view of one refers to
    it as its base; an exported buffer, a memoryview, holds it too)."""
    return all(n <= _ONLY_KEPT for n in _reference_counts(outputs))


def _fits(outputs: Outputs, height: int, width: int, n_spectrum: int, needs_xyz: bool) -> bool:
    def ok(a: np.ndarray | None, shape: tuple[int, ...], dtype) -> bool:
        return a is not None and a.shape == shape and a.dtype == dtype and a.flags.c_contiguous \
            and a.flags.writeable

    return (ok(outputs.rgb, (height, width, 3), np.float32)
            and (not needs_xyz or ok(outputs.xyz, (height, width, 3), np.float32))
            and (not n_spectrum or ok(outputs.spectrum, (height, width, n_spectrum), np.float32))
            and ok(outputs.object_id, (height, width), np.int32)
            and ok(outputs.mask, (height, width), np.bool_))


def released_outputs(height: int, width: int, n_spectrum: int, needs_xyz: bool) -> Outputs | None:
    """A kept output set of this size (and N spectral samples, 0: none needed; ``needs_xyz``
    False: camera RGB, no XYZ) that nothing refers to any more, taken out of the kept sets;
    None when there is none (the render then allocates new arrays)."""
    kept = getattr(_KEPT, "outputs", None)
    if not kept:
        return None
    for i in range(len(kept)):
        candidate = kept[i]
        if _fits(candidate, height, width, n_spectrum, needs_xyz) and _released(candidate):
            del kept[i]
            return candidate
    return None


def remember_outputs(outputs: Outputs) -> None:
    """Keep the arrays of a result this thread returns, as the newest of :data:`KEPT_RESULTS`
    sets of at most :data:`KEPT_BYTES` together (a kept set sharing an array with it is
    dropped: an array is kept once)."""
    kept = getattr(_KEPT, "outputs", None)
    if kept is None:
        kept = _KEPT.outputs = []
    ids = {id(a) for a in outputs.arrays()}
    kept[:] = [s for s in kept if not ids & {id(a) for a in s.arrays()}]
    kept.append(outputs)
    del kept[:-KEPT_RESULTS]
    while kept and sum(a.nbytes for s in kept for a in s.arrays()) > KEPT_BYTES:
        del kept[0]


def gbuffer(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """This thread's G-buffer (face ids (H, W) int32, barycentrics (H, W, 2) float64) for an
    image size, kept between renders (41 MB at 1080p). Only the last size is kept; it never
    leaves a render (the result's arrays are others)."""
    buf = getattr(_KEPT, "gbuffer", None)
    if buf is None or buf[0].shape != (height, width):
        buf = (np.empty((height, width), dtype=np.int32), np.zeros((height, width, 2)))
        _KEPT.gbuffer = buf
    return buf


def layer_buffers(height: int, width: int, layers: int) -> tuple[np.ndarray, np.ndarray]:
    """This thread's layered G-buffer (``layers`` face ids (L, H, W) int32 and barycentrics
    (L, H, W, 2) float64; 36 bytes a layer and pixel), kept like :func:`gbuffer` for the last
    image size."""
    buf = getattr(_KEPT, "layers", None)
    if buf is None or buf[0].shape != (layers, height, width):
        buf = (np.empty((layers, height, width), dtype=np.int32),
               np.zeros((layers, height, width, 2)))
        _KEPT.layers = buf
    return buf


def free_buffers() -> None:
    """Drop this thread's kept arrays (G-buffers and released outputs); the next render
    allocates new ones."""
    _KEPT.__dict__.clear()


def kept_outputs() -> int:
    """How many output sets this thread keeps (for tests and diagnostics)."""
    return len(getattr(_KEPT, "outputs", None) or ())
