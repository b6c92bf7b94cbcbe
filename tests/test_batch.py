"""``spectrashade batch`` on real Dask clusters: a scheduler and two workers started here as
separate processes on 127.0.0.1 (``python -m dask scheduler`` / ``python -m dask worker``),
and the default local cluster.

Every row a cluster writes is compared with the same case rendered here, serially, through
``render()``, with CIEDE2000 computed here with colour-science (``colour.delta_E(...,
method="CIE 2000")`` on Lab of XYZ relative to the white diffuser under the case's light).
The workers of the loopback cluster preload tests/batch_slow_worker.py, which makes each case
take 0.25 s longer (results unchanged), so that a worker can be killed, or a study
interrupted, while cases are in flight.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import colour
import numpy as np
import pytest

from conftest import ROOT, SHAPE, cmfs_aligned

DELAY = 0.25
SCENE = """
[render]
width = 8
height = 6
background = 0.02

[camera]
projection = "orthographic"
eye = [0.0, 0.0, 10.0]
height = 1.2

[[light]]
type = "directional"
direction = [-0.4, -0.3, -1.0]
spectrum = "D65"

[material.left]
kd = 0.5
ks = 0.2
ka = 0.0

[material.right]
kd = "colorchecker:cyan"
ka = 0.0

[[object]]
name = "ball"
mesh = "sphere"
params = { radius = 0.45 }
translate = [-0.5, 0.0, 0.0]
material = "left"

[[object]]
name = "card"
mesh = "plane"
params = { size = 0.9 }
rotate = [90.0, 0.0, 0.0]
translate = [0.5, 0.0, 0.0]
material = "right"
shading = "flat"
"""

LIGHTS = ("D65", "FL11", "Philips TL-84")
PATCHES = ("colorchecker:red", "colorchecker:blue sky")
STUDY = f"""
[study]
scenes = ["pair.toml"]

[axes]
mode = ["exact", "spectral"]
samples = [5]

[axes.light]
spectra = {json.dumps(list(LIGHTS))}

