"""Fuzzing the scene reader and the renderer with mutated copies of the shipped scenes.

Every case starts from one of ``data/scenes/*.toml`` (parsed with tomllib), applies one to
three random mutations (a key deleted; a value replaced by a wrong type, an empty or
one-element list, a table, an extreme number such as 1e308, -1, 0, NaN, inf or a huge
integer, or a "nan" string; a known key added with such a value) and goes through
``scene_from_dict`` and ``render`` at 16×12. Each case must end in one of two ways:

* a render whose ``xyz``, ``rgb`` (and spectrum, when asked for) and display image are all
  finite, or
* a clean :class:`engine.errors.SceneError` / :class:`spectra.errors.SpectrumError`, whose
  message starts with where the problem is (``<fuzz:NAME>: material.m.kd: ...``) and has no
  traceback in it.

Anything else (another exception, a NaN or Inf pixel) is a failure, reported with the
mutations that produced it so that it can be replayed. The generator is seeded: the same
cases run every time.

Deleting every light is among the mutations: an ambient-only scene is valid input (the
lecture's first model) and must render finite. The mutations never write an inline
``{wavelengths, values}`` table (tests/test_spectra_sources.py covers those).
"""

from __future__ import annotations

import copy
import random
import time
import tomllib
import warnings
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from engine import render, scene_from_dict
from engine.errors import SceneError
from engine.output import display_image
from spectra.errors import SpectrumError

ROOT = Path(__file__).resolve().parents[1]
SCENE_DIR = ROOT / "data" / "scenes"
BASES = {p.name: tomllib.loads(p.read_text(encoding="utf-8")) for p in sorted(SCENE_DIR.glob("*.toml"))}

SEED = 20240611
CASES = 500

# Values a mutation puts in place of (or next to) an existing one.
EXTREMES: list[Any] = [1e308, -1e308, 1e-308, -1.0, 0, 0.0, -0.0, float("nan"), float("inf"),
                       float("-inf"), 2 ** 63, -(2 ** 63), 10 ** 30, 10 ** 400, 3.5, 1, 2, 301, 302]
WRONG_TYPES: list[Any] = ["", "x", "nan", "NaN", "-inf", "1e308", True, False, [], [1e308],
                          [0], [float("nan")], ["a", "b", "c"], [1e308, 1e308, 1e308], [0, 0, 0],
                          [-1, -1, -1], {}, {"a": 1}, {"rgb": [1e308, 0, 0]}, {"rgb": [2, 2, 2]},
                          {"line": 550.0, "width": 1e-308}, {"line": 1e308}, {"csv": ""},
                          "colorchecker:", "blackbody:1e308", "blackbody:nan", "colorchecker:red",
                          "D65", "FL11", "CAT02", "Bradford", "log", "gamma", "linear", "blinn",
                          "auto", "exact", "rgb", "prefiltered", "midpoint", "flat", "gouraud",
                          "directional", "point", "spot", "area", "rect", "disk", "orthographic",
                          "spectral", "xyz", "sphere",
                          "box", "torus", "plane", "cylinder", "knot.obj"]
POOL = EXTREMES + WRONG_TYPES
# Extreme numbers most fields accept: they get past the reader to the renderer.
LEGAL_EXTREMES: list[Any] = [1e308, 1e300, 1e38, 3.5e38, 1e6, 1.0, 0.5, 1e-30, 1e-308, 0.0]

# Known keys a mutation may add to a table.
KNOWN = {
    "render": ("width", "height", "mode", "samples", "target_de", "placement", "observer", "display",
               "exposure", "gamma", "log_min", "background", "exr_layout", "half", "shading",
               "specular", "white_balance", "white", "achromatic"),
    "camera": ("eye", "target", "up", "fov", "projection", "height", "near"),
    "ambient": ("spectrum", "intensity"),
    "light": ("type", "position", "direction", "spectrum", "intensity", "attenuation", "name",
              "shadows", "cone", "falloff", "shape", "size", "radius", "up", "samples"),
    "material": ("kd", "ks", "ka", "shininess", "specular", "kt"),
    "object": ("mesh", "material", "shading", "translate", "rotate", "scale", "normals", "params",
               "process", "name"),
}


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    """Every path (tuple of keys / indices) to a value inside ``node``."""
    out = []
    if isinstance(node, dict):
        items = node.items()
    elif isinstance(node, list):
        items = enumerate(node)
    else:
        return out
    for key, value in items:
        path = prefix + (key,)
        out.append(path)
        out.extend(_paths(value, path))
    return out


def _get(node: Any, path: tuple) -> Any:
    for key in path:
        node = node[key]
    return node


def _tables(data: dict) -> list[tuple[str, tuple]]:
    """(kind, path) of every table a known key may be added to."""
    out = [(k, (k,)) for k in ("render", "camera", "ambient") if isinstance(data.get(k), dict)]
    for kind in ("light", "object"):
        if isinstance(data.get(kind), list):
            out += [(kind, (kind, i)) for i, t in enumerate(data[kind]) if isinstance(t, dict)]
    if isinstance(data.get("material"), dict):
        out += [("material", ("material", n)) for n, t in data["material"].items() if isinstance(t, dict)]
    return out


