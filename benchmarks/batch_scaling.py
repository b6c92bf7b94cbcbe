"""What distributing a study costs and gives: the demo study on 1 and 2 local workers.

    python benchmarks/batch_scaling.py [--study data/studies/lights.toml] [--repeats 2]

Prints, as a Markdown table for docs/batch.md:

* the study's wall clock on a local cluster of 1 and of 2 worker processes (``run_batch``
  end to end: cluster start, kernel loading, every case, Parquet and plots), and the
  compute phase alone (first submit to last row written), best of ``--repeats``;
* the same cases run serially in this process (``run_case`` one after the other, no Dask);
* per task: the worker's time (the ``time_s`` column), the bytes in (the pickled
  ``CaseTask``) and out (the pickled result without images), and the base scenes' bytes
  (sent to each worker once);
* the same cases split over 1 and 2 plain processes (no Dask), after start-up: the
  parallelism the machine gives at the time;
* the scheduler's overhead per task: 2000 no-op tasks through the same kind of cluster, and
  for the study, (compute wall × workers − Σ task time) / tasks.
"""

from __future__ import annotations

import argparse
import pickle
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _noop(x):
    return x


_STUDY = None


def _init_pool(path: str, data: dict) -> None:
    global _STUDY
    import numba

    from engine.tools.batch import warm_up
    from engine.tools.study import study_from_dict

    numba.set_num_threads(1)
    _STUDY = study_from_dict(data, base_dir=Path(path).parent, source=path, path=Path(path))
    warm_up()


def _run_indices(indices: list[int]) -> int:
    from engine.tools.batch import run_case

    for i in indices:
        c = _STUDY.cases[i]
        run_case(_STUDY.scenes[c.scene], _STUDY.task(c))
    return len(indices)


def pool_wall(path: str, data: dict, n: int, processes: int) -> float:
    """Wall clock of the study's cases split over ``processes`` plain processes (no Dask),
    after each has loaded the study and the kernels: what the machine gives in parallel."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(processes, mp_context=ctx, initializer=_init_pool,
                             initargs=(path, data)) as pool:
        list(pool.map(_run_indices, [[0]] * processes))  # every process initialised
        t = time.perf_counter()
        assert sum(pool.map(_run_indices, [list(range(k, n, processes)) for k in range(processes)])) == n
        return time.perf_counter() - t


def noop_overhead(workers: int, n: int = 2000) -> float:
    """Seconds per task of ``n`` no-op tasks on a local cluster of ``workers`` processes."""
    import logging

    from distributed import Client, LocalCluster, as_completed

    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR,
                      host="127.0.0.1") as cluster, Client(cluster) as client:
        client.wait_for_workers(workers)
        client.gather(client.map(_noop, range(50), pure=False))  # warm the connections
        t = time.perf_counter()
        for f in as_completed(client.map(_noop, range(n), pure=False)):
            f.result()
        return (time.perf_counter() - t) / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--study", default=str(ROOT / "data" / "studies" / "lights.toml"))
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--size", type=float, default=None, metavar="F",
                    help="replace the study's size axis by [F] (a fraction of each scene's size): "
                         "heavier or lighter tasks, the same cases")
    args = ap.parse_args()

    import os
    import tomllib

    from engine.tools.batch import run_batch, run_case, warm_up
    from engine.tools.study import study_from_dict

    path = Path(args.study)
    data = tomllib.loads(path.read_text())
    if args.size is not None:
        data.setdefault("axes", {})["size"] = [args.size]
    study = study_from_dict(data, base_dir=path.parent, source=str(path), path=path)
    print(f"load average before: {', '.join(f'{x:.2f}' for x in os.getloadavg())}")
    warm_up()
    n = len(study.cases)

    # serial, in this process, one numba thread as on a worker
    import numba

    numba.set_num_threads(1)
    t = time.perf_counter()
    results = [run_case(study.scenes[c.scene], study.task(c)) for c in study.cases]
    serial = time.perf_counter() - t
    numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
    bytes_in = [len(pickle.dumps(study.task(c))) for c in study.cases]
    bytes_out = [len(pickle.dumps({k: v for k, v in r.items() if k != "images"})) for r in results]
    scene_bytes = [len(pickle.dumps(s)) for s in study.scenes]

    runs: dict[int, list] = {1: [], 2: []}
    for _ in range(args.repeats):
        for w in (1, 2):
            with tempfile.TemporaryDirectory() as d:
                r = run_batch(study, Path(d) / "out", workers=w, stream=None)
                assert r.ran == n and not r.failed
                task_s = sum(row["time_s"] for row in r.table.rows.values())
                runs[w].append((r.wall_s, r.compute_s, task_s, r.warm_up_s))
    best = {w: min(v, key=lambda x: x[0]) for w, v in runs.items()}
    best_compute = {w: min(x[1] for x in v) for w, v in runs.items()}
    noop = {w: noop_overhead(w) for w in (1, 2)}
    plain = {k: min(pool_wall(str(path), data, n, k) for _ in range(args.repeats)) for k in (1, 2)}

    sizes = sorted({(c.width, c.height) for c in study.cases})
    print(f"study: {study.name}, {n} cases at {', '.join(f'{w}x{h}' for w, h in sizes)}; "
          f"best of {args.repeats}; load average after: "
          f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}\n")
    print("| run | wall clock (s) | compute phase (s) | cases/s (compute) |")
    print("|---|---:|---:|---:|")
    print(f"| serial, this process (no Dask) | {serial:.2f} | {serial:.2f} | {n / serial:.1f} |")
    for w in (1, 2):
        wall, comp, _, _ = best[w]
        print(f"| local cluster, {w} worker{'s' if w > 1 else ''} | {wall:.2f} | {best_compute[w]:.2f} | "
              f"{n / best_compute[w]:.1f} |")
    for k in (1, 2):
        print(f"| {k} plain process{'es' if k > 1 else ''} (no Dask, after start-up) | {plain[k]:.2f} | "
              f"{plain[k]:.2f} | {n / plain[k]:.1f} |")
    print(f"\nwhat the machine gives 2 plain processes over 1: {plain[1] / plain[2]:.2f}×")
    print(f"speed-up of 2 workers over 1: wall clock {best[1][0] / best[2][0]:.2f}×, "
          f"compute phase {best_compute[1] / best_compute[2]:.2f}×")
    per_task = [row for row in (x[2] / n for v in runs.values() for x in v)]
    print(f"per task on a worker: {statistics.median(per_task) * 1e3:.1f} ms "
          f"(serial in-process: {serial / n * 1e3:.1f} ms)")
    print(f"bytes per task: in {statistics.median(bytes_in):.0f} B (CaseTask), out "
          f"{statistics.median(bytes_out):.0f} B (statistics); base scenes "
          f"{', '.join(f'{b / 1024:.0f} KiB' for b in scene_bytes)}, once per worker")
    for w in (1, 2):
        comp, task_s = best[w][1], best[w][2]
        print(f"scheduler overhead per task, {w} worker(s): no-op tasks {noop[w] * 1e3:.2f} ms; "
              f"study (compute × workers − Σ task) / tasks {(comp * w - task_s) / n * 1e3:.2f} ms")
    print(f"start-up (wall − compute), 1 worker: {best[1][0] - best[1][1]:.2f} s, 2 workers: "
          f"{best[2][0] - best[2][1]:.2f} s; kernel loading per worker {best[2][3]:.2f} s")


if __name__ == "__main__":
    main()
