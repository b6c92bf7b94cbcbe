"""``engine.kernels.lighting``: the lighting equation at one point, against the equation
written out in numpy here, and the per-pixel SIMD passes against that one point function.

    I_c = A[m, c] + Σ_L V_L·f_L·s_L·(max(N·L, 0)·D[m, L, c] + spec_L·S[m, L, c])·T_L,c
    spec_L = max(V·R, 0)^n (Phong, R = 2N(N·L) − L) or max(N·H, 0)^n (Blinn), 0 where N·L ≤ 0
    f_L = min(1/(c1 + c2 d + c3 d²), 1), 1 for directional lights
    s_L = spot_L·lobe_L: the spot cone (smoothstep of the angle in degrees over the falloff)
          and the cosine lobe max(cos θ_l, 0) of area-light samples
    V_L = 0 where an opaque triangle lies between P's shadow-ray origin and the light,
    T_L,c = Π kt_c of the transmitting triangles between them (brute force over all
    triangles here, the BVH in the engine)
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine.kernels.lighting import (BLINN, DIRECTIONAL, FACE, FNX, HAS_SPECULAR, NX, OX, POINT,
                                     POINT_FIELDS, PX, SHININESS, SIGN, SPOT, Lights, Materials,
                                     SurfacePoint, View, directed_lights, phong_radiance,
                                     shade_row)
from engine.kernels.visibility import build_bvh, make_occluders, no_occluders
from engine.tables import channel_tables


def unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def make_lights(kind, position, direction, attenuation, constant, axis=None, cone=None,
                falloff=None, lobe=None, shadows=None):
    n = len(kind)
    z = np.zeros(n)
    return Lights(np.asarray(kind, np.int8), np.asarray(position, float).reshape(n, 3),
                  np.asarray(direction, float).reshape(n, 3), np.asarray(attenuation, float).reshape(n, 3),
                  np.asarray(constant, bool), np.zeros((n, 3)) if axis is None else np.asarray(axis, float),
                  z if cone is None else np.asarray(cone, float), z if falloff is None else np.asarray(falloff, float),
                  np.zeros(n, bool) if lobe is None else np.asarray(lobe, bool),
                  np.zeros(n, bool) if shadows is None else np.asarray(shadows, bool),
                  directed_lights(np.asarray(kind, np.int8), np.zeros(n, bool) if lobe is None
                                  else np.asarray(lobe, bool)))


def point_rows(P, N, material, materials):
    """The row pass's point rows (POINT_FIELDS, K) of points P, N (K, 3) of ``material`` (K,):
    their own facet (SIGN 1), no face to skip, the materials' specular fields."""
    pt = np.zeros((POINT_FIELDS, P.shape[0]))
    pt[PX:PX + 3] = P.T
    pt[NX:NX + 3] = N.T
    pt[SIGN] = 1.0
    pt[FACE] = -1.0
    pt[HAS_SPECULAR] = materials.has_specular[material]
    pt[BLINN] = materials.blinn[material]
    pt[SHININESS] = materials.shininess[material]
    return pt


def brute_visibility(O, L, t_max, triangles, kt_of_triangle, skip):
    """(V, T): 0 if an opaque triangle (kt row None) is hit at 0 < t < t_max, else 1 and the
    product of the transmitting triangles' kt."""
    T = 1.0
    for f, (a, b, c) in enumerate(triangles):
        if f == skip:
            continue
        e1, e2 = b - a, c - a
        p = np.cross(L, e2)
        det = e1 @ p
        if det == 0:
            continue
        s = O - a
        u = (s @ p) / det
        q = np.cross(s, e1)
        v = (L @ q) / det
        t = (e2 @ q) / det
        if u < 0 or u > 1 or v < 0 or u + v > 1 or not 0 < t < t_max:
            continue
        if kt_of_triangle[f] is None:
            return 0.0, 1.0
        T = T * kt_of_triangle[f]
    return 1.0, T


def spot_factor(cos_angle, cone, falloff):
    angle = math.degrees(math.acos(min(max(cos_angle, -1.0), 1.0)))
    if angle >= cone:
        return 0.0
    if angle <= cone - falloff:
        return 1.0
    t = (cone - angle) / falloff
    return t * t * (3 - 2 * t)


