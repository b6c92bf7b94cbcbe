"""Visibility: vertex projection, near-plane clipping, tile binning and z-buffered
rasterization (numba).

The output is a G-buffer: for every pixel the index of the nearest face and the
perspective-correct barycentric coordinates (b1, b2) of the pixel centre *with respect to
that face's original three vertices* (b0 = 1 − b1 − b2). Clipping creates sub-triangles whose
vertices carry their barycentric coordinates in the original face, so any attribute can be
interpolated later from the face's own vertex data, and nothing is copied during clipping.

Conventions:

* Every vertex in front of the near plane is projected once; a face with its three vertices
  in front is drawn from them directly (shared vertices have bitwise-equal raster
  positions). Faces crossing the near plane ``depth = near`` (camera space; for a perspective
  camera the homogeneous-space plane ``w = near``) are clipped: new vertices are linear
  interpolations along the edge *before* projection, computed from the edge's vertices in
  index order so that two faces sharing a cut edge get the same point, and no vertex is
  ever divided by a w ≤ 0. There is no far plane.
* Depth test on a key linear in screen space: 1/depth for perspective (larger = nearer),
  −depth for orthographic. Equal keys keep the lower face index, whatever the drawing order.
* Coverage: a pixel is covered when its centre (j + 0.5, i + 0.5) is inside the triangle;
  centres exactly on an edge follow the top-left rule (Direct3D/OpenGL), and edge functions
  are evaluated with a canonical vertex order, so two triangles sharing an edge never both
  draw, or both miss, a pixel on it.
* Perspective-correct interpolation: screen-space barycentrics λ_i are weighted by 1/w_i and
  renormalised (interpolating a/w and 1/w, then dividing). ``affine=True`` keeps the λ_i
  themselves (screen-space linear, as early hardware did: docs/shading.md, "Interpolation
  problems"); the depth test is the same either way.
* Parallelism: the image is cut into square tiles; triangles are binned to the tiles their
  bounding box touches (:func:`_count_tiles`, in parts on threads), and each tile is
  rasterized by one thread (:func:`_rasterize_tiles`, likewise) into tile-sized buffers, so
  z-buffer updates never race. Both are plain ``nogil`` kernels run by
  :func:`~engine.kernels.threads.run_parts`, as the shading passes are, and read the
  triangles' arrays through uncounted views (:func:`~engine.kernels.threads.uncounted`):
  as ``prange`` loops their gufuncs cost 3.6 s more CPU to compile (docs/design.md, "Parts
  on threads, not prange"), and without the views the binning's per-triangle helper
  (:func:`_triangle`, inline, taking the triangles' arrays) counted references at every call
  (binning 328k triangles took 85 ms on one thread instead of 35). The per-vertex and
  per-face loops (:func:`project_vertices`, :func:`classify_faces`) stay ``prange``: writing
  into an argument array instead of a fresh one, they were not vectorised (classifying 328k
  faces: 2.9 ms instead of 2.0), for under a second of compile.

Triangle indices: ``t < F`` is face t drawn from its projected vertices (when all three are
in front), ``t = F + s`` is slot s of the clipped pieces (two slots per clipped face).
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit, prange

from . import NUMPY_BELOW, check_cache
from .threads import run_parts, uncounted

TILE = 64
"""Tile side in pixels. 64 rather than 32: a tile's write-out is then stretches of 64 pixels
of each G-buffer row (1 KiB of barycentrics), and a 1080p frame's draw took 0.82–0.93 × the
time with tiles of 32 on one thread, both in rows (docs/benchmarks.md, "Tiles in rows");
96 and 128 gave little more, and fewer tile rows balance two threads less well."""

_CULLED, _DIRECT, _CLIPPED = 0, 1, 2

Projection = namedtuple("Projection", "near perspective scale_x scale_y width height")
Projection.__doc__ = """Camera space → raster space: ``near`` clipping depth; ``perspective``
bool; ``scale_x``, ``scale_y`` camera-space x, y → NDC (divided by depth when perspective);
``width``, ``height`` pixels. NDC (x, y) ↦ raster ((x + 1)/2 · width, (1 − y)/2 · height)."""

Triangles = namedtuple("Triangles", "vxy vkey faces kind cxy ckey cbeta cface")
Triangles.__doc__ = """What the rasterizer draws: the projected vertices ``vxy`` (V, 2) and
depth keys ``vkey`` (V,), the ``faces`` (F, 3) int64 and their ``kind`` (F,) int8 (direct,
clipped, culled), and the clipped pieces of :func:`clip_faces` (``cxy`` (2C, 3, 2), ``ckey``
(2C, 3), ``cbeta`` (2C, 3, 3), ``cface`` (2C,) int64)."""

Bins = namedtuple("Bins", "offsets items order")
Bins.__doc__ = """Triangles per tile (:func:`bin_triangles`): tile k's triangles are
``items[offsets[k]:offsets[k + 1]]``; ``order`` (T,) int64 is the order tiles are drawn in."""

GBuffer = namedtuple("GBuffer", "face_id bary zbuf")
GBuffer.__doc__ = """``face_id`` (H, W) int32, ``bary`` (H, W, 2) float64 and ``zbuf`` (H, W)
float64 (or (0, 0): not kept); see :func:`rasterize`."""


@njit(cache=True, error_model="numpy")
def camera_coordinates(points, eye, right, up, forward):
    """``(V, 3)`` world points → ``(V, 3)`` camera coordinates (x_c, y_c, depth): d = P − eye
    and its dot products with the unit vectors ``right``, ``up`` and ``forward`` (3,), summed
    in :meth:`engine.camera.CameraFrame.to_camera`'s order, so bitwise its values (numpy's
    element-wise form takes 15 passes over the array: 6 ms for 164k vertices, this 0.3 ms)."""
    nv = points.shape[0]
    out = np.empty((nv, 3))
    for v in range(nv):
        dx = points[v, 0] - eye[0]
        dy = points[v, 1] - eye[1]
        dz = points[v, 2] - eye[2]
        out[v, 0] = dx * right[0] + dy * right[1] + dz * right[2]
        out[v, 1] = dx * up[0] + dy * up[1] + dz * up[2]
        out[v, 2] = dx * forward[0] + dy * forward[1] + dz * forward[2]
    return out


@njit(cache=True, error_model="numpy", parallel=True)
def project_vertices(cam, projection):
    """Raster position ``vxy`` (V, 2) and depth key ``vkey`` (V,) of each camera-space vertex
    ``cam`` (V, 3); values for vertices behind the near plane are not used."""
    perspective = projection.perspective
    scale_x, scale_y = projection.scale_x, projection.scale_y
    width, height = projection.width, projection.height
    nv = cam.shape[0]
    vxy = np.empty((nv, 2))
    vkey = np.empty(nv)
    for v in prange(nv):
        depth = cam[v, 2]
        if perspective:
            iw = 1.0 / depth
            xn = scale_x * cam[v, 0] * iw
            yn = scale_y * cam[v, 1] * iw
            vkey[v] = iw
        else:
            xn = scale_x * cam[v, 0]
            yn = scale_y * cam[v, 1]
            vkey[v] = -depth
        vxy[v, 0] = (xn + 1.0) * 0.5 * width
        vxy[v, 1] = (1.0 - yn) * 0.5 * height
    return vxy, vkey


def project_vertices_numpy(cam, projection):
    """:func:`project_vertices` in numpy, for small meshes (:data:`~engine.kernels.NUMPY_BELOW`):
    the same operations in the same order, so bitwise the same values."""
    width, height = float(projection.width), float(projection.height)
    if projection.perspective:
        with np.errstate(divide="ignore", invalid="ignore"):  # behind the eye: not used
            vkey = 1.0 / cam[:, 2]
            xn = projection.scale_x * cam[:, 0] * vkey
            yn = projection.scale_y * cam[:, 1] * vkey
    else:
        vkey = -cam[:, 2]
        xn = projection.scale_x * cam[:, 0]
        yn = projection.scale_y * cam[:, 1]
    vxy = np.empty((cam.shape[0], 2))
    with np.errstate(invalid="ignore"):
        vxy[:, 0] = (xn + 1.0) * 0.5 * width
        vxy[:, 1] = (1.0 - yn) * 0.5 * height
    return vxy, vkey


def classify_faces_numpy(cam, faces, near, skip):
    """:func:`classify_faces` in numpy, for small meshes (:data:`~engine.kernels.NUMPY_BELOW`):
    the same classes."""
    inside = (cam[faces, 2] >= near).sum(axis=1)
    kind = np.where(inside == 3, _DIRECT, np.where(inside == 0, _CULLED, _CLIPPED)).astype(np.int8)
    if skip.shape[0] == faces.shape[0]:
        kind[skip] = _CULLED
    return kind


@njit(cache=True, error_model="numpy", parallel=True)
def classify_faces(cam, faces, near, skip):
    """``(F,)`` int8: _DIRECT (all three vertices at depth ≥ near), _CLIPPED (one or two) or
    _CULLED (none, or ``skip[f]``; ``skip`` may be empty: skip nothing)."""
    nf = faces.shape[0]
    kind = np.empty(nf, dtype=np.int8)
    use_skip = skip.shape[0] == nf
    for f in prange(nf):
        inside = ((cam[faces[f, 0], 2] >= near) + (cam[faces[f, 1], 2] >= near)
                  + (cam[faces[f, 2], 2] >= near))
        kind[f] = _DIRECT if inside == 3 else (_CULLED if inside == 0 else _CLIPPED)
        if use_skip and skip[f]:
            kind[f] = _CULLED
    return kind


@njit(cache=True, error_model="numpy")
def clip_faces(cam, faces, clipped, projection):
    """Clip the faces listed in ``clipped`` against ``depth >= near`` and project the pieces.

    Returns ``(xy (2C,3,2), zkey (2C,3), beta (2C,3,3), face (2C,))``: clipped face c owns
    slots 2c and 2c + 1 (a clipped triangle is a triangle or a quad, i.e. one or two
    triangles); unused slots have ``face = -1``. Per slot: raster coordinates, depth key, the
    barycentrics of each sub-triangle vertex in its original face, and the face index.
    """
    near, perspective = projection.near, projection.perspective
    scale_x, scale_y = projection.scale_x, projection.scale_y
    width, height = projection.width, projection.height
    nc = clipped.shape[0]
    xy = np.zeros((2 * nc, 3, 2))
    zkey = np.zeros((2 * nc, 3))
    beta = np.zeros((2 * nc, 3, 3))
    face = np.full(2 * nc, -1, dtype=np.int64)
    poly_c = np.empty((4, 3))
    poly_b = np.empty((4, 3))
    for c in range(nc):
        f = clipped[c]
        n = 0
        for q in range(3):
            a = q
            b = (q + 1) % 3
            va = faces[f, a]
            vb = faces[f, b]
            da = cam[va, 2] - near
            db = cam[vb, 2] - near
            if da >= 0.0:
                for r in range(3):
                    poly_c[n, r] = cam[va, r]
                    poly_b[n, r] = 1.0 if r == a else 0.0
                n += 1
            if (da >= 0.0) != (db >= 0.0):
                # the cut point from the edge's vertices in index order: a face sharing the
                # edge (traversed the other way) computes the same point
                if va < vb:
                    lo, hi, dlo, dhi = a, b, da, db
                else:
                    lo, hi, dlo, dhi = b, a, db, da
                t = dlo / (dlo - dhi)
                vl = faces[f, lo]
                vh = faces[f, hi]
                for r in range(3):
                    poly_c[n, r] = cam[vl, r] + t * (cam[vh, r] - cam[vl, r])
                    poly_b[n, r] = ((1.0 if r == lo else 0.0)
                                    + t * ((1.0 if r == hi else 0.0) - (1.0 if r == lo else 0.0)))
                poly_c[n, 2] = max(poly_c[n, 2], near)  # rounding must not put it behind
                n += 1
        for k in range(1, n - 1):
            m = 2 * c + k - 1
            for s in range(3):
                v = 0 if s == 0 else k + s - 1
                depth = poly_c[v, 2]
                if perspective:
                    iw = 1.0 / depth
                    xn = scale_x * poly_c[v, 0] * iw
                    yn = scale_y * poly_c[v, 1] * iw
                    zkey[m, s] = iw
                else:
                    xn = scale_x * poly_c[v, 0]
                    yn = scale_y * poly_c[v, 1]
                    zkey[m, s] = -depth
                xy[m, s, 0] = (xn + 1.0) * 0.5 * width
                xy[m, s, 1] = (1.0 - yn) * 0.5 * height
                for r in range(3):
                    beta[m, s, r] = poly_b[v, r]
            face[m] = f
    return xy, zkey, beta, face


@njit(cache=True, error_model="numpy", inline="always")
def _triangle(t, tris):
    """Raster positions and depth keys of triangle t: ``(ok, x0, y0, x1, y1, x2, y2, z0, z1,
    z2)``; ok is False for a culled face, a clipped face's own index or an unused slot."""
    vxy, vkey, faces, kind = tris.vxy, tris.vkey, tris.faces, tris.kind
    cxy, ckey, cface = tris.cxy, tris.ckey, tris.cface
    nf = faces.shape[0]
    if t < nf:
        if kind[t] != _DIRECT:
            return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        a = faces[t, 0]
        b = faces[t, 1]
        c = faces[t, 2]
        return (True, vxy[a, 0], vxy[a, 1], vxy[b, 0], vxy[b, 1], vxy[c, 0], vxy[c, 1],
                vkey[a], vkey[b], vkey[c])
    s = t - nf
    if cface[s] < 0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    return (True, cxy[s, 0, 0], cxy[s, 0, 1], cxy[s, 1, 0], cxy[s, 1, 1], cxy[s, 2, 0],
            cxy[s, 2, 1], ckey[s, 0], ckey[s, 1], ckey[s, 2])


