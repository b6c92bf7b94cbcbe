"""The Phong lighting equation, evaluated by numba kernels on C channels.

For a surface point P with unit normal N, unit view vector V and material m,

    I_c = A[m, c] + Σ_L  g_L · D[m, L, c] + h_L · S[m, L, c]
    g_L = f_L · max(N·L, 0)
    h_L = f_L · spec_L,   spec_L = max(V·R, 0)^n  (Phong, R = 2N(N·L) − L)
                          or        max(N·H, 0)^n  (Blinn, H = (L + V)/|L + V|)
    f_L = min(1 / (c1 + c2·d + c3·d²), 1)  (1 for directional lights)

with spec_L = 0 wherever N·L ≤ 0 (OpenGL), and the channel tables
A = ka ⊙ Ia, D = kd ⊙ I_L, S = ks ⊙ I_L built by :mod:`engine.tables` from the sampled
spectra (C = N samples), the RGB-mode colours (C = 3), or — because the equation is linear in
each table — the same products already contracted with the XYZ weights (C = 3 XYZ values:
integrating to XYZ commutes with the sum over terms, so an XYZ-only spectral render costs
per pixel what an RGB render costs and gives the same XYZ as shading N samples and then
integrating). The geometric factors g_L and h_L are computed once per point and shared by all
channels.

Edge conventions (all finite, no NaN; each is a case in tests/test_extreme.py): ``x^0 = 1``
for x ≥ 0, 0^0 included, so shininess 0 gives spec = 1 wherever N·L > 0 — also where V·R ≤ 0
or H is undefined — and spec = 0 wherever N·L ≤ 0; ``x^n`` (repeated squaring for whole n up
to 4096, else ``exp(n·ln x)``) is exactly 1 at x = 1 for any n and underflows to 0 for huge
n (1e6), never NaN; a Blinn half-vector of zero length (light exactly opposite the viewer)
gives spec = 0 for n > 0; a point light at
distance 0 from the point contributes nothing (its direction is undefined; in the limit
along the surface N·L → 0); an attenuation denominator of 0, or below 1 (c1 = 0 with the
light very near), gives f = 1 (the clamp), never ∞. Two-sided lighting: a face seen from
behind is shaded with its normals flipped towards the viewer, so a thin surface shows, on
each side, the light that falls on that side.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

FLAT, GOURAUD, PHONG = 0, 1, 2
POINT, DIRECTIONAL = 0, 1

_TINY = 1e-300
FLOAT32_MAX = float(np.finfo(np.float32).max)


@njit(cache=True, error_model="numpy", parallel=True)
def back_facing(positions, faces, face_normals, eye, perspective, view_dir):
    """``(F,)`` bool: faces the viewer sees from behind (face normal · (eye − vertex 0) < 0, or
    · view direction for an orthographic camera); two-sided lighting flips their normals.
    A plane's facing is the same at every point, so one vertex decides."""
    nf = faces.shape[0]
    out = np.empty(nf, dtype=np.bool_)
    for f in prange(nf):
        if perspective:
            v = faces[f, 0]
            tx = eye[0] - positions[v, 0]
            ty = eye[1] - positions[v, 1]
            tz = eye[2] - positions[v, 2]
        else:
            tx = view_dir[0]
            ty = view_dir[1]
            tz = view_dir[2]
        out[f] = face_normals[f, 0] * tx + face_normals[f, 1] * ty + face_normals[f, 2] * tz < 0.0
    return out


