"""The results table of ``spectrashade batch``: its columns, the CSV journal and the Parquet copy.

``results.csv`` is a journal: its header is written (atomically) when the study starts, and
one complete row is appended, with a single ``write``, as each case completes; it is then in
the file whatever happens to the process (a Ctrl-C, a kill). The file is ``fsync``-ed at most
every :data:`SYNC_SECONDS` and when it is closed, so a crash of the machine itself loses at
most the rows of that last second. A row is either all there or, if the machine went down in
the middle of that one write, a torn last line without its newline, which
:meth:`ResultsTable.open` cuts off on ``--resume`` (that case is run again). Floats are written with ``repr``, which
reads back to the same float64. Missing values (a statistic of an object that is not in the
picture, the per-object columns of a scene with fewer objects) are empty cells, null in
Parquet; no value is ever NaN or Inf (:func:`format_row` refuses them).

``results.parquet`` is written at the end, atomically, from the whole journal, with typed
columns (pyarrow, imported only then).
"""

from __future__ import annotations

import csv
import io
import math
import os
import time
from pathlib import Path
from typing import Any

from ..errors import SceneError
from ..output.atomic import atomic_write
from .study import Study

BASE_COLUMNS: list[tuple[str, type]] = [
    ("case", int), ("case_id", str),
    ("scene", str), ("light", str), ("material", str), ("mode", str), ("samples", int),
    ("placement", str), ("width", int), ("height", int),
    ("pixels", int),
    ("de2000_mean", float), ("de2000_p95", float), ("de2000_max", float),
    ("de2000_exact_mean", float), ("de2000_exact_p95", float), ("de2000_exact_max", float),
    ("luminance", float), ("luminance_rgb", float),
    ("time_s", float), ("render_ms_spectral", float), ("render_ms_rgb", float),
    ("render_ms_exact", float),
    ("worker", str), ("notes", str),
]
"""The columns of every study: the case, its axes' values, ΔE2000 of the spectral side
against RGB mode (``de2000_*``) and against exact mode (``de2000_exact_*``) over the covered
pixels, mean luminance Y of the spectral and the RGB render, times, the worker."""

OBJECT_COLUMNS: list[tuple[str, type]] = [
    ("name", str), ("pixels", int), ("de2000_mean", float), ("de2000_max", float),
    ("de2000_exact_mean", float), ("de2000_exact_max", float), ("luminance", float),
]
"""Per object ``k`` of the scene (``object{k}_<name>``), when a study's scenes have several."""

SYNC_SECONDS = 1.0
"""How often, at most, the journal is flushed to disk (``fsync``): one per row costs 3–4 ms
on this machine's disk, as much as a case's scheduling."""

FAILURE_COLUMNS = ["case", "case_id", "scene", "light", "material", "mode", "samples",
                   "placement", "width", "height", "error"]


def columns(study: Study) -> list[tuple[str, type]]:
    """The columns of ``study``'s table: :data:`BASE_COLUMNS`, then :data:`OBJECT_COLUMNS`
    for each object index when some scene of the study has more than one object."""
    out = list(BASE_COLUMNS)
    if study.max_objects > 1:
        for k in range(study.max_objects):
            out += [(f"object{k}_{name}", kind) for name, kind in OBJECT_COLUMNS]
    return out


def format_value(value: Any, kind: type, column: str) -> str:
    if value is None:
        return ""
    if kind is float:
        x = float(value)
        if not math.isfinite(x):
            raise ValueError(f"column {column}: {x!r} is not a finite number")
        return repr(x)
    if kind is int:
        return str(int(value))
    return str(value)


def format_row(row: dict[str, Any], cols: list[tuple[str, type]]) -> str:
    """One CSV line (with its newline) of ``row``; raises ValueError for NaN or Inf."""
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(
        [format_value(row.get(name), kind, name) for name, kind in cols])
    return buf.getvalue()


