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
from spectra.sources import Spectrum, colorchecker_patch_names, illuminant_names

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


def _starting_with(prefix: str) -> list[str]:
    return [n for n in OHTA if n.lower().startswith(prefix.lower())]


@pytest.mark.parametrize("prefix", ["white 9.5", "White", "neutral 8", "NEUTRAL 6.5", "neutral 3",
                                    "black", "dark", "moderate", "purplish", "  white   9.5 "])
def test_colorchecker_unique_prefix(prefix):
    (patch,) = _starting_with(" ".join(prefix.split()))      # unique, by colour's names
    np.testing.assert_allclose(resolve_spectrum(f"colorchecker:{prefix}").values,
                               aligned(OHTA[patch]), rtol=1e-12, atol=0)


@pytest.mark.parametrize("name", ["blue", "orange", "yellow", "green"])
def test_colorchecker_full_name_wins_over_longer_names(name):
    assert len(_starting_with(name)) > 1 or name == "green"   # e.g. "blue" starts "blue sky"
    np.testing.assert_allclose(resolve_spectrum(f"colorchecker:{name}").values,
                               aligned(OHTA[name]), rtol=1e-12, atol=0)


@pytest.mark.parametrize("prefix", ["neutral", "b", "p", "Bl"])
def test_colorchecker_ambiguous_prefix_lists_the_matches(prefix):
    matches = _starting_with(prefix)
    assert len(matches) > 1
    msg = _error(f"colorchecker:{prefix}", where="s.toml: material.m.kd")
    assert msg.startswith("s.toml: material.m.kd: ")
    assert f"is the start of {len(matches)} ColorChecker patch names" in msg
    assert all(repr(m) in msg for m in matches)
    assert not any(repr(m) in msg for m in OHTA if m not in matches)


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


@pytest.mark.parametrize("wl, v", [
    ([400.0, 700.0], [0.1, 0.5]),                                     # 2 points
    ([400.0, 550.0, 700.0], [0.1, 0.5, 0.3]),                         # 3, uniform
    ([400.0, 520.0, 700.0], [0.1, 0.5, 0.3]),                         # 3, uneven (scipy failed)
    ([390.0, 470.5, 600.0, 710.0], [0.2, 0.9, 0.0, 0.4]),             # 4, beyond the domain
    ([400.0, 475.0, 550.0, 625.0, 700.0], [0.3, 0.1, 0.7, 0.2, 0.6]),  # 5, uniform
])
def test_short_tables_are_interpolated_linearly(wl, v, tmp_path):
    """Below 6 points (colour-science's Sprague and cubic spline minimum) the table is
    interpolated linearly: exactly numpy.interp on the grid."""
    expected = np.interp(WL, wl, v)
    inline = resolve_spectrum({"wavelengths": wl, "values": v})
    np.testing.assert_allclose(inline.values, expected, rtol=1e-14, atol=1e-16)
    assert inline.interpolation == "linear"
    path = tmp_path / "short.csv"
    path.write_text("nm,value\n" + "".join(f"{a!r},{b!r}\n" for a, b in zip(wl, v)))
    from_csv = resolve_spectrum({"csv": str(path)})
    np.testing.assert_allclose(from_csv.values, expected, rtol=1e-14, atol=1e-16)
    assert from_csv.interpolation == "linear"
    sd = resolve_spectrum(colour.SpectralDistribution(v, wl))   # from Python too
    np.testing.assert_allclose(sd.values, expected, rtol=1e-14, atol=1e-16)


@pytest.mark.filterwarnings("ignore:.*not uniform")
def test_interpolation_is_recorded():
    six = np.linspace(400.0, 700.0, 6)
    uneven = np.array([400.0, 420, 480, 560, 650, 700])
    table = lambda wl: {"wavelengths": wl.tolist(), "values": (0.5 + 0.1 * np.sin(wl / 40)).tolist()}
    assert resolve_spectrum(table(six)).interpolation == "sprague"
    assert resolve_spectrum(table(uneven)).interpolation == "cubic spline"
    assert resolve_spectrum(table(WL)).interpolation == "none"
    # 6 points keep colour-science's own interpolator
    np.testing.assert_allclose(resolve_spectrum(table(uneven)).values,
                               aligned(colour.SpectralDistribution(table(uneven)["values"], uneven)),
                               rtol=1e-12)
    assert resolve_spectrum("colorchecker:red").interpolation == "sprague"   # 5 nm data
    for ref in (0.5, "blackbody:3200", {"line": 550.0}, np.ones(301)):
        assert resolve_spectrum(ref).interpolation == "none"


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


