"""The pytest plugin ``engine.testing``: references, ΔE assertions, check_transform, fixtures.

Example suites run through the plugin with pytester (in-process); the statistics and the
ΔE tables are checked against numpy and colour-science computed here independently.
"""

from __future__ import annotations

import re
from importlib.metadata import entry_points
from pathlib import Path

import colour
import matplotlib.backends.backend_agg  # noqa: F401  imported here so that pytester's
import matplotlib.figure  # noqa: F401  in-process runs keep them instead of re-importing
import numpy as np
import pytest

import engine.testing as et
import spectra

pytest_plugins = ["pytester"]

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples" / "test_colour_transforms.py"
SCENE = ROOT / "data" / "scenes" / "colorchecker.toml"
SHAPE = colour.SpectralShape(400, 700, 1)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
PLUGIN = ("-p", "spectrashade",   # the entry point's name: works with or without autoloading
          "-p", "no:hypothesispytest")  # not used here; it re-imports hypothesis on every run


# ------------------------------------------------------------------------- independent maths

def _colour_xyz(reflectance_sd, illuminant: str) -> np.ndarray:
    """docs/design.md's reference, straight from colour-science: sd_to_XYZ over 400–700 nm / 100."""
    cmfs = colour.MSDS_CMFS[spectra.DEFAULT_OBSERVER].copy().align(SHAPE)
    light = colour.SDS_ILLUMINANTS[illuminant].copy().align(SHAPE)
    return colour.sd_to_XYZ(reflectance_sd.copy().align(SHAPE), cmfs, light,
                            method="Integration") / 100


def _colour_white(illuminant: str) -> np.ndarray:
    flat = colour.SpectralDistribution(np.ones(SHAPE.wavelengths.size), SHAPE.wavelengths)
    return _colour_xyz(flat, illuminant)


def _colour_de(a_xyz, b_xyz, white_xyz) -> np.ndarray:
    xy = colour.XYZ_to_xy(white_xyz)
    return colour.delta_E(colour.XYZ_to_Lab(np.asarray(a_xyz) / white_xyz[1], xy),
                          colour.XYZ_to_Lab(np.asarray(b_xyz) / white_xyz[1], xy), method="CIE 2000")


def _checker_sds():
    return colour.SDS_COLOURCHECKERS["ColorChecker N Ohta"]


# ------------------------------------------------------------------------- registration

def test_the_plugin_is_registered_through_the_pytest11_entry_point():
    eps = {ep.name: ep.value for ep in entry_points(group="pytest11")}
    assert eps.get("spectrashade") == "engine.testing"


def test_the_plugin_adds_no_autouse_fixture_and_leaves_unrelated_tests_alone(pytester):
    pytester.makepyfile(test_plain="""
        def test_plain(request):
            assert request.fixturenames == ["request"]
    """)
    result = pytester.runpytest(*PLUGIN)
    result.assert_outcomes(passed=1)
    fixtures = pytester.runpytest(*PLUGIN, "--fixtures")
    for name in ("colorchecker_references", "spectral_references", "render_reference",
                 "check_transform", "delta_e"):
        fixtures.stdout.fnmatch_lines([f"{name}*"])


# ------------------------------------------------------------------------- example suites

PASSING_SUITE = """
    import colour
    import numpy as np

    def test_round_trip(colorchecker_references, delta_e):
        refs = colorchecker_references("A")
        back = colour.sRGB_to_XYZ(colour.XYZ_to_sRGB(refs.xyz))
        result = delta_e(back, refs.xyz, white=refs.white_xyz, labels=refs.names, max=0.01)
        assert result.count == 24

    def test_any_spectra(spectral_references, delta_e):
        refs = spectral_references(["colorchecker:red", 0.5, {"rgb": [0.2, 0.4, 0.6]}], "FL11")
        delta_e(refs.xyz, refs.xyz, white=refs.white_xyz, mean=0.0, p95=0.0, max=0.0)

    def test_cat02(check_transform):
        def cat02(xyz, ws, wd):
            return colour.chromatic_adaptation(xyz, ws, wd, transform="CAT02")
        table = check_transform(cat02, direction="adaptation", illuminants=("A",))
        assert table.mean["A→D65"] < 3 and table.max["A→D65"] < 6, table
"""

