"""An on-disk cache of the values colour-science computes for the colour side.

A warm render needs a few tables from colour-science — the observer's CMFs, the sRGB matrix
and white, the named spectra of the scene aligned onto the grid, the ``{rgb = ...}`` uplifts,
the Mallett–Yuksel basis, the names it accepts — and importing colour-science to get them
costs more than the render (about 1 s of CPU). colour-science still computes every value;
this module only stores what it returned, so that the next process reads it back instead of
importing colour-science.

    values = cached("cmfs", (observer, start, end), lambda: <colour-science's CMFs>)

One small file per entry, in the folder ``colour-tables-<key>`` of :func:`cache_dir` (the
environment variable ``SPECTRASHADE_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/spectrashade``,
else ``~/.cache/spectrashade``), so that a process reads only the entries it asks for and a
new entry costs one small write. ``<key>`` digests colour-science's version, numpy's and
Python's versions and the source of this package (the code that asks colour-science for the
values, and the arguments it asks with), so that a change of any of them starts a new
folder; each file also holds the full key and its entry's ``(kind, key)``, checked on
reading. A file that cannot be read, does not unpickle, or holds another key or entry is
ignored and replaced; a cache folder that cannot be written leaves the values in memory
only. Writes are atomic (a temporary file in the same folder, then ``os.replace``), so
concurrent processes see no file or a whole one. Old folders are not removed: deleting the
cache folder is always safe.

Values are returned as stored: callers treat them as read-only.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import sys
import tempfile
from pathlib import Path
from typing import Any, Callable

import numpy as np

ENV_VAR = "SPECTRASHADE_CACHE_DIR"
"""Environment variable naming the cache folder (overrides the XDG default)."""

FORMAT = 2
"""Version of the files' layout (part of the key)."""

_PACKAGE = Path(__file__).resolve().parent

_state: dict[str, Any] = {"key": None, "entries": {}}


def cache_dir() -> Path:
    """The cache's folder: ``$SPECTRASHADE_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/spectrashade``, else ``~/.cache/spectrashade`` (without a home folder,
    ``spectrashade-cache`` in the temporary folder)."""
    folder = os.environ.get(ENV_VAR)
    if folder:
        return Path(folder)
    base = os.environ.get("XDG_CACHE_HOME")
    if not base:
        home = os.path.expanduser("~")
        if home.startswith("~"):  # no HOME and no password entry: not a folder in the cwd
            return Path(tempfile.gettempdir()) / "spectrashade-cache"
        base = os.path.join(home, ".cache")
    return Path(base) / "spectrashade"


def colour_version() -> str:
    """colour-science's installed version (from its distribution metadata, without importing
    it); for a copy without metadata, a digest of its ``__init__.py``."""
    from importlib import metadata

    try:
        return metadata.version("colour-science")
    except metadata.PackageNotFoundError:
        import importlib.util

        spec = importlib.util.find_spec("colour")
        origin = spec.origin if spec is not None else None
        if origin is None:
            return "missing"
        return "sha256:" + hashlib.sha256(Path(origin).read_bytes()).hexdigest()


def source_digest() -> str:
    """sha256 of this package's Python sources (names and bytes, in name order)."""
    digest = hashlib.sha256()
    for path in sorted(_PACKAGE.glob("*.py")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def cache_key() -> str:
    """What the stored values depend on: file format, colour-science, numpy, Python's
    version (pickles) and this package's source; computed once a process
    (:func:`clear_memory` forgets it)."""
    if _state["key"] is None:
        _state["key"] = _compute_key()
    return _state["key"]


def _compute_key() -> str:
    return (f"format={FORMAT} colour-science={colour_version()} numpy={np.__version__} "
            f"python={sys.version_info[0]}.{sys.version_info[1]} spectra={source_digest()}")


def cache_folder() -> Path:
    """The folder of the entries for the current :func:`cache_key` in :func:`cache_dir`."""
    name = hashlib.sha256(cache_key().encode()).hexdigest()[:20]
    return cache_dir() / f"colour-tables-{name}"


def entry_path(kind: str, key: Any) -> Path:
    """The file of the entry ``(kind, key)``: its kind, then a digest of the pickled pair."""
    digest = hashlib.sha256(pickle.dumps((kind, key), protocol=4)).hexdigest()[:32]
    slug = "".join(c if c.isalnum() else "-" for c in kind)
    return cache_folder() / f"{slug}-{digest}.pickle"


_MISSING = object()


def _read(path: Path, entry: tuple) -> Any:
    """The value stored at ``path`` for ``entry``, or _MISSING (no file, unreadable, corrupt,
    another key or another entry)."""
    try:
        data = pickle.loads(path.read_bytes())
    except Exception:  # missing, unreadable, truncated, garbage: computed and written again
        return _MISSING
    if not (isinstance(data, dict) and data.get("key") == cache_key()
            and data.get("entry") == entry and "value" in data):
        return _MISSING
    return data["value"]


def _write(path: Path, entry: tuple, value: Any) -> None:
    """Write the file at ``path`` atomically; silently nothing if the folder is not writable."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as f:
                pickle.dump({"key": cache_key(), "entry": entry, "value": value}, f,
                            protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(tmp, path)
        except BaseException:
            os.unlink(tmp)
            raise
    except OSError:
        pass


def cached(kind: str, key: Any, compute: Callable[[], Any]) -> Any:
    """The value stored for ``(kind, key)``, or ``compute()`` (which asks colour-science),
    stored for the next process. ``key`` must be hashable and picklable (strings, numbers,
    bytes, tuples of them); the value picklable. Exceptions of ``compute`` propagate, and
    nothing is stored for them. Each entry is read from disk once a process."""
    entry = (kind, key)
    path = entry_path(kind, key)
    memory = _state["entries"]
    if (path, entry) in memory:
        return memory[path, entry]
    value = _read(path, entry)
    if value is _MISSING:
        value = compute()
        _write(path, entry, value)
    memory[path, entry] = value
    return value


def clear_memory() -> None:
    """Forget the key and the entries read or computed in this process (the next
    :func:`cached` reads the files again)."""
    _state["key"] = None
    _state["entries"] = {}
