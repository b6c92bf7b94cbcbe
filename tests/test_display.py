"""Display mapping (spectra.display): log levels, sRGB / gamma / linear encodings, clipping.

Expected values are analytic (I_j = I_1·r^(j-1), r = I_1^(-1/254)) or colour-science's own
``cctf_encoding(..., 'sRGB')``.
"""

from __future__ import annotations

import warnings

import colour
import numpy as np
import pytest

from spectra import DISPLAY_MAPPINGS, SpectrumError, clip_counts, display_map, encode, encode_log, log_levels

DEFAULT_I1 = 1.0 / 200.0


def _levels(i1: float) -> np.ndarray:
    """I_j for j = 1..255, computed here: I_1·r^k, k = 0..254."""
    r = i1 ** (-1.0 / 254.0)
    return np.array([i1 * r**k for k in range(255)])


# -------------------------------------------------------------------------------------- log


@pytest.mark.parametrize("i1", [DEFAULT_I1, 1e-3, 0.01, 0.1, 0.5])
def test_log_levels(i1):
    levels = log_levels(i1)
    assert levels.shape == (255,)
    np.testing.assert_allclose(levels, _levels(i1), rtol=1e-12)
    assert levels[0] == pytest.approx(i1, rel=1e-15)
    assert levels[-1] == pytest.approx(1.0, rel=1e-12)
    ratios = levels[1:] / levels[:-1]
    np.testing.assert_allclose(ratios, i1 ** (-1.0 / 254.0), rtol=1e-12)


def test_log_default_i1_is_a_200_to_1_range():
    np.testing.assert_allclose(log_levels(), _levels(DEFAULT_I1), rtol=1e-12)
    assert log_levels()[-1] / log_levels()[0] == pytest.approx(200.0, rel=1e-12)


@pytest.mark.parametrize("i1", [DEFAULT_I1, 1e-3, 0.05, 0.5])
def test_log_every_level_maps_to_its_index(i1):
    k = np.arange(255)
    # computed independently here and by the module: both must give level k + 1
    np.testing.assert_array_equal(encode_log(_levels(i1), i1), k + 1)
    np.testing.assert_array_equal(encode_log(log_levels(i1), i1), k + 1)
    # halfway (geometrically) between I_(k+1) and I_(k+2) is still level k + 1
    mid = _levels(i1)[:-1] * (i1 ** (-1.0 / 254.0)) ** 0.5
    np.testing.assert_array_equal(encode_log(mid, i1), k[:-1] + 1)
    # just below I_(k+1) is level k (for k = 0: below I_1, black)
    np.testing.assert_array_equal(encode_log(_levels(i1) * (1 - 1e-6), i1), k)


def test_log_end_points():
    i1 = DEFAULT_I1
    assert encode_log(np.array(i1), i1) == 1
    assert encode_log(np.array(1.0), i1) == 255
    assert encode_log(np.array(0.0), i1) == 0
    np.testing.assert_array_equal(encode_log(np.array([-1.0, -1e-30, -1e300]), i1), 0)
    np.testing.assert_array_equal(encode_log(np.array([1.0 + 1e-12, 1.5, 1e6, 1e300]), i1), 255)
    np.testing.assert_array_equal(encode_log(np.array([i1 * 0.999, i1 * 0.5, 1e-300]), i1), 0)


@pytest.mark.parametrize("i1", [DEFAULT_I1, 1e-4, 0.3])
def test_log_monotone(i1):
    v = np.logspace(-8, 2, 200_001)
    levels = encode_log(v, i1).astype(int)
    assert np.all(np.diff(levels) >= 0)
    assert levels[0] == 0 and levels[-1] == 255
    assert set(np.unique(levels)) == set(range(256))  # every level is reached


