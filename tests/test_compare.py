"""``spectrashade compare`` / ``engine.tools.compare``: spectral vs RGB rendering, ΔE2000 maps.

Expected values are computed independently here with colour-science:

* spectral XYZ of a patch lit head-on: ``colour.sd_to_XYZ(patch, cmfs, light,
  method='Integration') / 100`` over 400–700 nm at 1 nm (DESIGN.md's 1 nm reference; the
  engine's box sampling at N = 301 is exactly that);
* RGB-mode XYZ (DESIGN.md "RGB mode"): the patch's linear sRGB is colour's sRGB XYZ→RGB matrix
  M applied to its XYZ under D65; the light's is M applied to its XYZ with Y = 1; the channels
  multiply (N·L = 1, f = 1), and the product goes back to XYZ with M⁻¹;
* the Lab white: the perfect white diffuser under the light, ``sd_to_XYZ(ones, cmfs, light)``;
  CIEDE2000 through ``colour.XYZ_to_Lab`` and ``colour.delta_E(..., 'CIE 2000')``.

The board renders are small (132×92, 24 patches of 18×18 pixels) and use N = 301 where exact
XYZ values are compared.
"""

from __future__ import annotations

import copy
import json
import tomllib
from functools import lru_cache

import colour
import numpy as np
import pytest
from PIL import Image

from conftest import OHTA, SCENES, SHAPE, SPECTRA, colour_xyz, white_xyz
from engine import compare, load_scene, scene_from_dict
from engine.cli import main
from engine.tools.compare import FILES
from engine.tables import scene_white
from engine.output.exr import read_exr

M = np.asarray(colour.RGB_COLOURSPACES["sRGB"].matrix_XYZ_to_RGB, dtype=np.float64)
M_INV = np.linalg.inv(M)
BOARD = {"width": 132, "height": 92}

# The renders store XYZ as float32 (relative rounding 6e-8); through Lab that moves CIEDE2000 by
# up to ~3e-5 on the board (measured 1e-5 to 3e-5). 2e-4 is well above that and far below any
# colour difference of interest.
DE_TOL = 2e-4


def xyz_of(sd: colour.SpectralDistribution, light: str) -> np.ndarray:
    """colour-science's XYZ (0–1) of a reflectance lit head-on by a unit-luminance light."""
    return colour_xyz(sd.copy().align(SHAPE), light)


white_of = white_xyz


def rgb_mode_xyz(sd: colour.SpectralDistribution, light: str, light_rgb=None) -> np.ndarray:
    """XYZ of the RGB-mode product: rgb(patch under D65) * rgb(light, Y = 1), back to XYZ."""
    patch_rgb = M @ xyz_of(sd, "D65")
    if light_rgb is None:
        light_rgb = M @ white_of(light)
    return M_INV @ (patch_rgb * light_rgb)


def de2000(xyz_a, xyz_b, white) -> np.ndarray:
    w = np.asarray(white, dtype=np.float64)
    xy = colour.XYZ_to_xy(w)
    return np.asarray(colour.delta_E(colour.XYZ_to_Lab(np.asarray(xyz_a) / w[1], xy),
                                     colour.XYZ_to_Lab(np.asarray(xyz_b) / w[1], xy),
                                     method="CIE 2000"), dtype=np.float64)


def csv_sd(name: str) -> colour.SpectralDistribution:
    """A CSV of data/spectra read with plain Python (comment lines, one header line)."""
    rows = [line.split(",") for line in (SPECTRA / name).read_text(encoding="utf-8").splitlines()
            if line and not line.startswith("#") and line[0].isdigit()]
    data = np.array(rows, dtype=np.float64)
    return colour.SpectralDistribution(data[:, 1], data[:, 0])


@lru_cache(maxsize=None)
def _compare(scene: str, samples: int = 301, **size):
    size = size or BOARD
    return compare(load_scene(SCENES / scene), samples=samples, progress=None, **size)


def _patch(label: str) -> colour.SpectralDistribution:
    return colour.SDS_COLOURCHECKERS[OHTA][label]


# ----------------------------------------------------------------------------- D65 board

