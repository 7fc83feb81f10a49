"""Resource limits every command checks before it allocates or writes.

A size a user gives (a tiling, a surface grid, a map, a pool floor, a PNG) is
turned into an estimate of the memory its work holds at once, and refused in one
line when the estimate exceeds :data:`MEMORY_BUDGET`.  The estimates are upper
bounds of the large arrays (numpy and GL buffers), measured against the peak
resident memory of real runs; they leave out the interpreter and the GL driver
(about 300 MiB).
"""

from __future__ import annotations

import operator

from caustics.core.errors import CausticsError

MEMORY_BUDGET = 4 * 2**30   # bytes of large arrays one command may plan to hold
MAX_SEED = 2**63 - 1        # seeds are stored in JSON and must fit an int64
# Largest image side (pixels) of a GL target or texture: GL 4.5 guarantees 16384,
# and that is what Mesa llvmpipe allows.  The GL stages check the real limit again.
GL_MAX_SIDE = 16384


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
