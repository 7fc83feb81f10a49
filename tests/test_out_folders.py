"""Nothing a user owns is ever deleted: every command that writes a folder replaces
only a folder caustics wrote itself.

A non-empty folder without a caustics marker, a broken or looping symbolic link, a
user's folder that happens to sit where the hidden staging folder goes: each is
refused with one line and exit 2, and every file in it stays byte for byte.
"""

from __future__ import annotations

import json
import os
import shutil
import stat
from pathlib import Path

import pytest

from .conftest import cli

# A bake of about a second on CPU GL (17 tiles x 2 frames of 8 px), and its small pool.
BAKE = ["--tile-res", "8", "--frames", "3", "--min-wavelength", "0.3", "--loop-seconds",
        "0.5", "--quiet"]
SURFACE = ["--tile-res", "8", "--frames", "3", "--min-wavelength", "0.3", "--loop-seconds",
           "0.5", "--amplitude", "0.002", "--quiet"]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    """One small bake, its unorm16 tiles export (the page's) and a small pool of it
    (its whole loop, with walls and surface)."""
    root = tmp_path_factory.mktemp("inputs")
    assert cli("bake", *BAKE, "--out", root / "bake")[0] == 0
    assert cli("export", "tiles", "--bake", root / "bake", "--encoding", "unorm16", "--quiet",
               "--out", root / "tiles")[0] == 0
    assert cli("pool", "--bake", root / "bake", "--size", "2x2", "--quiet", "--out",
               root / "pool")[0] == 0
    return {"bake": root / "bake", "pool": root / "pool", "tiles": root / "tiles"}


def commands(inputs: dict[str, Path]) -> dict[str, list]:
    """Every command that writes a folder, without its --out."""
    return {
        "bake": ["bake", *BAKE],
        "surface": ["surface", *SURFACE],
        "pool": ["pool", "--bake", inputs["bake"], "--size", "2x2", "--frames", "0",
                 "--quiet"],
        "render pool": ["render", "pool", "--pool", inputs["pool"], "--size", "32x18",
                        "--frames", "0", "--no-video", "--quiet"],
        "render ocean": ["render", "ocean", "--bake", inputs["bake"], "--size", "32x18",
                         "--tiles", "2x2", "--frames", "0", "--no-video", "--quiet"],
        "export tiles": ["export", "tiles", "--bake", inputs["bake"], "--quiet"],
        "export gltf": ["export", "gltf", "--pool", inputs["pool"], "--quiet"],
        "export web": ["export", "web", "--pool", inputs["pool"], "--tiles", inputs["tiles"],
                       "--quiet"],
    }


COMMANDS = list(commands({"bake": Path(), "pool": Path(), "tiles": Path()}))


def _snapshot(folder: Path) -> dict[Path, bytes]:
    return {p.relative_to(folder): p.read_bytes() for p in folder.rglob("*") if p.is_file()}


def _refused(args: list, *words: str) -> str:
    code, err = cli(*args)
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    for word in words:
        assert word in lines[0], (word, lines[0])
    return lines[0]


@pytest.mark.parametrize("command,force", [(c, False) for c in COMMANDS] + [("bake", True)])
def test_a_users_folder_is_never_replaced(inputs, tmp_path, command, force):
    """The reported loss: ``mkdir d; echo precious > d/notes.txt; caustics surface
    --out d`` exited 0 with notes.txt gone.  Refused now, whatever --force says."""
    mine = tmp_path / "d"
    (mine / "sub").mkdir(parents=True)
    (mine / "notes.txt").write_text("precious")
    (mine / "sub" / "more.txt").write_text("also mine")
    before = _snapshot(mine)
    _refused([*commands(inputs)[command], "--out", mine, *(["--force"] if force else [])],
             str(mine), "notes.txt", "did not write it")
    assert _snapshot(mine) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"], "nothing beside it either"


@pytest.mark.parametrize("command", COMMANDS)
def test_a_broken_link_is_refused_not_created(inputs, tmp_path, command):
    link = tmp_path / "out"
    link.symlink_to(tmp_path / "nowhere" / "deep" / "target")
    _refused([*commands(inputs)[command], "--out", link], "broken symbolic link")
    assert not (tmp_path / "nowhere").exists(), "its target's parents are not made"


@pytest.mark.parametrize("command", COMMANDS)
def test_a_looping_link_is_refused(inputs, tmp_path, command):
    (tmp_path / "a").symlink_to(tmp_path / "b")
    (tmp_path / "b").symlink_to(tmp_path / "a")
    _refused([*commands(inputs)[command], "--out", tmp_path / "a"], "loops")


def test_a_link_to_a_users_folder_is_refused(inputs, tmp_path):
    mine = tmp_path / "home"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    (tmp_path / "out").symlink_to(mine)
    _refused([*commands(inputs)["surface"], "--out", tmp_path / "out"], "thesis.tex")
    assert (mine / "thesis.tex").read_text() == "precious"


