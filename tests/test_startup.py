"""What importing the engine costs: no plotting, EXR or matplotlib modules at start-up."""

import os
import subprocess
import sys

import pytest


def _modules_after(code: str) -> set[str]:
    out = subprocess.run([sys.executable, "-c", code + "\nimport sys\nprint('\\n'.join(sys.modules))"],
                         check=True, capture_output=True, text=True).stdout
    return set(out.split())


def test_importing_the_engine_leaves_out_plotting_exr_and_colour_science():
    """colour-science is imported on first use only (spectra/_colour.py), and not at all by a
    render whose tables the cache holds (tests/test_table_cache.py). The first import with an
    empty table cache computes engine.output's sRGB tables with colour-science and stores
    them, so the claim is checked on the second: this test does not depend on which tests ran
    before it."""
    _modules_after("import engine.output")
    mods = _modules_after("import engine, engine.cli, engine.output")
    assert "numba" in mods
    assert not {m for m in mods if m.startswith(("matplotlib", "OpenEXR", "colour"))}


def test_a_warm_png_render_leaves_out_scipy_yaml_pillow_and_numbas_array_code(tmp_path):
    """``spectrashade render`` of the demo to a PNG, everything cached, imports neither scipy
    nor yaml (numba_setup.import_numba), nor Pillow (engine/output/png.py writes the file),
    nor numba.np.arrayobj (numba_setup.lean_environments); numba's configuration still
    holds yaml's loader behind its stand-in, and Pillow decodes the file."""
    from PIL import Image

    from conftest import SCENES

    code = "\n".join([
        "import sys",
        "from engine import cli",
        "assert cli.main(['render', sys.argv[1], '-o', sys.argv[2], '-q']) == 0",
        "from numba.core import config",
        "print(callable(config.yaml.safe_load))",
    ])
    for run in range(2):  # the first may compile or fill the table cache
        mods = _modules_after(code.replace("sys.argv[1]", repr(str(SCENES / "spheres.toml")))
                              .replace("sys.argv[2]", repr(str(tmp_path / "d.png"))))
    assert "True" in mods and "numba" in mods  # the printed line, then the module names
    assert not {m for m in mods if m.split(".")[0] in ("scipy", "PIL")}
    assert "yaml" in mods  # imported by the stand-in's first use above, not before
    assert "numba.np.arrayobj" not in mods and "numba.cpython.charseq" not in mods
    with Image.open(tmp_path / "d.png") as im:
        assert im.size == (640, 480) and im.mode == "RGB"


COLD_DEMO = ("import numpy as np\n"
             "from engine import load_scene, render\n"
             "from engine.kernels import cached_signatures, kernels_cached\n"
             "from engine.kernels.lighting import light_factors\n"
             "from engine.kernels.raster import Projection, rasterize\n"
             "from engine.kernels.shading import shade_pixel_rows, shade_point_chunks\n"
             "cam = np.array([[0.0, 0.0, 2.0], [1.0, 0.0, 2.0], [0.0, 1.0, 2.0]])\n"
             "rasterize(cam, np.array([[0, 1, 2]]), Projection(0.1, True, 1.0, 1.0, 8, 8))\n"
             "r = render(load_scene({scene!r}), width=40, height=30)\n"
             "np.save({out!r}, r.xyz)\n"
             "for kernel in (shade_point_chunks, shade_pixel_rows, light_factors):\n"
             "    s = kernel.stats\n"
             "    print(sum(s.cache_hits.values()), sum(s.cache_misses.values()))\n"
             "for name in ('lighting.light_factors', 'lighting.shadow_factors',\n"
             "             'shading.gather_row', 'lighting.shade_row',\n"
             "             'lighting.combine_terms', 'lighting.view_vectors',\n"
             "             'shading.store_row', 'lighting._point_light_factors',\n"
             "             'lighting._spot_light_factors', 'lighting._area_sample_factors',\n"
             "             'raster.camera_coordinates', 'raster.project_vertices',\n"
             "             'raster.classify_faces', 'shading.back_facing',\n"
             "             'raster._count_tiles', 'raster._fill_tiles',\n"
             "             'shading.contract_xyz', 'lighting.shadow_light_rows'):\n"
             "    print(len(cached_signatures(name)))\n"
             "print(kernels_cached())\n")


@pytest.fixture(scope="module")
def cold_demo(tmp_path_factory):
    """One fresh process on an empty numba cache (the compile is the cost: one for the two
    tests that read it): a direct rasterize() call compiles the rasterizer's kernels, then
    the demo renders at 40×30 (its worker compiling the points' kernel and the shading
    pass); it prints the hits and misses of the two kernels and light_factors, the cached
    specialisations of the row pass's shared functions and kernels_cached(). Returns
    (printed lines, the image's xyz)."""
    import os

    import numpy as np

    from conftest import ROOT, SCENES

    folder = tmp_path_factory.mktemp("cold-demo")
    out = folder / "xyz.npy"
    env = dict(os.environ, NUMBA_CACHE_DIR=str(folder / "cache"), PYTHONPATH=str(ROOT))
    printed = subprocess.run([sys.executable, "-c", COLD_DEMO.format(
        scene=str(SCENES / "spheres.toml"), out=str(out))], env=env, check=True,
        capture_output=True, text=True).stdout
    return printed.splitlines(), np.load(out)


def test_kernels_compiled_before_the_first_render_stay_cached(cold_demo):
    """The stale-cache check runs before the first kernel of a process, whichever entry point
    runs it: kernels compiled by a direct rasterize() call (no render yet) are not dropped
    by the check of a render that follows (they would be missing from the cache, and
    compiled again by the next process)."""
    lines, _ = cold_demo
    assert lines[-1] == "True", lines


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


# Compiling the shading pass ahead in a worker process (engine/compile_ahead.py)

def _shading_types(scene, **kw):
    import numba

    from engine.rendering import shading_arguments

    return tuple(numba.typeof(a) for a in shading_arguments(scene, **kw))


def test_shading_arguments_have_the_types_a_render_passes():
    """The worker compiles the specialisation the render runs: the types of shading_arguments
    are those of the render's own call of shade_pixel_rows, for scenes with and without
    shadows, flat and
    Gouraud faces, transmission, and in every mode; one specialisation for the lean scenes
    (feature bundles None) and one for the full ones, whatever the mode, each with or without
    the spot and area-sample code (the lights' ``directed`` None or True)."""
    from pathlib import Path

    import numba

    from engine import load_scene, render
    from engine.kernels.shading import shade_pixel_rows
    from engine.rendering import full_shading, scene_directed_lights

    scenes = Path(__file__).resolve().parents[1] / "data" / "scenes"
    cases = [("spheres.toml", {}), ("spheres.toml", {"spectrum": True}),
             ("spheres.toml", {"mode": "rgb"}), ("spheres.toml", {"mode": "exact"}),
             ("filters.toml", {}), ("filters.toml", {"mode": "exact"}),
             ("colorchecker.toml", {"shading": "phong"}), ("shadows.toml", {}),
             ("shadows.toml", {"mode": "rgb"})]
    seen = {}
    for name, kw in cases:
        scene = load_scene(scenes / name)
        render(scene, width=24, height=16, **kw)
        types = _shading_types(scene, **kw)
        part = (numba.types.int64, numba.types.int64)  # the thread's part, of how many
        assert part + types in shade_pixel_rows.signatures, (name, kw)
        full = full_shading(scene)
        assert (types[-2] != numba.types.none, types[-1] != numba.types.none) == (full, full)
        directed = scene_directed_lights(scene)
        lights = types[5]  # (surfaces, geometry, colours, polygons, view, lights, ...)
        assert (lights.types[-1] != numba.types.none) == directed, name
        seen.setdefault((full, directed), set()).add(types)
    assert {kind: len(types) for kind, types in seen.items()} == {
        (False, False): 1, (False, True): 1, (True, False): 1}