def _no_lights(data: Any) -> bool:
    lights = data.get("light") if isinstance(data, dict) else None
    return not isinstance(lights, list) or len(lights) == 0


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _mutate(data: dict, rng: random.Random) -> str:
    """Apply one random mutation to ``data`` in place; returns what it did.

    Kinds: delete a key or list entry; replace a value by one of :data:`POOL`; replace a
    number by an extreme one (so that more cases get past the reader to the renderer); turn a
    value into an empty or one-element list; add a known key with a value of the pool."""
    kind = rng.choice(("delete", "replace", "replace", "number", "number", "number", "list",
                       "add", "add"))
    if kind == "number":
        numbers = [p for p in _paths(data) if _is_number(_get(data, p))]
        if numbers:
            path = rng.choice(numbers)
            value = rng.choice(LEGAL_EXTREMES if rng.random() < 0.6 else EXTREMES)
            _get(data, path[:-1])[path[-1]] = value
            return f"number {'.'.join(map(str, path))} = {_short(value)}"
        kind = "replace"
    if kind == "add":
        tables = _tables(data)
        if tables:
            table, path = rng.choice(tables)
            key = rng.choice(KNOWN[table])
            value = copy.deepcopy(rng.choice(POOL))
            _get(data, path)[key] = value
            return f"set {'.'.join(map(str, path + (key,)))} = {_short(value)}"
        kind = "replace"
    paths = list(_paths(data))
    path = rng.choice(paths)
    parent = _get(data, path[:-1])
    key = path[-1]
    if kind == "delete":
        if isinstance(parent, list):
            parent.pop(key)
        else:
            del parent[key]
        return f"delete {'.'.join(map(str, path))}"
    if kind == "list":
        old = parent[key]
        value = [] if rng.random() < 0.5 else [copy.deepcopy(old)]
        if isinstance(old, list) and old and rng.random() < 0.5:
            value = old[:1]
    else:
        value = copy.deepcopy(rng.choice(POOL))
    parent[key] = value
    return f"replace {'.'.join(map(str, path))} = {_short(value)}"


def make_cases(n: int = CASES, seed: int = SEED) -> list[tuple[str, dict, list[str], dict]]:
    """``n`` cases (name, mutated data, mutations, render keywords), seeded."""
    rng = random.Random(seed)
    names = sorted(BASES)
    cases = []
    while len(cases) < n:
        name = rng.choice(names)
        data = copy.deepcopy(BASES[name])
        done = [_mutate(data, rng) for _ in range(rng.choice((1, 1, 1, 2, 3)))]
        kw: dict = {"width": 16, "height": 12}
        if rng.random() < 0.25:
            kw["spectrum"] = True
        cases.append((name, data, done, kw))
    return cases


def run_case(name: str, data: dict, kw: dict) -> str:
    """Load and render one case; returns the outcome ("finite", "SceneError", "SpectrumError")
    or raises AssertionError / the unexpected exception."""
    source = f"<fuzz:{name}>"
    try:
        scene = scene_from_dict(data, base_dir=SCENE_DIR, source=source)
        if kw.get("spectrum") and scene.render.mode == "rgb":
            kw = {k: v for k, v in kw.items() if k != "spectrum"}
        result = render(scene, **kw)
        image = display_image(result)
    except (SceneError, SpectrumError) as exc:
        message = str(exc)
        assert ": " in message and "Traceback" not in message, message   # "where: what"
        return type(exc).__name__
    for what, array in (("xyz", result.xyz), ("rgb", result.rgb), ("display image", image),
                        ("spectrum", result.spectrum)):
        if array is not None:
            assert np.isfinite(array).all(), f"{what} has {int((~np.isfinite(array)).sum())} non-finite values"
    assert image.shape == (12, 16, 3) and image.dtype == np.uint8
    return "finite"


def run_fuzz(n: int = CASES, seed: int = SEED) -> tuple[Counter, list[str], Counter, float]:
    """Run every case; returns (outcomes, failures, warning messages, seconds)."""
    outcomes: Counter = Counter()
    failures: list[str] = []
    warned: Counter = Counter()
    t0 = time.perf_counter()
    for i, (name, data, done, kw) in enumerate(make_cases(n, seed)):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                outcomes[run_case(name, data, kw)] += 1
            except Exception as exc:  # noqa: BLE001 - the point is to catch anything
                outcomes["failure"] += 1
                failures.append(f"case {i} {name} {done} {kw}: {type(exc).__name__}: {exc}"[:600])
        for w in caught:
            warned[f"{w.category.__name__}: {w.message}"] += 1
    return outcomes, failures, warned, time.perf_counter() - t0


def test_mutated_scenes_render_finite_or_fail_cleanly():
    outcomes, failures, warned, seconds = run_fuzz()
    print(f"\n{CASES} mutated scenes in {seconds:.1f} s: {dict(outcomes)}")
    assert not failures, f"{len(failures)} of {CASES} cases failed:\n" + "\n".join(failures[:20])
    assert sum(outcomes.values()) == CASES
    # the mutations reach the renderer often enough to mean something
    assert outcomes["finite"] >= CASES // 5 and outcomes["SceneError"] >= CASES // 5


def test_the_cases_are_seeded():
    a = [(n, d, m) for n, d, m, _ in make_cases(20)]
    b = [(n, d, m) for n, d, m, _ in make_cases(20)]
    assert repr(a) == repr(b)
    assert any(_no_lights(d) for _, d, _, _ in make_cases(CASES))   # ambient-only scenes too
    assert {n for n, _, _, _ in make_cases(100)} == set(BASES)   # every shipped scene is used
