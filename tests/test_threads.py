"""engine.kernels.threads.run_parts: the shading passes' parts on threads."""

from __future__ import annotations

import os
import select
import signal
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
