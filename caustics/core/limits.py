"""Resource limits every command checks before it allocates or writes.

A size a user gives (a tiling, a surface grid, a map, a pool floor, a PNG) is
turned into an estimate of the memory its work holds at once, and refused in one
line when the estimate exceeds :data:`MEMORY_BUDGET`.  The estimates are upper
bounds of the large arrays (numpy and GL buffers), measured against the peak
resident memory of real runs; they leave out the interpreter and the GL driver
(about 300 MiB).

An input file is checked to be a regular file (:func:`regular_file`) before it is
opened, because a named pipe or a device given as an input never ends: reading
it blocks forever or fills memory.
"""

from __future__ import annotations

import operator
import os
import stat
from pathlib import Path

from caustics.core.errors import CausticsError

MEMORY_BUDGET = 4 * 2**30   # bytes of large arrays one command may plan to hold
MAX_SEED = 2**63 - 1        # seeds are stored in JSON and must fit an int64
# Largest image side (pixels) of a GL target or texture: GL 4.5 guarantees 16384,
# and that is what Mesa llvmpipe allows.  The GL stages check the real limit again.
GL_MAX_SIDE = 16384
# Largest side (pixels) of an image a user gives (--albedo): it becomes a texture.
# Its area is bounded by MEMORY_BUDGET through the reader's estimate.
IMAGE_MAX_SIDE = GL_MAX_SIDE
# Largest single GL image (texture or renderbuffer), bytes.  No GL query reports it:
# Mesa llvmpipe addresses an image with signed 32-bit offsets (LP_MAX_TEXTURE_SIZE,
# 2 GiB), so an RGBA32F renderbuffer of 16384x8192 is complete and one of 16384x8193
# is not (measured, Mesa llvmpipe with LLVM 15).  GPU drivers may allow more; every
# GL is held to this, so what is accepted does not depend on the machine.
GL_MAX_IMAGE_BYTES = 2**31


def gib(nbytes: float) -> str:
    """A byte count as GiB for messages, e.g. '12.6 GiB'."""
    return f"{nbytes / 2**30:.3g} GiB"


def check_memory(what: str, nbytes: float, fix: str) -> None:
    """CausticsError when ``what`` would need more than :data:`MEMORY_BUDGET`."""
    if nbytes > MEMORY_BUDGET:
        raise CausticsError(f"{what} needs about {gib(nbytes)} of memory, more than the "
                            f"{gib(MEMORY_BUDGET)} a run may use: {fix}")


def check_seed(name: str, value: object) -> int:
    """``value`` as a seed: a whole number 0 to :data:`MAX_SEED`."""
    try:
        if isinstance(value, bool):
            raise TypeError
        seed = operator.index(value)  # int or numpy integer, not float or str
    except TypeError:
        raise CausticsError(f"{name} {value!r} is not a whole number: use 0 to "
                            f"{MAX_SEED}") from None
    if not 0 <= seed <= MAX_SEED:
        raise CausticsError(f"{name} {seed} is out of range: use a whole number 0 to "
                            f"{MAX_SEED}")
    return seed


def regular_file(path: str | os.PathLike[str], what: str) -> Path:
    """``path`` as a Path once it is checked to name a readable regular file.

    Call it on every input file before opening it.  ``what`` names the input in
    the message, e.g. "albedo image".  A symbolic link is followed (a link to a
    regular file is fine).  Refused with one :class:`CausticsError` line (exit 2)
    that says "{what} {path} cannot be read: ..." and the fix: a missing path, a
    directory, a named pipe (FIFO), a device or socket (reading one blocks forever
    or never ends), and a file this user may not read.  Nothing is opened, so the
    check never blocks; the file's size is ``path.stat().st_size`` afterwards.
    """
    path = Path(path)
    try:
        mode = path.stat().st_mode
    except FileNotFoundError:
        raise CausticsError(f"{what} {path} cannot be read: it does not exist (or is a "
                            "broken link); check the path") from None
    except OSError as exc:  # a path through a file, a link loop, a name too long
        raise CausticsError(f"{what} {path} cannot be read: {exc.strerror or exc}; "
                            "check the path") from None
    kind = ("a directory" if stat.S_ISDIR(mode) else
            "a named pipe (FIFO)" if stat.S_ISFIFO(mode) else
            "a device" if stat.S_ISCHR(mode) or stat.S_ISBLK(mode) else
            "a socket" if stat.S_ISSOCK(mode) else None)
    if kind is not None:
        raise CausticsError(f"{what} {path} cannot be read: it is {kind}, not a regular "
                            "file; name a file")
    if not stat.S_ISREG(mode):
        raise CausticsError(f"{what} {path} cannot be read: it is not a regular file; "
                            "name a file")
    if not os.access(path, os.R_OK):
        raise CausticsError(f"{what} {path} cannot be read: permission denied; check its "
                            "permissions")
    return path
