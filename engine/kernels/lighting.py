"""The Phong lighting equation: one scalar statement of it, and the SIMD passes built from the
same pieces.

For a surface point P with unit normal N, unit view vector V (towards the viewer) and
material m, at every channel c of the render,

    I_c = k_a·I_a  +  Σ_L  f_L · I_L · ( k_d · max(N·L, 0)  +  k_s · spec_L )
    spec_L = max(V·R, 0)^n,  R = 2N(N·L) − L           (Phong)
          or max(N·H, 0)^n,  H = (L + V) / |L + V|     (Blinn-Phong)
    f_L    = min(1 / (c1 + c2·d + c3·d²), 1)           (1 for directional lights)

with L the unit vector from P to light L at distance d, and spec_L = 0 wherever N·L ≤ 0 (as in
OpenGL's lighting model). The products of spectra are taken ahead of time, per material m and
light L, by :mod:`engine.tables` (``A = k_a ⊙ I_a``, ``D = k_d ⊙ I_L``, ``S = k_s ⊙ I_L``, on
the render's channels), so per point the equation is

    I_c = A[m, c] + Σ_L  g_L · D[m, L, c] + h_L · S[m, L, c],
    g_L = f_L · max(N·L, 0),   h_L = f_L · spec_L.

:func:`phong_radiance` is that equation for one point, written term by term; it shades the
flat faces and Gouraud vertices, and tests check the per-pixel passes against it. The
per-pixel passes (:func:`view_vectors`, :func:`light_factors`, :func:`combine_terms`) compute
the same terms for a row of points at once, in loops LLVM turns into SIMD code; they call the
same pieces (:func:`light_vector`, :func:`attenuation`, :func:`specular_cosine`,
:func:`specular_power`), so both give bitwise-equal results (docs/design.md, "Kernels").

Edge conventions (all finite, no NaN; each is a case in tests/test_extreme.py): ``x^0 = 1``
for x ≥ 0, 0^0 included, so shininess 0 gives spec = 1 wherever N·L > 0 — also where V·R ≤ 0
or H is undefined — and spec = 0 wherever N·L ≤ 0; ``x^n`` is exactly 1 at x = 1 for any n and
underflows to 0 for huge n (1e6), never NaN; a Blinn half-vector of zero length (light
exactly opposite the viewer) gives spec = 0 for n > 0; a point light at distance 0 from the
point contributes nothing (its direction is undefined); an attenuation denominator of 0, or
below 1, gives f = 1 (the clamp), never ∞.

Bundles (namedtuples of arrays, so that a kernel takes a few named arguments):
:class:`Lights`, :class:`Materials`, :class:`View`, and the channel tables
:class:`engine.tables.ChannelTables` (``tables`` below: A, D, S and the background).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

POINT, DIRECTIONAL = 0, 1

Lights = namedtuple("Lights", "kind position direction attenuation constant")
Lights.__doc__ = """The scene's lights, L of them: ``kind`` (L,) int8 (POINT, DIRECTIONAL);
``position`` (L, 3) world position of point lights; ``direction`` (L, 3) unit vector *towards*
a directional light (the opposite of the way its light travels); ``attenuation`` (L, 3) c1, c2,
c3; ``constant`` (L,) bool, True where f_L does not depend on distance (it is then folded into
the tables, and the kernels use f_L = 1)."""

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
    ``(Lx, Ly, Lz, d, reach)``. For a point light at Q, L = (Q − P)/|Q − P| (reach False at
    d ≤ 1e-12: no direction); for a directional light (qx, qy, qz) is L itself and d = 0."""
    if kind == POINT:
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
def specular_cosine(N, L, V, n_dot_l, blinn):
    """The base of spec_L, clamped to [0, 1]: V·R with R = 2N(N·L) − L (Phong) or N·H with
    H = (L + V)/|L + V| (Blinn; 0 where |L + V| ≤ 1e-12); N, L, V are 3-tuples. Both are
    computed and one is selected, so that a loop over points has no branch (SIMD)."""
    nx, ny, nz = N
    lx, ly, lz = L
    vx, vy, vz = V
    hx = lx + vx
    hy = ly + vy
    hz = lz + vz
    hn = math.sqrt(hx * hx + hy * hy + hz * hz)
    x_blinn = (nx * hx + ny * hy + nz * hz) / hn if hn > 1e-12 else 0.0
    x_phong = (vx * (2.0 * n_dot_l * nx - lx) + vy * (2.0 * n_dot_l * ny - ly)
               + vz * (2.0 * n_dot_l * nz - lz))
    x = x_blinn if blinn else x_phong
    return min(max(x, 0.0), 1.0)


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
    """``(kind, qx, qy, qz, c1, c2, c3, attenuate)`` of light li: its position (point) or the
    unit vector towards it (directional), and whether f_L varies with distance."""
    kind = lights.kind[li]
    if kind == POINT:
        q = lights.position[li]
    else:
        q = lights.direction[li]
    a = lights.attenuation[li]
    attenuate = kind == POINT and not lights.constant[li]
    return kind, q[0], q[1], q[2], a[0], a[1], a[2], attenuate


# --- the equation at one point ------------------------------------------------------------

