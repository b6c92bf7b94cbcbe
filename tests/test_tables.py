"""``engine.tables``: the light a white diffuser receives, and the scene's white."""

from __future__ import annotations

import pytest

import spectra
from conftest import SCENES
from engine import load_scene
from engine.tables import scene_light_spectrum, scene_white_xyz


def test_scene_light_spectrum_is_the_sum_of_normalised_lights():
    scene = load_scene(SCENES / "spheres.toml")
    total = scene_light_spectrum(scene)
    cmf_y = spectra.cmfs()[:, 1]
    expected_y = sum(l.intensity for l in scene.lights) + scene.ambient.intensity
    assert float(total @ cmf_y) == pytest.approx(expected_y, rel=1e-12)
    assert scene_white_xyz(scene)[1] == pytest.approx(expected_y, rel=1e-12)
