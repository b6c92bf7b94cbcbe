"""The Phong lighting equation: one scalar statement of it, and the SIMD passes built from the
same pieces.

For a surface point P with unit normal N, unit view vector V (towards the viewer) and
material m, at every channel c of the render,

    I_c = k_a·I_a  +  Σ_L  V_L · f_L · s_L · I_L · ( k_d · max(N·L, 0)  +  k_s · spec_L )
    spec_L = max(V·R, 0)^n,  R = 2N(N·L) − L           (Phong)
          or max(N·H, 0)^n,  H = (L + V) / |L + V|     (Blinn-Phong)
    f_L    = min(1 / (c1 + c2·d + c3·d²), 1)           (1 for directional lights)
    s_L    = spot_L · lobe_L                           (1 for point and directional lights)
    spot_L = 1 inside cone − falloff, 0 outside cone, smoothstep of the angle (degrees) between
    lobe_L = max(cos θ_l, 0)                           (area-light samples)
    V_L    = 1 if no opaque surface lies between P and the light, else 0 (lights with shadows)

with L the unit vector from P to light L at distance d, θ_l (and the spot angle) the angle
between the light's axis and the direction from the light to P, and spec_L = 0 wherever
N·L ≤ 0 (as in OpenGL's lighting model). Transmitting surfaces between P and the light
multiply the light by their kt(λ) instead of blocking it (V_L = 1, the light's terms times
T_L,c = Π kt_c, a textured kt taken where the ray crosses it; only in renders whose channels
are samples, docs/design.md, "Transmission").
The products of spectra are taken ahead of time, per material m and light L, by
:mod:`engine.tables` (``A = k_a ⊙ I_a``, ``D = k_d ⊙ I_L``, ``S = k_s ⊙ I_L``, on the render's
channels), so per point the equation is

    I_c = A[m, c] + Σ_L  g_L · D[m, L, c] + h_L · S[m, L, c],
    g_L = V_L · f_L · s_L · max(N·L, 0),   h_L = V_L · f_L · s_L · spec_L.

:func:`phong_radiance` is that equation for one point, written term by term; it shades the
flat faces and Gouraud vertices, and tests check the per-pixel passes against it. The
per-pixel passes (:func:`view_vectors`, :func:`light_factors`, :func:`shadow_factors`,
:func:`combine_terms`) compute the same terms for a row of points at once, in loops LLVM turns
into SIMD code (the shadow rays in a scalar loop); they call the same pieces
(:func:`light_vector`, :func:`attenuation`, :func:`emission`, :func:`specular_cosine`,
:func:`specular_power`, :func:`engine.kernels.visibility.shadow_ray`), so both give
bitwise-equal results (docs/design.md, "Kernels").

Edge conventions (all finite, no NaN; each is a case in tests/test_extreme.py): ``x^0 = 1``
for x ≥ 0, 0^0 included, so shininess 0 gives spec = 1 wherever N·L > 0 — also where V·R ≤ 0
or H is undefined — and spec = 0 wherever N·L ≤ 0; ``x^n`` is exactly 1 at x = 1 for any n and
underflows to 0 for huge n (1e6), never NaN; a Blinn half-vector of zero length (light
exactly opposite the viewer) gives spec = 0 for n > 0; a point light at distance 0 from the
point contributes nothing (its direction is undefined); an attenuation denominator of 0, or
below 1, gives f = 1 (the clamp), never ∞.

Bundles (namedtuples of arrays, so that a kernel takes a few named arguments):
:class:`Lights`, :class:`Materials`, :class:`View`, :class:`SurfacePoint`, the channel tables
:class:`engine.tables.ChannelTables` (``tables`` below: A, D, S and the background) and the
shadow-ray occluders :class:`engine.kernels.visibility.Occluders`.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from .visibility import (STACK, filter_transmittance, filtered_towards, hit_scratch, occluded_towards,
                         ray_origin, shadow_ray)

POINT, DIRECTIONAL, SPOT = 0, 1, 2

Lights = namedtuple("Lights", "kind position direction attenuation constant axis cone falloff "
                              "lobe shadows directed")
Lights.__doc__ = """The kernels' lights, L of them (an area light is K point-light entries,
:mod:`engine.lights`): ``kind`` (L,) int8 (POINT, DIRECTIONAL, SPOT); ``position`` (L, 3)
world position of point and spot lights; ``direction`` (L, 3) unit vector *towards* a
directional light (the opposite of the way its light travels); ``attenuation`` (L, 3) c1, c2,
c3; ``constant`` (L,) bool, True where f_L does not depend on distance (it is then folded into
the tables, and the kernels use f_L = 1); ``axis`` (L, 3) unit vector the light travels
along (a spot light's axis, an area sample's emitting normal); ``cone``, ``falloff`` (L,)
degrees (spot lights); ``lobe`` (L,) bool, a cosine lobe max(cos θ_l, 0) about the axis
(area samples); ``shadows`` (L,) bool, shadow rays are traced for the light; ``directed``
None when no light is a spot light or an area sample (:func:`directed_lights`), else True:
the kernels are then compiled without the spot and area-sample code of
:func:`light_factors` (a None argument's branch is pruned before typing), another
specialisation than the one that has it."""


def directed_lights(kind, lobe) -> bool | None:
    """``Lights.directed`` of lights ``kind`` (L,) and ``lobe`` (L,): True if some light is a
    spot light or an area sample (it has an emission factor), else None."""
    return True if bool(np.any(kind == SPOT)) or bool(np.any(lobe)) else None

SurfacePoint = namedtuple("SurfacePoint", "position normal material origin facet face vertex")
SurfacePoint.__doc__ = """A point to shade: ``position`` P and unit ``normal`` N (3,) float64,
N already turned towards the viewer; ``material`` m; ``origin`` (3,) where its shadow rays
start at the shadow terminator (:func:`engine.kernels.visibility.shadow_origin`) and
``facet`` (3,) its face's normal turned to the side shaded, or 0 (always start from
``origin``; :func:`engine.kernels.visibility.ray_origin`); ``face`` the face it lies on, or
``vertex`` the Gouraud vertex it is (−1: none), which its shadow rays skip."""

Materials = namedtuple("Materials", "shininess blinn has_specular")
Materials.__doc__ = """Per material, M of them: ``shininess`` (M,) float64 Phong exponent n;
``blinn`` (M,) bool, Blinn-Phong's N·H instead of Phong's V·R; ``has_specular`` (M,) bool,
any k_s > 0 (no specular work otherwise)."""

View = namedtuple("View", "eye direction perspective")
View.__doc__ = """The viewer: ``eye`` (3,) world position; ``direction`` (3,) unit vector from
the surface towards an orthographic camera; ``perspective`` bool (V = unit(eye − P) when True,
V = direction otherwise)."""

_TINY = 1e-300


# --- the pieces ------------------------------------------------------------------------------

@njit(cache=True, error_model="numpy", inline="always")
def light_vector(kind, qx, qy, qz, px, py, pz):
    """Unit L from P towards the light, its distance d and whether it reaches P:
    ``(Lx, Ly, Lz, d, reach)``. For a point (or spot) light at Q, L = (Q − P)/|Q − P| (reach
    False at d ≤ 1e-12: no direction); for a directional light (qx, qy, qz) is L itself and
    d = 0."""
    if kind != DIRECTIONAL:
        lx = qx - px
        ly = qy - py
        lz = qz - pz
        d = math.sqrt(lx * lx + ly * ly + lz * lz)
        reach = d > 1e-12
        inv_d = 1.0 / d
        return lx * inv_d, ly * inv_d, lz * inv_d, d, reach
    return qx, qy, qz, 0.0, True


@njit(cache=True, error_model="numpy", inline="always")
def attenuation(c1, c2, c3, d):
    """f_L = min(1 / (c1 + c2·d + c3·d²), 1): 1 where the denominator is ≤ 1 (0 included)."""
    denom = c1 + c2 * d + c3 * d * d
    return 1.0 if denom <= 1.0 else 1.0 / denom


@njit(cache=True, error_model="numpy", inline="always")
def emission(spot, lobe, ax, ay, az, cone, falloff, cos_outer, cos_inner, lx, ly, lz):
    """s_L = spot_L · lobe_L for the unit L from P to the light; (ax, ay, az) the light's axis.

    With c = cos of the angle between the axis and the way from the light to P (c = −axis·L):
    spot_L is 0 where c ≤ cos(cone), 1 where c ≥ cos(cone − falloff) and in between the
    smoothstep t²(3 − 2t) of t = (cone − angle)/falloff, the angle in degrees (1 at
    cone − falloff, 0 at cone); lobe_L = max(c, 0). A factor not asked for is 1. The angle
    (an acos, a call) is computed only inside the falloff band, the only place it is read.
    A NaN c reads the band's smoothstep of a NaN t clamped by min/max, as before."""
    c = -(ax * lx + ay * ly + az * lz)
    s = 1.0
    if spot:
        if c <= cos_outer:
            s = 0.0
        elif c >= cos_inner:
            s = 1.0
        else:
            angle = math.degrees(math.acos(min(max(c, -1.0), 1.0)))
            t = (cone - angle) / falloff if falloff > 0.0 else 1.0
            t = min(max(t, 0.0), 1.0)
            s = t * t * (3.0 - 2.0 * t)
    if lobe:
        s = s * max(c, 0.0)
    return s


