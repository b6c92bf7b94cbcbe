"""Camera sensors (spectra/sensors.py): renders integrate against a camera's sensitivities
and write camera RGB; checked against colour-science's own integration of the same data."""

from __future__ import annotations

import colour
import numpy as np
import pytest

from conftest import SCENES, SHAPE, colorchecker_board, patch_aligned, patch_centres
from engine import SceneError, load_scene, render
from engine.cli import main
from engine.output import save_result
from engine.output.exr import read_exr
from spectra import SpectrumError, make_sampling
from spectra.sensors import resolve_sensor, sensor_rgb, sensor_weights

NIKON = "Nikon 5100 (NPL)"
SIGMA = "Sigma SDMerill (NPL)"
OHTA = "ColorChecker N Ohta"
SMALL = dict(width=132, height=92)


def _colour_camera_rgb(camera: str, light: str) -> np.ndarray:
    """(24, 3) camera RGB of the patches under unit-luminance ``light``, integrated by
    colour-science (sd_to_XYZ with the camera's curves as 'cmfs', 'Integration'), on the
    engine's normalisation: one factor Σȳ/Σḡ, light of luminance 1."""
    cam = colour.MSDS_CAMERA_SENSITIVITIES[camera].copy().align(SHAPE)
    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"].copy().align(SHAPE)
    s = colour.SDS_ILLUMINANTS[light].copy().align(SHAPE)
    k = cmfs.values[:, 1].sum() / np.maximum(cam.values, 0)[:, 1].sum()
    g_white = (s.values * cam.values[:, 1]).sum() / (s.values * cmfs.values[:, 1]).sum()
    out = [np.asarray(colour.sd_to_XYZ(patch_aligned(p), cam, s, method="Integration", shape=SHAPE))
           / 100 * g_white * k for p in colour.SDS_COLOURCHECKERS[OHTA]]
    return np.array(out)


@pytest.mark.parametrize("light", ["D65", "A"])
def test_exact_render_is_colour_sciences_integral_of_the_camera(light):
    scene = colorchecker_board(light)
    result = render(scene, mode="exact", sensor=NIKON, **SMALL)
    assert result.xyz is None and result.settings.sensor.name == NIKON
    got = patch_centres(type("R", (), {"object_id": result.object_id, "xyz": result.rgb}), scene)
    assert np.abs(got - _colour_camera_rgb(NIKON, light)).max() < 1e-6


def test_spectral_render_uses_the_samplings_weights_on_the_sensitivities():
    scene = colorchecker_board("FL11")
    result = render(scene, mode="spectral", samples=16, sensor=NIKON, **SMALL)
    sampling = make_sampling(16, "box")
    sensor = resolve_sensor(NIKON)
    w = sensor_weights(sampling, sensor)
    assert np.abs(w - sampling.weight_operator @ sensor.values).max() == 0
    assert np.abs(sampling.weight_operator @ colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
                  .copy().align(SHAPE).values - sampling.xyz_weights).max() < 1e-12
    fl11 = colour.SDS_ILLUMINANTS["FL11"].copy().align(SHAPE).values
    light = sampling.sample_light(fl11)
    light = light / (light @ sampling.xyz_weights[:, 1])  # luminance 1 in this sampling
    patches = np.array([patch_aligned(p).values for p in colour.SDS_COLOURCHECKERS[OHTA]])
    expected = (sampling.sample_reflectance(patches) * light) @ w
    got = patch_centres(type("R", (), {"object_id": result.object_id, "xyz": result.rgb}), scene)
    assert np.abs(got - expected).max() < 1e-6
    # and it is close to the exact integral of the same camera
    assert np.abs(got - _colour_camera_rgb(NIKON, "FL11")).max() < 0.02


def test_sensor_rgb_of_references_matches_the_render():
    sensor = resolve_sensor(NIKON)
    d65 = colour.SDS_ILLUMINANTS["D65"].copy().align(SHAPE).values
    patches = np.array([patch_aligned(p).values for p in colour.SDS_COLOURCHECKERS[OHTA]])
    assert np.abs(sensor_rgb(patches, d65, sensor) - _colour_camera_rgb(NIKON, "D65")).max() < 1e-9