FAILING_SUITE = """
    import colour
    import numpy as np

    def test_wrong_matrix(colorchecker_references, delta_e):
        refs = colorchecker_references("D65")
        m = np.asarray(colour.RGB_COLOURSPACES["sRGB"].matrix_XYZ_to_RGB)
        delta_e(refs.xyz @ m, refs.linear_srgb, space="linear_srgb", white=refs.white_xyz,
                labels=refs.names, mean=1.0, max=3.0)

    def test_fine(colorchecker_references, delta_e):
        refs = colorchecker_references()
        delta_e(refs.xyz, refs.xyz, max=0.0)
"""


def _worst_of_the_wrong_matrix() -> tuple[str, float]:
    refs = et.colorchecker_references("D65")
    m = np.asarray(colour.RGB_COLOURSPACES["sRGB"].matrix_XYZ_to_RGB)
    de = _colour_de(spectra.linear_srgb_to_xyz(refs.xyz @ m), refs.xyz, refs.white_xyz)
    return refs.names[int(np.argmax(de))], float(de.max())


def _heatmap_path(text: str) -> Path:
    m = re.search(r"ΔE heatmap: (\S+\.png)", text)
    assert m, text
    return Path(m.group(1))


def test_a_passing_suite_passes_through_the_plugin(pytester):
    pytester.makepyfile(test_passing=PASSING_SUITE)
    pytester.runpytest(*PLUGIN).assert_outcomes(passed=3)


def test_a_failing_suite_names_the_worst_patch_and_the_statistics_and_writes_the_heatmap(pytester):
    pytester.makepyfile(test_failing=FAILING_SUITE)
    result = pytester.runpytest(*PLUGIN)
    result.assert_outcomes(passed=1, failed=1)
    out = result.stdout.str()
    worst, worst_de = _worst_of_the_wrong_matrix()
    assert worst == "bluish green"
    result.stdout.fnmatch_lines([
        "*ΔE2000 check failed: mean * > 1; max * > 3*",
        "*over 24 patches: mean *, median *, p95 *, max *",
        "*CIE Lab white: XYZ (0.94911, 1, 1.0861)*",
        f"*1. {worst} *ΔE *{worst_de:.3f}*actual (*)*expected (*)*",
    ])
    for word in ("mean", "p95", "max"):
        assert word in out
    heatmap = _heatmap_path(out)
    assert heatmap.read_bytes()[:8] == PNG_MAGIC
    # next to the failing test's temporary files: <inner basetemp>/test_wrong_matrix0/
    assert heatmap.parent.name == "test_wrong_matrix0"
    assert f"heatmaps in {heatmap.parent}>" in out   # the delta_e fixture's tmp_path


def test_the_heatmap_option_collects_heatmaps_in_one_folder(pytester, tmp_path):
    pytester.makepyfile(test_failing=FAILING_SUITE)
    result = pytester.runpytest(*PLUGIN, f"--spectrashade-heatmaps={tmp_path / 'maps'}")
    result.assert_outcomes(passed=1, failed=1)
    heatmap = _heatmap_path(result.stdout.str())
    assert heatmap.parent.parent == tmp_path / "maps"
    assert "test_wrong_matrix" in heatmap.parent.name
    assert heatmap.read_bytes()[:8] == PNG_MAGIC


def test_the_examples_suite_is_green_and_its_xfail_really_fails(pytester):
    # the examples lie in this project, whose addopts run two processes: "-n 0" runs them in
    # this one (xdist's controller does not count the deselected tests)
    one = ("-p", "no:cacheprovider", "-n", "0")
    result = pytester.runpytest(*PLUGIN, *one, str(EXAMPLES))
    result.assert_outcomes(passed=10, xfailed=1)
    result = pytester.runpytest(*PLUGIN, *one, "--runxfail", "-k", "wrong", str(EXAMPLES))
    result.assert_outcomes(failed=1, deselected=10)
    result.stdout.fnmatch_lines(["*1. bluish green *ΔE *51.4*"])
    assert _heatmap_path(result.stdout.str()).is_file()


def test_the_delta_e_fixture_writes_into_tmp_path(delta_e, tmp_path):
    assert delta_e.heatmap_dir == tmp_path
    with pytest.raises(AssertionError) as info:
        delta_e(np.full((3, 3), 0.5), np.full((3, 3), 0.4), max=0.1)
    heatmap = _heatmap_path(str(info.value))
    assert heatmap.parent == tmp_path and heatmap.read_bytes()[:8] == PNG_MAGIC


