"""Colorimetry (spectra.colorimetry): XYZ <-> linear sRGB, white balance, reference XYZ.

Expected values come from colour-science, called here directly.
"""

from __future__ import annotations

import colour
import numpy as np
import pytest

from conftest import OBSERVER, SHAPE, SRGB, WL
from spectra import (
    SpectrumError,
    linear_srgb_to_xyz,
    luminance_rgb,
    make_sampling,
    normalise_light,
    reference_xyz,
    resolve_spectrum,
    sampled_luminance,
    spectral_to_xyz,
    spectrum_xyz,
    srgb_white_xyz,
    white_balance,
    xyz_to_linear_srgb,
)

RNG = np.random.default_rng(20240601)

# colour-science's two sRGB matrices are the rounded IEC 61966-2-1 ones, not exact inverses:
# an XYZ -> RGB -> XYZ round trip is exact only to |M_RGB->XYZ·M_XYZ->RGB - I| (row sums up to
# 5.7e-5), so the round-trip tolerance is that infinity-norm times the largest component.
M_TO_XYZ = np.asarray(SRGB.matrix_RGB_to_XYZ, dtype=float)
M_TO_RGB = np.asarray(SRGB.matrix_XYZ_to_RGB, dtype=float)


def _round_trip_bound(product: np.ndarray, values: np.ndarray) -> float:
    return float(np.abs(product - np.eye(3)).sum(axis=1).max() * np.abs(values).max())


def _xyz_samples(shape=(50,)):
    """XYZ triples, including out-of-gamut ones (negative linear sRGB) and values above 1."""
    xyz = RNG.uniform(0.0, 1.5, size=(*shape, 3))
    return xyz


def test_xyz_to_linear_srgb_equals_colour_without_adaptation():
    xyz = _xyz_samples()
    expected = colour.XYZ_to_RGB(xyz, SRGB, illuminant=None, chromatic_adaptation_transform=None)
    np.testing.assert_allclose(xyz_to_linear_srgb(xyz), expected, rtol=1e-12, atol=1e-15)
    # and that is the plain matrix product with colour's XYZ -> sRGB matrix
    np.testing.assert_allclose(xyz_to_linear_srgb(xyz), xyz @ np.asarray(SRGB.matrix_XYZ_to_RGB).T,
                               rtol=1e-12, atol=1e-15)


def test_linear_srgb_to_xyz_equals_colour_without_adaptation():
    rgb = RNG.uniform(-0.2, 1.3, size=(40, 3))
    # colour-science's RGB_to_XYZ matrix is derived from the primaries and is not the exact
    # inverse of its (IEC-rounded) XYZ_to_RGB matrix; the engine uses the exact inverse.
    expected = colour.RGB_to_XYZ(rgb, SRGB, illuminant=None, chromatic_adaptation_transform=None)
    np.testing.assert_allclose(linear_srgb_to_xyz(rgb), expected, rtol=0, atol=1e-4)
    exact = np.linalg.solve(SRGB.matrix_XYZ_to_RGB, rgb.T).T
    np.testing.assert_allclose(linear_srgb_to_xyz(rgb), exact, rtol=1e-12, atol=1e-15)


def test_srgb_white_is_d65_chromaticity():
    # (1, 1, 1) up to the IEC matrices' 4-decimal rounding: measured 1.6e-4 (R)
    np.testing.assert_allclose(xyz_to_linear_srgb(srgb_white_xyz()), 1.0, atol=3e-4)
    np.testing.assert_allclose(xyz_to_linear_srgb(srgb_white_xyz()),
                               M_TO_RGB @ colour.xy_to_XYZ([0.3127, 0.3290]), rtol=1e-12)
    np.testing.assert_allclose(colour.XYZ_to_xy(srgb_white_xyz()), [0.3127, 0.3290], rtol=1e-12)
    assert srgb_white_xyz()[1] == pytest.approx(1.0, rel=1e-15)


def test_no_adaptation_even_for_a_non_d65_colour():
    """XYZ under illuminant A stays as it is (no CAT): colour's XYZ_to_sRGB default would adapt."""
    xyz_a_white = reference_xyz(np.ones(301), resolve_spectrum("A").values)
    rgb = xyz_to_linear_srgb(xyz_a_white)
    assert rgb[0] > 1.2 and rgb[2] < 0.5  # a warm white, not (1, 1, 1)


def test_round_trip():
    # The engine's two conversions are exact inverses of each other (float64 rounding only),
    # unlike colour-science's pair, whose round trip is off by up to the bound below.
    xyz = _xyz_samples((7, 3))
    assert _round_trip_bound(M_TO_XYZ @ M_TO_RGB, xyz) > 1e-6
    np.testing.assert_allclose(linear_srgb_to_xyz(xyz_to_linear_srgb(xyz)), xyz, rtol=0, atol=1e-13)
    rgb = RNG.uniform(-0.1, 2.0, size=(7, 3, 3))
    np.testing.assert_allclose(xyz_to_linear_srgb(linear_srgb_to_xyz(rgb)), rgb, rtol=0, atol=1e-13)