@pytest.mark.parametrize("rows, expected", [
    ("400,0.5\n550,0.5\n550,0.6\n700,0.5\n", "550 nm appears twice"),
    ("400,0.5\n700,0.5\n550,0.6\n", "550 nm (entry 3) comes after 700 nm; sort the table"),
    ("550,0.5\n", "has 1 data row; a spectrum needs at least 2"),
    ("400,0.5\n550,nan\n700,0.5\n", "NaN or infinite"),
    ("400,0.5\n550,inf\n700,0.5\n", "NaN or infinite"),
])
def test_csv_tables_that_cannot_be_a_spectrum(tmp_path, rows, expected):
    path = tmp_path / "bad.csv"
    path.write_text(rows)
    msg = _error({"csv": "bad.csv"}, base_dir=tmp_path, where="s.toml: material.m.kd")
    assert msg.startswith("s.toml: material.m.kd: ") and str(path) in msg and expected in msg


@pytest.mark.parametrize("ref, expected", [
    ({"wavelengths": [400, 550, 550, 700], "values": [1, 1, 1, 1]}, "550 nm appears twice"),
    ({"wavelengths": [700, 400, 550], "values": [1, 1, 1]}, "400 nm (entry 2) comes after 700 nm"),
    ({"wavelengths": [550], "values": [1.0]}, "has 1 (wavelength, value) pair"),
    ({"wavelengths": [], "values": []}, "has 0 (wavelength, value) pairs"),
    ({"wavelengths": [400, float("inf"), 700], "values": [1, 1, 1]}, "NaN or infinite"),
    ({"wavelengths": [400, 550, 700], "values": [1, 1]}, "(3) and values (2)"),
])
def test_inline_tables_that_cannot_be_a_spectrum(ref, expected):
    msg = _error(ref, where="s.toml: light[0].spectrum")
    assert msg.startswith("s.toml: light[0].spectrum: ") and expected in msg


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
    {"line": 359.0}, {"line": 831.0}, {"line": "yellow"},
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


def test_spectrum_repr_is_one_short_line():
    assert repr(resolve_spectrum(0.25)) == "Spectrum('0.25', constant 0.25)"
    blue = resolve_spectrum("colorchecker:blue")
    values = aligned(OHTA["blue"])
    text = repr(blue)
    assert text == (f"Spectrum('colorchecker:blue', 301 values, min {values.min():.4g}, "
                    f"max {values.max():.4g} at {400 + int(np.argmax(values))} nm)")
    assert len(text) < 100


def test_did_you_mean_is_one_format_for_every_message():
    from spectra.naming import did_you_mean

    assert did_you_mean("sphre", ["sphere", "plane", "box"], n=1) == " (did you mean 'sphere'?)"
    assert did_you_mean("D5", ["D65", "D50", "A"]) == " (did you mean 'D65', 'D50'?)"
    assert did_you_mean("SPHRE", ["Sphere"]) == " (did you mean 'Sphere'?)"   # any case
    assert did_you_mean("zzz", ["sphere"]) == ""


# ------------------------------------------------------------ every colour-science spectrum by name

from spectra import REFLECTANCE_SETS, light_source_names, named_light, reflectance_set_names  # noqa: E402
from spectra.sources import close_names  # noqa: E402


def test_every_light_source_is_accepted_as_colour_science_resamples_it():
    assert len(light_source_names()) == len(colour.SDS_LIGHT_SOURCES) == 56
    for name, sd in colour.SDS_LIGHT_SOURCES.items():
        assert sd.interpolator is colour.LinearInterpolator  # what they carry
        spectrum = resolve_spectrum(name.upper())
        expected = np.maximum(sd.copy().align(SHAPE).values, 0.0)  # colour's align: carried interpolator
        assert np.array_equal(spectrum.values, expected), name
        assert spectrum.interpolation == "linear"
        assert named_light(f"  {name.lower()} ") is sd


def test_illuminants_report_the_interpolator_they_carry():
    assert resolve_spectrum("D65").interpolation == "linear"
    assert named_light("nothing like it") is None