def test_the_worker_is_needed_only_for_an_uncached_specialisation(monkeypatch):
    """compile_ahead.needed: True when neither this process nor the cache has a shade_pixels
    specialisation of the scene's kind (lean or full), False when either has one, whatever
    else they hold; the cache index is not read when the process has it."""
    from types import SimpleNamespace

    from conftest import SCENES

    import engine.kernels
    from engine import compile_ahead, load_scene

    opaque, transmitting = load_scene(SCENES / "spheres.toml"), load_scene(SCENES / "filters.toml")
    spot = load_scene(SCENES / "shadows.toml")  # opaque, with a spot light
    lean = _shading_types(opaque)
    full = _shading_types(transmitting)
    directed = _shading_types(spot)
    assert len({lean, full, directed}) == 3
    monkeypatch.setattr(compile_ahead, "_cpus", lambda: 2)
    reads = []

    def cached_signatures(name, cached):
        reads.append(name)
        return cached

    for loaded, cached, opaque_needed, transmitting_needed in [
            ([], [], True, True), ([], [lean], False, True), ([], [full], True, False),
            ([], [full, lean], False, False), ([lean], [], False, True),
            ([full], [lean], False, False), ([full, lean], [], False, False)]:
        monkeypatch.setattr(engine.kernels, "kernel",
                            lambda name, s=loaded: SimpleNamespace(signatures=s))
        monkeypatch.setattr(engine.kernels, "cached_signatures",
                            lambda name, c=cached: cached_signatures(name, c))
        reads.clear()
        assert compile_ahead.needed(opaque) == opaque_needed, (loaded, cached)
        assert reads == ([] if lean in loaded else ["shading.shade_pixel_rows"])
        assert compile_ahead.needed(transmitting) == transmitting_needed, (loaded, cached)
        # the point-light-only lean kernel does not serve a scene with a spot light
        assert compile_ahead.needed(spot) is True
    for loaded, cached in [([directed], []), ([], [directed]), ([lean], [directed])]:
        monkeypatch.setattr(engine.kernels, "kernel",
                            lambda name, s=loaded: SimpleNamespace(signatures=s))
        monkeypatch.setattr(engine.kernels, "cached_signatures",
                            lambda name, c=cached: cached_signatures(name, c))
        assert compile_ahead.needed(spot) is False, (loaded, cached)
        assert compile_ahead.needed(opaque) is (lean not in loaded), (loaded, cached)


def _patched_worker(monkeypatch, code):
    from engine import compile_ahead

    monkeypatch.setattr(compile_ahead, "needed", lambda scene: True)
    monkeypatch.setattr(compile_ahead, "_WORKER_CODE", code)
    started = []
    real_start = compile_ahead.start

    def start(*args):
        worker = real_start(*args)
        started.append(worker)
        return worker

    monkeypatch.setattr(compile_ahead, "start", start)
    return started


def test_a_failed_worker_leaves_the_render_unchanged(monkeypatch):
    """A worker that fails (here: exits at once with status 3) changes nothing: the render
    compiles or loads the kernel itself and gives the same image, and the worker is reaped."""
    import numpy as np

    from conftest import SCENES
    from engine import load_scene, render

    scene = load_scene(SCENES / "spheres.toml")
    expected = render(scene, width=48, height=36)
    from conftest import ROOT

    started = _patched_worker(monkeypatch, f"import sys; sys.path.insert(0, {str(ROOT)!r}); "
                              "from engine.compile_ahead import _read_payload; "
                              "_read_payload(); sys.exit(3)")
    got = render(scene, width=48, height=36)
    assert len(started) == 1 and started[0].process.returncode == 3
    assert np.array_equal(got.xyz, expected.xyz) and np.array_equal(got.rgb, expected.rgb)


def test_a_render_that_fails_kills_its_worker(monkeypatch):
    """A render ending early (here: a bad image size found after the worker started) kills a
    worker still running: no process outlives the render."""
    import pytest

    from conftest import SCENES
    from engine import SceneError, load_scene, render
    from engine import rendering

    started = _patched_worker(monkeypatch, "import time; time.sleep(120)")

    def fail(*args):
        raise SceneError("stop")

    monkeypatch.setattr(rendering, "_render", fail)
    with pytest.raises(SceneError, match="stop"):
        render(load_scene(SCENES / "spheres.toml"), width=48, height=36)
    assert len(started) == 1 and started[0].process.returncode is not None