def equation(P, N, V, m, lights, materials, tables, O=None, triangles=(), kt_of_triangle=(), skip=-1):
    """The equation of the module docstring, term by term, in plain numpy."""
    I = tables.ambient[m].copy()
    O = P if O is None else O
    for li in range(lights.kind.shape[0]):
        if lights.kind[li] != DIRECTIONAL:
            to_light = lights.position[li] - P
            d = np.linalg.norm(to_light)
            L = to_light / d
            c1, c2, c3 = lights.attenuation[li]
            f = 1.0 if lights.constant[li] else min(1.0 / max(c1 + c2 * d + c3 * d * d, 1e-300), 1.0)
        else:
            L, f = lights.direction[li], 1.0
        c = -(lights.axis[li] @ L)
        if lights.kind[li] == SPOT:
            f *= spot_factor(c, lights.cone[li], lights.falloff[li])
        if lights.lobe[li]:
            f *= max(c, 0.0)
        n_dot_l = float(N @ L)
        if n_dot_l <= 0.0 or f == 0.0:
            continue
        spec = 0.0
        if materials.has_specular[m]:
            if materials.blinn[m]:
                H = L + V
                x = float(N @ H) / np.linalg.norm(H)
            else:
                x = float(V @ (2.0 * N * n_dot_l - L))
            spec = min(max(x, 0.0), 1.0) ** materials.shininess[m]
        T = 1.0
        if lights.shadows[li]:
            if lights.kind[li] == DIRECTIONAL:
                Ls, t_max = L, np.inf
            else:
                to = lights.position[li] - O
                Ls, t_max = to / np.linalg.norm(to), np.linalg.norm(to)
            vis, T = brute_visibility(O, Ls, t_max, triangles, kt_of_triangle, skip)
            if vis == 0.0:
                continue
        I = I + (f * n_dot_l * tables.diffuse[m, li] + f * spec * tables.specular[m, li]) * T
    return I


def random_setup(rng, n_channels, perspective=True, shadows=False):
    n_materials = 4
    lights = make_lights(
        kind=[POINT, DIRECTIONAL, POINT, SPOT, POINT, SPOT],
        position=[[2.0, 3.0, 4.0], [0, 0, 0], [-3.0, 1.0, 2.0], [0.5, 3.0, 0.5], [1.0, 2.5, -1.0],
                  [-1.0, -2.0, 3.0]],
        direction=[[0, 0, 0], unit([0.3, 1.0, 0.5]), [0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]],
        attenuation=[[1.0, 0.1, 0.05], [1.0, 0.0, 0.0], [0.5, 0.0, 0.0], [1.0, 0.2, 0.0],
                     [0.2, 0.0, 0.3], [1.0, 0.0, 0.0]],
        constant=[False, True, True, False, False, True],
        axis=[[0, 0, 0], [0, 0, 0], [0, 0, 0], unit([-0.1, -1.0, -0.1]), unit([0.2, -1.0, 0.3]),
              unit([0.3, 0.6, -1.0])],
        cone=[0, 0, 0, 35.0, 0, 50.0], falloff=[0, 0, 0, 12.0, 0, 0.0],
        lobe=[False, False, False, False, True, False],
        shadows=[shadows, shadows, False, shadows, shadows, shadows])
    n_lights = lights.kind.shape[0]
    materials = Materials(shininess=np.array([0.0, 1.0, 32.0, 13.7]),
                          blinn=np.array([False, True, False, True]),
                          has_specular=np.array([True, True, True, False]))
    tables = channel_tables(rng.uniform(0.0, 0.1, (n_materials, n_channels)),
                            rng.uniform(0.0, 1.0, (n_materials, n_lights, n_channels)),
                            rng.uniform(0.0, 1.0, (n_materials, n_lights, n_channels)),
                            np.zeros(n_channels))
    eye = np.array([0.5, 1.0, 6.0])
    view = View(eye, unit([0.0, 0.2, 1.0]), perspective)
    return lights, materials, tables, view


def random_occluders(rng, n_channels, filters=False, n=40):
    """Small triangles scattered around the points: some shadow rays meet them. With
    ``filters``, a third of them transmit (kt of one of two materials)."""
    centres = rng.uniform(-2.0, 2.0, (n, 3)) + np.array([0.0, 1.2, 0.0])
    corners = centres[:, None, :] + rng.normal(scale=0.5, size=(n, 3, 3))
    positions = corners.reshape(-1, 3)
    faces = np.arange(3 * n).reshape(n, 3)
    bvh = build_bvh(positions, faces)
    if not filters:
        return make_occluders(bvh, faces, epsilon=1e-9, channels=n_channels), list(corners), [None] * n
    kt = rng.uniform(0.2, 0.9, (2, n_channels))
    face_filter = np.where(np.arange(n) % 3 == 0, np.arange(n) % 2, -1)
    occ = make_occluders(bvh, faces, face_filter, kt, 1e-9, n_channels)
    return occ, list(corners), [kt[face_filter[f]] if face_filter[f] >= 0 else None for f in range(n)]