@njit(cache=True, error_model="numpy", inline="always")
def specular_cosine(nx, ny, nz, lx, ly, lz, vx, vy, vz, n_dot_l, blinn):
    """The base of spec_L, clamped to [0, 1]: V·R with R = 2N(N·L) − L (Phong) or N·H with
    H = (L + V)/|L + V| (Blinn; 0 where |L + V| ≤ 1e-12). Both are computed and one is
    selected, so that a loop over points has no branch (SIMD)."""
    hx = lx + vx
    hy = ly + vy
    hz = lz + vz
    hn = math.sqrt(hx * hx + hy * hy + hz * hz)
    x_blinn = (nx * hx + ny * hy + nz * hz) / hn if hn > 1e-12 else 0.0
    x_phong = (vx * (2.0 * n_dot_l * nx - lx) + vy * (2.0 * n_dot_l * ny - ly)
               + vz * (2.0 * n_dot_l * nz - lz))
    x = x_blinn if blinn else x_phong
    x = 0.0 if x < 0.0 else x  # min(max(x, 0), 1) as selects (NaN stays NaN, as with min/max)
    return 1.0 if x > 1.0 else x


@njit(cache=True, error_model="numpy", inline="always")
def specular_power(x, n):
    """x^n for 0 ≤ x ≤ 1 and n ≥ 0, with x^0 = 1 (0^0 included) and 1^n = 1.

    By repeated squaring for a whole n up to 4096 (at most 24 products, relative error below
    n·2⁻⁵² like exp(n·ln x), and several times faster than the two libm calls), else
    exp(n·ln x). 0 at x = 0 for n > 0; underflows to 0, never NaN."""
    if n == 0.0 or x >= 1.0:
        return 1.0
    if x <= 0.0:
        return 0.0
    if n <= 4096.0 and n == math.floor(n):
        k = int(n)
        r = 1.0
        b = x
        while k > 0:
            if k & 1:
                r *= b
            b *= b
            k >>= 1
        return r
    return math.exp(n * math.log(x))


