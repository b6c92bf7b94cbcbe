"""``spectrashade batch``: a study of many cases on Dask's distributed scheduler.

A study (:mod:`engine.tools.study`) is a list of cases; each case is one task,
:func:`run_case`: a pure function of its base scene and a small :class:`CaseTask` (spectra as
values, settings), which renders the case's spectral side (spectral or exact mode), RGB mode
and exact mode, and returns statistics (and, when the study keeps them, the images' arrays).
Nothing in a task touches a file: workers may be other machines.

The tasks run on a ``dask.distributed`` cluster: a local one of N worker processes
(``LocalCluster``, one thread each) by default, or the scheduler at ``--scheduler ADDRESS``.
The base scenes are tasks of their own (:func:`base_scene`), fetched once by each worker that
needs them and computed again if the workers holding them are lost; the kernels are
loaded on every worker from numba's on-disk cache before the first case (the cache is filled
here first when it is cold, so that workers do not all compile at once). A worker that is
lost takes its tasks with it and the scheduler runs them on another worker
(``distributed.scheduler.allowed-failures`` times at most).

This process (the client) writes everything, as each case completes (``as_completed``):
the case's images, atomically, then its row, appended to ``results.csv``
(:mod:`engine.tools.batch_table`). A case is complete when its row is there; ``--resume``
skips those, so an interrupted study loses at most the cases in flight, and no case is
written twice. At the end: ``results.parquet``, ``heatmap.png`` and ``ranking.csv``
(:mod:`engine.tools.batch_plot`), and a summary.

CIEDE2000 is computed as ``compare`` and ``sweep`` do (:func:`spectra.delta_e_2000` on Lab
relative to :func:`engine.tables.scene_white_xyz` of the case's scene), over the pixels all
three renders cover; statistics from :mod:`engine.tools.compare`.

Dask (``distributed``) and pyarrow are imported here only, inside the functions that need
them: ``import engine`` and rendering never load them.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import secrets
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from ..errors import SceneError
from ..output.atomic import atomic_write
from ..scene import Scene
from .batch_table import Failures, ResultsTable, columns
from .study import Case, CaseTask, Study, axis_value, case_scene

_RENDER_LOCK = threading.Lock()
"""One render at a time per worker process: numba's workqueue threading layer must not be
entered from two threads at once (workers should run one thread each anyway)."""


# ----------------------------------------------------------------------------- the task

def _delta_e_map(a, b, mask: np.ndarray, white: np.ndarray) -> tuple[np.ndarray, list[str]]:
    """CIEDE2000 per pixel between the XYZ of two renders, 0 off ``mask`` (as ``compare``)."""
    from spectra import delta_e_2000

    delta_e = np.zeros(mask.shape, dtype=np.float64)
    notes = []
    if np.any(mask):
        values = delta_e_2000(a.xyz[mask].astype(np.float64), b.xyz[mask].astype(np.float64), white)
        bad = ~np.isfinite(values)
        if np.any(bad):
            notes.append(f"{int(np.count_nonzero(bad))} ΔE values were not finite and were set to 0")
            values = np.where(bad, 0.0, values)
        delta_e[mask] = values
    return delta_e, notes


def _set_numba_threads(n: int) -> None:
    import numba

    numba.set_num_threads(max(1, min(int(n), numba.config.NUMBA_NUM_THREADS)))


def _worker_address() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return ""


def run_case(scene: Scene, task: CaseTask) -> dict[str, Any]:
    """Render one case and measure it (the task each worker runs; pure and picklable).

    Returns a dict: ``samples`` and ``placement`` as rendered, ``pixels``, ``de2000_*``
    (spectral side against RGB mode) and ``de2000_exact_*`` (against exact mode): mean, p95,
    max over covered pixels; ``luminance`` / ``luminance_rgb`` (mean Y), times, ``notes``,
    ``objects`` (per object id: name, pixels, ΔE mean and max, luminance) and, when
    ``task.images``, ``images``: the linear sRGB of the spectral and the RGB render.
    """
    from ..rendering import render
    from ..tables import scene_white_xyz
    from .compare import _object_stats, _stats

    t0 = time.perf_counter()
    scene = case_scene(scene, task)
    size = {"width": task.width, "height": task.height}
    with _RENDER_LOCK:
        _set_numba_threads(task.numba_threads)
        if task.mode == "exact":
            spec = exact = render(scene, mode="exact", **size)
        else:
            spec = render(scene, mode="spectral", samples=task.samples, placement=task.placement, **size)
            exact = render(scene, mode="exact", **size)
        rgb = render(scene, mode="rgb", **size)
    white = scene_white_xyz(scene)
    mask = spec.mask & rgb.mask & exact.mask
    de_rgb, notes_rgb = _delta_e_map(spec, rgb, mask, white)
    de_exact, notes_exact = _delta_e_map(spec, exact, mask, white)
    xyz_s, xyz_r = spec.xyz.astype(np.float64), rgb.xyz.astype(np.float64)
    s_rgb, s_exact = _stats(de_rgb[mask]), _stats(de_exact[mask])
    objects: dict[int, dict[str, Any]] = {}
    by_exact = {o["id"]: o for o in _object_stats(scene, de_exact, mask, spec.object_id, xyz_s, xyz_r)}
    for o in _object_stats(scene, de_rgb, mask, spec.object_id, xyz_s, xyz_r):
        e = by_exact[o["id"]]
        objects[o["id"]] = {"name": o["label"], "pixels": o["pixels"], "de2000_mean": o["mean"],
                            "de2000_max": o["max"], "de2000_exact_mean": e["mean"],
                            "de2000_exact_max": e["max"], "luminance": o["xyz_spectral"][1]}
    notes = ([f"spectral: {n}" for n in spec.notes] + [f"rgb: {n}" for n in rgb.notes]
             + [f"vs rgb: {n}" for n in notes_rgb] + [f"vs exact: {n}" for n in notes_exact])
    if not np.any(mask):
        notes.append("no pixel is covered by geometry")
    any_px = bool(np.any(mask))
    out = {
        "case_id": task.case_id, "worker": _worker_address(),
        "samples": int(spec.sampling.n), "placement": spec.sampling.placement,
        "pixels": int(np.count_nonzero(mask)),
        "de2000_mean": s_rgb["mean"], "de2000_p95": s_rgb["p95"], "de2000_max": s_rgb["max"],
        "de2000_exact_mean": s_exact["mean"], "de2000_exact_p95": s_exact["p95"],
        "de2000_exact_max": s_exact["max"],
        "luminance": float(xyz_s[mask][:, 1].mean()) if any_px else None,
        "luminance_rgb": float(xyz_r[mask][:, 1].mean()) if any_px else None,
        "render_ms_spectral": spec.timings["total"] * 1e3,
        "render_ms_rgb": rgb.timings["total"] * 1e3,
        "render_ms_exact": exact.timings["total"] * 1e3,
        "notes": "; ".join(notes), "objects": objects, "images": None,
    }
    if task.images:
        out["images"] = {"spectral": spec.rgb, "rgb": rgb.rgb}
    out["time_s"] = time.perf_counter() - t0
    return out


def warm_up() -> float:
    """Load (or compile) every numba kernel in this process: a tiny render with flat, Gouraud
    and Phong objects. Returns the seconds it took. Workers run it before the first case."""
    from ..rendering import render
    from ..scene import scene_from_dict

    t = time.perf_counter()
    scene = scene_from_dict({
        "light": [{"type": "point", "position": [1.0, 2.0, 3.0]}],
        "object": [{"mesh": "sphere", "shading": s, "translate": [x, 0.0, 0.0]}
                   for s, x in (("flat", -1.5), ("gouraud", 0.0), ("phong", 1.5))],
        "camera": {"eye": [0.0, 0.0, 6.0]}}, source="<warm-up>")
    for mode in ("rgb", "exact"):
        render(scene, mode=mode, width=4, height=3)
    return time.perf_counter() - t


# ----------------------------------------------------------------------------- rows

def case_row(study: Study, case: Case, result: dict[str, Any]) -> dict[str, Any]:
    """The table row of a completed case: its axes' values and the task's statistics."""
    row = {"case": case.index, "case_id": case.case_id}
    for axis in ("scene", "light", "material", "mode"):
        row[axis] = axis_value(study, case, axis)
    row.update({"width": case.width, "height": case.height})
    row.update({k: v for k, v in result.items() if k not in ("objects", "images")})
    if study.max_objects > 1:
        scene = study.scenes[case.scene]
        for k, obj in enumerate(scene.objects):
            row[f"object{k}_name"] = obj.name
            row[f"object{k}_pixels"] = 0
            for name, value in result["objects"].get(k, {}).items():
                row[f"object{k}_{name}"] = value
    return row


def case_axes(study: Study, case: Case) -> dict[str, Any]:
    """The axes' values of a case (for failures and messages)."""
    s = case.setting
    return {"case": case.index, "case_id": case.case_id,
            **{a: axis_value(study, case, a) for a in ("scene", "light", "material", "mode")},
            "samples": s.samples, "placement": s.placement, "width": case.width,
            "height": case.height}


