"""The lecture's "generic problems" of interpolated shading, each reproducible: a scene that
shows it, the switch that makes it appear, the remedy the engine uses, and the numbers
measured on the renders (docs/shading.md, "Interpolation problems").

One function per problem; each renders small images and returns a :class:`Problem`: named
images (uint8 sRGB, ``result.display_image()``), a caption stating the claim, and the
measured numbers (a dict of name → float or table rows). The scenes are built in Python
(the T-junction's also ships as ``data/scenes/lecture/t_junction.toml``), so that each
number is measured on exactly what is shown.

    silhouette()            a coarse sphere's outline stays polygonal under every shading
    perspective()           affine (screen-space) against perspective-correct interpolation
    orientation()           scanline Gouraud changes as a quad turns on screen; barycentric not
    t_junction()            a vertex on a neighbour's edge: a shading jump, and a crack
    corrugated()            averaged normals of a zigzag all point up: it renders flat
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..meshes import Mesh, build_mesh, make_primitive, surface_mesh
from ..rendering import render
from ..scene import Scene, SceneObject, scene_from_dict

ANGLES = (0, 15, 30, 45, 60, 75, 90)
"""Rotations of the quad on screen, degrees (:func:`orientation`)."""


@dataclass
class Problem:
    """One problem as shown: ``images`` name → (H, W, 3) uint8; ``caption`` the claim;
    ``numbers`` what was measured (floats, or lists of table rows)."""

    name: str
    caption: str
    images: dict[str, np.ndarray] = field(default_factory=dict)
    numbers: dict = field(default_factory=dict)


def white_scene(width: int, height: int, camera: dict, lights: list[dict], **render_keys) -> Scene:
    """A scene without objects: spectral N = 16, the camera and lights given (scene-file
    tables), one material "white" (kd = 1, no ambient), ``[render]`` keys added."""
    return scene_from_dict({
        "render": {"width": width, "height": height, "samples": 16, **render_keys},
        "camera": camera, "light": lights,
        "material": {"white": {"kd": 1.0, "ka": 0.0}},
    })


def with_mesh(scene: Scene, mesh: Mesh, shading: str) -> Scene:
    """``scene`` with ``mesh`` added as an object of material "white" and ``shading``."""
    scene.objects.append(SceneObject(mesh=mesh, material="white", shading=shading))
    return scene


def _pixel_world(scene: Scene, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """World x, y of every pixel centre of an orthographic camera looking down −z with up +y
    (the only camera the measurements below map back to the world)."""
    h = scene.camera.height
    w = h * width / height
    x = ((np.arange(width) + 0.5) / width - 0.5) * w + scene.camera.eye[0]
    y = (0.5 - (np.arange(height) + 0.5) / height) * h + scene.camera.eye[1]
    return np.meshgrid(x, y)


# ------------------------------------------------------------------------- 1. silhouettes


def silhouette(subdivisions=(0, 1, 3), size: int = 96) -> Problem:
    """A coarse icosphere under flat, Gouraud and Phong shading: the covered pixels are the
    same under all three (shading interpolates inside triangles and cannot move an edge);
    the outline is the polygon's, not the sphere's circle. Numbers per subdivision level:
    pixels that differ from the true disc, and the outline's largest inward gap in pixels
    (the sagitta of the silhouette's edges); the remedy is more triangles."""
    camera = {"projection": "orthographic", "eye": [0, 0, 5], "target": [0, 0, 0], "height": 2.4}
    light = [{"type": "directional", "direction": [-0.5, -0.6, -1.0], "intensity": 0.9}]
    images, rows = {}, []
    for s in subdivisions:
        masks = {}
        for shading in ("flat", "gouraud", "phong"):
            scene = white_scene(size, size, camera, light)
            mesh = build_mesh(make_primitive("sphere", {"subdivisions": s}))
            result = render(with_mesh(scene, mesh, shading))
            masks[shading] = result.mask
            images[f"subdivisions {s}, {shading}"] = result.display_image()
        x, y = _pixel_world(scene, size, size)
        r = np.hypot(x, y)
        disc = r <= 1.0
        mask = masks["phong"]
        pixel = 2.4 / size
        gap = float(((1.0 - r[disc & ~mask]).max(initial=0.0)) / pixel)
        rows.append({"subdivisions": s, "faces": int(mesh.faces.shape[0]),
                     "same_mask": bool(all(np.array_equal(m, mask) for m in masks.values())),
                     "pixels_off_disc": int(np.count_nonzero(disc != mask)),
                     "max_gap_px": round(gap, 2)})
    return Problem("silhouette", "A polygonal mesh's outline is polygonal under any shading: "
                   "flat, Gouraud and Phong cover the same pixels; only more triangles bring "
                   "the outline to the sphere's circle.", images, {"rows": rows})


# ------------------------------------------------------------------ 2. perspective distortion


def checker_plane(n: int = 4, size: float = 2.0) -> Mesh:
    """A square n × n grid of quads on the ground (y = 0) whose vertices alternate between a
    bright and a dark Gouraud value under a light from straight above: normals up (N·L = 1)
    and tilted by 75° (N·L = cos 75°) in a checkerboard of vertices."""
    t = np.linspace(-size / 2, size / 2, n + 1)
    x, z = np.meshgrid(t, t, indexing="xy")
    vertices = np.column_stack([x.ravel(), np.zeros(x.size), z.ravel()])
    i, k = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="xy")
    dark = ((i + k) % 2 == 1).ravel()
    tilt = np.radians(np.where(dark, 75.0, 0.0))
    normals = np.column_stack([np.sin(tilt), np.cos(tilt), np.zeros(x.size)])
    qi, qk = np.meshgrid(np.arange(n), np.arange(n), indexing="xy")
    a = (qk * (n + 1) + qi).ravel()
    b, d = a + 1, a + n + 1
    c = d + 1
    faces = np.concatenate([np.column_stack([a, d, b]), np.column_stack([b, d, c])])
    quad = np.concatenate([np.arange(n * n), np.arange(n * n)])
    return Mesh(vertices, faces.astype(np.int64), normals,
                np.tile([0.0, 1.0, 0.0], (faces.shape[0], 1)), polygons=quad.astype(np.int64))


