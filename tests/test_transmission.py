"""Transmission through coloured filters (issue 14): a surface with kt > 0 lets kt(λ) times the
radiance from behind it through to the viewer, and filters the light that passes it on its way
to other surfaces; several filters multiply, spectrally. Expected values are computed here:
the regions analytically (an orthographic top view, a directional light), the colours with
colour-science integrals of the products of the spectra (1 nm, exact mode)."""

from __future__ import annotations

import math

import colour
import numpy as np
import pytest

from conftest import SHAPE, SPECTRA, colour_xyz, top_view_ground_xz
from engine import render, scene_from_dict

VIEW, W, H = 4.0, 96, 96


def top_view():
    return {"projection": "orthographic", "eye": [0.0, 10.0, 0.0], "target": [0.0, 0.0, 0.0],
            "up": [0.0, 0.0, -1.0], "height": VIEW}


def ground_xz():
    """World (x, z) of the pixel centres of the top view on y = 0: arrays (H, W)."""
    return top_view_ground_xz(VIEW, W, H)


def filter_plane(material, size, x, y, z, shading="phong"):
    return {"mesh": "plane", "params": {"size": size}, "translate": [x, y, z], "material": material,
            "shading": shading}


def inside(xx, zz, size, x, z, margin):
    """Points whose (x, z) lie inside the square more than ``margin`` from its edges (+) or
    outside it by more than ``margin`` (−): 1, −1, or 0 in the band."""
    d = np.maximum(np.abs(xx - x), np.abs(zz - z)) - size / 2
    return np.where(d < -margin, 1, np.where(d > margin, -1, 0))


def scene(objects, lights, materials, ambient=0.0, **render_keys):
    return scene_from_dict({"render": {"width": W, "height": H, "samples": 16, **render_keys},
                            "camera": top_view(), "ambient": {"spectrum": "D65", "intensity": ambient},
                            "light": lights, "material": materials, "object": objects})


GROUND = {"mesh": "plane", "params": {"size": 20.0}, "material": "ground"}


@pytest.mark.parametrize("shading", ["phong", "flat"])
def test_constant_filter_halves_what_is_behind_it_and_the_light_through_it(shading):
    """A kt = 0.5 filter (no reflection of its own) 1 above a white floor, a directional light
    30° from the vertical: the floor seen through the filter is halved, the filter's shadow
    gets half the light, both halve it twice; ambient light (unfiltered on its way in) stays
    in the shadow and is halved on the way to the viewer."""
    kd, intensity, ambient = 0.8, 1.0, 0.1
    angle = math.radians(30.0)
    travel = [math.sin(angle), -math.cos(angle), 0.0]
    size, fx, fz, h = 1.0, -0.45, 0.1, 1.0
    materials = {"ground": {"kd": kd, "ka": kd}, "gel": {"kd": 0.0, "ka": 0.0, "kt": 0.5}}
    r = render(scene([GROUND, filter_plane("gel", size, fx, h, fz, shading)],
                     [{"type": "directional", "direction": travel, "intensity": intensity}],
                     materials, ambient))
    xx, zz = ground_xz()
    px = VIEW / W
    seen = inside(xx, zz, size, fx, fz, px)                     # under the filter, seen through it
    shadow = inside(xx, zz, size, fx + h * math.tan(angle), fz, px)   # the shadow moves +x by h·tan
    lit = kd * intensity * math.cos(angle)
    amb = kd * ambient
    expected = {(-1, -1): lit + amb, (-1, 1): 0.5 * lit + amb,
                (1, -1): 0.5 * (lit + amb), (1, 1): 0.5 * (0.5 * lit + amb)}
    y = r.xyz[..., 1]
    for (s, sh), value in expected.items():
        region = (seen == s) & (shadow == sh)
        assert region.sum() > 30, (s, sh)
        np.testing.assert_allclose(y[region], value, rtol=1e-5, err_msg=str((s, sh)))
    assert r.mask.all()
    assert set(np.unique(r.object_id[seen == 1])) == {1}        # the filter is what a pixel shows


