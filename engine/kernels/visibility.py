"""Shadow rays: a bounding volume hierarchy over the scene's world-space triangles and the
traversal that tells whether (and through which transmitting surfaces) a point sees a light.

* :func:`build_bvh` — binned-SAH BVH (16 bins on each axis, leaves of at most 4 triangles
  where the surface area heuristic does not ask for fewer, depth at most 60), flattened into
  arrays (:class:`BVH`): built once per set of meshes and kept with them
  (:func:`engine.rendering._scene_meshes`).
* :func:`shadow_ray` — the ray from a shaded point's offset origin towards a light, traversed
  front to back with Möller–Trumbore ray–triangle tests in float64. Opaque faces end it
  (any-hit); the faces of transmitting materials are recorded, up to
  :data:`MAX_FILTER_HITS`, so that the caller can multiply their transmittances
  (:func:`filter_transmittance`).

Self-shadowing (docs/design.md, "Shadows"): a ray skips the shaded point's own face (or, from a
Gouraud vertex, every face using the vertex), and starts from an origin moved off the surface
(:func:`shadow_origin`): Hanika's shadow-terminator offset (Ray Tracing Gems II, ch. 4:
the interpolation of the point's projections onto the tangent planes of the face's vertices)
and then :data:`EPSILON_SCALE` × the scene's size along the face's geometric normal, on the
side being shaded.

Bundles: :class:`BVH` and :class:`Occluders` (the BVH with the face data the traversal needs).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit, prange

LEAF_SIZE = 4
"""Triangles per leaf below which a node is never split."""
MAX_LEAF = 16
"""A node of more triangles than this is always split (when its centroids differ)."""
BINS = 16
"""SAH bins per axis."""
MAX_DEPTH = 60
"""Deepest node of a BVH; the traversal stack holds STACK entries."""
STACK = 64
MAX_FILTER_HITS = 16
"""Transmitting surfaces a shadow ray records; a ray crossing more is treated as blocked."""
EPSILON_SCALE = 1e-7
"""Shadow-ray origin offset along the geometric normal, times the scene's bounding-box diagonal."""

BVH = namedtuple("BVH", "lo hi child count tris face")
BVH.__doc__ = """A flattened BVH over T triangles in N nodes: ``lo``, ``hi`` (N, 3) float64
node bounds; ``child`` (N,) int32, an inner node's left child (the right one follows it) or a
leaf's first triangle; ``count`` (N,) int32, a leaf's number of triangles (0: an inner node);
``tris`` (T, 9) float64, each triangle's v0, e1 = v1 − v0, e2 = v2 − v0 in leaf order;
``face`` (T,) int32, its face index. No nodes (N = 0): nothing can occlude."""

Occluders = namedtuple("Occluders", "lo hi child count tris face faces face_filter kt epsilon "
                                    "polygon")
Occluders.__doc__ = """What shadow rays are traced against: the fields of a :class:`BVH` (flat:
numba's parallel loops take no nested tuples); ``faces``
(F, 3) int64 the meshes' vertex indices (to skip a Gouraud vertex's faces); ``face_filter``
(F,) int32, the row of ``kt`` of a transmitting face, −1 for an opaque one (or (0,): every
face is opaque); ``kt`` (M, C) float64 the transmittance of each material in the render's
channels (or (0, C)); ``epsilon`` the origin offset in world units."""


def empty_bvh() -> BVH:
    return BVH(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.int32), np.zeros(0, np.int32),
               np.zeros((0, 9)), np.zeros(0, np.int32))


def make_occluders(bvh: BVH, faces: np.ndarray, face_filter: np.ndarray | None = None,
                   kt: np.ndarray | None = None, epsilon: float = 0.0, channels: int = 3,
                   polygon: np.ndarray | None = None) -> Occluders:
    """An :class:`Occluders` bundle: ``face_filter`` None for an all-opaque scene, ``polygon``
    None where a skipped face is skipped alone."""
    if face_filter is None:
        face_filter = np.zeros(0, np.int32)
        kt = np.zeros((0, channels))
    return Occluders(*bvh, np.ascontiguousarray(faces, dtype=np.int64),
                     np.ascontiguousarray(face_filter, dtype=np.int32),
                     np.ascontiguousarray(kt, dtype=np.float64), float(epsilon),
                     np.ascontiguousarray(np.zeros(0) if polygon is None else polygon,
                                          dtype=np.int64))


