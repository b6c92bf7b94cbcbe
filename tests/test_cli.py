"""The ``spectrashade`` command line: in-process through ``engine.cli.main`` (fast) and once
as a subprocess. Exit status 0 on success, 2 on bad input with a one-paragraph message on
stderr and no traceback (DESIGN.md "Command line")."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import colour
import numpy as np
import OpenEXR
import pytest
from PIL import Image

from engine import load_scene, render
from engine.cli import main
from engine.errors import SceneError

ROOT = Path(__file__).resolve().parents[1]
CHECKER = ROOT / "data" / "scenes" / "colorchecker.toml"
SPHERES = ROOT / "data" / "scenes" / "spheres.toml"
SHAPE = colour.SpectralShape(400, 700, 1)
SMALL = ["--width", "66", "--height", "46"]


def run(argv, capsys):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def assert_clean_error(err: str, *needles: str):
    """One paragraph on stderr, no traceback, mentioning each needle."""
    text = err.strip()
    assert text, "no message on stderr"
    assert "Traceback" not in err
    assert "\n\n" not in text                  # a single paragraph
    for n in needles:
        assert n in text, text


def read_exr(path):
    with OpenEXR.File(str(path), separate_channels=True) as f:
        header = dict(f.header())
        channels = {name: np.array(ch.pixels) for name, ch in f.channels().items()}
    return channels, header


def box_centre_names(n):
    edges = np.linspace(399.5, 700.5, n + 1)
    centres = 0.5 * (edges[1:] + edges[:-1])
    return ["S0." + f"{c:.6f}".replace(".", ",") + "nm" for c in centres], centres


@pytest.fixture
def bad_scene(tmp_path):
    p = tmp_path / "broken scene.toml"
    p.write_text("[render]\nwidth = \"big\"\n")
    return p


# ----------------------------------------------------------------------------- render: PNG

def test_render_png_in_process(tmp_path, capsys):
    out = tmp_path / "x.png"
    code, stdout, err = run(["render", CHECKER, "-o", out, *SMALL, "--samples", "301"], capsys)
    assert code == 0, err
    assert str(out) in stdout
    with Image.open(out) as im:
        assert im.format == "PNG" and im.size == (66, 46) and im.mode == "RGB"
        pixels = np.asarray(im)
    # the white 9.5 patch (translate [-2.5, -1.5], 0.1 world units per pixel): column 8, row 38
    white = colour.SDS_COLOURCHECKERS["ColorChecker N Ohta"]["white 9.5 (.05 D)"].copy().align(SHAPE)
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"].copy().align(SHAPE)
    d65 = colour.SDS_ILLUMINANTS["D65"].copy().align(SHAPE)
    xyz = colour.sd_to_XYZ(white, cmfs, d65, method="Integration", shape=SHAPE) / 100
    rgb = colour.XYZ_to_RGB(xyz, colour.RGB_COLOURSPACES["sRGB"], illuminant=None,
                            chromatic_adaptation_transform=None)
    code_values = np.round(255 * colour.cctf_encoding(np.clip(rgb, 0, 1), "sRGB"))
    np.testing.assert_allclose(pixels[38, 8].astype(float), code_values, atol=1)
    assert not list(tmp_path.glob(".*tmp*"))   # no temporary file left behind


def test_render_quiet_prints_nothing(tmp_path, capsys):
    code, stdout, err = run(["render", CHECKER, "-o", tmp_path / "q.png", *SMALL, "-q"], capsys)
    assert code == 0 and stdout == "" and err == ""


def test_render_png_subprocess(tmp_path):
    out = tmp_path / "sub.png"
    proc = subprocess.run([sys.executable, "-m", "engine.cli", "render", str(CHECKER), "-o", str(out),
                           *SMALL], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr
    with Image.open(out) as im:
        assert im.size == (66, 46)


def test_bad_scene_subprocess_exit_2_without_traceback(tmp_path, bad_scene):
    proc = subprocess.run([sys.executable, "-m", "engine.cli", "render", str(bad_scene), "-o",
                           str(tmp_path / "x.png")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert_clean_error(proc.stderr, bad_scene.name, "render.width")
    assert not (tmp_path / "x.png").exists()


# ----------------------------------------------------------------------------- render: EXR

def test_render_spectral_exr(tmp_path, capsys):
    out = tmp_path / "x.exr"
    code, _, err = run(["render", CHECKER, "-o", out, "--exr-layout", "spectral", "--samples", "8",
                        *SMALL], capsys)
    assert code == 0, err
    channels, header = read_exr(out)
    names, centres = box_centre_names(8)
    assert set(channels) == set(names) | {"R", "G", "B"}
    assert header["spectralLayoutVersion"] == "1.0"
    assert "emissiveUnits" in header
    for name in channels:
        assert channels[name].shape == (46, 66)
        assert np.all(np.isfinite(channels[name]))
    # the preview channels are the render's linear sRGB
    r = render(load_scene(CHECKER), samples=8, width=66, height=46, spectrum=True)
    np.testing.assert_allclose(np.stack([channels[c] for c in "RGB"], -1), r.rgb, rtol=1e-6,
                               atol=1e-7)
    # the spectral channels are the per-sample radiance, in the order of the wavelengths
    spectral = np.stack([channels[n] for n in names], -1)
    ratio = spectral[r.spectrum > 1e-3] / r.spectrum[r.spectrum > 1e-3]
    np.testing.assert_allclose(ratio, ratio.flat[0], rtol=1e-5)   # one unit conversion factor
    np.testing.assert_allclose(r.wavelengths, centres)


def test_render_xyz_exr(tmp_path, capsys):
    out = tmp_path / "x.exr"
    code, _, err = run(["render", CHECKER, "-o", out, "--exr-layout", "xyz", *SMALL], capsys)
    assert code == 0, err
    channels, header = read_exr(out)
    assert set(channels) == {"X", "Y", "Z"}
    np.testing.assert_allclose(np.asarray(header["chromaticities"], float),
                               [1, 0, 0, 1, 0, 0, 1 / 3, 1 / 3], atol=1e-7)
    r = render(load_scene(CHECKER), width=66, height=46)
    np.testing.assert_allclose(np.stack([channels[c] for c in "XYZ"], -1), r.xyz, rtol=1e-6,
                               atol=1e-8)


def test_render_rgb_exr_default_layout(tmp_path, capsys):
    out = tmp_path / "x.exr"
    code, _, err = run(["render", CHECKER, "-o", out, *SMALL, "--mode", "rgb"], capsys)
    assert code == 0, err
    channels, _ = read_exr(out)
    assert set(channels) == {"R", "G", "B"}
    assert channels["R"].dtype == np.float32


def test_render_half_spectral_exr_keeps_its_precision_and_says_how(tmp_path, capsys):
    """Per-wavelength radiances (~1e-7 to 1e-5) lie below half's normal range (6.1e-5): the
    spectral channels are stored × a power of two, recorded as spectralScale."""
    out = tmp_path / "h.exr"
    code, stdout, err = run(["render", CHECKER, "-o", out, "--exr-layout", "spectral", "--half",
                             "--samples", "8", *SMALL], capsys)
    assert code == 0, err
    assert "spectralScale" in stdout
    from engine.output.exr import read_spectral_exr

    spectrum, wavelengths, rgb, header = read_spectral_exr(out)
    scale = header["spectralScale"]
    assert scale > 1 and np.log2(scale) == round(np.log2(scale))
    r = render(load_scene(CHECKER), samples=8, width=66, height=46, spectrum=True)
    radiance = r.spectrum.astype(np.float64) / 683.0          # W.m^-2.sr^-1.nm^-1
    assert radiance[radiance > 0].max() < np.finfo(np.float16).tiny   # all below half normal
    nz = radiance > 0
    rel = np.abs(spectrum[nz] - radiance[nz]) / radiance[nz]
    assert rel.max() <= 2.0**-11 * (1 + 1e-6)                  # one half rounding, no worse
    assert np.all(spectrum[~nz] == 0)
    np.testing.assert_allclose(rgb, r.rgb, rtol=2.0**-11, atol=2.0**-24)


def test_render_half_rgb_exr_of_a_dim_scene_says_what_it_lost(tmp_path, capsys):
    out = tmp_path / "dim.exr"
    args = ["render", CHECKER, "-o", out, "--half", "--exposure", "1e-5", *SMALL]
    code, stdout, err = run(args, capsys)
    assert code == 0, err
    dim = render(load_scene(CHECKER), width=66, height=46).rgb * np.float32(1e-5)
    stored = dim.astype(np.float16)
    underflow = int(np.count_nonzero((stored == 0) & (dim != 0)))
    subnormal = int(np.count_nonzero((stored != 0) & (np.abs(stored) < np.finfo(np.float16).tiny)))
    assert subnormal > 0
    assert f"{underflow} stored as 0, {subnormal} as subnormals" in stdout
    channels, _ = read_exr(out)
    np.testing.assert_array_equal(np.stack([channels[c] for c in "RGB"], -1), stored)
    # -q silences success, not a lossy file: the counts go to stderr
    code, stdout, err = run([*args, "-q"], capsys)
    assert code == 0 and stdout == ""
    assert "warning" in err and f"{underflow} stored as 0, {subnormal} as subnormals" in err


# ----------------------------------------------------------------------------- --observer

XYZ_OBSERVERS = ["CIE 1931 2 Degree Standard Observer", "CIE 1964 10 Degree Standard Observer",
                 "CIE 2015 2 Degree Standard Observer", "CIE 2015 10 Degree Standard Observer"]
NOT_XYZ = {"Wright & Guild 1931 2 Degree RGB CMFs": "RGB colour matching functions",
           "Stiles & Burch 1955 2 Degree RGB CMFs": "RGB colour matching functions",
           "Stiles & Burch 1959 10 Degree RGB CMFs": "RGB colour matching functions",
           "Stockman & Sharpe 2 Degree Cone Fundamentals": "cone fundamentals",
           "Stockman & Sharpe 10 Degree Cone Fundamentals": "cone fundamentals",
           "Smith & Pokorny 1975 Normal Trichromats": "cone fundamentals"}


def white_patch_xyz(observer: str) -> np.ndarray:
    """colour-science's XYZ (0-1) of the white 9.5 patch under unit-luminance D65."""
    white = colour.SDS_COLOURCHECKERS["ColorChecker N Ohta"]["white 9.5 (.05 D)"].copy().align(SHAPE)
    cmfs = colour.MSDS_CMFS[observer].copy().align(SHAPE)
    d65 = colour.SDS_ILLUMINANTS["D65"].copy().align(SHAPE)
    return np.asarray(colour.sd_to_XYZ(white, cmfs, d65, method="Integration", shape=SHAPE)) / 100


