"""Spectrum references (spectra.sources): every kind resolves to what colour-science gives.

Expected values are computed here with colour-science (its own datasets and its own
``SpectralDistribution.align`` onto 400–700 nm at 1 nm), never copied from the module.
"""

from __future__ import annotations

import math

import colour
import numpy as np
import pytest

from spectra import SpectrumError, reference_xyz, resolve_spectrum
from spectra.sources import Spectrum, colorchecker_patch_names, illuminant_names, light_source_names

SHAPE = colour.SpectralShape(400, 700, 1)
WL = np.arange(400, 701, dtype=float)
OHTA = colour.SDS_COLOURCHECKERS["ColorChecker N Ohta"]
SRGB = colour.RGB_COLOURSPACES["sRGB"]


def aligned(sd: colour.SpectralDistribution) -> np.ndarray:
    """colour-science's own alignment of ``sd`` onto the 400–700 nm, 1 nm grid."""
    return np.asarray(sd.copy().align(SHAPE).values, dtype=float)


# --------------------------------------------------------------------------- kinds that resolve


@pytest.mark.parametrize("x", [0.0, 0.18, 0.5, 1.0, 3])
def test_constant(x):
    s = resolve_spectrum(x)
    assert isinstance(s, Spectrum)
    assert s.values.shape == (301,)
    assert np.all(s.values == float(x))
    assert s.is_constant


@pytest.mark.parametrize("written, name", [
    ("D65", "D65"), ("d65", "D65"), ("a", "A"), ("A", "A"), ("fl2", "FL2"), ("Fl11", "FL11"),
    ("FL11", "FL11"), ("led-rgb1", "LED-RGB1"), ("LED-B1", "LED-B1"), (" D50 ", "D50"),
])
def test_illuminant_names_case_insensitive(written, name):
    expected = aligned(colour.SDS_ILLUMINANTS[name])
    assert expected.min() >= 0  # no interpolation overshoot to clip for these
    np.testing.assert_allclose(resolve_spectrum(written).values, expected, rtol=1e-12, atol=0)


def test_illuminant_names_lists_colour_science_names():
    assert set(illuminant_names()) == set(colour.SDS_ILLUMINANTS)


@pytest.mark.parametrize("written, name", [
    ("Philips TL-84", "Philips TL-84"), ("philips tl-84", "Philips TL-84"), ("LPS", "LPS"),
    (" hps ", "HPS"), ("3-LED-1 (457/540/605)", "3-LED-1 (457/540/605)"),
    ("kinoton 75p", "Kinoton 75P"),  # 2 nm table
])
def test_light_source_names_case_insensitive(written, name):
    expected = np.maximum(aligned(colour.SDS_LIGHT_SOURCES[name]), 0.0)
    s = resolve_spectrum(written)
    np.testing.assert_allclose(s.values, expected, rtol=1e-12, atol=0)
    assert s.label == written


def test_light_source_names_lists_colour_science_names():
    assert set(light_source_names()) == set(colour.SDS_LIGHT_SOURCES)
    # the two datasets share no name, so a name means one spectrum
    assert not {n.lower() for n in illuminant_names()} & {n.lower() for n in light_source_names()}


def test_unknown_light_source_suggests():
    msg = _error("Philips TL-83")
    assert "illuminant or light source" in msg and "'Philips TL-84'" in msg


@pytest.mark.parametrize("patch", list(OHTA))
def test_colorchecker_patches(patch):
    expected = aligned(OHTA[patch])
    np.testing.assert_allclose(resolve_spectrum(f"colorchecker:{patch}").values, expected,
                               rtol=1e-12, atol=0)
    # prefix and patch names are case-insensitive
    np.testing.assert_allclose(resolve_spectrum(f"ColorChecker:{patch.upper()}").values,
                               expected, rtol=1e-12, atol=0)


def test_colorchecker_patch_names_are_the_ohta_chart():
    assert colorchecker_patch_names() == list(OHTA)
    assert len(colorchecker_patch_names()) == 24