def _running(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (Linux /proc)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_a_worker_exits_when_its_parent_dies():
    """The worker watches its stdin: when the parent process is killed, the worker (here one
    that would sleep for two minutes after reading its input) exits instead of living on as
    an orphan."""
    import os
    import signal
    import time

    import pytest

    from conftest import ROOT

    if not os.path.exists(f"/proc/{os.getpid()}/stat"):
        pytest.skip("needs Linux /proc")
    worker = ("import sys, time; sys.path.insert(0, {root!r}); "
              "from engine.compile_ahead import _read_payload; _read_payload(); time.sleep(120)")
    parent = ("import sys, time; sys.path.insert(0, {root!r})\n"
              "from engine import compile_ahead\n"
              "compile_ahead.needed = lambda scene: True\n"
              "compile_ahead._WORKER_CODE = {worker!r}\n"
              "w = compile_ahead.start(None, False, {{}})\n"
              "print(w.process.pid, flush=True)\n"
              "time.sleep(120)\n")
    code = parent.format(root=str(ROOT), worker=worker.format(root=str(ROOT)))
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    child = int(proc.stdout.readline())
    time.sleep(0.5)
    assert _running(child)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    for _ in range(200):
        if not _running(child):
            return
        time.sleep(0.05)
    os.kill(child, signal.SIGKILL)
    raise AssertionError("the worker outlived its parent")


def test_a_cold_render_loads_the_kernels_its_worker_compiled(cold_demo):
    """On an empty numba cache (a fresh process) the demo (flat, Gouraud and Phong faces,
    shadows) is compiled in two processes: the worker compiles the points' kernel and the
    shading pass, which the render loads from the cache (cache hits, no compile of its own),
    and the render compiles its share of the row pass (compile_ahead.PARENT_SHARE), which the
    worker loads. Each function of the row pass the two share has one specialisation in the
    cache afterwards: the warm-up calls (compile_ahead.row_pass_calls) have the types of the
    render's own calls. The demo's lights are point lights: the spot and area-sample loops
    of light_factors are not compiled at all (Lights.directed None); its meshes are small,
    so the per-vertex and per-face maps and the tile binning run in numpy and their six
    kernels are not compiled either (kernels.NUMPY_BELOW). The image is that of a warm
    in-process render, bit for bit."""
    import numpy as np

    from conftest import SCENES
    from engine import load_scene, render

    lines, xyz = cold_demo
    # the two kernels loaded (a hit each, no miss), light_factors compiled here (a miss)
    assert lines[:3] == ["1 0", "1 0", "0 1"], lines
    assert lines[3:10] == ["1"] * 7, lines
    assert lines[10:13] == ["1", "0", "0"], lines  # point, spot, area-sample loops
    assert lines[13:19] == ["0"] * 6, lines  # the per-vertex and per-face maps, the binning
    assert lines[19:21] == ["1", "1"], lines  # two more functions of PARENT_SHARE
    expected = render(load_scene(SCENES / "spheres.toml"), width=40, height=30)
    assert np.array_equal(xyz, expected.xyz)


def test_the_full_passes_warm_up_calls_have_the_types_of_the_render():
    """For a scene with textures and transmitting surfaces (the full shading pass) the render
    compiles texture_row ahead and its worker filtered_terms (compile_ahead.PARENT_SHARE,
    WORKER_FIRST); the lean pass has neither. Their warm-up calls (row_pass_calls) have the
    types of the shading pass's own calls: after a render, the warm-up calls add no
    specialisation to numba's cache (a call of other types would compile and cache one;
    tests that call the row pass themselves may have cached others)."""
    from conftest import SCENES
    from engine import load_scene, render
    from engine.compile_ahead import row_pass_calls
    from engine.kernels import cached_signatures
    from engine.rendering import kernel_arguments

    full = ("texturing.texture_row", "lighting.filtered_terms")
    lean = row_pass_calls(kernel_arguments(load_scene(SCENES / "spheres.toml"))[1])
    assert not set(full) & set(lean)
    scene = load_scene(SCENES / "stained_glass.toml")
    render(scene, width=24, height=16)
    calls = row_pass_calls(kernel_arguments(scene)[1])
    for name in full:
        before = cached_signatures(name)
        function, arguments = calls[name]
        function(*arguments)
        assert before and cached_signatures(name) == before, name


def test_a_kernel_cache_compiled_from_other_sources_is_dropped(tmp_path):
    from engine.kernels import drop_stale_cache

    kept = ["shading.shade_pixel_rows-380.py311.nbi", "shading.shade_pixel_rows-380.py311.1.nbc",
            "visibility._build-200.py311.nbi"]
    other = ["mymodule.f-1.py311.nbi", "shading.notes.txt"]
    for name in kept + other:
        (tmp_path / name).write_bytes(b"x")
    assert drop_stale_cache(str(tmp_path), "aaa") == 3  # no stamp yet: compiled from unknown sources
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(other + ["spectrashade-kernels.sha256"])
    for name in kept:
        (tmp_path / name).write_bytes(b"x")
    assert drop_stale_cache(str(tmp_path), "aaa") == 0  # same sources: the cache is kept
    assert all((tmp_path / name).exists() for name in kept)
    assert drop_stale_cache(str(tmp_path), "bbb") == 3  # a kernel module changed
    assert drop_stale_cache(str(tmp_path / "missing"), "bbb") == 0


def test_the_sources_digest_follows_every_kernel_module(tmp_path):
    from pathlib import Path

    import engine.kernels as kernels
    from engine.kernels import sources_digest

    here = Path(kernels.__file__).parent
    for p in here.glob("*.py"):
        (tmp_path / p.name).write_bytes(p.read_bytes())
    assert sources_digest(str(tmp_path)) == sources_digest()
    lighting = tmp_path / "lighting.py"
    lighting.write_bytes(lighting.read_bytes() + b"\n# an edit\n")
    assert sources_digest(str(tmp_path)) != sources_digest()


# numba's set-up (engine/numba_setup.py) and the program's start-up (engine/cli.py)

def test_numba_set_up_finds_blas_without_importing_scipy_linalg():
    """numba's BLAS check, in its first CPU-target refresh (here the first compile), passes
    with scipy's BLAS module loaded on its own; scipy.linalg is not imported by it, imports
    as usual afterwards (holding the same module), and a function that calls BLAS still
    runs; OMP_WAIT_POLICY defaults to PASSIVE, a caller's value kept."""
    code = "\n".join([
        "import os, sys",
        "import numpy as np",
        "from engine.numba_setup import set_up_numba",
        "set_up_numba()",
        "assert 'numba.np.arraymath' not in sys.modules",  # no refresh yet (lean_cache_loads)
        "from numba import njit",
        "assert njit(lambda x: x + 1)(1) == 2",  # the first compile: the first refresh
        "assert 'scipy.linalg' not in sys.modules and 'scipy.linalg.cython_blas' not in sys.modules",
        "from numba.np import arraymath",
        "assert arraymath._HAVE_BLAS",
        "dot = njit(lambda a, b: np.dot(a, b))",
        "a = np.arange(9.0).reshape(3, 3)",
        "assert (dot(a, a) == a @ a).all()",
        "import scipy.linalg",
        "assert scipy.linalg.cython_blas is sys.modules['scipy.linalg.cython_blas']",
        "assert 'dgemm' in scipy.linalg.cython_blas.__pyx_capi__",
        "assert (scipy.linalg.inv(np.diag([2.0, 4.0])) == np.diag([0.5, 0.25])).all()",
        "print(os.environ['OMP_WAIT_POLICY'])",
    ])
    import os

    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    for given, expected in ((None, "PASSIVE"), ("ACTIVE", "ACTIVE")):
        run_env = env if given is None else dict(env, OMP_WAIT_POLICY=given)
        out = subprocess.run([sys.executable, "-c", code], env=run_env, check=True,
                             capture_output=True, text=True).stdout.split()
        assert out == [expected]


def test_importing_the_kernels_makes_openmps_threads_passive_unless_the_caller_chose():
    """``import engine.kernels`` sets OMP_WAIT_POLICY=PASSIVE unless it is set, before a
    caller's ``numba.set_num_threads`` can load libgomp (which reads it then, once): libgomp
    is not loaded by the import, it is by set_num_threads, and the variable is set by then."""
    import os

    code = "\n".join([
        "import os",
        "def gomp(): return any('libgomp' in line for line in open('/proc/self/maps'))",
        "import engine.kernels.raster",
        "loaded_by_import = gomp()",
        "import numba",
        "numba.set_num_threads(1)",
        "print(loaded_by_import, gomp(), os.environ['OMP_WAIT_POLICY'])",
    ])
    env = {k: v for k, v in os.environ.items() if k != "OMP_WAIT_POLICY"}
    out = subprocess.run([sys.executable, "-c", code], env=env, check=True,
                         capture_output=True, text=True).stdout.split()
    assert out[0] == "False" and out[2] == "PASSIVE"
    if numba_threading_layer_is_omp():
        assert out[1] == "True"  # the case that matters: libgomp loaded after the import
    out = subprocess.run([sys.executable, "-c", code], env=dict(env, OMP_WAIT_POLICY="ACTIVE"),
                         check=True, capture_output=True, text=True).stdout.split()
    assert out[2] == "ACTIVE"


def numba_threading_layer_is_omp() -> bool:
    """Whether numba's threading layer here is OpenMP (libgomp), as on the project's machines."""
    code = "import numba\nnumba.set_num_threads(1)\nprint(numba.threading_layer())"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    return out.stdout.strip() == "omp"


def test_kernels_compile_at_the_default_opt_level_unless_numba_opt_is_set():
    """Importing the kernels sets NUMBA_OPT to numba_setup.OPT_LEVEL unless it is set, and
    numba's full optimisation pipeline then runs at that level, also when numba was imported
    (its configuration read) before the engine; a user's NUMBA_OPT is kept."""
    import os

    from engine.numba_setup import OPT_LEVEL

    def run(first: str, given: str | None) -> list[str]:
        code = "\n".join([
            "import os",
            first,
            "from numba.core import codegen, config",
            "seen = []",
            "builder = codegen.CPUCodegen._pass_builder",
            "def spy(self, **kw):",
            "    seen.append(int(kw.get('opt', config.OPT)))",
            "    return builder(self, **kw)",
            "codegen.CPUCodegen._pass_builder = spy",
            "import engine.kernels",
            "from numba import njit",
            "assert njit(lambda x: x + 1)(1) == 2",
            "print(os.environ['NUMBA_OPT'], max(seen))",  # the cheap pass runs at 0, the full at OPT
        ])
        env = {k: v for k, v in os.environ.items() if k != "NUMBA_OPT"}
        if given is not None:
            env["NUMBA_OPT"] = given
        return subprocess.run([sys.executable, "-c", code], env=env, check=True,
                              capture_output=True, text=True).stdout.split()

    assert OPT_LEVEL == "1"
    for first in ("import numba", "import engine"):
        assert run(first, None) == ["1", "1"]
        assert run(first, "3") == ["3", "3"]
    # numba imported first: set_up_numba reloads its configuration before it creates the code
    # generator (whose target machine takes the level once)
    code = ("import os, numba\nfrom numba.core import config\nbefore = int(config.OPT)\n"
            "from engine.numba_setup import set_up_numba\nset_up_numba()\n"
            "print(before, int(config.OPT))")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_OPT"}
    out = subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True,
                         text=True).stdout.split()
    assert out == ["3", "1"]