def test_a_link_to_a_caustics_folder_is_replaced_through_the_link(inputs, tmp_path):
    target = tmp_path / "real"
    assert cli(*commands(inputs)["surface"], "--out", target)[0] == 0
    (tmp_path / "out").symlink_to(target)
    assert cli(*commands(inputs)["surface"], "--out", tmp_path / "out")[0] == 0
    assert (tmp_path / "out").is_symlink() and (target / "manifest.json").is_file()


@pytest.mark.parametrize("hidden", [".out.partial", ".out.old"])
@pytest.mark.parametrize("what", ["folder", "empty folder", "link"])
def test_a_users_folder_where_the_staging_goes_is_kept(inputs, tmp_path, hidden, what):
    """The reported loss: an empty ``.NAME.old`` beside --out was removed; a linked one
    got an error naming ``.NAME.partial``."""
    mine = tmp_path / hidden
    if what == "link":
        (tmp_path / "elsewhere").mkdir()
        (tmp_path / "elsewhere" / "notes.txt").write_text("precious")
        mine.symlink_to(tmp_path / "elsewhere")
    else:
        mine.mkdir()
        if what == "folder":
            (mine / "notes.txt").write_text("precious")
    for _ in range(2):  # as a new --out and as one caustics wrote
        _refused([*commands(inputs)["surface"], "--out", tmp_path / "out"], hidden,
                 "in the way")
        assert mine.is_symlink() == (what == "link") and mine.is_dir()
        assert [p.name for p in mine.iterdir()] == ([] if what == "empty folder"
                                                   else ["notes.txt"])
        os.rename(mine, tmp_path / "aside")
        assert cli(*commands(inputs)["surface"], "--out", tmp_path / "out")[0] == 0
        os.rename(tmp_path / "aside", mine)


@pytest.mark.parametrize("what", ["file", "empty file", "fifo", "link"])
@pytest.mark.parametrize("beside", ["out", "input"])
def test_a_users_file_named_like_a_lock_is_kept(inputs, tmp_path, what, beside):
    """The reported loss: ``echo mine > d/.pool2.lock; caustics pool --bake B --out
    d/pool2`` removed the user's file (a FIFO too), beside --out or beside an input."""
    bake = tmp_path / "bake"
    shutil.copytree(inputs["bake"], bake)
    lock = tmp_path / (".pool2.lock" if beside == "out" else ".bake.lock")
    if what == "fifo":
        os.mkfifo(lock)
    elif what == "link":
        lock.symlink_to(tmp_path / "target")
        (tmp_path / "target").write_text("mine")
    else:
        lock.write_text("" if what == "empty file" else "mine")
    args = ["pool", "--bake", bake, "--size", "2x2", "--frames", "0", "--quiet",
            "--out", tmp_path / "pool2"]
    _refused(args, lock.name, "caustics did not make it")
    assert os.path.lexists(lock) and not (tmp_path / "pool2").exists()
    if what in ("file", "empty file"):
        assert lock.read_text() == ("" if what == "empty file" else "mine")
    assert (what == "fifo") == stat.S_ISFIFO(lock.lstat().st_mode)
    assert (what == "link") == lock.is_symlink()
    lock.unlink()
    assert cli(*args)[0] == 0
    assert not list(tmp_path.glob(".*.lock")), "caustics' own locks go"


@pytest.mark.slow   # every command three times: about 25 s
@pytest.mark.parametrize("command", COMMANDS)
def test_what_a_user_adds_to_a_caustics_folder_is_refused_then_moved_aside(inputs, tmp_path,
                                                                           command):
    """The reported loss: ``cp -a pool mypool; echo x > mypool/notes.txt; caustics pool
    ... --out mypool`` deleted notes.txt without a word.  A file, a subfolder and an
    edited file are refused by name; --force moves them into OUT.kept and says so."""
    out = tmp_path / "out"
    args = [*commands(inputs)[command], "--out", out]
    code, err = cli(*args)
    assert code == 0, err
    edited = min(p for p in out.rglob("*") if p.is_file() and p.name != ".caustics-kind")
    edited.write_bytes(edited.read_bytes() + b"edited")
    (out / "notes.txt").write_text("mine")
    (out / "mine").mkdir()
    (out / "mine" / "a.txt").write_text("also mine")
    before = _snapshot(out)
    _refused(args, "was not written by caustics", "--force", "2 more")
    assert _snapshot(out) == before
    code, err = cli(*args, "--force")
    assert code == 0, err
    kept = tmp_path / "out.kept"
    assert f"into {kept}" in err
    assert (kept / "notes.txt").read_text() == "mine"
    assert (kept / "mine" / "a.txt").read_text() == "also mine"
    assert (kept / edited.relative_to(out)).read_bytes() == before[edited.relative_to(out)]
    assert not (out / "notes.txt").exists() and not (out / "mine").exists()
    assert edited.read_bytes() != before[edited.relative_to(out)], "made again"
    assert cli(*args)[0] == 0, "the new folder holds only what caustics wrote"


