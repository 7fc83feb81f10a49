"""Tampered folders, property-based (hypothesis): every folder a command reads is
checked against its manifest, not trusted.

A hostile user edits a finished folder's manifest (a field deleted, one added, a
value replaced by another type, a huge, negative or non-finite number, a name
leading outside the folder) or its files (one truncated, one swapped for another
frame's or replaced by a directory or a named pipe).  Reading it back through its
typed reader, for every folder kind (bake, surface, pool, tiles, render, gltf,
blender, web), then either gives exactly what was written (every field the reader
returns is the edited manifest's, and the bake parameters a reader makes of it are
the ones written) or raises one CausticsError line; and the commands that read a
folder (``render pool``, ``export gltf``, ``FloorMapper``) end with exit 0, 1 or 2
and one line: never a traceback, never a hang, never a file from outside the folder
in their output.  Derandomized, so CI runs the same cases.

The edits readers once got wrong (found by running every path, edit and value of
every kind once) are :data:`ONCE_WRONG`, each a test of its own, so they stay
fixed whatever the search samples.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from caustics import formats
from caustics.core.errors import CausticsError
from caustics.formats import blender as blender_format
from caustics.formats import gltf as gltf_format
from caustics.formats import pool as pool_format
from caustics.formats import render as render_format
from caustics.formats import surface as surface_format
from caustics.formats import tiles as tiles_format
from caustics.formats import web as web_format
from caustics.formats.bake import load_bake
from caustics.formats.schema import encode
from caustics.formats.tiles import TILES
from caustics.mapping.lookup import FloorMapper

from .conftest import cli
from .test_blender import needs_bpy
from .test_out_folders import BAKE, SURFACE

pytestmark = pytest.mark.fuzz


def _bake(folder: Path) -> tuple[object, dict]:
    bake = load_bake(folder)
    return bake.manifest, bake.params.to_dict()


def _made_from_bake(kind):
    """The ``kind`` folder's manifest, and the parameters it makes of the bake it records."""
    def read(folder: Path) -> tuple[object, dict]:
        manifest = formats.read_typed(folder, kind)
        return manifest, manifest.bake.bake_params().to_dict()
    return read


def _alone(kind):
    return lambda folder: (formats.read_typed(folder, kind), None)


# Each kind's reader -> (the manifest it returns, the bake parameters it makes of it,
# or None for a reader that makes none).
READERS = {"bake": _bake, "surface": _alone(surface_format.SURFACE),
           "pool": _made_from_bake(pool_format.POOL),
           "tiles": _made_from_bake(tiles_format.TILES),     # compressed, the default
           "tiles16": _made_from_bake(tiles_format.TILES),   # unorm16, with water
           "render": _alone(render_format.RENDER),
           "gltf": _alone(gltf_format.GLTF),
           "blender": _alone(blender_format.BLENDER),
           "web": _alone(web_format.WEB),        # of the unorm16 set: PNG atlases
           "webc": _alone(web_format.WEB)}       # of the compressed set: KTX2 atlases
PARAMS = {"bake": ("params",), "pool": ("bake", "params"), "tiles": ("bake", "params"),
          "tiles16": ("bake", "params")}
MANIFESTS = {"tiles": "tiles.json", "tiles16": "tiles.json"}
KINDS = [pytest.param(k, marks=needs_bpy) if k == "blender" else k for k in sorted(READERS)]
HOSTILE = [None, True, -1, 0, 2**70, 1e308, -1e-300, "", "../../etc/passwd", "/etc/passwd",
           "x" * 300, [], [0], {}, {"a": 1}, [[1, 2], [3]], "NaN"]
EDITS = ["replace", "delete", "add"]  # a value replaced, a field or entry deleted, one added
CASES = 200  # per folder kind: 1 to 8 s each here (the surface, of 102 files, slowest)

EXTRA = "caustics_extra"  # the name of a field an "add" edit puts in an object

