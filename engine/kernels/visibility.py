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
* :func:`occluded_towards` — the same for a row of rays towards one light in an opaque scene,
  in one call (the per-pixel shadow pass), traced in packets of :data:`PACKET` rays with SIMD
  box and triangle tests: the same answers, without the per-ray cost of passing the bundle;
  :func:`filtered_towards` likewise, ray by ray, with the filters' transmittances, in a
  scene with transmitting surfaces.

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
import os
from collections import namedtuple
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import numba
from numba import njit, prange

from ..vectors import cross_rows
from . import check_cache
from .texturing import textured_transmittance
from .threads import run_parts, uncounted

LEAF_SIZE = 4
"""Triangles per leaf below which a node is never split."""
MAX_LEAF = 16
"""A node of more triangles than this is always split (when its centroids differ)."""
BINS = 16
"""SAH bins per axis."""
MAX_DEPTH = 60
"""Deepest node of a BVH; the traversal stack holds STACK entries, the last of them the
ray's occluder cache (:data:`CACHE_SLOT`)."""
STACK = 65
CACHE_SLOT = STACK - 1
"""Index of the traversal scratch that remembers the triangle (its slot in ``tris``) that
blocked the last ray traced with that scratch: :func:`trace` tests it first. The scratch lives
per thread, per row and light in the shading passes, so neighbouring rays towards one light
share it; its initial contents may be anything (see :func:`_cached_occluder`)."""
MAX_FILTER_HITS = 16
"""Transmitting surfaces a shadow ray records; a ray crossing more is treated as blocked."""
HIT_U, HIT_V = MAX_FILTER_HITS, 2 * MAX_FILTER_HITS
"""Where :func:`trace` records a transmitting hit's barycentrics b1, b2 in ``hit_t`` (after the
distances), and its face in ``hit_m`` (at ``HIT_U`` + j, after the materials), in scenes with
textured transmittances (:func:`hit_scratch`); ``hit_t[HIT_TEXEL:]`` is the texel scratch."""
HIT_TEXEL = 3 * MAX_FILTER_HITS
EPSILON_SCALE = 1e-7
"""Shadow-ray origin offset along the geometric normal, times the scene's bounding-box diagonal."""

BVH = namedtuple("BVH", "lo hi child count tris face leaf node_object face_object "
                        "face_plane face_support support_margin object_root object_sphere "
                        "parent")
BVH.__doc__ = """A flattened BVH over T triangles in N nodes: ``lo``, ``hi`` (N, 3) float64
node bounds; ``child`` (N,) int32, an inner node's left child (the right one follows it) or a
leaf's first triangle; ``count`` (N,) int32, a leaf's number of triangles (0: an inner node);
``tris`` (T, 9) float64, each triangle's v0, e1 = v1 − v0, e2 = v2 − v0 in leaf order;
``face`` (T,) int32, its face index; ``leaf`` (T,) int32 the leaf holding each triangle slot
(for the occluder cache, :func:`_cached_occluder`); ``parent`` (N,) int32 each node's
parent (−1 at the root: :func:`occluded_towards`'s way up from an occluder's leaf). A node's
box holds its children's (the occluder cache relies on it). No nodes (N = 0): nothing can
occlude.

Built per object (:func:`build_bvh` with ``face_object``), it is two-level: a tree over the
objects' boxes whose leaves are the roots of the objects' own trees, and then
``node_object`` (N,) int32 is the object of each node's subtree (−1 above the objects),
``face_object`` (F,) int32 each face's object, ``face_plane`` (F, 4) float64 each face's
unit normal n and n·v0, and ``face_support`` (F,) int8 bit 1 when the face's plane supports
its object from the front (every vertex of the object has n·v − n·v0 ≤ ``support_margin``,
world units), bit 2 from behind (≥ −``support_margin``): a convex object's faces have bit 1,
a planar object's both. ``object_root`` (K,) int32 is the root node of each object's tree
(−1: an object without faces in the BVH) and ``object_sphere`` (K, 4) float64 a sphere
holding it, centre and squared radius (:func:`_object_spheres`): a ray that passes an
object's root box but not its sphere skips the object's tree (:func:`_sphere_hit`).
Without objects those face and object arrays have no rows and ``node_object`` is all −1
(:func:`trace` then skips no object)."""

Occluders = namedtuple("Occluders", BVH._fields + (
    "faces", "face_filter", "kt", "epsilon", "polygon", "kt_texture", "kt_basis", "kt_texels",
    "kt_levels", "kt_tex", "kt_tex_transform", "kt_uvs", "kt_uv_map"))
Occluders.__doc__ = """What shadow rays are traced against: the fields of a :class:`BVH` (flat:
numba's parallel loops take no nested tuples); ``faces``
(F, 3) int64 the meshes' vertex indices (to skip a Gouraud vertex's faces); ``face_filter``
(F,) int32, the row of ``kt`` of a transmitting face, −1 for an opaque one (or (0,): every
face is opaque); ``kt`` (M, C) float64 the transmittance of each material in the render's
channels (or (0, C)); ``epsilon`` the origin offset in world units.

Textured transmittances (``kt = { texture }``, :func:`textured_transmittance`), or arrays
with no rows: ``kt_texture`` (M,) int64 the texture of each material's kt (−1: none; (0,):
no material has one); ``kt_basis`` (M, 3, C) float64 tint_k · B_k, the uplift basis of an
RGB texel in the render's channels (0 in the XYZ channels of a ``samples+xyz`` layout, which
the passes integrate from the samples); the
texel store, laid out as :class:`~engine.kernels.texturing.Texturing`'s (``kt_texels``
float32; ``kt_levels`` (3, L) int64, each level's offset, width and height; ``kt_tex``
(6, T) int64, each texture's first level, number of levels, channels, wrap, filter and
kind (1: spectral); ``kt_tex_transform`` (T, 4)), few arrays because every kernel that
takes the bundle passes each of them on (compile time); ``kt_uvs``
(V, 2) the vertices' texture coordinates and ``kt_uv_map`` (F, 9) the faces' projective UV
maps (trilinear filtering of the layers seen through, :func:`~engine.kernels.texturing.uv_derivatives`)."""

KtTextures = namedtuple("KtTextures", Occluders._fields[Occluders._fields.index("kt_texture"):])
KtTextures.__doc__ = """The ``kt_*`` fields of :class:`Occluders` (:func:`no_kt_textures`)."""


def no_kt_textures(channels: int) -> KtTextures:
    """The kt-texture fields of a scene without textured transmittances."""
    return KtTextures(np.zeros(0, np.int64), np.zeros((0, 3, channels)), np.zeros(0, np.float32),
                      np.zeros((3, 0), np.int64), np.zeros((6, 0), np.int64), np.zeros((0, 4)),
                      np.zeros((0, 2)), np.zeros((0, 9)))


def empty_bvh() -> BVH:
    return BVH(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.int32), np.zeros(0, np.int32),
               np.zeros((0, 9)), np.zeros(0, np.int32),
               np.zeros(0, np.int32), np.zeros(0, np.int32), np.zeros(0, np.int32),
               np.zeros((0, 4)), np.zeros(0, np.int8), 0.0, np.zeros(0, np.int32),
               np.zeros((0, 4)), np.zeros(0, np.int32))


def make_occluders(bvh: BVH, faces: np.ndarray, face_filter: np.ndarray | None = None,
                   kt: np.ndarray | None = None, epsilon: float = 0.0, channels: int = 3,
                   polygon: np.ndarray | None = None,
                   kt_textures: KtTextures | None = None) -> Occluders:
    """An :class:`Occluders` bundle: ``face_filter`` None for an all-opaque scene, ``polygon``
    None where a skipped face is skipped alone, ``kt_textures`` None without textured
    transmittances."""
    if face_filter is None:
        face_filter = np.zeros(0, np.int32)
        kt = np.zeros((0, channels))
    return Occluders(*bvh, np.ascontiguousarray(faces, dtype=np.int64),
                     np.ascontiguousarray(face_filter, dtype=np.int32),
                     np.ascontiguousarray(kt, dtype=np.float64), float(epsilon),
                     np.ascontiguousarray(np.zeros(0) if polygon is None else polygon,
                                          dtype=np.int64),
                     *(no_kt_textures(channels) if kt_textures is None else kt_textures))


def node_links(child: np.ndarray, count: np.ndarray, n_tris: int) -> tuple[np.ndarray, np.ndarray]:
    """(parent (N,) int32, −1 at the root; leaf (T,) int32, the leaf of each triangle slot)."""
    parent = np.full(count.shape[0], -1, dtype=np.int32)
    leaf = np.zeros(n_tris, dtype=np.int32)
    inner = np.flatnonzero(count == 0)
    parent[child[inner]] = inner
    parent[child[inner] + 1] = inner
    leaves = np.flatnonzero(count > 0)
    if leaves.size:
        n = count[leaves].astype(np.int64)
        within = np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
        leaf[np.repeat(child[leaves].astype(np.int64), n) + within] = np.repeat(leaves, n)
    return parent, leaf


def no_occluders(channels: int) -> Occluders:
    """Occluders of a render that traces no shadow ray."""
    return make_occluders(empty_bvh(), np.zeros((0, 3), np.int64), channels=channels)


