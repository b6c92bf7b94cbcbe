"""``engine.kernels.lighting``: the lighting equation at one point, against the equation
written out in numpy here, and the per-pixel SIMD passes against that one point function.

    I_c = A[m, c] + Σ_L f_L·max(N·L, 0)·D[m, L, c] + f_L·spec_L·S[m, L, c]
    spec_L = max(V·R, 0)^n (Phong, R = 2N(N·L) − L) or max(N·H, 0)^n (Blinn), 0 where N·L ≤ 0
    f_L = min(1/(c1 + c2 d + c3 d²), 1), 1 for directional lights
"""

from __future__ import annotations

import numpy as np
import pytest

from engine.kernels.lighting import (BLINN, DIRECTIONAL, HAS_SPECULAR, NX, POINT, POINT_FIELDS, PX,
                                     SHININESS, Lights, Materials, View, phong_radiance, shade_row)
from engine.tables import ChannelTables


def unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def equation(P, N, V, m, lights, materials, tables):
    """The equation of the module docstring, term by term, in plain numpy."""
    I = tables.ambient[m].copy()
    for li in range(lights.kind.shape[0]):
        if lights.kind[li] == POINT:
            to_light = lights.position[li] - P
            d = np.linalg.norm(to_light)
            L = to_light / d
            c1, c2, c3 = lights.attenuation[li]
            f = 1.0 if lights.constant[li] else min(1.0 / max(c1 + c2 * d + c3 * d * d, 1e-300), 1.0)
        else:
            L, f = lights.direction[li], 1.0
        n_dot_l = float(N @ L)
        if n_dot_l <= 0.0:
            continue
        spec = 0.0
        if materials.has_specular[m]:
            if materials.blinn[m]:
                H = L + V
                x = float(N @ H) / np.linalg.norm(H)
            else:
                x = float(V @ (2.0 * N * n_dot_l - L))
            spec = min(max(x, 0.0), 1.0) ** materials.shininess[m]
        I = I + f * n_dot_l * tables.diffuse[m, li] + f * spec * tables.specular[m, li]
    return I


def random_setup(rng, n_channels, perspective=True):
    n_lights, n_materials = 3, 4
    lights = Lights(kind=np.array([POINT, DIRECTIONAL, POINT], dtype=np.int8),
                    position=np.array([[2.0, 3.0, 4.0], [0.0, 0.0, 0.0], [-3.0, 1.0, 2.0]]),
                    direction=np.array([[0.0, 0.0, 0.0], unit([0.3, 1.0, 0.5]), [0.0, 0.0, 0.0]]),
                    attenuation=np.array([[1.0, 0.1, 0.05], [1.0, 0.0, 0.0], [0.5, 0.0, 0.0]]),
                    constant=np.array([False, True, True]))
    materials = Materials(shininess=np.array([0.0, 1.0, 32.0, 13.7]),
                          blinn=np.array([False, True, False, True]),
                          has_specular=np.array([True, True, True, False]))
    tables = ChannelTables(rng.uniform(0.0, 0.1, (n_materials, n_channels)),
                           rng.uniform(0.0, 1.0, (n_materials, n_lights, n_channels)),
                           rng.uniform(0.0, 1.0, (n_materials, n_lights, n_channels)),
                           np.zeros(n_channels))
    eye = np.array([0.5, 1.0, 6.0])
    view = View(eye, unit([0.0, 0.2, 1.0]), perspective)
    return lights, materials, tables, view


def random_points(rng, k):
    P = rng.uniform(-1.0, 1.0, (k, 3))
    N = rng.normal(size=(k, 3))
    N /= np.linalg.norm(N, axis=1)[:, None]
    return P, N


@pytest.mark.parametrize("n_channels", [3, 7])
@pytest.mark.parametrize("perspective", [True, False])
def test_phong_radiance_is_the_equation(n_channels, perspective):
    rng = np.random.default_rng(7)
    lights, materials, tables, view = random_setup(rng, n_channels, perspective)
    P, N = random_points(rng, 400)
    out = np.empty(n_channels)
    lit = 0
    for k in range(P.shape[0]):
        m = k % 4
        V = unit(view.eye - P[k]) if perspective else view.direction
        phong_radiance(tuple(P[k]), tuple(N[k]), m, view, lights, materials, tables, out)
        expected = equation(P[k], N[k], V, m, lights, materials, tables)
        np.testing.assert_allclose(out, expected, rtol=1e-12, atol=1e-15)
        lit += not np.array_equal(out, tables.ambient[m])
    assert lit > 100  # most points are lit by some light: the test is not about ambient only


