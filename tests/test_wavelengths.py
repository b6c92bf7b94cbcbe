"""A selectable wavelength range (``[render] wavelengths``): every reference here is computed
with colour-science or numpy from its own datasets, independently of the engine."""

from __future__ import annotations

import warnings

import colour
import numpy as np
import pytest

from conftest import OBSERVER, OHTA, colorchecker_board, patch_centres
from engine import render
from engine.cli import main
from engine.testing import check_transform, colorchecker_references, chart_references
from spectra import (DEFAULT_RANGE, FULL_RANGE, SpectrumError, make_sampling, reference_xyz,
                     resolve_spectrum, wavelength_range)
from spectra import sources

FULL = colour.SpectralShape(360, 830, 1)
SMALL = {"width": 132, "height": 92}


def _aligned(sd: colour.SpectralDistribution, shape: colour.SpectralShape):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return sd.copy().align(shape)


def _colour_integration(light: str, shape: colour.SpectralShape) -> np.ndarray:
    """(24, 3) colour-science's 'Integration' XYZ (0–1) of the ColorChecker under ``light``
    over ``shape``: its own alignment (interpolation inside the data, the end values held
    beyond), on a 1 nm shape."""
    cmfs = colour.MSDS_CMFS[OBSERVER]
    ill = _aligned(colour.SDS_ILLUMINANTS[light], shape)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # colour says it aligns the CMFs to the shape
        return np.array([colour.sd_to_XYZ(_aligned(sd, shape), cmfs, ill, method="Integration",
                                          shape=shape)
                         for sd in colour.SDS_COLOURCHECKERS[OHTA].values()]) / 100


def _colour_default(light: str) -> np.ndarray:
    """(24, 3) colour-science's default ``sd_to_XYZ`` (ASTM E308 on the patches' own 5 nm
    data, its practice range 360–780 nm, its own extrapolation), 0–1 scale."""
    cmfs = colour.MSDS_CMFS[OBSERVER]
    ill = colour.SDS_ILLUMINANTS[light]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return np.array([colour.sd_to_XYZ(sd, cmfs, ill)
                         for sd in colour.SDS_COLOURCHECKERS[OHTA].values()]) / 100


def _delta_e(a: np.ndarray, b: np.ndarray, white: np.ndarray) -> np.ndarray:
    xy = colour.XYZ_to_xy(white)
    return colour.delta_E(colour.XYZ_to_Lab(a / white[1], xy), colour.XYZ_to_Lab(b / white[1], xy),
                          method="CIE 2000")


@pytest.fixture(scope="module")
def full_range_renders():
    """Exact renders of the ColorChecker board over 360–830 and 400–700 nm, D65 and A."""
    out = {}
    for light in ("D65", "A"):
        scene = colorchecker_board(light, **SMALL)
        out[light] = {
            "full": patch_centres(render(scene, mode="exact", wavelengths=(360, 830)), scene),
            "default": patch_centres(render(scene, mode="exact"), scene),
        }
    return out


@pytest.mark.parametrize("light", ["D65", "A"])
def test_full_range_exact_mode_is_colour_sciences_integral(full_range_renders, light):
    """At 360–830 nm exact mode is colour-science's 1 nm integral with its own alignment and
    extrapolation: agreement to float32 rounding (measured: 6e-8 relative)."""
    expected = _colour_integration(light, FULL)
    got = full_range_renders[light]["full"]
    assert np.max(np.abs(got - expected) / np.abs(expected)) < 1e-6