def random_points(rng, k):
    P = rng.uniform(-1.0, 1.0, (k, 3))
    N = rng.normal(size=(k, 3))
    N /= np.linalg.norm(N, axis=1)[:, None]
    return P, N


def surface(P, N, m, O=None, face=-1, vertex=-1, facet=None):
    return SurfacePoint(np.ascontiguousarray(P), np.ascontiguousarray(N), np.int32(m),
                        np.ascontiguousarray(P if O is None else O),
                        np.zeros(3) if facet is None else np.ascontiguousarray(facet),
                        np.int64(face), np.int64(vertex))


@pytest.mark.parametrize("n_channels", [3, 7])
@pytest.mark.parametrize("perspective", [True, False])
def test_phong_radiance_is_the_equation(n_channels, perspective):
    rng = np.random.default_rng(7)
    lights, materials, tables, view = random_setup(rng, n_channels, perspective)
    P, N = random_points(rng, 400)
    out = np.empty(n_channels)
    lit = 0
    none = no_occluders(n_channels)
    for k in range(P.shape[0]):
        m = k % 4
        V = unit(view.eye - P[k]) if perspective else view.direction
        phong_radiance(surface(P[k], N[k], m), view, lights, materials, tables, none, out, None)
        expected = equation(P[k], N[k], V, m, lights, materials, tables)
        np.testing.assert_allclose(out, expected, rtol=1e-12, atol=1e-15)
        lit += not np.array_equal(out, tables.ambient[m])
    assert lit > 100  # most points are lit by some light: the test is not about ambient only


@pytest.mark.parametrize("n_channels, filters", [(3, False), (7, False), (7, True)])
def test_phong_radiance_with_shadows_is_the_equation(n_channels, filters):
    """V_L (and T_L with transmitting triangles) from the BVH equals brute force over every
    triangle; the lights' spot cones and lobe are in the mix."""
    rng = np.random.default_rng(11)
    lights, materials, tables, view = random_setup(rng, n_channels, shadows=True)
    occ, triangles, kts = random_occluders(rng, n_channels, filters)
    P, N = random_points(rng, 300)
    out = np.empty(n_channels)
    free = np.empty(n_channels)
    shadowed = 0
    for k in range(P.shape[0]):
        m = k % 4
        V = unit(view.eye - P[k])
        phong_radiance(surface(P[k], N[k], m), view, lights, materials, tables, occ, out,
                       occ.kt if filters else None)
        expected = equation(P[k], N[k], V, m, lights, materials, tables, None, triangles, kts)
        np.testing.assert_allclose(out, expected, rtol=1e-12, atol=1e-15)
        phong_radiance(surface(P[k], N[k], m), view, lights, materials, tables,
                       no_occluders(n_channels), free, None)
        shadowed += not np.allclose(out, free)
    assert shadowed > 30


def test_phong_radiance_edge_cases():
    """n = 0 gives spec = 1 wherever N·L > 0 (0^0 = 1), none where N·L ≤ 0; a point light at
    the point itself contributes nothing; an attenuation denominator below 1 gives f = 1."""
    rng = np.random.default_rng(1)
    _, materials, tables, view = random_setup(rng, 3)
    one = make_lights([POINT], [[0.0, 0.0, 1.0]], [[0.0, 0.0, 0.0]], [[0.0, 0.0, 0.1]], [False])
    tables = channel_tables(tables.ambient, tables.diffuse[:, :1].copy(), tables.specular[:, :1].copy(),
                            tables.background)
    out = np.empty(3)
    N = np.array([0.0, 0.0, 1.0])
    none = no_occluders(3)
    # the light 1 unit straight above: N·L = 1, d = 1, denominator 0.1 < 1 → f = 1
    phong_radiance(surface(np.zeros(3), N, 0), view, one, materials, tables, none, out, None)  # n = 0
    np.testing.assert_allclose(out, tables.ambient[0] + tables.diffuse[0, 0] + tables.specular[0, 0],
                               rtol=1e-15)
    phong_radiance(surface(np.zeros(3), -N, 0), view, one, materials, tables, none, out, None)  # away
    np.testing.assert_array_equal(out, tables.ambient[0])
    phong_radiance(surface(np.array([0.0, 0.0, 1.0]), N, 0), view, one, materials, tables, none, out,
                   None)
    np.testing.assert_array_equal(out, tables.ambient[0])   # d = 0
    assert np.isfinite(out).all()