_CACHED_FUNCTION = """from numba import njit

@njit(cache=True)
def f(x):
    return x * 2 + 1
"""
_SPECIALISATIONS = ("int8", "int16", "int32", "int64", "uint8", "uint16", "float32", "float64")


def _cache_entries(folder, module_folder) -> list[tuple[tuple, tuple]]:
    """(index key's argument types, data file's signature's argument types) of every entry of
    numba's cache index in ``folder`` (one function's, from a module in ``module_folder``)."""
    import pickle

    (index,) = folder.glob("*.nbi")
    with open(index, "rb") as f:
        pickle.load(f)  # numba's version
        _stamp, overloads = pickle.loads(f.read())
    sys.path.insert(0, str(module_folder))  # the data's function descriptor names its module
    try:
        return [(tuple(key[0]), tuple(pickle.loads((folder / name).read_bytes())[3].args))
                for key, name in overloads.items()]
    finally:
        sys.path.remove(str(module_folder))


def _cached_function_env(tmp_path):
    import os

    from conftest import ROOT

    (tmp_path / "cachedfn.py").write_text(_CACHED_FUNCTION)
    return dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"),
                PYTHONPATH=os.pathsep.join([str(ROOT), str(tmp_path)]))


def test_processes_compiling_one_function_at_once_keep_every_specialisation(tmp_path):
    """Eight processes, started together after their imports, each compile and save one
    specialisation of one cached function into one folder: the index holds all eight, each
    naming the data file of its own signature (numba alone lost one or two of eight in five
    of six trials: engine.numba_setup.safe_cache_writes)."""
    import time

    env = _cached_function_env(tmp_path)
    go = tmp_path / "go"
    code = ("import sys, time, numpy as np\nimport engine.kernels\nimport cachedfn\n"
            f"while not __import__('os').path.exists({str(go)!r}): time.sleep(0.005)\n"
            "print(repr(cachedfn.f(getattr(np, sys.argv[1])(3))))")
    procs = [subprocess.Popen([sys.executable, "-c", code, t], env=env, stdout=subprocess.PIPE,
                              text=True) for t in _SPECIALISATIONS]
    time.sleep(3.0)  # imports done: the compiles and saves start at once
    go.touch()
    outs = [p.communicate(timeout=120)[0].strip() for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert outs == ["7.0" if t.startswith("float") else "7" for t in _SPECIALISATIONS]
    (folder,) = {p.parent for p in (tmp_path / "cache").rglob("*.nbi")}
    entries = _cache_entries(folder, tmp_path)
    assert sorted(str(key[0]) for key, _ in entries) == sorted(_SPECIALISATIONS)
    assert all(key == data for key, data in entries)


def test_a_cache_entry_naming_another_specialisations_file_is_compiled_again(tmp_path):
    """An index whose two entries name each other's data files (what numba's unlocked saves
    leave when they interleave): a process loads neither wrong file, compiles both again
    (numba alone ran the float64 code for the int64 call: 7.0), and saves them right."""
    import pickle

    from numba.core.serialize import dumps

    env = _cached_function_env(tmp_path)
    code = ("import numpy as np\nimport engine.kernels\nimport cachedfn\n"
            "print(repr(cachedfn.f(np.int64(3))), repr(cachedfn.f(3.0)))")
    run = lambda: subprocess.run([sys.executable, "-c", code], env=env, check=True,  # noqa: E731
                                 capture_output=True, text=True).stdout.split()
    assert run() == ["7", "7.0"]
    (index,) = (tmp_path / "cache").rglob("*.nbi")
    with open(index, "rb") as f:
        version = pickle.load(f)
        stamp, overloads = pickle.loads(f.read())
    a, b = overloads
    overloads[a], overloads[b] = overloads[b], overloads[a]
    with open(index, "wb") as f:
        pickle.dump(version, f, protocol=-1)
        f.write(dumps((stamp, overloads)))
    assert any(key != data for key, data in _cache_entries(index.parent, tmp_path))
    assert run() == ["7", "7.0"]
    entries = _cache_entries(index.parent, tmp_path)
    assert len(entries) == 2 and all(key == data for key, data in entries)


def test_the_cache_folder_lock_excludes_other_processes_and_never_fails_a_save(tmp_path,
                                                                             monkeypatch):
    """While _folder_lock holds a folder, another process cannot flock it; a folder that is
    missing, or a file system that refuses the lock (ENOLCK), runs the block unlocked."""
    import errno
    import fcntl

    from engine.numba_setup import _folder_lock

    probe = ("import fcntl, os, sys\nfd = os.open(sys.argv[1], os.O_RDONLY)\n"
             "try:\n    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)\n    print('free')\n"
             "except BlockingIOError:\n    print('held')")
    try_lock = lambda: subprocess.run([sys.executable, "-c", probe, str(tmp_path)],  # noqa: E731
                                      check=True, capture_output=True, text=True).stdout.strip()
    with _folder_lock(str(tmp_path)):
        assert try_lock() == "held"
    assert try_lock() == "free"
    ran = []
    with _folder_lock(str(tmp_path / "missing")):
        ran.append("missing")

    def refuse(fd, operation):
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(fcntl, "flock", refuse)
    with _folder_lock(str(tmp_path)):
        ran.append("refused")
    assert ran == ["missing", "refused"]


def test_numba_flags_compare_and_hash_as_numba_defines_them():
    """After :func:`faster_flag_comparison`, compile flags (numba's ``Flags``) compare equal
    exactly when numba's definition, ``values() == values()``, says so, and equal flags hash
    alike: on flags built with options set, set to their defaults and deleted, and on every
    flags object real compiles (parallel, fastmath, nogil, inlining) left in memory."""
    import gc
    import itertools

    import numba
    import numpy as np
    from numba.core.compiler import Flags
    from numba.core.cpu import ParallelOptions

    from engine.numba_setup import faster_flag_comparison

    assert faster_flag_comparison() is True  # the installed numba is in the checked range
    assert faster_flag_comparison() is True  # a second call leaves the first's methods

    def parallel_sum(a):
        s = 0.0
        for i in numba.prange(a.shape[0]):
            s += a[i]
        return s

    def scaled(a):
        return np.zeros_like(a) * 2.0 + a[0]

    a = np.arange(8.0)
    for options in ({"parallel": True}, {"fastmath": True}, {"nogil": True}, {}):
        assert numba.njit(**options)(parallel_sum)(a) == 28.0
        assert numba.njit(**options)(scaled)(a)[0] == 0.0

    built = [Flags() for _ in range(8)]
    built[1].nrt = True
    built[2].nrt = True
    built[2].release_gil = False  # explicitly the default: equal to built[1]
    built[3].auto_parallel = ParallelOptions(True)
    built[4].auto_parallel = ParallelOptions(True)
    built[5].error_model = "numpy"
    built[6].error_model = "numpy"
    built[6].release_gil = True
    built[7].nrt = True
    del built[7].nrt  # back to unset: equal to Flags()
    seen = [obj for obj in gc.get_objects() if type(obj) is Flags][:300]
    assert len(seen) > len(built)
    flags = built + seen
    equal_pairs = 0
    for x, y in itertools.product(flags, repeat=2):
        expected = x.values() == y.values()
        assert (x == y) is expected, (x, y)
        assert (x != y) is not expected
        if expected:
            assert hash(x) == hash(y)
            equal_pairs += x is not y
    assert built[1] == built[2] and built[7] == built[0] and built[3] == built[4]
    assert built[5] != built[6] and built[0] != built[1]
    assert equal_pairs > 20


def test_the_program_holds_the_collector_off_until_numba_is_set_up(tmp_path):
    """``main()`` without argv (the program) renders with start-up's objects frozen and the
    collector on; ``main([...])`` in-process leaves the collector as it was; the program
    uses one OpenBLAS thread unless told otherwise."""
    import os
    from pathlib import Path

    scene = Path(__file__).resolve().parents[1] / "data" / "scenes" / "spheres.toml"
    code = "\n".join([
        "import gc, os, sys",
        "from engine import cli, numba_setup",
        "held = []",
        "set_up = numba_setup.set_up_numba",
        "numba_setup.set_up_numba = lambda: (held.append(gc.isenabled()), set_up())",
        "sys.argv = ['spectrashade', 'render', sys.argv[1], '-o', sys.argv[2], '-q',",
        "            '--width', '16', '--height', '12']",
        "assert cli.main() == 0",
        "print(held[0], gc.isenabled(), gc.get_freeze_count() > 0, os.environ['OPENBLAS_NUM_THREADS'])",
        "gc.unfreeze()",
        "assert cli.main(sys.argv[1:]) == 0",
        "print(gc.isenabled(), gc.get_freeze_count())",
    ])
    for given, threads in ((None, "1"), ("2", "2")):
        env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
        if given is not None:
            env["OPENBLAS_NUM_THREADS"] = given
        out = subprocess.run([sys.executable, "-c", code, str(scene), str(tmp_path / "s.png")],
                             env=env, check=True, capture_output=True, text=True).stdout.split("\n")
        assert out[0] == f"False True True {threads}"
        assert out[1] == "True 0"


def test_the_collector_runs_less_often_only_while_numba_compiles():
    """numba_setup.collect_less_while_compiling: from the outermost compile's start to its
    end (a callee compiled inside its caller, a compile that fails) the collector's
    thresholds are COMPILE_GC_THRESHOLDS; before, between and after, the process's own
    (here a custom set, which must come back as it was, not as Python's default)."""
    code = "\n".join([
        "import gc",
        "import numba",
        "from numba.core import event",
        "from engine import numba_setup",
        "gc.set_threshold(1234, 5, 6)",
        "numba_setup.set_up_numba()",
        "assert numba_setup.collect_less_while_compiling()  # once: a second call adds none",
        "seen = []",
        "class Probe(event.Listener):",
        "    def on_start(self, ev): seen.append(('start', ev.data['dispatcher'].py_func.__name__, gc.get_threshold()))",
        "    def on_end(self, ev): seen.append(('end', ev.data['dispatcher'].py_func.__name__, gc.get_threshold()))",
        "event.register('numba:compile', Probe())",
        "@numba.njit",
        "def inner(x): return x * 2",
        "@numba.njit",
        "def outer(x): return inner(x) + 1",
        "@numba.njit",
        "def broken(x): return x.no_such_attribute",
        "assert outer(3) == 7",
        "print(gc.get_threshold())",
        "try:",
        "    broken(1)",
        "except numba.core.errors.TypingError:",
        "    pass",
        "print(gc.get_threshold())",
        "print(seen)",
    ])
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True).stdout.splitlines()
    from engine.numba_setup import COMPILE_GC_THRESHOLDS
    assert out[0] == out[1] == "(1234, 5, 6)"
    during = COMPILE_GC_THRESHOLDS
    assert eval(out[2]) == [("start", "outer", during), ("start", "inner", during),
                            ("end", "inner", during), ("end", "outer", (1234, 5, 6)),
                            ("start", "broken", during), ("end", "broken", (1234, 5, 6))]