# ---------------------------------------------------------------------------------------------
# How the kernels are written, and why (each point measured on the benchmark scene):
# * The equation is evaluated in passes over arrays of points ("structure of arrays"): one loop
#   per light over all the lit points of a row, with no branch that depends on the point, so
#   LLVM turns it into SIMD code (4 float64 lanes with AVX2). Guarded cases select their
#   result instead of branching; the values are those of the scalar formulas above.
# * error_model="numpy": a division is not checked for zero (Python's ZeroDivisionError check
#   keeps a loop scalar); every division here is guarded by a select.
# * Scalar hot loops index flat 1-D views: numba's multi-dimensional indexing costs more than
#   the arithmetic. SIMD loops index whole 2-D scratch arrays instead: LLVM must prove at run
#   time that a loop's output arrays do not overlap its inputs, and gives up (stays scalar)
#   for more than a few pairs of separate arrays.
# * Loops over channels from a data-dependent offset (a material's table row, a pixel's
#   accumulator) use unsigned indices: numba's wraparound of negative indices hides their
#   access pattern from the vectorizer. Indices proportional to the loop counter with a
#   constant stride (3·j) stay signed: an unsigned product may wrap, so LLVM cannot bound it.
# * Three channels (RGB, XYZ) have their own loops: a loop over 3 channels per point costs
#   more in loop set-up than in arithmetic.

# rows of the per-point scratch array `pt` (fields × points)
(_PX, _PY, _PZ, _NX, _NY, _NZ, _VX, _VY, _VZ, _FNX, _FNY, _FNZ, _SIGN, _HAS_SPEC, _BLINN,
 _SHININESS) = range(16)
_POINT_FIELDS = 16


@njit(cache=True, error_model="numpy")
def _view_vectors(pt, k_end, eye, perspective, view_dir):
    """Rows V of ``pt`` for points [0, k_end): unit vector to the eye (perspective) or the
    camera's view direction reversed (orthographic, ``view_dir``)."""
    ex, ey, ez = eye[0], eye[1], eye[2]
    dx, dy, dz = view_dir[0], view_dir[1], view_dir[2]
    if perspective:
        for k in range(k_end):
            vx = ex - pt[_PX, k]
            vy = ey - pt[_PY, k]
            vz = ez - pt[_PZ, k]
            vn = math.sqrt(vx * vx + vy * vy + vz * vz)
            ok = vn > _TINY
            inv = 1.0 / vn
            pt[_VX, k] = vx * inv if ok else dx
            pt[_VY, k] = vy * inv if ok else dy
            pt[_VZ, k] = vz * inv if ok else dz
    else:
        for k in range(k_end):
            pt[_VX, k] = dx
            pt[_VY, k] = dy
            pt[_VZ, k] = dz


@njit(cache=True, error_model="numpy")
def _light_factors(pt, k_end, li, light_kind, light_pos, light_dir, light_att, att_const,
                   with_spec, gh):
    """Geometric factors of light ``li`` at points [0, k_end): ``gh[0, k]`` = g_L and
    ``gh[1, k]`` = h_L of the module docstring (0 where the light does not reach the point);
    ``gh[2]`` is scratch. ``with_spec`` False (no point has a specular term): h_L = 0 and no
    specular work is done (the condition is loop-invariant, so LLVM makes two loops)."""
    point = light_kind[li] == POINT
    attenuate = point and not att_const[li]
    c1, c2, c3 = light_att[li, 0], light_att[li, 1], light_att[li, 2]
    qx, qy, qz = light_pos[li, 0], light_pos[li, 1], light_pos[li, 2]
    ux, uy, uz = light_dir[li, 0], light_dir[li, 1], light_dir[li, 2]
    for k in range(k_end):
        if point:
            lx = qx - pt[_PX, k]
            ly = qy - pt[_PY, k]
            lz = qz - pt[_PZ, k]
            d = math.sqrt(lx * lx + ly * ly + lz * lz)
            reach = d > 1e-12
            inv_d = 1.0 / d
            lx *= inv_d
            ly *= inv_d
            lz *= inv_d
            if attenuate:
                denom = c1 + c2 * d + c3 * d * d
                f = 1.0 if denom <= 1.0 else 1.0 / denom
            else:
                f = 1.0  # folded into the tables
        else:
            lx = ux
            ly = uy
            lz = uz
            reach = True
            f = 1.0
        nx = pt[_NX, k]
        ny = pt[_NY, k]
        nz = pt[_NZ, k]
        ndotl = nx * lx + ny * ly + nz * lz
        lit = reach and ndotl > 0.0
        gh[0, k] = f * ndotl if lit else 0.0
        if not with_spec:
            gh[1, k] = 0.0
            continue
        vx = pt[_VX, k]
        vy = pt[_VY, k]
        vz = pt[_VZ, k]
        # Blinn: x = N·H with H = (L + V)/|L + V|; Phong: x = V·R with R = 2N(N·L) − L
        hx = lx + vx
        hy = ly + vy
        hz = lz + vz
        hn = math.sqrt(hx * hx + hy * hy + hz * hz)
        xb = (nx * hx + ny * hy + nz * hz) / hn if hn > 1e-12 else 0.0
        xp = (vx * (2.0 * ndotl * nx - lx) + vy * (2.0 * ndotl * ny - ly)
              + vz * (2.0 * ndotl * nz - lz))
        x = xb if pt[_BLINN, k] != 0.0 else xp
        spec_on = lit and pt[_HAS_SPEC, k] != 0.0
        gh[1, k] = f if spec_on else 0.0
        gh[2, k] = min(max(x, 0.0), 1.0)
    if not with_spec:
        return
    # x^n (see _power); 1 at x = 1 and for n = 0 (0^0 = 1). A scalar pass over the points that
    # need it: exp and log have no SIMD form here (no SVML).
    for k in range(k_end):
        h = gh[1, k]
        if h > 0.0:
            x = gh[2, k]
            n = pt[_SHININESS, k]
            if n != 0.0 and x < 1.0:
                gh[1, k] = h * _power(x, n)


