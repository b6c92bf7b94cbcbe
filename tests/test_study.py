"""Study files (engine.tools.study) and the results journal (engine.tools.batch_table):
cases, task payloads, bad input (exit 2 before anything runs), torn rows. No cluster here."""

from __future__ import annotations

import pickle
import subprocess
import sys

import colour
import numpy as np
import pytest

from conftest import ROOT, SCENES, SHAPE

from engine import SceneError
from engine.tools.batch_table import ResultsTable, columns, format_row
from engine.tools.study import case_scene, load_study, study_from_dict

DEMO = ROOT / "data" / "studies" / "lights.toml"


def _study(**sections):
    data = {"study": {"scenes": ["colorchecker.toml"]}, **sections}
    return study_from_dict(data, base_dir=SCENES, source="s.toml")


def _covers(sd) -> bool:
    return sd.wavelengths[0] <= 400 and sd.wavelengths[-1] >= 700


def test_demo_study_is_every_light_that_covers_400_700_on_both_scenes():
    study = load_study(DEMO)
    expected = [n for d in (colour.SDS_ILLUMINANTS, colour.SDS_LIGHT_SOURCES)
                for n, sd in d.items() if _covers(sd)]
    assert [v.label for v in study.lights] == expected
    skipped = [n for n, sd in colour.SDS_ILLUMINANTS.items() if not _covers(sd)]
    skipped += [n for n, sd in colour.SDS_LIGHT_SOURCES.items() if not _covers(sd)]
    assert [s.split(" (")[0] for s in study.skipped] == skipped
    assert len(study.cases) == 2 * len(expected)
    assert {c.setting.mode for c in study.cases} == {"exact"}
    # a fifth of each scene's own size
    assert {(c.scene, c.width, c.height) for c in study.cases} == {(0, 132, 92), (1, 96, 52)}
    assert [len(s.objects) for s in study.scenes] == [24, 2]
    # light sources resolve to colour-science's data on the grid
    tl84 = next(v for v in study.lights if v.label == "Philips TL-84")
    ref = colour.SDS_LIGHT_SOURCES["Philips TL-84"].copy().align(SHAPE).values
    np.testing.assert_allclose(tl84.spectrum.values, np.maximum(ref, 0), rtol=1e-12)


def test_cases_are_the_product_of_the_axes():
    study = _study(axes={"mode": ["exact", "spectral"], "samples": [4, 8], "placement": ["box", "midpoint"],
                         "size": [[8, 6], 0.01],
                         "light": {"spectra": ["D65", "A", "LPS"]},
                         "material": {"spectra": ["colorchecker:red", 0.5], "materials": ["red"]}})
    # settings: exact once, spectral N × placement
    assert len(study.settings) == 1 + 2 * 2
    assert len(study.cases) == 3 * 2 * 5 * 2
    assert len({c.case_id for c in study.cases}) == len(study.cases)
    assert {(c.width, c.height) for c in study.cases} == {(8, 6), (7, 5)}  # 660×460 × 0.01
    assert study.material_targets == [("red",)]
    assert study.varied() == ["light", "material", "mode", "samples", "placement", "size"]
    # the ids depend on the values, not on the order they are listed in
    again = _study(axes={"mode": ["spectral", "exact"], "samples": [8, 4], "placement": ["midpoint", "box"],
                         "size": [0.01, [8, 6]],
                         "light": {"spectra": ["LPS", "A", "D65"]},
                         "material": {"spectra": [0.5, "colorchecker:red"], "materials": ["red"]}})
    assert {c.case_id for c in again.cases} == {c.case_id for c in study.cases}
    assert again.fingerprint() != study.fingerprint()  # another order of cases


def test_a_case_scene_changes_only_the_targeted_lights_and_materials(tmp_path):
    text = (SCENES / "colorchecker.toml").read_text()
    text += '\n[[light]]\ntype = "point"\nposition = [0.0, 0.0, 5.0]\nspectrum = "A"\nname = "lamp"\n'
    (tmp_path / "board.toml").write_text(text)
    study = study_from_dict({"study": {"scenes": ["board.toml"]},
                             "axes": {"light": {"spectra": ["FL11"], "lights": [0]},
                                      "material": {"charts": ["colorchecker"], "materials": ["red", "blue"],
                                                   "terms": ["kd", "ka"]}}},
                            base_dir=tmp_path, source="s.toml")
    assert [v.label for v in study.materials] == list(colour.SDS_COLOURCHECKERS["ColorChecker N Ohta"])
    case = study.cases[5]
    task = study.task(case)
    task = pickle.loads(pickle.dumps(task))  # what a worker gets
    base = study.scenes[0]
    scene = case_scene(base, task)
    fl11 = colour.SDS_ILLUMINANTS["FL11"].copy().align(SHAPE).values
    np.testing.assert_allclose(scene.lights[0].spectrum.values, np.maximum(fl11, 0), rtol=1e-12)
    patch = study.materials[case.material]
    for name in ("red", "blue"):
        assert scene.materials[name].kd.values.tolist() == patch.spectrum.values.tolist()
        assert scene.materials[name].ka.values.tolist() == patch.spectrum.values.tolist()
        assert scene.materials[name].ks is base.materials[name].ks
    assert scene.materials["green"] is base.materials["green"]
    assert scene.lights[1] is base.lights[1]  # "lamp" is not targeted
    assert base.lights[0].spectrum.label == "D65"  # the base scene is untouched
    named = study_from_dict({"study": {"scenes": ["board.toml"]},
                             "axes": {"light": {"spectra": ["FL11"], "lights": ["lamp"]}}},
                            base_dir=tmp_path, source="s.toml")
    assert named.light_targets == [(1,)]
    # two spectra on the full 360–830 nm grid (471 float64 values each) and settings, never the scene
    assert len(pickle.dumps(task)) < 2 * 471 * 8 + 1000