@pytest.mark.parametrize("kelvin", [1000, 2856, 3200, 5000.5, 6500, 12000])
def test_blackbody(kelvin):
    expected = np.asarray(colour.sd_blackbody(kelvin, SHAPE).values)
    np.testing.assert_allclose(resolve_spectrum(f"blackbody:{kelvin}").values, expected,
                               rtol=1e-12, atol=0)
    np.testing.assert_allclose(resolve_spectrum(f"BlackBody: {kelvin}").values, expected,
                               rtol=1e-12, atol=0)


def _csv_table():
    wl = np.arange(380.0, 781.0, 5.0)
    v = 0.4 + 0.3 * np.sin(wl / 37.0) + 0.1 * np.cos(wl / 11.0)
    return wl, v


def test_csv_with_header_and_comments(tmp_path):
    wl, v = _csv_table()
    lines = ["# measured with a made-up spectrometer", "", "wavelength_nm,value", "# data:"]
    lines += [f"{a:g},{b:.17g}" for a, b in zip(wl, v)]
    lines.insert(20, "# a comment in the middle")
    lines.insert(30, "")
    path = tmp_path / "spec.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    expected = aligned(colour.SpectralDistribution(v, wl))
    assert expected.min() > 0
    np.testing.assert_allclose(resolve_spectrum({"csv": str(path)}).values, expected,
                               rtol=1e-12, atol=0)
    # relative paths are relative to base_dir (the scene file's folder)
    np.testing.assert_allclose(resolve_spectrum({"csv": "spec.csv"}, base_dir=tmp_path).values,
                               expected, rtol=1e-12, atol=0)


def test_csv_without_header_spaces_and_bom(tmp_path):
    wl, v = _csv_table()
    path = tmp_path / "plain.csv"
    path.write_text("\ufeff" + "\n".join(f" {a:g} , {b:.17g} " for a, b in zip(wl, v)),
                    encoding="utf-8")
    np.testing.assert_allclose(resolve_spectrum({"csv": str(path)}).values,
                               aligned(colour.SpectralDistribution(v, wl)), rtol=1e-12, atol=0)


@pytest.mark.filterwarnings("ignore:.*not uniform")
@pytest.mark.parametrize("wl", [
    np.arange(390.0, 711.0, 10.0),                                   # uniform: Sprague
    np.array([395.0, 400, 420, 455, 480, 530, 560, 600, 610, 650, 690, 705]),  # non-uniform
    np.arange(400.0, 701.0, 1.0),                                    # already on the grid
])
def test_inline_table_equals_colour_align(wl):
    v = 0.5 + 0.25 * np.sin(wl / 45.0)
    expected = aligned(colour.SpectralDistribution(v, wl))
    assert expected.min() > 0
    got = resolve_spectrum({"wavelengths": wl.tolist(), "values": v.tolist()}).values
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=0)


def test_interpolation_overshoot_is_clipped_to_zero():
    wl = np.arange(400.0, 701.0, 10.0)
    v = np.where(wl == 550.0, 1.0, 0.0)
    raw = aligned(colour.SpectralDistribution(v, wl))
    assert raw.min() < 0  # Sprague rings around the spike: the case this test is about
    got = resolve_spectrum({"wavelengths": wl.tolist(), "values": v.tolist()}).values
    np.testing.assert_allclose(got, np.maximum(raw, 0.0), rtol=1e-12, atol=0)


# Measured: the largest XYZ difference over the colours below is 2.94e-3, for white. The
# recovery reproduces the colour under D65 over colour-science's full range, while the engine
# integrates D65 over 400–700 nm only, whose white is (x, y) = (0.31270, 0.32947) rather than
# sRGB's (0.3127, 0.3290) (see test_sampling.py): a reflectance of 1 gets the 400–700 D65
# white, off by 2.9e-3 in X and Z. 4e-3 keeps a margin above that systematic difference.
RGB_XYZ_TOLERANCE = 4e-3


