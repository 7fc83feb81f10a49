"""The render folder's frames and its looping MP4 and GIF (caustics.io.video, formats.render)."""

from __future__ import annotations

import json
import re
import shutil
import struct
import subprocess
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest
from PIL import Image, ImageSequence

from benchmarks.fixtures import LOOP_FRAMES, LOOP_HEIGHT, LOOP_WIDTH, loop_frames
from caustics import formats
from caustics.core.errors import CausticsError, RunFailure
from caustics.formats import render
from caustics.formats.render import RENDER
from caustics.io import exr, tone, video

FRAMES, WIDTH, HEIGHT = LOOP_FRAMES, LOOP_WIDTH, LOOP_HEIGHT
FPS = 30 / 8  # loop frames / loop seconds: 3.75, not a whole number
# Saturated colours (where BT.601 and BT.709 differ by 5 to 16 codes), mid-grey,
# black and white (where limited and full range differ by 16 and 20).
COLOURS = np.array([(128, 128, 128), (200, 30, 40), (20, 180, 60), (30, 40, 220),
                    (250, 250, 10), (0, 0, 0), (255, 255, 255)], np.uint8)

LOOP = render.VIDEO_NAMES[True]  # the files of a whole loop's video


def encode(folder, frames: np.ndarray, fps: float = FPS) -> dict[str, str]:
    folder.mkdir(exist_ok=True)
    height, width = frames.shape[1:3]
    with render.LoopVideo(folder, fps, (width, height), True) as loop:
        for frame in frames:
            loop.add(frame)
    return loop.close()  # a second close only returns the names


@pytest.fixture(scope="module")
def loop_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("loop")
    encode(folder, loop_frames())
    return folder


def test_mp4_keeps_frames_size_rate_and_pixels(loop_dir):
    frames, fps = video.read_mp4(loop_dir / LOOP.mp4)
    assert frames.shape == (FRAMES, HEIGHT, WIDTH, 3)
    assert fps == pytest.approx(FPS, abs=0.005)  # ffmpeg reports two decimals
    error = np.abs(frames.astype(int) - loop_frames())
    # yuv420p keeps one chroma sample per 2x2 pixels and H.264 (CRF 18) quantises:
    # measured mean 3.7, 99th percentile 13 of 255 here; a lost frame, a flip or
    # a wrong colour matrix gives errors of tens.
    assert error.mean() < 6
    assert np.percentile(error, 99) < 20


def flat_frames(colours: np.ndarray = COLOURS, side: int = 16) -> np.ndarray:
    """One flat ``side`` x ``side`` px frame of each colour: uint8 (n, side, side, 3)."""
    return np.broadcast_to(colours[:, None, None], (len(colours), side, side, 3)).copy()


@pytest.fixture(scope="module")
def flat_dir(tmp_path_factory):
    folder = tmp_path_factory.mktemp("flat")
    encode(folder, flat_frames(), fps=6)
    return folder


def test_mp4_colours_are_exact_where_flat(flat_dir):
    # Flat colours have no chroma subsampling error: only the 8-bit limited-range
    # YCbCr rounding (and CRF) is left, measured 2 levels here, allowed 3.  The
    # decoder converts back by the stream's tags, so this holds the tags to the
    # conversion: a BT.601/BT.709 mix-up moves saturated colours by 10 or more, a
    # tv/pc range mix-up black or white by 16 or more.
    frames, _ = video.read_mp4(flat_dir / LOOP.mp4)
    assert np.abs(frames[:, 8, 8].astype(int) - COLOURS).max() <= 3
    assert np.abs(frames[0].astype(int) - 128).max() <= 1  # mid-grey: 126 in Y', exact


