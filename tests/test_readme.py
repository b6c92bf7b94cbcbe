"""The README's and the docs' examples work as written, and their links lead somewhere.

* every ```toml block of the README, and every ```toml block of docs/*.md that is a whole
  scene (has an [[object]]), loads and renders (relative paths from data/scenes/);
* the README's ```python blocks run;
* every link from the README, benchmarks/README.md or a docs page to a local file names a
  file that exists, and a link to a heading (#anchor) names a heading of that page;
* the README's contents line lists its sections in their order.
"""

import os
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from engine import render, scene_from_dict

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
DOCS = sorted((ROOT / "docs").glob("*.md"))
PAGES = [ROOT / "README.md", ROOT / "benchmarks" / "README.md", *DOCS]


def _blocks(text: str, lang: str) -> list[str]:
    return re.findall(rf"^```{lang}\n(.*?)^```", text, re.S | re.M)


def _renders(block: str, source: str) -> None:
    scene = scene_from_dict(tomllib.loads(block), base_dir=ROOT / "data" / "scenes", source=source)
    result = render(scene, width=32, height=24)
    assert result.mask.any() and np.isfinite(result.xyz).all(), source


def _doc_scenes() -> list:
    """(page name, block number, TOML text) of every whole scene in docs/*.md."""
    out = []
    for page in DOCS:
        for k, block in enumerate(_blocks(page.read_text(encoding="utf-8"), "toml"), start=1):
            if re.search(r"^\[\[object\]\]", block, re.M):
                out.append(pytest.param(page.name, k, block, id=f"{page.stem}-{k}"))
    return out


def test_the_scene_file_example_loads_and_renders():
    blocks = _blocks(README, "toml")
    assert blocks, "the README has a TOML scene example"
    for block in blocks:
        _renders(block, "README.md")


def test_the_docs_have_scene_examples():
    assert "scene-format.md" in {p.values[0] for p in _doc_scenes()}


@pytest.mark.parametrize("name,number,block", _doc_scenes())
def test_the_docs_scene_examples_load_and_render(name, number, block):
    _renders(block, f"docs/{name} (toml block {number})")


def test_the_python_examples_run():
    code = "\n".join(_blocks(README, "python"))
    code = code.replace('save_result(result, "board.exr")', "")  # writes a file in the cwd
    namespace: dict = {}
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


# ------------------------------------------------------------------------------ links

def _without_fences(text: str) -> str:
    return re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)


def _prose(text: str) -> str:
    """Markdown without fenced code blocks and code spans (no links live there)."""
    return re.sub(r"`[^`\n]*`", "", _without_fences(text))


def _slug(heading: str) -> str:
    """GitHub's anchor of a heading: markup dropped, lower case, punctuation removed, spaces
    turned into hyphens."""
    text = re.sub(r"\[([^\]]*)\]\([^)]*\)", r"\1", heading).replace("`", "")
    text = re.sub(r"[^\w\- ]", "", text.strip().lower())
    return text.replace(" ", "-")


def _anchors(path: Path) -> list[str]:
    text = _without_fences(path.read_text(encoding="utf-8"))
    seen: dict[str, int] = {}
    out = []
    for heading in re.findall(r"^#{1,6} +(.+?) *$", text, re.M):
        slug = _slug(heading)
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.append(slug if n == 0 else f"{slug}-{n}")
    return out


def _links(path: Path) -> list[str]:
    return re.findall(r"\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)", _prose(path.read_text(encoding="utf-8")))


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_local_links_point_at_files_and_headings_that_exist(page):
    links = _links(page)
    bad = []
    for link in links:
        if re.match(r"^[a-z][a-z0-9+.-]*:", link):  # http:, https:, mailto:
            continue
        target, _, anchor = link.partition("#")
        file = (page.parent / target).resolve() if target else page
        if not file.exists():
            bad.append(f"{link}: no file {file}")
        elif anchor and file.suffix == ".md" and anchor not in _anchors(file):
            bad.append(f"{link}: no heading #{anchor} in {file.relative_to(ROOT)}")
    assert not bad, f"{page.relative_to(ROOT)}: " + "; ".join(bad)


def test_every_docs_page_links_back_to_the_readme_and_is_listed_in_it():
    for page in DOCS:
        first = page.read_text(encoding="utf-8").split("\n\n")[1]
        assert "(../README.md)" in first, f"{page.name}: the summary links back to the README"
        assert f"(docs/{page.name})" in README, f"the README's Documentation list has {page.name}"


def test_the_contents_line_follows_the_section_order():
    line = re.search(r"^Contents:(.*?)\n\n", README, re.S | re.M)
    if line is None:
        return
    listed = re.findall(r"\]\(#([^)]+)\)", line.group(1))
    sections = [_slug(h) for h in re.findall(r"^## +(.+?) *$", _without_fences(README), re.M)]
    assert listed == sections


def test_the_python_section_table_lists_every_key_named_otherwise():
    """The scene's attributes "are named like the file's keys, except" the table's
    (docs/scene-format.md, "The scene in Python", which the README's Python section points
    to): every key of the reference's example is an attribute of the same name or is in the
    table, and the table's rows hold."""
    reference = (ROOT / "docs" / "scene-format.md").read_text(encoding="utf-8")
    block = re.findall(r"```toml\n(.*?)```", reference, re.S)[0]
    data = tomllib.loads(block)
    scene = scene_from_dict(data, base_dir=ROOT / "data" / "scenes", source="README.md")
    assert "docs/scene-format.md#the-scene-in-python" in README
    section = reference.split("## The scene in Python", 1)[1].split("\n## ", 1)[0]
    table = "\n".join(line for line in section.splitlines() if line.startswith("|"))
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


def test_the_command_line_reference_lists_every_option_of_every_subcommand():
    """docs/cli.md has a section per subcommand, and every option string of that subcommand's
    parser (``--samples``, ``-q``, ...) appears in backticks in its section."""
    import argparse

    from engine.cli import build_parser

    text = (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
    sections = dict(re.findall(r"^## +(\w+) *\n(.*?)(?=^## |\Z)", text, re.S | re.M))
    parser = build_parser()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    missing = []
    for name, sub in subparsers.choices.items():
        assert name in sections, f"docs/cli.md has no '## {name}' section"
        documented = set(re.findall(r"(?<![\w-])(--?[a-zA-Z][\w-]*)", " ".join(
            re.findall(r"`([^`]+)`", sections[name]))))
        for action in sub._actions:
            for flag in action.option_strings:
                if flag not in ("-h", "--help") and flag not in documented:
                    missing.append(f"{name} {flag}")
    assert not missing, "not in docs/cli.md: " + ", ".join(missing)