def no_occluders(channels: int) -> Occluders:
    """Occluders of a render that traces no shadow ray."""
    return make_occluders(empty_bvh(), np.zeros((0, 3), np.int64), channels=channels)


def build_bvh(positions: np.ndarray, faces: np.ndarray, use: np.ndarray | None = None) -> BVH:
    """BVH over the faces of a mesh (``positions`` (V, 3), ``faces`` (F, 3)); ``use`` (F,)
    bool selects faces (default all). Zero-area faces are left out (no ray can hit them)."""
    faces = np.asarray(faces, dtype=np.int64)
    ids = np.arange(faces.shape[0], dtype=np.int64) if use is None else np.flatnonzero(use)
    tri = np.asarray(positions, dtype=np.float64)[faces[ids]]
    e1 = tri[:, 1] - tri[:, 0]
    e2 = tri[:, 2] - tri[:, 0]
    keep = np.any(np.cross(e1, e2) != 0.0, axis=1)
    ids, tri, e1, e2 = ids[keep], tri[keep], e1[keep], e2[keep]
    if ids.size == 0:
        return empty_bvh()
    lo, hi, child, count, order = _build(np.ascontiguousarray(tri.min(axis=1)),
                                         np.ascontiguousarray(tri.max(axis=1)),
                                         np.ascontiguousarray(tri.mean(axis=1)))
    tris = np.ascontiguousarray(np.concatenate([tri[order, 0], e1[order], e2[order]], axis=1))
    return BVH(lo, hi, child, count, tris, ids[order].astype(np.int32))


@njit(cache=True, error_model="numpy", inline="always")
def _half_area(lx, ly, lz, hx, hy, hz):
    dx = hx - lx
    dy = hy - ly
    dz = hz - lz
    return dx * dy + dy * dz + dz * dx