@pytest.mark.slow   # two exports and bakes: 43 s of the quick tier's time
@pytest.mark.parametrize("command", ["export tiles", "bake"])
def test_an_older_caustics_folder_is_refused_then_kept_whole(inputs, tmp_path, command):
    """A folder an older caustics wrote lists no files in its marker, so a user's file
    in it cannot be told from caustics' own: refused, and --force keeps all of it."""
    out = tmp_path / "out"
    args = [*commands(inputs)[command], "--out", out]
    assert cli(*args)[0] == 0
    marker = out / ".caustics-kind"
    doc = json.loads(marker.read_text())
    del doc["files"]
    marker.write_text(json.dumps(doc))
    (out / "notes.txt").write_text("mine")
    before = _snapshot(out)
    _refused(args, "written by an older caustics", "--force")
    assert _snapshot(out) == before
    code, err = cli(*args, "--force")
    assert code == 0 and "out.kept" in err, err
    assert (tmp_path / "out.kept" / "notes.txt").read_text() == "mine"
    assert cli(*args)[0] == 0, "the new folder lists its files"


@pytest.mark.slow
@pytest.mark.parametrize("command", ["surface", "bake"])
def test_an_empty_folder_and_a_folder_caustics_wrote_are_replaced(inputs, tmp_path, command):
    out = tmp_path / "out"
    out.mkdir()
    args = [*commands(inputs)[command], "--out", out]
    assert cli(*args)[0] == 0
    assert (out / "manifest.json").is_file()
    assert cli(*args, *(["--force"] if command == "bake" else []))[0] == 0
    assert [n for n in os.listdir(tmp_path) if not n.endswith(".lock")] == ["out"]


READERS = {"pool": "bake", "render pool": "pool", "render ocean": "bake",
           "export tiles": "bake", "export gltf": "pool", "export web": "pool"}


@pytest.mark.parametrize("command", list(READERS))
@pytest.mark.parametrize("where,relation", [("input", "is"), ("parent", "holds"),
                                            ("inside", "is inside")])
def test_out_is_never_the_input_its_parent_or_inside_it(inputs, tmp_path, command, where,
                                                         relation):
    """The reported loss: ``caustics pool --bake out/bake --out out`` deleted the bake,
    and ``export gltf --pool o/pool --out o`` the pool.  One check for every command."""
    source = tmp_path / "work" / READERS[command]
    shutil.copytree(inputs[READERS[command]], source)
    before = _snapshot(source.parent)
    out = {"input": source, "parent": source.parent, "inside": source / "sub"}[where]
    args = commands({**inputs, READERS[command]: source})[command]
    _refused([*args, "--out", out], f"--out {out} {relation} the input folder {source}")
    assert _snapshot(source.parent) == before, "the input is byte-identical"


def test_an_input_named_through_a_link_is_recognised(inputs, tmp_path):
    (tmp_path / "link").symlink_to(inputs["bake"].parent)
    _refused([*commands(inputs)["pool"], "--out", tmp_path / "link" / "bake"],
             "is the input folder")


# --- readers and writers of one folder at once ----------------------------------------


def test_no_lock_file_stays_beside_a_folder_or_its_input(inputs, tmp_path):
    """The last holder of a folder's lock removes the lock file: a finished run leaves
    nothing beside its --out or its input."""
    out = tmp_path / "render"
    code, err = cli(*commands(inputs)["render pool"], "--out", out)
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["render"]
    assert not list(inputs["pool"].parent.glob(".*.lock"))


def test_a_folder_being_read_is_not_rebuilt(inputs, tmp_path):
    """A pool being rendered is not replaced under the render (it would give frames of
    both): the rebuild is refused at once, exit 1, the pool byte-identical; a second
    reader at the same time is welcome."""
    from caustics import formats

    before = _snapshot(inputs["pool"])
    with formats.reading(inputs["pool"]):
        with formats.reading(inputs["pool"]):  # two readers at once
            code, err = cli("pool", "--bake", inputs["bake"], "--size", "2x2", "--frames",
                             "0", "--quiet", "--out", inputs["pool"])
    assert code == 1 and "writing or reading" in err and len(err.strip().splitlines()) == 1
    assert _snapshot(inputs["pool"]) == before
    assert not list(inputs["pool"].parent.glob(".*.lock"))


def test_a_folder_being_written_is_not_read(inputs, tmp_path):
    """A pool being rebuilt is not read half old, half new: the render is refused at
    once, exit 1, and writes nothing."""
    from caustics.io.atomic import folder_lock

    with folder_lock(inputs["pool"].resolve()):
        code, err = cli(*commands(inputs)["render pool"], "--out", tmp_path / "render")
    assert code == 1 and "is writing" in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "render").exists()