PERSPECTIVE_CAMERA = {"eye": [0.0, 0.9, 2.0], "target": [0.0, 0.0, -0.3], "fov": 60.0}
SUN = [{"type": "directional", "direction": [0.0, -1.0, 0.0], "intensity": 1.0}]


def checker_texture_scene(folder, size: int, mode: str, texels: int = 8) -> Scene:
    """The plane primitive (2 triangles, its default UVs) under a ``texels``² red and blue
    checker texture (nearest filtering, written to ``folder/checker.png``), lit by ambient
    light alone, seen by :data:`PERSPECTIVE_CAMERA` with ``interpolation = mode``."""
    from pathlib import Path

    from ..output.png import write_png

    path = Path(folder) / "checker.png"
    if not path.exists():
        odd = (np.add.outer(np.arange(texels), np.arange(texels)) % 2).astype(bool)
        write_png(path, np.where(odd[..., None], [200, 30, 30], [30, 30, 200]).astype(np.uint8))
    return scene_from_dict({
        "render": {"width": size, "height": size, "samples": 16, "interpolation": mode},
        "camera": PERSPECTIVE_CAMERA, "ambient": {"intensity": 1.0},
        "material": {"checker": {"kd": {"texture": "checker.png", "filter": "nearest"}}},
        "object": [{"mesh": "plane", "material": "checker", "shading": "phong"}]},
        base_dir=folder)


def perspective(size: int = 128) -> Problem:
    """A Gouraud checker plane tilted away from the camera, rendered with ``interpolation =
    "perspective"`` (the default: attributes/w and 1/w interpolated, then divided) and
    ``"affine"`` (screen-space linear, as early hardware did), and the plane primitive with a
    checker texture both ways. Affine breaks the Gouraud pattern at each quad's diagonal and
    bends the texture's straight rows of texels (early consoles' texture warping); numbers:
    the largest and the mean |ΔY| between the two Gouraud renders over the plane, and the
    fraction of the textured plane's pixels that show another texel colour."""
    import tempfile

    images, ys = {}, {}
    for mode in ("perspective", "affine"):
        scene = white_scene(size, size, PERSPECTIVE_CAMERA, SUN, interpolation=mode)
        result = render(with_mesh(scene, checker_plane(2), "gouraud"))
        images[f"Gouraud, {mode}"] = result.display_image()
        ys[mode] = result.xyz[..., 1].astype(np.float64)
        mask = result.mask
    delta = np.abs(ys["affine"] - ys["perspective"])
    images["Gouraud |ΔY| × 5"] = (np.clip(5 * delta, 0, 1)[..., None] * 255).round().astype(np.uint8).repeat(3, -1)
    red = {}
    with tempfile.TemporaryDirectory() as folder:
        for mode in ("perspective", "affine"):
            result = render(checker_texture_scene(folder, size, mode))
            images[f"texture, {mode}"] = result.display_image()
            red[mode] = result.rgb[..., 0] > result.rgb[..., 2]
            plane = result.mask
    diff = delta[mask]
    return Problem("perspective", "Interpolating in screen space (affine) instead of "
                   "perspective-correctly bends the pattern of a plane seen at a slant, and "
                   "its texture; the engine interpolates perspective-correctly by default.",
                   images, {"max_dY": float(diff.max()), "mean_dY": float(diff.mean()),
                            "pixels": int(mask.sum()),
                            "texel_changed": float(np.mean(red["affine"][plane]
                                                           != red["perspective"][plane]))})