@pytest.mark.parametrize("light", ["D65", "A"])
def test_full_range_removes_the_floor_against_colour_sciences_default(full_range_renders, light):
    """colour-science's default sd_to_XYZ (ASTM E308 on the 5 nm data, 360–780 nm) differs from
    400–700 nm integration by up to 0.23 (D65) / 0.41 (A) ΔE2000 on the ColorChecker; over
    360–830 nm what is left is its 5 nm rule against 1 nm Sprague (measured max 0.0075 / 0.010)."""
    default = _colour_default(light)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        white = np.asarray(colour.sd_to_XYZ(colour.sd_ones(FULL), colour.MSDS_CMFS[OBSERVER],
                                            colour.SDS_ILLUMINANTS[light])) / 100
    narrow = _delta_e(full_range_renders[light]["default"], default, white)
    wide = _delta_e(full_range_renders[light]["full"], default, white)
    assert narrow.max() > 0.2                 # the floor that 400–700 nm sets
    assert wide.max() < 0.015 and wide.mean() < 0.005
    # the rest is colour's 5 nm rule: its default on the 1 nm-aligned data (practice range
    # 360–780 nm) is within 6e-5 of the render
    cmfs = colour.MSDS_CMFS[OBSERVER]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        one_nm = np.array([colour.sd_to_XYZ(_aligned(sd, FULL), cmfs, colour.SDS_ILLUMINANTS[light])
                           for sd in colour.SDS_COLOURCHECKERS[OHTA].values()]) / 100
    got = full_range_renders[light]["full"]
    assert np.max(np.abs(got - one_nm) / one_nm) < 1e-4


def test_a_301_value_range_other_than_400_700_uses_its_own_wavelengths():
    """430–730 nm has 301 values like the default: every spectrum must still be taken over
    430–730 nm (a default-range array would fit the shapes and be silently wrong)."""
    shape = colour.SpectralShape(430, 730, 1)
    scene = colorchecker_board("A", **SMALL)
    got = patch_centres(render(scene, mode="exact", wavelengths=(430, 730)), scene)
    expected = _colour_integration("A", shape)
    assert np.max(np.abs(got - expected) / np.abs(expected)) < 1e-6
    # spectral mode with prefiltering under A is exact at one bin per cell as well
    got = patch_centres(render(scene, mode="spectral", samples=301, placement="prefiltered",
                               wavelengths=(430, 730)), scene)
    assert np.max(np.abs(got - expected) / np.abs(expected)) < 1e-5


@pytest.mark.parametrize("span,n", [((360, 830), 47), ((380, 780), 7), ((455, 610), 156),
                                    ((400, 500), 3)])
def test_box_bins_conserve_energy_over_any_range(span, n):
    """Box sampling of N bins over a range: values × bin width sum to the spectrum's integral
    over the range's cells (for a line too), and the XYZ weights to the CMFs' sums."""
    wr = wavelength_range(span)
    s = make_sampling(n, "box", wavelengths=wr)
    width = (wr.end - wr.start + 1) / n
    assert s.edges[0] == wr.start - 0.5 and s.edges[-1] == wr.end + 0.5
    assert np.allclose(np.diff(s.edges), width, rtol=0, atol=1e-9)
    for ref in ("D65", "FL11", {"line": 0.5 * (wr.start + wr.end) + 0.3, "width": 0.2},
                "colorchecker:purple"):
        values = resolve_spectrum(ref).on(wr)
        assert s.sample_light(values).sum() * width == pytest.approx(values.sum(), rel=1e-12)
    cmf = colour.MSDS_CMFS[OBSERVER].copy().align(colour.SpectralShape(wr.start, wr.end, 1)).values
    assert np.allclose(s.xyz_weights.sum(axis=0), cmf.sum(axis=0), rtol=1e-12)


def test_box_over_every_cell_of_a_range_is_the_1nm_reference():
    wr = wavelength_range((380, 780))
    s = make_sampling(wr.size, "box", wavelengths=wr)
    r, light = resolve_spectrum("colorchecker:orange"), resolve_spectrum("FL11")
    sampled = (s.sample_reflectance(r) * s.sample_light(light)) @ s.xyz_weights
    sampled /= s.sample_light(light) @ s.xyz_weights[:, 1]
    cmf = colour.MSDS_CMFS[OBSERVER].copy().align(colour.SpectralShape(380, 780, 1)).values
    rv, lv = r.on(wr), light.on(wr)
    assert np.allclose(sampled, (rv * lv) @ cmf / (lv @ cmf[:, 1]), rtol=1e-12)
    assert np.allclose(reference_xyz(r, light, wavelengths=wr), sampled, rtol=1e-12)


