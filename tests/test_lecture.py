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


BAD_CLI = [  # (arguments after "lecture", with {d} the test folder; what stderr must say)
    ([], ["lecture: -o DIR is required"]),
    (["-o", "{d}/missing/g"], ["-o: output folder '{d}/missing/g'",
                               "its parent folder '{d}/missing' does not exist"]),
    (["-o", "{d}/file"], ["-o: output folder '{d}/file' exists and is not a folder"]),
    (["-o", "{d}/g", "--only", "nope"], ["--only: unknown figure 'nope'", "the figures are log-ramp"]),
    (["-o", "{d}/g", "--only", ","], ["--only: no figure named"]),
    (["-o", "{d}/g", "--size", "8"], ["--size: expected at least 16 pixels a panel, got 8"]),
    (["-o", "{d}/g", "--size", "0"], ["--size", "expected a whole number >= 1, got 0"]),
]


@pytest.mark.parametrize("args, expect", BAD_CLI, ids=[" ".join(a) or "no -o" for a, _ in BAD_CLI])
def test_cli_bad_input_exit_2_one_message(tmp_path, capsys, args, expect):
    (tmp_path / "file").write_text("x")
    try:
        code = main(["lecture", *(a.format(d=tmp_path) for a in args)])
    except SystemExit as exc:  # argparse's own errors
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err
    assert len(re.findall(r"^spectrashade( \w+)?: error: ", err, flags=re.M)) == 1, err
    for want in expect:
        assert want.format(d=tmp_path) in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]  # nothing created