_LEAN_RENDER = """
import sys
import numpy as np
from engine import kernels, load_scene, numba_setup, render
from numba.core import caching
from numba.core.runtime import nrtdynmod
if sys.argv[3] != "lean":  # numba's own loads, each after its CPU-target refresh
    caching.Cache.load_overload = caching.Cache.load_overload._numba_original
    numba_setup.lean_cache_loads = lambda: False  # what set_up_numba does on another numba
    nrtdynmod.compile_nrt_functions = nrtdynmod.compile_nrt_functions._numba_original
result = render(load_scene(sys.argv[1]), width=24, height=16)
np.save(sys.argv[2], result.xyz)
misses = sum(sum(kernels.kernel(name).stats.cache_misses.values()) for name in kernels.KERNELS)
print("numba.np.arraymath" in sys.modules, "numba.np.arrayobj" in sys.modules, misses,
      numba_setup._runtime_from_cache[0])
"""


def test_cached_kernels_load_without_numbas_refresh_to_the_same_image(tmp_path):
    """With every kernel cached, a fresh process renders without numba's CPU-target refresh
    (numba_setup.lean_cache_loads: the refresh imports numba.np.arraymath, among others, and
    no kernel is compiled), without importing the modules of numba's functions compiled
    into the kernels (lean_environments) and with numba's runtime functions loaded rather
    than compiled (cached_runtime), to the image a process that loads the kernels numba's own way
    renders, bit for bit: the demo (the lean shading pass) and stained_glass (textures and
    transmission: the full one). The first process compiles what is not cached yet."""
    import numpy as np

    from conftest import SCENES

    for scene in ("spheres.toml", "stained_glass.toml"):
        printed, images = {}, {}
        for mode in ("lean", "numba", "lean"):  # the first fills the caches if need be
            out = tmp_path / f"{scene}-{mode}.npy"
            printed[mode] = subprocess.run(
                [sys.executable, "-c", _LEAN_RENDER, str(SCENES / scene), str(out), mode],
                check=True, capture_output=True, text=True, timeout=600).stdout.split()
            images[mode] = np.load(out)
        # lean: no refresh, nor numba's array code for its functions' environments
        # (numba_setup.lean_environments)
        # and numba's runtime functions loaded, not compiled (numba_setup.cached_runtime)
        assert printed["lean"] == ["False", "False", "0", "True"], (scene, printed)
        assert printed["numba"][:2] == ["True", "True"], (scene, printed)
        assert printed["numba"][3] == "False", (scene, printed)
        assert images["lean"].tobytes() == images["numba"].tobytes(), scene