def _derived(kind: str) -> list[tuple]:
    """The bake parameters' edits a ``kind`` folder once accepted unread: the derived
    focus_gain and amplitude_m (recomputed, so any value passed), an unknown field of
    the surface (dropped), a null kernel half-width (read as the default)."""
    params = PARAMS[kind]
    return [(kind, (*params, "focus_gain"), "replace", 2.0),
            (kind, (*params, "amplitude_m"), "replace", 2.0),
            (kind, (*params, "surface", "*"), "add", 2.0),
            (kind, (*params, "surface", "kernel_half_width"), "replace", None)]


# (kind, path ("*": the first key or index there), edit, value): each once raised
# another exception than a one-line CausticsError, or was accepted and read otherwise.
ONCE_WRONG = [
    *_derived("bake"), *_derived("pool"), *_derived("tiles"),
    ("tiles", ("corner_keys", "*"), "replace", []),     # max() of an empty key
    ("tiles", ("corner_keys", "*"), "add", []),
    ("tiles", ("tile_pixels",), "replace", 2**70),      # beyond the int32 table
    ("tiles", ("variants", "*", "offset_px", "*"), "replace", 2**70),
    ("tiles16", ("water", "columns"), "replace", 0),    # a slot modulo 0
    ("tiles", ("frames", "*", "scales", "*"), "replace", 2.0),  # a brighter slot
    ("bake", ("maps", "*", "file"), "replace", "x" * 300),  # too long to look up
    ("blender", ("loop_frames",), "replace", 2**70),    # list(range(2**70))
    ("blender", ("version",), "replace", True),         # True == 1
    ("web", ("loop_frames",), "replace", 2**70),
    ("web", ("version",), "replace", True),
]


# How each folder is made: the command, {kind} standing for that kind's folder.
STEPS = {"bake": ["bake", *BAKE], "surface": ["surface", *SURFACE],
         "pool": ["pool", "--bake", "{bake}", "--size", "2x2", "--quiet"],
         "render": ["render", "pool", "--pool", "{pool}", "--size", "32x18", "--frames", "0",
                    "--no-video", "--quiet"],
         "tiles": ["export", "tiles", "--bake", "{bake}", "--quiet"],   # compressed
         "tiles16": ["export", "tiles", "--bake", "{bake}", "--encoding", "unorm16", "--quiet"],
         "gltf": ["export", "gltf", "--pool", "{pool}", "--quiet"],
         "blender": ["export", "blender", "--pool", "{pool}", "--quiet"],
         "web": ["export", "web", "--pool", "{pool}", "--tiles", "{tiles16}", "--quiet"],
         "webc": ["export", "web", "--pool", "{pool}", "--tiles", "{tiles}", "--quiet"]}


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """``folders(kind)``: one small finished folder of that kind, made by the command
    line on first use (with the folders it is made from), so that a run of some kinds
    makes only theirs.  The pool holds its whole 3-frame loop, as the exports need."""
    root = tmp_path_factory.mktemp("tamper")
    made: dict[str, Path] = {}

    def folder(kind: str) -> Path:
        if kind not in made:
            args = [folder(a[1:-1]) if a.startswith("{") else a for a in STEPS[kind]]
            code, err = cli(*args, "--out", root / kind)
            assert code == 0, err
            made[kind] = root / kind
        return made[kind]

    return folder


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


def _edited(doc: dict, path: tuple, edit: str, value: object) -> dict:
    """A copy of ``doc`` with ``edit`` made at ``path``: the value there replaced by
    ``value``, deleted, or ``value`` added beside it (as the field :data:`EXTRA` of an
    object, at the end of a list)."""
    doc = json.loads(json.dumps(doc))
    parent = doc
    for key in path[:-1]:
        parent = parent[key]
    if edit == "replace":
        parent[path[-1]] = value
    elif edit == "delete":
        del parent[path[-1]]
    elif isinstance(parent, dict):
        parent[EXTRA] = value
    else:
        parent.append(value)
    return doc


def _same(a: object, b: object) -> bool:
    """JSON values equal as JSON means them: numbers by value (an integer read into a
    float field is the same number), true and false only as themselves."""
    if isinstance(a, bool) or isinstance(b, bool):
        return type(a) is type(b) and a == b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return a == b
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and a == b