def test_spectral_exr_channels_cover_the_range(tmp_path):
    OpenEXR = pytest.importorskip("OpenEXR")
    scene = colorchecker_board("D65", width=12, height=8)
    out = tmp_path / "s.exr"
    assert main(["render", str(_write(tmp_path, scene)), "-o", str(out), "--mode", "exact",
                 "--wavelengths", "360,830", "--exr-layout", "spectral", "-q"]) == 0
    with OpenEXR.File(str(out), separate_channels=True) as f:
        names = [k for k in f.channels() if k.startswith("S0.")]
    wl = sorted(float(k[3:-2].replace(",", ".")) for k in names)
    assert wl == list(np.arange(360.0, 831.0))
    assert "S0.360,000000nm" in names and "S0.830,000000nm" in names
    # N bins over a range: channels at the bin centres
    out2 = tmp_path / "b.exr"
    assert main(["render", str(_write(tmp_path, scene)), "-o", str(out2), "--samples", "10",
                 "--wavelengths", "380,779", "--exr-layout", "spectral", "-q"]) == 0
    with OpenEXR.File(str(out2), separate_channels=True) as f:
        wl2 = sorted(float(k[3:-2].replace(",", ".")) for k in f.channels() if k.startswith("S0."))
    assert wl2 == pytest.approx(list(379.5 + 20.0 + 40.0 * np.arange(10)))


def _write(folder, scene):
    """The ColorChecker board's scene file with the conftest's edits, for CLI runs."""
    import tomllib

    from conftest import SCENES

    text = (SCENES / "colorchecker.toml").read_text()
    data = tomllib.loads(text)
    text = text.replace(f"width = {data['render']['width']}", f"width = {scene.render.width}", 1)
    text = text.replace(f"height = {data['render']['height']}", f"height = {scene.render.height}", 1)
    path = folder / "board.toml"
    path.write_text(text)
    return path


def test_spectra_resolve_onto_360_830_with_the_default_part_unchanged():
    """Aligning once onto 360–830 nm gives, over 400–700 nm, bit for bit what an alignment
    onto 400–700 nm alone gives (colour's align), for every colour-science dataset spectrum
    that covers 400–700 nm; beyond its data a table holds its end values."""
    sds = list(colour.SDS_ILLUMINANTS.items()) + list(colour.SDS_LIGHT_SOURCES.items())
    for prefix in ("colorchecker", "babelcolor", "tcs", "vs"):
        sds += [(f"{prefix}:{k}", v) for k, v in sources.reflectance_set(prefix).items()]
    checked = 0
    for name, sd in sds:
        if sd.wavelengths[0] > 400 or sd.wavelengths[-1] < 700:
            continue
        spectrum = resolve_spectrum(sd)
        interpolator = colour.LinearInterpolator if spectrum.interpolation == "linear" else None
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            direct = np.maximum(sd.copy().align(DEFAULT_RANGE.shape, interpolator=interpolator).values, 0)
        assert np.array_equal(spectrum.values, direct), name
        assert np.array_equal(spectrum.full[40:341], spectrum.values), name
        lo, hi = float(sd.wavelengths[0]), float(sd.wavelengths[-1])
        if hi < 830:
            assert np.all(spectrum.full[int(hi) - 360:] == spectrum.full[int(hi) - 360]), name
        if lo > 360:
            assert np.all(spectrum.full[:int(lo) - 360 + 1] == spectrum.full[int(lo) - 360]), name
        checked += 1
    assert checked > 150