def test_image_shapes():
    xyz = _xyz_samples((6, 5))
    rgb = xyz_to_linear_srgb(xyz)
    assert rgb.shape == (6, 5, 3)
    np.testing.assert_allclose(rgb[4, 2], xyz_to_linear_srgb(xyz[4, 2]), rtol=1e-15)
    assert linear_srgb_to_xyz(rgb).shape == (6, 5, 3)
    assert np.all(np.isfinite(rgb))


def test_out_of_gamut_values_are_kept():
    # a spectral 520 nm line is far outside the sRGB gamut: negative red and blue
    line = resolve_spectrum({"line": 520.0, "width": 1.0}).values
    rgb = xyz_to_linear_srgb(reference_xyz(np.ones(301), line))
    assert rgb[0] < 0 and rgb[2] < 0 and rgb[1] > 1


@pytest.mark.parametrize("placement", ["box", "midpoint"])
@pytest.mark.parametrize("n", [3, 16, 31])
def test_spectral_to_xyz_image(placement, n):
    s = make_sampling(n, placement)
    radiance = RNG.uniform(0, 2, size=(4, 6, n))
    xyz = spectral_to_xyz(radiance, s)
    assert xyz.shape == (4, 6, 3)
    cmf = np.asarray(colour.MSDS_CMFS[OBSERVER][WL])
    for i, j in [(0, 0), (3, 5), (2, 1)]:
        # the per-pixel XYZ is the radiance integrated against the sampling's weights
        np.testing.assert_allclose(xyz[i, j], radiance[i, j] @ s.xyz_weights, rtol=1e-12)
    if placement == "box":
        # a radiance constant over the spectrum integrates to the CMF sums (exact for box)
        flat = spectral_to_xyz(np.full((2, 2, n), 0.5), s)
        np.testing.assert_allclose(flat, np.broadcast_to(0.5 * cmf.sum(axis=0), (2, 2, 3)),
                                   rtol=1e-12)


def test_spectral_to_xyz_rejects_wrong_sample_count():
    with pytest.raises(SpectrumError):
        spectral_to_xyz(np.ones((2, 2, 8)), make_sampling(16))


def test_spectrum_xyz_is_plain_cmf_integral():
    d65 = colour.SDS_ILLUMINANTS["D65"].copy().align(SHAPE)
    cmfs = colour.MSDS_CMFS[OBSERVER].copy().align(SHAPE)
    # colour with k = 1 gives the unnormalised sum(S·cmf)·Δλ
    expected = colour.sd_to_XYZ(d65, cmfs, method="Integration", k=1, shape=SHAPE)
    # with an illuminant of E (the default), k=1: sum(R·E·cmf) with E = 1 everywhere, R = S
    np.testing.assert_allclose(spectrum_xyz(resolve_spectrum("D65")), expected, rtol=1e-12)


@pytest.mark.parametrize("light", ["D65", "A", "FL11", "blackbody:5000", "LED-B1"])
def test_reference_xyz_matches_colour_for_the_whole_chart(light):
    S = resolve_spectrum(light).values
    patches = np.stack([resolve_spectrum(f"colorchecker:{p}").values
                        for p in colour.SDS_COLOURCHECKERS["ColorChecker N Ohta"]])
    cmfs = colour.MSDS_CMFS[OBSERVER].copy().align(SHAPE)
    expected = colour.sd_to_XYZ(patches, cmfs, colour.SpectralDistribution(S, WL),
                                method="Integration", shape=SHAPE) / 100
    got = reference_xyz(patches, S)
    assert got.shape == (24, 3)
    np.testing.assert_allclose(got, expected, rtol=1e-10)
    # a perfect white diffuser has Y = 1
    assert reference_xyz(np.ones(301), S)[1] == pytest.approx(1.0, rel=1e-12)


def test_sampled_luminance_and_normalise():
    s = make_sampling(10)
    S = resolve_spectrum("FL11")
    l = normalise_light(S, 7.5, s)
    assert sampled_luminance(l, s) == pytest.approx(7.5, rel=1e-12)
    raw = s.sample_light(S.values)
    np.testing.assert_allclose(l, raw * 7.5 / (raw @ s.xyz_weights[:, 1]), rtol=1e-12)


def test_normalise_light_error_names_where_and_label():
    with pytest.raises(SpectrumError) as info:
        normalise_light(resolve_spectrum({"line": 555.0, "width": 0.1}), 1.0,
                        make_sampling(3, "midpoint"), where="scene.toml: light[1]")
    msg = str(info.value)
    assert msg.startswith("scene.toml: light[1]: ") and "line:555nm/0.1nm" in msg


# ---------------------------------------------------------------------------------- white balance


def _white(name: str) -> np.ndarray:
    return reference_xyz(np.ones(301), resolve_spectrum(name).values)