def _at(doc: object, path: tuple) -> object:
    for key in path:
        doc = doc[key]
    return doc


def _one_line(exc: CausticsError) -> None:
    assert "\n" not in str(exc) and str(exc).strip(), repr(exc)


def _read_back(kind: str, folder: Path, original: dict, doc: dict, path: tuple,
               edit: str) -> str:
    """Read ``folder``, whose manifest is now ``doc`` (``original`` edited at ``path``):
    "refused" (one CausticsError line) or "read back" (exactly what ``doc`` says);
    AssertionError, or the reader's own exception, for anything else."""
    try:
        manifest, params = READERS[kind](folder)
    except CausticsError as exc:
        _one_line(exc)
        return "refused"
    header = ("kind", "version")
    assert all(_same(doc.get(k), original[k]) for k in header), \
        f"{kind}: {path} {edit} accepted: {[doc.get(k) for k in header]} read as the kind's"
    written = {k: v for k, v in doc.items() if k not in header}
    readings = [written]
    if edit == "delete" and isinstance(_at(original, path[:-1]), dict):
        # A field left out reads as null (optional fields may be: older writers did).
        readings.append(_edited(written, path, "replace", None))
    got = encode(manifest)
    assert any(_same(got, r) for r in readings), \
        f"{kind}: {path} {edit} accepted but read back otherwise: {_diff(got, written)}"
    if params is not None:
        # A parameter left out may read as its default, if that is the value it had.
        assert _same(params, _at(written, PARAMS[kind])) or (
            edit == "delete" and _same(params, _at(original, PARAMS[kind]))), \
            f"{kind}: {path} {edit} accepted, but the reader's bake parameters are " \
            f"otherwise: {_diff(params, _at(written, PARAMS[kind]))}"
    return "read back"


def _diff(got: object, written: object, where: str = "") -> str:
    """Where ``got`` first differs from ``written``, for messages."""
    if isinstance(got, dict) and isinstance(written, dict):
        for key in sorted(got.keys() | written.keys(), key=str):
            if key not in got or key not in written or not _same(got[key], written[key]):
                return _diff(got.get(key), written.get(key), f"{where}.{key}")
    return f"{where or 'manifest'}: {got!r:.80} read, {written!r:.80} written"


def _matches(pattern: tuple, path: tuple) -> bool:
    return len(pattern) == len(path) and all(p in (q, "*") for p, q in zip(pattern, path,
                                                                            strict=True))


@pytest.fixture
def tampered(folders, tmp_path):
    """``tampered(kind)``: a copy of that kind's folder, its manifest's name, and the
    manifest as written; each edit rewrites only the copy's manifest."""
    def copy(kind: str) -> tuple[Path, str, dict]:
        source = folders(kind)
        name = MANIFESTS.get(kind, "manifest.json")
        return _copy(source, tmp_path), name, json.loads((source / name).read_text())
    return copy


@pytest.mark.parametrize("kind", KINDS)
def test_a_folder_as_written_is_read_back_exactly(tampered, kind):
    """What the comparison of the tampered cases rests on: the folder as its command
    wrote it reads back field for field, bake parameters included."""
    folder, name, original = tampered(kind)
    assert _read_back(kind, folder, original, original, (), "none") == "read back"


@pytest.mark.parametrize("kind", KINDS)
def test_a_tampered_manifest_is_read_back_exactly_or_refused_in_one_line(tampered, kind):
    """One field (or list entry) of the manifest replaced by a hostile value, deleted,
    or given a hostile sibling: the reader refuses it in one CausticsError line, or
    returns exactly the edited manifest; any other exception fails."""
    folder, name, original = tampered(kind)
    paths = _paths(original)

    @settings(max_examples=CASES, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.function_scoped_fixture])
    @given(path=st.sampled_from(paths), edit=st.sampled_from(EDITS),
           value=st.sampled_from(HOSTILE))
    def check(path: tuple, edit: str, value: object) -> None:
        doc = _edited(original, path, edit, value)
        (folder / name).write_text(json.dumps(doc))
        _read_back(kind, folder, original, doc, path, edit)

    check()


