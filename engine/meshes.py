"""Geometry side of the engine: mesh primitives, mesh files, transforms and normals.

Conventions (the rasterizer relies on them):

* World space is right-handed with y up; lengths are in world units (whatever the scene
  uses; mesh files are read as they are, without unit conversion).
* Triangles are counter-clockwise seen from their front side, so the face normal
  ``(v1 - v0) x (v2 - v0)`` points to the front (outwards for closed meshes).
* Normals are unit vectors, or exactly ``(0, 0, 0)`` where they are undefined (zero-area
  faces, vertices whose face normals cancel, vertices no face uses). No array handed out
  here contains NaN or Inf.

Bad input (unknown names, wrong types, unreadable files) raises
:class:`engine.errors.SceneError`, whose message starts with the caller's ``where``
(e.g. ``"scene.toml: object[2].mesh"``) followed by ``": "``.
"""

from __future__ import annotations

import functools
import importlib
import inspect
import io
import math
import numbers
import os
import types
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from spectra.naming import did_you_mean

from .errors import SceneError
from .mesh_files import file_polygons, match_polygons
from .values import as_int, as_number, as_vector
from .vectors import cross_rows


class _LazyTrimesh(types.ModuleType):
    """Stand-in for ``import trimesh``: the first attribute access imports it. trimesh (and
    the scipy.spatial, scipy.optimize it imports) costs about 0.2 s of CPU, and a scene of
    planes and spheres without textures does not need it (:func:`primitive_arrays`)."""

    def __getattr__(self, name: str):
        return getattr(importlib.import_module("trimesh"), name)


trimesh = _LazyTrimesh("trimesh", "trimesh, imported on first attribute access")

__all__ = [
    "FILE_NORMALS",
    "MESH_FILE_EXTENSIONS",
    "Mesh",
    "NORMAL_MODES",
    "POLYGONS",
    "PRIMITIVES",
    "SURFACE_NORMALS",
    "SURFACES",
    "UVS",
    "WELD",
    "build_mesh",
    "load_mesh_file",
    "make_primitive",
    "surface_mesh",
    "transform_matrix",
]

#: Key in ``Trimesh.vertex_attributes`` under which :func:`load_mesh_file` keeps the vertex
#: normals read from the file, shape (V, 3). A vertex attribute, unlike trimesh's normal
#: cache, survives ``copy()`` and follows vertex merges and removals, and it is never filled
#: in by trimesh's own computed normals.
FILE_NORMALS = "file_normals"

#: Key in ``Trimesh.face_attributes`` of the (F,) int64 polygon each triangle was cut from
#: (:attr:`Mesh.polygons`): the primitives' quads, the polygons of an OBJ or PLY file.
POLYGONS = "polygons"

#: Key in ``Trimesh.vertex_attributes`` of the (V, 2) texture coordinates (:attr:`Mesh.uvs`):
#: the primitives' default UVs, a mesh file's (OBJ ``vt``, PLY, glTF ``TEXCOORD_0``).
UVS = "uvs"

#: Key in ``Trimesh.vertex_attributes`` of the (V,) int64 vertex each vertex is a copy of,
#: where a primitive's vertices were split along its UV seams (:func:`primitive_uvs`): normals
#: and closedness are computed on the welded mesh, so splitting changes neither.
WELD = "weld"

#: Key in ``Trimesh.vertex_attributes`` under which :func:`surface_mesh` keeps a primitive's
#: exact normals from its surface definition, shape (V, 3); ``normals = "surface"``.
SURFACE_NORMALS = "surface_normals"

MESH_FILE_EXTENSIONS = (".glb", ".gltf", ".obj", ".ply", ".stl")
NORMAL_MODES = ("angle", "average", "file", "surface")

# A corner whose edge vectors have |a x b| below this fraction of |a| |b| is collinear up to
# rounding; normalising such a cross product would give an arbitrary direction.
_COLLINEAR = 1e-14
# Weighted face normals summing to less than this fraction of their total weight cancel up
# to rounding, and get a zero normal instead of a random one.
_CANCEL = 1e-12


@dataclass(frozen=True, eq=False)  # eq=False: arrays have no truth value; compare by identity
class Mesh:
    """Triangle mesh in world space, ready for the rasterizer.

    Attributes:
        vertices: (V, 3) float64 positions in world units.
        faces: (F, 3) int64 vertex indices, counter-clockwise seen from the front side
            (right-handed).
        vertex_normals: (V, 3) float64 unit normals, exactly 0 where undefined (the face
            normals cancel, or no face uses the vertex).
        face_normals: (F, 3) float64 unit normals from the winding, exactly 0 for zero-area
            faces.
        closed: the faces bound a solid (see :func:`is_closed_solid`): seen from outside,
            only front faces can be visible, so the renderer may skip the back faces.
        uvs: (V, 2) float64 texture coordinates per vertex (u right, v = 0 at the image's
            bottom row, as OBJ and trimesh), or None when the mesh has none.
        polygons: (F,) int64 index of the file polygon (or primitive quad) each triangle
            was cut from, numbered 0..P-1, or None when every triangle is its own polygon.
    """

    vertices: np.ndarray
    faces: np.ndarray
    vertex_normals: np.ndarray
    face_normals: np.ndarray
    closed: bool = False
    uvs: np.ndarray | None = None
    polygons: np.ndarray | None = None

    def __post_init__(self) -> None:
        v, f = self.vertices, self.faces
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
            raise ValueError(f"Mesh needs (V, 3) vertices, (F, 3) faces; got {v.shape}, {f.shape}")
        if self.vertex_normals.shape != v.shape or self.face_normals.shape != f.shape:
            raise ValueError("Mesh normals must have the shapes of vertices and faces")
        if self.uvs is not None and self.uvs.shape != (v.shape[0], 2):
            raise ValueError(f"Mesh uvs must have shape ({v.shape[0]}, 2), got {self.uvs.shape}")
        if self.polygons is not None and self.polygons.shape != (f.shape[0],):
            raise ValueError(f"Mesh polygons must have shape ({f.shape[0]},), got {self.polygons.shape}")

    @cached_property
    def convex(self) -> bool:
        """A closed solid (:attr:`closed`) that is convex: at every edge the two faces bend
        outwards (the far corner of each face is on or behind the other face's plane, to 1e-9
        of the mesh's size) and its volume is its convex hull's (to 1e-6: one body, no
        dents). Seen from outside, such a mesh cannot shadow itself where N·L > 0."""
        return self.closed and is_convex_solid(self.vertices, self.faces, self.face_normals)

    @cached_property
    def bounds(self) -> np.ndarray:
        """(2, 3) float64: the vertices' least and greatest x, y, z (world units); NaN for a
        mesh without vertices. Kept: a render reads it every frame (the scene's extent)."""
        if not self.vertices.shape[0]:
            return np.full((2, 3), np.nan)
        axes = np.ascontiguousarray(self.vertices.T)  # numpy reduces rows faster than columns
        return np.stack([axes.min(axis=1), axes.max(axis=1)])

    def __repr__(self) -> str:
        v = self.vertices
        box = (f", bounds {np.round(self.bounds[0], 4).tolist()} to {np.round(self.bounds[1], 4).tolist()}"
               if v.size else "")
        return (f"Mesh({v.shape[0]} vertices, {self.faces.shape[0]} faces"
                f"{', closed' if self.closed else ''}{box})")


# --------------------------------------------------------------------------- errors, values


def _fail(where: str, message: str) -> SceneError:
    return SceneError(f"{where}: {message}" if where else message)


def _suggestion(word: str, options) -> str:
    return did_you_mean(word, options, n=1)


def _names(options) -> str:
    return ", ".join(f"'{o}'" for o in sorted(options))


def _at(where: str, what: str) -> str:
    return f"{where}: {what}" if where else what


def _real(value, what: str, where: str) -> float:
    """A finite real number (bool is refused: ``true`` is no length)."""
    return as_number(value, _at(where, what))


def _positive(value, what: str, where: str) -> float:
    return as_number(value, _at(where, what), positive=True)