# ------------------------------------------------------------------------- references

def test_colorchecker_references_are_colour_sciences_1nm_integral():
    refs = et.colorchecker_references("A")
    sds = _checker_sds()
    assert refs.names == tuple(sds)
    assert refs.reflectances.shape == (24, 301) and refs.xyz.shape == (24, 3)
    assert refs.illuminant == "A" and refs.observer == spectra.DEFAULT_OBSERVER
    expected = np.stack([_colour_xyz(sds[n], "A") for n in refs.names])
    np.testing.assert_allclose(refs.xyz, expected, rtol=0, atol=1e-12)
    np.testing.assert_allclose(refs.white_xyz, _colour_white("A"), rtol=0, atol=1e-12)
    assert refs.white_xyz[1] == pytest.approx(1.0, abs=1e-12)
    with pytest.raises(ValueError):
        refs.xyz[0, 0] = 1.0  # cached and shared: read-only
    assert refs.index("Bluish Green") == 5
    np.testing.assert_allclose(refs.linear_srgb, spectra.xyz_to_linear_srgb(refs.xyz))
    np.testing.assert_allclose(refs.srgb, colour.cctf_encoding(refs.linear_srgb, function="sRGB"))


def test_spectral_references_take_any_spectrum_reference_and_observer():
    observer = "CIE 1964 10 Degree Standard Observer"
    refs = et.spectral_references(["colorchecker:red", 0.5, {"rgb": [0.2, 0.4, 0.6]}],
                                  "blackbody:3200", observer)
    assert refs.names == ("colorchecker:red", "0.5", "rgb:0.2,0.4,0.6")
    assert refs.observer == observer and refs.illuminant == "blackbody:3200"
    np.testing.assert_allclose(refs.xyz[1], 0.5 * refs.white_xyz, atol=1e-12)
    named = et.spectral_references([0.2, 0.3], names=["dark", "darker"])
    assert named.names == ("dark", "darker") and named.illuminant == "D65"
    with pytest.raises(ValueError, match="2 names for 1 spectra"):
        et.spectral_references([0.2], names=["a", "b"])


def test_render_reference_exact_is_the_301_bin_box_integral():
    small = {"width": 66, "height": 46}
    exact = et.render_reference(SCENE, **small)
    n8 = et.render_reference(SCENE, mode="spectral", samples=8, **small)
    assert n8.sampling.n == 8 and exact.xyz.shape == (46, 66, 3)
    assert exact.settings.mode == "exact"
    box = et.render_reference(SCENE, mode="spectral", samples=301, placement="box", **small)
    np.testing.assert_allclose(box.xyz, exact.xyz, rtol=1e-5, atol=1e-6)
    # the patches' pixels are the 1 nm reference (directional D65 light, head-on, diffuse)
    refs = et.colorchecker_references("D65")
    covered = exact.xyz[exact.mask].astype(np.float64)
    nearest = np.min(np.abs(covered[:, None, :] - refs.xyz[None, :, :]).max(axis=-1), axis=1)
    assert nearest.max() < 1e-5
    with pytest.raises(ValueError, match="samples="):
        et.render_reference(SCENE, samples=31, **small)


# ------------------------------------------------------------------------- assert_delta_e

def _pair(seed: int = 1, n: int = 40):
    rng = np.random.default_rng(seed)
    expected = rng.uniform(0.05, 0.9, (n, 3))
    actual = expected * rng.uniform(0.97, 1.03, (n, 3))
    return actual, expected


def test_assert_delta_e_statistics_are_numpys():
    actual, expected = _pair()
    white = spectra.srgb_white_xyz()
    de = _colour_de(actual, expected, white)
    result = et.assert_delta_e(actual, expected, max=1e9)
    np.testing.assert_allclose(result.delta_e, de, rtol=1e-12)
    assert result.mean == pytest.approx(np.mean(de), rel=1e-12)
    assert result.median == pytest.approx(np.median(de), rel=1e-12)
    assert result.p95 == pytest.approx(np.percentile(de, 95), rel=1e-12)
    assert result.max == pytest.approx(np.max(de), rel=1e-12)
    assert result.count == 40 and result.non_finite == 0
    np.testing.assert_allclose(result.white_xyz, white)