@njit(cache=True, error_model="numpy")
def _build(tri_lo, tri_hi, centroid):
    """Binned-SAH build; returns (lo, hi, child, count, order): the node arrays and the
    triangles' order in the leaves."""
    n = centroid.shape[0]
    order = np.arange(n)
    max_nodes = 2 * n - 1
    lo = np.empty((max_nodes, 3))
    hi = np.empty((max_nodes, 3))
    child = np.zeros(max_nodes, dtype=np.int32)
    count = np.zeros(max_nodes, dtype=np.int32)
    st_node = np.empty(2 * MAX_DEPTH + 4, dtype=np.int64)
    st_s = np.empty(2 * MAX_DEPTH + 4, dtype=np.int64)
    st_e = np.empty(2 * MAX_DEPTH + 4, dtype=np.int64)
    st_d = np.empty(2 * MAX_DEPTH + 4, dtype=np.int64)
    bin_lo = np.empty((BINS, 3))
    bin_hi = np.empty((BINS, 3))
    bin_n = np.empty(BINS, dtype=np.int64)
    left_cost = np.empty(BINS)
    cl = np.empty(3)
    ch = np.empty(3)
    sp = 1
    st_node[0], st_s[0], st_e[0], st_d[0] = 0, 0, n, 0
    n_nodes = 1
    while sp > 0:
        sp -= 1
        node, s, e, depth = st_node[sp], st_s[sp], st_e[sp], st_d[sp]
        blx, bly, blz = np.inf, np.inf, np.inf
        bhx, bhy, bhz = -np.inf, -np.inf, -np.inf
        for i in range(s, e):
            t = order[i]
            blx = min(blx, tri_lo[t, 0])
            bly = min(bly, tri_lo[t, 1])
            blz = min(blz, tri_lo[t, 2])
            bhx = max(bhx, tri_hi[t, 0])
            bhy = max(bhy, tri_hi[t, 1])
            bhz = max(bhz, tri_hi[t, 2])
            for a in range(3):
                cl[a] = min(cl[a], centroid[t, a]) if i > s else centroid[t, a]
                ch[a] = max(ch[a], centroid[t, a]) if i > s else centroid[t, a]
        lo[node, 0], lo[node, 1], lo[node, 2] = blx, bly, blz
        hi[node, 0], hi[node, 1], hi[node, 2] = bhx, bhy, bhz
        cnt = e - s
        if cnt <= LEAF_SIZE or depth >= MAX_DEPTH:
            child[node] = s
            count[node] = cnt
            continue
        best_cost = np.inf
        best_axis = -1
        best_split = -1
        for a in range(3):
            ext = ch[a] - cl[a]
            if not ext > 0.0:
                continue
            scale = BINS / ext
            for b in range(BINS):
                bin_n[b] = 0
                for q in range(3):
                    bin_lo[b, q] = np.inf
                    bin_hi[b, q] = -np.inf
            for i in range(s, e):
                t = order[i]
                b = min(int((centroid[t, a] - cl[a]) * scale), BINS - 1)
                bin_n[b] += 1
                for q in range(3):
                    bin_lo[b, q] = min(bin_lo[b, q], tri_lo[t, q])
                    bin_hi[b, q] = max(bin_hi[b, q], tri_hi[t, q])
            # left sweep: cost of bins [0, b] for a split after bin b
            nl = 0
            x0, y0, z0 = np.inf, np.inf, np.inf
            x1, y1, z1 = -np.inf, -np.inf, -np.inf
            for b in range(BINS - 1):
                nl += bin_n[b]
                if bin_n[b] > 0:
                    x0 = min(x0, bin_lo[b, 0])
                    y0 = min(y0, bin_lo[b, 1])
                    z0 = min(z0, bin_lo[b, 2])
                    x1 = max(x1, bin_hi[b, 0])
                    y1 = max(y1, bin_hi[b, 1])
                    z1 = max(z1, bin_hi[b, 2])
                left_cost[b] = nl * _half_area(x0, y0, z0, x1, y1, z1) if nl > 0 else -1.0
            nr = 0
            x0, y0, z0 = np.inf, np.inf, np.inf
            x1, y1, z1 = -np.inf, -np.inf, -np.inf
            for b in range(BINS - 1, 0, -1):
                nr += bin_n[b]
                if bin_n[b] > 0:
                    x0 = min(x0, bin_lo[b, 0])
                    y0 = min(y0, bin_lo[b, 1])
                    z0 = min(z0, bin_lo[b, 2])
                    x1 = max(x1, bin_hi[b, 0])
                    y1 = max(y1, bin_hi[b, 1])
                    z1 = max(z1, bin_hi[b, 2])
                if nr == 0 or nr == cnt or left_cost[b - 1] < 0.0:
                    continue
                cost = left_cost[b - 1] + nr * _half_area(x0, y0, z0, x1, y1, z1)
                if cost < best_cost:
                    best_cost = cost
                    best_axis = a
                    best_split = b - 1
        node_area = _half_area(blx, bly, blz, bhx, bhy, bhz)
        mid = (s + e) // 2
        if best_axis >= 0:
            # SAH with a traversal step costing one triangle test: leaf cost cnt
            if cnt <= MAX_LEAF and node_area > 0.0 and 1.0 + best_cost / node_area >= cnt:
                child[node] = s
                count[node] = cnt
                continue
            a = best_axis
            scale = BINS / (ch[a] - cl[a])
            i = s
            j = e - 1
            while i <= j:  # partition order[s:e]: the bins up to best_split first
                if min(int((centroid[order[i], a] - cl[a]) * scale), BINS - 1) <= best_split:
                    i += 1
                else:
                    t = order[i]
                    order[i] = order[j]
                    order[j] = t
                    j -= 1
            mid = i
            if mid == s or mid == e:
                mid = (s + e) // 2
        # else: every centroid in one point: split by position in the list
        left = n_nodes
        n_nodes += 2
        child[node] = left
        count[node] = 0
        st_node[sp], st_s[sp], st_e[sp], st_d[sp] = left + 1, mid, e, depth + 1
        sp += 1
        st_node[sp], st_s[sp], st_e[sp], st_d[sp] = left, s, mid, depth + 1
        sp += 1
    return lo[:n_nodes].copy(), hi[:n_nodes].copy(), child[:n_nodes].copy(), count[:n_nodes].copy(), order