@njit(cache=True, error_model="numpy", inline="always")
def _pixel_bounds(x0, y0, x1, y1, x2, y2, width, height):
    """Inclusive pixel index range whose centres can lie in the triangle: (x0, x1, y0, y1)."""
    minx = min(x0, min(x1, x2))
    maxx = max(x0, max(x1, x2))
    miny = min(y0, min(y1, y2))
    maxy = max(y0, max(y1, y2))
    # Pixel j has its centre at j + 0.5; clamp in float before converting (huge coordinates).
    # A NaN coordinate (a degenerate projection) gives an empty range.
    lo_x = max(0.0, np.ceil(max(minx, -1.0) - 0.5))
    hi_x = min(width - 1.0, np.floor(min(maxx, width + 1.0) - 0.5))
    lo_y = max(0.0, np.ceil(max(miny, -1.0) - 0.5))
    hi_y = min(height - 1.0, np.floor(min(maxy, height + 1.0) - 0.5))
    if not (lo_x <= hi_x and lo_y <= hi_y):
        return 1, 0, 1, 0
    return int(lo_x), int(hi_x), int(lo_y), int(hi_y)


@njit(cache=True, error_model="numpy", inline="always")
def _tile_range(t, tris, width, height, tile):
    """Inclusive tile index range (tx0, tx1, ty0, ty1) of triangle t's pixel bounds; empty
    (tx0 > tx1) for a triangle that is not drawn or covers no pixel centre."""
    ok, x0, y0, x1, y1, x2, y2, _, _, _ = _triangle(t, tris)
    if not ok:
        return 1, 0, 1, 0
    bx0, bx1, by0, by1 = _pixel_bounds(x0, y0, x1, y1, x2, y2, width, height)
    if bx0 > bx1 or by0 > by1:
        return 1, 0, 1, 0
    return bx0 // tile, bx1 // tile, by0 // tile, by1 // tile