def test_d65_board_mean_delta_e_is_close_to_zero_and_explained_by_the_rgb_white():
    """Under D65 the board's mean ΔE2000 is 0.13 (max 0.38), bound: mean < 0.2, max < 0.5.

    Not exactly 0 because RGB mode's light is the linear sRGB of D65 *integrated over 400–700
    nm*, which is slightly bluer than the D65 chromaticity sRGB's white is defined by (360–830
    nm): about (0.997, 1.001, 0.997) instead of (1, 1, 1), and the per-channel product with it
    tints every patch a little. With a light of exactly (1, 1, 1) the RGB product reproduces the
    spectral XYZ under D65 exactly (a patch's RGB *is* its D65 colour), as checked below, so
    this white mismatch is the whole difference.
    """
    r = _compare("colorchecker.toml")
    st = r.stats["delta_e_2000"]
    assert 0 < st["mean"] < 0.2
    assert st["max"] < 0.5
    light_rgb = M @ white_of("D65")
    assert np.allclose(light_rgb, [0.997, 1.001, 0.997], atol=1.5e-3)
    assert not np.allclose(light_rgb, 1.0, atol=1e-3)
    white = white_of("D65")
    expected, exact_white = [], []
    for obj in r.objects:
        sd = _patch(obj["label"])
        spectral = xyz_of(sd, "D65")
        expected.append(de2000(spectral, rgb_mode_xyz(sd, "D65"), white))
        exact_white.append(de2000(spectral, rgb_mode_xyz(sd, "D65", np.ones(3)), white))
        assert obj["mean"] == pytest.approx(expected[-1], abs=DE_TOL)
    assert len(r.objects) == 24
    assert max(exact_white) < 1e-9
    # Every patch has the same pixel count, so the pixel mean is the mean over patches.
    assert st["mean"] == pytest.approx(float(np.mean(expected)), abs=DE_TOL)


def test_d65_board_at_default_samples_stays_close_to_zero():
    """At the default N = 31 box sampling the spectral side moves by the sampling error too."""
    r = _compare("colorchecker.toml", 31)
    assert r.stats["samples"] == 31 and r.stats["placement"] == "box"
    assert r.stats["delta_e_2000"]["mean"] < 0.3


# ----------------------------------------------------------------------------- FL11 board

def test_fl11_per_patch_delta_e_equals_colour_science():
    r = _compare("colorchecker_fl11.toml")
    white = white_of("FL11")
    np.testing.assert_allclose(r.white_xyz, white, rtol=1e-12)
    np.testing.assert_allclose(r.stats["white"]["xy"], colour.XYZ_to_xy(white), rtol=1e-12)
    assert {o["label"] for o in r.objects} == set(colour.SDS_COLOURCHECKERS[OHTA])
    expected = {}
    for obj in r.objects:
        sd = _patch(obj["label"])
        e = float(de2000(xyz_of(sd, "FL11"), rgb_mode_xyz(sd, "FL11"), white))
        expected[obj["label"]] = e
        assert obj["mean"] == pytest.approx(e, abs=DE_TOL), obj["label"]
        # Flat patches lit head-on: every pixel of a patch has the same colour.
        assert obj["max"] - obj["median"] < DE_TOL
        np.testing.assert_allclose(obj["xyz_spectral"], xyz_of(sd, "FL11"), rtol=1e-5, atol=1e-7)
    # The spiky lamp makes a real difference: several patches are far beyond visible (> 5).
    assert sum(e > 5 for e in expected.values()) >= 4
    assert r.stats["delta_e_2000"]["mean"] == pytest.approx(np.mean(list(expected.values())), abs=DE_TOL)
    assert r.stats["delta_e_2000"]["max"] == pytest.approx(max(expected.values()), abs=DE_TOL)


# ----------------------------------------------------------------------------- metamers