def _integer(value, what: str, lo: int, hi: int, where: str) -> int:
    return as_int(value, _at(where, what), minimum=lo, maximum=hi)


def _triple(value, what: str, where: str) -> tuple[float, float, float]:
    return as_vector(value, _at(where, what))


# ------------------------------------------------------------------------------ primitives

# Exact quarter turn about x taking trimesh's +z axis to +y (integer entries: no rounding).
_Z_TO_Y = np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]], dtype=float)


@dataclass
class MeshArrays:
    """What :func:`build_mesh` reads of a mesh, without trimesh: ``vertices`` (V, 3) float64,
    ``faces`` (F, 3) int64 and the attribute dicts (:data:`UVS`, :data:`POLYGONS`,
    :data:`SURFACE_NORMALS`, ...) that a ``trimesh.Trimesh`` keeps in ``vertex_attributes`` and
    ``face_attributes``. A primitive is built as one and becomes a Trimesh in
    :func:`make_primitive` (:func:`to_trimesh`)."""

    vertices: np.ndarray
    faces: np.ndarray
    vertex_attributes: dict = field(default_factory=dict)
    face_attributes: dict = field(default_factory=dict)


def to_trimesh(arrays: MeshArrays) -> trimesh.Trimesh:
    """``trimesh.Trimesh(vertices, faces, process=False)`` with the attributes of ``arrays``."""
    tm = trimesh.Trimesh(arrays.vertices, arrays.faces, process=False)
    for key, value in arrays.vertex_attributes.items():
        tm.vertex_attributes[key] = value
    for key, value in arrays.face_attributes.items():
        tm.face_attributes[key] = value
    return tm


def _plane(*, size=2.0, subdivisions=1, where: str = "") -> trimesh.Trimesh:
    """Square ground plane in the x-z plane, centred at the origin, front side towards +y.

    Args:
        size: side length in world units (default 2.0).
        subdivisions: quads per side, 1..1024 (default 1); each quad is 2 triangles, so there
            are ``(n + 1)**2`` vertices and ``2 * n**2`` faces.
    """
    return to_trimesh(_plane_arrays(size=size, subdivisions=subdivisions, where=where))


def _plane_arrays(*, size=2.0, subdivisions=1, where: str = "") -> MeshArrays:
    """:func:`_plane` as :class:`MeshArrays`."""
    size = _positive(size, "plane parameter 'size'", where)
    n = _integer(subdivisions, "plane parameter 'subdivisions'", 1, 1024, where)
    t = np.linspace(-size / 2, size / 2, n + 1)
    x, z = np.meshgrid(t, t, indexing="xy")  # vertex (i, k) at index k * (n + 1) + i
    vertices = np.column_stack([x.ravel(), np.zeros(x.size), z.ravel()])
    i, k = np.meshgrid(np.arange(n), np.arange(n), indexing="xy")
    a = (k * (n + 1) + i).ravel()  # corner (x0, z0); b = +x, d = +z, c = both
    b, d = a + 1, a + n + 1
    c = d + 1
    # (x0,z0) -> (x0,z1) -> (x1,z0) turns counter-clockwise seen from +y
    faces = np.concatenate([np.column_stack([a, d, b]), np.column_stack([b, d, c])])
    tm = MeshArrays(vertices, faces)
    tm.face_attributes[POLYGONS] = np.tile(np.arange(n * n, dtype=np.int64), 2)  # quad (i, k)
    # u along +x, v along -z: seen from above with -z up (Blender's plane, y up), the image
    # is upright; exact 0 and 1 at the edges
    tm.vertex_attributes[UVS] = np.column_stack([np.tile(np.arange(n + 1) / n, n + 1),
                                                 np.repeat(1.0 - np.arange(n + 1) / n, n + 1)])
    tm.vertex_attributes[SURFACE_NORMALS] = np.tile([0.0, 1.0, 0.0], (len(vertices), 1))
    return tm


def _sphere(*, radius=1.0, subdivisions=3, where: str = "") -> trimesh.Trimesh:
    """Icosphere (trimesh) centred at the origin.

    Args:
        radius: world units (default 1.0); every vertex lies exactly on the sphere.
        subdivisions: 0..8 (default 3); ``10 * 4**s + 2`` vertices, ``20 * 4**s`` faces.
    """
    radius = _positive(radius, "sphere parameter 'radius'", where)
    s = _integer(subdivisions, "sphere parameter 'subdivisions'", 0, 8, where)
    tm = trimesh.creation.icosphere(subdivisions=s, radius=radius)
    v = np.asarray(tm.vertices, dtype=np.float64)
    tm.vertex_attributes[SURFACE_NORMALS] = v / np.linalg.norm(v, axis=1, keepdims=True)
    return tm


def _sphere_arrays(*, radius=1.0, subdivisions=3, where: str = "") -> MeshArrays:
    """:func:`_sphere` as :class:`MeshArrays`: the same vertices and faces (trimesh's
    ``creation.icosphere``, which the table cache keeps: :func:`icosphere_arrays`)."""
    radius = _positive(radius, "sphere parameter 'radius'", where)
    s = _integer(subdivisions, "sphere parameter 'subdivisions'", 0, 8, where)
    vertices, faces = icosphere_arrays(s, radius)
    v = np.asarray(vertices, dtype=np.float64)
    return MeshArrays(vertices, faces,
                      {SURFACE_NORMALS: v / np.linalg.norm(v, axis=1, keepdims=True)})


CACHED_SUBDIVISIONS = 4
"""Finest icosphere :func:`icosphere_arrays` keeps in the table cache."""


