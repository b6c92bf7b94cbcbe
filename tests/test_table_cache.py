"""The on-disk cache of colour-science's tables (spectra/table_cache.py): it stores exactly what
colour-science computes, a change of version or a corrupt file only costs a recomputation,
and a render from a warm cache — which does not import colour-science — equals one from a
cold cache bit for bit."""

import os
import pickle
import subprocess
import sys
from pathlib import Path

import colour
import numpy as np
import pytest

from spectra import table_cache
from spectra.display import srgb_encoding

ROOT = Path(__file__).resolve().parents[1]
FULL = colour.SpectralShape(360, 830, 1)
OBSERVER = "CIE 1931 2 Degree Standard Observer"


@pytest.fixture
def fresh_cache(tmp_path, monkeypatch):
    """An empty cache folder for this test; the process's entries are forgotten before and
    after (other tests go on with the user's cache)."""
    monkeypatch.setenv(table_cache.ENV_VAR, str(tmp_path / "cache"))
    table_cache.clear_memory()
    yield tmp_path / "cache"
    table_cache.clear_memory()


def _bitwise_equal(a, b) -> bool:
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return a.shape == b.shape and np.array_equal(a.view(np.int64), b.view(np.int64))


def _from_disk(kind, key):
    """The entry as a new process reads it: from the file, not from this process's memory."""
    table_cache.clear_memory()
    return table_cache.cached(kind, key, lambda: pytest.fail(f"{kind} {key!r} was not stored"))


def test_stored_tables_are_colour_sciences_values_bit_for_bit(fresh_cache):
    from spectra.cmfs import cmfs
    from spectra.sources import _from_string, rgb_basis
    from spectra.srgb import _srgb_tables

    cmfs.cache_clear()
    rgb_basis.cache_clear()
    cmfs(OBSERVER)
    cmfs("CIE 2015 10 Degree Standard Observer", __import__("spectra").wavelength_range([370, 760]))
    _from_string("D65", where="")
    _from_string("blackbody:2300", where="")
    _from_string("colorchecker:neutral 5 (.70 D)", where="")
    rgb_basis()
    table_cache.cached("srgb", (), _srgb_tables)
    assert [p.name for p in fresh_cache.iterdir()] == [table_cache.cache_folder().name]

    # every value straight from colour-science, computed here
    expected_cmfs = colour.MSDS_CMFS[OBSERVER].copy().align(colour.SpectralShape(400, 700, 1)).values
    assert _bitwise_equal(_from_disk("cmfs", (OBSERVER, 400, 700)), expected_cmfs)
    cmf15 = colour.MSDS_CMFS["CIE 2015 10 Degree Standard Observer"]
    stored = _from_disk("cmfs", ("CIE 2015 10 Degree Standard Observer", 370, 760))
    assert _bitwise_equal(stored[:20], np.zeros((20, 3)))  # 370–389 nm: outside the 2015 table
    assert _bitwise_equal(stored[20:], cmf15.copy().align(colour.SpectralShape(390, 760, 1)).values)
    d65 = colour.SDS_ILLUMINANTS["D65"].copy().align(FULL).values
    values, interpolation, domain = _from_disk("string", "D65")
    assert _bitwise_equal(values, np.maximum(d65, 0.0)) and domain == (300.0, 780.0)
    values, interpolation, domain = _from_disk("string", "blackbody:2300")
    assert _bitwise_equal(values, colour.sd_blackbody(2300, FULL).values) and domain is None
    patch = colour.SDS_COLOURCHECKERS["ColorChecker N Ohta"]["neutral 5 (.70 D)"]
    values, interpolation, _ = _from_disk("string", "colorchecker:neutral 5 (.70 D)")
    assert interpolation == "sprague"
    assert _bitwise_equal(values, np.maximum(patch.copy().align(FULL).values, 0.0))
    srgb = colour.RGB_COLOURSPACES["sRGB"]
    tables = _from_disk("srgb", ())
    assert _bitwise_equal(tables["matrix_XYZ_to_RGB"], srgb.matrix_XYZ_to_RGB)
    assert _bitwise_equal(tables["whitepoint"], srgb.whitepoint)
    basis = colour.recovery.MSDS_BASIS_FUNCTIONS_sRGB_MALLETT2019
    rows = [np.maximum(colour.SpectralDistribution(basis.values[:, i], basis.wavelengths)
                       .align(FULL).values, 0.0)[40:341] for i in range(3)]
    assert _bitwise_equal(_from_disk("rgb basis", (400, 700)), rows)
    cmfs.cache_clear()
    rgb_basis.cache_clear()