def test_phong_radiance_edge_cases():
    """n = 0 gives spec = 1 wherever N·L > 0 (0^0 = 1), none where N·L ≤ 0; a point light at
    the point itself contributes nothing; an attenuation denominator below 1 gives f = 1."""
    rng = np.random.default_rng(1)
    lights, materials, tables, view = random_setup(rng, 3)
    one = Lights(np.array([POINT], np.int8), np.array([[0.0, 0.0, 1.0]]), np.zeros((1, 3)),
                 np.array([[0.0, 0.0, 0.1]]), np.array([False]))
    out = np.empty(3)
    N = np.array([0.0, 0.0, 1.0])
    # the light 1 unit straight above: N·L = 1, d = 1, denominator 0.1 < 1 → f = 1
    phong_radiance((0.0, 0.0, 0.0), tuple(N), 0, view, one, materials, tables, out)   # material 0: n = 0
    np.testing.assert_allclose(out, tables.ambient[0] + tables.diffuse[0, 0] + tables.specular[0, 0],
                               rtol=1e-15)
    phong_radiance((0.0, 0.0, 0.0), tuple(-N), 0, view, one, materials, tables, out)  # facing away
    np.testing.assert_array_equal(out, tables.ambient[0])
    phong_radiance((0.0, 0.0, 1.0), tuple(N), 0, view, one, materials, tables, out)  # d = 0
    np.testing.assert_array_equal(out, tables.ambient[0])
    assert np.isfinite(out).all()


@pytest.mark.parametrize("n_channels", [3, 7])
def test_simd_row_pass_equals_phong_radiance_bit_for_bit(n_channels):
    """shade_row (the per-pixel passes) computes the same terms in the same order as
    phong_radiance: the results are bitwise equal."""
    rng = np.random.default_rng(3)
    lights, materials, tables, view = random_setup(rng, n_channels)
    k = 300
    P, N = random_points(rng, k)
    material = (np.arange(k) % 4).astype(np.int32)
    pt = np.zeros((POINT_FIELDS, k))
    pt[PX:PX + 3] = P.T
    pt[NX:NX + 3] = N.T
    pt[HAS_SPECULAR] = materials.has_specular[material]
    pt[BLINN] = materials.blinn[material]
    pt[SHININESS] = materials.shininess[material]
    idx = np.arange(k)[::-1].copy()  # rows written in another order than the points
    gh = np.empty((3, 3, k))
    acc = np.empty((k, n_channels))
    shade_row(pt, material, idx, k, view, lights, gh, tables, acc)
    out = np.empty(n_channels)
    for j in range(k):
        phong_radiance(tuple(P[j]), tuple(N[j]), material[j], view, lights, materials, tables, out)
        assert np.array_equal(acc[idx[j]], out), j


def test_no_light_is_ambient_only():
    """A scene without lights: the row pass reads no light factor (its scratch holds one row
    of garbage) and gives the ambient term."""
    rng = np.random.default_rng(5)
    _, materials, tables, view = random_setup(rng, 3)
    none = Lights(np.zeros(0, np.int8), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)),
                  np.zeros(0, np.bool_))
    tables = ChannelTables(tables.ambient, tables.diffuse[:, :0].copy(),
                           tables.specular[:, :0].copy(), tables.background)
    k = 16
    P, N = random_points(rng, k)
    pt = np.zeros((POINT_FIELDS, k))
    pt[PX:PX + 3] = P.T
    pt[NX:NX + 3] = N.T
    material = np.zeros(k, np.int32)
    gh = np.full((1, 3, k), np.nan)
    acc = np.empty((k, 3))
    shade_row(pt, material, np.arange(k), k, view, none, gh, tables, acc)
    np.testing.assert_array_equal(acc, np.broadcast_to(tables.ambient[0], (k, 3)))