@pytest.mark.parametrize("reference, dataset, patch", [
    ("babelcolor:dark skin", ("BabelColor Average",), "dark skin"),
    ("iso17321:blue sky", ("ISO 17321-1",), "blue sky"),
    ("pmc:smurf", ("PMC",), "Smurf"),
    ("tcs:tcs08", ("SDS_TCS", "CIE 1995"), "TCS08"),
    ("vs:VS12", ("SDS_VS", "NIST CQS 9.0"), "VS12"),
    ("ohta:red", ("ColorChecker N Ohta",), "red"),
])
def test_reflectance_sets_by_prefix(reference, dataset, patch):
    if dataset[0].startswith("SDS_"):
        from colour.quality import datasets

        sd = getattr(datasets, dataset[0])[dataset[1]][patch]
    else:
        sd = colour.SDS_COLOURCHECKERS[dataset[0]][patch]
    spectrum = resolve_spectrum(reference)
    assert np.array_equal(spectrum.values, np.maximum(sd.copy().align(SHAPE).values, 0.0))
    assert spectrum.interpolation == "sprague"


def test_rawtoaces_training_patches():
    msds = colour.characterisation.read_training_data_rawtoaces_v1()
    names = reflectance_set_names("rawtoaces")
    assert len(names) == 190 and names[0] == msds.labels[0]
    sd = msds.to_sds()[41]
    assert np.array_equal(resolve_spectrum(f"rawtoaces:{names[41]}").values,
                          np.maximum(sd.copy().align(SHAPE).values, 0.0))


def test_unqualified_colorchecker_is_still_ohta():
    assert np.array_equal(resolve_spectrum("colorchecker:dark skin").values,
                          resolve_spectrum("ohta:dark skin").values)
    assert not np.array_equal(resolve_spectrum("colorchecker:dark skin").values,
                              resolve_spectrum("babelcolor:dark skin").values)


@pytest.mark.parametrize("reference, wanted", [
    ("colorchecker:dark skni", ["dark skin", "babelcolor:dark skin"]),
    ("dark skin", ["colorchecker:dark skin", "babelcolor:dark skin", "iso17321:dark skin"]),
    ("Philips TL84", ["Philips TL-84"]),
    ("babelcolour:red", ["babelcolor"]),
    ("pmc:Gray 80", ["Gray-80"]),
])
def test_unknown_names_list_close_matches_across_every_set(reference, wanted):
    with pytest.raises(SpectrumError) as info:
        resolve_spectrum(reference, where="scene.toml: material.m.kd")
    message = str(info.value)
    assert message.startswith("scene.toml: material.m.kd: spectrum")
    for want in wanted:
        assert repr(want) in message, message


def test_ambiguous_patch_start_lists_the_candidates():
    with pytest.raises(SpectrumError, match="start of 4 BabelColor Average patch names"):
        resolve_spectrum("babelcolor:neutral")
    assert set(REFLECTANCE_SETS) >= {"colorchecker", "babelcolor", "tcs", "vs", "pmc"}
    assert "babelcolor:dark skin" in close_names("babelcolor:dark skin")


# --------------------------------------------------------------------------- hsv, hsl, hsi
# The triples are defined on encoded sRGB (colour pickers): HSx → R'G'B' → sRGB decoding →
# linear sRGB → the same uplift as {rgb}. colour-science has HSV and HSL (hue in [0, 1]);
# HSI follows Gonzalez & Woods, checked against values worked out by hand from their formulas.


def _decoded(encoded) -> list[float]:
    return list(colour.cctf_decoding(np.asarray(encoded, dtype=float), function="sRGB"))


@pytest.mark.parametrize("model, convert", [("hsv", colour.HSV_to_RGB), ("hsl", colour.HSL_to_RGB)])
@pytest.mark.parametrize("triple", [(0, 1, 1), (0, 0.5, 1), (120, 1, 0.5), (200, 0.3, 0.7),
                                    (359, 0.9, 0.2), (45, 0, 0.6), (300, 1, 0)])
def test_hsv_hsl_are_colour_science_on_encoded_srgb(model, convert, triple):
    h, s, x = triple
    encoded = convert(np.array([h / 360, s, x]))
    expected = resolve_spectrum({"rgb": _decoded(encoded)}).values
    np.testing.assert_array_equal(resolve_spectrum({model: list(triple)}).values, expected)


@pytest.mark.parametrize("model, triple, encoded", [
    ("hsv", (0, 1, 1), (1, 0, 0)), ("hsv", (120, 1, 1), (0, 1, 0)), ("hsv", (240, 0.5, 1), (0.5, 0.5, 1)),
    ("hsl", (0, 1, 0.5), (1, 0, 0)), ("hsl", (60, 1, 0.5), (1, 1, 0)), ("hsl", (0, 0, 0.75), (0.75, 0.75, 0.75)),
])
def test_hsv_hsl_textbook_values(model, triple, encoded):
    expected = resolve_spectrum({"rgb": _decoded(encoded)}).values
    np.testing.assert_allclose(resolve_spectrum({model: list(triple)}).values, expected, atol=1e-12)


