"""Visibility: near-plane clipping, tile binning and z-buffered rasterization (numba).

The output is a G-buffer: for every pixel the index of the nearest face and the
perspective-correct barycentric coordinates (b1, b2) of the pixel centre *with respect to
that face's original three vertices* (b0 = 1 − b1 − b2). Clipping creates sub-triangles whose
vertices carry their barycentric coordinates in the original face, so any attribute can be
interpolated later from the face's own vertex data, and nothing is copied during clipping.

Conventions:

* Clipping is against the near plane ``depth = near`` in camera space, which for a
  perspective camera is the homogeneous-space plane ``w = near`` (w = depth); new vertices
  are linear interpolations along the edge *before* projection, so no vertex is ever divided
  by a w ≤ 0. There is no far plane.
* Depth test on a key linear in screen space: 1/depth for perspective (larger = nearer),
  −depth for orthographic. Ties keep the face drawn first (the lower index).
* Coverage: a pixel is covered when its centre (j + 0.5, i + 0.5) is inside the triangle;
  centres exactly on an edge follow the top-left rule (Direct3D/OpenGL), and edge functions
  are evaluated with a canonical vertex order, so two triangles sharing an edge never both
  draw, or both miss, a pixel on it.
* Perspective-correct interpolation: screen-space barycentrics λ_i are weighted by 1/w_i and
  renormalised (interpolating a/w and 1/w, then dividing).
* Parallelism: the image is cut into square tiles; triangles are binned to the tiles their
  bounding box touches, and each tile is rasterized by one thread (``prange``), so z-buffer
  updates never race.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

TILE = 32
"""Tile side in pixels."""


@njit(cache=True, error_model="numpy")
def _lerp_vertex(ca, cb, ba, bb, t, out_c, out_b, k):
    for q in range(3):
        out_c[k, q] = ca[q] + t * (cb[q] - ca[q])
        out_b[k, q] = ba[q] + t * (bb[q] - ba[q])


@njit(cache=True, error_model="numpy", parallel=True)
def clip_and_project(cam, faces, near, perspective, scale_x, scale_y, width, height):
    """Clip faces against ``depth >= near`` and project the pieces to raster space.

    Parameters: ``cam`` (V, 3) camera-space (x_c, y_c, depth); ``faces`` (F, 3) int64.
    Returns ``(xy (2F,3,2), zkey (2F,3), inv_w (2F,3), beta (2F,3,3), face (2F,))``: face f
    owns slots 2f and 2f + 1 (a clipped triangle is at most a quad, two triangles), so the
    faces are clipped in parallel and keep their order; unused slots have ``face = -1``.
    Per slot: raster coordinates, depth key, 1/w (1 for orthographic), barycentrics of each
    sub-triangle vertex in its original face, and the original face index.
    """
    nf = faces.shape[0]
    xy = np.empty((2 * nf, 3, 2))
    zkey = np.empty((2 * nf, 3))
    inv_w = np.empty((2 * nf, 3))
    beta = np.empty((2 * nf, 3, 3))
    face = np.full(2 * nf, -1, dtype=np.int64)
    chunks = min(nf, 64)
    for c in prange(chunks):
        poly_c = np.empty((4, 3))
        poly_b = np.empty((4, 3))
        tri_c = np.empty((3, 3))
        tri_b = np.zeros((3, 3))
        for q in range(3):
            tri_b[q, q] = 1.0
        for f in range(c * nf // chunks, (c + 1) * nf // chunks):
            _clip_face(f, cam, faces, near, perspective, scale_x, scale_y, width, height,
                       poly_c, poly_b, tri_c, tri_b, xy, zkey, inv_w, beta, face)
    return xy, zkey, inv_w, beta, face


@njit(cache=True, error_model="numpy", inline="always")
def _clip_face(f, cam, faces, near, perspective, scale_x, scale_y, width, height,
               poly_c, poly_b, tri_c, tri_b, xy, zkey, inv_w, beta, face):
    inside = 0
    for q in range(3):
        for r in range(3):
            tri_c[q, r] = cam[faces[f, q], r]
        if tri_c[q, 2] >= near:
            inside += 1
    if inside == 0:
        return
    n = 0
    if inside == 3:
        for q in range(3):
            for r in range(3):
                poly_c[n, r] = tri_c[q, r]
                poly_b[n, r] = tri_b[q, r]
            n += 1
    else:
        # Sutherland–Hodgman against one plane: a triangle becomes a triangle or a quad.
        for q in range(3):
            a = q
            b = (q + 1) % 3
            da = tri_c[a, 2] - near
            db = tri_c[b, 2] - near
            if da >= 0.0:
                for r in range(3):
                    poly_c[n, r] = tri_c[a, r]
                    poly_b[n, r] = tri_b[a, r]
                n += 1
            if (da >= 0.0) != (db >= 0.0):
                t = da / (da - db)
                _lerp_vertex(tri_c[a], tri_c[b], tri_b[a], tri_b[b], t, poly_c, poly_b, n)
                poly_c[n, 2] = max(poly_c[n, 2], near)  # rounding must not put it behind
                n += 1
    for k in range(1, n - 1):
        m = 2 * f + k - 1
        for s in range(3):
            v = 0 if s == 0 else k + s - 1
            depth = poly_c[v, 2]
            if perspective:
                iw = 1.0 / depth
                xn = scale_x * poly_c[v, 0] * iw
                yn = scale_y * poly_c[v, 1] * iw
                zkey[m, s] = iw
                inv_w[m, s] = iw
            else:
                xn = scale_x * poly_c[v, 0]
                yn = scale_y * poly_c[v, 1]
                zkey[m, s] = -depth
                inv_w[m, s] = 1.0
            xy[m, s, 0] = (xn + 1.0) * 0.5 * width
            xy[m, s, 1] = (1.0 - yn) * 0.5 * height
            for r in range(3):
                beta[m, s, r] = poly_b[v, r]
        face[m] = f


@njit(cache=True, error_model="numpy")
def _pixel_bounds(xy, t, width, height):
    """Inclusive pixel index range whose centres can lie in triangle t: (x0, x1, y0, y1)."""
    minx = min(xy[t, 0, 0], min(xy[t, 1, 0], xy[t, 2, 0]))
    maxx = max(xy[t, 0, 0], max(xy[t, 1, 0], xy[t, 2, 0]))
    miny = min(xy[t, 0, 1], min(xy[t, 1, 1], xy[t, 2, 1]))
    maxy = max(xy[t, 0, 1], max(xy[t, 1, 1], xy[t, 2, 1]))
    # Pixel j has its centre at j + 0.5; clamp in float before converting (huge coordinates).
    x0 = max(0.0, np.ceil(max(minx, -1.0) - 0.5))
    x1 = min(width - 1.0, np.floor(min(maxx, width + 1.0) - 0.5))
    y0 = max(0.0, np.ceil(max(miny, -1.0) - 0.5))
    y1 = min(height - 1.0, np.floor(min(maxy, height + 1.0) - 0.5))
    return int(x0), int(x1), int(y0), int(y1)


@njit(cache=True, error_model="numpy", inline="always")
def _tile_range(xy, face, t, width, height, tile):
    """Inclusive tile index range (tx0, tx1, ty0, ty1) of slot t's pixel bounds; empty
    (tx0 > tx1) for an unused slot or a triangle that covers no pixel centre."""
    if face[t] < 0:
        return 1, 0, 1, 0
    x0, x1, y0, y1 = _pixel_bounds(xy, t, width, height)
    if x0 > x1 or y0 > y1:
        return 1, 0, 1, 0
    return x0 // tile, x1 // tile, y0 // tile, y1 // tile


@njit(cache=True, error_model="numpy")
def bin_triangles(xy, face, width, height, tile):
    """Bin triangles to tiles. Returns ``(offsets (T+1,), items (K,))``: the triangles of tile
    ``k`` (row-major tiles of ``tile`` × ``tile`` pixels) are ``items[offsets[k]:offsets[k+1]]``,
    in increasing triangle order."""
    tiles_x = (width + tile - 1) // tile
    tiles_y = (height + tile - 1) // tile
    counts = np.zeros(tiles_x * tiles_y + 1, dtype=np.int64)
    m = xy.shape[0]
    for t in range(m):
        tx0, tx1, ty0, ty1 = _tile_range(xy, face, t, width, height, tile)
        for ty in range(ty0, ty1 + 1):
            for tx in range(tx0, tx1 + 1):
                counts[ty * tiles_x + tx + 1] += 1
    offsets = np.cumsum(counts)
    fill = offsets[:-1].copy()
    items = np.empty(offsets[-1], dtype=np.int64)
    for t in range(m):  # the same ranges again, now writing each triangle into its tiles' lists
        tx0, tx1, ty0, ty1 = _tile_range(xy, face, t, width, height, tile)
        for ty in range(ty0, ty1 + 1):
            for tx in range(tx0, tx1 + 1):
                k = ty * tiles_x + tx
                items[fill[k]] = t
                fill[k] += 1
    return offsets, items


@njit(cache=True, error_model="numpy", inline="always")
def _edge(ax, ay, bx, by, px, py):
    """Edge function of a→b at p, evaluated in a canonical vertex order so that the shared
    edge of two triangles gives exactly opposite values (watertight coverage)."""
    if ax < bx or (ax == bx and ay < by):
        return (bx - ax) * (py - ay) - (by - ay) * (px - ax)
    return -((ax - bx) * (py - by) - (ay - by) * (px - bx))


@njit(cache=True, error_model="numpy", inline="always")
def _covers(e, ax, ay, bx, by):
    """Top-left rule for a triangle of positive area in y-down raster space."""
    if e > 0.0:
        return True
    if e < 0.0:
        return False
    dy = by - ay
    return dy < 0.0 or (dy == 0.0 and bx > ax)


@njit(cache=True, error_model="numpy", inline="always")
def _edge_setup(ax, ay, bx, by):
    """Canonical form of edge a→b for :func:`_edge`: ``(sign, ox, oy, dx, dy, top_left)`` with
    E(p) = sign·(dx·(py − oy) − dy·(px − ox)); ``top_left`` is the top-left rule for a→b."""
    dy = by - ay
    top_left = dy < 0.0 or (dy == 0.0 and bx > ax)
    if ax < bx or (ax == bx and ay < by):
        return 1.0, ax, ay, bx - ax, by - ay, top_left
    return -1.0, bx, by, ax - bx, ay - by, top_left


@njit(cache=True, error_model="numpy", inline="always")
def _inside(e, top_left):
    """A pixel centre on the inner side of an edge, or on it when the edge is top-left."""
    return e > 0.0 or (e == 0.0 and top_left)


def interleaved_order(n):
    """A permutation of range(n) that interleaves distant items (tiles, rows), so that the
    static chunks ``prange`` hands each thread get similar amounts of geometry."""
    stride = 1
    for s in (7919, 104729, 15485863):
        if np.gcd(s, n) == 1 and s % n != 0:
            stride = s % n or 1
            break
    return (np.arange(n, dtype=np.int64) * stride) % n if n > 0 else np.zeros(0, np.int64)


@njit(cache=True, error_model="numpy", inline="always")
def _span(lo, hi, s, dy, ox, r):
    """Narrow the pixel range [lo, hi] of a row to the pixels whose centre can be on the inner
    side of an edge (E = s·(r − dy·(x − ox)) ≥ 0, with x the centre): the root x* = ox + r/dy,
    widened by one pixel, so that the exact per-pixel test inside the range decides. Returns
    the range unchanged where the root is not finite or too large to locate to a pixel."""
    if dy == 0.0:
        return lo, hi
    u = r / dy
    if not abs(u) < 1e12 or not abs(ox) < 1e12:
        return lo, hi
    x = ox + u - 0.5  # pixel index whose centre is at the root
    if s * dy > 0.0:  # E decreases with x: an upper bound
        hi = min(hi, np.floor(x) + 1.0)
    else:
        lo = max(lo, np.ceil(x) - 1.0)
    return lo, hi


@njit(cache=True, error_model="numpy", parallel=True)
def _rasterize_tiles(xy, zkey, inv_w, beta, face, offsets, items, order, width, height, tile,
                     face_id, bary, zbuf):
    """Rasterize every tile into ``face_id``, ``bary`` and, unless it has no rows, ``zbuf``.

    Each tile keeps its depth, face and barycentrics in tile-sized scratch arrays (in the
    L1 cache) while its triangles are drawn, and writes the G-buffer once at the end. Per
    row, a triangle's pixels are narrowed to its span (:func:`_span`) and the span is tested
    pixel by pixel with selects instead of branches, so LLVM vectorizes the loop."""
    tiles_x = (width + tile - 1) // tile
    n_tiles = order.shape[0]
    n_items = min(n_tiles, 64)
    keep_z = zbuf.shape[0] > 0
    for item in prange(n_items):
        tz = np.empty(tile * tile)
        tf = np.empty(tile * tile, dtype=np.int32)
        tb1 = np.empty(tile * tile)
        tb2 = np.empty(tile * tile)
        for kk in range(item * n_tiles // n_items, (item + 1) * n_tiles // n_items):
            k = order[kk]
            tx0 = (k % tiles_x) * tile
            ty0 = (k // tiles_x) * tile
            tx1 = min(tx0 + tile, width) - 1
            ty1 = min(ty0 + tile, height) - 1
            tz[:] = -np.inf
            tf[:] = -1
            tb1[:] = 0.0
            tb2[:] = 0.0
            for it in range(offsets[k], offsets[k + 1]):
                _draw_triangle(items[it], xy, zkey, inv_w, beta, face, width, height,
                               tx0, ty0, tx1, ty1, tile, tz, tf, tb1, tb2)
            for py in range(ty0, ty1 + 1):
                row = (py - ty0) * tile - tx0
                for px in range(tx0, tx1 + 1):
                    face_id[py, px] = tf[row + px]
                    bary[py, px, 0] = tb1[row + px]
                    bary[py, px, 1] = tb2[row + px]
                if keep_z:
                    for px in range(tx0, tx1 + 1):
                        zbuf[py, px] = tz[row + px]


@njit(cache=True, error_model="numpy")
def _draw_triangle(t, xy, zkey, inv_w, beta, face, width, height, tx0, ty0, tx1, ty1, tile,
                   tz, tf, tb1, tb2):
    """Draw slot t into one tile's scratch buffers (index (py − ty0)·tile + px − tx0)."""
    i0, i1, i2 = 0, 1, 2
    x0, y0 = xy[t, 0, 0], xy[t, 0, 1]
    x1, y1 = xy[t, 1, 0], xy[t, 1, 1]
    x2, y2 = xy[t, 2, 0], xy[t, 2, 1]
    area = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0)
    if area == 0.0 or not np.isfinite(area):
        return
    if area < 0.0:  # make the area positive: swap vertices 1 and 2
        i1, i2 = 2, 1
        x1, y1, x2, y2 = x2, y2, x1, y1
        area = -area
    bx0, bx1, by0, by1 = _pixel_bounds(xy, t, width, height)
    bx0 = max(bx0, tx0)
    bx1 = min(bx1, tx1)
    by0 = max(by0, ty0)
    by1 = min(by1, ty1)
    inv_area = 1.0 / area
    z0 = zkey[t, i0]
    z1 = zkey[t, i1]
    z2 = zkey[t, i2]
    w0 = inv_w[t, i0]
    w1 = inv_w[t, i1]
    w2 = inv_w[t, i2]
    p01, p11, p21 = beta[t, i0, 1], beta[t, i1, 1], beta[t, i2, 1]
    p02, p12, p22 = beta[t, i0, 2], beta[t, i1, 2], beta[t, i2, 2]
    f = face[t]
    # Edge k is opposite vertex k. Each is evaluated as in _edge, in its canonical vertex order
    # (origin o, direction d, sign sg), with the row term hoisted: the same operations in the
    # same order, so the values are bitwise those of _edge.
    s0, o0x, o0y, d0x, d0y, t0 = _edge_setup(x1, y1, x2, y2)
    s1, o1x, o1y, d1x, d1y, t1 = _edge_setup(x2, y2, x0, y0)
    s2, o2x, o2y, d2x, d2y, t2 = _edge_setup(x0, y0, x1, y1)
    for py in range(by0, by1 + 1):
        cy = py + 0.5
        r0 = d0x * (cy - o0y)
        r1 = d1x * (cy - o1y)
        r2 = d2x * (cy - o2y)
        lo, hi = float(bx0), float(bx1)
        lo, hi = _span(lo, hi, s0, d0y, o0x, r0)
        lo, hi = _span(lo, hi, s1, d1y, o1x, r1)
        lo, hi = _span(lo, hi, s2, d2y, o2x, r2)
        row = (py - ty0) * tile - tx0
        for px in range(int(lo), int(hi) + 1):
            cx = px + 0.5
            e0 = s0 * (r0 - d0y * (cx - o0x))
            e1 = s1 * (r1 - d1y * (cx - o1x))
            e2 = s2 * (r2 - d2y * (cx - o2x))
            inside = (((e0 > 0.0) | ((e0 == 0.0) & t0)) & ((e1 > 0.0) | ((e1 == 0.0) & t1))
                      & ((e2 > 0.0) | ((e2 == 0.0) & t2)))
            l0 = e0 * inv_area
            l1 = e1 * inv_area
            l2 = e2 * inv_area
            z = l0 * z0 + l1 * z1 + l2 * z2
            q = np.uint64(row + px)  # unsigned: no negative-index wraparound, which stops SIMD
            z_old = tz[q]
            nearer = inside & (z > z_old)
            tz[q] = z if nearer else z_old
            q0 = l0 * w0
            q1 = l1 * w1
            q2 = l2 * w2
            s = q0 + q1 + q2
            inv_s = 1.0 / s
            q0 *= inv_s
            q1 *= inv_s
            q2 *= inv_s
            b1 = q0 * p01 + q1 * p11 + q2 * p21
            b2 = q0 * p02 + q1 * p12 + q2 * p22
            take = nearer & (s > 0.0)
            f_old = tf[q]
            b1_old = tb1[q]
            b2_old = tb2[q]
            tf[q] = f if take else f_old
            tb1[q] = b1 if take else b1_old
            tb2[q] = b2 if take else b2_old


