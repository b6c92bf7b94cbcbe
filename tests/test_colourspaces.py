"""Output colourspaces (spectra/colourspaces.py, engine/output/save.py): EXRs and PNGs in any
colour-science RGB colourspace, checked against colour-science's own XYZ_to_RGB of the
engine's XYZ output and read back from the written files."""

from __future__ import annotations

import struct
import zlib

import colour
import numpy as np
import pytest
from PIL import Image

from conftest import SCENES, colorchecker_board
from engine import SceneError, load_scene, render
from engine.cli import main
from engine.output import save_result
from engine.output.exr import read_exr
from spectra import SpectrumError
from spectra.colourspaces import resolve_cat, resolve_colourspace, xyz_to_rgb_matrix

D65_XY = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]
SMALL = dict(width=66, height=46)


@pytest.fixture(scope="module")
def checker():
    """The ColorChecker under D65 (exact mode, small)."""
    return render(load_scene(SCENES / "colorchecker.toml"), mode="exact", **SMALL)


@pytest.fixture(scope="module")
def checker_a_balanced():
    """The ColorChecker under A, white-balanced with CAT02."""
    return render(colorchecker_board("A"), mode="exact", white_balance="CAT02", **SMALL)


def _rgb_exr(path):
    channels, header = read_exr(path)
    return np.stack([channels[c] for c in "RGB"], axis=-1).astype(np.float64), header


def _expected_chromaticities(space):
    cs = colour.RGB_COLOURSPACES[space]
    return tuple(float(np.float32(v)) for v in np.concatenate([np.ravel(cs.primaries),
                                                               np.ravel(cs.whitepoint)]))


@pytest.mark.parametrize("space", ["ACEScg", "ACES2065-1", "ITU-R BT.2020", "Display P3",
                                   "ProPhoto RGB", "DCI-P3"])
def test_rgb_exr_is_colour_sciences_xyz_to_rgb_of_the_xyz_output(checker, tmp_path, space):
    path = tmp_path / "out.exr"
    save_result(checker, path, colourspace=space)
    rgb, header = _rgb_exr(path)
    expected = colour.XYZ_to_RGB(checker.xyz.astype(np.float64), space, illuminant=D65_XY,
                                 chromatic_adaptation_transform="CAT02")
    assert np.abs(rgb - expected).max() < 1e-6
    assert tuple(header["chromaticities"]) == _expected_chromaticities(space)
    assert header["spectrashadeColourspace"] == space
    adapts = not np.allclose(colour.RGB_COLOURSPACES[space].whitepoint, D65_XY)
    assert ("spectrashadeAdaptation" in header) == adapts


def test_cat_names_another_adaptation(checker, tmp_path):
    path = tmp_path / "prophoto.exr"
    save_result(checker, path, colourspace="prophoto rgb", cat="bradford")
    rgb, header = _rgb_exr(path)
    expected = colour.XYZ_to_RGB(checker.xyz.astype(np.float64), "ProPhoto RGB",
                                 illuminant=D65_XY, chromatic_adaptation_transform="Bradford")
    cat02 = colour.XYZ_to_RGB(checker.xyz.astype(np.float64), "ProPhoto RGB", illuminant=D65_XY)
    assert np.abs(rgb - expected).max() < 1e-6
    assert np.abs(rgb - cat02).max() > 1e-4  # the CAT matters for D50
    assert header["spectrashadeAdaptation"] == "Bradford from D65"


def test_srgb_default_is_the_render_s_own_linear_srgb(checker, tmp_path):
    path = tmp_path / "srgb.exr"
    save_result(checker, path)
    rgb, header = _rgb_exr(path)
    assert np.array_equal(rgb.astype(np.float32), checker.rgb)
    assert tuple(header["chromaticities"]) == _expected_chromaticities("sRGB")
    assert "spectrashadeColourspace" not in header
    assert np.array_equal(checker.display_image(), checker.display_image(colourspace="sRGB"))


def test_spectral_exr_previews_in_the_colourspace(tmp_path):
    result = render(load_scene(SCENES / "colorchecker.toml"), mode="spectral", samples=8,
                    spectrum=True, width=12, height=8)
    path = tmp_path / "spectral.exr"
    save_result(result, path, exr_layout="spectral", colourspace="ACEScg")
    rgb, header = _rgb_exr(path)
    expected = colour.XYZ_to_RGB(result.xyz.astype(np.float64), "ACEScg", illuminant=D65_XY)
    assert np.abs(rgb - expected).max() < 1e-6
    assert tuple(header["chromaticities"]) == _expected_chromaticities("ACEScg")


def test_white_balance_adapts_the_scene_white_to_the_space_white(checker_a_balanced, tmp_path):
    path = tmp_path / "acescg.exr"
    save_result(checker_a_balanced, path, colourspace="ACEScg")
    rgb, _ = _rgb_exr(path)
    # the adopted white: illuminant A over 400–700 nm (only its chromaticity matters)
    shape = colour.SpectralShape(400, 700, 1)
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"].copy().align(shape)
    white_a = colour.sd_to_XYZ(colour.SDS_ILLUMINANTS["A"].copy().align(shape), cmfs,
                               method="Integration", shape=shape)
    aces_white = colour.xy_to_XYZ(colour.RGB_COLOURSPACES["ACEScg"].whitepoint)
    adapted = colour.chromatic_adaptation(checker_a_balanced.xyz.astype(np.float64),
                                          white_a / white_a[1], aces_white, method="Von Kries",
                                          transform="CAT02")
    expected = colour.XYZ_to_RGB(adapted, "ACEScg", illuminant=None)
    assert np.abs(rgb - expected).max() < 1e-6
    # the sRGB output of the same render is adapted to D65, as before
    d65 = colour.chromatic_adaptation(checker_a_balanced.xyz.astype(np.float64),
                                      white_a / white_a[1], colour.xy_to_XYZ(D65_XY),
                                      method="Von Kries", transform="CAT02")
    assert np.abs(checker_a_balanced.rgb - colour.XYZ_to_RGB(d65, "sRGB", illuminant=None)).max() < 1e-5