def test_rgb_uplift_from_the_cache_equals_mallett2019(fresh_cache):
    from spectra import resolve_spectrum

    rgb = [0.15, 0.35, 1.0]
    first = resolve_spectrum({"rgb": rgb}).full
    table_cache.clear_memory()
    again = resolve_spectrum({"rgb": rgb}).full
    sd = colour.recovery.RGB_to_sd_Mallett2019(np.array(rgb))
    expected = np.clip(np.maximum(sd.copy().align(FULL).values, 0.0), 0.0, 1.0)
    assert _bitwise_equal(first, expected) and _bitwise_equal(again, expected)


def test_a_version_change_starts_a_new_file(fresh_cache, monkeypatch):
    calls = []
    table_cache.cached("probe", 1, lambda: calls.append(1) or np.arange(3.0))
    old = table_cache.entry_path("probe", 1)
    monkeypatch.setattr(table_cache, "colour_version", lambda: "0.0.0-other")
    table_cache.clear_memory()
    assert table_cache.entry_path("probe", 1).parent != old.parent
    value = table_cache.cached("probe", 1, lambda: calls.append(2) or np.arange(4.0))
    assert calls == [1, 2] and value.shape == (4,)
    assert old.exists() and table_cache.entry_path("probe", 1).exists()


@pytest.mark.parametrize("stored", [{"key": "colour-science=0.1 numpy=1.0", "entry": ("probe", 1)},
                                    {"entry": ("probe", 2)}, {"key": None, "entry": ("probe", 1)}])
def test_a_file_holding_another_key_or_entry_is_ignored(fresh_cache, stored):
    path = table_cache.entry_path("probe", 1)
    path.parent.mkdir(parents=True)
    path.write_bytes(pickle.dumps({"key": table_cache.cache_key(), "value": "stale", **stored}))
    table_cache.clear_memory()
    assert table_cache.cached("probe", 1, lambda: "fresh") == "fresh"
    assert _from_disk("probe", 1) == "fresh"


@pytest.mark.parametrize("content", [b"", b"not a pickle", pickle.dumps([1, 2, 3])[:-2],
                                     pickle.dumps("a string")])
def test_a_corrupt_file_is_rebuilt_silently(fresh_cache, content):
    path = table_cache.entry_path("probe", "x")
    path.parent.mkdir(parents=True)
    path.write_bytes(content)
    table_cache.clear_memory()
    assert table_cache.cached("probe", "x", lambda: 42) == 42
    assert _from_disk("probe", "x") == 42
    assert [p.name for p in path.parent.iterdir()] == [path.name]  # no temporary file left


def test_an_unwritable_cache_folder_only_keeps_values_in_memory(tmp_path, monkeypatch):
    blocker = tmp_path / "a file"
    blocker.write_text("")
    monkeypatch.setenv(table_cache.ENV_VAR, str(blocker / "cache"))  # a folder inside a file
    table_cache.clear_memory()
    try:
        assert table_cache.cached("probe", 2, lambda: 7) == 7
        assert table_cache.cached("probe", 2, lambda: 8) == 7  # from memory
    finally:
        table_cache.clear_memory()


def test_cache_folder_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.delenv(table_cache.ENV_VAR, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert table_cache.cache_dir() == tmp_path / "xdg" / "spectrashade"
    monkeypatch.setenv(table_cache.ENV_VAR, str(tmp_path / "mine"))
    assert table_cache.cache_dir() == tmp_path / "mine"


def test_srgb_encoding_is_colour_sciences_bit_for_bit():
    x = np.concatenate([np.linspace(0.0, 1.0, 200_001), [0.0031308, np.nextafter(0.0031308, 1.0),
                                                          np.nextafter(0.0031308, 0.0), 5e-324],
                        np.random.default_rng(3).random(50_000) ** 4])
    assert _bitwise_equal(srgb_encoding(x), colour.cctf_encoding(x, function="sRGB"))
    image = np.random.default_rng(4).random((7, 5, 3))
    assert _bitwise_equal(srgb_encoding(image), colour.cctf_encoding(image, function="sRGB"))


_RENDER = """
import sys
import numpy as np
from engine import load_scene, render
result = render(load_scene({scene!r}), width=64, height=48)
np.save({out!r}, result.rgb)
print("colour" in sys.modules, "trimesh" in sys.modules, "scipy.interpolate" in sys.modules,
      "scipy.spatial" in sys.modules)
"""


def test_a_render_from_a_cold_cache_equals_one_from_a_warm_cache(tmp_path):
    """Two fresh processes on one empty cache folder: the first computes every table with
    colour-science (and trimesh's spheres) and stores them, the second reads them back and
    imports neither colour-science nor trimesh, nor their parts of scipy; their images are
    equal bit for bit."""
    env = dict(os.environ, **{table_cache.ENV_VAR: str(tmp_path / "cache"),
                              "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")})
    scene = str(ROOT / "data" / "scenes" / "spheres.toml")
    seen = []
    for run in ("cold", "warm"):
        code = _RENDER.format(scene=scene, out=str(tmp_path / f"{run}.npy"))
        out = subprocess.run([sys.executable, "-c", code], env=env, check=True,
                             capture_output=True, text=True).stdout.split()
        seen.append(out)
    assert seen[0][0] == "True"  # the cold run asked colour-science
    assert seen[1] == ["False"] * 4
    cold, warm = np.load(tmp_path / "cold.npy"), np.load(tmp_path / "warm.npy")
    assert cold.dtype == np.float32 and cold.shape == (48, 64, 3) and cold.max() > 0
    assert np.array_equal(cold.view(np.int32), warm.view(np.int32))