@pytest.mark.parametrize("model", ["hsv", "hsl", "hsi"])
def test_hue_wraps_around_in_degrees(model):
    same = [resolve_spectrum({model: [h, 0.5, 0.3]}).values for h in (-120, 240, 600)]
    np.testing.assert_allclose(same[0], same[1], atol=1e-12)
    np.testing.assert_allclose(same[2], same[1], atol=1e-12)
    np.testing.assert_allclose(resolve_spectrum({model: [360, 0.5, 0.3]}).values,
                               resolve_spectrum({model: [0, 0.5, 0.3]}).values, atol=1e-12)


# Gonzalez & Woods, RGB from HSI, worked by hand:
#   H = 0   (RG sector), S = 0.5, I = 0.4: B = I(1−S) = 0.2, R = I(1 + S·cos 0/cos 60°) = 0.8,
#           G = 3I − (R + B) = 0.2
#   H = 150 (GB sector, H' = 30), S = 0.5, I = 0.3: R = 0.15, G = 0.3(1 + 0.5·cos30/cos30) = 0.45,
#           B = 0.9 − 0.6 = 0.3
#   H = 300 (BR sector, H' = 60), S = 0.4, I = 0.5: G = 0.3, B = 0.5(1 + 0.4·cos60/cos0) = 0.6,
#           R = 1.5 − 0.9 = 0.6
#   S = 0: R = G = B = I, whatever H
HSI_WORKED = [((0, 0.5, 0.4), (0.8, 0.2, 0.2)), ((150, 0.5, 0.3), (0.15, 0.45, 0.3)),
              ((300, 0.4, 0.5), (0.6, 0.3, 0.6)), ((77, 0.0, 0.35), (0.35, 0.35, 0.35))]


@pytest.mark.parametrize("hsi, rgb", HSI_WORKED)
def test_hsi_worked_example(hsi, rgb):
    from spectra.sources import hsi_to_rgb

    np.testing.assert_allclose(hsi_to_rgb(*hsi), rgb, atol=1e-12)
    expected = resolve_spectrum({"rgb": _decoded(rgb)}).values
    np.testing.assert_allclose(resolve_spectrum({"hsi": list(hsi)}).values, expected, atol=1e-12)


def _gw_rgb_to_hsi(rgb: np.ndarray) -> np.ndarray:
    """Gonzalez & Woods, HSI from RGB: θ = arccos(½[(R−G) + (R−B)] / √((R−G)² + (R−B)(G−B))),
    H = θ if B <= G else 360° − θ; S = 1 − 3·min(R, G, B)/(R + G + B); I = (R + G + B)/3."""
    r, g, b = rgb
    theta = math.degrees(math.acos(np.clip(0.5 * ((r - g) + (r - b))
                                           / math.sqrt((r - g) ** 2 + (r - b) * (g - b)), -1, 1)))
    h = theta if b <= g else 360.0 - theta
    return np.array([h, 1.0 - 3.0 * min(r, g, b) / (r + g + b), (r + g + b) / 3.0])


def test_hsi_round_trip_random_colours():
    from spectra.sources import hsi_to_rgb

    rng = np.random.default_rng(16)
    done = 0
    for rgb in rng.uniform(0.0, 1.0, size=(300, 3)):
        if np.ptp(rgb) < 1e-3:  # hue undefined for greys
            continue
        h, s, i = _gw_rgb_to_hsi(rgb)
        np.testing.assert_allclose(hsi_to_rgb(h, s, i), rgb, atol=1e-9)
        done += 1
    assert done > 250


def test_hsi_outside_the_cube_is_an_error():
    # H = 0, S = 1, I = 0.5: R = I(1 + 2S) = 1.5 > 1
    msg = _error({"hsi": [0, 1, 0.5]}, where="s.toml: material.m.kd")
    assert msg.startswith("s.toml: material.m.kd: ") and "'hsi'" in msg and "1.5" in msg


@pytest.mark.parametrize("model", ["hsv", "hsl", "hsi"])
@pytest.mark.parametrize("triple", [[0, 0.5], [0, 0.5, 0.5, 0.5], [0, 1.5, 0.5], [0, -0.1, 0.5],
                                    [0, 0.5, 1.01], [0, 0.5, -0.2], [float("nan"), 0.5, 0.5],
                                    [0, 0.5, float("inf")], "red", [[0, 1, 1]]])
