"""Wavelength sampling (spectra.sampling) and light normalisation against colour-science.

References are computed here with colour-science: datasets aligned onto 400–700 nm at 1 nm
with colour's own ``align`` and integrated with ``colour.sd_to_XYZ(..., method='Integration',
shape=SpectralShape(400, 700, 1)) / 100``. CIEDE2000 is ``colour.delta_E(..., 'CIE 2000')`` on
CIE Lab whose white is the XYZ of the perfect white diffuser under the same light in that
1 nm reference.
"""

from __future__ import annotations

import warnings

import colour
import numpy as np
import pytest

import spectra
from conftest import (OBSERVER, SHAPE, SRGB, WL, cmfs_aligned, colorchecker_reference, colour_xyz,
                      illuminant_aligned, patch_aligned)
from spectra import (
    SpectrumError,
    make_sampling,
    normalise_light,
    reference_xyz,
    resolve_spectrum,
    rgb_sampling,
)

OHTA = colour.SDS_COLOURCHECKERS["ColorChecker N Ohta"]
PATCHES = list(OHTA)
LIGHTS = ["D65", "A", "FL2", "FL11", "LED-RGB1"]


def sd(values) -> colour.SpectralDistribution:
    return colour.SpectralDistribution(np.asarray(values, dtype=float), WL)


def render_patch(sampling, reflectance: np.ndarray, light: np.ndarray, intensity=1.0):
    """XYZ of a diffuse patch lit head-on, the way the engine evaluates it."""
    l = normalise_light(light, intensity, sampling)
    r = sampling.sample_reflectance(reflectance)
    return sampling.to_xyz(r * l)


# ------------------------------------------------------- the 1 nm reference (the specification)


@pytest.mark.parametrize("light", LIGHTS)
@pytest.mark.parametrize("patch", PATCHES)
def test_301_samples_equal_colour_integration(patch, light):
    expected = colour_xyz(patch_aligned(patch), illuminant_aligned(light))
    R = resolve_spectrum(f"colorchecker:{patch}").values
    S = resolve_spectrum(light).values
    for placement in ("box", "midpoint"):
        got = render_patch(make_sampling(301, placement), R, S)
        np.testing.assert_allclose(got, expected, rtol=1e-6, atol=0, err_msg=placement)
    np.testing.assert_allclose(reference_xyz(R, S), expected, rtol=1e-6, atol=0)


def test_reference_is_restricted_to_400_700():
    """A 700 nm line must not get the CMF tail beyond 700 nm (colour's default extrapolation)."""
    S = resolve_spectrum({"line": 700.0, "width": 0.1}).values
    # analytic: the line sits in the 700 nm cell, so XYZ of a white is the CMF at 700 / ybar(700)
    cmf700 = np.asarray(colour.MSDS_CMFS[OBSERVER][700.0])
    np.testing.assert_allclose(reference_xyz(np.ones(301), S), cmf700 / cmf700[1], rtol=1e-9)


# ----------------------------------------------------------------------- operators and weights


NS = [1, 2, 3, 4, 5, 7, 8, 10, 16, 31, 61, 100, 150, 151, 300, 301]