def test_colour_science_has_no_other_cie_xyz_observer():
    assert set(colour.MSDS_CMFS) - {"cie_2_1931", "cie_10_1964"} == set(XYZ_OBSERVERS) | set(NOT_XYZ)


@pytest.mark.parametrize("observer", XYZ_OBSERVERS[1:])
def test_render_observer_flag_overrides_the_scene(tmp_path, capsys, observer):
    out = tmp_path / "x.exr"
    code, _, err = run(["render", CHECKER, "-o", out, "--exr-layout", "xyz", "--mode", "exact",
                        "--observer", observer, *SMALL], capsys)
    assert code == 0, err
    channels, _ = read_exr(out)
    xyz = np.stack([channels[c] for c in "XYZ"], -1)[38, 8]   # the white 9.5 patch
    np.testing.assert_allclose(xyz, white_patch_xyz(observer), rtol=2e-6)
    assert np.abs(white_patch_xyz(observer) - white_patch_xyz(XYZ_OBSERVERS[0])).max() > 1e-3


@pytest.mark.parametrize("observer", sorted(NOT_XYZ))
def test_render_refuses_colour_matching_functions_that_are_not_xyz(tmp_path, capsys, observer):
    out = tmp_path / "x.png"
    code, _, err = run(["render", CHECKER, "-o", out, "--observer", observer, *SMALL], capsys)
    assert code == 2
    assert_clean_error(err, "--observer", observer, NOT_XYZ[observer], *XYZ_OBSERVERS)
    assert not out.exists()
    with pytest.raises(SceneError, match="not CIE XYZ"):   # the Python API refuses it too
        render(load_scene(CHECKER), observer=observer, width=4, height=4)