@pytest.mark.parametrize("kind, pattern, edit, value", [
    pytest.param(k, pattern, e, v, marks=[needs_bpy] if k == "blender" else [],
                 id=f"{k}-{'.'.join(map(str, pattern))}-{e}-{json.dumps(v)[:12]}")
    for k, pattern, e, v in ONCE_WRONG])
def test_an_edit_once_wrong_is_read_back_exactly_or_refused_in_one_line(tampered, kind, pattern,
                                                                       edit, value):
    """Each of :data:`ONCE_WRONG` at the first path it matches."""
    folder, name, original = tampered(kind)
    path = next(p for p in _paths(original) if _matches(pattern, p))
    doc = _edited(original, path, edit, value)
    (folder / name).write_text(json.dumps(doc))
    assert _read_back(kind, folder, original, doc, path, edit) in ("refused", "read back")


def _copy(source: Path, tmp: Path) -> Path:
    target = tmp / source.name
    if target.exists():
        shutil.rmtree(target)
    shutil.copytree(source, target, symlinks=True)
    return target



def test_a_name_leading_outside_the_folder_is_refused(folders, tmp_path):
    """A manifest entry naming a file outside the folder (by .., an absolute path, or a
    link inside the folder pointing out) is never read: export gltf used to copy a
    system file named there into pool.glb."""
    outside = tmp_path / "secret.png"
    outside.write_bytes((folders("pool") / "floor.0000.png").read_bytes())
    for trick in ("../secret.png", str(outside), "link.png"):
        pool = _copy(folders("pool"), tmp_path / "work")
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
@pytest.mark.parametrize("reader", ["render pool", "export gltf", "floor mapper",
                                    "floor mapper, unorm16"])
def test_a_damaged_file_is_one_line(folders, tmp_path, gl, damage, reader):
    """A file of the folder cut short, swapped for another frame's, replaced by a
    directory, a named pipe (which would block) or garbage: the reader ends in one
    line, exit 1 or 2, and writes nothing."""
    kind = {"floor mapper": "tiles", "floor mapper, unorm16": "tiles16"}.get(reader, "pool")
    folder = _copy(folders(kind), tmp_path / "work")
    victim, other = {"tiles": ("atlas.bc4.ktx2", "atlas.eac_r11.ktx2"),
                     "tiles16": ("atlas.0000.png", "atlas.0001.png"),
                     "pool": ("floor.0000.exr", "floor.0001.exr")}[kind]
    victim, other = folder / victim, folder / other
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
    if reader.startswith("floor mapper"):
        with pytest.raises(CausticsError) as caught:
            FloorMapper(gl, folder, 0)
        _one_line(caught.value)
        return
    args = (["render", "pool", "--pool", folder, "--size", "32x18", "--frames", "0",
             "--no-video"] if reader == "render pool" else ["export", "gltf", "--pool", folder])
    code, err = cli(*args, "--out", out, "--quiet")
    assert code in (1, 2) and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


@pytest.mark.parametrize("kind", ["tiles", "tiles16"])
@pytest.mark.parametrize("field, index, shift", [("slot_px", 0, 8), ("water_slot_px", 1, 1),
                                                  ("offset_px", 0, 1), ("map_px", 1, 1)])
def test_a_moved_map_is_refused_not_drawn_elsewhere(folders, tmp_path, field, index, shift,
                                                    kind):
    """A variant's slot, water slot, offset or size moved by a pixel would change the
    light FloorMapper draws, silently: tiles.json must agree with the atlas's packing
    and with the table written from it."""
    tiles = _copy(folders(kind), tmp_path)
    doc = json.loads((tiles / "tiles.json").read_text())
    doc["variants"][1][field][index] += shift
    (tiles / "tiles.json").write_text(json.dumps(doc))
    with pytest.raises(CausticsError) as caught:
        formats.read_typed(tiles, TILES)
    _one_line(caught.value)