# --- the traversal ---------------------------------------------------------------------------

@njit(cache=True, error_model="numpy", inline="always")
def ray_triangle(tris, i, ox, oy, oz, dx, dy, dz):
    """Möller–Trumbore: ``(t, u, v)`` of the ray O + t·D and triangle i of ``tris`` (both
    sides; edges included), t = inf when they miss (or the ray is parallel to it)."""
    v0x, v0y, v0z = tris[i, 0], tris[i, 1], tris[i, 2]
    e1x, e1y, e1z = tris[i, 3], tris[i, 4], tris[i, 5]
    e2x, e2y, e2z = tris[i, 6], tris[i, 7], tris[i, 8]
    px = dy * e2z - dz * e2y
    py = dz * e2x - dx * e2z
    pz = dx * e2y - dy * e2x
    det = e1x * px + e1y * py + e1z * pz
    if det == 0.0:
        return np.inf, 0.0, 0.0
    inv = 1.0 / det
    sx = ox - v0x
    sy = oy - v0y
    sz = oz - v0z
    u = (sx * px + sy * py + sz * pz) * inv
    if u < 0.0 or u > 1.0:
        return np.inf, 0.0, 0.0
    qx = sy * e1z - sz * e1y
    qy = sz * e1x - sx * e1z
    qz = sx * e1y - sy * e1x
    v = (dx * qx + dy * qy + dz * qz) * inv
    if v < 0.0 or u + v > 1.0:
        return np.inf, 0.0, 0.0
    return (e2x * qx + e2y * qy + e2z * qz) * inv, u, v


@njit(cache=True, error_model="numpy", inline="always")
def _inverse(d):
    """1/d, finite: ±1e300 where |d| is below 1e-300 (a slab test then never makes NaN)."""
    if abs(d) < 1e-300:
        return 1e300 if d >= 0.0 else -1e300
    return 1.0 / d


@njit(cache=True, error_model="numpy", inline="always")
def _box_hit(lo, hi, node, ox, oy, oz, ix, iy, iz, t_max):
    """Whether the ray enters node's box at a t in [0, t_max]."""
    tx0 = (lo[node, 0] - ox) * ix
    tx1 = (hi[node, 0] - ox) * ix
    ty0 = (lo[node, 1] - oy) * iy
    ty1 = (hi[node, 1] - oy) * iy
    tz0 = (lo[node, 2] - oz) * iz
    tz1 = (hi[node, 2] - oz) * iz
    t_near = max(max(min(tx0, tx1), min(ty0, ty1)), max(min(tz0, tz1), 0.0))
    t_far = min(min(max(tx0, tx1), max(ty0, ty1)), min(max(tz0, tz1), t_max))
    return t_near <= t_far


@njit(cache=True, error_model="numpy")
def trace(occluders, ox, oy, oz, dx, dy, dz, t_max, skip_face, skip_vertex, stack, hit_t, hit_m):
    """Faces met by the ray O + t·D (D a unit vector), 0 < t < t_max, other than
    ``skip_face`` (and the other faces of its polygon, when ``occluders.polygon`` has them)
    and the faces using ``skip_vertex`` (−1: none).

    Returns −1 as soon as an opaque face is met (any-hit), else the number of transmitting
    faces met, recorded in ``hit_m`` (their rows of ``occluders.kt``) and ``hit_t``; two
    hits of one material at the same t (a ray through the edge two triangles of a surface
    share) count once. More than :data:`MAX_FILTER_HITS` returns −1."""
    o = occluders
    if o.count.shape[0] == 0:
        return 0
    lo, hi, child, count, tris, face = o.lo, o.hi, o.child, o.count, o.tris, o.face
    faces = occluders.faces
    face_filter = occluders.face_filter
    filters = face_filter.shape[0] > 0
    polygon = occluders.polygon
    skip_polygon = polygon[skip_face] if polygon.shape[0] > 0 and skip_face >= 0 else -1
    ix = _inverse(dx)
    iy = _inverse(dy)
    iz = _inverse(dz)
    n_hits = 0
    sp = 1
    stack[0] = 0
    while sp > 0:
        sp -= 1
        node = stack[sp]
        if not _box_hit(lo, hi, node, ox, oy, oz, ix, iy, iz, t_max):
            continue
        cnt = count[node]
        if cnt == 0:
            left = child[node]
            stack[sp] = left + 1
            stack[sp + 1] = left
            sp += 2
            continue
        first = child[node]
        for i in range(first, first + cnt):
            f = face[i]
            if f == skip_face or (skip_polygon >= 0 and polygon[f] == skip_polygon):
                continue
            if skip_vertex >= 0 and (faces[f, 0] == skip_vertex or faces[f, 1] == skip_vertex
                                     or faces[f, 2] == skip_vertex):
                continue
            t, _, _ = ray_triangle(tris, i, ox, oy, oz, dx, dy, dz)
            if not (t > 0.0 and t < t_max):
                continue
            m = face_filter[f] if filters else -1
            if m < 0:
                return -1
            seen = False
            for j in range(n_hits):
                if hit_m[j] == m and abs(hit_t[j] - t) <= 1e-9 * max(t, 1e-300):
                    seen = True
            if seen:
                continue
            if n_hits == MAX_FILTER_HITS:
                return -1
            hit_t[n_hits] = t
            hit_m[n_hits] = m
            n_hits += 1
    return n_hits