def test_metamer_csvs_have_equal_xyz_under_d65_and_differ_under_a():
    m1, m2 = csv_sd("metamer_1.csv"), csv_sd("metamer_2.csv")
    assert m1.wavelengths[0] == 400 and m1.wavelengths[-1] == 700 and len(m1.wavelengths) == 301
    assert 0.02 <= m2.values.min() and m2.values.max() <= 0.98
    np.testing.assert_allclose(xyz_of(m1, "D65"), xyz_of(m2, "D65"), rtol=0, atol=1e-6)
    assert not np.allclose(m1.values, m2.values, atol=0.05)  # different spectra
    assert de2000(xyz_of(m1, "A"), xyz_of(m2, "A"), white_of("A")) > 5


@pytest.mark.parametrize("scene, light", [("metamers_a.toml", "A"), ("metamers_d65.toml", "D65")])
def test_metamers_rgb_mode_cannot_tell_them_apart(scene, light):
    r = _compare(scene, width=96, height=52)
    oid = r.spectral.object_id
    labels = [o["label"] for o in r.objects]
    assert labels == ["metamer 1", "metamer 2"]
    rgb1, rgb2 = r.rgb.rgb[oid == 0], r.rgb.rgb[oid == 1]
    assert rgb1.shape == rgb2.shape and rgb1.size > 0
    # Identical to float32 precision (the XYZ under D65 of the two agree to ~1e-11).
    assert np.max(np.abs(rgb1 - rgb2[: len(rgb1)])) <= 1e-7
    assert np.max(np.abs(rgb1 - rgb1[0])) == 0.0
    xyz1 = r.spectral.xyz[oid == 0].astype(np.float64).mean(axis=0)
    xyz2 = r.spectral.xyz[oid == 1].astype(np.float64).mean(axis=0)
    between = float(de2000(xyz1, xyz2, r.white_xyz))
    m1, m2 = csv_sd("metamer_1.csv"), csv_sd("metamer_2.csv")
    expected = float(de2000(xyz_of(m1, light), xyz_of(m2, light), white_of(light)))
    assert between == pytest.approx(expected, abs=DE_TOL)
    if light == "A":
        assert between > 2  # the spectral renderer must tell them apart (measured 10.0)
        assert r.objects[1]["mean"] > 5  # and RGB mode gets the second one visibly wrong
    else:
        assert between < 1e-3


# ----------------------------------------------------------------------------- white point

def test_white_is_the_sum_of_the_lights_and_can_be_overridden():
    data = {
        "render": {"width": 16, "height": 12},
        "light": [{"type": "directional", "direction": [0, 0, -1], "spectrum": "D65", "intensity": 1.0},
                  {"type": "point", "position": [0, 0, 5], "spectrum": "A", "intensity": 0.5}],
        "object": [{"mesh": "plane", "rotate": [90, 0, 0]}],
    }
    scene = scene_from_dict(data)
    xyz, source = scene_white(scene)
    np.testing.assert_allclose(xyz, white_of("D65") + 0.5 * white_of("A"), rtol=1e-12)
    assert "sum" in source
    r = compare(scene, progress=None)
    np.testing.assert_allclose(r.stats["white"]["XYZ"], xyz, rtol=1e-12)
    r2 = compare(scene, white=[0.9505, 1.0, 1.089], progress=None)
    assert r2.stats["white"]["XYZ"] == [0.9505, 1.0, 1.089]
    r3 = compare(scene, white="D65", progress=None)
    np.testing.assert_allclose(r3.white_xyz, white_of("D65") * 1.5, rtol=1e-12)  # Y of the lights


# ----------------------------------------------------------------------------- files

def _de_numpy(r) -> np.ndarray:
    """ΔE over the mask, recomputed from the two renders with colour-science directly."""
    return de2000(r.spectral.xyz[r.mask].astype(np.float64), r.rgb.xyz[r.mask].astype(np.float64),
                  r.white_xyz)


