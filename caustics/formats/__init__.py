"""On-disk formats: the one owner of every folder caustics writes.

Each output folder declares its kind twice: a marker file :data:`MARKER`,
written before anything else (so a half-made folder is recognised too), and
the ``kind`` and ``version`` fields of its manifest (``manifest.json``; a tiles
folder's is ``tiles.json``), written last
(so a manifest means "complete").  A command refuses to write into a folder
of another kind, a user's folder, or one that is, holds or sits inside its
input (:func:`check_out`) and builds its new folder beside the old
one, switching it in whole when complete (:func:`building`); a run reading a
folder holds it shared (:func:`reading`), so it is not rebuilt meanwhile.

The formats themselves, file names included, live in one submodule each:
:mod:`.bake` (caustic maps of the tiles), :mod:`.surface` (water-surface
tiles), :mod:`.pool` (a composited pool: floor, surface, preview) and
:mod:`.tiles` (a bake's tiles as per-frame atlases for a renderer, in
:mod:`.unorm16` by default, with :mod:`.lookup`'s table),
:mod:`.render` (pictures and looping videos of the pool and ocean scenes) and
:mod:`.gltf` (a pool frame as a glTF 2.0 scene) and :mod:`.blender` (a pool's loop as
a Blender scene beside its image sequences) and :mod:`.web` (the pool scene as a
WebGL 2 page).
Each kind's manifest is one dataclass (:mod:`.schema` types its fields) in its
module, beside the kind (a :class:`FolderKind` carrying the class and its reader's
fix); :func:`write_typed` writes any of them and :func:`read_typed` reads any (kind
and version by :func:`read_manifest`, then every field, the class's own rules,
every file it names, :func:`member`, and its ``check_folder``), so a dict from
JSON never leaves this package.

May import: core, tiling, light, water, model, io. No GL.
"""

from __future__ import annotations

import errno
import fnmatch
import os
import stat
import sys
import zlib
from collections.abc import Callable, Iterable, Iterator
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Generic, TypeVar

from caustics.core.errors import CausticsError
from caustics.formats.schema import decode, encode, loads
from caustics.io.atomic import (
    atomic_folder,
    check_not_file,
    folder_lock,
    os_error,
    write_json_atomic,
)

MANIFEST = "manifest.json"
MARKER = ".caustics-kind"


M = TypeVar("M")


@dataclass(frozen=True)
class FolderKind(Generic[M]):
    """A kind of output folder: its name on disk, format version, the command that
    makes it, its manifest's dataclass (``schema``, a :mod:`.schema` dataclass), the
    fix a reader names for a missing or damaged folder (``redo``; ``{folder}`` is
    replaced by the folder), and the manifest's file name in the folder.  Each kind is
    defined beside its manifest, in its module (``caustics.formats.pool.POOL``)."""

    name: str      # e.g. "caustics-bake"
    version: int   # raised whenever the bytes of the folder change meaning
    command: str   # the subcommand that makes it, for messages
    schema: type[M] | None = None
    redo: str = ""
    manifest: str = MANIFEST  # the manifest's file name in the folder
    # Listed files (glob patterns) that the command verifies and makes again when they
    # are damaged, so that a changed one is not a user's (a bake's checksummed maps).
    remade: tuple[str, ...] = ()

    def redo_for(self, folder: Path) -> str:
        """:attr:`redo` for ``folder``."""
        return self.redo.replace("{folder}", str(folder))


def _json(path: Path) -> object:
    """The JSON value in ``path``; None if it is not a readable regular file of JSON (a
    named pipe would block forever)."""
    try:
        if not path.is_file():
            return None
        return loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return None


def folder_kind(folder: Path) -> str | None:
    """The kind a folder declares (marker first, then its manifest), None if none.

    A manifest without a kind is reported as ``"unknown"``: a foreign file, or a
    folder written before kinds existed (older bakes said ``format``).
    """
    marker = _json(folder / MARKER)
    if isinstance(marker, dict) and isinstance(marker.get("kind"), str):
        return marker["kind"]
    if not (folder / MANIFEST).is_file():
        return None
    doc = _json(folder / MANIFEST)
    if isinstance(doc, dict):
        found = doc.get("kind", doc.get("format"))
        if isinstance(found, str):
            return found
    return "unknown"


def _first_entry(folder: Path) -> str | None:
    """The name of one entry of ``folder`` (the first in sorted order), None if empty."""
    return min((p.name for p in folder.iterdir()), default=None)