def test_log_via_display_map():
    rgb = np.array([[[0.0, DEFAULT_I1, 1.0], [2.0, -0.5, 0.1]]])
    out = display_map(rgb, "log")
    assert out.dtype == np.uint8 and out.shape == rgb.shape
    expected_01 = int(np.searchsorted(_levels(DEFAULT_I1), 0.1, side="right"))
    np.testing.assert_array_equal(out, [[[0, 1, 255], [255, 0, expected_01]]])
    # custom I_1 and exposure
    np.testing.assert_array_equal(display_map(np.array([0.01]), "log", log_min=0.01), [1])
    expected = int(np.searchsorted(_levels(DEFAULT_I1), 0.01, side="right"))  # 1 + log 2 / log r
    assert expected == 34
    np.testing.assert_array_equal(display_map(np.array([0.005]), "log", exposure=2.0), [expected])


@pytest.mark.parametrize("i1", [0.0, 1.0, -0.1, 2.0, float("nan"), float("inf")])
def test_log_bad_i1(i1):
    with pytest.raises(SpectrumError):
        encode_log(np.array([0.5]), i1)


# ------------------------------------------------------------------------- srgb, gamma, linear


def _srgb_expected(v):
    return np.round(255 * np.asarray(colour.cctf_encoding(np.clip(v, 0, 1), function="sRGB")))


def test_srgb_white_black_and_half():
    assert display_map(np.ones(3)).tolist() == [255, 255, 255]
    assert display_map(np.zeros(3)).tolist() == [0, 0, 0]
    half = int(round(255 * float(colour.cctf_encoding(0.5, function="sRGB"))))
    assert half == 188
    assert display_map(np.array([0.5]), "srgb").tolist() == [half]


def test_srgb_curve_equals_colour():
    v = np.linspace(-0.5, 1.5, 4001)
    out = display_map(v, "srgb")
    assert out.dtype == np.uint8
    np.testing.assert_array_equal(out, _srgb_expected(v))
    assert np.all(np.diff(out.astype(int)) >= 0)


def test_srgb_codes_by_table_are_colours_codes_at_every_step():
    """The sRGB codes display_map looks up (spectra.display.srgb_code_bins, the table the
    table cache holds, which is the one built now) are those of colour-science's sRGB encoding, computed here: at the smallest value of every code and
    the 300 floats either side of it (found here from colour's codes by bisection), at every
    bin edge, and at a million spread values; and the same as display_map's evaluation of the
    formula when there is no table."""
    from spectra import display

    table = display.srgb_code_bins()  # from the table cache when it holds it
    built = display.build_srgb_code_bins()  # built and checked on this machine now
    assert table is not None and built is not None
    assert all(np.array_equal(a, b) and a.dtype == b.dtype for a, b in zip(table, built))

    def colour_code(v):
        return np.round(255 * np.asarray(colour.cctf_encoding(v, function="sRGB")))

    lo = np.zeros(255, dtype=np.int64)
    hi = np.full(255, np.float64(1.0).view(np.int64))
    target = np.arange(1.0, 256.0)
    while np.any(hi - lo > 1):
        mid = (lo + hi) // 2
        up = colour_code(mid.view(np.float64)) >= target
        hi, lo = np.where(up, mid, hi), np.where(up, lo, mid)
    around = (hi[:, None] + np.arange(-300, 301)).reshape(-1).view(np.float64)
    edges = np.arange(display.SRGB_BINS + 1) / display.SRGB_BINS
    spread = np.random.default_rng(3).uniform(0.0, 1.0, 1_000_000)
    v = np.concatenate([around[(around >= 0) & (around <= 1)], edges, spread])
    np.testing.assert_array_equal(display_map(v, "srgb"), colour_code(v).astype(np.uint8))
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(display, "srgb_code_bins", lambda: None)
        np.testing.assert_array_equal(display_map(v, "srgb"), colour_code(v).astype(np.uint8))


def test_srgb_clips():
    np.testing.assert_array_equal(display_map(np.array([-0.2, -1e-9, -50.0]), "srgb"), 0)
    np.testing.assert_array_equal(display_map(np.array([1.0001, 3.0, 1e9]), "srgb"), 255)


