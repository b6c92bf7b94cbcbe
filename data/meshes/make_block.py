"""Write block.obj: a unit cube (centred, side 1) whose six sides have their own vertices, so
that vertex normals are the sides' normals and a Phong-shaded block keeps its hard edges
(the box primitive shares its 8 corners, and its averaged corner normals round it off).
Load it with ``process = false`` (merging would share the corners again).

    python data/meshes/make_block.py
"""

from pathlib import Path

import trimesh

box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
box.unmerge_vertices()
lines = ["# block.obj: a unit cube with separate vertices per side (data/meshes/make_block.py)"]
lines += [f"v {x:g} {y:g} {z:g}" for x, y, z in box.vertices]
lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in box.faces]
(Path(__file__).parent / "block.obj").write_text("\n".join(lines) + "\n")