@pytest.mark.parametrize("placement", ["box", "midpoint"])
@pytest.mark.parametrize("n", NS)
def test_operator_shapes_and_row_sums(placement, n):
    s = make_sampling(n, placement)
    assert s.n == n
    assert s.placement == placement and s.is_spectral
    for op in (s.reflectance_operator, s.light_operator):
        assert op.shape == (n, 301)
        assert op.min() >= 0
        np.testing.assert_allclose(op.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    assert s.xyz_weights.shape == (n, 3)
    # constants are preserved
    np.testing.assert_allclose(s.sample_reflectance(np.full(301, 0.37)), 0.37, rtol=1e-12)
    np.testing.assert_allclose(s.sample_light(np.full(301, 2.5)), 2.5, rtol=1e-12)


@pytest.mark.parametrize("placement", ["box", "midpoint"])
@pytest.mark.parametrize("n", NS)
def test_wavelengths_are_bin_centres(placement, n):
    s = make_sampling(n, placement)
    width = 301.0 / n
    np.testing.assert_allclose(s.edges, 399.5 + width * np.arange(n + 1), rtol=0, atol=1e-9)
    np.testing.assert_allclose(s.wavelengths, 399.5 + width * (np.arange(n) + 0.5), rtol=0,
                               atol=1e-9)


@pytest.mark.parametrize("n", NS)
def test_box_weights_are_cmf_integrals(n):
    s = make_sampling(n, "box")
    cmf = np.asarray(colour.MSDS_CMFS[OBSERVER][WL])
    # the bins partition the grid's cells: the weights sum to the CMF sum over the grid
    np.testing.assert_allclose(s.xyz_weights.sum(axis=0), cmf.sum(axis=0), rtol=1e-13, atol=0)
    # and each weight is the integral of the piecewise-constant CMF over its bin
    edges = 399.5 + (301.0 / n) * np.arange(n + 1)
    for i in {0, n // 2, n - 1}:
        lo, hi = edges[i], edges[i + 1]
        overlap = np.clip(np.minimum(hi, WL + 0.5) - np.maximum(lo, WL - 0.5), 0, None)
        np.testing.assert_allclose(s.xyz_weights[i], overlap @ cmf, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("n", [1, 3, 16, 31, 151])
def test_midpoint_weights_are_cmf_at_centre_times_width(n):
    s = make_sampling(n, "midpoint")
    cmf = np.asarray(colour.MSDS_CMFS[OBSERVER][WL])
    expected = np.stack([np.interp(s.wavelengths, WL, cmf[:, k]) for k in range(3)], axis=1)
    np.testing.assert_allclose(s.xyz_weights, expected * 301.0 / n, rtol=1e-12, atol=1e-15)


def test_box_301_is_the_identity():
    s = make_sampling(301, "box")
    np.testing.assert_allclose(s.reflectance_operator, np.eye(301), rtol=0, atol=1e-12)
    np.testing.assert_allclose(s.light_operator, np.eye(301), rtol=0, atol=1e-12)
    np.testing.assert_allclose(s.xyz_weights, np.asarray(colour.MSDS_CMFS[OBSERVER][WL]),
                               rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(s.wavelengths, WL, rtol=0, atol=1e-9)


def test_midpoint_301_is_the_identity():
    s = make_sampling(301, "midpoint")
    np.testing.assert_allclose(s.reflectance_operator, np.eye(301), rtol=0, atol=1e-9)
    np.testing.assert_allclose(s.xyz_weights, np.asarray(colour.MSDS_CMFS[OBSERVER][WL]),
                               rtol=1e-9, atol=1e-15)


def test_sampling_is_read_only():
    s = make_sampling(8)
    with pytest.raises(ValueError):
        s.xyz_weights[0, 0] = 1.0


def test_default_placement_is_box():
    assert make_sampling(8).placement == "box"
    np.testing.assert_array_equal(make_sampling(8).xyz_weights, make_sampling(8, "box").xyz_weights)


def test_numpy_integer_n():
    assert make_sampling(np.int64(16)).n == 16


@pytest.mark.parametrize("n", [0, -1, 302, 1000, 2.5, 3.0, "3", None, True])
def test_bad_n(n):
    with pytest.raises(SpectrumError) as info:
        make_sampling(n)
    assert "samples" in str(info.value)


@pytest.mark.parametrize("placement", ["gauss", "", "midpoints", None])
def test_unknown_placement(placement):
    with pytest.raises(SpectrumError) as info:
        make_sampling(8, placement)
    assert repr(placement) in str(info.value) and "box" in str(info.value)


def test_to_xyz_checks_the_sample_count():
    with pytest.raises(SpectrumError):
        make_sampling(8).to_xyz(np.ones(7))


def test_to_xyz_keeps_leading_axes():
    s = make_sampling(16)
    rad = np.random.default_rng(0).random((4, 5, 16))
    xyz = s.to_xyz(rad)
    assert xyz.shape == (4, 5, 3)
    np.testing.assert_allclose(xyz[2, 3], rad[2, 3] @ s.xyz_weights)


# --------------------------------------------------- emission lines: energy and normalisation


LINE_CENTRES = [400.0, 550.5, 700.0, 455.25, 589.0, 612.3, 699.6]


@pytest.mark.parametrize("centre", LINE_CENTRES)
def test_box_conserves_line_energy_at_every_n(centre):
    values = resolve_spectrum({"line": centre, "width": 0.1}).values
    total = values.sum()  # 1 nm cells
    assert total == pytest.approx(1.0, rel=1e-9)
    bad = []
    for n in range(1, 302):
        s = make_sampling(n, "box")
        energy = s.sample_light(values) @ np.diff(s.edges)
        if abs(energy - total) > 1e-12 * total:
            bad.append((n, energy))
    assert not bad, f"energy not conserved at (N, energy) = {bad[:5]}"


@pytest.mark.parametrize("intensity", [1.0, 2.5])
@pytest.mark.parametrize("centre", LINE_CENTRES)
def test_white_under_line_light_has_y_equal_intensity_at_every_n(centre, intensity):
    light = resolve_spectrum({"line": centre, "width": 0.1}).values
    bad = []
    for n in range(1, 302):
        s = make_sampling(n, "box")
        y = render_patch(s, np.ones(301), light, intensity)[1]
        if not abs(y - intensity) <= 1e-12 * intensity:
            bad.append((n, y))
    assert not bad, f"Y != {intensity} at (N, Y) = {bad[:5]}"


@pytest.mark.parametrize("centre, n", [(555.0, 3), (500.0, 3), (600.0, 1), (450.0, 2)])
def test_midpoint_misses_a_line_with_a_clear_error(centre, n):
    s = make_sampling(n, "midpoint")
    assert np.min(np.abs(s.wavelengths - centre)) > 1.0  # no sample within a cell of the line
    light = resolve_spectrum({"line": centre, "width": 0.1})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no division-by-zero or invalid-value warning either
        with pytest.raises(SpectrumError) as info:
            normalise_light(light, 1.0, s)
    msg = str(info.value)
    assert "zero luminance" in msg and "midpoint" in msg and f"N={n}" in msg
    # box sampling at the same N sees the line
    y = render_patch(make_sampling(n, "box"), np.ones(301), light.values, 1.0)[1]
    assert y == pytest.approx(1.0, rel=1e-12)


def test_black_light_is_an_error():
    with pytest.raises(SpectrumError, match="zero luminance"):
        normalise_light(np.zeros(301), 1.0, make_sampling(8))
    with pytest.raises(SpectrumError, match="zero luminance"):
        reference_xyz(np.ones(301), np.zeros(301))


@pytest.mark.parametrize("intensity", [-1.0, float("nan"), float("inf"), "bright", None])
def test_bad_intensity(intensity):
    with pytest.raises(SpectrumError, match="intensity"):
        normalise_light(resolve_spectrum("D65"), intensity, make_sampling(8))


def test_zero_intensity_is_black():
    assert np.all(normalise_light(resolve_spectrum("D65"), 0.0, make_sampling(8)) == 0)


# ------------------------------------------------------------------ convergence to the reference


def _mean_max_de(light_name: str, sampling) -> tuple[float, float]:
    light = illuminant_aligned(light_name)
    patches = np.stack([patch_aligned(p).values for p in PATCHES])
    xy_white = colour.XYZ_to_xy(colour_xyz(np.ones(301), light))
    lab_ref = colour.XYZ_to_Lab(colour_xyz(patches, light), xy_white)
    xyz = render_patch(sampling, patches, np.asarray(light.values))
    de = colour.delta_E(lab_ref, colour.XYZ_to_Lab(xyz, xy_white), method="CIE 2000")
    return float(np.mean(de)), float(np.max(de))


# Error decreases strictly along this sequence for both placements (measured; beyond N = 61
# the midpoint error of FL11's spikes is no longer monotone: 0.11 at 61, 0.45 at 101).
CONVERGENCE_NS = [8, 16, 31, 61]


@pytest.mark.parametrize("placement", ["box", "midpoint"])
@pytest.mark.parametrize("light", ["D65", "FL11"])
def test_converges_to_the_reference(light, placement):
    means = [_mean_max_de(light, make_sampling(n, placement))[0] for n in CONVERGENCE_NS]
    assert all(a > b for a, b in zip(means, means[1:])), dict(zip(CONVERGENCE_NS, means))
    assert means[-1] < 0.11  # N = 61: below one tenth of a just-noticeable difference (mean)


@pytest.mark.parametrize("light, placement, mean_limit, max_limit", [
    ("D65", "box", 0.01, 0.02),          # measured 0.0042 / 0.0091
    ("D65", "midpoint", 0.01, 0.02),     # measured 0.0025
    ("FL11", "box", 0.05, 0.1),          # measured 0.014
])
def test_small_error_at_151(light, placement, mean_limit, max_limit):
    mean61 = _mean_max_de(light, make_sampling(61, placement))[0]
    mean, mx = _mean_max_de(light, make_sampling(151, placement))
    assert mean < mean_limit and mx < max_limit
    if placement == "box":
        assert mean < mean61


# ------------------------------------------------------------------- white diffuser: Y = intensity


@pytest.mark.parametrize("intensity", [1.0, 0.25, 40.0])
@pytest.mark.parametrize("n", [1, 3, 16, 31, 301])
@pytest.mark.parametrize("placement", ["box", "midpoint"])
@pytest.mark.parametrize("light", ["D65", "A", "FL11"])
def test_white_diffuser_y_equals_intensity(light, placement, n, intensity):
    S = resolve_spectrum(light).values
    xyz = render_patch(make_sampling(n, placement), np.ones(301), S, intensity)
    assert xyz[1] == pytest.approx(intensity, rel=1e-12)


# RGB mode. Y of a white under a light of intensity I is sum_i w_i r_i l_i, where l is the
# light's RGB scaled so that sum_i w_i l_i = I (w = the Y row of sRGB -> XYZ) and r is the RGB of
# the white reflectance under D65. r would be (1, 1, 1) if D65 had the sRGB white point, but the
# engine integrates D65 over 400–700 nm only, whose chromaticity is not (0.3127, 0.3290) (see
# test_rgb_white_under_d65_is_not_exactly_one): r = (0.99699, 1.00128, 0.99683), |r - 1| <=
# 3.2e-3. Hence |Y - I| <= max|r - 1| * sum_i |w_i l_i|, which the test computes. Measured
# |Y/I - 1|: D65 4.7e-5, A 4.8e-4, FL11 1.8e-4; the test asserts the bound and 1e-3.
RGB_WHITE_Y_RTOL = 1e-3


@pytest.mark.parametrize("intensity", [1.0, 3.5])
@pytest.mark.parametrize("light", ["D65", "A", "FL11", "FL2", "LED-RGB1"])
def test_rgb_white_diffuser_y_is_intensity_within_tolerance(light, intensity):
    s = rgb_sampling()
    S = resolve_spectrum(light).values
    l = normalise_light(S, intensity, s)
    r = s.sample_reflectance(np.ones(301))
    y = s.to_xyz(r * l)[1]
    w = s.xyz_weights[:, 1]
    bound = np.max(np.abs(r - 1)) * np.sum(np.abs(w * l))
    assert abs(y - intensity) <= bound * (1 + 1e-9)
    assert abs(y - intensity) <= RGB_WHITE_Y_RTOL * intensity


def test_rgb_white_under_d65_is_not_exactly_one():
    """The sRGB white is D65's chromaticity over 360–830 nm; the engine uses 400–700 nm."""
    d65 = illuminant_aligned("D65")
    xyz_400_700 = colour_xyz(np.ones(301), d65)
    xy = colour.XYZ_to_xy(xyz_400_700)
    assert np.max(np.abs(xy - np.array([0.3127, 0.3290]))) > 4e-4  # measured 4.7e-4 in y
    np.testing.assert_allclose(SRGB.whitepoint, [0.3127, 0.3290])
    expected_rgb = colour.XYZ_to_RGB(xyz_400_700, SRGB, illuminant=None)

    s = rgb_sampling()
    r = s.sample_reflectance(np.ones(301))                # the white reflectance's RGB
    l = normalise_light(resolve_spectrum("D65"), 1.0, s)  # D65's RGB at intensity 1
    np.testing.assert_allclose(r, expected_rgb, rtol=1e-10)
    # l differs from expected_rgb by colour's sRGB matrix rounding only (see SRGB_MATRIX_RTOL)
    np.testing.assert_allclose(l, expected_rgb, rtol=SRGB_MATRIX_RTOL)
    # Tolerance 3.5e-3: measured max |RGB - 1| = 3.17e-3 (B), set by the 400–700 truncation.
    assert 1e-3 < np.max(np.abs(r - 1)) < 3.5e-3
    np.testing.assert_allclose(r, 1.0, atol=3.5e-3)
    np.testing.assert_allclose(l, 1.0, atol=3.5e-3)
    # The rendered white is the product of the two, so it is off by about twice as much (6.4e-3).
    rendered = colour.XYZ_to_RGB(s.to_xyz(r * l), SRGB, illuminant=None)
    np.testing.assert_allclose(rendered, expected_rgb ** 2, rtol=2 * SRGB_MATRIX_RTOL)
    np.testing.assert_allclose(rendered, 1.0, atol=7e-3)


# colour-science's sRGB matrices are the 4-decimal IEC 61966-2-1 ones, and they are not exact
# inverses of each other: max |M_RGB->XYZ · M_XYZ->RGB - I| = 3.5e-5 (computed in
# test_srgb_matrices_are_not_exact_inverses). RGB mode computes a light's luminance with
# M_RGB->XYZ (the representation that is rendered, so that a white diffuser has Y = I), so its
# RGB differs from M_XYZ->RGB · XYZ · I / Y by that rounding: measured 5.6e-5 relative.
SRGB_MATRIX_RTOL = 1e-4


def test_srgb_matrices_are_not_exact_inverses():
    product = np.asarray(SRGB.matrix_RGB_to_XYZ) @ np.asarray(SRGB.matrix_XYZ_to_RGB)
    err = np.max(np.abs(product - np.eye(3)))
    assert 1e-6 < err < SRGB_MATRIX_RTOL / 2


@pytest.mark.parametrize("patch", PATCHES + ["<grey 0.5>", "<white>"])
def test_rgb_reflectance_is_srgb_of_xyz_under_d65(patch):
    if patch == "<grey 0.5>":
        R_sd = sd(np.full(301, 0.5))
    elif patch == "<white>":
        R_sd = sd(np.ones(301))
    else:
        R_sd = patch_aligned(patch)
    xyz = colour_xyz(R_sd, illuminant_aligned("D65"))
    expected = colour.XYZ_to_RGB(xyz, SRGB, illuminant=None, chromatic_adaptation_transform=None)
    got = rgb_sampling().sample_reflectance(np.asarray(R_sd.values))
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("intensity", [1.0, 0.3, 12.0])
@pytest.mark.parametrize("light", ["D65", "A", "FL11", "LED-RGB1", "blackbody:3200",
                                   {"line": 589.0, "width": 1.0}])
def test_rgb_light_is_srgb_of_xyz_scaled_to_intensity(light, intensity):
    S = resolve_spectrum(light).values
    # XYZ of the white diffuser under S is S's XYZ scaled to Y = 1
    xyz = colour_xyz(np.ones((1, 301)), sd(S))[0] * intensity
    expected = colour.XYZ_to_RGB(xyz, SRGB, illuminant=None, chromatic_adaptation_transform=None)
    s = rgb_sampling()
    got = normalise_light(S, intensity, s)
    np.testing.assert_allclose(got, expected, rtol=SRGB_MATRIX_RTOL, atol=1e-12)
    # exactly: the direction is the linear sRGB of the light's XYZ ...
    direction = colour.XYZ_to_RGB(xyz, SRGB, illuminant=None)
    np.testing.assert_allclose(got / np.linalg.norm(got), direction / np.linalg.norm(direction),
                               rtol=1e-12, atol=1e-14)
    # ... and the scale makes its luminance in the rendered representation equal to intensity
    # (the engine converts back with the exact inverse of colour-science's XYZ->RGB matrix)
    y = np.linalg.solve(SRGB.matrix_XYZ_to_RGB, got)[1]
    assert y == pytest.approx(intensity, rel=1e-12)


def test_rgb_sampling_shape():
    s = rgb_sampling()
    assert s.n == 3 and s.placement == "rgb" and not s.is_spectral
    assert s.reflectance_operator.shape == (3, 301) and s.light_operator.shape == (3, 301)
    # the exact inverse of colour-science's XYZ->RGB matrix (its RGB_to_XYZ differs by ~4e-5)
    np.testing.assert_allclose(s.xyz_weights, np.linalg.inv(SRGB.matrix_XYZ_to_RGB).T, rtol=1e-12)
    np.testing.assert_allclose(s.xyz_weights, np.asarray(SRGB.matrix_RGB_to_XYZ).T, rtol=2e-4)
    assert np.all(np.diff(s.edges) > 0)
    # dominant wavelengths of the primaries: red > green > blue
    assert s.wavelengths[0] > s.wavelengths[1] > s.wavelengths[2]


# ------------------------------------------------------------------ prefiltered placement

@pytest.mark.parametrize("light", LIGHTS)
def test_prefiltered_reaches_the_issue_targets_on_the_colorchecker(light):
    """Mean CIEDE2000 ≤ 0.3 at N = 16 and ≤ 0.1 at N = 31 against colour-science's 1 nm XYZ."""
    reference = colorchecker_reference(light)
    white = spectra.reference_xyz(np.ones(301), spectra.resolve_spectrum(light))
    lab_ref = colour.XYZ_to_Lab(reference / white[1], colour.XYZ_to_xy(white))
    S = spectra.resolve_spectrum(light).values
    patches = np.array([spectra.resolve_spectrum("colorchecker:" + n).values
                        for n in spectra.colorchecker_patch_names()])
    for n, bound in ((16, 0.3), (31, 0.1)):
        s = spectra.make_sampling(n, "prefiltered", reference=S)
        light_n = spectra.normalise_light(S, 1.0, s)
        xyz = s.to_xyz(s.sample_reflectance(patches) * light_n)
        de = colour.delta_E(colour.XYZ_to_Lab(xyz / white[1], colour.XYZ_to_xy(white)), lab_ref,
                            method="CIE 2000")
        assert de.mean() <= bound, (light, n, de.mean())
        # and it beats box sampling at the same N
        b = spectra.make_sampling(n, "box")
        xyz_box = b.to_xyz(b.sample_reflectance(patches) * spectra.normalise_light(S, 1.0, b))
        de_box = colour.delta_E(colour.XYZ_to_Lab(xyz_box / white[1], colour.XYZ_to_xy(white)),
                                lab_ref, method="CIE 2000")
        assert de.mean() < de_box.mean()


@pytest.mark.parametrize("n", [1, 3, 16, 31, 301])
def test_prefiltered_white_diffuser_has_y_equal_to_intensity(n):
    reference = spectra.resolve_spectrum("FL11").values
    s = spectra.make_sampling(n, "prefiltered", reference=reference)
    for light in ("FL11", "A"):  # the reference light, and another one
        l = spectra.normalise_light(spectra.resolve_spectrum(light), 0.37, s)
        assert s.to_xyz(s.sample_reflectance(np.ones(301)) * l)[1] == pytest.approx(0.37, rel=1e-12)


def test_prefiltered_is_exact_for_bin_constant_reflectances_under_the_reference():
    S = spectra.resolve_spectrum("FL11").values
    s = spectra.make_sampling(10, "prefiltered", reference=S)
    # a reflectance constant over each of the 10 bins (cells split by a bin edge excluded)
    edges = s.edges
    grid = spectra.wavelength_grid()
    R = 0.1 + 0.08 * np.floor((grid - edges[0]) / (edges[1] - edges[0]))
    exact = spectra.reference_xyz(R, S)
    got = s.to_xyz(s.sample_reflectance(R) * spectra.normalise_light(S, 1.0, s))
    # cells straddling a bin edge carry a blend; everything else is exact
    np.testing.assert_allclose(got, exact, rtol=2e-3)


def test_prefiltered_needs_a_reference():
    with pytest.raises(spectra.SpectrumError, match="light spectrum"):
        spectra.make_sampling(16, "prefiltered")


# ------------------------------------------------------- RGB strategies (docs/rgb-strategies.md)

STRATEGY_SPACES = ("sRGB", "XYZ", "ITU-R BT.2020", "ACEScg", "Sharp RGB")


def _space_matrix(space: str) -> np.ndarray:
    """XYZ → RGB of a rendering space, from colour-science directly (XYZ: the identity)."""
    if space == "XYZ":
        return np.eye(3)
    return np.asarray(colour.RGB_COLOURSPACES[space].matrix_XYZ_to_RGB, dtype=float)


@pytest.mark.parametrize("space", STRATEGY_SPACES)
@pytest.mark.parametrize("light", ["FL11", "A", "LED-RGB1"])
def test_prefiltered_strategy_is_exact_under_its_own_light(space, light):
    """Ward & Eydelberg-Vileshin's claim: prefiltered by the (only) light, direct lighting is
    exact: every ColorChecker patch's XYZ equals colour-science's 1 nm integral, in any space."""
    S = resolve_spectrum(light).values
    sampling = rgb_sampling(OBSERVER, space, S)
    R = np.array([resolve_spectrum(f"colorchecker:{p}").values for p in PATCHES])
    expected = np.array([colour_xyz(patch_aligned(p), illuminant_aligned(light)) for p in PATCHES])
    got = render_patch(sampling, R, S)
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)
    # the prefilter light itself is white, (1, 1, 1) · Y, and so is the white reflectance
    s = sampling.sample_light(S)
    np.testing.assert_allclose(s / s[0], 1.0, rtol=1e-12)
    np.testing.assert_allclose(sampling.sample_reflectance(np.ones(301)), 1.0, rtol=1e-12)


def test_naive_srgb_strategy_is_todays_rgb_mode_bit_for_bit():
    from spectra.srgb import SRGB_TO_XYZ_MATRIX, XYZ_TO_SRGB_MATRIX

    today = rgb_sampling(OBSERVER)
    naive = rgb_sampling(OBSERVER, "sRGB", None)
    assert naive is today
    assert rgb_sampling(OBSERVER, "srgb") is today  # any case of the name
    cmf = colour.MSDS_CMFS[OBSERVER].copy().align(SHAPE).values
    d65 = resolve_spectrum("D65").values
    assert np.array_equal(today.reflectance_operator,
                          XYZ_TO_SRGB_MATRIX @ (cmf * (d65 / (d65 @ cmf[:, 1]))[:, None]).T)
    assert np.array_equal(today.light_operator, XYZ_TO_SRGB_MATRIX @ cmf.T)
    assert np.array_equal(today.xyz_weights, SRGB_TO_XYZ_MATRIX.T)


@pytest.mark.parametrize("space", STRATEGY_SPACES[1:])
def test_naive_strategy_operators_in_other_spaces(space):
    """Naive in a space P: reflectance RGB = k ⊙ M·XYZ(R under D65, Y = 1), light RGB = M·XYZ,
    XYZ = M⁻¹·RGB, with M colour-science's matrix of P and k the von Kries factors in P from D65
    to P's white (1 for a D65 space), so that the white reflectance is (1, 1, 1) to 0.3 %."""
    m = _space_matrix(space)
    white_xy = (np.array([1 / 3, 1 / 3]) if space == "XYZ"
                else colour.RGB_COLOURSPACES[space].whitepoint)
    k = (m @ colour.xy_to_XYZ(white_xy)) / (m @ colour.xy_to_XYZ(SRGB.whitepoint))
    sampling = rgb_sampling(OBSERVER, space)
    R = resolve_spectrum("colorchecker:dark skin").values
    S = resolve_spectrum("FL2").values
    np.testing.assert_allclose(sampling.sample_reflectance(R),
                               k * (m @ colour_xyz(patch_aligned("dark skin"), "D65")), rtol=1e-9)
    np.testing.assert_allclose(sampling.sample_light(S),
                               m @ (colour_xyz(colour.sd_ones(SHAPE), illuminant_aligned("FL2"))
                                    * (S @ cmfs_aligned().values[:, 1])), rtol=1e-9)
    np.testing.assert_allclose(sampling.xyz_weights, np.linalg.inv(m).T, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(sampling.sample_reflectance(np.ones(301)), 1.0, atol=3e-3)
    if space == "XYZ":
        assert np.array_equal(sampling.xyz_weights, np.eye(3))
    if space == "ITU-R BT.2020":
        assert np.array_equal(k, np.ones(3))


def test_rgb_strategy_bad_space_lists_close_matches():
    with pytest.raises(SpectrumError, match=r"unknown RGB colourspace 'ACEScgg'.*ACEScg"):
        rgb_sampling(OBSERVER, "ACEScgg")
    with pytest.raises(SpectrumError, match="no luminance"):
        rgb_sampling(OBSERVER, "sRGB", np.zeros(301))