@njit(cache=True, error_model="numpy", inline="always")
def phong_radiance(P, N, m, view, lights, materials, tables, out):
    """I_c of the module docstring at one point, for every channel c: writes ``out`` (C,).

    ``P`` and ``N`` are 3-tuples: the world position and the unit normal (already turned
    towards the viewer); ``m`` the material index."""
    A = tables.ambient
    D = tables.diffuse
    S = tables.specular
    n = materials.shininess[m]
    blinn = materials.blinn[m]
    specular = materials.has_specular[m]
    n_channels = out.shape[0]
    px, py, pz = P
    nx, ny, nz = N
    for c in range(n_channels):
        out[c] = A[m, c]                                        # k_a·I_a
    vx, vy, vz = view_vector(view, px, py, pz)                  # V
    for li in range(lights.kind.shape[0]):
        kind, qx, qy, qz, c1, c2, c3, attenuate = light_source(lights, li)
        lx, ly, lz, d, reach = light_vector(kind, qx, qy, qz, px, py, pz)    # L, d
        f_L = attenuation(c1, c2, c3, d) if attenuate else 1.0
        n_dot_l = nx * lx + ny * ly + nz * lz
        lit = reach and n_dot_l > 0.0
        g_L = f_L * n_dot_l if lit else 0.0                     # f_L·max(N·L, 0)
        h_L = 0.0
        if lit and specular:
            x = specular_cosine((nx, ny, nz), (lx, ly, lz), (vx, vy, vz), n_dot_l, blinn)
            h_L = f_L * specular_power(x, n)                    # f_L·spec_L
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
 SHININESS) = range(16)
POINT_FIELDS = 16


@njit(cache=True, error_model="numpy")
def view_vectors(pt, k_end, view):
    """Rows V of ``pt`` for points [0, k_end) (:func:`view_vector`)."""
    for k in range(k_end):
        pt[VX, k], pt[VY, k], pt[VZ, k] = view_vector(view, pt[PX, k], pt[PY, k], pt[PZ, k])


@njit(cache=True, error_model="numpy")
def light_factors(pt, k_end, li, lights, with_specular, gh):
    """g_L and h_L of light ``li`` at points [0, k_end): ``gh[0, k]`` = g_L, ``gh[1, k]`` = h_L
    (``gh[2]`` is scratch for the specular cosine).

    One loop without point-dependent branches (SIMD) computes g_L, f_L and the cosine; a
    scalar loop then raises the cosine to n where h_L > 0 (exp and log have no SIMD form
    here). ``with_specular`` False: no point has a specular term, h_L = 0 and no specular
    work is done."""
    kind, qx, qy, qz, c1, c2, c3, attenuate = light_source(lights, li)
    for k in range(k_end):
        lx, ly, lz, d, reach = light_vector(kind, qx, qy, qz, pt[PX, k], pt[PY, k], pt[PZ, k])
        f_L = attenuation(c1, c2, c3, d) if attenuate else 1.0
        nx = pt[NX, k]
        ny = pt[NY, k]
        nz = pt[NZ, k]
        n_dot_l = nx * lx + ny * ly + nz * lz
        lit = reach and n_dot_l > 0.0
        gh[0, k] = f_L * n_dot_l if lit else 0.0
        if not with_specular:
            gh[1, k] = 0.0
            continue
        specular = lit and pt[HAS_SPECULAR, k] != 0.0
        gh[1, k] = f_L if specular else 0.0
        gh[2, k] = specular_cosine((nx, ny, nz), (lx, ly, lz), (pt[VX, k], pt[VY, k], pt[VZ, k]),
                                   n_dot_l, pt[BLINN, k] != 0.0)
    if not with_specular:
        return
    for k in range(k_end):
        h = gh[1, k]
        if h > 0.0:
            gh[1, k] = h * specular_power(gh[2, k], pt[SHININESS, k])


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
        for k in range(k_end):
            m = material[k]
            o = 3 * m
            a0 = a_f[o]
            a1 = a_f[o + 1]
            a2 = a_f[o + 2]
            o = 3 * n_lights * m
            for li in range(n_lights):
                g = gh[li, 0, k]
                h = gh[li, 1, k]
                a0 += g * d_f[o]
                a1 += g * d_f[o + 1]
                a2 += g * d_f[o + 2]
                if h > 0.0:
                    a0 += h * s_f[o]
                    a1 += h * s_f[o + 1]
                    a2 += h * s_f[o + 2]
                o += 3
            j = 3 * idx[k]
            acc_f[j] = a0
            acc_f[j + 1] = a1
            acc_f[j + 2] = a2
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
def shade_row(pt, material, idx, k_end, view, lights, gh, tables, acc):
    """The equation at the ``k_end`` points of ``pt`` (P, unit N and material fields filled),
    into rows ``idx`` of ``acc``; ``gh`` (≥ max(L, 1), 3, ≥ k_end) is scratch (never read
    beyond the scene's L lights: a scene with no light is ambient only). The view vectors and the
    specular terms are computed only if some point has a specular term (V enters nothing
    else)."""
    with_specular = False
    for k in range(k_end):
        if pt[HAS_SPECULAR, k] != 0.0:
            with_specular = True
            break
    if with_specular:
        view_vectors(pt, k_end, view)
    n_lights = lights.kind.shape[0]
    for li in range(n_lights):
        light_factors(pt, k_end, li, lights, with_specular, gh[li])
    combine_terms(material, idx, k_end, gh, n_lights, tables, acc)
