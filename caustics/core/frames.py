"""Frame selections (``0``, ``0-15``, ``0,4,8``): parsed from the command line and
checked against a loop's frame count without expanding huge ranges first.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

import numpy as np

from caustics.core.errors import CausticsError


def parse_frames(text: str, count: int) -> list[int]:
    """Frames of a selection like ``0``, ``0-15``, ``0,4,8`` or ``0-3,8`` (inclusive
    ranges), sorted and unique; CausticsError if malformed or not in 0..count-1."""
    shown = text if len(text) <= 40 else text[:40] + "..."
    frames: set[int] = set()
    for part in text.split(","):
        if part.strip().startswith("-"):
            raise CausticsError(f"frame selection {shown!r} is malformed: frames are numbered "
                                f"0 to {count - 1}, none is negative")
        match = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if not match:
            raise CausticsError(f"frame selection {shown!r} is malformed: write frames like "
                                "0, 0-15 or 0,4,8")
        # Each end is checked before the range is expanded, so a huge range costs nothing.
        ends = [_frame_number(g, count) for g in match.groups() if g is not None]
        first, last = ends[0], ends[-1]
        if last < first:
            raise CausticsError(f"frame range {part.strip()!r} runs backwards: write "
                                f"{last}-{first}")
        frames.update(range(first, last + 1))
    return check_frames(sorted(frames), count)


def _frame_number(digits: str, count: int) -> int:
    """A frame number of a ``count``-frame bake, or a CausticsError naming the range."""
    frame = int(digits) if len(digits) <= 18 else count  # longer is out of range anyway
    if frame >= count:
        shown = digits if len(digits) <= 20 else digits[:20] + "..."
        raise CausticsError(f"frame {shown} is out of range: the bake has {count} frames "
                            f"(0-{count - 1})")
    return frame


def check_frames(frames: list[int], count: int) -> list[int]:
    """``frames`` if it is a non-empty list of frames of a ``count``-frame bake."""
    if not frames:
        raise CausticsError("no frames selected: give e.g. --frames 0-15, or leave it out "
                            "for all frames")
    for frame in frames:
        if isinstance(frame, bool) or not isinstance(frame, (int, np.integer)):
            raise CausticsError(f"frame {frame!r} is not a whole number: give frame numbers "
                                f"0 to {count - 1}")
        if not 0 <= frame < count:
            raise CausticsError(f"frame {frame} is out of range: the bake has {count} frames "
                                f"(0-{count - 1})")
    return frames


def select_frames(frames: Iterable[int] | None, count: int) -> list[int]:
    """``frames`` of a ``count``-frame loop, None for all of them, checked as
    :func:`check_frames` checks them."""
    return check_frames(list(range(count)) if frames is None else list(frames), count)