def build_bvh(positions: np.ndarray, faces: np.ndarray, use: np.ndarray | None = None,
              face_object: np.ndarray | None = None, face_normals: np.ndarray | None = None) -> BVH:
    """BVH over the faces of a mesh (``positions`` (V, 3), ``faces`` (F, 3)); ``use`` (F,)
    bool selects faces (default all). Zero-area faces are left out (no ray can hit them).

    With ``face_object`` (F,) int and the unit ``face_normals`` (F, 3) the BVH is two-level
    (see :class:`BVH`): one binned-SAH tree per object under a tree over the objects, with
    each face's support bits. With one object the tree is the same as without."""
    check_cache()  # before a kernel is loaded or compiled, not after (it would be dropped)
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    positions = np.ascontiguousarray(positions, dtype=np.float64)
    ids = np.arange(faces.shape[0], dtype=np.int64) if use is None else np.flatnonzero(use)
    # large meshes: the triangles' boxes and centroids in one pass, no (F, 3, 3) temporaries
    # (fresh pages cost this machine about 4 ms a MB, and numpy made 300 MB of them at 650k
    # faces); small ones in numpy, which compiles nothing (the kernels cost a cold first run
    # about 1 s of CPU)
    large = ids.size >= KERNEL_FACES
    t_lo, t_hi, t_c, keep = (_triangle_boxes if large else _triangle_boxes_numpy)(positions, faces, ids)
    ids, t_lo, t_hi, t_c = ids[keep], t_lo[keep], t_hi[keep], t_c[keep]
    if ids.size == 0:
        return empty_bvh()
    if face_object is None:
        lo, hi, child, count, order = _build(t_lo, t_hi, t_c)
        node_object = np.full(count.shape[0], -1, dtype=np.int32)
    else:
        lo, hi, child, count, order, node_object = _two_level(
            t_lo, t_hi, t_c, np.asarray(face_object, dtype=np.int64)[ids])
    tris = (_leaf_triangles if large else _leaf_triangles_numpy)(positions, faces, ids[order])
    parent, leaf = node_links(child, count, tris.shape[0])
    none = (np.zeros(0, np.int32), np.zeros((0, 4)), np.zeros(0, np.int8), 0.0,
            np.zeros(0, np.int32), np.zeros((0, 4)))
    bvh = BVH(lo, hi, child, count, tris, ids[order].astype(np.int32), leaf, node_object,
              *none, parent)
    if face_object is None:
        return bvh
    n = np.ascontiguousarray(face_normals, dtype=np.float64)
    plane = np.ascontiguousarray(np.concatenate(
        [n, np.einsum("ij,ij->i", n, positions[faces[:, 0]])[:, None]],
        axis=1))
    margin = SUPPORT_SCALE * float(np.linalg.norm(t_hi.max(axis=0) - t_lo.min(axis=0)))
    fobj = np.ascontiguousarray(face_object, dtype=np.int32)
    roots = np.full(int(fobj.max()) + 1 if fobj.size else 0, -1, dtype=np.int64)
    objects_here = np.flatnonzero(node_object >= 0)
    # an object's root: its node whose parent is above the objects (or the root itself)
    tops = objects_here[(parent[objects_here] < 0) | (node_object[np.maximum(parent[objects_here], 0)] < 0)]
    roots[node_object[tops]] = tops
    support = _support_bits(positions, faces, ids, fobj, plane, margin, lo, hi, child, count,
                            tris, roots)
    sphere = (_object_spheres if large else _object_spheres_numpy)(
        positions, faces, ids[order], fobj, roots, lo, hi)
    return bvh._replace(face_object=fobj, face_plane=plane, face_support=support,
                        support_margin=margin, object_root=roots.astype(np.int32),
                        object_sphere=sphere)


KERNEL_FACES = 100_000
"""Faces from which :func:`build_bvh` prepares the triangles in kernels rather than numpy."""

SPHERE_MARGIN = 1e-9
"""How much :func:`_object_spheres` widens a sphere's radius R, times R plus the largest
|coordinate| of its centre: far above the rounding of :func:`_sphere_hit` and of
:func:`ray_triangle` (a few units of 1e-16 of those sizes), far below anything a ray could
see."""


def _object_spheres_numpy(positions, faces, ids, fobj, roots, lo, hi):
    """(K, 4): for each object k with a root ``roots[k]`` ≥ 0, the centre c of its root box
    (``lo``, ``hi``) and r², r = (1 + m)·R + m·max|c|, R the largest |v − c| over the
    vertices of its faces among ``ids``, m = :data:`SPHERE_MARGIN`; r² = −1 for an object
    without a root. Every point of the object's triangles is within R of c (a triangle is
    the convex hull of its vertices), so within r of it with rounding."""
    sphere = np.zeros((roots.shape[0], 4))
    sphere[:, 3] = -1.0
    has = roots >= 0
    centre = (lo[roots[has]] + hi[roots[has]]) / 2
    sphere[has, :3] = centre
    obj = fobj[ids]
    radius2 = np.zeros(roots.shape[0])
    for k in range(3):
        d = positions[faces[ids, k]] - sphere[obj, :3]
        np.maximum.at(radius2, obj, d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])
    radius = np.sqrt(radius2)
    r = (1.0 + SPHERE_MARGIN) * radius + SPHERE_MARGIN * np.abs(sphere[:, :3]).max(axis=1)
    sphere[has, 3] = r[has] * r[has]
    return sphere


@njit(cache=True, error_model="numpy")
def _object_spheres(positions, faces, ids, fobj, roots, lo, hi):
    """:func:`_object_spheres_numpy` in one pass over the faces (large meshes: no (F, 3)
    temporaries); the same values."""
    n_obj = roots.shape[0]
    sphere = np.zeros((n_obj, 4))
    radius2 = np.zeros(n_obj)
    for k in range(n_obj):
        sphere[k, 3] = -1.0
        if roots[k] >= 0:
            for a in range(3):
                sphere[k, a] = (lo[roots[k], a] + hi[roots[k], a]) / 2
    for i in range(ids.shape[0]):
        f = ids[i]
        k = fobj[f]
        for c in range(3):
            v = faces[f, c]
            dx = positions[v, 0] - sphere[k, 0]
            dy = positions[v, 1] - sphere[k, 1]
            dz = positions[v, 2] - sphere[k, 2]
            radius2[k] = max(radius2[k], dx * dx + dy * dy + dz * dz)
    for k in range(n_obj):
        if roots[k] >= 0:
            big = max(abs(sphere[k, 0]), max(abs(sphere[k, 1]), abs(sphere[k, 2])))
            r = (1.0 + SPHERE_MARGIN) * math.sqrt(radius2[k]) + SPHERE_MARGIN * big
            sphere[k, 3] = r * r
    return sphere


def _triangle_boxes_numpy(positions, faces, ids):
    """:func:`_triangle_boxes` in numpy: the same values."""
    tri = positions[faces[ids]]
    v0, v1, v2 = tri[:, 0], tri[:, 1], tri[:, 2]
    keep = np.any(cross_rows(v1 - v0, v2 - v0) != 0.0, axis=1)
    return (np.minimum(np.minimum(v0, v1), v2), np.maximum(np.maximum(v0, v1), v2),
            (v0 + v1 + v2) / 3, keep)


def _leaf_triangles_numpy(positions, faces, ids):
    """:func:`_leaf_triangles` in numpy: the same values."""
    tri = positions[faces[ids]]
    return np.ascontiguousarray(np.concatenate([tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]],
                                               axis=1))


@njit(cache=True, error_model="numpy")
def _triangle_boxes(positions, faces, ids):
    """For the faces ``ids``: each triangle's box (lo, hi) and centroid (F, 3), and whether
    its area is not 0 (e1 × e2 ≠ 0 with e1 = v1 − v0, e2 = v2 − v0), as numpy computes them
    (the centroid's sum in corner order, then / 3)."""
    n = ids.shape[0]
    lo = np.empty((n, 3))
    hi = np.empty((n, 3))
    centre = np.empty((n, 3))
    keep = np.empty(n, dtype=np.bool_)
    for i in range(n):
        f = ids[i]
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        for k in range(3):
            x, y, z = positions[a, k], positions[b, k], positions[c, k]
            lo[i, k] = min(min(x, y), z)
            hi[i, k] = max(max(x, y), z)
            centre[i, k] = (x + y + z) / 3
        e1x = positions[b, 0] - positions[a, 0]
        e1y = positions[b, 1] - positions[a, 1]
        e1z = positions[b, 2] - positions[a, 2]
        e2x = positions[c, 0] - positions[a, 0]
        e2y = positions[c, 1] - positions[a, 1]
        e2z = positions[c, 2] - positions[a, 2]
        keep[i] = (e1y * e2z - e1z * e2y != 0.0 or e1z * e2x - e1x * e2z != 0.0
                   or e1x * e2y - e1y * e2x != 0.0)
    return lo, hi, centre, keep


@njit(cache=True, error_model="numpy")
def _leaf_triangles(positions, faces, ids):
    """``tris`` (:class:`BVH`): (v0, v1 − v0, v2 − v0) of the faces ``ids``, (T, 9)."""
    tris = np.empty((ids.shape[0], 9))
    for i in range(ids.shape[0]):
        f = ids[i]
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        for k in range(3):
            tris[i, k] = positions[a, k]
            tris[i, 3 + k] = positions[b, k] - positions[a, k]
            tris[i, 6 + k] = positions[c, k] - positions[a, k]
    return tris


SUPPORT_SCALE = 1e-12
"""Tolerance of the support bits (:class:`BVH`), times the BVH's bounding-box diagonal: far
below the shadow-ray origin offset (:data:`EPSILON_SCALE`), far above rounding."""