def _resolved_out(folder: str | Path) -> Path:
    """``folder`` with a symbolic link resolved once; a dangling or looping link, or a
    name too long to look up, is a CausticsError (never followed and created)."""
    out = Path(folder)
    try:
        if out.is_symlink():
            try:
                out.stat()
            except FileNotFoundError:
                raise CausticsError(f"--out {out} is a broken symbolic link (to "
                                    f"{os.readlink(out)}): remove it or choose another "
                                    "--out") from None
            except OSError as exc:
                if exc.errno != errno.ELOOP:
                    raise
                raise CausticsError(f"--out {out} is a symbolic link that loops: remove it "
                                    "or choose another --out") from None
            return Path(os.path.realpath(out))
        out.is_dir()  # raises for a name too long to look up
    except OSError as exc:
        raise os_error(exc, out) from exc
    return out


def owned_by(folder: Path, kind: FolderKind) -> bool:
    """Whether caustics may reuse or remove the hidden folder ``folder`` (a staging or
    old folder beside an output) for ``kind``: it declares ``kind``.  An empty folder
    of that name, or a link, is a user's and is never removed."""
    return (folder.is_dir() and not folder.is_symlink()
            and folder_kind(folder) == kind.name)


def _inventory(folder: Path) -> dict[str, list[int]]:
    """Every file below ``folder`` but the marker, as its relative path -> [size in
    bytes, CRC-32]: what caustics wrote, for :func:`foreign_entries` (the same files
    give the same list: no times)."""
    found = {}
    for root, dirs, files in os.walk(folder):
        dirs.sort()
        for name in sorted(files):
            path = Path(root) / name
            rel = path.relative_to(folder).as_posix()
            if rel != MARKER:
                found[rel] = [path.lstat().st_size, _crc32(path)]
    return found


def _crc32(path: Path) -> int:
    """The CRC-32 of a file's bytes (about 5 GB/s: a change detector, not a seal)."""
    crc = 0
    with path.open("rb") as stream:
        while chunk := stream.read(1 << 22):
            crc = zlib.crc32(chunk, crc)
    return crc


def foreign_entries(folder: Path, kind: FolderKind) -> list[str] | None:
    """The entries of a ``kind`` folder that caustics did not write as they are now
    (added, or changed since: another size or CRC-32; a link or FIFO in a file's
    place), as relative paths, a whole added subfolder as one; a listed file the
    kind remakes when damaged (:attr:`FolderKind.remade`) is caustics' own however
    it changed.  None for a folder whose marker lists no files (written before
    caustics kept the list)."""
    marker = _json(folder / MARKER)
    listed = marker.get("files") if isinstance(marker, dict) else None
    if not isinstance(listed, dict):
        return None
    parents = {parent.as_posix() for rel in listed for parent in Path(rel).parents}
    foreign = []
    for root, dirs, files in os.walk(folder):
        here = Path(root).relative_to(folder)
        for name in sorted(dirs):
            rel = (here / name).as_posix()
            if rel not in parents or (Path(root) / name).is_symlink():
                foreign.append(rel)
        dirs[:] = sorted(d for d in dirs if (here / d).as_posix() not in foreign)
        for name in sorted(files):
            rel = (here / name).as_posix()
            if rel == MARKER:
                continue
            path = Path(root) / name
            info = path.lstat()
            want = listed.get(rel)
            if want is not None and any(fnmatch.fnmatchcase(rel, p) for p in kind.remade):
                continue
            same = (isinstance(want, list) and len(want) == 2 and stat.S_ISREG(info.st_mode)
                    and info.st_size == want[0] and _crc32(path) == want[1])
            if not same:
                foreign.append(rel)
    return foreign


def _aside_path(out: Path) -> Path:
    """A new folder beside ``out`` for the files a user added to it."""
    for n in range(1, 10_000):
        path = out.with_name(f"{out.name}.kept" + (f"-{n}" if n > 1 else ""))
        if not os.path.lexists(path):
            return path
    raise CausticsError(f"too many {out.name}.kept-N folders beside {out}: move them away")


def _move_aside(out: Path, foreign: list[str]) -> Path:
    """Move ``foreign`` (relative paths in ``out``) into a new folder beside ``out``, at
    the same relative paths; returns that folder."""
    aside = _aside_path(out)
    for rel in foreign:
        target = aside / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        os.rename(out / rel, target)
    return aside


def _check_apart(out: Path, kind: FolderKind, inputs: tuple[Path, ...]) -> None:
    """CausticsError if ``out`` is, holds or sits inside one of the folders it is made
    from: replacing it whole would delete the input, writing into it would change it."""
    real_out = Path(os.path.realpath(out))
    for given in inputs:
        real_in = Path(os.path.realpath(given))
        relation = ("is" if real_out == real_in else
                    "holds" if real_in.is_relative_to(real_out) else
                    "is inside" if real_out.is_relative_to(real_in) else None)
        if relation is not None:
            raise CausticsError(f"--out {out} {relation} the input folder {given}, and "
                                f"caustics {kind.command} replaces its --out whole: choose "
                                "an --out outside the input")


