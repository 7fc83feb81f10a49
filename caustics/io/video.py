"""Looping videos of rendered frames: an H.264 MP4 and a GIF, streamed, written on close.

The MP4 is encoded by the ffmpeg that imageio-ffmpeg bundles (no system ffmpeg):
8-bit sRGB frames go to its stdin as raw RGB and come out H.264 (libx264), yuv420p,
converted with the BT.709 matrix to limited range and tagged as such, with BT.709
primaries and the sRGB transfer (:data:`PRIMARIES`, :data:`TRANSFER`, :data:`MATRIX`,
:data:`RANGE`), in the H.264 stream and the MP4's ``colr`` box, fast-start MP4.  The process
is driven here rather than through ``imageio_ffmpeg.write_frames`` because that
neither checks ffmpeg's exit status nor keeps its error output, and a failed or
out-of-space encode must be one clear line, not a silently truncated file.

Deterministic: the same frames give the same bytes (with the same bundled
ffmpeg: x264 writes its version and settings into the stream).  x264 is
repeatable for a given thread count, and the count is one of those settings, so
it is fixed (:data:`THREADS`) rather than taken from the machine; ``bitexact``
keeps ffmpeg's own version out of the container, and no time stamp is written.

The GIF's delays are whole centiseconds, so each frame's is 1/fps rounded up or
down such that the loop's length comes out exact (:func:`gif_delays`).

Memory: MP4 frames are streamed to ffmpeg, never held.  The GIF needs all its
frames at the end, so each is kept as a palette image (one byte a pixel)
box-downscaled to at most :data:`GIF_MAX_SIDE` pixels a side (:func:`gif_frame`).

Both files are written to temporary siblings (:func:`caustics.io.atomic.atomic_path`)
that are renamed only by a successful :meth:`LoopEncoder.close`; an exception
inside the ``with`` block leaves neither.
"""

from __future__ import annotations

import errno
import math
import subprocess
import tempfile
from contextlib import ExitStack, suppress
from fractions import Fraction
from itertools import pairwise
from pathlib import Path
from types import TracebackType

import numpy as np
from PIL import Image

from caustics.core.errors import CausticsError, RunFailure
from caustics.core.limits import GL_MAX_SIDE
from caustics.io.atomic import atomic_path, os_error

GIF_MAX_SIDE = 512   # pixels; larger frames are box-downscaled in the GIF
CRF = 18             # x264 constant quality (0 lossless, 23 its default): near transparent
PRESET = "medium"    # x264 speed/size trade-off
THREADS = 2          # fixed, so the bytes do not depend on the machine's core count
_DISK_FULL_TEXT = "No space left on device"

# The MP4's colour tags: what its pixels are, so that players need not guess.
# The frames are the very sRGB bytes of the render's PNGs (caustics.io.tone), so
# the primaries are sRGB's, which are BT.709's, and the transfer is sRGB's own
# curve (IEC 61966-2-1, H.264 transfer 13), not BT.709's (1): a player that
# manages colour then decodes the MP4 as it shows the PNGs, where "bt709" would
# have it apply BT.1886's gamma 2.4 and darken the shadows against them.  A
# player that does not know transfer 13 falls back to its default for untagged
# video, as before.  The matrix and range are those of the RGB -> YCbCr
# conversion itself (see _ffmpeg_command): BT.709, limited ("tv", 16-235).
PRIMARIES = "bt709"
TRANSFER = "iec61966-2-1"
MATRIX = "bt709"
RANGE = "tv"


def check_video_size(width: int, height: int) -> None:
    """CausticsError unless an H.264 yuv420p video can be ``width`` x ``height`` pixels:
    both sides even (4:2:0 chroma has one sample per 2 x 2 pixels) and at most
    :data:`caustics.core.limits.GL_MAX_SIDE`."""
    for name, side in (("width", width), ("height", height)):
        if not (2 <= side <= GL_MAX_SIDE and side % 2 == 0):
            nearest = min(max(side + side % 2, 2), GL_MAX_SIDE)
            raise CausticsError(f"video {name} {side} px is not an even number from 2 to "
                                f"{GL_MAX_SIDE}: use --size with even sides (e.g. {nearest})")


