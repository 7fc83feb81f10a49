"""Folder kinds and manifests (caustics.formats): a command never writes into a folder
of another kind, and every manifest problem is one clear line."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from typing import Literal

import pytest

from caustics import formats
from caustics.cli import main
from caustics.core.errors import CausticsError, RunFailure
from caustics.formats import schema
from caustics.formats.bake import BAKE
from caustics.formats.pool import POOL
from caustics.formats.schema import FileName, Json
from caustics.formats.surface import SURFACE
from caustics.formats.tiles import TILES
from caustics.io.atomic import staging_path

SURFACE_CLI = ["--quiet", "--tile-res", "8", "--kernel", "2", "--frames", "4",
               "--loop-seconds", "1", "--min-wavelength", "0.3", "--max-wavelength", "0.9",
               "--amplitude", "0.002"]


def _snapshot(folder):
    return {p.relative_to(folder): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def _folder_of(kind, tmp_path, made="by the test"):
    folder = tmp_path / kind.command
    with formats.building(folder, kind) as staging:
        formats.write_manifest(staging, kind, {"made": made})
        (staging / "data.bin").write_bytes(made.encode())
    return folder


@pytest.mark.parametrize("kind", [BAKE, POOL])
def test_surface_refuses_a_folder_of_another_kind(tmp_path, capsys, kind):
    folder = _folder_of(kind, tmp_path)
    before = _snapshot(folder)
    assert main(["surface", "--out", str(folder), *SURFACE_CLI]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and f"a {kind.name} folder" in err and "--out" in err, err
    assert _snapshot(folder) == before


def test_an_interrupted_folder_is_recognised_by_its_marker(tmp_path):
    folder = tmp_path / "b"
    with pytest.raises(KeyboardInterrupt), formats.building(folder, BAKE, resume=True):
        raise KeyboardInterrupt
    assert not folder.exists()
    assert formats.folder_kind(staging_path(folder)) == BAKE.name
    with formats.building(folder, BAKE, resume=True) as staging:   # resumed
        assert staging == staging_path(folder)
    assert formats.folder_kind(folder) == BAKE.name


def test_a_foreign_manifest_is_refused(tmp_path):
    (tmp_path / "manifest.json").write_text(json.dumps({"name": "someone else's"}))
    with pytest.raises(CausticsError, match="a manifest.json of no caustics kind"):
        formats.check_out(tmp_path, POOL)
    assert json.loads((tmp_path / "manifest.json").read_text()) == {"name": "someone else's"}
    assert not (tmp_path / formats.MARKER).exists()


@pytest.mark.parametrize("error", [RuntimeError, KeyboardInterrupt])
def test_a_failed_rebuild_keeps_the_old_folder_whole(tmp_path, error):
    folder = _folder_of(POOL, tmp_path, made="old")
    before = _snapshot(folder)
    with pytest.raises(error), formats.building(folder, POOL) as staging:
        (staging / "data.bin").write_bytes(b"new, half done")
        raise error("killed half way")
    assert _snapshot(folder) == before
    assert not staging_path(folder).exists()
    _folder_of(POOL, tmp_path, made="new")
    assert (folder / "data.bin").read_bytes() == b"new"
    assert not (folder.parent / f".{folder.name}.old").exists()


def test_a_second_run_into_the_same_folder_is_refused_while_the_first_writes(tmp_path):
    folder = tmp_path / "p"
    with formats.building(folder, POOL) as staging:
        (staging / "first").write_bytes(b"1")
        with pytest.raises(RunFailure, match="another caustics run is writing"), \
                formats.building(folder, POOL):
            pass
    assert (folder / "first").read_bytes() == b"1"


def test_manifest_round_trip_declares_kind_and_version(tmp_path):
    folder = _folder_of(POOL, tmp_path)
    doc = formats.read_manifest(folder, POOL, "redo")
    assert doc == {"kind": "caustics-pool", "version": POOL.version,
                   "made": "by the test"}


@pytest.mark.parametrize("content,needle", [
    (None, "no manifest.json"),
    ("{\"kind", "corrupt (unreadable"),
    ("[1, 2]", "corrupt (unreadable"),
    (json.dumps({"kind": "caustics-surface", "version": 2}), "its kind is 'caustics-surface'"),
    (json.dumps({"kind": "caustics-pool", "version": "2"}), "version '2', but"),
    (json.dumps({"kind": "caustics-pool", "version": 1}), "version 1, but this caustics reads"),
])
def test_bad_manifests_are_one_clear_error(tmp_path, content, needle):
    if content is not None:
        (tmp_path / "manifest.json").write_text(content)
    with pytest.raises(CausticsError) as info:
        formats.read_manifest(tmp_path, POOL, "make it again")
    message = str(info.value)
    assert needle in message and "\n" not in message, message


# --- typed manifests (caustics.formats.schema) ----------------------------------------


@dataclass(frozen=True)
class _Entry:
    name: FileName
    size: tuple[int, int]
    note: str | None = None


@dataclass(frozen=True)
class _Doc:
    mode: Literal["a", "b"]
    scale: float
    count: int
    flag: bool
    entries: tuple[_Entry, ...]
    extra: dict[str, float]
    raw: Json

    def check(self) -> None:
        if self.count < 0:
            raise ValueError("count must not be negative")


GOOD = {"mode": "a", "scale": 2, "count": 3, "flag": True, "raw": {"any": [1]},
        "entries": [{"name": "maps/x.exr", "size": [4, 5], "note": None}], "extra": {"k": 1.5}}


def test_a_typed_manifest_round_trips():
    doc = schema.decode(_Doc, GOOD)
    assert doc.scale == 2.0 and isinstance(doc.scale, float) and doc.entries[0].size == (4, 5)
    assert schema.decode(_Doc, schema.encode(doc)) == doc
    assert schema.encode(doc)["entries"][0] == {"name": "maps/x.exr", "size": [4, 5],
                                                 "note": None}


def test_an_optional_field_may_be_left_out():
    """A field whose default is None was omitted by older writers: it reads as None."""
    entry = {"name": "a.png", "size": [1, 1]}
    assert schema.decode(_Doc, {**GOOD, "entries": [entry]}).entries[0].note is None


@pytest.mark.parametrize("change, message", [
    ({"count": None}, r"manifest.count is None, not an integer"),
    ({"count": True}, r"manifest.count is True, not an integer"),
    ({"flag": 1}, r"manifest.flag is 1, not true or false"),
    ({"scale": float("nan")}, r"manifest.scale is nan, not a finite number"),
    ({"mode": "c"}, r"manifest.mode is 'c', not one of 'a', 'b'"),
    ({"entries": {}}, r"manifest.entries is \{\}, not a list"),
    ({"entries": [{"name": "../etc/passwd", "size": [1, 1]}]},
     r"manifest.entries\[0\].name: '../etc/passwd' is not a file name inside the folder"),
    ({"entries": [{"name": "/etc/passwd", "size": [1, 1]}]}, r"not a file name inside"),
    ({"entries": [{"name": "a", "size": [1]}]}, r"manifest.entries\[0\].size has 1 values, not 2"),
    ({"entries": [{"size": [1, 1]}]}, r"manifest.entries\[0\] has no field 'name'"),
    ({"extra": {"k": "x"}}, r"manifest.extra.k is 'x', not a finite number"),
    ({"count": -1}, r"manifest: count must not be negative"),
    ({"unknown": 1}, r"manifest has an unknown field 'unknown'"),
])
def test_a_bad_field_is_named_by_its_path(change, message):
    with pytest.raises(ValueError, match=message):
        schema.decode(_Doc, {**GOOD, **change})


def test_a_missing_required_field_is_named():
    with pytest.raises(ValueError, match="manifest has no field 'scale'"):
        schema.decode(_Doc, {k: v for k, v in GOOD.items() if k != "scale"})


def test_a_file_a_manifest_names_must_be_its_own_regular_file(tmp_path):
    (tmp_path / "inside.txt").write_text("x")
    (tmp_path / "out.txt").write_text("x")
    folder = tmp_path / "folder"
    folder.mkdir()
    (folder / "own.txt").write_text("x")
    os.symlink(tmp_path / "out.txt", folder / "leads-out.txt")
    os.mkfifo(folder / "pipe")
    assert formats.member(folder, "own.txt", "redo") == folder / "own.txt"
    for name, words in (("leads-out.txt", "leads outside"), ("pipe", "not a regular file"),
                        ("gone.txt", "is missing")):
        with pytest.raises(CausticsError, match=f"{words}.*redo"):
            formats.member(folder, name, "redo")


NESTED = "[" * 100_000 + "]" * 100_000   # json.loads alone raises RecursionError on it


@pytest.mark.parametrize("name", [formats.MANIFEST, formats.MARKER, "tiles.json"])
def test_deeply_nested_json_is_one_line_in_every_reader(tmp_path, name):
    """The reported traceback: a manifest, tiles.json or marker nesting 100,000 lists
    raised RecursionError in every reader and writer.  The one JSON reader bounds the
    depth first, so it is a corrupt file like any other."""
    from caustics.formats import tiling
    from caustics.formats.schema import MAX_JSON_DEPTH, loads

    folder = tmp_path / "f"
    folder.mkdir()
    (folder / name).write_text(NESTED)
    kind = TILES if name == "tiles.json" else POOL
    with pytest.raises(CausticsError, match="corrupt|not a finished|is not a") as exc:
        formats.read_manifest(folder, kind, "redo")
    assert "\n" not in str(exc.value)
    with pytest.raises(CausticsError):
        formats.check_out(folder, SURFACE)   # the folder's kind read safely too
    with pytest.raises(CausticsError, match="not a caustics-tiling document"):
        tiling.loads(NESTED)
    assert loads("[" * MAX_JSON_DEPTH + "]" * MAX_JSON_DEPTH) is not None
    with pytest.raises(ValueError, match="nested deeper"):
        loads("[" * (MAX_JSON_DEPTH + 1) + "]" * (MAX_JSON_DEPTH + 1))