def case_folder(out_dir: Path, case: Case) -> Path:
    return out_dir / "cases" / f"{case.index:05d}-{case.case_id}"


def write_case_images(study: Study, case: Case, result: dict[str, Any], out_dir: Path) -> None:
    """``cases/<index>-<id>/spectral.png`` and ``rgb.png`` (display-mapped with the scene's
    settings) and, with ``keep = ["exr"]``, ``spectral.exr`` and ``rgb.exr`` (scene-linear
    sRGB, exposure applied); each atomically."""
    from spectra import display_map

    from ..output.png import write_png

    images = result.get("images") or {}
    if not images:
        return
    s = study.scenes[case.scene].output  # display, exposure, half: the scene's output settings
    folder = case_folder(out_dir, case)
    folder.mkdir(parents=True, exist_ok=True)
    meta = {"Software": "spectrashade batch", "spectrashade:case": case.case_id}
    for key, rgb in images.items():
        if "images" in study.keep:
            write_png(folder / f"{key}.png",
                      display_map(rgb, s.display, exposure=s.exposure, gamma=s.gamma, log_min=s.log_min),
                      metadata=meta)
        if "exr" in study.keep:
            from ..output import exr
            from ..output.save import _exposed

            exr.write_rgb_exr(folder / f"{key}.exr", _exposed(rgb, s.exposure), half=s.half,
                              attributes={"software": "spectrashade batch",
                                          "spectrashadeCase": case.case_id})


