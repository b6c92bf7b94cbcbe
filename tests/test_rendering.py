"""Render modes of ``engine.rendering``: exact mode (the 1 nm integral) against the
301-sample box render and colour-science."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import LIGHTS, colorchecker_board, colorchecker_reference, patch_centres
from engine import render


@pytest.mark.parametrize("light", ["D65", "FL11"])
def test_exact_mode_equals_301_sample_box_render(light):
    scene = colorchecker_board(light, width=132, height=92)
    exact = render(scene, mode="exact")
    box = render(scene, mode="spectral", samples=301, placement="box", spectrum=True)
    assert exact.spectrum is None and exact.sampling.n == 301
    scale = np.abs(box.xyz).max()
    np.testing.assert_allclose(exact.xyz, box.xyz, rtol=0, atol=1e-4 * scale)
    # and the exact XYZ is what integrating the 301-sample spectral buffer gives
    np.testing.assert_allclose(box.spectrum.astype(np.float64) @ box.sampling.xyz_weights,
                               exact.xyz, rtol=1e-5, atol=1e-7)


@pytest.mark.parametrize("light", LIGHTS)
def test_exact_mode_matches_colour_science_for_head_on_patches(light):
    scene = colorchecker_board(light, width=132, height=92)
    got = patch_centres(render(scene, mode="exact"), scene)
    np.testing.assert_allclose(got, colorchecker_reference(light), rtol=1e-5, atol=1e-7)


def test_the_kept_transmitting_bvh_is_the_callers_when_another_thread_replaces_it():
    """Meshes are shared between renders (and threads) of the same objects, each render with
    its own set of transmitting faces. The other thread's whole call is run right after the
    first attribute this call assigns (a thread switch at the worst moment): each call gets
    the BVH over its own set (before, a call whose set and BVH were assigned one after the
    other could return the other thread's BVH)."""
    from engine import rendering
    from engine.meshes import icosphere_arrays

    vertices, faces = icosphere_arrays(1, 1.0)
    n = faces.shape[0]
    normals = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]],
                       vertices[faces[:, 2]] - vertices[faces[:, 0]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    zeros = np.zeros(n, dtype=np.int64)
    set_a, set_b = np.arange(n) < n // 2, np.arange(n) >= n // 3
    results = {}

    class Interrupted(rendering._Meshes):
        other_pending = True

        def __setattr__(self, name, value):
            super().__setattr__(name, value)
            if self.other_pending and "a" in results.setdefault("started", ""):
                self.__dict__["other_pending"] = False
                results["b"] = self.transmit_bvh(set_b)  # the other thread, all at once

    meshes = Interrupted(vertices, vertices.copy(), faces, normals, zeros, zeros, zeros)
    results["started"] = "a"
    results["a"] = meshes.transmit_bvh(set_a)
    assert sorted(results["a"].face) == list(np.flatnonzero(set_a))
    assert sorted(results["b"].face) == list(np.flatnonzero(set_b))
    # and the kept one is found again for its set
    assert meshes.transmit_bvh(set_a) is meshes.transmit_bvh(set_a)