def test_observer_flag_takes_any_case_and_colour_science_aliases(tmp_path, capsys):
    for name in ("cie 1964 10 degree standard observer", "cie_10_1964"):
        code, _, err = run(["render", CHECKER, "-o", tmp_path / "x.exr", "--exr-layout", "xyz",
                            "--mode", "exact", "--observer", name, *SMALL], capsys)
        assert code == 0, err
        xyz = np.stack([read_exr(tmp_path / "x.exr")[0][c] for c in "XYZ"], -1)[38, 8]
        np.testing.assert_allclose(xyz, white_patch_xyz(XYZ_OBSERVERS[1]), rtol=2e-6)


def test_compare_observer_flag(tmp_path, capsys):
    observer = "CIE 2015 10 Degree Standard Observer"
    code, _, err = run(["compare", CHECKER, "-o", tmp_path / "cmp", "--samples", "8", *SMALL,
                        "--observer", observer, "-q"], capsys)
    assert code == 0, err
    stats = json.loads((tmp_path / "cmp" / "stats.json").read_text())
    assert stats["observer"] == observer
    # the Lab white: the white diffuser under the unit-luminance D65 light, in that observer
    cmfs = colour.MSDS_CMFS[observer].copy().align(SHAPE)
    d65 = colour.SDS_ILLUMINANTS["D65"].copy().align(SHAPE)
    ones = colour.SpectralDistribution(np.ones(301), SHAPE.wavelengths)
    expected = np.asarray(colour.sd_to_XYZ(ones, cmfs, d65, method="Integration", shape=SHAPE)) / 100
    np.testing.assert_allclose(stats["white"]["XYZ"], expected, rtol=1e-9)