[axes.material]
spectra = {json.dumps(list(PATCHES))}
materials = ["left"]
"""
N_CASES = len(LIGHTS) * len(PATCHES) * 2


def _write_study(folder: Path, study: str = STUDY) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "pair.toml").write_text(SCENE)
    path = folder / "study.toml"
    path.write_text(study)
    return path


def _env(**extra) -> dict[str, str]:
    path = os.environ.get("PYTHONPATH", "")
    return dict(os.environ, PYTHONPATH=str(ROOT) + (os.pathsep + path if path else ""),
                NUMBA_NUM_THREADS="1", **extra)


def _csv_rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)


class LoopbackCluster:
    """A scheduler and worker processes on 127.0.0.1, each a process of its own."""

    def __init__(self, folder: Path, workers: int = 2, delay: float = DELAY):
        self.folder = folder
        self.procs: list[subprocess.Popen] = []
        self.workers: list[subprocess.Popen] = []
        self.env = _env(SPECTRASHADE_TEST_TASK_DELAY=str(delay))
        folder.mkdir(parents=True, exist_ok=True)
        self.log = open(folder / "cluster.log", "w")
        file = folder / "scheduler.json"
        self.procs.append(self._start(["scheduler", "--host", "127.0.0.1", "--port", "0",
                                       "--no-dashboard", "--scheduler-file", str(file)]))
        self.address = self._address(file)
        for k in range(workers):
            self.add_worker(f"w{k}")
        self.wait_for(workers)

    def _start(self, args: list[str]) -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-m", "dask", *args], cwd=ROOT, env=self.env,
                                stdout=self.log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)

    def _address(self, file: Path, timeout: float = 60) -> str:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            try:
                return json.loads(file.read_text())["address"]
            except (OSError, ValueError, KeyError):
                assert self.procs[0].poll() is None, "the scheduler exited"
                time.sleep(0.1)
        raise TimeoutError("the scheduler did not start")

    def add_worker(self, name: str) -> subprocess.Popen:
        w = self._start(["worker", self.address, "--name", name, "--nthreads", "1", "--no-nanny",
                         "--no-dashboard", "--local-directory", str(self.folder / name),
                         "--preload", str(ROOT / "tests" / "batch_slow_worker.py")])
        self.procs.append(w)
        self.workers.append(w)
        return w

    def wait_for(self, n: int, timeout: float = 60) -> None:
        from distributed import Client

        with Client(self.address, timeout=timeout) as client:
            client.wait_for_workers(n, timeout=timeout)

    def close(self) -> None:
        for p in reversed(self.procs):
            _stop(p)
        self.log.close()


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    from engine.tools.batch import warm_up

    warm_up()  # fill numba's cache once here, not in every worker at the same time
    c = LoopbackCluster(tmp_path_factory.mktemp("cluster"))
    yield c
    c.close()


def _batch(args: list[str], **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "engine.cli", "batch", *args], cwd=ROOT,
                          env=_env(), capture_output=True, text=True, timeout=180, **kw)


def _popen_batch(args: list[str]) -> subprocess.Popen:
    # SIGINT at its default in the child, whatever this process inherited: a shell starts a
    # background job with SIGINT ignored, and a Python started so keeps ignoring it (the
    # batch then runs to the end through the test's Ctrl-C); set in the child's own Python,
    # not in a preexec_fn, which is unsafe in a process with threads
    start = ("import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
             "sys.argv[0] = 'spectrashade'; runpy.run_module('engine.cli', run_name='__main__')")
    return subprocess.Popen([sys.executable, "-c", start, "batch", *args], cwd=ROOT,
                            env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait_for_rows(path: Path, n: int, proc: subprocess.Popen, timeout: float = 120) -> int:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if path.exists():
            rows = path.read_text().count("\n") - 1
            if rows >= n:
                return rows
        assert proc.poll() is None, f"batch exited early: {proc.communicate()}"
        time.sleep(0.02)
    raise TimeoutError(f"{path}: fewer than {n} rows after {timeout} s")


# ----------------------------------------------------------------------------- serial reference

def _light_sd(name: str) -> colour.SpectralDistribution:
    sd = (colour.SDS_ILLUMINANTS.get(name) or colour.SDS_LIGHT_SOURCES[name]).copy().align(SHAPE)
    return colour.SpectralDistribution(np.maximum(sd.values, 0.0), SHAPE.wavelengths)


def _white(light: str) -> np.ndarray:
    return np.asarray(colour.sd_to_XYZ(colour.sd_ones(SHAPE), cmfs_aligned(), _light_sd(light),
                                       method="Integration", shape=SHAPE)) / 100


def _lab(xyz, white):
    return colour.XYZ_to_Lab(np.asarray(xyz, np.float64) / white[1], colour.XYZ_to_xy(white))


def _serial_case(folder: Path, light: str, patch: str, mode: str) -> dict[str, float]:
    """The case rendered here: the scene with the light and the left material changed."""
    import tomllib

    from engine import render, scene_from_dict

    data = tomllib.loads(SCENE)
    data["light"][0]["spectrum"] = light
    data["material"]["left"]["kd"] = patch
    scene = scene_from_dict(data, base_dir=folder)
    spec = render(scene, mode=mode, samples=5)
    exact = render(scene, mode="exact")
    rgb = render(scene, mode="rgb")
    white = _white(light)
    mask = spec.mask
    de = colour.delta_E(_lab(spec.xyz[mask], white), _lab(rgb.xyz[mask], white), method="CIE 2000")
    dx = colour.delta_E(_lab(spec.xyz[mask], white), _lab(exact.xyz[mask], white), method="CIE 2000")
    out = {"pixels": int(mask.sum()), "samples": spec.sampling.n,
           "de2000_mean": de.mean(), "de2000_p95": np.percentile(de, 95), "de2000_max": de.max(),
           "de2000_exact_mean": dx.mean(), "de2000_exact_p95": np.percentile(dx, 95),
           "de2000_exact_max": dx.max(), "luminance": spec.xyz[mask][:, 1].astype(float).mean(),
           "luminance_rgb": rgb.xyz[mask][:, 1].astype(float).mean()}
    ids = spec.object_id[mask]
    for k in range(2):
        sel = ids == k
        out |= {f"object{k}_pixels": int(sel.sum()), f"object{k}_de2000_mean": de[sel].mean(),
                f"object{k}_de2000_max": de[sel].max(), f"object{k}_de2000_exact_mean": dx[sel].mean(),
                f"object{k}_de2000_exact_max": dx[sel].max(),
                f"object{k}_luminance": spec.xyz[mask][sel, 1].astype(float).mean()}
    return out


def _post_mortem(row: dict[str, str], folder: Path) -> str:
    """What a mismatched cluster row tells on a second look: the case run again, in a fresh
    process with this session's caches (the same answer as the cluster's points at the
    shared numba or colour-table cache, the serial one at the worker's own history), and
    copies of both caches next to the test's files for a later look (the session's
    colour-table folder is deleted when the session ends)."""
    import shutil

    from engine.kernels import kernel

    keep = folder.parent / "post-mortem"
    tables = os.environ.get("SPECTRASHADE_CACHE_DIR")
    if tables and Path(tables).is_dir():
        shutil.copytree(tables, keep / "colour-tables", dirs_exist_ok=True)
    kernels = Path(kernel("shading.shade_pixel_rows")._cache._cache_path)
    (keep / "numba").mkdir(parents=True, exist_ok=True)
    for f in kernels.glob("*.nb[ic]"):
        shutil.copy2(f, keep / "numba" / f.name)
    code = ("import sys\nfrom engine.tools.study import load_study\nfrom engine.tools import batch\n"
            "study = load_study(sys.argv[1])\n"
            "case = next(c for c in study.cases if c.case_id == sys.argv[2])\n"
            "r = batch.run_case(study.scenes[case.scene], study.task(case))\n"
            "print(r['de2000_mean'], r['luminance'], r['luminance_rgb'])")
    again = subprocess.run([sys.executable, "-c", code, str(folder / "study.toml"), row["case_id"]],
                           cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=300)
    return (f"\ncluster row: de2000_mean {row['de2000_mean']}, luminance {row['luminance']}, "
            f"luminance_rgb {row['luminance_rgb']}, worker {row['worker']}, case {row['case']}; "
            f"the case again in a fresh process: {again.stdout.strip() or again.stderr[-500:]}; "
            f"caches copied to {keep}")


def _assert_rows_match_serial(rows: list[dict[str, str]], folder: Path) -> None:
    expected = {(l, p, m) for l in LIGHTS for p in PATCHES for m in ("exact", "spectral")}
    assert {(r["light"], r["material"], r["mode"]) for r in rows} == expected
    for r in rows:
        ref = _serial_case(folder, r["light"], r["material"], r["mode"])
        assert r["width"] == "8" and r["height"] == "6"
        assert r["object0_name"] == "ball" and r["object1_name"] == "card"
        for key, value in ref.items():
            assert key in r, key
            if isinstance(value, int):
                assert int(r[key]) == value, (key, r)
            elif not np.isclose(float(r[key]), value, rtol=1e-9, atol=1e-9):
                # an intermittent mismatch, seen in 2 of 7 fresh-clone suites on 2026-12-17
                # and never alone: the message carries what a second look finds
                np.testing.assert_allclose(
                    float(r[key]), value, rtol=1e-9, atol=1e-9,
                    err_msg=f"{key} of {r['light']}, {r['material']}, {r['mode']}; serial "
                            f"luminance_rgb {ref['luminance_rgb']}" + _post_mortem(r, folder))
        if r["mode"] == "exact":
            assert float(r["de2000_exact_max"]) == 0.0


# ----------------------------------------------------------------------------- tests

def test_loopback_cluster_rows_equal_serial_renders(cluster, tmp_path):
    study = _write_study(tmp_path / "in")
    out = tmp_path / "out"
    r = _batch([str(study), "-o", str(out), "--scheduler", cluster.address, "--workers", "2", "-q"])
    assert r.returncode == 0, r.stderr
    assert r.stdout == ""
    rows = _csv_rows(out / "results.csv")
    assert len(rows) == N_CASES and len({r["case_id"] for r in rows}) == N_CASES
    # both workers of the cluster ran cases
    assert len({r["worker"] for r in rows}) == 2
    _assert_rows_match_serial(rows, tmp_path / "in")
    # the Parquet table holds the same values, typed
    import pyarrow.parquet as pq

    table = pq.read_table(out / "results.parquet").to_pylist()
    assert [t["case"] for t in table] == list(range(N_CASES))
    assert {t["case_id"] for t in table} == {r["case_id"] for r in rows}
    by_id = {r["case_id"]: r for r in rows}
    for t in table:
        assert t["de2000_max"] == float(by_id[t["case_id"]]["de2000_max"])
        assert t["samples"] == int(by_id[t["case_id"]]["samples"])
    assert (out / "heatmap.png").stat().st_size > 0
    ranking = _csv_rows(out / "ranking.csv")
    # rows of the heatmap: the lights, ranked by the mean over the two objects' mean ΔE
    assert [r["light"] for r in ranking] == sorted(
        LIGHTS, key=lambda l: -np.mean([np.mean([float(r[f"object{k}_de2000_mean"]) for r in rows
                                                  if r["light"] == l]) for k in range(2)]))


def _base_scene_holders(address: str) -> list[str]:
    """The names of the workers holding a base scene of the running study."""
    from distributed import Client

    def holders(dask_scheduler):
        return sorted({ws.name for key, ts in dask_scheduler.tasks.items()
                       if str(key).startswith("spectrashade-scene-") for ws in ts.who_has})

    with Client(address, timeout=30) as client:
        return client.run_on_scheduler(holders)


def test_a_lost_worker_loses_no_case(tmp_path):
    """Every worker holding the base scene is killed mid-study (with scattered scenes, which
    Dask's memory manager may leave on one worker, the cases left failed, "cancelled:
    already forgotten"); a new worker joins if none is left. Every case still completes."""
    from engine.tools.batch import warm_up

    warm_up()
    c = LoopbackCluster(tmp_path / "cluster", workers=2)
    try:
        study = _write_study(tmp_path / "in")
        out = tmp_path / "out"
        proc = _popen_batch([str(study), "-o", str(out), "--scheduler", c.address, "--workers", "2"])
        try:
            _wait_for_rows(out / "results.csv", 1, proc)
            names = _base_scene_holders(c.address)
            assert names and set(names) <= {"w0", "w1"}
            for name in names:
                w = c.workers[int(name[1:])]
                w.kill()  # SIGKILL: no goodbye to the scheduler
                w.wait(10)
            if len(names) == 2:
                c.add_worker("w2")
            stdout, stderr = proc.communicate(timeout=180)
        finally:
            _stop(proc)
        assert proc.returncode == 0, stderr
        rows = _csv_rows(out / "results.csv")
        ids = [r["case_id"] for r in rows]
        assert len(ids) == N_CASES and len(set(ids)) == N_CASES
        assert sorted(int(r["case"]) for r in rows) == list(range(N_CASES))
        assert f"ran {N_CASES} on 2 worker(s)" in stdout and "0 failed" in stdout
        # the survivor finished the study
        survivor = {r["worker"] for r in rows[-2:]}
        assert len(survivor) == 1
        _assert_rows_match_serial(rows, tmp_path / "in")
    finally:
        c.close()


def test_interrupted_study_resumes_with_the_missing_cases_only(cluster, tmp_path, capsys):
    from engine.cli import main

    study = _write_study(tmp_path / "in")
    out = tmp_path / "out"
    args = [str(study), "-o", str(out), "--scheduler", cluster.address]
    proc = _popen_batch(args)
    try:
        _wait_for_rows(out / "results.csv", 2, proc)
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=60)
    finally:
        _stop(proc)
    assert proc.returncode == 130, stderr
    assert "--resume" in stderr
    first = (out / "results.csv").read_text()
    done = first.count("\n") - 1
    assert 2 <= done < N_CASES
    assert not (out / "results.parquet").exists()

    # without --resume: the folder is not overwritten (checked before any cluster is reached)
    capsys.readouterr()
    assert main(["batch", *args]) == 2
    assert "pass --resume" in capsys.readouterr().err
    assert (out / "results.csv").read_text() == first

    resumed = _batch(args + ["--resume"])
    assert resumed.returncode == 0, resumed.stderr
    assert f"ran {N_CASES - done} " in resumed.stdout
    assert f"skipped {done} already complete" in resumed.stdout
    final = (out / "results.csv").read_text()
    assert final.startswith(first)  # the first run's rows are kept as they were
    rows = _csv_rows(out / "results.csv")
    assert len(rows) == N_CASES and len({r["case_id"] for r in rows}) == N_CASES
    # every case ran once: a case's row is written by the run that ran it
    assert (out / "results.parquet").exists()

    # nothing left to run: no cluster is needed, the table stays as it is
    assert main(["batch", *args[:3], "--scheduler", "tcp://127.0.0.1:9", "--resume"]) == 0
    said = capsys.readouterr()
    assert "ran 0 on 0 worker(s)" in said.out and f"skipped {N_CASES} already complete" in said.out
    assert (out / "results.csv").read_text() == final