def test_bad_hue_triples(model, triple):
    msg = _error({model: triple}, where="s.toml: light[0].spectrum")
    assert msg.startswith("s.toml: light[0].spectrum: ")
    assert f"'{model}'" in msg


def test_hue_keys_are_not_combined():
    assert "cannot be combined" in _error({"hsv": [0, 1, 1], "rgb": [1, 0, 0]})
    assert "cannot be combined" in _error({"hsl": [0, 1, 0.5], "width": 2})


@pytest.mark.parametrize("model, third", [("hsv", 0.9), ("hsi", 0.3)])
def test_adding_white_to_red_makes_pink(model, third):
    """The lecture: lowering s at fixed hue and v (or i) adds white. Patches of s = 1 … 0 at
    h = 0 (red), rendered in exact mode under D65, have xy on the line from the red patch to
    the white (s = 0) and move monotonically towards it.

    Why collinear to 1e-5: at h = 0 both models give encoded (R', G', B') = (a, b, b)
    (hsv: a = v, b = v(1 − s); hsi: a = i(1 + 2s), b = i(1 − s)), which decodes to linear
    (A, B, B) = (A − B)·red + B·white; the uplift is linear in linear RGB and exact mode's XYZ is
    linear in the reflectance, so each XYZ is a positive mix of the red's and the white's and its
    xy lies on the segment between them. The only error is float32 storage of XYZ (relative
    6e-8, i.e. about 1e-7 in xy), far below 1e-5, which is itself 1000 times smaller than the
    steps between the patches."""
    from engine import render, scene_from_dict

    sats = [1.0, 0.8, 0.6, 0.4, 0.2, 0.0]
    data = {"render": {"width": 6 * 20, "height": 20, "mode": "exact"},
            "camera": {"projection": "orthographic", "eye": [0, 0, 10], "target": [0, 0, 0],
                       "height": 1.0},
            "light": [{"type": "directional", "direction": [0, 0, -1], "spectrum": "D65"}],
            "material": {f"m{k}": {"kd": {model: [0, s, third]}, "ka": 0.0} for k, s in enumerate(sats)},
            "object": [{"mesh": "plane", "params": {"size": 0.9}, "rotate": [90, 0, 0],
                        "translate": [-2.5 + k, 0, 0], "material": f"m{k}", "shading": "flat"}
                       for k in range(len(sats))]}
    scene = scene_from_dict(data, source="pink")
    result = render(scene)
    xyz = np.array([result.xyz[10, 10 + 20 * k] for k in range(len(sats))], dtype=np.float64)
    assert np.all(result.object_id[10, 10::20] == np.arange(len(sats)))
    xy = colour.XYZ_to_xy(xyz)
    d65_white = colour.XYZ_to_xy(colour.sd_to_XYZ(colour.sd_ones(SHAPE), colour.MSDS_CMFS[
        "CIE 1931 2 Degree Standard Observer"].copy().align(SHAPE),
        colour.SDS_ILLUMINANTS["D65"].copy().align(SHAPE), method="Integration", shape=SHAPE))
    # the grey patch is the D65 white (the uplift of a grey is a constant reflectance)
    np.testing.assert_allclose(xy[-1], d65_white, atol=1e-5)
    direction = (xy[0] - d65_white) / np.linalg.norm(xy[0] - d65_white)
    offsets = xy - d65_white
    across = offsets[:, 0] * direction[1] - offsets[:, 1] * direction[0]
    np.testing.assert_allclose(across, 0.0, atol=1e-5)
    along = offsets @ direction
    assert np.all(np.diff(along) < -1e-3), along  # strictly towards the white as s falls
    assert along[-1] == pytest.approx(0.0, abs=1e-5)


def test_a_pickled_spectrum_keeps_its_values_a_view_of_its_full_range():
    import pickle

    for ref in ("D65", "colorchecker:red", 0.5):
        spectrum = resolve_spectrum(ref)
        data = pickle.dumps(spectrum)
        back = pickle.loads(data)
        assert back.values.tolist() == spectrum.values.tolist()
        assert back.full.tolist() == spectrum.full.tolist()
        assert (back.label, back.interpolation, back.domain) == (spectrum.label, spectrum.interpolation, spectrum.domain)
        assert np.shares_memory(back.values, back.full) and not back.values.flags.writeable
        assert len(data) < 471 * 8 + 600  # the 400-700 nm part is not stored twice
