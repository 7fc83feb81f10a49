"""Atomic output: a file, or a whole folder, appears complete or not at all.

Files: every writer goes through :func:`atomic_path`.  It writes a hidden
temporary sibling ``.{name}.tmp-{pid}-{n}`` (same directory, so the final
``os.replace`` is a rename on one file system and therefore atomic; the name is
shortened to stay within the file-name limit) and replaces the target only once
the write has succeeded.  A symbolic link is followed, so the file it points to
is replaced and the link kept; a FIFO or device is written in place.

Folders: :func:`atomic_folder` builds a new folder in a hidden sibling
``.{name}.partial``, under a lock ``.{name}.lock`` that a second run into the
same folder finds taken, and switches it in with one atomic exchange of the two
names when it is complete.  A killed, failed or concurrent run therefore leaves
either the old complete folder or the new one, never a mixture; what a killed
run left in ``.{name}.partial`` is swept (or, for a bake, resumed) by the next.
Temporary names match ``*.tmp-*`` and ``.*.partial`` in ``.gitignore``.
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import itertools
import json
import os
import shutil
import stat
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

from caustics.core.errors import CausticsError, RunFailure

_DISK_FULL = {errno.ENOSPC, errno.EDQUOT}
_NOT_WRITABLE = {errno.EACCES, errno.EPERM, errno.EROFS}
_NAME_MAX = 255            # bytes per file name on Linux file systems
_TEMP_COUNTER = itertools.count()
_RENAME_EXCHANGE = 2       # linux/fs.h: swap two names atomically
_AT_FDCWD = -100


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
    if exc.errno == errno.ENAMETOOLONG:
        return CausticsError(f"cannot write {str(path)[:80]}...: a name in the path is too "
                             "long (255 bytes at most); choose a shorter one")
    return RunFailure(f"cannot write {path}: {exc.strerror or exc}; choose another --out")


def temp_path_for(path: Path) -> Path:
    """A fresh hidden temporary sibling for :func:`atomic_path` to write before renaming."""
    suffix = f".tmp-{os.getpid()}-{next(_TEMP_COUNTER)}"
    stem = os.fsencode(path.name)[: _NAME_MAX - len(suffix) - 1].decode("utf-8", "ignore")
    return path.with_name(f".{stem}{suffix}")


def _real_target(path: Path) -> Path:
    # A link is followed, so the file it names is replaced and the link stays a link.
    try:
        return Path(os.path.realpath(path)) if path.is_symlink() else path
    except OSError as exc:  # a name too long to look up
        raise os_error(exc, path) from exc


def _is_special(path: Path) -> bool:
    """A FIFO, socket or device: not a file that can be replaced, only written."""
    try:
        mode = path.stat().st_mode
    except OSError:
        return False
    return not (stat.S_ISREG(mode) or stat.S_ISDIR(mode))


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path to write; on success it atomically replaces ``path``.

    The temporary file is created (empty) before the body runs, so an unwritable
    directory fails here with a clear message rather than deep inside a library.
    On any exception, KeyboardInterrupt included, the temporary file is removed
    and ``path`` is left untouched.  OSErrors become :class:`CausticsError`.
    A FIFO or device (``/dev/stdout``) is written directly: it cannot be replaced.
    """
    target = _real_target(Path(path))
    if _is_special(target):
        _check_reader(target)
        try:
            yield target
        except OSError as exc:  # /dev/full, a reader gone
            raise os_error(exc, target) from exc
        return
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
        with suppress(OSError):  # e.g. it was never made: a read-only or missing folder
            tmp.unlink(missing_ok=True)
        raise


def _check_reader(path: Path) -> None:
    """CausticsError if ``path`` is a FIFO nobody reads now: writing would wait forever."""
    if not stat.S_ISFIFO(path.stat().st_mode):
        return
    try:
        os.close(os.open(path, os.O_WRONLY | os.O_NONBLOCK))
    except OSError as exc:
        if exc.errno != errno.ENXIO:
            raise os_error(exc, path) from exc
        raise CausticsError(f"{path} is a named pipe that no program reads now, so writing "
                            "it would wait forever: start its reader first, or give a "
                            "file") from None


def _fsync(path: Path) -> None:
    # A file: its data before the rename, so a crash cannot leave a renamed but empty
    # file.  A folder: its entries, so a rename in it is durable.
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


