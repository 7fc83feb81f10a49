"""Map writes on background threads: the same bytes, the same errors, nothing half-written."""

from __future__ import annotations

import errno

import pytest

from caustics.bake.run import bake
from caustics.core.errors import RunFailure
from caustics.core.writer import BackgroundWriter
from caustics.io import atomic
from caustics.io.atomic import staging_path

from .golden import SMALL_BAKE
from .test_faults import _leftovers, _snapshot

TILES = (0, 5, 16)  # enough maps (18) to keep the queue full


@pytest.fixture(scope="module")
def in_turn(gl, tmp_path_factory):
    """A bake that writes every map before the next is rendered (no thread)."""
    out = tmp_path_factory.mktemp("in-turn") / "bake"
    bake(gl, SMALL_BAKE, out, tiles=TILES, writers=0)
    return out


@pytest.mark.parametrize("writers", [1, 3])
def test_background_writes_give_identical_files(gl, in_turn, tmp_path, writers):
    bake(gl, SMALL_BAKE, tmp_path / "bake", tiles=TILES, writers=writers)
    assert _snapshot(tmp_path / "bake") == _snapshot(in_turn)


def test_a_full_disk_in_the_writer_is_the_same_one_line_error(gl, in_turn, tmp_path,
                                                              monkeypatch):
    real_fsync, calls = atomic._fsync, []

    def full(path):
        calls.extend(["map"] if "caustic_v" in path.name else [])
        if len(calls) == 7:
            raise OSError(errno.ENOSPC, "No space left on device")
        real_fsync(path)

    monkeypatch.setattr(atomic, "_fsync", full)
    with pytest.raises(RunFailure, match=r"^disk full writing .*caustic_v\d{3}\.\d{4}\.exr: "
                       r"free space or choose another --out$"):
        bake(gl, SMALL_BAKE, tmp_path / "bake", tiles=TILES)
    maps = sorted((staging_path(tmp_path / "bake") / "maps").iterdir())
    assert len(maps) == 6, "no map is written after the failed one"
    assert not (tmp_path / "bake").exists()
    assert [p for p in tmp_path.rglob("*") if ".tmp-" in p.name] == [], "no half-written map"
    monkeypatch.setattr(atomic, "_fsync", real_fsync)
    bake(gl, SMALL_BAKE, tmp_path / "bake", tiles=TILES)  # resumes
    assert _snapshot(tmp_path / "bake") == _snapshot(in_turn) and _leftovers(tmp_path) == []


def test_an_interrupt_in_a_write_reaches_the_caller_and_stops_the_writes():
    written = []

    def write(item: int) -> None:
        if item == 2:
            raise KeyboardInterrupt
        written.append(item)

    writer = BackgroundWriter(write, threads=1)
    with pytest.raises(KeyboardInterrupt):
        with writer:
            for item in range(10):
                writer.put(item)
            writer.drain()
    assert written == [0, 1], "nothing after the interrupted write is written"


def test_close_waits_for_every_queued_write():
    written = []
    with BackgroundWriter(written.append, threads=2) as writer:
        for item in range(20):
            writer.put(item)
    assert sorted(written) == list(range(20))