def test_lean_cache_loads_register_every_symbol_numba_registers():
    """numba_setup.lean_cache_loads registers, before a kernel's machine code is loaded, the
    symbols numba's CPU-target refresh would: the runtime's (nrt.py), the hash secret
    (hashing.py, on import), and those registered when the target context is made (base.py,
    externals.py) or the threading layer starts (parallel.py, the kernel's reload_init). A
    numba that registers symbols anywhere else fails here, before a missing symbol could end
    a process."""
    from pathlib import Path

    import numba

    root = Path(numba.__file__).parent
    sites = sorted(str(path.relative_to(root)) for path in root.rglob("*.py")
                   if "tests" not in path.parts and "add_symbol(" in path.read_text())
    assert sites == ["core/base.py", "core/externals.py", "core/runtime/nrt.py",
                     "cpython/hashing.py", "np/ufunc/parallel.py"]


_LAZY_LINKING = """
import sys
import numpy as np
import llvmlite.binding as ll
from numba import njit
from numba.core import codegen
from engine import load_scene, render
from engine.kernels.raster import camera_coordinates
from engine.numba_setup import elf_defined_symbols
loaded = {}  # library name -> (machine code, bitcode, whether the bitcode was left unparsed)
lean_unserialize = codegen.CPUCodeLibrary.__dict__["_unserialize"].__func__
def recording(cls, codegen_, state):
    library = lean_unserialize(cls, codegen_, state)
    if state[1] == "object":
        loaded[state[0]] = (*state[2], library._shared_module is None)
    return library
codegen.CPUCodeLibrary._unserialize = classmethod(recording)
points = np.arange(12.0).reshape(4, 3)
eye, right, up, forward = np.array([0.5, -1.0, 2.0]), np.eye(3)[0], np.eye(3)[1], np.eye(3)[2]
direct = camera_coordinates(points, eye, right, up, forward)
for scene in sys.argv[1:]:
    render(load_scene(scene), width=24, height=16)
# the symbols each loaded kernel's machine code defines, read from its ELF symbol table, are
# those its bitcode defines
for name, (machine_code, bitcode, unparsed) in loaded.items():
    module = ll.parse_bitcode(bitcode)
    defined = {g.name for group in (module.functions, module.global_variables)
               for g in group if not g.is_declaration}
    assert unparsed and elf_defined_symbols(machine_code) == defined, name
library = next(iter(camera_coordinates.overloads.values())).library
lazy = "_spectrashade_bitcode" in library.__dict__ and library._shared_module is None
@njit
def via(points, eye, right, up, forward):  # links camera_coordinates' library: parses it
    return camera_coordinates(points, eye, right, up, forward) * 2.0
linked = via(points, eye, right, up, forward)
print(len(loaded), lazy, library._shared_module is not None, np.array_equal(linked, direct * 2.0))
"""


def test_loaded_kernels_parse_their_linking_bitcode_only_when_a_compile_links_them():
    """A kernel loaded from the cache (numba_setup.lazy_linking_modules) keeps the bitcode
    numba caches for linking unparsed, and the symbols its machine code defines are read from
    the ELF symbol table: for every kernel the demo and stained_glass load, the same names
    as the bitcode's defined functions and globals. A function compiled afterwards that calls
    a loaded kernel links it (the bitcode parsed then) and computes what the kernel does. The
    first process fills the cache."""
    from conftest import SCENES

    scenes = [str(SCENES / "spheres.toml"), str(SCENES / "stained_glass.toml")]
    runs = [subprocess.run([sys.executable, "-c", _LAZY_LINKING, *scenes], check=True,
                           capture_output=True, text=True, timeout=600).stdout.split()
            for _ in range(2)]
    checked, lazy, parsed, same = runs[1]
    # the demo's and stained_glass's kernels and camera_coordinates (small meshes take the
    # numpy forms of the other per-vertex and per-face maps and of the binning,
    # kernels.NUMPY_BELOW)
    assert int(checked) >= 9
    assert (lazy, parsed, same) == ("True", "True", "True"), runs


def test_elf_defined_symbols_refuses_what_is_not_a_64_bit_little_endian_elf():
    from engine.numba_setup import elf_defined_symbols

    assert elf_defined_symbols(b"") is None
    assert elf_defined_symbols(b"MZ" + bytes(100)) is None
    assert elf_defined_symbols(b"\x7fELF\x01\x01" + bytes(100)) is None  # 32-bit
    import struct

    header = bytearray(64)  # section headers said to lie past the end of the bytes
    header[:6] = b"\x7fELF\x02\x01"
    struct.pack_into("<Q", header, 0x28, 1000)
    struct.pack_into("<HH", header, 0x3A, 64, 3)
    assert elf_defined_symbols(bytes(header)) is None
    struct.pack_into("<HH", header, 0x3A, 64, 0)  # no sections: nothing defined
    assert elf_defined_symbols(bytes(header)) == set()


def test_linking_modules_are_left_to_numba_when_its_source_is_not_the_expected_one(monkeypatch):
    from numba.core import codegen

    import engine.kernels  # noqa: F401  (installs the patch)
    import engine.numba_setup as setup

    cls = codegen.CPUCodeLibrary
    patched = cls.__dict__["_unserialize"].__func__
    assert patched._spectrashade
    monkeypatch.setattr(cls, "_unserialize", classmethod(patched._numba_original))
    monkeypatch.setattr(cls, "_get_module_for_linking",
                        cls._get_module_for_linking._numba_original)
    monkeypatch.setattr(setup, "_PARSE_SHARED", "a_line_numba_does_not_have()")
    assert setup.lazy_linking_modules() is False
    assert cls.__dict__["_unserialize"].__func__ is patched._numba_original


