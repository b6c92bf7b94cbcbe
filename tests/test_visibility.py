"""``engine.kernels.visibility``: the BVH's any-hit traversal against brute force over every
triangle on random rays, the BVH's structure, filter hits, and the shadow-ray origin."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from engine.kernels import visibility
from engine.kernels.visibility import (MAX_DEPTH, MAX_FILTER_HITS, PACKET, RAY_FIELDS, STACK,
                                       _box_hit, _inverse, _inverse_lanes, _packet_box,
                                       _packet_sphere, _packet_triangle, _sphere_hit, build_bvh, filtered_towards,
                                       lights_above_facet, make_occluders, node_links,
                                       occluded_rays, occluded_towards, ray_triangle,
                                       shadow_origin)


def _faces_met(positions, faces, origin, d, t_max):
    """(F,) bool: the faces a ray meets at 0 < t < t_max (Möller–Trumbore written out in
    numpy, both sides, edges included)."""
    tri = positions[faces]
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    p = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, p)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        s = origin - v0
        u = np.einsum("ij,ij->i", s, p) * inv
        q = np.cross(s, e1)
        v = (q @ d) * inv
        t = np.einsum("ij,ij->i", e2, q) * inv
    return (det != 0) & (u >= 0) & (u <= 1) & (v >= 0) & (u + v <= 1) & (t > 0) & (t < t_max)


def brute_force(positions, faces, origins, directions, t_max, skip, polygon=None,
                skip_vertex=None):
    """(R,) bool: a ray meets a triangle (:func:`_faces_met`) at 0 < t < t_max, other than
    its skipped face (and, with ``polygon`` (F,), the other faces of the skipped face's
    polygon; with ``skip_vertex`` (R,), the faces using the ray's vertex)."""
    out = np.zeros(origins.shape[0], dtype=bool)
    for r in range(origins.shape[0]):
        hit = _faces_met(positions, faces, origins[r], directions[r], t_max[r])
        if skip[r] >= 0:
            hit[skip[r]] = False
            if polygon is not None:
                hit[polygon == polygon[skip[r]]] = False
        if skip_vertex is not None and skip_vertex[r] >= 0:
            hit[(faces == skip_vertex[r]).any(axis=1)] = False
        out[r] = hit.any()
    return out


def scene_soup(rng):
    """An icosphere, a ground quad and a cloud of random triangles: large and small, some
    overlapping."""
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    ground = np.array([[-5.0, -1.0, -5.0], [5.0, -1.0, -5.0], [5.0, -1.0, 5.0], [-5.0, -1.0, 5.0]])
    cloud = rng.uniform(-3.0, 3.0, (150, 3))
    positions = np.concatenate([sphere.vertices, ground, cloud + rng.normal(scale=0.3, size=cloud.shape),
                                cloud, cloud + rng.normal(scale=0.3, size=cloud.shape)])
    nv = sphere.vertices.shape[0]
    faces = [sphere.faces, nv + np.array([[0, 2, 1], [0, 3, 2]])]
    base = nv + 4
    k = np.arange(150)
    faces.append(np.stack([base + k, base + 150 + k, base + 300 + k], axis=1))
    return positions, np.concatenate(faces).astype(np.int64)


def random_rays(rng, positions, faces, n):
    """Rays from random points in space and from points on the triangles, in random
    directions, with finite and infinite ends."""
    origins = rng.uniform(-3.5, 3.5, (n, 3))
    skip = np.full(n, -1, dtype=np.int64)
    on = rng.random(n) < 0.5   # half start on a triangle (skipping it)
    f = rng.integers(0, faces.shape[0], n)
    b = rng.dirichlet(np.ones(3), n)
    origins[on] = np.einsum("ij,ijk->ik", b[on], positions[faces[f[on]]])
    skip[on] = f[on]
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    t_max = rng.uniform(0.05, 8.0, n)
    t_max[rng.random(n) < 0.3] = np.inf
    return origins, d, t_max, skip


def test_any_hit_equals_brute_force_on_random_rays():
    rng = np.random.default_rng(42)
    positions, faces = scene_soup(rng)
    occ = make_occluders(build_bvh(positions, faces), faces)
    origins, d, t_max, skip = random_rays(rng, positions, faces, 4000)
    got = occluded_rays(occ, origins, d, t_max, skip, np.full(skip.size, -1)) < 0
    expected = brute_force(positions, faces, origins, d, t_max, skip)
    assert 0.2 < expected.mean() < 0.8   # both outcomes are well represented
    np.testing.assert_array_equal(got, expected)


def test_bvh_structure():
    """Every triangle is in exactly one leaf; each node's box holds its triangles; the depth
    stays within MAX_DEPTH; degenerate inputs (identical triangles, zero-area ones) build."""
    rng = np.random.default_rng(1)
    positions, faces = scene_soup(rng)
    # 200 copies of one triangle (one centroid: no split plane) and a zero-area face
    extra = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [2.0, 2.0, 2.0]])
    nv = positions.shape[0]
    positions = np.concatenate([positions, extra])
    faces = np.concatenate([faces, np.tile([[nv, nv + 1, nv + 2]], (200, 1)), [[nv + 3] * 3]])
    bvh = build_bvh(positions, faces)
    assert sorted(bvh.face.tolist()) == list(range(faces.shape[0] - 1))  # zero-area left out
    tri = bvh.tris[:, :3, None] + np.stack([np.zeros((bvh.tris.shape[0], 3)), bvh.tris[:, 3:6],
                                            bvh.tris[:, 6:9]], axis=2)
    depth = {0: 0}
    seen = np.zeros(bvh.tris.shape[0], dtype=int)
    for node in range(bvh.count.shape[0]):
        if bvh.count[node] == 0:
            left = bvh.child[node]
            for c in (left, left + 1):
                depth[c] = depth[node] + 1
                assert np.all(bvh.lo[c] >= bvh.lo[node]) and np.all(bvh.hi[c] <= bvh.hi[node])
        else:
            first, n = bvh.child[node], bvh.count[node]
            seen[first:first + n] += 1
            corners = tri[first:first + n]
            assert np.all(corners.min(axis=(0, 2)) >= bvh.lo[node] - 1e-12)  # v0 + e1 rounds
            assert np.all(corners.max(axis=(0, 2)) <= bvh.hi[node] + 1e-12)
    assert np.all(seen == 1)
    assert max(depth.values()) <= MAX_DEPTH
    # the copies are still found
    occ = make_occluders(bvh, faces)
    o = np.array([[0.2, 0.2, 1.0]])
    assert occluded_rays(occ, o, np.array([[0.0, 0.0, -1.0]]), np.array([np.inf]), np.array([-1]),
                         np.array([-1]))[0] < 0