@njit(cache=True, error_model="numpy", inline="always")
def shadow_ray(occluders, kind_directional, qx, qy, qz, ox, oy, oz, skip_face, skip_vertex,
               stack, hit_t, hit_m):
    """:func:`trace` from origin O towards a light: the unit vector (qx, qy, qz) towards a
    directional light (``kind_directional``, no end), else to the light's position Q (up to
    |Q − O|, less a relative 1e-9 so that a surface through the light does not hide it)."""
    if kind_directional:
        return trace(occluders, ox, oy, oz, qx, qy, qz, np.inf, skip_face, skip_vertex, stack,
                     hit_t, hit_m)
    dx = qx - ox
    dy = qy - oy
    dz = qz - oz
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    if not d > 1e-300:
        return 0
    inv = 1.0 / d
    return trace(occluders, ox, oy, oz, dx * inv, dy * inv, dz * inv, d * (1.0 - 1e-9),
                 skip_face, skip_vertex, stack, hit_t, hit_m)


@njit(cache=True, error_model="numpy", inline="always")
def filter_transmittance(occluders, hit_m, n_hits, out):
    """``out[c]`` = the product over the recorded hits of kt[material, c]."""
    kt = occluders.kt
    for c in range(out.shape[0]):
        out[c] = 1.0
    for j in range(n_hits):
        m = hit_m[j]
        for c in range(out.shape[0]):
            out[c] *= kt[m, c]


@njit(cache=True, error_model="numpy", inline="always")
def shadow_origin(px, py, pz, b0, b1, b2, p0, p1, p2, n0, n1, n2, fnx, fny, fnz, s, eps):
    """Where a shadow ray from point P of a face starts: Hanika's offset (P moved onto the
    interpolation of the vertices' tangent planes, for the sides of the planes P is below),
    then ``eps`` along the face normal (fnx, fny, fnz) turned by ``s`` (±1) to the shaded
    side. ``p*``, ``n*`` are tuples of the three vertices' positions and (unit or zero)
    normals, turned by ``s`` too; b the barycentrics of P."""
    d0 = min(0.0, ((px - p0[0]) * n0[0] + (py - p0[1]) * n0[1] + (pz - p0[2]) * n0[2]) * s)
    d1 = min(0.0, ((px - p1[0]) * n1[0] + (py - p1[1]) * n1[1] + (pz - p1[2]) * n1[2]) * s)
    d2 = min(0.0, ((px - p2[0]) * n2[0] + (py - p2[1]) * n2[1] + (pz - p2[2]) * n2[2]) * s)
    w0 = -b0 * d0 * s
    w1 = -b1 * d1 * s
    w2 = -b2 * d2 * s
    e = eps * s
    ox = px + w0 * n0[0] + w1 * n1[0] + w2 * n2[0] + e * fnx
    oy = py + w0 * n0[1] + w1 * n1[1] + w2 * n2[1] + e * fny
    oz = pz + w0 * n0[2] + w1 * n1[2] + w2 * n2[2] + e * fnz
    return ox, oy, oz