@njit(cache=True, error_model="numpy", inline="always")
def _power(x, n):
    """x^n for 0 ≤ x < 1 and n > 0: by repeated squaring for a whole n up to 4096 (at most 24
    products, relative error below n·2⁻⁵² like exp(n·ln x); several times faster than the two
    libm calls), else exp(n·ln x). 0 at x = 0; underflows to 0, never NaN."""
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


@njit(cache=True, error_model="numpy")
def _combine(pt_material, idx, k_end, gh_all, amb, diff, spec, acc):
    """Rows ``idx[k]`` of ``acc`` (W, C) = I of the module docstring for points [0, k_end),
    from the factors ``gh_all`` (L, 3, K) and the C-contiguous channel tables;
    ``pt_material`` (K,) int32. Terms are added in the order of the scalar equation: ambient,
    then per light diffuse and specular."""
    nch = acc.shape[1]
    n_lights = gh_all.shape[0]
    a_f = amb.reshape(amb.size)
    d_f = diff.reshape(diff.size)
    s_f = spec.reshape(spec.size)
    acc_f = acc.reshape(acc.size)
    if nch == 3:
        for k in range(k_end):
            m = pt_material[k]
            o = 3 * m
            a0 = a_f[o]
            a1 = a_f[o + 1]
            a2 = a_f[o + 2]
            o = 3 * n_lights * m
            for li in range(n_lights):
                g = gh_all[li, 0, k]
                h = gh_all[li, 1, k]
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
        m = np.uint64(pt_material[k])
        base = np.uint64(idx[k]) * u_nch
        o = m * u_nch
        for c in range(u_nch):
            acc_f[base + c] = a_f[o + c]
        o = m * u_lights * u_nch
        for li in range(n_lights):
            g = gh_all[li, 0, k]
            h = gh_all[li, 1, k]
            if g != 0.0:
                for c in range(u_nch):
                    acc_f[base + c] += g * d_f[o + c]
            if h > 0.0:
                for c in range(u_nch):
                    acc_f[base + c] += h * s_f[o + c]
            o += u_nch