def test_spot_edge_and_smoothstep():
    """s_L of a spot light: 1 inside cone − falloff, 0 from the cone on, smoothstep of the
    angle (degrees) in between; a hard edge (falloff 0) switches at the cone."""
    rng = np.random.default_rng(2)
    _, materials, tables, view = random_setup(rng, 3)
    mats = Materials(np.array([1.0]), np.array([False]), np.array([False]))
    tab = channel_tables(np.zeros((1, 3)), np.ones((1, 1, 3)), np.zeros((1, 1, 3)), np.zeros(3))
    out = np.empty(3)
    for cone, falloff in [(30.0, 10.0), (30.0, 0.0), (60.0, 60.0)]:
        spot = make_lights([SPOT], [[0.0, 0.0, 0.0]], [[0, 0, 0]], [[1.0, 0.0, 0.0]], [True],
                           axis=[[0.0, 0.0, -1.0]], cone=[cone], falloff=[falloff])
        for angle in np.linspace(0.0, 70.0, 141):
            a = math.radians(angle)
            P = np.array([math.sin(a), 0.0, -math.cos(a)])
            phong_radiance(surface(P, -P, 0), view, spot, mats, tab, no_occluders(3), out, None)
            expected = spot_factor(math.cos(a), cone, falloff) if abs(angle - cone) > 1e-9 else 0.0
            assert out[1] == pytest.approx(expected, abs=1e-12), (cone, falloff, angle)


@pytest.mark.parametrize("n_channels, shadows, filters", [(3, False, False), (7, False, False),
                                                          (3, True, False), (7, True, False),
                                                          (3, True, True), (7, True, True)])
def test_simd_row_pass_equals_phong_radiance_bit_for_bit(n_channels, shadows, filters):
    """shade_row (the per-pixel passes) computes the same terms in the same order as
    phong_radiance, shadow rays and filters included: the results are bitwise equal."""
    rng = np.random.default_rng(3)
    lights, materials, tables, view = random_setup(rng, n_channels, shadows=shadows)
    if shadows:
        occ, _, _ = random_occluders(rng, n_channels, filters)
        if filters:
            tables = tables._replace(transmit=occ.kt)
    else:
        occ = no_occluders(n_channels)
    k = 300
    P, N = random_points(rng, k)
    O = P + 1e-3 * N
    F = N + rng.normal(scale=0.3, size=(k, 3))    # a facet near the shading normal
    F /= np.linalg.norm(F, axis=1)[:, None]
    side = np.where(rng.random(k) < 0.3, -1.0, 1.0)
    faces = rng.integers(-1, 40, k)
    # the Gouraud vertices' shadow rays skip the faces of a vertex (shade_points)
    vertex = rng.integers(-1, int(occ.faces.max()) + 1 if occ.faces.size else 1, k)
    material = (np.arange(k) % 4).astype(np.int32)
    pt = np.zeros((POINT_FIELDS, k))
    pt[PX:PX + 3] = P.T
    pt[NX:NX + 3] = N.T
    pt[OX:OX + 3] = O.T
    pt[FNX:FNX + 3] = (side[:, None] * F).T   # the face normal, turned back by the side
    pt[SIGN] = side
    pt[FACE] = faces
    pt[HAS_SPECULAR] = materials.has_specular[material]
    pt[BLINN] = materials.blinn[material]
    pt[SHININESS] = materials.shininess[material]
    idx = np.arange(k)[::-1].copy()  # rows written in another order than the points
    n_lights = lights.kind.shape[0]
    gh = np.empty((n_lights, 3, k))
    acc = np.empty((k, n_channels))
    kt = tables.transmit if filters else None  # what a render passes (rendering.transmittances)
    shade_row(pt, material, idx, k, view, lights, occ, gh, tables, acc, None,
              np.empty((0, 2, 3, n_channels)), kt, vertex)  # untextured: no texturing
    out = np.empty(n_channels)
    for j in range(k):
        phong_radiance(surface(P[j], N[j], material[j], O[j], faces[j], vertex[j], facet=F[j]),
                       view, lights, materials, tables, occ, out, kt)
        assert np.array_equal(acc[idx[j]], out), j