def icosphere_arrays(subdivisions: int, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) float64 and faces (F, 3) int64 of ``trimesh.creation.icosphere``, as
    trimesh computes them, through the on-disk table cache (:mod:`spectra.table_cache`; the
    entry is keyed by trimesh's version too), so that a warm render of spheres does not
    import trimesh. Only up to :data:`CACHED_SUBDIVISIONS` (2562 vertices): finer spheres
    are megabytes, and trimesh's import is small beside building them. Fresh copies."""
    from spectra.table_cache import cached

    def compute():
        tm = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
        return (np.array(tm.vertices, dtype=np.float64), np.array(tm.faces, dtype=np.int64))

    if subdivisions > CACHED_SUBDIVISIONS:
        return compute()
    vertices, faces = cached("trimesh icosphere",
                             (trimesh_version(), subdivisions, float(radius)), compute)
    return vertices.copy(), faces.copy()


@functools.lru_cache(maxsize=1)
def trimesh_version() -> str:
    """trimesh's installed version, from its distribution metadata (without importing it),
    read once a process: each read parses the metadata file (2 ms; the demo's six spheres
    asked six times)."""
    from importlib import metadata

    return metadata.version("trimesh")


def _box(*, extents=(2.0, 2.0, 2.0), where: str = "") -> trimesh.Trimesh:
    """Axis-aligned box centred at the origin, 8 vertices and 12 faces.

    Args:
        extents: side lengths [x, y, z] in world units (default [2, 2, 2]); one number
            makes a cube.
    """
    what = "box parameter 'extents'"
    if isinstance(extents, numbers.Real) and not isinstance(extents, bool):
        extents = (extents,) * 3
    _triple(extents, what, where)
    sides = [_positive(e, f"{what}[{i}]", where) for i, e in enumerate(extents)]
    tm = trimesh.creation.box(extents=sides)
    # each side is a quad: the two triangles sharing its outward axis
    axis = np.rint(tm.face_normals).astype(np.int64) @ np.array([1, 2, 3])  # ±1, ±2, ±3
    tm.face_attributes[POLYGONS] = np.unique(axis, return_inverse=True)[1].astype(np.int64)
    return tm


def _cylinder(*, radius=1.0, height=2.0, sections=32, where: str = "") -> trimesh.Trimesh:
    """Closed cylinder centred at the origin with its axis along y.

    Args:
        radius: world units (default 1.0).
        height: world units along y (default 2.0).
        sections: segments around the axis, 3..4096 (default 32); ``2 * sections + 2``
            vertices and ``4 * sections`` faces (trimesh's layout).
    """
    radius = _positive(radius, "cylinder parameter 'radius'", where)
    height = _positive(height, "cylinder parameter 'height'", where)
    n = _integer(sections, "cylinder parameter 'sections'", 3, 4096, where)
    tm = trimesh.creation.cylinder(radius=radius, height=height, sections=n)
    tm.apply_transform(_Z_TO_Y)  # trimesh builds it along z
    # trimesh's layout, 4 faces a section: a bottom-cap triangle, the side quad's two, a
    # top-cap triangle; each cap is one (planar) polygon, each side quad another
    k = np.arange(n, dtype=np.int64)
    polygons = np.empty(4 * n, dtype=np.int64)
    polygons[0::4], polygons[1::4], polygons[2::4], polygons[3::4] = 0, 2 + k, 2 + k, 1
    tm.face_attributes[POLYGONS] = polygons
    return tm


def _torus(
    *, major_radius=1.0, minor_radius=0.3, major_sections=48, minor_sections=24, where: str = ""
) -> trimesh.Trimesh:
    """Ring torus centred at the origin, lying in the x-z plane (axis along y).

    Args:
        major_radius: distance from the centre to the middle of the tube, world units
            (default 1.0).
        minor_radius: tube radius, world units, smaller than major_radius (default 0.3).
        major_sections: segments around the axis, 3..4096 (default 48).
        minor_sections: segments around the tube, 3..4096 (default 24); the mesh has
            ``major * minor`` vertices and twice as many faces.
    """
    big = _positive(major_radius, "torus parameter 'major_radius'", where)
    small = _positive(minor_radius, "torus parameter 'minor_radius'", where)
    if small >= big:
        # the tube would pass through the axis and the surface intersect itself
        raise _fail(
            where,
            f"torus parameter 'minor_radius' must be smaller than 'major_radius' ({big!r}), "
            f"found {minor_radius!r}",
        )
    nu = _integer(major_sections, "torus parameter 'major_sections'", 3, 4096, where)
    nv = _integer(minor_sections, "torus parameter 'minor_sections'", 3, 4096, where)
    tm = trimesh.creation.torus(big, small, major_sections=nu, minor_sections=nv)
    tm.apply_transform(_Z_TO_Y)  # trimesh lays it in the x-y plane
    # the surface normal points away from the nearest point of the tube's centre circle
    v = np.asarray(tm.vertices, dtype=np.float64)
    ring = np.column_stack([v[:, 0], np.zeros(len(v)), v[:, 2]])
    d = v - ring / np.linalg.norm(ring, axis=1, keepdims=True) * big
    tm.vertex_attributes[SURFACE_NORMALS] = d / np.linalg.norm(d, axis=1, keepdims=True)
    # trimesh's layout: faces 2k and 2k + 1 are one quad (a planar isosceles trapezoid)
    tm.face_attributes[POLYGONS] = np.arange(len(tm.faces), dtype=np.int64) // 2
    return tm


def _corrugated(*, amplitude=0.1, period=0.5, periods=4, segments=2, width=2.0,
                where: str = "") -> trimesh.Trimesh:
    """Corrugated sheet y = amplitude · cos(2π x / period), running along x over ``periods``
    periods centred at the origin, ``width`` deep along z, front side towards +y (the
    lecture's "unrepresentative vertex normals": docs/shading.md, "Interpolation problems").

    Args:
        amplitude: half the ridge-to-valley height, world units (default 0.1; 0 is flat).
        period: ridge-to-ridge distance, world units (default 0.5).
        periods: whole periods, 1..1024 (default 4); the sheet is ``periods · period`` long.
        segments: quads per period along x, 1..256 (default 2: every vertex on a ridge or in
            a valley, so the mesh is a zigzag whose averaged vertex normals all point up,
            angle-weighted or not: the quads' diagonals alternate, so each inner vertex has
            as many faces on either side);
            ``(periods · segments + 1) · 2`` vertices and twice as many faces as quads.
        width: extent along z, world units (default 2.0), one quad deep.
    """
    amplitude = as_number(amplitude, _at(where, "corrugated parameter 'amplitude'"), minimum=0.0)
    period = _positive(period, "corrugated parameter 'period'", where)
    periods = _integer(periods, "corrugated parameter 'periods'", 1, 1024, where)
    segments = _integer(segments, "corrugated parameter 'segments'", 1, 256, where)
    width = _positive(width, "corrugated parameter 'width'", where)
    n = periods * segments
    k = np.arange(n + 1)
    # the phase 2πk/segments is exact at the quarter turns (ridges and valleys of cos)
    phase = 2.0 * np.pi * k / segments
    x = (k / segments - periods / 2.0) * period
    y = amplitude * np.cos(phase + np.pi * periods)
    slope = -amplitude * 2.0 * np.pi / period * np.sin(phase + np.pi * periods)
    if segments % 2 == 0:  # every vertex on a ridge or in a valley: cos is ±1, sin exactly 0
        on_extremum = (k % (segments // 2)) == 0
        y[on_extremum] = amplitude * np.where((k[on_extremum] // (segments // 2) + periods) % 2 == 0,
                                              1.0, -1.0)
        slope[on_extremum] = 0.0
    vertices = np.concatenate([np.column_stack([x, y, np.full(n + 1, -width / 2)]),
                               np.column_stack([x, y, np.full(n + 1, width / 2)])])
    a = np.arange(n)  # back row (z < 0) at a, front row at a + n + 1
    b, d = a + 1, a + n + 1
    c = d + 1
    # diagonals alternate (b-d, then a-c), so that every inner vertex has as many faces on
    # its left as on its right: even the plain average of face normals is symmetric there
    even = (a % 2 == 0)[:, None]
    first = np.where(even, np.column_stack([a, d, b]), np.column_stack([a, d, c]))
    second = np.where(even, np.column_stack([b, d, c]), np.column_stack([a, c, b]))
    faces = np.concatenate([first, second])
    tm = trimesh.Trimesh(vertices, faces, process=False)
    tm.face_attributes[POLYGONS] = np.tile(np.arange(n, dtype=np.int64), 2)  # quad i
    normal = np.column_stack([-slope, np.ones(n + 1), np.zeros(n + 1)])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    tm.vertex_attributes[SURFACE_NORMALS] = np.concatenate([normal, normal])
    return tm


#: Primitive name -> builder. Builders take their parameters as keyword arguments (defaults
#: and units in each builder's docstring) plus ``where`` for error messages, and return a
#: new ``trimesh.Trimesh`` in object space. "icosphere" is an alias of "sphere".
PRIMITIVES: dict[str, Callable[..., trimesh.Trimesh]] = {
    "plane": _plane,
    "sphere": _sphere,
    "icosphere": _sphere,
    "box": _box,
    "cylinder": _cylinder,
    "torus": _torus,
    "corrugated": _corrugated,
}


def _cylinder_surface(tm: trimesh.Trimesh) -> trimesh.Trimesh:
    """The cylinder with its rims split (side and caps get vertices of their own, joined again
    by :data:`WELD` for closedness), the side's normals radial, the caps' along the axis;
    faces, face attributes and UVs follow."""
    v = np.asarray(tm.vertices, dtype=np.float64)
    f = np.asarray(tm.faces, dtype=np.int64)
    cap = np.abs(np.asarray(tm.face_normals, dtype=np.float64)[:, 1]) > 0.5
    used_side, used_cap = np.unique(f[~cap]), np.unique(f[cap])
    side_index = np.full(len(v), -1, dtype=np.int64)
    side_index[used_side] = np.arange(len(used_side))
    cap_index = np.full(len(v), -1, dtype=np.int64)
    cap_index[used_cap] = len(used_side) + np.arange(len(used_cap))
    source = np.concatenate([used_side, used_cap])  # new vertex -> old vertex
    faces = np.where(cap[:, None], cap_index[f], side_index[f])
    out = trimesh.Trimesh(v[source], faces, process=False)
    for key, value in tm.face_attributes.items():
        out.face_attributes[key] = value
    for key, value in tm.vertex_attributes.items():
        if key != WELD:
            out.vertex_attributes[key] = np.asarray(value)[source]
    weld = tm.vertex_attributes.get(WELD)
    out.vertex_attributes[WELD] = (source if weld is None else np.asarray(weld, np.int64)[source])
    radial = np.column_stack([v[used_side, 0], np.zeros(len(used_side)), v[used_side, 2]])
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    axial = np.column_stack([np.zeros(len(used_cap)), np.sign(v[used_cap, 1]),
                             np.zeros(len(used_cap))])
    out.vertex_attributes[SURFACE_NORMALS] = np.concatenate([radial, axial])
    return out


#: Primitives with a smooth surface definition -> a function that returns the primitive's mesh
#: with its exact normals (:data:`SURFACE_NORMALS`): most builders keep them already; the
#: cylinder's vertices are split along its rims, which are edges of the surface. The box has
#: an edge at every vertex and is not here.
SURFACES: dict[str, Callable[[trimesh.Trimesh], trimesh.Trimesh]] = {
    "plane": lambda tm: tm,  # these builders keep them
    "sphere": lambda tm: tm,
    "icosphere": lambda tm: tm,
    "torus": lambda tm: tm,
    "corrugated": lambda tm: tm,
    "cylinder": _cylinder_surface,
}


def surface_mesh(name: str, tm: trimesh.Trimesh, *, where: str = "") -> trimesh.Trimesh:
    """The primitive ``name``'s mesh ``tm`` (from :func:`make_primitive`) with the exact
    normals of its surface definition in ``vertex_attributes[SURFACE_NORMALS]``, for
    ``normals = "surface"``; SceneError for a mesh without one (the box, mesh files)."""
    add = SURFACES.get(name)
    if add is None:
        raise _fail(where, f"normals = 'surface' needs a primitive with a smooth surface "
                           f"definition ({_names(SURFACES)}); '{name}' has none (the box has an "
                           "edge at every vertex, mesh files keep their own normals: use 'file'); "
                           "expected normals = 'angle', 'average' or 'file'")
    return add(tm)


def make_primitive(name: str, params: Mapping | None = None, *, where: str = "",
                   uvs: bool = False) -> trimesh.Trimesh:
    """Build the primitive ``name`` with ``params`` (a mapping of its optional parameters).

    See the builders in :data:`PRIMITIVES` for the parameters, their defaults and units.
    The plane always has UVs; ``uvs=True`` gives the others theirs too (:func:`primitive_uvs`),
    splitting vertices along the UV seams (so the vertex counts in the builders' docstrings
    grow; the surface, its normals and its faces do not change).
    Raises SceneError for an unknown name or parameter (with the closest known one
    suggested), a wrong type, or a non-positive size.
    """
    if not isinstance(name, str):
        raise _fail(where, f"primitive name must be a string, found {name!r}")
    builder = PRIMITIVES.get(name)
    if builder is None:
        raise _fail(
            where,
            f"unknown primitive '{name}'; expected one of {_names(PRIMITIVES)}"
            + _suggestion(name, PRIMITIVES),
        )
    if params is None:
        params = {}
    if not isinstance(params, Mapping):
        raise _fail(where, f"{name} parameters must be a table of name = value, found {params!r}")
    known = [p for p in inspect.signature(builder).parameters if p != "where"]
    for key in params:
        if key not in known:
            raise _fail(
                where,
                f"unknown {name} parameter '{key}'; expected one of {_names(known)}"
                + _suggestion(str(key), known),
            )
    tm = builder(**params, where=where)
    return primitive_uvs(tm, name) if uvs and UVS not in tm.vertex_attributes else tm


#: Primitives that :func:`primitive_arrays` builds without trimesh.
_ARRAY_BUILDERS: dict[str, Callable[..., MeshArrays]] = {
    "plane": _plane_arrays,
    "sphere": _sphere_arrays,
    "icosphere": _sphere_arrays,
}


def primitive_arrays(name: str, params: Mapping | None = None, *,
                     where: str = "") -> MeshArrays | trimesh.Trimesh:
    """:func:`make_primitive` without UVs, as :class:`MeshArrays` (no trimesh) for the plane
    and the sphere, and as a ``trimesh.Trimesh`` for the others; for :func:`build_mesh`,
    which gives the same :class:`Mesh` for either. Same checks and errors."""
    builder = _ARRAY_BUILDERS.get(name) if isinstance(name, str) else None
    if builder is None or not isinstance(params, Mapping | None):
        return make_primitive(name, params, where=where)
    known = [p for p in inspect.signature(builder).parameters if p != "where"]
    if any(key not in known for key in (params or {})):
        return make_primitive(name, params, where=where)  # its error message
    return builder(**(params or {}), where=where)


def _around(points: np.ndarray) -> np.ndarray:
    """u = 0.5 + atan2(x, z) / 2π of (..., 3) points: 0.5 at +z, growing towards +x; the seam
    (u = 0 | 1) is the half-plane x = 0, z < 0."""
    return 0.5 + np.arctan2(points[..., 0], points[..., 2]) / (2.0 * np.pi)


def _unwrap(u: np.ndarray, undefined: np.ndarray | None = None) -> np.ndarray:
    """Per-face corner coordinates (F, 3) of a periodic coordinate of period 1 made
    continuous within each face (corners below the face's largest by more than 0.5 move up
    by 1); ``undefined`` (F, 3) bool corners (a pole) take the mean of the face's others."""
    u = u.copy()
    if undefined is not None:
        u[undefined] = np.nan
    top = np.nanmax(u, axis=1, keepdims=True)
    u = np.where(top - u > 0.5, u + 1.0, u)
    u = np.where(np.nanmin(u, axis=1, keepdims=True) >= 1.0, u - 1.0, u)  # a corner on u = 1
    if undefined is not None and undefined.any():
        fill = np.nanmean(np.where(undefined, np.nan, u), axis=1, keepdims=True)
        u = np.where(undefined, np.broadcast_to(fill, u.shape), u)
    return u


def _box_uvs(corners: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Each side of a box shows the whole image upright, seen from outside: u to the right,
    v up (+y for the four walls; the top's up is −z, the bottom's +z)."""
    lo, hi = corners.reshape(-1, 3).min(axis=0), corners.reshape(-1, 3).max(axis=0)
    unit = (corners - lo) / np.where(hi > lo, hi - lo, 1.0)
    n = np.rint(normals).astype(int)
    uv = np.zeros(corners.shape[:2] + (2,))
    for axis in range(3):
        for sign in (1, -1):
            side = n[:, axis] == sign
            if axis == 1:  # top and bottom: right is +x, up is -z (top) or +z (bottom)
                right, up = unit[side][..., 0], (1 - unit[side][..., 2]) if sign > 0 else unit[side][..., 2]
            else:  # walls: up +y, right = up × n
                right_axis = 2 if axis == 0 else 0
                flip = (sign > 0) == (axis == 0)
                r = unit[side][..., right_axis]
                right, up = (1 - r) if flip else r, unit[side][..., 1]
            uv[side, :, 0], uv[side, :, 1] = right, up
    return uv


def primitive_uvs(tm: trimesh.Trimesh, name: str) -> trimesh.Trimesh:
    """``tm`` (a primitive from :func:`make_primitive`) with its default UVs, vertices split
    where a vertex needs several (:data:`WELD` records whose copy each is).

    * sphere: u = 0.5 + atan2(x, z) / 2π (longitude; 0.5 at +z, the seam at −z), v = 0.5 +
      asin(y / r) / π (latitude, 0 at the bottom pole); a pole's corners take the mean u of
      their face.
    * box: every side shows the whole image, upright seen from outside (:func:`_box_uvs`).
    * cylinder: the side as the sphere's u, v = (y − y_min) / height; each cap the disc
      inscribed in the image, seen from outside (top: u = (x / r + 1) / 2, v = (1 − z / r) / 2,
      like the plane; bottom: v = (1 + z / r) / 2).
    * torus: u as the sphere's (around the axis), v = 0.5 + ψ / 2π around the tube, ψ the
      angle from the outer equator towards +y.
    """
    faces = np.asarray(tm.faces, dtype=np.int64)
    corners = np.asarray(tm.vertices, dtype=np.float64)[faces]
    if name == "box":
        uv = _box_uvs(corners, np.asarray(tm.face_normals))
    else:
        ring = np.hypot(corners[..., 0], corners[..., 2])
        pole = ring <= 1e-12 * max(float(np.abs(corners).max()), 1e-300)
        u = _unwrap(_around(corners), pole)
        if name in ("sphere", "icosphere"):
            radius = np.linalg.norm(corners, axis=-1)
            v = 0.5 + np.arcsin(np.clip(corners[..., 1] / radius, -1.0, 1.0)) / np.pi
        elif name == "cylinder":
            y = corners[..., 1]
            v = (y - y.min()) / (y.max() - y.min())
            cap = np.abs(np.asarray(tm.face_normals)[:, 1]) > 0.5
            r = ring.max()
            top = cap & (np.asarray(tm.face_normals)[:, 1] > 0)
            u = np.where(cap[:, None], (corners[..., 0] / r + 1) / 2, u)
            v = np.where(cap[:, None], np.where(top[:, None], 1 - corners[..., 2] / r,
                                                1 + corners[..., 2] / r) / 2, v)
        else:  # torus
            major = np.mean(ring)
            v = _unwrap(0.5 + np.arctan2(corners[..., 1], ring - major) / (2.0 * np.pi))
        uv = np.stack([u, v], axis=-1)
    return _split_corners(tm, faces, uv)


def _split_corners(tm: trimesh.Trimesh, faces: np.ndarray, corner_uv: np.ndarray) -> trimesh.Trimesh:
    """A copy of ``tm`` with one vertex per distinct (vertex, UV) pair of the corners
    ``corner_uv`` (F, 3, 2): faces in the same order, vertices in the old order with the
    copies next to their originals, :data:`WELD` the old index of each."""
    keys = np.column_stack([faces.ravel().astype(np.float64), corner_uv.reshape(-1, 2)])
    unique, inverse = np.unique(keys, axis=0, return_inverse=True)
    weld = unique[:, 0].astype(np.int64)
    out = trimesh.Trimesh(np.asarray(tm.vertices)[weld], inverse.reshape(-1, 3), process=False)
    out.vertex_attributes[UVS] = np.ascontiguousarray(unique[:, 1:])
    out.vertex_attributes[WELD] = weld
    for key, value in tm.face_attributes.items():
        out.face_attributes[key] = value
    for key, value in tm.vertex_attributes.items():  # surface normals: each copy its original's
        if key not in (UVS, WELD):
            out.vertex_attributes[key] = np.asarray(value)[weld]
    return out


# ------------------------------------------------------------------------------ mesh files


def _normals_read_from_file(tm: trimesh.Trimesh) -> np.ndarray | None:
    """The vertex normals a trimesh loader found in the file, or None.

    Loaders pass file normals to the Trimesh constructor, which puts them in the cache;
    without them the cache has no "vertex_normals" until something asks for (and so
    computes) them. This is only reliable straight after loading, which is why
    load_mesh_file copies them to the FILE_NORMALS vertex attribute at once.
    """
    if "vertex_normals" not in tm._cache:
        return None
    normals = np.array(tm._cache["vertex_normals"], dtype=np.float64)
    return normals if normals.shape == tm.vertices.shape else None


def _describe(loaded) -> str:
    if isinstance(loaded, trimesh.Scene):
        kinds = sorted({type(g).__name__ for g in loaded.geometry.values()})
        return f"a scene with {len(loaded.geometry)} geometries ({', '.join(kinds) or 'none'})"
    n = len(getattr(loaded, "vertices", ()))
    return f"a {type(loaded).__name__} with {n} vertices and no faces"


def load_mesh_file(
    path: str | os.PathLike, *, process: bool = True, where: str = "",
    relative_to: str | os.PathLike | None = None,
) -> trimesh.Trimesh:
    """Read a triangle mesh from an OBJ, PLY, STL, GLB or glTF file (object space).

    Args:
        path: the file; the format follows the extension (case-insensitive).
        process: True (trimesh's default) merges duplicate vertices, keeping apart vertices
            whose file normals differ (hard edges stay hard). False keeps the file's vertices
            and faces as the loader reads them. Degenerate (zero-area) faces are kept either
            way (trimesh 5 does not drop them; after merging, one may name a vertex twice)
            and get zero face normals in :func:`build_mesh`.
        where: prefix for error messages.
        relative_to: the folder a relative path written in a scene file was joined to (the
            scene file's folder), or None; a missing file's message names it, since a path
            taken from the current folder is the usual mistake.

    A GLB/glTF scene with several geometries is flattened into one Trimesh with the
    scene-graph transforms applied (an instanced geometry appears once per node; a node
    that mirrors reverses its faces' winding, as glTF renderers do). Materials are not read
    here (:mod:`engine.assets` reads them per part).

    Texture coordinates (OBJ ``vt``, PLY, glTF ``TEXCOORD_0``; v = 0 at the image's bottom
    row) are kept in ``tm.vertex_attributes[UVS]`` when every geometry has them. The
    polygons of an OBJ or PLY file with faces of more than three vertices are kept in
    ``tm.face_attributes[POLYGONS]``: trimesh cuts each into a fan of triangles, which are
    matched back to their file polygon by their corner positions
    (:func:`engine.mesh_files.match_polygons`).

    Vertex normals present in the file are kept in ``tm.vertex_attributes[FILE_NORMALS]``
    (and in ``tm.vertex_normals``); :func:`build_mesh` uses them with ``normals="file"``.
    A flattened scene has file normals only if every geometry in it has them.

    Raises SceneError naming the path for a missing, empty, unreadable or unsupported file,
    for a file with NaN or Inf vertex coordinates (checked on the vertices as the file lists
    them, before trimesh's processing, which would drop them and their faces silently) and
    for a file without triangles.
    """
    parts, name, ext = load_mesh_parts(path, process=process, where=where, relative_to=relative_to)
    return assemble_parts(parts, name, file_polygons(name, ext), where)


def load_mesh_parts(
    path: str | os.PathLike, *, process: bool = True, where: str = "",
    relative_to: str | os.PathLike | None = None,
) -> tuple[list[tuple[np.ndarray | None, trimesh.Trimesh]], str, str]:
    """The geometries of a mesh file as trimesh reads them: ``(matrix, Trimesh)`` per
    geometry with faces (matrix: a glTF node's object-to-file (4, 4) transform, None for
    formats without a scene graph), the file name and its lower-case extension. Checks and
    errors as :func:`load_mesh_file`, which joins the parts (:func:`assemble_parts`)."""
    try:
        name = os.fsdecode(os.fspath(path))
    except TypeError:
        raise _fail(where, f"mesh file path must be a string or path, found {path!r}") from None
    ext = os.path.splitext(name)[1].lower()
    if ext not in MESH_FILE_EXTENSIONS:
        raise _fail(
            where,
            f"unsupported mesh file extension '{ext or '(none)'}' in '{name}'; "
            f"expected one of {', '.join(MESH_FILE_EXTENSIONS)}",
        )
    if not os.path.exists(name):
        hint = ""
        if relative_to is not None:
            hint = ("; relative paths are taken from the scene file's folder "
                    f"{os.path.abspath(os.fspath(relative_to))}")
        raise _fail(where, f"mesh file not found: '{os.path.abspath(name)}'{hint}")
    if not os.path.isfile(name):
        raise _fail(where, f"mesh file '{name}' is not a regular file")
    if os.path.getsize(name) == 0:
        raise _fail(where, f"mesh file '{name}' is empty; expected {ext[1:].upper()} data")

    fmt = ext[1:].upper()
    source = name
    if ext == ".obj":
        raw = Path(name).read_bytes()
        try:
            raw.decode("utf-8")
        except UnicodeDecodeError:
            # trimesh would need the optional charset_normalizer to guess the encoding; OBJ
            # syntax is ASCII, so Latin-1 (which accepts any byte) keeps every number intact
            source = io.BytesIO(raw.decode("latin-1").encode("utf-8"))
    try:
        loaded = trimesh.load(
            source,
            file_type=ext[1:],
            resolver=trimesh.resolvers.FilePathResolver(name),  # for .mtl, .bin, textures
            # never process while loading: trimesh's processing silently drops vertices with
            # NaN or Inf coordinates (and the faces using them), so the file's vertices are
            # checked first and the geometries processed afterwards (_process)
            process=False,
        )
    except ImportError as exc:
        raise _fail(
            where,
            f"cannot read mesh file '{name}' as {fmt}: it is neither a binary {fmt} file nor "
            f"UTF-8 text (trimesh needs the optional module '{exc.name}' for other encodings)",
        ) from exc
    except Exception as exc:  # loaders raise anything from ValueError to IndexError
        detail = f"{type(exc).__name__}: {exc}"
        raise _fail(where, f"cannot read mesh file '{name}' as {fmt} ({detail[:200]})") from exc

    _check_finite(loaded, name, where)
    if process:
        _process(loaded)
    if isinstance(loaded, trimesh.Trimesh):
        parts = [(None, loaded)]
    elif isinstance(loaded, trimesh.Scene):
        parts = []
        for node in loaded.graph.nodes_geometry:
            matrix, geometry_name = loaded.graph[node]
            parts.append((np.asarray(matrix, dtype=np.float64), loaded.geometry.get(geometry_name)))
    else:
        parts = []
    parts = [(m, g) for m, g in parts if isinstance(g, trimesh.Trimesh) and len(g.faces) > 0]
    if not parts:
        raise _fail(where, f"mesh file '{name}' contains no triangles (found {_describe(loaded)})")
    return parts, name, ext


def assemble_parts(parts: list[tuple[np.ndarray | None, trimesh.Trimesh]], name: str,
                   polygons: tuple[np.ndarray, list[list[int]]] | None = None,
                   where: str = "") -> trimesh.Trimesh:
    """One Trimesh of ``parts`` (:func:`load_mesh_parts`), transforms applied, with the file
    normals and UVs kept as :func:`load_mesh_file` describes, and the file's ``polygons``
    (:func:`engine.mesh_files.file_polygons`: positions and vertex lists, or None) matched
    to its triangles."""
    if len(parts) == 1 and parts[0][0] is None:
        tm = parts[0][1]
        normals = _normals_read_from_file(tm)
    else:
        tm, normals = _flatten(parts)
    if not np.isfinite(tm.vertices).all():
        raise _fail(where, f"mesh file '{name}' has non-finite (NaN or Inf) vertex coordinates")
    if normals is not None:
        tm.vertex_attributes[FILE_NORMALS] = normals
    uvs = _file_uvs([g for _, g in parts])
    if uvs is not None:
        tm.vertex_attributes[UVS] = uvs
    if polygons is not None:
        tm.face_attributes[POLYGONS] = match_polygons(tm.vertices, tm.faces, *polygons)
    return tm


def _uvs_read_from_file(tm: trimesh.Trimesh) -> np.ndarray | None:
    """The (V, 2) texture coordinates a loader found (trimesh keeps them in a
    TextureVisuals, with v = 0 at the image's bottom row for every format), or None."""
    uv = getattr(tm.visual, "uv", None) if tm.visual.kind == "texture" else None
    if uv is None:
        return None
    uv = np.asarray(uv, dtype=np.float64)
    return uv if uv.shape == (len(tm.vertices), 2) else None


def _file_uvs(geometries: list[trimesh.Trimesh]) -> np.ndarray | None:
    """The UVs of the geometries concatenated (in :func:`_flatten`'s order), or None unless
    every geometry has them."""
    uvs = [_uvs_read_from_file(g) for g in geometries]
    if not uvs or any(u is None for u in uvs):
        return None
    return np.concatenate(uvs)


def _geometries(loaded) -> list[tuple[str | None, trimesh.Trimesh]]:
    """(name, mesh) of every Trimesh a loader returned (name None for a single mesh)."""
    if isinstance(loaded, trimesh.Trimesh):
        return [(None, loaded)]
    if isinstance(loaded, trimesh.Scene):
        return [(k, g) for k, g in loaded.geometry.items() if isinstance(g, trimesh.Trimesh)]
    return []


def _check_finite(loaded, name: str, where: str) -> None:
    """SceneError naming the file, how many vertex coordinates are NaN or Inf and the first
    vertex that has one (0-based, in the order the file lists them), before any processing
    (which would drop those vertices and their faces without a word)."""
    for geometry, tm in _geometries(loaded):
        v = np.asarray(tm.vertices, dtype=np.float64).reshape(-1, 3)
        bad = ~np.isfinite(v)
        count = int(np.count_nonzero(bad))
        if count:
            k = int(np.argmax(bad.any(axis=1)))
            part = f" (geometry '{geometry}')" if geometry is not None else ""
            raise _fail(
                where,
                f"mesh file '{name}'{part} has {count} non-finite (NaN or Inf) vertex "
                f"coordinate{'s' * (count != 1)} in {int(np.count_nonzero(bad.any(axis=1)))} of "
                f"{len(v)} vertices, first at vertex index {k} (0-based; "
                f"{', '.join(f'{c:g}' for c in v[k])}); expected finite numbers",
            )


def _process(loaded) -> None:
    """What ``trimesh.load(..., process=True)`` does to each geometry: merge duplicate
    vertices (keeping apart those whose file normals differ); after _check_finite there are
    no NaN or Inf values left for it to remove."""
    for _, tm in _geometries(loaded):
        tm.process()


def _flatten(parts) -> tuple[trimesh.Trimesh, np.ndarray | None]:
    """Concatenate (matrix, Trimesh) scene parts into one mesh, with file normals if all
    parts have them (trimesh's Scene.to_geometry drops file normals, hence this)."""
    vertices, faces, normals = [], [], []
    offset = 0
    for matrix, g in parts:
        v = np.asarray(g.vertices, dtype=np.float64)
        f = np.asarray(g.faces, dtype=np.int64)
        n = _normals_read_from_file(g)
        if matrix is not None:
            linear = matrix[:3, :3]
            v = v @ linear.T + matrix[:3, 3]
            if np.linalg.det(linear) < 0:
                f = f[:, [0, 2, 1]]
            if n is not None:
                n = _unit_rows(n @ _normal_matrix(linear).T)
        vertices.append(v)
        faces.append(f + offset)
        normals.append(n)
        offset += len(v)
    tm = trimesh.Trimesh(np.concatenate(vertices), np.concatenate(faces), process=False)
    if any(n is None for n in normals):
        return tm, None
    return tm, np.concatenate(normals)


# ------------------------------------------------------------------------------ transforms


def _cos_sin(degrees: float) -> tuple[float, float]:
    # Exact values for quarter turns keep rotated axis-aligned geometry exactly aligned
    # (a plane turned by 90 degrees stays exactly flat, its normal exactly an axis).
    quarter = {0.0: (1.0, 0.0), 90.0: (0.0, 1.0), 180.0: (-1.0, 0.0), 270.0: (0.0, -1.0)}
    r = degrees % 360.0
    if r in quarter:
        return quarter[r]
    return math.cos(math.radians(degrees)), math.sin(math.radians(degrees))


def transform_matrix(
    translate=(0, 0, 0), rotate=(0, 0, 0), scale=1.0, *, where: str = ""
) -> np.ndarray:
    """Object-to-world matrix M = T @ Rz @ Ry @ Rx @ S, shape (4, 4) float64.

    Applied to column vectors ``M @ [x, y, z, 1]``: scale first, then rotate about the world
    x axis, then y, then z, then translate.

    Args:
        translate: [x, y, z] in world units.
        rotate: [rx, ry, rz] in degrees, right-handed (counter-clockwise looking down the
            axis towards the origin): rotate=[0, 0, 90] takes +x to +y.
        scale: a number or [sx, sy, sz]; non-zero, negative values mirror.
    """
    t = _triple(translate, "translate", where)
    rx, ry, rz = _triple(rotate, "rotate", where)
    if isinstance(scale, numbers.Real) and not isinstance(scale, bool):
        s = (_real(scale, "scale", where),) * 3
    else:
        s = _triple(scale, "scale", where)
    if any(x == 0 for x in s):
        raise _fail(where, f"scale must be non-zero (zero flattens the mesh), found {scale!r}")

    c, si = _cos_sin(rx)
    mx = np.array([[1, 0, 0], [0, c, -si], [0, si, c]])
    c, si = _cos_sin(ry)
    my = np.array([[c, 0, si], [0, 1, 0], [-si, 0, c]])
    c, si = _cos_sin(rz)
    mz = np.array([[c, -si, 0], [si, c, 0], [0, 0, 1]])
    m = np.eye(4)
    m[:3, :3] = mz @ my @ mx @ np.diag(s)
    m[:3, 3] = t
    return m


def _normal_matrix(linear: np.ndarray) -> np.ndarray:
    """A positive multiple of inv(linear).T, computed as the cofactor matrix (stable, no
    division); normals are renormalised afterwards so the factor |det| does not matter."""
    cof = np.cross(linear[[1, 2, 0]], linear[[2, 0, 1]])  # rows: r1 x r2, r2 x r0, r0 x r1
    return cof * np.sign(np.dot(linear[0], cof[0]))


# --------------------------------------------------------------------------------- normals


# numpy reductions over a length-3 last axis are slow; these are elementwise instead.
def _absmax3(a: np.ndarray) -> np.ndarray:
    return np.maximum(np.maximum(np.abs(a[..., 0]), np.abs(a[..., 1])), np.abs(a[..., 2]))


def _norm3(a: np.ndarray) -> np.ndarray:
    return np.sqrt(a[..., 0] ** 2 + a[..., 1] ** 2 + a[..., 2] ** 2)


def _unit_rows(v: np.ndarray, zero: np.ndarray | None = None) -> np.ndarray:
    """Normalise rows; all-zero rows (and rows flagged in ``zero``) become exactly 0.

    Dividing by the largest component first keeps tiny and huge vectors from under- or
    overflowing in the squared norm.
    """
    big = _absmax3(v)
    ok = big > 0
    if zero is not None:
        ok &= ~zero
    out = np.zeros_like(v, dtype=np.float64)
    w = v[ok] / big[ok, None]
    out[ok] = w / _norm3(w)[:, None]
    return out


def _face_geometry(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit face normals from the winding (0 for zero-area faces) and (F, 3) corner angles."""
    tri = vertices[faces]
    # edges leaving each corner k: to the next and to the previous corner
    nxt = np.roll(tri, -1, axis=1) - tri
    prv = np.roll(tri, 1, axis=1) - tri
    cross, sin_part, lengths = _corner_products(nxt, prv)
    dot = nxt[..., 0] * prv[..., 0] + nxt[..., 1] * prv[..., 1] + nxt[..., 2] * prv[..., 2]
    angles = np.arctan2(sin_part, dot)  # no NaN: atan2(0, 0) = 0
    flat = sin_part[:, 0] <= _COLLINEAR * lengths[:, 0]
    normals = _unit_rows(cross[:, 0], zero=flat)
    angles[flat] = 0.0
    return normals, angles


def _face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """:func:`_face_geometry`'s unit face normals (the same bits) without the angles: corner
    0's products only, a third of the work on a mesh of 300k faces."""
    tri = vertices[faces]
    cross, sin_part, lengths = _corner_products(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    return _unit_rows(cross, zero=sin_part <= _COLLINEAR * lengths)


def _corner_products(nxt: np.ndarray, prv: np.ndarray):
    """For a corner's edges to the next and the previous corner (…, 3), scaled in place to
    unit max-norm (angles and directions do not change, products cannot overflow or
    underflow): their cross product, its length and the product of the edges' lengths."""
    for e in (nxt, prv):
        m = _absmax3(e)[..., None]
        np.divide(e, m, out=e, where=m > 0)
    cross = cross_rows(nxt, prv)  # a face's corners give one direction
    return cross, _norm3(cross), _norm3(nxt) * _norm3(prv)


def _vertex_normals(
    n_vertices: int, faces: np.ndarray, face_normals: np.ndarray, weights: np.ndarray
) -> np.ndarray:
    """Normalised sum of face normals weighted per corner ((F, 3) weights); exactly 0 where
    they cancel up to rounding or no face uses the vertex."""
    used = _absmax3(face_normals) > 0  # zero-area faces carry no direction
    w = weights * used[:, None]
    idx = faces.ravel()
    total = np.bincount(idx, weights=w.ravel(), minlength=n_vertices)
    summed = np.column_stack(
        [
            np.bincount(idx, weights=(w * face_normals[:, None, c]).ravel(), minlength=n_vertices)
            for c in range(3)
        ]
    )
    cancelled = _norm3(summed) <= _CANCEL * total
    return _unit_rows(summed, zero=cancelled)


def is_closed_solid(vertices: np.ndarray, faces: np.ndarray) -> bool:
    """Whether the faces bound a solid with outward normals: every directed edge a→b occurs
    exactly once and its reverse b→a occurs too (closed, consistently wound, each edge
    shared by two faces), and the signed volume Σ v0·(v1 × v2)/6 is positive
    (counter-clockwise fronts face outwards). A ray from outside then always meets a front
    face first, whichever way the surface is cut into triangles. (A self-intersecting
    surface can pass both tests; one whose parts are turned inside out is not a solid, and
    its back faces may show where they poke out; this engine does not test for that.)"""
    if len(faces) < 4:
        return False
    n = np.int64(len(vertices))
    a = faces.ravel()
    b = faces[:, [1, 2, 0]].ravel()
    keys = np.sort(a * n + b)
    if np.any(keys[1:] == keys[:-1]):
        return False  # an edge used twice in one direction: not a consistently wound 2-manifold
    if not np.array_equal(keys, np.sort(b * n + a)):
        return False  # an edge without its reverse: a boundary
    tri = vertices[faces]
    volume = float(np.einsum("ij,ij->i", tri[:, 0], cross_rows(tri[:, 1], tri[:, 2])).sum()) / 6.0
    return volume > 0.0


def is_convex_solid(vertices: np.ndarray, faces: np.ndarray, face_normals: np.ndarray) -> bool:
    """Whether a closed solid (:func:`is_closed_solid`) is convex (:attr:`Mesh.convex`)."""
    n = np.int64(len(vertices))
    nf = len(faces)
    a = faces.ravel()
    b = faces[:, [1, 2, 0]].ravel()
    opposite = faces[:, [2, 0, 1]].ravel()
    owner = np.repeat(np.arange(nf), 3)
    keys = a * n + b
    order = np.argsort(keys)
    rev = np.searchsorted(keys[order], b * n + a)
    if np.any(rev >= keys.size) or np.any(keys[order][np.minimum(rev, keys.size - 1)] != b * n + a):
        return False
    other = order[rev]  # the directed edge b→a of the neighbouring face
    size = float(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0)))
    far = vertices[opposite[other]] - vertices[a]
    if np.any(np.einsum("ij,ij->i", far, face_normals[owner]) > 1e-9 * size):
        return False
    try:
        from scipy.spatial import ConvexHull

        hull = float(ConvexHull(vertices).volume)
    except Exception:  # degenerate (flat) point sets have no hull volume
        return False
    tri = vertices[faces]
    volume = float(np.einsum("ij,ij->i", tri[:, 0], cross_rows(tri[:, 1], tri[:, 2])).sum()) / 6.0
    return abs(hull - volume) <= 1e-6 * hull


def build_mesh(
    tm: trimesh.Trimesh,
    *,
    matrix: np.ndarray | None = None,
    normals: str = "angle",
    where: str = "",
) -> Mesh:
    """Place ``tm`` in the world with ``matrix`` and compute its normals.

    Args:
        tm: mesh in object space (from :func:`make_primitive` or :func:`load_mesh_file`).
        matrix: (4, 4) affine object-to-world matrix (see :func:`transform_matrix`);
            None is the identity. Points map as ``M @ [x, y, z, 1]``; normals map with the
            inverse transpose of the linear part and are renormalised, so they stay
            perpendicular to the surface under non-uniform scale. A mirror (negative
            determinant) reverses every face's winding (keeping its first corner), so
            fronts stay counter-clockwise and the face normals of a closed mesh outward.
        normals: how vertex normals are made:

            * ``"angle"`` (default): each face's unit normal weighted by the face's angle at
              the vertex (Thürrner & Wüthrich 1998; the rule of trimesh's
              ``Trimesh.vertex_normals``). Default because the result depends on the
              surface, not on how it was cut into triangles (a box corner gets the
              diagonal however its sides are split), and it is what most DCC tools do.
            * ``"average"``: the textbook rule, the plain unweighted mean of the unit normals
              of the faces using the vertex.
            * ``"file"``: the normals stored in the mesh file (see :func:`load_mesh_file`);
              SceneError if there are none (primitives have none).
            * ``"surface"``: the exact normals of a primitive's surface definition (put there
              by :func:`surface_mesh`); SceneError if there are none.

            "angle" and "average" are computed from the faces, in object space, and carried
            to the world like file normals (as a vertex shader would), ignoring any normals
            from the file. Zero-area faces contribute nothing.
        where: prefix for error messages.

    ``tm.vertex_attributes[UVS]`` and ``tm.face_attributes[POLYGONS]``, where present, become
    :attr:`Mesh.uvs` and :attr:`Mesh.polygons` (unchanged by the matrix; a mirror keeps each
    face in its polygon).

    Returns:
        a :class:`Mesh` of fresh, writable, C-contiguous arrays.
    """
    if normals not in NORMAL_MODES:
        raise _fail(
            where,
            f"unknown normals mode {normals!r}; expected one of {_names(NORMAL_MODES)}"
            + _suggestion(str(normals), NORMAL_MODES),
        )
    if not isinstance(tm, MeshArrays) and not isinstance(tm, trimesh.Trimesh):
        raise _fail(where, f"expected a trimesh.Trimesh, found {type(tm).__name__}")
    vertices = np.array(tm.vertices, dtype=np.float64).reshape(-1, 3)
    faces = np.array(tm.faces, dtype=np.int64).reshape(-1, 3)
    if len(faces) == 0:
        raise _fail(where, "mesh has no triangles; expected at least one face")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise _fail(where, f"mesh faces index vertices outside 0..{len(vertices) - 1}")
    if not np.isfinite(vertices).all():
        raise _fail(where, "mesh has non-finite (NaN or Inf) vertex coordinates")

    if normals == "file":
        vn = tm.vertex_attributes.get(FILE_NORMALS)
        if vn is None:
            raise _fail(
                where,
                "normals = 'file' but the mesh has no vertex normals from a file (primitives "
                "and files without normals have none); expected normals = 'angle' or 'average'",
            )
        vn = np.asarray(vn, dtype=np.float64)
        if vn.shape != vertices.shape or not np.isfinite(vn).all():
            raise _fail(
                where,
                f"file vertex normals have shape {vn.shape} or non-finite values; expected "
                f"{vertices.shape} finite values (was the mesh changed after loading?)",
            )
        vn = _unit_rows(vn)
    elif normals == "surface":
        vn = tm.vertex_attributes.get(SURFACE_NORMALS)
        if vn is None or np.shape(vn) != vertices.shape:
            raise _fail(where, "normals = 'surface' but the mesh has no normals from a surface "
                               "definition (engine.meshes.surface_mesh adds them to primitives); "
                               "expected normals = 'angle' or 'average'")
        vn = _unit_rows(np.asarray(vn, dtype=np.float64))
    else:
        # split copies (WELD) get their original's normal: the seams of a primitive's UVs
        # leave the shading smooth
        weld = tm.vertex_attributes.get(WELD)
        shared = faces if weld is None else np.asarray(weld, dtype=np.int64)[faces]
        n_shared = len(vertices) if weld is None else int(np.max(weld)) + 1
        fn, angles = _face_geometry(vertices, faces)
        weights = angles if normals == "angle" else np.ones_like(angles)
        vn = _vertex_normals(n_shared, shared, fn, weights)
        if weld is not None:
            vn = vn[np.asarray(weld, dtype=np.int64)]

    if matrix is not None:
        try:
            m = np.array(matrix, dtype=np.float64)
        except (TypeError, ValueError):
            raise _fail(where, f"matrix must be a 4x4 array of numbers, found {matrix!r}") from None
        if m.shape != (4, 4) or not np.isfinite(m).all():
            raise _fail(where, f"matrix must be a finite 4x4 array, found shape {m.shape}")
        if not np.array_equal(m[3], [0.0, 0.0, 0.0, 1.0]):
            raise _fail(where, f"matrix must be affine (last row 0 0 0 1), found last row {m[3]}")
        linear = m[:3, :3]
        det = float(np.linalg.det(linear))
        if det == 0 or not math.isfinite(det):
            raise _fail(where, f"matrix is singular or its scale overflows (determinant {det:g}); "
                               "expected a non-zero, finite scale")
        vertices = vertices @ linear.T + m[:3, 3]
        vn = _unit_rows(vn @ _normal_matrix(linear).T)
        if det < 0:
            faces = faces[:, [0, 2, 1]]

    face_normals = _face_normals(vertices, faces)
    uvs, polygons = _uvs(tm, where), _polygons(tm, where)
    if not all(np.isfinite(a).all() for a in (vertices, vn, face_normals)):
        raise _fail(where, "transformed vertex coordinates overflow; expected finite values")
    return Mesh(
        vertices=np.ascontiguousarray(vertices),
        faces=np.ascontiguousarray(faces),
        vertex_normals=np.ascontiguousarray(vn),
        face_normals=np.ascontiguousarray(face_normals),
        closed=_is_closed(tm, vertices, faces),
        uvs=uvs,
        polygons=polygons,
    )


def _is_closed(tm: trimesh.Trimesh, vertices: np.ndarray, faces: np.ndarray) -> bool:
    """:func:`is_closed_solid` of the mesh with split copies (:data:`WELD`) joined again."""
    weld = tm.vertex_attributes.get(WELD)
    if weld is None:
        return is_closed_solid(vertices, faces)
    weld = np.asarray(weld, dtype=np.int64)
    joined = np.zeros((int(weld.max()) + 1, 3))
    joined[weld] = vertices
    return is_closed_solid(joined, weld[faces])


def _uvs(tm: trimesh.Trimesh, where: str) -> np.ndarray | None:
    """The (V, 2) float64 UVs kept in ``tm.vertex_attributes[UVS]``, or None."""
    uv = tm.vertex_attributes.get(UVS)
    if uv is None:
        return None
    uv = np.array(uv, dtype=np.float64)
    if uv.shape != (len(tm.vertices), 2) or not np.isfinite(uv).all():
        raise _fail(where, f"mesh texture coordinates have shape {uv.shape} or non-finite values; "
                           f"expected ({len(tm.vertices)}, 2) finite values")
    return np.ascontiguousarray(uv)


def _polygons(tm: trimesh.Trimesh, where: str) -> np.ndarray | None:
    """The (F,) int64 polygon ids kept in ``tm.face_attributes[POLYGONS]``, renumbered
    0..P-1 in order of first use, or None (also when every triangle is its own polygon)."""
    ids = tm.face_attributes.get(POLYGONS)
    if ids is None:
        return None
    ids = np.asarray(ids)
    if ids.shape != (len(tm.faces),) or not np.issubdtype(ids.dtype, np.integer):
        raise _fail(where, f"mesh polygon ids have shape {ids.shape} and type {ids.dtype}; "
                           f"expected ({len(tm.faces)},) integers")
    _, first, inverse = np.unique(ids, return_index=True, return_inverse=True)
    if first.size == ids.size:
        return None
    rank = np.empty(first.size, dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(first.size)
    return np.ascontiguousarray(rank[inverse.ravel()])