def test_outputs_are_valid_files_and_stats_match_numpy(tmp_path):
    out = tmp_path / "cmp"  # does not exist yet: compare creates it
    r = compare(load_scene(SCENES / "colorchecker_fl11.toml"), out, samples=31, progress=None, **BOARD)
    assert sorted(p.name for p in out.iterdir()) == sorted(FILES)
    assert not [p for p in out.iterdir() if ".tmp-" in p.name]
    for name in ("spectral.png", "rgb.png"):
        with Image.open(out / name) as im:
            assert im.format == "PNG" and im.size == (132, 92) and im.mode == "RGB"
    for name in ("delta_e.png", "side_by_side.png"):
        with Image.open(out / name) as im:
            im.verify()
            assert im.format == "PNG" and im.size[0] > 132
    for name, res in (("spectral.exr", r.spectral), ("rgb.exr", r.rgb)):
        channels, header = read_exr(out / name)
        assert set(channels) == {"R", "G", "B"}
        np.testing.assert_array_equal(np.dstack([channels[c] for c in "RGB"]), res.rgb)
    stats = json.loads((out / "stats.json").read_text(encoding="utf-8"))
    de = _de_numpy(r)
    assert stats["delta_e_2000"]["pixels"] == int(r.mask.sum()) == 24 * 18 * 18
    assert stats["delta_e_2000"]["mean"] == pytest.approx(float(np.mean(de)), rel=1e-6)
    assert stats["delta_e_2000"]["median"] == pytest.approx(float(np.median(de)), rel=1e-6)
    assert stats["delta_e_2000"]["p95"] == pytest.approx(float(np.percentile(de, 95)), rel=1e-6)
    assert stats["delta_e_2000"]["max"] == pytest.approx(float(np.max(de)), rel=1e-6)
    np.testing.assert_allclose(stats["white"]["XYZ"], white_of("FL11"), rtol=1e-12)
    np.testing.assert_allclose(stats["white"]["xy"], colour.XYZ_to_xy(white_of("FL11")), rtol=1e-12)
    assert stats["samples"] == 31 and stats["placement"] == "box"
    assert stats["render_seconds"]["spectral"] > 0 and stats["render_seconds"]["rgb"] > 0
    assert len(stats["objects"]) == 24
    # No NaN anywhere: the map is 0 on the background, finite on the covered pixels.
    assert np.all(np.isfinite(r.delta_e)) and np.all(r.delta_e[~r.mask] == 0)


def test_a_scene_without_geometry_writes_finite_outputs(tmp_path):
    scene = scene_from_dict({"render": {"width": 8, "height": 6},
                             "light": [{"type": "directional", "direction": [0, 0, -1]}]})
    r = compare(scene, tmp_path, progress=None)
    stats = json.loads((tmp_path / "stats.json").read_text(encoding="utf-8"))
    assert stats["delta_e_2000"] == {"mean": None, "median": None, "p95": None, "max": None, "pixels": 0}
    assert stats["objects"] == [] and not r.mask.any() and np.all(r.delta_e == 0)
    assert (tmp_path / "delta_e.png").stat().st_size > 0


# ----------------------------------------------------------------------------- command line

