"""``engine.tools.sweep``: rows, statistics against an independent ΔE computation, the Pareto
front, recommendations and the files it writes; the ``sweep`` command."""

from __future__ import annotations

import csv

import colour
import numpy as np
import pytest

from conftest import SCENES, colorchecker_board
from engine import render
from engine.cli import main
from engine.tools.sweep import recommend, sweep
from engine.tables import scene_white_xyz


def test_sweep_rows_files_and_recommendations(tmp_path):
    scene = colorchecker_board("FL11", width=66, height=46)
    result = sweep(scene, tmp_path / "sw", samples=(3, 8, 16, 301), placements=("box", "midpoint"),
                   repeats=1, progress=None)
    assert [r.label for r in result.rows] == ["box N=3", "box N=8", "box N=16", "box N=301",
                                             "midpoint N=3", "midpoint N=8", "midpoint N=16",
                                             "midpoint N=301", "rgb"]
    by = {r.label: r for r in result.rows}
    # N = 301 is the exact integral in both placements
    assert by["box N=301"].max < 1e-3 and by["midpoint N=301"].max < 1e-3
    # box error falls with N; under FL11 box beats midpoint at N = 16 (spiky light)
    assert by["box N=3"].mean > by["box N=8"].mean > by["box N=16"].mean
    assert by["box N=16"].mean < by["midpoint N=16"].mean
    # statistics are those of an independent ΔE computation against the exact render
    exact = render(scene, mode="exact")
    r16 = render(scene, samples=16, placement="box")
    white = scene_white_xyz(scene)
    de = colour.delta_E(colour.XYZ_to_Lab(r16.xyz[exact.mask].astype(np.float64) / white[1],
                                          colour.XYZ_to_xy(white)),
                        colour.XYZ_to_Lab(exact.xyz[exact.mask].astype(np.float64) / white[1],
                                          colour.XYZ_to_xy(white)), method="CIE 2000")
    assert by["box N=16"].mean == pytest.approx(float(de.mean()), rel=1e-9)
    assert by["box N=16"].p95 == pytest.approx(float(np.percentile(de, 95)), rel=1e-9)
    # Pareto rows are not dominated by any row
    for r in result.rows:
        if r.pareto:
            assert not any(o.time_xyz_ms < r.time_xyz_ms and o.mean < r.mean for o in result.rows)
    # recommendation: the smallest N whose mean error meets the target
    for target, row in result.recommendations.items():
        ok = [r for r in result.rows if r.mode == "spectral" and r.mean <= target]
        assert row is not None and row.samples == min(r.samples for r in ok)
        assert row is recommend(result.rows, target)
    files = result.files
    with open(files["sweep.csv"], newline="") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == len(result.rows)
    assert float(table[2]["mean_de2000"]) == pytest.approx(by["box N=16"].mean, rel=1e-5)
    assert "| box | 16 |" in files["sweep.md"].read_text()
    assert files["sweep.png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_sweep_cli(tmp_path, capsys):
    out = tmp_path / "sweep"
    code = main(["sweep", str(SCENES / "colorchecker.toml"), "-o", str(out), "--samples", "4,31",
                 "--placement", "box,prefiltered", "--repeats", "1", "--width", "33", "--height", "23"])
    assert code == 0
    text = capsys.readouterr().out
    assert "[1/5] box N=4" in text and "prefiltered" in text and "mean ΔE2000 ≤ 1" in text
    assert {p.name for p in out.iterdir()} == {"sweep.csv", "sweep.md", "sweep.png"}
    assert main(["sweep", str(SCENES / "colorchecker.toml"), "-o", str(tmp_path / "no" / "x")]) == 2
