"""T-junctions: vertices that lie on an edge of a neighbouring triangle which does not use them.

Such a vertex breaks interpolated shading: the triangle whose edge passes through it
interpolates along the whole edge, its neighbours through the vertex's own value, so the
shading jumps across the edge; and because the two sides do not share the edge, the
rasterizer's watertight rule (a pixel centre on a shared edge is drawn exactly once) does not
apply, so a vertex even slightly off the edge leaves a crack of uncovered pixels
(docs/shading.md, "Interpolation problems").

The remedy is the one BSP compilers (Quake's qbsp ``FixTJunctions``) and mesh cleaners apply:
split the edge at the vertex, so that both sides share it. :func:`split_t_junctions` does it on
request (``[[object]] fix_t_junctions = true``), not on every load: it changes the mesh's
triangles (and so its normals), and a scene renders the mesh it names.
"""

from __future__ import annotations

import numpy as np

TOLERANCE = 1e-6
"""A vertex counts as on an edge when it is within this fraction of the edge's length of the
segment, and at least as far from both ends: a modelling tolerance, far above rounding."""


def find_t_junctions(vertices: np.ndarray, faces: np.ndarray,
                     tolerance: float = TOLERANCE) -> list[tuple[int, int, int, float]]:
    """Every (face, edge k, vertex, t) where ``vertex`` lies on edge k of ``face`` (from
    corner k to corner k + 1) at parameter t in (0, 1) without being one of its corners;
    ``vertices`` (V, 3) float64, ``faces`` (F, 3) int64. Only vertices that some face uses
    count. Candidates come from a k-d tree (scipy) around each edge's midpoint."""
    from scipy.spatial import cKDTree

    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    used = np.unique(faces)
    if used.size == 0:
        return []
    tree = cKDTree(vertices[used])
    a = faces.ravel()
    b = faces[:, [1, 2, 0]].ravel()
    pa, pb = vertices[a], vertices[b]
    d = pb - pa
    length = np.linalg.norm(d, axis=1)
    radius = 0.5 * length * (1.0 + 2.0 * tolerance)
    found = []
    for e, near in enumerate(tree.query_ball_point(0.5 * (pa + pb), radius)):
        if length[e] == 0.0 or len(near) <= 2:
            continue
        for q in used[near]:
            if q == a[e] or q == b[e]:
                continue
            w = vertices[q] - pa[e]
            t = float(w @ d[e]) / (length[e] ** 2)
            off = np.linalg.norm(w - t * d[e])
            margin = tolerance  # not at an end, and within tolerance of the segment
            if margin < t < 1.0 - margin and off <= tolerance * length[e]:
                found.append((e // 3, e % 3, int(q), t))
    return found


def split_t_junctions(vertices: np.ndarray, faces: np.ndarray,
                      tolerance: float = TOLERANCE) -> tuple[np.ndarray, np.ndarray]:
    """Split every face at the T-junction vertices on its edges (:func:`find_t_junctions`).

    A face with points q_1..q_k on one edge a→b becomes the fan (a, q_1, c), (q_1, q_2, c), …,
    (q_k, b, c) from the opposite corner c, which keeps the winding and never makes a
    zero-area triangle (c is off the line ab); the end triangles keep the face's other edges
    and their points, and are split the same way until no edge has points left.

    Returns ``(faces (F', 3) int64, parent (F',) int64)``: the new faces (the vertices do not
    change: a T-junction's vertex exists already) and the face each was cut from.
    """
    faces = np.asarray(faces, dtype=np.int64)
    junctions = find_t_junctions(vertices, faces, tolerance)
    if not junctions:
        return faces.copy(), np.arange(len(faces), dtype=np.int64)
    chains: dict[int, list[list[tuple[float, int]]]] = {}
    for f, k, q, t in junctions:
        chains.setdefault(f, [[], [], []])[k].append((t, q))
    out, parent = [], []
    for f in range(len(faces)):
        if f not in chains:
            out.append(faces[f])
            parent.append(f)
            continue
        corners = [int(v) for v in faces[f]]
        points = [[q for _, q in sorted(c)] for c in chains[f]]
        for tri in _split(corners, points):
            out.append(tri)
            parent.append(f)
    return np.array(out, dtype=np.int64).reshape(-1, 3), np.array(parent, dtype=np.int64)


def _split(corners: list[int], points: list[list[int]]) -> list[tuple[int, int, int]]:
    """Triangles of the triangle ``corners`` (a, b, c) whose edges a→b, b→c, c→a have the
    points ``points[0..2]`` on them, in order along each edge."""
    for k in range(3):
        if points[k]:
            break
    else:
        return [tuple(corners)]
    a, b, c = corners[k], corners[(k + 1) % 3], corners[(k + 2) % 3]
    on_ab, on_bc, on_ca = points[k], points[(k + 1) % 3], points[(k + 2) % 3]
    chain = [a] + on_ab + [b]
    triangles: list[tuple[int, int, int]] = []
    # first piece (a, q_1, c) keeps edge c→a; last piece (q_k, b, c) keeps edge b→c
    triangles += _split([a, chain[1], c], [[], [], on_ca])
    for i in range(1, len(chain) - 2):
        triangles.append((chain[i], chain[i + 1], c))
    triangles += _split([chain[-2], b, c], [[], on_bc, []])
    return triangles


def fix_t_junctions(tm, tolerance: float = TOLERANCE):
    """A copy of the ``trimesh.Trimesh`` ``tm`` with its T-junctions split
    (:func:`split_t_junctions`), keeping its vertex attributes (file and surface normals) and
    carrying face attributes from each face to its pieces; ``tm`` itself if it has none."""
    import trimesh

    faces, parent = split_t_junctions(np.asarray(tm.vertices), np.asarray(tm.faces), tolerance)
    if len(faces) == len(tm.faces):
        return tm
    out = trimesh.Trimesh(np.array(tm.vertices), faces, process=False)
    for key, value in tm.vertex_attributes.items():
        out.vertex_attributes[key] = np.array(value)
    for key, value in tm.face_attributes.items():
        value = np.asarray(value)
        if value.shape[:1] == (len(tm.faces),):
            out.face_attributes[key] = value[parent]
    return out