@pytest.mark.parametrize("transform", ["CAT02", "Bradford"])
@pytest.mark.parametrize("source", ["A", "FL11", "D50", "blackbody:3000"])
def test_white_balance_maps_source_white_to_srgb_white(source, transform):
    src = _white(source)
    out = white_balance(src, src, transform=transform)
    np.testing.assert_allclose(colour.XYZ_to_xy(out), [0.3127, 0.3290], rtol=0, atol=1e-12)
    assert out[1] == pytest.approx(src[1], rel=1e-12)


@pytest.mark.parametrize("transform", ["CAT02", "Bradford", "Von Kries", "CAT16"])
@pytest.mark.parametrize("scale", [1.0, 0.4, 25.0])
def test_white_balance_equals_colour_chromatic_adaptation(transform, scale):
    src = _white("A") * scale  # only the chromaticity of the white matters
    xyz = RNG.uniform(0.0, 1.2, size=(5, 4, 3))
    target = colour.xy_to_XYZ(np.array([0.3127, 0.3290]))
    expected = colour.chromatic_adaptation(xyz, src / src[1], target, method="Von Kries",
                                           transform=transform)
    got = white_balance(xyz, src, transform=transform)
    assert got.shape == (5, 4, 3)
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-14)


def test_white_balance_custom_target_and_case_insensitive_name():
    src, dst = _white("A"), _white("D50")
    xyz = RNG.uniform(0.0, 1.0, size=(8, 3))
    expected = colour.chromatic_adaptation(xyz, src, dst, method="Von Kries", transform="CAT02")
    np.testing.assert_allclose(white_balance(xyz, src, transform="cat02", target_white=dst),
                               expected, rtol=1e-10, atol=1e-14)


def test_white_balance_same_white_is_identity():
    w = srgb_white_xyz()
    xyz = RNG.uniform(0.0, 1.0, size=(8, 3))
    np.testing.assert_allclose(white_balance(xyz, w), xyz, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("transform", ["CAT03", "bradfrod", ""])
def test_unknown_cat_raises(transform):
    with pytest.raises(SpectrumError) as info:
        white_balance(np.ones(3), _white("A"), transform=transform)
    assert repr(transform) in str(info.value) and "CAT02" in str(info.value)


@pytest.mark.parametrize("white", [np.zeros(3), np.array([1.0, 0.0, 1.0]), np.ones(2)])
def test_bad_white_raises(white):
    with pytest.raises(SpectrumError):
        white_balance(np.ones(3), white)


# ------------------------------------------------------------------------------------ luminance


def test_luminance_rgb():
    xyz = _xyz_samples((3, 4))
    out = luminance_rgb(xyz)
    assert out.shape == (3, 4, 3)
    for k in range(3):
        np.testing.assert_array_equal(out[..., k], xyz[..., 1])
    np.testing.assert_array_equal(luminance_rgb(np.array([0.2, 0.7, 0.1])), [0.7, 0.7, 0.7])


# --------------------------------------------------------------------------- observers

@pytest.mark.parametrize("observer", ["CIE 1931 2 Degree Standard Observer",
                                      "CIE 1964 10 Degree Standard Observer",
                                      "CIE 2015 2 Degree Standard Observer",
                                      "CIE 2015 10 Degree Standard Observer"])
def test_cmfs_of_the_cie_xyz_observers_are_colour_sciences(observer):
    from spectra import cmfs, observer_names, xyz_observer

    expected = colour.MSDS_CMFS[observer].copy().trim(SHAPE)   # tabulated at 1 nm: a trim
    np.testing.assert_array_equal(expected.wavelengths, WL)
    # (align evaluates its interpolator at the nodes: rounding, and +-1e-20 where z̄ is 0)
    np.testing.assert_allclose(cmfs(observer), expected.values, rtol=1e-12, atol=1e-18)
    assert xyz_observer(observer.upper()) == observer and observer in observer_names()


@pytest.mark.parametrize("observer", ["Wright & Guild 1931 2 Degree RGB CMFs",
                                      "Stiles & Burch 1959 10 Degree RGB CMFs",
                                      "Stockman & Sharpe 10 Degree Cone Fundamentals",
                                      "Smith & Pokorny 1975 Normal Trichromats", "CIE 1931 2"])
def test_cmfs_refuse_colour_matching_functions_that_are_not_xyz(observer):
    from spectra import XYZ_OBSERVERS, cmfs

    with pytest.raises(SpectrumError) as info:
        cmfs(observer)
    assert all(repr(name) in str(info.value) for name in XYZ_OBSERVERS)
    with pytest.raises(SpectrumError):
        make_sampling(8, "box", observer)


def test_delta_e_statistics_are_numpys():
    from spectra import delta_e_statistics

    v = np.random.default_rng(3).gamma(2.0, 0.5, (13, 7))
    stats = delta_e_statistics(v)
    assert stats == {"mean": float(np.mean(v)), "median": float(np.median(v)),
                     "p95": float(np.percentile(v, 95)), "max": float(np.max(v))}
    assert delta_e_statistics(np.zeros(0), empty=None) == dict.fromkeys(stats, None)
    assert delta_e_statistics([], empty=0.0) == dict.fromkeys(stats, 0.0)