def test_local_cluster_keeps_images_and_is_quiet(tmp_path):
    study = _write_study(tmp_path / "in", STUDY.replace(
        'scenes = ["pair.toml"]', 'scenes = ["pair.toml"]\nkeep = ["images", "exr"]').replace(
        'mode = ["exact", "spectral"]', 'mode = ["exact"]').replace('samples = [5]\n', "").replace(
        json.dumps(list(LIGHTS)), '["D65", "LPS"]'))
    out = tmp_path / "out"
    r = _batch([str(study), "-o", str(out), "--workers", "1", "-q"])
    assert r.returncode == 0, r.stderr
    assert r.stdout == "" and r.stderr == ""
    rows = _csv_rows(out / "results.csv")
    assert len(rows) == 4 and {r["mode"] for r in rows} == {"exact"}
    from engine import render, scene_from_dict
    from engine.output.exr import read_exr
    import tomllib

    for row in rows:
        folder = out / "cases" / f"{int(row['case']):05d}-{row['case_id']}"
        assert sorted(p.name for p in folder.iterdir()) == ["rgb.exr", "rgb.png", "spectral.exr",
                                                           "spectral.png"]
        data = tomllib.loads(SCENE)
        data["light"][0]["spectrum"] = row["light"]
        data["material"]["left"]["kd"] = row["material"]
        expected = render(scene_from_dict(data), mode="exact").rgb
        channels, _ = read_exr(folder / "spectral.exr")
        got = np.stack([channels[c] for c in "RGB"], axis=-1)
        np.testing.assert_array_equal(got, expected)
    names = {p.name for p in out.iterdir()}
    assert {"results.csv", "results.parquet", "heatmap.png", "ranking.csv", "study.json"} <= names
    assert "failures.csv" not in names