def rasterize(cam, faces, *, near, perspective, scale_x, scale_y, width, height, tile=TILE,
              depth=True):
    """G-buffer of a mesh given in camera space.

    Parameters
    ----------
    cam : (V, 3) float64
        Vertices in camera space: x_c, y_c and depth along the view direction.
    faces : (F, 3) int64
        Vertex indices.

    Returns
    -------
    face_id : (H, W) int32
        Nearest face per pixel, −1 where no face covers the pixel centre.
    bary : (H, W, 2) float64
        Perspective-correct barycentrics (b1, b2) of the pixel centre in that face.
    depth_key : (H, W) float64 or None
        The depth key of the nearest surface (1/depth or −depth), −inf where uncovered; None
        with ``depth=False`` (a render does not need it, and writing it costs 8 bytes a pixel).
    """
    cam = np.ascontiguousarray(cam, dtype=np.float64)
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    if faces.shape[0] == 0:
        return (np.full((height, width), -1, dtype=np.int32), np.zeros((height, width, 2)),
                np.full((height, width), -np.inf) if depth else None)
    face_id = np.empty((height, width), dtype=np.int32)
    bary = np.empty((height, width, 2), dtype=np.float64)
    zbuf = np.empty((height, width) if depth else (0, 0))
    xy, zkey, inv_w, beta, face = clip_and_project(cam, faces, float(near), bool(perspective),
                                                   float(scale_x), float(scale_y),
                                                   int(width), int(height))
    offsets, items = bin_triangles(xy, face, int(width), int(height), int(tile))
    order = interleaved_order(offsets.shape[0] - 1)
    _rasterize_tiles(xy, zkey, inv_w, beta, face, offsets, items, order, int(width), int(height),
                     int(tile), face_id, bary, zbuf)
    return face_id, bary, zbuf if depth else None