def check_not_file(path: Path) -> None:
    """CausticsError if ``path`` exists as something other than a directory."""
    if path.exists() and not path.is_dir():
        raise CausticsError(
            f"output {path} is a file, not a directory: remove it or choose another --out"
        )


def ensure_dir(path: str | os.PathLike[str]) -> Path:
    """Create the output directory ``path`` (and parents) if needed and check it is writable."""
    out = Path(path)
    check_not_file(out)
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
        # access() says no for a read-only mount too: name the cause the user can fix.
        read_only = bool(os.statvfs(out).f_flag & os.ST_RDONLY)
        reason = "read-only file system" if read_only else "permission denied"
        raise RunFailure(f"cannot write to {out}: {reason}; choose a writable --out")
    return out

# --- folders -----------------------------------------------------------------------


def staging_path(folder: Path) -> Path:
    """Where :func:`atomic_folder` builds the new content of ``folder``."""
    return folder.with_name(f".{folder.name}.partial")


def _lock_path(folder: Path) -> Path:
    return folder.with_name(f".{folder.name}.lock")


def _old_path(folder: Path) -> Path:
    return folder.with_name(f".{folder.name}.old")


# What a lock file made by caustics holds: a file of that name holding anything else
# (or a link, a FIFO) is a user's, and is neither used nor removed.
LOCK_TEXT = b"caustics lock: removed by the last run that holds it\n"


@contextmanager
def folder_lock(folder: Path, shared: bool = False) -> Iterator[None]:
    """Hold the lock of ``folder``, in a file beside it (so it outlives the switch):
    exclusive for a run that writes the folder, ``shared`` for runs that read it.
    Nobody waits: a writer meeting any other holder, or a reader meeting a writer,
    gets a :class:`RunFailure` at once.  The lock file is created exclusively and
    holds :data:`LOCK_TEXT`; the last holder removes it.  A file of its name that
    caustics did not make is refused, never removed."""
    lock = _lock_path(folder)
    mode = (fcntl.LOCK_SH if shared else fcntl.LOCK_EX) | fcntl.LOCK_NB
    while True:
        fd, made = _open_lock(lock)
        try:
            fcntl.flock(fd, mode)
        except BlockingIOError:
            if made:  # still empty, and so nobody's but this run's
                with suppress(OSError):
                    lock.unlink()
            os.close(fd)
            raise RunFailure(
                f"another caustics run is writing {folder} now: wait for it to finish, "
                "then run this again" if shared else
                f"another caustics run is writing or reading {folder} now: wait for it "
                "to finish, or choose another --out") from None
        except OSError:  # a file that takes no lock (a FIFO on some systems)
            made = False
        if made:
            os.write(fd, LOCK_TEXT)
        elif not _is_caustics_lock(fd):
            os.close(fd)
            raise CausticsError(f"{lock} is in the way and caustics did not make it (a "
                                "caustics lock holds its own text): move it away, or "
                                "choose another --out")
        if _still_named(fd, lock):
            break
        os.close(fd)  # the last holder removed this file as we opened it: lock anew
    try:
        yield
    finally:
        _release(fd, lock)


def _open_lock(lock: Path) -> tuple[int, bool]:
    """The lock file opened, and whether this call created it (exclusively).  An
    existing one is opened without following a link or waiting on a FIFO."""
    try:
        try:
            return os.open(lock, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644), True
        except FileExistsError:
            return os.open(lock, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK), False
    except FileNotFoundError:
        return _open_lock(lock)  # removed by its last holder between the two opens
    except OSError as exc:
        if exc.errno == errno.ELOOP:  # O_NOFOLLOW met a link
            raise CausticsError(f"{lock} is a link, so caustics did not make it: move it "
                                "away, or choose another --out") from None
        raise os_error(exc, lock) from exc


def _is_caustics_lock(fd: int) -> bool:
    """Whether the open file ``fd`` is a lock file caustics made (regular, its text)."""
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode) or info.st_size != len(LOCK_TEXT):
        return False
    return os.pread(fd, len(LOCK_TEXT) + 1, 0) == LOCK_TEXT


