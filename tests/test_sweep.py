"""``engine.tools.sweep``: rows, statistics against an independent ΔE computation, the Pareto
front, recommendations and the files it writes; the ``sweep`` command."""

from __future__ import annotations

import csv

import colour
import numpy as np
import pytest

from conftest import SCENES, colorchecker_board
from engine import render
from engine.errors import SceneError
from engine.cli import main
from engine.tools.sweep import (TARGETS, XYZ_NOTE, SweepResult, SweepRow, Timing, correct_drift,
                                 pareto_front, recommend, sweep, sweep_figure, tie_groups, tied)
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
    # Pareto rows are not beaten by a row of another tie group that is faster with no more
    # error, nor by one of their own group with less error; the front is on the buffer time
    for r in result.rows:
        assert (r.spectrum is not None) == (r.mode == "spectral") == (r.per_pixel is not None)
        if r.pareto:
            assert not any((o.tie != r.tie and o.front_timing.median < r.front_timing.median
                            and o.mean <= r.mean) or (o.tie == r.tie and o.mean < r.mean)
                           for o in result.rows if o.mode == "spectral" and o is not r)
    groups = {}
    for r in result.rows:
        if r.mode == "spectral":
            groups.setdefault(r.tie, []).append(r)
    for members in groups.values():  # every group has its lowest error on the front, or is beaten
        best = min(members, key=lambda m: m.mean)
        assert all(not m.pareto for m in members if m.mean > best.mean)
    assert len(by["box N=16"].xyz.times) == 1
    # the N-dependent times are the measured ones scaled by the XYZ-only median over the
    # same round's XYZ-only time
    reference = float(np.median([t for r in result.rows if r.mode == "spectral" for t in r.xyz.times]))
    assert result.reference_ms == pytest.approx(reference, rel=1e-12)
    for r in result.rows:
        if r.mode == "spectral":
            for got, measured in ((r.per_pixel, r.per_pixel_measured), (r.spectrum, r.spectrum_measured)):
                want = np.asarray(measured.times) * reference / np.asarray(r.xyz.times)
                assert np.allclose(got.times, want, rtol=1e-12)
        else:
            assert r.per_pixel_measured is None and r.spectrum_measured is None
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
    md = files["sweep.md"].read_text()
    assert "| box | 16 |" in md and XYZ_NOTE in md
    assert float(table[2]["time_spectrum_ms"]) == pytest.approx(by["box N=16"].spectrum.median, abs=1e-3)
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


def _row(label_n, mean, per_pixel, spectrum=None, mode="spectral", placement="box"):
    t = Timing((10.0, 10.0, 10.0))
    return SweepRow(mode, placement, label_n, t, None if per_pixel is None else Timing(per_pixel),
                    None if spectrum is None else Timing(spectrum), mean, mean, mean, mean)


def _notch(times):
    """median ± 1.58 · IQR / √n with numpy's percentiles (McGill, Tukey and Larsen 1978)."""
    t = np.asarray(times, dtype=float)
    q1, med, q3 = np.percentile(t, [25, 50, 75])
    half = 1.58 * (q3 - q1) / np.sqrt(t.size)
    return med - half, med + half


def test_timing_quartiles_and_notch_match_numpy():
    rng = np.random.default_rng(7)
    for n in (1, 2, 3, 5, 9, 20):
        times = tuple(float(x) for x in rng.gamma(4.0, 25.0, size=n))
        t = Timing(times)
        assert t.quartiles == pytest.approx(tuple(np.percentile(times, [25, 75])), rel=1e-12)
        assert t.notch == pytest.approx(_notch(times), rel=1e-12)
        assert t.median == pytest.approx(float(np.median(times)), rel=1e-12)


