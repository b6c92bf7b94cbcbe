"""Shading passes: the lighting equation (:mod:`engine.kernels.lighting`) at flat faces,
Gouraud vertices and the pixels of the G-buffer.

* :func:`shade_points` evaluates the equation (bit for bit
  :func:`~engine.kernels.lighting.phong_radiance`) at a list of points: the centroid of each
  flat face, each vertex of a Gouraud face.
* Both run their work in parts on threads (:mod:`engine.kernels.threads`: why not
  ``prange``).
* :func:`shade_pixels` is the deferred shading pass over the G-buffer: flat faces copy their
  face colour, Gouraud faces interpolate their vertex colours, Phong faces interpolate the
  position and the normal and evaluate the equation per pixel; then one store pass writes
  the shaded channels (XYZ, or linear sRGB in RGB mode), their conversion under a 3×3 matrix
  (linear sRGB, or XYZ) and, on request, the per-pixel spectrum.

Two-sided lighting: a face seen from behind (:func:`back_facing`) is shaded with its normals
flipped towards the viewer, so a thin surface shows, on each side, the light that falls on
that side.

Bundles: :class:`Geometry`, :class:`PointColours`, :class:`Frame`, and the lighting bundles
of :mod:`engine.kernels.lighting`. How the loops are written for the vectorizer, and why:
docs/design.md, "Kernels".
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit, prange

from . import check_cache
from .lighting import (BLINN, FACE, FNX, FNY, FNZ, HAS_SPECULAR, NX, NY, NZ, OX, OY, OZ,
                       POINT_FIELDS, PX, PY, PZ, SHININESS, SIGN, shade_row, shadow_light_rows)
from .texturing import (TRILINEAR, no_texturing, texture_row, textured_transmittance,
                        uv_derivatives)
from .threads import run_parts, uncounted
from .visibility import lights_above_facet, shadow_origin

FLAT, GOURAUD, PHONG = 0, 1, 2
FLOAT32_MAX = float(np.finfo(np.float32).max)

Geometry = namedtuple("Geometry", "positions vertex_normals faces face_normals face_material "
                                  "face_shading face_back face_object")
Geometry.__doc__ = """The scene's meshes concatenated, world space, C-contiguous:
``positions`` and ``vertex_normals`` (V, 3) float64; ``faces`` (F, 3) int64; ``face_normals``
(F, 3) float64; ``face_material`` (F,) int32; ``face_shading`` (F,) int8 (FLAT, GOURAUD,
PHONG); ``face_back`` (F,) bool, seen from behind; ``face_object`` (F,) int32, index into
``scene.objects``."""

Points = namedtuple("Points", "position normal material origin facet face vertex")
Points.__doc__ = """K points for :func:`shade_points`: ``position``, unit ``normal`` (turned to
the side shaded), shadow-ray ``origin`` and ``facet`` (K, 3) float64; ``material`` (K,) int32; ``face``
and ``vertex`` (K,) int64, what the point's shadow rays skip (−1: nothing), see
:class:`~engine.kernels.lighting.SurfacePoint`."""

Surfaces = namedtuple("Surfaces", "face_id bary layer_face layer_bary")
Surfaces.__doc__ = """What each pixel shows: the G-buffer of the nearest opaque surface,
``face_id`` (H, W) int32 (−1: background) and ``bary`` (H, W, 2) float64 perspective-correct
b1, b2 (:mod:`engine.kernels.raster`); and the transmitting layers in front of it, nearest
first: ``layer_face`` (M, H, W) int32 and ``layer_bary`` (M, H, W, 2) (M = 0: none)."""

Polygons = namedtuple("Polygons", "face_polygon offsets edges vxy viw usable")
Polygons.__doc__ = """What scanline Gouraud (``[render] gouraud = "scanline"``) needs, or empty
arrays (``face_polygon`` of length 0: barycentric Gouraud): ``face_polygon`` (F,) int64, the
polygon of each face; ``offsets`` (P + 1,) int64 and ``edges`` (E, 2) int64, polygon p's
boundary edges (vertex pairs) ``edges[offsets[p]:offsets[p + 1]]``; ``vxy`` (V, 2) float64
raster positions of the vertices and ``viw`` (V,) float64 their interpolation weights (1/depth
for perspective-correct interpolation, 1 for affine or orthographic); ``usable`` (P,) bool,
every vertex of the polygon in front of the near plane (else its faces fall back to
barycentric interpolation). See :func:`scanline_weights`."""

PointColours = namedtuple("PointColours", "face vertex")
PointColours.__doc__ = """Radiance computed ahead of the pixel pass, float32: ``face`` (F, C)
at flat faces (or (0, C)), ``vertex`` (2, V, C) at Gouraud vertices, side 0 for faces seen
from the front and 1 from behind (or (2, 0, C))."""

Frame = namedtuple("Frame", "shaded converted spectrum object_id n_spectrum conversion clamp row_order")
Frame.__doc__ = """The shading pass's outputs, C-contiguous: ``shaded`` (H, W, 3) float32, the
last three table channels (XYZ; linear sRGB in RGB mode), and ``converted`` (H, W, 3) float32,
their image under ``conversion`` (3, 3) (linear sRGB; XYZ in RGB mode);
``spectrum`` (H, W, n_spectrum) float32, the first ``n_spectrum`` channels (0: none);
``object_id`` (H, W) int32; ``clamp`` bool, clamp to the float32 range and count (False when
:func:`frame_bound` has shown no value can exceed it); ``row_order`` (H,) int64, the order
rows are shaded in (bands of :data:`SHADE_BAND` rows spread over the image:
:func:`~engine.kernels.raster.interleaved_bands`)."""

SHADE_BAND = 32
"""Image rows a band of the shading pass's row order (``Frame.row_order``). Bands of 8 to
32 rows made 1080p frames of 328k triangles take 0.89–0.96 × the time of single interleaved
rows, those of 20k triangles 0.96–1.00 ×; 32 rows make 34 bands at 1080p, enough to balance
two threads."""


def back_facing_numpy(positions, faces, face_normals, view):
    """:func:`back_facing` in numpy, for small meshes (:data:`~engine.kernels.NUMPY_BELOW`):
    the same products summed in the same order, so the same values."""
    if view.perspective:
        t = view.eye - positions[faces[:, 0]]
        tx, ty, tz = t[:, 0], t[:, 1], t[:, 2]
    else:
        tx, ty, tz = view.direction
    return face_normals[:, 0] * tx + face_normals[:, 1] * ty + face_normals[:, 2] * tz < 0.0


@njit(cache=True, error_model="numpy", parallel=True)
def back_facing(positions, faces, face_normals, view):
    """``(F,)`` bool: faces the viewer sees from behind (face normal · (eye − vertex 0) < 0, or
    · view direction for an orthographic camera). A plane's facing is the same at every
    point, so one vertex decides."""
    nf = faces.shape[0]
    out = np.empty(nf, dtype=np.bool_)
    eye = view.eye
    view_dir = view.direction
    perspective = view.perspective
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


_CHUNK = 256
"""Points per chunk of :func:`shade_points`."""


def shade_points(points, view, lights, materials, tables, occluders, out, kt):
    """The lighting equation at the K :class:`Points` (the value of
    :func:`~engine.kernels.lighting.phong_radiance` at each, bit for bit); writes ``out``
    (K, C) float32. In a render with transmitting surfaces (``tables.xyz_weights`` has rows)
    the last three channels are then the XYZ of the first N (:func:`contract_xyz`).

    Values beyond the float32 range (a coefficient or intensity near float64's limit) are
    clamped to it, so that the pixel pass never meets ±inf (and never makes inf − inf = NaN);
    returns how many were. ``kt``: the materials' transmittances, or None (no transmitting
    material; :func:`shade_pixels`). The points are shaded in chunks of :data:`_CHUNK` by the
    row pass the pixels run (:func:`~engine.kernels.lighting.shade_row`, its lean or full
    specialisation: no texture terms, ``no_texturing()``, when ``kt`` is given), so no kernel
    compiles the scalar equation; the chunks are shared among numba's number of threads
    (:func:`shade_point_chunks`, :func:`~engine.kernels.threads.run_parts`)."""
    check_cache()
    return run_parts(shade_point_chunks, points, view, lights, materials, tables, occluders, out,
                     None if kt is None else no_texturing(), kt)


@njit(cache=True, error_model="numpy", nogil=True)
def shade_point_chunks(part, parts, points, view, lights, materials, tables, occluders, out,
                       texturing, kt):
    """Part ``part`` of ``parts`` of :func:`shade_points`: its chunks part, part + parts, …;
    returns how many values it clamped. ``texturing`` and ``kt`` both None (the lean
    specialisation) or an inactive :class:`~engine.kernels.texturing.Texturing` and the
    transmittances (the full one)."""
    n_points = points.position.shape[0]
    nch = out.shape[1]
    n_chunks = (n_points + _CHUNK - 1) // _CHUNK
    contract = tables.xyz_weights.shape[0] > 0
    count = 0
    pt = np.zeros((POINT_FIELDS, _CHUNK))
    pt[SIGN] = 1.0  # the facet (FNX…) is the points' own: turned already
    pt_material = np.empty(_CHUNK, dtype=np.int32)
    idx = np.arange(_CHUNK)
    vertex = np.empty(_CHUNK, dtype=np.int64)
    gh = np.empty((max(lights.kind.shape[0], 1), 3, _CHUNK))
    acc = np.empty((_CHUNK, nch))
    no_tq = np.empty((0, 2, 3, nch))  # no textured terms at the points
    # the bundles' arrays taken out once: per point it would cost reference counts
    position, normal, origin, facet = points.position, points.normal, points.origin, points.facet
    material, face, skip_vertex = points.material, points.face, points.vertex
    has_specular, blinn, shininess = materials.has_specular, materials.blinn, materials.shininess
    for ch in range(part, n_chunks, parts):
        k0 = ch * _CHUNK
        n = min(n_points, k0 + _CHUNK) - k0
        for k in range(n):
            m = material[k0 + k]
            pt_material[k] = m
            for a in range(3):
                pt[PX + a, k] = position[k0 + k, a]
                pt[NX + a, k] = normal[k0 + k, a]
                pt[OX + a, k] = origin[k0 + k, a]
                pt[FNX + a, k] = facet[k0 + k, a]
            pt[HAS_SPECULAR, k] = 1.0 if has_specular[m] else 0.0
            pt[BLINN, k] = 1.0 if blinn[m] else 0.0
            pt[SHININESS, k] = shininess[m]
            pt[FACE, k] = float(face[k0 + k])
            vertex[k] = skip_vertex[k0 + k]
        shade_row(pt, pt_material, idx, n, view, lights, occluders, gh, tables, acc, texturing,
                  no_tq, kt, vertex)
        if contract:
            contract_xyz(acc, n, tables.xyz_weights)
        for k in range(n):
            for c in range(nch):
                v = acc[k, c]
                count += abs(v) > FLOAT32_MAX
                out[k0 + k, c] = min(max(v, -FLOAT32_MAX), FLOAT32_MAX)
    return count


@njit(cache=True, error_model="numpy")
def contract_xyz(acc, n_rows, weights):
    """Rows [0, n_rows) of ``acc`` (W, N + 3): the last three channels = the first N times
    ``weights`` (N, 3), the sampling's XYZ weights. Renders with transmitting surfaces shade
    N samples per pixel, because a product of spectra does not commute with the integral."""
    n = weights.shape[0]
    for j in range(n_rows):
        x = 0.0
        y = 0.0
        z = 0.0
        for c in range(n):
            v = acc[j, c]
            x += v * weights[c, 0]
            y += v * weights[c, 1]
            z += v * weights[c, 2]
        acc[j, n] = x
        acc[j, n + 1] = y
        acc[j, n + 2] = z


@njit(cache=True, error_model="numpy")
def store_row(i, acc, frame):
    """Write row i from ``acc`` (W, C): channels [0, n_spectrum) to the spectral buffer, the
    last three to ``frame.shaded`` and their image under ``frame.conversion`` to ``frame.converted``.

    With ``frame.clamp``, values are clamped to the float32 range and counted (returned):
    the tables are finite and bounded (:mod:`engine.tables`), so ``acc`` is finite in float64
    and only float32 overflow needs handling; spectral channels are never negative. Without
    it the loops are plain loads, products and stores, which LLVM vectorizes; returns 0."""
    width, nch = acc.shape
    n_spec = frame.n_spectrum
    clamp = frame.clamp
    to_other = frame.conversion
    acc_f = acc.reshape(acc.size)
    u_nch = np.uint64(nch)  # unsigned indices: see combine_terms
    u_off = np.uint64(nch - 3)  # the shaded channels: the last three
    u3 = np.uint64(3)
    changed = 0
    if n_spec > 0:
        spec_row = frame.spectrum[i].reshape(width * n_spec)
        u_spec = np.uint64(n_spec)
        for j in range(width):
            a = np.uint64(j) * u_nch
            b = np.uint64(j) * u_spec
            if clamp:
                for c in range(u_spec):
                    v = acc_f[a + c]
                    changed += v > FLOAT32_MAX
                    spec_row[b + c] = min(v, FLOAT32_MAX)
            else:
                for c in range(u_spec):
                    spec_row[b + c] = acc_f[a + c]
    shaded_row = frame.shaded[i].reshape(width * 3)
    converted_row = frame.converted[i].reshape(width * 3)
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
            shaded_row[b] = m0
            shaded_row[b + 1] = m1
            shaded_row[b + 2] = m2
            converted_row[b] = t00 * m0 + t01 * m1 + t02 * m2
            converted_row[b + 1] = t10 * m0 + t11 * m1 + t12 * m2
            converted_row[b + 2] = t20 * m0 + t21 * m1 + t22 * m2
        return 0
    if not clamp:  # the spectral channels in front (stride nch): plain loads and stores too
        for j in range(width):
            uj = np.uint64(j)
            a = uj * u_nch + u_off
            m0 = acc_f[a]
            m1 = acc_f[a + 1]
            m2 = acc_f[a + 2]
            b = uj * u3
            shaded_row[b] = m0
            shaded_row[b + 1] = m1
            shaded_row[b + 2] = m2
            converted_row[b] = t00 * m0 + t01 * m1 + t02 * m2
            converted_row[b + 1] = t10 * m0 + t11 * m1 + t12 * m2
            converted_row[b + 2] = t20 * m0 + t21 * m1 + t22 * m2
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
        shaded_row[b] = min(max(m0, -FLOAT32_MAX), FLOAT32_MAX)
        shaded_row[b + 1] = min(max(m1, -FLOAT32_MAX), FLOAT32_MAX)
        shaded_row[b + 2] = min(max(m2, -FLOAT32_MAX), FLOAT32_MAX)
        converted_row[b] = min(max(o0, -FLOAT32_MAX), FLOAT32_MAX)
        converted_row[b + 1] = min(max(o1, -FLOAT32_MAX), FLOAT32_MAX)
        converted_row[b + 2] = min(max(o2, -FLOAT32_MAX), FLOAT32_MAX)
    return changed


def frame_bound(tables, colours, to_other, layers: int = 0, texturing=None,
                texel_max: float = math.inf) -> bool:
    """Whether every value a frame can produce is provably below float32's largest, so the
    store pass may skip clamping (:func:`store_row`).

    A channel of the equation is ``A + Σ_L g_L·D_L + h_L·S_L`` with 0 ≤ g_L, h_L ≤ 1 (up to
    rounding: f ≤ 1, N·L ≤ 1, x^n ≤ 1), so its magnitude is at most ``|A| + Σ_L |D_L| + |S_L|``;
    flat and Gouraud pixels are (convex combinations of) such values, computed ahead (the
    :class:`PointColours`); the background is itself. The other output is ``to_other`` times
    the main channels. A pixel behind ``layers`` transmitting surfaces sums up to
    ``layers + 1`` such values (kt ≤ 1); with transmission its XYZ is integrated from the N
    samples (the weights' absolute row sums bound it). A 1 % margin covers the rounding.

    A textured frame (``texturing`` its :class:`~engine.kernels.texturing.Texturing`,
    ``texel_max`` the largest texel magnitude of its textures, :meth:`engine.textures.Texture.texel_max`;
    None and inf: the frame is not provably bounded) adds, per pixel, Σ_terms Σ_k t_k·Q[k, c]
    to the untextured value above (its tables hold 0 for textured coefficients): a filtered
    texel is a convex combination of texels, so |t_k| ≤ ``texel_max``, and Q is a basis table
    (ambient), Σ_L f_L times one (0 ≤ f_L ≤ 1, the transmittances of filtered shadow rays ≤ 1
    too), a coefficient-1 table for spectral texels, or a flat face's or (interpolated)
    Gouraud vertex's precomputed slots: :func:`_texture_bound` bounds their sum."""
    bound = float(np.abs(tables.background).max(initial=0.0))
    pixel = 0.0
    if tables.ambient.size:
        per_channel = (np.abs(tables.ambient) + np.abs(tables.diffuse).sum(axis=1)
                       + np.abs(tables.specular).sum(axis=1))
        pixel = float(per_channel.max())
    for values in colours:
        if values.size:
            pixel = max(pixel, float(np.abs(values).max()))
    if texturing is not None:
        pixel += _texture_bound(texturing, texel_max)
    bound = max(bound, pixel) * 1.01 * (layers + 1)
    if tables.xyz_weights.shape[0]:
        bound *= max(1.0, float(np.abs(tables.xyz_weights).sum(axis=0).max()))
    other = bound * float(np.abs(to_other).sum(axis=1).max())
    return bool(np.isfinite(bound) and bound < FLOAT32_MAX and other < FLOAT32_MAX)


def _texture_bound(texturing, texel_max: float) -> float:
    """An upper bound of |Σ_terms Σ_k t_k·Q[k, c]| over every channel c and pixel of a textured
    frame (:func:`frame_bound`): ``texel_max`` times the sum, over the sources of Q, of the
    largest over materials (or faces, vertices) and channels of Σ_k |Q[k, c]| (each term of
    a pixel takes its Q from one of them; summing all of them over-counts, safely)."""
    tx = texturing

    def most(a: np.ndarray, axes: tuple) -> float:
        return float(np.abs(a).sum(axis=axes).max(initial=0.0)) if a.size else 0.0

    q_sum = (most(tx.basis_ambient, (1,))  # (B, 3, C): Σ_k
             + 2.0 * most(tx.basis_lights, (2, 3))  # (B, 2, L, 3, C): Σ_L Σ_k, each term
             + float(np.abs(tx.unit_ambient).max(initial=0.0))
             + 2.0 * most(tx.unit_lights, (0,))  # (L, C): Σ_L
             + most(tx.face_colours, (1,))  # (R, 9, C): all slots
             + most(tx.vertex_colours, (2,)))  # (2, R, 9, C)
    return texel_max * q_sum


@njit(cache=True, error_model="numpy", inline="always")
def _blend_channels(dst, d0, src, s0, s1, s2, b0, b1, b2, n):
    """``dst[d0 + c] = b0·src[s0 + c] + b1·src[s1 + c] + b2·src[s2 + c]`` for c < n."""
    d = np.uint64(d0)
    u0 = np.uint64(s0)
    u1 = np.uint64(s1)
    u2 = np.uint64(s2)
    for c in range(np.uint64(n)):
        dst[d + c] = b0 * src[u0 + c] + b1 * src[u1 + c] + b2 * src[u2 + c]


@njit(cache=True, error_model="numpy", inline="always")
def _blend4(dst, d0, src, s0, s1, s2, s3, a0, a1, a2, a3, n):
    """``dst[d0 + c] = a0·src[s0 + c] + a1·src[s1 + c] + a2·src[s2 + c] + a3·src[s3 + c]``."""
    d = np.uint64(d0)
    u0 = np.uint64(s0)
    u1 = np.uint64(s1)
    u2 = np.uint64(s2)
    u3 = np.uint64(s3)
    for c in range(np.uint64(n)):
        dst[d + c] = a0 * src[u0 + c] + a1 * src[u1 + c] + a2 * src[u2 + c] + a3 * src[u3 + c]


@njit(cache=True, error_model="numpy")
def scanline_weights(p, x, y, polygons):
    """The classical Gouraud rule on polygon p at the raster point (x, y) (a pixel centre):
    the scanline y crosses the polygon's boundary edges; the nearest crossing at or left of x
    and the nearest right of it bound the span through the point; each crossing's value is
    interpolated along its edge, and the point's value across the span (Gouraud 1971; the
    lecture's Gouraud slide). With the weights ``viw`` = 1/w both interpolations are
    perspective-correct (values/w and 1/w interpolated, then divided); with 1 they are
    screen-space linear. Edges are half-open in y (min y ≤ y < max y), so a scanline through
    a vertex counts it once.

    Returns ``(ok, v0, v1, v2, v3, a0, a1, a2, a3)``: the four vertices (edge ends) and
    their weights, summing to 1; ok False where no crossing was found (the caller falls back
    to the triangle's barycentrics)."""
    vxy, viw, edges = polygons.vxy, polygons.viw, polygons.edges
    left = -np.inf
    right = np.inf
    la = lb = ra = rb = -1
    lt = rt = 0.0
    for e in range(polygons.offsets[p], polygons.offsets[p + 1]):
        a = edges[e, 0]
        b = edges[e, 1]
        ya = vxy[a, 1]
        yb = vxy[b, 1]
        if not ((ya <= y < yb) or (yb <= y < ya)):
            continue
        t = (y - ya) / (yb - ya)
        xe = vxy[a, 0] + t * (vxy[b, 0] - vxy[a, 0])
        if xe <= x:
            if xe > left:
                left, la, lb, lt = xe, a, b, t
        elif xe < right:
            right, ra, rb, rt = xe, a, b, t
    if la < 0 and ra < 0:
        return False, 0, 0, 0, 0, 0.0, 0.0, 0.0, 0.0
    if la < 0:  # the centre is on the span's end (rounding): one crossing gives the value
        left, la, lb, lt = right, ra, rb, rt
    elif ra < 0:
        right, ra, rb, rt = left, la, lb, lt
    span = right - left
    s = (x - left) / span if span > 0.0 else 0.0
    s = min(max(s, 0.0), 1.0)
    a0 = (1.0 - s) * (1.0 - lt) * viw[la]
    a1 = (1.0 - s) * lt * viw[lb]
    a2 = s * (1.0 - rt) * viw[ra]
    a3 = s * rt * viw[rb]
    total = a0 + a1 + a2 + a3
    if not total > 0.0:
        return False, 0, 0, 0, 0, 0.0, 0.0, 0.0, 0.0
    inv = 1.0 / total
    return True, la, lb, ra, rb, a0 * inv, a1 * inv, a2 * inv, a3 * inv


@njit(cache=True, error_model="numpy")
def gather_row(i, fid_row, bary_row, geometry, colours, polygons, shadow_lights, eps, background,
               acc, pt, pt_material, idx, materials):
    """Fill image row ``i`` for the shading pass: background pixels (``background`` (C,); an
    empty array leaves them alone: a layer pass) and flat and Gouraud pixels go straight into
    ``acc`` (W, C); Phong pixels become points of ``pt``, their pixel indices in ``idx``:
    position and unit normal interpolated (the normal renormalised, the face normal where
    the interpolated one vanishes, turned towards the viewer for faces seen from behind),
    the material's fields, and where ``shadow_lights`` (S, 4), the lights with shadows
    (:func:`~engine.kernels.lighting.shadow_light_rows`), has rows, the face normal, the
    side (±1), the face and the shadow-ray origin at the terminator (rows shade_row reads
    only for shadow rays; the origin only where some light may lie below the face's plane,
    :func:`~engine.kernels.visibility.lights_above_facet`, as elsewhere no ray starts
    there). Gouraud pixels follow :func:`scanline_weights` when ``polygons``
    (:class:`Polygons`) has faces. Returns the number of Phong points.

    The row is walked in runs of consecutive pixels of one face: a run loads its face's
    vertices and fields once, and its pixels only interpolate them."""
    width, nch = acc.shape
    acc_f = acc.reshape(acc.size)
    pos_f = geometry.positions.reshape(geometry.positions.size)
    vn_f = geometry.vertex_normals.reshape(geometry.vertex_normals.size)
    faces_f = geometry.faces.reshape(geometry.faces.size)
    fn_f = geometry.face_normals.reshape(geometry.face_normals.size)
    face_material = geometry.face_material
    face_shading = geometry.face_shading
    face_back = geometry.face_back
    fc_f = colours.face.reshape(colours.face.size)
    vc_f = colours.vertex.reshape(colours.vertex.size)
    side_stride = colours.vertex.shape[1] * nch
    shininess = materials.shininess
    blinn = materials.blinn
    has_specular = materials.has_specular
    fill_background = background.shape[0] > 0
    scanline = polygons.face_polygon.shape[0] > 0
    shadows = shadow_lights.shape[0] > 0
    un = np.uint64(nch)
    one = np.uint64(1)
    two = np.uint64(2)
    # rows of pt as 1-D views: indexed with unsigned ints, no negative-index wraparound
    px_row, py_row, pz_row = pt[PX], pt[PY], pt[PZ]
    nx_row, ny_row, nz_row = pt[NX], pt[NY], pt[NZ]
    spec_row, blinn_row, shin_row = pt[HAS_SPECULAR], pt[BLINN], pt[SHININESS]
    fnx_row, fny_row, fnz_row, sign_row = pt[FNX], pt[FNY], pt[FNZ], pt[SIGN]
    ox_row, oy_row, oz_row, face_row = pt[OX], pt[OY], pt[OZ], pt[FACE]
    k = 0
    j = 0
    while j < width:
        f = fid_row[j]
        run_end = j + 1
        while run_end < width and fid_row[np.uint64(run_end)] == f:  # unsigned: no wraparound
            run_end += 1
        if f < 0:
            if fill_background:
                for jj in range(j, run_end):
                    a = np.uint64(jj) * un
                    for c in range(un):
                        acc_f[a + c] = background[c]
            j = run_end
            continue
        uf = np.uint64(f)
        mode = face_shading[uf]
        v0 = faces_f[3 * uf]
        v1 = faces_f[3 * uf + 1]
        v2 = faces_f[3 * uf + 2]
        if mode == FLAT:
            s0 = uf * un
            for jj in range(j, run_end):
                a = np.uint64(jj) * un
                for c in range(un):
                    acc_f[a + c] = fc_f[s0 + c]
        elif mode == GOURAUD and nch == 3 and not scanline:
            # the three channels of the run's vertices loaded once; per pixel the sums of
            # _blend_channels, term for term (bitwise the same), in a loop without branches
            o = side_stride if face_back[uf] else 0
            s0 = np.uint64(o + v0 * 3)
            s1 = np.uint64(o + v1 * 3)
            s2 = np.uint64(o + v2 * 3)
            x0, y0, z0 = vc_f[s0], vc_f[s0 + 1], vc_f[s0 + 2]
            x1, y1, z1 = vc_f[s1], vc_f[s1 + 1], vc_f[s1 + 2]
            x2, y2, z2 = vc_f[s2], vc_f[s2 + 1], vc_f[s2 + 2]
            for jj in range(np.uint64(j), np.uint64(run_end)):
                b1 = bary_row[2 * jj]
                b2 = bary_row[2 * jj + 1]
                b0 = 1.0 - b1 - b2
                a = 3 * jj
                acc_f[a] = b0 * x0 + b1 * x1 + b2 * x2
                acc_f[a + 1] = b0 * y0 + b1 * y1 + b2 * y2
                acc_f[a + 2] = b0 * z0 + b1 * z1 + b2 * z2
        elif mode == GOURAUD:
            o = side_stride if face_back[uf] else 0
            for jj in range(j, run_end):
                a = jj * nch
                b1 = bary_row[2 * jj]
                b2 = bary_row[2 * jj + 1]
                b0 = 1.0 - b1 - b2
                done = False
                if scanline:
                    p = polygons.face_polygon[uf]
                    if polygons.usable[p]:
                        done, u0, u1, u2, u3, a0, a1, a2, a3 = scanline_weights(
                            p, jj + 0.5, i + 0.5, polygons)
                        if done:
                            _blend4(acc_f, a, vc_f, o + u0 * nch, o + u1 * nch, o + u2 * nch,
                                    o + u3 * nch, a0, a1, a2, a3, nch)
                if not done:
                    _blend_channels(acc_f, a, vc_f, o + v0 * nch, o + v1 * nch, o + v2 * nch,
                                    b0, b1, b2, nch)
        else:
            p0 = 3 * np.uint64(v0)
            p1 = 3 * np.uint64(v1)
            p2 = 3 * np.uint64(v2)
            x0, y0, z0 = pos_f[p0], pos_f[p0 + 1], pos_f[p0 + 2]
            x1, y1, z1 = pos_f[p1], pos_f[p1 + 1], pos_f[p1 + 2]
            x2, y2, z2 = pos_f[p2], pos_f[p2 + 1], pos_f[p2 + 2]
            nx0, ny0, nz0 = vn_f[p0], vn_f[p0 + 1], vn_f[p0 + 2]
            nx1, ny1, nz1 = vn_f[p1], vn_f[p1 + 1], vn_f[p1 + 2]
            nx2, ny2, nz2 = vn_f[p2], vn_f[p2 + 1], vn_f[p2 + 2]
            fnx = fn_f[3 * uf]
            fny = fn_f[3 * uf + 1]
            fnz = fn_f[3 * uf + 2]
            side = -1.0 if face_back[uf] else 1.0
            m = face_material[uf]
            spec = 1.0 if has_specular[m] else 0.0
            bl = 1.0 if blinn[m] else 0.0
            sh = shininess[m]
            ff = float(f)
            # the run's points are k0 + t for pixels j + t: affine unsigned indices and loops
            # with few streams each, which LLVM vectorizes (docs/design.md, "Kernels")
            uj = np.uint64(j)
            uk = np.uint64(k)
            n_run = np.uint64(run_end - j)
            for t in range(n_run):  # P and N
                ub = two * (uj + t)
                b1 = bary_row[ub]
                b2 = bary_row[ub + one]
                b0 = 1.0 - b1 - b2
                px_row[uk + t] = b0 * x0 + b1 * x1 + b2 * x2
                py_row[uk + t] = b0 * y0 + b1 * y1 + b2 * y2
                pz_row[uk + t] = b0 * z0 + b1 * z1 + b2 * z2
                nx = b0 * nx0 + b1 * nx1 + b2 * nx2
                ny = b0 * ny0 + b1 * ny1 + b2 * ny2
                nz = b0 * nz0 + b1 * nz1 + b2 * nz2
                nn = math.sqrt(nx * nx + ny * ny + nz * nz)
                ok = nn > 1e-12
                inv = 1.0 / nn
                # the products before the selection: with them inside it, LLVM sinks the
                # division into a branch and its vector loop is never entered (docs/design.md,
                # "A selection's operands computed before it")
                ux = nx * inv
                uy = ny * inv
                uz = nz * inv
                nx_row[uk + t] = side * (ux if ok else fnx)
                ny_row[uk + t] = side * (uy if ok else fny)
                nz_row[uk + t] = side * (uz if ok else fnz)
            for t in range(n_run):
                idx[uk + t] = np.int64(uj + t)
                pt_material[uk + t] = m
                spec_row[uk + t] = spec
                blinn_row[uk + t] = bl
                shin_row[uk + t] = sh
            if shadows:
                for t in range(n_run):
                    fnx_row[uk + t] = fnx
                    fny_row[uk + t] = fny
                    fnz_row[uk + t] = fnz
                    sign_row[uk + t] = side
                    face_row[uk + t] = ff
            # the shadow rays' origins at the terminator (P recomputed, bitwise the same), for
            # the faces some light may lie below: the others' rays all start at P + ε·f
            if shadows and not lights_above_facet(shadow_lights, side * fnx, side * fny,
                                                  side * fnz, x0, y0, z0, x1, y1, z1, x2, y2, z2):
                for t in range(n_run):
                    ub = two * (uj + t)
                    b1 = bary_row[ub]
                    b2 = bary_row[ub + one]
                    b0 = 1.0 - b1 - b2
                    px = b0 * x0 + b1 * x1 + b2 * x2
                    py = b0 * y0 + b1 * y1 + b2 * y2
                    pz = b0 * z0 + b1 * z1 + b2 * z2
                    ox, oy, oz = shadow_origin(px, py, pz, b0, b1, b2, (x0, y0, z0),
                                               (x1, y1, z1), (x2, y2, z2), (nx0, ny0, nz0),
                                               (nx1, ny1, nz1), (nx2, ny2, nz2), fnx, fny, fnz,
                                               side, eps)
                    ox_row[uk + t] = ox
                    oy_row[uk + t] = oy
                    oz_row[uk + t] = oz
            k += run_end - j
        j = run_end
    return k


@njit(cache=True, error_model="numpy", inline="always")
def _layer_transmittance(kt_texture, kt_basis, kt_texels, kt_levels, kt_tex, kt_tex_transform,
                         kt_uvs, kt_uv_map, faces, m, f, b1, b2, x, y, texel, out):
    """``out`` = the textured kt of material m where a layer of face f (barycentrics b1, b2)
    covers raster point (x, y): :func:`~engine.kernels.texturing.textured_transmittance` with
    the pixel's UV derivatives when the texture is trilinear. The arrays are the ``kt_*``
    fields and ``faces`` of the :class:`~engine.kernels.visibility.Occluders`, one by one (a
    call with the bundle, per pixel, costs its arrays' reference counts on threads)."""
    dudx = dvdx = dudy = dvdy = 0.0
    if kt_tex[4, kt_texture[m]] == TRILINEAR:
        dudx, dvdx, dudy, dvdy = uv_derivatives(kt_uv_map, f, x, y)
    # the argument types of the shadow rays' call (filter_transmittance, not literal bools):
    # one specialisation
    textured_transmittance(kt_texture, kt_basis, kt_texels, kt_levels, kt_tex, kt_tex_transform,
                           kt_uvs, faces, np.int64(m), np.int64(f), b1, b2, dudx, dvdx, dudy,
                           dvdy, texel[0:], out, np.bool_(False))


def shade_pixels(surfaces, geometry, colours, polygons, view, lights, materials, tables, occluders,
                 frame, texturing, kt):
    """Shading pass over the pixels' :class:`Surfaces` (the G-buffer of
    :mod:`engine.kernels.raster`, and transmitting layers in front of it): the parts of
    :func:`shade_pixel_rows` on numba's number of threads
    (:func:`~engine.kernels.threads.run_parts`).

    The C table channels are the per-pixel spectrum (``frame.n_spectrum`` samples, 0 when no
    spectral output is asked for) followed by the three main channels: XYZ in spectral and
    exact mode, linear sRGB in RGB mode. Writes every array of ``frame`` (:class:`Frame`) and
    returns the number of values clamped to the float32 range.

    Flat faces copy ``colours.face[f]``; Gouraud faces interpolate ``colours.vertex[side, v]``
    (side 1 for faces seen from behind) with the pixel's barycentrics, or along their
    polygon's edges and scanlines (``polygons``, :func:`scanline_weights`); Phong faces interpolate position and normal
    (renormalised; the face normal where the interpolated one vanishes) and evaluate the
    equation per pixel, a row at a time (:func:`~engine.kernels.lighting.shade_row`), with the
    shadow rays of the lights that cast shadows from the point's offset origin
    (:func:`~engine.kernels.visibility.shadow_origin`). Uncovered pixels get the background.
    Transmitting layers are shaded the same way, farthest first, each on top of what lies
    behind it: I = I_layer + kt ⊙ I_behind (``tables.transmit``, or a textured kt looked up
    at the layer's UV, ``occluders.kt_texture``); the XYZ channels of such a
    render are then integrated from the N samples (:func:`contract_xyz`). Rows are shaded in
    ``frame.row_order``, a contiguous part of that order a thread, so that each thread
    allocates its scratch once and its rows are spread over the image. With
    ``texturing.active`` the textured terms are added per pixel after the untextured ones
    (:func:`~engine.kernels.texturing.texture_row`; the tables hold 0 for textured
    coefficients), on the opaque surface and on each layer before it is composited, and
    before the XYZ channels are integrated.

    Feature bundles (docs/design.md, "Compiled once"): ``texturing``, the render's
    :class:`~engine.kernels.texturing.Texturing`, and ``kt`` (M, C), the materials'
    transmittances (``tables.transmit``; no rows without transmission), or both None in a
    render with no textured and no transmitting material. numba prunes the branches on
    ``is not None`` before it types the kernel, so the None specialisation leaves the code
    of textures and transmission (texture lookup; layers, filtered shadow rays, textured
    kt) out.
    """
    check_cache()
    return run_parts(shade_pixel_rows, surfaces, geometry, colours, polygons, view, lights,
                     materials, tables, occluders, frame, texturing, kt)


@njit(cache=True, error_model="numpy", nogil=True)
def shade_pixel_rows(part, parts, surfaces, geometry, colours, polygons, view, lights, materials,
                     tables, occluders, frame, texturing, kt):
    """Part ``part`` of ``parts`` of :func:`shade_pixels`: the rows
    ``frame.row_order[part·H // parts:(part + 1)·H // parts]``; returns how many values it
    clamped to the float32 range."""
    face_id, bary = surfaces.face_id, surfaces.bary
    height, width = face_id.shape
    background = tables.background
    nch = background.shape[0]
    row_order = frame.row_order
    face_object = geometry.face_object
    face_material = geometry.face_material
    n_layers = surfaces.layer_face.shape[0]
    contract = tables.xyz_weights.shape[0] > 0
    shadow_lights = shadow_light_rows(lights)
    eps = occluders.epsilon
    no_background = background[:0]
    textured = False
    n_texel = 3
    if texturing is not None:
        textured = texturing.active
        for ti in range(texturing.tex_channels.shape[0]):
            n_texel = max(n_texel, texturing.tex_channels[ti])
    filters = occluders.face_filter.shape[0] > 0
    kt_texture = occluders.kt_texture
    kt_textured = kt_texture.shape[0] > 0
    # a layer pixel's textured kt: the arrays as uncounted views (an argument's fields, held
    # for the whole call), which the per-pixel helper does not count
    kt_tex, kt_tex_transform = uncounted(occluders.kt_tex), uncounted(occluders.kt_tex_transform)
    kt_basis, kt_texels = uncounted(occluders.kt_basis), uncounted(occluders.kt_texels)
    kt_levels, kt_uvs = uncounted(occluders.kt_levels), uncounted(occluders.kt_uvs)
    kt_uv_map, occluder_faces = uncounted(occluders.kt_uv_map), uncounted(occluders.faces)
    kt_texture_view = uncounted(kt_texture)
    pt = np.empty((POINT_FIELDS, width))
    pt_material = np.empty(width, dtype=np.int32)
    idx = np.empty(width, dtype=np.int64)
    gh = np.empty((max(lights.kind.shape[0], 1), 3, width))
    acc = np.empty((width, nch))
    lacc = np.empty((width if n_layers else 0, nch))
    point_of = np.empty(width if textured else 0, dtype=np.int64)
    q = np.empty((3, nch if textured else 0))
    # textured Q per Phong point with the shadows' spectral T_L (transmitting scenes)
    tq = np.empty((width if textured and filters else 0, 2, 3, nch))
    texel = np.empty(n_texel if textured else 0)
    kt_texel = np.empty(nch if kt_textured else 0)  # a textured kt: its texel and kt
    kt_pixel = np.empty(nch if kt_textured else 0)
    no_vertex = np.empty(0, dtype=np.int64)  # a pixel's shadow rays skip no vertex
    count = 0
    for rr in range(part * height // parts, (part + 1) * height // parts):
        i = row_order[rr]
        fid_row = face_id[i]
        obj_row = frame.object_id[i]
        for j in range(width):
            f = fid_row[j]
            obj_row[j] = face_object[f] if f >= 0 else -1
        k = gather_row(i, fid_row, bary[i].reshape(2 * width), geometry, colours, polygons,
                       shadow_lights, eps, background, acc, pt, pt_material, idx, materials)
        shade_row(pt, pt_material, idx, k, view, lights, occluders, gh, tables, acc,
                  texturing, tq, kt, no_vertex)
        if texturing is not None and textured:
            for kk in range(k):
                point_of[idx[kk]] = kk
            texture_row(i, fid_row, bary[i].reshape(2 * width), point_of, gh, tq,
                        lights.kind.shape[0], geometry, texturing, acc, q, texel)
        if kt is not None:  # transmitting layers (None: an opaque render)
            for layer in range(n_layers - 1, -1, -1):  # farthest first
                lf_row = surfaces.layer_face[layer, i]
                any_layer = False
                for j in range(width):
                    if lf_row[j] >= 0:
                        any_layer = True
                        obj_row[j] = face_object[lf_row[j]]
                if not any_layer:
                    continue
                lb_row = surfaces.layer_bary[layer, i].reshape(2 * width)
                k = gather_row(i, lf_row, lb_row, geometry, colours, polygons, shadow_lights,
                               eps, no_background, lacc, pt, pt_material, idx, materials)
                shade_row(pt, pt_material, idx, k, view, lights, occluders, gh, tables, lacc,
                          texturing, tq, kt, no_vertex)
                # the layer's own textures, at its barycentrics
                if texturing is not None and textured:
                    for kk in range(k):
                        point_of[idx[kk]] = kk
                    texture_row(i, lf_row, lb_row, point_of, gh, tq, lights.kind.shape[0],
                                geometry, texturing, lacc, q, texel)
                for j in range(width):  # I = I_layer + kt ⊙ I_behind
                    f = lf_row[j]
                    if f >= 0:
                        m = face_material[f]
                        if kt_textured and kt_texture[m] >= 0:
                            _layer_transmittance(kt_texture_view, kt_basis, kt_texels, kt_levels,
                                                 kt_tex, kt_tex_transform, kt_uvs, kt_uv_map,
                                                 occluder_faces, m, f, lb_row[2 * j],
                                                 lb_row[2 * j + 1], j + 0.5, i + 0.5, kt_texel,
                                                 kt_pixel)
                            for c in range(nch):
                                acc[j, c] = lacc[j, c] + kt_pixel[c] * acc[j, c]
                            continue
                        for c in range(nch):
                            acc[j, c] = lacc[j, c] + kt[m, c] * acc[j, c]
        if contract:
            contract_xyz(acc, width, tables.xyz_weights)
        count += store_row(i, acc, frame)
    return count