@njit(cache=True, error_model="numpy", inline="always")
def view_vector(view, px, py, pz):
    """Unit V from P towards the viewer: unit(eye − P) for a perspective camera (the view
    direction where P is at the eye), the constant view direction for an orthographic one."""
    dx, dy, dz = view.direction[0], view.direction[1], view.direction[2]
    if not view.perspective:
        return dx, dy, dz
    vx = view.eye[0] - px
    vy = view.eye[1] - py
    vz = view.eye[2] - pz
    vn = math.sqrt(vx * vx + vy * vy + vz * vz)
    ok = vn > _TINY
    inv = 1.0 / vn
    return (vx * inv if ok else dx), (vy * inv if ok else dy), (vz * inv if ok else dz)


@njit(cache=True, error_model="numpy", inline="always")
def light_source(lights, li):
    """``(kind, qx, qy, qz, c1, c2, c3, attenuate)`` of light li: its position (point, spot)
    or the unit vector towards it (directional), and whether f_L varies with distance."""
    kind = lights.kind[li]
    if kind != DIRECTIONAL:
        q = lights.position[li]
    else:
        q = lights.direction[li]
    a = lights.attenuation[li]
    attenuate = kind != DIRECTIONAL and not lights.constant[li]
    return kind, q[0], q[1], q[2], a[0], a[1], a[2], attenuate


@njit(cache=True, error_model="numpy", inline="always")
def light_emitter(lights, li):
    """``(directed, spot, lobe, ax, ay, az, cone, falloff, cos_outer, cos_inner)`` of light li:
    the arguments of :func:`emission`, and whether it has a factor to compute (``directed``)."""
    spot = lights.kind[li] == SPOT
    lobe = lights.lobe[li]
    a = lights.axis[li]
    cone = lights.cone[li]
    falloff = lights.falloff[li]
    cos_outer = math.cos(math.radians(cone))
    cos_inner = math.cos(math.radians(cone - falloff))
    return spot or lobe, spot, lobe, a[0], a[1], a[2], cone, falloff, cos_outer, cos_inner


@njit(cache=True, error_model="numpy")
def shadow_light_rows(lights):
    """(S, 4) float64, one row per light with shadows: 1.0 for a directional light (then the
    unit vector towards it), 0.0 for the others (then its position), as
    :func:`~engine.kernels.visibility.lights_above_facet` takes them. (0, 4): no light casts
    shadows."""
    n = 0
    for li in range(lights.kind.shape[0]):
        n += 1 if lights.shadows[li] else 0
    rows = np.empty((n, 4))
    s = 0
    for li in range(lights.kind.shape[0]):
        if lights.shadows[li]:
            kind, qx, qy, qz, _, _, _, _ = light_source(lights, li)
            rows[s, 0] = 1.0 if kind == DIRECTIONAL else 0.0
            rows[s, 1] = qx
            rows[s, 2] = qy
            rows[s, 3] = qz
            s += 1
    return rows


@njit(cache=True, error_model="numpy", inline="always")
def shadow_scratch(occluders, n_channels):
    """Scratch of the shadow rays: the traversal stack, the recorded filter hits
    (:func:`~engine.kernels.visibility.hit_scratch`) and the transmittance T (C,) (empty where
    the scene has no transmitting surface)."""
    filters = occluders.face_filter.shape[0] > 0
    hit_t, hit_m = hit_scratch(occluders, n_channels)
    return (np.empty(STACK, dtype=np.int64), hit_t, hit_m, np.empty(n_channels if filters else 0))


# --- the equation at one point ------------------------------------------------------------