def _still_named(fd: int, path: Path) -> bool:
    """Whether ``path`` still names the open file ``fd``."""
    try:
        here, there = os.fstat(fd), os.stat(path)
    except FileNotFoundError:
        return False
    return (here.st_dev, here.st_ino) == (there.st_dev, there.st_ino)


def _release(fd: int, lock: Path) -> None:
    """Drop the lock, removing its file when no one else holds it (a reader asks for
    the exclusive lock first: granted, it is the last)."""
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with suppress(OSError):
            lock.unlink()
    except BlockingIOError:
        pass  # another reader still holds it; the last one removes the file
    finally:
        os.close(fd)  # the kernel drops the lock with the descriptor, or with the process


def _exchange(a: Path, b: Path) -> bool:
    """Swap two names in one atomic step (Linux renameat2); False where unsupported."""
    rename = getattr(ctypes.CDLL(None, use_errno=True), "renameat2", None)
    if rename is None:
        return False
    if rename(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
        return False
    raise OSError(code, os.strerror(code), str(b))


def _switch(staging: Path, folder: Path) -> None:
    """Put ``staging`` at ``folder``'s name; the old folder, if any, is removed after."""
    if not folder.exists():
        os.rename(staging, folder)
    elif _exchange(staging, folder):
        shutil.rmtree(staging)  # now the old content
    else:  # two renames; _recover puts the old folder back if we die between them
        os.rename(folder, _old_path(folder))
        os.rename(staging, folder)
        shutil.rmtree(_old_path(folder))
    _fsync(folder.parent)


def _check_owned(path: Path, owned: Callable[[Path], bool]) -> None:
    """CausticsError unless ``path`` (a hidden folder beside the output, about to be
    reused or removed) is missing or ``owned``: a user's folder, an empty one or a
    link included, is never removed."""
    if os.path.lexists(path) and not owned(path):
        raise CausticsError(f"{path} is in the way and caustics did not write it: move it "
                            "away, or choose another --out")


def _recover(folder: Path, owned: Callable[[Path], bool]) -> None:
    """Undo what a run killed inside the two-rename fallback of :func:`_switch` left."""
    old = _old_path(folder)
    _check_owned(old, owned)
    if old.is_dir():
        if folder.exists():
            shutil.rmtree(old)
        else:
            os.rename(old, folder)


def sweep_temporaries(folder: Path) -> None:
    """Remove the temporary files a killed run left anywhere below ``folder``
    (call only while holding its lock: then no live writer owns them)."""
    for path in folder.rglob(".*.tmp-*"):
        with suppress(OSError):
            path.unlink()


@contextmanager
def atomic_folder(folder: str | os.PathLike[str], resume: bool = False,
                  owned: Callable[[Path], bool] = lambda path: False) -> Iterator[Path]:
    """Yield a staging folder to fill; on success it replaces ``folder`` as a whole.

    ``resume`` keeps what an interrupted run left in the staging folder (and the
    staging folder itself if this run fails too), for work that can continue;
    otherwise the staging folder starts empty and is removed on failure.  A
    leftover staging or old folder is reused or removed only when ``owned`` says
    this kind of run wrote it (by default never); the folder itself may also be
    missing or empty.  A symbolic link to a folder is followed.  OSErrors become
    CausticsError.
    """
    target = _real_target(Path(folder))
    check_not_file(target)  # the switch would otherwise swap a file for the folder
    ensure_dir(target.parent)
    with folder_lock(target):
        staging = staging_path(target)
        try:
            _recover(target, owned)
            if not (target.is_dir() and not any(target.iterdir())):  # empty: nothing lost
                _check_owned(target, owned)  # again under the lock: it may have changed
            _check_owned(staging, owned)
            if staging.exists() and not resume:
                shutil.rmtree(staging)
            if not staging.exists():
                try:
                    staging.mkdir()  # exclusively: a folder made meanwhile is not ours
                except FileExistsError:
                    raise CausticsError(f"{staging} appeared while this run was starting "
                                        "and caustics did not make it: move it away, or "
                                        "choose another --out") from None
            ensure_dir(staging)
            sweep_temporaries(staging)
        except OSError as exc:
            raise os_error(exc, staging) from exc
        try:
            yield staging
            try:
                _switch(staging, target)
            except OSError as exc:
                raise os_error(exc, target) from exc
        except BaseException:
            if not resume:
                with suppress(OSError):
                    shutil.rmtree(staging)
            raise