def _two_level(t_lo, t_hi, t_c, tri_object):
    """The two-level tree (:class:`BVH`): (lo, hi, child, count, order, node_object)."""
    objects = np.unique(tri_object)
    if objects.size == 1:
        lo, hi, child, count, order = _build(t_lo, t_hi, t_c)
        return lo, hi, child, count, order, np.full(count.shape[0], int(objects[0]), dtype=np.int32)
    subtrees = []
    for k in objects:
        idx = np.flatnonzero(tri_object == k)
        lo, hi, child, count, order = _build(np.ascontiguousarray(t_lo[idx]), np.ascontiguousarray(t_hi[idx]),
                                             np.ascontiguousarray(t_c[idx]))
        subtrees.append((int(k), idx[order], lo, hi, child, count))
    # the top tree: surface-area splits of the objects' boxes (_top_split); sibling slots
    # adjacent, as the traversal expects; a leaf slot is an object's root
    box_lo = np.array([st[2][0] for st in subtrees])
    box_hi = np.array([st[3][0] for st in subtrees])
    centre = (box_lo + box_hi) / 2
    top_lo, top_hi, top_child, slot_of = [None], [None], [0], {}
    # the whole tree within MAX_DEPTH (the traversal's stacks): the heuristic's splits down to
    # a depth from which median splits (ceil(log2 n) levels at most) and the deepest object
    # tree still fit; the heuristic alone could peel nested objects off one a level
    n_objects = len(subtrees)
    depths = [_tree_depth(st[5], st[4]) for st in subtrees]
    sah_depth = MAX_DEPTH - max(depths) - int(np.ceil(np.log2(n_objects)))
    deepest = 0
    stack = [(0, np.arange(n_objects), 0)]
    while stack:
        slot, members, depth = stack.pop()
        top_lo[slot] = box_lo[members].min(axis=0)
        top_hi[slot] = box_hi[members].max(axis=0)
        if len(members) == 1:
            slot_of[int(members[0])] = slot
            deepest = max(deepest, depth + depths[int(members[0])])
            continue
        if depth < sah_depth:
            first, second = _top_split(box_lo, box_hi, centre, members)
        else:
            first, second = _median_split(centre, members)
        left = len(top_lo)
        top_lo += [None, None]
        top_hi += [None, None]
        top_child += [0, 0]
        top_child[slot] = left
        stack.append((left + 1, second, depth + 1))
        stack.append((left, first, depth + 1))
    if deepest > MAX_DEPTH + 2:  # only where an object's own tree is nearly MAX_DEPTH deep
        raise ValueError(f"the shadow rays' BVH would be {deepest} levels deep: its traversal "
                         f"holds {MAX_DEPTH + 2}; split the scene's {n_objects} objects' "
                         "deepest meshes, or merge objects")
    n_top = len(top_lo)
    n_nodes = n_top + sum(st[5].shape[0] - 1 for st in subtrees)
    lo = np.empty((n_nodes, 3))
    hi = np.empty((n_nodes, 3))
    child = np.zeros(n_nodes, dtype=np.int32)
    count = np.zeros(n_nodes, dtype=np.int32)
    node_object = np.full(n_nodes, -1, dtype=np.int32)
    lo[:n_top] = np.array(top_lo)
    hi[:n_top] = np.array(top_hi)
    child[:n_top] = top_child
    orders = []
    node_base = n_top
    tri_base = 0
    for m, (k, order, s_lo, s_hi, s_child, s_count) in enumerate(subtrees):
        n = s_count.shape[0]
        # local node j >= 1 goes to node_base + j - 1; the local root to its top slot
        where = np.concatenate([[slot_of[m]], node_base + np.arange(n - 1)])
        lo[where] = s_lo
        hi[where] = s_hi
        count[where] = s_count
        inner = s_count == 0
        child[where] = np.where(inner, node_base + s_child - 1, tri_base + s_child)
        node_object[where] = k
        orders.append(order)
        node_base += n - 1
        tri_base += order.shape[0]
    return lo, hi, child, count, np.concatenate(orders), node_object


def _tree_depth(count, child):
    """Levels below the root of a flattened tree (:class:`BVH`'s ``count``, ``child``)."""
    frontier, depth = np.zeros(1, dtype=np.int64), -1
    while frontier.size:
        depth += 1
        inner = child[frontier[count[frontier] == 0]].astype(np.int64)
        frontier = np.concatenate([inner, inner + 1])
    return depth