@njit(cache=True, error_model="numpy")
def phong_radiance(surface, view, lights, materials, tables, occluders, out, kt):
    """I_c of the module docstring at one point (a :class:`SurfacePoint`), for every channel c:
    writes ``out`` (C,). Shadow rays are traced against ``occluders`` for the lights with
    shadows. ``kt`` (M, C) the materials' transmittances, or None in a render without
    transmitting materials: then no shadow ray meets a filter, and the filters' code is left
    out of the compiled function (:func:`engine.kernels.shading.shade_pixels`)."""
    P = surface.position
    N = surface.normal
    m = surface.material
    O = surface.origin
    F = surface.facet
    eps = occluders.epsilon
    A = tables.ambient
    D = tables.diffuse
    S = tables.specular
    n = materials.shininess[m]
    blinn = materials.blinn[m]
    specular = materials.has_specular[m]
    n_channels = out.shape[0]
    for c in range(n_channels):
        out[c] = A[m, c]                                        # k_a·I_a
    vx, vy, vz = view_vector(view, P[0], P[1], P[2])            # V
    stack, hit_t, hit_m, T = shadow_scratch(occluders, n_channels)
    for li in range(lights.kind.shape[0]):
        kind, qx, qy, qz, c1, c2, c3, attenuate = light_source(lights, li)
        directed, spot, lobe, ax, ay, az, cone, falloff, cos_outer, cos_inner = light_emitter(lights, li)
        lx, ly, lz, d, reach = light_vector(kind, qx, qy, qz, P[0], P[1], P[2])   # L, d
        f_L = attenuation(c1, c2, c3, d) if attenuate else 1.0
        if directed:                                            # f_L·s_L
            f_L = f_L * emission(spot, lobe, ax, ay, az, cone, falloff, cos_outer, cos_inner,
                                 lx, ly, lz)
        n_dot_l = N[0] * lx + N[1] * ly + N[2] * lz
        lit = reach and n_dot_l > 0.0
        g_L = f_L * n_dot_l if lit else 0.0                     # f_L·s_L·max(N·L, 0)
        h_L = 0.0
        if lit and specular:
            x = specular_cosine(N[0], N[1], N[2], lx, ly, lz, vx, vy, vz, n_dot_l, blinn)
            h_L = f_L * specular_power(x, n)                    # f_L·s_L·spec_L
        filtered = False
        if lights.shadows[li] and (g_L > 0.0 or h_L > 0.0):
            ox, oy, oz = ray_origin(P[0], P[1], P[2], O[0], O[1], O[2], F[0], F[1], F[2], eps,
                                    lx, ly, lz)
            hits = shadow_ray(occluders, kind == DIRECTIONAL, qx, qy, qz, ox, oy, oz,
                              surface.face, surface.vertex, stack, hit_t, hit_m)
            V_L = 0.0 if hits < 0 else 1.0                      # V_L
            g_L = g_L * V_L
            h_L = h_L * V_L
            if kt is not None and hits > 0:                     # T_L = Π kt of the filters
                filter_transmittance(occluders, hit_m, hit_t, hits, T)
                filtered = True
        if filtered:
            for c in range(n_channels):
                out[c] += g_L * D[m, li, c] * T[c]
            if h_L > 0.0:
                for c in range(n_channels):
                    out[c] += h_L * S[m, li, c] * T[c]
            continue
        if n_channels == 3:
            for c in range(3):
                out[c] += g_L * D[m, li, c]                     # + f_L·I_L·k_d·max(N·L, 0)
        elif g_L != 0.0:
            for c in range(n_channels):
                out[c] += g_L * D[m, li, c]
        if h_L > 0.0:
            for c in range(n_channels):
                out[c] += h_L * S[m, li, c]                     # + f_L·I_L·k_s·spec_L


# --- the same terms over a row of points (SIMD passes) ---------------------------------------
# Points are stored as a structure of arrays: rows of the scratch array `pt` (fields × points).
(PX, PY, PZ, NX, NY, NZ, VX, VY, VZ, FNX, FNY, FNZ, SIGN, HAS_SPECULAR, BLINN,
 SHININESS, OX, OY, OZ, FACE) = range(20)
POINT_FIELDS = 20
"""Rows of ``pt``: P, N, V, the face normal, the side (±1), the material's fields, the shadow
rays' origin O and the face (as a float64: exact below 2⁵³)."""


@njit(cache=True, error_model="numpy")
def view_vectors(pt, k_end, view):
    """Rows V of ``pt`` for points [0, k_end) (:func:`view_vector`)."""
    for k in range(k_end):
        pt[VX, k], pt[VY, k], pt[VZ, k] = view_vector(view, pt[PX, k], pt[PY, k], pt[PZ, k])


@njit(cache=True, error_model="numpy", inline="always")
def _diffuse_factor(pt, k, kind, qx, qy, qz, c1, c2, c3, attenuate, directed, spot, lobe, ax, ay,
                    az, cone, falloff, cos_outer, cos_inner):
    """``(Lx, Ly, Lz, f_L·s_L, N·L, lit)`` of point k of ``pt`` for a light given by
    :func:`light_source` and :func:`light_emitter`; lit: the light reaches P and N·L > 0."""
    lx, ly, lz, d, reach = light_vector(kind, qx, qy, qz, pt[PX, k], pt[PY, k], pt[PZ, k])
    f_L = attenuation(c1, c2, c3, d) if attenuate else 1.0
    if directed:
        f_L = f_L * emission(spot, lobe, ax, ay, az, cone, falloff, cos_outer, cos_inner,
                             lx, ly, lz)
    n_dot_l = pt[NX, k] * lx + pt[NY, k] * ly + pt[NZ, k] * lz
    return lx, ly, lz, f_L, n_dot_l, reach and n_dot_l > 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _diffuse_loop(pt, k_end, gh, kind, qx, qy, qz, c1, c2, c3, attenuate, directed, spot, lobe,
                  ax, ay, az, cone, falloff, cos_outer, cos_inner):
    """``gh[0, k]`` = g_L and ``gh[1, k]`` = 0 at points [0, k_end) (no specular term): one
    loop of :func:`light_factors`, whose call passes ``directed``, ``spot`` and ``lobe`` as
    constants for the case it is (:func:`_diffuse_factor`'s arguments)."""
    for k in range(k_end):
        _, _, _, f_L, n_dot_l, lit = _diffuse_factor(pt, k, kind, qx, qy, qz, c1, c2, c3,
                                                     attenuate, directed, spot, lobe, ax, ay, az,
                                                     cone, falloff, cos_outer, cos_inner)
        gh[0, k] = f_L * n_dot_l if lit else 0.0
        gh[1, k] = 0.0