def test_extension_is_recorded_and_reported():
    d65 = resolve_spectrum("D65")                       # colour's D65: 300–780 nm
    assert d65.extension(DEFAULT_RANGE) is None
    assert d65.extension(FULL_RANGE) == "780–830 nm held at the 780 nm value"
    patch = resolve_spectrum("colorchecker:red")         # 380–780 nm
    assert patch.extension(wavelength_range((360, 830))) == (
        "360–380 nm held at the 380 nm value, 780–830 nm held at the 780 nm value")
    assert patch.extension(wavelength_range((380, 780))) is None
    assert resolve_spectrum("blackbody:3200").extension(FULL_RANGE) is None
    assert resolve_spectrum(0.5).extension(FULL_RANGE) is None
    # an array of 301 values (400–700 nm) is held beyond; one of 471 is on the whole grid
    arr = resolve_spectrum(np.linspace(0.1, 0.9, 301))
    assert arr.full[0] == 0.1 and arr.full[-1] == 0.9
    assert arr.extension(FULL_RANGE).startswith("360–400 nm held at the 400 nm value")
    assert resolve_spectrum(np.ones(471)).extension(FULL_RANGE) is None
    with pytest.raises(SpectrumError, match="301 values .* or 471"):
        resolve_spectrum(np.ones(300))