def _median_split(centre, members):
    """``members`` halved at the median of their centres on the axis where they spread most
    (ties by index): the top tree's split where depth must be bounded."""
    axis = int(np.argmax(centre[members].max(axis=0) - centre[members].min(axis=0)))
    order = members[np.lexsort((members, centre[members, axis]))]
    return order[: order.shape[0] // 2], order[order.shape[0] // 2:]


def _half_areas(extent):
    """Half the surface area of boxes of ``extent`` (..., 3): xy + yz + zx."""
    x, y, z = extent[..., 0], extent[..., 1], extent[..., 2]
    return x * y + y * z + z * x


def _top_split(box_lo, box_hi, centre, members):
    """The objects ``members`` (int array, ≥ 2) split in two for the top tree: over the three
    axes, the members sorted by their boxes' centres (ties by index) and cut where
    A(left)·n_left + A(right)·n_right is least, A a box's half surface area (the surface
    area heuristic, swept over every cut). A median split of the centres put a ground
    plane's box, as large as the scene, on a path of halves it made as large: every ray
    then entered all of them (the 257 objects of render_speed's many-objects scene: 22 of
    a packet's 29 nodes were above the objects); here it is a child of the root.""" 
    n = members.shape[0]
    best_cost, best = np.inf, None
    for axis in range(3):
        order = members[np.lexsort((members, centre[members, axis]))]
        lo, hi = box_lo[order], box_hi[order]
        left = np.maximum.accumulate(hi, axis=0) - np.minimum.accumulate(lo, axis=0)
        right = (np.maximum.accumulate(hi[::-1], axis=0) - np.minimum.accumulate(lo[::-1], axis=0))[::-1]
        cost = _half_areas(left[:-1]) * np.arange(1, n) + _half_areas(right[1:]) * np.arange(n - 1, 0, -1)
        k = int(np.argmin(cost))
        if cost[k] < best_cost:
            best_cost, best = cost[k], (order[:k + 1], order[k + 1:])
    # and the largest box alone against the rest, which no cut of a centre order gives when
    # the large box's centre lies among the others' (a ground plane under its objects)
    area = _half_areas(box_hi[members] - box_lo[members])
    big = int(np.argmax(area))
    rest = np.delete(members, big)
    cost = area[big] + _half_areas(box_hi[rest].max(axis=0) - box_lo[rest].min(axis=0)) * (n - 1)
    if cost < best_cost:
        best_cost, best = cost, (members[big:big + 1], rest)
    if best is None:  # boxes of NaN extent: halves in index order
        return members[: n // 2], members[n // 2:]
    return best


HULL_FACES = 16384
"""Objects of at least this many (non-degenerate) faces may get their support bits from their
vertices' convex hull (:func:`_support_bits`); smaller ones get them from the
branch-and-bound over their own tree (:func:`_face_supports`)."""

HULL_SAMPLE = 256
"""Faces of a large object whose branch-and-bound :func:`_support_bits` runs to estimate what
the object's would cost."""

VISIT_SECONDS = 17e-9
QHULL_SECONDS = 14e-6
"""What a node of the branch-and-bound costs (one thread), and what qhull costs a point of
a dense smooth mesh (nearly all of them hull vertices), measured on icospheres of 82k and
328k faces: they choose between the two ways to the bits, not the bits."""

HULL_DIRECTIONS = 64
"""Directions (a Fibonacci sphere) whose extreme hull vertices are where the hull walks of
:func:`_hull_supports` start when a face has no vertex on the hull, or looks for its minimum."""


def _support_bits(positions, faces, ids, fobj, plane, margin, lo, hi, child, count, tris, roots):
    """``face_support`` (:class:`BVH`) of every face: each face's bits against the vertices of
    its object's non-degenerate faces ``ids``.

    The branch-and-bound over an object's tree (:func:`_face_supports`) must open every node
    whose box reaches past the face's plane; on a dense smooth convex mesh those are the
    leaves in a cap around the face, whose size grows with the mesh (about 1700 nodes a face
    for an icosphere of 328k triangles: 7.5 s of CPU). So an object of at least
    :data:`HULL_FACES` faces whose branch-and-bound would cost more than its convex hull
    (estimated from :data:`HULL_SAMPLE` of its faces) gets its bits from walks on the hull
    (:func:`_hull_supports`): the largest (smallest) n·v over the object's vertices is the
    largest (smallest) over its hull's vertices, and on a convex polytope a vertex no
    neighbour beats is the maximum. The hull is qhull's in float64; the walk reads the
    vertices' own positions, and ``margin`` (far above qhull's roundoff) absorbs the rest.
    An object qhull finds flat (no volume) goes back to the branch-and-bound."""
    n_faces = faces.shape[0]
    support = np.zeros(n_faces, dtype=np.int8)
    done = np.zeros(n_faces, dtype=bool)  # faces whose bits are in ``support``
    tree_object = fobj[ids]
    root = roots[fobj]
    candidates = {}  # object: (its faces, the vertices of its non-degenerate faces)
    for k in np.flatnonzero(np.bincount(tree_object, minlength=roots.shape[0]) >= HULL_FACES):
        fk = np.flatnonzero(fobj == k)
        # a contiguous copy: a strided view has numba layout 'A', which would compile
        # _face_supports a second time (its other call passes a contiguous array)
        sample = np.ascontiguousarray(fk[::max(1, fk.size // HULL_SAMPLE)])
        # the sample's bits, and what the rest of the object's would cost (one thread's
        # qhull against every thread's branch-and-bound)
        visits = run_parts(_face_supports, lo, hi, child, count, tris, root, plane, margin,
                           sample, support)
        done[sample] = True
        tree_seconds = visits / sample.size * fk.size * VISIT_SECONDS / numba.get_num_threads()
        vertices = np.unique(faces[ids[tree_object == k]])
        if vertices.size * QHULL_SECONDS < tree_seconds:
            candidates[int(k)] = fk, vertices
    hulls = {}
    if candidates:
        with ThreadPoolExecutor(max_workers=min(len(candidates), os.cpu_count() or 1)) as pool:
            # qhull releases the GIL: objects' hulls side by side
            hulls = dict(zip(candidates, pool.map(lambda c: _object_hull(positions, c[1]),
                                                  candidates.values())))
    directions = _fibonacci_directions(HULL_DIRECTIONS)
    for k, hull in hulls.items():
        if hull is None:
            continue
        points, adj_start, adj, of_vertex = hull
        fk = candidates[k][0]
        done[fk] = True
        front = of_vertex[faces[fk]]
        start = np.where(front[:, 0] >= 0, front[:, 0], np.where(front[:, 1] >= 0, front[:, 1], front[:, 2]))
        top = np.empty(directions.shape[0], dtype=np.int64)
        bottom = np.empty(directions.shape[0], dtype=np.int64)
        for a in range(0, directions.shape[0], 16):
            values = directions[a:a + 16] @ points.T  # (16, H): rows contiguous for argmax
            top[a:a + 16] = values.argmax(axis=1)
            bottom[a:a + 16] = values.argmin(axis=1)
        run_parts(_hull_supports, fk, plane, margin, points, adj_start, adj,
                  np.ascontiguousarray(start), directions, top, bottom, support)
    run_parts(_face_supports, lo, hi, child, count, tris, root, plane, margin,
              np.flatnonzero(~done), support)
    return support


def _object_hull(positions, vertices):
    """The convex hull of an object's vertices ``positions[vertices]``, for
    :func:`_hull_supports`: ``(points, adj_start, adj, of_vertex)``, the hull vertices'
    positions (H, 3), their neighbours along the hull's edges (CSR:
    ``adj[adj_start[h]:adj_start[h + 1]]``), and the hull vertex of each vertex of
    ``positions`` (−1: not on the hull). None where qhull finds no volume (a planar or
    straight object)."""
    from scipy.spatial import ConvexHull, QhullError

    points = positions[vertices]
    try:
        # centred: qhull's roundoff scales with the coordinates' size
        hull = ConvexHull(points - points.mean(axis=0), qhull_options="Qt")
    except (QhullError, ValueError):
        return None
    local = np.full(vertices.shape[0], -1, dtype=np.int64)
    local[hull.vertices] = np.arange(hull.vertices.shape[0])
    h = hull.vertices.shape[0]
    tri = local[hull.simplices]
    a = tri.ravel()
    b = tri[:, [1, 2, 0]].ravel()
    # both directions of every edge as a·h + b keys, sorted: the runs of one first vertex
    # are its neighbour lists (each neighbour twice, once from each triangle of the edge,
    # which costs the walks a few tests and saves a unique over millions of keys)
    keys = np.sort(np.concatenate([a * h + b, b * h + a]))
    adj_start = np.searchsorted(keys // h, np.arange(h + 1)).astype(np.int64)
    of_vertex = np.full(positions.shape[0], -1, dtype=np.int64)
    of_vertex[vertices[hull.vertices]] = np.arange(h)
    return np.ascontiguousarray(positions[vertices[hull.vertices]]), adj_start, keys % h, of_vertex


def _fibonacci_directions(n):
    """n unit vectors spread evenly over the sphere (the Fibonacci lattice), (n, 3)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    r = np.sqrt(1.0 - z * z)
    phi = np.pi * (3.0 - np.sqrt(5.0)) * k
    return np.ascontiguousarray(np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1))


@njit(cache=True, error_model="numpy", nogil=True)
def _hull_supports(part, parts, fk, plane, margin, points, adj_start, adj, start, directions,
                   top, bottom, out):
    """``out[f]`` (:class:`BVH`'s ``face_support``) for the faces f = ``fk[i]``, i = part,
    part + parts, … (:func:`~engine.kernels.threads.run_parts`) of one object, from its convex
    hull (:func:`_object_hull`): bit 1 unless a hull vertex has n·v − d > ``margin``, bit 2
    unless one has n·v − d < −``margin``, (n, d) = ``plane[f]``. Each is a steepest-ascent
    walk of s·(n·v − d) (s = 1, then −1) along the hull's edges, which stops at a vertex
    that beats the margin (the bit is off) or that no neighbour beats (the maximum: the bit
    is on). The first walk starts at the face's own vertex ``start[i]`` when it is on the
    hull, the walks otherwise at the extreme vertex (``top``, ``bottom``) of the nearest of
    ``directions``."""
    for i in range(part, fk.shape[0], parts):
        f = fk[i]
        nx, ny, nz, d = plane[f, 0], plane[f, 1], plane[f, 2], plane[f, 3]
        best = -2.0
        near = 0
        for a in range(directions.shape[0]):
            dot = nx * directions[a, 0] + ny * directions[a, 1] + nz * directions[a, 2]
            if dot > best:
                best = dot
                near = a
        bits = 0
        for side in range(2):
            s = 1.0 if side == 0 else -1.0
            c = (start[i] if start[i] >= 0 else top[near]) if side == 0 else bottom[near]
            value = s * (nx * points[c, 0] + ny * points[c, 1] + nz * points[c, 2] - d)
            while value <= margin:
                step = c
                for e in range(adj_start[c], adj_start[c + 1]):
                    u = adj[e]
                    v = s * (nx * points[u, 0] + ny * points[u, 1] + nz * points[u, 2] - d)
                    if v > value:
                        value = v
                        step = u
                if step == c:  # no neighbour beats it: the maximum, within the margin
                    bits += 1 if side == 0 else 2
                    break
                c = step
        out[f] = bits
    return 0


@njit(cache=True, error_model="numpy", nogil=True)
def _face_supports(part, parts, lo, hi, child, count, tris, root, plane, margin, todo, out):
    """``out[f]``: bit 1 when every vertex of the object under node ``root[f]`` (−1: none)
    has n·v − d ≤ margin for face f's plane (n, d) = ``plane[f]``, bit 2 when every one has
    n·v − d ≥ −margin, for the faces f = ``todo[i]``, i = part, part + parts, … (part
    ``part`` of ``parts``, :func:`~engine.kernels.threads.run_parts`). A branch-and-bound
    over the object's tree: a node is opened only while its box can hold a vertex that
    breaks a bit still set. Returns the number of nodes opened."""
    stack = np.empty(STACK, dtype=np.int64)
    total = 0
    for i in range(part, todo.shape[0], parts):
        f = todo[i]
        r = root[f]
        if r < 0:
            out[f] = 0
            continue
        nx, ny, nz, d = plane[f, 0], plane[f, 1], plane[f, 2], plane[f, 3]
        front = True
        back = True
        sp = 1
        stack[0] = r
        while sp > 0 and (front or back):
            total += 1
            sp -= 1
            node = stack[sp]
            bmax = (max(nx * lo[node, 0], nx * hi[node, 0]) + max(ny * lo[node, 1], ny * hi[node, 1])
                    + max(nz * lo[node, 2], nz * hi[node, 2]) - d)
            bmin = (min(nx * lo[node, 0], nx * hi[node, 0]) + min(ny * lo[node, 1], ny * hi[node, 1])
                    + min(nz * lo[node, 2], nz * hi[node, 2]) - d)
            if not ((front and bmax > margin) or (back and bmin < -margin)):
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
                for c in range(3):
                    vx = tris[i, 0] + (tris[i, 3 * c] if c > 0 else 0.0)
                    vy = tris[i, 1] + (tris[i, 3 * c + 1] if c > 0 else 0.0)
                    vz = tris[i, 2] + (tris[i, 3 * c + 2] if c > 0 else 0.0)
                    value = nx * vx + ny * vy + nz * vz - d
                    if value > margin:
                        front = False
                    if value < -margin:
                        back = False
        out[f] = (1 if front else 0) + (2 if back else 0)
    return total


@njit(cache=True, error_model="numpy", inline="always")
def _half_area(lx, ly, lz, hx, hy, hz):
    dx = hx - lx
    dy = hy - ly
    dz = hz - lz
    return dx * dy + dy * dz + dz * dx


def _build(tri_lo, tri_hi, centroid):
    """Binned-SAH build of the triangles' boxes ``tri_lo``, ``tri_hi`` (T, 3) and centroids
    (T, 3); returns (lo, hi, child, count, order): the node arrays and the triangles' order
    in the leaves (:func:`_build_nodes`, given its arrays here: allocating them in the
    kernel compiled six numpy overloads into it, 0.4 s of a cold first run)."""
    n = centroid.shape[0]
    order = np.arange(n)
    max_nodes = 2 * n - 1
    lo = np.empty((max_nodes, 3))
    hi = np.empty((max_nodes, 3))
    child = np.zeros(max_nodes, dtype=np.int32)
    count = np.zeros(max_nodes, dtype=np.int32)
    stack = np.empty((4, 2 * MAX_DEPTH + 4), dtype=np.int64)
    n_nodes = _build_nodes(tri_lo, tri_hi, centroid, order, lo, hi, child, count, stack,
                           np.empty((2, BINS, 3)), np.empty(BINS, dtype=np.int64),
                           np.empty(BINS), np.empty((2, 3)))
    return (lo[:n_nodes].copy(), hi[:n_nodes].copy(), child[:n_nodes].copy(),
            count[:n_nodes].copy(), order)


@njit(cache=True, error_model="numpy")
def _build_nodes(tri_lo, tri_hi, centroid, order, lo, hi, child, count, stack, bin_box, bin_n,
                 left_cost, centroid_box):
    """:func:`_build`'s kernel: fills the node arrays ``lo``, ``hi`` (2T − 1, 3), ``child``,
    ``count`` (2T − 1,) int32 and permutes ``order`` (T,) (0 … T − 1 on entry) into the
    leaves' order; returns the number of nodes. Scratch: ``stack`` (4, 2·MAX_DEPTH + 4) int64 (node,
    start, end, depth), ``bin_box`` (2, BINS, 3) (the bins' boxes), ``bin_n`` (BINS,) int64,
    ``left_cost`` (BINS,), ``centroid_box`` (2, 3) (a node's centroids' box)."""
    n = centroid.shape[0]
    st_node, st_s, st_e, st_d = stack[0], stack[1], stack[2], stack[3]
    bin_lo, bin_hi = bin_box[0], bin_box[1]
    cl, ch = centroid_box[0], centroid_box[1]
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
    return n_nodes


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


@njit(cache=True, error_model="numpy", inline="always")
def _sphere_hit(sphere, k, ox, oy, oz, dx, dy, dz, t_max):
    """Whether the ray O + t·D, 0 ≤ t ≤ t_max (D a unit vector), passes within r of centre c,
    ``sphere[k]`` = (c, r²): the point of the segment nearest c is O + t*·D, t* = (c − O)·D
    clamped to [0, t_max]. A ray that :func:`ray_triangle` finds meeting a triangle of the
    object does (:func:`_object_spheres`' margin holds the rounding of both)."""
    wx = sphere[k, 0] - ox
    wy = sphere[k, 1] - oy
    wz = sphere[k, 2] - oz
    t = wx * dx + wy * dy + wz * dz
    t = t if t > 0.0 else 0.0
    t = t if t < t_max else t_max
    ex = wx - t * dx
    ey = wy - t * dy
    ez = wz - t * dz
    return ex * ex + ey * ey + ez * ez <= sphere[k, 3]


@njit(cache=True, error_model="numpy", inline="always")
def _cached_occluder(lo, hi, leaf, tris, face, faces, face_filter, polygon, i, ox, oy, oz, dx,
                     dy, dz, ix, iy, iz, t_max, skip_face, skip_polygon, skip_vertex):
    """Whether triangle slot ``i`` (any int64; out of range: no) blocks the ray in the sense
    of :func:`trace`: it is opaque, not skipped, met at 0 < t < t_max by the same
    :func:`ray_triangle`, and the ray enters the box of its leaf by the same
    :func:`_box_hit`. Then it enters the box of every ancestor of the leaf too: a parent's
    box holds its children's (its bounds are the min and max of theirs), and each operation
    of the test is monotonic in the bounds (lo − o and hi − o rounded, times the same 1/d,
    then min, max and the clamps to [0, t_max]), so a larger box gives an entry t no later
    and an exit t no earlier, as computed, not only in exact arithmetic. So the traversal
    reaches that leaf (a box is skipped only when that test fails) and returns −1 there or
    before, and answering −1 at once gives the same visibility bit for bit, whatever the
    order of the traversal (tests/test_visibility.py checks the nesting on random rays).
    The arrays are :class:`Occluders`' fields."""
    if i < 0 or i >= tris.shape[0]:
        return False
    f = face[i]
    if f == skip_face or (skip_polygon >= 0 and polygon[f] == skip_polygon):
        return False
    if skip_vertex >= 0 and (faces[f, 0] == skip_vertex or faces[f, 1] == skip_vertex
                             or faces[f, 2] == skip_vertex):
        return False
    if face_filter.shape[0] > 0 and face_filter[f] >= 0:
        return False
    t, _, _ = ray_triangle(tris, i, ox, oy, oz, dx, dy, dz)
    if not (t > 0.0 and t < t_max):
        return False
    return _box_hit(lo, hi, leaf[i], ox, oy, oz, ix, iy, iz, t_max)


@njit(cache=True, error_model="numpy", inline="always")
def _own_object(face_support, face_plane, face_object, support_margin, f, ox, oy, oz, dx, dy,
                dz, t_max):
    """The object the ray O + t·D, 0 < t < t_max, from a point of face ``f`` cannot meet (−1:
    none): face f's plane supports its object (``face_support``, :class:`BVH`) and the
    whole ray stays on the far side of the plane by more than 4 × ``support_margin``. Every
    point of the object's triangles is within ``support_margin`` of the near side, so no
    ray–triangle test of the object could report a hit: the rays of a convex or planar
    object's lit side skip the object's tree."""
    if f < 0 or face_support.shape[0] == 0:
        return -1
    support = face_support[f]
    if support == 0:
        return -1
    p = face_plane
    s0 = p[f, 0] * ox + p[f, 1] * oy + p[f, 2] * oz - p[f, 3]
    sd = p[f, 0] * dx + p[f, 1] * dy + p[f, 2] * dz
    limit = 4.0 * support_margin
    # the ray's value at its far end (its least when it turns towards the plane)
    front = s0 if sd >= 0.0 else s0 + sd * t_max
    back = s0 if sd <= 0.0 else s0 + sd * t_max
    if (support & 1) and front > limit:
        return face_object[f]
    if (support & 2) and back < -limit:
        return face_object[f]
    return -1


@njit(cache=True, error_model="numpy", inline="always")
def trace(occluders, ox, oy, oz, dx, dy, dz, t_max, skip_face, skip_vertex, stack, hit_t, hit_m):
    """Faces met by the ray O + t·D (D a unit vector), 0 < t < t_max, other than
    ``skip_face`` (and the other faces of its polygon, when ``occluders.polygon`` has them)
    and the faces using ``skip_vertex`` (−1: none).

    The tree of the object of ``skip_face`` is skipped where the ray cannot meet it
    (:func:`_own_object`). First tests the triangle that blocked the last ray traced with this ``stack``
    (:data:`CACHE_SLOT`, :func:`_cached_occluder`): in an umbra it blocks the next ray too,
    and the traversal is skipped. An object's tree is entered only by rays that pass its
    sphere as well as its root box (:func:`_sphere_hit`: a sphere bounds a rounded object
    far more tightly than its box, whose corners send the rays that pass near it down the
    tree). Returns −1 as soon as an opaque face is met (any-hit, and
    remembered in the cache), else the number of transmitting faces met, recorded in ``hit_m`` (their rows of ``occluders.kt``) and ``hit_t``
    (with textured transmittances also their faces and barycentrics, :data:`HIT_U`); two
    hits of one material at the same t (a ray through the edge two triangles of a surface
    share) count once. More than :data:`MAX_FILTER_HITS` returns −1. The traversal itself
    is :func:`_traverse`, which takes the bundle's arrays one by one."""
    o = occluders
    return _traverse(o.lo, o.hi, o.child, o.count, o.tris, o.face, o.leaf, o.node_object,
                     o.face_object, o.face_plane, o.face_support, o.support_margin,
                     o.object_root, o.object_sphere, o.faces, o.face_filter, o.polygon,
                     o.kt_texture.shape[0] > 0, ox, oy, oz, dx, dy, dz, t_max, skip_face,
                     skip_vertex, stack, hit_t, hit_m)


@njit(cache=True, error_model="numpy", inline="always")
def _traverse(lo, hi, child, count, tris, face, leaf, node_object, face_object, face_plane,
              face_support, support_margin, object_root, object_sphere, faces, face_filter,
              polygon, kt_textured, ox, oy, oz, dx, dy, dz, t_max, skip_face, skip_vertex,
              stack, hit_t, hit_m):
    """:func:`trace` with :class:`Occluders`' fields as separate arguments (``kt_textured``:
    some kt is a texture), for loops over rays that take the bundle apart once
    (:func:`filtered_towards`): a call with the bundle costs every array's reference count
    twice, atomically, on Python threads."""
    # one exit: numba's reference-count pruning removes the inlined arguments' counts only
    # when each incref has its decref on every path, which a return in the loop defeats
    result = np.int64(0)
    if count.shape[0] > 0:
        filters = face_filter.shape[0] > 0
        has_sphere = object_root.shape[0] > 0
        skip_polygon = polygon[skip_face] if polygon.shape[0] > 0 and skip_face >= 0 else -1
        ix = _inverse(dx)
        iy = _inverse(dy)
        iz = _inverse(dz)
        if _cached_occluder(lo, hi, leaf, tris, face, faces, face_filter, polygon,
                            stack[CACHE_SLOT], ox, oy, oz, dx, dy, dz, ix, iy, iz, t_max,
                            skip_face, skip_polygon, skip_vertex):
            result = -1
        own = _own_object(face_support, face_plane, face_object, support_margin, skip_face, ox,
                          oy, oz, dx, dy, dz, t_max)
        n_hits = 0
        sp = 1 if result == 0 else 0
        stack[0] = 0
        while sp > 0:
            sp -= 1
            node = stack[sp]
            if own >= 0 and node_object[node] == own:
                continue
            if not _box_hit(lo, hi, node, ox, oy, oz, ix, iy, iz, t_max):
                continue
            ob = node_object[node]
            if (ob >= 0 and has_sphere and object_root[ob] == node
                    and not _sphere_hit(object_sphere, ob, ox, oy, oz, dx, dy, dz, t_max)):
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
                t, b1, b2 = ray_triangle(tris, i, ox, oy, oz, dx, dy, dz)
                if not (t > 0.0 and t < t_max):
                    continue
                m = face_filter[f] if filters else -1
                if m < 0:
                    stack[CACHE_SLOT] = i
                    result = -1
                    break
                seen = False
                for j in range(n_hits):
                    if hit_m[j] == m and abs(hit_t[j] - t) <= 1e-9 * max(t, 1e-300):
                        seen = True
                if seen:
                    continue
                if n_hits == MAX_FILTER_HITS:
                    result = -1
                    break
                hit_t[n_hits] = t
                hit_m[n_hits] = m
                if kt_textured:
                    hit_t[HIT_U + n_hits] = b1
                    hit_t[HIT_V + n_hits] = b2
                    hit_m[HIT_U + n_hits] = f
                n_hits += 1
            if result < 0:
                sp = 0
        if result == 0:
            result = n_hits
    return result


@njit(cache=True, error_model="numpy", inline="always")
def ray_towards_light(kind_directional, qx, qy, qz, ox, oy, oz):
    """(dx, dy, dz, t_max): the shadow ray from O towards a light, D a unit vector. For a
    directional light (``kind_directional``) D = (qx, qy, qz), the unit vector towards it, and
    t_max = ∞; else D = (Q − O)/|Q − O| and t_max = |Q − O|·(1 − 1e-9), so that a surface
    through the light does not hide it; t_max = 0 (no ray) when O is at Q. Scalars only: it is
    inlined into per-ray loops, where an array argument would cost reference counts."""
    if kind_directional:
        return qx, qy, qz, np.inf
    dx = qx - ox
    dy = qy - oy
    dz = qz - oz
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    if not d > 1e-300:
        return 0.0, 0.0, 0.0, 0.0
    inv = 1.0 / d
    return dx * inv, dy * inv, dz * inv, d * (1.0 - 1e-9)


@njit(cache=True, error_model="numpy", inline="always")
def shadow_ray(occluders, kind_directional, qx, qy, qz, ox, oy, oz, skip_face, skip_vertex,
               stack, hit_t, hit_m):
    """:func:`trace` from origin O towards a light (:func:`ray_towards_light`): the unit vector
    (qx, qy, qz) towards a directional light (``kind_directional``), else the light's position Q."""
    # one call of trace for both kinds: it is inlined, and every call site is a copy to compile
    dx, dy, dz, t_max = ray_towards_light(kind_directional, qx, qy, qz, ox, oy, oz)
    if not t_max > 0.0:
        return 0
    return trace(occluders, ox, oy, oz, dx, dy, dz, t_max, skip_face, skip_vertex, stack,
                 hit_t, hit_m)


PACKET = 8
"""Rays :func:`occluded_towards` traces together (two AVX2 registers of float64 per slab)."""
RAY_FIELDS = 10
"""Rows of :func:`occluded_towards`'s per-ray scratch: origin, direction, t_max, 1/direction."""


@njit(cache=True, error_model="numpy", inline="always")
def _inverse_lanes(d):
    """:func:`_inverse` without a branch (a select), so that a loop over rays runs as SIMD;
    the same value for every d, NaN included."""
    r = 1.0 / d
    big = 1e300 if d >= 0.0 else -1e300
    return big if abs(d) < 1e-300 else r


@njit(cache=True, error_model="numpy", inline="always")
def _packet_box(lo, hi, node, ray, p0):
    """Bit k set where ray p0 + k of ``ray`` (:func:`occluded_towards`'s scratch) enters node's
    box: :func:`_box_hit` for the :data:`PACKET` rays at once (the same operations, min and
    max written as selects, which are the same values; one loop that LLVM vectorizes)."""
    bx0, by0, bz0 = lo[node, 0], lo[node, 1], lo[node, 2]
    bx1, by1, bz1 = hi[node, 0], hi[node, 1], hi[node, 2]
    bits = np.int64(0)
    for k in range(PACKET):
        ox = ray[0, p0 + k]
        oy = ray[1, p0 + k]
        oz = ray[2, p0 + k]
        ix = ray[7, p0 + k]
        iy = ray[8, p0 + k]
        iz = ray[9, p0 + k]
        tx0 = (bx0 - ox) * ix
        tx1 = (bx1 - ox) * ix
        ty0 = (by0 - oy) * iy
        ty1 = (by1 - oy) * iy
        tz0 = (bz0 - oz) * iz
        tz1 = (bz1 - oz) * iz
        nx = tx0 if tx0 < tx1 else tx1
        fx = tx1 if tx0 < tx1 else tx0
        ny = ty0 if ty0 < ty1 else ty1
        fy = ty1 if ty0 < ty1 else ty0
        nz = tz0 if tz0 < tz1 else tz1
        fz = tz1 if tz0 < tz1 else tz0
        a = nx if nx > ny else ny
        c = nz if nz > 0.0 else 0.0
        t_near = a if a > c else c
        t_max = ray[6, p0 + k]
        a = fx if fx < fy else fy
        c = fz if fz < t_max else t_max
        t_far = a if a < c else c
        bits |= np.int64(t_near <= t_far) << k
    return bits


@njit(cache=True, error_model="numpy", inline="always")
def _packet_sphere(sphere, k, ray, p0):
    """Bit j set where ray p0 + j of ``ray`` passes :func:`_sphere_hit` of ``sphere[k]``: its
    operations for the :data:`PACKET` rays at once, written out (as :func:`_packet_box` is):
    calling the inline :func:`_sphere_hit` per lane gave the same bits and cost
    :func:`occluded_towards` 0.3–0.5 s more to compile."""
    cx, cy, cz, r2 = sphere[k, 0], sphere[k, 1], sphere[k, 2], sphere[k, 3]
    bits = np.int64(0)
    for j in range(PACKET):
        dx = ray[3, p0 + j]
        dy = ray[4, p0 + j]
        dz = ray[5, p0 + j]
        wx = cx - ray[0, p0 + j]
        wy = cy - ray[1, p0 + j]
        wz = cz - ray[2, p0 + j]
        t = wx * dx + wy * dy + wz * dz
        t = t if t > 0.0 else 0.0
        t_max = ray[6, p0 + j]
        t = t if t < t_max else t_max
        ex = wx - t * dx
        ey = wy - t * dy
        ez = wz - t * dz
        bits |= np.int64(ex * ex + ey * ey + ez * ez <= r2) << j
    return bits


@njit(cache=True, error_model="numpy", inline="always")
def _packet_triangle(tris, i, ray, p0):
    """Bit k set where :func:`ray_triangle` of triangle i and ray p0 + k gives 0 < t < t_max:
    its operations for the :data:`PACKET` rays at once, every lane computed and the early
    exits turned into the same conditions (det ≠ 0, not u < 0 or u > 1, not v < 0 or
    u + v > 1: NaNs pass them as they do there)."""
    v0x, v0y, v0z = tris[i, 0], tris[i, 1], tris[i, 2]
    e1x, e1y, e1z = tris[i, 3], tris[i, 4], tris[i, 5]
    e2x, e2y, e2z = tris[i, 6], tris[i, 7], tris[i, 8]
    bits = np.int64(0)
    for k in range(PACKET):
        dx = ray[3, p0 + k]
        dy = ray[4, p0 + k]
        dz = ray[5, p0 + k]
        px = dy * e2z - dz * e2y
        py = dz * e2x - dx * e2z
        pz = dx * e2y - dy * e2x
        det = e1x * px + e1y * py + e1z * pz
        inv = 1.0 / det
        sx = ray[0, p0 + k] - v0x
        sy = ray[1, p0 + k] - v0y
        sz = ray[2, p0 + k] - v0z
        u = (sx * px + sy * py + sz * pz) * inv
        qx = sy * e1z - sz * e1y
        qy = sz * e1x - sx * e1z
        qz = sx * e1y - sy * e1x
        v = (dx * qx + dy * qy + dz * qz) * inv
        t = (e2x * qx + e2y * qy + e2z * qz) * inv
        hit = ((det != 0.0) & ~((u < 0.0) | (u > 1.0)) & ~((v < 0.0) | (u + v > 1.0))
               & (t > 0.0) & (t < ray[6, p0 + k]))
        bits |= np.int64(hit) << k
    return bits


@njit(cache=True, error_model="numpy", inline="always")
def _packet_skips(f, f_polygon, skip, skip_polygon, p0):
    """Bit k set where ray p0 + k skips face f (its own face, or f is of its polygon)."""
    bits = np.int64(0)
    for k in range(PACKET):
        bits |= np.int64((skip[p0 + k] == f) | ((f_polygon >= 0) & (skip_polygon[p0 + k] == f_polygon))) << k
    return bits


@njit(cache=True, error_model="numpy", inline="always")
def _packet_vertex_skips(faces, f, skip_vertex, p0):
    """Bit k set where ray p0 + k skips face f because f uses its skipped vertex (−1: none)."""
    a = faces[f, 0]
    b = faces[f, 1]
    c = faces[f, 2]
    bits = np.int64(0)
    for k in range(PACKET):
        v = skip_vertex[p0 + k]
        bits |= np.int64((v >= 0) & ((a == v) | (b == v) | (c == v))) << k
    return bits


@njit(cache=True, error_model="numpy", inline="always")
def _packet_own(own, obj, p0):
    """Bit k set where ray p0 + k skips object ``obj``'s tree (−1: no object, no bit)."""
    bits = np.int64(0)
    if obj >= 0:
        for k in range(PACKET):
            bits |= np.int64(own[p0 + k] == obj) << k
    return bits


@njit(cache=True, error_model="numpy")
def occluded_towards(occluders, kind_directional, qx, qy, qz, origins, skip_face, skip_vertex, n,
                     out):
    """``out[r]`` = whether :func:`shadow_ray` from ``origins[:, r]`` (3, ≥ n) towards the light
    (qx, qy, qz), skipping face ``skip_face[r]`` and the faces using vertex ``skip_vertex[r]``
    (−1: none; ``skip_vertex`` empty: no ray skips a vertex), is blocked, for rays r < n, in
    an opaque scene (``occluders.face_filter`` empty: any hit blocks).

    The same answers, bit for bit, as :func:`shadow_ray` ray by ray: a ray is blocked when a
    triangle it does not skip, in a leaf whose boxes (root to leaf) it enters by
    :func:`_box_hit`, outside the tree of its own object (:func:`_own_object`), whose
    object's sphere it passes (:func:`_sphere_hit`), is met by :func:`ray_triangle` at
    0 < t < t_max; which of them is found first does not change the answer. How, for speed
    (docs/design.md, "Shadows"):

    * the rays' set-up (direction, t_max, 1/direction, :func:`ray_towards_light`'s and
      :func:`_inverse`'s operations as selects) and their own objects are computed first, in
      loops without branches (SIMD: the square root and the four divisions of 4 rays at once);
    * packets of :data:`PACKET` consecutive rays (neighbouring pixels: their rays run side
      by side) go down the tree together, with a bit mask of the rays still in: a node's box
      is tested for the whole packet in one vectorized loop (:func:`_packet_box`), a leaf's
      triangles likewise (:func:`_packet_triangle`), and a ray leaves the packet when
      blocked. The mask of a node holds exactly the rays whose per-ray traversal reaches it;
    * the occluder cache: a packet goes first through the tree of the object of the last
      occluder found, from the occluder's leaf outwards: it enters the object's root by the
      usual tests, then visits the leaf, then the sibling of each node on the way up to
      that root (every node of the tree once, the occluder's neighbours first: the next
      pixels' occluders are there), and then goes down from the top without that root.
      A ray that enters a node's box enters every ancestor's box by :func:`_box_hit` (a
      parent's box holds its children's, and every operation of the test is monotonic in
      the box's bounds: :func:`_cached_occluder`), so the triangles it tests on the way up
      are those the way down from the root would test. An object whose tree is one leaf is
      that leaf, tested as it is entered; without objects the leaf is the first node of the
      way down.

    One call a row of rays: every function boundary a ray passes with the bundle (an inlined
    one too) costs two atomic reference-count updates per array, so the bundle's arrays are
    taken apart once here and the per-packet helpers take arrays LLVM's reference-count
    pruning removes."""
    o = occluders
    if o.count.shape[0] == 0:
        for r in range(n):
            out[r] = False
        return
    # the bundle's arrays as uncounted views (the caller holds them for the call): the
    # per-packet helpers' counts of them were 7 % of this function's time
    lo, hi, child, count = uncounted(o.lo), uncounted(o.hi), uncounted(o.child), uncounted(o.count)
    tris, face, leaf = uncounted(o.tris), uncounted(o.face), uncounted(o.leaf)
    node_object, parent = uncounted(o.node_object), uncounted(o.parent)
    polygon = uncounted(o.polygon)
    has_polygon = polygon.shape[0] > 0
    face_support, face_plane = uncounted(o.face_support), uncounted(o.face_plane)
    face_object = uncounted(o.face_object)
    has_support = face_support.shape[0] > 0
    object_root, object_sphere = uncounted(o.object_root), uncounted(o.object_sphere)
    has_sphere = object_root.shape[0] > 0
    limit = 4.0 * o.support_margin
    P = PACKET
    n_packets = (n + P - 1) // P
    n_pad = n_packets * P
    # per ray (the last packet padded with rays of length 0, which nothing blocks)
    ray = np.empty((RAY_FIELDS, n_pad))
    for q in range(RAY_FIELDS):  # only the padding zeroed: a memset of the whole was 2 % of a frame
        for r in range(n, n_pad):
            ray[q, r] = 0.0
    for r in range(n):
        ox = origins[0, r]
        oy = origins[1, r]
        oz = origins[2, r]
        if kind_directional:
            dx, dy, dz, t_max = qx, qy, qz, np.inf
        else:   # ray_towards_light's operations, its early return as selects
            ux = qx - ox
            uy = qy - oy
            uz = qz - oz
            d = math.sqrt(ux * ux + uy * uy + uz * uz)
            inv = 1.0 / d
            ok = d > 1e-300
            dx = ux * inv if ok else 0.0
            dy = uy * inv if ok else 0.0
            dz = uz * inv if ok else 0.0
            t_max = d * (1.0 - 1e-9) if ok else 0.0
        ray[0, r] = ox
        ray[1, r] = oy
        ray[2, r] = oz
        ray[3, r] = dx
        ray[4, r] = dy
        ray[5, r] = dz
        ray[6, r] = t_max
        ray[7, r] = _inverse_lanes(dx)
        ray[8, r] = _inverse_lanes(dy)
        ray[9, r] = _inverse_lanes(dz)
    skip = np.full(n_pad, -1, dtype=np.int64)
    skip_polygon = np.full(n_pad, -1, dtype=np.int64)
    own = np.full(n_pad, -1, dtype=np.int64)
    for r in range(n):
        sf = skip_face[r]
        skip[r] = sf
        if has_polygon and sf >= 0:
            skip_polygon[r] = polygon[sf]
    faces = uncounted(o.faces)
    has_vertex = skip_vertex.shape[0] > 0
    skip_v = np.full(n_pad if has_vertex else 0, -1, dtype=np.int64)
    for r in range(n if has_vertex else 0):
        skip_v[r] = skip_vertex[r]
    if has_support:
        # _own_object's test, its branches as selects (face 0 stands in for no face)
        for r in range(n):
            sf = skip[r]
            g = sf if sf >= 0 else 0
            support = face_support[g] if sf >= 0 else 0
            t_max = ray[6, r]
            s0 = (face_plane[g, 0] * ray[0, r] + face_plane[g, 1] * ray[1, r]
                  + face_plane[g, 2] * ray[2, r] - face_plane[g, 3])
            sd = face_plane[g, 0] * ray[3, r] + face_plane[g, 1] * ray[4, r] + face_plane[g, 2] * ray[5, r]
            front = s0 if sd >= 0.0 else s0 + sd * t_max
            back = s0 if sd <= 0.0 else s0 + sd * t_max
            outside = ((support & 1) != 0 and front > limit) or ((support & 2) != 0 and back < -limit)
            own[r] = face_object[g] if outside else -1
    stack_node = np.empty(STACK, dtype=np.int64)
    stack_mask = np.empty(STACK, dtype=np.int64)
    # a root above the objects is entered by every ray that enters one of its children's boxes
    # (a parent's box holds its children's, :func:`_cached_occluder`), so its own test decides
    # nothing, and a root that is no object's has no own-object or sphere test either
    top_split = count[0] == 0 and node_object[0] < 0
    cached = np.int64(-1)   # the triangle slot of the last occluder found
    for pk in range(n_packets):
        p0 = pk * P
        m = min(P, n - p0)
        alive = np.int64(0)   # rays of the packet not yet blocked
        for k in range(m):
            if ray[6, p0 + k] > 0.0:
                alive |= np.int64(1) << k
        if alive != 0:
            # where the last occluder lies in an object's tree, the packet first goes through
            # that tree from the occluder's leaf outwards (the leaf, then the sibling of each
            # node on the way up to the object's root), entered like any node through the
            # object's root (``gate``), and then down from the top without that root
            # (without objects, the occluder's leaf alone before the way down)
            sp = 0
            gate = np.int64(-1)
            up = np.int64(-1)   # the last node of the way up (−1: not going up)
            m0 = np.int64(0)    # the rays that entered the gate
            start_leaf = np.int64(-1)
            if cached >= 0:
                start_leaf = leaf[cached]
                ob = node_object[start_leaf]
                gate = object_root[ob] if ob >= 0 else np.int64(-1)
                stack_node[0] = gate if ob >= 0 else start_leaf
                stack_mask[0] = alive
                sp = 1
            top_down = False
            while True:
                if sp == 0:
                    if alive == 0 or top_down:
                        break
                    if up >= 0 and up != gate and (alive & m0) != 0:
                        parent_of = parent[up]
                        stack_node[0] = 2 * child[parent_of] + 1 - up   # up's sibling
                        stack_mask[0] = m0
                        sp = 1
                        up = parent_of
                        continue
                    top_down = True   # the root's children where the root is above the objects
                    if top_split:
                        stack_node[0] = child[0] + 1
                        stack_mask[0] = alive
                        stack_node[1] = child[0]
                        stack_mask[1] = alive
                        sp = 2
                    else:
                        stack_node[0] = 0
                        stack_mask[0] = alive
                        sp = 1
                    continue
                sp -= 1
                node = stack_node[sp]
                if node == gate and top_down:  # its tree is done
                    continue
                mask = stack_mask[sp] & alive
                if mask == 0:
                    continue
                mask &= ~_packet_own(own, node_object[node], p0)
                if mask == 0:
                    continue
                mask &= _packet_box(lo, hi, node, ray, p0)
                if mask == 0:
                    continue
                ob = node_object[node]
                if ob >= 0 and has_sphere and object_root[ob] == node:
                    mask &= _packet_sphere(object_sphere, ob, ray, p0)
                    if mask == 0:
                        continue
                cnt = count[node]
                if node == gate and cnt == 0:  # the rays that enter the object's tree: the way up
                    m0 = mask
                    up = start_leaf
                    stack_node[0] = start_leaf
                    stack_mask[0] = mask
                    sp = 1
                    continue
                if cnt == 0:
                    left = child[node]
                    stack_node[sp] = left + 1
                    stack_mask[sp] = mask
                    stack_node[sp + 1] = left
                    stack_mask[sp + 1] = mask
                    sp += 2
                    continue
                first = child[node]
                for i in range(first, first + cnt):
                    f = face[i]
                    skips = _packet_skips(f, polygon[f] if has_polygon else -1, skip, skip_polygon, p0)
                    if has_vertex:
                        skips |= _packet_vertex_skips(faces, f, skip_v, p0)
                    got = _packet_triangle(tris, i, ray, p0) & mask & ~skips
                    if got != 0:
                        cached = i
                        mask &= ~got
                        alive &= ~got
                        if mask == 0:
                            break
                if alive == 0:
                    break
        for k in range(m):
            out[p0 + k] = ((alive >> k) & 1) == 0 and ray[6, p0 + k] > 0.0


@njit(cache=True, error_model="numpy", inline="always")
def hit_scratch(occluders, n_channels):
    """(hit_t, hit_m): the scratch :func:`trace` records transmitting hits in, and
    :func:`filter_transmittance` looks textured transmittances up with (room for the hits'
    barycentrics, faces and a texel of up to ``n_channels`` values when some kt is a
    texture)."""
    textured = occluders.kt_texture.shape[0] > 0
    return (np.empty(HIT_TEXEL + n_channels if textured else MAX_FILTER_HITS),
            np.empty(2 * MAX_FILTER_HITS if textured else MAX_FILTER_HITS, dtype=np.int64))


@njit(cache=True, error_model="numpy", inline="always")
def filter_transmittance(occluders, hit_m, hit_t, n_hits, out):
    """``out[c]`` = the product over the recorded hits of kt[material, c]; a textured kt is
    looked up at the hit (:func:`~engine.kernels.texturing.textured_transmittance`, in mip
    level 0: a shadow ray has no footprint). The product itself is :func:`_filter_product`."""
    o = occluders
    _filter_product(o.kt, o.kt_texture, o.kt_basis, o.kt_texels, o.kt_levels, o.kt_tex,
                    o.kt_tex_transform, o.kt_uvs, o.faces, hit_m, hit_t, hit_t[HIT_TEXEL:],
                    n_hits, out)


@njit(cache=True, error_model="numpy", inline="always")
def _filter_product(kt, kt_texture, kt_basis, kt_texels, kt_levels, kt_tex, kt_tex_transform,
                    kt_uvs, faces, hit_m, hit_t, texel, n_hits, out):
    """:func:`filter_transmittance` with :class:`Occluders`' fields as separate arguments
    (``texel``: ``hit_t[HIT_TEXEL:]``), as :func:`_traverse` is :func:`trace`'s."""
    kt_textured = kt_texture.shape[0] > 0
    for c in range(out.shape[0]):
        out[c] = 1.0
    for j in range(n_hits):
        m = hit_m[j]
        if kt_textured and kt_texture[m] >= 0:
            textured_transmittance(kt_texture, kt_basis, kt_texels, kt_levels, kt_tex,
                                   kt_tex_transform, kt_uvs, faces, m, hit_m[HIT_U + j],
                                   hit_t[HIT_U + j], hit_t[HIT_V + j], 0.0, 0.0, 0.0, 0.0,
                                   texel, out, np.bool_(True))
            continue
        for c in range(out.shape[0]):
            out[c] *= kt[m, c]


@njit(cache=True, error_model="numpy")
def filtered_towards(occluders, kind_directional, qx, qy, qz, origins, skip_face, skip_vertex, n,
                     hits, T, stack, hit_t, hit_m, row):
    """``hits[r]`` = :func:`shadow_ray` from ``origins[:, r]`` (3, ≥ n) towards the light
    (qx, qy, qz), skipping face ``skip_face[r]`` and the faces using vertex
    ``skip_vertex[r]`` (−1: none; ``skip_vertex`` empty: no ray skips a vertex): −1 blocked,
    else the number of transmitting faces it crosses; where that is above 0, ``T[r]`` (C,) =
    :func:`filter_transmittance` of them. For rays r < n, in a scene with transmitting
    surfaces; the same answers, bit for bit, as those calls ray by ray. ``stack``,
    ``hit_t``, ``hit_m`` (:func:`hit_scratch`) and ``row`` (C,) are the caller's scratch.

    One call a row of rays, as :func:`occluded_towards` is for opaque scenes: the bundle's
    arrays are taken apart once here, and the rays go through :func:`_traverse` and
    :func:`_filter_product`, which take them one by one (a call with the bundle, per ray,
    updated every array's reference count atomically: 80 % of a filters.toml frame on two
    Python threads). One ray at a time, not in packets: each records its own filters."""
    o = occluders
    # every array as an uncounted view: they outlive the call (the caller holds them), and
    # numba's counts of the inlined helpers' arguments, per ray, were 70 % of a filters.toml
    # frame on two threads
    lo, hi, child, count = uncounted(o.lo), uncounted(o.hi), uncounted(o.child), uncounted(o.count)
    tris, face, leaf = uncounted(o.tris), uncounted(o.face), uncounted(o.leaf)
    node_object, face_object = uncounted(o.node_object), uncounted(o.face_object)
    face_plane, face_support = uncounted(o.face_plane), uncounted(o.face_support)
    object_root, object_sphere = uncounted(o.object_root), uncounted(o.object_sphere)
    faces, face_filter, polygon = uncounted(o.faces), uncounted(o.face_filter), uncounted(o.polygon)
    kt, kt_texture, kt_basis = uncounted(o.kt), uncounted(o.kt_texture), uncounted(o.kt_basis)
    kt_texels, kt_levels, kt_tex = uncounted(o.kt_texels), uncounted(o.kt_levels), uncounted(o.kt_tex)
    kt_tex_transform, kt_uvs = uncounted(o.kt_tex_transform), uncounted(o.kt_uvs)
    support_margin = o.support_margin
    kt_textured = kt_texture.shape[0] > 0
    n_channels = T.shape[1]
    origins, skip_face, skip_vertex = uncounted(origins), uncounted(skip_face), uncounted(skip_vertex)
    hits, T, stack, row = uncounted(hits), uncounted(T), uncounted(stack), uncounted(row)
    hit_t, hit_m = uncounted(hit_t), uncounted(hit_m)
    texel = hit_t[HIT_TEXEL:]
    has_vertex = skip_vertex.shape[0] > 0
    for r in range(n):
        ox = origins[0, r]
        oy = origins[1, r]
        oz = origins[2, r]
        dx, dy, dz, t_max = ray_towards_light(kind_directional, qx, qy, qz, ox, oy, oz)
        if not t_max > 0.0:
            hits[r] = 0
            continue
        h = _traverse(lo, hi, child, count, tris, face, leaf, node_object, face_object,
                      face_plane, face_support, support_margin, object_root, object_sphere,
                      faces, face_filter, polygon, kt_textured, ox, oy, oz, dx, dy, dz, t_max, skip_face[r],
                      skip_vertex[r] if has_vertex else np.int64(-1), stack, hit_t, hit_m)
        hits[r] = h
        if h > 0:
            _filter_product(kt, kt_texture, kt_basis, kt_texels, kt_levels, kt_tex,
                            kt_tex_transform, kt_uvs, faces, hit_m, hit_t, texel, h, row)
            for c in range(n_channels):
                T[r, c] = row[c]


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


@njit(cache=True, error_model="numpy", inline="always")
def lights_above_facet(shadow_lights, fx, fy, fz, x0, y0, z0, x1, y1, z1, x2, y2, z2):
    """Whether every light of ``shadow_lights`` (S, 4): (1 directional or 0, then the unit
    vector towards it or its position) lies clearly above the plane of the triangle
    (x0, y0, z0), (x1, y1, z1), (x2, y2, z2), on the side of its normal f (turned to the side
    shaded): then :func:`ray_origin` picks P + ε·f at every point P of the triangle, never
    Hanika's point, which need not be computed.

    (Q − P)·f is affine in P, so it is above 0 over the triangle when it is at the vertices;
    each vertex must clear it by 10⁻⁷ of |Q − v|₁ + |v|₁ (a directional light: f·L > 10⁻⁷),
    far more than the rounding of P's interpolation and of the normalised L·f of
    :func:`ray_origin`'s test, so that test cannot come out otherwise at any pixel. A
    degenerate f (0) or NaN fails it: Hanika's point is computed then."""
    for s in range(shadow_lights.shape[0]):
        qx = shadow_lights[s, 1]
        qy = shadow_lights[s, 2]
        qz = shadow_lights[s, 3]
        if shadow_lights[s, 0] != 0.0:
            if not fx * qx + fy * qy + fz * qz > 1e-7:
                return False
            continue
        if not (_clearly_above(qx, qy, qz, x0, y0, z0, fx, fy, fz)
                and _clearly_above(qx, qy, qz, x1, y1, z1, fx, fy, fz)
                and _clearly_above(qx, qy, qz, x2, y2, z2, fx, fy, fz)):
            return False
    return True


@njit(cache=True, error_model="numpy", inline="always")
def _clearly_above(qx, qy, qz, vx, vy, vz, fx, fy, fz):
    """(Q − v)·f > 10⁻⁷ (|Q − v|₁ + |v|₁): :func:`lights_above_facet`'s test at vertex v."""
    ux = qx - vx
    uy = qy - vy
    uz = qz - vz
    tol = 1e-7 * (abs(ux) + abs(uy) + abs(uz) + abs(vx) + abs(vy) + abs(vz))
    return ux * fx + uy * fy + uz * fz > tol


@njit(cache=True, error_model="numpy", parallel=True)
def occluded_rays(occluders, origins, directions, t_max, skip_face, skip_vertex):
    """(R,) int64: :func:`trace` for R rays (unit ``directions``), −1 where blocked. For tests
    and measurements."""
    n = origins.shape[0]
    out = np.empty(n, dtype=np.int64)
    for r in prange(n):
        stack = np.empty(STACK, dtype=np.int64)
        hit_t = np.empty(HIT_TEXEL)
        hit_m = np.empty(2 * MAX_FILTER_HITS, dtype=np.int64)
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


def view_layers(transmitters, rays, face_id, bary, positions, faces, layer_face, layer_bary):
    """The transmitting layers in front of each pixel's opaque surface, nearest first.

    Casts every pixel's view ray against ``transmitters`` (an :class:`Occluders` whose BVH
    holds only the transmitting faces, ``face_filter`` their materials) up to the opaque
    surface of the G-buffer (``face_id``, ``bary``; no end over the background), beyond the
    near plane. Writes ``layer_face`` (M, H, W) int32 (−1: no layer) and ``layer_bary``
    (M, H, W, 2), the hits' barycentrics b1, b2 in their faces (Möller–Trumbore's u, v).
    Returns the number of pixels with more than M layers: their farther layers are dropped.
    The rows are cast in parts on threads (:func:`_view_layer_rows`)."""
    return run_parts(_view_layer_rows, transmitters, rays, face_id, bary, positions, faces,
                     layer_face, layer_bary)


@njit(cache=True, error_model="numpy", nogil=True)
def _view_layer_rows(part, parts, transmitters, rays, face_id, bary, positions, faces,
                     layer_face, layer_bary):
    """Rows part, part + parts, … of :func:`view_layers` (:func:`_cast_layer_rows`), with
    the scratch of its layer insertion (M + 1 hits' distance, face, u, v and material),
    made here and passed down as arguments: :func:`_cast_layer_rows` uses it through
    uncounted views, which must not outlive their arrays, and numba frees a local array
    after its last use (:func:`~engine.kernels.threads.uncounted`)."""
    cap = layer_face.shape[0] + 1
    return _cast_layer_rows(part, parts, transmitters, rays, face_id, bary, positions, faces,
                            layer_face, layer_bary, np.empty(cap), np.empty(cap, dtype=np.int64),
                            np.empty(cap), np.empty(cap), np.empty(cap, dtype=np.int64))


@njit(cache=True, error_model="numpy", nogil=True)
def _cast_layer_rows(part, parts, transmitters, rays, face_id, bary, positions, faces,
                     layer_face, layer_bary, ht_, hf_, hu_, hv_, hm_):
    """Rows part, part + parts, … of :func:`view_layers` (interleaved: the transmitting
    faces may cover a band of the image); returns their pixels with more than M layers.
    A plain kernel on a thread rather than a ``prange`` loop (5–8 s more CPU to compile as
    a gufunc); the arrays its inline helpers take in the per-pixel loop are uncounted
    views (:func:`~engine.kernels.threads.uncounted`: why)."""
    n_layers = layer_face.shape[0]
    height, width = face_id.shape
    eye, right, up, fwd = rays.eye, rays.right, rays.up, rays.forward
    o = transmitters
    lo, hi, tris = uncounted(o.lo), uncounted(o.hi), uncounted(o.tris)  # the helpers' arrays
    child, count, face, face_filter = o.child, o.count, o.face, o.face_filter
    cap = n_layers + 1
    stack = np.empty(STACK, dtype=np.int64)
    ht, hf, hu = uncounted(ht_), uncounted(hf_), uncounted(hu_)
    hv, hm = uncounted(hv_), uncounted(hm_)
    over = 0
    for i in range(part, height, parts):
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
            over += total > n_layers
    return over