def gel(name):
    """A gel's kt on 400–700 nm at 1 nm, from its CSV through colour-science's align."""
    data = np.loadtxt(SPECTRA / f"gel_{name}.csv", delimiter=",", comments="#", skiprows=2)
    sd = colour.SpectralDistribution(dict(zip(data[:, 0], data[:, 1])))
    return sd.copy().align(SHAPE).values


def test_two_filters_multiply_spectrally():
    """A yellow and a cyan gel overlap above a white floor, lit straight down by D65, seen from
    straight above (each shadow is under its gel): light reaches the floor through each gel
    it passes and comes back through them, so a region under both has XYZ =
    ∫ kt_y²·kt_c²·S·cmf / ∫ S·ȳ (colour-science, 1 nm); under one gel kt², outside 1."""
    ky, kc = gel("yellow"), gel("cyan")
    materials = {"ground": {"kd": 1.0, "ka": 0.0},
                 "yellow": {"kd": 0.0, "ka": 0.0, "kt": {"csv": str(SPECTRA / "gel_yellow.csv")}},
                 "cyan": {"kd": 0.0, "ka": 0.0, "kt": {"csv": str(SPECTRA / "gel_cyan.csv")}}}
    objects = [GROUND, filter_plane("yellow", 1.6, -0.4, 1.0, 0.0), filter_plane("cyan", 1.6, 0.4, 1.3, 0.0)]
    lights = [{"type": "directional", "direction": [0.0, -1.0, 0.0], "spectrum": "D65", "intensity": 1.0}]
    r = render(scene(objects, lights, materials, mode="exact"))
    xx, zz = ground_xz()
    px = VIEW / W
    in_y = inside(xx, zz, 1.6, -0.4, 0.0, px)
    in_c = inside(xx, zz, 1.6, 0.4, 0.0, px)
    cases = {(1, 1): ky ** 2 * kc ** 2, (1, -1): ky ** 2, (-1, 1): kc ** 2, (-1, -1): np.ones(301)}
    for (a, b), reflectance in cases.items():
        region = (in_y == a) & (in_c == b)
        assert region.sum() > 50
        expected = colour_xyz(reflectance, "D65")
        np.testing.assert_allclose(r.xyz[region], np.broadcast_to(expected, (region.sum(), 3)),
                                   rtol=1e-5, atol=1e-9, err_msg=str((a, b)))
    # the products of spectra are not the products of their RGB values: RGB mode differs most
    # where the gels overlap
    rgb = render(scene(objects, lights, materials, mode="rgb"))
    both = (in_y == 1) & (in_c == 1)
    one = (in_y == 1) & (in_c == -1)
    gap = lambda region: float(np.abs(rgb.xyz[region] - r.xyz[region]).max() / r.xyz[region].max())
    assert gap(both) > 0.2 > gap(one) / 2


def test_rgb_mode_multiplies_rgb_values():
    """RGB mode's filters are the RGB of kt (its reflectance colour under D65) multiplied
    channel by channel: under both gels the floor's RGB is RGB(D65 light) ⊙ RGB(kt_y)² ⊙
    RGB(kt_c)² (the renderer's contract, docs/design.md "Modes")."""
    from spectra.colorimetry import XYZ_TO_SRGB_MATRIX

    ky, kc = gel("yellow"), gel("cyan")
    m = np.asarray(XYZ_TO_SRGB_MATRIX)
    rgb_of = lambda kt: m @ colour_xyz(kt, "D65")
    materials = {"ground": {"kd": 1.0, "ka": 0.0},
                 "yellow": {"kd": 0.0, "ka": 0.0, "kt": {"csv": str(SPECTRA / "gel_yellow.csv")}},
                 "cyan": {"kd": 0.0, "ka": 0.0, "kt": {"csv": str(SPECTRA / "gel_cyan.csv")}}}
    objects = [GROUND, filter_plane("yellow", 1.6, -0.4, 1.0, 0.0), filter_plane("cyan", 1.6, 0.4, 1.3, 0.0)]
    lights = [{"type": "directional", "direction": [0.0, -1.0, 0.0], "spectrum": "D65", "intensity": 1.0}]
    r = render(scene(objects, lights, materials, mode="rgb"))
    xx, zz = ground_xz()
    both = (inside(xx, zz, 1.6, -0.4, 0.0, VIEW / W) == 1) & (inside(xx, zz, 1.6, 0.4, 0.0, VIEW / W) == 1)
    white = r.rgb[(inside(xx, zz, 1.6, -0.4, 0.0, 0.1) == -1) & (inside(xx, zz, 1.6, 0.4, 0.0, 0.1) == -1)][0]
    expected = white * rgb_of(ky) ** 2 * rgb_of(kc) ** 2
    np.testing.assert_allclose(r.rgb[both], np.broadcast_to(expected, (both.sum(), 3)), rtol=1e-4, atol=1e-7)