def gif_frame(pixels: np.ndarray) -> Image.Image:
    """One GIF frame of an 8-bit grey (rows, cols) or sRGB (rows, cols, 3) picture,
    box-downscaled to GIF_MAX_SIDE.  RGB becomes a 256-colour palette image, a third
    the size, by fast octree rather than Pillow's default median cut: about 1 ms
    against 100 ms a 320 x 180 frame, for a similar error (mean 7.6 against 6.5 of 255)."""
    frame = Image.fromarray(pixels)
    factor = math.ceil(max(frame.size) / GIF_MAX_SIDE)
    if factor > 1:
        frame = frame.resize((max(frame.width // factor, 1), max(frame.height // factor, 1)),
                             Image.Resampling.BOX)
    return frame.quantize(method=Image.Quantize.FASTOCTREE) if frame.mode == "RGB" else frame


def gif_delays(count: int, fps: float) -> list[int]:
    """The delays of ``count`` GIF frames at ``fps`` frames a second, in centiseconds.

    GIF delays are whole centiseconds, and one delay rounded for every frame drifts
    (16 fps: 6.25 cs written as 6, a loop 4 % short).  Frame k instead ends at
    round(k * 100 / fps) cs, so the delays mix the two neighbours of 100 / fps (6
    and 7) and every partial sum, the loop's length included, is the exact time
    rounded to the centisecond.  Each delay is at least 1 cs: a zero would be shown
    as a viewer's default, and above 100 fps the loop is then longer than exact.
    (Browsers also show delays under 2 cs as 10 cs, so above 50 fps a GIF plays slow.)
    """
    ends = [round(k * 100 / fps) for k in range(count + 1)]  # frame k's end, cs
    return [max(end - start, 1) for start, end in pairwise(ends)]


def write_gif(path: Path, frames: list[Image.Image], fps: float) -> Path:
    """A GIF that loops forever at ``fps`` frames a second, written atomically, with
    the frame delays of :func:`gif_delays` (whole centiseconds, adding up to the loop)."""
    # Pillow takes milliseconds and stores int(ms / 10) centiseconds, truncating:
    # whole multiples of 10 ms pass through exactly.
    durations_ms = [10 * delay for delay in gif_delays(len(frames), fps)]
    with atomic_path(path) as tmp:
        frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:], loop=0,
                       duration=durations_ms)
    return path


def _ffmpeg() -> str:
    """imageio-ffmpeg's bundled ffmpeg, imported when a video is first made: not at
    every command's start."""
    import imageio_ffmpeg

    return imageio_ffmpeg.get_ffmpeg_exe()


def _ffmpeg_command(path: Path, fps: Fraction, size: tuple[int, int]) -> list[str]:
    """ffmpeg's arguments: raw ``size`` = (width, height) px RGB frames at ``fps``
    frames a second from stdin to the tagged H.264 MP4 at ``path``."""
    width, height = size
    # scale converts RGB to YCbCr with the matrix and range that are tagged (its
    # default would be BT.601), and setparams labels the frames with all four
    # tags: the bundled ffmpeg (9.0) hands the encoder the frames' own colour
    # properties over -color_primaries and -color_trc, which alone left the
    # stream's primaries and transfer "unknown".  The output options stay for
    # ffmpegs that read them instead.
    convert = (f"scale=out_color_matrix={MATRIX}:out_range={RANGE},format=yuv420p,"
               f"setparams=color_primaries={PRIMARIES}:color_trc={TRANSFER}:"
               f"colorspace={MATRIX}:range={RANGE}")
    return [
        _ffmpeg(), "-hide_banner", "-loglevel", "error", "-y",
        "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{width}x{height}", "-r", str(fps),
        "-i", "pipe:0", "-an", "-vf", convert,
        "-c:v", "libx264", "-preset", PRESET, "-crf", str(CRF), "-threads", str(THREADS),
        "-colorspace", MATRIX, "-color_primaries", PRIMARIES, "-color_trc", TRANSFER,
        "-color_range", RANGE, "-map_metadata", "-1", "-flags", "+bitexact",
        "-fflags", "+bitexact", "-movflags", "+faststart", "-f", "mp4", str(path),
    ]  # fmt: skip