def test_a_light_index_out_of_range_is_named():
    with pytest.raises(SceneError) as info:
        _study(axes={"light": {"spectra": ["D65"], "lights": [3]}})
    msg = str(info.value)
    assert msg.startswith("s.toml: axes.light.lights:") and "index 3" in msg


@pytest.mark.parametrize("sections, where, words", [
    ({"axes": {"mdoe": ["exact"]}}, "axes.mdoe", ["unknown key", "did you mean 'mode'"]),
    ({"studdy": {}}, "studdy", ["unknown key", "'study'"]),
    ({"axes": {"mode": ["rgb"]}}, "axes.mode", ["'spectral' or 'exact'", "RGB mode"]),
    ({"axes": {"mode": "exact"}}, "axes.mode", ["expected a non-empty list"]),
    ({"axes": {"mode": []}}, "axes.mode", ["non-empty list"]),
    ({"axes": {"samples": [0]}}, "axes.samples", ["1 to 301"]),
    ({"axes": {"samples": [8, 8]}}, "axes.samples", ["listed twice"]),
    ({"axes": {"mode": ["exact"], "samples": [8]}}, "axes.samples", ["no mode of axes.mode is 'spectral'"]),
    ({"axes": {"placement": ["boxx"]}}, "axes.placement", ["did you mean 'box'"]),
    ({"axes": {"size": [[8]]}}, "axes.size", ["[width, height]"]),
    ({"axes": {"size": [-0.5]}}, "axes.size", ["fraction > 0"]),
    ({"axes": {"light": {"spectra": ["D66"]}}}, "axes.light.spectra[0]", ["did you mean", "'D65'"]),
    ({"axes": {"light": {"spectra": [{"wavelengths": [450, 650], "values": [1, 1]}]}}},
     "axes.light.spectra[0]", ["must cover 400–700 nm"]),
    ({"axes": {"light": {"sets": ["lamps"]}}}, "axes.light.sets", ["'illuminants', 'light sources'"]),
    ({"axes": {"light": {}}}, "axes.light", ["needs 'spectra'"]),
    ({"axes": {"light": {"spectra": ["D65"], "lights": ["sun"]}}}, "axes.light.lights",
     ["no light named 'sun'"]),
    ({"axes": {"material": {"spectra": [0.5], "materials": ["rde"]}}}, "axes.material.materials",
     ["no material named 'rde'", "did you mean 'red'"]),
    ({"axes": {"material": {"charts": ["macbeth"]}}}, "axes.material.charts", ["'colorchecker'"]),
    ({"axes": {"material": {"spectra": [0.5], "terms": ["kx"]}}}, "axes.material.terms", ["kd, ks, ka"]),
    ({"study": {"scenes": ["colorchecker.toml"], "keep": ["pngs"]}}, "study.keep", ["'images', 'exr'"]),
    ({"study": {"scenes": ["colorchecker.toml"], "numba_threads": 0}}, "study.numba_threads", [">= 1"]),
    ({"study": {}}, "study.scenes", ["missing"]),
    ({"study": {"scenes": ["colorchecker.toml", "colorchecker.toml"]}}, "study.scenes", ["listed twice"]),
    ({"plot": {"rows": "light", "columns": "light"}}, "plot.columns", ["both 'light'"]),
    ({"plot": {"rows": "lamp"}}, "plot.rows", ["'light'"]),
])
def test_bad_studies_name_the_file_and_the_key(sections, where, words):
    data = {"study": {"scenes": ["colorchecker.toml"]}}
    for key, value in sections.items():
        data[key] = value
    with pytest.raises(SceneError) as info:
        study_from_dict(data, base_dir=SCENES, source="s.toml")
    msg = str(info.value)
    assert msg.startswith(f"s.toml: {where}"), msg
    for w in words:
        assert w in msg, msg


