"""Write easel.obj, easel.mtl and easel_painting.png: a painting on a wooden easel, the demo
of a textured mesh file with its materials (docs/scene-format.md, "Materials from mesh
files").

The easel is made of quads (three legs, a ledge, the canvas's stretcher), so flat shading
shows one colour per side; the canvas's front is one quad textured with a procedural
landscape (sky, sun, hills, a lake), an sRGB-encoded PNG. Units: metres, y up, the painting
faces +z. Render it directly (when engine.textures is installed):

    python data/meshes/make_easel.py
    spectrashade render data/meshes/easel.obj -o easel.png
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

HERE = Path(__file__).parent
WIDTH, HEIGHT = 160, 120  # texels of the painting (4:3, the canvas's shape)


def painting() -> np.ndarray:
    """(HEIGHT, WIDTH, 3) uint8 sRGB: a landscape from smooth functions of the texel centre."""
    y, x = np.mgrid[0:HEIGHT, 0:WIDTH] + 0.5
    u, v = x / WIDTH, 1.0 - y / HEIGHT  # v up, as the UVs
    sky = np.stack([0.35 + 0.4 * v, 0.55 + 0.3 * v, 0.95 * np.ones_like(v)], axis=-1)
    image = sky
    sun = ((u - 0.72) * WIDTH / HEIGHT) ** 2 + (v - 0.78) ** 2 < 0.07 ** 2  # round in texels
    image[sun] = [1.0, 0.85, 0.35]
    hill = v < 0.42 + 0.08 * np.sin(7.0 * u) + 0.05 * np.cos(13.0 * u + 1.0)
    image[hill] = np.stack([0.2 + 0.2 * u, 0.5 - 0.15 * v, 0.15 + 0 * u], axis=-1)[hill]
    lake = (v < 0.22) & ((u - 0.35) ** 2 / 0.09 + (v - 0.1) ** 2 / 0.012 < 1.0)
    image[lake] = [0.15, 0.3, 0.6]
    return np.round(255 * np.clip(image, 0, 1)).astype(np.uint8)


def cuboid(centre, size, tilt_x=0.0, tilt_z=0.0):
    """Corners (8, 3) and the six outward quads (corner indices, counter-clockwise seen from
    outside) of a box of ``size`` turned by tilt_x then tilt_z degrees about its centre."""
    sx, sy, sz = np.asarray(size) / 2
    corners = np.array([[x, y, z] for x in (-sx, sx) for y in (-sy, sy) for z in (-sz, sz)])
    a, c = np.radians(tilt_x), np.radians(tilt_z)
    rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    rz = np.array([[np.cos(c), -np.sin(c), 0], [np.sin(c), np.cos(c), 0], [0, 0, 1]])
    corners = corners @ (rz @ rx).T + centre
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    return corners, quads


def main() -> None:
    wood = [cuboid([-0.42, 0.85, 0.12], [0.05, 1.8, 0.04], tilt_x=-6, tilt_z=-8),   # front legs
            cuboid([0.42, 0.85, 0.12], [0.05, 1.8, 0.04], tilt_x=-6, tilt_z=8),
            cuboid([0.0, 0.8, -0.3], [0.05, 1.7, 0.04], tilt_x=22),                   # back leg
            cuboid([0.0, 0.74, 0.09], [1.0, 0.04, 0.12]),                             # ledge
            cuboid([0.0, 1.08, 0.05], [0.84, 0.64, 0.04])]                            # stretcher
    lines = ["# easel.obj: a painting on an easel (data/meshes/make_easel.py)", "mtllib easel.mtl"]
    count = 0
    faces = []
    for corners, quads in wood:
        lines += [f"v {x:.6g} {y:.6g} {z:.6g}" for x, y, z in corners]
        faces += [" ".join(str(count + i + 1) for i in q) for q in quads]
        count += len(corners)
    lines += ["usemtl wood"] + [f"f {f}" for f in faces]
    # the canvas: 4:3, 1 mm in front of the stretcher, UVs over the whole image
    canvas = [(-0.4, 0.78), (0.4, 0.78), (0.4, 1.38), (-0.4, 1.38)]
    lines += [f"v {x:g} {y:g} 0.071" for x, y in canvas]
    lines += ["vt 0 0", "vt 1 0", "vt 1 1", "vt 0 1", "usemtl canvas"]
    lines.append("f " + " ".join(f"{count + k + 1}/{k + 1}" for k in range(4)))
    (HERE / "easel.obj").write_text("\n".join(lines) + "\n")
    (HERE / "easel.mtl").write_text(
        "# easel.mtl: linear RGB, as Blender writes it (data/meshes/make_easel.py)\n"
        "newmtl wood\nKd 0.30 0.15 0.06\nKs 0.04 0.04 0.04\nNs 20\n"
        "newmtl canvas\nKd 0.8 0.8 0.8\nKs 0.01 0.01 0.01\nNs 5\nmap_Kd easel_painting.png\n")
    Image.fromarray(painting()).save(HERE / "easel_painting.png", optimize=True)


if __name__ == "__main__":
    main()