@pytest.mark.parametrize("limit", ["mean", "p95", "max"])
def test_each_limit_passes_just_above_and_fails_just_below(limit, tmp_path):
    actual, expected = _pair()
    de = _colour_de(actual, expected, spectra.srgb_white_xyz())
    value = {"mean": np.mean(de), "p95": np.percentile(de, 95), "max": np.max(de)}[limit]
    et.assert_delta_e(actual, expected, **{limit: value * 1.0001})
    with pytest.raises(AssertionError) as info:
        et.assert_delta_e(actual, expected, heatmap_dir=tmp_path, **{limit: value * 0.9999})
    first = str(info.value).splitlines()[0]
    assert first == f"ΔE2000 check failed: {limit} {value:.4g} > {value * 0.9999:g}"


def test_the_failure_message_lists_the_five_worst_patches_with_both_values(tmp_path):
    actual, expected = _pair()
    labels = [f"swatch {i}" for i in range(40)]
    de = _colour_de(actual, expected, spectra.srgb_white_xyz())
    with pytest.raises(AssertionError) as info:
        et.assert_delta_e(actual, expected, labels=labels, mean=0.01, heatmap_dir=tmp_path)
    msg = str(info.value)
    assert "the sRGB D65 white" in msg
    rows = [line for line in msg.splitlines() if re.match(r"\s+\d\. ", line)]
    assert len(rows) == 5
    for rank, i in enumerate(np.argsort(-de)[:5], start=1):
        assert rows[rank - 1].split()[:3] == [f"{rank}.", "swatch", str(i)]
        assert f"{de[i]:.3f}" in rows[rank - 1]
        assert et._triple(actual[i]) in rows[rank - 1] and et._triple(expected[i]) in rows[rank - 1]
    heatmap = _heatmap_path(msg)
    assert heatmap.parent == tmp_path and heatmap.read_bytes()[:8] == PNG_MAGIC


def test_images_are_reported_by_pixel_and_masks_exclude_pixels(tmp_path):
    expected = np.full((5, 7, 3), 0.4)
    actual = expected.copy()
    actual[3, 4] *= 1.3            # the worst pixel
    actual[1, 2] *= 1.1
    actual[0, 0] = (5.0, 0.1, 0.1)  # hidden by the mask
    mask = np.ones((5, 7), dtype=bool)
    mask[0, 0] = False
    with pytest.raises(AssertionError) as info:
        et.assert_delta_e(actual, expected, mask=mask, max=0.5, heatmap_dir=tmp_path)
    msg = str(info.value)
    de = _colour_de(actual[3, 4], expected[3, 4], spectra.srgb_white_xyz())
    assert "over 34 pixels (5×7 image, masked)" in msg
    assert re.search(r"1\. pixel \(row 3, col 4\)\s+ΔE\s+" + f"{de:.3f}", msg)
    assert "2. pixel (row 1, col 2)" in msg and "row 0, col 0" not in msg
    assert _heatmap_path(msg).read_bytes()[:8] == PNG_MAGIC
    result = et.assert_delta_e(actual, expected, mask=mask, max=de + 1e-9)
    assert np.isnan(result.delta_e[0, 0]) and result.count == 34


def test_non_finite_values_fail_whatever_the_limits(tmp_path):
    actual, expected = _pair(n=6)
    actual[2, 1] = np.nan
    with pytest.raises(AssertionError, match=r"1 patch with non-finite") as info:
        et.assert_delta_e(actual, expected, max=1e9, heatmap_dir=tmp_path)
    assert "1. patch 2  non-finite" in str(info.value)


@pytest.mark.parametrize("space", ["linear_srgb", "srgb"])
def test_rgb_spaces_are_converted_to_xyz_first(space):
    actual, expected = _pair(seed=3)
    convert = {"linear_srgb": lambda x: x,
               "srgb": lambda x: colour.cctf_encoding(x, function="sRGB")}[space]
    result = et.assert_delta_e(convert(actual), convert(expected), space=space, max=1e9)
    ref = _colour_de(spectra.linear_srgb_to_xyz(actual), spectra.linear_srgb_to_xyz(expected),
                     spectra.srgb_white_xyz())
    np.testing.assert_allclose(result.delta_e, ref, rtol=1e-9)


