"""An on-disk cache of the values colour-science computes for the colour side.

A warm render needs a few tables from colour-science — the observer's CMFs, the sRGB matrix
and white, the named spectra of the scene aligned onto the grid, the ``{rgb = ...}`` uplifts,
the Mallett–Yuksel basis, the names it accepts — and importing colour-science to get them
costs more than the render (about 1 s of CPU). colour-science still computes every value;
this module only stores what it returned, so that the next process reads it back instead of
importing colour-science.

    values = cached("cmfs", (observer, start, end), lambda: <colour-science's CMFs>)

One file, ``colour-tables-<key>.pickle``, in :func:`cache_dir`: the environment variable
``SPECTRASHADE_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/spectrashade``, else
``~/.cache/spectrashade``. ``<key>`` digests colour-science's version, numpy's version and
the source of this package (the code that asks colour-science for the values, and the
arguments it asks with), so that a change of any of them starts a new file; the file also
holds the full key, checked on reading. A file that cannot be read, does not unpickle, or
holds another key is ignored and replaced on the next write; a cache folder that cannot be
written leaves the cache in memory only. Writes are atomic (a temporary file in the same
folder, then ``os.replace``), so concurrent processes see an old file or a new one, never
half of one; a process that writes last may drop entries another added since it read, which
only costs that other process's computation again next time.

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

FORMAT = 1
"""Version of the file's layout (part of the key)."""

KIND_LIMIT = 256
"""Most entries of one kind the file keeps (the oldest go first): references to spectra are
open-ended (every ``{rgb = ...}`` or blackbody temperature is one), and the whole file is read
by every process and rewritten on every new entry, so it must stay small (about 1 MB at most)."""

_PACKAGE = Path(__file__).resolve().parent

_state: dict[str, Any] = {"key": None, "path": None, "entries": None}


def cache_dir() -> Path:
    """The folder of the cache file: ``$SPECTRASHADE_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/spectrashade``, else ``~/.cache/spectrashade``."""
    folder = os.environ.get(ENV_VAR)
    if folder:
        return Path(folder)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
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


def cache_path() -> Path:
    """The cache file for the current :func:`cache_key` in the current :func:`cache_dir`."""
    name = hashlib.sha256(cache_key().encode()).hexdigest()[:20]
    return cache_dir() / f"colour-tables-{name}.pickle"


def _read(path: Path) -> dict:
    """The entries of the file at ``path``; {} if it is missing, unreadable, corrupt or stale."""
    try:
        data = pickle.loads(path.read_bytes())
    except Exception:  # missing, unreadable, truncated, garbage: rebuilt as entries come
        return {}
    if not (isinstance(data, dict) and data.get("key") == cache_key()
            and isinstance(data.get("entries"), dict)):
        return {}
    return data["entries"]


def _write(path: Path, entries: dict) -> None:
    """Replace the file at ``path`` atomically; silently nothing if the folder is not writable."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as f:
                pickle.dump({"key": cache_key(), "entries": entries}, f,
                            protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(tmp, path)
        except BaseException:
            os.unlink(tmp)
            raise
    except OSError:
        pass


def _entries() -> dict:
    path = cache_path()
    if _state["path"] != path:
        _state["path"], _state["entries"] = path, _read(path)
    return _state["entries"]


def cached(kind: str, key: Any, compute: Callable[[], Any]) -> Any:
    """The value stored for ``(kind, key)``, or ``compute()`` (which asks colour-science),
    stored for the next process. ``key`` must be hashable and picklable (strings, numbers,
    tuples of them); the value picklable. Exceptions of ``compute`` propagate, and nothing
    is stored for them."""
    entries = _entries()
    entry = (kind, key)
    if entry in entries:
        return entries[entry]
    value = compute()
    path = _state["path"]
    merged = _read(path)  # what other processes stored since this one read the file
    merged.update(entries)
    merged[entry] = value
    same_kind = [k for k in merged if k[0] == kind]
    for old in same_kind[:max(0, len(same_kind) - KIND_LIMIT)]:
        del merged[old]
    _write(path, merged)
    entries.clear()
    entries.update(merged)
    return value


def clear_memory() -> None:
    """Forget the key and the entries of this process (the next :func:`cached` reads the
    file again)."""
    _state["key"], _state["path"], _state["entries"] = None, None, None