@pytest.mark.parametrize("command", ["sweep", "compare"])
def test_sweep_and_compare_refuse_a_non_xyz_observer(tmp_path, capsys, command):
    code, _, err = run([command, CHECKER, "-o", tmp_path / "d", "--observer",
                        "Stockman & Sharpe 10 Degree Cone Fundamentals"], capsys)
    assert code == 2
    assert_clean_error(err, "--observer", "cone fundamentals", *XYZ_OBSERVERS)
    assert not (tmp_path / "d").exists()


# ----------------------------------------------------------------------------- short tables

SHORT_TABLE_SCENE = """
[render]
width = 8
height = 6
mode = "exact"
exr_layout = "xyz"

[camera]
projection = "orthographic"
eye = [0.0, 0.0, 5.0]
height = 1.0

[[light]]
type = "directional"
direction = [0.0, 0.0, -1.0]
spectrum = { wavelengths = [400.0, 520.0, 700.0], values = [0.4, 1.0, 0.7] }

[material.m]
kd = { csv = "three.csv" }
ka = 0.0

[[object]]
mesh = "plane"
params = { size = 4.0 }
rotate = [90.0, 0.0, 0.0]
material = "m"
"""


def test_three_point_tables_render_and_info_names_their_interpolation(tmp_path, capsys):
    (tmp_path / "three.csv").write_text("nm,reflectance\n400,0.2\n550,0.8\n700,0.4\n")
    scene = tmp_path / "short.toml"
    scene.write_text(SHORT_TABLE_SCENE)
    out = tmp_path / "x.exr"
    code, _, err = run(["render", scene, "-o", out], capsys)
    assert code == 0, err
    xyz = np.stack([read_exr(out)[0][c] for c in "XYZ"], -1)
    # independently: both tables linear on the 1 nm grid, the 1 nm reference integral
    wl = SHAPE.wavelengths
    kd = colour.SpectralDistribution(np.interp(wl, [400, 550, 700], [0.2, 0.8, 0.4]), wl)
    light = colour.SpectralDistribution(np.interp(wl, [400, 520, 700], [0.4, 1.0, 0.7]), wl)
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"].copy().align(SHAPE)
    expected = colour.sd_to_XYZ(kd, cmfs, light, method="Integration", shape=SHAPE) / 100
    np.testing.assert_allclose(xyz.reshape(-1, 3), np.broadcast_to(expected, (48, 3)), rtol=2e-6)
    code, info, err = run(["info", scene], capsys)
    assert code == 0, err
    assert "kd three.csv (linear interpolation)" in info
    assert "directional table (linear interpolation)" in info