def test_opaque_blocks_fully_and_spectrum_output_integrates():
    """An opaque card casts its shadow through a filter (kt = 0.6) onto the floor: no light
    there, only ambient (seen through the filter); the filter's own shadow beside it gets 0.6
    of the light. The per-pixel spectrum of a render with filters integrates to its XYZ."""
    kd, amb = 0.8, 0.05
    angle = math.radians(45.0)
    materials = {"ground": {"kd": kd, "ka": kd}, "gel": {"kd": 0.0, "ka": 0.0, "kt": 0.6},
                 "card": {"kd": 0.5, "ka": 0.5}}
    objects = [GROUND, filter_plane("gel", 1.6, 0.0, 0.8, 0.0), filter_plane("card", 0.6, -1.0, 1.5, 0.0)]
    lights = [{"type": "directional", "direction": [math.sin(angle), -math.cos(angle), 0.0],
               "intensity": 1.0}]
    r = render(scene(objects, lights, materials, ambient=amb), spectrum=True)
    np.testing.assert_allclose(r.spectrum.astype(float) @ r.sampling.xyz_weights, r.xyz, rtol=2e-5,
                               atol=1e-7)
    xx, zz = ground_xz()
    px = VIEW / W
    seen = inside(xx, zz, 1.6, 0.0, 0.0, px) == 1
    card_shadow = inside(xx, zz, 0.6, -1.0 + 1.5, 0.0, px) == 1      # x in [0.2, 0.8]
    gel_shadow = ((inside(xx, zz, 1.6, 0.8, 0.0, px) == 1) & (inside(xx, zz, 1.6, 0.0, 0.0, px) == -1)
                  & (inside(xx, zz, 0.6, 0.5, 0.0, px) == -1))
    lit = kd * math.cos(angle)
    y = r.xyz[..., 1]
    assert (seen & card_shadow).sum() > 50 and gel_shadow.sum() > 50
    np.testing.assert_allclose(y[seen & card_shadow], 0.6 * kd * amb, rtol=1e-5)
    np.testing.assert_allclose(y[gel_shadow], 0.6 * lit + kd * amb, rtol=1e-5)


def test_more_layers_than_the_maximum_are_dropped_and_noted():
    """Six stacked filters of kt = 0.9: a pixel keeps the nearest four (documented maximum), the
    note counts the pixels that had more; the image stays finite."""
    materials = {"ground": {"kd": 1.0, "ka": 0.0}, "gel": {"kd": 0.0, "ka": 0.0, "kt": 0.9}}
    objects = [GROUND] + [filter_plane("gel", 1.0, 0.0, 1.0 + 0.2 * k, 0.0) for k in range(6)]
    lights = [{"type": "directional", "direction": [0.0, -1.0, 0.0], "intensity": 1.0, "shadows": False}]
    r = render(scene(objects, lights, materials))
    xx, zz = ground_xz()
    under = inside(xx, zz, 1.0, 0.0, 0.0, VIEW / W) == 1
    note = [n for n in r.notes if "more than 4 transmitting surfaces" in n]
    assert len(note) == 1
    counted = int(note[0].split()[0])
    assert under.sum() <= counted <= (inside(xx, zz, 1.0, 0.0, 0.0, VIEW / W) >= 0).sum()
    np.testing.assert_allclose(r.xyz[under][:, 1], 0.9 ** 4, rtol=1e-5)   # four layers kept
    assert np.all(r.object_id[under] == 6)                              # the nearest (highest) one
