"""Atomic output files: a reader never sees a half-written image, and a failed write never
destroys the previous one.

An output is written to a temporary file in the same folder as its destination and then
renamed over it with `os.replace`, which is atomic on POSIX and Windows as long as both names
are on the same file system (hence the same folder, never the system temp directory).

Errors about the destination itself (missing folder, no permission, a folder where a file is
expected, a suffix the engine cannot write) are `engine.errors.SceneError`s naming the path,
so the command line can report them as bad input (exit status 2) before a long render.
"""

from __future__ import annotations

import os
import secrets
from collections.abc import Callable, Iterable
from pathlib import Path

from ..errors import SceneError

__all__ = ["atomic_write", "check_output_folder", "check_output_path", "make_output_folder"]


def _prefix(where: str) -> str:
    return f"{where}: " if where else ""


def _check_destination(path: str, where: str) -> str:
    """Raise SceneError unless `path` can be created or replaced; return its folder."""
    folder = os.path.dirname(path) or "."
    if not os.path.exists(folder):
        raise SceneError(f"{_prefix(where)}output folder '{folder}' does not exist")
    if not os.path.isdir(folder):
        raise SceneError(f"{_prefix(where)}output folder '{folder}' is not a folder")
    if os.path.isdir(path):
        raise SceneError(f"{_prefix(where)}cannot write to '{path}': it is a folder")
    # Creating the temp file and renaming it needs write and search permission on the folder.
    if not os.access(folder, os.W_OK | os.X_OK):
        raise SceneError(f"{_prefix(where)}cannot write to '{path}': permission denied")
    # A rename would replace a read-only file without asking; treat read-only as "keep out".
    if os.path.exists(path) and not os.access(path, os.W_OK):
        raise SceneError(f"{_prefix(where)}cannot write to '{path}': permission denied")
    return folder


def check_output_path(path, allowed_suffixes: Iterable[str], *, where: str = "") -> str:
    """Validate an output path before rendering and return its lower-case suffix.

    path             : str or os.PathLike, the file to be written.
    allowed_suffixes : suffixes the caller can write, with or without the dot, any case
                       (e.g. (".png", ".exr")).
    where            : optional context prefixed to error messages (e.g. "-o", "render.output").

    Returns the suffix with its dot, in lower case (".png" for "Out.PNG").
    Raises SceneError naming the path when the folder does not exist or is not writable, the
    path is a folder or a read-only file, or the suffix is not one of `allowed_suffixes`
    (the message lists the allowed ones).
    """
    path = os.fspath(path)
    allowed = sorted({"." + s.lower().lstrip(".") for s in allowed_suffixes})
    suffix = os.path.splitext(path)[1].lower()
    if suffix not in allowed:
        shown = f"'{suffix}'" if suffix else "no suffix"
        raise SceneError(
            f"{_prefix(where)}cannot write '{path}': {shown} is not a supported output type "
            f"(allowed: {', '.join(allowed)})"
        )
    _check_destination(path, where)
    return suffix


def check_output_folder(path, *, where: str = "") -> Path:
    """Validate an output folder before any long work: an existing writable folder, or a name
    whose parent folder exists and is writable (:func:`make_output_folder` creates it later).
    Returns it as a Path; raises SceneError naming it otherwise."""
    d = Path(path)
    if d.exists():
        if not d.is_dir():
            raise SceneError(f"{_prefix(where)}output folder '{d}' exists and is not a folder")
        if not os.access(d, os.W_OK | os.X_OK):
            raise SceneError(f"{_prefix(where)}output folder '{d}': permission denied")
        return d
    parent = d.parent
    if not parent.is_dir():
        raise SceneError(f"{_prefix(where)}output folder '{d}': its parent folder '{parent}' "
                         "does not exist")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise SceneError(f"{_prefix(where)}output folder '{d}': cannot create it in '{parent}' "
                         "(permission denied)")
    return d


def make_output_folder(path, *, where: str = "") -> Path:
    """Create the output folder ``path`` if it is missing (its parent must exist)."""
    d = Path(path)
    try:
        d.mkdir(exist_ok=True)
    except OSError as exc:
        raise SceneError(f"{_prefix(where)}output folder '{d}': cannot create it "
                         f"({exc.strerror or exc})") from None
    return d


def _make_temp(folder: str, path: str, where: str) -> str:
    """Create an empty temp file next to `path`, keeping its extension; return its name."""
    base = os.path.basename(path)
    ext = os.path.splitext(base)[1]
    for _ in range(100):
        tmp = os.path.join(folder, f".{base}.tmp-{secrets.token_hex(4)}{ext}")
        try:
            # O_EXCL: never reuse someone else's file. Mode 0o666 filtered by the umask gives
            # the permissions an ordinary file would get (mkstemp's 0o600 would survive the
            # rename and leave outputs unreadable to others).
            fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        except FileExistsError:
            continue
        except FileNotFoundError:
            raise SceneError(f"{_prefix(where)}output folder '{folder}' does not exist") from None
        except PermissionError:
            raise SceneError(f"{_prefix(where)}cannot write to '{path}': permission denied") from None
        os.close(fd)
        return tmp
    raise SceneError(f"{_prefix(where)}cannot write to '{path}': no free temporary name")


def _remove_quietly(tmp: str) -> None:
    try:
        os.remove(tmp)
    except FileNotFoundError:
        pass


def atomic_write(path, write: Callable[[str], None], *, where: str = "") -> None:
    """Write the file `path` atomically through `write(tmp_path)`.

    path  : str or os.PathLike, the destination file.
    write : callable that writes the complete file to the path it is given. The temp path is
            in the same folder as `path` and ends with the same extension (e.g.
            "out.png" -> ".out.png.tmp-1a2b3c4d.png"), because some writers choose the format
            from the extension. The temp file exists (empty) when `write` is called.
    where : optional context prefixed to SceneError messages (e.g. "-o", "render.output").

    On success the temp file is flushed to disk and renamed over `path` (`os.replace`). If
    `write` raises, the temp file is removed, any existing file at `path` is left untouched,
    and the exception propagates unchanged. A missing or unwritable folder raises SceneError
    before `write` is called.
    """
    path = os.fspath(path)
    folder = _check_destination(path, where)
    tmp = _make_temp(folder, path, where)
    try:
        write(tmp)
        # fsync before the rename so that after a crash the name points to complete data.
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        # BaseException: a Ctrl-C during a long write must not leave a temp file behind either.
        _remove_quietly(tmp)
        raise
