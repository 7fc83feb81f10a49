"""Tiled, mip-mapped OpenEXR images of any size, written a block at a time.

A floor of any size is made in chunks (:mod:`caustics.pool`), so it is written
as a tiled OpenEXR with every MIP level (ROUND_DOWN: level k is
``max(1, size >> k)``, each pixel the mean of the 2 x 2 pixels below it), which
is what a renderer or ``oiiotool``/``maketx`` reads without loading the whole
image.  OpenImageIO writes it; OpenEXR's Python bindings write whole images only.

Memory does not depend on the image's area: level 0 arrives in blocks that are
written as tiles at once (line order randomY, so OpenEXR buffers none), and each
block is box-filtered into level 1, kept in an unlinked scratch file beside the
output (raw float32, a quarter of the image).  When level 0 is complete, each
coarser level is read back from its scratch file in square blocks, written, and
filtered into the next scratch file.  Pixels are float32 ("FLOAT"), so a floor
reads back bit for bit; images are ``[row, col]``, row 0 the top (EXR y = 0).
A scratch file that cannot be written (a full disk) is a one-line error through
:func:`caustics.io.atomic.os_error`, and the writer drops its scratch files at once.

Output is deterministic (no time stamp) and atomic: written to a temporary
sibling, renamed by the caller's :func:`caustics.io.atomic.atomic_path`.

:func:`read_spec` reads any OpenEXR's size and channels from its header alone, so
that a reader can refuse an input before decoding it.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType

import numpy as np

from caustics.core.errors import CausticsError, RunFailure
from caustics.core.interrupts import deferred
from caustics.io.atomic import os_error

TILE = 64     # pixels: the EXR tiles' side (OpenEXR's and maketx's default)
BLOCK = 1024  # pixels: the side of the square blocks coarser levels are made in


def load_oiio() -> ModuleType:
    """OpenImageIO, imported when a floor is first written or read, not at every
    command's start.  The import holds Ctrl-C and SIGTERM until it is done: one
    landing inside its native module's initialisation aborted the interpreter
    ("Critical nanobind error", SIGABRT) instead of exiting 130 or 143."""
    with deferred():
        import OpenImageIO

    # Its reader refuses images wider than 1,048,576 px as "possibly corrupt" by
    # default; caustics' floors reach the whole tiling (2^24 cells of map pixels).
    OpenImageIO.attribute("limits:resolution", 2**31 - 1)
    return OpenImageIO


def level_sizes(width: int, height: int) -> list[tuple[int, int]]:
    """(width, height) of every MIP level, level 0 first, down to 1 x 1."""
    sizes = [(width, height)]
    while max(sizes[-1]) > 1:
        w, h = sizes[-1]
        sizes.append((max(1, w // 2), max(1, h // 2)))
    return sizes


def fitting_level(width: int, height: int, max_side: int) -> int:
    """The first MIP level of a ``width`` x ``height`` image at most ``max_side`` a side."""
    return next(k for k, size in enumerate(level_sizes(width, height))
                if max(size) <= max_side)


def downsample(image: np.ndarray) -> np.ndarray:
    """The next level of a block with even sides (or a side of 1): 2 x 2 means."""
    h, w = image.shape[:2]
    fy, fx = min(2, h), min(2, w)
    blocks = image[: h // fy * fy, : w // fx * fx].reshape(h // fy, fy, w // fx, fx, -1)
    return blocks.mean(axis=(1, 3), dtype=np.float64).astype(np.float32)


class _Scratch:
    """One level as raw float32 rows in an unlinked file: blocks in, blocks out."""

    def __init__(self, folder: Path, width: int, height: int, channels: int) -> None:
        self.width, self.height, self.channels = width, height, channels
        self.file = tempfile.TemporaryFile(dir=folder, prefix=".mip-")
        self.file.truncate(width * height * channels * 4)

    def _offset(self, x: int, y: int) -> int:
        return (y * self.width + x) * self.channels * 4

    def write(self, x: int, y: int, block: np.ndarray) -> None:
        rows = np.ascontiguousarray(block, dtype=np.float32).reshape(block.shape[0], -1)
        for r, row in enumerate(rows):
            os.pwrite(self.file.fileno(), row.tobytes(), self._offset(x, y + r))

    def read(self, x: int, y: int, w: int, h: int) -> np.ndarray:
        size = w * self.channels * 4
        rows = [os.pread(self.file.fileno(), size, self._offset(x, y + r)) for r in range(h)]
        return np.frombuffer(b"".join(rows), np.float32).reshape(h, w, self.channels)

    def close(self) -> None:
        self.file.close()


class TiledExrWriter:
    """Writes ``path`` (a temporary name; rename it when :meth:`close` returns).

    Give level 0 in blocks with :meth:`add`: any order, each block's corner at
    even coordinates, together covering the image once.  ``attributes`` are
    header entries (str, int or float).  A write that fails raises a one-line
    :class:`~caustics.core.errors.CausticsError` (a full disk: RunFailure, exit 1);
    after one, call only :meth:`abort`.
    """

    def __init__(self, path: Path, width: int, height: int, channels: tuple[str, ...],
                 attributes: Mapping[str, object]) -> None:
        self.path, self.names = Path(path), tuple(channels)
        self.sizes = level_sizes(width, height)
        self.attributes = dict(attributes)
        self.next: _Scratch | None = None  # the scratch file of the next level down
        self.oiio = load_oiio()
        self.out = self.oiio.ImageOutput.create("openexr")  # the temporary name has no .exr
        if self.out is None:
            raise RunFailure(f"OpenImageIO cannot write {self.path}: {self.oiio.geterror()}")
        self._open(0, "Create")
        with self._scratch_errors():
            self.next = self._scratch(1)

    def _spec(self, level: int) -> object:
        width, height = self.sizes[level]
        spec = self.oiio.ImageSpec(width, height, len(self.names), "float")
        spec.channelnames = self.names
        spec.tile_width = spec.tile_height = TILE
        spec.attribute("compression", "zip")
        spec.attribute("openexr:lineOrder", "randomY")  # tiles as they come, none buffered
        spec.attribute("textureformat", "Plain Texture")  # MIPMAP_LEVELS
        spec.attribute("openexr:roundingmode", 0)          # ROUND_DOWN
        for key, value in self.attributes.items():
            spec.attribute(key, value)
        spec.attribute("DateTime", "")  # none written: the same floor, the same bytes
        return spec

    def _open(self, level: int, mode: str) -> None:
        if not self.out.open(str(self.path), self._spec(level), mode):
            raise self._failure("open")

    def _failure(self, what: str) -> RunFailure:
        return RunFailure(f"writing {self.path} failed ({what}): {self.out.geterror()}: "
                          "check the free disk space")

    @contextmanager
    def _scratch_errors(self) -> Iterator[None]:
        """An OSError of a scratch file (ENOSPC: the disk is full) as the one-line error
        of :func:`caustics.io.atomic.os_error`, the writer aborted: its scratch files
        closed, so their space is freed at once (they have no name to remove)."""
        try:
            yield
        except OSError as exc:
            self.abort()
            raise os_error(exc, self.path) from exc

    def _scratch(self, level: int) -> _Scratch | None:
        if level >= len(self.sizes):
            return None
        return _Scratch(self.path.parent, *self.sizes[level], len(self.names))

    def add(self, x: int, y: int, block: np.ndarray) -> None:
        """Level-0 pixels [y, y + rows) x [x, x + cols) (float32, (rows, cols[, C])):
        x and y multiples of :data:`TILE`, the block whole tiles or up to the edge."""
        if x % TILE or y % TILE:
            raise ValueError(f"block at ({x}, {y}) is not on the {TILE}-pixel tile grid")
        self._write(0, x, y, block.reshape(block.shape[0], block.shape[1], -1))

    def _write(self, level: int, x: int, y: int, block: np.ndarray) -> None:
        h, w = block.shape[:2]
        pixels = np.ascontiguousarray(block, dtype=np.float32)
        if not self.out.write_tiles(x, x + w, y, y + h, 0, 1, pixels):
            raise self._failure(f"level {level} tiles")
        if self.next is not None:
            below = downsample(pixels)
            nw, nh = self.next.width, self.next.height
            below = below[: max(0, min(below.shape[0], nh - y // 2)),
                          : max(0, min(below.shape[1], nw - x // 2))]
            if below.size:
                with self._scratch_errors():
                    self.next.write(x // 2, y // 2, below)

    def close(self) -> None:
        """Write every coarser level from the one before, then close the file."""
        try:
            for level in range(1, len(self.sizes)):
                source = self.next
                try:  # source is closed however this level ends (abort() has self.next)
                    with self._scratch_errors():
                        self.next = self._scratch(level + 1)
                    self._open(level, "AppendMIPLevel")
                    for x, y, w, h in blocks(*self.sizes[level]):
                        with self._scratch_errors():
                            pixels = source.read(x, y, w, h)
                        self._write(level, x, y, pixels)
                finally:
                    source.close()
            if not self.out.close():
                raise self._failure("close")
        finally:
            self.abort()

    def abort(self) -> None:
        """Drop the scratch files and the writer (the caller removes the temporary
        output); again is harmless."""
        if self.next is not None:
            self.next.close()
            self.next = None
        # OpenImageIO flushes a file's last bytes only when its writer is destroyed:
        # drop it before anyone reads (or fsyncs) the file.
        self.out = None


def blocks(width: int, height: int, side: int = BLOCK) -> Iterator[tuple[int, int, int, int]]:
    """(x, y, w, h) of the square blocks of ``side`` covering an image, row by row."""
    for y in range(0, height, side):
        for x in range(0, width, side):
            yield x, y, min(side, width - x), min(side, height - y)


def read_spec(path: Path, what: str = "image") -> tuple[int, int, tuple[str, ...]]:
    """(width, height, channel names) of an OpenEXR file's first image, from its
    header alone: no pixel is decoded, so a reader can refuse a huge image or the
    wrong channels before it allocates.  A file OpenImageIO cannot open, or one that
    is no OpenEXR, is a one-line :class:`CausticsError` naming ``what`` and ``path``."""
    oiio = load_oiio()
    image = oiio.ImageInput.open(str(path))
    if image is None:
        # Its message can run over lines; the first names the problem.
        reason = (oiio.geterror().strip().splitlines() or ["unreadable header"])[0]
        raise CausticsError(f"{what} {path} cannot be read as OpenEXR ({reason}): give a "
                            "whole, uncorrupted .exr file")
    try:
        if image.format_name() != "openexr":  # OpenImageIO opens a PNG named .exr too
            raise CausticsError(f"{what} {path} is not an OpenEXR file (it holds "
                                f"{image.format_name()}): give an .exr file, or name it "
                                "for what it is")
        spec = image.spec()
        return spec.width, spec.height, tuple(spec.channelnames)
    finally:
        image.close()


def read_level(path: Path, level: int, rows: tuple[int, int] | None = None) -> np.ndarray:
    """MIP level ``level`` of a tiled EXR (float32, (rows, cols, C)); ``rows`` = (first,
    end) reads a band of it only (first a multiple of :data:`TILE`, end too or the
    level's height)."""
    oiio = load_oiio()
    image = oiio.ImageInput.open(str(path))
    if image is None:  # its first line: OpenImageIO adds advice lines
        reason = (oiio.geterror().strip().splitlines() or ["unreadable"])[0]
        raise RunFailure(f"OpenImageIO cannot read {path}: {reason}")
    try:
        if not image.seek_subimage(0, level):
            raise RunFailure(f"{path} has no MIP level {level}")
        spec = image.spec()
        first, end = rows if rows is not None else (0, spec.height)
        pixels = image.read_tiles(0, level, 0, spec.width, first, end, 0, 1, 0,
                                  spec.nchannels, "float")
        if pixels is None:
            raise RunFailure(f"reading {path} failed: {image.geterror()}")
        return np.asarray(pixels, np.float32).reshape(end - first, spec.width, spec.nchannels)
    finally:
        image.close()
