"""Tampered folders, property-based (hypothesis): every folder a command reads is
checked against its manifest, not trusted.

A hostile user edits a finished folder's manifest (a field deleted, a value
replaced by another type, a huge, negative or non-finite number, a name leading
outside the folder) or its files (one truncated, one swapped for another frame's
or replaced by a directory or a named pipe).  Reading it back through its typed
reader then either gives the same manifest or raises one CausticsError line, and
the commands that read it (``render pool``, ``export gltf``, ``FloorMapper``) end
with exit 0, 1 or 2 and one line: never a traceback, never a hang, never a file
from outside the folder in their output.  Derandomized, so CI runs the same cases.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from caustics.core.errors import CausticsError
from caustics.formats import gltf as gltf_format
from caustics.formats import pool as pool_format
from caustics.formats import render as render_format
from caustics.formats import surface as surface_format
from caustics.formats import tiles as tiles_format
from caustics.formats.bake import load_bake
from caustics.mapping.lookup import FloorMapper

from .conftest import cli
from .test_out_folders import BAKE, SURFACE

pytestmark = pytest.mark.fuzz

READERS = {"pool": pool_format.read_pool_manifest, "tiles": tiles_format.read_tiles_manifest,
           "render": render_format.read_render_manifest,
           "gltf": gltf_format.read_gltf_manifest, "surface": surface_format.read_surface_manifest,
           "bake": lambda folder: load_bake(folder).manifest}
MANIFESTS = {"tiles": "tiles.json"}
HOSTILE = [None, True, -1, 0, 2**70, 1e308, -1e-300, "", "../../etc/passwd", "/etc/passwd",
           "x" * 300, [], [0], {}, {"a": 1}, [[1, 2], [3]], "NaN"]
CASES = 100  # per folder kind: about 10 s each here


@pytest.fixture(scope="module")
def folders(tmp_path_factory) -> dict[str, Path]:
    """One small finished folder of every kind that a command reads."""
    root = tmp_path_factory.mktemp("tamper")
    steps = [("bake", [*BAKE]), ("surface", [*SURFACE]),
             ("pool", ["--bake", root / "bake", "--size", "2x2", "--frames", "0,1", "--quiet"]),
             ("render", ["pool", "--pool", root / "pool", "--size", "32x18", "--frames", "0",
                         "--no-video", "--quiet"]),
             ("tiles", ["tiles", "--bake", root / "bake", "--quiet"]),
             ("gltf", ["gltf", "--pool", root / "pool", "--quiet"])]
    commands = {"render": "render", "tiles": "export", "gltf": "export"}
    for kind, args in steps:
        code, err = cli(commands.get(kind, kind), *args, "--out", root / kind)
        assert code == 0, err
    return {kind: root / kind for kind, _ in steps}


def _paths(doc: object, prefix: tuple = ()) -> list[tuple]:
    """Every key path into a JSON value (dict keys and list indices), leaves last."""
    found = []
    if isinstance(doc, dict):
        for key, value in doc.items():
            found += [prefix + (key,), *_paths(value, prefix + (key,))]
    elif isinstance(doc, list):
        for index, value in enumerate(doc[:3]):  # a few entries of long lists
            found += [prefix + (index,), *_paths(value, prefix + (index,))]
    return found


def _edit(doc: dict, path: tuple, value: object, delete: bool) -> None:
    parent = doc
    for key in path[:-1]:
        parent = parent[key]
    if delete:
        del parent[path[-1]]
    else:
        parent[path[-1]] = value


def _copy(source: Path, tmp: Path) -> Path:
    target = tmp / source.name
    if target.exists():
        shutil.rmtree(target)
    shutil.copytree(source, target, symlinks=True)
    return target


def _one_line(exc: CausticsError) -> None:
    assert "\n" not in str(exc) and str(exc).strip(), repr(exc)


@pytest.mark.parametrize("kind", sorted(READERS))
def test_a_tampered_manifest_is_read_back_or_refused_in_one_line(folders, tmp_path_factory,
                                                                 kind):
    source = folders[kind]
    name = MANIFESTS.get(kind, "manifest.json")
    original = json.loads((source / name).read_text())
    paths = [p for p in _paths(original) if p[0] not in ("kind", "version")]
    work = tmp_path_factory.mktemp(f"tamper-{kind}")

    @settings(max_examples=CASES, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(path=st.sampled_from(paths), value=st.sampled_from(HOSTILE), delete=st.booleans())
    def check(path: tuple, value: object, delete: bool) -> None:
        folder = _copy(source, work)
        doc = json.loads(json.dumps(original))
        _edit(doc, path, value, delete)
        (folder / name).write_text(json.dumps(doc))
        try:
            READERS[kind](folder)
        except CausticsError as exc:
            _one_line(exc)

    check()


def test_a_name_leading_outside_the_folder_is_refused(folders, tmp_path):
    """A manifest entry naming a file outside the folder (by .., an absolute path, or a
    link inside the folder pointing out) is never read: export gltf used to copy a
    system file named there into pool.glb."""
    outside = tmp_path / "secret.png"
    outside.write_bytes((folders["pool"] / "floor.0000.png").read_bytes())
    for trick in ("../secret.png", str(outside), "link.png"):
        pool = _copy(folders["pool"], tmp_path / "work")
        os.symlink(outside, pool / "link.png")
        doc = json.loads((pool / "manifest.json").read_text())
        doc["files"][0]["floor_png"] = trick
        (pool / "manifest.json").write_text(json.dumps(doc))
        code, err = cli("export", "gltf", "--pool", pool, "--out", tmp_path / "g", "--quiet")
        lines = err.strip().splitlines()
        assert code == 2 and len(lines) == 1, (trick, err)
        assert "outside" in err or "not a file name inside" in err, err
        assert not (tmp_path / "g").exists()


@pytest.mark.parametrize("damage", ["truncated", "other frame", "directory", "fifo", "garbage"])
@pytest.mark.parametrize("reader", ["render pool", "export gltf", "floor mapper"])
def test_a_damaged_file_is_one_line(folders, tmp_path, gl, damage, reader):
    """A file of the folder cut short, swapped for another frame's, replaced by a
    directory, a named pipe (which would block) or garbage: the reader ends in one
    line, exit 1 or 2, and writes nothing."""
    kind = "tiles" if reader == "floor mapper" else "pool"
    folder = _copy(folders[kind], tmp_path / "work")
    victim, other = ((folder / "atlas.0000.png", folder / "atlas.0001.png") if kind == "tiles"
                     else (folder / "floor.0000.exr", folder / "floor.0001.exr"))
    if damage == "truncated":
        victim.write_bytes(victim.read_bytes()[:500])
    elif damage == "other frame":
        victim.write_bytes(other.read_bytes())
    elif damage == "directory":
        victim.unlink()
        victim.mkdir()
    elif damage == "fifo":
        victim.unlink()
        os.mkfifo(victim)
    else:
        victim.write_bytes(b"\x00garbage" * 100)
    out = tmp_path / "out"
    if reader == "floor mapper":
        with pytest.raises(CausticsError) as caught:
            FloorMapper(gl, folder, 0)
        _one_line(caught.value)
        return
    args = (["render", "pool", "--pool", folder, "--size", "32x18", "--frames", "0",
             "--no-video"] if reader == "render pool" else ["export", "gltf", "--pool", folder])
    code, err = cli(*args, "--out", out, "--quiet")
    assert code in (1, 2) and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


@pytest.mark.parametrize("field, index, shift", [("slot_px", 0, 8), ("water_slot_px", 1, 1),
                                                  ("offset_px", 0, 1), ("map_px", 1, 1)])
def test_a_moved_map_is_refused_not_drawn_elsewhere(folders, tmp_path, field, index, shift):
    """A variant's slot, water slot, offset or size moved by a pixel would change the
    light FloorMapper draws, silently: tiles.json must agree with the atlas's packing
    and with the table written from it."""
    tiles = _copy(folders["tiles"], tmp_path)
    doc = json.loads((tiles / "tiles.json").read_text())
    doc["variants"][1][field][index] += shift
    (tiles / "tiles.json").write_text(json.dumps(doc))
    with pytest.raises(CausticsError) as caught:
        tiles_format.read_tiles_manifest(tiles)
    _one_line(caught.value)
