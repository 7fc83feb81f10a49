"""OpenEXR export and import of caustic maps (OpenEXR >= 3.2 ``OpenEXR.File`` API).

Orientation: arrays are ``[row, col]`` with row 0 at the north (top) edge, and
an EXR scanline image stores its first scanline (y = 0 of the data window) as
the top of the picture, so row 0 is written as EXR scanline 0 with no flip.

Files are single-part scanline images with ZIP compression.  They are encoded
in memory and written through :func:`caustics.io.atomic.write_bytes_atomic`, so a
failed write leaves any earlier file intact, and OS errors keep their errno
(disk full, permission denied) for a clear message.  OpenEXR embeds no time
stamp, so identical input gives identical bytes.

Threads: a read sends the process's ``sys.stdout`` and file descriptor 2
elsewhere while OpenEXR decodes, so every OpenEXR call (reads and the encoding
of writes) holds one lock; the file write and fsync of a map run outside it,
and writes may come from a background thread (:mod:`caustics.core.writer`).
"""

from __future__ import annotations

import contextlib
import io
import os
import sys
import threading
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path

import numpy as np
import OpenEXR

from caustics.core.errors import CausticsError
from caustics.io.atomic import write_bytes_atomic

EXR_MAGIC = b"\x76\x2f\x31\x01"
HALF_MAX = 65504.0

# Header entries OpenEXR itself manages; custom attributes may not reuse them.
STANDARD_ATTRIBUTES = frozenset(
    {
        "channels", "compression", "dataWindow", "displayWindow", "lineOrder",
        "pixelAspectRatio", "screenWindowCenter", "screenWindowWidth", "type",
        "name", "tiles", "chunkCount", "version",
    }
)  # fmt: skip

Attribute = str | int | float
# One OpenEXR call at a time: a read's capture of stdout and fd 2 is process-wide.
_NATIVE = threading.Lock()


def write_exr(
    path: str | os.PathLike[str],
    channels: Mapping[str, np.ndarray],
    half: bool = False,
    attributes: Mapping[str, Attribute] | None = None,
) -> Path:
    """Write 2-D float maps ``[row, col]`` (row 0 = top) as one EXR file, atomically.

    ``channels`` maps channel names to equally shaped 2-D float arrays (values in
    the map's units, e.g. irradiance relative to the sun).  ``half`` stores
    16-bit floats instead of 32-bit.  ``attributes`` are custom header entries
    (e.g. ``"caustics:tile"``): strings, ints, or floats (floats are stored as
    EXR ``float``, i.e. 32-bit).  Returns the written path.
    """
    target = Path(path)
    pixels = _prepare_channels(channels, half, target)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    header.update(_check_attributes(attributes or {}))
    buffer = io.BytesIO()
    with _NATIVE, OpenEXR.File(header, pixels) as exr:
        exr.write(buffer)
    return write_bytes_atomic(target, buffer.getvalue())


def named_planes(image: np.ndarray, channels: tuple[str, ...]) -> dict[str, np.ndarray]:
    """An image (rows, cols) for one channel or (rows, cols, C) for C channels as
    {name: (rows, cols)}, the form :func:`write_exr` takes."""
    planes = [image] if len(channels) == 1 else list(np.moveaxis(image, -1, 0))
    return dict(zip(channels, planes, strict=True))


def _prepare_channels(
    channels: Mapping[str, np.ndarray], half: bool, path: Path
) -> dict[str, np.ndarray]:
    if not channels:
        raise ValueError("write_exr needs at least one channel")
    dtype = np.float16 if half else np.float32
    shapes = {np.shape(a) for a in channels.values()}
    if len(shapes) != 1 or len(next(iter(shapes))) != 2:
        raise ValueError(f"EXR channels must be 2-D arrays of one shape, got {sorted(shapes)}")
    pixels = {}
    for name, array in channels.items():
        values = np.asarray(array)
        if not np.issubdtype(values.dtype, np.floating):
            raise ValueError(f"EXR channel {name!r} must be a float array, got {values.dtype}")
        if half and np.any(np.abs(values[np.isfinite(values)]) > HALF_MAX):
            # float16 would silently turn these into infinity.
            raise CausticsError(
                f"cannot write {path} as half float: channel {name} exceeds {HALF_MAX:g}; "
                "write full 32-bit float instead"
            )
        pixels[name] = np.ascontiguousarray(values, dtype=dtype)
    return pixels