# ----------------------------------------------------------------------------- bad input

def test_bad_scene_exit_2(tmp_path, capsys, bad_scene):
    code, _, err = run(["render", bad_scene, "-o", tmp_path / "x.png"], capsys)
    assert code == 2
    assert_clean_error(err, str(bad_scene), "render.width")


def test_missing_scene_exit_2(tmp_path, capsys):
    code, _, err = run(["render", tmp_path / "nope.toml", "-o", tmp_path / "x.png"], capsys)
    assert code == 2
    assert_clean_error(err, "nope.toml")


def test_unknown_output_extension_exit_2(tmp_path, capsys):
    code, _, err = run(["render", CHECKER, "-o", tmp_path / "x.jpg", *SMALL], capsys)
    assert code == 2
    assert_clean_error(err, "x.jpg", ".png", ".exr")
    assert not (tmp_path / "x.jpg").exists()


def test_missing_output_folder_exit_2(tmp_path, capsys):
    out = tmp_path / "no" / "such" / "folder" / "x.png"
    code, _, err = run(["render", CHECKER, "-o", out, *SMALL], capsys)
    assert code == 2
    assert_clean_error(err, "does not exist")
    assert not out.parent.exists()


def test_rgb_mode_with_spectral_layout_exit_2(tmp_path, capsys):
    out = tmp_path / "x.exr"
    code, _, err = run(["render", CHECKER, "-o", out, "--mode", "rgb", "--exr-layout", "spectral",
                        *SMALL], capsys)
    assert code == 2
    assert_clean_error(err, "spectral")
    assert not out.exists()


def test_existing_output_untouched_when_the_scene_is_bad(tmp_path, capsys, bad_scene):
    out = tmp_path / "keep.png"
    original = b"\x89PNG\r\n\x1a\n not really a png, but it must survive"
    out.write_bytes(original)
    code, _, err = run(["render", bad_scene, "-o", out], capsys)
    assert code == 2
    assert out.read_bytes() == original


def test_existing_output_untouched_when_the_render_fails(tmp_path, capsys):
    """The scene loads but the render fails (a narrow line no midpoint sample sees)."""
    scene = tmp_path / "line.toml"
    scene.write_text(CHECKER.read_text().replace('spectrum = "D65"',
                                                 'spectrum = { line = 589.0, width = 0.2 }'))
    out = tmp_path / "keep.exr"
    original = os.urandom(256)
    out.write_bytes(original)
    code, _, err = run(["render", scene, "-o", out, "--placement", "midpoint", "--samples", "3",
                        *SMALL], capsys)
    assert code == 2
    assert_clean_error(err, "luminance")
    assert out.read_bytes() == original
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.exr", "line.toml"]


@pytest.mark.parametrize("args", [["--samples", "0"], ["--width", "-3"], ["--samples", "many"],
                                  ["--mode", "cmyk"], ["--samples", "302"]])
