"""spectrashade's geometry side: scenes, meshes, camera, rasterizer, shading, output, CLI.

    from engine import load_scene, render
    scene = load_scene("data/scenes/spheres.toml")
    result = render(scene, mode="spectral", samples=31)

The names below are imported on first use (PEP 562), so that importing a light sub-module —
the pytest plugin :mod:`engine.testing` is loaded by every pytest run in an environment where
spectrashade is installed — does not pull in numba and colour-science.
"""

import sys
import types
from importlib import import_module

_EXPORTS = {
    "SceneError": ".errors",
    "RenderResult": ".render",
    "render": ".render",
    "Scene": ".scene",
    "load_scene": ".scene",
    "scene_from_dict": ".scene",
    "ComparisonResult": ".compare",
    "compare": ".compare",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'engine' has no attribute {name!r}")
    value = getattr(import_module(module, __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(list(globals()) + __all__)


class _Package(types.ModuleType):
    """This package's module type. The import system binds a loaded submodule as an
    attribute of its package, so that loading ``engine.render`` or ``engine.compare`` first
    (``from engine.render import RenderResult``) would hide the functions of the same names
    exported above, and ``from engine import render`` would then give the module, depending
    on what was imported before. The functions keep those names; the modules stay in
    ``sys.modules``."""

    def __setattr__(self, name: str, value) -> None:
        if (isinstance(value, types.ModuleType) and _EXPORTS.get(name) == f".{name}"
                and value.__name__ == f"{__name__}.{name}"):
            value = getattr(value, name)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package
