"""The lecture gallery (engine/tools/lecture.py, ``spectrashade lecture``): every figure's
claim checked on the numbers measured on its render, against an independent computation.

The whole gallery is rendered once, at a small panel size, by the module-scoped ``gallery``
fixture (marked ``gallery``: ``-m "not gallery"`` leaves it out)."""

from __future__ import annotations

import html
import math
import re

import numpy as np
import pytest
from PIL import Image

from engine.cli import main
from engine.tools.gallery import Context, compose, select
from engine.tools.lecture import FIGURES

SIZE = 48
"""Panel size of the test gallery (made odd: 49)."""


@pytest.fixture(scope="module")
def gallery(tmp_path_factory):
    from engine.tools.lecture import run_lecture

    out = tmp_path_factory.mktemp("lecture") / "gallery"
    lines = []
    figures = run_lecture(out, size=SIZE, progress=lines.append)
    return out, {f.slug: f for f in figures}, lines


def fig(gallery, slug):
    return gallery[1][slug]


# ----------------------------------------------------------------------------- the machinery

def test_compose_places_panels_with_gaps():
    a = np.full((4, 6, 3), 200, np.uint8)
    b = np.full((2, 2), 100, np.uint8)
    out = compose([a, b], gap=1, grey=7)
    assert out.shape == (4 + 2, 6 * 2 + 3, 3)
    assert np.all(out[1:5, 1:7] == 200)
    # b is centred in its 4 × 6 cell: rows 1 + 1, columns 8 + 2
    assert np.all(out[2:4, 10:12] == 100)
    assert out[0, 0, 0] == 7 and out[1, 8, 0] == 7
    grid = compose([a, a, a], columns=2, gap=1)
    assert grid.shape == (2 * 4 + 3, 2 * 6 + 3, 3)


def test_select_and_its_errors():
    assert [s.slug for s in select(FIGURES, None)] == [s.slug for s in FIGURES]
    two = [FIGURES[2].slug, FIGURES[0].slug]
    assert [s.slug for s in select(FIGURES, ",".join(two))] == [FIGURES[0].slug, FIGURES[2].slug]
    with pytest.raises(Exception, match=r"--only: unknown figure 'shinines'.*did you mean 'shininess'"):
        select(FIGURES, "shinines")
    with pytest.raises(Exception, match="--only: no figure named"):
        select(FIGURES, " , ")


def test_figure_slugs_are_unique_file_safe():
    slugs = [s.slug for s in FIGURES]
    assert len(set(slugs)) == len(slugs)
    assert all(re.fullmatch(r"[a-z0-9-]+", s) for s in slugs)


def test_cli_list_only_and_bad_folder(tmp_path, capsys):
    assert main(["lecture", "--list"]) == 0
    listed = capsys.readouterr().out.split()
    assert all(s.slug in listed for s in FIGURES)
    assert main(["lecture"]) == 2
    assert "-o DIR is required" in capsys.readouterr().err
    assert main(["lecture", "-o", str(tmp_path / "missing" / "g")]) == 2
    assert "its parent folder" in capsys.readouterr().err
    (tmp_path / "file").write_text("x")
    assert main(["lecture", "-o", str(tmp_path / "file")]) == 2
    assert "is not a folder" in capsys.readouterr().err
    assert main(["lecture", "-o", str(tmp_path / "g"), "--only", "nope"]) == 2
    assert "unknown figure 'nope'" in capsys.readouterr().err
    assert main(["lecture", "-o", str(tmp_path / "g"), "--size", "8"]) == 2
    assert "--size" in capsys.readouterr().err
    assert not (tmp_path / "g").exists()  # nothing created on bad input
    assert main(["lecture", "-o", str(tmp_path / "g"), "--only", "terms", "--size", "24", "-q"]) == 0
    assert capsys.readouterr().out == ""
    assert sorted(p.name for p in (tmp_path / "g").iterdir()) == ["contact_sheet.png", "index.html",
                                                                  "terms.png"]


@pytest.mark.gallery
def test_gallery_writes_every_figure_and_the_page(gallery):
    out, figures, lines = gallery
    assert list(figures) == [s.slug for s in FIGURES]
    assert len(lines) == len(FIGURES) + 1  # one progress line per figure, then the total
    page = (out / "index.html").read_text(encoding="utf-8")
    positions = [page.index(f'id="{slug}"') for slug in figures]
    assert positions == sorted(positions)  # in the lecture's order
    for f in figures.values():
        assert f.images and f.claim and f.caption and f.seconds > 0
        assert html.escape(f.caption) in page
        for name in f.images:
            assert f'src="{name}"' in page
            with Image.open(out / name) as im:
                assert im.mode == "RGB" and im.width >= SIZE
    with Image.open(out / "contact_sheet.png") as im:
        assert im.width <= 900 + 12