def _png_chunks(path):
    data = path.read_bytes()
    pos, chunks = 8, {}
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        kind = data[pos + 4:pos + 8]
        chunks.setdefault(kind, data[pos + 8:pos + 8 + length])
        assert zlib.crc32(data[pos + 4:pos + 8 + length]) == struct.unpack(
            ">I", data[pos + 8 + length:pos + 12 + length])[0]
        pos += 12 + length
    order = [k for k in chunks]
    return chunks, order


def test_display_p3_png_carries_cicp_and_its_pixels(checker, tmp_path):
    path = tmp_path / "p3.png"
    save_result(checker, path, colourspace="Display P3")
    chunks, order = _png_chunks(path)
    assert chunks[b"cICP"] == bytes([12, 13, 0, 1])  # SMPTE EG 432-1, sRGB curve, RGB, full
    assert order.index(b"cICP") < order.index(b"IDAT")
    white_red = struct.unpack(">8I", chunks[b"cHRM"])
    assert white_red[:4] == (31270, 32900, 68000, 32000)
    linear = colour.XYZ_to_RGB(checker.xyz.astype(np.float64), "Display P3", illuminant=D65_XY)
    expected = np.round(255 * colour.cctf_encoding(np.clip(linear, 0, 1), function="sRGB"))
    got = np.asarray(Image.open(path)).astype(np.float64)
    assert np.abs(got - expected).max() <= 1


def test_srgb_png_has_no_new_chunks(checker, tmp_path):
    path = tmp_path / "srgb.png"
    save_result(checker, path)
    chunks, _ = _png_chunks(path)
    assert b"cICP" not in chunks and b"cHRM" not in chunks


def test_png_in_a_space_without_h273_primaries_is_refused(checker, tmp_path):
    with pytest.raises(SceneError, match="cICP.*write an EXR"):
        save_result(checker, tmp_path / "aces.png", colourspace="ACEScg")
    with pytest.raises(SceneError, match="display mapping 'log'"):
        save_result(checker, tmp_path / "p3.png", colourspace="Display P3", display="log")
    assert not list(tmp_path.iterdir())


def test_unknown_names_list_close_matches():
    with pytest.raises(SpectrumError, match="did you mean 'ACEScg'"):
        resolve_colourspace("ACEScgg")
    with pytest.raises(SpectrumError, match="did you mean 'Bradford'"):
        resolve_cat("bradfrod")
    assert resolve_colourspace("acescg") == "ACEScg" and resolve_colourspace("aces") == "ACES2065-1"


def test_matrix_is_xyz_to_rgb():
    xyz = np.random.default_rng(3).random((10, 3))
    for space in ("ACEScg", "ITU-R BT.2020"):
        m = xyz_to_rgb_matrix(space, "CAT16")
        assert np.abs(xyz @ m.T - colour.XYZ_to_RGB(xyz, space, illuminant=D65_XY,
                                                     chromatic_adaptation_transform="CAT16")).max() < 1e-12


def test_scene_file_key_errors_name_the_file_and_key(tmp_path):
    text = (SCENES / "colorchecker.toml").read_text().replace("[render]\n", '[render]\ncolourspace = "ACES CG"\n', 1)
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    with pytest.raises(SceneError, match=r"bad\.toml: render\.colourspace: unknown RGB colourspace 'ACES CG' \(did you mean"):
        load_scene(bad)
    ok = tmp_path / "ok.toml"
    ok.write_text(text.replace('"ACES CG"', '"ACEScg"').replace("[render]\n", '[render]\ncat = "CAT16"\n', 1))
    scene = load_scene(ok)
    assert (scene.output.colourspace, scene.output.cat) == ("ACEScg", "CAT16")


@pytest.mark.parametrize("args, message", [
    (["--colourspace", "Display P4"], "--colourspace (output.colourspace): unknown RGB colourspace 'Display P4' (did you mean 'Display P3'"),
    (["--cat", "CAT03"], "--cat (output.cat): unknown chromatic adaptation transform 'CAT03' (did you mean"),
])
def test_cli_bad_names_exit_2(tmp_path, capsys, args, message):
    code = main(["render", str(SCENES / "colorchecker.toml"), "-o", str(tmp_path / "x.exr"),
                 "--width", "8", "--height", "6", *args])
    assert code == 2
    assert message in capsys.readouterr().err


def test_cli_acescg_exr_and_p3_png(tmp_path, capsys):
    out = tmp_path / "acescg.exr"
    assert main(["render", str(SCENES / "colorchecker.toml"), "-o", str(out), "--mode", "exact",
                 "--width", "12", "--height", "8", "--colourspace", "ACEScg", "-q"]) == 0
    _, header = _rgb_exr(out)
    assert tuple(header["chromaticities"]) == _expected_chromaticities("ACEScg")
    code = main(["render", str(SCENES / "colorchecker.toml"), "-o", str(tmp_path / "a.png"),
                 "--width", "12", "--height", "8", "--colourspace", "ACEScg"])
    assert code == 2 and "cICP" in capsys.readouterr().err
