"""``engine.tools.autosample`` (``--samples auto``): the chosen N keeps the rendered error under
the target, and is not wasteful."""

from __future__ import annotations

import pytest

from conftest import SCENES, colorchecker_board
from engine import load_scene, render
from engine.tools.autosample import choose_sampling
from engine.cli import main
from engine.tools.sweep import error_stats
from engine.tables import scene_white_xyz


def _auto_scenes():
    yield "colorchecker D65", colorchecker_board("D65")
    yield "colorchecker FL11", colorchecker_board("FL11")
    yield "colorchecker FL2", colorchecker_board("FL2")
    yield "spheres", load_scene(SCENES / "spheres.toml")
    yield "knot (FL11 + D65)", load_scene(SCENES / "knot.toml")


@pytest.mark.parametrize("name,scene", list(_auto_scenes()), ids=lambda v: v if isinstance(v, str) else "")
@pytest.mark.parametrize("target", [1.0, 0.3])
def test_auto_samples_keep_the_rendered_error_under_the_target(name, scene, target):
    exact = render(scene, mode="exact", width=120, height=90)
    result = render(scene, samples="auto", target_de=target, width=120, height=90)
    choice = choose_sampling(scene, target)
    assert (result.sampling.n, result.sampling.placement) == (choice.samples, choice.placement)
    stats = error_stats(result, exact, scene_white_xyz(scene))
    assert stats["max"] <= target, (name, choice, stats)
    assert any("samples auto" in n for n in result.notes)
    # and it is not wasteful: the next smaller candidate N would have been estimated worse
    smaller = [row for row in choice.table if row[1] < choice.samples]
    if smaller:
        assert min(e for p, n, e in smaller if n == max(r[1] for r in smaller)) > target


def test_auto_cli_and_bad_target(tmp_path, capsys):
    out = tmp_path / "a.png"
    assert main(["render", str(SCENES / "knot.toml"), "-o", str(out), "--samples", "auto",
                 "--target-de", "0.5", "--width", "40", "--height", "30"]) == 0
    assert "samples auto: N=" in capsys.readouterr().out
    assert main(["render", str(SCENES / "knot.toml"), "-o", str(out), "--samples", "auto",
                 "--target-de", "-1", "--width", "40", "--height", "30"]) == 2
    assert "target_de" in capsys.readouterr().err
