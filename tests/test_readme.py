"""The README's examples work as written."""

import re
import tomllib
from pathlib import Path

import numpy as np

from engine import render, scene_from_dict

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")


def test_the_scene_file_example_loads_and_renders():
    blocks = re.findall(r"```toml\n(.*?)```", README, re.S)
    assert blocks, "the README has a TOML scene example"
    for block in blocks:
        scene = scene_from_dict(tomllib.loads(block), base_dir=ROOT / "data" / "scenes",
                                source="README.md")
        result = render(scene, width=32, height=24)
        assert result.mask.any() and np.isfinite(result.xyz).all()


def test_the_python_examples_run():
    code = "\n".join(re.findall(r"```python\n(.*?)```", README, re.S)[:2])
    code = code.replace('save_result(result, "board.exr")', "")  # writes a file in the cwd
    namespace: dict = {}
    import os

    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        exec(compile(code, "README.md", "exec"), namespace)
    finally:
        os.chdir(cwd)
    xyz = namespace["xyz"]
    import spectra

    red = spectra.resolve_spectrum("colorchecker:red")
    fl11 = spectra.resolve_spectrum("FL11")
    # the README says "≈ reference_xyz(red, FL11)": box N = 16 under the spiky FL11 is within
    # 4 % per component (measured 3.8 %, 3.2 %, 2.6 %); the 1 nm reference is independent of N
    np.testing.assert_allclose(xyz, spectra.reference_xyz(red, fl11), rtol=0.04)


def test_the_python_section_table_lists_every_key_named_otherwise():
    """"A scene's attributes are named like the file's keys, except" the table's: every key of
    the README's scene-file example is an attribute of the same name or is in the table, and
    the table's rows hold."""
    block = re.findall(r"```toml\n(.*?)```", README, re.S)[0]
    data = tomllib.loads(block)
    scene = scene_from_dict(data, base_dir=ROOT / "data" / "scenes", source="README.md")
    section = README.split("A scene's attributes are named like the file's keys", 1)[1]
    table = section.split("\n\n")[1]
    listed = set()
    for row in table.splitlines()[2:]:
        listed |= set(re.findall(r"`(\w+)`", row.split("|")[1]))
    assert {"mesh", "params", "translate", "rotate", "scale", "direction"} <= listed
    targets = {"render": (data["render"], scene.render), "camera": (data["camera"], scene.camera),
               "ambient": (data["ambient"], scene.ambient), "light": (data["light"][0], scene.lights[0]),
               "material": (data["material"]["patch"], scene.materials["patch"]),
               "object": (data["object"][0], scene.objects[0])}
    for table_name, (raw, obj) in targets.items():
        for key, value in raw.items():
            if key not in listed:
                assert hasattr(obj, key), f"[{table_name}] {key} is not {type(obj).__name__}.{key}"
    assert scene.objects[0].name == data["object"][0]["name"]
    assert scene.materials["patch"].name == "patch"
    # the rows: default names, the normalised direction
    other = scene_from_dict({"light": [{"type": "directional", "direction": [0, 0, -2]}],
                             "object": [{"mesh": "sphere"}]})
    assert other.lights[0].name == "light[0]" and other.lights[0].direction == (0.0, 0.0, -1.0)
    assert other.objects[0].name == "object[0] (sphere)"