def test_importing_spectra_does_not_import_colour_science():
    code = "import spectra, spectra.sampling, spectra.colourspaces, spectra.display, sys; " \
           "print('colour' in sys.modules, 'scipy' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True).stdout.split()
    assert out == ["False", "False"]


@pytest.mark.parametrize("name, params", [("sphere", {}), ("sphere", {"subdivisions": 0, "radius": 2.5}),
                                          ("icosphere", {"subdivisions": 2, "radius": 0.9}),
                                          ("sphere", {"subdivisions": 5}),
                                          ("plane", {}), ("plane", {"size": 14.0, "subdivisions": 8})])
def test_primitives_without_trimesh_build_the_same_meshes(fresh_cache, name, params):
    """A scene's untextured plane or sphere skips trimesh (engine.meshes.primitive_arrays):
    the mesh is the one built from make_primitive's trimesh.Trimesh, bit for bit, from a cold
    and from a warm cache."""
    import trimesh

    from engine.meshes import MeshArrays, build_mesh, make_primitive, primitive_arrays

    matrix = np.array([[0.5, 0.1, 0.0, 1.0], [0.0, 2.0, 0.3, -1.0], [0.2, 0.0, 1.5, 0.5],
                       [0.0, 0.0, 0.0, 1.0]])
    for run in ("cold", "warm"):
        table_cache.clear_memory()
        arrays = primitive_arrays(name, params)
        assert isinstance(arrays, MeshArrays)
        for normals in ("angle", "average", "surface"):
            a = build_mesh(arrays, matrix=matrix, normals=normals)
            b = build_mesh(make_primitive(name, params), matrix=matrix, normals=normals)
            for field in ("vertices", "faces", "vertex_normals", "face_normals", "uvs", "polygons"):
                x, y = getattr(a, field), getattr(b, field)
                assert (x is None and y is None) or (x.dtype == y.dtype and np.array_equal(x, y)), field
            assert a.closed == b.closed
    if name != "plane":
        tm = trimesh.creation.icosphere(subdivisions=params.get("subdivisions", 3),
                                        radius=params.get("radius", 1.0))
        assert _bitwise_equal(arrays.vertices, tm.vertices)
        assert np.array_equal(arrays.faces, tm.faces)


def test_primitive_arrays_keep_make_primitives_errors():
    from engine.errors import SceneError
    from engine.meshes import primitive_arrays

    for name, params, message in [("sphere", {"radus": 2}, "unknown sphere parameter 'radus'"),
                                  ("sphere", {"subdivisions": 9}, "subdivisions"),
                                  ("plane", {"size": -1.0}, "size"), ("spher", {}, "unknown primitive"),
                                  ("sphere", [1, 2], "parameters must be a table")]:
        with pytest.raises(SceneError, match=message):
            primitive_arrays(name, params, where="scene.toml: object[0]")


def test_output_colourspace_tables_from_the_cache_are_colour_sciences(fresh_cache):
    from spectra import colourspaces

    for run in ("cold", "warm"):
        table_cache.clear_memory()
        colourspaces._matrix.cache_clear()
        m = colourspaces.xyz_to_rgb_matrix("ACEScg", "Bradford")
        white, chroma = colourspaces.white_xyz("acescg"), colourspaces.chromaticities("ACEScg")
        cs = colour.RGB_COLOURSPACES["ACEScg"]
        expected = colour.XYZ_to_RGB(np.eye(3), cs, illuminant=colourspaces.SCENE_WHITE_XY,
                                     chromatic_adaptation_transform="Bradford").T
        assert _bitwise_equal(m, expected)
        assert _bitwise_equal(white, colour.xy_to_XYZ(cs.whitepoint))
        assert chroma == tuple(float(v) for v in np.concatenate([np.ravel(cs.primaries),
                                                                 np.ravel(cs.whitepoint)]))
        assert colourspaces.adapts("ACEScg") and not colourspaces.adapts("sRGB")
    colourspaces._matrix.cache_clear()