def test_ties_on_synthetic_timings():
    # five repeats each: quartiles 102, 106 and 110, 114: notches 104 ± 2.83 and 112 ± 2.83
    a = Timing((100.0, 102.0, 104.0, 106.0, 108.0))
    b = Timing((108.0, 110.0, 112.0, 114.0, 116.0))
    assert _notch(a.times) == pytest.approx((104 - 1.58 * 4 / 5 ** 0.5, 104 + 1.58 * 4 / 5 ** 0.5))
    # 106.83 + 0.05·104 = 112.0 ≥ 109.17 − 0.05·112 = 103.6: tied, both ways
    assert tied(a, b) and tied(b, a)
    # without the 5 % widening they are apart: 106.83 < 109.17
    assert not tied(a, b, noise=0.0)
    # one slow repeat (a page-fault storm) moves the max, not the notch: still apart from c
    c = Timing((150.0, 151.0, 152.0, 153.0, 154.0))
    slow = Timing((100.0, 102.0, 104.0, 106.0, 400.0))
    assert not tied(a, c) and not tied(slow, c)
    assert slow.high >= c.low  # a min–max rule would have tied them
    # equal times: ties exactly where 5 % of the medians covers the gap
    d, e = Timing((126.0,) * 5), Timing((112.0,) * 5)
    assert not tied(e, d) and tied(e, d, noise=0.06)  # 112 + 6.72 ≥ 126 − 7.56
    # fastest first: a leads {a, b}; f ties b but not a, so it leads a group of its own
    f = Timing((120.0, 121.0, 122.0, 123.0, 124.0))
    assert tied(b, f) and not tied(a, f)
    assert tie_groups([c, f, a, b, Timing((500.0,))]) == [0, 1, 2, 2, 3]
    # a chain of small steps (each tied with the next) does not join the ends
    chain = [Timing(tuple(m + k for k in (-2.0, -1.0, 0.0, 1.0, 2.0))) for m in range(100, 160, 8)]
    assert all(tied(x, y) for x, y in zip(chain, chain[1:]))
    groups = tie_groups(chain)
    assert groups[0] != groups[-1]
    for g in set(groups):
        members = [t for t, k in zip(chain, groups) if k == g]
        assert all(tied(members[0], m) for m in members)
    assert tie_groups([]) == []


def test_drift_correction_takes_out_a_machine_twice_as_slow():
    # the same setting timed while the machine ran at full speed and at half speed: the
    # XYZ-only control doubles with the N-dependent time, and the correction makes them equal
    fast = SweepRow("spectral", "box", 8, Timing((10.0, 10.0, 11.0)), Timing((15.0, 15.0, 16.5)),
                    Timing((18.0, 18.0, 19.8)), 1.0, 1.0, 1.0, 1.0)
    slow = SweepRow("spectral", "box", 16, Timing((20.0, 20.0, 22.0)), Timing((30.0, 30.0, 33.0)),
                    Timing((36.0, 36.0, 39.6)), 0.5, 0.5, 0.5, 0.5)
    rgb = _row(3, 3.0, None, mode="rgb", placement="rgb")
    assert not tied(fast.per_pixel, slow.per_pixel)
    reference = correct_drift([fast, slow, rgb])
    assert reference == pytest.approx(15.5)  # median of 10, 10, 11, 20, 20, 22
    for r in (fast, slow):
        assert r.per_pixel.times == pytest.approx((23.25, 23.25, 23.25))  # 1.5 × 15.5
        assert r.spectrum.times == pytest.approx((27.9, 27.9, 27.9))  # 1.8 × 15.5
    assert tied(fast.per_pixel, slow.per_pixel) and tied(fast.spectrum, slow.spectrum)
    assert slow.per_pixel_measured.times == (30.0, 30.0, 33.0)
    assert rgb.per_pixel is None and rgb.per_pixel_measured is None
    # a second call leaves corrected rows as they are
    assert correct_drift([fast, slow, rgb]) == pytest.approx(15.5)
    assert fast.per_pixel.times == pytest.approx((23.25, 23.25, 23.25))
    assert correct_drift([rgb]) is None