class LoopEncoder:
    """Stream 8-bit sRGB frames into an MP4 and a GIF (see the module docstring).

    A context manager: leaving the block normally closes (writes) both files, an
    exception discards them.  ``fps`` is frames per second (loop frames / loop
    seconds), ``size`` the frames' (width, height) in pixels.
    """

    def __init__(self, mp4: Path, gif: Path, fps: float, size: tuple[int, int]) -> None:
        check_video_size(*size)
        if not (math.isfinite(fps) and fps > 0):
            raise CausticsError(f"video frame rate {fps} is not a number > 0: give the loop "
                                "at least one frame and a loop time > 0 s")
        self.mp4, self.gif, self.fps, self.size = mp4, gif, fps, size
        self._gif_frames: list[Image.Image] = []
        self._closed = False
        self._files = ExitStack()
        try:
            self._gif_tmp = self._files.enter_context(atomic_path(gif))
            mp4_tmp = self._files.enter_context(atomic_path(mp4))
            self._log = self._files.enter_context(tempfile.TemporaryFile())
            self._ffmpeg = subprocess.Popen(
                _ffmpeg_command(mp4_tmp, Fraction(fps).limit_denominator(1001), size),
                stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=self._log)
        except BaseException as exc:
            self._files.__exit__(type(exc), exc, exc.__traceback__)
            raise

    def add(self, srgb: np.ndarray) -> None:
        """Append one frame: uint8 (rows, cols, 3) sRGB, row 0 at the top."""
        width, height = self.size
        if srgb.dtype != np.uint8 or srgb.shape != (height, width, 3):
            raise ValueError(f"a {width}x{height} video frame must be uint8 "
                             f"({height}, {width}, 3), got {srgb.dtype} {srgb.shape}")
        try:
            self._ffmpeg.stdin.write(np.ascontiguousarray(srgb).tobytes())
        except BrokenPipeError:  # ffmpeg has stopped: its exit status and log say why
            self._check_exit()
            raise
        self._gif_frames.append(gif_frame(srgb))

    def close(self) -> None:
        """Finish the MP4, write the GIF and rename both into place (once)."""
        if self._closed:
            return
        self._closed = True
        try:
            if not self._gif_frames:
                raise CausticsError(f"no frames for {self.mp4}: a video needs at least one")
            with suppress(BrokenPipeError):  # ffmpeg stopped early: _check_exit says why
                self._ffmpeg.stdin.close()
            self._check_exit()
            write_gif(self._gif_tmp, self._gif_frames, self.fps)
        except BaseException as exc:
            self.discard(exc)
            raise
        self._files.close()

    def discard(self, exc: BaseException) -> None:
        """Stop ffmpeg and remove both temporary files (after ``exc``)."""
        if self._ffmpeg.poll() is None:
            self._ffmpeg.kill()
        with suppress(BrokenPipeError):  # frames still buffered for a dead ffmpeg
            self._ffmpeg.stdin.close()
        self._ffmpeg.wait()
        self._files.__exit__(type(exc), exc, exc.__traceback__)

    def _check_exit(self) -> None:
        """RunFailure, one line, if ffmpeg failed (a full disk reads as one)."""
        if self._ffmpeg.wait() == 0:
            return
        self._log.seek(0)
        lines = self._log.read().decode("utf-8", "replace").strip().splitlines()
        if any(_DISK_FULL_TEXT in line for line in lines):
            raise os_error(OSError(errno.ENOSPC, _DISK_FULL_TEXT), self.mp4)
        reason = lines[-1] if lines else f"exit status {self._ffmpeg.returncode}"
        raise RunFailure(f"ffmpeg could not encode {self.mp4}: {reason}; check the disk "
                         "and that imageio-ffmpeg is installed whole")

    def __enter__(self) -> LoopEncoder:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if exc is None:
            self.close()
        else:
            self.discard(exc)


def read_mp4(path: Path) -> tuple[np.ndarray, float]:
    """A video's frames as uint8 (n, rows, cols, 3) RGB, row 0 at the top, and its
    frame rate (frames per second, as ffmpeg reports it: two decimals)."""
    if not Path(path).is_file():
        raise CausticsError(f"video {path} not found: check the path")
    import imageio_ffmpeg  # only the tests read videos back

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    width, height = meta["size"]
    frames = [np.frombuffer(raw, np.uint8).reshape(height, width, 3) for raw in reader]
    return np.stack(frames), float(meta["fps"])