def test_exr_holds_camera_rgb_names_the_sensor_and_claims_no_chromaticities(tmp_path):
    result = render(load_scene(SCENES / "colorchecker.toml"), mode="exact", sensor=NIKON,
                    width=24, height=16)
    path = tmp_path / "camera.exr"
    save_result(result, path)
    channels, header = read_exr(path)
    assert sorted(channels) == ["B", "G", "R"]
    assert np.array_equal(np.stack([channels[c] for c in "RGB"], axis=-1), result.rgb)
    assert header["spectrashadeSensor"] == NIKON
    assert "equal-energy" in header["spectrashadeSensorNormalisation"]
    assert "chromaticities" not in header
    with pytest.raises(SceneError, match="camera RGB, not XYZ"):
        save_result(result, tmp_path / "x.exr", exr_layout="xyz")
    with pytest.raises(SceneError, match="in no colourspace"):
        save_result(result, tmp_path / "y.exr", colourspace="ACEScg")


def test_csv_sensor_is_the_same_camera(tmp_path):
    cam = colour.MSDS_CAMERA_SENSITIVITIES[NIKON]
    csv = tmp_path / "nikon.csv"
    csv.write_text("nm,red,green,blue\n" + "\n".join(
        f"{w:g},{r!r},{g!r},{b!r}" for w, (r, g, b) in zip(cam.wavelengths, cam.values)))
    from_csv, named = resolve_sensor({"csv": "nikon.csv"}, base_dir=tmp_path), resolve_sensor(NIKON)
    assert np.abs(from_csv.values - named.values).max() < 1e-12
    text = (SCENES / "colorchecker.toml").read_text().replace("[render]\n", f'[render]\nsensor = {{ csv = "{csv}" }}\n', 1)
    scene_file = tmp_path / "scene.toml"
    scene_file.write_text(text)
    assert load_scene(scene_file).render.sensor.name == str(csv)


def test_short_sensitivities_are_extended_and_said_so(capsys):
    sigma = resolve_sensor(SIGMA)
    assert sigma.extended == "680–700 nm"
    raw = colour.MSDS_CAMERA_SENSITIVITIES[SIGMA]
    assert np.allclose(sigma.values[-20:] / sigma.scale, raw.values[-1], atol=1e-12)
    result = render(load_scene(SCENES / "colorchecker.toml"), mode="exact", sensor=SIGMA, width=8, height=6)
    assert any("680–700 nm" in n for n in result.notes)


def test_bad_sensor_requests_fail_clearly(tmp_path, capsys):
    with pytest.raises(SpectrumError, match=r"did you mean 'Nikon 5100 \(NPL\)'"):
        resolve_sensor("Nikon 5200")
    scene = load_scene(SCENES / "colorchecker.toml")
    with pytest.raises(SceneError, match="RGB mode has no spectra"):
        render(scene, mode="rgb", sensor=NIKON, width=8, height=6)
    with pytest.raises(SceneError, match="white_balance applies to XYZ"):
        render(scene, sensor=NIKON, white_balance="CAT02", width=8, height=6)
    bad = tmp_path / "bad.toml"
    bad.write_text((SCENES / "colorchecker.toml").read_text().replace("[render]\n", '[render]\nsensor = "Canon"\n', 1))
    with pytest.raises(SceneError, match=r"bad\.toml: render\.sensor: sensor 'Canon'"):
        load_scene(bad)
    code = main(["render", str(SCENES / "colorchecker.toml"), "-o", str(tmp_path / "c.exr"),
                 "--sensor", NIKON, "--mode", "rgb", "--width", "8", "--height", "6"])
    assert code == 2 and "RGB mode has no spectra" in capsys.readouterr().err
    code = main(["render", str(SCENES / "colorchecker.toml"), "-o", str(tmp_path / "c.exr"),
                 "--sensor", NIKON, "--exr-layout", "xyz", "--width", "8", "--height", "6"])
    assert code == 2 and "camera RGB, not XYZ" in capsys.readouterr().err
    assert not (tmp_path / "c.exr").exists()


def test_info_names_the_sensor_and_the_output_colourspace(tmp_path, capsys):
    scene = tmp_path / "s.toml"
    scene.write_text('[render]\ncolourspace = "ProPhoto RGB"\nsensor = "Sigma SDMerill (NPL)"\n'
                     '[[object]]\nmesh = "sphere"\n')
    assert main(["info", str(scene)]) == 0
    out = capsys.readouterr().out
    assert "colourspace ProPhoto RGB (CAT02 from D65)" in out
    assert "sensor    Sigma SDMerill (NPL): camera RGB instead of XYZ" in out
    assert "extended over 680–700 nm" in out