# -------------------------------------------------------------- 3. orientation dependence


QUAD_TILT = (0.0, 80.0, 30.0, 80.0)
"""Tilt of the quad's vertex normals, degrees: its Gouraud values are cos(tilt) under a light
along the view (:func:`rotated_quad`)."""


def rotated_quad(theta: float) -> Mesh:
    """The square [−1, 1]² in the z = 0 plane turned by ``theta`` degrees about z, as one
    polygon (two triangles sharing the diagonal 0–2); vertex k's normal is tilted by
    QUAD_TILT[k] (in the xz plane of the quad's own frame), so its value is cos(tilt)."""
    t = np.radians(theta)
    c, s = np.cos(t), np.sin(t)
    uv = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float)
    xy = np.column_stack([c * uv[:, 0] - s * uv[:, 1], s * uv[:, 0] + c * uv[:, 1]])
    tilt = np.radians(QUAD_TILT)
    normals = np.column_stack([np.sin(tilt), np.zeros(4), np.cos(tilt)])
    faces = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64)
    return Mesh(np.column_stack([xy, np.zeros(4)]), faces, normals,
                np.tile([0.0, 0.0, 1.0], (2, 1)), polygons=np.array([0, 0], dtype=np.int64))


def quad_reference(u: np.ndarray, v: np.ndarray, rule: str) -> np.ndarray:
    """The value at quad coordinates (u, v) ∈ [0, 1]² (u along edge 0→1, v along 0→3) of the
    barycentric rule (linear over the triangles 0-1-2 and 0-2-3: depends only on the
    triangulation) or of the scanline rule on the unturned quad (bilinear)."""
    y0, y1, y2, y3 = np.cos(np.radians(QUAD_TILT))
    if rule == "scanline":
        return (1 - u) * (1 - v) * y0 + u * (1 - v) * y1 + u * v * y2 + (1 - u) * v * y3
    lower = v <= u  # triangle 0-1-2: b1 = u − v, b2 = v
    return np.where(lower, (1 - u) * y0 + (u - v) * y1 + v * y2,
                    (1 - v) * y0 + (v - u) * y3 + u * y2)


def orientation(angles=ANGLES, size: int = 96) -> Problem:
    """The quad of :func:`rotated_quad` turned on screen, Gouraud-shaded by the triangles'
    barycentrics (the default) and by scanlines (``gouraud = "scanline"``). Each render is
    mapped back to the quad's own coordinates and compared with the unturned quad's rule:
    the barycentric image only turns (|ΔY| at rounding), the scanline one changes (largest
    at 45°; at 0° and 90° the scanlines run along the quad's edges again)."""
    camera = {"projection": "orthographic", "eye": [0, 0, 5], "target": [0, 0, 0], "height": 3.0}
    light = [{"type": "directional", "direction": [0, 0, -1], "intensity": 1.0}]
    images, rows = {}, []
    for theta in angles:
        row = {"angle": theta}
        for rule in ("barycentric", "scanline"):
            scene = with_mesh(white_scene(size, size, camera, light, gouraud=rule), rotated_quad(theta),
                          "gouraud")
            result = render(scene)
            x, y = _pixel_world(scene, size, size)
            t = np.radians(theta)
            qu = np.cos(t) * x + np.sin(t) * y  # back into the quad's frame
            qv = -np.sin(t) * x + np.cos(t) * y
            u, v = np.clip((qu + 1) / 2, 0, 1), np.clip((qv + 1) / 2, 0, 1)
            m = result.mask
            err = np.abs(result.xyz[..., 1][m] - quad_reference(u[m], v[m], rule))
            row[f"{rule}_max_dY"] = float(err.max())
            if theta in (0, 45):
                images[f"{rule} {theta}°"] = result.display_image()
        rows.append(row)
    return Problem("orientation", "Scanline Gouraud (values along the polygon's edges, then "
                   "across each scanline) changes as the same quad turns on screen; the "
                   "default, barycentric per triangle, depends only on the triangulation.",
                   images, {"rows": rows})