@njit(cache=True, error_model="numpy", inline="always")
def _specular_loop(pt, k_end, gh, kind, qx, qy, qz, c1, c2, c3, attenuate, directed, spot, lobe,
                   ax, ay, az, cone, falloff, cos_outer, cos_inner):
    """As :func:`_diffuse_loop`, with ``gh[1, k]`` = f_L·s_L where the point has a specular
    term and the light reaches it (else 0), and ``gh[2, k]`` the specular cosine."""
    for k in range(k_end):
        lx, ly, lz, f_L, n_dot_l, lit = _diffuse_factor(pt, k, kind, qx, qy, qz, c1, c2, c3,
                                                        attenuate, directed, spot, lobe, ax, ay,
                                                        az, cone, falloff, cos_outer, cos_inner)
        gh[0, k] = f_L * n_dot_l if lit else 0.0
        gh[1, k] = f_L if lit and pt[HAS_SPECULAR, k] != 0.0 else 0.0
        gh[2, k] = specular_cosine(pt[NX, k], pt[NY, k], pt[NZ, k], lx, ly, lz, pt[VX, k],
                                   pt[VY, k], pt[VZ, k], n_dot_l, pt[BLINN, k] != 0.0)


@njit(cache=True, error_model="numpy", inline="always")
def _factor_loops(pt, k_end, gh, with_specular, kind, qx, qy, qz, c1, c2, c3, attenuate,
                  directed, spot, lobe, ax, ay, az, cone, falloff, cos_outer, cos_inner):
    """:func:`_specular_loop` or, without a specular term, :func:`_diffuse_loop`."""
    if with_specular:
        _specular_loop(pt, k_end, gh, kind, qx, qy, qz, c1, c2, c3, attenuate, directed, spot,
                       lobe, ax, ay, az, cone, falloff, cos_outer, cos_inner)
    else:
        _diffuse_loop(pt, k_end, gh, kind, qx, qy, qz, c1, c2, c3, attenuate, directed, spot,
                      lobe, ax, ay, az, cone, falloff, cos_outer, cos_inner)


# The three cases of light_factors are functions of their own, not inlined into it: compiled
# inside the row pass's compile, the one function holding six loops took 7.7-10.2 s of CPU,
# these four 4.9-6.1 s (docs/design.md, "One loop per invariant case in light_factors")
@njit(cache=True, error_model="numpy")
def _spot_light_factors(pt, k_end, gh, with_specular, kind, qx, qy, qz, c1, c2, c3, attenuate,
                        lobe, ax, ay, az, cone, falloff, cos_outer, cos_inner):
    """:func:`_factor_loops` for a spot light (:func:`light_factors`)."""
    _factor_loops(pt, k_end, gh, with_specular, kind, qx, qy, qz, c1, c2, c3, attenuate,
                  True, True, lobe, ax, ay, az, cone, falloff, cos_outer, cos_inner)


@njit(cache=True, error_model="numpy")
def _area_sample_factors(pt, k_end, gh, with_specular, kind, qx, qy, qz, c1, c2, c3, attenuate,
                         ax, ay, az):
    """:func:`_factor_loops` for an area-light sample: a cosine lobe about the axis (ax, ay,
    az), no spot code (its cone arguments unread)."""
    _factor_loops(pt, k_end, gh, with_specular, kind, qx, qy, qz, c1, c2, c3, attenuate,
                  True, False, True, ax, ay, az, 0.0, 0.0, 1.0, 1.0)


@njit(cache=True, error_model="numpy")
def _point_light_factors(pt, k_end, gh, with_specular, kind, qx, qy, qz, c1, c2, c3, attenuate):
    """:func:`_factor_loops` for a point or directional light: no emission factor (its
    arguments unread; SIMD)."""
    _factor_loops(pt, k_end, gh, with_specular, kind, qx, qy, qz, c1, c2, c3, attenuate,
                  False, False, False, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0)


@njit(cache=True, error_model="numpy")
def light_factors(pt, k_end, li, lights, with_specular, gh, directed):
    """g_L and h_L of light ``li`` at points [0, k_end), before visibility: ``gh[0, k]`` =
    g_L, ``gh[1, k]`` = h_L (``gh[2]`` is scratch for the specular cosine).

    One loop without point-dependent branches (SIMD) computes g_L, f_L and the cosine; then
    the cosine is raised to n where h_L > 0: in a second SIMD loop when every such n is a
    whole number up to :data:`SMALL_EXPONENT` (:func:`small_powers`), else in a scalar loop
    (exp and log have no SIMD form here). ``with_specular`` False: no point has a specular
    term, h_L = 0 and no specular work is done. ``directed``: ``lights.directed``; None
    compiles the point and directional lights' loops only (the demo's render compiled the
    spot and area-sample loops for 2.3-2.8 s of CPU, and its cold first run took 15.3-18.0 s
    without them against 18.0-20.3 s, alternated: docs/benchmarks.md)."""
    kind, qx, qy, qz, c1, c2, c3, attenuate = light_source(lights, li)
    # separate loops for what is invariant: LLVM unswitched one loop testing these itself only
    # while the function stayed small, and a loop with emission's acos (a call) stays scalar;
    # an area-light sample (lobe, no spot) has no acos, so its loops are those of a point light
    # with the lobe's factor
    if directed is None:  # no spot light or area sample among the lights: their code pruned
        _point_light_factors(pt, k_end, gh, with_specular, kind, qx, qy, qz, c1, c2, c3,
                             attenuate)
    else:
        emits, spot, lobe, ax, ay, az, cone, falloff, cos_outer, cos_inner = light_emitter(lights,
                                                                                           li)
        if spot:  # scalar
            _spot_light_factors(pt, k_end, gh, with_specular, kind, qx, qy, qz, c1, c2, c3,
                                attenuate, lobe, ax, ay, az, cone, falloff, cos_outer,
                                cos_inner)
        elif emits:  # area-light samples
            _area_sample_factors(pt, k_end, gh, with_specular, kind, qx, qy, qz, c1, c2, c3,
                                 attenuate, ax, ay, az)
        else:  # point and directional lights: SIMD
            _point_light_factors(pt, k_end, gh, with_specular, kind, qx, qy, qz, c1, c2, c3,
                                 attenuate)
    if not with_specular:
        return
    large = 0  # specular points whose n is not a whole number up to SMALL_EXPONENT
    for k in range(k_end):
        n = pt[SHININESS, k]
        large += (gh[1, k] > 0.0) & ((n > SMALL_EXPONENT) | (n != math.floor(n)))
    if large == 0:
        small_powers(pt, k_end, gh)
        return
    for k in range(k_end):
        h = gh[1, k]
        if h > 0.0:
            gh[1, k] = h * specular_power(gh[2, k], pt[SHININESS, k])