# ----------------------------------------------------------------------------- progress

class Progress:
    """A compact progress line on a stream: cases done, failed, remaining, and the rate.
    On a terminal it is redrawn in place; otherwise a line is printed every 10 % or 10 s."""

    def __init__(self, total: int, stream: TextIO | None):
        self.total = total
        self.stream = stream
        self.start = time.perf_counter()
        self.tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())
        self.last_print = 0.0
        self.last_done = -1

    def line(self, done: int, failed: int) -> str:
        elapsed = time.perf_counter() - self.start
        finished = done + failed
        rate = finished / elapsed if elapsed > 0 else 0.0
        left = self.total - finished
        width = 24
        filled = int(round(width * finished / self.total)) if self.total else width
        eta = f", ETA {left / rate:.0f} s" if rate > 0 and left else ""
        return (f"batch [{'#' * filled}{'.' * (width - filled)}] {done}/{self.total} done, "
                f"{failed} failed, {left} left, {rate:.1f} cases/s{eta}")

    def update(self, done: int, failed: int, *, final: bool = False) -> None:
        if self.stream is None:
            return
        now = time.perf_counter()
        finished = done + failed
        if self.tty:
            if final or now - self.last_print > 0.1:
                self.stream.write("\r" + self.line(done, failed) + ("\n" if final else ""))
                self.stream.flush()
                self.last_print = now
            return
        step = max(1, self.total // 10)
        if final or finished // step != self.last_done // step or now - self.last_print > 10:
            self.stream.write(self.line(done, failed) + "\n")
            self.stream.flush()
            self.last_print = now
            self.last_done = finished


# ----------------------------------------------------------------------------- running

@dataclass
class BatchResult:
    """What :func:`run_batch` returns."""

    study: Study
    out_dir: Path
    table: ResultsTable
    ran: int = 0
    skipped: int = 0
    failed: int = 0
    failures: list[tuple[dict[str, Any], str]] = field(default_factory=list)
    workers: int = 0
    wall_s: float = 0.0
    compute_s: float = 0.0
    warm_up_s: float = 0.0
    files: dict[str, Path] = field(default_factory=dict)
    ranking: list[dict[str, Any]] = field(default_factory=list)
    interrupted: bool = False


class BatchInterrupted(Exception):
    """Ctrl-C during a study: the rows written so far stay; ``--resume`` runs the rest."""

    def __init__(self, result: BatchResult):
        super().__init__("interrupted")
        self.result = result


def _check_out_dir(study: Study, out_dir: Path, resume: bool) -> None:
    from ..output.atomic import check_output_folder

    check_output_folder(out_dir)
    marker = out_dir / "study.json"
    held = marker.exists() or (out_dir / "results.csv").exists()
    if held and not resume:
        raise SceneError(f"output folder '{out_dir}' already holds a study's results; pass "
                         "--resume to run its missing cases, or choose another folder")
    if held and marker.exists():
        try:
            info = json.loads(marker.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            raise SceneError(f"{marker}: unreadable; the folder's study cannot be resumed") from None
        if info.get("fingerprint") != study.fingerprint():
            raise SceneError(f"output folder '{out_dir}' holds the results of another study "
                             f"({info.get('study')!r}, {info.get('cases')} cases; this one: "
                             f"{study.path}, {len(study.cases)} cases); --resume needs the same "
                             "cases (the same study file and base scenes)")


def _write_study_json(study: Study, out_dir: Path) -> None:
    info = {"study": str(study.path), "name": study.name, "fingerprint": study.fingerprint(),
            "cases": len(study.cases), "scenes": study.scene_refs,
            "columns": [c for c, _ in columns(study)], "skipped_lights": study.skipped,
            "case_ids": [c.case_id for c in study.cases]}
    text = json.dumps(info, indent=1, ensure_ascii=False) + "\n"

    def write(tmp: str) -> None:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)

    atomic_write(out_dir / "study.json", write)


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


@contextlib.contextmanager
def _sigint_ignored():
    """SIGINT ignored while worker processes are started: they inherit it (a Python started
    with SIGINT ignored keeps it so), so a Ctrl-C at the terminal reaches this process only,
    which cancels the study and closes the cluster, instead of every worker dying with a
    traceback of its own."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class _Cluster:
    """A client on a local cluster of worker processes, or on an existing scheduler."""

    def __init__(self, scheduler: str | None, workers: int | None, timeout: float,
                 numba_threads: int = 1):
        from distributed import Client, LocalCluster

        self.cluster = None
        try:
            if scheduler is None:
                n = workers or default_workers()
                # numba's thread pool no larger than a case uses: idle OpenMP threads of every
                # worker would otherwise compete with the other workers for the cores
                with _sigint_ignored():  # Ctrl-C is this process's to handle, not the workers'
                    self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                                dashboard_address="127.0.0.1:0",
                                                silence_logs=logging.ERROR, host="127.0.0.1",
                                                env={"NUMBA_NUM_THREADS": str(numba_threads)})
                self.client = Client(self.cluster)
            else:
                self.client = Client(scheduler, timeout=timeout)
                n = workers or 1
            self.client.wait_for_workers(n, timeout=timeout)
        except (OSError, TimeoutError) as exc:
            self.close()
            where = scheduler or "the local cluster"
            raise SceneError(f"--scheduler: cannot reach {where} with {workers or 1} worker(s) "
                             f"within {timeout:g} s ({exc})") from None

    @property
    def n_workers(self) -> int:
        return len(self.client.scheduler_info(n_workers=-1)["workers"])

    def close(self) -> None:
        client = getattr(self, "client", None)
        if client is not None:
            try:
                client.close(timeout=10)
            except Exception:  # closing after Ctrl-C or a lost scheduler: nothing to save
                pass
        if self.cluster is not None:
            try:
                self.cluster.close(timeout=10)
            except Exception:
                pass


def run_batch(study: Study, out_dir: str | os.PathLike, *, scheduler: str | None = None,
              workers: int | None = None, resume: bool = False, stream: TextIO | None = sys.stderr,
              timeout: float = 60.0) -> BatchResult:
    """Run ``study``'s cases (those not yet in ``out_dir`` with ``resume``) on Dask and write
    the results into ``out_dir`` (see the module docstring). ``stream``: where the progress
    line goes (None: nowhere). Raises :class:`SceneError` for an unusable output folder or
    scheduler (before anything runs) and :class:`BatchInterrupted` on Ctrl-C."""
    t_start = time.perf_counter()
    out = Path(out_dir)
    _check_out_dir(study, out, resume)
    from ..output.atomic import make_output_folder

    make_output_folder(out)
    if not (out / "study.json").exists():
        _write_study_json(study, out)
    table = ResultsTable(out / "results.csv", columns(study))
    result = BatchResult(study, out, table)
    try:
        result.skipped = table.open({c.case_id for c in study.cases})
        todo = [c for c in study.cases if c.case_id not in table.rows]
        failures = Failures(out / "failures.csv")
        failures.start()
        try:
            if todo:
                _run_on_dask(study, todo, result, failures, scheduler, workers, stream, timeout)
        finally:
            failures.close()
            result.failures = failures.messages
            result.failed = failures.count
            if not failures.count:
                (out / "failures.csv").unlink(missing_ok=True)
        if table.rows:
            from .batch_plot import write_plots

            table.write_parquet(out / "results.parquet")
            result.files["results.parquet"] = out / "results.parquet"
            files, result.ranking = write_plots(study, table.sorted_rows(), out)
            result.files.update(files)
        result.files = {"results.csv": table.path, **result.files}
        if failures.count:
            result.files["failures.csv"] = out / "failures.csv"
    except KeyboardInterrupt:  # also while the cluster closes or the Parquet is written
        result.interrupted = True
        raise BatchInterrupted(result) from None
    finally:
        table.close()
        result.wall_s = time.perf_counter() - t_start
    return result


def base_scene(scene: Any) -> Any:
    """The task whose result is a base scene: the scene itself, from the task's arguments."""
    return scene


def _base_scene_futures(client: Any, scenes: list, token: str) -> list:
    """A future for each base scene, as a task (:func:`base_scene`) rather than scattered data,
    so that the scheduler can compute it again where the workers holding it are lost. Scattered
    data cannot be: Dask's active memory manager keeps one replica of it whenever no task waits
    on the others, and a worker lost with that replica made the cases still to run fail
    ("cancelled: already forgotten"; seen in tests/test_batch.py's lost worker). Each worker
    fetches a scene once, from the one that computed it, when its first case needs it."""
    import dask

    # the scenes travel in the graph once (a mesh scene passes the 10 MB a graph may have
    # before Dask warns): the warning's advice, futures, is what this is
    with dask.config.set({"distributed.admin.large-graph-warning-threshold": "4GB"}):
        return [client.submit(base_scene, scene, pure=False, key=f"spectrashade-scene-{k}-{token}")
                for k, scene in enumerate(scenes)]


def _run_on_dask(study: Study, todo: list[Case], result: BatchResult, failures: Failures,
                 scheduler: str | None, workers: int | None, stream: TextIO | None,
                 timeout: float) -> None:
    from distributed import as_completed

    from ..kernels import kernels_cached

    if not kernels_cached():
        # Workers on this machine load the kernels from the same cache: fill it once here
        # rather than have every worker compile them at the same time.
        if stream is not None:
            stream.write("batch: compiling the numba kernels once (first run only) ...\n")
        warm_up()
    logger = logging.getLogger("distributed")
    level = logger.level
    logger.setLevel(logging.ERROR)  # a lost worker is the scheduler's to handle, not noise
    cluster = None
    progress = Progress(len(todo), stream)
    futures: dict[Any, Case] = {}
    try:
        cluster = _Cluster(scheduler, workers, timeout, study.numba_threads)
        client = cluster.client
        warm = client.run(warm_up)
        result.warm_up_s = max(warm.values(), default=0.0)
        result.workers = len(warm)
        token = secrets.token_hex(3)
        scenes = _base_scene_futures(client, study.scenes, token)
        t0 = time.perf_counter()
        for case in todo:
            f = client.submit(run_case, scenes[case.scene], study.task(case), pure=False,
                              key=f"spectrashade-case-{case.index}-{case.case_id}-{token}")
            futures[f] = case
        progress.start = t0
        done = 0
        # with_results: results are gathered in the background as tasks finish, not one
        # blocking round trip per case
        for f, res in as_completed(list(futures), with_results=True, raise_errors=False):
            case = futures.pop(f)
            if f.status == "finished":
                try:
                    write_case_images(study, case, res, result.out_dir)
                    if result.table.add(case_row(study, case, res)):
                        done += 1
                except ValueError as exc:  # a statistic that is not finite: never written
                    failures.add(case_axes(study, case), f"{type(exc).__name__}: {exc}")
            else:
                exc = res if isinstance(res, BaseException) else f.exception()
                failures.add(case_axes(study, case), f"{type(exc).__name__}: {exc}")
            f.release()
            result.ran = done
            progress.update(done, failures.count)
        result.compute_s = time.perf_counter() - t0
        progress.update(done, failures.count, final=True)
    except KeyboardInterrupt:
        result.interrupted = True
        logger.setLevel(logging.CRITICAL + 1)  # the teardown of an interrupted cluster is noisy
        if stream is not None:
            stream.write("\n")
        if cluster is not None and futures:
            try:
                cluster.client.cancel(list(futures))
            except Exception:
                pass
        raise BatchInterrupted(result) from None
    finally:
        if cluster is not None:
            cluster.close()
        logger.setLevel(level)


# ----------------------------------------------------------------------------- summary

def _fmt(v: Any, spec: str = ".2f") -> str:
    return "—" if v is None else format(v, spec)


def summary(result: BatchResult, worst: int = 5) -> str:
    """The text printed at the end: totals, the worst cases, the ranking's ends, the files."""
    study = result.study
    factors = [(len(study.scenes), "scene"), (len(study.lights), "light"),
               (len(study.materials), "material"), (len(study.settings), "setting"),
               (len(study.sizes), "size")]
    shape = " × ".join(f"{n} {name}{'s' if n != 1 else ''}" for n, name in factors if n > 1) or "1 case"
    rate = result.ran / result.compute_s if result.compute_s > 0 else 0.0
    lines = [f"{study.name}: {len(study.cases)} cases ({shape}); ran {result.ran} on "
             f"{result.workers} worker(s) in {result.wall_s:.1f} s ({rate:.1f} cases/s while "
             f"computing), skipped {result.skipped} already complete, {result.failed} failed"]
    if study.skipped:
        lines.append("  lights skipped (their data do not cover 400–700 nm): "
                     + ", ".join(study.skipped))
    rows = sorted((r for r in result.table.rows.values() if r.get("de2000_max") is not None),
                  key=lambda r: r["de2000_max"], reverse=True)[:worst]
    if rows:
        lines.append("  worst cases (ΔE2000 of RGB mode against the spectral side, max over pixels):")
        lines.append(f"    {'case':>5}  {'mean':>6} {'p95':>6} {'max':>6}  axes")
        shown = [a for a in ("scene", "light", "material", "mode", "samples", "placement")
                 if a in study.varied() or a == "light"]
        for r in rows:
            axes = ", ".join(f"{a} {r[a]}" for a in shown if r.get(a) not in (None, ""))
            lines.append(f"    {r['case']:>5}  {_fmt(r['de2000_mean']):>6} {_fmt(r['de2000_p95']):>6} "
                         f"{_fmt(r['de2000_max']):>6}  {axes}")
    if result.ranking:
        axis = result.ranking[0]["axis"]
        lines.append(f"  ranking of {axis}s by mean ΔE2000 of RGB against spectral "
                     f"(top {min(worst, len(result.ranking))} of {len(result.ranking)}):")
        for r in result.ranking[:worst]:
            lines.append(f"    {r['rank']:>3}. {r['value']}: mean {r['mean']:.2f}, max {r['max']:.2f} "
                         f"({r['worst']})")
    for row, error in result.failures[:worst]:
        lines.append(f"  failed: case {row['case']} ({row['light']}, {row['mode']}): {error}")
    if result.files:
        folder = result.out_dir
        lines.append(f"  wrote {folder}/: " + ", ".join(p.name for p in result.files.values()))
    return "\n".join(lines)