def test_numba_disable_jit_renders_the_same_image_as_the_kernels(tmp_path):
    """With NUMBA_DISABLE_JIT=1 (numba's debugging mode: the kernels run as Python)
    ``spectrashade render`` of the demo succeeds without the compile notice, and the image is
    bit for bit the compiled kernels' (error_model="numpy" and no fastmath: the same float64
    operations); threads.uncounted is then the array itself."""
    import os

    import numpy as np

    from conftest import SCENES
    from engine import load_scene, render

    scene = SCENES / "spheres.toml"
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    run = subprocess.run([sys.executable, "-m", "engine.cli", "render", str(scene), "-o",
                          str(tmp_path / "d.png"), "--width", "12", "--height", "9"],
                         env=env, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert "compiling" not in run.stderr and (tmp_path / "d.png").is_file()
    code = ("import sys, warnings, numpy as np\nwarnings.simplefilter('ignore', RuntimeWarning)\n"
            "from engine import load_scene, render\n"
            "np.save(sys.argv[2], render(load_scene(sys.argv[1]), width=12, height=9).xyz)\n")
    subprocess.run([sys.executable, "-c", code, str(scene), str(tmp_path / "xyz.npy")],
                   env=env, check=True, capture_output=True, timeout=600)
    expected = render(load_scene(scene), width=12, height=9).xyz
    assert np.load(tmp_path / "xyz.npy").tobytes() == expected.tobytes()


_OUTSIDE_KERNELS = """
import sys
sys.path.insert(0, sys.argv[1])
import engine.kernels
import doubled
print(doubled.f(20), "numba.np.arraymath" in sys.modules, sum(doubled.f.stats.cache_hits.values()))
"""


def test_functions_outside_the_kernels_load_the_way_numba_loads_them(tmp_path):
    """A cached function of another module loads after numba's refresh, as numba does: the
    engine's lean loads are for its kernels only (their symbols are known)."""
    import os

    (tmp_path / "doubled.py").write_text(_CACHED_FUNCTION)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    runs = [subprocess.run([sys.executable, "-c", _OUTSIDE_KERNELS, str(tmp_path)], env=env,
                           check=True, capture_output=True, text=True).stdout.split()
            for _ in range(2)]
    assert runs == [["41", "True", "0"], ["41", "True", "1"]]


def test_cache_loads_are_left_to_numba_when_its_source_is_not_the_expected_one(monkeypatch):
    from numba.core import caching

    import engine.kernels  # noqa: F401  (installs the patch)
    import engine.numba_setup as setup

    patched = caching.Cache.load_overload
    assert patched._spectrashade
    monkeypatch.setattr(caching.Cache, "load_overload", patched._numba_original)
    monkeypatch.setattr(setup, "_LOAD_REFRESH", "a_line_numba_does_not_have()")
    assert setup.lean_cache_loads() is False
    assert caching.Cache.load_overload is patched._numba_original


_INLINED = '''
import numpy as np
from numba import njit
import engine.kernels  # installs faster_inlining at the first compile
from numba.core.inline_closurecall import InlineWorker

@njit(inline="always")
def clipped_sum(a, lo, hi):  # several blocks: a loop and branches
    s = 0.0
    for i in range(a.shape[0]):
        v = a[i]
        if v < lo:
            v = lo
        elif v > hi:
            v = hi
        s += v * v if v > 0 else -v
    return s

@njit
def twice(a):  # two call sites: two copies of the callee
    return clipped_sum(a, -1.0, 2.0) + clipped_sum(a[::-1], 0.0, 1.0) * 3.0

a = np.linspace(-3.0, 4.0, 29)
value = repr(twice(a))  # the first compile installs the patch (numba_setup.at_first_refresh)
print(getattr(InlineWorker.inline_ir, "_spectrashade", False), value)
'''


def test_inlined_functions_compile_to_the_same_results_with_one_copy_memo(tmp_path):
    """faster_inlining (one deepcopy memo for all the blocks of an inlined function's IR) is
    installed at the first compile of a process that imported the kernels, and compiles an
    inlined helper with loops and branches, at two call sites, to what numba's own inlining
    (a process without the engine) gives and to the sum in Python."""
    import numpy as np

    def clipped_sum(a, lo, hi):
        return sum(float(v) * float(v) if v > 0 else -float(v) for v in np.clip(a, lo, hi))

    a = np.linspace(-3.0, 4.0, 29)
    expected = clipped_sum(a, -1.0, 2.0) + clipped_sum(a[::-1], 0.0, 1.0) * 3.0
    results = {}
    for plain in (False, True):
        code = _INLINED
        if plain:  # numba alone
            code = code.replace("import engine.kernels", "pass")
        env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / f"cache-{plain}"))
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                             text=True, check=True, timeout=300).stdout.split()
        results[plain] = out
    assert results[False][0] == "True" and results[True][0] == "False"
    assert results[False][1] == results[True][1]
    assert abs(float(results[False][1]) - expected) <= 1e-12 * abs(expected)


def test_inlining_is_left_to_numba_when_its_source_is_not_the_expected_one(monkeypatch):
    from numba.core.inline_closurecall import InlineWorker

    import engine.kernels  # noqa: F401  (installs the patch)
    import engine.numba_setup as setup

    assert setup.faster_inlining() is True
    patched = InlineWorker.inline_ir
    assert patched._spectrashade
    monkeypatch.setattr(InlineWorker, "inline_ir", patched._numba_original)
    monkeypatch.setattr(setup, "_COPY_BLOCK", "new_block = a_line_numba_does_not_have()")
    assert setup.faster_inlining() is False
    assert InlineWorker.inline_ir is patched._numba_original


def test_lean_environments_keep_the_constants_and_pickle_as_numbas(monkeypatch):
    """While a kernel loads (numba_setup.lean_environments), the environment of a numba
    module not imported gets its name as globals and its constants, is memoised under its
    name and pickles by reference to numba's ``_rebuild_env``; one of an imported module, or
    any outside a load, is numba's (which imports the module)."""
    import pickle

    from numba.core import environment

    import engine.kernels  # noqa: F401  (installs the patch)
    import engine.numba_setup as setup

    rebuild = environment._rebuild_env
    assert rebuild._spectrashade
    absent = "numba.spectrashade_never_imported"
    monkeypatch.setattr(setup, "_lean_load", [True])
    env = rebuild(absent, [1.5, "raised"], "spectrashade-test-env-1")
    assert env.globals == {"__name__": absent} and list(env.consts) == [1.5, "raised"]
    assert env.env_name == "spectrashade-test-env-1"
    assert environment.lookup_environment("spectrashade-test-env-1") is env
    assert rebuild(absent, [], "spectrashade-test-env-1") is env  # memoised, as numba's
    imported = rebuild("numba.core.environment", [7], "spectrashade-test-env-2")
    assert imported.globals is environment.__dict__ and list(imported.consts) == [7]
    data = pickle.dumps(env)
    assert b"numba.core.environment" in data and b"engine" not in data
    assert pickle.loads(data) is env
    monkeypatch.setattr(setup, "_lean_load", [False])
    with pytest.raises(ModuleNotFoundError, match=absent):
        rebuild(absent, [], "spectrashade-test-env-3")


@pytest.mark.parametrize("module, name, install, text", [
    ("numba.core.environment", "_rebuild_env", "lean_environments", "_IMPORT_FOR_GLOBALS"),
    ("numba.core.runtime.nrtdynmod", "compile_nrt_functions", "cached_runtime",
     "_COMPILE_RUNTIME")])
def test_numba_functions_are_left_to_numba_when_their_source_is_not_the_expected_one(
        monkeypatch, module, name, install, text):
    """numba_setup's patches of numba's module functions (environments, runtime) install
    nothing when the function's source lacks the line they were written against."""
    import importlib

    import engine.kernels  # noqa: F401  (installs the patches)
    import engine.numba_setup as setup

    found = importlib.import_module(module)
    patched = getattr(found, name)
    assert patched._spectrashade
    monkeypatch.setattr(found, name, patched._numba_original)
    monkeypatch.setattr(setup, text, "a_line_numba_does_not_have()")
    assert getattr(setup, install)() is False
    assert getattr(found, name) is patched._numba_original


def test_numba_is_imported_as_numba_imports_itself_when_its_source_is_not_the_expected_one(
        tmp_path):
    """import_numba leaves scipy and yaml to numba when numba's probes of them read
    otherwise (here: with the expected text changed), and leaves no stand-in behind either
    way."""
    code = "\n".join([
        "import sys",
        "from engine import numba_setup",
        "if sys.argv[1] == 'changed':",
        "    numba_setup._SCIPY_PROBE = numba_setup._YAML_PROBE = 'not in numba'",
        "numba_setup.import_numba()",
        "from numba.core import config",
        "print('scipy' in sys.modules, type(config.yaml).__name__,",
        "      isinstance(sys.modules.get('yaml'), numba_setup._LazyModule))",
    ])
    out = {mode: subprocess.run([sys.executable, "-c", code, mode], check=True,
                                capture_output=True, text=True).stdout.split()
           for mode in ("as is", "changed")}
    assert out["as is"] == ["False", "_LazyModule", "False"]
    assert out["changed"] == ["True", "module", "False"]


_RUNTIME = """
import numpy as np
from engine import numba_setup
from engine.kernels.raster import camera_coordinates
points = np.arange(12.0).reshape(4, 3)
out = camera_coordinates(points, np.zeros(3), np.eye(3)[0], np.eye(3)[1], np.eye(3)[2])
from numba.core.registry import cpu_target
print(numba_setup._runtime_from_cache[0], out.tolist() == points.tolist(),
      numba_setup._runtime_file(cpu_target.target_context)[0])
"""