SMALL_EXPONENT = 255.0
"""The largest shininess :func:`small_powers` raises to (8 bits)."""


@njit(cache=True, error_model="numpy", inline="always")
def small_powers(pt, k_end, gh):
    """``gh[1, k]`` times x^n, x = ``gh[2, k]``, n = ``pt[SHININESS, k]``, at points [0, k_end)
    where every n with ``gh[1, k]`` > 0 is a whole number up to :data:`SMALL_EXPONENT`: the
    products of :func:`specular_power`'s repeated squaring in the same order (bitwise equal),
    as one loop over the points with the 8 bits unrolled and selected (SIMD; the scalar
    ``while`` over each point's bits is not). Where ``gh[1, k]`` is 0 it stays 0 (x^n ≤ 1)."""
    for k in range(k_end):
        x = gh[2, k]
        n = pt[SHININESS, k]
        e = np.int64(n) if n <= SMALL_EXPONENT else np.int64(0)
        r = 1.0
        b = x
        for bit in range(8):
            r = r * b if (e >> bit) & 1 else r
            b = b * b
        r = 1.0 if n == 0.0 or x >= 1.0 else (0.0 if x <= 0.0 else r)
        gh[1, k] = gh[1, k] * r


@njit(cache=True, error_model="numpy", inline="always")
def _ray_origin(pt, k, kind, qx, qy, qz, eps):
    """:func:`~engine.kernels.visibility.ray_origin` of point k of ``pt``: L from P, the facet
    the face normal times the side."""
    px = pt[PX, k]
    py = pt[PY, k]
    pz = pt[PZ, k]
    lx, ly, lz, _, _ = light_vector(kind, qx, qy, qz, px, py, pz)
    s = pt[SIGN, k]
    return ray_origin(px, py, pz, pt[OX, k], pt[OY, k], pt[OZ, k], s * pt[FNX, k], s * pt[FNY, k],
                      s * pt[FNZ, k], eps, lx, ly, lz)


@njit(cache=True, error_model="numpy")
def shadow_factors(pt, k_end, li, lights, occluders, gh, vertex):
    """V_L at points [0, k_end) where light ``li`` has a term: ``gh[0, k]`` and ``gh[1, k]``
    (from :func:`light_factors`) multiplied by it. One shadow ray per point whose g_L or h_L
    is above 0, from P or ``pt[OX:OZ + 1, k]`` (:func:`~engine.kernels.visibility.ray_origin`),
    skipping face ``pt[FACE, k]`` and the faces using vertex ``vertex[k]`` (−1: none;
    ``vertex`` empty: no point skips one), all of them traced by one call of
    :func:`~engine.kernels.visibility.occluded_towards` (packets of rays), which answers as
    :func:`~engine.kernels.visibility.shadow_ray` does. For scenes without transmitting
    surfaces."""
    kind, qx, qy, qz, _, _, _, _ = light_source(lights, li)
    eps = occluders.epsilon
    # the rays, then one call that traces them all (occluded_towards: why one call); every
    # point's origin first, in a loop without branches (SIMD), then those with a term moved
    # to the front in place (n ≤ k: a column is read before it can be overwritten)
    origins = np.empty((3, k_end))
    for k in range(k_end):
        origins[0, k], origins[1, k], origins[2, k] = _ray_origin(pt, k, kind, qx, qy, qz, eps)
    which = np.empty(k_end, dtype=np.int64)
    skip = np.empty(k_end, dtype=np.int64)
    has_vertex = vertex.shape[0] > 0
    skip_vertex = np.empty(k_end if has_vertex else 0, dtype=np.int64)
    n = np.int64(0)  # not the literal 0: occluded_towards gets one specialisation
    for k in range(k_end):
        if gh[0, k] > 0.0 or gh[1, k] > 0.0:
            origins[0, n] = origins[0, k]
            origins[1, n] = origins[1, k]
            origins[2, n] = origins[2, k]
            skip[n] = np.int64(pt[FACE, k])
            if has_vertex:
                skip_vertex[n] = vertex[k]
            which[n] = k
            n += 1
    blocked = np.empty(n, dtype=np.bool_)
    occluded_towards(occluders, kind == DIRECTIONAL, qx, qy, qz, origins, skip, skip_vertex, n,
                     blocked)
    for r in range(n):
        k = which[r]
        V_L = 0.0 if blocked[r] else 1.0
        gh[0, k] = gh[0, k] * V_L
        gh[1, k] = gh[1, k] * V_L