def test_empty_bvh_blocks_nothing():
    positions = np.zeros((3, 3))
    faces = np.array([[0, 1, 2]])   # zero area: left out, no nodes
    occ = make_occluders(build_bvh(positions, faces), faces)
    assert occ.count.shape[0] == 0
    assert occluded_rays(occ, np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]), np.array([np.inf]),
                         np.array([-1]), np.array([-1]))[0] == 0


def test_filter_hits_count_a_surface_once_at_a_shared_edge():
    """A transmitting quad (two triangles): a ray through its diagonal meets both triangles
    at the same t and counts one crossing; an opaque face behind it blocks."""
    positions = np.array([[-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0], [-1.0, 1.0, 0.0],
                          [-1.0, -1.0, -1.0], [1.0, -1.0, -1.0], [0.0, 1.0, -1.0]])
    faces = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6]])
    kt = np.array([[0.5, 0.5, 0.5]])
    occ = make_occluders(build_bvh(positions, faces), faces, np.array([0, 0, -1]), kt)
    o = np.array([[0.3, 0.3, 1.0], [0.0, 0.3, 1.0]])
    d = np.array([[0.0, 0.0, -1.0], [0.0, 0.0, -1.0]])
    none = np.array([-1, -1])
    n = occluded_rays(occ, o, d, np.array([1.5, 1.5]), none, none)
    np.testing.assert_array_equal(n, [1, 1])   # the diagonal x = y, and inside one triangle
    n = occluded_rays(occ, o, d, np.array([np.inf, np.inf]), none, none)
    np.testing.assert_array_equal(n, [-1, -1])  # the opaque face at z = −1


def test_shadow_origin_hanika_offset():
    """On a flat face whose vertex normals are the face normal the origin is P + ε n; on a
    curved patch (vertex normals tilted outwards) it moves off the face to the side of the
    normals, onto the interpolated tangent planes; turned sides (s = −1) move the other way."""
    p = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)]
    n = [(0.0, 0.0, 1.0)] * 3
    b = (0.2, 0.3, 0.5)
    P = sum(bi * np.array(pi) for bi, pi in zip(b, p))
    o = shadow_origin(*P, *b, *p, *n, 0.0, 0.0, 1.0, 1.0, 1e-6)
    np.testing.assert_allclose(o, P + [0, 0, 1e-6], atol=1e-15)
    tilt = [tuple(v / np.linalg.norm(v)) for v in (np.array([-0.3, -0.3, 1.0]), np.array([0.4, -0.2, 1.0]),
                                                   np.array([-0.2, 0.4, 1.0]))]
    o = np.array(shadow_origin(*P, *b, *p, *tilt, 0.0, 0.0, 1.0, 1.0, 0.0))
    assert o[2] > 1e-3                  # lifted above the face
    # Hanika's P' = Σ b_i · (P projected onto vertex i's tangent plane where P is below it)
    expected = sum(bi * (P - min(0.0, (P - np.array(pi)) @ np.array(ni)) * np.array(ni))
                   for bi, pi, ni in zip(b, p, tilt))
    np.testing.assert_allclose(o, expected, atol=1e-15)
    o_back = np.array(shadow_origin(*P, *b, *p, *tilt, 0.0, 0.0, 1.0, -1.0, 0.0))
    np.testing.assert_allclose(o_back, P, atol=1e-15)   # seen from behind, P is above the planes


def _picks_offset_everywhere(tri, f, light, directional, b):
    """Whether ray_origin's test (f·L > 0, L normalised from P, as lighting.light_vector does)
    holds at every point P = b · tri (rows of b: barycentrics), computed in numpy as the
    kernels do it."""
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    P = np.stack([b0 * tri[0, a] + b1 * tri[1, a] + b2 * tri[2, a] for a in range(3)], axis=1)
    if directional:
        L = np.broadcast_to(light, P.shape)
    else:
        u = light - P
        L = u * (1.0 / np.sqrt((u * u).sum(axis=1)))[:, None]
    return bool(np.all(f[0] * L[:, 0] + f[1] * L[:, 1] + f[2] * L[:, 2] > 0.0))


def test_lights_above_facet_only_where_no_point_of_the_face_needs_hanikas_origin():
    """Where lights_above_facet says every light is above the face's plane, ray_origin's
    test picks P + ε·f at every point of the face (numpy, 2000 barycentrics per face, the
    vertices included), so Hanika's point it skips is never read: random faces and lights,
    point and directional, near the plane and far from it, 10⁴ from the origin; where the
    light is in the plane, below it, or the normal is 0 or NaN, it says no."""
    rng = np.random.default_rng(7)
    b = rng.dirichlet((1.0, 1.0, 1.0), size=2000)
    b = np.concatenate([b, np.eye(3)])
    said_yes = 0
    for trial in range(400):
        scale = 1e4 if trial % 4 == 3 else 1.0
        tri = (rng.normal(size=(3, 3)) + rng.normal(size=3) * 3) * scale
        n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
        f = n / np.linalg.norm(n) * (1 if trial % 2 else -1)
        centre = tri.mean(axis=0)
        height = 10.0 ** rng.uniform(-12, 1) * scale * rng.choice([-1.0, 1.0])
        light = centre + f * height + rng.normal(size=3) * scale
        directional = trial % 5 == 0
        if directional:
            light = (light - centre) / np.linalg.norm(light - centre)
        rows = np.array([[1.0 if directional else 0.0, *light]])
        yes = lights_above_facet(rows, *f, *tri[0], *tri[1], *tri[2])
        said_yes += yes
        if yes:
            assert _picks_offset_everywhere(tri, f, light, directional, b), (trial, tri, light)
    assert 100 < said_yes < 390   # both answers are exercised
    tri = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    up = np.array([0.0, 0, 1])
    one = lambda q, kind=0.0, f=up: lights_above_facet(np.array([[kind, *q]]), *f, *tri.ravel())
    assert one((0.2, 0.2, 5.0)) and one((0.0, 0.0, 1.0), 1.0)
    assert not one((5.0, 5.0, 0.0))                      # in the face's plane
    assert not one((0.2, 0.2, -5.0)) and not one((0.0, 0.6, -0.8), 1.0)
    assert not one((3.0, 0.0, 1e-9))                      # above, but within the margin
    assert not one((0.2, 0.2, 5.0), f=np.zeros(3)) and not one((0.2, 0.2, 5.0), f=np.full(3, np.nan))
    both = np.array([[0.0, 0.2, 0.2, 5.0], [0.0, 0.2, 0.2, -5.0]])
    assert not lights_above_facet(both, *up, *tri.ravel())      # every light must be above
    assert lights_above_facet(np.zeros((0, 4)), *up, *tri.ravel())