def test_cli_list_and_only(tmp_path, capsys):
    assert main(["lecture", "--list"]) == 0
    listed = capsys.readouterr().out.split()
    assert all(s.slug in listed for s in FIGURES)
    assert main(["lecture", "-o", str(tmp_path / "g"), "--only", "terms", "--size", "24"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("terms ") and " s " in lines[0] and len(lines) == 2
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
        assert im.width <= 3 * 300 + 4 * 6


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


def _hsi_encoded(h, s, i):
    """Gonzalez & Woods' HSI → R'G'B' (written here again, independently of spectra.sources)."""
    h = h % 360.0
    k, hh = divmod(h, 120.0)
    lo = i * (1 - s)
    hi = i * (1 + s * math.cos(math.radians(hh)) / math.cos(math.radians(60 - hh)))
    mid = 3 * i - lo - hi
    return np.roll([hi, mid, lo], int(k))


@pytest.mark.gallery
def test_hue_patches_reproduce_the_asked_colours(gallery):
    import colour

    from engine.tools.lecture import HUE_ROWS, patch_means

    f = fig(gallery, "hue")
    result = f.data["result"]
    triples = [(model, t) for model, _, row in HUE_ROWS for t in row]
    want = []
    for model, (h, s, v) in triples:
        if model == "hsv":
            want.append(colour.HSV_to_RGB([h / 360, s, v]))
        elif model == "hsl":
            want.append(colour.HSL_to_RGB([h / 360, s, v]))
        else:
            want.append(_hsi_encoded(h, s, v))
    rgb = np.clip(patch_means(result, len(triples)), 0, 1)
    got = colour.cctf_encoding(rgb, function="sRGB")
    np.testing.assert_allclose(got, np.array(want), atol=0.012)
    e = f.measured["errors"]
    assert e["hue"] < 2.0 and max(e["saturation"], e["lightness"], e["intensity"]) < 0.012


def _sphere_normals(n_px, view):
    """Analytic unit-sphere normals under the pixel centres of the front orthographic camera;
    NaN outside the disc."""
    c = (2.0 * (np.arange(n_px) + 0.5) / n_px - 1.0) * view / 2
    x, y = np.meshgrid(c, -c, indexing="xy")
    with np.errstate(invalid="ignore"):
        z = np.sqrt(1.0 - x * x - y * y)
    return np.stack([x, y, z], axis=-1)


@pytest.mark.gallery
def test_phong_and_blinn_lobes_against_numpy(gallery):
    f = fig(gallery, "phong-blinn")
    m = f.measured
    L = -np.asarray(m["light_direction"], dtype=float)
    L /= np.linalg.norm(L)
    V = np.array([0.0, 0.0, 1.0])
    H = (L + V) / np.linalg.norm(L + V)
    N = _sphere_normals(SIZE | 1, m["view"])
    nl = N @ L
    R = 2 * N * nl[..., None] - L
    inner = np.hypot(N[..., 0], N[..., 1]) < 0.9  # away from the silhouette's partial pixels
    for (model, n), res, area in zip(m["cases"], f.data["results"], m["half_areas"]):
        lobe = np.maximum(R @ V if model == "phong" else N @ H, 0.0) ** n
        want = m["ks"] * m["intensity"] * np.where(nl > 0, lobe, 0.0)
        got = res.terms["specular"].xyz[..., 1]
        err = np.abs(got - want)[inner]
        assert err.max() < 0.05 * m["ks"] * m["intensity"], (model, n, err.max())
        assert abs(area - np.count_nonzero(want >= 0.5 * np.nanmax(want))) <= 0.35 * area + 4
    phong, blinn, blinn4 = m["half_areas"]
    assert blinn > 2 * phong  # equal n: Blinn's highlight is wider
    assert abs(blinn4 - phong) <= 0.3 * phong  # n_Blinn = 4 n_Phong: about the same


@pytest.mark.gallery
def test_lights_add_and_each_follows_the_equation(gallery):
    f = fig(gallery, "lights")
    result, s = f.data["result"], f.data["scene"]
    t = result.terms
    total = sum(np.asarray(v.xyz, dtype=np.float64) for v in t.values())
    np.testing.assert_allclose(total, result.xyz, rtol=0,
                               atol=(len(t) + 1) * 6e-8 * float(np.abs(result.xyz).max()))
    c = (SIZE | 1) // 2
    for light in s.lights:  # centre pixel: N = V = (0, 0, 1)
        L = -np.asarray(light.direction) / np.linalg.norm(light.direction)
        nl = L[2]
        rv = 2 * nl * nl - 1
        want = light.intensity * (0.8 * max(nl, 0) + 0.3 * max(rv, 0) ** 40)
        assert t[f"light.{light.name}"].xyz[c, c, 1] == pytest.approx(want, rel=1e-5), light.name


@pytest.mark.gallery
def test_attenuation_against_numpy(gallery):
    from conftest import top_ground_points

    f = fig(gallery, "attenuation")
    m = f.measured
    n = SIZE | 1
    p = top_ground_points(m["view"], n, n)
    light = np.array([0.0, m["height"], 0.0])
    d = np.linalg.norm(p - light, axis=-1)
    for (c1, c2, c3), res, fd in zip(m["coefficients"], f.data["results"], m["f"]):
        att = np.minimum(1.0 / (c1 + c2 * d + c3 * d * d), 1.0)
        want = m["kd"] * att * m["height"] / d
        np.testing.assert_allclose(res.xyz[..., 1], want, rtol=2e-5, atol=1e-7)
        assert fd == pytest.approx(min(1.0 / (c1 + c2 * m["d"] + c3 * m["d"] ** 2), 1.0), rel=1e-5)
    assert m["f_centre"][3] == pytest.approx(1.0, rel=1e-5)  # 1/(0.2 + 0.3 + 0.1) > 1: clamped


@pytest.mark.gallery
def test_three_samples_against_n_under_fl11(gallery):
    import colour

    from conftest import colorchecker_reference, white_xyz
    from engine.tools.lecture import SAMPLES, patch_means

    f = fig(gallery, "samples")
    ref = colorchecker_reference("FL11")  # colour-science, 1 nm
    runs = f.data["results"]
    k = len(f.measured["patches"])
    np.testing.assert_allclose(patch_means(runs["exact"], k, "xyz"), ref, atol=2e-6)
    white = white_xyz("FL11")
    lab = lambda xyz: colour.XYZ_to_Lab(xyz / white[1], colour.XYZ_to_xy(white))
    for key in ("3", str(SAMPLES)):
        de = colour.delta_E(lab(patch_means(runs[key], k, "xyz")), lab(ref), method="CIE 2000")
        np.testing.assert_allclose(f.measured["delta_e"][key], de, atol=1e-3)
    assert f.measured["delta_e"]["3"].mean() > 5 * f.measured["delta_e"][str(SAMPLES)].mean()


@pytest.mark.gallery
def test_flat_gouraud_phong(gallery):
    import trimesh

    f = fig(gallery, "shading")
    m = f.measured
    ico = trimesh.creation.icosphere(subdivisions=2)
    front = int(np.count_nonzero(ico.face_normals[:, 2] > 0))
    # flat: one colour per face, so no more colours than faces turned to the viewer
    assert 0.5 * front <= m["flat_colours"] <= front
    peak = m["ks"] * m["intensity"]
    # flat: the highlight's face is evaluated at its centroid with its normal, where R = V
    assert m["peaks"]["flat"] == pytest.approx(peak, rel=1e-6)
    assert 0.9 * peak <= m["peaks"]["phong"] <= peak * (1 + 1e-6)
    # Gouraud: interpolated vertex values, none of which sees the highlight: at most the
    # largest vertex value (numpy, at the icosphere's vertex normals)
    c = np.asarray(m["highlight_normal"])
    V = np.array([0.0, 0.0, 1.0])
    L = 2 * c * (c @ V) - V
    N = ico.vertex_normals
    R = 2 * N * (N @ L)[:, None] - L
    vertex = peak * np.maximum(R @ V, 0) ** 40 * (N @ L > 0)
    assert m["peaks"]["gouraud"] <= 1.02 * vertex.max()
    assert m["peaks"]["gouraud"] < 0.5 * peak


# ------------------------------------------------ the generic problems of interpolated shading
# (the engine-level claims are checked independently in tests/test_interpolation.py)

def test_silhouette_figure(gallery):
    rows = fig(gallery, "silhouette").measured["rows"]
    assert all(r["same_mask"] for r in rows)
    coarse, fine = rows
    assert coarse["faces"] == 80 and fine["faces"] == 1280
    assert coarse["pixels_off_disc"] > 4 * fine["pixels_off_disc"]
    # the 80-triangle silhouette's edges subtend at most ~32°: a sagitta of 1 − cos(16°) = 0.04
    # of the radius, 0.8 px at 49 px for a 2.4-unit view; pixel steps add one
    assert coarse["max_gap_px"] < 0.04 * 49 / 2.4 * 1.0 + 1.5


def test_affine_figure(gallery):
    m = fig(gallery, "affine").measured
    assert m["max_dY"] > 0.05 and 0 < m["mean_dY"] < m["max_dY"]
    assert m["texel_changed"] > 0.1  # tests/test_interpolation.py checks the texels one by one


def test_scanline_figure(gallery):
    rows = {r["angle"]: r for r in fig(gallery, "scanline").measured["rows"]}
    assert max(r["barycentric_max_dY"] for r in rows.values()) < 1e-6
    assert rows[0]["scanline_max_dY"] < 1e-6 and rows[90]["scanline_max_dY"] < 1e-6
    assert rows[45]["scanline_max_dY"] == max(r["scanline_max_dY"] for r in rows.values())
    for a in (15, 30):
        assert rows[a]["scanline_max_dY"] == pytest.approx(rows[90 - a]["scanline_max_dY"], rel=1e-6)


def test_t_junction_figure(gallery):
    m = fig(gallery, "t-junction").measured
    # Gouraud values by hand: M right under the light (d = 1): 1; P and Q: N·L = 1/√2, f = 1/2
    assert m["vertex jump |Y_M - (Y_P+Y_Q)/2|"] == pytest.approx(1 - 1 / (2 * math.sqrt(2)))
    assert abs(m["T-junction dY at M"] - (1 - 1 / (2 * math.sqrt(2)))) < 0.1
    assert m["fixed dY at M"] < 0.05
    assert m["T-junction crack pixels (offset -1e-09)"] == m["row pixels"] == 49
    assert m["T-junction crack pixels (offset 0)"] == 0 == m["fixed crack pixels (offset -1e-09)"]


def test_corrugated_figure(gallery):
    m = fig(gallery, "corrugated").measured
    for normals in ("average", "angle", "surface"):
        assert m[f"{normals}: max normal angle from +y (deg)"] < 1e-6
        assert m[f"{normals}: Y spread"] < 1e-6
    assert m["flat: Y spread"] > 0.5 and m["surface, segments 8: Y spread"] > 0.5
    # with 8 segments the steepest surface normal is atan(2πA/P) = atan(0.4π) = 51.5°
    assert m["surface, segments 8: max normal angle from +y (deg)"] == pytest.approx(
        math.degrees(math.atan(0.4 * math.pi)), abs=1e-6)