def probe_colour(path: Path) -> dict[str, str]:
    """The video stream's colour tags as ``ffprobe -show_streams`` reads them
    (color_primaries, color_transfer, color_space, color_range): what players see."""
    ffprobe = shutil.which("ffprobe")
    assert ffprobe, "ffprobe is missing: run ./scripts/test.sh (apt-get install -y ffmpeg)"
    out = subprocess.run([ffprobe, "-v", "error", "-select_streams", "v:0", "-show_streams",
                          "-of", "json", str(path)], capture_output=True, text=True,
                         check=True).stdout
    stream = json.loads(out)["streams"][0]
    return {key: stream.get(key, "unknown")
            for key in ("color_primaries", "color_transfer", "color_space", "color_range")}


def h264_vui(path: Path) -> dict[str, int]:
    """The colour fields of the H.264 sequence parameter set's VUI, as coded
    (ffmpeg's trace_headers filter): what a hardware decoder or browser reads."""
    log = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-loglevel", "debug",
                          "-i", str(path), "-c", "copy", "-bsf:v", "trace_headers",
                          "-f", "null", "-"], capture_output=True, text=True, check=True).stderr
    fields = re.findall(r"(colour_primaries|transfer_characteristics|matrix_coefficients|"
                        r"video_full_range_flag)\s+[01]+ = (\d+)", log)
    return {name: int(value) for name, value in fields}


def mp4_colr(path: Path) -> tuple[int, int, int, int]:
    """The MP4's ``colr`` box of type ``nclx`` (what QuickTime and Safari read):
    primaries, transfer, matrix and full-range flag, ISO/IEC 23091-2 codes."""
    data = path.read_bytes()
    at = data.find(b"colrnclx")
    assert at >= 0, "no nclx colr box"
    primaries, transfer, matrix, flags = struct.unpack(">HHHB", data[at + 8:at + 15])
    return primaries, transfer, matrix, flags >> 7


def test_mp4_is_tagged_for_its_pixels(flat_dir):
    # sRGB frames: BT.709 primaries, the sRGB transfer (IEC 61966-2-1, code 13),
    # the BT.709 matrix (1) and limited range, wherever a player may look.
    path = flat_dir / LOOP.mp4
    assert probe_colour(path) == {"color_primaries": "bt709", "color_transfer": "iec61966-2-1",
                                  "color_space": "bt709", "color_range": "tv"}
    assert h264_vui(path) == {"video_full_range_flag": 0, "colour_primaries": 1,
                              "transfer_characteristics": 13, "matrix_coefficients": 1}
    assert mp4_colr(path) == (1, 13, 1, 0)


def bt_ycbcr(rgb: np.ndarray, kr: float, kb: float) -> np.ndarray:
    """8-bit limited-range Y'CbCr (float, unrounded) of 8-bit R'G'B' with the matrix
    of luma weights ``kr``, ``kb`` (BT.709: 0.2126, 0.0722; BT.601: 0.299, 0.114)."""
    r, g, b = np.moveaxis(rgb / 255, -1, 0)
    luma = kr * r + (1 - kr - kb) * g + kb * b
    return np.stack([16 + 219 * luma, 128 + 224 * (b - luma) / (2 - 2 * kb),
                     128 + 224 * (r - luma) / (2 - 2 * kr)], -1)


