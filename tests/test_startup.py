"""What importing the engine costs: no plotting, EXR or matplotlib modules at start-up."""

import subprocess
import sys


def _modules_after(code: str) -> set[str]:
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys\nprint('\\n'.join(sys.modules))"],
                         check=True, capture_output=True, text=True).stdout
    return set(out.split())


def test_importing_the_engine_leaves_out_plotting_and_exr():
    mods = _modules_after("import engine, engine.cli, engine.output")
    assert "colour" in mods and "numba" in mods
    assert not {m for m in mods if m.startswith(("matplotlib", "OpenEXR", "colour.plotting"))}


def test_colour_plotting_still_imports_after_spectra():
    mods = _modules_after("import spectra\nimport colour.plotting\n"
                          "assert callable(colour.plotting.plot_single_sd)")
    assert "matplotlib" in mods and "colour.plotting" in mods


def test_kernels_cached_tells_a_cold_numba_cache(tmp_path):
    import os

    from pathlib import Path

    from engine import load_scene, render
    from engine.kernels import kernels_cached

    # flat, Gouraud and Phong objects: every kernel runs, so every one is loaded or compiled
    render(load_scene(Path(__file__).resolve().parents[1] / "data" / "scenes" / "spheres.toml"),
           width=16, height=12)
    assert kernels_cached()
    code = "from engine.kernels import kernels_cached; print(kernels_cached())"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "empty"))
    out = subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True,
                         text=True).stdout.strip()
    assert out == "False"


def test_public_names_stay_functions_whatever_was_imported_first():
    """``engine.render`` and ``engine.compare`` are the functions even after every submodule
    has been imported (a submodule of the same name would have replaced them)."""
    code = ("import engine.rendering, engine.output, engine.tools.compare, engine.cli, engine.testing\n"
            "from engine import render, compare\n"
            "import types\n"
            "assert callable(render) and not isinstance(render, types.ModuleType)\n"
            "assert callable(compare) and not isinstance(compare, types.ModuleType)\n"
            "print(render.__module__, compare.__module__)")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout
    assert out.split() == ["engine.rendering", "engine.tools.compare"]