# ------------------------------------------------------------------------- 4. T-junctions


def t_mesh_vertices(edge_y: float = -1.0 / 64) -> np.ndarray:
    """The T-junction's vertices (5, 3), the long edge P–Q at height ``edge_y``: P, Q, the apex
    C above, the T vertex M on P–Q (its midpoint), the apex D below."""
    return np.array([[-1.0, edge_y, 0.0], [1.0, edge_y, 0.0], [0.0, 0.9, 0.0],
                     [0.0, edge_y, 0.0], [0.0, -0.9, 0.0]])


def edge_height(size: int) -> float:
    """The world height of the centre line of pixel row size // 2 under :data:`T_CAMERA`
    (2 world units tall): y = 1 − 2·(size // 2 + 0.5) / size (−1/64 at 64 pixels, 0 at odd
    sizes), so that the edge P–Q runs through a row of pixel centres."""
    return 1.0 - 2.0 * (size // 2 + 0.5) / size


T_MESH_VERTICES = t_mesh_vertices()
"""At 64 pixels the edge lies on row 32's centres (data/meshes/t_junction.obj)."""
T_MESH_FACES = np.array([[0, 1, 2], [0, 4, 3], [3, 4, 1]], dtype=np.int64)
"""Triangle P-Q-C above the edge; P-M-D and M-Q-D below it, sharing M, which P-Q-C lacks."""


def t_junction_mesh(offset: float = 0.0, fix: bool = False, vertices: np.ndarray = T_MESH_VERTICES):
    """The T-junction as a trimesh (object space, z = 0, fronts towards +z), the T vertex M
    moved by ``offset`` world units along y (negative: below the edge, away from the triangle
    that lacks it); with ``fix`` its edge split (:func:`engine.tjunctions.fix_t_junctions`)."""
    import trimesh

    from ..tjunctions import fix_t_junctions

    v = np.array(vertices, dtype=np.float64)
    v[3, 1] += offset
    tm = trimesh.Trimesh(v, T_MESH_FACES, process=False)
    return fix_t_junctions(tm, tolerance=1e-6) if fix else tm


T_CAMERA = {"projection": "orthographic", "eye": [0, 0, 5], "target": [0, 0, 0], "height": 2.0}
T_LIGHT = [{"type": "point", "position": [0.0, 0.0, 1.0], "attenuation": [0.0, 0.0, 1.0],
            "intensity": 1.0}]
"""A point light 1 above M with 1/d² falloff: the Gouraud values at P and Q (0.354) are far
below M's (1), so interpolating along P–Q (above the edge) and through M (below it) differ."""


def t_junction(size: int = 64, offsets=(0.0, -1e-9, 1e-9)) -> Problem:
    """The T-junction mesh (:data:`T_MESH_FACES`) Gouraud-shaded. Numbers: the shading jump
    |ΔY| between the pixel rows just above and below the edge at M, against the jump of the
    vertex values |Y_M − (Y_P + Y_Q)/2|; the pixels no triangle covers (a crack) with M
    exactly on the edge and 1e-9 below or above it (the top-left rule leaves the row on the
    edge to the triangles below, whose edge then misses it); and both after the fix."""
    images, numbers = {}, {}
    row = col = size // 2  # the edge's pixel row, and M's column
    vertices = t_mesh_vertices(edge_height(size))
    for fix in (False, True):
        tag = "fixed" if fix else "T-junction"
        for offset in offsets:
            mesh = build_mesh(t_junction_mesh(offset, fix, vertices))
            scene = with_mesh(white_scene(size, size, T_CAMERA, T_LIGHT), mesh, "gouraud")
            result = render(scene)
            hole = _crack_pixels(result.mask, scene, size, vertices)
            numbers[f"{tag} crack pixels (offset {offset:g})"] = int(hole)
            if offset == 0.0:
                y = result.xyz[..., 1].astype(np.float64)
                numbers[f"{tag} dY at M"] = float(abs(y[row - 1, col] - y[row + 1, col]))
                images[tag] = result.display_image()
            elif offset < 0:
                images[f"{tag}, M {offset:g} below"] = result.display_image()
    numbers["vertex jump |Y_M - (Y_P+Y_Q)/2|"] = float(abs(_point_y(vertices[3]) - 0.5 * (
        _point_y(vertices[0]) + _point_y(vertices[1]))))
    numbers["row pixels"] = size
    return Problem("t_junction", "A vertex on a neighbour's edge that the neighbour does not "
                   "share: the shading jumps across the edge, and a vertex a rounding error "
                   "off the edge leaves a crack; splitting the edge at the vertex "
                   "(fix_t_junctions = true) removes both.", images, numbers)


def _point_y(p: np.ndarray) -> float:
    """Y of the white diffuser (normal +z) at p under :data:`T_LIGHT`: I · N·L · min(1/d², 1)."""
    light = np.asarray(T_LIGHT[0]["position"])
    d = light - p
    dist = float(np.linalg.norm(d))
    return T_LIGHT[0]["intensity"] * max(d[2] / dist, 0.0) * min(1.0 / dist**2, 1.0)


def _crack_pixels(mask: np.ndarray, scene: Scene, size: int, vertices: np.ndarray) -> int:
    """Uncovered pixels whose centre lies strictly inside the outline P-C-Q-D of the mesh."""
    x, y = _pixel_world(scene, size, size)
    outline = vertices[[0, 2, 1, 4], :2]
    inside = np.ones_like(mask)
    for k in range(4):
        a, b = outline[k], outline[(k + 1) % 4]
        inside &= (b[0] - a[0]) * (y - a[1]) - (b[1] - a[1]) * (x - a[0]) < -1e-9
    return int(np.count_nonzero(inside & ~mask))


# ---------------------------------------------------------------- 5. unrepresentative normals


CORRUGATED_CAMERA = {"eye": [0.0, 2.2, 2.6], "target": [0.0, 0.0, 0.0], "fov": 40.0}
GRAZING = [{"type": "directional", "direction": [-1.0, -0.5, 0.0], "intensity": 1.0,
            "shadows": False}]
"""Light from the side, across the ridges (without shadows: the ridges would shadow the
valleys and hide what the normals do)."""


def corrugated(size: int = 128) -> Problem:
    """The corrugated sheet sampled only at its ridges and valleys (``segments = 2``): every
    inner vertex's averaged normal points straight up, with the plain average and with angle
    weighting, and its exact surface normal does too, so Gouraud and Phong render it as flat
    as a plane while flat shading shows the facets. Sampled finer (``segments = 8``) the
    surface normals are exact and show the corrugation. Numbers: the largest angle between an
    inner vertex normal and +y, and the spread of Y (max − min) over the middle of the sheet."""
    images, numbers = {}, {}
    cases = [("flat", 2, "angle", "flat"), ("average", 2, "average", "gouraud"),
             ("angle", 2, "angle", "gouraud"), ("surface", 2, "surface", "phong"),
             ("surface, segments 8", 8, "surface", "phong"), ("average, segments 8", 8, "average",
                                                               "phong")]
    for label, segments, normals, shading in cases:
        tm = make_primitive("corrugated", {"segments": segments})
        if normals == "surface":
            tm = surface_mesh("corrugated", tm)
        mesh = build_mesh(tm, normals=normals)
        scene = with_mesh(white_scene(size, size, CORRUGATED_CAMERA, GRAZING), mesh, shading)
        result = render(scene)
        images[label] = result.display_image()
        inner = np.abs(mesh.vertices[:, 0]) < 0.99  # the two end rows have one neighbour face
        up = np.clip(mesh.vertex_normals[inner, 1], -1.0, 1.0)
        numbers[f"{label}: max normal angle from +y (deg)"] = float(np.degrees(np.arccos(up)).max())
        y = result.xyz[..., 1]
        centre = y[size // 3: 2 * size // 3, size // 3: 2 * size // 3]
        cover = result.mask[size // 3: 2 * size // 3, size // 3: 2 * size // 3]
        numbers[f"{label}: Y spread"] = float(np.ptp(centre[cover])) if cover.any() else 0.0
    return Problem("corrugated", "Vertex normals averaged from a zigzag's faces all point the "
                   "same way where the vertices sit on ridges and valleys: Gouraud and Phong "
                   "render it flat; normals from the surface definition are exact, but only "
                   "a mesh that samples the slopes can show them.", images, numbers)


PROBLEMS = (silhouette, perspective, orientation, t_junction, corrugated)
"""Every problem, in the lecture's order."""
