"""The shadow-ray traversal alone: ``visibility.occluded_towards`` on the rays of
render_speed.py's benchmark scene (a 20480-triangle icosphere on a plane, 1920×1080) towards
one light of shadows.py's table, row by row as the per-pixel pass calls it, on one thread.

    python benchmarks/shadow_rays.py [--light point|directional|spot] [--repeats 5]

The rays are made here in numpy, close to the engine's: one per covered pixel whose face
(turned to the camera) faces the light, from the point on the face 1e-7 × the scene's size
off it (no Hanika offset: the ray counts are within a few of the render's). Prints a
Markdown table of CPU ms (the least of ``--repeats`` runs) and ns a ray for all rays and by
class: from the sphere (which skip the sphere's tree), from the ground and lit, from the
ground and blocked (each class traced alone, rows kept).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from engine import scene_from_dict  # noqa: E402
from engine.camera import camera_frame  # noqa: E402
from engine.kernels.raster import rasterize  # noqa: E402
from engine.kernels.visibility import (EPSILON_SCALE, build_bvh, make_occluders,  # noqa: E402
                                       occluded_towards)
from render_speed import benchmark_scene  # noqa: E402
from shadows import LIGHT_KINDS  # noqa: E402

WIDTH, HEIGHT = 1920, 1080


@njit(cache=True)
def trace_rows(occluders, directional, qx, qy, qz, origins, skip, offsets, out):
    """occluded_towards for each row's rays (``offsets`` (rows + 1,)), each row's origins
    copied to a C-contiguous (3, n) array as shadow_factors passes them."""
    for i in range(offsets.shape[0] - 1):
        a, b = offsets[i], offsets[i + 1]
        occluded_towards(occluders, directional, qx, qy, qz, np.ascontiguousarray(origins[:, a:b]),
                         np.ascontiguousarray(skip[a:b]), np.empty(0, np.int64), b - a, out[a:b])


def scene_rays(light: str):
    """(occluders, directional, q, rows): rows a list of (origins (3, n), skip (n,) int64)."""
    data = benchmark_scene(5, WIDTH, HEIGHT)
    data["light"] = [LIGHT_KINDS[light]]
    scene = scene_from_dict(data)
    positions, faces, objects, base = [], [], [], 0
    for k, o in enumerate(scene.objects):
        positions.append(o.mesh.vertices)
        faces.append(o.mesh.faces + base)
        objects.append(np.full(len(o.mesh.faces), k))
        base += len(o.mesh.vertices)
    positions = np.concatenate(positions).astype(float)
    faces = np.concatenate(faces).astype(np.int64)
    objects = np.concatenate(objects)
    tri = positions[faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    bvh = build_bvh(positions, faces, face_object=objects, face_normals=normal)
    eps = EPSILON_SCALE * float(np.linalg.norm(positions.max(0) - positions.min(0)))
    occluders = make_occluders(bvh, faces, epsilon=eps)
    frame = camera_frame(scene.camera, WIDTH, HEIGHT)
    face_id, bary, _ = rasterize(frame.to_camera(positions), faces, frame.projection())
    eye = np.asarray(scene.camera.eye, float)
    source = scene.lights[0]
    directional = source.type == "directional"
    if directional:
        q = -np.asarray(source.direction, float)
        q /= np.linalg.norm(q)
    else:
        q = np.asarray(source.position, float)
    rows = []
    for i in range(HEIGHT):
        j = np.flatnonzero(face_id[i] >= 0)
        f = face_id[i, j]
        b = bary[i, j]
        p = (1 - b[:, 0] - b[:, 1])[:, None] * tri[f, 0] + b[:, :1] * tri[f, 1] + b[:, 1:] * tri[f, 2]
        n = normal[f] * np.sign(np.einsum("ij,ij->i", normal[f], eye - p))[:, None]
        to_light = np.broadcast_to(q, p.shape) if directional else q - p
        lit = np.einsum("ij,ij->i", n, to_light) > 0
        rows.append((np.ascontiguousarray((p[lit] + eps * n[lit]).T), f[lit].astype(np.int64)))
    return occluders, directional, q, objects, rows


def packed(rows):
    offsets = np.zeros(len(rows) + 1, np.int64)
    offsets[1:] = np.cumsum([r[1].shape[0] for r in rows])
    origins = np.ascontiguousarray(np.concatenate([r[0] for r in rows], axis=1))
    return origins, np.concatenate([r[1] for r in rows]), offsets


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--light", default="point", choices=("point", "directional", "spot"))
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    occluders, directional, q, objects, rows = scene_rays(args.light)
    origins, skip, offsets = packed(rows)
    blocked = np.zeros(skip.shape[0], np.bool_)
    trace_rows(occluders, directional, q[0], q[1], q[2], origins, skip, offsets, blocked)
    classes = {"all": rows}
    for name in ("from the sphere", "from the ground, lit", "from the ground, blocked"):
        classes[name] = []
    for i in range(len(rows)):
        a, b = offsets[i], offsets[i + 1]
        sphere = objects[skip[a:b]] == 0
        for name, sel in (("from the sphere", sphere), ("from the ground, lit", ~sphere & ~blocked[a:b]),
                          ("from the ground, blocked", ~sphere & blocked[a:b])):
            classes[name].append((np.ascontiguousarray(origins[:, a:b][:, sel]), skip[a:b][sel]))
    print(f"\n### occluded_towards alone ({args.light} light, {WIDTH}×{HEIGHT} benchmark scene, "
          f"1 thread, CPU ms, least of {args.repeats}; ns a ray)\n")
    print("| rays | count | ms | ns a ray |")
    print("|---|---:|---:|---:|")
    for name, rr in classes.items():
        o, s, off = packed(rr)
        out = np.zeros(s.shape[0], np.bool_)
        times = []
        for _ in range(args.repeats):
            t0 = time.process_time()
            trace_rows(occluders, directional, q[0], q[1], q[2], o, s, off, out)
            times.append(time.process_time() - t0)
        print(f"| {name} | {s.shape[0]:,} | {min(times) * 1e3:.1f} | {min(times) / max(s.shape[0], 1) * 1e9:.0f} |")
    print(f"\n({int(blocked.sum()):,} of the {skip.shape[0]:,} rays blocked)")


if __name__ == "__main__":
    main()