@njit(cache=True, error_model="numpy", inline="always")
def ray_origin(px, py, pz, ox, oy, oz, fx, fy, fz, eps, lx, ly, lz):
    """Where a shadow ray towards L (unit, from P) starts: where the light is above the point's
    facet (f·L > 0, f the face normal turned to the side shaded) the ray cannot meet the
    neighbouring faces of a convex surface, and starts ε off P along f; else (the shadow
    terminator, where the shading normal sees the light but the facet does not) from O,
    Hanika's offset point (:func:`shadow_origin`). Keeping Hanika's lift to those rays keeps
    it from moving the shadows other objects cast on faces whose vertex normals are far
    from their face normal (a box's shared corners). f = 0: always O."""
    if fx * lx + fy * ly + fz * lz > 0.0:
        return px + eps * fx, py + eps * fy, pz + eps * fz
    return ox, oy, oz


@njit(cache=True, error_model="numpy", parallel=True)
def occluded_rays(occluders, origins, directions, t_max, skip_face, skip_vertex):
    """(R,) int64: :func:`trace` for R rays (unit ``directions``), −1 where blocked. For tests
    and measurements."""
    n = origins.shape[0]
    out = np.empty(n, dtype=np.int64)
    for r in prange(n):
        stack = np.empty(STACK, dtype=np.int64)
        hit_t = np.empty(MAX_FILTER_HITS)
        hit_m = np.empty(MAX_FILTER_HITS, dtype=np.int64)
        out[r] = trace(occluders, origins[r, 0], origins[r, 1], origins[r, 2], directions[r, 0],
                       directions[r, 1], directions[r, 2], t_max[r], skip_face[r], skip_vertex[r],
                       stack, hit_t, hit_m)
    return out


# --- transmitting layers along the view rays ---------------------------------------------------

CameraRays = namedtuple("CameraRays", "eye right up forward perspective scale_x scale_y near")
CameraRays.__doc__ = """The camera's pixel rays (:class:`engine.camera.CameraFrame`): ``eye``,
``right``, ``up``, ``forward`` (3,) world vectors; ``perspective`` bool; ``scale_x``,
``scale_y`` camera space → NDC; ``near`` the near clipping depth. The ray of pixel (i, j) goes
through its centre (j + 0.5, i + 0.5), as the rasterizer samples it."""


@njit(cache=True, error_model="numpy", inline="always")
def _insert_layer(t, f, u, v, m, n, ht, hf, hu, hv, hm, capacity):
    """Insert a hit into the sorted lists (nearest first), keeping ``capacity``; returns the
    new length. A hit of the same material at the same t as a kept one (the edge two
    triangles of a surface share) is not inserted: returns −1 − n."""
    for q in range(n):
        if hm[q] == m and abs(ht[q] - t) <= 1e-9 * max(t, 1e-300):
            return -1 - n
    pos = n
    while pos > 0 and ht[pos - 1] > t:
        pos -= 1
    if pos >= capacity:
        return n
    last = min(n, capacity - 1)
    for q in range(last, pos, -1):
        ht[q] = ht[q - 1]
        hf[q] = hf[q - 1]
        hu[q] = hu[q - 1]
        hv[q] = hv[q - 1]
        hm[q] = hm[q - 1]
    ht[pos] = t
    hf[pos] = f
    hu[pos] = u
    hv[pos] = v
    hm[pos] = m
    return min(n + 1, capacity)