def bin_triangles(tris, width, height, tile):
    """Bin triangles to tiles. Returns ``(offsets (T+1,), items (K,) int32)``: the triangles
    of tile ``k`` (row-major tiles of ``tile`` × ``tile`` pixels) are
    ``items[offsets[k]:offsets[k+1]]``, in increasing triangle order. Fewer than
    :data:`~engine.kernels.NUMPY_BELOW` triangles are binned in numpy
    (:func:`bin_triangles_numpy`), more by the kernels (:func:`bin_triangles_threads`); the
    same lists either way."""
    if tris.faces.shape[0] + tris.cface.shape[0] < NUMPY_BELOW:
        return bin_triangles_numpy(tris, width, height, tile)
    return bin_triangles_threads(tris, width, height, tile)


def bin_triangles_threads(tris, width, height, tile):
    """:func:`bin_triangles` by kernels. One pass over chunks of triangles, on threads
    (:func:`_count_tiles`), finds each triangle's tile range and counts, per chunk, the
    triangles of every tile; the lists are then filled in one serial pass over those ranges
    (:func:`_fill_tiles`)."""
    tiles_x = (width + tile - 1) // tile
    tiles_y = (height + tile - 1) // tile
    n_tri = tris.faces.shape[0] + tris.cface.shape[0]
    n_chunks = max(1, min(64, n_tri // 2048))
    counts = np.zeros((n_chunks, tiles_x * tiles_y), dtype=np.int64)
    ranges = np.empty((n_tri, 4), dtype=np.int64)
    run_parts(_count_tiles, tris, width, height, tile, counts, ranges)
    return _fill_tiles(ranges, counts, tiles_x)


def _first_min(a, b):
    """numba's (Python's) ``min(a, b)`` element-wise: ``b`` where ``b < a``, else ``a`` (a
    NaN ``a`` is kept, a NaN ``b`` is not; ``np.minimum`` and ``np.fmin`` differ)."""
    return np.where(b < a, b, a)


def _first_max(a, b):
    """numba's (Python's) ``max(a, b)`` element-wise: ``b`` where ``b > a``, else ``a``."""
    return np.where(b > a, b, a)


def bin_triangles_numpy(tris, width, height, tile):
    """:func:`bin_triangles` in numpy, for few triangles (:data:`~engine.kernels.NUMPY_BELOW`):
    the same tile ranges (:func:`_tile_range`'s operations element-wise, with numba's
    ``min``/``max`` and its NaN behaviour) and the same lists, each tile's in increasing
    triangle order (a stable sort of the (tile, triangle) pairs by tile)."""
    xy = np.concatenate([tris.vxy[tris.faces], tris.cxy])  # (T, 3, 2)
    ok = np.concatenate([tris.kind == _DIRECT, tris.cface >= 0])
    x, y = xy[:, :, 0], xy[:, :, 1]
    minx = _first_min(x[:, 0], _first_min(x[:, 1], x[:, 2]))
    maxx = _first_max(x[:, 0], _first_max(x[:, 1], x[:, 2]))
    miny = _first_min(y[:, 0], _first_min(y[:, 1], y[:, 2]))
    maxy = _first_max(y[:, 0], _first_max(y[:, 1], y[:, 2]))
    with np.errstate(invalid="ignore"):
        lo_x = _first_max(0.0, np.ceil(_first_max(minx, -1.0) - 0.5))
        hi_x = _first_min(width - 1.0, np.floor(_first_min(maxx, width + 1.0) - 0.5))
        lo_y = _first_max(0.0, np.ceil(_first_max(miny, -1.0) - 0.5))
        hi_y = _first_min(height - 1.0, np.floor(_first_min(maxy, height + 1.0) - 0.5))
        drawn = ok & (lo_x <= hi_x) & (lo_y <= hi_y)
    t = np.flatnonzero(drawn)
    tx0 = lo_x[t].astype(np.int64) // tile
    tx1 = hi_x[t].astype(np.int64) // tile
    ty0 = lo_y[t].astype(np.int64) // tile
    ty1 = hi_y[t].astype(np.int64) // tile
    nx = tx1 - tx0 + 1
    per = nx * (ty1 - ty0 + 1)
    first = np.cumsum(per) - per
    k = np.arange(int(per.sum())) - np.repeat(first, per)  # the pair's place in its triangle
    nx_pair = np.repeat(nx, per)
    tiles_x = (width + tile - 1) // tile
    n_tiles = tiles_x * ((height + tile - 1) // tile)
    tile_of = ((np.repeat(ty0, per) + k // nx_pair) * tiles_x
               + np.repeat(tx0, per) + k % nx_pair)
    items = np.repeat(t, per)[np.argsort(tile_of, kind="stable")].astype(np.int32)
    offsets = np.zeros(n_tiles + 1, dtype=np.int64)
    np.cumsum(np.bincount(tile_of, minlength=n_tiles), out=offsets[1:])
    return offsets, items


@njit(cache=True, error_model="numpy", inline="always")
def _uncounted_triangles(tris):
    """``tris`` with every array an uncounted view (:func:`~engine.kernels.threads.uncounted`),
    for the rasterizer's kernels on threads, whose per-triangle helpers take the arrays.
    Inlined into the kernel that holds ``tris`` for the whole call, so no view outlives it."""
    return Triangles(uncounted(tris.vxy), uncounted(tris.vkey), uncounted(tris.faces),
                     uncounted(tris.kind), uncounted(tris.cxy), uncounted(tris.ckey),
                     uncounted(tris.cbeta), uncounted(tris.cface))


@njit(cache=True, error_model="numpy", nogil=True)
def _count_tiles(part, parts, tris, width, height, tile, counts, ranges):
    """Part ``part`` of ``parts`` of :func:`bin_triangles`' counting: for the triangles of
    chunks [part·C // parts, (part + 1)·C // parts) of C = ``counts.shape[0]``, their tile
    ranges into ``ranges`` (n, 4) and their tiles' counts into ``counts[chunk]``. The
    triangles' arrays are read through uncounted views: :func:`_triangle`, inline in the
    loop, would count references at every call (an atomic add on a line the threads share;
    binning 328k triangles took 85 ms on one thread instead of 35 so)."""
    view = _uncounted_triangles(tris)
    tiles_x = (width + tile - 1) // tile
    n_chunks = counts.shape[0]
    n_tri = ranges.shape[0]
    for c in range(part * n_chunks // parts, (part + 1) * n_chunks // parts):
        c_row = counts[c]
        for t in range(c * n_tri // n_chunks, (c + 1) * n_tri // n_chunks):
            tx0, tx1, ty0, ty1 = _tile_range(t, view, width, height, tile)
            ranges[t, 0] = tx0
            ranges[t, 1] = tx1
            ranges[t, 2] = ty0
            ranges[t, 3] = ty1
            for ty in range(ty0, ty1 + 1):
                for tx in range(tx0, tx1 + 1):
                    c_row[ty * tiles_x + tx] += 1
    return 0


@njit(cache=True, error_model="numpy")
def _fill_tiles(ranges, counts, tiles_x):
    """:func:`bin_triangles`' lists from the triangles' tile ranges and the chunks' counts
    (:func:`_count_tiles`): ``(offsets, items)``, in increasing triangle order a tile."""
    n_chunks, n_tiles = counts.shape
    offsets = np.zeros(n_tiles + 1, dtype=np.int64)
    fill = np.zeros(n_tiles, dtype=np.int64)
    total = 0
    for k in range(n_tiles):
        offsets[k] = total
        fill[k] = total
        for c in range(n_chunks):
            total += counts[c, k]
    offsets[n_tiles] = total
    items = np.empty(total, dtype=np.int32)
    for t in range(ranges.shape[0]):
        for ty in range(ranges[t, 2], ranges[t, 3] + 1):
            for tx in range(ranges[t, 0], ranges[t, 1] + 1):
                k = ty * tiles_x + tx
                items[fill[k]] = t
                fill[k] += 1
    return offsets, items


@njit(cache=True, error_model="numpy", inline="always")
def _edge_setup(ax, ay, bx, by):
    """Canonical form of edge a→b: ``(sign, ox, oy, dx, dy, top_left)`` with
    E(p) = sign·(dx·(py − oy) − dy·(px − ox)), evaluated from the lexicographically smaller
    endpoint so that the shared edge of two triangles gives exactly opposite values
    (watertight coverage); ``top_left`` is the top-left rule for a→b in y-down raster space."""
    dy = by - ay
    top_left = dy < 0.0 or (dy == 0.0 and bx > ax)
    if ax < bx or (ax == bx and ay < by):
        return 1.0, ax, ay, bx - ax, by - ay, top_left
    return -1.0, bx, by, ax - bx, ay - by, top_left


def interleaved_order(n):
    """A permutation of range(n) that interleaves distant items (tiles, rows), so that the
    contiguous parts of it each thread takes (the static chunks of a ``prange``, the parts of
    :func:`~engine.kernels.threads.run_parts`) get similar amounts of geometry."""
    stride = 1
    for s in (7919, 104729, 15485863):
        if np.gcd(s, n) == 1 and s % n != 0:
            stride = s % n or 1
            break
    return (np.arange(n, dtype=np.int64) * stride) % n if n > 0 else np.zeros(0, np.int64)


def interleaved_bands(n, band):
    """A permutation of range(n): bands of ``band`` consecutive items (the last one shorter),
    each in order, the bands in :func:`interleaved_order`. A thread's contiguous part of it
    gets bands from all over the image (balance), and consecutive items of a band touch
    neighbouring memory. The rasterizer draws its tiles so (a band is a row of tiles:
    consecutive tiles then write consecutive stretches of each G-buffer row, where distant
    tiles one after another made the write-out the larger half of the pass), and the shading
    pass its image rows (bands of :data:`~engine.kernels.shading.SHADE_BAND` rows:
    neighbouring rows show the same faces, whose data then come from the L2 cache even for
    a mesh larger than it; docs/benchmarks.md, "Tiles in rows" and "Rows in bands")."""
    n_bands = (n + band - 1) // band
    order = (interleaved_order(n_bands)[:, None] * band
             + np.arange(band, dtype=np.int64)[None, :]).reshape(-1)
    return order[order < n]


@njit(cache=True, error_model="numpy", inline="always")
def _span(lo, hi, s, dy, inv_dy, ox, r):
    """Narrow the pixel range [lo, hi] of a row to the pixels whose centre can be on the inner
    side of an edge (E = s·(r − dy·(x − ox)) ≥ 0, with x the centre): the root
    x* = ox + r·(1/dy), widened by one pixel, so that the exact per-pixel test inside the
    range decides. ``inv_dy`` is 1/dy, computed once a triangle: a row then costs no
    division, and the product's rounding (a few ulps of r/dy, under 3e-4 pixel where
    |r/dy| < 1e12) is far inside the widening, so the pixels covered do not change. Returns
    the range unchanged where the root is not finite or too large to locate to a pixel."""
    if dy == 0.0:
        return lo, hi
    u = r * inv_dy
    if not abs(u) < 1e12 or not abs(ox) < 1e12:
        return lo, hi
    x = ox + u - 0.5  # pixel index whose centre is at the root
    if s * dy > 0.0:  # E decreases with x: an upper bound
        hi = min(hi, np.floor(x) + 1.0)
    else:
        lo = max(lo, np.ceil(x) - 1.0)
    return lo, hi


@njit(cache=True, error_model="numpy", nogil=True)
def _rasterize_tiles(part, parts, tris, bins, projection, tile, affine, gbuffer):
    """Part ``part`` of ``parts`` of the rasterization (:func:`_draw_tiles`), with its
    tile-sized scratch. The scratch is made here and passed down as arguments because
    :func:`_draw_tiles` reads and writes it through uncounted views: numba frees a local
    array after its last use, not at the end of its function, so views of an array made in
    the same function would point into freed memory (:func:`~engine.kernels.threads.uncounted`)."""
    n = tile * tile
    return _draw_tiles(part, parts, tris, bins, projection, tile, affine, gbuffer,
                       np.empty(n), np.empty(n, dtype=np.int32), np.empty(n), np.empty(n))


@njit(cache=True, error_model="numpy", nogil=True)
def _draw_tiles(part, parts, tris, bins, projection, tile, affine, gbuffer, tz_, tf_, tb1_, tb2_):
    """Part ``part`` of ``parts`` of the rasterization (:func:`rasterize` runs the parts on
    threads, :func:`~engine.kernels.threads.run_parts`): the tiles
    ``bins.order[part·T // parts:(part + 1)·T // parts]``, into ``gbuffer``: ``face_id``,
    ``bary`` (written at covered pixels only: it must come zeroed) and, unless it has no
    rows, ``zbuf``; ``affine``: screen-space barycentrics instead of perspective-correct
    ones.

    Each tile keeps its depth, face and barycentrics in tile-sized scratch arrays (28 bytes
    a pixel, 112 KiB for a tile of 64, in the L2 cache) while its triangles are drawn, and
    writes the G-buffer once at the end:
    ``tz_`` (tile², float64 depth keys), ``tf_`` (int32 faces), ``tb1_``, ``tb2_`` (float64
    barycentrics). The arrays are read and written through uncounted views
    (:func:`_count_tiles`: why)."""
    tris = _uncounted_triangles(tris)
    offsets, items, order = uncounted(bins.offsets), uncounted(bins.items), uncounted(bins.order)
    face_id, bary = uncounted(gbuffer.face_id), uncounted(gbuffer.bary)
    zbuf = uncounted(gbuffer.zbuf)
    perspective, width, height = projection.perspective, projection.width, projection.height
    hyperbolic = perspective and not affine  # weight by 1/w
    faces, cbeta, cface = tris.faces, tris.cbeta, tris.cface
    tiles_x = (width + tile - 1) // tile
    n_tiles = order.shape[0]
    keep_z = zbuf.shape[0] > 0
    nf = faces.shape[0]
    tz, tf, tb1, tb2 = uncounted(tz_), uncounted(tf_), uncounted(tb1_), uncounted(tb2_)
    for kk in range(part * n_tiles // parts, (part + 1) * n_tiles // parts):
        k = order[kk]
        tx0 = (k % tiles_x) * tile
        ty0 = (k // tiles_x) * tile
        tx1 = min(tx0 + tile, width) - 1
        ty1 = min(ty0 + tile, height) - 1
        tz[:] = -np.inf  # the only scratch to clear: the others are read where tz was set
        for it in range(offsets[k], offsets[k + 1]):
            t = items[it]
            _, x0, y0, x1, y1, x2, y2, z0, z1, z2 = _triangle(t, tris)
            if t < nf:
                f = t
                p01, p11, p21, p02, p12, p22 = 0.0, 1.0, 0.0, 0.0, 0.0, 1.0
            else:
                s = t - nf
                f = cface[s]
                p01, p11, p21 = cbeta[s, 0, 1], cbeta[s, 1, 1], cbeta[s, 2, 1]
                p02, p12, p22 = cbeta[s, 0, 2], cbeta[s, 1, 2], cbeta[s, 2, 2]
            _draw_triangle(f, (x0, y0, x1, y1, x2, y2, z0, z1, z2),
                           (p01, p11, p21, p02, p12, p22), hyperbolic,
                           (tx0, ty0, tx1, ty1, width, height, tile), (tz, tf, tb1, tb2))
        for py in range(ty0, ty1 + 1):
            row = (py - ty0) * tile - tx0
            for px in range(tx0, tx1 + 1):
                q = row + px
                if tz[q] > -np.inf:
                    face_id[py, px] = tf[q]
                    bary[py, px, 0] = tb1[q]
                    bary[py, px, 1] = tb2[q]
                else:  # bary stays 0 (the array comes zeroed): untouched pages cost nothing
                    face_id[py, px] = -1
            if keep_z:
                for px in range(tx0, tx1 + 1):
                    zbuf[py, px] = tz[row + px]
    return 0


@njit(cache=True, error_model="numpy", inline="always")
def _draw_triangle(f, corners, weights, hyperbolic, window, scratch):
    """Draw one triangle of face f into a tile's scratch buffers.

    ``corners`` = (x0, y0, x1, y1, x2, y2, z0, z1, z2): raster positions and depth keys;
    ``weights`` = (p01, p11, p21, p02, p12, p22): barycentric coordinate j (1 or 2) of vertex
    i in the face; ``hyperbolic``: weight by 1/w (the perspective depth keys z_i);
    ``window`` = (tx0, ty0, tx1, ty1, width, height, tile): the tile's pixel range and the
    image size; ``scratch`` = (tz, tf, tb1, tb2): the tile's depth, face and
    barycentric buffers, index (py − ty0)·tile + px − tx0."""
    x0, y0, x1, y1, x2, y2, z0, z1, z2 = corners
    p01, p11, p21, p02, p12, p22 = weights
    tx0, ty0, tx1, ty1, width, height, tile = window
    tz, tf, tb1, tb2 = scratch
    area = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0)
    if area == 0.0 or not np.isfinite(area):
        return
    if area < 0.0:  # make the area positive: swap vertices 1 and 2
        x1, y1, x2, y2 = x2, y2, x1, y1
        z1, z2 = z2, z1
        p11, p21 = p21, p11
        p12, p22 = p22, p12
    area = abs(area)
    bx0, bx1, by0, by1 = _pixel_bounds(x0, y0, x1, y1, x2, y2, width, height)
    bx0 = max(bx0, tx0)
    bx1 = min(bx1, tx1)
    by0 = max(by0, ty0)
    by1 = min(by1, ty1)
    inv_area = 1.0 / area
    w0 = z0 if hyperbolic else 1.0  # 1/w: the perspective depth key is 1/depth
    w1 = z1 if hyperbolic else 1.0
    w2 = z2 if hyperbolic else 1.0
    # Edge k is opposite vertex k, each in its canonical vertex order (origin o, direction d,
    # sign s) with the row term hoisted.
    s0, o0x, o0y, d0x, d0y, t0 = _edge_setup(x1, y1, x2, y2)
    s1, o1x, o1y, d1x, d1y, t1 = _edge_setup(x2, y2, x0, y0)
    s2, o2x, o2y, d2x, d2y, t2 = _edge_setup(x0, y0, x1, y1)
    i0 = 1.0 / d0y if d0y != 0.0 else 0.0  # _span's 1/dy, once a triangle
    i1 = 1.0 / d1y if d1y != 0.0 else 0.0
    i2 = 1.0 / d2y if d2y != 0.0 else 0.0
    for py in range(by0, by1 + 1):
        cy = py + 0.5
        r0 = d0x * (cy - o0y)
        r1 = d1x * (cy - o1y)
        r2 = d2x * (cy - o2y)
        lo, hi = float(bx0), float(bx1)
        lo, hi = _span(lo, hi, s0, d0y, i0, o0x, r0)
        lo, hi = _span(lo, hi, s1, d1y, i1, o1x, r1)
        lo, hi = _span(lo, hi, s2, d2y, i2, o2x, r2)
        row = (py - ty0) * tile - tx0
        # Branch-free body (selects): LLVM vectorizes this loop.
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
            q = np.uint64(row + px)  # unsigned: no negative-index wraparound, which stops SIMD
            z_old = tz[q]
            f_old = tf[q]
            # nearer, or as near and a lower face index: the result does not depend on the order
            # (f_old is stale where z_old is still −inf, but then z > z_old decides)
            take = inside & (s > 0.0) & ((z > z_old) | ((z == z_old) & (f < f_old)))
            tz[q] = z if take else z_old
            tf[q] = f if take else f_old
            b1_old = tb1[q]
            b2_old = tb2[q]
            tb1[q] = b1 if take else b1_old
            tb2[q] = b2 if take else b2_old


def raster_positions(cam, projection):
    """Raster position ``(V, 2)`` and depth key ``(V,)`` (1/depth or −depth) of each
    camera-space vertex ``cam`` (V, 3), as :func:`rasterize` projects them (meaningless for
    vertices behind the near plane)."""
    cam = np.ascontiguousarray(cam, dtype=np.float64)
    projection = Projection(float(projection.near), bool(projection.perspective),
                            float(projection.scale_x), float(projection.scale_y),
                            int(projection.width), int(projection.height))
    # small meshes in numpy: the kernel would cost a cold first run more than it saves
    small = cam.shape[0] < NUMPY_BELOW
    return (project_vertices_numpy if small else project_vertices)(cam, projection)


def rasterize(cam, faces, projection, *, tile=TILE, depth=True, skip=None, out=None,
              affine=False):
    """G-buffer of a mesh given in camera space.

    Parameters
    ----------
    cam : (V, 3) float64
        Vertices in camera space: x_c, y_c and depth along the view direction.
    faces : (F, 3) int64
        Vertex indices.
    projection : Projection
        Near plane, projection and image size (:meth:`engine.camera.CameraFrame.projection`).
    tile : int
        Tile side in pixels.
    skip : (F,) bool or None
        Faces not to draw (e.g. hidden back faces, :func:`engine.rendering.hidden_back_faces`).
    out : (face_id, bary) or None
        Arrays of the right shapes and types to write into instead of new ones (a renderer
        reusing its G-buffer: fresh pages cost a page fault each). ``bary`` is then only
        written at covered pixels; elsewhere it keeps finite values from before.
    affine : bool
        Screen-space linear barycentrics (no 1/w weighting) instead of perspective-correct
        ones; the same for an orthographic camera. Coverage and depth do not change.

    Returns
    -------
    face_id : (H, W) int32
        Nearest face per pixel, −1 where no face covers the pixel centre.
    bary : (H, W, 2) float64
        Perspective-correct (or, with ``affine``, screen-space) barycentrics (b1, b2) of the
        pixel centre in that face.
    depth_key : (H, W) float64 or None
        The depth key of the nearest surface (1/depth or −depth), −inf where uncovered; None
        with ``depth=False`` (a render does not need it, and writing it costs 8 bytes a pixel).
    """
    check_cache()  # before a kernel is loaded or compiled, not after (it would be dropped)
    cam = np.ascontiguousarray(cam, dtype=np.float64)
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    near, perspective = float(projection.near), bool(projection.perspective)
    width, height = int(projection.width), int(projection.height)
    projection = Projection(near, perspective, float(projection.scale_x),
                            float(projection.scale_y), width, height)
    if faces.shape[0] == 0:
        return (np.full((height, width), -1, dtype=np.int32), np.zeros((height, width, 2)),
                np.full((height, width), -np.inf) if depth else None)
    if faces.shape[0] >= 2**31 - 1:
        raise ValueError(f"{faces.shape[0]} faces: at most {2**31 - 2} can be rasterized")
    if out is None:
        face_id = np.empty((height, width), dtype=np.int32)
        bary = np.zeros((height, width, 2), dtype=np.float64)
    else:
        face_id, bary = out
        if (face_id.shape != (height, width) or face_id.dtype != np.int32
                or bary.shape != (height, width, 2) or bary.dtype != np.float64
                or not (face_id.flags.c_contiguous and bary.flags.c_contiguous)):
            raise ValueError("out: expected C-contiguous (H, W) int32 and (H, W, 2) float64 arrays")
    zbuf = np.empty((height, width) if depth else (0, 0))
    vxy, vkey = raster_positions(cam, projection)
    skip = np.zeros(0, np.bool_) if skip is None else np.ascontiguousarray(skip, dtype=np.bool_)
    if skip.shape[0] not in (0, faces.shape[0]):
        raise ValueError(f"skip has {skip.shape[0]} entries for {faces.shape[0]} faces")
    kind = (classify_faces_numpy if faces.shape[0] < NUMPY_BELOW else classify_faces)(
        cam, faces, near, skip)
    clipped = np.flatnonzero(kind == _CLIPPED)
    if clipped.size:
        cxy, ckey, cbeta, cface = clip_faces(cam, faces, clipped, projection)
    else:  # the usual case: no kernel to load
        cxy, ckey, cbeta = np.zeros((0, 3, 2)), np.zeros((0, 3)), np.zeros((0, 3, 3))
        cface = np.zeros(0, dtype=np.int64)
    tris = Triangles(vxy, vkey, faces, kind, cxy, ckey, cbeta, cface)
    offsets, items = bin_triangles(tris, width, height, int(tile))
    tiles_x = (width + int(tile) - 1) // int(tile)
    bins = Bins(offsets, items, interleaved_bands(offsets.shape[0] - 1, tiles_x))
    run_parts(_rasterize_tiles, tris, bins, projection, int(tile), bool(affine),
              GBuffer(face_id, bary, zbuf))
    return face_id, bary, zbuf if depth else None