def test_batch_keeps_dask_out_of_the_engine_import():
    code = ("import sys, engine, engine.cli, engine.tools.study\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed', 'pyarrow')))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=_env(), capture_output=True,
                         text=True, check=True).stdout.strip()
    assert out == "[]"


def test_a_failing_case_is_reported_and_run_again_on_resume(cluster, tmp_path):
    # a 0.1 nm line at 589.3 nm falls between the midpoint samples of N = 3 (450, 550, 650 nm):
    # that light's case cannot be rendered; the D65 case can
    study = _write_study(tmp_path / "in", """
[study]
scenes = ["pair.toml"]
[axes]
samples = [3]
placement = ["midpoint"]
[axes.light]
spectra = [{ line = 589.3, width = 0.1 }, "D65"]
""")
    out = tmp_path / "out"
    args = [str(study), "-o", str(out), "--scheduler", cluster.address]
    r = _batch(args)
    assert r.returncode == 1, r.stderr
    assert "1 case(s) failed" in r.stderr and "failures.csv" in r.stderr
    rows = _csv_rows(out / "results.csv")
    assert [row["light"] for row in rows] == ["D65"]
    failed = _csv_rows(out / "failures.csv")
    assert len(failed) == 1 and failed[0]["light"].startswith("line:589.3nm")
    assert "luminance" in failed[0]["error"] and "line:589.3nm" in failed[0]["error"]
    again = _batch(args + ["--resume"])
    assert again.returncode == 1 and "skipped 1 already complete" in again.stdout
    assert len(_csv_rows(out / "failures.csv")) == 1  # a fresh list: the case failed once more
    assert len(_csv_rows(out / "results.csv")) == 1


def test_an_unreachable_scheduler_is_bad_input(tmp_path):
    from engine import SceneError
    from engine.tools.batch import run_batch
    from engine.tools.study import load_study

    study = load_study(_write_study(tmp_path / "in"))
    with pytest.raises(SceneError, match="cannot reach tcp://127.0.0.1:9"):
        run_batch(study, tmp_path / "out", scheduler="tcp://127.0.0.1:9", stream=None, timeout=0.5)