def test_a_vertex_skips_every_face_using_it():
    """From a Gouraud vertex the rays skip the faces of its fan: a ray from just above a
    pyramid's apex, down through its side, meets a fan face unless the vertex's faces are all
    skipped (skipping one face does not do); upwards it meets the triangle above."""
    positions = np.array([[0.0, 0.0, 1.0], [-1.0, -1.0, 0.0], [1.0, -1.0, 0.0], [1.0, 1.0, 0.0],
                          [-1.0, 1.0, 0.0], [0.0, 0.0, 3.0], [2.0, 0.0, 3.0], [0.0, 2.0, 3.0]])
    faces = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 4, 1], [5, 6, 7]])
    occ = make_occluders(build_bvh(positions, faces), faces)
    o = np.array([[0.0, 0.0, 1.0 + 1e-7], [0.0, 0.0, 1.0 + 1e-7]])
    d = np.array([[0.5, 0.0, -1.0], [0.3, 0.3, 1.0]])
    d /= np.linalg.norm(d, axis=1)[:, None]
    t = np.array([np.inf, np.inf])
    np.testing.assert_array_equal(occluded_rays(occ, o, d, t, np.array([-1, -1]), np.array([0, 0])),
                                  [0, -1])
    assert occluded_rays(occ, o[:1], d[:1], t[:1], np.array([0]), np.array([-1]))[0] == -1


def _three_objects():
    """A sphere (convex), a plane (planar) and a torus (neither), concatenated, with each
    face's object and unit normal."""
    meshes = [trimesh.creation.icosphere(subdivisions=2, radius=0.7),
              trimesh.Trimesh([[-3, -1, -3], [3, -1, -3], [-3, -1, 3], [3, -1, 3]],
                              [[0, 2, 1], [1, 2, 3]], process=False),
              trimesh.creation.torus(major_radius=0.8, minor_radius=0.25)]
    meshes[2].apply_translation([1.8, 0.0, 0.0])
    return _concatenated(meshes)


def _concatenated(meshes):
    """(positions, faces, face objects, unit face normals) of ``meshes`` concatenated."""
    positions, faces, objects, base = [], [], [], 0
    for k, m in enumerate(meshes):
        positions.append(np.asarray(m.vertices, dtype=float))
        faces.append(np.asarray(m.faces) + base)
        objects.append(np.full(len(m.faces), k))
        base += len(m.vertices)
    positions, faces, objects = np.concatenate(positions), np.concatenate(faces), np.concatenate(objects)
    tri = positions[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1)[:, None]
    return positions, faces, objects, n