def test_bad_flags_exit_2(tmp_path, capsys, args):
    # argparse exits with status 2 itself; a value argparse accepts but the engine refuses
    # (samples 302) makes main() return 2
    try:
        code = main(["render", str(CHECKER), "-o", str(tmp_path / "x.png"), *args, *SMALL])
    except SystemExit as exc:
        code = exc.code
    assert code == 2
    assert not (tmp_path / "x.png").exists()
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.strip()


# ----------------------------------------------------------------------------- info

def test_info(capsys):
    code, out, err = run(["info", CHECKER], capsys)
    assert code == 0, err
    assert "light" in out and "directional" in out and "D65" in out
    assert "needs" in out
    assert "diffuse" in out
    assert str(CHECKER) in out


def test_info_lists_the_transmittance_of_transmitting_materials(capsys):
    code, out, _ = run(["info", str(ROOT / "data" / "scenes" / "filters.toml")], capsys)
    assert code == 0
    gel = next(line for line in out.splitlines() if "material  yellow_gel:" in line)
    assert "kt " in gel and "gel_yellow.csv" in gel
    floor = next(line for line in out.splitlines() if "material  floor:" in line)
    assert "kt " not in floor  # kt = 0: an opaque material shows no kt
    code, out, _ = run(["info", str(ROOT / "data" / "scenes" / "stained_glass.toml")], capsys)
    assert code == 0 and any("kt " in line and "stained_glass.png" in line
                             for line in out.splitlines() if line.startswith("  material"))


def test_info_lists_every_light(capsys):
    scene = ROOT / "data" / "scenes" / "spheres.toml"
    code, out, _ = run(["info", scene], capsys)
    assert code == 0
    assert "warm key" in out and "cool rim" in out
    assert "needs" in out and "specular" in out and "attenuation" in out


def test_info_bad_scene_exit_2(capsys, bad_scene):
    code, _, err = run(["info", bad_scene], capsys)
    assert code == 2
    assert_clean_error(err, str(bad_scene))


def test_info_reports_what_the_scene_leaves_out(capsys):
    from engine.cli import main as cli_main

    scenes = Path(__file__).resolve().parents[1] / "data" / "scenes"
    assert cli_main(["info", str(scenes / "colorchecker.toml")]) == 0
    board = capsys.readouterr().out
    skips = next(line for line in board.splitlines() if line.strip().startswith("skips"))
    assert "specular (every ks is 0)" in skips and "ambient" in skips and "per-vertex pass" in skips
    assert "1 directional" in board and "N = 31" in board
    assert cli_main(["info", str(scenes / "spheres.toml")]) == 0
    spheres = capsys.readouterr().out
    # every term is used; only the spheres' hidden back faces are left out
    assert re.search(r"skips     \d+ hidden back faces \(closed objects seen from outside\)\n",
                     spheres) and "distance attenuation" in spheres


class _Uncached:
    """Stands for a numba dispatcher whose on-disk cache has no entry yet, and which this
    process has not compiled or loaded (no signatures)."""

    signatures = ()

    class _cache:
        class _cache_file:
            _index_path = "/nonexistent/kernel.nbi"


@pytest.mark.parametrize("uncached, announced", [((), False), (("raster.clip_faces",), False),
                                                 (("shading.shade_pixel_rows",), True)])
def test_compile_notice_only_when_a_kernel_will_be_compiled(tmp_path, capsys, monkeypatch,
                                                            uncached, announced):
    """The demo never clips a face, so an uncached clip_faces alone is no reason to announce
    a compilation; an uncached kernel every render runs is. The notice states the cold
    compile time once (engine.compile_ahead.COLD_COMPILE_SECONDS)."""
    import engine.kernels as kernels
    from engine.compile_ahead import COLD_COMPILE_SECONDS

    # one render first, so that every kernel is cached whatever ran before this test (on a
    # cold numba cache the case with nothing marked uncached would rightly announce)
    assert run(["render", str(SPHERES), "-o", str(tmp_path / "warm.png"), "--width", "16",
                "--height", "12"], capsys)[0] == 0
    real = kernels.kernel
    monkeypatch.setattr(kernels, "kernel", lambda name: _Uncached if name in uncached else real(name))
    code, _, err = run(["render", str(SPHERES), "-o", str(tmp_path / "a.png"), "--width", "16",
                        "--height", "12"], capsys)
    assert code == 0
    assert ("compiling the numba kernels" in err) == announced
    if announced:
        assert COLD_COMPILE_SECONDS in err


