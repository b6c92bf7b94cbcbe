"""Running a kernel's parts on threads, for the shading passes.

:func:`~engine.kernels.shading.shade_pixels` and :func:`~engine.kernels.shading.shade_points`
are not numba ``parallel=True`` kernels with a ``prange`` loop: numba compiles a ``prange``
body into a gufunc whose library links the IR of every function it calls, then a wrapper that
links it again, then the kernel that links both, and LLVM optimises and generates machine code
for the callees each time (for the shading pass, 7.1 s of the 8.6 s its own body took to
compile, against 1.9 s without ``parallel``: docs/benchmarks.md, "Start-up and compile
time"). Instead their work is split into ``parts`` parts, a plain ``nogil`` kernel does part
p, and :func:`run_parts` runs the parts on Python threads, one a thread, as numba's default
static schedule of a ``prange`` over ``parts`` items would. Outside a parfor, a loop whose
body calls inline helpers with array arguments counts references at each call, atomically:
such loops take scalars, or :func:`uncounted` views of the arrays (docs/design.md, "Parts on
threads, not prange").

The number of threads is numba's, :func:`numba.get_num_threads` of the calling thread
(``NUMBA_NUM_THREADS``, or :func:`numba.set_num_threads`), so a caller that limits numba's
threads limits these too.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor, wait

import numba
from numba.core import config, types
from numba.extending import intrinsic

_pool: ThreadPoolExecutor | None = None
_pool_size = 0
_pool_pid = 0
_pool_lock = threading.Lock()


def _threads(n: int) -> ThreadPoolExecutor:
    """A pool of at least ``n`` threads, kept for the process's later calls. A process forked
    after the pool was made has none of its threads: it makes its own."""
    global _pool, _pool_size, _pool_pid
    with _pool_lock:
        if _pool is None or _pool_size < n or _pool_pid != os.getpid():
            if _pool is not None and _pool_pid == os.getpid():
                _pool.shutdown(wait=False)  # its queued parts still run
            _pool = ThreadPoolExecutor(max_workers=n, thread_name_prefix="spectrashade")
            _pool_size = n
            _pool_pid = os.getpid()
        return _pool


def run_parts(kernel, *args) -> int:
    """``kernel(p, parts, *args)`` for p < parts, each on a thread (the calling thread takes
    part 0), with ``parts`` = :func:`numba.get_num_threads`; returns the sum of their results
    (the kernels return how many values they clamped). ``kernel`` must be compiled with
    ``nogil=True``: it runs while the others do. Every part has finished when this returns or
    raises (the first part's error, else the first of the others')."""
    parts = numba.get_num_threads()
    if parts == 1:
        return kernel(0, 1, *args)
    futures = [_threads(parts - 1).submit(kernel, p, parts, *args) for p in range(1, parts)]
    try:
        total = kernel(0, parts, *args)
    finally:
        wait(futures)  # every part finished, whatever part 0 did
    for f in futures:
        total += f.result()  # raises the first failed part's error
    return total


@intrinsic
def uncounted(typingctx, a):
    """A view of array ``a`` (same type, data, shape and strides) that carries no reference
    count (a null meminfo, as a ``prange`` gufunc's arguments have), for a kernel's inner
    loops on threads: every array argument of an inline helper in a loop is counted up and
    down again (an atomic add, on a cache line every thread shares) where numba's pruning
    cannot pair the counts, which a helper with more than one exit defeats; the view's
    counts are a test of a null pointer.

    The view must not outlive ``a``, so take it only of an argument of the calling function
    or a field of one (its caller holds them for the whole call), never of an array made in
    the same function: numba frees a local array after its *last use*, not at the end of its
    function, so a view of ``np.empty(n)`` points into freed memory from the next statement
    on, where the next allocation of that size lands (wrong frames, and segfaults when
    another thread allocates from the same heap). Scratch is made by a caller and passed in
    (:func:`engine.kernels.raster._rasterize_tiles`); tests/test_threads.py checks every use.
    Never store or return the view."""
    if not isinstance(a, types.Array):
        return None

    def codegen(context, builder, signature, args):
        src = context.make_array(a)(context, builder, value=args[0])
        view = context.make_array(a)(context, builder)
        context.populate_array(view, data=src.data, shape=src.shape, strides=src.strides,
                               itemsize=src.itemsize, meminfo=None)
        return view._getvalue()

    return a(a), codegen


if config.DISABLE_JIT:  # the kernels run as Python (NUMBA_DISABLE_JIT): the view is the array
    def uncounted(a):  # noqa: F811
        return a
