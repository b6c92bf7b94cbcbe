"""Shadows, spot and area lights: accuracy against exact visibility, acne, contact gaps, the
area light's error against K, and the cost of shadows at 1920×1080.

    python benchmarks/shadows.py [--repeats 3] [--only accuracy,acne,contact,cost,area,transmission,build]

Prints Markdown tables:

* accuracy (640×480): the ground pixels wrongly shadowed or lit, outside and inside a 1-pixel
  band along the shadow boundaries, against visibility ray-cast independently in numpy
  (tests/shadow_reference.py) for the scenes of tests/test_shadows.py;
* acne (256×256): shadowed pixels where N·L > 0.05 on icospheres with nothing occluding them;
* contact (640×480): the widest lit gap between a box standing on the plane and its shadow;
* cost (1920×1080, the benchmark scene of render_speed.py with one light of each kind): ms
  per frame with shadows off and on, back-to-back pairs (``render_speed.paired``), and the
  shadow rays a frame traces;
* area: a disk light over a sphere and the plane, error of the ground's Y against a K = 1024
  render (640×480: RMS and largest, relative to the lit Y) and ms per frame at 1920×1080
  against K, with the same scene without shadows;
* transmission (1920×1080, data/scenes/filters.toml): ms per frame against N with the gels
  transmitting (N samples shaded and integrated per pixel, layers, filtered shadow rays) and
  with the gels made opaque (kt = 0: the XYZ-only contraction, 3 channels a pixel), paired;
* build: seconds to build the occluder BVH (what a shadowed scene's first render pays for its
  meshes) against the size of a mesh, with large objects' support bits from their convex
  hulls (the default) and from the branch-and-bound over their trees
  (``visibility.HULL_FACES`` raised past every object), and whether the bits agree.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from engine import render, scene_from_dict  # noqa: E402
from render_speed import benchmark_scene, paired  # noqa: E402


def accuracy_table() -> None:
    import test_shadows as t

    print("\n### Accuracy against exact ray casting (640×480, ground pixels)\n")
    print("| scene | ground pixels | shadowed | 1-px band | wrong outside the band | wrong inside it |")
    print("|---|---:|---:|---:|---:|---:|")
    for name in t.ACCURACY_SCENES:
        wrong, band, n, shadowed, inside = accuracy(t, name, 640, 480)
        print(f"| {name} | {n} | {shadowed} | {band} | {wrong} ({100 * wrong / n:.3f} %) | {inside} |")


def accuracy(t, name, width, height):
    from shadow_reference import boundary_band, camera_rays, ground_points, occluded

    objects, lights = t.ACCURACY_SCENES[name]
    on, shadowed = t.shadow_mask(objects, lights, t.CAMERA, width=width, height=height)
    ground = on.object_id == 0
    cam = t.CAMERA
    points = ground_points(cam["eye"], camera_rays(cam["eye"], cam["target"], cam["up"], cam["fov"],
                                                   width, height))
    s = t.scene(objects, lights, cam)
    tri = np.concatenate([o.mesh.vertices[o.mesh.faces] for o in s.objects[1:]])
    light = lights[0]
    if light["type"] == "directional":
        blocked = occluded(points[ground], tri, -np.asarray(s.lights[0].direction), directional=True)
    else:
        blocked = occluded(points[ground], tri, light["position"])
    reference = np.zeros(ground.shape, bool)
    reference[ground] = blocked
    if light["type"] == "spot":
        axis = np.asarray(s.lights[0].direction)
        to_p = points - np.asarray(light["position"])
        cos = np.einsum("...k,k", to_p / np.linalg.norm(to_p, axis=-1, keepdims=True), axis)
        inside = cos > math.cos(math.radians(light["cone"]))
        reference &= inside
        ground &= inside
    band = boundary_band(reference, ground)
    wrong = int((ground & ~band & (shadowed != reference)).sum())
    in_band = int((band & (shadowed != reference)).sum())
    return wrong, int(band.sum()), int(ground.sum()), int(reference.sum()), in_band


def acne_table() -> None:
    import test_shadows as t
    from engine.camera import camera_frame
    from engine.kernels.raster import rasterize

    print("\n### Shadow acne (256×256, shadowed pixels on a lit sphere with nothing occluding it)\n")
    print("| icosphere | triangles | pixels with N·L > 0.05 | shadowed there | pixels with 0 < N·L ≤ 0.05 | shadowed there |")
    print("|---|---:|---:|---:|---:|---:|")
    W = H = 256
    light = np.array([3.0, 1.0, 2.0])
    cam = {"eye": [0.0, 0.3, 5.0], "target": [0.0, 0.0, 0.0], "up": [0.0, 1.0, 0.0], "fov": 30.0}
    for sub in (1, 2, 3):
        objects = [{"mesh": "sphere", "params": {"radius": 1.0, "subdivisions": sub}, "material": "ball"},
                   dict(t.GROUND, translate=[0.0, -3.0, 0.0])]
        lights = [{"type": "point", "position": light.tolist(), "intensity": 2.0}]
        on, shadowed = t.shadow_mask(objects, lights, cam, width=W, height=H)
        s = t.scene(objects, lights, cam, width=W, height=H)
        mesh = s.objects[0].mesh
        frame = camera_frame(s.camera, W, H)
        face_id, bary, _ = rasterize(frame.to_camera(mesh.vertices), mesh.faces, frame.projection())
        ball = on.object_id == 0
        f = face_id[ball]
        b = np.stack([1 - bary[ball][:, 0] - bary[ball][:, 1], bary[ball][:, 0], bary[ball][:, 1]], axis=1)
        P = np.einsum("pi,pik->pk", b, mesh.vertices[mesh.faces[f]])
        N = np.einsum("pi,pik->pk", b, mesh.vertex_normals[mesh.faces[f]])
        N /= np.linalg.norm(N, axis=1)[:, None]
        L = light - P
        L /= np.linalg.norm(L, axis=1)[:, None]
        ndl = np.einsum("pk,pk->p", N, L)
        sh = shadowed[ball]
        high, low = ndl > 0.05, (ndl > 0) & (ndl <= 0.05)
        print(f"| subdivisions {sub} | {mesh.faces.shape[0]} | {high.sum()} | {(sh & high).sum()} | "
              f"{low.sum()} | {(sh & low).sum()} |")


def contact_table() -> None:
    import test_shadows as t

    print("\n### Contact shadows (640×480, a box standing on the plane, seen from above)\n")
    print("| light elevation | rows measured | widest lit gap (pixels) |")
    print("|---:|---:|---:|")
    for elevation in (35.0, 10.0):
        angle = math.radians(90.0 - elevation)
        objects = [t.GROUND, {"mesh": "box", "params": {"extents": [0.8, 0.5, 0.8]},
                              "translate": [0.013, 0.25, 0.021], "material": "ball"}]
        lights = [{"type": "directional", "direction": [math.sin(angle), -math.cos(angle), 0.0],
                   "intensity": 2.0}]
        on, shadowed = t.shadow_mask(objects, lights, t.top_camera(3.0), width=640, height=480)
        box = on.object_id == 1
        rows = np.flatnonzero(box.any(axis=1))[2:-2]
        gaps = [int(np.argmax(shadowed[i, np.flatnonzero(box[i]).max() + 1:])) for i in rows]
        print(f"| {elevation:g}° | {len(rows)} | {max(gaps)} |")


LIGHT_KINDS = {
    "point": {"type": "point", "position": [-3.0, 4.0, 3.0], "spectrum": "A", "intensity": 0.8,
              "attenuation": [1.0, 0.0, 0.01]},
    "directional": {"type": "directional", "direction": [0.5, -1.0, -0.4], "intensity": 0.8},
    "spot": {"type": "spot", "position": [-3.0, 4.0, 3.0], "direction": [0.5, -0.7, -0.5],
             "cone": 30.0, "falloff": 5.0, "intensity": 0.8},
    "area K=16": {"type": "area", "shape": "rect", "position": [-2.0, 4.0, 2.0],
                  "direction": [0.3, -1.0, -0.3], "size": [1.5, 1.0], "samples": 16, "intensity": 0.8},
}


def cost_table(repeats: int, width: int, height: int) -> None:
    print(f"\n### Cost of shadows per light kind ({width}×{height}, icosphere of 20480 triangles "
          "on a plane, one light, spectral N = 31; ms per frame, medians of back-to-back pairs)\n")
    print("| light | shadows off | shadows on | on / off | shadow rays a frame | ns a ray (2 cores) |")
    print("|---|---:|---:|---:|---:|---:|")
    for kind, light in LIGHT_KINDS.items():
        data = benchmark_scene(5, width, height)
        data["light"] = [light]
        on = scene_from_dict(data)
        # the same objects (mesh for mesh), so that the concatenated meshes and their BVH are
        # kept between the renders of a pair, as in an interactive loop
        off = copy.copy(on)
        off.lights = [dataclasses.replace(x, shadows=False) for x in on.lights]
        times, ratios = paired(lambda: render(off), lambda: render(on), repeats)
        t_off = statistics.median(t / r for t, r in zip(times, ratios))
        t_on = statistics.median(times)
        rays = shadow_rays(on)
        ns = (t_on - t_off) / max(rays, 1) * 1e9
        print(f"| {kind} | {t_off * 1e3:.0f} | {t_on * 1e3:.0f} | {statistics.median(ratios):.2f} | "
              f"{rays:,} | {ns:.0f} |")


def shadow_rays(scene) -> int:
    """Shadow rays a render of ``scene`` traces: lit Phong pixels × light samples (counted from
    a render without shadows: covered pixels where a light entry has a term; the background's
    pixels, lit by the scene's background colour, trace none)."""
    from engine.lights import light_entries

    total = 0
    entries = light_entries(scene)
    for e in range(len(entries)):
        light = scene.lights[int(entries.source[e])]
        one = scene_from_dict_like(scene, light, entries, e)
        r = render(one)
        total += int(((r.xyz[..., 1] > 0) & r.mask).sum())
    return total


def scene_from_dict_like(scene, light, entries, e):
    """A copy of ``scene`` lit only by light entry e, as a point (or spot, directional) light
    without shadows and without ambient light."""
    import copy

    s = copy.copy(scene)
    s.ambient = copy.copy(scene.ambient)
    s.ambient.intensity = 0.0
    one = copy.copy(light)
    if light.type == "area":
        from engine.scene import Light

        one = Light(type="spot", spectrum=light.spectrum, intensity=light.intensity,
                    position=tuple(entries.position[e]), direction=light.direction, cone=90.0,
                    attenuation=light.attenuation)
    one.shadows = False
    s.lights = [one]
    return s


def disk_scene(k, width, height, shadows=True):
    return scene_from_dict({
        "render": {"width": width, "height": height, "samples": 8},
        "camera": {"eye": [0.0, 3.5, 5.0], "target": [0.0, 0.5, 0.0], "fov": 40.0},
        "light": [{"type": "area", "shape": "disk", "position": [0.6, 3.0, 0.4], "direction": [0, -1, 0],
                   "radius": 0.8, "samples": k, "intensity": 3.0, "shadows": shadows}],
        "material": {"g": {"kd": 0.6}, "b": {"kd": 0.7}},
        "object": [{"mesh": "plane", "params": {"size": 12.0, "subdivisions": 4}, "material": "g"},
                   {"mesh": "sphere", "params": {"radius": 0.6, "subdivisions": 4},
                    "translate": [0.0, 0.8, 0.0], "material": "b"}]})


def area_table(repeats: int, width: int, height: int) -> None:
    print("\n### Area light: error against K = 1024 (640×480) and time against K "
          f"({width}×{height})\n")
    ref = render(disk_scene(1024, 640, 480))
    ground = ref.object_id == 0
    y_ref = ref.xyz[..., 1][ground].astype(float)
    lit = float(np.percentile(y_ref, 99))
    penumbra = (y_ref > 0.02 * lit) & (y_ref < 0.98 * render(disk_scene(1024, 640, 480, False)).xyz[..., 1][ground])
    print("| K | RMS error / lit Y | in the penumbra | largest error / lit Y | ms a frame, shadows off | on | on / off |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for k in (1, 4, 16, 64, 256):
        y = render(disk_scene(k, 640, 480)).xyz[..., 1][ground].astype(float)
        err = (y - y_ref) / lit
        timing = "| | |"
        if k <= 64:   # K = 256 at 1080p takes minutes a frame
            big_on, big_off = disk_scene(k, width, height), disk_scene(k, width, height, False)
            n = repeats if k <= 16 else 1
            times, ratios = paired(lambda: render(big_off), lambda: render(big_on), n)
            t_on = statistics.median(times)
            t_off = statistics.median(t / r for t, r in zip(times, ratios))
            timing = f"{t_off * 1e3:.0f} | {t_on * 1e3:.0f} | {statistics.median(ratios):.1f} |"
        print(f"| {k} | {np.sqrt(np.mean(err ** 2)):.4f} | {np.sqrt(np.mean(err[penumbra] ** 2)):.4f} | "
              f"{np.abs(err).max():.3f} | {timing}")


def transmission_table(repeats: int, width: int, height: int) -> None:
    import copy

    from engine import load_scene
    from spectra import resolve_spectrum

    print(f"\n### Transmission: cost against N ({width}×{height}, data/scenes/filters.toml; ms per "
          "frame, medians of back-to-back pairs)\n")
    print("| mode | channels a pixel (gels transmitting) | gels opaque (kt = 0) | gels transmitting | ratio |")
    print("|---|---:|---:|---:|---:|")
    scene = load_scene(ROOT / "data" / "scenes" / "filters.toml")
    opaque = copy.deepcopy(scene)
    for name in ("yellow_gel", "cyan_gel"):
        opaque.materials[name].kt = resolve_spectrum(0.0)
    for label, kw, channels in [("rgb", {"mode": "rgb"}, "3"), ("spectral N = 8", {"samples": 8}, "8 + 3"),
                                ("spectral N = 16", {"samples": 16}, "16 + 3"),
                                ("spectral N = 31", {"samples": 31}, "31 + 3"),
                                ("spectral N = 61", {"samples": 61}, "61 + 3"),
                                ("spectral N = 121", {"samples": 121}, "121 + 3"),
                                ("exact (N = 301)", {"mode": "exact"}, "301 + 3")]:
        kw = dict(kw, width=width, height=height)
        times, ratios = paired(lambda: render(opaque, **kw), lambda: render(scene, **kw), repeats)
        t_on = statistics.median(times)
        t_off = statistics.median(t / r for t, r in zip(times, ratios))
        print(f"| {label} | {channels} | {t_off * 1e3:.0f} | {t_on * 1e3:.0f} | {statistics.median(ratios):.1f} |")


def build_table(repeats: int) -> None:
    import trimesh

    from engine.kernels import visibility

    print("\n### Building the occluder BVH (two-level, per object; seconds, best of "
          f"{repeats}, {visibility.HULL_FACES} faces and more: hull walks)\n")
    print("| objects | faces | support bits from hulls | from the trees | bits agree |")
    print("|---|---:|---:|---:|---|")
    rng = np.random.default_rng(2)
    lumpy = trimesh.creation.icosphere(subdivisions=6)
    lumpy.vertices *= (1.0 + 0.02 * rng.random(len(lumpy.vertices)))[:, None]
    cases = {
        "icosphere, 5 subdivisions, on a plane": [trimesh.creation.icosphere(subdivisions=5)],
        "icosphere, 6, on a plane": [trimesh.creation.icosphere(subdivisions=6)],
        "icosphere, 7, on a plane": [trimesh.creation.icosphere(subdivisions=7)],
        "lumpy icosphere (6) and a torus of 131k faces": [
            lumpy, trimesh.creation.torus(major_radius=1.0, minor_radius=0.3, major_sections=512,
                                          minor_sections=128)],
        "64 icospheres (4) of 5120 faces": [trimesh.creation.icosphere(subdivisions=4) for _ in range(64)],
    }
    default = visibility.HULL_FACES
    for name, meshes in cases.items():
        plane = trimesh.creation.box([40.0, 0.01, 40.0])
        plane.apply_translation([0.0, -1.5, 0.0])
        for k, m in enumerate(meshes):
            m.apply_translation([2.5 * (k % 8), 0.0, 2.5 * (k // 8)])
        parts = meshes + [plane]
        positions = np.concatenate([m.vertices for m in parts])
        offsets = np.cumsum([0] + [len(m.vertices) for m in parts])
        faces = np.concatenate([m.faces + o for m, o in zip(parts, offsets)])
        objects = np.concatenate([np.full(len(m.faces), k) for k, m in enumerate(parts)])
        normals = np.concatenate([m.face_normals for m in parts])
        times, bits = [], []
        for hull_faces in (default, 10 ** 12):
            visibility.HULL_FACES = hull_faces
            best = np.inf
            for _ in range(repeats if hull_faces == default else 1):
                t = time.perf_counter()
                bvh = visibility.build_bvh(positions, faces, face_object=objects, face_normals=normals)
                best = min(best, time.perf_counter() - t)
            times.append(best)
            bits.append(bvh.face_support)
        visibility.HULL_FACES = default
        same = "yes" if np.array_equal(bits[0], bits[1]) else "NO"
        print(f"| {name} | {faces.shape[0]:,} | {times[0]:.2f} | {times[1]:.2f} | {same} |", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--width", type=int, default=1920)
    parser.add_argument("--height", type=int, default=1080)
    parser.add_argument("--only", default="accuracy,acne,contact,cost,area,transmission,build")
    args = parser.parse_args()
    only = set(args.only.split(","))
    t0 = time.perf_counter()
    if "accuracy" in only:
        accuracy_table()
    if "acne" in only:
        acne_table()
    if "contact" in only:
        contact_table()
    if "cost" in only:
        cost_table(args.repeats, args.width, args.height)
    if "area" in only:
        area_table(args.repeats, args.width, args.height)
    if "transmission" in only:
        transmission_table(args.repeats, args.width, args.height)
    if "build" in only:
        build_table(args.repeats)
    print(f"\n({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