def test_the_compile_notice_states_the_scene_kernels_time():
    """The lean kernel's estimate for the demo, the full kernel's (longer: textures and
    transmission) for scenes that need it."""
    from engine import load_scene
    from engine.compile_ahead import (COLD_COMPILE_SECONDS, COLD_COMPILE_SECONDS_FULL,
                                      cold_compile_estimate)

    scenes = SPHERES.parent
    assert cold_compile_estimate(load_scene(SPHERES)) == COLD_COMPILE_SECONDS
    for name in ("filters.toml", "stained_glass.toml"):
        assert cold_compile_estimate(load_scene(scenes / name)) == COLD_COMPILE_SECONDS_FULL
    assert COLD_COMPILE_SECONDS != COLD_COMPILE_SECONDS_FULL


def test_exact_mode_summary_says_exact(tmp_path, capsys):
    code, out, _ = run(["render", str(SPHERES), "-o", str(tmp_path / "a.png"), "--mode", "exact",
                        "--width", "16", "--height", "12"], capsys)
    assert code == 0 and "exact (1 nm grid, N=301)" in out and "spectral" not in out
    help_text = subprocess.run([sys.executable, "-m", "engine.cli", "render", "--help"],
                               capture_output=True, text=True, check=True).stdout
    assert "exact" in help_text.split("--mode")[1].split("--samples")[0]


# --------------------------------------------------------------------------- --terms


def test_render_terms_exr_layers_sum_to_the_image(tmp_path, capsys):
    out = tmp_path / "t.exr"
    code, stdout, err = run(["render", SPHERES, "-o", out, *SMALL, "--mode", "exact",
                             "--terms", "ambient,diffuse,specular,background,diffuse:warm key"], capsys)
    assert code == 0, err
    assert "terms: ambient, diffuse, specular, background, diffuse.warm_key" in stdout
    channels, header = read_exr(out)
    assert header["spectrashadeTerms"] == "ambient,diffuse,specular,background,diffuse.warm_key"
    for c in "RGB":
        total = sum(channels[f"{t}.{c}"].astype(np.float64)
                    for t in ("ambient", "diffuse", "specular", "background"))
        scale = float(np.abs(channels[c]).max())
        np.testing.assert_allclose(total, channels[c], rtol=0, atol=5 * 6e-8 * scale)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.exr"]


def test_render_terms_png_per_term_and_per_light(tmp_path, capsys):
    out = tmp_path / "s.png"
    code, stdout, err = run(["render", SPHERES, "-o", out, *SMALL, "--terms", "lights,ambient"], capsys)
    assert code == 0, err
    expected = {"s.png", "s.ambient.png", *(f"s.{t}.{n}.png" for t in ("diffuse", "specular")
                                             for n in ("warm_key", "cool_rim"))}
    assert {p.name for p in tmp_path.iterdir()} == expected
    # a light's diffuse PNG is that light's diffuse term, display-mapped
    scene = load_scene(SPHERES)
    result = render(scene, width=66, height=46, terms="diffuse:cool rim")
    written = np.array(Image.open(tmp_path / "s.diffuse.cool_rim.png"))
    np.testing.assert_array_equal(written, result.terms["diffuse.cool_rim"].display_image())


@pytest.mark.parametrize("terms, needle", [
    ("ambient,difuse", "unknown term 'difuse' (did you mean 'diffuse'?)"),
    ("diffuse:warm", "no light is named 'warm' (did you mean 'warm key'?)"),
    (",", "nothing to split"),
    ("background:warm key", "have no light"),
])
def test_render_bad_terms_exit_2(tmp_path, capsys, terms, needle):
    out = tmp_path / "t.png"
    code, _, err = run(["render", SPHERES, "-o", out, *SMALL, "--terms", terms], capsys)
    assert code == 2
    assert_clean_error(err, "--terms", needle)
    assert list(tmp_path.iterdir()) == []