@njit(cache=True, error_model="numpy")
def combine_terms(material, idx, k_end, gh, n_lights, tables, acc):
    """Rows ``idx[k]`` of ``acc`` (W, C) = I_c for points [0, k_end), from the factors
    ``gh[:n_lights]`` (L, 3, K) and the channel tables; ``material`` (K,) int32. The terms are
    added in the order of :func:`phong_radiance`: ambient, then per light diffuse and
    specular."""
    nch = acc.shape[1]
    a_f = tables.ambient.reshape(tables.ambient.size)
    d_f = tables.diffuse.reshape(tables.diffuse.size)
    s_f = tables.specular.reshape(tables.specular.size)
    acc_f = acc.reshape(acc.size)
    if nch == 3:
        # point-major, over runs of points of one material (their table entries are then
        # constants): per light and channel a loop of affine loads and one store, which LLVM
        # vectorizes; the sums are scattered to the pixels' rows at the end. Each point's
        # terms are added in the same order as in the loop over points they replace.
        sums = np.empty((3, k_end))
        k0 = 0
        while k0 < k_end:
            m = material[k0]
            k1 = k0 + 1
            while k1 < k_end and material[k1] == m:
                k1 += 1
            uk = np.uint64(k0)
            n = np.uint64(k1 - k0)
            o = 3 * m
            for c in range(3):
                s_row = sums[c]
                a = a_f[o + c]
                for t in range(n):
                    s_row[uk + t] = a
            o = 3 * n_lights * m
            for li in range(n_lights):
                g_row = gh[li, 0]
                h_row = gh[li, 1]
                for c in range(3):
                    s_row = sums[c]
                    d = d_f[o + c]
                    e = s_f[o + c]
                    for t in range(n):
                        g = g_row[uk + t]
                        h = h_row[uk + t]
                        v = s_row[uk + t] + g * d
                        w = v + h * e  # before the selection, which stays a select (SIMD)
                        s_row[uk + t] = w if h > 0.0 else v
                o += 3
            k0 = k1
        s0_row, s1_row, s2_row = sums[0], sums[1], sums[2]
        for k in range(k_end):
            j = 3 * idx[k]
            acc_f[j] = s0_row[k]
            acc_f[j + 1] = s1_row[k]
            acc_f[j + 2] = s2_row[k]
        return
    # N channels: SIMD loops over the channels, with unsigned indices (numba's wraparound of
    # negative indices would hide the access pattern from the vectorizer)
    u_nch = np.uint64(nch)
    u_lights = np.uint64(n_lights)
    for k in range(k_end):
        m = np.uint64(material[k])
        base = np.uint64(idx[k]) * u_nch
        o = m * u_nch
        for c in range(u_nch):
            acc_f[base + c] = a_f[o + c]
        o = m * u_lights * u_nch
        for li in range(n_lights):
            g = gh[li, 0, k]
            h = gh[li, 1, k]
            if g != 0.0:
                for c in range(u_nch):
                    acc_f[base + c] += g * d_f[o + c]
            if h > 0.0:
                for c in range(u_nch):
                    acc_f[base + c] += h * s_f[o + c]
            o += u_nch


@njit(cache=True, error_model="numpy")
def ambient_terms(material, idx, k_end, tables, acc):
    """Rows ``idx[k]`` of ``acc`` = A[material[k]] (the start of :func:`filtered_terms`)."""
    nch = acc.shape[1]
    for k in range(k_end):
        m = material[k]
        j = idx[k]
        for c in range(nch):
            acc[j, c] = tables.ambient[m, c]


@njit(cache=True, error_model="numpy")
def textured_light_terms(tq, k, m, li, g, h, T, filtered, tx):
    """Add light ``li``'s part of the textured coefficients' Q (engine/kernels/texturing.py)
    of point k, material m, to ``tq[k]`` (2, 3, C): Q[e, kk] += f·T_L ⊙ B_k ⊙ I_L with f = g
    (diffuse) or h (specular), T_L ≡ 1 where ``filtered`` is False; a spectral texture's
    slot kk = 0 holds f·T_L ⊙ I_L. The filtered shadows' T_L is spectral and per light, so
    it enters Q here, where it is known, and the texel multiplies Q afterwards
    (:func:`~engine.kernels.texturing.texture_row`)."""
    mt = tx.material_texture
    nch = tq.shape[3]
    for e in range(1, 3):
        ti = mt[m, e]
        f = g if e == 1 else h
        if ti < 0 or not f > 0.0:
            continue
        if tx.tex_spectral[ti]:
            unit = tx.unit_lights
            for c in range(nch):
                tq[k, e - 1, 0, c] += f * unit[li, c] * (T[c] if filtered else 1.0)
        else:
            b = tx.material_basis[m]
            bl = tx.basis_lights
            for kk in range(3):
                for c in range(nch):
                    tq[k, e - 1, kk, c] += f * bl[b, e - 1, li, kk, c] * (T[c] if filtered else 1.0)


