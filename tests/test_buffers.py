"""Output arrays kept between renders (engine.buffers): a render writes into an earlier
result's arrays only once nothing refers to them, and the pixels are a fresh render's."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from engine import render, scene_from_dict
from engine.buffers import KEPT_RESULTS, free_buffers, kept_outputs


def _scene(kd: str, width: int = 48, height: int = 32):
    return scene_from_dict({
        "render": {"width": width, "height": height, "background": 0.1},
        "camera": {"eye": [0.0, 0.5, 4.0], "target": [0.0, 0.0, 0.0], "fov": 45.0},
        "ambient": {"spectrum": "D65", "intensity": 0.05},
        "light": [{"type": "point", "position": [2.0, 3.0, 3.0], "spectrum": "D65",
                   "intensity": 1.0}],
        "material": {"m": {"kd": kd, "ks": 0.3}},
        "object": [{"mesh": "sphere", "material": "m", "shading": "phong"}],
    })


RED, BLUE, GREEN = (_scene(f"colorchecker:{c}") for c in ("red", "blue", "green"))


def _address(a: np.ndarray) -> int:
    return a.__array_interface__["data"][0]


def _arrays(r):
    return [a for a in (r.xyz, r.rgb, r.spectrum, r.object_id, r.mask) if a is not None]


@pytest.fixture(autouse=True)
def _no_kept_arrays():
    free_buffers()
    yield
    free_buffers()


def test_a_loop_that_holds_the_previous_result_writes_into_the_one_before():
    want = {id(s): render(s, mode="rgb").rgb.copy() for s in (RED, BLUE, GREEN)}
    free_buffers()
    first = render(RED, mode="rgb")
    address = _address(first.rgb)
    second = render(BLUE, mode="rgb")  # `first` still held: new arrays
    assert not np.shares_memory(second.rgb, first.rgb)
    del first
    third = render(GREEN, mode="rgb")
    assert _address(third.rgb) == address  # the released first result's array
    assert np.array_equal(third.rgb, want[id(GREEN)])
    assert np.array_equal(second.rgb, want[id(BLUE)])
    assert third.mask.sum() == second.mask.sum() > 0
    assert kept_outputs() == KEPT_RESULTS


def test_held_results_keep_their_pixels():
    results = [render(s, mode="rgb") for s in (RED, BLUE, GREEN, RED, BLUE)]
    for r, s in zip(results, (RED, BLUE, GREEN, RED, BLUE)):
        free_buffers()
        assert np.array_equal(r.rgb, render(s, mode="rgb").rgb)
    for i, a in enumerate(results):
        for b in results[i + 1:]:
            assert not any(np.shares_memory(x, y) for x in _arrays(a) for y in _arrays(b))


@pytest.mark.parametrize("hold", ["view", "memoryview", "array", "mask"])
def test_anything_referring_to_an_array_keeps_the_set_from_being_written(hold):
    r = render(RED, mode="rgb")
    if hold == "view":
        kept = r.rgb[:, ::2]
    elif hold == "memoryview":
        kept = memoryview(r.xyz)
    elif hold == "array":
        kept = r.object_id
    else:
        kept = r.mask
    snapshot = np.array(kept, copy=True)
    del r
    later = [render(s, mode="rgb") for s in (BLUE, GREEN, BLUE)]
    assert np.array_equal(np.asarray(kept), snapshot)
    for x in later:  # (the set's other arrays may be freed, and their memory given out again)
        assert not any(np.shares_memory(a, np.asarray(kept)) for a in _arrays(x))


def test_spectrum_buffers_are_reused_only_at_their_own_n():
    a = render(RED, mode="spectral", samples=31, spectrum=True)
    address, shape = _address(a.spectrum), a.spectrum.shape
    del a
    b = render(RED, mode="spectral", samples=16, spectrum=True)  # another N: new arrays
    assert b.spectrum.shape != shape and _address(b.spectrum) != address
    c = render(BLUE, mode="spectral", samples=31, spectrum=True)
    assert _address(c.spectrum) == address
    free_buffers()
    fresh = render(BLUE, mode="spectral", samples=31, spectrum=True)
    assert np.array_equal(c.spectrum, fresh.spectrum) and np.array_equal(c.xyz, fresh.xyz)


def test_another_size_or_mode_gets_new_arrays_of_its_own_shape():
    r = render(RED, mode="rgb")
    del r
    small = render(_scene("colorchecker:red", 24, 16), mode="rgb")
    assert small.rgb.shape == (16, 24, 3) and small.mask.shape == (16, 24)
    assert np.array_equal(small.rgb, render(_scene("colorchecker:red", 24, 16), mode="rgb").rgb)


def test_free_buffers_drops_this_threads_arrays_only():
    render(RED, mode="rgb")
    assert kept_outputs() == 1
    counts = []
    t = threading.Thread(target=lambda: counts.extend([kept_outputs(), render(BLUE, mode="rgb")
                                                       and kept_outputs()]))
    t.start()
    t.join()
    assert counts == [0, 1]  # another thread keeps its own
    assert kept_outputs() == 1
    free_buffers()
    assert kept_outputs() == 0


def test_sets_beyond_the_byte_budget_are_not_kept(monkeypatch):
    import engine.buffers as buffers

    r = render(RED, mode="rgb")
    one_set = sum(a.nbytes for a in _arrays(r))
    monkeypatch.setattr(buffers, "KEPT_BYTES", one_set)
    render(BLUE, mode="rgb")  # two sets would exceed it: only the newest is kept
    assert kept_outputs() == 1
    monkeypatch.setattr(buffers, "KEPT_BYTES", one_set - 1)
    render(GREEN, mode="rgb")
    assert kept_outputs() == 0