def test_numbas_runtime_functions_are_compiled_once_and_a_bad_file_is_replaced(tmp_path):
    """numba_setup.cached_runtime: a process whose file of numba's runtime functions holds
    garbage, or another key, compiles them and writes the file; the next loads it (and a
    kernel computes as before: camera coordinates with the identity basis at the origin).
    In a cache folder of its own: any other process that starts numba's runtime in the
    shared one would mend a bad file there before this test's next process reads it."""
    import hashlib
    import os
    import pickle

    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))

    def run():
        return subprocess.run([sys.executable, "-c", _RUNTIME], check=True, capture_output=True,
                              text=True, timeout=600, env=env).stdout.split()

    path = run()[2]  # the file of this numba, llvmlite, CPU and settings; the kernel compiled
    assert os.path.basename(path).startswith("numba-runtime-")
    assert path.startswith(str(tmp_path / "cache")) and os.path.isfile(path)
    for bad in (b"not a pickle", pickle.dumps({"key": "another numba", "state": None})):
        tmp = path + ".test-tmp"
        with open(tmp, "wb") as f:
            f.write(bad)
        os.replace(tmp, path)  # whole, for any process reading it meanwhile
        assert run() == ["False", "True", path]
        with open(path, "rb") as f:
            stored = pickle.load(f)
        assert hashlib.sha256(stored["key"].encode()).hexdigest()[:16] in path
        assert stored["state"][0] == "nrt" and stored["state"][1] == "object"
        assert run() == ["True", "True", path]


_EXIT_FROZEN = """
import atexit, gc, sys
# registered before the program's own handlers, so it runs after them (atexit is LIFO)
atexit.register(lambda: print(len(gc.get_objects()), gc.get_freeze_count() > 0))
from engine import cli
sys.argv = ["spectrashade", "render", sys.argv[1], "-o", sys.argv[2], "-q",
            "--width", "32", "--height", "24"]
sys.exit(cli.main())
"""


def test_the_program_leaves_nothing_for_the_collector_at_exit(tmp_path):
    """The program (cli.main without argv) freezes what it holds when it exits
    (cli._freeze_at_exit), so the interpreter's final collection scans nothing: after a
    render, no object is left in the collector's generations (8775 were, unfrozen). An
    in-process call with a list registers nothing."""
    from conftest import SCENES

    out = subprocess.run([sys.executable, "-c", _EXIT_FROZEN, str(SCENES / "spheres.toml"),
                          str(tmp_path / "a.png")], check=True, capture_output=True,
                         text=True, timeout=600).stdout.split()
    assert out == ["0", "True"], out
    assert (tmp_path / "a.png").stat().st_size > 0
    import atexit

    from engine import cli

    registered = []
    real_register = atexit.register

    def register(function, *args, **kwargs):
        registered.append(function)
        return real_register(function, *args, **kwargs)

    atexit.register = register
    try:
        assert cli.main(["render", str(SCENES / "spheres.toml"), "-o",
                         str(tmp_path / "b.png"), "-q", "--width", "32", "--height", "24"]) == 0
    finally:
        atexit.register = real_register
    assert cli._freeze_at_exit not in registered


def test_a_worker_that_compiled_exits_with_status_0(monkeypatch):
    """The real worker program (forced to start on a warm cache: it loads the kernels)
    exits with status 0 through os._exit, the render waits for it and its image is the
    in-process one."""
    import numpy as np

    from conftest import SCENES
    from engine import compile_ahead, load_scene, render

    scene = load_scene(SCENES / "spheres.toml")
    expected = render(scene, width=48, height=36)
    started = _patched_worker(monkeypatch, compile_ahead._WORKER_CODE)
    got = render(scene, width=48, height=36)
    assert len(started) == 1 and started[0].process.returncode == 0
    assert np.array_equal(got.xyz, expected.xyz) and np.array_equal(got.rgb, expected.rgb)


def test_the_worker_collects_at_compile_thresholds_and_freezes_its_start_up():
    """The worker program (fed its payload on stdin as compile_ahead.start does, stdin kept
    open) runs the collector at numba_setup.COMPILE_GC_THRESHOLDS for its whole life and
    freezes what its start-up made before compiling; it says the points' kernel is done and
    exits 0 (os._exit). On a warm cache: it loads the kernels."""
    import pickle
    import struct

    from conftest import SCENES
    from engine import compile_ahead, load_scene, render
    from engine.numba_setup import COMPILE_GC_THRESHOLDS

    scene = load_scene(SCENES / "spheres.toml")
    render(scene, width=8, height=6)  # the kernels cached
    code = compile_ahead._WORKER_CODE.replace(
        "main(); os._exit(0)",
        "main(); import gc; print(*gc.get_threshold(), gc.get_freeze_count() > 0, flush=True); "
        "os._exit(0)")
    assert code != compile_ahead._WORKER_CODE
    payload = pickle.dumps((scene, True, {}))
    process = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE,
                               stdout=subprocess.PIPE)
    try:
        process.stdin.write(struct.pack("<Q", len(payload)) + payload)
        process.stdin.flush()
        lines = [process.stdout.readline(), process.stdout.readline()]
        assert process.wait(timeout=600) == 0
    finally:
        process.kill()
        process.stdin.close()
        process.stdout.close()
    assert lines[0] == compile_ahead.POINTS_DONE, lines
    assert lines[1].decode().split() == [*map(str, COMPILE_GC_THRESHOLDS), "True"], lines


_CACHED_KERNEL = """
from numba import njit


@njit(cache=True)
def twice(x):
    return 2 * x
"""


def test_an_installed_packages_kernels_are_cached_in_numbas_user_folder(tmp_path, monkeypatch):
    """numba_setup.installed_kernels_cache: a kernel module of an installed package (no
    pyproject.toml above ``engine``) is cached in numba's user-wide folder, so that pip's
    uninstall leaves no ``site-packages/engine`` behind to shadow an editable install; the
    same module in a source checkout is cached beside it, in ``__pycache__``; other modules
    are left to numba's own locators; NUMBA_CACHE_DIR, when set, wins over both."""
    import importlib.util

    from numba.core import caching, config

    import engine.kernels  # noqa: F401 - its import installs the locator
    from engine import numba_setup

    site = tmp_path / "site"
    kernels_dir = site / "engine" / "kernels"
    kernels_dir.mkdir(parents=True)
    (kernels_dir / "fake.py").write_text(_CACHED_KERNEL)
    (tmp_path / "elsewhere.py").write_text(_CACHED_KERNEL)
    monkeypatch.setattr(numba_setup, "KERNELS_DIR", str(kernels_dir))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    monkeypatch.setattr(config, "CACHE_DIR", "")

    def cache_folder(path):
        spec = importlib.util.spec_from_file_location(f"m{abs(hash(str(path)))}", path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return caching.CompileResultCacheImpl(module.twice.py_func)._locator.get_cache_path()

    installed = cache_folder(kernels_dir / "fake.py")
    assert installed.startswith(str(tmp_path / "xdg" / "numba")), installed
    assert cache_folder(tmp_path / "elsewhere.py") == str(tmp_path / "__pycache__")
    (site / "pyproject.toml").write_text("[project]\nname = 'x'\n")
    assert cache_folder(kernels_dir / "fake.py") == str(kernels_dir / "__pycache__")
    monkeypatch.setattr(config, "CACHE_DIR", str(tmp_path / "chosen"))
    assert cache_folder(kernels_dir / "fake.py").startswith(str(tmp_path / "chosen"))
    assert numba_setup.installed_kernels_cache()  # already installed: not again
    assert sum(getattr(c, "_spectrashade", False) for c in caching.CacheImpl._locator_classes) == 1