def test_pareto_front_counts_ties_as_equal_time():
    rows = [_row(3, 8.0, (50.0, 51.0, 52.0)),     # fastest, worst
            _row(8, 2.0, (51.0, 53.0, 54.0)),     # tied with N = 3 in time and better: beats it
            _row(16, 1.0, (70.0, 71.0, 72.0)),    # slower beyond noise and better: on the front
            _row(31, 1.0, (90.0, 95.0, 99.0)),    # slower, no better: beaten by N = 16
            _row(61, 0.2, (90.0, 91.0, 92.0), spectrum=(200.0, 201.0, 202.0)),  # front on buffer time
            _row(3, 3.0, None, mode="rgb", placement="rgb")]
    pareto_front(rows)
    assert [r.pareto for r in rows] == [False, True, True, False, True, False]
    assert rows[0].tie == rows[1].tie != rows[2].tie
    assert rows[5].tie == -1  # no N-dependent time: in no tie group
    # with the old rule (strict dominance on medians) N = 3 would be on the front: 51 < 53
    assert rows[0].per_pixel.median < rows[1].per_pixel.median
    # ties are the groups: b ties both a (its group's fastest) and f (a group of its own,
    # since f does not tie a); f's lower error does not take b off the front, as f is slower
    a = _row(4, 5.0, (100.0, 102.0, 104.0, 106.0, 108.0))
    b = _row(10, 1.0, (108.0, 110.0, 112.0, 114.0, 116.0))
    f = _row(16, 0.5, (120.0, 121.0, 122.0, 123.0, 124.0))
    pareto_front([a, b, f])
    assert tied(b.per_pixel, f.per_pixel) and a.tie == b.tie != f.tie
    assert [r.pareto for r in (a, b, f)] == [False, True, True]


def test_sweep_figure_labels_targets_ties_and_the_xyz_note():
    rows = [_row(3, 8.0, (50.0, 51.0, 52.0), spectrum=(60.0, 61.0, 62.0)),
            _row(8, 2.0, (51.0, 53.0, 54.0), spectrum=(61.0, 62.0, 63.0)),
            _row(31, 0.3, (80.0, 81.0, 82.0), spectrum=(120.0, 121.0, 122.0)),
            _row(3, 3.0, None, mode="rgb", placement="rgb")]
    pareto_front(rows)
    result = SweepResult(rows, 10.0, np.ones(3), 100, {t: recommend(rows, t) for t in TARGETS})
    fig = sweep_figure(result, "synthetic")
    ax_t, ax_n = fig.axes
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    for target in TARGETS:
        assert texts.count(f"target: mean ΔE2000 ≤ {target:g}") == 2  # both panels
    assert "smallest N for ≤ 1 and ≤ 0.5" in texts  # N = 31 meets both
    legend = [t.get_text() for t in ax_t.get_legend().get_texts()]
    assert "tie: times equal within noise" in legend
    assert "XYZ only, every N: 10–10 ms" in legend
    assert "box, + spectral buffer" in legend and "box, per-pixel N, no buffer" in legend
    note = " ".join(t.get_text() for t in fig.texts).replace("\n", " ")
    assert XYZ_NOTE in note
    assert "render time that grows with N" in ax_t.get_xlabel() and ax_n.get_xlabel() == "N (samples)"
    # the time panel plots the N-dependent times, never the XYZ-only ones (10 ms)
    data = [line for line in ax_t.lines if line.get_label() != "rgb mode (3 channels)"
            and list(line.get_xdata()) != [0, 1]]  # not the rgb point, not the target lines
    xs = {float(x) for line in data for x in line.get_xdata()}
    assert 10.0 not in xs and {61.0, 62.0, 121.0, 51.0, 53.0, 81.0} <= xs


def test_per_pixel_samples_path_gives_the_contracted_image():
    scene = colorchecker_board("FL11", width=40, height=30)
    for kw in ({"samples": 16, "placement": "box"}, {"mode": "exact"}):
        contracted = render(scene, **kw)
        per_pixel = render(scene, per_pixel_samples=True, **kw)
        assert per_pixel.spectrum is None
        np.testing.assert_allclose(per_pixel.xyz, contracted.xyz, rtol=2e-6, atol=1e-9)
    with pytest.raises(SceneError, match="per_pixel_samples needs spectral or exact mode"):
        render(scene, mode="rgb", per_pixel_samples=True)