def test_default_mapping_is_srgb():
    v = np.linspace(0, 1, 101)
    np.testing.assert_array_equal(display_map(v), display_map(v, "srgb"))


@pytest.mark.parametrize("gamma", [2.2, 1.8, 2.4, 1.0, 0.7])
def test_gamma(gamma):
    v = np.linspace(-0.5, 1.5, 2001)
    expected = np.round(255 * np.clip(v, 0, 1) ** (1 / gamma))
    np.testing.assert_array_equal(display_map(v, "gamma", gamma=gamma), expected)


def test_gamma_default_is_2_2():
    v = np.linspace(0, 1, 1001)
    np.testing.assert_array_equal(display_map(v, "gamma"), np.round(255 * v ** (1 / 2.2)))
    assert display_map(np.array([0.5]), "gamma").tolist() == [round(255 * 0.5 ** (1 / 2.2))]


@pytest.mark.parametrize("gamma", [0.0, -2.2, float("nan"), float("inf")])
def test_bad_gamma(gamma):
    with pytest.raises(SpectrumError):
        display_map(np.array([0.5]), "gamma", gamma=gamma)


def test_linear():
    v = np.linspace(-0.5, 1.5, 2001)
    np.testing.assert_array_equal(display_map(v, "linear"), np.round(255 * np.clip(v, 0, 1)))
    assert display_map(np.array([0.5]), "linear").tolist() == [128]


@pytest.mark.parametrize("method", ["srgb", "gamma", "linear", "log"])
@pytest.mark.parametrize("exposure", [0.0, 0.5, 2.0, 10.0])
def test_exposure_multiplies(method, exposure):
    rgb = np.random.default_rng(3).uniform(-0.2, 1.5, size=(6, 7, 3))
    np.testing.assert_array_equal(display_map(rgb, method, exposure=exposure),
                                  display_map(rgb * exposure, method))


@pytest.mark.parametrize("exposure", [-1.0, float("nan"), float("inf")])
def test_bad_exposure(exposure):
    with pytest.raises(SpectrumError):
        display_map(np.ones(3), exposure=exposure)


@pytest.mark.parametrize("method", DISPLAY_MAPPINGS)
def test_image_shape_and_dtype(method):
    rgb = np.random.default_rng(5).uniform(0, 1, size=(4, 5, 3))
    out = display_map(rgb, method)
    assert out.shape == (4, 5, 3) and out.dtype == np.uint8


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_an_image_larger_than_a_block_maps_as_a_whole(dtype):
    """display_map works in blocks of _BLOCK values; an image of 2.6 blocks whose size is not a
    multiple of any SIMD width, with non-finite, negative, subnormal and over-range values
    (some at the blocks' edges), gets the codes of the formulas applied to the whole image."""
    from spectra.display import _BLOCK

    rng = np.random.default_rng(11)
    rgb = rng.normal(0.4, 0.5, size=(229, 251, 3)).astype(dtype)   # 172,437 values
    flat = rgb.reshape(-1)
    assert flat.size > 2 * _BLOCK and flat.size % 64
    specials = [np.nan, np.inf, -np.inf, -0.0, 0.0031308, 5e-324, 1.0, 1.0 + 1e-7]
    for edge in (0, _BLOCK - 4, _BLOCK, 2 * _BLOCK - 1, flat.size - len(specials)):
        flat[edge:edge + len(specials)] = specials
    exposed = np.clip(np.nan_to_num(rgb.astype(np.float64) * 1.5, nan=0.0, posinf=1.0, neginf=0.0),
                      0, 1)
    srgb = np.round(255 * np.asarray(colour.cctf_encoding(exposed, function="sRGB")))
    np.testing.assert_array_equal(display_map(rgb, "srgb", exposure=1.5), srgb.astype(np.uint8))
    gamma = np.round(255 * exposed ** (1 / 1.8))
    np.testing.assert_array_equal(display_map(rgb, "gamma", exposure=1.5, gamma=1.8),
                                  gamma.astype(np.uint8))
    np.testing.assert_array_equal(display_map(rgb, "linear", exposure=1.5),
                                  np.round(255 * exposed).astype(np.uint8))
    np.testing.assert_array_equal(display_map(rgb, "log", exposure=1.5),
                                  encode_log(rgb.astype(np.float64) * 1.5))
    assert display_map(rgb, "srgb").shape == rgb.shape