def test_context_save_writes_a_png(tmp_path):
    ctx = Context(tmp_path, 16)
    name = ctx.save("x.png", [np.zeros((3, 3, 3), np.uint8)])
    with Image.open(tmp_path / name) as im:
        assert im.size == (3 + 12, 3 + 12)


# ----------------------------------------------------------------------------- the claims

@pytest.mark.gallery
def test_log_ramp_levels_are_in_ratio_r(gallery):
    m = fig(gallery, "log-ramp").measured
    i1 = m["log_min"]
    r = i1 ** (-1.0 / 254.0)  # numpy, from the equation
    assert m["r"] == pytest.approx(r, rel=1e-15)
    t = m["thresholds"]
    assert t.shape == (255,)
    np.testing.assert_allclose(t, i1 * r ** np.arange(255), rtol=1e-9)
    np.testing.assert_allclose(m["ratios"], r, rtol=1e-9)
    assert t[-1] == pytest.approx(1.0, rel=1e-9)
    # on the sphere's dark end (I below a tenth of the peak) the linear mapping has at most
    # the codes 0 .. 0.1·255, the log mapping spends levels in ratio r: many more
    assert m["dark_pixels"] > 0
    assert m["linear_levels"] <= 27
    assert m["log_levels"] > 2 * m["linear_levels"]


@pytest.mark.gallery
def test_gamma_corrected_images_reproduce_the_intensities(gallery):
    m = fig(gallery, "gamma").measured
    for g in (1.8, 2.5):
        i = m[f"mid_intensity_{g}"]
        assert m[f"mid_code_{g}"] == round(255 * i ** (1 / g))
        # quantisation bound: half a code value through the device curve, slope γ V^(γ-1) ≤ γ
        assert m[f"error_{g}_on_{g}"] <= g * 0.5 / 255 + 1e-9
    # the mismatch: a 1.8 image on a 2.5 device shows V^2.5 = I^(2.5/1.8); its largest
    # departure from I over [0, 1] is at I = (1.8/2.5)^(1.8/0.7)
    for a, b in ((1.8, 2.5), (2.5, 1.8)):
        x = np.linspace(0, 1, 100001)
        worst = np.abs(x ** (b / a) - x).max()
        assert worst * 0.8 < m[f"error_{a}_on_{b}"] <= worst + 0.01


@pytest.mark.gallery
def test_terms_sum_to_the_render_and_follow_the_equation(gallery):
    f = fig(gallery, "terms")
    result, s = f.data["result"], f.data["scene"]
    t = result.terms
    total = sum(np.asarray(t[k].xyz, dtype=np.float64) for k in t)
    scale = float(np.abs(result.xyz).max())
    np.testing.assert_allclose(total, result.xyz, rtol=0, atol=5 * 6e-8 * scale)
    assert f.measured["residual"] <= 5 * 6e-8
    # the ambient term: k_a · I_a, a constant Y over the sphere (grey k_a)
    y_amb = t["ambient"].xyz[..., 1][result.mask]
    np.testing.assert_allclose(y_amb, 0.6 * 0.15, rtol=1e-5)
    # the diffuse term at the centre pixel (N = (0, 0, 1)): k_d · I · (N·L)
    light = s.lights[0]
    to_light = -np.asarray(light.direction) / np.linalg.norm(light.direction)
    c = SIZE | 1
    assert t["diffuse"].xyz[c // 2, c // 2, 1] == pytest.approx(0.6 * 0.9 * to_light[2], rel=1e-5)
    # the specular term at its peak: k_s · I when R = V somewhere near the centre
    assert f.measured["peaks"]["specular"] == pytest.approx(0.5 * 0.9, rel=0.05)


@pytest.mark.gallery
def test_shininess_peak_constant_highlight_narrows(gallery):
    m = fig(gallery, "shininess").measured
    np.testing.assert_allclose(m["peaks"], m["ks"] * m["intensity"], rtol=1e-6)
    np.testing.assert_allclose(m["centres"], m["ks"] * m["intensity"], rtol=1e-6)
    areas = m["half_areas"]
    assert np.all(np.diff(areas) < 0)
    # the analytic half-maximum disc: cos(2θ)^n = 1/2 → projected radius sin θ (unit sphere)
    for n, area in zip(m["shininess"], areas):
        theta = 0.5 * math.acos(0.5 ** (1.0 / n))
        rho = math.sin(theta) / m["pixel"]
        expected = math.pi * rho * rho
        assert abs(area - expected) <= 2 * math.pi * rho + 6, (n, area, expected)