def _check_attributes(attributes: Mapping[str, Attribute]) -> dict[str, Attribute]:
    checked: dict[str, Attribute] = {}
    for name, value in attributes.items():
        if name in STANDARD_ATTRIBUTES:
            raise ValueError(f"EXR attribute {name!r} is reserved by OpenEXR")
        if isinstance(value, bool) or not isinstance(value, (str, int, float)):
            raise ValueError(f"EXR attribute {name!r} must be str, int or float, got {value!r}")
        checked[name] = value
    return checked


def read_exr(
    path: str | os.PathLike[str], expect: Iterable[str] = ()
) -> tuple[dict[str, np.ndarray], dict[str, object]]:
    """Read an EXR file: (channel name -> float32 array [row, col], custom attributes).

    ``expect`` lists channels that must be present.  Any problem with the file
    (missing, not an EXR, truncated, corrupt, missing channels) raises a
    :class:`CausticsError` naming the file.  Attributes exclude the standard
    header entries OpenEXR manages.
    """
    source = Path(path)
    channels, attributes = _decode(source, _read_bytes(source))
    missing = [name for name in expect if name not in channels]
    if missing:
        raise CausticsError(
            f"{source} lacks channel(s) {', '.join(missing)} (has {', '.join(sorted(channels))}): "
            "re-export it with those channels"
        )
    return channels, attributes


def read_header(path: str | os.PathLike[str]) -> tuple[tuple[int, int], dict[str, object]]:
    """An EXR's size (width, height) in pixels and its custom attributes, without
    decoding the pixels; the same clear errors as :func:`read_exr`."""
    source = Path(path)
    header = _decode_header(source, _read_bytes(source))
    low, high = header["dataWindow"]
    width, height = (int(v) for v in np.asarray(high) - np.asarray(low) + 1)
    return (width, height), {k: v for k, v in header.items() if k not in STANDARD_ATTRIBUTES}


def _read_bytes(path: Path) -> bytes:
    if path.exists() and not path.is_file() and not path.is_dir():
        raise CausticsError(f"{path} is not a regular file (a named pipe or a device, whose "
                            "reading never ends): name an EXR file")
    try:
        data = path.read_bytes()
    except FileNotFoundError as exc:
        raise CausticsError(
            f"EXR file {path} not found: check the path or export it first"
        ) from exc
    except IsADirectoryError as exc:
        raise CausticsError(f"{path} is a directory, not an EXR file: name the file") from exc
    except OSError as exc:
        raise CausticsError(f"cannot read {path}: {exc.strerror}; check its permissions") from exc
    if not data.startswith(EXR_MAGIC):
        raise CausticsError(f"{path} is not an OpenEXR file: name an .exr written by caustics")
    return data


@contextlib.contextmanager
def _native_stderr_silenced() -> Iterator[None]:
    """Send file descriptor 2 to /dev/null for the block: OpenEXR's C core reports a
    corrupt file there itself, a line per chunk, before the bindings raise."""
    sys.stderr.flush()
    saved = os.dup(2)
    sink = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(sink, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(sink)


@contextlib.contextmanager
def _corrupt_is_an_error(path: Path) -> Iterator[None]:
    # The bindings print a warning line on stdout before raising; capture it as the reason.
    noise = io.StringIO()
    try:
        with _NATIVE, contextlib.redirect_stdout(noise), _native_stderr_silenced():
            yield
    except (RuntimeError, ValueError) as exc:
        # OpenEXR's own messages name '<python_buffer>'; a header failure has no warning.
        reason = noise.getvalue().strip().rpartition(" - ")[2] or "unreadable header"
        raise CausticsError(
            f"{path} is truncated or corrupt ({reason}): delete it and export it again"
        ) from exc


def _decode_header(path: Path, data: bytes) -> dict[str, object]:
    with _corrupt_is_an_error(path):
        return OpenEXR.File(io.BytesIO(data), header_only=True).header()


def _decode(path: Path, data: bytes) -> tuple[dict[str, np.ndarray], dict[str, object]]:
    with _corrupt_is_an_error(path):
        exr = OpenEXR.File(io.BytesIO(data), separate_channels=True)
        channels = {name: ch.pixels for name, ch in exr.channels().items()}
        header = exr.header()
    pixels = {name: np.asarray(a, dtype=np.float32) for name, a in channels.items()}
    attributes = {k: v for k, v in header.items() if k not in STANDARD_ATTRIBUTES}
    return pixels, attributes