def test_info_names_every_extended_spectrum(tmp_path, capsys):
    scene = colorchecker_board("D65", width=8, height=6)
    path = _write(tmp_path, scene)
    text = path.read_text().replace("[render]\n", "[render]\nwavelengths = [360, 830]\n", 1)
    path.write_text(text)
    assert main(["info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "wavelengths 360–830 nm at 1 nm (471 values" in out
    assert ("extended  light 'light[0]'.spectrum (D65): 780–830 nm held at the 780 nm value"
            in out)
    assert ("extended  material.dark_skin.kd (colorchecker:dark skin): 360–380 nm held at the "
            "380 nm value, 780–830 nm held at the 780 nm value") in out
    assert out.count("extended  material.") == 24
    assert "(1 nm, N = 471)" not in out  # spectral mode: N = 31 as the file says
    # the default range extends nothing: no such lines
    path.write_text(text.replace("wavelengths = [360, 830]\n", ""))
    assert main(["info", str(path)]) == 0
    assert "extended  " not in capsys.readouterr().out


def test_lines_and_lights_outside_the_range():
    scene = colorchecker_board({"line": 380.0, "width": 1.0}, width=8, height=6)
    with pytest.raises(Exception, match="no power within 400–700 nm.*widen render.wavelengths"):
        render(scene, mode="exact")
    result = render(scene, mode="exact", wavelengths=(360, 830))
    assert np.all(np.isfinite(result.xyz)) and result.xyz[..., 1].max() > 0


def test_render_settings_and_overrides():
    scene = colorchecker_board("D65", width=8, height=6, wavelengths=[380, 780], samples=401)
    assert scene.render.wavelengths == wavelength_range((380, 780))
    result = render(scene, mode="spectral")
    assert result.sampling.n == 401 and result.sampling.wavelength_range.start == 380
    assert result.wavelengths[0] == 380.0 and result.wavelengths[-1] == 780.0
    with pytest.raises(Exception, match="render.samples.*1 to 401.*got 402"):
        scene.render.samples = 402
    with pytest.raises(Exception, match="render.wavelengths.*not below"):
        render(scene, wavelengths=(700, 400))
    with pytest.raises(Exception, match="samples must be from 1 to 301.*got 401"):
        render(scene, wavelengths=(400, 700))
    # RGB mode integrates its D65 and CMFs over the range: the white reflector comes out
    # closer to the sRGB white at 360–830 nm than at 400–700 nm (design.md, "Modes")
    white = colorchecker_board("D65", width=8, height=6)
    white.materials["white_9_5"].kd = resolve_spectrum(1.0)
    k = [o.material for o in white.objects].index("white_9_5")
    rgb = {}
    for span in ((400, 700), (360, 830)):
        res = render(white, mode="rgb", wavelengths=span)
        rows, cols = np.nonzero(res.object_id == k)
        rgb[span] = res.rgb[rows[0], cols[0]].astype(float)
    assert np.abs(rgb[(360, 830)] - 1).max() < np.abs(rgb[(400, 700)] - 1).max()


def test_plugin_references_follow_the_range():
    refs = colorchecker_references("D65", wavelengths=(360, 830))
    assert refs.wavelength_range == (360, 830) and refs.reflectances.shape == (24, 471)
    assert refs.wavelengths[0] == 360 and refs.cmfs.shape == (471, 3)
    expected = _colour_integration("D65", FULL)
    assert np.allclose(refs.xyz, expected, rtol=1e-12, atol=0)
    assert refs.white_xyz[1] == pytest.approx(1.0, rel=1e-12)
    default = colorchecker_references("D65")
    assert default.wavelength_range == (400, 700) and default.reflectances.shape == (24, 301)
    for chart in ("narrowband", "metamers"):
        r = chart_references(chart, "A", wavelengths=(380, 780))
        assert r.reflectances.shape[1] == 401 and np.all(np.isfinite(r.xyz))
    # metamers stay metameric under D65 over their range
    m = chart_references("metamers", "D65", wavelengths=(360, 830))
    assert np.allclose(m.xyz[:24], m.xyz[24:], rtol=0, atol=1e-12)
    # check_transform: the identity has ΔE 0, and the table is over the range's references
    table = check_transform(lambda xyz: xyz, direction="xyz->xyz", illuminants=["D65"],
                            wavelengths=(360, 830), max=1e-9)
    assert np.allclose(table.expected_xyz[0], expected, rtol=1e-12)
    with pytest.raises(ValueError, match="check_transform: wavelengths.*outside 360–830"):
        check_transform(lambda xyz: xyz, direction="xyz->xyz", wavelengths=(300, 700))
    with pytest.raises(ValueError, match="colorchecker_references: wavelengths.*whole number"):
        colorchecker_references(wavelengths=(360.5, 830))


def test_sensors_stay_on_the_default_range():
    scene = colorchecker_board("D65", width=8, height=6)
    with pytest.raises(Exception, match="render.sensor.*400–700 nm only.*360–830 nm"):
        render(scene, mode="exact", sensor="Nikon 5100 (NPL)", wavelengths=(360, 830))


def test_sweep_follows_the_range():
    """sweep over 360–830 nm: its exact reference and white are over the range, so box at
    N = 471 (one bin per cell) is the reference itself; N beyond the range is refused."""
    from engine.errors import SceneError
    from engine.tools.sweep import sweep

    scene = colorchecker_board("FL11", width=12, height=8)
    result = sweep(scene, samples=(471,), placements=("box",), repeats=1, include_rgb=False,
                   spectral_buffer=False, progress=None, wavelengths=(360, 830))
    assert result.rows[0].samples == 471 and result.rows[0].max < 1e-4
    with pytest.raises(SceneError, match="samples: every N must be from 1 to 301.*got 471"):
        sweep(scene, samples=(471,), placements=("box",), repeats=1, include_rgb=False,
              progress=None)


def test_compare_follows_the_scenes_range():
    """compare renders both sides over the scene's range; its white is the range's integral."""
    from engine.tools.compare import compare

    scene = colorchecker_board("A", width=12, height=8, wavelengths=[360, 830])
    result = compare(scene, progress=None)
    assert result.stats["wavelengths"] == [360, 830]
    white = colour.sd_to_XYZ(colour.sd_ones(FULL), colour.MSDS_CMFS[OBSERVER],
                             _aligned(colour.SDS_ILLUMINANTS["A"], FULL), method="Integration",
                             shape=FULL) / 100
    assert np.allclose(result.stats["white"]["XYZ"], white, rtol=1e-9)
