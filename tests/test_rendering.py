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