@njit(cache=True, error_model="numpy")
def _store_row(i, acc, n_spec, to_other, clamp, out_main, out_other, out_spec):
    """Write row i from ``acc`` (W, C): channels [0, n_spec) to the spectral buffer, the last
    three to ``out_main`` and their image under ``to_other`` (3×3) to ``out_other``.

    With ``clamp``, values are clamped to the float32 range and counted (returned): the
    tables are finite and bounded (:mod:`engine.tables`), so ``acc`` is finite in float64 and
    only float32 overflow needs handling; spectral channels are never negative. Without it
    (the caller has bounded every value below float32's largest, :func:`frame_bound`) the
    loops are plain loads, products and stores, which LLVM vectorizes; returns 0."""
    width, nch = acc.shape
    acc_f = acc.reshape(acc.size)
    u_nch = np.uint64(nch)  # unsigned indices: see _combine
    u_off = np.uint64(n_spec)
    u3 = np.uint64(3)
    changed = 0
    if n_spec > 0:
        spec_row = out_spec[i].reshape(width * n_spec)
        for j in range(width):
            a = np.uint64(j) * u_nch
            b = np.uint64(j) * u_off
            if clamp:
                for c in range(u_off):
                    v = acc_f[a + c]
                    changed += v > FLOAT32_MAX
                    spec_row[b + c] = min(v, FLOAT32_MAX)
            else:
                for c in range(u_off):
                    spec_row[b + c] = acc_f[a + c]
    main_row = out_main[i].reshape(width * 3)
    other_row = out_other[i].reshape(width * 3)
    t00, t01, t02 = to_other[0, 0], to_other[0, 1], to_other[0, 2]
    t10, t11, t12 = to_other[1, 0], to_other[1, 1], to_other[1, 2]
    t20, t21, t22 = to_other[2, 0], to_other[2, 1], to_other[2, 2]
    if not clamp and nch == 3:
        # indices 3·j with a constant stride: LLVM bounds them and vectorizes (not with an
        # unsigned product, which may wrap, nor with the stride nch known only at run time)
        for j in range(width):
            b = 3 * j
            m0 = acc_f[b]
            m1 = acc_f[b + 1]
            m2 = acc_f[b + 2]
            main_row[b] = m0
            main_row[b + 1] = m1
            main_row[b + 2] = m2
            other_row[b] = t00 * m0 + t01 * m1 + t02 * m2
            other_row[b + 1] = t10 * m0 + t11 * m1 + t12 * m2
            other_row[b + 2] = t20 * m0 + t21 * m1 + t22 * m2
        return 0
    for j in range(width):
        uj = np.uint64(j)
        a = uj * u_nch + u_off
        m0 = acc_f[a]
        m1 = acc_f[a + 1]
        m2 = acc_f[a + 2]
        o0 = t00 * m0 + t01 * m1 + t02 * m2
        o1 = t10 * m0 + t11 * m1 + t12 * m2
        o2 = t20 * m0 + t21 * m1 + t22 * m2
        changed += ((abs(m0) > FLOAT32_MAX) + (abs(m1) > FLOAT32_MAX) + (abs(m2) > FLOAT32_MAX))
        b = uj * u3
        main_row[b] = min(max(m0, -FLOAT32_MAX), FLOAT32_MAX)
        main_row[b + 1] = min(max(m1, -FLOAT32_MAX), FLOAT32_MAX)
        main_row[b + 2] = min(max(m2, -FLOAT32_MAX), FLOAT32_MAX)
        other_row[b] = min(max(o0, -FLOAT32_MAX), FLOAT32_MAX)
        other_row[b + 1] = min(max(o1, -FLOAT32_MAX), FLOAT32_MAX)
        other_row[b + 2] = min(max(o2, -FLOAT32_MAX), FLOAT32_MAX)
    return changed