def test_cli_compare_exit_codes(tmp_path, capsys):
    scene = str(SCENES / "metamers_a.toml")
    out = tmp_path / "out"
    assert main(["compare", scene, "-o", str(out), "--samples", "16", "--width", "48",
                 "--height", "26"]) == 0
    printed = capsys.readouterr().out
    assert "mean" in printed and "p95" in printed and "metamer 2" in printed
    stats = json.loads((out / "stats.json").read_text(encoding="utf-8"))
    assert stats["samples"] == 16 and stats["width"] == 48
    assert main(["compare", scene, "-o", str(out), "--width", "48", "--height", "26", "-q"]) == 0
    assert capsys.readouterr().out == ""

    bad = tmp_path / "bad.toml"
    bad.write_text("[render]\nwidht = 10\n", encoding="utf-8")
    assert main(["compare", str(bad), "-o", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "widht" in err and "Traceback" not in err
    assert not (tmp_path / "x").exists()
    assert main(["compare", scene, "-o", str(tmp_path / "missing" / "deeper")]) == 2
    assert "does not exist" in capsys.readouterr().err
    (tmp_path / "file").write_text("", encoding="utf-8")
    assert main(["compare", scene, "-o", str(tmp_path / "file")]) == 2
    assert "not a folder" in capsys.readouterr().err


# ----------------------------------------------------------------------------- figure labels

def _box_and_floor():
    """A box and a floor (the issue's example) and an unnamed sphere under FL11."""
    return scene_from_dict({
        "render": {"width": 160, "height": 120, "samples": 31},
        "camera": {"eye": [0.0, 2.5, 6.0], "target": [0.0, 0.0, 0.0], "fov": 45.0},
        "light": [{"type": "point", "position": [2.0, 5.0, 4.0], "spectrum": "FL11", "intensity": 20.0}],
        "ambient": {"spectrum": "D65", "intensity": 0.1},
        "material": {"paint": {"kd": "colorchecker:cyan", "ks": 0.2},
                     "grey": {"kd": "colorchecker:orange yellow"}},
        "object": [{"name": "box", "mesh": "box", "material": "paint", "translate": [-1.2, 0.5, 0.0]},
                   {"name": "floor", "mesh": "plane", "material": "grey", "params": {"size": 8.0},
                    "translate": [0.0, -0.5, 0.0]},
                   {"mesh": "sphere", "material": "paint", "params": {"radius": 0.7},
                    "translate": [1.4, 0.3, 0.5]}],
    })


def test_delta_e_labels_carry_the_object_names():
    from engine.tools.compare import delta_e_figure

    scene = _box_and_floor()
    scene.objects[2].name = ""                       # unnamed in Python: "object 2"
    r = compare(scene, progress=None)
    texts = [t.get_text() for t in delta_e_figure(r).axes[0].texts]
    assert len(texts) == 3, texts
    de = _de_numpy(r)
    oid = r.spectral.object_id[r.mask]
    for k, name in enumerate(["box", "floor", "object 2"]):
        mean = float(de[oid == k].mean())            # ΔE2000 recomputed with colour-science
        (text,) = [t for t in texts if t.replace("\n", " ").startswith(name + " ")]
        assert text.endswith(f"\n{mean:.1f}"), (text, mean)
    assert {o["label"] for o in r.objects} == {"box", "floor", "object 2"}
    assert de.max() > 1                              # FL11: a difference worth labelling


def test_unnamed_objects_from_a_file_are_labelled_with_their_index_and_mesh():
    from engine.tools.compare import object_labels

    data = {"render": {"width": 320, "height": 160},
            "camera": {"projection": "orthographic", "height": 2.0},
            "light": [{"type": "directional", "direction": [0, 0, -1], "spectrum": "FL11"}],
            "object": [{"mesh": "plane", "rotate": [90, 0, 0], "translate": [-0.8, 0, 0]},
                       {"mesh": "plane", "rotate": [90, 0, 0], "translate": [0.8, 0, 0], "name": "right"}]}
    r = compare(scene_from_dict(data), progress=None)
    texts = sorted(text.replace("\n", " ") for _, _, text, _ in object_labels(r))
    assert texts[0].startswith("object[0] (plane) ") and texts[1].startswith("right ")


# ----------------------------------------------------------------------------- amplified difference

def _expected_panel(r, gain: float) -> np.ndarray:
    """spectral − RGB in CIE Lab (white: the ΔE white), L* 50 + gain·ΔL*, gain·Δa*, gain·Δb*,
    shown as sRGB (Lab on the sRGB D65 white → XYZ → sRGB, clipped), colour-science only."""
    w = r.white_xyz
    xy = colour.XYZ_to_xy(w)
    lab_s = colour.XYZ_to_Lab(r.spectral.xyz.astype(np.float64) / w[1], xy)
    lab_r = colour.XYZ_to_Lab(r.rgb.xyz.astype(np.float64) / w[1], xy)
    d = lab_s - lab_r
    lab = np.dstack([50 + gain * d[..., 0], gain * d[..., 1], gain * d[..., 2]])
    d65 = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]
    linear = colour.XYZ_to_sRGB(colour.Lab_to_XYZ(lab, d65), d65, apply_cctf_encoding=False)
    out = np.asarray(colour.cctf_encoding(np.clip(linear, 0, 1), function="sRGB"), dtype=np.float64)
    out[~r.mask] = np.array([0xc8, 0xc8, 0xc8]) / 255.0
    return out


def test_amplified_difference_panel_uses_the_documented_gain():
    from engine.tools.compare import AMPLIFY_GAIN, amplified_difference, delta_e_figure

    r = _compare("colorchecker_fl11.toml")
    assert AMPLIFY_GAIN == 10
    fig = delta_e_figure(r)
    heat, amp = [ax for ax in fig.axes if ax.images]      # the colour bar's axes has no image
    panel = np.asarray(amp.images[0].get_array(), dtype=np.float64)
    expected = _expected_panel(r, 10.0)
    np.testing.assert_allclose(panel, expected, atol=1e-9)
    assert "×10" in amp.get_title() and "10·Δa*" in amp.get_title()
    np.testing.assert_allclose(amplified_difference(r, gain=3.0), _expected_panel(r, 3.0), atol=1e-9)
    # equal colours are mid grey (L* = 50); FL11's large differences are far from it
    grey = np.asarray(colour.cctf_encoding(colour.XYZ_to_sRGB(colour.Lab_to_XYZ([50.0, 0, 0]),
                                                              apply_cctf_encoding=False), function="sRGB"))
    far = np.abs(panel[r.mask] - grey).max(axis=-1)
    assert far.max() > 0.3 and np.median(far) > 0.05


def test_outputs_show_the_amplified_panel(tmp_path):
    r = compare(load_scene(SCENES / "colorchecker_fl11.toml"), tmp_path, samples=16, progress=None, **BOARD)
    expected = _expected_panel(r, 10.0)
    for name in ("delta_e.png", "side_by_side.png"):
        with Image.open(tmp_path / name) as im:
            pixels = np.asarray(im.convert("RGB"), dtype=np.float64) / 255
        # the panel's most saturated patch colour appears in the figure (to 8-bit rounding)
        patch = expected[r.mask][np.argmax(np.ptp(expected[r.mask], axis=-1))]
        assert np.any(np.all(np.abs(pixels - patch) < 2.5 / 255, axis=-1)), name


# ----------------------------------------------------------------------------- RGB strategies

def test_prefiltered_rgb_render_equals_exact_and_colour_science_under_fl11():
    """A ColorChecker under FL11 head-on, prefiltered by its (only) light: every patch's XYZ
    equals exact mode's and colour-science's 1 nm integral to float32 rounding, in each space;
    naive sRGB is several ΔE away on the same patches."""
    from conftest import colorchecker_board, colorchecker_reference, patch_centres
    from engine import render

    scene = colorchecker_board("FL11", width=66, height=46)
    expected = colorchecker_reference("FL11")
    exact = render(scene, mode="exact")
    np.testing.assert_allclose(patch_centres(exact, scene), expected, rtol=2e-6, atol=1e-7)
    white = white_of("FL11")
    for space in ("sRGB", "XYZ", "Sharp RGB", "ACEScg"):
        rgb = render(scene, mode="rgb", rgb_space=space, rgb_prefilter="dominant")
        got = patch_centres(rgb, scene)
        np.testing.assert_allclose(got, expected, rtol=2e-6, atol=1e-7, err_msg=space)
        assert float(np.abs(rgb.xyz - exact.xyz).max()) < 2e-7, space
        assert de2000(got, expected, white).max() < DE_TOL
    naive = patch_centres(render(scene, mode="rgb"), scene)
    assert de2000(naive, expected, white).max() > 5.0


def test_naive_srgb_under_d65_with_the_d65_white_is_todays_rgb_mode_bit_for_bit(tmp_path):
    from conftest import colorchecker_board
    from engine import render

    scene = colorchecker_board("D65", width=66, height=46)
    today = render(scene, mode="rgb")
    naive = render(scene, mode="rgb", rgb_space="sRGB", rgb_prefilter="none")
    for key in ("xyz", "rgb", "mask", "object_id"):
        assert np.array_equal(getattr(today, key), getattr(naive, key)), key
    # and the values are today's formula: rgb(patch under D65) * rgb(D65 at Y = 1), back to XYZ
    from conftest import patch_centres
    expected = np.array([rgb_mode_xyz(_patch(p), "D65") for p in colour.SDS_COLOURCHECKERS[OHTA]])
    np.testing.assert_allclose(patch_centres(naive, scene), expected, rtol=2e-6, atol=1e-7)


def _two_light_board(share: float):
    """The FL11 board with a second light, tungsten A, from the same direction: intensities
    1 - share (FL11, named "fl11") and share (A)."""
    data = copy.deepcopy(tomllib.loads((SCENES / "colorchecker.toml").read_text()))
    data["render"].update(width=66, height=46)
    first = {**data["light"][0], "spectrum": "FL11", "intensity": 1.0 - share, "name": "fl11"}
    second = {**data["light"][0], "spectrum": "A", "intensity": share, "name": "tungsten"}
    data["light"] = [first, second] if share > 0 else [first]
    return scene_from_dict(data, base_dir=SCENES, source=f"FL11 + {share:g} A")


def test_prefiltering_error_grows_with_the_second_lights_share():
    """Prefiltered by FL11, direct lighting is exact while FL11 is the only light; as a
    tungsten light's share of the luminance grows, the error grows (the table of
    docs/rgb-strategies.md), and stays below naive sRGB's while FL11 dominates."""
    from engine.tools.strategies import Strategy, compare_strategies

    shares = (0.0, 0.1, 0.25, 0.5, 0.75)
    scenes = [(f"A share {t:g}", _two_light_board(t)) for t in shares]
    result = compare_strategies(scenes, strategies=(Strategy("sRGB", "fl11"), Strategy("sRGB"),
                                                    Strategy("Sharp RGB", "fl11")), progress=None)
    pre, naive, sharp = result.table("mean").T
    print("\nshare of A | prefiltered sRGB (by FL11) | naive sRGB | prefiltered Sharp (by FL11)")
    for t, a, b, c in zip(shares, pre, naive, sharp):
        print(f"{t:9.2f} | {a:26.3f} | {b:10.3f} | {c:.3f}")
    assert pre[0] < DE_TOL and sharp[0] < DE_TOL
    assert np.all(np.diff(pre) > 0) and np.all(np.diff(sharp) > 0)
    assert np.all(pre[:3] < naive[:3])
    # the error is the light's: recompute the 0.5 row's mean directly from two renders
    from engine import render
    from engine.tables import scene_white

    scene = scenes[3][1]
    exact, rgb = render(scene, mode="exact"), render(scene, mode="rgb", rgb_prefilter="fl11")
    mask = exact.mask & rgb.mask
    d = de2000(exact.xyz[mask].astype(float), rgb.xyz[mask].astype(float), scene_white(scene)[0])
    assert abs(float(d.mean()) - pre[3]) < DE_TOL


def test_compare_strategies_writes_the_table_and_figure(tmp_path, capsys):
    from engine.tools.strategies import FILES as STRATEGY_FILES

    out = tmp_path / "s"
    code = main(["compare", str(SCENES / "colorchecker_fl11.toml"), str(SCENES / "spheres.toml"),
                 "--strategies", "-o", str(out), "--width", "66", "--height", "46"])
    assert code == 0
    printed = capsys.readouterr().out
    assert "prefiltered Sharp RGB" in printed and "| colorchecker_fl11 |" in printed
    for name in STRATEGY_FILES:
        assert (out / name).stat().st_size > 0
    import csv

    rows = list(csv.DictReader((out / "strategies.csv").open(encoding="utf-8")))
    assert len(rows) == 2 * 10
    by = {(r["scene"], r["strategy"]): r for r in rows}
    assert float(by["colorchecker_fl11", "prefiltered Sharp RGB"]["max"]) < DE_TOL
    assert float(by["colorchecker_fl11", "naive sRGB"]["mean"]) > 2.0
    # the naive sRGB row is today's compare at N = 301 vs RGB mode (same renders, same white)
    stats = compare(load_scene(SCENES / "colorchecker_fl11.toml"), samples=301, progress=None,
                    width=66, height=46).stats["delta_e_2000"]
    assert abs(float(by["colorchecker_fl11", "naive sRGB"]["mean"]) - stats["mean"]) < DE_TOL
    assert abs(float(by["colorchecker_fl11", "naive sRGB"]["p95"]) - stats["p95"]) < DE_TOL
    with Image.open(out / "strategies.png") as im:
        assert im.size[0] > 600
