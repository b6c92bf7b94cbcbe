"""spectrashade's geometry side: scenes, meshes, camera, rasterizer, shading, output, CLI.

    from engine import load_scene, render
    scene = load_scene("data/scenes/spheres.toml")
    result = render(scene, mode="spectral", samples=31)

The names below are imported on first use (PEP 562), so that importing a light sub-module —
the pytest plugin :mod:`engine.testing` is loaded by every pytest run in an environment where
spectrashade is installed — does not pull in numba and colour-science.
"""

from importlib import import_module

_EXPORTS = {
    "SceneError": ".errors",
    "RenderResult": ".rendering",
    "free_buffers": ".buffers",
    "render": ".rendering",
    "Scene": ".scene",
    "load_scene": ".scene",
    "scene_from_dict": ".scene",
    "ComparisonResult": ".tools.compare",
    "compare": ".tools.compare",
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