@pytest.mark.parametrize("rgb", [
    (1.0, 1.0, 1.0), (0.5, 0.5, 0.5), (0.18, 0.18, 0.18), (0.2, 0.5, 0.8), (0.9, 0.1, 0.1),
    (0.1, 0.9, 0.1), (0.05, 0.05, 0.9), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0),
    (0.0, 0.0, 0.0), (0.3, 0.6, 0.2),
])
def test_rgb_reflectance(rgb):
    r = resolve_spectrum({"rgb": list(rgb)}).values
    assert r.shape == (301,)
    assert r.min() >= 0.0 and r.max() <= 1.0
    d65 = aligned(colour.SDS_ILLUMINANTS["D65"])
    cmf = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"].copy().align(SHAPE)
    xyz = colour.sd_to_XYZ(colour.SpectralDistribution(r, WL), cmf,
                           colour.SpectralDistribution(d65, WL), method="Integration",
                           shape=SHAPE) / 100
    expected = colour.RGB_to_XYZ(np.array(rgb), SRGB, illuminant=None)
    np.testing.assert_allclose(xyz, expected, rtol=0, atol=RGB_XYZ_TOLERANCE)
    # the engine's own 1 nm reference agrees with colour's integration
    np.testing.assert_allclose(reference_xyz(r, d65), xyz, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("rgb", [(1.5, 0.2, 0.1), (2.0, 2.0, 2.0), (0.0, 3.0, 0.0)])
def test_rgb_out_of_range_stays_physical(rgb):
    r = resolve_spectrum({"rgb": list(rgb)}).values
    assert np.all(np.isfinite(r)) and r.min() >= 0.0 and r.max() <= 1.0


def _line_energy_expected(c, w):
    """Energy of a Gaussian of FWHM w centred on c inside [399.5, 700.5] (erf, exact)."""
    sigma = w / (2 * math.sqrt(2 * math.log(2)))
    cdf = lambda x: 0.5 * (1 + math.erf((x - c) / (sigma * math.sqrt(2))))  # noqa: E731
    return cdf(700.5) - cdf(399.5)


@pytest.mark.parametrize("centre, width", [(589.0, 1.0), (550.0, 0.1), (450.3, 5.0),
                                           (620.0, 20.0), (400.0, 0.1), (700.0, 0.1),
                                           (550.5, 0.1), (510.0, 0.01)])
def test_line_total_energy(centre, width):
    v = resolve_spectrum({"line": centre, "width": width}).values
    assert v.min() >= 0
    expected = _line_energy_expected(centre, width)
    if 405 <= centre <= 695 and width <= 5:
        assert expected == pytest.approx(1.0, abs=1e-15)
    assert v.sum() == pytest.approx(expected, rel=1e-12)
    # the energy sits around the centre: the mean wavelength is the centre (symmetric line)
    if 420 <= centre <= 680:
        assert (v @ WL) / v.sum() == pytest.approx(centre, abs=1e-9)


def test_line_default_width_is_one_nm():
    v = resolve_spectrum({"line": 589.0}).values
    np.testing.assert_allclose(v, resolve_spectrum({"line": 589.0, "width": 1.0}).values)


def test_line_on_a_cell_edge_splits_half_half():
    v = resolve_spectrum({"line": 550.5, "width": 0.1}).values
    i550, i551 = 150, 151
    assert WL[i550] == 550 and WL[i551] == 551
    assert v[i550] == pytest.approx(0.5, rel=1e-12)
    assert v[i551] == pytest.approx(0.5, rel=1e-12)
    others = np.delete(v, [i550, i551])
    assert np.all(others < 1e-300)


def test_line_inside_a_cell_stays_in_that_cell():
    # 612.2 nm is 0.3 nm (7 sigma for a 0.1 nm FWHM) from the cell edge at 612.5 nm: the
    # neighbour cell gets the Gaussian tail, about 1e-12.
    v = resolve_spectrum({"line": 612.2, "width": 0.1}).values
    assert v[212] == pytest.approx(1.0, rel=1e-11)
    assert np.delete(v, 212).max() < 1e-11
    assert v[213] > v[211]  # the nearer edge leaks more


def test_spectral_distribution_objects():
    wl = np.arange(380.0, 781.0, 5.0)
    v = 1.0 + 0.5 * np.cos(wl / 50.0)
    sd = colour.SpectralDistribution(v, wl, name="my light")
    got = resolve_spectrum(sd)
    np.testing.assert_allclose(got.values, aligned(sd), rtol=1e-12, atol=0)
    assert got.label == "my light"
    np.testing.assert_allclose(resolve_spectrum(colour.SDS_ILLUMINANTS["FL11"]).values,
                               aligned(colour.SDS_ILLUMINANTS["FL11"]), rtol=1e-12, atol=0)
    assert np.all(sd.values == v)  # the caller's object is not modified


def test_301_value_arrays():
    a = np.linspace(0.1, 0.9, 301)
    np.testing.assert_array_equal(resolve_spectrum(a).values, a)
    np.testing.assert_array_equal(resolve_spectrum(a.tolist()).values, a)
    np.testing.assert_array_equal(resolve_spectrum(tuple(a)).values, a)
    s = resolve_spectrum(a)
    a[0] = 5.0  # a copy is kept: the caller's array can change afterwards
    assert s.values[0] == pytest.approx(0.1)
    with pytest.raises(ValueError):
        s.values[0] = 1.0  # read-only


def test_spectrum_passes_through():
    s = resolve_spectrum("D65")
    assert resolve_spectrum(s) is s


# --------------------------------------------------------------------------------------- errors


def test_spectrum_error_is_a_value_error():
    assert issubclass(SpectrumError, ValueError)


def _error(ref, **kw) -> str:
    with pytest.raises(SpectrumError) as info:
        resolve_spectrum(ref, **kw)
    return str(info.value)


@pytest.mark.parametrize("ref, suggestion", [("D56", "'D65'"), ("F11", "'FL11'"),
                                             ("d66", "'D65'"), ("LED-RGB", "'LED-RGB1'")])
def test_unknown_illuminant_suggests(ref, suggestion):
    msg = _error(ref)
    assert repr(ref) in msg
    assert "did you mean" in msg and suggestion in msg


@pytest.mark.parametrize("ref, suggestion", [("colorchecker:dark skn", "'dark skin'"),
                                             ("colorchecker:blue-sky", "'blue sky'"),
                                             ("colorchecker:bluish-green", "'bluish green'")])
def test_unknown_patch_suggests(ref, suggestion):
    msg = _error(ref)
    assert repr(ref) in msg
    assert suggestion in msg


def test_bad_prefix():
    msg = _error("colourchecker:red")
    assert "'colourchecker:red'" in msg and "prefix" in msg and "'colorchecker'" in msg
    msg = _error("spline:400")
    assert "'spline:400'" in msg and "prefix" in msg


@pytest.mark.parametrize("ref", ["blackbody:hot", "blackbody:-5", "blackbody:nan", "blackbody:"])
def test_bad_blackbody(ref):
    assert repr(ref) in _error(ref)


@pytest.mark.parametrize("ref", [-0.1, -1, float("-inf")])
def test_negative_constant(ref):
    msg = _error(ref)
    assert repr(ref) in msg


@pytest.mark.parametrize("ref", [float("nan"), float("inf"), np.float64("nan")])
def test_nan_constant(ref):
    assert "finite" in _error(ref)


def test_boolean_is_not_a_constant():
    assert "True" in _error(True)


def test_nan_in_table():
    ref = {"wavelengths": [400, 550, 700], "values": [1.0, float("nan"), 1.0]}
    msg = _error(ref)
    assert "NaN" in msg and repr(ref) in msg


def test_negative_value_in_table():
    ref = {"wavelengths": [400, 550, 700], "values": [1.0, -0.2, 1.0]}
    msg = _error(ref)
    assert "negative" in msg and repr(ref) in msg


@pytest.mark.parametrize("wl, covered", [([410, 500, 700], "410–700"),
                                         ([400, 500, 690], "400–690"),
                                         ([450, 500, 650], "450–650")])
def test_table_must_cover_the_domain(wl, covered):
    ref = {"wavelengths": wl, "values": [1.0] * len(wl)}
    msg = _error(ref)
    assert covered in msg and "400–700" in msg and repr(ref) in msg


@pytest.mark.parametrize("wl", [[400, 500, 500, 700], [400, 600, 500, 700]])
def test_table_wavelengths_must_increase(wl):
    ref = {"wavelengths": wl, "values": [1.0] * len(wl)}
    msg = _error(ref)
    assert "increasing" in msg and repr(ref) in msg


@pytest.mark.parametrize("ref", [{"wavelengths": [400, 700], "values": [1.0]},
                                 {"wavelengths": [400, 700]},
                                 {"wavelengths": ["a", "b"], "values": [1, 2]}])
def test_malformed_tables(ref):
    assert repr(ref) in _error(ref)


def test_csv_missing_file(tmp_path):
    path = tmp_path / "nowhere" / "missing.csv"
    msg = _error({"csv": str(path)})
    assert str(path) in msg and "not found" in msg
    msg = _error({"csv": "missing.csv"}, base_dir=tmp_path)
    assert str(tmp_path / "missing.csv") in msg


def test_csv_garbage_line_has_line_number(tmp_path):
    lines = ["nm,value"] + [f"{w},0.5" for w in range(380, 790, 10)]
    lines.insert(7, "555,abc")  # line 8 of the file
    path = tmp_path / "garbage.csv"
    path.write_text("\n".join(lines), encoding="utf-8")
    msg = _error({"csv": str(path)})
    assert str(path) in msg and "line 8" in msg


def test_csv_wrong_column_count(tmp_path):
    lines = [f"{w},0.5" for w in range(380, 790, 10)]
    lines[3] = "410,0.5,0.7"  # line 4
    path = tmp_path / "cols.csv"
    path.write_text("\n".join(lines), encoding="utf-8")
    msg = _error({"csv": str(path)})
    assert str(path) in msg and "line 4" in msg and "2 columns" in msg


def test_csv_too_short_range(tmp_path):
    path = tmp_path / "short.csv"
    path.write_text("\n".join(f"{w},0.5" for w in range(420, 700, 10)), encoding="utf-8")
    msg = _error({"csv": str(path)})
    assert str(path) in msg and "420–690" in msg


@pytest.mark.parametrize("ref, suggestion", [
    ({"wavelength": [400, 700], "values": [1, 1]}, "'wavelengths'"),
    ({"cvs": "a.csv"}, "'csv'"),
    ({"lines": 550}, "'line'"),
    ({"rbg": [1, 0, 0]}, "'rgb'"),
])
def test_unknown_table_key_suggests(ref, suggestion):
    msg = _error(ref)
    assert repr(ref) in msg and "unknown key" in msg and suggestion in msg


@pytest.mark.parametrize("ref", [
    {"line": 550, "width": 0}, {"line": 550, "width": -1.0}, {"line": 550, "width": "wide"},
    {"line": 550, "width": float("nan")}, {"line": 550, "width": float("inf")},
    {"line": 399.0}, {"line": 701.0}, {"line": "yellow"},
])
def test_bad_line(ref):
    assert repr(ref) in _error(ref)


@pytest.mark.parametrize("ref", [{"rgb": [1, 2]}, {"rgb": [0.1, -0.2, 0.3]},
                                 {"rgb": [0.1, float("nan"), 0.3]}, {"rgb": "red"}])
def test_bad_rgb(ref):
    assert repr(ref) in _error(ref)


@pytest.mark.parametrize("ref", [np.ones(300), np.ones(302), np.ones((301, 1)), [],
                                 np.full(301, -1.0), np.full(301, np.nan)])
def test_bad_arrays(ref):
    assert "301" in _error(ref) or "finite" in _error(ref)


def test_where_is_in_the_message():
    msg = _error("D56", where="scene.toml: light[0].spectrum")
    assert msg.startswith("scene.toml: light[0].spectrum: ")


def test_unsupported_type():
    assert "object" in _error(object())