def check_out(folder: str | Path, kind: FolderKind, *inputs: str | Path,
              force: bool = False) -> Path:
    """``folder`` (a symbolic link resolved) as the ``--out`` of a ``kind`` command made
    from the folders ``inputs``: the one check every command that writes a folder makes.

    CausticsError unless caustics may replace it whole: it must not be, hold or sit
    inside an input, and it must be missing, empty or a ``kind`` folder.  A
    non-empty folder without a caustics marker is a user's and is refused whatever
    ``--force`` says, as is a folder of another kind, a file, and a broken or
    looping link.  A ``kind`` folder holding files caustics did not write (added or
    changed since, :func:`foreign_entries`) is refused unless ``force``, which
    moves them aside when the new folder is switched in (:func:`building`).
    """
    out = _resolved_out(folder)
    _check_apart(out, kind, tuple(Path(p) for p in inputs))
    check_not_file(out)
    try:
        found = folder_kind(out) if out.is_dir() else None
        entry = _first_entry(out) if found is None and out.is_dir() else None
    except OSError as exc:
        raise os_error(exc, out) from exc
    if entry is not None:
        raise CausticsError(f"{out} is not empty (it holds {entry}) and caustics did not "
                            f"write it; caustics {kind.command} replaces its --out whole, "
                            "so choose a new or empty folder")
    if found not in (None, kind.name):
        what = ("a manifest.json of no caustics kind" if found == "unknown"
                else f"a {found} folder")
        raise CausticsError(f"{out} holds {what}, not a {kind.name}: choose another --out "
                            f"for caustics {kind.command}")
    if found is not None and not force:
        _refuse_foreign(out, kind)
    return out


def _refuse_foreign(out: Path, kind: FolderKind) -> None:
    """CausticsError naming one file of ``out`` that caustics did not write."""
    try:
        foreign = foreign_entries(out, kind)
    except OSError as exc:
        raise os_error(exc, out) from exc
    if foreign is None and any(p.name != MARKER for p in out.iterdir()):
        raise CausticsError(f"{out} was written by an older caustics, which did not list "
                            "its files, so what you added cannot be told from its own, and "
                            f"caustics {kind.command} replaces its --out whole: choose another "
                            f"--out, or pass --force to move its contents into "
                            f"{_aside_path(out).name} beside it")
    if foreign:
        more = f" and {len(foreign) - 1} more" if len(foreign) > 1 else ""
        raise CausticsError(f"{out / foreign[0]}{more} in {out} was not written by caustics "
                            f"(added or changed since), and caustics {kind.command} replaces "
                            "its --out whole: move it out, choose another --out, or pass "
                            f"--force to move it into {_aside_path(out).name} beside it")


@contextmanager
def building(folder: str | Path, kind: FolderKind, inputs: tuple[str | Path, ...] = (),
             resume: bool = False, force: bool = False,
             told: Callable[[str], None] | None = None) -> Iterator[Path]:
    """Build a new ``kind`` folder at ``folder`` from the folders ``inputs``, replacing
    what is there as a whole.

    Yields the staging folder (marked with ``kind``) to write into; it becomes
    ``folder`` when the body succeeds (see :func:`caustics.io.atomic.atomic_folder`:
    locked, switched atomically, ``resume`` keeps an interrupted run's files).
    ``folder`` must pass :func:`check_out` (again under the lock), and the hidden
    folders beside it that the switch reuses or removes must be this kind's too
    (:func:`owned_by`).  The marker then lists every file written, so that a later
    run knows what a user added.  With ``force``, what a user added to the old
    folder is moved into ``FOLDER.kept`` beside it just before the switch, and
    ``told`` (a progress message) names it.
    """
    out = check_out(folder, kind, *inputs, force=force)
    with atomic_folder(out, resume=resume, owned=lambda p: owned_by(p, kind)) as staging:
        if not force and out.is_dir():
            _refuse_foreign(out, kind)   # again under the lock: it may have changed
        marker = {"kind": kind.name, "version": kind.version}
        write_json_atomic(staging / MARKER, marker)
        yield staging
        write_json_atomic(staging / MARKER, {**marker, "files": _inventory(staging)})
        foreign = foreign_entries(out, kind) if out.is_dir() else []
        if foreign is None:  # an older caustics' folder: keep all of it, it may be yours
            foreign = sorted(p.name for p in out.iterdir() if p.name != MARKER)
        if foreign:
            try:
                aside = _move_aside(out, foreign)
            except OSError as exc:
                raise os_error(exc, out) from exc
            (told or _tell)(f"caustics {kind.command}: moved {len(foreign)} "
                            f"entr{'ies' if len(foreign) > 1 else 'y'} caustics did not "
                            f"write from {out} into {aside}")