def frame_bound(amb, diff, spec, background, face_colour, vertex_colour, to_other) -> bool:
    """Whether every value a frame can produce is provably below float32's largest, so the
    store pass may skip clamping (:func:`_store_row`).

    A channel of the equation is ``A + Σ_L g_L·D_L + h_L·S_L`` with 0 ≤ g_L, h_L ≤ 1 (up to
    rounding: f ≤ 1, N·L ≤ 1, x^n ≤ 1), so its magnitude is at most ``|A| + Σ_L |D_L| + |S_L|``;
    flat and Gouraud pixels are (convex combinations of) such values, computed ahead;
    the background is itself. The other output is ``to_other`` times the main channels.
    A 1 % margin covers the rounding."""
    bound = float(np.abs(background).max(initial=0.0))
    if amb.size:
        per_channel = np.abs(amb) + np.abs(diff).sum(axis=1) + np.abs(spec).sum(axis=1)
        bound = max(bound, float(per_channel.max()))
    for colours in (face_colour, vertex_colour):
        if colours.size:
            bound = max(bound, float(np.abs(colours).max()))
    bound *= 1.01
    other = bound * float(np.abs(to_other).sum(axis=1).max())
    return bool(np.isfinite(bound) and bound < FLOAT32_MAX and other < FLOAT32_MAX)


@njit(cache=True, error_model="numpy")
def _unit_normals(pt, k_end):
    """Normalise the interpolated normals in ``pt`` (the face normal, rows _FN*, where one
    vanishes) and turn them towards the viewer (row _SIGN = −1 for faces seen from behind)."""
    for k in range(k_end):
        nx = pt[_NX, k]
        ny = pt[_NY, k]
        nz = pt[_NZ, k]
        nn = math.sqrt(nx * nx + ny * ny + nz * nz)
        ok = nn > 1e-12
        inv = 1.0 / nn
        s = pt[_SIGN, k]
        pt[_NX, k] = s * (nx * inv if ok else pt[_FNX, k])
        pt[_NY, k] = s * (ny * inv if ok else pt[_FNY, k])
        pt[_NZ, k] = s * (nz * inv if ok else pt[_FNZ, k])


@njit(cache=True, error_model="numpy")
def _lighting(pt, pt_material, idx, k_end, eye, perspective, view_dir, light_kind, light_pos,
              light_dir, light_att, att_const, gh, amb, diff, spec, acc):
    """The equation at the ``k_end`` points of ``pt`` (P, unit N and material fields filled),
    into rows ``idx`` of ``acc``; ``gh`` (L, 3, ≥k_end) is scratch. The view vectors and the
    specular terms are computed only if some point has a specular term (the view vector
    enters nothing else)."""
    with_spec = False
    for k in range(k_end):
        if pt[_HAS_SPEC, k] != 0.0:
            with_spec = True
            break
    if with_spec:
        _view_vectors(pt, k_end, eye, perspective, view_dir)
    for li in range(light_kind.shape[0]):
        _light_factors(pt, k_end, li, light_kind, light_pos, light_dir, light_att, att_const,
                       with_spec, gh[li])
    _combine(pt_material, idx, k_end, gh, amb, diff, spec, acc)


@njit(cache=True, error_model="numpy", inline="always")
def _set_material(pt, k, m, shininess, blinn, has_spec):
    pt[_HAS_SPEC, k] = 1.0 if has_spec[m] else 0.0
    pt[_BLINN, k] = 1.0 if blinn[m] else 0.0
    pt[_SHININESS, k] = shininess[m]


@njit(cache=True, error_model="numpy", inline="always")
def _copy_channels(dst, d0, src, s0, n):
    """``dst[d0:d0 + n] = src[s0:s0 + n]`` (1-D arrays), as a SIMD loop: unsigned indices
    (see :func:`_combine`)."""
    d = np.uint64(d0)
    s = np.uint64(s0)
    for c in range(np.uint64(n)):
        dst[d + c] = src[s + c]


@njit(cache=True, error_model="numpy", inline="always")
def _blend_channels(dst, d0, src, s0, s1, s2, b0, b1, b2, n):
    """``dst[d0 + c] = b0·src[s0 + c] + b1·src[s1 + c] + b2·src[s2 + c]`` for c < n."""
    d = np.uint64(d0)
    u0 = np.uint64(s0)
    u1 = np.uint64(s1)
    u2 = np.uint64(s2)
    for c in range(np.uint64(n)):
        dst[d + c] = b0 * src[u0 + c] + b1 * src[u1 + c] + b2 * src[u2 + c]