def test_render_terms_lights_without_lights_exit_2(tmp_path, capsys):
    scene = tmp_path / "dark.toml"
    scene.write_text('[ambient]\nintensity = 0.5\n[[object]]\nmesh = "sphere"\n')
    code, _, err = run(["render", scene, "-o", tmp_path / "d.png", *SMALL, "--terms", "lights"], capsys)
    assert code == 2
    assert_clean_error(err, "--terms", "no lights")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dark.toml"]


def test_render_terms_png_destination_checked_before_rendering(tmp_path, capsys):
    (tmp_path / "s.diffuse.png").mkdir()
    code, _, err = run(["render", SPHERES, "-o", tmp_path / "s.png", *SMALL, "--terms", "diffuse"], capsys)
    assert code == 2
    assert_clean_error(err, "s.diffuse.png", "folder")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.diffuse.png"]


# ----------------------------------------------------------------------------- RGB strategies

def test_render_rgb_space_and_prefilter_flags(tmp_path, capsys):
    """--rgb-space / --rgb-prefilter reach the render: the EXR's linear sRGB is the strategy's
    XYZ converted to sRGB, equal to render(..., rgb_space=..., rgb_prefilter=...) in Python."""
    out = tmp_path / "x.exr"
    code, _, err = run(["render", SPHERES, "-o", out, *SMALL, "--mode", "rgb", "--rgb-space", "acescg",
                        "--rgb-prefilter", "warm key"], capsys)
    assert code == 0, err
    channels, _ = read_exr(out)
    expected = render(load_scene(SPHERES), mode="rgb", rgb_space="ACEScg", rgb_prefilter="warm key",
                      width=66, height=46)
    assert expected.settings.rgb_space == "ACEScg"
    assert np.array_equal(channels["R"], expected.rgb[..., 0])
    naive = render(load_scene(SPHERES), mode="rgb", width=66, height=46)
    assert not np.array_equal(expected.xyz, naive.xyz)
    from spectra import xyz_to_linear_srgb
    np.testing.assert_allclose(expected.rgb, xyz_to_linear_srgb(expected.xyz.astype(float)),
                               rtol=1e-5, atol=1e-7)


def test_toml_rgb_strategy_keys(tmp_path):
    text = CHECKER.read_text().replace('mode = "spectral"', 'mode = "rgb"\nrgb_space = "Sharp RGB"\n'
                                                          'rgb_prefilter = "dominant"')
    p = tmp_path / "s.toml"
    p.write_text(text)
    scene = load_scene(p)
    assert (scene.render.rgb_space, scene.render.rgb_prefilter) == ("Sharp RGB", "dominant")
    r = render(scene, width=66, height=46)
    exact = render(scene, mode="exact", rgb_space="sRGB", rgb_prefilter="none", width=66, height=46)
    assert float(np.abs(r.xyz - exact.xyz).max()) < 2e-7  # one light: prefiltering is exact


def test_compare_one_scene_takes_the_rgb_strategy(tmp_path, capsys):
    code, out, err = run(["compare", CHECKER, "-o", tmp_path / "c", *SMALL, "--rgb-space", "XYZ",
                          "--rgb-prefilter", "dominant"], capsys)
    assert code == 0, err
    stats = json.loads((tmp_path / "c" / "stats.json").read_text())
    assert stats["rgb_strategy"] == {"space": "XYZ", "prefilter": "dominant"}
    assert stats["delta_e_2000"]["max"] < 0.5  # D65 board: exact up to N = 31's own error
    code, _, err = run(["compare", CHECKER, SPHERES, "-o", tmp_path / "d"], capsys)
    assert code == 2
    assert_clean_error(err, "compare takes one scene", "--strategies")