def test_the_plain_function_names_a_temporary_heatmap_path():
    with pytest.raises(AssertionError) as info:
        et.assert_delta_e(np.full((24, 3), 0.3), np.full((24, 3), 0.2), max=1.0)
    heatmap = _heatmap_path(str(info.value))
    assert "spectrashade-delta-e-" in str(heatmap.parent) and heatmap.is_file()


def test_bad_calls_are_errors_not_failures():
    a = np.zeros((4, 3))
    with pytest.raises(ValueError, match="at least one limit"):
        et.assert_delta_e(a, a)
    with pytest.raises(ValueError, match="shape"):
        et.assert_delta_e(a, np.zeros((5, 3)), max=1)
    with pytest.raises(ValueError, match="space"):
        et.assert_delta_e(a, a, max=1, space="lab")
    with pytest.raises(ValueError, match="3 labels for 4 patches"):
        et.assert_delta_e(a, a, max=1, labels=["a", "b", "c"])
    with pytest.raises(ValueError, match="max="):
        et.assert_delta_e(a, a, max=-1)


# ------------------------------------------------------------------------- check_transform

def _cat(transform):
    return lambda xyz, ws, wd: colour.chromatic_adaptation(xyz, ws, wd, method="Von Kries",
                                                           transform=transform)


@pytest.mark.parametrize("transform", ["CAT02", "Bradford"])
def test_adaptation_tables_match_colour_science_computed_independently(transform):
    table = et.check_transform(_cat(transform), direction="adaptation", illuminants=("A", "FL11"),
                               target="D65")
    assert table.columns == ("A→D65", "FL11→D65") and table.delta_e.shape == (24, 2)
    sds = _checker_sds()
    w_dst = _colour_white("D65")
    truth = np.stack([_colour_xyz(sds[n], "D65") for n in table.names])
    for k, source in enumerate(("A", "FL11")):
        xyz_src = np.stack([_colour_xyz(sds[n], source) for n in table.names])
        adapted = colour.adaptation.chromatic_adaptation_VonKries(
            xyz_src, _colour_white(source), w_dst, transform=transform)
        de = _colour_de(adapted, truth, w_dst)
        np.testing.assert_allclose(table.delta_e[:, k], de, rtol=0, atol=1e-9)
        assert table.mean[table.columns[k]] == pytest.approx(de.mean(), abs=1e-9)
        assert table.max[table.columns[k]] == pytest.approx(de.max(), abs=1e-9)
    text = table.to_markdown()
    assert "| magenta |" in text and "| **mean** |" in text and "| **max** |" in text
    assert str(table) == text


def test_xyz_to_rgb_compares_with_the_reference_linear_srgb():
    m = np.asarray(colour.RGB_COLOURSPACES["sRGB"].matrix_XYZ_to_RGB)
    table = et.check_transform(lambda xyz: xyz @ m, illuminants=("D65", "A"))
    assert table.direction == "xyz->rgb" and table.columns == ("D65", "A")
    for k, light in enumerate(("D65", "A")):
        refs = et.colorchecker_references(light)
        de = _colour_de(spectra.linear_srgb_to_xyz(refs.xyz @ m), refs.xyz, refs.white_xyz)
        np.testing.assert_allclose(table[light], de, rtol=0, atol=1e-9)
    worst = np.unravel_index(np.argmax(table.delta_e), table.delta_e.shape)
    assert table.worst(1)[0][:2] == (table.names[worst[0]], table.columns[worst[1]])
    exact = et.check_transform(lambda xyz: colour.XYZ_to_sRGB(xyz), space="srgb")
    assert exact.overall["max"] < 1e-9


def test_rgb_to_xyz_and_xyz_to_xyz_get_the_reference_inputs():
    seen = {}

    def record(key):
        def fn(values):
            seen[key] = np.array(values)
            return spectra.linear_srgb_to_xyz(values) if key == "rgb" else values
        return fn

    et.check_transform(record("rgb"), direction="rgb->xyz", illuminants=("FL2",))
    et.check_transform(record("xyz"), direction="xyz->xyz", illuminants=("FL2",))
    refs = et.colorchecker_references("FL2")
    np.testing.assert_array_equal(seen["rgb"], refs.linear_srgb)
    np.testing.assert_array_equal(seen["xyz"], refs.xyz)
    table = et.check_transform(lambda rgb: colour.sRGB_to_XYZ(rgb), direction="rgb->xyz",
                               space="srgb", illuminants=("FL2",))
    assert 0 < table.overall["max"] < 0.01   # colour-science's RGB→XYZ is not the exact inverse