_CHUNK = 256
"""Points per work item of :func:`shade_points`."""


@njit(cache=True, error_model="numpy", parallel=True)
def shade_points(points, normals, material, eye, perspective, view_dir, light_kind, light_pos,
                 light_dir, light_att, att_const, shininess, blinn, has_spec, amb, diff, spec, out):
    """Evaluate the equation at K points: ``points``, unit ``normals`` (K, 3), ``material``
    (K,); writes ``out`` (K, C) float32. Used for Gouraud vertices and flat-shaded faces."""
    n_points = points.shape[0]
    nch = out.shape[1]
    n_chunks = (n_points + _CHUNK - 1) // _CHUNK
    for ch in prange(n_chunks):
        k0 = ch * _CHUNK
        k_end = min(n_points, k0 + _CHUNK) - k0
        pt = np.empty((_POINT_FIELDS, _CHUNK))
        pt_material = np.empty(_CHUNK, dtype=np.int32)
        idx = np.arange(_CHUNK)
        gh = np.empty((max(light_kind.shape[0], 1), 3, _CHUNK))
        acc = np.empty((_CHUNK, nch))
        for k in range(k_end):
            for r in range(3):
                pt[_PX + r, k] = points[k0 + k, r]
                pt[_NX + r, k] = normals[k0 + k, r]
            m = material[k0 + k]
            pt_material[k] = m
            _set_material(pt, k, m, shininess, blinn, has_spec)
        _lighting(pt, pt_material, idx, k_end, eye, perspective, view_dir, light_kind, light_pos,
                  light_dir, light_att, att_const, gh, amb, diff, spec, acc)
        for k in range(k_end):
            for c in range(nch):
                out[k0 + k, c] = acc[k, c]