@njit(cache=True, error_model="numpy")
def filtered_terms(pt, material, idx, k_end, li, lights, occluders, gh, tables, acc, tx, tq,
                   vertex):
    """Add light ``li``'s terms to rows ``idx[k]`` of ``acc``, with its shadow rays, in a scene
    with transmitting surfaces: where a ray crosses some, the terms are multiplied channel by
    channel by T_L (:func:`~engine.kernels.visibility.filter_transmittance`). Lights are
    added one after another, each diffuse then specular, the order of
    :func:`phong_radiance`. With ``tq`` (≥ k_end, 2, 3, C; empty: no texture) the textured
    coefficients' light terms go to ``tq[k]`` (:func:`textured_light_terms`); ``tx`` None
    (a render without textures) leaves that code out of the compiled function. ``vertex``: the
    vertex each point's shadow rays skip, as in :func:`shadow_factors`. The shadow rays of
    the points with a term are traced first, all in one call of
    :func:`~engine.kernels.visibility.filtered_towards`."""
    nch = acc.shape[1]
    kind, qx, qy, qz, _, _, _, _ = light_source(lights, li)
    shadows = lights.shadows[li]
    eps = occluders.epsilon
    stack, hit_t, hit_m, T = shadow_scratch(occluders, nch)
    D = tables.diffuse
    S = tables.specular
    textured = tq.shape[0] > 0
    has_vertex = vertex.shape[0] > 0
    # the shadow rays of the points with a term, traced in one call (filtered_towards: why)
    ray_of = np.full(k_end, -1, dtype=np.int64)
    n = np.int64(0)
    if shadows:
        for k in range(k_end):
            if gh[0, k] > 0.0 or gh[1, k] > 0.0:
                ray_of[k] = n
                n += 1
    origins = np.empty((3, n))
    skip = np.empty(n, dtype=np.int64)
    skip_vertex = np.empty(n if has_vertex else 0, dtype=np.int64)
    for k in range(k_end):
        r = ray_of[k]
        if r >= 0:
            origins[0, r], origins[1, r], origins[2, r] = _ray_origin(pt, k, kind, qx, qy, qz, eps)
            skip[r] = np.int64(pt[FACE, k])
            if has_vertex:
                skip_vertex[r] = vertex[k]
    ray_hits = np.empty(n, dtype=np.int64)
    ray_T = np.empty((n, nch))
    filtered_towards(occluders, kind == DIRECTIONAL, qx, qy, qz, origins, skip, skip_vertex, n,
                     ray_hits, ray_T, stack, hit_t, hit_m, T)
    for k in range(k_end):
        g = gh[0, k]
        h = gh[1, k]
        m = material[k]
        j = idx[k]
        has_texture = False
        if tx is not None:  # None: a render without textures (shade_pixels)
            has_texture = textured and (tx.material_texture[m, 1] >= 0
                                        or tx.material_texture[m, 2] >= 0)
        r = ray_of[k]
        if r >= 0:
            hits = ray_hits[r]
            V_L = 0.0 if hits < 0 else 1.0
            g = g * V_L
            h = h * V_L
            if hits > 0:
                for c in range(nch):
                    T[c] = ray_T[r, c]
                for c in range(nch):
                    acc[j, c] += g * D[m, li, c] * T[c]
                if h > 0.0:
                    for c in range(nch):
                        acc[j, c] += h * S[m, li, c] * T[c]
                if tx is not None and has_texture:
                    textured_light_terms(tq, k, m, li, g, h, T, np.bool_(True), tx)
                continue
        if tx is not None and has_texture:
            textured_light_terms(tq, k, m, li, g, h, T, np.bool_(False), tx)
        if nch == 3 or g != 0.0:
            for c in range(nch):
                acc[j, c] += g * D[m, li, c]
        if h > 0.0:
            for c in range(nch):
                acc[j, c] += h * S[m, li, c]


@njit(cache=True, error_model="numpy")
def shade_row(pt, material, idx, k_end, view, lights, occluders, gh, tables, acc, tx, tq, kt,
              vertex):
    """The equation at the ``k_end`` points of ``pt`` (P, unit N, material fields and, for
    lights with shadows, the shadow-ray origin and face filled), into rows ``idx`` of ``acc``;
    ``gh`` (≥ max(L, 1), 3, ≥ k_end) is scratch (never read beyond the scene's L lights: a
    scene with no light is ambient only). The view vectors and the specular terms are
    computed only if some point has a specular term (V enters nothing else); shadow rays
    only for lights with shadows. In a scene with transmitting surfaces and textures
    (``tq`` not empty; ``tx`` the :class:`~engine.kernels.texturing.Texturing`) the textured
    coefficients' light terms are summed into ``tq[:k_end]`` (:func:`filtered_terms`); else
    ``gh[L]`` keeps each light's factors for :func:`~engine.kernels.texturing.texture_row`.
    ``tx`` None (no textures) and ``kt`` None (no transmitting materials, the
    :func:`engine.kernels.shading.shade_pixels` feature bundles) leave the textured and the
    filtered code out of the compiled function. ``vertex`` (≥ k_end,) int64: the vertex each
    point's shadow rays skip, with the faces using it (a Gouraud vertex of
    :func:`engine.kernels.shading.shade_points`; −1: none), or empty (the pixels: none)."""
    with_specular = False
    for k in range(k_end):
        if pt[HAS_SPECULAR, k] != 0.0:
            with_specular = True
            break
    if with_specular:
        view_vectors(pt, k_end, view)
    n_lights = lights.kind.shape[0]
    if kt is not None and occluders.face_filter.shape[0] > 0:
        ambient_terms(material, idx, k_end, tables, acc)
        if tq.shape[0] > 0:
            tq[:k_end] = 0.0
        for li in range(n_lights):
            light_factors(pt, k_end, li, lights, with_specular, gh[0], lights.directed)
            filtered_terms(pt, material, idx, k_end, li, lights, occluders, gh[0], tables, acc,
                           tx, tq, vertex)
        return
    for li in range(n_lights):
        light_factors(pt, k_end, li, lights, with_specular, gh[li], lights.directed)
        if lights.shadows[li]:
            shadow_factors(pt, k_end, li, lights, occluders, gh[li], vertex)
    combine_terms(material, idx, k_end, gh, n_lights, tables, acc)