@pytest.mark.parametrize("shininess", [[0.0, 1.0, 255.0, 128.0],    # the SIMD powers
                                       [0.0, 256.0, 7.0, 13.7]])  # some n not: the scalar loop
def test_row_pass_specular_powers_equal_phong_radiance_bit_for_bit(shininess):
    """light_factors raises the specular cosines to whole exponents up to 255 in a SIMD loop
    (small_powers) and to any other in specular_power's scalar loop; both give phong_radiance's
    bits, clamped cosines (0) and points seen along their normal included."""
    rng = np.random.default_rng(11)
    lights, _, tables, view = random_setup(rng, 3)
    materials = Materials(shininess=np.array(shininess), blinn=np.array([False, True, True, False]),
                          has_specular=np.ones(4, dtype=np.bool_))
    k = 240
    P, N = random_points(rng, k)
    P[:20] = P[0]
    N[:20] = unit(view.eye - P[0])  # N = V
    material = (np.arange(k) % 4).astype(np.int32)
    pt = point_rows(P, N, material, materials)
    gh = np.empty((lights.kind.shape[0], 3, k))
    acc = np.empty((k, 3))
    shade_row(pt, material, np.arange(k), k, view, lights, no_occluders(3), gh, tables, acc,
              None, np.empty((0, 2, 3, 3)), None, np.empty(0, np.int64))
    out = np.empty(3)
    for j in range(k):
        phong_radiance(surface(P[j], N[j], material[j]), view, lights, materials, tables,
                       no_occluders(3), out, None)
        assert np.array_equal(acc[j], out), j


def test_point_lights_shade_the_same_without_the_spot_and_area_code():
    """Lights.directed None (no spot light or area sample: light_factors' spot and area
    loops pruned before typing) and True give the row pass the same bits for point and
    directional lights, and both phong_radiance's; directed_lights tells the two apart."""
    rng = np.random.default_rng(23)
    lights, materials, tables, view = random_setup(rng, 3)
    assert lights.directed is True
    keep = (lights.kind != SPOT) & ~lights.lobe  # the point and directional lights
    plain = lights._replace(directed=None, **{
        name: np.ascontiguousarray(value[keep]) for name, value in lights._asdict().items()
        if name != "directed"})
    assert directed_lights(plain.kind, plain.lobe) is None
    tables = channel_tables(tables.ambient, np.ascontiguousarray(tables.diffuse[:, keep]),
                            np.ascontiguousarray(tables.specular[:, keep]), tables.background)
    k = 200
    P, N = random_points(rng, k)
    material = (np.arange(k) % 4).astype(np.int32)
    pt = point_rows(P, N, material, materials)
    results = []
    for directed in (None, True):
        gh = np.empty((plain.kind.shape[0], 3, k))
        acc = np.empty((k, 3))
        shade_row(pt.copy(), material, np.arange(k), k, view, plain._replace(directed=directed),
                  no_occluders(3), gh, tables, acc, None, np.empty((0, 2, 3, 3)), None,
                  np.empty(0, np.int64))
        results.append(acc)
    assert np.array_equal(results[0], results[1])
    out = np.empty(3)
    for j in range(k):
        phong_radiance(surface(P[j], N[j], material[j]), view, plain, materials, tables,
                       no_occluders(3), out, None)
        assert np.array_equal(results[0][j], out), j


def test_no_light_is_ambient_only():
    """A scene without lights: the row pass reads no light factor (its scratch holds one row
    of garbage) and gives the ambient term."""
    rng = np.random.default_rng(5)
    _, materials, tables, view = random_setup(rng, 3)
    none = make_lights(np.zeros(0, np.int8), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)),
                       np.zeros(0, np.bool_))
    tables = channel_tables(tables.ambient, tables.diffuse[:, :0].copy(),
                            tables.specular[:, :0].copy(), tables.background)
    k = 16
    P, N = random_points(rng, k)
    pt = np.zeros((POINT_FIELDS, k))
    pt[PX:PX + 3] = P.T
    pt[NX:NX + 3] = N.T
    material = np.zeros(k, np.int32)
    gh = np.full((1, 3, k), np.nan)
    acc = np.empty((k, 3))
    shade_row(pt, material, np.arange(k), k, view, none, no_occluders(3), gh, tables, acc,
              None, np.empty((0, 2, 3, 3)), None, np.empty(0, np.int64))
    np.testing.assert_array_equal(acc, np.broadcast_to(tables.ambient[0], (k, 3)))
