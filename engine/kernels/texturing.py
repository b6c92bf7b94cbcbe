"""Per-pixel texture lookup and the textured terms of the equation.

The equation is linear in each coefficient, so a textured coefficient enters a pixel as

    uplifted RGB texel t (3,):   term_c = Σ_k t_k · Q[k, c],  Q[k] = Σ_L f_L · B_k ⊙ I_L
    spectral texel t (N,):       term_c = t_c · Q[0, c],      Q[0] = Σ_L f_L · I_L

with f_L the term's geometric factor (1 for ambient, g_L for diffuse, h_L for specular,
:mod:`engine.kernels.lighting`) and B_k the uplift basis (tint folded in), contracted to the
render's channels ahead (engine/tables.py, :func:`~engine.tables.build_texture_tables`). Phong
pixels form Q from the row's factors ``gh``; flat faces and Gouraud vertices have Q computed
ahead per face or vertex (``face_colours``, ``vertex_colours``: slot 3·term + k), so their
lighting is evaluated once per face or vertex and the texture, looked up per pixel,
multiplies it. The channel tables hold 0 for textured coefficients, so :func:`texture_row`
adds to what the untextured pass wrote. A spectral texel scales the first ``n_samples``
channels; the XYZ channels of such a render are integrated from them afterwards
(:func:`~engine.kernels.shading.contract_xyz`).

Lookup: :func:`sample_texture` (conventions in :mod:`engine.textures`; :func:`texture_row`
writes the same lookup out, see :func:`sample_texture` for why). Trilinear filtering's
level of detail comes from analytic screen-space derivatives of (u, v): per face the 3×3
matrix ``uv_map`` G takes the pixel position (x, y, 1) in raster space to
(u·q, v·q, q), the projective map of the triangle's plane (G = [uv; 1] · adj(H), H the
vertices' homogeneous raster coordinates), so ∂u/∂x = (G₀₀·q − u·q·G₂₀)/q² exactly, at every
pixel, with no neighbour needed.
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

NEAREST, BILINEAR, TRILINEAR = 0, 1, 2
REPEAT, CLAMP, MIRROR = 0, 1, 2
SLOTS = 9
"""Precomputed coefficient slots per flat face or Gouraud vertex: 3 terms × 3 basis channels."""

Texturing = namedtuple("Texturing", "active texels level_offset level_width level_height "
                                    "tex_first tex_levels tex_channels tex_wrap tex_filter "
                                    "tex_spectral tex_transform material_texture material_lod material_basis "
                                    "basis_ambient basis_lights unit_ambient unit_lights n_samples "
                                    "uvs uv_map face_row face_colours vertex_row vertex_colours")
Texturing.__doc__ = """What the shading pass needs for textures (T textures, M materials, B
materials with RGB textures, L lights, C channels). ``active`` bool (False: no textured
material is seen; every array may be empty). ``texels`` float32, every mip level of every
texture in the render's channels, level by level (h, w, K) row-major; per level
``level_offset``, ``level_width``, ``level_height`` int64; per texture ``tex_first`` (first
level), ``tex_levels``, ``tex_channels`` K, ``tex_wrap``, ``tex_filter`` int64,
``tex_spectral`` bool, ``tex_transform`` (T, 4) su, sv, ou, ov. ``material_texture`` (M, 3)
int64 texture of ka, kd, ks (−1: none); ``material_lod`` (M,) bool, one of them is trilinear
(the pixel's UV derivatives are needed); ``material_basis`` (M,) int64 row of
``basis_ambient`` (B, 3, C) and ``basis_lights`` (B, 2, L, 3, C) (diffuse, specular);
``unit_ambient`` (C,) and ``unit_lights`` (L, C), the tables of a coefficient 1 (spectral
textures); ``n_samples`` the channels a spectral texel scales. ``uvs`` (V, 2) float64,
``uv_map`` (F, 9) float64. ``face_row`` (F,) int64 row of ``face_colours`` (R, 9, C) float64
of flat faces (−1: none), ``vertex_row`` (V,) int64 row of ``vertex_colours`` (2, R, 9, C) of
Gouraud vertices."""


def no_texturing() -> Texturing:
    """A :class:`~engine.kernels.texturing.Texturing` without textures (inactive, empty arrays
    of the kernel's types), for the full specialisation of a render without textures and
    for :func:`engine.rendering.shading_arguments`, which builds no texel store, and for the
    flat faces and Gouraud vertices of a render with transmission
    (:func:`engine.kernels.shading.shade_points`)."""
    i, f = np.zeros(0, np.int64), np.zeros(0)
    return Texturing(False, np.zeros(0, np.float32), i, i, i, i, i, i, i, i, np.zeros(0, np.bool_),
                     np.zeros((0, 4)), np.zeros((0, 3), np.int64), np.zeros(0, np.bool_), i,
                     np.zeros((0, 3, 0)),
                     np.zeros((0, 2, 0, 3, 0)), f, np.zeros((0, 0)), 0, np.zeros((0, 2)),
                     np.zeros((0, 9)), i, np.zeros((0, SLOTS, 0)), i, np.zeros((2, 0, SLOTS, 0)))


@njit(cache=True, error_model="numpy", inline="always")
def _wrap(i, n, mode):
    """Texel index i wrapped into [0, n) by ``mode``."""
    if mode == CLAMP:
        return min(max(i, 0), n - 1)
    if mode == MIRROR:
        p = i % (2 * n)
        return p if p < n else 2 * n - 1 - p
    return i % n


@njit(cache=True, error_model="numpy", inline="always")
def _floor_index(x):
    """floor(x) as an int64, bounded to ±2⁶⁰ (a coordinate far outside the image wraps like
    any other; beyond that the texel is arbitrary but valid)."""
    x = min(max(x, -1.0e18), 1.0e18)
    return np.int64(math.floor(x))


@njit(cache=True, error_model="numpy", inline="always")
def _wrap_pair(i, n, mode):
    """(``_wrap(i, n, mode)``, ``_wrap(i + 1, n, mode)``), a bilinear axis's two taps, with at
    most one integer division (tens of cycles each): i + 1 wraps to the successor of i's
    image; under ``repeat`` a power-of-two n needs none (i mod n is i's low bits, negative i
    included)."""
    if mode == CLAMP:
        return min(max(i, 0), n - 1), min(max(i + 1, 0), n - 1)
    if mode == MIRROR:
        period = 2 * n
        p = i % period
        p1 = p + 1 if p + 1 < period else 0
        return (p if p < n else period - 1 - p), (p1 if p1 < n else period - 1 - p1)
    a = i & (n - 1) if n & (n - 1) == 0 else i % n
    return a, (a + 1 if a + 1 < n else 0)


@njit(cache=True, error_model="numpy", inline="always")
def _nearest_tap(w, h, wrap, s, t):
    """Index (row-major, in texels) of the texel containing (s, t) in a ``w`` × ``h`` level."""
    i = _wrap(_floor_index(s * w), w, wrap)
    r = _wrap(_floor_index((1.0 - t) * h), h, wrap)
    return r * w + i


@njit(cache=True, error_model="numpy", inline="always")
def _bilinear_taps(w, h, wrap, s, t):
    """The four texel centres around (s, t) in a ``w`` × ``h`` level, as (row-major texel
    indices a, b, c, d, weights w_a, w_b, w_c, w_d): top-left, top-right, bottom-left,
    bottom-right."""
    x = s * w - 0.5
    y = (1.0 - t) * h - 0.5
    x0 = _floor_index(x)
    y0 = _floor_index(y)
    fx = x - x0
    fy = y - y0
    if not (fx >= 0.0 and fx <= 1.0):  # a NaN coordinate: the texel at index 0
        fx = 0.0
    if not (fy >= 0.0 and fy <= 1.0):
        fy = 0.0
    i0, i1 = _wrap_pair(x0, w, wrap)
    r0, r1 = _wrap_pair(y0, h, wrap)
    return (r0 * w + i0, r0 * w + i1, r1 * w + i0, r1 * w + i1,
            (1.0 - fx) * (1.0 - fy), fx * (1.0 - fy), (1.0 - fx) * fy, fx * fy)


@njit(cache=True, error_model="numpy", inline="always")
def _level_of_detail(w0, h0, n_levels, su, sv, dudx, dvdx, dudy, dvdy):
    """Trilinear filtering's (level l0 from the first, weight of level l0 + 1) for a footprint
    with mesh-coordinate derivatives (per raster pixel) in a texture of ``n_levels`` levels,
    the first ``w0`` × ``h0``: λ = log2 ρ, ρ the longer of the footprint's two axes in
    level-0 texels, clamped to [0, n_levels − 1]."""
    ax = dudx * su * w0
    ay = dvdx * sv * h0
    bx = dudy * su * w0
    by = dvdy * sv * h0
    ra = ax * ax + ay * ay
    rb = bx * bx + by * by
    if ra == ra and rb == rb:  # λ = ½ log2 ρ², no hypot (the squares overflow only past 1e154)
        rho2 = max(ra, rb)
        lam = 0.5 * math.log2(rho2) if rho2 > 0.0 else 0.0
    else:  # a NaN derivative (a plane seen edge-on): max's NaN rule on the lengths
        rho = max(math.hypot(ax, ay), math.hypot(bx, by))
        lam = math.log2(rho) if rho > 0.0 else 0.0
    if not (lam > 0.0):  # magnification, or a NaN footprint: level 0
        lam = 0.0
    top = float(n_levels - 1)
    if lam > top:
        lam = top
    l0 = int(math.floor(lam))
    return l0, lam - l0


@njit(cache=True, error_model="numpy", inline="always")
def _bilinear(texels, off, w, h, k, wrap, s, t, weight, out, add):
    """``out[:k] (+)= weight ×`` the bilinear blend of the four texel centres around (s, t)
    in the level of ``w`` × ``h`` texels at ``texels[off:]``."""
    ia, ib, ic, id_, w00, w01, w10, w11 = _bilinear_taps(w, h, wrap, s, t)
    a = off + ia * k
    b = off + ib * k
    c = off + ic * k
    d = off + id_ * k
    for ch in range(k):
        v = (w00 * texels[a + ch] + w01 * texels[b + ch] + w10 * texels[c + ch]
             + w11 * texels[d + ch])
        out[ch] = (out[ch] if add else 0.0) + weight * v


@njit(cache=True, error_model="numpy", inline="always")
def sample_texture(texels, level_offset, level_width, level_height, first, n_levels, k, wrap,
                   mode, su, sv, ou, ov, u, v, dudx, dvdx, dudy, dvdy, out):
    """A texture (its first level ``first``, ``n_levels`` levels of K = ``k`` channels, ``wrap``
    and filter ``mode``, scale su, sv and offset ou, ov) at mesh coordinates (u, v), into
    ``out[:k]``. The derivatives (per raster pixel) are used by trilinear filtering only.
    An inlined function's array arguments still count a reference each, per call (an
    atomic increment and decrement, more than the lookup itself): per-pixel loops use the
    scalar parts (:func:`_nearest_tap`, :func:`_bilinear_taps`, :func:`_level_of_detail`)
    and read the texels themselves, as :func:`texture_row` does."""
    s = u * su + ou
    t = v * sv + ov
    w0 = level_width[first]
    h0 = level_height[first]
    off0 = level_offset[first]
    if mode == NEAREST:
        a = off0 + _nearest_tap(w0, h0, wrap, s, t) * k
        for ch in range(k):
            out[ch] = texels[a + ch]
        return
    if mode == BILINEAR:
        _bilinear(texels, off0, w0, h0, k, wrap, s, t, 1.0, out, False)
        return
    l0, frac = _level_of_detail(w0, h0, n_levels, su, sv, dudx, dvdx, dudy, dvdy)
    lev = first + l0
    _bilinear(texels, level_offset[lev], level_width[lev], level_height[lev], k, wrap, s, t,
              1.0 - frac, out, False)
    if frac > 0.0:
        lev += 1
        _bilinear(texels, level_offset[lev], level_width[lev], level_height[lev], k, wrap, s, t,
                  frac, out, True)


@njit(cache=True, error_model="numpy", inline="always")
def _uv_derivatives(g0, g1, g2, g3, g4, g5, g6, g7, g8, x, y):
    """:func:`uv_derivatives` from the nine entries of the face's map."""
    nu = g0 * x + g1 * y + g2
    nv = g3 * x + g4 * y + g5
    q = g6 * x + g7 * y + g8
    inv = 1.0 / (q * q)
    return ((g0 * q - nu * g6) * inv, (g3 * q - nv * g6) * inv,
            (g1 * q - nu * g7) * inv, (g4 * q - nv * g7) * inv)


@njit(cache=True, error_model="numpy", inline="always")
def uv_derivatives(uv_map, f, x, y):
    """(∂u/∂x, ∂v/∂x, ∂u/∂y, ∂v/∂y) of face f at raster point (x, y), from its projective map
    (module docstring); NaN where the plane is seen edge-on (q = 0)."""
    return _uv_derivatives(uv_map[f, 0], uv_map[f, 1], uv_map[f, 2], uv_map[f, 3], uv_map[f, 4],
                           uv_map[f, 5], uv_map[f, 6], uv_map[f, 7], uv_map[f, 8], x, y)


RUN_FIELDS = 26
"""Float rows of :func:`_phong_rgb_run`'s scratch: u, v, the four UV derivatives, the trilinear
weight, the texel's three channels, the four bilinear weights, the two axes' fractions
(:func:`_repeat_taps`), a term's nine Q rows and one light's factors; its integer scratch
holds the level, the four tap offsets and the two axes' tap pairs (:data:`RUN_INDICES`)."""
RUN_INDICES = 9


@njit(cache=True, error_model="numpy", inline="always")
def _repeat_axis(x, n, mask, inv_n):
    """``(fraction, i, i + 1 wrapped)`` of texel coordinate x (the tap centre's −0.5 applied)
    on a ``repeat``-wrapped axis of n = mask + 1 texels, n a power of two (``inv_n`` = 1/n):
    the floor bounded as :func:`_floor_index` does, its low bits, and the fraction, 0 where it
    is not in [0, 1] (a NaN coordinate), as :func:`_bilinear_taps` computes them; selects, no
    branches.

    The low bits are taken as floor mod n in float64, then converted: every step is exact
    (n a power of two and |floor| ≤ 10¹⁸, so floor·(1/n), its floor, n times that and the
    difference are all representable) and the remainder, in [0, n), fits an int32, whose
    conversion AVX2 does 4 lanes at a time (it has no vector float64 → int64 conversion, and
    the int64 form converted one lane at a time there and back)."""
    fl = np.floor(min(max(x, -1.0e18), 1.0e18))  # a float: numba's math.floor is an int64
    f = x - fl
    a = np.int64(np.int32(fl - n * np.floor(fl * inv_n))) & mask
    return (f if (f >= 0.0) & (f <= 1.0) else 0.0), a, (a + 1 if a + 1 < n else 0)


@njit(cache=True, error_model="numpy")
def _repeat_taps(n, uu, vv, su, ou, sv, ov, w, h, off, fx, fy, i0, i1, r0, r1, ia, ib, ic, id_,
                 w00, w01, w10, w11):
    """:func:`_bilinear_taps` of points [0, n) at (s, t) = (u·su + ou, v·sv + ov), u and v from
    ``uu`` and ``vv``, in one level (``w`` × ``h`` texels, both powers of two, wrap
    ``repeat``, its texels from offset ``off``): the tap offsets ``off`` + 3·texel into
    ``ia`` … ``id_`` and the weights into ``w00`` … ``w11``, as :func:`_phong_rgb_run`'s
    per-point loop writes them, bitwise.

    The same operations, each axis in a loop of its own with few streams and selects for
    the branches (a NaN fraction's 0, the wrap of i + 1), so that LLVM vectorises them; the
    per-point loop, one call of :func:`_bilinear_taps` with its mode tests and integer
    divisions, does not vectorise."""
    fw = float(w)
    fh = float(h)
    inv_w = 1.0 / fw
    inv_h = 1.0 / fh
    mw = np.int64(w - 1)
    mh = np.int64(h - 1)
    for r in range(n):
        fx[r], i0[r], i1[r] = _repeat_axis((uu[r] * su + ou) * fw - 0.5, w, mw, inv_w)
    for r in range(n):
        fy[r], r0[r], r1[r] = _repeat_axis((1.0 - (vv[r] * sv + ov)) * fh - 0.5, h, mh, inv_h)
    for r in range(n):
        top = r0[r] * w
        bottom = r1[r] * w
        ia[r] = off + (top + i0[r]) * 3
        ib[r] = off + (top + i1[r]) * 3
        ic[r] = off + (bottom + i0[r]) * 3
        id_[r] = off + (bottom + i1[r]) * 3
    for r in range(n):
        a = fx[r]
        b = fy[r]
        w00[r] = (1.0 - a) * (1.0 - b)
        w01[r] = a * (1.0 - b)
        w10[r] = (1.0 - a) * b
        w11[r] = a * b


@njit(cache=True, error_model="numpy")
def _phong_rgb_run(j0, j1, y, m, fid_row, bary_row, point_of, gh, tq_f, n_lights, filtered,
                   geometry, tx, acc_f, fs, isc):
    """The textured terms of pixels ``j0`` … ``j1 − 1`` of a row (:func:`texture_row`'s
    arguments), a run of Phong pixels of one material m whose textures are all RGB, bilinear
    or trilinear, in a three-channel render: the same sums as :func:`texture_row`'s per-pixel
    loop, in the same order per pixel, but a stage at a time over the run (u, v and their
    derivatives; each texture's level of detail; each level's taps and weights; the texel
    blend; each term's Q and its product with the texel) in short loops over structure-of-
    arrays scratch ``fs`` (≥ :data:`RUN_FIELDS`, W) float64 and ``isc`` (≥ :data:`RUN_INDICES`,
    W) int64. The per-pixel loop is one long dependent chain per pixel (floor, conversion,
    index, gather, blend) in a body too large for the processor to overlap two pixels; these
    loops are short, so consecutive pixels' chains overlap, and LLVM can vectorise several.

    The Phong light sum adds g_L · B_L for every light, where the per-pixel loop skips
    g_L = 0: the same value, since the sums start at +0, a sum of +0 and ±0 is +0, and a
    product 0 · B (B finite, the tables are bounded) is ±0."""
    n = j1 - j0
    # unsigned indices throughout (uint64 with uint64 only: numba makes a mixed sum float):
    # no check for a negative (from-the-end) index, which LLVM cannot rule out here
    u1, u2, u3 = np.uint64(1), np.uint64(2), np.uint64(3)
    u9 = np.uint64(9)
    faces = geometry.faces.reshape(geometry.faces.size)
    mt = tx.material_texture
    uvs = tx.uvs.reshape(tx.uvs.size)
    uv_map = tx.uv_map
    texels = tx.texels
    level_offset = tx.level_offset
    level_width = tx.level_width
    level_height = tx.level_height
    ba_f = tx.basis_ambient.reshape(tx.basis_ambient.size)
    bl_f = tx.basis_lights.reshape(tx.basis_lights.size)
    b_row = tx.material_basis[m]
    uu = fs[0]
    vv = fs[1]
    dudx = fs[2]
    dvdx = fs[3]
    dudy = fs[4]
    dvdy = fs[5]
    frac = fs[6]
    t0 = fs[7]
    t1 = fs[8]
    t2 = fs[9]
    w00 = fs[10]
    w01 = fs[11]
    w10 = fs[12]
    w11 = fs[13]
    fx = fs[14]  # _repeat_taps' fractions and tap pairs
    fy = fs[15]
    qr = fs[16:25]  # a term's Q per point, then its products with the texel
    g_row = fs[25]  # one light's factor per point
    lev = isc[0]
    ia = isc[1]
    ib = isc[2]
    ic = isc[3]
    id_ = isc[4]
    i0 = isc[5]
    i1 = isc[6]
    r0 = isc[7]
    r1 = isc[8]
    uj0 = np.uint64(j0)
    lod = tx.material_lod[m]
    # u, v (and their derivatives) a face at a time: its vertices' UVs loaded once, and per
    # pixel a loop LLVM vectorises
    r0_ = 0
    while r0_ < n:
        f = fid_row[j0 + r0_]
        r1_ = r0_ + 1
        while r1_ < n and fid_row[np.uint64(j0 + r1_)] == f:
            r1_ += 1
        uf = np.uint64(f)
        v0 = u2 * np.uint64(faces[u3 * uf])
        v1 = u2 * np.uint64(faces[u3 * uf + u1])
        v2 = u2 * np.uint64(faces[u3 * uf + u2])
        ua, va = uvs[v0], uvs[v0 + u1]
        ub, vb = uvs[v1], uvs[v1 + u1]
        uc, vc = uvs[v2], uvs[v2 + u1]
        for r in range(np.uint64(r0_), np.uint64(r1_)):
            j = uj0 + r
            b1 = bary_row[u2 * j]
            b2 = bary_row[u2 * j + u1]
            b0 = 1.0 - b1 - b2
            uu[r] = b0 * ua + b1 * ub + b2 * uc
            vv[r] = b0 * va + b1 * vb + b2 * vc
        if lod:
            g0, g1, g2 = uv_map[uf, 0], uv_map[uf, 1], uv_map[uf, 2]
            g3, g4, g5 = uv_map[uf, 3], uv_map[uf, 4], uv_map[uf, 5]
            g6, g7, g8 = uv_map[uf, 6], uv_map[uf, 7], uv_map[uf, 8]
            for r in range(r0_, r1_):
                dudx[r], dvdx[r], dudy[r], dvdy[r] = _uv_derivatives(
                    g0, g1, g2, g3, g4, g5, g6, g7, g8, j0 + r + 0.5, y)
        r0_ = r1_
    looked_up = -1
    for e in range(3):
        ti = mt[m, e]
        if ti < 0:
            continue
        if ti != looked_up:  # ka defaults to kd's texture: one lookup for both
            first = tx.tex_first[ti]
            wrap = tx.tex_wrap[ti]
            trilinear = tx.tex_filter[ti] == TRILINEAR
            su = tx.tex_transform[ti, 0]
            sv = tx.tex_transform[ti, 1]
            ou = tx.tex_transform[ti, 2]
            ov = tx.tex_transform[ti, 3]
            if trilinear:
                n_levels = tx.tex_levels[ti]
                w0 = level_width[first]
                h0 = level_height[first]
                for r in range(n):
                    l0, fr = _level_of_detail(w0, h0, n_levels, su, sv, dudx[r], dvdx[r],
                                              dudy[r], dvdy[r])
                    lev[r] = first + l0
                    frac[r] = fr
            else:
                for r in range(n):
                    lev[r] = first
                    frac[r] = 0.0
            w_first = level_width[first]
            h_first = level_height[first]
            repeat_taps = (not trilinear and wrap == REPEAT and w_first & (w_first - 1) == 0
                           and h_first & (h_first - 1) == 0)
            for lv in range(2 if trilinear else 1):
                if repeat_taps:
                    _repeat_taps(n, uu, vv, su, ou, sv, ov, w_first, h_first,
                                 level_offset[first], fx, fy, i0, i1, r0, r1, ia, ib, ic, id_,
                                 w00, w01, w10, w11)
                else:
                    for r in range(n):
                        if lv and not frac[r] > 0.0:
                            continue
                        le = np.uint64(lev[r] + lv)
                        a, b, c, d, wa, wb, wc, wd = _bilinear_taps(
                            level_width[le], level_height[le], wrap, uu[r] * su + ou,
                            vv[r] * sv + ov)
                        off = level_offset[le]
                        ia[r] = off + a * 3
                        ib[r] = off + b * 3
                        ic[r] = off + c * 3
                        id_[r] = off + d * 3
                        w00[r] = wa
                        w01[r] = wb
                        w10[r] = wc
                        w11[r] = wd
                for r in range(n):
                    if lv and not frac[r] > 0.0:
                        continue
                    ua = np.uint64(ia[r])
                    ub = np.uint64(ib[r])
                    uc = np.uint64(ic[r])
                    ud = np.uint64(id_[r])
                    wa = w00[r]
                    wb = w01[r]
                    wc = w10[r]
                    wd = w11[r]
                    red = wa * texels[ua] + wb * texels[ub] + wc * texels[uc] + wd * texels[ud]
                    green = (wa * texels[ua + u1] + wb * texels[ub + u1]
                             + wc * texels[uc + u1] + wd * texels[ud + u1])
                    blue = (wa * texels[ua + u2] + wb * texels[ub + u2]
                            + wc * texels[uc + u2] + wd * texels[ud + u2])
                    if lv:
                        weight = frac[r]
                        t0[r] += weight * red
                        t1[r] += weight * green
                        t2[r] += weight * blue
                    else:
                        weight = 1.0 - frac[r]
                        t0[r] = 0.0 + weight * red
                        t1[r] = 0.0 + weight * green
                        t2[r] = 0.0 + weight * blue
            looked_up = ti
        if e == 0:  # Q = the ambient basis table, the run's constant
            o = 9 * b_row
            qa0, qa1, qa2 = ba_f[o], ba_f[o + 1], ba_f[o + 2]
            qa3, qa4, qa5 = ba_f[o + 3], ba_f[o + 4], ba_f[o + 5]
            qa6, qa7, qa8 = ba_f[o + 6], ba_f[o + 7], ba_f[o + 8]
            for r in range(n):
                a = u3 * (uj0 + np.uint64(r))
                x0 = t0[r]
                x1 = t1[r]
                x2 = t2[r]
                acc_f[a] += x0 * qa0 + x1 * qa3 + x2 * qa6
                acc_f[a + u1] += x0 * qa1 + x1 * qa4 + x2 * qa7
                acc_f[a + u2] += x0 * qa2 + x1 * qa5 + x2 * qa8
            continue
        # diffuse or specular: Q per point into nine rows (Q[k, c] in qr[3·k + c]), then each
        # channel's product with the texel, then the sums into acc, each stage a loop of few
        # streams that LLVM vectorises (the light loop inside one pixel loop kept it scalar,
        # its Q block spilled); per pixel the same sums in the same order
        ue = np.uint64(e - 1)
        if filtered:  # Q per Phong point, with the shadows' spectral transmittances
            for r in range(n):
                o = u9 * (u2 * np.uint64(point_of[uj0 + np.uint64(r)]) + ue)  # (W, 2, 3, 3)
                for c in range(9):
                    qr[c, r] = tq_f[o + np.uint64(c)]
        else:  # Q = Σ_L g_L · B_L, from +0 as the per-pixel loop sums it
            ob = 9 * n_lights * (2 * b_row + e - 1)  # (B, 2, L, 3, 3)
            if n_lights == 0:
                for c in range(9):
                    qr[c, :n] = 0.0
            for li in range(n_lights):
                gh_l = gh[li, e - 1]
                for r in range(n):
                    g_row[r] = gh_l[np.uint64(point_of[uj0 + np.uint64(r)])]
                for c in range(9):
                    b = bl_f[ob + 9 * li + c]
                    qc = qr[c]
                    if li == 0:
                        for r in range(n):
                            qc[r] = 0.0 + g_row[r] * b
                    else:
                        for r in range(n):
                            qc[r] += g_row[r] * b
        for c in range(3):  # the product of channel c, in place of Q[0, c]
            p = qr[c]
            q1 = qr[3 + c]
            q2 = qr[6 + c]
            for r in range(n):
                p[r] = t0[r] * p[r] + t1[r] * q1[r] + t2[r] * q2[r]
        p0 = qr[0]
        p1 = qr[1]
        p2 = qr[2]
        for r in range(n):
            a = u3 * (uj0 + np.uint64(r))
            acc_f[a] += p0[r]
            acc_f[a + u1] += p1[r]
            acc_f[a + u2] += p2[r]


@njit(cache=True, error_model="numpy")
def texture_row(i, fid_row, bary_row, point_of, gh, tq, n_lights, geometry, tx, acc, q, texel):
    """Add the textured terms of every pixel of row ``i`` whose material has a texture to
    ``acc`` (W, C) (module docstring). ``point_of`` (W,) the Phong point of each pixel (its
    column of ``gh`` (≥ L, 3, ·), the row's light factors after visibility), or, in a scene
    with transmitting surfaces, its row of ``tq`` (≥ K, 2, 3, C), the diffuse and specular Q
    summed over the lights with each light's spectral shadow transmittance
    (:func:`~engine.kernels.lighting.filtered_terms`); ``q`` (3, C) and ``texel`` (≥ K,) are
    scratch. Called for the opaque G-buffer and for each transmitting layer alike.

    Written for speed (docs/benchmarks.md, "Textures"): no helper takes an array (each such
    call counts references, atomically, per pixel), texel reads use unsigned indices, and the
    common case, three channels and an RGB texel, sums each Q in nine scalars; every branch
    adds the same terms in the same order as the general loops."""
    width, nch = acc.shape
    faces = geometry.faces
    face_material = geometry.face_material
    face_shading = geometry.face_shading
    face_back = geometry.face_back
    # the bundle's arrays as locals: an attribute read in a loop would count a reference
    mt = tx.material_texture
    uvs = tx.uvs
    uv_map = tx.uv_map
    tex_spectral = tx.tex_spectral
    face_row = tx.face_row
    face_colours = tx.face_colours
    vertex_row = tx.vertex_row
    vc = tx.vertex_colours
    material_basis = tx.material_basis
    basis_ambient = tx.basis_ambient
    basis_lights = tx.basis_lights
    unit_ambient = tx.unit_ambient
    unit_lights = tx.unit_lights
    n_samples = tx.n_samples
    texels = tx.texels
    level_offset = tx.level_offset
    level_width = tx.level_width
    level_height = tx.level_height
    tex_first = tx.tex_first
    tex_levels = tx.tex_levels
    tex_channels = tx.tex_channels
    tex_wrap = tx.tex_wrap
    tex_filter = tx.tex_filter
    tex_transform = tx.tex_transform
    y = i + 0.5
    needs_lod = tx.material_lod
    filtered = tq.shape[0] > 0
    # RGB and XYZ-only renders (three channels) with an RGB texel: each Q a 3 × 3 block
    # (Q[k, c] at 3·k + c, contiguous in every table) summed in scalars, written out without
    # helpers (an array argument counts a reference per call); the same sums in the same
    # order as the general loops
    three = nch == 3
    acc_f = acc.reshape(acc.size)
    fc_f = face_colours.reshape(face_colours.size)
    vc_f = vc.reshape(vc.size)
    ba_f = basis_ambient.reshape(basis_ambient.size)
    bl_f = basis_lights.reshape(basis_lights.size)
    tq_f = tq.reshape(tq.size)
    vc_side = 27 * vc.shape[1]  # (2, R, 9 slots, 3): one side's rows
    # runs of Phong pixels of one material with RGB bilinear or trilinear textures in a
    # three-channel render go to _phong_rgb_run, a stage at a time
    fs = np.empty((RUN_FIELDS if three else 0, width))
    isc = np.empty((RUN_INDICES if three else 0, width), dtype=np.int64)
    # the row is walked in runs of one face (its material and shading read once a run);
    # consecutive runs of one material's Phong faces join into one _phong_rgb_run
    j0 = np.int64(0)  # not a literal 0: _phong_rgb_run would be compiled for Literal[int](0) too
    while j0 < width:
        f = fid_row[j0]
        face_end = j0 + 1
        while face_end < width and fid_row[np.uint64(face_end)] == f:  # unsigned: no wraparound
            face_end += 1
        if f < 0:
            j0 = face_end
            continue
        m = face_material[f]
        if mt[m, 0] < 0 and mt[m, 1] < 0 and mt[m, 2] < 0:
            j0 = face_end
            continue
        if three and face_shading[f] == 2:
            runs = True
            for e in range(3):
                ti = mt[m, e]
                if ti >= 0 and (tex_spectral[ti] or tex_channels[ti] != 3
                                or tex_filter[ti] == NEAREST):
                    runs = False
            if runs:
                run_end = face_end
                last = f
                while run_end < width:
                    f1 = fid_row[np.uint64(run_end)]
                    if f1 != last:
                        if f1 < 0 or face_material[f1] != m or face_shading[f1] != 2:
                            break
                        last = f1
                    run_end += 1
                _phong_rgb_run(j0, run_end, y, m, fid_row, bary_row, point_of, gh, tq_f,
                               n_lights, filtered, geometry, tx, acc_f, fs, isc)
                j0 = run_end
                continue
        for j in range(j0, face_end):
            b1 = bary_row[2 * j]
            b2 = bary_row[2 * j + 1]
            b0 = 1.0 - b1 - b2
            v0 = faces[f, 0]
            v1 = faces[f, 1]
            v2 = faces[f, 2]
            u = b0 * uvs[v0, 0] + b1 * uvs[v1, 0] + b2 * uvs[v2, 0]
            v = b0 * uvs[v0, 1] + b1 * uvs[v1, 1] + b2 * uvs[v2, 1]
            dudx = dvdx = dudy = dvdy = 0.0
            if needs_lod[m]:
                dudx, dvdx, dudy, dvdy = _uv_derivatives(
                    uv_map[f, 0], uv_map[f, 1], uv_map[f, 2], uv_map[f, 3], uv_map[f, 4],
                    uv_map[f, 5], uv_map[f, 6], uv_map[f, 7], uv_map[f, 8], j + 0.5, y)
            mode = face_shading[f]
            looked_up = -1
            k_ch = 0
            for e in range(3):
                ti = mt[m, e]
                if ti < 0:
                    continue
                spectral = tex_spectral[ti]
                nk = 1 if spectral else 3
                if ti != looked_up:  # ka defaults to kd's texture: one lookup for both
                    # sample_texture's lookup, written out: see its docstring
                    k_ch = tex_channels[ti]
                    first = tex_first[ti]
                    wrap = tex_wrap[ti]
                    filt = tex_filter[ti]
                    su = tex_transform[ti, 0]
                    sv = tex_transform[ti, 1]
                    s = u * su + tex_transform[ti, 2]
                    t = v * sv + tex_transform[ti, 3]
                    if filt == NEAREST:
                        a = level_offset[first] + k_ch * _nearest_tap(
                            level_width[first], level_height[first], wrap, s, t)
                        for ch in range(k_ch):
                            texel[ch] = texels[a + ch]
                    else:
                        lev = first
                        frac = 0.0
                        if filt == TRILINEAR:
                            l0, frac = _level_of_detail(level_width[first],
                                                        level_height[first], tex_levels[ti],
                                                        su, sv, dudx, dvdx, dudy, dvdy)
                            lev = first + l0
                        for lv in range(2 if frac > 0.0 else 1):
                            weight = frac if lv else 1.0 - frac
                            ia, ib, ic, id_, w00, w01, w10, w11 = _bilinear_taps(
                                level_width[lev + lv], level_height[lev + lv], wrap, s, t)
                            off = level_offset[lev + lv]
                            # unsigned indices: no check for a negative (from-the-end) index
                            ua = np.uint64(off + ia * k_ch)
                            ub = np.uint64(off + ib * k_ch)
                            uc = np.uint64(off + ic * k_ch)
                            ud = np.uint64(off + id_ * k_ch)
                            if k_ch == 3:
                                one = np.uint64(1)
                                two = np.uint64(2)
                                red = (w00 * texels[ua] + w01 * texels[ub] + w10 * texels[uc]
                                       + w11 * texels[ud])
                                green = (w00 * texels[ua + one] + w01 * texels[ub + one]
                                         + w10 * texels[uc + one] + w11 * texels[ud + one])
                                blue = (w00 * texels[ua + two] + w01 * texels[ub + two]
                                        + w10 * texels[uc + two] + w11 * texels[ud + two])
                                if lv:
                                    texel[0] += weight * red
                                    texel[1] += weight * green
                                    texel[2] += weight * blue
                                else:
                                    texel[0] = 0.0 + weight * red
                                    texel[1] = 0.0 + weight * green
                                    texel[2] = 0.0 + weight * blue
                                continue
                            for uch in range(np.uint64(k_ch)):
                                val = (w00 * texels[ua + uch] + w01 * texels[ub + uch]
                                       + w10 * texels[uc + uch] + w11 * texels[ud + uch])
                                texel[uch] = (texel[uch] if lv else 0.0) + weight * val
                    looked_up = ti
                if three and not spectral:
                    if mode == 0 or (mode == 2 and (e == 0 or filtered)):
                        if mode == 0:
                            o = 9 * (3 * face_row[f] + e)  # (R, 9 slots, 3)
                            q0, q1, q2 = fc_f[o], fc_f[o + 1], fc_f[o + 2]
                            q3, q4, q5 = fc_f[o + 3], fc_f[o + 4], fc_f[o + 5]
                            q6, q7, q8 = fc_f[o + 6], fc_f[o + 7], fc_f[o + 8]
                        elif e == 0:
                            o = 9 * material_basis[m]
                            q0, q1, q2 = ba_f[o], ba_f[o + 1], ba_f[o + 2]
                            q3, q4, q5 = ba_f[o + 3], ba_f[o + 4], ba_f[o + 5]
                            q6, q7, q8 = ba_f[o + 6], ba_f[o + 7], ba_f[o + 8]
                        else:
                            o = 9 * (2 * point_of[j] + e - 1)  # (W, 2, 3, 3)
                            q0, q1, q2 = tq_f[o], tq_f[o + 1], tq_f[o + 2]
                            q3, q4, q5 = tq_f[o + 3], tq_f[o + 4], tq_f[o + 5]
                            q6, q7, q8 = tq_f[o + 6], tq_f[o + 7], tq_f[o + 8]
                    elif mode == 1:
                        side = vc_side if face_back[f] else 0
                        oa = side + 9 * (3 * vertex_row[v0] + e)
                        ob = side + 9 * (3 * vertex_row[v1] + e)
                        oc = side + 9 * (3 * vertex_row[v2] + e)
                        q0 = b0 * vc_f[oa] + b1 * vc_f[ob] + b2 * vc_f[oc]
                        q1 = b0 * vc_f[oa + 1] + b1 * vc_f[ob + 1] + b2 * vc_f[oc + 1]
                        q2 = b0 * vc_f[oa + 2] + b1 * vc_f[ob + 2] + b2 * vc_f[oc + 2]
                        q3 = b0 * vc_f[oa + 3] + b1 * vc_f[ob + 3] + b2 * vc_f[oc + 3]
                        q4 = b0 * vc_f[oa + 4] + b1 * vc_f[ob + 4] + b2 * vc_f[oc + 4]
                        q5 = b0 * vc_f[oa + 5] + b1 * vc_f[ob + 5] + b2 * vc_f[oc + 5]
                        q6 = b0 * vc_f[oa + 6] + b1 * vc_f[ob + 6] + b2 * vc_f[oc + 6]
                        q7 = b0 * vc_f[oa + 7] + b1 * vc_f[ob + 7] + b2 * vc_f[oc + 7]
                        q8 = b0 * vc_f[oa + 8] + b1 * vc_f[ob + 8] + b2 * vc_f[oc + 8]
                    else:  # Phong diffuse or specular: Q = Σ_L f_L · B_L
                        k = point_of[j]
                        o = 9 * n_lights * (2 * material_basis[m] + e - 1)  # (B, 2, L, 3, 3)
                        q0 = q1 = q2 = q3 = q4 = q5 = q6 = q7 = q8 = 0.0
                        for li in range(n_lights):
                            g = gh[li, e - 1, k]
                            if g == 0.0:
                                continue
                            ol = o + 9 * li
                            q0 += g * bl_f[ol]
                            q1 += g * bl_f[ol + 1]
                            q2 += g * bl_f[ol + 2]
                            q3 += g * bl_f[ol + 3]
                            q4 += g * bl_f[ol + 4]
                            q5 += g * bl_f[ol + 5]
                            q6 += g * bl_f[ol + 6]
                            q7 += g * bl_f[ol + 7]
                            q8 += g * bl_f[ol + 8]
                    t0 = texel[0]
                    t1 = texel[1]
                    t2 = texel[2]
                    acc_f[3 * j] += t0 * q0 + t1 * q3 + t2 * q6
                    acc_f[3 * j + 1] += t0 * q1 + t1 * q4 + t2 * q7
                    acc_f[3 * j + 2] += t0 * q2 + t1 * q5 + t2 * q8
                    continue
                if mode == 0:  # FLAT
                    r = face_row[f]
                    for kk in range(nk):
                        for c in range(nch):
                            q[kk, c] = face_colours[r, 3 * e + kk, c]
                elif mode == 1:  # GOURAUD
                    side = 1 if face_back[f] else 0
                    r0 = vertex_row[v0]
                    r1 = vertex_row[v1]
                    r2 = vertex_row[v2]
                    for kk in range(nk):
                        s_ = 3 * e + kk
                        for c in range(nch):
                            q[kk, c] = (b0 * vc[side, r0, s_, c] + b1 * vc[side, r1, s_, c]
                                        + b2 * vc[side, r2, s_, c])
                else:
                    k = point_of[j]
                    b = material_basis[m]
                    if e == 0:
                        for kk in range(nk):
                            for c in range(nch):
                                q[kk, c] = unit_ambient[c] if spectral else basis_ambient[b, kk, c]
                    elif filtered:
                        for kk in range(nk):
                            for c in range(nch):
                                q[kk, c] = tq[k, e - 1, kk, c]
                    else:
                        for kk in range(nk):
                            for c in range(nch):
                                q[kk, c] = 0.0
                        for li in range(n_lights):
                            g = gh[li, e - 1, k]
                            if g == 0.0:
                                continue
                            if spectral:
                                for c in range(nch):
                                    q[0, c] += g * unit_lights[li, c]
                            else:
                                for kk in range(3):
                                    for c in range(nch):
                                        q[kk, c] += g * basis_lights[b, e - 1, li, kk, c]
                if spectral:
                    for c in range(min(k_ch, n_samples)):
                        acc[j, c] += texel[c] * q[0, c]
                else:
                    t0 = texel[0]
                    t1 = texel[1]
                    t2 = texel[2]
                    for c in range(nch):
                        acc[j, c] += t0 * q[0, c] + t1 * q[1, c] + t2 * q[2, c]

        j0 = face_end

@njit(cache=True, error_model="numpy")
def textured_transmittance(kt_texture, kt_basis, texels, levels, tex, transform, uvs, faces, m,
                           f, b1, b2, dudx, dvdx, dudy, dvdy, texel, out, multiply):
    """Material m's textured transmittance at barycentrics (b1, b2) of face f, in the render's
    C = ``out.shape[0]`` channels, from the ``kt_*`` fields of an
    :class:`~engine.kernels.visibility.Occluders` (``faces`` its faces; the arrays, not the
    bundle: a call passing the bundle would pass every one of its arrays, and cost compile
    time at each call site): the texel t at the point's UV
    (:func:`sample_texture`, the derivatives per raster pixel for trilinear filtering, 0:
    level 0, the full-resolution image), then

        RGB texel:       kt_c = clip(Σ_k t_k · kt_basis[m, k, c], 0, 1)
        spectral texel:  kt_c = clip(t_c, 0, 1)    (c < its K channels, 0 beyond)

    (the channels beyond the N samples are the XYZ ones of a ``samples+xyz`` layout, which
    the passes integrate from the samples afterwards). ``out`` = kt, or with ``multiply``
    ``out`` ⊙= kt; ``texel`` (≥ K,) is scratch. Not inlined: the shadow rays and the layer
    compositing share one compiled copy."""
    ti = kt_texture[m]
    v0 = faces[f, 0]
    v1 = faces[f, 1]
    v2 = faces[f, 2]
    b0 = 1.0 - b1 - b2
    u = b0 * uvs[v0, 0] + b1 * uvs[v1, 0] + b2 * uvs[v2, 0]
    v = b0 * uvs[v0, 1] + b1 * uvs[v1, 1] + b2 * uvs[v2, 1]
    k = tex[2, ti]
    tr = transform
    sample_texture(texels, levels[0], levels[1], levels[2], tex[0, ti], tex[1, ti], k,
                   tex[3, ti], tex[4, ti], tr[ti, 0], tr[ti, 1], tr[ti, 2], tr[ti, 3], u, v,
                   dudx, dvdx, dudy, dvdy, texel)
    spectral = tex[5, ti] != 0
    basis = kt_basis
    t0 = texel[0]
    t1 = texel[1] if k > 1 else 0.0
    t2 = texel[2] if k > 2 else 0.0
    for c in range(out.shape[0]):
        if spectral:
            x = texel[c] if c < k else 0.0
        else:
            x = t0 * basis[m, 0, c] + t1 * basis[m, 1, c] + t2 * basis[m, 2, c]
        x = min(max(x, 0.0), 1.0)
        out[c] = out[c] * x if multiply else x