def test_a_function_returning_the_wrong_shape_is_an_error():
    with pytest.raises(ValueError, match=r"returned shape \(24, 4\).*expected \(24, 3\)"):
        et.check_transform(lambda xyz: np.zeros((24, 4)), illuminants=("D65",))
    with pytest.raises(ValueError, match="direction"):
        et.check_transform(lambda xyz: xyz, direction="lab->xyz")


# ------------------------------------------------------------------------- issue 17: limits, spaces, charts

D65_XY = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]


def test_check_transform_limits_pass_and_fail_with_the_assert_delta_e_message(tmp_path):
    m = np.asarray(colour.RGB_COLOURSPACES["sRGB"].matrix_XYZ_to_RGB)
    table = et.check_transform(lambda xyz: xyz @ m.T, illuminants=("D65", "A"), max=1e-6)
    assert table.overall["max"] < 1e-6

    def transposed(xyz):
        return xyz @ m

    with pytest.raises(AssertionError) as info:
        et.check_transform(transposed, illuminants=("D65", "A"), mean=1.0, max=3.0,
                           heatmap_dir=tmp_path)
    message = str(info.value)
    table = et.check_transform(transposed, illuminants=("D65", "A"))
    worst_patch, worst_column, worst = table.worst(1)[0]
    assert message.startswith(f"ΔE2000 check failed: mean {table.overall['mean']:.4g} > 1; "
                              f"max {worst:.4g} > 3")
    assert "over 48 patches × illuminants of transposed" in message
    assert f"1. {worst_patch} @ {worst_column}" in message
    assert _heatmap_path(message).parent == tmp_path and _heatmap_path(message).exists()
    # independent ΔE of the worst cell
    k = table.columns.index(worst_column)
    refs = et.colorchecker_references(worst_column)
    i = refs.index(worst_patch)
    assert abs(_colour_de(spectra.linear_srgb_to_xyz(refs.xyz @ m)[i], refs.xyz[i],
                          refs.white_xyz) - table.delta_e[i, k]) < 1e-9


def test_check_transform_non_finite_output_fails_a_limit(tmp_path):
    def broken(xyz):
        out = np.array(xyz)
        out[3] = np.nan
        return out

    with pytest.raises(AssertionError, match="1 patch with non-finite"):
        et.check_transform(broken, direction="xyz->xyz", illuminants=("D65",), max=1.0,
                           heatmap_dir=tmp_path)


@pytest.mark.parametrize("space", ["ACEScg", "ITU-R BT.2020", "ProPhoto RGB"])
def test_any_colour_science_colourspace(space):
    exact = et.check_transform(
        lambda xyz: colour.XYZ_to_RGB(xyz, space, illuminant=D65_XY), space=space,
        illuminants=("D65", "FL2"), max=1e-9)
    assert exact.overall["max"] < 1e-9
    # colour-science's RGB → XYZ matrices are its XYZ → RGB ones inverted, except where a
    # standard rounds both (ProPhoto/ROMM: ΔE 0.016, like sRGB's 0.007)
    tolerance = 0.02 if space == "ProPhoto RGB" else 1e-9
    back = et.check_transform(
        lambda rgb: colour.RGB_to_XYZ(rgb, space, illuminant=D65_XY), direction="rgb->xyz",
        space=space, illuminants=("A",), max=tolerance)
    assert back.overall["max"] < tolerance
    refs = et.colorchecker_references("D65")
    assert np.abs(refs.rgb(space) - colour.XYZ_to_RGB(refs.xyz, space, illuminant=D65_XY)).max() < 1e-12
    wrong = et.check_transform(lambda xyz: colour.XYZ_to_RGB(xyz, space, illuminant=D65_XY,
                                                             chromatic_adaptation_transform=None),
                               space=space, illuminants=("D65",))
    adapts = not np.allclose(colour.RGB_COLOURSPACES[space].whitepoint, D65_XY)
    assert (wrong.overall["max"] > 0.1) == adapts