def test_mp4_converts_with_the_tagged_matrix_and_range(flat_dir):
    # The coded Y'CbCr itself, read without any conversion back, against BT.709
    # limited range in numpy: measured within 0.6 of a code (8-bit rounding), so
    # 1 is allowed.  BT.601 or full range would be off by 5 to 20 codes.
    side = 16
    raw = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-i",
                          str(flat_dir / LOOP.mp4), "-f", "rawvideo", "-pix_fmt", "yuv420p",
                          "-"], capture_output=True, check=True).stdout
    planes = np.frombuffer(raw, np.uint8).reshape(len(COLOURS), -1)
    luma = planes[:, :side * side].reshape(-1, side, side)
    cb, cr = (planes[:, side * side:].reshape(-1, 2, side // 2, side // 2)
              .transpose(1, 0, 2, 3))
    coded = np.stack([luma[:, 8, 8], cb[:, 4, 4], cr[:, 4, 4]], -1).astype(float)
    assert np.abs(coded - bt_ycbcr(COLOURS, 0.2126, 0.0722)).max() <= 1
    assert np.abs(coded - bt_ycbcr(COLOURS, 0.299, 0.114)).max() > 5  # the test can tell


def test_mp4_last_frame_leads_into_first(loop_dir):
    frames = video.read_mp4(loop_dir / LOOP.mp4)[0].astype(float)
    steps = np.abs(np.diff(frames, axis=0)).mean(axis=(1, 2, 3))
    seam = np.abs(frames[0] - frames[-1]).mean()
    assert seam <= 1.5 * np.median(steps)


def test_gif_holds_the_frames_and_loops_at_the_frame_rate(loop_dir):
    with Image.open(loop_dir / LOOP.gif) as gif:
        assert gif.info["loop"] == 0
        assert gif.size == (WIDTH, HEIGHT)
        assert gif.n_frames == FRAMES
        delays, errors = [], []
        for frame, expected in zip(ImageSequence.Iterator(gif), loop_frames(), strict=True):
            delays.append(frame.info["duration"])
            errors.append(np.abs(np.asarray(frame.convert("RGB"), int) - expected).mean())
    # 256 palette colours per frame: measured mean error 7.6 of 255; a frame out of
    # order or flipped is off by 60 or more.
    assert max(errors) < 12
    # GIF delays are whole centiseconds: 1/3.75 s = 26.67 cs is stored as 27 or 26
    # (Pillow reports ms), so that 24 frames take 640 cs, 6.4 s, exactly.
    assert sum(delays) == 10 * round(FRAMES * 100 / FPS) == 6400
    assert all(abs(delay / 10 - 100 / FPS) < 1 for delay in delays)


@pytest.mark.parametrize("fps", [16, 30 / 8, 24, 30, 12.5, 7, 50, 1000 / 77])
def test_gif_delays_add_up_to_the_loop(fps):
    count = 64
    delays = video.gif_delays(count, fps)
    assert len(delays) == count
    # Every frame ends at its exact time rounded to the centisecond, the last included.
    np.testing.assert_array_equal(np.cumsum(delays),
                                  [round(k * 100 / fps) for k in range(1, count + 1)])
    assert all(abs(delay - 100 / fps) < 1 for delay in delays)


def test_gif_keeps_the_delays_through_pillow(tmp_path):
    # The default bake's loop: 32 frames in 2 s, 16 fps, 6.25 cs a frame.  One delay
    # for all would be 6 cs and the loop 1.92 s; read back, the GIF takes 200 cs.
    count, fps = 32, 16
    path = video.write_gif(tmp_path / "loop.gif",
                           [video.gif_frame(frame) for frame in loop_frames(count, 16, 16)], fps)
    with Image.open(path) as gif:
        assert gif.n_frames == count
        delays = [frame.info["duration"] for frame in ImageSequence.Iterator(gif)]
    assert all(delay % 10 == 0 for delay in delays)  # whole centiseconds, as ms
    assert sum(delays) == 10 * round(count * 100 / fps) == 2000
    assert all(abs(delay / 10 - 100 / fps) < 1 for delay in delays)
    assert sorted(set(delays)) == [60, 70]


def test_gif_is_downscaled_to_its_limit(tmp_path):
    encode(tmp_path, loop_frames(2, 1030, 20), fps=6)
    with Image.open(tmp_path / LOOP.gif) as gif:
        assert gif.size == (1030 // 3, 20 // 3)  # box factor ceil(1030 / 512) = 3


def test_two_encodes_are_byte_identical(loop_dir, tmp_path):
    encode(tmp_path, loop_frames())
    for name in (LOOP.mp4, LOOP.gif):
        assert (tmp_path / name).read_bytes() == (loop_dir / name).read_bytes()


def test_interrupted_video_leaves_no_file(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with render.LoopVideo(tmp_path, FPS, (WIDTH, HEIGHT), True) as loop:
            loop.add(loop_frames(1)[0])
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("size", [(65, 48), (64, 0), (64, 16386)])
def test_bad_size_is_one_line_before_writing(tmp_path, size):
    with pytest.raises(CausticsError, match="even") as error:
        render.LoopVideo(tmp_path, FPS, size, True)
    assert "\n" not in str(error.value)
    assert list(tmp_path.iterdir()) == []


def test_full_disk_is_one_run_failure(tmp_path):
    # /dev/full refuses every write with ENOSPC, as a full disk does.
    with pytest.raises(RunFailure, match="disk full") as error:
        with video.LoopEncoder(Path("/dev/full"), tmp_path / "x.gif", 6, (16, 16)) as loop:
            loop.add(np.zeros((16, 16, 3), np.uint8))
    assert "\n" not in str(error.value)
    assert list(tmp_path.iterdir()) == []


def test_encoder_failure_is_one_run_failure(tmp_path, monkeypatch):
    monkeypatch.setattr(video, "CRF", "not-a-number")  # ffmpeg refuses to start
    with pytest.raises(RunFailure, match="ffmpeg could not encode") as error:
        encode(tmp_path, loop_frames(2))
    assert "\n" not in str(error.value)
    assert list(tmp_path.iterdir()) == []


def test_write_frame_exr_and_png(tmp_path):
    rng = np.random.default_rng(1)
    linear = (rng.random((6, 10, 3)) * 3).astype(np.float32)
    names, srgb = render.write_frame(tmp_path, 7, linear, exposure=0.8)
    assert names == {"exr": "frame.0007.exr", "png": "frame.0007.png"}
    channels, _ = exr.read_exr(tmp_path / names["exr"], expect=("R", "G", "B"))
    # Stored as float32, so exactly the input.
    np.testing.assert_array_equal(np.stack([channels[c] for c in "RGB"], -1), linear)
    expected = tone.to_png_array(tone.tonemap(linear, 0.8), 8)
    np.testing.assert_array_equal(srgb, expected)
    with Image.open(tmp_path / names["png"]) as image:
        np.testing.assert_array_equal(np.asarray(image), expected)


def test_render_manifest_round_trip(tmp_path):
    """A manifest written is the manifest read, and one naming a missing file or a
    video of another name is refused."""
    with pytest.raises(CausticsError, match="no manifest.json"):
        formats.read_typed(tmp_path, RENDER)
    names, _ = render.write_frame(tmp_path, 0, np.zeros((4, 6, 3), np.float32), 1.0)
    manifest = render.RenderManifest(
        scene="pool", camera=render.RenderCamera((0.0, 0.0, 1.0), (1.0, 1.0, 0.0), 45.0, None),
        size=(6, 4), frames=(0,), loop_frames=2, fps=8.0, exposure=1.0,
        radiance=render.RADIANCE, ior=1.333, video=None,
        files=(render.RenderFrame(frame=0, time_s=0.0, **names),),
        pool=render.PoolView("p", "h", "pool tiles", (0.1, 0.1, 0.1), "default"), ocean=None)
    formats.write_typed(tmp_path, RENDER, manifest)
    assert formats.read_typed(tmp_path, RENDER) == manifest
    (tmp_path / names["png"]).unlink()
    with pytest.raises(CausticsError, match="frame.0000.png is missing"):
        formats.read_typed(tmp_path, RENDER)


def test_only_the_whole_loop_is_named_a_loop():
    """A selection of frames jumps where its video repeats, so it is not loop.*."""
    assert render.whole_loop([0, 1, 2, 3], 4) and not render.whole_loop([0, 1, 2], 4)
    assert not render.whole_loop([1, 2, 3, 0], 4)
    assert render.VIDEO_NAMES[False].mp4 == "frames.mp4"