def test_a_missing_or_bad_base_scene_is_named(tmp_path):
    with pytest.raises(SceneError, match="nowhere.toml: scene file not found"):
        study_from_dict({"study": {"scenes": ["nowhere.toml"]}}, base_dir=tmp_path)
    (tmp_path / "bad.toml").write_text("[render]\nwidht = 3\n")
    with pytest.raises(SceneError, match=r"bad.toml: render.widht: unknown key"):
        study_from_dict({"study": {"scenes": ["bad.toml"]}}, base_dir=tmp_path)


def test_cli_rejects_a_bad_study_with_exit_2_before_anything_runs(tmp_path, capsys):
    study = tmp_path / "s.toml"
    study.write_text(f'[study]\nscenes = ["{SCENES / "colorchecker.toml"}"]\n[axes]\nmode = ["rgb"]\n')
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "engine.cli", "batch", str(study), "-o", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert r.stderr.startswith(f"spectrashade: error: {study}: axes.mode:")
    assert "Traceback" not in r.stderr
    assert not out.exists()
    from engine.cli import main

    study.write_text("[study\n")
    assert main(["batch", str(study), "-o", str(out)]) == 2
    assert "TOML syntax error" in capsys.readouterr().err and not out.exists()


# ----------------------------------------------------------------------------- the journal

def _row(study, case, **values):
    return {"case": case.index, "case_id": case.case_id, "scene": "x", "light": "D65",
            "material": "", "mode": "exact", "samples": 301, "placement": "box", "width": 8,
            "height": 6, "pixels": 3, "de2000_mean": 0.1 + case.index / 3, "de2000_max": None,
            **values}


def test_journal_rows_read_back_exactly_and_a_torn_row_is_cut(tmp_path):
    study = _study(axes={"light": {"spectra": ["D65", "A", "FL11"]}})
    cols = columns(study)
    assert [c for c, _ in cols[:3]] == ["case", "case_id", "scene"]
    assert "object23_de2000_exact_max" in dict(cols)  # 24 objects on the board
    ids = {c.case_id for c in study.cases}
    t = ResultsTable(tmp_path / "results.csv", cols)
    assert t.open(ids) == 0
    for case in study.cases[:2]:
        assert t.add(_row(study, case, object3_name="red, \"quoted\""))
    assert not t.add(_row(study, study.cases[0]))  # never written twice
    t.close()
    with open(tmp_path / "results.csv", "a") as fh:  # the machine died in the middle of a row
        fh.write(format_row(_row(study, study.cases[2]), cols)[:40])
    again = ResultsTable(tmp_path / "results.csv", cols)
    assert again.open(ids) == 2
    assert again.rows == t.rows  # floats through repr are the same floats
    assert again.rows[study.cases[1].case_id]["de2000_mean"] == 0.1 + 1 / 3
    assert again.rows[study.cases[1].case_id]["object3_name"] == 'red, "quoted"'
    assert again.rows[study.cases[1].case_id]["de2000_max"] is None
    assert (tmp_path / "results.csv").read_text().endswith("\n")
    assert again.add(_row(study, study.cases[2]))
    again.write_parquet(tmp_path / "r.parquet")
    again.close()
    import pyarrow.parquet as pq

    table = pq.read_table(tmp_path / "r.parquet")
    assert table.column("case").to_pylist() == [0, 1, 2]
    assert table.schema.field("de2000_mean").type == "double"
    assert table.column("de2000_max").null_count == 3
    # a row of another study is refused
    other = ResultsTable(tmp_path / "results.csv", cols)
    with pytest.raises(SceneError, match="another study"):
        other.open({study.cases[0].case_id})


def test_journal_refuses_nan():
    study = _study()
    with pytest.raises(ValueError, match="de2000_mean"):
        format_row(_row(study, study.cases[0], de2000_mean=float("nan")), columns(study))


def test_an_output_folder_of_another_study_is_refused_before_anything_runs(tmp_path):
    from engine.tools.batch import run_batch

    one = _study(axes={"light": {"spectra": ["D65"]}})
    two = _study(axes={"light": {"spectra": ["A"]}})
    out = tmp_path / "out"
    out.mkdir()
    (out / "study.json").write_text('{"fingerprint": "%s", "study": "one.toml", "cases": 1}'
                                    % one.fingerprint())
    with pytest.raises(SceneError, match="already holds a study's results; pass --resume"):
        run_batch(one, out, stream=None)
    with pytest.raises(SceneError, match="holds the results of another study"):
        run_batch(two, out, resume=True, stream=None)
    with pytest.raises(SceneError, match="parent folder"):
        run_batch(one, tmp_path / "no" / "such", stream=None)
    assert sorted(p.name for p in out.iterdir()) == ["study.json"]