def test_assert_delta_e_in_a_colourspace(tmp_path):
    refs = et.colorchecker_references("D65")
    p3 = colour.XYZ_to_RGB(refs.xyz, "Display P3", illuminant=D65_XY)
    et.assert_delta_e(p3, refs.rgb("display p3"), space="Display P3", max=1e-9)
    with pytest.raises(ValueError, match="colour-science RGB colourspace"):
        et.assert_delta_e(p3, p3, space="P4", max=1)


def test_references_carry_the_spectra_and_a_sensor_reading():
    refs = et.colorchecker_references("FL11")
    fl11 = colour.SDS_ILLUMINANTS["FL11"].copy().align(SHAPE).values
    cmfs = colour.MSDS_CMFS[spectra.DEFAULT_OBSERVER].copy().align(SHAPE).values
    assert np.allclose(refs.illuminant_spectrum, fl11, rtol=0, atol=1e-12)
    assert np.allclose(refs.cmfs, cmfs, rtol=0, atol=1e-12)
    assert np.array_equal(refs.wavelengths, SHAPE.wavelengths)
    cam = colour.MSDS_CAMERA_SENSITIVITIES["Nikon 5100 (NPL)"].copy().align(SHAPE).values
    k = cmfs[:, 1].sum() / cam[:, 1].sum()
    patches = np.array([sd.copy().align(SHAPE).values for sd in _checker_sds().values()])
    expected = (patches * fl11) @ (cam * k) / (fl11 @ cmfs[:, 1])
    assert np.abs(refs.sensor_rgb("Nikon 5100 (NPL)") - expected).max() < 1e-12


def test_charts():
    babel = et.chart_references("babelcolor", "A")
    sds = colour.SDS_COLOURCHECKERS["BabelColor Average"]
    assert babel.names == tuple(sds)
    expected = np.array([_colour_xyz(sd, "A") for sd in sds.values()])
    assert np.abs(babel.xyz - expected).max() < 1e-12
    names, values = et.narrowband_reflectances()
    assert len(names) == 37 and values.shape == (37, 301)
    assert values.min() >= 0.02 - 1e-12 and values.max() <= 0.9 + 1e-12
    metamers_d65 = et.chart_references("metamers", "D65")
    metamers_a = et.chart_references("metamers", "A")
    assert len(metamers_d65) == 48
    assert np.abs(metamers_d65.xyz[:24] - metamers_d65.xyz[24:]).max() < 1e-12
    shift = _colour_de(metamers_a.xyz[:24], metamers_a.xyz[24:], metamers_a.white_xyz)
    assert shift.max() > 1.0  # metamers under D65, told apart under A
    assert 0.01 - 1e-9 <= metamers_a.reflectances.min() and metamers_a.reflectances.max() <= 0.99 + 1e-9
    with pytest.raises(ValueError, match="did you mean 'babelcolor'"):
        et.chart_references("babelcolour")
    table = et.check_transform(lambda xyz: xyz, direction="xyz->xyz", reference="narrowband",
                               illuminants=("D65",), max=0.0)
    assert table.names[0] == "band 410 nm"


def test_camera_direction_needs_a_sensor_and_compares_with_xyz():
    with pytest.raises(ValueError, match="needs sensor="):
        et.check_transform(lambda rgb: rgb, direction="camera->xyz")
    refs = et.colorchecker_references("D65")
    cam = refs.sensor_rgb("Nikon 5100 (NPL)")
    m, *_ = np.linalg.lstsq(cam, refs.xyz, rcond=None)
    table = et.check_transform(lambda rgb: rgb @ m, direction="camera->xyz",
                               sensor="Nikon 5100 (NPL)", illuminants=("D65",))
    assert np.abs(table["D65"] - _colour_de(cam @ m, refs.xyz, refs.white_xyz)).max() < 1e-9


def test_the_check_transform_fixture_writes_its_heatmap_into_tmp_path(pytester):
    pytester.makepyfile(test_limits="""
        def test_identity_is_not_a_matrix(check_transform, tmp_path):
            check_transform(lambda xyz: xyz, illuminants=("D65",), max=1.0)
    """)
    result = pytester.runpytest(*PLUGIN)
    result.assert_outcomes(failed=1)
    text = result.stdout.str()
    assert "ΔE2000 check failed: max" in text and "test_identity_is_not_a_matrix0" in text