def _brute_force_supports(positions, faces, objects, normals, margin):
    """Each face's support bits from every vertex of its object, in numpy."""
    want = np.zeros(faces.shape[0], dtype=np.int8)
    for k in np.unique(objects):
        fk = np.flatnonzero(objects == k)
        verts = positions[np.unique(faces[fk])]
        for chunk in np.array_split(fk, max(1, fk.size // 512)):
            values = verts @ normals[chunk].T - np.einsum("ij,ij->i", normals[chunk], positions[faces[chunk, 0]])
            want[chunk] = (values.max(axis=0) <= margin) * 1 + (values.min(axis=0) >= -margin) * 2
    return want


def _count_hulls(monkeypatch):
    """Force the hull walks on every large object; returns the list its hulls are added to."""
    monkeypatch.setattr(visibility, "QHULL_SECONDS", 0.0)
    made, original = [], visibility._object_hull
    monkeypatch.setattr(visibility, "_object_hull", lambda *a: made.append(original(*a)) or made[-1])
    return made


@pytest.mark.parametrize("hull_faces", [0, 10 ** 9], ids=["hull walks", "tree branch-and-bound"])
def test_face_support_bits_against_brute_force(monkeypatch, hull_faces):
    # both ways to the bits: every object's hull (the plane has none: qhull finds no volume,
    # and its tree answers), and every object's tree
    monkeypatch.setattr(visibility, "HULL_FACES", hull_faces)
    made = _count_hulls(monkeypatch)
    positions, faces, objects, normals = _three_objects()
    bvh = build_bvh(positions, faces, face_object=objects, face_normals=normals)
    want = _brute_force_supports(positions, faces, objects, normals, bvh.support_margin)
    np.testing.assert_array_equal(bvh.face_support, want)
    # the plane has no hull (the hulls are made on threads, in any order)
    assert sorted(h is None for h in made) == ([False, False, True] if hull_faces == 0 else [])
    assert set(bvh.face_support[objects == 0]) == {1}  # the sphere: convex
    assert set(bvh.face_support[objects == 1]) == {3}  # the plane: both sides
    assert 0 in set(bvh.face_support[objects == 2])  # the torus: not convex


def test_large_objects_support_bits_from_their_hulls_against_brute_force(monkeypatch):
    # objects above HULL_FACES, made to take the hull walks: a convex sphere, a lumpy one (some faces
    # on the hull, most not), a torus (its outer faces on the hull) and a capsule (flat
    # neighbours along its sides), far from the origin, where roundoff is largest
    rng = np.random.default_rng(5)
    lumpy = trimesh.creation.icosphere(subdivisions=5)
    lumpy.vertices *= (1.0 + 0.02 * rng.random(len(lumpy.vertices)))[:, None]
    meshes = [trimesh.creation.icosphere(subdivisions=5), lumpy,
              trimesh.creation.torus(major_radius=1.0, minor_radius=0.3, major_sections=128,
                                     minor_sections=72),
              trimesh.creation.capsule(height=2.0, radius=0.5, count=[96, 96])]
    for k, m in enumerate(meshes):
        m.apply_translation([300.0 + 3.0 * k, -200.0, 100.0])
    assert all(len(m.faces) >= visibility.HULL_FACES for m in meshes)
    made = _count_hulls(monkeypatch)
    positions, faces, objects, normals = _concatenated(meshes)
    bvh = build_bvh(positions, faces, face_object=objects, face_normals=normals)
    assert len(made) == 4 and all(h is not None for h in made)
    want = _brute_force_supports(positions, faces, objects, normals, bvh.support_margin)
    np.testing.assert_array_equal(bvh.face_support, want)
    assert set(bvh.face_support[objects == 0]) == {1}
    assert {0, 1} <= set(bvh.face_support[objects == 1])
    # the sampled faces (every k-th) went in as a contiguous array, like the others: one
    # specialisation of the branch-and-bound kernel, not a second for numba's layout "A"
    assert [t.layout for t in visibility._face_supports.signatures[0] if hasattr(t, "layout")]
    assert {t.layout for sig in visibility._face_supports.signatures for t in sig
            if hasattr(t, "layout")} == {"C"}


def test_two_level_bvh_and_its_shortcuts_answer_as_one_tree():
    """Rays from every face's centroid, off either side, to random points: the two-level BVH
    with its own-object skip gives the same answers as a single tree and as brute force
    (the occluder cache is exercised by the renders of test_shadows.py)."""
    positions, faces, objects, normals = _three_objects()
    rng = np.random.default_rng(7)
    cent = positions[faces].mean(axis=1)
    side = rng.choice([-1.0, 1.0], size=faces.shape[0])
    origins = cent + 1e-7 * side[:, None] * normals
    target = rng.uniform(-3, 3, size=(faces.shape[0], 3)) + [0, 3, 0]
    d = target - origins
    t_max = np.linalg.norm(d, axis=1)
    d /= t_max[:, None]
    skip = np.arange(faces.shape[0], dtype=np.int64)
    no_vertex = np.full(faces.shape[0], -1, dtype=np.int64)
    one = make_occluders(build_bvh(positions, faces), faces)
    two = make_occluders(build_bvh(positions, faces, face_object=objects, face_normals=normals), faces)
    a = occluded_rays(one, origins, d, t_max, skip, no_vertex)
    b = occluded_rays(two, origins, d, t_max, skip, no_vertex)
    assert np.array_equal(a, b)
    assert np.array_equal(a < 0, brute_force(positions, faces, origins, d, t_max, skip))
    assert 0 < (a < 0).sum() < a.size  # both answers occur


def _rays_towards_light(origins, directional):
    """(q, d, t_max) of rays from ``origins`` (R, 3) towards the tests' light: q the point
    light's position, or the unit vector towards a directional light; unit directions d and
    t_max as ray_towards_light makes them."""
    if directional:
        q = np.array([0.3, 1.0, -0.2]) / np.linalg.norm([0.3, 1.0, -0.2])
        return q, np.broadcast_to(q, origins.shape).copy(), np.full(origins.shape[0], np.inf)
    q = np.array([0.4, 3.0, 0.3])
    d = q - origins
    t_max = np.linalg.norm(d, axis=1)
    d /= t_max[:, None]
    return q, d, t_max * (1.0 - 1e-9)


@pytest.mark.parametrize("directional, polygons", [(False, False), (True, False), (False, True)])
def test_a_row_of_rays_towards_a_light_against_brute_force(directional, polygons):
    """occluded_towards (the per-pixel pass's batch of shadow rays, traced in packets of
    PACKET rays) on the two-level BVH: rays from points on every face, off either side,
    towards a point light or along a direction, in an order that keeps the occluder cache busy
    (neighbouring faces share occluders), against brute force over every triangle; in batches
    of every size around the packet's (a partial last packet), one ray too; with polygons
    (pairs of faces) whose rays skip every face of their polygon."""
    positions, faces, objects, normals = _three_objects()
    rng = np.random.default_rng(11)
    tri = positions[faces]
    b = rng.dirichlet(np.ones(3), faces.shape[0])
    side = rng.choice([-1.0, 1.0], size=faces.shape[0])
    origins = np.einsum("ij,ijk->ik", b, tri) + 1e-7 * side[:, None] * normals
    order = np.argsort(origins[:, 0])
    origins = np.ascontiguousarray(origins[order])
    skip = np.ascontiguousarray(np.arange(faces.shape[0], dtype=np.int64)[order])
    q, d, t_max = _rays_towards_light(origins, directional)
    polygon = np.arange(faces.shape[0], dtype=np.int64) // 2 if polygons else None
    expected = brute_force(positions, faces, origins, d, t_max, skip, polygon)
    assert 0.1 < expected.mean() < 0.9
    occ = make_occluders(build_bvh(positions, faces, face_object=objects, face_normals=normals), faces,
                         polygon=polygon)
    for batch in (1, 7, PACKET, PACKET + 1, 3 * PACKET - 1, len(origins)):
        got = np.empty(len(origins), dtype=bool)
        for start in range(0, len(origins), batch):
            stop = min(start + batch, len(origins))
            out = np.empty(stop - start, dtype=np.bool_)
            occluded_towards(occ, directional, q[0], q[1], q[2], np.ascontiguousarray(origins[start:stop].T),
                             skip[start:stop], NO_VERTEX, stop - start, out)
            got[start:stop] = out
        np.testing.assert_array_equal(got, expected)
    if not directional:   # a ray whose origin is the light traces nothing: not blocked
        out = np.ones(1, dtype=np.bool_)
        occluded_towards(occ, False, q[0], q[1], q[2], q.reshape(3, 1).copy(), np.array([-1]),
                         NO_VERTEX, 1, out)
        assert not out[0]


NO_VERTEX = np.empty(0, dtype=np.int64)


@pytest.mark.parametrize("directional", [False, True])
def test_rays_from_vertices_skip_the_faces_using_them(directional):
    """occluded_towards with a skipped vertex per ray (a Gouraud vertex's shadow rays,
    shade_points): rays from every vertex, just off the surface along either side of its
    normal, skip the faces that use it (which they would otherwise graze) and nothing else;
    against brute force, in batches around the packet size, with rays that skip no vertex
    mixed in; and the same answers as the scalar trace (occluded_rays)."""
    positions, faces, objects, normals = _three_objects()
    rng = np.random.default_rng(12)
    n_v = positions.shape[0]
    vertex_normal = np.zeros((n_v, 3))
    np.add.at(vertex_normal, faces.ravel(), np.repeat(normals, 3, axis=0))
    vertex_normal /= np.linalg.norm(vertex_normal, axis=1)[:, None]
    side = rng.choice([-1.0, 1.0], size=n_v)
    origins = np.ascontiguousarray(positions + 1e-9 * side[:, None] * vertex_normal)
    skip_vertex = np.arange(n_v, dtype=np.int64)
    skip_vertex[rng.random(n_v) < 0.2] = -1   # some rays skip nothing (and may graze a face)
    skip = np.full(n_v, -1, dtype=np.int64)
    q, d, t_max = _rays_towards_light(origins, directional)
    expected = brute_force(positions, faces, origins, d, t_max, skip, skip_vertex=skip_vertex)
    without = brute_force(positions, faces, origins, d, t_max, skip)
    assert 0.1 < expected.mean() < 0.9
    assert (without & ~expected).any()   # skipping the vertex's faces changes some answers
    occ = make_occluders(build_bvh(positions, faces, face_object=objects, face_normals=normals),
                         faces)
    for batch in (1, PACKET, PACKET + 1, 3 * PACKET - 1, n_v):
        got = np.empty(n_v, dtype=bool)
        for start in range(0, n_v, batch):
            stop = min(start + batch, n_v)
            out = np.empty(stop - start, dtype=np.bool_)
            occluded_towards(occ, directional, q[0], q[1], q[2],
                             np.ascontiguousarray(origins[start:stop].T), skip[start:stop],
                             skip_vertex[start:stop], stop - start, out)
            got[start:stop] = out
        np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(occluded_rays(occ, origins, d, t_max, skip, skip_vertex) < 0,
                                  expected)


def test_a_leaf_box_entered_means_every_ancestor_box_entered():
    """The occluder cache tests only the box of a cached triangle's leaf: a ray that enters
    it by _box_hit (rounded float64) must enter every ancestor's box by the same test. Rays
    grazing the leaves' boxes (origins on a face of the box, directions along it or nearly,
    ends at the box), where rounding decides."""
    rng = np.random.default_rng(5)
    positions, faces = scene_soup(rng)
    bvh = build_bvh(positions, faces)
    parent, _ = node_links(bvh.child, bvh.count, bvh.tris.shape[0])
    leaves = np.flatnonzero(bvh.count > 0)
    entered = 0
    for _ in range(3000):
        node = int(rng.choice(leaves))
        lo, hi = bvh.lo[node], bvh.hi[node]
        o = lo + rng.random(3) * (hi - lo)
        axis = rng.integers(3)
        o[axis] = (lo if rng.random() < 0.5 else hi)[axis]    # on a face of the box
        d = rng.normal(size=3)
        d[axis] = rng.choice([0.0, 1e-17, -1e-12, d[axis]])   # along the face, or nearly
        d /= np.linalg.norm(d)
        inv = [1e300 if abs(x) < 1e-300 and x >= 0 else -1e300 if abs(x) < 1e-300 else 1.0 / x for x in d]
        t_max = rng.choice([np.inf, rng.uniform(0.0, 0.1), 0.0])
        if not _box_hit(bvh.lo, bvh.hi, node, *o, *inv, t_max):
            continue
        entered += 1
        up = parent[node]
        while up >= 0:
            assert _box_hit(bvh.lo, bvh.hi, up, *o, *inv, t_max), (node, up)
            up = parent[up]
    assert entered > 1000


def test_the_packet_tests_answer_as_the_ray_tests():
    """The SIMD pieces of the packet traversal give, lane by lane, exactly the scalar tests'
    answers: _inverse_lanes is _inverse bit for bit (zeros of both signs, values around the
    1e-300 cut, infinities, NaN); _packet_triangle's bits are ray_triangle's 0 < t < t_max,
    _packet_box's are _box_hit's, on random rays and on rays through a triangle's vertices and
    edges or parallel to its plane (det = 0)."""
    for d in [0.0, -0.0, 1e-301, -1e-301, 1e-300, -1e-300, 5e-324, 1.0, -3.7, np.inf, -np.inf, np.nan]:
        assert np.float64(_inverse(d)).tobytes() == np.float64(_inverse_lanes(d)).tobytes(), d
    rng = np.random.default_rng(3)
    positions, faces = scene_soup(rng)
    bvh = build_bvh(positions, faces)
    tris = bvh.tris
    n = 64 * PACKET
    ray = np.zeros((RAY_FIELDS, n))
    checked = hits = 0
    for trial in range(40):
        i = int(rng.integers(tris.shape[0]))
        v0, e1, e2 = tris[i, :3], tris[i, 3:6], tris[i, 6:9]
        b = rng.dirichlet(np.ones(3), n)
        b[: n // 4] = np.eye(3)[rng.integers(3, size=n // 4)]            # vertices
        b[n // 4: n // 2, rng.integers(3)] = 0.0                           # edges
        target = v0 + b[:, 1:2] * e1 + b[:, 2:3] * e2 + rng.normal(scale=0.05, size=(n, 3)) * (rng.random((n, 1)) < 0.3)
        o = rng.uniform(-4, 4, (n, 3))
        flat = rng.random(n) < 0.1                                          # in the plane: det = 0
        normal = np.cross(e1, e2)
        o[flat] -= np.outer((o[flat] - v0) @ normal / (normal @ normal), normal)
        d = target - o
        d /= np.linalg.norm(d, axis=1)[:, None]
        ray[0:3], ray[3:6] = o.T, d.T
        ray[6] = rng.choice([np.inf, 0.5, 3.0, 0.0], size=n)
        ray[7:10] = np.vectorize(_inverse)(d.T)
        node = int(rng.integers(bvh.count.shape[0]))
        for p0 in range(0, n, PACKET):
            tri_bits = _packet_triangle(tris, i, ray, p0)
            box_bits = _packet_box(bvh.lo, bvh.hi, node, ray, p0)
            for k in range(PACKET):
                r = p0 + k
                t, _, _ = ray_triangle(tris, i, *ray[0:6, r])
                want = t > 0.0 and t < ray[6, r]
                assert bool((tri_bits >> k) & 1) == want, (trial, r)
                assert bool((box_bits >> k) & 1) == _box_hit(bvh.lo, bvh.hi, node, *ray[0:3, r], *ray[7:10, r], ray[6, r])
                checked += 1
                hits += want
    assert checked == 40 * n and 0.1 * checked < hits < 0.9 * checked


def brute_force_filtered(positions, faces, face_filter, kt, origins, directions, t_max, skip):
    """(R,) hit counts (−1: an opaque face or more than MAX_FILTER_HITS crossings) and (R, C)
    transmittances, the product of kt over the transmitting faces met at 0 < t < t_max
    (:func:`_faces_met`, every face tested, none skipped but the ray's own)."""
    counts = np.zeros(origins.shape[0], dtype=np.int64)
    T = np.ones((origins.shape[0], kt.shape[1]))
    for r in range(origins.shape[0]):
        hit = _faces_met(positions, faces, origins[r], directions[r], t_max[r])
        if skip[r] >= 0:
            hit[skip[r]] = False
        met = np.flatnonzero(hit)
        if (face_filter[met] < 0).any() or met.size > MAX_FILTER_HITS:
            counts[r] = -1
            continue
        counts[r] = met.size
        for f in met:
            T[r] *= kt[face_filter[f]]
    return counts, T


@pytest.mark.parametrize("directional", [False, True])
def test_a_row_of_filtered_rays_against_brute_force(directional):
    """filtered_towards (a row's shadow rays in a scene with transmitting surfaces, one
    call): rays from points on the faces of three objects, a third of whose faces transmit
    (three materials), towards a light; each ray's count (−1 blocked) and transmittance
    against brute force over every triangle, in batches of several sizes with the caller's
    scratch reused; every kind of answer occurs."""
    positions, faces, objects, normals = _three_objects()
    rng = np.random.default_rng(13)
    n_f = faces.shape[0]
    face_filter = np.where(rng.random(n_f) < 0.35, rng.integers(0, 3, n_f), -1).astype(np.int32)
    kt = np.array([[0.9, 0.5, 0.2, 0.7], [0.3, 0.8, 0.6, 0.1], [0.5, 0.5, 0.95, 0.4]])
    tri = positions[faces]
    b = rng.dirichlet(np.ones(3), n_f)
    side = rng.choice([-1.0, 1.0], size=n_f)
    origins = np.ascontiguousarray(np.einsum("ij,ijk->ik", b, tri) + 1e-7 * side[:, None] * normals)
    skip = np.arange(n_f, dtype=np.int64)
    q, d, t_max = _rays_towards_light(origins, directional)
    want_hits, want_T = brute_force_filtered(positions, faces, face_filter, kt, origins, d, t_max, skip)
    assert (want_hits < 0).any() and (want_hits == 0).any() and (want_hits >= 2).any()
    occ = make_occluders(build_bvh(positions, faces, face_object=objects, face_normals=normals),
                         faces, face_filter, kt, channels=4)
    stack = np.empty(STACK, dtype=np.int64)
    hit_t, hit_m = np.empty(MAX_FILTER_HITS), np.empty(MAX_FILTER_HITS, dtype=np.int64)
    row = np.empty(4)
    for batch in (1, 9, n_f):
        hits = np.empty(n_f, dtype=np.int64)
        T = np.full((n_f, 4), np.nan)
        for start in range(0, n_f, batch):
            stop = min(start + batch, n_f)
            h = np.empty(stop - start, dtype=np.int64)
            t = np.full((stop - start, 4), np.nan)
            filtered_towards(occ, directional, q[0], q[1], q[2],
                             np.ascontiguousarray(origins[start:stop].T), skip[start:stop],
                             NO_VERTEX, stop - start, h, t, stack, hit_t, hit_m, row)
            hits[start:stop], T[start:stop] = h, t
        np.testing.assert_array_equal(hits, want_hits)
        some = hits > 0
        np.testing.assert_allclose(T[some], want_T[some], rtol=1e-12)
        assert np.isnan(T[~some]).all()   # rows of rays that cross no filter are not written


def test_an_uncounted_view_is_the_array():
    """threads.uncounted: a view with the array's type, values, shape and strides (of a
    strided view too), through which a kernel writes into the array."""
    from numba import njit

    from engine.kernels.threads import uncounted

    @njit
    def through(a, b):
        u, w = uncounted(a), uncounted(b)
        total = 0.0
        for i in range(u.shape[0]):
            for j in range(u.shape[1]):
                total += u[i, j]
                w[i, j] = 2.0 * u[i, j]
        return total, u.shape[0], u.shape[1], u.strides[0], u.strides[1]

    a = np.arange(12.0).reshape(3, 4)[:, ::2]
    b = np.zeros((3, 2))
    total, rows, cols, s0, s1 = through(a, b)
    assert (total, rows, cols, s0, s1) == (a.sum(), 3, 2, a.strides[0], a.strides[1])
    np.testing.assert_array_equal(b, 2.0 * a)


def test_support_bits_choose_the_hull_only_where_the_tree_would_cost_more(monkeypatch):
    # a dense smooth sphere: the branch-and-bound opens a cap of leaves a face, estimated at
    # far more than qhull's run; a torus of as many faces: most faces answered in a few nodes
    made = []
    original = visibility._object_hull
    monkeypatch.setattr(visibility, "_object_hull", lambda *a: made.append(a[1].shape[0]) or original(*a))
    sphere = trimesh.creation.icosphere(subdivisions=6)
    torus = trimesh.creation.torus(major_radius=1.0, minor_radius=0.3, major_sections=320,
                                   minor_sections=128)
    torus.apply_translation([3.0, 0.0, 0.0])
    positions, faces, objects, normals = _concatenated([sphere, torus])
    bvh = build_bvh(positions, faces, face_object=objects, face_normals=normals)
    assert made == [len(sphere.vertices)]
    assert set(bvh.face_support[objects == 0]) == {1}


def test_bvh_triangles_from_kernels_and_numpy_are_the_same(monkeypatch):
    # build_bvh prepares a large mesh's triangles in kernels and a small one's in numpy
    rng = np.random.default_rng(4)
    positions = rng.normal(size=(400, 3)) * 10.0 ** rng.integers(-3, 4, size=(400, 1))
    faces = rng.integers(0, 400, size=(3000, 3))
    faces[:40, 2] = faces[:40, 0]  # zero-area faces, left out by both
    objects = np.repeat(np.arange(3), 1000)
    normals = np.zeros((3000, 3))
    normals[:, 2] = 1.0
    built = []
    for kernel_faces in (10 ** 9, 0):
        monkeypatch.setattr(visibility, "KERNEL_FACES", kernel_faces)
        built.append(build_bvh(positions, faces, face_object=objects, face_normals=normals))
    for name, a, b in zip(built[0]._fields, built[0], built[1]):
        np.testing.assert_array_equal(a, b, err_msg=name)
    tri = positions[faces]
    area = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert built[0].tris.shape[0] == np.count_nonzero(np.any(area != 0.0, axis=1)) <= 2960


def test_object_spheres_hold_their_objects_and_every_ray_that_meets_them():
    """An object's sphere (centre and r², the root-box test's companion) holds every vertex of
    the object, and every ray that ray_triangle finds meeting one of the object's triangles
    passes _sphere_hit, rays grazing the silhouette included (aimed at the vertices farthest
    from the centre and along the edges between them, where rounding decides), for objects
    near the origin and 10⁴ from it; rays that enter the root box but miss the sphere exist
    (the test culls), and _packet_sphere answers as _sphere_hit lane by lane."""
    rng = np.random.default_rng(11)
    for shift in (0.0, 1e4):
        positions, faces, objects, normals = _three_objects()
        positions = positions + shift
        bvh = build_bvh(positions, faces, face_object=objects, face_normals=normals)
        sphere = bvh.object_sphere
        assert sphere.shape == (3, 4) and np.all(bvh.object_root >= 0)
        culled = met = 0
        for k in range(3):
            fk = np.flatnonzero(objects == k)
            verts = positions[np.unique(faces[fk])]
            d2 = ((verts - sphere[k, :3]) ** 2).sum(axis=1)
            assert np.all(d2 <= sphere[k, 3])
            # the sphere is no looser than it must be: its radius is the farthest vertex's
            assert np.sqrt(sphere[k, 3]) <= np.sqrt(d2.max()) * (1 + 1e-8) + 1e-8 * abs(shift)
            far = np.argsort(d2)[-20:]
            n = 1600
            a, b = verts[rng.choice(far, n)], verts[rng.choice(far, n)]
            w = rng.random((n, 1)) * (rng.random((n, 1)) < 0.5)
            target = a + w * (b - a)                         # a far vertex, or an edge towards one
            lo, hi = bvh.lo[bvh.object_root[k]], bvh.hi[bvh.object_root[k]]
            corner = np.where(rng.random((n // 4, 3)) < 0.5, lo, hi)
            target[: n // 4] = corner + 0.05 * (lo + hi - 2 * corner) * rng.random((n // 4, 1))
            o = target + rng.normal(size=(n, 3)) * 3.0
            d = target - o
            length = np.linalg.norm(d, axis=1)
            d /= length[:, None]
            t_max = np.where(rng.random(n) < 0.3, np.inf, length * rng.uniform(0.9, 1.5, n))
            root = int(bvh.object_root[k])
            # the triangles a ray aimed there can graze: those using a far vertex
            far_ids = np.flatnonzero(np.isin(np.arange(len(positions)), np.unique(faces[fk])))[far]
            slots = np.flatnonzero((bvh.face_object[bvh.face] == k)
                                   & np.isin(faces[bvh.face], far_ids).any(axis=1))
            ray = np.zeros((RAY_FIELDS, n))
            ray[0:3], ray[3:6], ray[6] = o.T, d.T, t_max
            ray[7:10] = np.vectorize(_inverse)(d.T)
            for r in range(n):
                inside = _sphere_hit(sphere, k, *o[r], *d[r], t_max[r])
                hits = [ray_triangle(bvh.tris, i, *o[r], *d[r])[0] for i in slots]
                if any(0.0 < t < t_max[r] for t in hits):
                    assert inside, (shift, k, r)
                    met += 1
                elif not inside and _box_hit(bvh.lo, bvh.hi, root, *o[r], *ray[7:10, r], t_max[r]):
                    culled += 1
            for p0 in range(0, n - PACKET + 1, PACKET):
                bits = _packet_sphere(sphere, k, ray, p0)
                for j in range(PACKET):
                    r = p0 + j
                    assert bool((bits >> j) & 1) == _sphere_hit(sphere, k, *o[r], *d[r], t_max[r])
        assert met > 500 and culled > 100, (met, culled)


def test_the_top_tree_keeps_a_large_object_near_its_root():
    """The tree over the objects splits by the surface area heuristic, with the largest box
    alone as a candidate: a box as large as the scene whose centre lies among the others' is
    split off at once (a median split of the centres sent it down a path of halves it made
    as large as itself), and a ground plane under a grid of spheres has its root within two
    levels of the top, where a median split put it 6 levels down."""
    small_lo = np.array([[x, 0.0, 0.0] for x in range(8)], dtype=float)
    box_lo = np.concatenate([small_lo[:4], [[-100.0, -100.0, -100.0]], small_lo[4:]])
    box_hi = box_lo + 1.0
    box_hi[4] = 100.0
    first, second = visibility._top_split(box_lo, box_hi, (box_lo + box_hi) / 2, np.arange(9))
    assert first.tolist() == [4] and sorted(second.tolist()) == [0, 1, 2, 3, 5, 6, 7, 8]
    # equal boxes in a row: the cheapest cut is the middle one
    row_lo = np.array([[2.0 * x, 0.0, 0.0] for x in range(8)])
    first, second = visibility._top_split(row_lo, row_lo + 1.0, row_lo + 0.5, np.arange(8))
    assert sorted(first.tolist()) == [0, 1, 2, 3] and sorted(second.tolist()) == [4, 5, 6, 7]
    meshes = [trimesh.creation.icosphere(subdivisions=1, radius=0.2).apply_translation([x, 0.2, z])
              for x in range(-4, 4) for z in range(-4, 4)]
    meshes.append(trimesh.Trimesh([[-5, 0, -5], [5, 0, -5], [-5, 0, 5], [5, 0, 5]],
                                  [[0, 2, 1], [1, 2, 3]], process=False))
    positions, faces, objects, normals = _concatenated(meshes)
    bvh = build_bvh(positions, faces, face_object=objects, face_normals=normals)
    parent, _ = node_links(bvh.child, bvh.count, bvh.tris.shape[0])

    def depth(node):
        d = 0
        while parent[node] >= 0:
            node, d = parent[node], d + 1
        return d

    assert depth(bvh.object_root[64]) <= 2
    assert max(depth(r) for r in bvh.object_root[:64]) <= 9


def test_nested_objects_keep_the_two_level_tree_within_its_depth():
    """300 concentric shells whose radii grow 1.6 × a shell (each box holds the next): the
    surface area heuristic alone peels the four or five largest off a level, 68 levels in
    all, past the traversal's stack; the top tree switches to median splits in time, the
    whole tree stays within MAX_DEPTH, and rays from inside, between and outside the inner
    shells answer as brute force."""
    meshes = [trimesh.creation.icosphere(subdivisions=0, radius=1.6 ** k) for k in range(300)]
    positions, faces, objects, normals = _concatenated(meshes)
    bvh = build_bvh(positions, faces, face_object=objects, face_normals=normals)
    assert visibility._tree_depth(bvh.count, bvh.child) <= MAX_DEPTH
    rng = np.random.default_rng(8)
    n = 600
    origins = rng.normal(size=(n, 3)) * rng.uniform(0.0, 6.0, (n, 1))
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    t_max = rng.uniform(0.1, 3.0, n)
    occ = make_occluders(bvh, faces)
    got = occluded_rays(occ, origins, d, t_max, np.full(n, -1), np.full(n, -1)) < 0
    want = brute_force(positions, faces, origins, d, t_max, np.full(n, -1))
    np.testing.assert_array_equal(got, want)
    assert 0.1 < want.mean() < 0.9


@pytest.mark.parametrize("directional", [False, True])
def test_rows_blocked_by_objects_of_one_leaf_against_brute_force(directional):
    """occluded_towards where the occluders are objects whose whole tree is one leaf (quads of
    two triangles, a tetrahedron) hovering over a ground grid: rows of rays from the ground,
    many blocked, so that the occluder cache starts packet after packet at such an object
    (its root is its leaf: it is tested as it is entered, with no way up), against brute
    force over every triangle."""
    meshes = [trimesh.Trimesh([[-4, 0, -4], [4, 0, -4], [-4, 0, 4], [4, 0, 4]], [[0, 2, 1], [1, 2, 3]],
                              process=False).subdivide().subdivide().subdivide()]
    for k, (x, z) in enumerate([(-1.5, -1.0), (0.5, 0.8), (1.8, -1.6)]):
        quad = trimesh.Trimesh([[-0.5, 0, -0.5], [0.5, 0, -0.5], [-0.5, 0, 0.5], [0.5, 0, 0.5]],
                               [[0, 1, 2], [1, 3, 2]], process=False)
        meshes.append(quad.apply_translation([x, 0.8 + 0.3 * k, z]))
    meshes.append(trimesh.creation.box(extents=[0.6, 0.6, 0.6]).apply_translation([-0.5, 1.0, 1.5]))
    positions, faces, objects, normals = _concatenated(meshes)
    bvh = build_bvh(positions, faces, face_object=objects, face_normals=normals)
    assert all(bvh.count[r] > 0 for r in bvh.object_root[1:4])   # the quads' trees are leaves
    gx, gz = np.meshgrid(np.linspace(-3.9, 3.9, 160), np.linspace(-3.9, 3.9, 60))
    origins = np.stack([gx.ravel(), np.full(gx.size, 1e-7), gz.ravel()], axis=1)
    q, d, t_max = _rays_towards_light(origins, directional)
    skip = np.full(len(origins), -1, dtype=np.int64)
    expected = brute_force(positions, faces, origins, d, t_max, skip)
    assert 0.05 < expected.mean() < 0.7
    occ = make_occluders(bvh, faces)
    got = np.empty(len(origins), dtype=bool)
    for start in range(0, len(origins), 160):   # a row of the grid a call
        out = np.empty(160, dtype=np.bool_)
        occluded_towards(occ, directional, q[0], q[1], q[2], np.ascontiguousarray(origins[start:start + 160].T),
                         skip[start:start + 160], NO_VERTEX, 160, out)
        got[start:start + 160] = out
    np.testing.assert_array_equal(got, expected)