@njit(cache=True, error_model="numpy", parallel=True)
def view_layers(transmitters, rays, face_id, bary, positions, faces, layer_face, layer_bary):
    """The transmitting layers in front of each pixel's opaque surface, nearest first.

    Casts every pixel's view ray against ``transmitters`` (an :class:`Occluders` whose BVH
    holds only the transmitting faces, ``face_filter`` their materials) up to the opaque
    surface of the G-buffer (``face_id``, ``bary``; no end over the background), beyond the
    near plane. Writes ``layer_face`` (M, H, W) int32 (−1: no layer) and ``layer_bary``
    (M, H, W, 2), the hits' barycentrics b1, b2 in their faces (Möller–Trumbore's u, v).
    Returns the number of pixels with more than M layers: their farther layers are dropped."""
    n_layers = layer_face.shape[0]
    height, width = face_id.shape
    over = np.zeros(height, dtype=np.int64)
    eye, right, up, fwd = rays.eye, rays.right, rays.up, rays.forward
    o = transmitters
    lo, hi, child, count, tris, face = o.lo, o.hi, o.child, o.count, o.tris, o.face
    face_filter = o.face_filter
    cap = n_layers + 1
    for i in prange(height):
        stack = np.empty(STACK, dtype=np.int64)
        ht = np.empty(cap)
        hf = np.empty(cap, dtype=np.int64)
        hu = np.empty(cap)
        hv = np.empty(cap)
        hm = np.empty(cap, dtype=np.int64)
        yn = 1.0 - 2.0 * (i + 0.5) / height
        for j in range(width):
            xn = 2.0 * (j + 0.5) / width - 1.0
            xc = xn / rays.scale_x
            yc = yn / rays.scale_y
            if rays.perspective:
                ox, oy, oz = eye[0], eye[1], eye[2]
                dx = xc * right[0] + yc * up[0] + fwd[0]
                dy = xc * right[1] + yc * up[1] + fwd[1]
                dz = xc * right[2] + yc * up[2] + fwd[2]
                dn = math.sqrt(dx * dx + dy * dy + dz * dz)
                dx, dy, dz = dx / dn, dy / dn, dz / dn
            else:
                ox = eye[0] + xc * right[0] + yc * up[0]
                oy = eye[1] + xc * right[1] + yc * up[1]
                oz = eye[2] + xc * right[2] + yc * up[2]
                dx, dy, dz = fwd[0], fwd[1], fwd[2]
            depth_per_t = dx * fwd[0] + dy * fwd[1] + dz * fwd[2]
            t_min = rays.near / depth_per_t
            t_end = np.inf
            f0 = face_id[i, j]
            if f0 >= 0:
                b1 = bary[i, j, 0]
                b2 = bary[i, j, 1]
                b0 = 1.0 - b1 - b2
                v0, v1, v2 = faces[f0, 0], faces[f0, 1], faces[f0, 2]
                px = b0 * positions[v0, 0] + b1 * positions[v1, 0] + b2 * positions[v2, 0]
                py = b0 * positions[v0, 1] + b1 * positions[v1, 1] + b2 * positions[v2, 1]
                pz = b0 * positions[v0, 2] + b1 * positions[v1, 2] + b2 * positions[v2, 2]
                t_end = ((px - ox) * dx + (py - oy) * dy + (pz - oz) * dz) * (1.0 - 1e-9)
            n = 0
            total = 0
            if count.shape[0] > 0:
                ix = _inverse(dx)
                iy = _inverse(dy)
                iz = _inverse(dz)
                sp = 1
                stack[0] = 0
                while sp > 0:
                    sp -= 1
                    node = stack[sp]
                    if not _box_hit(lo, hi, node, ox, oy, oz, ix, iy, iz, t_end):
                        continue
                    cnt = count[node]
                    if cnt == 0:
                        left = child[node]
                        stack[sp] = left + 1
                        stack[sp + 1] = left
                        sp += 2
                        continue
                    first = child[node]
                    for q in range(first, first + cnt):
                        t, u, v = ray_triangle(tris, q, ox, oy, oz, dx, dy, dz)
                        if not (t >= t_min and t < t_end):
                            continue
                        f = face[q]
                        r = _insert_layer(t, f, u, v, face_filter[f], n, ht, hf, hu, hv, hm, cap)
                        if r >= 0:
                            n = r
                            total += 1
            for layer in range(n_layers):
                if layer < n:
                    layer_face[layer, i, j] = hf[layer]
                    layer_bary[layer, i, j, 0] = hu[layer]
                    layer_bary[layer, i, j, 1] = hv[layer]
                else:
                    layer_face[layer, i, j] = -1
            over[i] += total > n_layers
    return over.sum()
