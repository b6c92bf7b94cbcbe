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

Lookup: :func:`sample_texture` (conventions in :mod:`engine.textures`). Trilinear filtering's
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
def _bilinear(texels, off, w, h, k, wrap, s, t, weight, out, add):
    """``out[:k] (+)= weight ×`` the bilinear blend of the four texel centres around (s, t)
    in the level of ``w`` × ``h`` texels at ``texels[off:]``."""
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
    i0 = _wrap(x0, w, wrap)
    i1 = _wrap(x0 + 1, w, wrap)
    r0 = _wrap(y0, h, wrap)
    r1 = _wrap(y0 + 1, h, wrap)
    a = off + (r0 * w + i0) * k
    b = off + (r0 * w + i1) * k
    c = off + (r1 * w + i0) * k
    d = off + (r1 * w + i1) * k
    w00 = (1.0 - fx) * (1.0 - fy)
    w01 = fx * (1.0 - fy)
    w10 = (1.0 - fx) * fy
    w11 = fx * fy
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
    Inlined, with the arrays as arguments: a call passing the bundle would copy it and count
    references to each of its arrays, per pixel."""
    s = u * su + ou
    t = v * sv + ov
    w0 = level_width[first]
    h0 = level_height[first]
    off0 = level_offset[first]
    if mode == NEAREST:
        i = _wrap(_floor_index(s * w0), w0, wrap)
        r = _wrap(_floor_index((1.0 - t) * h0), h0, wrap)
        a = off0 + (r * w0 + i) * k
        for ch in range(k):
            out[ch] = texels[a + ch]
        return
    if mode == BILINEAR:
        _bilinear(texels, off0, w0, h0, k, wrap, s, t, 1.0, out, False)
        return
    rho = max(math.hypot(dudx * su * w0, dvdx * sv * h0), math.hypot(dudy * su * w0, dvdy * sv * h0))
    top = float(n_levels - 1)
    lam = math.log2(rho) if rho > 0.0 else 0.0
    if not (lam > 0.0):  # magnification, or a NaN footprint: level 0
        lam = 0.0
    if lam > top:
        lam = top
    l0 = int(math.floor(lam))
    frac = lam - l0
    lev = first + l0
    _bilinear(texels, level_offset[lev], level_width[lev], level_height[lev], k, wrap, s, t,
              1.0 - frac, out, False)
    if frac > 0.0:
        lev += 1
        _bilinear(texels, level_offset[lev], level_width[lev], level_height[lev], k, wrap, s, t,
                  frac, out, True)


@njit(cache=True, error_model="numpy", inline="always")
def uv_derivatives(uv_map, f, x, y):
    """(∂u/∂x, ∂v/∂x, ∂u/∂y, ∂v/∂y) of face f at raster point (x, y), from its projective map
    (module docstring); NaN where the plane is seen edge-on (q = 0)."""
    g = uv_map[f]
    nu = g[0] * x + g[1] * y + g[2]
    nv = g[3] * x + g[4] * y + g[5]
    q = g[6] * x + g[7] * y + g[8]
    inv = 1.0 / (q * q)
    return ((g[0] * q - nu * g[6]) * inv, (g[3] * q - nv * g[6]) * inv,
            (g[1] * q - nu * g[7]) * inv, (g[4] * q - nv * g[7]) * inv)


@njit(cache=True, error_model="numpy")
def texture_row(i, fid_row, bary_row, point_of, gh, tq, n_lights, geometry, tx, acc, q, texel):
    """Add the textured terms of every pixel of row ``i`` whose material has a texture to
    ``acc`` (W, C) (module docstring). ``point_of`` (W,) the Phong point of each pixel (its
    column of ``gh`` (≥ L, 3, ·), the row's light factors after visibility), or, in a scene
    with transmitting surfaces, its row of ``tq`` (≥ K, 2, 3, C), the diffuse and specular Q
    summed over the lights with each light's spectral shadow transmittance
    (:func:`~engine.kernels.lighting.filtered_terms`); ``q`` (3, C) and ``texel`` (≥ K,) are
    scratch. Called for the opaque G-buffer and for each transmitting layer alike."""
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
    for j in range(width):
        f = fid_row[j]
        if f < 0:
            continue
        m = face_material[f]
        if mt[m, 0] < 0 and mt[m, 1] < 0 and mt[m, 2] < 0:
            continue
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
            dudx, dvdx, dudy, dvdy = uv_derivatives(uv_map, f, j + 0.5, y)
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
                k_ch = tex_channels[ti]
                sample_texture(texels, level_offset, level_width, level_height, tex_first[ti],
                               tex_levels[ti], k_ch, tex_wrap[ti], tex_filter[ti],
                               tex_transform[ti, 0], tex_transform[ti, 1], tex_transform[ti, 2],
                               tex_transform[ti, 3], u, v, dudx, dvdx, dudy, dvdy, texel)
                looked_up = ti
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
