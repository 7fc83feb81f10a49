"""Folder kinds and manifests (caustics.formats): a command never writes into a folder
of another kind, and every manifest problem is one clear line."""

from __future__ import annotations

import json

import pytest

from caustics import formats
from caustics.cli import main
from caustics.core.errors import CausticsError, RunFailure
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


@pytest.mark.parametrize("kind", [formats.BAKE, formats.POOL])
def test_surface_refuses_a_folder_of_another_kind(tmp_path, capsys, kind):
    folder = _folder_of(kind, tmp_path)
    before = _snapshot(folder)
    assert main(["surface", "--out", str(folder), *SURFACE_CLI]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and f"a {kind.name} folder" in err and "--out" in err, err
    assert _snapshot(folder) == before


def test_an_interrupted_folder_is_recognised_by_its_marker(tmp_path):
    folder = tmp_path / "b"
    with pytest.raises(KeyboardInterrupt), formats.building(folder, formats.BAKE, resume=True):
        raise KeyboardInterrupt
    assert not folder.exists()
    assert formats.folder_kind(staging_path(folder)) == formats.BAKE.name
    with formats.building(folder, formats.BAKE, resume=True) as staging:   # resumed
        assert staging == staging_path(folder)
    assert formats.folder_kind(folder) == formats.BAKE.name


def test_a_foreign_manifest_is_refused(tmp_path):
    (tmp_path / "manifest.json").write_text(json.dumps({"name": "someone else's"}))
    with pytest.raises(CausticsError, match="a manifest.json of no caustics kind"):
        formats.check_out(tmp_path, formats.POOL)
    assert json.loads((tmp_path / "manifest.json").read_text()) == {"name": "someone else's"}
    assert not (tmp_path / formats.MARKER).exists()


@pytest.mark.parametrize("error", [RuntimeError, KeyboardInterrupt])
def test_a_failed_rebuild_keeps_the_old_folder_whole(tmp_path, error):
    folder = _folder_of(formats.POOL, tmp_path, made="old")
    before = _snapshot(folder)
    with pytest.raises(error), formats.building(folder, formats.POOL) as staging:
        (staging / "data.bin").write_bytes(b"new, half done")
        raise error("killed half way")
    assert _snapshot(folder) == before
    assert not staging_path(folder).exists()
    _folder_of(formats.POOL, tmp_path, made="new")
    assert (folder / "data.bin").read_bytes() == b"new"
    assert not (folder.parent / f".{folder.name}.old").exists()


def test_a_second_run_into_the_same_folder_is_refused_while_the_first_writes(tmp_path):
    folder = tmp_path / "p"
    with formats.building(folder, formats.POOL) as staging:
        (staging / "first").write_bytes(b"1")
        with pytest.raises(RunFailure, match="another caustics run is writing"), \
                formats.building(folder, formats.POOL):
            pass
    assert (folder / "first").read_bytes() == b"1"


def test_manifest_round_trip_declares_kind_and_version(tmp_path):
    folder = _folder_of(formats.POOL, tmp_path)
    doc = formats.read_manifest(folder, formats.POOL, "redo")
    assert doc == {"kind": "caustics-pool", "version": formats.POOL.version,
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
        formats.read_manifest(tmp_path, formats.POOL, "make it again")
    message = str(info.value)
    assert needle in message and "\n" not in message, message
