"""Atomic file output: a file either appears complete or not at all.

Every writer goes through :func:`atomic_path`: it writes a hidden temporary
sibling ``.{name}.tmp-{pid}`` (same directory, so the final ``os.replace`` is a
rename on one file system and therefore atomic) and only replaces the target
once the write has succeeded.  A failed or interrupted re-run therefore never
destroys an earlier good file.  The temporary name matches ``*.tmp-*`` in
``.gitignore``.
"""

from __future__ import annotations

import errno
import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from .errors import CausticsError, RunFailure

_DISK_FULL = {errno.ENOSPC, errno.EDQUOT}
_NOT_WRITABLE = {errno.EACCES, errno.EPERM, errno.EROFS}


def os_error(exc: OSError, path: Path) -> CausticsError:
    """Translate an OSError met while writing ``path`` into a one-line user error:
    a full disk or a refused write is a :class:`RunFailure` (exit 1), a path
    that cannot be a file (a directory, a missing parent) bad input (exit 2)."""
    if exc.errno in _DISK_FULL:
        return RunFailure(f"disk full writing {path}: free space or choose another --out")
    if exc.errno in _NOT_WRITABLE:
        reason = "read-only file system" if exc.errno == errno.EROFS else "permission denied"
        return RunFailure(f"cannot write {path}: {reason}; choose a writable --out")
    if exc.errno == errno.EISDIR:
        return CausticsError(
            f"cannot write {path}: it is a directory; remove it or choose another --out"
        )
    if exc.errno == errno.ENOENT:
        return CausticsError(
            f"cannot write {path}: its directory does not exist; create it or choose another --out"
        )
    if exc.errno == errno.ENOTDIR:
        return CausticsError(
            f"cannot write {path}: part of its directory path is a file; choose another --out"
        )
    return RunFailure(f"cannot write {path}: {exc.strerror or exc}; choose another --out")


def temp_path_for(path: Path) -> Path:
    """The hidden temporary sibling that :func:`atomic_path` writes before renaming."""
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path to write; on success it atomically replaces ``path``.

    The temporary file is created (empty) before the body runs, so an unwritable
    directory fails here with a clear message rather than deep inside a library.
    On any exception, KeyboardInterrupt included, the temporary file is removed
    and ``path`` is left untouched.  OSErrors become :class:`CausticsError`.
    """
    target = Path(path)
    tmp = temp_path_for(target)
    try:
        try:
            tmp.open("wb").close()
            yield tmp
            _fsync(tmp)
            os.replace(tmp, target)
        except OSError as exc:
            raise os_error(exc, target) from exc
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _fsync(path: Path) -> None:
    # Flush the data before the rename so a crash cannot leave a renamed but empty file.
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; return the path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_json_atomic(path: str | os.PathLike[str], obj: object) -> Path:
    """Write ``obj`` as JSON (sorted keys, indent 2, trailing newline) atomically.

    NaN and infinity are refused (ValueError) because they are not valid JSON and
    other tools would fail to read the file.
    """
    text = json.dumps(obj, sort_keys=True, indent=2, allow_nan=False) + "\n"
    return write_bytes_atomic(path, text.encode("utf-8"))


def ensure_dir(path: str | os.PathLike[str]) -> Path:
    """Create the output directory ``path`` (and parents) if needed and check it is writable."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise CausticsError(
            f"output {out} is a file, not a directory: remove it or choose another --out"
        )
    try:
        out.mkdir(parents=True, exist_ok=True)
    except FileExistsError as exc:
        # exists() was False yet the name is taken: a dangling symbolic link.
        raise CausticsError(
            f"cannot create output directory {out}: it is a broken link; "
            "remove it or choose another --out"
        ) from exc
    except OSError as exc:
        raise os_error(exc, out) from exc
    if not os.access(out, os.W_OK | os.X_OK):
        raise RunFailure(f"cannot write to {out}: permission denied; choose a writable --out")
    return out