def parse_row(cells: list[str], cols: list[tuple[str, type]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for (name, kind), cell in zip(cols, cells, strict=True):
        out[name] = None if cell == "" and kind is not str else (kind(cell) if kind is not str else cell)
    return out


class Journal:
    """An append-only CSV file: a header written atomically, then whole rows appended."""

    def __init__(self, path: Path, header: list[str]):
        self.path = path
        self.header = header
        self._fd: int | None = None
        self._synced = 0.0

    def create(self) -> None:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(self.header)
        text = buf.getvalue()

        def write(tmp: str) -> None:
            with open(tmp, "w", encoding="utf-8", newline="") as fh:
                fh.write(text)

        atomic_write(self.path, write)

    def read(self) -> list[list[str]]:
        """The rows after the header; a torn last line (no newline) is cut off the file."""
        data = self.path.read_bytes()
        if data and not data.endswith(b"\n"):
            cut = data.rfind(b"\n") + 1
            with open(self.path, "r+b") as fh:
                fh.truncate(cut)
                fh.flush()
                os.fsync(fh.fileno())
            data = data[:cut]
        rows = list(csv.reader(io.StringIO(data.decode("utf-8"), newline="")))
        if not rows or rows[0] != self.header:
            raise SceneError(f"{self.path}: its header is not this study's columns; it holds "
                             "another study's results (use another output folder)")
        for i, r in enumerate(rows[1:], start=2):
            if len(r) != len(self.header):
                raise SceneError(f"{self.path}: line {i} has {len(r)} cells, expected "
                                 f"{len(self.header)}; the file was changed by hand?")
        return rows[1:]

    def append(self, line: str) -> None:
        if self._fd is None:
            self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        data = line.encode("utf-8")
        written = os.write(self._fd, data)
        if written != len(data):  # a full disk: say so rather than leave a torn row
            raise OSError(f"{self.path}: short write ({written} of {len(data)} bytes)")
        now = time.monotonic()
        if now - self._synced >= SYNC_SECONDS:
            os.fsync(self._fd)
            self._synced = now

    def close(self) -> None:
        if self._fd is not None:
            os.fsync(self._fd)
            os.close(self._fd)
            self._fd = None


class ResultsTable:
    """``results.csv`` of a study: the rows of the cases complete so far, by case id."""

    def __init__(self, path: Path, cols: list[tuple[str, type]]):
        self.cols = cols
        self.journal = Journal(path, [c for c, _ in cols])
        self.rows: dict[str, dict[str, Any]] = {}

    @property
    def path(self) -> Path:
        return self.journal.path

    def open(self, valid_ids: set[str]) -> int:
        """Create the file, or read the rows it holds (``--resume``); returns how many."""
        if not self.path.exists():
            self.journal.create()
            return 0
        for cells in self.journal.read():
            row = parse_row(cells, self.cols)
            if row["case_id"] not in valid_ids:
                raise SceneError(f"{self.path}: case {row['case_id']} is not a case of this "
                                 "study; the folder holds another study's results")
            self.rows.setdefault(row["case_id"], row)
        return len(self.rows)

    def add(self, row: dict[str, Any]) -> bool:
        """Append ``row`` unless its case is already in the table; True if it was written."""
        if row["case_id"] in self.rows:
            return False
        line = format_row(row, self.cols)
        self.journal.append(line)
        # keep what the file holds (what --resume reads back), not the caller's dict
        self.rows[row["case_id"]] = parse_row(next(csv.reader([line])), self.cols)
        return True

    def close(self) -> None:
        self.journal.close()

    def sorted_rows(self) -> list[dict[str, Any]]:
        return sorted(self.rows.values(), key=lambda r: r["case"])

    def write_parquet(self, path: Path) -> None:
        """``results.parquet``: every row, in case order, typed columns (atomically)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        rows = self.sorted_rows()
        types = {int: pa.int64(), float: pa.float64(), str: pa.string()}
        table = pa.table({name: pa.array([r[name] for r in rows], type=types[kind])
                          for name, kind in self.cols})
        atomic_write(path, lambda tmp: pq.write_table(table, tmp))


class Failures:
    """``failures.csv``: the cases that raised, with the error (started anew by each run,
    since ``--resume`` runs them again)."""

    def __init__(self, path: Path):
        self.journal = Journal(path, FAILURE_COLUMNS)
        self.count = 0
        self.messages: list[tuple[dict[str, Any], str]] = []

    def start(self) -> None:
        self.journal.create()

    def add(self, row: dict[str, Any], error: str) -> None:
        buf = io.StringIO()
        csv.writer(buf, lineterminator="\n").writerow(
            ["" if row.get(c) is None else row.get(c) for c in FAILURE_COLUMNS[:-1]] + [error])
        self.journal.append(buf.getvalue())
        self.count += 1
        self.messages.append((row, error))

    def close(self) -> None:
        self.journal.close()