def test_an_empty_image_maps_to_an_empty_image_and_is_still_checked():
    out = display_map(np.zeros((0, 4, 3)), "srgb")
    assert out.shape == (0, 4, 3) and out.dtype == np.uint8
    with pytest.raises(SpectrumError, match="unknown display mapping"):
        display_map(np.zeros((0, 3)), "hdr")


@pytest.mark.parametrize("method", DISPLAY_MAPPINGS)
def test_non_finite_values_give_finite_codes(method):
    v = np.array([np.nan, np.inf, -np.inf, 0.5])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "invalid value encountered in cast"
        out = display_map(v, method)
    assert out.dtype == np.uint8
    assert out[0] == 0 and out[1] == 255 and out[2] == 0


def test_encode_returns_floats_in_unit_range():
    v = np.linspace(-1, 2, 31)
    for method in ("srgb", "gamma", "linear"):
        e = encode(v, method)
        assert e.min() >= 0 and e.max() <= 1
    np.testing.assert_allclose(encode(v, "srgb"),
                               colour.cctf_encoding(np.clip(v, 0, 1), function="sRGB"))


@pytest.mark.parametrize("method", ["hdr", "", "logarithmic", "srgb-linear"])
def test_unknown_mapping(method):
    with pytest.raises(SpectrumError) as info:
        display_map(np.ones(3), method)
    assert repr(method) in str(info.value) and "srgb" in str(info.value)


def test_clip_counts():
    rgb = np.zeros((2, 3, 3))
    rgb[0, 0] = [-0.1, 0.5, 0.5]        # negative (out of gamut)
    rgb[0, 1] = [1.5, 0.5, 0.5]         # over
    rgb[0, 2] = [-0.1, 2.0, 0.5]        # both
    rgb[1, 0] = [1.0, 1.0, 1.0]         # exactly 1 is not over
    rgb[1, 1] = [0.6, 0.6, 0.6]         # over only with exposure 2
    assert clip_counts(rgb) == {"negative": 2, "over": 2}
    assert clip_counts(rgb, exposure=2.0) == {"negative": 2, "over": 4}  # (0,0) hits 1.0 exactly
    assert clip_counts(rgb, exposure=0.1) == {"negative": 2, "over": 0}
    assert clip_counts(np.full((4, 4, 3), 0.5)) == {"negative": 0, "over": 0}


@pytest.mark.parametrize("exposure", [1.0, 2.0, 0.3, 1e-320, 0.0])
def test_clip_counts_is_the_count_of_pixels_with_any_channel_out(exposure):
    """Against the definition, np.any over the channels of the exposed values, on values with
    every kind of edge (negative and positive zeros, exactly 1, infinities, NaN, subnormals
    that underflow under a small exposure), a strided view and other channel counts."""
    rng = np.random.default_rng(7)
    rgb = rng.choice([-0.0, 0.0, 1.0, -1e-310, 5e-324, np.inf, -np.inf, np.nan, 0.5, 1.5, -0.2],
                     size=(40, 30, 3))
    for values in (rgb, rgb[::2, ::3], rgb[..., :2], rgb[..., :0], rgb.reshape(-1, 3)):
        with np.errstate(invalid="ignore"):
            exposed = values * exposure
        expected = {"negative": int(np.count_nonzero(np.any(exposed < 0, axis=-1))),
                    "over": int(np.count_nonzero(np.any(exposed > 1, axis=-1)))}
        assert clip_counts(values, exposure=exposure) == expected