@njit(cache=True, error_model="numpy", parallel=True)
def shade_pixels(face_id, bary, positions, vertex_normals, faces, face_normals, face_material,
                 face_shading, face_back, face_colour, vertex_colour, eye, perspective, view_dir,
                 light_kind, light_pos, light_dir, light_att, att_const, shininess, blinn,
                 has_spec, amb, diff, spec, background, row_order, n_spec, to_other, clamp,
                 face_object, out_main, out_other, out_spec, out_object):
    """Shading pass over the G-buffer.

    The C = n_spec + 3 table channels are the per-pixel spectrum (n_spec samples, 0 when no
    spectral output is asked for) followed by the three "main" channels: XYZ in spectral and
    exact mode, linear sRGB in RGB mode. Writes ``out_main`` (H, W, 3), ``out_other``
    (H, W, 3) = ``to_other`` · main (linear sRGB from XYZ, or XYZ from RGB) and ``out_spec``
    (H, W, n_spec), all float32, so no per-frame colour conversion pass is needed, and
    ``out_object`` (H, W) int32, the object index of each pixel's face (−1: background).
    All arrays C-contiguous. Returns the number of values clamped to the float32 range
    (``clamp`` False: the caller has shown that none can exceed it, :func:`frame_bound`).

    Flat faces copy ``face_colour[f]``; Gouraud faces interpolate ``vertex_colour[side, v]``
    (side 1 for faces seen from behind); Phong faces interpolate position and normal
    (renormalised; the face normal where the interpolated one vanishes) and evaluate the
    equation per pixel. Uncovered pixels get ``background``. Rows are shaded in
    ``row_order``, in a fixed number of work items so that each allocates its scratch once.
    """
    height, width = face_id.shape
    nch = amb.shape[1] if amb.shape[0] > 0 else background.shape[0]
    # few work items: each allocates ~0.4 MB of scratch (fresh pages cost a fault each), and
    # the interleaved row order keeps even 16 items balanced
    n_items = min(height, 16)
    changed = np.zeros(n_items, dtype=np.int64)
    pos_f = positions.reshape(positions.size)
    vn_f = vertex_normals.reshape(vertex_normals.size)
    faces_f = faces.reshape(faces.size)
    fn_f = face_normals.reshape(face_normals.size)
    fc_f = face_colour.reshape(face_colour.size)
    vc_f = vertex_colour.reshape(vertex_colour.size)
    side_stride = vertex_colour.shape[1] * nch
    for item in prange(n_items):
        pt = np.empty((_POINT_FIELDS, width))
        pt_material = np.empty(width, dtype=np.int32)
        idx = np.empty(width, dtype=np.int64)
        gh = np.empty((max(light_kind.shape[0], 1), 3, width))
        acc = np.empty((width, nch))
        acc_f = acc.reshape(acc.size)
        count = 0
        for rr in range(item * height // n_items, (item + 1) * height // n_items):
            i = row_order[rr]
            fid_row = face_id[i]
            obj_row = out_object[i]
            bary_row = bary[i].reshape(2 * width)
            k = 0
            for j in range(width):
                f = fid_row[j]
                a = j * nch
                if f < 0:
                    obj_row[j] = -1
                    if nch == 3:
                        acc_f[a] = background[0]
                        acc_f[a + 1] = background[1]
                        acc_f[a + 2] = background[2]
                    else:
                        _copy_channels(acc_f, a, background, 0, nch)
                    continue
                obj_row[j] = face_object[f]
                b1 = bary_row[2 * j]
                b2 = bary_row[2 * j + 1]
                b0 = 1.0 - b1 - b2
                v0 = faces_f[3 * f]
                v1 = faces_f[3 * f + 1]
                v2 = faces_f[3 * f + 2]
                mode = face_shading[f]
                if mode == FLAT:
                    _copy_channels(acc_f, a, fc_f, f * nch, nch)
                elif mode == GOURAUD:
                    o = side_stride if face_back[f] else 0
                    _blend_channels(acc_f, a, vc_f, o + v0 * nch, o + v1 * nch, o + v2 * nch,
                                    b0, b1, b2, nch)
                else:
                    p0, p1, p2 = 3 * v0, 3 * v1, 3 * v2
                    pt[_PX, k] = b0 * pos_f[p0] + b1 * pos_f[p1] + b2 * pos_f[p2]
                    pt[_PY, k] = b0 * pos_f[p0 + 1] + b1 * pos_f[p1 + 1] + b2 * pos_f[p2 + 1]
                    pt[_PZ, k] = b0 * pos_f[p0 + 2] + b1 * pos_f[p1 + 2] + b2 * pos_f[p2 + 2]
                    pt[_NX, k] = b0 * vn_f[p0] + b1 * vn_f[p1] + b2 * vn_f[p2]
                    pt[_NY, k] = b0 * vn_f[p0 + 1] + b1 * vn_f[p1 + 1] + b2 * vn_f[p2 + 1]
                    pt[_NZ, k] = b0 * vn_f[p0 + 2] + b1 * vn_f[p1 + 2] + b2 * vn_f[p2 + 2]
                    pt[_FNX, k] = fn_f[3 * f]
                    pt[_FNY, k] = fn_f[3 * f + 1]
                    pt[_FNZ, k] = fn_f[3 * f + 2]
                    pt[_SIGN, k] = -1.0 if face_back[f] else 1.0
                    m = face_material[f]
                    pt_material[k] = m
                    _set_material(pt, k, m, shininess, blinn, has_spec)
                    idx[k] = j
                    k += 1
            _unit_normals(pt, k)
            _lighting(pt, pt_material, idx, k, eye, perspective, view_dir, light_kind, light_pos,
                      light_dir, light_att, att_const, gh, amb, diff, spec, acc)
            count += _store_row(i, acc, n_spec, to_other, clamp, out_main, out_other, out_spec)
        changed[item] = count
    return changed.sum()