def _tell(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


@contextmanager
def reading(*folders: str | Path) -> Iterator[None]:
    """Hold a shared lock on each input folder while a run reads it: a run rebuilding
    one meanwhile is refused, and one rebuilding it now refuses this run
    (:class:`caustics.core.errors.RunFailure`), so a run never reads two versions."""
    with ExitStack() as locks:
        for folder in folders:
            real = Path(os.path.realpath(folder))
            if real.is_dir():
                locks.enter_context(folder_lock(real, shared=True))
        yield


def write_manifest(folder: Path, kind: FolderKind, body: dict) -> Path:
    """Write the ``kind``'s manifest (``folder/manifest.json`` unless the kind names
    another file): ``kind`` and ``version`` first, then ``body``."""
    return write_json_atomic(folder / kind.manifest,
                             {"kind": kind.name, "version": kind.version, **body})


def read_manifest(folder: Path, kind: FolderKind, redo: str) -> dict:
    """The manifest of a ``kind`` folder, checked for kind and version.

    ``redo`` is the fix for a missing or damaged manifest (e.g. "re-run caustics
    bake --out DIR with the same options").  Every problem is one CausticsError.
    """
    path = folder / kind.manifest
    if not path.is_file():
        raise CausticsError(f"{folder} has no {kind.manifest}, so it is not a finished "
                            f"{kind.name}: {redo}")
    doc = _json(path)
    if not isinstance(doc, dict):
        raise CausticsError(f"{path} is corrupt (unreadable, or not a JSON object): {redo}")
    found = doc.get("kind", doc.get("format"))
    if found != kind.name:
        raise CausticsError(f"{path} is not a {kind.name} (its kind is {found!r}): point "
                            f"at a folder made by caustics {kind.command}")
    version = doc.get("version")
    if type(version) is not int or version != kind.version:  # true is no version 1
        raise CausticsError(f"{path} is {kind.name} format version {version!r}, "
                            f"but this caustics reads version {kind.version} only: make it "
                            f"again with this version (caustics {kind.command} ... --force)")
    return doc


def write_typed(folder: Path, kind: FolderKind[M], manifest: M) -> Path:
    """Write ``manifest`` (a ``kind.schema``) as the ``kind`` folder's manifest, last."""
    if kind.schema is None or not isinstance(manifest, kind.schema):
        raise TypeError(f"a {kind.name} manifest must be a {kind.schema}, not "
                        f"{type(manifest).__name__}")
    return write_manifest(folder, kind, encode(manifest))


def read_typed(folder: str | Path, kind: FolderKind[M],
               names: Callable[[M], Iterable[str]] | None = None) -> M:
    """The manifest of a ``kind`` folder as ``kind.schema``, every field checked (the
    class's own ``check()``), every file it names (``names()``, or ``names(manifest)``:
    a reader that uses only some of them) a regular file inside ``folder``
    (:func:`member`), then the class's ``check_folder(folder)`` if it has one (what
    the manifest says of its files' contents).  Every problem is one CausticsError
    ending in the kind's fix."""
    folder = Path(folder)
    redo = kind.redo_for(folder)
    doc = read_manifest(folder, kind, redo)
    body = {k: v for k, v in doc.items() if k not in ("kind", "version")}
    try:
        manifest = decode(kind.schema, body)
    except ValueError as exc:
        raise CausticsError(f"{folder / kind.manifest} is corrupt ({exc}): {redo}") from None
    for name in (names(manifest) if names else getattr(manifest, "names", tuple)()):
        member(folder, name, redo)
    check = getattr(manifest, "check_folder", None)
    if check is not None:
        try:
            check(folder)
        except ValueError as exc:
            raise CausticsError(f"{folder / kind.manifest} disagrees with its files ({exc}): "
                                f"{redo}") from None
    return manifest


def member(folder: Path, name: str, redo: str) -> Path:
    """``folder/name``, a regular file that (links resolved) lies inside ``folder``;
    CausticsError otherwise: a manifest names only its own folder's files."""
    path = folder / name
    try:
        real, inside = path.resolve(strict=True), folder.resolve(strict=True)
        regular = stat.S_ISREG(real.stat().st_mode)
    except FileNotFoundError:
        raise CausticsError(f"{path} is missing, though its manifest lists it: "
                            f"{redo}") from None
    except (OSError, RuntimeError) as exc:
        raise CausticsError(f"{path} cannot be read ({exc}): {redo}") from None
    if not real.is_relative_to(inside):
        raise CausticsError(f"{path} leads outside {folder} (to {real}): a folder's files "
                            f"must be its own; {redo}")
    if not regular:
        raise CausticsError(f"{path} is not a regular file: {redo}")
    return path
